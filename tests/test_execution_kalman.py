"""The Kalman fix update (fix_mode='kalman', execution/predictor.py) against a
textbook Kalman filter written here with numpy and scipy (Van Loan's
discretisation), a batch least-squares fit, and the delayed-fix replay.

The linear case: no drag (b_x = b_y = 0), no thrust, a fixed heading, so the
model is the constant-velocity one X' = R(psi) (u, v), (u, v)' = white noise.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.linalg import expm

from execution.level import ExecutionLevel
from execution.params import load_params
from execution.predictor import Predictor, kalman_update, propagate_cov

DT = 0.1
PSI = 0.7
Q_A, Q_P, R = 3e-4, 2e-5, 1e-3


def linear_params(**kw):
    base = dict(fix_mode="kalman", kf_accel_psd_m2_s3=Q_A, kf_pos_psd_m2_s=Q_P, kf_fix_var_m2=R,
                kf_initial_pos_var_m2=1.0, kf_initial_vel_var_m2_s2=0.01, current_estimation=False,
                kf_consistency_gate_m=math.inf)
    base.update(kw)
    return load_params(overrides={"model": {"b_x_kg_m": 0.0, "b_y_kg_m": 0.0}, "execution": base})


def van_loan(h):
    """Phi and Q of the continuous model over h (Van Loan 1978)."""
    c, s = math.cos(PSI), math.sin(PSI)
    A = np.zeros((4, 4))
    A[0, 2], A[0, 3], A[1, 2], A[1, 3] = c, -s, s, c
    Qc = np.diag([Q_P, Q_P, Q_A, Q_A])
    M = np.block([[-A, Qc], [np.zeros((4, 4)), A.T]]) * h
    E = expm(M)
    Phi = E[4:, 4:].T
    return Phi, Phi @ E[:4, 4:]


class TextbookKF:
    def __init__(self, p):
        self.x = np.zeros(4)
        self.P = np.diag([p.kf_initial_pos_var_m2] * 2 + [p.kf_initial_vel_var_m2_s2] * 2)
        self.t = 0.0

    def predict(self, t):
        if t > self.t:
            Phi, Q = van_loan(t - self.t)
            self.x = Phi @ self.x
            self.P = Phi @ self.P @ Phi.T + Q
            self.t = t

    def update(self, z):
        H = np.hstack([np.eye(2), np.zeros((2, 2))])
        S = H @ self.P @ H.T + R * np.eye(2)
        K = self.P @ H.T @ np.linalg.inv(S)
        self.x = self.x + K @ (np.asarray(z) - H @ self.x)
        self.P = (np.eye(4) - K @ H) @ self.P


def truth_fixes(rng, n_ticks, every, vel=(0.05, -0.02)):
    """Noisy fixes of a vehicle moving at a constant body velocity, at odd times."""
    c, s = math.cos(PSI), math.sin(PSI)
    out = []
    for k in range(every, n_ticks, every):
        T = k * DT - rng.uniform(0.0, 0.09)          # stamped inside the tick before
        X = (c * vel[0] - s * vel[1]) * T
        Y = (s * vel[0] + c * vel[1]) * T
        out.append((T, X + rng.normal(0, math.sqrt(R)), Y + rng.normal(0, math.sqrt(R))))
    return out


def test_propagation_is_van_loans_on_the_linear_case():
    p = linear_params()
    C = tuple(np.diag([0.3, 0.2, 0.01, 0.02]).ravel())
    for h in (0.1, 0.37):
        ours = np.array(propagate_cov(p.vehicle, C, 0.0, 0.0, PSI, h, Q_A, Q_P)).reshape(4, 4)
        Phi, Q = van_loan(h)
        ref = Phi @ np.array(C).reshape(4, 4) @ Phi.T + Q
        assert np.allclose(ours, ref, rtol=1e-12, atol=1e-15)


def test_update_is_the_textbook_one():
    rng = np.random.default_rng(3)
    Araw = rng.normal(size=(4, 4))
    P0 = Araw @ Araw.T + np.eye(4) * 0.1
    x0 = rng.normal(size=4)
    x, C = kalman_update(tuple(x0), tuple(P0.ravel()), (0.3, -0.2), R)
    kf = TextbookKF(linear_params())
    kf.x, kf.P = x0.copy(), P0.copy()
    kf.update((0.3, -0.2))
    assert np.allclose(x, kf.x, rtol=1e-12, atol=1e-14)
    assert np.allclose(np.array(C).reshape(4, 4), kf.P, rtol=1e-10, atol=1e-14)


@pytest.mark.parametrize("delay_ticks", [0, 7])
def test_filter_equals_a_textbook_kf_with_delayed_fixes(delay_ticks):
    """Fixes at odd times, given on time or 7 ticks late (replayed): the
    predictor's state and covariance equal a textbook KF's that takes each
    fix at its time."""
    p = linear_params()
    rng = np.random.default_rng(11)
    n = 300
    fixes = truth_fixes(rng, n - 10, 23)
    due = {}
    for f in fixes:
        due.setdefault(int(math.ceil(f[0] / DT)) + delay_ticks, []).append(f)
    pred = Predictor(p)
    kf = TextbookKF(p)
    for k in range(n):
        for f in due.get(k, []):
            pred.add_fix(*f)
        pred.step(k * DT, PSI, 0.0)
        pred.set_control(0.0, 0.0, 0.0)
    for f in fixes:
        kf.predict(f[0])
        kf.update(f[1:])
    kf.predict((n - 1) * DT)
    assert pred.fixes == len(fixes) and pred.stale_fixes == 0
    assert np.allclose(pred.estimate(), kf.x, rtol=1e-9, atol=1e-11)
    assert np.allclose(np.array(pred.covariance).reshape(4, 4), kf.P, rtol=1e-8, atol=1e-13)


def test_without_process_noise_it_is_batch_least_squares():
    """q = q_p = 0 and a vague prior: the filter's estimate is the weighted
    least-squares fit of a constant-velocity track to all the fixes."""
    p = linear_params(kf_accel_psd_m2_s3=0.0, kf_pos_psd_m2_s=0.0, kf_initial_pos_var_m2=1e6,
                      kf_initial_vel_var_m2_s2=1e6)
    rng = np.random.default_rng(2)
    n = 200
    fixes = truth_fixes(rng, n, 17)
    pred = Predictor(p)
    due = {int(math.ceil(f[0] / DT)): [f] for f in fixes}
    for k in range(n):
        for f in due.get(k, []):
            pred.add_fix(*f)
        pred.step(k * DT, PSI, 0.0)
        pred.set_control(0.0, 0.0, 0.0)
    t_end = (n - 1) * DT
    # LS in nav-frame velocity: X(T) = X_end + VX (T - t_end)
    A = np.array([[1.0, T - t_end] for T, _, _ in fixes])
    X_end, VX = np.linalg.lstsq(A, np.array([f[1] for f in fixes]), rcond=None)[0]
    Y_end, VY = np.linalg.lstsq(A, np.array([f[2] for f in fixes]), rcond=None)[0]
    c, s = math.cos(PSI), math.sin(PSI)
    u, v = c * VX + s * VY, -s * VX + c * VY
    X, Y, uh, vh = pred.estimate()
    assert (X, Y) == pytest.approx((X_end, Y_end), abs=1e-6)
    assert (uh, vh) == pytest.approx((u, v), abs=1e-6)
    assert (u, v) == pytest.approx((0.05, -0.02), abs=0.01)     # and it found the truth


def test_fixes_correct_the_velocity_reset_does_not():
    """A vehicle gliding at 5 cm/s that the model believes stopped: the
    Kalman update learns the velocity from the fixes; eq 24 leaves it at 0."""
    out = {}
    for mode in ("kalman", "reset"):
        p = linear_params(fix_mode=mode)
        pred = Predictor(p)
        for k in range(400):
            if k and k % 40 == 0:
                T = k * DT
                pred.add_fix(T, math.cos(PSI) * 0.05 * T, math.sin(PSI) * 0.05 * T)
            pred.step(k * DT, PSI, 0.0)
            pred.set_control(0.0, 0.0, 0.0)
        out[mode] = pred.estimate()[2]
    assert out["kalman"] == pytest.approx(0.05, abs=0.005)
    assert out["reset"] == 0.0


def test_variances_are_in_the_reply_and_behave():
    """P_X ... P_v in the actuators reply are the filter's diagonal: they grow
    between fixes and P_X drops at a fix."""
    p = dataclasses.replace(load_params(), current_estimation=False)
    lvl = ExecutionLevel(p)
    seen = []
    for k in range(60):
        t = k * DT
        fix = k in (0, 40)
        msg = {"t": t, "mode": "hold", "X_com": 0.0, "Y_com": 0.0, "psi_com": 0.0,
               "depth_com": 0.0, "fix": fix}
        if fix:
            msg.update(fix_t=t, fix_X=0.0, fix_Y=0.0, fix_var=1e-3)
        lvl.on_nav(msg)
        out = lvl.on_sensors({"t": t, "psi": 0.0, "r": 0.0, "depth": 0.0})
        assert (out["P_X"], out["P_Y"], out["P_u"], out["P_v"]) == lvl.predictor.variances
        seen.append(out)
    # the fix stamped at tick 40 is applied in that tick's prediction
    assert all(seen[k + 1]["P_X"] > seen[k]["P_X"] for k in range(1, 39))
    assert all(seen[k + 1]["P_u"] > seen[k]["P_u"] for k in range(1, 39))
    assert seen[40]["P_X"] < 0.5 * seen[39]["P_X"]
    assert seen[40]["P_X"] < p.kf_fix_var_m2


def test_propagation_with_drag_is_phi_c_phi_t():
    """With drag (the model linearised about u, v != 0) and no process noise:
    Phi C Phi^T with Phi = expm(A h), A the linearised eqs 4, 5 at a fixed
    heading, written here with numpy."""
    p = load_params()
    vp = p.vehicle
    rng = np.random.default_rng(8)
    L = rng.normal(size=(4, 4))
    C = L @ L.T
    u, v, h = 0.3, -0.1, 0.1
    c, s = math.cos(PSI), math.sin(PSI)
    A = np.zeros((4, 4))
    A[0, 2], A[0, 3], A[1, 2], A[1, 3] = c, -s, s, c
    A[2, 2] = -2 * vp.b_x_kg_m * abs(u) / vp.M_x_kg
    A[3, 3] = -2 * vp.b_y_kg_m * abs(v) / vp.M_y_kg
    Phi = expm(A * h)
    ours = np.array(propagate_cov(vp, tuple(C.ravel()), u, v, PSI, h, 0.0, 0.0)).reshape(4, 4)
    assert np.allclose(ours, Phi @ C @ Phi.T, rtol=1e-12, atol=1e-14)
