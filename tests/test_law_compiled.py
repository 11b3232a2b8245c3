"""The compiled paths of the execution level's tick against their Python
references: the tick's control law (execution/_law.c against
execution.law.tick_python: the depth filter and law, the sliding-mode law of
eqs 10-17, the lag command and eq 6), the predictor interval's Python entry
(execution/_predictor.c `adv` against its ctypes call), and whole random
runs of two levels, one on the compiled paths and one on the Python code,
with set-point steps, trajectories, faults, retries and fixes on time,
delayed and ahead of the last tick: every reply, estimate and fix record the
same bits. Also the usual messages' fast field checks against the field by
field ones (the same values, the same errors naming the same field)."""

from __future__ import annotations

import dataclasses
import math
import os
import random
import struct
import subprocess
import sys

import pytest

from compiled_helpers import meddled_message
from execution import law, predictor_c
from execution.errors import ExecutionInputError
from execution.level import ExecutionLevel
from execution.params import load_params

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DEFAULT = load_params()
#: the parameter sets whose law differs: the default (lag command on, sat,
#: heave model), the paper's (no lag command), tanh reaching, the depth
#: filter at constant rate, and a station slope of its own
VARIANTS = {
    "default": DEFAULT,
    "paper": dataclasses.replace(DEFAULT, lag_compensation=False, fix_mode="reset"),
    "tanh": dataclasses.replace(DEFAULT, reaching="tanh"),
    "filter": dataclasses.replace(DEFAULT, depth_rate="filter", lag_command_tau_s=0.7),
    "station": dataclasses.replace(DEFAULT, station_lambda_per_s=0.05),
}


def bits(x):
    """A (nested) tuple or dict of floats as exact bits (-0.0 and 0.0, and
    NaNs, told apart)."""
    if isinstance(x, dict):
        return tuple((k, bits(v)) for k, v in x.items())
    if isinstance(x, (tuple, list)):
        return tuple(bits(v) for v in x)
    if isinstance(x, float):
        return struct.pack("<d", x)
    return (type(x).__name__, x)


def constants(params):
    ls = params.station_lambda_per_s
    cs = (dataclasses.replace(params.control, lambda_x_per_s=ls, lambda_y_per_s=ls)
          if ls > 0 else params.control)
    return law.LawConstants(params, cs)


def _r(rng, scale):
    return rng.choice([0.0, -0.0, rng.uniform(-scale, scale), rng.uniform(-1e-9, 1e-9),
                       rng.uniform(-scale, scale)])


def random_args(rng):
    """Arguments of law.tick after the constants: random flags, states and
    set-points, with zeros of both signs, tiny and large values, a first
    depth reading, a repeated time and a non-finite depth now and then."""
    t = rng.uniform(0.0, 200.0)
    de_t = rng.choice([math.nan, t - 0.1, t - 0.1, t - rng.uniform(0.0, 1.0), t, t + 0.1])
    dep = rng.choice([rng.uniform(-0.1, 2.0), rng.uniform(-0.1, 2.0), 0.0, math.nan, math.inf])
    return (rng.random() < 0.8, rng.random() < 0.7, rng.random() < 0.3, t, dep,
            rng.choice([0.0, _r(rng, 24.0), 24.0, -24.0]), de_t, _r(rng, 2.0), _r(rng, 0.5),
            rng.choice([0.0, 0.4, _r(rng, 3.0)]), _r(rng, 5.0), _r(rng, 5.0),
            rng.choice([_r(rng, 4.0), _r(rng, 40.0)]), _r(rng, 1.0), _r(rng, 1.0), _r(rng, 0.5),
            (_r(rng, 5.0), _r(rng, 5.0), _r(rng, 4.0)),
            rng.choice([(0.0, 0.0, 0.0), (_r(rng, 0.3), _r(rng, 0.3), _r(rng, 0.2))]),
            rng.choice([(0.0, 0.0, 0.0), (_r(rng, 0.1), _r(rng, 0.1), _r(rng, 0.1))]),
            rng.choice([(0.0, 0.0), (_r(rng, 0.05), _r(rng, 0.05))]),
            tuple(rng.choice([0.0, -0.0, _r(rng, 24.0), _r(rng, 30.0)]) for _ in range(4)))


def test_the_compiled_law_is_built_and_used():
    """``make setup`` (which ``make test`` runs) builds it, and a level uses it."""
    assert law.COMPILED
    assert ExecutionLevel(DEFAULT)._law.k is not None


@pytest.mark.parametrize("variant", sorted(VARIANTS))
def test_the_law_is_bit_identical_to_the_python_one(variant):
    """law.tick (compiled) and law.tick_python on 20 000 random cases per
    parameter set."""
    lc = constants(VARIANTS[variant])
    assert lc.k is not None
    rng = random.Random(sum(map(ord, variant)))
    for _ in range(20000):
        args = random_args(rng)
        got = law._tick_compiled(lc.k, *args)
        assert got is not None
        assert bits(got) == bits(law.tick_python(lc, *args)), args


def test_hand_built_ticks_are_bit_identical():
    """At rest on the set-point, a far set-point (every voltage at its limit),
    the first depth reading, a depth fault, and a tick with only the depth law."""
    lc = constants(DEFAULT)
    zero3, zero4 = (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 0.0)
    cases = [
        (True, True, False, 10.0, 0.4, 0.0, 9.9, 0.4, 0.0, 0.4, 2.13, 0.0, 0.0, 0.0, 0.0, 0.0,
         (2.13, 0.0, 0.0), zero3, zero3, (0.0, 0.0), zero4),
        (True, True, False, 10.0, 0.0, 0.0, 9.9, 0.0, 0.0, 2.0, -3.0, 3.0, 1.0, 0.0, 0.0, 0.0,
         (3.0, -3.0, -2.0), zero3, zero3, (0.0, 0.0), zero4),
        (True, True, True, 0.0, 0.1, 0.0, math.nan, 0.0, 0.0, 0.4, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
         (0.1, 0.0, 0.0), zero3, zero3, (0.01, -0.01), (1.0, 1.0, -1.0, 1.0)),
        (True, True, False, 5.0, math.nan, 3.0, 4.9, 0.3, 0.01, 0.4, 1.0, 1.0, 0.5, 0.1, 0.0,
         0.02, (1.0, 1.2, 0.4), (0.1, 0.0, 0.0), (0.0, 0.01, 0.0), (0.0, 0.0), (5.0, 5.0, 0.0, 0.0)),
        (True, False, False, 5.0, 0.3, 3.0, 4.9, 0.3, 0.01, 0.4, 1.0, 1.0, 0.5, 0.1, 0.0, 0.02,
         (1.0, 1.2, 0.4), zero3, zero3, (0.0, 0.0), zero4),
    ]
    for args in cases:
        assert bits(law._tick_compiled(lc.k, *args)) == bits(law.tick_python(lc, *args))
    # the far set-point saturates the horizontal voltages
    out = law.tick(lc, *cases[1])
    assert max(abs(v) for v in out[7:11]) == DEFAULT.vehicle.v_max_V


def test_where_python_raises_the_compiled_law_declines():
    """An infinite heading (math.cos raises in Python): the compiled call
    declines and law.tick raises what the Python code raises."""
    lc = constants(DEFAULT)
    rng = random.Random(3)
    args = list(random_args(rng))
    args[0] = args[1] = True
    args[12] = math.inf                # psi
    assert law._tick_compiled(lc.k, *args) is None
    with pytest.raises(ValueError):
        law.tick_python(lc, *args)
    with pytest.raises(ValueError):
        law.tick(lc, *args)


def test_a_zero_divisor_leaves_the_law_to_python():
    """Constants the law divides by that are zero (a hand-made parameter
    set; load_params refuses them): not compiled, and the Python code's
    ZeroDivisionError comes as before."""
    cp = dataclasses.replace(DEFAULT.control, phi_x_m_s=0.0)
    lc = law.LawConstants(dataclasses.replace(DEFAULT, control=cp), cp)
    assert lc.k is None
    args = list(random_args(random.Random(4)))
    args[0] = args[1] = True
    args[12] = 0.1                     # psi
    with pytest.raises(ZeroDivisionError):
        law.tick(lc, *args)


def test_the_law_refuses_malformed_arguments():
    lc = constants(DEFAULT)
    args = list(random_args(random.Random(5)))
    with pytest.raises(TypeError, match="z_com must be a tuple of 3"):
        law._tick_compiled(lc.k, *args[:16], (1.0, 2.0), *args[17:])
    with pytest.raises(TypeError, match="k must be the bytes"):
        law._tick_compiled(b"123", *args)
    with pytest.raises(TypeError, match="22 arguments"):
        law._tick_compiled(lc.k, *args[:-1])


def test_the_predictor_entry_and_ctypes_give_the_same_bits():
    """execution/_predictor.c's Python entry (what Interval.run is) and the
    ctypes call of the same C function, on 5 000 random intervals."""
    from tests.test_predictor_compiled import random_interval
    from execution.predictor import Predictor
    assert predictor_c._ADV is not None
    p = Predictor(DEFAULT)
    iv = p._cint
    assert iv.run.func is predictor_c._ADV
    rng = random.Random(8)
    for _ in range(5000):
        state, rec, t0, t1, kpsi = random_interval(rng)
        X, Y, u, v, P, cX, cY, _tf, _q, o1, o2, o3, o4, C = state[:14]
        args = (X, Y, u, v, P, cX, cY, o1, o2, o3, o4, C, *rec[20:24], t0, t1, rec[0], rec[24],
                kpsi, 0.0, 0.0, rec[28])
        assert bits(iv.run(*args)) == bits(iv._run_ctypes(*args))
    iv.set_q_thrust(0.37)              # both see a changed constant
    state, rec, t0, t1, kpsi = random_interval(rng)
    X, Y, u, v, P, cX, cY, _tf, _q, o1, o2, o3, o4, C = state[:14]
    args = (X, Y, u, v, P, cX, cY, o1, o2, o3, o4, C, *rec[20:24], t0, t1, rec[0], rec[24],
            kpsi, 0.0, 0.0, False)
    assert bits(iv.run(*args)) == bits(iv._run_ctypes(*args))


def test_the_predictor_tick_entry_builds_the_python_record():
    """execution/_predictor.c's ``step`` (a tick without a fix, the last
    history record to the next) against the Python code, whole records
    compared (state, inputs and flags): 3 000 ticks with the heading wrapped
    to (-pi, pi] and turning fast, so that the heading rate's wrap matters,
    random controls and flags, and fixes now and then (their ticks take the
    Python path in both)."""
    from common.angles import wrap_pi
    from execution.predictor import Predictor
    a, b = Predictor(DEFAULT), Predictor(DEFAULT)
    assert a._cint.step is not None
    b._cint = None
    used = [0]                         # ticks the compiled entry built
    entry = a._cint.step

    def counted(*args):
        rec = entry(*args)
        used[0] += rec is not None
        return rec
    a._cint.step = counted
    rng = random.Random(21)
    t, psi = 0.0, 3.0
    for k in range(3000):
        t = round(t + 0.1, 10)
        psi = wrap_pi(psi + rng.choice([0.0, 0.3, -0.3, rng.uniform(-2.5, 2.5)]))
        ra, rb = a.step(t, psi, 0.01), b.step(t, psi, 0.01)
        assert [sorted(r.items()) for r in ra] == [sorted(r.items()) for r in rb]
        assert bits(a._hist[-1]) == bits(b._hist[-1]), k
        ctrl = (rng.uniform(-500, 500), rng.uniform(-200, 200), rng.uniform(-200, 200))
        kw = dict(quiet=rng.random() < 0.5, drift=rng.random() < 0.5, station=rng.random() < 0.3)
        a.set_control(*ctrl, **kw)
        b.set_control(*ctrl, **kw)
        if k % 11 == 5:
            X, Y = a.estimate()[:2]
            fix = (t - rng.choice([0.0, 0.3, 1.1]) + rng.choice([0.0, 0.05]), X + 0.02, Y - 0.01,
                   4e-4)
            fa, fb = a.add_fix(*fix), b.add_fix(*fix)
            assert (fa is None) == (fb is None)
            if fa is not None:
                assert sorted(fa.items()) == sorted(fb.items())
    assert used[0] > 2000 and a.fixes == b.fixes > 100


# -- whole levels -------------------------------------------------------------

def full_nav(t, mode, com, rates, fix=None):
    """A nav as the tactical level sends it (every number there)."""
    m = {"type": "nav", "seq": 1, "t": t, "mode": mode, "X_com": com[0], "Y_com": com[1],
         "psi_com": com[2], "depth_com": 0.4, "Xdot_com": rates[0], "Ydot_com": rates[1],
         "psidot_com": rates[2], "Xddot_com": rates[3], "Yddot_com": rates[4],
         "psiddot_com": rates[5], "fix": fix is not None, "phase": "test"}
    if fix is not None:
        m.update(fix_t=fix[0], fix_X=fix[1], fix_Y=fix[2], fix_var=fix[3])
    return m


def pair(params):
    """(compiled, python): two levels on the same parameters, with fix logs."""
    logs = ([], [])
    a = ExecutionLevel(params, fix_log=logs[0].append, clock=lambda: 0.0)
    b = ExecutionLevel(params, fix_log=logs[1].append, clock=lambda: 0.0)
    assert a._law.k is not None and a.predictor._cint is not None
    assert a._tick_c is not None and a._estimate_c is not None
    b._law.k = b._law.compiled = None
    b.predictor._cint = None
    b._tick_c = b._estimate_c = None
    return a, b, logs


def counted(lvl, name):
    """Wrap the level's compiled entry ``name`` (``_tick_c``, ``_estimate_c``)
    to count the calls it answered; returns the counter [answered, declined]."""
    n = [0, 0]
    fn = getattr(lvl, name)

    def call(*args):
        out = fn(*args)
        n[out is None] += 1
        return out
    setattr(lvl, name, call)
    return n


def call(lvl, name, msg):
    try:
        return getattr(lvl, name)(dict(msg))
    except ExecutionInputError as exc:
        return ("error", exc.field, str(exc))


@pytest.mark.parametrize("variant", ["default", "paper", "station"])
def test_whole_runs_are_bit_identical(variant):
    """Two levels, compiled and Python, fed the same random run of 2 500
    ticks: hold, depth and off modes, set-point steps and trajectories, fixes
    on time, delayed (replayed over the stored ticks) and ahead of the last
    tick, gyro and depth faults, retried sensors and malformed messages;
    every reply and fix record the same bits."""
    a, b, logs = pair(VARIANTS[variant])
    ticks, ests = counted(a, "_tick_c"), counted(a, "_estimate_c")
    replays = [0]
    entry = a.predictor._cint.replay

    def replay(*args):
        replays[0] += 1
        return entry(*args)
    a.predictor._cint.replay = replay
    station = holding = 0
    rng = random.Random({"default": 11, "paper": 12, "station": 13}[variant])
    t, psi, X, Y = 0.0, 0.3, 0.0, 0.0
    mode, com, rates = "hold", (1.0, -0.5, 0.4), (0.0,) * 6
    seen_fix = delayed = 0
    for k in range(2500):
        t = round(t + 0.1, 10)
        psi += rng.uniform(-0.03, 0.03)
        s = {"type": "sensors", "seq": 2, "t": t, "psi": psi, "r": rng.uniform(-0.05, 0.05),
             "depth": 0.4 + rng.uniform(-0.05, 0.05), "tick": k, "gyro_valid": True}
        if rng.random() < 0.01:
            s["psi"] = math.nan
        if rng.random() < 0.01:
            s["depth"] = math.inf
        ra, rb = call(a, "on_sensors", s), call(b, "on_sensors", s)
        assert bits(ra) == bits(rb), (k, ra, rb)
        assert bits(a.predictor._hist[-1]) == bits(b.predictor._hist[-1]), k
        assert len(a.predictor._hist) == len(b.predictor._hist), k       # trimmed alike
        assert bits(a.estimate()) == bits(b.estimate()), k
        assert (a._holding, a._volts, a._ctrl, a._v_vert) == (b._holding, b._volts, b._ctrl,
                                                             b._v_vert)
        station += a.predictor._hist[-1][-1] is True
        holding += isinstance(ra, dict) and ra["current_on"] == 1
        if rng.random() < 0.03:        # a retried sensors message
            assert bits(call(a, "on_sensors", s)) == bits(call(b, "on_sensors", s))
        if rng.random() < 0.02:
            mode = rng.choice(["hold", "hold", "depth", "off"])
        if rng.random() < 0.02:
            com = (rng.uniform(-2, 2), rng.uniform(-2, 2), rng.uniform(-3, 3))
        if rng.random() < 0.02:
            rates = rng.choice([(0.0,) * 6, tuple(rng.uniform(-0.1, 0.1) for _ in range(6))])
        fix = None
        if k % 9 == 4 and isinstance(ra, dict):
            X, Y = ra["X_hat"], ra["Y_hat"]
            T = t - rng.choice([0.0, 0.05, 0.35, 1.2, 3.0]) + rng.choice([0.0, 0.0, 0.05])
            delayed += T < t
            fix = (T, X + rng.gauss(0.0, 0.05), Y + rng.gauss(0.0, 0.05),
                   rng.choice([1e-3, 4e-4, 0.0]))
        n = full_nav(t, mode, com, rates, fix)
        if rng.random() < 0.01:        # a malformed nav: the same error from both
            n[rng.choice(["X_com", "t", "psidot_com", "depth_com"])] = rng.choice(
                [math.nan, True, "1", None])
        ea, eb = call(a, "on_nav", n), call(b, "on_nav", n)
        assert bits(ea) == bits(eb), (k, ea, eb)
        seen_fix += fix is not None
    assert seen_fix > 200 and delayed > 100
    # the compiled tick made most ticks (the others: a fix to apply, faults
    # and retries take the Python lines), the estimate every one after the
    # first, the replay entry every delayed fix; station and holding ticks
    # came in the runs that settle (their tests are the level's callbacks)
    assert ticks[0] > 1500 and ests[0] > 2400 and replays[0] > 100, (ticks, ests, replays)
    if variant != "station":
        assert station >= 5 and holding >= 20, (station, holding)
    assert len(logs[0]) == len(logs[1]) > 200
    assert bits(logs[0]) == bits(logs[1])
    assert a.predictor.fixes == b.predictor.fixes > 100


def test_the_fast_field_checks_agree_with_the_field_by_field_ones():
    """A full nav and sensors read in a few calls (execution.level._floats)
    give the values the field-by-field checks give (an int in one field takes
    that path), and every malformed field is refused naming it, with the
    error the field-by-field check gives."""
    base = full_nav(0.0, "hold", (1.0, 2.0, 0.5), (0.01, 0.02, 0.0, 0.0, 0.0, 0.0))
    keys = ["t", "X_com", "Y_com", "psi_com", "depth_com", "Xdot_com", "Ydot_com",
            "psidot_com", "Xddot_com", "Yddot_com", "psiddot_com"]
    ref = ExecutionLevel(DEFAULT, clock=lambda: 0.0)
    want = ref.on_nav(dict(base))
    for key in keys:
        lvl = ExecutionLevel(DEFAULT, clock=lambda: 0.0)
        m = dict(base)
        m[key] = int(m[key]) if float(m[key]).is_integer() else m[key]
        if isinstance(m[key], int):
            assert bits(lvl.on_nav(m)) == bits(want), key
        for bad, text in ((math.nan, "must be finite"), (-math.inf, "must be finite"),
                          (True, "must be a number, got bool"), ("1", "must be a number, got str"),
                          (None, "must be a number, got NoneType")):
            m = dict(base)
            m[key] = bad
            with pytest.raises(ExecutionInputError) as ei:
                ExecutionLevel(DEFAULT, clock=lambda: 0.0).on_nav(m)
            assert ei.value.field == key and text in str(ei.value), (key, bad)
        if key in ("t", "X_com", "depth_com"):
            m = dict(base)
            del m[key]
            with pytest.raises(ExecutionInputError, match="missing") as ei:
                ExecutionLevel(DEFAULT, clock=lambda: 0.0).on_nav(m)
            assert ei.value.field == key
    # the rates and accelerations may be absent (a set-point step): zeros
    m = dict(base, Xdot_com=0.0, Ydot_com=0.0)
    for key in ("Xdot_com", "Ydot_com", "psidot_com", "Xddot_com", "Yddot_com", "psiddot_com"):
        del m[key]
    lvl = ExecutionLevel(DEFAULT, clock=lambda: 0.0)
    lvl.on_nav(m)
    assert lvl.zdot_com == lvl.zddot_com == (0.0, 0.0, 0.0)
    # sensors: psi, r and depth may be non-finite, t may not; an int t is taken
    s = {"t": 0.1, "psi": math.nan, "r": 0.0, "depth": math.inf}
    assert ExecutionLevel(DEFAULT, clock=lambda: 0.0).on_sensors(s)["fault"]
    for key, bad, text in (("t", math.nan, "must be finite"), ("t", True, "got bool"),
                           ("psi", "x", "got str"), ("depth", None, "got NoneType")):
        with pytest.raises(ExecutionInputError) as ei:
            ExecutionLevel(DEFAULT, clock=lambda: 0.0).on_sensors(dict(s, **{key: bad}))
        assert ei.value.field == key and text in str(ei.value)
    a = ExecutionLevel(DEFAULT, clock=lambda: 0.0).on_sensors({"t": 1, "psi": 0.0, "r": 0.0,
                                                                  "depth": 0.0})
    b = ExecutionLevel(DEFAULT, clock=lambda: 0.0).on_sensors({"t": 1.0, "psi": 0.0, "r": 0.0,
                                                                  "depth": 0.0})
    assert bits(a) == bits(b)


def _child(code, **env):
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300,
                          cwd=ROOT, env=dict(os.environ, PYTHONPATH=ROOT, **env))


@pytest.mark.process
def test_the_environment_switch_selects_the_python_law():
    code = ("from execution import law; from execution.level import ExecutionLevel;"
            "from execution.params import load_params;"
            "print(law.COMPILED, ExecutionLevel(load_params())._law.k is None)")
    off = _child(code, PHOENIX_EXEC_COMPILED="0")
    on = _child(code)
    assert off.returncode == 0 and off.stdout.split() == ["False", "True"], off.stderr
    assert on.returncode == 0 and on.stdout.split() == ["True", "False"], on.stderr


@pytest.mark.process
def test_a_recorded_run_replays_the_same_on_the_python_path(tmp_path):
    """A run recorded on the compiled paths (400 ticks holding pose 1 with
    the in-process engine, its fixes delayed as in a mission), replayed by
    the execution level on the Python code (PHOENIX_EXEC_COMPILED=0, another
    process): every call returns what it returned in the run."""
    from engine import bench as engine_bench
    from engine.replay import recording
    path = str(tmp_path / "calls.pkl")
    with recording({"scenario": "paper_tank", "seed": 1, "max_sim_time_s": 1e6}) as rec:
        eng, _ack = engine_bench.make_engine(str(tmp_path))
        try:
            for k in range(400):
                rec.tick = k
                eng.sim.svc.poll(0)
                eng.sim.step()
        finally:
            eng.close()
    rec.save(path)
    fixes = [c for c in rec.calls["execution"] if c[1] == "on_nav" and c[2][0].get("fix")]
    assert fixes and any(c[2][0]["fix_t"] < c[2][0]["t"] for c in fixes)
    code = ("import json, pickle, sys; from engine.replay import replay;"
            "from execution.bench import replay_level; from execution import law;"
            f"d = pickle.load(open({path!r}, 'rb'));"
            "lv = replay_level(d['meta']); assert lv[0]._law.k is None and lv[0].predictor._cint is None;"
            "r = replay({'execution': lv}, d['calls'])['execution'];"
            "print(r['mismatches'], r['calls'])")
    out = _child(code, PHOENIX_EXEC_COMPILED="0")
    assert out.returncode == 0, out.stderr[-2000:]
    mism, n = map(int, out.stdout.split()[-2:])
    assert mism == 0 and n == len(rec.calls["execution"])


def test_a_nav_without_reply_changes_the_level_as_one_with():
    """on_nav(msg, reply=False) (the service's attached navs) returns None
    and leaves the level as on_nav(msg) does: the same replies after, over a
    run with fixes on time and delayed."""
    a = ExecutionLevel(DEFAULT, clock=lambda: 0.0)
    b = ExecutionLevel(DEFAULT, clock=lambda: 0.0)
    rng = random.Random(31)
    t, X, Y = 0.0, 0.0, 0.0
    for k in range(600):
        t = round(t + 0.1, 10)
        s = {"t": t, "psi": 0.2 + 0.001 * k, "r": 0.01, "depth": 0.4}
        ra, rb = a.on_sensors(dict(s)), b.on_sensors(dict(s))
        assert bits(ra) == bits(rb)
        fix = (t - rng.choice([0.0, 0.4]), ra["X_hat"] + 0.01, ra["Y_hat"], 1e-3) if k % 8 == 2 else None
        n = full_nav(t, "hold", (1.0, -1.0, 0.3), (0.0,) * 6, fix)
        assert a.on_nav(dict(n), reply=False) is None
        assert isinstance(b.on_nav(dict(n)), dict)
    assert a.predictor.fixes == b.predictor.fixes > 50
    assert bits(a.estimate()) == bits(b.estimate())


class _BadBool:
    """A flag whose truth value raises: the error must come out of the
    compiled call as it is, and no later conversion may run over it."""

    def __bool__(self):
        raise RuntimeError("no truth value")


def test_a_flag_whose_truth_raises_raises_from_the_compiled_law():
    lc = constants(DEFAULT)
    args = list(random_args(random.Random(6)))
    for i in range(3):                 # run_depth, run_pose, gentle
        bad = list(args)
        bad[i] = _BadBool()
        with pytest.raises(RuntimeError, match="no truth value"):
            law._tick_compiled(lc.k, *bad)


def test_the_predictor_tick_entry_declines_flags_that_are_not_bools():
    """The record's flags are the bools the level writes; anything else (an
    object whose truth value runs Python code) is left to the Python step."""
    from execution.predictor import Predictor
    p = Predictor(DEFAULT)
    p.step(0.1, 0.0, 0.0)
    p.set_control(10.0, 0.0, 0.0)
    rec = p._hist[-1]
    assert p._cint.step(rec, 0.2, 0.0, 0.0, p._grace) is not None
    for i, v in enumerate(rec):
        if v is True or v is False:
            bad = list(rec)
            bad[i] = int(v)
            assert p._cint.step(bad, 0.2, 0.0, 0.0, p._grace) is None, i


def test_the_compiled_nav_reader_agrees_with_the_python_one():
    """execution/_law.c's nav_numbers against level._nav_numbers_python: the
    same objects split the same way on a full nav, and None (the field by
    field checks then name the field) wherever one number is missing, not
    a float (an int, a bool, a string, None) or not finite, and for a dict
    subclass or a non-dict."""
    from execution import level as level_mod
    assert law.nav_numbers is not None and level_mod._nav_numbers is law.nav_numbers
    keys = ["t", "X_com", "Y_com", "psi_com", "depth_com", "Xdot_com", "Ydot_com",
            "psidot_com", "Xddot_com", "Yddot_com", "psiddot_com"]
    rng = random.Random(41)
    for _ in range(3000):
        m = full_nav(rng.uniform(0, 100), "hold", [rng.uniform(-3, 3) for _ in range(3)],
                     [rng.choice([0.0, -0.0, rng.uniform(-1, 1)]) for _ in range(6)])
        if rng.random() < 0.5:
            key = rng.choice(keys)
            if rng.random() < 0.2:
                del m[key]
            else:
                m[key] = rng.choice([math.nan, math.inf, -math.inf, 1, True, "1", None,
                                     1e308, 5e-324, -0.0])
        got, want = law.nav_numbers(m), level_mod._nav_numbers_python(m)
        assert bits(got) == bits(want), m
        if got is not None:
            assert all(x is y for x, y in zip((got[0], got[2], *got[1], *got[3], *got[4]),
                                              (want[0], want[2], *want[1], *want[3], *want[4])))

    class Sub(dict):
        pass
    m = full_nav(1.0, "hold", (0.0, 0.0, 0.0), (0.0,) * 6)
    assert law.nav_numbers(Sub(m)) is None and law.nav_numbers([1.0]) is None
    assert law.nav_numbers(m) is not None


def test_the_compiled_nav_reader_holds_the_numbers_it_read():
    """A nav key that compares as Python code (its hash that of "depth_com")
    and deletes the message's t while the later fields are looked up: the
    time given is still the message's 0.6 (the Python reader holds what it
    got), not whatever float took the freed one's memory."""
    from execution import level as level_mod
    def message():
        return meddled_message("depth_com", "t", "X_com", t=float("0.6"), X_com=1.0, Y_com=-0.5,
                               psi_com=0.4, depth_com=0.4, Xdot_com=0.0, Ydot_com=0.0, psidot_com=0.0,
                               Xddot_com=0.0, Yddot_com=0.0, psiddot_com=0.0)

    got, want = law.nav_numbers(message()), level_mod._nav_numbers_python(message())
    assert got[0] == want[0] == 0.6
    assert bits(got) == bits(want)


def test_the_compiled_estimate_agrees_with_the_python_one():
    """ExecutionLevel.estimate made by execution/_law.c's estimate_reply and
    by its Python lines: the same bits before the first sensors (declined:
    the nav's t), with a tick fault, a wall-clock fault and both (declined:
    Python joins them), after a fix, and with a non-float gyro reading kept
    (declined)."""
    a, b, _ = pair(DEFAULT)
    n = counted(a, "_estimate_c")
    nav = full_nav(0.5, "hold", (1.0, 0.0, 0.2), (0.0,) * 6)
    assert bits(a.on_nav(dict(nav))) == bits(b.on_nav(dict(nav)))
    assert bits(a.estimate(t_default=0.5)) == bits(b.estimate(t_default=0.5)) and n == [0, 2]
    for k, dep in enumerate((0.4, math.inf, 0.41, 0.42)):
        s = {"t": 0.1 * (k + 1), "psi": 0.2, "r": 0.01, "depth": dep}
        assert bits(a.on_sensors(dict(s))) == bits(b.on_sensors(dict(s)))
        assert bits(a.estimate()) == bits(b.estimate())
    a.check_watchdog(1e9)
    b.check_watchdog(1e9)
    assert a.watchdog.wall_fault and bits(a.estimate()) == bits(b.estimate())
    s = {"t": 0.5, "psi": 0.2, "r": 0.01, "depth": math.nan}
    a.on_sensors(dict(s))
    b.on_sensors(dict(s))
    a.check_watchdog(1e9)
    b.check_watchdog(1e9)
    assert "; " in a.current_fault and bits(a.estimate()) == bits(b.estimate())
    fix = full_nav(0.5, "hold", (1.0, 0.0, 0.2), (0.0,) * 6, (0.45, 0.3, -0.2, 1e-3))
    assert bits(a.on_nav(dict(fix))) == bits(b.on_nav(dict(fix)))
    assert bits(a.estimate()) == bits(b.estimate()) and a.predictor.fixes == 1
    a._psi = b._psi = 1                # an int kept: the Python lines
    assert bits(a.estimate()) == bits(b.estimate())
    assert n[0] >= 5 and n[1] >= 3, n


def test_the_compiled_tick_declines_what_it_does_not_take():
    """sensors_tick leaves the tick to the Python lines, with nothing
    changed, where a value has a type they treat otherwise (a mode that is
    a str subclass, an int fix count, a non-bool latch), and the level
    then gives the Python reply."""
    a, b, _ = pair(DEFAULT)
    n = counted(a, "_tick_c")
    nav = full_nav(0.0, "hold", (1.0, 0.0, 0.2), (0.0,) * 6, (0.0, 0.1, 0.0, 1e-3))
    a.on_nav(dict(nav))
    b.on_nav(dict(nav))

    class Mode(str):
        pass
    for k in range(1, 40):
        s = {"t": 0.1 * k, "psi": 0.2, "r": 0.01, "depth": 0.4}
        if k == 10:
            a.mode, b.mode = Mode("hold"), Mode("hold")
        if k == 20:
            a.mode = b.mode = "hold"
            a._holding = b._holding = 0
        if k == 30:
            a._holding = b._holding = False
        ra, rb = a.on_sensors(dict(s)), b.on_sensors(dict(s))
        assert bits(ra) == bits(rb), k
        assert bits(a.predictor._hist) == bits(b.predictor._hist), k
    assert n[1] >= 20 and n[0] >= 15, n
