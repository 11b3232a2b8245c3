"""Guidance between poses (tactical/guidance.py) against closed forms and
the trajectory's own limits, sampled and differentiated numerically."""

import math
import random

import pytest

from common.angles import wrap_pi
from tactical.guidance import (GuidanceLimits, RestToRest, clearances, facing, plan, plan_path,
                               segment_distance_to_origin)

LIM = GuidanceLimits()
WALLS = LIM.walls


@pytest.mark.parametrize("L,v,a", [(4.0, 0.3, 0.03), (0.5, 0.3, 0.03), (0.0, 0.3, 0.03), (2.0, 0.1, 0.05)])
def test_rest_to_rest_closed_form(L, v, a):
    pr = RestToRest(L, v, a)
    if L >= v * v / a:          # trapezoid: L / v + v / a
        assert pr.duration == pytest.approx(L / v + v / a)
    else:                       # triangle: 2 sqrt(L / a)
        assert pr.duration == pytest.approx(2 * math.sqrt(L / a))
    assert pr.at(pr.duration + 1.0) == (pytest.approx(L), 0.0, 0.0)
    prev = pr.at(0.0)
    dt = 1e-3
    for k in range(1, int(pr.duration / dt) + 2):
        s, sd, sdd = pr.at(k * dt)
        assert sd <= v + 1e-9 and abs(sdd) <= a + 1e-9
        assert s - prev[0] == pytest.approx(0.5 * (sd + prev[1]) * dt, abs=1e-6)   # s is the integral of sd
        prev = (s, sd, sdd)


def test_straight_path_when_clear_and_around_when_not():
    R = 1.15
    p = plan_path((-2.0, -2.0), (2.0, -2.0), R)
    assert len(p.pieces) == 1 and p.length == pytest.approx(4.0)
    # opposite sides: closed form 2 sqrt(d^2 - R^2) + R (pi - 2 acos(R / d))
    d = 2.0
    p = plan_path((-d, 0.0), (d, 0.0), R)
    assert p.length == pytest.approx(2 * math.sqrt(d * d - R * R) + R * (math.pi - 2 * math.acos(R / d)))
    n = 400
    dmin = min(math.hypot(*p.at(p.length * i / n)[:2]) for i in range(n + 1))
    assert dmin == pytest.approx(R, abs=1e-9)
    assert p.at(0.0)[:2] == pytest.approx((-d, 0.0)) and p.at(p.length)[:2] == pytest.approx((d, 0.0))
    # the tangent is continuous at the joints (C1 path)
    for i in range(n):
        t0 = p.at(p.length * i / n)[2:4]
        t1 = p.at(p.length * (i + 1) / n)[2:4]
        assert t0[0] * t1[0] + t0[1] * t1[1] > 0.99
    assert segment_distance_to_origin((-1.0, 1.0), (1.0, 1.0)) == pytest.approx(1.0)


def test_facing_derivatives_by_finite_differences():
    # a point on x(t) = 2 - 0.1 t, y(t) = 1 + 0.05 t^2
    def xy(t):
        return 2 - 0.1 * t, 1 + 0.05 * t * t, -0.1, 0.1 * t, 0.0, 0.1
    t, h = 1.3, 1e-4
    psi, pd, pdd = facing(*xy(t))
    assert psi == pytest.approx(math.atan2(-xy(t)[1], -xy(t)[0]))
    pm, pp = facing(*xy(t - h)), facing(*xy(t + h))
    assert pd == pytest.approx(wrap_pi(pp[0] - pm[0]) / (2 * h), rel=1e-5)
    assert pdd == pytest.approx((pp[1] - pm[1]) / (2 * h), rel=1e-4)


def envelope_pose(rng):
    x0, x1, y0, y1 = WALLS
    while True:
        X, Y = rng.uniform(x0 + 0.35, x1 - 0.35), rng.uniform(y0 + 0.35, y1 - 0.35)
        psi = rng.uniform(-math.pi, math.pi)
        hx, hy = X + 0.5 * math.cos(psi), Y + 0.5 * math.sin(psi)
        if math.hypot(X, Y) >= 1.2 and x0 + 0.05 < hx < x1 - 0.05 and y0 + 0.05 < hy < y1 - 0.05:
            return X, Y, psi


def check_trajectory(tr, lim, start, goal):
    """Sample a plan: ends, continuity of the derivatives, limits, clearances."""
    dt = 0.01
    need = [min(w, a, b) - 1e-6 for w, a, b in zip(
        (lim.wall_com_m, lim.wall_head_m, lim.cyl_com_m, lim.cyl_head_m),
        clearances(lim, *start), clearances(lim, *goal))]
    goal = tuple(goal)
    q0 = tr.sample(tr.t0)
    assert q0[:2] == pytest.approx(start[:2]) and wrap_pi(q0[2] - start[2]) == pytest.approx(0.0, abs=1e-9)
    qe = tr.sample(tr.t0 + tr.duration + 1.0)
    assert qe[:2] == pytest.approx(goal[:2]) and wrap_pi(qe[2] - goal[2]) == pytest.approx(0.0, abs=1e-9)
    assert qe[3:] == pytest.approx((0.0,) * 6, abs=1e-12)
    n = int(tr.duration / dt) + 1
    prev = q0
    worst_los = 0.0
    for k in range(1, n + 1):
        t = tr.t0 + k * dt
        q = tr.raw_sample(t)
        X, Y, psi, Xd, Yd, pd, Xdd, Ydd, pdd = q
        # the commanded sample is the raw one, or the goal within the snap distance of it
        qs = tr.sample(t)
        if qs != q:
            assert qs[:3] == goal and qs[3:] == (0.0,) * 6
            assert math.hypot(X - goal[0], Y - goal[1]) <= lim.snap_m + 1e-12
            assert abs(wrap_pi(psi - goal[2])) <= lim.snap_rad + 1e-12
        # positions are integrals of the rates, rates of the accelerations
        assert X - prev[0] == pytest.approx(0.5 * (Xd + prev[3]) * dt, abs=2e-5)
        assert Y - prev[1] == pytest.approx(0.5 * (Yd + prev[4]) * dt, abs=2e-5)
        assert wrap_pi(psi - prev[2]) == pytest.approx(0.5 * (pd + prev[5]) * dt, abs=2e-5)
        # body speed inside the ellipse, yaw rate and acceleration limits
        c, s = math.cos(psi), math.sin(psi)
        ub, vb = c * Xd + s * Yd, -s * Xd + c * Yd
        assert (ub / lim.surge_max_m_s) ** 2 + (vb / lim.sway_max_m_s) ** 2 <= 1 + 1e-3   # sampled every 2 cm
        assert abs(pd) <= lim.yaw_rate_max_rad_s + 1e-9
        # clearances of the centre of mass and the head
        cl = clearances(lim, X, Y, psi)
        assert all(c_ >= nd - 1e-6 for c_, nd in zip(cl, need)), (t, cl, need)
        # bearing rate of the cylinder from the head caused by the translation
        hx, hy = X + 0.5 * c, Y + 0.5 * s
        D2 = hx * hx + hy * hy
        los = abs(hx * Yd - hy * Xd) / D2
        worst_los = max(worst_los, los)
        prev = q
    assert worst_los <= lim.los_rate_max_rad_s * (1 + 1e-3)       # sampled every 2 cm


@pytest.mark.parametrize("seed", range(12))
def test_random_envelope_moves_keep_every_limit(seed):
    rng = random.Random(1000 + seed)
    start, goal = envelope_pose(rng), envelope_pose(rng)
    tr = plan(5.0, start, goal, LIM)
    assert tr.min_clearance_m >= -1e-6
    check_trajectory(tr, LIM, start, goal)


def test_opposite_sides_go_around_and_a_pure_turn_turns():
    start, goal = (-2.0, 0.1, 0.0), (2.0, -0.1, math.pi)
    tr = plan(0.0, start, goal, LIM)
    assert len(tr.path.pieces) == 3
    dmin = min(math.hypot(*tr.sample(0.1 * k)[:2]) for k in range(int(tr.duration * 10) + 1))
    assert dmin >= LIM.r_keep_m - 1e-6
    check_trajectory(tr, LIM, start, goal)
    tr = plan(0.0, (2.0, 0.0, 0.0), (2.0, 0.0, math.radians(30)), LIM)
    assert tr.kind == "turn" and tr.path.length == 0.0
    # triangle in the heading: 2 sqrt(angle / yaw_accel) when the rate limit is not reached
    ang = math.radians(30)
    assert ang < LIM.yaw_rate_max_rad_s ** 2 / LIM.yaw_accel_max_rad_s2
    assert tr.duration == pytest.approx(2 * math.sqrt(ang / LIM.yaw_accel_max_rad_s2))


def test_a_turn_near_a_wall_goes_the_way_that_keeps_the_head_off_it():
    # centre of mass 0.4 m from the X = 2.96 wall, heading -100 deg; goal +100 deg.
    # The short way (through 0) swings the head to 2.56 + 0.5 = 3.06 m: past the wall.
    start, goal = (2.56, 0.0, math.radians(-100)), (2.56, 0.0, math.radians(100))
    tr = plan(0.0, start, goal, LIM)
    check_trajectory(tr, LIM, start, goal)
    psis = [tr.sample(0.1 * k)[2] for k in range(int(tr.duration * 10) + 1)]
    assert max(math.cos(p) for p in psis) < 0.0       # never faced the wall


ULIM = GuidanceLimits(unc_fix_m=0.10, unc_rate_m_s=0.003, unc_per_m=0.02, unc_sigmas=1.0)


def test_the_clearance_margin_closed_form():
    assert ULIM.margin_m(0.10, 0.0, 0.0) == 0.0                     # just after a fix: the fixed clearances
    assert ULIM.margin_m(0.05, 0.0, 0.0) == 0.0                     # never negative
    assert ULIM.margin_m(0.10, 10.0, 2.0) == pytest.approx(0.003 * 10 + 0.02 * 2)
    assert ULIM.margin_m(0.30, 10.0, 2.0) == pytest.approx(0.20 + 0.07)
    assert GuidanceLimits(unc_sigmas=2.0, unc_fix_m=0.1).margin_m(0.3, 0.0, 0.0) == pytest.approx(0.4)
    assert LIM.margin_m(5.0, 100.0, 100.0) == 0.0                   # unc_sigmas = 0: fixed


@pytest.mark.parametrize("seed", range(8))
def test_clearances_grow_with_the_uncertainty_along_the_plan(seed):
    """An estimate 0.3 m uncertain at the start: every sample keeps each
    clearance plus the margin at its own time and path length (integrated
    here every 0.02 s), or what the start or goal itself has."""
    rng = random.Random(2000 + seed)
    start, goal = envelope_pose(rng), envelope_pose(rng)
    u0 = 0.3
    tr = plan(0.0, start, goal, ULIM, unc_m=u0)
    if tr.min_clearance_m < -1e-6:
        pytest.skip("no candidate keeps the grown clearances (the fallback is checked elsewhere)")
    want = (ULIM.wall_com_m, ULIM.wall_head_m, ULIM.cyl_com_m, ULIM.cyl_head_m)
    floor = [min(a, b) - 1e-6 for a, b in zip(clearances(ULIM, *start), clearances(ULIM, *goal))]
    dt = 0.02
    s, prev = 0.0, tr.sample(0.0)
    for k in range(int(tr.duration / dt) + 2):
        t = min(tr.duration, k * dt)
        q = tr.sample(t)
        s += math.hypot(q[0] - prev[0], q[1] - prev[1])
        prev = q
        m = 0.3 - 0.1 + 0.003 * t + 0.02 * s
        cl = clearances(ULIM, *q[:3])
        # the plan is checked every 0.2 s: allow what 0.2 s at the speed limit moves the head
        assert all(c >= min(w + m, f) - 0.07 for c, w, f in zip(cl, want, floor)), (t, cl, m)


def test_the_arc_around_the_cylinder_grows_with_the_uncertainty():
    start, goal = (-2.0, 0.1, 0.0), (2.0, -0.1, 0.0)
    fixed = plan(0.0, start, goal, ULIM, unc_m=0.1)
    grown = plan(0.0, start, goal, ULIM, unc_m=0.3)
    L = math.hypot(4.0, 0.2)

    def radius(u0):     # the margin at the whole straight distance, covered at the sway speed
        return ULIM.r_keep_m + (u0 - 0.1 + 0.003 * L / ULIM.sway_max_m_s + 0.02 * L)
    R = radius(0.3)
    assert plan(0.0, start, goal, LIM).path.length < fixed.path.length    # unc_sigmas = 0: r_keep itself
    for tr, r in ((fixed, radius(0.1)), (grown, R)):
        dmin = min(math.hypot(*tr.sample(0.1 * k)[:2]) for k in range(int(tr.duration * 10) + 1))
        assert dmin == pytest.approx(r, abs=2e-3)
    assert grown.path.length == pytest.approx(plan_path(start[:2], goal[:2], R).length)
    assert grown.path.length > fixed.path.length
