"""A level's messages for the operator's view (view/): a ZeroMQ PUB socket.

Made only when a view is asked for (a service's ``--publish``). A PUB socket
never blocks the sender: with no view reading, or one that falls `SNDHWM`
messages behind, messages are dropped, so what the level does (and every log)
is the same with or without it.
"""

from __future__ import annotations

import zmq

from . import wire
from .schema import SchemaError, encode


class ViewPub:
    """``publish(msg)`` sends a schema message (bridge/schema.json) to the view's
    SUB endpoints (comma-separated), connected on the ZeroMQ context ``ctx``."""

    #: messages queued for a slow view before newer ones are dropped
    SNDHWM = 2000
    #: at close, how long the last queued messages may still take to leave, ms:
    #: a run's last ticks reach a view that is behind (under load the view
    #: server may not read for a second while a lockstep run ends; with 500 ms
    #: a run lost its last 64 of 791 ticks when the server was held 3 s).
    #: Bounded, so a view that is gone delays a level's exit by at most this;
    #: below the launcher's grace before SIGTERM (`run.launcher.STOP_GRACE_S`)
    LINGER_MS = 1500

    def __init__(self, ctx, endpoints: str):
        self.sock = ctx.socket(zmq.PUB)
        self.sock.setsockopt(zmq.LINGER, self.LINGER_MS)
        self.sock.setsockopt(zmq.SNDHWM, self.SNDHWM)
        for ep in endpoints.split(","):
            self.sock.connect(ep)
        #: messages handed to the socket / dropped (view behind, or refused by the schema)
        self.sent = self.dropped = 0

    def publish(self, msg: dict) -> bool:
        """Send ``msg`` (``seq`` added when missing); False when it was dropped
        (the view is behind, or a value the schema refuses, e.g. non-finite)."""
        msg.setdefault("seq", 0)
        try:
            wire.send(self.sock, encode(msg), wire.NOBLOCK)
        except (zmq.Again, SchemaError):
            self.dropped += 1
            return False
        self.sent += 1
        return True

    def close(self) -> None:
        self.sock.close(self.LINGER_MS)
