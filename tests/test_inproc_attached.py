"""Attached messages in-process (`bridge.inproc`) behave as on the wire.

- The same requests with attached messages, sent by a `bridge.client.Client`
  to a service over a socket and by a `bridge.inproc.LocalClient` to the same
  kind of service in a `Group`, reach the handler in the same order with the
  same fields, come back attached to the reply the same way, pass on the
  same way, and bad ones are refused with the same ``error`` (reason and
  field) and counted the same; the service goes on.
- What crosses in-process is a copy: a handler that changes the attached
  messages it got, or a sender that changes what it attached, changes
  nothing on the other side.
- The in-process engine relays the estimate and the nav as the services
  engine does (docs/INTERFACES.md, "One lockstep tick"): only navs with a fix
  are requests, and its logs are the same bytes as with the direct navs.
"""

from __future__ import annotations

import hashlib
import json
import math
import os

import pytest

from bridge import wire
from bridge.client import BridgeRefused, Client
from bridge.inproc import Group, Received
from bridge.schema import SchemaError, decode, encode
from bridge.service import DEFER, Service

#: Longest wait for one reply in these tests, ms.
WAIT_MS = 10000


def nav(tick: int) -> dict:
    return {"type": "nav", "t": 0.1 * tick, "mode": "hold", "X_com": 0.0, "Y_com": 0.0, "psi_com": 0.0,
            "depth_com": 0.4, "fix": False, "fix_t": 0.0, "fix_X": 0.0, "fix_Y": 0.0, "fix_var": 0.0, "phase": "p",
            "Xdot_com": 0.0, "Ydot_com": 0.0, "psidot_com": 0.0, "Xddot_com": 0.0, "Yddot_com": 0.0,
            "psiddot_com": 0.0}


EST = {"type": "estimate", "t": 0.5, "X_hat": 1.0, "Y_hat": 2.0, "u_hat": 0.0, "v_hat": 0.0, "psi": 0.0,
       "r": 0.0, "depth": 0.4, "fixes": 3, "fault": ""}
SONAR = dict(tick=5, t=0.5, ping_t=[0.45], ping_bearing=[0.1], ping_range=[1.5], ping_psi=[0.0])
HEAD = {"type": "head_command", "mode": "off", "center": 0.0, "width": 0.0, "step": 0.0, "end": False}


class Wire:
    """A service and a client over a socket, served in this thread."""

    def __init__(self):
        self.svc = Service("tactical", log=lambda s: None)
        self.client = Client(self.svc.endpoint, timeout_s=WAIT_MS / 1000, retries=0)

    def exchange(self, msg_type, attach=None, **fields):
        call = self.client.send_request(msg_type, attach=attach, **fields)
        assert self.svc.poll(WAIT_MS) == 1
        return self.client.wait_reply(call), call

    @staticmethod
    def attached(call) -> list:
        """The messages attached to a reply, as dicts."""
        return [decode(a) for a in call.attached]

    def close(self):
        self.client.close()
        self.svc.close()


class InProc(Wire):
    """The same service in a `Group`, with a `LocalClient`."""

    def __init__(self):
        self.svc = Service("tactical", log=lambda s: None)
        self.group = Group([self.svc])
        self.client = self.group.client(self.svc)

    def exchange(self, msg_type, attach=None, **fields):
        call = self.client.send_request(msg_type, attach=attach, **fields)
        return self.client.wait_reply(call), call

    @staticmethod
    def attached(call) -> list:
        assert all(type(a) is Received for a in call.attached)
        return [a.msg for a in call.attached]


@pytest.fixture(params=[Wire, InProc], ids=["wire", "inproc"])
def side(request):
    s = request.param()
    yield s
    s.close()


def test_attached_messages_reach_the_handler_in_order_and_come_back(side):
    seen = []

    def on_sonar(msg, pending):
        seen.append([(a["type"], a["t"], a["seq"]) for a in pending.attached])
        side.svc.reply(pending, HEAD, attach=[nav(7)])
        return DEFER
    side.svc.on("sonar", on_sonar, attached=("estimate", "nav"))
    reply, call = side.exchange("sonar", attach=[EST, encode({**nav(4), "seq": 99})], **SONAR)
    # a dict attached gets the request's seq; bytes go as they are
    assert seen == [[("estimate", 0.5, call.seq), ("nav", 0.4, 99)]]
    assert reply["type"] == "head_command" and reply["seq"] == call.seq
    back = side.attached(call)
    assert len(back) == 1 and back[0]["type"] == "nav" and back[0]["t"] == pytest.approx(0.7)
    assert back[0]["seq"] == call.seq
    # what came attached to a reply passes on as it is (its seq too)
    _, call2 = side.exchange("sonar", attach=call.attached, **{**SONAR, "tick": 6})
    assert seen[-1] == [("nav", pytest.approx(0.7), call.seq)]
    assert side.svc.handled == 2 and side.svc.rejected == 0


def test_a_request_without_attachments_has_none(side):
    reply, call = side.exchange("ping")
    assert reply["type"] == "pong" and call.attached == []


@pytest.mark.parametrize("attach, words, field", [
    ([b"{not json"], "attached message: message is not JSON", ""),
    ([{"type": "ping"}], "sonar cannot carry an attached ping", "type"),
    ([json.dumps({"type": "estimate", "seq": 1, "t": 0.0}).encode()], "attached message: missing field",
     "X_hat"),
    ([encode({"type": "ping", "seq": 1})] * (wire.MAX_ATTACHED + 1), f"more than {wire.MAX_ATTACHED}", ""),
    ([EST, b"{not json", {"type": "ping"}], "attached message: message is not JSON", ""),
])
def test_bad_attached_messages_are_refused_the_same_way(side, attach, words, field):
    handled = []
    side.svc.on("sonar", lambda msg, pending: handled.append(msg) or {}, attached=("estimate",))
    with pytest.raises(BridgeRefused) as exc:
        side.exchange("sonar", attach=attach, **SONAR)
    assert exc.value.reason.startswith(words)
    assert exc.value.field == field
    assert handled == [] and side.svc.rejected == 1
    reply, _ = side.exchange("ping")                 # the service goes on
    assert reply["type"] == "pong"


@pytest.mark.parametrize("head, attach, words", [
    (dict(HEAD, center=1), [], None),                          # an int in a float field: made a float
    (dict(HEAD, width=math.nan), [], "internal error: number is not finite"),
    (dict(HEAD, mode="sideways"), [], "internal error"),
    ({k: v for k, v in HEAD.items() if k != "step"}, [], "internal error: missing field"),
    (HEAD, [dict(nav(3), X_com=2)], None),                     # an attached int: made a float
    (HEAD, [dict(nav(3), fix_var=math.inf)], "internal error: number is not finite"),
    (HEAD, [{"type": "nav"}], "internal error: missing field"),
])
def test_a_reply_is_checked_and_normalised_the_same_way(side, head, attach, words):
    # the reply's check (the compiled one, or field by field when it fails) on
    # both paths of `Service.reply`: the socket's encode and the in-process copy
    side.svc.log = lambda s: None
    side.svc.on("sonar", lambda msg, pending: side.svc.reply(pending, head, attach=attach) or DEFER,
                attached=("estimate",))
    if words is not None:
        with pytest.raises(BridgeRefused) as exc:
            side.exchange("sonar", **SONAR)
        assert exc.value.reason.startswith(words), exc.value.reason
    else:
        reply, call = side.exchange("sonar", **SONAR)
        assert type(reply["center"]) is float and reply["center"] == head["center"]
        back = side.attached(call)
        assert [type(m["X_com"]) for m in back] == [float] * len(attach)
        assert [m["X_com"] for m in back] == [m["X_com"] for m in attach]
    reply, _ = side.exchange("ping")                 # the service goes on
    assert reply["type"] == "pong"


def test_an_invalid_attached_dict_raises_at_the_sender_and_nothing_goes(side):
    side.svc.on("sonar", lambda msg, pending: {}, attached=("estimate",))
    with pytest.raises(SchemaError, match="missing field"):
        side.client.send_request("sonar", attach=[{"type": "estimate", "t": 0.0}], **SONAR)
    reply, _ = side.exchange("ping")
    assert reply["type"] == "pong" and side.svc.handled == 1 and side.svc.rejected == 0


def test_a_type_registered_without_attachments_refuses_them(side):
    with pytest.raises(BridgeRefused, match="ping cannot carry an attached nav"):
        side.exchange("ping", attach=[nav(1)])


def test_what_crosses_in_process_is_a_copy():
    svc = Service("tactical", log=lambda s: None)
    group = Group([svc])
    client = group.client(svc)
    got = []

    def on_sonar(msg, pending):
        got.append(pending.attached)
        for a in pending.attached:
            a["t"] = -1.0                # the receiver scribbles on what it got
        out = nav(8)
        svc.reply(pending, HEAD, attach=[out])
        out["t"] = -2.0                  # and on what it attached, after replying
        return DEFER
    try:
        svc.on("sonar", on_sonar, attached=("estimate", "nav"))
        est = dict(EST)
        call = client.send_request("sonar", attach=[est], **SONAR)
        est["X_hat"] = 99.0              # the sender changes its dict after sending
        client.wait_reply(call)
        assert got[0][0]["X_hat"] == 1.0 and est["t"] == 0.5
        relayed = call.attached[0]
        assert relayed.msg["t"] == pytest.approx(0.8)
        client.wait_reply(client.send_request("sonar", attach=[relayed], **SONAR))
        assert got[1][0] is not relayed.msg and relayed.msg["t"] == pytest.approx(0.8)
    finally:
        svc.close()


def _md5s(run_dir: str) -> dict:
    out = {}
    for name in ("telemetry.csv", "sonar.csv", "fixes.csv"):
        with open(os.path.join(run_dir, name), "rb") as fh:
            out[name] = hashlib.md5(fh.read()).hexdigest()
    return out


def _hold_run(run_dir: str, relay: bool, ticks: int = 900) -> dict:
    """The in-process engine holding pose 1 (`engine.bench.make_engine`: the
    sonar, the fixes and the navs all run); ``relay`` False forces the direct
    nav requests. Returns the logs' md5s and the execution service's counts."""
    from engine.bench import make_engine
    os.makedirs(run_dir)
    eng, _ack = make_engine(run_dir)
    try:
        assert eng.sim.relay, "a lockstep world with in-process peers relays"
        eng.sim.relay = relay
        for _ in range(ticks):
            eng.sim.svc.poll(0)
            eng.sim.step()
        handled = eng.execution.handled
    finally:
        eng.close()
    with open(os.path.join(run_dir, "fixes.csv"), encoding="utf-8") as fh:
        fixes = sum(1 for _ in fh) - 1
    return {"md5": _md5s(run_dir), "navs": handled - ticks, "fixes": fixes}


@pytest.mark.timeout(600)
def test_the_in_process_relay_writes_the_same_bytes_with_fewer_navs(tmp_path):
    relayed = _hold_run(str(tmp_path / "relay"), True)
    direct = _hold_run(str(tmp_path / "direct"), False)
    assert relayed["md5"] == direct["md5"]
    assert relayed["fixes"] == direct["fixes"] > 5
    assert direct["navs"] > relayed["navs"] + 50        # the tactical level's periodic navs
    assert relayed["navs"] == relayed["fixes"]          # only the navs with a fix are requests
