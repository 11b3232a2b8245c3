/*  bridge/_service_capi.h: the pieces of bridge.service's usual paths that
    the compiled services share (bridge/_oneway.c, bridge/_reqrep.c, and
    tactical/_xchg.c for the clock): one home for the clock, the compiled
    schema check of a message, Pending's slots, the peer's growing seq, the
    handler's call and what follows it, so that every compiled path does
    them as bridge.service does.

    Each module keeps its own state (its init()'s objects); what differs
    between them (the check's table, the callables, the limits, the
    interned names) is passed as arguments.  Include after <Python.h>;
    everything here is static inline (no state, nothing exported).  Every
    function that answers "0, decline" leaves no exception set: the caller
    then takes the Python path, which asks again and refuses or normalises
    as it always did. */

#ifndef PHOENIX_SERVICE_CAPI_H
#define PHOENIX_SERVICE_CAPI_H

#include <string.h>
#include <time.h>
#include <structmember.h>
#include "../common/_attrcache.h"

/* Interned names, made once at module init: each module lists its own. */
typedef struct { PyObject **p; const char *s; } svc_name;

/* intern each name not made yet: 0, or -1 with the error set */
static inline int
svc_intern(const svc_name *in, size_t n)
{ for(size_t i = 0; i < n; i++)
    if ( !*in[i].p && !(*in[i].p = PyUnicode_InternFromString(in[i].s)) )
      return -1;
  return 0;
}

/* time.monotonic(): the same clock, the same conversion to seconds
   (CPython's _PyTime_AsSecondsDouble) */
static inline PyObject *
svc_monotonic_s(void)
{ struct timespec ts;
  long long ns;
  double d;

  if ( clock_gettime(CLOCK_MONOTONIC, &ts) != 0 )
    return PyErr_SetFromErrno(PyExc_OSError);
  ns = (long long)ts.tv_sec * 1000000000LL + ts.tv_nsec;
  if ( ns % 1000000000LL == 0 )
    d = (double)(ns / 1000000000LL);
  else
    d = (double)ns / 1e9;
  return PyFloat_FromDouble(d);
}

/* two exact bytes objects equal */
static inline int
svc_bytes_eq(PyObject *a, PyObject *b)
{ Py_ssize_t n = PyBytes_GET_SIZE(a);
  return n == PyBytes_GET_SIZE(b) && memcmp(PyBytes_AS_STRING(a), PyBytes_AS_STRING(b), (size_t)n) == 0;
}

/* 1 when msg (a dict) passes bridge.schema.validate's compiled check as it
   is, as `validate` asks it: its "type" (key s_type) an exact str with an
   entry in `table` (_FAST, or a copy of it), and accept_spec(msg, that
   entry) True; else 0 (any error cleared: the Python path asks again and
   raises it) */
static inline int
svc_accepted(PyObject *msg, PyObject *table, PyObject *accept_spec, PyObject *s_type)
{ PyObject *t, *spec, *r, *args[2];
  int ok;

  if ( !PyDict_CheckExact(msg) )
    return 0;
  if ( !(t = PyDict_GetItemWithError(msg, s_type)) || !PyUnicode_CheckExact(t) )
  { PyErr_Clear();
    return 0;
  }
  Py_INCREF(t);
  spec = PyDict_GetItemWithError(table, t);	/* str keys, an exact str: no Python code */
  Py_DECREF(t);
  if ( !spec )
  { PyErr_Clear();
    return 0;
  }
  Py_INCREF(spec);
  args[0] = msg;
  args[1] = spec;
  r = PyObject_Vectorcall(accept_spec, args, 2, NULL);
  Py_DECREF(spec);
  if ( !r )
  { PyErr_Clear();
    return 0;
  }
  ok = r == Py_True;
  Py_DECREF(r);
  return ok;
}

/* bridge.schema.decode(data) when it takes its usual way (at most max_bytes,
   orjson's `loads`, then the compiled check answers True): the message (a
   new reference); else NULL, no exception set (the Python path decodes
   again and refuses or normalises).

   `received` is bridge.oneway.FAST_RECEIVED: copies of _FAST's entries
   (equal tuples, other objects).  accept_spec learns one key layout per
   spec object, and the keys of a decoded message (orjson's cached str
   objects) are not the interned ones of the dicts the levels make, whose
   layouts _FAST's own entries learn; with one table both would miss, and
   every decoded message would take accept()'s lookups (docs/PERFORMANCE.md
   17.svc). */
static inline PyObject *
svc_decode_usual(PyObject *data, Py_ssize_t max_bytes, PyObject *loads, PyObject *received,
		 PyObject *accept_spec, PyObject *s_type)
{ PyObject *msg;

  if ( PyBytes_GET_SIZE(data) > max_bytes )
    return NULL;
  if ( !(msg = PyObject_Vectorcall(loads, &data, 1, NULL)) )
  { PyErr_Clear();
    return NULL;
  }
  if ( !svc_accepted(msg, received, accept_spec, s_type) )
  { Py_DECREF(msg);
    return NULL;
  }
  return msg;
}

/* {**m, "seq": seq} when m is an exact dict and the copy passes the
   compiled check as it is (table `fast`, _FAST itself: the copy's keys are
   the levels' own): a new reference; else NULL, no exception set */
static inline PyObject *
svc_checked_copy(PyObject *m, PyObject *seq, PyObject *fast, PyObject *accept_spec, PyObject *s_type,
		 PyObject *s_seq)
{ PyObject *c;

  if ( !PyDict_CheckExact(m) || !(c = PyDict_Copy(m)) )
  { PyErr_Clear();
    return NULL;
  }
  if ( PyDict_SetItem(c, s_seq, seq) < 0 || !svc_accepted(c, fast, accept_spec, s_type) )
  { PyErr_Clear();
    Py_DECREF(c);
    return NULL;
  }
  return c;
}

/* orjson's dumps(m) within max_bytes: the bytes, or NULL, no exception set
   (bridge.schema.encode then takes its other way, or refuses) */
static inline PyObject *
svc_dumps_usual(PyObject *m, PyObject *dumps, Py_ssize_t max_bytes)
{ PyObject *data = PyObject_Vectorcall(dumps, &m, 1, NULL);

  if ( !data || !PyBytes_CheckExact(data) || PyBytes_GET_SIZE(data) > max_bytes )
  { PyErr_Clear();
    Py_XDECREF(data);
    return NULL;
  }
  return data;
}

/* obj.name (a new reference, or NULL with the error) and obj.name = v (0,
   or -1 with the error) through an attribute site (common/_attrcache.h),
   or the generic lookup when site is NULL.  The *_at functions below take
   a site for each read or write (bridge/_oneway.c's); the functions without
   one are theirs with NULL (bridge/_reqrep.c's). */
static inline PyObject *
svc_ga(phx_attr_site *site, PyObject *obj, PyObject *name)
{ return site != NULL ? phx_ga(site, obj, name) : PyObject_GetAttr(obj, name);
}

static inline int
svc_sa(phx_attr_site *site, PyObject *obj, PyObject *name, PyObject *v)
{ return site != NULL ? phx_sa(site, obj, name, v) : PyObject_SetAttr(obj, name, v);
}

/* an attribute of `obj` that must be an exact dict: a new reference, or
   NULL, no exception set */
static inline PyObject *
svc_dict_attr_at(phx_attr_site *site, PyObject *obj, PyObject *name)
{ PyObject *d = svc_ga(site, obj, name);

  if ( d && PyDict_CheckExact(d) )
    return d;
  PyErr_Clear();
  Py_XDECREF(d);
  return NULL;
}

static inline PyObject *
svc_dict_attr(PyObject *obj, PyObject *name)
{ return svc_dict_attr_at(NULL, obj, name);
}

/* 1 when obj.schema (s_schema) is `schema` (bridge.schema.SCHEMA), else 0
   (no exception) */
static inline int
svc_usual_schema_at(phx_attr_site *site, PyObject *obj, PyObject *s_schema, PyObject *schema)
{ PyObject *s = svc_ga(site, obj, s_schema);
  int same = s == schema;

  Py_XDECREF(s);
  if ( !s )
    PyErr_Clear();
  return same;
}

static inline int
svc_usual_schema(PyObject *obj, PyObject *s_schema, PyObject *schema)
{ return svc_usual_schema_at(NULL, obj, s_schema, schema);
}

/* -- Pending --------------------------------------------------------------- */

/* bridge.service.Pending's slots, in the order of its __init__'s arguments */
enum { P_ENVELOPE, P_SEQ, P_REQUEST_TYPE, P_RECEIVED_AT, P_LOCAL, P_ATTACHED, P_ONEWAY, P_PASSED, P_SLOTS };

static inline const char *
svc_pending_name(int i)
{ static const char *const names[P_SLOTS] =
  { "envelope", "seq", "request_type", "received_at", "local", "attached", "oneway", "passed" };
  return names[i];
}

/* off[] (where Pending's slots are in its instances: the offsets of its
   member descriptors, in __init__'s order) from the type's descriptors: 1,
   or 0 when the type is not a plain class with exactly those eight slots
   (no exception; the caller then calls Pending, or declines) */
static inline int
svc_find_pending_slots(PyObject *type, Py_ssize_t off[P_SLOTS])
{ PyTypeObject *t;
  PyObject *slots;

  if ( !PyType_Check(type) )
    return 0;
  t = (PyTypeObject *)type;
  if ( t->tp_alloc != PyType_GenericAlloc || t->tp_dictoffset != 0 )
    return 0;
  if ( !(slots = PyObject_GetAttrString(type, "__slots__")) )
  { PyErr_Clear();
    return 0;
  }
  int n = PyTuple_Check(slots) ? (int)PyTuple_GET_SIZE(slots) : -1;
  Py_DECREF(slots);
  if ( n != P_SLOTS )
    return 0;
  for(int i = 0; i < P_SLOTS; i++)
  { PyObject *d = PyObject_GetAttrString(type, svc_pending_name(i));
    int ok = d && Py_IS_TYPE(d, &PyMemberDescr_Type)
	     && ((PyMemberDescrObject *)d)->d_member->type == T_OBJECT_EX
	     && !(((PyMemberDescrObject *)d)->d_member->flags & READONLY)
	     && ((PyMemberDescrObject *)d)->d_common.d_type == t;
    if ( ok )
      off[i] = ((PyMemberDescrObject *)d)->d_member->offset;
    Py_XDECREF(d);
    if ( !ok )
    { PyErr_Clear();
      return 0;
    }
  }
  return 1;
}

/* a Pending as its __init__ makes it, without the Python call: an instance
   of `type` (whose slots svc_find_pending_slots found at off[]) with its
   eight slots set to v[], v[P_RECEIVED_AT] ignored (received_at =
   time.monotonic()); a new reference, or NULL with the error set */
static inline PyObject *
svc_new_pending(PyObject *type, const Py_ssize_t off[P_SLOTS], PyObject *v[P_SLOTS])
{ PyTypeObject *t = (PyTypeObject *)type;
  PyObject *o, *now;

  if ( !(now = svc_monotonic_s()) )
    return NULL;
  if ( !(o = t->tp_alloc(t, 0)) )
  { Py_DECREF(now);
    return NULL;
  }
  v[P_RECEIVED_AT] = now;
  for(int i = 0; i < P_SLOTS; i++)
  { Py_INCREF(v[i]);
    *(PyObject **)((char *)o + off[i]) = v[i];
  }
  Py_DECREF(now);
  return o;
}

/* -- the peer's seq -------------------------------------------------------- */

/* Service's check that the peer's seqs grow: 1 when seq (an exact int) is
   above the peer's last one in last_seq (a dict of bytes keys), or the peer
   is not remembered (*known then 0, else 1); 0 to decline (no exception) */
static inline int
svc_seq_grows(PyObject *last_seq, PyObject *peer, PyObject *seq, int *known)
{ PyObject *last = PyDict_GetItemWithError(last_seq, peer);	/* bytes keys: no Python code */

  if ( last )
  { int le;
    if ( !PyLong_CheckExact(last) )
      return 0;
    *known = 1;
    Py_INCREF(last);
    le = PyObject_RichCompareBool(seq, last, Py_LE);	/* two ints */
    Py_DECREF(last);
    if ( le != 0 )
    { PyErr_Clear();
      return 0;
    }
  } else if ( PyErr_Occurred() )
  { PyErr_Clear();
    return 0;
  }
  return 1;
}

/* last_seq[peer] = seq, the oldest peer forgotten first when a new one
   would make more than seq_memory: 0, or -1 with the error set */
static inline int
svc_remember_seq(PyObject *last_seq, PyObject *peer, PyObject *seq, int known, Py_ssize_t seq_memory)
{ if ( !known && PyDict_GET_SIZE(last_seq) >= seq_memory )
  { Py_ssize_t pos = 0;
    PyObject *k, *v;
    if ( PyDict_Next(last_seq, &pos, &k, &v) )
    { Py_INCREF(k);
      int rc = PyDict_DelItem(last_seq, k);
      Py_DECREF(k);
      if ( rc < 0 )
	return -1;
    }
  }
  return PyDict_SetItem(last_seq, peer, seq);
}

/* -- the handler ----------------------------------------------------------- */

/* handlers.get(type) when it is a handler (not None, which dispatch refuses
   as it refuses a type with none): a new reference, or NULL, no exception */
static inline PyObject *
svc_handler_for(PyObject *handlers, PyObject *type)
{ PyObject *h = PyDict_GetItemWithError(handlers, type);

  if ( !h || h == Py_None )
  { PyErr_Clear();
    return NULL;
  }
  return Py_NewRef(h);
}

/* after the handler raised: an Exception is handed to
   service._handler_failed(msg, pending, exc) (s_handler_failed), dispatch's
   own answer, its traceback starting at the handler's frame; 0 then, or -1
   with the error set (SystemExit, KeyboardInterrupt go on up, as in
   dispatch) */
static inline int
svc_handler_failed(PyObject *service, PyObject *s_handler_failed, PyObject *msg, PyObject *pending)
{ PyObject *et, *ev, *tb, *out;

  if ( !PyErr_ExceptionMatches(PyExc_Exception) )
    return -1;
  PyErr_Fetch(&et, &ev, &tb);
  PyErr_NormalizeException(&et, &ev, &tb);
  if ( tb && ev )
    PyException_SetTraceback(ev, tb);
  { PyObject *fa[4] = { service, msg, pending, ev ? ev : Py_None };
    out = PyObject_VectorcallMethod(s_handler_failed, fa, 4 | PY_VECTORCALL_ARGUMENTS_OFFSET, NULL);
  }
  Py_XDECREF(et);
  Py_XDECREF(ev);
  Py_XDECREF(tb);
  if ( !out )
    return -1;
  Py_DECREF(out);
  return 0;
}

/* after the handler answered `result`: service.handled (s_handled) += 1
   (`one` is the int 1), then service.reply(pending, result) (s_reply)
   unless it is `defer` (DEFER); 0, or -1 with the error set */
static inline int
svc_handled_at(phx_attr_site handled[2], PyObject *service, PyObject *pending, PyObject *result, PyObject *defer,
	       PyObject *s_handled, PyObject *one, PyObject *s_reply)
{ PyObject *h = svc_ga(handled ? &handled[0] : NULL, service, s_handled), *h1;
  int rc;

  if ( !h )
    return -1;
  h1 = PyNumber_Add(h, one);
  Py_DECREF(h);
  if ( !h1 )
    return -1;
  rc = svc_sa(handled ? &handled[1] : NULL, service, s_handled, h1);
  Py_DECREF(h1);
  if ( rc < 0 )
    return -1;
  if ( result != defer )
  { PyObject *ra[3] = { service, pending, result };
    PyObject *out = PyObject_VectorcallMethod(s_reply, ra, 3 | PY_VECTORCALL_ARGUMENTS_OFFSET, NULL);
    if ( !out )
      return -1;
    Py_DECREF(out);
  }
  return 0;
}

/* the handler's call as Service.dispatch makes it, handler(msg, pending),
   and what follows it: its answer in *result (a new reference, the
   caller's to release), counted and replied to by svc_handled; or, when it
   raised, *result NULL and svc_handler_failed's answer.  0, or -1 with the
   error set.  handled: the sites of service.handled's read and write, or NULL. */
static inline int
svc_run_handler_at(phx_attr_site handled[2], PyObject *service, PyObject *handler, PyObject *msg, PyObject *pending,
		   PyObject *defer, PyObject *s_handler_failed, PyObject *s_handled, PyObject *one, PyObject *s_reply,
		   PyObject **result)
{ PyObject *ha[2] = { msg, pending };

  if ( !(*result = PyObject_Vectorcall(handler, ha, 2, NULL)) )
    return svc_handler_failed(service, s_handler_failed, msg, pending);
  return svc_handled_at(handled, service, pending, *result, defer, s_handled, one, s_reply);
}

static inline int
svc_run_handler(PyObject *service, PyObject *handler, PyObject *msg, PyObject *pending, PyObject *defer,
		PyObject *s_handler_failed, PyObject *s_handled, PyObject *one, PyObject *s_reply, PyObject **result)
{ return svc_run_handler_at(NULL, service, handler, msg, pending, defer, s_handler_failed, s_handled, one, s_reply,
			    result);
}

#endif
