"""Request/reply client after the zguide's Lazy Pirate.

`Client.request` sends one message on a REQ socket, waits for the reply with a
timeout, and on timeout closes the socket (linger 0), re-creates it, reconnects
and resends, up to ``retries`` more times. Every request carries a fresh
sequence number; a reply whose ``seq`` does not match is discarded (a stale
answer to an earlier try). Replies are validated against the schema. An
``error`` reply raises `BridgeRefused`.

`Sender` sends one-way messages (no reply, nothing to retry): the lockstep
ring's (docs/INTERFACES.md), whose owner waits for the ring with a timeout.

One client per thread: ZeroMQ sockets are not thread-safe.
"""

from __future__ import annotations

import itertools
import time

import zmq

from . import oneway as _oneway
from . import ringframe
from . import wire
from .schema import SCHEMA, Schema, SchemaError, decode, encode


#: While a request waits with ``serve=``, the caller's own service is answered
#: at least this often, ms.
SERVE_SLICE_MS = 20


class BridgeTimeout(TimeoutError):
    """No valid reply after every try."""

    def __init__(self, endpoint: str, tries: int, msg_type: str):
        super().__init__(f"no reply from {endpoint} to {msg_type} after {tries} tries")
        self.endpoint = endpoint
        self.tries = tries


class BridgeAborted(RuntimeError):
    """The wait for a reply was abandoned because the serving service is stopping."""


class BridgeRefused(RuntimeError):
    """The peer answered with an ``error`` reply."""

    def __init__(self, reason: str, field: str):
        super().__init__(f"refused: {reason}" + (f" (field '{field}')" if field else ""))
        self.reason = reason
        self.field = field


class Call:
    """A request in flight (see `Client.send_request`).

    ``attached``: once answered, the frames of the messages attached to the
    reply (bytes, as received: decode them with `bridge.schema.decode`, or pass
    them on attached to another request, whose receiver validates them).
    """

    __slots__ = ("msg_type", "seq", "data", "timeout", "expected", "deadline", "attached")

    def __init__(self, msg_type: str, seq: int, data, timeout, expected):
        self.msg_type, self.seq, self.data = msg_type, seq, data
        self.timeout, self.expected, self.deadline = timeout, expected, None
        self.attached = []


class Client:
    """A Lazy Pirate REQ client of one endpoint.

    Parameters
    ----------
    endpoint : str
        e.g. ``tcp://127.0.0.1:5555``.
    timeout_s : float or None
        Reply timeout per try, seconds; ``None`` waits for ever.
    retries : int
        Extra tries after the first (each on a fresh socket).
    """

    def __init__(self, endpoint: str, timeout_s: float | None = 2.5, retries: int = 3,
                 schema: Schema = SCHEMA, context: zmq.Context | None = None):
        self.endpoint = endpoint
        self.timeout_s = timeout_s
        self.retries = retries
        self.schema = schema
        self._own_ctx = context is None
        self.ctx = context or zmq.Context()
        self._seq = itertools.count(1)
        self.sock = None
        self._open()

    def _open(self) -> None:
        self.sock = self.ctx.socket(zmq.REQ)
        self.sock.setsockopt(zmq.LINGER, 0)
        self.sock.connect(self.endpoint)
        #: (service, poll list of this socket and the service's) of the last
        #: ``wait_reply(serve=)``, made once per socket and service
        self._serve_poll = (None, None)

    def _reopen(self) -> None:
        self.sock.close(linger=0)
        self._open()

    def request(self, msg_type: str, timeout_s: float | None | str = "default", serve=None,
                **fields) -> dict:
        """Send ``{type, seq, **fields}`` and return the validated reply.

        Parameters
        ----------
        serve : bridge.service.Service, optional
            A service of the caller's own whose requests are answered while
            this call waits (so that e.g. the world answers ``status`` and
            ``ping`` while a level holds its tick). If it starts stopping
            (``shutdown``), the wait is abandoned with `BridgeAborted`.

        Raises
        ------
        SchemaError
            The request itself does not conform (nothing is sent).
        BridgeTimeout
            No reply after ``1 + retries`` tries.
        BridgeRefused
            The peer answered ``error``.
        """
        return self.wait_reply(self.send_request(msg_type, timeout_s, **fields), serve)

    #: `send_request` takes ``attach`` (`bridge.inproc.LocalClient` does not).
    attaches = True

    def send_request(self, msg_type: str, timeout_s: float | None | str = "default", attach: list | None = None,
                     **fields) -> "Call":
        """Send a request now and return its `Call`, to be finished by `wait_reply`.

        Lets a caller have requests to several services in flight at once.
        ``attach``: messages sent attached to the request (docs/INTERFACES.md),
        each a dict (validated and given the request's ``seq``) or the bytes
        of a message received attached to a reply (passed on as they are).
        """
        seq = next(self._seq)
        schema = self.schema
        # the message's own keys first, then the fields (a field named type or
        # seq replaces them, as dict.update did)
        data = encode({"type": msg_type, "seq": seq, **fields}, schema)
        timeout = self.timeout_s if timeout_s == "default" else timeout_s
        expected = schema.reply_type(msg_type)
        if attach:
            parts = [data, wire.ATTACHED]
            for m in attach:
                parts.append(m if type(m) is bytes else encode({**m, "seq": seq}, schema))
            call = Call(msg_type, seq, parts, timeout, expected)
            wire.send_parts(self.sock, parts)
        else:
            call = Call(msg_type, seq, data, timeout, expected)
            wire.send(self.sock, data)
        call.deadline = None if timeout is None else time.monotonic() + timeout
        return call

    def wait_reply(self, call: "Call", serve=None) -> dict:
        """Wait for the reply to a `send_request` (retrying as `request` does)."""
        tries = 1 + self.retries
        for attempt in range(tries):
            if attempt:
                if type(call.data) is list:
                    wire.send_parts(self.sock, call.data)
                else:
                    wire.send(self.sock, call.data)
                call.deadline = None if call.timeout is None else time.monotonic() + call.timeout
            deadline = call.deadline
            while True:
                wait_ms = None if deadline is None else max(0, int((deadline - time.monotonic()) * 1000))
                if serve is None:
                    if not wire.readable([self.sock], wait_ms):
                        break           # timed out this try
                else:
                    # wait on our reply and on our own service at once, in
                    # slices; while no reply has come, answer the requests that
                    # come to our service (the world's loop also serves it each tick)
                    slice_ms = SERVE_SLICE_MS if wait_ms is None else min(wait_ms, SERVE_SLICE_MS)
                    polled, pollin = self._serve_poll
                    if polled is not serve:
                        pollin = [(self.sock, wire.POLLIN), (serve.sock, wire.POLLIN)]
                        self._serve_poll = (serve, pollin)
                    ready = wire.zmq_poll(pollin, slice_ms)
                    # zmq_poll lists the ready sockets in the order given: ours first
                    if not ready or ready[0][0] is not self.sock:
                        serve.poll(0)
                        if serve.stopping:
                            raise BridgeAborted(f"{serve.name} is stopping")
                        if deadline is not None and time.monotonic() >= deadline:
                            break       # timed out this try
                        continue
                frames = wire.recv_frames(self.sock)
                try:
                    reply = decode(frames[0], self.schema)
                except SchemaError:
                    break               # garbage from the peer: treat as no reply
                if reply["seq"] != call.seq:
                    continue            # stale (cannot happen on a fresh REQ, kept for safety)
                if reply["type"] == "error":
                    raise BridgeRefused(reply["reason"], reply["field"])
                if call.expected is not None and reply["type"] != call.expected:
                    raise BridgeRefused(f"reply type {reply['type']} does not answer {call.msg_type}", "type")
                if len(frames) > 1:
                    if frames[1] != wire.ATTACHED or len(frames) - 2 > wire.MAX_ATTACHED:
                        break           # not a reply of the bridge: treat as no reply
                    call.attached = frames[2:]
                return reply
            self._reopen()
        raise BridgeTimeout(self.endpoint, tries, call.msg_type)

    def close(self) -> None:
        """Close the socket (linger 0) and, if owned, the context."""
        if self.sock is not None and not self.sock.closed:
            self.sock.close(linger=0)
        if self._own_ctx and not self.ctx.closed:
            self.ctx.term()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


class RingTimeout(BridgeTimeout):
    """The lockstep ring did not come back to its owner in time (`Sender`)."""

    def __init__(self, detail: str, msg_type: str = "sensors"):
        TimeoutError.__init__(self, detail)
        self.endpoint = ""
        self.tries = 1
        self.msg_type = msg_type


class Sender:
    """One-way messages to one service's ROUTER: a DEALER socket, linger 0.

    The lockstep ring's hops (docs/INTERFACES.md, "The lockstep ring") send
    with it: no reply comes, so there is nothing to retry (the ring's owner,
    the world, waits for the ring to come back, with its timeout, and a
    refusal comes to it as a one-way ``error``). Each message's frames are
    ``[wire.ONEWAY, message, wire.ATTACHED, attached..., wire.PASSED,
    passed...]`` (the two markers only when something follows them).

    Parameters
    ----------
    endpoint : str
        The receiving service's endpoint.
    context : zmq.Context, optional
        The process's context (default: a context of its own, closed with it).

    Every message a `Sender` builds gets the next of its sequence numbers
    unless the caller gives ``seq`` (a hop that carries a message of the
    ring's owner on gives the owner's, so that the owner can match it).
    A send never blocks: with the peer's queue full it raises `zmq.Again`.
    """

    def __init__(self, endpoint: str, schema: Schema = SCHEMA, context: zmq.Context | None = None):
        self.endpoint = endpoint
        self.schema = schema
        self._own_ctx = context is None
        self.ctx = context or zmq.Context()
        self._seq = itertools.count(1)
        #: the highest seq sent so far (`bridge.service.Service.ring_error` sends above it)
        self.last_seq = 0
        #: True once the ring's services agreed on binary frames (``ring_frames``):
        #: the ring's usual messages made here go in bridge/ringframe.py's layout
        #: (any other message, or one it does not take as it is, as JSON)
        self.layout = False
        self.sock = self.ctx.socket(zmq.DEALER)
        self.sock.setsockopt(zmq.LINGER, 0)
        self.sock.connect(endpoint)

    def send(self, msg: dict, seq: int | None = None, attach=(), passed=()) -> int:
        """Send ``msg`` (a dict with its ``type``; validated and encoded, with
        ``seq``, by default the next of this sender's) one way; ``attach``:
        messages for the receiver, ``passed``: messages it passes on, each a
        dict (validated, given ``seq``) or bytes (a received message passed on
        as it is). Return the seq.

        Raises
        ------
        SchemaError
            A message does not conform (nothing is sent).
        """
        if seq is None:
            seq = next(self._seq)
        send = _oneway.send             # one C call (bridge/_oneway.c), unless declined: then Python
        if send is None or type(msg) is not dict or send(self, msg, seq, attach, passed) is NotImplemented:
            self.send_bytes_python(self._encode(msg, seq), seq, attach, passed)
        return seq

    def _encode(self, m: dict, seq: int) -> bytes:
        """``m`` with ``seq``, encoded: its binary frame when `layout` is on and
        `bridge.ringframe.encode` takes it, else JSON (`bridge.schema.encode`)."""
        if self.layout:
            data = ringframe.encode(m, seq, self.schema)
            if data is not None:
                return data
        return encode({**m, "seq": seq}, self.schema)

    def send_bytes(self, data: bytes, seq: int, attach=(), passed=()) -> None:
        """`send` of a message already encoded (``data``: bytes received,
        passed on as they are; ``seq`` is given to the dicts among ``attach``
        and ``passed``)."""
        send = _oneway.send
        if send is None or type(data) is not bytes or send(self, data, seq, attach, passed) is NotImplemented:
            self.send_bytes_python(data, seq, attach, passed)

    def send_bytes_python(self, data: bytes, seq: int, attach=(), passed=()) -> None:
        """`send_bytes` in Python (the reference of `bridge.oneway.send`)."""
        frames = [wire.ONEWAY, data]
        if attach or passed:
            frames.append(wire.ATTACHED)
            for m in attach:
                frames.append(m if type(m) is bytes else self._encode(m, seq))
            if passed:
                frames.append(wire.PASSED)
                for m in passed:
                    frames.append(m if type(m) is bytes else self._encode(m, seq))
        wire.send_frames(self.sock, frames)
        if seq > self.last_seq:
            self.last_seq = seq

    def close(self) -> None:
        """Close the socket (linger 0) and, if owned, the context."""
        if not self.sock.closed:
            self.sock.close(linger=0)
        if self._own_ctx and not self.ctx.closed:
            self.ctx.term()
