/* Small helpers shared by the project's CPython extensions (sim/_world.c,
   sim/_ringtick.c, execution/_law.c, execution/_predictor.c, tactical/_tact.c,
   tactical/_fit.c, engine/_fused.c and engine/_held.c): one home for the
   number conversion, the angle wrap, the small sort, the interning of a table of names, an attribute's
   identity check and the cost clocks that they need, so that all of them do them as the Python
   code does.  Include after <Python.h> and <math.h>; everything here is
   static inline. */

#ifndef PHOENIX_CAPI_H
#define PHOENIX_CAPI_H

#define PHX_TWO_PI (2.0 * M_PI)

/* The n names interned into out[0..n-1] (those not yet made): 0, or -1
   with the error set (the ones made stay, a later call makes the rest). */
static inline int
phx_intern_names(const char *const *names, int n, PyObject **out)
{ for(int i = 0; i < n; i++)
  { if ( out[i] == NULL && (out[i] = PyUnicode_InternFromString(names[i])) == NULL )
      return -1;
  }
  return 0;
}

/* obj.name is the object `want` (0 / 1; -1 with an error) */
static inline int
phx_attr_is(PyObject *obj, PyObject *name, PyObject *want)
{ PyObject *v = PyObject_GetAttr(obj, name);
  if ( v == NULL )
    return -1;
  int is = v == want;
  Py_DECREF(v);
  return is;
}

/* The cost clocks: time.perf_counter() and time.monotonic() read as those
   functions read them on CPython 3.11 (_PyTime_GetPerfCounter or
   _PyTime_GetMonotonicClock, then _PyTime_AsSecondsDouble: the same
   double), without the call and the float object, when the clock a module
   was given is that function itself (phx_clock_kind); any other clock, or
   another version (its private clock functions were renamed), is called. */
#if PY_VERSION_HEX < 0x030C0000
#define PHX_NATIVE_PERF_COUNTER 1
#else
#define PHX_NATIVE_PERF_COUNTER 0
#endif

enum { PHX_CLOCK_CALL, PHX_CLOCK_PERF_COUNTER, PHX_CLOCK_MONOTONIC };

/* how fn is read: PHX_CLOCK_PERF_COUNTER or _MONOTONIC when it is
   time.perf_counter or time.monotonic (and they can be read natively),
   else PHX_CLOCK_CALL; -1 with an error */
static inline int
phx_clock_kind(PyObject *fn)
{ PyObject *time = PyImport_ImportModule("time"), *pc, *mo;
  int kind;

  if ( time == NULL )
    return -1;
  pc = PyObject_GetAttrString(time, "perf_counter");
  mo = pc ? PyObject_GetAttrString(time, "monotonic") : NULL;
  Py_DECREF(time);
  kind = mo == NULL ? -1 : !PHX_NATIVE_PERF_COUNTER ? PHX_CLOCK_CALL : fn == pc ? PHX_CLOCK_PERF_COUNTER
       : fn == mo ? PHX_CLOCK_MONOTONIC : PHX_CLOCK_CALL;
  Py_XDECREF(pc);
  Py_XDECREF(mo);
  return kind;
}

/* fn() as a double, fn read as phx_clock_kind said (-1.0 with an error) */
static inline double
phx_clock_s(PyObject *fn, int kind)
{
#if PHX_NATIVE_PERF_COUNTER
  if ( kind == PHX_CLOCK_PERF_COUNTER )
    return _PyTime_AsSecondsDouble(_PyTime_GetPerfCounter());
  if ( kind == PHX_CLOCK_MONOTONIC )
    return _PyTime_AsSecondsDouble(_PyTime_GetMonotonicClock());
#endif
  (void)kind;
  PyObject *v = PyObject_CallNoArgs(fn);
  if ( v == NULL )
    return -1.0;
  double x = PyFloat_AsDouble(v);
  Py_DECREF(v);
  return x;
}

/* math's error for a domain fault (math.fmod of an infinity, math.cos of
   one): ValueError("math domain error"); returns -1. */
static inline int
phx_domain_error(void)
{ PyErr_SetString(PyExc_ValueError, "math domain error");
  return -1;
}

/* common.angles.wrap_pi of a finite angle, to (-pi, pi], rad: fmod is exact
   and so is the one correction, the same double as the Python. */
static inline double
phx_wrap_finite(double a_rad)
{ double a = fmod(a_rad, PHX_TWO_PI);
  if ( a <= -M_PI )
    a += PHX_TWO_PI;
  else if ( a > M_PI )
    a -= PHX_TWO_PI;
  return a;
}

/* common.angles.wrap_pi of any double: an infinity raises as math.fmod does
   (-1, the error set); a NaN stays a NaN; else 0 and *out set. */
static inline int
phx_wrap_pi(double a_rad, double *out)
{ if ( isinf(a_rad) )
    return phx_domain_error();
  *out = phx_wrap_finite(a_rad);
  return 0;
}

/* A new tuple of n floats made from v[0..n-1] (a new reference), or NULL
   with the exception set. */
static inline PyObject *
phx_float_tuple(const double *v, Py_ssize_t n)
{ PyObject *t = PyTuple_New(n);
  if ( t == NULL )
    return NULL;
  for(Py_ssize_t i = 0; i < n; i++)
  { PyObject *f = PyFloat_FromDouble(v[i]);
    if ( f == NULL )
    { Py_DECREF(t);
      return NULL;
    }
    PyTuple_SET_ITEM(t, i, f);
  }
  return t;
}

/* A number argument: an exact float read directly, anything else through
   PyFloat_AsDouble (its __float__ or __index__); -1 with the error set when
   that fails, else 0 and *out set. */
static inline int
phx_num(PyObject *o, double *out)
{ if ( PyFloat_CheckExact(o) )
  { *out = PyFloat_AS_DOUBLE(o);
    return 0;
  }
  double v = PyFloat_AsDouble(o);
  if ( v == -1.0 && PyErr_Occurred() )
    return -1;
  *out = v;
  return 0;
}

/* fn(x, y) of a Python function of two floats that answers a float (the
   extensions call math.hypot so, where its bits must be CPython's on any
   version): 0 and *out, or -1 with the exception set. */
static inline int
phx_call_float2(PyObject *fn, double x, double y, double *out)
{ PyObject *a[2];
  a[0] = PyFloat_FromDouble(x);
  a[1] = PyFloat_FromDouble(y);
  PyObject *r = NULL;
  if ( a[0] && a[1] )
    r = PyObject_Vectorcall(fn, a, 2, NULL);
  Py_XDECREF(a[0]);
  Py_XDECREF(a[1]);
  if ( r == NULL )
    return -1;
  double v = PyFloat_AsDouble(r);
  Py_DECREF(r);
  if ( v == -1.0 && PyErr_Occurred() )
    return -1;
  *out = v;
  return 0;
}

/* xs[0..n-1] sorted in place, stably, ascending: the order sorted() gives a
   list of floats without NaNs (-0.0 and 0.0 compare equal and keep their
   order). An insertion sort: the callers sort a handful of values (the
   cylinder test's ranges in tactical/_fit.c, the consistency gate's at most
   64 offsets in execution/_predictor.c). No NaN in xs: its order would not
   be sorted()'s. Walked by pointers: the same comparisons and moves as the
   indexed loop the two files had, in fewer instructions (callgrind,
   docs/PERFORMANCE.md 19.dedup13). */
static inline void
phx_sort_doubles(double *xs, Py_ssize_t n)
{ if ( n < 2 )
    return;
  for(double *p = xs + 1; p < xs + n; p++)
  { double x = *p;
    double *q = p;
    while ( q > xs && x < q[-1] )
    { *q = q[-1];
      q--;
    }
    *q = x;
  }
}

#endif /* PHOENIX_CAPI_H */
