/*  sim/_worldcall.h: the compiled ticks' calls of sim.world.World's methods
    of a tick (sensors, truth, set_head, step), for engine/_fused.c and
    sim/_ringtick.c.  Include after <Python.h> and common/_attrcache.h.

    Each call looks the method up on the world as PyObject_VectorcallMethod
    does (_PyObject_GetMethod: the type's attribute, unless the instance has
    one of that name), so a method replaced on the class or on the instance
    (engine.bench.levels_timed, engine.replay's recording) is the one
    called.  When the world is an exact sim.world.World, the method found
    is World's own function (the very object sim.world.compiled_calls()
    gave, its code unchanged), World has no class attribute `_core` (a
    property's getter would run as often as the function runs it), and
    `world._core` (read through the caller's attribute site) is a
    sim._world.Core, the function's compiled branch is
    made without the function's frame, with the Core's C functions
    (sim/_world_api.h):

      sensors()   self._core.sensors()
      truth()     self._core.truth()
      set_head(mode, center, width, step)
                  None when core.same_head(...) is true (the usual command
                  again); else the function is called (its same_head again,
                  which only compares, then its Python lines)
      step(voltages)
                  out = core.step(voltages): a list is returned; a tuple (a
                  contact began) is `self._record_onsets(out[1])`, then
                  out[0]; None (Core.step has done nothing: the end, or
                  voltages it declines) calls the function, whose core.step
                  declines again and whose Python lines then raise, convert
                  or refuse.

    Anything else - another method, another world, a world without its
    Core (PHOENIX_SIM_COMPILED=0), the calls switched off (None given for
    compiled_calls()), a CPython from 3.13 on (whose _PyObject_GetMethod
    is not exported) - is the method's call. */

#ifndef SIM_WORLDCALL_H
#define SIM_WORLDCALL_H

#include "../common/_capi.h"	/* phx_intern_names */
#include "_world_api.h"

enum { WC_SENSORS, WC_TRUTH, WC_SET_HEAD, WC_STEP, WC_N, WC__CORE = WC_N, WC__RECORD_ONSETS, WC_NAMES };

typedef struct
{ PyObject *world_type;		/* sim.world.World, or NULL: every call is the method's */
  PyObject *fn[WC_N];		/* World.sensors, truth, set_head, step: the functions */
  PyObject *code[WC_N];		/* their code objects then */
  const world_api *api;		/* sim._world.C_API */
  PyObject *name[WC_NAMES];	/* sensors, truth, set_head, step, _core, _record_onsets */
} sim_world_calls;

/* Take spec, sim.world.compiled_calls()'s tuple (World, its four functions
   in WC_ order, sim._world.C_API) or None (the calls switched off); the
   references held before are let go (0, or -1 with an error) */
static inline int
sim_world_calls_set(sim_world_calls *wc, PyObject *spec)
{ static const char *names[WC_NAMES] = { "sensors", "truth", "set_head", "step", "_core", "_record_onsets" };
  const world_api *api = NULL;

  if ( spec != Py_None )
  { if ( !PyTuple_CheckExact(spec) || PyTuple_GET_SIZE(spec) != WC_N + 2 ||
	 !PyType_Check(PyTuple_GET_ITEM(spec, 0)) )
    { PyErr_SetString(PyExc_TypeError, "world_calls: (World, sensors, truth, set_head, step, C_API) or None");
      return -1;
    }
    for(int i = 0; i < WC_N; i++)
      if ( !PyFunction_Check(PyTuple_GET_ITEM(spec, i + 1)) )
      { PyErr_SetString(PyExc_TypeError, "world_calls: World's methods must be functions");
	return -1;
      }
    if ( (api = PyCapsule_GetPointer(PyTuple_GET_ITEM(spec, WC_N + 1), WORLD_API_NAME)) == NULL )
      return -1;
  }
  if ( phx_intern_names(names, WC_NAMES, wc->name) < 0 )
    return -1;
  Py_CLEAR(wc->world_type);
  for(int i = 0; i < WC_N; i++)
  { Py_CLEAR(wc->fn[i]);
    Py_CLEAR(wc->code[i]);
  }
  wc->api = api;
  if ( api != NULL )
  { wc->world_type = Py_NewRef(PyTuple_GET_ITEM(spec, 0));
    for(int i = 0; i < WC_N; i++)
    { wc->fn[i] = Py_NewRef(PyTuple_GET_ITEM(spec, i + 1));
      wc->code[i] = Py_NewRef(PyFunction_GET_CODE(wc->fn[i]));
    }
  }
  return 0;
}

static inline void
sim_world_calls_clear(sim_world_calls *wc)
{ Py_CLEAR(wc->world_type);
  for(int i = 0; i < WC_N; i++)
  { Py_CLEAR(wc->fn[i]);
    Py_CLEAR(wc->code[i]);
  }
  wc->api = NULL;
}

/* meth(w, *args) as PyObject_VectorcallMethod calls what _PyObject_GetMethod
   found: with w first when it is the unbound function, else as it is */
static inline PyObject *
sim_world_call_found(PyObject *meth, int unbound, PyObject *w, PyObject *const *args, Py_ssize_t nargs)
{ PyObject *a[1 + 4];
  a[0] = w;
  for(Py_ssize_t i = 0; i < nargs; i++)
    a[1 + i] = args[i];
  return unbound ? PyObject_Vectorcall(meth, a, (size_t)nargs + 1, NULL)
		 : PyObject_Vectorcall(meth, a + 1, (size_t)nargs, NULL);
}

/* w.<which>(*args) (nargs: 0, 0, 4, 1), a new reference or NULL with the
   error; core_site: the caller's site of `world._core` */
static inline PyObject *
sim_world_call(sim_world_calls *wc, phx_attr_site *core_site, int which, PyObject *w,
	       PyObject *const *args, Py_ssize_t nargs)
{ PyObject *meth = NULL, *core = NULL, *res = NULL;
#if PY_VERSION_HEX >= 0x030D0000		/* _PyObject_GetMethod is not exported: the method's call */
  PyObject *a[1 + 4] = { w };
  for(Py_ssize_t i = 0; i < nargs; i++)
    a[1 + i] = args[i];
  (void)core_site; (void)meth; (void)core; (void)res;
  return PyObject_VectorcallMethod(wc->name[which], a, (size_t)nargs + 1, NULL);
#else
  int unbound = _PyObject_GetMethod(w, wc->name[which], &meth);

  if ( meth == NULL )
    return NULL;
  if ( wc->api != NULL && unbound && meth == wc->fn[which] && (PyObject *)Py_TYPE(w) == wc->world_type &&
       PyFunction_GET_CODE(meth) == wc->code[which] &&
       _PyType_Lookup(Py_TYPE(w), wc->name[WC__CORE]) == NULL )	/* `_core` the instance's value alone */
  { if ( (core = phx_ga(core_site, w, wc->name[WC__CORE])) == NULL )
      PyErr_Clear();			/* the function's own read raises it again */
    else if ( !Py_IS_TYPE(core, wc->api->core_type) )
      Py_CLEAR(core);			/* None: the Python world, the function's lines */
  }
  if ( core == NULL )
    res = sim_world_call_found(meth, unbound, w, args, nargs);
  else if ( which == WC_SENSORS )
    res = wc->api->sensors(core);
  else if ( which == WC_TRUTH )
    res = wc->api->truth(core);
  else if ( which == WC_SET_HEAD )
    res = wc->api->same_head(core, args) ? Py_NewRef(Py_None) : sim_world_call_found(meth, 1, w, args, nargs);
  else
  { PyObject *out = wc->api->step(core, args[0]);
    if ( out == NULL || PyList_CheckExact(out) )
      res = out;
    else if ( PyTuple_CheckExact(out) )	/* (pings, onsets): Core.step's tuple of two */
    { PyObject *a[2] = { w, PyTuple_GET_ITEM(out, 1) };
      PyObject *tmp = PyObject_VectorcallMethod(wc->name[WC__RECORD_ONSETS], a, 2, NULL);
      if ( tmp != NULL )
      { Py_DECREF(tmp);
	res = Py_NewRef(PyTuple_GET_ITEM(out, 0));
      }
      Py_DECREF(out);
    } else
    { Py_DECREF(out);			/* None: nothing done */
      res = sim_world_call_found(meth, 1, w, args, nargs);
    }
  }
  Py_XDECREF(core);
  Py_DECREF(meth);
  return res;
#endif
}

#endif /* SIM_WORLDCALL_H */
