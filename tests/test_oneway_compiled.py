"""The lockstep ring's one-way messages compiled (bridge/_oneway.c, `bridge.oneway`)
against their Python references.

- Receive: random multipart messages (markers anywhere, good and bad
  messages, ints in float fields, too many attached, types a message may not
  carry, replayed and zero seqs, unhandled types, handlers that refuse or
  fail, two peers) through `Service.handle_frames` compiled, through the
  Python shortcut (`Service._handle_oneway`) and through the general path:
  the same handler calls, refusals to the ring's owner, log lines, counts and
  remembered seqs; the compiled path declines (NotImplemented) exactly where
  it must leave the message to Python, and took most of the good ones.
- Send: random messages through `Sender.send` / ``send_bytes`` compiled and in
  Python: the same frames on the wire, the same exceptions, the same
  ``last_seq``.
- The world's ticks: the three services of tests/test_ring.py's ``Levels``
  make the same telemetry, sonar and fixes bytes with the compiled path as
  with ``PHOENIX_RING_COMPILED=0``'s Python, and every ring message of the
  compiled run took the compiled path.
- A lockstep five_pose over sockets: the same four logs with the compiled
  path in every process as with ``PHOENIX_RING_COMPILED=0``.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import random

import pytest
import zmq

from bridge import oneway, wire
from bridge.client import Sender
from bridge.schema import SchemaError, encode
from bridge.service import DEFER, SEQ_MEMORY_PEERS, Service

pytestmark = pytest.mark.skipif(oneway.receive is None, reason=f"not compiled: {oneway.COMPILED_REASON}")

WAIT_MS = 10000


def _nav(**kw) -> dict:
    m = {"type": "nav", "t": 0.0, "mode": "hold", "X_com": 0.0, "Y_com": 0.0, "psi_com": 0.0,
         "depth_com": 0.4, "fix": False, "fix_t": 0.0, "fix_X": 0.0, "fix_Y": 0.0, "fix_var": 0.0,
         "phase": "p", "Xdot_com": 0.0, "Ydot_com": 0.0, "psidot_com": 0.0, "Xddot_com": 0.0,
         "Yddot_com": 0.0, "psiddot_com": 0.0}
    m.update(kw)
    return m


def _sensors(tick: int, seq: int, **kw) -> dict:
    m = {"type": "sensors", "seq": seq, "tick": tick, "t": 0.1 * tick, "psi": 0.0, "r": 0.0, "depth": 0.4,
         "gyro_valid": True}
    m.update(kw)
    return m


def _recording_service(mode: str):
    """A service whose handlers, refusals and log are recorded: ``mode``
    "compiled" (bridge/_oneway.c), "shortcut" (`Service._handle_oneway`) or
    "general" (the general path of `handle_frames`)."""
    rec = []
    svc = Service("execution", log=lambda s: rec.append(("log", s.replace(__file__, "F"))))
    svc.oneway_shortcut = mode != "general"
    svc.oneway_compiled = mode == "compiled"

    def on_sensors(msg, pending):
        if msg["tick"] < 0:
            raise ValueError("negative tick")
        if msg["tick"] == 7:
            raise RuntimeError("seven")              # an internal error: logged with its traceback
        if msg["tick"] == 8:
            raise SchemaError("eight", "tick")
        rec.append(("got", msg, type(msg["t"]), pending.seq, pending.request_type, pending.envelope,
                    pending.oneway, pending.attached, pending.passed, pending.local))
        return DEFER

    def on_contact(msg, pending):
        rec.append(("contact", msg, pending.attached, pending.passed))
        return {"type": "ok"}                         # a reply to a one-way message: to the sender's socket
    svc.on("sensors", on_sensors, attached=("nav", "estimate_query"))
    svc.on("contact", on_contact)
    svc.refused_oneway = lambda err: rec.append(("refused", err))
    return svc, rec


def _count_declines(name: str = "receive"):
    """Wrap `oneway.receive` (or `oneway.send`) to count its answers;
    returns (counts, undo)."""
    real = getattr(oneway, name)
    counts = {"handled": 0, "declined": 0}

    def counted(*args):
        r = real(*args)
        counts["declined" if r is NotImplemented else "handled"] += 1
        return r
    setattr(oneway, name, counted)

    def undo():
        setattr(oneway, name, real)
    return counts, undo


@contextlib.contextmanager
def three_services():
    """Three `_recording_service`s (compiled, shortcut, general) and the
    counts of `oneway.receive`'s answers (`_count_declines`): yields
    (svcs, counts); after, the wrap undone and the services closed
    (tests/test_ringframe.py too)."""
    svcs = [_recording_service(m) for m in ("compiled", "shortcut", "general")]
    counts, undo = _count_declines()
    try:
        yield svcs, counts
    finally:
        undo()
        for svc, _rec in svcs:
            svc.close()


def handled_alike(svcs, frames, i):
    """The same frames handed to each of three `_recording_service`s
    (compiled, shortcut, general): the same records, and the same counts and
    sequence memory after (tests/test_ringframe.py too). ``i`` names the
    round in a failure."""
    for svc, _rec in svcs:
        svc.handle_frames(list(frames))
    (a, ra), (b, rb), (c, rc) = svcs
    assert ra == rb == rc, (i, frames)
    assert ((a.rejected, a.handled, a._last_seq) == (b.rejected, b.handled, b._last_seq)
            == (c.rejected, c.handled, c._last_seq)), (i, frames)


def test_receive_compiled_dispatches_and_refuses_as_the_python_paths():
    rnd = random.Random(20261217)
    pieces = [wire.ONEWAY, wire.ATTACHED, wire.PASSED, b"\xff garbage", b"{}", b"not json", b"[1, 2]",
              b'{"type": "sensors", "seq": 1, "tick": 1, "t": NaN, "psi": 0.0, "r": 0.0, "depth": 0.4, '
              b'"gyro_valid": true}',
              encode({"type": "estimate_query", "seq": 0}), encode({"type": "ping", "seq": 3})]
    with three_services() as (svcs, counts):
        for i in range(4000):
            seq = rnd.choice([i + 10, i + 10, i + 10, 5, 0])
            tick = rnd.choice([1, 2, 2, 2, -1, 7, 8])
            msgs = [encode(_sensors(tick, seq)),
                    encode({**_nav(), "seq": seq}),
                    encode({"type": "contact", "seq": seq, "t": 0.0, "body": "com", "obstacle": "cylinder",
                            "speed": 0.0, "impulse": 0.0, "X": 0.0, "Y": 0.0}),
                    # an int in a float field: accepted after normalising (the Python path's job)
                    b'{"type":"sensors","seq":%d,"tick":%d,"t":1,"psi":0.0,"r":0.0,"depth":0.4,"gyro_valid":true}'
                    % (seq, tick),
                    # a missing field, and one too many
                    encode({**_nav(), "seq": seq})[:-1] + b',"extra":1}',
                    b'{"type":"sensors","seq":%d,"tick":1}' % seq]
            body = [rnd.choice(msgs + pieces) for _ in range(rnd.randint(0, 8))]
            if rnd.random() < 0.45:            # well formed: [ONEWAY, m, ATTACHED, a..., PASSED, p...]
                first = rnd.choice([msgs[0], msgs[0], msgs[2], msgs[3]])
                att = rnd.sample([msgs[1], pieces[8], msgs[1]], rnd.randint(0, 3))
                body = [wire.ONEWAY, first, wire.ATTACHED, *att]
                if rnd.random() < 0.7:
                    body += [wire.PASSED, *[b"passed"] * rnd.randint(0, 3)]
                if rnd.random() < 0.2:
                    body = body[:2]            # nothing attached at all
            elif rnd.random() < 0.8:
                body = [wire.ONEWAY, rnd.choice(msgs)] + ([wire.ATTACHED] if rnd.random() < 0.7 else []) + body
            frames = [rnd.choice([b"peer-1", b"peer-2"])] + body
            handled_alike(svcs, frames, i)
        rec = svcs[0][1]
        kinds = {r[0] for r in rec}
        assert kinds == {"got", "refused", "log", "contact"}     # every outcome was exercised
        assert any(r[0] == "log" and "RuntimeError: seven" in r[1] and "in on_sensors" in r[1] for r in rec)
        assert sum(1 for r in rec if r[0] == "got" and r[7] and r[8]) > 10
        assert sum(1 for r in rec if r[0] == "got" and r[2] is float and r[1]["t"] == 1.0) > 10
        # the compiled path took the usual messages and left the rest to Python
        assert counts["handled"] > 500 and counts["declined"] > 500, counts


def test_receive_compiled_forgets_the_oldest_peer_as_python():
    svcs = [_recording_service(m) for m in ("compiled", "shortcut")]
    try:
        for k in range(SEQ_MEMORY_PEERS + 5):
            frames = [b"peer-%d" % k, wire.ONEWAY, encode(_sensors(1, 3))]
            for svc, _rec in svcs:
                svc.handle_frames(list(frames))
        (a, ra), (b, rb) = svcs
        assert ra == rb and list(a._last_seq.items()) == list(b._last_seq.items())
        assert len(a._last_seq) == SEQ_MEMORY_PEERS and b"peer-0" not in a._last_seq
    finally:
        for svc, _rec in svcs:
            svc.close()


def test_receive_compiled_lets_system_exit_through():
    svc = Service("execution", log=lambda s: None)

    def stop(msg, pending):
        raise SystemExit(3)
    svc.on("sensors", stop)
    try:
        with pytest.raises(SystemExit):
            oneway.receive(svc, [b"p", wire.ONEWAY, encode(_sensors(1, 1))])
        assert svc.handled == 0 and svc.rejected == 0
    finally:
        svc.close()


def _router():
    ctx = zmq.Context.instance()
    r = ctx.socket(zmq.ROUTER)
    r.setsockopt(zmq.LINGER, 0)
    port = r.bind_to_random_port("tcp://127.0.0.1")
    return r, f"tcp://127.0.0.1:{port}"


def _random_send(rnd: random.Random, sender: Sender, i: int):
    """One random `Sender.send` or ``send_bytes``: its result or exception."""
    good = [_nav(), {"type": "sensors", "tick": 1, "t": 0.1, "psi": 0.0, "r": 0.0, "depth": 0.4,
                     "gyro_valid": True},
            {"type": "estimate_query"}, {"type": "error", "reason": "x", "field": ""}]
    bad = [{"type": "sensors", "tick": 1, "t": 1, "psi": 0.0, "r": 0.0, "depth": 0.4, "gyro_valid": True},
           {"type": "sensors", "tick": 1}, {"type": "nope"}, {"type": "nav", "seq": 1}, {"seq": 2},
           {**_nav(), "t": float("nan")}, {**_nav(), "phase": "x" * 5000}, {**_nav(), "seq": 99},
           "not a dict", 5, b"bytes where a dict goes", None]
    pick = lambda: rnd.choice(good + good + bad + [b"raw bytes", encode({**_nav(), "seq": 4})])
    attach = [pick() for _ in range(rnd.choice([0, 0, 1, 2]))]
    passed = [pick() for _ in range(rnd.choice([0, 0, 1, 2]))]
    if rnd.random() < 0.3:
        attach = tuple(attach)
    seq = rnd.choice([None, i + 1, 3, 0]) if rnd.random() < 0.8 else None
    try:
        if rnd.random() < 0.3:
            sender.send_bytes(rnd.choice([b"payload", encode({**_nav(), "seq": 1}), _nav(), bytearray(b"x")]),
                              seq or 1, attach, passed)
            return ("ok", sender.last_seq)
        first = rnd.choice(good + good + bad)
        return ("ok", sender.send(first, seq, attach, passed), sender.last_seq)
    except Exception as exc:  # noqa: BLE001 - compared
        return ("raised", type(exc).__name__, str(exc), sender.last_seq)


def test_send_compiled_puts_the_same_frames_on_the_wire_as_python():
    if oneway.send is None:
        pytest.skip(f"no compiled send: {oneway.COMPILED_REASON}")
    rnd = random.Random(77)
    router, ep = _router()
    compiled, python = Sender(ep), Sender(ep)
    counts, undo = _count_declines("send")
    real = oneway.send
    got = {"c": [], "p": []}
    try:
        for i in range(2500):
            state = rnd.getstate()
            rc = _random_send(rnd, compiled, i)
            rnd.setstate(state)
            oneway.send = None
            try:
                rp = _random_send(rnd, python, i)
            finally:
                oneway.send = real
            assert rc == rp, i
            if rc[0] == "ok":
                for key in ("c", "p"):
                    assert router.poll(WAIT_MS)
                    got[key].append(router.recv_multipart()[1:])
                assert got["c"][-1] == got["p"][-1], i
            assert not router.poll(0)
        assert sum(1 for _ in got["c"]) > 500
        assert any(len(f) > 4 and wire.PASSED in f for f in got["c"])
        # the compiled send did send (a send that declined everything would
        # give the Python frames too)
        assert counts["handled"] > 500, counts
    finally:
        oneway.send = real
        undo()
        compiled.close()
        python.close()
        router.close()


def test_send_compiled_raises_as_python_on_a_closed_socket_and_a_full_queue():
    router, ep = _router()
    s = Sender(ep)
    try:
        s.sock.close()
        with pytest.raises(zmq.ZMQError) as c_exc:
            s.send(_nav(), 1)
        real = oneway.send
        oneway.send = None
        try:
            with pytest.raises(zmq.ZMQError) as p_exc:
                s.send(_nav(), 1)
        finally:
            oneway.send = real
        assert type(c_exc.value) is type(p_exc.value) and c_exc.value.errno == p_exc.value.errno
        assert s.last_seq == 0
    finally:
        router.close()
    # a DEALER with no peer cannot send without blocking: zmq.Again either way, nothing counted
    lonely = Sender("tcp://127.0.0.1:1", context=zmq.Context.instance())
    try:
        lonely.sock.disconnect("tcp://127.0.0.1:1")
        with pytest.raises(zmq.Again):
            lonely.send(_nav(), 5)
        real = oneway.send
        oneway.send = None
        try:
            with pytest.raises(zmq.Again):
                lonely.send(_nav(), 5)
        finally:
            oneway.send = real
        assert lonely.last_seq == 0
    finally:
        lonely.close()


def _levels_md5(tmp_path, name: str, ticks: int) -> tuple[dict, dict]:
    import sys
    sys.path.insert(0, os.path.dirname(__file__))
    from test_ring import LOGS, Levels
    run_dir = str(tmp_path / name)
    os.makedirs(run_dir)
    lv = Levels(run_dir)
    try:
        lv.start()
        assert lv.ss.ring is not None
        for _ in range(ticks):
            lv.ss.step()
        handled = (lv.exec_svc.handled, lv.ts.svc.handled, lv.ss.svc.handled)
    finally:
        lv.close()
    md5 = {}
    for log in LOGS:
        with open(os.path.join(run_dir, log), "rb") as fh:
            md5[log] = hashlib.md5(fh.read()).hexdigest()
    return md5, handled


@pytest.mark.timeout(600)
def test_the_world_ticks_the_same_bytes_compiled_and_in_python(tmp_path):
    counts, undo = _count_declines()
    compiled_send = oneway.send is not None        # not without the compiled wire
    sends, undo_sends = _count_declines("send") if compiled_send else ({}, lambda: None)
    try:
        md5_c, handled_c = _levels_md5(tmp_path, "compiled", 600)
    finally:
        undo()
        undo_sends()
    real_r, real_s = oneway.receive, oneway.send
    oneway.receive = oneway.send = None
    try:
        md5_p, handled_p = _levels_md5(tmp_path, "python", 600)
    finally:
        oneway.receive, oneway.send = real_r, real_s
    assert md5_c == md5_p
    assert handled_c == handled_p
    # three one-way messages a tick, every one of them received and sent compiled
    assert counts == {"handled": 3 * 600, "declined": 0}
    if compiled_send:
        assert sends == {"handled": 3 * 600, "declined": 0}


@pytest.mark.process
@pytest.mark.timeout(900)
def test_a_lockstep_five_pose_writes_the_same_logs_compiled_and_in_python(tmp_path, monkeypatch):
    from conftest import lockstep_world_run
    compiled = lockstep_world_run(str(tmp_path / "c"), lambda ss: None)
    offered = 1 if oneway.FRAMES else 0                  # the compiled run's ring_frames request
    monkeypatch.setenv(oneway.COMPILED_ENV, "0")       # the levels' processes
    monkeypatch.setattr(oneway, "receive", None)         # and the world here
    monkeypatch.setattr(oneway, "send", None)
    monkeypatch.setattr(oneway, "FRAMES", "")            # and its offer of binary frames (=0's)
    python = lockstep_world_run(str(tmp_path / "p"), lambda ss: None)
    assert compiled["md5"] == python["md5"]
    assert compiled["ticks"] == python["ticks"]
    for level in ("execution", "tactical"):
        assert compiled["stats"][level]["rejected"] == python["stats"][level]["rejected"] == 0
        assert compiled["stats"][level]["handled"] == python["stats"][level]["handled"] + offered


def test_the_compiled_pending_is_what_pendings_init_makes():
    import time
    from bridge import _oneway
    from bridge.service import Pending
    assert _oneway.pending_slots()
    got = []
    svc = Service("execution", log=lambda s: None)
    svc.on("sensors", lambda msg, p: got.append(p) or DEFER, attached=("nav",))
    try:
        t0 = time.monotonic()
        frames = [b"peer", wire.ONEWAY, encode(_sensors(1, 4)), wire.ATTACHED, encode({**_nav(), "seq": 4}),
                  wire.PASSED, b"sonar"]
        assert oneway.receive(svc, frames) is True
        t1 = time.monotonic()
        p = got[0]
        assert type(p) is Pending
        ref = Pending([b"peer", wire.ONEWAY], 4, "sensors", None, None, [_nav(seq=4)], True, [b"sonar"])
        for name in Pending.__slots__:
            if name != "received_at":
                assert getattr(p, name) == getattr(ref, name), name
        assert type(p.received_at) is float and t0 <= p.received_at <= t1
    finally:
        svc.close()



def test_received_messages_are_checked_through_a_layout_of_their_own():
    """The compiled receive checks decoded messages with copies of the schema
    check's entries (`oneway.FAST_RECEIVED`: equal tuples, other objects), so
    that accept_spec learns their key layout apart from that of the dicts the
    levels make: after one receive, the copy's layout is learned."""
    from bridge import _schemacheck
    from bridge.schema import _FAST
    for t, spec in _FAST.items():
        assert oneway.FAST_RECEIVED[t] == spec and oneway.FAST_RECEIVED[t] is not spec
    learned = _schemacheck.learned_layouts()
    assert len(learned) < _schemacheck.N_LAYOUTS or any(s is oneway.FAST_RECEIVED["sensors"] for s in learned), \
        "bridge/_schemacheck.c's table of layouts is full"
    svc, rec = _recording_service("compiled")
    try:
        svc.handle_frames([b"p", wire.ONEWAY, encode(_sensors(1, 9))])
        assert rec and rec[0][0] == "got"
        assert any(s is oneway.FAST_RECEIVED["sensors"] for s in _schemacheck.learned_layouts())
    finally:
        svc.close()


def test_a_service_with_a_dispatch_of_its_own_keeps_the_python_path():
    seen = []

    class Own(Service):
        def dispatch(self, msg, pending):
            seen.append(msg["type"])
            super().dispatch(msg, pending)
    svc = Own("execution", log=lambda s: None)
    svc.on("sensors", lambda msg, p: DEFER)
    counts, undo = _count_declines()
    try:
        assert not svc.oneway_compiled
        svc.handle_frames([b"p", wire.ONEWAY, encode(_sensors(1, 2))])
        assert seen == ["sensors"] and svc.handled == 1
        assert counts == {"handled": 0, "declined": 0}
    finally:
        undo()
        svc.close()


def test_a_handler_that_changes_the_service_under_the_compiled_call():
    """The compiled receive holds what it uses: a handler that replaces the
    service's tables and empties the frames it was given changes nothing of the
    call in progress, and the next message sees the new tables."""
    svc = Service("execution", log=lambda s: None)
    frames = [b"p", wire.ONEWAY, encode(_sensors(1, 2)), wire.ATTACHED, encode({**_nav(), "seq": 2}),
              wire.PASSED, b"sonar"]
    got = []

    def rude(msg, pending):
        frames.clear()
        svc._last_seq = {}
        svc.handlers = {"sensors": lambda m, p: got.append(("second", m["seq"])) or DEFER}
        got.append((msg["seq"], pending.attached[0]["type"], pending.passed, pending.envelope))
        return DEFER
    svc.on("sensors", rude, attached=("nav",))
    try:
        assert oneway.receive(svc, frames) is True
        assert got == [(2, "nav", [b"sonar"], [b"p", wire.ONEWAY])] and svc.handled == 1
        assert oneway.receive(svc, [b"p", wire.ONEWAY, encode(_sensors(1, 2))]) is True
        assert got[-1] == ("second", 2)            # the new, empty seq memory took seq 2 again
    finally:
        svc.close()
