"""``make console``: the services in real time and an ordinary ``swipl`` prompt.

Starts the execution, tactical and world services in real time (``--warp``
speeds the world up), then ``swipl`` with ``strategic/console.pl`` loaded and
the tactical endpoint in ``PHOENIX_TACTICAL``. From the prompt:
``mission_start(five_pose)``, ``vehicle_state(S)``, ``current_phase(P)``,
``last_fix(F)``, ``sigma(S)``, ``mission_outcome(O)``, ``mission_stop``,
``halt``. When swipl exits (``halt.`` or end of input), every service is
stopped; nothing is left behind.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys

from bridge.launcher import LaunchError, Launcher, install_stop_signals
from tools.mission import PY, ROOT, make_run_dir, tank_arg

#: Default simulated-time cap of a console session, s.
CONSOLE_MAX_SIM_TIME_S = 36000.0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenario", default="paper_tank")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--warp", type=float, default=1.0, help="simulated s per wall s")
    ap.add_argument("--runs", default=os.path.join(ROOT, "runs"))
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="override a scenario key, e.g. tank.contacts='\"allowed\"'")
    args = ap.parse_args(argv)
    from sim.scenario import load_scenario
    from sim.service import parse_overrides
    scenario = load_scenario(args.scenario, overrides=parse_overrides(args.set))
    install_stop_signals()
    os.makedirs(args.runs, exist_ok=True)
    run_dir = make_run_dir(args.runs, "console", args.seed)
    launcher = Launcher(run_dir)
    try:
        launcher.start_services({
            "execution": [PY, "-m", "execution.service", "--run-dir", run_dir, "--mode", "realtime"],
            "tactical": [PY, "-m", "tactical.service", "--mode", "realtime"],
            "sim": [PY, "-m", "sim.service", "--scenario", args.scenario, "--seed", str(args.seed),
                    "--run-dir", run_dir, *[a for o in args.set for a in ("--set", o)]],
        })
        peers = {"execution": launcher.endpoints["execution"], "tactical": launcher.endpoints["tactical"]}
        launcher.request("sim", "peers", **peers)
        launcher.request("tactical", "peers", **peers)
        launcher.request("sim", "start", mode="realtime", warp=float(args.warp),
                         max_sim_time_s=CONSOLE_MAX_SIM_TIME_S)
        env = dict(os.environ, PHOENIX_TACTICAL=launcher.endpoints["tactical"], PHOENIX_RUN_DIR=run_dir,
                   PHOENIX_TANK=tank_arg(scenario), PHOENIX_CONTACTS=scenario.tank.contacts)
        print(f"services running in real time (warp {args.warp}); run folder {run_dir}")
        # Ctrl-C at the prompt belongs to swipl (it interrupts the query), not to us.
        old = signal.signal(signal.SIGINT, signal.SIG_IGN)
        try:
            proc = subprocess.Popen(["swipl", os.path.join(ROOT, "strategic", "console.pl")], env=env,
                                    cwd=ROOT, preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
            return proc.wait()
        finally:
            signal.signal(signal.SIGINT, old)
    except LaunchError as exc:
        print(f"console: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 130
    finally:
        launcher.stop_all()


if __name__ == "__main__":
    sys.exit(main())
