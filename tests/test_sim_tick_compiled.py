"""The compiled tick (sim/_world.c: `World.step` without a hull outline, and
`sim.sonar.beam_range`) against their Python references, bit for bit.

Two worlds of the same scenario and seed, one ticking in C and one with
`World._step_python` (the reference, what ``PHOENIX_SIM_COMPILED=0`` runs),
get the same voltages and head commands; after every tick their states,
pings, contacts and flags must be the same floats (compared as bytes).  The
cases reach what the C code must reproduce: the walls and the cylinder (both
bumpers, com and head, onsets), the surface and the bottom, lag off, pings
inside sub-steps (20 Hz), a failing head, gyro noise, a current.
"""

from __future__ import annotations

import math
import random
import struct

import pytest

from sim import _world, sonar, world as world_mod
from sim.scenario import load_scenario
from sim.world import World


def _bits(x):
    """The bytes of the floats in x (nested tuples and lists), so -0.0 != 0.0 and nan == nan."""
    if isinstance(x, float):
        return struct.pack("<d", x)
    if isinstance(x, (tuple, list)):
        return tuple(_bits(v) for v in x)
    return x


def _python_world(sc, seed):
    w = World(sc, seed)
    w._tick_cfg = None          # the Python reference tick
    return w


def _pair(scenario, seed, overrides=None):
    sc = load_scenario(scenario, overrides or {})
    a, b = World(sc, seed), _python_world(sc, seed)
    assert a._tick_cfg is not None, "the compiled tick is not in use (make lib)"
    return a, b


def _same(a: World, b: World, pa, pb):
    assert _bits(pa) == _bits(pb)
    assert _bits(a._y) == _bits(b._y)
    assert _bits(a.applied_voltages) == _bits(b.applied_voltages)
    assert a.contacts == b.contacts and a.in_contact == b.in_contact and a._touching == b._touching
    assert [_bits(tuple(c)) for c in a.contact_log] == [_bits(tuple(c)) for c in b.contact_log]
    assert a.take_contacts() == b.take_contacts()
    assert _bits(tuple(a.truth().values())) == _bits(tuple(b.truth().values()))
    assert a.t_s == b.t_s and a.tick == b.tick


def _drive(a, b, rng, ticks, vmax=28.0, heads=True):
    for k in range(ticks):
        if heads and k % 37 == 0:
            mode = rng.choice(["continuous", "sector", "sector", "off"])
            args = (mode, rng.uniform(-3.0, 3.0), rng.uniform(0.0, 3.0), math.radians(0.9 * rng.randint(1, 4)))
            a.set_head(*args)
            b.set_head(*args)
        if k % 10 == 0:
            vs = [rng.choice([0.0, -0.0, rng.uniform(-vmax, vmax), rng.uniform(-40.0, 40.0)]) for _ in range(5)]
        a.sensors()
        b.sensors()
        pa, pb = a.step(tuple(vs)), b.step(list(vs))
        _same(a, b, pa, pb)


@pytest.mark.parametrize("scenario, seed, overrides", [
    ("paper_tank", 1, {}),
    ("paper_tank", 7, {"start.X_m": 1.2, "start.Y_m": 0.0}),                   # next to the cylinder
    ("paper_tank", 13, {"start.X_m": 2.3, "start.Y_m": 2.1, "start.psi_rad": 0.7}),  # a corner
    ("lag_off", 77, {"start.X_m": -2.5, "start.Y_m": -2.0}),
    ("paper_tank", 101, {"sonar.ping_rate_hz": 20.0, "sensors.gyro_psi_noise_rad": 0.01,
                         "sensors.gyro_r_noise_rad_s": 0.002, "sensors.depth_noise_m": 0.01}),
    ("paper_tank", 5, {"sonar.ping_rate_hz": 5.0, "sonar.fail_mode": "garbage", "sonar.fail_at_s": 20.0}),
])
def test_compiled_tick_is_the_python_tick_bit_for_bit(scenario, seed, overrides):
    a, b = _pair(scenario, seed, overrides)
    rng = random.Random(seed)
    _drive(a, b, rng, 600)
    assert a.tick == 600


def test_compiled_tick_meets_walls_cylinder_surface_and_bottom():
    """Full power into everything: onsets of com and head with every wall and
    the cylinder, the surface and the bottom, identical in both."""
    a, b = _pair("paper_tank", 3, {"start.X_m": 1.0, "start.Y_m": -0.6})
    rng = random.Random(3)
    for k in range(1500):
        if k % 25 == 0:
            vs = tuple(rng.choice([-28.0, 28.0, 0.0]) for _ in range(5))
        pa, pb = a.step(vs), b.step(vs)
        _same(a, b, pa, pb)
    bodies = {(c.body, c.obstacle) for c in a.contact_log}
    assert a.contacts >= 10, a.contacts
    assert {"com", "head"} <= {body for body, _ in bodies}
    assert "cylinder" in {obstacle for _, obstacle in bodies}
    assert len({obstacle for _, obstacle in bodies}) >= 3, bodies


@pytest.mark.parametrize("bad, what", [(True, "True"), (math.nan, "nan"), (math.inf, "inf"), ("1.0", "'1.0'"),
                                       (None, "None")])
def test_compiled_tick_leaves_the_refusals_to_the_python_check(bad, what):
    a, _ = _pair("paper_tank", 0)
    for i, name in enumerate(("v_ls", "v_rs", "v_blr", "v_slr", "v_vert")):
        volts = [0.0] * 5
        volts[i] = bad
        with pytest.raises(ValueError, match=rf"^{name} must be a finite number, got {what}$"):
            a.step(tuple(volts))
    with pytest.raises(ValueError, match="must have 5 entries"):
        a.step((0.0,) * 4)
    with pytest.raises(ValueError, match="must be a sequence of 5 numbers"):
        a.step(1.0)
    assert a.tick == 0


def test_compiled_tick_takes_ints_generators_and_subclasses_as_the_python_tick():
    a, b = _pair("paper_tank", 2)
    for k in range(50):
        vs = (k % 7 - 3, 30, -30.0, 2, k % 5 - 2)
        pa = a.step(v for v in vs)                     # declined by the C code: converted in Python
        pb = b.step(list(vs))
        _same(a, b, pa, pb)


def test_a_hull_outline_runs_the_python_tick():
    sc = load_scenario("paper_tank", {"hull.outline_m": [[0.6, 0.2], [-0.25, 0.2], [-0.25, -0.2], [0.6, -0.2]]})
    assert World(sc, 0)._tick_cfg is None


def test_compiled_tick_refuses_a_malformed_call():
    w = World(load_scenario("paper_tank"), 0)
    with pytest.raises(TypeError, match="takes 9 arguments"):
        _world.tick(w._tick_cfg, w._y)
    with pytest.raises(TypeError, match="cfg must be bytes"):
        _world.tick(b"", w._y, (0.0,) * 5, 0.0, 0.0, 0, 0, 0, False)
    with pytest.raises(TypeError, match="y must be a tuple of 13"):
        _world.tick(w._tick_cfg, w._y[:12], (0.0,) * 5, 0.0, 0.0, 0, 0, 0, False)


def test_compiled_beam_range_is_the_python_cast_bit_for_bit():
    assert sonar.beam_range is _world.beam_range and world_mod.COMPILED
    rng = random.Random(11)
    offsets = sonar.ray_offsets(math.radians(3.0), 5)
    for _ in range(20000):
        bounds = (rng.uniform(-5, -1), rng.uniform(1, 5), rng.uniform(-5, -1), rng.uniform(1, 5))
        px, py = rng.uniform(bounds[0], bounds[1]), rng.uniform(bounds[2], bounds[3])
        theta = rng.choice([0.0, -0.0, math.pi / 2, -math.pi, rng.uniform(-7.0, 7.0)])
        r_cyl = rng.choice([0.0, 1e-9, rng.uniform(0.1, 1.0)])
        offs = rng.choice([offsets, (0.0,), (), tuple(rng.uniform(-0.1, 0.1) for _ in range(9))])
        max_r = rng.choice([0.5, 10.0, math.inf])
        args = (px, py, theta, offs, bounds, r_cyl, max_r)
        assert _bits(_world.beam_range(*args)) == _bits(sonar.beam_range_python(*args))
    # lists and ints as the Python cast takes them
    assert _world.beam_range(-2, 0, 0.0, [0.0], [-3, 3, -3, 3], 0.25, 10) == \
        sonar.beam_range_python(-2, 0, 0.0, [0.0], [-3, 3, -3, 3], 0.25, 10)


def test_an_infinite_heading_at_a_bumper_raises_as_the_python_tick():
    """A state spinning so fast that the heading overflows while the vehicle
    is at the cylinder: the Python tick's bumper (math.cos) raises, so the
    compiled tick declines and the Python tick raises the same error."""
    sc = load_scenario("paper_tank")
    errors = []
    for w in (World(sc, 0), _python_world(sc, 0)):
        y = list(w._y)
        y[2], y[3], y[4] = 1e6, 0.456, 0.0          # r rad/s, X m, Y m
        w._y = tuple(y)
        with pytest.raises(ValueError) as info:
            for _ in range(5):
                w.step((0.0,) * 5)
        errors.append(str(info.value))
    assert errors[0] == errors[1] == "math domain error"


def test_compiled_beam_range_raises_where_the_python_cast_raises():
    bounds = (-3.0, 3.0, -3.0, 3.0)
    for theta, offs in ((math.inf, (0.0, 0.01)), (1.0, (0.0, math.inf)), (-math.inf, (0.0,))):
        for f in (_world.beam_range, sonar.beam_range_python):
            with pytest.raises(ValueError, match="math domain error"):
                f(0.5, 0.3, theta, offs, bounds, 0.3, 5.0)
    with pytest.raises(TypeError):
        _world.beam_range(None, 0.3, 0.0, (0.0,), bounds, 0.3, 5.0)


def test_a_bad_conversion_is_not_lost_by_the_compiled_tick():
    """A number argument that does not convert raises at once: the calls
    after it (here a flag with a Python-level truth value) do not run."""
    w = World(load_scenario("paper_tank"), 0)
    called = []

    class Flag:
        def __bool__(self):
            called.append(1)
            return False

    with pytest.raises(TypeError):
        _world.tick(w._tick_cfg, w._y, (0.0,) * 5, "x", 0.0, 0, 0, 0, Flag())
    assert called == []
