"""Review findings in session 12's compiled code (engine/_fused.c's world
loop `Tick.run`, execution/_predictor.c's record pool, tactical/_xchg.c,
bridge/_reqrep.c, tactical/_fit.c's range_var): each test fails on the code before its fix
(docs/PERFORMANCE.md 18.review; the crash in a child process). Whatever the
Python reference does with a state it can be given, the compiled path does
too, or declines to it before anything changed, counting nothing."""

from __future__ import annotations

import json
import math
import os
import struct
import subprocess
import sys
import textwrap

import pytest

from bridge import reqrep
from bridge.service import DEFER, Pending
from engine import fused
from execution import predictor_c
from tactical import compiled as tcompiled
from tactical import service as tservice

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

LOOP = getattr(fused, "LOOP_COMPILED", False)
needs_loop = pytest.mark.skipif(not LOOP, reason=f"the world's loop not compiled ({fused.COMPILED_REASON})")

needs_xchg = pytest.mark.skipif(tservice._xchg is None, reason=f"not compiled: {tservice.XCHG_REASON}")

needs_reqrep = pytest.mark.skipif(reqrep.receive is None, reason=f"not compiled: {reqrep.COMPILED_REASON}")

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


def _child(code: str) -> subprocess.CompletedProcess:
    """Run code in a fresh interpreter (a crash there is a failed test here)."""
    return subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True,
                          timeout=300, cwd=ROOT, env=dict(os.environ, PYTHONPATH=ROOT, PHOENIX_ROOT=ROOT))


@pytest.mark.skipif(getattr(predictor_c, "TRIM", None) is None, reason="execution/_predictor.c's trim not there")
@pytest.mark.process
def test_a_kept_record_emptied_through_the_collector_is_not_written_past_its_end():
    """The history's trim keeps the dropped records for the record step to
    build in (execution/_predictor.c's pool); a kept list is still reachable
    from Python (gc.get_objects()), and one emptied there was taken by the
    step, which wrote its 29 items past the end of the list: SIGSEGV. A
    kept list whose length changed is let go, as one someone holds."""
    out = _child("""
        import gc, sys
        from tests.test_predictor_compiled import pair, VARIANTS
        a, b = pair(VARIANTS["default"])
        t = 0.0
        for k in range(400):               # 40 s: past the 30 s history, so the trims keep records
            t += 0.1
            a.step(t, 0.3, 0.01)
        live = {id(r) for p in (a, b) for r in p._hist}
        n = 0
        for o in gc.get_objects():         # the kept lists: held by the pool alone (+ these three)
            if type(o) is list and len(o) == 29 and sys.getrefcount(o) == 4 and id(o) not in live:
                o.clear()
                n += 1
        for k in range(50):
            t += 0.1
            a.step(t, 0.3, 0.01)
        print(n > 0, len(a._hist[-1]), all(len(r) == 29 for r in a._hist))
    """)
    assert out.returncode == 0, (out.returncode, out.stderr[-2000:])
    assert out.stdout.split() == ["True", "29", "True"], out.stdout


@needs_xchg
def test_the_compiled_directive_calls_the_instances_deliver_with_no_event_waiting():
    """on_directive calls ``self._deliver()`` whether or not an event waits;
    tactical/_xchg.c called it only when one did, so a `_deliver` set on the
    instance (a profiler's, a test's) missed the calls with none: 0 calls
    where the Python method makes 1."""
    from tests.test_reqrep_compiled import DIRECTIVES, _twins
    with open(DIRECTIVES, encoding="utf-8") as fh:
        d = next(x for x in json.load(fh)["directives"] if x["action"] != "end")
    calls = []
    for ts in _twins():                 # the compiled service, then the Python one
        try:
            n = [0]
            inner = ts._deliver

            def hooked(inner=inner, n=n):
                n[0] += 1
                inner()
            ts._deliver = hooked
            assert not ts.events
            r = ts.svc.handlers["directive"]({"type": "directive", "seq": 1, **d},
                                              Pending(None, 1, "directive", 0.0, local=lambda *a: None))
            assert r is DEFER and ts.pending_directive is not None
            calls.append(n[0])
        finally:
            ts.close()
            ts.svc.close()
    assert calls == [1, 1]


@needs_reqrep
@pytest.mark.process
def test_a_request_whose_frames_cannot_be_copied_is_declined_with_no_error_set():
    """receive() copies the frame list into a tuple first; a list of 20
    frames or more is a new allocation (no free list), and when it failed
    the old code declined (NotImplemented) with the MemoryError still set:
    the interpreter's SystemError "returned a result with an exception set".
    Declined, the error cleared, the Python path asks again."""
    testcapi = pytest.importorskip("_testcapi", reason="CPython's _testcapi (its allocation hooks) not installed")
    if not hasattr(testcapi, "set_nomemory"):
        pytest.skip("_testcapi.set_nomemory not there")
    out = _child("""
        import _testcapi
        from bridge import reqrep
        from bridge.schema import SCHEMA, encode
        from bridge.service import Service
        svc = Service("tactical", log=lambda s: None)
        svc.on("contact", lambda m, p: {"type": "ok"})
        msg = {"type": "contact", "seq": 1}
        for name, f in SCHEMA.types["contact"]["fields"].items():
            msg[name] = {"float": 0.0, "int": 0, "bool": False, "string": "",
                         "float_list": []}.get(f["type"], f.get("values", [""])[0])
        frames = [b"peer"] + [b"hop"] * 23 + [b"", encode(msg)]
        _testcapi.set_nomemory(0, 1)          # the call's first allocation fails
        try:
            out = repr(reqrep.receive(svc, frames))
        except BaseException as exc:
            out = type(exc).__name__
        finally:
            _testcapi.remove_mem_hooks()
        print(out, reqrep.receive(svc, frames), svc.handled)
        svc.sock.close(0)
    """)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.split() == ["NotImplemented", "True", "1"], out.stdout


@pytest.mark.skipif(getattr(tcompiled, "range_var", None) is None, reason="tactical/_fit.c's range_var not in use")
def test_the_pooled_range_noise_does_not_wrap_its_sum_of_dofs():
    """range_var summed the dofs in a C long long, each within 2**40 but the
    sum unbounded: 2**23 of them made 2**63, which wrapped negative, and the
    default came back (7.0) where the Python's sum(q) / sum(dof) is
    9.09e-13. A running sum beyond 2**62 declines (Python's ints)."""
    resid = [(1.0, 2 ** 40)] * 2 ** 23
    want = sum(q for q, _ in resid) / sum(d for _, d in resid)     # _range_var_python's lines
    got = tcompiled.range_var(resid, 7.0)
    assert got is NotImplemented or struct.pack("<d", got) == struct.pack("<d", want), (got, want)
    # below the bound the compiled sum still answers, with the same bits
    small = [(0.25, 2 ** 40)] * 2 ** 10 + [(1e-3, -(2 ** 40))] * 3
    want = sum(q for q, _ in small) / sum(d for _, d in small)
    assert struct.pack("<d", tcompiled.range_var(small, 7.0)) == struct.pack("<d", want)
