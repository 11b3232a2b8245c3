"""`surface` holds the horizontal pose (TacticalParams.surface_mode).

The default ``"hold"``: once the execution level has a fix, a surface
directive holds the pose the estimate had when it came (mode 'hold', depth
0), so a vehicle near a wall does not drift into it while it ascends. The
paper's ``"depth"``: mode 'depth', the horizontal thrusters off; also before
any fix (the position is unknown then)."""

import math

from tactical.navigator import TacticalNavigator
from tactical.params import TacticalParams


def directive(action, X=0.0, Y=0.0, psi=0.0, depth=0.4):
    return {"type": "directive", "seq": 3, "action": action, "X_com": X, "Y_com": Y,
            "psi_com": psi, "depth_com": depth, "wake_at": -1.0}


def estimate(t, X, Y, psi, fixes, depth=0.4):
    return {"t": t, "X_hat": X, "Y_hat": Y, "u_hat": 0.0, "v_hat": 0.0, "psi": psi, "r": 0.0,
            "depth": depth, "fixes": fixes, "fault": ""}


def sonar(t):
    return {"tick": int(round(t * 10)), "t": t, "ping_t": [], "ping_bearing": [], "ping_range": [],
            "ping_psi": []}


# a station pose whose sonar head is 0.15 m from the east wall (x = 2.96 m)
POSE = (2.31, -1.2, 0.0)
EST = (2.33, -1.18, 0.02)        # the estimate, 2-3 cm off the set-point


def surfacing(params):
    nav = TacticalNavigator(params)
    nav.on_directive(directive("hold", *POSE))
    nav.on_sonar(sonar(0.0))
    nav.on_estimate(estimate(0.0, *POSE, fixes=5))      # on the pose: its trajectory is done
    nav.on_sonar(sonar(0.05))
    nav.on_estimate(estimate(0.05, *EST, fixes=5))      # the estimate then 2.8 cm off
    nav.on_directive(directive("surface", *POSE))
    msgs = []
    for k in range(1, 201):
        msgs.append(nav.on_sonar(sonar(0.1 * k)))
        nav.on_estimate(estimate(0.1 * k, *EST, fixes=5, depth=0.4 - 0.001 * k))
    return msgs


def test_surface_holds_the_set_point_it_is_on_at_depth_zero():
    msgs = surfacing(TacticalParams())
    for m in msgs:
        assert m["mode"] == "hold" and m["depth_com"] == 0.0
        # the guidance takes the command from the estimate back to the set-point
        assert math.hypot(m["X_com"] - POSE[0], m["Y_com"] - POSE[1]) <= 0.03
    m = msgs[-1]
    assert (m["X_com"], m["Y_com"], m["psi_com"]) == POSE
    assert (m["Xdot_com"], m["Ydot_com"], m["psidot_com"]) == (0.0, 0.0, 0.0)


def test_surface_off_the_set_point_holds_the_estimated_pose():
    """An abort on the way (the estimate 0.03 m off with a radius of 0.02
    m): hold where the vehicle is, not the far set-point."""
    for m in surfacing(TacticalParams(surface_setpoint_radius_m=0.02)):
        assert m["mode"] == "hold" and m["depth_com"] == 0.0
        assert (m["X_com"], m["Y_com"]) == EST[:2]
        assert math.isclose(m["psi_com"], EST[2])
        assert (m["Xdot_com"], m["Ydot_com"], m["psidot_com"]) == (0.0, 0.0, 0.0)


def test_paper_surface_turns_the_horizontal_thrusters_off():
    for m in surfacing(TacticalParams(surface_mode="depth")):
        assert m["mode"] == "depth" and m["depth_com"] == 0.0


def test_surface_before_any_fix_is_depth_only():
    nav = TacticalNavigator(TacticalParams())
    nav.on_sonar(sonar(0.0))
    nav.on_estimate(estimate(0.0, 0.0, 0.0, 0.0, fixes=0))
    nav.on_directive(directive("surface", *POSE))
    m = nav.on_sonar(sonar(0.1))
    assert m["mode"] == "depth" and m["depth_com"] == 0.0


def test_surfaced_event_still_comes():
    nav = TacticalNavigator(TacticalParams())
    nav.on_sonar(sonar(0.0))
    nav.on_estimate(estimate(0.0, *EST, fixes=5))
    nav.on_directive(directive("surface", *POSE))
    nav.on_sonar(sonar(0.1))
    _, ev = nav.on_estimate(estimate(0.1, *EST, fixes=5, depth=0.02))
    assert [e["kind"] for e in ev] == ["surfaced"]


def test_the_sonar_keeps_tracking_while_surfacing_on_hold():
    nav = TacticalNavigator(TacticalParams())
    nav.on_sonar(sonar(0.0))
    nav.on_estimate(estimate(0.0, *EST, fixes=5))
    nav.on_directive(directive("surface", *POSE))
    assert nav.sonar_on
    paper = TacticalNavigator(TacticalParams(surface_mode="depth"))
    paper.on_sonar(sonar(0.0))
    paper.on_estimate(estimate(0.0, *EST, fixes=5))
    paper.on_directive(directive("surface", *POSE))
    assert not paper.sonar_on


def test_surface_mode_is_checked():
    import pytest
    with pytest.raises(ValueError, match="surface_mode"):
        TacticalParams(surface_mode="float")
