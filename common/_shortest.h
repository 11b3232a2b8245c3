/* common/_shortest.h: the shortest decimal digits of a double, and repr()'s text of it.

   phx_shortest(bits) gives the shortest digit string d (an integer of 1 to 17
   digits) and exponent e with d * 10**e reading back as the double, and among
   those the nearest to it (ties to an even last digit): Ryu's algorithm (Ulf
   Adams, "Ryu: fast float-to-string conversion", PLDI 2018, its reference
   d2s.c's steps 1-4, written out again here), the same digits as Python's
   repr (David Gay's dtoa, mode 0) and std::to_chars.  phx_write_repr lays
   them out as float_repr does, phx_write_swi as SWI-Prolog's write/2 does
   (bridge/c/zmq4pl.c's zmq_float_text).  tests/test_csvrow.py compares the text with
   repr on millions of random and edge doubles, and with std::to_chars'
   digits.  The multipliers are exact integers of common/_ryu_tables.h (made by
   common/ryu_tables.py).  Needs a compiler with unsigned __int128 (GCC, Clang). */

#ifndef PHX_SHORTEST_H
#define PHX_SHORTEST_H

#include <stdint.h>
#include <string.h>

#include "_ryu_tables.h"

__extension__ typedef unsigned __int128 phx_u128;	/* GCC, Clang */

/* ceil(log2(5**e)) for 1 <= e <= 3528 (and 1 for e = 0) */
static inline int32_t phx_pow5bits(int32_t e) { return (int32_t)(((uint32_t)e * 1217359u) >> 19) + 1; }
/* floor(log10(2**e)) for 0 <= e <= 1650 */
static inline uint32_t phx_log10pow2(int32_t e) { return ((uint32_t)e * 78913u) >> 18; }
/* floor(log10(5**e)) for 0 <= e <= 2620 */
static inline uint32_t phx_log10pow5(int32_t e) { return ((uint32_t)e * 732923u) >> 20; }

static inline uint32_t phx_pow5factor(uint64_t v)
{ uint32_t n = 0;
  while ( v % 5 == 0 )		/* v > 0 here */
  { v /= 5;
    n++;
  }
  return n;
}

/* (m * mul) >> j, mul a 128-bit multiplier, j >= 64 */
static inline uint64_t phx_mulshift64(uint64_t m, const uint64_t *mul, int32_t j)
{ phx_u128 b0 = (phx_u128)m * mul[0];
  phx_u128 b2 = (phx_u128)m * mul[1];
  return (uint64_t)(((b0 >> 64) + b2) >> (j - 64));
}

/* the steps below inlined where they are called (one copy in each text
   function, as the compiler made of it before the layout had two callers) */
#if defined(__GNUC__)
#define PHX_INLINE static inline __attribute__((always_inline))
#else
#define PHX_INLINE static inline
#endif

/* the shortest digits of a finite, non-zero double's bits: *digits, *exp10 */
PHX_INLINE void phx_shortest(uint64_t bits, uint64_t *digits, int32_t *exp10)
{ const uint64_t mant = bits & ((1ull << 52) - 1);
  const uint32_t bexp = (uint32_t)((bits >> 52) & 0x7ffu);
  int32_t e2;
  uint64_t m2;

  /* step 1: the double as m2 * 2**e2, two more bits for the bounds */
  if ( bexp == 0 )
  { e2 = 1 - 1023 - 52 - 2;
    m2 = mant;
  } else
  { e2 = (int32_t)bexp - 1023 - 52 - 2;
    m2 = (1ull << 52) | mant;
  }
  const int accept_bounds = (m2 & 1) == 0;	/* even: the bounds read back to it */

  /* step 2: the interval (mm, mp) around mv, all times 4 */
  const uint64_t mv = 4 * m2;
  const uint32_t mm_shift = mant != 0 || bexp <= 1;

  /* step 3: the interval in a decimal power, with 128-bit multipliers */
  uint64_t vr, vp, vm;
  int32_t e10;
  int vm_zeros = 0, vr_zeros = 0;	/* whether the digits cut off below are all zero */
  if ( e2 >= 0 )
  { const uint32_t q = phx_log10pow2(e2) - (e2 > 3);
    const int32_t k = PHX_POW5_INV_BITCOUNT + phx_pow5bits((int32_t)q) - 1;
    const int32_t i = -e2 + (int32_t)q + k;
    e10 = (int32_t)q;
    vr = phx_mulshift64(4 * m2, PHX_POW5_INV_SPLIT[q], i);
    vp = phx_mulshift64(4 * m2 + 2, PHX_POW5_INV_SPLIT[q], i);
    vm = phx_mulshift64(4 * m2 - 1 - mm_shift, PHX_POW5_INV_SPLIT[q], i);
    if ( q <= 21 )
    { /* only one of mp, mv and mm can be a multiple of 5 */
      if ( mv % 5 == 0 )
	vr_zeros = phx_pow5factor(mv) >= q;
      else if ( accept_bounds )
	vm_zeros = phx_pow5factor(mv - 1 - mm_shift) >= q;
      else
	vp -= phx_pow5factor(mv + 2) >= q;
    }
  } else
  { const uint32_t q = phx_log10pow5(-e2) - (-e2 > 1);
    const int32_t i = -e2 - (int32_t)q;
    const int32_t k = phx_pow5bits(i) - PHX_POW5_BITCOUNT;
    const int32_t j = (int32_t)q - k;
    e10 = (int32_t)q + e2;
    vr = phx_mulshift64(4 * m2, PHX_POW5_SPLIT[i], j);
    vp = phx_mulshift64(4 * m2 + 2, PHX_POW5_SPLIT[i], j);
    vm = phx_mulshift64(4 * m2 - 1 - mm_shift, PHX_POW5_SPLIT[i], j);
    if ( q <= 1 )
    { /* mv = 4 m2 has at least two trailing zero bits */
      vr_zeros = 1;
      if ( accept_bounds )
	vm_zeros = mm_shift == 1;	/* mm = mv - 1 - mm_shift */
      else
	--vp;				/* mp = mv + 2 */
    } else if ( q < 63 )
      vr_zeros = (mv & ((1ull << q) - 1)) == 0;	/* mv has at least q trailing zero bits */
  }

  /* step 4: the shortest digits in the interval */
  int32_t removed = 0;
  uint64_t out;
  if ( vm_zeros || vr_zeros )
  { /* the general case (rare) */
    uint32_t last = 0;
    for(;;)
    { uint64_t vp10 = vp / 10, vm10 = vm / 10;
      if ( vp10 <= vm10 )
	break;
      uint32_t vm_mod = (uint32_t)(vm - 10 * vm10);
      uint64_t vr10 = vr / 10;
      uint32_t vr_mod = (uint32_t)(vr - 10 * vr10);
      vm_zeros &= vm_mod == 0;
      vr_zeros &= last == 0;
      last = vr_mod;
      vr = vr10; vp = vp10; vm = vm10;
      removed++;
    }
    if ( vm_zeros )
      for(;;)
      { uint64_t vm10 = vm / 10;
	uint32_t vm_mod = (uint32_t)(vm - 10 * vm10);
	if ( vm_mod != 0 )
	  break;
	uint64_t vp10 = vp / 10, vr10 = vr / 10;
	uint32_t vr_mod = (uint32_t)(vr - 10 * vr10);
	vr_zeros &= last == 0;
	last = vr_mod;
	vr = vr10; vp = vp10; vm = vm10;
	removed++;
      }
    if ( vr_zeros && last == 5 && vr % 2 == 0 )
      last = 4;				/* exactly ...50...0: to the even digit */
    out = vr + ((vr == vm && (!accept_bounds || !vm_zeros)) || last >= 5);
  } else
  { /* the common case */
    int round_up = 0;
    uint64_t vp100 = vp / 100, vm100 = vm / 100;
    if ( vp100 > vm100 )		/* two digits at a time first */
    { uint64_t vr100 = vr / 100;
      round_up = (uint32_t)(vr - 100 * vr100) >= 50;
      vr = vr100; vp = vp100; vm = vm100;
      removed += 2;
    }
    for(;;)
    { uint64_t vp10 = vp / 10, vm10 = vm / 10;
      if ( vp10 <= vm10 )
	break;
      uint64_t vr10 = vr / 10;
      round_up = (uint32_t)(vr - 10 * vr10) >= 5;
      vr = vr10; vp = vp10; vm = vm10;
      removed++;
    }
    out = vr + (vr == vm || round_up);
  }
  *digits = out;
  *exp10 = e10 + removed;
}

/* "00" "01" ... "99" */
static const char PHX_DIGIT_PAIRS[201] =
  "00010203040506070809101112131415161718192021222324252627282930313233343536373839"
  "40414243444546474849505152535455565758596061626364656667686970717273747576777879"
  "8081828384858687888990919293949596979899";

static const uint64_t PHX_POW10[18] =
{ 1ull, 10ull, 100ull, 1000ull, 10000ull, 100000ull, 1000000ull, 10000000ull, 100000000ull,
  1000000000ull, 10000000000ull, 100000000000ull, 1000000000000ull, 10000000000000ull,
  100000000000000ull, 1000000000000000ull, 10000000000000000ull, 100000000000000000ull };

/* the number of decimal digits of v, 1 <= v < 10**17: about log10(2) times
   its bit length (1233 / 4096), one more when v reaches the next power */
static inline int phx_decimal_length(uint64_t v)
{ int t = ((64 - __builtin_clzll(v)) * 1233) >> 12;
  return t + (v >= PHX_POW10[t]);
}

/* the two digits of v < 100 at w */
static inline void phx_pair(char *w, uint32_t v) { memcpy(w, PHX_DIGIT_PAIRS + 2 * v, 2); }

/* the 8 digits of v < 10**8 at w (leading zeros written), in 32-bit steps */
static inline void phx_digits8(char *w, uint32_t v)
{ uint32_t a = v / 10000, b = v - 10000 * a;
  uint32_t a1 = a / 100, b1 = b / 100;
  phx_pair(w, a1);
  phx_pair(w + 2, a - 100 * a1);
  phx_pair(w + 4, b1);
  phx_pair(w + 6, b - 100 * b1);
}

/* the n decimal digits of v (v < 10**n, n <= 17, leading zeros written)
   ending at end: 8 at a time from the end, then the rest two at a time */
static inline void phx_digits_back(char *end, uint64_t v, int n)
{ while ( n >= 8 )
  { uint64_t q = v / 100000000u;
    end -= 8;
    phx_digits8(end, (uint32_t)(v - 100000000u * q));
    v = q;
    n -= 8;
  }
  uint32_t u = (uint32_t)v;		/* < 10**7 now */
  while ( n >= 2 )
  { uint32_t u100 = u / 100;
    end -= 2;
    phx_pair(end, u - 100 * u100);
    u = u100;
    n -= 2;
  }
  if ( n == 1 )
    end[-1] = (char)('0' + (int)u);
}

/* the shortest digits of a finite nonzero magnitude `mag` (a double's bits
   without the sign): *d of *nd digits; returns decpt, the value being
   0.d1..dn * 10**decpt */
PHX_INLINE int phx_shortest_decpt(uint64_t mag, uint64_t *d, int *nd)
{ int32_t e;
  phx_shortest(mag, d, &e);
  *nd = phx_decimal_length(*d);
  return e + *nd;
}

/* the nd digits of d (d < 10**nd) in fixed point, the decimal point after
   decpt of them: 0.000ddd (decpt <= 0), ddd000.0 (decpt >= nd), dd.ddd
   (0 < decpt < nd), however large decpt.  The fixed layout repr and
   SWI-Prolog's write/2 share; w has room for it.  Returns the end. */
static inline char *phx_write_fixed(char *w, uint64_t d, int nd, int decpt)
{ if ( decpt <= 0 )			/* 0.000ddd */
  { w[0] = '0';
    w[1] = '.';
    w += 2;
    for(int i = 0; i < -decpt; i++)
      *w++ = '0';
    phx_digits_back(w + nd, d, nd);
    return w + nd;
  }
  if ( decpt >= nd )			/* ddd000.0 */
  { phx_digits_back(w + nd, d, nd);
    w += nd;
    for(int i = 0; i < decpt - nd; i++)
      *w++ = '0';
    w[0] = '.';
    w[1] = '0';
    return w + 2;
  }
  { const int nf = nd - decpt;		/* dd.ddd */
    const uint64_t ip = d / PHX_POW10[nf];
    phx_digits_back(w + decpt, ip, decpt);
    w[decpt] = '.';
    phx_digits_back(w + nd + 1, d - ip * PHX_POW10[nf], nf);
    return w + nd + 1;
  }
}

/* the mantissa of the exponent layout: d1.d2..dn of the nd digits of d
   when nd > 1, the one digit d1 alone when nd is 1.  Returns the end. */
static inline char *phx_write_mantissa(char *w, uint64_t d, int nd)
{ if ( nd > 1 )
  { uint64_t lead = d / PHX_POW10[nd - 1];
    w[0] = (char)('0' + (int)lead);
    w[1] = '.';
    phx_digits_back(w + nd + 1, d - lead * PHX_POW10[nd - 1], nd - 1);
    return w + nd + 1;
  }
  *w++ = (char)('0' + (int)d);
  return w;
}

/* the exponent of the exponent layout: 'e', its sign, and |x10| (below
   1000) with at least min_digits digits (2: repr's e+05; 1: SWI-Prolog's
   e+5, as printf's %+d).  Returns the end. */
static inline char *phx_write_exponent(char *w, int x10, int min_digits)
{ *w++ = 'e';
  *w++ = x10 < 0 ? '-' : '+';
  if ( x10 < 0 )
    x10 = -x10;
  if ( x10 >= 100 )
  { *w++ = (char)('0' + x10 / 100);
    x10 %= 100;
  } else if ( x10 < 10 && min_digits < 2 )
  { *w++ = (char)('0' + x10);
    return w;
  }
  memcpy(w, PHX_DIGIT_PAIRS + 2 * x10, 2);
  return w + 2;
}

/* The shortest digits of a magnitude y (y >= 0) that is the double nearest
   n / 1000 for an integer n, with 0.001 <= y < 1e9 (a time of the ticks or
   the pings: 31.4, 12.25): *d of *nd digits, and the point after decpt of
   them, as phx_shortest_decpt gives them, and 1; else 0.  Below 1e9 the
   doubles are less than 2**-22 apart, so the rounding interval of y holds
   one multiple of 1/1000 at most: n / 1000 (it reads back as y, and is not
   on the interval's edge: it is y itself, or not a dyadic number).  A
   decimal of fewer digits is such a multiple too, so the shortest digits
   are n's with its trailing zeros cut.  fl(n / 1000) is the division's
   correctly rounded quotient (n < 2**53 is exact as a double). */
static inline int phx_thousandths(double y, uint64_t *d, int *nd, int *decpt)
{ if ( !(y >= 0.001 && y < 1e9) )
    return 0;
  uint64_t n = (uint64_t)(y * 1000.0 + 0.5);	/* a guess, checked */
  if ( (double)n / 1000.0 != y )
    return 0;
  int e = -3;
  while ( n % 10 == 0 )			/* n >= 1 */
  { n /= 10;
    e++;
  }
  *d = n;
  *nd = phx_decimal_length(n);
  *decpt = e + *nd;
  return 1;
}

/* repr's text of the nd digits of d with the point after decpt of them:
   fixed point when -4 < decpt <= 16, with ".0" when there is no fraction;
   else d[.ddd]e[+-]XX with at least two exponent digits.  Returns the end. */
PHX_INLINE char *phx_write_repr_digits(char *w, uint64_t d, int nd, int decpt)
{ if ( !(decpt > -4 && decpt <= 16) )
  { int x10 = decpt - 1;		/* d[.ddd]e[+-]XX */
    w = phx_write_mantissa(w, d, nd);
    return phx_write_exponent(w, x10, 2);
  }
  return phx_write_fixed(w, d, nd, decpt);
}

/* repr(x) of a double at w (room for 32 chars); returns the end.  The layout
   is float_repr's ('r' format, phx_write_repr_digits); "nan", "inf",
   "-inf", "0.0", "-0.0".  The digits are written where they go.  times:
   nonzero when x is likely a time (phx_thousandths is tried first). */
PHX_INLINE char *phx_write_repr_as(char *w, double x, int times)
{ uint64_t bits;
  memcpy(&bits, &x, sizeof bits);
  const int neg = (int)(bits >> 63);
  const uint64_t mag = bits & ~(1ull << 63);
  if ( mag >= 0x7ff0000000000000ull )
  { if ( mag > 0x7ff0000000000000ull )
    { memcpy(w, "nan", 3);
      return w + 3;
    }
    if ( neg )
      *w++ = '-';
    memcpy(w, "inf", 3);
    return w + 3;
  }
  if ( neg )
    *w++ = '-';
  if ( mag == 0 )
  { memcpy(w, "0.0", 3);
    return w + 3;
  }
  uint64_t d;
  int nd, decpt;
  if ( !times || !phx_thousandths(neg ? -x : x, &d, &nd, &decpt) )
    decpt = phx_shortest_decpt(mag, &d, &nd);	/* the point after decpt of the nd digits */
  return phx_write_repr_digits(w, d, nd, decpt);
}

static inline char *phx_write_repr(char *w, double x)
{ return phx_write_repr_as(w, x, 0);
}

/* SWI-Prolog's text of a finite double with the default float_format ('',
   the shortest digits that read back: pl-fmt.c's format_float() with dtoa
   mode 0), as write/2 writes it (SWI-Prolog 9.0.4): the digits d1..dn and
   the point position decpt (the value is 0.d1..dn * 10**decpt) laid out as
     decpt <= -4            d1.d2..dne-X  (X = 1 - decpt; d1.0e-X for one digit)
     -4 < decpt <= 0        0.000d1..dn
     0 < decpt < n          d1..d<decpt>.d..dn  (however large decpt)
     n <= decpt <= 15       d1..dn000.0
     decpt > 15, decpt >= n d1.d2..dne+Y  (Y = decpt - 1)
   with a leading '-' for a negative number (-0.0 too), the exponent's
   digits as few as it needs (printf's %+d).  It differs from repr's layout
   (phx_write_repr) in the exponent form's bounds, its ".0" after one digit
   and its exponent digits; the fixed layout is the same.  x finite; w has
   room for 32 chars; returns the end. */
static inline char *phx_write_swi(char *w, double x)
{ uint64_t bits;
  memcpy(&bits, &x, sizeof bits);
  const uint64_t mag = bits & ~(1ull << 63);

  if ( bits >> 63 )
    *w++ = '-';
  if ( mag == 0 )
  { memcpy(w, "0.0", 3);
    return w + 3;
  }
  uint64_t d;
  int nd;
  const int decpt = phx_shortest_decpt(mag, &d, &nd);	/* the point after decpt of the nd digits */

  if ( decpt <= -4 || (decpt > 15 && decpt >= nd) )	/* d1.d2..dne[+-]X */
  { int x10 = decpt - 1;
    w = phx_write_mantissa(w, d, nd);
    if ( nd == 1 )
    { w[0] = '.';
      w[1] = '0';
      w += 2;
    }
    return phx_write_exponent(w, x10, 1);
  }
  return phx_write_fixed(w, d, nd, decpt);
}

#endif
