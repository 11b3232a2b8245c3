"""The predictor history's compiled trim and its kept records
(execution/_predictor.c ``trim``, `execution.predictor_c.TRIM`, and the
record step that builds its next record in a kept one) against the Python
lines of `execution.predictor.Predictor._trim`: the same records kept, the
same applied fixes, the oldest record's time the same; a record or a float
that anything else still holds is never rewritten; None (nothing changed)
where the Python code must do it."""

from __future__ import annotations

import copy
import math
import random

import pytest

from execution import predictor_c
from execution import predictor as pm
from execution.level import ExecutionLevel
from execution.params import load_params
from execution.predictor import Predictor

from compiled_helpers import float_bytes as bits  # floats by their bytes

TRIM = predictor_c.TRIM


_REF = Predictor(load_params())
_REF._cint = None


def python_trim(hist, applied, history_s):
    """Predictor._trim's Python lines on a history and its applied fixes."""
    _REF._hist, _REF._applied = hist, applied
    _REF.p = type("P", (), {"history_s": history_s})()
    _REF._trim()


def test_the_compiled_trim_is_in_use():
    assert predictor_c.COMPILED and TRIM is not None
    assert Predictor(load_params())._cint.trim is TRIM


def _record(t):
    return [t, *_REST]


#: a record's items after its time (their values do not matter to the trim)
_REST = [float(i) for i in range(1, pm._ST + 1)]


def test_random_histories_are_trimmed_as_the_python_lines_trim_them():
    """20 000 random histories (1-400 records, times rising with ties, a
    random history length, applied fixes around the cut): the same record
    objects kept in the same order, the same applied fixes, True where the
    Python lines cut and False where they leave the history."""
    rng = random.Random(41)
    cuts = 0
    for _ in range(20000):
        n = rng.randint(1, 400)
        t, ts = rng.uniform(-5.0, 5.0), []
        for _ in range(n):
            t += rng.choice([0.1, 0.1, 0.05, 0.0, 1.0, 1e-9])
            ts.append(t)
        hist = [_record(x) for x in ts]
        span = ts[-1] - ts[0]
        history_s = rng.choice([rng.uniform(0.0, span + 1.0), 30.0, 0.0, span, 1e-12])
        applied = sorted((rng.uniform(ts[0] - 2.0, ts[-1] + 1.0), 1.0, 2.0, 1e-3, 1.0)
                         for _ in range(rng.randint(0, 12)))
        if applied and rng.random() < 0.3:     # a fix exactly at a record's time
            applied[0] = (rng.choice(ts),) + applied[0][1:]
            applied.sort()
        h_ref, a_ref = list(hist), list(applied)
        python_trim(h_ref, a_ref, history_s)
        h, a = list(hist), list(applied)
        got = TRIM(h, a, history_s)
        cut = len(hist) > 8 and ts[len(hist) // 8] < ts[-1] - history_s
        assert got is cut, (got, cut)
        assert len(h) == len(h_ref) and all(x is y for x, y in zip(h, h_ref))
        assert a == a_ref
        cuts += got is True
    assert cuts > 2500


def test_where_the_python_lines_must_trim_the_compiled_trim_declines():
    """An int time, a record that is not a list, an applied fix that is not
    a tuple, an int history_s: None, and nothing changed."""
    base = [_record(0.1 * k) for k in range(400)]
    cases = []
    h = list(base)
    h[len(h) // 8] = list(h[len(h) // 8])
    h[len(h) // 8][0] = 5
    cases.append((h, [], 30.0))
    h = list(base)
    h[-1] = tuple(h[-1])
    cases.append((h, [], 30.0))
    cases.append((list(base), [[1.0, 2.0]], 30.0))
    cases.append((list(base), [(1, 2.0)], 30.0))
    cases.append((list(base), [], 30))
    for hist, applied, hs in cases:
        h0, a0 = list(hist), copy.deepcopy(applied)
        assert TRIM(hist, applied, hs) is None
        assert all(x is y for x, y in zip(hist, h0)) and len(hist) == len(h0)
        assert applied == a0
    with pytest.raises(TypeError):
        TRIM([], [])


def test_a_held_record_and_a_held_float_are_never_rewritten():
    """Records dropped by a trim are kept for reuse only while nothing else
    holds them: a trimmed record held by the caller, and a float of a record
    held by the caller, keep their values through 2 000 ticks after."""
    lvl = ExecutionLevel(load_params(), clock=lambda: 0.0)
    nav = {"t": 0.0, "mode": "hold", "X_com": 1.0, "Y_com": -0.5, "psi_com": 0.4,
           "depth_com": 0.4, "fix": False}
    held_recs, held_floats = [], []
    for k in range(1, 3000):
        t = round(0.1 * k, 10)
        nav["t"] = t
        if k % 40 == 7:
            nav.update(fix=True, fix_t=t - 0.3, fix_X=1.0 + 0.01 * math.sin(k),
                       fix_Y=-0.5, fix_var=1e-3)
        lvl.on_nav(dict(nav))
        nav["fix"] = False
        lvl.on_sensors({"t": t, "psi": 0.3 + 0.01 * math.sin(0.1 * k), "r": 0.0, "depth": 0.4})
        hist = lvl.predictor._hist
        if k in (400, 900, 1000):
            r = hist[0]
            held_recs.append((r, bits(list(r))))
            f = hist[3][pm._X]
            c = hist[4][pm._C]
            held_floats.append((f, bits(f), c, bits(c)))
    for r, b in held_recs:
        assert bits(list(r)) == b
    for f, b, c, cb in held_floats:
        assert bits(f) == b and bits(c) == cb


@pytest.mark.parametrize("seed", [7, 13])
def test_levels_with_and_without_the_compiled_trim_give_the_same_history(seed):
    """Two levels, one with the compiled interval and trim and one on the
    Python code, over 2 000 ticks with on-time and delayed fixes: the same
    history record by record (every value's bits) after every trim."""
    p = load_params()
    a = ExecutionLevel(p, clock=lambda: 0.0)
    b = ExecutionLevel(p, clock=lambda: 0.0)
    b._law.k = b._law.compiled = None
    b.predictor._cint = None
    b._tick_c = b._estimate_c = None
    rng = random.Random(seed)
    nav = {"t": 0.0, "mode": "hold", "X_com": 1.0, "Y_com": -0.5, "psi_com": 0.4,
           "depth_com": 0.4, "fix": False}
    trims, psi = 0, 0.3
    for k in range(1, 2000):
        t = round(0.1 * k, 10)
        psi += rng.uniform(-0.02, 0.02)
        nav["t"] = t
        if k % 30 == 3:
            nav.update(fix=True, fix_t=t - rng.choice([0.0, 0.4, 2.0]),
                       fix_X=rng.gauss(1.0, 0.05), fix_Y=rng.gauss(-0.5, 0.05), fix_var=1e-3)
        for lvl in (a, b):
            lvl.on_nav(dict(nav))
        nav["fix"] = False
        s = {"t": t, "psi": psi, "r": 0.0, "depth": 0.4}
        ra, rb = a.on_sensors(dict(s)), b.on_sensors(dict(s))
        assert bits(ra) == bits(rb), k
        ha, hb = a.predictor._hist, b.predictor._hist
        assert len(ha) == len(hb), k
        if k % 50 == 0 or len(ha) < 300:
            assert bits(ha) == bits(hb), k
            assert a.predictor._applied == b.predictor._applied, k
        trims += len(ha) < 300
    assert trims > 0
