"""The compiled ticks' calls of World's methods (sim/_worldcall.h, through
engine._fused.world_call and in whole runs) against the methods' own calls:
World's own function's compiled branch made without its frame gives the
same results, states, errors and logs, bit for bit; any other method (a
class's replaced method, a subclass's, an instance's attribute) is the one
called; a world without its compiled core runs the function."""

from __future__ import annotations

import os
import sys

import pytest

from compiled_helpers import assert_no_objects_left, exact_form
from engine import fused, scripted
from sim import world as world_mod
from sim.scenario import load_scenario
from sim.world import World, WorldEnded

pytestmark = pytest.mark.skipif(not fused.COMPILED or world_mod.compiled_calls() is None,
                                reason="engine/_fused.so or sim/_world.so not built")

SENSORS, TRUTH, SET_HEAD, STEP = range(4)


def _world(overrides=None, seed=1, compiled=None):
    return World(load_scenario("paper_tank", {"run.max_sim_time_s": 1e6, **(overrides or {})}), seed,
                 compiled=compiled)


def _call(w, which, *args, calls=True):
    return fused._fused.world_call(world_mod.compiled_calls() if calls else None, w, which, args)


def _method(w, which, *args):
    return getattr(w, ("sensors", "truth", "set_head", "step")[which])(*args)


def _outcome(fn):
    try:
        return ("ok", exact_form(fn()))
    except Exception as exc:             # the same exception, type and text
        return ("raised", type(exc).__name__, str(exc))


def _state(w):
    return exact_form((w.t_s, w.tick, w._y, w.applied_voltages, w.contacts, w.in_contact, sorted(w._touching),
                       [c.as_dict() for c in w.contact_log], w.head.pos, w.head.mode))


def _same_steps(a, b, commands):
    """Each command on world a through the methods, on world b through world_call:
    the same outcome and the same state after each."""
    for which, args in commands:
        ra = _outcome(lambda: _method(a, which, *args))
        rb = _outcome(lambda: _call(b, which, *args))
        assert ra == rb, (which, args)
        assert _state(a) == _state(b), (which, args)


def _tick_commands(n, volts, head=("sector", 0.0, 1.0, 0.015707963267948967)):
    out = []
    for k in range(n):
        out += [(SENSORS, ()), (SET_HEAD, head if k % 7 else ("continuous", 0.0, 0.0, 0.015707963267948967)),
                (TRUTH, ()), (STEP, (volts(k),))]
    return out


def test_the_usual_ticks_are_the_methods_bit_for_bit():
    import random
    rnd = random.Random(7)
    vs = [tuple(rnd.uniform(-30, 30) for _ in range(5)) for _ in range(300)]
    _same_steps(_world(), _world(), _tick_commands(300, lambda k: vs[k]))


def test_a_contact_records_its_onsets_as_the_method_does():
    a, b = _world(), _world()
    _same_steps(a, b, _tick_commands(400, lambda k: (24.0, 24.0, 8.0, 8.0, 0.0)))
    assert a.contact_log, "no contact: the case tests nothing"


def test_the_end_and_declined_voltages_go_to_the_function():
    # ints and a list are converted by the function; a str and four values are refused
    cmds = [(STEP, ((1, 2, 3, 4, 5),)), (STEP, ([1.0, 2.0, 3.0, 4.0, 5.0],)), (STEP, ((1.0, 2.0, "x", 4.0, 5.0),)),
            (STEP, ((1.0, 2.0, 3.0, 4.0),)), (STEP, ((float("nan"),) * 5,)), (STEP, (None,)),
            (STEP, ((True, 2.0, 3.0, 4.0, 5.0),))]
    _same_steps(_world(), _world(), cmds)
    a, b = _world({"run.max_sim_time_s": 0.35}), _world({"run.max_sim_time_s": 0.35})
    _same_steps(a, b, _tick_commands(6, lambda k: (1.0, 1.0, 0.0, 0.0, 0.0)))
    with pytest.raises(WorldEnded):
        _call(b, STEP, (1.0,) * 5)


def test_odd_head_commands_are_the_functions():
    cmds = [(SET_HEAD, ("sector", 0.0, 1.0, 0.015707963267948967)), (SET_HEAD, ("sector", 0.0, 1.0, 0.015707963267948967)),
            (SET_HEAD, ("sector", 0, 1.0, 0.015707963267948967)), (SET_HEAD, ("bogus", 0.0, 1.0, 0.1)),
            (SET_HEAD, ("sector", 0.0, 1.0, 0.001)), (SET_HEAD, ("off", 0.0, 0.0, 0.015707963267948967)),
            (SET_HEAD, ("off", 0.0, 0.0, 0.015707963267948967)), (STEP, ((0.0,) * 5,))]
    _same_steps(_world(), _world(), cmds)


def test_the_direct_calls_make_no_frame_of_worlds_functions():
    codes = {f.__code__ for f in world_mod._OWN_CALLS}
    w = _world()
    seen = []

    def prof(frame, event, arg):
        if event == "call" and frame.f_code in codes:
            seen.append(frame.f_code.co_name)
    sys.setprofile(prof)
    try:
        for which, args in _tick_commands(5, lambda k: (1.0,) * 5):
            _call(w, which, *args)
        direct = list(seen)
        seen.clear()
        for which, args in _tick_commands(5, lambda k: (1.0,) * 5):
            _call(w, which, *args, calls=False)
    finally:
        sys.setprofile(None)
    # only the set_heads that change the head (the first two: continuous, then sector) run the function
    assert direct == ["set_head", "set_head"]
    assert seen.count("sensors") == 5 and seen.count("step") == 5


def test_a_replaced_method_a_subclass_and_an_instance_attribute_are_called(monkeypatch):
    w = _world()
    got = []
    monkeypatch.setattr(w, "sensors", lambda: got.append("instance") or {"psi": 1.0})
    assert _call(w, SENSORS) == {"psi": 1.0}
    own = World.truth
    monkeypatch.setattr(World, "truth", lambda self: got.append("class") or own(self))
    assert _call(w, TRUTH) == own(w)

    class Sub(World):
        def step(self, voltages):
            got.append("sub")
            return super().step(voltages)
    s = Sub(load_scenario("paper_tank", {"run.max_sim_time_s": 1e6}), 1)
    assert _call(s, STEP, (1.0,) * 5) == []
    assert got == ["instance", "class", "sub"]
    monkeypatch.undo()
    # World's own again: the direct branch
    assert exact_form(_call(w, TRUTH)) == exact_form(w.truth())


def test_a_python_world_and_calls_off_run_the_functions():
    a, b = _world(compiled=False), _world(compiled=False)
    _same_steps(a, b, _tick_commands(40, lambda k: (3.0, -3.0, 1.0, 1.0, 0.5)))
    c, d = _world(), _world()
    for which, args in _tick_commands(40, lambda k: (3.0, -3.0, 1.0, 1.0, 0.5)):
        assert _outcome(lambda: _method(c, which, *args)) == _outcome(lambda: _call(d, which, *args, calls=False))
    assert _state(c) == _state(d)


def test_bad_calls_are_refused():
    w = _world()
    with pytest.raises(TypeError):
        fused._fused.world_call((1, 2), w, SENSORS, ())
    with pytest.raises(TypeError):
        fused._fused.world_call(None, w, 5, ())
    with pytest.raises(TypeError):
        fused._fused.world_call(None, w, STEP, ())


def test_the_calls_keep_no_reference():
    w = _world()
    cmds = _tick_commands(1, lambda k: (1.0,) * 5)

    def run(n):
        for _ in range(n):
            for which, args in cmds:
                _call(w, which, *args)
    assert_no_objects_left(run, 2000)
    before = [sys.getrefcount(f) for f in world_mod._OWN_CALLS] + [sys.getrefcount(World), sys.getrefcount(w)]
    run(500)
    after = [sys.getrefcount(f) for f in world_mod._OWN_CALLS] + [sys.getrefcount(World), sys.getrefcount(w)]
    assert after == before


def _counted_run(run_dir):
    """engine.scripted's five_pose playback, with the frames of World.sensors counted."""
    code = World.sensors.__code__
    n = [0]

    def prof(frame, event, arg):
        if event == "call" and frame.f_code is code:
            n[0] += 1
    sys.setprofile(prof)
    try:
        out = scripted.run(os.path.join(os.path.dirname(__file__), "data", "five_pose_seed1_directives.json"),
                           run_dir)
    finally:
        sys.setprofile(None)
    return out, n[0]


def test_five_pose_playback_is_the_same_with_the_calls_off(tmp_path, monkeypatch):
    on, frames_on = _counted_run(str(tmp_path / "on"))
    monkeypatch.setattr(world_mod, "compiled_calls", lambda: None)
    off, frames_off = _counted_run(str(tmp_path / "off"))
    assert on == off
    assert on["md5"]["telemetry.csv"].startswith("4566aaa0")
    # the compiled ticks' sensors made no frame; the held ticks' Python lines did
    assert frames_off == on["ticks"] and frames_on < on["ticks"] // 10, (frames_on, frames_off)


def test_a_class_attribute_named_core_is_the_functions(monkeypatch):
    """A property `_core` on World (Python code at each read): the calls run
    its getter as often as the methods do (sensors and truth read it twice,
    set_head and step once), so the C reads no `_core` then."""
    def counted(call):
        n = [0]

        def get(self):
            n[0] += 1
            return self.__dict__["_core_x"]

        def put(self, v):
            self.__dict__["_core_x"] = v
        with monkeypatch.context() as m:
            m.setattr(World, "_core", property(get, put), raising=False)
            w = _world()
            n[0] = 0
            out = [_outcome(lambda: call(w, which, *args))
                   for which, args in _tick_commands(3, lambda k: (1.0,) * 5)]
            return n[0], out, _state(w)
    assert counted(_call) == counted(_method)


def test_a_function_whose_code_was_replaced_is_called(monkeypatch):
    """World.sensors.__code__ replaced before the calls are taken
    (compiled_calls, a Tick made after it): the new code runs."""
    def other(self):
        return {"other": 1.0}
    monkeypatch.setattr(World.sensors, "__code__", other.__code__)
    assert _call(_world(), SENSORS) == {"other": 1.0}


def test_a_getattribute_and_a_class_changed_are_seen(monkeypatch):
    w = _world()
    seen = []

    def getattribute(self, name):
        if name in ("sensors", "truth"):
            seen.append(name)
        return object.__getattribute__(self, name)
    with monkeypatch.context() as m:
        m.setattr(World, "__getattribute__", getattribute, raising=False)
        assert exact_form(_call(w, SENSORS)) == exact_form(w.sensors())
        _call(w, TRUTH)
    assert seen == ["sensors", "sensors", "truth"]

    class Sub(World):
        def sensors(self):
            return {"sub": 1.0}
    w.__class__ = Sub
    assert _call(w, SENSORS) == {"sub": 1.0}
