"""The tactical service's lockstep hold, against the real execution and
tactical services: the world's tick is not answered while the strategic level
has an event it has not answered with its next directive (and before its first
directive); in real time the tick is never held."""

from __future__ import annotations

import pytest

from bridge.client import Client
from run.testing import start_service, stop

pytestmark = pytest.mark.process

HOLD_PROBE_S = 0.4
#: The tactical service's heartbeat period here, s: none within a test. The
#: test is the strategic level, so no watchdog needs one, and a heartbeat
#: answering the waiting directive would be an event the test did not make
#: (on a busy machine the held test's ticks can take the default 0.5 s).
NO_HEARTBEAT_S = "3600"


@pytest.fixture
def levels(tmp_path, request):
    mode = request.param
    ex, ex_ep = start_service("execution.service", "--run-dir", str(tmp_path), "--mode", mode)
    ta, ta_ep = start_service("tactical.service", "--mode", mode, "--heartbeat-s", NO_HEARTBEAT_S)
    with Client(ta_ep) as c:
        c.request("peers", execution=ex_ep, tactical=ta_ep)
    yield ex_ep, ta_ep
    stop(ta)
    stop(ex)


def tick(world_t: Client, world_e: Client, k: int):
    """Send tick k's sonar and sensors together, as the world does; return the calls."""
    t = 0.1 * k
    sonar = world_t.send_request("sonar", tick=k, t=t, ping_t=[], ping_bearing=[], ping_range=[],
                                 ping_psi=[])
    world_e.request("sensors", tick=k, t=t, psi=0.0, r=0.0, depth=0.0, gyro_valid=True)
    return sonar


def directive(action: str) -> dict:
    return dict(action=action, X_com=0.0, Y_com=0.0, psi_com=0.0, depth_com=0.4, wake_at=-1.0,
                phase="p", sigma_o_x=0.08, sigma_o_y=0.08, sigma_o_psi=0.1, w_e=1.0, w_edot=1.0)


def replied(client: Client, call, within_s: float) -> bool:
    return bool(client.sock.poll(int(within_s * 1000)))


@pytest.mark.parametrize("levels", ["lockstep"], indirect=True)
def test_lockstep_holds_the_tick_until_the_strategic_level_answers(levels):
    ex_ep, ta_ep = levels
    with Client(ta_ep, timeout_s=5.0, retries=0) as world_t, \
            Client(ex_ep, timeout_s=5.0, retries=0) as world_e, \
            Client(ta_ep, timeout_s=5.0, retries=0) as strategic:
        call = tick(world_t, world_e, 0)
        assert not replied(world_t, call, HOLD_PROBE_S), "tick 0 answered before any directive"
        ev = strategic.request("directive", **directive("idle"))
        assert ev["kind"] == "started" and ev["t"] == 0.0
        # the event is not answered yet: the tick stays held
        assert not replied(world_t, call, HOLD_PROBE_S), "tick answered while an event is unanswered"
        pending = strategic.send_request("directive", **directive("dive"))
        head = world_t.wait_reply(call)
        assert head["type"] == "head_command" and head["end"] is False
        # nothing else happened: the directive waits, the next ticks flow
        for k in (1, 2, 3):
            assert world_t.wait_reply(tick(world_t, world_e, k))["type"] == "head_command"
        assert not strategic.sock.poll(0)
        del pending


@pytest.mark.parametrize("levels", ["realtime"], indirect=True)
def test_realtime_never_holds_the_tick(levels):
    ex_ep, ta_ep = levels
    with Client(ta_ep, timeout_s=5.0, retries=0) as world_t, \
            Client(ex_ep, timeout_s=5.0, retries=0) as world_e, \
            Client(ta_ep, timeout_s=5.0, retries=0) as strategic:
        call = tick(world_t, world_e, 0)
        assert replied(world_t, call, 2.0), "realtime tick held"
        world_t.wait_reply(call)
        # the event queued meanwhile is there for the strategic level
        assert strategic.request("directive", **directive("idle"))["kind"] == "started"
