"""Figure 4's "range" test compiled (tactical/_fit.c ``classify``) against
its Python lines (`tactical.cylinder._classify_python`): the same reason on
random segments built about every branch (the count bounds, the neighbours,
the convex end test, the edge means, near-ties of each comparison), and
NotImplemented where the Python lines must run."""

from __future__ import annotations

import dataclasses
import math
import random

import pytest

from tactical import compiled
from tactical import cylinder
from tactical.params import TacticalParams
from tactical.segmentation import Segment

from compiled_helpers import assert_no_objects_left

CLASSIFY = compiled.classify

pytestmark = pytest.mark.skipif(CLASSIFY is None, reason="tactical/_fit.c is not in use here")

P = TacticalParams()


def random_segment(rng, p):
    """A closed segment: a cylinder-like bump of about the expected count at a
    random range, or a wall-like run, with replaced pixels, neighbours near
    and far, a vehicle turning or not."""
    seg = Segment()
    R = rng.choice([0.3, 0.8, 1.5, 2.5, 4.0, rng.uniform(0.2, 6.0)])
    step = p.head_step_rad * rng.choice([1.0, 1.0, 0.2, 1.7, -1.0])
    D = R + p.r_cyl_m
    n_exp = (2.0 * math.asin(p.r_cyl_m / D) + p.beam_width_rad) / abs(p.head_step_rad)
    n = max(1, int(n_exp * rng.choice([0.3, 0.7, 1.0, 1.0, 1.2, 1.6, 3.0]) + rng.randint(-2, 2)))
    stored = n if rng.random() < 0.9 else max(1, n - rng.randint(1, 3))
    if rng.random() < 0.05:
        stored = 0
    shape = rng.choice(["bump", "flat", "slope", "end_near", "noisy"])
    psi = rng.uniform(-3.0, 3.0)
    b = rng.uniform(-1.0, 1.0)
    for i in range(stored):
        x = (i - (stored - 1) / 2.0) / max(1.0, stored / 2.0)
        if shape == "bump":
            r = R + 0.6 * p.r_cyl_m * x * x
        elif shape == "flat":
            r = R
        elif shape == "slope":
            r = R + 0.1 * x
        elif shape == "end_near":
            r = R + 0.05 * (1.0 - abs(x)) - (0.08 if i == 0 else 0.0)
        else:
            r = R + rng.gauss(0.0, 0.02)
        r = round(r, rng.choice([3, 6, 12]))            # ties among the ranges
        seg.pings.append((0.1 * i, math.remainder(b + i * step, 2.0 * math.pi), r, psi))
        seg.measured.append(rng.random() > 0.15)
        psi += rng.choice([0.0, 0.0, 0.001, -0.02])
    if rng.random() < 0.05:
        seg.measured = seg.measured[:max(0, stored - 2)]       # zip stops at the shorter
    seg.n = n if rng.random() < 0.95 else stored + rng.randint(0, 5)
    seg.prev_r_m = None if rng.random() < 0.05 else R + rng.choice([0.0, 0.05, 0.1, 0.5, 1.0, -0.2])
    seg.next_r_m = None if rng.random() < 0.05 else R + rng.choice([0.0, 0.05, 0.1, 0.5, 1.0, -0.2])
    return seg


PARAMS = [P,
          dataclasses.replace(P, convex_end_sigmas=2.0, convex_tol_m=0.01, cyl_count_slack=0),
          dataclasses.replace(P, cyl_count_tol_lo=0.5, cyl_count_tol_hi=0.1, n_cyl_min=1,
                              front_margin_m=0.0, centre_margin_m=0.0)]


@pytest.mark.parametrize("case", range(len(PARAMS)))
def test_classify_is_the_python_one(case):
    """30 000 random segments a parameter set: the compiled reason is the
    Python lines'; every reason is reached."""
    p = PARAMS[case]
    rng = random.Random(40 + case)
    seen = {}
    for k in range(30000):
        seg = random_segment(rng, p)
        noise = rng.choice([0.0, 0.01, 0.05, 0.2])
        args = (seg, p.n_cyl_min, p.n_max, p.front_margin_m, p.centre_margin_m, p, noise)
        want = cylinder._classify_python(*args)
        got = CLASSIFY(*args)
        assert got == want, (k, got, want)
        assert cylinder.classify(*args) == want
        seen[want] = seen.get(want, 0) + 1
    assert set(seen) == set(cylinder.REASONS), seen


def test_classify_near_ties():
    """Each comparison at its tie and one ulp either way: the neighbours'
    margin, the centre's margin against the edge means, the convex end test
    against the median, the count bounds at n_lo and n_hi."""
    p = P
    rng = random.Random(7)
    checked = 0
    for _ in range(3000):
        seg = random_segment(rng, p)
        if not seg.pings or seg.prev_r_m is None or seg.next_r_m is None:
            continue
        n = seg.n
        if n > len(seg.pings):
            continue
        h = n // 2
        rc = seg.pings[h][2] if n % 2 else 0.5 * (seg.pings[h - 1][2] + seg.pings[h][2])
        for target in ("prev", "next", "end", "noise"):
            for d in (-1, 0, 1):
                s = Segment()
                s.pings, s.measured, s.n = list(seg.pings), list(seg.measured), seg.n
                s.prev_r_m, s.next_r_m = seg.prev_r_m, seg.next_r_m
                noise = 0.01
                if target == "prev":
                    v = rc + p.front_margin_m
                    s.prev_r_m = v if d == 0 else math.nextafter(v, d * math.inf)
                elif target == "next":
                    v = rc + p.front_margin_m
                    s.next_r_m = v if d == 0 else math.nextafter(v, d * math.inf)
                elif target == "noise":
                    meas = [q[2] for q, m in zip(s.pings, s.measured) if m]
                    if len(meas) < 4 or p.convex_end_sigmas == 0.0:
                        continue
                    import statistics
                    gap = statistics.median(meas) - min(meas)
                    noise = max(0.0, gap / p.convex_end_sigmas)
                    noise = noise if d == 0 else math.nextafter(noise, d * math.inf)
                else:
                    # the first measured pixel's range set to the centre's plus the margin
                    idx = next((i for i, m in enumerate(s.measured) if m), None)
                    if idx is None:
                        continue
                    v = rc + (p.centre_margin_m - p.convex_tol_m)
                    v = v if d == 0 else math.nextafter(v, d * math.inf)
                    q = s.pings[idx]
                    s.pings[idx] = (q[0], q[1], v, q[3])
                args = (s, p.n_cyl_min, p.n_max, p.front_margin_m, p.centre_margin_m, p, noise)
                assert CLASSIFY(*args) == cylinder._classify_python(*args)
                checked += 1
    assert checked > 3000


def test_classify_declines_what_the_python_lines_take():
    """Another test, ints where floats are usual, a ping that is a list, a
    flag that is not a bool, a NaN range, no parameters: NotImplemented."""
    rng = random.Random(3)
    while True:                 # a segment that reaches the measured flags' tests
        seg = random_segment(rng, P)
        seg.prev_r_m = seg.next_r_m = 100.0
        base = (seg, P.n_cyl_min, P.n_max, P.front_margin_m, P.centre_margin_m, P, 0.01)
        if seg.pings and cylinder._classify_python(*base) in ("cylinder", "not_convex"):
            break
    assert CLASSIFY(*base) is not NotImplemented
    assert CLASSIFY(seg, 3, 10, 0.1, 0.02, dataclasses.replace(P, cylinder_test="fixed"), 0.01) is NotImplemented
    assert CLASSIFY(seg, 3, 10, 0.1, 0.02, None, 0.01) is NotImplemented
    assert CLASSIFY(seg, 3, 10, 1, 0.02, P, 0.01) is NotImplemented
    assert CLASSIFY(seg, 3, 10, 0.1, 0.02, P, 0) is NotImplemented
    for change in ("list_ping", "int_flag", "nan", "int_range", "int_n"):
        s = Segment()
        s.pings, s.measured, s.n = list(seg.pings), list(seg.measured), seg.n
        s.prev_r_m, s.next_r_m = seg.prev_r_m, seg.next_r_m
        if change == "list_ping":
            s.pings[0] = list(s.pings[0])
        elif change == "int_flag":
            s.measured[0] = 1
        elif change == "nan":
            q = s.pings[-1]
            s.pings[-1] = (q[0], q[1], math.nan, q[3])
        elif change == "int_range":
            q = s.pings[0]
            s.pings[0] = (q[0], q[1], 2, q[3])
        else:
            s.n = float(s.n)
        args = (s,) + base[1:]
        assert CLASSIFY(*args) is NotImplemented, change
        try:                                # the Python lines give their answer, or raise as they did
            want = cylinder._classify_python(*args)
        except Exception as exc:            # noqa: BLE001 - the same exception either way
            with pytest.raises(type(exc)):
                cylinder.classify(*args)
        else:
            assert cylinder.classify(*args) == want


def test_classify_leaves_no_references_behind():
    """200 000 calls (answered and declined): the live object count flat."""
    rng = random.Random(11)
    segs = [random_segment(rng, P) for _ in range(100)]
    fixed = dataclasses.replace(P, cylinder_test="fixed")

    def run(k):
        for i in range(k):
            s = segs[i % 100]
            CLASSIFY(s, 3, 10, 0.1, 0.02, P, 0.01)
            CLASSIFY(s, 3, 10, 0.1, 0.02, fixed, 0.01)
    assert_no_objects_left(run, 100000)
