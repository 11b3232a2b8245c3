"""The force-bias state of the Kalman filter (``kf_force_bias``,
execution/predictor.py ``propagate_cov_bias``, ``kalman_update_bias``)
against a textbook six-state Kalman filter written here with numpy and
scipy (Van Loan's discretisation), and a constant bias learnt from
synthetic fixes.

The linear case: no drag (b_x = b_y = 0), no thrust, a fixed heading, so the
model is X' = R(psi) (u, v), (u, v)' = (b_u, b_v) + white noise, b' = white
noise.
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import numpy as np
import pytest
from scipy.linalg import expm

from execution.params import load_params
from execution.predictor import (Predictor, kalman_update, kalman_update_bias,
                                 propagate_cov, propagate_cov_bias)

DT = 0.1
PSI = 0.7
Q_A, Q_P, R = 3e-4, 2e-5, 1e-3


def params(**kw):
    base = dict(fix_mode="kalman", kf_accel_psd_m2_s3=Q_A, kf_pos_psd_m2_s=Q_P, kf_fix_var_m2=R,
                fix_var_source="fixed", kf_initial_pos_var_m2=1.0, kf_initial_vel_var_m2_s2=0.01,
                current_estimation=False, kf_consistency_gate_m=math.inf, kf_force_bias=True,
                kf_bias_psd_m2_s5=0.0, kf_bias_initial_var_m2_s4=1e-4, kf_bias_max_m_s2=1.0,
                kf_thrust_accel_s=0.0)
    base.update(kw)
    return load_params(overrides={"model": {"b_x_kg_m": 0.0, "b_y_kg_m": 0.0}, "execution": base})


def van_loan(h, qb=0.0, qa=Q_A, qp=Q_P):
    """Phi and Q of the six-state continuous model over h (Van Loan 1978)."""
    c, s = math.cos(PSI), math.sin(PSI)
    A = np.zeros((6, 6))
    A[0, 2], A[0, 3], A[1, 2], A[1, 3] = c, -s, s, c
    A[2, 4] = A[3, 5] = 1.0
    Qc = np.diag([qp, qp, qa, qa, qb, qb])
    M = np.block([[-A, Qc], [np.zeros((6, 6)), A.T]]) * h
    E = expm(M)
    Phi = E[6:, 6:].T
    return Phi, Phi @ E[:6, 6:]


def test_propagation_with_no_bias_noise_is_van_loans():
    """qb = 0: Phi (with the bias columns) and Q exact on the linear case."""
    p = params()
    rng = np.random.default_rng(5)
    A = rng.normal(size=(6, 6))
    C = A @ A.T * 0.01 + np.eye(6) * 1e-3
    for h in (0.1, 0.37):
        ours = np.array(propagate_cov_bias(p.vehicle, tuple(C.ravel()), 0.0, 0.0, PSI, h,
                                           Q_A, Q_P, 0.0)).reshape(6, 6)
        Phi, Q = van_loan(h)
        assert np.allclose(ours, Phi @ C @ Phi.T + Q, rtol=1e-10, atol=1e-15)


def test_bias_noise_on_the_bias_block_only():
    """qb > 0 adds qb h on the bias diagonal (cross terms neglected, module
    doc); they are O(h^2) against Van Loan's."""
    p = params()
    C = np.eye(6) * 1e-3
    h, qb = 0.1, 1e-3
    ours = np.array(propagate_cov_bias(p.vehicle, tuple(C.ravel()), 0.0, 0.0, PSI, h,
                                       Q_A, Q_P, qb)).reshape(6, 6)
    base = np.array(propagate_cov_bias(p.vehicle, tuple(C.ravel()), 0.0, 0.0, PSI, h,
                                       Q_A, Q_P, 0.0)).reshape(6, 6)
    d = ours - base
    assert d[4, 4] == pytest.approx(qb * h) and d[5, 5] == pytest.approx(qb * h)
    d[4, 4] = d[5, 5] = 0.0
    assert not d.any()
    Phi, Q = van_loan(h, qb)
    Phi0, Q0 = van_loan(h, 0.0)
    assert np.abs((Q - Q0) - (ours - base)).max() <= qb * h * h   # neglected: O(h^2)


def test_with_a_zero_bias_block_it_is_the_four_state_filter():
    """The bias block zero: propagation (with drag) and update equal the 4 x 4 ones."""
    p = load_params(overrides={"execution": {"kf_force_bias": True}})
    rng = np.random.default_rng(1)
    A = rng.normal(size=(4, 4))
    C4 = A @ A.T * 0.01 + np.eye(4) * 1e-3
    C6 = np.zeros((6, 6))
    C6[:4, :4] = C4
    ours = np.array(propagate_cov_bias(p.vehicle, tuple(C6.ravel()), 0.12, -0.05, 0.3, 0.1,
                                       Q_A, Q_P, 0.0)).reshape(6, 6)
    ref = np.array(propagate_cov(p.vehicle, tuple(C4.ravel()), 0.12, -0.05, 0.3, 0.1,
                                 Q_A, Q_P)).reshape(4, 4)
    assert np.allclose(ours[:4, :4], ref, rtol=1e-12, atol=1e-16)
    x6, c6 = kalman_update_bias((0.1, 0.2, 0.01, 0.0, 0.0, 0.0), tuple(ours.ravel()), (0.13, 0.18), R)
    x4, c4 = kalman_update((0.1, 0.2, 0.01, 0.0), tuple(ref.ravel()), (0.13, 0.18), R)
    assert np.allclose(x6[:4], x4, rtol=1e-12, atol=1e-15) and x6[4:] == (0.0, 0.0)
    assert np.allclose(np.array(c6).reshape(6, 6)[:4, :4], np.array(c4).reshape(4, 4),
                       rtol=1e-9, atol=1e-15)


def test_a_constant_bias_is_learnt_as_a_textbook_kf_learns_it():
    """A vehicle that the model believes unforced, pushed by a constant
    body acceleration (2e-3, -1e-3) m/s^2, noisy fixes every 1.3 s: the
    predictor's six-state estimate and covariance equal a textbook KF's,
    and the bias is within 3 sigma of the truth, sigma from its own
    (steady-state, qb = 0: shrinking) variance."""
    qa, qp = 1e-8, 1e-7          # little noise besides the bias: it must be learnt
    p = params(kf_accel_psd_m2_s3=qa, kf_pos_psd_m2_s=qp)
    b = np.array([2e-3, -1e-3])
    c, s = math.cos(PSI), math.sin(PSI)
    Rm = np.array([[c, -s], [s, c]])
    rng = np.random.default_rng(17)
    n = 600
    fixes = []
    for k in range(13, n - 5, 13):
        T = k * DT - 0.05
        pos = Rm @ (0.5 * b * T * T)
        fixes.append((T, *(pos + rng.normal(0.0, math.sqrt(R), 2))))
    due = {int(math.ceil(f[0] / DT)): [f] for f in fixes}
    pred = Predictor(p)
    for k in range(n):
        for f in due.get(k, []):
            pred.add_fix(*f)
        pred.step(k * DT, PSI, 0.0)
        pred.set_control(0.0, 0.0, 0.0)
    # the textbook filter
    x = np.zeros(6)
    P = np.diag([1.0, 1.0, 0.01, 0.01, 1e-4, 1e-4])
    t = 0.0
    H = np.hstack([np.eye(2), np.zeros((2, 4))])
    for T, X, Y in fixes:
        Phi, Q = van_loan(T - t, qa=qa, qp=qp)
        x, P, t = Phi @ x, Phi @ P @ Phi.T + Q, T
        S = H @ P @ H.T + R * np.eye(2)
        K = P @ H.T @ np.linalg.inv(S)
        x = x + K @ (np.array([X, Y]) - H @ x)
        P = (np.eye(6) - K @ H) @ P
    Phi, Q = van_loan((n - 1) * DT - t, qa=qa, qp=qp)
    x, P = Phi @ x, Phi @ P @ Phi.T + Q
    assert np.allclose(pred.estimate(), x[:4], rtol=1e-7, atol=1e-10)
    assert np.allclose(pred.bias, x[4:], rtol=1e-7, atol=1e-10)
    assert np.allclose(np.array(pred.covariance).reshape(4, 4), P[:4, :4], rtol=1e-6, atol=1e-14)
    sb = np.sqrt(np.diag(P)[4:])
    assert np.all(np.abs(np.array(pred.bias) - b) <= 3.0 * sb)
    assert np.all(sb < 2e-4)                         # and it did learn: sigma 10x below the bias


def test_off_by_default_and_in_paper_mode():
    """Off: no bias state, the filter of before (bias (0, 0), no 6 x 6
    covariance); the paper's file keeps it off."""
    p = load_params()
    assert p.kf_force_bias is False
    pred = Predictor(p)
    pred.step(0.0, 0.0, 0.0)
    pred.set_control(100.0, 0.0, 0.0)
    pred.add_fix(0.0, 0.1, 0.2, 1e-3)
    for k in range(1, 30):
        pred.step(k * DT, 0.0, 0.0)
        pred.set_control(100.0, 0.0, 0.0)
    pred.add_fix(2.5, 0.2, 0.2, 1e-3)
    assert pred.bias == (0.0, 0.0)
    assert pred._state()[-1] is None
    paper = tomllib.loads((Path(__file__).resolve().parents[1] / "config" / "paper_mode.toml")
                          .read_text())
    assert paper["execution"]["kf_force_bias"] is False


def test_bad_values_are_refused_by_name():
    from execution.params import ParamsError
    for key, val in (("kf_force_bias", 1), ("kf_bias_psd_m2_s5", -1.0),
                     ("kf_bias_max_m_s2", math.inf)):
        with pytest.raises(ParamsError, match=key):
            load_params(overrides={"execution": {key: val}})
