"""Outcome-path coverage: force each of a mission's outcome paths in a run.

``python -m tools.paths_runs --mission station_keep`` (also ``make regress``).

The executive lists a mission's outcome paths (``swipl strategic/run.pl
--mission FILE --paths``: every simple path of phase-outcome steps from the
initial phase to success or failure). For each path this module builds one
run that should follow it, with mechanisms that exist today:

| step outcome | how it is forced |
|---|---|
| ``reached``, ``target_found`` | nothing (the nominal behaviour) |
| ``timeout`` | a copy of the mission with that phase's ``time_limit`` = `FORCE_TIMEOUT_S` |
| ``no_progress`` | a copy with that phase's ``no_progress`` = `FORCE_NO_PROGRESS_S` |
| ``target_lost`` (pose, station) | the sonar goes silent (``sonar.fail_mode=silent``) `SONAR_FAIL_DELAY_S` after the phase began in the nominal run |
| ``fault`` (sweep) | the sonar goes silent when the phase began in the nominal run (or is already silent): the tactical level's silence fault |
| ``fault`` (pose, station, surface, wait) | the gyro fails (``sensors.gyro_fail_mode=nan``) `GYRO_FAIL_DELAY_S` after the phase began in the nominal run: the execution level's gyro fault (thrusters off, latched) |

A silent sonar also raises the tactical level's silence fault
``sonar_silence_s`` (30 s) after it fails. On a path that forces
``target_lost`` and asks for no sonar fault after it, that fault would end
whatever phase is running 30 s on (a recovery, the abort's ascent) and the
run would not follow the path for a reason that is not the path's: such a run
gets ``sonar_silence_s`` = `SILENCE_PUSHED_S`, after the run's end.

After a gyro fault the thrusters stay off, so a later ``reached`` or
``target_found`` (or a second fault) cannot be forced; a path with such a
step, or with any step no mechanism can force, is reported ``not forceable``
with the reason, and not run. Every other path
is run (lockstep, in parallel, each in its own folder) and reported
``exercised`` if the observed phase trace and terminal equal the path, else
``diverged`` with the trace that was observed.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys

from run.supervisor import ROOT, resolve_mission
from run.batch import case, default_workers, run_many
from run.spec import ENGINE

#: Forced timeout: the phase's time_limit in the mission copy, s.
FORCE_TIMEOUT_S = 2.0
#: Forced no_progress: the phase's no_progress window in the mission copy, s.
FORCE_NO_PROGRESS_S = 1.0
#: The sonar goes silent this long after a pose/station phase began (nominal run), s.
SONAR_FAIL_DELAY_S = 1.0
#: The gyro fails this long after a dive/pose/station/surface phase began (nominal run), s.
GYRO_FAIL_DELAY_S = 1.0
#: The tactical level's silence fault delay on a path that forces ``target_lost``
#: but no sonar fault: longer than any forced run, s.
SILENCE_PUSHED_S = 3600.0
#: Default output folder.
OUT_DIR = os.path.join(ROOT, "runs", "regress", "paths")
#: Scenario overrides of every forced run. Contacts allowed: the coverage checks
#: the executive's routing, and a forced fault (a failed gyro turns the
#: thrusters off, a phase cut short by a tiny time limit) may leave the vehicle
#: drifting against a wall, whose contact would then end the path early.
COVERAGE_OVERRIDES = ['tank.contacts="allowed"']
NATURAL = {"reached", "target_found"}


def mission_paths(mission: str) -> dict:
    """The executive's outcome paths of a mission (``run.pl --paths``)."""
    path = resolve_mission(mission)
    out = subprocess.run(["swipl", os.path.join(ROOT, "strategic", "run.pl"), "--mission", path, "--paths"],
                         capture_output=True, text=True, cwd=ROOT, timeout=60)
    if out.returncode != 0:
        raise RuntimeError(f"run.pl --paths failed: {out.stderr.strip()}")
    return json.loads(out.stdout)


def phase_commands(mission: str) -> dict:
    """Phase name -> command name (dive, sweep, pose, station, surface, wait)."""
    with open(resolve_mission(mission), encoding="utf-8") as fh:
        text = fh.read()
    return {m.group(1): m.group(2) for m in re.finditer(r"^phase\(\s*(\w+)\s*,\s*(\w+)", text, flags=re.M)}


def plan(steps: list[dict], commands: dict, nominal: dict | None, scenario: str, seed: int,
         mission: str) -> tuple[dict | None, str]:
    """One run spec that forces this path, or (None, why not)."""
    edits: dict = {}
    fail_at = None
    gyro_at = None
    sonar_fault = False
    natural_so_far = True
    for st in steps:
        ph, oc = st["phase"], st["outcome"]
        cmd = commands.get(ph, "?")
        if gyro_at is not None and oc != "timeout":
            return None, f"{ph}:{oc} after the gyro failed (the thrusters stay off)"
        if oc in NATURAL:
            if fail_at is not None and oc == "target_found":
                return None, f"{ph}:{oc} after the sonar failed (a failure cannot end)"
        elif oc == "timeout":
            edits.setdefault(ph, {})["time_limit"] = FORCE_TIMEOUT_S
        elif oc == "no_progress":
            edits.setdefault(ph, {})["no_progress"] = FORCE_NO_PROGRESS_S
        elif oc in ("target_lost", "fault"):
            if oc == "target_lost" and cmd not in ("pose", "station"):
                return None, f"{ph}:{oc}: target_lost in a {cmd} phase"
            if oc == "fault" and cmd == "dive":
                return None, (f"{ph}:fault in a dive phase: a gyro fault there leaves the vehicle "
                              "near the surface, so whether a later surface phase is reached is not decided")
            if oc == "fault" and cmd != "sweep":
                if not natural_so_far or nominal is None or ph not in nominal:
                    return None, f"{ph}:{oc}: the phase's start time is unknown (not in the nominal run)"
                gyro_at = nominal[ph] + GYRO_FAIL_DELAY_S
                natural_so_far = False
                continue
            sonar_fault = sonar_fault or oc == "fault"
            if fail_at is None:
                if not natural_so_far or nominal is None or ph not in nominal:
                    return None, f"{ph}:{oc}: the phase's start time is unknown (not in the nominal run)"
                fail_at = nominal[ph] + (SONAR_FAIL_DELAY_S if oc == "target_lost" else 0.0)
        else:
            return None, f"{ph}:{oc}: no mechanism for outcome {oc}"
        if oc not in NATURAL:
            natural_so_far = False
    spec = {"mission": mission, "scenario": scenario, "seed": seed, "overrides": list(COVERAGE_OVERRIDES)}
    if fail_at is not None:
        spec["overrides"] += ["sonar.fail_mode=silent", f"sonar.fail_at_s={fail_at:.2f}"]
        if not sonar_fault:
            spec["tactical"] = {"sonar_silence_s": SILENCE_PUSHED_S}
    if gyro_at is not None:
        spec["overrides"] += ['sensors.gyro_fail_mode="nan"', f"sensors.gyro_fail_at_s={gyro_at:.2f}"]
    if edits:
        spec["mission_edits"] = edits
    return spec, ""


def path_label(p: dict) -> str:
    return " ".join(f"{s['phase']}:{s['outcome']}" for s in p["steps"]) + f" => {p['terminal']}"


def coverage(mission: str, scenario: str = "paper_tank", seed: int = 1, out_dir: str = OUT_DIR,
             workers: int | None = None, quiet: bool = False) -> dict:
    """Force every outcome path of ``mission``; return the coverage report."""
    paths = mission_paths(mission)["paths"]
    commands = phase_commands(mission)
    out = os.path.join(out_dir, os.path.splitext(os.path.basename(mission))[0])
    if os.path.exists(out):
        shutil.rmtree(out)
    os.makedirs(out)
    # the nominal run: the first all-natural path, as the mission runs untouched
    nominal_res = run_many([case({"mission": mission, "scenario": scenario, "seed": seed,
                                  "overrides": list(COVERAGE_OVERRIDES)}, os.path.join(out, "nominal"), engine=ENGINE)],
                           workers=1)[0]
    nominal = None
    if nominal_res.get("summary"):
        nominal = {}
        for p in nominal_res["summary"]["phases"]:
            nominal.setdefault(p["name"], p["t_start"])
    rows, specs, idx = [], [], []
    for i, p in enumerate(paths):
        spec, why = plan(p["steps"], commands, nominal, scenario, seed, mission)
        row = {"path": path_label(p), "status": "not forceable" if spec is None else "pending", "why": why}
        if spec is not None:
            spec = case(spec, os.path.join(out, f"path{i:03d}"), engine=ENGINE)
            row["command"] = spec.command()
            specs.append(spec)
            idx.append(i)
        rows.append(row)
    if not quiet:
        print(f"paths {mission}: {len(paths)} paths, {len(specs)} forceable, running them", flush=True)
    results = run_many(specs, workers=workers or default_workers())
    for i, r in zip(idx, results):
        s = r.get("summary")
        want = [f"{st['phase']}:{st['outcome']}" for st in paths[i]["steps"]]
        got = [f"{p['name']}:{p['outcome']}" for p in s["phases"]] if s else []
        term = r["outcome"]
        rows[i]["observed"] = " ".join(got) + f" => {term}"
        rows[i]["run_dir"] = r.get("run_dir")
        rows[i]["status"] = "exercised" if (got == want and term == paths[i]["terminal"]) else "diverged"
    rep = {"mission": mission, "scenario": scenario, "seed": seed, "paths": len(paths),
           "exercised": sum(r["status"] == "exercised" for r in rows),
           "diverged": sum(r["status"] == "diverged" for r in rows),
           "not_forceable": sum(r["status"] == "not forceable" for r in rows), "rows": rows}
    with open(os.path.join(out, "coverage.json"), "w", encoding="utf-8") as fh:
        json.dump(rep, fh, indent=2)
    return rep


def coverage_markdown(rep: dict) -> str:
    md = [f"## Outcome paths of {rep['mission']} ({rep['scenario']}, seed {rep['seed']})\n",
          f"{rep['paths']} paths: {rep['exercised']} exercised, {rep['diverged']} diverged, "
          f"{rep['not_forceable']} not forceable with the existing mechanisms.\n",
          "| # | path | result | observed / why |", "|---|---|---|---|"]
    for i, r in enumerate(rep["rows"]):
        note = r.get("observed", "") if r["status"] == "diverged" else (r["why"] if r["status"] == "not forceable" else "")
        st = f"**{r['status']}**" if r["status"] == "diverged" else r["status"]
        md.append(f"| {i} | {r['path']} | {st} | {note} |")
    return "\n".join(md) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--mission", action="append", required=True)
    ap.add_argument("--scenario", default="paper_tank")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--out", default=OUT_DIR)
    ap.add_argument("--workers", type=int, default=None)
    args = ap.parse_args(argv)
    bad = 0
    for m in args.mission:
        rep = coverage(m, args.scenario, args.seed, args.out, args.workers)
        md = coverage_markdown(rep)
        with open(os.path.join(args.out, f"{os.path.splitext(os.path.basename(m))[0]}.md"), "w",
                  encoding="utf-8") as fh:
            fh.write(md)
        print(md)
        bad += rep["diverged"]
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
