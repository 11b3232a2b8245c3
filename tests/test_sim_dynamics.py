"""Plant dynamics of the simulated world against closed forms and scipy (eqs 1-3, 5, 7, heave, lag)."""

import math

import pytest
from scipy.integrate import solve_ivp

from sim import World, load_scenario
from sim.dynamics import plant_constants, rhs
from sim.thrusters import lag_coefficients

V = 24.0

#: Walls far away: the closed forms below are for open water (no wall contact, sim/world.py).
OPEN = {"tank.x_min_m": -1000.0, "tank.x_max_m": 1000.0, "tank.y_min_m": -1000.0, "tank.y_max_m": 1000.0}


def run(world, volts, ticks):
    for _ in range(ticks):
        world.step(volts)
    return world.truth()


@pytest.mark.parametrize("scenario", ["lag_off", "paper_tank"])
def test_steady_surge_rate_closed_form(scenario):
    sc = load_scenario(scenario, OPEN)
    p = sc.plant
    w = World(sc, 0)
    tr = run(w, (V, V, 0, 0, 0), 600)
    # eq 1 steady: b_x u^2 = 2 alpha_x V^2
    expected = math.sqrt(2 * p.alpha_x_N_V2 * V * V / p.b_x_kg_m)
    assert tr["u"] == pytest.approx(expected, rel=1e-6)
    assert expected == pytest.approx(1.01, abs=5e-3)  # docs/MODEL.md section 8: u = 1.01 m/s
    assert tr["v"] == 0.0 and tr["r"] == 0.0


@pytest.mark.parametrize("scenario", ["lag_off", "paper_tank"])
def test_steady_sway_rate_two_thrusters(scenario):
    sc = load_scenario(scenario, OPEN)
    p = sc.plant
    w = World(sc, 0)
    tr = run(w, (0, 0, V, V, 0), 600)
    # eq 2 steady: two lateral thrusters, alpha_y each
    expected = math.sqrt(2 * p.alpha_y_N_V2 * V * V / p.b_y_kg_m)
    assert tr["v"] == pytest.approx(expected, rel=1e-6)
    assert abs(tr["r"]) < 1e-12  # equal thrust fore and aft: no moment (eq 3)


@pytest.mark.parametrize("scenario", ["lag_off", "paper_tank"])
def test_steady_yaw_rate_opposite_voltages(scenario):
    sc = load_scenario(scenario)
    p = sc.plant
    w = World(sc, 0)
    tr = run(w, (0, 0, V, -V, 0), 400)
    # eq 3 steady: alpha_psi (V|V| - (-V)|-V|) = b_psi r^2
    expected = math.sqrt(2 * p.alpha_psi_Nm_V2 * V * V / p.b_psi_kgm2)
    assert tr["r"] == pytest.approx(expected, rel=1e-6)
    assert abs(tr["v"]) < 1e-12  # opposite lateral thrusts: no sway force (eq 2)


@pytest.mark.parametrize("axis,key,mass,drag", [
    ("u", "start.u_m_s", "M_x_kg", "b_x_kg_m"),
    ("v", "start.v_m_s", "M_y_kg", "b_y_kg_m"),
    ("r", "start.r_rad_s", "I_z_kgm2", "b_psi_kgm2"),
])
def test_decay_from_initial_speed_matches_analytic(axis, key, mass, drag):
    u0 = 0.4
    sc = load_scenario("lag_off", {key: u0, **OPEN})
    M = getattr(sc.plant, mass)
    b = getattr(sc.plant, drag)
    w = World(sc, 0)
    for k in range(1, 301):
        w.step((0, 0, 0, 0, 0))
        if k % 50 == 0:
            t = w.t_s
            # M du/dt = -b u|u|  ->  u(t) = u0 / (1 + b u0 t / M)
            assert w.truth()[axis] == pytest.approx(u0 / (1 + b * u0 * t / M), rel=1e-8)


def test_heave_from_rest_matches_tanh_and_surface_stops_vehicle():
    sc = load_scenario("lag_off")
    p = sc.plant
    w = World(sc, 0)
    w_inf = math.sqrt(2 * p.alpha_z_N_V2 * V * V / p.b_z_kg_m)
    depth_prev = 0.0
    for _ in range(50):
        w.step((0, 0, 0, 0, V))
    t = w.t_s
    # M_z dw/dt = F - b_z w^2 from rest: w = w_inf tanh(b_z w_inf t / M_z); depth = (M_z/b_z) ln cosh(.)
    expected_depth = p.M_z_kg / p.b_z_kg_m * math.log(math.cosh(p.b_z_kg_m * w_inf * t / p.M_z_kg))
    assert w.truth()["depth"] == pytest.approx(expected_depth, rel=1e-6)
    assert w.sensors()["depth"] == w.truth()["depth"]
    # full reverse: the vehicle rises and stops at the surface (depth 0), never above
    for _ in range(400):
        w.step((0, 0, 0, 0, -V))
        depth_prev = w.truth()["depth"]
        assert depth_prev >= 0.0
    assert depth_prev == 0.0


def test_kinematics_eq5_heading_rotates_surge_into_nav_frame():
    psi0 = math.radians(30.0)
    sc = load_scenario("lag_off", {"start.psi_rad": psi0, "start.u_m_s": 0.3, "start.X_m": -2.0,
                                   "start.Y_m": -2.0})
    p = sc.plant
    w = World(sc, 0)
    for _ in range(20):
        w.step((0, 0, 0, 0, 0))
    t = w.t_s
    dist = p.M_x_kg / p.b_x_kg_m * math.log(1 + p.b_x_kg_m * 0.3 * t / p.M_x_kg)
    tr = w.truth()
    assert tr["X"] == pytest.approx(-2.0 + dist * math.cos(psi0), rel=1e-8)
    assert tr["Y"] == pytest.approx(-2.0 + dist * math.sin(psi0), rel=1e-8)  # clockwise psi: +Y at 90 deg


def _manoeuvre(k):
    """Piecewise-constant voltages for tick k: a mix that exercises every axis and sign change."""
    ph = k // 15
    table = [(20, 20, 5, 5, 10), (-10, -5, 12, -12, -3), (3, 18, -20, 4, 0), (0, 0, 0, 0, 6),
             (24, -24, 8, 8, -8), (-20, -20, -2, 15, 2)]
    return table[ph % len(table)]


@pytest.mark.parametrize("overrides,tol", [({"integrator.substeps": 20}, 1e-8), ({}, 1e-6)])
def test_rk4_matches_solve_ivp_over_manoeuvre_with_lag(overrides, tol):
    ov = {"start.X_m": -1.0, "start.Y_m": 0.5, "thrusters.screw_lag_a": 0.03, **overrides}
    sc = load_scenario("paper_tank", ov)
    w = World(sc, 0)
    k_const = plant_constants(sc.plant, lag_coefficients(sc.thrusters))
    y = [sc.start.u_m_s, sc.start.v_m_s, 0.0, sc.start.X_m, sc.start.Y_m, 0.0, 0.0, 0.0] + [0.0] * 5
    for k in range(90):
        vs = _manoeuvre(k)
        cmd = tuple(x * abs(x) for x in vs) + (0.0, 0.0)
        sol = solve_ivp(lambda t, s: rhs(tuple(s), k_const, cmd), (0.0, sc.run.dt_s), y, method="DOP853",
                        rtol=1e-11, atol=1e-13)
        y = list(sol.y[:, -1])
        if y[7] < 0.0:  # same surface rule as the world
            y[7], y[6] = 0.0, max(y[6], 0.0)
        w.step(vs)
    tr = w.truth()
    for name, idx in (("u", 0), ("v", 1), ("r", 2), ("X", 3), ("Y", 4), ("depth", 7)):
        assert tr[name] == pytest.approx(y[idx], rel=tol, abs=tol), name
    assert math.remainder(tr["psi"] - y[5], 2 * math.pi) == pytest.approx(0.0, abs=tol)
    for a, b in zip(w.shaft_states, y[8:]):
        assert a == pytest.approx(b, rel=tol, abs=tol)


def test_lag_step_response_matches_tanh_closed_form():
    a = 0.03
    sc = load_scenario("paper_tank", {"thrusters.screw_lag_a": a})
    w = World(sc, 0)
    v1 = 20.0
    for _ in range(40):
        w.step((v1, v1, 0, 0, 0))
        t = w.t_s
        # dOmega/dt = a (V^2 - Omega^2), Omega(0) = 0 -> Omega = V tanh(a V t)
        assert w.shaft_states[0] == pytest.approx(v1 * math.tanh(a * v1 * t), rel=1e-7)
    om0 = w.shaft_states[0]
    t0 = w.t_s
    v2 = 10.0
    for _ in range(40):
        w.step((v2, v2, 0, 0, 0))
        t = w.t_s - t0
        # from above (Omega0 > V): Omega = V coth(a V t + acoth(Omega0 / V))
        x = a * v2 * t + math.atanh(v2 / om0)
        assert w.shaft_states[1] == pytest.approx(v2 / math.tanh(x), rel=1e-7)
    # shaft lag makes the screw thrust lag the command: after 1 s at 20 V the thrust is below alpha V^2
    assert math.tanh(a * v1 * 1.0) ** 2 < 0.4


def test_lag_off_thrust_is_instant_and_shrouded_is_fast():
    w = World(load_scenario("lag_off"), 0)
    w.step((12, -7, 3, 4, 5))
    assert w.shaft_states == (12.0, -7.0, 3.0, 4.0, 5.0)
    ws = World(load_scenario("shrouded"), 0)
    wp = World(load_scenario("paper_tank"), 0)
    for _ in range(5):
        ws.step((20, 20, 0, 0, 0))
        wp.step((20, 20, 0, 0, 0))
    a_s = load_scenario("shrouded").thrusters.lateral_lag_a
    assert ws.shaft_states[0] == pytest.approx(20 * math.tanh(a_s * 20 * 0.5), rel=1e-4)
    # the open screws: Omega = V tanh(a V t) with their own, ten times smaller a; after 0.5 s at 20 V
    # they have two thirds of the shaft speed (0.66 at the default a = 0.08, 0.46 on strong_lag)
    for name in ("paper_tank", "strong_lag"):
        a_p = load_scenario(name).thrusters.screw_lag_a
        w_open = World(load_scenario(name), 0)
        for _ in range(5):
            w_open.step((20, 20, 0, 0, 0))
        assert w_open.shaft_states[0] == pytest.approx(20 * math.tanh(a_p * 20 * 0.5), rel=1e-4), name
        assert a_p <= 0.1 * a_s and w_open.shaft_states[0] < 0.7 * ws.shaft_states[0], name
    assert wp.shaft_states[0] < 0.7 * ws.shaft_states[0]


def test_constant_current_drifts_vehicle_in_nav_frame():
    sc = load_scenario("current")
    w = World(sc, 0)
    speed = sc.current.speed_m_s
    for _ in range(100):
        w.step((0, 0, 0, 0, 0))
    tr = w.truth()
    assert tr["X"] == pytest.approx(sc.start.X_m, abs=1e-12)
    assert tr["Y"] == pytest.approx(sc.start.Y_m + speed * 10.0, rel=1e-9)
    # body-fixed components at psi = 0 (eq 5): u_c = Y_c sin(psi) + X_c cos(psi) = 0, v_c = 0.02
    assert tr["u_c"] == pytest.approx(0.0, abs=1e-15)
    assert tr["v_c"] == pytest.approx(speed)


def test_fused_rk4_step_is_bit_identical_to_generic_rk4():
    """The world's fused step in Python (sim.dynamics.rk4_plant_step_python)
    against the generic RK4 of sim.integrator on rhs: the same bits, over
    random states, commands and step lengths (so a run's log does not depend
    on which one is used)."""
    import random

    from sim.dynamics import rk4_plant_step_python as rk4_plant_step
    from sim.integrator import rk4_step

    w = World(load_scenario("paper_tank"), 0)
    k = w._k
    rng = random.Random(7)
    for _ in range(3000):
        y = tuple(rng.uniform(-3.0, 3.0) for _ in range(13))
        cmd = tuple(rng.uniform(-576.0, 576.0) for _ in range(5)) + (rng.uniform(-0.1, 0.1),
                                                                     rng.uniform(-0.1, 0.1))
        h = rng.choice([0.02, 0.1, rng.uniform(1e-4, 0.2)])
        assert rk4_plant_step(y, h, k, cmd) == rk4_step(rhs, y, h, k, cmd)


def test_compiled_rk4_step_is_bit_identical_to_python_step():
    """sim/_plant.c (built by ``make setup``, which ``make test`` runs) against
    the Python step it replaces: the same bits over random states, commands,
    constants and step lengths, including the signs, zeros and large values
    that the |x| terms and the lag meet; the world uses the compiled one."""
    import random
    import struct

    from sim import _plant, dynamics

    assert dynamics.rk4_plant_step is _plant.rk4_plant_step and dynamics.COMPILED
    w = World(load_scenario("paper_tank"), 0)
    rng = random.Random(13)
    bits = lambda t: struct.pack("<13d", *t)
    for i in range(20000):
        k = w._k if i % 2 else tuple(rng.uniform(1e-3, 50.0) for _ in range(18))
        y = tuple(rng.choice([0.0, -0.0, rng.uniform(-3.0, 3.0), rng.uniform(-1e3, 1e3)])
                  for _ in range(13))
        cmd = tuple(rng.uniform(-576.0, 576.0) for _ in range(5)) + (rng.uniform(-0.1, 0.1),
                                                                     rng.uniform(-0.1, 0.1))
        h = rng.choice([0.02, 0.1, rng.uniform(1e-4, 0.2)])
        assert bits(_plant.rk4_plant_step(y, h, k, cmd)) == bits(dynamics.rk4_plant_step_python(y, h, k, cmd))


def test_compiled_rk4_step_refuses_malformed_arguments():
    from sim import _plant

    k = World(load_scenario("paper_tank"), 0)._k
    y, cmd = (0.0,) * 13, (0.0,) * 7
    with pytest.raises(TypeError, match="y must be a tuple of 13"):
        _plant.rk4_plant_step(y[:12], 0.02, k, cmd)
    with pytest.raises(TypeError, match=r"cmd\[2\] is not a number"):
        _plant.rk4_plant_step(y, 0.02, k, (0.0, 0.0, "x", 0.0, 0.0, 0.0, 0.0))
    with pytest.raises(TypeError, match="takes 4 arguments"):
        _plant.rk4_plant_step(y, 0.02, k)


@pytest.mark.parametrize("bad, what", [(True, "True"), (math.nan, "nan"), (math.inf, "inf"), ("1.0", "'1.0'"),
                                       (None, "None")])
def test_step_refuses_a_voltage_that_is_not_a_finite_number(bad, what):
    w = World(load_scenario("paper_tank"), 0)
    for i, name in enumerate(("v_ls", "v_rs", "v_blr", "v_slr", "v_vert")):
        volts = [0.0] * 5
        volts[i] = bad
        with pytest.raises(ValueError, match=rf"^{name} must be a finite number, got {what}$"):
            w.step(volts)
    assert w.tick == 0                  # nothing moved


@pytest.mark.parametrize("scenario", ["lag_off", "paper_tank"])
def test_step_takes_ints_as_the_same_floats(scenario):
    """An int voltage is the float of the same value (the float fast path and
    the conversion give the same states, bit for bit), clipped alike."""
    a, b = World(load_scenario(scenario), 3), World(load_scenario(scenario), 3)
    for k in range(40):
        vi = (k % 7 - 3, 30, -30, 2, k % 5 - 2)          # 30: beyond v_max, clipped
        pa = a.step(vi)
        pb = b.step(tuple(float(x) for x in vi))
        assert pa == pb and a.applied_voltages == b.applied_voltages
        assert a.truth() == b.truth() and a.shaft_states == b.shaft_states
    assert max(abs(x) for x in a.applied_voltages) < 30.0
