/*  sim/_world.c: the world's per-tick numerics, compiled.

    Two functions, each the compiled twin of a Python reference that stays
    (PHOENIX_SIM_COMPILED=0 selects the references; tests/test_sim_tick_compiled.py
    compares the two bit for bit):

      tick(cfg, y, voltages, cX, cY, tick, ping_j, touching, in_contact)
          one tick of sim.world.World.step for a world without a hull
          outline: the voltages checked and clipped, the RK4 sub-steps
          (sim/_rk4.h), the surface and bottom stops, the free-box test and
          the two bumpers (walls, cylinder: World._wall_contact and
          World._cylinder_contact) for the centre of mass and the sonar
          head, and the poses of the pings due in the tick;
      beam_range(px, py, theta, offsets, bounds, r_cyl, max_range_m)
          sim.sonar.beam_range: the beam's rays cast against the cylinder
          and the walls, the nearest return.

    Same bits: every expression is the Python one with the same
    parenthesisation and order; cos, sin and sqrt are the C library's (what
    math.cos/sin/sqrt call); max(a, b) and min(a, b) are written as Python
    evaluates them (the first argument unless the second is strictly
    greater / smaller); math.hypot, which CPython computes its own way, is
    called through Python itself (only in the cylinder bumper's test); the
    build passes -ffp-contract=off (no fused multiply-add).

    What stays in Python (sim/world.py): the voltages' error messages (the C
    code declines anything but five finite floats, and the Python check then
    converts or refuses them), the contacts' records (the C code reports each
    onset's sub-step, body-obstacle pairs and figures), each ping's head,
    noise and gyro, and everything of a world with a hull outline.
*/

#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <string.h>

#include "_rk4.h"

/* The layout of `cfg` (sim.world._tick_config packs it; the wrapper checks
   CONFIG_DOUBLES): doubles, in this order. */
enum
{ C_K = 0,			/* 18 plant constants (sim.dynamics.plant_constants) */
  C_H = C_K + RK4_N_CONST,	/* sub-step length h, s */
  C_NSUB,			/* sub-steps per tick */
  C_DT,				/* tick dt, s */
  C_BOTTOM,			/* tank depth, m */
  C_FREE,			/* 4: CoM box with no contact possible (X0, X1, Y0, Y1), m */
  C_NEAR2 = C_FREE + 4,		/* CoM closer than sqrt(this) to the centre: cylinder test, m^2 */
  C_BOX,			/* 4: allowed box of CoM and head (walls - clearance), m */
  C_XS = C_BOX + 4,		/* sonar head offset, body frame, m */
  C_YS,
  C_RCYL,			/* cylinder radius, m */
  C_TEPS,			/* time tolerance, s (sim.world._T_EPS) */
  C_PING_PERIOD,		/* s */
  C_IDEAL,			/* bit i set: shaft i follows its voltage at once (lag off) */
  C_VMAX,			/* voltage limit, V */
  CONFIG_DOUBLES
};

/* Body-obstacle pairs as bit indices: body * 5 + obstacle, the obstacles in
   sorted order, so that increasing indices are sorted (body, obstacle)
   pairs, the order World._contact records onsets in. */
enum { B_COM = 0, B_HEAD = 1 };
enum { O_CYLINDER = 0, O_EAST = 1, O_NORTH = 2, O_SOUTH = 3, O_WEST = 4, N_OBST = 5 };
#define N_PAIRS 10

static PyObject *py_hypot;	/* math.hypot */

/* max(a, b) and min(a, b) as Python evaluates them. */
static inline double py_max(double a, double b) { return b > a ? b : a; }
static inline double py_min(double a, double b) { return b < a ? b : a; }

/* math.hypot(x, y) through Python: 0 and *out, or -1 with an exception. */
static int
hypot_py(double x, double y, double *out)
{ PyObject *args[2];
  args[0] = PyFloat_FromDouble(x);
  args[1] = PyFloat_FromDouble(y);
  PyObject *res = NULL;
  if ( args[0] && args[1] )
    res = PyObject_Vectorcall(py_hypot, args, 2, NULL);
  Py_XDECREF(args[0]);
  Py_XDECREF(args[1]);
  if ( !res )
    return -1;
  *out = PyFloat_AsDouble(res);
  Py_DECREF(res);
  return 0;
}

/* Hits of one sub-step: the first speed of each pair (pairs.setdefault). */
typedef struct
{ unsigned mask;
  double speed[N_PAIRS];
} hits;

static inline void
add_hit(hits *hs, int body, int obstacle, double speed)
{ int i = body * N_OBST + obstacle;
  if ( !(hs->mask & (1u << i)) )
  { hs->mask |= 1u << i;
    hs->speed[i] = speed;
  }
}

/* World._wall_contact on y (in place). */
static void
wall_contact(const double *cfg, double y[RK4_N_STATE], hits *hs)
{ double u = y[0], v = y[1], r = y[2], X = y[3], Y = y[4], psi = y[5];
  double c = cos(psi), s = sin(psi);
  double xs = cfg[C_XS], ys = cfg[C_YS];
  double hx = c * xs - s * ys;			/* head offset, nav frame */
  double hy = s * xs + c * ys;
  double bx0 = cfg[C_BOX], bx1 = cfg[C_BOX + 1], by0 = cfg[C_BOX + 2], by1 = cfg[C_BOX + 3];
  double lo_x = hx < 0.0 ? bx0 - hx : bx0;	/* X >= bx0 and X + hx >= bx0 */
  double hi_x = hx > 0.0 ? bx1 - hx : bx1;
  double lo_y = hy < 0.0 ? by0 - hy : by0;
  double hi_y = hy > 0.0 ? by1 - hy : by1;

  if ( lo_x <= X && X <= hi_x && lo_y <= Y && Y <= hi_y )
    return;
  double Xd = c * u - s * v;			/* CoM velocity, nav frame */
  double Yd = s * u + c * v;
  /* head velocity from yaw: d(hx)/dt = -r hy, d(hy)/dt = r hx */
  if ( X < lo_x )
  { int head = hx < 0.0;
    add_hit(hs, head ? B_HEAD : B_COM, O_WEST, py_max(0.0, -(head ? Xd - r * hy : Xd)));
    X = lo_x;
    Xd = py_max(Xd, 0.0);
    if ( hx < 0.0 && -r * hy < 0.0 )
      r = 0.0;
  } else if ( X > hi_x )
  { int head = hx > 0.0;
    add_hit(hs, head ? B_HEAD : B_COM, O_EAST, py_max(0.0, head ? Xd - r * hy : Xd));
    X = hi_x;
    Xd = py_min(Xd, 0.0);
    if ( hx > 0.0 && -r * hy > 0.0 )
      r = 0.0;
  }
  if ( Y < lo_y )
  { int head = hy < 0.0;
    add_hit(hs, head ? B_HEAD : B_COM, O_SOUTH, py_max(0.0, -(head ? Yd + r * hx : Yd)));
    Y = lo_y;
    Yd = py_max(Yd, 0.0);
    if ( hy < 0.0 && r * hx < 0.0 )
      r = 0.0;
  } else if ( Y > hi_y )
  { int head = hy > 0.0;
    add_hit(hs, head ? B_HEAD : B_COM, O_NORTH, py_max(0.0, head ? Yd + r * hx : Yd));
    Y = hi_y;
    Yd = py_min(Yd, 0.0);
    if ( hy > 0.0 && r * hx > 0.0 )
      r = 0.0;
  }
  y[0] = c * Xd + s * Yd;			/* back to body rates, h(psi)^T */
  y[1] = -s * Xd + c * Yd;
  y[2] = r;
  y[3] = X;
  y[4] = Y;
}

/* World._cylinder_contact on y (in place); -1 if math.hypot raised. */
static int
cylinder_contact(const double *cfg, double y[RK4_N_STATE], hits *hs)
{ double u = y[0], v = y[1], r = y[2], X = y[3], Y = y[4], psi = y[5];
  double rc = cfg[C_RCYL];
  double c = cos(psi), s = sin(psi);
  double xs = cfg[C_XS], ys = cfg[C_YS];
  double hx = c * xs - s * ys;
  double hy = s * xs + c * ys;
  int any = 0;

  for(int body = B_COM; body <= B_HEAD; body++)
  { double ox = body == B_HEAD ? hx : 0.0, oy = body == B_HEAD ? hy : 0.0;
    double px = X + ox, py = Y + oy;
    double d, nx, ny;

    if ( hypot_py(px, py, &d) < 0 )
      return -1;
    if ( d >= rc )
      continue;
    if ( d > 0.0 )
    { nx = px / d;				/* outward normal at the point */
      ny = py / d;
    } else
    { nx = 1.0;
      ny = 0.0;
    }
    double Xd = c * u - s * v;
    double Yd = s * u + c * v;
    double pvx = Xd - r * oy;			/* the point's velocity, nav frame */
    double pvy = Yd + r * ox;
    add_hit(hs, body, O_CYLINDER, py_max(0.0, -(pvx * nx + pvy * ny)));
    any = 1;
    X += (rc - d) * nx;				/* onto the circle, heading kept */
    Y += (rc - d) * ny;
    double vn = Xd * nx + Yd * ny;
    if ( vn < 0.0 )				/* CoM moving towards the centre: stopped */
    { Xd -= vn * nx;
      Yd -= vn * ny;
    }
    if ( body == B_HEAD && (-r * oy * nx + r * ox * ny) < 0.0 )	/* yaw swings the head in */
      r = 0.0;
    u = c * Xd + s * Yd;
    v = -s * Xd + c * Yd;
  }
  if ( any )
  { y[0] = u; y[1] = v; y[2] = r; y[3] = X; y[4] = Y;
  }
  return 0;
}

/* A tuple of n doubles; NULL with an exception. */
static PyObject *
float_tuple(const double *x, int n)
{ PyObject *t = PyTuple_New(n);
  if ( !t )
    return NULL;
  for(int i = 0; i < n; i++)
  { PyObject *f = PyFloat_FromDouble(x[i]);
    if ( !f )
    { Py_DECREF(t);
      return NULL;
    }
    PyTuple_SET_ITEM(t, i, f);
  }
  return t;
}

/* The contact onset of one sub-step, for World._record_onsets:
   (sub_k, du, dv, X, Y, ((pair, speed), ...)) with the new pairs sorted. */
static PyObject *
onset_record(long long sub_k, const double y1[RK4_N_STATE], const double yc[RK4_N_STATE],
	     const hits *hs, unsigned fresh)
{ Py_ssize_t n = 0;
  for(int i = 0; i < N_PAIRS; i++)
    n += (fresh >> i) & 1u;
  PyObject *pairs = PyTuple_New(n);
  if ( !pairs )
    return NULL;
  Py_ssize_t j = 0;
  for(int i = 0; i < N_PAIRS; i++)
  { if ( fresh & (1u << i) )
    { PyObject *p = Py_BuildValue("(id)", i, hs->speed[i]);
      if ( !p )
      { Py_DECREF(pairs);
	return NULL;
      }
      PyTuple_SET_ITEM(pairs, j++, p);
    }
  }
  return Py_BuildValue("(LddddN)", sub_k, yc[0] - y1[0], yc[1] - y1[1], yc[3], yc[4], pairs);
}

static PyObject *
tick(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{ (void)self;
  if ( nargs != 9 )
  { PyErr_Format(PyExc_TypeError, "tick(cfg, y, voltages, cX, cY, tick, ping_j, touching, in_contact) "
		 "takes 9 arguments, got %zd", nargs);
    return NULL;
  }
  PyObject *cfg_obj = args[0], *y_obj = args[1], *v_obj = args[2];
  if ( !PyBytes_Check(cfg_obj) || PyBytes_GET_SIZE(cfg_obj) != (Py_ssize_t)(CONFIG_DOUBLES * sizeof(double)) )
  { PyErr_Format(PyExc_TypeError, "cfg must be bytes of %d doubles (sim.world._tick_config)", CONFIG_DOUBLES);
    return NULL;
  }
  const double *cfg = (const double *)PyBytes_AS_STRING(cfg_obj);
  if ( !PyTuple_Check(y_obj) || PyTuple_GET_SIZE(y_obj) != RK4_N_STATE )
  { PyErr_SetString(PyExc_TypeError, "y must be a tuple of 13 floats");
    return NULL;
  }
  double y[RK4_N_STATE];
  for(int i = 0; i < RK4_N_STATE; i++)
  { PyObject *it = PyTuple_GET_ITEM(y_obj, i);
    if ( !PyFloat_CheckExact(it) )
    { PyErr_Format(PyExc_TypeError, "y[%d] is not a float", i);
      return NULL;
    }
    y[i] = PyFloat_AS_DOUBLE(it);
  }

  /* the voltages: five finite floats in a tuple or a list, or None comes back
     (declined: the Python check converts or refuses them, with its messages) */
  PyObject **vs = NULL;
  if ( PyTuple_CheckExact(v_obj) && PyTuple_GET_SIZE(v_obj) == 5 )
    vs = &PyTuple_GET_ITEM(v_obj, 0);
  else if ( PyList_CheckExact(v_obj) && PyList_GET_SIZE(v_obj) == 5 )
    vs = &PyList_GET_ITEM(v_obj, 0);
  if ( !vs )
    Py_RETURN_NONE;
  double vmax = cfg[C_VMAX], clipped[5];
  for(int i = 0; i < 5; i++)
  { if ( !PyFloat_CheckExact(vs[i]) )
      Py_RETURN_NONE;
    double x = PyFloat_AS_DOUBLE(vs[i]);
    if ( !isfinite(x) )
      Py_RETURN_NONE;
    clipped[i] = x > vmax ? vmax : (x < -vmax ? -vmax : x);
  }
  /* each conversion checked at once: no later call runs with an error set */
  double cX, cY;
  if ( (cX = PyFloat_AsDouble(args[3])) == -1.0 && PyErr_Occurred() )
    return NULL;
  if ( (cY = PyFloat_AsDouble(args[4])) == -1.0 && PyErr_Occurred() )
    return NULL;
  long long tk = PyLong_AsLongLong(args[5]);
  if ( tk == -1 && PyErr_Occurred() )
    return NULL;
  long long ping_j = PyLong_AsLongLong(args[6]);
  if ( ping_j == -1 && PyErr_Occurred() )
    return NULL;
  long touching = PyLong_AsLong(args[7]);
  if ( touching == -1 && PyErr_Occurred() )
    return NULL;
  int in_contact = PyObject_IsTrue(args[8]);
  if ( in_contact < 0 )
    return NULL;

  int ideal = (int)cfg[C_IDEAL];		/* lag off: Omega = V at once */
  for(int i = 0; i < 5; i++)
    if ( ideal & (1 << i) )
      y[8 + i] = clipped[i];
  double cmd[RK4_N_CMD] =
  { clipped[0] * fabs(clipped[0]), clipped[1] * fabs(clipped[1]), clipped[2] * fabs(clipped[2]),
    clipped[3] * fabs(clipped[3]), clipped[4] * fabs(clipped[4]), cX, cY };
  rk4_plant p;
  rk4_bind(&p, cfg + C_K, cmd);

  double h = cfg[C_H], dt = cfg[C_DT], eps = cfg[C_TEPS], bottom = cfg[C_BOTTOM];
  double period = cfg[C_PING_PERIOD];
  int n_sub = (int)cfg[C_NSUB];
  double t0 = (double)tk * dt;
  double t_end = t0 + dt - eps;
  double t_ping = (double)ping_j * period;
  double fx0 = cfg[C_FREE], fx1 = cfg[C_FREE + 1], fy0 = cfg[C_FREE + 2], fy1 = cfg[C_FREE + 3];
  double near2 = cfg[C_NEAR2];
  long onset_count = 0;
  PyObject *pings = PyList_New(0), *onsets = NULL;
  if ( !pings )
    return NULL;

  for(int i = 0; i < n_sub; i++)
  { double ti = t0 + (double)i * h;
    double y1[RK4_N_STATE];
    rk4_step(&p, y, h, y1);
    double d = y1[7];
    if ( d < 0.0 || d > bottom )		/* surface and bottom: the vehicle stops there */
    { y1[7] = d < 0.0 ? 0.0 : bottom;
      y1[6] = d < 0.0 ? py_max(y1[6], 0.0) : py_min(y1[6], 0.0);
    }
    double X = y1[3], Y = y1[4];
    if ( X < fx0 || X > fx1 || Y < fy0 || Y > fy1 || X * X + Y * Y < near2 )
    { /* World._contact: walls, then the cylinder */
      if ( isinf(y1[5]) )		/* math.cos raises there: False, the Python tick does it */
      { Py_DECREF(pings);
	Py_XDECREF(onsets);
	Py_RETURN_FALSE;
      }
      double yc[RK4_N_STATE];
      hits hs = { 0, { 0 } };
      memcpy(yc, y1, sizeof yc);
      wall_contact(cfg, yc, &hs);
      if ( cylinder_contact(cfg, yc, &hs) < 0 )
	goto error;
      unsigned fresh = hs.mask & ~(unsigned)touching;
      if ( fresh )
      { PyObject *rec = onset_record(tk * n_sub + i + 1, y1, yc, &hs, fresh);
	if ( !rec )
	  goto error;
	if ( !onsets && !(onsets = PyList_New(0)) )
	{ Py_DECREF(rec);
	  goto error;
	}
	int rc = PyList_Append(onsets, rec);
	Py_DECREF(rec);
	if ( rc < 0 )
	  goto error;
      }
      memcpy(y1, yc, sizeof yc);
      int hit = hs.mask != 0;
      if ( hit && !in_contact )
	onset_count++;
      in_contact = hit;
      touching = (long)hs.mask;
    } else if ( in_contact || touching )	/* the usual case: nothing to clear */
    { in_contact = 0;
      touching = 0;
    }
    double t_next = ti + h - eps;
    while ( t_ping < t_next && t_ping < t_end )
    { double frac = (t_ping - ti) / h, pX, pY, ppsi;
      if ( frac <= 1e-9 )
      { pX = y[3]; pY = y[4]; ppsi = y[5];
      } else
      { pX = y[3] + frac * (y1[3] - y[3]);
	pY = y[4] + frac * (y1[4] - y[4]);
	ppsi = y[5] + frac * (y1[5] - y[5]);
      }
      PyObject *pr = Py_BuildValue("(Lddd)", ping_j, pX, pY, ppsi);
      if ( !pr )
	goto error;
      int rc = PyList_Append(pings, pr);
      Py_DECREF(pr);
      if ( rc < 0 )
	goto error;
      ping_j += 1;
      t_ping = (double)ping_j * period;
    }
    memcpy(y, y1, sizeof y);
  }

  PyObject *y_out = float_tuple(y, RK4_N_STATE);
  PyObject *applied = y_out ? float_tuple(clipped, 5) : NULL;
  if ( !applied )
  { Py_XDECREF(y_out);
    goto error;
  }
  if ( !onsets )
  { onsets = Py_None;
    Py_INCREF(onsets);
  }
  return Py_BuildValue("(NNNLlOlN)", y_out, applied, pings, ping_j, touching,
		       in_contact ? Py_True : Py_False, onset_count, onsets);

error:
  Py_DECREF(pings);
  Py_XDECREF(onsets);
  return NULL;
}

/* Read a sequence of n numbers (n <= max; n < 0: any length up to max) into
   out; its length, or -1 with a TypeError. */
static Py_ssize_t
read_floats(PyObject *obj, double *out, Py_ssize_t n, Py_ssize_t max, const char *what)
{ PyObject *seq = PySequence_Fast(obj, "");
  if ( !seq )
  { PyErr_Format(PyExc_TypeError, "%s must be a sequence of numbers", what);
    return -1;
  }
  Py_ssize_t len = PySequence_Fast_GET_SIZE(seq);
  if ( (n >= 0 && len != n) || len > max )
  { PyErr_Format(PyExc_TypeError, "%s must hold %s %zd numbers, got %zd", what, n >= 0 ? "exactly" : "at most",
		 n >= 0 ? n : max, len);
    Py_DECREF(seq);
    return -1;
  }
  for(Py_ssize_t i = 0; i < len; i++)
  { double v = PyFloat_AsDouble(PySequence_Fast_GET_ITEM(seq, i));
    if ( v == -1.0 && PyErr_Occurred() )
    { Py_DECREF(seq);
      return -1;
    }
    out[i] = v;
  }
  Py_DECREF(seq);
  return len;
}

/* sim.sonar.ray_range: distance from (px, py) along theta to the first surface. */
static double
ray_range(double px, double py, double theta, const double bounds[4], double r_cyl)
{ double dx = cos(theta);
  double dy = sin(theta);
  double best = INFINITY;
  /* cylinder: |p + t d|^2 = r^2 -> t^2 + 2 b t + c = 0, b = p.d, c = |p|^2 - r^2 */
  double b = px * dx + py * dy;
  double c = px * px + py * py - r_cyl * r_cyl;
  double disc = b * b - c;
  double t;
  if ( disc >= 0.0 && c > 0.0 )
  { t = -b - sqrt(disc);
    if ( t > 0.0 )
      best = t;
  }
  if ( dx > 1e-15 )
  { t = (bounds[1] - px) / dx;
    if ( t < best ) best = t;
  } else if ( dx < -1e-15 )
  { t = (bounds[0] - px) / dx;
    if ( t < best ) best = t;
  }
  if ( dy > 1e-15 )
  { t = (bounds[3] - py) / dy;
    if ( t < best ) best = t;
  } else if ( dy < -1e-15 )
  { t = (bounds[2] - py) / dy;
    if ( t < best ) best = t;
  }
  return best;
}

static PyObject *
beam_range(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{ (void)self;
  if ( nargs != 7 )
  { PyErr_Format(PyExc_TypeError, "beam_range(px, py, theta, offsets, bounds, r_cyl, max_range_m) "
		 "takes 7 arguments, got %zd", nargs);
    return NULL;
  }
  double v[5];				/* px, py, theta, r_cyl, max_range_m; each checked at once */
  static const int at[5] = {0, 1, 2, 5, 6};
  for(int i = 0; i < 5; i++)
  { if ( (v[i] = PyFloat_AsDouble(args[at[i]])) == -1.0 && PyErr_Occurred() )
      return NULL;
  }
  double px = v[0], py = v[1], theta = v[2], r_cyl = v[3], max_range = v[4];
  double bounds[4];
  if ( read_floats(args[4], bounds, 4, 4, "bounds") < 0 )
    return NULL;
  PyObject *offs = PySequence_Fast(args[3], "offsets must be a sequence of numbers");
  if ( !offs )
    return NULL;
  Py_ssize_t n = PySequence_Fast_GET_SIZE(offs);
  double best = INFINITY;
  for(Py_ssize_t i = 0; i < n; i++)
  { double off = PyFloat_AsDouble(PySequence_Fast_GET_ITEM(offs, i));
    if ( off == -1.0 && PyErr_Occurred() )
    { Py_DECREF(offs);
      return NULL;
    }
    if ( isinf(theta + off) )		/* math.cos(theta + off) raises in the reference */
    { Py_DECREF(offs);
      PyErr_SetString(PyExc_ValueError, "math domain error");
      return NULL;
    }
    double t = ray_range(px, py, theta + off, bounds, r_cyl);
    if ( t < best )
      best = t;
  }
  Py_DECREF(offs);
  return PyFloat_FromDouble(best <= max_range ? best : 0.0);
}

static PyMethodDef methods[] =
{ { "tick", (PyCFunction)(void(*)(void))tick, METH_FASTCALL,
    "tick(cfg, y, voltages, cX, cY, tick, ping_j, touching, in_contact)\n"
    "-> None (voltages declined) or (y, applied, pings, ping_j, touching, in_contact, onsets_count, onsets)\n\n"
    "One tick of sim.world.World.step without a hull outline (see sim/_world.c)." },
  { "beam_range", (PyCFunction)(void(*)(void))beam_range, METH_FASTCALL,
    "beam_range(px, py, theta, offsets, bounds, r_cyl, max_range_m) -> float\n\n"
    "The first return of the beam; bit-for-bit sim.sonar.beam_range." },
  { NULL, NULL, 0, NULL }
};

static struct PyModuleDef module =
{ PyModuleDef_HEAD_INIT, "sim._world",
  "The world's per-tick numerics, compiled (see sim/_world.c, sim.world and sim.sonar).",
  -1, methods, NULL, NULL, NULL, NULL
};

PyMODINIT_FUNC
PyInit__world(void)
{ PyObject *math = PyImport_ImportModule("math");
  if ( !math )
    return NULL;
  py_hypot = PyObject_GetAttrString(math, "hypot");
  Py_DECREF(math);
  if ( !py_hypot )
    return NULL;
  PyObject *m = PyModule_Create(&module);
  if ( m && PyModule_AddIntConstant(m, "CONFIG_DOUBLES", CONFIG_DOUBLES) < 0 )
  { Py_DECREF(m);
    return NULL;
  }
  return m;
}
