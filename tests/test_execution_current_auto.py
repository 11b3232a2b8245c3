"""The current state switched on by the fixes (``kf_current_auto``,
execution/predictor.py ``CurrentLatch``).

Checked against: hand-built NIS sequences for the latch; the chi-square
distribution of a consistent filter's NIS (2 degrees of freedom) for the
false-alarm rate, by Monte Carlo against the rate documented in
docs/ESTIMATION.md; a filter in a still world with fixes of exactly the
variance it assumes; a filter in a constant current; and the default
filter (switch off), whose every number the mode must give before it
switches.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

from execution.params import ParamsError, load_params
from execution.predictor import CurrentLatch, Predictor

DT = 0.1
#: false-alarm rate per fix of the NIS-only latch (6 fixes, 4.0, 6 in a row) on
#: independent chi-square(2) NIS values, measured by a 2e6-fix Monte Carlo
#: (docs/ESTIMATION.md, "Switching the current state on by itself")
FA_RATE = 6.2e-4


def params(**kw):
    base = dict(fix_mode="kalman", kf_current_auto=True, current_estimation=True,
                lag_compensation=False, fix_var_source="fixed", kf_fix_var_m2=1e-3,
                kf_thrust_accel_s=0.0)
    base.update(kw)
    return load_params(overrides={"execution": base})


def test_latch_hand_built_sequences():
    L = CurrentLatch(3, 4.0, 2)
    # a full window is needed: two huge values are not yet a mean of 3
    assert not L.update(100.0) and not L.update(100.0)
    assert not L.update(0.0)          # mean 66.7 > 4: run 1
    assert L.update(0.0)              # mean 33.3 > 4: run 2 -> on
    assert L.fixes_to_on == 4
    # latched: a consistent filter afterwards does not switch it off
    for _ in range(50):
        assert L.update(0.0)
    L = CurrentLatch(3, 4.0, 3)
    # the mean at the threshold is not above it; a run broken is restarted
    for x in (4.0, 4.0, 4.0, 4.0, 5.0, 5.0, 0.0, 5.0, 5.0, 5.0):
        L.update(x)
    # means from the 3rd fix: 4, 4, 4.33, 4.67, 3.33, 3.33, 3.33, 5: runs
    # 0, 0, 1, 2, 0, 0, 0, 1
    assert not L.on
    assert not L.update(5.0)           # run 2
    assert L.update(5.0) and L.fixes_to_on == 12


def test_false_alarm_rate_of_the_nis_only_latch():
    """Independent chi-square(2) NIS values (a consistent filter): with the
    latch re-armed after each alarm, the alarms per fix match the
    documented rate within the Monte Carlo's spread (4 sigma)."""
    p = load_params()
    rng = np.random.default_rng(20261216)
    n = 200_000
    x = rng.chisquare(2, n)
    alarms = 0
    L = CurrentLatch(6, 4.0, 6)
    for v in x:
        if L.update(float(v)):
            alarms += 1
            L = CurrentLatch(6, 4.0, 6)
    expected = FA_RATE * n
    assert abs(alarms - expected) < 4.0 * math.sqrt(expected), alarms


def still_run(p, n_fix, cur=(0.0, 0.0), seed=7, every=40):
    """A vehicle at rest (no thrust) drifting with ``cur`` m/s; a fix every
    ``every`` ticks with Gaussian noise of the filter's own R."""
    rng = np.random.default_rng(seed)
    pr = Predictor(p)
    sd = math.sqrt(p.kf_fix_var_m2)
    out = []
    for i in range(n_fix * every):
        t = round(i * DT, 10)
        pr.step(t, 0.0, 0.0)
        pr.set_control(0.0, 0.0, 0.0)
        if i % every == 0 and i:
            X, Y = cur[0] * t, cur[1] * t
            pr.add_fix(t, X + sd * rng.standard_normal(), Y + sd * rng.standard_normal())
        out.append((pr.estimate(), pr.current, pr.current_in_state))
    return pr, out


def test_before_the_switch_the_mode_is_the_default():
    """In a still world the mode never switches on, and every estimate is
    bit for bit that of the switch off."""
    pa, oa = still_run(params(), 150)
    pb, ob = still_run(params(kf_current_auto=False), 150)
    assert not pa.current_in_state and pa.current_switched_on_at is None
    assert oa == ob


STILL = dict(kf_accel_psd_m2_s3=0.0, kf_pos_psd_m2_s=0.0,
             kf_station_accel_psd_m2_s3=0.0, kf_station_pos_psd_m2_s=0.0)


def test_never_on_for_consistent_fixes():
    """The NIS-only latch (6 fixes, 4.0, 6 in a row, no mean test): fixes
    of exactly the assumed variance, no current, 1200 fixes (the expected
    false alarms at the documented rate, 0.7, are below one) on three
    seeds: never on."""
    for seed in (1, 2, 3):
        pr, _ = still_run(params(kf_current_auto_mean_alpha=0.0, kf_current_auto_fixes=6,
                                 kf_current_auto_nis=4.0, kf_current_auto_count=6, **STILL),
                          400, seed=seed)
        assert not pr.current_in_state


def test_rarely_on_for_consistent_fixes_with_the_defaults():
    """The default latch (with the mean test), the same still world on six
    seeds of 400 fixes: the documented 2.7e-4 alarms per fix expect 0.65 of
    the six runs to switch on; at most 4 do (Poisson, P(>= 5) = 4e-4)."""
    on = sum(still_run(params(**STILL), 400, seed=seed)[0].current_in_state
             for seed in range(1, 7))
    assert on <= 4, on


@pytest.mark.parametrize("cur", [(0.02, 0.0), (-0.015, 0.0), (0.012, 0.012)])
def test_on_for_a_constant_current_and_learnt(cur):
    """A vehicle cruising at about 0.2 m/s (the plant of
    test_execution_current_state, solve_ivp) in a constant current of
    1.5-2 cm/s with a component along the motion, a fix every 4 s with the
    filter's own noise: the switch
    closes within 15 fixes, stays on, its variance at the switch is already
    below half the initial one (the stored fixes re-applied), and the current state then learns
    the current within 5 mm/s by the 40th fix (noisy fixes, the default
    random walk). (At rest the velocity states
    absorb a steady drift, and across the motion the undamped sway rate
    does, so the NIS stays consistent and the switch stays open: it is a
    test of the model, not of the drift; docs/ESTIMATION.md.)"""
    from scipy.integrate import solve_ivp
    from test_execution_current_state import plant_rhs
    p = params()
    pr = Predictor(p)
    rng = np.random.default_rng(3)
    sd = math.sqrt(p.kf_fix_var_m2)
    s = np.array([-2.0, -1.0, 0.0, 0.0])
    on = []
    for i in range(40 * 40 + 1):
        t = round(i * DT, 10)
        pr.step(t, 0.0, 0.0)
        pr.set_control(144.0, 0.0, 0.0)
        if i % 40 == 0:
            pr.add_fix(t, float(s[0]) + sd * rng.standard_normal(),
                       float(s[1]) + sd * rng.standard_normal())
        if pr.current_in_state and not any(on):
            # the tick it switched on: the stored history's fixes were
            # re-applied, so the current is already learnt from them
            cv_at_switch = pr.current_variance
        on.append(pr.current_in_state)
        s = solve_ivp(plant_rhs, (t, t + DT), s, args=(144.0, cur), rtol=1e-10, atol=1e-12).y[:, -1]
    assert pr.current_in_state
    assert pr._latch.fixes_to_on <= 15, pr._latch.fixes_to_on
    k = on.index(True)
    assert all(on[k:])
    assert pr.current == pytest.approx(cur, abs=5e-3), pr.current
    assert max(cv_at_switch) < 0.5 * p.kf_current_initial_var_m2_s2, cv_at_switch


@pytest.mark.parametrize("key,val", [("kf_current_auto", "yes"), ("kf_current_auto", 1),
                                     ("kf_current_auto_fixes", 0), ("kf_current_auto_fixes", 2.5),
                                     ("kf_current_auto_count", 0), ("kf_current_auto_count", True),
                                     ("kf_current_auto_nis", 0.0), ("kf_current_auto_nis", -1.0),
                                     ("kf_current_auto_nis", math.inf), ("kf_current_auto_nis", math.nan),
                                     ("kf_current_auto_nis", "4")])
def test_bad_values_refused_by_name(key, val):
    with pytest.raises(ParamsError, match=key):
        load_params(overrides={"execution": {key: val}})


@pytest.mark.parametrize("other", ["kf_force_bias", "kf_lag_gain"])
def test_inert_with_the_other_augmented_states(other):
    """With kf_force_bias or kf_lag_gain the switch does nothing (their
    state takes the covariance's extra rows)."""
    pr = Predictor(params(**{other: True}))
    assert pr._latch is None and not pr.current_in_state


def test_on_by_default_but_not_in_the_paper_mode():
    assert load_params().kf_current_auto is True
    assert Predictor(load_params())._latch is not None
    from run.supervisor import load_paper_mode
    paper = load_params(overrides={"execution": load_paper_mode()["execution"]})
    assert Predictor(paper)._latch is None
