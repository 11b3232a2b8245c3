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
#include "../bridge/_zmqio_api.h"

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
  if ( phx_count_handled(r[R_exec_svc], s_handled, one_int) < 0 )	/* Service.dispatch's count */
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

/* == HeldWait: the world's wait for a reply its tick is held for ========== */

/*  LocalClient.wait_reply(call, serve=svc) (bridge/inproc.py) of the world's
    client of the tactical level.  On a held tick (the tactical level has
    handed an event to the strategic level and holds the head command until
    its directive comes) the wait is the Python loop

      while call.reply is None:
          the group's queued requests dispatched, first queued first;
          the group stopping (serve given): BridgeAborted;
          the deadline (now + call.timeout, set at the first turn that waits)
          passed: BridgeTimeout;
          group.poll(wait_ms): the queue again, zmq_poll of the group's
          sockets for up to wait_ms (SERVE_SLICE_MS, or what is left of the
          deadline), every message waiting on a ready socket handed to its
          service's handle_frames, then the group's idle work;
      an `error` reply raised as BridgeRefused;

    which a HeldWait makes in one call, with the same reads of the same
    attributes and module globals at the same points, the same Python calls
    (dispatch, handle_frames, the idles, time.monotonic, the exceptions'
    classes), and the same libzmq calls: the poll is pyzmq's zmq_poll's
    (bridge/_zmqio.c's C API: the same wait without the GIL, the same
    signal check and EINTR rule), the receive bridge/_zmqio.c's recv_frames.
    It hands the call to the Python wait_reply itself, before anything
    changed, when:

      - it is not called as wait_reply(call, serve=<not None>), or `call` is
        not a bridge.inproc.LocalCall, or the client's group is not the one
        engine/held.py found;
      - the stopping group (the Python raises its BridgeAborted) or the
        reply an `error` (the Python raises its BridgeRefused): the Python
        loop, given the call as it is then, does nothing else first.

    and it calls the Python function in place of its own part, for one turn,
    when that part is not the one engine/held.py found: Group.poll,
    Group.run_one or Group.stopping replaced on the class, bridge.wire's
    zmq_poll, recv_frames or has_input replaced (a profiler's wrapper sees
    every call), a zero timeout (Group.poll's 2 ms rule), a socket that is
    not a zmq.Socket or is closed, more than ZMQIO_POLL_MAX sockets.
    PHOENIX_HELD_COMPILED=0 (engine/held.py) keeps the Python wait. */

#define WREFS(X) \
  X(client) X(orig) X(group) X(group_type) X(poll_fn) X(run_one_fn) X(stopping_fn) \
  X(local_call) X(wire) X(zmq_poll) X(recv_frames) X(has_input) X(zmqio) X(zrecv) X(socket_type) \
  X(inproc)

#define W_REF_ENUM(n) W_##n,
enum { WREFS(W_REF_ENUM) N_WREFS };
static const char *wref_names[N_WREFS] = { WREFS(PHX_REF_NAME) };

typedef struct
{ PyObject_HEAD
  PyObject *r[N_WREFS];
  const zmqio_api *zmq;			/* bridge._zmqio's C API */
  unsigned long long done;		/* waits made here (saturates) */
  unsigned long long python;		/* waits left to the Python wait_reply (saturates) */
  unsigned long long python_turns;	/* turns of a wait made by a Python function (saturates) */
  int ready;
} HeldWait;

#define W_STRS(X) \
  X(reply) X(popleft) X(dispatch) X(stopping) X(services) X(monotonic) X(timeout) \
  X(endpoint) X(msg_type) X(SERVE_SLICE_MS) X(poll) X(_socks) X(_by_sock) X(closed) \
  X(underlying) X(handle_frames) X(idles) X(run_one) X(skip) X(error) X(_zmqio) \
  X(has_input) X(zmq_poll) X(recv_frames) X(time) X(BridgeTimeout)

#define WSDECL(n) static PyObject *w_##n;
W_STRS(WSDECL)
#undef WSDECL

static PyObject *kw_skip, *thousand_int;

static void
count_sat(unsigned long long *c)
{ if ( *c < ULLONG_MAX )
    (*c)++;
}

/* module.name is still the function engine/held.py found (1, 0; -1 error) */
static int
still(PyObject *module, PyObject *name, PyObject *want)
{ return phx_attr_is(module, name, want);
}

/* the class's attribute `name` is still `want` (a function of the class
   found by engine/held.py): 1, 0 */
static int
class_still(HeldWait *self, PyObject *name, PyObject *want)
{ PyObject *v = _PyType_Lookup((PyTypeObject *)self->r[W_group_type], name);	/* borrowed, no Python runs */
  return v == want;
}

/* `svc, msg, pending = item; svc.dispatch(msg, pending)`, the unpacking's
   errors as Python's: 0, or -1 */
static int
dispatch_item(PyObject *item)
{ PyObject *seq = PySequence_Fast(item, "cannot unpack non-iterable object");
  if ( seq == NULL )
    return -1;
  Py_ssize_t n = PySequence_Fast_GET_SIZE(seq);
  if ( n != 3 )
  { if ( n > 3 )
      PyErr_SetString(PyExc_ValueError, "too many values to unpack (expected 3)");
    else
      PyErr_Format(PyExc_ValueError, "not enough values to unpack (expected 3, got %zd)", n);
    Py_DECREF(seq);
    return -1;
  }
  PyObject *b[3] = { PySequence_Fast_GET_ITEM(seq, 0), PySequence_Fast_GET_ITEM(seq, 1),
		     PySequence_Fast_GET_ITEM(seq, 2) };
  PyObject *v = PyObject_VectorcallMethod(w_dispatch, b, 3 | PY_VECTORCALL_ARGUMENTS_OFFSET, NULL);
  Py_DECREF(seq);				/* it held the three */
  if ( v == NULL )
    return -1;
  Py_DECREF(v);
  return 0;
}

/* Group.run_one's body (`svc, msg, pending = self.queue.popleft();
   svc.dispatch(msg, pending)`), or the method itself when it was replaced:
   0, or -1 with the error */
static int
run_one(HeldWait *self, PyObject *group, PyObject *queue)
{ if ( !class_still(self, w_run_one, self->r[W_run_one_fn]) )
  { PyObject *a[1] = { group };
    PyObject *v = PyObject_VectorcallMethod(w_run_one, a, 1 | PY_VECTORCALL_ARGUMENTS_OFFSET, NULL);
    count_sat(&self->python_turns);
    if ( v == NULL )
      return -1;
    Py_DECREF(v);
    return 0;
  }
  PyObject *a[1] = { queue };
  PyObject *item = PyObject_VectorcallMethod(w_popleft, a, 1 | PY_VECTORCALL_ARGUMENTS_OFFSET, NULL);
  if ( item == NULL )
    return -1;
  int rc = dispatch_item(item);
  Py_DECREF(item);
  return rc;
}

/* `while self.queue: self.run_one()`: 0, or -1 */
static int
run_queue(HeldWait *self, PyObject *group)
{ for(;;)
  { PyObject *queue = PyObject_GetAttr(group, s_queue);
    if ( queue == NULL )
      return -1;
    int t = PyObject_IsTrue(queue);
    if ( t <= 0 )
    { Py_DECREF(queue);
      return t;
    }
    t = run_one(self, group, queue);
    Py_DECREF(queue);
    if ( t < 0 )
      return -1;
  }
}

/* group.stopping(): `any(s.stopping for s in self.services)`, or the
   method when it was replaced (1, 0; -1 error) */
static int
group_stopping(HeldWait *self, PyObject *group)
{ if ( !class_still(self, w_stopping, self->r[W_stopping_fn]) )
  { PyObject *a[1] = { group };
    PyObject *v = PyObject_VectorcallMethod(w_stopping, a, 1 | PY_VECTORCALL_ARGUMENTS_OFFSET, NULL);
    count_sat(&self->python_turns);
    if ( v == NULL )
      return -1;
    int t = PyObject_IsTrue(v);
    Py_DECREF(v);
    return t;
  }
  PyObject *services = PyObject_GetAttr(group, w_services);
  if ( services == NULL )
    return -1;
  PyObject *it = PyObject_GetIter(services);
  Py_DECREF(services);
  if ( it == NULL )
    return -1;
  int found = 0;
  PyObject *s;
  while ( (s = PyIter_Next(it)) != NULL )
  { PyObject *v = PyObject_GetAttr(s, w_stopping);
    Py_DECREF(s);
    if ( v == NULL )
    { found = -1;
      break;
    }
    found = PyObject_IsTrue(v);
    Py_DECREF(v);
    if ( found != 0 )
      break;
  }
  Py_DECREF(it);
  if ( found == 0 && PyErr_Occurred() )
    return -1;
  return found;
}

/* The libzmq handle of `sock` when it is an open zmq.Socket: 1 with *h,
   0 (not one: the Python function polls it), -1 error */
static int
sock_handle(HeldWait *self, PyObject *sock, void **h)
{ int b = PyObject_IsInstance(sock, self->r[W_socket_type]);
  if ( b <= 0 )
    return b;
  PyObject *u = PyObject_GetAttr(sock, w_underlying);
  if ( u == NULL )
    return -1;
  size_t v = PyLong_Check(u) ? PyLong_AsSize_t(u) : 0;
  Py_DECREF(u);
  if ( v == (size_t)-1 && PyErr_Occurred() )
  { PyErr_Clear();			/* the Python function meets what this is */
    return 0;
  }
  *h = (void *)v;
  return v != 0;
}

/* wire.has_input(sock): a zero-timeout poll of the one socket, compiled
   when wire's has_input and zmq_poll are the ones found (1, 0; -1 error) */
static int
has_input(HeldWait *self, PyObject *sock)
{ PyObject **r = self->r;
  int b = still(r[W_wire], w_has_input, r[W_has_input]);
  if ( b > 0 )
    b = still(r[W_wire], w_zmq_poll, r[W_zmq_poll]);
  void *h = NULL;
  if ( b > 0 )
    b = sock_handle(self, sock, &h);
  if ( b < 0 )
    return -1;
  if ( b == 0 )
  { PyObject *fn = PyObject_GetAttr(r[W_wire], w_has_input);
    if ( fn == NULL )
      return -1;
    PyObject *v = PyObject_CallOneArg(fn, sock);
    Py_DECREF(fn);
    count_sat(&self->python_turns);
    if ( v == NULL )
      return -1;
    int t = PyObject_IsTrue(v);
    Py_DECREF(v);
    return t;
  }
  short ev = 1, rev = 0;		/* ZMQ_POLLIN */
  if ( self->zmq->poll(&h, &ev, &rev, 1, 0) < 0 )
    return -1;
  return rev > 0;			/* bool(the list of the items with events) */
}

/* `a, b = obj` of a for loop's item: a sequence of 2 (new reference, read
   with PySequence_Fast_GET_ITEM), or NULL with the unpacking's ValueError
   or TypeError */
static PyObject *
unpack2(PyObject *obj)
{ PyObject *seq = PySequence_Fast(obj, "cannot unpack non-iterable object");
  if ( seq == NULL )
    return NULL;
  Py_ssize_t n = PySequence_Fast_GET_SIZE(seq);
  if ( n != 2 )
  { if ( n > 2 )
      PyErr_SetString(PyExc_ValueError, "too many values to unpack (expected 2)");
    else
      PyErr_Format(PyExc_ValueError, "not enough values to unpack (expected 2, got %zd)", n);
    Py_DECREF(seq);
    return NULL;
  }
  return seq;
}

/* wire.recv_frames(sock): bridge/_zmqio.c's recv_frames(sock.underlying)
   when wire's recv_frames is the one found and it is compiled, else the
   Python function (new reference, or NULL) */
static PyObject *
recv_frames(HeldWait *self, PyObject *sock)
{ PyObject **r = self->r;
  int b = still(r[W_wire], w_recv_frames, r[W_recv_frames]);
  if ( b > 0 )				/* recv_frames' own `if _zmqio is not None` */
    b = still(r[W_wire], w__zmqio, r[W_zmqio]);
  if ( b < 0 )
    return NULL;
  if ( b )
  { PyObject *u = PyObject_GetAttr(sock, w_underlying);	/* wire.recv_frames: sock.underlying */
    if ( u == NULL )
      return NULL;
    PyObject *v = PyObject_CallOneArg(r[W_zrecv], u);
    Py_DECREF(u);
    return v;
  }
  PyObject *fn = PyObject_GetAttr(r[W_wire], w_recv_frames);
  if ( fn == NULL )
    return NULL;
  PyObject *v = PyObject_CallOneArg(fn, sock);
  Py_DECREF(fn);
  count_sat(&self->python_turns);
  return v;
}

/* The ready sockets of `socks` (the group's [(sock, POLLIN), ...]) within
   timeout_ms: wire.zmq_poll(socks, timeout_ms)'s list, made by the C API's
   poll when wire.zmq_poll is the one found and every item is an open
   zmq.Socket with an int's events (new reference, or NULL) */
static PyObject *
ready_socks(HeldWait *self, PyObject *socks, PyObject *timeout)
{ PyObject **r = self->r;
  void *h[ZMQIO_POLL_MAX];
  PyObject *sk[ZMQIO_POLL_MAX];		/* the sockets, held from their read to the result */
  short ev[ZMQIO_POLL_MAX], rev[ZMQIO_POLL_MAX];
  long tmo = 0;
  Py_ssize_t n = 0, held_n = 0;
  PyObject *out = NULL;
  int b = still(r[W_wire], w_zmq_poll, r[W_zmq_poll]);

  if ( b > 0 )
    b = PyList_CheckExact(socks) && PyList_GET_SIZE(socks) >= 1 && PyList_GET_SIZE(socks) <= ZMQIO_POLL_MAX;
  if ( b > 0 )
  { tmo = PyLong_AsLong(timeout);
    if ( tmo == -1 && PyErr_Occurred() )
      return NULL;
    b = tmo > 0 && tmo <= INT_MAX;	/* pyzmq's C int timeout */
  }
  if ( b > 0 )
  { n = PyList_GET_SIZE(socks);
    for(Py_ssize_t i = 0; i < n && b > 0; i++)
    { PyObject *it = PyList_GET_ITEM(socks, i);
      if ( !PyTuple_CheckExact(it) || PyTuple_GET_SIZE(it) != 2 || !PyLong_CheckExact(PyTuple_GET_ITEM(it, 1)) )
      { b = 0;
	break;
      }
      long e = PyLong_AsLong(PyTuple_GET_ITEM(it, 1));
      if ( e == -1 && PyErr_Occurred() )
      { PyErr_Clear();
	b = 0;
	break;
      }
      if ( e < SHRT_MIN || e > SHRT_MAX )
      { b = 0;
	break;
      }
      ev[i] = (short)e;
      sk[i] = Py_NewRef(PyTuple_GET_ITEM(it, 0));	/* sock_handle can run Python code */
      held_n = i + 1;
      b = sock_handle(self, sk[i], &h[i]);
    }
    /* the list must be the same length after the reads above */
    if ( b > 0 && PyList_GET_SIZE(socks) != n )
      b = 0;
  }
  if ( b < 0 )
    goto done;
  if ( b == 0 )
  { PyObject *fn = PyObject_GetAttr(r[W_wire], w_zmq_poll);
    if ( fn != NULL )
    { PyObject *a[2] = { socks, timeout };
      out = PyObject_Vectorcall(fn, a, 2, NULL);
      Py_DECREF(fn);
      count_sat(&self->python_turns);
    }
    goto done;
  }
  if ( self->zmq->poll(h, ev, rev, (int)n, tmo) < 0 )
    goto done;
  out = PyList_New(0);
  for(Py_ssize_t i = 0; out != NULL && i < n; i++)
  { if ( rev[i] > 0 )			/* pyzmq: only the items with events, (socket, revents) */
    { PyObject *pair = Py_BuildValue("(Oi)", sk[i], (int)rev[i]);
      if ( pair == NULL || PyList_Append(out, pair) < 0 )
	Py_CLEAR(out);
      Py_XDECREF(pair);
    }
  }
done:
  for(Py_ssize_t i = 0; i < held_n; i++)
    Py_DECREF(sk[i]);
  return out;
}

/* group.poll(timeout, skip=None) with timeout an int > 0: Group.poll's
   body, or the method itself (replaced on the class, or another timeout):
   0, or -1 with the error */
static int
group_poll(HeldWait *self, PyObject *group, PyObject *timeout)
{ int b = class_still(self, w_poll, self->r[W_poll_fn]);
  if ( b )
  { long t = PyLong_CheckExact(timeout) ? PyLong_AsLong(timeout) : 0;
    if ( t == -1 && PyErr_Occurred() )
      return -1;
    b = t > 0;
  }
  if ( !b )
  { PyObject *a[3] = { group, timeout, Py_None };
    PyObject *v = PyObject_VectorcallMethod(w_poll, a, 2 | PY_VECTORCALL_ARGUMENTS_OFFSET, kw_skip);
    count_sat(&self->python_turns);
    if ( v == NULL )
      return -1;
    Py_DECREF(v);
    return 0;
  }
  if ( run_queue(self, group) < 0 )
    return -1;
  /* (a timeout > 0: no zero-timeout rule) */
  PyObject *socks = PyObject_GetAttr(group, w__socks);
  if ( socks == NULL )
    return -1;
  PyObject *ready = NULL;
  int t = PyObject_IsTrue(socks);	/* `... if socks else []` */
  if ( t > 0 )
    ready = ready_socks(self, socks, timeout);
  else if ( t == 0 )
    ready = PyList_New(0);
  Py_DECREF(socks);
  if ( ready == NULL )
    return -1;
  PyObject *it = PyObject_GetIter(ready);
  Py_DECREF(ready);
  if ( it == NULL )
    return -1;
  PyObject *pair, *by = NULL;
  int rc = 0;
  while ( rc == 0 && (pair = PyIter_Next(it)) != NULL )
  { PyObject *sock = NULL, *svc = NULL;
    PyObject *ps = unpack2(pair);
    if ( ps == NULL )
      rc = -1;
    else
    { sock = Py_NewRef(PySequence_Fast_GET_ITEM(ps, 0));
      Py_DECREF(ps);
      if ( (by = PyObject_GetAttr(group, w__by_sock)) == NULL || (svc = PyObject_GetItem(by, sock)) == NULL )
	rc = -1;
      Py_CLEAR(by);
    }
    Py_DECREF(pair);
    while ( rc == 0 )			/* while not sock.closed: */
    { PyObject *c = PyObject_GetAttr(sock, w_closed);
      int closed = c ? PyObject_IsTrue(c) : -1;
      Py_XDECREF(c);
      if ( closed != 0 )
      { rc = closed < 0 ? -1 : 0;
	break;
      }
      PyObject *hf = PyObject_GetAttr(svc, w_handle_frames);	/* looked up before the receive */
      PyObject *frames = hf ? recv_frames(self, sock) : NULL;
      if ( frames == NULL )
      { Py_XDECREF(hf);
	rc = -1;
	break;
      }
      PyObject *v = PyObject_CallOneArg(hf, frames);
      Py_DECREF(hf);
      Py_DECREF(frames);
      if ( v == NULL )
      { rc = -1;
	break;
      }
      Py_DECREF(v);
      /* if sock.closed or not wire.has_input(sock): break */
      c = PyObject_GetAttr(sock, w_closed);
      closed = c ? PyObject_IsTrue(c) : -1;
      Py_XDECREF(c);
      if ( closed != 0 )
      { rc = closed < 0 ? -1 : 0;
	break;
      }
      int more = has_input(self, sock);
      if ( more <= 0 )
      { rc = more;
	break;
      }
    }
    Py_XDECREF(sock);
    Py_XDECREF(svc);
    if ( rc < 0 )
      break;
  }
  Py_DECREF(it);
  if ( rc < 0 || PyErr_Occurred() )
    return -1;
  /* for svc, idle in self.idles: if svc is not skip: idle() */
  PyObject *idles = PyObject_GetAttr(group, w_idles);
  if ( idles == NULL )
    return -1;
  it = PyObject_GetIter(idles);
  Py_DECREF(idles);
  if ( it == NULL )
    return -1;
  PyObject *pr;
  while ( rc == 0 && (pr = PyIter_Next(it)) != NULL )
  { PyObject *seq = unpack2(pr);
    Py_DECREF(pr);
    if ( seq == NULL )
    { rc = -1;
      break;
    }
    if ( PySequence_Fast_GET_ITEM(seq, 0) == Py_None )	/* `svc is not skip`, skip None */
    { Py_DECREF(seq);
      continue;
    }
    PyObject *idle = Py_NewRef(PySequence_Fast_GET_ITEM(seq, 1));
    Py_DECREF(seq);
    PyObject *v = PyObject_CallNoArgs(idle);
    Py_DECREF(idle);
    if ( v == NULL )
      rc = -1;
    Py_XDECREF(v);
  }
  Py_DECREF(it);
  return rc < 0 || PyErr_Occurred() ? -1 : 0;
}

/* `now + call.timeout`'s and the wait's arithmetic, on Python objects as
   the Python line makes it:
   max(0, min(SERVE_SLICE_MS, int((deadline - now) * 1000))) (new
   reference, or NULL) */
static PyObject *
slice_left(PyObject *slice, PyObject *deadline, PyObject *now)
{ PyObject *d = PyNumber_Subtract(deadline, now);
  PyObject *ms = d ? PyNumber_Multiply(d, thousand_int) : NULL;
  Py_XDECREF(d);
  PyObject *i = ms ? PyNumber_Long(ms) : NULL;
  Py_XDECREF(ms);
  if ( i == NULL )
    return NULL;
  /* min(a, b): b if b < a else a; max(0, c): c if c > 0 else 0 */
  int lt = PyObject_RichCompareBool(i, slice, Py_LT);
  if ( lt < 0 )
  { Py_DECREF(i);
    return NULL;
  }
  PyObject *m = lt ? i : slice;
  int gt = PyObject_RichCompareBool(m, zero_int, Py_GT);
  PyObject *out = gt < 0 ? NULL : Py_NewRef(gt ? m : zero_int);
  Py_DECREF(i);
  return out;
}

static PyObject *
HeldWait_call(HeldWait *self, PyObject *args, PyObject *kwargs)
{ if ( !self->ready )
  { PyErr_SetString(PyExc_TypeError, "engine._held.HeldWait: not initialised (call HeldWait(refs))");
    return NULL;
  }
  PyObject **r = self->r;
  PyObject *call, *serve = NULL;
  /* wait_reply(call, serve=<not None>) only */
  if ( !PyTuple_CheckExact(args) || PyTuple_GET_SIZE(args) != 1 || kwargs == NULL ||
       !PyDict_CheckExact(kwargs) || PyDict_GET_SIZE(kwargs) != 1 )
    goto python;
  call = PyTuple_GET_ITEM(args, 0);
  serve = PyDict_GetItemWithError(kwargs, s_serve);
  if ( serve == NULL )
  { if ( PyErr_Occurred() )
      return NULL;
    goto python;
  }
  if ( serve == Py_None || Py_TYPE(call) != (PyTypeObject *)r[W_local_call] )
    goto python;
  { int b = phx_attr_is(r[W_client], s_group, r[W_group]);
    if ( b < 0 )
      return NULL;
    if ( !b )
      goto python;
  }

  PyObject *group = r[W_group];
  PyObject *deadline = NULL, *reply = NULL, *result = NULL;
  PyObject *queue = PyObject_GetAttr(group, s_queue);	/* `queue = group.queue`, once */
  if ( queue == NULL )
    return NULL;
  Py_INCREF(call);
  Py_INCREF(serve);
  count_sat(&self->done);
  for(;;)
  { /* while call.reply is None: */
    if ( (reply = PyObject_GetAttr(call, w_reply)) == NULL )
      goto error;
    if ( reply != Py_None )
      break;
    Py_CLEAR(reply);
    /* if queue: svc, msg, pending = queue.popleft(); svc.dispatch(...); continue */
    { int t = PyObject_IsTrue(queue);
      if ( t < 0 )
	goto error;
      if ( t > 0 )
      { PyObject *a[1] = { queue };
	PyObject *item = PyObject_VectorcallMethod(w_popleft, a, 1 | PY_VECTORCALL_ARGUMENTS_OFFSET, NULL);
	if ( item == NULL )
	  goto error;
	t = dispatch_item(item);
	Py_DECREF(item);
	if ( t < 0 )
	  goto error;
	continue;
      }
    }
    /* if serve is not None and group.stopping(): the Python raises BridgeAborted */
    { int t = group_stopping(self, group);
      if ( t < 0 )
	goto error;
      if ( t )
	goto python_now;
    }
    /* now = time.monotonic(); the deadline; the timeout */
    PyObject *now;
    { PyObject *tm = PyObject_GetAttr(r[W_inproc], w_time);	/* bridge.inproc's `time` */
      PyObject *fn = tm ? PyObject_GetAttr(tm, w_monotonic) : NULL;
      Py_XDECREF(tm);
      if ( fn == NULL )
	goto error;
      now = PyObject_CallNoArgs(fn);
      Py_DECREF(fn);
      if ( now == NULL )
	goto error;
    }
    if ( deadline == NULL )
    { PyObject *tmo = PyObject_GetAttr(call, w_timeout);
      if ( tmo == NULL )
      { Py_DECREF(now);
	goto error;
      }
      if ( tmo != Py_None )
      { deadline = PyNumber_Add(now, tmo);
	if ( deadline == NULL )
	{ Py_DECREF(tmo);
	  Py_DECREF(now);
	  goto error;
	}
      }
      Py_DECREF(tmo);
    }
    if ( deadline != NULL )
    { int ge = PyObject_RichCompareBool(now, deadline, Py_GE);
      if ( ge != 0 )
      { Py_DECREF(now);
	if ( ge > 0 )
	{ /* raise BridgeTimeout(self.endpoint, 1, call.msg_type) */
	  PyObject *ep = PyObject_GetAttr(r[W_client], w_endpoint);
	  PyObject *mt = ep ? PyObject_GetAttr(call, w_msg_type) : NULL;
	  PyObject *cls = mt ? PyObject_GetAttr(r[W_inproc], w_BridgeTimeout) : NULL;
	  PyObject *exc = cls ? PyObject_CallFunction(cls, "OiO", ep, 1, mt) : NULL;
	  Py_XDECREF(cls);
	  if ( exc != NULL )
	  { PyErr_SetObject((PyObject *)Py_TYPE(exc), exc);
	    Py_DECREF(exc);
	  }
	  Py_XDECREF(ep);
	  Py_XDECREF(mt);
	}
	goto error;
      }
    }
    /* wait_ms = SERVE_SLICE_MS if deadline is None else max(0, min(SERVE_SLICE_MS, ...)) */
    PyObject *slice = PyObject_GetAttr(r[W_inproc], w_SERVE_SLICE_MS);
    PyObject *wait_ms = slice == NULL ? NULL : deadline == NULL ? Py_NewRef(slice)
		      : slice_left(slice, deadline, now);
    Py_XDECREF(slice);
    Py_DECREF(now);
    if ( wait_ms == NULL )
      goto error;
    /* group.poll(wait_ms, skip=None): serve is given */
    int rc = group_poll(self, group, wait_ms);
    Py_DECREF(wait_ms);
    if ( rc < 0 )
      goto error;
  }
  /* an error reply: the Python raises its BridgeRefused */
  { PyObject *ty = PyDict_CheckExact(reply) ? PyDict_GetItemWithError(reply, s_type) : NULL;
    if ( ty == NULL && PyErr_Occurred() )
      goto error;
    if ( ty == NULL || !PyUnicode_CheckExact(ty) || PyUnicode_Compare(ty, w_error) == 0 )
    { Py_CLEAR(reply);
      goto python_now;
    }
  }
  result = reply;
  reply = NULL;
  goto out;

python_now:				/* the Python wait from here: it does nothing else first */
  result = PyObject_Call(r[W_orig], args, kwargs);
  goto out;
error:
  result = NULL;
out:
  Py_XDECREF(reply);
  Py_XDECREF(deadline);
  Py_DECREF(queue);
  Py_DECREF(call);
  Py_DECREF(serve);
  return result;

python:
  count_sat(&self->python);
  return PyObject_Call(r[W_orig], args, kwargs);
}

/* -- the type ------------------------------------------------------------ */

static int
HeldWait_init(HeldWait *self, PyObject *args, PyObject *kwds)
{ PyObject *refs;
  static char *kwlist[] = { "refs", NULL };

  self->ready = 0;
  if ( !PyArg_ParseTupleAndKeywords(args, kwds, "O!:HeldWait", kwlist, &PyDict_Type, &refs) )
    return -1;
  const zmqio_api *api = (const zmqio_api *)PyCapsule_Import(ZMQIO_API_NAME, 0);
  if ( api == NULL )
    return -1;
  if ( !api->bound() || api->poll == NULL )
  { PyErr_SetString(PyExc_ImportError, "HeldWait: bridge._zmqio is not bound to libzmq (bridge.wire.COMPILED)");
    return -1;
  }
  if ( phx_read_refs(refs, wref_names, N_WREFS, self->r, "HeldWait") < 0 )
    return -1;
  if ( !PyType_Check(self->r[W_group_type]) || !PyType_Check(self->r[W_local_call]) ||
       !PyType_Check(self->r[W_socket_type]) )
  { PyErr_SetString(PyExc_TypeError, "HeldWait: group_type, local_call and socket_type must be classes");
    return -1;
  }
  self->zmq = api;
  self->ready = 1;
  return 0;
}

static int
HeldWait_traverse(HeldWait *self, visitproc visit, void *arg)
{ return phx_visit_refs(self->r, N_WREFS, visit, arg);
}

static int
HeldWait_clear(HeldWait *self)
{ self->ready = 0;
  phx_clear_refs(self->r, N_WREFS);
  return 0;
}

static void
HeldWait_dealloc(HeldWait *self)
{ PyObject_GC_UnTrack(self);
  HeldWait_clear(self);
  Py_TYPE(self)->tp_free((PyObject *)self);
}

static PyObject *
HeldWait_get_counts(HeldWait *self, void *closure)
{ (void)closure;
  return Py_BuildValue("(KKK)", self->done, self->python, self->python_turns);
}

static PyObject *
HeldWait_get_orig_attr(HeldWait *self, void *closure)
{ if ( !self->ready )
  { PyErr_SetString(PyExc_AttributeError, (const char *)closure);
    return NULL;
  }
  return PyObject_GetAttrString(self->r[W_orig], (const char *)closure);
}

static PyGetSetDef HeldWait_getset[] =
{ { "counts", (getter)HeldWait_get_counts, NULL,
    "(waits made here, waits left to the Python wait_reply, turns made by a Python function), "
    "each saturating", NULL },
  { "__qualname__", (getter)HeldWait_get_orig_attr, NULL, "the Python wait's", "__qualname__" },
  { "__module__", (getter)HeldWait_get_orig_attr, NULL, "the Python wait's", "__module__" },
  { NULL, NULL, NULL, NULL, NULL }
};

static PyTypeObject HeldWaitType =
{ PyVarObject_HEAD_INIT(NULL, 0)
  .tp_name = "engine._held.HeldWait",
  .tp_basicsize = sizeof(HeldWait),
  .tp_flags = Py_TPFLAGS_DEFAULT | Py_TPFLAGS_HAVE_GC,
  .tp_doc = "HeldWait(refs): an in-process LocalClient's wait_reply(call, serve=svc) in one call "
	    "(the held tick's wait), the Python wait_reply for anything else. See engine/_held.c "
	    "and engine/held.py.",
  .tp_new = PyType_GenericNew,
  .tp_init = (initproc)HeldWait_init,
  .tp_dealloc = (destructor)HeldWait_dealloc,
  .tp_traverse = (traverseproc)HeldWait_traverse,
  .tp_clear = (inquiry)HeldWait_clear,
  .tp_call = (ternaryfunc)HeldWait_call,
  .tp_getset = HeldWait_getset,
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
  if ( PyType_Ready(&FixNavType) < 0 || PyType_Ready(&HeldWaitType) < 0 )
    return NULL;
#define WSINIT(n) if ( !(w_##n = PyUnicode_InternFromString(#n)) ) return NULL;
  W_STRS(WSINIT)
#undef WSINIT
  if ( !(kw_skip = Py_BuildValue("(O)", w_skip)) || !(thousand_int = PyLong_FromLong(1000)) )
    return NULL;
  PyObject *m = PyModule_Create(&module);
  if ( m == NULL )
    return NULL;
  if ( PyModule_AddObjectRef(m, "FixNav", (PyObject *)&FixNavType) < 0 ||
       PyModule_AddObjectRef(m, "HeldWait", (PyObject *)&HeldWaitType) < 0 )
  { Py_DECREF(m);
    return NULL;
  }
  return m;
}
