"""The per-message ZeroMQ calls of the bridge, on pyzmq's compiled socket methods.

pyzmq's Python layer (``zmq.sugar``) turns every flag and option value into an
enum and back; on the bridge's hot path (a few messages per 0.1 s tick, many
thousand ticks per lockstep run) that cost more than the send itself
(docs/PERFORMANCE.md). These helpers call the compiled methods with plain int
flags. They work on any pyzmq socket; nothing else differs.
"""

from __future__ import annotations

import zmq
from zmq.backend import Socket as _RawSocket
from zmq.backend import zmq_poll

__all__ = ["send", "recv", "send_frames", "send_parts", "recv_frames", "has_input", "readable", "NOBLOCK",
           "ATTACHED", "MAX_ATTACHED", "split_attached"]

_send, _recv = _RawSocket.send, _RawSocket.recv
NOBLOCK = int(zmq.NOBLOCK)
_SNDMORE = int(zmq.SNDMORE)
_POLLIN = int(zmq.POLLIN)

#: The frame that separates a message from the messages attached to it: a
#: request or reply ``[..., message, ATTACHED, attached_1, ...]`` carries
#: further whole messages, each one JSON object of the schema (docs/INTERFACES.md,
#: "Attached messages"). Longer than any routing identity ZeroMQ makes up.
ATTACHED = b"phoenix/attached"
#: Most messages one message may carry attached (more: the request is refused).
MAX_ATTACHED = 4


#: ``send(sock, data, flags=0)``: send one frame (``flags``: 0 or `NOBLOCK`);
#: the compiled method itself, no Python call in between.
send = _send
#: ``recv(sock, flags=0) -> bytes``: receive one frame (``flags``: 0 or `NOBLOCK`).
recv = _recv


def send_frames(sock, frames: list) -> None:
    """Send a multipart message without blocking (raises `zmq.Again` if it cannot)."""
    last = len(frames) - 1
    for i, f in enumerate(frames):
        _send(sock, f, NOBLOCK | _SNDMORE if i < last else NOBLOCK)


def send_parts(sock, parts: list) -> None:
    """Send a multipart message, blocking as `send` does (a REQ socket's request)."""
    last = len(parts) - 1
    for i, f in enumerate(parts):
        _send(sock, f, _SNDMORE if i < last else 0)


def split_attached(parts: list) -> tuple[int, list]:
    """``(i, attached)``: the index of the message in ``parts`` and the frames
    attached to it (empty: none). Without `ATTACHED` the message is the last frame."""
    n = len(parts)
    if n > 1:
        for i in range(1, n):
            if parts[i] == ATTACHED:
                return i - 1, parts[i + 1:]
    return n - 1, []


def recv_frames(sock) -> list:
    """Receive one whole multipart message that is known to be waiting.

    Each part comes as a `zmq.Frame` that knows whether more follow: asking
    the socket (``getsockopt(RCVMORE)``) costs more, pyzmq turning the
    option into an enum at each call (docs/PERFORMANCE.md section 9 has the
    instruction counts).
    """
    frame = _recv(sock, NOBLOCK, False)
    frames = [frame.bytes]
    while frame.more:
        frame = _recv(sock, NOBLOCK, False)
        frames.append(frame.bytes)
    return frames


def has_input(sock) -> bool:
    """A whole message is waiting on ``sock`` (no wait).

    A zero-timeout poll: cheaper than ``getsockopt(EVENTS)`` (the enum
    again, see `recv_frames`; docs/PERFORMANCE.md section 9).
    """
    return bool(zmq_poll([(sock, _POLLIN)], 0))


def readable(socks: list, timeout_ms: int | None) -> list:
    """Of ``socks``, those with input within ``timeout_ms`` (None: wait for ever)."""
    ready = zmq_poll([(s, _POLLIN) for s in socks], -1 if timeout_ms is None else timeout_ms)
    return [s for s, _ev in ready]
