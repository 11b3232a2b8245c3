/*  engine/_held.c: the tactical level's nav request with a fix, in one call.

    On a tick where the tactical level makes a fix (tactical/service.py
    TacticalService.on_sonar), the nav carrying it goes to the execution
    level at once: `self.execution.request("nav", **nav_req)`.  In the
    in-process engine that client is a bridge.inproc.LocalClient, and the
    request is a chain of Python calls:

      - LocalClient.send_request: the next seq, the message
        {"type": "nav", "seq": seq, **fields}, its schema check (validate),
        a LocalCall and its Pending queued on the group;
      - LocalClient.wait_reply: the queued request handed to the execution
        service's Service.dispatch, whose `nav` handler (execution/service.py
        serve_level: on_nav) answers at once when the tick's sensors have
        come (answer_nav: the phase kept, ExecutionLevel.on_nav, the reply's
        type), then Service.reply (a copy with the seq, checked) delivered
        to the call, and the reply returned (an `error` reply raised as
        BridgeRefused).

    A `FixNav` object stands for that client's `request` (engine/held.py
    sets it on the client): called as request("nav", **fields) it does the
    same, in the same order, with the same calls of the execution level
    (ExecutionLevel.on_nav looked up at each call), when the request is the
    usual one; anything else goes to the Python request itself, before
    anything changed:

      - another message type, other arguments (timeout_s, serve, attach),
        a field named type or seq, a key that is not a str;
      - the client, its group, its service or schema, or the execution
        service's `nav` handler not the ones engine/held.py found;
        bridge.inproc.VALIDATE off; a request already queued (the Python
        wait hands the queue over in order); the client's _seq not an
        iterator;
      - a nav the handler would hold for its tick's sensors (its t not an
        exact float, or after the last sensors' t by more than T_EPS_S);
      - a message the schema's compiled check does not take as it is.

    After the seq is drawn, the rare parts are the Python code's own
    functions, called: a handler's failure (engine.fused.dispatch_failed,
    Service.dispatch's own refusal or internal error, then the client's
    wait_reply, which raises the BridgeRefused), and a reply the compiled
    check does not take as it is (Service.reply, which normalises it or
    answers an internal error, then wait_reply).

    No arithmetic on the levels' numbers is done here: the only float
    operation is the handler's `t_last + T_EPS_S`, in double as Python's.
    PHOENIX_HELD_COMPILED=0 (engine/held.py) leaves the Python request. */

#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <limits.h>
#include <stddef.h>

#include "_inproc_capi.h"

/* the execution service's `handled` count's read and write (common/_attrcache.h) */
static phx_attr_site handled_site;

/* -- references held by a FixNav ---------------------------------------- */

/* The objects the request works on, read once from the dict given to
   FixNav() (engine/held.py builds it); the names are the dict's keys. */
#define REFS(X) \
  X(client) X(orig) X(group) X(exec_svc) X(exec_handlers) X(nav_handler) \
  X(level) X(phase) X(last_t) X(t_eps) X(schema) X(inproc) \
  X(accept) X(spec_nav) X(spec_est) X(local_call) X(pending) X(dispatch_failed) X(validate)

enum { REFS(PHX_REF_ENUM) N_REFS };
static const char *ref_names[N_REFS] = { REFS(PHX_REF_NAME) };

typedef struct
{ PyObject_HEAD
  PyObject *r[N_REFS];
  double t_eps;
  unsigned long long done;		/* requests made here, their seq drawn (saturates) */
  unsigned long long python;		/* requests left to the Python request (saturates) */
  int ready;				/* FixNav_init has filled every reference */
} FixNav;

/* -- interned names ---------------------------------------------------- */

#define STRS(X) \
  X(nav) X(type) X(seq) X(t) X(phase) X(name) X(on_nav) X(estimate) X(handled) \
  X(timeout_s) X(serve) X(attach) X(service) X(group) X(queue) X(VALIDATE) \
  X(_seq) X(deliver) X(wait_reply) X(reply) X(append) X(schema) X(empty_)

#define SDECL(n) static PyObject *s_##n;
STRS(SDECL)
#undef SDECL

static PyObject *one_int, *zero_int, *zero_float, *empty_tuple;

#define XDEC(o) do { Py_XDECREF(o); (o) = NULL; } while (0)

/* -- small helpers ------------------------------------------------------ */

/* client.wait_reply(call): the reply (new reference), or NULL with its
   BridgeRefused, BridgeTimeout, ... */
static PyObject *
wait_reply(FixNav *self, PyObject *call)
{ PyObject *a[2] = { self->r[R_client], call };
  return PyObject_VectorcallMethod(s_wait_reply, a, 2, NULL);
}

static PyObject *
wait_of(void *owner, PyObject *client, PyObject *call)
{ (void)client;				/* the one client, r[R_client] */
  return wait_reply((FixNav *)owner, call);
}

/* what this request's calls handed to the Python code are made with, and
   the client's own wait for them */
static phx_inproc
inproc_of(FixNav *self)
{ phx_inproc ip = { self->r[R_local_call], self->r[R_pending], self->r[R_dispatch_failed],
		    s_timeout_s, s_deliver, zero_float, wait_of, self, "engine._held" };
  return ip;
}

/* A LocalCall and its Pending, as LocalClient.send_request makes them:
   LocalCall("nav", seq, client.timeout_s) and Pending(None, seq, "nav",
   0.0, call.deliver, ()).  0 with *call, *pending (new references), or -1. */
static int
make_call(FixNav *self, PyObject *seq, PyObject **call, PyObject **pending)
{ phx_inproc ip = inproc_of(self);
  return phx_make_call(&ip, self->r[R_client], s_nav, seq, empty_tuple, call, pending);
}

/* The rest of LocalClient.send_request and wait_reply for a message the
   Python code must hand on (msg already validated as send_request does):
   queued with its call, then the client's own wait. */
static PyObject *
queue_and_wait(FixNav *self, PyObject *msg, PyObject *seq)
{ PyObject *call, *pending, *res = NULL;
  if ( make_call(self, seq, &call, &pending) < 0 )
    return NULL;
  PyObject *item = PyTuple_Pack(3, self->r[R_exec_svc], msg, pending);
  PyObject *queue = item ? PyObject_GetAttr(self->r[R_group], s_queue) : NULL;
  if ( queue != NULL )
  { PyObject *a[2] = { queue, item };
    PyObject *done = PyObject_VectorcallMethod(s_append, a, 2, NULL);
    if ( done != NULL )
    { Py_DECREF(done);
      res = wait_reply(self, call);
    }
    Py_DECREF(queue);
  }
  Py_XDECREF(item);
  Py_DECREF(call);
  Py_DECREF(pending);
  return res;
}

/* The handler raised (the error set): phx_handler_failed, the wait the
   client's own, which raises the BridgeRefused of the Python path.
   Always returns NULL. */
static PyObject *
handler_failed(FixNav *self, PyObject *msg, PyObject *seq)
{ phx_inproc ip = inproc_of(self);
  return phx_handler_failed(&ip, self->r[R_exec_svc], self->r[R_client], msg, s_nav, seq,
			    empty_tuple);
}

/* -- the request --------------------------------------------------------- */

/* Whether request(*args, **kwargs) is the usual nav (see the file's head),
   read before anything changes: 1 (usual), 0 (the Python request must
   run) or -1 (error). */
static int
usual(FixNav *self, PyObject *args, PyObject *kwargs)
{ PyObject **r = self->r;
  int b;

  if ( !PyTuple_CheckExact(args) || PyTuple_GET_SIZE(args) != 1 )
    return 0;
  PyObject *mt = PyTuple_GET_ITEM(args, 0);
  if ( !PyUnicode_CheckExact(mt) || PyUnicode_Compare(mt, s_nav) != 0 )
    return 0;
  if ( kwargs == NULL || !PyDict_CheckExact(kwargs) )
    return 0;
  /* first what may run Python code (attribute reads, a lookup in the
     handlers' dict), then the fields, which nothing changes after */
  PyObject *client = r[R_client];
  if ( (b = phx_attr_is(client, s_service, r[R_exec_svc])) != 1 ) return b;
  if ( (b = phx_attr_is(client, s_group, r[R_group])) != 1 ) return b;
  if ( (b = phx_attr_is(client, s_schema, r[R_schema])) != 1 ) return b;
  if ( (b = phx_attr_is(r[R_inproc], s_VALIDATE, Py_True)) != 1 ) return b;
  { PyObject *q = PyObject_GetAttr(r[R_group], s_queue);
    if ( q == NULL )
      return -1;
    Py_ssize_t n = PyObject_Size(q);
    Py_DECREF(q);
    if ( n != 0 )
      return n < 0 ? -1 : 0;
  }
  PyObject *h = PyDict_GetItemWithError(r[R_exec_handlers], s_nav);
  if ( h != r[R_nav_handler] )
    return PyErr_Occurred() ? -1 : 0;
  { Py_ssize_t pos = 0;
    PyObject *k, *v;
    while ( PyDict_Next(kwargs, &pos, &k, &v) )	/* type checks only: no Python runs */
      if ( !PyUnicode_CheckExact(k) )
	return 0;
  }
  /* exact str keys: these lookups, and the merge into the message, run no
     Python code */
  PyObject *own[] = { s_timeout_s, s_serve, s_attach, s_type, s_seq };
  for(size_t i = 0; i < sizeof(own)/sizeof(own[0]); i++)
    if ( (b = PyDict_Contains(kwargs, own[i])) != 0 )
      return b < 0 ? -1 : 0;
  /* on_nav answers at once only when the tick's sensors have come:
     `t_last is None or msg["t"] > t_last + T_EPS_S` holds the nav */
  PyObject *last_t = r[R_last_t];
  if ( !PyList_CheckExact(last_t) || PyList_GET_SIZE(last_t) != 1 )
    return 0;
  PyObject *last = PyList_GET_ITEM(last_t, 0), *t = PyDict_GetItemWithError(kwargs, s_t);
  if ( t == NULL )
    return PyErr_Occurred() ? -1 : 0;
  if ( !PyFloat_CheckExact(t) || !PyFloat_CheckExact(last) ||
       PyFloat_AS_DOUBLE(t) > PyFloat_AS_DOUBLE(last) + self->t_eps )
    return 0;
  return 1;
}

static PyObject *
FixNav_call(FixNav *self, PyObject *args, PyObject *kwargs)
{ if ( !self->ready )			/* FixNav.__new__ alone, or its __init__ failed */
  { PyErr_SetString(PyExc_TypeError, "engine._held.FixNav: not initialised (call FixNav(refs))");
    return NULL;
  }
  PyObject **r = self->r;
  PyObject *msg = NULL, *seq = NULL, *ph = NULL, *est = NULL, *reply = NULL, *tmp = NULL;
  PyObject *call = NULL, *pending = NULL, *result = NULL;
  int b;

  if ( (b = usual(self, args, kwargs)) != 1 )
  { if ( b < 0 )
      return NULL;
    goto python;
  }
  /* {"type": "nav", "seq": seq, **fields}: checked with seq 0 first (any
     exact int >= 0 is the same to the check), so that a message the check
     does not take goes to the Python request before its seq is drawn */
  if ( (msg = _PyDict_NewPresized(PyDict_GET_SIZE(kwargs) + 2)) == NULL ||
       PyDict_SetItem(msg, s_type, s_nav) < 0 || PyDict_SetItem(msg, s_seq, zero_int) < 0 ||
       PyDict_Merge(msg, kwargs, 1) < 0 )
    goto error;
  if ( (b = phx_accepted(r[R_accept], msg, r[R_spec_nav])) != 1 )
  { if ( b < 0 )
      goto error;
    XDEC(msg);
    goto python;
  }

  /* -- from here on the request is made: LocalClient.send_request's seq
     (`next(self._seq)`; PyIter_Next calls tp_iternext unchecked, so a _seq
     that is not an iterator goes to the Python request, whose next raises
     its TypeError) */
  { PyObject *it = PyObject_GetAttr(r[R_client], s__seq);
    if ( it == NULL )
      goto error;
    if ( !PyIter_Check(it) )
    { Py_DECREF(it);
      XDEC(msg);
      goto python;
    }
    seq = PyIter_Next(it);
    Py_DECREF(it);
    if ( seq == NULL )
    { if ( !PyErr_Occurred() )
	PyErr_SetNone(PyExc_StopIteration);
      goto error;
    }
  }
  if ( self->done < ULLONG_MAX )
    self->done++;
  if ( PyDict_SetItem(msg, s_seq, seq) < 0 )
    goto error;
  if ( !PyLong_CheckExact(seq) || PyLong_AsLong(seq) < 0 )
  { /* not a seq the check above stands for: send_request's validate (which
       raises its SchemaError or normalises), then the Python's own wait */
    PyErr_Clear();
    if ( (tmp = PyObject_CallOneArg(r[R_validate], msg)) == NULL )
      goto error;
    result = queue_and_wait(self, tmp, seq);
    goto out;
  }

  /* -- execution/service.py on_nav -> answer_nav (inside the handler) */
  ph = Py_XNewRef(PyDict_GetItemWithError(msg, s_phase));	/* msg.get("phase", "") */
  if ( ph == NULL && PyErr_Occurred() )
    goto handler_error;
  if ( PyDict_SetItem(r[R_phase], s_name, ph ? ph : s_empty_) < 0 )
    goto handler_error;
  { PyObject *a[2] = { r[R_level], msg };
    if ( (est = PyObject_VectorcallMethod(s_on_nav, a, 2, NULL)) == NULL )
      goto handler_error;
  }
  if ( PyObject_SetItem(est, s_type, s_estimate) < 0 )
    goto handler_error;
  if ( phx_count_handled(&handled_site, r[R_exec_svc], s_handled, one_int) < 0 )	/* Service.dispatch's count */
    goto error;

  /* -- Service.reply(pending, est): a copy with the seq, checked */
  if ( PyDict_CheckExact(est) )
  { if ( (reply = PyDict_Copy(est)) == NULL || PyDict_SetItem(reply, s_seq, seq) < 0 )
      goto error;
    if ( (b = phx_accepted(r[R_accept], reply, r[R_spec_est])) < 0 )
      goto error;
  } else
    b = 0;
  if ( b )
  { result = reply;				/* delivered: the call's reply */
    reply = NULL;
    goto out;
  }
  /* Service.reply itself (it normalises, or answers an internal error), then
     the client's wait for what it delivered */
  if ( make_call(self, seq, &call, &pending) < 0 )
    goto error;
  { PyObject *a[3] = { r[R_exec_svc], pending, est };
    if ( (tmp = PyObject_VectorcallMethod(s_reply, a, 3, NULL)) == NULL )
      goto error;
  }
  result = wait_reply(self, call);
  goto out;

handler_error:
  result = handler_failed(self, msg, seq);
  goto out;
python:
  if ( self->python < ULLONG_MAX )
    self->python++;
  return PyObject_Call(r[R_orig], args, kwargs);
error:
  result = NULL;
out:
  Py_XDECREF(msg); Py_XDECREF(seq); Py_XDECREF(ph); Py_XDECREF(est); Py_XDECREF(reply);
  Py_XDECREF(tmp); Py_XDECREF(call); Py_XDECREF(pending);
  return result;
}

/* -- the type ------------------------------------------------------------ */

static int
FixNav_init(FixNav *self, PyObject *args, PyObject *kwds)
{ PyObject *refs;
  static char *kwlist[] = { "refs", NULL };

  self->ready = 0;			/* until every reference below is in */
  if ( !PyArg_ParseTupleAndKeywords(args, kwds, "O!:FixNav", kwlist, &PyDict_Type, &refs) )
    return -1;
  if ( phx_read_refs(refs, ref_names, N_REFS, self->r, "FixNav") < 0 )
    return -1;
  if ( !PyDict_CheckExact(self->r[R_exec_handlers]) || !PyDict_CheckExact(self->r[R_phase]) )
  { PyErr_SetString(PyExc_TypeError, "FixNav: exec_handlers and phase must be dicts");
    return -1;
  }
  self->t_eps = PyFloat_AsDouble(self->r[R_t_eps]);
  if ( PyErr_Occurred() )
    return -1;
  self->ready = 1;
  return 0;
}

static int
FixNav_traverse(FixNav *self, visitproc visit, void *arg)
{ return phx_visit_refs(self->r, N_REFS, visit, arg);
}

static int
FixNav_clear(FixNav *self)
{ self->ready = 0;			/* a cycle's clearing: a later call must not crash */
  phx_clear_refs(self->r, N_REFS);
  return 0;
}

static void
FixNav_dealloc(FixNav *self)
{ PyObject_GC_UnTrack(self);
  FixNav_clear(self);
  Py_TYPE(self)->tp_free((PyObject *)self);
}

static PyObject *
FixNav_get_counts(FixNav *self, void *closure)
{ (void)closure;
  return Py_BuildValue("(KK)", self->done, self->python);
}

/* __qualname__ and __module__: the Python request's (a bound
   LocalClient.request), so that the interpreter's messages that name the
   callable (`f(**x)` of a non-mapping: "bridge.inproc.LocalClient.request()
   argument after ** must be a mapping, ...") are the same words */
static PyObject *
FixNav_get_orig_attr(FixNav *self, void *closure)
{ if ( !self->ready )
  { PyErr_SetString(PyExc_AttributeError, (const char *)closure);
    return NULL;
  }
  return PyObject_GetAttrString(self->r[R_orig], (const char *)closure);
}

static PyGetSetDef FixNav_getset[] =
{ { "counts", (getter)FixNav_get_counts, NULL,
    "(requests done here, requests left to the Python request), each saturating", NULL },
  { "__qualname__", (getter)FixNav_get_orig_attr, NULL, "the Python request's", "__qualname__" },
  { "__module__", (getter)FixNav_get_orig_attr, NULL, "the Python request's", "__module__" },
  { NULL, NULL, NULL, NULL, NULL }
};

static PyTypeObject FixNavType =
{ PyVarObject_HEAD_INIT(NULL, 0)
  .tp_name = "engine._held.FixNav",
  .tp_basicsize = sizeof(FixNav),
  .tp_flags = Py_TPFLAGS_DEFAULT | Py_TPFLAGS_HAVE_GC,
  .tp_doc = "FixNav(refs): an in-process LocalClient's request(\"nav\", **fields) to the "
	    "execution level in one call, the Python request for anything else. See "
	    "engine/_held.c and engine/held.py.",
  .tp_new = PyType_GenericNew,
  .tp_init = (initproc)FixNav_init,
  .tp_dealloc = (destructor)FixNav_dealloc,
  .tp_traverse = (traverseproc)FixNav_traverse,
  .tp_clear = (inquiry)FixNav_clear,
  .tp_call = (ternaryfunc)FixNav_call,
  .tp_getset = FixNav_getset,
};

static struct PyModuleDef module =
{ PyModuleDef_HEAD_INIT, "engine._held",
  "The in-process engine's nav request with a fix in one call (engine/_held.c, engine.held).",
  -1, NULL, NULL, NULL, NULL, NULL
};

PyMODINIT_FUNC
PyInit__held(void)
{
#define SINIT(n) if ( !(s_##n = PyUnicode_InternFromString(#n)) ) return NULL;
  STRS(SINIT)
#undef SINIT
  Py_SETREF(s_empty_, PyUnicode_InternFromString(""));
  if ( !s_empty_ || !(one_int = PyLong_FromLong(1)) || !(zero_int = PyLong_FromLong(0)) ||
       !(zero_float = PyFloat_FromDouble(0.0)) || !(empty_tuple = PyTuple_New(0)) )
    return NULL;
  if ( PyType_Ready(&FixNavType) < 0 )
    return NULL;
  PyObject *m = PyModule_Create(&module);
  if ( m == NULL )
    return NULL;
  if ( PyModule_AddObjectRef(m, "FixNav", (PyObject *)&FixNavType) < 0 )
  { Py_DECREF(m);
    return NULL;
  }
  return m;
}
