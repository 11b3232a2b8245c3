/*  sim/_world.c: the world's per-tick numerics, compiled.

    Each piece is the compiled twin of a Python reference that stays
    (sim.world.World(..., compiled=False), PHOENIX_SIM_COMPILED=0 for a whole
    run; tests/test_sim_tick_compiled.py compares the two bit for bit):

      Core(cfg, y, offsets, u_it, n_it, gyro_it, sensors_it, current, head)
          the state of a world without a hull outline and its per-tick
          calls, what sim.world.World keeps and does in Python otherwise:
          step(voltages)   one tick of World.step: the voltages checked and
                           clipped, the RK4 sub-steps (sim/_rk4.h), the
                           surface and bottom stops, the free-box test and the
                           two bumpers (walls, cylinder: World._wall_contact
                           and World._cylinder_contact) for the centre of mass
                           and the sonar head, and every ping due in the tick
                           (World._ping: the head's bearing and step,
                           sim.sonar's beam and noise, the gyro at the ping,
                           the failures of both), the tick's and the pings'
                           times rounded as round(x, n) does;
          sensors(), truth()   World.sensors and World.truth;
          same_head(...)   whether a head command is the last one again
                           (SonarHead.set's early return); any other command
                           goes through SonarHead.set in Python, and
                           load_head / store_head move the head's state;
          the random draws come from the very iterators the Python objects
          draw from (sim.draws' chains), so both sides read one stream;
      round_decimals(x, ndigits)
          round(x, ndigits) as the world's times use it (round_dec below);
      beam_range(px, py, theta, offsets, bounds, r_cyl, max_range_m)
          sim.sonar.beam_range: the beam's rays cast against the cylinder
          and the walls, the nearest return;
      C_API
          Core's step, sensors, truth and same_head as C functions, for the
          compiled ticks' calls of World's methods (sim/_world_api.h,
          sim/_worldcall.h).

    Same bits: every expression is the Python one with the same
    parenthesisation and order; cos, sin and sqrt are the C library's (what
    math.cos/sin/sqrt call); max(a, b) and min(a, b) are written as Python
    evaluates them (the first argument unless the second is strictly
    greater / smaller); math.hypot, which CPython computes its own way, is
    called through Python itself (only in the cylinder bumper's test); the
    build passes -ffp-contract=off (no fused multiply-add).

    What stays in Python (sim/world.py): the voltages' error messages (the C
    code declines anything but five finite floats, and the Python check then
    converts or refuses them), WorldEnded, the contacts' records (the C code
    reports each onset's sub-step, body-obstacle pairs and figures), a head
    command that changes the head, the current's model (its value is read,
    its advance called when it moves), and everything of a world with a hull
    outline.  An infinite heading where the Python code calls math.cos or
    math.fmod raises the same ValueError; as in Python, the tick it
    interrupts is left half done.
*/

#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <stddef.h>
#include <string.h>
#include <structmember.h>

#include "../common/_capi.h"
#include "../common/_dictlayout.h"
#include "../common/_pymath.h"

#include "_rk4.h"
#include "_world_api.h"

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
  /* the pings, the sensors and the times (World._ping, World.sensors) */
  C_BOUNDS,			/* 4: tank walls X_min, X_max, Y_min, Y_max, m */
  C_MAX_RANGE = C_BOUNDS + 4,	/* sonar range limit, m */
  C_DROPOUT,			/* sonar drop-out probability */
  C_FALSE_RANGE,		/* sonar false-range probability */
  C_RANGE_NOISE,		/* sonar range noise sigma, m */
  C_FAIL_MODE,			/* sonar.fail_mode: FAIL_* below */
  C_FAIL_AT,			/* sonar.fail_at_s, s */
  C_HEAD_Q,			/* head motor step, rad */
  C_HEAD_N,			/* motor steps in 2 pi */
  C_GYRO_FAIL_MODE,		/* sensors.gyro_fail_mode: GYRO_* below */
  C_GYRO_FAIL_AT,		/* sensors.gyro_fail_at_s, s */
  C_PSI_BIAS,			/* gyro heading bias and noise sigma, rad */
  C_PSI_NOISE,
  C_R_BIAS,			/* gyro rate bias and noise sigma, rad/s */
  C_R_NOISE,
  C_D_BIAS,			/* depth bias and noise sigma, m */
  C_D_NOISE,
  C_T_DEC,			/* decimals of t_s (sim.world.decimals_of(dt)) */
  C_PING_DEC,			/* decimals of the ping times */
  C_CURRENT_GM,			/* 1: the current moves (CurrentModel.advance draws) */
  CONFIG_DOUBLES
};

/* Body-obstacle pairs as bit indices: body * 5 + obstacle, the obstacles in
   sorted order, so that increasing indices are sorted (body, obstacle)
   pairs, the order World._contact records onsets in. */
enum { B_COM = 0, B_HEAD = 1 };
enum { O_CYLINDER = 0, O_EAST = 1, O_NORTH = 2, O_SOUTH = 3, O_WEST = 4, N_OBST = 5 };
#define N_PAIRS 10

static PyObject *py_hypot;	/* math.hypot */
static double math_nan;		/* math.nan */

/* max(a, b) and min(a, b) as Python evaluates them. */
static inline double py_max(double a, double b) { return b > a ? b : a; }
static inline double py_min(double a, double b) { return b < a ? b : a; }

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

    if ( phx_call_float2(py_hypot, px, py, &d) < 0 )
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

/* ------------------------------------------------------------------ times */

static PyObject *py_round;	/* builtins.round */
/* round(x, nd) as CPython computes it: common/_pymath.h's phx_round_dec
   where it applies (0 < x, 2^-500 <= x, nd <= 9, x 10^nd < 2^52), Python's
   round for anything else */
static int
round_dec(double x, int nd, double *out)
{ if ( phx_round_dec(x, nd, out) )
    return 0;
  PyObject *r = PyObject_CallFunction(py_round, "di", x, nd);
  if ( !r )
    return -1;
  *out = PyFloat_AsDouble(r);
  Py_DECREF(r);
  return (*out == -1.0 && PyErr_Occurred()) ? -1 : 0;
}

static PyObject *
round_decimals(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{ (void)self;
  if ( nargs != 2 )
  { PyErr_SetString(PyExc_TypeError, "round_decimals(x, ndigits) takes 2 arguments");
    return NULL;
  }
  double x = PyFloat_AsDouble(args[0]), out;
  if ( x == -1.0 && PyErr_Occurred() )
    return NULL;
  int overflow;
  long nd = PyLong_AsLongAndOverflow(args[1], &overflow);
  if ( nd == -1 && PyErr_Occurred() )
    return NULL;
  if ( overflow || nd < INT_MIN || nd > INT_MAX )
  { /* ndigits past an int (it was truncated: round(x, 2**32 + 3) as 3
       digits): Python's round itself, on x as a float */
    PyObject *fx = PyFloat_FromDouble(x), *r;
    if ( !fx )
      return NULL;
    r = PyObject_CallFunctionObjArgs(py_round, fx, args[1], NULL);
    Py_DECREF(fx);
    return r;
  }
  if ( round_dec(x, (int)nd, &out) < 0 )
    return NULL;
  return PyFloat_FromDouble(out);
}

/* ------------------------------------------------------------ the world */

/* The next value of a random stream: the __next__ of the chain of blocks
   that sim.draws.NormalDraws.next is (the same iterator, so the same stream). */
static int
draw(PyObject *it, double *out)
{ PyObject *v = Py_TYPE(it)->tp_iternext(it);
  if ( !v )
  { if ( !PyErr_Occurred() )
      PyErr_SetNone(PyExc_StopIteration);
    return -1;
  }
  *out = PyFloat_AsDouble(v);
  Py_DECREF(v);
  return (*out == -1.0 && PyErr_Occurred()) ? -1 : 0;
}

enum { HEAD_OFF = 0, HEAD_CONTINUOUS = 1, HEAD_SECTOR = 2 };
enum { FAIL_NONE = 0, FAIL_SILENT = 1, FAIL_NO_RETURN = 2, FAIL_GARBAGE = 3 };	/* sonar.fail_mode */
enum { GYRO_NONE = 0, GYRO_FROZEN = 1, GYRO_NAN = 2 };				/* sensors.gyro_fail_mode */
#define MAX_RAYS 64

/* The state of a world without a hull outline, ticked here: what sim.world.World
   keeps in Python attributes on its Python path. */
typedef struct
{ PyObject_HEAD
  double cfg[CONFIG_DOUBLES];
  double y[RK4_N_STATE];		/* World._y */
  double applied[5];			/* World._applied, V */
  double t_now;				/* World._t_now, s */
  double t_stop;			/* World.max_sim_time_s - eps as a float (NaN: none), s */
  long long tick, ping_j, contacts;	/* World._tick, _ping_j, _contacts */
  unsigned touching;			/* World._touching as pair bits */
  char in_contact;			/* World._in_contact */
  /* the sonar head: sim.sonar.SonarHead's mode, pos, _k, _lo, _hi, _dir, _cmd */
  int head_mode, dir;
  long long pos, k, lo, hi;
  PyObject *head_cmd;
  double gyro_last[2];			/* World._gyro_last (psi, r) */
  long long cache_tick;			/* World._sensor_cache: tick (-1: none), psi, r, depth */
  double cache[3];
  int n_rays;
  double offsets[MAX_RAYS];		/* the beam's ray offsets, rad */
  /* the random streams (sim.draws chains): sonar uniform, sonar normal, gyro at pings, tick sensors */
  PyObject *u_it, *n_it, *gyro_it, *sens_it;
  PyObject *current;			/* sim.current.CurrentModel: .value, .advance() */
} Core;

static PyObject *s_value, *s_advance, *s_mode, *s_pos, *s_k, *s_lo, *s_hi, *s_dir, *s_cmd;
static PyObject *k_psi, *k_r, *k_depth, *k_t, *k_X, *k_Y, *k_u, *k_v, *k_uc, *k_vc;
static PyObject *s_off, *s_continuous, *s_sector;
/* the keys of World.sensors' and World.truth's dicts, in order, and a dict of them (values None) */
static PyObject *sensors_key[3], *truth_key[10], *sensors_keys, *truth_keys;

/* SonarHead.bearing: rad in (-pi, pi] (remainder is exact, as math.remainder). */
static inline double
head_bearing(const Core *c)
{ double w = remainder((double)c->pos * c->cfg[C_HEAD_Q], PHX_TWO_PI);
  return w <= -M_PI + 1e-12 ? M_PI : w;
}

/* SonarHead.advance: one step after a ping. */
static inline void
head_advance(Core *c)
{ if ( c->head_mode == HEAD_CONTINUOUS )
  { long long n = (long long)c->cfg[C_HEAD_N];
    long long p = (c->pos + c->k) % n;
    c->pos = p < 0 ? p + n : p;		/* Python's %: the sign of n */
  } else if ( c->head_mode == HEAD_SECTOR )
  { if ( c->lo == c->hi )
    { c->pos = c->lo;
      return;
    }
    long long nxt = c->pos + c->dir * c->k;
    if ( nxt >= c->hi )
    { nxt = c->hi;
      c->dir = -1;
    } else if ( nxt <= c->lo )
    { nxt = c->lo;
      c->dir = 1;
    }
    c->pos = nxt;
  }
}

/* Sensors.heading: the gyro's heading for a true psi, from the stream it. */
static int
gyro_heading(const Core *c, PyObject *it, double psi, double *out)
{ double bias = c->cfg[C_PSI_BIAS], noise = c->cfg[C_PSI_NOISE];
  if ( noise > 0.0 )
  { double n;
    if ( draw(it, &n) < 0 )
      return -1;
    return phx_wrap_pi(psi + bias + noise * n, out);
  }
  return phx_wrap_pi(psi + bias, out);
}

/* World._ping at time t (rounded) and pose (X, Y, psi): appends
   (t, bearing, range, psi_meas) to pings, or nothing; -1 with an exception. */
static int
core_ping(Core *c, double t, double X, double Y, double psi, PyObject *pings)
{ const double *cfg = c->cfg;
  if ( c->head_mode == HEAD_OFF )
    return 0;
  int fail = (int)cfg[C_FAIL_MODE];
  int failed = fail != FAIL_NONE && t >= cfg[C_FAIL_AT] - cfg[C_TEPS];
  if ( failed && fail == FAIL_SILENT )
    return 0;
  double bearing = head_bearing(c), rng_m;
  double max_range = cfg[C_MAX_RANGE];
  if ( failed )
  { if ( fail == FAIL_NO_RETURN )
      rng_m = 0.0;
    else					/* SonarNoise.garbage */
    { double e, n, f;
      if ( draw(c->u_it, &e) < 0 || draw(c->n_it, &n) < 0 || draw(c->u_it, &f) < 0 )
	return -1;
      rng_m = f * max_range;
    }
  } else
  { if ( isinf(psi) )
      return phx_domain_error();
    double cs = cos(psi), sn = sin(psi);
    double px = X + cs * cfg[C_XS] - sn * cfg[C_YS];	/* head position, r_s of eq 19 */
    double py = Y + sn * cfg[C_XS] + cs * cfg[C_YS];
    double theta = psi + bearing, best = INFINITY;	/* sim.sonar.beam_range */
    for(int i = 0; i < c->n_rays; i++)
    { double th = theta + c->offsets[i];
      if ( isinf(th) )
	return phx_domain_error();
      double tr = ray_range(px, py, th, cfg + C_BOUNDS, cfg[C_RCYL]);
      if ( tr < best )
	best = tr;
    }
    double true_r = best <= max_range ? best : 0.0;
    double e, f, n;				/* SonarNoise.apply: three draws whatever happens */
    if ( draw(c->u_it, &e) < 0 || draw(c->u_it, &f) < 0 || draw(c->n_it, &n) < 0 )
      return -1;
    if ( e < cfg[C_DROPOUT] )
      rng_m = 0.0;
    else if ( e < cfg[C_DROPOUT] + cfg[C_FALSE_RANGE] )
      rng_m = f * max_range;
    else if ( true_r <= 0.0 )
      rng_m = 0.0;
    else
    { double r = true_r + cfg[C_RANGE_NOISE] * n;
      rng_m = (0.0 < r && r <= max_range) ? r : 0.0;
    }
  }
  double psi_meas;
  if ( gyro_heading(c, c->gyro_it, psi, &psi_meas) < 0 )
    return -1;
  int gfail = (int)cfg[C_GYRO_FAIL_MODE];
  if ( gfail != GYRO_NONE && t >= cfg[C_GYRO_FAIL_AT] - cfg[C_TEPS] )
    psi_meas = gfail == GYRO_NAN ? math_nan : c->gyro_last[0];
  head_advance(c);
  const double ping[4] = { t, bearing, rng_m, psi_meas };
  PyObject *p = float_tuple(ping, 4);
  if ( !p )
    return -1;
  int rc = PyList_Append(pings, p);
  Py_DECREF(p);
  return rc;
}

/* The current's (X_c, Y_c) over this tick: CurrentModel.value. */
static int
current_value(Core *c, double *cX, double *cY)
{ PyObject *v = PyObject_GetAttr(c->current, s_value);
  if ( !v )
    return -1;
  int ok = PyTuple_Check(v) && PyTuple_GET_SIZE(v) == 2;
  if ( ok )
  { *cX = PyFloat_AsDouble(PyTuple_GET_ITEM(v, 0));
    ok = !(*cX == -1.0 && PyErr_Occurred());
    if ( ok )
    { *cY = PyFloat_AsDouble(PyTuple_GET_ITEM(v, 1));
      ok = !(*cY == -1.0 && PyErr_Occurred());
    }
  } else
    PyErr_SetString(PyExc_TypeError, "the current's value must be a tuple (X_c, Y_c)");
  Py_DECREF(v);
  return ok ? 0 : -1;
}

/* Core.step(voltages[, check_end]): one tick of World.step.  The pings'
   list; (pings, onsets) when a contact began; None, with nothing done, when
   the run may have ended (unless check_end is false: t_s >= t_stop, or
   t_stop NaN) or the voltages are not five finite floats in a tuple or a
   list (World.step then asks World.ended and raises WorldEnded, or its
   Python check converts or refuses the voltages and calls again).  An infinite heading where the Python tick calls math.cos or
   math.fmod raises its ValueError; the tick is then not finished. */
static PyObject *
core_step(Core *c, PyObject *const *args, Py_ssize_t nargs)
{ const double *cfg = c->cfg;
  if ( nargs < 1 || nargs > 2 )
  { PyErr_SetString(PyExc_TypeError, "step(voltages[, check_end]) takes 1 or 2 arguments");
    return NULL;
  }
  PyObject *v_obj = args[0];
  int check_end = nargs < 2 ? 1 : PyObject_IsTrue(args[1]);
  if ( check_end < 0 )
    return NULL;
  if ( check_end && !(c->t_now < c->t_stop) )	/* World.ended, perhaps */
    Py_RETURN_NONE;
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
  double cX, cY;
  if ( current_value(c, &cX, &cY) < 0 )
    return NULL;
  memcpy(c->applied, clipped, sizeof clipped);

  double y[RK4_N_STATE];
  memcpy(y, c->y, sizeof y);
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
  int n_sub = (int)cfg[C_NSUB], ping_dec = (int)cfg[C_PING_DEC];
  double t0 = (double)c->tick * dt;
  double t_end = t0 + dt - eps;
  double t_ping = (double)c->ping_j * period;
  double fx0 = cfg[C_FREE], fx1 = cfg[C_FREE + 1], fy0 = cfg[C_FREE + 2], fy1 = cfg[C_FREE + 3];
  double near2 = cfg[C_NEAR2];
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
      if ( isinf(y1[5]) )			/* math.cos raises there */
      { phx_domain_error();
	goto error;
      }
      double yc[RK4_N_STATE];
      hits hs = { 0, { 0 } };
      memcpy(yc, y1, sizeof yc);
      wall_contact(cfg, yc, &hs);
      if ( cylinder_contact(cfg, yc, &hs) < 0 )
	goto error;
      unsigned fresh = hs.mask & ~c->touching;
      if ( fresh )
      { PyObject *rec = onset_record(c->tick * n_sub + i + 1, y1, yc, &hs, fresh);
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
      if ( hit && !c->in_contact )
	c->contacts++;
      c->in_contact = (char)hit;
      c->touching = hs.mask;
    } else if ( c->in_contact || c->touching )	/* the usual case: nothing to clear */
    { c->in_contact = 0;
      c->touching = 0;
    }
    double t_next = ti + h - eps;
    while ( t_ping < t_next && t_ping < t_end )
    { double frac = (t_ping - ti) / h, pX, pY, ppsi, tr;
      if ( frac <= 1e-9 )
      { pX = y[3]; pY = y[4]; ppsi = y[5];
      } else
      { pX = y[3] + frac * (y1[3] - y[3]);
	pY = y[4] + frac * (y1[4] - y[4]);
	ppsi = y[5] + frac * (y1[5] - y[5]);
      }
      if ( round_dec(t_ping, ping_dec, &tr) < 0 || core_ping(c, tr, pX, pY, ppsi, pings) < 0 )
	goto error;
      c->ping_j += 1;
      t_ping = (double)c->ping_j * period;
    }
    memcpy(y, y1, sizeof y);
  }
  memcpy(c->y, y, sizeof y);
  c->tick += 1;
  if ( round_dec((double)c->tick * dt, (int)cfg[C_T_DEC], &c->t_now) < 0 )
    goto error;
  if ( cfg[C_CURRENT_GM] != 0.0 )		/* CurrentModel.advance (a no-op for the other models) */
  { PyObject *r = PyObject_CallMethodNoArgs(c->current, s_advance);
    if ( !r )
      goto error;
    Py_DECREF(r);
  }
  if ( onsets )
    return Py_BuildValue("(NN)", pings, onsets);
  return pings;

error:
  Py_DECREF(pings);
  Py_XDECREF(onsets);
  return NULL;
}

#define MAX_DICT_OF 10		/* the truth's keys */

/* A new dict of the template's keys (in its order) and these values: a copy
   of the template (its keys table cloned, no resizing) with each value put
   in its entry (common/_dictlayout.h phx_dict_like), or, where that
   declines, set. */
static PyObject *
dict_of(PyObject *template, PyObject *const *keys, const double *vals, int n)
{ PyObject *f[MAX_DICT_OF], *m = NULL;
  int i, rc = -1;
  for(i = 0; i < n; i++)
    if ( (f[i] = PyFloat_FromDouble(vals[i])) == NULL )
      goto out;
  if ( (rc = phx_dict_like(template, f, n, &m)) == 0 && (m = PyDict_Copy(template)) != NULL )
  { for(int j = 0; j < n && m != NULL; j++)
      if ( PyDict_SetItem(m, keys[j], f[j]) < 0 )
	Py_CLEAR(m);
  }
out:
  while ( i-- > 0 )
    Py_DECREF(f[i]);
  return rc < 0 ? NULL : m;
}

/* Core.sensors(): World.sensors (gyro heading and rate, depth), made once a tick. */
static PyObject *
core_sensors(Core *c, PyObject *unused)
{ (void)unused;
  if ( c->cache_tick != c->tick )
  { const double *cfg = c->cfg;
    double psi, r, d, n = 0.0;
    if ( gyro_heading(c, c->sens_it, c->y[5], &psi) < 0 )
      return NULL;
    if ( cfg[C_R_NOISE] > 0.0 && draw(c->sens_it, &n) < 0 )	/* Sensors.yaw_rate */
      return NULL;
    r = c->y[2] + cfg[C_R_BIAS] + (cfg[C_R_NOISE] > 0.0 ? cfg[C_R_NOISE] * n : 0.0);
    n = 0.0;
    if ( cfg[C_D_NOISE] > 0.0 && draw(c->sens_it, &n) < 0 )	/* Sensors.depth */
      return NULL;
    d = c->y[7] + cfg[C_D_BIAS] + (cfg[C_D_NOISE] > 0.0 ? cfg[C_D_NOISE] * n : 0.0);
    int gfail = (int)cfg[C_GYRO_FAIL_MODE];		/* World._gyro_failure */
    if ( gfail == GYRO_NONE || c->t_now < cfg[C_GYRO_FAIL_AT] - cfg[C_TEPS] )
    { c->gyro_last[0] = psi;
      c->gyro_last[1] = r;
    } else if ( gfail == GYRO_NAN )
      psi = r = math_nan;
    else
    { psi = c->gyro_last[0];
      r = c->gyro_last[1];
    }
    c->cache[0] = psi;
    c->cache[1] = r;
    c->cache[2] = d;
    c->cache_tick = c->tick;
  }
  return dict_of(sensors_keys, sensors_key, c->cache, 3);
}

/* Core.truth(): World.truth, the true state at t_s (keys in its order). */
static PyObject *
core_truth(Core *c, PyObject *unused)
{ (void)unused;
  const double *y = c->y;
  double cX, cY, psi_w;
  if ( current_value(c, &cX, &cY) < 0 )
    return NULL;
  if ( isinf(y[5]) )				/* math.cos raises there */
  { phx_domain_error();
    return NULL;
  }
  double cs = cos(y[5]), sn = sin(y[5]);
  if ( phx_wrap_pi(y[5], &psi_w) < 0 )
    return NULL;
  const double vals[10] = { c->t_now, y[3], y[4], psi_w, y[0], y[1], y[2], y[7],
			    cs * cX + sn * cY, -sn * cX + cs * cY };
  return dict_of(truth_keys, truth_key, vals, 10);
}

/* Core.same_head(mode, center, width, step): True when SonarHead.set would
   return at once (the last command again, as exact str and floats). */
static int
same_head(PyObject *core, PyObject *const *args)
{ PyObject *last = ((Core *)core)->head_cmd;
  if ( !PyUnicode_CheckExact(args[0]) || !PyTuple_Check(last) || PyTuple_GET_SIZE(last) != 4 ||
       !PyUnicode_CheckExact(PyTuple_GET_ITEM(last, 0)) ||
       PyUnicode_Compare(args[0], PyTuple_GET_ITEM(last, 0)) != 0 )	/* two exact str: no error */
    return 0;
  for(int i = 1; i < 4; i++)
  { PyObject *a = args[i], *b = PyTuple_GET_ITEM(last, i);
    if ( !PyFloat_CheckExact(a) || !PyFloat_CheckExact(b) || PyFloat_AS_DOUBLE(a) != PyFloat_AS_DOUBLE(b) )
      return 0;
  }
  return 1;
}

static PyObject *
core_same_head(Core *c, PyObject *const *args, Py_ssize_t nargs)
{ if ( nargs != 4 )
  { PyErr_SetString(PyExc_TypeError, "same_head(mode, center_rad, width_rad, step_rad) takes 4 arguments");
    return NULL;
  }
  return PyBool_FromLong(same_head((PyObject *)c, args));
}

static int
get_ll(PyObject *obj, PyObject *name, long long *out)
{ PyObject *v = PyObject_GetAttr(obj, name);
  if ( !v )
    return -1;
  *out = PyLong_AsLongLong(v);
  Py_DECREF(v);
  return (*out == -1 && PyErr_Occurred()) ? -1 : 0;
}

/* Core.load_head(head): take a sim.sonar.SonarHead's state (after its set). */
static PyObject *
core_load_head(Core *c, PyObject *head)
{ PyObject *mode = PyObject_GetAttr(head, s_mode);
  if ( !mode )
    return NULL;
  int m = -1;
  if ( PyUnicode_Check(mode) )
    m = PyUnicode_Compare(mode, s_off) == 0 ? HEAD_OFF :
	PyUnicode_Compare(mode, s_continuous) == 0 ? HEAD_CONTINUOUS :
	PyUnicode_Compare(mode, s_sector) == 0 ? HEAD_SECTOR : -1;
  Py_DECREF(mode);
  if ( m < 0 )
  { PyErr_SetString(PyExc_ValueError, "the head's mode is not off, continuous or sector");
    return NULL;
  }
  long long pos, k, lo, hi, dir;
  if ( get_ll(head, s_pos, &pos) < 0 || get_ll(head, s_k, &k) < 0 || get_ll(head, s_lo, &lo) < 0 ||
       get_ll(head, s_hi, &hi) < 0 || get_ll(head, s_dir, &dir) < 0 )
    return NULL;
  PyObject *cmd = PyObject_GetAttr(head, s_cmd);
  if ( !cmd )
    return NULL;
  c->head_mode = m;
  c->pos = pos; c->k = k; c->lo = lo; c->hi = hi; c->dir = (int)dir;
  Py_XSETREF(c->head_cmd, cmd);
  Py_RETURN_NONE;
}

/* Core.store_head(head): the head's position and sweep direction back into a SonarHead. */
static PyObject *
core_store_head(Core *c, PyObject *head)
{ PyObject *pos = PyLong_FromLongLong(c->pos), *dir = pos ? PyLong_FromLong(c->dir) : NULL;
  int rc = (pos && dir && PyObject_SetAttr(head, s_pos, pos) == 0 && PyObject_SetAttr(head, s_dir, dir) == 0)
	   ? 0 : -1;
  Py_XDECREF(pos);
  Py_XDECREF(dir);
  if ( rc < 0 )
    return NULL;
  Py_RETURN_NONE;
}

static int
take_iter(PyObject *obj, PyObject **slot, const char *what)
{ if ( !PyIter_Check(obj) )
  { PyErr_Format(PyExc_TypeError, "%s must be an iterator (a sim.draws stream's chain)", what);
    return -1;
  }
  Py_INCREF(obj);
  *slot = obj;
  return 0;
}

/* Core(cfg, y, offsets, u_it, n_it, gyro_it, sensors_it, current, head) */
static PyObject *
core_new(PyTypeObject *type, PyObject *args, PyObject *kwds)
{ PyObject *cfg_obj, *y_obj, *offs_obj, *u_it, *n_it, *gyro_it, *sens_it, *current, *head;
  if ( kwds && PyDict_GET_SIZE(kwds) )
  { PyErr_SetString(PyExc_TypeError, "Core takes no keyword arguments");
    return NULL;
  }
  if ( !PyArg_UnpackTuple(args, "Core", 9, 9, &cfg_obj, &y_obj, &offs_obj, &u_it, &n_it, &gyro_it, &sens_it,
			  &current, &head) )
    return NULL;
  if ( !PyBytes_Check(cfg_obj) || PyBytes_GET_SIZE(cfg_obj) != (Py_ssize_t)(CONFIG_DOUBLES * sizeof(double)) )
  { PyErr_Format(PyExc_TypeError, "cfg must be bytes of %d doubles (sim.world._core_config)", CONFIG_DOUBLES);
    return NULL;
  }
  Core *c = (Core *)type->tp_alloc(type, 0);
  if ( !c )
    return NULL;
  memcpy(c->cfg, PyBytes_AS_STRING(cfg_obj), sizeof c->cfg);
  c->cache_tick = -1;
  PyObject *self = (PyObject *)c;
  if ( PyObject_SetAttrString(self, "y", y_obj) < 0 )
    goto error;
  Py_ssize_t n = read_floats(offs_obj, c->offsets, -1, MAX_RAYS, "offsets");
  if ( n < 0 )
    goto error;
  c->n_rays = (int)n;
  if ( take_iter(u_it, &c->u_it, "u_it") < 0 || take_iter(n_it, &c->n_it, "n_it") < 0 ||
       take_iter(gyro_it, &c->gyro_it, "gyro_it") < 0 || take_iter(sens_it, &c->sens_it, "sensors_it") < 0 )
    goto error;
  Py_INCREF(current);
  c->current = current;
  PyObject *r = core_load_head(c, head);
  if ( !r )
    goto error;
  Py_DECREF(r);
  return self;

error:
  Py_DECREF(self);
  return NULL;
}

static int
core_traverse(Core *c, visitproc visit, void *arg)
{ Py_VISIT(c->head_cmd); Py_VISIT(c->u_it); Py_VISIT(c->n_it); Py_VISIT(c->gyro_it); Py_VISIT(c->sens_it);
  Py_VISIT(c->current);
  return 0;
}

static int
core_clear(Core *c)
{ Py_CLEAR(c->head_cmd); Py_CLEAR(c->u_it); Py_CLEAR(c->n_it); Py_CLEAR(c->gyro_it); Py_CLEAR(c->sens_it);
  Py_CLEAR(c->current);
  return 0;
}

static void
core_dealloc(Core *c)
{ PyObject_GC_UnTrack(c);
  core_clear(c);
  Py_TYPE(c)->tp_free((PyObject *)c);
}

static PyObject *
core_get_y(Core *c, void *closure)
{ (void)closure;
  return float_tuple(c->y, RK4_N_STATE);
}

static int
core_set_y(Core *c, PyObject *value, void *closure)
{ (void)closure;
  if ( !value || !PyTuple_Check(value) || PyTuple_GET_SIZE(value) != RK4_N_STATE )
  { PyErr_SetString(PyExc_TypeError, "y must be a tuple of 13 floats");
    return -1;
  }
  double y[RK4_N_STATE];
  for(int i = 0; i < RK4_N_STATE; i++)
  { PyObject *it = PyTuple_GET_ITEM(value, i);
    if ( !PyFloat_CheckExact(it) )
    { PyErr_Format(PyExc_TypeError, "y[%d] is not a float", i);
      return -1;
    }
    y[i] = PyFloat_AS_DOUBLE(it);
  }
  memcpy(c->y, y, sizeof y);
  return 0;
}

static PyObject *
core_get_applied(Core *c, void *closure)
{ (void)closure;
  return float_tuple(c->applied, 5);
}

static PyObject *
core_get_gyro_last(Core *c, void *closure)
{ (void)closure;
  return float_tuple(c->gyro_last, 2);
}

static PyObject *
core_get_in_contact(Core *c, void *closure)
{ (void)closure;
  return PyBool_FromLong(c->in_contact);
}

static PyGetSetDef core_getset[] =
{ { "y", (getter)core_get_y, (setter)core_set_y, "the state (sim.dynamics' 13 floats)", NULL },
  { "applied", (getter)core_get_applied, NULL, "the clipped voltages last applied, V", NULL },
  { "gyro_last", (getter)core_get_gyro_last, NULL, "the last good gyro (psi rad, r rad/s)", NULL },
  { "in_contact", (getter)core_get_in_contact, NULL, "the last sub-step was corrected", NULL },
  { NULL, NULL, NULL, NULL, NULL }
};

static PyMemberDef core_members[] =
{ { "t_now", T_DOUBLE, offsetof(Core, t_now), READONLY, "t_s, s" },
  { "t_stop", T_DOUBLE, offsetof(Core, t_stop), 0, "World.ended from t_s >= t_stop, s (NaN: step declines)" },
  { "tick", T_LONGLONG, offsetof(Core, tick), READONLY, "ticks done" },
  { "ping_j", T_LONGLONG, offsetof(Core, ping_j), READONLY, "pings due so far" },
  { "contacts", T_LONGLONG, offsetof(Core, contacts), READONLY, "contact onsets so far" },
  { "touching", T_UINT, offsetof(Core, touching), READONLY, "pairs in contact, as bits" },
  { NULL, 0, 0, 0, NULL }
};

static PyMethodDef core_methods[] =
{ { "step", (PyCFunction)(void(*)(void))core_step, METH_FASTCALL,
    "step(voltages[, check_end]): one tick (see sim/_world.c)" },
  { "sensors", (PyCFunction)core_sensors, METH_NOARGS, "sensors(): World.sensors" },
  { "truth", (PyCFunction)core_truth, METH_NOARGS, "truth(): World.truth" },
  { "same_head", (PyCFunction)(void(*)(void))core_same_head, METH_FASTCALL,
    "same_head(mode, center, width, step): the last head command again" },
  { "load_head", (PyCFunction)core_load_head, METH_O, "load_head(head): a SonarHead's state in" },
  { "store_head", (PyCFunction)core_store_head, METH_O, "store_head(head): the head's pos and _dir out" },
  { NULL, NULL, 0, NULL }
};

static PyTypeObject CoreType =
{ PyVarObject_HEAD_INIT(NULL, 0)
  .tp_name = "sim._world.Core",
  .tp_basicsize = sizeof(Core),
  .tp_flags = Py_TPFLAGS_DEFAULT | Py_TPFLAGS_HAVE_GC,
  .tp_doc = "Core(cfg, y, offsets, u_it, n_it, gyro_it, sensors_it, current, head): the state and ticks of "
	    "a world without a hull outline (sim.world.World's compiled path).",
  .tp_new = core_new,
  .tp_dealloc = (destructor)core_dealloc,
  .tp_traverse = (traverseproc)core_traverse,
  .tp_clear = (inquiry)core_clear,
  .tp_methods = core_methods,
  .tp_members = core_members,
  .tp_getset = core_getset,
};

/* the C API (sim/_world_api.h): the methods above as C functions */
static PyObject *api_sensors(PyObject *core) { return core_sensors((Core *)core, NULL); }
static PyObject *api_truth(PyObject *core) { return core_truth((Core *)core, NULL); }
static PyObject *api_step(PyObject *core, PyObject *voltages) { return core_step((Core *)core, &voltages, 1); }

static world_api C_API = { &CoreType, api_sensors, api_truth, same_head, api_step };

static PyMethodDef methods[] =
{ { "round_decimals", (PyCFunction)(void(*)(void))round_decimals, METH_FASTCALL,
    "round_decimals(x, ndigits) -> float\n\nround(x, ndigits), as the world's times use it (see sim/_world.c)." },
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

/* An interned str, or NULL. */
static int
intern(PyObject **slot, const char *s)
{ *slot = PyUnicode_InternFromString(s);
  return *slot ? 0 : -1;
}

PyMODINIT_FUNC
PyInit__world(void)
{ PyObject *math = PyImport_ImportModule("math");
  if ( !math )
    return NULL;
  py_hypot = PyObject_GetAttrString(math, "hypot");
  PyObject *nan = PyObject_GetAttrString(math, "nan");
  Py_DECREF(math);
  if ( !py_hypot || !nan )
    return NULL;
  math_nan = PyFloat_AsDouble(nan);
  Py_DECREF(nan);
  PyObject *builtins = PyImport_ImportModule("builtins");
  if ( !builtins )
    return NULL;
  py_round = PyObject_GetAttrString(builtins, "round");
  Py_DECREF(builtins);
  if ( !py_round )
    return NULL;
  if ( intern(&s_value, "value") || intern(&s_advance, "advance") || intern(&s_mode, "mode") ||
       intern(&s_pos, "pos") || intern(&s_k, "_k") || intern(&s_lo, "_lo") || intern(&s_hi, "_hi") ||
       intern(&s_dir, "_dir") || intern(&s_cmd, "_cmd") || intern(&s_off, "off") ||
       intern(&s_continuous, "continuous") || intern(&s_sector, "sector") ||
       intern(&k_psi, "psi") || intern(&k_r, "r") || intern(&k_depth, "depth") || intern(&k_t, "t") ||
       intern(&k_X, "X") || intern(&k_Y, "Y") || intern(&k_u, "u") || intern(&k_v, "v") ||
       intern(&k_uc, "u_c") || intern(&k_vc, "v_c") )
    return NULL;
  sensors_key[0] = k_psi; sensors_key[1] = k_r; sensors_key[2] = k_depth;
  PyObject *const tk[10] = { k_t, k_X, k_Y, k_psi, k_u, k_v, k_r, k_depth, k_uc, k_vc };
  memcpy(truth_key, tk, sizeof tk);
  if ( !(sensors_keys = phx_dict_template(sensors_key, 3)) || !(truth_keys = phx_dict_template(truth_key, 10)) )
    return NULL;
  if ( PyType_Ready(&CoreType) < 0 )
    return NULL;
  PyObject *m = PyModule_Create(&module);
  if ( !m )
    return NULL;
  Py_INCREF(&CoreType);
  if ( PyModule_AddIntConstant(m, "CONFIG_DOUBLES", CONFIG_DOUBLES) < 0 ||
       PyModule_AddObject(m, "Core", (PyObject *)&CoreType) < 0 )
  { Py_DECREF(&CoreType);
    Py_DECREF(m);
    return NULL;
  }
  PyObject *cap = PyCapsule_New(&C_API, WORLD_API_NAME, NULL);
  if ( cap == NULL || PyModule_AddObject(m, "C_API", cap) < 0 )
  { Py_XDECREF(cap);
    Py_DECREF(m);
    return NULL;
  }
  return m;
}
