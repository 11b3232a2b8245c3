/*  engine/_inproc_capi.h: the pieces of the in-process engine's compiled
    calls that engine/_fused.c (the lockstep tick) and engine/_held.c (the
    nav request with a fix) share: the checks they make of the objects they
    were given, the compiled schema check, a Service's count, a LocalCall and
    its Pending as bridge.inproc.LocalClient.send_request makes them, a
    handler's failure handed to the Python code, and the references read
    from the dict each type is made with.  What differs between the two (the
    callables, the interned names, the wait) is a parameter.  Include after
    <Python.h>; everything here is static inline. */

#ifndef PHOENIX_INPROC_CAPI_H
#define PHOENIX_INPROC_CAPI_H

#include "../common/_capi.h"	/* phx_attr_is */
#include "../common/_attrcache.h"

/* A type's references are named once, in a list macro REFS(X) of X(name):
   enum { REFS(PHX_REF_ENUM) N_REFS } gives their indices R_name, and
   { REFS(PHX_REF_NAME) } the refs dict's keys (see phx_read_refs). */
#define PHX_REF_ENUM(n) R_##n,
#define PHX_REF_NAME(n) #n,

/* the compiled schema check accept(msg, spec) (1 accepted as it is, 0 not,
   -1 error) */
static inline int
phx_accepted(PyObject *accept, PyObject *msg, PyObject *spec)
{ PyObject *a[2] = { msg, spec };
  PyObject *ok = PyObject_Vectorcall(accept, a, 2, NULL);
  if ( ok == NULL )
    return -1;
  int b = ok == Py_True;
  Py_DECREF(ok);
  return b;
}

/* svc.handled += 1 (a Service's counter, a Python int: it cannot wrap);
   s_handled is the interned "handled", one the int 1 */
static inline int
phx_count_handled(phx_attr_site *site, PyObject *svc, PyObject *s_handled, PyObject *one)
{ PyObject *v = phx_ga(site, svc, s_handled);
  if ( v == NULL )
    return -1;
  PyObject *w = PyNumber_Add(v, one);
  Py_DECREF(v);
  if ( w == NULL )
    return -1;
  int rc = phx_sa(site, svc, s_handled, w);
  Py_DECREF(w);
  return rc;
}

/* What a call handed to the Python code is made with, and how it is
   waited for: each file's own (see its inproc_of). */
typedef struct
{ PyObject *local_call;			/* bridge.inproc.LocalCall */
  PyObject *pending;			/* bridge.inproc.Pending */
  PyObject *dispatch_failed;		/* engine.fused.dispatch_failed */
  PyObject *s_timeout_s, *s_deliver;	/* the interned "timeout_s", "deliver" */
  PyObject *zero_float;			/* 0.0, the Pending's time */
					/* client.wait_reply(call) as the file makes it */
  PyObject *(*wait)(void *owner, PyObject *client, PyObject *call);
  void *owner;				/* wait's first argument */
  const char *module;			/* "engine._fused", ...: named in an error */
} phx_inproc;

/* A LocalCall and its Pending, as LocalClient.send_request makes them:
   LocalCall(msg_type, seq, client.timeout_s) and Pending(None, seq,
   msg_type, 0.0, call.deliver, attached).  0 with *call, *pending (new
   references), or -1. */
static inline int
phx_make_call(const phx_inproc *ip, PyObject *client, PyObject *msg_type, PyObject *seq,
	      PyObject *attached, PyObject **call, PyObject **pending)
{ *call = *pending = NULL;
  PyObject *timeout = PyObject_GetAttr(client, ip->s_timeout_s);
  if ( timeout == NULL )
    return -1;
  PyObject *a[3] = { msg_type, seq, timeout };
  *call = PyObject_Vectorcall(ip->local_call, a, 3, NULL);
  Py_DECREF(timeout);
  if ( *call == NULL )
    return -1;
  PyObject *deliver = PyObject_GetAttr(*call, ip->s_deliver);
  if ( deliver == NULL )
  { Py_CLEAR(*call);
    return -1;
  }
  PyObject *b[6] = { Py_None, seq, msg_type, ip->zero_float, deliver, attached };
  *pending = PyObject_Vectorcall(ip->pending, b, 6, NULL);
  Py_DECREF(deliver);
  if ( *pending == NULL )
  { Py_CLEAR(*call);
    return -1;
  }
  return 0;
}

/* The handler of a request raised (the error set): Service.dispatch's own
   answer (engine.fused.dispatch_failed: a refusal, or an internal error
   logged), delivered to a call made for it; then the wait for that call,
   which raises the BridgeRefused of the Python path.  An exception that is
   not an Exception (SystemExit of a signal, KeyboardInterrupt) passes, as
   it passes Service.dispatch.  Always returns NULL. */
static inline PyObject *
phx_handler_failed(const phx_inproc *ip, PyObject *svc, PyObject *client, PyObject *msg,
		   PyObject *msg_type, PyObject *seq, PyObject *attached)
{ PyObject *et, *ev, *tb;

  PyErr_Fetch(&et, &ev, &tb);
  PyErr_NormalizeException(&et, &ev, &tb);
  if ( ev == NULL || !PyObject_TypeCheck(ev, (PyTypeObject *)PyExc_Exception) )
  { PyErr_Restore(et, ev, tb);
    return NULL;
  }
  if ( tb != NULL )
    PyException_SetTraceback(ev, tb);
  Py_XDECREF(et);
  Py_XDECREF(tb);
  PyObject *call, *pending, *res = NULL;
  if ( phx_make_call(ip, client, msg_type, seq, attached, &call, &pending) == 0 )
  { PyObject *a[4] = { svc, msg, pending, ev };
    PyObject *done = PyObject_Vectorcall(ip->dispatch_failed, a, 4, NULL);
    if ( done != NULL )
    { Py_DECREF(done);
      res = ip->wait(ip->owner, client, call);	/* raises BridgeRefused */
      if ( res != NULL )			/* cannot happen: an error reply */
      { Py_DECREF(res);
	res = NULL;
	PyErr_Format(PyExc_RuntimeError, "%s: a failed handler's call was answered", ip->module);
      }
    }
    Py_DECREF(call);
    Py_DECREF(pending);
  }
  Py_DECREF(ev);
  return res;
}

/* The references a type is made with: refs[names[i]] for each of the n
   names into r[i] (new references, replacing what was there).  0, or -1
   with KeyError("<type_name>: refs lacks <name>"). */
static inline int
phx_read_refs(PyObject *refs, const char *const *names, int n, PyObject **r,
	      const char *type_name)
{ for(int i = 0; i < n; i++)
  { PyObject *v = PyDict_GetItemString(refs, names[i]);	/* borrowed */
    if ( v == NULL )
    { PyErr_Format(PyExc_KeyError, "%s: refs lacks %s", type_name, names[i]);
      return -1;
    }
    Py_XSETREF(r[i], Py_NewRef(v));
  }
  return 0;
}

/* Py_VISIT of each of the n references (the type's tp_traverse) */
static inline int
phx_visit_refs(PyObject **r, int n, visitproc visit, void *arg)
{ for(int i = 0; i < n; i++)
    Py_VISIT(r[i]);
  return 0;
}

/* Py_CLEAR of each of the n references (the type's tp_clear) */
static inline void
phx_clear_refs(PyObject **r, int n)
{ for(int i = 0; i < n; i++)
    Py_CLEAR(r[i]);
}

#endif /* PHOENIX_INPROC_CAPI_H */
