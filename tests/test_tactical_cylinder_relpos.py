"""Figure 4 cylinder test, eqs 19-20 (fix) and eq 21 (scan direction)."""

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from common.angles import wrap_pi
from tactical.cylinder import central_range, classify
from tactical.params import TacticalParams, load_sonar_mount
from tactical.errors import TacticalParamError
from tactical.relpos import scan_direction, segment_centre, vehicle_position
from tactical.segmentation import Segment

STEP = math.radians(1.8)
R_CYL = 0.25


def seg_of(ranges, prev_r=6.0, next_r=6.0, b0=0.0, psi=0.0, measured=None):
    s = Segment()
    s.pings = [(0.1 * i, b0 + i * STEP, r, psi) for i, r in enumerate(ranges)]
    s.measured = list(measured) if measured is not None else [True] * len(ranges)
    s.n = len(ranges)
    s.prev_r_m, s.next_r_m = prev_r, next_r
    s.r_mean_m = sum(ranges) / len(ranges)
    return s


def cls(seg, n_cyl_min=3, n_max=10, front=0.5, centre=0.0):
    return classify(seg, n_cyl_min, n_max, front, centre)


def circle_ranges(d, n, step=STEP):
    """Ranges from a point at distance d from a circle of radius R_CYL at
    bearings symmetric about the centre direction (exact geometry)."""
    out = []
    for i in range(n):
        a = (i - (n - 1) / 2) * step
        disc = R_CYL ** 2 - (d * math.sin(a)) ** 2
        assert disc >= 0
        out.append(d * math.cos(a) - math.sqrt(disc))
    return out


def test_cylinder_segment_passes():
    rs = circle_ranges(3.0, 5)
    assert rs[2] == pytest.approx(2.75)
    assert cls(seg_of(rs, prev_r=5.8, next_r=6.3)) == "cylinder"


def test_wall_segment_is_too_many():
    # a wall seen square on: 15 pixels at D / cos(a), centre closest
    rs = [4.0 / math.cos((i - 7) * STEP) for i in range(15)]
    assert cls(seg_of(rs, prev_r=5.0, next_r=5.0)) == "too_many"


def test_noise_blob_on_a_wall_is_not_in_front():
    # a short bump on a 5 m wall: convex and small, but not in front of the
    # wall pieces on either side
    rs = [5.0, 4.92, 4.85, 4.9, 5.0]
    assert cls(seg_of(rs, prev_r=5.05, next_r=5.02)) == "behind_neighbour"


def test_count_bounds_are_inclusive():
    assert cls(seg_of(circle_ranges(3.0, 3))) == "cylinder"
    assert cls(seg_of([3.0, 2.9])) == "too_few"
    rs = circle_ranges(1.3, 10)
    assert cls(seg_of(rs)) == "cylinder"
    assert cls(seg_of(circle_ranges(1.3, 11))) == "too_many"


def test_needs_both_neighbours():
    rs = circle_ranges(3.0, 5)
    assert cls(seg_of(rs, prev_r=None)) == "no_neighbour"
    assert cls(seg_of(rs, next_r=None)) == "no_neighbour"
    assert cls(seg_of(rs, prev_r=3.1)) == "behind_neighbour"  # 0.35 m < front margin 0.5 m


def test_centre_must_be_closer_than_both_edges():
    assert cls(seg_of([2.8, 2.9, 3.0, 2.9, 2.8])) == "not_convex"          # concave
    assert cls(seg_of([2.6, 2.7, 2.8, 2.9, 3.0])) == "not_convex"          # oblique line
    assert cls(seg_of([2.9, 2.8, 2.75, 2.8, 2.9]), centre=0.2) == "not_convex"
    # replaced edge pixels are skipped: the measured edges decide
    rs = [2.7, 2.9, 2.75, 2.9, 2.7]
    assert cls(seg_of(rs)) == "not_convex"
    assert cls(seg_of(rs, measured=[False, True, True, True, False])) == "cylinder"


def test_central_range_odd_and_even():
    assert central_range([3.0, 2.0, 4.0]) == 2.0
    assert central_range([3.0, 2.0, 2.5, 4.0]) == 2.25
    with pytest.raises(ValueError):
        central_range([])


# ---------------------------------------------------------------- eqs 19, 20
def test_fix_hand_cases():
    # heading 0, beam dead ahead: sonar 0.5 m ahead, cylinder centre at R + r
    assert vehicle_position(2.0, 0.0, 0.0, 0.5, 0.0, 0.25) == pytest.approx((-2.75, 0.0))
    # heading 90 deg (towards +Y), beam ahead: vehicle south of the cylinder
    assert vehicle_position(2.0, 0.0, math.pi / 2, 0.5, 0.0, 0.25) == pytest.approx((0.0, -2.75))
    # heading 0, beam to starboard (+90 deg): nav direction +Y; sonar at (x_s, y_s) = (0.5, 0.2)
    # vehicle (X, Y): sonar at (X + 0.5, Y + 0.2); cylinder at sonar + (0, 2.25) = origin
    assert vehicle_position(2.0, math.pi / 2, 0.0, 0.5, 0.2, 0.25) == pytest.approx((-0.5, -2.45))
    # heading 180 deg, beam 45 deg to port: nav direction 135 deg
    X, Y = vehicle_position(1.0, -math.pi / 4, math.pi, 0.0, 0.0, 0.25)
    assert (X, Y) == pytest.approx((1.25 * math.sqrt(0.5), -1.25 * math.sqrt(0.5)))


poses = st.tuples(st.floats(-2.9, 2.9), st.floats(-2.9, 2.9), st.floats(-math.pi, math.pi),
                  st.floats(-0.5, 1.0), st.floats(-0.3, 0.3))


@settings(max_examples=200, deadline=None)
@given(poses)
def test_fix_inverts_true_range_and_bearing(pose):
    X, Y, psi, xs, ys = pose
    sx = X + xs * math.cos(psi) - ys * math.sin(psi)
    sy = Y + xs * math.sin(psi) + ys * math.cos(psi)
    d = math.hypot(sx, sy)
    if d < R_CYL + 0.05:
        return
    R = d - R_CYL                                   # range to the surface
    psi_s = wrap_pi(math.atan2(-sy, -sx) - psi)     # body bearing to the centre
    assert vehicle_position(R, psi_s, psi, xs, ys, R_CYL) == pytest.approx((X, Y), abs=1e-9)
    # eq 21 gives the same bearing from the (true) position
    assert wrap_pi(scan_direction(X, Y, psi, xs, ys) - psi_s) == pytest.approx(0.0, abs=1e-9)


# ---------------------------------------------------------------- eq 21
def test_scan_direction_hand_cases():
    # vehicle west of the cylinder, heading 0: cylinder dead ahead
    assert scan_direction(-3.0, 0.0, 0.0, 0.5, 0.0) == pytest.approx(0.0)
    # heading 90 deg at (3, 0): sonar at (3, 0.5); direction to origin atan2(-0.5, -3)
    exp = math.atan2(-0.5, -3.0) - math.pi / 2 + 2 * math.pi   # wrapped into (-pi, pi]
    assert -math.pi < exp <= math.pi
    assert scan_direction(3.0, 0.0, math.pi / 2, 0.5, 0.0) == pytest.approx(exp)
    # the y_s term (the printed eq 21 misprint): heading 90 deg, sonar offset to
    # starboard (y_s = 0.4): nav offset h(psi)(0, 0.4) = (-0.4, 0), so the head
    # sits at (-0.4, -2) for a vehicle at (0, -2): bearing atan2(2, 0.4) - 90 deg
    exp = math.atan2(2.0, 0.4) - math.pi / 2
    assert scan_direction(0.0, -2.0, math.pi / 2, 0.0, 0.4) == pytest.approx(exp)
    # behind the vehicle: result wrapped to (-pi, pi]
    assert scan_direction(3.0, 0.0, 0.0, 0.5, 0.0) == pytest.approx(math.pi)


def test_wrap_pi():
    assert wrap_pi(math.pi) == pytest.approx(math.pi)
    assert wrap_pi(-math.pi) == pytest.approx(math.pi)
    assert wrap_pi(3 * math.pi / 2) == pytest.approx(-math.pi / 2)
    assert wrap_pi(-7.0) == pytest.approx(-7.0 + 2 * math.pi)


# ---------------------------------------------------------------- segment centre
def test_segment_centre_odd_even_and_edges():
    s = seg_of([3.0, 2.9, 2.8, 2.9, 3.0], b0=0.1, psi=0.2)
    T, R, b, psi = segment_centre(s, bearing_from_edges=False)
    assert (T, R, b, psi) == pytest.approx((0.2, 2.8, 0.1 + 2 * STEP, 0.2))
    s = seg_of([3.0, 2.8, 2.8, 3.0], b0=0.1, psi=0.2)
    T, R, b, psi = segment_centre(s, bearing_from_edges=False)
    assert (T, R, b) == pytest.approx((0.15, 2.8, 0.1 + 1.5 * STEP))
    # edges: the mean of the first and last nav-frame directions, referred to psi(T)
    s = seg_of([3.0, 2.8, 2.8, 3.0], b0=0.1, psi=0.2)
    s.pings[0] = (0.0, 0.1, 3.0, 0.18)       # the vehicle turned during the segment
    T, R, b, psi = segment_centre(s, bearing_from_edges=True)
    exp_mid = 0.5 * ((0.18 + 0.1) + (0.2 + 0.1 + 3 * STEP))
    assert b == pytest.approx(exp_mid - 0.2)
    # across the +-pi seam
    s = seg_of([3.0, 2.8, 3.0], b0=math.pi - STEP)
    s.pings[2] = (0.2, -math.pi + STEP, 3.0, 0.0)
    assert segment_centre(s)[2] == pytest.approx(math.pi)


# ---------------------------------------------------------------- params
def test_params_read_the_sonar_mount_and_validate(tmp_path):
    p = TacticalParams()
    assert (p.x_s_m, p.y_s_m) == load_sonar_mount()
    with pytest.raises(TacticalParamError, match="head_step_rad"):
        TacticalParams(head_step_rad=math.radians(1.0))
    with pytest.raises(TacticalParamError, match="n_min"):
        TacticalParams(n_min=0)
    with pytest.raises(ValueError, match="dr_m"):
        TacticalParams(dr_m=float("nan"))
    bad = tmp_path / "v.toml"
    bad.write_text("[sonar_mount]\nx_s_m = 'a'\ny_s_m = 0.0\n")
    with pytest.raises(TacticalParamError, match="x_s"):
        load_sonar_mount(bad)
