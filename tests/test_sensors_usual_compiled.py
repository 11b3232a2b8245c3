"""The execution level's whole usual ``on_sensors`` in one compiled call
(execution/_law.c ``sensors_usual``: the field checks, the time test, the
watchdog's no-fault tick, Predictor.usual_tick and the compiled tick)
against the Python lines of ExecutionLevel.on_sensors and
Watchdog.on_sensors: whole random runs with faults (a gyro or depth reading
not finite, the gyro frozen under a yaw command, the nav timeout), retries,
earlier times, fixes and malformed messages give the same replies, the same
state of the level, its watchdog, predictor and depth filter, the same
errors; every case it does not take is declined before anything changed;
a tick that raises leaves the state the Python lines leave; no reference
is left behind."""

from __future__ import annotations

import math
import os
import random
import subprocess
import sys

import pytest

from compiled_helpers import assert_no_objects_left, float_bytes, meddled_message
from execution import law
from execution.errors import ExecutionInputError
from execution.level import ExecutionLevel
from execution.params import load_params

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
P = load_params()

pytestmark = pytest.mark.skipif(law.sensors_usual is None, reason="execution/_law.so not built or switched off")


def nav(t, mode="hold", com=(1.0, -0.5, 0.4), fix=None):
    m = {"type": "nav", "seq": 1, "t": t, "mode": mode, "X_com": com[0], "Y_com": com[1],
         "psi_com": com[2], "depth_com": 0.4, "Xdot_com": 0.0, "Ydot_com": 0.0, "psidot_com": 0.0,
         "Xddot_com": 0.0, "Yddot_com": 0.0, "psiddot_com": 0.0, "fix": fix is not None, "phase": "t"}
    if fix is not None:
        m.update(fix_t=fix[0], fix_X=fix[1], fix_Y=fix[2], fix_var=fix[3])
    return m


def sensors(t, psi, r, depth, k=0):
    return {"type": "sensors", "seq": 2, "tick": k, "t": t, "psi": psi, "r": r, "depth": depth,
            "gyro_valid": True}


def pair():
    """(compiled, python) levels; the python one has no compiled entry at all."""
    a = ExecutionLevel(P, clock=lambda: 0.0)
    b = ExecutionLevel(P, clock=lambda: 0.0)
    assert a._sensors_c is not None and a._tick_c is not None
    b._law.k = b._law.compiled = None
    b.predictor._cint = None
    b._tick_c = b._estimate_c = b._sensors_c = None
    return a, b


def state(lvl):
    """What a tick may change, as exact bits."""
    wd, pred, de = lvl.watchdog, lvl.predictor, lvl.depth_est
    return float_bytes((
        (wd.nav_stamp, wd.nav_wall, wd.sensors_wall, wd.wall_fault, wd.frozen, wd._same, wd._last_gyro),
        (lvl._gyro_ok, lvl._ctrl, lvl._v_vert, lvl._volts, lvl._holding, lvl._depth, lvl._psi, lvl._r,
         lvl._last_t, lvl.fault, lvl.mode),
        (de.t, de.d, de.w), (pred.fixes, len(pred._hist), list(pred._hist[-1]) if pred._hist else None)))


def counted(lvl):
    n = [0, 0]
    fn = lvl._sensors_c

    def call(*args):
        out = fn(*args)
        n[out is None] += 1
        return out
    lvl._sensors_c = call
    return n


def do(lvl, name, msg):
    try:
        return float_bytes(getattr(lvl, name)(dict(msg) if isinstance(msg, dict) else msg))
    except ExecutionInputError as exc:
        return ("error", exc.field, str(exc))


def test_whole_random_runs_are_the_python_ones():
    """3 000 ticks of random faults, gaps and retries: each reply and the
    state after it the same; most ticks taken by the compiled call."""
    a, b = pair()
    n = counted(a)
    rng = random.Random(17)
    t, psi, r, frozen_run, gap = 0.0, 0.2, 0.0, 0, 0
    mode, com = "hold", (1.0, -0.5, 0.4)
    seen = {"frozen": 0, "timeout": 0}
    for k in range(3000):
        t = round(t + 0.1, 10)
        if frozen_run > 0:               # the same gyro reading, tick after tick
            frozen_run -= 1
        else:
            psi += rng.uniform(-0.03, 0.03)
            r = rng.uniform(-0.05, 0.05)
            if rng.random() < 0.01:
                frozen_run = rng.choice([5, 15])
        s = sensors(t, psi, r, 0.4 + rng.uniform(-0.05, 0.05), k)
        u = rng.random()
        if u < 0.01:
            s["psi"] = math.nan
        elif u < 0.02:
            s["depth"] = math.inf
        elif u < 0.025:
            s["r"] = 1                   # an int: the field-by-field path
        elif u < 0.03:
            del s["depth"]
        assert do(a, "on_sensors", s) == do(b, "on_sensors", s), k
        assert state(a) == state(b), k
        seen["frozen"] += a.watchdog.frozen
        seen["timeout"] += "nav: none" in a.fault
        if rng.random() < 0.03:          # a retry, and an earlier time
            assert do(a, "on_sensors", s) == do(b, "on_sensors", s)
            early = dict(s, t=t - 0.05)
            assert do(a, "on_sensors", early) == do(b, "on_sensors", early)
            assert state(a) == state(b), k
        if rng.random() < 0.02:
            mode = rng.choice(["hold", "hold", "depth", "off"])   # off also clears a frozen gyro
        if rng.random() < 0.02:
            com = (rng.uniform(-2, 2), rng.uniform(-2, 2), rng.uniform(-3, 3))
        if gap > 0:                      # no nav for a while: the nav timeout
            gap -= 1
            continue
        if rng.random() < 0.005:
            gap = 15
        fix = None
        if k % 11 == 5:
            e = a.estimate()
            fix = (t - rng.choice([0.0, 0.3, 1.5]), e["X_hat"] + rng.gauss(0, 0.05),
                   e["Y_hat"] + rng.gauss(0, 0.05), 1e-3)
        m = nav(t, mode, com, fix)
        assert do(a, "on_nav", m) == do(b, "on_nav", m), k
        assert state(a) == state(b), k
    assert n[0] > 1500 and n[1] > 300, n
    assert seen["frozen"] > 0 and seen["timeout"] > 0, seen


def snapshot(lvl):
    wd, pred, de = lvl.watchdog, lvl.predictor, lvl.depth_est
    return [dict(vars(o)) for o in (lvl, wd, de)] + [dict(vars(pred)), list(pred._hist)]


def same_objects(x, y):
    return len(x) == len(y) and all(
        (a.keys() == b.keys() and all(a[k] is b[k] for k in a)) if isinstance(a, dict) else
        (len(a) == len(b) and all(p is q for p, q in zip(a, b))) for a, b in zip(x, y))


def ready():
    """A level past its first tick, holding, the compiled call taking its ticks."""
    lvl = ExecutionLevel(P, clock=lambda: 0.0)
    for k in range(1, 30):
        lvl.on_nav(nav(0.1 * k, fix=(0.1 * k, 1.0, -0.5, 1e-3) if k == 3 else None), reply=False)
        lvl.on_sensors(sensors(0.1 * k, 0.3, 0.01, 0.4, k))
    return lvl


@pytest.mark.parametrize("case", ["list", "missing", "int", "nan_psi", "inf_r", "nan_depth", "retry",
                                  "earlier", "first", "realtime", "frozen", "timeout", "pending",
                                  "engage", "no_tick", "declining_tick"])
def test_what_it_does_not_take_is_declined_before_anything_changes(case):
    lvl = ready()
    t = round(lvl._last_t + 0.1, 10)
    msg = sensors(t, 0.3, 0.01, 0.4)
    if case == "list":
        msg = [msg]
    elif case == "missing":
        del msg["psi"]
    elif case == "int":
        msg["depth"] = 0
    elif case == "nan_psi":
        msg["psi"] = math.nan
    elif case == "inf_r":
        msg["r"] = -math.inf
    elif case == "nan_depth":
        msg["depth"] = math.nan
    elif case == "retry":
        msg["t"] = lvl._last_t
    elif case == "earlier":
        msg["t"] = lvl._last_t - 0.01
    elif case == "first":
        lvl.watchdog.nav_stamp = None
    elif case == "realtime":
        lvl.watchdog.realtime = True
    elif case == "frozen":
        lvl.watchdog.frozen = True
    elif case == "timeout":
        msg["t"] = t + 5.0
    elif case == "pending":
        lvl.predictor.add_fix(t + 0.05, 1.0, -0.5, 1e-3)
    elif case == "engage":
        lvl.predictor._engage = True
    elif case == "no_tick":
        lvl._tick_c = None
    elif case == "declining_tick":
        lvl._tick_c = lambda *args: None
    before = snapshot(lvl)
    wd, pred, de = lvl.watchdog, lvl.predictor, lvl.depth_est
    out = lvl._sensors_c(msg, lvl._tick_c, lvl.clock, wd, lvl, lvl._last_t, lvl._ctrl, lvl._alpha_psi,
                         wd.realtime, wd.nav_stamp, wd.frozen, wd._same, wd._last_gyro, pred._pending,
                         pred._engage, pred._cint, pred._cstate, pred._hist, lvl.mode, pred.fixes,
                         lvl._holding, lvl._volts, lvl._v_vert, de.t, de.d, de.w, lvl.depth_com, lvl.z_com,
                         lvl.zdot_com, lvl.zddot_com)
    assert out is None
    assert same_objects(snapshot(lvl), before)


def test_a_gyro_about_to_freeze_is_declined():
    """The tick that would make the watchdog's count reach gyro_frozen_ticks is
    the Python lines' (a fault), the ticks before it the compiled call's."""
    a, b = pair()
    n = counted(a)
    for lvl in (a, b):
        lvl.on_nav(nav(0.1, com=(1.0, -0.5, 2.5), fix=(0.1, 0.0, 0.0, 1e-3)), reply=False)
    for k in range(1, P.gyro_frozen_ticks + 6):
        t = round(0.1 * (k + 1), 10)
        for lvl in (a, b):
            lvl.on_nav(nav(t, com=(1.0, -0.5, 2.5)), reply=False)
        assert do(a, "on_sensors", sensors(t, 0.3, 0.01, 0.4)) == do(b, "on_sensors", sensors(t, 0.3, 0.01, 0.4))
        assert state(a) == state(b), k
    assert a.watchdog.frozen and a.fault.startswith("gyro: frozen")
    assert n[0] >= P.gyro_frozen_ticks - 1 and n[1] >= 1, n


def test_a_tick_that_raises_leaves_the_python_lines_state():
    a, b = pair()
    for lvl in (a, b):
        for k in range(1, 6):
            lvl.on_nav(nav(0.1 * k), reply=False)
            lvl.on_sensors(sensors(0.1 * k, 0.3, 0.01 * k, 0.4))

    def boom(*args):
        raise RuntimeError("tick")
    a._tick_c = boom
    b._tick_c = boom
    b.predictor._cint = a.predictor._cint      # so that the Python lines call it too
    for lvl in (a, b):
        lvl.on_nav(nav(0.6), reply=False)
        with pytest.raises(RuntimeError, match="tick"):
            lvl.on_sensors(sensors(0.6, 0.31, 0.02, 0.41))
    assert state(a) == state(b)
    assert a.watchdog.sensors_wall == 0.0 and a._gyro_ok == (0.31, 0.02)


def test_no_reference_is_left_behind():
    lvl = ready()
    k = [lvl._last_t]

    def run(n):
        for _ in range(n):
            k[0] = round(k[0] + 0.1, 10)
            lvl.on_nav(nav(k[0]), reply=False)
            lvl.on_sensors(sensors(k[0], 0.3 + 1e-3 * (k[0] % 7), 0.01, 0.4))
    assert_no_objects_left(run, 3000, warm_up=3000)
    # declined calls and a tick that raises leave nothing either
    good = lvl._tick_c

    def boom(*args):
        raise RuntimeError("tick")

    def odd(n):
        for i in range(n):
            k[0] = round(k[0] + 0.1, 10)
            lvl.on_nav(nav(k[0]), reply=False)
            lvl._tick_c = boom if i % 2 else good
            try:
                lvl.on_sensors(sensors(k[0], 0.3, 0.01, 0.4))
            except RuntimeError:
                pass
            lvl._tick_c = good
            try:                         # earlier: declined, then refused by the Python lines
                lvl.on_sensors(sensors(k[0] - 0.05, 0.3, 0.01, 0.4))
            except ExecutionInputError:
                pass
            lvl.on_sensors(sensors(k[0], 0.3, 0.01, 0.4))              # the tick, after the raise
    assert_no_objects_left(odd, 2000, warm_up=1000)


@pytest.mark.process
def test_the_switch_leaves_the_python_lines():
    code = ("from execution.level import ExecutionLevel; from execution.params import load_params;"
            "print(ExecutionLevel(load_params())._sensors_c is None)")
    env = dict(os.environ, PYTHONPATH=ROOT, PHOENIX_EXEC_COMPILED="0")
    off = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                         timeout=120, cwd=ROOT)
    assert off.returncode == 0 and off.stdout.split() == ["True"], off.stderr


def test_a_key_whose_comparison_changes_the_message_leaves_the_values_read():
    """A message key that compares as Python code (its hash that of "psi")
    and deletes the message's t while the later fields are looked up: the
    time read is still the message's (the Python lines hold what they got),
    not whatever float took the freed one's place."""
    a, b = pair()
    for lvl in (a, b):
        for k in range(1, 6):
            lvl.on_nav(nav(0.1 * k), reply=False)
            lvl.on_sensors(sensors(0.1 * k, 0.3, 0.01 * k, 0.4))
        lvl.on_nav(nav(0.6), reply=False)
    def message():
        return meddled_message("psi", "t", "depth", type="sensors", seq=2, tick=6, t=float("0.6"),
                               psi=0.31, r=0.02, depth=0.41)

    out = [lvl.on_sensors(message()) for lvl in (a, b)]
    assert float_bytes(out[0]) == float_bytes(out[1])
    assert state(a) == state(b)
    assert a._last_t == 0.6
