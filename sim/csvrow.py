"""The world's per-tick CSV logs (``telemetry.csv``, ``sonar.csv``) written a line at a time.

`csv_line` and `csv_lines` give the text that `run.runlog.CsvLog` writes
for the same cells (`run.runlog.fmt`, cell by cell: floats as ``repr``,
bools as 1/0, quoted strings where RFC 4180 needs it), in one call each: the
compiled `sim._csvrow` when it is built (``make setup``, sim/_csvrow.cc),
``fmt`` per cell otherwise. tests/test_csvrow.py checks the two against each
other and against ``repr`` (the bytes of a run's logs do not depend on which
one wrote them).

`LineLog` is the file: a header, then whole lines as the caller made them,
flushed when the caller says (the world flushes once per tick), flushed and
synced on `close`.
"""

from __future__ import annotations

import os

from run.runlog import fmt

__all__ = ["COMPILED", "LineLog", "csv_line", "csv_lines"]

#: Environment variable: ``0`` makes this module format in Python even when
#: sim/_csvrow.so is built (to compare the two).
ENV_COMPILED = "PHOENIX_CSV_COMPILED"

try:
    if os.environ.get(ENV_COMPILED, "1") == "0":
        raise ImportError(f"{ENV_COMPILED}=0")
    from sim._csvrow import csv_line as _c_line, csv_lines as _c_lines
except ImportError:
    _c_line = _c_lines = None

#: Whether the compiled formatter (sim/_csvrow.cc) is in use.
COMPILED = _c_line is not None


def csv_line_python(row) -> str:
    """One CSV line of ``row`` (a sequence of cells), newline included, by `fmt`."""
    return ",".join(map(fmt, row)) + "\n"


def csv_lines_python(rows) -> str:
    """The lines of ``rows`` (sequences of cells), joined, by `fmt`."""
    return "".join(",".join(map(fmt, r)) + "\n" for r in rows)


csv_line = _c_line if COMPILED else csv_line_python
csv_lines = _c_lines if COMPILED else csv_lines_python


class LineLog:
    """A CSV file with a fixed header that takes whole lines (`csv_line` text).

    Parameters
    ----------
    path : str
        File to create (truncated if it exists).
    columns : sequence of str
        Column names; the header line.
    """

    def __init__(self, path: str, columns):
        self.columns = list(columns)
        self.fh = open(path, "w", encoding="utf-8", newline="")
        self.fh.write(",".join(self.columns) + "\n")
        self.fh.flush()
        #: ``write(text)``: append lines (flushed by `flush` or `close`)
        self.write = self.fh.write
        #: ``flush()``: hand what was written to the OS
        self.flush = self.fh.flush

    def close(self) -> None:
        """Flush, sync and close (idempotent)."""
        if not self.fh.closed:
            self.fh.flush()
            os.fsync(self.fh.fileno())
            self.fh.close()
