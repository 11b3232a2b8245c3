"""A cylinder segment's whole fix compiled (tactical/_fit.c ``cylinder_fix``)
gives the Python reference's bits (`relpos._cylinder_fix_python`: eqs
19-20 from the central ping, the edge bearing, the segment's integrity
test and the fit): on every segment of the recorded five_pose run, on
random passes cast by the simulation's sonar (drop-outs, false ranges, a
moving vehicle, every fix method and option), and on odd values, where it
declines (NotImplemented) exactly where the reference raises or meets a
value of another type than the level gives it; no leaks; and
`relpos.cylinder_fix` takes it."""

from __future__ import annotations

import dataclasses
import math
import random
import tracemalloc

import pytest

from tactical import compiled, relpos
from tactical.params import TacticalParams
from tactical.segmentation import Segment

from compiled_helpers import assert_no_objects_left
from compiled_helpers import exact_form as bits  # floats by their bytes, NaNs alike
from test_tactical_fix_integrity import POSES, one_pass

_fit = pytest.importorskip("tactical._fit", reason="tactical/_fit.c not built")

from test_fit_compiled import RECORDED, outcome  # noqa: E402 - the recorded run; a call's result or exception, as bits

def same_or_declined(*args):
    """The compiled fix gives the reference's bits, or declines; where the
    reference raises it declines. Returns whether it declined."""
    want = outcome(relpos._cylinder_fix_python, *args)
    got = _fit.cylinder_fix(*args)
    if got is NotImplemented:
        return True
    assert ("ok", bits(got)) == want, args
    assert type(got[2]) is float and type(got[6]) is bool
    return False


def _copy(seg: Segment) -> Segment:
    c = Segment()
    for k in Segment.__slots__:
        v = getattr(seg, k)
        setattr(c, k, list(v) if isinstance(v, list) else v)
    return c


@pytest.fixture(scope="module")
def recorded_segments(tmp_path_factory):
    """Every closed segment of the recorded five_pose (paper_tank seed 1,
    played back by engine.scripted) with the navigator's arguments of its
    fix: (segment, p, vel, noise), the cylinders' as cylinder_fix got them."""
    from engine import scripted
    from tactical import navigator
    got = {"fix": [], "all": []}
    orig_fix, orig_on = navigator.cylinder_fix, navigator.TacticalNavigator._on_segment

    def fix(seg, p, vel, noise):
        got["fix"].append((_copy(seg), p, vel, noise))
        return orig_fix(seg, p, vel, noise)

    def on_segment(self, seg):
        got["all"].append((_copy(seg), self.p))
        return orig_on(self, seg)
    mp = pytest.MonkeyPatch()
    mp.setattr(navigator, "cylinder_fix", fix)
    mp.setattr(navigator.TacticalNavigator, "_on_segment", on_segment)
    try:
        res = scripted.run(RECORDED, str(tmp_path_factory.mktemp("cylfix-recording")))
    finally:
        mp.undo()
    assert res["md5"]["fixes.csv"].startswith("092f6c48")
    return got


def test_the_recorded_runs_fixes_give_the_same_bits(recorded_segments):
    fixes = recorded_segments["fix"]
    assert len(fixes) == 42
    kinds = set()
    for seg, p, vel, noise in fixes:
        assert not same_or_declined(seg, p, vel, noise)
        kinds.add(_fit.cylinder_fix(seg, p, vel, noise)[0])
    assert "fit" in kinds
    # every segment of the run, cylinder or not, under every method and option
    n = 0
    for seg, p in recorded_segments["all"]:
        if not seg.pings:
            assert _fit.cylinder_fix(seg, p, (0.0, 0.0), 0.05) is NotImplemented      # segment_centre raises
            continue
        for q in (p, dataclasses.replace(p, fix_method="centre"), dataclasses.replace(p, fit_bearing_prior=False),
                  dataclasses.replace(p, bearing_from_edges=False, fix_extent_min_frac=0.0)):
            assert not same_or_declined(seg, q, (0.01, -0.02), 0.03)
            n += 1
    assert n > 400


def _odd(p, **kw):
    """p with values TacticalParams' checks refuse (set past them)."""
    q = dataclasses.replace(p)
    for k, v in kw.items():
        object.__setattr__(q, k, v)
    return q


def _random_params(rng):
    return TacticalParams(fix_method=rng.choice(("fit", "fit", "centre")),
                          fit_bearing_prior=rng.random() < 0.8, bearing_from_edges=rng.random() < 0.8,
                          fix_extent_min_frac=rng.choice((0.0, 0.5, 0.8, 0.95)),
                          fit_outlier_m=rng.choice((0.15, 0.02, 1.0)), fit_iterations=rng.choice((30, 30, 5, 1)),
                          fit_max_shift_m=rng.choice((0.3, 0.01, 5.0)))


def test_random_passes_give_the_same_bits():
    """Noisy passes from the three poses (drop-outs, false ranges, phases),
    and their segments cut and shifted: even and odd lengths, a raw ring
    that ends early, pings whose heading moves."""
    rng = random.Random(2026_12_17)
    outcomes = {}
    n = 0
    for i in range(300):
        pose = POSES[i % len(POSES)]
        p = _random_params(rng)
        cyl, _ = one_pass(pose, rng=rng, p=TacticalParams(), phase=rng.uniform(0.0, 0.03))
        for seg in cyl:
            variants = [seg]
            s = _copy(seg)
            s.pings = [(t, b, r, psi + 0.01 * k) for k, (t, b, r, psi) in enumerate(s.pings)]
            variants.append(s)
            if len(seg.pings) > 3:
                s = _copy(seg)
                s.pings, s.measured = s.pings[1:], s.measured[1:]
                s.raw_first += 1
                variants.append(s)
                s = _copy(seg)
                s.raw = s.raw[:s.raw_first + len(s.pings) // 2 + 2]
                variants.append(s)
            for s in variants:
                vel = (rng.gauss(0.0, 0.05), rng.gauss(0.0, 0.05))
                noise = rng.choice((0.05, 0.01, 0.001))
                assert not same_or_declined(s, p, vel, noise)
                outcomes[_fit.cylinder_fix(s, p, vel, noise)[0]] = 1
                n += 1
    assert n > 500
    assert set(outcomes) == {"fit", "eq20", "unfit", "partial"}


def test_odd_values_are_declined_or_the_same():
    """NaNs, infinities, huge values, ints, a str subclass, a missing
    attribute, short or empty lists: the same result or a decline, and a
    decline wherever the reference raises."""
    rng = random.Random(7)
    cyl, _ = one_pass(POSES[0])
    base = cyl[0]
    p0 = TacticalParams()
    n_declined = n_same = 0

    class Str(str):
        pass
    for i in range(3000):
        s = _copy(base)
        p, vel, noise = p0, (0.01, 0.0), 0.05
        what = rng.randrange(9)
        if what == 0:
            k = rng.randrange(len(s.pings))
            q = list(s.pings[k])
            q[rng.randrange(4)] = rng.choice((math.nan, math.inf, -math.inf, 1e16, 1e308, 1, 0.0, -0.0, 5e-324))
            s.pings[k] = tuple(q)
        elif what == 1 and s.raw:
            k = rng.randrange(len(s.raw))
            q = list(s.raw[k])
            q[rng.randrange(4)] = rng.choice((math.nan, math.inf, 1e16, 2, 0.0, -1.0))
            s.raw[k] = tuple(q)
        elif what == 2:
            s.raw_first = rng.choice((-1, len(s.raw), len(s.raw) + 5, 2 ** 70, 1.0, 0))
        elif what == 3:
            s.measured = rng.choice(([1] * len(s.pings), s.measured[:-1], [False] * len(s.pings), s.measured + [True]))
        elif what == 4:
            f = rng.choice(("r_cyl_m", "x_s_m", "y_s_m", "dr_m", "r_max_m", "beam_width_rad", "fit_outlier_m",
                            "fit_max_shift_m", "fix_extent_min_frac"))
            p = _odd(p0, **{f: rng.choice((math.nan, math.inf, -0.25, 0.0, 1, 1e300, 3.0))})
        elif what == 5:
            p = _odd(p0, **rng.choice(({"fix_method": Str("fit")}, {"fit_iterations": 30.0}, {"fit_iterations": 0},
                                       {"fit_bearing_prior": 1}, {"bearing_from_edges": 0},
                                       {"fit_iterations": -1}, {"fix_method": "other"})))
        elif what == 6:
            vel, noise = rng.choice((((0.0, 0), 0.05), ([0.0, 0.0], 0.05), ((0.0, 0.0), 1), ((math.inf, 0.0), 0.05),
                                     ((0.0, 0.0), math.nan), ((0.0, 0.0, 0.0), 0.05)))
        elif what == 7:
            s.pings = s.pings[:rng.randrange(0, 3)]
            s.measured = s.measured[:len(s.pings)]
        else:
            s.r_mean_m = rng.choice((math.nan, 1, math.inf, s.r_mean_m + 0.3))
        want = outcome(relpos._cylinder_fix_python, s, p, vel, noise)
        got = _fit.cylinder_fix(s, p, vel, noise)
        if got is NotImplemented:
            n_declined += 1
            continue
        assert ("ok", bits(got)) == want, (what, s, p, vel, noise)
        n_same += 1
    assert n_declined > 300 and n_same > 300
    # a missing attribute: declined, and the reference raises its own error
    s = _copy(base)
    del s.raw
    assert _fit.cylinder_fix(s, p0, (0.0, 0.0), 0.05) is NotImplemented
    with pytest.raises(AttributeError):
        relpos.cylinder_fix(s, p0)
    with pytest.raises(TypeError):
        _fit.cylinder_fix(base, p0, (0.0, 0.0))


def test_the_compiled_fix_leaves_nothing_behind():
    cyl, _ = one_pass(POSES[1])
    segs = cyl + [_copy(cyl[0])]
    segs[-1].raw = []                                 # partial
    ps = [TacticalParams(), TacticalParams(fix_method="centre"), TacticalParams(fit_max_shift_m=1e-9)]

    def run(n):
        for i in range(n):
            _fit.cylinder_fix(segs[i % len(segs)], ps[i % len(ps)], (0.01, 0.0), 0.05)
            _fit.cylinder_fix(segs[0], ps[0], (0.01, 0), 0.05)          # declined
    assert_no_objects_left(run, 3000, warm_up=300)
    tracemalloc.start()
    try:
        before = tracemalloc.get_traced_memory()[0]
        run(1000)
        grown = tracemalloc.get_traced_memory()[0] - before
    finally:
        tracemalloc.stop()
    assert grown < 4096, grown


def test_cylinder_fix_takes_the_compiled_fix(monkeypatch):
    if compiled.cylinder_fix is None:
        pytest.skip("PHOENIX_TACT_COMPILED=0")
    cyl, _ = one_pass(POSES[2])
    calls = []
    monkeypatch.setattr(relpos, "_cylinder_fix_c", lambda *a: calls.append(1) or _fit.cylinder_fix(*a))
    got = relpos.cylinder_fix(cyl[0], TacticalParams(), (0.0, 0.01), 0.05)
    assert calls and bits(got) == bits(relpos._cylinder_fix_python(cyl[0], TacticalParams(), (0.0, 0.01), 0.05))
    monkeypatch.setattr(relpos, "_cylinder_fix_c", lambda *a: NotImplemented)
    assert bits(relpos.cylinder_fix(cyl[0], TacticalParams(), (0.0, 0.01), 0.05)) == bits(got)


def test_a_subclass_reads_its_attributes_as_the_reference_does():
    """A Segment or TacticalParams subclass that counts the reads of an
    attribute (the compiled fix reads every attribute first, those the
    reference never reads too, as with the "centre" method):
    relpos.cylinder_fix reads them as the reference does, no more."""
    cyl, _ = one_pass(POSES[2])
    base = cyl[0]

    class CountedSeg(Segment):
        __slots__ = ("reads",)

        @property
        def raw_first(self):
            self.reads += 1
            return base.raw_first

        @raw_first.setter
        def raw_first(self, v):                         # Segment.__init__'s 0
            pass

    class CountedParams(TacticalParams):
        def __getattribute__(self, name):
            if name == "fit_iterations":
                reads.append(1)
            return object.__getattribute__(self, name)

    def counted():
        s = CountedSeg()
        for k in Segment.__slots__:
            if k != "raw_first":
                v = getattr(base, k)
                setattr(s, k, list(v) if isinstance(v, list) else v)
        s.reads = 0
        return s
    reads = []
    for p in (TacticalParams(), TacticalParams(fix_method="centre"), CountedParams(),
              CountedParams(fix_method="centre")):
        a, b = counted(), counted()
        del reads[:]
        want = outcome(relpos._cylinder_fix_python, a, p, (0.0, 0.01), 0.05)
        n_want = len(reads)
        del reads[:]
        got = outcome(relpos.cylinder_fix, b, p, (0.0, 0.01), 0.05)
        assert got == want
        assert (b.reads, len(reads)) == (a.reads, n_want), p
