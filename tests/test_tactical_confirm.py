"""A track starts on two agreeing identifications (TacticalParams.confirm_*),
the guidance's rate limits follow the sonar's ping period, and the
uncertainty calibration reads run folders right.

The pings are single rays cast by the simulation's own sim.sonar.ray_range
(independent code) against the paper's tank from a vehicle held still, with
a second, false cylinder-like return (a "phantom" 0.25 m circle in front of
the east wall, like the wall piece a noisy sweep took for the cylinder) that
is there only until the navigator has identified it once."""

import math

import pytest

from sim.sonar import ray_range
from tactical import calibrate_uncertainty as cal
from tactical.navigator import TacticalNavigator, rate_scale
from tactical.params import TacticalParams
from tactical.sonar_manager import SonarManager
from test_tactical_navigator import Head, directive, estimate, sonar

WALLS = (-3.04, 2.96, -3.0, 3.0)
START = (-2.0, -2.0, 0.0)            # where five_pose's search is made
# 2.6 m from the head at 20 deg, before the true cylinder (53 deg) in the clockwise sweep, 2 m in
# front of the east wall
PHANTOM = (-1.5 + 2.6 * math.cos(math.radians(20.0)), -2.0 + 2.6 * math.sin(math.radians(20.0)))
FAR = (-100.0, 100.0, -100.0, 100.0)


def phantom_range(sx, sy, theta, r=0.25):
    """Range along theta to the phantom circle alone (ray_range in its frame; the far walls stand for none)."""
    d = ray_range(sx - PHANTOM[0], sy - PHANTOM[1], theta, (FAR[0] - PHANTOM[0], FAR[1] - PHANTOM[0],
                                                            FAR[2] - PHANTOM[1], FAR[3] - PHANTOM[1]), r)
    return d if d < 50.0 else math.inf


def search(p, n_ticks=900, phantom=True):
    """The sweep from START; the phantom is seen until the navigator has taken it for a cylinder once."""
    nav = TacticalNavigator(p)
    nav.on_directive(directive("sweep"))
    head = Head(p.head_step_rad)
    X, Y, psi = START
    sx, sy = X + p.x_s_m * math.cos(psi), Y + p.x_s_m * math.sin(psi)
    evs, navs = [], []
    seen = False
    for k in range(n_ticks):
        t = round(0.1 * k, 6)
        b = head.ping_bearing()
        pings = []
        if b is not None:
            rng = ray_range(sx, sy, psi + b, WALLS, p.r_cyl_m)
            if phantom and not seen:
                rng = min(rng, phantom_range(sx, sy, psi + b))
            pings = [(t, b, rng, psi)]
        m = nav.on_sonar(sonar(t, pings))
        navs.append(m)
        # the phantom took the place of the first identification: it is gone from the next pass on
        seen = seen or nav.counters["cylinders"] > 0
        cmd, ev = nav.on_estimate(estimate(t, 0.0, 0.0, psi))     # no fix yet: the estimate knows nothing
        head.cmd = cmd
        evs.extend(ev)
    return nav, navs, evs


def found(evs):
    return [e for e in evs if e["kind"] == "target_found"]


def test_the_papers_single_identification_takes_the_phantom():
    """The paper's rule (confirm_detections = 1): the false segment is the
    target, its fix 1.5 m from the truth. This is what the default must not do."""
    nav, navs, evs = search(TacticalParams(confirm_detections=1))
    f = found(evs)
    assert len(f) == 1
    assert math.hypot(f[0]["X_v"] - START[0], f[0]["Y_v"] - START[1]) > 1.0
    first = next(m for m in navs if m["fix"])
    assert math.hypot(first["fix_X"] - START[0], first["fix_Y"] - START[1]) > 1.0


def test_a_false_segment_seen_once_is_refused_and_the_cylinder_confirmed():
    p = TacticalParams()
    assert p.confirm_detections == 2
    nav, navs, evs = search(p)
    c = nav.counters
    assert c["candidates"] >= 2 and c["unconfirmed"] >= 1 and c["confirmed"] == 1
    f = found(evs)
    assert len(f) == 1
    assert math.hypot(f[0]["X_v"] - START[0], f[0]["Y_v"] - START[1]) < 0.06
    # nothing of the phantom reached the execution level: every fix sent is the truth
    sent = [m for m in navs if m["fix"]]
    assert sent and all(math.hypot(m["fix_X"] - START[0], m["fix_Y"] - START[1]) < 0.08 for m in sent)
    # the phantom held the sector for confirm_timeout_s before the sweep went on
    assert f[0]["t"] > p.confirm_timeout_s


def test_the_real_cylinder_alone_is_confirmed_by_the_next_look():
    """Without the phantom the second look comes in a short sector: the
    target is found one look after the first identification, not a whole
    revolution (20 s at 10 pings/s) later."""
    one = search(TacticalParams(confirm_detections=1), n_ticks=400, phantom=False)
    two = search(TacticalParams(), n_ticks=400, phantom=False)
    t1, t2 = found(one[2])[0]["t"], found(two[2])[0]["t"]
    assert t1 < t2 < t1 + 5.0
    assert two[0].counters["candidates"] == 1 and two[0].counters["unconfirmed"] == 0
    assert math.hypot(found(two[2])[0]["X_v"] - START[0], found(two[2])[0]["Y_v"] - START[1]) < 0.06


def test_a_disagreeing_identification_replaces_the_candidate():
    nav = TacticalNavigator(TacticalParams())
    nav.on_sonar(sonar(0.0))
    nav.on_estimate(estimate(0.0))
    assert nav._confirm((1.0, -2.0, -2.0, 0.0), 1.0) is None           # held
    assert nav._confirm((2.0, -2.0, 1.0, 0.0), 2.0) is None            # 3 m away: the new candidate
    assert nav.counters["unconfirmed"] == 1 and nav._cand["Y"] == 1.0
    fix = (3.0, -1.9, 1.1, 0.0)                                        # 0.14 m from it: confirmed
    assert nav._confirm(fix, 3.0) == fix and nav._cand is None and nav.counters["confirmed"] == 1


def test_the_confirming_sector_has_no_psi_sw_floor():
    p = TacticalParams()
    m = SonarManager(p)
    D, u = 2.5, 0.1
    narrow = 2 * (math.asin((u + p.r_cyl_m) / D) + p.sector_edge_pixels * p.head_step_rad)
    assert narrow < p.psi_sw_rad
    assert m.sector_width(0.0, D, u, confirming=True) == pytest.approx(narrow)
    assert m.sector_width(0.0, D, u) == pytest.approx(p.psi_sw_rad)


def test_confirm_timeout_must_be_shorter_than_the_reacquisition_timeout():
    from tactical.errors import TacticalParamError
    with pytest.raises(TacticalParamError, match="confirm_timeout_s"):
        TacticalParams(confirm_timeout_s=30.0)
    with pytest.raises(TacticalParamError, match="confirm_detections"):
        TacticalParams(confirm_detections=0)


def test_rate_limits_follow_the_ping_period():
    p = TacticalParams()
    assert rate_scale(p, None) == 1.0 and rate_scale(p, 0.1) == 1.0 and rate_scale(p, 0.104) == 1.0
    assert rate_scale(p, 0.2) == pytest.approx(0.5)
    for period, k in ((0.1, 1.0), (0.2, 0.5)):
        nav = TacticalNavigator(p)
        for i in range(30):
            t = round(i * period, 6)
            nav.on_sonar(sonar(t, [(t, 0.0, 2.0, 0.0)]))
        assert nav.ping_period_s() == pytest.approx(period)
        lim = nav._plan_limits()
        assert lim.yaw_rate_max_rad_s == pytest.approx(k * p.guide_yaw_rate_max_rad_s)
        assert lim.los_rate_max_rad_s == pytest.approx(k * p.guide_los_rate_max_rad_s)
        assert lim.surge_max_m_s == p.guide_surge_max_m_s


def _write(path, header, rows):
    with open(path, "w", encoding="utf-8") as fh:
        fh.write(",".join(header) + "\n")
        for r in rows:
            fh.write(",".join(str(x) for x in r) + "\n")


def test_calibration_samples_by_hand(tmp_path):
    """A run of 4 s at 0.1 s ticks: truth still at (1, 0); the estimate moves
    at 0.1 m/s along X from the fix applied at t = 1.0 (detected at 0.5), so
    its error at tick t is 0.1 (t - 1) and it has moved as much."""
    run = tmp_path / "run"
    run.mkdir()
    tel = []
    for k in range(41):
        t = round(0.1 * k, 6)
        Xh = 1.0 + (0.1 * (t - 1.0) if t >= 1.0 else 0.5)
        tel.append((t, 1.0, 0.0, Xh, 0.0, 0.1 if t >= 1.0 else 0.0, 0.0, 0.4))
    _write(run / "telemetry.csv", ("t", "X", "Y", "X_hat", "Y_hat", "u_hat", "v_hat", "depth"), tel)
    _write(run / "fixes.csv", ("t_detect", "t_applied"), [(0.5, 1.0)])
    s = cal.samples(str(run))
    assert len(s) == 31                                   # ticks 1.0 .. 4.0
    for i, (since, moved, err) in enumerate(s):
        t = 1.0 + 0.1 * i
        assert since == pytest.approx(t - 0.5)
        assert err == pytest.approx(0.1 * (t - 1.0), abs=1e-9)
        # the path from the previous tick is counted at that tick's speed (0 at t = 1.0)
        assert moved == pytest.approx(0.1 * (t - 1.0), abs=1e-9)
    assert cal.run_dirs([str(tmp_path)]) == [str(run)] == cal.run_dirs([str(run)])
    # u = 0.1 + 0.0 t + 1.0 d is above the error everywhere; u = 0.05 is exceeded where err > 0.05
    hi = TacticalParams(unc_fix_m=0.1, unc_rate_m_s=0.0, unc_per_m=1.0)
    lo = TacticalParams(unc_fix_m=0.05, unc_rate_m_s=0.0, unc_per_m=0.0)
    assert cal.exceedance(s, hi) == 0.0
    assert cal.exceedance(s, lo) == pytest.approx(sum(1 for x in s if x[2] > 0.05) / len(s))
    assert cal.quantile([3.0, 1.0, 2.0, 4.0], 0.5) == 2.0 and cal.quantile([3.0, 1.0, 2.0, 4.0], 0.99) == 4.0
