"""The execution level as a service: ``python -m execution.service --run-dir DIR``.

Answers ``nav`` (tactical level: mode, set-point, fix) with ``estimate`` and
``sensors`` (the world, each tick) with ``actuators``. Writes ``fixes.csv``.
In real time a wall-clock watchdog zeroes the thrusters when ticks stop
coming (see `execution.watchdog`); in lockstep the same checks run on
simulated time inside `ExecutionLevel`.
"""

from __future__ import annotations

import argparse
import math
import os
import time

from bridge.runlog import CsvLog
from bridge.service import DEFAULT_BIND, Service

from .level import ExecutionLevel
from .params import load_params

FIX_COLUMNS = ["t_detect", "t_applied", "X_v", "Y_v", "X_hat_before", "Y_hat_before"]


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--bind", default=DEFAULT_BIND, help="endpoint to bind (loopback by default)")
    ap.add_argument("--run-dir", required=True, help="run folder for fixes.csv")
    ap.add_argument("--mode", choices=["lockstep", "realtime"], default="lockstep")
    args = ap.parse_args(argv)

    fixes = CsvLog(os.path.join(args.run_dir, "fixes.csv"), FIX_COLUMNS)
    # the nav watchdog runs on simulated time in lockstep and on the clock in real time
    level = ExecutionLevel(load_params(overrides={"execution": {"clock_mode": args.mode}}), fix_log=fixes.write)
    svc = Service("execution", bind=args.bind)
    phase = {"name": ""}

    def on_nav(msg, pending):
        phase["name"] = msg.get("phase", "")
        est = level.on_nav(msg)
        est["type"] = "estimate"
        return est

    def on_sensors(msg, pending):
        if not msg["gyro_valid"]:
            # the driver flagged a non-finite gyro reading: hand the level what it
            # stands for, so that its gyro watchdog trips
            msg = dict(msg, psi=math.nan, r=math.nan)
        act = level.on_sensors(msg)
        act["type"] = "actuators"
        act["phase"] = phase["name"]
        return act

    svc.on("nav", on_nav)
    svc.on("sensors", on_sensors)
    svc.install_signal_handlers()
    svc.announce()
    idle = None
    if args.mode == "realtime":
        idle = lambda: level.check_watchdog(time.monotonic())  # noqa: E731
    try:
        svc.run(idle=idle, poll_ms=20)
    finally:
        fixes.close()


if __name__ == "__main__":
    main()
