"""Segmenter.add compiled (tactical/_tact.c seg_add: the pings that close no
segment, which the compiled sonar tick runs without calling the Python
add) leaves the very state the Python add leaves: every slot of the
segmenter and of its open segment, bit for bit, on random ping streams
(feasible, infeasible, false and odd ranges, every Figure 3 branch, the
store's cap, pass ends); it declines (NotImplemented, nothing changed)
for the pings that close a segment or absorb a false alarm, before the
segmenter is initialised, and for a class, a slot or a value not as
learned; no leaks; and the recorded run's sonar ticks take it."""

from __future__ import annotations

import math
import os
import random

import pytest

from tactical import compiled, segmentation
from tactical.segmentation import Segment, Segmenter

from compiled_helpers import assert_no_objects_left
from compiled_helpers import exact_form as bits

_tact = pytest.importorskip("tactical._tact", reason="tactical/_tact.c not built")
# the classes registered as tactical/compiled.py does (also with PHOENIX_TACT_COMPILED=0, which skips it)
assert _tact.segmenter(Segmenter, Segmenter.add, Segment)


def state(s: Segmenter):
    """Every slot of the segmenter and of its open segment (lists and the
    raw ring by content)."""
    out = []
    for k in Segmenter.__slots__:
        v = getattr(s, k, "<unset>")
        if k == "_seg":
            v = tuple(getattr(v, q, "<unset>") for q in Segment.__slots__)
        elif k == "_raw":
            v = (getattr(v, "maxlen", None), list(v))
        out.append((k, v))
    return bits(out)


def seg_form(seg):
    return None if seg is None else bits([getattr(seg, q) for q in Segment.__slots__])


def _random_range(rng, r_seg, r_max):
    u = rng.random()
    if u < 0.55:
        return r_seg + rng.gauss(0.0, 0.05)
    if u < 0.65:
        return 0.0                                           # no return
    if u < 0.75:
        return rng.uniform(0.0, r_max)                       # a false range
    if u < 0.8:
        return rng.choice((r_max, r_max + 1.0, -1.0, math.inf, math.nan, 5e-324, -0.0))
    return r_seg + rng.choice((0.25, -0.25, 0.2500001, 0.35, 1.0))   # on the band's edges, or a step


def _pair(rng):
    args = dict(dr_m=rng.choice((0.25, 0.35, 0.1)), r_max_m=rng.choice((8.5, 3.0)), n_min=rng.randint(1, 4),
                n_init=rng.randint(1, 4), store_max=rng.choice((400, 3, 1)), edge_keep=rng.choice((12, 2)),
                neighbour_min=rng.randint(1, 3))
    return Segmenter(**args), Segmenter(**args)


def test_random_streams_leave_the_same_state():
    rng = random.Random(2026_12_17)
    n_c = n_py = 0
    for _ in range(70):
        a, b = _pair(rng)
        r_seg = rng.uniform(1.0, 6.0)
        t = 0.0
        for i in range(rng.randint(20, 200)):
            if rng.random() < 0.08:
                r_seg = rng.uniform(0.5, 6.0)                # another object
            t += 0.1
            ping = (t, rng.uniform(-3.1, 3.1), _random_range(rng, r_seg, a.r_max), rng.uniform(-3.1, 3.1))
            if rng.random() < 0.03:
                assert seg_form(a.end_pass()) == seg_form(b.end_pass())
                continue
            want = a.add(*ping)
            got = _tact.segment_add(b, *ping)
            if got is NotImplemented:
                n_py += 1
                got = b.add(*ping)
            else:
                n_c += 1
                assert got is None
            assert seg_form(got) == seg_form(want)
            assert state(a) == state(b), (i, ping)
    assert n_c > 3000 and n_py > 300


def test_a_declined_ping_changes_nothing():
    rng = random.Random(5)
    n = 0
    for _ in range(30):
        a, _b = _pair(rng)
        for i in range(200):
            ping = (0.1 * i, 0.0, _random_range(rng, 3.0, a.r_max), 0.0)
            before = state(a)
            if _tact.segment_add(a, *ping) is NotImplemented:
                assert state(a) == before
                n += 1
                a.add(*ping)
    assert n > 200


def test_odd_segmenters_are_declined():
    def ready():
        s = Segmenter(0.25, 8.5, 3, 1)
        s.add(0.0, 0.0, 5.0, 0.0)
        assert s.initialised
        return s
    assert _tact.segment_add(ready(), 0.1, 0.0, 5.0, 0.0) is None
    assert _tact.segment_add(Segmenter(0.25, 8.5, 3, 2), 0.1, 0.0, 5.0, 0.0) is NotImplemented   # not initialised

    class Sub(Segmenter):
        __slots__ = ()
    s = Sub(0.25, 8.5, 3, 1)
    s.add(0.0, 0.0, 5.0, 0.0)
    assert _tact.segment_add(s, 0.1, 0.0, 5.0, 0.0) is NotImplemented
    for name, value in (("r_bar", 5), ("dr", 1), ("_raw", []), ("store_max", 400.0), ("_k", -1),
                        ("initialised", 1), ("_cand", ())):
        s = ready()
        setattr(s, name, value)
        before = state(s)
        assert _tact.segment_add(s, 0.1, 0.0, 5.0, 0.0) is NotImplemented, name
        assert state(s) == before
    s = ready()
    del s.r_bar
    assert _tact.segment_add(s, 0.1, 0.0, 5.0, 0.0) is NotImplemented
    s = ready()

    class SubSeg(Segment):
        __slots__ = ()
    s._seg = SubSeg()
    assert _tact.segment_add(s, 0.1, 0.0, 5.0, 0.0) is NotImplemented
    s = ready()
    s._seg.n = 2 ** 70
    assert _tact.segment_add(s, 0.1, 0.0, 5.0, 0.0) is NotImplemented
    assert _tact.segment_add(ready(), 0.1, 0, 5.0, 0.0) is NotImplemented               # an int bearing
    assert _tact.segment_add(object(), 0.1, 0.0, 5.0, 0.0) is NotImplemented
    with pytest.raises(TypeError):
        _tact.segment_add(ready(), 0.1, 0.0, 5.0)


def test_a_changed_class_is_declined(monkeypatch):
    """Segmenter.add replaced (or any attribute of the class changed): the
    compiled add declines, so that the replacement runs; restored, it
    runs again."""
    s = Segmenter(0.25, 8.5, 3, 1)
    s.add(0.0, 0.0, 5.0, 0.0)
    assert _tact.segment_add(s, 0.1, 0.0, 5.0, 0.0) is None
    orig = Segmenter.add
    monkeypatch.setattr(Segmenter, "add", lambda self, *a: orig(self, *a))
    assert _tact.segment_add(s, 0.2, 0.0, 5.0, 0.0) is NotImplemented
    monkeypatch.undo()
    assert _tact.segment_add(s, 0.3, 0.0, 5.0, 0.0) is None
    monkeypatch.setattr(Segmenter, "extra", 1, raising=False)
    assert _tact.segment_add(s, 0.4, 0.0, 5.0, 0.0) is None                 # add itself unchanged


def test_no_leaks():
    rng = random.Random(11)
    pings = [(0.1 * i, 0.0, _random_range(rng, 3.0, 8.5), 0.0) for i in range(400)]

    def run(n):
        s = Segmenter(0.25, 8.5, 3, 1, store_max=50)
        for i in range(n):
            p = pings[i % len(pings)]
            if _tact.segment_add(s, *p) is NotImplemented:
                s.add(*p)
            if i % 300 == 299:
                s.end_pass()
    assert_no_objects_left(run, 20000, warm_up=2000)


@pytest.mark.skipif(not compiled.COMPILED, reason="PHOENIX_TACT_COMPILED=0")
def test_the_recorded_runs_sonar_ticks_take_it(tmp_path):
    """Only the declined pings reach the Python add (registered as the add
    the compiled one stands for, a counting wrapper), and the logs are the
    run's."""
    import os
    from engine import scripted
    recorded = os.path.join(os.path.dirname(os.path.abspath(__file__)), "data", "five_pose_seed1_directives.json")
    orig = Segmenter.add
    calls = [0]

    def add(self, *a):
        calls[0] += 1
        return orig(self, *a)
    mp = pytest.MonkeyPatch()
    mp.setattr(Segmenter, "add", add)
    assert _tact.segmenter(Segmenter, add, Segment)
    try:
        res = scripted.run(recorded, str(tmp_path))
    finally:
        mp.undo()
        assert _tact.segmenter(Segmenter, Segmenter.add, Segment)
    assert res["md5"]["fixes.csv"].startswith("092f6c48") and res["md5"]["telemetry.csv"].startswith("4566aaa0")
    assert 0 < calls[0] < 400                       # of 1 669 pings segmented: the closing ones and the first
    assert segmentation.Segmenter.add is orig


def _ready(r=5.0):
    s = Segmenter(0.25, 8.5, 3, 1)
    s.add(0.0, 0.0, r, 0.0)
    assert s.initialised
    return s


def test_a_replaced_join_is_declined(monkeypatch):
    """Segmenter._join, which add calls for a joining ping, replaced on the
    class: the compiled add declines, so that the replacement runs."""
    s = _ready()
    assert _tact.segment_add(s, 0.1, 0.0, 5.0, 0.0) is None
    orig = Segmenter._join
    calls = []

    def join(self, ping, measured):
        calls.append(ping)
        return orig(self, ping, measured)
    monkeypatch.setattr(Segmenter, "_join", join)
    assert _tact.segment_add(s, 0.2, 0.0, 5.0, 0.0) is NotImplemented
    assert s.add(0.2, 0.0, 5.0, 0.0) is None and len(calls) == 1
    monkeypatch.undo()
    assert _tact.segment_add(s, 0.3, 0.0, 5.0, 0.0) is None


class _Meddler:
    """Runs fn when released (a finalizer the add's releases may reach)."""

    def __init__(self, fn):
        self.fn = fn

    def __del__(self):
        self.fn()


def _pair_with(setup):
    a, b = _ready(), _ready()
    ra, rb = setup(a), setup(b)
    return a, b, ra, rb


def test_a_ping_dropped_from_the_ring_runs_its_finalizer_first():
    """The raw ring full, its oldest ping holding an object whose release
    closes the candidate: the Python add appends to the ring first and then
    reads the candidate (None: the ping opens a new one); the compiled add
    declines and the state is the Python's (it appended to the released
    candidate list before)."""
    def setup(s):
        s.add(0.1, 0.0, 6.0, 0.0)                       # opens a candidate at 6.0
        assert s._cand is not None
        maxlen = s._raw.maxlen
        s._raw.clear()
        s._raw.append((0.0, 0.0, 0.0, _Meddler(lambda: setattr(s, "_cand", None))))
        while len(s._raw) < maxlen:
            s._raw.append((0.05, 0.0, 6.0, 0.0))
        return None
    a, b, _, _ = _pair_with(setup)
    ping = (0.2, 0.0, 6.05, 0.0)                        # agrees with the candidate
    want = a.add(*ping)
    got = _tact.segment_add(b, *ping)
    if got is NotImplemented:
        got = b.add(*ping)
    assert seg_form(got) == seg_form(want)
    assert state(a) == state(b)


def test_an_opening_ping_releases_the_old_values_in_the_pythons_order():
    """A ping that opens a candidate: the old _cand_meas's release sees the
    state as the Python's assignments leave it at that point (_cand and
    _cand_ok new, _r_new still old)."""
    def setup(s):
        seen = []
        s._r_new = 1.5
        s._cand_meas = [_Meddler(lambda: seen.append((s._cand, s._cand_ok, s._r_new)))]
        return seen
    a, b, seen_a, seen_b = _pair_with(setup)
    ping = (0.1, 0.0, 6.0, 0.0)                         # far from r_bar: opens a candidate
    assert a.add(*ping) is None
    assert _tact.segment_add(b, *ping) is None
    assert len(seen_a) == 1 and bits(seen_a) == bits(seen_b)
    assert state(a) == state(b)


@pytest.mark.process
@pytest.mark.skipif(not compiled.COMPILED, reason="PHOENIX_TACT_COMPILED=0")
def test_a_collection_during_the_add_frees_nothing_it_uses():
    """A collection started by the add's first allocation runs a finalizer
    that drops the open candidate's lists: the compiled add holds what it
    uses (in a child process: the use of a freed list crashed it)."""
    import subprocess
    import sys
    import textwrap
    code = textwrap.dedent("""
        import gc
        from tactical import _tact, compiled
        from tactical.segmentation import Segmenter
        assert compiled.COMPILED
        s = Segmenter(0.25, 8.5, 3, 1)
        s.add(0.0, 0.0, 5.0, 0.0)
        s.add(0.1, 0.0, 6.0, 0.0)
        s._cand = [(0.1, 0.0, 6.0, 0.0)] + [(float(i), 0.0, 6.0, 0.0) for i in range(1000)]
        s._cand_meas = [True] * 1001
        ran = []
        class G:
            def __del__(self):
                s._cand = None
                s._cand_meas = None
                ran.append(1)
        gc.disable()
        g = G()
        g.g = g
        del g
        keep = [(i, i, i, i) for i in range(5000)]          # no free 4-tuples: the add's tuple is allocated
        gc.set_threshold(gc.get_count()[0])                 # the next tracked allocation collects
        gc.enable()
        r = _tact.segment_add(s, 0.2, 0.0, 6.05, 0.0)
        gc.set_threshold(700)
        print(r, ran, s._cand is None, s._cand_ok)
    """)
    env = dict(os.environ)
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    env["PYTHONPATH"] = root + os.pathsep + env.get("PYTHONPATH", "")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, env=env, cwd=root)
    assert res.returncode == 0, res.stderr[-2000:]
    assert res.stdout.split() == ["None", "[1]", "True", "2"], res.stdout
