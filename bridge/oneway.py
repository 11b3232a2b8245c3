"""The lockstep ring's usual one-way message in one compiled call each way.

``bridge/_oneway.c`` (built by ``make lib``) receives a one-way message
(`bridge.service.Service._handle_oneway`: decode, the schema check, the
attached and passed messages, the peer's seq, the `Pending` and the
handler) and sends one (`bridge.client.Sender.send` / ``send_bytes``:
encode, the frames, the send) in one C call, where the Python paths make
some ten calls each (docs/PERFORMANCE.md 17.svc). Whatever is not usual
(a message the compiled schema check does not take as it is, any refusal,
a closed or uncompiled wire) is declined before anything changed, and the
Python path, the reference, runs as before: the same handler calls, the
same refusals and errors to the ring's owner, the same bytes on the wire.

`receive` and `send` are the C functions, or None: not built, switched off
with ``PHOENIX_RING_COMPILED=0``, orjson or the compiled schema check
missing (and `send` alone when the wire is not compiled, bridge/_zmqio.c).
`COMPILED_REASON` says which.

`FRAMES` is what this process offers at the ring's set-up (the ``ring_frames``
request, docs/INTERFACES.md): `bridge.ringframe.DIGEST` when both C functions
are there (they then encode and decode the binary frames of
bridge/ringframe.py), else ``""``: JSON frames only, today's bytes.
"""

from __future__ import annotations

import importlib
import os

from . import ringframe
from . import schema as _schema
from . import wire

#: ``PHOENIX_RING_COMPILED=0``: the ring's one-way messages through the
#: Python paths (the reference) even when ``bridge/_oneway.so`` is built.
COMPILED_ENV = "PHOENIX_RING_COMPILED"

receive = None
send = None
COMPILED_REASON = "not loaded"
#: ``PHOENIX_RING_FRAMES=0``: no binary frames offered at the ring's set-up, so none are
#: sent to or by this process's peers (JSON frames, today's bytes); the compiled receive
#: and send kept (``PHOENIX_RING_COMPILED=0`` turns off both). A binary frame that
#: arrives anyway is still decoded: the layout is this checkout's, and only the
#: negotiation (`bridge.ringframe.DIGEST`) keeps a peer of another layout from sending one.
FRAMES_ENV = "PHOENIX_RING_FRAMES"
#: The binary frames' layout this process takes and sends (`bridge.ringframe.DIGEST`),
#: or "" (not compiled, ``PHOENIX_RING_COMPILED=0`` or ``PHOENIX_RING_FRAMES=0``): JSON frames only.
FRAMES = ""
#: Why `FRAMES` is what it is.
FRAMES_REASON = "not loaded"
#: The compiled check's entries for received messages (`bridge.schema._FAST`'s,
#: copied: the same checks, spec objects whose learned key layout is that of
#: decoded messages; bridge/_schemacheck.c learns one per spec object).
FAST_RECEIVED: dict = {}


def compiled_module(env: str, name: str):
    """``(bridge.<name>, None)``: the compiled module a service's usual path
    may use; or ``(None, why not)``: switched off with ``<env>=0``,
    ``bridge/<name>.so`` not importable, orjson or the compiled schema
    check (``bridge/_schemacheck.so``) missing. Shared by this module and
    `bridge.reqrep`, whose C modules both decode and check with those."""
    if os.environ.get(env, "1") == "0":
        return None, f"Python ({env}=0)"
    try:
        module = importlib.import_module(f"bridge.{name}")
    except ImportError as exc:
        return None, f"Python (bridge/{name}.so not importable: {exc}; `make lib` builds it)"
    if _schema._orjson is None or _schema._accept_spec is None:
        return None, "Python (orjson or bridge/_schemacheck.so missing)"
    return module, None


def load(pending_type, defer, seq_memory: int) -> None:
    """Bind the C functions to bridge.service's `Pending`, `DEFER` and
    `SEQ_MEMORY_PEERS` (``seq_memory``; called once, by bridge.service at its
    import); sets `receive`, `send` and `COMPILED_REASON`."""
    global receive, send, COMPILED_REASON, FRAMES, FRAMES_REASON
    if receive is not None:
        return
    _oneway, why_not = compiled_module(COMPILED_ENV, "_oneway")
    if _oneway is None:
        COMPILED_REASON = FRAMES_REASON = why_not
        return
    # received messages are checked with copies of the entries (other objects,
    # the same checks), so that they learn a key layout of their own (bridge/_service_capi.h, svc_decode_usual)
    FAST_RECEIVED.update({t: tuple(list(spec)) for t, spec in _schema._FAST.items()})
    # sends go through bridge/_zmqio.c when the wire is compiled (else send declines)
    api = wire._zmqio.C_API if wire._zmqio is not None else None
    _oneway.init(loads=_schema._orjson.loads, dumps=_schema._orjson.dumps,
                 accept_spec=_schema._accept_spec, fast=_schema._FAST, fast_received=FAST_RECEIVED,
                 schema=_schema.SCHEMA,
                 pending_type=pending_type, defer=defer, oneway=wire.ONEWAY, attached=wire.ATTACHED,
                 passed=wire.PASSED, max_bytes=_schema.SCHEMA.max_message_bytes,
                 max_attached=wire.MAX_ATTACHED, seq_memory=seq_memory, zmqio_api=api,
                 layouts=tuple(ringframe.LAYOUTS.values()), max_string=_schema.SCHEMA.max_string,
                 max_list=_schema.SCHEMA.max_list)
    # without the compiled wire every send would decline at once: Python only, no C call first
    receive, send = _oneway.receive, (_oneway.send if api is not None else None)
    COMPILED_REASON = "bridge/_oneway.c" + ("" if api is not None else " (receive only: the wire is not compiled)")
    # binary frames only when this process both sends and receives them compiled
    if os.environ.get(FRAMES_ENV, "1") == "0":
        FRAMES_REASON = f"JSON ({FRAMES_ENV}=0)"
    elif send is None or not _oneway.frames_on():
        FRAMES_REASON = "JSON (" + ("the wire is not compiled" if send is None else
                                    "not a little-endian host, or a ring type beyond bridge/_oneway.c's "
                                    "limits: RF_MAX_TYPES, RF_MAX_FIELDS, RF_MAX_ENUM") + ")"
    else:
        FRAMES, FRAMES_REASON = ringframe.DIGEST, f"binary ({ringframe.DIGEST}, bridge/ringframe.py)"

