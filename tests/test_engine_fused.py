"""The in-process engine's compiled tick (engine/_fused.c, engine.fused) against
its Python reference (`sim.service.SimService.step` through the in-process
bridge and the services' handlers, ``PHOENIX_ENGINE_COMPILED=0``).

Each case runs the same ticks twice, once each way, and compares everything
that crosses or is counted: the logs' bytes, every message each level's
methods are handed (with its ``seq`` and ``type``, by ``repr``, so that a NaN
compares) and what they return, the services' counters, the tactical level's
events and counters, the world service's state after the run, and how a run
that a level breaks ends. The compiled run must also have done its ticks
itself (`Tick.counts`), so a case cannot pass by falling back everywhere.
"""

from __future__ import annotations

import os
import random
import time

import pytest

from bridge.client import BridgeRefused
from engine import bench, fused, scripted
from execution.level import ExecutionLevel
from sim import service as sim_service
from sim.world import World
from tactical.navigator import TacticalNavigator

pytestmark = pytest.mark.skipif(not fused.COMPILED, reason=f"engine/_fused.so not built ({fused.COMPILED_REASON})")

DIRECTIVES = os.path.join(os.path.dirname(__file__), "data", "five_pose_seed1_directives.json")
LOGS = ("telemetry.csv", "sonar.csv", "fixes.csv", "contacts.csv")
#: The tactical level's heartbeat period in these runs, s: never (see `_run`).
NO_HEARTBEAT_S = float("inf")

#: the levels' methods whose arguments and results are recorded (engine.bench.LEVEL_CALLS)
CALLS = [(cls, name) for cls, names in bench.LEVEL_CALLS.values() for name in names]


@pytest.fixture
def recorder(monkeypatch):
    """Every call of `CALLS`, in order: (method, repr of args and kwargs, repr of the result)."""
    seen: list = []

    def wrap(cls, name):
        fn = cls.__dict__[name]

        def call(*args, **kwargs):
            out = fn(*args, **kwargs)
            seen.append((name, repr(args[1:]), repr(sorted(kwargs.items())), repr(out)))
            return out
        return call
    for cls, name in CALLS:
        monkeypatch.setattr(cls, name, wrap(cls, name))
    return seen


def _state(eng) -> dict:
    """What the engine's services and levels count and hold after a run."""
    ss, ts = eng.sim, eng.tactical
    return {
        "tick": ss.tick, "ended": ss.ended, "reason": ss.reason, "dropped": ss.dropped_pings,
        "handed": repr([r.msg for r in ss._handed]), "pings": repr(ss.pings),
        "wall_first_set": ss.wall_first is not None, "cost_keys": sorted(ss.cost_s),
        # the costs themselves when the clock is not the wall's (a test's own)
        "cost": repr(ss.cost_s) if sim_service._clock is not time.perf_counter else None,
        "counters": [(s.name, s.handled, s.rejected) for s in (ss.svc, ts.svc, eng.execution)],
        "ts": repr((ts._last_nav_key, ts._ticks_since_nav, ts._last_est, list(ts.events), ts.awaiting_ack,
                    ts.held_tick is None, ts.end, ts.phase, ts.last_event)),
        "nav_state": repr(ts.nav.state()),
        "queue": len(eng.group.queue),
    }


def _logs(run_dir: str) -> dict:
    out = {}
    for name in LOGS:
        path = os.path.join(run_dir, name)
        if os.path.exists(path):
            with open(path, "rb") as fh:
                out[name] = fh.read()
    return out


def _run(tmp_path, label, compiled, ticks, scenario="paper_tank", overrides=None, seed=1, mix=None,
         before_tick=None):
    """``ticks`` ticks of an engine held on the paper's first pose (`engine.bench`'s
    acknowledger answers every event at once); returns (logs, state, outcome, counts).

    ``compiled``: the compiled tick attached; ``mix``: a random.Random that
    detaches it on about half of the ticks; ``before_tick(k, eng)``: called
    before tick k."""
    from engine.inproc import Engine
    from sim.scenario import load_scenario
    run_dir = str(tmp_path / label)
    os.makedirs(run_dir)
    sc = load_scenario(scenario, {"run.max_sim_time_s": 1e6, **(overrides or {})})
    saved = fused._fused
    if not compiled:
        fused._fused = None
    try:
        # no wall-clock heartbeat: one would come in one run and not the other
        # on a loaded machine (a held tick waiting 0.5 s), and change the run
        eng = Engine(World(sc, seed), run_dir, heartbeat_s=NO_HEARTBEAT_S)
    finally:
        fused._fused = saved
    tick_c = eng.sim.fused
    assert (tick_c is not None) == compiled, eng.tick_path
    outcome = None
    try:
        eng.sim.on_start({"mode": "lockstep", "warp": 1.0, "max_sim_time_s": 1e6}, None)
        ack = bench._Acknowledger(eng)
        ack.send(bench.HOLD)
        for k in range(ticks):
            if before_tick is not None:
                before_tick(k, eng)
            if mix is not None and tick_c is not None:
                eng.sim.fused = tick_c if mix.random() < 0.5 else None
            eng.sim.svc.poll(0)
            try:
                eng.sim.step()
            except BridgeRefused as exc:
                outcome = ("refused", exc.reason, exc.field, k)
                break
        state = _state(eng)
        state["acks"] = ack.events
    finally:
        eng.close()
    return _logs(run_dir), state, outcome, (tick_c.counts if tick_c is not None else None)


def _both(tmp_path, recorder, ticks, **kw):
    """The Python run and the compiled run of the same ticks; asserts they agree."""
    py = _run(tmp_path, "py", False, ticks, **kw)
    calls_py = list(recorder)
    recorder.clear()
    c = _run(tmp_path, "c", True, ticks, **{k: (random.Random(v) if k == "mix" else v) for k, v in kw.items()})
    calls_c = list(recorder)
    assert c[0].keys() == py[0].keys()
    for name in py[0]:
        assert c[0][name] == py[0][name], name
    assert len(calls_c) == len(calls_py)
    for i, (a, b) in enumerate(zip(calls_c, calls_py)):
        assert a == b, f"level call {i}"
    assert c[1] == py[1]
    assert c[2] == py[2]
    return py, c


def test_held_pose_gives_the_python_ticks_bytes_calls_and_counters(tmp_path, recorder):
    py, c = _both(tmp_path, recorder, 700)
    fused_n, python_n = c[3]
    assert fused_n == 700 and python_n == 0          # every tick was the compiled one's
    assert py[1]["acks"] > 0                          # events came (the held ticks' path)
    assert b"\n" in py[0]["sonar.csv"] and py[0]["fixes.csv"].count(b"\n") > 5


def test_random_ticks_each_way_give_the_same_run(tmp_path, recorder):
    """Ticks of either path at random: each hands the other its state."""
    py, c = _both(tmp_path, recorder, 600, mix=20261216)
    assert 200 < c[3][0] < 400


@pytest.mark.parametrize("overrides", [
    {"sensors.gyro_fail_mode": "nan", "sensors.gyro_fail_at_s": 20.0},
    {"sensors.gyro_fail_mode": "frozen", "sensors.gyro_fail_at_s": 20.0},
    {"sonar.fail_mode": "garbage", "sonar.fail_at_s": 25.0},
], ids=["gyro_nan", "gyro_frozen", "sonar_garbage"])
def test_a_fault_gives_the_same_run(tmp_path, recorder, overrides):
    py, c = _both(tmp_path, recorder, 400, overrides=overrides)
    assert c[3][0] > 0


@pytest.mark.parametrize("scenario", ["sonar_fail", "current"])
def test_other_scenarios_give_the_same_run(tmp_path, recorder, scenario):
    py, c = _both(tmp_path, recorder, 600, scenario=scenario)
    assert c[3][0] > 0


def test_contacts_give_the_same_run(tmp_path, recorder, monkeypatch):
    """A hold by the wall: the contacts' messages and log."""
    monkeypatch.setattr(bench, "HOLD", {**bench.HOLD, "X_com": 2.85, "Y_com": 2.8, "psi_com": 0.7})
    py, c = _both(tmp_path, recorder, 900)
    assert py[0]["contacts.csv"].count(b"\n") > 1, "no contact: the case tests nothing"


def test_a_level_refusing_sensors_ends_the_run_the_same_way(tmp_path, recorder, monkeypatch):
    orig = ExecutionLevel.__dict__["on_sensors"]
    calls = [0]

    def on_sensors(self, msg):
        calls[0] += 1
        if calls[0] == 150:
            from execution.errors import ExecutionInputError
            raise ExecutionInputError("made to fail", "t")
        return orig(self, msg)
    monkeypatch.setattr(ExecutionLevel, "on_sensors", on_sensors)
    # the count restarts with each run: the 150th call is in tick 149 of both
    py, c = _both(tmp_path, recorder, 300, before_tick=lambda k, eng: calls.__setitem__(0, k))
    assert py[2][:3] == ("refused", "sensors refused: t: made to fail", "t")
    assert py[1]["counters"][2][2] == 1              # the execution service counted the refusal


def test_a_level_failing_in_the_tactical_handler_ends_the_run_the_same_way(tmp_path, recorder, monkeypatch):
    orig = TacticalNavigator.__dict__["on_estimate"]

    def on_estimate(self, est):
        if est["t"] >= 12.0:
            raise RuntimeError("broken on purpose")
        return orig(self, est)
    monkeypatch.setattr(TacticalNavigator, "on_estimate", on_estimate)
    py, c = _both(tmp_path, recorder, 300)
    assert py[2][:2] == ("refused", "internal error: RuntimeError: broken on purpose")


def test_a_reply_the_compiled_check_declines_is_normalised_the_same_way(tmp_path, recorder, monkeypatch):
    """An int in a float field of the actuators: Service.reply makes it a float."""
    orig = ExecutionLevel.__dict__["on_sensors"]

    made = [0]

    def on_sensors(self, msg):
        act = orig(self, msg)
        if msg["t"] >= 5.0:
            act["v_vert"] = int(act["v_vert"])     # the same voltage both ways
            made[0] += 1
        return act
    monkeypatch.setattr(ExecutionLevel, "on_sensors", on_sensors)
    py, c = _both(tmp_path, recorder, 200)
    assert made[0] > 200 and py[2] is None


def test_a_bad_reply_gets_the_same_internal_error(tmp_path, recorder, monkeypatch):
    orig = TacticalNavigator.__dict__["on_estimate"]

    def on_estimate(self, est):
        head, events = orig(self, est)
        if est["t"] >= 8.0:
            head["mode"] = "spinning"
        return head, events
    monkeypatch.setattr(TacticalNavigator, "on_estimate", on_estimate)
    py, c = _both(tmp_path, recorder, 200)
    assert py[2][0] == "refused" and py[2][1].startswith("internal error:")


def test_a_handler_registered_anew_takes_the_python_path(tmp_path):
    logs, state, outcome, counts = _run(
        tmp_path, "c", True, 60,
        before_tick=lambda k, eng: k == 30 and eng.execution.on(
            "sensors", lambda m, p, h=eng.execution.handlers["sensors"]: h(m, p),
            attached=("nav", "estimate_query")))
    assert outcome is None
    assert counts == (30, 30)                       # the last 30 ticks left to the Python path


def test_five_pose_playback_is_the_recorded_run_either_way(tmp_path, monkeypatch):
    on = scripted.run(DIRECTIVES, str(tmp_path / "on"))
    monkeypatch.setattr(fused, "_fused", None)
    off = scripted.run(DIRECTIVES, str(tmp_path / "off"))
    assert on == off
    assert on["md5"]["telemetry.csv"].startswith("4566aaa0")


@pytest.mark.parametrize("how", ["short_writes", "instance_write"])
def test_the_logs_written_from_c_are_linelogs_bytes(tmp_path, recorder, monkeypatch, how):
    """The compiled tick writes the telemetry and sonar lines itself (sim/_csvrow.cc's
    bytes handed to each LineLog's raw write, engine.fused._log_writes): the same
    bytes as LineLog.write, also when the file takes only a few bytes a call
    (the rest written again); a log whose ``write`` is replaced on the instance
    gets its lines through that ``write`` (the Python way), every one of them."""
    from sim import csvrow
    init, write = csvrow.LineLog.__init__, csvrow.LineLog.write
    seen = {"class_write": 0, "instance_write": 0, "raw": 0}

    def chopped_init(self, path, columns):
        init(self, path, columns)
        raw = self._raw_write

        def short(data):                            # at most 7 bytes a call, as a short write
            seen["raw"] += 1
            return raw(bytes(data)[:7])
        self._raw_write = short
        if how == "instance_write" and path.endswith("telemetry.csv"):
            def own(text):
                seen["instance_write"] += 1
                return write(self, text)
            self.write = own

    def counted_write(self, text):
        seen["class_write"] += 1
        return write(self, text)
    monkeypatch.setattr(csvrow.LineLog, "__init__", chopped_init)
    monkeypatch.setattr(csvrow.LineLog, "write", counted_write)
    py = _run(tmp_path, "py", False, 300)
    n_py = dict(seen)
    seen.update({k: 0 for k in seen})
    recorder.clear()
    c = _run(tmp_path, "c", True, 300)
    for name in py[0]:
        assert c[0][name] == py[0][name], name
    assert c[1] == py[1] and c[3] == (300, 0)
    lines = py[0]["telemetry.csv"].count(b"\n") - 1
    assert lines == 300 and n_py["raw"] > 10 * lines  # the short writes did cut every line
    if how == "short_writes":
        assert seen["class_write"] == 2               # the headers only: no line went through LineLog.write
        assert n_py["class_write"] > 300 + 2
        assert seen["raw"] == n_py["raw"]
    else:
        assert seen == n_py and seen["instance_write"] == 300   # the telemetry's own write took every line


def test_attributes_changed_under_the_compiled_tick_are_seen(tmp_path, recorder):
    """The compiled tick reads the engine's own objects' attributes each tick
    as the Python lines do (a cache of them was tried, docs/PERFORMANCE.md
    17.eng): a dict replaced on the instance, a class assigned anew, and a
    property put on the class mid-run (a data descriptor, which the
    instance's dict must not shadow) are each seen at once. The property answers what the instance
    holds (and its setter stores there, for the next run's start), so both
    runs are the same run; its getter must have been called by the compiled
    tick on every tick after it came."""
    from sim.service import SimService
    from tactical.service import TacticalService
    got = {"view": 0}

    class Tactical(TacticalService):
        """the same class under another name (a new type for the guard)"""

    def view(self):
        got["view"] += 1
        return self.__dict__["view"]

    def before_tick(k, eng):
        if k == 0:
            got["view"] = 0
            if "view" in SimService.__dict__:
                delattr(SimService, "view")
        elif k == 100:
            eng.tactical.__dict__ = dict(vars(eng.tactical))
            eng.sim.__dict__ = dict(vars(eng.sim))
        elif k == 200:
            eng.tactical.__class__ = Tactical
        elif k == 300:
            SimService.view = property(view, lambda self, v: self.__dict__.__setitem__("view", v))
    try:
        py, c = _both(tmp_path, recorder, 500, before_tick=before_tick)
        assert c[3] == (500, 0)
        assert got["view"] >= 200                    # the compiled run's ticks 300-499 read it
    finally:
        if "view" in SimService.__dict__:
            delattr(SimService, "view")


def test_the_nav_key_compared_item_by_item_is_the_tuples_comparison(tmp_path, recorder, monkeypatch):
    """The compiled tick compares the nav's key fields one by one with the last
    key instead of making the key tuple (tactical.service._nav_key): the same
    navs go out with a last key that is not a tuple, with a field that
    compares equal but is another object (an int for a float) and with a
    field that is missing (the itemgetter's KeyError: the sonar refused)."""
    orig = TacticalNavigator.__dict__["on_sonar"]

    def on_sonar(self, msg):
        nav = orig(self, msg)
        k = msg["tick"]
        if k % 7 == 3 and nav["X_com"] == int(nav["X_com"]):
            nav["X_com"] = int(nav["X_com"])        # == the float it stands for
        if k == 250:
            del nav["Xdot_com"]
        return nav
    monkeypatch.setattr(TacticalNavigator, "on_sonar", on_sonar)

    def before_tick(k, eng):
        ts = eng.tactical
        if k % 50 == 10 and ts._last_nav_key is not None:
            ts._last_nav_key = list(ts._last_nav_key)   # != a tuple: the nav goes out
    py, c = _both(tmp_path, recorder, 300, before_tick=before_tick)
    assert py[2][:2] == ("refused", "sonar refused: 'Xdot_com'")   # Service.dispatch's KeyError
    assert c[3][0] == 250


def test_a_key_unequal_to_itself_sends_the_nav_each_tick_as_the_python_does(tmp_path, recorder, monkeypatch):
    """``key != self._last_nav_key`` is the key's own ``!=`` also when the two
    are one object (a replaced ``_nav_key`` returning the key it returned
    last): no identity shortcut, so every tick sends its nav, as the Python
    does (tactical/_navkey.h, shared with the services' ring turn)."""
    from compiled_helpers import NeverEqual     # here: tests/test_c_review11.py's child imports this module as tests.test_engine_fused
    from tactical import service as tservice
    key = NeverEqual()
    monkeypatch.setattr(tservice, "_nav_key", lambda nav: key)
    sent = []
    orig = ExecutionLevel.__dict__["on_nav"]

    def on_nav(self, msg, reply=True):
        sent.append(msg["t"])
        return orig(self, msg, reply)
    monkeypatch.setattr(ExecutionLevel, "on_nav", on_nav)
    py, c = _both(tmp_path, recorder, 60)
    # _both ran both ways and found the same calls and logs; each way sent a
    # nav on each of the 60 ticks but the first (the nav of tick k goes with tick k + 1)
    assert len(sent) == 2 * 59, len(sent)


def test_the_tick_reads_the_cost_clock_as_perf_counter(tmp_path):
    """The compiled tick reads time.perf_counter's clock itself (engine/_fused.c
    clock_s): the world's wall_last of each tick lies between perf_counter()
    read just before and just after it (wall_first: of the first tick), and
    the costs grow."""
    from engine.inproc import Engine
    from sim.scenario import load_scenario
    run_dir = str(tmp_path / "c")
    os.makedirs(run_dir)
    eng = Engine(World(load_scenario("paper_tank", {"run.max_sim_time_s": 1e6}), 1), run_dir,
                 heartbeat_s=NO_HEARTBEAT_S)
    try:
        eng.sim.on_start({"mode": "lockstep", "warp": 1.0, "max_sim_time_s": 1e6}, None)
        bench._Acknowledger(eng).send(bench.HOLD)
        spans = []
        for _ in range(50):
            eng.sim.svc.poll(0)
            before = time.perf_counter()
            eng.sim.step()
            after = time.perf_counter()
            assert before <= eng.sim.wall_last <= after
            spans.append((before, after))
        assert spans[0][0] <= eng.sim.wall_first <= spans[0][1]     # set by the first tick
        assert eng.sim.fused.counts == (50, 0)
        assert all(v > 0.0 for v in eng.sim.cost_s.values())
    finally:
        eng.close()


def test_the_costs_are_the_pythons_sums_bit_for_bit(tmp_path, recorder, monkeypatch):
    """With a clock of its own (not time.perf_counter, so the compiled tick calls
    it as the Python does), each tick's cost_s sums are the Python's to the
    last bit: the same five clock reads, differences and float additions."""
    k = [0]

    def clock():
        k[0] += 1
        return 1000.0 + k[0] * 1.2345678901234567e-4 + (k[0] % 7) * 3.3e-9
    monkeypatch.setattr(sim_service, "_clock", clock)
    py, c = _both(tmp_path, recorder, 300, before_tick=lambda t, eng: t == 0 and k.__setitem__(0, 0))
    assert c[3] == (300, 0) and py[1]["cost"] is not None    # _both compared the two cost reprs


def test_the_logs_lines_wait_and_go_to_the_os_at_the_same_writes_either_way(tmp_path, recorder, monkeypatch):
    """In lockstep the world's two logs hand their lines to the OS every
    `sim.csvrow.LOCKSTEP_FLUSH_EVERY` writes (the compiled tick adds its lines
    to each LineLog's own buffer, engine/_fused.c): the Python run, the
    compiled run and a run that mixes them make the same raw writes of the
    same sizes, and before every tick each file on disk is its final bytes
    cut after a whole line, at most K - 1 writes behind."""
    from sim import csvrow
    every = csvrow.LOCKSTEP_FLUSH_EVERY
    assert every > 1
    init = csvrow.LineLog.__init__
    writes: dict = {}

    def counted_init(self, path, columns):
        init(self, path, columns)
        raw, name = self._raw_write, os.path.basename(path)

        def counted(data):
            writes.setdefault(name, []).append(len(data))
            return raw(data)
        self._raw_write = counted
    monkeypatch.setattr(csvrow.LineLog, "__init__", counted_init)
    disk: list = []

    def look(k, eng):
        seen = {}
        for name, log in (("telemetry.csv", eng.sim.telemetry), ("sonar.csv", eng.sim.sonar_log)):
            with open(log.fh.name, "rb") as fh:
                seen[name] = fh.read()
        disk.append(seen)
    runs = {}
    for label, compiled, mix in (("py", False, None), ("c", True, None), ("mix", True, random.Random(5))):
        writes.clear()
        disk.clear()
        recorder.clear()
        logs, state, outcome, counts = _run(tmp_path, label, compiled, 300, mix=mix, before_tick=look)
        runs[label] = (logs, state, dict(writes), list(disk))
        for k, seen in enumerate(disk):
            for name, data in seen.items():
                assert logs[name].startswith(data) and data.endswith(b"\n"), (label, k, name)
            behind = logs["telemetry.csv"][len(seen["telemetry.csv"]):].count(b"\n")
            assert (300 - k) <= behind < (300 - k) + every, (label, k, behind)
        if compiled:
            assert counts[0] > 100, counts
    assert runs["py"][0] == runs["c"][0] == runs["mix"][0]
    assert runs["py"][2] == runs["c"][2] == runs["mix"][2]
    assert runs["py"][3] == runs["c"][3] == runs["mix"][3]
    assert len(runs["py"][2]["telemetry.csv"]) == 300 // every + 1      # every K ticks, and the rest at close


@pytest.mark.parametrize("where", ["between_ticks", "inside_the_world_step"])
def test_sigterm_leaves_every_line_written_either_way(tmp_path, monkeypatch, where):
    """SIGTERM with the engine's handlers (``install_signal_handlers(interrupt=True)``,
    as `engine.inproc.main` installs them) raises SystemExit wherever the run
    is, and the engine's ``finally`` (its close) hands the lines still waiting
    to the OS: the telemetry has a line for every tick that made one, the
    same bytes from the Python and the compiled tick."""
    import signal
    from sim.world import World as W
    step = W.step
    state = {"eng": None, "k": 0}

    def stepping(self, volts):
        if where == "inside_the_world_step" and state["k"] == 100:
            signal.raise_signal(signal.SIGTERM)
        return step(self, volts)
    monkeypatch.setattr(W, "step", stepping)

    def before(k, eng):
        state["k"] = k
        if k == 0:
            eng.sim.svc.install_signal_handlers(interrupt=True)
        if where == "between_ticks" and k == 100:
            signal.raise_signal(signal.SIGTERM)
    got = {}
    saved = {s: signal.getsignal(s) for s in (signal.SIGTERM, signal.SIGINT)}
    try:
        for label, compiled in (("py", False), ("c", True)):
            with pytest.raises(SystemExit):
                _run(tmp_path, label, compiled, 300, before_tick=before)
            with open(tmp_path / label / "telemetry.csv", "rb") as fh:
                got[label] = fh.read()
    finally:
        for s, h in saved.items():
            signal.signal(s, h)
    assert got["py"] == got["c"]
    assert got["c"].count(b"\n") == 1 + (100 if where == "between_ticks" else 101)


def test_pings_of_other_shapes_give_the_python_ticks_sonar_lines(tmp_path, recorder, monkeypatch):
    """The compiled tick makes the usual pings' sonar lines straight from them
    (a list of tuples of floats: sim/_csvrow.cc ``buffer_pings``); pings of
    any other shape (lists for tuples, a tuple of pings, a tuple subclass, a
    range that is a float subclass) take the rows' way, and every way gives the Python
    tick's bytes."""
    from sim.world import World as W
    step = W.step
    n = {"k": 0}

    class T(tuple):
        pass

    class F(float):
        pass

    def stepping(self, volts):
        pings = step(self, volts)
        n["k"] += 1
        shape = n["k"] % 5
        if pings and shape == 1:
            return [list(p) for p in pings]
        if pings and shape == 2:
            return tuple(pings)
        if pings and shape == 3:
            return [T(p) for p in pings]
        if pings and shape == 4:
            return [(p[0], p[1], F(p[2]), *p[3:]) for p in pings]
        return pings
    monkeypatch.setattr(W, "step", stepping)
    py, c = _both(tmp_path, recorder, 300)
    assert py[0]["sonar.csv"].count(b"\n") > 100
    # an odd shape's pings make the next tick's sonar request the Python tick's;
    # the compiled ticks are those after the usual pings, whose own step's pings
    # are each of the odd shapes in turn
    assert c[3][0] > 40, c[3]


def test_a_received_made_without_its_call_is_the_calls_and_a_changed_class_is_called(tmp_path, recorder,
                                                                                      monkeypatch):
    """The compiled tick makes the nav's `bridge.inproc.Received` without calling
    the class while the class is the one engine.fused found plain
    (engine/_fused.c ``received_new``: the same object, its ``msg`` the copy);
    an ``__init__`` put on the class mid-run is called for every later one
    (the class's version tag changed), and both runs are the Python run."""
    from bridge.inproc import Received
    assert fused._received_plain()["received_slot"] is Received.__dict__["msg"]
    calls = {"n": 0}
    plain_init = Received.__init__

    def counted_init(self, msg):
        calls["n"] += 1
        plain_init(self, msg)

    starts = []

    def before(k, eng):
        if k == 0:
            monkeypatch.setattr(Received, "__init__", plain_init)
            starts.append(calls["n"])
        if k == 150:
            monkeypatch.setattr(Received, "__init__", counted_init)
    py, c = _both(tmp_path, recorder, 300, before_tick=before)
    n_py, n_c = starts[1] - starts[0], calls["n"] - starts[1]
    # after tick 150 every Received goes through the new __init__ either way (the
    # Python path makes one for the estimate too, the compiled tick for the nav alone)
    assert n_py > 20 and n_c > 20
    assert c[3][0] > 250, c[3]


def test_a_received_class_that_is_not_plain_is_called():
    """`engine.fused._received_plain` finds nothing (the tick then calls the
    class) for a Received whose ``__init__`` does more, whose metaclass or
    ``__new__`` is another, or whose slot is not ``msg``."""
    from bridge import inproc
    orig = inproc.Received

    class Meta(type):
        pass
    others = []

    class MoreInit:
        __slots__ = ("msg",)

        def __init__(self, msg):
            self.msg = dict(msg)
    others.append(MoreInit)

    class OwnNew:
        __slots__ = ("msg",)

        def __new__(cls, msg):
            return object.__new__(cls)

        def __init__(self, msg):
            self.msg = msg
    others.append(OwnNew)
    others.append(Meta("WithMeta", (), {"__slots__": ("msg",), "__init__": orig.__init__}))

    class OtherSlot:
        __slots__ = ("message",)

        def __init__(self, msg):
            self.msg = msg
    others.append(OtherSlot)
    try:
        for cls in others:
            inproc.Received = cls
            assert all(v is None for v in fused._received_plain().values()), cls
    finally:
        inproc.Received = orig
    assert fused._received_plain()["received_init"] is orig.__dict__["__init__"]
