"""Run-folder logs written as the run goes: CSV and JSON-lines, flushed per
row so that a run that dies leaves everything up to its last row readable."""

from __future__ import annotations

import json
import os


def fmt(value) -> str:
    """One CSV cell: floats in their shortest round-trip form (deterministic)."""
    if isinstance(value, bool):
        return "1" if value else "0"
    if isinstance(value, float):
        return repr(value)
    text = value if type(value) is str else str(value)
    if "," in text or '"' in text or "\n" in text or "\r" in text:
        return '"' + text.replace('"', '""') + '"'        # RFC 4180 quoting
    return text


_repr = float.__repr__

try:
    from orjson import dumps as _dumps
except ImportError:     # pragma: no cover - the per-float way alone works too
    _dumps = None


def _float_cells(floats: list) -> list | None:
    """``[repr(x) for x in floats]``, the fast way when it gives the same text.

    orjson writes a float's shortest round-trip digits like ``repr`` (the
    same digits: tests/test_bridge_python.py compares millions of values) and
    in the same fixed-point form for 1e-4 <= |x| < 1e16; it differs only in
    how it writes exponents (``1e-5`` for ``1e-05``) and in where it starts
    using them. So the row's floats go through one ``orjson.dumps`` (far
    cheaper than a ``repr`` per float: docs/PERFORMANCE.md sections 9, 11),
    and only a cell with an exponent or with four zeros after the point
    (``0.0000..``, the one range where the forms differ) is written again
    with ``repr``. ``None`` without orjson: the caller writes each float with
    ``repr``.
    """
    if _dumps is None:
        return None
    if not floats:
        return []
    blob = _dumps(floats)
    cells = blob[1:-1].decode().split(",")
    if b"e" in blob or b".0000" in blob:
        for i, cell in enumerate(cells):
            if "e" in cell or ".0000" in cell:
                cells[i] = _repr(floats[i])
    return cells


class CsvLog:
    """A CSV file with a fixed header, one flushed line per `write`.

    Parameters
    ----------
    path : str
        File to create (truncated if it exists).
    columns : sequence of str
        Column names, in order; `write` takes a mapping with at least these keys.
    flush_every : int
        Flush after this many rows (1: every row).
    line_mapped : callable, optional
        A compiled formatter of the same text as `fmt` cell by cell,
        ``line_mapped(head, ((row, columns),))`` -> the row's line (the
        signature of ``sim.csvrow.csv_line_mapped``, which a caller that may
        import it hands in: this module imports nothing of the project). One
        call a row instead of the Python lines below (about 62 000
        instructions a fixes.csv row; docs/PERFORMANCE.md 17.held). None:
        the Python lines.
    """

    def __init__(self, path: str, columns, flush_every: int = 1, line_mapped=None):
        self.columns = list(columns)
        self.fh = open(path, "w", encoding="utf-8", newline="")
        self.fh.write(",".join(self.columns) + "\n")
        self.fh.flush()
        self.flush_every = max(1, int(flush_every))
        self._n = 0
        self._line_mapped = line_mapped
        #: the columns as a tuple, as `line_mapped` takes them
        self._cols = tuple(self.columns)

    def write(self, row) -> None:
        line = None
        if self._line_mapped is not None:
            # one compiled call (a KeyError names a missing column, as below).
            # A line with an "n" in it may hold a non-finite float, which the
            # formatter writes as repr does ("inf", "nan") and the lines below
            # as orjson does ("null"): such a row is made by the lines below,
            # so the file is the same either way (a string cell with an "n"
            # only costs the second way's time)
            line = self._line_mapped((), ((row, self._cols),))
            if "n" in line:
                line = None
        if line is None:
            # floats (nearly every cell) take the short way; the same text as fmt()
            values = list(map(row.__getitem__, self.columns))
            cells = _float_cells([v for v in values if type(v) is float])
            if cells is None:
                text = [_repr(v) if type(v) is float else fmt(v) for v in values]
            else:
                floats = iter(cells)
                text = [next(floats) if type(v) is float else fmt(v) for v in values]
            line = ",".join(text) + "\n"
        self.fh.write(line)
        self._n += 1
        if self._n % self.flush_every == 0:
            self.fh.flush()

    def close(self) -> None:
        if not self.fh.closed:
            self.fh.flush()
            os.fsync(self.fh.fileno())
            self.fh.close()


class JsonLinesLog:
    """Append-only JSON-lines file, flushed per line."""

    def __init__(self, path: str):
        self.fh = open(path, "a", encoding="utf-8")

    def write(self, obj: dict) -> None:
        self.fh.write(json.dumps(obj, allow_nan=False, separators=(",", ":")) + "\n")
        self.fh.flush()

    def close(self) -> None:
        if not self.fh.closed:
            self.fh.close()
