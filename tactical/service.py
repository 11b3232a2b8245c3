"""The tactical level as a service: ``python -m tactical.service --mode lockstep``.

Serves three peers on one ROUTER socket:

- the world's ``sonar`` message each tick (answered by ``head_command``);
- the strategic level's ``directive`` (answered by the next ``event``, held
  until one happens);
- ``state_query`` from the console or tests (answered at once);
- the world's ``contact`` (answered ``ok`` at once; a ``contact`` event
  follows with the next tick's events).

and is a client of the execution level (``nav`` -> ``estimate``: at once
when a fix was made or the mode, set-point or phase changed, and at least
every ``--nav-period-ticks`` ticks otherwise; in between the last estimate
stands). When the world's ``sonar`` carries the execution level's estimate
attached (lockstep, docs/INTERFACES.md), a nav without a fix is not sent: that
estimate is its answer, and the nav goes back attached to the
``head_command``, for the world to pass on with the next ``sensors``.
On the lockstep ring (docs/INTERFACES.md, "The lockstep ring") the sonar
comes one way from the execution level, with the estimate and the actuators,
and the head command goes one way to the world (``ring`` opens it).

Lockstep (docs/INTERFACES.md): while the strategic level has an event it has
not answered with its next directive, the reply to the world's tick is held,
so the strategic level sees every event at the simulated time it happened.
Before the strategic level's first directive the first tick is held too. In
real time, events queue and ticks are never held.

When no event has happened for ``--heartbeat-s`` seconds of wall time while a
directive waits, a ``heartbeat`` event answers it, so a waiting strategic level
can tell a live tactical level from a dead one.
"""

from __future__ import annotations

import argparse
import collections
import json
import math
import operator
import os
import time
import types

from bridge import oneway as _oneway
from bridge import reqrep as _reqrep
from bridge.client import Client
from bridge.schema import SchemaError, error_reply
from bridge.service import DEFAULT_BIND, DEFER, Service
from bridge.viewpub import ViewPub
from common.config import parse_assignment

from .errors import TacticalParamError
from .navigator import TacticalNavigator
from .params import TacticalParams

#: Default wall-clock heartbeat period towards a waiting strategic level, s.
HEARTBEAT_S = 0.5
#: Default timeout of one nav request to the execution level, s.
EXECUTION_TIMEOUT_S = 2.0
#: Default longest run of ticks without a nav to the execution level. A nav is
#: sent at once when it carries a fix or a new mode, set-point or phase; in
#: between, the last estimate stands. 5 ticks = 0.5 s, half the execution
#: level's nav watchdog (1 s).
NAV_PERIOD_TICKS = 5
#: File in the run folder with one JSON line per lost target.
LOSSES_FILE = "tactical_losses.jsonl"
#: File in the run folder with one JSON line per planned trajectory (its goal, start, kind, duration).
PLANS_FILE = "tactical_plans.jsonl"
#: Environment variable with TacticalParams changes, ``NAME=VALUE`` separated by spaces (as
#: ``--param``; the command line wins), for tools that start runs through run/supervisor.py.
PARAMS_ENV = "PHOENIX_TACTICAL_PARAMS"

#: ``PHOENIX_XCHG_COMPILED=0``: the event handed over and the directive handled
#: by the Python methods (the reference) even when ``tactical/_xchg.so`` is built.
XCHG_ENV = "PHOENIX_XCHG_COMPILED"

#: The vehicle's state in an event (docs/INTERFACES.md), which a heartbeat
#: and the end repeat from the last event handed over.
_EVENT_STATE = ("t", "X_v", "Y_v", "Xdot", "Ydot", "psi", "r", "depth")

#: The fields of a nav whose change sends it at once (the set-point, mode and
#: phase): one C call makes the key tuple.
_nav_key = operator.itemgetter("mode", "X_com", "Y_com", "psi_com", "depth_com", "phase", "Xdot_com",
                               "Ydot_com", "psidot_com", "Xddot_com", "Yddot_com", "psiddot_com")


class TacticalService:
    """Wires a `TacticalNavigator` to the bridge (see the module docstring)."""

    def __init__(self, mode: str = "lockstep", bind: str = DEFAULT_BIND,
                 heartbeat_s: float = HEARTBEAT_S, execution_timeout_s: float = EXECUTION_TIMEOUT_S,
                 nav_period_ticks: int = NAV_PERIOD_TICKS, params: TacticalParams | None = None,
                 run_dir: str | None = None, publish: str | None = None):
        if nav_period_ticks < 1:
            raise ValueError(f"nav_period_ticks must be at least 1, got {nav_period_ticks}")
        self.nav_period_ticks = nav_period_ticks
        self._last_nav_key = None
        self._ticks_since_nav = 0
        self._last_est = None
        self.mode = mode
        self.heartbeat_s = heartbeat_s
        self.execution_timeout_s = execution_timeout_s
        self.svc = Service("tactical", bind=bind)
        self.nav = TacticalNavigator(params, log=self.svc.log)
        #: one JSON line per lost target (TacticalNavigator.losses), when a run folder is given
        self.losses_path = os.path.join(run_dir, LOSSES_FILE) if run_dir else None
        #: one JSON line per planned trajectory (TacticalNavigator.plans)
        self.plans_path = os.path.join(run_dir, PLANS_FILE) if run_dir else None
        #: the operator's view (``--publish``): each plan (view_plan) and each new phase's
        #: eq 27 completion (view_phase) on a PUB socket; None when no view was asked for
        self.view = ViewPub(self.svc.ctx, publish) if publish else None
        self._view_phase = None
        self.execution: Client | None = None
        self.events: collections.deque = collections.deque()
        self.pending_directive = None      # Pending directive request, waiting for an event
        self.awaiting_ack = True           # hold ticks until the strategic level's first directive
        self.held_tick = None              # (Pending, head_command) held in lockstep
        self.end = False
        self.phase = ""
        self.last_event_wall = time.monotonic()
        self.last_event = None
        s = self.svc
        s.on("peers", self.on_peers)
        # the ring's usual turn in one C call (tactical/_ringturn.c) when built, for
        # this class as it is; else (and for what is not that turn) the Python on_sonar
        turn = _ringturn is not None and type(self) is TacticalService and TacticalService.on_sonar is _PYTHON_ON_SONAR
        #: what handles the ring's sonar: the compiled turn, or why not
        self.sonar_path = "tactical/_ringturn.c" if turn else RINGTURN_REASON if _ringturn is None else "Python"
        s.on("sonar", types.MethodType(_ringturn.on_sonar, self) if turn else self.on_sonar, attached=("estimate",))
        # the exchange with the strategic level in one C call each way (tactical/_xchg.c)
        # when built, for this class as it is; else the Python methods
        compiled = _xchg is not None and type(self) is TacticalService and _PYTHON_XCHG == (
            TacticalService._deliver, TacticalService.on_directive, TacticalService._release_tick)
        #: what hands the events over and handles the directive: the compiled calls, or why not
        self.xchg_path = "tactical/_xchg.c" if compiled else XCHG_REASON if _xchg is None else "Python"
        if compiled:
            self._deliver = types.MethodType(_xchg.deliver, self)
        s.on("directive", types.MethodType(_xchg.directive, self) if compiled else self.on_directive)
        s.on("state_query", self.on_state_query)
        s.on("contact", self.on_contact)
        s.on("ring", s.on_ring)             # the world opens the ring: on to the world itself
        s.on("ring_frames", s.on_ring_frames)   # and says how its messages travel (JSON or binary)
        s.on_shutdown = self.close

    # -- handlers -------------------------------------------------------
    def on_peers(self, msg, pending):
        if self.execution is not None:
            self.execution.close()
        self.execution = Client(msg["execution"], timeout_s=self.execution_timeout_s, retries=0, context=self.svc.ctx)
        return {"type": "ok"}

    def on_sonar(self, msg, pending):
        if self.execution is None:
            raise ValueError("no execution peer yet (send peers first)")
        if pending.oneway:
            # the lockstep ring (docs/INTERFACES.md): the sonar comes from the
            # execution level with its estimate after this tick's sensors and its
            # actuators to pass on to the world; checked before the level is touched
            if self.svc.ring is None:
                raise ValueError("sonar came one way, but no ring is open (send ring first)")
            if len(pending.attached) != 1 or len(pending.passed) != 1:
                raise ValueError("sonar on the ring carries the estimate and passes on the actuators, "
                                 f"not {len(pending.attached)} and {len(pending.passed)} messages")
        nav_req = self.nav.on_sonar(msg)
        nav_req["phase"] = self.phase
        key = _nav_key(nav_req)
        self._ticks_since_nav += 1
        handed = None
        if (nav_req["fix"] or key != self._last_nav_key or self._last_est is None
                or self._ticks_since_nav >= self.nav_period_ticks):
            relayed = pending.attached[0] if pending.attached else None
            if relayed is not None and not nav_req["fix"]:
                # lockstep (docs/INTERFACES.md): the world brought the execution
                # level's estimate after this tick's sensors, which is what the nav
                # would answer (a nav without a fix leaves the estimate as it is);
                # the nav goes back with the head command and on with the next sensors
                self._last_est = relayed
                nav_req["type"] = "nav"
                handed = [nav_req]
            else:
                self._last_est = self.execution.request("nav", **nav_req)
            self._last_nav_key = key
            self._ticks_since_nav = 0
        est = self._last_est
        head, events = self.nav.on_estimate(est)
        if self.nav.losses or self.nav.plans:
            self._write_losses()
        head["type"] = "head_command"
        self.events.extend(events)
        if self.pending_directive is not None and self.events:     # what _deliver needs to act
            self._deliver()
        if self.mode == "lockstep" and self.awaiting_ack and not self.end:
            self.held_tick = (pending, head, handed)
            return DEFER
        head["end"] = self.end
        if pending.oneway:
            self._send_on_ring(pending, head, handed)
            return DEFER                 # sent on
        if handed is not None:
            self.svc.reply(pending, head, attach=handed)
            return DEFER                 # answered
        return head

    def _send_on_ring(self, pending, head, handed) -> None:
        """The lockstep ring's last hop (docs/INTERFACES.md): the head command
        to the world, with the seq of the world's tick, the execution level's
        actuators as they came, and the nav (if any) for the world to pass on
        with the next sensors."""
        try:
            self.svc.ring.send(head, seq=pending.seq, attach=pending.passed, passed=handed or ())
        except SchemaError as exc:       # a bug of this level: the world stops with it
            self.svc.log(f"internal: invalid head_command on the ring: {exc}")
            self.svc.ring_error(error_reply(pending.seq, f"internal error: {exc.reason}", exc.field))

    def on_directive(self, msg, pending):
        if self.pending_directive is not None:
            # a new directive supersedes one still waiting (the peer retried)
            self.pending_directive = None
        self.phase = msg["phase"]
        if self.view is not None and msg["phase"] != self._view_phase:
            self._view_phase = msg["phase"]
            self.view.publish({"type": "view_phase", "phase": msg["phase"], "action": msg["action"],
                               **{k: msg[k] for k in ("sigma_o_x", "sigma_o_y", "sigma_o_psi", "w_e", "w_edot")}})
        self.nav.on_directive(msg)
        self.awaiting_ack = False
        if msg["action"] == "end":
            self.end = True
            self._release_tick()
            return self._event("ended", "mission over")
        self.pending_directive = pending
        self._deliver()
        self._release_tick()
        return DEFER

    def on_contact(self, msg, pending):
        self.nav.on_contact(msg)
        return {"type": "ok"}

    def on_state_query(self, msg, pending):
        st = self.nav.state()
        st["type"] = "state"
        return st

    def _write_losses(self) -> None:
        """Append the navigator's loss and plan records to the run folder's
        files (one JSON object a line; the phase in force added to each
        plan); without a run folder they are dropped (the log lines were
        written already)."""
        losses, self.nav.losses = self.nav.losses, []
        plans, self.nav.plans = self.nav.plans, []
        for r in plans:
            r["phase"] = self.phase
            if self.view is not None:
                self.view.publish({"type": "view_plan", **{k: r[k] for k in (
                    "t", "phase", "kind", "duration_s", "replan", "path_X", "path_Y")}})
        if self.losses_path is None:
            return
        for path, recs in ((self.losses_path, losses), (self.plans_path, plans)):
            if not recs:
                continue
            try:
                with open(path, "a", encoding="utf-8") as fh:
                    for r in recs:
                        fh.write(json.dumps(r, default=str) + "\n")
            except (OSError, ValueError) as exc:
                self.svc.log(f"tactical: cannot write {path}: {exc}")

    # -- event flow -----------------------------------------------------
    def _event(self, kind: str, detail: str = "") -> dict:
        """An event of ``kind`` (a heartbeat, the end) at the vehicle's state
        of the last event handed over (zeros before the first)."""
        last = self.last_event
        ev = {k: last[k] for k in _EVENT_STATE} if last else dict.fromkeys(_EVENT_STATE, 0.0)
        ev.update(type="event", kind=kind, detail=detail)
        return ev

    def _deliver(self) -> None:
        if self.pending_directive is not None and self.events:
            ev = dict(self.events.popleft())
            ev["type"] = "event"
            # the event as handed over (`Service.reply` sends a copy of it); `_event`
            # takes the vehicle's state from it when a heartbeat or the end needs it
            self.last_event = ev
            self.svc.reply(self.pending_directive, ev)
            self.pending_directive = None
            self.awaiting_ack = True
            self.last_event_wall = time.monotonic()

    #: the Python `_deliver` (the reference), which the compiled one calls for
    #: an event that is not a plain dict (tactical/_xchg.c)
    _deliver_python = _deliver

    def _release_tick(self) -> None:
        if self.held_tick is not None and (not self.awaiting_ack or self.end):
            pending, head, handed = self.held_tick
            self.held_tick = None
            head["end"] = self.end
            if pending.oneway:
                self._send_on_ring(pending, head, handed)
            else:
                self.svc.reply(pending, head, attach=handed)

    def idle(self) -> None:
        """Heartbeat towards a waiting strategic level (wall clock)."""
        if (self.pending_directive is not None and not self.events
                and time.monotonic() - self.last_event_wall >= self.heartbeat_s):
            self.events.append(self._event("heartbeat"))
            self._deliver()

    def close(self) -> None:
        if self.execution is not None:
            self.execution.close()
            self.execution = None
        if self.view is not None:
            self.view.close()
            self.view = None


#: The Python methods the compiled exchange stands for (tactical/_xchg.c): a
#: class whose methods were replaced since (a recorder, a test) keeps them.
_PYTHON_XCHG = (TacticalService._deliver, TacticalService.on_directive, TacticalService._release_tick)

try:
    if os.environ.get(XCHG_ENV, "1") == "0":
        raise ImportError(f"{XCHG_ENV}=0")
    from tactical import _xchg
    _xchg.init(defer=DEFER, reply=_reqrep.reply, deque_type=collections.deque, service_reply=Service.reply,
               release_tick=TacticalService._release_tick)
    XCHG_REASON = "tactical/_xchg.c"
except ImportError as _exc:         # not built (``make setup`` builds it), or switched off
    _xchg = None
    XCHG_REASON = f"Python ({_exc})"


#: The Python on_sonar the compiled turn stands for (tactical/_ringturn.c): a
#: class whose on_sonar was replaced since keeps it.
_PYTHON_ON_SONAR = TacticalService.on_sonar

_ringturn = None
RINGTURN_REASON = "not loaded"


def _load_ringturn() -> None:
    """Bind tactical/_ringturn.c to this module's objects (at import; a module
    executed again, as the fork server's child runs it as ``__main__``, binds
    its own, and a service of an earlier one gets its class's Python
    on_sonar); `_ringturn` None and `RINGTURN_REASON` saying why when it is
    not built or ``PHOENIX_RING_COMPILED=0`` (`bridge.oneway.COMPILED_ENV`:
    the ring's compiled paths, off together)."""
    global _ringturn, RINGTURN_REASON
    try:
        if os.environ.get(_oneway.COMPILED_ENV, "1") == "0":
            raise ImportError(f"{_oneway.COMPILED_ENV}=0")
        from tactical import _ringturn as module
    except ImportError as exc:      # not built (``make lib`` builds it), or switched off
        _ringturn, RINGTURN_REASON = None, f"Python ({exc})"
        return
    from bridge.client import Sender
    from bridge.service import Pending
    from tactical import navigator
    module.init(defer=DEFER, ts_type=TacticalService, python=TacticalService.on_sonar,
                send_on_ring=TacticalService._send_on_ring, ts_globals=globals(), nav_key=_nav_key,
                nav_fields=_nav_key.__reduce__()[1], nav_type=TacticalNavigator,
                nav_on_sonar=TacticalNavigator.on_sonar, nav_on_estimate=TacticalNavigator.on_estimate,
                nav_globals=vars(navigator), pending_type=Pending, sender_type=Sender,
                sender_send=Sender.send, oneway=_oneway, deque_type=collections.deque)
    _ringturn, RINGTURN_REASON = module, "tactical/_ringturn.c"


_load_ringturn()


def parse_params(items: list[str]) -> dict:
    """``['psi_sw_deg=120', 'n_min=4']`` -> ``{'psi_sw_rad': 2.094.., 'n_min': 4}``."""
    out = {}
    for item in items:
        key, val = parse_assignment(item)
        if key.endswith("_deg"):
            key, val = key[:-4] + "_rad", math.radians(float(val))
        out[key] = val
    return out


def parse_tank(text: str) -> dict:
    """``'-3.04,2.96,-3,3,0.5,0.25'`` (the strategic level's ``--tank``: walls
    X_min, X_max, Y_min, Y_max in m, then the head's x_s, which the tactical
    level reads from config/vehicle.toml instead, then the cylinder's radius)
    -> the TacticalParams fields ``wall_*`` (and ``r_cyl_m`` when given)."""
    parts = text.split(",")
    try:
        vals = [float(x) for x in parts]
    except ValueError:
        raise SystemExit(f"--tank {text!r}: expected X_MIN,X_MAX,Y_MIN,Y_MAX[,X_S[,R_CYL]] in m") from None
    if len(vals) not in (4, 5, 6) or not all(math.isfinite(v) for v in vals):
        raise SystemExit(f"--tank {text!r}: expected X_MIN,X_MAX,Y_MIN,Y_MAX[,X_S[,R_CYL]] in m")
    out = dict(zip(("wall_x_min_m", "wall_x_max_m", "wall_y_min_m", "wall_y_max_m"), vals[:4]))
    if len(vals) == 6:
        out["r_cyl_m"] = vals[5]
    return out


def make_params(changes: dict) -> TacticalParams:
    """`TacticalParams` with ``changes``; an unknown name raises ``SystemExit``."""
    known = set(TacticalParams.__dataclass_fields__)
    bad = sorted(set(changes) - known)
    if bad:
        raise SystemExit(f"unknown TacticalParams field(s): {', '.join(bad)}")
    return TacticalParams(**changes)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--bind", default=DEFAULT_BIND, help="endpoint to bind (loopback by default)")
    ap.add_argument("--mode", choices=["lockstep", "realtime"], default="lockstep")
    ap.add_argument("--heartbeat-s", type=float, default=HEARTBEAT_S,
                    help="wall-clock heartbeat period towards a waiting strategic level, s")
    ap.add_argument("--nav-period-ticks", type=int, default=NAV_PERIOD_TICKS,
                    help="longest run of ticks without a nav to the execution level")
    ap.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                    help="change a TacticalParams field (NAME_deg=V for a NAME_rad field), "
                         "e.g. psi_sw_deg=120")
    ap.add_argument("--run-dir", default=None,
                    help=f"run folder: each lost target is explained in {LOSSES_FILE} there")
    ap.add_argument("--tank", default=None, metavar="X_MIN,X_MAX,Y_MIN,Y_MAX[,X_S[,R_CYL]]",
                    help="tank walls, m (the scenario's; default the paper's tank); --param wins")
    ap.add_argument("--publish", default=None, metavar="ENDPOINT",
                    help="publish each plan (view_plan) and phase (view_phase) to the operator's view "
                         "listening there (several: comma-separated)")
    args = ap.parse_args(argv)
    changes = parse_tank(args.tank) if args.tank else {}
    changes.update(parse_params(os.environ.get(PARAMS_ENV, "").split()))
    changes.update(parse_params(args.param))
    if changes:
        try:
            params = make_params(changes)
        except TacticalParamError as exc:
            raise SystemExit(f"tactical parameters: {exc}") from None
    else:
        params = None
    ts = TacticalService(mode=args.mode, bind=args.bind, heartbeat_s=args.heartbeat_s,
                         nav_period_ticks=args.nav_period_ticks, params=params, run_dir=args.run_dir,
                         publish=args.publish)
    defaults = TacticalParams()
    changed = {k: getattr(ts.nav.p, k) for k in TacticalParams.__dataclass_fields__
               if getattr(ts.nav.p, k) != getattr(defaults, k)}
    ts.svc.log("params changed from the defaults: "
               + (", ".join(f"{k}={v!r}" for k, v in sorted(changed.items())) or "none"))
    ts.svc.install_signal_handlers(interrupt=True)
    ts.svc.announce()
    try:
        ts.svc.run(idle=ts.idle, poll_ms=20)
    finally:
        ts.close()
        ts.svc.close()


if __name__ == "__main__":
    main()
