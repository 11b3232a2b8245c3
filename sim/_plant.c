/*  sim/_plant.c: the world's RK4 plant step, compiled.

    The same function as sim.dynamics.rk4_plant_step (the Python reference):
    the same floating-point operations, in the same order, on IEEE doubles,
    so the result is bit-for-bit the same (tests/test_sim_dynamics.py checks
    it on random states).  That holds because

      - every expression below is the Python one with the same
        parenthesisation (C and Python both evaluate a * b * c as (a * b) * c);
      - cos and sin are the C library's, which is what math.cos/math.sin call;
      - the build (Makefile) passes -ffp-contract=off, so no multiply-add is
        fused, and x86-64 does double arithmetic in SSE2 registers (no x87
        extended precision).

    The equations are Marco & Healey eqs 1-3, 5, 7 with heave and thruster
    lag; see sim/dynamics.py for their statement, the state layout and units.
    The world calls this 50 times per simulated second (5 sub-steps a 0.1 s
    tick); what the compiled step saves is in docs/PERFORMANCE.md section 9.
*/

#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>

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

/* Constants and held command, bound once per step (sim.dynamics._kernel). */
typedef struct
{ double iMx, bx, iMy, by, iIz, bpsi, ax, ay, apsi, iMz, bz, az, buoy;
  double al, ar, ab, as, av;
  double ql, qr, qb, qs, qv, cX, cY;
} plant;

/* The derivatives: d[0..10] = (du, dv, dr, dX, dY, dw, dW_ls, dW_rs,
   dW_blr, dW_slr, dW_vert), exactly as the Python kernel's f(). */
static inline void
kernel(const plant *p, double u, double v, double r, double psi, double w,
       double wl, double wr, double wb, double ws, double wv, double d[11])
{ double tl = wl * fabs(wl);
  double tr = wr * fabs(wr);
  double tb = wb * fabs(wb);
  double ts = ws * fabs(ws);
  double tv = wv * fabs(wv);
  double c = cos(psi);
  double s = sin(psi);

  d[0]  = (p->ax * (tl + tr) - p->bx * u * fabs(u)) * p->iMx;		/* eq 1 */
  d[1]  = (p->ay * (tb + ts) - p->by * v * fabs(v)) * p->iMy;		/* eq 2 */
  d[2]  = (p->apsi * (tb - ts) - p->bpsi * r * fabs(r)) * p->iIz;	/* eq 3 */
  d[3]  = c * u - s * v + p->cX;					/* eqs 5, 7 */
  d[4]  = s * u + c * v + p->cY;
  d[5]  = (2.0 * p->az * tv - p->bz * w * fabs(w) - p->buoy) * p->iMz;	/* heave */
  d[6]  = p->al * (p->ql - tl);						/* thruster lag */
  d[7]  = p->ar * (p->qr - tr);
  d[8]  = p->ab * (p->qb - tb);
  d[9]  = p->as * (p->qs - ts);
  d[10] = p->av * (p->qv - tv);
}

static PyObject *
rk4_plant_step(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{ double y[N_STATE], k[N_CONST], cmd[N_CMD], h;
  plant p;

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

  p.iMx = k[0]; p.bx = k[1]; p.iMy = k[2]; p.by = k[3]; p.iIz = k[4]; p.bpsi = k[5];
  p.ax = k[6]; p.ay = k[7]; p.apsi = k[8]; p.iMz = k[9]; p.bz = k[10]; p.az = k[11];
  p.buoy = k[12]; p.al = k[13]; p.ar = k[14]; p.ab = k[15]; p.as = k[16]; p.av = k[17];
  p.ql = cmd[0]; p.qr = cmd[1]; p.qb = cmd[2]; p.qs = cmd[3]; p.qv = cmd[4];
  p.cX = cmd[5]; p.cY = cmd[6];

  double u = y[0], v = y[1], r = y[2], X = y[3], Y = y[4], psi = y[5];
  double w = y[6], dd = y[7], wl = y[8], wr = y[9], wb = y[10], ws = y[11], wv = y[12];
  double hh = 0.5 * h;
  double k1[11], k2[11], k3[11], k4[11];

  /* k1 .. k4 as in sim.dynamics.rk4_plant_step; (dpsi, dd) = (r, w) of the stage */
  kernel(&p, u, v, r, psi, w, wl, wr, wb, ws, wv, k1);
  double r1 = r, w1 = w;
  double u2 = u + hh * k1[0], v2 = v + hh * k1[1], rr2 = r + hh * k1[2];
  double psi2 = psi + hh * r1, ww2 = w + hh * k1[5];
  kernel(&p, u2, v2, rr2, psi2, ww2, wl + hh * k1[6], wr + hh * k1[7],
	 wb + hh * k1[8], ws + hh * k1[9], wv + hh * k1[10], k2);
  double r2 = rr2, w2 = ww2;
  double u3 = u + hh * k2[0], v3 = v + hh * k2[1], rr3 = r + hh * k2[2];
  double psi3 = psi + hh * r2, ww3 = w + hh * k2[5];
  kernel(&p, u3, v3, rr3, psi3, ww3, wl + hh * k2[6], wr + hh * k2[7],
	 wb + hh * k2[8], ws + hh * k2[9], wv + hh * k2[10], k3);
  double r3 = rr3, w3 = ww3;
  double u4 = u + h * k3[0], v4 = v + h * k3[1], rr4 = r + h * k3[2];
  double psi4 = psi + h * r3, ww4 = w + h * k3[5];
  kernel(&p, u4, v4, rr4, psi4, ww4, wl + h * k3[6], wr + h * k3[7],
	 wb + h * k3[8], ws + h * k3[9], wv + h * k3[10], k4);
  double r4 = rr4, w4 = ww4;
  double h6 = h / 6.0;

#define COMB(x0, a) ((x0) + h6 * ((a##1) + 2.0 * ((a##2) + (a##3)) + (a##4)))
#define KC(i) (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i])
  double out[N_STATE] =
  { u + h6 * KC(0),
    v + h6 * KC(1),
    r + h6 * KC(2),
    X + h6 * KC(3),
    Y + h6 * KC(4),
    COMB(psi, r),
    w + h6 * KC(5),
    COMB(dd, w),
    wl + h6 * KC(6),
    wr + h6 * KC(7),
    wb + h6 * KC(8),
    ws + h6 * KC(9),
    wv + h6 * KC(10)
  };
#undef KC
#undef COMB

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
