"""The force term of the transit noise scaled by the recent innovations
(ExecutionParams.kf_thrust_adapt_*, execution/predictor.py).

Off station the acceleration noise is q = kf_accel_psd_m2_s3 +
kf_thrust_accel_s s (a_x^2 + a_y^2), with m the mean NIS of the last
kf_thrust_adapt_fixes new fixes after the first: s = 0 at m <= nis_lo, 1 at
m >= nis_ref, linear between; 1 until kf_thrust_adapt_min_fixes of them have
come. Checked against hand-computed NIS values and, as in
test_execution_station.py, against the exact growth of P_u over one tick of a
model with no drag and no lag (P_u grows by q h).
"""

from __future__ import annotations

import math

import pytest

from execution.params import ParamsError, load_params
from execution.predictor import Predictor, thrust_noise_scale

DT = 0.1
Q0, KF = 5e-7, 0.02
R = 1e-3          # fixed fix variance, m^2
PV = 1e-3         # initial position variance, m^2
W_X, W_Y = 100.0, 64.0   # V|V| of each rear screw and each lateral thruster


def params(q0=Q0, **kw):
    ex = dict(fix_mode="kalman", fix_var_source="fixed", kf_fix_var_m2=R,
              kf_accel_psd_m2_s3=q0, kf_thrust_accel_s=KF, lag_compensation=False,
              kf_initial_pos_var_m2=PV, kf_initial_vel_var_m2_s2=0.0,
              kf_pos_psd_m2_s=0.0, current_estimation=False)
    ex.update(kw)
    return load_params(overrides={"model": {"b_x_kg_m": 0.0, "b_y_kg_m": 0.0},
                                  "execution": ex})


def thrust_q(p, scale):
    vp = p.vehicle
    a_x = vp.alpha_x_N_V2 * 2.0 * W_X / vp.M_x_kg
    a_y = vp.alpha_y_N_V2 * 2.0 * W_Y / vp.M_y_kg
    return p.kf_accel_psd_m2_s3 + KF * scale * (a_x ** 2 + a_y ** 2)


def pu_growth_after_fixes(p, innovations):
    """Fixes at t = 0 with the given innovations (the first on the initial
    state at the origin, each next one against the estimate then), then the
    growth of P_u over one thrusting tick, and the fixes' logged NIS."""
    pr = Predictor(p)
    pr.step(0.0, 0.0, 0.0)
    pr.set_control(0.0, 0.0, 0.0)
    nis = []
    t = 0.0
    for k, (ex, ey) in enumerate(innovations):
        t = round((k + 1) * DT, 10)
        X, Y = pr.estimate()[:2]
        pr.step(t, 0.0, 0.0)
        pr.set_control(0.0, 0.0, 0.0)
        X, Y = pr.estimate()[:2]
        rec = pr.add_fix(t, X + ex, Y + ey)
        nis.append(rec["nis"])
    pr.step(round(t + DT, 10), 0.0, 0.0)
    pr.set_control(W_X, W_Y, W_Y)
    pr.step(round(t + 2 * DT, 10), 0.0, 0.0)     # the shafts reach their steady value at once
    pr.set_control(W_X, W_Y, W_Y)
    pu = pr.variances[2]
    pr.step(round(t + 3 * DT, 10), 0.0, 0.0)
    return pr.variances[2] - pu, nis


def test_scale_closed_form():
    assert thrust_noise_scale([0.2, 0.4], 1.0, 2.0) == 0.0
    assert thrust_noise_scale([1.0, 2.0], 1.0, 2.0) == pytest.approx(0.5)
    assert thrust_noise_scale([1.0, 2.0, 6.0], 1.0, 2.0) == 1.0
    assert thrust_noise_scale([0.2, 0.4], 0.0, 2.0) == pytest.approx(0.15)
    assert thrust_noise_scale([3.0], 2.0, 4.0) == pytest.approx(0.5)


def test_nis_by_hand_and_the_scale_it_sets():
    # no base noise: after the first fix (left out of the scale) C_pp =
    # PV R / (PV + R) = 5e-4 m^2 per axis, unchanged at rest; the second fix
    # then has S = (5e-4 + R) I, NIS = (0.03^2 + 0.03^2) / 1.5e-3 = 1.2, so
    # with nis_lo 1 and nis_ref 2 the scale is 0.2
    p = params(q0=0.0, kf_thrust_adapt_fixes=4, kf_thrust_adapt_min_fixes=1,
               kf_thrust_adapt_nis_lo=1.0, kf_thrust_adapt_nis=2.0)
    growth, nis = pu_growth_after_fixes(p, [(0.0, 0.0), (0.03, 0.03)])
    assert nis[1] == pytest.approx(1.8e-3 / 1.5e-3, rel=1e-9)
    assert growth == pytest.approx(thrust_q(p, 0.2) * DT, rel=1e-9)


def test_scale_is_the_mean_of_the_last_fixes_after_the_first():
    p = params(kf_thrust_adapt_fixes=3, kf_thrust_adapt_min_fixes=2,
               kf_thrust_adapt_nis_lo=0.0, kf_thrust_adapt_nis=2.0)
    inn = [(0.5, 0.5), (0.001, 0.0), (0.0, 0.002), (0.003, -0.001), (0.0, 0.04)]
    growth, nis = pu_growth_after_fixes(p, inn)
    s = min(1.0, sum(nis[-3:]) / 3 / 2.0)
    assert 0.0 < s < 1.0
    assert growth == pytest.approx(thrust_q(p, s) * DT, rel=1e-9)
    # the first fix (the unknown initial position) never counts: however
    # large its innovation, small later ones take the term away
    p = params(kf_thrust_adapt_fixes=6, kf_thrust_adapt_min_fixes=2)
    growth, nis = pu_growth_after_fixes(p, [(3.0, -2.0), (0.001, 0.0), (0.0, 0.001)])
    assert growth == pytest.approx(thrust_q(p, 0.0) * DT, rel=1e-9)


def test_full_term_before_enough_fixes_and_when_off():
    # the first fix and one more: fewer than min_fixes = 2 judged
    p = params(kf_thrust_adapt_fixes=3, kf_thrust_adapt_min_fixes=2)
    growth, _ = pu_growth_after_fixes(p, [(0.0, 0.0), (0.0, 0.0)])
    assert growth == pytest.approx(thrust_q(p, 1.0) * DT, rel=1e-9)
    p = params(kf_thrust_adapt_fixes=0)
    growth, _ = pu_growth_after_fixes(p, [(0.0, 0.0)] * 8)
    assert growth == pytest.approx(thrust_q(p, 1.0) * DT, rel=1e-9)


def test_large_innovations_keep_the_whole_term():
    p = params(kf_thrust_adapt_fixes=2, kf_thrust_adapt_min_fixes=2)
    growth, nis = pu_growth_after_fixes(p, [(0.0, 0.0), (0.2, 0.0), (0.0, -0.2)])
    assert min(nis[1:]) > 4.0
    assert growth == pytest.approx(thrust_q(p, 1.0) * DT, rel=1e-9)


@pytest.mark.parametrize("name,value", [("kf_thrust_adapt_fixes", -1), ("kf_thrust_adapt_fixes", 1.5),
                                        ("kf_thrust_adapt_fixes", True), ("kf_thrust_adapt_nis", 0.0),
                                        ("kf_thrust_adapt_nis", math.inf), ("kf_thrust_adapt_nis", "2"),
                                        ("kf_thrust_adapt_nis_lo", -0.1), ("kf_thrust_adapt_nis_lo", 2.0),
                                        ("kf_thrust_adapt_min_fixes", 0), ("kf_thrust_adapt_min_fixes", 7)])
def test_bad_values_refused_by_name(name, value):
    with pytest.raises(ParamsError, match=name):
        load_params(overrides={"execution": {name: value}})


def test_paper_mode_leaves_the_term_alone():
    from pathlib import Path
    import tomllib
    root = Path(__file__).resolve().parents[1]
    paper = tomllib.loads((root / "config" / "paper_mode.toml").read_text())
    assert paper["execution"]["kf_thrust_adapt_fixes"] == 0
