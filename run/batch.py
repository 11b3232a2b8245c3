"""One isolated run from a plain description, and many of them in parallel.

The regression suite (`tools.regress`), the outcome-path coverage
(`tools.paths_runs`) and the campaigns (`tools.campaign`) all describe a run
as a *spec*, a JSON-able dict::

    {"mission": "five_pose",          # name in missions/ or a path
     "scenario": "paper_tank",        # name in sim/scenarios/ or a path
     "seed": 1,
     "overrides": ["sonar.range_noise_m=0.05"],   # scenario keys (sim/README.md)
     "tactical": {"psi_sw_deg": 120},             # TacticalParams fields (optional)
     "execution": {"current_estimation": False},  # ExecutionParams fields (optional)
     "paper": False,                   # paper mode (config/paper_mode.toml; optional)
     "mission_edits": {"search": {"time_limit": 2.0}},  # phase options (optional)
     "max_sim_time_s": 3000.0, "max_wall_time_s": 600.0}   # optional: default the
                                       # mission's budget plus the safe state's time

`run_spec(spec, run_dir)` runs it exactly as ``run/supervisor.py`` does (its
``execute_run``: same services, same order of start-up, the same watch for
dead or frozen processes, OS-chosen loopback
endpoints, so runs in parallel never share a socket) in the folder
``run_dir`` it is given, and returns a small result dict. The differences from
``run.supervisor.run_mission``, all in the launcher, none in a level:

- ``tactical``: the tactical service is started as
  ``python -m tactical.service --param NAME=VALUE`` (the same
  `TacticalService`, constructed with those `TacticalParams`);
- ``mission_edits``: a copy of the mission file with the phases' options
  changed is written into the run folder and run instead (see
  `edit_mission_file`);
- the strategic validator runs once per (mission file, tank) per process
  (`VALIDATE_CACHE`), not once per run: ``run.pl`` checks the mission again
  when it starts anyway, so a bad one still ends the run with status 2.

``engine`` (`run_spec`, `run_many`): ``services`` (the default, as ``make
mission``) or ``inproc`` (`engine.inproc`, one process for the world, tactical
and execution levels; the default of the regression suite and the campaigns,
`BATCH_ENGINE`); the logs are the same bytes (docs/ENGINES.md).

`run_many(specs, run_dirs, workers)` runs specs in a local process pool.
A lockstep run is a serial chain of messages between its processes, so each
pool worker owns one CPU slot (`run.placement.cpu_for_slot`): the worker
(the run's launcher) and every process of its runs execute on that CPU, and
two parallel runs never share one (``run_spec(..., cpu=...)`` places a run
by hand; outside a pool, ``auto`` is the least busy CPU, as for
``make mission``, and that is what a Dask worker's runs get).

Each pool worker also starts a fork server (`run.zygote`, `USE_ZYGOTE`)
that has imported the Python services' modules once: every run still gets
three fresh service processes, but forked in milliseconds instead of three
interpreters importing numpy and pyzmq again, with byte-identical logs
(docs/CAMPAIGNS.md and docs/PERFORMANCE.md section 6 have the measurements).
A serial `run_many`
(``workers=1``) does the same from `ZYGOTE_MIN_RUNS` runs on. A server
whose code changed on disk is replaced before the next run
(`run.zygote.Zygote.stale`).
"""

from __future__ import annotations

import json
import os
import shlex
import subprocess
import sys
import time

from run.placement import PlacementError, claim, cpu_for_slot, place
from run.supervisor import (ENGINE, ENGINES, MAX_WALL_TIME_S, ROOT, STALL_TIMEOUT_S, MissionRefused,
                           check_engine, execute_run, load_paper_mode, resolve_mission, sim_time_cap, tank_arg,
                           validate_mission)

#: The default engine of the regression suite and the campaigns
#: (`run.supervisor.ENGINES`): the in-process one, several times faster than
#: the services and with the same logs (docs/ENGINES.md). `run_spec` and
#: `run_many` themselves default to `run.supervisor.ENGINE`, as ``make mission``.
BATCH_ENGINE = "inproc"
#: (mission path, tank) -> the validator's mission information, for the pairs
#: this process has validated already.
VALIDATE_CACHE: dict = {}
#: Local pool workers (and serial runs of `ZYGOTE_MIN_RUNS` or more) fork
#: the Python services from a fork server (`run.zygote`), as ``make
#: mission`` does; False: every service is a new ``python -m`` interpreter.
USE_ZYGOTE = True
#: A serial `run_many` starts a fork server from this many runs on: from one,
#: since forked services also run the tick loop faster (docs/PERFORMANCE.md
#: section 6).
ZYGOTE_MIN_RUNS = 1
#: Pin each local pool worker process itself (the runs' launcher, whose
#: monitor wakes every `run.supervisor.POLL_S`) to its slot's CPU, so that it
#: never wakes on the CPU of another worker's run.
PIN_WORKER = True
#: This process's slot in a local pool (None outside one).
_SLOT: int | None = None
#: The claim this pool worker holds on its slot's CPU (`run.placement.claim`).
_CPU_CLAIM: int | None = None
#: The fork server this module started and installed (it replaces or closes
#: only that one, never a server its caller installed).
_OWN_ZYGOTE = None


def edit_mission_file(src: str, edits: dict, dst: str) -> None:
    """Write to ``dst`` the mission ``src`` with some phases' options changed.

    ``edits`` maps a phase name to ``{option: value}``, e.g.
    ``{"pose1": {"time_limit": 2.0, "no_progress": 1.0}}``; an option present
    in the phase's option list is replaced, an absent one is added. The edit
    is made on the mission's terms by the strategic level
    (``strategic/mission_edit.pl``), and the result is validated like any
    mission file.

    Raises
    ------
    ValueError
        A phase that the mission does not have, a value that is not a
        number, or a mission that cannot be read (the editor's message).
    """
    argv = ["swipl", os.path.join(ROOT, "strategic", "mission_edit.pl"), "--mission", src, "--out", dst]
    for phase, opts in edits.items():
        for name, value in opts.items():
            argv += ["--set", f"{phase}.{name}={float(value)!r}"]
    res = subprocess.run(argv, capture_output=True, text=True, cwd=ROOT, timeout=60)
    if res.returncode != 0:
        raise ValueError((res.stderr or res.stdout).strip() or f"mission edit failed ({res.returncode})")


def reproduce_command(spec: dict) -> str:
    """The shell command that redoes this run by hand (from the repository root)."""
    plain = not spec.get("tactical") and not spec.get("mission_edits") and not spec.get("execution")
    mod = "run.supervisor" if plain else "run.batch"
    argv = ["PYTHONPATH=.", ".venv/bin/python", "-m", mod, "--mission", str(spec["mission"]),
            "--scenario", str(spec.get("scenario", "paper_tank")), "--seed", str(spec.get("seed", 1))]
    for o in spec.get("overrides", []):
        argv += ["--set", o]
    if spec.get("paper"):
        argv += ["--paper"]
    if spec.get("max_sim_time_s") is not None:
        argv += ["--max-sim-time-s", str(spec["max_sim_time_s"])]
    if not plain:
        for k, v in (spec.get("tactical") or {}).items():
            argv += ["--tactical", f"{k}={v}"]
        for k, v in (spec.get("execution") or {}).items():
            argv += ["--execution", f"{k}={v}"]
        for ph, opts in (spec.get("mission_edits") or {}).items():
            for k, v in opts.items():
                argv += ["--edit", f"{ph}.{k}={v}"]
    return " ".join(a if a.startswith("PYTHONPATH") else shlex.quote(a) for a in argv)


def run_spec(spec: dict, run_dir: str, figures: bool = False, cpu: str | None = "auto",
             engine: str = ENGINE) -> dict:
    """Run one spec in ``run_dir`` (created; must not exist); return the result.

    The result: ``{"spec", "run_dir", "host", "launcher_pid", "cpus", "outcome",
    "cause", "summary"}`` with ``summary`` the run's ``summary.json`` minus the
    per-fix list and ``cpus`` the CPUs its processes ran on (None: not pinned); on a
    refused mission, scenario or CPU option, ``outcome`` is ``"refused"`` and
    no summary.

    ``cpu``: where the run's processes execute (`run.placement.place`);
    ``auto``: the CPU of this process's pool slot in a `run_many` pool, else
    the least busy CPU. ``engine``: `run.supervisor.ENGINES` (recorded in the
    result).
    """
    from sim.scenario import ScenarioError, load_scenario
    from sim.scenario import parse_overrides

    wall0 = time.monotonic()
    os.makedirs(run_dir)
    base = {"spec": spec, "run_dir": os.path.abspath(run_dir), "host": os.uname().nodename,
            "launcher_pid": os.getpid(), "cpus": None, "engine": engine, "command": reproduce_command(spec)}
    mode = "lockstep"
    scenario_name = spec.get("scenario", "paper_tank")
    seed = int(spec.get("seed", 1))
    overrides = list(spec.get("overrides", []))
    max_sim = spec.get("max_sim_time_s")
    max_wall = float(spec.get("max_wall_time_s", MAX_WALL_TIME_S))
    try:
        scenario = load_scenario(scenario_name, overrides=parse_overrides(overrides))
        mission_path = resolve_mission(spec["mission"])
        mission_name = os.path.splitext(os.path.basename(mission_path))[0]
        if spec.get("mission_edits"):
            edited = os.path.join(run_dir, f"{mission_name}.pl")
            edit_mission_file(mission_path, spec["mission_edits"], edited)
            mission_path = edited
        tank = tank_arg(scenario)
        check_engine(engine, mode)
        if (mission_path, tank) not in VALIDATE_CACHE or spec.get("mission_edits"):
            info = validate_mission(mission_path, tank)
            if not spec.get("mission_edits"):
                VALIDATE_CACHE[(mission_path, tank)] = info
        else:
            info = VALIDATE_CACHE[(mission_path, tank)]
        cap = sim_time_cap(scenario, info, None if max_sim is None else float(max_sim))
        tactical_params = dict(spec.get("tactical") or {})
        execution_params = dict(spec.get("execution") or {})
        if spec.get("paper"):
            paper = load_paper_mode()
            tactical_params = {**paper["tactical"], **tactical_params}
            execution_params = {**paper["execution"], **execution_params}
        placement = place(cpu, mode, slot=_SLOT)     # held until the run ends
    except (ScenarioError, MissionRefused, PlacementError, ValueError) as exc:
        return {**base, "outcome": "refused", "cause": str(exc), "summary": None}
    cpus = placement.cpus
    with placement:
        with open(os.path.join(run_dir, "scenario.json"), "w", encoding="utf-8") as fh:
            json.dump({"name": scenario_name, "overrides": overrides, "resolved": scenario.to_dict()}, fh,
                      indent=2)
        with open(os.path.join(run_dir, "spec.json"), "w", encoding="utf-8") as fh:
            json.dump(spec, fh, indent=2)
        summary = execute_run(run_dir, mission_path, mission_name, tank, scenario_name, seed, mode, 1.0,
                              overrides, cap, max_wall,
                              float(spec.get("stall_timeout_s", STALL_TIMEOUT_S)), figures, wall0,
                              tactical_params=tactical_params or None, cpus=cpus,
                              execution_params=execution_params or None, paper=bool(spec.get("paper")),
                              contacts=scenario.tank.contacts, engine=engine)
    small = {k: v for k, v in summary.items() if k != "fixes"}
    return {**base, "cpus": sorted(cpus) if cpus else None, "outcome": summary["outcome"], "cause": summary["cause"], "summary": small}


def _run_job(job):
    spec, run_dir, figures, engine = job
    try:
        _refresh_zygote()
        return run_spec(spec, run_dir, figures=figures, engine=engine)
    except Exception as exc:  # noqa: BLE001 - one broken run must not sink the others
        return {"spec": spec, "run_dir": run_dir, "host": os.uname().nodename, "outcome": "error",
                "cause": f"{type(exc).__name__}: {exc}", "summary": None, "command": reproduce_command(spec)}


def default_workers() -> int:
    """Local parallel runs: one per core (``os.cpu_count()``)."""
    return max(1, os.cpu_count() or 1)


def _start_zygote(cpus: set[int] | None):
    """A fork server for this process's launchers (`run.zygote`), installed;
    None (services started by Popen) if it cannot start."""
    from run.launcher import child_env, use_zygote
    from run.zygote import Zygote, ZygoteError
    try:
        z = Zygote(child_env(ROOT), ROOT, cpus=cpus)
    except (ZygoteError, OSError) as exc:
        print(f"runcase: no fork server ({exc}); starting services with python -m", file=sys.stderr)
        return None
    global _OWN_ZYGOTE
    use_zygote(z)
    _OWN_ZYGOTE = z
    return z


def _close_zygote() -> None:
    """Close and remove the fork server `_start_zygote` installed, if any."""
    global _OWN_ZYGOTE
    from run.launcher import installed_zygote, use_zygote
    z, _OWN_ZYGOTE = _OWN_ZYGOTE, None
    if z is not None:
        if installed_zygote() is z:
            use_zygote(None)
        z.close()


def _refresh_zygote() -> None:
    """Before a run: replace the fork server `_start_zygote` installed if it
    died or its code changed on disk (`run.zygote.Zygote.stale`)."""
    from run.launcher import installed_zygote
    z = _OWN_ZYGOTE
    if z is not None and installed_zygote() is z and not z.usable():
        _close_zygote()
        _start_zygote(z.cpus)


def _init_worker(slots, zygote: bool, pin: bool) -> None:
    """Pool worker start: claim a slot (its CPU), pin to it, start a fork server.

    The worker also holds its CPU's claim (`run.placement.claim`) for its
    life, so that a ``make mission`` started meanwhile picks another CPU."""
    global _SLOT, _CPU_CLAIM
    _SLOT = slots.get()
    cpu = cpu_for_slot(_SLOT)
    _CPU_CLAIM = claim(cpu)           # None if someone holds it: the slot is used anyway
    if pin:
        os.sched_setaffinity(0, {cpu})
    if zygote:
        from multiprocessing.util import Finalize
        _start_zygote({cpu})
        Finalize(None, _close_zygote, exitpriority=10)   # at worker exit (it dies with us anyway)


def run_many(specs: list[dict], run_dirs: list[str], workers: int | None = None,
             figures: bool = False, on_result=None, engine: str | list[str] = ENGINE) -> list[dict]:
    """Run specs in a pool of ``workers`` processes (default `default_workers`).

    Worker ``k`` (of at most ``min(workers, len(specs))``) runs on CPU
    ``cpu_for_slot(k)`` with all its runs' processes, and forks their Python
    services from its own fork server (`USE_ZYGOTE`, `PIN_WORKER`). Results
    come back in the order of ``specs``; ``on_result(i, result)`` is called as
    each one finishes. ``engine``: one for every run, or a list (one per spec).
    """
    import concurrent.futures as cf
    import multiprocessing as mp

    from run.launcher import installed_zygote

    workers = workers or default_workers()
    engines = [engine] * len(specs) if isinstance(engine, str) else list(engine)
    jobs = [(s, d, figures, e) for s, d, e in zip(specs, run_dirs, engines)]
    out: list = [None] * len(jobs)
    if not jobs:
        return out
    if workers == 1:
        own = USE_ZYGOTE and installed_zygote() is None and len(jobs) >= ZYGOTE_MIN_RUNS
        if own:
            _start_zygote(None)
        try:
            for i, j in enumerate(jobs):
                out[i] = _run_job(j)
                if on_result:
                    on_result(i, out[i])
        finally:
            if own:
                _close_zygote()
        return out
    n = min(workers, len(jobs))
    ctx = mp.get_context("forkserver")
    slots = ctx.SimpleQueue()
    for k in range(n):
        slots.put(k)
    with cf.ProcessPoolExecutor(max_workers=n, mp_context=ctx, initializer=_init_worker,
                                initargs=(slots, USE_ZYGOTE, PIN_WORKER)) as ex:
        futs = {ex.submit(_run_job, j): i for i, j in enumerate(jobs)}
        for f in cf.as_completed(futs):
            i = futs[f]
            out[i] = f.result()
            if on_result:
                on_result(i, out[i])
    return out


def main(argv=None) -> int:
    import argparse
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
    tactical = {}
    for item in args.tactical:
        k, _, v = item.partition("=")
        try:
            tactical[k] = json.loads(v)          # numbers, true/false
        except json.JSONDecodeError:
            tactical[k] = v
    edits: dict = {}
    for item in args.edit:
        key, _, v = item.partition("=")
        ph, _, opt = key.rpartition(".")
        edits.setdefault(ph, {})[opt] = float(v)
    spec = {"mission": args.mission, "scenario": args.scenario, "seed": args.seed, "overrides": args.set}
    if tactical:
        spec["tactical"] = tactical
    execution = {}
    for item in args.execution:
        k, _, v = item.partition("=")
        try:
            execution[k] = json.loads(v)
        except json.JSONDecodeError:
            execution[k] = v
    if execution:
        spec["execution"] = execution
    if args.paper:
        spec["paper"] = True
    if args.max_sim_time_s is not None:
        spec["max_sim_time_s"] = args.max_sim_time_s
    if edits:
        spec["mission_edits"] = edits
    run_dir = os.path.join(args.runs, f"case-{args.seed}-{time.strftime('%Y%m%d-%H%M%S')}-{os.getpid()}")
    res = run_spec(spec, run_dir, figures=False, engine=args.engine)
    s = res["summary"]
    if s:
        from run.supervisor import print_summary
        print_summary(s)
    else:
        print(f"refused: {res['cause']}", file=sys.stderr)
        return 2
    return 0 if res["outcome"] == "success" else 1


if __name__ == "__main__":
    sys.exit(main())
