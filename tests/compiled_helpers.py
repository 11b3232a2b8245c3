"""Helpers of the tests that hold a compiled path against its Python
reference (tests/test_*_compiled.py): one home for what several of them
did alike. Imported as ``from compiled_helpers import ...`` (tests/ is on
sys.path, as for conftest's helpers).

- `exact_form` and `float_bytes`: a result as exact bits, so that a
  differential test compares the two paths' answers bit for bit (-0.0 and
  0.0 differ) and not by ``==``. Two forms, as the tests had them: the
  other tests' own ``bits`` differ in what they do (NaNs by payload, dicts
  item by item, only floats allowed) and stay where they are.
- `assert_no_objects_left`: a leak check of a compiled call by the live
  object count (tests/test_classify_compiled.py,
  tests/test_gate_compiled.py).
"""

from __future__ import annotations

import gc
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



def assert_no_objects_left(run, calls: int, warm_up: int = 2000, slack: int = 100) -> None:
    """``run(warm_up)``, then ``run(calls)``: after the second the live
    object count (gc.get_objects after a collection: the objects the
    collector tracks, containers such as tuples, lists and dicts, not
    floats) has grown by fewer than ``slack``, so the calls leave no
    references behind. The warm-up makes what a first call makes once
    (caches, interned names). Counts objects, not time: holds on a loaded
    machine."""
    run(warm_up)
    gc.collect()
    n0 = len(gc.get_objects())
    run(calls)
    gc.collect()
    grown = len(gc.get_objects()) - n0
    assert grown < slack, f"{grown} live objects more after {calls} more calls (slack {slack})"


def meddled_message(probe: str, victim: str, source: str, **fields) -> dict:
    """A dict of ``fields`` whose first key hashes as ``probe`` and, the first
    time it is compared (a lookup of ``probe`` or of a key after it in the
    probe sequence), deletes ``fields[victim]`` (its last reference) and makes
    a new float from ``fields[source]``, which may take the freed one's
    memory. A C reader that borrowed ``victim``'s value across the later
    lookups then reads whatever took its place; one that holds what it read
    does not. The float made stays alive with the key, in the dict."""

    class Meddler:
        def __init__(self, msg):
            self.msg, self.done, self.junk = msg, True, []   # armed once the message is made

        def __hash__(self):
            return hash(probe)

        def __eq__(self, other):
            if not self.done:
                self.done = True
                del self.msg[victim]
                self.junk.append(self.msg[source] + 0.25)   # a new float: the freed one's memory
            return False

    m: dict = {}
    m[Meddler(m)] = 0                              # first in the probe's sequence
    m.update(fields)
    next(iter(m)).done = False
    return m



def dict_shapes(items: dict) -> list:
    """Dicts of ``items``' pairs in the same order, in each table shape
    CPython 3.11 keeps (common/_dictwalk.h reads one of them as an array and
    walks the others with PyDict_Next): a fresh dict, one with a hole left
    by a deleted key (the front, the middle, the end), two whose keys table
    has non-str keys' entries (a non-str key added and deleted; then copied,
    without the hole), and an
    instance's split dict (its values apart from the class's shared keys)."""
    shapes = [dict(items)]
    keys = list(items)
    for at in (0, len(keys) // 2, len(keys)):
        d = {}
        for i, k in enumerate(keys):
            if i == at:
                d["__gone__"] = None
            d[k] = items[k]
        if at == len(keys):
            d["__gone__"] = None
        del d["__gone__"]
        shapes.append(d)
    d = {0: None}
    d.update(items)
    del d[0]
    shapes.append(d)                        # (hash, key, value) entries, a hole
    shapes.append(dict(d))                  # (hash, key, value) entries, none
    if all(isinstance(k, str) and k.isidentifier() for k in keys):
        cls = type("Shaped", (), {})
        first = cls()
        for k in keys:
            setattr(first, k, None)
        o = cls()
        for k in keys:
            setattr(o, k, items[k])
        shapes.append(o.__dict__)
    for s in shapes:
        assert type(s) is dict and list(s.items()) == list(items.items())
    return shapes


class NeverEqual:
    """A value unequal to everything, itself too (``==`` always False, ``!=``
    always True): where C code takes the identity shortcut of
    PyObject_RichCompareBool and the Python's ``!=`` does not."""

    def __eq__(self, other):
        return False

    def __ne__(self, other):
        return True

    __hash__ = object.__hash__
