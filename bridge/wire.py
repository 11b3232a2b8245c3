"""The per-message ZeroMQ calls of the bridge, on pyzmq's compiled socket methods.

pyzmq's Python layer (``zmq.sugar``) turns every flag and option value into an
enum and back; on the bridge's hot path (a few messages per 0.1 s tick, many
thousand ticks per lockstep run) that cost more than the send itself
(docs/PERFORMANCE.md). These helpers call the compiled methods with plain int
flags. They work on any pyzmq socket; nothing else differs.

A whole multipart message is sent or received in one call of
``bridge/_zmqio.c`` (built by ``make lib``) when it is there: the same libzmq
calls, frame by frame, as pyzmq's methods make, without a Python call and a
`zmq.Frame` per frame (docs/PERFORMANCE.md 15.svc). Without it, or with
``PHOENIX_WIRE_COMPILED=0``, the pyzmq path (`send_frames_python`,
`send_parts_python`, `recv_frames_python`) does the same; the frames, the
errors (pyzmq's exceptions) and the blocking are the same either way.
"""

from __future__ import annotations

import os
import sys

import zmq
from zmq.backend import Socket as _RawSocket
from zmq.backend import zmq_poll

__all__ = ["send", "recv", "send_frames", "send_parts", "recv_frames", "has_input", "readable", "NOBLOCK",
           "ATTACHED", "MAX_ATTACHED", "split_attached", "ONEWAY", "PASSED", "split_passed", "COMPILED", "COMPILED_ENV", "COMPILED_REASON", "POLLIN", "zmq_poll"]

_send, _recv = _RawSocket.send, _RawSocket.recv
NOBLOCK = int(zmq.NOBLOCK)
_SNDMORE = int(zmq.SNDMORE)
_POLLIN = int(zmq.POLLIN)
#: ``zmq.POLLIN`` as a plain int, for the poll lists given to `zmq_poll`.
POLLIN = _POLLIN

#: The frame that separates a message from the messages attached to it: a
#: request or reply ``[..., message, ATTACHED, attached_1, ...]`` carries
#: further whole messages, each one JSON object of the schema (docs/INTERFACES.md,
#: "Attached messages"). Longer than any routing identity ZeroMQ makes up.
ATTACHED = b"phoenix/attached"
#: Most messages one message may carry attached (more: the request is refused).
MAX_ATTACHED = 4
#: The first frame of a one-way message (`bridge.client.Sender`, a DEALER
#: socket): ``[ONEWAY, message, ...]``, which a service's ROUTER receives as
#: ``[identity, ONEWAY, message, ...]``. It is answered by no reply: the
#: lockstep ring's messages (docs/INTERFACES.md, "The lockstep ring").
ONEWAY = b"phoenix/oneway"
#: Among the frames after `ATTACHED`, the frame after which the messages are
#: not for the receiver but to be passed on (as bytes, not decoded: their own
#: receiver validates them): ``[message, ATTACHED, a_1, ..., PASSED, p_1, ...]``.
#: Attached and passed messages together are at most `MAX_ATTACHED`.
PASSED = b"phoenix/passed"


#: ``send(sock, data, flags=0)``: send one frame (``flags``: 0 or `NOBLOCK`);
#: the compiled method itself, no Python call in between.
send = _send
#: ``recv(sock, flags=0) -> bytes``: receive one frame (``flags``: 0 or `NOBLOCK`).
recv = _recv


#: ``PHOENIX_WIRE_COMPILED=0``: every frame through pyzmq's socket methods
#: (`send_frames_python`, `send_parts_python`, `recv_frames_python`, the
#: reference) even when ``bridge/_zmqio.so`` is built (``make lib``).
COMPILED_ENV = "PHOENIX_WIRE_COMPILED"


def _backend_file() -> str | None:
    """The file of pyzmq's compiled backend (the extension whose libzmq the
    sockets belong to), or None (a pure-Python or CFFI backend)."""
    mod = sys.modules.get(_RawSocket.__module__)
    path = getattr(mod, "__file__", None)
    return path if path and not path.endswith(".py") else None


def _zmq_error(errno: int) -> Exception:
    """The exception pyzmq raises for a libzmq ``errno`` (`zmq.error._check_rc`'s)."""
    try:
        zmq.error._check_rc(-1, errno)
    except zmq.ZMQError as exc:
        return exc
    return zmq.ZMQError(errno)


def _load_compiled():
    """``(bridge._zmqio bound to pyzmq's libzmq, why)``, or ``(None, why not)``:
    not built, switched off, pyzmq's backend not a compiled extension, its
    libzmq's functions not exported, or that libzmq another version than
    pyzmq reports. ``bridge/_zmqio.c`` looks libzmq up through pyzmq's own
    extension, so another libzmq in the process is never taken."""
    if os.environ.get(COMPILED_ENV, "1") == "0":
        return None, f"{COMPILED_ENV}=0"
    try:
        from bridge import _zmqio
    except ImportError as exc:
        return None, f"bridge/_zmqio.so not importable ({exc}; `make lib` builds it)"
    path = _backend_file()
    if path is None:
        return None, f"pyzmq's backend ({_RawSocket.__module__}) is not a compiled extension"
    try:
        lib, version = _zmqio.init(path, _zmq_error)
    except ImportError as exc:
        return None, str(exc)
    if tuple(version) != tuple(zmq.zmq_version_info()):
        return None, (f"{lib} is libzmq {'.'.join(map(str, version))}, pyzmq reports "
                      f"{zmq.zmq_version()}")
    return _zmqio, f"{os.path.realpath(lib)} (libzmq {zmq.zmq_version()}, pyzmq's)"


_zmqio, COMPILED_REASON = _load_compiled()
#: True when whole messages go through ``bridge/_zmqio.c`` (one call a message).
COMPILED = _zmqio is not None
#: Why `COMPILED` is what it is: the libzmq file bound, or why the pyzmq
#: path is used (e.g. ``python -c "from bridge import wire; print(wire.COMPILED_REASON)"``).
COMPILED_REASON: str


def send_frames_python(sock, frames: list) -> None:
    """`send_frames` frame by frame through pyzmq (the reference)."""
    last = len(frames) - 1
    for i, f in enumerate(frames):
        _send(sock, f, NOBLOCK | _SNDMORE if i < last else NOBLOCK)


def send_parts_python(sock, parts: list) -> None:
    """`send_parts` frame by frame through pyzmq (the reference)."""
    last = len(parts) - 1
    for i, f in enumerate(parts):
        _send(sock, f, _SNDMORE if i < last else 0)


def send_frames(sock, frames: list) -> None:
    """Send a multipart message without blocking (raises `zmq.Again` if it cannot)."""
    if _zmqio is None or _zmqio.send_frames(sock.underlying, frames, NOBLOCK) is NotImplemented:
        send_frames_python(sock, frames)


def send_parts(sock, parts: list) -> None:
    """Send a multipart message, blocking as `send` does (a REQ socket's request)."""
    if _zmqio is None or _zmqio.send_frames(sock.underlying, parts, 0) is NotImplemented:
        send_parts_python(sock, parts)


def split_attached(parts: list) -> tuple[int, list]:
    """``(i, attached)``: the index of the message in ``parts`` and the frames
    attached to it (empty: none). Without `ATTACHED` the message is the last frame."""
    n = len(parts)
    if n > 1 and ATTACHED in parts:           # the list's own search, in C
        try:
            i = parts.index(ATTACHED, 1)
        except ValueError:                    # only the first frame is the marker
            return n - 1, []
        return i - 1, parts[i + 1:]
    return n - 1, []


def split_passed(extra: list) -> tuple[list, list]:
    """``(attached, passed)``: the frames after `ATTACHED` (``extra``, from
    `split_attached`) split at the first `PASSED` (none: all are attached)."""
    if PASSED in extra:
        i = extra.index(PASSED)
        return extra[:i], extra[i + 1:]
    return extra, []


def recv_frames(sock) -> list:
    """Receive one whole multipart message that is known to be waiting: its
    frames as bytes (one call of ``bridge/_zmqio.c``, or `recv_frames_python`)."""
    if _zmqio is not None:
        return _zmqio.recv_frames(sock.underlying)
    return recv_frames_python(sock)


def recv_frames_python(sock) -> list:
    """`recv_frames` through pyzmq (the reference).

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
