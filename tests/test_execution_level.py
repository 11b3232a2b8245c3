"""ExecutionLevel: modes, watchdog, depth hold, message handling."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from execution.errors import ExecutionInputError
from execution.level import FIX_FIELDS, ExecutionLevel
from execution.params import load_params

P = load_params()
DT = P.control.dt_s
VOLTS = ("v_ls", "v_rs", "v_blr", "v_slr", "v_vert")
# the schema's actuators fields, less 'phase' (the service adds it)
with open(Path(__file__).resolve().parent.parent / "bridge" / "schema.json",
          encoding="utf-8") as _fh:
    ACTUATOR_FIELDS = set(json.load(_fh)["types"]["actuators"]["fields"]) - {"phase"}
ESTIMATE_FIELDS = {"t", "X_hat", "Y_hat", "u_hat", "v_hat", "psi", "r",
                   "depth", "fixes", "fault"}


def nav(t, mode="hold", com=(2.13, 0.0, 0.5), depth_com=0.4, fix=None):
    m = {"type": "nav", "seq": 3, "t": t, "mode": mode, "X_com": com[0],
         "Y_com": com[1], "psi_com": com[2], "depth_com": depth_com,
         "fix": fix is not None}
    if fix:
        m.update(fix_t=fix[0], fix_X=fix[1], fix_Y=fix[2], fix_var=1e-3)
    return m


def sensors(t, psi=0.0, r=0.0, depth=0.0):
    return {"type": "sensors", "seq": 4, "tick": int(round(t / DT)),
            "t": t, "psi": psi, "r": r, "depth": depth}


class Clock:
    def __init__(self):
        self.now = 0.0

    def __call__(self):
        return self.now


def test_reply_fields_match_schema():
    lvl = ExecutionLevel(P)
    est = lvl.on_nav(nav(0.0, fix=(0.0, 0.0, 0.0)))
    assert set(est) == ESTIMATE_FIELDS
    out = lvl.on_sensors(sensors(0.0))
    assert set(out) == ACTUATOR_FIELDS
    assert out["mode"] == "hold" and out["fault"] == ""


def test_off_mode_all_zero():
    lvl = ExecutionLevel(P)
    lvl.on_nav(nav(0.0, mode="off", fix=(0.0, 0.0, 0.0)))
    out = lvl.on_sensors(sensors(0.0, psi=1.0))
    assert all(out[v] == 0.0 for v in VOLTS)


def test_depth_mode_only_vertical():
    lvl = ExecutionLevel(P)
    lvl.on_nav(nav(0.0, mode="depth", fix=(0.0, 0.0, 0.0)))
    out = lvl.on_sensors(sensors(0.0, psi=1.0))
    assert all(out[v] == 0.0 for v in VOLTS[:4])
    assert out["v_vert"] > 0.0           # 0 m -> 0.4 m: push down
    assert (out["surf_x"], out["surf_y"], out["surf_psi"]) == (0, 0, 0)


def test_hold_waits_for_first_fix():
    lvl = ExecutionLevel(P)
    lvl.on_nav(nav(0.0))
    out = lvl.on_sensors(sensors(0.0))
    assert all(out[v] == 0.0 for v in VOLTS[:4])
    assert out["v_vert"] != 0.0
    assert (out["X_hat"], out["Y_hat"]) == (0.0, 0.0)
    lvl.on_nav(nav(DT, fix=(0.05, 0.0, 0.0)))
    out = lvl.on_sensors(sensors(DT))
    assert out["v_ls"] > 0.0               # X_com = 2.13 ahead
    assert out["surf_x"] > 0.0


def test_voltages_within_limit_and_lateral_sign():
    lvl = ExecutionLevel(P)
    lvl.on_nav(nav(0.0, com=(0.0, 3.0, 0.0), fix=(0.0, 0.0, 0.0)))
    out = lvl.on_sensors(sensors(0.0))
    # big +Y error at psi = 0: both lateral thrusters push +y, saturated
    assert out["v_blr"] == pytest.approx(P.vehicle.v_max_V)
    assert out["v_slr"] == pytest.approx(P.vehicle.v_max_V)
    assert all(abs(out[v]) <= P.vehicle.v_max_V for v in VOLTS)


def test_nav_watchdog_trips_after_one_simulated_second():
    lvl = ExecutionLevel(P)
    lvl.on_nav(nav(0.0, fix=(0.0, 0.0, 0.0)))
    tripped_at = None
    for k in range(20):
        # a live gyro (changing readings), so only the nav timer can trip
        out = lvl.on_sensors(sensors(k * DT, psi=0.01 * k, r=0.1))
        if out["fault"]:
            tripped_at = k * DT
            assert all(out[v] == 0.0 for v in VOLTS)
            assert "nav" in out["fault"]
            break
        assert out["v_ls"] != 0.0
    assert tripped_at == pytest.approx(1.1)      # age 1.1 s > 1.0 s
    # a fresh nav clears it
    lvl.on_nav(nav(tripped_at))
    out = lvl.on_sensors(sensors(tripped_at + DT, psi=0.5, r=0.1))
    assert out["fault"] == "" and out["v_ls"] != 0.0


def test_gyro_nan_faults_and_estimate_stays_finite():
    lvl = ExecutionLevel(P)
    lvl.on_nav(nav(0.0, fix=(0.0, 0.0, 0.0)))
    lvl.on_sensors(sensors(0.0))
    lvl.on_nav(nav(DT))
    out = lvl.on_sensors(sensors(DT, psi=math.nan))
    assert "gyro" in out["fault"]
    assert all(out[v] == 0.0 for v in VOLTS)
    assert all(math.isfinite(out[k]) for k in ("X_hat", "Y_hat", "u_hat"))
    est = lvl.on_nav(nav(2 * DT))
    assert "gyro" in est["fault"] and math.isfinite(est["psi"])
    out = lvl.on_sensors(sensors(2 * DT, psi=0.01))
    assert out["fault"] == ""


def test_frozen_gyro_latches_until_off():
    params = dataclasses.replace(P, gyro_frozen_ticks=5)
    lvl = ExecutionLevel(params)
    # heading error: a yaw moment is commanded every tick
    lvl.on_nav(nav(0.0, com=(0.0, 0.0, 0.4), fix=(0.0, 0.0, 0.0)))
    faults = []
    for k in range(10):
        lvl.on_nav(nav(k * DT, com=(0.0, 0.0, 0.4)))
        out = lvl.on_sensors(sensors(k * DT, psi=0.1, r=0.0))
        faults.append(out["fault"])
    assert faults[4] == ""
    assert "frozen" in faults[5] and "frozen" in faults[-1]
    lvl.on_nav(nav(1.0, mode="off"))
    lvl.on_nav(nav(1.0, com=(0.0, 0.0, 0.4)))
    out = lvl.on_sensors(sensors(1.0, psi=0.1, r=0.0))
    assert out["fault"] == ""


def test_same_gyro_without_yaw_command_is_not_frozen():
    params = dataclasses.replace(P, gyro_frozen_ticks=3)
    lvl = ExecutionLevel(params)
    for k in range(10):
        lvl.on_nav(nav(k * DT, mode="depth"))
        out = lvl.on_sensors(sensors(k * DT))
        assert out["fault"] == ""


def test_wall_clock_sensors_watchdog():
    clock = Clock()
    lvl = ExecutionLevel(P, clock=clock)
    lvl.on_nav(nav(0.0, fix=(0.0, 0.0, 0.0)))
    lvl.on_sensors(sensors(0.0))
    clock.now = 0.4
    assert lvl.check_watchdog(clock.now) == ""
    clock.now = 0.6
    f = lvl.check_watchdog(clock.now)
    assert "sensors" in f
    assert "sensors" in lvl.on_nav(nav(0.1))["fault"]
    lvl.on_sensors(sensors(0.1))
    assert lvl.current_fault == ""


def test_realtime_nav_watchdog_on_wall_clock():
    clock = Clock()
    params = dataclasses.replace(P, clock_mode="realtime")
    lvl = ExecutionLevel(params, clock=clock)
    lvl.on_nav(nav(0.0, fix=(0.0, 0.0, 0.0)))
    # simulated time races ahead (warp) but the wall clock does not
    out = lvl.on_sensors(sensors(5.0))
    assert out["fault"] == ""
    clock.now = 1.5
    out = lvl.on_sensors(sensors(5.1))
    assert "nav" in out["fault"]
    assert "nav" in lvl.check_watchdog(1.6)


def test_fix_log_rows_and_pending_fix():
    rows = []
    lvl = ExecutionLevel(P, fix_log=rows.append)
    lvl.on_nav(nav(0.0, mode="off"))
    lvl.on_sensors(sensors(0.0))
    # T between the last sensors time (0.0) and the coming tick (0.1)
    est = lvl.on_nav(nav(0.1, mode="off", fix=(0.05, 1.0, 2.0)))
    assert est["fixes"] == 0 and rows == []
    out = lvl.on_sensors(sensors(0.1))
    assert len(rows) == 1
    assert set(rows[0]) == set(FIX_FIELDS) and len(FIX_FIELDS) == 16 and rows[0]["R_m2"] == 1e-3
    assert rows[0]["accepted"] == 1 and rows[0]["gate_dist_m"] == -1.0
    assert rows[0]["t_detect"] == 0.05 and rows[0]["t_applied"] == 0.1
    # at rest; the first fix: K ~ 100 / (100 + R) (unknown position; the
    # variance grew a little over the 0.05 s to T)
    K = P.kf_initial_pos_var_m2 / (P.kf_initial_pos_var_m2 + P.kf_fix_var_m2)
    assert out["X_hat"] == pytest.approx(K * 1.0, rel=1e-7)
    assert out["Y_hat"] == pytest.approx(K * 2.0, rel=1e-7)
    assert rows[0]["X_hat_after"] == pytest.approx(K * 1.0, rel=1e-7)
    assert lvl.on_nav(nav(0.2, mode="off"))["fixes"] == 1


def test_retried_sensors_gets_same_reply_and_time_cannot_go_back():
    lvl = ExecutionLevel(P)
    lvl.on_nav(nav(0.0, fix=(0.0, 0.5, 0.5)))
    a = lvl.on_sensors(sensors(0.0))
    b = lvl.on_sensors(sensors(0.0))
    assert a == b
    lvl.on_sensors(sensors(0.1))
    with pytest.raises(ExecutionInputError) as ei:
        lvl.on_sensors(sensors(0.05))
    assert ei.value.field == "t"


@pytest.mark.parametrize("bad,field", [
    ({"mode": "fly"}, "mode"), ({"X_com": "2"}, "X_com"),
    ({"psi_com": math.inf}, "psi_com"), ({"fix": 1}, "fix"),
    ({"fix": True}, "fix_t")])
def test_bad_nav_names_field(bad, field):
    lvl = ExecutionLevel(P)
    msg = nav(0.0)
    msg.update(bad)
    with pytest.raises(ExecutionInputError) as ei:
        lvl.on_nav(msg)
    assert ei.value.field == field
    assert isinstance(ei.value, ValueError)


def test_bad_sensors_names_field():
    lvl = ExecutionLevel(P)
    msg = sensors(0.0)
    del msg["r"]
    with pytest.raises(ExecutionInputError) as ei:
        lvl.on_sensors(msg)
    assert ei.value.field == "r"
    msg = sensors(0.0)
    msg["t"] = True
    with pytest.raises(ExecutionInputError, match="t"):
        lvl.on_sensors(msg)


def heave_rhs(t, s, vz):
    """The ASSUMED heave model, written from config/vehicle.toml values."""
    d, w = s
    vp = P.vehicle
    return [w, (2 * vp.alpha_z_N_V2 * vz * abs(vz) - vp.b_z_kg_m * w * abs(w)) / vp.M_z_kg]


@pytest.mark.parametrize("rate", ["model", "filter"])
def test_depth_hold_reaches_0p4(rate):
    params = dataclasses.replace(P, depth_rate=rate)
    lvl = ExecutionLevel(params)
    s = np.array([0.0, 0.0])
    for k in range(400):
        t = k * DT
        lvl.on_nav(nav(t, mode="depth", depth_com=0.4))
        out = lvl.on_sensors(sensors(t, depth=float(s[0])))
        assert all(out[v] == 0.0 for v in VOLTS[:4])
        s = solve_ivp(heave_rhs, (t, t + DT), s, args=(out["v_vert"],),
                      rtol=1e-9, atol=1e-11).y[:, -1]
        if k == 50:
            assert s[0] > 0.1                # it is on its way down
    assert abs(s[0] - 0.4) < 0.005
    assert abs(s[1]) < 1e-3
