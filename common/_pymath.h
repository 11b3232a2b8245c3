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

   Also round(x, nd) of a float for the common case (phx_round_dec, used by
   sim/_world.c for the world's times and tactical/_fit.c for the plan's
   polyline); that one does not depend on the interpreter's version
   (CPython's round has rounded correctly since 2.7 and 3.1).

   Include after <Python.h> and <math.h>; everything here is static inline.
   Build with -ffp-contract=off: a fused multiply-add would change the
   split's and the sums' roundings. */

#ifndef PHOENIX_PYMATH_H
#define PHOENIX_PYMATH_H

#include <float.h>
#include <stdint.h>
#include <string.h>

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
  /* frexp(mx, &e), and below ldexp(1.0, -e), from the bits where both are
     plain (mx normal and 2**-e normal): e is mx's biased exponent - 1022,
     2**-e the double of biased exponent 2045 - that; the C library's calls
     elsewhere (a subnormal mx, mx >= 2**1021) */
  uint64_t mb;
  memcpy(&mb, &mx, sizeof mb);
  int be = (int)((mb >> 52) & 0x7ff);
  int fast = be >= 1 && be <= 2044;
  if ( fast )
    e = be - 1022;
  else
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
  double scale;				/* 2**-e, exact: brings the largest into [0.5, 1) */
  if ( fast )
  { uint64_t sb = (uint64_t)(2045 - be) << 52;
    memcpy(&scale, &sb, sizeof scale);
  } else
    scale = ldexp(1.0, -e);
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

/* A lower bound of phx_hypot(x, y) (= math.hypot) for finite x and y:
   the exact value is at least the larger magnitude, and CPython's result
   (3.10 and 3.11: the correction step's) is within one ulp of the exact
   value, a relative 2**-52; 1 - 2**-40 leaves a margin far beyond that.
   0 for a larger magnitude below 2**-1000 (subnormal products). A caller
   that needs only to know whether the hypot is above some value (or
   whether a quantity monotone in it can change a minimum) tests this bound
   first and computes the hypot only where the bound does not decide;
   tests/test_plan_compiled.py checks the bound against math.hypot. */
static inline double
phx_hypot_low(double x, double y)
{ double ax = fabs(x), ay = fabs(y);
  double mx = ay > ax ? ay : ax;
  return mx > 0x1p-1000 ? mx * (1.0 - 0x1p-40) : 0.0;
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

static const double PHX_POW10[10] = { 1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9 };

/* round(x, nd) as CPython computes it, without its decimal string: 1 with
   *out set, 0 where the caller must ask Python's round.

   CPython rounds x (its exact binary value) to nd decimals, ties to even
   (dtoa mode 3), and reads that decimal back with a correctly rounded
   strtod.  Here, for 0 < x, 2^-500 <= x, nd <= 9 and p = fl(x 10^nd) < 2^52:
   - e = fma(x, 10^nd, -p) is exact (10^nd is exact; the error of a product
     is a double away from underflow), so x 10^nd = p + e exactly;
   - with n = floor(p), t = (p - n) - 0.5 is exact when p - n >= 0.25
     (Sterbenz), and when it is not exact it is at most -0.25 while
     |e| <= ulp(p) / 2 < 0.25; the sign of t + e (a rounded sum has the sign of
     the exact one) then says whether x 10^nd is below, at or above n + 1/2;
   - the integer m so chosen (ties: the even one) is below 2^53, and m / 10^nd,
     one correctly rounded division of two exact doubles, is the double
     nearest m 10^-nd: what strtod gives for the decimal string.
   round(+-0.0, nd) is x itself.  Anything else (a negative, huge, tiny or
   non-finite x, nd outside 0..9) is left to the caller.
   tests/test_sim_tick_compiled.py checks every tick and ping time of long
   runs and a million random doubles against round; tests/test_fit_compiled.py
   the plan's polylines. */
static inline int
phx_round_dec(double x, int nd, double *out)
{ if ( x == 0.0 && nd >= 0 )
  { *out = x;
    return 1;
  }
  if ( nd >= 0 && nd <= 9 && x >= 0x1p-500 && x < 0x1p52 )
  { double P = PHX_POW10[nd];
    double p = x * P;
    if ( p < 0x1p52 )
    { double e = fma(x, P, -p);
      double n = floor(p);
      double s = ((p - n) - 0.5) + e;
      double m = s < 0.0 ? n : (s > 0.0 ? n + 1.0 : (fmod(n, 2.0) == 0.0 ? n : n + 1.0));
      *out = m / P;
      return 1;
    }
  }
  return 0;
}

#endif /* PHOENIX_PYMATH_H */
