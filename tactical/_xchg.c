/*  tactical/_xchg.c: the tactical service's side of an exchange with the
    strategic level, the event handed over and the directive that answers
    it, each in one call.

    In lockstep (docs/INTERFACES.md) the strategic level's directive waits
    at the tactical service until an event happens; the event answers it,
    and the world's tick is held until the next directive comes.  In Python
    (tactical/service.py) that is TacticalService._deliver (the event's
    copy, the last event kept, Service.reply to the strategic level's
    socket, the flags), and the `directive` handler on_directive with
    _release_tick (the flags, the phase, the navigator's on_directive, the
    held head command's reply to the world).  These functions do the same,
    in the same order, with the same calls of the navigator and the same
    replies:

      deliver(ts) -> None
          TacticalService._deliver.  The reply is bridge/_reqrep.c's
          (`reply`, given to init) when it takes it, else the service's
          own Service.reply, the Python path's next call.  An event that
          is not a plain dict goes to the Python _deliver before anything
          changed (TacticalService._deliver_python).
      directive(ts, msg, pending) -> DEFER
          TacticalService.on_directive.  Declined, before anything
          changed, to the Python on_directive (the reference,
          TacticalService.on_directive looked up on ts) when the message
          is not a plain dict with a str action other than "end" and a
          phase, or the operator's view is published (ts.view not None):
          those are the Python's own lines, rarely taken.  Each step after
          that is the Python's: an exception of the navigator goes up to
          Service.dispatch as it does from on_directive (the logged
          traceback of an internal error starts at the navigator's frame,
          not at on_directive's).

    The attributes are read and written on ts at each call, so whoever
    reads them (the console's state, tests, engine.tickprof's hooks of
    _deliver and of the handler table) sees what the Python path leaves.
    Only an exact TacticalService is given these (tactical/service.py);
    a _release_tick or a service's reply set on the instance is called as
    a method, as the Python would.  Counts and timings: docs/PERFORMANCE.md 18.xchg. */

#define PY_SSIZE_T_CLEAN
#include <Python.h>

#include "../bridge/_service_capi.h"	/* svc_monotonic_s, svc_intern */

static struct
{ PyObject *defer;			/* bridge.service.DEFER */
  PyObject *reply;			/* bridge.reqrep.reply (bridge/_reqrep.c), or None */
  PyObject *deque_type;			/* collections.deque */
  PyObject *service_reply;		/* bridge.service.Service.reply (the function) */
  PyObject *release_tick;		/* TacticalService._release_tick (the function) */
  int ready;
} G;

static PyObject *s_pending_directive, *s_phase, *s_view, *s_nav, *s_on_directive, *s_awaiting_ack, *s_events,
		*s_deliver, *s_release_tick, *s_held_tick, *s_end, *s_svc, *s_send_on_ring, *s_last_event,
		*s_last_event_wall, *s_reply, *s_reqrep_compiled, *s_action, *s_type, *s_event, *s_popleft,
		*s_attach, *s_deliver_python, *s_oneway, *kw_attach;

/* 1 when obj.name is None, 0 when not, -1 with the error set */
static int
attr_is_none(PyObject *obj, PyObject *name)
{ PyObject *v = PyObject_GetAttr(obj, name);

  if ( !v )
    return -1;
  int r = v == Py_None;
  Py_DECREF(v);
  return r;
}

/* the truth of obj.name: 1, 0, or -1 with the error set */
static int
attr_true(PyObject *obj, PyObject *name)
{ PyObject *v = PyObject_GetAttr(obj, name);

  if ( !v )
    return -1;
  int r = PyObject_IsTrue(v);
  Py_DECREF(v);
  return r;
}

/* obj.name() */
static int
call_method0(PyObject *obj, PyObject *name)
{ PyObject *r = PyObject_VectorcallMethod(name, &obj, 1 | PY_VECTORCALL_ARGUMENTS_OFFSET, NULL);

  Py_XDECREF(r);
  return r ? 0 : -1;
}

/* 1 when obj.name is obj's bound method of `func` (the class's, not one
   set on the instance or a subclass's), 0 when not, -1 on error.  Read as
   the attribute (no look at obj's __dict__ itself: on CPython 3.11 asking
   for it turns the instance's inline attribute values into a dict, which
   makes every later attribute read of the object slower). */
static int
is_method_of(PyObject *obj, PyObject *name, PyObject *func)
{ PyObject *v = PyObject_GetAttr(obj, name);

  if ( !v )
    return -1;
  int r = PyMethod_Check(v) && PyMethod_GET_FUNCTION(v) == func && PyMethod_GET_SELF(v) == obj;
  Py_DECREF(v);
  return r;
}

/* svc.reply(pending, msg, attach=attach): bridge/_reqrep.c's reply when the
   service takes the compiled way and it answers None, else the method
   (Service.reply's Python path, or whatever the instance has) */
static int
service_reply(PyObject *svc, PyObject *pending, PyObject *msg, PyObject *attach)
{ PyObject *r;
  int b;

  if ( G.reply != Py_None )
  { /* Service.reply itself (not one set on the instance), on the compiled way */
    if ( (b = is_method_of(svc, s_reply, G.service_reply)) == 1 )
      b = attr_true(svc, s_reqrep_compiled);
    if ( b < 0 )
      return -1;
    if ( b )
    { PyObject *a[4] = { svc, pending, msg, attach };
      if ( !(r = PyObject_Vectorcall(G.reply, a, 4, NULL)) )
	return -1;
      b = r == Py_None;			/* else NotImplemented: the Python path */
      Py_DECREF(r);
      if ( b )
	return 0;
    }
  }
  if ( attach == Py_None )
  { PyObject *a[3] = { svc, pending, msg };
    r = PyObject_VectorcallMethod(s_reply, a, 3 | PY_VECTORCALL_ARGUMENTS_OFFSET, NULL);
  } else
  { PyObject *a[4] = { svc, pending, msg, attach };
    r = PyObject_VectorcallMethod(s_reply, a, 3 | PY_VECTORCALL_ARGUMENTS_OFFSET, kw_attach);
  }
  Py_XDECREF(r);
  return r ? 0 : -1;
}

/* -- deliver --------------------------------------------------------------- */

/* TacticalService._deliver of ts: 0, or -1 with the error set */
static int
do_deliver(PyObject *ts)
{ PyObject *pd = NULL, *events = NULL, *first = NULL, *src = NULL, *ev = NULL, *svc = NULL, *now = NULL;
  int rc = -1, b;

  if ( !(pd = PyObject_GetAttr(ts, s_pending_directive)) )
    return -1;
  if ( pd == Py_None )
  { Py_DECREF(pd);
    return 0;
  }
  if ( !(events = PyObject_GetAttr(ts, s_events)) || (b = PyObject_IsTrue(events)) < 0 )
    goto done;
  if ( !b )
  { rc = 0;
    goto done;
  }
  /* the event to hand over: a plain dict in a deque (else the Python _deliver) */
  if ( !PyObject_TypeCheck(events, (PyTypeObject *)G.deque_type) || !(first = PySequence_GetItem(events, 0)) )
  { PyErr_Clear();
    goto python;
  }
  if ( !PyDict_CheckExact(first) )
    goto python;
  /* ev = dict(self.events.popleft()); ev["type"] = "event" */
  if ( !(src = PyObject_VectorcallMethod(s_popleft, &events, 1 | PY_VECTORCALL_ARGUMENTS_OFFSET, NULL)) )
    goto done;
  if ( !(ev = PyDict_CheckExact(src) ? PyDict_Copy(src) : PyObject_CallOneArg((PyObject *)&PyDict_Type, src)) )
    goto done;
  if ( PyDict_SetItem(ev, s_type, s_event) < 0 || PyObject_SetAttr(ts, s_last_event, ev) < 0 )
    goto done;
  if ( !(svc = PyObject_GetAttr(ts, s_svc)) )
    goto done;
  Py_SETREF(pd, PyObject_GetAttr(ts, s_pending_directive));	/* self.pending_directive, as the Python reads it */
  if ( !pd || service_reply(svc, pd, ev, Py_None) < 0 )
    goto done;
  if ( PyObject_SetAttr(ts, s_pending_directive, Py_None) < 0 || PyObject_SetAttr(ts, s_awaiting_ack, Py_True) < 0 )
    goto done;
  if ( !(now = svc_monotonic_s()) || PyObject_SetAttr(ts, s_last_event_wall, now) < 0 )
    goto done;
  rc = 0;
  goto done;
python:
  rc = call_method0(ts, s_deliver_python);
done:
  Py_XDECREF(pd); Py_XDECREF(events); Py_XDECREF(first); Py_XDECREF(src); Py_XDECREF(ev); Py_XDECREF(svc);
  Py_XDECREF(now);
  return rc;
}

static PyObject *
deliver(PyObject *self, PyObject *ts)
{ (void)self;
  if ( !G.ready )
  { PyErr_SetString(PyExc_RuntimeError, "tactical._xchg: init() was not called");
    return NULL;
  }
  if ( do_deliver(ts) < 0 )
    return NULL;
  Py_RETURN_NONE;
}

/* -- directive ------------------------------------------------------------- */

/* TacticalService._release_tick of ts: 0, or -1 with the error set */
static int
release_tick(PyObject *ts)
{ PyObject *held, *pending = NULL, *head = NULL, *handed = NULL, *end = NULL, *svc = NULL;
  int rc = -1, b;

  if ( (b = is_method_of(ts, s_release_tick, G.release_tick)) != 1 )
    return b < 0 ? -1 : call_method0(ts, s_release_tick);	/* one of the instance's own */
  if ( !(held = PyObject_GetAttr(ts, s_held_tick)) )
    return -1;
  if ( held == Py_None )
  { Py_DECREF(held);
    return 0;
  }
  /* not self.awaiting_ack or self.end */
  if ( (b = attr_true(ts, s_awaiting_ack)) < 0 || (b && (b = attr_true(ts, s_end)) <= 0) )
  { Py_DECREF(held);
    return b < 0 ? -1 : 0;
  }
  if ( !PyTuple_CheckExact(held) || PyTuple_GET_SIZE(held) != 3 )
  { Py_DECREF(held);				/* the Python unpacks it (or raises) */
    return call_method0(ts, s_release_tick);
  }
  pending = Py_NewRef(PyTuple_GET_ITEM(held, 0));
  head = Py_NewRef(PyTuple_GET_ITEM(held, 1));
  handed = Py_NewRef(PyTuple_GET_ITEM(held, 2));
  Py_DECREF(held);
  if ( PyObject_SetAttr(ts, s_held_tick, Py_None) < 0 )
    goto done;
  if ( !(end = PyObject_GetAttr(ts, s_end)) || PyObject_SetItem(head, s_end, end) < 0 )
    goto done;
  if ( (b = attr_true(pending, s_oneway)) < 0 )
    goto done;
  if ( b )
  { PyObject *a[4] = { ts, pending, head, handed };
    PyObject *r = PyObject_VectorcallMethod(s_send_on_ring, a, 4 | PY_VECTORCALL_ARGUMENTS_OFFSET, NULL);
    Py_XDECREF(r);
    rc = r ? 0 : -1;
    goto done;
  }
  if ( !(svc = PyObject_GetAttr(ts, s_svc)) )
    goto done;
  rc = service_reply(svc, pending, head, handed);
done:
  Py_XDECREF(pending); Py_XDECREF(head); Py_XDECREF(handed); Py_XDECREF(end); Py_XDECREF(svc);
  return rc;
}

/* 1 when msg is a usual directive for the compiled way (a plain dict, a
   str action other than "end", a phase) and no view is published; 0 to
   decline; -1 with the error set */
static int
usual_directive(PyObject *ts, PyObject *msg)
{ PyObject *action, *phase;
  int b;

  if ( !PyDict_CheckExact(msg) )
    return 0;
  if ( !(action = PyDict_GetItemWithError(msg, s_action)) || !PyUnicode_CheckExact(action)
       || !(phase = PyDict_GetItemWithError(msg, s_phase)) )
  { PyErr_Clear();
    return 0;
  }
  if ( PyUnicode_CompareWithASCIIString(action, "end") == 0 )	/* an exact str: no Python code */
    return 0;
  if ( (b = attr_is_none(ts, s_view)) <= 0 )
    return b;
  return 1;
}

static PyObject *
directive(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{ PyObject *ts, *msg, *pending, *phase = NULL, *nav = NULL;
  int b;

  (void)self;
  if ( nargs != 3 )
  { PyErr_Format(PyExc_TypeError, "directive() takes 3 arguments, got %zd", nargs);
    return NULL;
  }
  if ( !G.ready )
  { PyErr_SetString(PyExc_RuntimeError, "tactical._xchg: init() was not called");
    return NULL;
  }
  ts = args[0]; msg = args[1]; pending = args[2];
  if ( (b = usual_directive(ts, msg)) < 0 )
    return NULL;
  if ( !b )				/* the Python on_directive, the reference */
  { PyObject *a[3] = { ts, msg, pending };
    return PyObject_VectorcallMethod(s_on_directive, a, 3 | PY_VECTORCALL_ARGUMENTS_OFFSET, NULL);
  }
  /* a new directive supersedes one still waiting (the peer retried) */
  if ( (b = attr_is_none(ts, s_pending_directive)) < 0 || (!b && PyObject_SetAttr(ts, s_pending_directive, Py_None) < 0) )
    return NULL;
  if ( !(phase = PyDict_GetItemWithError(msg, s_phase)) )	/* there: usual_directive saw it */
  { if ( !PyErr_Occurred() )
      PyErr_SetObject(PyExc_KeyError, s_phase);
    return NULL;
  }
  Py_INCREF(phase);
  b = PyObject_SetAttr(ts, s_phase, phase);
  Py_DECREF(phase);
  if ( b < 0 )
    return NULL;
  /* self.nav.on_directive(msg) */
  if ( !(nav = PyObject_GetAttr(ts, s_nav)) )
    return NULL;
  { PyObject *a[2] = { nav, msg };
    PyObject *r = PyObject_VectorcallMethod(s_on_directive, a, 2 | PY_VECTORCALL_ARGUMENTS_OFFSET, NULL);
    Py_DECREF(nav);
    if ( !r )
      return NULL;
    Py_DECREF(r);
  }
  if ( PyObject_SetAttr(ts, s_awaiting_ack, Py_False) < 0 || PyObject_SetAttr(ts, s_pending_directive, pending) < 0 )
    return NULL;
  /* self._deliver(): an event already waiting answers at once.  Called as
     the method, whether or not an event waits, as the Python calls it: a
     _deliver set on the instance (engine.tickprof's, a test's) sees every
     call */
  if ( call_method0(ts, s_deliver) < 0 )
    return NULL;
  if ( release_tick(ts) < 0 )
    return NULL;
  return Py_NewRef(G.defer);
}

/* -- init ------------------------------------------------------------------ */

static PyObject *
init(PyObject *self, PyObject *args, PyObject *kw)
{ static char *names[] = { "defer", "reply", "deque_type", "service_reply", "release_tick", NULL };
  PyObject *defer, *reply, *deque_type, *service_reply, *release_tick;

  (void)self;
  if ( !PyArg_ParseTupleAndKeywords(args, kw, "OOO!O!O!:init", names, &defer, &reply, &PyType_Type, &deque_type,
				    &PyFunction_Type, &service_reply, &PyFunction_Type, &release_tick) )
    return NULL;
  if ( reply != Py_None && !PyCallable_Check(reply) )
  { PyErr_SetString(PyExc_TypeError, "tactical._xchg: reply must be callable or None");
    return NULL;
  }
  /* called again when tactical/service.py runs a second time in the process
     (``python -m tactical.service`` forked from the fork server, which had
     imported it): the last one's objects are used (an instance of the other
     class then finds its own _release_tick is not G's, and calls it) */
  Py_XSETREF(G.defer, Py_NewRef(defer));
  Py_XSETREF(G.reply, Py_NewRef(reply));
  Py_XSETREF(G.deque_type, Py_NewRef(deque_type));
  Py_XSETREF(G.service_reply, Py_NewRef(service_reply));
  Py_XSETREF(G.release_tick, Py_NewRef(release_tick));
  G.ready = 1;
  Py_RETURN_NONE;
}

static PyMethodDef methods[] = {
  {"init", (PyCFunction)(void (*)(void))init, METH_VARARGS | METH_KEYWORDS,
   "init(defer=, reply=, deque_type=, service_reply=, release_tick=): bridge.service.DEFER, bridge.reqrep.reply "
   "(or None), collections.deque, Service.reply, TacticalService._release_tick (the last call's are used)"},
  {"deliver", deliver, METH_O, "deliver(ts): TacticalService._deliver of ts"},
  {"directive", (PyCFunction)(void (*)(void))directive, METH_FASTCALL,
   "directive(ts, msg, pending) -> DEFER: TacticalService.on_directive of ts (declined to it when not usual)"},
  {NULL, NULL, 0, NULL}
};

static struct PyModuleDef module = {
  PyModuleDef_HEAD_INIT, "_xchg", "The tactical service's side of an exchange with the strategic level, in one call each way.",
  -1, methods, NULL, NULL, NULL, NULL
};

PyMODINIT_FUNC
PyInit__xchg(void)
{ static const svc_name in[] = {
    { &s_pending_directive, "pending_directive" }, { &s_phase, "phase" }, { &s_view, "view" }, { &s_nav, "nav" },
    { &s_on_directive, "on_directive" }, { &s_awaiting_ack, "awaiting_ack" }, { &s_events, "events" },
    { &s_deliver, "_deliver" }, { &s_release_tick, "_release_tick" }, { &s_held_tick, "held_tick" },
    { &s_end, "end" }, { &s_svc, "svc" }, { &s_send_on_ring, "_send_on_ring" }, { &s_last_event, "last_event" },
    { &s_last_event_wall, "last_event_wall" }, { &s_reply, "reply" }, { &s_reqrep_compiled, "reqrep_compiled" },
    { &s_action, "action" }, { &s_type, "type" }, { &s_event, "event" }, { &s_popleft, "popleft" },
    { &s_attach, "attach" }, { &s_deliver_python, "_deliver_python" }, { &s_oneway, "oneway" } };

  if ( svc_intern(in, sizeof in / sizeof in[0]) < 0 )
    return NULL;
  if ( !kw_attach && !(kw_attach = PyTuple_Pack(1, s_attach)) )
    return NULL;
  return PyModule_Create(&module);
}
