/*  common/_dictlayout.h: CPython 3.11's dict layout, and a dict made by
    filling in a copy of a template.

    PHX_DICTLAYOUT is 1 on CPython 3.11, whose Include/internal/
    pycore_dict.h the structs below copy (a str-keyed entry; a split
    table's values; the keys' header is common/_dictkeys.h's); other versions have other layouts and get 0, and nothing here
    reads a dict's insides there.

    phx_dict_template(keys, n) and phx_dict_like(tmpl, vals, n, &d) make the
    dict {keys[0]: vals[0], ..., keys[n-1]: vals[n-1]}, in that order, for
    a code path that makes such a dict with the same keys again and again
    (the ring's decoded frames, the world's sensors): the template, made
    once, is a dict of those keys (exact str) to None, made by insertion,
    so a combined table of str keys (DICT_KEYS_UNICODE) whose entries are
    in the keys' order; each dict is then PyDict_Copy of it (3.11 copies
    such a table in one memcpy, clone_combined_dict_keys) with the values
    put in its entries, where n PyDict_SetItem calls would each hash and
    probe.  The dict made is the one the insertions make: the same keys,
    values, order, length and lookups (only its table's kind, size and
    version tag, which Python code cannot see, may differ); it is tracked
    by the garbage collector when a value is one that PyDict_SetItem would
    track it for (MAINTAIN_TRACKING).  phx_dict_like answers 0, nothing
    made, when the copy is not such a table (another version, a template
    of another shape): the caller then makes the dict with PyDict_SetItem. */

#ifndef PHX_DICTLAYOUT_H
#define PHX_DICTLAYOUT_H

#include <Python.h>
#include <stdint.h>

#include "_dictkeys.h"	/* phx_dictkeys, the kinds of table */

#ifndef PHX_DICTLAYOUT			/* -DPHX_DICTLAYOUT=0: the other versions' code, for a test */
#if PY_VERSION_HEX >= 0x030B0000 && PY_VERSION_HEX < 0x030C0000
#define PHX_DICTLAYOUT 1
#else
#define PHX_DICTLAYOUT 0
#endif
#endif

#if PHX_DICTLAYOUT && !PHX_DICTKEYS
#error "PHX_DICTLAYOUT needs CPython 3.11's layout (common/_dictkeys.h)"
#endif

#if PHX_DICTLAYOUT
typedef struct { PyObject *me_key; PyObject *me_value; } phx_ukey_entry;
typedef struct { PyObject *values[1]; } phx_dictvalues;

/* pycore_dict.h DK_UNICODE_ENTRIES */
static inline const phx_ukey_entry *
phx_ukey_entries(const phx_dictkeys *keys)
{ return (const phx_ukey_entry *)(keys->dk_indices + ((size_t)1 << keys->dk_log2_index_bytes));
}

/* d (an exact dict) is a combined table of str keys holding n entries, none deleted */
static inline int
phx_dict_is_filled_unicode(PyObject *d, Py_ssize_t n)
{ const PyDictObject *mp = (const PyDictObject *)d;
  const phx_dictkeys *k = (const phx_dictkeys *)mp->ma_keys;
  return mp->ma_values == NULL && k->dk_kind == PHX_DICT_KEYS_UNICODE && k->dk_nentries == n && mp->ma_used == n;
}
#endif

/* the template of the dicts of keys[0..n-1] (exact str, each once): a new
   reference, or NULL with the error set */
static inline PyObject *
phx_dict_template(PyObject *const *keys, Py_ssize_t n)
{ PyObject *t = PyDict_New();

  if ( t == NULL )
    return NULL;
  for(Py_ssize_t i = 0; i < n; i++)
    if ( !PyUnicode_CheckExact(keys[i]) || PyDict_SetItem(t, keys[i], Py_None) < 0 )
    { if ( !PyErr_Occurred() )
	PyErr_SetString(PyExc_TypeError, "phx_dict_template: the keys must be str");
      Py_DECREF(t);
      return NULL;
    }
  return t;
}

/* *out = the dict of tmpl's n keys (phx_dict_template's) to vals[0..n-1],
   in the keys' order: 1; 0, *out NULL and no error, when this is not a
   3.11 table of that shape (the caller makes the dict itself); -1 with the
   error set (no memory).  Python code can run only in PyDict_Copy, before
   anything is written: 3.11 may start a collection when it allocates a
   tracked object, and a collection runs finalizers (__del__, weakref
   callbacks); tmpl and vals must be held by the caller over it. */
static inline int
phx_dict_like(PyObject *tmpl, PyObject *const *vals, Py_ssize_t n, PyObject **out)
{ *out = NULL;
#if PHX_DICTLAYOUT
  PyObject *d;
  int gc = 0;

  if ( !PyDict_CheckExact(tmpl) || !phx_dict_is_filled_unicode(tmpl, n) )
    return 0;
  if ( (d = PyDict_Copy(tmpl)) == NULL )
    return -1;
  if ( !phx_dict_is_filled_unicode(d, n) )
  { Py_DECREF(d);
    return 0;
  }
  phx_ukey_entry *ent = (phx_ukey_entry *)phx_ukey_entries((const phx_dictkeys *)((PyDictObject *)d)->ma_keys);
  for(Py_ssize_t i = 0; i < n; i++)
  { PyObject *old = ent[i].me_value, *v = vals[i];
    ent[i].me_value = Py_NewRef(v);
    Py_DECREF(old);			/* the template's None */
    if ( PyObject_IS_GC(v) && (!PyTuple_CheckExact(v) || PyObject_GC_IsTracked(v)) )
      gc = 1;				/* as MAINTAIN_TRACKING tracks a dict given such a value */
  }
  if ( gc && !PyObject_GC_IsTracked(d) )
    PyObject_GC_Track(d);
  *out = d;
  return 1;
#else
  (void)tmpl; (void)vals; (void)n;
  return 0;
#endif
}

#endif /* PHX_DICTLAYOUT_H */
