"""Review findings in the compiled twins (tactical/_tact.c, bridge/_zmqio.c,
sim/_world.c): each test fails on the code before its fix
(docs/PERFORMANCE.md 15.review). States the Python code never makes
itself (a navigator attribute of another type, a callback that changes the
message being read) must give the Python reference's outcome, or a clear
error: never the tick taken twice, never a crash."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import pytest

from tactical import compiled
from tactical.navigator import TacticalNavigator
from tactical.params import TacticalParams
from tactical.sonar_manager import SonarManager

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

needs_tact = pytest.mark.skipif(not compiled.COMPILED, reason="tactical/_tact.c not built or switched off")


def _child(code: str, **env) -> subprocess.CompletedProcess:
    """Run code in a fresh interpreter (a crash there is a failed test here)."""
    return subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True,
                          timeout=300, cwd=ROOT, env=dict(os.environ, PYTHONPATH=ROOT, PHOENIX_ROOT=ROOT, **env))


def _started(python: bool):
    """A navigator sweeping, with one estimate: the compiled twins on, or
    the Python references (tests/test_tactical_compiled.python_paths)."""
    from tests.test_tactical_compiled import python_paths
    p = TacticalParams()
    logs: list = []
    directive = {"action": "sweep", "X_com": 0.0, "Y_com": 0.0, "psi_com": 0.0, "depth_com": 0.4,
                 "wake_at": -1.0, "phase": "p"}
    est = {"t": 0.1, "X_hat": 0.5, "Y_hat": 0.2, "u_hat": 0.0, "v_hat": 0.0, "psi": 0.0, "r": 0.0,
           "depth": 0.4, "fixes": 0, "fault": ""}
    if python:
        with python_paths():
            nav = TacticalNavigator(p, log=logs.append)
            nav.manager = SonarManager(p)
            nav.on_directive(directive)
            nav.on_estimate(est)
    else:
        nav = TacticalNavigator(p, log=logs.append)
        nav.on_directive(directive)
        nav.on_estimate(est)
    return nav, logs


def _sonar(nav, msg, python: bool):
    from tests.test_tactical_compiled import bits, python_paths
    if python:
        with python_paths():
            return bits(nav.on_sonar(msg))
    return bits(nav.on_sonar(msg))


@needs_tact
def test_a_sonar_tick_is_not_taken_twice_when_the_reply_needs_python():
    """_tact.sonar took the pings, then found _surface_hold not a bool and
    declined: the Python on_sonar took the same pings again (pings counted
    twice, a time_backwards invalid ping logged). Now the Python reply ends
    the tick, as the reference does."""
    got = {}
    for python in (False, True):
        nav, logs = _started(python)
        nav._surface_hold = 0                 # falsy, not a bool: the compiled reply does not take it
        msg = {"t": 0.2, "ping_t": [0.15, 0.2], "ping_bearing": [0.0, 0.0], "ping_range": [1.0, 1.2],
               "ping_psi": [0.0, 0.0]}
        out = _sonar(nav, msg, python)
        got[python] = (out, dict(nav.counters), nav._pings_since_fix, logs)
    assert got[False][1]["pings"] == 2
    assert got[False] == got[True]


@needs_tact
@pytest.mark.process
def test_a_callback_that_empties_the_message_lists_is_an_error_not_a_crash():
    """A segmenter whose add() empties the message's ping lists (Python code
    run by _tact.sonar's callbacks): the old code read the second ping from
    the freed list storage (a crash); now an IndexError, as the Python
    reference's pt[i]."""
    r = _child("""
        from tests.test_c_review import _started
        for python in (False, True):
            nav, _ = _started(python)
            msg = {"t": 0.2, "ping_t": [0.15, 0.2], "ping_bearing": [0.0, 0.0], "ping_range": [1.0, 1.2],
                   "ping_psi": [0.0, 0.0]}
            real = nav.seg
            class Seg:
                def __getattr__(self, name):
                    return getattr(real, name)
                def add(self, *a):
                    for k in ("ping_t", "ping_bearing", "ping_range", "ping_psi"):
                        msg[k].clear()
                    del msg["ping_t"], msg["t"]
                    return real.add(*a)
            nav.seg = Seg()
            from tests.test_c_review import _sonar
            try:
                _sonar(nav, msg, python)
                print("no error")
            except IndexError as exc:
                print("IndexError", exc)
    """)
    assert r.returncode == 0, r.stderr[-2000:]
    assert r.stdout.split("\n")[:2] == ["IndexError list index out of range"] * 2, r.stdout


@needs_tact
def test_a_huge_counter_is_incremented_as_python_does():
    """A counter past 2**63 - 1 (set between the checks and the pings by a
    callback): Python's += 1, not a C overflow."""
    got = {}
    for python in (False, True):
        nav, _ = _started(python)
        real = nav.seg

        class Seg:
            def __getattr__(self, name):
                return getattr(real, name)

            def add(self, *a, _nav=nav, _once=[]):
                if not _once:                 # after the first ping's increment
                    _nav._pings_since_fix = 2 ** 63 - 1
                    _once.append(1)
                return real.add(*a)
        nav.seg = Seg()
        msg = {"t": 0.2, "ping_t": [0.15, 0.2], "ping_bearing": [0.0, 0.0], "ping_range": [1.0, 1.2],
               "ping_psi": [0.0, 0.0]}
        got[python] = (_sonar(nav, msg, python), nav._pings_since_fix)
    assert got[False][1] == 2 ** 63
    assert got[False] == got[True]
