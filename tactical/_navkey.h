/*  tactical/_navkey.h: the nav key's comparison, for the compiled ticks.

    tactical/service.py sends a nav at once when its key changes:
    ``key = _nav_key(nav_req)`` (an operator.itemgetter of the fields whose
    change matters) and ``key != self._last_nav_key``.  Two compiled ticks
    make that test, the services' tactical ring turn (tactical/_ringturn.c)
    and the in-process engine's usual tick (engine/_fused.c); both read the
    key's fields without making its tuple (vals), and include this header
    so that the test is one piece of code.

    Python's `!=` here is the key's own: for a tuple against a tuple of as
    many items, True at the first pair that is not == (tuple_richcompare
    compares the items with PyObject_RichCompareBool(.., Py_EQ): the same
    object is equal, two exact floats compare their values); for anything
    else the key's __ne__ and the result's truth, with no identity
    shortcut (a key may be unequal to itself). */

#ifndef PHX_NAVKEY_H
#define PHX_NAVKEY_H

#include <Python.h>

/* a tuple of vals[0..n-1] (new reference) */
static PyObject *
phx_tuple_of(PyObject *const *vals, int n)
{ PyObject *t = PyTuple_New(n);

  if ( t )
    for(int i = 0; i < n; i++)
      PyTuple_SET_ITEM(t, i, Py_NewRef(vals[i]));
  return t;
}

/* `key != last`.  key: the key made by the itemgetter, or NULL when its n
   field values are vals[0..n-1] (its tuple not made).  1, 0, or -1 with
   the error set. */
static int
phx_nav_key_ne(PyObject *key, PyObject *const *vals, int n, PyObject *last)
{ if ( !key && PyTuple_CheckExact(last) && PyTuple_GET_SIZE(last) == n )
  { for(int i = 0; i < n; i++)
    { PyObject *x = vals[i], *y = PyTuple_GET_ITEM(last, i);
      int eq = x == y ? 1 : PyFloat_CheckExact(x) && PyFloat_CheckExact(y)
		? PyFloat_AS_DOUBLE(x) == PyFloat_AS_DOUBLE(y)	/* float_richcompare of two floats */
		: PyObject_RichCompareBool(x, y, Py_EQ);
      if ( eq <= 0 )
	return eq < 0 ? -1 : 1;
    }
    return 0;
  }
  PyObject *k = key ? Py_NewRef(key) : phx_tuple_of(vals, n), *r;
  if ( !k )
    return -1;
  r = PyObject_RichCompare(k, last, Py_NE);	/* `!=` and its truth: no identity shortcut */
  Py_DECREF(k);
  if ( !r )
    return -1;
  int ne = PyObject_IsTrue(r);
  Py_DECREF(r);
  return ne;
}

#endif /*PHX_NAVKEY_H*/
