"""The planner tick's compiled loops with their shortcuts give the Python
references' bits (docs/PERFORMANCE.md 18.plan).

- common/_pymath.h ``phx_hypot_low`` and tactical/_fit.c ``hypot_high``:
  the bounds of math.hypot that tactical/_fit.c's ``cruise_speed`` and
  ``worst_points`` (and tactical/_tact.c's sample core, when _fit.c calls
  it) test before they compute a hypot; checked against math.hypot itself;
- ``cruise_speed`` (`guidance._cruise_speed_python`) on random paths with
  limits over several orders of magnitude, so that each of its four terms
  is the one that binds in some cases, and with zero and negative limits;
- ``worst_points`` (`guidance._worst_points_python`) on random plans whose
  required clearances are set to a clearance the trajectory has at one of
  its samples (a margin of zero there: the ties the pruning must keep), and
  with snap distances around the samples' distances from the goal;
- `guidance.plan`, which builds a Trajectory only for the candidates it
  samples, against the reference that builds all of them
  (tests/test_slow_ticks_compiled.py's `_plan_reference`), turns on the
  spot among them.
"""

from __future__ import annotations

import dataclasses
import math
import random
import struct

import pytest

from tactical import compiled, guidance

_fit = pytest.importorskip("tactical._fit", reason="tactical/_fit.c not built")
pytestmark = pytest.mark.skipif(not compiled.FIT_COMPILED, reason="tactical/_fit.c switched off or not this CPython")


def bits(v):
    return struct.pack("<d", v)


def outcome(fn, *args):
    try:
        return ("ok", bits(fn(*args)))
    except Exception as exc:  # noqa: BLE001 - compared with the other side's
        return ("raised", type(exc).__name__)


def _logu(rng, lo, hi):
    return math.exp(rng.uniform(math.log(lo), math.log(hi)))


def _wide_limits(rng):
    """Limits over orders of magnitude: each cruise-speed term binds somewhere."""
    return guidance.GuidanceLimits(
        surge_max_m_s=_logu(rng, 0.01, 5.0), sway_max_m_s=_logu(rng, 0.01, 5.0),
        accel_max_m_s2=_logu(rng, 1e-4, 10.0), yaw_rate_max_rad_s=_logu(rng, 1e-3, 10.0),
        los_rate_max_rad_s=_logu(rng, 1e-3, 10.0), x_s_m=rng.uniform(0.0, 0.8), y_s_m=rng.uniform(-0.3, 0.3),
        cyl_com_m=rng.uniform(0.1, 0.8), cyl_head_m=rng.uniform(0.05, 0.6),
        snap_m=_logu(rng, 1e-3, 0.5), snap_rad=_logu(rng, 1e-3, 0.5),
        unc_fix_m=rng.choice((0.0, 0.1)), unc_rate_m_s=rng.choice((0.0, 0.003)), unc_per_m=rng.choice((0.0, 0.02)),
        unc_sigmas=rng.choice((0.0, 1.0)))


def _pose(rng, r_min=0.3):
    while True:
        X, Y = rng.uniform(-2.7, 2.6), rng.uniform(-2.7, 2.7)
        if math.hypot(X, Y) > r_min:
            return (X, Y, rng.uniform(-math.pi, math.pi))


def _cruise_args(lim, path, h, face):
    return (guidance._path_packed(path), path.length, h, face,
            (lim.surge_max_m_s, lim.sway_max_m_s, lim.los_rate_max_rad_s, lim.yaw_rate_max_rad_s,
             lim.accel_max_m_s2, lim.x_s_m, lim.y_s_m))


def test_the_hypot_bounds_hold():
    """low <= math.hypot(x, y) <= high on random pairs of every scale (the
    bounds the loops skip a hypot with)."""
    rng = random.Random(181)
    n = 0
    for _ in range(120_000):
        kind = rng.random()
        if kind < 0.3:
            x, y = rng.uniform(-10, 10), rng.uniform(-10, 10)
        elif kind < 0.6:
            e = rng.randint(-1000, 1000)
            x = math.ldexp(rng.uniform(0.5, 1.0), e) * rng.choice((1, -1))
            y = x * rng.choice((1.0, 1.0 + 2 ** -52, 0.5, 1e-8, 1e-17, 0.0, rng.random()))
        elif kind < 0.8:
            x = rng.uniform(-1, 1)
            y = x * (1 + rng.uniform(-1e-12, 1e-12))
        else:
            x = struct.unpack("<d", struct.pack("<Q", rng.getrandbits(64)))[0]
            y = struct.unpack("<d", struct.pack("<Q", rng.getrandbits(64)))[0]
            if not (math.isfinite(x) and math.isfinite(y)):
                continue
        h = math.hypot(x, y)
        lo, hi = _fit.hypot_bounds(x, y)
        assert lo <= h, (x, y)
        if math.isfinite(hi) and max(abs(x), abs(y)) > 2.0 ** -1000:
            assert h <= hi, (x, y)
        n += 1
    assert n > 100_000
    assert _fit.hypot_bounds(0.0, 0.0)[0] == 0.0
    assert _fit.hypot_bounds(5e-324, 0.0)[0] == 0.0            # no bound among subnormals


def test_the_cruise_speed_with_its_shortcuts_is_the_pythons_on_wide_limits():
    rng = random.Random(1807)
    n = n_arcs = 0
    for _ in range(700):
        lim = _wide_limits(rng)
        a, b = _pose(rng, 0.6), _pose(rng, 0.6)
        path = guidance.plan_path(a[:2], b[:2], min(lim.r_keep_m, math.hypot(*a[:2]) - 1e-6,
                                                      math.hypot(*b[:2]) - 1e-6))
        if not path.pieces:
            continue
        n_arcs += any(p[0] == "arc" for p in path.pieces)
        for h, face in ((a[2], False), (b[2], False), (rng.uniform(-4, 4), False), (0.0, True)):
            got = _fit.cruise_speed(*_cruise_args(lim, path, h, face))
            assert got is not NotImplemented
            assert bits(got) == bits(guidance._cruise_speed_python(lim, path, h, face))
            n += 1
    assert n > 2500 and n_arcs > 50


def test_the_cruise_speed_with_zero_and_negative_limits():
    """A zero or negative rate or acceleration (no shortcut applies to a
    negative one): the compiled answer, its decline and the wrapper's
    exception are the Python's."""
    rng = random.Random(1808)
    for _ in range(300):
        lim = _wide_limits(rng)
        field = rng.choice(("los_rate_max_rad_s", "yaw_rate_max_rad_s", "accel_max_m_s2"))
        lim = dataclasses.replace(lim, **{field: rng.choice((0.0, -0.0, -0.1, -5.0))})
        a, b = _pose(rng, 0.6), _pose(rng, 0.6)
        path = guidance.plan_path(a[:2], b[:2], min(lim.r_keep_m, math.hypot(*a[:2]) - 1e-6,
                                                      math.hypot(*b[:2]) - 1e-6))
        if not path.pieces:
            continue
        for h, face in ((a[2], False), (0.0, True)):
            want = outcome(guidance._cruise_speed_python, lim, path, h, face)
            assert outcome(guidance._cruise_speed, lim, path, h, face) == want
            got = _fit.cruise_speed(*_cruise_args(lim, path, h, face))
            if got is NotImplemented:
                assert want[0] == "raised"
            else:
                assert ("ok", bits(got)) == want


def _worst_args(lim, tr, need, dt, unc, floor):
    x0, x1, y0, y1 = lim.walls
    return (compiled.sample, tr._packed, tr.sample_python, tr.t0, tr.duration, dt, unc, need, floor,
            (x0, x1, y0, y1, lim.x_s_m, lim.y_s_m, lim.r_cyl_m, lim.unc_sigmas, lim.unc_fix_m, lim.unc_rate_m_s,
             lim.unc_per_m))


@pytest.mark.skipif(not getattr(_fit, "SAMPLE_CORE", 0), reason="tactical/_tact.c's sample core not there")
def test_worst_points_keep_the_ties_at_a_sample():
    """The required clearances set to those of one sample of the trajectory
    (a margin of exactly zero there, or one ulp either side), so that the
    least margin is decided at the very values the bounds must not skip."""
    rng = random.Random(1809)
    n = 0
    for _ in range(150):
        lim = _wide_limits(rng)
        start, goal = _pose(rng, 1.0), _pose(rng, 1.0)
        if rng.random() < 0.15:
            goal = (start[0], start[1], goal[2])                       # a turn on the spot
        unc = rng.choice((0.0, 0.05))
        tr = guidance.plan(rng.uniform(0, 100), start, goal, lim, unc)
        dt = rng.choice((0.2, 0.05, 0.7))
        k = rng.randint(0, int(tr.duration / dt) + 1)
        X, Y, psi = tr.sample(tr.t0 + min(tr.duration, k * dt))[:3]
        cl = guidance.clearances(lim, X, Y, psi)
        for nudge in (0.0, 1.0, -1.0):
            need = tuple(math.nextafter(c, math.inf * nudge) if nudge else c for c in cl)
            for floor in (None, tuple(c + rng.uniform(-0.01, 0.01) for c in cl)):
                got = _fit.worst_points(*_worst_args(lim, tr, need, dt, unc, floor))
                assert got is not NotImplemented
                assert bits(got) == bits(guidance._worst_points_python(lim, tr, need, dt, unc, floor))
                n += 1
    assert n == 900


@pytest.mark.skipif(not getattr(_fit, "SAMPLE_CORE", 0), reason="tactical/_tact.c's sample core not there")
def test_the_bounded_sample_snaps_as_the_python_does():
    """Snap distances set to a sample's own distance from the goal (and one
    ulp either side): the sample core's shortcut past the snap test must
    snap exactly where `Trajectory.sample_python` does."""
    rng = random.Random(1810)
    n = 0
    for _ in range(120):
        lim = _wide_limits(rng)
        start, goal = _pose(rng, 1.0), _pose(rng, 1.0)
        tr = guidance.plan(rng.uniform(0, 100), start, goal, lim, 0.0)
        dt = 0.2
        k = rng.randint(int(0.8 * tr.duration / dt), int(tr.duration / dt) + 1)
        q = tr.raw_sample(tr.t0 + min(tr.duration, k * dt))
        d = math.hypot(q[0] - goal[0], q[1] - goal[1])
        for snap_m in (d, math.nextafter(d, 0.0), math.nextafter(d, 1.0)):
            lim2 = dataclasses.replace(lim, snap_m=snap_m, snap_rad=math.pi)
            tr2 = guidance.plan(tr.t0, start, goal, lim2, 0.0)
            cl = guidance.clearances(lim2, *goal)
            # the goal's own clearances required: a snapped sample is the goal, margin 0
            need = tuple(cl)
            got = _fit.worst_points(*_worst_args(lim2, tr2, need, dt, 0.0, None))
            assert got is not NotImplemented
            assert bits(got) == bits(guidance._worst_points_python(lim2, tr2, need, dt, 0.0, None))
            n += 1
    assert n == 360


def test_plan_builds_only_the_sampled_candidates_and_chooses_as_the_reference():
    """`plan` against the reference that builds every candidate (lines,
    arcs, turns on the spot, uncertainty growth)."""
    from tests.test_slow_ticks_compiled import _plan_reference
    rng = random.Random(1811)
    for i in range(160):
        lim = _wide_limits(rng)
        start, goal = _pose(rng, 1.0), _pose(rng, 1.0)
        if i % 5 == 0:
            goal = (start[0], start[1], goal[2])                       # a turn on the spot
        unc = rng.choice((0.0, 0.1))
        t0 = rng.uniform(0, 50)
        tr = guidance.plan(t0, start, goal, lim, unc)
        ref = _plan_reference(t0, start, goal, lim, unc)
        assert (tr.kind, bits(tr.duration), bits(tr.min_clearance_m), bits(tr.turn1[1]), bits(tr.turn2[1])) == \
            (ref.kind, bits(ref.duration), bits(ref.min_clearance_m), bits(ref.turn1[1]), bits(ref.turn2[1]))
        assert tr._packed == ref._packed


# ----------------------------------------------------------------------
# near-ties: a skipped term must never be the one that decides

_EPS = (0.0, 2.0 ** -52, -2.0 ** -52, 1e-13, -1e-13, 1e-9, -1e-9, 1e-6, -1e-6)


def _terms(lim, path, psi_travel, face, s):
    """The four cruise-speed terms at arc length s (None: the term does not
    apply), as `guidance._cruise_speed_python` computes them."""
    x, y, tx, ty, kx, ky = path.at(s)
    psi = math.atan2(-y, -x) if face else psi_travel
    c, si = math.cos(psi), math.sin(psi)
    ub, vb = c * tx + si * ty, -si * tx + c * ty
    out = {"ellipse": 1.0 / math.hypot(ub / lim.surge_max_m_s, vb / lim.sway_max_m_s)}
    hx, hy = x + c * lim.x_s_m - si * lim.y_s_m, y + si * lim.x_s_m + c * lim.y_s_m
    D = math.hypot(hx, hy)
    cross = abs(hx * ty - hy * tx) / D
    out["los"] = lim.los_rate_max_rad_s * D / cross if cross > 1e-9 else None
    rc = math.hypot(x, y)
    cc = abs(x * ty - y * tx) / rc
    out["yaw"] = lim.yaw_rate_max_rad_s * rc / cc if face and cc > 1e-9 else None
    k = math.hypot(kx, ky)
    out["arc"] = math.sqrt(lim.accel_max_m_s2 / k) if k > 1e-9 else None
    return out


def _short_path(rng, on_axis=False):
    """A path of two samples (shorter than the 2 cm step): a line or an arc;
    ``on_axis``: starting on the X axis (y = 0, an arc at theta0 = 0), where
    the hypots' lower bounds are within 2**-40 of them (the bounds are
    loosest off the axes: a near-tie there is never skipped, loose bound or
    not)."""
    L = rng.uniform(0.001, 0.019)
    if on_axis:
        if rng.random() < 0.5:
            X, th = rng.uniform(0.8, 2.5), rng.choice((math.pi / 2, -math.pi / 2, rng.uniform(-3.0, 3.0)))
            return guidance.Path([("line", (X, 0.0), (X + L * math.cos(th), L * math.sin(th)), L)])
        R = rng.uniform(0.6, 2.5)
        return guidance.Path([("arc", R, 0.0, rng.choice((1.0, -1.0)) * L / R, L)])
    if rng.random() < 0.5:
        X, Y, th = *_pose(rng, 0.8)[:2], rng.uniform(-math.pi, math.pi)
        return guidance.Path([("line", (X, Y), (X + L * math.cos(th), Y + L * math.sin(th)), L)])
    R, th0 = rng.uniform(0.6, 2.5), rng.uniform(-math.pi, math.pi)
    return guidance.Path([("arc", R, th0, rng.choice((1.0, -1.0)) * L / R, L)])


def test_the_cruise_speed_keeps_a_term_that_binds_by_a_hair():
    """Each of the line-of-sight, turn-rate and arc terms scaled (by its own
    limit) to the least term before it, times 1 + eps with eps from 0 to 1
    ulp to 1e-6 either way: where it is the least by a hair, the compiled
    loop must take it, as the Python does."""
    rng = random.Random(1812)
    n = 0
    for _ in range(500):
        lim = _wide_limits(rng)
        on_axis = rng.random() < 0.5
        if on_axis:
            lim = dataclasses.replace(lim, y_s_m=0.0)
        path = _short_path(rng, on_axis)
        face = rng.random() < 0.4
        h = 0.0 if on_axis else rng.uniform(-math.pi, math.pi)
        terms = _terms(lim, path, h, face, 0.0)
        field, key = rng.choice((("los_rate_max_rad_s", "los"), ("yaw_rate_max_rad_s", "yaw"),
                                 ("accel_max_m_s2", "arc")))
        before = [terms["ellipse"]] + [terms[k] for k in ("los", "yaw") if k != key and terms[k] is not None
                                       and ("los", "yaw", "arc").index(k) < ("los", "yaw", "arc").index(key)]
        if terms[key] is None:
            continue
        target = min(before)
        for eps in _EPS:
            scale = target / terms[key] * (1.0 + eps)
            if key == "arc":
                scale *= scale                                          # sqrt(accel / k)
            lim2 = dataclasses.replace(lim, **{field: getattr(lim, field) * scale})
            got = _fit.cruise_speed(*_cruise_args(lim2, path, h, face))
            assert got is not NotImplemented
            assert bits(got) == bits(guidance._cruise_speed_python(lim2, path, h, face)), (key, eps)
            n += 1
    assert n > 2500


@pytest.mark.skipif(not getattr(_fit, "SAMPLE_CORE", 0), reason="tactical/_tact.c's sample core not there")
def test_worst_points_keep_a_cylinder_margin_below_the_walls_by_a_hair():
    """One sample (a duration of 0: both of the loop's samples at t0): the
    walls' margins set, through their required values, to the CoM's or the
    head's cylinder clearance plus a hair either way; the least of the four
    must be the Python's (the cylinder terms are the ones the bound may
    skip)."""
    rng = random.Random(1813)
    n = 0
    for i in range(200):
        lim = _wide_limits(rng)
        start, goal = _pose(rng, 1.0), _pose(rng, 1.0)
        if i % 2:
            # along the X axis at heading 0, the head on the body's axis: every
            # sample's hypots are within 2**-40 of their lower bounds
            lim = dataclasses.replace(lim, y_s_m=0.0)
            start, goal = (rng.uniform(1.2, 1.6), 0.0, 0.0), (rng.uniform(1.8, 2.2), 0.0, 0.0)
        tr = guidance.plan(rng.uniform(0, 100), start, goal, lim, 0.0)
        for _ in range(4):
            ts = tr.t0 + rng.uniform(0.0, tr.duration)
            X, Y, psi = tr.sample(ts)[:3]
            cl = guidance.clearances(lim, X, Y, psi)
            j = rng.choice((2, 3))
            for eps in _EPS:
                m = cl[j] * (1.0 + eps) + rng.choice((0.0, 1e-300))
                # the other cylinder term out of the way (a metre more margin)
                need = (cl[0] - m, cl[1] - m, 0.0 if j == 2 else -1.0, 0.0 if j == 3 else -1.0)
                want = min(math.inf, *(c - q for c, q in zip(cl, need)))
                x0, x1, y0, y1 = lim.walls
                got = _fit.worst_points(compiled.sample, tr._packed, tr.sample_python, ts, 0.0, 0.2, 0.0, need,
                                        None, (x0, x1, y0, y1, lim.x_s_m, lim.y_s_m, lim.r_cyl_m, 0.0, 0.0, 0.0,
                                               0.0))
                assert bits(got) == bits(want), (j, eps)
                n += 1
    assert n == 200 * 4 * len(_EPS)


@pytest.mark.skipif(not getattr(_fit, "SAMPLE_CORE", 0), reason="tactical/_tact.c's sample core not there")
def test_the_bounded_sample_snaps_exactly_where_the_python_does():
    """One sample near the goal, the snap distance set to its distance from
    the goal and a hair either way: the pose the compiled loop takes (seen
    through its clearances) is `Trajectory.sample_python`'s, snapped or not."""
    rng = random.Random(1814)
    n = n_snapped = 0
    for i in range(150):
        lim = _wide_limits(rng)
        start, goal = _pose(rng, 1.0), _pose(rng, 1.0)
        if i % 2:
            # along the X axis: the distance to the goal is |dX| (its bound within 2**-40)
            start, goal = (rng.uniform(1.2, 1.6), 0.0, rng.uniform(-3, 3)), (rng.uniform(1.8, 2.2), 0.0, 0.5)
        tr0 = guidance.plan(rng.uniform(0, 100), start, goal, lim, 0.0)
        ts = tr0.t0 + tr0.t2 - rng.uniform(0.0, min(3.0, tr0.t2 - tr0.t1))     # on the move, near its end
        q = tr0.raw_sample(ts)
        d = math.hypot(q[0] - goal[0], q[1] - goal[1])
        for eps in _EPS:
            lim2 = dataclasses.replace(lim, snap_m=d * (1.0 + eps), snap_rad=10.0)
            tr = guidance.plan(tr0.t0, start, goal, lim2, 0.0)
            py = tr.sample_python(ts)
            n_snapped += py[3:] == (0.0,) * 6
            want = min(math.inf, *guidance.clearances(lim2, *py[:3]))
            x0, x1, y0, y1 = lim2.walls
            got = _fit.worst_points(compiled.sample, tr._packed, tr.sample_python, ts, 0.0, 0.2, 0.0,
                                    (0.0, 0.0, 0.0, 0.0), None,
                                    (x0, x1, y0, y1, lim2.x_s_m, lim2.y_s_m, lim2.r_cyl_m, 0.0, 0.0, 0.0, 0.0))
            assert bits(got) == bits(want), eps
            n += 1
    assert n == 150 * len(_EPS) and 0 < n_snapped < n


# ----------------------------------------------------------------------
# the candidates' numbers: RestToRest and _turn

def _rest_tuple(r):
    return tuple(bits(v) for v in (r.L, r.a, r.v, r.t_acc, r.t_cruise, r.duration))


def test_rest_numbers_are_rest_to_rests():
    rng = random.Random(1815)
    for _ in range(40_000):
        L = rng.choice((0.0, -0.0, 5e-324, 1e-12, rng.uniform(0, 1e-3), rng.uniform(0, 10), _logu(rng, 1e-9, 1e6)))
        v = _logu(rng, 1e-6, 1e3)
        a = _logu(rng, 1e-6, 1e3)
        got = _fit.rest_numbers(L, v, a)
        assert got is not NotImplemented
        assert tuple(bits(x) for x in got) == _rest_tuple(guidance.RestToRest(L, v, a))
        assert _rest_tuple(guidance.RestToRest._of(got)) == _rest_tuple(guidance.RestToRest(L, v, a))


def test_rest_numbers_decline_where_the_python_raises_or_keeps_its_own_arithmetic():
    for args in ((1.0, 0.0, 1.0), (1.0, 1.0, -1.0), (-1.0, 1.0, 1.0), (1.0, math.nan, 1.0),
                 (math.inf, 1.0, 1.0), (1.0, math.inf, 1.0), (1, 1.0, 1.0), (1.0, True, 1.0), (math.nan, 1.0, 1.0)):
        assert _fit.rest_numbers(*args) is NotImplemented
        want = outcome(lambda *a: guidance.RestToRest(*a).duration, *args)
        assert outcome(lambda *a: guidance._rest_numbers(*a)[5], *args) == want


def test_turn_numbers_are_turns():
    rng = random.Random(1816)
    lim = guidance.GuidanceLimits()
    for _ in range(30_000):
        a = rng.uniform(-math.pi, math.pi)
        b = rng.choice((a, -a, a + math.pi, a - math.pi, math.nextafter(a + math.pi, 9.0), a + 1e-10, a + 2e-9,
                        rng.uniform(-math.pi, math.pi), rng.uniform(-40, 40), math.pi, -math.pi, 0.0, -0.0))
        lim = dataclasses.replace(lim, yaw_rate_max_rad_s=_logu(rng, 1e-3, 10), yaw_accel_max_rad_s2=_logu(rng, 1e-3, 10))
        for lw in (False, True):
            got = _fit.turn_numbers(a, b, lim.yaw_rate_max_rad_s, lim.yaw_accel_max_rad_s2, lw)
            psi, d, r = guidance._turn(a, b, lim, lw)
            assert got is not NotImplemented
            assert (bits(got[0]),) + tuple(bits(x) for x in got[1:]) == (bits(d),) + _rest_tuple(r)
            spec = guidance._turn_spec(a, b, lim, lw)
            assert spec[0] is a and bits(spec[1]) == bits(d)
            assert _rest_tuple(guidance._turn_of(spec)[2]) == _rest_tuple(r)


def test_turn_numbers_decline_and_the_spec_gives_the_turns_exception(monkeypatch):
    lim = guidance.GuidanceLimits()
    for a, b in ((0.0, math.inf), (math.nan, 0.0), (-math.inf, 1.0), (0, 1.0)):
        assert _fit.turn_numbers(a, b, 0.15, 0.03, False) is NotImplemented
        want = outcome(lambda: guidance._turn(a, b, lim, False)[1])
        assert outcome(lambda: guidance._turn_spec(a, b, lim, False)[1]) == want
    assert _fit.turn_numbers(0.0, 1.0, 0.15, 0.03, 1) is NotImplemented       # an int for the bool
    bad = dataclasses.replace(lim, yaw_rate_max_rad_s=0.0)
    with pytest.raises(ValueError):
        guidance._turn_spec(0.0, 1.0, bad, False)
    # the Python path (no compiled numbers) gives the same specs
    rng = random.Random(1817)
    cases = [(rng.uniform(-4, 4), rng.uniform(-4, 4), rng.random() < 0.5) for _ in range(300)]
    got = [guidance._turn_spec(a, b, lim, lw) for a, b, lw in cases]
    monkeypatch.setattr(guidance, "_turn_c", None)
    monkeypatch.setattr(guidance, "_rest_c", None)
    for (a, b, lw), spec in zip(cases, got):
        ref = guidance._turn_spec(a, b, lim, lw)
        assert (bits(ref[1]),) + tuple(map(bits, ref[2])) == (bits(spec[1]),) + tuple(map(bits, spec[2]))


def test_plan_leaves_the_facing_cruise_speed_until_needed_and_chooses_as_the_reference(monkeypatch):
    """The facing candidates' cruise speed is computed only where one of them
    could come first; the choice is the reference's (every candidate built)
    either way, facing candidates chosen among them, and none feasible."""
    from tests.test_slow_ticks_compiled import _plan_reference
    rng = random.Random(1818)
    faced = []
    orig = guidance._cruise_speed

    def counting(lim, path, h, face):
        faced[-1] += face
        return orig(lim, path, h, face)
    monkeypatch.setattr(guidance, "_cruise_speed", counting)
    kinds = {}
    for i in range(300):
        lim = _random_plan_limits(rng)
        start, goal = _pose(rng, 1.0), _pose(rng, 1.0)
        unc = rng.choice((0.0, 0.1))
        t0 = rng.uniform(0, 50)
        faced.append(0)
        tr = guidance.plan(t0, start, goal, lim, unc)
        ref = _plan_reference(t0, start, goal, lim, unc)
        assert (tr.kind, bits(tr.duration), bits(tr.min_clearance_m), bits(tr.turn1[1]), bits(tr.turn2[1])) == \
            (ref.kind, bits(ref.duration), bits(ref.min_clearance_m), bits(ref.turn1[1]), bits(ref.turn2[1]))
        assert tr._packed == ref._packed
        key = (tr.kind == "face", faced[-1] > 0, tr.min_clearance_m >= -1e-6)
        kinds[key] = kinds.get(key, 0) + 1
    assert kinds.get((False, False, True), 0) > 20          # facing never computed
    assert kinds.get((True, True, True), 0) > 5             # computed, and a facing candidate chosen
    assert kinds.get((False, True, True), 0) > 5            # computed, another chosen
    assert sum(n for (f, c, ok), n in kinds.items() if not ok) > 0       # none feasible: every candidate


def _random_plan_limits(rng):
    """Limits from tests/test_fit_compiled.py's range, with fast turns
    sometimes (so that facing the cylinder can be the fastest) and large
    clearances sometimes (so that no candidate keeps them)."""
    lim = _wide_limits(rng)
    if rng.random() < 0.4:
        lim = dataclasses.replace(lim, yaw_rate_max_rad_s=_logu(rng, 1.0, 20.0),
                                  yaw_accel_max_rad_s2=_logu(rng, 1.0, 20.0))
    if rng.random() < 0.1:
        lim = dataclasses.replace(lim, wall_com_m=2.0, wall_head_m=2.0)
    return lim


# ----------------------------------------------------------------------
# round(x, n) for the navigator's log records

def test_round_dec_is_round():
    rng = random.Random(1819)
    for _ in range(100_000):
        x = rng.choice((rng.uniform(-400, 400), rng.uniform(-1, 1), _logu(rng, 1e-8, 1e6) * rng.choice((1, -1)),
                        round(rng.uniform(-100, 100), rng.randint(0, 4)) + rng.choice((0.0, 5e-5, -5e-5, 5e-4))))
        n = rng.randint(0, 4)
        assert bits(_fit.round_dec(x, n)) == bits(round(x, n)), (x, n)
    # ties of the last place and their neighbours, zeros, what round itself answers
    for k in range(-2000, 2000):
        for n in (1, 2, 3):
            x = (k + 0.5) / 10 ** n
            for y in (x, math.nextafter(x, -math.inf), math.nextafter(x, math.inf)):
                assert bits(_fit.round_dec(y, n)) == bits(round(y, n)), (y, n)
    for x, n in ((0.0, 2), (-0.0, 1), (-1e-9, 2), (1e300, 2), (math.inf, 1), (math.nan, 2), (5e-324, 3),
                 (2.5, 0), (2.675, 12), (2.5, -1)):
        a, b = _fit.round_dec(x, n), round(x, n)
        assert type(a) is type(b) and (bits(a) == bits(b) or (math.isnan(a) and math.isnan(b)))
    assert _fit.round_dec(7, 2) == 7 and type(_fit.round_dec(7, 2)) is int
    assert _fit.round_dec(2.5) == round(2.5) and type(_fit.round_dec(2.5)) is int
    for args in (("a", 1), (1.5, 1.5), (1.5, 2 ** 70)):
        assert outcome(lambda: _fit.round_dec(*args)) == outcome(lambda: round(*args))


# ----------------------------------------------------------------------
# the fit's pixels

class _Seg:
    def __init__(self, pings, measured):
        self.pings, self.measured = pings, measured


def test_the_pixels_are_the_pythons():
    from tactical import relpos
    rng = random.Random(1820)
    for _ in range(3000):
        n = rng.randint(0, 30)
        t0 = rng.uniform(0, 500)
        pings = [(t0 + 0.1 * i, rng.uniform(-math.pi, math.pi), rng.choice((0.0, rng.uniform(0, 6))),
                  rng.uniform(-4, 4)) for i in range(n)]
        measured = [rng.random() < 0.8 for _ in range(n + rng.choice((0, 0, 2)))]
        T = t0 + rng.uniform(0, 3)
        vel = (rng.uniform(-0.3, 0.3), rng.choice((0.0, -0.0, rng.uniform(-0.3, 0.3))))
        xs, ys = rng.uniform(0, 0.8), rng.uniform(-0.2, 0.2)
        got = _fit.pixels(pings, measured, T, vel, xs, ys)
        want = relpos._pixels_python(_Seg(pings, measured), T, vel, xs, ys)
        assert [tuple(map(bits, p)) for p in got] == [tuple(map(bits, p)) for p in want]


def test_the_pixels_decline_where_the_python_keeps_other_types():
    from tactical import relpos
    good = [(1.0, 0.1, 2.0, 0.3), (1.1, 0.2, 2.1, 0.3)]
    for pings, measured, vel in (([(1.0, 0.1, 2.0, 0)], [True], (0.0, 0.0)),        # an int heading
                                 (good, [True], (0.0, 0.0)),                       # measured shorter
                                 (good, [True, 1], (0.0, 0.0)),                    # not a bool
                                 (good, [True, True], (0, 0.0)),                   # an int velocity
                                 ([(1.0, 0.1, math.inf, 0.3)], [True], (0.0, 0.0)),
                                 ([[1.0, 0.1, 2.0, 0.3]], [True], (0.0, 0.0)),     # a list for the tuple
                                 (tuple(good), [True, True], (0.0, 0.0))):
        assert _fit.pixels(pings, measured, 1.0, vel, 0.5, 0.0) is NotImplemented
        relpos._pixels_python(_Seg(list(pings), measured), 1.0, vel, 0.5, 0.0)      # the Python's own answer


# ----------------------------------------------------------------------
# the pooled range noise

def test_range_var_is_the_pythons():
    from tactical.navigator import TacticalNavigator
    nav = TacticalNavigator()
    rng = random.Random(1821)
    for _ in range(20_000):
        n = rng.randint(0, 12)
        nav._fit_resid = [(rng.choice((_logu(rng, 1e-8, 10.0), 0.0, -0.0, 1e-300)), rng.randint(-2, 40))
                          for _ in range(n)]
        got = _fit.range_var(nav._fit_resid, nav.p.fix_var_default_m2)
        want = nav._range_var_python()
        assert type(got) is type(want) and bits(got) == bits(want)
        assert bits(nav._range_var()) == bits(want)
    nav._fit_resid = []
    default = nav.p.fix_var_default_m2
    assert _fit.range_var([], default) is default and nav._range_var() is nav._range_var_python()
    for resid in ([(1.0, True)], [(1, 2)], [[1.0, 2]], [(1.0, 2, 3)], [(1.0, 2 ** 70)], ((1.0, 2),)):
        assert _fit.range_var(resid, default) is NotImplemented
        nav._fit_resid = resid
        assert outcome(nav._range_var) == outcome(nav._range_var_python)
