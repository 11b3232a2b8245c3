/*  execution/_ringturn.c: the execution service's usual `sensors` turn on the
    lockstep ring, compiled.

    On the ring (docs/INTERFACES.md, "The lockstep ring") the world's sensors
    come one way, with the sonar to pass on and, on some ticks, the nav the
    tactical level handed over with the previous tick.  The service's handler
    (execution/service.py serve_level, on_sensors: the reference) then takes
    the nav (take_attached_nav), the sensors (ExecutionLevel.on_sensors), sets
    the actuators' type and phase, makes the estimate and sends the sonar on
    with both (bridge.client.Sender.send_bytes, bridge.oneway.send).  A
    SensorsTurn does the same calls in the same order, with the same
    arguments, without the handler's and send_bytes' Python frames; the
    level's methods are called as methods (a replaced one is called), and so
    is the ring's send_bytes unless it is Sender's own, whose lines (the
    compiled send, else send_bytes_python) are then made here.

    Anything unusual is handed to the Python handler, before anything
    changed: a Pending that is not bridge.service's or not one way, no ring
    open, other than one message passed (as bytes), attached messages other
    than none or one nav (an estimate_query, two navs), a nav that is not for
    a tick already sensed (the Python handler raises its error), no nav and
    gyro_valid not True (the handler makes the message it stands for), held
    navs waiting, a message or nav that is not an exact dict, a time that is
    not a float.  With a nav, gyro_valid is read after the nav is taken, as
    the handler reads it (what the taking did to the message is met), and a
    false one made into the NaNs it stands for here.  After the first
    change (the nav taken, or the sensors) an
    exception goes up as the handler's would (its refusal or internal error
    is dispatch's, bridge/_oneway.c); the traceback of an internal error
    then starts at the level's frame, one frame below the Python handler's.

    The service installs it when the world opens the ring (serve_level's
    `ring` handler), so the in-process engine, which has no ring, keeps the
    Python handler (engine/fused.py finds it there).  PHOENIX_RING_COMPILED=0
    keeps the Python handler (execution/service.py).  Counts:
    docs/PERFORMANCE.md 21.xring. */

#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include "../bridge/_service_capi.h"

typedef struct
{ PyObject_HEAD
  vectorcallfunc vectorcall;
  PyObject *py;				/* serve_level's on_sensors: every unusual turn */
  PyObject *svc, *level;
  PyObject *phase;			/* {"name": the phase of the last nav} */
  PyObject *last_t;			/* [time of the last sensors handled] */
  PyObject *waiting;			/* the navs held for their tick's sensors */
  PyObject *release;			/* serve_level's release_navs */
  PyObject *defer;			/* bridge.service.DEFER */
  PyObject *pending_type;		/* bridge.service.Pending */
  PyObject *send_bytes;			/* bridge.client.Sender.send_bytes (the function) */
  PyObject *oneway;			/* the module bridge.oneway (its `send`, read each turn) */
  double t_eps;				/* execution.service.T_EPS_S */
  Py_ssize_t poff[P_SLOTS];		/* Pending's slots, or pslots 0: every turn in Python */
  int pslots;
} Turn;

static PyObject *s_ring, *s_type, *s_t, *s_gyro_valid, *s_name, *s_phase, *s_send_bytes, *s_send,
		*s_send_bytes_python, *s_on_sensors, *s_on_nav, *s_estimate, *s_reply, *s_attach, *s_passed,
		*s_nan, *s_psi, *s_r, *v_nav, *v_actuators, *v_estimate, *v_empty, *k_reply, *k_attach,
		*k_attach_passed, *k_psi_r, *zero, *math;

#define SLOT(p, i) (*(PyObject **)((char *)(p) + self->poff[i]))

/* an exact dict's item (borrowed), or NULL, no exception set (str keys: no Python code) */
static PyObject *
item(PyObject *d, PyObject *k)
{ PyObject *v = PyDict_GetItemWithError(d, k);
  if ( !v )
    PyErr_Clear();
  return v;
}

/* a str that is the interned `w`, or equal to it */
static int
is_text(PyObject *s, PyObject *w)
{ return s == w || (s && PyUnicode_CheckExact(s) && PyUnicode_Compare(s, w) == 0);
}

static PyObject *slot(Turn *self, PyObject *pending, int i);

/* the sensors an invalid gyro stands for: dict(msg, psi=math.nan, r=math.nan),
   the handler's line (a new reference, or NULL with the error set) */
static PyObject *
gyro_nans(PyObject *msg)
{ PyObject *a[3] = { msg, NULL, NULL }, *r = NULL;

  if ( (a[1] = PyObject_GetAttr(math, s_nan)) && (a[2] = PyObject_GetAttr(math, s_nan)) )
    r = PyObject_Vectorcall((PyObject *)&PyDict_Type, a, 1, k_psi_r);
  Py_XDECREF(a[2]);
  Py_XDECREF(a[1]);
  return r;
}

/* the ring's send of the sonar on, in the handler's order:
   svc.ring.send_bytes(pending.passed[0], pending.seq, attach=[est],
   passed=[act]); Sender.send_bytes' own lines when it is that method */
static int
send_on(Turn *self, PyObject *pending, PyObject *est, PyObject *act)
{ PyObject *ring = NULL, *m = NULL, *attach = NULL, *passed = NULL, *r = NULL, *send = NULL;
  PyObject *data = NULL, *seq = NULL, *o;
  int rc = -1, unbound;

  if ( !(ring = PyObject_GetAttr(self->svc, s_ring)) )
    goto out;
  /* ring.send_bytes, without its bound method when it is the class's function */
  unbound = _PyObject_GetMethod(ring, s_send_bytes, &m);
  if ( !m || !(o = slot(self, pending, P_PASSED)) || !(data = PySequence_GetItem(o, 0)) )
    goto out;
  if ( !(seq = Py_XNewRef(slot(self, pending, P_SEQ))) || !(attach = PyList_New(1))
       || !(passed = PyList_New(1)) )
    goto out;
  PyList_SET_ITEM(attach, 0, Py_NewRef(est));
  PyList_SET_ITEM(passed, 0, Py_NewRef(act));
  if ( unbound && m == self->send_bytes )
  { /* Sender.send_bytes: the compiled send, unless it declines: send_bytes_python */
    if ( !(send = PyObject_GetAttr(self->oneway, s_send)) )
      goto out;
    if ( send != Py_None && PyBytes_CheckExact(data) )
    { PyObject *a[5] = { ring, data, seq, attach, passed };
      if ( !(r = PyObject_Vectorcall(send, a, 5, NULL)) )
	goto out;
      if ( r != Py_NotImplemented )
      { rc = 0;
	goto out;
      }
      Py_CLEAR(r);
    }
    { PyObject *a[5] = { ring, data, seq, attach, passed };
      r = PyObject_VectorcallMethod(s_send_bytes_python, a, 5 | PY_VECTORCALL_ARGUMENTS_OFFSET, NULL);
    }
  } else
  { /* another send_bytes: called as the handler calls it */
    PyObject *a[6] = { NULL, ring, data, seq, attach, passed };
    r = unbound ? PyObject_Vectorcall(m, a + 1, 3, k_attach_passed)
		: PyObject_Vectorcall(m, a + 2, 2 | PY_VECTORCALL_ARGUMENTS_OFFSET, k_attach_passed);
  }
  rc = r ? 0 : -1;
out:
  Py_XDECREF(seq);
  Py_XDECREF(data);
  Py_XDECREF(r);
  Py_XDECREF(send);
  Py_XDECREF(passed);
  Py_XDECREF(attach);
  Py_XDECREF(m);
  Py_XDECREF(ring);
  return rc;
}

/* pending's slot i (borrowed), or NULL with AttributeError as the slot's read raises */
static PyObject *
slot(Turn *self, PyObject *pending, int i)
{ PyObject *v = SLOT(pending, i);
  if ( !v )
    PyErr_Format(PyExc_AttributeError, "'%s' object has no attribute '%s'", Py_TYPE(pending)->tp_name,
		 svc_pending_name(i));
  return v;
}

static PyObject *
turn_call(PyObject *op, PyObject *const *args, size_t nargsf, PyObject *kwnames)
{ Turn *self = (Turn *)op;
  Py_ssize_t nargs = PyVectorcall_NARGS(nargsf);
  PyObject *msg, *pending, *attached, *passed, *ring, *att = NULL, *ph = NULL, *o;
  PyObject *act = NULL, *est = NULL, *v = NULL, *res = NULL;
  int t;

  if ( nargs != 2 || kwnames || !self->pslots )
    goto python;
  msg = args[0];
  pending = args[1];
  if ( Py_TYPE(pending) != (PyTypeObject *)self->pending_type || SLOT(pending, P_ONEWAY) != Py_True
       || !PyDict_CheckExact(msg) )
    goto python;
  /* the handler's checks, none of which changes anything */
  if ( !(ring = PyObject_GetAttr(self->svc, s_ring)) )
  { PyErr_Clear();
    goto python;
  }
  Py_DECREF(ring);			/* only whether there is one: read again to send */
  if ( ring == Py_None )
    goto python;
  passed = SLOT(pending, P_PASSED);
  attached = SLOT(pending, P_ATTACHED);
  if ( !passed || !(PyList_CheckExact(passed) || PyTuple_CheckExact(passed))
       || PySequence_Fast_GET_SIZE(passed) != 1 || !PyBytes_CheckExact(PySequence_Fast_GET_ITEM(passed, 0))
       || !attached || !(PyList_CheckExact(attached) || PyTuple_CheckExact(attached))
       || PySequence_Fast_GET_SIZE(attached) > 1 )
    goto python;
  if ( PySequence_Fast_GET_SIZE(attached) == 1 )
  { /* one nav, for a tick already sensed (else the handler raises); held:
       a key's comparison in a lookup may change the list */
    PyObject *at, *tl;
    att = Py_NewRef(PySequence_Fast_GET_ITEM(attached, 0));
    if ( !PyDict_CheckExact(att) || !is_text(item(att, s_type), v_nav) )
      goto python_att;
    at = item(att, s_t);
    if ( !at || !PyFloat_CheckExact(at) || !PyList_CheckExact(self->last_t) || PyList_GET_SIZE(self->last_t) < 1
	 || !PyFloat_CheckExact(tl = PyList_GET_ITEM(self->last_t, 0))
	 || PyFloat_AS_DOUBLE(at) > PyFloat_AS_DOUBLE(tl) + self->t_eps )
      goto python_att;
  }
  /* the gyro's flag here when no nav is taken first (else after it, below) */
  if ( (!att && item(msg, s_gyro_valid) != Py_True) || !PyList_CheckExact(self->waiting)
       || PyList_GET_SIZE(self->waiting) )
    goto python_att;

  Py_INCREF(msg);			/* held: the level's calls may run any code */
  Py_INCREF(pending);
  /* from here on the handler's lines: the nav taken (take_attached_nav: not answered) */
  if ( att )
  { /* msg.get("phase", ""): what the lookup raises, raised */
    if ( !(ph = Py_XNewRef(PyDict_GetItemWithError(att, s_phase))) && PyErr_Occurred() )
      goto done;
    if ( PyObject_SetItem(self->phase, s_name, ph ? ph : v_empty) < 0 )
      goto done;
    PyObject *a[3] = { self->level, att, Py_False };
    if ( !(v = PyObject_VectorcallMethod(s_on_nav, a, 2 | PY_VECTORCALL_ARGUMENTS_OFFSET, k_reply)) )
      goto done;
    Py_CLEAR(v);
    /* `if not msg["gyro_valid"]`: the sensors it stands for */
    if ( !(v = PyObject_GetItem(msg, s_gyro_valid)) || (t = PyObject_IsTrue(v)) < 0 )
      goto done;
    Py_CLEAR(v);
    if ( !t )
    { if ( !(v = gyro_nans(msg)) )
	goto done;
      Py_SETREF(msg, v);		/* held as the message was */
      v = NULL;
    }
  }
  /* the sensors; the actuators' type and phase; the time handled */
  { PyObject *a[2] = { self->level, msg };
    if ( !(act = PyObject_VectorcallMethod(s_on_sensors, a, 2 | PY_VECTORCALL_ARGUMENTS_OFFSET, NULL)) )
      goto done;
  }
  if ( PyObject_SetItem(act, s_type, v_actuators) < 0 || !(v = PyObject_GetItem(self->phase, s_name))
       || PyObject_SetItem(act, s_phase, v) < 0 )
    goto done;
  Py_CLEAR(v);
  if ( !(v = PyObject_GetItem(msg, s_t)) || PyObject_SetItem(self->last_t, zero, v) < 0 )
    goto done;
  Py_CLEAR(v);
  /* `if pending.oneway or query` (no query here) */
  if ( !(o = slot(self, pending, P_ONEWAY)) || (t = PyObject_IsTrue(o)) < 0 )
    goto done;
  if ( !t )
  { PyObject *a[3] = { self->svc, pending, act };
    if ( !(v = PyObject_VectorcallMethod(s_reply, a, 3 | PY_VECTORCALL_ARGUMENTS_OFFSET, NULL)) )
      goto done;
    Py_CLEAR(v);
  } else
  { /* the estimate after these sensors; the sonar sent on with both */
    PyObject *a[1] = { self->level };
    if ( !(est = PyObject_VectorcallMethod(s_estimate, a, 1 | PY_VECTORCALL_ARGUMENTS_OFFSET, NULL))
	 || PyObject_SetItem(est, s_type, v_estimate) < 0 )
      goto done;
    if ( !(o = slot(self, pending, P_ONEWAY)) || (t = PyObject_IsTrue(o)) < 0 )
      goto done;
    if ( t )
    { if ( send_on(self, pending, est, act) < 0 )
	goto done;
    } else
    { PyObject *lst = PyList_New(1);
      if ( !lst )
	goto done;
      PyList_SET_ITEM(lst, 0, Py_NewRef(est));
      PyObject *b[4] = { self->svc, pending, act, lst };
      v = PyObject_VectorcallMethod(s_reply, b, 3 | PY_VECTORCALL_ARGUMENTS_OFFSET, k_attach);
      Py_DECREF(lst);
      if ( !v )
	goto done;
      Py_CLEAR(v);
    }
  }
  /* held navs now due (none, the usual case) */
  if ( (t = PyObject_IsTrue(self->waiting)) < 0 || (t && !(v = PyObject_CallNoArgs(self->release))) )
    goto done;
  Py_CLEAR(v);
  res = Py_NewRef(self->defer);
done:
  Py_XDECREF(v);
  Py_XDECREF(est);
  Py_XDECREF(act);
  Py_XDECREF(ph);
  Py_XDECREF(att);
  Py_DECREF(pending);
  Py_DECREF(msg);
  return res;

python_att:
  Py_XDECREF(att);
python:
  return PyObject_Vectorcall(self->py, args, nargsf, kwnames);
}

static PyObject *
turn_new(PyTypeObject *type, PyObject *args, PyObject *kw)
{ static char *names[] = { "python", "service", "level", "phase", "last_t", "waiting", "release", "defer",
			   "pending_type", "send_bytes", "oneway", "t_eps", NULL };
  PyObject *o[11];
  double t_eps;
  Turn *self;

  if ( !PyArg_ParseTupleAndKeywords(args, kw, "OOOO!O!O!OOOOOd:SensorsTurn", names, &o[0], &o[1], &o[2],
				    &PyDict_Type, &o[3], &PyList_Type, &o[4], &PyList_Type, &o[5], &o[6],
				    &o[7], &o[8], &o[9], &o[10], &t_eps) )
    return NULL;
  if ( !(self = (Turn *)type->tp_alloc(type, 0)) )
    return NULL;
  self->vectorcall = turn_call;
  self->py = Py_NewRef(o[0]); self->svc = Py_NewRef(o[1]); self->level = Py_NewRef(o[2]);
  self->phase = Py_NewRef(o[3]); self->last_t = Py_NewRef(o[4]); self->waiting = Py_NewRef(o[5]);
  self->release = Py_NewRef(o[6]); self->defer = Py_NewRef(o[7]); self->pending_type = Py_NewRef(o[8]);
  self->send_bytes = Py_NewRef(o[9]); self->oneway = Py_NewRef(o[10]);
  self->t_eps = t_eps;
  self->pslots = svc_find_pending_slots(self->pending_type, self->poff);
  return (PyObject *)self;
}

static int
turn_traverse(Turn *self, visitproc visit, void *arg)
{ Py_VISIT(self->py); Py_VISIT(self->svc); Py_VISIT(self->level); Py_VISIT(self->phase);
  Py_VISIT(self->last_t); Py_VISIT(self->waiting); Py_VISIT(self->release); Py_VISIT(self->defer);
  Py_VISIT(self->pending_type); Py_VISIT(self->send_bytes); Py_VISIT(self->oneway);
  return 0;
}

static int
turn_clear(Turn *self)
{ Py_CLEAR(self->py); Py_CLEAR(self->svc); Py_CLEAR(self->level); Py_CLEAR(self->phase);
  Py_CLEAR(self->last_t); Py_CLEAR(self->waiting); Py_CLEAR(self->release); Py_CLEAR(self->defer);
  Py_CLEAR(self->pending_type); Py_CLEAR(self->send_bytes); Py_CLEAR(self->oneway);
  return 0;
}

static void
turn_dealloc(Turn *self)
{ PyObject_GC_UnTrack(self);
  turn_clear(self);
  Py_TYPE(self)->tp_free((PyObject *)self);
}

static PyObject *
turn_python(Turn *self, void *unused)
{ (void)unused;
  return Py_NewRef(self->py);
}

static PyObject *
turn_compiled(Turn *self, void *unused)
{ (void)unused;
  return PyBool_FromLong(self->pslots);
}

static PyGetSetDef turn_getset[] = {
  {"python", (getter)turn_python, NULL, "the Python handler (serve_level's on_sensors), every unusual turn's", NULL},
  {"compiled", (getter)turn_compiled, NULL, "False: Pending's slots were not found, every turn is the Python handler's", NULL},
  {NULL, NULL, NULL, NULL, NULL}
};

static PyTypeObject TurnType = {
  PyVarObject_HEAD_INIT(NULL, 0)
  .tp_name = "execution._ringturn.SensorsTurn",
  .tp_basicsize = sizeof(Turn),
  .tp_flags = Py_TPFLAGS_DEFAULT | Py_TPFLAGS_HAVE_GC | Py_TPFLAGS_HAVE_VECTORCALL,
  .tp_doc = "SensorsTurn(python=, service=, level=, phase=, last_t=, waiting=, release=, defer=, pending_type=, "
	    "send_bytes=, oneway=, t_eps=): the execution service's sensors handler on the ring, its usual "
	    "turn compiled (module doc)",
  .tp_new = turn_new,
  .tp_dealloc = (destructor)turn_dealloc,
  .tp_traverse = (traverseproc)turn_traverse,
  .tp_clear = (inquiry)turn_clear,
  .tp_call = PyVectorcall_Call,
  .tp_vectorcall_offset = offsetof(Turn, vectorcall),
  .tp_getset = turn_getset,
};

static struct PyModuleDef module = {
  PyModuleDef_HEAD_INIT, "_ringturn", "The execution service's usual sensors turn on the ring, compiled.", -1,
  NULL, NULL, NULL, NULL, NULL
};

PyMODINIT_FUNC
PyInit__ringturn(void)
{ static const svc_name in[] = {
    { &s_ring, "ring" }, { &s_type, "type" }, { &s_t, "t" }, { &s_gyro_valid, "gyro_valid" },
    { &s_name, "name" }, { &s_phase, "phase" }, { &s_send_bytes, "send_bytes" }, { &s_send, "send" },
    { &s_send_bytes_python, "send_bytes_python" }, { &s_on_sensors, "on_sensors" }, { &s_on_nav, "on_nav" },
    { &s_estimate, "estimate" }, { &s_reply, "reply" }, { &s_attach, "attach" }, { &s_passed, "passed" },
    { &s_nan, "nan" }, { &s_psi, "psi" }, { &s_r, "r" }, { &v_nav, "nav" }, { &v_actuators, "actuators" },
    { &v_empty, "" } };
  PyObject *m;

  if ( svc_intern(in, sizeof in / sizeof in[0]) < 0 )
    return NULL;
  v_estimate = s_estimate;
  if ( !zero && !(zero = PyLong_FromLong(0)) )
    return NULL;
  if ( !k_reply && !(k_reply = PyTuple_Pack(1, s_reply)) )
    return NULL;
  if ( !k_attach && !(k_attach = PyTuple_Pack(1, s_attach)) )
    return NULL;
  if ( !k_attach_passed && !(k_attach_passed = PyTuple_Pack(2, s_attach, s_passed)) )
    return NULL;
  if ( !k_psi_r && !(k_psi_r = PyTuple_Pack(2, s_psi, s_r)) )
    return NULL;
  if ( !math && !(math = PyImport_ImportModule("math")) )	/* execution.service's `math` */
    return NULL;
  if ( PyType_Ready(&TurnType) < 0 || !(m = PyModule_Create(&module)) )
    return NULL;
  if ( PyModule_AddObjectRef(m, "SensorsTurn", (PyObject *)&TurnType) < 0 )
  { Py_DECREF(m);
    return NULL;
  }
  return m;
}
