/*  sim/_worldtime.h: sim.world.World.t_s read without its getter's Python
    frame, for the compiled ticks (engine/_fused.c, sim/_ringtick.c).

    World.t_s is a property whose getter reads `self._t_now if self._core
    is None else self._core.t_now`.  `prop` is that property when
    sim.world.plain_t_s() found it so (its getter's instructions those of
    sim.world._t_s_reads), else None; while the world's type still has it
    (a property is a data descriptor: no instance attribute can hide it)
    and reads its attributes with the generic lookup (no __getattribute__
    or __getattr__ of a subclass, which would see world.t_s asked for, or
    be asked for it when the getter raises AttributeError), the same two
    reads are made here, `_core` and `_t_now` through the caller's
    attribute sites and `_core.t_now` through its member site
    (common/_attrcache.h, included first); anything
    else is read as world.t_s.  names: t_s, _core, _t_now, t_now (interned). */

#ifndef SIM_WORLDTIME_H
#define SIM_WORLDTIME_H

enum { WT_T_S, WT__CORE, WT__T_NOW, WT_T_NOW, WT_NAMES };

/* world.t_s (new reference, or NULL with the error) */
static inline PyObject *
sim_world_t_s(PyObject *w, PyObject *prop, phx_attr_site *core_site, phx_attr_site *t_now_site,
	      phx_member_site *core_t_now,
	      PyObject *const names[WT_NAMES])
{ if ( prop == Py_None || Py_TYPE(w)->tp_getattro != PyObject_GenericGetAttr
       || _PyType_Lookup(Py_TYPE(w), names[WT_T_S]) != prop )
    return PyObject_GetAttr(w, names[WT_T_S]);
  PyObject *core = phx_ga(core_site, w, names[WT__CORE]);
  if ( core == NULL )
    return NULL;
  PyObject *t = core == Py_None ? phx_ga(t_now_site, w, names[WT__T_NOW]) : phx_member_get(core_t_now, core, names[WT_T_NOW]);
  Py_DECREF(core);
  return t;
}

#endif /* SIM_WORLDTIME_H */
