"""The compiled world (sim/_world.c: `World.step`, `sensors`, `truth` and
`set_head` without a hull outline, the times' rounding, and
`sim.sonar.beam_range`) against their Python references, bit for bit.

Two worlds of the same scenario and seed, one ticking in C and one with
``compiled=False`` (the Python reference, what ``PHOENIX_SIM_COMPILED=0``
runs), get the same voltages and head commands; after every tick their
states, pings, sensors, truths, contacts, heads and flags must be the same
floats (compared as bytes).  The cases reach what the C code must
reproduce: the walls and the cylinder (both bumpers, com and head, onsets),
the surface and the bottom, lag off, pings inside sub-steps (20 Hz), every
failure of the head and the gyro, sonar, gyro and depth noise, a moving
current, sector sweeps.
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
    w = World(sc, seed, compiled=False)     # the Python reference
    assert w._core is None and w._tick_cfg is None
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
    ta, tb = a.truth(), b.truth()
    assert list(ta) == list(tb) and _bits(tuple(ta.values())) == _bits(tuple(tb.values()))
    assert _bits(a.t_s) == _bits(b.t_s) and a.tick == b.tick and _bits(a.shaft_states) == _bits(b.shaft_states)
    ha, hb = a.head, b.head
    assert (ha.mode, ha.pos, ha._dir, ha._k, ha._lo, ha._hi) == (hb.mode, hb.pos, hb._dir, hb._k, hb._lo, hb._hi)
    assert _bits(ha.bearing) == _bits(hb.bearing)


def _drive(a, b, rng, ticks, vmax=28.0, heads=True):
    for k in range(ticks):
        if heads and k % 37 == 0:
            mode = rng.choice(["continuous", "sector", "sector", "off"])
            args = (mode, rng.uniform(-3.0, 3.0), rng.uniform(0.0, 3.0), math.radians(0.9 * rng.randint(1, 4)))
            a.set_head(*args)
            b.set_head(*args)
        if k % 10 == 0:
            vs = [rng.choice([0.0, -0.0, rng.uniform(-vmax, vmax), rng.uniform(-40.0, 40.0)]) for _ in range(5)]
        sa, sb = a.sensors(), b.sensors()
        assert list(sa) == list(sb) == ["psi", "r", "depth"] and _bits(tuple(sa.values())) == _bits(tuple(sb.values()))
        if k % 3 == 0:                      # again in the same tick: the same readings, no draw
            assert _bits(tuple(a.sensors().values())) == _bits(tuple(sa.values()))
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
    ("paper_tank", 17, {"sonar.fail_mode": "silent", "sonar.fail_at_s": 25.0,
                        "sensors.gyro_fail_mode": "frozen", "sensors.gyro_fail_at_s": 30.0,
                        "sensors.gyro_psi_noise_rad": 0.02, "sensors.gyro_r_noise_rad_s": 0.01}),
    ("paper_tank", 19, {"sonar.fail_mode": "no_return", "sonar.fail_at_s": 12.0,
                        "sensors.gyro_fail_mode": "nan", "sensors.gyro_fail_at_s": 40.0,
                        "sensors.gyro_psi_bias_rad": 0.05, "sensors.gyro_r_bias_rad_s": -0.01,
                        "sensors.depth_bias_m": 0.02}),
    ("noisy_sonar", 23, {}),
    ("gm_current", 29, {"sonar.ping_rate_hz": 20.0}),
    ("paper_tank", 31, {"sonar.ping_rate_hz": 3.0, "sonar.n_rays": 1}),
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


def _core_args(w):
    return [w._tick_cfg, w._y, w._offsets, w._noise.uniform_chain, w._noise.normal_chain, w._ping_gyro.chain,
            w._sensors.chain, w._current, w.head]


def test_compiled_tick_refuses_a_malformed_call():
    w = World(load_scenario("paper_tank"), 0)
    args = _core_args(w)
    with pytest.raises(TypeError, match="expected 9 arguments"):
        _world.Core(*args[:2])
    with pytest.raises(TypeError, match="cfg must be bytes"):
        _world.Core(b"", *args[1:])
    with pytest.raises(TypeError, match="y must be a tuple of 13"):
        _world.Core(args[0], w._y[:12], *args[2:])
    with pytest.raises(TypeError, match="y must be a tuple of 13"):
        w._y = w._y[:12]
    with pytest.raises(TypeError, match=r"y\[3\] is not a float"):
        w._y = (0.0, 0.0, 0.0, 1, *w._y[4:])
    with pytest.raises(TypeError, match="u_it must be an iterator"):
        _world.Core(*args[:3], [0.5], *args[4:])
    with pytest.raises(TypeError, match="offsets must hold at most 64"):
        _world.Core(*args[:2], (0.0,) * 65, *args[3:])
    assert w.tick == 0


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
    """An argument that does not convert raises at once: the reads after it
    (here the head's attributes, through a Python-level property) do not run."""
    w = World(load_scenario("paper_tank"), 0)
    called = []

    class Head:
        @property
        def mode(self):
            called.append(1)
            return "sideways"

    args = _core_args(w)
    with pytest.raises(TypeError):
        _world.Core(*args[:2], ("x",), *args[3:8], Head())
    assert called == []
    with pytest.raises(ValueError, match="not off, continuous or sector"):
        _world.Core(*args[:8], Head())
    assert called == [1]


def test_a_current_without_a_pair_is_a_type_error_in_both():
    for w in (World(load_scenario("paper_tank"), 0), _python_world(load_scenario("paper_tank"), 0)):
        w._current.value = 0.1
        with pytest.raises(TypeError):
            w.step((0.0,) * 5)
        with pytest.raises(TypeError):
            w.truth()


# the periods a scenario's times are counted in: ticks, sub-steps, pings (1/rate)
_PERIODS = (0.1, 0.05, 0.02, 0.2, 0.25, 0.5, 1.0, 0.125, 0.01, 0.001, 1 / 3, 1 / 7, 1 / 30, 1 / 12, 0.04, 0.3)


@pytest.mark.parametrize("period", _PERIODS)
def test_the_compiled_times_are_round_exhaustively(period):
    """Every time k period (k < 200 000: 20 000 s of 0.1 s ticks) rounded to
    the period's decimals (as the world reports its times) is the double
    Python's round gives, for every count a run can reach and beyond."""
    d = world_mod.decimals_of(period)
    rnd = _world.round_decimals
    bad = [k for k in range(200_000) if _bits(rnd(k * period, d)) != _bits(round(k * period, d))]
    assert bad == []


def test_the_compiled_round_is_round_on_random_doubles_and_ties():
    rng = random.Random(5)
    rnd = _world.round_decimals
    for _ in range(300_000):
        d = rng.randint(0, 9)
        x = rng.choice([rng.uniform(0.0, 10.0), rng.uniform(0.0, 1e5), 10.0 ** rng.uniform(-12, 15),
                        rng.randint(0, 10 ** 9) / 10 ** d, (rng.randint(0, 10 ** 6) + 0.5) / 10 ** d,
                        -rng.uniform(0.0, 100.0), rng.randint(0, 2 ** 40) / 2 ** rng.randint(1, 40)])
        assert _bits(rnd(x, d)) == _bits(round(x, d)), (x, d)
    for x in (0.0, -0.0, 0.5, 1.5, 2.5, 0.125, 0.375, 2.675, 1e300, 5e-324, math.inf, -math.inf, 2.0 ** 52,
              2.0 ** 52 / 10 - 0.5, 4503599627370495.5, 0.25, 0.75):
        for d in range(10):
            assert _bits(rnd(x, d)) == _bits(round(x, d)), (x, d)
    assert math.isnan(rnd(math.nan, 2))


def test_the_compiled_world_reads_the_very_streams_of_the_python_objects():
    """The C code draws from the chains that `sim.draws` objects' ``next``
    reads: values drawn in Python and in C interleave as one stream."""
    sc = load_scenario("paper_tank", {"sensors.gyro_psi_noise_rad": 0.01, "sensors.depth_noise_m": 0.01})
    a, b = World(sc, 4), _python_world(sc, 4)
    for k in range(40):
        if k % 7 == 3:                              # a draw of the tick sensors' stream outside the world
            assert a._sensors._n.next() == b._sensors._n.next()
        sa, sb = a.sensors(), b.sensors()
        assert _bits(tuple(sa.values())) == _bits(tuple(sb.values()))
        a.step((1.0,) * 5)
        b.step((1.0,) * 5)


def test_the_compiled_head_takes_the_python_checks_and_keeps_its_sweep():
    """A head command that is not the last one goes through SonarHead.set
    (its errors, its sweep rules) from the compiled tick's position."""
    sc = load_scenario("paper_tank")
    a, b = World(sc, 2), _python_world(sc, 2)
    cmds = [("sector", 0.3, 1.2, math.radians(1.8)), ("sector", 0.3, 1.2, math.radians(1.8)),
            ("continuous", 0.0, 0.0, math.radians(0.9)), ("sector", -2.0, 0.5, math.radians(3.6)),
            ("off", 0.0, 0.0, 0.0), ("sector", 1, 2, math.radians(2.7)), ("sector", 3.0, 0.0, math.radians(0.9))]
    for i, cmd in enumerate(cmds * 3):
        a.set_head(*cmd)
        b.set_head(*cmd)
        for _ in range(i % 5 + 3):
            _same(a, b, a.step((0.0,) * 5), b.step((0.0,) * 5))
    for bad, msg in ((("sideways", 0.0, 0.0, 0.1), "head mode must be one of"),
                     (("sector", math.nan, 0.0, 0.1), "center_rad must be a finite number"),
                     (("sector", 0.0, 0.0, 0.001), "is not a positive multiple"),
                     (("sector", 0.0, 7.0, math.radians(0.9)), "width_rad must be in"),
                     (("continuous", 0.0, 0.0, True), "step_rad must be a finite number")):
        for w in (a, b):
            with pytest.raises(ValueError, match=msg):
                w.set_head(*bad)
        _same(a, b, a.step((0.0,) * 5), b.step((0.0,) * 5))


@pytest.mark.process
def test_a_recorded_five_pose_replays_the_same_into_both_worlds(tmp_path):
    """The world's calls of a real in-process five_pose (paper_tank, seed 1)
    made again on a compiled world and on the Python reference: every call
    returns what it returned in the run (`engine.replay`)."""
    import os
    from engine.replay import recording, replay
    from sim.bench import REPLAY_TIMED
    from tools import bench
    with recording(bench.REPLAY_META) as rec:
        bench._tick_run("inproc", os.sched_getaffinity(0), str(tmp_path / "run"), record=rec)
    sc = load_scenario(bench.REPLAY_META["scenario"])
    for compiled in (True, False):
        w = World(sc, bench.REPLAY_META["seed"], compiled=compiled)
        assert (w._core is not None) == compiled
        w.max_sim_time_s = bench.REPLAY_META["max_sim_time_s"]
        out = replay({"world": (w, REPLAY_TIMED, None)}, rec.calls)["world"]
        assert out["calls"] > 5000 and out["mismatches"] == 0, out["first_mismatch"]


def test_the_end_of_the_run_is_the_python_ticks():
    """WorldEnded at max_sim_time_s (set after construction, as the service
    does), before any voltage check; a limit that is not a number fails as
    the Python check fails."""
    sc = load_scenario("paper_tank")
    for w in (World(sc, 0), _python_world(sc, 0)):
        w.max_sim_time_s = 0.3
        assert [w.step((0.0,) * 5) for _ in range(3)] is not None and w.tick == 3 and w.ended
        with pytest.raises(world_mod.WorldEnded, match=r"^simulated time 0.300 s reached run.max_sim_time_s=0.3$"):
            w.step((math.nan,) * 5)
        w.max_sim_time_s = 10
        assert not w.ended and w.step((0.0,) * 5) == [] and w.tick == 4
        w.max_sim_time_s = None
        with pytest.raises(TypeError):
            w.step((0.0,) * 5)
        assert w.tick == 4


def test_a_limit_of_another_number_type_ends_the_run_as_in_python():
    """The run's end with max_sim_time_s an int, a numpy float, a Fraction
    (each its own arithmetic) and a Decimal (whose arithmetic with a float
    raises): the same ticks and the same errors in both worlds."""
    from decimal import Decimal
    from fractions import Fraction
    import numpy as np
    sc = load_scenario("paper_tank")
    for limit in (1, np.float64(0.5), Fraction(3, 10), Decimal("0.3")):
        got = []
        for w in (World(sc, 0), _python_world(sc, 0)):
            w.max_sim_time_s = limit
            n, err = 0, None
            try:
                for n in range(30):
                    w.step((0.0,) * 5)
            except (world_mod.WorldEnded, TypeError) as exc:
                err = type(exc).__name__
            got.append((w.tick, err))
        assert got[0] == got[1], (limit, got)
