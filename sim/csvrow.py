"""The world's per-tick CSV logs (``telemetry.csv``, ``sonar.csv``) written a line at a time.

`csv_line`, `csv_lines` and `csv_line_mapped` give the text that `run.runlog.CsvLog` writes
for the same cells (`run.runlog.fmt`, cell by cell: floats as ``repr``,
bools as 1/0, quoted strings where RFC 4180 needs it), in one call each: the
compiled `sim._csvrow` when it is built (``make setup``, sim/_csvrow.cc),
``fmt`` per cell otherwise. tests/test_csvrow.py checks the two against each
other and against ``repr`` (the bytes of a run's logs do not depend on which
one wrote them).

`LineLog` is the file: a header, then whole lines as the caller made them,
each `LineLog.write` handed to the OS at once (the world writes each file
once per tick), synced on `close`.
"""

from __future__ import annotations

import os

from run.runlog import fmt

__all__ = ["COMPILED", "LineLog", "csv_line", "csv_line_mapped", "csv_lines"]

#: Environment variable: ``0`` makes this module format in Python even when
#: sim/_csvrow.so is built (to compare the two).
ENV_COMPILED = "PHOENIX_CSV_COMPILED"

try:
    if os.environ.get(ENV_COMPILED, "1") == "0":
        raise ImportError(f"{ENV_COMPILED}=0")
    from sim._csvrow import csv_line as _c_line, csv_line_mapped as _c_mapped, csv_lines as _c_lines
except ImportError:
    _c_line = _c_lines = _c_mapped = None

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


class LineLog:
    """A CSV file with a fixed header that takes whole lines (`csv_line` text).

    Each `write` hands its text to the OS at once (one ``write`` system call,
    no Python buffer): the world writes one line, or one tick's sonar lines,
    per file per tick, so that is the once-per-tick flush the logs ask for
    without the text layer's buffering and flush on top.

    Parameters
    ----------
    path : str
        File to create (truncated if it exists).
    columns : sequence of str
        Column names; the header line.
    """

    def __init__(self, path: str, columns):
        self.columns = list(columns)
        self.fh = open(path, "wb", buffering=0)
        self._raw_write = self.fh.write
        self.write(",".join(self.columns) + "\n")

    def write(self, text: str) -> None:
        """Append ``text`` (whole lines), UTF-8, to the file."""
        data = text.encode("utf-8")
        n = self._raw_write(data)
        while n is not None and n < len(data):      # a short write (rare): the rest
            data = data[n:]
            n = self._raw_write(data)

    def flush(self) -> None:
        """Nothing to do: `write` has handed its text to the OS already."""

    def close(self) -> None:
        """Sync and close (idempotent)."""
        if not self.fh.closed:
            os.fsync(self.fh.fileno())
            self.fh.close()
