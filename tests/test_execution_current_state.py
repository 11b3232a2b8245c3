"""The current as a state of the Kalman filter (``kf_current_state``,
execution/predictor.py ``propagate_cov_current``).

Checked against independent methods: Van Loan's discretisation and the
matrix exponential (scipy) for the propagation, a hand-computed first
update, the batch Bayesian least-squares fit of a line (a constant current
is a straight drift) for the recursive estimate and its variance, the
closed form of that variance for equally spaced fixes, scipy's discrete
Riccati solver for the steady-state gain, and a plant integrated here with
solve_ivp (eqs 1, 2, 4, 5 with a current, written from config/vehicle.toml)
for a vehicle that learns the current while it moves.
"""

from __future__ import annotations

import dataclasses
import math
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.linalg import expm, solve_discrete_are

from execution.params import ParamsError, load_params
from execution.predictor import Predictor, propagate_cov_current

ROOT = Path(__file__).resolve().parent.parent
with open(ROOT / "config" / "vehicle.toml", "rb") as _fh:
    MD = tomllib.load(_fh)["model"]
M_X = MD["m_kg"] + MD["m_ax_kg"]
M_Y = MD["m_kg"] + MD["m_ay_kg"]
DT = 0.1
PSI = 0.7


def params(drag=False, **kw):
    """The filter on the linear case unless ``drag``: no lag, fixed R, gates off."""
    base = dict(fix_mode="kalman", kf_current_state=True, current_estimation=True,
                lag_compensation=False, fix_var_source="fixed", kf_fix_var_m2=1e-3,
                kf_accel_psd_m2_s3=0.0, kf_pos_psd_m2_s=0.0, kf_thrust_accel_s=0.0,
                kf_initial_pos_var_m2=100.0, kf_initial_vel_var_m2_s2=0.0,
                kf_current_psd_m2_s3=0.0, kf_current_initial_var_m2_s2=4e-4)
    base.update(kw)
    model = {} if drag else {"b_x_kg_m": 0.0, "b_y_kg_m": 0.0}
    return load_params(overrides={"model": model, "execution": base})


def van_loan(h, qa, qp, qc, du=0.0, dv=0.0):
    """Phi and Q of (X, Y, u, v, u_c, v_c) over h (Van Loan 1978), the body
    rates damped at du, dv 1/s (the linearised drag)."""
    c, s = math.cos(PSI), math.sin(PSI)
    A = np.zeros((6, 6))
    A[0, 2], A[0, 3], A[1, 2], A[1, 3] = c, -s, s, c
    A[0, 4] = A[1, 5] = 1.0
    A[2, 2], A[3, 3] = du, dv
    Qc = np.diag([qp, qp, qa, qa, qc, qc])
    M = np.block([[-A, Qc], [np.zeros((6, 6)), A.T]]) * h
    E = expm(M)
    Phi = E[6:, 6:].T
    return Phi, Phi @ E[:6, 6:]


def random_cov(seed):
    A = np.random.default_rng(seed).normal(size=(6, 6))
    return A @ A.T * 0.01 + np.eye(6) * 1e-3


@pytest.mark.parametrize("h", [0.1, 0.37, 4.0])
def test_propagation_is_van_loans_without_drag(h):
    """No drag: Phi and Q exact, the current's noise and its cross terms
    with the position included."""
    p = params()
    C = random_cov(3)
    qa, qp, qc = 3e-4, 2e-5, 5e-6
    ours = np.array(propagate_cov_current(p.vehicle, tuple(C.ravel()), 0.0, 0.0, PSI, h,
                                          qa, qp, qc)).reshape(6, 6)
    Phi, Q = van_loan(h, qa, qp, qc)
    assert np.allclose(ours, Phi @ C @ Phi.T + Q, rtol=1e-10, atol=1e-15)
    assert np.array_equal(ours, ours.T)


@pytest.mark.parametrize("u,v", [(0.2, 0.0), (0.15, -0.05)])
def test_transition_with_drag_is_the_matrix_exponential(u, v):
    """With the drag linearised about (u, v) and no noise: Phi C Phi^T with
    Phi = expm(A h), the current's columns h I."""
    p = params(drag=True)
    C = random_cov(4)
    h = 0.5
    du = -2.0 * MD["b_x_kg_m"] * abs(u) / M_X
    dv = -2.0 * MD["b_y_kg_m"] * abs(v) / M_Y
    ours = np.array(propagate_cov_current(p.vehicle, tuple(C.ravel()), u, v, PSI, h,
                                          0.0, 0.0, 0.0)).reshape(6, 6)
    Phi, _ = van_loan(h, 0.0, 0.0, 0.0, du, dv)
    assert np.allclose(ours, Phi @ C @ Phi.T, rtol=1e-10, atol=1e-15)


def fixes_run(pr, times, xs, ys, psi=0.0, ctrl=(0.0, 0.0, 0.0)):
    """Ticks of DT from 0 to times[-1]; a fix (xs[k], ys[k]) at times[k]
    (each a tick time). Returns the current after each fix."""
    out = []
    k = 0
    n = int(round(times[-1] / DT))
    for i in range(n + 1):
        t = round(i * DT, 10)
        pr.step(t, psi, 0.0)
        pr.set_control(*ctrl)
        while k < len(times) and abs(times[k] - t) < 1e-9:
            pr.add_fix(t, xs[k], ys[k])
            out.append(pr.current)
            k += 1
    return out


def test_first_update_by_hand():
    """A fix at t = 0 (the position becomes the fix's, no cross term yet:
    the current unchanged), then a fix 0.1 s later with innovation e on X:
    by hand, P_pp = R' + h^2 P_c + q_c h^3/3, P_pc = h P_c + q_c h^2/2
    (R' = 100 R / (100 + R), the first fix's posterior), so the current
    moves by K_c e = P_pc e / (P_pp + R) and its variance falls by
    P_pc^2 / (P_pp + R)."""
    R, P_c, q_c, h, e = 1e-3, 4e-4, 5e-6, DT, 0.004
    pr = Predictor(params(kf_current_psd_m2_s3=q_c))
    cur = fixes_run(pr, [0.0, h], [0.0, e], [0.0, 0.0])
    assert cur[0] == (0.0, 0.0)
    Rp = 100.0 * R / (100.0 + R)
    ppp = Rp + h * h * P_c + q_c * h ** 3 / 3.0
    ppc = h * P_c + q_c * h * h / 2.0
    pcc = P_c + q_c * h
    assert cur[1][0] == pytest.approx(ppc * e / (ppp + R), rel=1e-9)
    assert cur[1][1] == pytest.approx(0.0, abs=1e-15)
    # both axes are measured: both variances fall alike
    assert pr.current_variance[0] == pytest.approx(pcc - ppc ** 2 / (ppp + R), rel=1e-9)
    assert pr.current_variance[1] == pytest.approx(pr.current_variance[0], rel=1e-12)
    assert pr.current_in_state


def test_a_constant_current_is_the_batch_least_squares_line():
    """A constant current (q_c = 0) and noisy fixes every 4 s: the filter's
    current after each fix equals the batch Bayesian fit of
    z_k = X_0 + c t_k + n_k (priors X_0 ~ N(0, 100), c ~ N(0, P_c)), and
    its variance equals the closed form 1 / (1 / P_c + T^2 n (n^2 - 1) /
    (12 R)) for a flat position prior. That closed form is the convergence
    time: sigma_c < 1 mm/s after n fixes with n (n^2 - 1) >= 12 R /
    (T^2 1e-6)."""
    R, P_c, T, c_true = 1e-3, 4e-4, 4.0, (0.013, -0.02)
    rng = np.random.default_rng(21)
    n = 12
    times = [T * k for k in range(n)]
    xs = [0.5 + c_true[0] * t + rng.normal(0.0, math.sqrt(R)) for t in times]
    ys = [-1.0 + c_true[1] * t + rng.normal(0.0, math.sqrt(R)) for t in times]
    pr = Predictor(params(kf_fix_var_m2=R, kf_current_initial_var_m2_s2=P_c))
    cur = fixes_run(pr, times, xs, ys)
    P0inv = np.diag([1.0 / 100.0, 1.0 / P_c])
    for m in range(2, n + 1):
        H = np.column_stack([np.ones(m), times[:m]])
        post = np.linalg.inv(P0inv + H.T @ H / R)
        for ax, z in ((0, xs), (1, ys)):
            mean = post @ (H.T @ np.array(z[:m]) / R)
            assert cur[m - 1][ax] == pytest.approx(mean[1], rel=1e-7, abs=1e-12)
    flat = 1.0 / (1.0 / P_c + T * T * n * (n * n - 1) / (12.0 * R))
    assert pr.current_variance[0] == pytest.approx(post[1, 1], rel=1e-7)
    assert pr.current_variance[0] == pytest.approx(flat, rel=2e-3)
    # 12 fixes: sigma_c = 0.9 mm/s; the closed form needs n (n^2 - 1) >= 750: n = 10 gives 990
    assert math.sqrt(pr.current_variance[0]) < 1e-3


def test_steady_state_gain_is_the_riccati_solution():
    """A wandering current (q_c > 0), fixes every T: after many fixes the
    filter's posterior variances equal the discrete Riccati solution for
    x = (X, u_c), Phi = [[1, T], [0, 1]], Q = q_c [[T^3/3, T^2/2],
    [T^2/2, T]]; one more fix with innovation e then moves the current by
    the steady-state gain K_c e."""
    R, T, qc = 1e-3, 4.0, 5e-6
    n = 60
    times = [T * k for k in range(n)]
    pr = Predictor(params(kf_fix_var_m2=R, kf_current_psd_m2_s3=qc))
    fixes_run(pr, times, [0.0] * n, [0.0] * n)
    F = np.array([[1.0, T], [0.0, 1.0]])
    Q = qc * np.array([[T ** 3 / 3, T * T / 2], [T * T / 2, T]])
    H = np.array([[1.0, 0.0]])
    prior = solve_discrete_are(F.T, H.T, Q, np.array([[R]]))
    K = prior @ H.T / (prior[0, 0] + R)
    post = prior - K @ H @ prior
    assert pr.variances[0] == pytest.approx(post[0, 0], rel=1e-6)
    assert pr.current_variance[0] == pytest.approx(post[1, 1], rel=1e-6)
    # one more fix, T later, 5 cm off on X
    e = 0.05
    c0 = pr.current[0]
    t_last = times[-1]
    for i in range(1, int(round(T / DT)) + 1):
        t = round(t_last + i * DT, 10)
        pr.step(t, 0.0, 0.0)
        pr.set_control(0.0, 0.0, 0.0)
    pr.add_fix(t, e, 0.0)
    assert pr.current[0] - c0 == pytest.approx(K[1, 0] * e, rel=1e-6)


def test_a_delayed_fix_gives_the_on_time_current():
    """A fix replayed from its detection time gives the current of the same
    fix applied on time (the current is state, rewritten by replay)."""
    p = params(kf_current_psd_m2_s3=5e-6)
    on_time, late = Predictor(p), Predictor(p)
    for pr, delay in ((on_time, 0.0), (late, 0.5)):
        pending = []
        for i in range(131):
            t = round(i * DT, 10)
            pr.step(t, 0.0, 0.0)
            pr.set_control(0.0, 0.0, 0.0)
            if i % 40 == 0 and i <= 120:
                pending.append((t + delay, t, 0.3 + 0.02 * t, 0.01 * t))
            for e in [e for e in pending if e[0] <= t + 1e-9]:
                pr.add_fix(e[1], e[2], e[3])
                pending.remove(e)
    assert late.current == pytest.approx(on_time.current, rel=1e-9, abs=1e-15)
    assert late.estimate() == pytest.approx(on_time.estimate(), rel=1e-9, abs=1e-12)


def test_the_nis_guard_keeps_a_false_fix_out_of_the_current():
    """``kf_current_nis_max``: a fix 1 m off corrects the position but not
    the current; without the guard it moves the current too."""
    res = {}
    for nis_max in (9.21, math.inf):
        pr = Predictor(params(kf_current_psd_m2_s3=5e-6, kf_current_nis_max=nis_max))
        fixes_run(pr, [0.0, 4.0, 8.0], [0.0, 0.0, 1.0], [0.0, 0.0, 0.0])
        res[nis_max] = (pr.current, pr.estimate())
    assert res[9.21][0] == pytest.approx((0.0, 0.0), abs=1e-15)
    assert res[9.21][1][0] > 0.5
    assert res[math.inf][0][0] > 1e-3


def plant_rhs(t, s, ux, cur):
    """eqs 1, 2, 4, 5 at a fixed heading 0: surge from both rear screws (no
    lag), no sway thrust, a nav-frame current."""
    X, Y, u, v = s
    return [u + cur[0], v + cur[1],
            (2 * MD["alpha_x_N_V2"] * ux - MD["b_x_kg_m"] * u * abs(u)) / M_X,
            -MD["b_y_kg_m"] * v * abs(v) / M_Y]


@pytest.mark.parametrize("cur", [(0.0, 0.02), (0.01, 0.0), (-0.012, 0.015)])
def test_the_current_is_learnt_while_moving(cur):
    """A vehicle cruising at about 0.2 m/s (rear screws at 12 V, heading 0)
    in a current, a perfect fix every 4 s: the current state learns it to
    2 mm/s within 60 s, across and along the motion (along it, the drag
    derivative tells the water speed from the drift), while the settled-
    only estimate (kf_current_auto off) learns nothing when the vehicle
    never holds a pose."""
    ux = 144.0
    truth = np.array([-2.0, -1.0, 0.0, 0.0])
    got = {}
    for state in (True, False):
        p = dataclasses.replace(params(drag=True, kf_current_psd_m2_s3=5e-6,
                                       kf_accel_psd_m2_s3=1e-6, kf_pos_psd_m2_s=1e-6),
                                kf_current_state=state, kf_current_auto=False)
        pr = Predictor(p)
        s = truth.copy()
        for i in range(601):
            t = round(i * DT, 10)
            pr.step(t, 0.0, 0.0)
            pr.set_control(ux, 0.0, 0.0)
            if i % 40 == 0:
                pr.add_fix(t, float(s[0]), float(s[1]))
            s = solve_ivp(plant_rhs, (t, t + DT), s, args=(ux, cur), rtol=1e-10, atol=1e-12).y[:, -1]
        got[state] = pr.current
    assert got[True] == pytest.approx(cur, abs=2e-3), got[True]
    assert got[False] == (0.0, 0.0)


sys.path.insert(0, str(Path(__file__).resolve().parent))


@pytest.mark.parametrize("cur,com", [((0.0, 0.02), (2.13, -2.13, 0.0)),
                                     ((-0.015, 0.01), (2.13, 0.0, 0.5236))])
def test_the_level_holds_a_pose_in_a_current(cur, com):
    """The execution level with the current state, the plant of
    test_execution_current (solve_ivp, no lag) and perfect fixes every 4 s:
    the current is learnt to 1 mm/s, is in force from the first fix, and the
    pose is held within 1 cm over the last 40 s."""
    import test_execution_current as tc
    p = dataclasses.replace(tc.P, fix_mode="kalman", kf_current_state=True)
    s, lvl, errs = tc.hold_in_current(cur, com, 200.0, p)
    assert lvl.predictor.current == pytest.approx(cur, abs=1e-3)
    assert lvl.predictor.current_updates == 0          # the settled-only estimate is off
    assert max(errs[-400:]) < 0.01, max(errs[-400:])


def test_switch_off_or_not_kalman_is_the_settled_estimate():
    assert not Predictor(load_params()).current_in_state
    assert Predictor(load_params()).current_variance == (0.0, 0.0)
    assert not Predictor(params(fix_mode="reset")).current_in_state
    assert not Predictor(params(current_estimation=False)).current_in_state


@pytest.mark.parametrize("key,val", [("kf_current_state", "yes"), ("kf_current_feedforward", 1),
                                     ("kf_current_psd_m2_s3", -1e-6),
                                     ("kf_current_psd_m2_s3", math.nan),
                                     ("kf_current_initial_var_m2_s2", math.inf),
                                     ("kf_current_nis_max", 0.0)])
def test_bad_current_state_params_name_the_key(key, val):
    with pytest.raises(ParamsError, match=key):
        load_params(overrides={"execution": {key: val}})


def test_the_current_state_excludes_the_bias_states():
    for other in ("kf_force_bias", "kf_lag_gain"):
        with pytest.raises(ParamsError, match="kf_current_state"):
            load_params(overrides={"execution": {"kf_current_state": True, other: True}})
