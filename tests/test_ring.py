"""The lockstep ring of the services engine (docs/INTERFACES.md, "The lockstep ring").

- The bridge's one-way messages: a `bridge.client.Sender` sends
  ``[ONEWAY, message, ATTACHED, attached..., PASSED, passed...]``; the
  receiving `Service` hands the handler the message and the attached ones
  validated, the passed ones as the bytes that were sent, and sends nothing
  back. A refused one-way message (not JSON, a bad field, a bad attached
  message, one too many, a type the request cannot carry, a failed handler,
  a replayed seq) is counted and its ``error`` goes to the ring's owner
  (`Service.open_ring`), with a seq the owner's check of growing seqs takes;
  without a ring it goes back to the sender's socket. The service goes on.
- The world's tick over the ring: the real execution and tactical services
  (their handlers and levels, in threads of this process) make the same
  telemetry, sonar and fixes bytes through the ring as through the two round
  trips (``PHOENIX_RING=0``); a level that refuses the ring's message stops
  the tick with its reason, a level that stops answering stops it with
  `RingTimeout` naming it, and ``status`` is answered while the world waits.
- A lockstep five_pose over sockets with the strategic level: the same bytes
  with the ring as with the two round trips, and with the ring no
  ``actuators`` or ``head_command`` reply at all.
"""

from __future__ import annotations

import hashlib
import json
import os
import threading
import time

import pytest
from conftest import lockstep_world_run
import zmq

from bridge import oneway as _oneway
from bridge import wire
from bridge.client import BridgeRefused, BridgeTimeout, Client, RingTimeout, Sender
from bridge.schema import decode, encode
from bridge.service import DEFER, Service
from engine.threaded import ThreadedServices as Levels

#: Longest wait for one message in these tests, ms.
WAIT_MS = 10000
LOGS = ("telemetry.csv", "sonar.csv", "fixes.csv")


def sensors_msg(tick: int) -> dict:
    return {"type": "sensors", "tick": tick, "t": 0.1 * tick, "psi": 0.0, "r": 0.0, "depth": 0.4,
            "gyro_valid": True}


def recv_json(sock, timeout_ms: int = WAIT_MS) -> list:
    """The frames of the next message on ``sock``, decoded where JSON."""
    assert sock.poll(timeout_ms), "nothing came"
    out = []
    for f in sock.recv_multipart():
        try:
            out.append(json.loads(f))
        except ValueError:
            out.append(f)
    return out


@pytest.fixture
def oneway():
    """A service with a ``sensors`` handler that records what it got, a Sender
    to it, and an owner ROUTER for the ring's refusals."""
    got = []
    svc = Service("execution", log=lambda s: None)

    def on_sensors(msg, pending):
        if msg["tick"] < 0:
            raise ValueError("negative tick")
        got.append((msg, pending.oneway, list(pending.attached), list(pending.passed)))
        return DEFER
    svc.on("sensors", on_sensors, attached=("nav", "estimate_query"))
    owner = svc.ctx.socket(zmq.ROUTER)
    owner.setsockopt(zmq.LINGER, 0)
    owner.bind("tcp://127.0.0.1:*")
    owner_ep = owner.getsockopt_string(zmq.LAST_ENDPOINT)
    sender = Sender(svc.endpoint)
    yield svc, sender, got, owner, owner_ep
    sender.close()
    owner.close()
    svc.close()


def test_a_oneway_message_reaches_the_handler_with_its_attached_and_passed_messages(oneway):
    svc, sender, got, _, _ = oneway
    sonar = {"type": "sonar", "tick": 3, "t": 0.3, "ping_t": [0.25], "ping_bearing": [0.1], "ping_range": [1.5],
             "ping_psi": [0.0]}
    raw = encode({"type": "nav", "seq": 7, **{k: v for k, v in _nav().items() if k != "type"}})
    seq = sender.send(sensors_msg(3), attach=[{"type": "estimate_query"}, raw], passed=[sonar, b"not json"])
    assert svc.poll(WAIT_MS) == 1
    (msg, is_oneway, attached, passed), = got
    assert is_oneway and msg["seq"] == seq == 1 and msg["tick"] == 3
    assert [a["type"] for a in attached] == ["estimate_query", "nav"]
    assert attached[0]["seq"] == seq and attached[1]["seq"] == 7     # a dict gets the seq, bytes keep theirs
    assert decode(passed[0]) == {**sonar, "seq": seq}
    assert passed[1] == b"not json"                                 # passed on as it came: not decoded here
    assert not sender.sock.poll(200), "a one-way message is answered by nothing"
    # and without anything attached or passed: the message alone
    sender.send(sensors_msg(4))
    assert svc.poll(WAIT_MS) == 1
    assert got[-1][1:] == (True, [], [])


def _nav() -> dict:
    return {"type": "nav", "t": 0.0, "mode": "hold", "X_com": 0.0, "Y_com": 0.0, "psi_com": 0.0,
            "depth_com": 0.4, "fix": False, "fix_t": 0.0, "fix_X": 0.0, "fix_Y": 0.0, "fix_var": 0.0,
            "phase": "p", "Xdot_com": 0.0, "Ydot_com": 0.0, "psidot_com": 0.0, "Xddot_com": 0.0,
            "Yddot_com": 0.0, "psiddot_com": 0.0}


def _raw(sender: Sender, frames: list) -> None:
    wire.send_frames(sender.sock, [wire.ONEWAY, *frames])


BAD = [
    ("not JSON", lambda s: _raw(s, [b"\xff garbage"]), "not UTF-8"),
    ("a missing field", lambda s: _raw(s, [json.dumps({"type": "sensors", "seq": 50, "tick": 1}).encode()]),
     "missing"),
    ("a bad attached message", lambda s: _raw(s, [encode({**sensors_msg(1), "seq": 51}), wire.ATTACHED, b"{}"]),
     "attached message"),
    ("an attached type sensors cannot carry",
     lambda s: _raw(s, [encode({**sensors_msg(1), "seq": 52}), wire.ATTACHED, encode({"type": "ping", "seq": 1})]),
     "cannot carry an attached ping"),
    ("one too many", lambda s: _raw(s, [encode({**sensors_msg(1), "seq": 53}), wire.ATTACHED,
                                        *[encode({"type": "estimate_query", "seq": 0})] * 3, wire.PASSED, b"a", b"b"]),
     "more than 4 attached"),
    ("a type the service does not handle", lambda s: s.send({"type": "contact", "t": 0.0, "body": "com",
                                                             "obstacle": "cylinder", "speed": 0.0, "impulse": 0.0,
                                                             "X": 0.0, "Y": 0.0}, seq=54),
     "does not handle contact"),
    ("a handler that raises", lambda s: s.send(sensors_msg(-1), seq=55), "negative tick"),
    ("a replayed seq", lambda s: s.send(sensors_msg(1), seq=2), "replayed or out-of-order seq 2"),
]


@pytest.mark.parametrize("what, send, reason", BAD, ids=[b[0] for b in BAD])
def test_a_refused_oneway_message_goes_to_the_rings_owner_and_the_service_goes_on(oneway, what, send, reason):
    svc, sender, got, owner, owner_ep = oneway
    svc.open_ring(owner_ep, owner_ep)
    sender.send(sensors_msg(1), seq=40)          # a good one first: the replayed seq has one to follow
    assert svc.poll(WAIT_MS) == 1 and len(got) == 1
    before = svc.rejected
    send(sender)
    assert svc.poll(WAIT_MS) == 1
    frames = recv_json(owner)
    assert frames[1] == wire.ONEWAY, frames       # [identity, ONEWAY, error]: one way to the owner
    err = frames[2]
    assert err["type"] == "error" and reason in err["reason"], err
    assert err["seq"] >= 1
    assert svc.rejected == before + 1 and len(got) == 1
    assert not sender.sock.poll(100), "nothing goes back to the sender when a ring is open"
    sender.send(sensors_msg(2), seq=1000)        # the service goes on
    assert svc.poll(WAIT_MS) == 1 and got[-1][0]["tick"] == 2


def test_without_a_ring_the_refusal_goes_back_to_the_senders_socket(oneway):
    svc, sender, got, _, _ = oneway
    sender.send(sensors_msg(-1))
    assert svc.poll(WAIT_MS) == 1
    frames = recv_json(sender.sock)
    assert frames[0] == wire.ONEWAY and frames[1]["type"] == "error" and "negative tick" in frames[1]["reason"]


def test_the_rings_errors_keep_growing_seqs_at_the_owner(oneway):
    """Errors of refused messages whose seq is unknown (0) or replayed still
    pass the owner's check of growing seqs: each is sent above the last."""
    svc, sender, _, _, _ = oneway
    owner = Service("sim", log=lambda s: None)
    errors = []
    owner.on("error", lambda msg, p: errors.append((msg, p.oneway)) or DEFER)
    try:
        svc.open_ring(owner.endpoint, owner.endpoint)
        for _ in range(3):
            _raw(sender, [b"\xff garbage"])       # seq 0 each time
            assert svc.poll(WAIT_MS) == 1
            assert owner.poll(WAIT_MS) == 1
        assert [(e["type"], e["seq"], ow) for e, ow in errors] == [("error", 1, True), ("error", 2, True),
                                                                   ("error", 3, True)]
        assert owner.rejected == 0
    finally:
        owner.close()


def test_a_request_cannot_pass_messages_on(oneway):
    svc, _, got, _, _ = oneway
    client = Client(svc.endpoint, timeout_s=WAIT_MS / 1000, retries=0)
    try:
        call = client.send_request("sensors", attach=[wire.PASSED, encode({"type": "estimate_query", "seq": 0})],
                                   **{k: v for k, v in sensors_msg(1).items() if k != "type"})
        assert svc.poll(WAIT_MS) == 1
        with pytest.raises(BridgeRefused, match="attached message"):
            client.wait_reply(call)
        assert got == []
    finally:
        client.close()


# -- the world's tick over the ring, with the real levels' services ------------------

def _ticks(run_dir: str, ring: bool, ticks: int) -> dict:
    os.makedirs(run_dir)
    old = os.environ.get("PHOENIX_RING")
    os.environ["PHOENIX_RING"] = "1" if ring else "0"
    lv = Levels(run_dir)
    try:
        lv.start()
        assert (lv.ss.ring is not None) == ring
        for _ in range(ticks):
            lv.ss.step()
        handled = lv.exec_svc.handled
    finally:
        lv.close()
        if old is None:
            del os.environ["PHOENIX_RING"]
        else:
            os.environ["PHOENIX_RING"] = old
    md5 = {}
    for name in LOGS:
        with open(os.path.join(run_dir, name), "rb") as fh:
            md5[name] = hashlib.md5(fh.read()).hexdigest()
    return {"md5": md5, "handled": handled}


@pytest.mark.timeout(600)
def test_the_ring_makes_the_same_bytes_as_the_two_round_trips(tmp_path):
    ring = _ticks(str(tmp_path / "ring"), True, 600)
    relay = _ticks(str(tmp_path / "relay"), False, 600)
    assert ring["md5"] == relay["md5"]
    with open(tmp_path / "ring" / "fixes.csv", encoding="utf-8") as fh:
        assert sum(1 for _ in fh) - 1 > 3            # the fixes' nav requests ran in the ring too
    # the execution service handled the ring request (and the ring_frames request
    # when this process has binary frames, bridge.oneway.FRAMES), one sensors a
    # tick, and the navs with a fix
    assert ring["handled"] == relay["handled"] + 1 + (1 if _oneway.FRAMES else 0)


def test_a_refusal_on_the_ring_stops_the_tick_with_its_reason(tmp_path):
    lv = Levels(str(tmp_path))
    try:
        lv.start()
        lv.ss.step()
        lv.ss._handed = [b"{not json"]          # tick 1's sensors pass on a nav that is not JSON
        with pytest.raises(BridgeRefused, match="attached message") as exc:
            lv.ss.step()
        assert exc.value.reason.startswith("attached message")
        assert lv.exec_svc.rejected == 1
    finally:
        lv.close()


def test_a_level_that_stops_answering_is_named(tmp_path):
    lv = Levels(str(tmp_path), peer_timeout_s=1.0)
    try:
        lv.start()
        lv.ss.step()
        lv.ts.svc.stopping = True                # the tactical level's loop ends and closes its socket
        lv.threads[1].join(10)
        t0 = time.monotonic()
        with pytest.raises(RingTimeout, match="tactical did not answer a ping") as exc:
            lv.ss.step()
        assert isinstance(exc.value, BridgeTimeout)   # SimService.run: "level stopped answering: ..."
        assert time.monotonic() - t0 >= 1.0
        assert "execution" not in str(exc.value).split("(")[-1]
    finally:
        lv.close()


def test_status_is_answered_while_the_world_waits_for_the_ring(tmp_path):
    lv = Levels(str(tmp_path), peer_timeout_s=30.0)
    answers = []
    try:
        lv.start()
        lv.ss.step()
        lv.exec_svc.stopping = True              # the ring stops at the execution level
        lv.threads[0].join(10)

        def ask():
            with Client(lv.ss.svc.endpoint, timeout_s=10.0, retries=0) as c:
                answers.append(c.request("status"))
                c.request("shutdown")
        th = threading.Thread(target=ask)
        th.start()
        from bridge.client import BridgeAborted
        with pytest.raises(BridgeAborted):
            lv.ss.step()
        th.join(10)
        assert answers and answers[0]["type"] == "sim_status" and answers[0]["tick"] == 1
    finally:
        lv.close()


# -- a whole lockstep run over sockets ------------------------------------------------

def _lockstep_run(run_dir: str, ring: bool) -> dict:
    """`conftest.lockstep_world_run` over the ring, or (``ring`` False) with
    the ring closed at the start: the two round trips."""
    def configure(ss):
        assert ss.ring is not None, "a lockstep world with socket peers runs the ring"
        if not ring:
            ss._close_ring()
    return lockstep_world_run(run_dir, configure)


@pytest.mark.process
@pytest.mark.mission
@pytest.mark.timeout(900)
def test_a_lockstep_run_over_the_ring_writes_the_same_bytes(tmp_path):
    ring = _lockstep_run(str(tmp_path / "ring"), True)
    relay = _lockstep_run(str(tmp_path / "relay"), False)
    assert ring["md5"] == relay["md5"]
    assert ring["ticks"] == relay["ticks"] > 1000
    # with the ring the world handled one head_command a tick (its own socket)
    # and nothing came back as a reply; with the relay it handled none
    assert ring["world_handled"] == ring["ticks"]
    assert relay["world_handled"] == 0
    for n in ("execution", "tactical"):
        assert ring["stats"][n]["rejected"] == relay["stats"][n]["rejected"] == 0
    # the levels handled the same messages (the ring's request each, one way or not)
    assert ring["stats"]["execution"]["handled"] == relay["stats"]["execution"]["handled"]


def test_real_time_and_the_in_process_engine_keep_their_requests(tmp_path):
    """The ring is the lockstep services engine's: a real-time start, or a
    world with in-process peers, opens none (and sends no ``ring``)."""
    os.makedirs(tmp_path / "rt")
    lv = Levels(str(tmp_path / "rt"))
    try:
        lv.ss.on_start({"mode": "realtime", "warp": 1.0, "max_sim_time_s": 3000.0}, None)
        assert lv.ss.ring is None and not lv.ss.relay
        assert lv.exec_svc.ring is None and lv.ts.svc.ring is None
    finally:
        lv.close()
    from engine.bench import make_engine
    os.makedirs(tmp_path / "inproc")
    eng, _ack = make_engine(str(tmp_path / "inproc"))
    try:
        assert eng.sim.relay and eng.sim.ring is None
        assert eng.execution.ring is None and eng.tactical.svc.ring is None
    finally:
        eng.close()


# -- the one-way shortcut of Service.handle_frames -------------------------------

def _recording_service(shortcut: bool):
    """A service whose handler, refusals and log are recorded, with the one-way
    shortcut (`Service._handle_oneway`) on or off (the general path)."""
    rec = []
    svc = Service("execution", log=lambda s: rec.append(("log", s)))
    svc.oneway_shortcut = shortcut

    def on_sensors(msg, pending):
        if msg["tick"] < 0:
            raise ValueError("negative tick")
        rec.append(("got", msg, pending.seq, pending.request_type, pending.envelope, pending.oneway,
                    list(pending.attached), list(pending.passed), pending.local))
        return DEFER
    svc.on("sensors", on_sensors, attached=("nav", "estimate_query"))
    svc.refused_oneway = lambda err: rec.append(("refused", err))
    return svc, rec


def test_the_oneway_shortcut_dispatches_and_refuses_as_the_general_path():
    """Random multipart messages (markers anywhere, good and bad messages,
    too many attached, replayed seqs, two peers) through `handle_frames` with the
    shortcut and without it: the same handler calls, refusals, log lines, counts
    and remembered seqs."""
    import random
    rnd = random.Random(20261216)
    nav = _nav()
    pieces = [wire.ONEWAY, wire.ATTACHED, wire.PASSED, b"\xff garbage", b"{}", b"not json",
              encode({"type": "estimate_query", "seq": 0}), encode({"type": "ping", "seq": 3})]
    a, rec_a = _recording_service(True)
    b, rec_b = _recording_service(False)
    try:
        for i in range(3000):
            seq = rnd.choice([i + 10, i + 10, 5, 0])
            tick = rnd.choice([1, 2, -1])
            msgs = [encode({**sensors_msg(tick), "seq": seq}), encode({**nav, "seq": seq}),
                    encode({"type": "contact", "seq": seq, "t": 0.0, "body": "com", "obstacle": "cylinder",
                            "speed": 0.0, "impulse": 0.0, "X": 0.0, "Y": 0.0})]
            body = [rnd.choice(msgs + pieces) for _ in range(rnd.randint(0, 8))]
            if rnd.random() < 0.3:            # well formed: [ONEWAY, sensors, ATTACHED, a..., PASSED, p...]
                body = [wire.ONEWAY, msgs[0], wire.ATTACHED,
                        *rnd.sample([msgs[1], pieces[6]], rnd.randint(0, 2)), wire.PASSED,
                        *[b"passed"] * rnd.randint(0, 2)]
            elif rnd.random() < 0.8:
                body = [wire.ONEWAY, msgs[0]] + ([wire.ATTACHED] if rnd.random() < 0.7 else []) + body
            frames = [rnd.choice([b"peer-1", b"peer-2"])] + body
            a.handle_frames(list(frames))
            b.handle_frames(list(frames))
            assert rec_a == rec_b, (i, frames)
            assert (a.rejected, a.handled, a._last_seq) == (b.rejected, b.handled, b._last_seq), (i, frames)
        kinds = {r[0] for r in rec_a}
        assert kinds == {"got", "refused", "log"}       # every outcome was exercised
        assert sum(1 for r in rec_a if r[0] == "got" and r[6] and r[7]) > 10
    finally:
        a.close()
        b.close()
