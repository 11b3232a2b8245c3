/*  sim/_csvrow_api.h: what sim/_csvrow.cc gives C code (engine/_fused.c)
    through the capsule `sim._csvrow.C_API`.

    The same text as sim._csvrow.csv_line_mapped and csv_lines (one home for
    the formatting: sim/_csvrow.cc), handed back as its UTF-8 bytes, the
    bytes `sim.csvrow.LineLog.write` would write for that text: no str is
    made and encoded again, and the caller passes its cells as an array,
    not as tuples made for the call.  Or added straight to a log's
    LineBuffer (the lines not yet written), and that buffer written. */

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
  /* sim._csvrow.LineBuffer, the pending lines of a sim.csvrow.LineLog
     (its `_lines`); the three functions below take one (checked by the
     caller: Py_IS_TYPE(buf, buffer_type)) */
  PyTypeObject *buffer_type;
  /* mapped_bytes' line added to buf as one write: 1 when buf is then due
     (flush_every writes pending), 0 if not, -1 with an exception (nothing
     added; ValueError for a closed buffer) */
  int (*buffer_mapped)(PyObject *buf, PyObject *const *head, Py_ssize_t nhead,
		       PyObject *const *pairs, Py_ssize_t npairs);
  /* lines_bytes' text added to buf as one write: as buffer_mapped */
  int (*buffer_lines)(PyObject *buf, PyObject *rows);
  /* every pending byte of buf handed to raw_write (a file's raw write:
     the rest again after a short write); 0, or -1 with its exception, the
     bytes it did not take still pending */
  int (*buffer_write_to)(PyObject *buf, PyObject *raw_write);
  /* the sonar lines of a tick's pings, csv_lines of
     [(p[0], p[1], p[2], 1 if p[2] > 0 else 0) for p in pings], added to buf
     as one write without the rows made, when pings is a non-empty exact
     list of exact tuples whose first three items are exact floats: 1 or 0
     as buffer_mapped, -1 with an exception; -2 (nothing added, no
     exception) for pings of any other shape */
  int (*buffer_pings)(PyObject *buf, PyObject *pings);
} csvrow_api;

#endif
