/*  sim/_csvrow_api.h: what sim/_csvrow.cc gives C code (engine/_fused.c)
    through the capsule `sim._csvrow.C_API`.

    The same text as sim._csvrow.csv_line_mapped and csv_lines (one home for
    the formatting: sim/_csvrow.cc), handed back as its UTF-8 bytes, the
    bytes `sim.csvrow.LineLog.write` would write for that text: no str is
    made and encoded again, and the caller passes its cells as an array,
    not as tuples made for the call. */

#ifndef PHOENIX_CSVROW_API_H
#define PHOENIX_CSVROW_API_H

#include <Python.h>

#define CSVROW_API_NAME "sim._csvrow.C_API"

typedef struct
{ /* the line of (*head, *(pairs[2i][k] for i < npairs for k in pairs[2i+1])),
     newline included, as bytes (a new reference; NULL with an exception
     set): the cells of head[0..nhead-1], then of each mapping pairs[2i] those
     named by the tuple pairs[2i+1]; a KeyError names a missing key.  The
     caller holds every object it passes for the call. */
  PyObject *(*mapped_bytes)(PyObject *const *head, Py_ssize_t nhead,
			    PyObject *const *pairs, Py_ssize_t npairs);
  /* csv_lines(rows) as bytes (rows: a sequence of sequences of cells) */
  PyObject *(*lines_bytes)(PyObject *rows);
} csvrow_api;

#endif
