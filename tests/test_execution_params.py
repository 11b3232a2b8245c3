"""Parameters from config/vehicle.toml, overrides and errors; allocation."""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import pytest
from hypothesis import given, strategies as st

from execution import allocation, dynamics
from execution.params import ParamsError, load_params
from execution.sliding_mode import reaching_term

ROOT = Path(__file__).resolve().parent.parent
with open(ROOT / "config" / "vehicle.toml", "rb") as fh:
    TOML = tomllib.load(fh)
P = load_params()
VMAX = TOML["thrusters"]["v_max_V"]


def test_values_come_from_the_toml():
    vp, cp = P.vehicle, P.control
    for sec in ("model", "heave", "thrusters"):
        for k, v in TOML[sec].items():
            assert getattr(vp, k) == v, k
    for k, v in TOML["control"].items():
        assert getattr(cp, k) == v, k
    m = TOML["model"]
    assert vp.M_x_kg == pytest.approx(m["m_kg"] + m["m_ax_kg"])
    assert vp.M_y_kg == pytest.approx(350.7)        # docs/MODEL.md section 1
    assert vp.I_z_kgm2 == pytest.approx(107.2)


def test_defaults_and_the_papers_values():
    """The defaults go beyond the paper (Kalman fix update, lag model,
    current estimate); config/paper_mode.toml [execution] gives back the
    paper's eq 24 reset, thrust alpha V|V| at once and u_c = 0."""
    assert P.fix_mode == "kalman" and P.reaching == "sat"
    assert P.lag_compensation is True and P.current_estimation is True
    assert P.apply_at_arrival is False and P.nav_timeout_s == 1.0
    with open(ROOT / "config" / "paper_mode.toml", "rb") as fh:
        paper = tomllib.load(fh)["execution"]
    pp = load_params(overrides={"execution": paper})
    assert pp.fix_mode == "reset" and pp.lag_compensation is False
    assert pp.current_estimation is False


def test_overrides_nested_and_dotted():
    p = load_params(overrides={"model": {"b_x_kg_m": 70.0},
                               "control.eta_x_m_s2": 0.3,
                               "execution": {"fix_mode": "variance"}})
    assert p.vehicle.b_x_kg_m == 70.0 and p.control.eta_x_m_s2 == 0.3
    assert p.fix_mode == "variance"
    assert p.vehicle.b_y_kg_m == TOML["model"]["b_y_kg_m"]


@pytest.mark.parametrize("ov,key", [
    ({"model": {"b_q": 1.0}}, "model.b_q"),
    ({"control.eta_x_m_s2": "fast"}, "control.eta_x_m_s2"),
    ({"execution": {"fix_mode": "kalmann"}}, "execution.fix_mode"),
    ({"execution": {"lag_compensation": 1}}, "execution.lag_compensation"),
    ({"execution": {"screw_lag_a": 0.0}}, "execution.screw_lag_a"),
    ({"execution": {"lag_command_tau_s": -1.0}}, "execution.lag_command_tau_s"),
    ({"execution": {"kf_accel_psd_m2_s3": math.nan}}, "execution.kf_accel_psd_m2_s3"),
    ({"execution": {"current_settle_fixes": 0}}, "execution.current_settle_fixes"),
    ({"execution": {"history_s": -1.0}}, "execution.history_s"),
    ({"nonsense": {"a": 1}}, "nonsense"),
    ({"model": {"alpha_x_N_V2": 0.0}}, "model.alpha_x_N_V2")])
def test_bad_overrides_name_the_key(ov, key):
    with pytest.raises(ParamsError) as ei:
        load_params(overrides=ov)
    assert ei.value.key == key
    assert key in str(ei.value)


def test_missing_key_in_file(tmp_path):
    text = (ROOT / "config" / "vehicle.toml").read_text()
    bad = tmp_path / "v.toml"
    bad.write_text(text.replace("b_psi_kgm2 = 74.86", ""))
    with pytest.raises(ParamsError, match="b_psi"):
        load_params(bad)


squared = st.floats(-VMAX ** 2, VMAX ** 2, allow_nan=False)


@given(squared, squared, squared)
def test_allocation_round_trip(ux, ub, us):
    volts = allocation.to_voltages((ux, ub, us), VMAX)
    assert volts[0] == volts[1]                 # v_ls = v_rs = v_x
    back = allocation.to_control(*volts)
    assert back == pytest.approx((ux, ub, us), rel=1e-12, abs=1e-9)


@given(st.floats(-1e6, 1e6, allow_nan=False), st.floats(0.1, 30.0))
def test_allocation_saturates_with_sign(q, vmax):
    v = allocation.to_voltages((q, q, -q), vmax)
    assert all(abs(x) <= vmax for x in v)
    if abs(q) > vmax ** 2:
        assert v[0] == math.copysign(vmax, q) and v[3] == -v[0]
        assert allocation.is_saturated((q, 0, 0), vmax)
    else:
        assert v[0] == pytest.approx(math.copysign(math.sqrt(abs(q)), q))


def test_eq6_rear_screw_average():
    # v_x|v_x| = (v_ls|v_ls| + v_rs|v_rs|)/2
    assert allocation.to_control(10.0, -4.0, 3.0, -2.0) == (42.0, 9.0, -4.0)


def test_model_steady_states_match_notes():
    """docs/MODEL.md section 8: at 24 V u = 1.01 m/s, v = 0.16, r = 0.35."""
    vp = P.vehicle
    q = VMAX ** 2
    u = math.sqrt(2 * vp.alpha_x_N_V2 * q / vp.b_x_kg_m)
    v = math.sqrt(2 * vp.alpha_y_N_V2 * q / vp.b_y_kg_m)
    r = math.sqrt(2 * vp.alpha_psi_Nm_V2 * q / vp.b_psi_kgm2)
    assert (round(u, 2), round(v, 2), round(r, 2)) == (1.01, 0.16, 0.35)
    assert dynamics.body_accel(vp, u, 0, 0, q, 0, 0)[0] == pytest.approx(
        0, abs=1e-12)
    assert dynamics.body_accel(vp, 0, v, 0, 0, q, q)[1] == pytest.approx(
        0, abs=1e-12)
    assert dynamics.body_accel(vp, 0, 0, r, 0, q, -q)[2] == pytest.approx(
        0, abs=1e-12)
    f = dynamics.input_force(vp, 1.0, 2.0, 3.0)
    assert dynamics.input_gain_inverse(vp, *f) == pytest.approx((1, 2, 3))


def test_reaching_term():
    assert reaching_term(0.3, 0.15, 0.06) == 0.15
    assert reaching_term(-0.03, 0.15, 0.06) == pytest.approx(-0.075)
    assert reaching_term(0.06, 0.15, 0.06, "tanh") == pytest.approx(
        0.15 * math.tanh(1.0))
    with pytest.raises(ValueError):
        reaching_term(0.1, 1, 1, "sign")
