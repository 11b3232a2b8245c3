"""The bridge within one process: services that call each other's handlers directly.

The in-process engine (`engine.inproc`, ``make mission ENGINE=inproc``) runs
the world, the tactical level and the execution level in one Python process
and one thread. Each level keeps its own `bridge.service.Service` (its socket
still answers ``ping``, the launcher's ``status``, ``shutdown``, and the
strategic level's ``directive``, which still comes over ZeroMQ from
SWI-Prolog), but the per-tick requests between the three levels go through a
`LocalClient` instead of a socket. A `LocalClient` has the interface of
`bridge.client.Client` (``send_request``, ``wait_reply``, ``request``,
``close``), so the levels' services use it without knowing.

The order is the lockstep choreography's (docs/INTERFACES.md), and it comes
from the services' own code, not from here:

- ``send_request`` validates the request against the schema (as
  `bridge.schema.encode` does before a send) and queues it on the `Group`;
  nothing is handled yet, as nothing is read before the peer polls;
- ``wait_reply`` hands the queued requests, first sent first, to their
  services' `Service.dispatch` (the same handler table, error replies and
  deferred replies as a request from the socket) until the awaited reply has
  come. A request sent by a handler while it runs (the tactical level's
  ``nav`` with a fix) joins the end of the queue and is handled when that
  handler waits for it;
- messages attached to a request or a reply (docs/INTERFACES.md, "Attached
  messages") cross as on the wire: each one validated where the wire encodes
  or decodes it, refused by the receiving service with the same ``error``
  (`Service.attached_refusal`), and a copy for its receiver. So the world
  relays the execution level's estimate and the tactical level's nav in
  lockstep exactly as with the services ("One lockstep tick": ``sensors``
  with the previous tick's nav and an ``estimate_query`` attached, then
  ``sonar`` with the estimate attached, the nav coming back with the
  ``head_command``), and the levels' calls come in the same order: sensors(k),
  nav(k), sensors(k+1);
- a reply that a handler defers (the tactical level holds the world's
  ``head_command`` while the strategic level decides) is delivered when the
  service calls `Service.reply` (``Pending.local``); meanwhile the waiting
  call serves every socket of the group and every service's idle work, so the
  strategic level's directive comes in, and the launcher's ``status`` and
  ``ping`` are answered, exactly as the world's ``serve=`` wait does;
- every reply is validated against the schema (`Service.reply`), and every
  message that crosses is a copy (its lists too), so no level holds a
  reference into another's data, as on the wire.

What is not done in-process: encoding to bytes (a float survives JSON
unchanged, tested bit for bit in tests/test_bridge_python.py, so the data are
the same), the size limit of a message on the wire, and the sequence-number
replay check (a replay needs a network); see docs/ENGINES.md.
"""

from __future__ import annotations

import collections
import itertools
import time
from typing import Callable

from . import wire
from .client import SERVE_SLICE_MS, BridgeAborted, BridgeRefused, BridgeTimeout
from .schema import SCHEMA, Schema, SchemaError, decode, validate
from .service import Pending, Service

__all__ = ["Group", "LocalClient", "LocalCall", "Received", "VALIDATE"]

#: A zero-timeout `Group.poll` (the world's loop makes one before every tick)
#: looks at the sockets and runs the idle work at most this often, s: what
#: they serve (the launcher's status every 0.1 s, pings, the tactical level's
#: 0.5 s heartbeat) needs no more, and a lockstep tick is far shorter than
#: this (its time, dated: docs/PERFORMANCE.md section 12, ``tick_us_inproc``),
#: so most ticks skip the look. A
#: poll that may wait (a held reply) always looks.
ZERO_POLL_PERIOD_S = 0.002
#: Validate every request that crosses in-process against the schema, as
#: encoding does on the wire (replies are always validated, by
#: `Service.reply`). The compiled check is cheap next to a tick (its cost,
#: dated: docs/PERFORMANCE.md sections 2 and 9).
VALIDATE = True


#: The list fields of each message type that has some (the only values a
#: message shares by reference).
_LISTS = {t: names for t, spec in SCHEMA.types.items()
          if (names := tuple(n for n, f in spec["fields"].items() if f["type"] == "float_list"))}


def _own_lists(msg: dict) -> dict:
    """``msg`` (a dict of its own already) with lists of its own, as a receiver gets
    it off the wire; returned."""
    for k in _LISTS.get(msg["type"], ()):
        v = msg.get(k)
        if type(v) is list:
            msg[k] = v.copy()
    return msg


class Group:
    """The services of one process, served by one thread.

    Parameters
    ----------
    services : list of Service
        Each one's `Service.group` is set to this group, so a `Service.poll`
        of any of them (the world's loop polls its own) serves all.
    idles : list of (Service, callable)
        Each service's idle work (``idle()``), called after every poll, as the
        service's own ``run(idle=...)`` loop would.
    """

    def __init__(self, services: list[Service], idles: list[tuple[Service, Callable[[], None]]] | None = None):
        self.services = list(services)
        self.idles = list(idles or [])
        self.queue: collections.deque = collections.deque()   # (service, msg, pending)
        self._socks = [(s.sock, wire._POLLIN) for s in self.services]
        self._by_sock = {s.sock: s for s in self.services}
        self._next_zero_poll = 0.0
        for s in self.services:
            s.group = self

    def client(self, service: Service, owner: Service | None = None, timeout_s: float | None = 2.5,
               schema: Schema = SCHEMA) -> "LocalClient":
        """A `LocalClient` of ``owner`` whose requests go to ``service`` (both of the group)."""
        for s in (service, owner):
            if s is not None and s not in self.services:
                raise ValueError(f"{s.name} is not in this group")
        return LocalClient(self, service, owner=owner, timeout_s=timeout_s, schema=schema)

    def run_one(self) -> bool:
        """Dispatch the oldest queued request; False if none was queued."""
        if not self.queue:
            return False
        svc, msg, pending = self.queue.popleft()
        svc.dispatch(msg, pending)
        return True

    def poll(self, timeout_ms: int, skip: Service | None = None) -> int:
        """Handle the queued requests, then every request that reaches any socket
        of the group within ``timeout_ms``; then the idle work. Returns the
        number of socket requests handled.

        ``skip``: a service that is inside a handler, waiting for a peer
        without serving (a blocking request in its own process): neither its
        socket nor its idle work is served meanwhile, as in its own process."""
        while self.queue:
            self.run_one()
        if timeout_ms == 0:
            now = time.monotonic()
            if now < self._next_zero_poll:
                return 0
            self._next_zero_poll = now + ZERO_POLL_PERIOD_S
        n = 0
        socks = self._socks if skip is None else [p for p in self._socks if p[0] is not skip.sock]
        ready = wire.zmq_poll(socks, -1 if timeout_ms is None else timeout_ms) if socks else []
        for sock, _ev in ready:
            svc = self._by_sock[sock]
            while not sock.closed:
                svc.handle_frames(wire.recv_frames(sock))
                n += 1
                if sock.closed or not wire.has_input(sock):
                    break
        for svc, idle in self.idles:
            if svc is not skip:
                idle()
        return n

    def stopping(self) -> bool:
        """Some service of the group was told to stop (shutdown request, signal)."""
        return any(s.stopping for s in self.services)


class Received:
    """A message received attached to a reply in-process (`LocalCall.attached`):
    what the bytes of `bridge.client.Call.attached` are on the wire. It was
    validated when the replying service attached it (`Service.reply`, where
    the wire encodes it); passed on attached to another request it goes as it
    is, seq and all, and its receiver gets a copy of its own."""

    __slots__ = ("msg",)

    def __init__(self, msg: dict):
        self.msg = msg


class LocalCall:
    """A request in flight in-process (see `LocalClient.send_request`).

    ``attached``: once answered, the messages attached to the reply, each a
    `Received` (pass them on attached to another request, or read ``.msg``).
    """

    __slots__ = ("msg_type", "seq", "timeout", "reply", "attached")

    def __init__(self, msg_type: str, seq: int, timeout):
        self.msg_type, self.seq, self.timeout = msg_type, seq, timeout
        self.reply = None
        self.attached = []

    def deliver(self, reply: dict, attached: list | None = None) -> None:
        # `Service.reply` made the dicts (and validation may have); the lists may be the handler's
        self.reply = _own_lists(reply) if reply["type"] in _LISTS else reply
        if attached:
            got = []                    # a loop, not a comprehension: one frame fewer a reply
            for m in attached:
                got.append(Received(_own_lists(m) if m["type"] in _LISTS else m))
            self.attached = got


#: Messages attached as bytes (a sender's pre-encoded constant, e.g. the world's
#: ``estimate_query``), decoded and validated once: bytes -> validated dict.
_DECODED: dict = {}
#: At most this many distinct bytes are remembered (a constant or two in practice).
_DECODED_MAX = 64


def _decoded(data: bytes, schema: Schema) -> dict:
    """``data`` decoded and validated (`bridge.schema.decode`, so an invalid
    one raises its `SchemaError`), from `_DECODED` when seen before."""
    if schema is not SCHEMA:
        return decode(data, schema)
    msg = _DECODED.get(data)
    if msg is None:
        msg = decode(data, schema)
        if len(_DECODED) >= _DECODED_MAX:
            _DECODED.pop(next(iter(_DECODED)))
        _DECODED[data] = msg
    return msg


class _Refusal:
    """Stands for a service in the group's queue when a request must be refused
    before its handler (attached messages it may not carry), as the receiving
    service refuses it on the wire (`Service.handle_frames`)."""

    __slots__ = ("service", "reason", "field")

    def __init__(self, service: Service, reason: str, field: str):
        self.service, self.reason, self.field = service, reason, field

    def dispatch(self, msg: dict, pending: Pending) -> None:
        self.service._refuse_pending(pending, self.reason, self.field)


class LocalClient:
    """`bridge.client.Client`'s interface to a service of the same `Group`.

    ``owner``: the service whose code makes the requests (None: none of the
    group); ``timeout_s`` is the wall-clock wait for a deferred reply
    (``None``: for ever); a request nobody holds is answered without waiting.
    """

    #: `send_request` takes ``attach``, as `bridge.client.Client`'s does (so the
    #: world relays the estimate and the nav in lockstep, docs/INTERFACES.md)
    attaches = True

    def __init__(self, group: Group, service: Service, owner: Service | None = None,
                 timeout_s: float | None = 2.5, schema: Schema = SCHEMA):
        self.group = group
        self.service = service
        self.owner = owner
        self.endpoint = f"inproc:{service.name}"
        self.timeout_s = timeout_s
        self.schema = schema
        self._seq = itertools.count(1)

    def send_request(self, msg_type: str, timeout_s: float | None | str = "default", attach: list | None = None,
                     **fields) -> LocalCall:
        """Queue a request (validated as `bridge.schema.encode` would); return its call.

        ``attach``: messages attached to the request (docs/INTERFACES.md), as
        `bridge.client.Client.send_request` takes them: a dict (a copy, given
        the request's ``seq``, validated now as encoding would), the bytes of
        a message (decoded and validated, as its receiver would on the wire)
        or a `Received` of a reply (passed on as it is). The receiving
        service refuses, with an ``error`` reply, more than `wire.MAX_ATTACHED`
        of them or one of a type it does not take with ``msg_type``, as on
        the wire.

        Raises
        ------
        SchemaError
            The request, or a dict or bytes attached to it, does not conform
            (nothing is queued), as on the wire.
        """
        seq = next(self._seq)
        msg = {"type": msg_type, "seq": seq, **fields}
        if VALIDATE:
            msg = validate(msg, self.schema)
        call = LocalCall(msg_type, seq, self.timeout_s if timeout_s == "default" else timeout_s)
        if msg_type in _LISTS:
            msg = _own_lists(msg)
        svc = self.service
        attached = ()
        if attach:
            # the receiver's checks as on the wire (`Service.handle_frames`), the first
            # failing one refusing: how many; each one valid; each of a type it takes
            allowed = svc.attachable.get(msg_type, ())
            attached = []
            bad_msg = bad_type = None
            for m in attach:
                tm = type(m)
                if tm is Received:
                    m = m.msg.copy()
                elif tm is bytes:
                    try:
                        m = _decoded(m, self.schema).copy()
                    except SchemaError as exc:
                        if bad_msg is None:
                            bad_msg = (f"attached message: {exc.reason}", exc.field)
                        continue
                else:
                    m = dict(m)
                    m["seq"] = seq
                    m = validate(m, self.schema)
                t = m["type"]
                if t in _LISTS:
                    m = _own_lists(m)
                if t not in allowed and bad_type is None:
                    bad_type = (svc.attached_refusal(msg_type, (m,)), "type")
                attached.append(m)
            refusal = ((f"more than {wire.MAX_ATTACHED} attached messages", "")
                       if len(attach) > wire.MAX_ATTACHED else bad_msg or bad_type)
            if refusal is not None:
                svc = _Refusal(svc, *refusal)
        self.group.queue.append((svc, msg, Pending(None, seq, msg_type, 0.0, call.deliver, attached)))
        return call

    def wait_reply(self, call: LocalCall, serve=None) -> dict:
        """Run the group until ``call`` is answered; return the reply.

        While the reply is deferred, the group is served: with ``serve`` (the
        world's wait, which answers its own socket meanwhile) every socket and
        idle of the group; without, every one but the owner's (a blocking
        request: the owner's process serves nothing while it waits).

        Raises
        ------
        BridgeTimeout
            A deferred reply did not come within the call's timeout.
        BridgeRefused
            The service answered ``error``.
        BridgeAborted
            A service of the group is stopping (shutdown) while the reply waits.
        """
        group = self.group
        queue = group.queue
        deadline = None
        while call.reply is None:
            if queue:                   # `Group.run_one`, inline: the usual case, twice a tick
                svc, msg, pending = queue.popleft()
                svc.dispatch(msg, pending)
                continue
            if serve is not None and group.stopping():
                raise BridgeAborted(f"{self.service.name}: the engine is stopping")
            now = time.monotonic()
            if deadline is None and call.timeout is not None:
                deadline = now + call.timeout
            if deadline is not None and now >= deadline:
                raise BridgeTimeout(self.endpoint, 1, call.msg_type)
            wait_ms = SERVE_SLICE_MS if deadline is None else max(0, min(SERVE_SLICE_MS, int((deadline - now) * 1000)))
            group.poll(wait_ms, skip=None if serve is not None else self.owner)
        reply = call.reply
        if reply["type"] == "error":
            raise BridgeRefused(reply["reason"], reply["field"])
        return reply

    def request(self, msg_type: str, timeout_s: float | None | str = "default", serve=None, **fields) -> dict:
        """`send_request` then `wait_reply`."""
        return self.wait_reply(self.send_request(msg_type, timeout_s, **fields), serve)

    def close(self) -> None:
        """Nothing to release (kept for `Client`'s interface)."""

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
