"""``make bench``: every benchmark in one run, side by side.

Writes ``runs/bench/bench.json`` and prints a table. Keys:

- ``bridge_rtt_us_prolog_python`` / ``bridge_rtt_us_python_python`` (median and
  p99 of a small ``ping`` round trip to the same Python service, from SWI-Prolog
  through the project's foreign library and from pyzmq), ``bridge_rtt_ratio``
  (median Prolog / median Python); every end on one CPU, as a lockstep run
  places its processes, and again unpinned (``*_unpinned``); goal ratio <= 1.5,
  Prolog median < 100 us.
- ``tick_us_sim``: the world's cost per 0.1 s tick, one ping included; goal < 100 us.
- ``tick_us_execution``: predictor plus controller per tick; goal < 100 us.
- ``ping_us_tactical``: sonar manager, segmentation and cylinder test per ping; goal < 50 us.
- ``five_pose_sim_s``, ``five_pose_wall_s`` (the whole ``python -m tools.mission``
  process, what ``make mission`` runs, figures included), ``five_pose_rtf`` (simulated s over wall s of the tick loop, start-up
  excluded); medians of `FIVE_POSE_RUNS` runs made as ``make mission`` makes
  them (every process on one CPU, bridge/placement.py; the Python services
  forked from a fork server, bridge/zygote.py), interleaved with as many
  unpinned runs (``five_pose_rtf_unpinned`` and the ratio) and as many with
  ``python -m`` services (``*_no_fork_server``); goals rtf >= 300, whole process < 5 s.
- ``campaign_missions_per_min``: a campaign of `BENCH_CAMPAIGN_RUNS` five_pose
  missions (paper_tank, seeds 1..N) through ``tools.campaign`` on the local
  process pool, finished missions per wall minute (pool and fork-server
  start-up, every run's start-up, tick loop and summary included), with
  ``campaign_workers`` parallel runs (one per core, each on its own CPU with
  its own fork server: tools/runcase.py) and ``campaign_successes``; goal >= 60.
  ``campaign_run_loop_s`` and ``campaign_run_overhead_s``: medians over the
  runs of ``loop_wall_time_s`` (the world's tick loop, as summary.json
  measures it) and of the rest of the run up to its summary (``wall_time_s -
  loop_wall_time_s``: the services' and the strategic level's start-up up
  to tick 0, peers, stop, validation when not cached).
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import time

from tools.mission import PY, ROOT

BENCH_DIR = os.path.join(ROOT, "runs", "bench")
#: Round trips per bridge measurement.
RTT_N = 5000
#: Scenario overrides of every benchmark run: contacts allowed, so that the
#: benchmark keeps timing the whole five_pose (251.5 s simulated) while the
#: set-point step still touches the east wall at 35.1 s (a fault otherwise;
#: tests/guidance_pending.py). Remove once the guidance lands.
BENCH_OVERRIDES = ['tank.contacts="allowed"']
BENCH_OVERRIDES_ARGS = [a for o in BENCH_OVERRIDES for a in ("--set", o)]
#: five_pose runs of each placement (one CPU, unpinned) in the real-time-factor benchmark.
FIVE_POSE_RUNS = 7
#: Missions in the campaign-throughput benchmark.
BENCH_CAMPAIGN_RUNS = 12


def python_rtt(endpoint: str, n: int = RTT_N) -> dict:
    from bridge.client import Client
    with Client(endpoint, timeout_s=2.0, retries=0) as c:
        for _ in range(200):
            c.request("ping")
        samples = []
        for _ in range(n):
            t0 = time.perf_counter_ns()
            c.request("ping")
            samples.append((time.perf_counter_ns() - t0) / 1000.0)
    samples.sort()
    return {"n": n, "median_us": statistics.median(samples), "p99_us": samples[int(0.99 * (n - 1))]}


def _pin(cpus):
    """A ``preexec_fn`` that pins the child to ``cpus`` (None: nothing)."""
    return (lambda: os.sched_setaffinity(0, cpus)) if cpus else None


def prolog_rtt(endpoint: str, n: int = RTT_N, cpus: set | None = None) -> dict:
    out = subprocess.run(["swipl", os.path.join(ROOT, "bridge", "prolog", "bench_rtt.pl"), endpoint, str(n)],
                         capture_output=True, text=True, cwd=ROOT, timeout=300, preexec_fn=_pin(cpus))
    if out.returncode != 0:
        raise RuntimeError(f"bench_rtt.pl failed: {out.stderr.strip()}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def _bridge_pair(cpus: set | None) -> tuple[dict, dict]:
    """(Python, Prolog) round trips to one echo service; every end on ``cpus``."""
    from bridge.testing import child_env, stop
    proc = subprocess.Popen([PY, "-m", "bridge.echo_service"], stdout=subprocess.PIPE, text=True,
                            cwd=ROOT, env=child_env(), preexec_fn=_pin(cpus))
    mine = os.sched_getaffinity(0)
    try:
        ep = proc.stdout.readline().split()[1]
        if cpus:
            os.sched_setaffinity(0, cpus)     # the client's own I/O thread inherits it
        try:
            # interleave to share the machine's state fairly: py, pl, py, pl
            py1, pl1 = python_rtt(ep), prolog_rtt(ep, cpus=cpus)
            py2, pl2 = python_rtt(ep), prolog_rtt(ep, cpus=cpus)
        finally:
            os.sched_setaffinity(0, mine)
    finally:
        stop(proc)
    return (min((py1, py2), key=lambda r: r["median_us"]), min((pl1, pl2), key=lambda r: r["median_us"]))


def bench_bridge(results: dict) -> None:
    """Both ends on one CPU, as a lockstep run places its processes
    (bridge/placement.py), then unpinned (``*_unpinned``)."""
    from bridge.placement import least_busy_cpu
    for suffix, cpus in (("", {least_busy_cpu()}), ("_unpinned", None)):
        py, pl = _bridge_pair(cpus)
        results[f"bridge_rtt_us_python_python{suffix}"] = py["median_us"]
        results[f"bridge_rtt_us_python_python_p99{suffix}"] = py["p99_us"]
        results[f"bridge_rtt_us_prolog_python{suffix}"] = pl["median_us"]
        results[f"bridge_rtt_us_prolog_python_p99{suffix}"] = pl["p99_us"]
        results[f"bridge_rtt_ratio{suffix}"] = pl["median_us"] / py["median_us"]


def bench_levels(results: dict) -> None:
    from execution.bench import bench_tick as exec_tick
    from sim.bench import bench_tick as sim_tick
    from tactical.bench import bench_ping
    results["tick_us_sim"] = sim_tick(3000)
    results["sim_rtf_alone"] = 0.1e6 / results["tick_us_sim"]
    results["tick_us_execution"] = exec_tick(3000)
    results["ping_us_tactical"] = bench_ping(3000)


def _five_pose_once(*options: str) -> dict:
    runs = os.path.join(BENCH_DIR, "runs")
    t0 = time.monotonic()
    proc = subprocess.run([PY, "-m", "tools.mission", "--mission", "five_pose", "--runs", runs,
                           *BENCH_OVERRIDES_ARGS, *options],
                          capture_output=True, text=True, cwd=ROOT, timeout=900,
                          env=dict(os.environ, PYTHONPATH=ROOT))
    wall = time.monotonic() - t0
    with open(os.path.join(runs, "latest", "summary.json"), encoding="utf-8") as fh:
        s = json.load(fh)
    return {"outcome": s["outcome"], "status": proc.returncode, "sim_s": s["sim_time_s"],
            "wall_s": wall, "rtf": s["rtf"]}


def bench_five_pose(results: dict) -> None:
    """`FIVE_POSE_RUNS` runs as ``make mission`` does them (one CPU, services
    forked from a fork server), interleaved with as many unpinned
    (``--cpu none``) and as many with ``python -m`` services
    (``--no-fork-server``); medians of each."""
    pinned, free, plain = [], [], []
    for _ in range(FIVE_POSE_RUNS):
        pinned.append(_five_pose_once("--cpu", "auto"))
        free.append(_five_pose_once("--cpu", "none"))
        plain.append(_five_pose_once("--cpu", "auto", "--no-fork-server"))
    med = lambda rs, k: statistics.median(r[k] for r in rs)
    every = pinned + free + plain
    results["five_pose_outcome"] = ",".join(sorted({r["outcome"] for r in every}))
    results["five_pose_exit_status"] = max(r["status"] for r in every)
    results["five_pose_runs"] = len(pinned)
    results["five_pose_sim_s"] = pinned[0]["sim_s"]
    results["five_pose_wall_s"] = med(pinned, "wall_s")
    results["five_pose_rtf"] = med(pinned, "rtf")
    results["five_pose_rtf_min"] = min(r["rtf"] for r in pinned)
    results["five_pose_rtf_unpinned"] = med(free, "rtf")
    results["five_pose_rtf_ratio_pinned_unpinned"] = results["five_pose_rtf"] / results["five_pose_rtf_unpinned"]
    results["five_pose_rtf_no_fork_server"] = med(plain, "rtf")
    results["five_pose_wall_s_no_fork_server"] = med(plain, "wall_s")


def bench_campaign(results: dict) -> None:
    from tools.campaign import run_campaign
    from tools.runcase import default_workers
    c = {"name": "bench_five_pose", "mission": "five_pose", "scenario": "paper_tank",
         "runs": BENCH_CAMPAIGN_RUNS, "seed0": 1, "draw_seed": 0, "overrides": list(BENCH_OVERRIDES),
         "params": {}}
    rep = run_campaign(c, os.path.join(BENCH_DIR, "campaign"), workers=default_workers(), fresh=True, quiet=True)
    inv = rep["this_invocation"]
    results["campaign_missions_per_min"] = inv["missions_per_min"]
    results["campaign_workers"] = inv["workers"]
    results["campaign_runs"] = inv["ran"]
    results["campaign_successes"] = rep["succeeded"]
    runs = []
    for i in range(BENCH_CAMPAIGN_RUNS):
        with open(os.path.join(BENCH_DIR, "campaign", c["name"], "results", f"run{i:04d}.json"),
                  encoding="utf-8") as fh:
            s = json.load(fh).get("summary")
        if s:
            runs.append(s)
    if runs:
        results["campaign_run_loop_s"] = statistics.median(s["loop_wall_time_s"] for s in runs)
        results["campaign_run_overhead_s"] = statistics.median(s["wall_time_s"] - s["loop_wall_time_s"]
                                                               for s in runs)


GOALS = {
    "bridge_rtt_us_prolog_python": ("<", 100.0),
    "bridge_rtt_ratio": ("<=", 1.5),
    "tick_us_sim": ("<", 100.0),
    "tick_us_execution": ("<", 100.0),
    "ping_us_tactical": ("<", 50.0),
    "five_pose_rtf": (">=", 300.0),
    "five_pose_wall_s": ("<", 5.0),
    "campaign_missions_per_min": (">=", 60.0),
}


def main() -> int:
    os.makedirs(BENCH_DIR, exist_ok=True)
    results: dict = {"machine_cpus": os.cpu_count()}
    errors = {}
    for name, fn in (("bridge", bench_bridge), ("levels", bench_levels), ("five_pose", bench_five_pose),
                     ("campaign", bench_campaign)):
        try:
            fn(results)
        except Exception as exc:  # noqa: BLE001 - report every benchmark that ran
            errors[name] = f"{type(exc).__name__}: {exc}"
    if errors:
        results["errors"] = errors
    with open(os.path.join(BENCH_DIR, "bench.json"), "w", encoding="utf-8") as fh:
        json.dump(results, fh, indent=2)
    lines = ["| key | value | goal | met |", "|---|---|---|---|"]
    for k, v in results.items():
        if k == "errors":
            continue
        goal = GOALS.get(k)
        met = ""
        if goal and isinstance(v, (int, float)):
            op, g = goal
            met = "yes" if {"<": v < g, "<=": v <= g, ">=": v >= g}[op] else "NO"
        val = f"{v:.2f}" if isinstance(v, float) else str(v)
        lines.append(f"| {k} | {val} | {' '.join(map(str, goal)) if goal else ''} | {met} |")
    table = "\n".join(lines)
    with open(os.path.join(BENCH_DIR, "bench.md"), "w", encoding="utf-8") as fh:
        fh.write(table + "\n")
    print(table)
    for k, e in errors.items():
        print(f"benchmark {k} failed: {e}", file=sys.stderr)
    return 1 if errors else 0


if __name__ == "__main__":
    sys.exit(main())
