"""The station slope of the sliding surface (ExecutionParams.station_lambda_*,
execution/level.py).

Against the hand-computed surface of eq 10 with psi = 0, S1 = I:
sigma_x = -u + lambda_x (X_com - X^), sigma_y = -v + lambda_y (Y_com - Y^),
sigma_psi = -r + lambda_psi (psi_com - psi), where lambda_x = lambda_y is the
station slope on a station tick and Table 2's 0.2 1/s on any other tick;
lambda_psi is always Table 2's.
"""

from __future__ import annotations

import math

import pytest

from execution.level import ExecutionLevel
from execution.params import ParamsError, load_params
from execution.predictor import Predictor

DT = 0.1
LAM_T2 = 0.2        # Table 2, config/vehicle.toml [control]
LAM_ST = 0.1


def params(**kw):
    base = dict(current_estimation=False, station_lambda_per_s=LAM_ST, station_lambda_test_fixes=0)
    base.update(kw)
    return load_params(overrides={"execution": base})


def nav(t, com, fix=None, rates=(0.0, 0.0, 0.0)):
    m = {"type": "nav", "seq": 1, "t": t, "mode": "hold", "X_com": com[0],
         "Y_com": com[1], "psi_com": com[2], "depth_com": 0.4,
         "fix": fix is not None,
         "Xdot_com": rates[0], "Ydot_com": rates[1], "psidot_com": rates[2]}
    if fix:
        m.update(fix_t=fix[0], fix_X=fix[1], fix_Y=fix[2], fix_var=1e-3)
    return m


def sensors(t):
    return {"type": "sensors", "seq": 2, "tick": round(t / DT), "t": t,
            "psi": 0.0, "r": 0.0, "depth": 0.4}


def first_hold_tick(p, com, rates=(0.0, 0.0, 0.0)):
    """The reply of the first tick after a fix at (0, 0), held on com."""
    lvl = ExecutionLevel(p)
    lvl.on_nav(nav(0.0, com, rates=rates))
    lvl.on_sensors(sensors(0.0))
    lvl.on_nav(nav(DT, com, fix=(0.05, 0.0, 0.0), rates=rates))
    return lvl.on_sensors(sensors(DT))


def expected(out, com, lam, rates=(0.0, 0.0, 0.0)):
    return (rates[0] - out["u_hat"] + lam * (com[0] - out["X_hat"]),
            rates[1] - out["v_hat"] + lam * (com[1] - out["Y_hat"]),
            rates[2] - 0.0 + LAM_T2 * (com[2] - 0.0))


def surf(out):
    return out["surf_x"], out["surf_y"], out["surf_psi"]


def test_station_tick_uses_the_station_slope_hand_computed():
    com = (0.06, -0.04, 0.3)               # 7.2 cm from the estimate: station
    out = first_hold_tick(params(), com)
    assert math.hypot(out["X_hat"], out["Y_hat"]) < 0.01   # the fix took
    assert surf(out) == pytest.approx(expected(out, com, LAM_ST), abs=1e-12)
    # and not Table 2's: the two differ by 0.1 * 6 cm = 6 mm/s on x
    assert out["surf_x"] != pytest.approx(
        expected(out, com, LAM_T2)[0], abs=1e-3)


def test_far_set_point_keeps_table_2():
    com = (0.5, 0.0, 0.3)                  # beyond kf_station_radius_m
    out = first_hold_tick(params(), com)
    assert surf(out) == pytest.approx(expected(out, com, LAM_T2), abs=1e-12)


def test_trajectory_keeps_table_2():
    com, rates = (0.06, -0.04, 0.3), (0.01, 0.0, 0.0)
    out = first_hold_tick(params(), com, rates=rates)
    assert surf(out) == pytest.approx(expected(out, com, LAM_T2, rates),
                                      abs=1e-12)


def test_zero_is_table_2_and_the_paper_mode_value():
    com = (0.06, -0.04, 0.3)
    out = first_hold_tick(params(station_lambda_per_s=0.0), com)
    assert surf(out) == pytest.approx(expected(out, com, LAM_T2), abs=1e-12)
    # the default method's slope is the measured 0.1 1/s; the paper's is off
    assert load_params().station_lambda_per_s == LAM_ST
    import tomllib
    from pathlib import Path
    paper = tomllib.loads((Path(__file__).resolve().parents[1] / "config" / "paper_mode.toml")
                          .read_text(encoding="utf-8"))
    assert paper["execution"]["station_lambda_per_s"] == 0.0


def test_a_current_estimate_above_the_limit_keeps_table_2(monkeypatch):
    com = (0.06, -0.04, 0.3)
    # |c| = 5.66 mm/s > 5 mm/s; the current enters neither the control nor
    # sigma here (current_estimation is off), only the switch reads it
    monkeypatch.setattr(Predictor, "current",
                        property(lambda self: (0.004, 0.004)))
    out = first_hold_tick(params(), com)
    assert surf(out) == pytest.approx(expected(out, com, LAM_T2), abs=1e-12)
    out = first_hold_tick(params(station_lambda_max_current_m_s=math.inf),
                          com)
    assert surf(out) == pytest.approx(expected(out, com, LAM_ST), abs=1e-12)


@pytest.mark.parametrize("key, bad", [("station_lambda_per_s", -0.1),
                                      ("station_lambda_per_s", math.inf),
                                      ("station_lambda_max_current_m_s", -1.0)])
def test_bad_values_are_refused_by_name(key, bad):
    with pytest.raises(ParamsError, match=key):
        params(**{key: bad})
