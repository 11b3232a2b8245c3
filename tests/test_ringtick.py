"""The world's usual tick on the services' lockstep ring in one C call
(sim/_ringtick.c, `sim.service._ring_step`) against `SimService.step`'s
Python lines, its reference:

- 600 ring ticks of tests/test_ring.py's `Levels` (the real execution and
  tactical services in threads): the same telemetry, sonar and fixes bytes,
  the same frames received by each level, the same counters, every tick
  taken by the compiled call;
- what is not usual is left to the Python lines before anything changed
  (a view, a ping without a finite heading, no relay, the in-process
  engine's tick, a subclass, a replaced send or handle_frames, a log that
  is not a plain LineLog, the compiled receive off), and what is rare after
  the sensors were asked for is handed to the Python code's own functions:
  a refusal, the timeout (with the deadline the compiled wait set) and a
  shutdown to `_ring_wait`, pings of another shape to `_sonar_lines`,
  contacts to `report_contacts`, the run's end to `check_end`;
- no references left behind; ``PHOENIX_RING_COMPILED=0`` loads none.
"""

from __future__ import annotations

import hashlib
import math
import os
import subprocess
import sys

import pytest
from compiled_helpers import assert_no_objects_left
from test_ring import Levels

import sim.service as sim_service
from bridge.client import BridgeAborted, BridgeRefused, RingTimeout

needs_ringtick = pytest.mark.skipif(sim_service._ring_step is None,
                                    reason="sim/_ringtick.so not built or switched off")

LOGS = ("telemetry.csv", "sonar.csv", "fixes.csv")


@pytest.fixture
def python_lines(monkeypatch):
    """A function that runs the world's ticks in Python (``_ring_step`` None) or compiled."""
    real = sim_service._ring_step

    def use(compiled: bool):
        monkeypatch.setattr(sim_service, "_ring_step", real if compiled else None)
    return use


def _recording(svc, got: list) -> None:
    """Every multipart message ``svc`` receives but the ring's set-up, without
    its sender's identity, into ``got``."""
    handle = svc.handle_frames

    def rec(frames):
        if not frames[-1].startswith(b'{"type":"ring"'):       # the set-up names the run's endpoints
            got.append(list(frames[1:]))
        return handle(frames)
    svc.handle_frames = rec


def _ticks(run_dir: str, compiled: bool, ticks: int, use) -> dict:
    os.makedirs(run_dir)
    use(compiled)
    taken = [0]
    if compiled:
        real = sim_service._ring_step

        def counting(ss):
            done = real(ss)
            taken[0] += done
            return done
        sim_service._ring_step = counting
    lv = Levels(run_dir)
    seen_exec, seen_tact = [], []
    _recording(lv.exec_svc, seen_exec)
    _recording(lv.ts.svc, seen_tact)
    try:
        lv.start()
        for _ in range(ticks):
            lv.ss.step()
        ss = lv.ss
        out = {"tick": ss.tick, "ring_seq": ss._ring_seq, "handed": ss._handed, "pings": ss.pings,
               "cost": sorted(ss.cost_s), "wall": ss.wall_first is not None and ss.wall_last >= ss.wall_first,
               "counts": [(s.handled, s.rejected) for s in (ss.svc, lv.exec_svc, lv.ts.svc)],
               "last_seq": ss.ring.last_seq, "dropped": ss.dropped_pings,
               "exec": seen_exec, "tact": seen_tact}
    finally:
        lv.close()
    for name in LOGS:
        with open(os.path.join(run_dir, name), "rb") as fh:
            out[name] = hashlib.md5(fh.read()).hexdigest()
    return out, taken[0]


@needs_ringtick
@pytest.mark.timeout(600)
def test_the_compiled_ring_tick_gives_the_python_ticks_bytes_messages_and_counters(tmp_path, python_lines):
    compiled, taken = _ticks(str(tmp_path / "c"), True, 600, python_lines)
    python, none = _ticks(str(tmp_path / "p"), False, 600, python_lines)
    assert taken == 600 and none == 0
    assert len(compiled["exec"]) > 600 and len(compiled["tact"]) >= 600     # the sensors, sonar, the fixes' navs
    for k in compiled:
        assert compiled[k] == python[k], k


def _started(tmp_path, **kw) -> Levels:
    lv = Levels(str(tmp_path), **kw)
    lv.start()
    lv.ss.step()
    return lv


def _state(ss) -> tuple:
    return (ss.tick, ss.ring.last_seq, ss._ring_seq, list(ss.pings), list(ss._handed), ss.dropped_pings,
            ss.svc.handled, dict(ss.cost_s), ss.wall_last)


class _World(sim_service.SimService):
    pass


def _unusual(what: str, lv: Levels):
    """Make ``lv``'s next tick one the compiled call must leave to the Python lines."""
    ss = lv.ss
    if what == "view":
        ss.view = object()
    elif what == "nan heading":
        ss.pings = ss.pings + [(ss.world.t_s, 0.1, 1.0, math.nan)]
    elif what == "ping of 5":
        ss.pings = ss.pings + [(ss.world.t_s, 0.1, 1.0, 0.0, 0.0)]
    elif what == "pings a tuple":
        ss.pings = tuple(ss.pings)
    elif what == "no relay":
        ss.relay = False
    elif what == "fused":
        ss.fused = lambda: False
    elif what == "subclass":
        ss.__class__ = _World
    elif what == "send replaced":
        ss.ring.send = ss.ring.send
    elif what == "handle_frames replaced":
        ss.svc.handle_frames = ss.svc.handle_frames
    elif what == "telemetry write replaced":
        ss.telemetry.write = ss.telemetry.write
    elif what == "sonar flush replaced":
        ss.sonar_log.flush = ss.sonar_log.flush
    elif what == "receive in Python":
        ss.svc.oneway_compiled = False
    elif what == "shortcut off":
        ss.svc.oneway_shortcut = False
    else:
        raise AssertionError(what)


UNUSUAL = ["view", "nan heading", "ping of 5", "pings a tuple", "no relay", "fused", "subclass", "send replaced",
           "handle_frames replaced", "telemetry write replaced", "sonar flush replaced", "receive in Python",
           "shortcut off"]


@needs_ringtick
@pytest.mark.parametrize("what", UNUSUAL)
def test_an_unusual_tick_is_left_to_the_python_lines_before_anything_changed(tmp_path, what):
    lv = _started(tmp_path)
    try:
        _unusual(what, lv)
        before = _state(lv.ss)
        assert sim_service._ring_step(lv.ss) is False
        assert _state(lv.ss) == before
    finally:
        lv.ss.view = None                        # the stand-in has no socket to close
        lv.close()


@needs_ringtick
def test_a_ping_without_heading_is_dropped_by_the_python_lines_then_the_ticks_are_compiled(tmp_path):
    lv = _started(tmp_path)
    try:
        ss = lv.ss
        ss.pings = ss.pings + [(ss.world.t_s, 0.1, 1.0, math.nan)]
        ss.step()
        assert ss.dropped_pings == 1 and ss.tick == 2
        assert sim_service._ring_step(ss) is True and ss.tick == 3
    finally:
        lv.close()


@pytest.mark.parametrize("compiled", [True, False], ids=["compiled", "python"])
def test_a_refusal_on_the_ring_stops_the_tick_as_in_python(tmp_path, compiled, python_lines):
    if compiled and sim_service._ring_step is None:
        pytest.skip("sim/_ringtick.so not built or switched off")
    python_lines(compiled)
    lv = _started(tmp_path)
    try:
        lv.ss._handed = [b"{not json"]
        with pytest.raises(BridgeRefused) as exc:
            lv.ss.step()
        assert exc.value.reason.startswith("attached message") and exc.value.field == ""
        assert lv.ss._ring_error is None and lv.ss.tick == 1
    finally:
        lv.close()


@needs_ringtick
def test_the_timeout_and_a_shutdown_go_to_the_python_wait_with_the_compiled_deadline(tmp_path):
    lv = _started(tmp_path, peer_timeout_s=0.5)
    calls = []
    try:
        ss = lv.ss
        wait = ss._ring_wait

        def recorded(seq, deadline=None, **kw):
            calls.append((seq, deadline, kw))
            return wait(seq, deadline, **kw)
        ss._ring_wait = recorded                 # an instance's attribute: the compiled wait calls it
        lv.ts.svc.stopping = True
        lv.threads[1].join(10)
        with pytest.raises(RingTimeout, match="tactical did not answer a ping"):
            ss.step()
        (seq, deadline, kw), = calls
        assert seq == ss._ring_seq and kw == {"_started": True} and isinstance(deadline, float)
        ss.svc.stopping = True
        with pytest.raises(BridgeAborted):
            ss.step()
        assert len(calls) == 2 and calls[1][2] == {"_started": True}
    finally:
        lv.close()


@needs_ringtick
def test_pings_of_another_shape_and_contacts_go_to_the_python_code(tmp_path):
    lv = _started(tmp_path)
    try:
        ss = lv.ss
        step = ss.world.step

        def listed(volts):                       # lists, not tuples: sim.service._sonar_lines writes them
            return [list(p) for p in step(volts)] + [[ss.world.t_s, 0.5, -1.0, 0.0]]
        ss.world.step = listed
        assert sim_service._ring_step(ss) is True
        ss.world.step = step
        assert sim_service._ring_step(ss) is False     # pings that are lists: the next tick in Python
        ss.step()
        contacts = []
        ss.report_contacts = lambda: contacts.append(ss.tick)
        ss.world.contact_log.append(object())
        try:
            assert sim_service._ring_step(ss) is True
        finally:
            ss.world.contact_log.pop()
        assert contacts == [3]
        ss.sonar_log.flush()
        with open(os.path.join(str(tmp_path), "sonar.csv"), encoding="utf-8") as fh:
            rows = fh.read().splitlines()
        assert sum(r.endswith(",0.5,-1.0,0") for r in rows) == 1      # written by _sonar_lines
    finally:
        lv.close()


@needs_ringtick
def test_the_run_ends_through_check_end(tmp_path):
    lv = _started(tmp_path)
    try:
        lv.ss.max_sim_time_s = lv.ss.world.t_s + 0.05
        assert sim_service._ring_step(lv.ss) is True
        assert lv.ss.ended and lv.ss.reason.startswith("max_sim_time_s")
    finally:
        lv.close()


@needs_ringtick
def test_the_compiled_ring_tick_leaves_no_references(tmp_path):
    lv = _started(tmp_path)
    try:
        def run(n):
            for _ in range(n):
                assert sim_service._ring_step(lv.ss) is True
        assert_no_objects_left(run, 2000, warm_up=500, slack=200)
    finally:
        lv.close()


@pytest.mark.process
def test_phoenix_ring_compiled_0_runs_the_python_lines():
    env = {k: v for k, v in os.environ.items() if not k.startswith("PHOENIX_")}
    code = "import sim.service as s; print(s._ring_step is None)"
    for switch, want in (("0", "True"), ("1", str(sim_service._ring_step is None))):
        out = subprocess.run([sys.executable, "-c", code], env={**env, "PHOENIX_RING_COMPILED": switch},
                             capture_output=True, text=True, timeout=120, check=True)
        assert out.stdout.strip() == want


@needs_ringtick
def test_a_module_executed_again_binds_its_own_objects(tmp_path):
    """The fork server imports sim.service, forgets it, and its child runs it
    again as ``__main__`` (run/zygote.py): the last execution's classes are
    the compiled tick's, and a world of an earlier one gets the Python lines."""
    import importlib.util
    spec = importlib.util.spec_from_file_location("sim._service_again", sim_service.__file__)
    again = importlib.util.module_from_spec(spec)
    lv = _started(tmp_path)
    try:
        spec.loader.exec_module(again)
        assert again._ring_step is sim_service._ring_step        # one C function, bound anew
        before = _state(lv.ss)
        assert sim_service._ring_step(lv.ss) is False            # a world of the earlier class
        assert _state(lv.ss) == before
    finally:
        sim_service._load_ring_step()                            # this module's objects again
        try:
            assert sim_service._ring_step(lv.ss) is True
        finally:
            lv.close()


@pytest.mark.parametrize("compiled", [True, False], ids=["compiled", "python"])
@pytest.mark.timeout(120)
def test_a_signal_during_the_wait_runs_its_handler_before_the_deadline(tmp_path, compiled, python_lines):
    """A signal that comes while the world waits on a silent ring, delivered
    to another thread (no poll of this one interrupted): its handler runs at
    the wait's next turn, as in the Python loop, so a SIGTERM's shutdown
    stops the tick at once, not at the peer timeout."""
    import signal
    import threading
    import time
    if compiled and sim_service._ring_step is None:
        pytest.skip("sim/_ringtick.so not built or switched off")
    python_lines(compiled)
    lv = _started(tmp_path, peer_timeout_s=30.0)
    ss = lv.ss
    calls = []
    old = signal.signal(signal.SIGUSR1, lambda signum, frame: setattr(ss.svc, "stopping", True))
    try:
        lv.ts.svc.stopping = True                # the tactical level gone: nothing comes back
        lv.threads[1].join(10)
        handle = lv.exec_svc.handle_frames

        def on_sensors(frames):                  # in the execution level's thread: this world waits
            os.kill(os.getpid(), signal.SIGUSR1)
            lv.exec_svc.handle_frames = handle
            return handle(frames)
        lv.exec_svc.handle_frames = on_sensors
        wait = ss._ring_wait

        def recorded(seq, deadline=None, **kw):
            calls.append(deadline is None or time.monotonic() < deadline)
            return wait(seq, deadline, **kw)
        ss._ring_wait = recorded
        signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGUSR1})    # delivered to another thread
        try:
            with pytest.raises(BridgeAborted):
                ss.step()
        finally:
            signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGUSR1})
        assert threading.current_thread() is threading.main_thread()
        assert calls in ([True], []) and ss.svc.stopping      # stopped before the deadline
    finally:
        signal.signal(signal.SIGUSR1, old)
        lv.close()


@pytest.mark.parametrize("compiled", [True, False], ids=["compiled", "python"])
def test_pings_changed_by_the_worlds_sensors_raise_as_in_python(tmp_path, compiled, python_lines):
    """The pings' list, checked before the world is asked for its sensors,
    read again after: an item that is no longer a ping (a world's call may
    run any code) raises ValueError as the Python lines' unpacking does,
    never a read of what is not there."""
    if compiled and sim_service._ring_step is None:
        pytest.skip("sim/_ringtick.so not built or switched off")
    python_lines(compiled)
    lv = _started(tmp_path)
    try:
        ss = lv.ss
        sensors = ss.world.sensors

        def changing():
            ss.pings.append((ss.world.t_s,))
            return sensors()
        ss.world.sensors = changing
        with pytest.raises(ValueError):
            ss.step()
        assert ss.tick == 1
    finally:
        lv.close()


@needs_ringtick
@pytest.mark.timeout(600)
@pytest.mark.parametrize("module", ["sim._ringtick", "bridge._oneway"])
def test_the_attribute_sites_read_and_write_as_the_generic_lookup(tmp_path, python_lines, module):
    """The attribute sites (common/_attrcache.h) of sim/_ringtick.c and of
    bridge/_oneway.c (receive's and send's, in the three services) against
    every read and write made by the generic lookup (the module's
    ``attr_cache(False)``): the same bytes, messages and counters."""
    import importlib
    mod = importlib.import_module(module)
    was = mod.attr_cache(False)
    try:
        generic, taken_g = _ticks(str(tmp_path / "g"), True, 300, python_lines)
    finally:
        mod.attr_cache(was)
    assert was is True
    assert mod.attr_cache() is True
    sited, taken_s = _ticks(str(tmp_path / "s"), True, 300, python_lines)
    assert taken_g == taken_s == 300
    for k in sited:
        assert sited[k] == generic[k], k


@needs_ringtick
@pytest.mark.timeout(600)
def test_the_world_time_is_read_as_its_getter_reads_it(tmp_path, python_lines, monkeypatch):
    """The compiled tick reads World.t_s's two attributes itself only while
    World.t_s is the property sim.world.plain_t_s() found; a World.t_s put
    in later is read through it, every tick, and the ticks are the same."""
    from sim import world as sim_world
    assert sim_world.plain_t_s() is sim_world.World.__dict__["t_s"]
    plain, taken_p = _ticks(str(tmp_path / "p"), True, 200, python_lines)
    original = sim_world.World.__dict__["t_s"]
    got = {"n": 0}

    def t_s(self):
        got["n"] += 1
        return original.fget(self)
    monkeypatch.setattr(sim_world.World, "t_s", property(t_s))
    assert sim_world.plain_t_s() is None
    read, taken_r = _ticks(str(tmp_path / "r"), True, 200, python_lines)
    assert taken_p == taken_r == 200
    assert got["n"] >= 2 * 200
    for k in plain:
        assert read[k] == plain[k], k


def _t_s_reads_with_getattribute(run_dir: str, compiled: bool, ticks: int, use) -> int:
    """How often ``world.t_s`` is asked of a world whose class (a World
    subclass) has its own __getattribute__, over ``ticks`` ring ticks."""
    from sim.world import World
    asked = [0]

    class Counting(World):
        def __getattribute__(self, name):
            if name == "t_s":
                asked[0] += 1
            return super().__getattribute__(name)

    os.makedirs(run_dir)
    use(compiled)
    lv = Levels(run_dir)
    try:
        lv.ss.world.__class__ = Counting
        lv.start()
        for _ in range(ticks):
            lv.ss.step()
    finally:
        lv.close()
    return asked[0]


@needs_ringtick
@pytest.mark.timeout(600)
def test_a_world_with_its_own_getattribute_is_asked_for_t_s_as_in_python(tmp_path, python_lines):
    """World.t_s is read without its getter only through the generic
    attribute lookup: a world's class with a __getattribute__ (or a
    __getattr__) sees every read of t_s, as the Python lines make them."""
    python = _t_s_reads_with_getattribute(str(tmp_path / "p"), False, 30, python_lines)
    compiled = _t_s_reads_with_getattribute(str(tmp_path / "c"), True, 30, python_lines)
    assert python >= 30
    assert compiled == python


@pytest.mark.process
@pytest.mark.timeout(300)
@pytest.mark.parametrize("src", ["sim/_ringtick.c", "bridge/_oneway.c", "bridge/_reqrep.c", "engine/_fused.c",
                                 "engine/_held.c"])
def test_the_code_for_other_versions_compiles_without_the_dicts_version_tag(tmp_path, src):
    """With common/_dictlayout.h's 3.11 layout off (``-DPHX_DICTLAYOUT=0``,
    the code CPython 3.12+ builds) nothing reads PyDictObject.ma_version_tag,
    deprecated in 3.12 and gone in 3.14: the file compiles with the field's
    name taken away after <Python.h>."""
    import shutil
    import sysconfig
    if shutil.which("cc") is None:
        pytest.skip("no C compiler")
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    pre = tmp_path / "no_version_tag.h"
    pre.write_text("#include <Python.h>\n#define ma_version_tag ma_version_tag_is_not_in_3_14\n")
    run = subprocess.run(["cc", "-fsyntax-only", "-std=c99", "-DPHX_DICTLAYOUT=0", "-include", str(pre),
                          "-I" + sysconfig.get_paths()["include"], os.path.join(root, src)],
                         capture_output=True, text=True, timeout=240)
    assert run.returncode == 0, run.stderr


def _own_write_after_a_meddling_key(run_dir: str, compiled: bool, ticks: int, use) -> int:
    """How often the telemetry log's own ``write`` is called over ``ticks``
    ring ticks, when a key of its instance dict that hashes as "write" puts
    a new dict with its own write in place of the dict, the first time it
    is compared."""
    from sim.csvrow import LineLog
    calls = [0]

    os.makedirs(run_dir)
    use(compiled)
    lv = Levels(run_dir)
    tel = lv.ss.telemetry

    def write(text):
        calls[0] += 1
        LineLog.write(tel, text)

    class Meddling:
        done = False

        def __hash__(self):
            return hash("write")

        def __eq__(self, other):
            if not Meddling.done:
                Meddling.done = True
                tel.__dict__ = {**{k: v for k, v in tel.__dict__.items() if k is not self}, "write": write}
            return False

    try:
        tel.__dict__[Meddling()] = 1
        lv.start()
        for _ in range(ticks):
            lv.ss.step()
    finally:
        lv.close()
    assert Meddling.done
    return calls[0]


@needs_ringtick
@pytest.mark.timeout(600)
def test_an_instance_dict_put_in_by_a_meddling_key_is_looked_into(tmp_path, python_lines):
    """The plain-log check (own_attr) remembers a dict found without
    ``write`` only for the dict it looked into: a key's __eq__ that puts
    another dict (with its own write) in its place during the look-up does
    not make the new dict's write pass unseen; its write is called as in
    the Python lines."""
    python = _own_write_after_a_meddling_key(str(tmp_path / "p"), False, 6, python_lines)
    compiled = _own_write_after_a_meddling_key(str(tmp_path / "c"), True, 6, python_lines)
    assert python >= 4
    assert compiled == python


@needs_ringtick
def test_bridge_oneway_receive_put_to_none_after_compiled_ticks_is_seen(tmp_path, monkeypatch):
    """The tick's reads of bridge.oneway.receive and send are remembered
    while the module's dict is unchanged (its version tag): a receive set
    to None after compiled ticks leaves the next tick to the Python lines,
    before anything changed; put back, the ticks are compiled again."""
    from bridge import oneway
    lv = _started(tmp_path)
    try:
        assert sim_service._ring_step(lv.ss) is True
        monkeypatch.setattr(oneway, "receive", None)
        before = _state(lv.ss)
        assert sim_service._ring_step(lv.ss) is False
        assert _state(lv.ss) == before
        monkeypatch.undo()
        assert sim_service._ring_step(lv.ss) is True
    finally:
        lv.close()
