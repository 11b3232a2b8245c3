"""ST1000 sonar: ray geometry by hand, noise statistics, ping timing, failure modes, determinism."""

import dataclasses
import math

import numpy as np
import pytest

from sim import World, load_scenario
from sim.sonar import SonarNoise, beam_range, ray_offsets, ray_range

BOUNDS = (-3.04, 2.96, -3.0, 3.0)
R = 0.25
STEP = math.radians(1.8)


def test_ray_cylinder_dead_ahead():
    assert ray_range(-2.0, 0.0, 0.0, BOUNDS, R) == pytest.approx(1.75, abs=1e-12)


def test_ray_off_centre_hits_cylinder_not_the_wall_behind_its_shadow():
    th = math.radians(5.0)
    d = 2.0 * math.sin(th)  # miss distance of the line from the centre, < R
    expected = 2.0 * math.cos(th) - math.sqrt(R * R - d * d)
    assert ray_range(-2.0, 0.0, th, BOUNDS, R) == pytest.approx(expected, abs=1e-12)
    # without the cylinder the same ray would reach the east wall at (2.96 + 2) / cos(5 deg)
    assert ray_range(-2.0, 0.0, th, BOUNDS, 1e-9) == pytest.approx(4.96 / math.cos(th), abs=1e-9)


def test_ray_wall_only():
    th = math.radians(30.0)  # misses the cylinder: miss distance 1 m
    assert ray_range(-2.0, 0.0, th, BOUNDS, R) == pytest.approx(min(4.96 / math.cos(th), 3.0 / math.sin(th)))
    assert ray_range(-2.0, 0.0, math.pi / 2, BOUNDS, R) == pytest.approx(3.0)
    assert ray_range(-2.0, 0.0, math.pi, BOUNDS, R) == pytest.approx(1.04)
    assert ray_range(0.0, 1.0, -math.pi / 2, BOUNDS, R) == pytest.approx(0.75)  # cylinder from the north side


def test_beam_grazing_the_cylinder_edge_nearest_ray_wins():
    half = math.asin(R / 2.0)  # angular radius of the cylinder seen from 2 m
    centre = half + math.radians(0.5)  # the central ray just misses
    offs = ray_offsets(math.radians(1.8), 5)
    assert offs == pytest.approx(tuple(math.radians(x) for x in (-0.9, -0.45, 0.0, 0.45, 0.9)))
    hits = [th for th in (centre + o for o in offs) if 2.0 * math.sin(th) < R]
    assert len(hits) == 1  # only the -0.9 deg ray hits
    th = hits[0]
    d = 2.0 * math.sin(th)
    expected = 2.0 * math.cos(th) - math.sqrt(R * R - d * d)
    assert beam_range(-2.0, 0.0, centre, offs, BOUNDS, R, 10.0) == pytest.approx(expected, abs=1e-12)
    # a single-ray beam sees the wall
    assert beam_range(-2.0, 0.0, centre, (0.0,), BOUNDS, R, 10.0) > 4.9


def test_beam_beyond_max_range_is_no_return():
    assert beam_range(-2.0, 0.0, math.radians(30.0), (0.0,), BOUNDS, R, 5.0) == 0.0


def _perfect(overrides=None):
    return load_scenario("lag_off", overrides)


def test_world_ping_dead_ahead_uses_the_head_offset():
    sc = _perfect({"start.X_m": -2.5, "start.Y_m": 0.0})
    w = World(sc, 0)
    w.set_head("sector", 0.0, 0.0, STEP)
    pings = w.step((0, 0, 0, 0, 0))
    assert len(pings) == 1
    t, bearing, rng, psi = pings[0]
    # head at X + x_s: range = |X + x_s| - r_cyl
    assert (t, bearing, psi) == (0.0, 0.0, 0.0)
    assert rng == pytest.approx(2.5 - sc.sonar.x_s_m - R, abs=1e-12)


def test_world_ping_with_heading_and_bearing():
    psi = math.radians(90.0)
    sc = _perfect({"start.X_m": 0.0, "start.Y_m": -2.0, "start.psi_rad": psi})
    w = World(sc, 0)
    w.set_head("continuous", 0.0, 0.0, STEP)
    t, b, rng, pm = w.step((0, 0, 0, 0, 0))[0]
    assert rng == pytest.approx(2.0 - sc.sonar.x_s_m - R, abs=1e-12)  # heading +Y, cylinder ahead
    assert pm == pytest.approx(psi)
    # 50 pings later the head looks 90 deg to starboard = nav heading 180 deg: west wall from X = 0
    for _ in range(49):
        w.step((0, 0, 0, 0, 0))
    t, b, rng, pm = w.step((0, 0, 0, 0, 0))[0]
    assert b == pytest.approx(math.radians(90.0))
    assert rng == pytest.approx(3.04, abs=1e-9)


def test_noise_statistics_fixed_seed():
    sc = load_scenario("noisy_sonar")
    p = dataclasses.replace(sc.sonar, false_range_prob=0.0)
    noise = SonarNoise(p, np.random.default_rng(7))
    n = 20000
    out = np.array([noise.apply(3.0) for _ in range(n)])
    valid = out[out > 0]
    drop_rate = 1.0 - valid.size / n
    sd_rate = math.sqrt(p.dropout_prob * (1 - p.dropout_prob) / n)
    assert abs(drop_rate - p.dropout_prob) < 4 * sd_rate
    err = valid - 3.0
    assert abs(err.mean()) < 4 * p.range_noise_m / math.sqrt(valid.size)
    assert err.std() == pytest.approx(p.range_noise_m, rel=0.03)


def test_false_range_statistics():
    sc = load_scenario("noisy_sonar")
    p = dataclasses.replace(sc.sonar, dropout_prob=0.0, false_range_prob=0.2, range_noise_m=0.0)
    noise = SonarNoise(p, np.random.default_rng(3))
    out = np.array([noise.apply(3.0) for _ in range(10000)])
    false = out[out != 3.0]
    assert abs(false.size / 10000 - 0.2) < 4 * math.sqrt(0.2 * 0.8 / 10000)
    # uniform on (0, max_range): mean max/2, all inside
    assert false.mean() == pytest.approx(p.max_range_m / 2, rel=0.05)
    assert false.min() >= 0.0 and false.max() < p.max_range_m


def _run_pings(sc, seed, ticks=60):
    w = World(sc, seed)
    w.set_head("continuous", 0.0, 0.0, STEP)
    out = []
    for k in range(ticks):
        out.extend(w.step((10, 12, 5, -5, 2)))
    return out, w.truth()


def test_same_seed_identical_different_seed_differs():
    sc = load_scenario("noisy_sonar", {"sensors.gyro_psi_noise_rad": 0.01})
    a, ta = _run_pings(sc, 11)
    b, tb = _run_pings(sc, 11)
    c, _ = _run_pings(sc, 12)
    assert a == b and ta == tb
    assert [p[2] for p in a] != [p[2] for p in c]
    assert [p[3] for p in a] != [p[3] for p in c]


def test_sensors_calls_do_not_perturb_sonar_stream():
    sc = load_scenario("noisy_sonar", {"sensors.gyro_psi_noise_rad": 0.01})
    w1, w2 = World(sc, 5), World(sc, 5)
    for w in (w1, w2):
        w.set_head("continuous", 0.0, 0.0, STEP)
    r1, r2 = [], []
    for _ in range(30):
        w1.sensors()
        w1.sensors()
        r1.extend(w1.step((0, 0, 0, 0, 0)))
        r2.extend(w2.step((0, 0, 0, 0, 0)))
    assert r1 == r2


@pytest.mark.parametrize("rate,per_tick", [(5.0, 0.5), (10.0, 1), (20.0, 2)])
def test_ping_rate_and_times(rate, per_tick):
    sc = load_scenario("lag_off", {"sonar.ping_rate_hz": rate})
    w = World(sc, 0)
    w.set_head("continuous", 0.0, 0.0, STEP)
    times = []
    for _ in range(20):
        t0 = w.t_s
        pings = w.step((0, 0, 0, 0, 0))
        assert all(t0 <= p[0] < t0 + w.dt_s for p in pings)
        times.extend(p[0] for p in pings)
    assert len(times) == int(20 * per_tick)
    assert np.allclose(np.diff(times), 1.0 / rate)


def test_sparse_sonar_scenario_pings_every_other_tick():
    w = World(load_scenario("sparse_sonar"), 0)
    w.set_head("continuous", 0.0, 0.0, STEP)
    counts = [len(w.step((0, 0, 0, 0, 0))) for _ in range(10)]
    assert counts == [1, 0] * 5


def test_ping_between_substeps_is_interpolated():
    # 20 Hz at 5 sub-steps of 0.02 s: the 0.05 s pings fall inside a sub-step
    sc = load_scenario("lag_off", {"sonar.ping_rate_hz": 20.0, "start.u_m_s": 0.4, "start.X_m": -2.5,
                                   "start.Y_m": 0.0})
    w = World(sc, 0)
    w.set_head("sector", 0.0, 0.0, STEP)
    p = sc.plant
    pings = w.step((0, 0, 0, 0, 0))
    t = pings[1][0]
    X = -2.5 + p.M_x_kg / p.b_x_kg_m * math.log(1 + p.b_x_kg_m * 0.4 * t / p.M_x_kg)
    # linear interpolation over a sub-step h: error at most h^2/8 max|du/dt|, du/dt = b_x u^2 / M_x
    h = w.dt_s / sc.integrator.substeps
    bound = h * h / 8 * p.b_x_kg_m * 0.4 ** 2 / p.M_x_kg
    assert abs(pings[1][2] - (-X - sc.sonar.x_s_m - R)) <= bound * 1.01


def test_head_off_makes_no_pings():
    w = World(load_scenario("lag_off"), 0)
    assert w.step((0, 0, 0, 0, 0)) == []
    w.set_head("continuous", 0.0, 0.0, STEP)
    assert len(w.step((0, 0, 0, 0, 0))) == 1
    w.set_head("off", 0.0, 0.0, 0.0)
    assert w.step((0, 0, 0, 0, 0)) == []


@pytest.mark.parametrize("mode", ["silent", "no_return", "garbage"])
def test_sonar_failure_modes(mode):
    sc = load_scenario("sonar_fail", {"sonar.fail_mode": mode, "sonar.fail_at_s": 1.0, "sonar.dropout_prob": 0.0,
                                      "sonar.false_range_prob": 0.0, "sonar.range_noise_m": 0.0})
    w = World(sc, 0)
    w.set_head("sector", 0.0, 0.0, STEP)  # fixed bearing: a healthy head returns one constant range
    before, after = [], []
    for _ in range(30):
        (before if w.t_s < 1.0 else after).extend(w.step((0, 0, 0, 0, 0)))
    assert len(before) == 10 and len({p[2] for p in before}) == 1 and before[0][2] > 0
    if mode == "silent":
        assert after == []
    elif mode == "no_return":
        assert len(after) == 20 and all(p[2] == 0.0 for p in after)
    else:
        rs = [p[2] for p in after]
        assert len(rs) == 20 and len(set(rs)) == 20 and all(0 <= r < sc.sonar.max_range_m for r in rs)


def test_sonar_fail_scenario_goes_silent():
    sc = load_scenario("sonar_fail")
    assert sc.sonar.fail_mode == "silent" and sc.sonar.fail_at_s > 0
