"""The tactical level's usual ring turn in one C call (tactical/_ringturn.c,
the service's ``sonar`` handler) against `TacticalService.on_sonar`, its
Python reference:

- 600 ring ticks of tests/test_ring.py's `Levels` (the real services in
  threads): the same messages sent by the tactical level (head command,
  actuators passed on, navs), the same frames received by each level, the
  same logs, counters and navigator state, every turn compiled;
- the sonar and estimates of such a run played into two services with a
  stand-in ring and execution client, tick by tick, with held ticks, events,
  a short nav period, fixes sent to the execution level: the same answers,
  sends, requests and state (the service's and the navigator's) bit for bit,
  with the attribute sites on and off;
- what is not the ring's usual turn goes to the Python on_sonar before
  anything changed (another Pending, no execution peer, a request that did
  not come one way, no ring, other counts of attached and passed messages,
  a service of another class); replaced methods and a compiled tick switched
  off are called as the Python calls them; errors are the Python's;
- no references left behind; ``PHOENIX_RING_COMPILED=0`` loads none; a
  module executed again binds its own objects.
"""

from __future__ import annotations

import copy
import hashlib
import importlib.util
import os
import struct
import subprocess
import sys

import pytest
from compiled_helpers import NeverEqual, assert_no_objects_left
from test_ring import Levels

import tactical.navigator as navigator
import tactical.service as tservice
from bridge import oneway
from bridge.service import DEFER, Pending
from tactical.errors import TacticalInputError
from tactical.navigator import TacticalNavigator
from tactical.service import TacticalService

needs_turn = pytest.mark.skipif(tservice._ringturn is None, reason=f"not compiled: {tservice.RINGTURN_REASON}")


@pytest.fixture(autouse=True)
def _this_module_bound():
    """The compiled turn bound to this module's objects (a test elsewhere may
    have run tactical.service again, whose classes it then serves)."""
    if tservice._ringturn is not None:
        tservice._load_ringturn()


def _bits(v):
    """A value as exact bits: floats by their bytes, dicts item by item in
    their order, lists, tuples and deques item by item (tagged), bytes as
    they are, the rest by type and repr."""
    if type(v) is float:
        return ("f", struct.pack("<d", v))
    if isinstance(v, dict):
        return ("d", tuple((k, _bits(x)) for k, x in v.items()))
    if isinstance(v, (list, tuple)) or type(v).__name__ == "deque":
        return (type(v).__name__, tuple(_bits(x) for x in v))
    if isinstance(v, (bytes, str, int, bool)) or v is None:
        return (type(v).__name__, v)
    return ("r", type(v).__name__, repr(v))


def _python_handler(ts) -> None:
    """``ts``'s sonar handler the Python on_sonar (the reference)."""
    ts.svc.on("sonar", ts.on_sonar, attached=("estimate",))


def _service_state(ts) -> tuple:
    nav = ts.nav
    return _bits((ts._last_nav_key, ts._ticks_since_nav, ts._last_est, list(ts.events), ts.awaiting_ack,
                  ts.held_tick is None, ts.last_event, nav.state(), dict(nav.counters), nav.t, nav._tick_fix,
                  nav._fixes, nav._est, nav.manager.mode, nav.manager.center_rad, nav.manager.width_rad,
                  ts.svc.handled, ts.svc.rejected))


# -- the ring of threads ------------------------------------------------------

def _recording(svc, got: list) -> None:
    """Every multipart message ``svc`` receives but the ring's set-up, without
    its sender's identity, into ``got``."""
    handle = svc.handle_frames

    def rec(frames):
        if not frames[-1].startswith(b'{"type":"ring"'):
            got.append(list(frames[1:]))
        return handle(frames)
    svc.handle_frames = rec


def _run(lv, ticks: int) -> None:
    """``ticks`` ring ticks of ``lv``, closed after."""
    try:
        lv.start()
        for _ in range(ticks):
            lv.ss.step()
    finally:
        lv.close()


def _ring_ticks(run_dir: str, compiled: bool, ticks: int, monkeypatch) -> dict:
    os.makedirs(run_dir)
    lv = Levels(run_dir)
    if not compiled:
        _python_handler(lv.ts)
    sent, seen_exec, seen_tact = [], [], []
    real_send = oneway.send

    def recorded(sender, first, seq, attach, passed):
        if sender is lv.ts.svc.ring:
            sent.append(_bits((copy.deepcopy(first), seq, list(attach), copy.deepcopy(list(passed)))))
        return real_send(sender, first, seq, attach, passed)
    if real_send is not None:
        monkeypatch.setattr(oneway, "send", recorded)
    _recording(lv.exec_svc, seen_exec)
    _recording(lv.ts.svc, seen_tact)
    before = tservice._ringturn.counts() if tservice._ringturn else (0, 0)
    try:
        _run(lv, ticks)
    finally:
        monkeypatch.setattr(oneway, "send", real_send)
    after = tservice._ringturn.counts() if tservice._ringturn else (0, 0)
    out = {"sent": sent, "exec": seen_exec, "tact": seen_tact, "state": _service_state(lv.ts),
           "world": (lv.ss.tick, lv.ss.ring_seq if hasattr(lv.ss, "ring_seq") else lv.ss._ring_seq,
                     list(lv.ss._handed), lv.ss.svc.handled, lv.exec_svc.handled),
           "turns": (after[0] - before[0], after[1] - before[1])}
    for name in ("telemetry.csv", "sonar.csv", "fixes.csv"):
        with open(os.path.join(run_dir, name), "rb") as fh:
            out[name] = hashlib.md5(fh.read()).hexdigest()
    return out


@needs_turn
@pytest.mark.timeout(600)
def test_the_compiled_turn_sends_and_leaves_what_the_python_on_sonar_does(tmp_path, monkeypatch):
    compiled = _ring_ticks(str(tmp_path / "c"), True, 600, monkeypatch)
    python = _ring_ticks(str(tmp_path / "p"), False, 600, monkeypatch)
    assert compiled["turns"] == (600, 0) and python["turns"] == (0, 0)
    assert len(compiled["sent"]) == 600 and len(compiled["tact"]) == 601       # and the ring_frames set-up
    handed = sum(1 for s in compiled["sent"] if s[1][3][1])          # a nav passed on with the head command
    assert 100 < handed < 600
    for k in compiled:
        if k != "turns":
            assert compiled[k] == python[k], k


# -- the turns played into stand-ins -------------------------------------------

class _Ring:
    """A stand-in for the ring's Sender (not one: the compiled turn then calls
    the Python _send_on_ring, which calls this send)."""

    def __init__(self, log):
        self.log, self.fail = log, None

    def send(self, msg, seq=None, attach=(), passed=()):
        if self.fail:
            raise self.fail
        self.log.append(("send", _bits((copy.deepcopy(msg), seq, list(attach), copy.deepcopy(list(passed))))))
        return seq


class _Execution:
    """A stand-in for the execution client: a nav's request answered with a
    copy of the last estimate given."""

    def __init__(self, log):
        self.log, self.est = log, None

    def request(self, type, **fields):
        self.log.append(("request", type, _bits(fields)))
        return dict(self.est)

    def close(self):
        pass


def _recorded_turns(tmp_path, ticks: int) -> list:
    """The sonar, attached estimate, passed actuators and seq of each tactical
    turn of a ring run of ``ticks`` ticks."""
    os.makedirs(str(tmp_path / "rec"))
    lv = Levels(str(tmp_path / "rec"))
    turns = []
    python = lv.ts.on_sonar

    def rec(msg, pending):
        turns.append((copy.deepcopy(msg), copy.deepcopy(list(pending.attached)), list(pending.passed), pending.seq))
        return python(msg, pending)
    lv.ts.svc.on("sonar", rec, attached=("estimate",))
    _run(lv, ticks)
    return turns


@pytest.fixture(scope="module")
def turns(tmp_path_factory):
    return _recorded_turns(tmp_path_factory.mktemp("turns"), 400)


def _stand_in_service():
    """A TacticalService as tests/test_ring.py's Levels sets it up (pose 1
    held, no strategic level), with a stand-in ring and execution client."""
    from engine.bench import HOLD
    ts = TacticalService(mode="lockstep")
    ts.svc.log = lambda s: None
    ts.nav.on_directive({"type": "directive", "seq": 1, **HOLD})
    ts.phase = HOLD["phase"]
    ts.awaiting_ack = False
    log = []
    ts.svc.ring = _Ring(log)
    ts.execution = _Execution(log)
    return ts, log


def _pending(seq, attached, passed, cls=Pending, **kw):
    return cls([b"peer", b"ow"], seq, "sonar", None, None, attached, True, passed, **kw)


def _play(ts, log, turns, handler, every=None) -> list:
    """Each recorded turn into ``ts`` through ``handler``; ``every(i, ts)``
    first when given. The answer, log and state of each turn."""
    out = []
    for i, (msg, attached, passed, seq) in enumerate(turns):
        if every:
            every(i, ts)
        ts.execution.est = attached[0]
        m, a = copy.deepcopy(msg), copy.deepcopy(attached)
        try:
            r = handler(ts, m, _pending(seq, a, list(passed)))
            res = ("ok", r is DEFER, _bits(r) if r is not DEFER else None)
        except Exception as exc:          # noqa: BLE001 - compared
            res = ("raised", type(exc).__name__, str(exc))
        out.append((res, list(log), _service_state(ts),
                    _bits(ts.held_tick[1:]) if ts.held_tick else None))
        log.clear()
    return out


def _variations(i, ts):
    """Held ticks (released a few turns later), a short nav period, events
    left queued, a directive waiting: the turn's other branches."""
    if i % 37 == 5:
        ts.awaiting_ack = True
    if i % 37 == 8:
        ts.awaiting_ack = False
        ts._release_tick()
    if i % 50 == 20:
        ts.nav_period_ticks = 2 if ts.nav_period_ticks == 5 else 5
    if i % 61 == 30:
        ts.events.append({"type": "event", "kind": "heartbeat", "t": 0.0})


def _compiled(ts, msg, pending):
    return tservice._ringturn.on_sonar(ts, msg, pending)


def _python(ts, msg, pending):
    return TacticalService.on_sonar(ts, msg, pending)


@needs_turn
@pytest.mark.parametrize("sites", [True, False], ids=["sites", "generic"])
def test_played_turns_give_the_python_answers_sends_and_state_bit_for_bit(turns, sites):
    tservice._ringturn.attr_cache(sites)
    a, la = _stand_in_service()
    b, lb = _stand_in_service()
    try:
        n0 = tservice._ringturn.counts()
        got = _play(a, la, turns, _compiled, _variations)
        n1 = tservice._ringturn.counts()
        want = _play(b, lb, turns, _python, _variations)
        assert n1[0] - n0[0] == len(turns) and n1[1] == n0[1]
        assert got == want
        kinds = {e[0] for t in got for e in t[1]}
        assert kinds == {"send", "request"}                     # navs with a fix went to the execution level
        assert sum(t[3] is not None for t in got) > 10          # held ticks
        assert any(t[0][1] is True for t in got)
    finally:
        tservice._ringturn.attr_cache(True)
        for ts in (a, b):
            ts.svc.ring = None
            ts.svc.close()


def _twins():
    a, la = _stand_in_service()
    b, lb = _stand_in_service()
    return (a, la), (b, lb)


def _close(*tss):
    for ts in tss:
        ts.svc.ring = None
        ts.svc.close()


class _OtherPending(Pending):
    __slots__ = ()


class _OtherService(TacticalService):
    pass


def _unusual(what, ts, msg, attached, passed, seq):
    """The call the compiled turn must leave to the Python on_sonar."""
    p = _pending(seq, attached, passed)
    if what == "another Pending":
        p = _pending(seq, attached, passed, cls=_OtherPending)
    elif what == "no execution peer":
        ts.execution = None
    elif what == "not one way":
        got = []
        p = Pending([b"peer", b"rq"], seq, "sonar", None, lambda *a: got.append(a), attached, False, [])
    elif what == "no ring":
        ts.svc.ring = None
    elif what == "two attached":
        p = _pending(seq, attached + attached, passed)
    elif what == "none passed":
        p = _pending(seq, attached, [])
    elif what == "oneway 1":
        p.oneway = 1
    else:
        raise AssertionError(what)
    return p


UNUSUAL = ["another Pending", "no execution peer", "not one way", "no ring", "two attached", "none passed", "oneway 1"]


@needs_turn
@pytest.mark.parametrize("what", UNUSUAL)
def test_what_is_not_the_usual_turn_goes_to_the_python_on_sonar(turns, what):
    (a, la), (b, lb) = _twins()
    try:
        msg, attached, passed, seq = turns[3]
        results = []
        for ts, handler in ((a, _compiled), (b, _python)):
            ts.execution.est = attached[0]
            p = _unusual(what, ts, copy.deepcopy(msg), copy.deepcopy(attached), list(passed), seq)
            n0 = tservice._ringturn.counts()
            try:
                r = handler(ts, copy.deepcopy(msg), p)
                res = ("ok", _bits(r) if r is not DEFER else "DEFER")
            except Exception as exc:      # noqa: BLE001 - compared
                res = ("raised", type(exc).__name__, str(exc))
            n1 = tservice._ringturn.counts()
            results.append((res, _service_state(ts), n1[0] - n0[0], n1[1] - n0[1]))
        assert results[0][:2] == results[1][:2]
        assert results[0][2:] == (0, 1) and results[1][2:] == (0, 0)
    finally:
        _close(a, b)


@needs_turn
def test_a_service_of_another_class_gets_its_class_on_sonar(turns):
    ts = _OtherService(mode="lockstep")
    calls = []
    _OtherService.on_sonar = lambda self, msg, pending: calls.append(msg["tick"]) or "python"
    try:
        msg, attached, passed, seq = turns[0]
        assert tservice._ringturn.on_sonar(ts, msg, _pending(seq, attached, passed)) == "python"
        assert calls == [msg["tick"]]
        assert ts.sonar_path == "Python"            # and its own handler is the Python method
    finally:
        del _OtherService.on_sonar
        ts.svc.close()


@needs_turn
def test_replaced_methods_and_a_switched_off_tick_are_called_as_the_python_calls_them(turns, monkeypatch):
    (a, la), (b, lb) = _twins()
    try:
        calls = []
        for ts in (a, b):
            on_sonar, on_estimate, send_on_ring = ts.nav.on_sonar, ts.nav.on_estimate, ts._send_on_ring
            ts.nav.on_sonar = lambda msg, f=on_sonar: calls.append("sonar") or f(msg)
            ts.nav.on_estimate = lambda est, f=on_estimate: calls.append("estimate") or f(est)
            ts._send_on_ring = lambda *args, f=send_on_ring: calls.append("send") or f(*args)
        got = _play(a, la, turns[:40], _compiled)
        n = len(calls)
        want = _play(b, lb, turns[:40], _python)
        assert got == want and n == len(calls) - n == 120
        for ts in (a, b):
            for name in ("on_sonar", "on_estimate"):
                delattr(ts.nav, name)
            del ts._send_on_ring
        # the navigator's compiled ticks off: its Python references, through the compiled turn
        monkeypatch.setattr(navigator, "_sonar_c", None)
        monkeypatch.setattr(navigator, "_estimate_c", None)
        got = _play(a, la, turns[40:80], _compiled)
        want = _play(b, lb, turns[40:80], _python)
        assert got == want
        # the class's methods replaced
        seen = []
        real = TacticalNavigator.on_estimate
        monkeypatch.setattr(TacticalNavigator, "on_estimate", lambda self, est: seen.append(1) or real(self, est))
        got = _play(a, la, turns[80:100], _compiled)
        want = _play(b, lb, turns[80:100], _python)
        assert got == want and len(seen) == 40
    finally:
        _close(a, b)


@needs_turn
@pytest.mark.parametrize("how", ["set", "object.__setattr__, a name not interned"])
def test_the_ring_s_sender_replaced_on_the_instance_is_called(tmp_path, how):
    """The Sender's few attributes are kept inline: ``ring.send = f`` interns
    the name; object.__setattr__ keeps the str it is given, so the shared
    keys then hold a "send" that is not the interned one."""
    lv = Levels(str(tmp_path))
    try:
        lv.start()
        lv.ss.step()
        ring = lv.ts.svc.ring
        calls = []
        send = ring.send
        replaced = lambda *a, **kw: calls.append(kw["seq"]) or send(*a, **kw)   # noqa: E731
        if how == "set":
            ring.send = replaced
        else:
            name = "".join(list("send"))
            assert name == "send" and name is not sys.intern(name)
            object.__setattr__(ring, name, replaced)
        for _ in range(5):
            lv.ss.step()
        assert len(calls) == 5
    finally:
        lv.close()


@needs_turn
def test_errors_are_the_python_s_with_the_state_it_leaves(turns):
    (a, la), (b, lb) = _twins()
    try:
        msg, attached, passed, seq = turns[10]
        bad = {k: v for k, v in msg.items() if k != "t"}
        out = []
        for ts, handler in ((a, _compiled), (b, _python)):
            ts.execution.est = attached[0]
            with pytest.raises(TacticalInputError) as exc:
                handler(ts, copy.deepcopy(bad), _pending(seq, copy.deepcopy(attached), list(passed)))
            out.append((str(exc.value), _service_state(ts)))
        assert out[0] == out[1]
        out = []
        for ts, log, handler in ((a, la, _compiled), (b, lb, _python)):
            ts.svc.ring.fail = RuntimeError("the ring is down")
            with pytest.raises(RuntimeError, match="the ring is down"):
                handler(ts, copy.deepcopy(msg), _pending(seq + 1, copy.deepcopy(attached), list(passed)))
            out.append(_service_state(ts))
        assert out[0] == out[1]
    finally:
        _close(a, b)


@needs_turn
def test_the_compiled_turn_leaves_no_references(turns):
    ts, log = _stand_in_service()
    try:
        def run(n):
            for i in range(n):
                msg, attached, passed, seq = turns[i % len(turns)]
                ts.execution.est = attached[0]
                tservice._ringturn.on_sonar(ts, copy.deepcopy(msg),
                                            _pending(seq, copy.deepcopy(attached), list(passed)))
                log.clear()
        assert_no_objects_left(run, 2000, warm_up=800, slack=200)
    finally:
        _close(ts)


@pytest.mark.process
def test_phoenix_ring_compiled_0_registers_the_python_on_sonar():
    env = {k: v for k, v in os.environ.items() if not k.startswith("PHOENIX_")}
    code = ("import tactical.service as s; t = s.TacticalService(); "
            "print(s._ringturn is None, t.sonar_path, t.svc.handlers['sonar'].__func__ is s.TacticalService.on_sonar)")
    out = subprocess.run([sys.executable, "-c", code], env={**env, "PHOENIX_RING_COMPILED": "0"},
                         capture_output=True, text=True, timeout=120, check=True)
    assert out.stdout.strip() == "True Python (PHOENIX_RING_COMPILED=0) True"


@needs_turn
def test_the_compiled_handler_is_registered_and_says_so():
    ts = TacticalService()
    try:
        h = ts.svc.handlers["sonar"]
        assert ts.sonar_path == "tactical/_ringturn.c"
        assert h.__func__ is tservice._ringturn.on_sonar and h.__self__ is ts
        assert ts.svc.attachable["sonar"] == frozenset({"estimate"})
    finally:
        ts.svc.close()


@needs_turn
def test_a_module_executed_again_binds_its_own_objects(turns):
    """The fork server imports tactical.service, and its child runs it again
    as ``__main__`` (run/zygote.py): the last execution's classes are the
    compiled turn's, and a service of an earlier one gets its class's Python
    on_sonar."""
    spec = importlib.util.spec_from_file_location("tactical._service_again", tservice.__file__)
    again = importlib.util.module_from_spec(spec)
    ts, log = _stand_in_service()
    try:
        spec.loader.exec_module(again)
        assert again._ringturn is tservice._ringturn
        msg, attached, passed, seq = turns[0]
        ts.execution.est = attached[0]
        n0 = tservice._ringturn.counts()
        assert tservice._ringturn.on_sonar(ts, copy.deepcopy(msg), _pending(seq, copy.deepcopy(attached),
                                                                              list(passed))) is DEFER
        n1 = tservice._ringturn.counts()
        assert (n1[0] - n0[0], n1[1] - n0[1]) == (0, 1) and len(log) == 1
    finally:
        tservice._load_ringturn()                    # this module's objects again
        _close(ts)


@needs_turn
@pytest.mark.parametrize("change", ["mode missing", "keys not interned", "a list"])
def test_a_nav_of_another_shape_gives_the_python_s_key_or_error(turns, change):
    (a, la), (b, lb) = _twins()
    try:
        for ts in (a, b):
            on_sonar = ts.nav.on_sonar

            def other(msg, f=on_sonar):
                nav = f(msg)
                if change == "mode missing":
                    del nav["mode"]
                elif change == "keys not interned":
                    nav = {"".join(list(k)): v for k, v in nav.items()}
                else:
                    nav = list(nav.items())
                return nav
            ts.nav.on_sonar = other
        got = _play(a, la, turns[:12], _compiled)
        want = _play(b, lb, turns[:12], _python)
        assert got == want
        assert got[0][0][0] == ("raised" if change != "keys not interned" else "ok")
    finally:
        _close(a, b)


# -- review15t: what the review of the compiled turn found -------------------

def _outcome(handler, ts, msg, pending) -> tuple:
    """``handler(ts, msg, pending)``: ("ok", whether DEFER), or ("raised",
    the exception's type name and text)."""
    try:
        return ("ok", handler(ts, msg, pending) is DEFER)
    except Exception as exc:          # noqa: BLE001 - compared
        return ("raised", type(exc).__name__, str(exc))

class _PlainRing:
    """A stand-in ring that keeps only the nav key's fields it was given
    (a nav with a meddling key is neither copied nor compared)."""

    def __init__(self):
        self.sent = []

    def send(self, msg, seq=None, attach=(), passed=()):
        self.sent.append([[(k, _bits(v)) for k, v in p.items() if type(k) is str] for p in passed])
        return seq


@needs_turn
@pytest.mark.parametrize("probe", ["interned", "not interned"])
def test_a_nav_whose_key_meddles_gives_the_python_s_key(turns, probe):
    """A nav with a key hashing as "psi_com" whose first comparison deletes
    "X_com" (its value's last reference) and makes a new float: the Python's
    itemgetter compares it (looking up "psi_com") after it took "X_com"'s
    value, so its key holds that value and the nav has no "X_com" after.
    The compiled key read every field by identity without a lookup (the
    meddler never compared), or, with "psi_com" a key equal but not
    identical, borrowed "X_com"'s value across the lookup that freed it."""
    from compiled_helpers import meddled_message
    out = []
    for handler in (_compiled, _python):
        ts, log = _stand_in_service()
        ts.svc.ring = ring = _PlainRing()
        navs = []
        on_sonar = ts.nav.on_sonar

        def other(msg, f=on_sonar):
            nav = f(msg)
            nav["X_com"] = nav["X_com"] * 1.0       # a float of its own (the same bits)
            fields = dict(nav)
            if probe == "not interned":
                fields["".join(list("psi_com"))] = fields.pop("psi_com")
            del nav
            m = meddled_message("psi_com", "X_com", "Y_com", **fields)
            navs.append(m)
            return m
        ts.nav.on_sonar = other
        try:
            msg, attached, passed, seq = turns[3]
            ts.execution.est = attached[0]
            res = _outcome(handler, ts, copy.deepcopy(msg), _pending(seq, copy.deepcopy(attached), list(passed)))
            out.append((res, _bits(ts._last_nav_key), ts._ticks_since_nav, "X_com" in navs[0],
                        next(iter(navs[0])).done, ring.sent))
        finally:
            _close(ts)
    assert out[0] == out[1]
    assert out[1][3] is False                  # the Python's lookup deleted it


@needs_turn
@pytest.mark.parametrize("result", ["None", "an iterator of four", "a list of three"])
def test_on_estimate_s_result_is_unpacked_as_the_python_unpacks_it(turns, result):
    """``head, events = self.nav.on_estimate(est)``: what is not two values
    raises the Python's error (``cannot unpack non-iterable NoneType object``),
    and an iterator is read as far as the unpacking reads it (three items)."""
    out = []
    for handler in (_compiled, _python):
        ts, log = _stand_in_service()
        taken = []
        on_estimate = ts.nav.on_estimate

        def other(est, f=on_estimate):
            head, events = f(est)
            if result == "None":
                return None
            if result == "a list of three":
                return [head, events, None]

            def items():
                for x in (head, events, None, None):
                    taken.append(1)
                    yield x
            return items()
        ts.nav.on_estimate = other
        try:
            msg, attached, passed, seq = turns[3]
            ts.execution.est = attached[0]
            res = _outcome(handler, ts, copy.deepcopy(msg), _pending(seq, copy.deepcopy(attached), list(passed)))
            out.append((res, len(taken), _service_state(ts)))
        finally:
            _close(ts)
    assert out[0] == out[1]
    assert out[1][0][0] == "raised"


@needs_turn
def test_a_key_unequal_to_itself_sends_the_nav_as_the_python_does(turns, monkeypatch):
    """``key != self._last_nav_key`` is the key's own ``!=``, also when the two
    are one object (no identity shortcut as in PyObject_RichCompareBool)."""
    key = NeverEqual()
    monkeypatch.setattr(tservice, "_nav_key", lambda nav: key)
    (a, la), (b, lb) = _twins()
    try:
        for ts in (a, b):
            ts.nav_period_ticks = 1000
        got = _play(a, la, turns[:8], _compiled)
        want = _play(b, lb, turns[:8], _python)
        assert got == want
        assert all(t[1] for t in want)             # every turn sent its nav (or asked for the fix)
        assert a._last_nav_key is key
    finally:
        _close(a, b)


@needs_turn
def test_pending_attached_is_read_again_and_indexed_as_the_python_indexes_it(turns):
    """``pending.attached[0] if pending.attached else None``: the attribute
    read at each use and subscripted (a mapping set there by the navigator's
    replaced on_sonar answers [0] as in Python)."""
    out = []
    for handler in (_compiled, _python):
        ts, log = _stand_in_service()
        msg, attached, passed, seq = turns[3]
        ts.execution.est = attached[0]
        p = _pending(seq, copy.deepcopy(attached), list(passed))
        on_sonar = ts.nav.on_sonar

        def other(m, f=on_sonar, p=p, est=copy.deepcopy(attached[0])):
            p.attached = {0: est}
            return f(m)
        ts.nav.on_sonar = other
        try:
            out.append((_outcome(handler, ts, copy.deepcopy(msg), p), list(log), _service_state(ts)))
        finally:
            _close(ts)
    assert out[0] == out[1]
    assert out[1][0] == ("ok", True)


@needs_turn
def test_the_compiled_estimate_read_is_held_across_the_ping_period_s_lookup(turns, monkeypatch):
    """``_estimate_c(self, est, PING_PERIOD_S)``: the function read first and
    held while PING_PERIOD_S is looked up, which may run Python code (here a
    key of the navigator's globals hashing as it, whose comparison rebinds
    _estimate_c and frees the function read: the Python calls that one)."""
    g = vars(navigator)
    real = navigator._estimate_c
    if real is None:
        pytest.skip("tactical/_tact.c not built")
    calls = []

    class Rebinder:
        armed = False

        def __hash__(self):
            return hash("PING_PERIOD_S")

        def __eq__(self, other):
            if self.armed:
                self.armed = False
                g["_estimate_c"] = lambda *a: calls.append("new") or real(*a)   # frees the one read
                self.junk = [(lambda *a: calls.append("junk") or real(*a)) for _ in range(4)]
            return False

    out = []
    (a, la), (b, lb) = _twins()
    pp = g["PING_PERIOD_S"]
    meddler = Rebinder()
    try:
        monkeypatch.setitem(g, "_estimate_c", real)
        del g["PING_PERIOD_S"]
        g[meddler] = 0                           # in PING_PERIOD_S's slot: compared by its lookups
        g["PING_PERIOD_S"] = pp
        for ts, handler in ((a, _compiled), (b, _python)):
            msg, attached, passed, seq = turns[3]
            ts.execution.est = attached[0]
            g["_estimate_c"] = lambda *a: calls.append("old") or real(*a)
            meddler.armed = True
            handler(ts, copy.deepcopy(msg), _pending(seq, copy.deepcopy(attached), list(passed)))
            out.append((list(calls), _service_state(ts)))
            calls.clear()
    finally:
        del g[meddler]
        g["PING_PERIOD_S"] = pp
        _close(a, b)
    assert out[0] == out[1]
    assert out[1][0] == ["old"]


@needs_turn
@pytest.mark.parametrize("method", ["on_sonar", "on_estimate"])
def test_a_method_set_on_the_navigator_under_a_name_not_interned_is_called(turns, method):
    """``object.__setattr__`` does not intern the name it is given: the
    instance's attribute is then a key equal to the method's name but not
    the interned str, and ``self.nav.on_sonar`` still finds it."""
    (a, la), (b, lb) = _twins()
    try:
        calls = []
        for ts in (a, b):
            real = getattr(ts.nav, method)
            name = "".join(list(method))
            assert name == method and name is not method
            object.__setattr__(ts.nav, name, lambda x, f=real: calls.append(method) or f(x))
        got = _play(a, la, turns[:10], _compiled)
        n = len(calls)
        want = _play(b, lb, turns[:10], _python)
        assert got == want and n == len(calls) - n == 10
    finally:
        _close(a, b)
