"""The fix tick's on_estimate compiled (tactical/_tact.c ``estimate`` on a
tick whose sonar made a fix: the fix taken and, in "hold", its "fix" event
made by ``TacticalNavigator._event``, called back) against the Python
reference (``_on_estimate_python``): the same result bits, exceptions and
whole navigator state; the ticks it declines (a track started again after
a loss, a fix that is not a tuple in "hold", a candidate) go to the Python
lines; no objects left behind; a five_pose played back answers its fix
ticks compiled with the same logs."""

from __future__ import annotations

import copy
import math
import os
import random

import pytest

from compiled_helpers import assert_no_objects_left
from tactical import navigator
from tactical.navigator import TacticalNavigator
from tactical.params import TacticalParams
from tactical.sonar_manager import SonarManager
from tests.test_tactical_compiled import nav_state, outcome, python_paths, twin_navigators

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _est(rng, t, X, Y, psi, fixes=None):
    """An estimate; ``fixes`` None: 0 now and then (in "gyro" tracking the
    compiled tick then declines: the last fix's position is the Python code's)."""
    return {"t": t, "X_hat": X, "Y_hat": Y, "u_hat": rng.uniform(-0.1, 0.1), "v_hat": rng.uniform(-0.05, 0.05),
            "psi": psi, "r": rng.uniform(-0.1, 0.1), "depth": 0.4,
            "fixes": rng.choice([0, 3, 7.0]) if fixes is None else fixes, "fault": ""}


def _give_fix(nv, fix, t, new_track, lost, shape):
    """What TacticalNavigator._nav_reply leaves for on_estimate on a fix tick."""
    nv._fixes.append(fix)
    del nv._fixes[:-2]
    nv.manager.on_fix(t)
    nv._last_fix_t = fix[0]
    nv._moved_m = 0.0
    nv._tick_new_track = new_track
    nv._lost = lost
    nv._tick_fix = shape(fix)


@pytest.mark.parametrize("variant", ["default", "paper"])
def test_fix_ticks_give_the_same_bits_on_both_paths(variant):
    """Random runs of two navigators, one on the compiled paths and one on
    the Python references, in "hold" and "sweep" (a target found or not),
    with a fix on some ticks (a new track or not, after a loss or not, as a
    tuple, a list or a short tuple): every result, exception, log line and
    the whole state the same after every call; fix ticks answered by the
    compiled tick with their event, and declined where they must be."""
    p = {"default": TacticalParams(), "paper": TacticalParams(sector_tracking="paper", guidance="step")}[variant]
    rng = random.Random(f"fix-estimate-{variant}")
    ways = {"compiled_fix": 0, "compiled_event": 0, "declined_fix": 0}
    saved = navigator._estimate_c

    def counted(nav, est, period):
        had_fix = nav._tick_fix is not None
        out = saved(nav, est, period)
        if had_fix:
            ways["declined_fix" if out is None else "compiled_fix"] += 1
            if out is not None and out[1]:
                ways["compiled_event"] += 1
        return out
    try:
        for _run in range(6):
            nav_c, nav_p, logs_c, logs_p = twin_navigators(p)
            action = rng.choice(["hold", "hold", "sweep"])
            X, Y, psi, t = rng.uniform(-2, 2), rng.uniform(-2, 2), rng.uniform(-3, 3), 0.0
            d = {"action": action, "X_com": X, "Y_com": Y, "psi_com": psi, "depth_com": 0.4, "wake_at": -1.0,
                 "phase": "p"}
            found = rng.random() < 0.7
            for nv in (nav_c, nav_p):
                nv.on_directive(dict(d))
                nv._target_found_sent = found
            for k in range(300):
                t = round(t + 0.1, 10)
                msg = {"t": t, "ping_t": [t], "ping_bearing": [rng.uniform(-3.1, 3.1)],
                       "ping_range": [rng.choice([0.0, rng.uniform(0.3, 3.0)])], "ping_psi": [psi]}
                navigator._estimate_c = saved
                got_c = outcome(nav_c.on_sonar, copy.deepcopy(msg))
                with python_paths():
                    got_p = outcome(nav_p.on_sonar, copy.deepcopy(msg))
                assert got_c == got_p, (k, "sonar")
                if k % 7 == 3:
                    fix = (t - rng.choice([0.0, 0.2, 0.8]), X + rng.gauss(0, 0.02), Y + rng.gauss(0, 0.02),
                           rng.uniform(-3.1, 3.1), rng.choice([1e-3, 4e-4]))
                    new_track, lost = rng.random() < 0.3, rng.random() < 0.3
                    shape = rng.choice([tuple, tuple, tuple, list, lambda f: f[:4], lambda f: f[:3]])
                    for nv in (nav_c, nav_p):
                        _give_fix(nv, fix, t, new_track, lost, shape)
                X += rng.uniform(-0.02, 0.02)
                Y += rng.uniform(-0.02, 0.02)
                est = _est(rng, t - rng.choice([0.0, 0.1]), X, Y, psi)
                navigator._estimate_c = counted
                got_c = outcome(nav_c.on_estimate, copy.deepcopy(est))
                navigator._estimate_c = saved
                with python_paths():
                    got_p = outcome(nav_p.on_estimate, copy.deepcopy(est))
                assert got_c == got_p, (k, "estimate", est)
                assert nav_state(nav_c) == nav_state(nav_p), (k, "estimate")
                for nv in (nav_c, nav_p):
                    nv.losses, nv.plans = [], []
            assert logs_c == logs_p
            assert nav_c.counters == nav_p.counters
    finally:
        navigator._estimate_c = saved
    assert ways["compiled_fix"] > 80 and ways["compiled_event"] > 40 and ways["declined_fix"] > 20, ways


def _hold_nav():
    nav = TacticalNavigator(log=lambda _line: None)
    nav.on_directive({"action": "hold", "X_com": 0.5, "Y_com": -0.5, "psi_com": 0.2, "depth_com": 0.4,
                      "wake_at": -1.0, "phase": "p"})
    return nav


def test_a_fix_tick_in_hold_is_answered_compiled_with_its_event():
    nav_c, nav_p = _hold_nav(), None
    with python_paths():
        nav_p = _hold_nav()
        nav_p.manager = SonarManager(nav_p.p)
    outs = []
    for nv, paths in ((nav_c, False), (nav_p, True)):
        nv.on_estimate(_est(random.Random(1), 0.1, 0.5, -0.5, 0.2))       # the "started" event
        _give_fix(nv, (0.15, 0.51, -0.49, 0.21, 1e-3), 0.2, False, False, tuple)
        est = _est(random.Random(3), 0.2, 0.5, -0.5, 0.2)
        if paths:
            with python_paths():
                outs.append(nv.on_estimate(est))
        else:
            direct = navigator._estimate_c(nv, est, navigator.PING_PERIOD_S)
            outs.append(direct)
    assert outs[0] is not None                       # not declined
    assert outcome(lambda: outs[0]) == outcome(lambda: outs[1])
    (_head, events) = outs[0]
    assert [e["kind"] for e in events] == ["fix"] and events[0]["t"] == 0.15 and events[0]["psi"] == 0.21
    assert nav_c._tick_fix is None and nav_state(nav_c) == nav_state(nav_p)


def test_the_declines_leave_the_navigator_as_it_was():
    """A track started again after a loss (the "reacquired" event), a fix
    in "hold" that is not a tuple of at least four, a candidate: None, and
    nothing changed."""
    for case in ("reacquired", "list", "short", "candidate"):
        nav = _hold_nav()
        nav.on_estimate(_est(random.Random(1), 0.1, 0.5, -0.5, 0.2))
        fix = (0.15, 0.51, -0.49, 0.21, 1e-3)
        _give_fix(nav, fix, 0.2, case == "reacquired", case == "reacquired",
                  {"list": list, "short": lambda f: f[:3]}.get(case, tuple))
        if case == "candidate":
            nav._cand = {"t0": 0.1, "X": 0.5, "Y": -0.5}
        before = nav_state(nav)
        assert navigator._estimate_c(nav, _est(random.Random(2), 0.2, 0.5, -0.5, 0.2),
                                     navigator.PING_PERIOD_S) is None, case
        assert nav_state(nav) == before, case


def test_an_event_that_raises_is_raised_as_the_python_code_raises_it():
    """_event raising (a fix list whose last entry is too short) raises the
    same error from both paths, with the same state left."""
    navs = []
    for paths in (False, True):
        with python_paths() if paths else _nothing():
            nav = _hold_nav()
            if paths:
                nav.manager = SonarManager(nav.p)
            nav.on_estimate(_est(random.Random(1), 0.1, 0.5, -0.5, 0.2))
            _give_fix(nav, (0.15, 0.51, -0.49, 0.21, 1e-3), 0.2, False, False, tuple)
            nav._fixes[-1] = (0.15,)
            navs.append((nav, outcome(nav.on_estimate, _est(random.Random(2), 0.2, 0.5, -0.5, 0.2))))
    assert navs[0][1][0] == "raised" and navs[0][1] == navs[1][1]
    assert nav_state(navs[0][0]) == nav_state(navs[1][0])


class _nothing:
    def __enter__(self):
        return None

    def __exit__(self, *exc):
        return False


def test_fix_ticks_leave_no_objects_behind():
    nav = _hold_nav()
    nav.on_estimate(_est(random.Random(1), 0.1, 0.5, -0.5, 0.2))
    rng = random.Random(5)
    clock = [0.2]

    def run(n):
        for _ in range(n):
            t = clock[0] = round(clock[0] + 0.1, 10)
            _give_fix(nav, (t - 0.1, 0.5, -0.5, 0.2, 1e-3), t, False, False, tuple)
            nav._last_feasible_t = t                 # the sonar is heard: no silence fault
            out = navigator._estimate_c(nav, _est(rng, t, 0.5, -0.5, 0.2, 3), navigator.PING_PERIOD_S)
            assert out is not None and len(out[1]) == 1
            nav.losses, nav.plans = [], []
    assert_no_objects_left(run, 20000)


@pytest.mark.process
def test_a_played_back_five_pose_answers_its_fix_ticks_compiled(tmp_path):
    """engine.scripted's five_pose (paper_tank, seed 1): the fix ticks'
    on_estimate answered by the compiled tick, and the logs the same bytes
    as with the compiled on_estimate off (the Python lines on every tick)."""
    import subprocess
    import sys
    code = ("import json, sys; from tactical import navigator; from engine import scripted\n"
            "saved = navigator._estimate_c; n = {'fix': 0, 'compiled': 0}\n"
            "def counted(nav, est, period):\n"
            "    f = nav._tick_fix is not None; out = saved(nav, est, period)\n"
            "    n['fix'] += f; n['compiled'] += f and out is not None; return out\n"
            "navigator._estimate_c = counted if sys.argv[1] == 'on' else None\n"
            "r = scripted.run('tests/data/five_pose_seed1_directives.json', sys.argv[2])\n"
            "print(json.dumps([r, n]))\n")
    got = {}
    for way in ("on", "off"):
        out = subprocess.run([sys.executable, "-c", code, way, str(tmp_path / way)], capture_output=True,
                             text=True, timeout=300, cwd=ROOT, env=dict(os.environ, PYTHONPATH=ROOT))
        assert out.returncode == 0, out.stderr[-2000:]
        import json
        got[way] = json.loads(out.stdout.strip().splitlines()[-1])
    assert got["on"][0] == got["off"][0] and got["on"][0]["ticks"] == 1792
    n = got["on"][1]
    # the first fix comes in the sweep and finds the target (its
    # target_found event: the Python code); the other 40 in "hold"
    assert n["fix"] == 41 and n["compiled"] == 40, n


@pytest.mark.parametrize("variant", ["default", "single", "paper"])
def test_fix_ticks_of_the_sonar_give_the_same_bits_on_both_paths(variant):
    """The fix's part of on_sonar (_tact.c sonar taking the tick's fix, as
    _nav_reply does): random pings in "hold" and "sweep", and a fix made
    from some of the segments that close (a tuple, a list, a short tuple;
    with a candidate or not, confirmations asked or not): every result,
    exception, log line and the whole state the same on the compiled and
    the Python paths, after every call; most fixes taken by the compiled
    reply, the others by _nav_reply."""
    p = {"default": TacticalParams(), "single": TacticalParams(confirm_detections=1),
         "paper": TacticalParams(sector_tracking="paper", guidance="step")}[variant]
    rng = random.Random(f"fix-sonar-{variant}")
    orig_seg, orig_reply = TacticalNavigator._on_segment, TacticalNavigator._nav_reply
    made = {"fixes": 0, "python_reply": 0}

    def on_segment(self, seg):
        orig_seg(self, seg)
        T = seg.pings[0][0] if seg.pings else self.t
        k = int(round(T * 10))
        if k % 3 == 0:
            fix = (T, 0.3 + 0.01 * (k % 7), -0.2, 0.1 * (k % 5), 1e-3 * (1 + k % 2))
            self._tick_fix = [tuple, tuple, tuple, tuple, list, lambda f: f[:4]][(k // 3) % 6](fix)
            if self is navs[0]:
                made["fixes"] += 1

    def nav_reply(self, t):
        if self is navs[0] and self._tick_fix is not None:
            made["python_reply"] += 1
        return orig_reply(self, t)
    TacticalNavigator._on_segment, TacticalNavigator._nav_reply = on_segment, nav_reply
    try:
        for _run in range(4):
            nav_c, nav_p, logs_c, logs_p = twin_navigators(p)
            navs = (nav_c, nav_p)
            action = rng.choice(["hold", "hold", "sweep"])
            X, Y, psi, t = rng.uniform(-2, 2), rng.uniform(-2, 2), rng.uniform(-3, 3), 0.0
            d = {"action": action, "X_com": X, "Y_com": Y, "psi_com": psi, "depth_com": 0.4, "wake_at": -1.0,
                 "phase": "p"}
            for nv in navs:
                nv.on_directive(dict(d))
            for k in range(400):
                t = round(t + 0.1, 10)
                n = rng.choice([1, 1, 2])
                pings = [(t - 0.05 * (n - 1 - j), rng.choice([rng.uniform(-3.1, 3.1), 0.0, math.pi]),
                          rng.choice([0.0, rng.uniform(0.3, 3.0), rng.uniform(1.0, 1.1)]), psi) for j in range(n)]
                msg = {"t": t, "ping_t": [q[0] for q in pings], "ping_bearing": [q[1] for q in pings],
                       "ping_range": [q[2] for q in pings], "ping_psi": [q[3] for q in pings]}
                if rng.random() < 0.05:
                    cand = None if rng.random() < 0.5 else {"t0": t, "X": X, "Y": Y, "n": 1}
                    for nv in navs:
                        nv._cand = copy.deepcopy(cand)
                got_c = outcome(nav_c.on_sonar, copy.deepcopy(msg))
                with python_paths():
                    got_p = outcome(nav_p.on_sonar, copy.deepcopy(msg))
                assert got_c == got_p, (k, "sonar")
                assert nav_state(nav_c) == nav_state(nav_p), (k, "sonar")
                est = _est(rng, t, X, Y, psi)
                got_c = outcome(nav_c.on_estimate, copy.deepcopy(est))
                with python_paths():
                    got_p = outcome(nav_p.on_estimate, copy.deepcopy(est))
                assert got_c == got_p, (k, "estimate")
                assert nav_state(nav_c) == nav_state(nav_p), (k, "estimate")
                for nv in navs:
                    nv.losses, nv.plans = [], []
            assert logs_c == logs_p
            assert nav_c.counters == nav_p.counters
    finally:
        TacticalNavigator._on_segment, TacticalNavigator._nav_reply = orig_seg, orig_reply
    assert made["fixes"] > 60 and 10 < made["python_reply"] < made["fixes"] * 0.7, made


class _OneSegmentEachPing:
    """A segmenter whose every ping closes a segment (for the leak check)."""
    initialised = True

    def add(self, t, b, r, psi):
        return self

    def end_pass(self):
        return None


def test_fix_ticks_of_the_sonar_leave_no_objects_behind():
    nav = _hold_nav()
    nav.on_estimate(_est(random.Random(1), 0.1, 0.5, -0.5, 0.2, 3))
    nav.seg = _OneSegmentEachPing()
    orig = TacticalNavigator._on_segment

    def on_segment(self, seg):
        self._tick_fix = (self.t - 0.1, 0.5, -0.5, 0.2, 1e-3)
    clock = [0.2]
    compiled_replies = [0]
    b = nav.p.init_bearing_rad               # a ping the head's first mode takes

    def run(n):
        for _ in range(n):
            t = clock[0] = round(clock[0] + 0.1, 10)
            msg = {"t": t, "ping_t": [t], "ping_bearing": [b], "ping_range": [1.0], "ping_psi": [0.2]}
            out = navigator._sonar_c(nav, msg)
            assert out is not None and out["fix"] is True
            compiled_replies[0] += 1
            del nav._fixes[:]
    def no_python_reply(self, t):
        raise AssertionError("the fix went to _nav_reply")
    orig_reply = TacticalNavigator._nav_reply
    TacticalNavigator._on_segment, TacticalNavigator._nav_reply = on_segment, no_python_reply
    try:
        nav.manager.on_fix(0.1)              # tracking: the fix is taken at once
        assert_no_objects_left(run, 20000)
    finally:
        TacticalNavigator._on_segment, TacticalNavigator._nav_reply = orig, orig_reply
    assert nav.counters["fixes"] == compiled_replies[0]



_armed = {"hook": None}


class _HookedParams(TacticalParams):
    """Parameters whose confirm_detections, read while the hook is armed,
    runs Python code first (as a subclass's property could)."""

    def __getattribute__(self, name):
        hook = _armed["hook"]
        if name == "confirm_detections" and hook is not None:
            hook(name)
        return object.__getattribute__(self, name)


def _sonar_fix_tick_on_both_paths(hook_for):
    """One fix tick of the sonar in "hold" (the manager tracking) on a
    compiled and a Python navigator, with _HookedParams' hook armed while
    they take it: the two outcomes, the two states and the Python reply."""
    p = _HookedParams()
    nav_c, nav_p, _logs_c, _logs_p = twin_navigators(p)
    navs = (nav_c, nav_p)
    orig = TacticalNavigator._on_segment

    def on_segment(self, seg):
        # a fix only the dict's entry references
        self._tick_fix = tuple([round(self.t - 0.1, 10), 0.5, -0.5, 0.2, 1e-3])
    b = p.init_bearing_rad
    msg = {"t": 0.2, "ping_t": [0.2], "ping_bearing": [b], "ping_range": [1.0], "ping_psi": [0.2]}
    outs, replies = [], []
    seg_of = {}
    for nv, paths in ((nav_c, False), (nav_p, True)):
        with python_paths() if paths else _nothing():
            nv.on_directive({"action": "hold", "X_com": 0.5, "Y_com": -0.5, "psi_com": 0.2, "depth_com": 0.4,
                             "wake_at": -1.0, "phase": "p"})
            nv.on_estimate(_est(random.Random(1), 0.1, 0.5, -0.5, 0.2, 3))
        seg_of[nv] = nv.seg
        nv.seg = _OneSegmentEachPing()
        nv.manager.on_fix(0.1)
        nv._tick_new_track = True
    TacticalNavigator._on_segment = on_segment
    try:
        for nv, paths in ((nav_c, False), (nav_p, True)):
            _armed["hook"] = hook_for(nv)
            try:
                with python_paths() if paths else _nothing():
                    outs.append(outcome(lambda nv=nv: replies.append(nv.on_sonar(copy.deepcopy(msg))) or replies[-1]))
            finally:
                _armed["hook"] = None
    finally:
        TacticalNavigator._on_segment = orig
    for nv in navs:
        nv.seg = seg_of[nv]                  # nav_state reads the real one's fields
    return outs, (nav_state(nav_c), nav_state(nav_p)), replies


def test_a_fix_replaced_while_the_reply_reads_the_parameters_is_the_one_taken():
    """The sonar's compiled reply reads p.confirm_detections (Python code
    can run there) after it took the tick's fix: the fix it takes and puts
    in the message is the one the Python code took, not what the dict holds
    after (the fix is held across the read)."""
    def hook_for(nv):
        def hook(_name):
            nv._tick_fix = None              # the fix read first is released...
            nv._tick_fix = tuple([9.0, 9.0, 9.0, 9.0, 9.0])       # ...and another made
        return hook
    outs, states, replies = _sonar_fix_tick_on_both_paths(hook_for)
    assert outs[1][0] == "ok" and replies[-1]["fix"] is True and replies[-1]["fix_t"] == 0.1
    assert outs[0] == outs[1]
    assert states[0] == states[1]


def test_parameters_that_raise_in_the_reply_leave_the_python_codes_state():
    """p.confirm_detections raising in the sonar's reply: the same error,
    and the state the Python code leaves (its _tick_new_track already
    False)."""
    def hook_for(_nv):
        def hook(_name):
            raise RuntimeError("confirm_detections")
        return hook
    outs, states, _replies = _sonar_fix_tick_on_both_paths(hook_for)
    assert outs[1][0] == "raised" and outs[0] == outs[1]
    assert states[0] == states[1]


class _EventMovesOn(TacticalNavigator):
    """A navigator whose _event changes what on_estimate reads after it."""

    def _event(self, kind, t, detail="", psi=None):
        self._moved_m += 1.0
        return super()._event(kind, t, detail, psi)


def test_an_overridden_event_is_called_where_the_python_code_calls_it():
    """In "hold" the fix's event is made by the navigator's _event; one
    overridden by a subclass, or set on the instance, may change what
    on_estimate reads after it (here the distance moved, hence the
    uncertainty): the compiled tick declines it, and the Python code gives
    the same result and state on both paths."""
    def on_instance(nv):
        def event(kind, t, detail="", psi=None):
            nv._moved_m += 1.0
            return TacticalNavigator._event(nv, kind, t, detail, psi)
        nv._event = event
    for cls, patch in ((_EventMovesOn, None), (TacticalNavigator, on_instance)):
        runs = []
        for paths in (False, True):
            with python_paths() if paths else _nothing():
                nv = cls(log=lambda _line: None)
                if paths:
                    nv.manager = SonarManager(nv.p)
                nv.on_directive({"action": "hold", "X_com": 0.5, "Y_com": -0.5, "psi_com": 0.2, "depth_com": 0.4,
                                 "wake_at": -1.0, "phase": "p"})
                nv.on_estimate(_est(random.Random(1), 0.1, 0.5, -0.5, 0.2, 3))
                _give_fix(nv, (0.15, 0.51, -0.49, 0.21, 1e-3), 0.2, False, False, tuple)
                nv.t = 0.2
                if patch is not None:
                    patch(nv)
                est = _est(random.Random(3), 0.2, 0.5, -0.5, 0.2, 3)
                if not paths:
                    assert navigator._estimate_c(nv, copy.deepcopy(est), navigator.PING_PERIOD_S) is None, cls
                runs.append((outcome(nv.on_estimate, est), nv))
        assert runs[0][0] == runs[1][0], cls
        for _out, nv in runs:
            vars(nv).pop("_event", None)
        assert nav_state(runs[0][1]) == nav_state(runs[1][1]), cls
