"""The usual delayed fix in one compiled call (execution/_predictor.c
``fix_new``, `execution.predictor_c.FIX_NEW`, bound as
`execution.predictor._FIX_NEW`) against the Python lines it stands for
(`Predictor.add_fix` -> `_replay_fix` -> `_replay_new`, with the other
compiled parts, and the Python reference without them): the same fix
records, history, counters and exceptions bit for bit on random fixes (at a
tick's time, between ticks, rejected by the gates, older than the history,
ahead of the last tick, fix_var 0, non-finite), the five_pose playback's fix
log, None before anything changed where the Python lines must run, and no
reference left behind."""

from __future__ import annotations

import dataclasses
import gc
import math
import os
import random
import subprocess
import sys

import pytest

from compiled_helpers import assert_no_objects_left, float_bytes
from execution import predictor as pm
from execution import predictor_c
from execution.level import ExecutionLevel
from execution.params import load_params
from execution.predictor import Predictor

pytestmark = pytest.mark.skipif(pm._FIX_NEW is None, reason="the compiled fix_new is not built")

DEFAULT = load_params()
GATED = dataclasses.replace(DEFAULT, kf_gate_nis_chi2=9.21, kf_consistency_gate_m=0.3)
REPORTED = dataclasses.replace(GATED, fix_var_source="reported")
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def state_of(pred):
    """Everything of a predictor that a fix reads or writes, as exact bits."""
    return float_bytes((pred._hist, pred._applied, pred._pending, pred.fixes, pred.stale_fixes,
                        pred.current_updates, pred.rejected_fixes, pred._cons, pred._rejects,
                        tuple(pred._innov), pred.innovations_added, tuple(pred._nis),
                        pred._q_f_scale, pred._engage, pred._init,
                        bytes(pred._cint.constants) if pred._cint is not None else None))


def outcome(fn, *args):
    """fn(*args) as exact bits, or the exception it raised (type and text)."""
    try:
        return ("ok", _rec_bits(fn(*args)))
    except Exception as exc:           # noqa: BLE001 - the same error from both is the test
        return ("error", type(exc).__name__, str(exc))


def _rec_bits(rec):
    return None if rec is None else (type(rec).__name__, float_bytes(list(rec.items())))


def three(params):
    """Three predictors: the compiled fix_new, the compiled parts without it
    (a method on the instance: fix_new declines, the lines run), the Python
    reference."""
    a, b, c = Predictor(params), Predictor(params), Predictor(params)
    b._replay_new = b._replay_new
    c._cint = None
    return a, b, c


def counted_fix_new(monkeypatch):
    """Count fix_new's answers (records, declines)."""
    n = {"rec": 0, "none": 0}
    orig = pm._FIX_NEW

    def counted(*args):
        got = orig(*args)
        n["rec" if got is not None else "none"] += 1
        return got
    monkeypatch.setattr(pm, "_FIX_NEW", counted)
    return n


def drive(preds, rng, ticks, fix_every=3):
    """The same random ticks and fixes into each predictor: the outcome of
    every add_fix and the state after it the same bits."""
    t, psi = 0.0, 0.3
    for k in range(ticks):
        t = round(t + 0.1, 10)
        psi += rng.uniform(-0.05, 0.05)
        for p in preds:
            p.step(t, psi, 0.01)
            p.set_control(12.0, 3.0, -2.0, quiet=k % 7 < 4, screws=(10.0, 14.0),
                          station=k % 11 < 3)
        if k % fix_every:
            continue
        kind = rng.random()
        if kind < 0.35:
            T = round(t - 0.1 * rng.choice([0, 1, 2, 5, 12]), 10)     # at a stored tick's time
        elif kind < 0.7:
            T = t - rng.uniform(0.0, 1.5)                              # between ticks
        elif kind < 0.8:
            T = t - rng.uniform(40.0, 80.0)                            # older than the history
        elif kind < 0.85:
            T = t + 0.05                                               # ahead: pending
        else:
            T = t - rng.uniform(0.0, 0.3)
        X = rng.gauss(0.5, 0.1) if rng.random() < 0.85 else rng.uniform(-6.0, 6.0)
        Y = rng.gauss(-0.3, 0.1)
        var = rng.choice([1e-3, 4e-4, 0.0, None])
        if rng.random() < 0.02:
            X = rng.choice([math.nan, math.inf])
        got = [outcome(p.add_fix, T, X, Y, var) for p in preds]
        assert got[0] == got[1] == got[2], (k, T, got)
        states = [state_of(p)[:-1] for p in preds]
        assert states[0] == states[1] == states[2], k


@pytest.mark.parametrize("seed, params", [(1, DEFAULT), (2, GATED), (3, REPORTED), (4, GATED)])
def test_random_fixes_are_the_python_lines(seed, params, monkeypatch):
    """Random ticks with fixes at a tick's time, between ticks, rejected,
    stale, ahead, fix_var 0 and None, non-finite: the three predictors give
    the same records, exceptions and state; fix_new made most fixes."""
    n = counted_fix_new(monkeypatch)
    preds = three(params)
    drive(preds, random.Random(seed), 1000)
    assert n["rec"] > 100, n
    assert preds[0].fixes == preds[2].fixes > 60
    if params is not DEFAULT:
        assert preds[0].rejected_fixes > 5


def test_levels_fix_logs_are_the_python_ones(monkeypatch):
    """Whole levels (on_nav with its fixes, on_sensors) over 2 000 ticks:
    the replies, the fix log and the history the same bits with fix_new,
    without it and on the Python code."""
    n = counted_fix_new(monkeypatch)
    logs = ([], [], [])
    lv = [ExecutionLevel(GATED, fix_log=logs[i].append, clock=lambda: 0.0) for i in range(3)]
    lv[1].predictor._replay_new = lv[1].predictor._replay_new
    c = lv[2]
    c._law.k = c._law.compiled = None
    c.predictor._cint = None
    c._tick_c = c._estimate_c = c._sensors_c = None
    rng = random.Random(9)
    psi = 0.3
    for k in range(1, 2000):
        t = round(0.1 * k, 10)
        psi += rng.uniform(-0.02, 0.02)
        nav = {"t": t, "mode": "hold", "X_com": 1.0, "Y_com": -0.5, "psi_com": 0.4,
               "depth_com": 0.4, "fix": False}
        if k > 5 and k % 4 == 1:
            back = rng.choice([0, 1, 3, 8])
            fix_t = round(0.1 * (k - back), 10) if rng.random() < 0.7 else t - rng.uniform(0, 1)
            X = rng.gauss(1.0, 0.05) if rng.random() < 0.9 else rng.uniform(-5.0, 5.0)
            nav.update(fix=True, fix_t=fix_t, fix_X=X, fix_Y=rng.gauss(-0.5, 0.05),
                       fix_var=rng.choice([1e-3, 4e-4, 0.0]))
        outs = [float_bytes(list(lvl.on_nav(dict(nav)).items())) for lvl in lv]
        assert outs[0] == outs[1] == outs[2], k
        s = {"t": t, "psi": psi, "r": 0.0, "depth": 0.4}
        outs = [float_bytes(list(lvl.on_sensors(dict(s)).items())) for lvl in lv]
        assert outs[0] == outs[1] == outs[2], k
    assert float_bytes(logs[0]) == float_bytes(logs[1]) == float_bytes(logs[2])
    assert len(logs[0]) > 400 and n["rec"] > 300, (len(logs[0]), n)
    hs = [float_bytes(lvl.predictor._hist) for lvl in lv]
    assert hs[0] == hs[1] == hs[2]


def _ready(params=DEFAULT, ticks=30):
    """A predictor with a history of ticks and a few fixes applied."""
    p = Predictor(params)
    psi = 0.2
    for k in range(1, ticks):
        psi += 0.01
        p.step(round(0.1 * k, 10), psi, 0.01)
        p.set_control(10.0, 2.0, -1.0, quiet=True)
    return p


SPEC = pm._FIX_NEW.args[0] if pm._FIX_NEW is not None else None


def _declines(p, T, X=0.1, Y=0.2, var=1e-3):
    before = state_of(p)
    got = predictor_c.FIX_NEW(SPEC, p, T, X, Y, var)
    assert got is None
    assert state_of(p) == before


def test_it_declines_before_anything_changes(monkeypatch):
    """None, and the predictor untouched, wherever add_fix's own lines must
    run; a record where they need not."""
    p = _ready()
    t_last = p._hist[-1][0]
    _declines(Predictor(DEFAULT), 0.1)                    # no history
    _declines(p, t_last + 0.05)                           # ahead of the last tick
    _declines(p, p._hist[0][0] - 1.0)                     # older than the history
    for bad in (math.nan, math.inf, 1, True, None):
        _declines(p, bad)                                 # T not an exact finite float
    _declines(p, t_last - 0.25, X=math.nan)
    _declines(p, t_last - 0.25, var=1)                    # var an int
    p._engage = True
    _declines(p, t_last - 0.25)
    p._engage = False
    p._one_fix_path = False
    _declines(p, t_last - 0.25)
    p._one_fix_path = True
    cint = p._cint
    p._cint = None
    _declines(p, t_last - 0.25)
    p._cint = cint
    p._applied.append((t_last - 0.05, 0.0, 0.0, 1e-3, 1.0))   # a fix applied after t_j
    _declines(p, t_last - 0.25)
    p._applied.pop()
    p._gate = p._gate                                     # a method on the instance
    _declines(p, t_last - 0.25)
    del p._gate
    q = _ready(dataclasses.replace(DEFAULT, apply_at_arrival=True))
    _declines(q, q._hist[-1][0] - 0.25)

    class Sub(Predictor):
        pass
    s = Sub(DEFAULT)
    s.step(0.1, 0.0, 0.0)
    s.step(0.2, 0.0, 0.0)
    _declines(s, 0.15)
    monkeypatch.setattr(Predictor, "_gate", lambda self, *a: (1, 1.0, 0.0, -1.0))
    _declines(p, t_last - 0.25)
    monkeypatch.undo()
    got = predictor_c.FIX_NEW(SPEC, p, t_last - 0.25, 0.1, 0.2, 1e-3)
    assert type(got) is pm.FixRecord and tuple(got) == ("t_detect", "t_applied", "X_v", "Y_v", "X_hat_before", "Y_hat_before",
                       "X_hat_after", "Y_hat_after", "u_hat_before", "v_hat_before",
                       "u_hat_after", "v_hat_after", "R_m2", "accepted", "nis", "gate_dist_m")
    with pytest.raises(TypeError):
        predictor_c.FIX_NEW((1, 2), p, 0.1, 0.1, 0.2, None)
    with pytest.raises(TypeError):
        predictor_c.FIX_NEW(SPEC, p, 0.1)


def test_a_fix_rejected_by_the_gates_and_one_at_fix_var_0():
    """A far outlier rejected (the estimate unchanged, the counters as the
    Python lines leave them) and a fix of variance 0, against the Python
    reference."""
    for params, X, var in ((GATED, 40.0, 1e-3), (REPORTED, 0.3, 0.0), (DEFAULT, 0.3, 0.0)):
        a, c = _ready(params), _ready(params)
        c._cint = None
        T = a._hist[-1][0] - 0.35
        ra = predictor_c.FIX_NEW(SPEC, a, T, X, 0.1, var)
        rc = c.add_fix(T, X, 0.1, var)
        assert _rec_bits(ra) == _rec_bits(rc)
        assert state_of(a)[:-1] == state_of(c)[:-1]
        if params is GATED:
            assert ra["accepted"] == 0 and a.rejected_fixes == 1


def test_errors_raised_inside_are_the_python_ones():
    """A gate that raises (a meddling _gate_python, reached where the compiled
    gate declines) raises the same error through fix_new as through the
    lines."""
    a, b = _ready(), _ready()
    b._replay_new = b._replay_new

    def broken(*args):
        raise RuntimeError("gate broke")
    for p in (a, b):
        p._gate_python = broken
        p.p = dataclasses.replace(p.p, kf_gate_action="inflate")   # the compiled gate declines
    T = a._hist[-1][0] - 0.35
    assert outcome(a.add_fix, T, 0.1, 0.2, 1e-3) == outcome(b.add_fix, T, 0.1, 0.2, 1e-3) == \
        ("error", "RuntimeError", "gate broke")


def test_no_references_are_left_behind():
    """Many fixes through fix_new leave no live objects behind."""
    p = _ready(dataclasses.replace(GATED, kf_current_auto=False), ticks=60)
    rng = random.Random(4)
    t_last = p._hist[-1][0]

    def run(n):
        for _ in range(n):
            got = predictor_c.FIX_NEW(SPEC, p, t_last - rng.choice([0.0, 0.1, 0.35]),
                                      rng.gauss(0.0, 0.05), rng.gauss(0.0, 0.05), 1e-3)
            assert got is not None
            del p._applied[:]
            while len(p._cons) > 8:
                p._cons.pop(0)
    assert_no_objects_left(run, 3000)
    gc.collect()


@pytest.mark.process
def test_the_five_pose_playback_takes_it():
    """The five_pose seed-1 playback (engine.scripted, no SWI-Prolog) with
    fix_new and with PHOENIX_EXEC_COMPILED=0: the same fixes.csv, and fix_new
    made its fixes."""
    data = os.path.join(ROOT, "tests", "data", "five_pose_seed1_directives.json")
    texts = []
    for compiled in ("1", "0"):
        run_dir = os.path.join(os.environ.get("TMPDIR", "/tmp"), f"fixnew_{os.getpid()}_{compiled}")
        env = dict(os.environ, PHOENIX_EXEC_COMPILED=compiled, PYTHONHASHSEED="0",
                   PYTHONPATH=ROOT, PHOENIX_ROOT=ROOT)
        subprocess.run([sys.executable, "-m", "engine.scripted", "run", data, "--run-dir", run_dir],
                       env=env, cwd=ROOT, check=True, capture_output=True, timeout=600)
        with open(os.path.join(run_dir, "fixes.csv"), encoding="utf-8") as fh:
            texts.append(fh.read())
    assert texts[0] == texts[1] and texts[0].count("\n") > 30


def _meddle(pred, probe, action):
    """pred's dict remade with a key first in ``probe``'s probe sequence
    that, the first time it is compared (a lookup of ``probe``), runs
    ``action``: Python code run inside a dict lookup, as a meddling
    ``__eq__`` does."""

    class Meddler:
        armed = False

        def __hash__(self):
            return hash(probe)

        def __eq__(self, other):
            if self.armed:
                self.armed = False
                action()
            return False
    m = Meddler()
    d = {m: 0}
    d.update(pred.__dict__)
    pred.__dict__ = d
    m.armed = True


def _twins(params=DEFAULT):
    """Two ready predictors: fix_new's, and one whose fix_new declines (the
    lines, with the other compiled parts)."""
    a, b = _ready(params), _ready(params)
    b._replay_new = b._replay_new
    return a, b


def test_a_record_time_replaced_inside_a_lookup():
    """Record j's time replaced by an equal new float inside a lookup after
    fix_new read it (the old one freed, its memory taken by another float):
    the state carried to T from the time the record had, as the lines do."""
    got = []
    for p in _twins():
        j = len(p._hist) - 4
        rec = p._hist[j]
        rec[0] = float(repr(rec[0]))            # only the record holds it
        T = rec[0] + 0.03
        junk, base = [], rec[0] + 0.25

        def action(rec=rec, junk=junk, base=base):
            rec[0] = float(repr(rec[0]))        # the same time, the old float freed
            junk.append(base * 1.0)             # a new float: the freed one's memory
        _meddle(p, "_gain", action)
        got.append((outcome(p.add_fix, T, 0.1, 0.2, 1e-3), state_of(p)[:-1]))
    assert got[0] == got[1]


def test_the_first_record_time_replaced_inside_a_lookup():
    """The first record's time replaced by an int inside the lookup of
    self.p: the fix is then older than the history (stale), as the lines
    see it, not the history's."""
    got = []
    for p in _twins():
        hist = p._hist
        T = hist[-1][0] - 0.35

        def action(hist=hist):
            hist[0][0] = 10 ** 6
        _meddle(p, "p", action)
        got.append((outcome(p.add_fix, T, 0.1, 0.2, 1e-3), p.stale_fixes,
                    float_bytes(p._hist[1:]), float_bytes(p._applied)))
    assert got[0] == got[1] and got[0][1] == 1


def test_a_replaced_gate_answering_short(monkeypatch):
    """A replaced GATE answering (accepted, r_scale) only: the update, its
    counter and the applied fix made before the record's g[2] raises, as in
    the lines."""
    monkeypatch.setattr(predictor_c, "GATE", lambda *a: (1, 1.0))
    got = []
    for p in _twins():
        T = p._hist[-1][0] - 0.35
        got.append((outcome(p.add_fix, T, 0.1, 0.2, 1e-3), state_of(p)[:-1]))
    assert got[0] == got[1] and got[0][0][1] == "IndexError"


def test_a_replaced_find_answering_a_huge_index(monkeypatch):
    """A replaced FIND answering an index no list has: the lines' IndexError."""
    monkeypatch.setattr(predictor_c, "FIND", lambda hist, T: 10 ** 30)
    got = []
    for p in _twins():
        T = p._hist[-1][0] - 0.35
        got.append((outcome(p.add_fix, T, 0.1, 0.2, 1e-3), state_of(p)[:-1]))
    assert got[0] == got[1] and got[0][0][1] == "IndexError"
