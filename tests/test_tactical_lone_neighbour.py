"""Figure 4's "in front of its neighbours" against a lone false range
(tactical/segmentation.py, ``TacticalParams.neighbour_min_pixels``).

sparse_sonar env_034 (seed 7, N = 40, at 8c0349a): the sonar saw the
cylinder (11 pixels at 1.48 m) but a false range of 1.245 m on the pixel
just before it became a one-pixel segment of its own, the cylinder's
"previous neighbour", nearer than the cylinder: refused as
``behind_neighbour``, no fix for 28.9 s, ``target_lost``. The pings below
are that pass (sonar.csv, 80.0-83.6 s; ranges in m, bearings 1.8 deg apart),
typed in by hand, with a synthetic mirror image and a real two-pixel
obstacle in front for the unaffected case.
"""

from __future__ import annotations

import dataclasses
import math

import pytest

from tactical.cylinder import classify
from tactical.params import TacticalParams
from tactical.segmentation import Segmenter

pytestmark = pytest.mark.timeout(60)

PSI = math.radians(162.7)                       # the vehicle's heading, held during the pass
STEP = math.radians(-1.8)                       # head step between pings (the pass went clockwise)
WALL_BEFORE = [4.834, 4.959, 5.064, 5.191]
FALSE_RANGE = 1.245                              # nearer than any point of the cylinder (1.477 m)
CYLINDER = [1.680, 1.575, 1.529, 1.477, 1.478, 1.484, 1.498, 1.489, 1.533, 1.564, 1.649]
WALL_AFTER = [4.831, 4.765, 4.629, 4.577, 4.533, 4.482, 4.432]


def run_pass(ranges, p):
    """Feed one pass to a Segmenter built from ``p``; the closed segments with their verdicts."""
    seg = Segmenter.from_params(p)
    for k in range(p.n_init):                   # Figure 3's fixed-bearing start on the wall
        seg.add(70.0 + 0.2 * k, -1.87, 4.8, PSI)
    out = []
    for i, r in enumerate(ranges):
        s = seg.add(80.0 + 0.2 * i, -1.869 + STEP * i, r, PSI)
        if s is not None:
            out.append(s)
    s = seg.end_pass()
    if s is not None:
        out.append(s)
    return [(s, classify(s, p.n_cyl_min, p.n_max, p.front_margin_m, p.centre_margin_m, p)) for s in out]


def cylinder_verdict(ranges, p):
    (s, verdict), = [(s, v) for s, v in run_pass(ranges, p) if 10 <= s.n <= 12]
    return s, verdict


def test_env_034_pass_the_false_range_is_no_neighbour():
    p = TacticalParams()
    assert p.neighbour_min_pixels == 2
    s, verdict = cylinder_verdict(WALL_BEFORE + [FALSE_RANGE] + CYLINDER + WALL_AFTER, p)
    assert verdict == "cylinder"
    assert s.n == 11
    # the neighbours are the walls on both sides, not the lone 1.245 m return
    assert s.prev_r_m > 4.8 and s.next_r_m > 4.4


def test_env_034_pass_with_every_segment_a_neighbour_is_the_old_refusal():
    p = dataclasses.replace(TacticalParams(), neighbour_min_pixels=1)
    s, verdict = cylinder_verdict(WALL_BEFORE + [FALSE_RANGE] + CYLINDER + WALL_AFTER, p)
    assert verdict == "behind_neighbour"
    assert s.prev_r_m == pytest.approx(FALSE_RANGE)


def test_a_false_range_just_after_the_cylinder_is_no_neighbour_either():
    # 0.9 m: more than dr_m (0.35 m) from the cylinder's mean, so it opens a
    # candidate of its own (1.245 m would have joined the cylinder's segment)
    false_after = 0.9
    ranges = WALL_BEFORE + CYLINDER + [false_after] + WALL_AFTER
    s, verdict = cylinder_verdict(ranges, TacticalParams())
    assert verdict == "cylinder" and s.next_r_m == pytest.approx(WALL_AFTER[0])
    old = dataclasses.replace(TacticalParams(), neighbour_min_pixels=1)
    s, verdict = cylinder_verdict(ranges, old)
    assert verdict == "behind_neighbour" and s.next_r_m == pytest.approx(false_after)


def test_a_two_pixel_surface_in_front_still_refuses():
    """Two agreeing nearer returns are a surface (e.g. a wall corner in
    front): the front test still refuses the segment behind it."""
    near = [1.20, 1.21, 1.22, 1.23]             # n_min = 3 agreeing after the opener: its own segment
    s, verdict = cylinder_verdict(WALL_BEFORE + near + CYLINDER + WALL_AFTER, TacticalParams())
    assert verdict == "behind_neighbour" and s.prev_r_m == pytest.approx(1.215, abs=1e-9)


def test_clean_pass_unaffected():
    for k in (1, 2):
        p = dataclasses.replace(TacticalParams(), neighbour_min_pixels=k)
        s, verdict = cylinder_verdict(WALL_BEFORE + CYLINDER + WALL_AFTER, p)
        assert verdict == "cylinder"
        assert s.prev_r_m > 4.8 and s.next_r_m > 4.4


def test_neighbour_min_pixels_must_be_positive():
    from tactical.errors import TacticalParamError
    with pytest.raises(TacticalParamError, match="neighbour_min_pixels"):
        TacticalParams(neighbour_min_pixels=0)
