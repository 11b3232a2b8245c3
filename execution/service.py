"""The execution level as a service: ``python -m execution.service --run-dir DIR``.

Answers ``nav`` (tactical level: mode, set-point, fix) with ``estimate`` and
``sensors`` (the world, each tick) with ``actuators``. Within a tick the
sensors are always handled first: a nav stamped with a tick whose sensors have
not come yet is held until they have (see docs/INTERFACES.md). In lockstep
the world's ``sensors`` may carry attached the navs of the previous tick
(handled before these sensors) and an ``estimate_query`` (answered after them
by the estimate, attached to the ``actuators``). On the lockstep ring
(docs/INTERFACES.md, "The lockstep ring") the sensors come one way with the
sonar to pass on, and the execution level sends the sonar on to the tactical
level with its estimate and actuators (``ring`` opens it). Writes ``fixes.csv``.

Parameters: ``config/vehicle.toml`` and the defaults of
`execution.params.ExecutionParams`, changed by ``--param NAME=VALUE``
(repeatable; NAME an ExecutionParams field such as ``lag_compensation`` or
``section.key`` such as ``model.b_x_kg_m``; VALUE TOML, a bare word is a string)
and, before those, by the environment variable ``PHOENIX_EXECUTION_PARAMS``
(the same items separated by spaces), so that a tool that launches whole
runs (``tools/calibrate_lag.py``) can set them without a launcher option.
In real time a wall-clock watchdog zeroes the thrusters when ticks stop
coming (see `execution.watchdog`); in lockstep the same checks run on
simulated time inside `ExecutionLevel`.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import time

from run.runlog import CsvLog
from bridge import oneway as _oneway
from bridge.client import Sender
from bridge.service import DEFAULT_BIND, DEFER, Pending, Service
from common.config import parse_assignment

from .level import FIX_FIELDS, ExecutionLevel
from .params import ExecutionParams, ParamsError, load_params

#: Tolerance when comparing a nav's tick time with the last sensors time, s.
T_EPS_S = 1e-9
#: A nav held for its tick's sensors is answered anyway after this long, s
#: (wall clock: the world stopped ticking).
NAV_HOLD_MAX_S = 0.5

FIX_COLUMNS = list(FIX_FIELDS)

try:
    from execution._ringturn import SensorsTurn as _SensorsTurn
except ImportError:              # not built (``make lib``): the Python handler
    _SensorsTurn = None
#: The usual ``sensors`` turn on the lockstep ring in one compiled call
#: (execution/_ringturn.c, `serve_level`'s handler the reference), or None: not
#: built, or switched off with the ring's other compiled paths
#: (``PHOENIX_RING_COMPILED=0``, `bridge.oneway.COMPILED_ENV`).
SENSORS_TURN = _SensorsTurn if os.environ.get(_oneway.COMPILED_ENV, "1") != "0" else None


#: Environment variable with execution parameter changes (module doc).
PARAMS_ENV = "PHOENIX_EXECUTION_PARAMS"


def parse_params(items: list[str]) -> dict:
    """``['current_estimation=false', 'model.b_x_kg_m=70']`` -> `load_params` overrides.

    Values are TOML (numbers, ``inf``, ``true``/``false``, quoted strings); a
    bare word is taken as a string. A plain NAME is an `ExecutionParams`
    field (other than ``vehicle``, ``control``, ``clock_mode``), else
    ``SystemExit`` names it; ``SECTION.KEY`` changes a key of
    config/vehicle.toml's section (``model``, ``heave``, ``thrusters``,
    ``control``, ``execution_model``; checked by `load_params`).

    Returns
    -------
    dict
        ``{'execution': {...}, SECTION: {...}}``.
    """
    known = {f.name for f in dataclasses.fields(ExecutionParams)} - {"vehicle", "control", "clock_mode"}
    out: dict = {"execution": {}}
    for item in items:
        key, val = parse_assignment(item)
        sec, dot, sub = key.partition(".")
        if dot:
            out.setdefault(sec, {})[sub] = val
        elif key not in known:
            raise SystemExit(f"--param {item!r}: unknown ExecutionParams field {key!r}")
        else:
            out["execution"][key] = val
    return out


def changed_params(params: ExecutionParams) -> dict:
    """The execution tunables that differ from their defaults (for the log)."""
    return {f.name: getattr(params, f.name) for f in dataclasses.fields(ExecutionParams)
            if f.name not in ("vehicle", "control") and f.default is not dataclasses.MISSING
            and getattr(params, f.name) != f.default}


def _published(write, ctx, endpoint: str):
    """``write`` (the fixes.csv log), then the same fix as a ``view_fix`` on a
    `bridge.viewpub.ViewPub` connected to the operator's view at ``endpoint``
    (never blocks: a fix the view cannot take is dropped; the log is unchanged)."""
    from bridge.viewpub import ViewPub
    pub = ViewPub(ctx, endpoint)

    def log(row: dict) -> None:
        write(row)
        pub.publish({"type": "view_fix", "seq": 0, **{k: row[k] for k in ("t_detect", "t_applied", "X_v", "Y_v")}})
    return log


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--bind", default=DEFAULT_BIND, help="endpoint to bind (loopback by default)")
    ap.add_argument("--run-dir", required=True, help="run folder for fixes.csv")
    ap.add_argument("--mode", choices=["lockstep", "realtime"], default="lockstep")
    ap.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                    help="change an ExecutionParams field, value in TOML syntax, "
                         "e.g. current_estimation=false or fix_mode='\"reset\"'")
    ap.add_argument("--publish", default=None, metavar="ENDPOINT",
                    help="publish each fix (view_fix) to the operator's view listening there "
                         "(several: comma-separated)")
    args = ap.parse_args(argv)
    svc = Service("execution", bind=args.bind)
    level, fixes = make_level(args.run_dir, args.mode, args.param, log=svc.log,
                              publish=args.publish, ctx=svc.ctx)
    idle = serve_level(svc, level, args.mode)
    svc.install_signal_handlers()
    svc.announce()
    try:
        svc.run(idle=idle, poll_ms=20)
    finally:
        fixes.close()


def make_level(run_dir: str, mode: str, param_items=(), log=None, publish: str | None = None, ctx=None,
               line_mapped=None):
    """The `ExecutionLevel` of a run and its ``fixes.csv`` log (close it at the end).

    ``param_items``: ``NAME=VALUE`` changes of `ExecutionParams` fields
    (`parse_params`; ``SystemExit`` naming a bad one), after those of the
    environment variable `PARAMS_ENV` (blank-separated, for tools that run
    whole missions with a changed execution level, tools/calibrate_lag.py); ``log(text)`` is told
    which fields differ from their defaults; ``publish``: the view endpoints
    each fix is also published to (`_published`, on the ZeroMQ context ``ctx``);
    ``line_mapped``: the compiled row formatter for fixes.csv
    (`run.runlog.CsvLog`'s parameter; the same text), from a caller that
    may import it (the in-process engine).
    """
    overrides = parse_params(os.environ.get(PARAMS_ENV, "").split() + list(param_items))
    # the nav watchdog runs on simulated time in lockstep and on the clock in real time
    overrides["execution"]["clock_mode"] = mode
    try:
        params = load_params(overrides=overrides)
    except (ParamsError, TypeError) as exc:
        raise SystemExit(f"execution.service: {exc}") from None
    fixes = CsvLog(os.path.join(run_dir, "fixes.csv"), FIX_COLUMNS, line_mapped=line_mapped)
    fix_log = fixes.write
    if publish:
        fix_log = _published(fixes.write, ctx, publish)
    level = ExecutionLevel(params, fix_log=fix_log)
    if log is not None:
        changed = changed_params(params)
        log("params changed from the defaults: "
            + (", ".join(f"{k}={v!r}" for k, v in sorted(changed.items())) or "none"))
    return level, fixes


def serve_level(svc: Service, level: ExecutionLevel, mode: str):
    """Register the execution level's ``nav`` and ``sensors`` handlers on
    ``svc``; return the service's idle work (``idle()``: held navs released
    after `NAV_HOLD_MAX_S`, the wall-clock watchdog in real time).

    `main` serves them on the service's socket; the in-process engine
    (`bridge.inproc`) calls the same handlers directly.
    """
    phase = {"name": ""}
    last_sensors_t = [None]          # time of the last sensors tick handled
    waiting_navs: list = []          # (msg, pending, wall time) of navs for a tick not yet sensed

    def answer_nav(msg):
        phase["name"] = msg.get("phase", "")
        est = level.on_nav(msg)
        est["type"] = "estimate"
        return est

    def take_attached_nav(msg):
        # a nav attached to the sensors is not answered: no estimate made
        phase["name"] = msg.get("phase", "")
        level.on_nav(msg, reply=False)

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
        query = False
        if pending.oneway:
            # the lockstep ring (docs/INTERFACES.md): the world's sonar is passed
            # on to the tactical level with the estimate after these sensors and
            # the actuators; checked before the level is touched
            if svc.ring is None:
                raise ValueError("sensors came one way, but no ring is open (send ring first)")
            if len(pending.passed) != 1:
                raise ValueError(f"sensors on the ring pass on one message (the sonar), "
                                 f"not {len(pending.passed)}")
        for att in pending.attached:
            # lockstep (docs/INTERFACES.md): the navs of the previous tick that the
            # tactical level handed to the world come first, as if right after
            # that tick's sensors; an estimate_query is answered after these sensors
            if att["type"] == "nav":
                t_last = last_sensors_t[0]
                if t_last is None or att["t"] > t_last + T_EPS_S:
                    raise ValueError(f"attached nav of t={att['t']!r} is for a tick whose sensors "
                                     f"have not come (last {t_last!r})")
                take_attached_nav(att)
            else:
                query = True
        if not msg["gyro_valid"]:
            # the driver flagged a non-finite gyro reading: hand the level what it
            # stands for, so that its gyro watchdog trips
            msg = dict(msg, psi=math.nan, r=math.nan)
        act = level.on_sensors(msg)
        act["type"] = "actuators"
        act["phase"] = phase["name"]
        last_sensors_t[0] = msg["t"]
        if pending.oneway or query:
            est = level.estimate()
            est["type"] = "estimate"
            if pending.oneway:
                svc.ring.send_bytes(pending.passed[0], pending.seq, attach=[est], passed=[act])
            else:
                svc.reply(pending, act, attach=[est])
        else:
            svc.reply(pending, act)
        if waiting_navs:             # held navs now due (none, the usual case)
            release_navs()
        return DEFER                 # already answered, before the held navs

    def on_ring(msg, pending):
        # the world opens the ring: on to the tactical level; its usual sensors
        # turn compiled from now on (`SENSORS_TURN`, this handler its fall-back
        # for anything unusual), unless the handler was replaced
        reply = svc.on_ring(msg, pending)
        if SENSORS_TURN is not None and svc.handlers.get("sensors") is on_sensors:
            svc.handlers["sensors"] = SENSORS_TURN(
                python=on_sensors, service=svc, level=level, phase=phase, last_t=last_sensors_t,
                waiting=waiting_navs, release=release_navs, defer=DEFER, pending_type=Pending,
                send_bytes=Sender.send_bytes, oneway=_oneway, t_eps=T_EPS_S)
        return reply

    svc.on("nav", on_nav)
    svc.on("sensors", on_sensors, attached=("nav", "estimate_query"))
    svc.on("ring", on_ring)
    svc.on("ring_frames", svc.on_ring_frames)   # and says how its messages travel (JSON or binary)

    def idle():
        release_navs(force_older_than_s=NAV_HOLD_MAX_S)     # no sensors are coming
        if mode == "realtime":
            level.check_watchdog(time.monotonic())
    return idle


if __name__ == "__main__":
    main()
