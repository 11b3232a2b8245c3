/* math.hypot and math.atan2 of two doubles as CPython 3.11 (and 3.10)
   computes them (3.12 changed math.hypot's algorithm for subnormal
   arguments: tactical/compiled.py uses tactical/_fit.c only before 3.12),
   for the project's CPython extensions that must give the Python code's
   bits without calling back into Python (tactical/_fit.c; tactical/_tact.c
   takes its atan2).

   math.hypot is not the C library's hypot: CPython scales both values by
   the power of two that brings the larger into [0.5, 1), splits each into
   a high and a low half (Veltkamp, 2**27 + 1), adds the squares' pieces
   with three compensation terms, takes the square root of the sum and
   corrects it once by the residual of its own square. Written out here
   step by step in that order; tests/test_fit_compiled.py compares it with
   math.hypot bit for bit on random, tiny, huge, zero, subnormal, infinite
   and NaN arguments. math.atan2 answers NaNs, infinities and a zero y
   itself and calls the C library's atan2 otherwise.

   Include after <Python.h> and <math.h>; everything here is static inline.
   Build with -ffp-contract=off: a fused multiply-add would change the
   split's and the sums' roundings. */

#ifndef PHOENIX_PYMATH_H
#define PHOENIX_PYMATH_H

#include <float.h>

/* math.hypot(x, y) */
static inline double
phx_hypot(double x, double y)
{ double ax = fabs(x), ay = fabs(y);
  double mx = ay > ax ? ay : ax;	/* a NaN is never the largest */
  if ( isinf(ax) || isinf(ay) )
    return INFINITY;			/* an infinity wins over a NaN */
  if ( isnan(ax) || isnan(ay) )
    return NAN;
  if ( mx == 0.0 )
    return mx;
  int e;
  (void)frexp(mx, &e);
  double csum = 1.0, f1 = 0.0, f2 = 0.0, f3 = 0.0, old, v;
  if ( e < -1023 )
  { /* the largest is below 2**-1024 (subnormal): scaling by 2**-e would
       overflow, so each value is divided by the largest instead */
    double q[2] = { ax / mx, ay / mx };
    for(int i = 0; i < 2; i++)
    { v = q[i] * q[i];
      old = csum; csum += v; f1 += (old - csum) + v;
    }
    return mx * sqrt(csum - 1.0 + f1);
  }
  double scale = ldexp(1.0, -e);	/* exact: brings the largest into [0.5, 1) */
  const double split = 134217729.0;	/* 2**27 + 1 */
  double vals[2] = { ax * scale, ay * scale };
  for(int i = 0; i < 2; i++)
  { double t = vals[i] * split;
    double hi = t - (t - vals[i]);
    double lo = vals[i] - hi;
    v = hi * hi;			/* the square of the high half */
    old = csum; csum += v; f1 += (old - csum) + v;
    v = 2.0 * hi * lo;			/* twice the cross product */
    old = csum; csum += v; f2 += (old - csum) + v;
    f3 += lo * lo;			/* the low half's square: below csum's last bit */
  }
  double h = sqrt(csum - 1.0 + (f1 + f2 + f3));
  /* the residual sum - h*h, in the same pieces, corrects h once */
  double t = h * split;
  double hi = t - (t - h);
  double lo = h - hi;
  v = -hi * hi;
  old = csum; csum += v; f1 += (old - csum) + v;
  v = -2.0 * hi * lo;
  old = csum; csum += v; f2 += (old - csum) + v;
  v = -lo * lo;
  old = csum; csum += v; f3 += (old - csum) + v;
  v = csum - 1.0 + (f1 + f2 + f3);
  return (h + v / (2.0 * h)) / scale;
}

/* math.atan2(y, x) */
static inline double
phx_atan2(double y, double x)
{ if ( isnan(x) || isnan(y) )
    return NAN;
  if ( isinf(y) )
  { if ( isinf(x) )
      return copysign(copysign(1.0, x) == 1.0 ? 0.25 * M_PI : 0.75 * M_PI, y);
    return copysign(0.5 * M_PI, y);
  }
  if ( isinf(x) || y == 0.0 )
    return copysign(copysign(1.0, x) == 1.0 ? 0.0 : M_PI, y);
  return atan2(y, x);
}

#endif /* PHOENIX_PYMATH_H */
