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
    text = str(value)
    if any(c in text for c in ',"\n\r'):
        return '"' + text.replace('"', '""') + '"'        # RFC 4180 quoting
    return text


_repr = float.__repr__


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
    """

    def __init__(self, path: str, columns, flush_every: int = 1):
        self.columns = list(columns)
        self.fh = open(path, "w", encoding="utf-8", newline="")
        self.fh.write(",".join(self.columns) + "\n")
        self.fh.flush()
        self.flush_every = max(1, int(flush_every))
        self._n = 0

    def write(self, row) -> None:
        # floats (nearly every cell) take the short way; the same text as fmt()
        self.fh.write(",".join([_repr(v) if type(v) is float else fmt(v)
                                for v in map(row.__getitem__, self.columns)]) + "\n")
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
