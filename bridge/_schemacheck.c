/*  bridge/_schemacheck.c: the schema's fast check of one message, compiled.

    bridge.schema.validate checks a message field by field in Python, a cost
    that grows with the fields (actuators has 19), and a lockstep tick
    validates 8 to 10 messages (each is checked where it is sent and where it
    is received); the instruction counts before and after this file are in
    docs/PERFORMANCE.md section 9.  This is the common case in C: does the
    message conform *as it is*, with nothing to normalise?  True: validate
    returns it.  False: validate runs its field-by-field checks, which accept
    it after normalising (an int in a float field) or name what is wrong, so
    every error message stays the Python one (bridge/schema.py).

    accept(msg, n_keys, floats, ints, bools, strings, max_string, enums,
           lists, max_list) -> bool

      msg        the message, a dict (anything else: False); its "seq" must
                 be a non-negative int (its "type" the caller has looked up)
      n_keys     number of keys it must have (fields + type + seq)
      floats     tuple of field names that must hold a finite float
      ints       ... an int (not a bool)
      bools      ... a bool
      strings    ... a str of at most max_string characters
      enums      tuple of (name, frozenset of str): a str in the set
      lists      tuple of names that must hold a list of at most max_list
                 finite floats

    Exact types only (PyFloat_CheckExact etc.), as the Python checks use
    ``type(v) is float``.  Nothing is evaluated; a key that is missing makes
    the answer False.
*/

#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>

static int
finite_float(PyObject *v)
{ return PyFloat_CheckExact(v) && isfinite(PyFloat_AS_DOUBLE(v));
}

/* every name of the tuple `names` is a key of `msg` whose value passes `ok` */
static int
all_fields(PyObject *msg, PyObject *names, int (*ok)(PyObject *))
{ Py_ssize_t n = PyTuple_GET_SIZE(names);

  for(Py_ssize_t i = 0; i < n; i++)
  { PyObject *v = PyDict_GetItemWithError(msg, PyTuple_GET_ITEM(names, i));

    if ( !v || !ok(v) )
      return 0;
  }
  return 1;
}

static int is_int(PyObject *v)  { return PyLong_CheckExact(v); }

static PyObject *seq_key;		/* "seq", interned at import */

static int
valid_seq(PyObject *msg)
{ PyObject *v = PyDict_GetItemWithError(msg, seq_key);
  int overflow;
  long long x;

  if ( !v || !PyLong_CheckExact(v) )
    return 0;
  x = PyLong_AsLongLongAndOverflow(v, &overflow);
  return overflow > 0 || (overflow == 0 && x >= 0);
}
static int is_bool(PyObject *v) { return PyBool_Check(v); }

static PyObject *
accept(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{ PyObject *msg, *floats, *ints, *bools, *strings, *enums, *lists;
  Py_ssize_t n_keys, max_string, max_list;

  (void)self;
  if ( nargs != 10 )
  { PyErr_Format(PyExc_TypeError, "accept() takes 10 arguments, got %zd", nargs);
    return NULL;
  }
  msg = args[0];
  floats = args[2]; ints = args[3]; bools = args[4]; strings = args[5];
  enums = args[7]; lists = args[8];
  if ( !PyTuple_Check(floats) || !PyTuple_Check(ints) || !PyTuple_Check(bools) ||
       !PyTuple_Check(strings) || !PyTuple_Check(enums) || !PyTuple_Check(lists) )
  { PyErr_SetString(PyExc_TypeError, "accept(): the field-name arguments must be tuples");
    return NULL;
  }
  n_keys = PyLong_AsSsize_t(args[1]);
  max_string = PyLong_AsSsize_t(args[6]);
  max_list = PyLong_AsSsize_t(args[9]);
  if ( PyErr_Occurred() )
    return NULL;

  if ( !PyDict_CheckExact(msg) || PyDict_GET_SIZE(msg) != n_keys )
    Py_RETURN_FALSE;
  if ( !valid_seq(msg) ||
       !all_fields(msg, floats, finite_float) ||
       !all_fields(msg, ints, is_int) ||
       !all_fields(msg, bools, is_bool) )
    goto no;

  for(Py_ssize_t i = 0; i < PyTuple_GET_SIZE(strings); i++)
  { PyObject *v = PyDict_GetItemWithError(msg, PyTuple_GET_ITEM(strings, i));

    if ( !v || !PyUnicode_CheckExact(v) || PyUnicode_GET_LENGTH(v) > max_string )
      goto no;
  }
  for(Py_ssize_t i = 0; i < PyTuple_GET_SIZE(enums); i++)
  { PyObject *e = PyTuple_GET_ITEM(enums, i);
    PyObject *v;
    int in;

    if ( !PyTuple_Check(e) || PyTuple_GET_SIZE(e) != 2 || !PyFrozenSet_Check(PyTuple_GET_ITEM(e, 1)) )
    { PyErr_SetString(PyExc_TypeError, "accept(): enums must be (name, frozenset) pairs");
      return NULL;
    }
    v = PyDict_GetItemWithError(msg, PyTuple_GET_ITEM(e, 0));
    if ( !v || !PyUnicode_CheckExact(v) )
      goto no;
    if ( (in = PySet_Contains(PyTuple_GET_ITEM(e, 1), v)) < 0 )
      return NULL;
    if ( !in )
      goto no;
  }
  for(Py_ssize_t i = 0; i < PyTuple_GET_SIZE(lists); i++)
  { PyObject *v = PyDict_GetItemWithError(msg, PyTuple_GET_ITEM(lists, i));
    Py_ssize_t n;

    if ( !v || !PyList_CheckExact(v) || (n = PyList_GET_SIZE(v)) > max_list )
      goto no;
    for(Py_ssize_t j = 0; j < n; j++)
    { if ( !finite_float(PyList_GET_ITEM(v, j)) )
	goto no;
    }
  }
  Py_RETURN_TRUE;

no:
  if ( PyErr_Occurred() )		/* a key's hash failed: not ours to hide */
    return NULL;
  Py_RETURN_FALSE;
}

/* accept_spec(msg, spec): accept(msg, *spec) without building the call's
   argument tuple in Python (bridge.schema keeps one spec tuple per type) */
static PyObject *
accept_spec(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{ PyObject *all[10];

  if ( nargs != 2 || !PyTuple_CheckExact(args[1]) || PyTuple_GET_SIZE(args[1]) != 9 )
  { PyErr_SetString(PyExc_TypeError, "accept_spec() takes a message and a tuple of accept()'s 9 other arguments");
    return NULL;
  }
  all[0] = args[0];
  for(Py_ssize_t i = 0; i < 9; i++)
    all[i + 1] = PyTuple_GET_ITEM(args[1], i);
  return accept(self, all, 10);
}

static PyMethodDef methods[] =
{ { "accept", (PyCFunction)(void(*)(void))accept, METH_FASTCALL,
    "accept(msg, n_keys, floats, ints, bools, strings, max_string, enums, lists, max_list) -> bool\n\n"
    "True when msg conforms to the schema as it is (see bridge/_schemacheck.c)." },
  { "accept_spec", (PyCFunction)(void(*)(void))accept_spec, METH_FASTCALL,
    "accept_spec(msg, spec) -> bool: accept(msg, *spec)." },
  { NULL, NULL, 0, NULL }
};

static struct PyModuleDef module =
{ PyModuleDef_HEAD_INIT, "bridge._schemacheck",
  "The schema's fast check of one message, compiled (see bridge/_schemacheck.c, bridge.schema).",
  -1, methods, NULL, NULL, NULL, NULL
};

PyMODINIT_FUNC
PyInit__schemacheck(void)
{ if ( !(seq_key = PyUnicode_InternFromString("seq")) )
    return NULL;
  return PyModule_Create(&module);
}
