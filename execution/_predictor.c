/*  execution/_predictor.c: the execution predictor's per-tick work, compiled.

    One call carries the estimate over one interval [t0, t1] of a tick: the
    RK4 integration of eqs 4 and 5 with the shaft lag (execution.predictor.
    advance), the model variance's growth, and the covariance propagation
    Phi C Phi^T + Q (execution.predictor.propagate_cov) with the tick's
    process noise.  It is what execution.predictor.Predictor._adv does when
    the covariance is the 4 x 4 one (no kf_force_bias / kf_lag_gain state);
    the Python code stays the reference, and execution/predictor_c.py is the
    ctypes wrapper.

    Plain C on arrays of doubles. execution/predictor_c.py loads the library
    with ctypes to check its layout (phoenix_predictor_layout) and then calls
    the interval through the module entry `adv` at the end of this file (a
    CPython extension function: the arguments read straight from the Python
    objects, no packing), or through phoenix_predictor_adv when the library
    has no such entry.
    The result is meant to be bit-for-bit the Python one
    (tests/test_predictor_compiled.py checks it on random and hand-built
    intervals):

      - every expression is the Python one with the same parenthesisation
        and the same order of operations (C and Python both evaluate
        a * b * c as (a * b) * c, and Python's abs, max, math.cos, sin, exp,
        sqrt, copysign and ceil are fabs, the comparisons below and the C
        library's functions);
      - the build (Makefile) passes -O2 -fno-fast-math -ffp-contract=off,
        so no multiply-add is fused and nothing is reassociated; x86-64 does
        double arithmetic in SSE2 registers (no x87 extended precision).

    Where Python would raise (math.cos of an infinity, math.ceil of a NaN)
    or where a non-finite number appears, the function returns a non-zero
    code and writes nothing usable: the wrapper then runs the Python
    reference, which behaves as it always did.
*/

#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <string.h>

#include "../common/_capi.h"
#include "../common/_pymath.h"

/* k: the constants (execution/predictor_c.py packs them once per predictor) */
enum
{ K_MX, K_MY, K_BX, K_BY, K_AX, K_AY,		/* VehicleParams: M_x, M_y, b_x, b_y, alpha_x, alpha_y */
  K_A1, K_A2, K_A3, K_A4, K_HASLAG,		/* lag coefficients (ls, rs, blr, slr), 1/(V s); lag on */
  K_SUB,					/* predictor_substeps */
  K_VARRATE,					/* model variance rate, m^2/s (0 unless 'variance') */
  K_Q, K_QP, K_QST, K_QPST, K_QF,		/* kf_accel, kf_pos, kf_station_accel, _pos, kf_thrust_accel_s */
  K_SHAFTMAX,					/* largest h * shaft rate per RK4 step */
  K_N
};

/* in: the state at t0 and the tick's inputs */
enum
{ I_X, I_Y, I_U, I_V, I_P, I_CX, I_CY,		/* cX, cY: the current, or 0 over a tick without drift */
  I_O1, I_O2, I_O3, I_O4,
  I_C,						/* 16: covariance of (X, Y, u, v), row-major */
  I_W1 = I_C + 16, I_W2, I_W3, I_W4,		/* applied V|V| (ls, rs, blr, slr) */
  I_T0, I_T1, I_TA, I_PSIA, I_KPSI,		/* interval; heading model psia + kpsi (s - ta) */
  I_BU, I_BV,					/* body acceleration bias of eq 4 (bu su, bv sv), m/s^2 */
  I_STATION,					/* 1: a station tick */
  I_N
};

/* out: the state at t1 */
enum
{ O_X, O_Y, O_U, O_V, O_P, O_O1, O_O2, O_O3, O_O4, O_C, O_N = O_C + 16 };

/* Python's max(a, b) on floats: a unless b > a. */
static inline double
pymax(double a, double b)
{ return b > a ? b : a;
}

/* execution.lag.steady_omega: sgn(w) sqrt|w|, 0 at 0. */
static inline double
steady_omega(double w)
{ return w != 0.0 ? copysign(sqrt(fabs(w)), w) : 0.0;
}

/* execution.predictor.advance; returns 0, or 1 when Python's would raise
   (the step count of a NaN or an unbounded rate). */
static int
advance(const double *k, double *X_, double *Y_, double *u_, double *v_,
	double om[4], const double w[4], double t0, double t1, double ta,
	double psia, double kpsi, double cX, double cY, double bu, double bv)
{ double span = t1 - t0;
  double X = *X_, Y = *Y_, u = *u_, v = *v_;
  double Mx = k[K_MX], My = k[K_MY], bx = k[K_BX], by = k[K_BY];
  double ax2 = k[K_AX], ay = k[K_AY];
  long n;

  if ( span <= 0.0 )			/* nothing moves */
    return 0;
  if ( k[K_HASLAG] == 0.0 )
  { /* eq 6: thrust alpha V|V| at once; the shafts sit at their steady value */
    double tx = ax2 * (w[0] + w[1]) + Mx * bu;
    double ty = ay * (w[2] + w[3]) + My * bv;
    n = (long)k[K_SUB];
    double h = span / (double)n;
    double hh = 0.5 * h;
    double h6 = h / 6.0;
    for(long i = 0; i < n; i++)
    { double s0 = t0 + (double)i * h;
      double p1 = psia + kpsi * (s0 - ta);
      double p2 = p1 + kpsi * hh;
      double p4 = p1 + kpsi * h;
      double c1 = cos(p1), s1 = sin(p1);
      double c2 = cos(p2), s2 = sin(p2);
      double c4 = cos(p4), s4 = sin(p4);
      double k1u = (tx - bx * u * fabs(u)) / Mx;
      double k1v = (ty - by * v * fabs(v)) / My;
      double k1X = c1 * u - s1 * v;
      double k1Y = s1 * u + c1 * v;
      double u2 = u + hh * k1u;
      double v2 = v + hh * k1v;
      double k2u = (tx - bx * u2 * fabs(u2)) / Mx;
      double k2v = (ty - by * v2 * fabs(v2)) / My;
      double k2X = c2 * u2 - s2 * v2;
      double k2Y = s2 * u2 + c2 * v2;
      double u3 = u + hh * k2u;
      double v3 = v + hh * k2v;
      double k3u = (tx - bx * u3 * fabs(u3)) / Mx;
      double k3v = (ty - by * v3 * fabs(v3)) / My;
      double k3X = c2 * u3 - s2 * v3;
      double k3Y = s2 * u3 + c2 * v3;
      double u4 = u + h * k3u;
      double v4 = v + h * k3v;
      double k4u = (tx - bx * u4 * fabs(u4)) / Mx;
      double k4v = (ty - by * v4 * fabs(v4)) / My;
      double k4X = c4 * u4 - s4 * v4;
      double k4Y = s4 * u4 + c4 * v4;
      X += h6 * (k1X + 2.0 * (k2X + k3X) + k4X);
      Y += h6 * (k1Y + 2.0 * (k2Y + k3Y) + k4Y);
      u += h6 * (k1u + 2.0 * (k2u + k3u) + k4u);
      v += h6 * (k1v + 2.0 * (k2v + k3v) + k4v);
    }
    for(int i = 0; i < 4; i++)
      om[i] = steady_omega(w[i]);
  } else
  { /* with the lag: RK4 on (X, Y, u, v, O1..O4) */
    double a1 = k[K_A1], a2 = k[K_A2], a3 = k[K_A3], a4 = k[K_A4];
    double w1 = w[0], w2 = w[1], w3 = w[2], w4 = w[3];
    double o1 = om[0], o2 = om[1], o3 = om[2], o4 = om[3];
    double lag[4] = {a1, a2, a3, a4};
    double rate = 0.0;

    for(int i = 0; i < 4; i++)
    { double ri = 2.0 * lag[i] * pymax(fabs(om[i]), sqrt(fabs(w[i])));
      rate = i == 0 ? ri : pymax(rate, ri);
    }
    double steps = ceil(span * rate / k[K_SHAFTMAX]);
    if ( !(steps < 1e9) )		/* NaN (Python raises), or too many to be a tick */
      return 1;
    n = (long)pymax(k[K_SUB], steps);
    double h = span / (double)n;
    double hh = 0.5 * h;
    double h6 = h / 6.0;
    for(long i = 0; i < n; i++)
    { double s0 = t0 + (double)i * h;
      double p1 = psia + kpsi * (s0 - ta);
      double p2 = p1 + kpsi * hh;
      double p4 = p1 + kpsi * h;
      double c1 = cos(p1), s1 = sin(p1);
      double c2 = cos(p2), s2 = sin(p2);
      double c4 = cos(p4), s4 = sin(p4);
      double q1, q2, q3, q4;
      /* stage 1 */
      double k1X = c1 * u - s1 * v;
      double k1Y = s1 * u + c1 * v;
      double k1u = (ax2 * (o1 * fabs(o1) + o2 * fabs(o2)) - bx * u * fabs(u)) / Mx + bu;
      double k1v = (ay * (o3 * fabs(o3) + o4 * fabs(o4)) - by * v * fabs(v)) / My + bv;
      double k11 = a1 * (w1 - o1 * fabs(o1));
      double k12 = a2 * (w2 - o2 * fabs(o2));
      double k13 = a3 * (w3 - o3 * fabs(o3));
      double k14 = a4 * (w4 - o4 * fabs(o4));
      /* stage 2 */
      double u2 = u + hh * k1u, v2 = v + hh * k1v;
      q1 = o1 + hh * k11; q2 = o2 + hh * k12; q3 = o3 + hh * k13; q4 = o4 + hh * k14;
      double k2X = c2 * u2 - s2 * v2;
      double k2Y = s2 * u2 + c2 * v2;
      double k2u = (ax2 * (q1 * fabs(q1) + q2 * fabs(q2)) - bx * u2 * fabs(u2)) / Mx + bu;
      double k2v = (ay * (q3 * fabs(q3) + q4 * fabs(q4)) - by * v2 * fabs(v2)) / My + bv;
      double k21 = a1 * (w1 - q1 * fabs(q1));
      double k22 = a2 * (w2 - q2 * fabs(q2));
      double k23 = a3 * (w3 - q3 * fabs(q3));
      double k24 = a4 * (w4 - q4 * fabs(q4));
      /* stage 3 */
      double u3 = u + hh * k2u, v3 = v + hh * k2v;
      q1 = o1 + hh * k21; q2 = o2 + hh * k22; q3 = o3 + hh * k23; q4 = o4 + hh * k24;
      double k3X = c2 * u3 - s2 * v3;
      double k3Y = s2 * u3 + c2 * v3;
      double k3u = (ax2 * (q1 * fabs(q1) + q2 * fabs(q2)) - bx * u3 * fabs(u3)) / Mx + bu;
      double k3v = (ay * (q3 * fabs(q3) + q4 * fabs(q4)) - by * v3 * fabs(v3)) / My + bv;
      double k31 = a1 * (w1 - q1 * fabs(q1));
      double k32 = a2 * (w2 - q2 * fabs(q2));
      double k33 = a3 * (w3 - q3 * fabs(q3));
      double k34 = a4 * (w4 - q4 * fabs(q4));
      /* stage 4 */
      double u4 = u + h * k3u, v4 = v + h * k3v;
      q1 = o1 + h * k31; q2 = o2 + h * k32; q3 = o3 + h * k33; q4 = o4 + h * k34;
      double k4X = c4 * u4 - s4 * v4;
      double k4Y = s4 * u4 + c4 * v4;
      double k4u = (ax2 * (q1 * fabs(q1) + q2 * fabs(q2)) - bx * u4 * fabs(u4)) / Mx + bu;
      double k4v = (ay * (q3 * fabs(q3) + q4 * fabs(q4)) - by * v4 * fabs(v4)) / My + bv;
      double k41 = a1 * (w1 - q1 * fabs(q1));
      double k42 = a2 * (w2 - q2 * fabs(q2));
      double k43 = a3 * (w3 - q3 * fabs(q3));
      double k44 = a4 * (w4 - q4 * fabs(q4));
      X += h6 * (k1X + 2.0 * (k2X + k3X) + k4X);
      Y += h6 * (k1Y + 2.0 * (k2Y + k3Y) + k4Y);
      u += h6 * (k1u + 2.0 * (k2u + k3u) + k4u);
      v += h6 * (k1v + 2.0 * (k2v + k3v) + k4v);
      o1 += h6 * (k11 + 2.0 * (k21 + k31) + k41);
      o2 += h6 * (k12 + 2.0 * (k22 + k32) + k42);
      o3 += h6 * (k13 + 2.0 * (k23 + k33) + k43);
      o4 += h6 * (k14 + 2.0 * (k24 + k34) + k44);
    }
    om[0] = o1; om[1] = o2; om[2] = o3; om[3] = o4;
  }
  *X_ = X + cX * span;
  *Y_ = Y + cY * span;
  *u_ = u;
  *v_ = v;
  return 0;
}

/* execution.predictor.propagate_cov: Phi C Phi^T + Q over h into out. */
static void
propagate_cov(const double *k, const double *C, double u, double v,
	      double psi, double h, double q, double qp, double *out)
{ if ( h <= 0.0 )				/* unchanged */
  { memcpy(out, C, 16 * sizeof(double));
    return;
  }
  double du = -2.0 * k[K_BX] * fabs(u) / k[K_MX];
  double dv = -2.0 * k[K_BY] * fabs(v) / k[K_MY];
  double Du = exp(du * h);
  double Dv = exp(dv * h);
  double gu = du != 0.0 ? (Du - 1.0) / du : h;
  double gv = dv != 0.0 ? (Dv - 1.0) / dv : h;
  double c = cos(psi), s = sin(psi);
  double a00 = C[0], a01 = C[1], a11 = C[5];
  double b00 = C[2], b01 = C[3], b10 = C[6], b11 = C[7];
  double e00 = C[10], e01 = C[11], e11 = C[15];
  double g00 = c * gu, g01 = -s * gv, g10 = s * gu, g11 = c * gv;
  /* G E */
  double ge00 = g00 * e00 + g01 * e01;
  double ge01 = g00 * e01 + g01 * e11;
  double ge10 = g10 * e00 + g11 * e01;
  double ge11 = g10 * e01 + g11 * e11;
  /* G B^T */
  double gb00 = g00 * b00 + g01 * b01;
  double gb01 = g00 * b10 + g01 * b11;
  double gb10 = g10 * b00 + g11 * b01;
  double gb11 = g10 * b10 + g11 * b11;
  double qpp = q * h * h * h / 3.0 + qp * h;
  double qpv = 0.5 * q * h * h;
  double qvv = q * h;
  /* C_pp' = A + G B^T + B G^T + G E G^T + Q_pp */
  double p00 = a00 + 2.0 * gb00 + ge00 * g00 + ge01 * g01 + qpp;
  double p01 = a01 + gb01 + gb10 + ge00 * g10 + ge01 * g11;
  double p11 = a11 + 2.0 * gb11 + ge10 * g10 + ge11 * g11 + qpp;
  /* C_pv' = (B + G E) D + Q_pv */
  double v00 = (b00 + ge00) * Du + qpv * c;
  double v01 = (b01 + ge01) * Dv - qpv * s;
  double v10 = (b10 + ge10) * Du + qpv * s;
  double v11 = (b11 + ge11) * Dv + qpv * c;
  /* C_vv' = D E D + Q_vv */
  double w00 = Du * Du * e00 + qvv;
  double w01 = Du * Dv * e01;
  double w11 = Dv * Dv * e11 + qvv;

  out[0] = p00;  out[1] = p01;  out[2] = v00;  out[3] = v01;
  out[4] = p01;  out[5] = p11;  out[6] = v10;  out[7] = v11;
  out[8] = v00;  out[9] = v10;  out[10] = w00; out[11] = w01;
  out[12] = v01; out[13] = v11; out[14] = w01; out[15] = w11;
}

/* The interval's state change (Predictor._adv without the augmented
   covariance): in[I_N] -> out[O_N].  Returns 0 on success; 1 when the
   Python reference must do it (it would raise, or a number is not finite). */
int
phoenix_predictor_adv(const double *k, const double *in, double *out)
{ for(int i = 0; i < I_N; i++)
  { if ( i != I_P && !isfinite(in[i]) )
      return 1;
  }
  double X = in[I_X], Y = in[I_Y], u = in[I_U], v = in[I_V];
  double om[4] = {in[I_O1], in[I_O2], in[I_O3], in[I_O4]};
  double t0 = in[I_T0], t1 = in[I_T1], ta = in[I_TA], psia = in[I_PSIA], kpsi = in[I_KPSI];
  double o1 = in[I_O1], o2 = in[I_O2], o3 = in[I_O3], o4 = in[I_O4];

  if ( advance(k, &X, &Y, &u, &v, om, in + I_W1, t0, t1, ta, psia, kpsi,
	       in[I_CX], in[I_CY], in[I_BU], in[I_BV]) != 0 )
    return 1;
  double span = t1 - t0;
  double P = in[I_P];
  if ( P != INFINITY )
    P += k[K_VARRATE] * span;
  /* linearised about the mid-interval heading and the mean rates */
  double psi_m = psia + kpsi * (0.5 * (t0 + t1) - ta);
  double qa, qd;
  if ( in[I_STATION] != 0.0 )
  { qa = k[K_QST];
    qd = k[K_QPST];
  } else
  { qa = k[K_Q];
    qd = k[K_QP];
    if ( k[K_QF] != 0.0 )
    { /* the force error grows with the modelled thrust accelerations */
      double ax = k[K_AX] * (o1 * fabs(o1) + o2 * fabs(o2)) / k[K_MX];
      double ay = k[K_AY] * (o3 * fabs(o3) + o4 * fabs(o4)) / k[K_MY];
      qa += k[K_QF] * (ax * ax + ay * ay);
    }
  }
  propagate_cov(k, in + I_C, 0.5 * (in[I_U] + u), 0.5 * (in[I_V] + v),
		psi_m, span, qa, qd, out + O_C);
  out[O_X] = X; out[O_Y] = Y; out[O_U] = u; out[O_V] = v; out[O_P] = P;
  out[O_O1] = om[0]; out[O_O2] = om[1]; out[O_O3] = om[2]; out[O_O4] = om[3];
  for(int i = 0; i < O_N; i++)
  { if ( i != O_P && !isfinite(out[i]) )
      return 1;
  }
  return 0;
}

/* The layout sizes, so the wrapper can check it was built for this file. */
int phoenix_predictor_layout(int which)
{ return which == 0 ? K_N : which == 1 ? I_N : which == 2 ? O_N : -1;
}

/* The Python entry: adv(k, X, Y, u, v, P, cX, cY, o1, o2, o3, o4, C, w1, w2,
   w3, w4, t0, t1, ta, psia, kpsi, bu, bv, station) -> 25-tuple or None, the
   arguments and result of execution.predictor_c.Interval.run with k the
   constants (a bytearray of K_N doubles). */
static PyObject *
py_adv(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{ (void)self;
  if ( nargs != 25 )
  { PyErr_Format(PyExc_TypeError, "adv takes 25 arguments, got %zd", nargs);
    return NULL;
  }
  if ( !PyByteArray_Check(args[0]) ||
       PyByteArray_GET_SIZE(args[0]) != K_N * (Py_ssize_t)sizeof(double) )
  { PyErr_Format(PyExc_TypeError, "k must be a bytearray of %d doubles", K_N);
    return NULL;
  }
  double k[K_N], in[I_N], out[O_N];
  memcpy(k, PyByteArray_AS_STRING(args[0]), sizeof k);
  /* X .. o4 (11 numbers), C (16), w1 .. bv (11), station: in the order of I_* */
  for(int i = 0; i < I_C; i++)
  { if ( phx_num(args[1 + i], in + i) < 0 )
      return NULL;
  }
  PyObject *C = args[1 + I_C];
  if ( !PyTuple_Check(C) || PyTuple_GET_SIZE(C) != 16 )
  { PyErr_SetString(PyExc_TypeError, "C must be a tuple of 16 floats");
    return NULL;
  }
  for(int i = 0; i < 16; i++)
  { if ( phx_num(PyTuple_GET_ITEM(C, i), in + I_C + i) < 0 )
      return NULL;
  }
  for(int i = I_W1; i < I_STATION; i++)
  { if ( phx_num(args[i - 14], in + i) < 0 )
      return NULL;
  }
  int st = PyObject_IsTrue(args[24]);
  if ( st < 0 )
    return NULL;
  in[I_STATION] = st ? 1.0 : 0.0;
  if ( phoenix_predictor_adv(k, in, out) != 0 )
    Py_RETURN_NONE;
  PyObject *res = PyTuple_New(O_N);
  if ( res == NULL )
    return NULL;
  for(int i = 0; i < O_N; i++)
  { PyObject *f = PyFloat_FromDouble(out[i]);
    if ( f == NULL )
    { Py_DECREF(res);
      return NULL;
    }
    PyTuple_SET_ITEM(res, i, f);
  }
  return res;
}

/* The layout of execution.predictor's history record (its _T .. _ST). */
enum
{ R_T, R_X, R_Y, R_U, R_V, R_P, R_CX, R_CY, R_TF, R_Q, R_O1, R_O2, R_O3, R_O4, R_C,
  R_JX, R_JY, R_BU, R_BV, R_CA, R_W1, R_W2, R_W3, R_W4, R_PSI, R_R, R_QT, R_DR, R_ST,
  R_N
};

/* A record's float at i, or -1 when it is not a float (the caller declines). */
static inline int
rec_float(PyObject *rec, int i, double *out)
{ PyObject *o = PyList_GET_ITEM(rec, i);
  if ( !PyFloat_CheckExact(o) )
    return -1;
  *out = PyFloat_AS_DOUBLE(o);
  return 0;
}

/* The Python entry step(k, a, t, psi, r, grace) -> the next record or None:
   execution.predictor.Predictor.step on a tick with no fix to apply, from
   the last record a (a list of R_N items, its covariance 4 x 4: a[R_CA] is
   None) to the new record at t with the gyro reading (psi, r), what
   Predictor._adv and step build in Python.  None (the Python code then
   does the tick, and raises where it raises) when t is not after a's time,
   an item is not a float, the state is augmented, or the interval
   declines. */
/* The next state from the last record a (a list of R_N, checked by the
   caller, its covariance 4 x 4) to time t with the gyro heading psi:
   Predictor._adv over [a's t, t] as Predictor.step and _replay_fix call it
   on a tick without a fix.  out: the interval's numbers (O_*); *qflag: the
   quiet flag, a borrowed bool.  Returns 0, or 1 where the Python code must
   do it (t not after a's time, an item not a float or a flag not a bool, the
   interval declining). */
static int
record_advance(const double *k, PyObject *a, double t, double psi, double grace,
	       double out[O_N], PyObject **qflag)
{ double in[I_N], t0, psia, tf;
  if ( PyList_GET_ITEM(a, R_CA) != Py_None )
    return 1;
  if ( rec_float(a, R_T, &t0) < 0 || rec_float(a, R_PSI, &psia) < 0 ||
       rec_float(a, R_TF, &tf) < 0 || !(t > t0) )
    return 1;
  /* the flags are the bools the level writes; anything else (whose __bool__
     could change the record under us) is the Python step's */
  PyObject *pdr = PyList_GET_ITEM(a, R_DR), *pst = PyList_GET_ITEM(a, R_ST);
  if ( !PyBool_Check(pdr) || !PyBool_Check(pst) ||
       !PyBool_Check(PyList_GET_ITEM(a, R_Q)) || !PyBool_Check(PyList_GET_ITEM(a, R_QT)) )
    return 1;
  int drift = pdr == Py_True;
  int station = pst == Py_True;
  static const int from[] = {R_X, R_Y, R_U, R_V, R_P, R_CX, R_CY, R_O1, R_O2, R_O3, R_O4};
  for(int i = 0; i < 11; i++)
  { if ( rec_float(a, from[i], in + i) < 0 )
      return 1;
  }
  if ( !drift )				/* the current enters eq 5 only on drift ticks */
    in[I_CX] = in[I_CY] = 0.0;
  PyObject *C = PyList_GET_ITEM(a, R_C);
  if ( !PyTuple_CheckExact(C) || PyTuple_GET_SIZE(C) != 16 )
    return 1;
  for(int i = 0; i < 16; i++)
  { PyObject *o = PyTuple_GET_ITEM(C, i);
    if ( !PyFloat_CheckExact(o) )
      return 1;
    in[I_C + i] = PyFloat_AS_DOUBLE(o);
  }
  if ( rec_float(a, R_W1, in + I_W1) < 0 || rec_float(a, R_W2, in + I_W2) < 0 ||
       rec_float(a, R_W3, in + I_W3) < 0 || rec_float(a, R_W4, in + I_W4) < 0 ||
       rec_float(a, R_BU, in + I_BU) < 0 || rec_float(a, R_BV, in + I_BV) < 0 )
    return 1;
  in[I_T0] = t0;
  in[I_T1] = t;
  in[I_TA] = t0;
  in[I_PSIA] = psia;
  in[I_KPSI] = phx_wrap_finite(psi - psia) / (t - t0);
  in[I_STATION] = station ? 1.0 : 0.0;
  if ( phoenix_predictor_adv(k, in, out) != 0 )
    return 1;

  /* the quiet flag: q and (quiet or t1 <= t0 or t1 - tf <= grace), Python's
     and/or (the operand objects themselves) */
  PyObject *q = PyList_GET_ITEM(a, R_Q), *qt = PyList_GET_ITEM(a, R_QT);
  int tq = q == Py_True, tqt = qt == Py_True;	/* bools, checked above */
  if ( !tq )
    *qflag = q;
  else if ( tqt )
    *qflag = qt;
  else
    *qflag = (t <= t0 || t - tf <= grace) ? Py_True : Py_False;
  return 0;
}


/* The n exact floats of a tuple t of length n into v; 0, or -1 (no error
   set) when t is not such a tuple. */
static int
float_tuple(PyObject *t, int n, double *v)
{ if ( !PyTuple_CheckExact(t) || PyTuple_GET_SIZE(t) != n )
    return -1;
  for(int i = 0; i < n; i++)
  { PyObject *o = PyTuple_GET_ITEM(t, i);
    if ( !PyFloat_CheckExact(o) )
      return -1;
    v[i] = PyFloat_AS_DOUBLE(o);
  }
  return 0;
}

/* ---- the history's records recycled (Predictor._trim, the record step) ----

   Predictor._trim drops about 43 records of the 30 s history at once, every
   4.4 s of a run; freeing them (a list, 25 floats and a 16-tuple of floats
   each) was nearly all of a trim's cost.  `trim` (below) takes the dropped
   records off the history as `del hist[:n]` does and keeps up to POOL_MAX of them
   here; the record step (step_record) then builds its next record in a kept
   list instead of a new one, and every float it writes goes into a float
   object of that list that nothing else holds.  The history is the same list
   of the same values either way: only which objects carry them differs.

   The rule that makes it safe: an object is rewritten only while the list (or
   tuple) being written is its one holder (its reference count is 1), so no
   Python code can ever see a number change; a kept record anything else
   still holds (its count above 1 when it is taken) is let go, not reused. */
#define POOL_MAX 64
static PyObject *pool[POOL_MAX];	/* strong references, lists of R_N */
static int pool_n;

/* A kept record that only the pool holds, still a list of R_N (a new
   reference), or NULL.  A kept list can be reached from Python code while
   it waits here (gc.get_objects(), gc.get_referrers()), which may change its
   length: such a list is let go, as one someone holds. */
static PyObject *
pool_take(void)
{ while ( pool_n > 0 )
  { PyObject *r = pool[--pool_n];
    if ( Py_REFCNT(r) == 1 && PyList_GET_SIZE(r) == R_N )
      return r;
    Py_DECREF(r);			/* someone holds it or changed it: not ours */
  }
  return NULL;
}

/* 1 when o is an exact float that only its container holds. */
static inline int
sole_float(PyObject *o)
{ return o != NULL && PyFloat_CheckExact(o) && Py_REFCNT(o) == 1;
}

/* rec[i] = v (rec a list only the caller holds): the float there rewritten
   when rec is its one holder, else a new float (the old item released).
   0, or -1 with no memory. */
static int
put_float(PyObject *rec, Py_ssize_t i, double v)
{ PyObject *o = PyList_GET_ITEM(rec, i);
  if ( sole_float(o) )
  { ((PyFloatObject *)o)->ob_fval = v;
    return 0;
  }
  PyObject *f = PyFloat_FromDouble(v);
  if ( f == NULL )
    return -1;
  PyList_SET_ITEM(rec, i, f);
  Py_XDECREF(o);
  return 0;
}

/* rec[i] = o (a new reference taken), the old item released. */
static void
put_obj(PyObject *rec, Py_ssize_t i, PyObject *o)
{ PyObject *old = PyList_GET_ITEM(rec, i);
  Py_INCREF(o);
  PyList_SET_ITEM(rec, i, o);
  Py_XDECREF(old);
}

/* 1 when t is an exact 16-tuple of floats that only its holder holds, and
   so are its floats: it may be rewritten in place. */
static int
sole_cov(PyObject *t)
{ if ( t == NULL || !PyTuple_CheckExact(t) || PyTuple_GET_SIZE(t) != 16 || Py_REFCNT(t) != 1 )
    return 0;
  for(int i = 0; i < 16; i++)
  { if ( !sole_float(PyTuple_GET_ITEM(t, i)) )
      return 0;
  }
  return 1;
}

/* The 16 numbers c written into the covariance tuple t (sole_cov(t)). */
static void
cov_rewrite(PyObject *t, const double *c)
{ for(int i = 0; i < 16; i++)
    ((PyFloatObject *)PyTuple_GET_ITEM(t, i))->ob_fval = c[i];
}

/* del hist[:n] (0 < n <= len(hist)), the records kept for the record step
   where there is room and nothing else holds them; 0, or -1 with an error. */
static int
retire(PyObject *hist, Py_ssize_t n)
{ PyObject *keep[POOL_MAX];
  int nk = 0;
  for(Py_ssize_t i = 0; i < n && pool_n + nk < POOL_MAX; i++)
  { PyObject *r = PyList_GET_ITEM(hist, i);
    if ( PyList_CheckExact(r) && PyList_GET_SIZE(r) == R_N )
    { Py_INCREF(r);
      keep[nk++] = r;
    }
  }
  int rc = PyList_SetSlice(hist, 0, n, NULL);
  for(int i = 0; i < nk; i++)
  { if ( rc == 0 && Py_REFCNT(keep[i]) == 1 && pool_n < POOL_MAX )
      pool[pool_n++] = keep[i];
    else
      Py_DECREF(keep[i]);
  }
  return rc;
}

/* The time of a record (item 0 of an exact list) into *t; 0, or -1 (no
   error set) when it is not an exact float. */
static inline int
rec_time(PyObject *r, double *t)
{ if ( !PyList_CheckExact(r) || PyList_GET_SIZE(r) < 1 )
    return -1;
  return rec_float(r, 0, t);
}

/* The Python entry trim(hist, applied, history_s) -> True, False or None:
   execution.predictor.Predictor._trim on the history and its applied fixes
   (records older than history_s dropped, keeping the one at or before the
   cut, and the applied fixes before the oldest kept record), the same
   binary searches on the same numbers (every probed time an exact float, so
   the comparisons are C's on the same doubles).  True: it trimmed; False:
   nothing to trim; None (nothing changed) where the Python code must do it:
   an item that is not an exact float time, an applied fix that is not a
   tuple. */
static PyObject *
py_trim(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{ (void)self;
  if ( nargs != 3 )
  { PyErr_Format(PyExc_TypeError, "trim takes 3 arguments, got %zd", nargs);
    return NULL;
  }
  PyObject *hist = args[0], *applied = args[1];
  if ( !PyList_CheckExact(hist) || !PyList_CheckExact(applied) || !PyFloat_CheckExact(args[2]) )
    Py_RETURN_NONE;
  Py_ssize_t len = PyList_GET_SIZE(hist);
  double t_last, t8;
  if ( len < 1 || rec_time(PyList_GET_ITEM(hist, len - 1), &t_last) < 0 )
    Py_RETURN_NONE;
  double t_min = t_last - PyFloat_AS_DOUBLE(args[2]);
  if ( len <= 8 )
    Py_RETURN_FALSE;
  if ( rec_time(PyList_GET_ITEM(hist, len / 8), &t8) < 0 )
    Py_RETURN_NONE;
  if ( !(t8 < t_min) )
    Py_RETURN_FALSE;
  /* k = bisect.bisect_left(hist, t_min, key=_REC_T) */
  Py_ssize_t lo = 0, hi = len;
  while ( lo < hi )
  { Py_ssize_t mid = (lo + hi) / 2;
    double tm;
    if ( rec_time(PyList_GET_ITEM(hist, mid), &tm) < 0 )
      Py_RETURN_NONE;
    if ( tm < t_min )
      lo = mid + 1;
    else
      hi = mid;
  }
  Py_ssize_t cut = lo - 1 > 0 ? lo - 1 : 0;
  /* the oldest kept record's time and ka = bisect_left(applied, (t0,)),
     found before anything changes: (T, ...) < (t0,) is T < t0 for exact
     floats (equal firsts: the longer tuple is not the smaller) */
  double t0;
  if ( rec_time(PyList_GET_ITEM(hist, cut), &t0) < 0 )
    Py_RETURN_NONE;
  Py_ssize_t alo = 0, ahi = PyList_GET_SIZE(applied);
  while ( alo < ahi )
  { Py_ssize_t mid = (alo + ahi) / 2;
    PyObject *e = PyList_GET_ITEM(applied, mid);
    if ( !PyTuple_CheckExact(e) || PyTuple_GET_SIZE(e) < 1 ||
	 !PyFloat_CheckExact(PyTuple_GET_ITEM(e, 0)) )
      Py_RETURN_NONE;
    if ( PyFloat_AS_DOUBLE(PyTuple_GET_ITEM(e, 0)) < t0 )
      alo = mid + 1;
    else
      ahi = mid;
  }
  if ( cut > 0 && retire(hist, cut) < 0 )
    return NULL;
  if ( alo > 0 && PyList_SetSlice(applied, 0, alo, NULL) < 0 )
    return NULL;
  Py_RETURN_TRUE;
}

/* The record step's work, for py_step and for execution/_law.c's compiled
   tick (through the capsule `step_record`, see PyInit__predictor): the
   constants k (a bytearray of K_N doubles, checked by the caller), the last
   record a (a list of R_N, checked by the caller); a new reference to the
   next record, Py_None (a new reference: the Python code must do the tick)
   or NULL with an error set. */
static PyObject *
step_record(PyObject *kb, PyObject *a, PyObject *pt, PyObject *ppsi, PyObject *pr,
	    PyObject *pgrace)
{ if ( !PyFloat_CheckExact(pt) || !PyFloat_CheckExact(ppsi) || !PyFloat_CheckExact(pgrace) )
    Py_RETURN_NONE;
  double t = PyFloat_AS_DOUBLE(pt);
  double k[K_N], out[O_N];
  memcpy(k, PyByteArray_AS_STRING(kb), sizeof k);
  PyObject *qflag;
  if ( record_advance(k, a, t, PyFloat_AS_DOUBLE(ppsi), PyFloat_AS_DOUBLE(pgrace), out, &qflag) )
    Py_RETURN_NONE;

  /* a kept record of the pool (every item rewritten below), or a new list */
  PyObject *rec = pool_take();
  if ( rec == NULL && (rec = PyList_New(R_N)) == NULL )
    return NULL;
  /* the items taken from a are put into rec: a held for the call (releasing
     an old item of rec runs no Python code, but keep a alive regardless) */
  Py_INCREF(a);
#define SETF(i, v) do { if ( put_float(rec, i, v) < 0 ) goto fail; } while(0)
#define SETO(i, o) put_obj(rec, i, o)
  SETO(R_T, pt);
  SETF(R_X, out[O_X]); SETF(R_Y, out[O_Y]); SETF(R_U, out[O_U]); SETF(R_V, out[O_V]);
  SETF(R_P, out[O_P]);
  SETO(R_CX, PyList_GET_ITEM(a, R_CX)); SETO(R_CY, PyList_GET_ITEM(a, R_CY));
  SETO(R_TF, PyList_GET_ITEM(a, R_TF));
  SETO(R_Q, qflag);
  SETF(R_O1, out[O_O1]); SETF(R_O2, out[O_O2]); SETF(R_O3, out[O_O3]); SETF(R_O4, out[O_O4]);
  { PyObject *Cold = PyList_GET_ITEM(rec, R_C);
    if ( sole_cov(Cold) )
      cov_rewrite(Cold, out + O_C);
    else
    { PyObject *Cn = phx_float_tuple(out + O_C, 16);
      if ( Cn == NULL )
	goto fail;
      PyList_SET_ITEM(rec, R_C, Cn);
      Py_XDECREF(Cold);
    }
  }
  SETO(R_JX, PyList_GET_ITEM(a, R_JX)); SETO(R_JY, PyList_GET_ITEM(a, R_JY));
  SETO(R_BU, PyList_GET_ITEM(a, R_BU)); SETO(R_BV, PyList_GET_ITEM(a, R_BV));
  SETO(R_CA, Py_None);
  SETF(R_W1, 0.0); SETF(R_W2, 0.0); SETF(R_W3, 0.0); SETF(R_W4, 0.0);
  SETO(R_PSI, ppsi); SETO(R_R, pr);
  SETO(R_QT, Py_False); SETO(R_DR, Py_False); SETO(R_ST, Py_False);
#undef SETF
#undef SETO
  Py_DECREF(a);
  return rec;
fail:
  Py_DECREF(a);
  Py_DECREF(rec);
  return NULL;
}

static PyObject *
py_step(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{ (void)self;
  if ( nargs != 6 )
  { PyErr_Format(PyExc_TypeError, "step takes 6 arguments, got %zd", nargs);
    return NULL;
  }
  if ( !PyByteArray_Check(args[0]) ||
       PyByteArray_GET_SIZE(args[0]) != K_N * (Py_ssize_t)sizeof(double) )
  { PyErr_Format(PyExc_TypeError, "k must be a bytearray of %d doubles", K_N);
    return NULL;
  }
  if ( !PyList_CheckExact(args[1]) || PyList_GET_SIZE(args[1]) != R_N )
  { PyErr_Format(PyExc_TypeError, "a must be a history record (a list of %d)", R_N);
    return NULL;
  }
  return step_record(args[0], args[1], args[2], args[3], args[4], args[5]);
}

/* The Python entry replay(k, hist, m, end, te, grace) -> m': the stored
   ticks m, m+1, ... of a fix's replay (Predictor._replay_fix) that have no
   fix to apply, in one call: while m < end and hist[m+1]'s time is before te
   (the next fix's time), hist[m+1]'s state (its items X .. CA) becomes the
   one carried from hist[m] over the tick, what the Python loop does with
   Predictor._adv.  Returns the m it stopped at: where a fix falls, at end,
   or where the Python loop must do the tick (record_advance declines). */
static PyObject *
py_replay(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{ (void)self;
  if ( nargs != 6 )
  { PyErr_Format(PyExc_TypeError, "replay takes 6 arguments, got %zd", nargs);
    return NULL;
  }
  if ( !PyByteArray_Check(args[0]) ||
       PyByteArray_GET_SIZE(args[0]) != K_N * (Py_ssize_t)sizeof(double) || !PyList_CheckExact(args[1]) )
  { PyErr_Format(PyExc_TypeError, "k must be a bytearray of %d doubles, hist a list", K_N);
    return NULL;
  }
  PyObject *hist = args[1];
  Py_ssize_t m = PyLong_AsSsize_t(args[2]), end = PyLong_AsSsize_t(args[3]);
  double te = PyFloat_AsDouble(args[4]), grace = PyFloat_AsDouble(args[5]);
  if ( PyErr_Occurred() )
    return NULL;
  if ( m < 0 || end > PyList_GET_SIZE(hist) - 1 )
  { PyErr_SetString(PyExc_IndexError, "replay: m, end outside the history");
    return NULL;
  }
  double k[K_N], out[O_N];
  memcpy(k, PyByteArray_AS_STRING(args[0]), sizeof k);
  for( ; m < end; m++)
  { PyObject *a = PyList_GET_ITEM(hist, m), *b = PyList_GET_ITEM(hist, m + 1), *qflag;
    double t, psi;
    if ( !PyList_CheckExact(a) || PyList_GET_SIZE(a) != R_N ||
	 !PyList_CheckExact(b) || PyList_GET_SIZE(b) != R_N ||
	 rec_float(b, R_T, &t) < 0 || rec_float(b, R_PSI, &psi) < 0 || !(t < te) ||
	 record_advance(k, a, t, psi, grace, out, &qflag) )
      break;
    /* b[X:CA + 1] = (X, Y, u, v, P, cX, cY, tf, q, o1 .. o4, C, jX, jY, bu, bv, None).
       A float (and the covariance tuple) that only b holds is rewritten in
       place (see "the history's records recycled"); the others are made new,
       all of them before b is touched, so b is written whole or not at all. */
    static const int at[9] = {R_X, R_Y, R_U, R_V, R_P, R_O1, R_O2, R_O3, R_O4};
    static const int of[9] = {O_X, O_Y, O_U, O_V, O_P, O_O1, O_O2, O_O3, O_O4};
    PyObject *made[9] = {NULL}, *Cn = NULL;
    int cov_sole = sole_cov(PyList_GET_ITEM(b, R_C));
    if ( !cov_sole && (Cn = phx_float_tuple(out + O_C, 16)) == NULL )
      return NULL;
    for(int i = 0; i < 9; i++)
    { if ( !sole_float(PyList_GET_ITEM(b, at[i])) &&
	   (made[i] = PyFloat_FromDouble(out[of[i]])) == NULL )
      { for(int j = 0; j < i; j++)
	  Py_XDECREF(made[j]);
	Py_XDECREF(Cn);
	return NULL;
      }
    }
    /* from here nothing fails: b is written whole */
    for(int i = 0; i < 9; i++)
    { if ( made[i] != NULL )
	PyList_SetItem(b, at[i], made[i]);
      else
	((PyFloatObject *)PyList_GET_ITEM(b, at[i]))->ob_fval = out[of[i]];
    }
    if ( cov_sole )
      cov_rewrite(PyList_GET_ITEM(b, R_C), out + O_C);
    else
      PyList_SetItem(b, R_C, Cn);
    static const int same[] = {R_CX, R_CY, R_TF, R_JX, R_JY, R_BU, R_BV};
    for(int i = 0; i < 7; i++)
    { PyObject *o = PyList_GET_ITEM(a, same[i]);
      Py_INCREF(o);
      PyList_SetItem(b, same[i], o);
    }
    Py_INCREF(qflag);
    PyList_SetItem(b, R_Q, qflag);
    Py_INCREF(Py_None);
    PyList_SetItem(b, R_CA, Py_None);
  }
  return PyLong_FromSsize_t(m);
}

/* ---- the interval on a state tuple (Predictor._adv) -------------------- */

/* The layout of a state tuple (a record's items X .. CA, R_X .. R_CA). */
enum
{ S_X, S_Y, S_U, S_V, S_P, S_CX, S_CY, S_TF, S_Q, S_O1, S_O2, S_O3, S_O4, S_C, S_JX, S_JY,
  S_BU, S_BV, S_CA, S_N
};

/* The Python entry adv_state(k, state, a, t0, t1, kpsi, grace) -> the
   state tuple at t1 or None: execution.predictor.Predictor._adv of a state
   whose covariance is the 4 x 4 one (state[CA] None) over [t0, t1] with the
   inputs of the history record a (its applied V|V|, its gyro heading model
   a[T], a[PSI] and kpsi, its drift and station flags), without kf_lag_gain
   (the bias enters eq 4 as bu * 1.0, bv * 1.0, the Python products): the
   25 numbers of the compiled interval (phoenix_predictor_adv), with cX, cY,
   t_fix, jX, jY, bu, bv and CA the state's own objects and the quiet flag
   q and (quiet or t1 <= t0 or t1 - t_fix <= grace) as Python's and/or
   gives it.  None (nothing done; the Python lines run) where they must: a
   number that is not an exact float, a flag that is not a bool, an
   augmented state, the interval declining. */
static PyObject *
py_adv_state(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{ (void)self;
  if ( nargs != 7 )
  { PyErr_Format(PyExc_TypeError, "adv_state takes 7 arguments, got %zd", nargs);
    return NULL;
  }
  if ( !PyByteArray_Check(args[0]) ||
       PyByteArray_GET_SIZE(args[0]) != K_N * (Py_ssize_t)sizeof(double) )
  { PyErr_Format(PyExc_TypeError, "k must be a bytearray of %d doubles", K_N);
    return NULL;
  }
  PyObject *st = args[1], *a = args[2];
  if ( !PyTuple_CheckExact(st) || PyTuple_GET_SIZE(st) != S_N || !PyList_CheckExact(a) ||
       PyList_GET_SIZE(a) != R_N || PyTuple_GET_ITEM(st, S_CA) != Py_None ||
       !PyFloat_CheckExact(args[3]) || !PyFloat_CheckExact(args[4]) ||
       !PyFloat_CheckExact(args[5]) || !PyFloat_CheckExact(args[6]) )
    Py_RETURN_NONE;
  PyObject *q = PyTuple_GET_ITEM(st, S_Q), *qt = PyList_GET_ITEM(a, R_QT);
  PyObject *pdr = PyList_GET_ITEM(a, R_DR), *pst = PyList_GET_ITEM(a, R_ST);
  if ( !PyBool_Check(q) || !PyBool_Check(qt) || !PyBool_Check(pdr) || !PyBool_Check(pst) )
    Py_RETURN_NONE;
  double in[I_N], out[O_N], kbuf[K_N], tf, bu, bv;
  static const int from[11] = {S_X, S_Y, S_U, S_V, S_P, S_CX, S_CY, S_O1, S_O2, S_O3, S_O4};
  for(int i = 0; i < 11; i++)
  { PyObject *o = PyTuple_GET_ITEM(st, from[i]);
    if ( !PyFloat_CheckExact(o) )
      Py_RETURN_NONE;
    in[i] = PyFloat_AS_DOUBLE(o);
  }
  PyObject *ptf = PyTuple_GET_ITEM(st, S_TF), *pbu = PyTuple_GET_ITEM(st, S_BU),
	   *pbv = PyTuple_GET_ITEM(st, S_BV);
  if ( !PyFloat_CheckExact(ptf) || !PyFloat_CheckExact(pbu) || !PyFloat_CheckExact(pbv) )
    Py_RETURN_NONE;
  tf = PyFloat_AS_DOUBLE(ptf);
  bu = PyFloat_AS_DOUBLE(pbu);
  bv = PyFloat_AS_DOUBLE(pbv);
  if ( pdr != Py_True )			/* the current enters eq 5 only on drift ticks */
    in[I_CX] = in[I_CY] = 0.0;
  if ( float_tuple(PyTuple_GET_ITEM(st, S_C), 16, in + I_C) < 0 )
    Py_RETURN_NONE;
  if ( rec_float(a, R_W1, in + I_W1) < 0 || rec_float(a, R_W2, in + I_W2) < 0 ||
       rec_float(a, R_W3, in + I_W3) < 0 || rec_float(a, R_W4, in + I_W4) < 0 ||
       rec_float(a, R_T, in + I_TA) < 0 || rec_float(a, R_PSI, in + I_PSIA) < 0 )
    Py_RETURN_NONE;
  double t0 = PyFloat_AS_DOUBLE(args[3]), t1 = PyFloat_AS_DOUBLE(args[4]);
  double grace = PyFloat_AS_DOUBLE(args[6]);
  in[I_T0] = t0;
  in[I_T1] = t1;
  in[I_KPSI] = PyFloat_AS_DOUBLE(args[5]);
  in[I_BU] = bu * 1.0;			/* bu * su, su = 1.0 without kf_lag_gain */
  in[I_BV] = bv * 1.0;
  in[I_STATION] = pst == Py_True ? 1.0 : 0.0;
  memcpy(kbuf, PyByteArray_AS_STRING(args[0]), sizeof kbuf);
  if ( phoenix_predictor_adv(kbuf, in, out) != 0 )
    Py_RETURN_NONE;
  /* q and (quiet or t1 <= t0 or t1 - tf <= grace): the operand objects */
  PyObject *qflag = q != Py_True ? q : qt == Py_True ? qt
		  : (t1 <= t0 || t1 - tf <= grace) ? Py_True : Py_False;
  PyObject *res = PyTuple_New(S_N);
  if ( res == NULL )
    return NULL;
  static const int at[9] = {S_X, S_Y, S_U, S_V, S_P, S_O1, S_O2, S_O3, S_O4};
  static const int of[9] = {O_X, O_Y, O_U, O_V, O_P, O_O1, O_O2, O_O3, O_O4};
  for(int i = 0; i < 9; i++)
  { PyObject *f = PyFloat_FromDouble(out[of[i]]);
    if ( f == NULL )
    { Py_DECREF(res);
      return NULL;
    }
    PyTuple_SET_ITEM(res, at[i], f);
  }
  PyObject *Cn = phx_float_tuple(out + O_C, 16);
  if ( Cn == NULL )
  { Py_DECREF(res);
    return NULL;
  }
  PyTuple_SET_ITEM(res, S_C, Cn);
  static const int same[8] = {S_CX, S_CY, S_TF, S_JX, S_JY, S_BU, S_BV, S_CA};
  for(int i = 0; i < 8; i++)
  { PyObject *o = PyTuple_GET_ITEM(st, same[i]);
    Py_INCREF(o);
    PyTuple_SET_ITEM(res, same[i], o);
  }
  Py_INCREF(qflag);
  PyTuple_SET_ITEM(res, S_Q, qflag);
  return res;
}

/* ---- the fix's Kalman update (execution.predictor.kalman_update) ------ */

/* kalman_update(x, C, z, r, position_only) -> (x, C) or None: the position
   fix's update of (X, Y, u, v) and its covariance (eqs 22-24 as a Kalman
   filter), execution.predictor.kalman_update and its _joseph with the same
   expressions in the same order, so the same bits: its sums of four
   products are Python's sum() (left to right from 0, CPython 3.11) and so
   are these.  None (nothing done) where the Python code must run: x, C, z
   not tuples of exact floats (4, 16, 2), r not an exact float,
   position_only not True or False, or S singular (det == 0, where the
   Python code raises ZeroDivisionError). */
/* The update's numbers: x (4), C (16), z (2), r into xn (4) and Cn (16); 0,
   or -1 (nothing written) when S is singular (det == 0: the Python code
   raises ZeroDivisionError).  With position_only the velocity rows of K are
   zero and xn[2], xn[3] are x[2], x[3] (the caller passes those objects). */
static int
kalman_core(const double x[4], const double C[16], const double z[2], double r,
	    int position_only, double xn[4], double out[16])
{ double s00 = C[0] + r, s01 = C[1], s10 = C[4], s11 = C[5] + r;
  double det = s00 * s11 - s01 * s10;
  if ( det == 0.0 )
    return -1;
  double i00 = s11 / det, i01 = -s01 / det, i10 = -s10 / det, i11 = s00 / det;
  double K[4][2];				/* K = C[:, 0:2] S^-1 */
  for(int i = 0; i < 4; i++)
  { K[i][0] = C[4 * i] * i00 + C[4 * i + 1] * i10;
    K[i][1] = C[4 * i] * i01 + C[4 * i + 1] * i11;
  }
  double e0 = z[0] - x[0], e1 = z[1] - x[1];
  if ( position_only )
  { /* the velocity rows of K zero; the Joseph form (_joseph) */
    K[2][0] = K[2][1] = K[3][0] = K[3][1] = 0.0;
    double A[4][4], AC[4][4];
    for(int i = 0; i < 4; i++)
      for(int j = 0; j < 4; j++)
	A[i][j] = (i == j ? 1.0 : 0.0) - (j < 2 ? K[i][j] : 0.0);
    for(int i = 0; i < 4; i++)
      for(int j = 0; j < 4; j++)
      { double s = 0.0;
	for(int k = 0; k < 4; k++)
	  s += A[i][k] * C[4 * k + j];
	AC[i][j] = s;
      }
    for(int i = 0; i < 4; i++)
      for(int j = i; j < 4; j++)
      { double s = 0.0;
	for(int k = 0; k < 4; k++)
	  s += AC[i][k] * A[j][k];
	double y = s + r * (K[i][0] * K[j][0] + K[i][1] * K[j][1]);
	out[4 * i + j] = y;
	out[4 * j + i] = y;
      }
    xn[0] = x[0] + K[0][0] * e0 + K[0][1] * e1;
    xn[1] = x[1] + K[1][0] * e0 + K[1][1] * e1;
    xn[2] = x[2];
    xn[3] = x[3];
  } else
  { for(int i = 0; i < 4; i++)
      xn[i] = x[i] + K[i][0] * e0 + K[i][1] * e1;
    /* C - K (H C), H C = rows 0, 1 of C */
    for(int i = 0; i < 4; i++)
      for(int j = i; j < 4; j++)
      { double y = C[4 * i + j] - K[i][0] * C[j] - K[i][1] * C[4 + j];
	out[4 * i + j] = y;
	out[4 * j + i] = y;
      }
  }
  return 0;
}

static PyObject *
py_kalman_update(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{ (void)self;
  double x[4], C[16], z[2], xv[4], out[16];
  if ( nargs != 5 )
  { PyErr_SetString(PyExc_TypeError, "kalman_update(x, C, z, r, position_only)");
    return NULL;
  }
  if ( float_tuple(args[0], 4, x) < 0 || float_tuple(args[1], 16, C) < 0 ||
       float_tuple(args[2], 2, z) < 0 || !PyFloat_CheckExact(args[3]) ||
       (args[4] != Py_True && args[4] != Py_False) )
    Py_RETURN_NONE;
  int position_only = args[4] == Py_True;
  if ( kalman_core(x, C, z, PyFloat_AS_DOUBLE(args[3]), position_only, xv, out) < 0 )
    Py_RETURN_NONE;
  PyObject *xn;
  if ( position_only )
  { /* (X, Y) updated; u, v the same objects, as the Python tuple has them */
    xn = PyTuple_New(4);
    if ( xn == NULL )
      return NULL;
    for(int i = 0; i < 2; i++)
    { PyObject *f = PyFloat_FromDouble(xv[i]);
      if ( f == NULL )
      { Py_DECREF(xn);
	return NULL;
      }
      PyTuple_SET_ITEM(xn, i, f);
    }
    for(int i = 2; i < 4; i++)
    { PyObject *o = PyTuple_GET_ITEM(args[0], i);
      Py_INCREF(o);
      PyTuple_SET_ITEM(xn, i, o);
    }
  } else if ( (xn = phx_float_tuple(xv, 4)) == NULL )
    return NULL;
  PyObject *Cn = phx_float_tuple(out, 16);
  if ( Cn == NULL )
  { Py_DECREF(xn);
    return NULL;
  }
  PyObject *res = PyTuple_New(2);
  if ( res == NULL )
  { Py_DECREF(xn);
    Py_DECREF(Cn);
    return NULL;
  }
  PyTuple_SET_ITEM(res, 0, xn);
  PyTuple_SET_ITEM(res, 1, Cn);
  return res;
}

/* The Python entry fix_update(state, Xv, Yv, T, r, position_only) -> the
   state tuple after the fix, or None: execution.predictor.Predictor._update
   in 'kalman' mode on a 4 x 4 state whose fix does not update the current
   estimate (the caller's test): kalman_update on (X, Y, u, v) and C with
   the fix (Xv, Yv) of variance r (eqs 22-24 as a Kalman filter), t_fix = T
   and the interval's quiet flag True, the corrections' sum (JX, JY) grown
   by the position change as (JX + X') - X; P, the current, the shafts, the
   bias and CA the state's own objects (u, v too with position_only).  None
   (nothing done) where the Python lines must run: a number that is not an
   exact float, an augmented state, position_only not a bool, S singular. */
static PyObject *
py_fix_update(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{ (void)self;
  if ( nargs != 6 )
  { PyErr_Format(PyExc_TypeError, "fix_update takes 6 arguments, got %zd", nargs);
    return NULL;
  }
  PyObject *st = args[0];
  if ( !PyTuple_CheckExact(st) || PyTuple_GET_SIZE(st) != S_N ||
       PyTuple_GET_ITEM(st, S_CA) != Py_None || !PyFloat_CheckExact(args[1]) ||
       !PyFloat_CheckExact(args[2]) || !PyFloat_CheckExact(args[3]) ||
       !PyFloat_CheckExact(args[4]) || (args[5] != Py_True && args[5] != Py_False) )
    Py_RETURN_NONE;
  double x[4], C[16], xn[4], Cn[16], jx, jy;
  for(int i = 0; i < 4; i++)
  { PyObject *o = PyTuple_GET_ITEM(st, S_X + i);
    if ( !PyFloat_CheckExact(o) )
      Py_RETURN_NONE;
    x[i] = PyFloat_AS_DOUBLE(o);
  }
  PyObject *pjx = PyTuple_GET_ITEM(st, S_JX), *pjy = PyTuple_GET_ITEM(st, S_JY);
  if ( float_tuple(PyTuple_GET_ITEM(st, S_C), 16, C) < 0 || !PyFloat_CheckExact(pjx) ||
       !PyFloat_CheckExact(pjy) )
    Py_RETURN_NONE;
  jx = PyFloat_AS_DOUBLE(pjx);
  jy = PyFloat_AS_DOUBLE(pjy);
  double z[2] = {PyFloat_AS_DOUBLE(args[1]), PyFloat_AS_DOUBLE(args[2])};
  int position_only = args[5] == Py_True;
  if ( kalman_core(x, C, z, PyFloat_AS_DOUBLE(args[4]), position_only, xn, Cn) < 0 )
    Py_RETURN_NONE;
  PyObject *res = PyTuple_New(S_N);
  if ( res == NULL )
    return NULL;
  /* the new numbers: X', Y' (u', v' unless position_only), C', JX', JY' */
  double jn[2] = {jx + xn[0] - x[0], jy + xn[1] - x[1]};
  int nf = position_only ? 2 : 4;
  for(int i = 0; i < nf; i++)
  { PyObject *f = PyFloat_FromDouble(xn[i]);
    if ( f == NULL )
      goto fail;
    PyTuple_SET_ITEM(res, S_X + i, f);
  }
  for(int i = 0; i < 2; i++)
  { PyObject *f = PyFloat_FromDouble(jn[i]);
    if ( f == NULL )
      goto fail;
    PyTuple_SET_ITEM(res, S_JX + i, f);
  }
  { PyObject *t = phx_float_tuple(Cn, 16);
    if ( t == NULL )
      goto fail;
    PyTuple_SET_ITEM(res, S_C, t);
  }
  /* the state's own objects; T and True for t_fix and the quiet flag */
  for(int i = 0; i < S_N; i++)
  { PyObject *o;
    if ( PyTuple_GET_ITEM(res, i) != NULL )
      continue;
    o = i == S_TF ? args[3] : i == S_Q ? Py_True : PyTuple_GET_ITEM(st, i);
    Py_INCREF(o);
    PyTuple_SET_ITEM(res, i, o);
  }
  return res;
fail:
  Py_DECREF(res);
  return NULL;
}

/* ---- the fixes' innovation test (execution.innovation_test) ---------- */

/* t_statistic of xs[0..n-1] (innovation_test.t_statistic): Student's t of a
   zero mean, with Python's sum() (left to right from 0, CPython 3.11) and
   its float ** 2 (the C library's pow, as float_pow calls it); 0, or -1
   where the Python code raises (a square overflows: OverflowError; ss > 0
   whose ss / (n - 1) / n underflows to 0: ZeroDivisionError). */
static int
t_statistic(const double *xs, int n, double *t)
{ double sum = 0.0;
  for(int i = 0; i < n; i++)
    sum += xs[i];
  double m = sum / (double)n;
  double ss = 0.0;
  for(int i = 0; i < n; i++)
  { double d = xs[i] - m;
    double sq = pow(fabs(d), 2.0);		/* float_pow takes |d| for a negative d */
    if ( isinf(sq) && isfinite(d) )
      return -1;
    ss += sq;
  }
  if ( ss <= 0.0 )
  { *t = m == 0.0 ? 0.0 : INFINITY;
    return 0;
  }
  double var = ss / (double)(n - 1) / (double)n;
  if ( var == 0.0 )
    return -1;				/* underflowed: m / 0.0, ZeroDivisionError */
  *t = m / sqrt(var);
  return 0;
}

/* noise_limited(innov, n, threshold) -> True, False or None:
   innovation_test.noise_limited(innov, n, alpha, threshold) with the
   threshold given, the same comparisons on the same numbers.  None (the
   Python code runs) where it must: innov not a tuple of 2-tuples of exact
   floats, n not an int in [2, 1024], threshold not an exact float, a
   square that overflows, or a variance that underflows to zero. */
#define NOISE_N_MAX 1024
static PyObject *
py_noise_limited(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{ (void)self;
  if ( nargs != 3 )
  { PyErr_SetString(PyExc_TypeError, "noise_limited(innov, n, threshold)");
    return NULL;
  }
  PyObject *innov = args[0];
  if ( !PyTuple_CheckExact(innov) || !PyLong_CheckExact(args[1]) ||
       !PyFloat_CheckExact(args[2]) )
    Py_RETURN_NONE;
  int overflow = 0;
  long n = PyLong_AsLongAndOverflow(args[1], &overflow);
  if ( overflow || n < 2 || n > NOISE_N_MAX )
  { PyErr_Clear();
    Py_RETURN_NONE;
  }
  double thr = PyFloat_AS_DOUBLE(args[2]);
  Py_ssize_t len = PyTuple_GET_SIZE(innov);
  if ( len < n )
    Py_RETURN_FALSE;
  double ex[NOISE_N_MAX], ey[NOISE_N_MAX];
  for(long i = 0; i < n; i++)		/* innov[-n:] */
  { PyObject *e = PyTuple_GET_ITEM(innov, len - n + i);
    if ( !PyTuple_CheckExact(e) || PyTuple_GET_SIZE(e) != 2 ||
	 !PyFloat_CheckExact(PyTuple_GET_ITEM(e, 0)) ||
	 !PyFloat_CheckExact(PyTuple_GET_ITEM(e, 1)) )
      Py_RETURN_NONE;
    ex[i] = PyFloat_AS_DOUBLE(PyTuple_GET_ITEM(e, 0));
    ey[i] = PyFloat_AS_DOUBLE(PyTuple_GET_ITEM(e, 1));
  }
  double tx, ty;
  if ( t_statistic(ex, (int)n, &tx) < 0 )
    Py_RETURN_NONE;
  if ( !(fabs(tx) <= thr) )		/* Python's and: the y axis not tested */
    Py_RETURN_FALSE;
  if ( t_statistic(ey, (int)n, &ty) < 0 )
    Py_RETURN_NONE;
  if ( fabs(ty) <= thr )
    Py_RETURN_TRUE;
  Py_RETURN_FALSE;
}

/* ---- the fix gates' searches (execution.predictor.Predictor._gate,
   _index) ------------------------------------------------------------ */

/* execution.predictor._median of xs[0..n-1] (n >= 1, no NaN), sorting xs
   (sorted()'s order, phx_sort_doubles of common/_capi.h). */
static double
median_of(double *xs, int n)
{ phx_sort_doubles(xs, n);
  return n % 2 ? xs[n / 2] : 0.5 * (xs[n / 2 - 1] + xs[n / 2]);
}

#define CONS_FIXES_MAX 64

/* The Python entry consistency(cons, lo, T, nfix, nmin, oX, oY) -> float or
   None: the consistency gate's distance (Predictor._gate without
   kf_consistency_follow_last): of the recent fixes' offsets cons (a list of
   (T, oX, oY, accepted) tuples) those with lo <= T_i <= T, the last nfix of
   them; with at least nmin, hypot(oX - median of their oX, oY - median of
   their oY), the Python expressions (math.hypot as CPython 3.11 computes
   it, common/_pymath.h); with fewer, -1.0 (not judged; a distance is never
   negative).  None (the Python lines run) where they must: an item that is
   not an exact tuple of exact floats, a NaN offset (sorted's order), nfix
   outside [1, 64], no offsets to judge on. */
/* The consistency distance of cons (see py_consistency below): 1 with *out
   set (-1.0: fewer than nmin offsets, not judged), 0 where the Python lines
   must run; nothing is raised. */
static int
consistency_core(PyObject *cons, double lo, double T, long nfix, long nmin, double oX, double oY,
		 double *out)
{ if ( nfix < 1 || nfix > CONS_FIXES_MAX )
    return 0;
  /* the last nfix matching offsets, in a ring */
  double rx[CONS_FIXES_MAX], ry[CONS_FIXES_MAX];
  long seen = 0;
  for(Py_ssize_t i = 0; i < PyList_GET_SIZE(cons); i++)
  { PyObject *c = PyList_GET_ITEM(cons, i);
    if ( !PyTuple_CheckExact(c) || PyTuple_GET_SIZE(c) < 3 ||
	 !PyFloat_CheckExact(PyTuple_GET_ITEM(c, 0)) || !PyFloat_CheckExact(PyTuple_GET_ITEM(c, 1)) ||
	 !PyFloat_CheckExact(PyTuple_GET_ITEM(c, 2)) )
      return 0;
    double t = PyFloat_AS_DOUBLE(PyTuple_GET_ITEM(c, 0));
    if ( lo <= t && t <= T )
    { rx[seen % nfix] = PyFloat_AS_DOUBLE(PyTuple_GET_ITEM(c, 1));
      ry[seen % nfix] = PyFloat_AS_DOUBLE(PyTuple_GET_ITEM(c, 2));
      seen++;
    }
  }
  int n = (int)(seen < nfix ? seen : nfix);
  if ( n < nmin )
  { *out = -1.0;
    return 1;
  }
  if ( n == 0 )
    return 0;				/* _median([]) raises: the Python lines' */
  /* oldest first (the ring's order is the list's) */
  double xs[CONS_FIXES_MAX], ys[CONS_FIXES_MAX];
  for(int i = 0; i < n; i++)
  { long at = (seen - n + i) % nfix;
    xs[i] = rx[at];
    ys[i] = ry[at];
    if ( isnan(xs[i]) || isnan(ys[i]) )
      return 0;
  }
  double mX = median_of(xs, n), mY = median_of(ys, n);
  *out = phx_hypot(oX - mX, oY - mY);
  return 1;
}

static PyObject *
py_consistency(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{ (void)self;
  if ( nargs != 7 )
  { PyErr_Format(PyExc_TypeError, "consistency takes 7 arguments, got %zd", nargs);
    return NULL;
  }
  PyObject *cons = args[0];
  if ( !PyList_CheckExact(cons) || !PyFloat_CheckExact(args[1]) || !PyFloat_CheckExact(args[2]) ||
       !PyLong_CheckExact(args[3]) || !PyLong_CheckExact(args[4]) ||
       !PyFloat_CheckExact(args[5]) || !PyFloat_CheckExact(args[6]) )
    Py_RETURN_NONE;
  int overflow = 0;
  long nfix = PyLong_AsLongAndOverflow(args[3], &overflow);
  long nmin = overflow ? 0 : PyLong_AsLongAndOverflow(args[4], &overflow);
  if ( overflow )
  { PyErr_Clear();
    Py_RETURN_NONE;
  }
  double d;
  if ( !consistency_core(cons, PyFloat_AS_DOUBLE(args[1]), PyFloat_AS_DOUBLE(args[2]), nfix, nmin,
			 PyFloat_AS_DOUBLE(args[5]), PyFloat_AS_DOUBLE(args[6]), &d) )
    Py_RETURN_NONE;
  return PyFloat_FromDouble(d);
}

/* The Python entry find(hist, T) -> j or None: bisect.bisect_right(hist, T,
   key=record time) - 1 (Predictor._index), the same probes compared as
   doubles; None where a probed time or T is not an exact float. */
static PyObject *
py_find(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{ (void)self;
  if ( nargs != 2 || !PyList_CheckExact(args[0]) )
  { PyErr_SetString(PyExc_TypeError, "find(hist, T): a list and a time");
    return NULL;
  }
  if ( !PyFloat_CheckExact(args[1]) )
    Py_RETURN_NONE;
  PyObject *hist = args[0];
  double T = PyFloat_AS_DOUBLE(args[1]);
  Py_ssize_t lo = 0, hi = PyList_GET_SIZE(hist);
  while ( lo < hi )
  { Py_ssize_t mid = (lo + hi) / 2;
    double tm;
    if ( rec_time(PyList_GET_ITEM(hist, mid), &tm) < 0 )
      Py_RETURN_NONE;
    if ( T < tm )
      hi = mid;
    else
      lo = mid + 1;
  }
  return PyLong_FromSsize_t(lo - 1);
}

/* ---- the fix gates with their state (execution.predictor.Predictor._gate)
   -------------------------------------------------------------------- */

/* The names gate() reads and writes (interned once). */
static const char *const GATE_NAME[] =
{ "p", "_innov", "innovations_added", "fixes", "_nis", "_q_f_scale", "_q_f", "_cint", "_latch",
  "_engage", "_cons", "_rejects", "rejected_fixes", "append", "set_q_thrust", "on", "update",
  "kf_thrust_adapt_fixes", "kf_thrust_adapt_min_fixes", "kf_thrust_adapt_nis_lo",
  "kf_thrust_adapt_nis", "kf_consistency_window_s", "kf_consistency_scope",
  "kf_consistency_follow_last", "kf_consistency_fixes", "kf_consistency_min_fixes",
  "kf_consistency_gate_m", "kf_gate_nis_chi2", "kf_gate_action", "kf_gate_max_rejects",
  "always", "fsum" };
enum
{ G_P, G_INNOV, G_INNOV_ADDED, G_FIXES, G_NIS, G_QF_SCALE, G_QF, G_CINT, G_LATCH, G_ENGAGE, G_CONS,
  G_REJECTS, G_REJECTED, G_APPEND, G_SET_QT, G_ON, G_UPDATE,
  G_TA_FIXES, G_TA_MIN, G_TA_LO, G_TA_NIS, G_CW, G_CSCOPE, G_CFOLLOW, G_CFIXES, G_CMIN, G_CGATE,
  G_CHI2, G_ACTION, G_MAXREJ, G_ALWAYS, G_FSUM, G_NNAMES
};
static PyObject *gate_name[G_NNAMES];
static PyObject *gate_fsum;			/* math.fsum */
static PyObject *gate_zero;			/* 0 */

static int
gate_names(void)
{ if ( gate_fsum != NULL )
    return 0;
  for(int i = 0; i < G_NNAMES; i++)
  { if ( gate_name[i] == NULL && (gate_name[i] = PyUnicode_InternFromString(GATE_NAME[i])) == NULL )
      return -1;
  }
  if ( gate_zero == NULL && (gate_zero = PyLong_FromLong(0)) == NULL )
    return -1;
  PyObject *math = PyImport_ImportModule("math");
  if ( math == NULL )
    return -1;
  gate_fsum = PyObject_GetAttr(math, gate_name[G_FSUM]);
  Py_DECREF(math);
  return gate_fsum == NULL ? -1 : 0;
}

/* d[name] borrowed, or NULL: 0 with *o set, 1 absent, -1 error. */
static int
gate_item(PyObject *d, int name, PyObject **o)
{ *o = PyDict_GetItemWithError(d, gate_name[name]);
  if ( *o == NULL )
    return PyErr_Occurred() ? -1 : 1;
  return 0;
}

/* An attribute of the parameters, a new reference (NULL: error). */
static PyObject *
gate_param(PyObject *p, int name)
{ return PyObject_GetAttr(p, gate_name[name]);
}

/* An exact int's value as a long: 0, 1 not an exact int in long's range. */
static int
exact_long(PyObject *o, long *v)
{ if ( !PyLong_CheckExact(o) )
    return 1;
  int overflow = 0;
  *v = PyLong_AsLongAndOverflow(o, &overflow);
  return overflow ? 1 : 0;
}

/* d[name] += 1 as Python's int does it: 0, -1 error. */
static int
gate_incr(PyObject *d, int name)
{ PyObject *o;
  int rc = gate_item(d, name, &o);
  if ( rc != 0 )
  { if ( rc > 0 )
      PyErr_SetObject(PyExc_AttributeError, gate_name[name]);
    return -1;
  }
  PyObject *one = PyLong_FromLong(1);
  if ( one == NULL )
    return -1;
  PyObject *n = PyNumber_Add(o, one);
  Py_DECREF(one);
  if ( n == NULL )
    return -1;
  rc = PyDict_SetItem(d, gate_name[name], n);
  Py_DECREF(n);
  return rc;
}

/* obj.name(a[, b]) -> new reference or NULL */
static PyObject *
gate_call(PyObject *obj, int name, PyObject *a, PyObject *b)
{ PyObject *argv[3] = {obj, a, b};
  return PyObject_VectorcallMethod(gate_name[name], argv, (b == NULL ? 2 : 3) | PY_VECTORCALL_ARGUMENTS_OFFSET,
				   NULL);
}

/* The Python entry gate(pred, state, T, Xv, Yv, r, station) -> (accepted,
   r_scale, nis, dist_m) or None: Predictor._gate of a new fix at T on the
   prior state (a tuple, the record's state part), with r the fix variance
   the update uses (Predictor._r_used) and station the record's flag, the
   predictor's state read and written where the Python lines keep it (its
   innovations' and NIS deques, the thrust scale and the compiled
   interval's copy of it, the current latch, the consistency history, the
   reject counters), the same objects in the same order.  The thrust scale
   is math.fsum's (called), the latch's update and the interval's
   set_q_thrust are called as the lines call them.  None before anything
   changed where the Python lines must run: a number that is not an exact
   float (an int where the parameters give ints), kf_consistency_follow_last,
   kf_gate_action 'inflate', the predictor without its compiled interval, a
   consistency history the compiled distance declines, kf_thrust_adapt_nis
   equal to its _lo (a ZeroDivisionError). */
static PyObject *
py_gate(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{ (void)self;
  if ( nargs != 7 )
  { PyErr_Format(PyExc_TypeError, "gate takes 7 arguments, got %zd", nargs);
    return NULL;
  }
  if ( gate_names() < 0 )
    return NULL;
  PyObject *pred = args[0], *state = args[1];
  PyObject *d = NULL, *p = NULL, *res = NULL, *pv[G_MAXREJ + 1 - G_TA_FIXES] = {NULL};
  PyObject *innov, *fixes, *nis_q, *qf, *cint, *latch, *cons, *rejects, *o;
  PyObject *held[4] = {NULL, NULL, NULL, NULL};	/* innov, nis_q, cint, cons: the callbacks run Python code */
  for(int i = 2; i < 6; i++)
  { if ( !PyFloat_CheckExact(args[i]) )
      Py_RETURN_NONE;
  }
  if ( !PyBool_Check(args[6]) || !PyTuple_CheckExact(state) || PyTuple_GET_SIZE(state) < R_C + 2 )
    Py_RETURN_NONE;
  double T = PyFloat_AS_DOUBLE(args[2]), Xv = PyFloat_AS_DOUBLE(args[3]), Yv = PyFloat_AS_DOUBLE(args[4]),
	 r = PyFloat_AS_DOUBLE(args[5]);
  int station = args[6] == Py_True;
  /* the state: X, Y, C (16 floats), JX, JY (record items R_X.. less R_X) */
  PyObject *oX0 = PyTuple_GET_ITEM(state, 0), *oY0 = PyTuple_GET_ITEM(state, 1),
	   *oC = PyTuple_GET_ITEM(state, R_C - R_X), *oJX = PyTuple_GET_ITEM(state, R_C - R_X + 1),
	   *oJY = PyTuple_GET_ITEM(state, R_C - R_X + 2);
  if ( !PyFloat_CheckExact(oX0) || !PyFloat_CheckExact(oY0) || !PyFloat_CheckExact(oJX) ||
       !PyFloat_CheckExact(oJY) || !PyTuple_CheckExact(oC) || PyTuple_GET_SIZE(oC) != 16 ||
       !PyFloat_CheckExact(PyTuple_GET_ITEM(oC, 0)) || !PyFloat_CheckExact(PyTuple_GET_ITEM(oC, 1)) ||
       !PyFloat_CheckExact(PyTuple_GET_ITEM(oC, 5)) )
    Py_RETURN_NONE;
  if ( (d = PyObject_GenericGetDict(pred, NULL)) == NULL )
    return NULL;
  int rc;
#define GET(name, var) do { if ( (rc = gate_item(d, name, &var)) != 0 ) goto rc_out; } while ( 0 )
  GET(G_P, p);
  Py_INCREF(p);				/* held: the callbacks run Python code */
  GET(G_INNOV, innov);
  GET(G_FIXES, fixes);
  GET(G_NIS, nis_q);
  GET(G_QF, qf);
  GET(G_CINT, cint);
  GET(G_LATCH, latch);
  GET(G_CONS, cons);
  GET(G_REJECTS, rejects);
  if ( (rc = gate_item(d, G_INNOV_ADDED, &o)) != 0 || (rc = gate_item(d, G_REJECTED, &o)) != 0 )
    goto rc_out;
  held[0] = Py_NewRef(innov);
  held[1] = Py_NewRef(nis_q);
  held[2] = Py_NewRef(cint);
  held[3] = Py_NewRef(cons);
  long nfixes, nrej;
  if ( cint == Py_None || !PyList_CheckExact(cons) || exact_long(fixes, &nfixes) ||
       exact_long(rejects, &nrej) || !PyFloat_CheckExact(qf) )
    goto decline;
  /* the parameters */
  for(int i = G_TA_FIXES; i <= G_MAXREJ; i++)
  { if ( (pv[i - G_TA_FIXES] = gate_param(p, i)) == NULL )
      goto error;
  }
#define PV(name) pv[(name) - G_TA_FIXES]
  long ta_fixes, ta_min, cfixes, cmin, maxrej;
  if ( exact_long(PV(G_TA_FIXES), &ta_fixes) || exact_long(PV(G_TA_MIN), &ta_min) ||
       exact_long(PV(G_CFIXES), &cfixes) || exact_long(PV(G_CMIN), &cmin) ||
       exact_long(PV(G_MAXREJ), &maxrej) || !PyFloat_CheckExact(PV(G_TA_LO)) ||
       !PyFloat_CheckExact(PV(G_TA_NIS)) || !PyFloat_CheckExact(PV(G_CW)) ||
       !PyFloat_CheckExact(PV(G_CGATE)) || !PyFloat_CheckExact(PV(G_CHI2)) ||
       PV(G_CFOLLOW) != Py_False || !PyUnicode_CheckExact(PV(G_CSCOPE)) ||
       !PyUnicode_CheckExact(PV(G_ACTION)) )
    goto decline;
  int inflate = PyUnicode_CompareWithASCIIString(PV(G_ACTION), "inflate") == 0;
  int judged = station || PyUnicode_Compare(PV(G_CSCOPE), gate_name[G_ALWAYS]) == 0;
  if ( PyErr_Occurred() )
    goto error;
  double ta_lo = PyFloat_AS_DOUBLE(PV(G_TA_LO)), ta_nis = PyFloat_AS_DOUBLE(PV(G_TA_NIS));
  if ( inflate || ta_nis - ta_lo == 0.0 )
    goto decline;

  /* the innovation and its NIS (the Python expressions) */
  double c0 = PyFloat_AS_DOUBLE(PyTuple_GET_ITEM(oC, 0)), c1 = PyFloat_AS_DOUBLE(PyTuple_GET_ITEM(oC, 1)),
	 c5 = PyFloat_AS_DOUBLE(PyTuple_GET_ITEM(oC, 5));
  double eX = Xv - PyFloat_AS_DOUBLE(oX0), eY = Yv - PyFloat_AS_DOUBLE(oY0);
  double s00 = c0 + r, s01 = c1, s11 = c5 + r;
  double det = s00 * s11 - s01 * s01;
  double nis = det > 0.0 ? (s11 * eX * eX - 2.0 * s01 * eX * eY + s00 * eY * eY) / det : -1.0;
  double oX = eX + PyFloat_AS_DOUBLE(oJX), oY = eY + PyFloat_AS_DOUBLE(oJY);
  double lo = T - PyFloat_AS_DOUBLE(PV(G_CW));
  /* the consistency distance first: it reads the history only, and may
     decline before anything changed */
  double dist = -1.0;
  int fail_c = 0;
  if ( judged )
  { double got;
    if ( !consistency_core(cons, lo, T, cfixes, cmin, oX, oY, &got) )
      goto decline;
    if ( got != -1.0 )
    { dist = got;
      fail_c = dist > PyFloat_AS_DOUBLE(PV(G_CGATE));
    }
  }

  /* from here on, the Python lines' changes in their order */
  PyObject *z = NULL, *onis = PyFloat_FromDouble(nis);
  if ( onis == NULL )
    goto error;
  if ( s00 > 0.0 && s11 > 0.0 )
  { if ( (z = phx_float_tuple((const double[2]){eX / sqrt(s00), eY / sqrt(s11)}, 2)) == NULL )
      goto error_nis;
    PyObject *x = gate_call(innov, G_APPEND, z, NULL);
    if ( x == NULL )
      goto error_nis;
    Py_DECREF(x);
    if ( gate_incr(d, G_INNOV_ADDED) < 0 )
      goto error_nis;
  }
  if ( ta_fixes != 0 && nis >= 0.0 && nfixes > 0 )
  { PyObject *x = gate_call(nis_q, G_APPEND, onis, NULL);
    if ( x == NULL )
      goto error_nis;
    Py_DECREF(x);
    Py_ssize_t n = PyObject_Length(nis_q);
    if ( n < 0 )
      goto error_nis;
    if ( n >= ta_min )
    { PyObject *s = PyObject_CallOneArg(gate_fsum, nis_q);
      if ( s == NULL )
	goto error_nis;
      if ( !PyFloat_CheckExact(s) )
      { Py_DECREF(s);
	PyErr_SetString(PyExc_TypeError, "execution._predictor.gate: math.fsum gave no float");
	goto error_nis;
      }
      /* thrust_noise_scale: min(1.0, max(0.0, (m - lo) / (ref - lo))) */
      double m = PyFloat_AS_DOUBLE(s) / (double)n;
      Py_DECREF(s);
      double q = (m - ta_lo) / (ta_nis - ta_lo);
      double sc = q > 0.0 ? q : 0.0;
      sc = sc < 1.0 ? sc : 1.0;
      PyObject *osc = PyFloat_FromDouble(sc);
      if ( osc == NULL )
	goto error_nis;
      rc = PyDict_SetItem(d, gate_name[G_QF_SCALE], osc);
      if ( rc < 0 )
      { Py_DECREF(osc);
	goto error_nis;
      }
      /* if self._cint is not None: self._cint.set_q_thrust(self._q_f *
	 self._q_f_scale), both read here as the line reads them: the appends
	 and math.fsum above may have run Python code (qf, read first and
	 borrowed, may be gone) */
      PyObject *ci, *qf_now = NULL;
      if ( (rc = gate_item(d, G_CINT, &ci)) != 0 ||
	   (ci != Py_None && (rc = gate_item(d, G_QF, &qf_now)) != 0) )
      { Py_DECREF(osc);
	if ( rc > 0 )
	  PyErr_SetObject(PyExc_AttributeError, gate_name[qf_now == NULL && ci != NULL && ci != Py_None ? G_QF : G_CINT]);
	goto error_nis;
      }
      if ( ci == Py_None )
	Py_DECREF(osc);
      else
      { Py_INCREF(ci);
	Py_INCREF(qf_now);
	PyObject *oq = PyFloat_CheckExact(qf_now) ? PyFloat_FromDouble(PyFloat_AS_DOUBLE(qf_now) * sc)
						   : PyNumber_Multiply(qf_now, osc);
	Py_DECREF(qf_now);
	Py_DECREF(osc);
	x = oq == NULL ? NULL : gate_call(ci, G_SET_QT, oq, NULL);
	Py_XDECREF(oq);
	Py_DECREF(ci);
	if ( x == NULL )
	  goto error_nis;
	Py_DECREF(x);
      }
    }
  }
  if ( nis >= 0.0 && z != NULL )
  { /* self._latch is not None and self.fixes > 0 and not self._latch.on and
       self._latch.update(nis, z), read as the line reads them (latch, read
       first, may be another by now: the calls above may run Python code) */
    PyObject *f, *l;
    if ( gate_item(d, G_FIXES, &f) != 0 || gate_item(d, G_LATCH, &l) != 0 )
    { if ( !PyErr_Occurred() )
	PyErr_SetString(PyExc_AttributeError, "execution._predictor.gate: the predictor lost its fixes or latch");
      goto error_nis;
    }
    Py_INCREF(l);
    int go = l == Py_None ? 0 : PyObject_RichCompareBool(f, gate_zero, Py_GT);
    if ( go > 0 )
    { PyObject *on = PyObject_GetAttr(l, gate_name[G_ON]);
      go = on == NULL ? -1 : !PyObject_IsTrue(on) ? 1 : 0;
      if ( on != NULL && PyErr_Occurred() )
	go = -1;
      Py_XDECREF(on);
    }
    if ( go > 0 )
    { PyObject *u = gate_call(l, G_UPDATE, onis, z);
      go = u == NULL ? -1 : PyObject_IsTrue(u);
      Py_XDECREF(u);
      if ( go > 0 && PyDict_SetItem(d, gate_name[G_ENGAGE], Py_True) < 0 )
	go = -1;
    }
    Py_DECREF(l);
    if ( go < 0 )
      goto error_nis;
  }
  int fail_n = nis > PyFloat_AS_DOUBLE(PV(G_CHI2));
  long code = 1;
  if ( fail_n || fail_c )
    code = nrej >= maxrej ? 2 : 0;
  /* bisect.insort(cons, (T, oX, oY, code != 0)) and the trim */
  { PyObject *item = PyTuple_New(4);
    if ( item == NULL )
      goto error_nis;
    PyObject *a = PyFloat_FromDouble(oX), *b = PyFloat_FromDouble(oY);
    if ( a == NULL || b == NULL )
    { Py_XDECREF(a);
      Py_XDECREF(b);
      Py_DECREF(item);
      goto error_nis;
    }
    Py_INCREF(args[2]);
    PyTuple_SET_ITEM(item, 0, args[2]);
    PyTuple_SET_ITEM(item, 1, a);
    PyTuple_SET_ITEM(item, 2, b);
    PyObject *acc = code != 0 ? Py_True : Py_False;
    Py_INCREF(acc);
    PyTuple_SET_ITEM(item, 3, acc);
    Py_ssize_t l = 0, h = PyList_GET_SIZE(cons);
    int bad = 0;
    while ( l < h )			/* _bisect's insort_right: item < cons[mid] */
    { Py_ssize_t mid = (l + h) / 2;
      PyObject *at = PyList_GET_ITEM(cons, mid);
      Py_INCREF(at);
      int lt = PyObject_RichCompareBool(item, at, Py_LT);
      Py_DECREF(at);
      if ( lt < 0 )
      { bad = 1;
	break;
      }
      if ( lt )
	h = mid;
      else
	l = mid + 1;
      if ( h > PyList_GET_SIZE(cons) )
	h = PyList_GET_SIZE(cons);
    }
    if ( !bad && PyList_Insert(cons, l, item) < 0 )
      bad = 1;
    Py_DECREF(item);
    if ( !bad )
    { /* len(cons) - 4 * kf_consistency_fixes as Python's ints give it: 4 *
	 cfixes in a long overflows beyond LONG_MAX / 4 (all kept) and below
	 -(LONG_MAX / 4) (all dropped) */
      Py_ssize_t size = PyList_GET_SIZE(cons);
      Py_ssize_t drop = cfixes >= LONG_MAX / 4 ? 0 : cfixes <= -(LONG_MAX / 4) ? size : size - 4 * cfixes;
      if ( drop > 0 && PyList_SetSlice(cons, 0, drop, NULL) < 0 )
	bad = 1;
    }
    if ( bad )
      goto error_nis;
  }
  if ( code )
  { PyObject *zero = PyLong_FromLong(0);
    if ( zero == NULL )
      goto error_nis;
    rc = PyDict_SetItem(d, gate_name[G_REJECTS], zero);
    Py_DECREF(zero);
    if ( rc < 0 )
      goto error_nis;
  }
  else if ( gate_incr(d, G_REJECTS) < 0 || gate_incr(d, G_REJECTED) < 0 )
    goto error_nis;
  { PyObject *ocode = PyLong_FromLong(code), *of = PyFloat_FromDouble(1.0), *od = PyFloat_FromDouble(dist);
    if ( ocode != NULL && of != NULL && od != NULL )
      res = PyTuple_Pack(4, ocode, of, onis, od);
    Py_XDECREF(ocode);
    Py_XDECREF(of);
    Py_XDECREF(od);
  }
error_nis:
  Py_DECREF(onis);
  Py_XDECREF(z);
  goto out;
rc_out:
  if ( rc < 0 )
    goto error;
decline:
  res = Py_None;
  Py_INCREF(res);
  goto out;
error:
  res = NULL;
out:
  for(int i = 0; i <= G_MAXREJ - G_TA_FIXES; i++)
    Py_XDECREF(pv[i]);
  for(int i = 0; i < 4; i++)
    Py_XDECREF(held[i]);
  Py_XDECREF(p);
  Py_DECREF(d);
  return res;
#undef GET
#undef PV
}

/* What execution/_law.c's compiled tick takes from this module (the capsule
   "execution._predictor.STEP_API"): the sizes it checks its arguments by,
   and step_record. */
typedef struct
{ int k_n;					/* the constants' doubles, K_N */
  int r_n;					/* a history record's items, R_N */
  /* where the compiled tick reads and writes a record (Predictor.estimate,
     current, shafts, variances and set_control) */
  int r_t, r_x, r_y, r_u, r_v, r_cx, r_cy, r_o1, r_c, r_w1, r_qt, r_dr, r_st;
  PyObject *(*step_record)(PyObject *kb, PyObject *a, PyObject *pt, PyObject *ppsi,
			   PyObject *pr, PyObject *pgrace);
} step_api;

static const step_api STEP_API =
{ K_N, R_N, R_T, R_X, R_Y, R_U, R_V, R_CX, R_CY, R_O1, R_C, R_W1, R_QT, R_DR, R_ST,
  step_record };

static PyMethodDef methods[] =
{ { "step", (PyCFunction)(void(*)(void))py_step, METH_FASTCALL,
    "step(k, a, t, psi, r, grace) -> the next history record or None: a predictor tick "
    "without a fix to apply (execution.predictor.Predictor.step)." },
  { "replay", (PyCFunction)(void(*)(void))py_replay, METH_FASTCALL,
    "replay(k, hist, m, end, te, grace) -> m: the stored ticks of a fix's replay before te "
    "carried in one call (execution.predictor.Predictor._replay_fix)." },
  { "fix_update", (PyCFunction)(void(*)(void))py_fix_update, METH_FASTCALL,
    "fix_update(state, Xv, Yv, T, r, position_only) -> the state after the fix or None: "
    "execution.predictor.Predictor._update in 'kalman' mode on a 4 x 4 state." },
  { "kalman_update", (PyCFunction)(void(*)(void))py_kalman_update, METH_FASTCALL,
    "kalman_update(x, C, z, r, position_only) -> (x, C) or None: a position fix's Kalman "
    "update (execution.predictor.kalman_update)." },
  { "noise_limited", (PyCFunction)(void(*)(void))py_noise_limited, METH_FASTCALL,
    "noise_limited(innov, n, threshold) -> bool or None: the zero-mean t test of the last n "
    "innovations (execution.innovation_test.noise_limited)." },
  { "trim", (PyCFunction)(void(*)(void))py_trim, METH_FASTCALL,
    "trim(hist, applied, history_s) -> True, False or None: the history's trim "
    "(execution.predictor.Predictor._trim), the dropped records kept for the record step." },
  { "consistency", (PyCFunction)(void(*)(void))py_consistency, METH_FASTCALL,
    "consistency(cons, lo, T, nfix, nmin, oX, oY) -> float or None: the consistency gate's "
    "distance from the recent fixes' median (execution.predictor.Predictor._gate)." },
  { "gate", (PyCFunction)(void(*)(void))py_gate, METH_FASTCALL,
    "gate(pred, state, T, Xv, Yv, r, station) -> (accepted, r_scale, nis, dist_m) or None: "
    "a new fix's gates with the predictor's state (execution.predictor.Predictor._gate)." },
  { "find", (PyCFunction)(void(*)(void))py_find, METH_FASTCALL,
    "find(hist, T) -> j or None: the history record at or before T "
    "(execution.predictor.Predictor._index)." },
  { "adv_state", (PyCFunction)(void(*)(void))py_adv_state, METH_FASTCALL,
    "adv_state(k, state, a, t0, t1, kpsi, grace) -> the state tuple at t1 or None: one "
    "interval of a 4 x 4 state (execution.predictor.Predictor._adv)." },
  { "adv", (PyCFunction)(void(*)(void))py_adv, METH_FASTCALL,
    "adv(k, X, Y, u, v, P, cX, cY, o1, o2, o3, o4, C, w1, w2, w3, w4, t0, t1, ta, psia, kpsi, "
    "bu, bv, station) -> 25-tuple or None: one predictor interval (execution.predictor_c)." },
  { NULL, NULL, 0, NULL }
};

static struct PyModuleDef module =
{ PyModuleDef_HEAD_INIT, "_predictor",
  "The execution predictor's interval, compiled (execution/predictor_c.py).",
  -1, methods, NULL, NULL, NULL, NULL
};

PyMODINIT_FUNC
PyInit__predictor(void)
{ PyObject *m = PyModule_Create(&module);
  if ( m == NULL )
    return NULL;
  PyObject *cap = PyCapsule_New((void *)&STEP_API, "execution._predictor.STEP_API", NULL);
  if ( cap == NULL || PyModule_AddObject(m, "STEP_API", cap) < 0 )
  { Py_XDECREF(cap);
    Py_DECREF(m);
    return NULL;
  }
  return m;
}
