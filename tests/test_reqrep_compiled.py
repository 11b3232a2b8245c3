"""A service's requests and replies compiled (bridge/_reqrep.c, `bridge.reqrep`),
and the tactical service's exchange with the strategic level compiled
(tactical/_xchg.c), against their Python references.

- Receive: random requests on a service's socket (good ones, ints in float
  fields, NaN literals, garbage, unknown and unhandled types, replayed and
  zero seqs, attached and one-way frames, a lone frame, handlers that refuse,
  fail, defer or answer wrongly, two peers) through `Service.handle_frames`
  compiled and in Python: the same handler calls, replies on the wire, log
  lines, counts and remembered seqs; the compiled path took the good ones
  and declined the rest.
- Reply: random replies (of the right and the wrong type, normalised,
  invalid, oversize, with attached messages good and bad) to a caller in
  this process and to a socket: the same messages handed over, the same
  bytes on the wire, the same log lines.
- The tactical service's `_deliver` and `directive` handler compiled against
  the Python methods on twin services: the same replies, events and state
  after every step of the recorded five_pose directives, a superseding
  directive, the end, a view, a navigator that raises, an event that is
  not a plain dict.
- five_pose played back (engine.scripted) with and without
  ``PHOENIX_REQREP_COMPILED=0 PHOENIX_XCHG_COMPILED=0``: the same logs.
"""

from __future__ import annotations

import collections
import json
import os
import random
import subprocess
import sys

import pytest
import zmq

from bridge import reqrep, wire
from bridge.schema import SCHEMA, SchemaError, encode
from bridge.service import DEFER, Pending, Service

pytestmark = pytest.mark.skipif(reqrep.receive is None, reason=f"not compiled: {reqrep.COMPILED_REASON}")

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DIRECTIVES = os.path.join(ROOT, "tests", "data", "five_pose_seed1_directives.json")
WAIT_MS = 10000


def _message(msg_type: str, seq: int = 0, **kw) -> dict:
    """A valid message of ``msg_type`` made from the schema's fields (zeros,
    the first value of each enum), changed by ``kw``."""
    m = {"type": msg_type, "seq": seq}
    for name, f in SCHEMA.types[msg_type]["fields"].items():
        m[name] = {"float": 0.0, "int": 0, "bool": False, "string": "", "float_list": []}.get(
            f["type"], f.get("values", [""])[0])
    m.update(kw)
    return m


class _Peer:
    """A DEALER with a fixed identity connected to a service's socket: what
    the service sends it is read back (an envelope ``[identity, ""]``)."""

    def __init__(self, svc: Service, identity: bytes):
        self.sock = svc.ctx.socket(zmq.DEALER)
        self.sock.setsockopt(zmq.LINGER, 0)
        self.sock.setsockopt(zmq.IDENTITY, identity)
        self.sock.connect(svc.endpoint)
        self.identity = identity
        # the ROUTER learns the identity when the peer has said something
        self.sock.send_multipart([b"", encode({"type": "ping", "seq": 0})])
        assert svc.sock.poll(WAIT_MS)
        svc.sock.recv_multipart()

    def received(self, quiet_ms: int = 0) -> list:
        """What has come (``quiet_ms``: until nothing came for that long)."""
        out = []
        while self.sock.poll(quiet_ms):
            out.append(self.sock.recv_multipart())
        return out

    def close(self):
        self.sock.close(0)


def _recording_service(compiled: bool):
    rec = []
    svc = Service("tactical", log=lambda s: rec.append(("log", s.replace(__file__, "F"))))
    svc.reqrep_compiled = compiled and svc.reqrep_compiled

    def on_contact(msg, pending):
        rec.append(("got", dict(msg), type(msg["t"]), pending.seq, pending.request_type, pending.envelope,
                    pending.local, pending.attached, pending.oneway, pending.passed))
        x = msg["X"]
        if x < 0:
            raise ValueError("negative X")
        if x == 7:
            raise RuntimeError("seven")              # an internal error: logged with its traceback
        if x == 8:
            raise SchemaError("eight", "X")
        if x == 9:
            return DEFER
        if x == 10:
            return {"type": "pong", "service": "s", "pid": 1}     # not contact's reply: an internal error
        if x == 11:
            return {"type": "ok", "extra": 1}                    # invalid
        return {"type": "ok"}
    svc.on("contact", on_contact)
    return svc, rec


def _counting(name: str):
    real = getattr(reqrep, name)
    counts = collections.Counter()

    def counted(*args):
        r = real(*args)
        counts["declined" if r is NotImplemented else "handled"] += 1
        return r
    setattr(reqrep, name, counted)
    return counts, lambda: setattr(reqrep, name, real)


def test_receive_compiled_dispatches_replies_and_refuses_as_the_python_path():
    rnd = random.Random(20261217)
    runs = {}
    counts, undo = _counting("receive")
    try:
        for compiled in (True, False):
            svc, rec = _recording_service(compiled)
            peers = [_Peer(svc, b"peer-a"), _Peer(svc, b"peer-b")]
            rnd.seed(20261217)
            for i in range(1000):
                peer = rnd.choice(peers)
                seq = rnd.choice([i + 10, i + 10, i + 10, 5, 0])
                x = rnd.choice([1.0, 2.5, -1.0, 7.0, 8.0, 9.0, 10.0, 11.0])
                contact = _message("contact", seq, X=x, t=0.1 * i)
                payloads = [encode(contact), encode(contact), encode(contact),
                            encode({"type": "ping", "seq": seq}),
                            encode(_message("sensors", seq)),                       # no handler
                            encode(contact).replace(b'"Y":0.0', b'"Y":0'),         # an int: normalised
                            encode(contact).replace(b'"Y":0.0', b'"Y":NaN'),
                            b"not json", b"\xff", b'{"type": "nope", "seq": 1}',
                            encode(contact).replace(b'"X"', b'"Z"')]
                payload = rnd.choice(payloads)
                frames = rnd.choice([[peer.identity, b"", payload]] * 6 + [
                    [peer.identity, payload],
                    [payload],
                    [peer.identity, b"", payload, wire.ATTACHED, encode(_message("nav", seq))],
                    [peer.identity, wire.ONEWAY, payload],
                    [peer.identity, b"", wire.ATTACHED],
                ])
                svc.handle_frames(list(frames))
            # what each peer got, in order (a ROUTER keeps each peer's order)
            got = [(p.identity, p.received(300)) for p in peers]
            runs[compiled] = (rec, got, svc.handled, svc.rejected, dict(svc._last_seq))
            for p in peers:
                p.close()
            svc.close()
            if compiled:
                compiled_counts = dict(counts)
    finally:
        undo()
    assert runs[True] == runs[False]
    # the compiled way took the usual requests and declined the others
    assert compiled_counts["handled"] > 120 and compiled_counts["declined"] > 300, compiled_counts
    assert sum(len(f) for _p, f in runs[True][1]) > 150            # replies and refusals on the wire
    rec = runs[True][0]
    assert any(r[0] == "log" and "handler for contact failed" in r[1] for r in rec)
    assert any(r[0] == "log" and "refused: replayed" in r[1] for r in rec)


def test_receive_compiled_lets_a_keyboard_interrupt_through_and_counts_nothing():
    svc = Service("tactical")

    def on_contact(msg, pending):
        raise KeyboardInterrupt
    svc.on("contact", on_contact)
    try:
        with pytest.raises(KeyboardInterrupt):
            assert reqrep.receive(svc, [b"p", b"", encode(_message("contact", 3))]) is not NotImplemented
        assert (svc.handled, svc.rejected, svc._last_seq) == (0, 0, {b"p": 3})
    finally:
        svc.close()


def _replies():
    """(request type, reply, attach) cases for `Service.reply`."""
    ev = _message("event", kind="heartbeat", t=1.5, X_v=0.25, detail="d")
    nav = _message("nav", t=0.5, phase="p")
    yield "directive", ev, None
    yield "directive", dict(ev, t=2), None                           # an int in a float field: normalised
    yield "directive", dict(ev, t=float("nan")), None                # invalid: an internal error
    yield "directive", dict(ev, detail="x" * (SCHEMA.max_string + 5)), None
    yield "directive", {"type": "ok"}, None                          # not the reply type
    yield "directive", {"type": "error", "seq": 4, "reason": "r", "field": ""}, None
    yield "contact", {"type": "ok"}, None
    yield "contact", {"type": "ok"}, []
    yield "ping", {"type": "pong", "service": "s", "pid": 3}, None
    yield "sonar", _message("head_command", center=0.5), [nav]
    yield "sonar", _message("head_command", center=0.5), (nav, nav)
    yield "sonar", _message("head_command", center=0.5), [dict(nav, t=1)]   # normalised attached
    yield "sonar", _message("head_command", center=0.5), [dict(nav, t=None)]  # invalid attached
    yield "sonar", collections.OrderedDict(_message("head_command")), None   # not a plain dict
    yield "sonar", dict(_message("head_command"), center=1 << 70), None
    yield "nope", {"type": "ok"}, None                               # a request type the schema lacks


def test_reply_compiled_sends_and_hands_over_as_the_python_path():
    runs = {}
    counts, undo = _counting("reply")
    try:
        for compiled in (True, False):
            log = []
            svc = Service("tactical", log=log.append)
            svc.reqrep_compiled = compiled and svc.reqrep_compiled
            peer = _Peer(svc, b"peer")
            out = []
            for i, (rt, rep, attach) in enumerate(_replies()):
                for local in (False, True):
                    got = []
                    pending = Pending([b"peer", b""], 100 + i, rt, 0.0,
                                      local=(lambda *a: got.append(a)) if local else None)
                    before = repr(rep)
                    svc.reply(pending, rep, attach=attach)
                    assert repr(rep) == before                        # the caller's dict untouched
                    out.append((i, local, [(m, [type(v) for v in m.values()]) for a in got for m in
                                           [a[0]] + list(a[1] if len(a) > 1 else [])]))
            out.append(peer.received(300))
            runs[compiled] = (out, log, svc.handled, svc.rejected)
            peer.close()
            svc.close()
            if compiled:
                compiled_counts = dict(counts)
    finally:
        undo()
    assert runs[True] == runs[False]
    assert compiled_counts["handled"] >= 14 and compiled_counts["declined"] >= 14, compiled_counts
    assert any("internal: invalid reply" in s for s in runs[True][1])


def test_reply_compiled_logs_a_send_that_cannot_go_as_the_python_path():
    logs = {}
    for compiled in (True, False):
        log = []
        svc = Service("tactical", log=log.append)
        svc.reqrep_compiled = compiled and svc.reqrep_compiled
        svc.sock.close(0)                                     # the send fails: ENOTSOCK
        svc.reply(Pending([b"p", b""], 1, "contact", 0.0), {"type": "ok"})
        logs[compiled] = log
        svc.close()
    assert logs[True] == logs[False] and len(logs[True]) == 1 and "reply to contact not sent" in logs[True][0]


# -- the tactical service's exchange -----------------------------------------

tservice = pytest.importorskip("tactical.service")
needs_xchg = pytest.mark.skipif(tservice._xchg is None, reason=f"not compiled: {tservice.XCHG_REASON}")


def _twins():
    """A compiled and a Python TacticalService, each with what its replies
    delivered in a list."""
    out = []
    for compiled in (True, False):
        ts = tservice.TacticalService(heartbeat_s=1e9)
        assert ts.xchg_path == "tactical/_xchg.c"
        if not compiled:
            del ts._deliver                                   # the class's Python methods
            ts.svc.handlers["directive"] = ts.on_directive
        out.append(ts)
    return out


def _head(center: float) -> dict:
    """A held head command as the navigator makes it: no ``end`` yet (the
    release sets it)."""
    head = _message("head_command", center=center)
    del head["end"], head["seq"]
    return head


def _state(ts) -> tuple:
    return (ts.phase, ts.awaiting_ack, ts.end, ts.pending_directive is None, ts.held_tick is None,
            ts.last_event, list(ts.events), ts.nav.state(), ts.svc.handled, ts.svc.rejected)


@needs_xchg
def test_tactical_exchange_compiled_gives_the_python_methods_replies_and_state():
    with open(DIRECTIVES, encoding="utf-8") as fh:
        directives = json.load(fh)["directives"]
    rnd = random.Random(11_2026 + 7)
    twins = _twins()
    logs = [[], []]
    try:
        for k, ts in enumerate(twins):
            ts.svc.log = logs[k].append
        for i, d in enumerate(directives[:-1] + [dict(directives[3], phase=7)] + directives[-1:]):
            steps = []
            for k, ts in enumerate(twins):
                got = []
                rnd.seed(i)
                if rnd.random() < 0.7:                        # a held tick to release
                    handed = rnd.choice([None, [_message("nav", t=0.1 * i)]])
                    ts.held_tick = (Pending(None, 1000 + i, "sonar", 0.0, local=lambda *a: got.append(("head", a))),
                                    _head(0.01 * i), handed)
                if rnd.random() < 0.2:                        # an event waiting already: answered at once
                    ts.events.append({"kind": "heartbeat", "t": 0.5 * i, "X_v": 1.0, "Y_v": 2.0, "Xdot": 0.0,
                                      "Ydot": 0.0, "psi": 0.1, "r": 0.0, "depth": 0.4, "detail": ""})
                if rnd.random() < 0.1:
                    ts.view = _View(got)
                msg = {"type": "directive", "seq": i + 1, **d}
                pending = Pending(None, i + 1, "directive", 0.0, local=lambda *a: got.append(("event", a)))
                try:
                    r = ts.svc.handlers["directive"](msg, pending)
                    got.append(("returned", r is DEFER, r if r is not DEFER else None))
                except Exception as exc:                      # noqa: BLE001 - compared below
                    got.append(("raised", type(exc), str(exc)))
                ts.view = None
                if rnd.random() < 0.6:                        # then an event of the tick
                    ts.events.append(rnd.choice([
                        {"kind": "fix", "t": 0.5 * i, "X_v": 1.0, "Y_v": 2.0, "Xdot": 0.25, "Ydot": 0.0,
                         "psi": 0.1, "r": 0.0, "depth": 0.4, "detail": f"fix {i}"},
                        collections.OrderedDict(kind="fix", t=0.5, X_v=1.0, Y_v=2.0, Xdot=0.0, Ydot=0.0, psi=0.0,
                                                r=0.0, depth=0.4, detail="not a plain dict"),
                        {"kind": "fix", "t": 1, "X_v": 1.0, "Y_v": 2.0, "Xdot": 0.0, "Ydot": 0.0, "psi": 0.0,
                         "r": 0.0, "depth": 0.4, "detail": "an int"}]))
                    ts._deliver()
                if rnd.random() < 0.1:                        # a heartbeat from the last event's state
                    got.append(("heartbeat", ts._event("heartbeat")))
                steps.append((got, _state(ts)))
            assert steps[0] == steps[1], f"directive {i}"
        assert logs[0] == logs[1]
        assert twins[0].end and twins[1].end
    finally:
        for ts in twins:
            ts.close()
            ts.svc.close()


class _View:
    """Stands for the operator's view (ViewPub): records what is published."""

    def __init__(self, got):
        self.got = got

    def publish(self, m):
        self.got.append(("view", m))

    def close(self):
        pass


@needs_xchg
def test_tactical_compiled_directive_takes_its_way_and_declines_to_the_python_method(monkeypatch):
    with open(DIRECTIVES, encoding="utf-8") as fh:
        directives = json.load(fh)["directives"]
    ts = tservice.TacticalService(heartbeat_s=1e9)
    calls = []
    real = tservice.TacticalService.on_directive
    monkeypatch.setattr(tservice.TacticalService, "on_directive",
                        lambda self, m, p: calls.append(m["action"]) or real(self, m, p))
    try:
        handler = ts.svc.handlers["directive"]
        for i, d in enumerate(directives):
            handler({"type": "directive", "seq": i + 1, **d}, Pending(None, i + 1, "directive", 0.0, local=print))
        # only the end (the Python's own lines) went to the Python method
        assert calls == ["end"] and ts.end
    finally:
        ts.close()
        ts.svc.close()


def test_tactical_recorder_patch_keeps_the_python_methods(monkeypatch):
    """A class whose on_directive was replaced (engine.scripted.record does
    it) keeps the Python handler, so the replacement is called."""
    monkeypatch.setattr(tservice.TacticalService, "on_directive", lambda self, m, p: DEFER)
    ts = tservice.TacticalService()
    try:
        assert ts.xchg_path == "Python" or tservice._xchg is None
        assert "_deliver" not in vars(ts)
    finally:
        ts.close()
        ts.svc.close()


@pytest.mark.process
def test_five_pose_played_back_the_same_with_and_without_the_compiled_exchange(tmp_path):
    code = ("import json, sys; from engine import scripted; "
            "print(json.dumps(scripted.run(sys.argv[1], sys.argv[2])))")
    res = {}
    for name, extra in (("compiled", {}), ("python", {"PHOENIX_REQREP_COMPILED": "0", "PHOENIX_XCHG_COMPILED": "0"})):
        env = {**os.environ, "PYTHONPATH": ROOT, "PHOENIX_ROOT": ROOT, **extra}
        out = subprocess.run([sys.executable, "-c", code, DIRECTIVES, str(tmp_path / name)], env=env, cwd=ROOT,
                             capture_output=True, text=True, timeout=600)
        assert out.returncode == 0, out.stderr[-2000:]
        res[name] = json.loads(out.stdout.strip().splitlines()[-1])
    assert res["compiled"] == res["python"]
    assert res["compiled"]["md5"]["telemetry.csv"].startswith("4566aaa0")


def test_the_bench_names_the_compiled_exchange():
    from tools.bench import compiled_paths
    names = compiled_paths().split(",")
    assert ("reqrep" in names) == (reqrep.receive is not None)
    assert ("xchg" in names) == (tservice._xchg is not None)


@needs_xchg
def test_tactical_compiled_calls_a_reply_or_release_set_on_the_instance():
    """A reply (or `_release_tick`) set on the instance is what the Python
    calls (``self.svc.reply``), so the compiled way calls it too."""
    ts = tservice.TacticalService(heartbeat_s=1e9)
    got = []
    try:
        ts.svc.reply = lambda pending, msg, attach=None: got.append(("reply", msg["type"], attach))
        ts.held_tick = (Pending(None, 5, "sonar", 0.0, local=print), _head(0.5), None)
        with open(DIRECTIVES, encoding="utf-8") as fh:
            d = json.load(fh)["directives"][0]
        ts.svc.handlers["directive"]({"type": "directive", "seq": 1, **d}, Pending(None, 1, "directive", 0.0, local=print))
        ts.events.append({"kind": "fix", "t": 0.5, "X_v": 1.0, "Y_v": 2.0, "Xdot": 0.0, "Ydot": 0.0, "psi": 0.1,
                          "r": 0.0, "depth": 0.4, "detail": ""})
        ts._deliver()
        assert got == [("reply", "head_command", None), ("reply", "event", None)]
        ts._release_tick = lambda: got.append("release")
        ts.svc.handlers["directive"]({"type": "directive", "seq": 2, **d}, Pending(None, 2, "directive", 0.0, local=print))
        assert got[-1] == "release"
    finally:
        ts.close()
        ts.svc.close()


@needs_xchg
@pytest.mark.filterwarnings("ignore:.tactical.service. found in sys.modules")
def test_tactical_service_runs_again_in_a_process_that_imported_it():
    """The fork server imports tactical.service, then a child runs it afresh
    as ``__main__`` (run/zygote.py): the second run's class takes the
    compiled way too, and the first one's instances still release their
    held ticks (through the Python ``_release_tick``)."""
    import runpy
    ns = runpy.run_module("tactical.service", run_name="tactical_again")
    with open(DIRECTIVES, encoding="utf-8") as fh:
        d = json.load(fh)["directives"][0]
    try:
        for cls in (ns["TacticalService"], tservice.TacticalService):
            ts = cls(heartbeat_s=1e9)
            got = []
            try:
                assert ts.xchg_path == "tactical/_xchg.c"
                ts.held_tick = (Pending(None, 5, "sonar", 0.0, local=lambda *a: got.append(a)), _head(0.5), None)
                r = ts.svc.handlers["directive"]({"type": "directive", "seq": 1, **d},
                                                 Pending(None, 1, "directive", 0.0, local=print))
                assert r is DEFER and ts.held_tick is None and got[0][0]["end"] is False
            finally:
                ts.close()
                ts.svc.close()
    finally:   # this module's objects again, for the tests after this one
        tservice._xchg.init(defer=DEFER, reply=reqrep.reply, deque_type=collections.deque,
                            service_reply=Service.reply, release_tick=tservice.TacticalService._release_tick)
        if tservice._ringturn is not None:                  # and the ring turn's (tactical/_ringturn.c)
            tservice._load_ringturn()
