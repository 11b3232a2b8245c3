"""``make campaign SPEC=campaigns/x.toml [ADDRESS=tcp://host:8786]``: Monte Carlo campaigns.

A spec (TOML)::

    [campaign]
    name = "five_pose_mc"          # output folder runs/campaign/<name>/ (default: the file name)
    mission = "five_pose"
    scenario = "paper_tank"
    runs = 40                      # number of missions
    seed0 = 1000                   # run i gets world seed seed0 + i
    draw_seed = 7                  # seed of the parameter draws (same spec -> same draws)
    overrides = ["current.model=constant"]   # fixed scenario keys, optional
    max_sim_time_s = 3000.0        # optional, per run
    max_wall_time_s = 600.0        # optional, per run

    [params."current.speed_m_s"]        # a scenario key (sim/README.md) ...
    dist = "uniform"                        # uniform(low, high) | normal(mean, std) |
    low = 0.0                               # lognormal(mean, sigma of log) | choice(values) |
    high = 0.02                             # fixed(value)
    [params."plant.b_x_kg_m"]           # relative = true: default * (1 + draw)
    dist = "normal"                         #   (model parameter errors: the plant
    mean = 0.0                              #   differs from config/vehicle.toml,
    std = 0.1                               #   which the controller uses)
    relative = true
    [params."tactical.psi_sw_deg"]          # tactical.NAME: a TacticalParams field
    dist = "choice"
    values = [70, 120]

Optional ``clip = [lo, hi]`` on any parameter. Useful keys: current
(``current.speed_m_s``, ``current.direction_deg`` with
``current.model=constant``), sonar noise and drop-outs
(``sonar.range_noise_m``, ``sonar.dropout_prob``, ``sonar.false_range_prob``),
thruster lag (``thrusters.screw_lag_a``), model errors (``plant.*`` with
``relative = true``), sonar mounting offset (``sonar.x_s_m``, ``sonar.y_s_m``:
the head's true place; the tactical level and the execution level keep
``config/vehicle.toml``'s).

Runs go to ``runs/campaign/<name>/runs/<id>/``; each finished run's result is
written atomically to ``results/<id>.json`` as soon as it is back, so an
interrupted campaign (Ctrl-C, a lost machine) is resumed by the same command:
runs with a result are not redone (`--fresh` starts over). The report
``report.md`` (+ ``report.json``, histograms ``hist_*.png``) gives the
success rate, time to complete, final-error and fix-gap distributions and
every failure with the command that reproduces it.

Locally the runs go to a process pool with one worker per core
(``--workers``; `run.batch.run_many`): worker ``k`` and every process of
its runs execute on CPU ``k`` (a lockstep run is a serial chain of messages,
and a wake-up across cores costs far more than one on the same core), and the
worker forks its runs' Python services from its own fork server
(`run.zygote`) instead of starting three interpreters per run. With
``--address`` they go to an existing Dask distributed scheduler (``dask
scheduler`` on one machine, ``dask worker ADDRESS --nthreads 1`` on each;
every worker needs this repository at the same path, set up with ``make
setup``). Each task is one whole run on the worker's machine, its processes
on the CPU that is least busy when it starts (``auto`` placement,
`run.placement`), its services started with ``python -m``; run folders
stay on the worker's disk (the result names the host); docs/CAMPAIGNS.md
says how to set up a cluster. ``--engine`` (``make campaign ENGINE=``): how
each run's levels run, ``inproc`` by default (`run.batch.BATCH_ENGINE`;
the same logs as ``services``, docs/ENGINES.md).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import statistics
import sys
import time

import numpy as np

from common.config import ConfigError, read_toml
from run import batch
from run.batch import BATCH_ENGINE, case, default_workers, error_result, run_case, run_many
from run.spec import ENGINES, RunSpec
from run.supervisor import ROOT

#: Default output root.
CAMPAIGN_ROOT = os.path.join(ROOT, "runs", "campaign")
#: Histogram bins.
HIST_BINS = 15
DISTS = {"uniform": ("low", "high"), "normal": ("mean", "std"), "lognormal": ("mean", "sigma"),
         "choice": ("values",), "fixed": ("value",)}


class SpecError(ConfigError):
    """A campaign spec is missing, unreadable or malformed (the message names
    the file or the key)."""


def load_spec(path: str) -> dict:
    try:
        doc = read_toml(path)
    except ConfigError as exc:
        raise SpecError(str(exc)) from None
    c = dict(doc.get("campaign", {}))
    if "mission" not in c:
        raise SpecError(f"{path}: campaign.mission is required")
    c.setdefault("name", os.path.splitext(os.path.basename(path))[0])
    c.setdefault("scenario", "paper_tank")
    c.setdefault("runs", 10)
    c.setdefault("seed0", 1)
    c.setdefault("draw_seed", 0)
    c.setdefault("overrides", [])
    params = doc.get("params", {})
    for key, p in params.items():
        d = p.get("dist")
        if d not in DISTS:
            raise SpecError(f"{path}: params.{key}.dist must be one of {', '.join(DISTS)}")
        for need in DISTS[d]:
            if need not in p:
                raise SpecError(f"{path}: params.{key}: {d} needs {need}")
    c["params"] = params
    bad = set(doc) - {"campaign", "params"}
    if bad:
        raise SpecError(f"{path}: unknown section(s) {', '.join(sorted(bad))}")
    return c


def scenario_default(scenario: str, key: str) -> float:
    """The value a scenario key has without overrides (for ``relative = true``)."""
    from sim.scenario import load_scenario
    sec, _, name = key.partition(".")
    d = load_scenario(scenario).to_dict()
    if name.endswith("_deg"):
        return math.degrees(d[sec][name[:-4] + "_rad"])
    return d[sec][name]


def draw_runs(c: dict) -> list[dict]:
    """The campaign's run specs, drawn reproducibly from ``draw_seed``."""
    rng = np.random.default_rng(c["draw_seed"])
    defaults = {k: scenario_default(c["scenario"], k) for k, p in c["params"].items()
                if p.get("relative") and not k.startswith("tactical.")}
    specs = []
    for i in range(int(c["runs"])):
        overrides, tactical, drawn = list(c["overrides"]), {}, {}
        for key, p in c["params"].items():        # in file order: same spec, same draws
            d = p["dist"]
            if d == "uniform":
                v = float(rng.uniform(p["low"], p["high"]))
            elif d == "normal":
                v = float(rng.normal(p["mean"], p["std"]))
            elif d == "lognormal":
                v = float(rng.lognormal(p["mean"], p["sigma"]))
            elif d == "choice":
                v = p["values"][int(rng.integers(len(p["values"])))]
            else:
                v = p["value"]
            if p.get("relative"):
                v = defaults[key] * (1.0 + v)
            if "clip" in p:
                v = min(max(v, p["clip"][0]), p["clip"][1])
            if isinstance(v, float):
                v = round(v, 6)
            drawn[key] = v
            if key.startswith("tactical."):
                tactical[key.split(".", 1)[1]] = v
            else:
                overrides.append(f"{key}={v if isinstance(v, str) else json.dumps(v)}")
        spec = {"mission": c["mission"], "scenario": c["scenario"], "seed": int(c["seed0"]) + i,
                "overrides": overrides}
        if tactical:
            spec["tactical"] = tactical
        for k in ("max_sim_time_s", "max_wall_time_s"):
            if k in c:
                spec[k] = c[k]
        specs.append({"id": f"run{i:04d}", "spec": spec, "drawn": drawn})
    return specs


#: The folders whose code decides a run's result (for `code_version`).
CODE_DIRS = ("strategic", "tactical", "execution", "sim", "bridge", "run", "engine", "config", "missions", "tools")


def code_version() -> dict:
    """The commit and whether the levels' code differs from it (a reproduce
    command is exact only for the same code)."""
    import subprocess
    try:
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                              cwd=ROOT, timeout=10).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--", *CODE_DIRS], capture_output=True,
                               text=True, cwd=ROOT, timeout=10).stdout.split("\n")
        dirty = sorted({ln[3:].strip() for ln in dirty if ln.strip() and not ln.startswith("??")})
    except (OSError, subprocess.SubprocessError):
        return {"commit": "unknown", "modified": []}
    return {"commit": head, "modified": dirty}


def _write_atomic(path: str, obj) -> None:
    tmp = f"{path}.tmp{os.getpid()}"
    with open(tmp, "w", encoding="utf-8") as fh:
        json.dump(obj, fh, indent=2)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def _remote_run(spec: RunSpec) -> dict:
    """One run on a Dask worker (a top-level function, so it pickles by name)."""
    if os.path.exists(spec.run_dir):          # a run cut short before: start it again
        shutil.rmtree(spec.run_dir)
    try:
        return run_case(spec)
    except Exception as exc:  # noqa: BLE001
        return error_result(spec, exc)


def run_campaign(c: dict, out_root: str = CAMPAIGN_ROOT, workers: int | None = None, address=None,
                 limit: int | None = None, fresh: bool = False, quiet: bool = False,
                 engine: str = BATCH_ENGINE) -> dict:
    """Run (or resume) a campaign; return its report dict.

    ``engine``: how each run's levels run (`run.spec.ENGINES`; the
    logs are the same bytes either way, docs/ENGINES.md).

    ``address``: a Dask scheduler address, or a ``distributed.Client`` /
    ``LocalCluster`` object; None: a local process pool of ``workers``.
    ``limit``: run at most this many of the missing runs (then stop, as an
    interruption would).
    """
    out = os.path.join(out_root, c["name"])
    if fresh and os.path.exists(out):
        shutil.rmtree(out)
    res_dir, runs_dir = os.path.join(out, "results"), os.path.join(out, "runs")
    os.makedirs(res_dir, exist_ok=True)
    os.makedirs(runs_dir, exist_ok=True)
    plan = draw_runs(c)
    with open(os.path.join(out, "plan.json"), "w", encoding="utf-8") as fh:
        json.dump({"campaign": {k: v for k, v in c.items()}, "runs": plan}, fh, indent=2)
    todo = [r for r in plan if not os.path.exists(os.path.join(res_dir, f"{r['id']}.json"))]
    skipped = len(plan) - len(todo)
    if limit is not None:
        todo = todo[:limit]
    if not quiet:
        print(f"campaign {c['name']}: {len(plan)} runs, {skipped} done before, {len(todo)} to run")
    t0 = time.monotonic()

    version = code_version()

    def keep(item, result):
        result = {**result, "id": item["id"], "drawn": item["drawn"], "code": version}
        _write_atomic(os.path.join(res_dir, f"{item['id']}.json"), result)
        if not quiet:
            s = result.get("summary") or {}
            print(f"  {item['id']} seed {item['spec']['seed']}: {result['outcome']}"
                  f" ({s.get('sim_time_s', 0):.0f} s sim) on {result.get('host')}", flush=True)

    n_workers = workers or default_workers()
    runner = ("local process pool (a CPU" + (" and a fork server" if batch.USE_ZYGOTE else "") + " per worker)"
              if n_workers > 1 else "this process, serially")
    if address is None:
        dirs = [os.path.join(runs_dir, r["id"]) for r in todo]
        for d in dirs:
            if os.path.exists(d):
                shutil.rmtree(d)
        run_many([case(r["spec"], d, engine=engine) for r, d in zip(todo, dirs)], workers=n_workers,
                 on_result=lambda i, res: keep(todo[i], res))
    else:
        from distributed import Client, as_completed
        own = isinstance(address, str)
        client = Client(address) if own else (address if isinstance(address, Client) else Client(address))
        try:
            n_workers = sum(w.get("nthreads", 1) for w in client.scheduler_info()["workers"].values())
            runner = f"dask distributed at {client.scheduler.address}"
            futs = {client.submit(_remote_run, case(r["spec"], os.path.join(runs_dir, r["id"]), engine=engine),
                                  key=f"{c['name']}-{r['id']}-{time.time_ns()}", pure=False): r for r in todo}
            for f in as_completed(futs):
                keep(futs[f], f.result())
        finally:
            if own or not isinstance(address, Client):
                client.close()
    wall = time.monotonic() - t0
    report = make_report(c, out, plan)
    report["this_invocation"] = {"ran": len(todo), "skipped_done": skipped, "wall_s": wall,
                                 "workers": n_workers, "engine": f"{runner}; {engine} engine",
                                 "missions_per_min": 60.0 * len(todo) / wall if todo and wall > 0 else None}
    write_report(report, out)
    return report


def _worst_final_error(s: dict):
    errs = [p["final_error_m"] for p in s["phases"] if p["outcome"] == "reached" and p.get("final_error_m") is not None]
    return max(errs) if errs else None


def make_report(c: dict, out: str, plan: list[dict]) -> dict:
    """Success rate, distributions and failures, from the results/ folder."""
    results = []
    for r in plan:
        p = os.path.join(out, "results", f"{r['id']}.json")
        if os.path.exists(p):
            with open(p, encoding="utf-8") as fh:
                results.append(json.load(fh))
    ok = [r for r in results if r["outcome"] == "success"]
    bad = [r for r in results if r["outcome"] != "success"]
    n_contacts = [len((r.get("summary") or {}).get("contacts") or []) for r in results]
    causes: dict = {}
    for r in bad:
        causes[r["cause"]] = causes.get(r["cause"], 0) + 1

    def dist(vals):
        vals = [v for v in vals if v is not None]
        if not vals:
            return {"n": 0}
        q = np.percentile(vals, [5, 50, 95])
        return {"n": len(vals), "min": min(vals), "p5": float(q[0]), "median": float(q[1]),
                "p95": float(q[2]), "max": max(vals), "mean": statistics.fmean(vals)}
    data = {
        "time_to_complete_s": [r["summary"]["sim_time_s"] for r in ok],
        "final_error_m": [_worst_final_error(r["summary"]) for r in ok],
        "max_fix_gap_s": [r["summary"]["max_fix_gap_s"] for r in results if r.get("summary")],
    }
    return {"name": c["name"], "mission": c["mission"], "scenario": c["scenario"],
            "planned": len(plan), "finished": len(results), "succeeded": len(ok),
            "success_rate": len(ok) / len(results) if results else None,
            "runs_with_contacts": sum(1 for n in n_contacts if n), "contacts": sum(n_contacts),
            "causes": dict(sorted(causes.items(), key=lambda kv: (-kv[1], kv[0]))),
            "distributions": {k: dist(v) for k, v in data.items()}, "samples": data,
            "failures": [{"id": r["id"], "seed": r["spec"]["seed"], "outcome": r["outcome"], "cause": r["cause"],
                          "contacts": len((r.get("summary") or {}).get("contacts") or []),
                          "why": ((r.get("summary") or {}).get("why") or {}).get("line"),
                          "trace": [f"{p['name']}:{p['outcome']}" for p in (r.get("summary") or {}).get("phases", [])],
                          "drawn": r["drawn"], "host": r.get("host"), "run_dir": r.get("run_dir"),
                          "code": r.get("code"),
                          "command": r.get("command") or RunSpec.from_dict(r["spec"]).command()} for r in bad]}


def draw_hist(ax, vals: list) -> None:
    """A histogram of one value per run (None: not counted); the count axis in whole runs."""
    from matplotlib.ticker import MaxNLocator
    vals = [v for v in vals if v is not None]
    if vals:
        ax.hist(vals, bins=HIST_BINS)
    ax.yaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_ylabel("runs")


def write_report(rep: dict, out: str) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    labels = {"time_to_complete_s": "time to complete (simulated s, successful runs)",
              "final_error_m": "worst final pose error (m, successful runs)",
              "max_fix_gap_s": "largest fix gap (s, all runs)"}
    for k, vals in rep["samples"].items():
        fig, ax = plt.subplots(figsize=(6, 3.5))
        draw_hist(ax, vals)
        ax.set_xlabel(labels[k])
        ax.set_title(f"{rep['name']}: {labels[k].split(' (')[0]}")
        fig.tight_layout()
        fig.savefig(os.path.join(out, f"hist_{k}.png"), dpi=90)
        plt.close(fig)
    inv = rep.get("this_invocation", {})
    sr = rep["success_rate"]
    md = [f"# Campaign {rep['name']}\n",
          f"{rep['mission']} on {rep['scenario']}: {rep['finished']}/{rep['planned']} runs finished, "
          f"{rep['succeeded']} succeeded (success rate {100 * sr:.1f} %)." if sr is not None else "no runs finished.",
          "", f"Contacts with a wall or the cylinder: {rep.get('contacts', 0)} in "
              f"{rep.get('runs_with_contacts', 0)} runs.", ""]
    if rep.get("causes"):
        md += ["| cause of failure | runs |", "|---|---|"]
        md += [f"| {c} | {n} |" for c, n in rep["causes"].items()]
        md.append("")
    if inv:
        mpm = inv.get("missions_per_min")
        md.append(f"This invocation: {inv['ran']} runs ({inv['skipped_done']} already done were skipped) in "
                  f"{inv['wall_s']:.1f} s on {inv['workers']} workers ({inv['engine']})"
                  + (f", {mpm:.1f} missions per minute." if mpm else "."))
        md.append("")
    md += ["| quantity | n | min | p5 | median | p95 | max |", "|---|---|---|---|---|---|---|"]
    for k, d in rep["distributions"].items():
        if d["n"]:
            md.append(f"| {k} | {d['n']} | {d['min']:.3g} | {d['p5']:.3g} | {d['median']:.3g} | "
                      f"{d['p95']:.3g} | {d['max']:.3g} |")
        else:
            md.append(f"| {k} | 0 | | | | | |")
    md += ["", "![time](hist_time_to_complete_s.png) ![error](hist_final_error_m.png) "
               "![gap](hist_max_fix_gap_s.png)", "", f"## Failures ({len(rep['failures'])})", ""]
    for f in rep["failures"]:
        md.append(f"- **{f['id']}** (seed {f['seed']}): {f['outcome']} - {f['cause']}; "
                  f"{f.get('contacts', 0)} contacts; "
                  f"trace {' -> '.join(f['trace'])}; drawn {json.dumps(f['drawn'])}; host {f['host']}")
        if f.get("why"):
            md.append(f"  - why: {f['why']}")
        code = f.get("code") or {}
        mod = f"; then modified: {', '.join(code['modified'])}" if code.get("modified") else ""
        md.append(f"  - reproduce: `{f['command']}` (code at commit {code.get('commit', '?')}{mod})")
    with open(os.path.join(out, "report.md"), "w", encoding="utf-8") as fh:
        fh.write("\n".join(md) + "\n")
    with open(os.path.join(out, "report.json"), "w", encoding="utf-8") as fh:
        json.dump(rep, fh, indent=2)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("spec", help="campaign spec (TOML)")
    ap.add_argument("--address", default=None, help="Dask scheduler address (default: local process pool)")
    ap.add_argument("--workers", type=int, default=None, help="local parallel runs (default: one per core)")
    ap.add_argument("--out", default=CAMPAIGN_ROOT, help="output root (default runs/campaign)")
    ap.add_argument("--limit", type=int, default=None, help="run at most this many of the missing runs")
    ap.add_argument("--fresh", action="store_true", help="forget finished runs and start over")
    ap.add_argument("--engine", default=BATCH_ENGINE, choices=ENGINES,
                    help=f"how each run's levels run (default {BATCH_ENGINE}; the same logs either way)")
    args = ap.parse_args(argv)
    try:
        c = load_spec(args.spec)
    except SpecError as exc:
        print(f"campaign: {exc}", file=sys.stderr)
        return 2
    rep = run_campaign(c, args.out, workers=args.workers, address=args.address or None,
                       limit=args.limit, fresh=args.fresh, engine=args.engine)
    with open(os.path.join(args.out, c["name"], "report.md"), encoding="utf-8") as fh:
        print(fh.read())
    return 0 if rep["finished"] == rep["planned"] else 1


if __name__ == "__main__":
    sys.exit(main())
