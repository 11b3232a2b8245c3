"""``make bench``: every benchmark in one run, side by side.

Writes ``runs/bench/bench.json`` and prints a table. Keys:

- ``date``, ``load_average``, ``compiled`` (the compiled helpers in use,
  `compiled_paths`: ``plant,world,csvrow,predictor,law,tact,fit,wire,fused,oneway,frames,held,reqrep,xchg`` when ``make lib`` built
  them all and no ``PHOENIX_*_COMPILED=0`` switch is set).

- ``bridge_rtt_us_prolog_python`` / ``bridge_rtt_us_python_python`` (median and
  p99 of a small ``ping`` round trip to the same Python service, from SWI-Prolog
  through the project's foreign library and from pyzmq), ``bridge_rtt_ratio``
  (median Prolog / median Python); every end on one CPU, as a lockstep run
  places its processes, and again unpinned (``*_unpinned``); goal ratio <= 1.5,
  Prolog median < 100 us.
- ``tick_us_sim``, ``tick_us_execution``, ``ping_us_tactical``: each level's
  own compute per tick, the median over the ticks of one five_pose run
  (paper_tank, seed 1) of the calls the in-tick split times
  (`engine.bench.LEVEL_CALLS`), made again on the run's recorded inputs, the
  three levels in one process of their own and in the run's order, nothing
  else between their calls (`engine.replay`; every call must return what it
  returned in the run); goals < 100, < 100 and < 50 us. ``*_replay_alone``:
  the same replay of each level alone in a process of its own. The
  hot loops that had these names before 2026-12-16 are ``tick_us_sim_hot``
  (`sim.bench`: sensors and step), ``tick_us_execution_hot``
  (`execution.bench`: ``on_sensors`` of a hold) and ``ping_us_tactical_hot``
  (`tactical.bench`: ``on_sonar`` of one ping); ``replay_ticks`` and
  ``replay_calls`` count what the replays made.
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
- The tick benchmark (`bench_ticks`): `TICK_RUNS` rounds, each of a services
  run, an in-process run and a services run of the old set-up, five_pose
  (paper_tank, seed 1) with the world in this process (`_tick_run`). The
  first two run between replays of the levels' compute on one CPU
  (`BRACKET_ORDER`: C, services, C, inproc, C; `_compute_now`), so that each
  goal ratio compares a run with the compute of the same seconds: the machine
  has slow spells of a fraction of a second to some seconds that hit
  whatever runs then (docs/PERFORMANCE.md 19.bench).
  **The goal of issue 17 for the services engine reads
  ``tick_rtts_services_in_run``** = the median over the rounds of
  ``(S - C) / r``: S the round's ``tick_us_services_mission``, C the mean of
  the replays right before and right after that run (`bracketed`), r that
  run's own in-run round trip (`round_rtts`); at most 2.5 round trips.
  ``_rounds``: the rounds' values; ``compute_us_per_tick_around_services``
  the median of the rounds' C. ``tick_rtts_services_in_run_medians`` is the
  estimator before 2026-12-17, kept for the history: ``(tick_us_services_mission -
  compute_us_per_tick) / bridge_rtt_us_in_run`` (medians over all rounds, C
  the rounds' first replays, right before their services runs):

  - ``tick_us_services_mission``: the median wall time of one tick
    (`sim.service.SimService.step`) of the services engine as ``make
    mission`` runs it: Unix sockets in the run folder
    (`run.supervisor.bind_endpoint`), the tactical and execution levels
    forked from a fork server, every thread of every process (this
    process's ZeroMQ I/O threads included) on the run's one CPU; held ticks
    are in the samples but not in the median; ``_range`` over the runs.
  - ``bridge_rtt_us_in_run``: the median ``ping`` round trip from the world's
    own clients to the same runs' execution and tactical services
    (`RUN_RTT_N` each, taking turns), on the runs' sockets, processes and
    CPU: before the strategic level starts (``_before``) and after it has
    ended (``_after``); ``bridge_rtt_ratio_in_run_echo`` its ratio to
    ``bridge_rtt_us_python_python`` (the echo service on loopback TCP).
  - ``tick_services_lockstep``: how those services runs' world ticked:
    ``ring`` (three one-way messages, docs/INTERFACES.md "The lockstep
    ring"; every run) or ``round trips`` (``PHOENIX_RING=0``; any run).
  - ``loop_tick_us_services_mission`` / ``loop_tick_us_inproc_mission``: the
    same runs' tick loop per tick (as the real-time factor counts it, held
    ticks included): comparable with ``loop_tick_us_services`` /
    ``loop_tick_us_inproc`` of the five_pose part.
  - ``cpu_us_per_tick_PROCESS_main`` / ``_zmq`` (PROCESS ``world``, this
    process; ``execution``, ``tactical``): the CPU time a tick of each
    process's main thread and of its ZeroMQ threads over the same runs' tick
    loops (``/proc/<pid>/task/*/schedstat``), medians over the runs.
  - ``tick_ratio_services_compute_mission`` (over the compute),
    ``tick_ratio_services_inproc_mission`` (over ``tick_us_inproc``).
  - The old set-up, kept under its old keys for comparison with the figures
    before 2026-12-16 15:00 UTC: ``tick_us_services`` (loopback TCP, and this
    process's main thread pinned only after its ZeroMQ context had started its
    I/O threads on every CPU: on a quiet machine the scheduler runs them on
    the other CPU and every message of the world crosses cores,
    docs/PERFORMANCE.md 15.svc), ``tick_rtts_services`` = ``(tick_us_services
    - compute_us_per_tick) / bridge_rtt_us_python_python``,
    ``tick_ratio_services_compute``, ``tick_ratio_services_inproc``, and
    ``tick_rtts_services_compute_replay_alone`` / ``_compute_hot`` below.
  - ``tick_us_inproc``: the in-process engine's median tick, run as ``make
    mission ENGINE=inproc`` runs it (its sockets, for the strategic level's
    messages, as above; since 15:00 UTC that day, which moves only the held
    ticks, not in the median).

  Against the levels' own compute, ``compute_us_per_tick`` = ``tick_us_sim +
  tick_us_execution + ping_us_tactical`` replayed again in each round, right
  before its services run (the first replay of the round's bracket; before
  2026-12-17 at the round's start, before the hot loops) (median of the sums; ``compute_us_per_tick_range`` their range,
  ``*_in_ticks_bench`` each level's median, ``compute_us_per_tick_median_of_sums``
  the median of the per-tick sums). **The goal** ``tick_ratio_inproc_compute``
  (<= 1.5) is the in-process tick over the levels' compute measured in the
  same run, round by round: the median over the rounds of I / C, I the
  round's in-process median tick, C the mean of the replays right before and
  right after it on its CPU (`round_ratios`); ``_rounds`` the rounds' ratios,
  ``compute_us_per_tick_around_inproc`` the median of the rounds' C and
  ``compute_us_per_tick_bracket_range`` the range of every bracket replay,
  ``tick_bracket_rounds`` each round's bracket as it ran (C S C I C, us).
  ``tick_ratio_inproc_compute_medians`` is the estimator before 2026-12-17,
  kept for the history: ``tick_us_inproc / compute_us_per_tick`` (the median
  of the rounds' ticks over the median of the rounds' first replays, each a
  services run and a replay, some 5 s, before its in-process run; before
  2026-12-17, some 10 s before it). ``ticks_bench_wall_s``:
  the tick benchmark's wall time, ``ticks_bench_bracket_replays_s`` the part
  of it that the replays after the bracketed runs took (what the per-round
  figures added to the bench). The same with each level replayed alone
  (``compute_replay_alone_us_per_tick``, ``tick_ratio_inproc_compute_replay_alone``,
  ``tick_rtts_services_compute_replay_alone``) and with the hot loops:
  ``compute_hot_us_per_tick`` (measured
  twice a round), ``tick_ratio_inproc_compute_hot``,
  ``tick_rtts_services_compute_hot``; ``tick_us_inproc_alone`` the in-process
  engine's whole tick in a hot loop with the strategic level's part answered
  at once in-process (`engine.bench`) and ``tick_ratio_inproc_alone_compute_hot``
  its ratio to the hot loops.
  ``compute_in_tick_us_inproc``: the levels' own calls (`engine.bench.LEVEL_CALLS`)
  timed inside the ticks of one more in-process five_pose run per round
  (median per tick, ``_range`` over the runs; ``compute_in_tick_us_world`` / ``_execution`` /
  ``_tactical`` each level's), ``rest_in_tick_us_inproc`` the rest of the same ticks
  (the services' wrappers, the bridge, the logs), ``tick_us_inproc_split``
  those ticks' median and ``tick_ratio_inproc_in_tick_compute`` its ratio to
  the compute in them. The check of the compute keys:
  ``compute_ratio_replay_in_tick`` (replayed compute over the compute in the
  ticks) and ``compute_check_replay_in_tick``, "within spread" when the range
  of the replayed totals overlaps the range of the in-tick ones
  (docs/PERFORMANCE.md section 12).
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

from run.spec import TRANSPORTS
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


#: The run whose calls the replays make again (`record_five_pose`).
REPLAY_META = {"scenario": "paper_tank", "seed": 1, "max_sim_time_s": 3000.0}
REPLAY_FILE = os.path.join(BENCH_DIR, "replay", "five_pose_calls.pkl")
#: The level replays (`engine.replay`) and the keys of their per-tick medians.
REPLAY_KEYS = {"world": "tick_us_sim", "execution": "tick_us_execution", "tactical": "ping_us_tactical"}


def record_five_pose() -> str:
    """One in-process five_pose run (`_tick_run`, `REPLAY_META`) with every
    level call recorded (`engine.replay.recording`); the recording's path
    (made once per process)."""
    import shutil
    from engine.replay import recording
    from run.placement import place
    if os.path.exists(REPLAY_FILE) and getattr(record_five_pose, "done", False):
        return REPLAY_FILE
    root = os.path.dirname(REPLAY_FILE)
    shutil.rmtree(root, ignore_errors=True)
    with place("auto") as p, recording(REPLAY_META) as rec:
        _tick_run("inproc", p.cpus, os.path.join(root, "run"), record=rec)
    rec.save(REPLAY_FILE)
    record_five_pose.done = True
    return REPLAY_FILE


def _replay(what: str, path: str, cpus: set | None) -> dict:
    """``python -m engine.replay WHAT PATH`` on ``cpus``: its result, each level's
    with ``median_us`` added; refused when a call did not return what it did in the run."""
    proc = subprocess.run([PY, "-m", "engine.replay", what, path], capture_output=True, text=True,
                          cwd=ROOT, timeout=300, env=dict(os.environ, PYTHONPATH=ROOT), preexec_fn=_pin(cpus))
    if proc.returncode != 0:
        raise RuntimeError(f"engine.replay {what} failed: {proc.stderr.strip()[-400:]}")
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    for level, r in out.items():
        if r["mismatches"]:
            raise RuntimeError(f"engine.replay {what}: {r['mismatches']} of {r['calls']} calls of {level} did "
                               f"not return what the run's did (first: tick, method {r['first_mismatch']})")
        r["median_us"] = 1e6 * statistics.median(r["tick_s"])
    return out


def replay_levels(cpus: set | None = None, alone: bool = True, together: bool = True) -> tuple[dict, dict]:
    """The recording (`record_five_pose`) replayed on ``cpus``: (``together``)
    the three levels together in one process, in the run's order (``python -m
    engine.replay all``), and (``alone``) each level alone in a process of its
    own; ``({level: result}, {level: result alone})`` (``{}`` for what was not asked)."""
    path = record_five_pose()
    together = _replay("all", path, cpus) if together else {}
    apart = {level: _replay(level, path, cpus)[level] for level in REPLAY_KEYS} if alone else {}
    return together, apart


def _replay_compute(reps: dict) -> tuple[float, float]:
    """(sum of the levels' per-tick medians, median of the per-tick sums), us."""
    per_tick: dict = {}
    for r in reps.values():
        for k, v in zip(r["ticks"], r["tick_s"]):
            per_tick[k] = per_tick.get(k, 0.0) + v
    return (sum(r["median_us"] for r in reps.values()), 1e6 * statistics.median(per_tick.values()))


def bench_levels(results: dict) -> None:
    """The levels' compute per tick, replayed (`replay_levels`: ``tick_us_sim``,
    ``tick_us_execution``, ``ping_us_tactical``), and their hot loops
    (``*_hot``: `sim.bench`, `execution.bench`, `tactical.bench`)."""
    from execution.bench import bench_tick as exec_tick
    from run.placement import place
    from sim.bench import bench_tick as sim_tick
    from tactical.bench import bench_ping
    results["tick_us_sim_hot"] = sim_tick(3000)
    results["sim_rtf_alone"] = 0.1e6 / results["tick_us_sim_hot"]
    results["tick_us_execution_hot"] = exec_tick(3000)
    results["ping_us_tactical_hot"] = bench_ping(3000)
    with place("auto") as p:
        reps, apart = replay_levels(p.cpus)
    for level, key in REPLAY_KEYS.items():
        results[key] = reps[level]["median_us"]
        results[f"{key}_replay_alone"] = apart[level]["median_us"]
    results["replay_ticks"] = len(reps["world"]["ticks"])
    results["replay_calls"] = sum(r["calls"] for r in reps.values())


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


#: ``_tick_run(transport=)``: how the run's sockets listen, as ``make mission
#: TRANSPORT=`` (`run.supervisor.bind_endpoint`): ``auto`` is a Unix socket in the
#: run folder for a lockstep run, what ``make mission`` binds; ``tcp`` loopback TCP.
TICK_TRANSPORTS = TRANSPORTS
#: ``_tick_run(pin=)``: ``all``: this process (the world's) on the run's CPUs
#: before its ZeroMQ context is made, so its I/O threads are there too, as a
#: service forked on them is; ``main``: the main thread pinned only once the
#: run is set up (the tick bench before 2026-12-16 15:00 UTC), the context's
#: I/O threads keep this process's CPUs.
TICK_PINS = ("all", "main")
#: Pings per service in the round trips of a tick run (`_tick_run`'s ``rtt``).
RUN_RTT_N = 2000


def _thread_cpus() -> dict:
    """Thread name -> CPUs it may run on, for every thread of this process."""
    import glob
    out: dict = {}
    for path in glob.glob("/proc/self/task/*/status"):
        try:
            with open(path, encoding="ascii") as fh:
                d = dict(line.split(":\t", 1) for line in fh.read().splitlines() if ":\t" in line)
        except OSError:
            continue
        out.setdefault(d.get("Name", "?").strip(), set()).add(d.get("Cpus_allowed_list", "?").strip())
    return {k: ",".join(sorted(v)) for k, v in out.items()}


def _cpu_ns(pid: int) -> dict:
    """CPU time so far of every thread of process ``pid``, ns, by thread name
    (``/proc/<pid>/task/*/schedstat``; the main thread under ``main``)."""
    import glob
    out: dict = {}
    for task in glob.glob(f"/proc/{pid}/task/*"):
        try:
            with open(f"{task}/schedstat", encoding="ascii") as fh:
                ns = int(fh.read().split()[0])
            with open(f"{task}/comm", encoding="ascii") as fh:
                name = "main" if task.endswith(f"/{pid}") else fh.read().strip()
        except (OSError, ValueError, IndexError):
            continue
        out[name] = out.get(name, 0) + ns
    return out


def _ping_rtts(clients: list, n: int) -> list[float]:
    """``n`` ``ping`` round trips on each client, taking turns (after 200 of
    each to warm up); the round trips, us."""
    for _ in range(200):
        for c in clients:
            c.request("ping")
    out = []
    perf = time.perf_counter_ns
    for _ in range(n):
        for c in clients:
            t0 = perf()
            c.request("ping")
            out.append((perf() - t0) / 1000.0)
    return out


def _tick_run(engine: str, cpus: set[int], run_dir: str, split: dict | None = None,
              record=None, transport: str = "auto", pin: str = "all", rtt: dict | None = None,
              info: dict | None = None) -> list[float]:
    """One five_pose run with the world in this process; the wall time of every
    tick (`SimService.step`), s. ``services``: the tactical and execution
    levels are services forked from a fork server, every process on ``cpus``;
    ``inproc``: they are in this process (`engine.inproc.Engine`).

    ``transport`` (`TICK_TRANSPORTS`): the sockets every level binds, as
    ``make mission`` binds them by default (``auto``) or loopback TCP.
    ``pin`` (`TICK_PINS`): ``all`` pins this process before the world's
    ZeroMQ context exists, so its I/O threads share the run's CPU as every
    thread of a ``make mission`` run does; ``main`` the old way.
    ``split``: the accumulator of `engine.bench.levels_timed` (inproc); then
    each sample is (tick wall s, then each level's own calls in it s).
    ``record``: an `engine.replay.Recorder` (its ``tick`` set before each tick).
    ``rtt`` (services): a dict that gets ``before`` and ``after``, each
    `RUN_RTT_N` ``ping`` round trips (us) from the world's own clients to the
    run's execution and tactical services, taking turns: before the strategic
    level is started and after it has ended, on the run's sockets and CPU.
    ``info``: a dict that gets ``loop_s`` (the world's tick loop as its
    real-time factor counts it), ``ticks``, ``threads`` (this process's
    threads and the CPUs each may use, during the loop) and
    ``cpu_us_per_tick`` (per process, ``world`` for this one, the CPU time a
    tick of each thread over the loop: ``main`` and the ZeroMQ threads)."""
    from bridge.client import Client
    from run.launcher import Launcher, fork_server
    from engine.inproc import Engine
    from engine.tickprof import world_with_services
    from sim.scenario import load_scenario
    from sim.world import World
    from run.supervisor import bind_endpoint, resolve_mission, stop, strategic_argv, tank_arg
    if transport not in TICK_TRANSPORTS or pin not in TICK_PINS:
        raise ValueError(f"transport {transport!r} / pin {pin!r}: expected one of {TICK_TRANSPORTS} / {TICK_PINS}")
    os.makedirs(run_dir)
    sc = load_scenario(REPLAY_META["scenario"])
    bind = {n: bind_endpoint(run_dir, n, transport) for n in ("execution", "tactical", "sim")}
    samples: list[float] = []
    mine = os.sched_getaffinity(0)
    eng = None
    if pin == "all":
        os.sched_setaffinity(0, cpus)      # threads made from now on inherit it
    try:
        with fork_server(cpus=cpus) if engine == "services" else contextlib.nullcontext():
            launcher = Launcher(run_dir, cpus=cpus)
            try:
                if engine == "inproc":
                    eng = Engine(World(sc, REPLAY_META["seed"]), run_dir, bind=bind)
                    ss, tactical_ep = eng.sim, eng.tactical.svc.endpoint
                else:
                    ss, eps = world_with_services(launcher, World(sc, REPLAY_META["seed"]), run_dir, bind)
                    tactical_ep = eps["tactical"]
                    if rtt is not None:
                        rtt["before"] = _ping_rtts([ss.execution, ss.tactical], RUN_RTT_N)
                strat = launcher.spawn("strategic", strategic_argv(resolve_mission("five_pose"), tank_arg(sc),
                                                                   "--tactical", tactical_ep, "--run-dir", run_dir),
                                       stdout=subprocess.DEVNULL)
                os.sched_setaffinity(0, cpus)
                ss.on_start({"mode": "lockstep", "warp": 1.0, "max_sim_time_s": REPLAY_META["max_sim_time_s"]},
                            None)
                step, perf = ss.step, time.perf_counter

                def timed():
                    if split is not None:
                        for k in split:
                            split[k] = 0.0
                    if record is not None:
                        record.tick = ss.tick
                    t0 = perf()
                    step()
                    dt = perf() - t0
                    samples.append(dt if split is None else (dt, *split.values()))
                    if ss.ended:
                        ss.svc.stopping = True     # out of SimService.run
                        # the CPU times at the last tick's end, before the world's context closes
                        cpu1.update({n: _cpu_ns(pid) for n, pid in pids.items()})
                ss.step = timed
                threads = _thread_cpus()
                pids = {n: p.pid for n, p in launcher.procs.items() if n != "strategic"}
                pids["world"] = os.getpid()
                cpu0 = {n: _cpu_ns(pid) for n, pid in pids.items()}
                cpu1: dict = {}
                ring = ss.ring is not None         # the lockstep ring opened at the start
                ss.run()                           # the world's own loop
                strat.wait(60)
                if info is not None:
                    info["loop_s"] = (ss.wall_last - ss.wall_first) if ss.wall_first is not None else 0.0
                    info["ticks"] = ss.tick
                    info["ring"] = ring
                    info["threads"] = threads
                    # CPU a tick of each process's threads over the loop, us
                    # (the tick loop's start and end included: about 1 % of it)
                    info["cpu_us_per_tick"] = {
                        n: {t: (v - cpu0[n].get(t, 0)) / 1000.0 / max(1, ss.tick) for t, v in c.items()}
                        for n, c in (cpu1 or cpu0).items()}
                if rtt is not None and engine == "services":
                    # the world's loop closed its clients: new ones on a context of this process
                    import zmq
                    ctx = zmq.Context()
                    cs = [Client(eps[n], timeout_s=5.0, retries=0, context=ctx) for n in ("execution", "tactical")]
                    try:
                        rtt["after"] = _ping_rtts(cs, RUN_RTT_N)
                    finally:
                        for c in cs:
                            c.close()
                        ctx.term()
            finally:
                if eng is not None:
                    eng.close()
                stop(launcher, bind)              # every process, then the ipc sockets
    finally:
        os.sched_setaffinity(0, mine)
    if len(samples) < 100:
        raise RuntimeError(f"{engine} tick run made only {len(samples)} ticks")
    return samples


def _spread_check(a: list, b: list) -> str:
    """``within spread`` when the ranges [min, max] of ``a`` and ``b`` overlap."""
    if max(min(a), min(b)) <= min(max(a), max(b)):
        return "within spread"
    return (f"outside spread (replay {min(a):.1f}-{max(a):.1f} us, "
            f"in tick {min(b):.1f}-{max(b):.1f} us)")


#: The runs of a round that the goal's figures read, in the order they run,
#: each between two replays of the levels' compute (`_compute_now`) on the
#: same CPU: C, services, C, inproc, C (the middle replay closes the services
#: run's bracket and opens the in-process run's).
BRACKET_ORDER = ("services", "inproc")


def _compute_now(cpus: set | None) -> float:
    """The levels' compute per tick replayed now on ``cpus`` (``engine.replay
    all``): the sum of the levels' per-tick medians, us (as ``compute_us_per_tick``)."""
    return _replay_compute(replay_levels(cpus, alone=False)[0])[0]


def bracketed(before: list, after: list) -> list:
    """Per round, the compute around a run: the mean of the replay right
    before it and the replay right after it."""
    return [(b + a) / 2.0 for b, a in zip(before, after, strict=True)]


def round_ratios(ticks: list, before: list, after: list) -> list:
    """Per round, a run's median tick over the compute around it (`bracketed`)."""
    return [t / c for t, c in zip(ticks, bracketed(before, after), strict=True)]


def round_rtts(ticks: list, before: list, after: list, rtts: list) -> list:
    """Per round, (a run's median tick - the compute around it) / that run's
    own median round trip."""
    return [(t - c) / r for t, c, r in zip(ticks, bracketed(before, after), rtts, strict=True)]


def bench_ticks(results: dict) -> None:
    """`TICK_RUNS` interleaved runs per engine of `_tick_run` (see the module docstring)."""
    import shutil
    from run.placement import place
    root = os.path.join(BENCH_DIR, "ticks")
    shutil.rmtree(root, ignore_errors=True)
    from execution.bench import bench_tick as exec_tick
    from sim.bench import bench_tick as sim_tick
    from tactical.bench import bench_ping
    from engine.bench import LEVEL_CALLS, bench_tick as engine_tick, levels_timed
    # services_tcp: the set-up of the tick bench before 2026-12-16 15:00 UTC (the
    # old keys ``tick_us_services``, ``tick_rtts_services``...); services: as
    # ``make mission`` runs it (the goal's keys, ``*_mission``, ``*_in_run``)
    meds: dict = {"services": [], "services_tcp": [], "inproc": []}
    loops: dict = {"services": [], "inproc": []}
    rings: list = []                   # per services run: its world ticked over the ring
    run_rtts: dict = {"before": [], "after": []}
    run_cpu: dict = {}                 # (process, "main" / "zmq") -> CPU us a tick, per services run
    computes, computes_pertick, computes_apart, hot, alone = [], [], [], [], []
    replay_levels_us: dict = {level: [] for level in REPLAY_KEYS}
    split_ticks, split_computes, split_rests = [], [], []
    split_levels: dict = {level: [] for level in LEVEL_CALLS}
    brackets: dict = {kind: ([], []) for kind in BRACKET_ORDER}   # kind -> (C before, C after) per round
    round_rtt: list = []               # per services run: its median in-run round trip
    bracket_replays_s = 0.0            # the replays after the bracketed runs: what the per-round figures add
    bench_t0 = time.monotonic()

    def one_run(kind: str, cpus: set, i: int) -> None:
        """One `_tick_run` of ``kind`` (``services``, ``services_tcp``, ``inproc``) on ``cpus``, booked."""
        engine, rtt, info = kind.split("_")[0], {}, {}
        opts = {"transport": "tcp", "pin": "main"} if kind == "services_tcp" else {}
        s = _tick_run(engine, cpus, os.path.join(root, f"{kind}-{i}"), info=info,
                      rtt=rtt if kind == "services" else None, **opts)
        meds[kind].append(1e6 * statistics.median(s))
        if kind in loops:
            loops[kind].append(1e6 * info["loop_s"] / max(1, info["ticks"]))
        for k, v in rtt.items():
            run_rtts[k].extend(v)
        if kind == "services":
            round_rtt.append(statistics.median(rtt["before"] + rtt["after"]))
            rings.append(info["ring"])
            for proc, threads in info["cpu_us_per_tick"].items():
                run_cpu.setdefault((proc, "main"), []).append(threads.get("main", 0.0))
                run_cpu.setdefault((proc, "zmq"), []).append(
                    sum(v for t, v in threads.items() if t.startswith("ZMQbg")))

    record_five_pose()
    for i in range(TICK_RUNS):
        # the levels' own compute again in each round, so the ratios compare
        # figures of the same minutes: each level replayed alone and the hot
        # loops (``*_hot``), the engine's whole tick in a hot loop between them
        with place("auto") as p:
            _, apart = replay_levels(p.cpus, together=False)
        computes_apart.append(_replay_compute(apart)[0])
        hot.append(sim_tick(1000) + exec_tick(1000) + bench_ping(1000))
        alone.append(engine_tick(1500))
        hot.append(sim_tick(1000) + exec_tick(1000) + bench_ping(1000))
        # then the goal's runs, each between two replays of the three levels
        # together on one CPU (`BRACKET_ORDER`): C, services, C, inproc, C. The
        # first C is the round's ``compute_us_per_tick`` too; the old set-up's
        # services run comes after them
        with place("auto") as p:
            reps, _ = replay_levels(p.cpus, alone=False)
            total, pertick = _replay_compute(reps)
            computes.append(total)
            computes_pertick.append(pertick)
            for level, r in reps.items():
                replay_levels_us[level].append(r["median_us"])
            around = [total]
            for kind in BRACKET_ORDER:
                one_run(kind, p.cpus, i)
                t0 = time.monotonic()
                around.append(_compute_now(p.cpus))
                bracket_replays_s += time.monotonic() - t0
        for j, kind in enumerate(BRACKET_ORDER):
            brackets[kind][0].append(around[j])
            brackets[kind][1].append(around[j + 1])
        with place("auto") as p:
            one_run("services_tcp", p.cpus, i)
        # the in-process engine again, its levels' own calls timed in every tick
        with place("auto") as p, levels_timed() as acc:
            s = _tick_run("inproc", p.cpus, os.path.join(root, f"inproc-split-{i}"), split=acc)
        split_ticks.append(1e6 * statistics.median(r[0] for r in s))
        split_computes.append(1e6 * statistics.median(sum(r[1:]) for r in s))
        split_rests.append(1e6 * statistics.median(r[0] - sum(r[1:]) for r in s))
        for j, level in enumerate(LEVEL_CALLS):
            split_levels[level].append(1e6 * statistics.median(r[1 + j] for r in s))
    results["tick_us_services"] = statistics.median(meds["services_tcp"])
    results["tick_us_services_mission"] = statistics.median(meds["services"])
    results["tick_us_services_mission_range"] = f"{min(meds['services']):.1f}-{max(meds['services']):.1f}"
    results["tick_us_inproc"] = statistics.median(meds["inproc"])
    results["loop_tick_us_services_mission"] = statistics.median(loops["services"])
    results["tick_services_lockstep"] = "ring" if all(rings) else "round trips"
    results["loop_tick_us_inproc_mission"] = statistics.median(loops["inproc"])
    for (proc, part), v in sorted(run_cpu.items()):
        results[f"cpu_us_per_tick_{proc}_{part}"] = statistics.median(v)
    r_run = statistics.median(run_rtts["before"] + run_rtts["after"])
    results["bridge_rtt_us_in_run"] = r_run
    results["bridge_rtt_us_in_run_before"] = statistics.median(run_rtts["before"])
    results["bridge_rtt_us_in_run_after"] = statistics.median(run_rtts["after"])
    compute = statistics.median(computes)
    results["compute_us_per_tick"] = compute
    for level, key in REPLAY_KEYS.items():
        results[f"{key}_in_ticks_bench"] = statistics.median(replay_levels_us[level])
    results["compute_us_per_tick_median_of_sums"] = statistics.median(computes_pertick)
    results["compute_us_per_tick_range"] = f"{min(computes):.1f}-{max(computes):.1f}"
    results["compute_replay_alone_us_per_tick"] = statistics.median(computes_apart)
    results["tick_ratio_inproc_compute_replay_alone"] = (results["tick_us_inproc"]
                                                         / results["compute_replay_alone_us_per_tick"])
    # the goal: per round, the in-process tick over the compute replayed right
    # before and right after it on its CPU; the median of the rounds' ratios
    inproc_ratios = round_ratios(meds["inproc"], *brackets["inproc"])
    results["tick_ratio_inproc_compute"] = statistics.median(inproc_ratios)
    results["tick_ratio_inproc_compute_rounds"] = " ".join(f"{x:.3f}" for x in inproc_ratios)
    results["compute_us_per_tick_around_inproc"] = statistics.median(bracketed(*brackets["inproc"]))
    # the estimator before 2026-12-17 (the median tick over the median of the
    # replays at the rounds' starts), kept for the history
    results["tick_ratio_inproc_compute_medians"] = results["tick_us_inproc"] / compute
    results["compute_hot_us_per_tick"] = statistics.median(hot)
    results["tick_ratio_inproc_compute_hot"] = results["tick_us_inproc"] / results["compute_hot_us_per_tick"]
    results["tick_us_inproc_alone"] = statistics.median(alone)
    results["tick_ratio_inproc_alone_compute_hot"] = (results["tick_us_inproc_alone"]
                                                      / results["compute_hot_us_per_tick"])
    results["tick_ratio_services_compute"] = results["tick_us_services"] / compute
    if "bridge_rtt_us_python_python" in results:
        rtt = results["bridge_rtt_us_python_python"]
        results["tick_rtts_services"] = (results["tick_us_services"] - compute) / rtt
        results["tick_rtts_services_compute_hot"] = ((results["tick_us_services"]
                                                      - results["compute_hot_us_per_tick"]) / rtt)
        results["tick_rtts_services_compute_replay_alone"] = ((results["tick_us_services"]
                                                               - results["compute_replay_alone_us_per_tick"]) / rtt)
    results["tick_ratio_services_inproc"] = results["tick_us_services"] / results["tick_us_inproc"]
    # the goal's figures: the services tick as make mission runs it, in round
    # trips of the same runs' own sockets, processes and CPU
    services_rtts = round_rtts(meds["services"], *brackets["services"], round_rtt)
    results["tick_rtts_services_in_run"] = statistics.median(services_rtts)
    results["tick_rtts_services_in_run_rounds"] = " ".join(f"{x:.3f}" for x in services_rtts)
    results["compute_us_per_tick_around_services"] = statistics.median(bracketed(*brackets["services"]))
    results["tick_rtts_services_in_run_medians"] = (results["tick_us_services_mission"] - compute) / r_run
    results["tick_ratio_services_compute_mission"] = results["tick_us_services_mission"] / compute
    results["tick_ratio_services_inproc_mission"] = results["tick_us_services_mission"] / results["tick_us_inproc"]
    if "bridge_rtt_us_python_python" in results:
        results["bridge_rtt_ratio_in_run_echo"] = r_run / results["bridge_rtt_us_python_python"]
    results["tick_us_inproc_split"] = statistics.median(split_ticks)
    results["compute_in_tick_us_inproc"] = statistics.median(split_computes)
    results["compute_in_tick_us_inproc_range"] = f"{min(split_computes):.1f}-{max(split_computes):.1f}"
    results["rest_in_tick_us_inproc"] = statistics.median(split_rests)
    for level, meds_level in split_levels.items():
        results[f"compute_in_tick_us_{level}"] = statistics.median(meds_level)
    results["tick_ratio_inproc_in_tick_compute"] = (results["tick_us_inproc_split"]
                                                    / results["compute_in_tick_us_inproc"])
    # the check that the compute keys measure the levels' compute of a tick:
    # the replays' total against the same levels' calls timed inside real ticks
    results["compute_ratio_replay_in_tick"] = compute / results["compute_in_tick_us_inproc"]
    results["compute_check_replay_in_tick"] = _spread_check(computes, split_computes)
    around = brackets["services"][0] + brackets["inproc"][0] + brackets["inproc"][1]
    results["compute_us_per_tick_bracket_range"] = f"{min(around):.1f}-{max(around):.1f}"
    # every round's bracket in the order it ran: C S C I C, us
    results["tick_bracket_rounds"] = " / ".join(
        f"{cs0:.1f} {s_:.1f} {cs1:.1f} {i_:.1f} {ci1:.1f}" for cs0, s_, cs1, i_, ci1 in zip(
            brackets["services"][0], meds["services"], brackets["inproc"][0], meds["inproc"], brackets["inproc"][1]))
    results["ticks_bench_wall_s"] = time.monotonic() - bench_t0
    results["ticks_bench_bracket_replays_s"] = bracket_replays_s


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
    "tick_rtts_services_in_run": ("<=", 2.5),
}
#: Stretch goals, reported beside the goals.
STRETCH = {"five_pose_rtf_ratio_inproc_services": (">=", 10.0)}


#: The benchmarks of `main`, in the order they run.
PARTS = ("bridge", "levels", "ticks", "five_pose", "campaign", "envelope")


def compiled_paths() -> str:
    """The compiled helpers this process would use, comma-separated ("none"
    if none): ``plant`` (sim/_plant.c), ``world`` (the whole world tick,
    sim/_world.c), ``csvrow`` (sim/_csvrow.cc), ``predictor``
    (execution/_predictor.c), ``law`` (the execution tick's control law,
    execution/_law.c), ``tact`` (the tactical level's usual tick,
    tactical/_tact.c), ``fit`` (the tactical level's slow-tick loops: the
    cylinder fit, the planner's sampling, tactical/_fit.c), ``wire`` (a whole
    message sent or received in one call, bridge/_zmqio.c), ``fused`` (the
    in-process engine's usual tick in one call, engine/_fused.c), ``oneway``
    (the lockstep ring's one-way message received and sent in one call each,
    bridge/_oneway.c), ``frames`` (the ring's usual messages in binary
    frames, bridge/ringframe.py; off with ``PHOENIX_RING_FRAMES=0``), ``held`` (the in-process engine's nav request with a
    fix in one call, engine/_held.c), ``reqrep`` (a service's request received
    and its reply sent in one call each, bridge/_reqrep.c), ``xchg`` (the
    tactical service's event handed over and directive handled in one call
    each, tactical/_xchg.c); a bench without one is slower for that
    reason alone (the results are the same)."""
    from bridge import oneway, reqrep, service, wire  # noqa: F401 - bridge.service binds oneway and reqrep
    from engine import fused, held
    from execution import law, predictor_c
    from sim import csvrow, dynamics, world
    from tactical import compiled as tact
    from tactical import service as tservice
    on = [n for n, c in (("plant", dynamics.COMPILED), ("world", world.COMPILED), ("csvrow", csvrow.COMPILED),
                         ("predictor", predictor_c.COMPILED), ("law", law.COMPILED), ("tact", tact.COMPILED),
                         ("fit", tact.FIT_COMPILED), ("wire", wire.COMPILED), ("fused", fused.COMPILED),
                         ("oneway", oneway.receive is not None), ("frames", bool(oneway.FRAMES)),
                         ("held", held.COMPILED),
                         ("reqrep", reqrep.receive is not None), ("xchg", tservice._xchg is not None)) if c]
    return ",".join(on) or "none"


def main(argv=None) -> int:
    """Run every benchmark, or the parts named (``python -m tools.bench ticks
    five_pose``, ``make bench BENCH="bridge levels ticks five_pose"``)."""
    parts = list(sys.argv[1:] if argv is None else argv) or list(PARTS)
    unknown = [p for p in parts if p not in PARTS]
    if unknown:
        print(f"tools.bench: unknown part(s) {', '.join(unknown)}; parts: {', '.join(PARTS)}", file=sys.stderr)
        return 2
    os.makedirs(BENCH_DIR, exist_ok=True)
    results: dict = {"machine_cpus": os.cpu_count()}
    errors = {}
    results["date"] = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    results["load_average"] = " ".join(f"{x:.2f}" for x in os.getloadavg())
    results["compiled"] = compiled_paths()
    if len(parts) < len(PARTS):
        results["parts"] = ",".join(parts)
    for name, fn in (("bridge", bench_bridge), ("levels", bench_levels), ("ticks", bench_ticks),
                     ("five_pose", bench_five_pose), ("campaign", bench_campaign), ("envelope", bench_envelope)):
        if name not in parts:
            continue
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
