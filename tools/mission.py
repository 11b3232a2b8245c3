"""Run one mission end to end: ``make mission MISSION=five_pose``.

1. Load and check the scenario (sim/scenarios) and the mission file
   (missions/NAME.pl, validated by the strategic level itself with
   ``--validate-only``): a bad one is refused here, before any service starts.
2. Make the run folder ``runs/<mission>-<seed>-<time>/`` and ``runs/latest``.
3. Start the execution, tactical and world services in parallel on
   OS-chosen loopback endpoints (``endpoints.json``), tell the world and the
   tactical level their peers, start the strategic level (SWI-Prolog) on the
   mission, start the world's tick.
4. Wait for the strategic level to end the mission (or a process to die, or
   Ctrl-C), stop every process, write ``summary.json`` and the figures, print
   a short summary. Exit status 0 only if the mission succeeded.
"""

from __future__ import annotations

import argparse
import contextlib
import datetime as _dt
import json
import os
import subprocess
import sys
import time

from bridge.launcher import LaunchError, Launcher, install_stop_signals
from bridge.launcher import fork_server as start_fork_server
from bridge.placement import PlacementError, place
from bridge.service import DEFAULT_BIND

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PY = sys.executable

#: Strategic exit statuses (strategic/run.pl).
EXIT_SUCCESS, EXIT_FAILURE, EXIT_INVALID, EXIT_TRANSPORT = 0, 1, 2, 3
#: Default cap on simulated time, s (the mission budget normally ends first).
MAX_SIM_TIME_S = 3000.0
#: Default wall-clock cap on a whole run, s.
MAX_WALL_TIME_S = 600.0
#: While a pinned run goes, this process (the launcher, whose monitor wakes
#: every `POLL_S`) runs on the other CPUs, if there are any, so that it does not
#: take turns with the run's processes on theirs (five_pose RTF median 303
#: against 282 with the launcher unpinned, 5 interleaved pairs, docs/PERFORMANCE.md).
LAUNCHER_OFF_RUN_CPUS = True
#: Default time without a tick before the run is declared stalled and the
#: frozen process is looked for, s (wall clock, in lockstep as in real time:
#: a frozen process stops simulated time itself).
STALL_TIMEOUT_S = 1.0
#: Default period of the launcher's liveness checks, s.
MONITOR_PERIOD_S = 0.1
#: The launcher's poll of its children while a run goes on, s.
POLL_S = 0.005
#: After the strategic level exits, wait at most this long for the world to
#: report that it stopped ticking (it does right after the end directive), s.
WORLD_END_WAIT_S = 1.0
#: How the run's services listen (``--transport``): ``auto`` is ``ipc`` for
#: lockstep runs (a Unix socket in the run folder; a round trip 31 against 36
#: us on loopback TCP, docs/PERFORMANCE.md) and ``tcp`` (loopback, port chosen
#: by the OS) for real-time ones, which a user may want to reach from elsewhere.
TRANSPORT = "auto"
#: The ``--transport`` choices.
TRANSPORTS = ("auto", "ipc", "tcp")
#: Longest ipc socket path, bytes (the kernel's sun_path holds 108 with its
#: NUL); a service whose socket would lie deeper listens on loopback TCP.
IPC_PATH_MAX = 107


def bind_endpoint(run_dir: str, name: str, transport: str = TRANSPORT, mode: str = "lockstep") -> str:
    """The endpoint service ``name`` of the run in ``run_dir`` binds.

    ``transport``: ``auto``, ``ipc`` (``ipc://<run_dir>/<name>.sock``, or
    loopback TCP if that path is longer than `IPC_PATH_MAX`) or ``tcp``
    (``tcp://127.0.0.1:*``).

    Raises
    ------
    ValueError
        An unknown transport.
    """
    if transport not in TRANSPORTS:
        raise ValueError(f"transport {transport!r}: expected auto, ipc or tcp")
    if transport == "auto":
        transport = "ipc" if mode == "lockstep" else "tcp"
    if transport == "ipc":
        path = os.path.join(os.path.abspath(run_dir), f"{name}.sock")
        if len(os.fsencode(path)) <= IPC_PATH_MAX:
            return f"ipc://{path}"
    return DEFAULT_BIND


class MissionRefused(ValueError):
    """The mission or the scenario was refused before anything started."""


def resolve_mission(name: str) -> str:
    """``five_pose`` -> ``missions/five_pose.pl``; a path is taken as it is."""
    path = name if (name.endswith(".pl") or os.sep in name) else os.path.join(ROOT, "missions", f"{name}.pl")
    if not os.path.isfile(path):
        raise MissionRefused(f"mission file not found: {path}")
    return os.path.abspath(path)


def tank_arg(scenario) -> str:
    xmin, xmax, ymin, ymax = scenario.tank_bounds
    return f"{xmin},{xmax},{ymin},{ymax},{scenario.sonar.x_s_m}"


def strategic_argv(mission_path: str, tank: str, *extra: str) -> list[str]:
    return ["swipl", os.path.join(ROOT, "strategic", "run.pl"),
            "--mission", mission_path, "--tank", tank, *extra]


def validate_mission(mission_path: str, tank: str) -> None:
    """Run the strategic level's validator; raise `MissionRefused` with its messages."""
    res = subprocess.run(strategic_argv(mission_path, tank, "--validate-only"),
                         capture_output=True, text=True, cwd=ROOT, timeout=60)
    if res.returncode != 0:
        raise MissionRefused((res.stderr or res.stdout).strip() or
                             f"mission validation failed with status {res.returncode}")


def make_run_dir(runs_root: str, mission: str, seed: int) -> str:
    stamp = _dt.datetime.now().strftime("%Y%m%d-%H%M%S-%f")
    run_dir = os.path.join(runs_root, f"{mission}-{seed}-{stamp}")
    os.makedirs(run_dir)
    latest = os.path.join(runs_root, "latest")
    try:
        if os.path.islink(latest) or os.path.exists(latest):
            os.remove(latest)
        os.symlink(os.path.basename(run_dir), latest)
    except OSError:
        pass   # another run raced us to it; the run folder itself is what matters
    return run_dir


def run_mission(mission: str, scenario_name: str = "paper_tank", seed: int = 1,
                mode: str = "lockstep", warp: float = 1.0, runs_root: str | None = None,
                overrides: list[str] | None = None, max_sim_time_s: float = MAX_SIM_TIME_S,
                max_wall_time_s: float = MAX_WALL_TIME_S, figures: bool = True,
                quiet: bool = False, stall_timeout_s: float = STALL_TIMEOUT_S,
                cpu: str | None = "auto", fork_server: bool = True, transport: str = TRANSPORT) -> dict:
    """Run one mission; return the summary dict (also written to summary.json).

    ``cpu``: where the run's processes execute (`bridge.placement.place`:
    ``auto``, ``none`` or CPU numbers). ``fork_server``: fork the Python
    services from one server that has imported their modules
    (`bridge.launcher.fork_server`, its log ``forkserver.log`` in the run
    folder); False: start each with ``python -m``. ``transport``: how the
    services listen (`bind_endpoint`).

    Raises
    ------
    MissionRefused
        The mission file or the scenario is invalid (nothing was started).
    """
    from sim.scenario import ScenarioError, load_scenario
    from sim.service import parse_overrides

    wall0 = time.monotonic()
    overrides = list(overrides or [])
    try:
        scenario = load_scenario(scenario_name, overrides=parse_overrides(overrides))
    except ScenarioError as exc:
        raise MissionRefused(f"scenario {scenario_name}: {exc}") from None
    if transport not in TRANSPORTS:
        raise MissionRefused(f"transport {transport!r}: expected auto, ipc or tcp")
    mission_path = resolve_mission(mission)
    mission_name = os.path.splitext(os.path.basename(mission_path))[0]
    tank = tank_arg(scenario)
    try:
        placement = place(cpu, mode)       # the CPU is held for this run until it ends
    except PlacementError as exc:
        raise MissionRefused(str(exc)) from None
    with placement, contextlib.ExitStack() as stack:
        cpus = placement.cpus
        if LAUNCHER_OFF_RUN_CPUS:
            stack.enter_context(placement.away())
        validate_mission(mission_path, tank)
        runs_root = runs_root or os.path.join(ROOT, "runs")
        os.makedirs(runs_root, exist_ok=True)
        run_dir = make_run_dir(runs_root, mission_name, seed)
        with open(os.path.join(run_dir, "scenario.json"), "w", encoding="utf-8") as fh:
            json.dump({"name": scenario_name, "overrides": overrides, "resolved": scenario.to_dict()},
                      fh, indent=2)
        if fork_server:
            log = stack.enter_context(open(os.path.join(run_dir, "forkserver.log"), "w", encoding="utf-8"))
            stack.enter_context(start_fork_server(cpus=cpus, stderr=log))
        summary = execute_run(run_dir, mission_path, mission_name, tank, scenario_name, seed, mode, warp,
                              overrides, max_sim_time_s, max_wall_time_s, stall_timeout_s, figures, wall0,
                              cpus=cpus, transport=transport)
    if not quiet:
        print_summary(summary)
    return summary


def monitor(launcher: Launcher, strat, deadline: float, stall_timeout_s: float) -> str:
    """Wait for the strategic level to end; return '' or the cause of a fault.

    Every `MONITOR_PERIOD_S` the launcher checks that every process is alive
    and that the world's tick advances. A process that died is named at once;
    a tick that has not advanced for ``stall_timeout_s`` means a frozen
    process: the Python services are pinged, and the one that does not answer
    is named; if all answer, the strategic level (which the tactical level is
    waiting for) is the frozen one.
    """
    last_tick, last_progress = -1, time.monotonic()
    next_check = 0.0

    def died() -> str:
        dead = [n for n, up in launcher.alive().items() if not up and n != "strategic"]
        return f"process died: {', '.join(dead)} ({launcher.tail_log(dead[0])})" if dead else ""

    while strat.poll() is None:
        now = time.monotonic()
        cause = died()
        if cause:
            return cause
        if now > deadline:
            return "wall-clock limit of the run reached"
        if now >= next_check:
            next_check = now + MONITOR_PERIOD_S
            try:
                st = launcher.request("sim", "status", timeout_s=stall_timeout_s)
            except Exception:  # noqa: BLE001 - no answer is the finding
                if strat.poll() is not None:
                    break
                # a process that died while we waited is named as dead, not frozen
                return died() or frozen(launcher, "sim", f"no answer to status in {stall_timeout_s} s",
                                        stall_timeout_s)
            if st["ended"]:
                # the world stopped (end of mission, or a level stopped answering it)
                if strat.poll() is None and "mission ended" not in st["reason"]:
                    time.sleep(0.2)
                    if strat.poll() is None:
                        return f"world stopped: {st['reason']}"
            elif st["tick"] != last_tick:
                last_tick, last_progress = st["tick"], now
            elif st["tick"] > 0 and now - last_progress > stall_timeout_s:
                if strat.poll() is None:
                    return died() or frozen(launcher, "strategic", f"no tick for {now - last_progress:.1f} s; "
                                            "the tactical level waits for it", stall_timeout_s)
        time.sleep(POLL_S)
    return ""


def frozen(launcher: Launcher, suspect: str, why: str, timeout_s: float) -> str:
    """Name the frozen process: the first of the Python services, leaves first
    (a frozen execution level also blocks the tactical level and the world), that
    does not answer a ping; ``suspect`` if every one answers."""
    for name in ("execution", "tactical", "sim"):
        try:
            launcher.ping(name, timeout_s=timeout_s / 2, retries=0)
        except LaunchError:
            if not launcher.alive().get(name, True):      # it died meanwhile: say so
                return f"process died: {name} ({launcher.tail_log(name)})"
            return f"process frozen: {name} (no answer to ping in {timeout_s / 2} s)"
    return f"process frozen: {suspect} ({why})"


def log_launcher_fault(run_dir: str, cause: str, sim_status: dict) -> None:
    """Append the launcher's account of a failed run to events.jsonl."""
    from bridge.runlog import JsonLinesLog
    from tools.report import read_events
    events = read_events(os.path.join(run_dir, "events.jsonl"))
    t = float(sim_status.get("t", 0.0)) if sim_status else (
        float(events[-1].get("t", 0.0)) if events else 0.0)
    log = JsonLinesLog(os.path.join(run_dir, "events.jsonl"))
    try:
        log.write({"event": "fault", "source": "launcher", "t": t, "detail": cause})
        if not any(e.get("event") == "mission_end" for e in events):
            log.write({"event": "mission_end", "source": "launcher", "t": t,
                       "outcome": "failure", "cause": cause})
    finally:
        log.close()


def execute_run(run_dir: str, mission_path: str, mission_name: str, tank: str, scenario_name: str,
                seed: int, mode: str, warp: float, overrides: list[str], max_sim_time_s: float,
                max_wall_time_s: float, stall_timeout_s: float, figures: bool, wall0: float,
                tactical_params: dict | None = None, cpus: set[int] | None = None,
                transport: str = TRANSPORT) -> dict:
    """Start the services of one run in ``run_dir``, run the (validated) mission,
    stop every process, write ``summary.json`` (and the figures); return the summary.

    Shared by `run_mission` and the regression/campaign runner
    (``tools/runcase.py``); ``tactical_params`` changes TacticalParams fields
    (``python -m tactical.service --param NAME=VALUE``); ``cpus`` pins every
    process of the run (`bridge.placement`); ``transport``: how the services
    listen (`bind_endpoint`).
    """
    bind = {n: ["--bind", bind_endpoint(run_dir, n, transport, mode)] for n in ("execution", "tactical", "sim")}
    tactical_argv = [PY, "-m", "tactical.service", "--mode", mode, *bind["tactical"],
                    "--run-dir", run_dir, f"--tank={tank}"]   # the scenario's walls (TacticalParams.wall_*)
    for k, v in (tactical_params or {}).items():
        tactical_argv += ["--param", f"{k}={json.dumps(v)}"]
    launcher = Launcher(run_dir, cpus=cpus)
    outcome, cause = "failure", ""
    strategic_status = None
    t_started = None
    sim_status = {}
    try:
        set_args = [a for o in overrides for a in ("--set", o)]
        launcher.start_services({
            "execution": [PY, "-m", "execution.service", "--run-dir", run_dir, "--mode", mode,
                          *bind["execution"]],
            "tactical": tactical_argv,
            "sim": [PY, "-m", "sim.service", "--scenario", scenario_name, "--seed", str(seed),
                    "--run-dir", run_dir, *bind["sim"], *set_args],
        })
        peers = {"execution": launcher.endpoints["execution"], "tactical": launcher.endpoints["tactical"]}
        launcher.request("sim", "peers", **peers)
        launcher.request("tactical", "peers", **peers)
        strat = launcher.spawn("strategic", strategic_argv(
            mission_path, tank, "--tactical", launcher.endpoints["tactical"], "--run-dir", run_dir),
            stdout=subprocess.DEVNULL)
        launcher.write_endpoints()
        launcher.request("sim", "start", mode=mode, warp=float(warp), max_sim_time_s=float(max_sim_time_s))
        t_started = time.monotonic()
        deadline = t_started + max_wall_time_s
        cause = monitor(launcher, strat, deadline, stall_timeout_s)
        strategic_status = strat.poll()
        t_done = time.monotonic()
        if strategic_status == EXIT_SUCCESS:
            outcome = "success"
        elif not cause:
            cause = {EXIT_FAILURE: "mission failed", EXIT_TRANSPORT: "strategic level lost the tactical level"
                     }.get(strategic_status, f"strategic level exited with status {strategic_status}")
        # the world stops ticking right after the end directive; wait for it
        end_wait = time.monotonic() + WORLD_END_WAIT_S
        while time.monotonic() < end_wait:
            try:
                sim_status = launcher.request("sim", "status", timeout_s=WORLD_END_WAIT_S)
            except Exception:  # noqa: BLE001 - the world may be gone already
                break
            if sim_status.get("ended") or not sim_status.get("running"):
                break
            time.sleep(POLL_S)
    except KeyboardInterrupt:
        cause = "interrupted by the user"
        t_done = time.monotonic()
    except LaunchError as exc:
        cause = f"launch failed: {exc}"
        t_done = time.monotonic()
    finally:
        codes = launcher.stop_all()
        for ep in bind.values():      # the ipc sockets: every process that used them is gone
            if ep[1].startswith("ipc://"):
                with contextlib.suppress(OSError):
                    os.unlink(ep[1][len("ipc://"):])
    if outcome != "success" and cause and strategic_status not in (EXIT_SUCCESS, EXIT_FAILURE):
        # not the strategic level's own, logged ending: the launcher tells what happened
        log_launcher_fault(run_dir, cause, sim_status)
    from tools.report import write_summary
    summary = write_summary(
        run_dir, mission=mission_name, scenario=scenario_name, seed=seed, mode=mode,
        outcome=outcome, cause=cause, wall_time_s=time.monotonic() - wall0,
        # the world's own measure of its tick loop (from the release of tick 0,
        # so the strategic level's start-up is excluded); else the launcher's
        loop_wall_time_s=sim_status.get("loop_wall_s") or ((t_done - t_started) if t_started else 0.0),
        exit_codes=codes, figures=figures, cpus=cpus)
    return summary


def print_summary(s: dict) -> None:
    print(f"mission {s['mission']} on {s['scenario']} (seed {s['seed']}, {s['mode']}): "
          f"{s['outcome'].upper()}" + (f" - {s['cause']}" if s.get("cause") else ""))
    print(f"  simulated {s['sim_time_s']:.1f} s in {s['wall_time_s']:.2f} s wall "
          f"(real-time factor {s.get('rtf', 0):.0f}), {s['fix_count']} fixes, "
          f"largest gap {s['max_fix_gap_s']:.1f} s")
    for p in s["phases"]:
        extra = ""
        if p.get("final_error_m") is not None:
            extra = f"  final error {100 * p['final_error_m']:.1f} cm, {p['final_error_rad']:.3f} rad"
        print(f"  {p['name']:<12} {p['outcome']:<13} {p['t_start']:7.1f} -> {p['t_end']:7.1f} s{extra}")
    print(f"  run folder: {s['run_dir']}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--mission", default="five_pose", help="name in missions/ or a path to a .pl file")
    ap.add_argument("--scenario", default="paper_tank", help="name in sim/scenarios/ or a path")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--mode", choices=["lockstep", "realtime"], default="lockstep")
    ap.add_argument("--warp", type=float, default=1.0, help="realtime speed-up (simulated s per wall s)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="override a scenario key, e.g. sonar.range_noise_m=0.05")
    ap.add_argument("--runs", default=None, help="runs folder (default: runs/)")
    ap.add_argument("--no-figures", action="store_true", help="skip the matplotlib figures")
    ap.add_argument("--no-fork-server", action="store_true",
                    help="start each Python service with python -m instead of forking it "
                         "from a server that has imported their modules")
    ap.add_argument("--transport", default=TRANSPORT, choices=TRANSPORTS,
                    help="how the services listen: auto (lockstep: ipc sockets in the run folder; "
                         "realtime: loopback TCP), ipc or tcp")
    ap.add_argument("--cpu", default="auto",
                    help="CPUs of the run's processes: auto (lockstep: the least busy CPU; "
                         "realtime: not pinned), none, or numbers such as 1 or 0,1")
    args = ap.parse_args(argv)
    install_stop_signals()
    try:
        s = run_mission(args.mission, args.scenario, args.seed, args.mode, args.warp,
                        runs_root=args.runs, overrides=args.set, figures=not args.no_figures,
                        cpu=args.cpu, fork_server=not args.no_fork_server, transport=args.transport)
    except MissionRefused as exc:
        print(f"mission refused, nothing started:\n{exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:          # the reader of our summary went away (| head)
        sys.stdout = open(os.devnull, "w")
        return 1
    return 0 if s["outcome"] == "success" else 1


if __name__ == "__main__":
    sys.exit(main())
