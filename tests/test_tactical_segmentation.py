"""Figure 3 segmentation on hand-built ping sequences, one test per branch."""

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tactical.segmentation import Segmenter

STEP = math.radians(1.8)


def make(n_min=3, dr=0.25, r_max=8.5, n_init=3, r0=5.0):
    s = Segmenter(dr, r_max, n_min, n_init)
    for j in range(n_init):
        assert s.add(-1.0 + 0.01 * j, 0.0, r0, 0.0) is None
    assert s.initialised and s.r_bar == pytest.approx(r0)
    return s


def feed(s, ranges, start=0):
    """Feed ranges at clockwise bearings; return [(index of closing ping, segment)]."""
    out = []
    for k, r in enumerate(ranges):
        i = start + k
        seg = s.add(0.1 * i, i * STEP, r, 0.0)
        if seg is not None:
            out.append((i, seg))
    return out


def bearings_idx(seg):
    return [round(p[1] / STEP) for p in seg.pings]


def test_init_averages_feasible_pings_only():
    s = Segmenter(0.25, 8.5, 3, 4)
    for r in (4.0, 0.0, 5.0, 9.9, 6.0):  # 0 and 9.9 (> r_max) are infeasible
        assert s.add(0.0, 0.0, r, 0.0) is None
    assert not s.initialised
    assert s.add(0.0, 0.0, 7.0, 0.0) is None
    assert s.initialised
    assert s.r_bar == pytest.approx((4 + 5 + 6 + 7) / 4)


def test_clean_segments_and_old_segment_ends_at_i_minus_n_min():
    s = make()
    closed = feed(s, [5.0] * 6 + [2.0, 2.05, 1.95, 2.0, 2.0] + [5.5] * 6)
    assert len(closed) == 2
    (i1, wall), (i2, cyl) = closed
    # the 2.0 candidate opens at 6 and is confirmed by the n_min-th agreeing
    # return at 9: the old segment ends at i - n_min = 6 (pixels 0..5)
    assert i1 == 9 and bearings_idx(wall) == list(range(6))
    assert wall.next_r_m == pytest.approx((2.0 + 2.05 + 1.95 + 2.0) / 4)
    assert i2 == 11 + 3 and bearings_idx(cyl) == list(range(6, 11))
    assert cyl.ranges == [2.0, 2.05, 1.95, 2.0, 2.0]
    assert cyl.prev_r_m == pytest.approx(5.0) and cyl.next_r_m == pytest.approx(5.5)
    assert cyl.r_mean_m == pytest.approx(sum(cyl.ranges) / 5)
    tail = s.end_pass()
    assert tail.n == 6 and tail.next_r_m is None


def test_running_average_is_the_segment_mean():
    s = make(r0=5.0)
    feed(s, [5.1, 4.9, 5.2, 5.05])
    # the init average counts as one prior value
    assert s.r_bar == pytest.approx((5.0 + 5.1 + 4.9 + 5.2 + 5.05) / 5)


@pytest.mark.parametrize("bad", [0.0, 9.0])
def test_dropout_inside_a_segment_is_replaced_by_r_bar(bad):
    s = make(r0=2.0)
    assert feed(s, [2.0] * 4 + [bad] + [2.0] * 4) == []
    seg = s.end_pass()
    assert seg.n == 9 and seg.n_replaced == 1
    assert seg.pings[4][2] == pytest.approx(2.0) and seg.measured[4] is False
    assert all(seg.measured[i] for i in range(9) if i != 4)


def test_single_false_range_is_absorbed():
    s = make(r0=5.0)
    assert feed(s, [5.0] * 5 + [1.0] + [5.0] * 5) == []
    seg = s.end_pass()
    assert seg.n == 11 and seg.n_absorbed == 1
    assert seg.pings[5][2] == pytest.approx(5.0)  # stored as r_bar, not 1.0
    assert s.false_alarms == 1


@pytest.mark.parametrize("n_min", [2, 3, 5])
def test_n_min_boundary(n_min):
    # opener + (n_min - 1) agreeing returns, then back near r_bar: false alarm
    s = make(n_min=n_min)
    assert feed(s, [5.0] * 4 + [2.0] * n_min + [5.0] * 4) == []
    assert s.end_pass().n == 4 + n_min + 4
    # opener + n_min agreeing returns: a new segment
    s = make(n_min=n_min)
    closed = feed(s, [5.0] * 4 + [2.0] * (n_min + 1) + [5.0] * (n_min + 1))
    assert [seg.n for _, seg in closed] == [4, n_min + 1]


def test_infeasible_return_during_candidate_neither_confirms_nor_refutes():
    # ignored while the candidate is examined: the later 5.0 makes it a false alarm
    s = make(r0=5.0)
    assert feed(s, [5.0] * 3 + [2.0, 2.0, 0.0, 5.0]) == []
    seg = s.end_pass()
    assert seg.n == 7 and seg.n_absorbed == 3
    # ... and a drop-out between agreeing returns does not stop confirmation:
    # the opener plus n_min = 3 measured agreeing returns
    s = make(r0=5.0)
    closed = feed(s, [5.0] * 3 + [2.0, 0.0, 2.1, 1.9] + [2.0] + [5.0] * 4)
    assert [i for i, _ in closed] == [7, 11]
    cyl = closed[1][1]
    assert cyl.n == 5 and cyl.measured == [True, False, True, True, True]
    assert cyl.pings[1][2] == pytest.approx(2.0)       # replaced by r_new at that time
    assert cyl.r_mean_m == pytest.approx((2.0 + 2.1 + 1.9 + 2.0) / 4)


def test_third_range_ends_the_old_segment():
    # 5 m wall, a 2-return candidate at 3 m, then 7 m: near neither average
    s = make(r0=5.0)
    closed = feed(s, [5.0] * 4 + [3.0, 3.0] + [7.0] * 4)
    assert [(i, seg.n) for i, seg in closed] == [(6, 4), (9, 2)]
    assert closed[0][1].next_r_m == pytest.approx(3.0)
    assert closed[1][1].prev_r_m == pytest.approx(5.0)
    assert closed[1][1].next_r_m == pytest.approx(7.0)


def test_segments_at_start_and_end_of_a_sweep_pass():
    s = make(r0=5.0)
    feed(s, [5.0] * 3 + [2.0] * 4 + [2.0, 8.0])  # pass ends inside the 2 m segment with a candidate
    last = s.end_pass()
    assert last.n == 4 + 2 and last.next_r_m is None and last.prev_r_m == pytest.approx(5.0)
    assert last.n_absorbed == 1  # the open 8 m candidate
    # the next pass (reversed) starts with the current r_bar and no neighbour
    closed = feed(s, [2.0] * 3 + [6.0] * 4, start=100)
    assert closed[0][1].n == 3 and closed[0][1].prev_r_m is None
    assert s.end_pass().prev_r_m == pytest.approx(2.0)
    assert s.end_pass() is None  # nothing left


def test_store_max_keeps_counting():
    s = Segmenter(0.25, 8.5, 3, 1, store_max=5)
    s.add(0, 0, 5.0, 0)
    feed(s, [5.0] * 12)
    seg = s.end_pass()
    assert seg.n == 12 and len(seg.pings) == 5


def test_bad_construction():
    with pytest.raises(ValueError, match="dr_m"):
        Segmenter(0.0, 8.5, 3, 3)
    with pytest.raises(ValueError, match="n_min"):
        Segmenter(0.2, 8.5, 0, 3)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.one_of(st.just(0.0), st.floats(0.1, 10.0)), min_size=1, max_size=120),
       st.integers(1, 5))
def test_every_pixel_lands_in_exactly_one_segment(ranges, n_min):
    s = make(n_min=n_min)
    closed = [seg for _, seg in feed(s, ranges)]
    tail = s.end_pass()
    if tail is not None:
        closed.append(tail)
    times = [p[0] for seg in closed for p in seg.pings]
    assert times == sorted(times) and len(times) == len(ranges) == sum(seg.n for seg in closed)
    for seg in closed:
        for (t, b, r, psi), m in zip(seg.pings, seg.measured):
            assert 0.0 < r <= 8.5
