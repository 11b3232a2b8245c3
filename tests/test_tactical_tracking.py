"""Tracking that survives yaw and model error: the sector from the newest
gyro heading, its width from the uncertainty, the local re-search, the
account of a lost target, and the guidance's nav output.

The head is the simulation's own stepped head (sim.sonar.SonarHead) and the
ranges are single rays against the paper's tank (sim.sonar.ray_range):
independent code. The estimate reaches the navigator only every 5 ticks, as
the service sends the nav then (tactical/service.py)."""

import json
import math

import pytest

from common.angles import wrap_pi
from sim.sonar import SonarHead, ray_range
from tactical.navigator import TacticalNavigator
from tactical.params import TacticalParams
from tactical.sonar_manager import SonarManager

WALLS = (-3.04, 2.96, -3.0, 3.0)


def directive(action, X=0.0, Y=0.0, psi=0.0, depth=0.4):
    return {"action": action, "X_com": X, "Y_com": Y, "psi_com": psi, "depth_com": depth, "wake_at": -1.0}


def run(nav, pose_of_t, n_ticks, t0=0.0, est_every=5, est_offset=(0.0, 0.0), r_cyl=0.25, head=None):
    """Closed loop of navigator, head and rays; returns (navs, events, nav-frame sector errors)."""
    head = head or SonarHead(math.radians(0.9))
    navs, evs, errs = [], [], []
    est = None
    for k in range(n_ticks):
        t = round(t0 + 0.1 * k, 6)
        X, Y, psi, r = pose_of_t(t)
        pings = {"t": t, "ping_t": [], "ping_bearing": [], "ping_range": [], "ping_psi": []}
        if head.mode != "off":
            b = head.bearing
            sx, sy = X + 0.5 * math.cos(psi), Y + 0.5 * math.sin(psi)
            rng = ray_range(sx, sy, psi + b, WALLS, r_cyl)
            head.advance()
            for key, v in zip(("ping_t", "ping_bearing", "ping_range", "ping_psi"), (t, b, rng, psi)):
                pings[key].append(v)
        navs.append(nav.on_sonar(pings))
        if est is None or k % est_every == 0:
            est = {"t": t, "X_hat": X + est_offset[0], "Y_hat": Y + est_offset[1], "u_hat": 0.0, "v_hat": 0.0,
                   "psi": psi, "r": r, "depth": 0.4, "fixes": nav.counters["fixes"], "fault": ""}
        cmd, ev = nav.on_estimate(est)
        evs.extend(ev)
        head.set(cmd["mode"], cmd["center"], cmd["width"], cmd["step"])
        if cmd["mode"] == "sector" and nav.counters["fixes"] > 0:
            # once a track has started (before, the sector is aimed at the held candidate's own fix)
            sx, sy = X + 0.5 * math.cos(psi), Y + 0.5 * math.sin(psi)
            errs.append(abs(wrap_pi(cmd["center"] + psi + r * 0.1 - math.atan2(-sy, -sx))))
    return navs, evs, errs


def test_sector_width_closed_form():
    p = TacticalParams()
    m = SonarManager(p)
    step = p.head_step_rad
    assert m.sector_width(0.0, 2.0, 0.0) == pytest.approx(p.psi_sw_rad)       # +-35 deg covers it
    D, u = 0.8, 0.3                                                              # close and uncertain
    assert m.sector_width(0.0, D, u) == pytest.approx(2 * (math.asin((u + p.r_cyl_m) / D) + 5 * step))
    assert m.sector_width(0.0, 0.5, 0.3) == pytest.approx(2 * math.pi)          # up to a full sweep
    # local re-search after research_after_s without a fix
    assert m.sector_width(p.research_after_s + 0.1, 2.0, 0.0) == pytest.approx(p.research_width_rad)
    assert SonarManager(TacticalParams(sector_tracking="paper")).sector_width(99.0, 0.5, 1.0) == p.psi_sw_rad


def turning(r):
    return lambda t: (2.13, -2.13, wrap_pi(0.3 + r * t), r)


@pytest.mark.parametrize("r", [0.15, -0.15])
def test_the_sector_follows_the_cylinder_while_the_vehicle_turns(r):
    """Turning at 0.15 rad/s (the guidance's yaw-rate limit, 8.6 deg/s), the
    estimate up to 5 ticks old: with the newest ping's heading the sector
    centre stays within a head step of the cylinder and fixes keep coming;
    with the paper's (the last estimate's heading, up to 0.4 s old) it lags
    by up to 5 deg."""
    out = {}
    for mode in ("gyro", "paper"):
        nav = TacticalNavigator(TacticalParams(sector_tracking=mode))
        nav.on_directive(directive("sweep"))
        navs, evs, errs = run(nav, turning(r), 900)
        out[mode] = (sum(n["fix"] for n in navs), max(errs[20:]), [e["kind"] for e in evs])
    fixes, err, kinds = out["gyro"]
    assert err < math.radians(1.9)          # within about a head step of the true bearing
    assert fixes >= 12 and "target_lost" not in kinds
    assert out["paper"][1] > math.radians(4)


def test_widening_re_search_and_the_account_of_a_loss():
    """After a first fix the cylinder vanishes (an estimate 3 m off and no
    cylinder in the world): the sector widens with the time since the fix,
    becomes a local re-search of 180 deg after research_after_s, and the
    target is lost after reacquire_timeout_s with an account of it."""
    p = TacticalParams()
    nav = TacticalNavigator(p)
    nav.on_directive(directive("sweep"))
    still = lambda t: (2.13, -2.13, 0.3, 0.0)      # noqa: E731
    head = SonarHead(math.radians(0.9))
    navs, evs, _ = run(nav, still, 200, head=head)
    assert nav.counters["fixes"] >= 1
    assert nav.losses == []
    t_fix = nav._last_fix_t
    _, evs2, _ = run(nav, still, 400, t0=20.0, r_cyl=1e-6, head=head)
    rec = nav.losses
    assert [e["kind"] for e in evs2].count("target_lost") == 1 and len(rec) == 1
    rec = rec[0]
    # the loss clock runs from the tick that took the fix, after its central ping
    assert rec["t"] - rec["last_fix"]["t"] == pytest.approx(p.reacquire_timeout_s, abs=1.5)
    assert t_fix <= rec["last_fix"]["t"] <= 20.0     # a pass open at t = 20 s may still close on it
    assert math.hypot(rec["last_fix"]["X"] - 2.13, rec["last_fix"]["Y"] + 2.13) < 0.05
    widths = [s[3] for s in rec["sectors"]]
    assert max(widths) >= math.degrees(p.research_width_rad) - 0.1
    assert rec["uncertainty_m"] == pytest.approx(p.unc_fix_m + p.unc_rate_m_s * rec["since_fix_s"], abs=0.01)
    # the predicted bearing is the true one (the estimate is right, the cylinder gone)
    assert rec["predicted_bearing_deg"]["nav"] == pytest.approx(
        math.degrees(math.atan2(2.13 - 0.5 * math.sin(0.3), -2.13 - 0.5 * math.cos(0.3))), abs=1.0)
    assert rec["segments"] and all(len(s) == 5 for s in rec["segments"])
    json.dumps(rec, allow_nan=False)


def test_losses_are_written_to_the_run_folder(tmp_path):
    from tactical.service import LOSSES_FILE, TacticalService, parse_tank
    ts = TacticalService(run_dir=str(tmp_path))
    try:
        ts.nav.losses.append({"t": 1.0, "last_fix": None})
        ts._write_losses()
        ts.nav.losses.append({"t": 2.0, "last_fix": {"t": 0.5, "X": 1.0, "Y": 2.0}})
        ts._write_losses()
    finally:
        ts.close()
        ts.svc.close()
    lines = (tmp_path / LOSSES_FILE).read_text().splitlines()
    assert [json.loads(x)["t"] for x in lines] == [1.0, 2.0]
    assert parse_tank("-3.04,2.96,-3.0,3.0,0.5,0.3")["r_cyl_m"] == 0.3
    assert parse_tank("-3.04,2.96,-3.0,3.0,0.5") == {"wall_x_min_m": -3.04, "wall_x_max_m": 2.96,
                                                     "wall_y_min_m": -3.0, "wall_y_max_m": 3.0}
    with pytest.raises(SystemExit, match="--tank"):
        parse_tank("1,2,x")


def test_hold_follows_a_trajectory_and_step_mode_is_the_papers():
    still = lambda t: (-2.0, -2.0, 0.0, 0.0)      # noqa: E731
    res = {}
    for g in ("trajectory", "step"):
        nav = TacticalNavigator(TacticalParams(guidance=g))
        nav.on_directive(directive("sweep"))
        run(nav, still, 100)
        assert nav.counters["fixes"] >= 1
        nav.on_directive(directive("hold", 2.0, -2.2, 0.0))
        navs, _, _ = run(nav, still, 50, t0=10.0)
        res[g] = navs
    tr = [n for n in res["trajectory"] if n["mode"] == "hold"]
    # starts where the vehicle is (the estimate), moves towards the goal at a positive rate
    assert math.hypot(tr[0]["X_com"] + 2.0, tr[0]["Y_com"] + 2.0) < 0.01
    assert tr[-1]["X_com"] > tr[0]["X_com"] and tr[-1]["Xdot_com"] > 0.0 and tr[1]["Xddot_com"] > 0.0
    st = [n for n in res["step"] if n["mode"] == "hold"]
    assert all((n["X_com"], n["Y_com"], n["Xdot_com"], n["Xddot_com"]) == (2.0, -2.2, 0.0, 0.0) for n in st)


def test_paper_mode_names_tactical_fields_and_switches_the_additions_off():
    import os
    import tomllib
    root = os.environ.get("PHOENIX_ROOT", os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    with open(os.path.join(root, "config", "paper_mode.toml"), "rb") as fh:
        tac = tomllib.load(fh)["tactical"]
    p = TacticalParams(**tac)
    assert (p.cylinder_test, p.sector_tracking, p.guidance, p.fix_method, p.fix_in_tank) == (
        "fixed", "paper", "step", "centre", False)
    with pytest.raises(ValueError, match="guidance"):
        TacticalParams(guidance="spline")


def test_plans_are_written_and_the_report_takes_the_goal_not_the_moving_set_point(tmp_path):
    from tactical.service import PLANS_FILE, TacticalService
    from run.report import phases_from_events, read_goals
    ts = TacticalService(run_dir=str(tmp_path))
    try:
        ts.phase = "pose1"
        ts.nav.plans.append({"t": 16.0, "goal": [2.13, -2.13, 0.0], "start": [-2.0, -2.0, 0.0], "kind": "x",
                             "duration_s": 20.0, "path_m": 4.1, "clearance_margin_m": 0.2, "replan": False})
        ts._write_losses()
    finally:
        ts.close()
        ts.svc.close()
    rec = json.loads((tmp_path / PLANS_FILE).read_text())
    assert rec["phase"] == "pose1" and rec["goal"] == [2.13, -2.13, 0.0]
    goals = read_goals(str(tmp_path))
    assert goals == [(16.0, 2.13, -2.13, 0.0)]
    events = [{"event": "phase_enter", "phase": "pose1", "t": 15.0},
              {"event": "phase_exit", "phase": "pose1", "outcome": "reached", "t": 30.0}]
    # the phase ended with the trajectory's set-point still 2 cm short of the goal
    row = {"t": 30.0, "phase": "pose1", "mode": "hold", "X": 2.12, "Y": -2.13, "psi": 0.01,
           "X_com": 2.11, "Y_com": -2.13, "psi_com": 0.0}
    p = phases_from_events(events, [row], goals)[0]
    assert p["pose"] == [2.13, -2.13, 0.0]
    assert p["final_error_m"] == pytest.approx(0.01) and p["final_error_rad"] == pytest.approx(0.01)
    assert phases_from_events(events, [row])[0]["pose"] == [2.11, -2.13, 0.0]   # without plans: as before


def test_the_fix_gate_narrows_with_the_uncertainty():
    """An estimate 0.9 m off the truth, the vehicle still: a few seconds after
    a fix (u = 0.10 + 0.003 t, about 0.11 m) the gate is 0.3 + 3 u, about
    0.65 m, so the (true) fix is refused; with the fixed 1.5 m gate
    (fix_gate_sigmas = inf) it is taken."""
    import sys
    import os
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    from test_tactical_navigator import POSE1, Head, directive as nav_directive, drive
    for sig, want_rejected in ((3.0, True), (math.inf, False)):
        drive.head = Head(math.radians(1.8))
        p = TacticalParams(fix_gate_sigmas=sig)
        nav = TacticalNavigator(p)
        nav.on_directive(nav_directive("hold", X=2.13, Y=-2.13))
        drive(nav, POSE1, 150)
        assert nav.counters["fixes"] >= 1 and nav.counters["rejected_fixes"] == 0
        off = 0.9 / math.sqrt(2.0)
        drive(nav, POSE1, 60, t0=15.0, est_pose=(POSE1[0] - off, POSE1[1] + off, 0.0))
        assert (nav.counters["rejected_fixes"] >= 1) == want_rejected
        gate = p.fix_gate_min_m + p.fix_gate_sigmas * nav._unc_m
        assert (gate < 0.9) == want_rejected
