"""The execution level's fix path, compiled parts (execution/_predictor.c
``adv_state``, ``consistency``, ``find``; `execution.predictor.Predictor.
_replay_new`) against the Python lines they stand for: the same bits on
random cases, None where the Python lines must run, and the fix path of
whole levels the same with and without them."""

from __future__ import annotations

import bisect
import dataclasses
import math
import random
import struct

import pytest

from execution import predictor_c
from execution import predictor as pm
from execution.level import ExecutionLevel
from execution.params import load_params
from execution.predictor import Predictor
from tests.test_predictor_compiled import random_interval

DEFAULT = load_params()


def bits(x):
    """A nested value as exact bits (floats by their bytes, the rest as is)."""
    if isinstance(x, (list, tuple)):
        return type(x)(bits(v) for v in x)
    if isinstance(x, dict):
        return {k: bits(v) for k, v in x.items()}
    if isinstance(x, float):
        return struct.pack("<d", x)
    return x


def test_the_compiled_parts_are_in_use():
    p = Predictor(DEFAULT)
    assert p._cint.adv_state is not None
    assert predictor_c.CONSISTENCY is not None and predictor_c.FIND is not None


def test_a_state_interval_is_the_python_one_with_the_same_objects():
    """adv_state against Predictor._adv on the Python code, 20 000 random
    intervals: the same bits, the state's current, t_fix, corrections and
    bias the very objects, the quiet flag the object Python's and/or gives;
    where the interval declines (a non-finite number) None."""
    a, b = Predictor(DEFAULT), Predictor(DEFAULT)
    b._cint = None
    rng = random.Random(23)
    answered = 0
    for _ in range(20000):
        state, rec, t0, t1, kpsi = random_interval(rng)
        got = a._cint.adv_state(state, rec, t0, t1, kpsi, a._grace)
        want = b._adv(state, rec, t0, t1, kpsi)
        if got is None:
            continue
        answered += 1
        assert bits(got) == bits(want)
        for i in (pm._CX - 1, pm._CY - 1, pm._TF - 1, pm._JX - 1, pm._JY - 1, pm._BU - 1,
                  pm._BV - 1, pm._CA - 1, pm._Q - 1):
            assert got[i] is want[i], i
    assert answered > 19000


def test_a_state_interval_declines_what_the_python_lines_take():
    """An augmented state, an int, a flag that is not a bool, a short
    tuple: None (the Python lines run, and give their answer)."""
    p = Predictor(DEFAULT)
    rng = random.Random(5)
    state, rec, t0, t1, kpsi = random_interval(rng)
    adv = p._cint.adv_state
    assert adv(state, rec, t0, t1, kpsi, p._grace) is not None
    bad_states = [state[:-1] + ((0.0,) * 36,), (1,) + state[1:], state[:8] + (1,) + state[9:],
                  state[:-1]]
    for st in bad_states:
        assert adv(st, rec, t0, t1, kpsi, p._grace) is None
    for i, v in ((pm._QT, 1), (pm._DR, None), (pm._W1, 2), (pm._T, 1)):
        r = list(rec)
        r[i] = v
        assert adv(state, r, t0, t1, kpsi, p._grace) is None
    assert adv(state, rec, 1, t1, kpsi, p._grace) is None
    with pytest.raises(TypeError):
        adv(state, rec, t0, t1, kpsi)


def python_distance(cons, lo, T, nfix, nmin, oX, oY):
    """The consistency gate's distance as Predictor._gate's Python lines
    compute it (-1.0 when not judged)."""
    recent = [c for c in cons if lo <= c[0] <= T][-nfix:]
    if len(recent) < nmin:
        return -1.0
    mX = pm._median([c[1] for c in recent])
    mY = pm._median([c[2] for c in recent])
    return math.hypot(oX - mX, oY - mY)


def test_the_consistency_distance_is_the_python_one():
    """40 000 random offset histories (0-20 offsets, equal times and
    values, both zeros, tiny and large values, windows that take none, some
    or all): the same distance bit for bit, -1.0 where too few to judge."""
    cc = predictor_c.CONSISTENCY
    rng = random.Random(31)
    judged = 0
    for _ in range(40000):
        n = rng.randint(0, 20)
        t = rng.uniform(0.0, 100.0)
        cons = []
        for _ in range(n):
            t += rng.choice([0.0, 1.0, 4.4, rng.uniform(0.0, 8.0)])
            v = lambda: rng.choice([0.0, -0.0, rng.gauss(0.0, 10.0 ** rng.uniform(-6, 1)),
                                    1e-300, 5e-324, 1e300])
            cons.append((t, v(), v(), rng.random() < 0.5))
        cons.sort()
        T = t + rng.choice([0.0, 0.5, -3.0])
        lo = T - rng.choice([13.0, 0.0, 100.0, 4.0])
        nfix, nmin = rng.choice([(4, 3), (1, 1), (6, 2), (4, 0), (64, 3)])
        oX, oY = rng.gauss(0.0, 1.0), rng.choice([0.0, -0.0, rng.gauss(0.0, 1.0)])
        try:
            want = python_distance(cons, lo, T, nfix, nmin, oX, oY)
        except IndexError:
            want = IndexError
        got = cc(cons, lo, T, nfix, nmin, oX, oY)
        if want is IndexError:
            assert got is None
            continue
        assert got is not None
        assert bits(got) == bits(want), (cons, lo, T, nfix, nmin)
        judged += want != -1.0
    assert judged > 15000


def test_the_consistency_distance_declines_what_the_python_lines_take():
    cc = predictor_c.CONSISTENCY
    good = [(1.0, 0.1, 0.2, True), (2.0, 0.3, 0.1, False), (3.0, 0.2, 0.2, True)]
    assert cc(good, 0.0, 5.0, 4, 3, 0.1, 0.1) is not None
    for cons in ([(1, 0.1, 0.2, True)] + good, [[1.0, 0.1, 0.2, True]] + good,
                 [(1.0, math.nan, 0.2, True)] + good, [(1.0, 0.1)] + good):
        assert cc(cons, 0.0, 5.0, 4, 3, 0.1, 0.1) is None, cons
    assert cc(good, 0.0, 5.0, 0, 3, 0.1, 0.1) is None      # [-0:] takes them all: Python's
    assert cc(good, 0.0, 5.0, 65, 3, 0.1, 0.1) is None
    assert cc(good, 0.0, 5.0, 4, 3, 1, 0.1) is None
    assert cc(good, 0.0, 5.0, 4, 3, 0.1, 0.1) == python_distance(good, 0.0, 5.0, 4, 3, 0.1, 0.1)


def test_the_record_search_is_bisect():
    """find against bisect.bisect_right(hist, T, key) - 1 on 20 000 random
    histories (ties, T before, at and after every record), None where a time
    is not a float."""
    rng = random.Random(3)
    for _ in range(20000):
        ts = sorted(rng.choice([0.0, 0.1, 0.2, 0.3, rng.uniform(-1.0, 2.0)])
                    for _ in range(rng.randint(0, 40)))
        hist = [[t, 0.0] for t in ts]
        T = rng.choice(ts + [-5.0, 5.0, rng.uniform(-1.0, 2.0)])
        assert predictor_c.FIND(hist, T) == bisect.bisect_right(hist, T, key=pm._REC_T) - 1
    assert predictor_c.FIND([[0.0], [1]], 0.5) is None
    assert predictor_c.FIND([[0.0], [1.0]], 1) is None


GATED = dataclasses.replace(DEFAULT, kf_gate_nis_chi2=9.21, kf_consistency_gate_m=0.3)


def _three_levels(p):
    """Two compiled levels, the second with the one-fix path off (the general
    lines of _replay_fix), and a third on the Python code; their fix logs."""
    logs = ([], [], [])
    lv = [ExecutionLevel(p, fix_log=logs[i].append, clock=lambda: 0.0) for i in range(3)]
    lv[1].predictor._one_fix_path = False
    c = lv[2]
    c._law.k = c._law.compiled = None
    c.predictor._cint = None
    c._tick_c = c._estimate_c = None
    return lv, logs


def _nav_ticks(rng, n):
    """Ticks 1 .. n - 1 of a level holding a set-point: (k, t, the gyro
    heading, the nav message with its t set), one nav message throughout."""
    nav = {"t": 0.0, "mode": "hold", "X_com": 1.0, "Y_com": -0.5, "psi_com": 0.4,
           "depth_com": 0.4, "fix": False}
    psi = 0.3
    for k in range(1, n):
        t = round(0.1 * k, 10)
        psi += rng.uniform(-0.02, 0.02)
        nav["t"] = t
        yield k, t, psi, nav


def _tick_the_three(lv, nav, t, psi, k):
    """One tick of the three levels: the nav (then its fix cleared), the
    sensors; the same reply bits from each."""
    outs = [lvl.on_nav(dict(nav)) for lvl in lv]
    assert bits(outs[0]) == bits(outs[1]) == bits(outs[2]), k
    nav["fix"] = False
    s = {"t": t, "psi": psi, "r": 0.0, "depth": 0.4}
    outs = [lvl.on_sensors(dict(s)) for lvl in lv]
    assert bits(outs[0]) == bits(outs[1]) == bits(outs[2]), k


def _assert_the_three_agree(lv, logs):
    """The three levels' history, fix logs (more than 100 fixes) and
    predictor counters the same bits; returns the counters."""
    hs = [bits(lvl.predictor._hist) for lvl in lv]
    assert hs[0] == hs[1] == hs[2]
    assert bits(logs[0]) == bits(logs[1]) == bits(logs[2]) and len(logs[0]) > 100
    counters = [(q.fixes, q.rejected_fixes, q.stale_fixes, q.current_updates, q.innovations_added,
                 q._q_f_scale, q._rejects, bits(q._cons), q._applied)
                for q in (lvl.predictor for lvl in lv)]
    assert counters[0] == counters[1] == counters[2]
    return counters


@pytest.mark.parametrize("seed, params", [(7, DEFAULT), (13, GATED), (77, GATED)])
def test_levels_on_the_one_fix_path_and_the_general_one_agree(seed, params):
    """Two compiled levels, one taking a delayed fix through _replay_new and
    one through _replay_fix's general lines, and a third on the Python code,
    over 2 500 ticks with fixes on time, delayed, bunched (a second delayed
    fix before the first's tick: the general lines), rejected (outliers) and
    ahead: every reply, estimate, fix record and the history the same bits,
    the counters the same."""
    lv, logs = _three_levels(params)
    calls = [0]
    orig = lv[0].predictor._replay_new

    def counted(*args):
        calls[0] += 1
        return orig(*args)
    lv[0].predictor._replay_new = counted
    rng = random.Random(seed)
    for k, t, psi, nav in _nav_ticks(rng, 2500):
        if k % 20 == 3 or (k % 20 == 5 and rng.random() < 0.3):
            X = rng.gauss(1.0, 0.05) if rng.random() < 0.9 else rng.uniform(-5.0, 5.0)
            nav.update(fix=True, fix_t=t - rng.choice([0.0, 0.05, 0.4, 1.3, 3.0, -0.05]),
                       fix_X=X, fix_Y=rng.gauss(-0.5, 0.05), fix_var=rng.choice([1e-3, 4e-4]))
        if k == 1200:
            nav.update(X_com=1.5, Y_com=0.0)
        _tick_the_three(lv, nav, t, psi, k)
    counters = _assert_the_three_agree(lv, logs)
    assert calls[0] > 5         # the one-fix path taken (the others: a fix applied after t_j)
    if params is GATED:
        assert counters[0][1] > 5         # rejected fixes


@pytest.mark.parametrize("seed, params", [(5, DEFAULT), (17, GATED)])
def test_fixes_at_a_stored_ticks_time_agree_on_the_three_paths(seed, params):
    """Fixes stamped exactly at a stored tick's time (the tactical level's
    fixes at a ping's time, five_pose's usual case), among others between
    ticks, at the last tick and two in one tick (the general lines): the
    one-fix path (it takes T = t_j too), the general lines and the Python
    code give the same replies, fix records, history and counters, bit for
    bit, and the one-fix path takes the fixes at a tick's time."""
    lv, logs = _three_levels(params)
    at_tick = [0]
    pred = lv[0].predictor
    orig = pred._replay_new

    def counted(hist, j, a, T, *rest):
        at_tick[0] += T == a[0]
        return orig(hist, j, a, T, *rest)
    pred._replay_new = counted
    rng = random.Random(seed)
    for k, t, psi, nav in _nav_ticks(rng, 1500):
        if k > 20 and (k % 9 == 4 or (k % 9 == 6 and rng.random() < 0.3)):
            back = rng.choice([1, 1, 3, 8, 12])
            fix_t = round(0.1 * (k - back), 10) if rng.random() < 0.8 else t - 0.1 * back + 0.03
            X = rng.gauss(1.0, 0.05) if rng.random() < 0.9 else rng.uniform(-5.0, 5.0)
            nav.update(fix=True, fix_t=fix_t, fix_X=X, fix_Y=rng.gauss(-0.5, 0.05),
                       fix_var=rng.choice([1e-3, 4e-4]))
        _tick_the_three(lv, nav, t, psi, k)
    counters = _assert_the_three_agree(lv, logs)
    assert at_tick[0] > 50, at_tick


@pytest.mark.parametrize("position_only", [False, True])
def test_a_fix_update_is_the_python_one(position_only):
    """fix_update against Predictor._update on the Python code (its 'kalman'
    branch with the current not updated), 20 000 random states and fixes:
    the same bits, T and True in t_fix and the quiet flag, the state's P,
    current, shafts, bias and CA the very objects; S singular: None."""
    p = dataclasses.replace(DEFAULT, kf_station_position_only=position_only)
    a, b = Predictor(p), Predictor(p)
    b._cint = None
    rng = random.Random(61 + position_only)
    fu = predictor_c.FIX_UPDATE
    for _ in range(20000):
        state, _rec, t0, _t1, _k = random_interval(rng)
        state = state[:pm._Q - 1] + (False,) + state[pm._Q:]     # the current not updated
        T = t0 + 0.05
        Xv, Yv = state[0] + rng.gauss(0.0, 0.1), state[1] + rng.gauss(0.0, 0.1)
        var = rng.choice([None, 1e-3, 0.0, 4e-4])
        scale = rng.choice([1.0, 2.5])
        station = rng.random() < 0.5
        want = b._update(state, Xv, Yv, T, var, scale, station)
        got = a._update(state, Xv, Yv, T, var, scale, station)
        assert bits(got) == bits(want)
        direct = fu(state, Xv, Yv, T, a.fix_var(var) * scale, station and position_only)
        assert bits(direct) == bits(want)
        assert direct[pm._TF - 1] is T and direct[pm._Q - 1] is True
        same = [pm._P, pm._CX, pm._CY, pm._O1, pm._O2, pm._O3, pm._O4, pm._BU, pm._BV, pm._CA]
        if station and position_only:
            same += [pm._U, pm._V]
        for i in same:
            assert direct[i - 1] is state[i - 1], i
    C0 = (0.0,) * 16
    st = (0.0,) * 13 + (C0, 0.0, 0.0, 0.0, 0.0, None)
    assert fu(st, 1.0, 1.0, 1.0, 0.0, False) is None                 # S singular
    assert fu(st[:-1] + ((0.0,) * 36,), 1.0, 1.0, 1.0, 1e-3, False) is None
    assert fu(st, 1, 1.0, 1.0, 1e-3, False) is None
    assert fu(st, 1.0, 1.0, 1.0, 1e-3, 0) is None


@pytest.mark.parametrize("arrival", [False, True])
def test_every_fix_record_has_the_log_fields_in_their_order(arrival):
    """Every record the predictor gives (a fix before the first tick, on
    time, ahead of the last tick, delayed with and without a fix after it,
    older than the history, and with apply_at_arrival) has exactly
    FIX_FIELDS in that order, so the level's fix log copies it; the rows
    logged are the rows built key by key."""
    from execution.level import FIX_FIELDS, _FIX_ROW
    p = dataclasses.replace(DEFAULT, apply_at_arrival=arrival)
    recs = []
    lvl = ExecutionLevel(p, fix_log=recs.append, clock=lambda: 0.0)
    pred = lvl.predictor
    seen = []
    for name in ("add_fix", "step"):
        fn = getattr(pred, name)

        def spy(*a, _fn=fn, **k):
            out = _fn(*a, **k)
            for r in (out if isinstance(out, list) else [out]):
                if r is not None:
                    seen.append(r)
            return out
        setattr(pred, name, spy)
    nav = {"t": 0.0, "mode": "hold", "X_com": 1.0, "Y_com": -0.5, "psi_com": 0.4,
           "depth_com": 0.4, "fix": True, "fix_t": 0.0, "fix_X": 0.9, "fix_Y": -0.4,
           "fix_var": 1e-3}
    lvl.on_nav(dict(nav))                       # before the first tick
    rng = random.Random(9)
    for k in range(1, 700):
        t = round(0.1 * k, 10)
        nav["t"] = t
        nav["fix"] = k % 7 == 0
        delay = rng.choice([0.05, 0.35, 1.1, 2.5]) if k != 500 else 45.0   # ahead .. stale
        nav.update(fix_t=t - delay, fix_X=rng.gauss(1.0, 0.05), fix_Y=rng.gauss(-0.5, 0.05))
        lvl.on_nav(dict(nav))
        lvl.on_sensors({"t": t, "psi": 0.4, "r": 0.0, "depth": 0.4})
    assert len(seen) > 90 and pred.stale_fixes >= (0 if arrival else 1)
    for r in seen:
        assert tuple(r) == FIX_FIELDS, tuple(r)
    assert len(recs) == len(seen)
    for row, r in zip(recs, seen):
        want = dict(zip(FIX_FIELDS, _FIX_ROW(r)))
        assert type(row) is dict and tuple(row) == FIX_FIELDS and bits(row) == bits(want)
