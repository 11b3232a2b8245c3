"""Review findings in session 11's compiled code (bridge/_oneway.c with its
callers in bridge/service.py, engine/_held.c, and the same unchecked
PyIter_Next in engine/_fused.c): each test fails on the code before its fix
(docs/PERFORMANCE.md 17.review; the two crashes in a child process).
Whatever the Python reference does with a state it can be given, the
compiled path does too, or declines to it before anything changed."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import pytest

from bridge import oneway, wire
from bridge.schema import encode
from bridge.service import DEFER, Service

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

needs_oneway = pytest.mark.skipif(oneway.receive is None, reason=f"not compiled: {oneway.COMPILED_REASON}")


def _child(code: str, **env) -> subprocess.CompletedProcess:
    """Run code in a fresh interpreter (a crash there is a failed test here)."""
    return subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True,
                          timeout=300, cwd=ROOT, env=dict(os.environ, PYTHONPATH=ROOT, PHOENIX_ROOT=ROOT, **env))


def _sensors(seq: int) -> bytes:
    return encode({"type": "sensors", "seq": seq, "tick": 1, "t": 0.1, "psi": 0.0, "r": 0.0, "depth": 0.4,
                   "gyro_valid": True})


def _ring_service(compiled: bool, cls=Service):
    """A service with a sensors handler, its refusals and log recorded;
    ``compiled``: one-way messages through bridge/_oneway.c (else the
    Python shortcut, the reference)."""
    rec = []
    svc = cls("execution", log=lambda s: rec.append(("log", s)))
    svc.oneway_compiled = compiled and svc.oneway_compiled
    svc.refused_oneway = lambda err: rec.append(("refused", err))
    svc.on("sensors", lambda msg, p: rec.append(("got", msg, p.attached, p.passed)) or DEFER,
           attached=("estimate_query",))
    return svc, rec


def _both(frames_list, prepare=lambda svc: None, cls=Service):
    """What the compiled receive and the Python shortcut make of the same
    messages: (record, handled, rejected, remembered seqs) of each."""
    out = []
    for compiled in (True, False):
        svc, rec = _ring_service(compiled, cls)
        prepare(svc)
        try:
            for frames in frames_list:
                svc.handle_frames(list(frames))
            out.append((rec, svc.handled, svc.rejected, dict(svc._last_seq)))
        finally:
            svc.sock.close(linger=0)
            svc.ctx.term()
    return out


@needs_oneway
def test_a_handler_registered_as_none_is_refused_as_dispatch_refuses_it():
    """`dispatch` takes ``handlers.get(type)`` None as no handler ("... does
    not handle sensors", field type); the compiled receive called None and
    refused with "sensors refused: 'NoneType' object is not callable"."""
    def unregister(svc):
        svc.handlers["sensors"] = None
    c, p = _both([[b"peer", wire.ONEWAY, _sensors(1)], [b"peer", wire.ONEWAY, _sensors(2)]], unregister)
    assert p[0][1] == ("refused", {"type": "error", "seq": 1, "reason": "execution does not handle sensors",
                                   "field": "type"})
    assert c == p


class _StrictService(Service):
    """A service whose requests may carry nothing attached, whatever `on` says."""

    def attached_refusal(self, msg_type, attached):
        return f"{msg_type} carries nothing here" if attached else None


class _CountingService(Service):
    """A service that counts its one-way messages in its own `_handle_oneway`."""

    def _handle_oneway(self, frames, extra):
        self.counted = getattr(self, "counted", 0) + 1
        Service._handle_oneway(self, frames, extra)


@needs_oneway
def test_a_subclass_with_its_own_attached_refusal_or_handle_oneway_keeps_the_python_path():
    """`oneway_compiled` looked at `dispatch` alone: the compiled receive
    checked the attached types against `attachable` itself, so a subclass's
    `attached_refusal` was skipped (the message handled where the Python
    path refuses it), and a subclass's `_handle_oneway` never ran."""
    q = encode({"type": "estimate_query", "seq": 1})
    frames = [[b"peer", wire.ONEWAY, _sensors(1), wire.ATTACHED, q], [b"peer", wire.ONEWAY, _sensors(2)]]
    c, p = _both(frames, cls=_StrictService)
    assert p[0][0] == ("log", "refused: sensors carries nothing here (field type)")
    assert c == p
    svc = _CountingService("x")
    try:
        assert not svc.oneway_compiled
        svc.on("sensors", lambda msg, p: DEFER)
        svc.handle_frames([b"peer", wire.ONEWAY, _sensors(1)])
        assert svc.counted == 1 and svc.handled == 1
    finally:
        svc.sock.close(linger=0)
        svc.ctx.term()
    plain = Service("y")
    try:
        assert plain.oneway_compiled       # the usual service keeps the compiled path
    finally:
        plain.sock.close(linger=0)
        plain.ctx.term()


# -- engine/_held.c (the nav request with a fix in one call) -----------------

@pytest.mark.process
def test_a_client_seq_that_is_not_an_iterator_raises_as_the_python_request():
    """FixNav drew the request's seq with PyIter_Next(client._seq), which
    calls the type's tp_iternext unchecked: a `_seq` that is not an iterator
    (an int, a list) crashed the interpreter (SIGSEGV) where the Python
    request's ``next(self._seq)`` raises TypeError "'int' object is not an
    iterator"."""
    from engine import held
    if not held.COMPILED:
        pytest.skip(f"engine/_held.so not built ({held.COMPILED_REASON})")
    r = _child("""
        import tempfile
        from tests.test_held_tick import _engine_at, _outcome
        fields = None
        out = {}
        with tempfile.TemporaryDirectory() as d:
            for compiled in (True, False):
                eng = _engine_at(d + "/" + str(compiled), 130, compiled)
                try:
                    t = eng.sim.world.t_s - 0.1
                    fields = {"t": t, "mode": "hold", "X_com": -2.0, "Y_com": -2.0, "psi_com": 0.0,
                              "depth_com": 0.4, "Xdot_com": 0.0, "Ydot_com": 0.0, "psidot_com": 0.0,
                              "Xddot_com": 0.0, "Yddot_com": 0.0, "psiddot_com": 0.0, "fix": False,
                              "fix_t": 0.0, "fix_X": 0.0, "fix_Y": 0.0, "fix_var": 0.0, "phase": "p"}
                    for bad in (5, [1, 2]):
                        eng.tactical.execution._seq = bad
                        out.setdefault(compiled, []).append(_outcome(eng, fields))
                    if compiled:
                        print("counts", vars(eng.tactical.execution)["request"].counts)
                finally:
                    eng.close()
        print("same", out[True] == out[False])
        print(out[True][0][0], out[True][1][0])
    """)
    assert r.returncode == 0, (r.returncode, r.stderr[-2000:])
    assert "same True" in r.stdout, r.stdout
    assert "('raised', 'TypeError', \"'int' object is not an iterator\")" in r.stdout
    assert "counts (0, 2)" in r.stdout          # both left to the Python request


# -- engine/_fused.c (the in-process usual tick) -------------------------------

@pytest.mark.process
def test_a_fused_tick_with_a_client_seq_that_is_not_an_iterator_raises_as_the_python_tick():
    """The same PyIter_Next in engine/_fused.c's next_seq (session 10's code,
    found with the one above): the world's client of a level with a `_seq`
    that is not an iterator crashed the compiled tick (SIGSEGV) where the
    Python tick's ``next(self._seq)`` raises TypeError."""
    from engine import fused
    if not fused.COMPILED:
        pytest.skip(f"engine/_fused.so not built ({fused.COMPILED_REASON})")
    r = _child("""
        import pathlib, tempfile
        from tests.test_engine_fused import _run
        def spoil(client):
            def before(k, eng):
                if k == 40:
                    setattr(getattr(eng.sim, client), "_seq", 7)
            return before
        with tempfile.TemporaryDirectory() as d:
            for client in ("execution", "tactical"):
                got = []
                for compiled in (False, True):
                    try:
                        _run(pathlib.Path(d), f"{client}{compiled}", compiled, 60, before_tick=spoil(client))
                        got.append("ran")
                    except TypeError as exc:
                        got.append(("raised", str(exc)))
                print(client, got[0] == got[1], got[1])
    """)
    assert r.returncode == 0, (r.returncode, r.stderr[-2000:])
    for client in ("execution", "tactical"):
        assert f"{client} True ('raised', \"'int' object is not an iterator\")" in r.stdout, r.stdout
