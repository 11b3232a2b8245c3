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
        msg = {"t": 0.2, "ping_t": [0.15, 0.2], "ping_bearing": [0.1, 0.2], "ping_range": [1.0, 1.2],
               "ping_psi": [0.0, 0.0]}
        out = _sonar(nav, msg, python)
        got[python] = (out, dict(nav.counters), nav._pings_since_fix, logs)
    assert got[False][1]["pings"] == 2
    assert got[False] == got[True]
