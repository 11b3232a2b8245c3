/*  tactical/_tact.c: the tactical level's per-tick numerics, compiled.

    Each piece is the compiled twin of a Python reference that stays
    (PHOENIX_TACT_COMPILED=0 selects the references, tactical/compiled.py;
    tests/test_tactical_compiled.py compares the two bit for bit):

      SonarManager
          the head's mode machine of tactical.sonar_manager.SonarManager
          (pass detection, the init bearing test, eq 21's bearing and the
          head's distance from the cylinder, the sector's width, the head
          command), with the same attributes and methods;
      sample(data, t)
          tactical.guidance.Trajectory.sample: the trajectory's commanded
          pose, rates and accelerations at t, from the trajectory's numbers
          packed once (guidance.Trajectory._packed); its core also as the
          capsule _sample_api (tactical/_sample_api.h) for tactical/_fit.c;
      pose_now(est, t, ping_psi, cand, fixes)
          the common case of tactical.navigator.TacticalNavigator._pose_now:
          the estimate advanced to t by its velocity, and the newest gyro
          heading.
      segment_add(segmenter, t, b, r, psi)
          tactical.segmentation.Segmenter.add for the pings that close no
          segment (Figure 3: a return joins the segment, opens or adds to
          a candidate), on the slots of the classes registered by
          segmenter(Segmenter, add, Segment) at their offsets; the sonar
          tick calls its core, seg_add, and the Python add for the rest
          (tests/test_segment_add_compiled.py).

    Same bits: every expression is the Python one with the same
    parenthesisation and order; cos, sin, asin, atan2 and fmod are the C
    library's (what math.cos, ... call for finite arguments); max(a, b) and
    min(a, b) are written as Python evaluates them (the first argument
    unless the second is strictly greater / smaller); math.hypot, which
    CPython computes its own way, is called through Python itself; the
    build passes -ffp-contract=off (no fused multiply-add).

    Where the Python code would raise or treat a value its own way (a
    non-finite angle into math.cos or math.fmod, a division by zero, an
    argument that is not an exact float), `sample` and `pose_now` decline
    (return None) and the caller runs the Python code; the SonarManager's
    methods raise what the Python methods raise (ValueError "math domain
    error" where math.cos, math.asin or math.fmod would).
*/

#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <structmember.h>
#include <math.h>
#include <string.h>

#include "_sample_api.h"
#include "../common/_capi.h"
#include "../common/_pymath.h"	/* phx_atan2: math.atan2 as CPython computes it */
#include "_path.h"

static PyObject *hypot_fn;		/* math.hypot */
static PyObject *one_int;		/* 1 */
static PyObject *str_mode[4];		/* "off", "init", "continuous", "sector" (MODES) */
static PyObject *str_sector, *str_continuous, *str_off;
static PyObject *k_mode, *k_center, *k_width, *k_step, *k_end;
static PyObject *k_t, *k_psi, *k_fixes, *k_X_hat, *k_Y_hat, *k_u_hat, *k_v_hat;

enum { M_OFF, M_INIT, M_CONTINUOUS, M_SECTOR };

/* math.hypot(x, y), CPython's own (not the C library's hypot); -1 on error */
static inline int
py_hypot(double x, double y, double *out)
{ return phx_call_float2(hypot_fn, x, y, out);
}



/* ------------------------------------------------------------------ */
/* SonarManager (tactical/sonar_manager.py)                            */

typedef struct
{ PyObject_HEAD
  PyObject *p;			/* the TacticalParams */
  int mode;			/* M_* */
  double center_rad, width_rad, predicted_rad, range_m, track_t, last_t, last_b;
  char tracking, researching, brk, has_last_t;
  int dir;
  /* the parameters it uses, read once */
  double psi_sw, head_step, recentre_tol, reacquire, pass_gap_rad, pass_gap_s, init_bearing,
	 x_s, y_s, r_cyl, edge_step, research_after, research_width;
  int gyro;			/* sector_tracking == "gyro" */
  /* the navigator's parameters its compiled on_estimate reads (estimate) */
  double silence, depth_tol, surface_tol, unc_fix, unc_rate, unc_per, r_max, replan;
  int has_tick_params;		/* p has them all as floats */
  int trajectory;		/* p.guidance == "trajectory" */
  PyObject *psi_sw_obj;		/* p.psi_sw_rad itself (sector_width's answer in "paper" tracking) */
} Manager;

static int
param(PyObject *p, const char *name, double *out)
{ PyObject *v = PyObject_GetAttrString(p, name);
  if ( v == NULL )
    return -1;
  int rc = phx_num(v, out);
  Py_DECREF(v);
  return rc;
}

static int
Manager_init(Manager *self, PyObject *args, PyObject *kw)
{ PyObject *p;
  static char *kwlist[] = {"p", NULL};
  if ( !PyArg_ParseTupleAndKeywords(args, kw, "O:SonarManager", kwlist, &p) )
    return -1;
  double edge;
  if ( param(p, "psi_sw_rad", &self->psi_sw) < 0 || param(p, "head_step_rad", &self->head_step) < 0 ||
       param(p, "recentre_tol_rad", &self->recentre_tol) < 0 ||
       param(p, "reacquire_timeout_s", &self->reacquire) < 0 ||
       param(p, "pass_gap_rad", &self->pass_gap_rad) < 0 || param(p, "pass_gap_s", &self->pass_gap_s) < 0 ||
       param(p, "init_bearing_rad", &self->init_bearing) < 0 || param(p, "x_s_m", &self->x_s) < 0 ||
       param(p, "y_s_m", &self->y_s) < 0 || param(p, "r_cyl_m", &self->r_cyl) < 0 ||
       param(p, "sector_edge_pixels", &edge) < 0 ||
       param(p, "research_after_s", &self->research_after) < 0 ||
       param(p, "research_width_rad", &self->research_width) < 0 )
    return -1;
  self->edge_step = edge * self->head_step;	/* p.sector_edge_pixels * p.head_step_rad */
  /* the navigator's: exact floats, else its compiled on_estimate declines */
  const char *tick_names[8] = {"sonar_silence_s", "depth_tol_m", "surface_tol_m", "unc_fix_m", "unc_rate_m_s",
			       "unc_per_m", "r_max_m", "guide_replan_m"};
  double *tick_vals[8] = {&self->silence, &self->depth_tol, &self->surface_tol, &self->unc_fix,
			  &self->unc_rate, &self->unc_per, &self->r_max, &self->replan};
  self->has_tick_params = 1;
  PyObject *gd = PyObject_GetAttrString(p, "guidance");
  if ( gd == NULL )
    PyErr_Clear();
  self->trajectory = gd != NULL && PyUnicode_Check(gd) && PyUnicode_CompareWithASCIIString(gd, "trajectory") == 0;
  Py_XDECREF(gd);
  for(int i = 0; i < 8; i++)
  { PyObject *v = PyObject_GetAttrString(p, tick_names[i]);
    if ( v == NULL )
      PyErr_Clear();
    if ( v != NULL && PyFloat_CheckExact(v) )
      *tick_vals[i] = PyFloat_AS_DOUBLE(v);
    else
      self->has_tick_params = 0;
    Py_XDECREF(v);
  }
  PyObject *st = PyObject_GetAttrString(p, "sector_tracking");
  if ( st == NULL )
    return -1;
  int g = PyUnicode_Check(st) ? PyUnicode_CompareWithASCIIString(st, "gyro") == 0 : 0;
  Py_DECREF(st);
  PyObject *sw = PyObject_GetAttrString(p, "psi_sw_rad");
  if ( sw == NULL )
    return -1;
  self->gyro = g;
  Py_XSETREF(self->psi_sw_obj, sw);
  Py_INCREF(p);
  Py_XSETREF(self->p, p);
  self->mode = M_OFF;
  self->center_rad = 0.0;
  self->width_rad = self->psi_sw;
  self->predicted_rad = 0.0;
  self->range_m = 0.0;
  self->researching = 0;
  self->tracking = 0;
  self->track_t = 0.0;
  self->has_last_t = 0;
  self->last_t = 0.0;
  self->last_b = 0.0;
  self->dir = 0;
  self->brk = 0;
  return 0;
}

static void
Manager_dealloc(Manager *self)
{ Py_XDECREF(self->p);
  Py_XDECREF(self->psi_sw_obj);
  Py_TYPE(self)->tp_free((PyObject *)self);
}

static void
set_mode(Manager *self, int mode)
{ if ( mode != self->mode )
  { self->mode = mode;
    self->brk = 1;
  }
}

static PyObject *
Manager_pass_boundary(Manager *self, PyObject *const *args, Py_ssize_t nargs)
{ double t_s, b;
  if ( nargs != 2 )
  { PyErr_Format(PyExc_TypeError, "pass_boundary takes 2 arguments, got %zd", nargs);
    return NULL;
  }
  if ( phx_num(args[0], &t_s) < 0 || phx_num(args[1], &b) < 0 )
    return NULL;
  int had = self->has_last_t;
  double last_t = self->last_t;
  self->last_t = t_s;
  self->has_last_t = 1;
  double d = b - self->last_b;
  if ( d > M_PI )
    d -= PHX_TWO_PI;
  else if ( d <= -M_PI )
    d += PHX_TWO_PI;
  self->last_b = b;
  int brk = self->brk;
  self->brk = 0;
  if ( !had )
  { self->dir = 0;
    Py_RETURN_FALSE;
  }
  if ( brk || t_s - last_t > self->pass_gap_s || fabs(d) > self->pass_gap_rad )
  { self->dir = 0;
    Py_RETURN_TRUE;
  }
  int sgn;
  if ( d > 1e-9 )
    sgn = 1;
  else if ( d < -1e-9 )
    sgn = -1;
  else
    Py_RETURN_FALSE;
  int old = self->dir;
  self->dir = sgn;
  return PyBool_FromLong(old != 0 && sgn != old);
}

static PyObject *
Manager_accepts_init_ping(Manager *self, PyObject *arg)
{ double b, w;
  if ( phx_num(arg, &b) < 0 || phx_wrap_pi(b - self->init_bearing, &w) < 0 )
    return NULL;
  return PyBool_FromLong(fabs(w) <= 0.5 * self->head_step + 1e-9);
}

static PyObject *
Manager_on_fix(Manager *self, PyObject *arg)
{ double t_s;
  if ( phx_num(arg, &t_s) < 0 )
    return NULL;
  int was = self->tracking;
  self->tracking = 1;
  self->track_t = t_s;
  return PyBool_FromLong(!was);
}

static PyObject *
Manager_abandon(Manager *self, PyObject *unused)
{ (void)unused;
  self->tracking = 0;
  Py_RETURN_NONE;
}

/* SonarManager.sector_width; -1 on error (math.asin's domain) */
static int
sector_width(Manager *self, double t_s, double D_m, double unc_m, int confirming, double *out)
{ double q = D_m > 0 ? (unc_m + self->r_cyl) / D_m : 2.0;
  double half;
  if ( q < 1.0 )
  { if ( q < -1.0 )
      return phx_domain_error();
    half = asin(q) + self->edge_step;
  } else
    half = M_PI;
  if ( !confirming )
  { double h = 0.5 * self->psi_sw;
    if ( h > half )
      half = h;
  }
  self->researching = t_s - self->track_t > self->research_after;
  if ( self->researching )
  { double h = 0.5 * self->research_width;
    if ( h > half )
      half = h;
  }
  double w = 2.0 * half;
  *out = w < PHX_TWO_PI ? w : PHX_TWO_PI;
  return 0;
}

/* The arguments of sector_width (npos 2) and update (npos 6): npos
   positional ones, then unc_m (required when `unc_required`, else 0.0) and
   confirming (default False), by position or by name. */
static int
opt_args(PyObject *const *args, Py_ssize_t nargs, PyObject *kwnames, Py_ssize_t npos, int unc_required,
	 const char *fname, PyObject **unc_m, PyObject **confirming)
{ Py_ssize_t nkw = kwnames ? PyTuple_GET_SIZE(kwnames) : 0;
  if ( nargs < npos || nargs > npos + 2 )
  { PyErr_Format(PyExc_TypeError, "%s takes %zd to %zd positional arguments, got %zd", fname, npos, npos + 2,
		 nargs);
    return -1;
  }
  PyObject *o_unc = nargs > npos ? args[npos] : NULL;
  PyObject *o_conf = nargs > npos + 1 ? args[npos + 1] : NULL;
  for(Py_ssize_t i = 0; i < nkw; i++)
  { PyObject *name = PyTuple_GET_ITEM(kwnames, i);
    PyObject **slot;
    if ( PyUnicode_CompareWithASCIIString(name, "unc_m") == 0 )
      slot = &o_unc;
    else if ( PyUnicode_CompareWithASCIIString(name, "confirming") == 0 )
      slot = &o_conf;
    else
    { PyErr_Format(PyExc_TypeError, "%s() got an unexpected keyword argument '%U'", fname, name);
      return -1;
    }
    if ( *slot != NULL )
    { PyErr_Format(PyExc_TypeError, "%s() got multiple values for argument '%U'", fname, name);
      return -1;
    }
    *slot = args[nargs + i];
  }
  if ( o_unc == NULL && unc_required )
  { PyErr_Format(PyExc_TypeError, "%s() missing 1 required positional argument: 'unc_m'", fname);
    return -1;
  }
  *unc_m = o_unc;
  *confirming = o_conf;
  return 0;
}

/* the optional arguments' values: unc_m (0.0 when absent), confirming (False) */
static int
opt_values(PyObject *o_unc, PyObject *o_conf, double *unc_m, int *confirming)
{ *unc_m = 0.0;
  *confirming = 0;
  if ( o_unc != NULL && phx_num(o_unc, unc_m) < 0 )
    return -1;
  if ( o_conf != NULL && (*confirming = PyObject_IsTrue(o_conf)) < 0 )
    return -1;
  return 0;
}

static PyObject *
Manager_sector_width(Manager *self, PyObject *const *args, Py_ssize_t nargs, PyObject *kwnames)
{ double t_s, D_m, unc_m, w;
  int confirming;
  PyObject *o_unc, *o_conf;
  if ( opt_args(args, nargs, kwnames, 2, 1, "sector_width", &o_unc, &o_conf) < 0 )
    return NULL;
  if ( !self->gyro )
  { Py_INCREF(self->psi_sw_obj);
    return self->psi_sw_obj;
  }
  if ( phx_num(args[1], &D_m) < 0 || opt_values(o_unc, o_conf, &unc_m, &confirming) < 0 ||
       phx_num(args[0], &t_s) < 0 )
    return NULL;
  if ( sector_width(self, t_s, D_m, unc_m, confirming, &w) < 0 )
    return NULL;
  return PyFloat_FromDouble(w);
}

/* The tracking branch of SonarManager.update: eq 21 and the distance from
   the head to the cylinder's centre (relpos.scan_direction, the same
   expressions), the sector's width and centre; -1 on error. */
static int
aim_sector(Manager *self, double t_s, double X, double Y, double psi, PyObject *o_unc, PyObject *o_conf,
	   double unc_m, int confirming)
{ if ( isinf(psi) )
    return phx_domain_error();		/* math.cos */
  double c = cos(psi), s = sin(psi);
  double hx = X + self->x_s * c - self->y_s * s;
  double hy = Y + self->x_s * s + self->y_s * c;
  double psi_sd, D, width;
  if ( phx_wrap_pi(phx_atan2(-hy, -hx) - psi, &psi_sd) < 0 || py_hypot(hx, hy, &D) < 0 )
    return -1;
  self->predicted_rad = psi_sd;
  self->range_m = D;
  if ( self->gyro )
  { if ( (o_unc != NULL || o_conf != NULL) && opt_values(o_unc, o_conf, &unc_m, &confirming) < 0 )
      return -1;
    if ( sector_width(self, t_s, D, unc_m, confirming, &width) < 0 )
      return -1;
  } else
    width = self->psi_sw;
  if ( self->mode != M_SECTOR )
  { self->center_rad = psi_sd;
    self->width_rad = width;
    set_mode(self, M_SECTOR);
  } else
  { double off;
    if ( phx_wrap_pi(psi_sd - self->center_rad, &off) < 0 )
      return -1;
    if ( fabs(off) > self->recentre_tol || fabs(width - self->width_rad) >= self->head_step )
    { self->center_rad = psi_sd;
      self->width_rad = width;
    }
  }
  return 0;
}

/* SonarManager.update with sonar_on true, from the clock on (the caller
   did the rest); returns lost (0, 1) or -1 on error */
static int
update_on(Manager *self, double t_s, int initialised, double X, double Y, double psi, double unc_m,
	  int confirming)
{ if ( self->mode == M_OFF && self->tracking )
    self->track_t = t_s;		/* sonar back on: the reacquisition clock restarts now */
  int lost = 0;
  if ( self->tracking && t_s - self->track_t > self->reacquire )
  { self->tracking = 0;
    lost = 1;
  }
  if ( !initialised )
  { if ( self->mode != M_INIT )
      set_mode(self, M_INIT);
  } else if ( self->tracking )
  { if ( aim_sector(self, t_s, X, Y, psi, NULL, NULL, unc_m, confirming) < 0 )
      return -1;
  } else if ( self->mode != M_CONTINUOUS )
    set_mode(self, M_CONTINUOUS);
  return lost;
}

static PyObject *
Manager_update(Manager *self, PyObject *const *args, Py_ssize_t nargs, PyObject *kwnames)
{ double t_s, X, Y, psi;
  int on, initialised;
  PyObject *o_unc, *o_conf;
  /* the arguments converted where the Python method first uses them, so
     that a bad one raises where it raised */
  if ( opt_args(args, nargs, kwnames, 6, 0, "update", &o_unc, &o_conf) < 0 ||
       (on = PyObject_IsTrue(args[1])) < 0 )
    return NULL;
  if ( !on )
  { if ( self->mode != M_OFF )
      set_mode(self, M_OFF);
    Py_RETURN_FALSE;
  }
  if ( phx_num(args[0], &t_s) < 0 )
    return NULL;
  if ( self->mode == M_OFF && self->tracking )
    self->track_t = t_s;		/* sonar back on: the reacquisition clock restarts now */
  int lost = 0;
  if ( self->tracking && t_s - self->track_t > self->reacquire )
  { self->tracking = 0;
    lost = 1;
  }
  if ( (initialised = PyObject_IsTrue(args[2])) < 0 )
    return NULL;
  if ( !initialised )
  { if ( self->mode != M_INIT )
      set_mode(self, M_INIT);
  } else if ( self->tracking )
  { if ( phx_num(args[5], &psi) < 0 )
      return NULL;
    if ( isinf(psi) )
      return phx_domain_error(), NULL;	/* math.cos */
    if ( phx_num(args[3], &X) < 0 || phx_num(args[4], &Y) < 0 ||
	 aim_sector(self, t_s, X, Y, psi, o_unc, o_conf, 0.0, 0) < 0 )
      return NULL;
  } else if ( self->mode != M_CONTINUOUS )
    set_mode(self, M_CONTINUOUS);
  return PyBool_FromLong(lost);
}

static PyObject *
Manager_head_command(Manager *self, PyObject *unused)
{ (void)unused;
  PyObject *mode;
  double center = 0.0, width = 0.0;
  switch(self->mode)
  { case M_SECTOR:
      mode = str_sector; center = self->center_rad; width = self->width_rad;
      break;
    case M_INIT:
      mode = str_sector; center = self->init_bearing;
      break;
    case M_CONTINUOUS:
      mode = str_continuous;
      break;
    default:
      mode = str_off;
  }
  PyObject *d = PyDict_New();
  if ( d == NULL )
    return NULL;
  PyObject *fc = PyFloat_FromDouble(center), *fw = PyFloat_FromDouble(width),
	   *fs = PyFloat_FromDouble(self->head_step);
  if ( fc == NULL || fw == NULL || fs == NULL ||
       PyDict_SetItem(d, k_mode, mode) < 0 || PyDict_SetItem(d, k_center, fc) < 0 ||
       PyDict_SetItem(d, k_width, fw) < 0 || PyDict_SetItem(d, k_step, fs) < 0 ||
       PyDict_SetItem(d, k_end, Py_False) < 0 )
  { Py_XDECREF(fc);
    Py_XDECREF(fw);
    Py_XDECREF(fs);
    Py_DECREF(d);
    return NULL;
  }
  Py_DECREF(fc);
  Py_DECREF(fw);
  Py_DECREF(fs);
  return d;
}

static PyObject *
Manager_get_mode(Manager *self, void *closure)
{ (void)closure;
  Py_INCREF(str_mode[self->mode]);
  return str_mode[self->mode];
}

static int
Manager_set_mode(Manager *self, PyObject *v, void *closure)
{ (void)closure;
  for(int i = 0; i < 4 && v != NULL && PyUnicode_Check(v); i++)
  { if ( PyUnicode_Compare(v, str_mode[i]) == 0 )
    { self->mode = i;
      return 0;
    }
  }
  PyErr_Format(PyExc_ValueError, "SonarManager.mode must be one of off, init, continuous, sector, got %R", v);
  return -1;
}

static PyObject *
Manager_get_last_t(Manager *self, void *closure)
{ (void)closure;
  if ( !self->has_last_t )
    Py_RETURN_NONE;
  return PyFloat_FromDouble(self->last_t);
}

static int
Manager_set_last_t(Manager *self, PyObject *v, void *closure)
{ (void)closure;
  if ( v == NULL || v == Py_None )
  { self->has_last_t = 0;
    return 0;
  }
  if ( phx_num(v, &self->last_t) < 0 )
    return -1;
  self->has_last_t = 1;
  return 0;
}

static PyGetSetDef Manager_getset[] =
{ { "mode", (getter)Manager_get_mode, (setter)Manager_set_mode, "One of MODES.", NULL },
  { "_last_t", (getter)Manager_get_last_t, (setter)Manager_set_last_t, "Time of the last ping, s, or None.",
    NULL },
  { NULL, NULL, NULL, NULL, NULL }
};

static PyMemberDef Manager_members[] =
{ { "p", T_OBJECT, offsetof(Manager, p), READONLY, "The TacticalParams." },
  { "center_rad", T_DOUBLE, offsetof(Manager, center_rad), 0, "Sector centre last commanded, rad." },
  { "width_rad", T_DOUBLE, offsetof(Manager, width_rad), 0, "Sector width last commanded, rad." },
  { "predicted_rad", T_DOUBLE, offsetof(Manager, predicted_rad), 0, "eq 21 bearing of the last update, rad." },
  { "range_m", T_DOUBLE, offsetof(Manager, range_m), 0, "Predicted head-to-cylinder-centre distance, m." },
  { "researching", T_BOOL, offsetof(Manager, researching), 0, "A local re-search." },
  { "tracking", T_BOOL, offsetof(Manager, tracking), 0, "Tracking the cylinder." },
  { "_track_t", T_DOUBLE, offsetof(Manager, track_t), 0, "Time of the last fix, s." },
  { "_last_b", T_DOUBLE, offsetof(Manager, last_b), 0, "Bearing of the last ping, rad." },
  { "_dir", T_INT, offsetof(Manager, dir), 0, "Direction of the head's last step." },
  { "_break", T_BOOL, offsetof(Manager, brk), 0, "The mode changed since the last ping." },
  { NULL, 0, 0, 0, NULL }
};

static PyMethodDef Manager_methods[] =
{ { "pass_boundary", (PyCFunction)(void(*)(void))Manager_pass_boundary, METH_FASTCALL,
    "pass_boundary(t_s, bearing_rad) -> bool: whether a new sweep pass starts at this ping." },
  { "accepts_init_ping", (PyCFunction)Manager_accepts_init_ping, METH_O,
    "accepts_init_ping(bearing_rad) -> bool: in init mode, a ping at the fixed bearing." },
  { "on_fix", (PyCFunction)Manager_on_fix, METH_O,
    "on_fix(t_s) -> bool: the cylinder identified; True if it was not tracked." },
  { "abandon", (PyCFunction)Manager_abandon, METH_NOARGS, "abandon(): stop tracking without a loss." },
  { "sector_width", (PyCFunction)(void(*)(void))Manager_sector_width, METH_FASTCALL | METH_KEYWORDS,
    "sector_width(t_s, D_m, unc_m, confirming=False) -> float: the tracking sector's width, rad." },
  { "update", (PyCFunction)(void(*)(void))Manager_update, METH_FASTCALL | METH_KEYWORDS,
    "update(t_s, sonar_on, initialised, X_hat_m, Y_hat_m, psi_rad, unc_m=0.0, confirming=False) -> bool: "
    "the head mode for the next tick; True if the target was lost." },
  { "head_command", (PyCFunction)Manager_head_command, METH_NOARGS,
    "head_command() -> dict: the head command for the mode in force." },
  { NULL, NULL, 0, NULL }
};

static PyTypeObject ManagerType =
{ PyVarObject_HEAD_INIT(NULL, 0)
  .tp_name = "tactical._tact.SonarManager",
  .tp_doc = "tactical.sonar_manager.SonarManager, compiled (the same attributes, methods and bits).",
  .tp_basicsize = sizeof(Manager),
  .tp_flags = Py_TPFLAGS_DEFAULT,
  .tp_new = PyType_GenericNew,
  .tp_init = (initproc)Manager_init,
  .tp_dealloc = (destructor)Manager_dealloc,
  .tp_methods = Manager_methods,
  .tp_members = Manager_members,
  .tp_getset = Manager_getset,
};


/* ------------------------------------------------------------------ */
/* Trajectory.sample (tactical/guidance.py)                            */

/* The layout of a trajectory's packed numbers (guidance.Trajectory._packed
   packs them; PACKED_HEAD doubles, then PIECE doubles per path piece). */
enum
{ P_T0, P_T1, P_T2, P_HASMOVE, P_FACE, P_X0, P_Y0, P_X1, P_Y1, P_P1, P_SNAPM, P_SNAPR, P_TRAVEL,
  P_TURN1,			/* psi_from, signed angle, then the profile's 6 (below) */
  P_TURN2 = P_TURN1 + 8,
  P_MOVE = P_TURN2 + 8,		/* the move's profile (zeros without a move) */
  P_LENGTH = P_MOVE + 6,	/* the path's length */
  P_NPIECES,
  PACKED_HEAD
};
/* a RestToRest: L, a, v, t_acc, t_cruise, duration */
enum { R_L, R_A, R_V, R_TA, R_TC, R_DUR };
/* a path piece's doubles (tactical/_path.h) */
#define PIECE PHX_PATH_PIECE

/* RestToRest.at */
static void
profile_at(const double *r, double t, double out[3])
{ if ( t <= 0.0 || r[R_L] == 0.0 )
  { out[0] = out[1] = out[2] = 0.0;
    return;
  }
  double a = r[R_A], v = r[R_V], ta = r[R_TA], tc = r[R_TC];
  if ( t < ta )
  { out[0] = 0.5 * a * t * t; out[1] = a * t; out[2] = a;
    return;
  }
  double d_acc = 0.5 * a * ta * ta;
  if ( t < ta + tc )
  { out[0] = d_acc + v * (t - ta); out[1] = v; out[2] = 0.0;
    return;
  }
  if ( t < r[R_DUR] )
  { double rr = r[R_DUR] - t;
    out[0] = r[R_L] - 0.5 * a * rr * rr; out[1] = a * rr; out[2] = -a;
    return;
  }
  out[0] = r[R_L]; out[1] = 0.0; out[2] = 0.0;
}

/* Path.at on a packed trajectory's pieces (tactical/_path.h) */
static int
path_at(const double *d, Py_ssize_t npieces, double s, double out[6])
{ return phx_path_at(d + PACKED_HEAD, npieces, d[P_LENGTH], s, out);
}

/* the turn phases of Trajectory.raw_sample */
static int
turn_sample(const double *turn, double tau, double X, double Y, double q[9])
{ double a[3];
  profile_at(turn + 2, tau, a);
  double sg = turn[1] >= 0 ? 1.0 : -1.0;
  double x = turn[0] + sg * a[0];
  if ( !isfinite(x) )
    return -1;
  q[0] = X; q[1] = Y; q[2] = phx_wrap_finite(x); q[3] = 0.0; q[4] = 0.0; q[5] = sg * a[1];
  q[6] = 0.0; q[7] = 0.0; q[8] = sg * a[2];
  return 0;
}

/* Trajectory.raw_sample */
static int
raw_sample(const double *d, Py_ssize_t npieces, double t, double q[9])
{ double tau = t - d[P_T0];
  if ( tau < d[P_T1] )
    return turn_sample(d + P_TURN1, tau, d[P_X0], d[P_Y0], q);
  if ( tau < d[P_T2] && d[P_HASMOVE] != 0.0 )
  { double m[3], pt[6];
    profile_at(d + P_MOVE, tau - d[P_T1], m);
    if ( path_at(d, npieces, m[0], pt) < 0 )
      return -1;
    double x = pt[0], y = pt[1], tx = pt[2], ty = pt[3], kx = pt[4], ky = pt[5];
    double sd = m[1], sdd = m[2];
    double Xd = tx * sd, Yd = ty * sd;
    double Xdd = tx * sdd + kx * sd * sd, Ydd = ty * sdd + ky * sd * sd;
    double psi, pd, pdd;
    if ( d[P_FACE] != 0.0 )
    { /* guidance.facing */
      double r2 = x * x + y * y;
      if ( r2 == 0.0 || !isfinite(r2) )
	return -1;			/* ZeroDivisionError, or not finite */
      psi = phx_atan2(-y, -x);
      double n = x * Yd - y * Xd;
      double dn = x * Ydd - y * Xdd;
      double dr2 = 2.0 * (x * Xd + y * Yd);
      pd = n / r2;
      pdd = (dn * r2 - n * dr2) / (r2 * r2);
    } else
    { psi = d[P_TRAVEL]; pd = 0.0; pdd = 0.0;
    }
    q[0] = x; q[1] = y; q[2] = psi; q[3] = Xd; q[4] = Yd; q[5] = pd; q[6] = Xdd; q[7] = Ydd; q[8] = pdd;
    return 0;
  }
  return turn_sample(d + P_TURN2, tau - d[P_T2], d[P_X1], d[P_Y1], q);
}

/* Trajectory.sample into q from a trajectory's packed bytes at a finite t:
   0, 1 declined (the Python code samples), -1 on an error */
static int
sample_core_ex(PyObject *data, double t, double q[9], int bounded)
{ if ( !PyBytes_CheckExact(data) || PyBytes_GET_SIZE(data) < PACKED_HEAD * (Py_ssize_t)sizeof(double) )
    goto bad;
  const double *d = (const double *)PyBytes_AS_STRING(data);
  /* the count the bytes hold, checked as a double first: converting a NaN
     or a huge count, and npieces * PIECE, would overflow (a count of 2**61
     wrapped to the size of no piece at all) */
  Py_ssize_t room = (PyBytes_GET_SIZE(data) / (Py_ssize_t)sizeof(double) - PACKED_HEAD) / PIECE;
  double dn = d[P_NPIECES];
  if ( !(dn >= 0.0 && dn <= (double)room && dn == floor(dn)) )
    goto bad;
  Py_ssize_t npieces = (Py_ssize_t)dn;
  if ( PyBytes_GET_SIZE(data) != (PACKED_HEAD + npieces * PIECE) * (Py_ssize_t)sizeof(double) )
    goto bad;
  if ( raw_sample(d, npieces, t, q) < 0 )
    return 1;
  for(int i = 0; i < 9; i++)
  { if ( !isfinite(q[i]) )
      return 1;
  }
  if ( t > d[P_T0] )
  { /* within snap of the goal: the goal itself, with zero rates
       (bounded: not where the hypot's lower bound is beyond snap already,
       common/_pymath.h's phx_hypot_low, the same answer) */
    double h, dx = q[0] - d[P_X1], dy = q[1] - d[P_Y1];
    if ( bounded && phx_hypot_low(dx, dy) > d[P_SNAPM] )
      return 0;
    if ( py_hypot(dx, dy, &h) < 0 )
      return -1;
    if ( h <= d[P_SNAPM] && fabs(phx_wrap_finite(q[2] - d[P_P1])) <= d[P_SNAPR] )
    { q[0] = d[P_X1]; q[1] = d[P_Y1]; q[2] = d[P_P1];
      for(int i = 3; i < 9; i++)
	q[i] = 0.0;
    }
  }
  return 0;
bad:
  PyErr_SetString(PyExc_TypeError, "sample: data must be a trajectory's packed bytes");
  return -1;
}

static int
sample_core(PyObject *data, double t, double q[9])
{ return sample_core_ex(data, t, q, 0);
}

static int
sample_core_bounded(PyObject *data, double t, double q[9])
{ return sample_core_ex(data, t, q, 1);
}

/* sample_core for tactical/_fit.c (tactical/_sample_api.h) */
static PhxSampleApi sample_api = { sample_core, sample_core_bounded };

/* sample(data, t) -> 9-tuple or None: guidance.Trajectory.sample */
static PyObject *
sample(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{ (void)self;
  if ( nargs != 2 )
  { PyErr_Format(PyExc_TypeError, "sample takes 2 arguments, got %zd", nargs);
    return NULL;
  }
  double q[9];
  int rc;
  if ( !PyFloat_CheckExact(args[1]) || !isfinite(PyFloat_AS_DOUBLE(args[1])) )
  { if ( !PyBytes_CheckExact(args[0]) )
    { PyErr_SetString(PyExc_TypeError, "sample: data must be a trajectory's packed bytes");
      return NULL;
    }
    Py_RETURN_NONE;
  }
  if ( (rc = sample_core(args[0], PyFloat_AS_DOUBLE(args[1]), q)) < 0 )
    return NULL;
  if ( rc > 0 )
    Py_RETURN_NONE;
  return phx_float_tuple(q, 9);
}


/* ------------------------------------------------------------------ */
/* TacticalNavigator._pose_now, the common case                        */

/* an exact float item of the estimate dict, or NULL (declined) */
static inline PyObject *
float_item(PyObject *d, PyObject *key)
{ PyObject *v = PyDict_GetItemWithError(d, key);
  return v != NULL && PyFloat_CheckExact(v) ? v : NULL;
}

/* _pose_now's common case: 0 with X, Y and the heading (borrowed), 1
   declined (the Python code), -1 on an error */
static int
pose_core(PyObject *e, double t, PyObject *pp, PyObject *cand, PyObject *fixes, double *X, double *Y,
	  PyObject **psi)
{ if ( cand != Py_None || !PyDict_CheckExact(e) || !PyList_CheckExact(fixes) )
    return 1;				/* a candidate: the Python code */
  PyObject *o_et = float_item(e, k_t), *o_psi = float_item(e, k_psi), *o_nfix = float_item(e, k_fixes),
	   *o_X = float_item(e, k_X_hat), *o_Y = float_item(e, k_Y_hat), *o_u = float_item(e, k_u_hat),
	   *o_v = float_item(e, k_v_hat);
  if ( PyErr_Occurred() )
    return -1;
  if ( !o_et || !o_psi || !o_nfix || !o_X || !o_Y || !o_u || !o_v )
    return 1;
  double et = PyFloat_AS_DOUBLE(o_et), psi_e = PyFloat_AS_DOUBLE(o_psi);
  *psi = o_psi;				/* the newest gyro heading: ping or estimate */
  if ( pp != Py_None )
  { if ( !PyTuple_CheckExact(pp) || PyTuple_GET_SIZE(pp) != 2 || !PyFloat_CheckExact(PyTuple_GET_ITEM(pp, 0)) )
      return 1;
    if ( PyFloat_AS_DOUBLE(PyTuple_GET_ITEM(pp, 0)) >= et )
      *psi = PyTuple_GET_ITEM(pp, 1);
  }
  if ( PyFloat_AS_DOUBLE(o_nfix) <= 0.0 && PyList_GET_SIZE(fixes) > 0 )
    return 1;				/* the last fix's position: the Python code */
  if ( !isfinite(psi_e) )
    return 1;
  double dt = t - et;
  if ( !(dt > 0.0) )
    dt = 0.0;
  double c = cos(psi_e), s = sin(psi_e);
  double u = PyFloat_AS_DOUBLE(o_u), v = PyFloat_AS_DOUBLE(o_v);
  *X = PyFloat_AS_DOUBLE(o_X) + (c * u - s * v) * dt;
  *Y = PyFloat_AS_DOUBLE(o_Y) + (s * u + c * v) * dt;
  return 0;
}

/* pose_now(est, t, ping_psi, cand, fixes) -> (X, Y, psi) or None */
static PyObject *
pose_now(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{ (void)self;
  if ( nargs != 5 )
  { PyErr_Format(PyExc_TypeError, "pose_now takes 5 arguments, got %zd", nargs);
    return NULL;
  }
  if ( !PyFloat_CheckExact(args[1]) )
    Py_RETURN_NONE;
  double X, Y;
  PyObject *psi;
  int rc = pose_core(args[0], PyFloat_AS_DOUBLE(args[1]), args[2], args[3], args[4], &X, &Y, &psi);
  if ( rc < 0 )
    return NULL;
  if ( rc > 0 )
    Py_RETURN_NONE;
  PyObject *oX = PyFloat_FromDouble(X), *oY = PyFloat_FromDouble(Y);
  if ( oX == NULL || oY == NULL )
  { Py_XDECREF(oX);
    Py_XDECREF(oY);
    return NULL;
  }
  PyObject *res = PyTuple_Pack(3, oX, oY, psi);
  Py_DECREF(oX);
  Py_DECREF(oY);
  return res;
}


/* ------------------------------------------------------------------ */
/* TacticalNavigator.on_estimate, a tick without events                */

/* the navigator's attributes and the parameters it reads (interned at import) */
static PyObject *a_started, *a_contacts, *a_fault_seen, *a_action, *a_surface_hold, *a_sonar_on_since,
		*a_last_feasible_t, *a_sonar_fault, *a_timer_done, *a_wake_at, *a_depth_reached_sent,
		*a_depth_com, *a_surfaced_sent, *a_tick_fix, *a_manager, *a_target_found_sent, *a_cand,
		*a_est_t_prev, *a_last_fix_t, *a_moved_m, *a_unc_m, *a_ping_psi, *a_seg, *a_initialised,
		*a_fixes_list, *a_p, *a_t, *a_est, *a_have_est, *a_tick_new_track, *a_log_sector,
		*a_lost, *a_event, *a_on_estimate, *k_r, *k_depth, *k_fault,
		*s_sweep, *s_hold, *s_surface, *s_dive, *s_gyro, *s_fix,
		*kw_psi;			/* ("psi",): _event's keyword */

/* The navigator's attributes are read from and written to its instance
   dict (TacticalNavigator defines no descriptor of these names; the dict
   lookup of an interned name is a few tens of instructions, the generic
   attribute protocol several hundred). Each getter: 0 with the value, 1
   when the attribute is missing or not of the type the compiled tick takes
   (it declines), -1 on an error. */

/* an item (borrowed), or NULL: missing (no error set) or an error */
static inline PyObject *
dget(PyObject *d, PyObject *name)
{ return PyDict_GetItemWithError(d, name);
}

#define MISSING() (PyErr_Occurred() ? -1 : 1)

/* an exact float */
static int
get_float(PyObject *d, PyObject *name, double *out)
{ PyObject *v = dget(d, name);
  if ( v == NULL )
    return MISSING();
  if ( !PyFloat_CheckExact(v) )
    return 1;
  *out = PyFloat_AS_DOUBLE(v);
  return 0;
}

/* None (*has = 0) or an exact float */
static int
get_opt_float(PyObject *d, PyObject *name, double *out, int *has)
{ PyObject *v = dget(d, name);
  if ( v == NULL )
    return MISSING();
  *has = 0;
  if ( v == Py_None )
    return 0;
  if ( !PyFloat_CheckExact(v) )
    return 1;
  *out = PyFloat_AS_DOUBLE(v);
  *has = 1;
  return 0;
}

/* a bool */
static int
get_bool(PyObject *d, PyObject *name, int *out)
{ PyObject *v = dget(d, name);
  if ( v == NULL )
    return MISSING();
  if ( v == Py_True )
    *out = 1;
  else if ( v == Py_False )
    *out = 0;
  else
    return 1;
  return 0;
}

/* None (*is_none = 1) or anything else */
static int
get_is_none(PyObject *d, PyObject *name, int *is_none)
{ PyObject *v = dget(d, name);
  if ( v == NULL )
    return MISSING();
  *is_none = v == Py_None;
  return 0;
}

/* any object (borrowed) */
static int
get_obj(PyObject *d, PyObject *name, PyObject **out)
{ *out = dget(d, name);
  return *out == NULL ? MISSING() : 0;
}

static int
set_float(PyObject *d, PyObject *name, double x)
{ PyObject *v = PyFloat_FromDouble(x);
  if ( v == NULL )
    return -1;
  int rc = PyDict_SetItem(d, name, v);
  Py_DECREF(v);
  return rc;
}

#define TRY(expr) do { int rc_ = (expr); if ( rc_ < 0 ) goto error; if ( rc_ > 0 ) goto decline; } while(0)

/* the type in tp's MRO whose dict defines name (borrowed), or NULL: none
   (or an error, set) */
static PyTypeObject *
defining_type(PyTypeObject *tp, PyObject *name)
{ PyObject *mro = tp->tp_mro;
  if ( mro == NULL || !PyTuple_Check(mro) )
    return NULL;
  for(Py_ssize_t i = 0; i < PyTuple_GET_SIZE(mro); i++)
  { PyTypeObject *b = (PyTypeObject *)PyTuple_GET_ITEM(mro, i);
    if ( b->tp_dict != NULL && PyDict_GetItemWithError(b->tp_dict, name) != NULL )
      return b;
    if ( PyErr_Occurred() )
      return NULL;
  }
  return NULL;
}

/* 1 if nav's method name is defined by the class that defines
   on_estimate (TacticalNavigator's own, not a subclass's), 0 if not, -1
   on an error */
static int
own_method(PyObject *nav, PyObject *name)
{ PyTypeObject *m = defining_type(Py_TYPE(nav), name);
  if ( m == NULL )
    return PyErr_Occurred() ? -1 : 0;
  PyTypeObject *o = defining_type(Py_TYPE(nav), a_on_estimate);
  if ( o == NULL )
    return PyErr_Occurred() ? -1 : 0;
  return m == o;
}

/* estimate(nav, est, ping_period_s) -> (head_command, events) or None.

   TacticalNavigator.on_estimate for a tick that produces no event but a
   fix's, and has no candidate to handle: the estimate's fields checked as
   the Python fast check takes them, stored into the navigator's estimate,
   the sonar's health, the tick's fix taken (in "hold" its "fix" event,
   made by TacticalNavigator._event, called back where the Python code
   calls it; events is [] or that one event), the position uncertainty
   (TacticalParams.unc_*), the heading expected at the next ping ("gyro"
   tracking) and the sonar manager's update (eq 21), the new sector's
   record (TacticalNavigator._log_sector, called back) and the head
   command.  Everything that would make another event (the first tick, a
   contact, a new fault, the sonar's silence, the timer, depth reached,
   surfaced, a track started again after a loss, the target found or
   lost), a field the Python code would convert or refuse, a candidate, an
   _event of a subclass's or the instance's (in "hold" with a fix), or a
   value of another type than the Python code leaves there is decided
   first, before anything changes: the call then returns None and the
   Python code does the whole tick. */
static PyObject *
estimate(PyObject *self_, PyObject *const *args, Py_ssize_t nargs)
{ (void)self_;
  if ( nargs != 3 || !PyFloat_CheckExact(args[2]) )
  { PyErr_SetString(PyExc_TypeError, "estimate(nav, est, ping_period_s: float)");
    return NULL;
  }
  PyObject *nav = args[0], *est = args[1];
  double ping_period = PyFloat_AS_DOUBLE(args[2]);
  PyObject *nd = NULL, *nfix_o = NULL, *res = NULL, *held_man = NULL, *held_t = NULL;
  PyObject *held_fix = NULL, *ev = NULL;	/* the tick's fix (held), its event */
  int held_est = 0;			/* f[], o_u, o_v and fault held */
  /* borrowed from the navigator's dict (nd, held for the call) or from est */
  PyObject *o_t, *fault_seen, *action, *man_o, *p, *e, *pp, *contacts, *fixes, *seg, *o_init;
  if ( !PyDict_CheckExact(est) )
    Py_RETURN_NONE;

  /* the estimate's fields: six exact floats whose sum is finite, u_hat and
     v_hat finite floats, fixes an int or a finite float, fault a str */
  PyObject *f[6], *o_u, *o_v, *o_nfix, *fault;
  PyObject *keys[6] = {k_t, k_X_hat, k_Y_hat, k_psi, k_r, k_depth};
  for(int i = 0; i < 6; i++)
  { f[i] = PyDict_GetItemWithError(est, keys[i]);
    if ( f[i] == NULL || !PyFloat_CheckExact(f[i]) )
      goto decline_or_error;
  }
  double et = PyFloat_AS_DOUBLE(f[0]), X_hat = PyFloat_AS_DOUBLE(f[1]), Y_hat = PyFloat_AS_DOUBLE(f[2]),
	 psi_e = PyFloat_AS_DOUBLE(f[3]), r_e = PyFloat_AS_DOUBLE(f[4]), depth = PyFloat_AS_DOUBLE(f[5]);
  if ( !isfinite(et + X_hat + Y_hat + psi_e + r_e + depth) )
    goto decline;
  if ( (o_u = PyDict_GetItemWithError(est, k_u_hat)) == NULL ||
       (o_v = PyDict_GetItemWithError(est, k_v_hat)) == NULL ||
       (o_nfix = PyDict_GetItemWithError(est, k_fixes)) == NULL ||
       (fault = PyDict_GetItemWithError(est, k_fault)) == NULL )
    goto decline_or_error;
  if ( !PyFloat_CheckExact(o_u) || !PyFloat_CheckExact(o_v) || !PyUnicode_CheckExact(fault) )
    goto decline;
  double u = PyFloat_AS_DOUBLE(o_u), v = PyFloat_AS_DOUBLE(o_v), nfix;
  if ( u - u != 0.0 || v - v != 0.0 )
    goto decline;
  if ( PyLong_CheckExact(o_nfix) )
  { nfix = PyLong_AsDouble(o_nfix);	/* float(nfix) */
    if ( nfix == -1.0 && PyErr_Occurred() )
    { PyErr_Clear();
      goto decline;
    }
    if ( (nfix_o = PyFloat_FromDouble(nfix)) == NULL )
      goto error;
  } else if ( PyFloat_CheckExact(o_nfix) && isfinite(PyFloat_AS_DOUBLE(o_nfix)) )
  { nfix = PyFloat_AS_DOUBLE(o_nfix);
    Py_INCREF(o_nfix);
    nfix_o = o_nfix;
  } else
    goto decline;
  /* held: seg.initialised and the dict stores below may run Python code,
     which may change est */
  for(int i = 0; i < 6; i++)
    Py_INCREF(f[i]);
  Py_INCREF(o_u);
  Py_INCREF(o_v);
  Py_INCREF(fault);
  held_est = 1;

  /* the navigator's state: what decides that no event comes */
  if ( (nd = PyObject_GenericGetDict(nav, NULL)) == NULL )
    goto error;
  if ( !PyDict_CheckExact(nd) )
    goto decline;
  int started;
  TRY(get_bool(nd, a_started, &started));
  if ( !started )
    goto decline;				/* the "started" event */
  TRY(get_obj(nd, a_contacts, &contacts));
  if ( !PyList_CheckExact(contacts) || PyList_GET_SIZE(contacts) != 0 )
    goto decline;				/* contact events */
  TRY(get_obj(nd, a_fault_seen, &fault_seen));
  if ( !PyUnicode_CheckExact(fault_seen) )
    goto decline;			/* its != could run Python code: the borrowed fields above */
  if ( PyUnicode_GET_LENGTH(fault) != 0 && PyUnicode_Compare(fault, fault_seen) != 0 )
    goto decline;				/* a fault event */
  TRY(get_obj(nd, a_t, &o_t));
  if ( !PyFloat_CheckExact(o_t) )
    goto decline;
  Py_INCREF(o_t);			/* held: the dict's own reference is replaced below */
  held_t = o_t;
  double t = PyFloat_AS_DOUBLE(o_t);
  TRY(get_obj(nd, a_p, &p));
  TRY(get_obj(nd, a_manager, &man_o));
  if ( Py_TYPE(man_o) != &ManagerType || ((Manager *)man_o)->p != p || !((Manager *)man_o)->has_tick_params )
    goto decline;				/* the parameters below are the manager's copy of p's */
  Manager *man = (Manager *)man_o;
  Py_INCREF(man_o);			/* held: the sector's record calls back into Python */
  held_man = man_o;
  TRY(get_obj(nd, a_action, &action));
  if ( !PyUnicode_CheckExact(action) )
    goto decline;
  int is_sweep = PyUnicode_Compare(action, s_sweep) == 0, is_hold = PyUnicode_Compare(action, s_hold) == 0,
      is_surface = PyUnicode_Compare(action, s_surface) == 0, is_dive = PyUnicode_Compare(action, s_dive) == 0;
  int surface_hold, on;
  TRY(get_bool(nd, a_surface_hold, &surface_hold));
  on = is_sweep || is_hold || (is_surface && surface_hold);		/* the sonar_on property */
  double on_since = 0.0, feasible_t;
  int has_on_since = 0, sonar_fault, quiet_ok = 1;
  if ( on )
  { TRY(get_opt_float(nd, a_sonar_on_since, &on_since, &has_on_since));
    if ( !has_on_since )
      on_since = t;
    TRY(get_float(nd, a_last_feasible_t, &feasible_t));
    TRY(get_bool(nd, a_sonar_fault, &sonar_fault));
    double quiet_since = feasible_t > on_since ? feasible_t : on_since;
    if ( t - quiet_since > man->silence )
    { if ( !sonar_fault )
	goto decline;				/* the sonar's silence: a fault event */
      quiet_ok = 0;
    }
  }
  int timer_done;
  TRY(get_bool(nd, a_timer_done, &timer_done));
  if ( !timer_done )
  { double wake_at;
    TRY(get_float(nd, a_wake_at, &wake_at));
    if ( t >= wake_at )
      goto decline;				/* the timer event */
  }
  if ( is_dive )
  { int sent;
    double depth_com;
    TRY(get_bool(nd, a_depth_reached_sent, &sent));
    TRY(get_float(nd, a_depth_com, &depth_com));
    if ( !sent && fabs(depth - depth_com) < man->depth_tol )
      goto decline;				/* depth_reached */
  }
  if ( is_surface )
  { int sent;
    TRY(get_bool(nd, a_surfaced_sent, &sent));
    if ( !sent && depth < man->surface_tol )
      goto decline;				/* surfaced */
  }
  /* the tick's fix (TacticalNavigator._nav_reply set it): taken below, and
     in "hold" its event made from fix[0] and fix[3] */
  PyObject *fix;
  TRY(get_obj(nd, a_tick_fix, &fix));
  if ( fix != Py_None )
  { int new_track, lost;
    TRY(get_bool(nd, a_tick_new_track, &new_track));
    if ( new_track )
    { TRY(get_bool(nd, a_lost, &lost));
      if ( lost )
	goto decline;				/* the reacquired event */
    }
    if ( is_hold && !(PyTuple_CheckExact(fix) && PyTuple_GET_SIZE(fix) >= 4) )
      goto decline;				/* the Python code's indexing of another object */
    if ( is_hold )
    { /* the fix event: an _event of the instance's or a subclass's may
	 change what the Python code reads after it */
      int own;
      if ( dget(nd, a_event) != NULL )
	goto decline;
      if ( PyErr_Occurred() || (own = own_method(nav, a_event)) < 0 )
	goto error;
      if ( !own )
	goto decline;
    }
    Py_INCREF(fix);			/* held: the dict's reference is replaced below */
    held_fix = fix;
  }
  int none;
  TRY(get_is_none(nd, a_cand, &none));
  if ( !none )
    goto decline;				/* a candidate: its timeout, the aim at it */
  if ( is_sweep && man->tracking )
  { int sent;
    TRY(get_bool(nd, a_target_found_sent, &sent));
    if ( !sent )
      goto decline;				/* target_found */
  }
  /* the target lost (SonarManager.update's clock, as it will run) */
  if ( on && man->tracking )
  { double track_t = man->mode == M_OFF ? t : man->track_t;
    if ( t - track_t > man->reacquire )
      goto decline;
  }
  /* the position uncertainty since the last fix (TacticalParams.unc_*) */
  double t_prev, last_fix_t, moved;
  int has_t_prev, has_last_fix;
  TRY(get_opt_float(nd, a_est_t_prev, &t_prev, &has_t_prev));
  TRY(get_opt_float(nd, a_last_fix_t, &last_fix_t, &has_last_fix));
  TRY(get_float(nd, a_moved_m, &moved));
  int moved_changed = has_t_prev && t > t_prev;
  if ( moved_changed )
  { double h;
    if ( py_hypot(u, v, &h) < 0 )
      goto error;
    moved += h * (t - t_prev);
  }
  double since = has_last_fix ? t - last_fix_t : 0.0;
  double unc = man->unc_fix + man->unc_rate * (since > 0.0 ? since : 0.0) + man->unc_per * moved;
  /* where the sector is aimed from */
  double X = X_hat, Y = Y_hat, psi = psi_e;
  if ( man->gyro )
  { /* TacticalNavigator._pose_now (no candidate) with the new estimate */
    TRY(get_obj(nd, a_ping_psi, &pp));
    TRY(get_obj(nd, a_fixes_list, &fixes));
    if ( !PyList_CheckExact(fixes) )
      goto decline;
    if ( nfix <= 0.0 && PyList_GET_SIZE(fixes) > 0 )
      goto decline;				/* the last fix's position: the Python code */
    double pp_t = 0.0, pp_psi = 0.0;
    int has_pp = pp != Py_None;
    if ( has_pp )
    { if ( !PyTuple_CheckExact(pp) || PyTuple_GET_SIZE(pp) != 2 || !PyFloat_CheckExact(PyTuple_GET_ITEM(pp, 0))
	   || !PyFloat_CheckExact(PyTuple_GET_ITEM(pp, 1)) )
	goto decline;
      pp_t = PyFloat_AS_DOUBLE(PyTuple_GET_ITEM(pp, 0));
      pp_psi = PyFloat_AS_DOUBLE(PyTuple_GET_ITEM(pp, 1));
    }
    double psi_g = has_pp && pp_t >= et ? pp_psi : psi_e;
    double dt = t - et;
    if ( !(dt > 0.0) )
      dt = 0.0;
    double c = cos(psi_e), s = sin(psi_e);
    X = X_hat + (c * u - s * v) * dt;
    Y = Y_hat + (s * u + c * v) * dt;
    /* the heading at the next ping: the newest one advanced by the yaw rate */
    double t_ref = has_pp && pp_psi == psi_g ? pp_t : et;
    double dt2 = t + ping_period - t_ref;
    double a = psi_g + r_e * (dt2 > 0.0 ? dt2 : 0.0);
    if ( !isfinite(a) )
      goto decline;				/* phx_wrap_pi's math.fmod would raise */
    psi = phx_wrap_finite(a);
  }
  int initialised;
  TRY(get_obj(nd, a_seg, &seg));
  if ( (o_init = PyObject_GetAttr(seg, a_initialised)) == NULL )
    goto error;
  initialised = o_init == Py_True ? 1 : o_init == Py_False ? 0 : -1;
  Py_DECREF(o_init);
  if ( initialised < 0 )
    goto decline;
  TRY(get_obj(nd, a_est, &e));
  if ( !PyDict_CheckExact(e) )
    goto decline;

  /* no event: the tick, as the Python code does it */
  if ( PyDict_SetItem(e, k_t, f[0]) < 0 || PyDict_SetItem(e, k_X_hat, f[1]) < 0 ||
       PyDict_SetItem(e, k_Y_hat, f[2]) < 0 || PyDict_SetItem(e, k_psi, f[3]) < 0 ||
       PyDict_SetItem(e, k_r, f[4]) < 0 || PyDict_SetItem(e, k_depth, f[5]) < 0 ||
       PyDict_SetItem(e, k_u_hat, o_u) < 0 || PyDict_SetItem(e, k_v_hat, o_v) < 0 ||
       PyDict_SetItem(e, k_fixes, nfix_o) < 0 || PyDict_SetItem(e, k_fault, fault) < 0 ||
       PyDict_SetItem(nd, a_have_est, Py_True) < 0 || PyDict_SetItem(nd, a_fault_seen, fault) < 0 )
    goto error;
  if ( on )
  { if ( !has_on_since && PyDict_SetItem(nd, a_sonar_on_since, o_t) < 0 )
      goto error;
    if ( quiet_ok && PyDict_SetItem(nd, a_sonar_fault, Py_False) < 0 )
      goto error;
  } else if ( PyDict_SetItem(nd, a_sonar_on_since, Py_None) < 0 ||
	      PyDict_SetItem(nd, a_sonar_fault, Py_False) < 0 )
    goto error;
  if ( held_fix != NULL )
  { /* the fix taken; in "hold": self._event("fix", fix[0], psi=fix[3]) */
    if ( PyDict_SetItem(nd, a_tick_fix, Py_None) < 0 )
      goto error;
    if ( is_hold )
    { PyObject *cargs[4] = {nav, s_fix, PyTuple_GET_ITEM(held_fix, 0), PyTuple_GET_ITEM(held_fix, 3)};
      if ( (ev = PyObject_VectorcallMethod(a_event, cargs, 3 | PY_VECTORCALL_ARGUMENTS_OFFSET, kw_psi)) == NULL )
	goto error;
    }
  }
  if ( PyDict_SetItem(nd, a_tick_new_track, Py_False) < 0 ||
       (moved_changed && set_float(nd, a_moved_m, moved) < 0) ||
       PyDict_SetItem(nd, a_est_t_prev, o_t) < 0 || set_float(nd, a_unc_m, unc) < 0 )
    goto error;
  int old_mode = man->mode;
  double old_c = man->center_rad, old_w = man->width_rad;
  if ( !on )
  { if ( man->mode != M_OFF )
      set_mode(man, M_OFF);
  } else if ( update_on(man, t, initialised, X, Y, psi, unc, 0) < 0 )
    goto error;
  if ( man->mode == M_SECTOR && (old_mode != M_SECTOR || man->center_rad != old_c || man->width_rad != old_w) )
  { /* a new sector command: its record (TacticalNavigator._log_sector) */
    PyObject *pv = PyFloat_FromDouble(psi);
    if ( pv == NULL )
      goto error;
    PyObject *cargs[3] = {nav, o_t, pv};
    PyObject *r = PyObject_VectorcallMethod(a_log_sector, cargs, 3 | PY_VECTORCALL_ARGUMENTS_OFFSET, NULL);
    Py_DECREF(pv);
    if ( r == NULL )
      goto error;
    Py_DECREF(r);
  }
  PyObject *head = Manager_head_command(man, NULL);
  if ( head == NULL )
    goto error;
  PyObject *events = PyList_New(ev != NULL ? 1 : 0);
  if ( events == NULL )
  { Py_DECREF(head);
    goto error;
  }
  if ( ev != NULL )
  { PyList_SET_ITEM(events, 0, ev);	/* the list takes the reference */
    ev = NULL;
  }
  res = PyTuple_Pack(2, head, events);
  Py_DECREF(head);
  Py_DECREF(events);
  goto done;

decline_or_error:
  if ( PyErr_Occurred() )
    goto error;
decline:
  res = Py_None;
  Py_INCREF(res);
  goto done;
error:
  res = NULL;
done:
  if ( held_est )
  { for(int i = 0; i < 6; i++)
      Py_DECREF(f[i]);
    Py_DECREF(o_u);
    Py_DECREF(o_v);
    Py_DECREF(fault);
  }
  Py_XDECREF(held_t);
  Py_XDECREF(held_man);
  Py_XDECREF(held_fix);
  Py_XDECREF(ev);
  Py_XDECREF(nd);
  Py_XDECREF(nfix_o);
  return res;
}

/* ------------------------------------------------------------------ */
/* TacticalNavigator.on_sonar, a tick whose pings are all valid         */

static PyObject *a_last_ping_t, *a_ping_dt, *a_pings_since_fix, *a_counters, *a_traj, *a_X_com, *a_Y_com,
		*a_psi_com, *a_goal, *a_t0, *a_duration, *a_packed, *a_guided, *a_nav_reply, *a_on_segment,
		*a_end_pass, *a_add, *a_append, *k_pings, *k_ignored, *k_ping_t, *k_ping_bearing, *k_ping_range,
		*k_ping_psi, *s_depth, *nav_template, *a_seg_log, *a_sector_log, *a_confirm_detections;

/* the nav message's keys, in the order of TacticalNavigator._nav_reply's */
enum
{ N_T, N_MODE, N_XC, N_YC, N_PSIC, N_DEPTHC, N_XD, N_YD, N_PSID, N_XDD, N_YDD, N_PSIDD, N_FIX, N_FIXT, N_FIXX,
  N_FIXY, N_FIXVAR, N_KEYS
};
static const char *nav_keys[N_KEYS] =
{ "t", "mode", "X_com", "Y_com", "psi_com", "depth_com", "Xdot_com", "Ydot_com", "psidot_com", "Xddot_com",
  "Yddot_com", "psiddot_com", "fix", "fix_t", "fix_X", "fix_Y", "fix_var" };
static PyObject *nav_key[N_KEYS];

/* dict[key] += 1 for an int below 2**62 (else 1: declined before anything changed) */
static int
incr(PyObject *d, PyObject *key)
{ PyObject *v = dget(d, key);
  if ( v == NULL )
    return MISSING();
  int overflow;
  long long n = PyLong_AsLongLongAndOverflow(v, &overflow);
  if ( n == -1 && PyErr_Occurred() )
    return -1;
  PyObject *w;
  if ( overflow || n == LLONG_MAX )	/* a callback made it huge: Python's + 1 */
  { PyObject *one = PyLong_FromLong(1);
    if ( one == NULL )
      return -1;
    w = PyNumber_Add(v, one);
    Py_DECREF(one);
  } else
    w = PyLong_FromLongLong(n + 1);
  if ( w == NULL )
    return -1;
  int rc = PyDict_SetItem(d, key, w);
  Py_DECREF(w);
  return rc;
}

/* an exact int below 2**62 */
static int
small_int(PyObject *d, PyObject *key)
{ PyObject *v = dget(d, key);
  if ( v == NULL )
    return MISSING();
  if ( !PyLong_CheckExact(v) )
    return 1;
  int overflow;
  long long n = PyLong_AsLongLongAndOverflow(v, &overflow);
  if ( overflow || n > (1LL << 62) || n < -(1LL << 62) )
    return 1;
  return 0;
}

/* obj.name(args...) */
static PyObject *
call_method(PyObject *name, PyObject *obj, PyObject *a1, PyObject *a2, PyObject *a3, PyObject *a4)
{ PyObject *args[5] = {obj, a1, a2, a3, a4};
  size_t n = a1 == NULL ? 1 : a2 == NULL ? 2 : a3 == NULL ? 3 : a4 == NULL ? 4 : 5;
  return PyObject_VectorcallMethod(name, args, n | PY_VECTORCALL_ARGUMENTS_OFFSET, NULL);
}

/* ------------------------------------------------------------------ */
/* tactical.segmentation.Segmenter.add: the common pings              */

/* The slots read and written, of a Segmenter and of its Segment */
enum
{ SG_INITIALISED, SG_R_BAR, SG_DR, SG_R_MAX, SG_RAW, SG_CAND, SG_CAND_MEAS, SG_CAND_OK, SG_R_NEW, SG_REPLACED,
  SG_N_MIN, SG_SEG, SG_K, SG_STORE_MAX, SG_NSLOT,
  SE_PINGS = 0, SE_MEASURED, SE_N, SE_N_REPLACED, SE_NSLOT
};
static const char *const SG_SLOT[SG_NSLOT] =
{ "initialised", "r_bar", "dr", "r_max", "_raw", "_cand", "_cand_meas", "_cand_ok", "_r_new", "replaced",
  "n_min", "_seg", "_k", "store_max" };
static const char *const SE_SLOT[SE_NSLOT] = { "pings", "measured", "n", "n_replaced" };

/* a class whose instances' slots are read at their offsets: the class, its
   version tag when it was learned (0: not learned, or not learnable), the
   slots' offsets */
typedef struct
{ PyTypeObject *tp;			/* a strong reference, or NULL */
  unsigned int tag;
  Py_ssize_t off[SG_NSLOT];
} SlotClass;

static SlotClass sg_class, se_class;
static PyObject *deque_type;		/* collections.deque */
static PyObject *a_deque_append;	/* "append" */

/* the methods of Segmenter that the compiled add stands for (add, and
   _join, which add calls for a joining ping): as registered */
#define SG_NMETH 2
static const char *const SG_METH[SG_NMETH] = { "add", "_join" };
static PyObject *sg_meth[SG_NMETH];	/* strong references, or NULL */

/* learn cl's slots (names[0..n)) for cl->tp as it is now: each one a
   T_OBJECT_EX member of the class itself, the instances without a dict,
   and the attributes meth[0..nm) still want[0..nm); 1 learned, 0 not */
static int
slots_learn(SlotClass *cl, const char *const *names, int n, const char *const *meth, PyObject *const *want, int nm)
{ PyTypeObject *tp = cl->tp;
  cl->tag = 0;
  if ( tp == NULL || tp->tp_dictoffset != 0 || tp->tp_getattro != PyObject_GenericGetAttr ||
       tp->tp_setattro != PyObject_GenericSetAttr )
    return 0;
  for(int i = 0; i < n; i++)
  { PyObject *name = PyUnicode_InternFromString(names[i]);
    if ( name == NULL )
    { PyErr_Clear();
      return 0;
    }
    PyObject *d = _PyType_Lookup(tp, name);	/* borrowed; assigns a version tag */
    Py_DECREF(name);
    if ( d == NULL || !Py_IS_TYPE(d, &PyMemberDescr_Type) || PyDescr_TYPE(d) != tp ||
	 ((PyMemberDescrObject *)d)->d_member->type != T_OBJECT_EX ||
	 (((PyMemberDescrObject *)d)->d_member->flags & READONLY) )
      return 0;
    cl->off[i] = ((PyMemberDescrObject *)d)->d_member->offset;
  }
  for(int i = 0; i < nm; i++)
  { PyObject *name = PyUnicode_InternFromString(meth[i]);
    if ( name == NULL )
    { PyErr_Clear();
      return 0;
    }
    PyObject *d = _PyType_Lookup(tp, name);
    Py_DECREF(name);
    if ( d == NULL || d != want[i] )
      return 0;
  }
  if ( !PyType_HasFeature(tp, Py_TPFLAGS_VALID_VERSION_TAG) || tp->tp_version_tag == 0 )
    return 0;
  cl->tag = tp->tp_version_tag;
  return 1;
}

/* o is an instance of cl's class as learned (learning it again when the
   class changed since) */
static int
slots_ok(SlotClass *cl, PyObject *o, const char *const *names, int n, const char *const *meth, PyObject *const *want,
	 int nm)
{ PyTypeObject *tp = Py_TYPE(o);
  if ( tp != cl->tp )
    return 0;
  if ( cl->tag != 0 && tp->tp_version_tag == cl->tag && PyType_HasFeature(tp, Py_TPFLAGS_VALID_VERSION_TAG) )
    return 1;
  return slots_learn(cl, names, n, meth, want, nm);
}

/* the slot's value (borrowed; NULL when unset) */
static inline PyObject *
slot(PyObject *o, const SlotClass *cl, int i)
{ return *(PyObject **)((char *)o + cl->off[i]);
}

/* the slot set to v (a new reference, stolen); the old value goes to
   *old (decref'ed by the caller once everything is written) */
static inline void
slot_put(PyObject *o, const SlotClass *cl, int i, PyObject *v, PyObject **old)
{ PyObject **p = (PyObject **)((char *)o + cl->off[i]);
  *old = *p;
  *p = v;
}

/* an exact int in [0, 2**40] (a count) */
static int
count_of(PyObject *o, long *out)
{ if ( o == NULL || !PyLong_CheckExact(o) )
    return 0;
  int ov = 0;
  long v = PyLong_AsLongAndOverflow(o, &ov);
  if ( ov || v < 0 || v > (1L << 40) )
  { PyErr_Clear();
    return 0;
  }
  *out = v;
  return 1;
}

/* _tact.segmenter(Segmenter, Segmenter.add, Segment): the classes whose
   add seg_add compiles (tactical/compiled.py, at import) */
static PyObject *
py_segmenter(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{ (void)self;
  if ( nargs != 3 || !PyType_Check(args[0]) || !PyType_Check(args[2]) )
  { PyErr_SetString(PyExc_TypeError, "segmenter(Segmenter, add, Segment)");
    return NULL;
  }
  if ( deque_type == NULL )
  { PyObject *col = PyImport_ImportModule("collections");
    if ( col == NULL )
      return NULL;
    deque_type = PyObject_GetAttrString(col, "deque");
    Py_DECREF(col);
    if ( deque_type == NULL || (a_deque_append = PyUnicode_InternFromString("append")) == NULL )
      return NULL;
  }
  Py_XSETREF(sg_class.tp, (PyTypeObject *)Py_NewRef(args[0]));
  Py_XSETREF(se_class.tp, (PyTypeObject *)Py_NewRef(args[2]));
  /* add as given, _join as the class has it now */
  PyObject *join_name = PyUnicode_InternFromString(SG_METH[1]);
  if ( join_name == NULL )
    return NULL;
  PyObject *join = _PyType_Lookup(sg_class.tp, join_name);
  Py_DECREF(join_name);
  Py_XSETREF(sg_meth[0], Py_NewRef(args[1]));
  Py_XSETREF(sg_meth[1], Py_XNewRef(join));
  int ok = join != NULL && slots_learn(&sg_class, SG_SLOT, SG_NSLOT, SG_METH, sg_meth, SG_NMETH) &&
	   slots_learn(&se_class, SE_SLOT, SE_NSLOT, NULL, NULL, 0);
  return PyBool_FromLong(ok);
}

/* Segmenter.add(t, b, r, psi) for the pings that close no segment, as
   the Python does it: an initialised segmenter, a ping that joins the
   segment (a feasible return within dr of r_bar, or an infeasible one
   taken at r_bar), opens a candidate, or adds to the open candidate
   without confirming it. 0 done (add's None), 1 declined (nothing
   changed: the Python add runs: not initialised, a false alarm absorbed,
   a segment closed, a class or a slot not as learned), -1 on an error.
   t, b, r, psi are exact floats. */
static int
seg_add(PyObject *sg, PyObject *ot, PyObject *ob, PyObject *orng, PyObject *opsi)
{ if ( sg_meth[0] == NULL || !slots_ok(&sg_class, sg, SG_SLOT, SG_NSLOT, SG_METH, sg_meth, SG_NMETH) )
    return 1;
  PyObject *v[SG_NSLOT];
  for(int i = 0; i < SG_NSLOT; i++)
    if ( (v[i] = slot(sg, &sg_class, i)) == NULL )
      return 1;
  double dr, r_max, r_bar, r_new = 0.0;
  long cand_ok = 0, replaced, n_min, k, store_max;
  PyObject *cand = v[SG_CAND], *seg = v[SG_SEG], *raw = v[SG_RAW];
  if ( v[SG_INITIALISED] != Py_True || !PyFloat_CheckExact(v[SG_R_BAR]) || !PyFloat_CheckExact(v[SG_DR]) ||
       !PyFloat_CheckExact(v[SG_R_MAX]) || !Py_IS_TYPE(raw, (PyTypeObject *)deque_type) ||
       !count_of(v[SG_REPLACED], &replaced) || !count_of(v[SG_N_MIN], &n_min) || !count_of(v[SG_K], &k) ||
       !count_of(v[SG_STORE_MAX], &store_max) || !slots_ok(&se_class, seg, SE_SLOT, SE_NSLOT, NULL, NULL, 0) )
    return 1;
  if ( cand != Py_None && (!PyList_CheckExact(cand) || !PyList_CheckExact(v[SG_CAND_MEAS]) ||
			   !count_of(v[SG_CAND_OK], &cand_ok) || !PyFloat_CheckExact(v[SG_R_NEW])) )
    return 1;
  PyObject *sv[SE_NSLOT];
  for(int i = 0; i < SE_NSLOT; i++)
    if ( (sv[i] = slot(seg, &se_class, i)) == NULL )
      return 1;
  long seg_n, seg_rep;
  if ( !PyList_CheckExact(sv[SE_PINGS]) || !PyList_CheckExact(sv[SE_MEASURED]) || !count_of(sv[SE_N], &seg_n) ||
       !count_of(sv[SE_N_REPLACED], &seg_rep) )
    return 1;
  dr = PyFloat_AS_DOUBLE(v[SG_DR]);
  r_max = PyFloat_AS_DOUBLE(v[SG_R_MAX]);
  r_bar = PyFloat_AS_DOUBLE(v[SG_R_BAR]);
  if ( cand != Py_None )
    r_new = PyFloat_AS_DOUBLE(v[SG_R_NEW]);
  double rng = PyFloat_AS_DOUBLE(orng);
  int ok = 0.0 < rng && rng <= r_max;
  /* which path, before anything changes */
  enum { P_CAND_FILL, P_JOIN, P_OPEN, P_CAND_ADD } path;
  PyObject *orr = orng;			/* the pixel's range: the measured one or r_bar */
  if ( !ok && cand != Py_None )
    path = P_CAND_FILL;
  else
  { if ( !ok )
    { orr = v[SG_R_BAR];
      rng = r_bar;
    }
    if ( cand == Py_None )
      path = fabs(rng - r_bar) <= dr ? P_JOIN : P_OPEN;
    else if ( fabs(rng - r_new) <= dr && cand_ok + 1 <= n_min )
      path = P_CAND_ADD;
    else
      return 1;				/* a segment closed, or a false alarm absorbed: the Python */
  }
  /* the ring's oldest ping, which the append may drop: one whose release
     runs no Python code (the Python add reads the state after it) */
  Py_ssize_t nraw = PyObject_Size(raw);
  if ( nraw > 0 )
  { PyObject *first = PySequence_GetItem(raw, 0);
    int plain = first != NULL && PyTuple_CheckExact(first);
    for(Py_ssize_t i = 0; plain && i < PyTuple_GET_SIZE(first); i++)
      plain = PyFloat_CheckExact(PyTuple_GET_ITEM(first, i));
    Py_XDECREF(first);			/* the ring holds it */
    if ( !plain )
    { PyErr_Clear();
      return 1;
    }
  } else if ( nraw < 0 )
  { PyErr_Clear();
    return 1;
  }
  /* the new objects first, then the writes. An allocation may start a
     collection, whose finalizers run Python code: the objects read are
     held until the end (the candidate's only with one: P_OPEN replaces
     them). The old values are exact ints and floats, released at the end,
     but for P_OPEN's, released in the Python's order. */
  PyObject *held[8] = { raw, cand, cand != Py_None ? v[SG_CAND_MEAS] : Py_None, cand != Py_None ? v[SG_R_NEW] : Py_None,
			v[SG_R_BAR], seg, sv[SE_PINGS], sv[SE_MEASURED] };
  for(int i = 0; i < 8; i++)
    Py_INCREF(held[i]);
  PyObject *raw_ping = PyTuple_Pack(4, ot, ob, orng, opsi), *ping = NULL, *n1 = NULL, *n2 = NULL, *n3 = NULL,
	   *n4 = NULL, *old[6] = {NULL, NULL, NULL, NULL, NULL, NULL};
  int rc = -1;
  if ( raw_ping == NULL )
    goto out;
  PyObject *r = PyObject_CallMethodOneArg(raw, a_deque_append, raw_ping);	/* self._raw.append(ping) */
  if ( r == NULL )
    goto out;
  Py_DECREF(r);
  switch ( path )
  { case P_CAND_FILL:			/* an infeasible return while a candidate is examined */
      if ( (n1 = PyLong_FromLong(replaced + 1)) == NULL ||
	   (ping = PyTuple_Pack(4, ot, ob, v[SG_R_NEW], opsi)) == NULL )
	goto out;
      slot_put(sg, &sg_class, SG_REPLACED, n1, &old[0]);
      n1 = NULL;
      if ( PyList_Append(cand, ping) < 0 || PyList_Append(v[SG_CAND_MEAS], Py_False) < 0 )
	goto out;
      break;
    case P_JOIN:			/* Segmenter._join */
    { if ( !ok )
      { if ( (n1 = PyLong_FromLong(replaced + 1)) == NULL ||
	     (ping = PyTuple_Pack(4, ot, ob, orr, opsi)) == NULL )
	  goto out;
      } else
	ping = Py_NewRef(raw_ping);
      if ( (n2 = PyLong_FromLong(seg_n + 1)) == NULL )
	goto out;
      if ( ok )
      { if ( (n3 = PyLong_FromLong(k + 1)) == NULL ||
	     (n4 = PyFloat_FromDouble(r_bar + (rng - r_bar) / (double)(k + 1))) == NULL )
	  goto out;
      } else if ( (n3 = PyLong_FromLong(seg_rep + 1)) == NULL )
	goto out;
      if ( n1 != NULL )
      { slot_put(sg, &sg_class, SG_REPLACED, n1, &old[0]);
	n1 = NULL;
      }
      if ( seg_n < store_max &&
	   (PyList_Append(sv[SE_PINGS], ping) < 0 || PyList_Append(sv[SE_MEASURED], ok ? Py_True : Py_False) < 0) )
	goto out;
      slot_put(seg, &se_class, SE_N, n2, &old[1]);
      n2 = NULL;
      if ( ok )
      { slot_put(sg, &sg_class, SG_K, n3, &old[2]);
	slot_put(sg, &sg_class, SG_R_BAR, n4, &old[3]);
	n3 = n4 = NULL;
      } else
      { slot_put(seg, &se_class, SE_N_REPLACED, n3, &old[2]);
	n3 = NULL;
      }
      break;
    }
    case P_OPEN:			/* a return that opens a candidate */
    { PyObject *cl = NULL, *ml = NULL;
      if ( !ok && (n1 = PyLong_FromLong(replaced + 1)) == NULL )
	goto out;
      ping = ok ? Py_NewRef(raw_ping) : PyTuple_Pack(4, ot, ob, orr, opsi);
      if ( ping == NULL || (cl = PyList_New(1)) == NULL || (ml = PyList_New(1)) == NULL )
      { Py_XDECREF(cl);
	goto out;
      }
      PyList_SET_ITEM(cl, 0, Py_NewRef(ping));
      PyList_SET_ITEM(ml, 0, Py_NewRef(Py_True));
      if ( n1 != NULL )
      { slot_put(sg, &sg_class, SG_REPLACED, n1, &old[0]);
	n1 = NULL;
      }
      /* orr is held (raw's or r_bar's); each old value, of any type,
	 released as the Python's assignment releases it */
      slot_put(sg, &sg_class, SG_CAND, cl, &old[1]);
      Py_CLEAR(old[1]);
      slot_put(sg, &sg_class, SG_CAND_OK, Py_NewRef(one_int), &old[2]);
      Py_CLEAR(old[2]);
      slot_put(sg, &sg_class, SG_CAND_MEAS, ml, &old[3]);
      Py_CLEAR(old[3]);
      slot_put(sg, &sg_class, SG_R_NEW, Py_NewRef(orr), &old[4]);
      Py_CLEAR(old[4]);
      break;
    }
    case P_CAND_ADD:			/* a return that agrees with the candidate, not yet confirming it */
      if ( (n2 = PyLong_FromLong(cand_ok + 1)) == NULL ||
	   (n4 = PyFloat_FromDouble(r_new + (rng - r_new) / (double)(cand_ok + 1))) == NULL )
	goto out;
      if ( PyList_Append(cand, raw_ping) < 0 || PyList_Append(v[SG_CAND_MEAS], Py_True) < 0 )
	goto out;
      slot_put(sg, &sg_class, SG_CAND_OK, n2, &old[0]);
      slot_put(sg, &sg_class, SG_R_NEW, n4, &old[1]);
      n2 = n4 = NULL;
      break;
  }
  rc = 0;
out:
  Py_XDECREF(raw_ping);
  Py_XDECREF(ping);
  Py_XDECREF(n1);
  Py_XDECREF(n2);
  Py_XDECREF(n3);
  Py_XDECREF(n4);
  for(int i = 0; i < 6; i++)
    Py_XDECREF(old[i]);
  for(int i = 0; i < 8; i++)
    Py_DECREF(held[i]);
  return rc;
}

/* segment_add(segmenter, t, b, r, psi) -> None or NotImplemented: seg_add
   (for the tests; the compiled sonar tick calls it directly) */
static PyObject *
py_segment_add(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{ (void)self;
  if ( nargs != 5 )
  { PyErr_SetString(PyExc_TypeError, "segment_add(segmenter, t, b, r, psi)");
    return NULL;
  }
  for(int i = 1; i < 5; i++)
    if ( !PyFloat_CheckExact(args[i]) )
      Py_RETURN_NOTIMPLEMENTED;
  int rc = seg_add(args[0], args[1], args[2], args[3], args[4]);
  if ( rc < 0 )
    return NULL;
  if ( rc > 0 )
    Py_RETURN_NOTIMPLEMENTED;
  Py_RETURN_NONE;
}

/* nav._on_segment(closed) for a segment, nothing for None; -1 on an error */
static int
on_segment(PyObject *nav, PyObject *closed)
{ if ( closed == Py_None )
    return 0;
  PyObject *r = call_method(a_on_segment, nav, closed, NULL, NULL, NULL);
  if ( r == NULL )
    return -1;
  Py_DECREF(r);
  return 0;
}

/* TacticalNavigator._guided's common case: the trajectory in force has the
   goal in force, and (before its end, with a fix in the estimate) the pose
   is within guide_replan_m of its sample: 0 with the sample in q, 1
   declined (nothing changed: the Python _guided runs), -1 on an error */
static int
guided_core(PyObject *nd, Manager *man, double t, double q[9])
{ PyObject *tr, *e, *goal, *packed, *pp, *cand, *fixes;
  double X_com, Y_com, psi_com, t0, duration;
  int have_est, rc;
  if ( !man->trajectory )
    return 1;
  if ( (rc = get_bool(nd, a_have_est, &have_est)) != 0 )
    return rc;
  if ( !have_est )
    return 1;
  if ( (rc = get_obj(nd, a_traj, &tr)) != 0 )
    return rc;
  if ( tr == Py_None )
    return 1;				/* a plan: the Python code */
  PyObject *td = PyObject_GenericGetDict(tr, NULL);
  if ( td == NULL )
  { PyErr_Clear();
    return 1;
  }
  rc = 1;
  if ( !PyDict_CheckExact(td) || get_obj(td, a_goal, &goal) != 0 || get_obj(td, a_packed, &packed) != 0 ||
       get_float(td, a_t0, &t0) != 0 || get_float(td, a_duration, &duration) != 0 ||
       get_float(nd, a_X_com, &X_com) != 0 || get_float(nd, a_Y_com, &Y_com) != 0 ||
       get_float(nd, a_psi_com, &psi_com) != 0 )
    goto out;
  if ( !PyTuple_CheckExact(goal) || PyTuple_GET_SIZE(goal) != 3 || !PyBytes_CheckExact(packed) )
    goto out;
  for(int i = 0; i < 3; i++)
  { PyObject *g = PyTuple_GET_ITEM(goal, i);
    if ( !PyFloat_CheckExact(g) || PyFloat_AS_DOUBLE(g) != (i == 0 ? X_com : i == 1 ? Y_com : psi_com) )
      goto out;				/* a new goal: a plan */
  }
  if ( !(t - t0 >= duration) )		/* not Trajectory.done(t) */
  { double nfix;
    if ( get_obj(nd, a_est, &e) != 0 || !PyDict_CheckExact(e) )
      goto out;
    PyObject *o_nfix = float_item(e, k_fixes);
    if ( o_nfix == NULL )
      goto out;
    nfix = PyFloat_AS_DOUBLE(o_nfix);
    if ( nfix > 0.0 )
    { /* the estimate's distance from the set-point */
      double X, Y, off;
      PyObject *psi;
      if ( get_obj(nd, a_ping_psi, &pp) != 0 || get_obj(nd, a_cand, &cand) != 0 ||
	   get_obj(nd, a_fixes_list, &fixes) != 0 )
	goto out;
      if ( (rc = pose_core(e, t, pp, cand, fixes, &X, &Y, &psi)) != 0 )
	goto out;
      if ( (rc = sample_core(packed, t, q)) != 0 )
	goto out;
      if ( (rc = py_hypot(X - q[0], Y - q[1], &off)) < 0 )
	goto out;
      rc = off <= man->replan ? 0 : 1;	/* else planned again: the Python code */
      goto out;
    }
  }
  rc = sample_core(packed, t, q);	/* self._traj is tr already */
out:
  if ( rc > 0 && PyErr_Occurred() )
    rc = -1;
  Py_DECREF(td);
  return rc;
}

/* sonar(nav, msg) -> nav message or None.

   TacticalNavigator.on_sonar for a tick whose message the Python fast
   checks take as it is (t a finite float, four lists of one length) and
   whose pings are all valid (exact floats, finite, a range >= 0, a
   bearing in (-pi, pi], times not backwards): each ping's bookkeeping, the
   manager's pass test (compiled) and the segmentation (Segmenter.add
   compiled for the pings that close no segment, seg_add; the others' add,
   end_pass and TacticalNavigator._on_segment called back, Python);
   then the tick's fix taken (TacticalNavigator._nav_reply's: the fixes
   kept, the count, the manager's on_fix, the logs since the last fix
   cleared), the mode, the set-point (the trajectory's sample, or
   TacticalNavigator._guided called back when it plans) and the nav
   message; a fix that waits for confirmation (TacticalParams.confirm_*),
   or a state the compiled reply does not take, has _nav_reply called
   back instead. A message
   with a bad field or ping is declined (None) before anything changes, and
   the Python code counts, logs or refuses it. */
static PyObject *
sonar(PyObject *self_, PyObject *const *args, Py_ssize_t nargs)
{ (void)self_;
  if ( nargs != 2 )
  { PyErr_SetString(PyExc_TypeError, "sonar(nav, msg)");
    return NULL;
  }
  PyObject *nav = args[0], *msg = args[1];
  PyObject *nd = NULL, *res = NULL, *held = NULL, *held_seg = NULL, *held_c = NULL, *held_dt = NULL,
	   *held_depth = NULL, *pl[4] = {NULL, NULL, NULL, NULL}, *held_t = NULL, *held_fix = NULL,
	   *held_fx[4] = {NULL, NULL, NULL, NULL};	/* action, fixes and the two logs on a fix tick */
  int held_pl = 0;			/* pl[] and o_t held (from the loop on) */
  PyObject *o_t, *p, *man_o, *seg, *c, *ping_dt, *action, *fixes, *depth_com;
  if ( !PyDict_CheckExact(msg) )
    Py_RETURN_NONE;
  PyObject *lk[4] = {k_ping_t, k_ping_bearing, k_ping_range, k_ping_psi};
  if ( (o_t = PyDict_GetItemWithError(msg, k_t)) == NULL )
    goto decline_or_error;
  if ( !PyFloat_CheckExact(o_t) || !isfinite(PyFloat_AS_DOUBLE(o_t)) )
    goto decline;
  double t = PyFloat_AS_DOUBLE(o_t);
  for(int j = 0; j < 4; j++)
  { if ( (pl[j] = PyDict_GetItemWithError(msg, lk[j])) == NULL )
      goto decline_or_error;
    if ( !PyList_CheckExact(pl[j]) )
      goto decline;
  }
  Py_ssize_t n = PyList_GET_SIZE(pl[0]);
  if ( PyList_GET_SIZE(pl[1]) != n || PyList_GET_SIZE(pl[2]) != n || PyList_GET_SIZE(pl[3]) != n )
    goto decline;				/* length_mismatch */

  if ( (nd = PyObject_GenericGetDict(nav, NULL)) == NULL )
    goto error;
  if ( !PyDict_CheckExact(nd) )
    goto decline;
  TRY(get_obj(nd, a_p, &p));
  TRY(get_obj(nd, a_manager, &man_o));
  if ( Py_TYPE(man_o) != &ManagerType || ((Manager *)man_o)->p != p || !((Manager *)man_o)->has_tick_params )
    goto decline;
  Manager *man = (Manager *)man_o;
  Py_INCREF(man_o);			/* held: the callbacks run Python code */
  held = man_o;
  TRY(get_obj(nd, a_seg, &seg));
  TRY(get_obj(nd, a_counters, &c));
  TRY(get_obj(nd, a_ping_dt, &ping_dt));
  if ( !PyDict_CheckExact(c) )
    goto decline;
  /* held: the callbacks below run Python code */
  Py_INCREF(seg);
  Py_INCREF(c);
  Py_INCREF(ping_dt);
  held_seg = seg;
  held_c = c;
  held_dt = ping_dt;
  TRY(small_int(c, k_pings));
  TRY(small_int(c, k_ignored));
  TRY(small_int(nd, a_pings_since_fix));
  double last_t;
  TRY(get_float(nd, a_last_ping_t, &last_t));
  /* every ping valid, as the Python checks would find them */
  double lt = last_t;
  for(Py_ssize_t i = 0; i < n; i++)
  { double v[4];
    for(int j = 0; j < 4; j++)
    { PyObject *o = PyList_GET_ITEM(pl[j], i);
      if ( !PyFloat_CheckExact(o) )
	goto decline;
      v[j] = PyFloat_AS_DOUBLE(o);
      if ( !isfinite(v[j]) )
	goto decline;				/* not_finite */
    }
    if ( v[2] < 0.0 || !(-M_PI < v[1] && v[1] <= M_PI) || v[0] < lt )
      goto decline;				/* negative_range, bearing_out_of_range, time_backwards */
    lt = v[0];
  }

  /* the pings, as the Python code takes them.  The message's lists and t
     are held: the callbacks run Python code, which may change the message */
  for(int j = 0; j < 4; j++)
    Py_INCREF(pl[j]);
  held_pl = 1;
  Py_INCREF(o_t);
  held_t = o_t;
  if ( PyDict_SetItem(nd, a_t, o_t) < 0 || PyDict_SetItem(nd, a_tick_fix, Py_None) < 0 )
    goto error;
  int on = man->mode != M_OFF, init = man->mode == M_INIT;
  for(Py_ssize_t i = 0; i < n; i++)
  { if ( i > 0 )
    { /* a callback of the last ping may have changed the lists: Python's
	 pt[i] raises IndexError on a shorter list; a ping changed after the
	 checks above cannot be declined any more */
      for(int j = 0; j < 4; j++)
      { if ( i >= PyList_GET_SIZE(pl[j]) )
	{ PyErr_SetString(PyExc_IndexError, "list index out of range");
	  goto error;
	}
	PyObject *o = PyList_GET_ITEM(pl[j], i);
	double x;
	if ( !PyFloat_CheckExact(o) || !isfinite(x = PyFloat_AS_DOUBLE(o)) || (j == 2 && x < 0.0) ||
	     (j == 1 && !(-M_PI < x && x <= M_PI)) )
	{ PyErr_Format(PyExc_RuntimeError, "tactical._tact.sonar: ping %zd of the message changed during "
		       "the tick (after the checks)", i);
	  goto error;
	}
      }
    }
    PyObject *oti = PyList_GET_ITEM(pl[0], i), *obi = PyList_GET_ITEM(pl[1], i),
	     *ori = PyList_GET_ITEM(pl[2], i), *opsi = PyList_GET_ITEM(pl[3], i);
    double ti = PyFloat_AS_DOUBLE(oti), bi = PyFloat_AS_DOUBLE(obi), ri = PyFloat_AS_DOUBLE(ori);
    int rc_lt = get_float(nd, a_last_ping_t, &last_t);
    if ( rc_lt != 0 )
    { /* the callbacks of an earlier ping changed it: too late to decline */
      if ( rc_lt > 0 )
	PyErr_SetString(PyExc_TypeError, "tactical._tact.sonar: TacticalNavigator._last_ping_t is no longer "
			"a float (changed during the tick's pings)");
      goto error;
    }
    if ( ti < last_t )			/* only a callback can have moved _last_ping_t on */
    { PyErr_Format(PyExc_RuntimeError, "tactical._tact.sonar: TacticalNavigator._last_ping_t changed during "
		   "the tick (ping %zd before it)", i);
      goto error;
    }
    double gap = ti - last_t;
    if ( 0.0 < gap && gap < man->pass_gap_s )
    { PyObject *g = PyFloat_FromDouble(gap);
      if ( g == NULL )
	goto error;
      PyObject *r = call_method(a_append, ping_dt, g, NULL, NULL, NULL);
      Py_DECREF(g);
      if ( r == NULL )
	goto error;
      Py_DECREF(r);
    }
    PyObject *ppsi = PyTuple_Pack(2, oti, opsi);
    if ( ppsi == NULL )
      goto error;
    int rc = PyDict_SetItem(nd, a_last_ping_t, oti) < 0 || PyDict_SetItem(nd, a_ping_psi, ppsi) < 0;
    Py_DECREF(ppsi);
    if ( rc || incr(nd, a_pings_since_fix) < 0 || incr(c, k_pings) < 0 )
      goto error;
    if ( !on || (init && !(fabs(phx_wrap_finite(bi - man->init_bearing)) <= 0.5 * man->head_step + 1e-9)) )
    { if ( incr(c, k_ignored) < 0 )
	goto error;
      continue;
    }
    if ( 0.0 < ri && ri <= man->r_max && PyDict_SetItem(nd, a_last_feasible_t, oti) < 0 )
      goto error;
    /* SonarManager.pass_boundary */
    int had = man->has_last_t, brk = man->brk, boundary;
    double mlast = man->last_t, d = bi - man->last_b;
    man->last_t = ti;
    man->has_last_t = 1;
    if ( d > M_PI )
      d -= PHX_TWO_PI;
    else if ( d <= -M_PI )
      d += PHX_TWO_PI;
    man->last_b = bi;
    man->brk = 0;
    if ( !had )
    { man->dir = 0;
      boundary = 0;
    } else if ( brk || ti - mlast > man->pass_gap_s || fabs(d) > man->pass_gap_rad )
    { man->dir = 0;
      boundary = 1;
    } else
    { int sgn = d > 1e-9 ? 1 : d < -1e-9 ? -1 : 0;
      if ( sgn == 0 )
	boundary = 0;
      else
      { boundary = man->dir != 0 && sgn != man->dir;
	man->dir = sgn;
      }
    }
    if ( boundary )
    { PyObject *closed = call_method(a_end_pass, seg, NULL, NULL, NULL, NULL);
      if ( closed == NULL )
	goto error;
      rc = on_segment(nav, closed);
      Py_DECREF(closed);
      if ( rc < 0 )
	goto error;
    }
    /* seg.add(...): compiled for the pings that close no segment */
    int arc = seg_add(seg, oti, obi, ori, opsi);
    if ( arc < 0 )
      goto error;
    PyObject *closed = arc == 0 ? Py_NewRef(Py_None) : call_method(a_add, seg, oti, obi, ori, opsi);
    if ( closed == NULL )
      goto error;
    rc = on_segment(nav, closed);
    Py_DECREF(closed);
    if ( rc < 0 )
      goto error;
  }

  /* the nav message.  The pings are taken now (the navigator has changed):
     a state the compiled reply does not take goes to the Python reply,
     never back to the whole Python tick (that would take the pings twice) */
#undef TRY
#define TRY(expr) do { int rc_ = (expr); if ( rc_ < 0 ) goto error; if ( rc_ > 0 ) goto call_python_reply; } while(0)
  /* the tick's fix (TacticalNavigator._on_segment made it): everything its
     taking reads is checked before anything changes */
  PyObject *fix, *seg_log = NULL, *sector_log = NULL;
  TRY(get_obj(nd, a_tick_fix, &fix));
  Py_INCREF(fix);			/* held: reading p below may run Python code; its items go into the message */
  held_fix = fix;
  if ( PyDict_SetItem(nd, a_tick_new_track, Py_False) < 0 )	/* before p is read, as _nav_reply */
    goto error;
  int has_fix = fix != Py_None;
  if ( has_fix )
  { PyObject *p_now, *cand, *cd;
    if ( !PyTuple_CheckExact(fix) || PyTuple_GET_SIZE(fix) < 5 )
      goto call_python_reply;			/* fix[0] .. fix[4]: the Python code's indexing */
    TRY(get_obj(nd, a_p, &p_now));		/* p as it is now (the callbacks ran Python code) */
    Py_INCREF(p_now);
    cd = PyObject_GetAttr(p_now, a_confirm_detections);
    Py_DECREF(p_now);
    if ( cd == NULL )
      goto error;
    int confirm = !PyLong_CheckExact(cd) ? -1 : PyObject_RichCompareBool(cd, one_int, Py_GT);
    Py_DECREF(cd);
    if ( confirm < 0 )
    { PyErr_Clear();
      goto call_python_reply;			/* not an exact int: Python's > */
    }
    TRY(get_obj(nd, a_cand, &cand));
    if ( confirm && (!man->tracking || cand != Py_None) )
      goto call_python_reply;			/* the fix waits for an agreeing one: _confirm */
    TRY(get_obj(nd, a_seg_log, &seg_log));
    TRY(get_obj(nd, a_sector_log, &sector_log));
    if ( !PyList_CheckExact(seg_log) || !PyList_CheckExact(sector_log) )
      goto call_python_reply;
    TRY(small_int(c, k_fixes));
  }
  int surface_hold;
  TRY(get_obj(nd, a_action, &action));
  TRY(get_obj(nd, a_fixes_list, &fixes));
  TRY(get_obj(nd, a_depth_com, &depth_com));
  Py_INCREF(depth_com);			/* held across _guided */
  held_depth = depth_com;
  TRY(get_bool(nd, a_surface_hold, &surface_hold));
  if ( !PyUnicode_CheckExact(action) || !PyList_CheckExact(fixes) )
    goto call_python_reply;
  if ( has_fix )
  { /* the fix taken, as _nav_reply takes it (nothing below declines).  The
       items replaced below are released, which may run Python code: what is
       read after them is held */
    PyObject *zero = NULL, *zf = NULL;
    held_fx[0] = action;
    held_fx[1] = fixes;
    held_fx[2] = seg_log;
    held_fx[3] = sector_log;
    for(int j = 0; j < 4; j++)
      Py_INCREF(held_fx[j]);
    int was = man->tracking;
    if ( PyList_Append(fixes, fix) < 0 ||
	 (PyList_GET_SIZE(fixes) > 2 && PyList_SetSlice(fixes, 0, 1, NULL) < 0) ||
	 incr(c, k_fixes) < 0 )
      goto error;
    man->tracking = 1;			/* SonarManager.on_fix(t) */
    man->track_t = t;
    if ( PyDict_SetItem(nd, a_tick_new_track, was ? Py_False : Py_True) < 0 ||
	 PyDict_SetItem(nd, a_last_fix_t, PyTuple_GET_ITEM(fix, 0)) < 0 ||
	 (zf = PyFloat_FromDouble(0.0)) == NULL || PyDict_SetItem(nd, a_moved_m, zf) < 0 ||
	 PyList_SetSlice(seg_log, 0, PyList_GET_SIZE(seg_log), NULL) < 0 ||
	 PyList_SetSlice(sector_log, 0, PyList_GET_SIZE(sector_log), NULL) < 0 ||
	 (zero = PyLong_FromLong(0)) == NULL || PyDict_SetItem(nd, a_pings_since_fix, zero) < 0 )
    { Py_XDECREF(zf);
      Py_XDECREF(zero);
      goto error;
    }
    Py_DECREF(zf);
    Py_DECREF(zero);
  }
  int is_surface = PyUnicode_Compare(action, s_surface) == 0;
  PyObject *mode;
  if ( is_surface && surface_hold )
    mode = s_hold;
  else if ( PyUnicode_Compare(action, s_dive) == 0 || PyUnicode_Compare(action, s_sweep) == 0 || is_surface )
    mode = s_depth;
  else if ( PyUnicode_Compare(action, s_hold) == 0 )
    mode = PyList_GET_SIZE(fixes) > 0 ? s_hold : s_depth;
  else
    mode = str_off;
  double q[9];
  PyObject *g = NULL;			/* the set-point from Python's _guided, or NULL: q */
  int have_q = 0;
  if ( mode == s_hold )
  { int rc = guided_core(nd, man, t, q);
    if ( rc < 0 )
      goto error;
    if ( rc == 0 )
      have_q = 1;
    else
    { if ( (g = call_method(a_guided, nav, o_t, NULL, NULL, NULL)) == NULL )
	goto error;
      if ( g != Py_None && !(PyTuple_CheckExact(g) && PyTuple_GET_SIZE(g) == 9) )
      { /* Python's unpacking of the set-point into nine names */
	PyObject *tg = PySequence_Tuple(g);
	Py_DECREF(g);
	if ( tg == NULL )
	  goto error;
	if ( PyTuple_GET_SIZE(tg) != 9 )
	{ if ( PyTuple_GET_SIZE(tg) > 9 )
	    PyErr_SetString(PyExc_ValueError, "too many values to unpack (expected 9)");
	  else
	    PyErr_Format(PyExc_ValueError, "not enough values to unpack (expected 9, got %zd)",
			 PyTuple_GET_SIZE(tg));
	  Py_DECREF(tg);
	  goto error;
	}
	g = tg;
      }
    }
  } else if ( PyDict_SetItem(nd, a_traj, Py_None) < 0 )	/* _no_guidance */
    goto error;
  PyObject *nm = PyDict_Copy(nav_template);
  if ( nm == NULL )
  { Py_XDECREF(g);
    goto error;
  }
  PyObject *vals[N_KEYS];
  PyObject *made[N_KEYS];		/* new references among vals */
  int nmade = 0, bad = 0;
  vals[N_T] = o_t;
  vals[N_MODE] = mode;
  for(int i = 0; i < 9; i++)
  { PyObject *v;
    if ( have_q )
      v = made[nmade++] = PyFloat_FromDouble(q[i]);
    else if ( g != NULL && g != Py_None )
      v = PyTuple_GET_ITEM(g, i);
    else if ( i < 3 )
    { v = dget(nd, i == 0 ? a_X_com : i == 1 ? a_Y_com : a_psi_com);	/* the paper's set-point step */
      if ( v == NULL )
      { bad = 1;
	v = Py_None;
      }
    } else
      v = made[nmade++] = PyFloat_FromDouble(0.0);
    if ( v == NULL )
    { bad = 1;
      v = Py_None;
    }
    vals[N_XC + (i < 3 ? i : i + 1)] = v;
  }
  vals[N_DEPTHC] = is_surface ? (made[nmade++] = PyFloat_FromDouble(0.0)) : depth_com;
  if ( has_fix )
  { vals[N_FIX] = Py_True;
    vals[N_FIXT] = PyTuple_GET_ITEM(fix, 0);
    vals[N_FIXX] = PyTuple_GET_ITEM(fix, 1);
    vals[N_FIXY] = PyTuple_GET_ITEM(fix, 2);
    vals[N_FIXVAR] = PyTuple_GET_ITEM(fix, 4);
  } else
  { vals[N_FIX] = Py_False;
    vals[N_FIXT] = vals[N_FIXX] = vals[N_FIXY] = vals[N_FIXVAR] = made[nmade++] = PyFloat_FromDouble(0.0);
  }
  for(int i = 0; i < N_KEYS && !bad; i++)
  { if ( vals[i] == NULL || PyDict_SetItem(nm, nav_key[i], vals[i]) < 0 )
      bad = 1;
  }
  for(int i = 0; i < nmade; i++)
    Py_XDECREF(made[i]);
  Py_XDECREF(g);
  if ( bad )
  { Py_DECREF(nm);
    if ( !PyErr_Occurred() )
      PyErr_SetString(PyExc_RuntimeError, "tactical._tact.sonar: the nav message could not be made");
    goto error;
  }
  res = nm;
  goto done;

call_python_reply:
  /* a state the compiled reply does not take: the Python code makes it
     (_nav_reply sets _tick_new_track again, and plans or not as _guided did) */
  res = call_method(a_nav_reply, nav, o_t, NULL, NULL, NULL);
  goto done;
decline_or_error:
  if ( PyErr_Occurred() )
    goto error;
decline:
  res = Py_None;
  Py_INCREF(res);
  goto done;
error:
  res = NULL;
done:
  Py_XDECREF(held);
  Py_XDECREF(held_seg);
  Py_XDECREF(held_c);
  Py_XDECREF(held_dt);
  Py_XDECREF(held_depth);
  Py_XDECREF(held_t);
  Py_XDECREF(held_fix);
  for(int j = 0; j < 4; j++)
    Py_XDECREF(held_fx[j]);
  if ( held_pl )
  { for(int j = 0; j < 4; j++)
      Py_DECREF(pl[j]);
  }
  Py_XDECREF(nd);
  return res;
}
#undef TRY
#define TRY(expr) do { int rc_ = (expr); if ( rc_ < 0 ) goto error; if ( rc_ > 0 ) goto decline; } while(0)

/* ------------------------------------------------------------------ */

static PyMethodDef methods[] =
{ { "sample", (PyCFunction)(void(*)(void))sample, METH_FASTCALL,
    "sample(data, t) -> 9-tuple or None: tactical.guidance.Trajectory.sample, compiled (the same bits)." },
  { "estimate", (PyCFunction)(void(*)(void))estimate, METH_FASTCALL,
    "estimate(nav, est, ping_period_s) -> (head_command, []) or None: TacticalNavigator.on_estimate for a "
    "tick without events, compiled (the same bits); None: the tick needs the Python code." },
  { "sonar", (PyCFunction)(void(*)(void))sonar, METH_FASTCALL,
    "sonar(nav, msg) -> nav message or None: TacticalNavigator.on_sonar for a tick whose pings are all "
    "valid, compiled (the same bits); None: the tick needs the Python code." },
  { "segmenter", (PyCFunction)(void(*)(void))py_segmenter, METH_FASTCALL,
    "segmenter(Segmenter, add, Segment) -> bool: the classes whose add the compiled sonar tick runs "
    "(tactical/compiled.py); whether their slots were learned." },
  { "segment_add", (PyCFunction)(void(*)(void))py_segment_add, METH_FASTCALL,
    "segment_add(segmenter, t, b, r, psi) -> None or NotImplemented: Segmenter.add for a ping that closes "
    "no segment, compiled (the same state); NotImplemented: the Python add must run." },
  { "pose_now", (PyCFunction)(void(*)(void))pose_now, METH_FASTCALL,
    "pose_now(est, t, ping_psi, cand, fixes) -> (X, Y, psi) or None: the common case of "
    "TacticalNavigator._pose_now, compiled (the same bits)." },
  { NULL, NULL, 0, NULL }
};

static struct PyModuleDef module =
{ PyModuleDef_HEAD_INIT, "tactical._tact",
  "The tactical level's per-tick numerics, compiled (tactical/compiled.py).",
  -1, methods, NULL, NULL, NULL, NULL
};

static PyObject *
intern(const char *s)
{ return PyUnicode_InternFromString(s);
}

PyMODINIT_FUNC
PyInit__tact(void)
{ PyObject *math = PyImport_ImportModule("math");
  if ( math == NULL )
    return NULL;
  hypot_fn = PyObject_GetAttrString(math, "hypot");
  Py_DECREF(math);
  if ( hypot_fn == NULL )
    return NULL;
  const char *modes[4] = {"off", "init", "continuous", "sector"};
  for(int i = 0; i < 4; i++)
  { if ( (str_mode[i] = intern(modes[i])) == NULL )
      return NULL;
  }
  str_off = str_mode[M_OFF];
  str_continuous = str_mode[M_CONTINUOUS];
  str_sector = str_mode[M_SECTOR];
  if ( !(k_mode = intern("mode")) || !(k_center = intern("center")) || !(k_width = intern("width")) ||
       !(k_step = intern("step")) || !(k_end = intern("end")) || !(k_t = intern("t")) ||
       !(k_psi = intern("psi")) || !(k_fixes = intern("fixes")) || !(k_X_hat = intern("X_hat")) ||
       !(k_Y_hat = intern("Y_hat")) || !(k_u_hat = intern("u_hat")) || !(k_v_hat = intern("v_hat")) )
    return NULL;
  struct { PyObject **slot; const char *name; } names[] =
  { {&a_started, "_started"}, {&a_contacts, "_contacts"}, {&a_fault_seen, "_fault_seen"},
    {&a_action, "action"}, {&a_surface_hold, "_surface_hold"}, {&a_sonar_on_since, "_sonar_on_since"},
    {&a_last_feasible_t, "_last_feasible_t"}, {&a_sonar_fault, "_sonar_fault"},
    {&a_timer_done, "_timer_done"}, {&a_wake_at, "wake_at"}, {&a_depth_reached_sent, "_depth_reached_sent"},
    {&a_depth_com, "depth_com"}, {&a_surfaced_sent, "_surfaced_sent"}, {&a_tick_fix, "_tick_fix"},
    {&a_manager, "manager"}, {&a_target_found_sent, "_target_found_sent"}, {&a_cand, "_cand"},
    {&a_est_t_prev, "_est_t_prev"}, {&a_last_fix_t, "_last_fix_t"}, {&a_moved_m, "_moved_m"},
    {&a_unc_m, "_unc_m"}, {&a_ping_psi, "_ping_psi"}, {&a_seg, "seg"}, {&a_initialised, "initialised"},
    {&a_fixes_list, "_fixes"}, {&a_p, "p"}, {&a_t, "t"}, {&a_est, "_est"}, {&a_have_est, "_have_est"},
    {&a_tick_new_track, "_tick_new_track"}, {&a_log_sector, "_log_sector"},
    {&a_lost, "_lost"}, {&a_event, "_event"}, {&a_on_estimate, "on_estimate"},
    {&k_r, "r"}, {&k_depth, "depth"}, {&k_fault, "fault"},
    {&s_sweep, "sweep"}, {&s_hold, "hold"}, {&s_surface, "surface"}, {&s_dive, "dive"}, {&s_gyro, "gyro"},
    {&s_fix, "fix"} };
  for(size_t i = 0; i < sizeof names / sizeof names[0]; i++)
  { if ( (*names[i].slot = intern(names[i].name)) == NULL )
      return NULL;
  }
  if ( (kw_psi = PyTuple_Pack(1, k_psi)) == NULL || (one_int = PyLong_FromLong(1)) == NULL )
    return NULL;
  struct { PyObject **slot; const char *name; } names2[] =
  { {&a_last_ping_t, "_last_ping_t"}, {&a_ping_dt, "_ping_dt"}, {&a_pings_since_fix, "_pings_since_fix"},
    {&a_counters, "counters"}, {&a_traj, "_traj"}, {&a_X_com, "X_com"}, {&a_Y_com, "Y_com"},
    {&a_psi_com, "psi_com"}, {&a_goal, "goal"}, {&a_t0, "t0"}, {&a_duration, "duration"},
    {&a_packed, "_packed"}, {&a_guided, "_guided"}, {&a_nav_reply, "_nav_reply"},
    {&a_on_segment, "_on_segment"}, {&a_end_pass, "end_pass"}, {&a_add, "add"}, {&a_append, "append"},
    {&k_pings, "pings"}, {&k_ignored, "ignored_pings"}, {&k_ping_t, "ping_t"},
    {&k_ping_bearing, "ping_bearing"}, {&k_ping_range, "ping_range"}, {&k_ping_psi, "ping_psi"},
    {&s_depth, "depth"}, {&a_seg_log, "_seg_log"}, {&a_sector_log, "_sector_log"},
    {&a_confirm_detections, "confirm_detections"} };
  for(size_t i = 0; i < sizeof names2 / sizeof names2[0]; i++)
  { if ( (*names2[i].slot = intern(names2[i].name)) == NULL )
      return NULL;
  }
  if ( (nav_template = PyDict_New()) == NULL )
    return NULL;
  for(int i = 0; i < N_KEYS; i++)
  { if ( (nav_key[i] = intern(nav_keys[i])) == NULL || PyDict_SetItem(nav_template, nav_key[i], Py_None) < 0 )
      return NULL;
  }
  if ( PyType_Ready(&ManagerType) < 0 )
    return NULL;
  PyObject *m = PyModule_Create(&module);
  if ( m == NULL )
    return NULL;
  Py_INCREF(&ManagerType);
  if ( PyModule_AddObject(m, "SonarManager", (PyObject *)&ManagerType) < 0 ||
       PyModule_AddIntConstant(m, "PACKED_HEAD", PACKED_HEAD) < 0 ||
       PyModule_AddIntConstant(m, "PIECE", PIECE) < 0 )
  { Py_DECREF(&ManagerType);
    Py_DECREF(m);
    return NULL;
  }
  PyObject *api = PyCapsule_New(&sample_api, PHX_SAMPLE_API_NAME, NULL);
  if ( api == NULL || PyModule_AddObject(m, "_sample_api", api) < 0 )
  { Py_XDECREF(api);
    Py_DECREF(m);
    return NULL;
  }
  return m;
}
