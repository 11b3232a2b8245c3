/*  tactical/_ringturn.c: the tactical level's usual turn on the lockstep
    ring in one call.

    On the ring (docs/INTERFACES.md, "The lockstep ring") the execution
    level passes the world's sonar on to the tactical level one way, with
    its estimate attached and its actuators to pass on; the tactical level
    runs its navigator and sends the head command to the world one way,
    with the nav it made (if any) for the world to pass on.  In Python that
    is TacticalService.on_sonar (tactical/service.py) with
    TacticalNavigator.on_sonar and on_estimate (their compiled ticks,
    tactical/_tact.c, reached through two Python frames), _send_on_ring and
    bridge.client.Sender.send: some 220 Python opcodes a tick around the
    level's own compute (docs/PERFORMANCE.md 21.tring).  This module makes
    the same calls, in the same order, from C:

      on_sonar(ts, msg, pending) -> DEFER (or what the Python returns)
          TacticalService.on_sonar, registered as the service's `sonar`
          handler (types.MethodType, tactical/service.py) when built and
          PHOENIX_RING_COMPILED is not 0; bridge/_oneway.c's compiled
          receive calls it as it calls any handler.  Before anything
          changed, a call that is not the ring's usual one goes to the
          Python on_sonar (the reference, init's `python`), which takes it
          or raises as it always did: a Pending of another type, no
          execution peer, a message that did not come one way (the
          in-process engine, a request), no ring open, other than one
          attached and one passed message, a TacticalService of another
          class than init's (a module executed again binds its own).
          After that each line of the Python is made here, as it makes it:
          the attributes read on the service and the navigator at each use
          (through common/_attrcache.h's sites, what the specialised
          bytecode reads), the navigator's methods and the service's own
          (_write_losses, _deliver, the execution client's request with a
          fix) called as Python calls them.

    Two calls are the Python's own lines made here, where the called
    method is the plain one (its class the one init was given, the
    function in the class's dict init's, none set on the instance):

      - nav.on_sonar(msg) and nav.on_estimate(est): tactical.navigator's
        `_sonar_c` / `_estimate_c` (read from its globals at each call, as
        the methods read them; None with PHOENIX_TACT_COMPILED=0) and, when
        it declines or is None, the Python reference
        (_on_sonar_python, _on_estimate_python), called as a method;
      - self._send_on_ring(pending, head, handed), with its
        self.svc.ring.send(...): bridge.oneway's `send` (read at each
        call, as Sender.send reads it) called with the Sender, the head
        command, the world's seq, the actuators and the nav, as
        Sender.send calls it; when that declines (nothing sent) or the
        Sender is not plain, the Python _send_on_ring runs, whose send
        asks the compiled send again (it declines again) and takes the
        Python encode, or refuses.

    A method replaced on a class or an instance (engine.replay's recorder,
    a test) is called as a method.  An exception raised on the way leaves
    the state the Python lines leave and goes up to the caller (bridge's
    receive hands it to Service._handler_failed), its traceback starting at
    the frame that raised (not at on_sonar's).  counts() says how many
    calls took the ring's turn here and how many went to the Python
    (tests/test_ringturn.py compares the two bit for bit). */

#define PY_SSIZE_T_CLEAN
#include <Python.h>

#include "../bridge/_service_capi.h"	/* Pending's slots, svc_intern */
#include "../common/_attrcache.h"	/* phx_ga, phx_sa */
#include "_navkey.h"		/* phx_nav_key_ne, phx_tuple_of */

#define NAV_KEY_MAX 16			/* the nav key's fields read without its tuple */

static struct
{ PyObject *defer;			/* bridge.service.DEFER */
  PyObject *ts_type;			/* TacticalService */
  PyObject *python;			/* TacticalService.on_sonar (the function) */
  PyObject *send_on_ring;		/* TacticalService._send_on_ring (the function) */
  PyObject *ts_globals;			/* tactical.service's dict: _nav_key */
  PyObject *nav_key;			/* tactical.service._nav_key, the itemgetter */
  PyObject *nav_fields;			/* its fields (a tuple of str) */
  PyObject *nav_type;			/* TacticalNavigator */
  PyObject *nav_on_sonar, *nav_on_estimate;	/* its functions */
  PyObject *nav_globals;		/* tactical.navigator's dict: _sonar_c, _estimate_c, PING_PERIOD_S */
  PyObject *pending_type;		/* bridge.service.Pending */
  PyObject *sender_type, *sender_send;	/* bridge.client.Sender and its send */
  PyObject *oneway;			/* bridge.oneway: its `send`, read at each call */
  PyObject *deque_type;			/* collections.deque */
  Py_ssize_t pending_off[P_SLOTS];
  unsigned long long turns, declined;	/* calls taken here, calls handed to the Python (saturate) */
  int ready;
} G;

static PyObject *zero_int, *one_int, *empty_tuple;

#define STRS(X) \
  X(execution) X(svc) X(ring) X(nav) X(phase) X(_ticks_since_nav) X(_last_nav_key) X(_last_est) \
  X(nav_period_ticks) X(events) X(pending_directive) X(mode) X(awaiting_ack) X(end) X(held_tick) \
  X(losses) X(plans) X(_write_losses) X(_deliver) X(_send_on_ring) X(on_sonar) X(on_estimate) \
  X(_on_sonar_python) X(_on_estimate_python) X(_sonar_c) X(_estimate_c) X(PING_PERIOD_S) X(_nav_key) \
  X(fix) X(type) X(head_command) X(lockstep) X(request) X(extend) X(send) X(reply) X(attach)
#define STR_DECL(n) *s_##n,
static PyObject STRS(STR_DECL) *s_end_of_names_;
#undef STR_DECL

/* the attribute sites (common/_attrcache.h), by object and attribute */
#define SITES(X) \
  X(ts_execution) X(ts_svc) X(ts_nav) X(ts_phase) X(ts__ticks_since_nav) X(ts__last_nav_key) \
  X(ts__last_est) X(ts_nav_period_ticks) X(ts_events) X(ts_pending_directive) X(ts_mode) \
  X(ts_awaiting_ack) X(ts_end) X(ts_held_tick) X(svc_ring) X(nav_losses) X(nav_plans)
#define SITE_ENUM(n) S_##n,
enum { SITES(SITE_ENUM) N_SITES };
#undef SITE_ENUM
static phx_attr_site at[N_SITES];

#define GA(site, obj, name) phx_ga(&at[S_##site], (obj), s_##name)
#define SA(site, obj, name, v) phx_sa(&at[S_##site], (obj), s_##name, (v))

/* -- helpers --------------------------------------------------------------- */

static void
count(unsigned long long *n)
{ if ( *n < ~0ULL )
    (*n)++;
}

/* the truth of obj.name through a site: 1, 0, or -1 with the error */
static int
ga_true(phx_attr_site *c, PyObject *obj, PyObject *name)
{ PyObject *v = phx_ga(c, obj, name);

  if ( !v )
    return -1;
  int b = PyObject_IsTrue(v);
  Py_DECREF(v);
  return b;
}

/* obj.name is None through a site: 1, 0, or -1 with the error */
static int
ga_is_none(phx_attr_site *c, PyObject *obj, PyObject *name)
{ PyObject *v = phx_ga(c, obj, name);

  if ( !v )
    return -1;
  int b = v == Py_None;
  Py_DECREF(v);
  return b;
}

/* 1 when obj (an instance of a class whose instances keep their attributes
   inline or in their managed dict) has no attribute `name` of its own, so
   that obj.name is what its class gives; 0 when it has one, or when that
   cannot be told without asking for its __dict__ (which would turn its
   inline values into a dict): the caller then calls obj.name.  The inline
   values are looked for among the class's shared keys as they are now (a
   new attribute may have been added to them since the type's tag was
   given), by identity or else as an equal str: `obj.x = v` interns the
   name, but object.__setattr__ keeps the str it is given. */
static int
no_own_attr(PyObject *obj, PyObject *name)
{
#if PHX_ATTRCACHE
  PyTypeObject *tp = Py_TYPE(obj);

  if ( !phx_attrcache_on || !PyType_HasFeature(tp, Py_TPFLAGS_MANAGED_DICT) ||
       !PyType_HasFeature(tp, Py_TPFLAGS_HEAPTYPE) || tp->tp_getattro != PyObject_GenericGetAttr )
    return 0;
  phx_dictvalues *vals = phx_inline_values(obj);
  if ( vals )				/* every attribute is one of the shared keys */
  { const phx_dictkeys *keys = (const phx_dictkeys *)((PyHeapTypeObject *)tp)->ht_cached_keys;
    if ( !keys || keys->dk_kind != PHX_DICT_KEYS_SPLIT )
      return 0;
    const phx_ukey_entry *ent = phx_ukey_entries(keys);
    Py_ssize_t len = PyUnicode_GET_LENGTH(name);
    for(Py_ssize_t i = 0; i < keys->dk_nentries; i++)
    { PyObject *k = ent[i].me_key;	/* an exact str: compared without Python code */
      if ( k == name || (PyUnicode_GET_LENGTH(k) == len && PyUnicode_Compare(k, name) == 0) )
	return vals->values[i] == NULL;
    }
    return 1;
  }
  PyObject *d = phx_managed_dict(obj);
  if ( !d )
    return 1;
  if ( !PyDict_CheckExact(d) )
    return 0;
  PyObject *v = PyDict_GetItemWithError(d, name);	/* str keys: what the generic lookup asks */
  if ( !v && PyErr_Occurred() )
  { PyErr_Clear();
    return 0;
  }
  return v == NULL;
#else
  (void)obj; (void)name;
  return 0;
#endif
}

/* obj.name is the plain method: obj an instance of `type` itself, whose
   dict (or a base's) gives the function `fn` for `name`, and none of its
   own */
static int
plain_method(PyObject *obj, PyObject *type, PyObject *name, PyObject *fn)
{ return (PyObject *)Py_TYPE(obj) == type && _PyType_Lookup((PyTypeObject *)type, name) == fn
	 && no_own_attr(obj, name);
}

/* obj.name(args...) as Python calls it */
static PyObject *
call_method(PyObject *obj, PyObject *name, PyObject *a1, PyObject *a2, PyObject *a3)
{ PyObject *args[4] = { obj, a1, a2, a3 };
  size_t n = a1 == NULL ? 1 : a2 == NULL ? 2 : a3 == NULL ? 3 : 4;

  return PyObject_VectorcallMethod(name, args, n | PY_VECTORCALL_ARGUMENTS_OFFSET, NULL);
}

/* a global of a module's dict, borrowed, or NULL (no error: missing; with
   the error set: the lookup failed) */
static PyObject *
global(PyObject *globals, PyObject *name)
{ return PyDict_GetItemWithError(globals, name);
}

/* nav.on_sonar(msg) (est NULL) or nav.on_estimate(est): the method's own
   lines when it is the plain one (the compiled tick, else the Python
   reference), else the method called */
static PyObject *
nav_call(PyObject *nav, PyObject *arg, int estimate)
{ PyObject *name = estimate ? s_on_estimate : s_on_sonar;

  if ( plain_method(nav, G.nav_type, name, estimate ? G.nav_on_estimate : G.nav_on_sonar) )
  { PyObject *c = global(G.nav_globals, estimate ? s__estimate_c : s__sonar_c), *pp = NULL, *out;
    if ( !c )
    { if ( PyErr_Occurred() )
	return NULL;
      goto method;			/* the method raises its NameError */
    }
    if ( c != Py_None )
    { Py_INCREF(c);			/* held: the next lookup may run Python code */
      if ( estimate && !(pp = global(G.nav_globals, s_PING_PERIOD_S)) )
      { Py_DECREF(c);
	if ( PyErr_Occurred() )
	  return NULL;
	goto method;
      }
      Py_XINCREF(pp);
      PyObject *a[3] = { nav, arg, pp };
      out = PyObject_Vectorcall(c, a, estimate ? 3 : 2, NULL);
      Py_DECREF(c);
      Py_XDECREF(pp);
      if ( !out || out != Py_None )
	return out;
      Py_DECREF(out);
    }
    return call_method(nav, estimate ? s__on_estimate_python : s__on_sonar_python, arg, NULL, NULL);
  }
method:
  return call_method(nav, name, arg, NULL, NULL);
}

/* the item m[k] (a new reference), as m[k] in Python */
static PyObject *
item(PyObject *m, PyObject *k)
{ if ( PyDict_CheckExact(m) )
  { PyObject *v = PyDict_GetItemWithError(m, k);
    if ( v )
      return Py_NewRef(v);
    if ( !PyErr_Occurred() )
      _PyErr_SetKeyError(k);
    return NULL;
  }
  return PyObject_GetItem(m, k);
}

/* the truth of m[k]: 1, 0, or -1 with the error */
static int
item_true(PyObject *m, PyObject *k)
{ PyObject *v = item(m, k);

  if ( !v )
    return -1;
  int b = PyObject_IsTrue(v);
  Py_DECREF(v);
  return b;
}

/* key = _nav_key(nav_req): its values in vals (new references; the count
   returned) when _nav_key is init's itemgetter and nav_req an exact dict
   whose keys are all exact str, the tuple made only when kept; else *key,
   the tuple the global _nav_key makes (0 returned), or -1 with the error */
static int
nav_key_values(PyObject *nav_req, PyObject **vals, PyObject **key)
{ PyObject *g = global(G.ts_globals, s__nav_key);

  *key = NULL;
  if ( !g )
  { if ( !PyErr_Occurred() )
      PyErr_Format(PyExc_NameError, "name '%U' is not defined", s__nav_key);
    return -1;
  }
  if ( g == G.nav_key && PyDict_CheckExact(nav_req) )
  { /* nav_req[f] for each field: the dict's entries looked through once,
       each key matched by identity (the fields and the dict's keys are
       interned); a field not found so is looked up.  Only when every key is
       an exact str: a lookup then compares str with str and runs no Python
       code, so that skipping it, or holding a value borrowed across it,
       is what the itemgetter's lookups give.  A key of another type (its
       __eq__ may change the dict) goes to the itemgetter. */
    Py_ssize_t n = PyTuple_GET_SIZE(G.nav_fields), pos = 0, found = 0, i;
    PyObject *const *f = &PyTuple_GET_ITEM(G.nav_fields, 0), *k, *v;
#if PHX_ATTRCACHE
    /* a dict's keys of other kinds than "general" are exact str only (3.11's
       insertdict makes them general for any other key) */
    int plain = ((const phx_dictkeys *)((PyDictObject *)nav_req)->ma_keys)->dk_kind != PHX_DICT_KEYS_GENERAL;
#else
    int plain = -1;			/* each key looked at */
#endif
    for(i = 0; i < n; i++)
      vals[i] = NULL;
    while ( plain && (plain < 0 || found < n) && PyDict_Next(nav_req, &pos, &k, &v) )
    { if ( plain < 0 && !PyUnicode_CheckExact(k) )
      { plain = 0;
	break;
      }
      if ( found < n )
	for(i = 0; i < n; i++)
	  if ( f[i] == k )
	  { if ( !vals[i] )
	    { vals[i] = v;
	      found++;
	    }
	    break;
	  }
    }
    if ( plain )
    { for(i = 0; i < n && found < n; i++)
	if ( !vals[i] && !(vals[i] = PyDict_GetItemWithError(nav_req, f[i])) )
	  break;
      if ( i == n || found == n )
      { for(i = 0; i < n; i++)
	  Py_INCREF(vals[i]);
	return (int)n;
      }
      if ( PyErr_Occurred() )
	return -1;
    }
  }
  Py_INCREF(g);
  *key = PyObject_CallOneArg(g, nav_req);	/* raises as the Python */
  Py_DECREF(g);
  return *key ? 0 : -1;
}

/* head, events = res (new references), as Python 3.11's UNPACK_SEQUENCE
   unpacks two: an exact tuple or list of two at once, anything else
   iterated (unpack_iterable: three items at most, its errors) */
static int
unpack2(PyObject *res, PyObject **a, PyObject **b)
{ PyObject *it, *w[3];
  int i;

  if ( (PyTuple_CheckExact(res) || PyList_CheckExact(res)) && Py_SIZE(res) == 2 )
  { PyObject **items = PyTuple_CheckExact(res) ? &PyTuple_GET_ITEM(res, 0) : &PyList_GET_ITEM(res, 0);
    *a = Py_NewRef(items[0]);
    *b = Py_NewRef(items[1]);
    return 0;
  }
  if ( !(it = PyObject_GetIter(res)) )
  { if ( PyErr_ExceptionMatches(PyExc_TypeError) && Py_TYPE(res)->tp_iter == NULL && !PySequence_Check(res) )
      PyErr_Format(PyExc_TypeError, "cannot unpack non-iterable %.200s object", Py_TYPE(res)->tp_name);
    return -1;
  }
  for(i = 0; i < 3 && (w[i] = PyIter_Next(it)); i++)
    ;
  if ( i == 2 && !PyErr_Occurred() )
  { Py_DECREF(it);
    *a = w[0];
    *b = w[1];
    return 0;
  }
  if ( i == 3 )
  { Py_DECREF(w[2]);
    PyErr_SetString(PyExc_ValueError, "too many values to unpack (expected 2)");
    i = 2;
  } else if ( !PyErr_Occurred() )
    PyErr_Format(PyExc_ValueError, "not enough values to unpack (expected 2, got %d)", i);
  while ( i-- > 0 )			/* the items, then the iterator, as unpack_iterable */
    Py_DECREF(w[i]);
  Py_DECREF(it);
  return -1;
}

/* a Pending's slot (borrowed; the Pending is held by the caller) */
static PyObject *
slot(PyObject *pending, int i)
{ return *(PyObject **)((char *)pending + G.pending_off[i]);
}

/* an exact list or tuple of one item */
static int
one_item(PyObject *o)
{ return (PyList_CheckExact(o) || PyTuple_CheckExact(o)) && Py_SIZE(o) == 1;
}

/* self._send_on_ring(pending, head, handed): Sender.send's compiled call
   when the method and the Sender are plain and it takes the message, else
   the Python method; 0, or -1 with the error */
static int
send_on_ring(PyObject *ts, PyObject *pending, PyObject *head, PyObject *handed)
{ PyObject *hd = handed ? handed : Py_None, *r;

  if ( (PyObject *)Py_TYPE(ts) == G.ts_type && no_own_attr(ts, s__send_on_ring)
       && _PyType_Lookup((PyTypeObject *)G.ts_type, s__send_on_ring) == G.send_on_ring )
  { PyObject *svc = GA(ts_svc, ts, svc), *ring = NULL, *send = NULL;
    int done = 0;
    if ( !svc || !(ring = GA(svc_ring, svc, ring)) )
    { Py_XDECREF(svc);
      return -1;
    }
    if ( plain_method(ring, G.sender_type, s_send, G.sender_send) && PyDict_CheckExact(head) )
    { if ( !(send = PyObject_GetAttr(G.oneway, s_send)) )
      { Py_DECREF(svc);
	Py_DECREF(ring);
	return -1;
      }
      if ( send != Py_None )
      { /* ring.send(head, seq=pending.seq, attach=pending.passed, passed=handed or ()) */
	PyObject *a[5] = { ring, head, slot(pending, P_SEQ), slot(pending, P_PASSED), handed ? handed : empty_tuple };
	for(int i = 2; i < 4; i++)
	  Py_INCREF(a[i]);
	r = PyObject_Vectorcall(send, a, 5, NULL);
	for(int i = 2; i < 4; i++)
	  Py_DECREF(a[i]);
	if ( !r )
	  done = -1;
	else
	{ done = r != Py_NotImplemented;
	  Py_DECREF(r);
	}
      }
      Py_DECREF(send);
    }
    Py_DECREF(svc);
    Py_DECREF(ring);
    if ( done < 0 )
      return -1;
    if ( done )
      return 0;
    PyObject *a[4] = { ts, pending, head, hd };	/* declined, nothing sent: the Python method */
    r = PyObject_Vectorcall(G.send_on_ring, a, 4, NULL);
  } else
    r = call_method(ts, s__send_on_ring, pending, head, hd);
  if ( !r )
    return -1;
  Py_DECREF(r);
  return 0;
}

/* -- on_sonar -------------------------------------------------------------- */

/* the checks on_sonar makes before the level is touched, none of which
   changes anything: 1 the ring's usual turn, 0 the Python's, -1 error */
static int
usual(PyObject *ts, PyObject *pending)
{ PyObject *svc;
  int b;

  if ( (PyObject *)Py_TYPE(ts) != G.ts_type || (PyObject *)Py_TYPE(pending) != G.pending_type )
    return 0;
  if ( (b = ga_is_none(&at[S_ts_execution], ts, s_execution)) != 0 )
    return b < 0 ? -1 : 0;
  if ( slot(pending, P_ONEWAY) != Py_True || !one_item(slot(pending, P_ATTACHED))
       || !one_item(slot(pending, P_PASSED)) )
    return 0;
  if ( !(svc = GA(ts_svc, ts, svc)) )
    return -1;
  b = ga_is_none(&at[S_svc_ring], svc, s_ring);
  Py_DECREF(svc);
  return b < 0 ? -1 : !b;
}

static PyObject *
on_sonar(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{ PyObject *ts, *msg, *pending, *nav = NULL, *nav_req = NULL, *key = NULL, *tmp = NULL, *handed = NULL;
  PyObject *res = NULL, *head = NULL, *events = NULL, *result = NULL;
  PyObject *kvals[NAV_KEY_MAX];
  int b, nkv = 0;

  (void)self;
  if ( nargs != 3 )
  { PyErr_Format(PyExc_TypeError, "on_sonar() takes 3 arguments (ts, msg, pending), got %zd", nargs);
    return NULL;
  }
  if ( !G.ready )
  { PyErr_SetString(PyExc_RuntimeError, "tactical._ringturn: init() was not called");
    return NULL;
  }
  ts = args[0]; msg = args[1]; pending = args[2];
  if ( (b = usual(ts, pending)) <= 0 )
  { PyObject *fn;
    if ( b < 0 )
      return NULL;
    count(&G.declined);
    /* the Python on_sonar: init's, or the class's of a TacticalService of another module's */
    fn = (PyObject *)Py_TYPE(ts) == G.ts_type ? G.python : _PyType_Lookup(Py_TYPE(ts), s_on_sonar);
    if ( !fn )
    { PyErr_Format(PyExc_TypeError, "tactical._ringturn.on_sonar: %R has no on_sonar", (PyObject *)Py_TYPE(ts));
      return NULL;
    }
    Py_INCREF(fn);
    PyObject *a[3] = { ts, msg, pending };
    result = PyObject_Vectorcall(fn, a, 3, NULL);
    Py_DECREF(fn);
    return result;
  }
  count(&G.turns);
  Py_INCREF(pending);			/* held: its slots are read below */
  Py_INCREF(msg);

  /* nav_req = self.nav.on_sonar(msg); nav_req["phase"] = self.phase */
  if ( !(nav = GA(ts_nav, ts, nav)) || !(nav_req = nav_call(nav, msg, 0)) )
    goto error;
  Py_CLEAR(nav);
  if ( !(tmp = GA(ts_phase, ts, phase)) || PyObject_SetItem(nav_req, s_phase, tmp) < 0 )
    goto error;
  Py_CLEAR(tmp);
  /* key = _nav_key(nav_req); self._ticks_since_nav += 1 */
  if ( (nkv = nav_key_values(nav_req, kvals, &key)) < 0 )
  { nkv = 0;
    goto error;
  }
  { PyObject *n = GA(ts__ticks_since_nav, ts, _ticks_since_nav);
    if ( !n )
      goto error;
    tmp = PyNumber_InPlaceAdd(n, one_int);
    Py_DECREF(n);
    if ( !tmp || SA(ts__ticks_since_nav, ts, _ticks_since_nav, tmp) < 0 )
      goto error;
    Py_CLEAR(tmp);
  }
  /* handed = None
     if (nav_req["fix"] or key != self._last_nav_key or self._last_est is None
	 or self._ticks_since_nav >= self.nav_period_ticks): */
  { int send;
    if ( (send = item_true(nav_req, s_fix)) < 0 )
      goto error;
    if ( !send )
    { if ( !(tmp = GA(ts__last_nav_key, ts, _last_nav_key)) || (send = phx_nav_key_ne(key, kvals, nkv, tmp)) < 0 )
	goto error;
      Py_CLEAR(tmp);
    }
    if ( !send && (send = ga_is_none(&at[S_ts__last_est], ts, s__last_est)) < 0 )
      goto error;
    if ( !send )
    { PyObject *n = GA(ts__ticks_since_nav, ts, _ticks_since_nav), *p = NULL;
      if ( !n || !(p = GA(ts_nav_period_ticks, ts, nav_period_ticks)) )
      { Py_XDECREF(n);
	goto error;
      }
      send = PyObject_RichCompareBool(n, p, Py_GE);
      Py_DECREF(n);
      Py_DECREF(p);
      if ( send < 0 )
	goto error;
    }
    if ( send )
    { /* relayed = pending.attached[0] if pending.attached else None */
      PyObject *att = Py_NewRef(slot(pending, P_ATTACHED)), *relayed = NULL;
      int fix;
      b = PyObject_IsTrue(att);
      Py_DECREF(att);
      if ( b > 0 )			/* pending.attached read again, as Python reads it */
      { att = Py_NewRef(slot(pending, P_ATTACHED));
	relayed = PyObject_GetItem(att, zero_int);
	Py_DECREF(att);
      } else if ( b == 0 )
	relayed = Py_NewRef(Py_None);
      if ( !relayed )
	goto error;
      fix = relayed == Py_None ? 1 : item_true(nav_req, s_fix);
      if ( fix < 0 )
      { Py_DECREF(relayed);
	goto error;
      }
      if ( relayed != Py_None && !fix )
      { /* the estimate the world brought answers the nav, which goes back
	   with the head command */
	b = SA(ts__last_est, ts, _last_est, relayed);
	Py_DECREF(relayed);
	if ( b < 0 || PyObject_SetItem(nav_req, s_type, s_nav) < 0 || !(handed = PyList_New(1)) )
	  goto error;
	PyList_SET_ITEM(handed, 0, Py_NewRef(nav_req));
      } else
      { /* self._last_est = self.execution.request("nav", **nav_req) */
	PyObject *client, *fn = NULL, *kw = NULL, *a1 = NULL;
	Py_DECREF(relayed);
	if ( !(client = GA(ts_execution, ts, execution)) )
	  goto error;
	fn = PyObject_GetAttr(client, s_request);
	Py_DECREF(client);
	if ( fn && (kw = PyDict_New()) && PyDict_Update(kw, nav_req) == 0 && (a1 = PyTuple_Pack(1, s_nav)) )
	  tmp = PyObject_Call(fn, a1, kw);
	Py_XDECREF(fn);
	Py_XDECREF(kw);
	Py_XDECREF(a1);
	if ( !tmp || SA(ts__last_est, ts, _last_est, tmp) < 0 )
	  goto error;
	Py_CLEAR(tmp);
      }
      /* self._last_nav_key = key; self._ticks_since_nav = 0 */
      if ( !key && !(key = phx_tuple_of(kvals, nkv)) )
	goto error;
      if ( SA(ts__last_nav_key, ts, _last_nav_key, key) < 0 || SA(ts__ticks_since_nav, ts, _ticks_since_nav, zero_int) < 0 )
	goto error;
    }
  }
  /* head, events = self.nav.on_estimate(self._last_est) */
  { PyObject *e = GA(ts__last_est, ts, _last_est);
    if ( !e || !(nav = GA(ts_nav, ts, nav)) )
    { Py_XDECREF(e);
      goto error;
    }
    res = nav_call(nav, e, 1);
    Py_DECREF(e);
    Py_CLEAR(nav);
    if ( !res || unpack2(res, &head, &events) < 0 )
      goto error;
  }
  /* if self.nav.losses or self.nav.plans: self._write_losses() */
  if ( !(nav = GA(ts_nav, ts, nav)) || (b = ga_true(&at[S_nav_losses], nav, s_losses)) < 0 )
    goto error;
  if ( !b )
  { Py_CLEAR(nav);
    if ( !(nav = GA(ts_nav, ts, nav)) || (b = ga_true(&at[S_nav_plans], nav, s_plans)) < 0 )
      goto error;
  }
  Py_CLEAR(nav);
  if ( b )
  { if ( !(tmp = call_method(ts, s__write_losses, NULL, NULL, NULL)) )
      goto error;
    Py_CLEAR(tmp);
  }
  /* head["type"] = "head_command"; self.events.extend(events) */
  if ( PyObject_SetItem(head, s_type, s_head_command) < 0 || !(tmp = GA(ts_events, ts, events)) )
    goto error;
  if ( !(PyList_CheckExact(events) && PyList_GET_SIZE(events) == 0 && (PyObject *)Py_TYPE(tmp) == G.deque_type) )
  { PyObject *r = call_method(tmp, s_extend, events, NULL, NULL);
    if ( !r )
      goto error;
    Py_DECREF(r);
  }
  Py_CLEAR(tmp);
  /* if self.pending_directive is not None and self.events: self._deliver() */
  if ( (b = ga_is_none(&at[S_ts_pending_directive], ts, s_pending_directive)) < 0 )
    goto error;
  if ( !b && (b = ga_true(&at[S_ts_events], ts, s_events)) != 0 )
  { if ( b < 0 || !(tmp = call_method(ts, s__deliver, NULL, NULL, NULL)) )
      goto error;
    Py_CLEAR(tmp);
  }
  /* if self.mode == "lockstep" and self.awaiting_ack and not self.end: held */
  { PyObject *mode = GA(ts_mode, ts, mode);
    if ( !mode )
      goto error;
    b = PyObject_RichCompareBool(mode, s_lockstep, Py_EQ);
    Py_DECREF(mode);
    if ( b > 0 )
      b = ga_true(&at[S_ts_awaiting_ack], ts, s_awaiting_ack);
    if ( b > 0 )
    { b = ga_true(&at[S_ts_end], ts, s_end);
      b = b < 0 ? -1 : !b;
    }
    if ( b < 0 )
      goto error;
    if ( b )
    { PyObject *hd = PyTuple_Pack(3, pending, head, handed ? handed : Py_None);
      if ( !hd )
	goto error;
      b = SA(ts_held_tick, ts, held_tick, hd);
      Py_DECREF(hd);
      if ( b < 0 )
	goto error;
      result = Py_NewRef(G.defer);
      goto done;
    }
  }
  /* head["end"] = self.end */
  if ( !(tmp = GA(ts_end, ts, end)) || PyObject_SetItem(head, s_end, tmp) < 0 )
    goto error;
  Py_CLEAR(tmp);
  tmp = Py_NewRef(slot(pending, P_ONEWAY));	/* held while its truth is asked */
  b = PyObject_IsTrue(tmp);
  Py_CLEAR(tmp);
  if ( b < 0 )
    goto error;
  if ( b )
  { if ( send_on_ring(ts, pending, head, handed) < 0 )
      goto error;
    result = Py_NewRef(G.defer);		/* sent on */
  } else if ( handed )
  { /* self.svc.reply(pending, head, attach=handed) */
    PyObject *svc = GA(ts_svc, ts, svc), *kwn = NULL, *r = NULL;
    if ( svc && (kwn = PyTuple_Pack(1, s_attach)) )
    { PyObject *a[4] = { svc, pending, head, handed };
      r = PyObject_VectorcallMethod(s_reply, a, 3 | PY_VECTORCALL_ARGUMENTS_OFFSET, kwn);
    }
    Py_XDECREF(svc);
    Py_XDECREF(kwn);
    if ( !r )
      goto error;
    Py_DECREF(r);
    result = Py_NewRef(G.defer);		/* answered */
  } else
    result = Py_NewRef(head);
  goto done;

error:
  result = NULL;
done:
  for(int i = 0; i < nkv; i++)
    Py_DECREF(kvals[i]);
  Py_XDECREF(key);
  Py_XDECREF(nav);
  Py_XDECREF(nav_req);
  Py_XDECREF(tmp);
  Py_XDECREF(handed);
  Py_XDECREF(res);
  Py_XDECREF(head);
  Py_XDECREF(events);
  Py_DECREF(msg);
  Py_DECREF(pending);
  return result;
}

/* -- init ------------------------------------------------------------------ */

static void
clear_refs(void)
{ Py_CLEAR(G.defer); Py_CLEAR(G.ts_type); Py_CLEAR(G.python); Py_CLEAR(G.send_on_ring); Py_CLEAR(G.ts_globals);
  Py_CLEAR(G.nav_key); Py_CLEAR(G.nav_fields); Py_CLEAR(G.nav_type); Py_CLEAR(G.nav_on_sonar);
  Py_CLEAR(G.nav_on_estimate); Py_CLEAR(G.nav_globals); Py_CLEAR(G.pending_type); Py_CLEAR(G.sender_type);
  Py_CLEAR(G.sender_send); Py_CLEAR(G.oneway); Py_CLEAR(G.deque_type);
}

/* init(...): the objects on_sonar uses.  Called again (tactical/service.py
   executed again as __main__, with classes of its own), it binds the new
   ones: a service of an earlier class then gets its class's Python on_sonar. */
static PyObject *
init(PyObject *self, PyObject *args, PyObject *kw)
{ static char *names[] = { "defer", "ts_type", "python", "send_on_ring", "ts_globals", "nav_key", "nav_fields",
			   "nav_type", "nav_on_sonar", "nav_on_estimate", "nav_globals", "pending_type",
			   "sender_type", "sender_send", "oneway", "deque_type", NULL };
  PyObject *o[16];
  Py_ssize_t off[P_SLOTS];

  (void)self;
  if ( !PyArg_ParseTupleAndKeywords(args, kw, "OO!OOO!OO!O!OOO!O!O!OOO!:init", names, &o[0], &PyType_Type, &o[1],
				    &o[2], &o[3], &PyDict_Type, &o[4], &o[5], &PyTuple_Type, &o[6],
				    &PyType_Type, &o[7], &o[8], &o[9], &PyDict_Type, &o[10], &PyType_Type, &o[11],
				    &PyType_Type, &o[12], &o[13], &o[14], &PyType_Type, &o[15]) )
    return NULL;
  if ( PyTuple_GET_SIZE(o[6]) > NAV_KEY_MAX )
  { PyErr_Format(PyExc_ValueError, "tactical._ringturn: at most %d nav key fields", NAV_KEY_MAX);
    return NULL;
  }
  for(Py_ssize_t i = 0; i < PyTuple_GET_SIZE(o[6]); i++)
    if ( !PyUnicode_CheckExact(PyTuple_GET_ITEM(o[6], i)) )
    { PyErr_SetString(PyExc_TypeError, "tactical._ringturn: the nav key's fields must be str");
      return NULL;
    }
  if ( !svc_find_pending_slots(o[11], off) )
  { PyErr_SetString(PyExc_TypeError, "tactical._ringturn: Pending's eight slots not found");
    return NULL;
  }
  clear_refs();
  for(int i = 0; i < 16; i++)
    Py_INCREF(o[i]);
  G.defer = o[0]; G.ts_type = o[1]; G.python = o[2]; G.send_on_ring = o[3]; G.ts_globals = o[4];
  G.nav_key = o[5]; G.nav_fields = o[6]; G.nav_type = o[7]; G.nav_on_sonar = o[8]; G.nav_on_estimate = o[9];
  G.nav_globals = o[10]; G.pending_type = o[11]; G.sender_type = o[12]; G.sender_send = o[13];
  G.oneway = o[14]; G.deque_type = o[15];
  memcpy(G.pending_off, off, sizeof off);
  G.ready = 1;
  Py_RETURN_NONE;
}

static PyObject *
counts(PyObject *self, PyObject *unused)
{ (void)self; (void)unused;
  return Py_BuildValue("(KK)", G.turns, G.declined);
}

static PyObject *
attr_cache(PyObject *self, PyObject *arg)
{ (void)self;
  int on = PyObject_IsTrue(arg);
  if ( on < 0 )
    return NULL;
  phx_attrcache_on = on;
  memset(at, 0, sizeof at);
  Py_RETURN_NONE;
}

static PyMethodDef methods[] = {
  {"init", (PyCFunction)(void (*)(void))init, METH_VARARGS | METH_KEYWORDS,
   "init(defer=, ts_type=, python=, send_on_ring=, ts_globals=, nav_key=, nav_fields=, nav_type=, nav_on_sonar=, "
   "nav_on_estimate=, nav_globals=, pending_type=, sender_type=, sender_send=, oneway=, deque_type=): the objects "
   "on_sonar uses (a later call binds new ones)"},
  {"on_sonar", (PyCFunction)(void (*)(void))on_sonar, METH_FASTCALL,
   "on_sonar(ts, msg, pending): TacticalService.on_sonar, the ring's usual turn in one call"},
  {"counts", counts, METH_NOARGS,
   "counts() -> (turns, declined): the calls taken here and those handed to the Python on_sonar"},
  {"attr_cache", attr_cache, METH_O,
   "attr_cache(on): the attribute sites used (True, the default) or every read the generic one (tests)"},
  {NULL, NULL, 0, NULL}
};

static struct PyModuleDef module = {
  PyModuleDef_HEAD_INIT, "_ringturn", "The tactical level's usual turn on the lockstep ring in one call.", -1,
  methods, NULL, NULL, NULL, NULL
};

PyMODINIT_FUNC
PyInit__ringturn(void)
{
#define STR_NAME(n) { &s_##n, #n },
  static const svc_name in[] = { STRS(STR_NAME) };
#undef STR_NAME

  (void)s_end_of_names_;
  if ( svc_intern(in, sizeof in / sizeof in[0]) < 0 )
    return NULL;
  if ( (!zero_int && !(zero_int = PyLong_FromLong(0))) || (!one_int && !(one_int = PyLong_FromLong(1)))
       || (!empty_tuple && !(empty_tuple = PyTuple_New(0))) )
    return NULL;
  return PyModule_Create(&module);
}
