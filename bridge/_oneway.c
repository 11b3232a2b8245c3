/*  bridge/_oneway.c: the lockstep ring's usual one-way message, received and
    sent in one call each.

    The ring (docs/INTERFACES.md, "The lockstep ring") moves three one-way
    messages a tick.  In Python each one costs its receiver some ten calls
    (bridge.service.Service._handle_oneway: decode and validate of the
    message and of each attached one, the split at PASSED, the attached
    types' check, dispatch) and its sender six (bridge.client.Sender.send,
    send_bytes, encode and validate of each message made, wire.send_frames);
    a ping takes neither path.  These two functions do the same work in C:

      receive(service, frames) -> True, or NotImplemented
          Service._handle_oneway of [identity, ONEWAY, message, ATTACHED,
          ...]: decode (orjson.loads) and the compiled schema check
          (bridge._schemacheck.accept_spec with bridge.schema's table) of
          the message and each attached one, the count of attached and
          passed ones, the types the message may carry, the peer's growing
          seq, then the Pending and the handler, as Service.dispatch calls
          it.  Anything unusual (a frame that is not bytes, a message
          orjson or the compiled check does not take as it is, too many
          attached, a type it may not carry, a replayed seq, a type with no
          handler, a service whose schema is not bridge.schema's) answers
          NotImplemented before anything changed: the caller then runs the
          Python path, which refuses or normalises as it always did.  A
          handler that raises an Exception is handed to
          service._handler_failed(msg, pending, exc), dispatch's own answer.
      send(sender, first, seq, attach, passed) -> None, or NotImplemented
          bridge.client.Sender.send / send_bytes: `first` a dict (given
          `seq`, checked and encoded) or bytes (passed on as they are), the
          dicts among `attach` and `passed` given `seq` and encoded, the
          frames [ONEWAY, first, ATTACHED, attach..., PASSED, passed...]
          sent without blocking through bridge/_zmqio.c's C API (the
          capsule of bridge/_zmqio_api.h), then sender.last_seq raised.
          NotImplemented, nothing sent, when a message is not a plain dict
          that the compiled check takes as it is (bridge.schema.encode then
          normalises it or names what is wrong), orjson does not encode it,
          it is over the size limit, or the wire is not compiled.  A libzmq
          error raises pyzmq's exception, as wire.send_frames does.

    init(...) is given, once, the Python objects these use
    (bridge/oneway.py).  Every object read from a dict is held (a strong
    reference) across any call that could run Python code.  Counts and
    timings: docs/PERFORMANCE.md 17.svc. */

#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include "_zmqio_api.h"
#include "_service_capi.h"

static struct
{ PyObject *loads, *dumps;		/* orjson's */
  PyObject *accept_spec, *fast;		/* bridge._schemacheck.accept_spec, bridge.schema._FAST */
  PyObject *fast_received;		/* the same checks, other spec objects: see decode_usual */
  PyObject *schema;			/* bridge.schema.SCHEMA */
  PyObject *pending_type, *defer;	/* bridge.service.Pending, DEFER */
  PyObject *oneway, *attached, *passed;	/* bridge.wire's marker frames (bytes) */
  Py_ssize_t max_bytes, max_attached, seq_memory;
  const zmqio_api *zmq;			/* bridge/_zmqio.c's C API, or NULL: send declines */
  int ready;
  /* where Pending's slots are in its instances (offsets of its member
     descriptors, in __init__'s order), or pending_slots 0: Pending is
     called instead (its __slots__ are not the eight of bridge.service) */
  Py_ssize_t pending_off[P_SLOTS];
  int pending_slots;
} G;

/* interned attribute and key names */
static PyObject *one;			/* 1 */
static PyObject *s_type, *s_seq, *s_schema, *s_handlers, *s_attachable, *s_last_seq_map, *s_handled,
		*s_reply, *s_handler_failed, *s_sock, *s_underlying, *s_last_seq;

#define DECLINE() do { Py_INCREF(Py_NotImplemented); return Py_NotImplemented; } while (0)

/* bridge.schema.decode(data) when it takes its usual way: the message, else
   NULL, no exception set (bridge/_service_capi.h, svc_decode_usual, says
   why the check's entries are G.fast_received, copies of _FAST's) */
static PyObject *
decode_usual(PyObject *data)
{ return svc_decode_usual(data, G.max_bytes, G.loads, G.fast_received, G.accept_spec, s_type);
}

/* bridge.schema.encode({**m, "seq": seq}) when it takes its usual way: the
   bytes (a new reference), else NULL, no exception set */
static PyObject *
encode_usual(PyObject *m, PyObject *seq)
{ PyObject *c = svc_checked_copy(m, seq, G.fast, G.accept_spec, s_type, s_seq), *data;

  if ( !c )
    return NULL;
  data = svc_dumps_usual(c, G.dumps, G.max_bytes);
  Py_DECREF(c);
  return data;
}

/* -- receive --------------------------------------------------------------- */

/* what receive() holds; every pointer a strong reference or NULL */
typedef struct
{ PyObject *fr, *handlers, *attachable, *last_seq, *msg, *type, *seq, *attached, *passed, *handler;
  PyObject *envelope, *pending, *result;
  int known;				/* the peer's last seq is remembered */
} Recv;

static void
recv_clear(Recv *r)
{ Py_XDECREF(r->fr); Py_XDECREF(r->handlers); Py_XDECREF(r->attachable); Py_XDECREF(r->last_seq);
  Py_XDECREF(r->msg); Py_XDECREF(r->type); Py_XDECREF(r->seq); Py_XDECREF(r->attached);
  Py_XDECREF(r->passed); Py_XDECREF(r->handler); Py_XDECREF(r->envelope); Py_XDECREF(r->pending);
  Py_XDECREF(r->result);
}

/* the checks of Service._handle_oneway, in its order, none of which
   changes anything: 1 all passed (r filled for the dispatch), 0 decline */
static int
recv_check(PyObject *service, PyObject *frames, Recv *r)
{ PyObject *const *f;
  Py_ssize_t n, i, ip;

  if ( !PyList_CheckExact(frames) || (n = PyList_GET_SIZE(frames)) < 3 )
    return 0;
  /* the frames as they are now: the list is not ours, and handlers run later */
  if ( !(r->fr = PyList_AsTuple(frames)) )
    return 0;
  f = &PyTuple_GET_ITEM(r->fr, 0);
  for(i = 0; i < n; i++)
    if ( !PyBytes_CheckExact(f[i]) )
      return 0;
  /* the usual frames: [identity, ONEWAY, message] or [identity, ONEWAY, message, ATTACHED, ...] */
  if ( !svc_bytes_eq(f[1], G.oneway) || svc_bytes_eq(f[2], G.attached) || (n > 3 && !svc_bytes_eq(f[3], G.attached)) )
    return 0;
  if ( !svc_usual_schema(service, s_schema, G.schema) )
    return 0;
  if ( !(r->handlers = svc_dict_attr(service, s_handlers)) || !(r->attachable = svc_dict_attr(service, s_attachable))
       || !(r->last_seq = svc_dict_attr(service, s_last_seq_map)) )
    return 0;
  if ( !(r->msg = decode_usual(f[2])) )
    return 0;
  r->type = PyDict_GetItemWithError(r->msg, s_type);	/* both there: accept_spec took the message */
  r->seq = PyDict_GetItemWithError(r->msg, s_seq);
  if ( !r->type || !r->seq || !PyLong_CheckExact(r->seq) )
  { PyErr_Clear();
    r->type = r->seq = NULL;
    return 0;
  }
  Py_INCREF(r->type);
  Py_INCREF(r->seq);
  if ( n > 4 )				/* extra frames: attached ones, then PASSED and passed ones */
  { Py_ssize_t na, np;
    for(ip = 4; ip < n && !svc_bytes_eq(f[ip], G.passed); ip++)
      ;
    na = ip - 4;
    np = ip < n ? n - ip - 1 : 0;
    if ( na + np > G.max_attached )
      return 0;
    if ( !(r->attached = PyList_New(0)) || !(r->passed = PyList_New(np)) )
    { PyErr_Clear();
      return 0;
    }
    for(i = 0; i < np; i++)
    { Py_INCREF(f[ip + 1 + i]);
      PyList_SET_ITEM(r->passed, i, f[ip + 1 + i]);
    }
    for(i = 4; i < ip; i++)
    { PyObject *a = decode_usual(f[i]);
      int rc = a ? PyList_Append(r->attached, a) : -1;
      Py_XDECREF(a);
      if ( rc < 0 )
      { PyErr_Clear();
	return 0;
      }
    }
    if ( na > 0 )			/* each of a type the message may carry (Service.on) */
    { PyObject *allowed = PyDict_GetItemWithError(r->attachable, r->type);
      int ok = 1;
      if ( !allowed || !PyFrozenSet_CheckExact(allowed) )
      { PyErr_Clear();
	return 0;
      }
      Py_INCREF(allowed);
      for(i = 0; i < na && ok; i++)
      { PyObject *at = PyDict_GetItemWithError(PyList_GET_ITEM(r->attached, i), s_type);
	ok = at != NULL && PyUnicode_CheckExact(at) && PySet_Contains(allowed, at) == 1;
      }
      Py_DECREF(allowed);
      PyErr_Clear();
      if ( !ok )
	return 0;
    }
  } else
  { r->attached = PyTuple_New(0);		/* Python's () for both */
    r->passed = PyTuple_New(0);
    if ( !r->attached || !r->passed )
    { PyErr_Clear();
      return 0;
    }
  }
  /* a handler for the type (else dispatch refuses it: `handlers.get(type)`
     None, which a handler registered as None is too) */
  if ( !(r->handler = svc_handler_for(r->handlers, r->type)) )
    return 0;
  /* the peer's seqs must grow (else refused) */
  return svc_seq_grows(r->last_seq, f[0], r->seq, &r->known);
}

/* Pending(envelope, seq, request_type, None, None, attached, True, passed),
   as its __init__ makes it (received_at = time.monotonic()), without the
   Python call when its eight slots were found */
static PyObject *
new_pending(PyObject *envelope, PyObject *seq, PyObject *type, PyObject *attached, PyObject *passed)
{ if ( !G.pending_slots )
  { PyObject *pa[8] = { envelope, seq, type, Py_None, Py_None, attached, Py_True, passed };
    return PyObject_Vectorcall(G.pending_type, pa, 8, NULL);
  }
  PyObject *v[P_SLOTS] = { envelope, seq, type, NULL, Py_None, attached, Py_True, passed };
  return svc_new_pending(G.pending_type, G.pending_off, v);
}

static PyObject *
receive(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{ Recv r;
  PyObject *service, *peer;

  (void)self;
  if ( nargs != 2 )
  { PyErr_Format(PyExc_TypeError, "receive() takes 2 arguments, got %zd", nargs);
    return NULL;
  }
  if ( !G.ready )
  { PyErr_SetString(PyExc_RuntimeError, "bridge._oneway: init() was not called");
    return NULL;
  }
  service = args[0];
  memset(&r, 0, sizeof r);
  if ( !recv_check(service, args[1], &r) )
  { recv_clear(&r);
    DECLINE();
  }
  /* from here on it is this message's: remember the peer's seq (the oldest
     peer forgotten first), then Pending and the handler, as dispatch does */
  peer = PyTuple_GET_ITEM(r.fr, 0);
  if ( svc_remember_seq(r.last_seq, peer, r.seq, r.known, G.seq_memory) < 0 )
    goto error;
  if ( !(r.envelope = PyList_New(2)) )
    goto error;
  for(int i = 0; i < 2; i++)
  { PyObject *e = PyTuple_GET_ITEM(r.fr, i);
    Py_INCREF(e);
    PyList_SET_ITEM(r.envelope, i, e);
  }
  if ( !(r.pending = new_pending(r.envelope, r.seq, r.type, r.attached, r.passed)) )
    goto error;
  if ( svc_run_handler(service, r.handler, r.msg, r.pending, G.defer, s_handler_failed, s_handled, one, s_reply,
		       &r.result) < 0 )
    goto error;
  recv_clear(&r);
  Py_RETURN_TRUE;

error:
  recv_clear(&r);
  return NULL;
}

/* -- send ------------------------------------------------------------------ */

/* append the frames of `ms` (an exact list or tuple: bytes as they are,
   dicts encoded with seq) to out: 1, or 0 to decline (no exception) */
static int
append_messages(PyObject *out, PyObject *ms, PyObject *seq)
{ Py_ssize_t n = PySequence_Fast_GET_SIZE(ms);

  for(Py_ssize_t i = 0; i < n; i++)
  { PyObject *m = PySequence_Fast_GET_ITEM(ms, i), *data;
    int rc;
    if ( PyBytes_CheckExact(m) )
    { Py_INCREF(m);
      data = m;
    } else
    { Py_INCREF(m);			/* the list is not ours: encode may run Python code */
      data = encode_usual(m, seq);
      Py_DECREF(m);
      if ( !data )
	return 0;
    }
    rc = PyList_Append(out, data);
    Py_DECREF(data);
    if ( rc < 0 )
    { PyErr_Clear();
      return 0;
    }
    if ( PySequence_Fast_GET_SIZE(ms) != n )	/* changed under us: the Python path */
      return 0;
  }
  return 1;
}

static PyObject *
send(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{ PyObject *sender, *first, *seq, *attach, *passed, *frames = NULL, *data = NULL, *sock = NULL, *und = NULL;
  void *handle;
  int rc;

  (void)self;
  if ( nargs != 5 )
  { PyErr_Format(PyExc_TypeError, "send() takes 5 arguments, got %zd", nargs);
    return NULL;
  }
  if ( !G.ready )
  { PyErr_SetString(PyExc_RuntimeError, "bridge._oneway: init() was not called");
    return NULL;
  }
  sender = args[0]; first = args[1]; seq = args[2]; attach = args[3]; passed = args[4];
  if ( !G.zmq || !G.zmq->bound() || !PyLong_CheckExact(seq)
       || !(PyList_CheckExact(attach) || PyTuple_CheckExact(attach))
       || !(PyList_CheckExact(passed) || PyTuple_CheckExact(passed)) )
    DECLINE();
  if ( !svc_usual_schema(sender, s_schema, G.schema) )
    DECLINE();
  if ( PyBytes_CheckExact(first) )
  { Py_INCREF(first);
    data = first;
  } else if ( !(data = encode_usual(first, seq)) )
    DECLINE();
  if ( !(frames = PyList_New(0)) || PyList_Append(frames, G.oneway) < 0 || PyList_Append(frames, data) < 0 )
    goto decline;
  if ( PySequence_Fast_GET_SIZE(attach) || PySequence_Fast_GET_SIZE(passed) )
  { if ( PyList_Append(frames, G.attached) < 0 || !append_messages(frames, attach, seq) )
      goto decline;
    if ( PySequence_Fast_GET_SIZE(passed) )
    { if ( PyList_Append(frames, G.passed) < 0 || !append_messages(frames, passed, seq) )
	goto decline;
    }
  }
  /* everything made: send as wire.send_frames does (errors are pyzmq's) */
  if ( !(sock = PyObject_GetAttr(sender, s_sock)) || !(und = PyObject_GetAttr(sock, s_underlying))
       || G.zmq->handle(und, &handle) < 0 )
    goto error;
  if ( G.zmq->send(handle, &PyList_GET_ITEM(frames, 0), PyList_GET_SIZE(frames), 1) < 0 )
    goto error;
  { /* if seq > self.last_seq: self.last_seq = seq */
    PyObject *last = PyObject_GetAttr(sender, s_last_seq);
    int gt;
    if ( !last )
      goto error;
    gt = PyObject_RichCompareBool(seq, last, Py_GT);
    Py_DECREF(last);
    if ( gt < 0 || (gt && PyObject_SetAttr(sender, s_last_seq, seq) < 0) )
      goto error;
  }
  rc = 0;
  goto done;
decline:
  PyErr_Clear();
  rc = 1;
  goto done;
error:
  rc = -1;
done:
  Py_XDECREF(und);
  Py_XDECREF(sock);
  Py_XDECREF(data);
  Py_XDECREF(frames);
  if ( rc < 0 )
    return NULL;
  if ( rc > 0 )
    DECLINE();
  Py_RETURN_NONE;
}

/* -- init ------------------------------------------------------------------ */

static PyObject *
init(PyObject *self, PyObject *args, PyObject *kw)
{ static char *names[] = { "loads", "dumps", "accept_spec", "fast", "fast_received", "schema", "pending_type",
			   "defer", "oneway", "attached", "passed", "max_bytes", "max_attached", "seq_memory",
			   "zmqio_api", NULL };
  PyObject *o[11], *cap;
  Py_ssize_t mb, ma, sm;

  (void)self;
  if ( G.ready )
  { PyErr_SetString(PyExc_RuntimeError, "bridge._oneway: init() was called already");
    return NULL;
  }
  if ( !PyArg_ParseTupleAndKeywords(args, kw, "OOOO!O!OOOSSSnnnO:init", names, &o[0], &o[1], &o[2],
				    &PyDict_Type, &o[3], &PyDict_Type, &o[10], &o[4], &o[5], &o[6], &o[7],
				    &o[8], &o[9], &mb, &ma, &sm, &cap) )
    return NULL;
  if ( mb < 0 || ma < 0 || sm < 1 )
  { PyErr_SetString(PyExc_ValueError, "bridge._oneway: init() limits must be positive");
    return NULL;
  }
  if ( cap != Py_None && !(G.zmq = PyCapsule_GetPointer(cap, ZMQIO_API_NAME)) )
    return NULL;
  for(int i = 0; i < 11; i++)
    Py_INCREF(o[i]);
  G.loads = o[0]; G.dumps = o[1]; G.accept_spec = o[2]; G.fast = o[3]; G.schema = o[4];
  G.pending_type = o[5]; G.defer = o[6]; G.oneway = o[7]; G.attached = o[8]; G.passed = o[9];
  G.fast_received = o[10];
  G.max_bytes = mb; G.max_attached = ma; G.seq_memory = sm;
  G.pending_slots = svc_find_pending_slots(G.pending_type, G.pending_off);
  G.ready = 1;
  Py_RETURN_NONE;
}

static PyObject *
pending_slots(PyObject *self, PyObject *unused)
{ (void)self; (void)unused;
  return PyBool_FromLong(G.pending_slots);
}

static PyMethodDef methods[] = {
  {"init", (PyCFunction)(void (*)(void))init, METH_VARARGS | METH_KEYWORDS,
   "init(loads=, dumps=, accept_spec=, fast=, fast_received=, schema=, pending_type=, defer=, oneway=, attached=, passed=, "
   "max_bytes=, max_attached=, seq_memory=, zmqio_api=): the objects receive and send use (once)"},
  {"pending_slots", pending_slots, METH_NOARGS,
   "pending_slots() -> bool: Pending is made without its __init__ (its eight slots found)"},
  {"receive", (PyCFunction)(void (*)(void))receive, METH_FASTCALL,
   "receive(service, frames) -> True (handled), or NotImplemented (nothing changed: the Python path)"},
  {"send", (PyCFunction)(void (*)(void))send, METH_FASTCALL,
   "send(sender, first, seq, attach, passed) -> None (sent), or NotImplemented (nothing sent)"},
  {NULL, NULL, 0, NULL}
};

static struct PyModuleDef module = {
  PyModuleDef_HEAD_INIT, "_oneway", "The lockstep ring's usual one-way message in one call each way.", -1,
  methods, NULL, NULL, NULL, NULL
};

PyMODINIT_FUNC
PyInit__oneway(void)
{ static const svc_name in[] = {
    { &s_type, "type" }, { &s_seq, "seq" }, { &s_schema, "schema" }, { &s_handlers, "handlers" },
    { &s_attachable, "attachable" }, { &s_last_seq_map, "_last_seq" }, { &s_handled, "handled" },
    { &s_reply, "reply" }, { &s_handler_failed, "_handler_failed" }, { &s_sock, "sock" },
    { &s_underlying, "underlying" }, { &s_last_seq, "last_seq" } };

  if ( svc_intern(in, sizeof in / sizeof in[0]) < 0 )
    return NULL;
  if ( !one && !(one = PyLong_FromLong(1)) )
    return NULL;
  return PyModule_Create(&module);
}
