"""The cylinder test from the range (TacticalParams.cylinder_test = "range")
at the shortest and the longest ranges of the envelope, with hand-built
pings: single rays cast against the paper's tank by sim.sonar.ray_range
(independent code) from a vehicle held still (or turning at a known rate),
the head stepping 1.8 deg per ping across the cylinder.

Envelope: centre of mass at least 1.2 m from the cylinder's centre and
0.35 m inside the walls (head inside too), any heading; head 0.5 m ahead."""

import math

import pytest

from common.angles import wrap_pi
from sim.sonar import ray_range
from tactical.cylinder import apparent_width, classify, count_bounds, nav_step
from tactical.params import TacticalParams
from tactical.relpos import segment_centre, vehicle_position
from tactical.segmentation import Segmenter

WALLS = (-3.04, 2.96, -3.0, 3.0)
R_CYL = 0.25
STEP = math.radians(1.8)


def scan(pose, half_width_rad, yaw_per_ping=0.0, p=None, r_cyl=R_CYL):
    """Segments of one sweep pass across the cylinder from ``pose``.

    The head starts at the predicted bearing minus half_width and steps
    clockwise; the vehicle's heading changes by yaw_per_ping between pings
    (each ping carries its own heading). Returns (segments, pings)."""
    p = p or TacticalParams()
    X, Y, psi0 = pose
    seg = Segmenter.from_params(p)
    sx0, sy0 = X + 0.5 * math.cos(psi0), Y + 0.5 * math.sin(psi0)
    for k in range(p.n_init):          # initial average at a fixed bearing off the cylinder
        seg.add(-1.0 + 0.1 * k, 0.0, ray_range(sx0, sy0, psi0 + math.pi / 2, WALLS, r_cyl), psi0)
    seg.end_pass()
    b_cyl = wrap_pi(math.atan2(-sy0, -sx0) - psi0)
    out, pings = [], []
    n = int(round(2 * half_width_rad / STEP)) + 1
    b = b_cyl - half_width_rad
    for k in range(n):
        psi = psi0 + k * yaw_per_ping
        sx, sy = X + 0.5 * math.cos(psi), Y + 0.5 * math.sin(psi)
        # the body bearing that points the beam where the head would with no yaw
        bk = wrap_pi(b + k * STEP)
        r = ray_range(sx, sy, psi + bk, WALLS, r_cyl)
        pings.append((0.1 * k, bk, r, psi))
        s = seg.add(0.1 * k, bk, r, psi)
        if s is not None:
            out.append(s)
    s = seg.end_pass()
    if s is not None:
        out.append(s)
    return out, pings


def verdicts(segs, p):
    return [classify(s, p.n_cyl_min, p.n_max, p.front_margin_m, p.centre_margin_m, p) for s in segs]


def test_apparent_width_and_bounds_closed_form():
    # 2 asin(0.25 / 0.7) = 41.85 deg: 23.2 head steps of 1.8 deg, facing from 1.2 m
    assert math.degrees(apparent_width(0.7, 0.25)) == pytest.approx(41.85, abs=0.01)
    assert apparent_width(0.7, 0.25, STEP) == pytest.approx(2 * math.asin(0.25 / 0.7) + STEP)
    assert apparent_width(0.2, 0.25) == pytest.approx(math.pi)      # head inside the radius
    p = TacticalParams()
    # R_c = 0.45 m: width 41.85 + 1.8 deg = 24.25 steps -> [floor(12.1), ceil(48.5) + 2]
    assert count_bounds(0.45, STEP, p) == (12, 51)
    # far: R_c = 3.95 m (D = 4.2 m): 6.82 + 1.8 deg = 4.79 steps -> [max(3, 2), ceil(9.58) + 2]
    assert count_bounds(3.95, STEP, p) == (3, 12)


def test_fixed_test_is_the_papers():
    p = TacticalParams(cylinder_test="fixed")
    segs, _ = scan((1.2, 0.0, math.pi), math.radians(45), p=p)
    # facing the cylinder from 1.2 m: more than n_max = 10 pixels, rejected
    assert "cylinder" not in verdicts(segs, p)
    assert "too_many" in verdicts(segs, p)


@pytest.mark.parametrize("pose", [
    (1.2, 0.0, math.pi),                                   # shortest: facing the cylinder from 1.2 m (D = 0.7 m)
    (0.0, -1.2, math.pi / 2),
    (-0.85, 0.85, -math.pi / 4),
    (2.61, 2.65, math.atan2(2.65, 2.61)),                  # longest: corner, facing away (D = 4.2 m)
    (-2.69, -2.65, math.atan2(-2.65, -2.69)),
    (2.61, -2.65, math.pi / 2 + 0.3),                      # corner, side-on
])
def test_range_test_finds_the_cylinder_at_the_envelope_extremes(pose):
    p = TacticalParams()
    X, Y, psi = pose
    sx, sy = X + 0.5 * math.cos(psi), Y + 0.5 * math.sin(psi)
    D = math.hypot(sx, sy)
    width = 2 * math.asin(R_CYL / D)
    half = 0.5 * width + p.sector_edge_pixels * STEP + math.radians(5)
    segs, pings = scan(pose, max(half, math.radians(35)), p=p)
    v = verdicts(segs, p)
    assert v.count("cylinder") == 1, (v, segs)
    cyl = segs[v.index("cylinder")]
    # feasible range window: every ping of the pass returned a range within r_max
    assert all(0.0 < q[2] <= p.r_max_m for q in pings)
    # segmentation band: the cylinder is one segment, its edges within dr of its mean
    assert max(abs(r - cyl.r_mean_m) for r in cyl.ranges) <= p.dr_m
    # front margin: both neighbours are far behind it (the walls are > 2.7 m behind)
    rc = cyl.ranges[len(cyl.ranges) // 2]
    assert cyl.prev_r_m - rc > p.front_margin_m and cyl.next_r_m - rc > p.front_margin_m
    # its pixel count is the closed form's within one pixel per edge
    n_exp = (width + 0.0) / STEP
    assert abs(cyl.n - n_exp) <= 2.5
    # and the fix of eqs 19-20 from it is the true position within 3 cm
    T, R, psi_s, psi_T = segment_centre(cyl, p.bearing_from_edges)
    Xf, Yf = vehicle_position(R, psi_s, psi_T, p.x_s_m, p.y_s_m, p.r_cyl_m)
    assert math.hypot(Xf - X, Yf - Y) < 0.03


@pytest.mark.parametrize("yaw_deg_per_ping", [-0.9, 0.9])
def test_range_test_holds_while_the_vehicle_turns(yaw_deg_per_ping):
    """Turning at 9 deg/s while the head steps 1.8 deg per ping: the nav-frame
    step is 0.9 or 2.7 deg, the cylinder 46 or 15 pixels; the test follows."""
    p = TacticalParams()
    pose = (1.2, 0.0, math.pi)
    yaw = math.radians(yaw_deg_per_ping)
    X, Y, psi0 = pose
    # pings so that the nav-frame beam direction steps by STEP + yaw
    seg = Segmenter.from_params(p)
    for k in range(p.n_init):
        seg.add(-1.0 + 0.1 * k, 0.0, ray_range(X + 0.5 * math.cos(psi0), 0.5 * math.sin(psi0), psi0 + 1.5,
                                               WALLS, R_CYL), psi0)
    seg.end_pass()
    out = []
    a0 = math.pi - math.radians(40)           # nav direction of the first beam (the cylinder at pi)
    step_nav = STEP + yaw
    n = int(round(math.radians(80) / step_nav)) + 1
    for k in range(n):
        psi = psi0 + k * yaw
        sx, sy = X + 0.5 * math.cos(psi), Y + 0.5 * math.sin(psi)
        a = a0 + k * step_nav
        s = seg.add(0.1 * k, wrap_pi(a - psi), ray_range(sx, sy, a, WALLS, R_CYL), wrap_pi(psi))
        if s is not None:
            out.append(s)
    s = seg.end_pass()
    if s is not None:
        out.append(s)
    v = verdicts(out, p)
    assert v.count("cylinder") == 1, v
    cyl = out[v.index("cylinder")]
    assert nav_step(cyl, STEP) == pytest.approx(abs(step_nav), rel=1e-6)
    # the paper's fixed count (at most 10) rejects it either way
    pf = TacticalParams(cylinder_test="fixed")
    assert verdicts([cyl], pf) == ["too_many"]


def _blob(n, r_centre, rise=0.1):
    """A convex segment of n pixels: centre at r_centre, edges rise m further."""
    from tactical.segmentation import Segment
    seg = Segment()
    h = (n - 1) / 2
    for k in range(n):
        seg.pings.append((0.1 * k, STEP * (k - h), r_centre + rise * ((k - h) / h) ** 2, 0.0))
        seg.measured.append(True)
    seg.n = n
    seg.prev_r_m = seg.next_r_m = r_centre + 3.0
    return seg


def test_a_segment_whose_size_does_not_fit_its_range_is_rejected():
    p = TacticalParams()
    # at 3.95 m a cylinder spans about 5 pixels (bounds 3..12): 13 is too many
    assert verdicts([_blob(13, 3.95)], p) == ["too_many"]
    assert verdicts([_blob(7, 3.95)], p) == ["cylinder"]
    # at 0.45 m it spans about 24 (bounds 12..51): 7 is too few
    assert verdicts([_blob(7, 0.45)], p) == ["too_few"]
    assert verdicts([_blob(23, 0.45)], p) == ["cylinder"]
    # the paper's fixed bounds (3..10) judge both by count alone
    pf = TacticalParams(cylinder_test="fixed")
    assert verdicts([_blob(7, 0.45), _blob(23, 0.45)], pf) == ["cylinder", "too_many"]


def test_beam_first_return_matches_a_dense_ray_fan():
    from sim.sonar import beam_range, ray_offsets
    from tactical.relpos import beam_first_return
    offs = ray_offsets(STEP, 201)
    for hx, hy, a in [(1.0, 0.3, math.pi), (-2.2, 1.4, -0.6), (0.5, -0.6, 2.3), (2.9, 2.5, -2.4)]:
        for da in [0.0, 0.05, 0.2, 0.3, -0.25]:
            th = math.atan2(-hy, -hx) + da
            got = beam_first_return(hx, hy, th, 0.5 * STEP, R_CYL)
            want = beam_range(hx, hy, th, offs, (-50, 50, -50, 50), R_CYL, 100.0)
            if got is None:
                assert want > 40.0            # the fan missed the cylinder: the far "walls"
            else:
                assert got == pytest.approx(want, abs=1e-4)


def _noisy_pass(rng, pose, vel, noise, p):
    """One +-35 deg pass across the cylinder from a moving vehicle, 5-ray beam."""
    from sim.sonar import beam_range, ray_offsets
    offs = ray_offsets(STEP, 5)
    X, Y, psi = pose
    seg = Segmenter.from_params(p)
    hx, hy = X + 0.5 * math.cos(psi), Y + 0.5 * math.sin(psi)
    for k in range(p.n_init):
        seg.add(-1 + 0.1 * k, 0.0, beam_range(hx, hy, psi, offs, WALLS, R_CYL, 10.0), psi)
    seg.end_pass()
    b0 = wrap_pi(math.atan2(-hy, -hx) - psi) - math.radians(35) + rng.uniform(0.0, STEP)
    segs = []
    for k in range(40):
        t = 0.1 * k
        Xk, Yk = X + vel[0] * (t - 2.0), Y + vel[1] * (t - 2.0)
        hx, hy = Xk + 0.5 * math.cos(psi), Yk + 0.5 * math.sin(psi)
        b = wrap_pi(b0 + k * STEP)
        r = beam_range(hx, hy, psi + b, offs, WALLS, R_CYL, 10.0)
        if noise:
            u = rng.random()
            r = 0.0 if u < 0.10 else rng.uniform(0.0, 10.0) if u < 0.15 else r + rng.gauss(0.0, noise)
        s = seg.add(t, b, r, psi)
        if s is not None:
            segs.append(s)
    s = seg.end_pass()
    if s is not None:
        segs.append(s)
    return [s for s in segs if verdicts([s], p) == ["cylinder"]]


@pytest.mark.parametrize("noise", [0.0, 0.05])
def test_the_fit_of_every_pixel_beats_the_central_ping(noise):
    """Fixes from a moving vehicle (0.2, 0.1 m/s) over the envelope: the
    least-squares fit of every pixel (fix_method = "fit") against the
    paper's central ping (eqs 19-20), on the same hand-built passes."""
    import random
    from tactical.relpos import fit_position
    p = TacticalParams()
    rng = random.Random(7)
    vel = (0.2, 0.1)
    e_c, e_f = [], []
    while len(e_c) < 120:
        X, Y = rng.uniform(-2.6, 2.6), rng.uniform(-2.6, 2.6)
        if math.hypot(X, Y) < 1.2:
            continue
        psi = rng.uniform(-math.pi, math.pi)
        for s in _noisy_pass(rng, (X, Y, psi), vel, noise, p):
            T, R, ps, pT = segment_centre(s, True)
            Xc, Yc = vehicle_position(R, ps, pT, p.x_s_m, p.y_s_m, p.r_cyl_m)
            Xt, Yt = X + vel[0] * (T - 2.0), Y + vel[1] * (T - 2.0)
            if math.hypot(Xc - Xt, Yc - Yt) > 1.0:
                continue                     # a false cylinder: the fix gate's business
            f = fit_position(s, T, Xc, Yc, vel, p.x_s_m, p.y_s_m, p.r_cyl_m, p.beam_width_rad)
            e_c.append(math.hypot(Xc - Xt, Yc - Yt))
            e_f.append(math.hypot(f[0] - Xt, f[1] - Yt) if f else e_c[-1])
    e_c.sort()
    e_f.sort()
    med = lambda e: e[len(e) // 2]          # noqa: E731
    if noise == 0.0:
        assert e_f[-1] < 1e-3 and med(e_c) > 0.005      # exact without noise; the central ping is not
    else:
        assert med(e_f) < 0.8 * med(e_c) and e_f[int(0.95 * len(e_f))] < e_c[int(0.95 * len(e_c))]


def test_half_a_cylinder_is_not_a_cylinder():
    """The second half of a cylinder at 2.2 m, from its nearest pixel to its
    edge (a pass that ended in the middle of it): four pixels, the nearest at
    an end. The count fits (3..17 at that range) but its bearing would be off
    by a quarter of its width."""
    p = TacticalParams()
    X, Y, psi = 2.45, 0.0, math.pi
    sx, sy = X + 0.5 * math.cos(psi), 0.0
    from tactical.segmentation import Segment
    seg = Segment()
    for k in range(4):
        a = math.pi + STEP * k                # from the centre line outwards
        seg.pings.append((0.1 * k, wrap_pi(a - psi), ray_range(sx, sy, a, WALLS, R_CYL), psi))
        seg.measured.append(True)
    seg.n = 4
    seg.prev_r_m = seg.next_r_m = 5.0
    assert seg.ranges[0] == min(seg.ranges)
    assert verdicts([seg], p) == ["not_convex"]
