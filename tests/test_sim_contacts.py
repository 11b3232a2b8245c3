"""Contacts of the simulated world (sim/world.py "Contacts"): the cylinder's
inelastic bumper, the record of every onset, and times from counts.

Closed forms: a head-on approach along X at heading 0 stops the touching point
exactly on the obstacle (the head at X = -r_cyl, the centre of mass at
X = +r_cyl when reversing), and the bumper's impulse is then the surge
momentum it removed, M_x u (no sway, no yaw).
"""

import math

import pytest

from sim import World, load_scenario
from sim.world import OBSTACLES, decimals_of

V = 24.0


def dist_head(sc, tr):
    c, s = math.cos(tr["psi"]), math.sin(tr["psi"])
    return math.hypot(tr["X"] + c * sc.sonar.x_s_m - s * sc.sonar.y_s_m,
                      tr["Y"] + s * sc.sonar.x_s_m + c * sc.sonar.y_s_m)


@pytest.mark.parametrize("scenario", ["lag_off", "paper_tank"])
def test_head_into_the_cylinder_stops_on_it_and_is_recorded(scenario):
    sc = load_scenario(scenario, {"start.X_m": -2.0, "start.Y_m": 0.0})
    w = World(sc, 0)
    r = sc.tank.cylinder_radius_m
    u_before = 0.0
    for _ in range(400):                        # full surge towards the cylinder (+X)
        u_before = w.truth()["u"]
        w.step((V, V, 0, 0, 0))
        tr = w.truth()
        assert dist_head(sc, tr) >= r - 1e-12 and math.hypot(tr["X"], tr["Y"]) >= r - 1e-12
        if w.contact_log:
            break
    c = w.contact_log[0]
    assert (c.body, c.obstacle) == ("head", "cylinder")
    tr = w.truth()
    assert tr["X"] == pytest.approx(-r - sc.sonar.x_s_m, abs=1e-12) and tr["u"] == 0.0
    # still accelerating within the last tick, below the 24 V steady speed V sqrt(2 alpha_x / b_x)
    u_max = V * math.sqrt(2 * sc.plant.alpha_x_N_V2 / sc.plant.b_x_kg_m)
    assert 0.0 < u_before <= c.speed_m_per_s <= u_max
    assert c.impulse_N_s == pytest.approx(sc.plant.M_x_kg * c.speed_m_per_s, rel=1e-12)
    for _ in range(100):                        # pressed against it: one onset
        w.step((V, V, 0, 0, 0))
    assert len(w.contact_log) == 1 and w.in_contact and w.contacts == 1
    assert w.take_contacts() == [c] and w.take_contacts() == []


def test_centre_of_mass_reversing_into_the_cylinder():
    sc = load_scenario("lag_off", {"start.X_m": 1.0, "start.Y_m": 0.0})
    w = World(sc, 0)
    for _ in range(300):
        w.step((-V, -V, 0, 0, 0))
    c = w.contact_log[0]
    assert (c.body, c.obstacle) == ("com", "cylinder")
    assert w.truth()["X"] == pytest.approx(sc.tank.cylinder_radius_m, abs=1e-12)
    assert c.X_m == pytest.approx(sc.tank.cylinder_radius_m, abs=1e-12)


@pytest.mark.parametrize("wall, start, volts, body", [
    ("west", {"start.X_m": -2.0, "start.Y_m": 0.0}, (-V, -V, 0, 0, 0), "com"),
    ("east", {"start.X_m": 1.0, "start.Y_m": 1.5}, (V, V, 0, 0, 0), "head"),
    ("south", {"start.X_m": 1.0, "start.Y_m": -2.0}, (0, 0, -V, -V, 0), "com"),
    ("north", {"start.X_m": 1.0, "start.Y_m": 2.0}, (0, 0, V, V, 0), "com"),
])
def test_each_wall_contact_names_its_wall_and_body(wall, start, volts, body):
    sc = load_scenario("lag_off", start)
    w = World(sc, 0)
    for _ in range(600):
        w.step(volts)
    assert [(c.body, c.obstacle) for c in w.contact_log] == [(body, f"{wall}_wall")]
    c = w.contact_log[0]
    assert c.speed_m_per_s > 0.0 and c.impulse_N_s > 0.0
    assert f"{wall}_wall" in OBSTACLES


def test_times_come_from_counts():
    assert (decimals_of(0.1), decimals_of(0.02), decimals_of(0.05), decimals_of(1.0)) == (1, 2, 2, 0)
    assert decimals_of(1 / 3) == 9
    sc = load_scenario("lag_off", {"start.X_m": 1.0, "start.Y_m": 1.5})
    w = World(sc, 0)
    w.set_head("continuous", 0.0, 0.0, math.radians(1.8))
    for k in range(1, 400):
        pings = w.step((V, V, 0, 0, 0))
        assert w.t_s == float(f"{k / 10:.1f}")
        assert all(p[0] == float(f"{p[0]:.1f}") for p in pings)
    assert w.contact_log and all(c.t_s == float(f"{c.t_s:.2f}") for c in w.contact_log)
