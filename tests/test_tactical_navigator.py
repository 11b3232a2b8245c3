"""TacticalNavigator: modes, head commands, events, invalid pings.

The synthetic sonar here casts single rays against the paper's tank with
sim.sonar.ray_range (independent code) from a vehicle held still."""

import math

import pytest

from common.angles import wrap_pi
from sim.sonar import ray_range
from tactical.errors import TacticalInputError
from tactical.navigator import TacticalNavigator
from tactical.params import TacticalParams
from tactical.relpos import scan_direction

WALLS = (-3.04, 2.96, -3.0, 3.0)
POSE1 = (2.13, -2.13, 0.0)


def directive(action, X=0.0, Y=0.0, psi=0.0, depth=0.4, wake_at=-1.0):
    return {"type": "directive", "seq": 3, "action": action, "X_com": X, "Y_com": Y,
            "psi_com": psi, "depth_com": depth, "wake_at": wake_at}


def estimate(t, X=0.0, Y=0.0, psi=0.0, depth=0.4, fault=""):
    return {"t": t, "X_hat": X, "Y_hat": Y, "u_hat": 0.0, "v_hat": 0.0, "psi": psi, "r": 0.0,
            "depth": depth, "fixes": 0, "fault": fault}


def sonar(t, pings=()):
    pings = list(pings)
    return {"tick": int(round(t * 10)), "t": t, "ping_t": [p[0] for p in pings],
            "ping_bearing": [p[1] for p in pings], "ping_range": [p[2] for p in pings],
            "ping_psi": [p[3] for p in pings]}


class Head:
    """A minimal stepped head, one ping per 0.1 s tick (sector edges pinged,
    reversal there)."""

    def __init__(self, step):
        self.b = 0.0
        self.d = 1
        self.cmd = {"mode": "off"}
        self.step = step

    def ping_bearing(self):
        c = self.cmd
        if c["mode"] == "off":
            return None
        b = self.b
        if c["mode"] == "continuous":
            self.b = wrap_pi(self.b + c["step"])
        elif c["width"] == 0.0:
            b = self.b = c["center"]
        else:
            lo, hi = c["center"] - c["width"] / 2, c["center"] + c["width"] / 2
            if not lo - 1e-9 <= wrap_pi(b - c["center"]) + c["center"] <= hi + 1e-9:
                b = lo
            b = wrap_pi(b)
            nb = b + self.d * c["step"]
            rel = wrap_pi(nb - c["center"])
            if rel >= c["width"] / 2:
                nb, self.d = c["center"] + c["width"] / 2, -1
            elif rel <= -c["width"] / 2:
                nb, self.d = c["center"] - c["width"] / 2, 1
            self.b = wrap_pi(nb)
        return wrap_pi(b)


def drive(nav, pose, n_ticks, t0=0.0, r_cyl=0.25, est_pose=None, depth=0.4, events=None):
    """Run n_ticks of the lockstep loop with the vehicle still at pose."""
    X, Y, psi = pose
    p = nav.p
    sx = X + p.x_s_m * math.cos(psi) - p.y_s_m * math.sin(psi)
    sy = Y + p.x_s_m * math.sin(psi) + p.y_s_m * math.cos(psi)
    head = drive.head
    navs, evs = [], [] if events is None else events
    for k in range(n_ticks):
        t = t0 + 0.1 * k
        b = head.ping_bearing()
        pings = [] if b is None else [(t, b, ray_range(sx, sy, psi + b, WALLS, r_cyl), psi)]
        m = nav.on_sonar(sonar(t, pings))
        navs.append(m)
        e = est_pose or pose
        cmd, ev = nav.on_estimate(estimate(t, e[0], e[1], e[2], depth))
        head.cmd = cmd
        evs.extend(ev)
    return navs, evs


@pytest.fixture
def nav():
    drive.head = Head(math.radians(1.8))
    return TacticalNavigator(TacticalParams())


def kinds(evs):
    return [e["kind"] for e in evs]


def test_before_any_directive_everything_is_off(nav):
    m = nav.on_sonar(sonar(0.0))
    assert m["mode"] == "off" and m["fix"] is False
    cmd, ev = nav.on_estimate(estimate(0.0))
    assert cmd["mode"] == "off" and cmd["end"] is False
    assert kinds(ev) == ["started"]
    assert set(ev[0]) == {"kind", "t", "X_v", "Y_v", "Xdot", "Ydot", "psi", "r", "depth", "detail"}
    _, ev = nav.on_estimate(estimate(0.1))
    assert ev == []


def test_dive_depth_reached_once_per_directive_and_sonar_off(nav):
    nav.on_directive(directive("dive", depth=0.4))
    assert nav.on_sonar(sonar(0.0))["mode"] == "depth"
    cmd, ev = nav.on_estimate(estimate(0.0, depth=0.2))
    assert cmd["mode"] == "off" and kinds(ev) == ["started"]
    nav.on_sonar(sonar(0.1))
    _, ev = nav.on_estimate(estimate(0.1, depth=0.37))
    assert kinds(ev) == ["depth_reached"] and ev[0]["depth"] == 0.37
    nav.on_sonar(sonar(0.2))
    assert nav.on_estimate(estimate(0.2, depth=0.4))[1] == []
    nav.on_directive(directive("idle"))            # idle does not re-arm
    nav.on_sonar(sonar(0.3))
    assert nav.on_estimate(estimate(0.3, depth=0.4))[1] == []
    nav.on_directive(directive("dive", depth=0.4))  # a new dive does
    nav.on_sonar(sonar(0.4))
    assert kinds(nav.on_estimate(estimate(0.4, depth=0.4))[1]) == ["depth_reached"]


def test_surface_safe_and_end_modes(nav):
    nav.on_directive(directive("surface", depth=0.4))
    m = nav.on_sonar(sonar(0.0))
    assert m["mode"] == "depth" and m["depth_com"] == 0.0
    _, ev = nav.on_estimate(estimate(0.0, depth=0.3))
    assert "surfaced" not in kinds(ev)
    nav.on_sonar(sonar(0.1))
    _, ev = nav.on_estimate(estimate(0.1, depth=0.02))
    assert kinds(ev) == ["surfaced"]
    for a in ("safe", "end"):
        nav.on_directive(directive(a))
        assert nav.on_sonar(sonar(0.2))["mode"] == "off"


def test_timer_once_and_idle_keeps_it(nav):
    nav.on_directive(directive("dive", wake_at=1.0))
    nav.on_directive(directive("idle", wake_at=-1.0))   # keeps the timer
    got = []
    for k in range(15):
        nav.on_sonar(sonar(0.1 * k))
        got += [(e["kind"], round(e["t"], 3)) for e in nav.on_estimate(estimate(0.1 * k, depth=0.0))[1]]
    assert ("timer", 1.0) in got and kinds([{"kind": g[0]} for g in got]).count("timer") == 1
    nav.on_directive(directive("dive", wake_at=-1.0))   # a new action cancels it
    nav.on_directive(directive("idle", wake_at=2.0))    # idle may set one
    nav.on_sonar(sonar(2.0))
    assert "timer" in kinds(nav.on_estimate(estimate(2.0, depth=0.0))[1])


def test_fault_once_per_new_fault(nav):
    nav.on_directive(directive("dive"))
    seq = ["", "watchdog", "watchdog", "", "depth sensor", "depth sensor"]
    faults = []
    for k, f in enumerate(seq):
        nav.on_sonar(sonar(0.1 * k))
        faults += [e["detail"] for e in nav.on_estimate(estimate(0.1 * k, fault=f))[1] if e["kind"] == "fault"]
    assert faults == ["watchdog", "depth sensor"]


def test_bad_directive_and_estimate_raise_named_errors(nav):
    with pytest.raises(TacticalInputError, match="action"):
        nav.on_directive(directive("fly"))
    d = directive("hold")
    d["X_com"] = float("nan")
    with pytest.raises(ValueError, match="X_com"):
        nav.on_directive(d)
    with pytest.raises(TacticalInputError, match="ping_range"):
        nav.on_sonar({"t": 0.0, "ping_t": [], "ping_bearing": [], "ping_range": None, "ping_psi": []})
    e = estimate(0.0)
    del e["Y_hat"]
    with pytest.raises(TacticalInputError, match="Y_hat"):
        nav.on_estimate(e)


def test_invalid_pings_are_counted_logged_and_skipped():
    lines = []
    nav = TacticalNavigator(TacticalParams(), log=lines.append)
    nav.on_directive(directive("sweep"))
    nav.on_sonar(sonar(0.0))
    nav.on_estimate(estimate(0.0))
    bad = [(0.1, 0.0, float("nan"), 0.0), (0.1, 0.0, float("inf"), 0.0), (0.1, 0.0, -1.0, 0.0),
           (0.1, 3.5, 2.0, 0.0), (0.1, -math.pi, 2.0, 0.0), (0.2, 0.0, 2.0, 0.0),
           (0.15, 0.0, 2.0, 0.0), (0.2, "x", 2.0, 0.0)]
    m = nav.on_sonar(sonar(0.2, bad))
    msg = sonar(0.3, [(0.3, 0.0, 2.0, 0.0)])
    msg["ping_psi"].append(0.0)   # one list longer than the others
    nav.on_sonar(msg)
    inv = nav.counters["invalid_pings"]
    assert inv == {"not_finite": 2, "negative_range": 1, "bearing_out_of_range": 2,
                   "time_backwards": 1, "not_a_number": 1, "length_mismatch": 1}
    assert nav.counters["pings"] == 2 and m["fix"] is False
    assert len(lines) == 6 and any("negative_range" in s for s in lines)


def test_sonar_silence_is_a_fault_once(nav):
    nav.on_directive(directive("sweep"))
    faults = []
    silence = nav.p.sonar_silence_s
    for k in range(int(silence / 0.1) + 30):
        t = 0.1 * k
        nav.on_sonar(sonar(t, [(t, 0.0, 0.0, 0.0)]))     # only drop-outs
        faults += [e for e in nav.on_estimate(estimate(t))[1] if e["kind"] == "fault"]
    assert len(faults) == 1 and "sonar" in faults[0]["detail"]
    assert silence < faults[0]["t"] <= silence + 0.1 + 1e-9


def test_sweep_finds_target_then_sector_about_eq21(nav):
    nav.on_directive(directive("sweep"))
    navs, evs = drive(nav, POSE1, 400)
    assert nav.manager.mode == "sector"
    found = [e for e in evs if e["kind"] == "target_found"]
    assert len(found) == 1
    assert math.hypot(found[0]["X_v"] - POSE1[0], found[0]["Y_v"] - POSE1[1]) < 0.06
    fixes = [m for m in navs if m["fix"]]
    assert len(fixes) >= 5                 # a sector pass takes ~4 s
    assert all(math.hypot(m["fix_X"] - POSE1[0], m["fix_Y"] - POSE1[1]) < 0.08 for m in fixes)
    assert all(m["mode"] == "depth" for m in navs)
    cmd = nav.manager.head_command()
    exp = scan_direction(*POSE1, nav.p.x_s_m, nav.p.y_s_m)
    assert abs(wrap_pi(cmd["center"] - exp)) <= nav.p.recentre_tol_rad
    assert cmd["width"] == pytest.approx(math.radians(70)) and cmd["step"] == pytest.approx(math.radians(1.8))
    # a second sweep directive while tracking: target_found at once
    nav.on_directive(directive("sweep"))
    _, ev = drive(nav, POSE1, 1, t0=40.0)
    assert "target_found" in kinds(ev)


def test_hold_fix_events_rates_and_mode(nav):
    nav.on_directive(directive("hold", X=2.13, Y=-2.13))
    navs, evs = drive(nav, POSE1, 300)
    first = next(i for i, m in enumerate(navs) if m["fix"])
    assert all(m["mode"] == "depth" for m in navs[:first + 1][:-1])
    assert all(m["mode"] == "hold" for m in navs[first:])
    fx = [e for e in evs if e["kind"] == "fix"]
    assert len(fx) == sum(m["fix"] for m in navs) >= 3
    for e, m in zip(fx, [m for m in navs if m["fix"]]):
        assert (e["t"], e["X_v"], e["Y_v"]) == (m["fix_t"], m["fix_X"], m["fix_Y"])
    a, b = fx[-2], fx[-1]
    assert b["Xdot"] == pytest.approx((b["X_v"] - a["X_v"]) / (b["t"] - a["t"]))
    assert abs(b["Xdot"]) < 0.05
    st = nav.state()
    assert st["fixes"] == len(fx) and st["last_fix_t"] == fx[-1]["t"] and st["sonar_mode"] == "sector"


def test_target_lost_then_reacquired(nav):
    p = nav.p
    nav.on_directive(directive("hold", X=2.13, Y=-2.13))
    drive(nav, POSE1, 200)
    assert nav.manager.mode == "sector"
    # the cylinder vanishes (radius ~0): no fix for reacquire_timeout_s
    _, evs = drive(nav, POSE1, int(p.reacquire_timeout_s * 10) + 30, t0=20.0, r_cyl=1e-6)
    lost = [e for e in evs if e["kind"] == "target_lost"]
    assert len(lost) == 1 and nav.manager.mode == "continuous"
    assert lost[0]["t"] > 20.0 + p.reacquire_timeout_s - 5.0
    _, evs = drive(nav, POSE1, 400, t0=60.0)
    assert kinds(evs).count("reacquired") == 1 and nav.manager.mode == "sector"


def test_fix_gate_rejects_far_fixes():
    drive.head = Head(math.radians(1.8))
    nav = TacticalNavigator(TacticalParams(fix_gate_m=0.3))
    nav.on_directive(directive("hold", X=2.13, Y=-2.13))
    drive(nav, POSE1, 150)
    n = nav.counters["fixes"]
    assert n >= 1
    # the estimate now says the vehicle is 1 m away from where the sonar puts it
    drive(nav, POSE1, 100, t0=15.0, est_pose=(POSE1[0] - 1.0, POSE1[1], 0.0))
    assert nav.counters["rejected_fixes"] >= 1


def test_default_fix_gate_rejects_a_jump_counts_it_and_reaccepts_agreeing_fixes():
    """A fix 2 m from the prediction (e.g. a wall segment taken for the
    cylinder) is not applied and is counted; once fix_gate_reaccept fixes in a
    row agree with each other, the estimate is the doubtful one and the fix is
    applied."""
    drive.head = Head(math.radians(1.8))
    p = TacticalParams()
    assert math.isfinite(p.fix_gate_m) and p.fix_gate_m < 2.0
    nav = TacticalNavigator(p)
    nav.on_directive(directive("hold", X=2.13, Y=-2.13))
    drive(nav, POSE1, 150)
    assert nav.counters["fixes"] >= 1 and nav.counters["rejected_fixes"] == 0
    # 2 m off along the line of sight, so the sector (eq 21) still covers the cylinder
    off = 2.0 / math.sqrt(2.0)
    navs, _ = drive(nav, POSE1, 600, t0=15.0, est_pose=(POSE1[0] - off, POSE1[1] + off, 0.0))
    rejected = nav.counters["rejected_fixes"]
    assert rejected >= p.fix_gate_reaccept - 1
    assert nav.counters["reaccepted_fixes"] >= 1
    sent = [m for m in navs if m["fix"]]
    # only the re-accepted ones reach the execution level, each near the truth
    assert len(sent) == nav.counters["reaccepted_fixes"]
    assert all(math.hypot(m["fix_X"] - POSE1[0], m["fix_Y"] - POSE1[1]) < 0.1 for m in sent)


def test_fix_gate_does_not_apply_after_a_long_gap():
    drive.head = Head(math.radians(1.8))
    p = TacticalParams()
    nav = TacticalNavigator(p)
    nav.on_directive(directive("hold", X=2.13, Y=-2.13))
    drive(nav, POSE1, 150)
    before = nav.counters["fixes"]
    # the next fixes come after the gate's window: trusted even 2 m from the estimate (the
    # target was lost meanwhile: a revolution of the continuous sweep, 20 s, then the confirming look)
    navs, _ = drive(nav, POSE1, 300, t0=15.0 + p.fix_gate_window_s + 5.0,
                    est_pose=(POSE1[0] - 2.0, POSE1[1], 0.0))
    # (the later ones are gated again: this test's estimate never follows the fixes)
    assert nav.counters["fixes"] > before
    sent = [m for m in navs if m["fix"]]
    assert sent and all(math.hypot(m["fix_X"] - POSE1[0], m["fix_Y"] - POSE1[1]) < 0.08 for m in sent)
