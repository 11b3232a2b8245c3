"""``make console``: an ordinary ``swipl`` prompt that runs missions in real time.

Starts ``swipl`` with ``strategic/console.pl`` loaded (banner, one-line
errors) and a small run service of this process's own in
``PHOENIX_CONSOLE``. Each ``mission_start(five_pose)`` at the prompt asks it
for a fresh run: a run folder ``runs/<mission>-<seed>-<time>/`` with its
``scenario.json``, the execution, tactical and world services in real time
(``--warp`` speeds the world up), the world's clock from 0, so the mission's
phase timers and budget count from its start. When the mission ends the run
service stops that run and writes its ``summary.json`` and figures, as
``make mission`` does; then the next ``mission_start`` gets a new run. From
the prompt: ``phoenix_help.`` lists the predicates (``vehicle_state(S)``,
``current_phase(P)``, ``last_fix(F)``, ``sigma(S)``, ``mission_outcome(O)``,
``mission_stop``, ``mission_wait(O)``, ``halt``). ``--view`` serves the live
web view (view/) of every run in turn. When swipl exits (``halt.`` or end of
input) a run still going is stopped and written; nothing is left behind.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import threading
import time

from run.launcher import LaunchError, Launcher, install_stop_signals
from bridge.service import Service
from run.supervisor import PY, ROOT, make_run_dir, tank_arg

#: Default simulated-time cap of one console run, s.
CONSOLE_MAX_SIM_TIME_S = 36000.0
#: After the mission's end, wait at most this long for the world to stop ticking, s.
WORLD_END_WAIT_S = 2.0


class RunService:
    """The console's run service: ``console_run_start`` and ``console_run_end``
    (bridge/schema.json), answered in a thread of its own."""

    def __init__(self, scenario: str, seed: int, warp: float, runs: str, publish: str | None = None,
                 figures: bool = True, overrides: list[str] | None = None):
        from sim.scenario import load_scenario
        from sim.scenario import parse_overrides
        self.scenario, self.seed, self.warp, self.runs = scenario, seed, warp, runs
        self.overrides = list(overrides or [])
        self.contacts_allowed = load_scenario(
            scenario, overrides=parse_overrides(self.overrides)).tank.contacts == "allowed"
        self.publish, self.figures = publish, figures
        self.run: dict | None = None      # the run going on: launcher, run_dir, mission, wall0
        self.svc = Service("console")
        self.svc.on("console_run_start", self.on_start)
        self.svc.on("console_run_end", self.on_end)
        self.endpoint = self.svc.endpoint
        self._thread = threading.Thread(target=self.svc.run, name="console-runs", daemon=True)

    def start(self) -> "RunService":
        self._thread.start()
        return self

    def on_start(self, msg, pending):
        if self.run is not None:
            raise ValueError(f"a run is going on ({self.run['run_dir']})")
        from sim.scenario import load_scenario
        from sim.scenario import parse_overrides
        run_dir = make_run_dir(self.runs, os.path.basename(msg["mission"]) or "console", self.seed)
        with open(os.path.join(run_dir, "scenario.json"), "w", encoding="utf-8") as fh:
            json.dump({"name": self.scenario, "overrides": self.overrides,
                       "resolved": load_scenario(self.scenario, overrides=parse_overrides(self.overrides)).to_dict()},
                      fh, indent=2)
        pub = ["--publish", self.publish] if self.publish else []
        launcher = Launcher(run_dir)
        self.run = {"launcher": launcher, "run_dir": run_dir, "mission": msg["mission"], "wall0": time.monotonic()}
        try:
            launcher.start_services({
                "execution": [PY, "-m", "execution.service", "--run-dir", run_dir, "--mode", "realtime", *pub],
                "tactical": [PY, "-m", "tactical.service", "--mode", "realtime"],
                "sim": [PY, "-m", "sim.service", "--scenario", self.scenario, "--seed", str(self.seed),
                        "--run-dir", run_dir, *[a for o in self.overrides for a in ("--set", o)], *pub],
            })
            peers = {"execution": launcher.endpoints["execution"], "tactical": launcher.endpoints["tactical"]}
            launcher.request("sim", "peers", **peers)
            launcher.request("tactical", "peers", **peers)
            launcher.write_endpoints()
            launcher.request("sim", "start", mode="realtime", warp=float(self.warp),
                             max_sim_time_s=CONSOLE_MAX_SIM_TIME_S)
        except LaunchError as exc:
            self.end("failure", f"launch failed: {exc}")
            raise ValueError(f"launch failed: {exc}") from None
        return {"type": "console_run", "tactical": launcher.endpoints["tactical"], "run_dir": run_dir}

    def on_end(self, msg, pending):
        if self.run is None:
            raise ValueError("no run is going on")
        self.end(msg["outcome"], msg["cause"])
        return {"type": "ok"}

    def end(self, outcome: str, cause: str) -> dict | None:
        """Stop the run going on (if any); write its summary.json and figures."""
        from tools.report import write_summary
        run, self.run = self.run, None
        if run is None:
            return None
        launcher = run["launcher"]
        status = {}
        deadline = time.monotonic() + WORLD_END_WAIT_S
        while time.monotonic() < deadline:      # the world stops right after the end directive
            try:
                status = launcher.request("sim", "status", timeout_s=WORLD_END_WAIT_S)
            except Exception:  # noqa: BLE001 - the world may be gone already
                break
            if status.get("ended") or not status.get("running"):
                break
            time.sleep(0.02)
        codes = launcher.stop_all()
        return write_summary(run["run_dir"], mission=run["mission"], scenario=self.scenario, seed=self.seed,
                             mode="realtime", outcome=outcome, cause=cause,
                             wall_time_s=time.monotonic() - run["wall0"],
                             loop_wall_time_s=status.get("loop_wall_s") or 0.0,
                             exit_codes=codes, figures=self.figures, overrides=self.overrides,
                             contacts_allowed=self.contacts_allowed)

    def close(self) -> None:
        """Stop answering, then stop and write a run still going on."""
        self.svc.stopping = True
        self._thread.join(timeout=10)
        if self.run is not None:
            self.end("failure", "console closed while the mission ran")
        self.svc.close()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenario", default="paper_tank")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--warp", type=float, default=1.0, help="simulated s per wall s")
    ap.add_argument("--runs", default=os.path.join(ROOT, "runs"))
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="override a scenario key, e.g. tank.contacts='\"allowed\"'")
    ap.add_argument("--view", action="store_true", help="serve the live web view of each run (URL printed)")
    ap.add_argument("--no-figures", action="store_true", help="skip the figures of each run")
    args = ap.parse_args(argv)
    if args.warp <= 0:
        print("console: --warp must be positive", file=sys.stderr)
        return 2
    install_stop_signals()
    os.makedirs(args.runs, exist_ok=True)
    from sim.scenario import ScenarioError, load_scenario
    try:
        from sim.scenario import parse_overrides
        scenario = load_scenario(args.scenario, overrides=parse_overrides(args.set))
        tank = tank_arg(scenario)
    except ScenarioError as exc:
        print(f"console: scenario {args.scenario}: {exc}", file=sys.stderr)
        return 2
    live = None
    runs = None
    try:
        if args.view:
            from view.launch import LiveView
            live = LiveView(args.scenario)
            print(f"view: {live.url}", flush=True)
        runs = RunService(args.scenario, args.seed, args.warp, args.runs,
                          publish=live.sub if live else None, figures=not args.no_figures,
                          overrides=args.set).start()
        env = dict(os.environ, PHOENIX_CONSOLE=runs.endpoint, PHOENIX_TANK=tank,
                   PHOENIX_CONTACTS=scenario.tank.contacts)
        env.pop("PHOENIX_TACTICAL", None)
        print(f"missions run in real time (warp {args.warp}), each in a new folder under {args.runs}")
        sys.stdout.flush()
        # Ctrl-C at the prompt belongs to swipl (it interrupts the query), not to us.
        old = signal.signal(signal.SIGINT, signal.SIG_IGN)
        try:
            proc = subprocess.Popen(["swipl", "-g", "console:console_init",
                                     os.path.join(ROOT, "strategic", "console.pl")], env=env, cwd=ROOT,
                                    preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
            return proc.wait()
        finally:
            signal.signal(signal.SIGINT, old)
    except KeyboardInterrupt:
        return 130
    except Exception as exc:  # noqa: BLE001 - one line for the operator, not a backtrace
        print(f"console: {exc}", file=sys.stderr)
        return 1
    finally:
        if runs is not None:
            runs.close()
        if live is not None:
            live.stop()


if __name__ == "__main__":
    sys.exit(main())
