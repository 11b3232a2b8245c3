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
    gc.collect()                                 # no collection of others' garbage (holding
    gc.disable()                                 # True, 0, ...) in the middle of the counts
    try:
        before = [sys.getrefcount(v) for v in vals]
        nones = sys.getrefcount(None)            # the template's values: each copy's put back
        ds = [F.message_dict(KEYS, vals) for _ in range(1000)]
        assert [sys.getrefcount(v) for v in vals] == [r + 1000 for r in before]
        del ds
        assert [sys.getrefcount(v) for v in vals] == before
    finally:
        gc.enable()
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


def test_a_hinted_read_is_the_look_up_s_answer():
    """The tick's dict reads at a hint (common/_dictwalk.h
    phx_dict_get_hinted, through _steptail.h's item_at) against d[k], on
    dicts changed between the reads in every way: keys deleted, moved,
    re-added, equal keys of other objects, non-str keys, a split dict, a
    dict subclass, a key whose __eq__ changes the dict during the look-up."""
    rnd = random.Random(11)
    names = [f"k{i}" for i in range(12)]

    class Meddling:
        def __init__(self, d, h):
            self.d, self.h, self.armed = d, h, True

        def __hash__(self):
            return self.h

        def __eq__(self, other):
            if self.armed:                       # once: the dict changes under the look-up
                self.armed = False
                self.d.pop(names[0], None)
                self.d[names[0]] = "moved"
            return False

    class Sub(dict):
        def __missing__(self, k):
            return "missing"

    def same(d, k):
        try:
            want = ("ok", d[k])
        except KeyError as e:
            want = ("KeyError", e.args)
        try:
            got = ("ok", F.hinted_item(d, k))
        except KeyError as e:
            got = ("KeyError", e.args)
        assert got[0] == want[0] and (got[1] is want[1] or got[1] == want[1]), (k, got, want)

    d = {k: i for i, k in enumerate(names)}
    for step in range(4000):
        op = rnd.random()
        k = rnd.choice(names)
        if op < 0.15:
            d.pop(k, None)
        elif op < 0.3:
            d[k] = rnd.random()
        elif op < 0.35:
            v = d.pop(k, 0)
            d["".join(list(k))] = v             # an equal key, another object
        elif op < 0.4:
            d[rnd.randrange(5)] = step          # a non-str key: (hash, key, value) entries
        elif op < 0.42:
            d = dict(d)
        elif op < 0.44:
            d = {kk: i for i, kk in enumerate(names)}
        elif op < 0.45:                         # twins, each with a key whose __eq__ runs in
            twins = []                           # the look-up of names[0] (a hash collision)
            for _ in range(2):
                t = {kk: i for i, kk in enumerate(names[1:])}
                t[Meddling(t, hash(names[0]))] = 1
                t[names[0]] = "first"
                twins.append(t)
            got = F.hinted_item(twins[0], names[0])
            assert got == twins[1][names[0]], got
            assert list(twins[0].items())[-1] == list(twins[1].items())[-1]
            same(twins[0], names[0])
        same(d, k)
        same(d, names[0])
    o = type("O", (), {})()
    for i, k in enumerate(names):
        setattr(o, k, i)
    for k in names:
        same(o.__dict__, k)                      # a split dict
    s = Sub(a=1)
    same(s, "a")
    same(s, "b")                                 # its __missing__, as d[k]
    with pytest.raises(TypeError):
        F.hinted_item({"a": 1}, ["unhashable"])


def test_a_c_type_s_member_read_at_once_is_getattr_s_answer():
    """The tick reads world._core.t_now (sim/_world.c's Core, a T_DOUBLE
    member) with PyMember_GetOne once the site has seen the member
    descriptor on the type (member_get): against getattr on the Core, on
    objects of other types through the same site, a Python subclass that
    hides the member with a property or adds a __getattr__, members of
    other kinds, and with the sites off (attr_cache(False))."""
    import datetime
    from sim.scenario import load_scenario
    from sim.world import World
    w = World(load_scenario("paper_tank", {}), 1)
    core = w._core
    if core is None:
        pytest.skip("the world's compiled core is not built")
    Core = type(core)

    def same(obj, name):
        try:
            want = ("ok", getattr(obj, name))
        except AttributeError as e:
            want = ("AttributeError", str(e))
        try:
            got = ("ok", F.member_read(obj, name))
        except AttributeError as e:
            got = ("AttributeError", str(e))
        assert got == want or (got[0] == want[0] == "ok" and math.isnan(got[1]) and math.isnan(want[1])), \
            (obj, name, got, want)

    for _ in range(3):
        same(core, "t_now")
    w.step((0.0, 0.0, 0.0, 0.0, 0.0))
    same(core, "t_now")
    assert F.member_read(core, "t_now") == w.t_s
    same(datetime.timedelta(days=2), "days")    # another type's member through the same site
    same(core, "t_now")
    same(object(), "t_now")
    same(1.5, "real")                            # a getset, not a member
    td = datetime.timedelta                      # a C type with members that can be subclassed

    class Hiding(td):
        @property
        def days(self):
            return "hidden"

    class Getattr(td):
        def __getattr__(self, name):
            return "missing " + name

    class Plain(td):
        pass

    for o in (td(3), Hiding(4), Getattr(5), Plain(6), td(7), Plain(8), Hiding(9)):
        same(o, "days")
        same(o, "nothing")
    same(core, "t_now")
    Plain.days = property(lambda self: "late")  # the subclass changed: its tag too
    same(Plain(10), "days")
    was = F.attr_cache(False)
    try:
        same(core, "t_now")
    finally:
        F.attr_cache(was)
    same(core, "t_now")


def test_a_schema_check_of_its_own_is_called_and_the_logs_are_the_same(tmp_path, monkeypatch):
    """The tick calls bridge._schemacheck's accept_spec through its C API
    (C_ACCEPT) only when that very function is the check it is given
    (engine/fused.py's "accept"); another check (here a counting wrapper of
    it) is called, for the same answers and logs."""
    from bridge import schema
    from engine import scripted
    if schema._accept_spec is None:
        pytest.skip("bridge/_schemacheck.so not built")
    real, calls = schema._accept_spec, [0]

    def counting(msg, spec):
        calls[0] += 1
        return real(msg, spec)

    path = os.path.join(os.path.dirname(__file__), "data", "five_pose_seed1_directives.json")
    want = scripted.run(path, str(tmp_path / "c"))["md5"]
    monkeypatch.setattr(schema, "_accept_spec", counting)
    got = scripted.run(path, str(tmp_path / "py"))["md5"]
    assert got == want
    assert calls[0] > 4 * 1500                   # each usual tick's four checks, at least
