"""The execution level's force-lag model (execution/lag.py, the predictor's
shaft states) and the command that accounts for it, against closed forms,
scipy and a lagged plant written here from the equations.

The lag law dOmega/dt = a (V|V| - Omega|Omega|) has, for a constant V > 0
from Omega = 0, the closed form Omega(t) = V tanh(a V t); its steady state is
Omega = V, so the steady thrust is the paper's alpha V|V|; linearised about
Omega_0 its time constant is 1 / (2 a Omega_0).
"""

from __future__ import annotations

import ast
import dataclasses
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from execution import lag
from execution.level import ExecutionLevel
from execution.params import load_params
from execution.predictor import Predictor

ROOT = Path(__file__).resolve().parent.parent
with open(ROOT / "config" / "vehicle.toml", "rb") as _fh:
    TOML = tomllib.load(_fh)
MD = TOML["model"]
M_X = MD["m_kg"] + MD["m_ax_kg"]
M_Y = MD["m_kg"] + MD["m_ay_kg"]
I_Z = MD["I_zz_kgm2"] + MD["I_azz_kgm2"]
V_MAX = TOML["thrusters"]["v_max_V"]
P = load_params()
DT = P.control.dt_s
A_S, A_L = P.screw_lag_a, P.lateral_lag_a


def test_defaults_are_the_execution_levels_own():
    assert P.lag_compensation is True
    assert lag.coefficients(P) == (A_S, A_S, A_L, A_L)
    assert lag.coefficients(dataclasses.replace(P, lag_compensation=False)) is None


def test_execution_never_reads_the_world():
    """No module of execution/ imports sim/ or names a scenario file: the lag
    coefficients are the execution level's own (ExecutionParams)."""
    for path in sorted((ROOT / "execution").glob("*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                assert not any(a.name.split(".")[0] == "sim" for a in node.names), path
            elif isinstance(node, ast.ImportFrom):
                assert (node.module or "").split(".")[0] != "sim", path
            elif isinstance(node, ast.Constant) and isinstance(node.value, str):
                assert "scenarios" not in node.value and "screw_lag_a =" not in node.value, path
    # and a world with another lag leaves the execution level's parameters alone
    assert load_params().screw_lag_a == load_params(
        overrides={"execution": {}}).screw_lag_a


@pytest.mark.parametrize("V", [3.0, 12.0, 24.0])
def test_shaft_from_rest_is_the_tanh_closed_form(V):
    """Constant V from Omega = 0: the predictor's shaft state is V tanh(a V t)."""
    pred = Predictor(P)
    for k in range(101):
        pred.step(k * DT, 0.0, 0.0)
        if k in (5, 20, 100):
            t = k * DT
            om = pred.shafts
            assert om[0] == pytest.approx(V * math.tanh(A_S * V * t), rel=1e-5, abs=1e-9)
            assert om[2] == pytest.approx(V * math.tanh(A_L * V * t), rel=1e-4, abs=1e-9)
        pred.set_control(V * V, V * V, V * V)


def test_steady_thrust_and_speed_are_eq1():
    """After a long constant command the shaft is at V and the surge speed is
    eq 1's balance 2 alpha_x V^2 = b_x u^2 (the paper's steady state)."""
    V = 10.0
    pred = Predictor(P)
    for k in range(3000):
        pred.step(k * DT, 0.0, 0.0)
        pred.set_control(V * V, 0.0, 0.0)
    assert pred.shafts[0] == pytest.approx(V, rel=1e-9)
    u_ss = math.sqrt(2 * MD["alpha_x_N_V2"] * V * V / MD["b_x_kg_m"])
    assert pred.estimate()[2] == pytest.approx(u_ss, rel=1e-6)


def test_linearised_time_constant():
    """A small step about Omega_0 = 10 V: 63 % of the change after
    1 / (2 a Omega_0) (= 1 s at a = 0.05)."""
    a, o0 = 0.05, 10.0
    assert lag.time_constant(a, o0) == pytest.approx(1.0 / (2 * a * o0))
    assert lag.time_constant(a, 0.0) == math.inf
    w1 = (o0 + 0.01) ** 2
    sol = solve_ivp(lambda t, y: [lag.shaft_rate(a, w1, y[0])], (0, 1.0 / (2 * a * o0)), [o0],
                    rtol=1e-12, atol=1e-14)
    frac = (sol.y[0, -1] - o0) / 0.01
    assert frac == pytest.approx(1 - math.exp(-1), abs=2e-3)


def plant_rhs(t, s, volts, a):
    """Eqs 1, 2, 5 with the lag: s = X, Y, u, v, O_ls, O_rs, O_blr, O_slr (psi fixed)."""
    X, Y, u, v, o1, o2, o3, o4 = s
    psi = 0.3
    w = [x * abs(x) for x in volts]
    return [math.cos(psi) * u - math.sin(psi) * v, math.sin(psi) * u + math.cos(psi) * v,
            (MD["alpha_x_N_V2"] * (o1 * abs(o1) + o2 * abs(o2)) - MD["b_x_kg_m"] * u * abs(u)) / M_X,
            (MD["alpha_y_N_V2"] * (o3 * abs(o3) + o4 * abs(o4)) - MD["b_y_kg_m"] * v * abs(v)) / M_Y,
            a[0] * (w[0] - o1 * abs(o1)), a[1] * (w[1] - o2 * abs(o2)),
            a[2] * (w[2] - o3 * abs(o3)), a[3] * (w[3] - o4 * abs(o4))]


def test_prediction_with_lag_matches_solve_ivp():
    """Random voltages per tick (the screws may differ): the predictor's
    RK4 with the shaft states agrees with a tight solve_ivp of the same ODE."""
    rng = np.random.default_rng(5)
    pred = Predictor(P)
    s = np.zeros(8)
    a = (A_S, A_S, A_L, A_L)
    for k in range(120):
        t = k * DT
        pred.step(t, 0.3, 0.0)
        volts = rng.uniform(-24, 24, 4) if k % 10 == 0 else volts   # noqa: F821 (held)
        w = [x * abs(x) for x in volts]
        pred.set_control(0.5 * (w[0] + w[1]), w[2], w[3], screws=(w[0], w[1]))
        s = solve_ivp(plant_rhs, (t, t + DT), s, args=(volts, a), rtol=1e-11, atol=1e-13).y[:, -1]
    pred.step(120 * DT, 0.3, 0.0)
    assert np.allclose(pred.estimate(), s[:4], atol=2e-6), (pred.estimate(), s[:4])
    assert np.allclose(pred.shafts, s[4:], atol=1e-5), (pred.shafts, s[4:])


def test_command_steady_and_limits():
    # at the demanded shaft state the command is the plain V = Omega_des
    assert lag.command_voltage(0.05, 7.0, 49.0, 0.3, 24.0) == pytest.approx(7.0)
    assert lag.command_voltage(0.05, -7.0, -49.0, 0.3, 24.0) == pytest.approx(-7.0)
    # below it the command overdrives, but never beyond the limit
    v = lag.command_voltage(0.05, 0.0, 4.0, 0.3, 24.0)     # Omega_des = 2 V
    assert v == pytest.approx(math.sqrt(2.0 / (0.05 * 0.3)))
    assert lag.command_voltage(0.05, 0.0, 400.0, 0.3, 24.0) == 24.0
    assert lag.command_voltage(0.05, 20.0, -400.0, 0.3, 24.0) == -24.0
    # a fast shaft: never slower than the plain command
    assert lag.command_voltage(1.0, 0.0, 576.0, 0.3, 24.0) == 24.0


def test_command_approaches_with_tau():
    """Applied each tick to the exact shaft ODE, the command brings Omega from
    0 to Omega_des = 5 V along the first-order 5 (1 - exp(-t / tau))."""
    a, tau, od = 0.05, 0.3, 5.0
    om, t = 0.0, 0.0
    for _ in range(6):
        V = lag.command_voltage(a, om, od * od, tau, 24.0)
        om = solve_ivp(lambda _t, y: [lag.shaft_rate(a, V * abs(V), y[0])], (0, DT), [om],
                       rtol=1e-12, atol=1e-14).y[0, -1]
        t += DT
    # the per-tick (Euler) command tracks the first-order law to a few %
    assert om == pytest.approx(od * (1 - math.exp(-t / tau)), rel=0.08)
    # the plain command would still be far off: V tanh(a V t)
    assert od * math.tanh(a * od * t) < 0.2 * om


def lagged_closed_loop(params, com, t_end=60.0, fix_every=40):
    """A lagged plant (a = the execution level's values, so the model fits)
    held at com from rest at the origin; truth fixes every fix_every ticks.
    Returns the largest overshoot past com in X and the final error, m."""
    lvl = ExecutionLevel(params)
    s = np.zeros(8)
    a = (A_S, A_S, A_L, A_L)
    over, n = 0.0, int(round(t_end / DT))
    for k in range(n):
        t = k * DT
        msg = {"t": t, "mode": "hold", "X_com": com[0], "Y_com": com[1], "psi_com": 0.3,
               "depth_com": 0.0, "fix": k % fix_every == 0}
        if msg["fix"]:
            msg.update(fix_t=t, fix_X=float(s[0]), fix_Y=float(s[1]), fix_var=1e-3)
        lvl.on_nav(msg)
        out = lvl.on_sensors({"t": t, "psi": 0.3, "r": 0.0, "depth": 0.0})
        volts = (out["v_ls"], out["v_rs"], out["v_blr"], out["v_slr"])
        s = solve_ivp(plant_rhs, (t, t + DT), s, args=(volts, a), rtol=1e-9, atol=1e-11).y[:, -1]
        over = max(over, (s[0] - com[0]) * math.copysign(1.0, com[0]))
    return over, math.hypot(s[0] - com[0], s[1] - com[1])


def test_compensated_law_on_a_lagged_plant_beats_the_papers():
    """A 2 m move on a lagged plant (heading fixed, lateral moment ignored):
    with the lag in the model and the command the vehicle gets there with
    less overshoot than with the paper's thrust model, and holds within 1 cm."""
    com = (2.0 * math.cos(0.3), 2.0 * math.sin(0.3))
    over_c, err_c = lagged_closed_loop(P, com)
    over_p, err_p = lagged_closed_loop(dataclasses.replace(P, lag_compensation=False,
                                                           fix_mode="reset"), com)
    assert err_c < 0.01, err_c
    assert over_c < 0.5 * over_p, (over_c, over_p)
