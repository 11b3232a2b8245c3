"""Review findings in session 13's binary frames of the lockstep ring
(bridge/_oneway.c's rf_* codec and its set-up, bridge/ringframe.py the
reference, bridge/oneway.py): each test fails on the code before its fix.
A compiled path that cannot take what the schema declares keeps the
Python path (JSON frames), as every other compiled path does."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _child(code: str, **env) -> subprocess.CompletedProcess:
    """Run code in a fresh interpreter (the schema is changed there before the
    layouts are derived from it)."""
    return subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True,
                          timeout=300, cwd=ROOT, env=dict(os.environ, PYTHONPATH=ROOT, PHOENIX_ROOT=ROOT, **env))


# A schema that bridge/ringframe.py derives a layout from but bridge/_oneway.c
# has no room for (RF_MAX_ENUM 32 values, RF_MAX_FIELDS 64 fields): before the
# fix init() raised ValueError ("layouts are not bridge.ringframe.LAYOUTS"), so
# that `import bridge.service` failed and no service could start at all.
_BEYOND = {
    "enum": 'SCHEMA.types["head_command"]["fields"]["mode"]["values"] = [f"m{i}" for i in range(40)]',
    "fields": 'SCHEMA.types["sonar"]["fields"].update({f"x{i}": {"type": "float"} for i in range(70)})',
}


def _beyond_the_c_limits(change: str) -> subprocess.CompletedProcess:
    return _child(f"""
        from bridge.schema import SCHEMA
        {change}
        import bridge.service
        from bridge import oneway, ringframe
        print(repr(oneway.FRAMES), repr(oneway.COMPILED_REASON), oneway.FRAMES_REASON)
        # the Python reference still takes the frames of that layout
        m = {{"type": "head_command", "mode": ringframe.LAYOUTS["head_command"][2][0][2][-1], "center": 0.0, "width": 1.0, "step": 0.5, "end": False}}
        assert ringframe.decode(ringframe.encode(m, 3)) == {{**m, "seq": 3}}
        """)


@pytest.mark.process
def test_a_ring_enum_beyond_the_c_limit_keeps_json_frames_and_the_service_starts():
    r = _beyond_the_c_limits(_BEYOND["enum"])
    assert r.returncode == 0, r.stderr[-2000:]
    frames, compiled, reason = r.stdout.split(" ", 2)
    assert frames == "''", r.stdout                     # no binary frames offered: JSON, today's bytes
    assert compiled.startswith("'bridge/_oneway.c"), r.stdout   # the compiled receive and send are kept
    assert "limits" in reason, r.stdout


@pytest.mark.process
def test_a_ring_type_with_more_fields_than_the_c_takes_keeps_json_frames():
    r = _beyond_the_c_limits(_BEYOND["fields"])
    assert r.returncode == 0, r.stderr[-2000:]
    assert r.stdout.startswith("'' 'bridge/_oneway.c") and "limits" in r.stdout, r.stdout


# ---- execution/_predictor.c gate (Predictor._gate) -------------------------

def _gate_pair(p, **kw):
    from execution.predictor import Predictor
    return Predictor(p, **kw), Predictor(p, **kw)


def test_the_compiled_gate_keeps_the_history_when_four_times_the_fixes_overflows():
    """`del cons[:max(0, len(cons) - 4 * p.kf_consistency_fixes)]` with
    Python's ints: a kf_consistency_fixes of 2**62 trims nothing. Not judged
    (scope 'station', no station fix), the gate used to compute
    4 * kf_consistency_fixes in a C long (undefined; it wrapped to 0) and
    dropped the whole consistency history every fix."""
    import dataclasses
    import random

    from execution import predictor_c
    from execution.params import load_params
    if predictor_c.GATE is None:
        pytest.skip("the compiled gate is not in use here")
    from tests.test_gate_compiled import bits, gate_state, random_state
    p = dataclasses.replace(load_params(), kf_consistency_fixes=2 ** 62, kf_consistency_scope="station")
    a, b = _gate_pair(p)
    rng = random.Random(3)
    for k in range(12):
        st = random_state(rng)
        T = 2.0 + k
        got = predictor_c.GATE(a, st, T, st[0] + 0.01, st[1], a._r_used(1e-3), False)
        want = b._gate_python(st, T, st[0] + 0.01, st[1], 1e-3, False)
        assert got is not None and bits(got) == bits(want), k
        assert len(a._cons) == len(b._cons) == k + 1
        assert gate_state(a) == gate_state(b), k


def test_the_compiled_gate_reads_q_f_where_the_line_reads_it():
    """`self._cint.set_q_thrust(self._q_f * self._q_f_scale)` reads self._q_f
    after the innovation's append ran. The gate read _q_f first, borrowed, and
    used it after the append (and math.fsum) had run: Python code there that
    rebinds _q_f freed the float the gate then read (a use after free; the
    density given was not the line's)."""
    import collections
    import random

    from execution import predictor_c
    from execution.params import load_params
    from execution.predictor import Predictor
    if predictor_c.GATE is None:
        pytest.skip("the compiled gate is not in use here")
    from tests.test_gate_compiled import random_state

    def run(compiled):
        q = Predictor(load_params())
        given, cint = [], q._cint

        class Interval:                  # the compiled interval, its density recorded
            def set_q_thrust(self, v):
                given.append(v)
                cint.set_q_thrust(v)

        class Innovations(collections.deque):
            def append(self, z):
                q._q_f = q._q_f * 2.0 + 1e-9      # a new float: the one before is freed
                super().append(z)
        q._cint = Interval()
        q._innov = Innovations(q._innov, maxlen=q._innov.maxlen)
        rng = random.Random(5)
        for k in range(40):
            q.fixes += 1
            st = random_state(rng)
            if compiled:
                assert predictor_c.GATE(q, st, 2.0 + k, st[0] + 0.3, st[1], q._r_used(1e-3), False) is not None
            else:
                q._gate_python(st, 2.0 + k, st[0] + 0.3, st[1], 1e-3, False)
        return given, q._q_f
    got, want = run(True), run(False)
    assert len(want[0]) > 10
    assert got == want


# ---- sim/_csvrow.cc LineBuffer ---------------------------------------------

def test_a_line_buffer_gives_back_its_type_reference():
    """LineBuffer is a heap type (PyType_FromSpec): each instance holds a
    reference to it (tp_alloc takes it), which its dealloc must give back.
    It did not, so every LineBuffer made (two a LineLog) left one behind."""
    from sim import _csvrow
    before = sys.getrefcount(_csvrow.LineBuffer)
    for _ in range(1000):
        b = _csvrow.LineBuffer(3)
        b.add(b"x\n")
        del b
    assert sys.getrefcount(_csvrow.LineBuffer) - before < 10


# ---- engine/_fused.c received_new (engine.fused._received_plain) -----------

def test_a_received_class_with_its_own_setattr_is_called():
    """`self.msg = msg` in Received.__init__ goes through the class's
    __setattr__; engine/_fused.c received_new sets the slot through its
    descriptor, which is the same only while __setattr__ is object's. A
    Received with its own __setattr__ (the rest plain: metaclass, __new__,
    __init__'s instructions, the slot) was found plain, so the compiled
    tick made the nav's Received without calling it."""
    from bridge import inproc
    from engine import fused
    orig = inproc.Received
    seen = []

    class OwnSetattr:
        __slots__ = ("msg",)

        def __init__(self, msg):
            self.msg = msg

        def __setattr__(self, name, value):
            seen.append(name)
            object.__setattr__(self, name, value)
    try:
        inproc.Received = OwnSetattr
        assert all(v is None for v in fused._received_plain().values())
    finally:
        inproc.Received = orig
    assert fused._received_plain()["received_init"] is orig.__dict__["__init__"]


def test_the_compiled_gate_reads_the_latch_where_the_line_reads_it():
    """`if self._latch is not None and ... and self._latch.update(nis, z)`
    reads self._latch after the innovation's append and the thrust scale ran.
    The gate tested the latch it had read first: Python code there that set
    _latch to None made it call None.on (AttributeError) where the line skips
    the latch."""
    import collections
    import random

    from execution import predictor_c
    from execution.params import load_params
    from execution.predictor import Predictor
    if predictor_c.GATE is None:
        pytest.skip("the compiled gate is not in use here")
    from tests.test_gate_compiled import bits, random_state

    def run(compiled):
        q = Predictor(load_params())
        assert q._latch is not None

        class Innovations(collections.deque):
            def append(self, z):
                q._latch = None
                super().append(z)
        q._innov = Innovations(q._innov, maxlen=q._innov.maxlen)
        rng = random.Random(7)
        out = []
        for k in range(20):
            q.fixes += 1
            st = random_state(rng)
            if compiled:
                got = predictor_c.GATE(q, st, 2.0 + k, st[0] + 0.02, st[1], q._r_used(1e-3), False)
                assert got is not None
            else:
                got = q._gate_python(st, 2.0 + k, st[0] + 0.02, st[1], 1e-3, False)
            out.append(bits(got))
        return out, q._engage
    assert run(True) == run(False)


# ---- undefined behaviour, seen by a -fsanitize=undefined build -------------

def _ubsan_child(tmp_path, src: str, name: str, code: str) -> subprocess.CompletedProcess:
    """Build src with -fsanitize=undefined (any report aborts) into tmp_path,
    and run code in a child with the module loaded as `mod` (its own name,
    not the tree's build)."""
    import shutil
    import sysconfig
    cxx = src.endswith(".cc")
    compiler = shutil.which("c++" if cxx else "cc")
    if compiler is None:
        pytest.skip("no compiler")
    so = str(tmp_path / (name.rsplit(".", 1)[1] + ".so"))
    cmd = [compiler, "-O1", "-g", "-std=c++17" if cxx else "-std=c99", "-fsanitize=undefined",
           "-fno-sanitize-recover=undefined", "-static-libubsan", "-fno-fast-math", "-ffp-contract=off",
           "-fPIC", "-shared", "-o", so, os.path.join(ROOT, src), "-I" + sysconfig.get_paths()["include"], "-lm"]
    b = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    if b.returncode != 0:
        pytest.skip(f"no -fsanitize=undefined build here: {b.stderr[-300:]}")
    return _child(textwrap.dedent(f"""
        import importlib.util
        spec = importlib.util.spec_from_file_location({name!r}, {so!r})
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
        """) + textwrap.dedent(code))


@pytest.mark.process
def test_a_line_buffer_takes_an_empty_write_with_no_undefined_behaviour(tmp_path):
    """buffer_add copied n bytes with memcpy(b->data + b->len, s, n) also for
    n 0 into a buffer with no storage yet: memcpy of a null pointer, undefined
    even for 0 bytes (UBSan: 'null pointer passed as argument 1'). An empty
    line write (LineLog.write('')) on a fresh log is one."""
    r = _ubsan_child(tmp_path, "sim/_csvrow.cc", "sim._csvrow", """
        b = mod.LineBuffer(2)
        assert b.add(b"") is False and b.pending == 1 and b.pending_bytes() == b""
        assert b.add(b"") is True
        b.write_to(lambda data: len(data))
        print("ok")
        """)
    assert r.returncode == 0 and r.stdout.strip() == "ok", r.stderr[-2000:]



@pytest.mark.process
def test_classify_takes_the_least_long_with_no_undefined_behaviour(tmp_path):
    """The count bounds' guard took labs() of n_cyl_min, cyl_count_slack and
    the segment's n: labs(LONG_MIN) overflows (undefined; UBSan: 'negation of
    -9223372036854775808 cannot be represented'). Python's ints take -2**63."""
    r = _ubsan_child(tmp_path, "tactical/_fit.c", "tactical._fit", """
        import math
        from types import SimpleNamespace as NS
        from tactical import cylinder
        from tactical.params import TacticalParams
        p0 = TacticalParams()
        pings = [(0.1 * i, 0.05 * i, 1.0 + 0.01 * (i - 4) ** 2, 0.0) for i in range(9)]
        for field, v in (("n_cyl_min", -2 ** 63), ("cyl_count_slack", -2 ** 63), ("n", -2 ** 63)):
            p = NS(**{k: getattr(p0, k) for k in ("cylinder_test", "head_step_rad", "r_cyl_m", "beam_width_rad",
                                                    "n_cyl_min", "cyl_count_tol_lo", "cyl_count_tol_hi",
                                                    "cyl_count_slack", "convex_end_sigmas", "convex_tol_m")})
            seg = NS(n=9, pings=pings, measured=[True] * 9, prev_r_m=3.0, next_r_m=3.0)
            setattr(seg if field == "n" else p, field, v)
            got = mod.classify(seg, p.n_cyl_min, 10, 0.05, 0.05, p, 0.01)
            want = cylinder._classify_python(seg, p.n_cyl_min, 10, 0.05, 0.05, p, 0.01)
            assert got is NotImplemented or got == want, (field, got, want)
        print("ok")
        """)
    assert r.returncode == 0 and r.stdout.strip() == "ok", r.stderr[-2000:]
