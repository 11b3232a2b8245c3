"""The tactical level's compiled twins (tactical/_tact.c) give the Python
references' bits: the sonar head manager, a trajectory's sample, the pose
at the tick and a tick of on_estimate without events, on random cases,
hand-built edge cases and a recorded five_pose run (its ticks of on_sonar
and on_estimate compiled, and declined to the Python code where a field is
bad) (also replayed on the
Python code in another process, PHOENIX_TACT_COMPILED=0)."""

from __future__ import annotations

import contextlib
import copy
import math
import os
import pickle
import random
import struct
import subprocess
import sys

import pytest

from tactical import compiled, guidance, navigator
from tactical.navigator import TacticalNavigator
from tactical.params import TacticalParams
from tactical.sonar_manager import SonarManager, new_manager

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

pytestmark = pytest.mark.skipif(not compiled.COMPILED, reason="tactical/_tact.c not built or switched off")

#: The manager's attributes, compared after every call.
MANAGER_ATTRS = ("mode", "center_rad", "width_rad", "predicted_rad", "range_m", "researching", "tracking",
                 "_track_t", "_last_t", "_last_b", "_dir", "_break")


def bits(v):
    """A value's exact form: floats by their bytes (so -0.0 and 0.0 differ),
    containers item by item, anything else by repr."""
    if type(v) is float:
        return ("f", struct.pack("<d", v))
    if isinstance(v, (tuple, list)):
        return (type(v).__name__, tuple(bits(x) for x in v))
    if isinstance(v, dict):
        return ("d", tuple((k, bits(x)) for k, x in v.items()))
    return ("r", type(v).__name__, repr(v))


def outcome(fn, *args, **kwargs):
    """What a call gives: its result's bits, or its exception's type and message."""
    try:
        return ("ok", bits(fn(*args, **kwargs)))
    except Exception as exc:  # noqa: BLE001 - compared between the twins
        return ("raised", type(exc).__name__, str(exc))


#: The manager's number attributes (the compiled one holds doubles).
NUMBER_ATTRS = ("center_rad", "width_rad", "predicted_rad", "range_m", "_track_t", "_last_t", "_last_b")


def manager_state(m):
    """The manager's attributes, exactly; a number the Python class stored
    as an int (an int argument) as the float the compiled one holds (every
    result computed from it is the same)."""
    return tuple(bits(float(v) if type(v) in (int, bool) and a in NUMBER_ATTRS else v)
                 for a, v in ((a, getattr(m, a)) for a in MANAGER_ATTRS))


# ----------------------------------------------------------------------
# the sonar head manager

def _rand_angle(rng):
    r = rng.random()
    if r < 0.03:
        return rng.choice([0.0, -0.0, math.pi, -math.pi, 1e-300, math.nan, math.inf, -math.inf, 1e300])
    if r < 0.06:
        return rng.choice([3, -2, 0, True])          # ints and a bool: Python's arithmetic on them
    return rng.uniform(-4.0, 4.0)


def _rand_call(rng, t):
    """A random manager call (name, args, kwargs) at about time t."""
    k = rng.random()
    X, Y = rng.uniform(-3, 3), rng.uniform(-3, 3)
    if rng.random() < 0.02:
        X = rng.choice([0.0, math.inf, math.nan, -1e308])
    if k < 0.35:
        return "pass_boundary", (t, _rand_angle(rng)), {}
    if k < 0.4:
        return "accepts_init_ping", (_rand_angle(rng),), {}
    if k < 0.47:
        return "on_fix", (t,), {}
    if k < 0.5:
        return "abandon", (), {}
    if k < 0.6:
        D = rng.choice([rng.uniform(0.0, 4.0), 0.0, -1.0, 0.3, math.inf, math.nan])
        unc = rng.choice([rng.uniform(0.0, 1.0), 0.0, -2.0, math.inf])
        kw = {"confirming": rng.random() < 0.3} if rng.random() < 0.5 else {}
        return "sector_width", (t, D, unc), kw
    if k < 0.95:
        args = [t, rng.random() < 0.85, rng.random() < 0.9, X, Y, _rand_angle(rng)]
        kw = {}
        if rng.random() < 0.8:
            args.append(rng.choice([rng.uniform(0.0, 0.8), 0.0, 5.0, math.inf]))
            if rng.random() < 0.5:
                kw["confirming"] = rng.random() < 0.3
        return "update", tuple(args), kw
    return "head_command", (), {}


MANAGER_PARAMS = {
    "default": TacticalParams(),
    "paper": TacticalParams(sector_tracking="paper"),
    "quick": TacticalParams(reacquire_timeout_s=2.0, confirm_timeout_s=1.5, research_after_s=1.0, pass_gap_s=0.25),
}


@pytest.mark.parametrize("variant", sorted(MANAGER_PARAMS))
def test_the_manager_is_bit_identical_to_the_python_one(variant):
    p = MANAGER_PARAMS[variant]
    rng = random.Random(f"manager-{variant}")
    for _run in range(40):
        a, b = SonarManager(p), compiled.SonarManager(p)
        t = 0.0
        for _ in range(400):
            t += rng.choice([0.1, 0.1, 0.1, 0.0, 0.7, 3.0, -0.05])
            name, args, kw = _rand_call(rng, t)
            got_a = outcome(getattr(a, name), *args, **kw)
            got_b = outcome(getattr(b, name), *args, **kw)
            assert got_a == got_b, (name, args, kw)
            assert manager_state(a) == manager_state(b), (name, args, kw)


def test_the_manager_has_the_python_ones_interface():
    p = TacticalParams()
    m = new_manager(p)
    assert type(m) is compiled.SonarManager and m.p is p
    assert m.mode == "off" and m._last_t is None and m.width_rad == p.psi_sw_rad
    m.mode = "sector"
    assert m.mode == "sector"
    with pytest.raises(ValueError, match="mode must be one of"):
        m.mode = "spin"
    with pytest.raises(TypeError, match="unexpected keyword argument 'width'"):
        m.sector_width(0.0, 1.0, 0.1, width=2)
    with pytest.raises(TypeError, match="missing 1 required positional argument: 'unc_m'"):
        m.sector_width(0.0, 1.0)
    with pytest.raises(TypeError):
        m.update(0.0, True)
    with pytest.raises(AttributeError):
        m.anything = 1                   # no instance dict, as the __slots__ class
    # sector_width by keyword and positionally, as the tests of the Python class call it
    assert m.sector_width(0.0, 2.0, 0.0) == SonarManager(p).sector_width(0.0, 2.0, 0.0)
    assert m.sector_width(0.0, 2.0, unc_m=0.4, confirming=True) == \
        SonarManager(p).sector_width(0.0, 2.0, unc_m=0.4, confirming=True)


def test_the_manager_raises_where_math_does():
    p = TacticalParams()
    for m in (SonarManager(p), compiled.SonarManager(p)):
        with pytest.raises(ValueError, match="math domain error"):
            m.accepts_init_ping(math.inf)
        m.on_fix(0.0)
        m.update(0.0, True, True, 1.0, 1.0, 0.0)
        with pytest.raises(ValueError, match="math domain error"):
            m.update(0.1, True, True, 1.0, 1.0, math.inf)         # math.cos
        with pytest.raises(ValueError, match="math domain error"):
            m.sector_width(0.0, 1.0, -3.0)                       # math.asin below -1
        with pytest.raises(TypeError):
            m.pass_boundary(0.0, "north")


# ----------------------------------------------------------------------
# a trajectory's sample

LIMITS = {
    "default": guidance.GuidanceLimits(),
    "uncertain": guidance.GuidanceLimits(unc_fix_m=0.1, unc_rate_m_s=0.01, unc_per_m=0.05, unc_sigmas=2.0),
    "loose_snap": guidance.GuidanceLimits(snap_m=0.2, snap_rad=0.3),
}


def _poses(rng):
    walls = (-2.6, 2.5, -2.6, 2.6)
    while True:
        X, Y = rng.uniform(walls[0], walls[1]), rng.uniform(walls[2], walls[3])
        if math.hypot(X, Y) > 0.9:
            return X, Y, rng.uniform(-math.pi, math.pi)


@pytest.mark.parametrize("variant", sorted(LIMITS))
def test_trajectory_samples_are_bit_identical(variant):
    lim = LIMITS[variant]
    rng = random.Random(f"sample-{variant}")
    n_moves = 0
    for k in range(60):
        start = _poses(rng)
        goal = start if k % 10 == 0 else (start[0], start[1], rng.uniform(-3, 3)) if k % 10 == 1 else _poses(rng)
        t0 = rng.uniform(0.0, 500.0)
        tr = guidance.plan(t0, start, goal, lim, rng.uniform(0.0, 0.5))
        assert tr._packed is not None
        n_moves += tr.move is not None
        times = [t0 + tr.duration * rng.uniform(-0.1, 1.2) for _ in range(150)]
        times += [t0, t0 + tr.t1, t0 + tr.t2, t0 + tr.duration, math.nextafter(t0 + tr.t1, 0.0), t0 - 1.0,
                  t0 + tr.duration + 1e-9, t0 + 1e6]
        for t in times:
            assert bits(tr.sample(t)) == bits(tr.sample_python(t)), (k, t)
    assert n_moves > 30


def test_a_sample_declines_where_python_keeps_its_own_way():
    lim = guidance.GuidanceLimits()
    tr = guidance.plan(10.0, (2.0, -2.0, 0.0), (-2.0, 2.0, 1.0), lim)
    for t in (math.inf, math.nan, 12):                 # not finite, not a float: the Python code
        assert compiled.sample(tr._packed, t) is None
        assert bits(tr.sample(t)) == bits(tr.sample_python(t))
    # an int in the start or goal: the Python samples keep it, so no packed numbers
    ti = guidance.plan(0.0, (2, -2, 0), (2, -2, 1.0), lim)
    assert ti._packed is None and bits(ti.sample(1.0)) == bits(ti.sample_python(1.0))
    with pytest.raises(TypeError, match="packed bytes"):
        compiled.sample(b"\0" * 8, 1.0)


def test_a_sample_at_the_cylinder_centre_raises_as_python():
    """A facing trajectory through the origin: facing() divides by zero in
    Python; the compiled sample declines and the same ZeroDivisionError comes."""
    lim = guidance.GuidanceLimits()
    path = guidance.Path([("line", (-1.0, 0.0), (1.0, 0.0), 2.0)])
    move = guidance.RestToRest(2.0, 0.1, 0.05)
    turn = (0.0, 0.0, guidance.RestToRest(0.0, 0.1, 0.1))
    tr = guidance.Trajectory(0.0, (-1.0, 0.0, 0.0), (1.0, 0.0, 0.0), path, 0.0, turn, turn, move, "face", True,
                             (0.01, 0.01))
    t_mid = next(t for t in (i * 0.001 for i in range(100000)) if move.at(t)[0] >= 1.0)
    assert outcome(tr.sample, t_mid) == outcome(tr.sample_python, t_mid)


# ----------------------------------------------------------------------
# the pose at the tick

def test_the_pose_now_is_bit_identical():
    rng = random.Random("pose")
    nav = TacticalNavigator()
    for _ in range(20000):
        e = nav._est
        for k in ("t", "X_hat", "Y_hat", "u_hat", "v_hat", "psi"):
            e[k] = rng.choice([rng.uniform(-3, 3), 0.0, -0.0, rng.uniform(0, 500)])
        e["fixes"] = rng.choice([0.0, 1.0, 3.0, 0, -1.0, math.nan])
        if rng.random() < 0.05:
            e["psi"] = rng.choice([math.inf, math.nan, 2])
        nav._ping_psi = rng.choice([None, (rng.uniform(0, 500), rng.uniform(-3, 3)), (e["t"], 0.5),
                                    (3, 1)])
        nav._fixes = rng.choice([[], [(1.0, 0.5, -0.5, 0.0, 0.01)]])
        nav._cand = rng.choice([None] * 5 + [{"X": 1.0, "Y": 2.0, "X_hat": 0.5, "Y_hat": 0.2}])
        t = rng.choice([e["t"] + rng.uniform(-1, 1), e["t"], rng.uniform(0, 500)])
        assert outcome(nav._pose_now, t) == outcome(nav._pose_now_python, t)


# ----------------------------------------------------------------------
# whole ticks: the recorded run, perturbed

@contextlib.contextmanager
def python_paths():
    """Within the block the navigator and the guidance run their Python
    references (a navigator's manager is chosen when it is built)."""
    saved = navigator._estimate_c, navigator._sonar_c, navigator._pose_c, guidance._sample_c
    navigator._estimate_c = navigator._sonar_c = navigator._pose_c = guidance._sample_c = None
    try:
        yield
    finally:
        navigator._estimate_c, navigator._sonar_c, navigator._pose_c, guidance._sample_c = saved


def twin_navigators(p):
    """A navigator on the compiled paths and one on the Python references
    (its manager the Python SonarManager), with parameters p; their log
    lines: (nav_c, nav_p, logs_c, logs_p)."""
    logs_c, logs_p = [], []
    nav_c = TacticalNavigator(p, log=logs_c.append)
    with python_paths():
        nav_p = TacticalNavigator(p, log=logs_p.append)
        nav_p.manager = SonarManager(p)
    return nav_c, nav_p, logs_c, logs_p


def nav_state(nav):
    """Everything of a navigator's state, exactly."""
    out = []
    for k, v in sorted(vars(nav).items()):
        if k == "_log":
            continue
        if k == "manager":
            out.append((k, manager_state(v)))
        elif k == "seg":
            out.append((k, tuple(bits(getattr(v, a)) for a in ("r_bar", "initialised", "_k", "_cand",
                                                              "_r_new", "_prev_r", "false_alarms", "replaced"))))
        elif k == "_traj":
            out.append((k, None if v is None else bits((v.t0, v.goal, v.kind, v.duration, v.start))))
        elif k == "_limits_scaled":
            out.append((k, bits(v[0])))
        elif k in ("p", "_limits"):
            continue
        else:
            out.append((k, bits(v)))
    return out


def _perturb(rng, name, args):
    """A copy of a recorded call's arguments with, now and then, a field
    made bad: missing, an int, a bool, a string, None, NaN, an infinity, a
    huge number; a fault; the ping lists of unequal length."""
    args = copy.deepcopy(args)
    msg = args[0] if args and isinstance(args[0], dict) else None
    if msg is None or rng.random() > 0.08:
        return args
    keys = [k for k in msg if k not in ("type", "seq")]
    k = rng.choice(keys)
    bad = rng.choice(["missing", 0, 1, True, "x", None, math.nan, math.inf, -math.inf, 1e308, 10 ** 400,
                      "fault"])
    if bad == "missing":
        del msg[k]
    elif bad == "fault" and name == "on_estimate":
        msg["fault"] = rng.choice(["gyro", "depth", ""])
    elif isinstance(msg[k], list) and msg[k]:
        j = rng.randrange(len(msg[k]))
        if rng.random() < 0.3:
            del msg[k][j]
        else:
            msg[k][j] = bad
    else:
        msg[k] = bad
    return args


@pytest.fixture(scope="module")
def recorded_run(tmp_path_factory):
    """One in-process five_pose run (paper_tank, seed 1) with every level
    call recorded, on the compiled paths: (the recording's path, its calls)."""
    from engine.replay import recording
    from tools.bench import REPLAY_META, _tick_run
    d = tmp_path_factory.mktemp("tact-recording")
    with recording(REPLAY_META) as rec:
        _tick_run("inproc", os.sched_getaffinity(0), str(d / "run"), record=rec)
    path = str(d / "calls.pkl")
    rec.save(path)
    return path, rec.calls


@pytest.mark.process
@pytest.mark.parametrize("seed", [7, 13])
def test_a_perturbed_run_gives_the_same_bits_on_both_paths(recorded_run, seed):
    """The run's tactical calls made again by a navigator on the compiled
    paths and by one on the Python references, with now and then a bad field
    (tests both the compiled ticks and their declines): every result,
    exception and message the same, and the two navigators' whole state the
    same after every call."""
    _path, calls = recorded_run
    rng = random.Random(seed)
    logs_c, logs_p = [], []
    nav_c = TacticalNavigator(log=logs_c.append)
    with python_paths():
        nav_p = TacticalNavigator(log=logs_p.append)
        nav_p.manager = SonarManager(nav_p.p)
    ticks = {(name, way): 0 for name in ("estimate", "sonar") for way in ("compiled", "declined")}
    saved = navigator._estimate_c, navigator._sonar_c

    def counted(name, fn):
        def call(*a):
            out = fn(*a)
            ticks[name, "declined" if out is None else "compiled"] += 1
            return out
        return call
    navigator._estimate_c, navigator._sonar_c = counted("estimate", saved[0]), counted("sonar", saved[1])
    try:
        for tick, name, args, kwargs, _want, _exc, _n in calls["tactical"]:
            args = _perturb(rng, name, args)
            got_c = outcome(getattr(nav_c, name), *copy.deepcopy(args), **kwargs)
            with python_paths():
                got_p = outcome(getattr(nav_p, name), *copy.deepcopy(args), **kwargs)
            assert got_c == got_p, (tick, name)
            assert nav_state(nav_c) == nav_state(nav_p), (tick, name)
            for n in (nav_c, nav_p):
                n.losses, n.plans = [], []
    finally:
        navigator._estimate_c, navigator._sonar_c = saved
    for name in ("estimate", "sonar"):
        assert ticks[name, "compiled"] > 1000 and ticks[name, "declined"] > 50, ticks
    assert logs_c == logs_p and len(logs_c) > 20
    assert nav_c.counters == nav_p.counters and nav_c.counters["fixes"] > 10


def _directive(rng, t):
    action = rng.choice(["sweep", "hold", "hold", "dive", "surface", "idle", "safe"])
    return {"action": action, "X_com": rng.uniform(-2.5, 2.5), "Y_com": rng.uniform(-2.5, 2.5),
            "psi_com": rng.uniform(-3.1, 3.1), "depth_com": rng.choice([0.0, 0.4, rng.uniform(0, 1)]),
            "wake_at": rng.choice([-1.0, t + rng.uniform(0, 5)]), "phase": "p"}


@pytest.mark.parametrize("variant", ["default", "paper", "surface_hold"])
def test_random_ticks_give_the_same_bits_on_both_paths(variant):
    """Random runs of a navigator on the compiled paths and one on the
    Python references: random directives (every action, timers), pings in
    every head mode (ignored ones, the init bearing, feasible and
    infeasible ranges, now and then a bad one), estimates (faults, depths
    at the set-point, at the surface), fixes given to both: every result,
    exception, log line and counter the same, and the whole state after
    every call."""
    p = {"default": TacticalParams(), "paper": TacticalParams(sector_tracking="paper", guidance="step"),
         "surface_hold": TacticalParams(surface_mode="hold")}[variant]
    rng = random.Random(f"ticks-{variant}")
    for _run in range(4):
        nav_c, nav_p, logs_c, logs_p = twin_navigators(p)
        t, X, Y, psi, depth, nfix = 0.0, rng.uniform(-2, 2), rng.uniform(-2, 2), 0.0, 0.0, 0
        calls = [("on_directive", _directive(rng, t))]
        for k in range(500):
            t = round(t + 0.1, 10)
            if rng.random() < 0.03:
                calls.append(("on_directive", _directive(rng, t)))
            if rng.random() < 0.01:
                calls.append(("on_contact", {"t": t, "body": "hull", "obstacle": "wall", "speed": 0.1,
                                             "impulse": 0.2}))
            if k % 97 == 50:
                calls.append(("fix", (t - 0.2, X + 0.01, Y - 0.02, psi, 0.001)))
            n = rng.choice([0, 1, 1, 1, 2])
            pings = [(t - 0.05 * (n - 1 - j), rng.choice([rng.uniform(-math.pi, math.pi), 0.0, math.pi]),
                      rng.choice([0.0, rng.uniform(0.3, 3.0), rng.uniform(0.3, 3.0), 9.0]), psi)
                     for j in range(n)]
            msg = {"t": t, "ping_t": [q[0] for q in pings], "ping_bearing": [q[1] for q in pings],
                   "ping_range": [q[2] for q in pings], "ping_psi": [q[3] for q in pings]}
            calls.append(("on_sonar", msg))
            X += rng.uniform(-0.02, 0.02)
            Y += rng.uniform(-0.02, 0.02)
            psi = rng.uniform(-3.1, 3.1) if rng.random() < 0.05 else psi
            depth = rng.choice([depth, 0.4, 0.02, rng.uniform(0, 1)]) if rng.random() < 0.1 else depth
            nfix += rng.random() < 0.02
            calls.append(("on_estimate", {"t": t - rng.choice([0.0, 0.1]), "X_hat": X, "Y_hat": Y,
                                          "u_hat": rng.uniform(-0.1, 0.1), "v_hat": 0.0, "psi": psi,
                                          "r": rng.uniform(-0.1, 0.1), "depth": depth, "fixes": nfix,
                                          "fault": "gyro" if rng.random() < 0.01 else ""}))
        for name, arg in calls:
            if name == "fix":
                for nv in (nav_c, nav_p):
                    nv._fixes.append(arg)
                    nv.manager.on_fix(arg[0])
                continue
            arg = _perturb(rng, name, (arg,))[0]
            got_c = outcome(getattr(nav_c, name), copy.deepcopy(arg))
            with python_paths():
                got_p = outcome(getattr(nav_p, name), copy.deepcopy(arg))
            assert got_c == got_p, (name, arg)
            assert nav_state(nav_c) == nav_state(nav_p), (name, arg)
        assert logs_c == logs_p
        assert nav_c.counters == nav_p.counters


def _child(code, **env):
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300,
                          cwd=ROOT, env=dict(os.environ, PYTHONPATH=ROOT, **env))


@pytest.mark.process
def test_the_recorded_run_replays_the_same_on_both_paths(recorded_run):
    """The run recorded on the compiled paths, replayed by the tactical level
    on the compiled paths and on the Python code (PHOENIX_TACT_COMPILED=0,
    another process): every call returns what it returned in the run."""
    path, calls = recorded_run
    code = ("import pickle; from engine.replay import replay; from tactical.bench import replay_level;"
            "from tactical import compiled; from tactical.sonar_manager import SonarManager;"
            f"d = pickle.load(open({path!r}, 'rb')); lv = replay_level(d['meta']);"
            "print(compiled.COMPILED, type(lv[0].manager) is SonarManager);"
            "r = replay({'tactical': lv}, d['calls'])['tactical']; print(r['mismatches'], r['calls'])")
    for env, flags in (({"PHOENIX_TACT_COMPILED": "0"}, ["False", "True"]), ({}, ["True", "False"])):
        out = _child(code, **env)
        assert out.returncode == 0, out.stderr[-2000:]
        lines = out.stdout.split("\n")
        assert lines[0].split() == flags
        mism, n = map(int, lines[1].split())
        assert mism == 0 and n == len(calls["tactical"])
    with open(path, "rb") as fh:
        assert pickle.load(fh)["calls"]["tactical"]


@pytest.mark.process
def test_the_environment_switch_selects_the_python_references():
    code = ("from tactical import compiled, guidance; from tactical.navigator import TacticalNavigator;"
            "n = TacticalNavigator(); tr = guidance.plan(0.0, (1.0, 1.0, 0.0), (2.0, 1.0, 0.0), n._limits);"
            "print(compiled.COMPILED, type(n.manager).__module__, tr._packed is None)")
    off = _child(code, PHOENIX_TACT_COMPILED="0")
    on = _child(code)
    assert off.returncode == 0 and off.stdout.split() == ["False", "tactical.sonar_manager", "True"], off.stderr
    assert on.returncode == 0 and on.stdout.split() == ["True", "tactical._tact", "False"], on.stderr
