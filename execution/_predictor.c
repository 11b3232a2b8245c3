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
  if ( phx_intern_names(GATE_NAME, G_NNAMES, gate_name) < 0 )
    return -1;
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

/* ---- a new delayed fix, whole (Predictor.add_fix -> _replay_fix ->
   _replay_new) ---------------------------------------------------------- */

/* The predictor's methods whose lines fix_new makes (checked to be the
   class's own, and not replaced on the instance, at each call), then the
   names it reads and calls. */
static const char *const FN_NAME[] =
{ "add_fix", "_replay_fix", "_index", "_replay_new", "_kpsi", "_adv", "_gate", "_update",
  "_r_used", "fix_var", "_replay_rest",
  "_engage", "_hist", "_applied", "_cint", "_gain", "_one_fix_path", "_grace", "_mode",
  "_cstate", "_cur_on", "p", "fixes", "replay", "adv_state", "apply_at_arrival",
  "fix_var_source", "kf_fix_var_m2", "kf_fix_var_scale", "kf_fix_var_floor_m2",
  "sonar_var_m2", "kf_station_position_only", "kalman", "fixed", "FIND", "GATE", "FIX_UPDATE",
  "_gate_python", "_update_python", "_adv_python", "append",
  "t_detect", "t_applied", "X_v", "Y_v", "X_hat_before", "Y_hat_before", "X_hat_after",
  "Y_hat_after", "u_hat_before", "v_hat_before", "u_hat_after", "v_hat_after", "R_m2",
  "accepted", "nis", "gate_dist_m" };
enum
{ F_ADD_FIX, F_REPLAY_FIX, F_INDEX, F_REPLAY_NEW, F_KPSI, F_ADV, F_GATE, F_UPDATE, F_R_USED,
  F_FIX_VAR, F_REPLAY_REST, F_NMETHODS,
  F_ENGAGE = F_NMETHODS, F_HIST, F_APPLIED, F_CINT, F_GAIN, F_ONE_FIX, F_GRACE, F_MODE,
  F_CSTATE, F_CUR_ON, F_P, F_FIXES, F_REPLAY, F_ADV_STATE, F_AT_ARRIVAL,
  F_VAR_SOURCE, F_VAR_M2, F_VAR_SCALE, F_VAR_FLOOR, F_SONAR_VAR, F_POS_ONLY, F_KALMAN, F_FIXED,
  F_PC_FIND, F_PC_GATE, F_PC_FIX_UPDATE, F_GATE_PY, F_UPDATE_PY, F_ADV_PY, F_APPEND,
  F_REC0, F_NNAMES = F_REC0 + 16
};
static PyObject *fn_name[F_NNAMES];
static PyObject *fn_one, *fn_inf;		/* 1 and math.inf */

static int
fn_names(void)
{ if ( fn_inf != NULL )
    return 0;
  if ( phx_intern_names(FN_NAME, F_NNAMES, fn_name) < 0 )
    return -1;
  if ( fn_one == NULL && (fn_one = PyLong_FromLong(1)) == NULL )
    return -1;
  return (fn_inf = PyFloat_FromDouble(INFINITY)) == NULL ? -1 : 0;
}

/* What a call works with: the predictor, its dict, execution.predictor_c's
   dict (its FIND, GATE and FIX_UPDATE read where the Python lines read
   them), the fix. */
typedef struct
{ PyObject *pred, *d, *pc;
  PyObject *T, *Xv, *Yv, *var;
} fix_call;

/* d[name] as a new reference: 0 with *o, 1 absent, -1 error */
static int
fn_get(PyObject *d, int name, PyObject **o)
{ *o = PyDict_GetItemWithError(d, fn_name[name]);
  if ( *o == NULL )
    return PyErr_Occurred() ? -1 : 1;
  Py_INCREF(*o);
  return 0;
}

/* self.name (the instance's dict, as the lines read it): a new reference or
   NULL with an AttributeError where it has gone */
static PyObject *
fn_attr(fix_call *c, int name)
{ PyObject *o;
  int rc = fn_get(c->d, name, &o);
  if ( rc > 0 )
    PyErr_SetObject(PyExc_AttributeError, fn_name[name]);
  return rc == 0 ? o : NULL;
}

/* self.name(args...): a new reference or NULL */
static PyObject *
fn_method(fix_call *c, int name, PyObject **argv, size_t n)
{ PyObject *a[9];
  a[0] = c->pred;
  for(size_t i = 0; i < n; i++)
    a[i + 1] = argv[i];
  return PyObject_VectorcallMethod(fn_name[name], a, n + 1, NULL);
}

/* self.fix_var(var): `var is None or p.fix_var_source == "fixed"`:
   p.kf_fix_var_m2, else max(p.kf_fix_var_scale * var, p.kf_fix_var_floor_m2),
   Python's operations on the objects; a new reference or NULL */
static PyObject *
fn_fix_var(fix_call *c)
{ PyObject *p = PyObject_GetAttr(c->pred, fn_name[F_P]), *res = NULL;
  if ( p == NULL )
    return NULL;
  int fixed = 1;
  if ( c->var != Py_None )
  { PyObject *src = PyObject_GetAttr(p, fn_name[F_VAR_SOURCE]);
    fixed = src == NULL ? -1 : PyObject_RichCompareBool(src, fn_name[F_FIXED], Py_EQ);
    Py_XDECREF(src);
  }
  if ( fixed > 0 )
    res = PyObject_GetAttr(p, fn_name[F_VAR_M2]);
  else if ( fixed == 0 )
  { PyObject *sc = PyObject_GetAttr(p, fn_name[F_VAR_SCALE]);
    PyObject *a = sc ? PyNumber_Multiply(sc, c->var) : NULL;
    PyObject *b = a ? PyObject_GetAttr(p, fn_name[F_VAR_FLOOR]) : NULL;
    if ( b != NULL )
    { int gt = PyObject_RichCompareBool(b, a, Py_GT);	/* max(a, b): b only when b > a */
      res = gt < 0 ? NULL : Py_NewRef(gt ? b : a);
    }
    Py_XDECREF(sc);
    Py_XDECREF(a);
    Py_XDECREF(b);
  }
  Py_DECREF(p);
  return res;
}

/* self._r_used(var): self.fix_var(var) if self._mode == "kalman" else
   self.p.sonar_var_m2; a new reference or NULL */
static PyObject *
fn_r_used(fix_call *c)
{ PyObject *mode = fn_attr(c, F_MODE);
  if ( mode == NULL )
    return NULL;
  int kalman = PyObject_RichCompareBool(mode, fn_name[F_KALMAN], Py_EQ);
  Py_DECREF(mode);
  if ( kalman != 0 )
    return kalman < 0 ? NULL : fn_fix_var(c);
  PyObject *p = PyObject_GetAttr(c->pred, fn_name[F_P]);
  if ( p == NULL )
    return NULL;
  PyObject *res = PyObject_GetAttr(p, fn_name[F_SONAR_VAR]);
  Py_DECREF(p);
  return res;
}

/* Predictor._adv(state, rec, t0, t1, kpsi): the compiled interval's
   adv_state (self._cint's, when it has one and not self._gain), where it
   answers None the method _adv_python (the lines). A new reference or NULL. */
static PyObject *
fn_adv(fix_call *c, PyObject *state, PyObject *rec, PyObject *t0, PyObject *t1, PyObject *kpsi)
{ PyObject *cint = fn_attr(c, F_CINT), *out = NULL;
  if ( cint == NULL )
    return NULL;
  if ( cint != Py_None )
  { PyObject *adv = PyObject_GetAttr(cint, fn_name[F_ADV_STATE]);
    int go = adv == NULL ? -1 : adv != Py_None;
    if ( go > 0 )
    { PyObject *gain = fn_attr(c, F_GAIN);
      go = gain == NULL ? -1 : !PyObject_IsTrue(gain);
      if ( gain != NULL && PyErr_Occurred() )
	go = -1;
      Py_XDECREF(gain);
    }
    if ( go > 0 )
    { PyObject *grace = fn_attr(c, F_GRACE);
      PyObject *a[6] = {state, rec, t0, t1, kpsi, grace};
      out = grace ? PyObject_Vectorcall(adv, a, 6, NULL) : NULL;
      Py_XDECREF(grace);
      if ( out == Py_None )
	Py_CLEAR(out);
      else if ( out == NULL )
	go = -1;
    }
    Py_XDECREF(adv);
    if ( go < 0 )
    { Py_DECREF(cint);
      return NULL;
    }
  }
  Py_DECREF(cint);
  if ( out != NULL )
    return out;
  PyObject *a[5] = {state, rec, t0, t1, kpsi};
  return fn_method(c, F_ADV_PY, a, 5);
}

/* `self._kpsi(m)` with the history's records m and m + 1 (exact lists of
   R_N, their times and headings exact floats): wrap_pi(b[PSI] - a[PSI]) /
   (b[T] - a[T]); NULL with no error set where the lines would raise or the
   items are not such (the caller then calls the method), else a new float. */
static PyObject *
fn_kpsi_of(PyObject *a, PyObject *b)
{ double ta, tb, pa, pb;
  if ( !PyList_CheckExact(a) || PyList_GET_SIZE(a) != R_N || !PyList_CheckExact(b) ||
       PyList_GET_SIZE(b) != R_N || rec_float(a, R_T, &ta) < 0 || rec_float(b, R_T, &tb) < 0 ||
       rec_float(a, R_PSI, &pa) < 0 || rec_float(b, R_PSI, &pb) < 0 )
    return NULL;
  double dpsi = pb - pa, dt = tb - ta;
  if ( !isfinite(dpsi) || dt == 0.0 )		/* fmod of an infinity raises, and / 0.0 */
    return NULL;
  return PyFloat_FromDouble(phx_wrap_finite(dpsi) / dt);
}

/* self._kpsi(m): new reference or NULL */
static PyObject *
fn_kpsi(fix_call *c, Py_ssize_t m)
{ PyObject *hist = fn_attr(c, F_HIST), *res = NULL;
  if ( hist == NULL )
    return NULL;
  if ( PyList_CheckExact(hist) && m >= 0 && m + 1 < PyList_GET_SIZE(hist) )
    res = fn_kpsi_of(PyList_GET_ITEM(hist, m), PyList_GET_ITEM(hist, m + 1));
  Py_DECREF(hist);
  if ( res != NULL || PyErr_Occurred() )
    return res;
  PyObject *om = PyLong_FromSsize_t(m);
  if ( om == NULL )
    return NULL;
  res = fn_method(c, F_KPSI, &om, 1);
  Py_DECREF(om);
  return res;
}

/* rec[X:S_END] = value (the lines' slice assignment): 0 or -1 */
static int
fn_set_state(PyObject *rec, PyObject *value)
{ if ( PyList_CheckExact(rec) )
    return PyList_SetSlice(rec, R_X, R_CA + 1, value);
  PyObject *lo = PyLong_FromLong(R_X), *hi = PyLong_FromLong(R_CA + 1);
  PyObject *sl = lo && hi ? PySlice_New(lo, hi, NULL) : NULL;
  int rc = sl ? PyObject_SetItem(rec, sl, value) : -1;
  Py_XDECREF(lo);
  Py_XDECREF(hi);
  Py_XDECREF(sl);
  return rc;
}

/* tuple(rec[X:S_END]): a new reference or NULL */
static PyObject *
fn_state_of(PyObject *rec)
{ PyObject *s = PySequence_GetSlice(rec, R_X, R_CA + 1);
  if ( s == NULL )
    return NULL;
  PyObject *t = PySequence_Tuple(s);
  Py_DECREF(s);
  return t;
}

/* seq[i] for a Python int index: a new reference or NULL */
static PyObject *
fn_item(PyObject *seq, Py_ssize_t i)
{ return PySequence_GetItem(seq, i);
}

/* Predictor._gate(state, T, Xv, Yv, var, station): predictor_c.GATE(self,
   state, T, Xv, Yv, self._r_used(var), station) when self._cint and GATE
   are not None, where it answers None the method _gate_python; a new
   reference or NULL */
static PyObject *
fn_gate(fix_call *c, PyObject *state, PyObject *station)
{ PyObject *cint = fn_attr(c, F_CINT), *got = NULL;
  if ( cint == NULL )
    return NULL;
  int go = cint != Py_None;
  Py_DECREF(cint);
  if ( go )
  { PyObject *gate = PyDict_GetItemWithError(c->pc, fn_name[F_PC_GATE]);
    if ( gate == NULL )
    { if ( !PyErr_Occurred() )
	PyErr_SetObject(PyExc_AttributeError, fn_name[F_PC_GATE]);
      return NULL;
    }
    if ( gate != Py_None )
    { Py_INCREF(gate);
      PyObject *r = fn_r_used(c);
      if ( r != NULL )
      { PyObject *a[7] = {c->pred, state, c->T, c->Xv, c->Yv, r, station};
	got = PyObject_Vectorcall(gate, a, 7, NULL);
	Py_DECREF(r);
      }
      Py_DECREF(gate);
      if ( got == NULL )
	return NULL;
      if ( got != Py_None )
	return got;
      Py_DECREF(got);
    }
  }
  PyObject *a[6] = {state, c->T, c->Xv, c->Yv, c->var, station};
  return fn_method(c, F_GATE_PY, a, 6);
}

/* the truth of a bool-like attribute self.name: 1, 0, -1 error */
static int
fn_truth(fix_call *c, int name)
{ PyObject *o = fn_attr(c, name);
  if ( o == NULL )
    return -1;
  int b = PyObject_IsTrue(o);
  Py_DECREF(o);
  return b;
}

/* Predictor._update(state, Xv, Yv, T, var, r_scale, station): predictor_c.
   FIX_UPDATE(state, Xv, Yv, T, self.fix_var(var) * r_scale, station and
   self.p.kf_station_position_only) where the lines' test holds, where it
   does not or the call answers None the method _update_python; a new
   reference or NULL */
static PyObject *
fn_update(fix_call *c, PyObject *state, PyObject *r_scale, PyObject *station)
{ PyObject *fu = PyDict_GetItemWithError(c->pc, fn_name[F_PC_FIX_UPDATE]), *out = NULL;
  if ( fu == NULL )
  { if ( !PyErr_Occurred() )
      PyErr_SetObject(PyExc_AttributeError, fn_name[F_PC_FIX_UPDATE]);
    return NULL;
  }
  Py_INCREF(fu);
  /* fu is not None and self._cint is not None and self._mode == "kalman"
     and not self._cstate and not (self._cur_on and state[Q]) and
     state[CA] is None, evaluated as `and` does, left to right */
  int go = fu != Py_None;
  if ( go > 0 )
  { PyObject *cint = fn_attr(c, F_CINT);
    go = cint == NULL ? -1 : cint != Py_None;
    Py_XDECREF(cint);
  }
  if ( go > 0 )
  { PyObject *mode = fn_attr(c, F_MODE);
    go = mode == NULL ? -1 : PyObject_RichCompareBool(mode, fn_name[F_KALMAN], Py_EQ);
    Py_XDECREF(mode);
  }
  if ( go > 0 )
  { int b = fn_truth(c, F_CSTATE);
    go = b < 0 ? -1 : !b;
  }
  if ( go > 0 )
  { int b = fn_truth(c, F_CUR_ON);
    if ( b > 0 )
    { PyObject *q = fn_item(state, S_Q);
      b = q == NULL ? -1 : PyObject_IsTrue(q);
      Py_XDECREF(q);
    }
    go = b < 0 ? -1 : !b;
  }
  if ( go > 0 )
  { PyObject *ca = fn_item(state, S_CA);
    go = ca == NULL ? -1 : ca == Py_None;
    Py_XDECREF(ca);
  }
  if ( go > 0 )
  { PyObject *fv = fn_fix_var(c), *r = fv ? PyNumber_Multiply(fv, r_scale) : NULL, *po = NULL;
    Py_XDECREF(fv);
    if ( r != NULL )
    { int st = PyObject_IsTrue(station);
      if ( st == 0 )
	po = Py_NewRef(station);
      else if ( st > 0 )
      { PyObject *p = PyObject_GetAttr(c->pred, fn_name[F_P]);
	po = p ? PyObject_GetAttr(p, fn_name[F_POS_ONLY]) : NULL;
	Py_XDECREF(p);
      }
    }
    if ( po != NULL )
    { PyObject *a[6] = {state, c->Xv, c->Yv, c->T, r, po};
      out = PyObject_Vectorcall(fu, a, 6, NULL);
      Py_DECREF(po);
    }
    Py_XDECREF(r);
    if ( out == NULL )
      go = -1;
    else if ( out == Py_None )
      Py_CLEAR(out);
  }
  Py_DECREF(fu);
  if ( go < 0 )
    return NULL;
  if ( out != NULL )
    return out;
  PyObject *a[7] = {state, c->Xv, c->Yv, c->T, c->var, r_scale, station};
  return fn_method(c, F_UPDATE_PY, a, 7);
}

/* Predictor._replay_rest(hist, m, replay): 0, or -1 with an error */
static int
fn_replay_rest(fix_call *c, PyObject *hist, Py_ssize_t m, PyObject *replay)
{ Py_ssize_t end = PyObject_Length(hist);
  if ( end < 0 )
    return -1;
  end -= 1;
  while ( m < end )
  { if ( replay != Py_None )
    { PyObject *grace = fn_attr(c, F_GRACE), *om = PyLong_FromSsize_t(m),
	       *oend = PyLong_FromSsize_t(end), *m2 = NULL;
      if ( grace != NULL && om != NULL && oend != NULL )
      { PyObject *a[5] = {hist, om, oend, fn_inf, grace};
	m2 = PyObject_Vectorcall(replay, a, 5, NULL);
      }
      int ne = m2 == NULL ? -1 : PyObject_RichCompareBool(m2, om, Py_NE);
      Py_ssize_t mv = ne > 0 ? PyNumber_AsSsize_t(m2, PyExc_OverflowError) : m;
      Py_XDECREF(grace);
      Py_XDECREF(om);
      Py_XDECREF(oend);
      Py_XDECREF(m2);
      if ( ne < 0 || (mv == -1 && PyErr_Occurred()) )
	return -1;
      if ( ne > 0 )
      { m = mv;
	continue;
      }
    }
    /* the Python lines' tick: b[X:S_END] = self._adv(tuple(a[X:S_END]), a,
       a[T], b[T], self._kpsi(m - 1)) */
    PyObject *a = fn_item(hist, m), *b = a ? fn_item(hist, m + 1) : NULL;
    PyObject *st = NULL, *t0 = NULL, *t1 = NULL, *kpsi = NULL, *nw = NULL;
    m += 1;
    int rc = -1;
    if ( b != NULL && (st = fn_state_of(a)) != NULL && (t0 = fn_item(a, R_T)) != NULL &&
	 (t1 = fn_item(b, R_T)) != NULL && (kpsi = fn_kpsi(c, m - 1)) != NULL &&
	 (nw = fn_adv(c, st, a, t0, t1, kpsi)) != NULL )
      rc = fn_set_state(b, nw);
    Py_XDECREF(a);
    Py_XDECREF(b);
    Py_XDECREF(st);
    Py_XDECREF(t0);
    Py_XDECREF(t1);
    Py_XDECREF(kpsi);
    Py_XDECREF(nw);
    if ( rc < 0 )
      return -1;
  }
  return 0;
}

/* self.replay's value of the compiled interval (self._cint.replay): a new
   reference or NULL */
static PyObject *
fn_cint_replay(fix_call *c)
{ PyObject *cint = fn_attr(c, F_CINT);
  if ( cint == NULL )
    return NULL;
  PyObject *r = PyObject_GetAttr(cint, fn_name[F_REPLAY]);
  Py_DECREF(cint);
  return r;
}

/* The Python entry fix_new(spec, pred, T, Xv, Yv, var) -> the fix's record
   or None: Predictor.add_fix(T, Xv, Yv, var) of a new fix delayed into the
   stored history with none applied after the record before it, the usual
   delayed fix: the lines of add_fix, _replay_fix, _index, _replay_new,
   _kpsi, _adv, _gate, _update, _r_used, fix_var and _replay_rest made here
   in their order, calling what they call (the compiled interval's
   adv_state and replay, predictor_c's FIND, GATE and FIX_UPDATE, read where
   the lines read them), and where one of those answers None the method that
   stands for the rest of the lines (_adv_python, _gate_python,
   _update_python).  spec: (the Predictor class, FixRecord, the class's own
   functions of those eleven names in that order, execution.predictor_c's
   dict).  None, before anything changed, where add_fix's own lines must
   run: pred not of that class exactly or one of the eleven replaced (on
   the class or the instance), T, Xv, Yv not exact finite floats or var not
   one or None, a current state to engage, no history, apply_at_arrival, a
   fix after the last tick or older than the history, a fix applied after
   the record before T, the one-fix path off, kf_lag_gain, no compiled
   interval or replay, FIND declining, a record or item not of the types
   the Python code makes. */
static PyObject *
py_fix_new(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{ (void)self;
  if ( nargs != 6 )
  { PyErr_Format(PyExc_TypeError, "fix_new takes 6 arguments, got %zd", nargs);
    return NULL;
  }
  PyObject *spec = args[0], *pred = args[1];
  if ( !PyTuple_CheckExact(spec) || PyTuple_GET_SIZE(spec) != 4 ||
       !PyType_Check(PyTuple_GET_ITEM(spec, 0)) || !PyType_Check(PyTuple_GET_ITEM(spec, 1)) ||
       !PyTuple_CheckExact(PyTuple_GET_ITEM(spec, 2)) ||
       PyTuple_GET_SIZE(PyTuple_GET_ITEM(spec, 2)) != F_NMETHODS ||
       !PyDict_CheckExact(PyTuple_GET_ITEM(spec, 3)) )
  { PyErr_SetString(PyExc_TypeError, "fix_new: spec must be (class, record type, methods, dict)");
    return NULL;
  }
  if ( fn_names() < 0 )
    return NULL;
  PyTypeObject *cls = (PyTypeObject *)PyTuple_GET_ITEM(spec, 0);
  PyTypeObject *rtype = (PyTypeObject *)PyTuple_GET_ITEM(spec, 1);
  PyObject *meths = PyTuple_GET_ITEM(spec, 2);
  PyObject *oT = args[2], *oXv = args[3], *oYv = args[4], *ovar = args[5];
  if ( Py_TYPE(pred) != cls || !PyType_IsSubtype(rtype, &PyDict_Type) ||
       rtype->tp_init != PyDict_Type.tp_init || rtype->tp_new != PyDict_Type.tp_new ||
       !PyFloat_CheckExact(oT) || !PyFloat_CheckExact(oXv) || !PyFloat_CheckExact(oYv) ||
       (ovar != Py_None && !PyFloat_CheckExact(ovar)) )
    Py_RETURN_NONE;
  double T = PyFloat_AS_DOUBLE(oT);
  if ( !isfinite(T) || !isfinite(PyFloat_AS_DOUBLE(oXv)) || !isfinite(PyFloat_AS_DOUBLE(oYv)) )
    Py_RETURN_NONE;
  for(int i = 0; i < F_NMETHODS; i++)	/* the lines made here are the class's */
  { if ( _PyType_Lookup(cls, fn_name[i]) != PyTuple_GET_ITEM(meths, i) )
      Py_RETURN_NONE;
  }
  PyObject *d = PyObject_GenericGetDict(pred, NULL);
  if ( d == NULL )
    return NULL;
  fix_call c = { pred, d, PyTuple_GET_ITEM(spec, 3), oT, oXv, oYv, ovar };
  PyObject *hist = NULL, *last = NULL, *p = NULL, *cint = NULL, *jo = NULL, *oaT = NULL;
  PyObject *a = NULL, *applied = NULL, *replay = NULL, *station = NULL, *state = NULL;
  PyObject *kpsi = NULL, *g = NULL, *nw = NULL, *rec = NULL, *res = NULL, *o = NULL;
  PyObject *g0 = NULL, *g1 = NULL, *g2 = NULL, *g3 = NULL, *r = NULL, *R = NULL, *ot_now = NULL;
  int rc;
#define FGET(name, var) do { if ( (rc = fn_get(d, name, &var)) != 0 ) goto rc_out; } while ( 0 )
#define DECLINE_UNLESS(cond) do { if ( !(cond) ) goto decline; } while ( 0 )
  for(int i = 0; i < F_NMETHODS; i++)	/* nor replaced on the instance */
  { if ( PyDict_GetItemWithError(d, fn_name[i]) != NULL )
      goto decline;
    if ( PyErr_Occurred() )
      goto error;
  }
  /* add_fix: `if self._engage` (no), `if not self._hist` (a history),
     t_last, `if self.p.apply_at_arrival` (no), T > t_last (no), T older
     than the history (no) */
  FGET(F_ENGAGE, o);
  DECLINE_UNLESS(o == Py_False);
  Py_CLEAR(o);
  FGET(F_HIST, hist);
  DECLINE_UNLESS(PyList_CheckExact(hist) && PyList_GET_SIZE(hist) > 0);
  last = Py_NewRef(PyList_GET_ITEM(hist, PyList_GET_SIZE(hist) - 1));
  DECLINE_UNLESS(PyList_CheckExact(last) && PyList_GET_SIZE(last) == R_N &&
		 PyFloat_CheckExact(PyList_GET_ITEM(last, R_T)));
  ot_now = Py_NewRef(PyList_GET_ITEM(last, R_T));
  FGET(F_P, p);
  if ( (o = PyObject_GetAttr(p, fn_name[F_AT_ARRIVAL])) == NULL )
    goto error;
  DECLINE_UNLESS(o == Py_False);
  Py_CLEAR(o);
  DECLINE_UNLESS(T <= PyFloat_AS_DOUBLE(ot_now));
  /* self._hist[0][T] as the lines read it, after self.p (whose lookup may
     have run Python code that changed the history) */
  DECLINE_UNLESS(PyList_GET_SIZE(hist) > 0);
  { PyObject *first = PyList_GET_ITEM(hist, 0);
    DECLINE_UNLESS(PyList_CheckExact(first) && PyList_GET_SIZE(first) == R_N &&
		   PyFloat_CheckExact(PyList_GET_ITEM(first, R_T)) &&
		   !(T < PyFloat_AS_DOUBLE(PyList_GET_ITEM(first, R_T))));
  }
  /* _replay_fix: j = self._index(T) (FIND, with self._cint), a = hist[j] */
  FGET(F_CINT, cint);
  DECLINE_UNLESS(cint != Py_None);
  { PyObject *find = PyDict_GetItemWithError(c.pc, fn_name[F_PC_FIND]);
    if ( find == NULL && PyErr_Occurred() )
      goto error;
    DECLINE_UNLESS(find != NULL && find != Py_None);
    Py_INCREF(find);
    PyObject *fa[2] = {hist, oT};
    jo = PyObject_Vectorcall(find, fa, 2, NULL);
    Py_DECREF(find);
    if ( jo == NULL )
      goto error;
  }
  DECLINE_UNLESS(PyLong_CheckExact(jo));
  Py_ssize_t j = PyLong_AsSsize_t(jo);
  if ( j == -1 && PyErr_Occurred() )
  { if ( !PyErr_ExceptionMatches(PyExc_OverflowError) )
      goto error;
    PyErr_Clear();			/* no list has it: the lines' hist[j] raises */
    goto decline;
  }
  /* the history may have been changed by a FIND that is not the compiled one */
  DECLINE_UNLESS(j >= 0 && j < PyList_GET_SIZE(hist));
  a = Py_NewRef(PyList_GET_ITEM(hist, j));
  DECLINE_UNLESS(PyList_CheckExact(a) && PyList_GET_SIZE(a) == R_N &&
		 PyFloat_CheckExact(PyList_GET_ITEM(a, R_T)));
  oaT = Py_NewRef(PyList_GET_ITEM(a, R_T));	/* held: a lookup below may replace it */
  double aT = PyFloat_AS_DOUBLE(oaT);
  /* k = bisect.bisect_right(self._applied, (a[T], inf, inf)) == len: the
     same probes; (aT, inf, inf) < e is aT < e[0] for exact floats that
     differ (equal ones, or a NaN, go to the Python lines) */
  FGET(F_APPLIED, applied);
  DECLINE_UNLESS(PyList_CheckExact(applied));
  { Py_ssize_t lo = 0, hi = PyList_GET_SIZE(applied);
    while ( lo < hi )
    { Py_ssize_t mid = (lo + hi) / 2;
      PyObject *e = PyList_GET_ITEM(applied, mid);
      DECLINE_UNLESS(PyTuple_CheckExact(e) && PyTuple_GET_SIZE(e) >= 1 &&
		     PyFloat_CheckExact(PyTuple_GET_ITEM(e, 0)));
      double e0 = PyFloat_AS_DOUBLE(PyTuple_GET_ITEM(e, 0));
      DECLINE_UNLESS(aT < e0 || aT > e0);
      if ( aT < e0 )
	hi = mid;
      else
	lo = mid + 1;
    }
    DECLINE_UNLESS(lo == PyList_GET_SIZE(applied));
  }
  /* cint.replay is not None and not self._gain and self._one_fix_path */
  if ( (replay = PyObject_GetAttr(cint, fn_name[F_REPLAY])) == NULL )
    goto error;
  DECLINE_UNLESS(replay != Py_None);
  Py_CLEAR(replay);
  FGET(F_GAIN, o);
  DECLINE_UNLESS(o == Py_False);
  Py_CLEAR(o);
  FGET(F_ONE_FIX, o);
  DECLINE_UNLESS(o == Py_True);
  Py_CLEAR(o);

  /* _replay_new: the state carried to T (record j's own at T = t_j) */
  station = Py_NewRef(PyList_GET_ITEM(a, R_ST));
  int at_tick = T == aT;
  if ( (state = PyList_GetSlice(a, R_X, R_CA + 1)) == NULL )
    goto error;
  Py_SETREF(state, PyList_AsTuple(state));
  if ( state == NULL )
    goto error;
  if ( !at_tick )
  { if ( (kpsi = fn_kpsi(&c, j)) == NULL )
      goto error;
    PyObject *s2 = fn_adv(&c, state, a, oaT, oT, kpsi);
    if ( s2 == NULL )
      goto error;
    Py_SETREF(state, s2);
  }
  /* from here on, the lines' changes in their order: the gates, the update
     and its counters, the record, the replay */
  if ( (g = fn_gate(&c, state, station)) == NULL ||
       (g0 = PySequence_GetItem(g, 0)) == NULL || (g1 = PySequence_GetItem(g, 1)) == NULL )
    goto error;
  nw = Py_NewRef(state);
  if ( (rc = PyObject_IsTrue(g0)) < 0 )
    goto error;
  if ( rc )
  { Py_SETREF(nw, fn_update(&c, state, g1, station));
    if ( nw == NULL )
      goto error;
    /* self.fixes += 1 */
    PyObject *f = PyObject_GetAttr(pred, fn_name[F_FIXES]), *f1 = f ? PyNumber_InPlaceAdd(f, fn_one) : NULL;
    Py_XDECREF(f);
    rc = f1 ? PyObject_SetAttr(pred, fn_name[F_FIXES], f1) : -1;
    Py_XDECREF(f1);
    if ( rc < 0 )
      goto error;
    /* self._applied.append((T, Xv, Yv, var, g[1])) */
    PyObject *ap = PyObject_GetAttr(pred, fn_name[F_APPLIED]);
    PyObject *e = ap ? PyTuple_Pack(5, oT, oXv, oYv, ovar, g1) : NULL;
    PyObject *x = NULL;
    if ( e != NULL )
    { PyObject *aa[2] = {ap, e};
      x = PyObject_VectorcallMethod(fn_name[F_APPEND], aa, 2, NULL);
    }
    Py_XDECREF(ap);
    Py_XDECREF(e);
    if ( x == NULL )
      goto error;
    Py_DECREF(x);
  }
  /* FixRecord(t_detect=T, ..., gate_dist_m=g[3]): the keys in their order */
  /* g[2], g[3] read where the record's arguments read them, after the update */
  if ( (r = fn_r_used(&c)) == NULL || (R = PyNumber_Multiply(r, g1)) == NULL ||
       (g2 = PySequence_GetItem(g, 2)) == NULL || (g3 = PySequence_GetItem(g, 3)) == NULL )
    goto error;
  { PyObject *s[4] = {NULL, NULL, NULL, NULL}, *n[4] = {NULL, NULL, NULL, NULL};
    int ok = 1;
    for(int i = 0; i < 4 && ok; i++)
      ok = (s[i] = PySequence_GetItem(state, i)) != NULL && (n[i] = PySequence_GetItem(nw, i)) != NULL;
    if ( ok )
    { PyObject *v[16] = {oT, ot_now, oXv, oYv, s[0], s[1], n[0], n[1], s[2], s[3], n[2], n[3],
			 R, g0, g2, g3};
      ok = (rec = PyObject_CallNoArgs((PyObject *)rtype)) != NULL && PyDict_Check(rec);
      for(int i = 0; i < 16 && ok; i++)
	ok = PyDict_SetItem(rec, fn_name[F_REC0 + i], v[i]) == 0;
      if ( rec != NULL && !PyDict_Check(rec) )
	PyErr_SetString(PyExc_TypeError, "fix_new: the record type made no dict");
    }
    for(int i = 0; i < 4; i++)
    { Py_XDECREF(s[i]);
      Py_XDECREF(n[i]);
    }
    if ( !ok )
      goto error;
  }
  if ( at_tick )
  { /* a fix exactly at t_j acts on the stored record j */
    if ( fn_set_state(a, nw) < 0 || (replay = fn_cint_replay(&c)) == NULL ||
	 fn_replay_rest(&c, hist, j, replay) < 0 )
      goto error;
  } else
  { PyObject *b = fn_item(hist, j + 1), *tb = b ? fn_item(b, R_T) : NULL, *s2 = NULL;
    if ( tb != NULL )
      s2 = fn_adv(&c, nw, a, oT, tb, kpsi);
    rc = s2 ? fn_set_state(b, s2) : -1;
    Py_XDECREF(b);
    Py_XDECREF(tb);
    Py_XDECREF(s2);
    if ( rc < 0 || (replay = fn_cint_replay(&c)) == NULL ||
	 fn_replay_rest(&c, hist, j + 1, replay) < 0 )
      goto error;
  }
  res = rec;
  rec = NULL;
  goto out;
rc_out:
  if ( rc < 0 )
    goto error;
decline:
  res = Py_NewRef(Py_None);
  goto out;
error:
  res = NULL;
out:
  Py_XDECREF(hist); Py_XDECREF(last); Py_XDECREF(oaT); Py_XDECREF(p); Py_XDECREF(cint);
  Py_XDECREF(jo); Py_XDECREF(a); Py_XDECREF(applied); Py_XDECREF(replay); Py_XDECREF(station);
  Py_XDECREF(state); Py_XDECREF(kpsi); Py_XDECREF(g); Py_XDECREF(nw); Py_XDECREF(rec);
  Py_XDECREF(o); Py_XDECREF(g0); Py_XDECREF(g1); Py_XDECREF(g2); Py_XDECREF(g3);
  Py_XDECREF(r); Py_XDECREF(R); Py_XDECREF(ot_now);
  Py_DECREF(d);
  return res;
#undef FGET
#undef DECLINE_UNLESS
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
  { "fix_new", (PyCFunction)(void(*)(void))py_fix_new, METH_FASTCALL,
    "fix_new(spec, pred, T, Xv, Yv, var) -> the fix's record or None: a new delayed fix "
    "(execution.predictor.Predictor.add_fix's usual case) in one call." },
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
