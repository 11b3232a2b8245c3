"""A minimal live service for tests and benchmarks: answers ping, and
``state_query`` with a fixed, schema-valid state. Run: python -m bridge.echo_service
[--delay-s D] (D delays every reply, to test timeouts)."""

from __future__ import annotations

import argparse
import time

from .service import DEFAULT_BIND, Service


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--bind", default=DEFAULT_BIND)
    ap.add_argument("--delay-s", type=float, default=0.0, help="delay before every reply, s")
    args = ap.parse_args(argv)
    svc = Service("echo", bind=args.bind)

    def state(msg, pending):
        if args.delay_s:
            time.sleep(args.delay_s)
        return {"type": "state", "t": 0.0, "action": "idle", "sonar_mode": "off",
                "X_hat": 0.0, "Y_hat": 0.0, "psi": 0.0, "r": 0.0, "depth": 0.0,
                "X_v": 0.0, "Y_v": 0.0, "last_fix_t": -1.0, "fixes": svc.handled, "fault": ""}

    def ping(msg, pending):
        if args.delay_s:
            time.sleep(args.delay_s)
        return {"type": "pong", "service": "echo", "pid": __import__("os").getpid()}

    svc.on("state_query", state)
    svc.on("ping", ping)
    svc.install_signal_handlers()
    svc.announce()
    svc.run()


if __name__ == "__main__":
    main()
