"""``make regress``: the regression suite (tests/regression/*.toml), run in parallel.

A case is one TOML file::

    name = "five_pose_paper_tank"          # default: the file name
    description = "the paper's five poses, unshrouded screws"
    mission = "five_pose"
    scenario = "paper_tank"
    seed = 1
    overrides = ["sonar.range_noise_m=0.05"]     # scenario keys (sim/README.md), optional
    fast = true                                  # in the make-test subset, optional
    known_failure = "why"                        # optional: the case is expected to fail today
    [tactical]                                   # TacticalParams fields, optional
    psi_sw_deg = 120
    [mission_edits.search]                       # phase options in a copy of the mission, optional
    time_limit = 2.0
    [expect]
    outcome = "success"                          # success | failure
    trace = ["dive:reached", "search:target_found", ...]   # phase:outcome, in order
    ignore_recoveries = true                     # optional: compare the trace without lost-target
                                                 # recoveries (bound their number with `recoveries`)
    [bounds]                                     # metric = [min, max]
    sim_time_s = [300.0, 420.0]
    final_error_m = [0.0, 0.08]

Metrics (`metrics`): ``sim_time_s``, ``wall_time_s``, ``fix_count``,
``max_fix_gap_s``, ``recoveries`` (phase visits that ended ``target_lost``),
``contacts`` (contact onsets with a wall or the cylinder, summary.json ``contacts``),
``final_error_m`` / ``final_error_rad`` (largest over the
pose and station visits that eq 27 ended ``reached``; truth against command), ``PHASE.final_error_m`` /
``PHASE.final_error_rad`` / ``PHASE.duration_s`` for one phase.

Every case runs in lockstep in its own run folder
``<out>/cases/<name>/`` with its own OS-chosen endpoints, ``--workers`` at a
time (default: one per core), each worker on its own CPU with its own fork
server for the services (`run.batch.run_many`), on the in-process engine
(``--engine``, default `run.batch.BATCH_ENGINE`); every case also runs on
the other engine in ``<out>/cases/<name>.<engine>/``, and a case whose
``telemetry.csv``, ``sonar.csv``, ``fixes.csv`` or ``events.jsonl`` differ
between the two fails (``--no-compare-engines``: one engine only). The table (case, pass/fail, what failed, each
bounded metric against its bound) is printed and written with a plot to
``<out>/regress.md`` (and ``regress.json``); the exit status is 1 if any
case failed. A case with ``known_failure`` that fails is reported ``xfail``
(with what failed) and does not set the exit status; if it passes it is
reported ``XPASS`` and does (remove the mark). ``--paths`` adds the outcome-path coverage of `tools.paths_runs`.
"""

from __future__ import annotations

import argparse
import glob
import json
import os
import shutil
import sys
import time

from common.config import ConfigError, read_toml
from run.batch import BATCH_ENGINE, case, default_workers, run_many
from run.spec import ENGINES
from run.supervisor import ROOT

#: The suite's folder.
CASES_DIR = os.path.join(ROOT, "tests", "regression")
#: Default output folder.
OUT_DIR = os.path.join(ROOT, "runs", "regress")
#: Keys a case file may have.
CASE_KEYS = {"name", "description", "known_failure", "mission", "scenario", "seed", "overrides", "fast", "tactical",
             "execution", "paper", "mission_edits", "expect", "bounds", "max_sim_time_s", "max_wall_time_s"}
#: Global metrics a bound may name (besides PHASE.final_error_m, ...).
GLOBAL_METRICS = ("sim_time_s", "wall_time_s", "fix_count", "max_fix_gap_s", "final_error_m", "final_error_rad",
                  "recoveries", "contacts")
PHASE_METRICS = ("final_error_m", "final_error_rad", "duration_s")
#: The logs that must be the same bytes whichever engine ran the case (docs/ENGINES.md).
ENGINE_LOGS = ("telemetry.csv", "sonar.csv", "fixes.csv", "events.jsonl")


def other_engine(engine: str) -> str:
    """The engine that is not ``engine``."""
    return next(e for e in ENGINES if e != engine)


def engines_differ(dir_a: str, dir_b: str) -> list[str]:
    """The `ENGINE_LOGS` whose bytes differ between two run folders (a missing
    file differs from a present one)."""
    out = []
    for name in ENGINE_LOGS:
        blobs = []
        for d in (dir_a, dir_b):
            try:
                with open(os.path.join(d, name), "rb") as fh:
                    blobs.append(fh.read())
            except OSError:
                blobs.append(None)
        if blobs[0] != blobs[1]:
            out.append(name)
    return out


class CaseError(ConfigError):
    """A case file is missing, unreadable or malformed (the message names the
    file and key)."""


def load_case(path: str) -> dict:
    """Read and check a case file; return it as a dict with defaults filled in."""
    try:
        c = read_toml(path)
    except ConfigError as exc:
        raise CaseError(str(exc)) from None
    bad = set(c) - CASE_KEYS
    if bad:
        raise CaseError(f"{path}: unknown key(s) {', '.join(sorted(bad))}")
    if "mission" not in c:
        raise CaseError(f"{path}: mission is required")
    c.setdefault("name", os.path.splitext(os.path.basename(path))[0])
    c.setdefault("scenario", "paper_tank")
    c.setdefault("seed", 1)
    c.setdefault("overrides", [])
    c.setdefault("expect", {})
    c.setdefault("bounds", {})
    for k, b in c["bounds"].items():
        if not (isinstance(b, list) and len(b) == 2 and all(isinstance(x, (int, float)) for x in b)):
            raise CaseError(f"{path}: bounds.{k} must be [min, max]")
        if k not in GLOBAL_METRICS and not (k.count(".") == 1 and k.split(".")[1] in PHASE_METRICS):
            raise CaseError(f"{path}: bounds.{k}: unknown metric")
    c["path"] = path
    return c


def load_suite(cases_dir: str = CASES_DIR, fast_only: bool = False, names: list[str] | None = None) -> list[dict]:
    cases = [load_case(p) for p in sorted(glob.glob(os.path.join(cases_dir, "*.toml")))]
    if fast_only:
        cases = [c for c in cases if c.get("fast")]
    if names:
        cases = [c for c in cases if c["name"] in names]
    return cases


def case_spec(c: dict) -> dict:
    """The case's run, in the JSON form of a `run.spec.RunSpec`."""
    spec = {k: c[k] for k in ("mission", "scenario", "seed", "overrides") if k in c}
    for k in ("tactical", "execution", "paper", "mission_edits", "max_sim_time_s", "max_wall_time_s"):
        if c.get(k):
            spec[k] = c[k]
    return spec


def trace_of(summary: dict) -> list[str]:
    return [f"{p['name']}:{p['outcome']}" for p in summary.get("phases", [])]


def without_recoveries(trace: list[str]) -> list[str]:
    """The trace without the lost-target recoveries: a ``P:target_lost`` visit
    and the re-search visit right after it that ended ``target_found``."""
    out, skip_next = [], False
    for step in trace:
        if skip_next and step.endswith(":target_found"):
            skip_next = False
            continue
        skip_next = step.endswith(":target_lost")
        if not skip_next:
            out.append(step)
    return out


def metrics(summary: dict) -> dict:
    """The metrics a bound can name, from a run's summary."""
    m = {k: summary.get(k) for k in ("sim_time_s", "wall_time_s", "fix_count", "max_fix_gap_s")}
    # the poses eq 27 judged (pose and station phases); a surface that holds
    # its pose on the way up has its own PHASE.final_error_m
    held = [p for p in summary["phases"] if p["outcome"] == "reached" and p.get("final_error_m") is not None
            and p.get("eq27") is not None]
    errs = [p["final_error_m"] for p in held]
    rads = [p["final_error_rad"] for p in held]
    m["recoveries"] = sum(p["outcome"] == "target_lost" for p in summary["phases"])
    m["contacts"] = len(summary.get("contacts") or [])
    m["final_error_m"] = max(errs) if errs else None
    m["final_error_rad"] = max(rads) if rads else None
    for p in summary["phases"]:           # a phase visited twice: its last visit
        m[f"{p['name']}.final_error_m"] = p.get("final_error_m")
        m[f"{p['name']}.final_error_rad"] = p.get("final_error_rad")
        m[f"{p['name']}.duration_s"] = p["t_end"] - p["t_start"]
    return m


def check_case(case: dict, result: dict) -> dict:
    """Compare a run's result with what its case expects; return the verdict."""
    failed = []
    s = result.get("summary")
    rows = []
    if s is None:
        failed.append(f"run {result.get('outcome')}: {result.get('cause')}")
        return {"name": case["name"], "passed": False, "failed": failed, "metrics": rows, "cause": result.get("cause"),
                "contacts": None, "status": status_of(case, False), "run_dir": result.get("run_dir"),
                "command": result.get("command")}
    exp = case["expect"]
    if "outcome" in exp and s["outcome"] != exp["outcome"]:
        failed.append(f"outcome {s['outcome']} (expected {exp['outcome']}; {s.get('cause', '')})")
    tr = trace_of(s)
    if exp.get("ignore_recoveries"):
        tr = without_recoveries(tr)
    if "trace" in exp and tr != list(exp["trace"]):
        first = next((i for i, (a, b) in enumerate(zip(tr, exp["trace"])) if a != b), min(len(tr), len(exp["trace"])))
        got = tr[first] if first < len(tr) else "(end)"
        want = exp["trace"][first] if first < len(exp["trace"]) else "(end)"
        failed.append(f"trace differs at step {first + 1}: {got} (expected {want})")
    m = metrics(s)
    for k, (lo, hi) in case["bounds"].items():
        v = m.get(k)
        ok = v is not None and lo <= v <= hi
        rows.append({"metric": k, "value": v, "min": lo, "max": hi, "ok": ok})
        if not ok:
            failed.append(f"{k} = {fmt(v)} not in [{fmt(lo)}, {fmt(hi)}]")
    return {"name": case["name"], "passed": not failed, "failed": failed, "metrics": rows,
            "status": status_of(case, not failed), "outcome": s["outcome"], "cause": s.get("cause", ""),
            "contacts": len(s.get("contacts") or []), "why": (s.get("why") or {}).get("line"),
            "trace": tr, "run_dir": result.get("run_dir"),
            "command": result.get("command"), "sim_time_s": s["sim_time_s"], "wall_time_s": s["wall_time_s"]}


def status_of(case: dict, passed: bool) -> str:
    """pass | FAIL | xfail (known failure that failed) | XPASS (known failure that passed)."""
    if case.get("known_failure"):
        return "XPASS" if passed else "xfail"
    return "pass" if passed else "FAIL"


def counts_as_failure(v: dict) -> bool:
    return v["status"] in ("FAIL", "XPASS")


def fmt(v) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.3g}" if abs(v) < 100 else f"{v:.1f}"
    return str(v)


def run_suite(cases: list[dict], out_dir: str = OUT_DIR, workers: int | None = None,
              figures: bool = False, quiet: bool = False, engine: str = BATCH_ENGINE,
              compare_engines: bool = True) -> list[dict]:
    """Run the cases (in parallel), check them; return one verdict per case.

    Each case runs on ``engine`` (its verdict) in ``cases/<name>/``; with
    ``compare_engines`` also on the other engine in ``cases/<name>.<engine>/``,
    and a case whose `ENGINE_LOGS` differ between the two fails.
    """
    cases_root = os.path.join(out_dir, "cases")
    other = other_engine(engine)
    runs = [(i, engine, os.path.join(cases_root, c["name"])) for i, c in enumerate(cases)]
    if compare_engines:
        runs += [(i, other, os.path.join(cases_root, f"{c['name']}.{other}")) for i, c in enumerate(cases)]
    for _, _, d in runs:
        if os.path.exists(d):
            shutil.rmtree(d)
    os.makedirs(cases_root, exist_ok=True)

    def progress(k, r):
        i, eng, _ = runs[k]
        if not quiet:
            v = check_case(cases[i], r)
            print(f"  {v['status']:<5}  {cases[i]['name']}  [{eng}] "
                  f"({fmt((r.get('summary') or {}).get('wall_time_s'))} s wall)", flush=True)

    results = run_many([case(case_spec(cases[i]), d, engine=e, figures=figures) for i, e, d in runs],
                       workers=workers, on_result=progress)
    out = []
    for i, c in enumerate(cases):
        v = check_case(c, results[i])
        v["engine"] = engine
        if compare_engines:
            differ = engines_differ(runs[i][2], runs[len(cases) + i][2])
            v["engines_identical"] = not differ
            if differ:
                v["failed"].append(f"{engine} and {other} engines differ in {', '.join(differ)}")
                v["passed"] = False
                v["status"] = status_of(c, False)
        v["known_failure"] = c.get("known_failure", "")
        out.append(v)
    return out


def table_markdown(verdicts: list[dict]) -> str:
    lines = ["| case | result | outcome (cause) | contacts | what failed | metrics (value in [min, max]) | engines' logs |",
             "|---|---|---|---|---|---|---|"]
    for v in verdicts:
        ms = "; ".join(f"{r['metric']} {fmt(r['value'])} in [{fmt(r['min'])}, {fmt(r['max'])}]"
                       + ("" if r["ok"] else " **NO**") for r in v["metrics"])
        st = v["status"] if not counts_as_failure(v) else f"**{v['status']}**"
        oc = f"{v.get('outcome', '-')}" + (f" ({v['cause']})" if v.get("cause") and v.get("outcome") != "success" else "")
        same = {True: "identical", False: "**differ**"}.get(v.get("engines_identical"), "not compared")
        lines.append(f"| {v['name']} | {st} | {oc} | {fmt(v.get('contacts'))} | "
                     f"{'; '.join(v['failed']) or ''} | {ms} | {same} |")
    return "\n".join(lines)


def plot_bounds(verdicts: list[dict], path: str) -> None:
    """Each bounded metric as a fraction of its range: 0 = min, 1 = max (outside = failed)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    labels, vals, cols = [], [], []
    for v in verdicts:
        for r in v["metrics"]:
            span = (r["max"] - r["min"]) or 1.0
            x = (r["value"] - r["min"]) / span if r["value"] is not None else -0.2
            labels.append(f"{v['name']}: {r['metric']}")
            vals.append(x)
            cols.append("tab:green" if r["ok"] else "tab:red")
    fig, ax = plt.subplots(figsize=(9, 0.22 * len(labels) + 1.2))
    ax.barh(range(len(labels)), vals, color=cols)
    ax.axvline(0, color="k", lw=0.8)
    ax.axvline(1, color="k", lw=0.8)
    ax.set_yticks(range(len(labels)), labels, fontsize=6)
    ax.invert_yaxis()
    ax.set_xlabel("(value - min) / (max - min): inside [0, 1] passes")
    ax.set_title("Regression metrics against their bounds")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def write_report(verdicts: list[dict], out_dir: str, wall_s: float, workers: int, paths_md: str = "") -> str:
    os.makedirs(out_dir, exist_ok=True)
    n_fail = sum(counts_as_failure(v) for v in verdicts)
    n_x = sum(v["status"] == "xfail" for v in verdicts)
    table = table_markdown(verdicts)
    plot_bounds(verdicts, os.path.join(out_dir, "bounds.png"))
    from tools.campaign import code_version
    ver = code_version()
    mod = f" (modified since: {', '.join(ver['modified'])})" if ver["modified"] else ""
    md = [f"# Regression runs\n", f"Code at commit {ver['commit']}{mod}.\n",
          f"{len(verdicts)} cases, {len(verdicts) - n_fail - n_x} passed, {n_x} known failures, {n_fail} failed; "
          f"{wall_s:.1f} s wall with {workers} parallel runs (lockstep).\n", table, "",
          "![metrics against bounds](bounds.png)\n", "## Cases\n"]
    for v in verdicts:
        rel = os.path.relpath(v["run_dir"], out_dir) if v.get("run_dir") else ""
        md.append(f"### {v['name']}: {v['status']}\n")
        if v.get("known_failure"):
            md.append(f"- known failure: {v['known_failure']}")
        md.append(f"- trace: {' -> '.join(v.get('trace', []))} -> {v.get('outcome', '?')}"
                  + (f" (cause: {v['cause']})" if v.get("cause") and v.get("outcome") != "success" else ""))
        md.append(f"- contacts: {fmt(v.get('contacts'))}")
        if v.get("why"):
            md.append(f"- why: {v['why']}")
        md.append(f"- reproduce: `{v.get('command')}`")
        md.append(f"- run folder: `{rel}`")
        if os.path.exists(os.path.join(v.get("run_dir") or "", "fig8_poses.png")):
            md.append(f"\n![{v['name']} poses]({rel}/fig8_poses.png) ![{v['name']} position]({rel}/fig9_position.png)")
        md.append("")
    if paths_md:
        md.append(paths_md)
    with open(os.path.join(out_dir, "regress.md"), "w", encoding="utf-8") as fh:
        fh.write("\n".join(md) + "\n")
    with open(os.path.join(out_dir, "regress.json"), "w", encoding="utf-8") as fh:
        json.dump(verdicts, fh, indent=2)
    return table


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cases", default=CASES_DIR, help="folder of case files (default tests/regression)")
    ap.add_argument("--out", default=OUT_DIR, help="output folder (default runs/regress)")
    ap.add_argument("--workers", type=int, default=None, help="parallel runs (default: one per core)")
    ap.add_argument("--fast", action="store_true", help="only the cases marked fast = true")
    ap.add_argument("--only", action="append", default=[], metavar="NAME", help="only this case (repeatable)")
    ap.add_argument("--no-figures", action="store_true", help="skip each run's Figures 8-10")
    ap.add_argument("--engine", default=BATCH_ENGINE, choices=ENGINES,
                    help=f"engine whose runs are checked (default {BATCH_ENGINE})")
    ap.add_argument("--no-compare-engines", action="store_true",
                    help="do not also run every case on the other engine and compare the logs")
    ap.add_argument("--paths", action="append", default=[], metavar="MISSION",
                    help="also run the outcome-path coverage of this mission (repeatable)")
    args = ap.parse_args(argv)
    try:
        cases = load_suite(args.cases, fast_only=args.fast, names=args.only or None)
    except CaseError as exc:
        print(f"regress: {exc}", file=sys.stderr)
        return 2
    workers = args.workers or default_workers()
    print(f"regress: {len(cases)} cases, {workers} at a time")
    t0 = time.monotonic()
    verdicts = run_suite(cases, args.out, workers=workers, figures=not args.no_figures, engine=args.engine,
                         compare_engines=not args.no_compare_engines)
    wall = time.monotonic() - t0
    paths_md, paths_bad = "", 0
    if args.paths:
        from tools.paths_runs import coverage, coverage_markdown
        reports = [coverage(m, out_dir=os.path.join(args.out, "paths"), workers=workers) for m in args.paths]
        paths_md = "\n".join(coverage_markdown(r) for r in reports)
        paths_bad = sum(r["diverged"] for r in reports)
    table = write_report(verdicts, args.out, wall, workers, paths_md)
    print(table)
    if paths_md:
        print(paths_md)
    n_fail = sum(counts_as_failure(v) for v in verdicts)
    n_x = sum(v["status"] == "xfail" for v in verdicts)
    print(f"regress: {len(verdicts) - n_fail - n_x} passed, {n_x} known failures, {n_fail} failed "
          f"of {len(verdicts)} in {wall:.1f} s; "
          f"report {os.path.join(args.out, 'regress.md')}")
    return 1 if (n_fail or paths_bad) else 0


if __name__ == "__main__":
    sys.exit(main())
