/*  tactical/_fit.c: the numeric cores of the tactical level's slow ticks.

    The ticks that end a sonar pass with a cylinder fit, and the ticks that
    plan a trajectory, cost ten to a hundred usual ticks each in Python; their
    loops are here. Each function is the compiled twin of a Python reference
    that stays (PHOENIX_TACT_COMPILED=0 selects the references,
    tactical/compiled.py; tests/test_fit_compiled.py compares the two bit for
    bit):

      model_range(hx, hy, a, half_beam, r_cyl)
          tactical.relpos.model_range: the first return of a beam from the
          cylinder, continued past its edge;
      fit(pix, X0, Y0, half_beam, r_cyl, n_min, outlier, iterations, bearing)
          tactical.relpos._fit_core_python: the Gauss-Newton fit of the
          vehicle's position at T to a segment's pixels (eqs 19-20 applied
          to every pixel), with the edge bearing's term and the rejection of
          outlying pixels (each model range computed once per point: a
          range the line search found at its accepted trial point is the
          next iteration's, and the trial points' cost needs no
          derivatives); fit_cost(pix, X, Y, half_beam, r_cyl, bearing)
          gives that cost for the tests;
      edge_walk(raw, k, step, r_seg, dr, r_max, beyond)
          tactical.relpos._edge_python: one side of the edge bearing's
          bracket, the walk through a pass's raw pings;
      polyline(pieces, length, n)
          tactical.guidance.Path._polyline_python: the planned path's
          points for the plan's record, rounded as round(x, 4) does
          (common/_pymath.h's phx_round_dec);
      cruise_speed(pieces, length, psi_travel, face, limits)
          tactical.guidance._cruise_speed_python: the least allowed speed
          over a path, sampled every 2 cm;
      worst_points(sample, packed, sample_python, ...)
          tactical.guidance._worst_points_python: the least clearance margin
          of a trajectory's samples every dt (when sample is _tact.sample,
          its core is called directly: tactical/_sample_api.h);
      classify(seg, n_cyl_min, n_max, front, centre, p, noise)
          tactical.cylinder._classify_python with the "range" test: Figure
          4's test of a closed segment;
      hypot(x, y), atan2(y, x)
          math.hypot and math.atan2 as common/_pymath.h computes them (for
          the tests).

    Same bits: every expression is the Python one with the same
    parenthesisation and order; cos, sin, sqrt and fmod are the C library's
    (what math.cos, ... call for finite arguments); math.hypot and
    math.atan2 are CPython's own algorithms (common/_pymath.h); min(a, b) is
    written as Python evaluates it (a unless b < a); the build passes
    -ffp-contract=off (no fused multiply-add).

    Where the Python code would raise (math.fmod or math.cos of an infinity,
    a division by zero, math.sqrt of a negative number, int() of an
    infinity) or would keep a value of another type than a float, the
    function declines: it returns NotImplemented before it has returned
    anything else, and the caller runs the Python reference from the start
    (all are pure functions: nothing has changed). */

#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <string.h>

#include "../common/_capi.h"
#include "../common/_pymath.h"
#include "_sample_api.h"
#include "_path.h"

/* a declined computation (the Python reference runs) */
#define DECLINE 2

static PyObject *
declined(void)
{ Py_RETURN_NOTIMPLEMENTED;
}

/* names[0..n) interned into slot[] where not yet done; -1 with an error */
static int
intern_names(PyObject **slot, const char *const *names, int n)
{ for(int i = 0; i < n; i++)
  { if ( slot[i] == NULL && (slot[i] = PyUnicode_InternFromString(names[i])) == NULL )
      return -1;
  }
  return 0;
}

/* an exact float's value; 0 when o is not an exact float */
static int
exact_float(PyObject *o, double *out)
{ if ( !PyFloat_CheckExact(o) )
    return 0;
  *out = PyFloat_AS_DOUBLE(o);
  return 1;
}


/* ------------------------------------------------------------------ */
/* relpos.model_range                                                  */

/* tactical.relpos.model_range; 0 with *rho set, 1 for its None (the head
   at or inside the cylinder's radius), DECLINE where the Python raises
   (wrap_pi of an infinite angle) */
static int
model_range(double hx, double hy, double a, double hb, double r_cyl, double *rho)
{ double dx = -hx, dy = -hy;
  double D = phx_hypot(dx, dy);
  if ( D <= r_cyl )
    return 1;
  double w = a - phx_atan2(dy, dx);
  if ( isinf(w) )
    return DECLINE;			/* math.fmod: ValueError */
  double d = phx_wrap_finite(w);
  double al = fabs(d) <= hb ? 0.0 : d - copysign(hb, d);
  if ( fabs(al) >= 0.5 * M_PI )
  { *rho = D + (D - r_cyl);		/* pointing away */
    return 0;
  }
  if ( isinf(al) )
    return DECLINE;			/* math.sin: ValueError (hb infinite) */
  double s = D * sin(al);
  double q = r_cyl * r_cyl - s * s;
  if ( q >= 0.0 )
    *rho = D * cos(al) - sqrt(q);
  else
    *rho = D * cos(al) + (fabs(s) - r_cyl);
  return 0;
}

static PyObject *
py_model_range(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{ double v[5];
  (void)self;
  if ( nargs != 5 )
  { PyErr_SetString(PyExc_TypeError, "model_range: 5 arguments (hx, hy, a, half_beam, r_cyl)");
    return NULL;
  }
  for(int i = 0; i < 5; i++)
    if ( !exact_float(args[i], &v[i]) )
      return declined();
  double rho = 0.0;
  int rc = model_range(v[0], v[1], v[2], v[3], v[4], &rho);
  if ( rc == DECLINE )
    return declined();
  if ( rc == 1 )
    Py_RETURN_NONE;
  return PyFloat_FromDouble(rho);
}


/* ------------------------------------------------------------------ */
/* relpos._fit_core_python: Gauss-Newton on the range residuals         */

typedef struct
{ double ox, oy, a, r;		/* a pixel: head offset at T, nav direction, range */
} Pixel;

typedef struct
{ const Pixel *pix;
  double hb, r_cyl;
  int bearing;			/* the edge bearing's term is in the cost */
  double a_b, w_b, hox, hoy;	/* its direction, weight, the head's offset at T */
} Fit;

typedef struct
{ double jtj00, jtj01, jtj11, jtr0, jtr1, ssr, cost;
  Py_ssize_t used;
} Terms;

/* the finite-difference step of the derivatives, m (relpos: h) */
static const double FD_STEP = 1e-5;

/* the head-at-T-to-centre direction (relpos: ang) */
static double
ang(const Fit *f, double x, double y)
{ return phx_atan2(-(y + f->hoy), -(x + f->hox));
}

/* What terms() and cost() know of one pixel at the fit's current point:
   the model range (rc: -1 not yet known, else model_range's 0 or 1 with
   rho) and its two shifted ranges (drc: -1 not yet known, 0 both are
   ranges rx, ry, 1 one of them is the Python's None). Each value is the
   one model_range gives for the very same arguments, so taking it from
   here instead of computing it again keeps every bit. */
typedef struct
{ signed char rc, drc;
  double rho, rx, ry;
} Known;

/* the model range of pixel p at (X, Y) into k (when not yet known);
   model_range's 0, 1 or DECLINE */
static int
known_rho(const Fit *f, const Pixel *p, double X, double Y, Known *k)
{ if ( k->rc < 0 )
  { int rc = model_range(X + p->ox, Y + p->oy, p->a, f->hb, f->r_cyl, &k->rho);
    if ( rc == DECLINE )
      return DECLINE;
    k->rc = (signed char)rc;
  }
  return k->rc;
}

/* the normal equations, the range SSR and the cost at (X, Y), the current
   point, over the pixels use[0..nuse) (relpos: terms); know[] holds what
   is known of each pixel there and gets what is computed; 0, or DECLINE */
static int
terms(const Fit *f, double X, double Y, const Py_ssize_t *use, Py_ssize_t nuse, Known *know, Terms *t)
{ double jtj00 = 0.0, jtj01 = 0.0, jtj11 = 0.0, jtr0 = 0.0, jtr1 = 0.0, ssr = 0.0;
  Py_ssize_t used = 0;
  const double h = FD_STEP;
  for(Py_ssize_t i = 0; i < nuse; i++)
  { const Pixel *p = &f->pix[use[i]];
    Known *k = &know[use[i]];
    int rc = known_rho(f, p, X, Y, k);
    if ( rc == DECLINE )
      return DECLINE;
    if ( rc == 1 )
      continue;
    if ( k->drc < 0 )
    { int rcx = model_range(X + h + p->ox, Y + p->oy, p->a, f->hb, f->r_cyl, &k->rx);
      if ( rcx == DECLINE )
	return DECLINE;
      int rcy = model_range(X + p->ox, Y + h + p->oy, p->a, f->hb, f->r_cyl, &k->ry);
      if ( rcy == DECLINE )
	return DECLINE;
      k->drc = (signed char)(rcx == 1 || rcy == 1);
    }
    if ( k->drc )
      continue;
    double rho = k->rho;
    double res = p->r - rho;
    double gx = (k->rx - rho) / h, gy = (k->ry - rho) / h;
    jtj00 += gx * gx;
    jtj01 += gx * gy;
    jtj11 += gy * gy;
    jtr0 += gx * res;
    jtr1 += gy * res;
    ssr += res * res;
    used += 1;
  }
  double cost = ssr;
  if ( f->bearing )
  { double a0 = ang(f, X, Y);
    double w0 = f->a_b - a0, wx = ang(f, X + h, Y) - a0, wy = ang(f, X, Y + h) - a0;
    if ( isinf(w0) || isinf(wx) || isinf(wy) )
      return DECLINE;			/* math.fmod: ValueError */
    double res = phx_wrap_finite(w0);
    double gx = phx_wrap_finite(wx) / h;
    double gy = phx_wrap_finite(wy) / h;
    double w = f->w_b;
    jtj00 += w * gx * gx;
    jtj01 += w * gx * gy;
    jtj11 += w * gy * gy;
    jtr0 += w * gx * res;
    jtr1 += w * gy * res;
    cost += w * res * res;
  }
  t->jtj00 = jtj00; t->jtj01 = jtj01; t->jtj11 = jtj11; t->jtr0 = jtr0; t->jtr1 = jtr1;
  t->ssr = ssr; t->used = used; t->cost = cost;
  return 0;
}

/* terms()'s cost alone at a trial point (X, Y) of the line search, the
   same bits: a pixel counts when its range and both shifted ranges are
   not None, and a shifted range is None exactly when its head is at or
   inside the cylinder's radius (model_range's first test). It cannot
   raise where the range did not (the beam's direction and half width are
   the same, the shift only moves the head), so the shifted ranges
   themselves are not needed; nor the bearing's derivatives, which are
   never infinite (atan2 is bounded). know[] gets the trial point's model
   ranges (rc < 0 on entry); 0 with *cost, or DECLINE. */
static int
cost_at(const Fit *f, double X, double Y, const Py_ssize_t *use, Py_ssize_t nuse, Known *know, double *cost)
{ double ssr = 0.0;
  const double h = FD_STEP;
  for(Py_ssize_t i = 0; i < nuse; i++)
  { const Pixel *p = &f->pix[use[i]];
    int rc = known_rho(f, p, X, Y, &know[use[i]]);
    if ( rc == DECLINE )
      return DECLINE;
    if ( rc == 1 )
      continue;
    if ( phx_hypot(-(X + h + p->ox), -(Y + p->oy)) <= f->r_cyl ||
	 phx_hypot(-(X + p->ox), -(Y + h + p->oy)) <= f->r_cyl )
      continue;
    double res = p->r - know[use[i]].rho;
    ssr += res * res;
  }
  double c = ssr;
  if ( f->bearing )
  { double w0 = f->a_b - ang(f, X, Y);
    if ( isinf(w0) )
      return DECLINE;			/* math.fmod: ValueError */
    double res = phx_wrap_finite(w0);
    c += f->w_b * res * res;
  }
  *cost = c;
  return 0;
}

static void
forget(Known *know, Py_ssize_t npix)
{ for(Py_ssize_t i = 0; i < npix; i++)
    know[i].rc = know[i].drc = -1;
}

/* The fit; 0 with out[] (X, Y, ssr, gdop) and *used set, 1 for the
   Python's None (too few pixels, a singular system, not settled), or
   DECLINE. use[] (npix entries) is the working list of pixels; know[]
   and trial[] (npix entries each) what is known of each pixel at the
   current point and at the line search's trial point. */
static int
fit_run(const Fit *f, Py_ssize_t npix, double X, double Y, Py_ssize_t n_min, double outlier,
	long iterations, Py_ssize_t *use, Known *know, Known *trial, double out[4], Py_ssize_t *used_out)
{ Py_ssize_t nuse = npix;
  Terms t;
  for(Py_ssize_t i = 0; i < npix; i++)
    use[i] = i;
  forget(know, npix);
  for(;;)
  { int settled = 0;
    long its = 0;
    while ( its < iterations )
    { its += 1;
      if ( terms(f, X, Y, use, nuse, know, &t) == DECLINE )
	return DECLINE;
      double det = t.jtj00 * t.jtj11 - t.jtj01 * t.jtj01;
      if ( t.used < n_min || det <= 1e-12 )
	return 1;
      double dX = (t.jtj11 * t.jtr0 - t.jtj01 * t.jtr1) / det;
      double dY = (t.jtj00 * t.jtr1 - t.jtj01 * t.jtr0) / det;
      double lam = 1.0;
      int lowered = 0;
      for(int k = 0; k < 6; k++)
      { double c;
	forget(trial, npix);
	if ( cost_at(f, X + lam * dX, Y + lam * dY, use, nuse, trial, &c) == DECLINE )
	  return DECLINE;
	if ( c <= t.cost )
	{ lowered = 1;
	  break;
	}
	lam *= 0.5;
      }
      if ( !lowered )
      { settled = 1;			/* at the minimum (the model's kinks) */
	break;
      }
      X += lam * dX;			/* the trial point's very bits */
      Y += lam * dY;
      memcpy(know, trial, (size_t)npix * sizeof *know);
      if ( phx_hypot(lam * dX, lam * dY) < 1e-4 )
      { settled = 1;
	break;
      }
    }
    if ( !settled )
      return 1;
    /* the worst residual: max() of (|r - rho|, k), ties to the later pixel,
       a NaN never taken over (nor replaced) */
    Py_ssize_t worst = -1;
    double wres = 0.0;
    for(Py_ssize_t i = 0; i < nuse; i++)
    { const Pixel *p = &f->pix[use[i]];
      int rc = known_rho(f, p, X, Y, &know[use[i]]);
      if ( rc == DECLINE )
	return DECLINE;
      if ( rc == 1 )
	continue;
      double e = fabs(p->r - know[use[i]].rho);
      if ( worst < 0 || e >= wres )
      { worst = i;
	wres = e;
      }
    }
    if ( worst < 0 || wres <= outlier || nuse <= n_min )
      break;
    /* use.remove(k): drop the worst pixel, keep the order */
    memmove(use + worst, use + worst + 1, (size_t)(nuse - worst - 1) * sizeof *use);
    nuse -= 1;
  }
  if ( terms(f, X, Y, use, nuse, know, &t) == DECLINE )
    return DECLINE;
  double det = t.jtj00 * t.jtj11 - t.jtj01 * t.jtj01;
  if ( t.used < n_min || det <= 1e-12 )
    return 1;
  out[0] = X;
  out[1] = Y;
  out[2] = t.ssr;
  out[3] = 0.5 * (t.jtj00 + t.jtj11) / det;
  *used_out = t.used;
  return 0;
}

/* an exact int in [lo, hi]; 0 when o is not one */
static int
exact_int(PyObject *o, long lo, long hi, long *out)
{ if ( !PyLong_CheckExact(o) )
    return 0;
  int overflow = 0;
  long v = PyLong_AsLongAndOverflow(o, &overflow);
  if ( overflow || (v == -1 && PyErr_Occurred()) )
  { PyErr_Clear();
    return 0;
  }
  if ( v < lo || v > hi )
    return 0;
  *out = v;
  return 1;
}

/* The pixels (a list of (ox, oy, a, r)) and the bearing (None or
   (a_b, w_b, hox, hoy)) of fit() and fit_cost(), copied out of the Python
   objects (nothing after this runs Python code) into f, with the working
   buffers: f->pix and *use npix entries, *know 2 npix (the current
   point's and the trial point's); 0 (free them with PyMem_Free), DECLINE
   (nothing allocated), or -1 with an error set. */
static int
fit_args(PyObject *pixl, PyObject *bear, double hb, double r_cyl, Fit *f, Py_ssize_t *npix_out,
	 Py_ssize_t **use, Known **know)
{ f->hb = hb;
  f->r_cyl = r_cyl;
  f->bearing = 0;
  f->a_b = f->w_b = f->hox = f->hoy = 0.0;
  if ( !PyList_CheckExact(pixl) )
    return DECLINE;
  if ( bear != Py_None )
  { if ( !PyTuple_CheckExact(bear) || PyTuple_GET_SIZE(bear) != 4 ||
	 !exact_float(PyTuple_GET_ITEM(bear, 0), &f->a_b) || !exact_float(PyTuple_GET_ITEM(bear, 1), &f->w_b) ||
	 !exact_float(PyTuple_GET_ITEM(bear, 2), &f->hox) || !exact_float(PyTuple_GET_ITEM(bear, 3), &f->hoy) )
      return DECLINE;
    f->bearing = 1;
  }
  Py_ssize_t npix = PyList_GET_SIZE(pixl);
  if ( npix > 100000 )
    return DECLINE;
  size_t n = (size_t)(npix > 0 ? npix : 1);
  Pixel *pix = PyMem_Malloc(n * sizeof *pix);
  *use = PyMem_Malloc(n * sizeof **use);
  *know = PyMem_Malloc(2 * n * sizeof **know);
  if ( pix == NULL || *use == NULL || *know == NULL )
  { PyMem_Free(pix);
    PyMem_Free(*use);
    PyMem_Free(*know);
    PyErr_NoMemory();
    return -1;
  }
  for(Py_ssize_t i = 0; i < npix; i++)
  { PyObject *q = PyList_GET_ITEM(pixl, i);
    if ( !PyTuple_CheckExact(q) || PyTuple_GET_SIZE(q) != 4 ||
	 !exact_float(PyTuple_GET_ITEM(q, 0), &pix[i].ox) || !exact_float(PyTuple_GET_ITEM(q, 1), &pix[i].oy) ||
	 !exact_float(PyTuple_GET_ITEM(q, 2), &pix[i].a) || !exact_float(PyTuple_GET_ITEM(q, 3), &pix[i].r) )
    { PyMem_Free(pix);
      PyMem_Free(*use);
      PyMem_Free(*know);
      return DECLINE;
    }
  }
  f->pix = pix;
  *npix_out = npix;
  return 0;
}

static PyObject *
py_fit(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{ (void)self;
  if ( nargs != 9 )
  { PyErr_SetString(PyExc_TypeError, "fit: 9 arguments (pix, X0, Y0, half_beam, r_cyl, n_min, outlier, "
		    "iterations, bearing)");
    return NULL;
  }
  double X0, Y0, hb, r_cyl, outlier;
  long n_min, iterations;
  Fit f;
  Py_ssize_t npix, *use;
  Known *know;
  if ( !exact_float(args[1], &X0) || !exact_float(args[2], &Y0) ||
       !exact_float(args[3], &hb) || !exact_float(args[4], &r_cyl) ||
       !exact_int(args[5], 0, 1000000, &n_min) || !exact_float(args[6], &outlier) ||
       !exact_int(args[7], LONG_MIN, LONG_MAX, &iterations) )
    return declined();
  int rc = fit_args(args[0], args[8], hb, r_cyl, &f, &npix, &use, &know);
  if ( rc != 0 )
    return rc == DECLINE ? declined() : NULL;
  double o[4];
  Py_ssize_t used = 0;
  PyObject *res;
  rc = fit_run(&f, npix, X0, Y0, (Py_ssize_t)n_min, outlier, iterations, use, know, know + npix, o, &used);
  if ( rc == DECLINE )
    res = declined();
  else if ( rc == 1 )
    res = Py_NewRef(Py_None);
  else
    res = Py_BuildValue("(ddndd)", o[0], o[1], used, o[2], o[3]);
  PyMem_Free((void *)f.pix);
  PyMem_Free(use);
  PyMem_Free(know);
  return res;
}

/* fit_cost(pix, X, Y, half_beam, r_cyl, bearing): the cost at (X, Y) of
   every pixel as the line search computes it (cost_at) and as terms()
   does, for the tests */
static PyObject *
py_fit_cost(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{ (void)self;
  if ( nargs != 6 )
  { PyErr_SetString(PyExc_TypeError, "fit_cost: 6 arguments (pix, X, Y, half_beam, r_cyl, bearing)");
    return NULL;
  }
  double X, Y, hb, r_cyl;
  Fit f;
  Py_ssize_t npix, *use;
  Known *know;
  if ( !exact_float(args[1], &X) || !exact_float(args[2], &Y) || !exact_float(args[3], &hb) ||
       !exact_float(args[4], &r_cyl) )
    return declined();
  int rc = fit_args(args[0], args[5], hb, r_cyl, &f, &npix, &use, &know);
  if ( rc != 0 )
    return rc == DECLINE ? declined() : NULL;
  for(Py_ssize_t i = 0; i < npix; i++)
    use[i] = i;
  forget(know, 2 * npix);
  double c = 0.0;
  Terms t;
  PyObject *res;
  if ( cost_at(&f, X, Y, use, npix, know, &c) == DECLINE ||
       terms(&f, X, Y, use, npix, know + npix, &t) == DECLINE )
    res = declined();
  else
    res = Py_BuildValue("(dd)", c, t.cost);
  PyMem_Free((void *)f.pix);
  PyMem_Free(use);
  PyMem_Free(know);
  return res;
}


/* ------------------------------------------------------------------ */
/* relpos._edge_python: one side of the edge bearing's bracket          */

/* what a raw ping saw, relpos._edge_python's kind(q): 1 the segment's
   object, -1 past it, 0 neither */
static int
edge_kind(double r, double r_seg, double dr, double r_max, double beyond)
{ if ( 0.0 < r && r <= r_max && fabs(r - r_seg) <= dr )
    return 1;
  if ( r_seg + beyond < r && r <= r_max )
    return -1;
  return 0;
}

/* relpos._edge_python's walk on the kinds of n raw pings, from k by step
   (+1 or -1): 1 with *on, *off the indices of the outermost ping that saw
   the segment's object and the first of two that saw past it, 0 for the
   Python's None */
static int
edge_walk(const signed char *kinds, Py_ssize_t n, Py_ssize_t k, long step, Py_ssize_t *on_out, Py_ssize_t *off_out)
{ Py_ssize_t on = k, pending = -1;
  for(Py_ssize_t i = k + step; 0 <= i && i < n; i += step)
  { int c = kinds[i];
    if ( c == 1 )
    { on = i;
      pending = -1;
    } else if ( c == -1 )
    { if ( pending < 0 )
	pending = i;
      else
      { /* two returns from beyond: the edge is passed, unless two agreeing
	   returns follow (then these were two false ranges on the object) */
	int seen[2], ns = 0;
	for(Py_ssize_t m = i + step; 0 <= m && m < n && ns < 2; m += step)
	  if ( kinds[m] != 0 )
	    seen[ns++] = kinds[m];
	if ( !(ns == 2 && seen[0] == 1 && seen[1] == 1) )
	{ *on_out = on;
	  *off_out = pending;
	  return 1;
	}
	pending = -1;
      }
    }
  }
  return 0;
}

/* edge_walk(raw, k, step, r_seg, dr, r_max, beyond) -> (on, pending), None
   or NotImplemented: relpos._edge_python, the walk from raw[k] by step
   (+1 or -1) on the kinds of every raw ping; on and pending are raw's own
   tuples. Declines unless raw is a list of tuples of at least three items
   whose third (the range) is an exact float, the numbers exact floats and
   0 <= k < len(raw) (the Python raises or indexes from the end). */
static PyObject *
py_edge_walk(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{ (void)self;
  if ( nargs != 7 )
  { PyErr_SetString(PyExc_TypeError, "edge_walk: 7 arguments (raw, k, step, r_seg, dr, r_max, beyond)");
    return NULL;
  }
  PyObject *raw = args[0];
  long k, step;
  double r_seg, dr, r_max, beyond;
  if ( !PyList_CheckExact(raw) || !exact_int(args[1], 0, PY_SSIZE_T_MAX, &k) ||
       !exact_int(args[2], -1, 1, &step) || step == 0 || !exact_float(args[3], &r_seg) ||
       !exact_float(args[4], &dr) || !exact_float(args[5], &r_max) || !exact_float(args[6], &beyond) )
    return declined();
  Py_ssize_t n = PyList_GET_SIZE(raw);
  if ( k >= n )
    return declined();			/* raw[k]: IndexError */
  /* every ping's kind first, as the Python does (nothing here runs Python
     code: exact tuples and floats only) */
  signed char kbuf[256];
  signed char *kinds = n <= (Py_ssize_t)sizeof kbuf ? kbuf : PyMem_Malloc((size_t)n);
  if ( kinds == NULL )
    return PyErr_NoMemory();
  for(Py_ssize_t i = 0; i < n; i++)
  { PyObject *q = PyList_GET_ITEM(raw, i);
    double r;
    if ( !PyTuple_CheckExact(q) || PyTuple_GET_SIZE(q) < 3 || !exact_float(PyTuple_GET_ITEM(q, 2), &r) )
    { if ( kinds != kbuf )
	PyMem_Free(kinds);
      return declined();
    }
    kinds[i] = (signed char)edge_kind(r, r_seg, dr, r_max, beyond);
  }
  Py_ssize_t found_on, found_off;
  int found = edge_walk(kinds, n, k, step, &found_on, &found_off);
  if ( kinds != kbuf )
    PyMem_Free(kinds);
  if ( !found )
    Py_RETURN_NONE;
  return PyTuple_Pack(2, PyList_GET_ITEM(raw, found_on), PyList_GET_ITEM(raw, found_off));
}


/* ------------------------------------------------------------------ */
/* guidance: a path's points (Path.at on the packed pieces)            */

/* a path piece's doubles (guidance.Path.packed; tactical/_path.h) */
#define PIECE PHX_PATH_PIECE

/* guidance.Path.at (tactical/_path.h); DECLINE where the Python raises */
static int
path_at(const double *pieces, Py_ssize_t npieces, double length, double s, double out[6])
{ return phx_path_at(pieces, npieces, length, s, out) < 0 ? DECLINE : 0;
}

/* the pieces of a packed path: a bytes object of a whole number of pieces */
static int
packed_pieces(PyObject *b, const double **pieces, Py_ssize_t *n)
{ if ( !PyBytes_CheckExact(b) || PyBytes_GET_SIZE(b) % (Py_ssize_t)(PIECE * sizeof(double)) != 0 )
    return 0;
  *pieces = (const double *)PyBytes_AS_STRING(b);
  *n = PyBytes_GET_SIZE(b) / (Py_ssize_t)(PIECE * sizeof(double));
  return 1;
}


/* round(v, 4) as Python gives it (common/_pymath.h; a negative v is
   rounded as -round(-v, 4): CPython rounds the magnitude and keeps the
   sign); 0 where phx_round_dec does not apply */
static int
round4(double v, double *out)
{ if ( v < 0.0 )
  { if ( !phx_round_dec(-v, 4, out) )
      return 0;
    *out = -*out;
    return 1;
  }
  return phx_round_dec(v, 4, out);
}

/* polyline(pieces, length, n) -> (xs, ys) or NotImplemented:
   guidance.Path._polyline_python, the path at n points equally spaced in
   arc length, each coordinate rounded to 4 decimals. Declines where a
   point's rounding is not phx_round_dec's (a non-finite, huge or tiny
   value) or where the Python raises (n < 2 divides by zero) */
static PyObject *
py_polyline(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{ (void)self;
  if ( nargs != 3 )
  { PyErr_SetString(PyExc_TypeError, "polyline: 3 arguments (pieces, length, n)");
    return NULL;
  }
  const double *pieces;
  Py_ssize_t npieces;
  double length;
  long n;
  if ( !packed_pieces(args[0], &pieces, &npieces) || !exact_float(args[1], &length) ||
       !exact_int(args[2], 2, 1000000, &n) )
    return declined();
  double *xy = PyMem_Malloc((size_t)n * 2 * sizeof(double));
  if ( xy == NULL )
    return PyErr_NoMemory();
  for(long i = 0; i < n; i++)
  { double pt[6];
    double s = length * (double)i / (double)(n - 1);
    if ( path_at(pieces, npieces, length, s, pt) == DECLINE ||
	 !round4(pt[0], &xy[2 * i]) || !round4(pt[1], &xy[2 * i + 1]) )
    { PyMem_Free(xy);
      return declined();
    }
  }
  PyObject *xs = PyList_New(n), *ys = PyList_New(n);
  if ( xs == NULL || ys == NULL )
    goto fail;
  for(long i = 0; i < n; i++)
  { PyObject *x = PyFloat_FromDouble(xy[2 * i]), *y = PyFloat_FromDouble(xy[2 * i + 1]);
    if ( x == NULL || y == NULL )
    { Py_XDECREF(x);
      Py_XDECREF(y);
      goto fail;
    }
    PyList_SET_ITEM(xs, i, x);
    PyList_SET_ITEM(ys, i, y);
  }
  PyMem_Free(xy);
  return Py_BuildValue("(NN)", xs, ys);
fail:
  PyMem_Free(xy);
  Py_XDECREF(xs);
  Py_XDECREF(ys);
  return NULL;
}


/* ------------------------------------------------------------------ */
/* guidance._cruise_speed_python                                       */

/* the limits it reads, in guidance.CRUISE_LIMITS' order */
enum { C_SURGE, C_SWAY, C_LOS, C_YAW, C_ACCEL, C_XS, C_YS, C_NLIM };

/* the body-relative head position, guidance._head */
static void
head_cs(double X, double Y, double c, double s, double x_s, double y_s, double *hx, double *hy)
{ *hx = X + c * x_s - s * y_s;
  *hy = Y + s * x_s + c * y_s;
}


/* whether two doubles have the same bits (NaN: never a number here) */
static inline int
same_bits(double a, double b)
{ return memcmp(&a, &b, sizeof a) == 0;
}

/* an upper bound of phx_hypot(a, b) for finite a, b: the exact value is at
   most |a| + |b|, the result within an ulp of it (common/_pymath.h) */
static inline double
hypot_high(double a, double b)
{ return (fabs(a) + fabs(b)) * (1.0 + 0x1p-40);
}

/* a lower bound of 1 / phx_hypot(a, b), where that is not zero; NaN where
   both are zero (the exact path then declines) or a bound is not finite */
static inline double
upper_inv(double a, double b)
{ if ( a == 0.0 && b == 0.0 )
    return NAN;
  double h = hypot_high(a, b);
  return isfinite(h) && h > 0x1p-1000 ? 1.0 / h : NAN;	/* no bound among subnormals */
}

static PyObject *
py_cruise_speed(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{ (void)self;
  if ( nargs != 5 )
  { PyErr_SetString(PyExc_TypeError, "cruise_speed: 5 arguments (pieces, length, psi_travel, face, limits)");
    return NULL;
  }
  const double *pieces;
  Py_ssize_t npieces;
  double length, psi_travel, lim[C_NLIM];
  PyObject *limt = args[4];
  if ( !packed_pieces(args[0], &pieces, &npieces) || !exact_float(args[1], &length) ||
       !exact_float(args[2], &psi_travel) || !PyBool_Check(args[3]) ||
       !PyTuple_CheckExact(limt) || PyTuple_GET_SIZE(limt) != C_NLIM )
    return declined();
  for(int i = 0; i < C_NLIM; i++)
    if ( !exact_float(PyTuple_GET_ITEM(limt, i), &lim[i]) )
      return declined();
  int face = args[3] == Py_True;
  /* n = max(2, int(length / 0.02) + 1) */
  double q = length / 0.02;
  if ( !(fabs(q) < 1e9) )
    return declined();			/* int() of a NaN or an infinity raises; a huge n: Python's own loop */
  long n = (long)q + 1;			/* int() truncates toward zero, as the cast */
  if ( n < 2 )
    n = 2;
  if ( !face && isinf(psi_travel) )
    return declined();			/* math.cos: ValueError */
  double v = INFINITY;
  /* the heading's cosine and sine, which the Python takes twice a sample
     (here and in _head): once a call for a fixed heading, once a sample
     when facing (cos and sin are functions: the same values) */
  double c_fixed = face ? 0.0 : cos(psi_travel), s_fixed = face ? 0.0 : sin(psi_travel);
  if ( lim[C_SURGE] == 0.0 || lim[C_SWAY] == 0.0 )
    return declined();			/* ZeroDivisionError (at every sample: n >= 2) */
  /* Each sample lowers v by up to four terms (the ellipse, the line of
     sight, the turn rate when facing, the arc). A term is computed exactly
     unless it cannot lower v, which is shown without its hypot:
     - the ellipse's operands the same bits as the last sample's (a fixed
       heading on a line): the same term, already in v;
     - a bound: phx_hypot_low (common/_pymath.h) below each hypot, and
       (|a| + |b|)(1 + 2**-40) above it; every operation after it is a
       rounded division, product or square root, monotone in the hypot, so
       the term from the bound is on the right side of the exact one, and
       where the bound does not lower v the exact term does not either.
     The branches (D > 1e-6, cross > 1e-9, ...) are decided from the
     bounds only where the bounds decide them; otherwise the hypot. */
  double ea = NAN, eb = NAN;		/* the ellipse's last operands (NaN: none) */
  for(long i = 0; i < n; i++)
  { double s = length * (double)i / (double)(n - 1);
    double pt[6];
    if ( path_at(pieces, npieces, length, s, pt) == DECLINE )
      return declined();
    double x = pt[0], y = pt[1], tx = pt[2], ty = pt[3], kx = pt[4], ky = pt[5];
    double psi = face ? phx_atan2(-y, -x) : psi_travel;
    double c = face ? cos(psi) : c_fixed, si = face ? sin(psi) : s_fixed;
    double ub = c * tx + si * ty, vb = -si * tx + c * ty;
    double a = ub / lim[C_SURGE], b = vb / lim[C_SWAY], w;
    if ( !(same_bits(a, ea) && same_bits(b, eb)) && !(upper_inv(a, b) >= v) )
    { double e = phx_hypot(a, b);
      if ( e == 0.0 )
	return declined();		/* ZeroDivisionError */
      w = 1.0 / e;
      if ( w < v )
	v = w;
      ea = a; eb = b;
    }
    double hx, hy;
    head_cs(x, y, c, si, lim[C_XS], lim[C_YS], &hx, &hy);
    double num = fabs(hx * ty - hy * tx);
    double DL = phx_hypot_low(hx, hy);
    int far_ = DL > 1e-6;		/* then D > 1e-6 */
    if ( far_ && lim[C_LOS] >= 0.0 )
    { double crossU = num / DL;		/* >= cross */
      if ( !(crossU <= 1e-9) && !(lim[C_LOS] * DL / crossU >= v) )
      { double D = phx_hypot(hx, hy);
	double cross = num / D;
	if ( cross > 1e-9 )
	{ w = lim[C_LOS] * D / cross;
	  if ( w < v )
	    v = w;
	}
      }
    } else
    { double D = phx_hypot(hx, hy);
      far_ = D > 1e-6;
      if ( far_ )
      { double cross = num / D;
	if ( cross > 1e-9 )
	{ w = lim[C_LOS] * D / cross;
	  if ( w < v )
	    v = w;
	}
      }
    }
    if ( far_ && face )
    { /* the heading turns with the CoM's line of sight */
      double num2 = fabs(x * ty - y * tx);
      double rL = phx_hypot_low(x, y);
      if ( !(rL > 0.0 && lim[C_YAW] >= 0.0 && (num2 / rL <= 1e-9 || lim[C_YAW] * rL / (num2 / rL) >= v)) )
      { double rc = phx_hypot(x, y);
	if ( rc == 0.0 )
	  return declined();		/* ZeroDivisionError */
	double cc = num2 / rc;
	if ( cc > 1e-9 )
	{ w = lim[C_YAW] * rc / cc;
	  if ( w < v )
	    v = w;
	}
      }
    }
    if ( kx != 0.0 || ky != 0.0 )	/* else k = 0: no term */
    { double kL = phx_hypot_low(kx, ky), kU = hypot_high(kx, ky);
      if ( !(kU <= 1e-9) &&
	   !(kL > 1e-9 && lim[C_ACCEL] >= 0.0 && sqrt(lim[C_ACCEL] / kU) >= v) )
      { double k = phx_hypot(kx, ky);
	if ( k > 1e-9 )
	{ double q = lim[C_ACCEL] / k;
	  if ( q < 0.0 )
	    return declined();		/* math.sqrt: ValueError */
	  w = sqrt(q);
	  if ( w < v )
	    v = w;
	}
      }
    }
  }
  return PyFloat_FromDouble(v);
}


/* ------------------------------------------------------------------ */
/* guidance._worst_points_python                                       */

/* the limits it reads, in guidance.WORST_LIMITS' order */
enum { W_X0, W_X1, W_Y0, W_Y1, W_XS, W_YS, W_RCYL, W_SIGMAS, W_FIX, W_RATE, W_PER, W_NLIM };

/* The heading's cosine and sine, kept from the last sample: the same psi
   (the same bits) gives the same values (a fixed travel heading, a turn's
   ends). */
typedef struct { uint64_t psi_bits; int have; double c, s; } CosSin;

static void
cos_sin(CosSin *k, double psi)
{ uint64_t b;
  memcpy(&b, &psi, sizeof b);
  if ( !k->have || b != k->psi_bits )
  { k->psi_bits = b; k->have = 1;
    k->c = cos(psi); k->s = sin(psi);
  }
}

/* guidance.clearances at (X, Y, psi), each less its required value req[j],
   taken into the running minimum *worst in the order of the four
   (CoM-wall, head-wall, CoM-cylinder surface, head-cylinder surface), as
   min(worst, *(c - q ...)) does; DECLINE for an infinite psi (math.cos
   raises). The two cylinder clearances need a hypot each: it is computed
   only where the bound phx_hypot_low (common/_pymath.h) does not already
   show that the margin cannot lower the minimum (the rounded operations
   are monotone, so the margin from the bound is at most the margin from
   the hypot: the same minimum). */
static int
clearances_into(const double *lim, double X, double Y, double psi, CosSin *k, const double req[4],
		double *worst)
{ if ( isinf(psi) )
    return DECLINE;
  double hx, hy;
  cos_sin(k, psi);
  head_cs(X, Y, k->c, k->s, lim[W_XS], lim[W_YS], &hx, &hy);
  double x0 = lim[W_X0], x1 = lim[W_X1], y0 = lim[W_Y0], y1 = lim[W_Y1];
  double cw = X - x0, w;
  if ( (w = x1 - X) < cw ) cw = w;
  if ( (w = Y - y0) < cw ) cw = w;
  if ( (w = y1 - Y) < cw ) cw = w;
  double hw = hx - x0;
  if ( (w = x1 - hx) < hw ) hw = w;
  if ( (w = hy - y0) < hw ) hw = w;
  if ( (w = y1 - hy) < hw ) hw = w;
  if ( (w = cw - req[0]) < *worst ) *worst = w;
  if ( (w = hw - req[1]) < *worst ) *worst = w;
  if ( !((phx_hypot_low(X, Y) - lim[W_RCYL]) - req[2] >= *worst) &&
       (w = (phx_hypot(X, Y) - lim[W_RCYL]) - req[2]) < *worst )
    *worst = w;
  if ( !((phx_hypot_low(hx, hy) - lim[W_RCYL]) - req[3] >= *worst) &&
       (w = (phx_hypot(hx, hy) - lim[W_RCYL]) - req[3]) < *worst )
    *worst = w;
  return 0;
}

/* four exact floats of a tuple */
static int
four_floats(PyObject *t, double out[4])
{ if ( !PyTuple_CheckExact(t) || PyTuple_GET_SIZE(t) != 4 )
    return 0;
  for(int i = 0; i < 4; i++)
    if ( !exact_float(PyTuple_GET_ITEM(t, i), &out[i]) )
      return 0;
  return 1;
}

/* the trajectory's pose (X, Y, psi) at t: sample_c(packed, t), or
   sample_python(t) where there is no packed data or compiled sample, or
   where the compiled sample declines (as Trajectory.sample does); 0,
   DECLINE (not three exact floats), or -1 with the error set. Both may run
   Python code: the caller's arguments, which hold them, stay alive. */
static PyObject *tact_sample;		/* tactical._tact.sample, or NULL */
static const PhxSampleApi *tact_api;	/* its core (tactical/_sample_api.h), or NULL */

static int
pose_at(PyObject *sample_c, PyObject *packed, PyObject *sample_py, double t, double pose[3])
{ int compiled = packed != Py_None && sample_c != Py_None;
  if ( compiled && sample_c == tact_sample && tact_api != NULL )
  { /* _tact.sample itself, its core called without the Python call (the
       same answer): its q at a finite t; at a non-finite t its None (or
       its TypeError for data that are not bytes) */
    compiled = 0;			/* declined: sample_python below */
    if ( isfinite(t) )
    { double q[9];
      int rc = tact_api->sample_core_bounded(packed, t, q);
      if ( rc < 0 )
	return -1;
      if ( rc == 0 )
      { pose[0] = q[0]; pose[1] = q[1]; pose[2] = q[2];
	return 0;
      }
    } else if ( !PyBytes_CheckExact(packed) )
    { PyErr_SetString(PyExc_TypeError, "sample: data must be a trajectory's packed bytes");
      return -1;
    }
  }
  PyObject *tt = PyFloat_FromDouble(t);
  if ( tt == NULL )
    return -1;
  PyObject *q = NULL;
  if ( compiled )
  { PyObject *a[2] = { packed, tt };
    q = PyObject_Vectorcall(sample_c, a, 2, NULL);
    if ( q == NULL )
    { Py_DECREF(tt);
      return -1;
    }
    if ( q == Py_None )
      Py_CLEAR(q);
  }
  if ( q == NULL )
    q = PyObject_Vectorcall(sample_py, &tt, 1, NULL);
  Py_DECREF(tt);
  if ( q == NULL )
    return -1;
  int rc = 0;
  if ( !PyTuple_CheckExact(q) || PyTuple_GET_SIZE(q) < 3 ||
       !exact_float(PyTuple_GET_ITEM(q, 0), &pose[0]) || !exact_float(PyTuple_GET_ITEM(q, 1), &pose[1]) ||
       !exact_float(PyTuple_GET_ITEM(q, 2), &pose[2]) )
    rc = DECLINE;
  Py_DECREF(q);
  return rc;
}

static PyObject *
py_worst_points(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{ (void)self;
  if ( nargs != 10 )
  { PyErr_SetString(PyExc_TypeError, "worst_points: 10 arguments (sample_c, packed, sample_python, t0, "
		    "duration, dt, unc_m, need, floor, limits)");
    return NULL;
  }
  PyObject *sample_c = args[0], *packed = args[1], *sample_py = args[2], *limt = args[9];
  double t0, duration, dt, unc, need[4], floor_[4], lim[W_NLIM];
  int has_floor = args[8] != Py_None;
  if ( !exact_float(args[3], &t0) || !exact_float(args[4], &duration) || !exact_float(args[5], &dt) ||
       !exact_float(args[6], &unc) || !four_floats(args[7], need) ||
       (has_floor && !four_floats(args[8], floor_)) ||
       !PyTuple_CheckExact(limt) || PyTuple_GET_SIZE(limt) != W_NLIM ||
       (packed != Py_None && !PyBytes_CheckExact(packed)) )
    return declined();
  for(int i = 0; i < W_NLIM; i++)
    if ( !exact_float(PyTuple_GET_ITEM(limt, i), &lim[i]) )
      return declined();
  if ( dt == 0.0 )
    return declined();			/* ZeroDivisionError */
  /* n = int(duration / dt) + 2 */
  double qn = duration / dt;
  if ( !(fabs(qn) < 1e9) )
    return declined();
  long n = (long)qn + 2;
  int grow = lim[W_SIGMAS] > 0.0;
  double worst = INFINITY, Xp = 0.0, Yp = 0.0, s = 0.0;
  int has_prev = 0;
  CosSin cs = { 0, 0, 0.0, 0.0 };
  for(long i = 0; i < n; i++)
  { double ti = (double)i * dt;
    double t = ti < duration ? ti : duration;	/* min(duration, i * dt) */
    double pose[3], req[4];
    int rc = pose_at(sample_c, packed, sample_py, t0 + t, pose);
    if ( rc < 0 )
      return NULL;
    if ( rc == DECLINE || isinf(pose[2]) )
      return declined();		/* math.cos of an infinity: ValueError */
    double X = pose[0], Y = pose[1];
    if ( grow )
    { if ( has_prev )
	s += phx_hypot(X - Xp, Y - Yp);
      Xp = X; Yp = Y; has_prev = 1;
      /* GuidanceLimits.margin_m(unc, t, s) */
      double g = unc + lim[W_RATE] * t + lim[W_PER] * s - lim[W_FIX];
      double m = lim[W_SIGMAS] * (g > 0.0 ? g : 0.0);
      for(int j = 0; j < 4; j++)
      { double w = need[j] + m;
	req[j] = has_floor && floor_[j] < w ? floor_[j] : w;
      }
    }
    else
      memcpy(req, need, sizeof req);
    (void)clearances_into(lim, X, Y, pose[2], &cs, req, &worst);
  }
  return PyFloat_FromDouble(worst);
}


/* ------------------------------------------------------------------ */
/* guidance.RestToRest and guidance._turn: a candidate's numbers       */

/* RestToRest.__init__'s six numbers (L, a, v, t_acc, t_cruise, duration)
   for finite exact floats: 0 with r set, DECLINE where the Python raises
   (ValueError) or a number is not finite (the Python keeps its own
   arithmetic of infinities). ``t_acc ** 2`` is CPython's float_pow, which
   for a positive base calls the C library's pow (a zero base: 0.0, as
   pow(0, 2) gives): pow here too, not the product. */
/* the C library's pow itself: the compiler would make pow(x, 2.0) x * x,
   which is not always the bits of pow's (nor of CPython's x ** 2) */
static double (*volatile libm_pow)(double, double) = pow;

static int
rest_numbers(double L, double v_max, double a_max, double r[6])
{ if ( !(v_max > 0 && a_max > 0) || L < 0 )
    return DECLINE;
  if ( !isfinite(L) || !isfinite(v_max) || !isfinite(a_max) )
    return DECLINE;
  double a = a_max, v = v_max, q = sqrt(a * L);
  if ( q < v )
    v = q;				/* min(float(v_max), math.sqrt(a L)) */
  double t_acc = v > 0 ? v / a : 0.0;
  double d_acc = 0.5 * a * libm_pow(t_acc, 2.0);
  double t_cruise = v > 0 ? (L - 2.0 * d_acc) / v : 0.0;
  r[0] = L; r[1] = a; r[2] = v; r[3] = t_acc; r[4] = t_cruise; r[5] = 2.0 * t_acc + t_cruise;
  for(int i = 0; i < 6; i++)
    if ( !isfinite(r[i]) )
      return DECLINE;
  return 0;
}


static PyObject *
py_rest_numbers(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{ (void)self;
  if ( nargs != 3 )
  { PyErr_SetString(PyExc_TypeError, "rest_numbers: 3 arguments (length, v_max, a_max)");
    return NULL;
  }
  double L, v, a, r[6];
  if ( !exact_float(args[0], &L) || !exact_float(args[1], &v) || !exact_float(args[2], &a) ||
       rest_numbers(L, v, a, r) == DECLINE )
    return declined();
  return phx_float_tuple(r, 6);
}

/* guidance._turn's signed angle and its profile's numbers: (d, L, a, v,
   t_acc, t_cruise, duration); declined for a non-finite difference of
   headings (math.fmod raises for an infinity) and where rest_numbers
   declines */
static PyObject *
py_turn_numbers(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{ (void)self;
  if ( nargs != 5 )
  { PyErr_SetString(PyExc_TypeError, "turn_numbers: 5 arguments (psi_from, psi_to, v_max, a_max, long_way)");
    return NULL;
  }
  double from, to, v, a, out[7];
  if ( !exact_float(args[0], &from) || !exact_float(args[1], &to) || !exact_float(args[2], &v) ||
       !exact_float(args[3], &a) || !PyBool_Check(args[4]) )
    return declined();
  double x = to - from;
  if ( !isfinite(x) )
    return declined();
  double d = phx_wrap_finite(x);	/* common.angles.wrap_pi */
  if ( args[4] == Py_True && fabs(d) > 1e-9 )
    d = d - copysign(PHX_TWO_PI, d);
  out[0] = d;
  if ( rest_numbers(fabs(d), v, a, out + 1) == DECLINE )
    return declined();
  return phx_float_tuple(out, 7);
}


/* ------------------------------------------------------------------ */
/* TacticalNavigator._range_var                                        */

/* range_var(resid, default) -> float, default or NotImplemented:
   TacticalNavigator._range_var_python, the pooled range noise of the
   recent fits: sum(q) / sum(dof) over the (q, dof) pairs, default where
   the dofs sum to 0 or less. CPython up to 3.11 sums floats one after
   the other from 0 (3.12 compensates: tactical.compiled.PYMATH_MATCHES
   keeps this module to the interpreters this holds for), and divides by
   the int as a double. Declined unless resid is a list of (float, int)
   tuples whose dofs (each within 2**40, their running sum within 2**62)
   stay far from overflow. */
static PyObject *
py_range_var(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{ (void)self;
  if ( nargs != 2 )
  { PyErr_SetString(PyExc_TypeError, "range_var: 2 arguments (resid, default)");
    return NULL;
  }
  PyObject *resid = args[0];
  if ( !PyList_CheckExact(resid) )
    return declined();
  Py_ssize_t n = PyList_GET_SIZE(resid);
  long long dof = 0;
  double q = 0.0;
  for(Py_ssize_t i = 0; i < n; i++)
  { PyObject *e = PyList_GET_ITEM(resid, i);
    if ( !PyTuple_CheckExact(e) || PyTuple_GET_SIZE(e) != 2 || !PyFloat_CheckExact(PyTuple_GET_ITEM(e, 0)) ||
	 !PyLong_CheckExact(PyTuple_GET_ITEM(e, 1)) )
      return declined();
    int overflow;
    long d = PyLong_AsLongAndOverflow(PyTuple_GET_ITEM(e, 1), &overflow);
    if ( overflow || d > (1L << 40) || d < -(1L << 40) )
      return declined();
    dof += d;
    if ( dof > (1LL << 62) || dof < -(1LL << 62) )
      return declined();		/* a next dof could overflow the sum: Python's ints */
    q += PyFloat_AS_DOUBLE(PyTuple_GET_ITEM(e, 0));	/* the sums' own order */
  }
  if ( dof <= 0 )
  { Py_INCREF(args[1]);
    return args[1];
  }
  return PyFloat_FromDouble(q / (double)dof);
}


/* ------------------------------------------------------------------ */
/* relpos.fit_position's pixels                                        */

/* relpos._pixels_python's pixel of the ping (t, b, r, psi) into v[4]: the
   head's offset at T (heading psi's cosine and sine, the C library's as
   math.cos and math.sin), the beam's direction and the range */
static inline void
pixel_of(double t, double b, double r, double psi, double T, double vx, double vy, double xs, double ys,
	 double v[4])
{ double c = cos(psi), s = sin(psi);
  v[0] = c * xs - s * ys + vx * (t - T);
  v[1] = s * xs + c * ys + vy * (t - T);
  v[2] = psi + b;
  v[3] = r;
}

/* pixels(pings, measured, T, vel, x_s, y_s) -> list or NotImplemented:
   relpos._pixels_python, each measured ping (t, b, r, psi) as the head's
   offset at T and its beam: (c x_s - s y_s + vx (t - T), s x_s + c y_s +
   vy (t - T), psi + b, r) with c, s the heading's cosine and sine (the C
   library's, as math.cos and math.sin). Declined (the Python runs) unless
   pings is a list of 4-tuples of finite floats, measured a list of bools
   at least as long (zip stops at the shorter: here the pings' length), and
   the numbers floats. */
static PyObject *
py_pixels(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{ (void)self;
  if ( nargs != 6 )
  { PyErr_SetString(PyExc_TypeError, "pixels: 6 arguments (pings, measured, T, vel, x_s, y_s)");
    return NULL;
  }
  PyObject *pings = args[0], *meas = args[1], *vel = args[3];
  double T, vx, vy, xs, ys;
  if ( !PyList_CheckExact(pings) || !PyList_CheckExact(meas) || PyList_GET_SIZE(meas) < PyList_GET_SIZE(pings) ||
       !exact_float(args[2], &T) || !PyTuple_CheckExact(vel) || PyTuple_GET_SIZE(vel) != 2 ||
       !exact_float(PyTuple_GET_ITEM(vel, 0), &vx) || !exact_float(PyTuple_GET_ITEM(vel, 1), &vy) ||
       !exact_float(args[4], &xs) || !exact_float(args[5], &ys) )
    return declined();
  Py_ssize_t n = PyList_GET_SIZE(pings);
  /* check everything first: nothing is built where the Python must run */
  for(Py_ssize_t i = 0; i < n; i++)
  { PyObject *p = PyList_GET_ITEM(pings, i), *m = PyList_GET_ITEM(meas, i);
    if ( !PyBool_Check(m) || !PyTuple_CheckExact(p) || PyTuple_GET_SIZE(p) != 4 )
      return declined();
    for(int j = 0; j < 4; j++)
    { PyObject *v = PyTuple_GET_ITEM(p, j);
      if ( !PyFloat_CheckExact(v) || !isfinite(PyFloat_AS_DOUBLE(v)) )
	return declined();
    }
  }
  /* the pixels' numbers first, into a buffer: making the tuples below may
     run a collection (and a finalizer that changes the lists), so nothing
     of the lists is read after the first allocation of an object */
  double *buf = PyMem_Malloc((size_t)(n > 0 ? n : 1) * 4 * sizeof(double));
  if ( buf == NULL )
    return PyErr_NoMemory();
  Py_ssize_t k = 0;
  for(Py_ssize_t i = 0; i < n; i++)
  { if ( PyList_GET_ITEM(meas, i) != Py_True )
      continue;
    PyObject *p = PyList_GET_ITEM(pings, i);
    double t = PyFloat_AS_DOUBLE(PyTuple_GET_ITEM(p, 0)), b = PyFloat_AS_DOUBLE(PyTuple_GET_ITEM(p, 1));
    double r = PyFloat_AS_DOUBLE(PyTuple_GET_ITEM(p, 2)), psi = PyFloat_AS_DOUBLE(PyTuple_GET_ITEM(p, 3));
    pixel_of(t, b, r, psi, T, vx, vy, xs, ys, buf + 4 * k++);
  }
  PyObject *out = PyList_New(k);
  if ( out == NULL )
  { PyMem_Free(buf);
    return NULL;
  }
  for(Py_ssize_t i = 0; i < k; i++)
  { PyObject *q = phx_float_tuple(buf + 4 * i, 4);
    if ( q == NULL )
    { PyMem_Free(buf);
      Py_DECREF(out);
      return NULL;
    }
    PyList_SET_ITEM(out, i, q);
  }
  PyMem_Free(buf);
  return out;
}


/* ------------------------------------------------------------------ */
/* round(x, nd) for the level's log records (tactical.navigator)       */

static PyObject *builtin_round;		/* builtins.round */

/* round_dec(x, nd): round(x, nd), the same object type and bits; a float
   and an int nd in 0..9 by phx_round_dec (common/_pymath.h; a negative x
   as -round(-x, nd): CPython rounds the magnitude and keeps the sign),
   anything else (or a value phx_round_dec leaves) by round itself, with its
   answer or exception */
static PyObject *
py_round_dec(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{ (void)self;
  if ( nargs == 2 && PyFloat_CheckExact(args[0]) && PyLong_CheckExact(args[1]) )
  { int overflow;
    long nd = PyLong_AsLongAndOverflow(args[1], &overflow);
    if ( !overflow && nd >= 0 && nd <= 9 )
    { double x = PyFloat_AS_DOUBLE(args[0]), r;
      if ( x < 0.0 )
      { if ( phx_round_dec(-x, (int)nd, &r) )
	  return PyFloat_FromDouble(-r);
      } else if ( phx_round_dec(x, (int)nd, &r) )
	return PyFloat_FromDouble(r);
    }
    if ( PyErr_Occurred() )
      return NULL;
  }
  return PyObject_Vectorcall(builtin_round, args, (size_t)nargs, NULL);
}


/* ------------------------------------------------------------------ */
/* for the tests: the math of common/_pymath.h                         */

static PyObject *
py_hypot2(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{ double x, y;
  (void)self;
  if ( nargs != 2 || !exact_float(args[0], &x) || !exact_float(args[1], &y) )
  { PyErr_SetString(PyExc_TypeError, "hypot: two floats");
    return NULL;
  }
  return PyFloat_FromDouble(phx_hypot(x, y));
}

static PyObject *
py_hypot_bounds(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{ double x, y;
  (void)self;
  if ( nargs != 2 || !exact_float(args[0], &x) || !exact_float(args[1], &y) )
  { PyErr_SetString(PyExc_TypeError, "hypot_bounds: two floats");
    return NULL;
  }
  return Py_BuildValue("(dd)", phx_hypot_low(x, y), hypot_high(x, y));
}

static PyObject *
py_atan2(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{ double y, x;
  (void)self;
  if ( nargs != 2 || !exact_float(args[0], &y) || !exact_float(args[1], &x) )
  { PyErr_SetString(PyExc_TypeError, "atan2: two floats");
    return NULL;
  }
  return PyFloat_FromDouble(phx_atan2(y, x));
}

/* ------------------------------------------------------------------ */
/* cylinder.classify, the "range" test                                 */

#define CLASSIFY_PIX_MAX 4096

static const char *const CL_NAME[] =
{ "n", "pings", "measured", "prev_r_m", "next_r_m", "cylinder_test", "head_step_rad", "r_cyl_m",
  "beam_width_rad", "n_cyl_min", "cyl_count_tol_lo", "cyl_count_tol_hi", "cyl_count_slack",
  "convex_end_sigmas", "convex_tol_m", "range",
  "cylinder", "too_few", "too_many", "no_neighbour", "behind_neighbour", "not_convex" };
enum
{ CL_N, CL_PINGS, CL_MEASURED, CL_PREV, CL_NEXT, CL_TEST, CL_STEP, CL_RCYL, CL_BEAM, CL_NMIN, CL_TOLLO,
  CL_TOLHI, CL_SLACK, CL_SIGMAS, CL_CONVTOL, CL_RANGE,
  CL_CYLINDER, CL_TOO_FEW, CL_TOO_MANY, CL_NO_NEIGHBOUR, CL_BEHIND, CL_NOT_CONVEX, CL_NNAMES
};
static PyObject *cl_name[CL_NNAMES];

static PyObject *
cl_reason(int which)
{ Py_INCREF(cl_name[which]);
  return cl_name[which];
}

/* classify(seg, n_cyl_min, n_max, front_margin_m, centre_margin_m, p, noise_m)
   -> reason or NotImplemented: tactical.cylinder.classify with p given and
   p.cylinder_test "range" (the navigator's call), the same comparisons on
   the same numbers: the count bounds of count_bounds (apparent_width over
   nav_step), the central range, the neighbours, the convex end test
   (statistics.median of the measured ranges) and _edge_means (sum from 0
   left to right, CPython up to 3.11).  NotImplemented where the Python
   code must run: another test, a number that is not an exact float (an int
   where the parameters give ints), a ping that is not a tuple of four exact
   floats, a measured flag that is not a bool, a non-finite or NaN value
   where Python would raise or sort differently. */
static PyObject *
py_classify(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{ (void)self;
  if ( nargs != 7 )
  { PyErr_SetString(PyExc_TypeError, "classify: 7 arguments (seg, n_cyl_min, n_max, front, centre, p, noise)");
    return NULL;
  }
  if ( intern_names(cl_name, CL_NAME, CL_NNAMES) < 0 )
    return NULL;
  PyObject *seg = args[0], *p = args[5];
  double front, centre, noise;
  if ( p == Py_None || !exact_float(args[3], &front) || !exact_float(args[4], &centre) ||
       !exact_float(args[6], &noise) )
    return declined();
  PyObject *o[CL_RANGE] = {NULL};
  PyObject *res = NULL;
  static double rs[CLASSIFY_PIX_MAX], meas[CLASSIFY_PIX_MAX], srt[CLASSIFY_PIX_MAX];
  for(int i = 0; i < CL_RANGE; i++)
  { if ( (o[i] = PyObject_GetAttr(i < CL_TEST ? seg : p, cl_name[i])) == NULL )
      goto out;
  }
  int ov = 0;
  if ( !PyLong_CheckExact(o[CL_N]) || !PyList_CheckExact(o[CL_PINGS]) || !PyList_CheckExact(o[CL_MEASURED]) ||
       !PyUnicode_CheckExact(o[CL_TEST]) || PyUnicode_Compare(o[CL_TEST], cl_name[CL_RANGE]) != 0 ||
       !PyLong_CheckExact(o[CL_NMIN]) || !PyLong_CheckExact(o[CL_SLACK]) )
  { if ( PyErr_Occurred() )
      goto out;
    res = declined();
    goto out;
  }
  long n = PyLong_AsLongAndOverflow(o[CL_N], &ov);
  long nmin = ov ? 0 : PyLong_AsLongAndOverflow(o[CL_NMIN], &ov);
  long slack = ov ? 0 : PyLong_AsLongAndOverflow(o[CL_SLACK], &ov);
  double hstep, rcyl, beam, tollo, tolhi, sigmas, convtol;
  /* |x| > 2**40 without labs(), which overflows for LONG_MIN */
#define CL_BEYOND(x) ((x) > (1L << 40) || (x) < -(1L << 40))
  if ( ov || CL_BEYOND(nmin) || CL_BEYOND(slack) || CL_BEYOND(n) ||
       !exact_float(o[CL_STEP], &hstep) || !exact_float(o[CL_RCYL], &rcyl) ||
       !exact_float(o[CL_BEAM], &beam) || !exact_float(o[CL_TOLLO], &tollo) ||
       !exact_float(o[CL_TOLHI], &tolhi) || !exact_float(o[CL_SIGMAS], &sigmas) ||
       !exact_float(o[CL_CONVTOL], &convtol) )
  { res = declined();
    goto out;
  }
  PyObject *pings = o[CL_PINGS], *mflags = o[CL_MEASURED];
  Py_ssize_t np = PyList_GET_SIZE(pings);
  if ( n < 1 || np == 0 )
  { res = cl_reason(CL_TOO_FEW);
    goto out;
  }
  if ( n > np )
  { res = cl_reason(CL_TOO_MANY);
    goto out;
  }
  if ( np > CLASSIFY_PIX_MAX )
  { res = declined();
    goto out;
  }
  /* the pings' numbers: (t, bearing, range, psi) */
  double b0 = 0.0, psi0 = 0.0, b1 = 0.0, psi1 = 0.0;
  for(Py_ssize_t i = 0; i < np; i++)
  { PyObject *q = PyList_GET_ITEM(pings, i);
    if ( !PyTuple_CheckExact(q) || PyTuple_GET_SIZE(q) < 4 || !exact_float(PyTuple_GET_ITEM(q, 2), &rs[i]) ||
	 isnan(rs[i]) )
    { res = declined();
      goto out;
    }
    if ( i == 0 || i == np - 1 )
    { double b, ps;
      if ( !exact_float(PyTuple_GET_ITEM(q, 1), &b) || !exact_float(PyTuple_GET_ITEM(q, 3), &ps) )
      { res = declined();
	goto out;
      }
      if ( i == 0 )
      { b0 = b;
	psi0 = ps;
      }
      if ( i == np - 1 )
      { b1 = b;
	psi1 = ps;
      }
    }
  }
  /* central_range of the pings' ranges, nav_step, count_bounds */
  Py_ssize_t h = np / 2;
  double rc = np % 2 ? rs[h] : 0.5 * (rs[h - 1] + rs[h]);
  double step = hstep;
  if ( np >= 2 )
  { double w = (psi1 + b1) - (psi0 + b0);
    if ( !isfinite(w) )
    { res = declined();		/* math.fmod of an infinity raises */
      goto out;
    }
    double s = fabs(phx_wrap_finite(w)) / (double)(np - 1);
    double qs = 0.25 * hstep;
    step = qs > s ? qs : s;		/* max(step, 0.25 head_step) */
  }
  double D = rc + rcyl, width;
  if ( D <= rcyl )
    width = M_PI + beam;
  else
  { double x = rcyl / D;
    if ( !(x >= -1.0 && x <= 1.0) )
    { res = declined();		/* math.asin's domain */
      goto out;
    }
    width = 2.0 * asin(x) + beam;
  }
  if ( step == 0.0 )
  { res = declined();			/* ZeroDivisionError */
    goto out;
  }
  double n_exp = width / step;
  double flo = n_exp * (1.0 - tollo), fhi = n_exp * (1.0 + tolhi);
  if ( !(fabs(flo) < 4503599627370496.0) || !(fabs(fhi) < 4503599627370496.0) )
  { res = declined();			/* math.floor of an infinity raises; ints beyond 2**52 */
    goto out;
  }
  double lo_f = floor(flo);
  double n_lo = lo_f > (double)nmin ? lo_f : (double)nmin;	/* max(n_cyl_min, int(floor(..))) */
  double n_hi = ceil(fhi) + (double)slack;
  if ( n_lo > n_hi )
    n_hi = n_lo;
  if ( (double)n < n_lo )
  { res = cl_reason(CL_TOO_FEW);
    goto out;
  }
  if ( (double)n > n_hi )
  { res = cl_reason(CL_TOO_MANY);
    goto out;
  }
  h = n / 2;
  rc = n % 2 ? rs[h] : 0.5 * (rs[h - 1] + rs[h]);
  double prev, next;
  if ( o[CL_PREV] == Py_None || o[CL_NEXT] == Py_None )
  { res = cl_reason(CL_NO_NEIGHBOUR);
    goto out;
  }
  if ( !exact_float(o[CL_PREV], &prev) || !exact_float(o[CL_NEXT], &next) )
  { res = declined();
    goto out;
  }
  if ( !(rc + front < prev && rc + front < next) )
  { res = cl_reason(CL_BEHIND);
    goto out;
  }
  /* the measured ranges (zip: the shorter of the two lists) */
  Py_ssize_t nm = PyList_GET_SIZE(mflags), k = 0;
  if ( nm > np )
    nm = np;
  for(Py_ssize_t i = 0; i < nm; i++)
  { PyObject *m = PyList_GET_ITEM(mflags, i);
    if ( !PyBool_Check(m) )
    { res = declined();
      goto out;
    }
    if ( m == Py_True )
      meas[k++] = rs[i];
  }
  if ( k >= 4 )
  { double mn = meas[0];
    for(Py_ssize_t i = 1; i < k; i++)
    { if ( meas[i] < mn )
	mn = meas[i];
    }
    if ( mn == meas[0] || mn == meas[k - 1] )
    { memcpy(srt, meas, (size_t)k * sizeof(double));
      phx_sort_doubles(srt, k);	/* sorted(), common/_capi.h */
      double med = k % 2 ? srt[k / 2] : (srt[k / 2 - 1] + srt[k / 2]) / 2.0;
      if ( mn < med - sigmas * noise )
      { res = cl_reason(CL_NOT_CONVEX);
	goto out;
      }
    }
  }
  if ( k == 0 )
  { res = cl_reason(CL_NOT_CONVEX);	/* _edge_means None */
    goto out;
  }
  Py_ssize_t ke = k / 5 > 1 ? k / 5 : 1;
  double s0 = 0.0, s1 = 0.0;
  for(Py_ssize_t i = 0; i < ke; i++)
    s0 += meas[i];
  for(Py_ssize_t i = k - ke; i < k; i++)
    s1 += meas[i];
  double e0 = s0 / (double)ke, e1 = s1 / (double)ke;
  double margin = centre - convtol;
  if ( !(rc + margin < e0 && rc + margin < e1) )
    res = cl_reason(CL_NOT_CONVEX);
  else
    res = cl_reason(CL_CYLINDER);
out:
  for(int i = 0; i < CL_RANGE; i++)
    Py_XDECREF(o[i]);
  return res;
}

/* ------------------------------------------------------------------ */
/* relpos._cylinder_fix_python: a cylinder segment's fix               */

/* the attributes cylinder_fix reads: the segment's, then the parameters' */
enum
{ CF_PINGS, CF_MEASURED, CF_RAW, CF_RAW_FIRST, CF_R_MEAN, CF_NSEG,
  CF_FROM_EDGES = CF_NSEG, CF_XS, CF_YS, CF_RCYL, CF_METHOD, CF_PRIOR, CF_DR, CF_RMAX, CF_BEAM, CF_EXTENT,
  CF_OUTLIER, CF_ITERATIONS, CF_MAX_SHIFT, CF_NATTR
};

static const char *const CF_ATTR[CF_NATTR] =
{ "pings", "measured", "raw", "raw_first", "r_mean_m",
  "bearing_from_edges", "x_s_m", "y_s_m", "r_cyl_m", "fix_method", "fit_bearing_prior", "dr_m", "r_max_m",
  "beam_width_rad", "fix_extent_min_frac", "fit_outlier_m", "fit_iterations", "fit_max_shift_m"
};

static PyObject *cf_attr[CF_NATTR];	/* their interned names */

/* the outcomes (relpos.FIX_OUTCOMES) */
enum { CF_FIT, CF_EQ20, CF_UNFIT, CF_PARTIAL, CF_NOUT };
static const char *const CF_OUT[CF_NOUT] = { "fit", "eq20", "unfit", "partial" };
static PyObject *cf_out[CF_NOUT];

/* The largest magnitude of a ping's number the compiled fix takes: every
   sum of two of them is finite, so no angle wrapped (math.fmod) and no
   argument of math.cos or math.sin is infinite where the Python would
   raise; larger ones are declined. */
#define CF_BIG 1e15

/* n tuples of list l (an exact list) as their first 4 numbers into v[4 n]
   (exact floats, finite, |x| <= CF_BIG); 0 when one is not */
static int
cf_numbers(PyObject *l, Py_ssize_t n, double *v)
{ for(Py_ssize_t i = 0; i < n; i++)
  { PyObject *q = PyList_GET_ITEM(l, i);
    if ( !PyTuple_CheckExact(q) || PyTuple_GET_SIZE(q) != 4 )
      return 0;
    for(int j = 0; j < 4; j++)
    { double x;
      if ( !exact_float(PyTuple_GET_ITEM(q, j), &x) || !(fabs(x) <= CF_BIG) )
	return 0;
      v[4 * i + j] = x;
    }
  }
  return 1;
}

/* the fix's numbers, from the segment's and the parameters' numbers */
typedef struct
{ const double *pings, *raw;		/* (t, b, r, psi) each: pings np, raw nraw */
  const unsigned char *measured;	/* np flags */
  Py_ssize_t np, nraw, raw_first;
  double r_mean;
  int from_edges, method_fit, prior;
  double xs, ys, r_cyl, dr, r_max, beam, extent, outlier, max_shift;
  long iterations;
  double vx, vy, sigma_r;
} CylFix;

/* relpos.segment_centre (np >= 1): T, R, psi_s, psi */
static void
cf_centre(const CylFix *c, double out[4])
{ const double *pg = c->pings;
  Py_ssize_t n = c->np, h = n / 2;
  double T, b, R, psi;
  if ( n % 2 )
  { T = pg[4 * h];
    b = pg[4 * h + 1];
    R = pg[4 * h + 2];
    psi = pg[4 * h + 3];
  } else
  { const double *q0 = pg + 4 * (h - 1), *q1 = pg + 4 * h;
    T = 0.5 * (q0[0] + q1[0]);
    R = 0.5 * (q0[2] + q1[2]);
    psi = phx_wrap_finite(q0[3] + 0.5 * phx_wrap_finite(q1[3] - q0[3]));
    b = phx_wrap_finite(q0[1] + 0.5 * phx_wrap_finite(q1[1] - q0[1]));
  }
  if ( c->from_edges )
  { const double *qf = pg, *ql = pg + 4 * (n - 1);
    double af = qf[3] + qf[1];
    double al = ql[3] + ql[1];
    double mid = af + 0.5 * phx_wrap_finite(al - af);
    b = phx_wrap_finite(mid - psi);
  }
  out[0] = T;
  out[1] = R;
  out[2] = b;
  out[3] = psi;
}

/* relpos.edge_bearing(seg, dr, r_max, r_cyl): 1 with e[4] (a, var, width,
   slack), 0 for its None, -1 out of memory */
static int
cf_edge_bearing(const CylFix *c, double e[4])
{ Py_ssize_t n = c->nraw;
  if ( n == 0 )
    return 0;
  Py_ssize_t k = c->raw_first + c->np / 2;
  if ( k >= n )
    return 0;
  double beyond = c->r_cyl + c->dr;
  signed char kbuf[256];
  signed char *kinds = n <= (Py_ssize_t)sizeof kbuf ? kbuf : PyMem_Malloc((size_t)n);
  if ( kinds == NULL )
  { PyErr_NoMemory();
    return -1;
  }
  for(Py_ssize_t i = 0; i < n; i++)
    kinds[i] = (signed char)edge_kind(c->raw[4 * i + 2], c->r_mean, c->dr, c->r_max, beyond);
  Py_ssize_t on1, off1, on2, off2;
  int found = edge_walk(kinds, n, k, -1, &on1, &off1) && edge_walk(kinds, n, k, 1, &on2, &off2);
  if ( kinds != kbuf )
    PyMem_Free(kinds);
  if ( !found )
    return 0;
  const double *r = c->raw;
  double a_on1 = r[4 * on1 + 3] + r[4 * on1 + 1], a_off1 = r[4 * off1 + 3] + r[4 * off1 + 1];
  double a_on2 = r[4 * on2 + 3] + r[4 * on2 + 1], a_off2 = r[4 * off2 + 3] + r[4 * off2 + 1];
  double d1 = phx_wrap_finite(a_off1 - a_on1);
  double d2 = phx_wrap_finite(a_off2 - a_on2);
  double e1 = a_on1 + 0.5 * d1;
  double e2 = a_on2 + 0.5 * d2;
  double de = phx_wrap_finite(e2 - e1);
  e[0] = phx_wrap_finite(e1 + 0.5 * de);
  e[1] = (d1 * d1 + d2 * d2) / 48.0;
  e[2] = fabs(de);
  e[3] = 0.5 * (fabs(d1) + fabs(d2));
  return 1;
}

/* relpos._cylinder_fix_python on the numbers: 0 with the outcome *outc
   (CF_*), o[4] (T, X, Y, psi), *wb, and for a fit f[4] (X, Y, ssr, gdop)
   and *used (*has_f); or DECLINE, or -1 with an error */
static int
cf_run(const CylFix *c, int *outc, double o[4], int *wb, int *has_f, double f[4], Py_ssize_t *used)
{ double ctr[4];
  cf_centre(c, ctr);
  double T = ctr[0], R = ctr[1], psi_s = ctr[2], psi = ctr[3];
  /* relpos.vehicle_position: eqs 19 and 20 */
  double cs = cos(psi), sn = sin(psi);
  double rs_x = cs * c->xs - sn * c->ys;
  double rs_y = sn * c->xs + cs * c->ys;
  double d = R + c->r_cyl;
  double a = psi + psi_s;
  double X = -(rs_x + d * cos(a)), Y = -(rs_y + d * sin(a));
  o[0] = T;
  o[1] = X;
  o[2] = Y;
  o[3] = psi;
  *wb = 0;
  *has_f = 0;
  *outc = CF_EQ20;
  if ( !c->method_fit )
    return 0;
  int bearing = 0;
  double a_b = 0.0, var_b = 0.0;
  if ( c->prior )
  { double eb[4];
    *wb = 1;
    int rc = cf_edge_bearing(c, eb);
    if ( rc < 0 )
      return -1;
    *outc = CF_PARTIAL;
    if ( rc == 0 )
      return 0;
    /* tactical.cylinder.apparent_width(R + r_cyl, r_cyl, beam) */
    double D = R + c->r_cyl, w_exp;
    if ( D <= c->r_cyl )
      w_exp = M_PI + c->beam;
    else
    { double q = c->r_cyl / D;
      if ( !(fabs(q) <= 1.0) )
	return DECLINE;			/* math.asin: ValueError (a NaN cannot come) */
      w_exp = 2.0 * asin(q) + c->beam;
    }
    if ( eb[2] + eb[3] < c->extent * w_exp )
      return 0;
    *outc = CF_EQ20;
    double x = fabs(eb[2] - w_exp) - eb[3];
    x = x > 0.0 ? x : 0.0;		/* max(0.0, x) */
    bearing = 1;
    a_b = eb[0];
    var_b = eb[1] + 0.25 * x * x;
  }
  /* relpos.fit_position */
  Py_ssize_t n = c->np, npix = 0;
  Pixel *pix = PyMem_Malloc((size_t)(n > 0 ? n : 1) * sizeof *pix);
  Py_ssize_t *use = PyMem_Malloc((size_t)(n > 0 ? n : 1) * sizeof *use);
  Known *know = PyMem_Malloc((size_t)(n > 0 ? 2 * n : 1) * sizeof *know);
  int rc;
  if ( pix == NULL || use == NULL || know == NULL )
  { PyErr_NoMemory();
    rc = -1;
    goto out;
  }
  for(Py_ssize_t i = 0; i < n; i++)
  { if ( c->measured[i] )
    { const double *q = c->pings + 4 * i;
      double v[4];
      pixel_of(q[0], q[1], q[2], q[3], T, c->vx, c->vy, c->xs, c->ys, v);
      pix[npix].ox = v[0];
      pix[npix].oy = v[1];
      pix[npix].a = v[2];
      pix[npix].r = v[3];
      npix++;
    }
  }
  Py_ssize_t n_min = bearing ? 2 : 3;
  rc = 0;				/* CF_EQ20 */
  if ( npix < n_min )
    goto out;
  Fit fit;
  fit.pix = pix;
  fit.hb = 0.5 * c->beam;
  fit.r_cyl = c->r_cyl;
  fit.bearing = bearing;
  fit.a_b = fit.w_b = fit.hox = fit.hoy = 0.0;
  if ( bearing )
  { double cT = cos(psi), sT = sin(psi);
    fit.hox = cT * c->xs - sT * c->ys;
    fit.hoy = sT * c->xs + cT * c->ys;
    fit.a_b = a_b;
    fit.w_b = c->sigma_r * c->sigma_r / (1e-12 > var_b ? 1e-12 : var_b);	/* max(var_b, 1e-12) */
  }
  int frc = fit_run(&fit, npix, X, Y, n_min, c->outlier, c->iterations, use, know, know + npix, f, used);
  if ( frc == DECLINE )
  { rc = DECLINE;
    goto out;
  }
  if ( frc == 1 )
    goto out;				/* CF_EQ20: the eq 20 fix stands */
  *has_f = 1;
  o[1] = f[0];
  o[2] = f[1];
  *outc = phx_hypot(f[0] - X, f[1] - Y) > c->max_shift ? CF_UNFIT : CF_FIT;
out:
  PyMem_Free(pix);
  PyMem_Free(use);
  PyMem_Free(know);
  return rc;
}

/* an attribute that is an exact finite float */
static int
cf_float(PyObject *o, double *out)
{ return exact_float(o, out) && isfinite(*out);
}

/* cylinder_fix(seg, p, vel, sigma_r) -> (outcome, T, X, Y, psi, fit, with_bearing)
   or NotImplemented: relpos._cylinder_fix_python, the whole of it
   (segment_centre, vehicle_position, edge_bearing, apparent_width,
   fit_position's pixels and fit) on numbers copied out of the segment and
   the parameters first. Declined unless the attributes read are of the
   types the level gives them (lists of 4-tuples of exact floats, finite
   and not beyond CF_BIG; bools, an exact int, exact finite floats, a str),
   the segment has a ping, and the measured flags are bools, at least as
   many as the pings; or where a piece would decline (the fit, math.asin's
   domain). */
static PyObject *
py_cylinder_fix(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{ (void)self;
  if ( nargs != 4 )
  { PyErr_SetString(PyExc_TypeError, "cylinder_fix: 4 arguments (seg, p, vel, sigma_r)");
    return NULL;
  }
  if ( intern_names(cf_attr, CF_ATTR, CF_NATTR) < 0 || intern_names(cf_out, CF_OUT, CF_NOUT) < 0 )
    return NULL;
  PyObject *o[CF_NATTR] = {NULL}, *res = NULL, *vel = args[2];
  double *num = NULL;
  unsigned char *meas = NULL;
  CylFix c;
  if ( !PyTuple_CheckExact(vel) || PyTuple_GET_SIZE(vel) != 2 || !cf_float(PyTuple_GET_ITEM(vel, 0), &c.vx) ||
       !cf_float(PyTuple_GET_ITEM(vel, 1), &c.vy) || !cf_float(args[3], &c.sigma_r) )
    return declined();
  /* every attribute first (a getattr may run Python code: nothing is
     taken from them before all are read and held) */
  for(int i = 0; i < CF_NATTR; i++)
  { if ( (o[i] = PyObject_GetAttr(args[i < CF_NSEG ? 0 : 1], cf_attr[i])) == NULL )
    { PyErr_Clear();			/* the Python raises its own error, where it reads it */
      res = declined();
      goto out;
    }
  }
  PyObject *pings = o[CF_PINGS], *mflags = o[CF_MEASURED], *raw = o[CF_RAW];
  long raw_first;
  if ( !PyList_CheckExact(pings) || !PyList_CheckExact(mflags) || !PyList_CheckExact(raw) ||
       !exact_int(o[CF_RAW_FIRST], 0, 1L << 40, &raw_first) || !cf_float(o[CF_R_MEAN], &c.r_mean) ||
       !PyBool_Check(o[CF_FROM_EDGES]) || !PyBool_Check(o[CF_PRIOR]) || !PyUnicode_CheckExact(o[CF_METHOD]) ||
       !cf_float(o[CF_XS], &c.xs) || !cf_float(o[CF_YS], &c.ys) || !cf_float(o[CF_RCYL], &c.r_cyl) ||
       !cf_float(o[CF_DR], &c.dr) || !cf_float(o[CF_RMAX], &c.r_max) || !cf_float(o[CF_BEAM], &c.beam) ||
       !cf_float(o[CF_EXTENT], &c.extent) || !cf_float(o[CF_OUTLIER], &c.outlier) ||
       !exact_int(o[CF_ITERATIONS], LONG_MIN, LONG_MAX, &c.iterations) || !cf_float(o[CF_MAX_SHIFT], &c.max_shift) )
  { res = declined();
    goto out;
  }
  c.np = PyList_GET_SIZE(pings);
  c.nraw = PyList_GET_SIZE(raw);
  c.raw_first = (Py_ssize_t)raw_first;
  if ( c.np == 0 || c.np > 100000 || c.nraw > 100000 || PyList_GET_SIZE(mflags) < c.np )
  { res = declined();			/* segment_centre: ValueError; or unusually long */
    goto out;
  }
  c.from_edges = o[CF_FROM_EDGES] == Py_True;
  c.prior = o[CF_PRIOR] == Py_True;
  int cmp = PyUnicode_CompareWithASCIIString(o[CF_METHOD], "fit");
  c.method_fit = cmp == 0;
  /* the numbers, copied out (nothing below runs Python code until the
     result is built) */
  num = PyMem_Malloc((size_t)(4 * (c.np + c.nraw) + 1) * sizeof *num);
  meas = PyMem_Malloc((size_t)c.np);
  if ( num == NULL || meas == NULL )
  { PyErr_NoMemory();
    goto out;
  }
  if ( !cf_numbers(pings, c.np, num) || !cf_numbers(raw, c.nraw, num + 4 * c.np) )
  { res = declined();
    goto out;
  }
  for(Py_ssize_t i = 0; i < c.np; i++)
  { PyObject *m = PyList_GET_ITEM(mflags, i);
    if ( !PyBool_Check(m) )
    { res = declined();
      goto out;
    }
    meas[i] = m == Py_True;
  }
  c.pings = num;
  c.raw = num + 4 * c.np;
  c.measured = meas;
  double v[4], f[4];
  int outc, wb, has_f;
  Py_ssize_t used = 0;
  int rc = cf_run(&c, &outc, v, &wb, &has_f, f, &used);
  if ( rc == DECLINE )
    res = declined();
  else if ( rc == 0 )
  { PyObject *fo = has_f ? Py_BuildValue("(ddndd)", f[0], f[1], used, f[2], f[3]) : Py_NewRef(Py_None);
    if ( fo != NULL )
      res = Py_BuildValue("(OddddNO)", cf_out[outc], v[0], v[1], v[2], v[3], fo, wb ? Py_True : Py_False);
  }
out:
  PyMem_Free(num);
  PyMem_Free(meas);
  for(int i = 0; i < CF_NATTR; i++)
    Py_XDECREF(o[i]);
  return res;
}


static PyMethodDef methods[] =
{ { "classify", (PyCFunction)(void(*)(void))py_classify, METH_FASTCALL,
    "classify(seg, n_cyl_min, n_max, front, centre, p, noise) -> reason or NotImplemented: "
    "tactical.cylinder.classify's \"range\" test (the Python reference: _classify_python)." },
  { "model_range", (PyCFunction)(void(*)(void))py_model_range, METH_FASTCALL,
    "model_range(hx, hy, a, half_beam, r_cyl) -> float, None or NotImplemented: relpos.model_range." },
  { "fit", (PyCFunction)(void(*)(void))py_fit, METH_FASTCALL,
    "fit(pix, X0, Y0, half_beam, r_cyl, n_min, outlier, iterations, bearing) -> (X, Y, used, ssr, gdop), "
    "None or NotImplemented: relpos._fit_core_python." },
  { "cylinder_fix", (PyCFunction)(void(*)(void))py_cylinder_fix, METH_FASTCALL,
    "cylinder_fix(seg, p, vel, sigma_r) -> (outcome, T, X, Y, psi, fit, with_bearing) or NotImplemented: "
    "relpos._cylinder_fix_python." },
  { "fit_cost", (PyCFunction)(void(*)(void))py_fit_cost, METH_FASTCALL,
    "fit_cost(pix, X, Y, half_beam, r_cyl, bearing) -> (the line search's cost, the full terms' cost) or "
    "NotImplemented, for the tests." },
  { "edge_walk", (PyCFunction)(void(*)(void))py_edge_walk, METH_FASTCALL,
    "edge_walk(raw, k, step, r_seg, dr, r_max, beyond) -> (on, pending), None or NotImplemented: "
    "relpos._edge_python." },
  { "polyline", (PyCFunction)(void(*)(void))py_polyline, METH_FASTCALL,
    "polyline(pieces, length, n) -> (xs, ys) or NotImplemented: guidance.Path._polyline_python." },
  { "cruise_speed", (PyCFunction)(void(*)(void))py_cruise_speed, METH_FASTCALL,
    "cruise_speed(pieces, length, psi_travel, face, limits) -> float or NotImplemented: "
    "guidance._cruise_speed_python." },
  { "worst_points", (PyCFunction)(void(*)(void))py_worst_points, METH_FASTCALL,
    "worst_points(sample_c, packed, sample_python, t0, duration, dt, unc_m, need, floor, limits) -> float "
    "or NotImplemented: guidance._worst_points_python." },
  { "hypot", (PyCFunction)(void(*)(void))py_hypot2, METH_FASTCALL,
    "hypot(x, y) -> float: math.hypot as common/_pymath.h computes it." },
  { "rest_numbers", (PyCFunction)(void(*)(void))py_rest_numbers, METH_FASTCALL,
    "rest_numbers(length, v_max, a_max) -> (L, a, v, t_acc, t_cruise, duration) or NotImplemented: "
    "guidance.RestToRest's numbers." },
  { "turn_numbers", (PyCFunction)(void(*)(void))py_turn_numbers, METH_FASTCALL,
    "turn_numbers(psi_from, psi_to, v_max, a_max, long_way) -> (d, L, a, v, t_acc, t_cruise, duration) or "
    "NotImplemented: guidance._turn's angle and profile." },
  { "range_var", (PyCFunction)(void(*)(void))py_range_var, METH_FASTCALL,
    "range_var(resid, default) -> float, default or NotImplemented: TacticalNavigator._range_var_python." },
  { "pixels", (PyCFunction)(void(*)(void))py_pixels, METH_FASTCALL,
    "pixels(pings, measured, T, vel, x_s, y_s) -> list or NotImplemented: relpos._pixels_python." },
  { "round_dec", (PyCFunction)(void(*)(void))py_round_dec, METH_FASTCALL,
    "round_dec(x, nd) -> round(x, nd): the same answer, a float's by common/_pymath.h's phx_round_dec." },
  { "hypot_bounds", (PyCFunction)(void(*)(void))py_hypot_bounds, METH_FASTCALL,
    "hypot_bounds(x, y) -> (low, high): the bounds of math.hypot the planner's loops prune with "
    "(common/_pymath.h's phx_hypot_low, _fit.c's hypot_high)." },
  { "atan2", (PyCFunction)(void(*)(void))py_atan2, METH_FASTCALL,
    "atan2(y, x) -> float: math.atan2 as common/_pymath.h computes it." },
  { NULL, NULL, 0, NULL }
};

static struct PyModuleDef module =
{ PyModuleDef_HEAD_INIT, "tactical._fit",
  "The tactical level's slow-tick numerics (the cylinder fit, the planner's loops), compiled.",
  -1, methods, NULL, NULL, NULL, NULL
};

PyMODINIT_FUNC
PyInit__fit(void)
{ /* _tact.sample and its core, when _tact is built (else worst_points calls
     whatever sample it is handed) */
  PyObject *tact = PyImport_ImportModule("tactical._tact");
  if ( tact != NULL )
  { tact_sample = PyObject_GetAttrString(tact, "sample");
    Py_DECREF(tact);
    tact_api = tact_sample != NULL ? PyCapsule_Import(PHX_SAMPLE_API_NAME, 0) : NULL;
  }
  if ( tact_api == NULL )
  { Py_CLEAR(tact_sample);
    PyErr_Clear();
  }
  PyObject *bi = PyImport_ImportModule("builtins");
  if ( bi == NULL )
    return NULL;
  builtin_round = PyObject_GetAttrString(bi, "round");
  Py_DECREF(bi);
  if ( builtin_round == NULL )
    return NULL;
  PyObject *m = PyModule_Create(&module);
  if ( m == NULL )
    return NULL;
  if ( PyModule_AddIntConstant(m, "PIECE", PIECE) < 0 || PyModule_AddIntConstant(m, "CRUISE_LIMITS", C_NLIM) < 0 ||
       PyModule_AddIntConstant(m, "WORST_LIMITS", W_NLIM) < 0 ||
       PyModule_AddIntConstant(m, "SAMPLE_CORE", tact_api != NULL) < 0 )
  { Py_DECREF(m);
    return NULL;
  }
  return m;
}
