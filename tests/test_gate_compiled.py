"""The fix gates with their state compiled (execution/_predictor.c ``gate``,
`execution.predictor.Predictor._gate`) against the Python lines
(`Predictor._gate_python`): on random fixes and states, with the gates, the
thrust scale and the current latch on and off, the same answer and the same
predictor state after every call (the innovations' and NIS deques, the
thrust scale and the compiled interval's copy of it, the latch, the
consistency history, the counters); None, with nothing changed, where the
Python lines must run."""

from __future__ import annotations

import copy
import dataclasses
import random

import pytest

from execution import predictor_c
from execution import predictor as pm
from execution.params import load_params
from execution.predictor import Predictor

from compiled_helpers import assert_no_objects_left
from compiled_helpers import float_bytes as bits  # floats by their bytes

DEFAULT = load_params()
GATE = predictor_c.GATE

pytestmark = pytest.mark.skipif(GATE is None, reason="the compiled gate is not in use here")


def gate_state(q):
    """Everything the gate reads or writes of a predictor, as bits."""
    latch = q._latch
    lt = None if latch is None else (list(latch._win), list(latch._innov), latch._run, latch._seen,
                                     latch.on, latch.fixes_to_on)
    return bits((list(q._innov), q.innovations_added, q.fixes, list(q._nis), q._q_f_scale, q._engage,
                 q._cons, q._rejects, q.rejected_fixes, lt)) + (bytes(q._cint._kb),)


def random_state(rng):
    """A prior state tuple (the record's state part) with a random position,
    covariance and corrections."""
    X, Y = rng.uniform(-3.0, 3.0), rng.uniform(-3.0, 3.0)
    v = rng.choice([1e-4, 1e-3, 1e-2, 0.0, 0.3])
    c01 = rng.choice([0.0, 0.3 * v, -0.2 * v, v, 2.0 * v])   # sometimes singular or indefinite
    C = (v, c01, 0.0, 0.0, c01, rng.choice([v, 0.5 * v, 0.0]), 0.0, 0.0,
         0.0, 0.0, 1e-3, 0.0, 0.0, 0.0, 0.0, 1e-3)
    st = [X, Y, 0.01, -0.02, 0.0, 0.0, 0.0, 1.0, False, 0.0, 0.0, 0.0, 0.0, C,
          rng.gauss(0.0, 0.1), rng.gauss(0.0, 0.1), 0.0, 0.0, None]
    return tuple(st)


PARAMS = [
    DEFAULT,
    dataclasses.replace(DEFAULT, kf_gate_nis_chi2=9.21, kf_consistency_gate_m=0.3),
    dataclasses.replace(DEFAULT, kf_gate_nis_chi2=5.99, kf_consistency_gate_m=0.1,
                        kf_consistency_scope="station", kf_gate_max_rejects=1),
    dataclasses.replace(DEFAULT, kf_thrust_adapt_fixes=0, kf_current_auto=False),
    dataclasses.replace(DEFAULT, kf_current_auto_mean_alpha=0.0, kf_current_auto_nis=1.5,
                        kf_consistency_fixes=7, kf_consistency_min_fixes=1),
]


@pytest.mark.parametrize("case", range(len(PARAMS)))
def test_the_gate_is_the_python_one_with_its_state(case):
    """Two predictors, the compiled gate on one and the Python lines on the
    other, 4 000 random fixes each (in time order with ties and some out of
    order, near and far, singular S): the same answers and the same state
    after every one."""
    p = PARAMS[case]
    a, b = Predictor(p), Predictor(p)
    assert a._cint is not None and b._cint is not None
    rng = random.Random(100 + case)
    T = 5.0
    answered = 0
    for k in range(4000):
        T = round(T + rng.choice([0.0, 0.1, 1.0, 2.3, 4.4, -0.5]), 6)
        state = random_state(rng)
        near = rng.random() < 0.8
        Xv = state[0] + (rng.gauss(0.0, 0.03) if near else rng.uniform(-2.0, 2.0))
        Yv = state[1] + (rng.gauss(0.0, 0.03) if near else rng.uniform(-2.0, 2.0))
        var = rng.choice([None, 1e-3, 4e-4, 2e-3])
        station = rng.random() < 0.3
        if rng.random() < 0.7:
            a.fixes += 1
            b.fixes += 1
        r = a._r_used(var)
        got = GATE(a, state, T, Xv, Yv, r, station)
        want = b._gate_python(state, T, Xv, Yv, var, station)
        assert got is not None, k
        answered += 1
        assert bits(got) == bits(want), k
        assert type(got[0]) is type(want[0]) and type(got[1]) is type(want[1])
        assert gate_state(a) == gate_state(b), k
        if a._engage:                    # what the next public call does: the latch has served
            a._engage = b._engage = False
    assert answered == 4000
    if p.kf_gate_nis_chi2 < float("inf"):
        assert a.rejected_fixes > 50


def test_the_gate_through_the_predictor_takes_the_compiled_path():
    """`Predictor._gate` answers through the compiled gate (its result, the
    Python lines not run) where it applies."""
    q = Predictor(DEFAULT)
    called = []
    orig = q._gate_python
    q._gate_python = lambda *a: called.append(a) or orig(*a)
    state = random_state(random.Random(1))
    q._gate(state, 1.0, state[0], state[1], 1e-3, False)
    assert not called
    q._cint = None
    q._gate(state, 1.5, state[0], state[1], 1e-3, False)
    assert len(called) == 1


@pytest.mark.parametrize("change", ["inflate", "follow_last", "int_T", "int_r", "station_int", "short_state",
                                    "int_cov", "nan_cons", "no_cint", "int_param", "int_fixes"])
def test_the_gate_declines_before_it_changes_anything(change):
    """Where the Python lines must run, None, and the predictor as it was."""
    p = DEFAULT
    if change == "inflate":
        p = dataclasses.replace(p, kf_gate_action="inflate")
    elif change == "follow_last":
        p = dataclasses.replace(p, kf_consistency_follow_last=True)
    elif change == "int_param":
        p = dataclasses.replace(p, kf_consistency_window_s=13)      # an int where a float is usual
    q = Predictor(p)
    q.fixes = 3
    rng = random.Random(3)
    for i in range(6):                   # a history to judge on
        st = random_state(rng)
        assert GATE(q, st, 1.0 + i, st[0], st[1], 1e-3, False) is not None or change in (
            "inflate", "follow_last", "int_param")
    state = random_state(rng)
    args = [q, state, 9.0, state[0] + 0.01, state[1], 1e-3, False]
    if change == "int_T":
        args[2] = 9
    elif change == "int_r":
        args[5] = 1
    elif change == "station_int":
        args[6] = 0
    elif change == "short_state":
        args[1] = state[:14]
    elif change == "int_cov":
        C = list(state[13])
        C[0] = 1
        args[1] = state[:13] + (tuple(C),) + state[14:]
    elif change == "nan_cons":
        q._cons.append((8.5, float("nan"), 0.0, True))
    elif change == "no_cint":
        q._cint = None
    elif change == "int_fixes":
        q.fixes = 3.0
    before = gate_state(q) if q._cint is not None else None
    assert GATE(*args) is None
    if before is not None:
        assert gate_state(q) == before


def test_the_gate_leaves_no_references_behind():
    """100 000 gate calls (answered and declined): the objects it makes are
    freed (the live object count flat)."""
    q = Predictor(DEFAULT)
    rng = random.Random(9)
    states = [random_state(rng) for _ in range(50)]

    def run(n):
        for i in range(n):
            st = states[i % 50]
            GATE(q, st, 10.0 + 0.1 * i, st[0] + 0.01, st[1], 1e-3, i % 3 == 0)
            GATE(q, st, 10, st[0], st[1], 1e-3, False)          # declined
            q._engage = False
    assert_no_objects_left(run, 50000)
