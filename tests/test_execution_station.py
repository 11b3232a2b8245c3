"""The station process noise of the Kalman fix update
(ExecutionParams.kf_station_*, execution/predictor.py, execution/level.py).

Against closed forms: with no acceleration noise and no velocity
uncertainty the filter on a vehicle at rest is the scalar random walk
x_k+1 = x_k + w_k (var q = q_p T per fix interval T), z_k = x_k + n_k
(var R), whose steady-state prior variance solves P^2 - q P - q R = 0:
P- = (q + sqrt(q^2 + 4 q R)) / 2, K = P- / (P- + R), P+ = (1 - K) P-.
"""

from __future__ import annotations

import math
import random

import pytest

from execution.level import ExecutionLevel
from execution.params import load_params
from execution.predictor import Predictor

DT = 0.1
R = 1e-3
T_FIX = 4.0
Q_ST, Q_TR = 1e-6, 1e-4        # position drift densities, m^2/s


def params(**kw):
    base = dict(fix_mode="kalman", kf_fix_var_m2=R, kf_accel_psd_m2_s3=0.0, kf_pos_psd_m2_s=Q_TR,
                kf_station_accel_psd_m2_s3=0.0, kf_station_pos_psd_m2_s=Q_ST,
                kf_initial_pos_var_m2=1.0, kf_initial_vel_var_m2_s2=0.0, current_estimation=False,
                kf_thrust_accel_s=0.0, kf_consistency_gate_m=math.inf)
    base.update(kw)
    return load_params(overrides={"execution": base})


def closed_form(q):
    pm = (q + math.sqrt(q * q + 4.0 * q * R)) / 2.0
    k = pm / (pm + R)
    return pm, k, (1.0 - k) * pm


def run_at_rest(p, station, n_fixes, noise=None, walk=0.0, seed=1):
    """A vehicle whose model is at rest, a fix every T_FIX s. With ``noise``
    the truth is a random walk of variance ``walk`` per fix interval
    starting at 0 and the fix is the truth plus N(0, noise^2) per axis;
    without, the fix is 0.1 m ahead of the estimate. Returns per fix (P_X
    before, gain on X, X after minus the truth)."""
    pr = Predictor(p)
    rng = random.Random(seed)
    out = []
    truth = 0.0
    per = round(T_FIX / DT)
    for k in range(n_fixes * per):
        t = round(k * DT, 10)
        pr.step(t, 0.3, 0.0)
        pr.set_control(0.0, 0.0, 0.0, station=station)
        if k % per == per - 1:
            pb = pr.variances[0]
            xb = pr.estimate()[0]
            if noise:
                truth += rng.gauss(0.0, math.sqrt(walk))
                z, zy = truth + rng.gauss(0.0, noise), rng.gauss(0.0, noise)
            else:
                z, zy = xb + 0.1, 0.0
            pr.add_fix(t, z, zy)
            xa = pr.estimate()[0]
            out.append((pb, (xa - xb) / (z - xb), xa - truth))
    return out


def steady_error_var(k, q):
    """Error variance of a filter with the fixed gain k on the random walk
    of variance q per interval with fixes of variance R:
    V = ((1 - k)^2 q + k^2 R) / (1 - (1 - k)^2)."""
    return ((1.0 - k) ** 2 * q + k * k * R) / (1.0 - (1.0 - k) ** 2)


@pytest.mark.parametrize("station, q_p", [(True, Q_ST), (False, Q_TR)])
def test_steady_state_gain_is_the_random_walk_closed_form(station, q_p):
    pm, k, _ = closed_form(q_p * T_FIX)
    got = run_at_rest(params(), station, 80)
    pb, kk, _ = got[-1]
    assert pb == pytest.approx(pm, rel=1e-3)
    assert kk == pytest.approx(k, rel=1e-3)


def test_station_gain_is_much_smaller_than_transit():
    k_st = run_at_rest(params(), True, 80)[-1][1]
    k_tr = run_at_rest(params(), False, 80)[-1][1]
    # closed forms: 0.061 and 0.47
    assert k_st < 0.1 < 0.4 < k_tr


def test_variance_reduction_on_synthetic_noisy_fixes():
    """Noisy fixes (sigma = sqrt(R)) of a truth that drifts as the station
    model says: the estimate's error variance over 2000 fixes is the
    closed-form P+ (6 % of R: a 4 times smaller standard deviation than the
    fixes'); the transit noise, which follows each fix, leaves the
    closed-form variance of its own gain, 5 times larger."""
    sigma = math.sqrt(R)
    q = Q_ST * T_FIX
    _, k_st, pp = closed_form(q)
    assert steady_error_var(k_st, q) == pytest.approx(pp, rel=1e-9)   # the matched filter
    got = run_at_rest(params(), True, 2100, noise=sigma, walk=q, seed=7)[100:]
    var = sum(e * e for _, _, e in got) / len(got)
    # errors are correlated over about 1/K = 16 fixes: ~120 independent
    # samples, a standard error of about 13 %
    assert var == pytest.approx(pp, rel=0.4)
    assert var < 0.1 * R
    _, k_tr, _ = closed_form(Q_TR * T_FIX)
    v_tr = steady_error_var(k_tr, q)
    got = run_at_rest(params(), False, 2100, noise=sigma, walk=q, seed=7)[100:]
    var_tr = sum(e * e for _, _, e in got) / len(got)
    assert var_tr == pytest.approx(v_tr, rel=0.25)
    assert var_tr > 4.0 * var          # closed forms: 3.1e-4 against 6.1e-5


def test_station_noise_survives_a_delayed_fix_replay():
    """The station flag is stored per tick, so a fix replayed from its
    detection time propagates the covariance with the same noise."""
    p = params()
    a, b = Predictor(p), Predictor(p)
    for k in range(60):
        t = round(k * DT, 10)
        for pr in (a, b):
            pr.step(t, 0.0, 0.0)
            pr.set_control(0.0, 0.0, 0.0, station=True)
        if k == 20:
            a.add_fix(t, 0.01, 0.0)
        if k == 25:
            b.add_fix(2.0, 0.01, 0.0)       # the same fix, 0.5 s late
    assert b.variances[0] == pytest.approx(a.variances[0], rel=1e-12)
    assert b.estimate()[0] == pytest.approx(a.estimate()[0], abs=1e-12)


def nav(t, X_com, Y_com, fix=None, xdot=0.0):
    m = {"t": t, "mode": "hold", "X_com": X_com, "Y_com": Y_com, "psi_com": 0.0,
         "depth_com": 0.0, "Xdot_com": xdot, "Ydot_com": 0.0, "psidot_com": 0.0,
         "Xddot_com": 0.0, "Yddot_com": 0.0, "psiddot_com": 0.0, "fix": fix is not None,
         "fix_t": 0.0, "fix_X": 0.0, "fix_Y": 0.0, "fix_var": 1e-3}
    if fix is not None:
        m["fix_t"], m["fix_X"], m["fix_Y"] = fix
    return m


def p_x_growth(X_com, xdot=0.0, **kw):
    """Growth of P_X over 2 s after a fix at (0, 0), the vehicle at rest."""
    lvl = ExecutionLevel(load_params(overrides={"execution": dict(
        kf_accel_psd_m2_s3=0.0, kf_pos_psd_m2_s=Q_TR, kf_station_accel_psd_m2_s3=0.0, kf_station_pos_psd_m2_s=Q_ST,
        kf_initial_vel_var_m2_s2=0.0, kf_thrust_accel_s=0.0, current_estimation=False, **kw)}))
    lvl.on_nav(nav(0.0, X_com, 0.0))
    lvl.on_sensors({"t": 0.0, "psi": 0.0, "r": 0.0, "depth": 0.0})
    lvl.on_nav(nav(0.1, X_com, 0.0, fix=(0.0, 0.0, 0.0), xdot=xdot))
    rep = lvl.on_sensors({"t": 0.1, "psi": 0.0, "r": 0.0, "depth": 0.0})
    p0 = rep["P_X"]
    for k in range(2, 23):
        t = round(0.1 * k, 10)
        lvl.on_nav(nav(t, X_com, 0.0, xdot=xdot))
        rep = lvl.on_sensors({"t": t, "psi": 0.0, "r": 0.0, "depth": 0.0})
    return rep["P_X"] - p0


def test_level_uses_the_station_noise_only_near_a_fixed_set_point():
    span = 2.1       # s: 21 ticks after the one that applied the fix
    # on the set-point: station noise; the law holds the vehicle (nearly) at rest
    assert p_x_growth(0.05) == pytest.approx(Q_ST * span, rel=0.05)
    # 0.5 m off (a move under way): transit noise
    assert p_x_growth(0.5) == pytest.approx(Q_TR * span, rel=0.05)
    # a moving set-point (a guidance trajectory), even when near: transit noise
    assert p_x_growth(0.05, xdot=0.05) == pytest.approx(Q_TR * span, rel=0.05)
    # radius 0: never a station tick (the filter as before)
    assert p_x_growth(0.05, kf_station_radius_m=0.0) == pytest.approx(Q_TR * span, rel=0.05)


def test_transit_acceleration_noise_grows_with_the_modelled_thrust():
    """Off station q = kf_accel_psd_m2_s3 + kf_thrust_accel_s (a_x^2 + a_y^2),
    a the modelled thrust accelerations; with no drag (b = 0) and the
    paper's thrust (no lag) P_u grows by exactly q h per tick."""
    q0, kf = 5e-7, 0.02
    p = load_params(overrides={"model": {"b_x_kg_m": 0.0, "b_y_kg_m": 0.0}, "execution": dict(
        fix_mode="kalman", kf_accel_psd_m2_s3=q0, kf_thrust_accel_s=kf, lag_compensation=False,
        kf_initial_vel_var_m2_s2=0.0, current_estimation=False)})
    vp = p.vehicle
    w_x, w_y = 100.0, 64.0           # V|V| of each rear screw and each lateral thruster
    a_x = vp.alpha_x_N_V2 * 2.0 * w_x / vp.M_x_kg
    a_y = vp.alpha_y_N_V2 * 2.0 * w_y / vp.M_y_kg
    for station, q in ((False, q0 + kf * (a_x ** 2 + a_y ** 2)), (True, p.kf_station_accel_psd_m2_s3)):
        pr = Predictor(p)
        pr.step(0.0, 0.0, 0.0)
        pr.set_control(w_x, w_y, w_y, station=station)
        pr.step(DT, 0.0, 0.0)            # the shafts reach their steady value at once
        pr.set_control(w_x, w_y, w_y, station=station)
        pu = pr.variances[2]
        pr.step(2 * DT, 0.0, 0.0)
        assert pr.variances[2] - pu == pytest.approx(q * DT, rel=1e-9)
