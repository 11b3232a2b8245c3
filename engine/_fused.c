/*  engine/_fused.c: the in-process engine's usual lockstep tick in one call.

    What one call of `Tick()` does is what these Python lines do for one tick
    of the in-process engine (engine.inproc), in the same order and with the
    same calls of the levels:

      - sim.service.SimService.step (its relay branch: sensors with the
        handed nav and the estimate query, then sonar with the estimate);
      - bridge.inproc.LocalClient.send_request / wait_reply,
        bridge.service.Service.dispatch and Service.reply (the two requests,
        their replies and the attached messages);
      - the execution service's `sensors` handler (execution/service.py
        serve_level: on_sensors, with take_attached_nav);
      - the tactical service's `on_sonar` (tactical/service.py).

    The levels' own calls stay calls of their methods (World.sensors, truth,
    set_head, step; ExecutionLevel.on_nav, on_sensors, estimate;
    TacticalNavigator.on_sonar, on_estimate), looked up on the object at each
    call, so engine.bench.levels_timed still times them (World's own
    functions' compiled branch is made without their frames:
    sim/_worldcall.h).  Everything that is
    not the usual tick is left to the Python code:

      - before anything has changed, `Tick()` returns False and
        SimService.step runs its Python lines: no relay, a view, a queued
        request, a held reply or a held nav, a nav attached that the
        execution level would refuse, a ping without a finite heading, a
        depth that is not a finite float, a value of an unusual type, a
        handler re-registered;
      - once something has changed, the rare parts are the Python code's own
        functions, called: a fix's nav (TacticalService's execution client),
        events (TacticalService._deliver), a held tick (the group's
        wait_reply), the loss and plan records, a reply that the compiled
        schema check does not accept as it is (Service.reply, which
        normalises it or answers an internal error), a handler's failure
        (Service.dispatch's own refusal, engine.fused.dispatch_failed), the
        contacts (SimService.report_contacts) and the end of the run
        (SimService.check_end).

    Checks of the messages that cross.  The Python path checks each request
    where it is sent and each reply and attached message where it is made.
    The replies and the attached messages (actuators, estimate,
    head_command, nav) are made by the levels: each goes through the
    schema's compiled check (bridge._schemacheck.accept_spec) here too.  The
    two requests are made here, from values whose types are checked as
    they are read: sensors' tick is the world service's int, t an exact
    finite float, psi and r exact finite floats (or 0.0 with gyro_valid
    False, as the Python sets them), depth an exact finite float, gyro_valid
    a bool; sonar's four lists are made here of the pings' exact finite
    floats, at most the schema's max_list of them.  So the compiled check of
    either request could only say True; anything else has made the call
    return False before anything changed.

    Copies.  On the wire, and in the Python in-process bridge, every message
    that crosses is a copy, so that no level holds a reference into
    another's data.  Here the dicts the levels return are fresh (their
    methods make a new dict each call and keep none: actuators is
    on_sensors' copy of its reply, estimate a new dict, the head command a
    new dict) and nobody else holds them, so each is passed on as it is,
    with its `type` and `seq` set as the Python reply's copy has them; the
    nav handed back with the head command is copied (the tactical level
    made it), once, as the receiver's own.

    Bits: no arithmetic on the levels' numbers is done here, only the cost
    clock's differences (SimService.cost_s), as the Python does them.
    PHOENIX_ENGINE_COMPILED=0 runs the Python path (engine/fused.py). */

#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <structmember.h>
#include <math.h>
#include <stddef.h>

#include "../sim/_csvrow_api.h"
#include "../sim/_steptail.h"	/* item, set_item and the world's rest of the tick */
#include "_inproc_capi.h"	/* and _attrcache.h */
#include "../sim/_worldtime.h"
#include "../common/_dictwalk.h"
#include "../bridge/_schemacheck_api.h"
#include "../tactical/_navkey.h"	/* phx_nav_key_ne, phx_tuple_of */

/* -- references held by a Tick ----------------------------------------- */

/* The objects a tick works on, read once from the dict given to Tick()
   (engine/fused.py builds it); the names are the dict's keys. */
#define REFS(X) \
  X(ss) X(world) X(sim_svc) X(tact_client) X(exec_client) X(group) X(queue) \
  X(exec_svc) X(exec_handlers) X(exec_handler) X(level) X(phase) X(last_t) \
  X(waiting) X(release_navs) \
  X(ts) X(tact_svc) X(tact_handlers) X(tact_handler) X(nav) X(nav_key) X(t_eps) \
  X(accept) X(spec_act) X(spec_est) X(spec_head) X(spec_nav) \
  X(telemetry) X(sonar_log) X(csv_mapped) X(csv_lines) X(truth_cols) X(report_cols) \
  X(csv_api) X(tel_raw) X(sonar_raw) X(tel_buf) X(sonar_buf) \
  X(clock) X(received) X(local_call) X(pending) X(dispatch_failed) \
  X(max_list) X(max_attached) \
  X(monotonic) X(step_fn) X(svc_poll_fn) X(group_poll_fn) X(t_s_prop) \
  X(received_init) X(received_code) X(received_new) X(received_slot) X(world_calls)

enum { REFS(PHX_REF_ENUM) N_REFS };

/* The attribute reads and writes of the usual tick and of the loop's turn,
   each a site of common/_attrcache.h (obj.name as the interpreter's
   specialised bytecode reads it); the names are the object's and the
   attribute's. */
#define SITES(X) \
  X(ss_relay) X(ss_view) X(ss_tactical) X(ss_execution) X(ss__handed) X(ss_pings) X(ss_tick) \
  X(ss_wall_first) X(ss_wall_last) X(ss_cost_s) X(ss_max_sim_time_s) X(ss_running) X(ss_mode) \
  X(ss_fused) X(w__core) X(w__t_now) X(w_contact_log) X(exec_seq) X(tact_seq) X(exec_handled) \
  X(tact_handled) X(ts_held_tick) X(ts_awaiting_ack) X(ts_execution) X(ts_phase) \
  X(ts__ticks_since_nav) X(ts__last_nav_key) X(ts__last_est) X(ts_nav_period_ticks) \
  X(ts_events) X(ts_pending_directive) X(ts_mode) X(ts_end) X(nav_losses) X(nav_plans) \
  X(svc_stopping) X(svc_group) X(group__next_zero_poll)
#define SITE_ENUM(n) S_##n,
enum { SITES(SITE_ENUM) N_SITES };
#undef SITE_ENUM

#define MAX_NAV_KEY 16			/* fields of the nav key read without its tuple (nav_key_values) */

/* The dict look-ups of the usual tick, each read at a hint of its own
   (common/_dictwalk.h phx_dict_get_hinted: the entry where its key was
   last time); named by the dict and the key.  H_nav_key is the first of
   MAX_NAV_KEY, the nav key's fields in order; H_head the first of four
   (tail_set_head_at's), H_volts of five, H_cost of three. */
#define HINTS(X) \
  X(exec_handlers) X(tact_handlers) X(handed_type) X(handed_t) X(handed_phase) X(sens_psi) \
  X(sens_r) X(sens_depth) X(phase_name) X(nav_fix) X(act_phase) X(reply_end)
#define HINT_ENUM(n) H_##n,
enum { HINTS(HINT_ENUM) H_nav_key, H_head = H_nav_key + MAX_NAV_KEY, H_volts = H_head + 4, H_cost = H_volts + 5,
       N_HINTS = H_cost + 3 };
#undef HINT_ENUM
static const char *ref_names[N_REFS] = { REFS(PHX_REF_NAME) };


typedef struct
{ PyObject_HEAD
  PyObject *r[N_REFS];
  Py_ssize_t max_list, max_attached;
  double t_eps;
  const csvrow_api *csv;		/* sim/_csvrow.cc's C API, or NULL (see Tick_init) */
  unsigned long long fused_ticks;	/* ticks this object did (saturates) */
  unsigned long long python_ticks;	/* ticks it left to the Python (saturates) */
  int ready;				/* Tick_init has filled every reference */
  int clock_native;			/* how the clock is read (phx_clock_kind, common/_capi.h) */
  int monotonic_native;			/* how the group's clock is read (phx_clock_kind) */
  PyObject *nav_fields;			/* the nav key itemgetter's fields (a tuple of str), or NULL */
  PyObject *loop;			/* Tick.loop: what the world's loop calls in place of step (None, or run) */
  unsigned int received_tag;		/* Received's version tag when found plain, or 0 (see received_new) */
  phx_attr_site at[N_SITES];		/* the attribute sites (SITES) */
  Py_ssize_t hint[N_HINTS];		/* the look-ups' hints (HINTS) */
  phx_member_site core_t_now;		/* world._core.t_now (phx_member_get) */
  int (*accept_c)(PyObject *, PyObject *);	/* r[R_accept] as C (Tick_init), or NULL */
  sim_world_calls wc;			/* World's calls (sim/_worldcall.h; r[R_world_calls]) */
} Tick;

/* w.<which>(*args) of World's four calls (sim/_worldcall.h) */
#define WCALL(which, w, args, n) sim_world_call(&self->wc, &self->at[S_w__core], (which), (w), (args), (n))

/* accept(msg, spec) (r[R_accept], the compiled schema check): through its
   C API when it is bridge._schemacheck.accept_spec, else called (1, 0, -1) */
static inline int
accepted(Tick *self, PyObject *msg, PyObject *spec)
{ return self->accept_c != NULL ? self->accept_c(msg, spec) : phx_accepted(self->r[R_accept], msg, spec);
}

/* d[key] through the hint H_<h> (an exact dict, a str key; borrowed) */
#define HGET(h, d, key) phx_dict_get_hinted((d), (key), &self->hint[H_##h])
#define HITEM(h, d, key) item_at((d), (key), &self->hint[H_##h])

/* obj.name, obj.name = v, its truth, `obj.name is want` through the site S_<site> */
#define GA(site, obj, name) phx_ga(&self->at[S_##site], (obj), (name))
#define SA(site, obj, name, v) phx_sa(&self->at[S_##site], (obj), (name), (v))
#define GA_TRUE(site, obj, name) phx_ga_true(&self->at[S_##site], (obj), (name))
#define GA_IS(site, obj, name, want) phx_ga_is(&self->at[S_##site], (obj), (name), (want))

/* -- interned names ---------------------------------------------------- */

#define STRS(X) \
  X(relay) X(view) X(tick) X(pings) X(_handed) X(wall_first) X(wall_last) X(cost_s) \
  X(max_sim_time_s) X(t_s) X(contact_log) X(sensors) X(truth) X(set_head) X(step) \
  X(psi) X(r) X(depth) X(type) X(seq) X(t) X(gyro_valid) X(ping_t) X(ping_bearing) \
  X(ping_range) X(ping_psi) X(_seq) X(held_tick) X(awaiting_ack) X(execution) X(mode) \
  X(end) X(phase) X(name) X(on_nav) X(on_sensors) X(estimate) X(actuators) X(on_sonar) \
  X(on_estimate) X(fix) X(_last_nav_key) X(_ticks_since_nav) X(_last_est) \
  X(nav_period_ticks) X(losses) X(plans) X(_write_losses) X(events) X(extend) \
  X(pending_directive) X(_deliver) X(handled) X(head_command) X(center) X(width) \
  X(write) X(v_ls) X(v_rs) X(v_blr) X(v_slr) X(v_vert) X(report_contacts) X(check_end) \
  X(nav) X(msg) X(lockstep) X(sonar) X(request) X(wait_reply) X(attached) X(timeout_s) \
  X(tactical) X(world) X(run_one) X(deliver) X(serve) X(reply) X(empty_) \
  X(stopping) X(running) X(realtime) X(_next_zero_poll) X(fused) X(group) X(poll) \
  X(_core) X(_t_now) X(t_now) X(__new__) X(__init__)

#define SDECL(n) static PyObject *s_##n;
STRS(SDECL)
#undef SDECL

static PyObject *tmpl_sensors, *tmpl_sonar;	/* the two requests' dict_from templates */
static PyObject *kw_reply;		/* ("reply",) */
static PyObject *kw_serve;		/* ("serve",) */
static PyObject *kw_attach;		/* ("attach",) */
static PyObject *zero_int, *one_int, *nan_float, *zero_float;

/* -- small helpers ------------------------------------------------------ */

#define XDEC(o) do { Py_XDECREF(o); (o) = NULL; } while (0)

static PyObject *
call0(PyObject *obj, PyObject *name)
{ PyObject *a[1] = { obj };
  return PyObject_VectorcallMethod(name, a, 1, NULL);
}

static PyObject *
call1(PyObject *obj, PyObject *name, PyObject *x)
{ PyObject *a[2] = { obj, x };
  return PyObject_VectorcallMethod(name, a, 2, NULL);
}

/* a dict's value that must be an exact finite float: new reference, or NULL
   without an error set when it is absent or not one */
static PyObject *
finite_item(PyObject *d, PyObject *key, Py_ssize_t *hint)
{ PyObject *v = phx_dict_get_hinted(d, key, hint);	/* borrowed */
  if ( v == NULL || !PyFloat_CheckExact(v) || !isfinite(PyFloat_AS_DOUBLE(v)) )
    return NULL;
  Py_INCREF(v);
  return v;
}

/* next(client._seq): the client's next sequence number (new reference);
   a _seq that is not an iterator raises next()'s TypeError (PyIter_Next
   calls tp_iternext unchecked) */
static PyObject *
next_seq(phx_attr_site *site, PyObject *client)
{ PyObject *it = phx_ga(site, client, s__seq);
  if ( it == NULL )
    return NULL;
  if ( !PyIter_Check(it) )
  { PyErr_Format(PyExc_TypeError, "'%.200s' object is not an iterator", Py_TYPE(it)->tp_name);
    Py_DECREF(it);
    return NULL;
  }
  PyObject *n = PyIter_Next(it);
  Py_DECREF(it);
  if ( n == NULL && !PyErr_Occurred() )
    PyErr_SetNone(PyExc_StopIteration);
  return n;
}

/* perf_counter(), the cost clock of SimService.step (-1.0 with an error).
   When the clock is time.perf_counter itself, its value is read as that
   function reads it (CPython's _PyTime_GetPerfCounter, then
   _PyTime_AsSecondsDouble: the same double), without the call and the float
   object; the values are used only as doubles (cost_s's differences, the
   wall_first / wall_last floats made of them). */
static double
clock_s(Tick *self)
{ return phx_clock_s(self->r[R_clock], self->clock_native);
}

/* time.monotonic(), the clock of bridge.inproc.Group.poll's zero-timeout
   rule (-1.0 with an error): read as that function reads it on CPython 3.11
   (_PyTime_GetMonotonicClock, then _PyTime_AsSecondsDouble: the same double)
   when the group's clock is time.monotonic itself; else called. */
static double
monotonic_s(Tick *self)
{ return phx_clock_s(self->r[R_monotonic], self->monotonic_native);
}

/* world.t_s (new reference): without the getter's frame while World.t_s is
   the property engine/fused.py found plain (r[R_t_s_prop]; sim/_worldtime.h) */
static PyObject *
world_t_s(Tick *self, PyObject *w)
{ PyObject *names[WT_NAMES] = { s_t_s, s__core, s__t_now, s_t_now };
  return sim_world_t_s(w, self->r[R_t_s_prop], &self->at[S_w__core], &self->at[S_w__t_now], &self->core_t_now, names);
}

/* bridge.inproc.Received(msg) (new reference).  When engine/fused.py found
   the class plain (r[R_received_slot] not None: its metaclass `type`,
   object's __new__, an __init__ whose instructions are `self.msg = msg`,
   the slot `msg`; Tick_init checked that the class has these and recorded
   its version tag, self->received_tag) and the class is unchanged since (the
   same valid version tag: CPython gives a type a new one whenever its dict
   or a base's changes, so an assignment of __init__, __new__ or msg is seen
   at once; and __init__'s code the same), the object is made as the
   class's call makes it, without __init__'s Python frame: allocated by the
   type, its slot set through the slot's own descriptor.  Else the class is
   called. */
static PyObject *
received_new(Tick *self, PyObject *msg)
{ PyObject **r = self->r;
  PyTypeObject *tp = (PyTypeObject *)r[R_received];
  PyObject *slot = r[R_received_slot];
  if ( self->received_tag != 0 && PyType_HasFeature(tp, Py_TPFLAGS_VALID_VERSION_TAG) &&
       tp->tp_version_tag == self->received_tag && Py_IS_TYPE(tp, &PyType_Type) &&
       PyFunction_GET_CODE(r[R_received_init]) == r[R_received_code] )
  { PyObject *rec = tp->tp_alloc(tp, 0);
    if ( rec == NULL )
      return NULL;
    if ( Py_TYPE(slot)->tp_descr_set(slot, rec, msg) < 0 )
    { Py_DECREF(rec);
      return NULL;
    }
    return rec;
  }
  return PyObject_CallOneArg((PyObject *)tp, msg);
}

/* client.wait_reply(call, serve=<the world's service>): the reply (new
   reference), or NULL with its BridgeRefused, BridgeTimeout, ... */
static PyObject *
wait_reply(Tick *self, PyObject *client, PyObject *call)
{ PyObject *a[3] = { client, call, self->r[R_sim_svc] };
  return PyObject_VectorcallMethod(s_wait_reply, a, 2, kw_serve);
}

static PyObject *
wait_of(void *owner, PyObject *client, PyObject *call)
{ return wait_reply((Tick *)owner, client, call);
}

/* what this tick's calls handed to the Python code are made with, and the
   world's wait for them */
static phx_inproc
inproc_of(Tick *self)
{ phx_inproc ip = { self->r[R_local_call], self->r[R_pending], self->r[R_dispatch_failed],
		    s_timeout_s, s_deliver, zero_float, wait_of, self, "engine._fused" };
  return ip;
}

/* A LocalCall and its Pending (phx_make_call), for the paths that hand the
   request to Python code (a held reply, a reply the compiled check
   declined, a handler's failure).  *call and *pending: new references;
   attached: the handler's list. */
static int
make_call(Tick *self, PyObject *client, PyObject *msg_type, PyObject *seq, PyObject *attached,
	  PyObject **call, PyObject **pending)
{ phx_inproc ip = inproc_of(self);
  return phx_make_call(&ip, client, msg_type, seq, attached, call, pending);
}

/* make_call for the tick's sonar request to the tactical level, whose
   handler's attached list is the one estimate (est_t) */
static int
make_sonar_call(Tick *self, PyObject *seq, PyObject *est_t, PyObject **call, PyObject **pending)
{ PyObject *lst = PyList_New(1);
  if ( lst == NULL )
    return -1;
  PyList_SET_ITEM(lst, 0, Py_NewRef(est_t));
  int rc = make_call(self, self->r[R_tact_client], s_sonar, seq, lst, call, pending);
  Py_DECREF(lst);
  return rc;
}

/* The handler of a request raised (the error set): phx_handler_failed,
   the wait the world's.  Always returns NULL. */
static PyObject *
handler_failed(Tick *self, PyObject *svc, PyObject *client, PyObject *msg, PyObject *msg_type,
	       PyObject *seq, PyObject *attached)
{ phx_inproc ip = inproc_of(self);
  return phx_handler_failed(&ip, svc, client, msg, msg_type, seq, attached);
}

/* The keywords of fn(**m), as the interpreter makes them: m itself when it
   is a dict (PyObject_Call takes nothing else), else a dict merged from the
   mapping (its keys(), then each item), with the interpreter's TypeError
   for an object that is no mapping.  New reference, or NULL with an error. */
static PyObject *
keywords_of(PyObject *fn, PyObject *m)
{ if ( PyDict_CheckExact(m) )
    return Py_NewRef(m);
  PyObject *d = PyDict_New();
  if ( d == NULL )
    return NULL;
  if ( PyDict_Update(d, m) < 0 )
  { Py_DECREF(d);
    if ( PyErr_ExceptionMatches(PyExc_AttributeError) )	/* no keys(): not a mapping */
    { PyErr_Clear();
      PyObject *fs = _PyObject_FunctionStr(fn);
      if ( fs != NULL )
      { PyErr_Format(PyExc_TypeError, "%U argument after ** must be a mapping, not %.200s",
		     fs, Py_TYPE(m)->tp_name);
	Py_DECREF(fs);
      }
    }
    return NULL;
  }
  return d;
}

/* `a, b = obj` as the interpreter does it (3.11's UNPACK_SEQUENCE): a
   tuple or list of two, else at most three items drawn from its iterator,
   with the interpreter's own errors.  0 with *a, *b (new references), or -1
   with an error. */
static int
unpack2(PyObject *obj, PyObject **a, PyObject **b)
{ *a = *b = NULL;
  if ( (PyTuple_CheckExact(obj) && PyTuple_GET_SIZE(obj) == 2) ||
       (PyList_CheckExact(obj) && PyList_GET_SIZE(obj) == 2) )
  { PyObject **items = PySequence_Fast_ITEMS(obj);
    *a = Py_NewRef(items[0]);
    *b = Py_NewRef(items[1]);
    return 0;
  }
  PyObject *it = PyObject_GetIter(obj);
  if ( it == NULL )
  { if ( PyErr_ExceptionMatches(PyExc_TypeError) && Py_TYPE(obj)->tp_iter == NULL && !PySequence_Check(obj) )
    { PyErr_Clear();
      PyErr_Format(PyExc_TypeError, "cannot unpack non-iterable %.200s object", Py_TYPE(obj)->tp_name);
    }
    return -1;
  }
  PyObject **out[2] = { a, b };
  for(int i = 0; i < 2; i++)
    if ( (*out[i] = PyIter_Next(it)) == NULL )
    { if ( !PyErr_Occurred() )
	PyErr_Format(PyExc_ValueError, "not enough values to unpack (expected 2, got %d)", i);
      goto fail;
    }
  PyObject *more = PyIter_Next(it);		/* the iterator must be done */
  if ( more != NULL )
  { Py_DECREF(more);
    PyErr_SetString(PyExc_ValueError, "too many values to unpack (expected 2)");
    goto fail;
  }
  if ( PyErr_Occurred() )
    goto fail;
  Py_DECREF(it);
  return 0;
fail:
  Py_DECREF(it);
  XDEC(*a);
  XDEC(*b);
  return -1;
}

/* -- the tick ------------------------------------------------------------ */

/* The preconditions of the usual tick, read before anything changes.
   Returns 1 (usual), 0 (the Python path must run) or -1 (error). */
static int
usual(Tick *self, PyObject *ss)
{ PyObject **r = self->r;
  int b;

  if ( (b = GA_IS(ss_relay, ss, s_relay, Py_True)) != 1 ) return b;
  if ( (b = GA_IS(ss_view, ss, s_view, Py_None)) != 1 ) return b;
  if ( (b = GA_IS(ss_tactical, ss, s_tactical, r[R_tact_client])) != 1 ) return b;
  if ( (b = GA_IS(ss_execution, ss, s_execution, r[R_exec_client])) != 1 ) return b;
  Py_ssize_t nq = PyObject_Size(r[R_queue]);
  if ( nq != 0 ) return nq < 0 ? -1 : 0;
  /* the handlers this code stands for are still the registered ones */
  PyObject *h = HGET(exec_handlers, r[R_exec_handlers], s_sensors);
  if ( h != r[R_exec_handler] ) return PyErr_Occurred() ? -1 : 0;
  h = HGET(tact_handlers, r[R_tact_handlers], s_sonar);
  if ( h != r[R_tact_handler] ) return PyErr_Occurred() ? -1 : 0;
  if ( !PyList_CheckExact(r[R_waiting]) || PyList_GET_SIZE(r[R_waiting]) != 0 ) return 0;
  PyObject *ts = r[R_ts];
  if ( (b = GA_IS(ts_held_tick, ts, s_held_tick, Py_None)) != 1 ) return b;
  if ( (b = GA_TRUE(ts_awaiting_ack, ts, s_awaiting_ack)) != 0 ) return b < 0 ? -1 : 0;
  if ( (b = GA_IS(ts_execution, ts, s_execution, Py_None)) != 0 ) return b < 0 ? -1 : 0;
  return 1;
}

/* The navs handed over last tick (SimService._handed): a new list of their
   dicts when each is a Received of a nav whose t the execution level takes
   (execution/service.py on_sensors: not after the last sensors' t), and
   with the query no more than the bridge's limit; else None (new
   reference) for the Python path, or NULL with an error. */
static PyObject *
handed_navs(Tick *self, PyObject *ss)
{ PyObject *handed = GA(ss__handed, ss, s__handed), *out = NULL;
  if ( handed == NULL )
    return NULL;
  PyObject *last = NULL;
  if ( !PyList_CheckExact(handed) || PyList_GET_SIZE(handed) + 1 > self->max_attached )
    goto python;
  /* a strong reference: a key's __eq__ in the lookups below may run Python */
  last = PyList_CheckExact(self->r[R_last_t]) && PyList_GET_SIZE(self->r[R_last_t]) == 1
		   ? Py_NewRef(PyList_GET_ITEM(self->r[R_last_t], 0)) : NULL;
  /* a copy to walk (as the Python's `self._handed + ...` is): a key's __eq__
     in the lookups below may change SimService._handed under the loop */
  Py_SETREF(handed, PyList_GetSlice(handed, 0, PyList_GET_SIZE(handed)));
  if ( handed == NULL )
    goto error_nolist;
  Py_ssize_t n = PyList_GET_SIZE(handed);
  if ( (out = PyList_New(n)) == NULL )
    goto error;
  for(Py_ssize_t i = 0; i < n; i++)
  { PyObject *rec = PyList_GET_ITEM(handed, i);
    if ( Py_TYPE(rec) != (PyTypeObject *)self->r[R_received] )
      goto python;
    PyObject *m = PyObject_GetAttr(rec, s_msg);
    if ( m == NULL )
      goto error;
    PyList_SET_ITEM(out, i, m);
    if ( !PyDict_CheckExact(m) )
      goto python;
    PyObject *mt = HGET(handed_type, m, s_type);
    if ( mt == NULL || !PyUnicode_CheckExact(mt) || PyUnicode_Compare(mt, s_nav) != 0 )
      goto python_or_error;
    PyObject *t = HGET(handed_t, m, s_t);
    if ( t == NULL || !PyFloat_CheckExact(t) || last == NULL || !PyFloat_CheckExact(last) ||
	 PyFloat_AS_DOUBLE(t) > PyFloat_AS_DOUBLE(last) + self->t_eps )
      goto python_or_error;
  }
  Py_DECREF(handed);
  Py_XDECREF(last);
  return out;
python_or_error:
  if ( PyErr_Occurred() )
    goto error;
python:
  Py_DECREF(handed);
  Py_XDECREF(out);
  Py_XDECREF(last);
  Py_RETURN_NONE;
error:
  Py_DECREF(handed);
error_nolist:
  Py_XDECREF(out);
  Py_XDECREF(last);
  return NULL;
}

/* The pings' four columns (SimService.step's lists), each an exact finite
   float, at most max_list of them: *cols set (four new lists) and 1; 0 for
   the Python path (a ping without a finite heading is dropped there, with
   its count); -1 on error. */
static int
ping_columns(Tick *self, PyObject *ss, PyObject *cols[4])
{ PyObject *pings = GA(ss_pings, ss, s_pings);
  int rc = 0;
  cols[0] = cols[1] = cols[2] = cols[3] = NULL;
  if ( pings == NULL )
    return -1;
  if ( !PyList_CheckExact(pings) || PyList_GET_SIZE(pings) > self->max_list )
    goto out;
  Py_ssize_t n = PyList_GET_SIZE(pings);
  for(int j = 0; j < 4; j++)
    if ( (cols[j] = PyList_New(n)) == NULL )
    { rc = -1;
      goto out;
    }
  for(Py_ssize_t i = 0; i < n; i++)
  { PyObject *p = PyList_GET_ITEM(pings, i);
    if ( !PyTuple_CheckExact(p) || PyTuple_GET_SIZE(p) != 4 )
      goto out;
    for(int j = 0; j < 4; j++)
    { PyObject *v = PyTuple_GET_ITEM(p, j);
      if ( !PyFloat_CheckExact(v) || !isfinite(PyFloat_AS_DOUBLE(v)) )
	goto out;
      Py_INCREF(v);
      PyList_SET_ITEM(cols[j], i, v);
    }
  }
  rc = 1;
out:
  Py_DECREF(pings);
  if ( rc != 1 )
    for(int j = 0; j < 4; j++)
      XDEC(cols[j]);
  return rc;
}

/* a dict made of (key, value) pairs, in this order (new reference), sized
   for them at once (a plain PyDict_New, resized on the sixth key, counted
   2 000 instructions a tick more) */
#define MAX_PAIRS 8			/* pairs of a dict_from template */

static PyObject *
dict_of(PyObject *const *kv, int n)
{ PyObject *d = _PyDict_NewPresized(n);
  if ( d == NULL )
    return NULL;
  for(int i = 0; i < n; i++)
    if ( PyDict_SetItem(d, kv[2*i], kv[2*i+1]) < 0 )
    { Py_DECREF(d);
      return NULL;
    }
  return d;
}

/* 1: dict_from copies its template; 0: every dict is dict_of's (the tests'
   reference, message_templates(False)) */
static int templates_on = 1;

/* dict_of(kv, n) made as a copy of *tmpl, a dict of the same keys in the
   same order (each None), made by dict_of at the first call (new
   reference).  PyDict_Copy clones a combined table at once (its keys and
   index copied, every key and value increfed), and each value is then put
   in its entry in place of the None: the same keys, order, table size and
   values as dict_of's, without a lookup and an insert a pair (about 1 300
   instructions less for 8 pairs, docs/PERFORMANCE.md 21.eng).  The copy is
   tracked by the GC, as dict_of's inserts make it, when a value may be
   (_PyObject_GC_MAY_BE_TRACKED); the template is untracked.  Anything
   unusual (another CPython: common/_dictwalk.h, a copy not of the
   template's shape, a key not the template's) is dict_of. */
static PyObject *
dict_from(PyObject **tmpl, PyObject *const *kv, int n)
{ if ( !templates_on )
    return dict_of(kv, n);
  if ( *tmpl == NULL )
  { PyObject *nk[2 * MAX_PAIRS];
    if ( n > MAX_PAIRS )
      return dict_of(kv, n);
    for(int i = 0; i < n; i++)
    { nk[2*i] = kv[2*i];
      nk[2*i+1] = Py_None;
    }
    if ( (*tmpl = dict_of(nk, n)) == NULL )
      return NULL;
  }
  PyObject *d = PyDict_Copy(*tmpl);
  if ( d == NULL )
    return NULL;
  int stride, gc = 0;
  PyObject **e = phx_dict_pairs(d, n, &stride);
  for(int i = 0; e != NULL && i < n; i++)
    if ( e[i*stride] != kv[2*i] || e[i*stride+1] != Py_None )
      e = NULL;
  if ( e == NULL )
  { Py_DECREF(d);
    return dict_of(kv, n);
  }
  for(int i = 0; i < n; i++, e += stride)
  { PyObject *v = kv[2*i+1];
    e[1] = Py_NewRef(v);
    Py_DECREF(Py_None);			/* the template's value, held by it too */
    gc |= PyObject_IS_GC(v) && (!PyTuple_CheckExact(v) || PyObject_GC_IsTracked(v));
  }
  if ( gc && !PyObject_GC_IsTracked(d) )
    PyObject_GC_Track(d);
  return d;
}

/* The nav key (tactical.service._nav_key, an operator.itemgetter of the
   fields whose change sends a nav at once) without its tuple.  When the
   itemgetter's fields are known (Tick_init: self->nav_fields) and nav_req
   is a dict holding each, vals gets nav_req[f] for each field f in order
   (new references), *key stays NULL, and the count is returned; else *key
   is the itemgetter's own tuple (its call, with its own KeyError) and 0 is
   returned; -1 with an error. */
static int
nav_key_values(Tick *self, PyObject *nav_req, PyObject **vals, PyObject **key)
{ *key = NULL;
  if ( self->nav_fields != NULL && PyDict_CheckExact(nav_req) )
  { Py_ssize_t n = PyTuple_GET_SIZE(self->nav_fields);
    int i;
    for(i = 0; i < n; i++)
    { PyObject *v = phx_dict_get_hinted(nav_req, PyTuple_GET_ITEM(self->nav_fields, i),
					  &self->hint[H_nav_key + i]);
      if ( v == NULL )
	break;
      vals[i] = Py_NewRef(v);
    }
    if ( i == n )
      return (int)n;
    while ( --i >= 0 )
      Py_DECREF(vals[i]);
    if ( PyErr_Occurred() )
      return -1;
  }
  *key = PyObject_CallOneArg(self->r[R_nav_key], nav_req);	/* raises as the Python */
  return *key == NULL ? -1 : 0;
}

static PyObject *
Tick_call(Tick *self, PyObject *Py_UNUSED(ignored))
{ if ( !self->ready )			/* Tick.__new__ alone, or its __init__ failed */
  { PyErr_SetString(PyExc_TypeError, "engine._fused.Tick: not initialised (call Tick(refs))");
    return NULL;
  }
  PyObject **r = self->r;
  PyObject *ss = r[R_ss], *w = r[R_world], *ts = r[R_ts];
  PyObject *handed = NULL, *cols[4] = { NULL, NULL, NULL, NULL };
  PyObject *t = NULL, *tick = NULL, *sens = NULL, *psi = NULL, *yaw = NULL, *depth = NULL;
  PyObject *seq_e = NULL, *msg = NULL, *lmsg = NULL, *act = NULL, *est = NULL;
  PyObject *seq_s = NULL, *smsg = NULL, *nav_req = NULL, *key = NULL, *est_t = NULL;
  PyObject *handed_new = NULL, *res = NULL, *head = NULL, *events = NULL, *handed_out = NULL;
  PyObject *head_reply = NULL, *call = NULL, *pending = NULL, *truth = NULL, *tmp = NULL;
  PyObject *result = NULL;
  PyObject *kvals[MAX_NAV_KEY];		/* the nav key's values (nkv of them) */
  int b, gyro_ok, nkv = 0;
  double c0, c1, c2, c3, c4;

  /* -- the preconditions: nothing changes before the tick is known usual */
  if ( (b = usual(self, ss)) != 1 )
    goto python_or_error;
  if ( (handed = handed_navs(self, ss)) == NULL )
    goto error;
  if ( handed == Py_None )
    goto python;
  if ( (b = ping_columns(self, ss, cols)) != 1 )
    goto python_or_error;
  if ( (t = world_t_s(self, w)) == NULL )
    goto error;
  if ( !PyFloat_CheckExact(t) || !isfinite(PyFloat_AS_DOUBLE(t)) )
    goto python;
  if ( (tick = GA(ss_tick, ss, s_tick)) == NULL )
    goto error;
  if ( !PyLong_CheckExact(tick) )
    goto python;

  /* -- the world's sensors (World.sensors: made once a tick, the same
     values at a second call, so the Python path may still run after it) */
  if ( (c0 = clock_s(self)) == -1.0 && PyErr_Occurred() )
    goto error;
  if ( (sens = WCALL(WC_SENSORS, w, NULL, 0)) == NULL )
    goto error;
  if ( !PyDict_CheckExact(sens) )
    goto python;
  /* each held at once: a key's __eq__ in the next lookup may run Python */
  psi = Py_XNewRef(HGET(sens_psi, sens, s_psi));
  if ( psi != NULL )
    yaw = Py_XNewRef(HGET(sens_r, sens, s_r));
  if ( psi == NULL || yaw == NULL || !PyFloat_CheckExact(psi) || !PyFloat_CheckExact(yaw) )
    goto python_or_error;
  if ( (depth = finite_item(sens, s_depth, &self->hint[H_sens_depth])) == NULL )
    goto python_or_error;
  /* a driver cannot put a non-finite reading on the wire: it flags it */
  gyro_ok = isfinite(PyFloat_AS_DOUBLE(psi)) && isfinite(PyFloat_AS_DOUBLE(yaw));
  if ( !gyro_ok )
  { Py_SETREF(psi, Py_NewRef(zero_float));
    Py_SETREF(yaw, Py_NewRef(zero_float));
  }

  /* -- sensors -> the execution level: LocalClient.send_request's message */
  if ( (seq_e = next_seq(&self->at[S_exec_seq], r[R_exec_client])) == NULL )
    goto error;
  { PyObject *kv[] = { s_type, s_sensors, s_seq, seq_e, s_tick, tick, s_t, t, s_psi, psi,
		       s_r, yaw, s_depth, depth, s_gyro_valid, gyro_ok ? Py_True : Py_False };
    if ( (msg = dict_from(&tmpl_sensors, kv, 8)) == NULL )
      goto error;
  }
  /* the handler's attached messages: the navs, then the estimate query */
  if ( (c1 = clock_s(self)) == -1.0 && PyErr_Occurred() )
    goto error;

  /* execution/service.py on_sensors: the handed navs first, each as
     take_attached_nav takes it (its t was checked above) */
  for(Py_ssize_t i = 0; i < PyList_GET_SIZE(handed); i++)
  { PyObject *m = PyList_GET_ITEM(handed, i);
    PyObject *ph = Py_XNewRef(HGET(handed_phase, m, s_phase));	/* msg.get("phase", "") */
    if ( ph == NULL && PyErr_Occurred() )
      goto exec_failed;
    b = PyDict_SetItem(r[R_phase], s_name, ph ? ph : s_empty_);
    Py_XDECREF(ph);
    if ( b < 0 )
      goto exec_failed;
    PyObject *a[3] = { r[R_level], m, Py_False };
    if ( (tmp = PyObject_VectorcallMethod(s_on_nav, a, 2, kw_reply)) == NULL )
      goto exec_failed;
    XDEC(tmp);
  }
  if ( gyro_ok )
    lmsg = Py_NewRef(msg);
  else
  { /* the driver flagged a non-finite gyro reading: the level is handed
       what it stands for, so that its gyro watchdog trips */
    if ( (lmsg = PyDict_Copy(msg)) == NULL || PyDict_SetItem(lmsg, s_psi, nan_float) < 0 ||
	 PyDict_SetItem(lmsg, s_r, nan_float) < 0 )
      goto exec_failed;
  }
  if ( (act = call1(r[R_level], s_on_sensors, lmsg)) == NULL )
    goto exec_failed;
  if ( set_item(act, s_type, s_actuators) < 0 )
    goto exec_failed;
  if ( (tmp = HITEM(phase_name, r[R_phase], s_name)) == NULL || set_item(act, s_phase, tmp) < 0 )
    goto exec_failed;
  XDEC(tmp);
  if ( PyObject_SetItem(r[R_last_t], zero_int, t) < 0 )	/* last_sensors_t[0] = msg["t"] */
    goto exec_failed;
  if ( (est = call0(r[R_level], s_estimate)) == NULL )
    goto exec_failed;
  if ( set_item(est, s_type, s_estimate) < 0 )
    goto exec_failed;
  /* Service.reply(pending, act, attach=[est]): each checked; accepted as it
     is, each is the message its receiver gets (see the file's head) */
  if ( PyDict_CheckExact(act) && PyDict_CheckExact(est) )
  { if ( PyDict_SetItem(act, s_seq, seq_e) < 0 || PyDict_SetItem(est, s_seq, seq_e) < 0 )
      goto error;
    if ( (b = accepted(self, act, r[R_spec_act])) < 0 )
      goto error;
    if ( b && (b = accepted(self, est, r[R_spec_est])) < 0 )
      goto error;
  } else
    b = 0;
  if ( !b )
  { /* Service.reply itself, inside the handler: it normalises, or answers
       an internal error */
    if ( make_call(self, r[R_exec_client], s_sensors, seq_e, handed, &call, &pending) < 0 )
      goto error;
    PyObject *lst = PyList_New(1);
    if ( lst == NULL )
      goto error;
    PyList_SET_ITEM(lst, 0, Py_NewRef(est));
    PyObject *a[4] = { r[R_exec_svc], pending, act, lst };
    tmp = PyObject_VectorcallMethod(s_reply, a, 3, kw_attach);
    Py_DECREF(lst);
    if ( tmp == NULL )
      goto exec_failed;
    XDEC(tmp);
  }
  if ( PyList_GET_SIZE(r[R_waiting]) > 0 )		/* held navs now due (none, usually) */
  { if ( (tmp = PyObject_CallNoArgs(r[R_release_navs])) == NULL )
      goto exec_failed;
    XDEC(tmp);
  }
  if ( phx_count_handled(&self->at[S_exec_handled], r[R_exec_svc], s_handled, one_int) < 0 )	/* Service.dispatch's count */
    goto error;
  if ( b )
    est_t = Py_NewRef(est);
  else
  { Py_SETREF(act, wait_reply(self, r[R_exec_client], call));	/* raises on an error reply */
    if ( act == NULL )
      goto error;
    PyObject *got = PyObject_GetAttr(call, s_attached);
    if ( got == NULL )
      goto error;
    if ( !PyList_CheckExact(got) || PyList_GET_SIZE(got) != 1 )
    { Py_DECREF(got);
      PyErr_SetString(PyExc_RuntimeError, "engine._fused: the actuators came without the estimate");
      goto error;
    }
    PyObject *m = PyObject_GetAttr(PyList_GET_ITEM(got, 0), s_msg);
    Py_DECREF(got);
    if ( m == NULL )
      goto error;
    est_t = PyDict_Copy(m);		/* the sonar's copy of a Received */
    Py_DECREF(m);
    if ( est_t == NULL )
      goto error;
    XDEC(call);
    XDEC(pending);
  }
  if ( (c2 = clock_s(self)) == -1.0 && PyErr_Occurred() )
    goto error;

  /* -- sonar -> the tactical level, the estimate attached */
  if ( (seq_s = next_seq(&self->at[S_tact_seq], r[R_tact_client])) == NULL )
    goto error;
  { PyObject *kv[] = { s_type, s_sonar, s_seq, seq_s, s_tick, tick, s_t, t, s_ping_t, cols[0],
		       s_ping_bearing, cols[1], s_ping_range, cols[2], s_ping_psi, cols[3] };
    if ( (smsg = dict_from(&tmpl_sonar, kv, 8)) == NULL )
      goto error;
  }
  /* requests the execution handler queued run first, as wait_reply runs them */
  while ( (b = PyObject_IsTrue(r[R_queue])) == 1 )
  { if ( (tmp = call0(r[R_group], s_run_one)) == NULL )
      goto error;
    XDEC(tmp);
  }
  if ( b < 0 )
    goto error;

  /* tactical/service.py TacticalService.on_sonar */
  if ( (nav_req = call1(r[R_nav], s_on_sonar, smsg)) == NULL )
    goto tact_failed;
  if ( (tmp = GA(ts_phase, ts, s_phase)) == NULL || set_item(nav_req, s_phase, tmp) < 0 )
    goto tact_failed;
  XDEC(tmp);
  /* key = _nav_key(nav_req): its values, as the itemgetter reads them
     (each nav_req[f] in order); the tuple is made only when it is kept */
  if ( (b = nav_key_values(self, nav_req, kvals, &key)) < 0 )
    goto tact_failed;
  nkv = b;
  { PyObject *n = GA(ts__ticks_since_nav, ts, s__ticks_since_nav);
    if ( n == NULL )
      goto tact_failed;
    tmp = PyNumber_Add(n, one_int);
    Py_DECREF(n);
    if ( tmp == NULL || SA(ts__ticks_since_nav, ts, s__ticks_since_nav, tmp) < 0 )
      goto tact_failed;
    XDEC(tmp);
  }
  { int fix, send;
    if ( (tmp = HITEM(nav_fix, nav_req, s_fix)) == NULL || (fix = PyObject_IsTrue(tmp)) < 0 )
      goto tact_failed;
    XDEC(tmp);
    send = fix;
    if ( !send )
    { if ( (tmp = GA(ts__last_nav_key, ts, s__last_nav_key)) == NULL ||
	   (send = phx_nav_key_ne(key, kvals, nkv, tmp)) < 0 )
	goto tact_failed;
      XDEC(tmp);
    }
    if ( !send && (send = GA_IS(ts__last_est, ts, s__last_est, Py_None)) < 0 )
      goto tact_failed;
    if ( !send )
    { PyObject *n = GA(ts__ticks_since_nav, ts, s__ticks_since_nav), *p = NULL;
      if ( n == NULL || (p = GA(ts_nav_period_ticks, ts, s_nav_period_ticks)) == NULL )
      { Py_XDECREF(n);
	goto tact_failed;
      }
      send = PyObject_RichCompareBool(n, p, Py_GE);
      Py_DECREF(n);
      Py_DECREF(p);
      if ( send < 0 )
	goto tact_failed;
    }
    if ( send )
    { if ( !fix )
      { /* the estimate the world brought stands for the nav's answer; the
	   nav goes back with the head command */
	if ( SA(ts__last_est, ts, s__last_est, est_t) < 0 ||
	     set_item(nav_req, s_type, s_nav) < 0 )
	  goto tact_failed;
	if ( (handed_new = PyList_New(1)) == NULL )
	  goto tact_failed;
	PyList_SET_ITEM(handed_new, 0, Py_NewRef(nav_req));
      } else
      { /* a fix: the nav goes to the execution level at once (Python) */
	PyObject *client = PyObject_GetAttr(ts, s_execution), *fn = NULL;
	if ( client == NULL || (fn = PyObject_GetAttr(client, s_request)) == NULL )
	{ Py_XDECREF(client);
	  goto tact_failed;
	}
	Py_DECREF(client);
	PyObject *args = PyTuple_Pack(1, s_nav), *kw = keywords_of(fn, nav_req);
	if ( args == NULL || kw == NULL )
	{ Py_XDECREF(args);
	  Py_XDECREF(kw);
	  Py_DECREF(fn);
	  goto tact_failed;
	}
	tmp = PyObject_Call(fn, args, kw);	/* request("nav", **nav_req) */
	Py_DECREF(args);
	Py_DECREF(kw);
	Py_DECREF(fn);
	if ( tmp == NULL || SA(ts__last_est, ts, s__last_est, tmp) < 0 )
	  goto tact_failed;
	XDEC(tmp);
      }
      if ( key == NULL && (key = phx_tuple_of(kvals, nkv)) == NULL )
	goto tact_failed;
      if ( SA(ts__last_nav_key, ts, s__last_nav_key, key) < 0 ||
	   SA(ts__ticks_since_nav, ts, s__ticks_since_nav, zero_int) < 0 )
	goto tact_failed;
    }
  }
  { PyObject *e = GA(ts__last_est, ts, s__last_est);
    if ( e == NULL )
      goto tact_failed;
    res = call1(r[R_nav], s_on_estimate, e);
    Py_DECREF(e);
    if ( res == NULL )
      goto tact_failed;
    if ( unpack2(res, &head, &events) < 0 )	/* head, events = res */
      goto tact_failed;
  }
  if ( (b = GA_TRUE(nav_losses, r[R_nav], s_losses)) < 0 )
    goto tact_failed;
  if ( !b && (b = GA_TRUE(nav_plans, r[R_nav], s_plans)) < 0 )
    goto tact_failed;
  if ( b )
  { if ( (tmp = call0(ts, s__write_losses)) == NULL )
      goto tact_failed;
    XDEC(tmp);
  }
  if ( set_item(head, s_type, s_head_command) < 0 )
    goto tact_failed;
  if ( !(PyList_CheckExact(events) && PyList_GET_SIZE(events) == 0) )
  { PyObject *evq = GA(ts_events, ts, s_events);
    if ( evq == NULL )
      goto tact_failed;
    tmp = call1(evq, s_extend, events);
    Py_DECREF(evq);
    if ( tmp == NULL )
      goto tact_failed;
    XDEC(tmp);
  }
  if ( (b = GA_IS(ts_pending_directive, ts, s_pending_directive, Py_None)) < 0 )
    goto tact_failed;
  if ( !b && (b = GA_TRUE(ts_events, ts, s_events)) != 0 )
  { if ( b < 0 || (tmp = call0(ts, s__deliver)) == NULL )
      goto tact_failed;
    XDEC(tmp);
  }
  { /* held in lockstep while the strategic level has an event to answer */
    int held = 0;
    PyObject *mode = GA(ts_mode, ts, s_mode);
    if ( mode == NULL )
      goto tact_failed;
    held = PyObject_RichCompareBool(mode, s_lockstep, Py_EQ);
    Py_DECREF(mode);
    if ( held > 0 )
      held = GA_TRUE(ts_awaiting_ack, ts, s_awaiting_ack);
    if ( held > 0 )
    { held = GA_TRUE(ts_end, ts, s_end);
      held = held < 0 ? -1 : !held;
    }
    if ( held < 0 )
      goto tact_failed;
    if ( held )
    { /* the Python path from here: the held tick is released by the
	 tactical level's own reply, the world's wait_reply serves meanwhile */
      if ( make_sonar_call(self, seq_s, est_t, &call, &pending) < 0 )
	goto error;
      PyObject *hd = PyTuple_Pack(3, pending, head, handed_new ? handed_new : Py_None);
      if ( hd == NULL )
	goto error;
      b = PyObject_SetAttr(ts, s_held_tick, hd);
      Py_DECREF(hd);
      if ( b < 0 || phx_count_handled(&self->at[S_tact_handled], r[R_tact_svc], s_handled, one_int) < 0 )
	goto error;
      if ( (head_reply = wait_reply(self, r[R_tact_client], call)) == NULL )
	goto error;
      if ( (handed_out = PyObject_GetAttr(call, s_attached)) == NULL )
	goto error;
      goto tact_replied;
    }
  }
  if ( (tmp = GA(ts_end, ts, s_end)) == NULL || set_item(head, s_end, tmp) < 0 )
    goto tact_failed;
  XDEC(tmp);
  /* Service.reply(pending, head[, attach=[nav]]): checked; the nav copied */
  b = PyDict_CheckExact(head) && (handed_new == NULL || PyDict_CheckExact(nav_req));
  if ( b )
  { if ( PyDict_SetItem(head, s_seq, seq_s) < 0 )
      goto error;
    if ( (b = accepted(self, head, r[R_spec_head])) < 0 )
      goto error;
  }
  if ( b && handed_new != NULL )
  { PyObject *nc = PyDict_Copy(nav_req);
    if ( nc == NULL )
      goto error;
    if ( PyDict_SetItem(nc, s_seq, seq_s) < 0 || (b = accepted(self, nc, r[R_spec_nav])) < 0 )
    { Py_DECREF(nc);
      goto error;
    }
    if ( b )
    { PyObject *rec = received_new(self, nc);
      if ( rec == NULL || (handed_out = PyList_New(1)) == NULL )
      { Py_XDECREF(rec);
	Py_DECREF(nc);
	goto error;
      }
      PyList_SET_ITEM(handed_out, 0, rec);
    }
    Py_DECREF(nc);
  } else if ( b && (handed_out = PyList_New(0)) == NULL )
    goto error;
  if ( b )
  { head_reply = Py_NewRef(head);
    if ( phx_count_handled(&self->at[S_tact_handled], r[R_tact_svc], s_handled, one_int) < 0 )
      goto error;
  } else
  { /* Service.reply itself (normalises, or answers an internal error) */
    if ( make_sonar_call(self, seq_s, est_t, &call, &pending) < 0 )
      goto error;
    XDEC(handed_out);
    if ( handed_new != NULL )
    { PyObject *a[4] = { r[R_tact_svc], pending, head, handed_new };
      tmp = PyObject_VectorcallMethod(s_reply, a, 3, kw_attach);	/* inside the handler */
      if ( tmp == NULL )
	goto tact_failed;
      if ( phx_count_handled(&self->at[S_tact_handled], r[R_tact_svc], s_handled, one_int) < 0 )
	goto error;
    } else
    { if ( phx_count_handled(&self->at[S_tact_handled], r[R_tact_svc], s_handled, one_int) < 0 )
	goto error;
      PyObject *a[3] = { r[R_tact_svc], pending, head };
      if ( (tmp = PyObject_VectorcallMethod(s_reply, a, 3, NULL)) == NULL )
	goto error;
    }
    XDEC(tmp);
    if ( (head_reply = wait_reply(self, r[R_tact_client], call)) == NULL )
      goto error;
    if ( (handed_out = PyObject_GetAttr(call, s_attached)) == NULL )
      goto error;
  }
tact_replied:
  if ( SA(ss__handed, ss, s__handed, handed_out) < 0 )
    goto error;

  /* -- the world's rest of SimService.step */
  if ( (c3 = clock_s(self)) == -1.0 && PyErr_Occurred() )
    goto error;
  if ( (b = GA_IS(ss_wall_first, ss, s_wall_first, Py_None)) < 0 )
    goto error;
  if ( b )
  { if ( (tmp = PyFloat_FromDouble(c3)) == NULL || SA(ss_wall_first, ss, s_wall_first, tmp) < 0 )
      goto error;
    XDEC(tmp);
  }
  { PyObject *hk[5] = { s_mode, s_center, s_width, s_step, s_set_head };
    if ( tail_set_head_at(w, head_reply, hk, &self->hint[H_head], &self->wc, &self->at[S_w__core]) < 0 )
      goto error;
  }
  if ( (truth = WCALL(WC_TRUTH, w, NULL, 0)) == NULL )
    goto error;
  { /* the telemetry row: t, phase, the truth's cells, the report's */
    PyObject *ph = HITEM(act_phase, act, s_phase), *line;
    if ( ph == NULL )
      goto error;
    if ( self->csv != NULL )
    { /* the line from the cells where they are (t, phase and the two
	 dicts, each held by this call) */
      b = tail_telemetry(self->csv, r[R_tel_buf], r[R_tel_raw], t, ph, truth, r[R_truth_cols], act,
			 r[R_report_cols]);
      Py_DECREF(ph);
      if ( b < 0 )
	goto error;
    } else
    { PyObject *h2, *p1, *p2, *parts;
      h2 = PyTuple_Pack(2, t, ph);
      Py_DECREF(ph);
      p1 = PyTuple_Pack(2, truth, r[R_truth_cols]);
      p2 = PyTuple_Pack(2, act, r[R_report_cols]);
      parts = p1 && p2 ? PyTuple_Pack(2, p1, p2) : NULL;
      Py_XDECREF(p1);
      Py_XDECREF(p2);
      if ( h2 == NULL || parts == NULL )
      { Py_XDECREF(h2);
	Py_XDECREF(parts);
	goto error;
      }
      PyObject *a[2] = { h2, parts };
      line = PyObject_Vectorcall(r[R_csv_mapped], a, 2, NULL);
      Py_DECREF(h2);
      Py_DECREF(parts);
      if ( line == NULL )
	goto error;
      tmp = call1(r[R_telemetry], s_write, line);
      Py_DECREF(line);
      if ( tmp == NULL )
	goto error;
      XDEC(tmp);
    }
  }
  { PyObject *vk[5] = { s_v_ls, s_v_rs, s_v_blr, s_v_slr, s_v_vert };
    PyObject *volts = tail_volts_at(act, vk, &self->hint[H_volts]), *pings;
    if ( volts == NULL )
      goto error;
    pings = WCALL(WC_STEP, w, &volts, 1);
    Py_DECREF(volts);
    if ( pings == NULL )
      goto error;
    b = SA(ss_pings, ss, s_pings, pings);
    if ( b == 0 && (b = PyObject_IsTrue(pings)) > 0 && self->csv != NULL &&
	 (b = self->csv->buffer_pings(r[R_sonar_buf], pings)) != -2 )
    { /* the usual pings (a list of tuples of floats): their sonar lines made
	 from them straight into the log's pending lines, no rows made */
      if ( b > 0 )
	b = self->csv->buffer_write_to(r[R_sonar_buf], r[R_sonar_raw]);
    } else if ( b == -2 || b > 0 )
    { /* the tick's sonar lines (t, bearing, range, valid) in one write */
      PyObject *rows = PySequence_List(pings), *text;
      b = rows == NULL ? -1 : 0;
      for(Py_ssize_t i = 0; b == 0 && i < PyList_GET_SIZE(rows); i++)
      { PyObject *p = PyList_GET_ITEM(rows, i), *row = PyTuple_New(4);
	PyObject *p2 = NULL;
	int valid;
	if ( row == NULL )
	{ b = -1;
	  break;
	}
	for(int j = 0; j < 3; j++)
	{ PyObject *v = PySequence_GetItem(p, j);
	  if ( v == NULL )
	  { b = -1;
	    break;
	  }
	  PyTuple_SET_ITEM(row, j, v);
	  if ( j == 2 )
	    p2 = v;
	}
	if ( b == 0 && (valid = PyObject_RichCompareBool(p2, zero_int, Py_GT)) < 0 )
	  b = -1;
	if ( b < 0 )
	{ Py_DECREF(row);
	  break;
	}
	PyTuple_SET_ITEM(row, 3, Py_NewRef(valid ? one_int : zero_int));
	PyList_SetItem(rows, i, row);			/* steals row, frees the ping's ref */
      }
      if ( b == 0 && self->csv != NULL )
      { if ( (b = self->csv->buffer_lines(r[R_sonar_buf], rows)) > 0 )
	  b = self->csv->buffer_write_to(r[R_sonar_buf], r[R_sonar_raw]);
      } else if ( b == 0 )
      { PyObject *a[1] = { rows };
	text = PyObject_Vectorcall(r[R_csv_lines], a, 1, NULL);
	if ( text == NULL )
	  b = -1;
	else
	{ tmp = call1(r[R_sonar_log], s_write, text);
	  Py_DECREF(text);
	  if ( tmp == NULL )
	    b = -1;
	  XDEC(tmp);
	}
      }
      Py_XDECREF(rows);
    }
    Py_DECREF(pings);
    if ( b < 0 )
      goto error;
  }
  if ( (b = GA_TRUE(w_contact_log, w, s_contact_log)) < 0 )
    goto error;
  if ( b )				/* rare: the world touched a wall or the cylinder */
  { if ( (tmp = call0(ss, s_report_contacts)) == NULL )
      goto error;
    XDEC(tmp);
  }
  if ( (c4 = clock_s(self)) == -1.0 && PyErr_Occurred() )
    goto error;
  if ( (tmp = PyFloat_FromDouble(c4)) == NULL || SA(ss_wall_last, ss, s_wall_last, tmp) < 0 )
    goto error;
  XDEC(tmp);
  { /* SimService.cost_s, as the Python adds them */
    PyObject *cost = GA(ss_cost_s, ss, s_cost_s);
    PyObject *ck[3] = { s_execution, s_tactical, s_world };
    double dv[3] = { c2 - c1, c3 - c2, c4 - c3 + c1 - c0 };
    if ( cost == NULL )
      goto error;
    for(int i = 0; i < 3; i++)
      if ( tail_add_cost_at(cost, ck[i], dv[i], &self->hint[H_cost + i]) < 0 )
      { Py_DECREF(cost);
	goto error;
      }
    Py_DECREF(cost);
  }
  if ( (tmp = PyNumber_Add(tick, one_int)) == NULL || SA(ss_tick, ss, s_tick, tmp) < 0 )
    goto error;
  XDEC(tmp);
  { /* the run's end: SimService.check_end, called when it has something to do */
    int end;
    if ( (tmp = HITEM(reply_end, head_reply, s_end)) == NULL || (end = PyObject_IsTrue(tmp)) < 0 )
      goto error;
    XDEC(tmp);
    if ( !end )
    { PyObject *cap = GA(ss_max_sim_time_s, ss, s_max_sim_time_s), *now = NULL;
      if ( cap == NULL )
	goto error;
      if ( cap != Py_None )
      { if ( (now = world_t_s(self, w)) == NULL )
	  end = -1;
	else
	  end = PyObject_RichCompareBool(now, cap, Py_GE);
      }
      Py_XDECREF(now);
      Py_DECREF(cap);
      if ( end < 0 )
	goto error;
    }
    if ( end )
    { if ( (tmp = call1(ss, s_check_end, head_reply)) == NULL )
	goto error;
      XDEC(tmp);
    }
  }
  if ( self->fused_ticks < ULLONG_MAX )
    self->fused_ticks++;
  result = Py_NewRef(Py_True);
  goto out;

exec_failed:
  /* a level's call or a step of the execution handler raised: the handler's
     attached list, as it saw it, for the refusal's Pending */
  { PyObject *lst = PyList_New(PyList_GET_SIZE(handed));
    if ( lst == NULL )
      goto error;
    for(Py_ssize_t i = 0; i < PyList_GET_SIZE(handed); i++)
      PyList_SET_ITEM(lst, i, Py_NewRef(PyList_GET_ITEM(handed, i)));
    handler_failed(self, r[R_exec_svc], r[R_exec_client], msg, s_sensors, seq_e, lst);
    Py_DECREF(lst);
  }
  goto error;
tact_failed:
  { PyObject *lst = PyList_New(1);
    if ( lst == NULL )
      goto error;
    PyList_SET_ITEM(lst, 0, Py_NewRef(est_t));
    handler_failed(self, r[R_tact_svc], r[R_tact_client], smsg, s_sonar, seq_s, lst);
    Py_DECREF(lst);
  }
  goto error;

python_or_error:
  if ( PyErr_Occurred() )
    goto error;
python:
  if ( self->python_ticks < ULLONG_MAX )
    self->python_ticks++;
  result = Py_NewRef(Py_False);
  goto out;
error:
  result = NULL;
out:
  Py_XDECREF(handed);
  for(int j = 0; j < 4; j++)
    Py_XDECREF(cols[j]);
  Py_XDECREF(t); Py_XDECREF(tick); Py_XDECREF(sens); Py_XDECREF(psi); Py_XDECREF(yaw);
  Py_XDECREF(depth); Py_XDECREF(seq_e); Py_XDECREF(msg); Py_XDECREF(lmsg);
  Py_XDECREF(act); Py_XDECREF(est); Py_XDECREF(seq_s); Py_XDECREF(smsg); Py_XDECREF(nav_req);
  Py_XDECREF(key); Py_XDECREF(est_t); Py_XDECREF(handed_new); Py_XDECREF(res); Py_XDECREF(head);
  Py_XDECREF(events); Py_XDECREF(handed_out); Py_XDECREF(head_reply); Py_XDECREF(call);
  Py_XDECREF(pending); Py_XDECREF(truth); Py_XDECREF(tmp);
  for(int i = 0; i < nkv; i++)
    Py_DECREF(kvals[i]);
  return result;
}

/* -- the world's loop around the tick ----------------------------------- */

/* obj.name is a method bound to obj whose function is `fn` (0 / 1; -1 with
   an error): nobody has put a callable of their own in its place (on the
   instance, or on a subclass) */
static int
bound_to(PyObject *obj, PyObject *name, PyObject *fn)
{ PyObject *m = PyObject_GetAttr(obj, name);
  if ( m == NULL )
    return -1;
  int is = PyMethod_Check(m) && PyMethod_GET_FUNCTION(m) == fn && PyMethod_GET_SELF(m) == obj;
  Py_DECREF(m);
  return is;
}

/* Whether SimService.run's loop, about to start another turn, would only
   make a zero-timeout poll that does nothing and then call step(): 1 (yes),
   0 (it would do more: return to it), -1 (error).  The turn is

       while not self.svc.stopping:
           if not self.running: ...          (the run is over)
           self.svc.poll(0)                  (Group.poll: the queue, then the
                                              sockets and idles when due)
           if self.mode == "realtime": ...
           self.step()                       (self.fused(), this Tick)

   so it is read as those lines read it, each time: the world service not
   stopping, the run running, the group's queue empty and its next look at
   the sockets not yet due (Group.poll returns at once when
   time.monotonic() < _next_zero_poll), lockstep, and this Tick still the
   world's `fused`.  A signal's Python handler runs here first (its
   exception, SystemExit for the engine's SIGTERM and SIGINT, ends the
   loop as it would end the Python one). */
static int
quiet_turn(Tick *self, PyObject *ss)
{ PyObject **r = self->r;
  int b;

  if ( PyErr_CheckSignals() < 0 )
    return -1;
  if ( (b = GA_TRUE(svc_stopping, r[R_sim_svc], s_stopping)) != 0 ) return b < 0 ? -1 : 0;
  if ( (b = GA_TRUE(ss_running, ss, s_running)) != 1 ) return b;
  Py_ssize_t nq = PyObject_Size(r[R_queue]);
  if ( nq != 0 ) return nq < 0 ? -1 : 0;
  { PyObject *next = GA(group__next_zero_poll, r[R_group], s__next_zero_poll);
    if ( next == NULL )
      return -1;
    double due = PyFloat_CheckExact(next) ? PyFloat_AS_DOUBLE(next) : PyFloat_AsDouble(next);
    Py_DECREF(next);
    if ( due == -1.0 && PyErr_Occurred() )
      return -1;
    double now = monotonic_s(self);
    if ( now == -1.0 && PyErr_Occurred() )
      return -1;
    if ( !(now < due) )
      return 0;
  }
  { PyObject *mode = GA(ss_mode, ss, s_mode);
    if ( mode == NULL )
      return -1;
    if ( mode == s_lockstep )		/* the interned "lockstep" itself: not "realtime" */
      b = 0;
    else if ( PyUnicode_CheckExact(mode) )	/* str == str: the same text */
      b = PyUnicode_GET_LENGTH(mode) == PyUnicode_GET_LENGTH(s_realtime) &&
	  PyUnicode_Compare(mode, s_realtime) == 0;
    else
      b = PyObject_RichCompareBool(mode, s_realtime, Py_EQ);
    Py_DECREF(mode);
    if ( b != 0 ) return b < 0 ? -1 : 0;
  }
  return GA_IS(ss_fused, ss, s_fused, (PyObject *)self);
}

/* Tick.run(until=None): the ticks SimService.run's loop would make, in one
   call, for as long as its turns between them would do nothing but the
   zero-timeout poll that returns at once (quiet_turn).  Called by the loop
   in place of its step() right after its poll(0): the first tick is made
   at once; it returns the number of ticks made, 0 when the first one is
   the Python path's (this call then changed nothing and counted nothing:
   the loop calls step(), whose own call of this Tick declines and counts
   it), when the world service's `step`, its `poll` or the group's `poll`
   are not the classes' own (a caller's wrapper must see every tick), or
   when the world's loop is not the group's.  It returns to the loop after
   a tick when the next turn would do more (a request queued, the sockets'
   and idles' look due, the run stopped or ended, a signal's handler, real
   time), when the next tick is the Python path's, or once ss.tick reaches
   `until` (an int; the measurement harnesses' limit).  An exception of a
   tick or a signal's handler propagates, as out of the loop's step(). */
static PyObject *
Tick_run(Tick *self, PyObject *args, PyObject *kwds)
{ static char *kwlist[] = { "until", NULL };
  PyObject *until = Py_None;

  if ( !PyArg_ParseTupleAndKeywords(args, kwds, "|O:run", kwlist, &until) )
    return NULL;
  if ( !self->ready )
  { PyErr_SetString(PyExc_TypeError, "engine._fused.Tick: not initialised (call Tick(refs))");
    return NULL;
  }
  if ( until != Py_None && !PyLong_Check(until) )
  { PyErr_SetString(PyExc_TypeError, "Tick.run: until must be an int or None");
    return NULL;
  }
  PyObject **r = self->r, *ss = r[R_ss];
  int b;
  /* the loop's own calls are the classes': nobody watches them */
  if ( (b = bound_to(ss, s_step, r[R_step_fn])) != 1 ||
       (b = bound_to(r[R_sim_svc], s_poll, r[R_svc_poll_fn])) != 1 ||
       (b = bound_to(r[R_group], s_poll, r[R_group_poll_fn])) != 1 ||
       (b = GA_IS(svc_group, r[R_sim_svc], s_group, r[R_group])) != 1 ||
       (b = GA_IS(ss_fused, ss, s_fused, (PyObject *)self)) != 1 )
    return b < 0 ? NULL : PyLong_FromLong(0);

  unsigned long long declined = self->python_ticks;
  long n = 0;
  for(;;)
  { PyObject *done = Tick_call(self, NULL);
    if ( done == NULL )
      return NULL;
    Py_DECREF(done);
    if ( done != Py_True )
    { /* not made: counted by step() when it runs it (at once when n is 0,
	 else after the loop's next turn, whose own call declines it again) */
      self->python_ticks = declined;
      break;
    }
    if ( n < LONG_MAX )
      n++;
    if ( until != Py_None )
    { PyObject *tick = GA(ss_tick, ss, s_tick);
      if ( tick == NULL )
	return NULL;
      b = PyObject_RichCompareBool(tick, until, Py_GE);
      Py_DECREF(tick);
      if ( b != 0 )
      { if ( b < 0 )
	  return NULL;
	break;
      }
    }
    if ( (b = quiet_turn(self, ss)) != 1 )
    { if ( b < 0 )
	return NULL;
      break;
    }
    declined = self->python_ticks;
  }
  return PyLong_FromLong(n);
}

static PyMemberDef Tick_members[] =
{ { "loop", T_OBJECT, offsetof(Tick, loop), 0,
    "what sim.service.SimService.run calls in place of step() (engine.fused sets it to this "
    "Tick's run; None: the Python loop's step())" },
  { NULL, 0, 0, 0, NULL }
};

static PyMethodDef Tick_methods[] =
{ { "run", (PyCFunction)(void (*)(void))Tick_run, METH_VARARGS | METH_KEYWORDS,
    "run(until=None): the ticks the world's loop would make while its turns between "
    "them do nothing (see engine/_fused.c, Tick_run); returns how many, 0 when the first "
    "is the Python path's" },
  { NULL, NULL, 0, NULL }
};

/* -- the type ------------------------------------------------------------ */

static int
Tick_init(Tick *self, PyObject *args, PyObject *kwds)
{ PyObject *refs;
  static char *kwlist[] = { "refs", NULL };

  self->ready = 0;			/* until every reference below is in */
  memset(self->at, 0, sizeof self->at);	/* every attribute site learns afresh */
  memset(self->hint, 0, sizeof self->hint);	/* a hint is only ever a guess: any will do */
  Py_CLEAR(self->core_t_now.name);
  memset(&self->core_t_now, 0, sizeof self->core_t_now);
  if ( !PyArg_ParseTupleAndKeywords(args, kwds, "O!:Tick", kwlist, &PyDict_Type, &refs) )
    return -1;
  if ( phx_read_refs(refs, ref_names, N_REFS, self->r, "Tick") < 0 )
    return -1;
  if ( !PyDict_CheckExact(self->r[R_exec_handlers]) || !PyDict_CheckExact(self->r[R_tact_handlers]) ||
       !PyDict_CheckExact(self->r[R_phase]) || !PyType_Check(self->r[R_received]) )
  { PyErr_SetString(PyExc_TypeError, "Tick: handlers and phase must be dicts, received a type");
    return -1;
  }
  /* the logs written from here: sim/_csvrow.cc's lines added to each
     LineLog's own pending lines (its `_lines`, a sim._csvrow.LineBuffer)
     and handed to its own raw write when due (engine/fused.py gives the
     capsule, the two buffers and the two bound writes only when both logs
     are plain LineLogs); else None, and the lines go through
     csv_line_mapped / csv_lines and LineLog.write */
  self->csv = NULL;
  if ( self->r[R_csv_api] != Py_None && self->r[R_tel_raw] != Py_None && self->r[R_sonar_raw] != Py_None &&
       self->r[R_tel_buf] != Py_None && self->r[R_sonar_buf] != Py_None )
  { const csvrow_api *api = PyCapsule_GetPointer(self->r[R_csv_api], CSVROW_API_NAME);
    if ( api == NULL )
      return -1;
    if ( api->buffer_type == NULL || !Py_IS_TYPE(self->r[R_tel_buf], api->buffer_type) ||
	 !Py_IS_TYPE(self->r[R_sonar_buf], api->buffer_type) )
    { PyErr_SetString(PyExc_TypeError, "Tick: tel_buf and sonar_buf must be sim._csvrow.LineBuffer objects");
      return -1;
    }
    self->csv = api;
  }
  /* Received made without its call (received_new): the parts engine/fused.py
     found are still the class's now; its version tag (a lookup assigns one) */
  self->received_tag = 0;
  if ( self->r[R_received_slot] != Py_None )
  { PyTypeObject *tp = (PyTypeObject *)self->r[R_received];
    PyObject *init = self->r[R_received_init], *slot = self->r[R_received_slot];
    if ( Py_IS_TYPE(tp, &PyType_Type) && PyFunction_Check(init) &&
	 PyFunction_GET_CODE(init) == self->r[R_received_code] &&
	 _PyType_Lookup(tp, s___init__) == init && _PyType_Lookup(tp, s___new__) == self->r[R_received_new] &&
	 _PyType_Lookup(tp, s_msg) == slot && Py_TYPE(slot)->tp_descr_set != NULL &&
	 tp->tp_setattro == PyObject_GenericSetAttr &&
	 PyType_HasFeature(tp, Py_TPFLAGS_VALID_VERSION_TAG) )
      self->received_tag = tp->tp_version_tag;
  }
  if ( (self->clock_native = phx_clock_kind(self->r[R_clock])) < 0
       || (self->monotonic_native = phx_clock_kind(self->r[R_monotonic])) < 0 )
    return -1;
  /* the nav key's fields, when it is an operator.itemgetter of 2 to
     MAX_NAV_KEY str (it then makes a tuple of them; see nav_key_values) */
  Py_CLEAR(self->nav_fields);
  { PyObject *op = PyImport_ImportModule("operator"), *ig = NULL, *red = NULL;
    if ( op == NULL || (ig = PyObject_GetAttrString(op, "itemgetter")) == NULL )
    { Py_XDECREF(op);
      return -1;
    }
    if ( Py_TYPE(self->r[R_nav_key]) == (PyTypeObject *)ig &&
	 (red = PyObject_CallMethod(self->r[R_nav_key], "__reduce__", NULL)) != NULL &&
	 PyTuple_CheckExact(red) && PyTuple_GET_SIZE(red) == 2 && PyTuple_CheckExact(PyTuple_GET_ITEM(red, 1)) )
    { PyObject *f = PyTuple_GET_ITEM(red, 1);
      Py_ssize_t n = PyTuple_GET_SIZE(f);
      int ok = n >= 2 && n <= MAX_NAV_KEY;
      for(Py_ssize_t i = 0; ok && i < n; i++)
	ok = PyUnicode_CheckExact(PyTuple_GET_ITEM(f, i));
      if ( ok )
	self->nav_fields = Py_NewRef(f);
    }
    Py_XDECREF(red);
    Py_DECREF(ig);
    Py_DECREF(op);
    if ( PyErr_Occurred() )
      return -1;
  }
  /* the schema check through its C API when it is bridge._schemacheck's
     accept_spec itself (the same answers, without the call's objects) */
  self->accept_c = NULL;
  { PyObject *sc = PyImport_ImportModule("bridge._schemacheck"), *fn = NULL, *cap = NULL;
    if ( sc != NULL && (fn = PyObject_GetAttrString(sc, "accept_spec")) != NULL && fn == self->r[R_accept] &&
	 (cap = PyObject_GetAttrString(sc, "C_ACCEPT")) != NULL )
    { const phx_schema_api *api = PyCapsule_GetPointer(cap, PHX_SCHEMA_API_NAME);
      if ( api != NULL )
	self->accept_c = api->accept_spec;
    }
    Py_XDECREF(cap);
    Py_XDECREF(fn);
    Py_XDECREF(sc);
    PyErr_Clear();			/* not built, or another check: it is called */
  }
  if ( sim_world_calls_set(&self->wc, self->r[R_world_calls]) < 0 )
    return -1;
  self->max_list = PyLong_AsSsize_t(self->r[R_max_list]);
  self->max_attached = PyLong_AsSsize_t(self->r[R_max_attached]);
  self->t_eps = PyFloat_AsDouble(self->r[R_t_eps]);
  if ( PyErr_Occurred() )
    return -1;
  self->ready = 1;
  return 0;
}

static int
Tick_traverse(Tick *self, visitproc visit, void *arg)
{ Py_VISIT(self->loop);
  Py_VISIT(self->wc.world_type);
  for(int i = 0; i < WC_N; i++)
  { Py_VISIT(self->wc.fn[i]);
    Py_VISIT(self->wc.code[i]);
  }
  return phx_visit_refs(self->r, N_REFS, visit, arg);
}

static int
Tick_clear(Tick *self)
{ self->ready = 0;			/* a cycle's clearing: a later call must not crash */
  phx_clear_refs(self->r, N_REFS);
  Py_CLEAR(self->nav_fields);
  Py_CLEAR(self->loop);
  Py_CLEAR(self->core_t_now.name);
  self->core_t_now.tp = NULL;
  sim_world_calls_clear(&self->wc);
  return 0;
}

static void
Tick_dealloc(Tick *self)
{ PyObject_GC_UnTrack(self);
  Tick_clear(self);
  Py_TYPE(self)->tp_free((PyObject *)self);
}

static PyObject *
Tick_get_counts(Tick *self, void *closure)
{ (void)closure;
  return Py_BuildValue("(KK)", self->fused_ticks, self->python_ticks);
}

static PyGetSetDef Tick_getset[] =
{ { "counts", (getter)Tick_get_counts, NULL,
    "(ticks done here, ticks left to the Python path), each saturating", NULL },
  { NULL, NULL, NULL, NULL, NULL }
};

static PyObject *
Tick_vcall(PyObject *self, PyObject *const *args, size_t nargsf, PyObject *kwnames)
{ if ( PyVectorcall_NARGS(nargsf) != 0 || (kwnames && PyTuple_GET_SIZE(kwnames)) )
  { PyErr_SetString(PyExc_TypeError, "Tick() takes no arguments");
    return NULL;
  }
  (void)args;
  return Tick_call((Tick *)self, NULL);
}

typedef struct { Tick base; vectorcallfunc vc; } TickV;

static PyObject *
Tick_new(PyTypeObject *type, PyObject *args, PyObject *kwds)
{ (void)args; (void)kwds;
  TickV *self = (TickV *)type->tp_alloc(type, 0);
  if ( self != NULL )
    self->vc = Tick_vcall;
  return (PyObject *)self;
}

static PyTypeObject TickType =
{ PyVarObject_HEAD_INIT(NULL, 0)
  .tp_name = "engine._fused.Tick",
  .tp_basicsize = sizeof(TickV),
  .tp_flags = Py_TPFLAGS_DEFAULT | Py_TPFLAGS_HAVE_GC | Py_TPFLAGS_HAVE_VECTORCALL,
  .tp_doc = "Tick(refs): the in-process engine's usual lockstep tick; call it with no "
	    "argument: True when it did the tick, False when the Python path must "
	    "(nothing changed). See engine/_fused.c and engine/fused.py.",
  .tp_new = Tick_new,
  .tp_init = (initproc)Tick_init,
  .tp_dealloc = (destructor)Tick_dealloc,
  .tp_traverse = (traverseproc)Tick_traverse,
  .tp_clear = (inquiry)Tick_clear,
  .tp_call = PyVectorcall_Call,		/* a call through tp_call goes to Tick_vcall */
  .tp_vectorcall_offset = offsetof(TickV, vc),
  .tp_getset = Tick_getset,
  .tp_methods = Tick_methods,
  .tp_members = Tick_members,
};

/* attr_cache(on=None): whether the ticks' attribute sites are used
   (common/_attrcache.h); sets it when on is given; returns the setting
   before.  False: every read and write is PyObject_GetAttr / SetAttr, the
   reference the tests compare the sites with. */
static PyObject *
attr_cache(PyObject *Py_UNUSED(module), PyObject *const *args, Py_ssize_t nargs)
{ return phx_attr_cache_switch(args, nargs);
}

/* attr_get(obj, name), attr_set(obj, name, v): getattr and setattr through
   one site each (the tests hold them against the builtins on every kind of
   object); attr_sites(): those sites' (tag, no_tag, ix).  A site stands for
   one name, as each of the tick's does: a call with another name than the
   last one's starts its site afresh (the name held, so that its address
   cannot be another str's). */
static phx_attr_site test_get_site, test_set_site;
static PyObject *test_get_name, *test_set_name;

static void
test_site_for(phx_attr_site *site, PyObject **held, PyObject *name)
{ if ( *held != name )
  { memset(site, 0, sizeof *site);
    Py_XSETREF(*held, Py_NewRef(name));
  }
}

static PyObject *
attr_get(PyObject *Py_UNUSED(module), PyObject *const *args, Py_ssize_t nargs)
{ if ( nargs != 2 || !PyUnicode_Check(args[1]) )
  { PyErr_SetString(PyExc_TypeError, "attr_get(obj, name): name a str");
    return NULL;
  }
  test_site_for(&test_get_site, &test_get_name, args[1]);
  return phx_ga(&test_get_site, args[0], args[1]);
}

static PyObject *
attr_set(PyObject *Py_UNUSED(module), PyObject *const *args, Py_ssize_t nargs)
{ if ( nargs != 3 || !PyUnicode_Check(args[1]) )
  { PyErr_SetString(PyExc_TypeError, "attr_set(obj, name, v): name a str");
    return NULL;
  }
  test_site_for(&test_set_site, &test_set_name, args[1]);
  if ( phx_sa(&test_set_site, args[0], args[1], args[2]) < 0 )
    return NULL;
  Py_RETURN_NONE;
}

static PyObject *
attr_sites(PyObject *Py_UNUSED(module), PyObject *Py_UNUSED(ignored))
{ return Py_BuildValue("((IIn)(IIn))", test_get_site.tag, test_get_site.no_tag, test_get_site.ix,
		       test_set_site.tag, test_set_site.no_tag, test_set_site.ix);
}

/* message_templates(on=None): whether the tick's two requests are made as
   copies of their templates (dict_from); sets it when on is given; returns
   the setting before.  False: dict_of, the reference of the tests. */
static PyObject *
message_templates(PyObject *Py_UNUSED(module), PyObject *const *args, Py_ssize_t nargs)
{ int was = templates_on;
  if ( nargs > 1 )
  { PyErr_SetString(PyExc_TypeError, "message_templates(on=None)");
    return NULL;
  }
  if ( nargs == 1 && args[0] != Py_None )
  { int on = PyObject_IsTrue(args[0]);
    if ( on < 0 )
      return NULL;
    templates_on = on;
  }
  return PyBool_FromLong(was);
}

/* message_dict(keys, values): dict_from's dict of keys[i]: values[i] (a
   tuple of at most MAX_PAIRS str each, the same length) through a template
   of its own, made afresh when the keys are not the last call's (for the
   tests) */
static PyObject *test_tmpl, *test_tmpl_keys;

static PyObject *
message_dict(PyObject *Py_UNUSED(module), PyObject *const *args, Py_ssize_t nargs)
{ PyObject *kv[2 * MAX_PAIRS];
  if ( nargs != 2 || !PyTuple_CheckExact(args[0]) || !PyTuple_CheckExact(args[1]) ||
       PyTuple_GET_SIZE(args[0]) != PyTuple_GET_SIZE(args[1]) || PyTuple_GET_SIZE(args[0]) > MAX_PAIRS )
  { PyErr_SetString(PyExc_TypeError, "message_dict(keys, values): two tuples of the same length, at most 8");
    return NULL;
  }
  int n = (int)PyTuple_GET_SIZE(args[0]);
  for(int i = 0; i < n; i++)
  { if ( !PyUnicode_CheckExact(PyTuple_GET_ITEM(args[0], i)) )
    { PyErr_SetString(PyExc_TypeError, "message_dict(keys, values): the keys must be str");
      return NULL;
    }
    kv[2*i] = PyTuple_GET_ITEM(args[0], i);
    kv[2*i+1] = PyTuple_GET_ITEM(args[1], i);
  }
  if ( test_tmpl_keys != args[0] )
  { Py_CLEAR(test_tmpl);
    Py_XSETREF(test_tmpl_keys, Py_NewRef(args[0]));
  }
  return dict_from(&test_tmpl, kv, n);
}

/* member_read(obj, name): obj.name as the tick reads world._core.t_now
   (member_get), through one site for every call (for the tests) */
static phx_member_site test_member_site;

static PyObject *
member_read(PyObject *Py_UNUSED(module), PyObject *const *args, Py_ssize_t nargs)
{ if ( nargs != 2 || !PyUnicode_CheckExact(args[1]) )
  { PyErr_SetString(PyExc_TypeError, "member_read(obj, name): name a str");
    return NULL;
  }
  return phx_member_get(&test_member_site, args[0], args[1]);
}

/* hinted_item(d, k): d[k] as the tick reads it at a hint (item_at, one hint
   for every call: the tests change the dict between calls); hinted_hint():
   that hint */
static Py_ssize_t test_hint;

static PyObject *
hinted_item(PyObject *Py_UNUSED(module), PyObject *const *args, Py_ssize_t nargs)
{ if ( nargs != 2 )
  { PyErr_SetString(PyExc_TypeError, "hinted_item(d, k)");
    return NULL;
  }
  return item_at(args[0], args[1], &test_hint);
}

static PyObject *
hinted_hint(PyObject *Py_UNUSED(module), PyObject *Py_UNUSED(ignored))
{ return PyLong_FromSsize_t(test_hint);
}

/* world_call(calls, world, which, args): the tick's call of World's method
   `which` (0 sensors, 1 truth, 2 set_head, 3 step; sim/_worldcall.h) with
   the tuple args, calls being sim.world.compiled_calls()'s tuple or None,
   through one `_core` site for every call (for the tests) */
static sim_world_calls test_wc;
static phx_attr_site test_core_site;

static PyObject *
world_call(PyObject *Py_UNUSED(module), PyObject *const *args, Py_ssize_t nargs)
{ static const Py_ssize_t n_args[WC_N] = { 0, 0, 4, 1 };
  long which = nargs == 4 ? PyLong_AsLong(args[2]) : -1;
  if ( which == -1 && PyErr_Occurred() )
    return NULL;
  if ( which < 0 || which >= WC_N || !PyTuple_CheckExact(args[3]) || PyTuple_GET_SIZE(args[3]) != n_args[which] )
  { PyErr_SetString(PyExc_TypeError, "world_call(calls, world, which, args): which 0-3, args a tuple of 0, 0, 4, 1");
    return NULL;
  }
  if ( sim_world_calls_set(&test_wc, args[0]) < 0 )
    return NULL;
  PyObject *res = sim_world_call(&test_wc, &test_core_site, (int)which, args[1], &PyTuple_GET_ITEM(args[3], 0),
				 n_args[which]);
  sim_world_calls_clear(&test_wc);
  return res;
}

static PyMethodDef module_methods[] =
{ { "world_call", (PyCFunction)(void (*)(void))world_call, METH_FASTCALL,
    "world_call(calls, world, which, args): the tick's call of World's method which (for the tests)" },
  { "member_read", (PyCFunction)(void (*)(void))member_read, METH_FASTCALL,
    "member_read(obj, name): obj.name as the tick reads a C type's member (for the tests)" },
  { "hinted_item", (PyCFunction)(void (*)(void))hinted_item, METH_FASTCALL,
    "hinted_item(d, k): d[k] read as the tick's look-ups read it, at a hint (for the tests)" },
  { "hinted_hint", (PyCFunction)hinted_hint, METH_NOARGS,
    "hinted_hint(): hinted_item's hint (for the tests)" }, { "message_templates", (PyCFunction)(void (*)(void))message_templates, METH_FASTCALL,
    "message_templates(on=None): whether the tick's requests are copies of their templates "
    "(see dict_from); sets it when on is given; returns the setting before" },
  { "message_dict", (PyCFunction)(void (*)(void))message_dict, METH_FASTCALL,
    "message_dict(keys, values): the dict of those pairs as the tick makes its requests (for the tests)" },
 { "attr_cache", (PyCFunction)(void (*)(void))attr_cache, METH_FASTCALL,
    "attr_cache(on=None): whether the ticks read and write the levels' attributes where "
    "the interpreter's specialised bytecode does (common/_attrcache.h); sets it when on "
    "is given; returns the setting before" },
  { "attr_get", (PyCFunction)(void (*)(void))attr_get, METH_FASTCALL,
    "attr_get(obj, name): getattr(obj, name) through one attribute site (for the tests)" },
  { "attr_set", (PyCFunction)(void (*)(void))attr_set, METH_FASTCALL,
    "attr_set(obj, name, v): setattr(obj, name, v) through one attribute site (for the tests)" },
  { "attr_sites", (PyCFunction)attr_sites, METH_NOARGS,
    "attr_sites(): the test sites' (tag, no_tag, ix), get's then set's" },
  { NULL, NULL, 0, NULL }
};

static struct PyModuleDef module =
{ PyModuleDef_HEAD_INIT, "engine._fused",
  "The in-process engine's usual lockstep tick in one call (engine/_fused.c, engine.fused).",
  -1, module_methods, NULL, NULL, NULL, NULL
};

PyMODINIT_FUNC
PyInit__fused(void)
{
#define SINIT(n) if ( !(s_##n = PyUnicode_InternFromString(#n)) ) return NULL;
  STRS(SINIT)
#undef SINIT
  Py_SETREF(s_empty_, PyUnicode_InternFromString(""));
  if ( !s_empty_ ||
       !(kw_reply = PyTuple_Pack(1, s_reply)) || !(kw_serve = PyTuple_Pack(1, s_serve)) ||
       !(kw_attach = Py_BuildValue("(s)", "attach")) ||
       !(zero_int = PyLong_FromLong(0)) || !(one_int = PyLong_FromLong(1)) ||
       !(nan_float = PyFloat_FromDouble(Py_NAN)) || !(zero_float = PyFloat_FromDouble(0.0)) )
    return NULL;
  if ( PyType_Ready(&TickType) < 0 )
    return NULL;
  PyObject *m = PyModule_Create(&module);
  if ( m == NULL )
    return NULL;
  if ( PyModule_AddObjectRef(m, "Tick", (PyObject *)&TickType) < 0 )
  { Py_DECREF(m);
    return NULL;
  }
  return m;
}
