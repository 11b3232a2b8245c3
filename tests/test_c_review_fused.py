"""Review findings in session 10's compiled code (engine/_fused.c,
bridge/_schemacheck.c, and the compiled twins merged later): each test
fails on the code before its fix (docs/PERFORMANCE.md 16.review). A state
the Python code takes (a navigator's nav of another mapping type, an
on_estimate that gives something else than a pair) must give the Python
reference's outcome, or a clear error: never a crash, never a hang."""

from __future__ import annotations

import collections
import os
import subprocess
import sys
import textwrap

import pytest

from engine import fused
from tactical.navigator import TacticalNavigator
from tests.test_engine_fused import _both, recorder  # noqa: F401  (the fixture)

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

needs_fused = pytest.mark.skipif(not fused.COMPILED, reason=f"engine/_fused.so not built ({fused.COMPILED_REASON})")


def _child(code: str, **env) -> subprocess.CompletedProcess:
    """Run code in a fresh interpreter (a crash there is a failed test here)."""
    return subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True,
                          timeout=300, cwd=ROOT, env=dict(os.environ, PYTHONPATH=ROOT, PHOENIX_ROOT=ROOT, **env))


@needs_fused
@pytest.mark.process
def test_a_tick_not_initialised_raises_instead_of_crashing():
    """Tick.__new__ alone, or a Tick whose __init__ failed half-way, left its
    references NULL and a call dereferenced them (SIGSEGV)."""
    r = _child("""
        from engine import _fused
        t = _fused.Tick.__new__(_fused.Tick)
        try:
            t()
        except TypeError as exc:
            print("raised", exc)
        try:
            _fused.Tick({"ss": 1})          # refs lacks the rest: __init__ fails
        except KeyError as exc:
            print("init refused", exc)
        t2 = _fused.Tick.__new__(_fused.Tick)
        try:
            t2.__init__({"ss": 1})
        except KeyError:
            pass
        try:
            t2()
        except TypeError as exc:
            print("raised again", exc)
    """)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "raised engine._fused.Tick: not initialised" in r.stdout
    assert "init refused" in r.stdout and "raised again" in r.stdout
