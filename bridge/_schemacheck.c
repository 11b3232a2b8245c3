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

#include "../common/_dictwalk.h"
#include "_schemacheck_api.h"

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

/* -- learned layouts -------------------------------------------------------

   Most messages of a type are made the same way every time (a compiled
   level fills a template dict; a Python dict display), so their keys come
   in the same order, as the same (interned) objects.  accept_spec learns,
   from the first message of a spec that accept() takes, its keys in order
   and the check each key's value gets; a later message with exactly that
   many keys, the same key objects in the same places, is then checked in
   one pass over the dict, without a lookup per field.  Same keys in the
   same places is the same key set as a message that accept() took, so the
   answer is accept()'s: each value gets the very check accept() gives it
   (a miss anywhere, key or value, asks accept() itself).  Counts in
   docs/PERFORMANCE.md 16.fused. */

enum { K_SKIP, K_SEQ, K_FLOAT, K_INT, K_BOOL, K_STR, K_ENUM, K_LIST };

typedef struct
{ PyObject *spec;			/* the spec tuple (strong reference) */
  Py_ssize_t n, max_string, max_list;
  PyObject **keys;			/* n keys, in order (strong references) */
  unsigned char *kind;			/* K_* of each */
  PyObject **set;			/* the enum's frozenset, or NULL (borrowed from spec) */
  PyObject **member;			/* an enum's str last found in its set, or NULL (strong references) */
} Layout;

/* specs with a layout: one per message type for the checks of the messages
   the levels make (bridge.schema._FAST) and one per type for those decoded
   from the wire (bridge.oneway.FAST_RECEIVED), 62 with today's schema; a
   spec beyond it is checked by accept alone (the same answers, slower).
   Exported as the module's N_LAYOUTS. */
#define N_LAYOUTS 128
static Layout layouts[N_LAYOUTS];
static int n_layouts;

static PyObject *type_key;		/* "type", interned at import */

static Layout *
layout_of(PyObject *spec)
{ for(int i = 0; i < n_layouts; i++)
    if ( layouts[i].spec == spec )
      return &layouts[i];
  return NULL;
}

/* the kind of field `key` in spec (K_SKIP for "type"); -1 when not declared */
static int
kind_in_spec(PyObject *spec, PyObject *key, PyObject **set)
{ static const int tuple_kind[] = { -1, -1, K_FLOAT, K_INT, K_BOOL, K_STR, -1, K_ENUM, K_LIST };
  int eq;

  *set = NULL;
  if ( (eq = PyObject_RichCompareBool(key, type_key, Py_EQ)) != 0 )
    return eq < 0 ? -2 : K_SKIP;
  if ( (eq = PyObject_RichCompareBool(key, seq_key, Py_EQ)) != 0 )
    return eq < 0 ? -2 : K_SEQ;
  for(int t = 2; t <= 8; t++)
  { PyObject *names = PyTuple_GET_ITEM(spec, t - 1);	/* spec = accept's args after msg */
    if ( tuple_kind[t] < 0 || !PyTuple_Check(names) )
      continue;
    for(Py_ssize_t i = 0; i < PyTuple_GET_SIZE(names); i++)
    { PyObject *name = PyTuple_GET_ITEM(names, i);
      if ( t == 7 )			/* enums: (name, frozenset) */
      { if ( !PyTuple_Check(name) || PyTuple_GET_SIZE(name) != 2 )
	  return -1;
	*set = PyTuple_GET_ITEM(name, 1);
	name = PyTuple_GET_ITEM(name, 0);
      }
      if ( (eq = PyObject_RichCompareBool(key, name, Py_EQ)) != 0 )
	return eq < 0 ? -2 : tuple_kind[t];
    }
  }
  *set = NULL;
  return -1;
}

/* 1: every element of the frozenset s is an exact str, so that an exact
   str's look-up in it compares str with str alone: it runs no Python code
   (an element's __eq__ could change the message under the walks, which
   read its table in place) and gives the same answer every time (the
   walk's member kept by identity) */
static int
plain_str_set(PyObject *s)
{ Py_ssize_t pos = 0;
  PyObject *x;
  Py_hash_t h;

  if ( s == NULL || !PyAnySet_Check(s) )
    return 0;
  while ( _PySet_NextEntry(s, &pos, &x, &h) )
  { if ( !PyUnicode_CheckExact(x) )
      return 0;
  }
  return 1;
}

/* learn msg's layout for spec (msg was accepted); quietly nothing when the
   table is full or something is odd (an enum's set not of exact str alone:
   plain_str_set) */
static void
learn(PyObject *msg, PyObject *spec)
{ Py_ssize_t n = PyDict_GET_SIZE(msg), pos = 0, i = 0;
  PyObject *k, *v;
  Layout L;

  if ( n_layouts >= N_LAYOUTS || layout_of(spec) != NULL )
    return;
  L.spec = spec;
  L.n = n;
  L.max_string = PyLong_AsSsize_t(PyTuple_GET_ITEM(spec, 5));
  L.max_list = PyLong_AsSsize_t(PyTuple_GET_ITEM(spec, 8));
  L.keys = PyMem_Calloc(n ? n : 1, sizeof(PyObject *));
  L.kind = PyMem_Calloc(n ? n : 1, 1);
  L.set = PyMem_Calloc(n ? n : 1, sizeof(PyObject *));
  L.member = PyMem_Calloc(n ? n : 1, sizeof(PyObject *));
  if ( PyErr_Occurred() || !L.keys || !L.kind || !L.set || !L.member )
    goto fail;
  while ( PyDict_Next(msg, &pos, &k, &v) )
  { int kd;
    if ( i >= n || !PyUnicode_CheckExact(k) || (kd = kind_in_spec(spec, k, &L.set[i])) < 0 ||
	 (kd == K_ENUM && !plain_str_set(L.set[i])) )
      goto fail;
    L.kind[i] = (unsigned char)kd;
    L.keys[i++] = k;
  }
  if ( i != n )
    goto fail;
  for(i = 0; i < n; i++)
    Py_INCREF(L.keys[i]);
  Py_INCREF(spec);
  layouts[n_layouts++] = L;
  return;
fail:
  PyErr_Clear();
  PyMem_Free(L.keys);
  PyMem_Free(L.kind);
  PyMem_Free(L.set);
  PyMem_Free(L.member);
}

/* 1: v passes the check of L's field i; 0: ask accept() (inlined in the
   walks: a call a field was about a third of their cost) */
static inline __attribute__((always_inline)) int
value_accepted(Layout *L, Py_ssize_t i, PyObject *v)
{ switch(L->kind[i])
  { case K_SKIP:
      break;
    case K_SEQ:
    { int overflow;
      long long x;
      if ( !PyLong_CheckExact(v) )
        return 0;
      x = PyLong_AsLongLongAndOverflow(v, &overflow);
      if ( !(overflow > 0 || (overflow == 0 && x >= 0)) )
        return 0;
      break;
    }
    case K_FLOAT:
      if ( !finite_float(v) )
        return 0;
      break;
    case K_INT:
      if ( !PyLong_CheckExact(v) )
        return 0;
      break;
    case K_BOOL:
      if ( !PyBool_Check(v) )
        return 0;
      break;
    case K_STR:
      if ( !PyUnicode_CheckExact(v) || PyUnicode_GET_LENGTH(v) > L->max_string )
        return 0;
      break;
    case K_ENUM:			/* the same str as last time is in the same frozenset */
    { int in;
      if ( v == L->member[i] )
        break;
      if ( !PyUnicode_CheckExact(v) || (in = PySet_Contains(L->set[i], v)) != 1 )
      { PyErr_Clear();
        return 0;
      }
      Py_XSETREF(L->member[i], Py_NewRef(v));
      break;
    }
    case K_LIST:
    { Py_ssize_t m;
      if ( !PyList_CheckExact(v) || (m = PyList_GET_SIZE(v)) > L->max_list )
        return 0;
      for(Py_ssize_t j = 0; j < m; j++)
        if ( !finite_float(PyList_GET_ITEM(v, j)) )
          return 0;
      break;
    }
    default:
      return 0;
  }
  return 1;
}

/* 1: msg has L's layout and every value passes its check; 0: ask accept().
   The pairs are read as the dict's entries where it has that shape
   (common/_dictwalk.h), else with PyDict_Next: the same pairs in the same
   order. */
static int
layout_accepts(Layout *L, PyObject *msg)
{ Py_ssize_t pos = 0, i = 0, n = L->n;
  PyObject *k, *v;
  PyObject **e;
  int stride;

  if ( PyDict_GET_SIZE(msg) != n )
    return 0;
  if ( (e = phx_dict_pairs(msg, n, &stride)) != NULL )
  { for(i = 0; i < n; i++, e += stride)
    { if ( e[0] != L->keys[i] || !value_accepted(L, i, e[1]) )
	return 0;
    }
    return 1;
  }
  while ( PyDict_Next(msg, &pos, &k, &v) )
  { if ( i >= n || k != L->keys[i] || !value_accepted(L, i, v) )
      return 0;
    i++;
  }
  return i == n;
}

/* accept_spec(msg, spec) as C: 1 True, 0 False, -1 with an error (its
   TypeError included); the module's C_ACCEPT capsule points to it, for a
   compiled caller (engine/_fused.c) that would call accept_spec */
static int
accept_spec_c(PyObject *msg, PyObject *spec)
{ PyObject *all[10], *res;
  int b;

  if ( !PyTuple_CheckExact(spec) || PyTuple_GET_SIZE(spec) != 9 )
  { PyErr_SetString(PyExc_TypeError, "accept_spec() takes a message and a tuple of accept()'s 9 other arguments");
    return -1;
  }
  if ( PyDict_CheckExact(msg) )
  { Layout *L = layout_of(spec);
    if ( L != NULL && layout_accepts(L, msg) )
      return 1;
  }
  all[0] = msg;
  for(Py_ssize_t i = 0; i < 9; i++)
    all[i + 1] = PyTuple_GET_ITEM(spec, i);
  if ( (res = accept(NULL, all, 10)) == NULL )
    return -1;
  b = res == Py_True;
  Py_DECREF(res);
  if ( b )
    learn(msg, spec);
  return b;
}

static const phx_schema_api C_ACCEPT = { accept_spec_c };

/* accept_spec(msg, spec): accept(msg, *spec) without building the call's
   argument tuple in Python (bridge.schema keeps one spec tuple per type),
   through spec's learned layout when msg has it */
static PyObject *
accept_spec(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{ int b;

  (void)self;
  if ( nargs != 2 )
  { PyErr_SetString(PyExc_TypeError, "accept_spec() takes a message and a tuple of accept()'s 9 other arguments");
    return NULL;
  }
  if ( (b = accept_spec_c(args[0], args[1])) < 0 )
    return NULL;
  return PyBool_FromLong(b);
}

/* learned_layouts() -> list: the specs that have a learned layout (tests) */
static PyObject *
learned_layouts(PyObject *self, PyObject *unused)
{ PyObject *out = PyList_New(n_layouts);
  (void)self; (void)unused;
  if ( out == NULL )
    return NULL;
  for(int i = 0; i < n_layouts; i++)
    PyList_SET_ITEM(out, i, Py_NewRef(layouts[i].spec));
  return out;
}

static PyMethodDef methods[] =
{ { "accept", (PyCFunction)(void(*)(void))accept, METH_FASTCALL,
    "accept(msg, n_keys, floats, ints, bools, strings, max_string, enums, lists, max_list) -> bool\n\n"
    "True when msg conforms to the schema as it is (see bridge/_schemacheck.c)." },
  { "accept_spec", (PyCFunction)(void(*)(void))accept_spec, METH_FASTCALL,
    "accept_spec(msg, spec) -> bool: accept(msg, *spec) (through a learned layout, see bridge/_schemacheck.c)." },
  { "learned_layouts", learned_layouts, METH_NOARGS,
    "learned_layouts() -> list: the specs accept_spec has learned a layout of." },
  { NULL, NULL, 0, NULL }
};

static struct PyModuleDef module =
{ PyModuleDef_HEAD_INIT, "bridge._schemacheck",
  "The schema's fast check of one message, compiled (see bridge/_schemacheck.c, bridge.schema).",
  -1, methods, NULL, NULL, NULL, NULL
};

PyMODINIT_FUNC
PyInit__schemacheck(void)
{ if ( !(seq_key = PyUnicode_InternFromString("seq")) || !(type_key = PyUnicode_InternFromString("type")) )
    return NULL;
  PyObject *m = PyModule_Create(&module);
  if ( m != NULL && PyModule_AddIntConstant(m, "N_LAYOUTS", N_LAYOUTS) < 0 )
    Py_CLEAR(m);
  if ( m != NULL )
  { PyObject *cap = PyCapsule_New((void *)&C_ACCEPT, PHX_SCHEMA_API_NAME, NULL);
    if ( cap == NULL || PyModule_AddObject(m, "C_ACCEPT", cap) < 0 )
    { Py_XDECREF(cap);
      Py_CLEAR(m);
    }
  }
  return m;
}
