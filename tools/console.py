"""``make console``: an ordinary ``swipl`` prompt that runs missions in real time.

Starts ``swipl`` with ``strategic/console.pl`` loaded (banner, one-line
errors) and a small run service of this process's own in
``PHOENIX_CONSOLE``. Each ``mission_start(five_pose)`` at the prompt asks it
for a fresh run of the console's `run.spec.RunSpec` with that mission: a run
folder ``runs/<mission>-<seed>-<time>/`` with its ``scenario.json`` and
``spec.json``, the execution, tactical and world services started in real
time as ``make mission`` starts them (``--warp`` speeds the world up), the
world's clock from 0, so the mission's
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
import os
import signal
import subprocess
import sys
import threading
import time

from bridge.service import Service
from run import supervisor
from run.launcher import LaunchError, Launcher, install_stop_signals
from run.spec import RunSpec
from run.supervisor import ROOT, HullRefused, MissionRefused, tank_arg

#: Default simulated-time cap of one console run, s.
CONSOLE_MAX_SIM_TIME_S = 36000.0
#: After the mission's end, wait at most this long for the world to stop ticking, s.
WORLD_END_WAIT_S = 2.0


class Refused(ValueError):
    """A mission the run's preflight refused (answered as an ``error`` on field ``file``)."""

    field = "file"


def short_reason(exc: MissionRefused) -> str:
    """One line for the prompt (an ``error`` reply's reason is at most 256
    characters): the limit and the lines for a hull refusal (the full
    ``FILE:LINE: message`` lines go to the console's standard error)."""
    text = str(exc)
    if isinstance(exc, HullRefused):
        from run.preflight import hull_clearance_m
        lines = sorted({ln.split(": ", 1)[0].rsplit(":", 1)[-1] for ln in text.splitlines() if ": " in ln},
                       key=lambda v: int(v) if v.isdigit() else 0)
        return (f"refused before anything started: the hull limit hull_clearance_m = {hull_clearance_m():g} m "
                f"(config/mission_defaults.json), at line {', '.join(lines)} (the messages above)")[:220]
    return f"refused before anything started: {text.splitlines()[0] if text else exc.refusal}"[:220]


class RunService:
    """The console's run service: ``console_run_start`` and ``console_run_end``
    (bridge/schema.json), answered in a thread of its own.

    ``spec``: the `RunSpec` of every run (real time); each
    ``console_run_start`` runs it with the mission file it names (checked
    first as ``make mission`` checks it: a refusal, e.g. at the hull limit,
    is an ``error`` reply on field ``file`` and nothing starts), through the
    supervisor's own steps (`run.supervisor.prepare`, `start_services`,
    `wait_world_end`, `stop`, `summarize`), the strategic level being the
    console's prompt. ``publish``: the live view's SUB endpoint, if any.
    """

    def __init__(self, spec: RunSpec, publish: str | None = None):
        self.spec, self.publish = spec, publish
        self.run: dict | None = None      # the run going on: launcher, spec, plan, bind, wall0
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
            raise ValueError(f"a run is going on ({self.run['plan'].run_dir})")
        wall0 = time.monotonic()
        # the run's own checks on the file the prompt validated, as make mission
        # runs them: the validator, then the hull outline at every held pose and
        # along the planned move into it (run/preflight.py); nothing starts if refused
        spec = self.spec.replace(mission=msg["file"])
        try:
            plan = supervisor.prepare(spec)
        except MissionRefused as exc:
            print(f"console: mission {msg['file']} refused before anything started:\n{exc}",
                  file=sys.stderr, flush=True)
            raise Refused(short_reason(exc)) from None
        launcher = Launcher(plan.run_dir)
        self.run = {"launcher": launcher, "spec": spec, "plan": plan, "bind": None, "wall0": wall0}
        try:
            self.run["bind"] = supervisor.start_services(launcher, spec, plan, self.publish)
            launcher.write_endpoints()
            launcher.request("sim", "start", mode=spec.mode, warp=spec.warp, max_sim_time_s=plan.sim_time_cap_s)
        except LaunchError as exc:
            self.end("failure", f"launch failed: {exc}")
            raise ValueError(f"launch failed: {exc}") from None
        return {"type": "console_run", "tactical": launcher.endpoints["tactical"], "run_dir": plan.run_dir}

    def on_end(self, msg, pending):
        if self.run is None:
            raise ValueError("no run is going on")
        self.end(msg["outcome"], msg["cause"])
        return {"type": "ok"}

    def end(self, outcome: str, cause: str) -> dict | None:
        """Stop the run going on (if any); write its summary.json and figures."""
        run, self.run = self.run, None
        if run is None:
            return None
        # the world stops right after the end directive
        status = supervisor.wait_world_end(run["launcher"], WORLD_END_WAIT_S, poll_s=0.02)
        codes = supervisor.stop(run["launcher"], run["bind"])
        return supervisor.summarize(run["spec"], run["plan"], outcome, cause, run["wall0"],
                                    status.get("loop_wall_s") or 0.0, codes)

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
    from sim.scenario import ScenarioError, load_scenario, parse_overrides
    try:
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
        spec = RunSpec("console", args.scenario, args.seed, overrides=args.set, mode="realtime",
                       warp=args.warp, max_sim_time_s=CONSOLE_MAX_SIM_TIME_S, runs=args.runs,
                       figures=not args.no_figures, cpu="none", fork_server=False, quiet=True)
        runs = RunService(spec, publish=live.sub if live else None).start()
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
