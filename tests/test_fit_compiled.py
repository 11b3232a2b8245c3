"""The slow ticks' compiled twins (tactical/_fit.c) give the Python
references' bits: math.hypot and math.atan2 as common/_pymath.h computes
them, `relpos.model_range`, the cylinder fit's loop
(`relpos._fit_core_python`) and the planner's two loops
(`guidance._cruise_speed_python`, `_worst_points_python`), on random cases,
edge cases (tiny, huge, zero, subnormal, infinite, NaN, ints) and every
call of the recorded five_pose run; where the compiled twin declines
(NotImplemented) the Python code raises or keeps a value of its own type.
The switch PHOENIX_TACT_COMPILED=0 selects the references, and the run's
logs are the same bytes on both."""

from __future__ import annotations

import hashlib
import json
import math
import os
import random
import struct
import subprocess
import sys

import pytest

from tactical import compiled, guidance, relpos

from compiled_helpers import assert_no_objects_left
from compiled_helpers import exact_form as bits  # floats by their bytes, NaNs alike

_fit = pytest.importorskip("tactical._fit", reason="tactical/_fit.c not built")

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
RECORDED = os.path.join(ROOT, "tests", "data", "five_pose_seed1_directives.json")


def outcome(fn, *args):
    try:
        return ("ok", bits(fn(*args)))
    except Exception as exc:  # noqa: BLE001 - compared between the twins
        return ("raised", type(exc).__name__, str(exc))


def same_or_declined(c_fn, py_fn, *args):
    """The compiled call gives the Python's bits, or declines where the
    Python raises; returns whether it declined."""
    want = outcome(py_fn, *args)
    got = c_fn(*args)
    if got is NotImplemented:
        assert want[0] == "raised", (args, want)
        return True
    assert ("ok", bits(got)) == want, args
    return False


def _f64(rng):
    """A double from random bits (any finite, subnormal, infinite or NaN value)."""
    return struct.unpack("<d", rng.getrandbits(64).to_bytes(8, "little"))[0]


SPECIAL = (0.0, -0.0, 5e-324, -5e-324, 2.2250738585072014e-308, 2.225073858507201e-308, 1e-300, 1e-160,
           0.5, 1.0, 3.0, 4.0, 1e160, 1e300, 1.7976931348623157e308, -1.7976931348623157e308,
           math.inf, -math.inf, math.nan)


# ----------------------------------------------------------------------
# common/_pymath.h

def test_hypot_is_cpythons_on_random_and_edge_cases():
    rng = random.Random(20261216)
    cases = [(x, y) for x in SPECIAL for y in SPECIAL]
    cases += [(rng.uniform(-10, 10), rng.uniform(-10, 10)) for _ in range(100_000)]
    for _ in range(100_000):                      # magnitudes far apart and close, every exponent
        e = rng.randint(-1074, 1023)
        x = math.ldexp(rng.random(), e) * rng.choice((-1.0, 1.0))
        y = math.ldexp(rng.random(), min(1023, max(-1074, e + rng.randint(-60, 60))))
        cases.append((x, y))
    cases += [(_f64(rng), _f64(rng)) for _ in range(100_000)]
    cases += [(math.ldexp(rng.random(), -1074 + rng.randint(0, 55)),
               math.ldexp(rng.random(), -1074 + rng.randint(0, 60))) for _ in range(50_000)]   # subnormal
    for x, y in cases:
        assert bits(_fit.hypot(x, y)) == bits(math.hypot(x, y)), (x, y)


def test_atan2_is_cpythons_on_random_and_edge_cases():
    rng = random.Random(7)
    cases = [(y, x) for x in SPECIAL for y in SPECIAL]
    cases += [(_f64(rng), _f64(rng)) for _ in range(50_000)]
    cases += [(rng.uniform(-5, 5), rng.uniform(-5, 5)) for _ in range(50_000)]
    for y, x in cases:
        assert bits(_fit.atan2(y, x)) == bits(math.atan2(y, x)), (y, x)


def test_a_fused_multiply_add_would_be_seen():
    """The tests above can fail: a hypot whose square is rounded once less
    (what a fused multiply-add in the split would do) differs from
    CPython's on many random cases."""
    rng = random.Random(3)

    def naive(x, y):
        return math.sqrt(x * x + y * y)
    diff = sum(bits(naive(x, y)) != bits(math.hypot(x, y))
               for x, y in ((rng.uniform(-10, 10), rng.uniform(-10, 10)) for _ in range(2000)))
    assert diff > 100


# ----------------------------------------------------------------------
# relpos.model_range

def test_model_range_is_bit_identical():
    rng = random.Random(11)
    for _ in range(60_000):
        r_cyl = rng.choice((0.25, rng.uniform(0.01, 1.0)))
        hx, hy = rng.uniform(-4, 4), rng.uniform(-4, 4)
        if rng.random() < 0.05:
            hx, hy = rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.3)     # at or inside the radius: None
        a = rng.uniform(-7, 7) if rng.random() < 0.5 else math.atan2(-hy, -hx) + rng.gauss(0, 0.3)
        hb = rng.choice((0.0, 0.0436, rng.uniform(0, 1)))
        same_or_declined(_fit.model_range, relpos.model_range, hx, hy, a, hb, r_cyl)
    for v in SPECIAL:
        for i in range(5):
            args = [1.5, -2.0, 0.3, 0.04, 0.25]
            args[i] = v
            same_or_declined(_fit.model_range, relpos.model_range, *args)


def test_model_range_declines_where_python_raises():
    with pytest.raises(ValueError):
        relpos.model_range(1.5, -2.0, math.inf, 0.04, 0.25)
    assert _fit.model_range(1.5, -2.0, math.inf, 0.04, 0.25) is NotImplemented
    assert _fit.model_range(1, -2.0, 0.3, 0.04, 0.25) is NotImplemented       # an int: the Python's arithmetic


# ----------------------------------------------------------------------
# relpos._fit_core_python

def _random_fit(rng):
    """A segment's pixels seen from a random pose, with noise, drop-outs of
    the model (the head inside the cylinder), outliers, and a bearing."""
    r_cyl = 0.25
    D = rng.uniform(0.8, 4.0)
    th = rng.uniform(-math.pi, math.pi)
    P = (D * math.cos(th), D * math.sin(th))
    psi = rng.uniform(-math.pi, math.pi)
    hb = rng.choice((0.0, 0.5 * math.radians(5.0), rng.uniform(0.0, 0.2)))
    n = rng.randint(0, 24)
    centre = math.atan2(-P[1], -P[0])
    pix = []
    for i in range(n):
        a = centre + (i - n / 2) * rng.uniform(0.005, 0.05)
        ox, oy = 0.5 * math.cos(psi) + rng.gauss(0, 0.01), 0.5 * math.sin(psi) + rng.gauss(0, 0.01)
        rho = relpos.model_range(P[0] + ox, P[1] + oy, a, hb, r_cyl)
        r = (rho if rho is not None else D) + rng.gauss(0, rng.choice((0.0, 0.01, 0.05)))
        if rng.random() < 0.1:
            r += rng.uniform(-1.0, 1.0)                          # a false range
        pix.append((ox, oy, a, r))
    X0, Y0 = P[0] + rng.gauss(0, 0.1), P[1] + rng.gauss(0, 0.1)
    if rng.random() < 0.03:
        X0, Y0 = 0.01, -0.02                                     # from inside the cylinder
    bear = None
    if rng.random() < 0.6:
        hox, hoy = 0.5 * math.cos(psi), 0.5 * math.sin(psi)
        a_b = math.atan2(-(P[1] + hoy), -(P[0] + hox)) + rng.gauss(0, 0.02)
        bear = (a_b, 0.0025 / max(rng.uniform(1e-7, 1e-3), 1e-12), hox, hoy)
    n_min = 2 if bear is not None else 3
    outlier = rng.choice((0.15, 0.02, 1.0, 0.0))
    iterations = rng.choice((30, 30, 5, 2, 1, 0))
    return [pix, X0, Y0, hb, r_cyl, n_min, outlier, iterations, bear]


def test_the_fit_is_bit_identical_on_random_segments():
    rng = random.Random(2026_12_16)
    kinds = set()
    for _ in range(3000):
        args = _random_fit(rng)
        declined = same_or_declined(_fit.fit, relpos._fit_core_python, *args)
        assert not declined
        kinds.add("none" if relpos._fit_core_python(*args) is None else "fit")
    assert kinds == {"none", "fit"}


def _cost_python(pix, X, Y, hb, r_cyl, bear):
    """relpos._fit_core_python's terms(X, Y, every pixel)[7], the cost, and
    how many pixels have a range but a shifted range None."""
    h = 1e-5
    ssr, shifted_none = 0.0, 0
    for ox, oy, a, r in pix:
        rho = relpos.model_range(X + ox, Y + oy, a, hb, r_cyl)
        if rho is None:
            continue
        rx = relpos.model_range(X + h + ox, Y + oy, a, hb, r_cyl)
        ry = relpos.model_range(X + ox, Y + h + oy, a, hb, r_cyl)
        if rx is None or ry is None:
            shifted_none += 1
            continue
        res = r - rho
        ssr += res * res
    cost = ssr
    if bear is not None:
        a_b, w_b, hox, hoy = bear
        res = relpos.wrap_pi(a_b - math.atan2(-(Y + hoy), -(X + hox)))
        cost += w_b * res * res
    return cost, shifted_none


def test_the_line_searchs_cost_is_the_full_terms_cost():
    """The line search's cost (tactical/_fit.c cost_at: the shifted ranges'
    None told from the shifted head's distance alone, no derivatives) is
    the full terms' cost, bit for bit, with heads within a few
    finite-difference steps of the cylinder's radius."""
    rng = random.Random(2026_12_17)
    h = 1e-5
    n_shifted = 0
    for i in range(4000):
        args = _random_fit(rng)
        pix, hb, r_cyl, bear = args[0], args[3], args[4], args[8]
        if not pix:
            continue
        ox, oy = pix[rng.randrange(len(pix))][:2]
        th = rng.uniform(-math.pi, math.pi)
        d = r_cyl + rng.uniform(-2 * h, 2 * h) if i % 4 else rng.uniform(0.0, 3 * r_cyl)
        X, Y = d * math.cos(th) - ox, d * math.sin(th) - oy
        if i % 7 == 0 and pix:                  # odd values: the same, or a decline where the Python raises
            k = rng.randrange(len(pix))
            q = list(pix[k])
            q[rng.randrange(4)] = rng.choice((math.nan, math.inf, -math.inf, 0.0))
            pix[k] = tuple(q)
        want = outcome(_cost_python, pix, X, Y, hb, r_cyl, bear)
        got = _fit.fit_cost(pix, X, Y, hb, r_cyl, bear)
        if got is NotImplemented:
            assert want[0] == "raised", (pix, X, Y, bear)
            continue
        cost, shifted_none = _cost_python(pix, X, Y, hb, r_cyl, bear)
        assert bits(got[0]) == bits(got[1]) == bits(cost), (pix, X, Y, bear)
        n_shifted += shifted_none
    assert n_shifted > 200
    assert _fit.fit_cost(pix, 1, Y, hb, r_cyl, bear) is NotImplemented
    assert _fit.fit_cost([(0.0, 0.0, 0.0, 1)], X, Y, hb, r_cyl, None) is NotImplemented


def test_the_fit_and_its_cost_leave_nothing_behind():
    """fit and fit_cost, with results, Nones and declines, free their
    buffers (tracemalloc sees PyMem_Malloc) and keep no references."""
    import tracemalloc
    rng = random.Random(3)
    cases = [_random_fit(rng) for _ in range(40)]
    cases[0][0] = cases[0][0] + [(0.0, 0.0, 0.0, 1)]          # a declined pixel, after the buffers' allocation

    def run(n):
        for i in range(n):
            a = cases[i % len(cases)]
            _fit.fit(*a)
            _fit.fit_cost(a[0], a[1], a[2], a[3], a[4], a[8])
    assert_no_objects_left(run, 4000, warm_up=400)
    run(400)
    tracemalloc.start()
    try:
        before = tracemalloc.get_traced_memory()[0]
        run(2000)
        grown = tracemalloc.get_traced_memory()[0] - before
    finally:
        tracemalloc.stop()
    assert grown < 4096, grown


def test_the_fit_with_heads_at_the_cylinders_radius(monkeypatch):
    """Pixels whose head is within a few finite-difference steps of the
    cylinder's radius: the range is a number and a shifted range None (the
    compiled line search tells a shifted range's None from its head's
    distance alone), at the start and at the line search's trial points."""
    rng = random.Random(2026_12_17)
    h = 1e-5
    nones = {"rho": 0, "shifted": 0}
    model_range = relpos.model_range

    def counted(hx, hy, a, hb, r_cyl):
        rho = model_range(hx, hy, a, hb, r_cyl)
        if rho is None:
            nones["rho"] += 1
            if math.hypot(hx, hy) > r_cyl - 2 * h:
                nones["shifted"] += 1
        return rho
    for i in range(1500):
        args = _random_fit(rng)
        pix, r_cyl = args[0], args[4]
        if not pix:
            continue
        ox, oy = pix[rng.randrange(len(pix))][:2]
        th = rng.uniform(-math.pi, math.pi)
        d = r_cyl + rng.uniform(-3 * h, 3 * h) if i % 2 else rng.uniform(0.0, 3 * r_cyl)
        args[1], args[2] = d * math.cos(th) - ox, d * math.sin(th) - oy
        args[6] = rng.choice((0.02, 1.0))
        monkeypatch.setattr(relpos, "model_range", counted)
        want = outcome(relpos._fit_core_python, *args)
        monkeypatch.setattr(relpos, "model_range", model_range)
        got = _fit.fit(*args)
        assert got is not NotImplemented
        assert ("ok", bits(got)) == want, args
    assert nones["shifted"] > 100 and nones["rho"] > nones["shifted"]


def test_the_fit_with_odd_values():
    """NaNs and infinities in a pixel, ints, a bad bearing: the same result,
    or a decline where the Python raises or keeps an int."""
    rng = random.Random(5)
    n_declined = 0
    for _ in range(400):
        args = _random_fit(rng)
        pix = args[0]
        if pix:
            k = rng.randrange(len(pix))
            q = list(pix[k])
            q[rng.randrange(4)] = rng.choice((math.nan, math.inf, -math.inf, 1e308, 0.0, 5e-324))
            pix[k] = tuple(q)
        if args[8] is not None and rng.random() < 0.3:
            b = list(args[8])
            b[rng.randrange(4)] = rng.choice((math.nan, math.inf, 0.0))
            args[8] = tuple(b)
        n_declined += same_or_declined(_fit.fit, relpos._fit_core_python, *args)
    assert n_declined > 0                       # an infinite direction: math.fmod raises in the Python
    base = _random_fit(random.Random(1))
    for i, v in ((1, 1), (2, 0), (3, True), (6, 1), (7, 30.0)):
        args = list(base)
        args[i] = v
        assert _fit.fit(*args) is NotImplemented            # not an exact float / int: the Python runs
    args = list(base)
    args[0] = [tuple(q) + (0.0,) for q in base[0]] or [(0.0,) * 5]
    assert _fit.fit(*args) is NotImplemented


def test_fit_position_takes_the_compiled_loop(monkeypatch):
    """fit_position gives the same result with its loop compiled and in
    Python, and calls the compiled loop when it is on."""
    if compiled.fit is None:
        pytest.skip("PHOENIX_TACT_COMPILED=0")
    from tactical.segmentation import Segment
    rng = random.Random(9)
    calls = []
    monkeypatch.setattr(relpos, "_fit_c", lambda *a: calls.append(1) or _fit.fit(*a))
    for _ in range(200):
        args = _random_fit(rng)
        pings = [(0.1 * i, q[2] - 0.2, q[3], 0.2) for i, q in enumerate(args[0])]
        seg = Segment.__new__(Segment)
        seg.pings = pings
        seg.measured = [rng.random() < 0.9 for _ in pings]
        call = (seg, 0.1 * (len(pings) // 2), args[1], args[2], (rng.gauss(0, 0.05), rng.gauss(0, 0.05)),
                0.5, 0.0, 0.25, 2 * args[3], 0.15, 30, rng.choice((None, 0.2)),
                None if args[8] is None else (args[8][0], rng.uniform(1e-6, 1e-3)), 0.05)
        got = outcome(relpos.fit_position, *call)
        monkeypatch.setattr(relpos, "_fit_c", None)
        want = outcome(relpos.fit_position, *call)
        monkeypatch.setattr(relpos, "_fit_c", lambda *a: calls.append(1) or _fit.fit(*a))
        assert got == want
    assert len(calls) > 100


# ----------------------------------------------------------------------
# guidance._cruise_speed_python and _worst_points_python

def _random_limits(rng):
    return guidance.GuidanceLimits(
        surge_max_m_s=rng.uniform(0.05, 0.5), sway_max_m_s=rng.uniform(0.05, 0.3),
        accel_max_m_s2=rng.uniform(0.005, 0.1), yaw_rate_max_rad_s=rng.uniform(0.05, 0.4),
        los_rate_max_rad_s=rng.uniform(0.05, 0.4), x_s_m=rng.uniform(0.0, 0.8), y_s_m=rng.uniform(-0.2, 0.2),
        unc_fix_m=rng.choice((0.0, 0.1)), unc_rate_m_s=rng.choice((0.0, 0.003)), unc_per_m=rng.choice((0.0, 0.02)),
        unc_sigmas=rng.choice((0.0, 1.0, 2.0)))


def _random_pose(rng):
    while True:
        X, Y = rng.uniform(-2.7, 2.6), rng.uniform(-2.7, 2.7)
        if math.hypot(X, Y) > 1.0:
            return (X, Y, rng.uniform(-math.pi, math.pi))


def _cruise_args(lim, path, h, face):
    return (guidance._path_packed(path), path.length, h, face,
            (lim.surge_max_m_s, lim.sway_max_m_s, lim.los_rate_max_rad_s, lim.yaw_rate_max_rad_s,
             lim.accel_max_m_s2, lim.x_s_m, lim.y_s_m))


@pytest.mark.skipif(compiled.PIECE is None, reason="tactical/_tact.c not built or switched off")
def test_the_pieces_are_packed_in_the_compiled_layout():
    """guidance's packed piece (`PIECE_NUMBERS` numbers, `_piece_values`) is
    tactical/_path.h's PHX_PATH_PIECE, which _tact.c exports as PIECE; and a
    line and an arc are packed in that many numbers each."""
    assert guidance.PIECE_NUMBERS == compiled.PIECE == 6
    path = guidance.Path([("line", (0.0, 0.0), (1.0, 0.0), 1.0), ("arc", 2.0, 0.0, 0.5, 1.0)])
    assert len(guidance._piece_values(path)) == 2 * guidance.PIECE_NUMBERS


def test_the_cruise_speed_is_bit_identical():
    rng = random.Random(13)
    n_arcs = 0
    for _ in range(300):
        lim = _random_limits(rng)
        a, b = _random_pose(rng), _random_pose(rng)
        path = guidance.plan_path(a[:2], b[:2], lim.r_keep_m)
        if not path.pieces:
            continue
        n_arcs += any(p[0] == "arc" for p in path.pieces)
        for h, face in ((a[2], False), (b[2], False), (0.0, True)):
            got = _fit.cruise_speed(*_cruise_args(lim, path, h, face))
            assert got is not NotImplemented
            assert bits(got) == bits(guidance._cruise_speed_python(lim, path, h, face))
    assert n_arcs > 20


def test_the_cruise_speed_declines_where_python_raises():
    lim = guidance.GuidanceLimits(surge_max_m_s=0.0)
    path = guidance.plan_path((2.0, -2.0), (2.0, 2.0), lim.r_keep_m)
    with pytest.raises(ZeroDivisionError):
        guidance._cruise_speed_python(lim, path, 0.0, False)
    assert _fit.cruise_speed(*_cruise_args(lim, path, 0.0, False)) is NotImplemented
    with pytest.raises(ZeroDivisionError):
        guidance._cruise_speed(lim, path, 0.0, False)                  # the wrapper runs the Python
    lim = guidance.GuidanceLimits()
    with pytest.raises(ValueError):
        guidance._cruise_speed(lim, path, math.inf, False)             # math.cos of an infinity
    assert _fit.cruise_speed(*_cruise_args(lim, path, math.inf, False)) is NotImplemented
    # ints in the path: not packed, the Python's arithmetic
    ipath = guidance.Path([("line", (2, -2), (2, 2), 4.0)])
    assert guidance._path_packed(ipath) is None
    assert bits(guidance._cruise_speed(lim, ipath, 0.0, False)) == \
        bits(guidance._cruise_speed_python(lim, ipath, 0.0, False))


def test_worst_points_are_bit_identical_on_random_plans():
    rng = random.Random(17)
    n = 0
    for _ in range(60):
        lim = _random_limits(rng)
        start, goal = _random_pose(rng), _random_pose(rng)
        if rng.random() < 0.15:
            goal = (start[0], start[1], goal[2])                       # a turn on the spot
        unc = rng.choice((0.0, 0.05, 0.3))
        tr = guidance.plan(rng.uniform(0, 100), start, goal, lim, unc)
        cs = guidance.clearances(lim, *start)
        need = (lim.wall_com_m, lim.wall_head_m, lim.cyl_com_m, lim.cyl_head_m)
        for floor in (None, tuple(c - 1e-6 for c in cs)):
            for dt in (0.2, 0.05, 1.0):
                args = (lim, tr, need, dt, unc, floor)
                x0, x1, y0, y1 = lim.walls
                got = _fit.worst_points(compiled.sample, tr._packed, tr.sample_python, tr.t0, tr.duration, dt,
                                        unc, need, floor,
                                        (x0, x1, y0, y1, lim.x_s_m, lim.y_s_m, lim.r_cyl_m, lim.unc_sigmas,
                                         lim.unc_fix_m, lim.unc_rate_m_s, lim.unc_per_m))
                assert got is not NotImplemented
                assert bits(got) == bits(guidance._worst_points_python(*args))
                assert bits(guidance._worst_points(*args)) == bits(got)
                n += 1
    assert n == 360


def test_worst_points_without_the_compiled_sample_and_with_ints():
    """No packed trajectory (or no compiled sample): the Python sample is
    called; a start pose of ints (the Python samples keep them): declined."""
    lim = guidance.GuidanceLimits(unc_sigmas=1.0, unc_fix_m=0.1, unc_rate_m_s=0.003, unc_per_m=0.02)
    tr = guidance.plan(3.0, (2.1, -2.1, 0.0), (2.1, 0.0, 0.5), lim, 0.1)
    need = (0.35, 0.3, 0.5, 0.4)
    limt = (*lim.walls, lim.x_s_m, lim.y_s_m, lim.r_cyl_m, lim.unc_sigmas, lim.unc_fix_m, lim.unc_rate_m_s,
            lim.unc_per_m)
    want = guidance._worst_points_python(lim, tr, need, 0.2, 0.1, None)
    for sample_c, packed in ((None, None), (compiled.sample, None), (None, tr._packed)):
        got = _fit.worst_points(sample_c, packed, tr.sample_python, tr.t0, tr.duration, 0.2, 0.1, need, None, limt)
        assert bits(got) == bits(want)
    itr = guidance.plan(3.0, (2, -2, 0), (2.1, 0.0, 0.5), lim, 0.1)
    assert itr._packed is None
    got = _fit.worst_points(compiled.sample, None, itr.sample_python, itr.t0, itr.duration, 0.2, 0.1, need, None,
                            limt)
    assert got is NotImplemented
    assert bits(guidance._worst_points(lim, itr, need, 0.2, 0.1, None)) == \
        bits(guidance._worst_points_python(lim, itr, need, 0.2, 0.1, None))
    with pytest.raises(ZeroDivisionError):
        guidance._worst_points(lim, tr, need, 0.0, 0.1, None)


# ----------------------------------------------------------------------
# the recorded five_pose run

@pytest.fixture(scope="module")
def recorded_calls(tmp_path_factory):
    """Every fit, cruise speed and worst-points call of the recorded five_pose
    (paper_tank seed 1, played back by engine.scripted), with its
    arguments."""
    from engine import scripted
    got = {"fit": [], "cruise": [], "worst": []}
    orig = (relpos._fit_core_python, guidance._cruise_speed_python, guidance._worst_points_python)

    def fit(*a):
        got["fit"].append(a)
        return orig[0](*a)

    def cruise(*a):
        got["cruise"].append(a)
        return orig[1](*a)

    def worst(*a):
        got["worst"].append(a)
        return orig[2](*a)
    mp = pytest.MonkeyPatch()
    mp.setattr(relpos, "_cylinder_fix_c", None)       # the fix in Python, so that its fits are seen
    mp.setattr(relpos, "_fit_c", None)
    mp.setattr(guidance, "_cruise_c", None)
    mp.setattr(guidance, "_worst_c", None)
    mp.setattr(relpos, "_fit_core_python", fit)
    mp.setattr(guidance, "_cruise_speed_python", cruise)
    mp.setattr(guidance, "_worst_points_python", worst)
    try:
        res = scripted.run(RECORDED, str(tmp_path_factory.mktemp("fit-recording")))
    finally:
        mp.undo()
    assert res["md5"]["fixes.csv"].startswith("092f6c48")
    return got


def test_the_recorded_runs_calls_give_the_same_bits(recorded_calls):
    # two cruise speeds a plan: none of the five plans needs the facing
    # candidates' (guidance.plan leaves it until one could come first)
    assert len(recorded_calls["fit"]) == 42 and len(recorded_calls["cruise"]) == 10
    assert len(recorded_calls["worst"]) >= 5
    for a in recorded_calls["fit"]:
        got = _fit.fit(*a)
        assert got is not NotImplemented
        assert bits(got) == bits(relpos._fit_core_python(*a))
    for lim, path, h, face in recorded_calls["cruise"]:
        got = _fit.cruise_speed(*_cruise_args(lim, path, h, face))
        assert got is not NotImplemented
        assert bits(got) == bits(guidance._cruise_speed_python(lim, path, h, face))
    for a in recorded_calls["worst"]:
        assert bits(guidance._worst_points(*a)) == bits(guidance._worst_points_python(*a))


def _scripted_md5(tmp, **env):
    code = ("import json, sys; from engine import scripted; from tactical import compiled; "
            f"r = scripted.run({RECORDED!r}, {str(tmp)!r}); "
            "print(json.dumps([compiled.FIT_COMPILED, r['md5']]))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600, cwd=ROOT,
                         env={**os.environ, "PYTHONPATH": ROOT, "PHOENIX_ROOT": ROOT, **env}, check=True)
    flag, md5 = json.loads(out.stdout.strip().splitlines()[-1])
    with open(os.path.join(tmp, "tactical_plans.jsonl"), "rb") as fh:
        md5["tactical_plans.jsonl"] = hashlib.md5(fh.read()).hexdigest()
    return flag, md5


@pytest.mark.process
def test_the_switch_selects_the_python_and_the_logs_are_the_same(tmp_path):
    on = _scripted_md5(tmp_path / "on")
    off = _scripted_md5(tmp_path / "off", PHOENIX_TACT_COMPILED="0")
    assert on[0] is True and off[0] is False
    assert on[1] == off[1]
    assert on[1]["telemetry.csv"].startswith("4566aaa0") and on[1]["fixes.csv"].startswith("092f6c48")


def test_the_line_searchs_cost_on_heads_exactly_on_the_radius_and_odd_numbers():
    """cost_at's shifted-head test against the full terms' cost where it is
    closest to wrong: the radius taken as a shifted head's very distance
    (exactly on it: None), negative zeros, a NaN or infinite head with an
    infinite direction (the Python raises, or not, as the unshifted range
    does), huge offsets."""
    h = 1e-5
    rng = random.Random(17)
    inf, nan = math.inf, math.nan
    n = 0
    for i in range(3000):
        X, Y = rng.choice((0.0, -0.0, rng.uniform(-3, 3), -h, h)), rng.choice((0.0, -0.0, rng.uniform(-3, 3), -h))
        pix = []
        for _ in range(rng.randint(1, 5)):
            ox = rng.choice((0.0, -0.0, rng.uniform(-3, 3), inf, -inf, nan, 1e308, -h))
            oy = rng.choice((0.0, -0.0, rng.uniform(-3, 3), inf, nan, -1e308))
            a = rng.choice((rng.uniform(-4, 4), inf, -inf, nan, -0.0))
            pix.append((ox, oy, a, rng.uniform(0.0, 4.0)))
        ox, oy = pix[0][:2]
        shifted = rng.choice(((X + h + ox, Y + oy), (X + ox, Y + h + oy)))
        r_cyl = math.hypot(-shifted[0], -shifted[1])            # a shifted head exactly on the radius
        if not math.isfinite(r_cyl) or rng.random() < 0.2:
            r_cyl = rng.choice((0.5, 0.0, -0.0, inf, nan))
        hb = rng.choice((0.05, 0.0, inf, -inf, nan))
        bear = None if rng.random() < 0.5 else (rng.uniform(-3, 3), 0.5, rng.choice((0.0, -0.0, nan)), 0.1)
        want = outcome(_cost_python, pix, X, Y, hb, r_cyl, bear)
        got = _fit.fit_cost(pix, X, Y, hb, r_cyl, bear)
        if got is NotImplemented:
            assert want[0] == "raised", (pix, X, Y, hb, r_cyl, bear)
            continue
        assert want[0] != "raised", (pix, X, Y, hb, r_cyl, bear)
        cost, _ = _cost_python(pix, X, Y, hb, r_cyl, bear)
        assert bits(got[0]) == bits(got[1]) == bits(cost), (pix, X, Y, hb, r_cyl, bear)
        n += 1
    assert n > 1000
