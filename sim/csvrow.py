"""The world's per-tick CSV logs (``telemetry.csv``, ``sonar.csv``) written a line at a time.

`csv_line`, `csv_lines` and `csv_line_mapped` give the text that `run.runlog.CsvLog` writes
for the same cells (`run.runlog.fmt`, cell by cell: floats as ``repr``,
bools as 1/0, quoted strings where RFC 4180 needs it), in one call each: the
compiled `sim._csvrow` when it is built (``make setup``, sim/_csvrow.cc),
``fmt`` per cell otherwise. tests/test_csvrow.py checks the two against each
other and against ``repr`` (the bytes of a run's logs do not depend on which
one wrote them).

`LineLog` is the file: a header, then whole lines as the caller made them.
By default each `LineLog.write` is handed to the OS at once; with
``flush_every`` = K (the world sets `LOCKSTEP_FLUSH_EVERY` in lockstep) the
writes wait in a buffer of whole lines (`LineBuffer`) and go in one
``write`` system call every K writes, at `LineLog.flush` and at
`LineLog.close`: the file holds whole lines at any moment, and a process
killed outright loses at most its last K - 1 writes (docs/PERFORMANCE.md
19.rest).
"""

from __future__ import annotations

import operator
import os

from run.runlog import fmt

__all__ = ["COMPILED", "LOCKSTEP_FLUSH_EVERY", "LineBuffer", "LineBufferPython", "LineLog", "csv_line",
           "csv_line_mapped", "csv_lines"]

#: Environment variable: ``0`` makes this module format in Python even when
#: sim/_csvrow.so is built (to compare the two).
ENV_COMPILED = "PHOENIX_CSV_COMPILED"

try:
    if os.environ.get(ENV_COMPILED, "1") == "0":
        raise ImportError(f"{ENV_COMPILED}=0")
    from sim._csvrow import csv_line as _c_line, csv_line_mapped as _c_mapped, csv_lines as _c_lines
    from sim._csvrow import LineBuffer as _c_buffer
except ImportError:
    _c_line = _c_lines = _c_mapped = _c_buffer = None

#: Whether the compiled formatter (sim/_csvrow.cc) is in use.
COMPILED = _c_line is not None


def csv_line_python(row) -> str:
    """One CSV line of ``row`` (a sequence of cells), newline included, by `fmt`."""
    return ",".join(map(fmt, row)) + "\n"


def csv_lines_python(rows) -> str:
    """The lines of ``rows`` (sequences of cells), joined, by `fmt`."""
    return "".join(",".join(map(fmt, r)) + "\n" for r in rows)


def csv_line_mapped_python(head, parts) -> str:
    """The line of ``(*head, *(m[k] for m, keys in parts for k in keys))``: the
    cells of ``head``, then of each mapping ``m`` those named by its ``keys``
    (a tuple), in order (a KeyError for a missing one); by `fmt`."""
    return csv_line_python((*head, *(m[k] for m, keys in parts for k in keys)))


csv_line = _c_line if COMPILED else csv_line_python
csv_lines = _c_lines if COMPILED else csv_lines_python
#: ``csv_line_mapped(head, parts)``: as `csv_line_mapped_python`, without
#: building the row (the world's telemetry line: its head cells, the truth's
#: and the execution level's report's)
csv_line_mapped = _c_mapped if COMPILED else csv_line_mapped_python


#: The world's logs in lockstep (`sim.service.SimService.on_start` sets it as
#: each LineLog's ``flush_every``): their lines are handed to the OS once
#: every this many writes (the world writes each log at most once a tick),
#: and at the run's stop, at close (which the world's and the engine's
#: ``finally`` make on SIGTERM, SIGINT and any exception) and at an explicit
#: `LineLog.flush`. In real time the world keeps 1 (each tick's lines at once,
#: as a live reader expects them; a tick's cost does not matter there). What
#: it saves: the two ``write`` system calls of a lockstep tick, about 1-2 us of
#: it; what it costs: a process killed outright (SIGKILL, a crash of the
#: interpreter) loses at most its last 31 ticks' lines, still whole lines
#: (docs/PERFORMANCE.md 19.rest).
LOCKSTEP_FLUSH_EVERY = 32


class LineBufferPython:
    """A log's lines not yet handed to the OS: what sim/_csvrow.cc's
    ``LineBuffer`` does, in Python (the reference; ``PHOENIX_CSV_COMPILED=0``).

    `add` appends one write's bytes and says whether ``flush_every`` writes
    are now pending; `write_to` hands every pending byte to a file's raw
    write, the rest again after a short write, dropping from the front what
    each call took (an exception leaves the rest pending)."""

    def __init__(self, flush_every: int = 1):
        self._data = bytearray()
        self.pending = 0
        self.closed = False
        self.flush_every = flush_every

    @property
    def flush_every(self) -> int:
        return self._every

    @flush_every.setter
    def flush_every(self, every) -> None:
        every = operator.index(every)
        if every < 1:
            raise ValueError(f"flush_every must be >= 1, got {every}")
        self._every = every

    def add(self, data: bytes) -> bool:
        if not isinstance(data, bytes):
            raise TypeError(f"add() takes bytes, not {type(data).__name__}")
        if self.closed:
            raise ValueError("I/O operation on closed file.")
        self._data += data
        self.pending += 1
        return self.pending >= self._every

    def write_to(self, raw_write) -> None:
        data = self._data
        while data:
            n = raw_write(bytes(data))
            if n is None or n >= len(data):     # None: a file that would block (the rest dropped, as before)
                data.clear()
                break
            if n > 0:
                del data[:n]
        self.pending = 0

    def close(self) -> None:
        self.closed = True

    def pending_bytes(self) -> bytes:
        return bytes(self._data)


#: The pending lines' buffer a LineLog uses: the compiled one when built.
LineBuffer = _c_buffer if _c_buffer is not None else LineBufferPython


class LineLog:
    """A CSV file with a fixed header that takes whole lines (`csv_line` text).

    By default (``flush_every`` 1) each `write` hands its text to the OS at
    once (one ``write`` system call, no Python buffer). With ``flush_every``
    K the writes wait, whole, in `_lines` (a `LineBuffer`) and are handed to
    the OS in one system call every K writes, by `flush` and by `close`
    (`LOCKSTEP_FLUSH_EVERY`). The engine's compiled tick adds its lines to
    the same buffer and flushes it the same way (engine/_fused.c), so the
    file's bytes and the system calls are the same either way.

    Parameters
    ----------
    path : str
        File to create (truncated if it exists).
    columns : sequence of str
        Column names; the header line (written at once).
    """

    def __init__(self, path: str, columns):
        self.columns = list(columns)
        self.fh = open(path, "wb", buffering=0)
        self._raw_write = self.fh.write
        #: the lines not yet handed to the OS (flush_every 1: none)
        self._lines = LineBuffer()
        self.write(",".join(self.columns) + "\n")

    @property
    def flush_every(self) -> int:
        """Writes that wait before the lines go to the OS (1: each at once)."""
        return self._lines.flush_every

    @flush_every.setter
    def flush_every(self, every: int) -> None:
        self._lines.flush_every = every
        if self._lines.pending >= self._lines.flush_every:
            self.flush()

    def write(self, text: str) -> None:
        """Append ``text`` (whole lines), UTF-8; handed to the OS now when
        ``flush_every`` writes are pending."""
        if self._lines.add(text.encode("utf-8")):
            self._lines.write_to(self._raw_write)

    def flush(self) -> None:
        """Hand every pending line to the OS."""
        self._lines.write_to(self._raw_write)

    def close(self) -> None:
        """Flush, sync and close (idempotent)."""
        if not self.fh.closed:
            try:
                self.flush()
            finally:
                self._lines.close()
                os.fsync(self.fh.fileno())
                self.fh.close()
