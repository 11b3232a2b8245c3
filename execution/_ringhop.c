/*  execution/_ringhop.c: the execution level's hop of the lockstep ring in
    one call (docs/INTERFACES.md, "The lockstep ring").

    execution/service.py's `on_sensors` handler, for a `sensors` message
    that came one way on the ring, takes the navs attached to it (the
    previous tick's, handed over by the tactical level), hands the sensors
    to the level, makes the estimate after them, and sends the world's
    sonar on to the tactical level with that estimate attached and the
    actuators to pass on.  SensorsHop is that handler for the usual case,
    in C: the same calls of the level (on_nav through the handler's own
    take_attached_nav, on_sensors, estimate), the same dicts, the same
    message sent (bridge._oneway.send, else the sender's send_bytes).

      SensorsHop(fallback, level, phase, last_sensors_t, waiting_navs,
                 release_navs, take_attached_nav, service, send, defer)

    is called as the handler is, hop(msg, pending).  A message that is not
    the usual one (not one way, no ring open, not one message to pass on,
    an attached message other than a nav or an estimate_query, a nav for a
    tick whose sensors have not come, a gyro flagged invalid, a value of an
    unexpected type) goes to `fallback(msg, pending)`, the Python handler,
    before anything changed; so do all its refusals.  The Python handler is
    the reference (PHOENIX_RING_COMPILED=0; tests/test_oneway_compiled.py). */

#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <stddef.h>

/* the Python handler's tolerance on a nav's tick time, s (execution/service.py T_EPS_S) */
static double t_eps_s;
static int t_eps_set;
static PyObject *zero;			/* 0 */

static PyObject *s_oneway, *s_passed, *s_attached, *s_seq, *s_ring, *s_type, *s_t, *s_gyro_valid, *s_nav,
		*s_estimate_query, *s_on_sensors, *s_estimate, *s_actuators, *s_estimate_type, *s_phase, *s_name,
		*s_send_bytes;

typedef struct
{ PyObject_HEAD
  PyObject *fallback, *level, *phase, *last_t, *waiting, *release, *take_nav, *service, *send, *defer;
  vectorcallfunc vectorcall;
} Hop;

static void
Hop_dealloc(Hop *self)
{ PyObject_GC_UnTrack(self);
  Py_CLEAR(self->fallback); Py_CLEAR(self->level); Py_CLEAR(self->phase); Py_CLEAR(self->last_t);
  Py_CLEAR(self->waiting); Py_CLEAR(self->release); Py_CLEAR(self->take_nav); Py_CLEAR(self->service);
  Py_CLEAR(self->send); Py_CLEAR(self->defer);
  Py_TYPE(self)->tp_free((PyObject *)self);
}

static int
Hop_traverse(Hop *self, visitproc visit, void *arg)
{ Py_VISIT(self->fallback); Py_VISIT(self->level); Py_VISIT(self->phase); Py_VISIT(self->last_t);
  Py_VISIT(self->waiting); Py_VISIT(self->release); Py_VISIT(self->take_nav); Py_VISIT(self->service);
  Py_VISIT(self->send); Py_VISIT(self->defer);
  return 0;
}

static PyObject *
call_fallback(Hop *self, PyObject *msg, PyObject *pending)
{ PyObject *a[2] = { msg, pending };
  return PyObject_Vectorcall(self->fallback, a, 2, NULL);
}

/* what a usual call holds (strong references or NULL) */
typedef struct
{ PyObject *oneway, *passed, *attached, *seq, *ring, *gyro, *act, *est, *phase_name, *t, *out;
} Held;

static void
held_clear(Held *h)
{ Py_XDECREF(h->oneway); Py_XDECREF(h->passed); Py_XDECREF(h->attached); Py_XDECREF(h->seq);
  Py_XDECREF(h->ring); Py_XDECREF(h->gyro); Py_XDECREF(h->act); Py_XDECREF(h->est);
  Py_XDECREF(h->phase_name); Py_XDECREF(h->t); Py_XDECREF(h->out);
}

/* the checks of the Python handler's one-way branch, none of which changes
   anything: 1 usual (h filled), 0 not (the Python handler takes it) */
static int
usual(Hop *self, PyObject *msg, PyObject *pending, Held *h)
{ Py_ssize_t n;

  if ( !t_eps_set || !PyDict_CheckExact(msg) || !PyList_CheckExact(self->last_t) || PyList_GET_SIZE(self->last_t) != 1
       || !PyList_CheckExact(self->waiting) )
    return 0;
  if ( !(h->oneway = PyObject_GetAttr(pending, s_oneway)) || h->oneway != Py_True )
    return 0;
  if ( !(h->ring = PyObject_GetAttr(self->service, s_ring)) || h->ring == Py_None )
    return 0;
  if ( !(h->passed = PyObject_GetAttr(pending, s_passed))
       || !(PyList_CheckExact(h->passed) || PyTuple_CheckExact(h->passed))
       || PySequence_Fast_GET_SIZE(h->passed) != 1 )
    return 0;
  if ( !(h->attached = PyObject_GetAttr(pending, s_attached))
       || !(PyList_CheckExact(h->attached) || PyTuple_CheckExact(h->attached)) )
    return 0;
  if ( !(h->seq = PyObject_GetAttr(pending, s_seq)) || !PyLong_CheckExact(h->seq) )
    return 0;
  n = PySequence_Fast_GET_SIZE(h->attached);
  for(Py_ssize_t i = 0; i < n; i++)
  { PyObject *a = PySequence_Fast_GET_ITEM(h->attached, i), *at, *t, *t_last;
    if ( !PyDict_CheckExact(a) || !(at = PyDict_GetItemWithError(a, s_type)) || !PyUnicode_CheckExact(at) )
      return 0;
    if ( PyUnicode_Compare(at, s_estimate_query) == 0 )
      continue;
    if ( PyUnicode_Compare(at, s_nav) != 0 )
      return 0;
    /* a nav of a tick whose sensors came: att["t"] <= t_last + T_EPS_S */
    t = PyDict_GetItemWithError(a, s_t);
    t_last = PyList_GET_ITEM(self->last_t, 0);
    if ( !t || !PyFloat_CheckExact(t) || !PyFloat_CheckExact(t_last)
	 || PyFloat_AS_DOUBLE(t) > PyFloat_AS_DOUBLE(t_last) + t_eps_s )
      return 0;
  }
  if ( !(h->gyro = PyDict_GetItemWithError(msg, s_gyro_valid)) || h->gyro != Py_True )
  { h->gyro = NULL;
    return 0;
  }
  Py_INCREF(h->gyro);
  return 1;
}

static PyObject *
Hop_vectorcall(PyObject *callable, PyObject *const *args, size_t nargsf, PyObject *kwnames)
{ Hop *self = (Hop *)callable;
  PyObject *msg, *pending;
  Held h = { 0 };

  if ( PyVectorcall_NARGS(nargsf) != 2 || (kwnames && PyTuple_GET_SIZE(kwnames)) )
  { PyErr_SetString(PyExc_TypeError, "SensorsHop takes (msg, pending)");
    return NULL;
  }
  msg = args[0];
  pending = args[1];
  if ( !usual(self, msg, pending, &h) )
  { held_clear(&h);
    PyErr_Clear();
    return call_fallback(self, msg, pending);
  }
  /* the navs attached, in order, as the Python handler takes them */
  { Py_ssize_t n = PySequence_Fast_GET_SIZE(h.attached);
    for(Py_ssize_t i = 0; i < n; i++)
    { PyObject *a = PySequence_Fast_GET_ITEM(h.attached, i), *at, *r;
      int is_nav;
      Py_INCREF(a);
      at = PyDict_GetItemWithError(a, s_type);
      is_nav = at && PyUnicode_Check(at) && PyUnicode_Compare(at, s_nav) == 0;
      r = is_nav ? PyObject_CallOneArg(self->take_nav, a) : (PyErr_Occurred() ? NULL : Py_NewRef(Py_None));
      Py_DECREF(a);
      if ( !r )
	goto error;
      Py_DECREF(r);
    }
  }
  /* act = level.on_sensors(msg); act["type"] = "actuators"; act["phase"] = phase["name"] */
  if ( !(h.act = PyObject_CallMethodOneArg(self->level, s_on_sensors, msg)) )
    goto error;
  if ( PyObject_SetItem(h.act, s_type, s_actuators) < 0 || !(h.phase_name = PyObject_GetItem(self->phase, s_name))
       || PyObject_SetItem(h.act, s_phase, h.phase_name) < 0 )
    goto error;
  /* last_sensors_t[0] = msg["t"] */
  if ( !(h.t = PyObject_GetItem(msg, s_t)) || PyObject_SetItem(self->last_t, zero, h.t) < 0 )
    goto error;
  /* est = level.estimate(); est["type"] = "estimate" */
  if ( !(h.est = PyObject_CallMethodNoArgs(self->level, s_estimate)) || PyObject_SetItem(h.est, s_type, s_estimate_type) < 0 )
    goto error;
  /* ring.send_bytes(pending.passed[0], pending.seq, attach=[est], passed=[act]) */
  { PyObject *attach = PyList_New(1), *pass = PyList_New(1), *first = PySequence_Fast_GET_ITEM(h.passed, 0);
    if ( !attach || !pass )
    { Py_XDECREF(attach);
      Py_XDECREF(pass);
      goto error;
    }
    Py_INCREF(h.est);
    PyList_SET_ITEM(attach, 0, h.est);
    Py_INCREF(h.act);
    PyList_SET_ITEM(pass, 0, h.act);
    Py_INCREF(first);
    { PyObject *sa[5] = { h.ring, first, h.seq, attach, pass };
      if ( self->send != Py_None && PyBytes_CheckExact(first) )
	h.out = PyObject_Vectorcall(self->send, sa, 5, NULL);
      if ( !h.out && !PyErr_Occurred() )
	h.out = Py_NewRef(Py_NotImplemented);
      if ( h.out == Py_NotImplemented )	/* declined: the sender's own send_bytes */
      { Py_DECREF(h.out);
	h.out = PyObject_VectorcallMethod(s_send_bytes, sa, 5 | PY_VECTORCALL_ARGUMENTS_OFFSET, NULL);
      }
    }
    Py_DECREF(first);
    Py_DECREF(attach);
    Py_DECREF(pass);
    if ( !h.out )
      goto error;
  }
  /* held navs now due (none, the usual case) */
  if ( PyList_GET_SIZE(self->waiting) > 0 )
  { PyObject *r = PyObject_CallNoArgs(self->release);
    if ( !r )
      goto error;
    Py_DECREF(r);
  }
  held_clear(&h);
  return Py_NewRef(self->defer);

error:
  held_clear(&h);
  return NULL;
}

static PyObject *
Hop_new(PyTypeObject *type, PyObject *args, PyObject *kw)
{ static char *names[] = { "fallback", "level", "phase", "last_sensors_t", "waiting_navs", "release_navs",
			   "take_attached_nav", "service", "send", "defer", NULL };
  PyObject *o[10];
  Hop *self;

  if ( !PyArg_ParseTupleAndKeywords(args, kw, "OOOOOOOOOO:SensorsHop", names, &o[0], &o[1], &o[2], &o[3],
				    &o[4], &o[5], &o[6], &o[7], &o[8], &o[9]) )
    return NULL;
  if ( !(self = (Hop *)type->tp_alloc(type, 0)) )
    return NULL;
  PyObject **f[10] = { &self->fallback, &self->level, &self->phase, &self->last_t, &self->waiting,
		       &self->release, &self->take_nav, &self->service, &self->send, &self->defer };
  for(int i = 0; i < 10; i++)
    *f[i] = Py_NewRef(o[i]);
  self->vectorcall = Hop_vectorcall;
  return (PyObject *)self;
}

static PyTypeObject HopType = {
  PyVarObject_HEAD_INIT(NULL, 0)
  .tp_name = "execution._ringhop.SensorsHop",
  .tp_basicsize = sizeof(Hop),
  .tp_flags = Py_TPFLAGS_DEFAULT | Py_TPFLAGS_HAVE_GC | Py_TPFLAGS_HAVE_VECTORCALL,
  .tp_doc = "The execution level's sensors handler on the lockstep ring, compiled (see execution/_ringhop.c).",
  .tp_new = Hop_new,
  .tp_dealloc = (destructor)Hop_dealloc,
  .tp_traverse = (traverseproc)Hop_traverse,
  .tp_vectorcall_offset = offsetof(Hop, vectorcall),
  .tp_call = PyVectorcall_Call,
};

static PyObject *
set_t_eps(PyObject *self, PyObject *arg)
{ double v = PyFloat_AsDouble(arg);
  (void)self;
  if ( v == -1.0 && PyErr_Occurred() )
    return NULL;
  t_eps_s = v;
  t_eps_set = 1;
  Py_RETURN_NONE;
}

static PyMethodDef methods[] = {
  {"set_t_eps", set_t_eps, METH_O, "set_t_eps(s): execution/service.py's T_EPS_S, s"},
  {NULL, NULL, 0, NULL}
};

static struct PyModuleDef module = {
  PyModuleDef_HEAD_INIT, "_ringhop", "The execution level's hop of the lockstep ring in one call.", -1, methods,
  NULL, NULL, NULL, NULL
};

PyMODINIT_FUNC
PyInit__ringhop(void)
{ struct { PyObject **p; const char *s; } in[] = {
    { &s_oneway, "oneway" }, { &s_passed, "passed" }, { &s_attached, "attached" }, { &s_seq, "seq" },
    { &s_ring, "ring" }, { &s_type, "type" }, { &s_t, "t" }, { &s_gyro_valid, "gyro_valid" }, { &s_nav, "nav" },
    { &s_estimate_query, "estimate_query" }, { &s_on_sensors, "on_sensors" }, { &s_estimate, "estimate" },
    { &s_actuators, "actuators" }, { &s_estimate_type, "estimate" }, { &s_phase, "phase" }, { &s_name, "name" },
    { &s_send_bytes, "send_bytes" } };
  PyObject *m;

  for(size_t i = 0; i < sizeof in / sizeof in[0]; i++)
    if ( !*in[i].p && !(*in[i].p = PyUnicode_InternFromString(in[i].s)) )
      return NULL;
  if ( !zero && !(zero = PyLong_FromLong(0)) )
    return NULL;
  if ( PyType_Ready(&HopType) < 0 || !(m = PyModule_Create(&module)) )
    return NULL;
  Py_INCREF(&HopType);
  if ( PyModule_AddObject(m, "SensorsHop", (PyObject *)&HopType) < 0 )
  { Py_DECREF(&HopType);
    Py_DECREF(m);
    return NULL;
  }
  return m;
}
