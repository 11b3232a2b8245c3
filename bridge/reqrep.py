"""A service's usual request received, and its usual reply sent, in one compiled call each.

``bridge/_reqrep.c`` (built by ``make lib``) receives a request that came
on a service's socket (`bridge.service.Service.handle_frames`' general
path: decode, the schema check, the peer's seq, the `Pending`, the handler
as `Service.dispatch` calls it) and sends a reply (`Service.reply`: the
copy with the seq, the reply type's check, the schema check, then the
caller in this process, or the encoded frames on the socket) in one C call
each, where the Python paths make some ten calls each (docs/PERFORMANCE.md
18.xchg: the strategic level's directive and the event that answers it,
the launcher's status). Whatever is not usual (a message the compiled
check does not take as it is, any refusal, attached messages on a
request, a reply that would be normalised or replaced by an internal
error, an uncompiled wire) is declined before anything changed, and the
Python path, the reference, runs as before: the same handler calls, the
same refusals, errors, counters and log lines, the same bytes on the wire.

`receive` and `reply` are the C functions, or None: not built, switched
off with ``PHOENIX_REQREP_COMPILED=0``, orjson or the compiled schema check
missing. `COMPILED_REASON` says which.
"""

from __future__ import annotations

import zmq

from . import oneway as _oneway
from . import schema as _schema
from . import wire

#: ``PHOENIX_REQREP_COMPILED=0``: requests and replies through the Python
#: paths (the reference) even when ``bridge/_reqrep.so`` is built.
COMPILED_ENV = "PHOENIX_REQREP_COMPILED"

receive = None
reply = None
COMPILED_REASON = "not loaded"


def load(pending_type, defer, seq_memory: int) -> None:
    """Bind the C functions to bridge.service's `Pending`, `DEFER` and
    `SEQ_MEMORY_PEERS` (``seq_memory``; called once, by bridge.service at its
    import, after `bridge.oneway.load`); sets `receive`, `reply` and
    `COMPILED_REASON`."""
    global receive, reply, COMPILED_REASON
    if receive is not None:
        return
    _reqrep, why_not = _oneway.compiled_module(COMPILED_ENV, "_reqrep")
    if _reqrep is None:
        COMPILED_REASON = why_not
        return
    # decoded messages are checked with the one-way path's copies of the
    # entries (their own learned key layout, bridge/_service_capi.h says why)
    received = _oneway.FAST_RECEIVED or {t: tuple(list(spec)) for t, spec in _schema._FAST.items()}
    # a reply to a socket goes through bridge/_zmqio.c when the wire is
    # compiled; without it such a reply declines (the caller in this process
    # still takes the compiled way)
    api = wire._zmqio.C_API if wire._zmqio is not None else None
    _reqrep.init(loads=_schema._orjson.loads, dumps=_schema._orjson.dumps, accept_spec=_schema._accept_spec,
                 fast=_schema._FAST, fast_received=received, schema=_schema.SCHEMA, pending_type=pending_type,
                 defer=defer, oneway=wire.ONEWAY, attached=wire.ATTACHED, zmq_error=zmq.ZMQError,
                 max_bytes=_schema.SCHEMA.max_message_bytes, seq_memory=seq_memory, zmqio_api=api)
    if not _reqrep.pending_slots():
        COMPILED_REASON = "Python (bridge.service.Pending is not the eight-slot class bridge/_reqrep.c reads)"
        return
    receive, reply = _reqrep.receive, _reqrep.reply
    COMPILED_REASON = "bridge/_reqrep.c" + ("" if api is not None else " (socket replies in Python: the wire is not compiled)")
