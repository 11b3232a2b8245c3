"""The execution level as a service: ``python -m execution.service --run-dir DIR``.

Answers ``nav`` (tactical level: mode, set-point, fix) with ``estimate`` and
``sensors`` (the world, each tick) with ``actuators``. Within a tick the
sensors are always handled first: a nav stamped with a tick whose sensors have
not come yet is held until they have (see docs/INTERFACES.md). Writes ``fixes.csv``.

Parameters: ``config/vehicle.toml`` and the defaults of
`execution.params.ExecutionParams`, changed by ``--param NAME=VALUE``
(repeatable; NAME an ExecutionParams field such as ``lag_compensation`` or
``section.key`` such as ``model.b_x``; VALUE TOML, a bare word is a string)
and, before those, by the environment variable ``PHOENIX_EXECUTION_PARAMS``
(the same items separated by spaces), so that a tool that launches whole
runs (``tools/calibrate_lag.py``) can set them without a launcher option.
In real time a wall-clock watchdog zeroes the thrusters when ticks stop
coming (see `execution.watchdog`); in lockstep the same checks run on
simulated time inside `ExecutionLevel`.
"""

from __future__ import annotations

import argparse
import math
import os
import time
import tomllib

from bridge.runlog import CsvLog
from bridge.service import DEFAULT_BIND, DEFER, Service

from .level import FIX_FIELDS, ExecutionLevel
from .params import load_params

#: Tolerance when comparing a nav's tick time with the last sensors time, s.
T_EPS_S = 1e-9
#: A nav held for its tick's sensors is answered anyway after this long, s
#: (wall clock: the world stopped ticking).
NAV_HOLD_MAX_S = 0.5

FIX_COLUMNS = list(FIX_FIELDS)


#: Environment variable with execution parameter changes (module doc).
PARAMS_ENV = "PHOENIX_EXECUTION_PARAMS"


def parse_params(items) -> dict:
    """``['fix_mode=reset', 'model.b_x=70']`` -> load_params overrides.

    Raises
    ------
    SystemExit
        An item is not NAME=VALUE (the message names it).
    """
    out: dict = {}
    for item in items:
        key, sep, value = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise SystemExit(f"--param {item!r}: expected NAME=VALUE")
        try:
            val = tomllib.loads(f"v = {value}")["v"]
        except tomllib.TOMLDecodeError:
            val = value.strip()
        sec, dot, sub = key.partition(".")
        if dot:
            out.setdefault(sec, {})[sub] = val
        else:
            out.setdefault("execution", {})[key] = val
    return out


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--bind", default=DEFAULT_BIND, help="endpoint to bind (loopback by default)")
    ap.add_argument("--run-dir", required=True, help="run folder for fixes.csv")
    ap.add_argument("--mode", choices=["lockstep", "realtime"], default="lockstep")
    ap.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                    help="change an ExecutionParams field or a vehicle.toml key (section.key), "
                         "e.g. lag_compensation=false")
    args = ap.parse_args(argv)

    overrides = parse_params(os.environ.get(PARAMS_ENV, "").split() + args.param)
    # the nav watchdog runs on simulated time in lockstep and on the clock in real time
    overrides.setdefault("execution", {})["clock_mode"] = args.mode
    params = load_params(overrides=overrides)      # a bad parameter stops here, before any log
    fixes = CsvLog(os.path.join(args.run_dir, "fixes.csv"), FIX_COLUMNS)
    level = ExecutionLevel(params, fix_log=fixes.write)
    svc = Service("execution", bind=args.bind)
    phase = {"name": ""}
    last_sensors_t = [None]          # time of the last sensors tick handled
    waiting_navs: list = []          # (msg, pending, wall time) of navs for a tick not yet sensed

    def answer_nav(msg):
        phase["name"] = msg.get("phase", "")
        est = level.on_nav(msg)
        est["type"] = "estimate"
        return est

    def on_nav(msg, pending):
        # The world sends tick k's sensors at the same time as tick k's sonar, so
        # the nav that the sonar causes may overtake the sensors: it is held until
        # they have been handled, so that every tick is sensors(k) then nav(k),
        # whichever came first (a deterministic order).
        t_last = last_sensors_t[0]
        if t_last is None or msg["t"] > t_last + T_EPS_S:
            waiting_navs.append((msg, pending, time.monotonic()))
            return DEFER
        return answer_nav(msg)

    def release_navs(force_older_than_s=None):
        if not waiting_navs:         # the usual case, twice a tick
            return
        keep = []
        now = time.monotonic()
        for msg, pending, since in waiting_navs:
            t_last = last_sensors_t[0]
            due = t_last is not None and msg["t"] <= t_last + T_EPS_S
            if due or (force_older_than_s is not None and now - since > force_older_than_s):
                svc.reply(pending, answer_nav(msg))
            else:
                keep.append((msg, pending, since))
        waiting_navs[:] = keep

    def on_sensors(msg, pending):
        if not msg["gyro_valid"]:
            # the driver flagged a non-finite gyro reading: hand the level what it
            # stands for, so that its gyro watchdog trips
            msg = dict(msg, psi=math.nan, r=math.nan)
        act = level.on_sensors(msg)
        act["type"] = "actuators"
        act["phase"] = phase["name"]
        last_sensors_t[0] = msg["t"]
        svc.reply(pending, act)
        release_navs()
        return DEFER                 # already answered, before the held navs

    svc.on("nav", on_nav)
    svc.on("sensors", on_sensors)
    svc.install_signal_handlers()
    svc.announce()
    def idle():
        release_navs(force_older_than_s=NAV_HOLD_MAX_S)     # no sensors are coming
        if args.mode == "realtime":
            level.check_watchdog(time.monotonic())
    try:
        svc.run(idle=idle, poll_ms=20)
    finally:
        fixes.close()


if __name__ == "__main__":
    main()
