"""Predictor (eqs 4, 5) and fix update (eqs 22-24) with delayed-fix replay."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from execution.params import load_params
from execution.predictor import Predictor, fix_gain

# the paper's model (no lag, K = 1 on position) for the eq 1, 2, 24 checks;
# the lag model and the Kalman filter have their own tests
# (test_execution_lag.py, test_execution_kalman.py)
P = dataclasses.replace(load_params(), lag_compensation=False, fix_mode="reset")
DT = P.control.dt_s
VP = P.vehicle


def with_(**kw):
    return dataclasses.replace(P, **kw)


def inputs(n, seed):
    """Random per-tick control vectors (V^2) and a smooth gyro heading."""
    rng = np.random.default_rng(seed)
    ctrl = rng.uniform(-400, 400, (n, 3))
    psi = np.cumsum(rng.uniform(-0.03, 0.03, n)) + 0.4
    r = rng.uniform(-0.2, 0.2, n)
    return ctrl, psi, r


def drive(pred, ctrl, psi, r, k0, k1, fixes_at=None):
    """Tick k0..k1-1; fixes_at: {k: [(T, X, Y)]} given before tick k."""
    out = []
    for k in range(k0, k1):
        for f in (fixes_at or {}).get(k, []):
            out.append(pred.add_fix(*f))
        out.extend(pred.step(k * DT, float(psi[k]), float(r[k])))
        pred.set_control(*map(float, ctrl[k]))
    return out


def test_prediction_matches_solve_ivp():
    """Constant control, heading linear in time (so the gyro interpolation
    is exact): RK4 at 10 Hz agrees with a tight solve_ivp of eqs 1, 2, 5."""
    ux, ub, us = 300.0, 200.0, -50.0
    psi0, rate = 0.3, 0.05
    pred = Predictor(P)
    n = 80
    for k in range(n + 1):
        t = k * DT
        pred.step(t, psi0 + rate * t, rate)
        pred.set_control(ux, ub, us)

    def rhs(t, s):
        X, Y, u, v = s
        psi = psi0 + rate * t
        return [math.cos(psi) * u - math.sin(psi) * v,
                math.sin(psi) * u + math.cos(psi) * v,
                (2 * VP.alpha_x_N_V2 * ux - VP.b_x_kg_m * u * abs(u)) / VP.M_x_kg,
                (VP.alpha_y_N_V2 * (ub + us) - VP.b_y_kg_m * v * abs(v)) / VP.M_y_kg]

    sol = solve_ivp(rhs, (0, n * DT), [0, 0, 0, 0], rtol=1e-11, atol=1e-12)
    est = pred.estimate()
    assert np.allclose(est, sol.y[:, -1], atol=2e-6), (est, sol.y[:, -1])
    # and it moved: surge towards the steady speed of eq 1
    assert est[2] > 0.5


def test_steady_speed_is_eq1_balance():
    pred = Predictor(P)
    for k in range(400):
        pred.step(k * DT, 0.0, 0.0)
        pred.set_control(576.0, 0.0, 0.0)
    u_ss = math.sqrt(2 * VP.alpha_x_N_V2 * 576.0 / VP.b_x_kg_m)
    assert pred.estimate()[2] == pytest.approx(u_ss, rel=1e-6)


@pytest.mark.parametrize("mode", ["reset", "variance", "kalman"])
@pytest.mark.parametrize("T_off", [0.037, 0.0, 0.1 - 1e-9])
def test_delayed_fix_replay_equals_on_time(mode, T_off):
    """A fix stamped T and delivered 2 s late (replay) gives the same
    estimate as the same fix delivered before the tick that follows T."""
    params = with_(fix_mode=mode, model_var_initial_m2=0.05)
    ctrl, psi, r = inputs(100, 3)
    T = 40 * DT + T_off
    fix = (T, 1.234, -0.567)
    on_time = Predictor(params)
    late = Predictor(params)
    k_on = 41 if T_off > 0 else 40
    a = drive(on_time, ctrl, psi, r, 0, 100, {k_on: [fix]})
    b = drive(late, ctrl, psi, r, 0, 100, {60: [fix]})
    assert on_time.fixes == late.fixes == 1
    assert np.allclose(on_time.estimate(), late.estimate(), atol=1e-12,
                       rtol=0)
    assert on_time.variance == pytest.approx(late.variance, abs=1e-15)
    ra = [x for x in a if x is not None]
    rb = [x for x in b if x is not None]
    assert ra[0]["X_hat_before"] == pytest.approx(rb[0]["X_hat_before"],
                                                  abs=1e-12)
    # the fix did change the estimate
    none = Predictor(params)
    drive(none, ctrl, psi, r, 0, 100)
    assert abs(none.estimate()[0] - late.estimate()[0]) > 0.1


def test_paper_mode_differs_by_the_motion_since_T():
    """apply_at_arrival resets to X_v at arrival; replay resets at T and
    carries on. With K = 1 the difference is the model's own displacement
    from T to arrival (the rates are not touched by a fix)."""
    ctrl = np.tile([500.0, 300.0, 300.0], (100, 1))
    psi = np.full(100, 0.2)
    r = np.zeros(100)
    T = 40 * DT + 0.05
    fix = (T, 0.5, 0.5)
    rep = Predictor(P)
    arr = Predictor(with_(apply_at_arrival=True))
    ref = Predictor(P)
    for pred in (rep, arr):
        drive(pred, ctrl, psi, r, 0, 61)
        pred.add_fix(*fix)              # arrives at t_60
    # reference displacement T -> t_60 without any fix
    drive(ref, ctrl, psi, r, 0, 61)
    X60, Y60 = ref.estimate()[:2]
    XT, YT = ref._state_at(T)
    assert arr.estimate()[:2] == (0.5, 0.5)
    dX = rep.estimate()[0] - arr.estimate()[0]
    dY = rep.estimate()[1] - arr.estimate()[1]
    assert dX == pytest.approx(X60 - XT, abs=1e-9)
    assert dY == pytest.approx(Y60 - YT, abs=1e-9)
    assert math.hypot(dX, dY) > 0.5          # measurably different


def test_variance_mode_gain_between_zero_and_one():
    """Eq 22, 23 by hand: s_m^2 = s0 + q t, K = s_m^2 / (s_m^2 + s_s^2)."""
    s0, q, ss = 0.02, 0.01, 0.0025
    params = with_(fix_mode="variance", model_var_initial_m2=s0,
                   model_var_rate_m2_s=q, sonar_var_m2=ss)
    pred = Predictor(params)
    ctrl = np.tile([200.0, 0.0, 0.0], (60, 1))
    drive(pred, ctrl, np.zeros(60), np.zeros(60), 0, 51)
    X_b, Y_b = pred.estimate()[:2]
    Pm = s0 + q * 50 * DT
    assert pred.variance == pytest.approx(Pm, rel=1e-12)
    rec = pred.add_fix(50 * DT, X_b + 1.0, Y_b - 2.0)
    K = Pm / (Pm + ss)
    assert 0.0 < K < 1.0
    X_a, Y_a = pred.estimate()[:2]
    assert X_a == pytest.approx(X_b + K * 1.0, abs=1e-12)
    assert Y_a == pytest.approx(Y_b - K * 2.0, abs=1e-12)
    assert pred.variance == pytest.approx((1 - K) * Pm, rel=1e-12)
    assert rec["X_hat_before"] == pytest.approx(X_b)


def test_fix_gain_limits():
    assert fix_gain(math.inf, 0.01) == (1.0, 0.01)
    assert fix_gain(0.0, 0.0) == (1.0, 0.0)
    K, P2 = fix_gain(0.03, 0.01)
    assert K == pytest.approx(0.75) and P2 == pytest.approx(0.0075)


def test_reset_mode_is_eq24():
    pred = Predictor(P)
    ctrl = np.tile([300.0, 100.0, 50.0], (30, 1))
    drive(pred, ctrl, np.zeros(30), np.zeros(30), 0, 21)
    pred.add_fix(20 * DT, 3.0, -1.0)
    assert pred.estimate()[:2] == (3.0, -1.0)


def test_fix_older_than_history_applied_at_arrival_and_counted():
    params = with_(history_s=2.0)
    pred = Predictor(params)
    ctrl, psi, r = inputs(80, 9)
    drive(pred, ctrl, psi, r, 0, 80)
    rec = pred.add_fix(1.0, 0.25, 0.75)
    assert pred.stale_fixes == 1 and pred.fixes == 1
    assert pred.estimate()[:2] == (0.25, 0.75)
    assert rec["t_applied"] == pytest.approx(79 * DT)


def test_out_of_order_fixes_reapplied():
    """A late fix older than one already applied: the replay re-applies the
    newer one, so the result equals both delivered in order on time."""
    params = with_(fix_mode="variance", model_var_initial_m2=0.04)
    ctrl, psi, r = inputs(90, 4)
    f1 = (30 * DT + 0.02, 1.0, 2.0)
    f2 = (45 * DT + 0.06, 1.5, 2.5)
    in_order = Predictor(params)
    drive(in_order, ctrl, psi, r, 0, 90, {31: [f1], 46: [f2]})
    swapped = Predictor(params)
    drive(swapped, ctrl, psi, r, 0, 90, {50: [f2], 55: [f1]})
    assert swapped.fixes == 2
    assert np.allclose(in_order.estimate(), swapped.estimate(), atol=1e-12,
                       rtol=0)


def test_fix_before_first_tick_sets_initial_position():
    pred = Predictor(P)
    pred.add_fix(0.0, 1.0, -2.0)
    pred.step(0.0, 0.0, 0.0)
    assert pred.estimate()[:2] == (1.0, -2.0)


def test_step_refuses_time_going_back():
    pred = Predictor(P)
    pred.step(1.0, 0.0, 0.0)
    with pytest.raises(ValueError, match="t:"):
        pred.step(1.0, 0.0, 0.0)
