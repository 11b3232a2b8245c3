"""engine.replay: a level replayed on a run's recorded calls does the run's work.

The compute keys of ``make bench`` (``tick_us_sim``, ``tick_us_execution``,
``ping_us_tactical``) time each level replaying the calls of a real run
(docs/PERFORMANCE.md section 12). These tests check the replay against the
run itself (every call returns what it returned in the run), that the check
can fail (a changed input is caught), and that `engine.bench.levels_timed`
counts a call nested in another of its level once. No timing is asserted.
"""

from __future__ import annotations

import copy
import time

import pytest

from engine import bench as engine_bench
from engine.replay import LEVELS, recording, replay

TICKS = 400


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """400 ticks of the in-process engine holding pose 1 (`engine.bench`), recorded."""
    d = str(tmp_path_factory.mktemp("replay"))
    with recording({"scenario": "paper_tank", "seed": 1, "max_sim_time_s": 1e6}) as rec:
        eng, _ack = engine_bench.make_engine(d)
        try:
            for k in range(TICKS):
                rec.tick = k
                eng.sim.svc.poll(0)
                eng.sim.step()
        finally:
            eng.close()
    return rec


def _build(level, meta):
    if level == "world":
        from sim.bench import replay_level
    elif level == "execution":
        from execution.bench import replay_level
    else:
        from tactical.bench import replay_level
    return replay_level(meta)


def test_recording_has_every_tick_of_every_level(recorded):
    for level in LEVELS:
        ticks = {c[0] for c in recorded.calls[level]}
        assert ticks == set(range(TICKS)), level
    names = {c[1] for c in recorded.calls["world"]}
    assert {"sensors", "truth", "set_head", "step"} <= names
    assert {c[1] for c in recorded.calls["tactical"]} >= {"on_sonar", "on_estimate", "on_directive"}


@pytest.mark.parametrize("level", LEVELS)
def test_replay_returns_what_the_run_returned(recorded, level):
    built = _build(level, recorded.meta)
    out = replay({level: built}, recorded.calls)[level]
    assert out["mismatches"] == 0, out["first_mismatch"]
    assert out["ticks"] == list(range(TICKS))
    assert out["timed_calls"] == sum(1 for c in recorded.calls[level] if c[1] in built[1])
    assert all(s > 0 for s in out["tick_s"])


def test_replay_of_all_levels_interleaved_returns_what_the_run_returned(recorded):
    out = replay({level: _build(level, recorded.meta) for level in LEVELS}, recorded.calls)
    for level in LEVELS:
        assert out[level]["mismatches"] == 0, (level, out[level]["first_mismatch"])
        assert out[level]["calls"] == len(recorded.calls[level])
    # the order kept across levels: a tick's world sensors before its execution
    # on_sensors, and that before the world's step
    order = {(lv, c[0], c[1]): c[6] for lv in LEVELS for c in recorded.calls[lv]}
    for k in (50, 200):
        assert (order[("world", k, "sensors")] < order[("execution", k, "on_sensors")]
                < order[("world", k, "step")])


def test_replay_catches_a_changed_input(recorded):
    calls = copy.deepcopy(recorded.calls["world"])
    k = next(i for i, c in enumerate(calls) if c[1] == "step" and c[0] == 100)
    v = list(calls[k][2][0])
    v[0] += 5.0                        # another voltage on the port screw at tick 100
    calls[k][2] = (tuple(v),)
    out = replay({"world": _build("world", recorded.meta)}, {"world": calls})["world"]
    assert out["mismatches"] > 0
    assert out["first_mismatch"][0] >= 100


def test_levels_timed_counts_a_nested_call_once(monkeypatch, tmp_path):
    """``on_nav`` returns ``estimate()``: both are timed calls of the execution
    level; with a clock that advances by 1 a reading, one top-level call must
    add exactly 1 (its two readings), not the nested call's readings too."""
    from execution.bench import replay_level
    level, _timed, _after = replay_level({})
    clock = iter(range(10 ** 6))
    monkeypatch.setattr(time, "perf_counter", lambda: float(next(clock)))
    nav = {"t": 0.0, "mode": "hold", "X_com": 2.13, "Y_com": -2.13, "psi_com": 0.0, "depth_com": 0.4,
           "fix": False}
    with engine_bench.levels_timed() as acc:
        level.on_nav(nav)
        assert acc["execution"] == 1.0
        level.estimate()
        assert acc["execution"] == 2.0


def test_interned_keys_are_the_codes_own_strings_and_nothing_else_changes(recorded):
    """A pickle gives a message's keys back as new strings; `interned` makes
    them the interned ones (the very objects of the levels' code, as in the
    run) and leaves everything else equal: order, values, types. The
    replay of the interned calls still returns what the run returned."""
    import pickle
    import sys

    from engine.replay import interned
    msg = {"type": "sensors", "t": 0.5, "psi": -0.0, "nested": [{"psi": 1}, ({"r": 2.0},)], 7: "x"}
    back = pickle.loads(pickle.dumps(msg))
    psi = "".join(["p", "si"])                    # made at run time: not the interned one
    assert psi is not sys.intern("psi") and psi in back
    got = interned(back)
    assert got == msg and list(got) == list(msg)
    assert repr(got) == repr(msg)                 # -0.0, the tuple and the int key as they were
    assert all(k is sys.intern(k) for k in got if isinstance(k, str))
    assert next(iter(got["nested"][0])) is sys.intern("psi")
    assert next(iter(got["nested"][1][0])) is sys.intern("r")
    calls = pickle.loads(pickle.dumps(recorded.calls))
    for level_calls in calls.values():
        for entry in level_calls:
            entry[2], entry[3] = interned(entry[2]), interned(entry[3])
    levels = {lv: _build(lv, recorded.meta) for lv in LEVELS}
    out = replay(levels, calls)
    assert all(out[lv]["mismatches"] == 0 for lv in LEVELS), {lv: out[lv]["first_mismatch"] for lv in LEVELS}
