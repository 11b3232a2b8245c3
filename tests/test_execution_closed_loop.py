"""Closed-loop tests of the execution level against an independent plant.

The truth plant here is written from the paper's eqs 1-5 (and the ASSUMED
heave model) with the numbers read straight from config/vehicle.toml, and
integrated with scipy's solve_ivp; it shares no code with execution/. The
execution level's voltages are applied with zero-order hold over each 0.1 s
tick; fixes are perfect (the truth) and the gyro exact. Also here: the
Lyapunov decrease (eq 11, 12) and a finite-difference check of eq 14.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from common.angles import wrap_pi
from execution import allocation, sliding_mode
from execution.level import ExecutionLevel
from execution.params import load_params

ROOT = Path(__file__).resolve().parent.parent
with open(ROOT / "config" / "vehicle.toml", "rb") as _fh:
    TOML = tomllib.load(_fh)
MD, HV, CT = TOML["model"], TOML["heave"], TOML["control"]
V_MAX = TOML["thrusters"]["v_max_V"]
M_X = MD["m_kg"] + MD["m_ax_kg"]
M_Y = MD["m_kg"] + MD["m_ay_kg"]
I_Z = MD["I_zz_kgm2"] + MD["I_azz_kgm2"]
DT = CT["dt_s"]

TABLE1 = [(2.13, -2.13, 0.0), (2.13, 0.0, 0.0), (2.13, 2.13, 0.0),
          (2.13, 0.0, 0.5236), (-2.74, -2.13, 0.0)]
# tank walls in the navigation frame (docs/MODEL.md section 8), with margin
TANK_X = (-2.74, 2.66)
TANK_Y = (-2.7, 2.7)


#: The default parameters with the paper's thrust model (alpha V|V| at once,
#: as this plant); the lag model's closed loop is in test_execution_lag.py.
PAPER_THRUST = dataclasses.replace(load_params(), lag_compensation=False)


def plant_rhs(t, s, uvec, v_vert):
    """Eqs 1-3 and 5 (u_c = 0) plus heave; s = X, Y, psi, u, v, r, d, w."""
    X, Y, psi, u, v, r, d, w = s
    ux, ub, us = uvec
    c, sn = math.cos(psi), math.sin(psi)
    return [c * u - sn * v, sn * u + c * v, r,
            (2 * MD["alpha_x_N_V2"] * ux - MD["b_x_kg_m"] * u * abs(u)) / M_X,
            (MD["alpha_y_N_V2"] * ub + MD["alpha_y_N_V2"] * us
             - MD["b_y_kg_m"] * v * abs(v)) / M_Y,
            (MD["alpha_psi_Nm_V2"] * ub - MD["alpha_psi_Nm_V2"] * us
             - MD["b_psi_kgm2"] * r * abs(r)) / I_Z,
            w,
            (2 * HV["alpha_z_N_V2"] * v_vert * abs(v_vert)
             - HV["b_z_kg_m"] * w * abs(w)) / HV["M_z_kg"]]


def volts_to_u(out):
    """Eq 6 from the actuator message's voltages (written independently)."""
    vls, vrs = out["v_ls"], out["v_rs"]
    return ((vls * abs(vls) + vrs * abs(vrs)) / 2,
            out["v_blr"] * abs(out["v_blr"]),
            out["v_slr"] * abs(out["v_slr"]))


def step_plant(s, t, uvec, v_vert, dense=False, span=DT):
    sol = solve_ivp(plant_rhs, (t, t + span), s, args=(uvec, v_vert),
                    rtol=1e-9, atol=1e-11, dense_output=dense)
    return sol.y[:, -1], sol


def nav(t, com, depth_com=0.0, mode="hold", fix=None):
    msg = {"type": "nav", "seq": 1, "t": t, "mode": mode,
           "X_com": com[0], "Y_com": com[1], "psi_com": com[2],
           "depth_com": depth_com, "fix": fix is not None}
    if fix is not None:
        msg.update(fix_t=fix[0], fix_X=fix[1], fix_Y=fix[2], fix_var=1e-3)
    return msg


def run_closed_loop(start, com, t_end, fix_every_s=DT, fix_delay_s=0.0,
                    params=None, depth_com=0.0):
    """Lockstep loop: nav (maybe with a fix) then sensors then plant.

    Fixes: every ``fix_every_s``, stamped ``fix_delay_s`` before the tick
    at which they are delivered (truth at the stamp from the dense output).
    Returns the final truth state and the level.
    """
    # the plant has no force lag, so neither has the controller's model
    lvl = ExecutionLevel(params or PAPER_THRUST)
    s = np.array(start, dtype=float)
    n = int(round(t_end / DT))
    every = max(1, int(round(fix_every_s / DT)))
    sols = []              # (t0, dense solution) of recent intervals
    for k in range(n):
        t = k * DT
        fix = None
        if k % every == 0:
            T = t - fix_delay_s
            if fix_delay_s == 0.0:
                fix = (t, s[0], s[1])
            elif T >= 0.0:
                for t0, sol in reversed(sols):
                    if t0 <= T <= t0 + DT:
                        st = sol.sol(T)
                        fix = (T, st[0], st[1])
                        break
        lvl.on_nav(nav(t, com, depth_com, fix=fix))
        out = lvl.on_sensors({"type": "sensors", "seq": 2, "tick": k,
                              "t": t, "psi": s[2], "r": s[5],
                              "depth": s[6]})
        assert out["fault"] == ""
        s, sol = step_plant(s, t, volts_to_u(out), out["v_vert"],
                            dense=fix_delay_s > 0.0)
        if fix_delay_s > 0.0:
            sols.append((t, sol))
            del sols[:-40]
    return s, lvl


def random_start(rng, com):
    X = float(np.clip(com[0] + rng.uniform(-1.5, 1.5), *TANK_X))
    Y = float(np.clip(com[1] + rng.uniform(-1.0, 1.0), *TANK_Y))
    psi = com[2] + rng.uniform(-0.6, 0.6)
    return [X, Y, psi, 0.0, 0.0, 0.0, 0.4, 0.0]


def pose_error(s, com):
    return (math.hypot(s[0] - com[0], s[1] - com[1]),
            abs(wrap_pi(s[2] - com[2])))


@pytest.mark.parametrize("pose", TABLE1)
def test_table1_pose_reached_with_fixes_every_tick(pose):
    """Each Table 1 pose from random starts: < 1 cm and < 0.01 rad."""
    rng = np.random.default_rng(1996 + TABLE1.index(pose))
    for _ in range(2):
        start = random_start(rng, pose)
        s, lvl = run_closed_loop(start, pose, 60.0, depth_com=0.4)
        pos_err, psi_err = pose_error(s, pose)
        start_err = math.hypot(start[0] - pose[0], start[1] - pose[1])
        assert start_err > 0.1          # the test did move the vehicle
        assert pos_err < 0.01, (start, s[:3])
        assert psi_err < 0.01, (start, s[:3])
        assert abs(s[6] - 0.4) < 0.01


@pytest.mark.parametrize("pose", [TABLE1[0], TABLE1[3]])
def test_table1_pose_reached_with_sparse_delayed_fixes(pose):
    """Fixes every 3 s, each stamped 1.25 s before it is delivered (between
    ticks): the replay predictor still brings the vehicle within 1 cm."""
    rng = np.random.default_rng(7 + TABLE1.index(pose))
    start = random_start(rng, pose)
    s, lvl = run_closed_loop(start, pose, 70.0, fix_every_s=3.0,
                             fix_delay_s=1.25)
    pos_err, psi_err = pose_error(s, pose)
    assert lvl.predictor.fixes >= 20
    assert lvl.predictor.stale_fixes == 0
    assert pos_err < 0.01, (start, s[:3])
    assert psi_err < 0.01


# -- Lyapunov function (eqs 11, 12) and eq 14 ---------------------------------

P = load_params()


def sigma_true(s, com, zdot_com=(0.0, 0.0, 0.0)):
    """Eq 10 written with numpy matrices from the truth state."""
    X, Y, psi, u, v, r = s[:6]
    h = np.array([[math.cos(psi), -math.sin(psi), 0],
                  [math.sin(psi), math.cos(psi), 0], [0, 0, 1]])
    S2 = np.diag([CT["lambda_x_per_s"], CT["lambda_y_per_s"], CT["lambda_psi_per_s"]])
    zt = np.array(com, dtype=float) - np.array([X, Y, psi])
    zt[2] = (zt[2] + math.pi) % (2 * math.pi) - math.pi
    return np.asarray(zdot_com) - h @ np.array([u, v, r]) + S2 @ zt


def test_lyapunov_decreases_outside_boundary_layer():
    """V = sigma'sigma/2 falls at every unsaturated tick with some
    |sigma_i| > phi_i (ideal model: plant = controller model, true state)."""
    phi = np.array([CT["phi_x_m_s"], CT["phi_y_m_s"], CT["phi_psi_rad_s"]])
    rng = np.random.default_rng(11)
    checked = 0
    # sway and yaw saturate as soon as their surfaces leave the boundary
    # layer (M_y eta_y > 2 alpha_y v_max^2), so the unsaturated ticks
    # outside the layer come from surge: large X errors, small Y and psi.
    for _ in range(12):
        com = (rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5),
               rng.uniform(-0.5, 0.5))
        s = np.array([com[0] + rng.choice([-1, 1]) * rng.uniform(0.8, 1.6),
                      com[1] + rng.uniform(-0.1, 0.1),
                      com[2] + rng.uniform(-0.15, 0.15),
                      rng.uniform(-0.1, 0.1), rng.uniform(-0.01, 0.01),
                      rng.uniform(-0.02, 0.02), 0.0, 0.0])
        for k in range(60):
            out = sliding_mode.control(P.vehicle, P.control, com,
                                       (s[0], s[1], s[2]),
                                       (s[3], s[4], s[5]))
            sig = sigma_true(s, com)
            assert np.allclose(sig, out.sigma, atol=1e-12)
            sat = allocation.is_saturated(out.u, V_MAX)
            uvec = volts_to_u(dict(zip(
                ("v_ls", "v_rs", "v_blr", "v_slr"),
                allocation.to_voltages(out.u, V_MAX))))
            s, _ = step_plant(s, k * DT, uvec, 0.0)
            if not sat and np.any(np.abs(sig) > phi):
                sig2 = sigma_true(s, com)
                assert sig2 @ sig2 < sig @ sig, (k, sig, sig2)
                checked += 1
    assert checked >= 40


@pytest.mark.parametrize("seed", range(6))
def test_control_law_finite_difference_eq14(seed):
    """Apply u for +-h on the ideal model: (sigma(+h) - sigma(-h)) / 2h
    equals -F (eq 14), including commanded rates and accelerations."""
    rng = np.random.default_rng(seed)
    s = np.concatenate([rng.uniform(-2, 2, 2), rng.uniform(-3, 3, 1),
                        rng.uniform(-0.5, 0.5, 2), rng.uniform(-0.3, 0.3, 1),
                        [0.0, 0.0]])
    z0 = np.array([rng.uniform(-2, 2), rng.uniform(-2, 2),
                   rng.uniform(-3, 3)])
    zd = rng.uniform(-0.1, 0.1, 3) if seed % 2 else np.zeros(3)
    zdd = rng.uniform(-0.05, 0.05, 3) if seed % 2 else np.zeros(3)
    reaching = "tanh" if seed >= 4 else "sat"
    out = sliding_mode.control(P.vehicle, P.control, tuple(z0),
                               tuple(s[:3]), tuple(s[3:6]), tuple(zd),
                               tuple(zdd), reaching=reaching)
    sig0 = sigma_true(s, z0, zd)
    eta = np.array([CT["eta_x_m_s2"], CT["eta_y_m_s2"], CT["eta_psi_rad_s2"]])
    phi = np.array([CT["phi_x_m_s"], CT["phi_y_m_s"], CT["phi_psi_rad_s"]])
    q = sig0 / phi
    F = eta * (np.clip(q, -1, 1) if reaching == "sat" else np.tanh(q))
    h = 1e-3

    def sig_at(dt_):
        sol = solve_ivp(plant_rhs, (0.0, dt_), s, args=(out.u, 0.0),
                        rtol=1e-12, atol=1e-13, method="DOP853")
        com = z0 + zd * dt_ + 0.5 * zdd * dt_ ** 2
        return sigma_true(sol.y[:, -1], com, zd + zdd * dt_)

    sdot = (sig_at(h) - sig_at(-h)) / (2 * h)
    assert np.allclose(sdot, -F, atol=2e-6, rtol=0), (sdot, -F)


def test_control_law_matches_matrix_form():
    """The float implementation equals the matrix form of docs/MODEL.md
    section 3 (eqs 15-17), computed here with numpy."""
    rng = np.random.default_rng(5)
    M = np.diag([M_X, M_Y, I_Z])
    g = np.array([[2 * MD["alpha_x_N_V2"], 0, 0],
                  [0, MD["alpha_y_N_V2"], MD["alpha_y_N_V2"]],
                  [0, MD["alpha_psi_Nm_V2"], -MD["alpha_psi_Nm_V2"]]])
    S2 = np.diag([CT["lambda_x_per_s"], CT["lambda_y_per_s"], CT["lambda_psi_per_s"]])
    for _ in range(20):
        X, Y, psi = rng.uniform(-3, 3, 3)
        u, v, r = rng.uniform(-0.5, 0.5, 3)
        z_com = rng.uniform(-3, 3, 3)
        zd = rng.uniform(-0.2, 0.2, 3)
        zdd = rng.uniform(-0.1, 0.1, 3)
        c, sn = math.cos(psi), math.sin(psi)
        h = np.array([[c, -sn, 0], [sn, c, 0], [0, 0, 1]])
        hdot = r * np.array([[-sn, -c, 0], [c, -sn, 0], [0, 0, 0]])
        x = np.array([u, v, r])
        f = -np.array([MD["b_x_kg_m"], MD["b_y_kg_m"], MD["b_psi_kgm2"]]) * x * np.abs(x)
        zt = z_com - np.array([X, Y, psi])
        zt[2] = math.atan2(math.sin(zt[2]), math.cos(zt[2]))
        ztd = zd - h @ x
        sig = ztd + S2 @ zt
        eta = np.array([CT["eta_x_m_s2"], CT["eta_y_m_s2"], CT["eta_psi_rad_s2"]])
        phi = np.array([CT["phi_x_m_s"], CT["phi_y_m_s"], CT["phi_psi_rad_s"]])
        F = eta * np.clip(sig / phi, -1, 1)
        xdot_com = h.T @ (-hdot @ h.T @ zd + zdd)
        rhs = (M @ xdot_com - f + M @ h.T @ (hdot @ h.T + S2) @ ztd
               + M @ h.T @ F)
        expect = np.linalg.solve(g, rhs)
        out = sliding_mode.control(P.vehicle, P.control, tuple(z_com),
                                   (X, Y, psi), (u, v, r), tuple(zd),
                                   tuple(zdd))
        assert np.allclose(out.u, expect, rtol=1e-10, atol=1e-9)
        assert np.allclose(out.sigma, sig, atol=1e-12)
