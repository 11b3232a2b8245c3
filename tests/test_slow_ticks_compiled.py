"""The slow ticks' pieces compiled in session 11 (docs/PERFORMANCE.md 17.lvl)
give the Python references' answers, bit for bit:

- tactical/_fit.c ``edge_walk``: `relpos._edge_python`, one side of the edge
  bearing's bracket (the same raw tuples returned, or None);
- tactical/_fit.c ``polyline``: `guidance.Path._polyline_python`, the plan
  record's points with round(x, 4) computed by common/_pymath.h's
  phx_round_dec;
- tactical/_fit.c ``worst_points`` sampling through _tact.sample's core
  (tactical/_sample_api.h) against the same call through a Python-level
  sample and against `_worst_points_python`;
- `guidance.Trajectory` packing its numbers on first use: the same bytes
  as packing at once, and every plan's chosen trajectory packed before the
  tactical level's compiled tick reads it from the instance's dict.

Where the compiled twin declines (NotImplemented) the Python code raises or
keeps a value of its own type; the wrappers then run the Python."""

from __future__ import annotations

import math
import random

import pytest

from tactical import compiled, guidance, relpos

from compiled_helpers import exact_form as bits  # floats by their bytes, NaNs alike

_fit = pytest.importorskip("tactical._fit", reason="tactical/_fit.c not built")


def outcome(fn, *args):
    try:
        return ("ok", fn(*args))
    except Exception as exc:  # noqa: BLE001 - compared between the twins
        return ("raised", type(exc).__name__, str(exc))


# ----------------------------------------------------------------------
# edge_walk

def _random_raw(rng, n):
    """A pass's raw pings (t, bearing, range, psi): ranges around a segment's,
    beyond it, none (0), in front, past the feasible range, and odd values."""
    r_seg = rng.uniform(0.5, 3.0)
    raw = []
    for i in range(n):
        u = rng.random()
        if u < 0.4:
            r = r_seg + rng.gauss(0.0, 0.03)
        elif u < 0.65:
            r = r_seg + rng.uniform(0.1, 3.0)
        elif u < 0.75:
            r = 0.0
        elif u < 0.85:
            r = rng.uniform(0.0, r_seg)
        elif u < 0.9:
            r = rng.choice((math.nan, math.inf, -math.inf, -0.0, 1e308, 5e-324, -1.0))
        else:
            r = r_seg + rng.choice((0.1, -0.1, 0.25, 0.35))       # on the bands' edges
        raw.append((0.05 * i, rng.uniform(-1.0, 1.0), r, rng.uniform(-math.pi, math.pi)))
    return raw, r_seg


def test_edge_walk_gives_the_pythons_answer_on_random_passes():
    rng = random.Random(29)
    found = 0
    for _ in range(20000):
        n = rng.randint(1, 60)
        raw, r_seg = _random_raw(rng, n)
        k = rng.randrange(n)
        step = rng.choice((1, -1))
        dr, r_max = rng.choice((0.1, 0.05, 0.2)), rng.choice((3.0, 5.0, 2.0))
        beyond = 0.25 + dr
        args = (raw, k, step, r_seg, dr, r_max, beyond)
        got = _fit.edge_walk(*args)
        want = relpos._edge_python(*args)
        assert got is not NotImplemented
        if want is None:
            assert got is None, args
        else:
            found += 1
            # the very tuples of raw, not copies
            assert got[0] is want[0] and got[1] is want[1], args
        assert relpos._edge(*args) == want
    assert found > 3000


def test_edge_walk_declines_where_the_python_raises_or_compares_other_types():
    raw = [(0.0, 0.0, 1.0, 0.0), (0.1, 0.0, 2.0, 0.0), (0.2, 0.0, 2.1, 0.0), (0.3, 0.0, 2.2, 0.0)]
    base = (raw, 0, 1, 1.0, 0.1, 3.0, 0.35)
    assert _fit.edge_walk(*base) == (raw[0], raw[1])
    cases = [
        (raw, 4, 1, 1.0, 0.1, 3.0, 0.35),                   # raw[4]: IndexError
        (raw, -1, 1, 1.0, 0.1, 3.0, 0.35),                  # raw[-1]: the Python indexes from the end
        (raw, 0, 2, 1.0, 0.1, 3.0, 0.35),                   # not a step of one
        (raw, 0, 1, 1, 0.1, 3.0, 0.35),                     # an int: the Python's own comparisons
        (raw, 0, 1, 1.0, 0.1, 3, 0.35),
        (raw + [(0.4, 0.0, 2, 0.0)], 0, 1, 1.0, 0.1, 3.0, 0.35),
        (raw + [(0.4, 0.0)], 0, 1, 1.0, 0.1, 3.0, 0.35),    # a short ping: IndexError
        (raw + [[0.4, 0.0, 2.0, 0.0]], 0, 1, 1.0, 0.1, 3.0, 0.35),   # a list, not a tuple
        (tuple(raw), 0, 1, 1.0, 0.1, 3.0, 0.35),
        (raw, 0.0, 1, 1.0, 0.1, 3.0, 0.35),
        (raw, True, 1, 1.0, 0.1, 3.0, 0.35),
    ]
    for args in cases:
        assert _fit.edge_walk(*args) is NotImplemented, args
        assert outcome(relpos._edge, *args) == outcome(relpos._edge_python, *args), args
    with pytest.raises(TypeError):
        _fit.edge_walk(raw, 0, 1)


def test_edge_bearing_takes_the_compiled_walk(monkeypatch):
    """edge_bearing on random segments: the same answer with the compiled
    walk and with the Python's (the wrapper's switch)."""
    from tactical.segmentation import Segment
    rng = random.Random(31)
    n_some = 0
    for _ in range(3000):
        # a cylinder's pings between returns from beyond it, some of every
        # kind replaced by another (drop-outs, false ranges, odd values)
        noisy, r_seg = _random_raw(rng, 80)
        a, m, b = rng.randint(0, 12), rng.randint(1, 25), rng.randint(0, 12)
        rr = [r_seg + rng.gauss(0.0, 0.02) if a <= i < a + m else r_seg + rng.uniform(0.5, 2.0)
              for i in range(a + m + b)]
        raw = [(0.05 * i, rng.uniform(-1.0, 1.0), noisy[i][2] if rng.random() < 0.15 else r, 0.1 * i)
               for i, r in enumerate(rr)]
        first = a
        seg = Segment()
        seg.pings, seg.raw, seg.raw_first, seg.r_mean_m = raw[first:first + m], raw, first, r_seg
        seg.measured, seg.n = [True] * m, m
        want = None
        with monkeypatch.context() as mp:
            mp.setattr(relpos, "_edge_c", None)
            want = outcome(relpos.edge_bearing, seg, 0.1, 3.0, 0.25)
        got = outcome(relpos.edge_bearing, seg, 0.1, 3.0, 0.25)
        assert bits(got) == bits(want)
        n_some += want[0] == "ok" and want[1] is not None
    assert n_some > 300


# ----------------------------------------------------------------------
# polyline

def _random_path(rng):
    while True:
        a = (rng.uniform(-2.8, 2.8), rng.uniform(-2.8, 2.8))
        b = (rng.uniform(-2.8, 2.8), rng.uniform(-2.8, 2.8))
        R = rng.uniform(0.3, 1.2)
        if math.hypot(*a) > R and math.hypot(*b) > R:
            path = guidance.plan_path(a, b, R)
            if path.pieces:
                return path


def test_polyline_is_bit_identical_on_random_paths():
    rng = random.Random(37)
    n_arcs = 0
    for _ in range(3000):
        path = _random_path(rng)
        n_arcs += any(p[0] == "arc" for p in path.pieces)
        step, cap = rng.choice(((0.1, 64), (0.01, 64), (0.5, 64), (0.1, 1000), (0.003, 5000)))
        n = min(cap, max(2, math.ceil(path.length / step) + 1))
        got = _fit.polyline(guidance._path_packed(path), path.length, n)
        assert got is not NotImplemented
        assert bits(got) == bits(path._polyline_python(n))
        assert bits(path.polyline(step, cap)) == bits(got)
    assert n_arcs > 500


def test_polyline_rounds_ties_and_near_ties_as_round_does():
    """Points on decimal ties of the fourth place and next to them (the
    values where a naive x * 1e4 rounding goes wrong), negative zeros and
    signs, tiny and large coordinates: against round(x, 4)."""
    rng = random.Random(41)
    vals = []
    for _ in range(4000):
        k = rng.randint(-30000, 30000)
        v = (k + 0.5) / 1e4
        vals += [v, math.nextafter(v, math.inf), math.nextafter(v, -math.inf), k / 1e4, -0.0, 0.0]
    vals += [1e-5, -1e-5, 4.9999e-5, -5e-5, 5e-5, 1e-300, -1e-300, 123456.78905, -98765.43215]
    naive_differs = 0
    for i in range(0, len(vals) - 3, 2):
        x0, y0, x1, y1 = vals[i], vals[i + 1], vals[i + 2], vals[i + 3]
        L = math.hypot(x1 - x0, y1 - y0)
        if not L > 0.0:
            continue
        path = guidance.Path([("line", (x0, y0), (x1, y1), L)])
        got = _fit.polyline(guidance._path_packed(path), path.length, 2)
        want = path._polyline_python(2)
        if got is NotImplemented:
            assert any(abs(v) < 2.0 ** -500 and v != 0.0 for v in (x0, y0, x1, y1)), (x0, y0, x1, y1)
            continue
        assert bits(got) == bits(want), (x0, y0, x1, y1)
        naive_differs += any(round(v * 1e4) / 1e4 != w for v, w in zip((x0, x1), want[0]))
    assert naive_differs > 100          # the cases do test the rounding


def test_polyline_declines_where_the_python_raises_or_rounds_its_own_way():
    line = guidance.Path([("line", (0.0, 0.0), (1.0, 1.0), math.sqrt(2.0))])
    packed = guidance._path_packed(line)
    assert _fit.polyline(packed, line.length, 1) is NotImplemented          # i / (n - 1): ZeroDivisionError
    assert _fit.polyline(packed, line.length, 2.0) is NotImplemented        # range(2.0): TypeError
    assert _fit.polyline(packed, line.length, True) is NotImplemented
    assert _fit.polyline(packed, 1, 3) is NotImplemented
    assert _fit.polyline(packed[:-8], line.length, 3) is NotImplemented     # not whole pieces
    big = guidance.Path([("line", (0.0, 0.0), (1e13, 0.0), 1e13)])          # x 1e4 beyond 2**52
    assert _fit.polyline(guidance._path_packed(big), big.length, 3) is NotImplemented
    assert bits(big.polyline()) == bits(big._polyline_python(64))
    nan = guidance.Path([("line", (0.0, 0.0), (math.nan, 0.0), 1.0)])
    assert _fit.polyline(guidance._path_packed(nan), nan.length, 3) is NotImplemented
    assert bits(nan.polyline()) == bits(nan._polyline_python(11))
    ints = guidance.Path([("line", (0, 0), (3, 4), 5.0)])                   # ints: not packed
    assert guidance._path_packed(ints) is None
    assert bits(ints.polyline()) == bits(ints._polyline_python(51))
    with pytest.raises(ValueError):
        guidance.Path([]).polyline()


# ----------------------------------------------------------------------
# worst_points through _tact.sample's core; the lazy pack

from test_fit_compiled import _random_limits, _random_pose  # noqa: E402 - the same random cases


@pytest.mark.skipif(compiled.sample is None, reason="tactical/_tact.c not built or switched off")
def test_worst_points_through_the_sample_core_is_the_python_calls_answer():
    """_tact.sample itself (its core called directly) against a Python-level
    wrapper of it (the call made as before) and the Python reference, on
    random plans, time steps and a start time that is not finite."""
    assert _fit.SAMPLE_CORE == 1             # _tact is built: worst_points has its sample's core
    rng = random.Random(43)

    def sample_wrapped(packed, t):       # not _tact.sample: worst_points calls it
        return compiled.sample(packed, t)
    for _ in range(80):
        lim = _random_limits(rng)
        start, goal = _random_pose(rng), _random_pose(rng)
        unc = rng.choice((0.0, 0.05, 0.3))
        tr = guidance.plan(rng.uniform(0, 100), start, goal, lim, unc)
        need = (lim.wall_com_m, lim.wall_head_m, lim.cyl_com_m, lim.cyl_head_m)
        limt = (*lim.walls, lim.x_s_m, lim.y_s_m, lim.r_cyl_m, lim.unc_sigmas, lim.unc_fix_m, lim.unc_rate_m_s,
                lim.unc_per_m)
        for dt in (0.2, 0.07):
            direct = _fit.worst_points(compiled.sample, tr._packed, tr.sample_python, tr.t0, tr.duration, dt, unc,
                                       need, None, limt)
            called = _fit.worst_points(sample_wrapped, tr._packed, tr.sample_python, tr.t0, tr.duration, dt, unc,
                                       need, None, limt)
            assert direct is not NotImplemented
            assert bits(direct) == bits(called) == bits(guidance._worst_points_python(lim, tr, need, dt, unc, None))
    # a non-finite start time: the compiled sample's None, then the Python sample
    lim = guidance.GuidanceLimits(unc_sigmas=1.0, unc_fix_m=0.1, unc_rate_m_s=0.003, unc_per_m=0.02)
    tr = guidance.plan(1.0, (2.1, -2.1, 0.0), (2.1, 0.0, 0.5), lim, 0.0)
    need = (0.35, 0.3, 0.5, 0.4)
    limt = (*lim.walls, lim.x_s_m, lim.y_s_m, lim.r_cyl_m, lim.unc_sigmas, lim.unc_fix_m, lim.unc_rate_m_s,
            lim.unc_per_m)
    assert type(_fit.worst_points(compiled.sample, tr._packed, tr.sample_python, tr.t0, tr.duration, 0.2, 0.0,
                                  need, None, limt)) is float
    for t0 in (math.inf, math.nan):
        a = outcome(_fit.worst_points, compiled.sample, tr._packed, tr.sample_python, t0, tr.duration, 0.2, 0.0,
                    need, None, limt)
        b = outcome(_fit.worst_points, sample_wrapped, tr._packed, tr.sample_python, t0, tr.duration, 0.2, 0.0,
                    need, None, limt)
        assert bits(a) == bits(b)
    # data that are not a packed trajectory: _tact.sample's TypeError, both ways
    for bad in (b"\x00" * 8, b"\x00" * 8 * (compiled.PACKED_HEAD + 3)):
        a = outcome(_fit.worst_points, compiled.sample, bad, tr.sample_python, tr.t0, tr.duration, 0.2, 0.0, need,
                    None, limt)
        b = outcome(_fit.worst_points, sample_wrapped, bad, tr.sample_python, tr.t0, tr.duration, 0.2, 0.0, need,
                    None, limt)
        assert a == b and a[0] == "raised" and a[1] == "TypeError", (a, b)


@pytest.mark.skipif(compiled.sample is None, reason="tactical/_tact.c not built or switched off")
def test_a_trajectory_packs_on_first_use_the_same_bytes():
    rng = random.Random(47)
    for _ in range(200):
        lim = _random_limits(rng)
        start, goal = _random_pose(rng), _random_pose(rng)
        if rng.random() < 0.2:
            goal = (start[0], start[1], goal[2])
        tr = guidance.plan(rng.uniform(0, 100), start, goal, lim, 0.0)
        # the plan sampled its choice: packed, in the instance's dict, where
        # tactical/_tact.c's on_sonar reads it
        assert "_packed" in vars(tr) and vars(tr)["_packed"] == tr._pack()
        twin = guidance.Trajectory(tr.t0, tr.start, tr.goal, tr.path, tr.psi_travel, tr.turn1, tr.turn2, tr.move,
                                   tr.kind, tr.face, tr.snap)
        assert "_packed" not in vars(twin)            # not packed until used
        t = tr.t0 + rng.uniform(0, tr.duration)
        assert bits(twin.sample(t)) == bits(tr.sample(t)) == bits(tr.sample_python(t))
        assert vars(twin)["_packed"] == tr._packed
    with pytest.raises(AttributeError):
        twin.no_such_attribute                        # noqa: B018 - other names are still missing


def test_plan_candidates_share_turns_and_the_plan_is_the_references():
    """plan() builds each turn once for the two candidates that make it; the
    chosen trajectory is the one the candidates built one turn each give
    (a reference written here from the candidates' definition)."""
    rng = random.Random(53)
    for _ in range(150):
        lim = _random_limits(rng)
        start, goal = _random_pose(rng), _random_pose(rng)
        unc = rng.choice((0.0, 0.1))
        t0 = rng.uniform(0, 50)
        tr = guidance.plan(t0, start, goal, lim, unc)
        ref = _plan_reference(t0, start, goal, lim, unc)
        assert (tr.kind, bits(tr.duration), bits(tr.min_clearance_m), bits(tr.turn1[1]), bits(tr.turn2[1])) == \
            (ref.kind, bits(ref.duration), bits(ref.min_clearance_m), bits(ref.turn1[1]), bits(ref.turn2[1]))
        assert tr._packed == ref._packed


def _plan_reference(t0, start, goal, lim, unc_m):
    """guidance.plan's candidates with a turn built for each (as before
    session 11), the same choice rule."""
    g = guidance
    X0, Y0, p0 = start
    X1, Y1, p1 = goal
    cs, cg = g.clearances(lim, X0, Y0, p0), g.clearances(lim, X1, Y1, p1)
    want = (lim.wall_com_m, lim.wall_head_m, lim.cyl_com_m, lim.cyl_head_m)
    floor = tuple(min(a, b) - 1e-6 for a, b in zip(cs, cg))
    need = tuple(min(w, f) for w, f in zip(want, floor))
    hull_need = None
    if lim.hull_outline_m:
        hull_need = min(lim.hull_clearance_m, lim.hull_gap_m(X0, Y0, p0) - 1e-6, lim.hull_gap_m(X1, Y1, p1) - 1e-6)
    L = math.hypot(X1 - X0, Y1 - Y0)
    R_keep = lim.r_keep_m + lim.margin_m(unc_m, L / lim.sway_max_m_s, L)
    R = min(R_keep, math.hypot(X0, Y0) - 1e-6, math.hypot(X1, Y1) - 1e-6)
    snap = (lim.snap_m, lim.snap_rad)
    path = g.plan_path((X0, Y0), (X1, Y1), R)
    cands = []
    if path.length < 1e-6:
        for lw in (False, True):
            cands.append(g.Trajectory(t0, start, goal, path, p0, g._turn(p0, p0, lim, False),
                                      g._turn(p0, p1, lim, lw), None, "turn", False, snap))
    else:
        x_a, y_a = path.at(0.0)[:2]
        x_b, y_b = path.at(path.length)[:2]
        face0, face1 = math.atan2(-y_a, -x_a), math.atan2(-y_b, -x_b)
        for kind, h_a, h_b, face in (("goal_heading", p1, p1, False), ("start_heading", p0, p0, False),
                                     ("face", face0, face1, True)):
            v = g._cruise_speed_python(lim, path, h_a, face)
            move = g.RestToRest(path.length, v, lim.accel_max_m_s2)
            for lw1 in (False, True):
                for lw2 in (False, True):
                    cands.append(g.Trajectory(t0, start, goal, path, h_a, g._turn(p0, h_a, lim, lw1),
                                              g._turn(h_b, p1, lim, lw2), move, kind, face, snap))
    best, best_bad = None, None
    for tr in sorted(cands, key=lambda c: c.duration):
        w = g._worst_points_python(lim, tr, need, 0.2, unc_m, floor)
        if hull_need is not None:
            w = min(w, g._hull_worst(lim, tr, hull_need))
        tr.min_clearance_m = w
        if w >= -1e-6:
            best = tr
            break
        if best_bad is None or w > best_bad.min_clearance_m:
            best_bad = tr
    return best if best is not None else best_bad
