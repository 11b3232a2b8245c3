"""One batch run by hand: what a regression case or a campaign run says it
redoes (``RunSpec.command``), with what ``make mission`` cannot say.

The flags make one `run.spec.RunSpec` in the JSON form of the batch runs
(`run.batch.case`): besides the mission, scenario, seed, ``--set`` and
``--paper`` of ``make mission``, ``--tactical NAME=VALUE`` /
``--execution NAME=VALUE`` change TacticalParams / ExecutionParams fields and
``--edit PHASE.OPTION=VALUE`` a phase option of a copy of the mission
(`run.supervisor.edit_mission_file`). It runs in ``<runs>/case-<seed>-<time>-<pid>``
on ``--engine`` (default the batch's, `run.batch.BATCH_ENGINE`) through
`run.batch.run_case`, and prints the summary as ``make mission`` does.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

from run.batch import BATCH_ENGINE, case, run_case
from run.spec import ENGINES, SpecError
from run.supervisor import ROOT


def _fields(items: list[str]) -> dict:
    """``['NAME=VALUE', ...]`` -> dict, the values read as JSON (numbers,
    true/false), else kept as text."""
    out = {}
    for item in items:
        k, _, v = item.partition("=")
        try:
            out[k] = json.loads(v)
        except json.JSONDecodeError:
            out[k] = v
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--mission", default="five_pose")
    ap.add_argument("--scenario", default="paper_tank")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="scenario override")
    ap.add_argument("--tactical", action="append", default=[], metavar="NAME=VALUE", help="TacticalParams field")
    ap.add_argument("--execution", action="append", default=[], metavar="NAME=VALUE", help="ExecutionParams field")
    ap.add_argument("--paper", action="store_true", help="paper mode (config/paper_mode.toml)")
    ap.add_argument("--max-sim-time-s", type=float, default=None, help="cap on simulated time, s")
    ap.add_argument("--edit", action="append", default=[], metavar="PHASE.OPTION=VALUE",
                    help="phase option in a copy of the mission, e.g. search.time_limit=2")
    ap.add_argument("--runs", default=os.path.join(ROOT, "runs"))
    ap.add_argument("--engine", default=BATCH_ENGINE, choices=ENGINES,
                    help=f"{' or '.join(ENGINES)} (default {BATCH_ENGINE})")
    args = ap.parse_args(argv)
    edits: dict = {}
    for item in args.edit:
        key, _, v = item.partition("=")
        ph, _, opt = key.rpartition(".")
        edits.setdefault(ph, {})[opt] = float(v)
    run_dir = os.path.join(args.runs, f"case-{args.seed}-{time.strftime('%Y%m%d-%H%M%S')}-{os.getpid()}")
    try:
        spec = case({"mission": args.mission, "scenario": args.scenario, "seed": args.seed,
                     "overrides": args.set, "tactical": _fields(args.tactical),
                     "execution": _fields(args.execution), "paper": args.paper,
                     "max_sim_time_s": args.max_sim_time_s, "mission_edits": edits},
                    run_dir, engine=args.engine)
    except SpecError as exc:
        print(f"refused: {exc}", file=sys.stderr)
        return 2
    res = run_case(spec)
    s = res["summary"]
    if s:
        from tools.mission import print_summary
        print_summary(s)
    else:
        print(f"refused: {res['cause']}", file=sys.stderr)
        return 2
    return 0 if res["outcome"] == "success" else 1


if __name__ == "__main__":
    sys.exit(main())
