"""Review findings in session 12's compiled code (engine/_fused.c's world
loop `Tick.run`, tactical/_xchg.c, bridge/_reqrep.c): each test fails on
the code before its fix (docs/PERFORMANCE.md 18.review). Whatever the
Python reference does with a state it can be given, the compiled path does
too, or declines to it before anything changed, counting nothing."""

from __future__ import annotations

import math

import pytest

from engine import fused

LOOP = getattr(fused, "LOOP_COMPILED", False)
needs_loop = pytest.mark.skipif(not LOOP, reason=f"the world's loop not compiled ({fused.COMPILED_REASON})")

if LOOP:
    from tests.test_fused_loop import TICKS, _loop, quiet_sockets  # noqa: F401 - a fixture


def _ping_without_heading_after(k):
    """setup: tick k's pings get one more whose heading is NaN, so tick k+1
    is the Python path's (the compiled tick declines it, changing nothing;
    `step` drops the ping and counts it), and the ticks after it compiled
    again."""
    def setup(eng):
        w = eng.sim.world
        step = w.step

        def hooked(*args):
            out = step(*args)
            if eng.sim.tick == k:
                out = list(out) + [(out[0][0] if out else 0.0, 0.0, 1.0, math.nan)]
            return out
        w.step = hooked
    return setup


@needs_loop
def test_a_python_tick_after_compiled_ones_in_one_call_is_counted_once(tmp_path, quiet_sockets):
    """`Tick.run` made ticks 0..100 in one call; its call of tick 101
    declined (the Python path's) and counted it in `Tick.counts`, and the
    loop's next turn declined it once more before `step` ran it: the old
    code kept both counts, (fused, python) (299, 2) where the Python loop
    gives (299, 1)."""
    setup = _ping_without_heading_after(100)
    py = _loop(tmp_path, "py", False, setup)
    c = _loop(tmp_path, "c", True, setup)
    assert c[0] == py[0] and c[1] == py[1]
    assert py[1]["tick"] == TICKS and py[1]["dropped"] == 1
    assert c[3].made[0] == 101, c[3].made          # ticks 0..100 in the first call
    assert py[2] == (TICKS - 1, 1)
    assert c[2] == py[2]
    assert sum(c[3].made) + c[2][1] == TICKS
