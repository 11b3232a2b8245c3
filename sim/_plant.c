/*  sim/_plant.c: the world's RK4 plant step, compiled.

    The same function as sim.dynamics.rk4_plant_step (the Python reference):
    the step itself is sim/_rk4.h (shared with sim/_world.c), the same
    floating-point operations in the same order, so the same bits
    (tests/test_sim_dynamics.py checks it on random states).  The equations
    are Marco & Healey eqs 1-3, 5, 7 with heave and thruster lag; see
    sim/dynamics.py for their statement, the state layout and units.
    The world calls this 50 times per simulated second (5 sub-steps a 0.1 s
    tick); what the compiled step saves is in docs/PERFORMANCE.md section 9.
*/

#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>

#include "_rk4.h"

#define N_STATE 13
#define N_CONST 18
#define N_CMD 7

/* Read a tuple of exactly n numbers into out; a clear TypeError otherwise. */
static int
read_tuple(PyObject *obj, double *out, Py_ssize_t n, const char *what)
{
  if ( !PyTuple_Check(obj) || PyTuple_GET_SIZE(obj) != n )
  { PyErr_Format(PyExc_TypeError, "%s must be a tuple of %zd floats", what, n);
    return -1;
  }
  for(Py_ssize_t i = 0; i < n; i++)
  { PyObject *item = PyTuple_GET_ITEM(obj, i);
    double v;

    if ( PyFloat_CheckExact(item) )
      v = PyFloat_AS_DOUBLE(item);
    else
    { v = PyFloat_AsDouble(item);
      if ( v == -1.0 && PyErr_Occurred() )
      { PyErr_Format(PyExc_TypeError, "%s[%zd] is not a number", what, i);
	return -1;
      }
    }
    out[i] = v;
  }
  return 0;
}

static PyObject *
rk4_plant_step(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{ double y[N_STATE], k[N_CONST], cmd[N_CMD], h;
  rk4_plant p;

  (void)self;
  if ( nargs != 4 )
  { PyErr_Format(PyExc_TypeError, "rk4_plant_step(y, h, k, cmd) takes 4 arguments, got %zd", nargs);
    return NULL;
  }
  if ( read_tuple(args[0], y, N_STATE, "y") < 0 )
    return NULL;
  h = PyFloat_AsDouble(args[1]);
  if ( h == -1.0 && PyErr_Occurred() )
    return NULL;
  if ( read_tuple(args[2], k, N_CONST, "k") < 0 ||
       read_tuple(args[3], cmd, N_CMD, "cmd") < 0 )
    return NULL;

  rk4_bind(&p, k, cmd);
  double out[N_STATE];
  rk4_step(&p, y, h, out);

  PyObject *tuple = PyTuple_New(N_STATE);
  if ( !tuple )
    return NULL;
  for(int i = 0; i < N_STATE; i++)
  { PyObject *f = PyFloat_FromDouble(out[i]);
    if ( !f )
    { Py_DECREF(tuple);
      return NULL;
    }
    PyTuple_SET_ITEM(tuple, i, f);
  }
  return tuple;
}

static PyMethodDef methods[] =
{ { "rk4_plant_step", (PyCFunction)(void(*)(void))rk4_plant_step, METH_FASTCALL,
    "rk4_plant_step(y, h, k, cmd) -> tuple of 13 floats\n\n"
    "One classical RK4 step of the plant; bit-for-bit sim.dynamics.rk4_plant_step." },
  { NULL, NULL, 0, NULL }
};

static struct PyModuleDef module =
{ PyModuleDef_HEAD_INIT, "sim._plant",
  "The world's RK4 plant step, compiled (see sim/_plant.c and sim.dynamics).",
  -1, methods, NULL, NULL, NULL, NULL
};

PyMODINIT_FUNC
PyInit__plant(void)
{ return PyModule_Create(&module);
}
