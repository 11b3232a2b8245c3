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
    #: at close, how long the last queued messages may still take to leave, ms
    #: (the run's last ticks reach a view; bounded, so a view that is gone
    #: delays a level's exit by at most this)
    LINGER_MS = 500

    def __init__(self, ctx, endpoints: str):
        self.sock = ctx.socket(zmq.PUB)
        self.sock.setsockopt(zmq.LINGER, self.LINGER_MS)
        self.sock.setsockopt(zmq.SNDHWM, self.SNDHWM)
        for ep in endpoints.split(","):
            self.sock.connect(ep)

    def publish(self, msg: dict) -> bool:
        """Send ``msg`` (``seq`` added when missing); False when it was dropped
        (the view is behind, or a value the schema refuses, e.g. non-finite)."""
        msg.setdefault("seq", 0)
        try:
            wire.send(self.sock, encode(msg), wire.NOBLOCK)
        except (zmq.Again, SchemaError):
            return False
        return True

    def close(self) -> None:
        self.sock.close(self.LINGER_MS)
