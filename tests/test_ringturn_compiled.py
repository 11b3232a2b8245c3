"""The execution service's usual ``sensors`` turn on the lockstep ring in one
compiled call (execution/_ringturn.c ``SensorsTurn``) against its reference,
serve_level's Python handler: random runs of ring turns (navs attached on some
ticks, fixes among them, set-point and mode changes, a retried time, malformed
sensors) send the same frames on the ring and leave the same level, handler
and service state; every case it does not take goes to the Python handler
before anything changed; errors are the same; a replaced level method or
``send_bytes`` is called; no reference is left behind; a whole ring run writes
the same logs; ``PHOENIX_RING_COMPILED=0`` keeps the Python handler."""

from __future__ import annotations

import os
import random
import subprocess
import sys

import pytest
import zmq

from compiled_helpers import assert_no_objects_left, float_bytes
from bridge import oneway, wire
from bridge.service import DEFER, Pending, Service
from execution import service as exsvc

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

pytestmark = pytest.mark.skipif(exsvc.SENSORS_TURN is None,
                                reason="execution/_ringturn.so not built or switched off")

SONAR = b"\x00sonar bytes passed on as they are"


class Hop:
    """An execution service with its level and handlers, its ring open to a
    sink socket that keeps every frame sent; ``compiled``: the turn installed."""

    def __init__(self, run_dir: str, compiled: bool, monkeypatch):
        os.makedirs(run_dir, exist_ok=True)
        if not compiled:
            monkeypatch.setattr(exsvc, "SENSORS_TURN", None)
        self.svc = Service("execution", log=self.logged)
        self.logs: list = []
        self.level, self.fixes = exsvc.make_level(run_dir, "lockstep")
        self.idle = exsvc.serve_level(self.svc, self.level, "lockstep")
        self.sink = self.svc.ctx.socket(zmq.ROUTER)
        self.sink.setsockopt(zmq.LINGER, 0)
        self.sink.bind("tcp://127.0.0.1:*")
        ep = self.sink.getsockopt_string(zmq.LAST_ENDPOINT)
        assert self.svc.handlers["ring"]({"type": "ring", "seq": 1, "next": ep, "owner": ep}, None) == {"type": "ok"}
        self.svc.ring.layout = bool(oneway.FRAMES)
        if not compiled:
            monkeypatch.undo()
        self.handler = self.svc.handlers["sensors"]
        assert (type(self.handler) is exsvc.SENSORS_TURN) == compiled
        self.python = self.handler.python if compiled else self.handler
        self.got: list = []

    def logged(self, s):
        self.logs.append(s)

    def drain(self):
        import time
        deadline = time.monotonic() + 5.0
        want = self.svc.ring.last_seq
        while True:
            while self.sink.poll(0):
                self.got.append(self.sink.recv_multipart()[1:])
            if not self.got or int.from_bytes(self.got[-1][1][2:10], "little") >= want or time.monotonic() > deadline:
                if not self.sink.poll(50):
                    return

    def close(self):
        self.fixes.close()
        self.sink.close(0)
        self.svc.close()


def state(h: Hop):
    lvl = h.level
    wd, pred, de = lvl.watchdog, lvl.predictor, lvl.depth_est
    cells = dict(zip(h.python.__code__.co_freevars, (c.cell_contents for c in h.python.__closure__)))
    return float_bytes((
        (wd.nav_stamp, wd.frozen, wd._same, wd._last_gyro, wd.wall_fault),
        (lvl._gyro_ok, lvl._ctrl, lvl._v_vert, lvl._volts, lvl._holding, lvl._depth, lvl._psi, lvl._r,
         lvl._last_t, lvl.fault, lvl.mode, lvl.z_com, lvl.depth_com, lvl._last_reply and sorted(lvl._last_reply.items())),
        (de.t, de.d, de.w), (pred.fixes, len(pred._hist), list(pred._hist[-1]) if pred._hist else None),
        dict(cells["phase"]), list(cells["last_sensors_t"]), len(cells["waiting_navs"]),
        h.svc.handled, h.svc.rejected, h.svc.ring.last_seq))


def nav(t, mode="hold", com=(1.0, -0.5, 0.4), fix=None, phase="pose1"):
    m = {"type": "nav", "seq": 1, "t": t, "mode": mode, "X_com": com[0], "Y_com": com[1],
         "psi_com": com[2], "depth_com": 0.4, "Xdot_com": 0.0, "Ydot_com": 0.0, "psidot_com": 0.0,
         "Xddot_com": 0.0, "Yddot_com": 0.0, "psiddot_com": 0.0, "fix": fix is not None, "phase": phase}
    if fix is not None:
        m.update(fix_t=fix[0], fix_X=fix[1], fix_Y=fix[2], fix_var=fix[3])
    return m


def sensors(t, psi, r, depth, k=0, gyro_valid=True):
    return {"type": "sensors", "seq": k + 2, "tick": k, "t": t, "psi": psi, "r": r, "depth": depth,
            "gyro_valid": gyro_valid}


def pending(seq, attached=(), passed=(SONAR,), oneway_=True):
    return Pending([b"world", wire.ONEWAY], seq, "sensors", None, None, list(attached) if attached else (),
                   oneway_, list(passed))


def call(h: Hop, msg, pend):
    try:
        out = h.handler(msg, pend)
        return "DEFER" if out is DEFER else ("value", out)
    except Exception as exc:  # noqa: BLE001 - compared both ways
        return ("raised", type(exc).__name__, str(exc))


def random_turns(seed: int, n: int, malformed: bool = True):
    """(msg, pending) pairs of a random run: navs attached on about half the
    ticks (a fix on some, set-point and mode changes), a retried time, malformed
    sensors now and then."""
    rnd = random.Random(seed)
    t, psi, com, mode = 0.0, 0.1, (1.0, -0.5, 0.4), "hold"
    out = []
    for k in range(n):
        att = []
        if k and rnd.random() < 0.5:
            if rnd.random() < 0.05:
                com = (rnd.uniform(-1, 1), rnd.uniform(-1, 1), rnd.uniform(-1, 1))
            if rnd.random() < 0.02:
                mode = rnd.choice(["hold", "depth", "off", "hold"])
            fix = ((t - rnd.choice([0.0, 0.1, 0.3]), rnd.uniform(-1, 1), rnd.uniform(-1, 1), 0.01)
                   if rnd.random() < 0.1 else None)
            att = [nav(t, mode, com, fix, phase=f"p{k % 3}")]
        if not (k and rnd.random() < 0.03):
            t = round(t + 0.1, 10)                # else the same time again: a retry
        psi += rnd.uniform(-0.02, 0.02)
        msg = sensors(t, psi, rnd.uniform(-0.1, 0.1), 0.4 + rnd.uniform(-0.01, 0.01), k)
        if rnd.random() < 0.02 and malformed:
            del msg["depth"]                       # refused by the level
        out.append((msg, att, k + 2))
    return out


def run_both(tmp_path, monkeypatch, turns):
    a = Hop(str(tmp_path / "a"), True, monkeypatch)
    b = Hop(str(tmp_path / "b"), False, monkeypatch)
    try:
        for msg, att, seq in turns:
            ra = call(a, dict(msg), pending(seq, [dict(x) for x in att]))
            rb = call(b, dict(msg), pending(seq, [dict(x) for x in att]))
            assert ra == rb
            assert state(a) == state(b)
        a.drain()
        b.drain()
        assert a.got == b.got and len(a.got) > 0
        return a, b
    finally:
        a.close()
        b.close()


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_random_turns_send_and_leave_what_the_python_handler_does(tmp_path, monkeypatch, seed):
    a, b = run_both(tmp_path, monkeypatch, random_turns(seed, 600))
    with open(tmp_path / "a" / "fixes.csv", "rb") as fa, open(tmp_path / "b" / "fixes.csv", "rb") as fb:
        assert fa.read() == fb.read()
    assert len(a.got) >= 550


def test_the_turn_is_taken_and_the_python_handler_is_not_called(tmp_path, monkeypatch):
    h = Hop(str(tmp_path / "a"), True, monkeypatch)
    try:
        called = []
        py = h.handler.python
        h.handler = exsvc.SENSORS_TURN(python=lambda m, p: called.append(1) or py(m, p), service=h.svc,
                                       level=h.level, **{k: v for k, v in turn_cells(h).items()})
        for msg, att, seq in random_turns(4, 300, malformed=False):
            assert call(h, msg, pending(seq, att)) == "DEFER"
        assert called == []
        h.drain()
        assert len(h.got) == 300
    finally:
        h.close()


def turn_cells(h: Hop) -> dict:
    cells = dict(zip(h.python.__code__.co_freevars, (c.cell_contents for c in h.python.__closure__)))
    return dict(phase=cells["phase"], last_t=cells["last_sensors_t"], waiting=cells["waiting_navs"],
                release=cells["release_navs"], defer=DEFER, pending_type=Pending,
                send_bytes=exsvc.Sender.send_bytes, oneway=oneway, t_eps=exsvc.T_EPS_S)


DECLINED = {
    "not one way": lambda m, a, s: (m, pending(s, a, oneway_=False)),
    "no Pending": lambda m, a, s: (m, type("P", (), {"oneway": True, "attached": (), "passed": [SONAR], "seq": s,
                                                      "envelope": [b"w", wire.ONEWAY], "local": None,
                                                      "request_type": "sensors"})()),
    "nothing passed": lambda m, a, s: (m, pending(s, a, passed=())),
    "two passed": lambda m, a, s: (m, pending(s, a, passed=(SONAR, SONAR))),
    "a str passed": lambda m, a, s: (m, pending(s, a, passed=("sonar",))),
    "two navs": lambda m, a, s: (m, pending(s, [nav(0.3), nav(0.3)])),
    "an estimate_query": lambda m, a, s: (m, pending(s, [{"type": "estimate_query", "seq": 0}])),
    "a nav of a later tick": lambda m, a, s: (m, pending(s, [nav(0.9)])),
    "a nav of an int time": lambda m, a, s: (m, pending(s, [dict(nav(0.3), t=0)])),
    # with no nav (with one the flag is read after it, as the handler reads it:
    # test_the_gyro_flag_is_read_after_the_attached_nav_as_in_python)
    "gyro not valid": lambda m, a, s: (dict(m, gyro_valid=False), pending(s)),
    "gyro_valid 1": lambda m, a, s: (dict(m, gyro_valid=1), pending(s)),
    "a dict subclass": lambda m, a, s: (type("D", (dict,), {})(m), pending(s, a)),
    "a nav dict subclass": lambda m, a, s: (m, pending(s, [type("D", (dict,), {})(nav(0.3))])),
}


@pytest.mark.parametrize("case", sorted(DECLINED) + ["no ring", "held navs", "keyword call"])
def test_what_it_does_not_take_goes_to_the_python_handler_before_anything_changes(tmp_path, monkeypatch, case):
    h = Hop(str(tmp_path / "a"), True, monkeypatch)
    try:
        for msg, att, seq in random_turns(5, 4):   # some ticks first: a time handled, a nav taken
            assert call(h, msg, pending(seq, att)) == "DEFER"
        seen = []
        before = state(h)
        turn = exsvc.SENSORS_TURN(python=lambda msg, pending: seen.append((msg, pending)) or "python", service=h.svc,
                                  level=h.level, **turn_cells(h))
        msg = sensors(0.5, 0.1, 0.0, 0.4, 9)
        if case in DECLINED:
            m, p = DECLINED[case](msg, [nav(0.3)], 11)
            assert turn(m, p) == "python" and seen == [(m, p)]
        elif case == "no ring":
            ring = h.svc.ring
            h.svc.ring = None
            p = pending(11)
            assert turn(msg, p) == "python" and seen == [(msg, p)]
            h.svc.ring = ring
        elif case == "held navs":
            cells = turn_cells(h)
            cells["waiting"].append(("held", None, 0.0))
            p = pending(11)
            assert turn(msg, p) == "python" and seen == [(msg, p)]
            cells["waiting"].clear()
        else:
            p = pending(11)
            assert turn(msg, pending=p) == "python" and seen == [(msg, p)]
        assert state(h) == before
    finally:
        h.close()


def test_errors_are_the_python_handlers(tmp_path, monkeypatch):
    turns = random_turns(6, 40)
    bad = [(dict(sensors(99.0, 0.1, 0.0, 0.4), t="x"), [], 500),       # refused by the level
           (sensors(99.1, 0.1, 0.0, 0.4), [dict(nav(0.0), mode="fly")], 501),   # a bad nav
           (sensors(99.2, 0.1, 0.0, 0.4), [], 502)]
    run_both(tmp_path, monkeypatch, turns + bad)


def test_replaced_level_methods_and_send_bytes_are_called(tmp_path, monkeypatch):
    for compiled in (True, False):
        h = Hop(str(tmp_path / str(compiled)), compiled, monkeypatch)
        try:
            seen = []
            lvl = h.level
            real_s, real_e, real_n = lvl.on_sensors, lvl.estimate, lvl.on_nav
            lvl.on_sensors = lambda msg: seen.append("s") or real_s(msg)
            lvl.estimate = lambda: seen.append("e") or real_e()
            lvl.on_nav = lambda msg, reply=True: seen.append(("n", reply)) or real_n(msg, reply=reply)
            ring = h.svc.ring
            real_b = ring.send_bytes
            ring.send_bytes = lambda data, seq, attach=(), passed=(): seen.append(
                ("b", data, seq, attach[0]["type"], passed[0]["type"])) or real_b(data, seq, attach, passed)
            want = []
            for msg, att, seq in random_turns(7, 6, malformed=False):
                assert call(h, msg, pending(seq, att)) == "DEFER"
                want += [("n", False)] * len(att) + ["s", "e", ("b", SONAR, seq, "estimate", "actuators")]
            assert seen == want and ("n", False) in want, compiled
        finally:
            h.close()


def test_the_python_send_when_the_compiled_one_is_off(tmp_path, monkeypatch):
    turns = random_turns(8, 30)
    monkeypatch.setattr(oneway, "send", None)
    run_both(tmp_path, monkeypatch, turns)


def test_no_reference_is_left_behind(tmp_path, monkeypatch):
    assert_turns_leave_nothing(tmp_path, monkeypatch, random_turns(9, 4200))


def assert_turns_leave_nothing(tmp_path, monkeypatch, turns):
    h = Hop(str(tmp_path / "a"), True, monkeypatch)
    pos = [0]
    try:
        def run(n):
            for msg, att, seq in turns[pos[0]:pos[0] + n]:
                call(h, msg, pending(seq, att))
            pos[0] += n
            h.drain()
            h.got.clear()
        assert_no_objects_left(run, 2000, warm_up=2000)
    finally:
        h.close()


@pytest.mark.timeout(600)
def test_a_ring_run_writes_the_same_logs(tmp_path, monkeypatch):
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    from test_ring import _ticks
    real, made = exsvc.SENSORS_TURN, []

    def turn(**kw):
        made.append(real(**kw))
        return made[-1]
    monkeypatch.setattr(exsvc, "SENSORS_TURN", turn)
    compiled = _ticks(str(tmp_path / "c"), True, 300)
    assert len(made) == 1                          # put in place when the ring opened
    monkeypatch.setattr(exsvc, "SENSORS_TURN", None)
    assert compiled == _ticks(str(tmp_path / "p"), True, 300)


@pytest.mark.process
def test_the_switch_keeps_the_python_handler():
    code = ("import execution.service as s; print(s.SENSORS_TURN)")
    env = dict(os.environ, PHOENIX_RING_COMPILED="0", PYTHONPATH=ROOT)
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=60)
    assert out.stdout.strip() == "None", out.stderr


def odd_turn_both_ways(tmp_path, monkeypatch, seed, odd):
    """Some usual turns on both handlers, then ``odd(h)`` on each (its turns'
    outcomes): the same outcomes, state and frames sent; the outcomes."""
    a = Hop(str(tmp_path / "a"), True, monkeypatch)
    b = Hop(str(tmp_path / "b"), False, monkeypatch)
    try:
        for msg, att, seq in random_turns(seed, 5, malformed=False):
            assert call(a, dict(msg), pending(seq, att)) == call(b, dict(msg), pending(seq, att)) == "DEFER"
        got = [odd(h) for h in (a, b)]
        assert got[0] == got[1]
        assert state(a) == state(b)
        a.drain()
        b.drain()
        assert a.got == b.got
        return got[0]
    finally:
        a.close()
        b.close()


@pytest.mark.parametrize("where", ["nav", "sensors"])
def test_a_key_whose_comparison_changes_a_message_is_met_as_in_python(tmp_path, monkeypatch, where):
    from compiled_helpers import meddled_message

    def odd(h):
        t = h.level._last_t
        if where == "nav":
            n = meddled_message("type", "t", "X_com", **nav(t))
            return call(h, sensors(t + 0.1, 0.1, 0.0, 0.4, 9), pending(20, [n]))
        m = meddled_message("gyro_valid", "depth", "t", **sensors(t + 0.1, 0.1, 0.0, 0.4, 9))
        return call(h, m, pending(20, [nav(t)]))
    odd_turn_both_ways(tmp_path, monkeypatch, 10, odd)


class Raiser:
    """A key that hashes as ``probe`` and, once armed, raises when compared
    (a lookup of ``probe`` meets it: it is first in the probe's sequence)."""

    def __init__(self, probe):
        self.probe, self.armed = probe, False

    def __hash__(self):
        return hash(self.probe)

    def __eq__(self, other):
        if self.armed:
            raise RuntimeError(f"compared with {other!r}")
        return False


def raising_message(probe, **fields):
    key = Raiser(probe)
    m = {key: 0}
    m.update(fields)
    key.armed = True
    return m


def test_a_nav_whose_phase_lookup_raises_raises_as_in_python(tmp_path, monkeypatch):
    # take_attached_nav's msg.get("phase", "") raises what the lookup raises
    def odd(h):
        t = h.level._last_t
        return call(h, sensors(t + 0.1, 0.1, 0.0, 0.4, 9), pending(20, [raising_message("phase", **nav(t))]))
    assert odd_turn_both_ways(tmp_path, monkeypatch, 11, odd)[0] == "raised"


@pytest.mark.parametrize("gyro", [False, 0, None, 1, "missing", "by on_nav"])
def test_the_gyro_flag_is_read_after_the_attached_nav_as_in_python(tmp_path, monkeypatch, gyro):
    # the handler reads msg["gyro_valid"] after the nav is taken: what the nav's
    # taking did to the message is what it meets (here a replaced on_nav that
    # flags the gyro), and an invalid gyro then stands for NaNs
    def odd(h):
        t = h.level._last_t
        m = sensors(t + 0.1, 0.1, 0.0, 0.4, 9)
        if gyro == "missing":
            del m["gyro_valid"]
        elif gyro == "by on_nav":
            real = h.level.on_nav
            h.level.on_nav = lambda msg, reply=True: m.update(gyro_valid=False) or real(msg, reply=reply)
        else:
            m["gyro_valid"] = gyro
        got = [call(h, m, pending(20, [nav(t)])), m]
        h.level.__dict__.pop("on_nav", None)
        for msg, att, seq in random_turns(12, 8, malformed=False)[5:]:
            got.append(call(h, dict(msg, t=msg["t"] + 1.0), pending(seq + 20, att)))
        return got
    odd_turn_both_ways(tmp_path, monkeypatch, 12, odd)


def test_an_invalid_gyro_after_a_nav_leaves_no_reference_behind(tmp_path, monkeypatch):
    assert_turns_leave_nothing(tmp_path, monkeypatch, [(dict(msg, gyro_valid=False), att, seq)
                                                       for msg, att, seq in random_turns(13, 4200, malformed=False)])
