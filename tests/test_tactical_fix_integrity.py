"""The fix of a cylinder segment under drop-outs and false ranges
(tactical/relpos.py ``cylinder_fix``, ``edge_bearing``, ``model_range``).

Pings are hand-built: the simulation's 5-ray beam (sim.sonar.beam_range, an
independent ray caster) from a still vehicle at a known pose, one +-35 deg
pass across the cylinder; drop-outs (range 0) and false ranges are put on
chosen pixels. The truth is the pose the pings were cast from."""

import math
import random

import pytest

from common.angles import wrap_pi
from sim.sonar import beam_range, ray_offsets
from tactical.cylinder import apparent_width, classify
from tactical.params import TacticalParams
from tactical.relpos import beam_first_return, cylinder_fix, edge_bearing, model_range
from tactical.segmentation import Segment, Segmenter

WALLS = (-3.04, 2.96, -3.0, 3.0)
R_CYL = 0.25
STEP = math.radians(1.8)
POSES = [(2.0, 0.5, math.pi - 0.3), (-1.6, -1.9, 0.9), (0.3, 2.6, -1.4)]


def one_pass(pose, edits=None, rng=None, p=None, phase=0.0, noise_m=None):
    """Cylinder segments (passing Figure 4) of one pass, and the true ranges.

    ``edits`` maps a ping index to the range reported instead (0: a
    drop-out); with ``rng`` every ping follows the noisy_sonar model (10 %
    drop-outs, 5 % uniform false ranges, else 5 cm Gaussian noise). Figure
    4 is judged with the range noise ``noise_m`` (default: 5 cm with
    ``rng``, else 0)."""
    p = p or TacticalParams()
    offs = ray_offsets(STEP, 5)
    X, Y, psi = pose
    hx, hy = X + p.x_s_m * math.cos(psi), Y + p.x_s_m * math.sin(psi)
    seg = Segmenter.from_params(p)
    for k in range(p.n_init):
        seg.add(-1 + 0.1 * k, 0.0, beam_range(hx, hy, psi, offs, WALLS, R_CYL, 10.0), psi)
    seg.end_pass()
    b0 = wrap_pi(math.atan2(-hy, -hx) - psi) - math.radians(35) + phase
    segs, true = [], []
    for k in range(40):
        b = wrap_pi(b0 + k * STEP)
        r = beam_range(hx, hy, psi + b, offs, WALLS, R_CYL, 10.0)
        true.append(r)
        if rng is not None:
            u = rng.random()
            r = 0.0 if u < 0.10 else rng.uniform(0.0, 8.5) if u < 0.15 else r + rng.gauss(0.0, 0.05)
        if edits and k in edits:
            r = edits[k]
        s = seg.add(0.1 * k, b, r, psi)
        if s is not None:
            segs.append(s)
    s = seg.end_pass()
    if s is not None:
        segs.append(s)
    noise = noise_m if noise_m is not None else 0.05 if rng is not None else 0.0
    cyl = [s for s in segs
           if classify(s, p.n_cyl_min, p.n_max, p.front_margin_m, p.centre_margin_m, p, noise) == "cylinder"]
    return cyl, true


def cross_bound(pose, eb, p):
    """Largest cross-range error the brackets allow, m: each edge lies in its
    bracket, so the centre's direction is off by at most half the mean
    bracket width (``slack / 2``), times the distance to the centre."""
    X, Y, psi = pose
    D = math.hypot(X + p.x_s_m * math.cos(psi), Y + p.x_s_m * math.sin(psi))
    return D * 0.5 * eb[3]


def hits(true):
    return [k for k, r in enumerate(true) if r < 4.0]


def errors(pose, X, Y, p):
    """(along, across) the true line of sight from the head to the cylinder, m."""
    hx, hy = pose[0] + p.x_s_m * math.cos(pose[2]), pose[1] + p.x_s_m * math.sin(pose[2])
    D = math.hypot(hx, hy)
    ux, uy = -hx / D, -hy / D
    ex, ey = X - pose[0], Y - pose[1]
    return abs(ex * ux + ey * uy), abs(ex * uy - ey * ux)


@pytest.mark.parametrize("pose", POSES)
def test_a_clean_pass_gives_the_true_position(pose):
    """Noiseless pings: weighed against a 1 mm range noise the ranges fix the
    position exactly; against 5 cm the edge bearing leads, and the fix is
    within what its brackets allow across the line of sight."""
    p = TacticalParams()
    cyl, true = one_pass(pose)
    assert len(cyl) == 1
    out, T, X, Y, psi, f, wb = cylinder_fix(cyl[0], p, sigma_r_m=0.001)
    assert out == "fit" and wb
    assert math.hypot(X - pose[0], Y - pose[1]) < 0.003
    out, T, X, Y, psi, f, wb = cylinder_fix(cyl[0], p, sigma_r_m=0.05)
    along, across = errors(pose, X, Y, p)
    assert across <= cross_bound(pose, edge_bearing(cyl[0], p.dr_m, p.r_max_m, p.r_cyl_m), p) + 0.003
    assert along < 0.01


@pytest.mark.parametrize("pose", POSES)
@pytest.mark.parametrize("case", ["drop_first", "drop_last", "two_drops_last", "false_far_first",
                                  "false_far_inside", "false_near_inside", "two_false_far_inside",
                                  "two_false_far_at_start"])
def test_a_drop_out_or_a_false_range_in_the_segment(pose, case):
    """Each case is refused or gives a fix within the bound its brackets
    allow across the line of sight (and within 1 cm along it), against the
    pose the pings were cast from."""
    p = TacticalParams()
    _, true = one_pass(pose)
    h = hits(true)
    k0, k1, km = h[0], h[-1], h[len(h) // 2]
    edits = {"drop_first": {k0: 0.0}, "drop_last": {k1: 0.0}, "two_drops_last": {k1: 0.0, k1 - 1: 0.0},
             "false_far_first": {k0: 7.0}, "false_far_inside": {km: 7.0},
             "false_near_inside": {km: 0.6}, "two_false_far_inside": {km: 7.0, km + 1: 6.8},
             "two_false_far_at_start": {k0: 7.0, k0 + 1: 6.8}}[case]
    cyl, _ = one_pass(pose, edits)
    for seg in cyl:
        out, T, X, Y, psi, f, wb = cylinder_fix(seg, p)
        if out == "partial":
            continue
        assert out == "fit"
        bound = cross_bound(pose, edge_bearing(seg, p.dr_m, p.r_max_m, p.r_cyl_m), p)
        along, across = errors(pose, X, Y, p)
        assert across <= bound + 0.005
        assert along < 0.01 + 0.5 * bound       # a wrong bearing moves the beams' ranges too


def _seg_from_raw(ranges, dirs, r_mean, first, n):
    """A segment whose raw pings are (t, bearing, range, 0) with the given
    ranges and nav directions; its pixels are raw[first:first + n]."""
    seg = Segment()
    seg.raw = [(0.1 * k, a, r, 0.0) for k, (a, r) in enumerate(zip(dirs, ranges))]
    seg.raw_first = first
    seg.pings = [(t, a, r if r > 0 else r_mean, psi) for t, a, r, psi in seg.raw[first:first + n]]
    seg.measured = [r > 0 for _, _, r, _ in seg.raw[first:first + n]]
    seg.n = n
    seg.r_mean_m = r_mean
    return seg


def test_edge_bearing_hand_cases():
    d = [math.radians(k) for k in range(12)]               # one degree a ping
    far, on = 5.0, 2.0
    # clean: on from ping 3 to 8, off beyond: edges at 2.5 and 8.5 deg
    seg = _seg_from_raw([far] * 3 + [on] * 6 + [far] * 3, d, on, 3, 6)
    a, var, width, slack = edge_bearing(seg, 0.35, 8.5, 0.25)
    assert math.degrees(a) == pytest.approx(5.5)
    assert math.degrees(width) == pytest.approx(6.0)
    assert math.degrees(slack) == pytest.approx(1.0)
    assert var == pytest.approx(2 * math.radians(1.0) ** 2 / 48)
    # a drop-out on the last pixel: that edge's bracket is two pings wide
    seg = _seg_from_raw([far] * 3 + [on] * 5 + [0.0] + [far] * 3, d, on, 3, 6)
    a, var, width, slack = edge_bearing(seg, 0.35, 8.5, 0.25)
    assert math.degrees(a) == pytest.approx((2.5 + 8.0) / 2)
    assert var == pytest.approx((math.radians(1.0) ** 2 + math.radians(2.0) ** 2) / 48)
    # a single false range from beyond among the pixels: not taken for the edge
    seg = _seg_from_raw([far] * 3 + [on] + [7.0] + [on] * 4 + [far] * 3, d, on, 5, 4)
    a, var, width, slack = edge_bearing(seg, 0.35, 8.5, 0.25)
    assert math.degrees(a) == pytest.approx(5.5) and math.degrees(width) == pytest.approx(6.0)
    # two false ranges from beyond with two agreeing returns after them: still not the edge
    seg = _seg_from_raw([far] * 2 + [on] * 2 + [7.0, 6.0] + [on] * 3 + [far] * 3, d, on, 6, 3)
    a, var, width, slack = edge_bearing(seg, 0.35, 8.5, 0.25)
    assert math.degrees(a) == pytest.approx(5.0) and math.degrees(width) == pytest.approx(7.0)
    # a false range that agrees with the object past the edge (after two misses): not part of it
    seg = _seg_from_raw([far] * 3 + [on] * 6 + [far, far, on], d, on, 3, 6)
    assert math.degrees(edge_bearing(seg, 0.35, 8.5, 0.25)[0]) == pytest.approx(5.5)
    # a range from the grazing edge (r_cyl beyond) is unknown, not a miss
    seg = _seg_from_raw([far] * 3 + [2.3] + [on] * 5 + [far] * 3, d, on, 4, 5)
    assert math.degrees(edge_bearing(seg, 0.35, 8.5, 0.25)[2]) == pytest.approx(8.5 - 2.5)
    # the far side never confirmed (raw pings end): no bearing
    seg = _seg_from_raw([far] * 3 + [on] * 6 + [far], d[:10], on, 3, 6)
    assert edge_bearing(seg, 0.35, 8.5, 0.25) is None


def test_model_range_continues_the_first_return_past_the_edge():
    hx, hy, hb = 2.0, 0.0, 0.5 * STEP
    centre = math.pi                                       # towards the cylinder at the origin
    graze = math.asin(R_CYL / 2.0) + hb                    # beam's edge ray tangent
    for a in (0.0, 0.05, graze - 1e-4):
        assert model_range(hx, hy, centre + a, hb, R_CYL) == pytest.approx(
            beam_first_return(hx, hy, centre + a, hb, R_CYL), abs=1e-12)
    assert beam_first_return(hx, hy, centre + graze + 1e-3, hb, R_CYL) is None
    # continuous at the tangent and growing with the miss
    r_t = model_range(hx, hy, centre + graze - 1e-10, hb, R_CYL)
    assert model_range(hx, hy, centre + graze + 1e-10, hb, R_CYL) == pytest.approx(r_t, abs=1e-4)
    out = [model_range(hx, hy, centre + graze + e, hb, R_CYL) for e in (0.01, 0.02, 0.05)]
    assert out == sorted(out) and out[0] > r_t


@pytest.mark.parametrize("pose", POSES)
def test_a_partial_segment_is_refused(pose):
    """The cylinder's first four pixels read as the wall behind it (as if
    the beam had missed): the segment, still a cylinder at 5 cm noise for
    Figure 4, spans too little of the cylinder's width, and its fix, whose
    bearing would be off by a quarter of that width, is refused."""
    p = TacticalParams()
    _, true = one_pass(pose)
    k0 = hits(true)[0]
    cyl, _ = one_pass(pose, {k: true[k0 - 1] for k in range(k0, k0 + 4)}, noise_m=0.05)
    assert len(cyl) == 1
    seg = cyl[0]
    a, var, width, slack = edge_bearing(seg, p.dr_m, p.r_max_m, p.r_cyl_m)
    hx, hy = pose[0] + p.x_s_m * math.cos(pose[2]), pose[1] + p.x_s_m * math.sin(pose[2])
    w_exp = apparent_width(math.hypot(hx, hy), R_CYL, p.beam_width_rad)
    assert width + slack < p.fix_extent_min_frac * w_exp
    assert cylinder_fix(seg, p)[0] == "partial"
    # with the test off, the same segment gives a fix
    assert cylinder_fix(seg, TacticalParams(fix_extent_min_frac=0.0))[0] == "fit"


def test_noise_aware_convexity():
    """Nearest pixel at an end by 4 cm: not convex for a clean sonar, a
    cylinder at 5 cm range noise (convex_end_sigmas = 2)."""
    p = TacticalParams()
    seg = Segment()
    ranges = [2.30, 2.27, 2.26, 2.27, 2.29, 2.22]
    for k, r in enumerate(ranges):
        seg.pings.append((0.1 * k, STEP * (k - 2.5), r, 0.0))
        seg.measured.append(True)
    seg.n = len(ranges)
    seg.prev_r_m = seg.next_r_m = 5.0
    args = (p.n_cyl_min, p.n_max, p.front_margin_m, p.centre_margin_m, p)
    assert classify(seg, *args, 0.0) == "not_convex"
    assert classify(seg, *args, 0.05) == "cylinder"
    assert classify(seg, *args[:-1], TacticalParams(convex_end_sigmas=0.0), 0.05) == "not_convex"


def test_the_segmenter_keeps_the_raw_pings_about_a_segment():
    p = TacticalParams()
    seg = Segmenter.from_params(p)
    for k in range(p.n_init):
        seg.add(-1 + 0.1 * k, 0.0, 5.0, 0.0)
    rs = [5.0] * 15 + [2.0, 0.0, 2.02, 7.3, 1.98, 2.01] + [5.1] * 6
    closed = []
    for k, r in enumerate(rs):
        s = seg.add(0.1 * k, 0.01 * k, r, 0.0)
        if s is not None:
            closed.append(s)
    cyl = [s for s in closed if abs(s.r_mean_m - 2.0) < 0.1]
    assert len(cyl) == 1
    s = cyl[0]
    first = s.raw[s.raw_first]
    assert first[0] == pytest.approx(s.pings[0][0])
    assert s.raw_first == p.n_init * 0 + 12                  # edge_keep raw pings before it
    # the raw pings hold the measured ranges, drop-out and false range included
    seen = [q[2] for q in s.raw[s.raw_first:s.raw_first + 6]]
    assert seen == [2.0, 0.0, 2.02, 7.3, 1.98, 2.01]
    assert s.pings[3][2] != 7.3 and not s.measured[3]       # the segment itself absorbed it


def test_the_fix_scatter_shrinks_on_a_noisy_sonar():
    """Monte Carlo over poses and pass phases with the noisy_sonar model:
    the fit holding the bracketed edge bearing, against the same fit from
    the ranges alone and against the paper's central ping (eqs 19-20)."""
    rng = random.Random(20261216)
    methods = {"edges": TacticalParams(),
               "ranges": TacticalParams(fit_bearing_prior=False, fix_extent_min_frac=0.0),
               "centre": TacticalParams(fix_method="centre")}
    err = {k: [] for k in methods}
    refused = 0
    for trial in range(240):
        ang = rng.uniform(-math.pi, math.pi)
        dist = rng.uniform(1.4, 3.0)
        X, Y = dist * math.cos(ang), dist * math.sin(ang)
        if not (-2.6 < X < 2.5 and -2.6 < Y < 2.6):
            continue
        psi = wrap_pi(ang + math.pi + rng.uniform(-0.5, 0.5))
        pose = (X, Y, psi)
        cyl, _ = one_pass(pose, rng=rng, phase=rng.uniform(0.0, STEP))
        for seg in cyl:
            outs = {k: cylinder_fix(seg, q) for k, q in methods.items()}
            if outs["edges"][0] == "partial":
                refused += 1
                continue
            if any(o[0] not in ("fit", "eq20") for o in outs.values()):
                continue
            for k, o in outs.items():
                err[k].append(math.hypot(o[2] - X, o[3] - Y))

    def p95(xs):
        return sorted(xs)[int(0.95 * len(xs))]

    n = len(err["edges"])
    print(f"fixes {n}, refused {refused}; p95 cm: " +
          ", ".join(f"{k} {100 * p95(v):.1f}" for k, v in err.items()))
    assert n > 120 and refused < 0.1 * n
    assert p95(err["edges"]) < 0.8 * p95(err["ranges"])
    assert p95(err["edges"]) < 0.6 * p95(err["centre"])
    assert p95(err["edges"]) < 0.05


def test_the_fix_audit_splits_a_fix_error_along_and_across(tmp_path):
    """tactical.fix_audit on a run folder written by hand: a still vehicle,
    one clean pass, and a fix put 2 cm farther from the cylinder and 3 cm to
    the side of the line of sight: the audit finds those two parts."""
    import csv
    from tactical.fix_audit import audit_run
    p = TacticalParams()
    pose = POSES[0]
    X, Y, psi = pose
    hx, hy = X + p.x_s_m * math.cos(psi), Y + p.x_s_m * math.sin(psi)
    offs = ray_offsets(STEP, 5)
    b0 = wrap_pi(math.atan2(-hy, -hx) - psi) - math.radians(35)
    pings = [(round(-1 + 0.1 * k, 2), 0.0, beam_range(hx, hy, psi, offs, WALLS, R_CYL, 10.0))
             for k in range(p.n_init)]
    pings += [(round(0.1 * k, 2), wrap_pi(b0 + k * STEP),
               beam_range(hx, hy, psi + wrap_pi(b0 + k * STEP), offs, WALLS, R_CYL, 10.0)) for k in range(40)]
    with open(tmp_path / "sonar.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["t", "bearing", "range", "valid"])
        w.writerows([(t, b, r, 1) for t, b, r in pings])
    with open(tmp_path / "telemetry.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["t", "phase", "X", "Y", "psi"])
        w.writerows([(round(-1.5 + 0.1 * k, 2), "station", X, Y, psi) for k in range(60)])
    cyl, _ = one_pass(pose)
    T = cylinder_fix(cyl[0], p)[1]
    D = math.hypot(hx, hy)
    ux, uy = -hx / D, -hy / D
    Xf, Yf = X - 0.02 * ux + 0.03 * uy, Y - 0.02 * uy - 0.03 * ux
    with open(tmp_path / "fixes.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["t_detect", "X_v", "Y_v", "R_m2"])
        w.writerow([T, Xf, Yf, 1e-3])
    rows = audit_run(str(tmp_path), p)
    assert len(rows) == 1
    r = rows[0]
    assert r["err_rng_m"] == pytest.approx(0.02, abs=1e-9)
    assert r["err_x_m"] == pytest.approx(0.03, abs=1e-9)
    assert r["D_m"] == pytest.approx(D)
    assert r["n_drop"] == 0 and r["n_false"] == 0 and r["phase"] == "station"
