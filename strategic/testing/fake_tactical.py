"""A scripted stand-in for the tactical level, for testing the strategic driver.

Binds a ZeroMQ ROUTER socket on loopback (port chosen by the OS), prints
``READY <endpoint>`` and then answers every ``directive`` request with the
next event of a script, in order.  Every directive received is checked
against bridge/schema.json (bridge.schema.decode) and appended, as one JSON
line, to the record file, so a test can compare what the strategic level
commanded with what it should have.  ``state_query`` is answered with a
fixed ``state`` message.  When the script is exhausted the peer stops
answering (so that a test can see the driver's transport timeout) and exits
after ``--linger-s`` seconds without a request.

Script: a JSON list of partial events, e.g. ``[{"kind": "started", "t": 0.1},
{"kind": "fix", "t": 5.0, "X_v": 2.1, ...}]``; missing event fields are
filled with 0.0 (numbers) or "" (detail).  Nothing received is evaluated.

Usage: python strategic/testing/fake_tactical.py --script FILE --record FILE
"""

from __future__ import annotations

import argparse
import json
import os
import sys

import zmq

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))))
from bridge import schema  # noqa: E402

EVENT_DEFAULTS = {"t": 0.0, "X_v": 0.0, "Y_v": 0.0, "Xdot": 0.0, "Ydot": 0.0,
                  "psi": 0.0, "r": 0.0, "depth": 0.0, "detail": ""}


def full_event(partial: dict, seq: int) -> dict:
    """The scripted event ``partial`` as a complete 'event' message with ``seq``."""
    msg = {"type": "event", "seq": seq}
    msg.update(EVENT_DEFAULTS)
    msg.update(partial)
    return msg


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--script", required=True, help="JSON list of events to send, in order")
    ap.add_argument("--record", required=True, help="JSON-lines file of the directives received")
    ap.add_argument("--linger-s", type=float, default=3.0,
                    help="exit after this many wall seconds without a request (default 3)")
    args = ap.parse_args(argv)
    with open(args.script, encoding="utf-8") as f:
        script = json.load(f)
    if not isinstance(script, list):
        raise SystemExit(f"{args.script}: the script must be a JSON list of events")
    ctx = zmq.Context()
    sock = ctx.socket(zmq.ROUTER)
    sock.setsockopt(zmq.LINGER, 0)
    sock.bind("tcp://127.0.0.1:*")
    print("READY", sock.getsockopt_string(zmq.LAST_ENDPOINT), flush=True)
    i = 0
    with open(args.record, "w", encoding="utf-8") as rec:
        while True:
            if not sock.poll(int(args.linger_s * 1000)):
                break
            frames = sock.recv_multipart()
            envelope, payload = frames[:-1], frames[-1]
            try:
                msg = schema.decode(payload)
            except schema.SchemaError as e:
                reply = {"type": "error", "seq": 0, "reason": str(e), "field": e.field or ""}
                sock.send_multipart(envelope + [json.dumps(reply).encode()])
                continue
            if msg["type"] == "state_query":
                state = {"type": "state", "seq": msg["seq"], "t": 1.5, "action": "hold",
                         "sonar_mode": "sector", "X_hat": 2.0, "Y_hat": -2.0, "psi": 0.0,
                         "r": 0.0, "depth": 0.4, "X_v": 2.01, "Y_v": -2.02,
                         "last_fix_t": 1.2, "fixes": 3, "fault": ""}
                sock.send_multipart(envelope + [schema.encode(state)])
                continue
            if msg["type"] != "directive":
                reply = {"type": "error", "seq": msg["seq"], "reason": "fake tactical: directives only",
                         "field": "type"}
                sock.send_multipart(envelope + [schema.encode(reply)])
                continue
            rec.write(json.dumps(msg) + "\n")
            rec.flush()
            if i >= len(script):
                continue                    # script exhausted: no answer
            sock.send_multipart(envelope + [schema.encode(full_event(script[i], msg["seq"]))])
            i += 1
    sock.close()
    ctx.term()
    return 0


if __name__ == "__main__":
    sys.exit(main())
