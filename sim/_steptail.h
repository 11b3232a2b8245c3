/*  sim/_steptail.h: the world's part of sim.service.SimService.step after
    the levels answered, as the two compiled ticks that run it do it
    (engine/_fused.c, the in-process engine's; sim/_ringtick.c, the
    services' ring's): the head command applied, the telemetry row into the
    log's pending lines, the plant's voltages, a cost added, and the dict
    look-ups they use.  Include after <Python.h> and sim/_csvrow_api.h;
    everything here is static inline.  The `_at` forms read each look-up's
    dict at a hint of their caller's (common/_dictwalk.h: the entry where
    the key was last time); a NULL hint is the plain look-up. */

#ifndef PHOENIX_STEPTAIL_H
#define PHOENIX_STEPTAIL_H

#include "../common/_dictwalk.h"
#include "../common/_attrcache.h"
#include "_worldcall.h"		/* World's methods of the tick */

/* d[k] as PyObject_GetItem gives it (a new reference), an exact dict's
   look-up with a str key at once (an exact dict has no __missing__), read
   at *hint when hint is not NULL (phx_dict_get_hinted) */
static inline PyObject *
item_at(PyObject *d, PyObject *k, Py_ssize_t *hint)
{ if ( PyDict_CheckExact(d) && PyUnicode_CheckExact(k) )
  { PyObject *v = hint != NULL ? phx_dict_get_hinted(d, k, hint) : PyDict_GetItemWithError(d, k);
    if ( v != NULL )
      return Py_NewRef(v);
    if ( !PyErr_Occurred() )
      PyErr_SetObject(PyExc_KeyError, k);
    return NULL;
  }
  return PyObject_GetItem(d, k);
}

static inline PyObject *
item(PyObject *d, PyObject *k)
{ return item_at(d, k, NULL);
}

/* d[k] = v as PyObject_SetItem does it (an exact dict's store at once) */
static inline int
set_item(PyObject *d, PyObject *k, PyObject *v)
{ return PyDict_CheckExact(d) ? PyDict_SetItem(d, k, v) : PyObject_SetItem(d, k, v);
}

/* w.set_head(head["mode"], head["center"], head["width"], head["step"]);
   names: the interned mode, center, width, step and set_head; hints: the
   four look-ups' hints, or NULL; wc and core_site: the call made by
   sim/_worldcall.h (the world's `_core` read through core_site), or NULL:
   the method's call (0, or -1 with an error) */
static inline int
tail_set_head_at(PyObject *w, PyObject *head, PyObject *const names[5], Py_ssize_t *hints,
		 sim_world_calls *wc, phx_attr_site *core_site)
{ PyObject *hv[5] = { w, NULL, NULL, NULL, NULL }, *tmp = NULL;
  int ok = 1;
  for(int i = 0; i < 4 && ok; i++)
    ok = (hv[i+1] = item_at(head, names[i], hints ? &hints[i] : NULL)) != NULL;
  if ( ok )
    tmp = wc != NULL ? sim_world_call(wc, core_site, WC_SET_HEAD, w, hv + 1, 4)
		     : PyObject_VectorcallMethod(names[4], hv, 5, NULL);
  for(int i = 1; i < 5; i++)
    Py_XDECREF(hv[i]);
  if ( !ok || tmp == NULL )
    return -1;
  Py_DECREF(tmp);
  return 0;
}

static inline int
tail_set_head(PyObject *w, PyObject *head, PyObject *const names[5], sim_world_calls *wc, phx_attr_site *core_site)
{ return tail_set_head_at(w, head, names, NULL, wc, core_site);
}

/* the telemetry row (t, phase, the truth's cells, the report's), formatted
   by sim/_csvrow.cc from the cells where they are straight into the log's
   pending lines, and those handed to the file's raw write when due: what
   LineLog.write does with csv_line_mapped's text (0, or -1 with an error) */
static inline int
tail_telemetry(const csvrow_api *csv, PyObject *buf, PyObject *raw, PyObject *t, PyObject *phase,
	       PyObject *truth, PyObject *truth_cols, PyObject *act, PyObject *report_cols)
{ PyObject *head2[2] = { t, phase };
  PyObject *pairs[4] = { truth, truth_cols, act, report_cols };
  int b = csv->buffer_mapped(buf, head2, 2, pairs, 2);
  if ( b > 0 )
    b = csv->buffer_write_to(buf, raw);
  return b < 0 ? -1 : 0;
}

/* (act["v_ls"], act["v_rs"], act["v_blr"], act["v_slr"], act["v_vert"]),
   the plant's voltages; names: those five interned; hints: the five
   look-ups' hints, or NULL (a new tuple) */
static inline PyObject *
tail_volts_at(PyObject *act, PyObject *const names[5], Py_ssize_t *hints)
{ PyObject *volts = PyTuple_New(5);
  if ( volts == NULL )
    return NULL;
  for(int i = 0; i < 5; i++)
  { PyObject *v = item_at(act, names[i], hints ? &hints[i] : NULL);
    if ( v == NULL )
    { Py_DECREF(volts);
      return NULL;
    }
    PyTuple_SET_ITEM(volts, i, v);
  }
  return volts;
}

static inline PyObject *
tail_volts(PyObject *act, PyObject *const names[5])
{ return tail_volts_at(act, names, NULL);
}

/* cost[key] += x, as the Python adds a float to it, its read at *hint
   (or plain: NULL) (0, or -1 with an error) */
static inline int
tail_add_cost_at(PyObject *cost, PyObject *key, double x, Py_ssize_t *hint)
{ PyObject *old = item_at(cost, key, hint), *d = NULL, *nw = NULL;
  if ( old != NULL && PyFloat_CheckExact(old) )	/* float + float: the same IEEE sum */
    nw = PyFloat_FromDouble(PyFloat_AS_DOUBLE(old) + x);
  else if ( old != NULL && (d = PyFloat_FromDouble(x)) != NULL )
    nw = PyNumber_Add(old, d);
  Py_XDECREF(old);
  Py_XDECREF(d);
  int rc = nw == NULL ? -1 : set_item(cost, key, nw);
  Py_XDECREF(nw);
  return rc;
}

static inline int
tail_add_cost(PyObject *cost, PyObject *key, double x)
{ return tail_add_cost_at(cost, key, x, NULL);
}

#endif /*PHOENIX_STEPTAIL_H*/
