"""Messages attached to a request or a reply, and the lockstep tick that uses them.

- A request may carry whole messages attached (`bridge.wire.ATTACHED`): the
  handler gets them validated, in order; a reply may carry some back. A
  service refuses, with an ``error`` that names the problem, an attached
  message that is not valid, of a type the request cannot carry, or one too
  many; the service goes on.
- The execution service handles the navs attached to a ``sensors`` before
  those sensors, and answers an attached ``estimate_query`` after them with
  its estimate; an attached nav for a tick it has not sensed is refused.
- A lockstep five_pose run over sockets makes the same bytes with the relay
  of docs/INTERFACES.md (the estimate and the nav through the world's tick
  messages) as with the direct nav requests, and with the relay the tactical
  level asks the execution level directly only for navs with a fix.
"""

from __future__ import annotations

import json
import os

import pytest
from conftest import lockstep_world_run

from bridge import wire
from bridge.client import BridgeRefused, Client
from bridge.schema import encode
from bridge.service import DEFER, Service
from execution.service import serve_level

#: Longest wait for one reply in these tests, ms.
WAIT_MS = 10000


def sensors(tick: int) -> dict:
    return {"tick": tick, "t": 0.1 * tick, "psi": 0.0, "r": 0.0, "depth": 0.4, "gyro_valid": True}


def nav(tick: int) -> dict:
    return {"type": "nav", "t": 0.1 * tick, "mode": "hold", "X_com": 0.0, "Y_com": 0.0, "psi_com": 0.0,
            "depth_com": 0.4, "fix": False, "fix_t": 0.0, "fix_X": 0.0, "fix_Y": 0.0, "fix_var": 0.0, "phase": "p",
            "Xdot_com": 0.0, "Ydot_com": 0.0, "psidot_com": 0.0, "Xddot_com": 0.0, "Yddot_com": 0.0,
            "psiddot_com": 0.0}


def exchange(svc: Service, client: Client, msg_type: str, attach=None, **fields):
    """One request from ``client`` served by ``svc`` in this thread: (reply, call)."""
    call = client.send_request(msg_type, attach=attach, **fields)
    assert svc.poll(WAIT_MS) == 1
    return client.wait_reply(call), call


@pytest.fixture
def pair():
    svc = Service("tactical", log=lambda s: None)
    client = Client(svc.endpoint, timeout_s=WAIT_MS / 1000, retries=0)
    yield svc, client
    client.close()
    svc.close()


def test_attached_messages_reach_the_handler_in_order_and_come_back(pair):
    svc, client = pair
    seen = []

    def on_sonar(msg, pending):
        seen.append([(a["type"], a["t"]) for a in pending.attached])
        svc.reply(pending, {"type": "head_command", "mode": "off", "center": 0.0, "width": 0.0, "step": 0.0,
                            "end": False}, attach=[nav(7)])
        return DEFER
    svc.on("sonar", on_sonar, attached=("estimate", "nav"))
    est = {"type": "estimate", "t": 0.5, "X_hat": 1.0, "Y_hat": 2.0, "u_hat": 0.0, "v_hat": 0.0, "psi": 0.0,
           "r": 0.0, "depth": 0.4, "fixes": 3, "fault": ""}
    reply, call = exchange(svc, client, "sonar", attach=[est, nav(4)], tick=5, t=0.5, ping_t=[], ping_bearing=[],
                           ping_range=[], ping_psi=[])
    assert seen == [[("estimate", 0.5), ("nav", 0.4)]]
    assert reply["type"] == "head_command" and reply["seq"] == call.seq
    assert len(call.attached) == 1
    from bridge.schema import decode
    back = decode(call.attached[0])
    assert back["type"] == "nav" and back["t"] == pytest.approx(0.7) and back["seq"] == call.seq
    # bytes received attached pass on as they are
    reply, call2 = exchange(svc, client, "sonar", attach=call.attached, tick=6, t=0.6, ping_t=[],
                            ping_bearing=[], ping_range=[], ping_psi=[])
    assert seen[-1] == [("nav", 0.1 * 7)]


def test_a_request_without_attachments_is_answered_as_before(pair):
    svc, client = pair
    reply, call = exchange(svc, client, "ping")
    assert reply["type"] == "pong" and call.attached == []


@pytest.mark.parametrize("attach, words", [
    ([b"{not json"], "attached message"),
    ([{"type": "ping"}], "cannot carry an attached ping"),
    ([json.dumps({"type": "estimate", "seq": 1, "t": 0.0}).encode()], "attached message: missing field"),
    ([encode({"type": "ping", "seq": 1})] * (wire.MAX_ATTACHED + 1), f"more than {wire.MAX_ATTACHED}"),
])
def test_bad_attached_messages_are_refused_and_the_service_goes_on(pair, attach, words):
    svc, client = pair
    handled = []
    svc.on("sonar", lambda msg, pending: handled.append(msg) or {}, attached=("estimate",))
    call = client.send_request("sonar", attach=attach, tick=1, t=0.1, ping_t=[], ping_bearing=[], ping_range=[],
                               ping_psi=[])
    assert svc.poll(WAIT_MS) == 1
    with pytest.raises(BridgeRefused) as exc:
        client.wait_reply(call)
    assert words in exc.value.reason
    assert handled == [] and svc.rejected == 1
    reply, _ = exchange(svc, client, "ping")                 # the service goes on
    assert reply["type"] == "pong"


def test_a_type_registered_without_attachments_refuses_them(pair):
    svc, client = pair
    call = client.send_request("ping", attach=[nav(1)])
    assert svc.poll(WAIT_MS) == 1
    with pytest.raises(BridgeRefused, match="ping cannot carry an attached nav"):
        client.wait_reply(call)


class RecordingLevel:
    """Stands in for ExecutionLevel under the execution service's own handlers."""

    def __init__(self):
        self.calls = []

    def on_sensors(self, msg):
        self.calls.append(("sensors", msg["tick"]))
        return {"t": msg["t"], "v_ls": 0.0, "v_rs": 0.0, "v_blr": 0.0, "v_slr": 0.0, "v_vert": 0.0,
                "X_hat": 0.0, "Y_hat": 0.0, "u_hat": 0.0, "v_hat": 0.0, "X_com": 0.0, "Y_com": 0.0,
                "psi_com": 0.0, "surf_x": 0.0, "surf_y": 0.0, "surf_psi": 0.0, "mode": "off", "fault": "",
                "P_X": 0.0, "P_Y": 0.0, "P_u": 0.0, "P_v": 0.0, "cX_hat": 0.0, "cY_hat": 0.0,
                "current_on": 0}

    def on_nav(self, msg, reply=True):
        self.calls.append(("nav", round(msg["t"] * 10)))
        return self.estimate() if reply else None

    def estimate(self):
        n = len(self.calls)
        return {"t": 0.0, "X_hat": float(n), "Y_hat": 0.0, "u_hat": 0.0, "v_hat": 0.0, "psi": 0.0, "r": 0.0,
                "depth": 0.4, "fixes": n, "fault": ""}


def test_the_execution_service_handles_attached_navs_first_and_the_query_last():
    from bridge.schema import decode
    svc = Service("execution", log=lambda s: None)
    level = RecordingLevel()
    serve_level(svc, level, "lockstep")
    client = Client(svc.endpoint, timeout_s=WAIT_MS / 1000, retries=0)
    try:
        exchange(svc, client, "sensors", attach=[{"type": "estimate_query"}], **sensors(0))
        act, call = exchange(svc, client, "sensors", attach=[nav(0), {"type": "estimate_query"}], **sensors(1))
        assert level.calls == [("sensors", 0), ("nav", 0), ("sensors", 1)]
        assert act["type"] == "actuators" and act["phase"] == "p"      # the nav's phase, in force for tick 1
        est = decode(call.attached[0])
        assert est["type"] == "estimate" and est["fixes"] == 3         # after the sensors of tick 1
        # no query: no estimate attached
        _, call = exchange(svc, client, "sensors", **sensors(2))
        assert call.attached == []
        # a nav for a tick not sensed yet cannot go before these sensors
        c = client.send_request("sensors", attach=[nav(9)], **sensors(3))
        assert svc.poll(WAIT_MS) == 1
        with pytest.raises(BridgeRefused, match="whose sensors have not come"):
            client.wait_reply(c)
        assert level.calls[-1] == ("sensors", 2)
    finally:
        client.close()
        svc.close()


def _lockstep_run(run_dir: str, relay: bool) -> dict:
    """`conftest.lockstep_world_run` with the two round trips (the ring
    closed); ``relay`` False forces the direct nav requests. Returns the md5
    of each log, the execution service's handled count, the ticks and the fixes."""
    def configure(ss):
        assert ss.relay, "a lockstep world with socket peers relays"
        if ss.ring is not None:
            ss._close_ring()
        ss.relay = relay
    out = lockstep_world_run(run_dir, configure)
    with open(os.path.join(run_dir, "fixes.csv"), encoding="utf-8") as fh:
        fixes = sum(1 for _ in fh) - 1
    return {"md5": out["md5"], "handled": out["stats"]["execution"]["handled"], "ticks": out["ticks"],
            "fixes": fixes}


@pytest.mark.process
@pytest.mark.mission
@pytest.mark.timeout(900)
def test_the_relay_writes_the_same_bytes_with_fewer_navs(tmp_path):
    relayed = _lockstep_run(str(tmp_path / "relay"), True)
    direct = _lockstep_run(str(tmp_path / "direct"), False)
    assert relayed["md5"] == direct["md5"]
    assert relayed["ticks"] == direct["ticks"] > 1000
    assert relayed["fixes"] == direct["fixes"] > 10
    # handled by the execution service: one sensors a tick, the launcher's
    # requests, and the navs that came directly from the tactical level
    navs_relayed = relayed["handled"] - relayed["ticks"]
    navs_direct = direct["handled"] - direct["ticks"]
    assert navs_direct > 0.5 * direct["ticks"]               # a nav most ticks (the moving set-point)
    assert navs_relayed <= 2 * relayed["fixes"] + 5          # only the navs with a fix
