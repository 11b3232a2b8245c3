"""A five_pose run without SWI-Prolog, for counting instructions: ``python -m engine.scripted``.

The strategic level's part of a lockstep run is a function of the events it
is handed: each event is answered by the next directive, and the tactical
level holds the world's tick until it comes (docs/INTERFACES.md). So the
directives of one real run, recorded in order (`record`), played back in
the same order (`run`: directive i+1 is the answer to event i, queued on
the in-process group as a directive from the socket is handled) make the
very same run: the same calls of every level, the same logs, byte for byte,
with no other process and no wall-clock wait. That makes the in-process
engine's tick countable with callgrind (docs/PERFORMANCE.md 14.wire, 15.engine).

The tactical level's wall-clock heartbeat is turned off (``heartbeat_s``
huge): under callgrind a run is about 50 times slower, and 0.5 s of wall
time without an event would add heartbeat events that the recorded
directives do not answer.

``python -m engine.scripted record FILE`` runs one five_pose with the real
strategic level (`engine.tickprof.profile_run`) and writes its directives
(a JSON list); ``python -m engine.scripted run FILE --run-dir DIR [--ticks N]``
plays them back and prints the logs' md5s (nothing of this is in the product).
"""

from __future__ import annotations

import argparse
import functools
import hashlib
import json
import os
import sys

from bridge.service import Pending

__all__ = ["record", "run", "LOGS", "WINDOW_CALLGRIND"]

#: The callgrind options that count only `run`'s ``window`` of ticks.
WINDOW_CALLGRIND = ("--tool=callgrind", "--collect-atstart=no", "--toggle-collect=functools_reduce")

#: The logs of a run whose bytes the playback reproduces.
LOGS = ("telemetry.csv", "fixes.csv", "sonar.csv")


def record(path: str, seed: int = 1, scenario: str = "paper_tank", run_dir: str | None = None) -> int:
    """One in-process five_pose with the real strategic level; its directives
    (each message's fields but ``seq``, in the order they came) written to
    ``path`` as JSON. Returns how many. ``run_dir``: where that run's logs
    go (None: a temporary folder)."""
    from engine import tickprof
    from tactical.service import TacticalService
    got: list = []
    orig = TacticalService.on_directive

    def on_directive(self, msg, pending):
        got.append({k: v for k, v in msg.items() if k != "seq"})
        return orig(self, msg, pending)
    TacticalService.on_directive = on_directive
    try:
        tickprof.profile_run("inproc", seed=seed, scenario=scenario, run_dir=run_dir)
    finally:
        TacticalService.on_directive = orig
    with open(path, "w", encoding="utf-8") as fh:
        json.dump({"seed": seed, "scenario": scenario, "max_sim_time_s": _cap(scenario), "directives": got},
                  fh, indent=0)
    return len(got)


def _cap(scenario: str) -> float:
    """The simulated-time cap of five_pose in ``scenario``, as ``make mission``
    and `engine.tickprof` set it (asks SWI-Prolog for the mission's budget)."""
    from run.supervisor import resolve_mission, sim_time_cap, tank_arg, validate_mission
    from sim.scenario import load_scenario
    sc = load_scenario(scenario)
    return sim_time_cap(sc, validate_mission(resolve_mission("five_pose"), tank_arg(sc)))


class _Player:
    """Answers the tactical level's event i with directive i+1, through the
    group's queue (as `engine.bench`'s acknowledger does)."""

    def __init__(self, eng, directives: list):
        self.eng = eng
        self.directives = list(directives)
        self.next = 0

    def send(self) -> None:
        if self.next >= len(self.directives):
            return                      # the strategic level has stopped: nothing more comes
        fields = self.directives[self.next]
        self.next += 1
        msg = {"type": "directive", "seq": self.next, **fields}
        svc = self.eng.tactical.svc
        self.eng.group.queue.append((svc, msg, Pending(None, self.next, "directive", 0.0, local=self.on_event)))

    def on_event(self, ev: dict, attached=None) -> None:
        self.send()


def run(path: str, run_dir: str, ticks: int | None = None, window: tuple | None = None) -> dict:
    """Play the directives of ``path`` (`record`) back in an in-process engine
    writing its logs in ``run_dir``; stop after ``ticks`` ticks (None: at the
    run's end). Returns ``{"ticks": n, "md5": {log: hex}}``.

    ``window``: ``(a, b)``, ticks a to b-1 are run inside one call of
    `functools.reduce` (a C function), so that ``valgrind --tool=callgrind
    --collect-atstart=no --toggle-collect=functools_reduce`` counts those
    ticks' instructions and nothing of the start-up (`WINDOW_CALLGRIND`)."""
    from engine.inproc import Engine
    from sim.scenario import load_scenario
    from sim.world import World
    with open(path, encoding="utf-8") as fh:
        rec = json.load(fh)
    sc = load_scenario(rec["scenario"])
    cap = rec["max_sim_time_s"]             # the recorded run's (`_cap`): no SWI-Prolog here
    os.makedirs(run_dir, exist_ok=True)
    eng = Engine(World(sc, rec["seed"]), run_dir, heartbeat_s=1e9)
    try:
        player = _Player(eng, rec["directives"])
        eng.sim.on_start({"mode": "lockstep", "warp": 1.0, "max_sim_time_s": cap}, None)
        player.send()
        ss = eng.sim
        poll, step = ss.svc.poll, ss.step
        fused_run = None if ss.fused is None else ss.fused.loop

        def loop(stop):
            # SimService.run's turns: poll(0), then the compiled loop's ticks (as
            # many as come before the next turn that would do something) or step
            while not ss.ended and (stop is None or ss.tick < stop):
                poll(0)
                if fused_run is None or not fused_run(until=stop):
                    step()
        if window is not None:
            loop(window[0])
            functools.reduce(lambda _a, _b: loop(window[1]), (None,), None)
        loop(ticks)
        n = ss.tick
    finally:
        eng.close()
    md5 = {}
    for name in LOGS:
        with open(os.path.join(run_dir, name), "rb") as fh:
            md5[name] = hashlib.md5(fh.read()).hexdigest()
    return {"ticks": n, "md5": md5}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("record", help="record a real run's directives")
    r.add_argument("file")
    r.add_argument("--seed", type=int, default=1)
    p = sub.add_parser("run", help="play recorded directives back")
    p.add_argument("file")
    p.add_argument("--run-dir", required=True)
    p.add_argument("--ticks", type=int, default=None)
    p.add_argument("--window", type=int, nargs=2, metavar=("A", "B"), default=None,
                   help="run ticks A to B-1 inside functools.reduce (WINDOW_CALLGRIND counts them alone)")
    args = ap.parse_args(argv)
    if args.cmd == "record":
        print(f"{record(args.file, seed=args.seed)} directives -> {args.file}")
    else:
        print(json.dumps(run(args.file, args.run_dir, args.ticks, args.window)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
