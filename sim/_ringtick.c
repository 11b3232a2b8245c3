/*  sim/_ringtick.c: the world's usual tick on the services' lockstep ring in
    one call.

    step(ss) does what these Python lines do for one tick of a world whose
    ring is open (docs/INTERFACES.md, "The lockstep ring"), in the same order
    and with the same calls of the world and of the bridge:

      - sim.service.SimService.step, its ring branch (the sensors sent to the
        execution level with the handed nav attached and the sonar passed on,
        the wait, the head command applied, the telemetry and sonar lines, the
        plant's step, the costs, the end);
      - bridge.client.Sender.send of the sensors (the next seq, then
        bridge.oneway.send, or the Python encode and send when it declines);
      - SimService._ring_wait while nothing unusual comes: the poll of the
        world's socket, each message received handed to bridge.oneway.receive
        (the ring's head command reaches SimService._on_ring_head through it)
        or, when that declines, to Service.handle_frames (a status, a ping,
        anything not usual).

    The world's own calls stay calls of its methods (World.sensors,
    set_head, truth, step), looked up on the object at each call, so
    engine.replay still records them (World's own functions' compiled
    branch made without their frames: sim/_worldcall.h); World.t_s is read without its
    getter's frame while it is the plain property (sim/_worldtime.h).  The
    tick's attribute reads and writes go through sites of
    common/_attrcache.h (what the interpreter's specialised bytecode reads,
    with the generic lookup for anything else), its cost clocks are read as
    time.perf_counter and time.monotonic read them (common/_capi.h), and
    the sensors' and sonar's dicts are copies of a template filled in
    (common/_dictlayout.h).  step(ss) returns False,
    having changed nothing, and SimService.step runs its Python lines, when
    the tick is not usual: no ring, no relay, a view, the in-process engine's
    compiled tick, a ping without a finite heading (the Python drops it) or
    of another shape, a class or a method replaced (SimService._ring_wait,
    Sender.send, Service.handle_frames), a log that is not a plain LineLog
    with its compiled buffer, the compiled receive switched off on the
    world's service.  Once the world has been asked for its sensors the tick
    is this call's: what is rare after that is the Python code's own,
    called: a refusal on the ring, a shutdown and the peer timeout go to
    SimService._ring_wait (given the deadline this call set, so the timeout
    is the same), the contacts to SimService.report_contacts, the end to
    SimService.check_end, pings of another shape to
    sim.service._sonar_lines.  An exception from any of them, or from a
    level's call, propagates as from the Python lines.

    The lines are formatted by sim/_csvrow.cc's C API into the logs'
    pending lines (the bytes LineLog.write writes for csv_line_mapped's
    text, as engine/_fused.c writes them).  No arithmetic on the world's
    numbers is done here, only the cost clock's differences, as the Python
    does them.  PHOENIX_RING_COMPILED=0 (or a process without the compiled
    ring, bridge/oneway.py) runs the Python lines alone. */

#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>

#include "../common/_capi.h"
#include "../common/_attrcache.h"
#include "_csvrow_api.h"
#include "_steptail.h"
#include "_worldtime.h"

/* what init() is given, once (sim/service.py) */
static struct
{ PyObject *sim_type;			/* sim.service.SimService */
  PyObject *ring_wait;			/* SimService._ring_wait (the function) */
  PyObject *sender_type, *sender_send;	/* bridge.client.Sender and Sender.send */
  PyObject *service_type, *handle_frames;	/* bridge.service.Service and its handle_frames */
  PyObject *linelog_type;		/* sim.csvrow.LineLog */
  PyObject *clock, *monotonic;		/* time.perf_counter (sim.service._clock), time.monotonic */
  int clock_kind, monotonic_kind;	/* how each is read (phx_clock_kind, common/_capi.h) */
  PyObject *isfinite;			/* math.isfinite */
  PyObject *zmq_poll, *recv;		/* bridge.wire.zmq_poll, bridge.wire.recv_frames */
  PyObject *recv_c;			/* bridge._zmqio.recv_frames (of sock.underlying), or None */
  PyObject *oneway;			/* bridge.oneway: its receive and send, read at each tick (None: Python) */
  PyObject *truth_cols, *report_cols;	/* sim.service._TRUTH_COLUMNS, _REPORT_COLUMNS */
  PyObject *sonar_lines;		/* sim.service._sonar_lines */
  PyObject *t_s_prop;			/* World.t_s when sim.world.plain_t_s() found it plain, or None */
  long slice_ms;			/* bridge.client.SERVE_SLICE_MS */
  const csvrow_api *csv;
  PyObject *sensors_tmpl, *sonar_tmpl;	/* their dicts' templates (common/_dictlayout.h), or NULL */
  sim_world_calls wc;			/* World's calls (sim/_worldcall.h: init's world_calls) */
  int ready;
} G;

#define NAMES(X) \
  X(relay) X(ring) X(fused) X(view) X(world) X(pings) X(svc) X(telemetry) X(sonar_log) \
  X(_lines) X(_raw_write) X(write) X(flush) X(oneway_shortcut) X(oneway_compiled) X(handle_frames) \
  X(t_s) X(sensors) X(psi) X(r) X(depth) X(tick) X(type) X(t) X(gyro_valid) X(sonar) \
  X(ping_t) X(ping_bearing) X(ping_range) X(ping_psi) X(_seq) X(_handed) X(send_bytes_python) \
  X(_encode) X(_ring_seq) X(peer_timeout_s) X(_ring_got) X(_ring_error) X(stopping) X(sock) \
  X(_pollin) X(closed) X(underlying) X(_ring_wait) X(wall_first) X(set_head) X(mode) X(center) X(width) \
  X(step) X(truth) X(phase) X(v_ls) X(v_rs) X(v_blr) X(v_slr) X(v_vert) X(contact_log) \
  X(report_contacts) X(send) X(receive) X(wall_last) X(cost_s) X(end) X(max_sim_time_s) X(check_end) \
  X(_core) X(_t_now) X(t_now)

#define DECL(n) static PyObject *s_##n;
NAMES(DECL)
#undef DECL
static PyObject *one_int, *kw_started;		/* 1, ("_started",) */
/* the sensors' and the sonar's keys, in the Python lines' order */
static PyObject *sensors_keys[7], *sonar_keys[7];

#define XDEC(o) do { Py_XDECREF(o); (o) = NULL; } while (0)

/* The attribute reads and writes of the tick, each a site of
   common/_attrcache.h (obj.name as the interpreter's specialised bytecode
   reads and writes it, the generic lookup for anything else); the names
   are the object's and the attribute's. */
#define SITES(X) \
  X(ss_relay) X(ss_fused) X(ss_view) X(ss_ring) X(ss_svc) X(ss_telemetry) X(ss_sonar_log) X(ss_pings) \
  X(ss_world) X(ss_tick) X(ss__handed) X(ss__ring_seq) X(ss_peer_timeout_s) X(ss__ring_got) \
  X(ss__ring_error) X(ss_wall_first) X(ss_wall_last) X(ss_cost_s) X(ss_max_sim_time_s) \
  X(svc_oneway_shortcut) X(svc_oneway_compiled) X(svc_sock) X(svc__pollin) X(svc_stopping) \
  X(sock_closed) X(sock_underlying) X(ring__seq) X(log__lines) X(log__raw_write) X(w_contact_log) \
  X(w__core) X(w__t_now)
#define SITE_ENUM(n) S_##n,
enum { SITES(SITE_ENUM) N_SITES };
#undef SITE_ENUM
static phx_attr_site at[N_SITES];
static phx_member_site core_t_now;	/* world._core.t_now (sim/_worldtime.h) */

#define GA(site, obj, name) phx_ga(&at[S_##site], (obj), (name))
#define SA(site, obj, name, v) phx_sa(&at[S_##site], (obj), (name), (v))
#define GA_TRUE(site, obj, name) phx_ga_true(&at[S_##site], (obj), (name))
#define GA_IS(site, obj, name, want) phx_ga_is(&at[S_##site], (obj), (name), (want))

/* world.t_s (new reference): without the getter's frame while World.t_s is
   G.t_s_prop (sim/_worldtime.h) */
static PyObject *
world_t_s(PyObject *w)
{ PyObject *names[WT_NAMES] = { s_t_s, s__core, s__t_now, s_t_now };
  return sim_world_t_s(w, G.t_s_prop, &at[S_w__core], &at[S_w__t_now], &core_t_now, names);
}

/* mod.name for a plain module: its dict's entry when its type has no
   attribute of that name (what the generic lookup then finds), else the
   generic lookup (a module's __getattr__, a missing name's error).  A site
   remembers the entry found, with the dict's version tag (3.11's
   ma_version_tag, new at each change of any dict): the same dict unchanged
   still holds that value. */
typedef struct
{ PyObject *dict;			/* only compared, never read through */
  uint64_t version;
  PyObject *value;			/* borrowed: the dict's, while it is unchanged */
} mod_site;

static mod_site mod_sites[2];		/* bridge.oneway's receive and send */

static PyObject *
module_attr(mod_site *c, PyObject *mod, PyObject *name)
{ if ( PyModule_CheckExact(mod) && _PyType_Lookup(Py_TYPE(mod), name) == NULL )
  { PyObject *d = PyModule_GetDict(mod), *v;
#if PHX_DICTLAYOUT
    if ( d == c->dict && ((PyDictObject *)d)->ma_version_tag == c->version )
      return Py_NewRef(c->value);
#endif
    if ( (v = PyDict_GetItemWithError(d, name)) != NULL )
    {
#if PHX_DICTLAYOUT
      c->dict = d;
      c->version = ((PyDictObject *)d)->ma_version_tag;
      c->value = v;
#else
      (void)c;
#endif
      return Py_NewRef(v);
    }
    if ( PyErr_Occurred() )
      return NULL;
  }
  return PyObject_GetAttr(mod, name);
}

/* obj's instance dict has `name` (1 / 0; an error is left set).  A site
   remembers the dict last found without it and that dict's version tag
   (3.11's ma_version_tag: a new one, from one counter, at each change of
   any dict and for each new dict), so that the same dict unchanged is
   answered 0 without the look-up. */
typedef struct
{ PyObject *dict;			/* only compared, never read through */
  uint64_t version;
} own_site;

static own_site own_sites[6];		/* the two logs' write and flush, the ring's send, handle_frames */

static int
own_attr(own_site *c, PyObject *obj, PyObject *name)
{ PyObject **dp = _PyObject_GetDictPtr(obj), *d;
  int has;
  if ( dp == NULL || *dp == NULL )
    return 0;
  d = Py_NewRef(*dp);			/* held: a key's __eq__ may replace obj.__dict__ */
#if PHX_DICTLAYOUT
  uint64_t version = ((PyDictObject *)d)->ma_version_tag;	/* before: a change the look-up makes gives a new one */
  if ( d == c->dict && version == c->version )
  { Py_DECREF(d);
    return 0;
  }
#endif
  has = PyDict_GetItemWithError(d, name) != NULL;
#if PHX_DICTLAYOUT
  if ( !has && !PyErr_Occurred() )
  { c->dict = d;
    c->version = version;
  }
#else
  (void)c;
#endif
  Py_DECREF(d);
  return has;
}

/* the type's attribute `name` is `want` (no instance attribute hides a
   function: checked by own_attr where it could) */
static int
type_has(PyObject *obj, PyObject *name, PyObject *want)
{ return _PyType_Lookup(Py_TYPE(obj), name) == want;
}

/* math.isfinite(x) (1 / 0; -1 with its error) */
static int
is_finite(PyObject *x)
{ if ( PyFloat_CheckExact(x) )
    return isfinite(PyFloat_AS_DOUBLE(x)) != 0;
  PyObject *v = PyObject_CallOneArg(G.isfinite, x);
  if ( v == NULL )
    return -1;
  int b = v == Py_True;
  Py_DECREF(v);
  return b;
}

/* a plain LineLog with its compiled buffer (engine.fused's csv_refs asks the
   same): its buffer and raw write as new references, 1; 0 if not (-1 error) */
static int
plain_log(PyObject *g, own_site *sites, PyObject **buf, PyObject **raw)
{ if ( (PyObject *)Py_TYPE(g) != G.linelog_type || own_attr(&sites[0], g, s_write) || own_attr(&sites[1], g, s_flush) )
    return PyErr_Occurred() ? -1 : 0;
  if ( (*buf = GA(log__lines, g, s__lines)) == NULL )
    return -1;
  if ( (PyTypeObject *)Py_TYPE(*buf) != G.csv->buffer_type )
  { XDEC(*buf);
    return 0;
  }
  if ( (*raw = GA(log__raw_write, g, s__raw_write)) == NULL )
  { XDEC(*buf);
    return -1;
  }
  return 1;
}

/* the dict {keys[i]: vals[i]} in that order (a new reference): a copy of
   tmpl (phx_dict_template of those keys, or NULL) filled in, or made by
   insertion (common/_dictlayout.h) */
static PyObject *
dict_of(PyObject *tmpl, PyObject *const *keys, PyObject *const *vals, int n)
{ PyObject *d;
  int rc = tmpl ? phx_dict_like(tmpl, vals, n, &d) : 0;

  if ( rc != 0 )
    return d;
  if ( (d = _PyDict_NewPresized(n)) == NULL )
    return NULL;
  for(int i = 0; i < n; i++)
    if ( PyDict_SetItem(d, keys[i], vals[i]) < 0 )
    { Py_DECREF(d);
      return NULL;
    }
  return d;
}

/* ss._ring_wait(seq, deadline, _started=True): the Python wait, for whatever is not usual
   (it raises, or returns what came back) */
static PyObject *
python_wait(PyObject *ss, PyObject *seq, PyObject *deadline)
{ PyObject *a[4] = { ss, seq, deadline, Py_True };
  return PyObject_VectorcallMethod(s__ring_wait, a, 3, kw_started);
}

/* SimService._ring_wait(seq) while nothing unusual comes: what came back
   (a new reference), or NULL with the error the Python wait raised */
static PyObject *
ring_wait(PyObject *ss, PyObject *svc, PyObject *seq, PyObject *receive)
{ PyObject *sock = NULL, *pollin = NULL, *timeout = NULL, *deadline = NULL, *got = NULL;
  double dl = 0.0;

  if ( SA(ss__ring_seq, ss, s__ring_seq, seq) < 0 )
    return NULL;
  if ( (sock = GA(svc_sock, svc, s_sock)) == NULL || (pollin = GA(svc__pollin, svc, s__pollin)) == NULL
       || (timeout = GA(ss_peer_timeout_s, ss, s_peer_timeout_s)) == NULL )
    goto out;
  if ( timeout == Py_None )
    deadline = Py_NewRef(Py_None);
  else					/* time.monotonic() + timeout, as the Python adds them */
  { double m = phx_clock_s(G.monotonic, G.monotonic_kind);
    PyObject *now = m == -1.0 && PyErr_Occurred() ? NULL : PyFloat_FromDouble(m);
    if ( now == NULL )
      goto out;
    deadline = PyNumber_Add(now, timeout);
    Py_DECREF(now);
    if ( deadline == NULL || ((dl = PyFloat_AsDouble(deadline)) == -1.0 && PyErr_Occurred()) )
      goto out;
  }
  for(;;)
  { PyObject *ready, *frames, *res;
    long wait_ms;
    int b;
    if ( (got = GA(ss__ring_got, ss, s__ring_got)) == NULL )
      goto out;
    if ( got != Py_None )
    { if ( SA(ss__ring_got, ss, s__ring_got, Py_None) < 0 )
	XDEC(got);
      goto out;
    }
    XDEC(got);
    /* a refusal, a shutdown or the timeout: the Python wait raises it */
    if ( (b = GA_IS(ss__ring_error, ss, s__ring_error, Py_None)) <= 0 || (b = GA_TRUE(svc_stopping, svc, s_stopping)) != 0 )
    { if ( b >= 0 )
	got = python_wait(ss, seq, deadline);
      goto out;
    }
    wait_ms = G.slice_ms;
    if ( deadline != Py_None )
    { double now = phx_clock_s(G.monotonic, G.monotonic_kind), left;
      if ( now == -1.0 && PyErr_Occurred() )
	goto out;
      left = dl - now;
      if ( left <= 0 )
      { got = python_wait(ss, seq, deadline);
	goto out;
      }
      if ( left * 1000 < (double)wait_ms )	/* min(wait_ms, int(left * 1000) + 1) */
      { long w = (long)(left * 1000) + 1;
	if ( w < wait_ms )
	  wait_ms = w;
      }
    }
    { PyObject *ms = PyLong_FromLong(wait_ms), *a[2] = { pollin, ms };
      ready = ms ? PyObject_Vectorcall(G.zmq_poll, a, 2, NULL) : NULL;
      Py_XDECREF(ms);
    }
    if ( ready == NULL )
      goto out;
    b = PyObject_IsTrue(ready);
    Py_DECREF(ready);
    if ( b > 0 && (b = GA_TRUE(sock_closed, sock, s_closed)) == 0 )
    { /* one message a turn (as Service.run): the ring's, taken by the
	 compiled receive, or anything else by Service.handle_frames */
      int taken = 0;
      if ( G.recv_c != Py_None )
      { PyObject *und = GA(sock_underlying, sock, s_underlying);
	frames = und ? PyObject_CallOneArg(G.recv_c, und) : NULL;
	Py_XDECREF(und);
      } else
	frames = PyObject_CallOneArg(G.recv, sock);
      if ( frames == NULL )
	goto out;
      if ( (b = GA_TRUE(svc_oneway_shortcut, svc, s_oneway_shortcut)) > 0
	   && (b = GA_TRUE(svc_oneway_compiled, svc, s_oneway_compiled)) > 0 )
      { PyObject *a[2] = { svc, frames };
	if ( (res = PyObject_Vectorcall(receive, a, 2, NULL)) == NULL )
	  b = -1;
	else
	{ taken = res != Py_NotImplemented;
	  Py_DECREF(res);
	}
      }
      if ( b >= 0 && !taken )
      { if ( (res = PyObject_CallMethodOneArg(svc, s_handle_frames, frames)) == NULL )
	  b = -1;
	Py_XDECREF(res);
      }
      Py_DECREF(frames);
    }
    if ( b < 0 )
      goto out;
  }

out:
  Py_XDECREF(sock);
  Py_XDECREF(pollin);
  Py_XDECREF(timeout);
  Py_XDECREF(deadline);
  return got;
}

/* the usual tick's checks, none of which changes anything: 1 the tick is
   this call's (the objects held in *o, new references), 0 decline */
enum { O_WORLD, O_PINGS, O_SVC, O_RING, O_TBUF, O_TRAW, O_SBUF, O_SRAW, O_T, O_RECV, O_SEND, O_N };

static int
usual(PyObject *ss, PyObject **o)
{ int b;

  if ( (PyObject *)Py_TYPE(ss) != G.sim_type || !type_has(ss, s__ring_wait, G.ring_wait) )
    return 0;
  if ( (b = GA_TRUE(ss_relay, ss, s_relay)) <= 0 || (b = GA_IS(ss_fused, ss, s_fused, Py_None)) <= 0
       || (b = GA_IS(ss_view, ss, s_view, Py_None)) <= 0 )
    return b;
  if ( (o[O_RING] = GA(ss_ring, ss, s_ring)) == NULL )
    return -1;
  if ( (PyObject *)Py_TYPE(o[O_RING]) != G.sender_type || !type_has(o[O_RING], s_send, G.sender_send)
       || own_attr(&own_sites[4], o[O_RING], s_send) )
    return PyErr_Occurred() ? -1 : 0;
  if ( (o[O_SVC] = GA(ss_svc, ss, s_svc)) == NULL )
    return -1;
  if ( (PyObject *)Py_TYPE(o[O_SVC]) != G.service_type || !type_has(o[O_SVC], s_handle_frames, G.handle_frames)
       || own_attr(&own_sites[5], o[O_SVC], s_handle_frames) )
    return PyErr_Occurred() ? -1 : 0;
  if ( (b = GA_TRUE(svc_oneway_shortcut, o[O_SVC], s_oneway_shortcut)) <= 0
       || (b = GA_TRUE(svc_oneway_compiled, o[O_SVC], s_oneway_compiled)) <= 0 )
    return b;
  /* bridge.oneway's compiled receive (None: the Python paths) and send */
  if ( (o[O_RECV] = module_attr(&mod_sites[0], G.oneway, s_receive)) == NULL
       || (o[O_SEND] = module_attr(&mod_sites[1], G.oneway, s_send)) == NULL )
    return -1;
  if ( o[O_RECV] == Py_None )
    return 0;
  { PyObject *tel = GA(ss_telemetry, ss, s_telemetry), *son;
    if ( tel == NULL )
      return -1;
    b = plain_log(tel, &own_sites[0], &o[O_TBUF], &o[O_TRAW]);
    Py_DECREF(tel);
    if ( b <= 0 )
      return b;
    if ( (son = GA(ss_sonar_log, ss, s_sonar_log)) == NULL )
      return -1;
    b = plain_log(son, &own_sites[2], &o[O_SBUF], &o[O_SRAW]);
    Py_DECREF(son);
    if ( b <= 0 )
      return b;
  }
  /* the pings: an exact list of 4-tuples, each heading a finite float (a
     ping without one is dropped by the Python lines) */
  if ( (o[O_PINGS] = GA(ss_pings, ss, s_pings)) == NULL )
    return -1;
  if ( !PyList_CheckExact(o[O_PINGS]) )
    return 0;
  for(Py_ssize_t i = 0; i < PyList_GET_SIZE(o[O_PINGS]); i++)
  { PyObject *p = PyList_GET_ITEM(o[O_PINGS], i), *h;
    if ( !PyTuple_CheckExact(p) || PyTuple_GET_SIZE(p) != 4 || !PyFloat_CheckExact(h = PyTuple_GET_ITEM(p, 3))
	 || !isfinite(PyFloat_AS_DOUBLE(h)) )
      return 0;
  }
  if ( (o[O_WORLD] = GA(ss_world, ss, s_world)) == NULL || (o[O_T] = world_t_s(o[O_WORLD])) == NULL )
    return -1;
  return 1;
}

/* pings by column: four new lists (a new tuple of them).  The list was
   checked before the world's sensors were asked for, which may run any code:
   an item that is no longer a 4-tuple raises ValueError, as the Python
   lines' unpacking of its columns does */
static PyObject *
columns(PyObject *pings)
{ Py_ssize_t n = PyList_GET_SIZE(pings);
  for(Py_ssize_t i = 0; i < n; i++)
  { PyObject *p = PyList_GET_ITEM(pings, i);
    if ( !PyTuple_CheckExact(p) || PyTuple_GET_SIZE(p) != 4 )
    { PyErr_SetString(PyExc_ValueError, "sim._ringtick: a ping is no longer a 4-tuple");
      return NULL;
    }
  }
  PyObject *cols = PyTuple_New(4);
  if ( cols == NULL )
    return NULL;
  for(int j = 0; j < 4; j++)
  { PyObject *c = PyList_New(n);
    if ( c == NULL )
    { Py_DECREF(cols);
      return NULL;
    }
    for(Py_ssize_t i = 0; i < n; i++)
      PyList_SET_ITEM(c, i, Py_NewRef(PyTuple_GET_ITEM(PyList_GET_ITEM(pings, i), j)));
    PyTuple_SET_ITEM(cols, j, c);
  }
  return cols;
}

static PyObject *
step(PyObject *self, PyObject *ss)
{ PyObject *o[O_N] = { NULL }, *sens = NULL, *psi = NULL, *r = NULL, *depth = NULL, *tick = NULL, *cols = NULL;
  PyObject *sensors = NULL, *sonar = NULL, *passed = NULL, *handed = NULL, *seq = NULL, *got = NULL;
  PyObject *head = NULL, *act = NULL, *truth = NULL, *pings = NULL, *tmp = NULL, *result = NULL;
  double c0, c1, c3, c4;
  int b;

  (void)self;
  if ( !G.ready )
  { PyErr_SetString(PyExc_RuntimeError, "sim._ringtick: init() was not called");
    return NULL;
  }
  if ( (b = usual(ss, o)) <= 0 )
  { if ( b == 0 )
      result = Py_NewRef(Py_False);		/* nothing changed: the Python lines */
    goto out;
  }
  PyObject *w = o[O_WORLD], *t = o[O_T], *svc = o[O_SVC], *ring = o[O_RING];

  /* -- the sensors and the sonar, one way to the execution level */
  if ( (c0 = phx_clock_s(G.clock, G.clock_kind)) == -1.0 && PyErr_Occurred() )
    goto out;
  if ( (sens = sim_world_call(&G.wc, &at[S_w__core], WC_SENSORS, w, NULL, 0)) == NULL )
    goto out;
  if ( (psi = item(sens, s_psi)) == NULL || (r = item(sens, s_r)) == NULL )
    goto out;
  /* a driver cannot put a non-finite reading on the wire: it flags it */
  if ( (b = is_finite(psi)) > 0 )
    b = is_finite(r);
  if ( b < 0 )
    goto out;
  if ( !b )
  { Py_SETREF(psi, PyFloat_FromDouble(0.0));
    if ( psi == NULL )
      goto out;
    Py_SETREF(r, Py_NewRef(psi));
  }
  if ( (tick = GA(ss_tick, ss, s_tick)) == NULL || (cols = columns(o[O_PINGS])) == NULL
       || (depth = item(sens, s_depth)) == NULL )
    goto out;
  { PyObject *v[7] = { s_sensors, tick, t, psi, r, depth, b ? Py_True : Py_False };
    if ( (sensors = dict_of(G.sensors_tmpl, sensors_keys, v, 7)) == NULL )
      goto out;
  }
  { PyObject *v[7] = { s_sonar, tick, t, PyTuple_GET_ITEM(cols, 0), PyTuple_GET_ITEM(cols, 1),
		       PyTuple_GET_ITEM(cols, 2), PyTuple_GET_ITEM(cols, 3) };
    if ( (sonar = dict_of(G.sonar_tmpl, sonar_keys, v, 7)) == NULL || (passed = PyTuple_Pack(1, sonar)) == NULL )
      goto out;
  }
  if ( (handed = GA(ss__handed, ss, s__handed)) == NULL )
    goto out;
  { /* Sender.send(sensors, attach=handed, passed=(sonar,)): the next seq, then
       one compiled call, or the Python encode and send when it declines */
    PyObject *it = GA(ring__seq, ring, s__seq);
    seq = it ? PyIter_Next(it) : NULL;
    Py_XDECREF(it);
    if ( seq == NULL )
    { if ( !PyErr_Occurred() )
	PyErr_SetNone(PyExc_StopIteration);
      goto out;
    }
    if ( o[O_SEND] != Py_None )
    { PyObject *a[5] = { ring, sensors, seq, handed, passed };
      if ( (tmp = PyObject_Vectorcall(o[O_SEND], a, 5, NULL)) == NULL )
	goto out;
    }
    if ( o[O_SEND] == Py_None || tmp == Py_NotImplemented )
    { PyObject *a[3] = { ring, sensors, seq }, *data;
      XDEC(tmp);
      if ( (data = PyObject_VectorcallMethod(s__encode, a, 3, NULL)) == NULL )
	goto out;
      PyObject *b4[5] = { ring, data, seq, handed, passed };
      tmp = PyObject_VectorcallMethod(s_send_bytes_python, b4, 5, NULL);
      Py_DECREF(data);
      if ( tmp == NULL )
	goto out;
    }
    XDEC(tmp);
  }
  if ( (c1 = phx_clock_s(G.clock, G.clock_kind)) == -1.0 && PyErr_Occurred() )
    goto out;

  /* -- the head command back, with the actuators and the next nav */
  if ( (got = ring_wait(ss, svc, seq, o[O_RECV])) == NULL )
    goto out;
  if ( !PyTuple_CheckExact(got) || PyTuple_GET_SIZE(got) != 3 )
  { PyErr_SetString(PyExc_ValueError, "sim._ringtick: the ring's wait did not give (head, actuators, nav)");
    goto out;
  }
  head = Py_NewRef(PyTuple_GET_ITEM(got, 0));
  act = Py_NewRef(PyTuple_GET_ITEM(got, 1));
  if ( SA(ss__handed, ss, s__handed, PyTuple_GET_ITEM(got, 2)) < 0 )
    goto out;
  if ( (c3 = phx_clock_s(G.clock, G.clock_kind)) == -1.0 && PyErr_Occurred() )
    goto out;
  if ( (b = GA_IS(ss_wall_first, ss, s_wall_first, Py_None)) < 0 )
    goto out;
  if ( b && ((tmp = PyFloat_FromDouble(c3)) == NULL || SA(ss_wall_first, ss, s_wall_first, tmp) < 0) )
    goto out;
  XDEC(tmp);

  /* -- the world's rest of the tick */
  { PyObject *hk[5] = { s_mode, s_center, s_width, s_step, s_set_head };
    if ( tail_set_head(w, head, hk, &G.wc, &at[S_w__core]) < 0 )
      goto out;
  }
  if ( (truth = sim_world_call(&G.wc, &at[S_w__core], WC_TRUTH, w, NULL, 0)) == NULL )
    goto out;
  { /* the telemetry row (t, phase, the truth's cells, the report's) into the log's pending lines */
    PyObject *ph = item(act, s_phase);
    if ( ph == NULL )
      goto out;
    b = tail_telemetry(G.csv, o[O_TBUF], o[O_TRAW], t, ph, truth, G.truth_cols, act, G.report_cols);
    Py_DECREF(ph);
    if ( b < 0 )
      goto out;
  }
  { PyObject *vk[5] = { s_v_ls, s_v_rs, s_v_blr, s_v_slr, s_v_vert }, *volts = tail_volts(act, vk);
    if ( volts == NULL )
      goto out;
    pings = sim_world_call(&G.wc, &at[S_w__core], WC_STEP, w, &volts, 1);
    Py_DECREF(volts);
    if ( pings == NULL || SA(ss_pings, ss, s_pings, pings) < 0 )
      goto out;
  }
  if ( (b = PyObject_IsTrue(pings)) > 0 )
  { /* the tick's sonar lines in one write: made from the pings where they are,
       or by the Python lines for pings of another shape */
    if ( (b = G.csv->buffer_pings(o[O_SBUF], pings)) == -2 )
    { PyObject *a[2] = { ss, pings };
      tmp = PyObject_Vectorcall(G.sonar_lines, a, 2, NULL);
      b = tmp == NULL ? -1 : 0;
      XDEC(tmp);
    } else if ( b > 0 )
      b = G.csv->buffer_write_to(o[O_SBUF], o[O_SRAW]);
  }
  if ( b < 0 )
    goto out;
  if ( (b = GA_TRUE(w_contact_log, w, s_contact_log)) < 0 )
    goto out;
  if ( b && (tmp = PyObject_CallMethodNoArgs(ss, s_report_contacts)) == NULL )
    goto out;
  XDEC(tmp);
  if ( (c4 = phx_clock_s(G.clock, G.clock_kind)) == -1.0 && PyErr_Occurred() )
    goto out;
  if ( (tmp = PyFloat_FromDouble(c4)) == NULL || SA(ss_wall_last, ss, s_wall_last, tmp) < 0 )
    goto out;
  XDEC(tmp);
  { PyObject *cost = GA(ss_cost_s, ss, s_cost_s);
    if ( cost == NULL )
      goto out;
    b = tail_add_cost(cost, s_ring, c3 - c1) < 0 || tail_add_cost(cost, s_world, c4 - c3 + c1 - c0) < 0 ? -1 : 0;
    Py_DECREF(cost);
    if ( b < 0 )
      goto out;
  }
  XDEC(tick);
  if ( (tick = GA(ss_tick, ss, s_tick)) == NULL || (tmp = PyNumber_Add(tick, one_int)) == NULL
       || SA(ss_tick, ss, s_tick, tmp) < 0 )
    goto out;
  XDEC(tmp);
  { /* SimService.check_end, called when it has something to do */
    int end;
    if ( (tmp = item(head, s_end)) == NULL || (end = PyObject_IsTrue(tmp)) < 0 )
      goto out;
    XDEC(tmp);
    if ( !end )
    { PyObject *cap = GA(ss_max_sim_time_s, ss, s_max_sim_time_s), *now = NULL;
      if ( cap == NULL )
	goto out;
      if ( cap != Py_None )
	end = (now = world_t_s(w)) == NULL ? -1 : PyObject_RichCompareBool(now, cap, Py_GE);
      Py_XDECREF(now);
      Py_DECREF(cap);
      if ( end < 0 )
	goto out;
    }
    if ( end && (tmp = PyObject_CallMethodOneArg(ss, s_check_end, head)) == NULL )
      goto out;
    XDEC(tmp);
  }
  result = Py_NewRef(Py_True);

out:
  for(int i = 0; i < O_N; i++)
    Py_XDECREF(o[i]);
  Py_XDECREF(sens); Py_XDECREF(psi); Py_XDECREF(r); Py_XDECREF(depth); Py_XDECREF(tick); Py_XDECREF(cols);
  Py_XDECREF(sensors); Py_XDECREF(sonar); Py_XDECREF(passed); Py_XDECREF(handed); Py_XDECREF(seq);
  Py_XDECREF(got); Py_XDECREF(head); Py_XDECREF(act); Py_XDECREF(truth); Py_XDECREF(pings); Py_XDECREF(tmp);
  return result;
}

/* -- init ------------------------------------------------------------------ */

static PyObject *
init(PyObject *self, PyObject *args, PyObject *kw)
{ static char *kwlist[] = { "sim_type", "ring_wait", "sender_type", "sender_send", "service_type",
			    "handle_frames", "linelog_type", "clock", "monotonic", "isfinite", "zmq_poll",
			    "recv", "recv_c", "oneway", "truth_cols", "report_cols", "sonar_lines",
			    "slice_ms", "csv_api", "t_s_prop", "world_calls", NULL };
  PyObject *v[17], *cap, *t_s_prop = Py_None, *world_calls = Py_None;
  long ms;

  (void)self;
  if ( !PyArg_ParseTupleAndKeywords(args, kw, "OOOOOOOOOOOOOOO!O!OlO|OO:init", kwlist, &v[0], &v[1], &v[2], &v[3],
				    &v[4], &v[5], &v[6], &v[7], &v[8], &v[9], &v[10], &v[11], &v[12], &v[13],
				    &PyTuple_Type, &v[14], &PyTuple_Type, &v[15], &v[16], &ms, &cap, &t_s_prop, &world_calls) )
    return NULL;
  const csvrow_api *csv = PyCapsule_GetPointer(cap, CSVROW_API_NAME);
  if ( csv == NULL )
    return NULL;
  if ( ms < 0 )
  { PyErr_SetString(PyExc_ValueError, "sim._ringtick: init() slice_ms must not be negative");
    return NULL;
  }
  int ck = phx_clock_kind(v[7]), mk = ck < 0 ? -1 : phx_clock_kind(v[8]);
  if ( mk < 0 || sim_world_calls_set(&G.wc, world_calls) < 0 )
    return NULL;
  PyObject **dst[17] = { &G.sim_type, &G.ring_wait, &G.sender_type, &G.sender_send, &G.service_type,
			 &G.handle_frames, &G.linelog_type, &G.clock, &G.monotonic, &G.isfinite, &G.zmq_poll,
			 &G.recv, &G.recv_c, &G.oneway, &G.truth_cols, &G.report_cols, &G.sonar_lines };
  /* a module executed again (the fork server preloads sim.service, then its
     child runs it as __main__) binds its own objects: the last one wins */
  for(int i = 0; i < 17; i++)
    Py_XSETREF(*dst[i], Py_NewRef(v[i]));
  Py_XSETREF(G.t_s_prop, Py_NewRef(t_s_prop));
  G.csv = csv;
  G.clock_kind = ck;
  G.monotonic_kind = mk;
  G.slice_ms = ms;
  G.ready = 1;
  Py_RETURN_NONE;
}

/* attr_cache(on=None): whether the tick's attribute sites are used
   (common/_attrcache.h); sets it when on is given; returns the setting
   before.  False: every read and write is PyObject_GetAttr / SetAttr. */
static PyObject *
attr_cache(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{ (void)self;
  return phx_attr_cache_switch(args, nargs);
}

static PyMethodDef methods[] = {
  {"attr_cache", (PyCFunction)(void (*)(void))attr_cache, METH_FASTCALL,
   "attr_cache(on=None) -> bool: the tick's attribute reads and writes use their sites (common/_attrcache.h); "
   "sets it when on is given; returns the setting before"},
  {"init", (PyCFunction)(void (*)(void))init, METH_VARARGS | METH_KEYWORDS,
   "init(sim_type=, ring_wait=, sender_type=, sender_send=, service_type=, handle_frames=, linelog_type=, "
   "clock=, monotonic=, isfinite=, zmq_poll=, recv=, recv_c=, oneway=, truth_cols=, report_cols=, "
   "sonar_lines=, slice_ms=, csv_api=[, t_s_prop=, world_calls=]): the objects step uses (called again: the new ones)"},
  {"step", step, METH_O,
   "step(sim_service) -> True (the ring's usual tick done), or False (nothing changed: the Python lines)"},
  {NULL, NULL, 0, NULL}
};

static struct PyModuleDef module = {
  PyModuleDef_HEAD_INIT, "_ringtick", "The world's usual tick on the services' lockstep ring in one call.", -1,
  methods, NULL, NULL, NULL, NULL
};

PyMODINIT_FUNC
PyInit__ringtick(void)
{
#define INTERN(n) if ( !s_##n && !(s_##n = PyUnicode_InternFromString(#n)) ) return NULL;
  NAMES(INTERN)
#undef INTERN
  if ( !kw_started && !(kw_started = Py_BuildValue("(s)", "_started")) )
    return NULL;
  if ( !one_int && !(one_int = PyLong_FromLong(1)) )
    return NULL;
  { PyObject *sk[7] = { s_type, s_tick, s_t, s_psi, s_r, s_depth, s_gyro_valid };
    PyObject *ok[7] = { s_type, s_tick, s_t, s_ping_t, s_ping_bearing, s_ping_range, s_ping_psi };
    memcpy(sensors_keys, sk, sizeof sk);
    memcpy(sonar_keys, ok, sizeof ok);
  }
  if ( PHX_DICTLAYOUT && !G.sensors_tmpl
       && (!(G.sensors_tmpl = phx_dict_template(sensors_keys, 7)) || !(G.sonar_tmpl = phx_dict_template(sonar_keys, 7))) )
    return NULL;
  return PyModule_Create(&module);
}
