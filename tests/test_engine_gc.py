"""The in-process engine's collector settings for its run (`engine.inproc.prepare_gc`).

Run in a child process each, since they change the interpreter's collector:
the set-up is collected and frozen, the young threshold raised (never
lowered), and cyclic garbage made after it is still collected, within the
threshold, so that a long run's memory does not grow with it.
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import pytest

pytestmark = pytest.mark.process         # each case in a child process

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _child(code: str) -> str:
    env = {**os.environ, "PYTHONPATH": ROOT}
    out = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], env=env, cwd=ROOT,
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    return out.stdout


def test_prepare_gc_freezes_the_set_up_and_raises_the_young_threshold():
    out = _child("""
        import gc
        from engine import inproc
        assert gc.get_threshold()[0] == 700, gc.get_threshold()
        older = gc.get_threshold()[1:]
        keep = [[i] for i in range(3000)]              # the set-up's objects
        a = []; a.append(a); del a                     # and a garbage cycle of it
        inproc.prepare_gc()
        assert gc.get_threshold() == (inproc.GC_YOUNG_THRESHOLD, *older), gc.get_threshold()
        assert gc.get_freeze_count() >= 3000
        assert gc.get_count()[0] < 10
        assert len(gc.get_objects()) < 10              # nothing left for a pass to walk
        inproc.prepare_gc(100)                         # never lowered
        assert gc.get_threshold()[0] == inproc.GC_YOUNG_THRESHOLD
        try:
            inproc.prepare_gc(0)
        except ValueError as exc:
            assert "young_threshold" in str(exc)
        else:
            raise AssertionError("prepare_gc(0) accepted")
        print("ok")
    """)
    assert out.strip() == "ok"


def test_garbage_cycles_after_it_are_collected_within_the_threshold():
    """200 000 garbage cycles made one by one (a run's worth and more): the
    young generation never holds more than the threshold, every cycle is
    collected, and the process's tracked objects stay bounded."""
    out = _child("""
        import gc
        from engine import inproc
        inproc.prepare_gc()
        found = [0, 0]
        def cb(phase, info):
            if phase == "stop":
                found[0] += 1
                found[1] += info["collected"]
        gc.callbacks.append(cb)
        most = 0
        for i in range(200_000):
            a = [i]; a.append(a); del a
            if i % 97 == 0:
                most = max(most, gc.get_count()[0], len(gc.get_objects()))
        gc.callbacks.remove(cb)
        print(found[0], found[1], most)
    """)
    passes, collected, most = map(int, out.split())
    assert 200_000 // 5000 - 2 <= passes <= 200_000 // 5000 + 2, passes
    assert collected >= 200_000 - 5000
    assert most <= 5000 + 200           # not the 200 000 made
