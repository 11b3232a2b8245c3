"""The frames' data-stack chunks kept for reuse (engine/_fused.c ``keep_stack_chunks``,
set by `engine.fused.attach`; ``PHOENIX_STACK_CHUNKS=0``: CPython's own way).

CPython 3.11 maps a 16 KiB chunk when a Python call's frame does not fit in
the current one and unmaps it when the frame at its base returns; a call
that crosses a chunk's end again and again (a tick at that depth) paid an
mmap and a munmap each time. The wrapper of the arena allocator keeps the
freed chunks (up to its limit) for the next ones: here the same calls give
the same results with the chunks reused, every other allocation is the
allocator's as before, and memory does not grow.
"""

from __future__ import annotations

import pytest

from engine import fused

pytestmark = pytest.mark.skipif(not fused.COMPILED, reason=f"engine/_fused.so not built ({fused.COMPILED_REASON})")


def _down(n):
    return _down(n - 1) + 1 if n else 0


def _crossing_depth(_fused) -> int:
    """A recursion depth of `_down` from here whose calls cross a chunk's end."""
    for d in range(1, 5000):
        before = _fused.stack_chunks()
        _down(d)
        after = _fused.stack_chunks()
        if after["made"] + after["reused"] > before["made"] + before["reused"]:
            return d
    raise AssertionError("no depth crossed a chunk")


def _rss_kb() -> int:
    with open("/proc/self/status", encoding="utf-8") as fh:
        return next(int(line.split()[1]) for line in fh if line.startswith("VmRSS:"))


def test_kept_chunks_are_reused_and_calls_give_the_same_results():
    from engine import _fused
    before = _fused.keep_stack_chunks(2)
    try:
        d = _crossing_depth(_fused)
        s0 = _fused.stack_chunks()
        for _ in range(1000):
            assert _down(d) == d and _down(d + 50) == d + 50
        s1 = _fused.stack_chunks()
        assert s1["reused"] - s0["reused"] >= 1000 and s1["made"] == s0["made"]
        assert s1["limit"] == 2 and 1 <= s1["kept"] <= 2
        # limit 0: the kept chunks freed, every crossing the allocator's again
        assert _fused.keep_stack_chunks(0) == 2
        s2 = _fused.stack_chunks()
        assert s2["kept"] == 0 and s2["freed"] >= s1["freed"] + s1["kept"]
        for _ in range(100):
            assert _down(d + 50) == d + 50
        s3 = _fused.stack_chunks()
        assert s3["reused"] == s2["reused"] and s3["made"] >= s2["made"] + 100
    finally:
        _fused.keep_stack_chunks(before)


def test_kept_chunks_do_not_grow_memory_and_bad_limits_are_refused():
    from engine import _fused
    before = _fused.keep_stack_chunks(8)
    try:
        d = _crossing_depth(_fused)
        for _ in range(20_000):
            _down(d)
            _down(3 * d)                # two chunks deep
        rss = _rss_kb()
        for _ in range(100_000):
            _down(d)
            _down(3 * d)
        assert _rss_kb() - rss < 1024
        assert _fused.stack_chunks()["kept"] <= 8
        for bad in (-1, 9, 10 ** 30):
            with pytest.raises((ValueError, OverflowError)):
                _fused.keep_stack_chunks(bad)
        with pytest.raises(TypeError):
            _fused.keep_stack_chunks("2")
        assert _fused.stack_chunks()["limit"] == 8
    finally:
        _fused.keep_stack_chunks(before)


def test_an_engine_with_the_compiled_tick_keeps_chunks(tmp_path):
    """`engine.fused.attach` sets the limit (`STACK_CHUNKS_KEPT`) unless switched off."""
    from engine import _fused
    from engine.inproc import Engine
    from sim.scenario import load_scenario
    from sim.world import World
    eng = Engine(World(load_scenario("paper_tank"), 1), str(tmp_path), heartbeat_s=float("inf"))
    try:
        assert eng.sim.fused is not None
        if fused.STACK_CHUNKS:
            assert _fused.stack_chunks()["limit"] >= fused.STACK_CHUNKS_KEPT
    finally:
        eng.close()
