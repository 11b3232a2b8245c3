"""A raw pyzmq peer for the Prolog bridge tests and the round-trip benchmark.

Independent of ``bridge/schema.py`` on purpose: it reads requests with
``json.loads`` and writes replies by hand, so the Prolog side is checked
against something it shares no code with.

Run: ``python tests/peers/echo_peer.py [--bind EP] [--mode MODE] ...``; prints
``READY <endpoint>`` once bound, then serves until killed (SIGTERM/SIGINT) or
``--lifetime-s`` elapses.

Modes (``--mode``):

``pong``    answer every request with ``{"type": "pong", "seq": <seq>,
            "service": "echo_peer", "pid": <pid>}``.
``raw``     send every message back unchanged (all frames, binary included).
``garbage`` answer with the canned malformed reply named by ``--garbage``.
``error``   answer with an ``error`` reply naming field ``mode``.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import time
from dataclasses import dataclass

import zmq


@dataclass(frozen=True)
class PeerParams:
    """Tunables of the peer (defaults documented per field)."""

    #: Endpoint to bind; ``*`` lets the OS pick the port.
    bind: str = "tcp://127.0.0.1:*"
    #: Reply behaviour, see the module docstring.
    mode: str = "pong"
    #: Requests left unanswered at the start (to exercise retries).
    drop: int = 0
    #: Requests answered with a wrong ``seq`` at the start (stale replies).
    wrong_seq: int = 0
    #: Delay before every reply, s.
    delay_s: float = 0.0
    #: Canned malformed reply for ``--mode garbage``.
    garbage: str = "notjson"
    #: The peer exits by itself after this long, s (a guard against orphans).
    lifetime_s: float = 120.0
    #: Receive poll period while waiting, ms.
    poll_ms: int = 100


def garbage_reply(kind: str, seq: int) -> list[bytes]:
    """The frames of a malformed reply of the given kind."""
    pong = {"type": "pong", "seq": seq, "service": "x", "pid": 1}
    if kind == "notjson":
        return [b"this is not json"]
    if kind == "unknown_type":
        return [json.dumps({"type": "no_such_type", "seq": seq}).encode()]
    if kind == "missing_field":
        del pong["pid"]
    elif kind == "extra_field":
        pong["extra"] = 1
    elif kind == "wrong_type":
        pong["pid"] = "one"
    elif kind == "nan":
        return [('{"type":"pong","seq":%d,"service":"x","pid":NaN}' % seq).encode()]
    elif kind == "inf":
        return [('{"type":"pong","seq":%d,"service":"x","pid":1e999}' % seq).encode()]
    elif kind == "oversize":
        pong["service"] = "x" * 70000
    elif kind == "bad_utf8":
        return [b'{"type":"pong","seq":%d,"service":"\xff","pid":1}' % seq]
    elif kind == "two_frames":
        return [json.dumps(pong).encode(), b"more"]
    elif kind == "wrong_reply_type":
        return [json.dumps({"type": "ok", "seq": seq}).encode()]
    else:
        raise ValueError(f"unknown garbage kind {kind!r}")
    return [json.dumps(pong).encode()]


def serve(p: PeerParams) -> None:
    ctx = zmq.Context()
    sock = ctx.socket(zmq.ROUTER)
    sock.linger = 0
    sock.bind(p.bind)
    print("READY", sock.getsockopt_string(zmq.LAST_ENDPOINT), flush=True)
    deadline = time.monotonic() + p.lifetime_s
    n = 0
    pid = os.getpid()
    while time.monotonic() < deadline:
        if not sock.poll(p.poll_ms):
            continue
        frames = sock.recv_multipart()
        n += 1
        if n <= p.drop:
            continue
        if p.delay_s:
            time.sleep(p.delay_s)
        if p.mode == "raw":
            sock.send_multipart(frames)
            continue
        ident, body = frames[:-1], frames[-1]
        try:
            seq = json.loads(body)["seq"]
        except (ValueError, KeyError, TypeError):
            seq = -1
        if n <= p.drop + p.wrong_seq:
            seq += 1000
        if p.mode == "pong":
            out = [json.dumps({"type": "pong", "seq": seq, "service": "echo_peer",
                               "pid": pid}, separators=(",", ":")).encode()]
        elif p.mode == "error":
            out = [json.dumps({"type": "error", "seq": seq, "reason": "mode is wrong",
                               "field": "mode"}).encode()]
        elif p.mode == "garbage":
            out = garbage_reply(p.garbage, seq)
        else:
            raise ValueError(f"unknown mode {p.mode!r}")
        sock.send_multipart(ident + out)
    sock.close()
    ctx.term()


def main(argv=None) -> None:
    d = PeerParams()
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--bind", default=d.bind)
    ap.add_argument("--mode", default=d.mode, choices=["pong", "raw", "garbage", "error"])
    ap.add_argument("--drop", type=int, default=d.drop)
    ap.add_argument("--wrong-seq", type=int, default=d.wrong_seq)
    ap.add_argument("--delay-s", type=float, default=d.delay_s)
    ap.add_argument("--garbage", default=d.garbage)
    ap.add_argument("--lifetime-s", type=float, default=d.lifetime_s)
    a = ap.parse_args(argv)
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(0))
    try:
        serve(PeerParams(bind=a.bind, mode=a.mode, drop=a.drop, wrong_seq=a.wrong_seq,
                         delay_s=a.delay_s, garbage=a.garbage, lifetime_s=a.lifetime_s))
    except KeyboardInterrupt:
        pass


if __name__ == "__main__":
    main()
