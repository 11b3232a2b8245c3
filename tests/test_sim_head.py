"""Sonar head stepping (continuous clockwise wrap, sector reversal, slew) and voltage saturation."""

import math

import pytest

from sim import World, WorldEnded, load_scenario
from sim.sonar import SonarHead

Q = math.radians(0.9)
STEP = math.radians(1.8)


def bearings(head, n):
    out = []
    for _ in range(n):
        out.append(head.bearing)
        head.advance()
    return out


def test_continuous_steps_clockwise_and_wraps():
    h = SonarHead(Q, 0.0)
    h.set("continuous", 0.0, 0.0, STEP)
    b = bearings(h, 201)
    # increasing bearing by 1.8 deg per ping, 100 pings reach +180 deg, then -178.2 deg
    assert b[1] == pytest.approx(STEP)
    assert b[100] == pytest.approx(math.pi)
    assert b[101] == pytest.approx(-math.pi + STEP)
    assert b[200] == pytest.approx(0.0, abs=1e-12)
    assert all(-math.pi < x <= math.pi for x in b)


def test_sector_reverses_at_edges():
    h = SonarHead(Q, 0.0)
    h.set("sector", 0.0, math.radians(10.8), STEP)  # edges +-5.4 deg
    got = [round(math.degrees(x), 6) for x in bearings(h, 13)]
    assert got == [0.0, 1.8, 3.6, 5.4, 3.6, 1.8, 0.0, -1.8, -3.6, -5.4, -3.6, -1.8, 0.0]


def test_sector_step_not_dividing_width_stops_at_edge():
    h = SonarHead(Q, 0.0)
    h.set("sector", 0.0, math.radians(7.2), math.radians(2.7))  # edges +-3.6, step 2.7
    got = [round(math.degrees(x), 6) for x in bearings(h, 6)]
    assert got == [0.0, 2.7, 3.6, 0.9, -1.8, -3.6]


def test_sector_outside_slews_to_nearer_edge():
    h = SonarHead(Q, math.radians(90.0))
    h.set("sector", 0.0, math.radians(21.6), STEP)  # edges +-10.8 deg (12 motor steps)
    b = bearings(h, 3)
    assert b[0] == pytest.approx(math.radians(10.8))  # nearer edge, then sweeps back
    assert b[1] == pytest.approx(math.radians(9.0))
    h2 = SonarHead(Q, math.radians(-120.0))
    h2.set("sector", 0.0, math.radians(21.6), STEP)
    assert bearings(h2, 2) == pytest.approx([math.radians(-10.8), math.radians(-9.0)])
    # edges off the 0.9 deg motor grid are rounded to it: +-10 deg -> +-9.9 deg
    h3 = SonarHead(Q, math.radians(90.0))
    h3.set("sector", 0.0, math.radians(20.0), STEP)
    assert h3.bearing == pytest.approx(math.radians(9.9))


def test_sector_across_pi_and_width_zero():
    h = SonarHead(Q, math.radians(176.4))
    h.set("sector", math.pi, math.radians(7.2), STEP)  # 176.4 .. 183.6 deg
    got = [round(math.degrees(x), 6) for x in bearings(h, 6)]
    assert got == [176.4, 178.2, 180.0, -178.2, -176.4, -178.2]
    h.set("sector", 0.3, 0.0, STEP)
    b = bearings(h, 4)
    assert len(set(b)) == 1 and b[0] == pytest.approx(round(0.3 / Q) * Q)


def test_repeated_command_does_not_restart():
    w = World(load_scenario("lag_off"), 0)
    seen = []
    for _ in range(6):
        w.set_head("sector", 0.0, math.radians(7.2), STEP)
        seen.extend(p[1] for p in w.step((0, 0, 0, 0, 0)))
    assert [round(math.degrees(b), 6) for b in seen] == [0.0, 1.8, 3.6, 1.8, 0.0, -1.8]


@pytest.mark.parametrize("args", [
    ("spin", 0.0, 0.0, STEP),
    ("continuous", 0.0, 0.0, math.radians(1.0)),
    ("continuous", 0.0, 0.0, 0.0),
    ("sector", 0.0, 0.1, -STEP),
    ("sector", 0.0, -0.1, STEP),
    ("sector", float("nan"), 0.1, STEP),
])
def test_bad_head_commands_refused(args):
    w = World(load_scenario("lag_off"), 0)
    with pytest.raises(ValueError):
        w.set_head(*args)


def test_voltage_saturation_and_bad_voltages():
    sc = load_scenario("lag_off")
    vmax = sc.plant.v_max_V
    w = World(sc, 0)
    w.step((30, -50, 5, 0, 100))
    assert w.applied_voltages == (vmax, -vmax, 5.0, 0.0, vmax)
    # saturated command gives the same motion as the limit itself
    w1, w2 = World(sc, 0), World(sc, 0)
    for _ in range(30):
        w1.step((100, 100, -100, 50, 0))
        w2.step((vmax, vmax, -vmax, vmax, 0))
    assert w1.truth() == w2.truth()
    for bad in [(1, 2, 3, 4), (1, 2, 3, 4, float("nan")), (1, 2, 3, 4, "5"), 7]:
        with pytest.raises(ValueError):
            w.step(bad)


def test_world_stops_at_max_sim_time():
    w = World(load_scenario("lag_off", {"run.max_sim_time_s": 0.5}), 0)
    for _ in range(5):
        w.step((0, 0, 0, 0, 0))
    assert w.ended and w.t_s == pytest.approx(0.5)
    with pytest.raises(WorldEnded):
        w.step((0, 0, 0, 0, 0))


def test_sensors_bias_noise_and_truth_keys():
    sc = load_scenario("lag_off", {"sensors.gyro_psi_bias_rad": 0.01, "sensors.gyro_r_noise_rad_s": 0.002,
                                   "sensors.depth_bias_m": 0.05, "start.psi_rad": math.pi - 0.005})
    w = World(sc, 3)
    s = w.sensors()
    assert s == w.sensors()  # one measurement per tick
    assert s["psi"] == pytest.approx(-math.pi + 0.005)  # bias then wrapped to (-pi, pi]
    assert s["depth"] == pytest.approx(0.05)
    rs = []
    for _ in range(2000):
        w.step((0, 0, 0, 0, 0))
        rs.append(w.sensors()["r"])
    mean = sum(rs) / len(rs)
    sd = math.sqrt(sum((x - mean) ** 2 for x in rs) / len(rs))
    assert abs(mean) < 4 * 0.002 / math.sqrt(2000) and sd == pytest.approx(0.002, rel=0.06)
    assert set(w.truth()) == {"t", "X", "Y", "psi", "u", "v", "r", "depth", "u_c", "v_c"}


def test_bad_world_arguments():
    with pytest.raises(TypeError):
        World({"run": {}}, 0)
    with pytest.raises(ValueError):
        World(load_scenario("lag_off"), -1)
