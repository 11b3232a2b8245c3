/*  execution/_law.c: the execution level's control law of one tick, compiled.

    One call does what execution.law.tick_python does after the predictor
    has carried the estimate to the tick's time: the depth filter's reading
    (execution.depth.filter_step), the depth law (depth.depth_control), the
    sliding-mode law (sliding_mode.control, eqs 10-17), the voltages by the
    lag command (lag.command_voltage) or by eq 6 (allocation.to_voltages),
    and the control vector the thrusters then apply (allocation.to_control).
    The Python code stays the reference; execution/law.py calls this module.

    The result is meant to be bit-for-bit the Python one
    (tests/test_law_compiled.py checks it on random and hand-built cases):

      - every expression is the Python one with the same parenthesisation
        and the same order of operations (C and Python both evaluate
        a * b * c as (a * b) * c and -r * x as (-r) * x; Python's abs,
        math.cos, sin, tanh, fmod, sqrt and copysign are fabs and the C
        library's functions; Python's `if w` on a float is w != 0.0, true
        for a NaN as in C);
      - the build (Makefile) passes -O2 -fno-fast-math -ffp-contract=off,
        so no multiply-add is fused and nothing is reassociated; x86-64 does
        double arithmetic in SSE2 registers (no x87 extended precision).

    Where the Python code would raise (math.cos or math.fmod of an infinite
    heading) the function returns None and the caller runs the Python code.
    The constants that the law divides by are checked non-zero by
    execution.law.LawConstants before this module is used.
*/

#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>

/* k: the constants, doubles in this order (execution.law.LawConstants) */
enum
{ K_MX, K_MY, K_IZ, K_BX, K_BY, K_BPSI,		/* VehicleParams: M_x, M_y, I_z, b_x, b_y, b_psi */
  K_AX, K_AY, K_APSI, K_VMAX,			/* alpha_x, alpha_y, alpha_psi, v_max */
  K_MZ, K_BZ, K_AZ,				/* heave: M_z, b_z, alpha_z */
  K_GAINS,					/* Table 2: lambda x y psi, eta x y psi, phi x y psi */
  K_GAINS_ST = K_GAINS + 9,			/* the same on a station tick */
  K_LZ = K_GAINS_ST + 9, K_EZ, K_PHZ,		/* depth loop: lambda_z, eta_z, phi_z */
  K_TANH,					/* 1: reaching by tanh, 0: sat */
  K_HASLAG, K_A1, K_A2, K_A3, K_A4, K_TAU,	/* lag command: on, a (ls, rs, blr, slr), tau */
  K_USEMODEL, K_DALPHA, K_DBETA,		/* depth filter: heave model, alpha, beta */
  K_N
};

#define TWO_PI (2.0 * M_PI)

/* common.angles.wrap_pi */
static inline double
wrap_pi(double a_rad)
{ double a = fmod(a_rad, TWO_PI);
  if ( a <= -M_PI )
    a += TWO_PI;
  else if ( a > M_PI )
    a -= TWO_PI;
  return a;
}

/* sliding_mode.reaching_term (eq 13 with the boundary layer) */
static inline double
reaching(double sigma, double eta, double phi, int use_tanh)
{ double q = sigma / phi;
  if ( use_tanh )
    return eta * tanh(q);
  if ( q > 1.0 )
    return eta;
  if ( q < -1.0 )
    return -eta;
  return eta * q;
}

/* allocation.signed_sqrt */
static inline double
signed_sqrt(double q)
{ return q != 0.0 ? copysign(sqrt(fabs(q)), q) : 0.0;
}

/* allocation.clip */
static inline double
clip(double v, double v_max)
{ if ( v > v_max )
    return v_max;
  if ( v < -v_max )
    return -v_max;
  return v;
}

/* dynamics.heave_accel */
static inline double
heave_accel(const double *k, double w, double v_vert)
{ return (2.0 * k[K_AZ] * v_vert * fabs(v_vert) - k[K_BZ] * w * fabs(w)) / k[K_MZ];
}

/* depth.filter_step: the state (t, d, w) after the reading d_meas at t */
static void
filter_step(const double *k, double st[3], double t, double d_meas, double v_vert)
{ double t_prev = st[0], d = st[1], w = st[2];
  if ( t_prev != t_prev )			/* first reading */
  { st[0] = t; st[1] = d_meas; st[2] = 0.0;
    return;
  }
  double dt = t - t_prev;
  if ( dt <= 0.0 )
    return;
  if ( k[K_USEMODEL] != 0.0 )
  { double h = dt / 2.0;			/* two RK2 half steps */
    for(int i = 0; i < 2; i++)
    { double a1 = heave_accel(k, w, v_vert);
      double wm = w + 0.5 * h * a1;
      double a2 = heave_accel(k, wm, v_vert);
      d += h * wm;
      w += h * a2;
    }
  } else
    d += w * dt;
  double e = d_meas - d;
  st[0] = t;
  st[1] = d + k[K_DALPHA] * e;
  st[2] = w + (k[K_DBETA] / dt) * e;
}

/* depth.depth_control's v_vert (w_com = wdot_com = 0) */
static double
depth_control(const double *k, double d_com, double d, double w)
{ double sigma = (0.0 - w) + k[K_LZ] * (d_com - d);
  double F = reaching(sigma, k[K_EZ], k[K_PHZ], k[K_TANH] != 0.0);
  double wdot_des = 0.0 + k[K_LZ] * (0.0 - w) + F;
  double q = (k[K_MZ] * wdot_des + k[K_BZ] * w * fabs(w)) / (2.0 * k[K_AZ]);
  return clip(signed_sqrt(q), k[K_VMAX]);
}

/* sliding_mode.control: the control vector uvec (V^2) and the surface sig
   (eqs 10-17); g: the gains (lambda, eta, phi per axis) in use */
static void
sliding(const double *k, const double *g, const double zc[3], double X, double Y,
	double psi, double u, double v, double r, const double zd[3],
	const double zdd[3], double cX, double cY, double uvec[3], double sig[3])
{ int use_tanh = k[K_TANH] != 0.0;
  double c = cos(psi), s = sin(psi);
  double edx = zd[0] - (c * u - s * v) - cX;
  double edy = zd[1] - (s * u + c * v) - cY;
  double edp = zd[2] - r;
  double lx = g[0], ly = g[1], lp = g[2];
  double sx = edx + lx * (zc[0] - X);		/* eq 10 */
  double sy = edy + ly * (zc[1] - Y);
  double sp = edp + lp * wrap_pi(zc[2] - psi);
  double fx = reaching(sx, g[3], g[6], use_tanh);	/* eq 13 */
  double fy = reaching(sy, g[4], g[7], use_tanh);
  double fp = reaching(sp, g[5], g[8], use_tanh);
  double wx = -r * (edy + cY) + lx * edx + fx;
  double wy = r * (edx + cX) + ly * edy + fy;
  double wp = lp * edp + fp;
  double ax = zdd[0] + r * zd[1];
  double ay = zdd[1] - r * zd[0];
  double ap = zdd[2];
  double bx = c * (ax + wx) + s * (ay + wy);
  double by = -s * (ax + wx) + c * (ay + wy);
  double bp = ap + wp;
  double Fx = k[K_MX] * bx + k[K_BX] * u * fabs(u);	/* eqs 15-17 */
  double Fy = k[K_MY] * by + k[K_BY] * v * fabs(v);
  double Nz = k[K_IZ] * bp + k[K_BPSI] * r * fabs(r);
  double sy_ = Fy / k[K_AY];
  double sp_ = Nz / k[K_APSI];
  uvec[0] = Fx / (2.0 * k[K_AX]);
  uvec[1] = 0.5 * (sy_ + sp_);
  uvec[2] = 0.5 * (sy_ - sp_);
  sig[0] = sx; sig[1] = sy; sig[2] = sp;
}

/* lag.command_voltage */
static double
command_voltage(double a, double omega, double w_des, double tau, double v_max)
{ double od = w_des != 0.0 ? copysign(sqrt(fabs(w_des)), w_des) : 0.0;
  if ( od > v_max )
    od = v_max;
  else if ( od < -v_max )
    od = -v_max;
  double w = omega * fabs(omega) + (od - omega) / (a * tau);
  double plain = od * fabs(od);
  if ( (od > omega && plain > w) || (od < omega && plain < w) )
    w = plain;
  double v = w != 0.0 ? copysign(sqrt(fabs(w)), w) : 0.0;
  return clip(v, v_max);
}

/* A number argument: a float, or anything PyFloat_AsDouble takes. */
static int
num(PyObject *o, double *out)
{ if ( PyFloat_CheckExact(o) )
  { *out = PyFloat_AS_DOUBLE(o);
    return 0;
  }
  double v = PyFloat_AsDouble(o);
  if ( v == -1.0 && PyErr_Occurred() )
    return -1;
  *out = v;
  return 0;
}

/* A tuple of exactly n numbers. */
static int
nums(PyObject *o, double *out, Py_ssize_t n, const char *what)
{ if ( !PyTuple_Check(o) || PyTuple_GET_SIZE(o) != n )
  { PyErr_Format(PyExc_TypeError, "%s must be a tuple of %zd floats", what, n);
    return -1;
  }
  for(Py_ssize_t i = 0; i < n; i++)
  { if ( num(PyTuple_GET_ITEM(o, i), out + i) < 0 )
      return -1;
  }
  return 0;
}

enum
{ A_K, A_RUNDEPTH, A_RUNPOSE, A_GENTLE,
  A_T, A_DEP, A_VVERT, A_DET, A_DED, A_DEW, A_DCOM, A_X, A_Y, A_PSI, A_U, A_V, A_R,
  A_ZCOM, A_ZDOT, A_ZDDOT, A_CUR, A_SHAFTS,
  A_N
};

/* tick(k, run_depth, run_pose, gentle, t, dep, v_vert_prev, de_t, de_d,
        de_w, d_com, X, Y, psi, u, v, r, z_com, zdot_com, zddot_com, cur,
        shafts) -> 14-tuple or None: execution.law.tick_python's arguments
   and result, k the constants' bytes. */
static PyObject *
tick(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{ (void)self;
  if ( nargs != A_N )
  { PyErr_Format(PyExc_TypeError, "tick takes %d arguments, got %zd", A_N, nargs);
    return NULL;
  }
  if ( !PyBytes_Check(args[A_K]) || PyBytes_GET_SIZE(args[A_K]) != K_N * (Py_ssize_t)sizeof(double) )
  { PyErr_Format(PyExc_TypeError, "k must be the bytes of %d doubles", K_N);
    return NULL;
  }
  double k[K_N];
  memcpy(k, PyBytes_AS_STRING(args[A_K]), sizeof k);
  int run_depth, run_pose, gentle;	/* each checked at once: no call runs with an error set */
  if ( (run_depth = PyObject_IsTrue(args[A_RUNDEPTH])) < 0 ||
       (run_pose = PyObject_IsTrue(args[A_RUNPOSE])) < 0 ||
       (gentle = PyObject_IsTrue(args[A_GENTLE])) < 0 )
    return NULL;
  double x[A_R + 1];
  for(int i = A_T; i <= A_R; i++)
  { if ( num(args[i], x + i) < 0 )
      return NULL;
  }
  double zc[3], zd[3], zdd[3], cur[2], om[4];
  if ( nums(args[A_ZCOM], zc, 3, "z_com") < 0 || nums(args[A_ZDOT], zd, 3, "zdot_com") < 0 ||
       nums(args[A_ZDDOT], zdd, 3, "zddot_com") < 0 || nums(args[A_CUR], cur, 2, "cur") < 0 ||
       nums(args[A_SHAFTS], om, 4, "shafts") < 0 )
    return NULL;

  double psi = x[A_PSI];
  if ( run_depth && run_pose && !(isfinite(psi) && isfinite(zc[2] - psi)) )
    Py_RETURN_NONE;			/* Python's math.cos / math.fmod would raise */

  double de[3] = {x[A_DET], x[A_DED], x[A_DEW]};
  if ( isfinite(x[A_DEP]) )
    filter_step(k, de, x[A_T], x[A_DEP], x[A_VVERT]);
  double ctrl[3] = {0.0, 0.0, 0.0}, sig[3] = {0.0, 0.0, 0.0};
  double v_vert = 0.0;
  if ( run_depth )
  { v_vert = depth_control(k, x[A_DCOM], de[1], de[2]);
    if ( run_pose )
      sliding(k, k + (gentle ? K_GAINS_ST : K_GAINS), zc, x[A_X], x[A_Y], psi, x[A_U],
	      x[A_V], x[A_R], zd, zdd, cur[0], cur[1], ctrl, sig);
  }
  double vm = k[K_VMAX], volts[4];
  if ( k[K_HASLAG] != 0.0 && !(ctrl[0] == 0.0 && ctrl[1] == 0.0 && ctrl[2] == 0.0) )
  { double tau = k[K_TAU];
    volts[0] = command_voltage(k[K_A1], om[0], ctrl[0], tau, vm);
    volts[1] = command_voltage(k[K_A2], om[1], ctrl[0], tau, vm);
    volts[2] = command_voltage(k[K_A3], om[2], ctrl[1], tau, vm);
    volts[3] = command_voltage(k[K_A4], om[3], ctrl[2], tau, vm);
  } else
  { volts[0] = volts[1] = clip(signed_sqrt(ctrl[0]), vm);
    volts[2] = clip(signed_sqrt(ctrl[1]), vm);
    volts[3] = clip(signed_sqrt(ctrl[2]), vm);
  }
  double applied[3] = {0.5 * (volts[0] * fabs(volts[0]) + volts[1] * fabs(volts[1])),
		       volts[2] * fabs(volts[2]), volts[3] * fabs(volts[3])};
  double out[14] = {de[0], de[1], de[2], v_vert, sig[0], sig[1], sig[2],
		    volts[0], volts[1], volts[2], volts[3], applied[0], applied[1], applied[2]};
  PyObject *res = PyTuple_New(14);
  if ( res == NULL )
    return NULL;
  for(int i = 0; i < 14; i++)
  { PyObject *f = PyFloat_FromDouble(out[i]);
    if ( f == NULL )
    { Py_DECREF(res);
      return NULL;
    }
    PyTuple_SET_ITEM(res, i, f);
  }
  return res;
}

static PyMethodDef methods[] =
{ { "tick", (PyCFunction)(void(*)(void))tick, METH_FASTCALL,
    "tick(k, run_depth, run_pose, gentle, t, dep, v_vert_prev, de_t, de_d, de_w, d_com, X, Y, "
    "psi, u, v, r, z_com, zdot_com, zddot_com, cur, shafts) -> 14-tuple or None: "
    "execution.law.tick_python, compiled (the same bits)." },
  { NULL, NULL, 0, NULL }
};

static struct PyModuleDef module =
{ PyModuleDef_HEAD_INIT, "_law",
  "The execution level's control law of one tick, compiled (execution/law.py).",
  -1, methods, NULL, NULL, NULL, NULL
};

PyMODINIT_FUNC
PyInit__law(void)
{ return PyModule_Create(&module);
}
