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

    The module also holds the rest of the level's per-message work that is
    compiled, each entry with its Python lines as the reference and
    declining (None) where they must run: sensors_tick, the usual sensors
    tick around the law (the predictor's step, the level's decisions, the
    reply); nav_numbers, a nav's numbers read at once; estimate_reply, the
    estimate's dict.  The switch PHOENIX_EXEC_COMPILED=0 turns all of them
    off (execution.law).
*/

#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>

#include "../common/_capi.h"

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
  double sp = edp + lp * phx_wrap_finite(zc[2] - psi);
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

/* The tick's law (execution.law.tick_python) on numbers: out[14] = (de_t,
   de_d, de_w, v_vert, sigma x y psi, v_ls, v_rs, v_blr, v_slr, the applied
   control vector).  The caller has checked that psi and z_com's psi - psi
   are finite where the pose law runs (else Python raises). */
static void
law(const double *k, int run_depth, int run_pose, int gentle, double t, double dep,
    double v_vert_prev, double de_t, double de_d, double de_w, double d_com, double X, double Y,
    double psi, double u, double v, double r, const double zc[3], const double zd[3],
    const double zdd[3], const double cur[2], const double om[4], double out[14])
{ double de[3] = {de_t, de_d, de_w};
  if ( isfinite(dep) )
    filter_step(k, de, t, dep, v_vert_prev);
  double ctrl[3] = {0.0, 0.0, 0.0}, sig[3] = {0.0, 0.0, 0.0};
  double v_vert = 0.0;
  if ( run_depth )
  { v_vert = depth_control(k, d_com, de[1], de[2]);
    if ( run_pose )
      sliding(k, k + (gentle ? K_GAINS_ST : K_GAINS), zc, X, Y, psi, u, v, r, zd, zdd,
	      cur[0], cur[1], ctrl, sig);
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
  double o[14] = {de[0], de[1], de[2], v_vert, sig[0], sig[1], sig[2],
		  volts[0], volts[1], volts[2], volts[3], applied[0], applied[1], applied[2]};
  memcpy(out, o, sizeof o);
}

/* A tuple of exactly n numbers. */
static int
nums(PyObject *o, double *out, Py_ssize_t n, const char *what)
{ if ( !PyTuple_Check(o) || PyTuple_GET_SIZE(o) != n )
  { PyErr_Format(PyExc_TypeError, "%s must be a tuple of %zd floats", what, n);
    return -1;
  }
  for(Py_ssize_t i = 0; i < n; i++)
  { if ( phx_num(PyTuple_GET_ITEM(o, i), out + i) < 0 )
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
  { if ( phx_num(args[i], x + i) < 0 )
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
  double out[14];
  law(k, run_depth, run_pose, gentle, x[A_T], x[A_DEP], x[A_VVERT], x[A_DET], x[A_DED],
      x[A_DEW], x[A_DCOM], x[A_X], x[A_Y], psi, x[A_U], x[A_V], x[A_R], zc, zd, zdd, cur, om,
      out);
  return phx_float_tuple(out, 14);
}

/* -- The usual sensors tick in one call ---------------------------------

   ExecutionLevel.on_sensors, once its fields are checked, the watchdog has
   run and the gyro reading to use is known, does on every tick without a
   fix to apply: the predictor's step to the tick's time (eqs 4, 5, through
   execution/_predictor.c's record step, the capsule STEP_API), the level's
   decisions (the quiet, holding, station and gentle tests), the law above,
   the control stored in the new record (Predictor.set_control) and the
   ``actuators`` reply.  sensors_tick does all of it, the Python lines of
   on_sensors being the reference (tests/test_law_compiled.py: whole runs
   of a level on this path against one on the Python code, every reply and
   record the same bits).  The two tests that read the level's own lists
   are made when the Python and/or would make them and only then: the
   settle test (ExecutionLevel._settled) here, on the list and limits the
   level binds (settled_now), else called back, and
   _innovations_noise_limited called back; the distance tests
   call Python's math.hypot (its rounding is its own).  It returns None
   before anything has changed wherever the Python lines must run: a value
   of an unexpected type, or the record step declining. */

/* kd: the decisions' constants, doubles in this order (execution.law.LawConstants) */
enum
{ D_CUREST,				/* current_estimation: 1 or 0 */
  D_QSPEED, D_QV,			/* current_quiet_speed_m_s, current_quiet_V */
  D_STRAD, D_STSPEED,			/* kf_station_radius_m, kf_station_speed_m_s */
  D_STMAXCUR,				/* station_lambda_max_current_m_s */
  D_TESTFIXES,				/* station_lambda_test_fixes != 0: 1 or 0 */
  D_HOLDREQ,				/* hold_requires_fix: 1 or 0 */
  D_HIST,				/* history_s */
  D_N
};

/* execution/_predictor.c's STEP_API (the same struct) */
typedef struct
{ int k_n, r_n;
  int r_t, r_x, r_y, r_u, r_v, r_cx, r_cy, r_o1, r_c, r_w1, r_qt, r_dr, r_st;
  PyObject *(*step_record)(PyObject *kb, PyObject *a, PyObject *pt, PyObject *ppsi,
			   PyObject *pr, PyObject *pgrace);
} step_api;

static PyObject *math_hypot;		/* math.hypot */
static PyObject *KEY[25];		/* the reply's keys, in the order of ExecutionLevel's template */
static PyObject *TEMPLATE;		/* a dict of those keys (values None), copied for each reply */
static const char *const KEY_NAMES[25] =
{ "t", "v_ls", "v_rs", "v_blr", "v_slr", "v_vert", "X_hat", "Y_hat", "u_hat", "v_hat",
  "X_com", "Y_com", "psi_com", "surf_x", "surf_y", "surf_psi", "mode", "fault", "P_X", "P_Y",
  "P_u", "P_v", "cX_hat", "cY_hat", "current_on"
};

/* math.hypot(a, b) <= lim, a and b objects: 1, 0, or -1 with an error set */
static int
hypot_within(PyObject *a, PyObject *b, double lim)
{ PyObject *args[2] = {a, b};
  PyObject *h = PyObject_Vectorcall(math_hypot, args, 2, NULL);
  if ( h == NULL )
    return -1;
  double v = PyFloat_AsDouble(h);
  Py_DECREF(h);
  if ( v == -1.0 && PyErr_Occurred() )
    return -1;
  return v <= lim;
}

/* the truth of fn(*args): 1, 0, or -1 with an error set */
static int
called_truth(PyObject *fn, PyObject *arg)
{ PyObject *r = arg != NULL ? PyObject_CallOneArg(fn, arg) : PyObject_CallNoArgs(fn);
  if ( r == NULL )
    return -1;
  int b = PyObject_IsTrue(r);
  Py_DECREF(r);
  return b;
}

/* ExecutionLevel._settled(t) (the position settled on the set-point in
   force, judged on the sonar's fixes), the Python method the reference:
   spec is (the bound method, the level's _settle_fixes list,
   current_settle_fixes, current_settle_window_s, current_settle_spread_m,
   the two as exact doubles), bound by the level when its class's _settled
   is ExecutionLevel's.  Python's max and min of floats are its comparisons
   in its order (a later item replaces the kept one only when greater, or
   less), the same for NaNs; fixes that are not (float, float, float, ...)
   tuples, and a spec that is not that tuple (the method itself), are
   called back.  1, 0, or -1 with an error set. */
static int
settled_now(PyObject *spec, PyObject *pt)
{ PyObject *fx, *pn, *o[3];
  Py_ssize_t n, i;
  long need;
  int overflow;
  double t, window, spread, lo[2], hi[2];

  if ( !PyTuple_CheckExact(spec) )
    return called_truth(spec, pt);
  if ( PyTuple_GET_SIZE(spec) != 5 || !PyList_CheckExact(fx = PyTuple_GET_ITEM(spec, 1)) ||
       !PyLong_CheckExact(pn = PyTuple_GET_ITEM(spec, 2)) || !PyFloat_CheckExact(PyTuple_GET_ITEM(spec, 3)) ||
       !PyFloat_CheckExact(PyTuple_GET_ITEM(spec, 4)) || !PyFloat_CheckExact(pt) )
    goto python;
  need = PyLong_AsLongAndOverflow(pn, &overflow);
  if ( overflow || (need == -1 && PyErr_Occurred()) )
  { PyErr_Clear();
    goto python;
  }
  n = PyList_GET_SIZE(fx);
  if ( n < need )
    return 0;
  if ( n == 0 )				/* none needed (below 1): the Python's IndexError */
    goto python;
  for(i = 0; i < n; i++)		/* (T, X_v, Y_v) floats, as on_nav stores them */
  { PyObject *f = PyList_GET_ITEM(fx, i);
    if ( !PyTuple_CheckExact(f) || PyTuple_GET_SIZE(f) < 3 )
      goto python;
    for(int j = 0; j < 3; j++)
      if ( !PyFloat_CheckExact(o[j] = PyTuple_GET_ITEM(f, j)) )
	goto python;
  }
  t = PyFloat_AS_DOUBLE(pt);
  window = PyFloat_AS_DOUBLE(PyTuple_GET_ITEM(spec, 3));
  spread = PyFloat_AS_DOUBLE(PyTuple_GET_ITEM(spec, 4));
  if ( t - PyFloat_AS_DOUBLE(PyTuple_GET_ITEM(PyList_GET_ITEM(fx, 0), 0)) > window )
    return 0;
  for(i = 0; i < n; i++)
  { PyObject *f = PyList_GET_ITEM(fx, i);
    for(int j = 0; j < 2; j++)
    { double x = PyFloat_AS_DOUBLE(PyTuple_GET_ITEM(f, j + 1));
      if ( i == 0 )
	lo[j] = hi[j] = x;
      else
      { if ( x > hi[j] )
	  hi[j] = x;
	if ( x < lo[j] )
	  lo[j] = x;
      }
    }
  }
  return hi[0] - lo[0] <= spread && hi[1] - lo[1] <= spread;

python:
  return called_truth(PyTuple_GET_ITEM(spec, 0), pt);
}

/* settled(spec, t) -> bool: settled_now, for the tests */
static PyObject *
settled(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{ (void)self;
  if ( nargs != 2 || !PyTuple_CheckExact(args[0]) || PyTuple_GET_SIZE(args[0]) < 1 )
  { PyErr_SetString(PyExc_TypeError, "settled(spec: tuple, t)");
    return NULL;
  }
  int b = settled_now(args[0], args[1]);
  if ( b < 0 )
    return NULL;
  return PyBool_FromLong(b);
}

/* a str equal to an ASCII word (mode), the str checked exact by the caller */
static inline int
is_word(PyObject *s, const char *w)
{ return PyUnicode_CompareWithASCIIString(s, w) == 0;
}

/* a float record item at i, or -1 */
static inline int
item_float(PyObject *rec, int i, double *out)
{ PyObject *o = PyList_GET_ITEM(rec, i);
  if ( !PyFloat_CheckExact(o) )
    return -1;
  *out = PyFloat_AS_DOUBLE(o);
  return 0;
}

/* set a record item to v: the float there rewritten when the record is its
   one holder (a float nothing else can see; execution/_predictor.c, "the
   history's records recycled"), else a new float (the old one released); -1
   on no memory, or with PyList_SetItem's IndexError if the record is no longer
   that long (read without PyList_SetItem's own check otherwise) */
static inline int
set_float(PyObject *rec, int i, double v)
{ PyObject *o;
  if ( i < 0 || i >= PyList_GET_SIZE(rec) )	/* as PyList_SetItem checks it: the record shrank */
  { PyErr_SetString(PyExc_IndexError, "list assignment index out of range");
    return -1;
  }
  o = PyList_GET_ITEM(rec, i);
  if ( o != NULL && PyFloat_CheckExact(o) && Py_REFCNT(o) == 1 )
  { ((PyFloatObject *)o)->ob_fval = v;
    return 0;
  }
  PyObject *f = PyFloat_FromDouble(v);
  if ( f == NULL )
    return -1;
  return PyList_SetItem(rec, i, f);
}

enum
{ S_K, S_KD, S_API, S_HIST, S_KP, S_GRACE, S_SETTLED, S_NOISE,	/* bound once per level */
  S_T, S_PSI, S_R, S_DEP, S_FAULT, S_MODE, S_FIXES, S_HOLDING, S_VOLTS, S_VVERT,
  S_DET, S_DED, S_DEW, S_DCOM, S_ZCOM, S_ZDOT, S_ZDDOT,
  S_N
};

/* sensors_tick(k, kd, api, hist, kp, grace, settled, noise_limited, t, psi, r,
	        dep, fault, mode, fixes, holding, volts, v_vert_prev, de_t, de_d,
	        de_w, d_com, z_com, zdot_com, zddot_com)
   -> (reply, de_t, de_d, de_w, v_vert, volts, ctrl, holding, trim) or None.
   k, kd: the law's and the decisions' constants; api: _predictor's
   STEP_API; hist, kp, grace: the predictor's history list, constants and
   current_quiet_grace_s; settled, noise_limited(): the level's tests
   (settled: settled_now's spec, or the method settled(t));
   then the tick (t, the gyro reading psi, r to use, the depth reading, the
   watchdog's fault) and the level's state (mode, the predictor's fixes, the
   holding latch, the voltages in force, v_vert, the depth filter, the
   set-point).  The result: the reply (a new dict), the depth filter after
   the reading, v_vert, the voltages and the applied control vector (tuples),
   the holding latch after the tick and whether Predictor._trim has work. */
static PyObject *
sensors_tick(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{ (void)self;
  if ( nargs != S_N )
  { PyErr_Format(PyExc_TypeError, "sensors_tick takes %d arguments, got %zd", S_N, nargs);
    return NULL;
  }
  if ( !PyBytes_Check(args[S_K]) || PyBytes_GET_SIZE(args[S_K]) != K_N * (Py_ssize_t)sizeof(double) ||
       !PyBytes_Check(args[S_KD]) || PyBytes_GET_SIZE(args[S_KD]) != D_N * (Py_ssize_t)sizeof(double) )
  { PyErr_Format(PyExc_TypeError, "k, kd must be the bytes of %d and %d doubles", K_N, D_N);
    return NULL;
  }
  const step_api *api = PyCapsule_GetPointer(args[S_API], "execution._predictor.STEP_API");
  if ( api == NULL )
    return NULL;
  PyObject *hist = args[S_HIST], *kp = args[S_KP];
  if ( !PyList_CheckExact(hist) || !PyByteArray_Check(kp) ||
       PyByteArray_GET_SIZE(kp) != api->k_n * (Py_ssize_t)sizeof(double) )
  { PyErr_SetString(PyExc_TypeError, "hist must be a list, kp the predictor's constants");
    return NULL;
  }
  Py_ssize_t n = PyList_GET_SIZE(hist);
  PyObject *mode = args[S_MODE], *fault = args[S_FAULT], *pfixes = args[S_FIXES];
  PyObject *pt = args[S_T], *ppsi = args[S_PSI], *platch = args[S_HOLDING];
  /* what the Python lines take otherwise: decline */
  if ( n < 1 || !PyUnicode_CheckExact(mode) || !PyUnicode_CheckExact(fault) ||
       !PyLong_CheckExact(pfixes) || !PyBool_Check(platch) || !PyFloat_CheckExact(pt) ||
       !PyFloat_CheckExact(ppsi) )
    Py_RETURN_NONE;
  PyObject *a = PyList_GET_ITEM(hist, n - 1);
  if ( !PyList_CheckExact(a) || PyList_GET_SIZE(a) != api->r_n )
    Py_RETURN_NONE;
  double k[K_N], kd[D_N];
  memcpy(k, PyBytes_AS_STRING(args[S_K]), sizeof k);
  memcpy(kd, PyBytes_AS_STRING(args[S_KD]), sizeof kd);
  int overflow;
  long fixes = PyLong_AsLongAndOverflow(pfixes, &overflow);
  if ( fixes == -1 && PyErr_Occurred() )
    return NULL;
  int fixes_pos = overflow > 0 || (overflow == 0 && fixes > 0);
  double t = PyFloat_AS_DOUBLE(pt), psi = PyFloat_AS_DOUBLE(ppsi);
  double dep, vprev, det, ded, dew, dcom, zc[3], zd[3], zdd[3], volts_prev[4], r;
  if ( phx_num(args[S_R], &r) < 0 || phx_num(args[S_DEP], &dep) < 0 || phx_num(args[S_VVERT], &vprev) < 0 ||
       phx_num(args[S_DET], &det) < 0 || phx_num(args[S_DED], &ded) < 0 || phx_num(args[S_DEW], &dew) < 0 ||
       phx_num(args[S_DCOM], &dcom) < 0 || nums(args[S_ZCOM], zc, 3, "z_com") < 0 ||
       nums(args[S_ZDOT], zd, 3, "zdot_com") < 0 || nums(args[S_ZDDOT], zdd, 3, "zddot_com") < 0 ||
       nums(args[S_VOLTS], volts_prev, 4, "volts") < 0 )
    return NULL;

  /* the level's flags that do not depend on the step (on_sensors) */
  int is_hold = is_word(mode, "hold");
  int nofault = PyUnicode_GET_LENGTH(fault) == 0;
  int hold = is_hold && nofault;
  int run_depth = nofault && !is_word(mode, "off");
  int run_pose = run_depth && is_hold && (fixes_pos || kd[D_HOLDREQ] == 0.0);
  if ( run_depth && run_pose && !(isfinite(psi) && isfinite(zc[2] - psi)) )
    Py_RETURN_NONE;			/* the law declines: Python raises there */

  /* Predictor.step: the next record, appended; None: the Python step's */
  PyObject *rec = api->step_record(kp, a, pt, ppsi, args[S_R], args[S_GRACE]);
  if ( rec == NULL || rec == Py_None )
    return rec;
  if ( PyList_Append(hist, rec) < 0 )
  { Py_DECREF(rec);
    return NULL;
  }
  PyObject *res = NULL, *reply = NULL;
  /* Predictor._trim's test: has it work? (a time that is not a float: let it look) */
  n += 1;
  int trim = 0;
  if ( n > 8 )
  { PyObject *old = PyList_GET_ITEM(hist, n / 8);
    double t_old;
    trim = !PyList_CheckExact(old) || PyList_GET_SIZE(old) <= api->r_t ||
	   item_float(old, api->r_t, &t_old) < 0 || t_old < t - kd[D_HIST];
  }
  /* the estimate, the current and the shafts: the record step's floats */
  double X, Y, u, v, cX, cY, om[4];
  if ( item_float(rec, api->r_x, &X) < 0 || item_float(rec, api->r_y, &Y) < 0 ||
       item_float(rec, api->r_u, &u) < 0 || item_float(rec, api->r_v, &v) < 0 ||
       item_float(rec, api->r_cx, &cX) < 0 || item_float(rec, api->r_cy, &cY) < 0 ||
       item_float(rec, api->r_o1, om) < 0 || item_float(rec, api->r_o1 + 1, om + 1) < 0 ||
       item_float(rec, api->r_o1 + 2, om + 2) < 0 || item_float(rec, api->r_o1 + 3, om + 3) < 0 )
  { PyErr_SetString(PyExc_SystemError, "sensors_tick: the record step gave a non-float");
    goto fail;
  }
  PyObject *C = PyList_GET_ITEM(rec, api->r_c);

  /* the quiet tick and the holding latch (on_sensors' slow, holding, quiet) */
  int slow = 0;
  if ( kd[D_CUREST] != 0.0 && hold && fixes_pos && fabs(u) <= kd[D_QSPEED] &&
       fabs(v) <= kd[D_QSPEED] )
  { if ( (slow = settled_now(args[S_SETTLED], pt)) < 0 )
      goto fail;
  }
  int latch = platch == Py_True || slow;
  int holding = latch && kd[D_CUREST] != 0.0 && hold;
  int quiet = slow && fabs(volts_prev[0]) <= kd[D_QV] && fabs(volts_prev[1]) <= kd[D_QV];
  /* the station tick */
  int station = 0;
  if ( hold && fixes_pos && zd[0] == 0.0 && zd[1] == 0.0 && zd[2] == 0.0 &&
       zdd[0] == 0.0 && zdd[1] == 0.0 && zdd[2] == 0.0 )
  { PyObject *dx = PyFloat_FromDouble(X - zc[0]), *dy = PyFloat_FromDouble(Y - zc[1]);
    int near = (dx == NULL || dy == NULL) ? -1 : hypot_within(dx, dy, kd[D_STRAD]);
    Py_XDECREF(dx);
    Py_XDECREF(dy);
    if ( near < 0 )
      goto fail;
    station = near && fabs(u) <= kd[D_STSPEED] && fabs(v) <= kd[D_STSPEED];
  }
  /* the station's gentler slope */
  int gentle = 0;
  if ( run_pose && station )
  { if ( (gentle = hypot_within(PyList_GET_ITEM(rec, api->r_cx), PyList_GET_ITEM(rec, api->r_cy),
				kd[D_STMAXCUR])) < 0 )
      goto fail;
    if ( gentle && kd[D_TESTFIXES] != 0.0 && (gentle = called_truth(args[S_NOISE], NULL)) < 0 )
      goto fail;
  }

  /* the law, then the control in the record (Predictor.set_control) */
  double cur[2] = {holding ? cX : 0.0, holding ? cY : 0.0};
  double out[14];
  law(k, run_depth, run_pose, gentle, t, dep, vprev, det, ded, dew, dcom, X, Y, psi, u, v, r,
      zc, zd, zdd, cur, om, out);
  double v_ls = out[7], v_rs = out[8];
  if ( set_float(rec, api->r_w1, v_ls * fabs(v_ls)) < 0 ||
       set_float(rec, api->r_w1 + 1, v_rs * fabs(v_rs)) < 0 ||
       set_float(rec, api->r_w1 + 2, out[12]) < 0 || set_float(rec, api->r_w1 + 3, out[13]) < 0 )
    goto fail;
  PyObject *flags[3] = {quiet ? Py_True : Py_False, holding ? Py_True : Py_False,
			station ? Py_True : Py_False};
  int at[3] = {api->r_qt, api->r_dr, api->r_st};
  for(int i = 0; i < 3; i++)
  { Py_INCREF(flags[i]);
    PyList_SetItem(rec, at[i], flags[i]);
  }

  /* the reply, in the template's order */
  if ( !PyTuple_CheckExact(C) || PyTuple_GET_SIZE(C) != 16 || !PyTuple_CheckExact(args[S_ZCOM]) )
  { PyErr_SetString(PyExc_SystemError, "sensors_tick: the record step gave no 4 x 4 covariance");
    goto fail;
  }
  PyObject *zt = args[S_ZCOM];
  PyObject *val[25] = {
    pt, NULL, NULL, NULL, NULL, NULL,
    PyList_GET_ITEM(rec, api->r_x), PyList_GET_ITEM(rec, api->r_y),
    PyList_GET_ITEM(rec, api->r_u), PyList_GET_ITEM(rec, api->r_v),
    PyTuple_GET_ITEM(zt, 0), PyTuple_GET_ITEM(zt, 1), PyTuple_GET_ITEM(zt, 2),
    NULL, NULL, NULL, mode, fault,
    PyTuple_GET_ITEM(C, 0), PyTuple_GET_ITEM(C, 5), PyTuple_GET_ITEM(C, 10), PyTuple_GET_ITEM(C, 15),
    PyList_GET_ITEM(rec, api->r_cx), PyList_GET_ITEM(rec, api->r_cy),
    holding ? Py_True : Py_False };
  /* the new numbers: v_ls .. v_slr, v_vert, the surfaces */
  static const int fresh_at[8] = {1, 2, 3, 4, 5, 13, 14, 15};
  const double fresh[8] = {out[7], out[8], out[9], out[10], out[3], out[4], out[5], out[6]};
  PyObject *made[8] = {NULL};
  reply = PyDict_Copy(TEMPLATE);	/* a clone of the keys, then each value replaced */
  if ( reply == NULL )
    goto fail;
  for(int i = 0; i < 8; i++)
  { if ( (made[i] = PyFloat_FromDouble(fresh[i])) == NULL )
      goto fail_made;
    val[fresh_at[i]] = made[i];
  }
  PyObject *on = PyLong_FromLong(holding ? 1 : 0);
  if ( on == NULL )
    goto fail_made;
  val[24] = on;
  for(int i = 0; i < 25; i++)
  { if ( PyDict_SetItem(reply, KEY[i], val[i]) < 0 )
    { Py_DECREF(on);
      goto fail_made;
    }
  }
  Py_DECREF(on);
  for(int i = 0; i < 8; i++)
    Py_DECREF(made[i]);
  /* (reply, de_t, de_d, de_w, v_vert, volts, ctrl, holding, trim) */
  PyObject *volts = PyTuple_New(4), *ctrl = PyTuple_New(3);
  res = PyTuple_New(9);
  if ( volts == NULL || ctrl == NULL || res == NULL )
    goto fail_res;
  PyTuple_SET_ITEM(res, 0, reply);
  reply = NULL;
  PyTuple_SET_ITEM(res, 5, volts);
  PyTuple_SET_ITEM(res, 6, ctrl);
  Py_INCREF(latch ? Py_True : Py_False);
  PyTuple_SET_ITEM(res, 7, latch ? Py_True : Py_False);
  Py_INCREF(trim ? Py_True : Py_False);
  PyTuple_SET_ITEM(res, 8, trim ? Py_True : Py_False);
  for(int i = 0; i < 11; i++)
  { PyObject *f = PyFloat_FromDouble(i < 4 ? out[i] : out[i + 3]);	/* out[0..3], out[7..13] */
    if ( f == NULL )
    { Py_DECREF(res);
      Py_DECREF(rec);
      return NULL;
    }
    if ( i < 4 )
      PyTuple_SET_ITEM(res, 1 + i, f);
    else if ( i < 8 )
      PyTuple_SET_ITEM(volts, i - 4, f);
    else
      PyTuple_SET_ITEM(ctrl, i - 8, f);
  }
  Py_DECREF(rec);
  return res;

fail_res:
  Py_XDECREF(volts);
  Py_XDECREF(ctrl);
  Py_XDECREF(res);
  goto fail;

fail_made:
  for(int i = 0; i < 8; i++)
    Py_XDECREF(made[i]);
fail:
  Py_XDECREF(reply);
  Py_DECREF(rec);
  return NULL;
}

/* -- The nav's numbers read at once --------------------------------------

   ExecutionLevel.on_nav takes eleven numbers from every nav: t, the
   set-point (X_com, Y_com, psi_com), depth_com and the commanded rates and
   accelerations.  nav_numbers(msg) gives them, split as the level keeps
   them, when every one is there, a float and finite (the usual nav); else
   None, and the level's field-by-field checks name what is wrong, as
   they always did. */

static PyObject *NAV_KEY[11];
static const char *const NAV_KEY_NAMES[11] =
{ "t", "X_com", "Y_com", "psi_com", "depth_com", "Xdot_com", "Ydot_com", "psidot_com",
  "Xddot_com", "Yddot_com", "psiddot_com"
};

/* nav_numbers(msg) -> (t, (X_com, Y_com, psi_com), depth_com, (Xdot_com,
   Ydot_com, psidot_com), (Xddot_com, Yddot_com, psiddot_com)) or None, the
   message's own float objects */
static PyObject *
nav_numbers(PyObject *self, PyObject *msg)
{ (void)self;
  if ( !PyDict_CheckExact(msg) )	/* a subclass may look up otherwise */
    Py_RETURN_NONE;
  PyObject *v[11];			/* held: a later lookup may run a key's __eq__ */
  PyObject *res = NULL;
  int n = 0;
  for(; n < 11; n++)
  { PyObject *o = PyDict_GetItemWithError(msg, NAV_KEY[n]);	/* borrowed */
    if ( o == NULL )
    { if ( !PyErr_Occurred() )
	res = Py_NewRef(Py_None);
      goto out;
    }
    if ( !PyFloat_CheckExact(o) || !isfinite(PyFloat_AS_DOUBLE(o)) )
    { res = Py_NewRef(Py_None);
      goto out;
    }
    v[n] = Py_NewRef(o);
  }
  PyObject *z = PyTuple_Pack(3, v[1], v[2], v[3]);
  PyObject *zd = PyTuple_Pack(3, v[5], v[6], v[7]);
  PyObject *zdd = PyTuple_Pack(3, v[8], v[9], v[10]);
  if ( z != NULL && zd != NULL && zdd != NULL )
    res = PyTuple_Pack(5, v[0], z, v[4], zd, zdd);
  Py_XDECREF(z);
  Py_XDECREF(zd);
  Py_XDECREF(zdd);
out:
  while ( n > 0 )
    Py_DECREF(v[--n]);
  return res;
}

/* -- The estimate reply --------------------------------------------------

   ExecutionLevel.estimate's dict (the ``estimate`` message's fields) made
   in one call, the Python method being the reference: the predictor's last
   record gives the estimate, the level its time, gyro reading, depth, fix
   count and fault.  None (the Python method then makes it) before the first
   sensors message, when both the tick's and the wall-clock fault are set
   (the Python joins them), or when a value has an unexpected type. */

static PyObject *EST_TEMPLATE;		/* the estimate's keys, in order (values None) */
static PyObject *EST_KEY[10];
static const char *const EST_KEY_NAMES[10] =
{ "t", "X_hat", "Y_hat", "u_hat", "v_hat", "psi", "r", "depth", "fixes", "fault" };

/* estimate_reply(api, hist, t, psi, r, depth, fixes, fault, wall_fault) -> dict or None:
   t the last sensors time (None before the first: declined), psi and r
   the gyro reading kept (0 where not finite) */
static PyObject *
estimate_reply(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{ (void)self;
  if ( nargs != 9 )
  { PyErr_Format(PyExc_TypeError, "estimate_reply takes 9 arguments, got %zd", nargs);
    return NULL;
  }
  const step_api *api = PyCapsule_GetPointer(args[0], "execution._predictor.STEP_API");
  if ( api == NULL )
    return NULL;
  PyObject *hist = args[1], *pt = args[2], *ppsi = args[3], *pr = args[4];
  PyObject *fault = args[7], *wall = args[8];
  if ( !PyList_CheckExact(hist) || PyList_GET_SIZE(hist) < 1 || pt == Py_None ||
       !PyFloat_CheckExact(ppsi) || !PyFloat_CheckExact(pr) ||
       !PyUnicode_CheckExact(fault) || !PyUnicode_CheckExact(wall) )
    Py_RETURN_NONE;
  /* current_fault: the tick's fault or the wall-clock one (both: Python joins them) */
  int f = PyUnicode_GET_LENGTH(fault) != 0, w = PyUnicode_GET_LENGTH(wall) != 0;
  if ( f && w )
    Py_RETURN_NONE;
  PyObject *rec = PyList_GET_ITEM(hist, PyList_GET_SIZE(hist) - 1);
  if ( !PyList_CheckExact(rec) || PyList_GET_SIZE(rec) != api->r_n )
    Py_RETURN_NONE;
  PyObject *zero = NULL, *val[10];
  val[0] = pt;
  val[1] = PyList_GET_ITEM(rec, api->r_x);
  val[2] = PyList_GET_ITEM(rec, api->r_y);
  val[3] = PyList_GET_ITEM(rec, api->r_u);
  val[4] = PyList_GET_ITEM(rec, api->r_v);
  val[5] = ppsi;
  val[6] = pr;
  val[7] = args[5];
  val[8] = args[6];
  val[9] = f ? fault : wall;
  if ( !isfinite(PyFloat_AS_DOUBLE(ppsi)) || !isfinite(PyFloat_AS_DOUBLE(pr)) )
  { if ( (zero = PyFloat_FromDouble(0.0)) == NULL )
      return NULL;
    if ( !isfinite(PyFloat_AS_DOUBLE(ppsi)) )
      val[5] = zero;
    if ( !isfinite(PyFloat_AS_DOUBLE(pr)) )
      val[6] = zero;
  }
  PyObject *d = PyDict_Copy(EST_TEMPLATE);
  for(int i = 0; d != NULL && i < 10; i++)
  { if ( PyDict_SetItem(d, EST_KEY[i], val[i]) < 0 )
      Py_CLEAR(d);
  }
  Py_XDECREF(zero);
  return d;
}

/* -- The whole usual on_sensors ------------------------------------------

   ExecutionLevel.on_sensors on a usual tick, the Python method being the
   reference: the sensors' numbers checked, the time after the last one,
   the yaw moment in force, the watchdog's tick when it finds no fault
   (execution.watchdog.Watchdog.on_sensors), the predictor's usual-tick test
   (Predictor.usual_tick) and the level's compiled tick (its ``_tick_c``,
   sensors_tick above, or whatever the level holds there).  The level hands
   its state over as arguments and stores what comes back (an attribute
   read or written in Python costs less than a dict lookup in C).
   Everything that takes another path (a field missing or not a float, a
   non-finite reading, a retried or earlier time, real time, the first
   tick, a fault, a pending fix, a value of another type) is decided before
   anything changes, and the call returns None: the Python lines then do
   the whole tick.  When the level's tick declines, nothing has changed
   either (the Python lines ask the clock again).  When it raises, the
   watchdog's and the gyro's state are set first, as the Python lines had
   set them before that call. */

static PyObject *SU_EMPTY;		/* "" */
static PyObject *SU_MSG[4];		/* the sensors' t, psi, r, depth */
static PyObject *SU_ATTR[5];		/* set on the tick's error */
static const char *const SU_ATTR_NAMES[5] =
{ "sensors_wall", "wall_fault", "_same", "_last_gyro", "_gyro_ok" };

enum
{ U_WK, U_MSG, U_TICK, U_CLOCK, U_WD, U_LEVEL, U_LAST_T, U_CTRL, U_ALPHA,
  U_REALTIME, U_STAMP, U_FROZEN, U_SAME, U_LAST_GYRO,
  U_PENDING, U_ENGAGE, U_CINT, U_CSTATE, U_HIST,
  U_MODE, U_FIXES, U_HOLDING, U_VOLTS, U_VVERT, U_DET, U_DED, U_DEW, U_DCOM, U_ZCOM, U_ZDOT, U_ZDDOT,
  U_N
};

/* the sensors' numbers held by sensors_usual released; ret returned */
static PyObject *
su_drop(PyObject **m, PyObject *ret)
{ for(int i = 0; i < 4; i++)
    Py_XDECREF(m[i]);
  return ret;
}

/* sensors_usual(wk, msg, tick, clock, watchdog, level, last_t, ctrl,
		 alpha_psi, realtime, nav_stamp, frozen, same, last_gyro,
		 pending, engage, cint, cstate, hist, mode, fixes, holding,
		 volts, v_vert, de_t, de_d, de_w, d_com, z_com, zdot_com,
		 zddot_com)
   -> (reply copy, reply, t, psi, r, depth, wall, same, last_gyro, gyro_ok,
       de_t, de_d, de_w, v_vert, volts, ctrl, holding, trim) or None.
   wk: the watchdog's nav_timeout_s, gyro_frozen_min_yaw_Nm and
   gyro_frozen_ticks as doubles (bytes); then the message, the level's
   tick and clock, the watchdog and the level (set on the tick's error
   only), the level's, the watchdog's and the predictor's state the Python
   lines read, and the tick's own arguments from the level's state. */
static PyObject *
sensors_usual(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{ (void)self;
  if ( nargs != U_N )
  { PyErr_Format(PyExc_TypeError, "sensors_usual takes %d arguments, got %zd", U_N, nargs);
    return NULL;
  }
  if ( !PyBytes_Check(args[U_WK]) || PyBytes_GET_SIZE(args[U_WK]) != 3 * (Py_ssize_t)sizeof(double) )
  { PyErr_SetString(PyExc_TypeError, "wk must be the bytes of 3 doubles");
    return NULL;
  }
  double wk[3];
  memcpy(wk, PyBytes_AS_STRING(args[U_WK]), sizeof wk);
  PyObject *msg = args[U_MSG];
  if ( !PyDict_CheckExact(msg) )
    Py_RETURN_NONE;
  /* the sensors' numbers: four floats, all finite (a reading that is not
     is a fault: the Python lines) */
  PyObject *m[4] = { NULL, NULL, NULL, NULL };	/* held: a key's __eq__ may change msg */
  for(int i = 0; i < 4; i++)
  { if ( (m[i] = PyDict_GetItemWithError(msg, SU_MSG[i])) == NULL )
      return su_drop(m, PyErr_Occurred() ? NULL : Py_NewRef(Py_None));
    Py_INCREF(m[i]);
    if ( !PyFloat_CheckExact(m[i]) || !isfinite(PyFloat_AS_DOUBLE(m[i])) )
      return su_drop(m, Py_NewRef(Py_None));
  }
  double t = PyFloat_AS_DOUBLE(m[0]), psi = PyFloat_AS_DOUBLE(m[1]), r = PyFloat_AS_DOUBLE(m[2]);
  /* after the last sensors time (a retry or an earlier time: the Python lines) */
  PyObject *last_t = args[U_LAST_T];
  if ( last_t != Py_None && (!PyFloat_CheckExact(last_t) || !(t > PyFloat_AS_DOUBLE(last_t))) )
    return su_drop(m, Py_NewRef(Py_None));
  /* the yaw moment commanded over the interval that ends now */
  PyObject *ctrl = args[U_CTRL], *alpha = args[U_ALPHA];
  if ( !PyFloat_CheckExact(alpha) || !PyTuple_CheckExact(ctrl) || PyTuple_GET_SIZE(ctrl) != 3 ||
       !PyFloat_CheckExact(PyTuple_GET_ITEM(ctrl, 1)) || !PyFloat_CheckExact(PyTuple_GET_ITEM(ctrl, 2)) )
    return su_drop(m, Py_NewRef(Py_None));
  double yaw_prev = PyFloat_AS_DOUBLE(alpha) * (PyFloat_AS_DOUBLE(PyTuple_GET_ITEM(ctrl, 1)) -
						 PyFloat_AS_DOUBLE(PyTuple_GET_ITEM(ctrl, 2)));
  /* the watchdog in lockstep, its nav timer running, not frozen, within the nav timeout */
  PyObject *stamp = args[U_STAMP], *pg = args[U_LAST_GYRO], *psame = args[U_SAME];
  if ( args[U_REALTIME] != Py_False || args[U_FROZEN] != Py_False || !PyFloat_CheckExact(stamp) ||
       !PyLong_CheckExact(psame) || t - PyFloat_AS_DOUBLE(stamp) > wk[0] )
    return su_drop(m, Py_NewRef(Py_None));
  int overflow;
  long same = PyLong_AsLongAndOverflow(psame, &overflow);
  if ( same == -1 && PyErr_Occurred() )
    return su_drop(m, NULL);
  if ( overflow || same < 0 || same > (1L << 30) )
    return su_drop(m, Py_NewRef(Py_None));
  if ( pg != Py_None )
  { if ( !PyTuple_CheckExact(pg) || PyTuple_GET_SIZE(pg) != 2 ||
	 !PyFloat_CheckExact(PyTuple_GET_ITEM(pg, 0)) || !PyFloat_CheckExact(PyTuple_GET_ITEM(pg, 1)) )
      return su_drop(m, Py_NewRef(Py_None));
    same = psi == PyFloat_AS_DOUBLE(PyTuple_GET_ITEM(pg, 0)) &&
	   r == PyFloat_AS_DOUBLE(PyTuple_GET_ITEM(pg, 1)) && fabs(yaw_prev) >= wk[1] ? same + 1 : 0;
  } else
    same = 0;
  if ( (double)same >= wk[2] )
    return su_drop(m, Py_NewRef(Py_None));	/* the gyro frozen: a fault */
  /* Predictor.usual_tick, and the level's compiled tick there */
  PyObject *pend = args[U_PENDING], *hist = args[U_HIST];
  if ( !PyList_CheckExact(pend) || PyList_GET_SIZE(pend) != 0 || args[U_ENGAGE] != Py_False ||
       args[U_CINT] == Py_None || args[U_CSTATE] != Py_False || !PyList_CheckExact(hist) ||
       PyList_GET_SIZE(hist) == 0 || args[U_TICK] == Py_None )
    return su_drop(m, Py_NewRef(Py_None));

  /* from here on the clock and the tick may run Python code */
  PyObject *wall = NULL, *out = NULL, *res = NULL, *nsame = NULL, *g1 = NULL, *g2 = NULL;
  if ( (wall = PyObject_CallNoArgs(args[U_CLOCK])) == NULL ||
       (nsame = PyLong_FromLong(same)) == NULL || (g1 = PyTuple_Pack(2, m[1], m[2])) == NULL ||
       (g2 = PyTuple_Pack(2, m[1], m[2])) == NULL )
    goto done;
  PyObject *targ[17] = {
    m[0], m[1], m[2], m[3], SU_EMPTY, args[U_MODE], args[U_FIXES], args[U_HOLDING], args[U_VOLTS],
    args[U_VVERT], args[U_DET], args[U_DED], args[U_DEW], args[U_DCOM], args[U_ZCOM], args[U_ZDOT],
    args[U_ZDDOT] };
  out = PyObject_Vectorcall(args[U_TICK], targ, 17, NULL);
  if ( out == NULL )
  { /* the state the Python lines had set before the tick */
    PyObject *et, *ev, *tb;
    PyErr_Fetch(&et, &ev, &tb);
    PyObject *wd = args[U_WD];
    if ( PyObject_SetAttr(wd, SU_ATTR[0], wall) < 0 || PyObject_SetAttr(wd, SU_ATTR[1], SU_EMPTY) < 0 ||
	 PyObject_SetAttr(wd, SU_ATTR[2], nsame) < 0 || PyObject_SetAttr(wd, SU_ATTR[3], g1) < 0 ||
	 PyObject_SetAttr(args[U_LEVEL], SU_ATTR[4], g2) < 0 )
    { Py_XDECREF(et);			/* that error, then */
      Py_XDECREF(ev);
      Py_XDECREF(tb);
    } else
      PyErr_Restore(et, ev, tb);
    goto done;
  }
  if ( out == Py_None )
  { res = Py_NewRef(Py_None);		/* declined: nothing changed */
    goto done;
  }
  if ( !PyTuple_CheckExact(out) || PyTuple_GET_SIZE(out) != 9 || !PyDict_CheckExact(PyTuple_GET_ITEM(out, 0)) )
  { PyErr_SetString(PyExc_SystemError, "sensors_usual: the level's tick gave no (reply, ...) 9-tuple");
    goto done;
  }
  PyObject *copy = PyDict_Copy(PyTuple_GET_ITEM(out, 0));
  if ( copy == NULL || (res = PyTuple_New(18)) == NULL )
  { Py_XDECREF(copy);
    goto done;
  }
  PyObject *items[18] = {
    copy, PyTuple_GET_ITEM(out, 0), m[0], m[1], m[2], m[3], wall, nsame, g1, g2,
    PyTuple_GET_ITEM(out, 1), PyTuple_GET_ITEM(out, 2), PyTuple_GET_ITEM(out, 3),
    PyTuple_GET_ITEM(out, 4), PyTuple_GET_ITEM(out, 5), PyTuple_GET_ITEM(out, 6),
    PyTuple_GET_ITEM(out, 7), PyTuple_GET_ITEM(out, 8) };
  for(int i = 0; i < 18; i++)
  { if ( i != 0 )
      Py_INCREF(items[i]);
    PyTuple_SET_ITEM(res, i, items[i]);
  }

done:
  su_drop(m, NULL);
  Py_XDECREF(wall);
  Py_XDECREF(nsame);
  Py_XDECREF(g1);
  Py_XDECREF(g2);
  Py_XDECREF(out);
  return res;
}

static PyMethodDef methods[] =
{ { "tick", (PyCFunction)(void(*)(void))tick, METH_FASTCALL,
    "tick(k, run_depth, run_pose, gentle, t, dep, v_vert_prev, de_t, de_d, de_w, d_com, X, Y, "
    "psi, u, v, r, z_com, zdot_com, zddot_com, cur, shafts) -> 14-tuple or None: "
    "execution.law.tick_python, compiled (the same bits)." },
  { "sensors_tick", (PyCFunction)(void(*)(void))sensors_tick, METH_FASTCALL,
    "sensors_tick(k, kd, api, hist, kp, grace, settled, noise_limited, t, psi, r, dep, fault, "
    "mode, fixes, holding, volts, v_vert_prev, de_t, de_d, de_w, d_com, z_com, zdot_com, "
    "zddot_com) -> (reply, de_t, de_d, de_w, v_vert, volts, ctrl, holding, trim) or None: "
    "ExecutionLevel.on_sensors' usual tick after its checks and watchdog, compiled." },
  { "estimate_reply", (PyCFunction)(void(*)(void))estimate_reply, METH_FASTCALL,
    "estimate_reply(api, hist, t, psi, r, depth, fixes, fault, wall_fault) -> dict or None: "
    "ExecutionLevel.estimate's fields, compiled." },
  { "sensors_usual", (PyCFunction)(void(*)(void))sensors_usual, METH_FASTCALL,
    "sensors_usual(wk, msg, tick, clock, watchdog, level, last_t, ctrl, alpha_psi, realtime, "
    "nav_stamp, frozen, same, last_gyro, pending, engage, cint, cstate, hist, mode, fixes, "
    "holding, volts, v_vert, de_t, de_d, de_w, d_com, z_com, zdot_com, zddot_com) -> (reply "
    "copy, reply, t, psi, r, depth, wall, same, last_gyro, gyro_ok, de_t, de_d, de_w, v_vert, "
    "volts, ctrl, holding, trim) or None: ExecutionLevel.on_sensors' whole usual tick, its "
    "watchdog's check included, compiled." },
  { "settled", (PyCFunction)(void(*)(void))settled, METH_FASTCALL,
    "settled(spec, t) -> bool: ExecutionLevel._settled(t) as sensors_tick makes it, spec (method, "
    "fixes, current_settle_fixes, window_s, spread_m) or (method,)." },
  { "nav_numbers", (PyCFunction)nav_numbers, METH_O,
    "nav_numbers(msg) -> (t, z_com, depth_com, zdot_com, zddot_com) or None: a nav's numbers "
    "when all are there, floats and finite (ExecutionLevel.on_nav)." },
  { NULL, NULL, 0, NULL }
};

static struct PyModuleDef module =
{ PyModuleDef_HEAD_INIT, "_law",
  "The execution level's control law of one tick, compiled (execution/law.py).",
  -1, methods, NULL, NULL, NULL, NULL
};

PyMODINIT_FUNC
PyInit__law(void)
{ for(int i = 0; i < 25; i++)
  { if ( KEY[i] == NULL && (KEY[i] = PyUnicode_InternFromString(KEY_NAMES[i])) == NULL )
      return NULL;
  }
  if ( TEMPLATE == NULL )
  { PyObject *d = PyDict_New();
    for(int i = 0; d != NULL && i < 25; i++)
    { if ( PyDict_SetItem(d, KEY[i], Py_None) < 0 )
	Py_CLEAR(d);
    }
    if ( d == NULL )
      return NULL;
    TEMPLATE = d;
  }
  if ( EST_TEMPLATE == NULL )
  { PyObject *d = PyDict_New();
    for(int i = 0; d != NULL && i < 10; i++)
    { if ( (EST_KEY[i] = PyUnicode_InternFromString(EST_KEY_NAMES[i])) == NULL ||
	   PyDict_SetItem(d, EST_KEY[i], Py_None) < 0 )
	Py_CLEAR(d);
    }
    if ( d == NULL )
      return NULL;
    EST_TEMPLATE = d;
  }
  for(int i = 0; i < 11; i++)
  { if ( NAV_KEY[i] == NULL && (NAV_KEY[i] = PyUnicode_InternFromString(NAV_KEY_NAMES[i])) == NULL )
      return NULL;
  }
  for(int i = 0; i < 4; i++)
  { static const char *const names[4] = { "t", "psi", "r", "depth" };
    if ( SU_MSG[i] == NULL && (SU_MSG[i] = PyUnicode_InternFromString(names[i])) == NULL )
      return NULL;
  }
  for(int i = 0; i < 5; i++)
  { if ( SU_ATTR[i] == NULL && (SU_ATTR[i] = PyUnicode_InternFromString(SU_ATTR_NAMES[i])) == NULL )
      return NULL;
  }
  if ( SU_EMPTY == NULL && (SU_EMPTY = PyUnicode_FromStringAndSize("", 0)) == NULL )
    return NULL;
  if ( math_hypot == NULL )
  { PyObject *math = PyImport_ImportModule("math");
    if ( math == NULL )
      return NULL;
    math_hypot = PyObject_GetAttrString(math, "hypot");
    Py_DECREF(math);
    if ( math_hypot == NULL )
      return NULL;
  }
  return PyModule_Create(&module);
}
