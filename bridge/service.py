"""A small request/reply service framework on pyzmq.

A `Service` binds one ROUTER socket (loopback, OS-chosen port by default),
receives requests, validates them against ``bridge/schema.json``, dispatches
them by message type to handlers, and sends the replies. A handler may defer
its reply (return `DEFER`) and answer later with `Service.reply`; the tactical
level uses this to hold the world's tick while the strategic level decides.

Every malformed request (not JSON, unknown type, missing/extra field, wrong
type, NaN/infinity, oversize) gets an ``error`` reply naming the problem and is
counted in `Service.rejected`; the service goes on. A handler that raises gets
an ``error`` reply too. Nothing received is evaluated.

A message may also come one way (`bridge.client.Sender`, the lockstep ring
of docs/INTERFACES.md): the same checks, no reply; the handler sends on
along `Service.ring` (`open_ring`), and a refusal's ``error`` goes to the
ring's owner (`refused_oneway`) instead of back to the sender.

``ping``, ``stats`` and ``shutdown`` are answered by the framework itself.
Each peer's sequence numbers must increase: a replayed or out-of-order
request is refused (and counted). SIGTERM and
SIGINT stop the loop cleanly; sockets close with linger 0.
"""

from __future__ import annotations

import os
import signal
import sys
import time
import traceback
from typing import Callable

import zmq

from . import oneway as _oneway
from . import reqrep as _reqrep
from . import ringframe
from . import wire
from .schema import SCHEMA, Schema, SchemaError, decode, encode, error_reply, validate

#: Default bind address: loopback only, port chosen by the OS.
DEFAULT_BIND = "tcp://127.0.0.1:*"

#: Returned by a handler that will answer later with `Service.reply`.
DEFER = object()
#: Peers whose last sequence number is remembered (oldest forgotten first).
SEQ_MEMORY_PEERS = 256


class Pending:
    """A request whose reply is deferred: where to send it and what it answers.

    ``local``: for a request made in the same process (the in-process engine,
    `bridge.inproc`), ``local(reply)`` takes the validated reply instead of
    the socket, ``local(reply, attached)`` when messages are attached to it
    (validated copies, in order); ``envelope`` is then unused. ``attached``: the messages the
    request carried attached (validated dicts, in order; docs/INTERFACES.md).
    ``oneway``: the message came one way (`bridge.client.Sender`, the lockstep
    ring): no reply is awaited; the handler sends on along `Service.ring`.
    ``passed``: the messages it carried to be passed on (bytes, not decoded).
    """

    __slots__ = ("envelope", "seq", "request_type", "received_at", "local", "attached", "oneway", "passed")

    def __init__(self, envelope: list, seq: int, request_type: str, received_at: float | None = None,
                 local: Callable[[dict], None] | None = None, attached: list = (), oneway: bool = False,
                 passed: list = ()):
        self.envelope = envelope
        self.seq = seq
        self.request_type = request_type
        self.received_at = time.monotonic() if received_at is None else received_at
        self.local = local
        self.attached = attached
        self.oneway = oneway
        self.passed = passed


class Service:
    """One ROUTER socket, handlers by message type, deferred replies.

    Parameters
    ----------
    name : str
        Service name, answered in ``pong``.
    bind : str
        Endpoint to bind; ``tcp://127.0.0.1:*`` (default) lets the OS choose
        the port; the chosen endpoint is `endpoint`. Binding beyond loopback
        exposes the vehicle's control to the network: only on the user's
        explicit request.
    schema : Schema
        The message schema (default: ``bridge/schema.json``).
    log : callable, optional
        ``log(str)`` for rejected requests and handler failures
        (default: standard error).
    """

    def __init__(self, name: str, bind: str = DEFAULT_BIND, schema: Schema = SCHEMA,
                 log: Callable[[str], None] | None = None, context: zmq.Context | None = None):
        self.name = name
        self.schema = schema
        self._own_ctx = context is None
        self.ctx = context or zmq.Context()
        self.sock = self.ctx.socket(zmq.ROUTER)
        self.sock.setsockopt(zmq.LINGER, 0)
        self.sock.setsockopt(zmq.ROUTER_MANDATORY, 0)
        self.sock.bind(bind)
        self.endpoint = self.sock.getsockopt_string(zmq.LAST_ENDPOINT)
        #: the socket's readiness poll, made once (`wire.zmq_poll` takes this list as it is)
        self._pollin = [(self.sock, wire._POLLIN)]
        self.handlers: dict[str, Callable[[dict, Pending], object]] = {}
        #: the schema's reply type of each request type (`Schema.reply_type`), looked up once
        self._reply_of = {t: spec.get("reply") for t, spec in schema.types.items()}
        #: per request type, the message types it may carry attached (`on`)
        self.attachable: dict[str, frozenset] = {}
        self.rejected = 0          # requests refused with an error reply
        self.handled = 0           # requests answered normally
        self.stopping = False
        self.log = log or (lambda s: print(f"[{self.name}] {s}", file=sys.stderr, flush=True))
        self._last_seq: dict[bytes, int] = {}   # peer identity -> last seq seen
        self.on("ping", lambda msg, p: {"type": "pong", "service": self.name, "pid": os.getpid()})
        self.on("stats", lambda msg, p: {"type": "service_stats", "service": self.name,
                                         "handled": self.handled, "rejected": self.rejected})
        self.on("shutdown", self._on_shutdown)
        self.on_shutdown: Callable[[], None] | None = None
        #: Set when several services share one process and one thread (the
        #: in-process engine, `bridge.inproc.Group`): `poll` then serves all of them.
        self.group = None
        #: the lockstep ring (`open_ring`): the `bridge.client.Sender` to the next
        #: hop, and the one to the ring's owner (the world), where a refused
        #: one-way message's ``error`` goes; None without a ring
        self.ring = None
        self.ring_owner = None
        #: ``refused_oneway(error)``: where the ``error`` of a refused one-way
        #: message goes instead of back to its sender's socket (a ring's owner
        #: sets it to stop its run; `open_ring` sets it to send to the owner)
        self.refused_oneway: Callable[[dict], None] | None = None
        #: one-way messages through `_handle_oneway` (fewer calls); False: through
        #: the general path of `handle_frames`, the reference it must agree with
        self.oneway_shortcut = True
        #: the shortcut's usual case in one C call (`bridge.oneway.receive`, when
        #: built and not switched off); False: `_handle_oneway`, its reference.
        #: The C call checks the attached types and hands the message to its
        #: handler as `attached_refusal` and `dispatch` do, so a subclass with
        #: one of those (or a `_handle_oneway`) of its own keeps the Python path
        cls = type(self)
        self.oneway_compiled = (cls.dispatch is Service.dispatch and cls.attached_refusal is Service.attached_refusal
                                and cls._handle_oneway is Service._handle_oneway)
        #: a request from the socket and a reply in one C call each
        #: (`bridge.reqrep`, when built and not switched off); False: the
        #: Python paths, their reference. The C receive hands the request to
        #: its handler as `dispatch` does, so a subclass with a `dispatch` of
        #: its own keeps the Python path
        self.reqrep_compiled = _reqrep.receive is not None and cls.dispatch is Service.dispatch

    # -- registration ---------------------------------------------------
    def on(self, msg_type: str, handler: Callable[[dict, Pending], object], attached: tuple = ()) -> None:
        """Register ``handler(msg, pending) -> reply dict | DEFER`` for a type.

        ``attached``: the message types a request of this type may carry
        attached (the handler finds them in ``pending.attached``); any other
        attached message gets the request refused.
        """
        self.schema.fields(msg_type)   # raises for a type the schema lacks
        for t in attached:
            self.schema.fields(t)
        self.handlers[msg_type] = handler
        self.attachable[msg_type] = frozenset(attached)

    def install_signal_handlers(self, interrupt: bool = False) -> None:
        """SIGTERM and SIGINT make the loop stop at its next poll.

        Parameters
        ----------
        interrupt : bool
            Also raise `SystemExit` at once, to break out of a blocking
            request to another service (the caller's ``finally`` flushes its
            logs); for services that are clients of others.
        """
        def _stop(signum, frame):
            self.stopping = True
            if interrupt:
                raise SystemExit(0)
        signal.signal(signal.SIGTERM, _stop)
        signal.signal(signal.SIGINT, _stop)

    # -- replies --------------------------------------------------------
    def reply(self, pending: Pending, reply: dict, attach: list | None = None) -> None:
        """Send the reply to a (possibly deferred) request.

        The reply is validated against the schema; a reply that fails
        validation is a bug of this service and is replaced by an ``error``.
        ``attach``: messages (dicts, each with its ``type``; ``seq`` is the
        request's) sent attached to the reply, each validated too; a caller in
        this process (`Pending.local`) gets them as validated copies.
        """
        if self.reqrep_compiled and _reqrep.reply(self, pending, reply, attach) is None:
            return                             # the usual reply, in one C call (bridge/_reqrep.c)
        reply = dict(reply)
        seq = reply["seq"] = pending.seq
        expected = self._reply_of.get(pending.request_type)
        local = pending.local
        if local is not None:                  # a caller in this process (bridge.inproc)
            attached = None
            try:
                self._check_answers(pending, reply, expected)
                reply = validate(reply, self.schema)
                if attach:
                    attached = []
                    for m in attach:
                        m = dict(m)
                        m["seq"] = seq
                        attached.append(validate(m, self.schema))
            except SchemaError as exc:
                reply, attached = self._internal_error(pending, exc), None
            if attached:
                local(reply, attached)
            else:
                local(reply)
            return
        try:
            self._check_answers(pending, reply, expected)
            data = encode(reply, self.schema)
            frames = pending.envelope + [data]
            if attach:
                frames.append(wire.ATTACHED)
                for m in attach:
                    m = dict(m)
                    m["seq"] = pending.seq
                    frames.append(encode(m, self.schema))
        except SchemaError as exc:
            frames = pending.envelope + [encode(self._internal_error(pending, exc), self.schema)]
        try:
            wire.send_frames(self.sock, frames)
        except zmq.ZMQError as exc:   # peer gone: nothing to do, it will retry
            self.log(f"reply to {pending.request_type} not sent: {exc}")

    @staticmethod
    def _check_answers(pending: Pending, reply: dict, expected: str | None) -> None:
        """Raise `SchemaError` unless ``reply`` is of the request's reply type
        (``expected``, the schema's) or an ``error``."""
        if reply.get("type") not in (expected, "error"):
            raise SchemaError(f"reply type {reply.get('type')!r} does not answer "
                              f"{pending.request_type}", "type")

    def _internal_error(self, pending: Pending, exc: SchemaError) -> dict:
        """The ``error`` reply that replaces an invalid reply of this service (a
        bug of the service, logged), so the caller still gets an answer."""
        self.log(f"internal: invalid reply to {pending.request_type}: {exc}")
        return error_reply(pending.seq, f"internal error: {exc.reason}", exc.field)

    def _refuse(self, envelope: list, seq: int, reason: str, field_name: str = "") -> None:
        self.rejected += 1
        self.log(f"refused: {reason}" + (f" (field {field_name})" if field_name else ""))
        if self.refused_oneway is not None and envelope[-1] == wire.ONEWAY:
            # a one-way message has no caller waiting: the error goes where the
            # ring's owner wants it (docs/INTERFACES.md, "The lockstep ring")
            self.refused_oneway(error_reply(seq, reason, field_name))
            return
        data = encode(error_reply(seq, reason, field_name), self.schema)
        try:
            wire.send_frames(self.sock, envelope + [data])
        except zmq.ZMQError:
            pass

    # -- the loop -------------------------------------------------------
    def handle_frames(self, frames: list) -> None:
        """Validate and dispatch one received multipart message."""
        n = len(frames)
        if n > 2 and frames[1] == wire.ONEWAY and frames[2] != wire.ATTACHED and (
                n == 3 or frames[3] == wire.ATTACHED) and self.oneway_shortcut:
            # the usual one-way message of the lockstep ring, [identity, ONEWAY,
            # message, ATTACHED, ...]: what `wire.split_attached` would find,
            # without its call (a ping never comes this way); compiled, unless
            # it is not usual (declined before anything changed: then in Python)
            receive = _oneway.receive
            if receive is None or not self.oneway_compiled or receive(self, frames) is NotImplemented:
                self._handle_oneway(frames, frames[4:])
            return
        # any other message (and every one with `oneway_shortcut` off: the reference);
        # a usual request in one C call (declined before anything changed: then in Python)
        if self.reqrep_compiled and _reqrep.receive(self, frames) is True:
            return
        i, extra = wire.split_attached(frames)
        if i < 1:
            self.rejected += 1
            return                      # no envelope: nowhere to reply
        envelope, payload = frames[:i], frames[i]
        # [identity, ONEWAY, message, ...]: a one-way message (bridge.client.Sender),
        # whose frames may be binary (bridge/ringframe.py)
        oneway = i == 2 and envelope[1] == wire.ONEWAY
        dec = _decode_oneway if oneway else decode
        try:
            msg = dec(payload, self.schema)
        except SchemaError as exc:
            seq = _salvage_seq(payload, oneway)
            self._refuse(envelope, seq, exc.reason, exc.field)
            return
        attached = passed = ()
        if extra:
            if oneway:
                extra, passed = wire.split_passed(extra)
            if len(extra) + len(passed) > wire.MAX_ATTACHED:
                self._refuse(envelope, msg["seq"], f"more than {wire.MAX_ATTACHED} attached messages")
                return
            try:
                attached = [dec(a, self.schema) for a in extra]
            except SchemaError as exc:
                self._refuse(envelope, msg["seq"], f"attached message: {exc.reason}", exc.field)
                return
            reason = self.attached_refusal(msg["type"], attached)
            if reason is not None:
                self._refuse(envelope, msg["seq"], reason, "type")
                return
        # a peer's sequence numbers must grow: a replayed or out-of-order request is
        # refused (a Lazy Pirate retry comes on a fresh socket, i.e. a new identity)
        peer = envelope[0]
        last = self._last_seq.get(peer)
        if last is not None and msg["seq"] <= last:
            self._refuse(envelope, msg["seq"], f"replayed or out-of-order seq {msg['seq']} "
                         f"(last was {last})", "seq")
            return
        if last is None and len(self._last_seq) >= SEQ_MEMORY_PEERS:
            self._last_seq.pop(next(iter(self._last_seq)))
        self._last_seq[peer] = msg["seq"]
        self.dispatch(msg, Pending(envelope, msg["seq"], msg["type"], attached=attached, oneway=oneway,
                                   passed=passed))

    def _handle_oneway(self, frames: list, extra: list) -> None:
        """`handle_frames` of a one-way message ``[identity, ONEWAY, message,
        ATTACHED, *extra]`` (``extra`` empty: nothing attached): the same checks
        in the same order, the same refusals, fewer calls (the ring's three
        messages a tick come this way; docs/PERFORMANCE.md 16.svc2)."""
        envelope, payload = frames[:2], frames[2]
        schema = self.schema
        try:
            msg = _decode_oneway(payload, schema)
        except SchemaError as exc:
            self._refuse(envelope, _salvage_seq(payload, True), exc.reason, exc.field)
            return
        seq = msg["seq"]
        attached = passed = ()
        if extra:
            extra, passed = wire.split_passed(extra)
            if len(extra) + len(passed) > wire.MAX_ATTACHED:
                self._refuse(envelope, seq, f"more than {wire.MAX_ATTACHED} attached messages")
                return
            attached = []
            try:
                for a in extra:
                    attached.append(_decode_oneway(a, schema))
            except SchemaError as exc:
                self._refuse(envelope, seq, f"attached message: {exc.reason}", exc.field)
                return
            if attached:
                reason = self.attached_refusal(msg["type"], attached)
                if reason is not None:
                    self._refuse(envelope, seq, reason, "type")
                    return
        peer = frames[0]
        last = self._last_seq.get(peer)
        if last is not None and seq <= last:
            self._refuse(envelope, seq, f"replayed or out-of-order seq {seq} (last was {last})", "seq")
            return
        if last is None and len(self._last_seq) >= SEQ_MEMORY_PEERS:
            self._last_seq.pop(next(iter(self._last_seq)))
        self._last_seq[peer] = seq
        self.dispatch(msg, Pending(envelope, seq, msg["type"], None, None, attached, True, passed))

    def attached_refusal(self, msg_type: str, attached: list) -> str | None:
        """Why a request of ``msg_type`` may not carry the (valid) messages
        ``attached``, or None: each must be of a type registered for it (`on`)."""
        allowed = self.attachable.get(msg_type, ())
        for a in attached:
            if a["type"] not in allowed:
                return f"{msg_type} cannot carry an attached {a['type']}"
        return None

    def dispatch(self, msg: dict, pending: Pending) -> None:
        """Hand a valid request to its handler and send the reply (unless deferred);
        a refusal or a handler's failure is answered with an ``error``."""
        handler = self.handlers.get(msg["type"])
        if handler is None:
            self._refuse_pending(pending, f"{self.name} does not handle {msg['type']}", "type")
            return
        try:
            result = handler(msg, pending)
        except Exception as exc:  # noqa: BLE001 - the service must go on
            # the traceback from the handler's frame on, as `bridge.oneway.receive` gives it
            self._handler_failed(msg, pending, exc, exc.__traceback__.tb_next)
            return
        self.handled += 1
        if result is not DEFER:
            self.reply(pending, result)

    def _handler_failed(self, msg: dict, pending: Pending, exc: Exception, tb="handler") -> None:
        """`dispatch`'s answer to a handler that raised ``exc`` (also called by
        `bridge.oneway.receive`): a refusal for a bad request (`SchemaError`,
        `ValueError`, `KeyError`, `TypeError`), else an internal error, logged
        with its traceback (``tb``: from the handler's frame on; by default
        ``exc.__traceback__``, where the compiled path's starts); an ``error``
        either way."""
        if isinstance(exc, (SchemaError, ValueError, KeyError, TypeError)):
            self._refuse_pending(pending, f"{msg['type']} refused: {exc}", getattr(exc, "field", ""))
            return
        if tb == "handler":
            tb = exc.__traceback__
        tb = "".join(traceback.format_exception(type(exc), exc, tb))
        self.log(f"handler for {msg['type']} failed:\n{tb}")
        self._refuse_pending(pending, f"internal error: {type(exc).__name__}: {exc}")

    def _refuse_pending(self, pending: Pending, reason: str, field_name: str = "") -> None:
        if pending.local is None:
            self._refuse(pending.envelope, pending.seq, reason, field_name)
            return
        self.rejected += 1
        self.log(f"refused: {reason}" + (f" (field {field_name})" if field_name else ""))
        pending.local(error_reply(pending.seq, reason, field_name))

    def poll(self, timeout_ms: int) -> int:
        """Handle every request that arrives within ``timeout_ms``; return the count.

        A service of a `group` serves every service of the group (and their
        idle work) instead."""
        if self.group is not None:
            return self.group.poll(timeout_ms)
        return self.poll_own(timeout_ms)

    def poll_own(self, timeout_ms: int) -> int:
        """`poll` of this service's own socket alone."""
        n = 0
        sock = self.sock
        if wire.zmq_poll(self._pollin, -1 if timeout_ms is None else timeout_ms):
            while True:              # readable: a whole message is waiting
                self.handle_frames(wire.recv_frames(sock))
                n += 1
                if sock.closed or not wire.has_input(sock):
                    break
        return n

    def run(self, idle: Callable[[], None] | None = None, poll_ms: int = 100) -> None:
        """Serve until `stopping` is set (shutdown request or signal).

        Each turn waits up to ``poll_ms`` for a request, handles one, then
        does the idle work: a burst of requests is handled one a turn, so the
        next turn's wait (which returns at once while one is waiting) is the
        only look at the socket per request (`poll` drains a burst, asking the
        socket once more after each). Services of a `group` are served by
        the group's `poll`."""
        sock, pollin = self.sock, self._pollin
        while not self.stopping:
            if self.group is not None:
                self.group.poll(poll_ms)
            elif wire.zmq_poll(pollin, poll_ms) and not sock.closed:
                self.handle_frames(wire.recv_frames(sock))
            if idle is not None and not self.stopping:
                idle()
        self.close()

    # -- the lockstep ring ----------------------------------------------
    def open_ring(self, next_endpoint: str, owner_endpoint: str) -> None:
        """Send on along the lockstep ring (docs/INTERFACES.md): `ring`, a
        `bridge.client.Sender` to ``next_endpoint``, and `ring_owner`, one to
        the ring's owner (the same one when the next hop is the owner), where
        the ``error`` of every refused one-way message goes from now on
        (`refused_oneway`). Opening it again replaces both."""
        from .client import Sender
        self.close_ring()
        self.ring = Sender(next_endpoint, self.schema, context=self.ctx)
        self.ring_owner = self.ring if owner_endpoint == next_endpoint else Sender(
            owner_endpoint, self.schema, context=self.ctx)
        self.refused_oneway = self.ring_error

    def on_ring(self, msg: dict, pending: Pending) -> dict:
        """The handler of a ``ring`` request (the world opens the lockstep ring
        at its start): `open_ring` to its ``next`` and ``owner``; ``ok``."""
        self.open_ring(msg["next"], msg["owner"])
        return {"type": "ok"}

    def on_ring_frames(self, msg: dict, pending: Pending) -> dict:
        """The handler of a ``ring_frames`` request (the world, after `on_ring`):
        its ``layout`` "" sends the ring's messages as JSON, the layout this
        process takes too (`bridge.oneway.FRAMES`, bridge/ringframe.py's
        `DIGEST`) as binary frames; any other layout, or binary frames asked
        of a process without them (not compiled, ``PHOENIX_RING_COMPILED=0``),
        is refused, and the world keeps JSON. ``ok``."""
        layout = msg["layout"]
        if self.ring is None:
            raise ValueError("ring_frames before ring")
        if layout and layout != _oneway.FRAMES:
            raise ValueError(f"binary ring frames {layout!r} not taken here "
                             f"({_oneway.FRAMES or _oneway.FRAMES_REASON})")
        self.ring.layout = bool(layout)
        return {"type": "ok"}

    def ring_error(self, error: dict) -> None:
        """Send ``error`` (an ``error`` message) one way to the ring's owner;
        a send that cannot go is logged (the owner's wait times out). Its seq
        is the refused message's, raised above every seq this sender sent (so
        that the owner's check of growing seqs never refuses it: a refused
        message's seq may be unknown, 0, or replayed)."""
        owner = self.ring_owner
        try:
            owner.send(error, seq=max(error["seq"], owner.last_seq + 1))
        except (SchemaError, zmq.ZMQError) as exc:
            self.log(f"error not sent to the ring's owner: {exc}")

    def close_ring(self) -> None:
        """Close the ring's senders (no ring from now on)."""
        for s in (self.ring, self.ring_owner):      # the same one twice is fine: close is idempotent
            if s is not None:
                s.close()
        self.ring = self.ring_owner = None
        if self.refused_oneway == self.ring_error:
            self.refused_oneway = None

    def _on_shutdown(self, msg: dict, pending: Pending) -> dict:
        self.stopping = True
        if self.on_shutdown is not None:
            self.on_shutdown()
        return {"type": "ok"}

    def close(self) -> None:
        """Close the socket (linger 0) and, if owned, the context with every
        socket still open on it (clients that share the context, see `Client`)."""
        self.close_ring()
        if not self.sock.closed:
            self.sock.close(linger=0)
        if self._own_ctx and not self.ctx.closed:
            self.ctx.destroy(linger=0)

    def announce(self) -> None:
        """Print ``READY <endpoint>`` on stdout for the launcher."""
        print(f"READY {self.endpoint}", flush=True)


_oneway.load(Pending, DEFER, SEQ_MEMORY_PEERS)
_reqrep.load(Pending, DEFER, SEQ_MEMORY_PEERS)


def _decode_oneway(data: bytes, schema=SCHEMA) -> dict:
    """`bridge.schema.decode` of a one-way message's frame, which may also be a
    binary frame of the ring (`bridge.ringframe.decode`)."""
    if data[:1] == b"\x00":
        return ringframe.decode(data, schema)
    return decode(data, schema)


def _salvage_seq(payload: bytes, oneway: bool = False) -> int:
    """Best-effort seq of a refused request so that the client can match the
    error (of a one-way message's binary frame: the seq it holds)."""
    if oneway:
        seq = ringframe.salvage_seq(payload)
        if seq is not None:
            return seq
    import json
    try:
        obj = json.loads(payload.decode("utf-8"), parse_constant=lambda t: None)
        seq = obj.get("seq") if isinstance(obj, dict) else None
        if isinstance(seq, int) and not isinstance(seq, bool) and seq >= 0:
            return seq
    except Exception:  # noqa: BLE001 - garbage in, seq 0 out
        pass
    return 0
