"""bridge/_zmqio.c against pyzmq's per-frame path (bridge.wire's ``*_python``):
the same frames on the wire both ways, the same exceptions (class and errno)
at the same frame, the same fallbacks.

Skipped without ``make lib`` (the reference path alone is then in use, and
every other bridge test runs on it).
"""

from __future__ import annotations

import os
import random
import subprocess
import sys

import pytest
import zmq

from bridge import wire

pytestmark = pytest.mark.skipif(not wire.COMPILED, reason="bridge/_zmqio.so not built (make lib)")

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


@pytest.fixture
def pair(tmp_path):
    """(ctx, dealer, router) connected over a Unix socket, as a run's sockets are."""
    ctx = zmq.Context()
    router = ctx.socket(zmq.ROUTER)
    router.setsockopt(zmq.LINGER, 0)
    router.bind(f"ipc://{tmp_path}/r.sock")
    dealer = ctx.socket(zmq.DEALER)
    dealer.setsockopt(zmq.LINGER, 0)
    dealer.connect(f"ipc://{tmp_path}/r.sock")
    yield ctx, dealer, router
    dealer.close(0)
    router.close(0)
    ctx.term()


def _wait(sock):
    assert wire.readable([sock], 5000) == [sock], "no message within 5 s"


def _frames(rng) -> list:
    sizes = [0, 1, 7, 16, 200, 443, 1500, 9000]
    n = rng.randint(1, 8)
    return [bytes(rng.getrandbits(8) for _ in range(rng.choice(sizes))) if rng.random() < 0.7
            else rng.choice([b"", wire.ATTACHED, b"{}"]) for _ in range(n)]


def test_random_messages_cross_both_ways_unchanged(pair):
    _ctx, dealer, router = pair
    rng = random.Random(20261216)
    senders = {"compiled": wire.send_frames, "python": wire.send_frames_python}
    parts_senders = {"compiled": wire.send_parts, "python": wire.send_parts_python}
    receivers = {"compiled": wire.recv_frames, "python": wire.recv_frames_python}
    for i in range(300):
        msg = _frames(rng)
        s_name = ("compiled", "python")[i % 2]
        r_name = ("compiled", "python")[(i // 2) % 2]
        (parts_senders if i % 3 == 0 else senders)[s_name](dealer, msg)
        _wait(router)
        got = receivers[r_name](router)
        assert got[1:] == msg, (i, s_name, r_name)
        ident = got[0]
        # and back through the router, its envelope first
        reply = [ident] + _frames(rng)
        senders[r_name](router, reply)
        _wait(dealer)
        assert receivers[s_name](dealer) == reply[1:]
        assert all(type(f) is bytes for f in got)


def test_frames_that_are_not_bytes_go_through_pyzmq(pair):
    _ctx, dealer, router = pair
    msg = [bytearray(b"abc"), memoryview(b"defg"), b"h"]
    wire.send_frames(dealer, msg)
    _wait(router)
    assert wire.recv_frames(router)[1:] == [b"abc", b"defg", b"h"]
    wire.send_parts(dealer, (b"a", b"b"))          # a tuple: pyzmq's loop
    _wait(router)
    assert wire.recv_frames(router)[1:] == [b"a", b"b"]


def _error(fn, *args):
    try:
        fn(*args)
    except zmq.ZMQError as exc:
        return type(exc), exc.errno, str(exc)
    return None


def test_the_same_errors_as_pyzmq(pair, tmp_path):
    ctx, dealer, router = pair
    # nothing waiting: zmq.Again
    for recv in (wire.recv_frames, wire.recv_frames_python):
        assert _error(recv, router)[:2] == (zmq.Again, zmq.EAGAIN)
    assert _error(wire.recv_frames, router) == _error(wire.recv_frames_python, router)
    # no peer to send to without blocking: zmq.Again, nothing sent
    lonely = ctx.socket(zmq.DEALER)
    lonely.setsockopt(zmq.LINGER, 0)
    lonely.bind(f"ipc://{tmp_path}/lonely.sock")
    assert _error(wire.send_frames, lonely, [b"a", b"b"]) == _error(wire.send_frames_python, lonely, [b"a", b"b"])
    assert _error(wire.send_frames, lonely, [b"a"])[:2] == (zmq.Again, zmq.EAGAIN)
    lonely.close(0)
    # an unknown peer on a mandatory router: EHOSTUNREACH at the first frame
    router.setsockopt(zmq.ROUTER_MANDATORY, 1)
    a = _error(wire.send_frames, router, [b"nobody", b"x"])
    assert a == _error(wire.send_frames_python, router, [b"nobody", b"x"])
    assert a[1] == zmq.EHOSTUNREACH
    # a closed socket: ENOTSOCK, as pyzmq's own check gives
    dead = ctx.socket(zmq.DEALER)
    dead.close(0)
    for fn, args in ((wire.send_frames, [b"x"]), (wire.send_parts, [b"x"])):
        got = _error(fn, dead, args)
        assert got[1] == zmq.ENOTSOCK, got
    assert _error(wire.recv_frames, dead)[1] == zmq.ENOTSOCK
    assert _error(wire.recv_frames_python, dead)[1] == zmq.ENOTSOCK
    # and the sockets still work
    wire.send_frames(dealer, [b"still", b"here"])
    _wait(router)
    assert wire.recv_frames(router)[1:] == [b"still", b"here"]


def test_a_request_and_reply_of_the_bridge_on_either_path(monkeypatch, tmp_path):
    # Client and Service end to end, attached messages included, on the
    # compiled path and with the module switched off in this process
    from bridge.client import Client
    from bridge.schema import encode
    from bridge.service import DEFER, Service
    for compiled in (True, False):
        if not compiled:
            monkeypatch.setattr(wire, "_zmqio", None)
        svc = Service("t", bind=f"ipc://{tmp_path}/s{compiled}.sock", log=lambda s: None)
        got = []

        def on_sensors(msg, pending):
            got.append([a["type"] for a in pending.attached])
            svc.reply(pending, {"type": "actuators", **ACT}, attach=[EST])
            return DEFER
        svc.on("sensors", on_sensors, attached=("estimate_query",))
        c = Client(svc.endpoint, timeout_s=5.0, retries=0)
        call = c.send_request("sensors", attach=[encode({"type": "estimate_query", "seq": 0})],
                              tick=1, t=0.1, psi=0.0, r=0.0, depth=0.2, gyro_valid=True)
        assert svc.poll(5000) == 1
        reply = c.wait_reply(call)
        assert reply["type"] == "actuators" and reply["seq"] == call.seq
        assert got == [["estimate_query"]]
        assert len(call.attached) == 1 and b'"estimate"' in call.attached[0]
        c.close()
        svc.close()


ACT = {"t": 0.1, "v_ls": 0.0, "v_rs": 0.0, "v_blr": 0.0, "v_slr": 0.0, "v_vert": 0.0, "X_hat": 0.0, "Y_hat": 0.0,
       "u_hat": 0.0, "v_hat": 0.0, "X_com": 0.0, "Y_com": 0.0, "psi_com": 0.0, "surf_x": 0.0, "surf_y": 0.0,
       "surf_psi": 0.0, "mode": "hold", "fault": "", "phase": "p", "P_X": 0.0, "P_Y": 0.0, "P_u": 0.0, "P_v": 0.0,
       "cX_hat": 0.0, "cY_hat": 0.0, "current_on": 0}
EST = {"type": "estimate", "t": 0.1, "X_hat": 0.0, "Y_hat": 0.0, "u_hat": 0.0, "v_hat": 0.0, "psi": 0.0, "r": 0.0,
       "depth": 0.2, "fixes": 0, "fault": ""}


@pytest.mark.process
def test_the_switch_turns_the_compiled_path_off():
    code = "import bridge.wire as w; print(w.COMPILED)"
    env = dict(os.environ, PYTHONPATH=ROOT)
    for value, want in (("0", "False"), ("1", "True")):
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60,
                             env=dict(env, PHOENIX_WIRE_COMPILED=value), cwd=ROOT)
        assert out.stdout.strip() == want, out.stderr


def _split_attached_loop(parts):
    """`wire.split_attached` as it was written first: a loop over the frames."""
    n = len(parts)
    if n > 1:
        for i in range(1, n):
            if parts[i] == wire.ATTACHED:
                return i - 1, parts[i + 1:]
    return n - 1, []


def test_split_attached_finds_the_first_marker_after_the_first_frame():
    rng = random.Random(7)
    pool = [wire.ATTACHED, b"", b"x", b"phoenix/attache", wire.ATTACHED + b"!", b"{}"]
    cases = [[], [wire.ATTACHED], [wire.ATTACHED, b"a"], [b"a", wire.ATTACHED], [wire.ATTACHED, wire.ATTACHED, b"b"]]
    cases += [[rng.choice(pool) for _ in range(rng.randint(1, 8))] for _ in range(3000)]
    for parts in cases:
        if not parts:
            continue
        assert wire.split_attached(parts) == _split_attached_loop(parts), parts


def test_accept_spec_is_accept_with_the_spec_unpacked():
    from bridge import schema
    rng = random.Random(13)
    values = [0.0, -0.0, 1.5, float("inf"), float("nan"), 3, True, "", "hold", "x" * 300, [1.0, 2.0], [1.0, "a"],
              None, {}, -1]
    for mtype, spec in schema._FAST.items():
        names = list(schema.SCHEMA.fields(mtype))
        for _ in range(60):
            msg = {"type": mtype, "seq": rng.choice([0, 5, -1, 2 ** 70, True])}
            for n in names:
                if rng.random() < 0.95:
                    msg[n] = rng.choice(values)
            if rng.random() < 0.1:
                msg["extra"] = 1.0
            assert schema._accept_spec(msg, spec) is schema._accept(msg, *spec), msg
    with pytest.raises(TypeError):
        schema._accept_spec({}, (1, 2))
