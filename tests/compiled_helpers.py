"""Helpers of the tests that hold a compiled path against its Python
reference (tests/test_*_compiled.py): one home for what several of them
did alike. Imported as ``from compiled_helpers import ...`` (tests/ is on
sys.path, as for conftest's helpers).

- `exact_form` and `float_bytes`: a result as exact bits, so that a
  differential test compares the two paths' answers bit for bit (-0.0 and
  0.0 differ) and not by ``==``. Two forms, as the tests had them: the
  other tests' own ``bits`` differ in what they do (NaNs by payload, dicts
  item by item, only floats allowed) and stay where they are.
"""

from __future__ import annotations

import math
import struct


def exact_form(v):
    """A value's exact form: floats by their bytes (-0.0 and 0.0 differ;
    every NaN alike), tuples and lists item by item (tagged with their type),
    anything else by its type and repr (tests/test_fit_compiled.py,
    tests/test_slow_ticks_compiled.py)."""
    if type(v) is float:
        return ("f", b"nan" if math.isnan(v) else struct.pack("<d", v))
    if isinstance(v, (tuple, list)):
        return (type(v).__name__, tuple(exact_form(x) for x in v))
    return ("r", type(v).__name__, repr(v))


def float_bytes(x):
    """A nested value as exact bits: floats by their bytes (NaNs by payload),
    lists and tuples item by item into the same type, the rest as is
    (tests/test_gate_compiled.py, tests/test_history_trim_compiled.py)."""
    if isinstance(x, (list, tuple)):
        return type(x)(float_bytes(v) for v in x)
    if isinstance(x, float):
        return struct.pack("<d", x)
    return x

