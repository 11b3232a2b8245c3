/*  bridge/_reqrep.c: a service's usual request received, and its usual
    reply sent, in one call each.

    A request that comes on a service's socket ([identity, "", message]
    from a REQ socket: the strategic level's directive, the launcher's
    status, a ping) costs the Python path of bridge.service.Service some
    ten calls (handle_frames, wire.split_attached, schema.decode and
    validate, Pending.__init__, dispatch), and each reply eight more
    (Service.reply: the copy with the seq, _check_answers, encode and
    validate, the frames, wire.send_frames; or, for a caller in this
    process, bridge.inproc's Pending.local, the copies of the reply and of
    each attached message, each validated).  These two functions do the
    same work in C:

      receive(service, frames) -> True, or NotImplemented
          Service.handle_frames of a message with no attached frame that
          did not come one way: [envelope..., message].  Decode (orjson,
          then the compiled schema check of bridge.schema), the peer's
          growing seq (the oldest peer forgotten first), the Pending, the
          handler as Service.dispatch calls it, `handled` counted, and the
          reply through service.reply unless the handler deferred it.
          Anything unusual answers NotImplemented before anything changed
          (fewer than two frames, a frame that is not bytes, an ATTACHED
          frame, a one-way message, a message orjson or the compiled check
          does not take as it is, a replayed seq, no handler for the type,
          a service whose schema or handler table is not the usual): the
          caller then runs the Python path, which refuses or normalises as
          it always did.  A handler that raises an Exception is handed to
          service._handler_failed(msg, pending, exc), dispatch's own answer
          (its traceback starts at the handler's frame, as dispatch gives
          it); SystemExit and KeyboardInterrupt go on up, as in dispatch.
      reply(service, pending, reply, attach) -> None, or NotImplemented
          Service.reply of a plain dict answering a Pending of
          bridge.service: the copy with the request's seq, its type the
          schema's reply type of the request (or "error"), the compiled
          check; then either the caller in this process gets it
          (pending.local(reply[, attached]), each attached dict a copy with
          the seq, checked), or it is encoded (orjson), within the size
          limit, with each attached one after the ATTACHED frame, and sent
          without blocking on service.sock through bridge/_zmqio.c's C API
          (a ZMQError logged as the Python logs it: "reply to T not sent:
          ...").  NotImplemented, nothing sent or handed, whenever the
          Python path would normalise the message, answer an internal
          error instead, or send it another way (a reply or attached
          message the compiled check does not take as it is, orjson does
          not encode, over the size limit; a frame of the envelope that is
          not bytes; the wire not compiled).

    init(...) is given, once, the Python objects these use (bridge/reqrep.py).
    Every object read from a dict or a Pending's slot is held (a strong
    reference) across any call that could run Python code.  Counts and
    timings: docs/PERFORMANCE.md 18.xchg. */

#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include "_zmqio_api.h"
#include "_service_capi.h"

static struct
{ PyObject *loads, *dumps;		/* orjson's */
  PyObject *accept_spec, *fast;		/* bridge._schemacheck.accept_spec, bridge.schema._FAST */
  PyObject *fast_received;		/* bridge.oneway.FAST_RECEIVED: the entries decoded messages learn */
  PyObject *schema;			/* bridge.schema.SCHEMA */
  PyObject *pending_type, *defer;	/* bridge.service.Pending, DEFER */
  PyObject *oneway, *attached;		/* bridge.wire's marker frames (bytes) */
  PyObject *zmq_error;			/* zmq.ZMQError */
  Py_ssize_t max_bytes, seq_memory;
  const zmqio_api *zmq;			/* bridge/_zmqio.c's C API, or NULL: a socket reply declines */
  int ready;
  /* where Pending's slots are in its instances (offsets of its member
     descriptors, in __init__'s order); 0 slots found: everything declines */
  Py_ssize_t off[P_SLOTS];
  int slots;
} G;

/* interned attribute and key names */
static PyObject *one, *empty_tuple, *s_error;
static PyObject *s_type, *s_seq, *s_schema, *s_handlers, *s_last_seq_map, *s_handled, *s_reply,
		*s_handler_failed, *s_reply_of, *s_sock, *s_underlying, *s_log;

#define DECLINE() do { Py_INCREF(Py_NotImplemented); return Py_NotImplemented; } while (0)

/* bridge.schema.decode(data) when it takes its usual way: the message, else
   NULL, no exception set.  Checked with bridge.oneway's copies of the
   entries, whose learned key layout is that of decoded messages
   (bridge/_service_capi.h, svc_decode_usual, says why). */
static PyObject *
decode_usual(PyObject *data)
{ return svc_decode_usual(data, G.max_bytes, G.loads, G.fast_received, G.accept_spec, s_type);
}

/* {**m, "seq": seq} when m is an exact dict and the copy passes the
   compiled check as it is: a new reference; else NULL, no exception set */
static PyObject *
checked_copy(PyObject *m, PyObject *seq)
{ return svc_checked_copy(m, seq, G.fast, G.accept_spec, s_type, s_seq);
}

/* orjson.dumps(m) within the size limit: the bytes, or NULL, no exception
   set (bridge.schema.encode then takes its other way, or refuses) */
static PyObject *
dumps_usual(PyObject *m)
{ return svc_dumps_usual(m, G.dumps, G.max_bytes);
}

/* 1 when service.schema is bridge.schema.SCHEMA, else 0 (no exception) */
static int
usual_schema(PyObject *service)
{ return svc_usual_schema(service, s_schema, G.schema);
}

/* a Pending's slot (a new reference), or NULL with AttributeError set when
   it is unset, as reading the attribute raises */
static PyObject *
slot(PyObject *pending, int i)
{ PyObject *v = *(PyObject **)((char *)pending + G.off[i]);

  if ( !v )
  { PyErr_Format(PyExc_AttributeError, "'Pending' object has no attribute '%s'", svc_pending_name(i));
    return NULL;
  }
  return Py_NewRef(v);
}

/* -- receive --------------------------------------------------------------- */

/* what receive() holds; every pointer a strong reference or NULL */
typedef struct
{ PyObject *fr, *handlers, *last_seq, *msg, *type, *seq, *handler, *envelope, *pending, *result;
  int known;				/* the peer's last seq is remembered */
} Recv;

static void
recv_clear(Recv *r)
{ Py_XDECREF(r->fr); Py_XDECREF(r->handlers); Py_XDECREF(r->last_seq); Py_XDECREF(r->msg);
  Py_XDECREF(r->type); Py_XDECREF(r->seq); Py_XDECREF(r->handler); Py_XDECREF(r->envelope);
  Py_XDECREF(r->pending); Py_XDECREF(r->result);
}

/* the checks of Service.handle_frames (its general path) and of dispatch,
   in their order, none of which changes anything: 1 all passed (r filled),
   0 decline */
static int
recv_check(PyObject *service, PyObject *frames, Recv *r)
{ PyObject *const *f;
  Py_ssize_t n, i;

  if ( !PyList_CheckExact(frames) || (n = PyList_GET_SIZE(frames)) < 2 )
    return 0;
  /* the frames as they are now: the list is not ours, and the handler runs later */
  if ( !(r->fr = PyList_AsTuple(frames)) )
  { PyErr_Clear();			/* declined: the Python path asks again (and raises) */
    return 0;
  }
  f = &PyTuple_GET_ITEM(r->fr, 0);
  for(i = 0; i < n; i++)
    if ( !PyBytes_CheckExact(f[i]) || (i > 0 && svc_bytes_eq(f[i], G.attached)) )
      return 0;				/* not bytes; attached messages (wire.split_attached) */
  if ( n == 3 && svc_bytes_eq(f[1], G.oneway) )
    return 0;				/* one way: Pending.oneway, no reply */
  if ( !usual_schema(service) )
    return 0;
  if ( !(r->handlers = svc_dict_attr(service, s_handlers)) || !(r->last_seq = svc_dict_attr(service, s_last_seq_map)) )
    return 0;
  if ( !(r->msg = decode_usual(f[n - 1])) )
    return 0;
  r->type = PyDict_GetItemWithError(r->msg, s_type);	/* both there: the check took the message */
  r->seq = PyDict_GetItemWithError(r->msg, s_seq);
  if ( !r->type || !r->seq || !PyLong_CheckExact(r->seq) || !PyUnicode_CheckExact(r->type) )
  { PyErr_Clear();
    r->type = r->seq = NULL;
    return 0;
  }
  Py_INCREF(r->type);
  Py_INCREF(r->seq);
  /* the peer's seqs must grow (else refused) */
  if ( !svc_seq_grows(r->last_seq, f[0], r->seq, &r->known) )
    return 0;
  /* a handler for the type (else dispatch refuses it: `handlers.get(type)`
     None, which a handler registered as None is too) */
  if ( !(r->handler = svc_handler_for(r->handlers, r->type)) )
    return 0;
  return 1;
}

/* Pending(envelope, seq, request_type) as its __init__ makes it
   (received_at = time.monotonic(), local None, attached (), oneway False,
   passed ()), without the Python call */
static PyObject *
new_pending(PyObject *envelope, PyObject *seq, PyObject *type)
{ PyObject *v[P_SLOTS] = { envelope, seq, type, NULL, Py_None, empty_tuple, Py_False, empty_tuple };

  return svc_new_pending(G.pending_type, G.off, v);
}

static PyObject *
receive(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{ Recv r;
  PyObject *service, *peer;
  Py_ssize_t n;

  (void)self;
  if ( nargs != 2 )
  { PyErr_Format(PyExc_TypeError, "receive() takes 2 arguments, got %zd", nargs);
    return NULL;
  }
  if ( !G.ready )
  { PyErr_SetString(PyExc_RuntimeError, "bridge._reqrep: init() was not called");
    return NULL;
  }
  service = args[0];
  memset(&r, 0, sizeof r);
  if ( !G.slots || !recv_check(service, args[1], &r) )
  { recv_clear(&r);
    DECLINE();
  }
  /* from here on it is this message's: remember the peer's seq (the oldest
     peer forgotten first), then Pending and the handler, as dispatch does */
  n = PyTuple_GET_SIZE(r.fr);
  peer = PyTuple_GET_ITEM(r.fr, 0);
  if ( svc_remember_seq(r.last_seq, peer, r.seq, r.known, G.seq_memory) < 0 )
    goto error;
  if ( !(r.envelope = PyTuple_GetSlice(r.fr, 0, n - 1)) )
    goto error;
  Py_SETREF(r.envelope, PySequence_List(r.envelope));	/* frames[:i]: a list of its own */
  if ( !r.envelope )
    goto error;
  if ( !(r.pending = new_pending(r.envelope, r.seq, r.type)) )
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

/* -- reply ----------------------------------------------------------------- */

/* what reply() holds; every pointer a strong reference or NULL */
typedef struct
{ PyObject *seq, *request_type, *local, *envelope, *reply_of, *expected, *copy, *attached, *frames, *sock, *und;
} Rep;

static void
rep_clear(Rep *p)
{ Py_XDECREF(p->seq); Py_XDECREF(p->request_type); Py_XDECREF(p->local); Py_XDECREF(p->envelope);
  Py_XDECREF(p->reply_of); Py_XDECREF(p->expected); Py_XDECREF(p->copy); Py_XDECREF(p->attached);
  Py_XDECREF(p->frames); Py_XDECREF(p->sock); Py_XDECREF(p->und);
}

/* Service._check_answers: the copy's type is the request's reply type (the
   schema's, `expected`) or "error"; 1, or 0 (the Python path raises) */
static int
answers(PyObject *copy, PyObject *expected)
{ PyObject *t = PyDict_GetItemWithError(copy, s_type);	/* str keys only: the check took it */
  int ok;

  if ( !t || !PyUnicode_CheckExact(t) )
  { PyErr_Clear();
    return 0;
  }
  ok = (PyUnicode_CheckExact(expected) && PyUnicode_Compare(t, expected) == 0) || PyUnicode_Compare(t, s_error) == 0;
  PyErr_Clear();
  return ok;
}

/* the attached messages as the receiver gets them: a list of checked
   copies with the seq (local), or their encoded frames appended to
   p->frames after ATTACHED (socket); 1, or 0 to decline (no exception) */
static int
attach_all(Rep *p, PyObject *attach, int local)
{ Py_ssize_t n = PySequence_Fast_GET_SIZE(attach);

  if ( local && !(p->attached = PyList_New(0)) )
  { PyErr_Clear();
    return 0;
  }
  if ( !local && PyList_Append(p->frames, G.attached) < 0 )
  { PyErr_Clear();
    return 0;
  }
  for(Py_ssize_t i = 0; i < n; i++)
  { PyObject *m = Py_NewRef(PySequence_Fast_GET_ITEM(attach, i)), *c, *data;
    int rc;
    c = checked_copy(m, p->seq);	/* may run Python code: m is held, the list is not ours */
    Py_DECREF(m);
    if ( !c )
      return 0;
    if ( local )
      rc = PyList_Append(p->attached, c);
    else
    { data = dumps_usual(c);
      rc = data ? PyList_Append(p->frames, data) : -1;
      Py_XDECREF(data);
    }
    Py_DECREF(c);
    if ( rc < 0 )
    { PyErr_Clear();
      return 0;
    }
    if ( PySequence_Fast_GET_SIZE(attach) != n )	/* changed under us: the Python path */
      return 0;
  }
  return 1;
}

static PyObject *
reply(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{ Rep p;
  PyObject *service, *pending, *msg, *attach;
  int rc;

  (void)self;
  if ( nargs != 4 )
  { PyErr_Format(PyExc_TypeError, "reply() takes 4 arguments, got %zd", nargs);
    return NULL;
  }
  if ( !G.ready )
  { PyErr_SetString(PyExc_RuntimeError, "bridge._reqrep: init() was not called");
    return NULL;
  }
  service = args[0]; pending = args[1]; msg = args[2]; attach = args[3];
  memset(&p, 0, sizeof p);
  if ( !G.slots || !Py_IS_TYPE(pending, (PyTypeObject *)G.pending_type) || !PyDict_CheckExact(msg)
       || !(attach == Py_None || PyList_CheckExact(attach) || PyTuple_CheckExact(attach)) )
    DECLINE();
  /* the request's seq, type and caller, each held: later calls may run Python code */
  if ( !(p.seq = slot(pending, P_SEQ)) || !(p.request_type = slot(pending, P_REQUEST_TYPE))
       || !(p.local = slot(pending, P_LOCAL)) )
    goto decline;
  if ( !PyLong_CheckExact(p.seq) || !PyUnicode_CheckExact(p.request_type) || !usual_schema(service) )
    goto decline;
  /* the schema's reply type of the request (Service._reply_of) */
  if ( !(p.reply_of = svc_dict_attr(service, s_reply_of)) )
    goto decline;
  if ( !(p.expected = PyDict_GetItemWithError(p.reply_of, p.request_type)) )	/* str keys: no Python code */
    goto decline;
  Py_INCREF(p.expected);
  if ( !(p.copy = checked_copy(msg, p.seq)) || !answers(p.copy, p.expected) )
    goto decline;
  if ( p.local != Py_None )
  { /* a caller in this process (bridge.inproc): validated copies */
    if ( attach != Py_None && PySequence_Fast_GET_SIZE(attach) > 0 && !attach_all(&p, attach, 1) )
      goto decline;
    { PyObject *la[2] = { p.copy, p.attached };
      PyObject *out = PyObject_Vectorcall(p.local, la, p.attached ? 2 : 1, NULL);
      if ( !out )
	goto error;
      Py_DECREF(out);
    }
    rc = 0;
    goto done;
  }
  /* the socket: [envelope..., message, (ATTACHED, attached...)] */
  if ( !G.zmq || !G.zmq->bound() )
    goto decline;
  if ( !(p.envelope = slot(pending, P_ENVELOPE)) || !PyList_CheckExact(p.envelope) )
    goto decline;
  if ( !(p.frames = PyList_New(0)) )
    goto decline;
  for(Py_ssize_t i = 0; i < PyList_GET_SIZE(p.envelope); i++)
  { PyObject *e = PyList_GET_ITEM(p.envelope, i);
    if ( !PyBytes_CheckExact(e) || PyList_Append(p.frames, e) < 0 )	/* no Python code */
      goto decline;
  }
  { PyObject *data = dumps_usual(p.copy);
    int bad = !data || PyList_Append(p.frames, data) < 0;
    Py_XDECREF(data);
    if ( bad )
      goto decline;
  }
  if ( attach != Py_None && PySequence_Fast_GET_SIZE(attach) > 0 && !attach_all(&p, attach, 0) )
    goto decline;
  /* everything made: send as wire.send_frames does; a ZMQError is logged */
  { void *handle;
    if ( !(p.sock = PyObject_GetAttr(service, s_sock)) || !(p.und = PyObject_GetAttr(p.sock, s_underlying)) )
      goto error;
    if ( G.zmq->handle(p.und, &handle) < 0
	 || G.zmq->send(handle, &PyList_GET_ITEM(p.frames, 0), PyList_GET_SIZE(p.frames), 1) < 0 )
    { PyObject *et, *ev, *tb, *line, *out;
      if ( !PyErr_ExceptionMatches(G.zmq_error) )
	goto error;
      PyErr_Fetch(&et, &ev, &tb);
      PyErr_NormalizeException(&et, &ev, &tb);
      line = PyUnicode_FromFormat("reply to %U not sent: %S", p.request_type, ev ? ev : Py_None);
      Py_XDECREF(et);
      Py_XDECREF(ev);
      Py_XDECREF(tb);
      if ( !line )
	goto error;
      /* self.log(line): `log` is the service's attribute (a callable), found as self.log finds it */
      out = PyObject_VectorcallMethod(s_log, (PyObject *[]){ service, line }, 2 | PY_VECTORCALL_ARGUMENTS_OFFSET,
				      NULL);
      Py_DECREF(line);
      if ( !out )
	goto error;
      Py_DECREF(out);
    }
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
  rep_clear(&p);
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
			   "defer", "oneway", "attached", "zmq_error", "max_bytes", "seq_memory", "zmqio_api", NULL };
  PyObject *o[11], *cap;
  Py_ssize_t mb, sm;

  (void)self;
  if ( G.ready )
  { PyErr_SetString(PyExc_RuntimeError, "bridge._reqrep: init() was called already");
    return NULL;
  }
  if ( !PyArg_ParseTupleAndKeywords(args, kw, "OOOO!O!OOOSSOnnO:init", names, &o[0], &o[1], &o[2],
				    &PyDict_Type, &o[3], &PyDict_Type, &o[4], &o[5], &o[6], &o[7],
				    &o[8], &o[9], &o[10], &mb, &sm, &cap) )
    return NULL;
  if ( mb < 0 || sm < 1 )
  { PyErr_SetString(PyExc_ValueError, "bridge._reqrep: init() limits must be positive");
    return NULL;
  }
  if ( !PyType_Check(o[10]) || !PyType_IsSubtype((PyTypeObject *)o[10], (PyTypeObject *)PyExc_Exception) )
  { PyErr_SetString(PyExc_TypeError, "bridge._reqrep: zmq_error must be an exception class");
    return NULL;
  }
  if ( cap != Py_None && !(G.zmq = PyCapsule_GetPointer(cap, ZMQIO_API_NAME)) )
    return NULL;
  for(int i = 0; i < 11; i++)
    Py_INCREF(o[i]);
  G.loads = o[0]; G.dumps = o[1]; G.accept_spec = o[2]; G.fast = o[3]; G.fast_received = o[4];
  G.schema = o[5]; G.pending_type = o[6]; G.defer = o[7]; G.oneway = o[8]; G.attached = o[9];
  G.zmq_error = o[10];
  G.max_bytes = mb; G.seq_memory = sm;
  G.slots = svc_find_pending_slots(G.pending_type, G.off);	/* 0: everything declines */
  G.ready = 1;
  Py_RETURN_NONE;
}

static PyObject *
pending_slots(PyObject *self, PyObject *unused)
{ (void)self; (void)unused;
  return PyBool_FromLong(G.slots);
}

static PyMethodDef methods[] = {
  {"init", (PyCFunction)(void (*)(void))init, METH_VARARGS | METH_KEYWORDS,
   "init(loads=, dumps=, accept_spec=, fast=, fast_received=, schema=, pending_type=, defer=, oneway=, attached=, "
   "zmq_error=, max_bytes=, seq_memory=, zmqio_api=): the objects receive and reply use (once)"},
  {"pending_slots", pending_slots, METH_NOARGS,
   "pending_slots() -> bool: Pending's eight slots were found (else every call declines)"},
  {"receive", (PyCFunction)(void (*)(void))receive, METH_FASTCALL,
   "receive(service, frames) -> True (handled), or NotImplemented (nothing changed: the Python path)"},
  {"reply", (PyCFunction)(void (*)(void))reply, METH_FASTCALL,
   "reply(service, pending, reply, attach) -> None (answered), or NotImplemented (nothing sent: the Python path)"},
  {NULL, NULL, 0, NULL}
};

static struct PyModuleDef module = {
  PyModuleDef_HEAD_INIT, "_reqrep", "A service's usual request received, and its usual reply sent, in one call each.",
  -1, methods, NULL, NULL, NULL, NULL
};

PyMODINIT_FUNC
PyInit__reqrep(void)
{ static const svc_name in[] = {
    { &s_type, "type" }, { &s_seq, "seq" }, { &s_schema, "schema" }, { &s_handlers, "handlers" },
    { &s_last_seq_map, "_last_seq" }, { &s_handled, "handled" }, { &s_reply, "reply" },
    { &s_handler_failed, "_handler_failed" }, { &s_reply_of, "_reply_of" }, { &s_sock, "sock" },
    { &s_underlying, "underlying" }, { &s_log, "log" }, { &s_error, "error" } };

  if ( svc_intern(in, sizeof in / sizeof in[0]) < 0 )
    return NULL;
  if ( !one && !(one = PyLong_FromLong(1)) )
    return NULL;
  if ( !empty_tuple && !(empty_tuple = PyTuple_New(0)) )
    return NULL;
  return PyModule_Create(&module);
}
