"""The zero-mean test of the recent fix innovations (execution.innovation_test)
and its use as the gate of the station slope (ExecutionParams.
station_lambda_test_*, execution/level.py).

Against closed forms: Student's t quantile for 1 and 2 degrees of freedom,
the false-alarm rate alpha of zero-mean noise (Monte Carlo, within 4 of its
binomial standard errors) and the power against a constant drift of k sigma
(the noncentral t distribution, a second method).
"""

from __future__ import annotations

import math
import random
import subprocess
import sys

import numpy as np
import pytest
from scipy import stats

from execution import innovation_test as it
from execution.params import ParamsError, load_params
from execution.predictor import Predictor
from tests.test_execution_station_lambda import (LAM_ST, LAM_T2, expected,
                                                 first_hold_tick, params, surf)


def test_threshold_against_the_closed_form_quantiles():
    # 1 dof: t_p = tan(pi (p - 1/2)); 2 dof: t_p = (2p - 1) / sqrt(2 p (1 - p))
    for alpha in (0.05, 0.2, 0.5):
        p = 1.0 - 0.5 * (1.0 - math.sqrt(1.0 - alpha))
        assert it.t_threshold(2, alpha) == pytest.approx(
            math.tan(math.pi * (p - 0.5)), rel=1e-9)
        assert it.t_threshold(3, alpha) == pytest.approx(
            (2 * p - 1) / math.sqrt(2 * p * (1 - p)), rel=1e-9)


def test_threshold_is_scipy_stats_quantile_bit_for_bit():
    # the level reads scipy.special's stdtrit (a lighter import); it must be
    # the very double scipy.stats' Student t quantile gives, so that no
    # station decision (and no log) moves with the import
    rng = random.Random(5)
    for _ in range(2000):
        n, alpha = rng.randint(2, 400), rng.uniform(1e-6, 0.999)
        q = 1.0 - 0.5 * it.axis_level(alpha)
        assert it.t_threshold(n, alpha) == float(stats.t.ppf(q, n - 1))


@pytest.mark.process
def test_the_level_does_not_import_scipy_stats():
    # a fresh interpreter: building the execution level leaves scipy.stats out
    code = ("import sys, execution.service; "
            "print('scipy.stats' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                         check=True)
    assert out.stdout.strip() == "False"


def test_t_statistic_hand_computed():
    # mean 2, s = 1 (n - 1), n = 3: t = 2 / (1 / sqrt 3)
    assert it.t_statistic([1.0, 2.0, 3.0]) == pytest.approx(2 * math.sqrt(3))
    assert it.t_statistic([0.0, 0.0]) == 0.0
    assert it.t_statistic([0.5, 0.5, 0.5]) == math.inf


@pytest.mark.parametrize("n, alpha, scale", [(4, 0.2, 1.0), (6, 0.1, 3.0),
                                             (10, 0.05, 0.2)])
def test_zero_mean_noise_fails_at_the_stated_rate(n, alpha, scale):
    # the t test uses the sample's spread: a mis-scaled S (scale != 1)
    # leaves the rate alone
    rng = np.random.default_rng(7)
    trials = 20000
    thr = it.t_threshold(n, alpha)
    e = rng.normal(0.0, scale, size=(trials, n, 2))
    fails = sum(not it.noise_limited([tuple(r) for r in e[k]], n, alpha, thr)
                for k in range(trials))
    se = math.sqrt(alpha * (1 - alpha) / trials)
    assert abs(fails / trials - alpha) < 4 * se


@pytest.mark.parametrize("k", [1.0, 2.0, 3.0])
def test_a_constant_drift_of_k_sigma_fails_as_the_noncentral_t_says(k):
    n, alpha, trials = 4, 0.2, 20000
    thr = it.t_threshold(n, alpha)
    rng = np.random.default_rng(13)
    e = rng.normal(0.0, 1.0, size=(trials, n, 2))
    e[:, :, 0] += k                        # the model drifts on X only
    fails = sum(not it.noise_limited([tuple(r) for r in e[k_]], n, alpha, thr)
                for k_ in range(trials))
    # X passes with P(|T'| <= thr), T' noncentral t (n - 1 dof, k sqrt n);
    # Y passes with 1 - alpha_axis; independent
    a_ax = it.axis_level(alpha)
    nct = stats.nct(n - 1, k * math.sqrt(n))
    p_pass = (nct.cdf(thr) - nct.cdf(-thr)) * (1 - a_ax)
    se = math.sqrt(p_pass * (1 - p_pass) / trials)
    assert abs((1 - fails / trials) - p_pass) < 4 * se
    if k >= 2.0:
        assert fails / trials > 0.75
    # a drift with no scatter at all always fails
    assert not it.noise_limited([(k, 0.1), (k, -0.1)] * n, n, alpha, thr)


def test_too_few_innovations_are_not_noise():
    assert not it.noise_limited([(0.1, -0.2)] * 3, 4, 0.2)


def test_the_level_keeps_table_2_while_the_innovations_drift(monkeypatch):
    com = (0.06, -0.04, 0.3)
    drift = tuple((1.0 + 0.1 * (i % 2), 0.3 * (-1) ** i) for i in range(4))
    noise = ((0.9, -0.4), (-1.1, 0.2), (0.3, 0.8), (-0.2, -0.7))
    p = params(station_lambda_test_fixes=4)
    monkeypatch.setattr(Predictor, "innovations", property(lambda self: drift))
    out = first_hold_tick(p, com)
    assert surf(out) == pytest.approx(expected(out, com, LAM_T2), abs=1e-12)
    monkeypatch.setattr(Predictor, "innovations", property(lambda self: noise))
    out = first_hold_tick(p, com)
    assert surf(out) == pytest.approx(expected(out, com, LAM_ST), abs=1e-12)
    # off (0): no test, the station slope as before
    monkeypatch.setattr(Predictor, "innovations", property(lambda self: drift))
    out = first_hold_tick(params(), com)
    assert surf(out) == pytest.approx(expected(out, com, LAM_ST), abs=1e-12)


def test_the_predictor_keeps_the_normalised_innovations():
    p = load_params(overrides={"execution": {"station_lambda_test_fixes": 3}})
    pr = Predictor(p)
    pr.step(0.0, 0.0, 0.0)
    rec = pr.add_fix(0.0, 0.02, -0.01, var=1e-3)
    (nx, ny), = pr.innovations
    # e / sqrt(C_pp + R), the same S as the gate's nis
    assert nx * nx + ny * ny == pytest.approx(rec["nis"], rel=1e-9)
    assert nx > 0 > ny
    for i in range(5):
        pr.add_fix(0.0, 0.0, 0.0, var=1e-3)
    assert len(pr.innovations) == 3


@pytest.mark.parametrize("key, bad", [("station_lambda_test_fixes", 1),
                                      ("station_lambda_test_fixes", -2),
                                      ("station_lambda_test_fixes", 2.5),
                                      ("station_lambda_test_alpha", 0.0),
                                      ("station_lambda_test_alpha", 1.0)])
def test_bad_values_are_refused_by_name(key, bad):
    with pytest.raises(ParamsError, match=key):
        params(**{key: bad})


def test_default_and_paper_mode():
    # the default gates the station slope on the last 4 innovations; the
    # paper's method has no station slope and no test
    import tomllib
    from pathlib import Path
    assert load_params().station_lambda_test_fixes == 4
    assert load_params().station_lambda_test_alpha == 0.05
    paper = tomllib.loads((Path(__file__).resolve().parents[1] / "config" / "paper_mode.toml")
                          .read_text(encoding="utf-8"))
    assert paper["execution"]["station_lambda_test_fixes"] == 0
