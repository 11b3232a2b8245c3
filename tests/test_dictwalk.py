"""engine/_fused.c's requests made as copies of a template (dict_from, on
common/_dictwalk.h's reading of 3.11's dict entries) against dict_of, the
pairs inserted one by one (``message_templates(False)``): the same pairs in
the same order, the same table, the same GC tracking, no reference left or
lost, a template that nobody else sees; and a five_pose playback with the
same logs either way."""

from __future__ import annotations

import gc
import math
import os
import random
import sys

import pytest

F = pytest.importorskip("engine._fused")

from tests.compiled_helpers import assert_no_objects_left  # noqa: E402

KEYS = ("type", "seq", "tick", "t", "psi", "r", "depth", "gyro_valid")


@pytest.fixture
def both():
    """message_dict with the templates on, then off (dict_of); the setting restored."""
    was = F.message_templates()

    def make(keys, values):
        out = []
        for on in (True, False):
            F.message_templates(on)
            out.append(F.message_dict(keys, values))
        F.message_templates(True)
        return out

    yield make
    F.message_templates(was)


def _values(rnd, n):
    pool = [0.5, -0.0, math.nan, 7, True, None, "sensors", [0.1, 0.2], [], (1, 2), (1, [2]), {"a": 1},
            2 ** 80, b"x", object()]
    return tuple(rnd.choice(pool) for _ in range(n))


def test_a_copy_of_the_template_is_dict_of_s_dict(both):
    rnd = random.Random(5)
    for n in range(0, 9):
        keys = tuple(f"k{i}" for i in range(n)) if n != 8 else KEYS
        for _ in range(50):
            vals = _values(rnd, n)
            got, want = both(keys, vals)
            assert type(got) is dict
            assert list(got.items()) == list(want.items())
            assert all(a is b for a, b in zip(got.values(), vals))
            assert sys.getsizeof(got) == sys.getsizeof(want)         # the same table
            assert gc.is_tracked(got) == gc.is_tracked(want), vals
            got["x"] = 1                                            # each copy its own
            got.pop(keys[0], None) if keys else None
    again = F.message_dict(KEYS, tuple(range(8)))
    assert list(again.items()) == list(zip(KEYS, range(8)))


def test_the_copies_keep_no_reference_and_lose_none():
    vals = (1.5, [1.0], "s", (2, 3), 10 ** 30, 2.5, True, 0)
    before = [sys.getrefcount(v) for v in vals]
    nones = sys.getrefcount(None)                # the template's values: each copy's put back
    ds = [F.message_dict(KEYS, vals) for _ in range(1000)]
    assert [sys.getrefcount(v) for v in vals] == [r + 1000 for r in before]
    del ds
    assert [sys.getrefcount(v) for v in vals] == before
    assert abs(sys.getrefcount(None) - nones) < 100     # others' None come and go; a copy's would be 8000

    def run(k):
        for i in range(k):
            F.message_dict(KEYS, (i, float(i), [i], (i,), "t", None, False, {"x": i}))

    assert_no_objects_left(run, 20000)


def test_a_cycle_through_a_copy_is_collected():
    class Node:
        pass

    node = Node()
    d = F.message_dict(("a", "b"), (node, [1]))
    assert gc.is_tracked(d)
    node.d = d                                  # node -> d -> node
    import weakref
    ref = weakref.ref(node)
    del node, d
    gc.collect()
    assert ref() is None


def test_bad_arguments_raise():
    with pytest.raises(TypeError):
        F.message_dict(("a",), ())
    with pytest.raises(TypeError):
        F.message_dict(tuple("abcdefghi"), tuple(range(9)))
    with pytest.raises(TypeError):
        F.message_dict((1,), (1,))
    with pytest.raises(TypeError):
        F.message_templates(1, 2)


def test_five_pose_playback_gives_the_same_logs_with_the_templates_off(tmp_path):
    from engine import scripted
    path = os.path.join(os.path.dirname(__file__), "data", "five_pose_seed1_directives.json")
    was = F.message_templates()
    got = []
    try:
        for on in (True, False):
            F.message_templates(on)
            got.append(scripted.run(path, str(tmp_path / str(on)))["md5"])
    finally:
        F.message_templates(was)
    assert got[0] == got[1]
    assert got[0]["telemetry.csv"].startswith("4566aaa0")
