"""The world's loop around the compiled tick (engine/_fused.c ``Tick.run``,
the tick's ``loop`` that `sim.service.SimService.run` calls) against the
Python loop it stands for (`SimService.run`'s turns: ``poll(0)`` then
``step()``; ``loop`` None, as ``PHOENIX_LOOP_COMPILED=0`` leaves it).

Each case runs the same engine both ways and compares the logs' bytes, the
services' and levels' state (tests/test_engine_fused.py's `_state`), the
tick counters (`Tick.counts`: a tick left to the Python path is counted
once, not once by the loop and once by ``step``) and how the run ends; the
compiled loop must have made several ticks in one call, so a case cannot
pass by returning to Python after every tick. The loop's exits are each
tested: a stop, the end of the run, a signal's handler (setting the stop, or
raising), a request queued, the sockets' look falling due, a wrapped
``step`` or ``poll`` (a profiler's: it must see every tick), the compiled
tick detached, and a status request over the socket answered mid-run.
"""

from __future__ import annotations

import os
import signal
import threading

import pytest

from bridge import inproc
from engine import bench, fused, scripted
from sim.world import World
from tests.test_engine_fused import DIRECTIVES, NO_HEARTBEAT_S, _logs, _state

pytestmark = pytest.mark.skipif(not fused.COMPILED, reason=f"engine/_fused.so not built ({fused.COMPILED_REASON})")

#: ticks of the held-pose runs (the cap's simulated time at the world's 0.1 s)
TICKS = 300
#: how long a test waits for a thread or a reply, s
WAIT_S = 60.0


class _Calls:
    """Wraps the tick's ``loop``: the number of ticks each call made."""

    def __init__(self, ss):
        self.made: list = []
        inner = ss.fused.loop

        def fused_run(until=None):
            n = inner() if until is None else inner(until=until)
            self.made.append(n)
            return n
        ss.fused.loop = fused_run


def _engine(tmp_path, label, cap_s=TICKS * 0.1, scenario="paper_tank"):
    """An in-process engine held on the paper's first pose (events answered
    at once), started with a simulated-time cap; its run ends the loop."""
    from engine.inproc import Engine
    from sim.scenario import load_scenario
    run_dir = str(tmp_path / label)
    os.makedirs(run_dir)
    sc = load_scenario(scenario, {"run.max_sim_time_s": 1e6})
    eng = Engine(World(sc, 1), run_dir, heartbeat_s=NO_HEARTBEAT_S)
    assert eng.sim.fused is not None and eng.sim.fused.loop is not None, eng.tick_path
    assert len(vars(eng.sim)) <= 29      # CPython's shared-key layout (sim.service: SimService.fused)
    eng.sim.on_start({"mode": "lockstep", "warp": 1.0, "max_sim_time_s": cap_s}, None)
    ack = bench._Acknowledger(eng)
    ack.send(bench.HOLD)
    ss = eng.sim
    orig_stop = ss.stop

    def stop(reason):                   # the run's end ends the loop (the launcher's shutdown)
        orig_stop(reason)
        ss.svc.stopping = True
    ss.stop = stop
    return eng, ack


def _loop(tmp_path, label, compiled_loop, setup=None, expect=None):
    """`SimService.run` of a `_engine` engine, its loop compiled or not;
    ``setup(eng)`` before it; returns (logs, state, counts, calls, raised)."""
    eng, ack = _engine(tmp_path, label)
    tick_c = eng.sim.fused
    if not compiled_loop:
        eng.sim.fused.loop = None
    calls = _Calls(eng.sim) if compiled_loop else None
    if setup is not None:
        setup(eng)
    raised = None
    try:
        if expect is None:
            eng.sim.run()
        else:
            with pytest.raises(expect) as info:
                eng.sim.run()
            raised = repr(info.value)
        state = _state(eng)
        state["acks"] = ack.events
    finally:
        eng.close()
    return _logs(eng.sim.run_dir), state, tick_c.counts, calls, raised


def _agree(tmp_path, setup=None, expect=None, many=True):
    """The Python loop's run and the compiled loop's agree; returns the
    compiled one's (state, calls)."""
    py = _loop(tmp_path, "py", False, setup, expect)
    c = _loop(tmp_path, "c", True, setup, expect)
    assert c[0].keys() == py[0].keys()
    for name in py[0]:
        assert c[0][name] == py[0][name], name
    assert c[1] == py[1]
    assert c[2] == py[2]                # each tick counted once, on its path
    assert c[4] == py[4]
    if expect is None:                  # every tick made by the loop or, counted, by the Python path
        assert sum(c[3].made) + c[2][1] == c[1]["tick"]
    if many:
        assert max(c[3].made) > 10, c[3].made
    return c[1], c[3]


@pytest.fixture
def quiet_sockets(monkeypatch):
    """The group's look at the sockets never falls due (its period huge), so
    the compiled loop's stretches do not depend on the wall clock."""
    monkeypatch.setattr(inproc, "ZERO_POLL_PERIOD_S", 1e9)


def test_a_run_to_its_cap_is_the_python_loops(tmp_path, quiet_sockets):
    state, calls = _agree(tmp_path)
    assert state["ended"] and state["reason"].startswith("max_sim_time_s")
    assert state["tick"] == TICKS
    # the acknowledger's first directive is handled by the loop's first poll:
    # then every tick is the compiled one's, the events answered inside them
    assert calls.made == [TICKS], calls.made


def test_the_sockets_look_every_turn_gives_one_tick_a_call(tmp_path, monkeypatch):
    monkeypatch.setattr(inproc, "ZERO_POLL_PERIOD_S", 0.0)
    state, calls = _agree(tmp_path, many=False)
    assert state["tick"] == TICKS and set(calls.made) <= {0, 1}, calls.made


def _at_tick(k, action):
    """setup: ``action(eng)`` inside tick ``k`` (in the world's integration)."""
    def setup(eng):
        w = eng.sim.world
        step = w.step

        def hooked(*args):
            out = step(*args)
            if eng.sim.tick == k:
                action(eng)
            return out
        w.step = hooked
    return setup


@pytest.mark.parametrize("k", [40, 41, 150])
def test_a_stop_inside_a_tick_lets_no_tick_more_run(tmp_path, quiet_sockets, k):
    def stop(eng):
        eng.sim.svc.stopping = True
    state, _ = _agree(tmp_path, _at_tick(k, stop))
    assert state["tick"] == k + 1 and not state["ended"]


def test_the_run_stopped_inside_a_tick_ends_the_loop(tmp_path, quiet_sockets):
    state, _ = _agree(tmp_path, _at_tick(77, lambda eng: eng.sim.stop("told to")))
    assert state["tick"] == 78 and state["ended"] and state["reason"] == "told to"


@pytest.fixture
def usr1():
    """SIGUSR1's handler restored after the test."""
    old = signal.getsignal(signal.SIGUSR1)
    yield
    signal.signal(signal.SIGUSR1, old)


def test_a_signal_whose_handler_sets_the_stop(tmp_path, quiet_sockets, usr1):
    def setup(eng):
        def handler(signum, frame):
            eng.sim.svc.stopping = True
        signal.signal(signal.SIGUSR1, handler)
        _at_tick(60, lambda e: signal.raise_signal(signal.SIGUSR1))(eng)
    state, _ = _agree(tmp_path, setup)
    assert state["tick"] == 61


def test_a_signal_whose_handler_raises(tmp_path, quiet_sockets, usr1):
    class Interrupted(Exception):
        pass

    def setup(eng):
        def handler(signum, frame):
            raise Interrupted("SIGUSR1")
        signal.signal(signal.SIGUSR1, handler)
        _at_tick(90, lambda e: signal.raise_signal(signal.SIGUSR1))(eng)
    state, _ = _agree(tmp_path, setup, expect=Interrupted, many=False)
    assert state["tick"] in (90, 91)


def test_a_request_queued_inside_a_tick_is_handled_before_the_next(tmp_path, quiet_sockets):
    """A request queued in tick k (a ping of the world service, as the loop's
    poll would hand one from the socket) is answered before tick k+1, both
    ways."""
    from bridge.service import Pending
    seen = []

    def queue_one(e):
        e.group.queue.append((e.sim.svc, {"type": "ping", "seq": 7}, Pending(
            None, 7, "ping", 0.0, local=lambda r, a=None: seen.append((e.sim.tick, r["type"])))))
    _agree(tmp_path, _at_tick(120, queue_one))
    # answered by each run's poll(0) after tick 120 (sim.tick 121), before tick 121
    assert seen == [(121, "pong"), (121, "pong")], seen


def test_a_wrapped_step_sees_every_tick(tmp_path, quiet_sockets):
    """A profiler's wrapper of step (engine.tickprof's) is called for every
    tick: the compiled loop leaves such a loop to Python."""
    counted = {}

    def setup(eng):
        ss = eng.sim
        step = ss.step
        key = "c" if ss.fused.loop is not None else "py"
        counted[key] = 0

        def timed_step():
            counted[key] += 1
            step()
        ss.step = timed_step
    py = _loop(tmp_path, "py", False, setup)
    c = _loop(tmp_path, "c", True, setup)
    assert c[0] == py[0] and c[1] == py[1] and c[2] == py[2]
    assert counted == {"py": TICKS, "c": TICKS}
    assert set(c[3].made) == {0}


def test_a_wrapped_group_poll_is_called_every_turn(tmp_path, quiet_sockets, monkeypatch):
    calls = {"n": 0}
    orig = inproc.Group.poll

    def poll(self, timeout_ms, skip=None):
        if timeout_ms == 0:
            calls["n"] += 1
        return orig(self, timeout_ms, skip)
    py = _loop(tmp_path, "py", False, lambda eng: monkeypatch.setattr(inproc.Group, "poll", poll))
    n_py, calls["n"] = calls["n"], 0
    c = _loop(tmp_path, "c", True, lambda eng: monkeypatch.setattr(inproc.Group, "poll", poll))
    assert c[0] == py[0] and c[1] == py[1] and c[2] == py[2]
    assert c[1]["tick"] == TICKS and set(c[3].made) == {0}
    assert calls["n"] == n_py >= TICKS


def test_the_tick_detached_inside_a_tick_is_seen_at_once(tmp_path, quiet_sockets):
    def setup(eng):
        _at_tick(100, lambda e: setattr(e.sim, "fused", None))(eng)
    py = _loop(tmp_path, "py", False, setup)
    c = _loop(tmp_path, "c", True, setup)
    assert c[0] == py[0] and c[1] == py[1] and c[2] == py[2]
    assert c[2][0] == 101                # ticks 0..100 compiled, then the Python lines


def test_the_five_pose_playback_is_the_same_both_ways(tmp_path, quiet_sockets, monkeypatch):
    """five_pose seed 1 played back (engine.scripted, whose loop is
    SimService.run's turns) with the compiled loop: the recorded run's logs."""
    got = {}
    for label, env in (("c", "1"), ("py", "0")):
        monkeypatch.setattr(fused, "LOOP_COMPILED", env == "1")
        got[label] = scripted.run(DIRECTIVES, str(tmp_path / label))
    assert got["c"] == got["py"]
    assert got["c"]["md5"]["telemetry.csv"].startswith("4566aaa0")


def test_a_status_request_is_answered_during_the_compiled_loop(tmp_path):
    """The launcher's status over the world's socket is answered while the
    loop runs (at the group's next look at the sockets), and a shutdown
    there stops it."""
    from bridge.client import Client
    eng, _ack = _engine(tmp_path, "status", cap_s=1e6)
    calls = _Calls(eng.sim)
    got, errors = [], []

    def launcher():
        try:
            with Client(eng.sim.svc.endpoint, timeout_s=WAIT_S, retries=0) as cl:
                while True:
                    st = cl.request("status")
                    if st["tick"] > 200:
                        break
                got.append(st)
                cl.request("shutdown")
        except Exception as exc:        # noqa: BLE001 - reported by the test
            errors.append(exc)
            eng.sim.svc.stopping = True
    th = threading.Thread(target=launcher)
    th.start()
    try:
        eng.sim.run()
    finally:
        th.join(WAIT_S)
        eng.close()
    assert not th.is_alive() and not errors, errors
    assert got and got[0]["running"] and got[0]["tick"] > 200
    assert sum(calls.made) > 200


def test_run_refuses_a_bad_limit_and_an_uninitialised_tick(tmp_path):
    eng, _ack = _engine(tmp_path, "bad")
    try:
        with pytest.raises(TypeError, match="until must be an int"):
            eng.sim.fused.run(until="3")
        tick_type = type(eng.sim.fused)
        with pytest.raises(TypeError, match="not initialised"):
            tick_type.__new__(tick_type).run()
    finally:
        eng.close()


def test_the_world_time_is_read_as_its_getter_reads_it(tmp_path, quiet_sockets, monkeypatch):
    """The tick reads World.t_s's two attributes itself only while World.t_s
    is the property whose getter makes those reads (engine.fused._world_t_s);
    a world type with another t_s is read through it, and either way the
    run is the same."""
    assert fused._world_t_s() is World.__dict__["t_s"]
    plain = _loop(tmp_path, "plain", True)
    original = World.__dict__["t_s"]
    got = {"n": 0}

    def t_s(self):
        got["n"] += 1
        return original.fget(self)
    monkeypatch.setattr(World, "t_s", property(t_s))
    assert fused._world_t_s() is None           # another getter: not read without it
    read = _loop(tmp_path, "read", True)
    assert read[0] == plain[0] and read[1] == plain[1] and read[2] == plain[2]
    assert read[2][0] == TICKS and got["n"] >= 2 * TICKS    # every tick, through the property
    # put in after the engine was made: seen by the tick's check of the type
    monkeypatch.setattr(World, "t_s", original)
    got["n"] = 0
    late = _loop(tmp_path, "late", True, lambda eng: monkeypatch.setattr(World, "t_s", property(t_s)))
    assert late[0] == plain[0] and late[1] == plain[1] and late[2] == plain[2]
    assert got["n"] >= 2 * TICKS
