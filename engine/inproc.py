"""The in-process engine: ``python -m engine.inproc --scenario S --seed N --run-dir DIR``.

One process runs the world (`sim.service.SimService`), the tactical level
(`tactical.service.TacticalService`) and the execution level (the handlers
of `execution.service.serve_level` on an `execution.level.ExecutionLevel`):
the very objects and handlers each level's own ``python -m`` service runs,
built the way each one's ``main`` builds them. Only their transport differs:
the world's two clients and the tactical level's client of the execution
level are `bridge.inproc.LocalClient` objects of one `bridge.inproc.Group`,
so a tick is a chain of function calls in the order of the lockstep
choreography (docs/INTERFACES.md), not of ZeroMQ messages between processes
(docs/ENGINES.md says what that changes and what it does not).

Each level still binds its own socket: the strategic level (SWI-Prolog)
sends its directives to the tactical level's endpoint as before, the launcher
asks the world's for ``status`` and stops the engine with ``shutdown`` there,
and every one answers ``ping``. The one READY line names them all::

    READY <world endpoint> sim=<endpoint> tactical=<endpoint> execution=<endpoint>

Lockstep only: in real time the execution level's wall-clock watchdog is
there to stop the thrusters when the world or the tactical level stops, and
in one process it would stop with them (real time runs on the services
engine, ``ENGINE=services``).

Logs: ``telemetry.csv`` and ``sonar.csv`` (the world), ``fixes.csv`` (the
execution level), the same bytes as the services engine writes.
"""

from __future__ import annotations

import argparse
import gc
import sys

from bridge.inproc import Group
from engine import fused, held
from bridge.service import DEFAULT_BIND, Service
from execution.service import make_level, serve_level
from sim.scenario import load_scenario, parse_overrides
from sim.csvrow import COMPILED as CSV_COMPILED, csv_line_mapped
from sim.service import PEER_TIMEOUT_S, SimService
from sim.world import World
from tactical.service import (EXECUTION_TIMEOUT_S, HEARTBEAT_S, NAV_PERIOD_TICKS, TacticalService,
                              make_params, parse_params)

#: The one mode the engine runs (see the module docstring).
MODES = ("lockstep",)
#: The collector's young-generation threshold in the engine's own process
#: while it runs (`prepare_gc`; CPython's default is 700): the number of
#: container objects made and not yet freed that starts a young pass. The
#: lockstep loop keeps few (five_pose about 1 400 in 1 792 ticks, a
#: 30 000-tick station run fewer), so at 700 a run paid one or two passes of
#: the young generation for nothing (none has found garbage); cyclic garbage
#: still goes within this many objects. Dated figures: docs/PERFORMANCE.md 18.loop.
GC_YOUNG_THRESHOLD = 5000


def prepare_gc(young_threshold: int = GC_YOUNG_THRESHOLD) -> None:
    """Before the run, in the engine's own process: collect once (the
    set-up's garbage; a few hundred objects after a fork server's freeze,
    `run.zygote.FREEZE_GC`), move what is left into the collector's
    permanent generation (the set-up lives as long as the run: no pass needs
    to walk it again) and raise the young generation's threshold to
    ``young_threshold`` (never lower it). Not for a process that goes on
    after the run (a test's): what it freezes stays."""
    if young_threshold < 1:
        raise ValueError(f"young_threshold must be >= 1, got {young_threshold}")
    gc.collect()
    gc.freeze()
    young, *older = gc.get_threshold()
    gc.set_threshold(max(young, young_threshold), *older)


class Engine:
    """The three levels of one run wired in one `Group`.

    Parameters
    ----------
    world : sim.world.World
    run_dir : str
        Run folder for the logs.
    bind : dict
        Endpoint each level's socket binds, by name (``sim``, ``tactical``,
        ``execution``); default loopback TCP, OS-chosen ports.
    peer_timeout_s, execution_timeout_s, heartbeat_s, nav_period_ticks, tactical_params
        As the services' own options (their defaults).
    execution_params : sequence of str
        ``NAME=VALUE`` changes of ExecutionParams fields, as
        ``python -m execution.service --param``.
    publish : str, optional
        The operator's view endpoints the world and the execution level
        publish to, as the services' ``--publish``.
    """

    def __init__(self, world: World, run_dir: str, bind: dict | None = None,
                 peer_timeout_s: float = PEER_TIMEOUT_S, execution_timeout_s: float = EXECUTION_TIMEOUT_S,
                 heartbeat_s: float = HEARTBEAT_S, nav_period_ticks: int = NAV_PERIOD_TICKS,
                 tactical_params=None, execution_params=(), publish: str | None = None):
        bind = {"sim": DEFAULT_BIND, "tactical": DEFAULT_BIND, "execution": DEFAULT_BIND, **(bind or {})}
        mode = "lockstep"
        self.execution = Service("execution", bind=bind["execution"])
        # fixes.csv's rows formatted by the world's compiled formatter when it is
        # built (the same text as run.runlog.fmt; PHOENIX_CSV_COMPILED=0: Python)
        self.level, self.fixes = make_level(run_dir, mode, execution_params, log=self.execution.log,
                                            publish=publish, ctx=self.execution.ctx,
                                            line_mapped=csv_line_mapped if CSV_COMPILED else None)
        exec_idle = serve_level(self.execution, self.level, mode)
        self.tactical = TacticalService(mode=mode, bind=bind["tactical"], heartbeat_s=heartbeat_s,
                                        execution_timeout_s=execution_timeout_s,
                                        nav_period_ticks=nav_period_ticks, params=tactical_params,
                                        run_dir=run_dir, publish=publish)
        self.sim = SimService(world, run_dir, bind=bind["sim"], peer_timeout_s=peer_timeout_s, publish=publish)
        ss, ts = self.sim, self.tactical
        self.group = Group([ss.svc, ts.svc, self.execution],
                           idles=[(ts.svc, ts.idle), (self.execution, exec_idle)])
        # the wiring that a `peers` request makes between the services' sockets
        ss.tactical = self.group.client(ts.svc, owner=ss.svc, timeout_s=peer_timeout_s)
        ss.execution = self.group.client(self.execution, owner=ss.svc, timeout_s=peer_timeout_s)
        ts.execution = self.group.client(self.execution, owner=ts.svc, timeout_s=execution_timeout_s)
        for svc in (ss.svc, ts.svc):
            svc.on("peers", self._on_peers)
        #: what runs the usual tick: the compiled one (engine.fused), or why not
        self.tick_path = fused.attach(self)
        #: what makes a fix's nav request: the compiled one (engine.held), or why not
        self.fix_path = held.attach(self)

    @staticmethod
    def _on_peers(msg, pending):
        raise ValueError("the in-process engine wires its levels itself (no peers)")

    def endpoints(self) -> dict:
        return {"sim": self.sim.svc.endpoint, "tactical": self.tactical.svc.endpoint,
                "execution": self.execution.endpoint}

    def announce(self) -> None:
        """The READY line (see the module docstring)."""
        eps = self.endpoints()
        print(f"READY {eps['sim']} " + " ".join(f"{k}={v}" for k, v in eps.items()), flush=True)

    def run(self) -> None:
        """The world's own loop (`SimService.run`) until shutdown; then every log flushed."""
        try:
            self.sim.run()
        finally:
            self.close()

    def close(self) -> None:
        """Stop ticking, flush and close every log and socket (idempotent)."""
        self.sim.finish()
        self.tactical.close()
        self.fixes.close()
        for svc in (self.sim.svc, self.tactical.svc, self.execution):
            svc.close()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenario", default="paper_tank", help="name in sim/scenarios or a path")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="override a scenario key (dotted), value in TOML syntax")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--run-dir", required=True)
    ap.add_argument("--mode", default="lockstep", help="lockstep (the only mode of this engine)")
    for name in ("sim", "tactical", "execution"):
        ap.add_argument(f"--bind-{name}", default=DEFAULT_BIND,
                        help=f"endpoint the {name} level's socket binds (loopback by default)")
    ap.add_argument("--peer-timeout-s", type=float, default=PEER_TIMEOUT_S)
    ap.add_argument("--nav-period-ticks", type=int, default=NAV_PERIOD_TICKS,
                    help="longest run of ticks without a nav to the execution level")
    ap.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                    help="change a TacticalParams field, as python -m tactical.service --param")
    ap.add_argument("--execution-param", action="append", default=[], metavar="NAME=VALUE",
                    help="change an ExecutionParams field, as python -m execution.service --param")
    ap.add_argument("--publish", default=None, metavar="ENDPOINT",
                    help="publish ticks and fixes to the operator's view there, as the services' --publish")
    args = ap.parse_args(argv)
    if args.mode not in MODES:
        print(f"engine.inproc: mode {args.mode!r}: the in-process engine runs lockstep only "
              "(real time: the services engine)", file=sys.stderr)
        return 2
    scenario = load_scenario(args.scenario, overrides=parse_overrides(args.set))
    eng = Engine(World(scenario, args.seed), args.run_dir,
                 bind={"sim": args.bind_sim, "tactical": args.bind_tactical, "execution": args.bind_execution},
                 peer_timeout_s=args.peer_timeout_s, nav_period_ticks=args.nav_period_ticks,
                 tactical_params=make_params(parse_params(args.param)) if args.param else None,
                 execution_params=args.execution_param, publish=args.publish)
    # SIGTERM/SIGINT: stop at once (out of any wait); the finally flushes the logs
    eng.sim.svc.install_signal_handlers(interrupt=True)
    prepare_gc()
    eng.announce()
    eng.run()
    return 0


if __name__ == "__main__":
    sys.exit(main())
