"""Wall contact of the simulated world (sim/world.py "Wall contact"): an inelastic bumper.

The allowed box is closed-form: the centre of mass (CoM) and the sonar head at
h(psi) (x_s, y_s) must stay ``tank.wall_clearance_m`` inside every wall.
"""

import math

import pytest

from sim import World, load_scenario
from sim.dynamics import plant_constants, rhs
from sim.integrator import rk4_step
from sim.thrusters import lag_coefficients

V = 24.0
EPS = 1e-12


def head(sc, tr):
    c, s = math.cos(tr["psi"]), math.sin(tr["psi"])
    return (tr["X"] + c * sc.sonar.x_s_m - s * sc.sonar.y_s_m, tr["Y"] + s * sc.sonar.x_s_m + c * sc.sonar.y_s_m)


def inside(sc, x, y):
    g = sc.tank.wall_clearance_m
    x0, x1, y0, y1 = sc.tank_bounds
    return x0 + g - EPS <= x <= x1 - g + EPS and y0 + g - EPS <= y <= y1 - g + EPS


# (wall, start overrides, voltages, axis, closed-form resting coordinate of the CoM given g, bounds, x_s, y_s)
WALLS = [
    ("west", {"start.X_m": -2.0, "start.Y_m": 0.0}, (-V, -V, 0, 0, 0), "X",
     lambda g, b, xs, ys: b[0] + g),                      # reversing: the CoM (behind the head) touches
    ("east", {"start.X_m": 1.0, "start.Y_m": 1.5}, (V, V, 0, 0, 0), "X",
     lambda g, b, xs, ys: b[1] - g - xs),                 # ahead: the head touches first
    ("south", {"start.X_m": 1.0, "start.Y_m": -2.0}, (0, 0, -V, -V, 0), "Y",
     lambda g, b, xs, ys: b[2] + g - min(0.0, ys)),
    ("north", {"start.X_m": 1.0, "start.Y_m": 2.0}, (0, 0, V, V, 0), "Y",
     lambda g, b, xs, ys: b[3] - g - max(0.0, ys)),
]


@pytest.mark.parametrize("scenario", ["lag_off", "paper_tank"])
@pytest.mark.parametrize("wall,start,volts,axis,rest", WALLS, ids=[w[0] for w in WALLS])
def test_full_voltage_into_wall_stays_inside_and_stops(scenario, wall, start, volts, axis, rest):
    sc = load_scenario(scenario, start)
    w = World(sc, 0)
    assert w.contacts == 0 and not w.in_contact
    for _ in range(600):  # 60 s at full voltage: far more than the distance to the wall
        w.step(volts)
        tr = w.truth()
        assert inside(sc, tr["X"], tr["Y"]), (wall, tr)
        assert inside(sc, *head(sc, tr)), (wall, tr)
    tr = w.truth()
    g = sc.tank.wall_clearance_m
    assert g == 0.05  # the documented default
    expected = rest(g, sc.tank_bounds, sc.sonar.x_s_m, sc.sonar.y_s_m)
    assert tr[axis] == pytest.approx(expected, abs=1e-12)
    # stopped: the velocity into the wall is zero (heading 0: u is X, v is Y), pressed against it
    assert tr["u" if axis == "X" else "v"] == 0.0
    assert w.in_contact
    assert w.contacts == 1  # one onset: it stays pressed against the wall
    assert set(tr) == {"t", "X", "Y", "psi", "u", "v", "r", "depth", "u_c", "v_c"}  # truth() keys unchanged


def test_contacts_count_onsets():
    sc = load_scenario("lag_off", {"start.X_m": 1.5, "start.Y_m": 0.0})
    w = World(sc, 0)
    for n in (1, 2, 3):
        for _ in range(100):
            w.step((V, V, 0, 0, 0))        # into the east wall
        assert w.in_contact and w.contacts == n
        for _ in range(20):
            w.step((-V, -V, 0, 0, 0))      # back off
        assert not w.in_contact and w.contacts == n


def test_yaw_swinging_head_into_wall_is_stopped():
    # heading -60 deg, CoM 0.1 m closer to the east wall than the head allows at heading 0:
    # turning clockwise towards heading 0 swings the head into the wall.
    sc0 = load_scenario("lag_off")
    g = sc0.tank.wall_clearance_m
    X0 = sc0.tank.x_max_m - g - sc0.sonar.x_s_m + 0.1
    sc = load_scenario("lag_off", {"start.X_m": X0, "start.Y_m": 0.0, "start.psi_rad": math.radians(-60.0)})
    w = World(sc, 0)
    for _ in range(200):
        w.step((0, 0, V, -V, 0))           # clockwise yaw moment (eq 3)
        tr = w.truth()
        assert inside(sc, tr["X"], tr["Y"]) and inside(sc, *head(sc, tr))
    assert w.contacts >= 1


@pytest.mark.parametrize("scenario", ["paper_tank", "lag_off"])
def test_no_wall_nearby_is_bit_for_bit_the_free_integration(scenario):
    sc = load_scenario(scenario, {"start.X_m": 0.0, "start.Y_m": -1.5})
    w = World(sc, 0)
    lag = lag_coefficients(sc.thrusters)
    k = plant_constants(sc.plant, lag)
    y = (0.0, 0.0, 0.0, 0.0, -1.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    h = sc.run.dt_s / sc.integrator.substeps
    table = [(8, 8, 5, 5, 0), (-6, -6, -4, 4, 0), (3, 5, 6, -6, 0), (0, 0, 0, 0, 0)]
    for tick in range(160):
        vs = table[(tick // 20) % len(table)]
        if lag[0] == 0.0:
            y = y[:8] + tuple(float(x) for x in vs)   # lag off: Omega = V at once
        cmd = tuple(x * abs(x) for x in vs) + (0.0, 0.0)
        for _ in range(sc.integrator.substeps):
            y = rk4_step(rhs, y, h, k, cmd)
        w.step(vs)
        assert w._y == y   # exact equality: the contact check changed nothing
    tr = w.truth()
    assert abs(tr["X"]) + abs(tr["Y"] + 1.5) > 0.2   # it did move
    assert w.contacts == 0 and not w.in_contact
