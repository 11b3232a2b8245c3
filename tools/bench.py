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
  them (every process on one CPU, run/placement.py; the Python services
  forked from a fork server, run/zygote.py), interleaved with as many
  unpinned runs (``five_pose_rtf_unpinned`` and the ratio) and as many with
  ``python -m`` services (``*_no_fork_server``); goals rtf >= 300, whole process < 5 s.
- ``five_pose_rtf_inproc``: the same runs on the in-process engine
  (``--engine inproc``, docs/ENGINES.md), interleaved with the others, and
  ``five_pose_rtf_ratio_inproc_services`` (over ``five_pose_rtf``, which is the
  services engine's); goal >= 5 (stretch 10). ``loop_tick_us_services`` /
  ``loop_tick_us_inproc``: the tick loop's wall time per tick of the same runs
  (the strategic level's decisions, about 60 held ticks a run, included).
- ``tick_us_services`` / ``tick_us_inproc``: the median wall time of one tick
  (`sim.service.SimService.step`, timed in this process, which hosts the
  world; the other levels are forked services on the same CPU, or in this
  process with the in-process engine) over `TICK_RUNS` interleaved five_pose
  runs per engine; held ticks are in the samples but not in the median.
  Against the levels' own compute, ``compute_us_per_tick`` = ``tick_us_sim +
  tick_us_execution + ping_us_tactical`` measured again before each pair of
  runs (median):
  ``tick_ratio_inproc_compute`` = ``tick_us_inproc / compute_us_per_tick``,
  goal <= 1.5; ``tick_us_inproc_alone`` the in-process engine's whole tick
  in a hot loop with the strategic level's part answered at once in-process
  (`engine.bench`), measured between the compute measurements, and
  ``tick_ratio_inproc_alone_compute`` its ratio to them (hot loop against hot
  loops); ``tick_rtts_services`` = ``(tick_us_services -
  compute_us_per_tick) / bridge_rtt_us_python_python``, goal <= 2.5 round trips.
- ``campaign_missions_per_min``: a campaign of `BENCH_CAMPAIGN_RUNS` five_pose
  missions (paper_tank, seeds 1..N) through ``tools.campaign`` on the local
  process pool, finished missions per wall minute (pool and fork-server
  start-up, every run's start-up, tick loop and summary included), with
  ``campaign_workers`` parallel runs (one per core, each on its own CPU with
  its own fork server: run/batch.py) and ``campaign_successes``; goal >= 60.
  It is the services engine's; ``campaign_missions_per_min_inproc`` the
  in-process engine's and ``campaign_ratio_inproc_services`` their ratio: two
  halves of the campaign per engine, interleaved.
  ``campaign_run_loop_s`` and ``campaign_run_overhead_s``: medians over the
  runs of ``loop_wall_time_s`` (the world's tick loop, as summary.json
  measures it) and of the rest of the run up to its summary (``wall_time_s -
  loop_wall_time_s``: the services' and the strategic level's start-up up
  to tick 0, peers, stop, validation when not cached).
"""

from __future__ import annotations

import contextlib
import json
import os
import statistics
import subprocess
import sys
import time

from run.supervisor import PY, ROOT

BENCH_DIR = os.path.join(ROOT, "runs", "bench")
#: Round trips per bridge measurement.
RTT_N = 5000
#: five_pose runs of each placement (one CPU, unpinned) in the real-time-factor benchmark.
FIVE_POSE_RUNS = 7
#: Missions in the campaign-throughput benchmark (per engine, in two interleaved halves).
BENCH_CAMPAIGN_RUNS = 12
#: five_pose runs per engine of the tick benchmark (`bench_ticks`).
TICK_RUNS = 3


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
    from run.testing import child_env, stop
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
    (run/placement.py), then unpinned (``*_unpinned``)."""
    from run.placement import least_busy_cpu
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
                           *options],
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
    (``--cpu none``), as many with ``python -m`` services
    (``--no-fork-server``) and as many on the in-process engine; medians of each."""
    pinned, free, plain, inproc = [], [], [], []
    for _ in range(FIVE_POSE_RUNS):
        pinned.append(_five_pose_once("--cpu", "auto"))
        inproc.append(_five_pose_once("--cpu", "auto", "--engine", "inproc"))
        free.append(_five_pose_once("--cpu", "none"))
        plain.append(_five_pose_once("--cpu", "auto", "--no-fork-server"))
    med = lambda rs, k: statistics.median(r[k] for r in rs)
    every = pinned + free + plain + inproc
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
    results["five_pose_rtf_inproc"] = med(inproc, "rtf")
    results["five_pose_rtf_inproc_min"] = min(r["rtf"] for r in inproc)
    results["five_pose_wall_s_inproc"] = med(inproc, "wall_s")
    results["five_pose_rtf_ratio_inproc_services"] = results["five_pose_rtf_inproc"] / results["five_pose_rtf"]
    dt_us = 0.1e6
    results["loop_tick_us_services"] = dt_us / results["five_pose_rtf"]
    results["loop_tick_us_inproc"] = dt_us / results["five_pose_rtf_inproc"]


def _tick_run(engine: str, cpus: set[int], run_dir: str) -> list[float]:
    """One five_pose run with the world in this process; the wall time of every
    tick (`SimService.step`), s. ``services``: the tactical and execution
    levels are services forked from a fork server, every process on ``cpus``;
    ``inproc``: they are in this process (`engine.inproc.Engine`)."""
    from bridge.client import Client
    from run.launcher import Launcher, fork_server
    from engine.inproc import Engine
    from sim.scenario import load_scenario
    from sim.service import SimService
    from sim.world import World
    from run.supervisor import resolve_mission, strategic_argv, tank_arg
    os.makedirs(run_dir)
    sc = load_scenario("paper_tank")
    samples: list[float] = []
    mine = os.sched_getaffinity(0)
    eng = None
    with fork_server(cpus=cpus) if engine == "services" else contextlib.nullcontext():
        launcher = Launcher(run_dir, cpus=cpus)
        try:
            if engine == "inproc":
                eng = Engine(World(sc, 1), run_dir)
                ss, tactical_ep = eng.sim, eng.tactical.svc.endpoint
            else:
                eps = launcher.start_services({
                    "execution": [PY, "-m", "execution.service", "--run-dir", run_dir],
                    "tactical": [PY, "-m", "tactical.service"]})
                launcher.request("tactical", "peers", execution=eps["execution"], tactical=eps["tactical"])
                ss = SimService(World(sc, 1), run_dir)
                ss.tactical = Client(eps["tactical"], timeout_s=5.0, retries=0, context=ss.svc.ctx)
                ss.execution = Client(eps["execution"], timeout_s=5.0, retries=0, context=ss.svc.ctx)
                tactical_ep = eps["tactical"]
            strat = launcher.spawn("strategic", strategic_argv(resolve_mission("five_pose"), tank_arg(sc),
                                                               "--tactical", tactical_ep, "--run-dir", run_dir),
                                   stdout=subprocess.DEVNULL)
            os.sched_setaffinity(0, cpus)
            ss.on_start({"mode": "lockstep", "warp": 1.0, "max_sim_time_s": 3000.0}, None)
            step, perf = ss.step, time.perf_counter

            def timed():
                t0 = perf()
                step()
                samples.append(perf() - t0)
                if ss.ended:
                    ss.svc.stopping = True     # out of SimService.run
            ss.step = timed
            ss.run()                           # the world's own loop
            strat.wait(60)
        finally:
            os.sched_setaffinity(0, mine)
            if eng is not None:
                eng.close()
            launcher.stop_all()
    if len(samples) < 100:
        raise RuntimeError(f"{engine} tick run made only {len(samples)} ticks")
    return samples


def bench_ticks(results: dict) -> None:
    """`TICK_RUNS` interleaved runs per engine of `_tick_run` (see the module docstring)."""
    import shutil
    from run.placement import place
    root = os.path.join(BENCH_DIR, "ticks")
    shutil.rmtree(root, ignore_errors=True)
    from execution.bench import bench_tick as exec_tick
    from sim.bench import bench_tick as sim_tick
    from tactical.bench import bench_ping
    from engine.bench import bench_tick as engine_tick
    meds: dict = {"services": [], "inproc": []}
    computes, alone = [], []
    for i in range(TICK_RUNS):
        # the levels' own compute again just before each pair of runs, so the
        # ratios compare figures of the same minutes; the engine's whole tick in
        # the same kind of hot loop between them
        computes.append(sim_tick(1000) + exec_tick(1000) + bench_ping(1000))
        alone.append(engine_tick(1500))
        computes.append(sim_tick(1000) + exec_tick(1000) + bench_ping(1000))
        for engine in meds:
            with place("auto") as p:
                s = _tick_run(engine, p.cpus, os.path.join(root, f"{engine}-{i}"))
            meds[engine].append(1e6 * statistics.median(s))
    results["tick_us_services"] = statistics.median(meds["services"])
    results["tick_us_inproc"] = statistics.median(meds["inproc"])
    compute = statistics.median(computes)
    results["compute_us_per_tick"] = compute
    results["tick_ratio_inproc_compute"] = results["tick_us_inproc"] / compute
    results["tick_us_inproc_alone"] = statistics.median(alone)
    results["tick_ratio_inproc_alone_compute"] = results["tick_us_inproc_alone"] / compute
    results["tick_ratio_services_compute"] = results["tick_us_services"] / compute
    if "bridge_rtt_us_python_python" in results:
        results["tick_rtts_services"] = ((results["tick_us_services"] - compute)
                                         / results["bridge_rtt_us_python_python"])
    results["tick_ratio_services_inproc"] = results["tick_us_services"] / results["tick_us_inproc"]


def bench_campaign(results: dict) -> None:
    """Per engine, two campaigns of half of `BENCH_CAMPAIGN_RUNS` five_pose
    missions, the engines taking turns (services, inproc, services, inproc)."""
    from tools.campaign import run_campaign
    from run.batch import default_workers
    half = BENCH_CAMPAIGN_RUNS // 2
    acc = {e: {"ran": 0, "wall": 0.0, "ok": 0, "runs": []} for e in ("services", "inproc")}
    for k in range(2):
        for engine, a in acc.items():
            c = {"name": f"bench_five_pose_{engine}_{k}", "mission": "five_pose", "scenario": "paper_tank",
                 "runs": half, "seed0": 1 + k * half, "draw_seed": 0, "overrides": [],
                 "params": {}}
            rep = run_campaign(c, os.path.join(BENCH_DIR, "campaign"), workers=default_workers(), fresh=True,
                               quiet=True, engine=engine)
            inv = rep["this_invocation"]
            a["ran"] += inv["ran"]
            a["wall"] += inv["wall_s"]
            a["ok"] += rep["succeeded"]
            results["campaign_workers"] = inv["workers"]
            for i in range(half):
                with open(os.path.join(BENCH_DIR, "campaign", c["name"], "results", f"run{i:04d}.json"),
                          encoding="utf-8") as fh:
                    s = json.load(fh).get("summary")
                if s:
                    a["runs"].append(s)
    for engine, a in acc.items():
        sfx = "" if engine == "services" else "_inproc"
        results[f"campaign_missions_per_min{sfx}"] = 60.0 * a["ran"] / a["wall"] if a["wall"] > 0 else None
        results[f"campaign_runs{sfx}"] = a["ran"]
        results[f"campaign_successes{sfx}"] = a["ok"]
        if a["runs"]:
            results[f"campaign_run_loop_s{sfx}"] = statistics.median(s["loop_wall_time_s"] for s in a["runs"])
            results[f"campaign_run_overhead_s{sfx}"] = statistics.median(
                s["wall_time_s"] - s["loop_wall_time_s"] for s in a["runs"])
    if results.get("campaign_missions_per_min") and results.get("campaign_missions_per_min_inproc"):
        results["campaign_ratio_inproc_services"] = (results["campaign_missions_per_min_inproc"]
                                                     / results["campaign_missions_per_min"])


#: Missions of the envelope benchmark inside `make bench` (`bench_envelope`; the
#: full benchmark, 200 per scenario, is `make envelope`).
BENCH_ENVELOPE_N = 40


def bench_envelope(results: dict) -> None:
    """The envelope benchmark (tools/envelope.py) on `BENCH_ENVELOPE_N`
    missions of paper_tank, with its own seed: success rate, completion and
    station errors, runs with a contact, and its missions per minute."""
    from tools.envelope import DEFAULT_SEED, EnvelopeSpec, run_envelope
    t0 = time.monotonic()
    rep = run_envelope(EnvelopeSpec(n=BENCH_ENVELOPE_N, seed=DEFAULT_SEED, scenarios=("paper_tank",)),
                       out=os.path.join(BENCH_DIR, "envelope"))
    wall = time.monotonic() - t0
    s = rep["scenarios"]["paper_tank"]
    results["envelope_runs"] = s["runs"]
    results["envelope_success_rate"] = s["success_rate"]
    results["envelope_runs_with_contact"] = s["runs_with_contact"]
    results["envelope_completion_error_m_median"] = s["completion_error_m"].get("median")
    results["envelope_completion_error_m_max"] = s["completion_error_m"].get("max")
    results["envelope_station_error_m_p95"] = s["station_error_m"].get("p95")
    results["envelope_missions_per_min"] = 60.0 * s["runs"] / wall if wall > 0 else None


GOALS = {
    "envelope_success_rate": (">=", 0.95),
    "envelope_completion_error_m_median": ("<", 0.05),
    "envelope_completion_error_m_max": ("<", 0.10),
    "envelope_station_error_m_p95": ("<", 0.05),
    "bridge_rtt_us_prolog_python": ("<", 100.0),
    "bridge_rtt_ratio": ("<=", 1.5),
    "tick_us_sim": ("<", 100.0),
    "tick_us_execution": ("<", 100.0),
    "ping_us_tactical": ("<", 50.0),
    "five_pose_rtf": (">=", 300.0),
    "five_pose_wall_s": ("<", 5.0),
    "campaign_missions_per_min": (">=", 60.0),
    "five_pose_rtf_ratio_inproc_services": (">=", 5.0),
    "tick_ratio_inproc_compute": ("<=", 1.5),
    "tick_rtts_services": ("<=", 2.5),
}
#: Stretch goals, reported beside the goals.
STRETCH = {"five_pose_rtf_ratio_inproc_services": (">=", 10.0)}


def main() -> int:
    os.makedirs(BENCH_DIR, exist_ok=True)
    results: dict = {"machine_cpus": os.cpu_count()}
    errors = {}
    results["date"] = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    for name, fn in (("bridge", bench_bridge), ("levels", bench_levels), ("ticks", bench_ticks),
                     ("five_pose", bench_five_pose), ("campaign", bench_campaign), ("envelope", bench_envelope)):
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
        goal_text = ' '.join(map(str, goal)) if goal else ''
        if k in STRETCH and isinstance(v, (int, float)):
            op, g = STRETCH[k]
            goal_text += f" (stretch {op} {g})"
            met += " (stretch " + ("yes" if {"<=": v <= g, ">=": v >= g}[op] else "no") + ")"
        lines.append(f"| {k} | {val} | {goal_text} | {met} |")
    table = "\n".join(lines)
    with open(os.path.join(BENCH_DIR, "bench.md"), "w", encoding="utf-8") as fh:
        fh.write(table + "\n")
    print(table)
    for k, e in errors.items():
        print(f"benchmark {k} failed: {e}", file=sys.stderr)
    return 1 if errors else 0


if __name__ == "__main__":
    sys.exit(main())
