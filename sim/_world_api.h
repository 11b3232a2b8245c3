/*  sim/_world_api.h: what sim/_world.c gives C code (sim/_worldcall.h, for
    engine/_fused.c and sim/_ringtick.c) through the capsule
    `sim._world.C_API`: the methods of its Core that sim.world.World's
    methods call, as C functions.  Each is what the Python method of that
    name on a Core does (the same function: the methods call these), without
    the method's lookup and call. */

#ifndef PHOENIX_WORLD_API_H
#define PHOENIX_WORLD_API_H

#include <Python.h>

#define WORLD_API_NAME "sim._world.C_API"

typedef struct
{ /* sim._world.Core (not subclassable: an object of it is exactly one) */
  PyTypeObject *core_type;
  /* core.sensors(), core.truth(): a new dict, or NULL with the error */
  PyObject *(*sensors)(PyObject *core);
  PyObject *(*truth)(PyObject *core);
  /* core.same_head(*args) for four args: 1 (True), 0 (False); never fails */
  int (*same_head)(PyObject *core, PyObject *const *args);
  /* core.step(voltages): its list, tuple or None (new reference), or NULL
     with the error */
  PyObject *(*step)(PyObject *core, PyObject *voltages);
} world_api;

#endif
