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
   Ctrl-C), stop every process, write ``summary.json`` (and ``why.json`` when
   the run went off-nominal) and the figures, print a short summary. Exit
   status 0 only if the mission succeeded.

The world's time cap is the mission's budget plus the time the failure safe
state may need after it (`SAFE_MARGIN_S` more), unless the user sets one
(``--max-sim-time-s``, or the scenario key ``run.max_sim_time_s`` written in
the scenario file or with ``--set``); a cap below the budget is refused
before anything starts. ``--paper`` runs the paper's method exactly
(config/paper_mode.toml). A run with a contact (sim/world.py "Contacts") is
never a success unless the scenario sets ``tank.contacts = "allowed"``.
"""

from __future__ import annotations

import argparse
import contextlib
import datetime as _dt
import json
import math
import os
import subprocess
import sys
import time
import tomllib

from run.launcher import LaunchError, Launcher, install_stop_signals
from run.launcher import fork_server as start_fork_server
from run.placement import PlacementError, place
from bridge.service import DEFAULT_BIND

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PY = sys.executable

#: Strategic exit statuses (strategic/run.pl).
EXIT_SUCCESS, EXIT_FAILURE, EXIT_INVALID, EXIT_TRANSPORT = 0, 1, 2, 3
#: Ticks of margin beyond the budget and the safe state's time in the world's
#: cap, s: the end directive and its tick.
SAFE_MARGIN_S = 5.0
#: The paper's method: per level, the fields that switch off what the default adds.
PAPER_MODE_FILE = os.path.join(ROOT, "config", "paper_mode.toml")
#: Default wall-clock cap on a whole run, s.
MAX_WALL_TIME_S = 600.0
#: While a pinned run goes, this process (the launcher, whose monitor wakes
#: every `POLL_S`) runs on the other CPUs, if there are any, so that it does not
#: take turns with the run's processes on theirs (docs/PERFORMANCE.md section 5).
LAUNCHER_OFF_RUN_CPUS = True
#: Default time without a tick before the run is declared stalled and the
#: frozen process is looked for, s (wall clock, in lockstep as in real time:
#: a frozen process stops simulated time itself). Generous, so that a loaded
#: machine that keeps a live process off its CPU for a while is not taken for
#: a fault: in lockstep nothing is lost by waiting. A frozen Python level is
#: usually found sooner, when the world stops because a level stopped
#: answering it (sim.service.PEER_TIMEOUT_S); also the reply timeout of the
#: launcher's status requests, and twice that of its pings (`frozen`).
STALL_TIMEOUT_S = 10.0
#: Default period of the launcher's liveness checks, s.
MONITOR_PERIOD_S = 0.1
#: The launcher's poll of its children while a run goes on, s.
POLL_S = 0.005
#: After the strategic level exits, wait at most this long for the world to
#: report that it stopped ticking (it does right after the end directive), s.
WORLD_END_WAIT_S = 1.0
#: In real time, wall seconds to wait for the strategic level's first directive
#: before the world's clock starts anyway (`wait_first_directive`).
FIRST_DIRECTIVE_WAIT_S = 60.0
#: How the run's services listen (``--transport``): ``auto`` is ``ipc`` for
#: lockstep runs (a Unix socket in the run folder, a little faster than loopback
#: TCP: docs/PERFORMANCE.md section 9) and ``tcp`` (loopback, port chosen
#: by the OS) for real-time ones, which a user may want to reach from elsewhere.
TRANSPORT = "auto"
#: The ``--transport`` choices.
TRANSPORTS = ("auto", "ipc", "tcp")
#: How the world, tactical and execution levels run (``--engine``, docs/ENGINES.md):
#: ``services``, a process each (real time, the console, hardware), or
#: ``inproc``, one process (`engine.inproc`; lockstep only).
ENGINE = "services"
#: The ``--engine`` choices.
ENGINES = ("services", "inproc")
#: The order `frozen` pings the Python processes in, leaves first.
FROZEN_ORDER = ("execution", "tactical", "sim", "engine")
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
    """``Xmin,Xmax,Ymin,Ymax,SonarX,CylinderR`` (m): the tank the validator checks poses against."""
    xmin, xmax, ymin, ymax = scenario.tank_bounds
    return f"{xmin},{xmax},{ymin},{ymax},{scenario.sonar.x_s_m},{scenario.tank.cylinder_radius_m}"


def strategic_argv(mission_path: str, tank: str, *extra: str) -> list[str]:
    return ["swipl", os.path.join(ROOT, "strategic", "run.pl"),
            "--mission", mission_path, "--tank", tank, *extra]


def validate_mission(mission_path: str, tank: str) -> dict:
    """Run the strategic level's validator; raise `MissionRefused` with its messages.

    Returns the mission's ``{"name", "budget" (s or None), "safe_time_s"}``
    (``run.pl --validate-only --info``)."""
    res = subprocess.run(strategic_argv(mission_path, tank, "--validate-only", "--info"),
                         capture_output=True, text=True, cwd=ROOT, timeout=60)
    if res.returncode != 0:
        raise MissionRefused((res.stderr or res.stdout).strip() or
                             f"mission validation failed with status {res.returncode}")
    for line in reversed(res.stdout.strip().splitlines()):
        if line.startswith("{"):
            return json.loads(line)
    raise MissionRefused(f"the validator gave no mission information: {res.stdout!r}")


def sim_time_cap(scenario, info: dict, user_cap_s: float | None = None) -> float:
    """The world's cap on simulated time for this mission, s (module docstring).

    Raises
    ------
    MissionRefused
        The user's cap (or the scenario file's ``run.max_sim_time_s``) is below the budget.
    """
    budget = info.get("budget")
    if user_cap_s is not None:
        cap, who = float(user_cap_s), "the cap asked for"
    elif "run.max_sim_time_s" in getattr(scenario, "explicit", ()):
        cap, who = scenario.run.max_sim_time_s, f"the scenario's run.max_sim_time_s"
    elif budget is not None:
        return float(budget) + float(info.get("safe_time_s", 0.0)) + SAFE_MARGIN_S
    else:
        return scenario.run.max_sim_time_s
    if budget is not None and cap < budget:
        raise MissionRefused(f"{who} ({cap} s of simulated time) is below the mission's budget "
                             f"({budget} s): the run would be cut before the mission could end; "
                             f"raise the cap or lower budget(...) in the mission file")
    return cap


def load_paper_mode(path: str = PAPER_MODE_FILE) -> dict:
    """config/paper_mode.toml as ``{"tactical": {...}, "execution": {...}}``.

    Raises
    ------
    MissionRefused
        A section other than [tactical] and [execution], or a key that names no
        field of TacticalParams / ExecutionParams.
    """
    import dataclasses

    from execution.params import ExecutionParams
    from tactical.params import TacticalParams
    try:
        with open(path, "rb") as fh:
            doc = tomllib.load(fh)
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise MissionRefused(f"{path}: {exc}") from None
    fields = {"tactical": {f.name for f in dataclasses.fields(TacticalParams)},
              "execution": {f.name for f in dataclasses.fields(ExecutionParams)} - {"vehicle", "control",
                                                                                    "clock_mode"}}
    out = {"tactical": {}, "execution": {}}
    for sec, table in doc.items():
        if sec not in fields or not isinstance(table, dict):
            raise MissionRefused(f"{path}: unknown section [{sec}] (expected [tactical], [execution])")
        for k, v in table.items():
            if k not in fields[sec]:
                raise MissionRefused(f"{path}: [{sec}] {k} is not a field of "
                                     f"{'TacticalParams' if sec == 'tactical' else 'ExecutionParams'}")
            out[sec][k] = v
    return out


def param_arg(name: str, value) -> str:
    """``NAME=VALUE`` with the value in TOML syntax, for a service's ``--param``."""
    if isinstance(value, bool):
        text = "true" if value else "false"
    elif isinstance(value, float) and math.isinf(value):
        text = "inf" if value > 0 else "-inf"
    else:
        text = json.dumps(value)
    return f"{name}={text}"


def run_label(s: dict) -> str:
    """``seed 1, lockstep, paper mode, set sonar.range_noise_m=0.05``: what the header line shows."""
    parts = [f"seed {s['seed']}", s["mode"]]
    if s.get("paper"):
        parts.append("paper mode")
    if s.get("overrides"):
        parts.append("set " + " ".join(s["overrides"]))
    return ", ".join(parts)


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
                overrides: list[str] | None = None, max_sim_time_s: float | None = None,
                max_wall_time_s: float = MAX_WALL_TIME_S, figures: bool = True,
                quiet: bool = False, stall_timeout_s: float = STALL_TIMEOUT_S,
                cpu: str | None = "auto", fork_server: bool = True, transport: str = TRANSPORT,
                paper: bool = False, view: bool = False, engine: str = ENGINE) -> dict:
    """Run one mission; return the summary dict (also written to summary.json).

    ``max_sim_time_s``: the world's cap on simulated time; None: the
    mission's budget plus the safe state's time (`sim_time_cap`). ``paper``:
    the paper's method (config/paper_mode.toml, `load_paper_mode`).

    ``cpu``: where the run's processes execute (`run.placement.place`:
    ``auto``, ``none`` or CPU numbers). ``fork_server``: fork the Python
    services from one server that has imported their modules
    (`run.launcher.fork_server`, its log ``forkserver.log`` in the run
    folder); False: start each with ``python -m``. ``transport``: how the
    services listen (`bind_endpoint`). ``view``: serve the live web view
    (view/, its URL printed; a lockstep run starts when a page has opened).
    A real-time run prints a one-line progress display (`view.progress`)
    unless ``quiet``. ``engine``: `ENGINES`.

    Raises
    ------
    MissionRefused
        The mission file or the scenario is invalid (nothing was started).
    """
    from sim.scenario import ScenarioError, load_scenario
    from sim.scenario import parse_overrides

    wall0 = time.monotonic()
    overrides = list(overrides or [])
    try:
        scenario = load_scenario(scenario_name, overrides=parse_overrides(overrides))
    except ScenarioError as exc:
        raise MissionRefused(f"scenario {scenario_name}: {exc}") from None
    if transport not in TRANSPORTS:
        raise MissionRefused(f"transport {transport!r}: expected auto, ipc or tcp")
    check_engine(engine, mode)
    mission_path = resolve_mission(mission)
    mission_name = os.path.splitext(os.path.basename(mission_path))[0]
    tank = tank_arg(scenario)
    paper_params = load_paper_mode() if paper else None
    try:
        placement = place(cpu, mode)       # the CPU is held for this run until it ends
    except PlacementError as exc:
        raise MissionRefused(str(exc)) from None
    with placement, contextlib.ExitStack() as stack:
        cpus = placement.cpus
        if LAUNCHER_OFF_RUN_CPUS:
            stack.enter_context(placement.away())
        info = validate_mission(mission_path, tank)
        cap = sim_time_cap(scenario, info, max_sim_time_s)
        runs_root = runs_root or os.path.join(ROOT, "runs")
        os.makedirs(runs_root, exist_ok=True)
        run_dir = make_run_dir(runs_root, mission_name, seed)
        with open(os.path.join(run_dir, "scenario.json"), "w", encoding="utf-8") as fh:
            json.dump({"name": scenario_name, "overrides": overrides, "resolved": scenario.to_dict()},
                      fh, indent=2)
        if fork_server:
            log = stack.enter_context(open(os.path.join(run_dir, "forkserver.log"), "w", encoding="utf-8"))
            stack.enter_context(start_fork_server(cpus=cpus, stderr=log))
        publish, on_ready = _view_hooks(stack, run_dir, scenario_name, overrides, mode, view, quiet)
        summary = execute_run(run_dir, mission_path, mission_name, tank, scenario_name, seed, mode, warp,
                              overrides, cap, max_wall_time_s, stall_timeout_s, figures, wall0,
                              cpus=cpus, transport=transport,
                              tactical_params=(paper_params or {}).get("tactical"),
                              execution_params=(paper_params or {}).get("execution"),
                              paper=paper, contacts=scenario.tank.contacts,
                              publish=publish, on_ready=on_ready, engine=engine)
    if not quiet:
        print_summary(summary)
    return summary


def _view_hooks(stack, run_dir: str, scenario_name: str, overrides: list[str], mode: str,
                view: bool, quiet: bool):
    """The live view and the progress display of a run, if any: the endpoints
    the world and the execution level publish to (or None) and what to do
    right before the world starts ticking (or None). Stopped by ``stack``."""
    publish, on_ready = [], None
    if view:
        from view.launch import LiveView
        live = LiveView(scenario_name, overrides, log_path=os.path.join(run_dir, "view.log"))
        stack.callback(live.stop)
        publish.append(live.sub)
        with open(os.path.join(run_dir, "view.url"), "w", encoding="utf-8") as fh:
            fh.write(live.url + "\n")
        print(f"view: {live.url}", flush=True)
        if mode == "lockstep":
            def on_ready():
                print("view: the run starts when the page is open", flush=True)
                live.wait_viewer()
    if mode == "realtime" and not quiet:
        from view.progress import Progress
        prog = Progress().start()
        stack.callback(prog.stop)
        publish.append(prog.endpoint)
    return (",".join(publish) or None), on_ready
def check_engine(engine: str, mode: str) -> None:
    """Raise `MissionRefused` for an unknown engine or one that cannot run ``mode``."""
    if engine not in ENGINES:
        raise MissionRefused(f"engine {engine!r}: expected one of {', '.join(ENGINES)}")
    if engine == "inproc" and mode != "lockstep":
        raise MissionRefused("engine inproc runs lockstep only (real time: engine services)")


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
                        if "stopped answering" in st["reason"]:     # name the level that froze
                            return died() or frozen(launcher, "strategic", f"world stopped: {st['reason']}",
                                                    stall_timeout_s)
                        return f"world stopped: {st['reason']}"
            elif st["tick"] != last_tick:
                last_tick, last_progress = st["tick"], now
            elif st["tick"] > 0 and now - last_progress > stall_timeout_s:
                if strat.poll() is None:
                    return died() or frozen(launcher, "strategic", f"no tick for {now - last_progress:.1f} s; "
                                            "the tactical level waits for it", stall_timeout_s)
        time.sleep(POLL_S)
    return ""


def silent(launcher: Launcher, timeout_s: float) -> str:
    """The first of the Python services, leaves first (a frozen execution level
    also blocks the tactical level and the world), that does not answer a ping
    within ``timeout_s / 2``, as a cause (``process frozen: ...``, or ``process
    died: ...`` if it died meanwhile); '' if every one answers. Only the
    processes of the run are asked (`FROZEN_ORDER`: with the in-process engine,
    the one ``engine`` process)."""
    for name in (n for n in FROZEN_ORDER if n in launcher.alive()):
        try:
            launcher.ping(name, timeout_s=timeout_s / 2, retries=0)
        except LaunchError:
            if not launcher.alive().get(name, True):      # it died meanwhile: say so
                return f"process died: {name} ({launcher.tail_log(name)})"
            return f"process frozen: {name} (no answer to ping in {timeout_s / 2} s)"
    return ""


def frozen(launcher: Launcher, suspect: str, why: str, timeout_s: float) -> str:
    """Name the frozen process: the first `silent` one; ``suspect`` if every
    one answers."""
    return silent(launcher, timeout_s) or f"process frozen: {suspect} ({why})"


def tactical_handled(launcher: Launcher) -> int:
    """Requests the tactical level has handled so far (its ``stats``; the
    ``stats`` request asking is not counted in its own answer)."""
    return launcher.request("tactical", "stats")["handled"]


def wait_first_directive(launcher: Launcher, strat, handled_before: int,
                         timeout_s: float = FIRST_DIRECTIVE_WAIT_S) -> None:
    """In real time, wait until the strategic level has sent its first directive
    before the world's clock starts: the world does not wait for it, so the
    mission's timers would otherwise count the strategic level's start-up too
    (seconds of wall time, minutes of simulated time at a high warp).
    ``handled_before``: `tactical_handled` before the strategic level started;
    nothing but it and these queries talk to the tactical level meanwhile.
    Gives up after ``timeout_s`` or when the strategic level exits (the
    monitor then names the cause)."""
    deadline = time.monotonic() + timeout_s
    asked = 0
    while time.monotonic() < deadline and strat.poll() is None:
        asked += 1
        try:
            if tactical_handled(launcher) - handled_before - asked >= 1:
                return
        except Exception:  # noqa: BLE001 - no answer: the monitor names the cause
            return
        time.sleep(POLL_S)


def log_launcher_fault(run_dir: str, cause: str, sim_status: dict) -> None:
    """Append the launcher's account of a failed run to events.jsonl."""
    from run.runlog import JsonLinesLog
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
                transport: str = TRANSPORT, execution_params: dict | None = None,
                paper: bool = False, contacts: str = "fault", publish: str | None = None,
                on_ready=None, engine: str = ENGINE) -> dict:
    """Start the services of one run in ``run_dir``, run the (validated) mission,
    stop every process, write ``summary.json`` (and the figures); return the summary.

    Shared by `run_mission` and the regression/campaign runner
    (``run/batch.py``); ``tactical_params`` / ``execution_params`` change
    TacticalParams / ExecutionParams fields (``python -m tactical.service
    --param NAME=VALUE``, the same for ``execution.service``); ``paper``:
    they are paper mode's (recorded in the summary); ``contacts``: the
    scenario's ``tank.contacts`` (``allowed``: a contact is only logged);
    ``cpus`` pins every process of the run (`run.placement`);
    ``transport``: how the services listen (`bind_endpoint`); ``publish``:
    the view's SUB endpoints the world and the execution level publish to
    (``--publish``); ``on_ready()`` is called right before the world starts
    ticking; ``engine``: `ENGINES` (``inproc``: one process, ``engine``,
    with the three levels' sockets).
    """
    pub = ["--publish", publish] if publish else []
    bind = {n: ["--bind", bind_endpoint(run_dir, n, transport, mode)] for n in ("execution", "tactical", "sim")}
    from tactical.service import parse_tank
    # the scenario's walls (TacticalParams.wall_*) first, the caller's changes after them
    tac = {**parse_tank(tank), **(tactical_params or {})}
    tactical_set = [a for k, v in tac.items() for a in ("--param", param_arg(k, v))]
    execution_set = [a for k, v in (execution_params or {}).items() for a in ("--param", param_arg(k, v))]
    tactical_argv = [PY, "-m", "tactical.service", "--mode", mode, *bind["tactical"], "--run-dir", run_dir,
                     *tactical_set]
    execution_argv = [PY, "-m", "execution.service", "--run-dir", run_dir, "--mode", mode, *bind["execution"],
                      *pub, *execution_set]
    launcher = Launcher(run_dir, cpus=cpus)
    outcome, cause = "failure", ""
    strategic_status = None
    t_started = None
    sim_status = {}
    try:
        set_args = [a for o in overrides for a in ("--set", o)]
        if engine == "inproc":         # one process, the three levels' sockets (engine.inproc)
            launcher.start_services({"engine": [
                PY, "-m", "engine.inproc", "--scenario", scenario_name, "--seed", str(seed), "--run-dir", run_dir,
                *set_args, *tactical_set, *(x for v in execution_set[1::2] for x in ("--execution-param", v)),
                *pub,
                *(a for n, ep in bind.items() for a in (f"--bind-{n}", ep[1]))]})
        else:
            launcher.start_services({
                "execution": execution_argv,
                "tactical": tactical_argv,
                "sim": [PY, "-m", "sim.service", "--scenario", scenario_name, "--seed", str(seed),
                        "--run-dir", run_dir, *bind["sim"], *set_args, *pub],
            })
            peers = {"execution": launcher.endpoints["execution"], "tactical": launcher.endpoints["tactical"]}
            launcher.request("sim", "peers", **peers)
            launcher.request("tactical", "peers", **peers)
        handled0 = tactical_handled(launcher) if mode == "realtime" else 0
        strat = launcher.spawn("strategic", strategic_argv(
            mission_path, tank, "--tactical", launcher.endpoints["tactical"], "--run-dir", run_dir,
            "--contacts", contacts), stdout=subprocess.DEVNULL)
        launcher.write_endpoints()
        if mode == "realtime":
            wait_first_directive(launcher, strat, handled0)
        if on_ready is not None:
            on_ready()
        launcher.request("sim", "start", mode=mode, warp=float(warp), max_sim_time_s=float(max_sim_time_s))
        t_started = time.monotonic()
        deadline = t_started + max_wall_time_s
        cause = monitor(launcher, strat, deadline, stall_timeout_s)
        strategic_status = strat.poll()
        t_done = time.monotonic()
        if strategic_status == EXIT_SUCCESS:
            outcome = "success"
        elif not cause and strategic_status == EXIT_FAILURE:
            cause = executive_cause(run_dir) or "mission failed"
        elif not cause:
            cause = {EXIT_TRANSPORT: "strategic level lost the tactical level"
                     }.get(strategic_status, f"strategic level exited with status {strategic_status}")
            if strategic_status == EXIT_TRANSPORT:      # name the level that stopped answering
                cause = silent(launcher, stall_timeout_s) or cause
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
        exit_codes=codes, figures=figures, cpus=cpus, paper=paper,
        paper_overrides={k: v for k, v in (("tactical", tactical_params), ("execution", execution_params)) if v}
        if paper else {}, overrides=overrides, contacts_allowed=contacts == "allowed",
        sim_time_cap_s=max_sim_time_s)
    return summary


def executive_cause(run_dir: str) -> str:
    """The cause of the mission_end record the executive wrote in events.jsonl ('' if none)."""
    from tools.report import read_events
    ends = [e for e in read_events(os.path.join(run_dir, "events.jsonl"))
            if e.get("event") == "mission_end" and e.get("source") != "launcher"]
    return str(ends[-1].get("cause", "")) if ends else ""


def eq27_text(eq: dict | None) -> str:
    """``sigma x 0.070<0.08 y 0.026<0.08 psi 0.000<0.1, dwell 1/1``: eq 27 at a phase's exit."""
    if not eq or not eq.get("sigma") or not eq.get("sigma_o"):
        return ""
    sig, so = eq["sigma"], eq["sigma_o"]
    axes = " ".join(f"{k} {sig[k]:.3f}{'<' if sig[k] < so[k] else '>='}{so[k]:g}" for k in ("x", "y", "psi"))
    return f"; eq 27 sigma {axes}, dwell {eq.get('dwell')}/{eq.get('dwell_required')}"


def print_summary(s: dict) -> None:
    print(f"mission {s['mission']} on {s['scenario']} ({run_label(s)}): "
          f"{s['outcome'].upper()}" + (f" - {s['cause']}" if s.get("cause") else ""))
    contacts = s.get("contacts") or []
    print(f"  simulated {s['sim_time_s']:.1f} s in {s['wall_time_s']:.2f} s wall "
          f"(real-time factor {s.get('rtf', 0):.0f}), {s['fix_count']} fixes, "
          f"largest gap {s['max_fix_gap_s']:.1f} s, {len(contacts)} contact{'' if len(contacts) == 1 else 's'}"
          + (" (allowed)" if contacts and s.get("contacts_allowed") else ""))
    for p in s["phases"]:
        extra = ""
        if p.get("final_error_m") is not None:
            extra = f"  final error {100 * p['final_error_m']:.1f} cm, {p['final_error_rad']:.3f} rad"
            if p["outcome"] == "reached":
                extra += eq27_text(p.get("eq27"))
        print(f"  {p['name']:<12} {p['outcome']:<13} {p['t_start']:7.1f} -> {p['t_end']:7.1f} s{extra}")
    for c in contacts:
        print(f"  contact      {c['body']} with the {c['obstacle'].replace('_', ' ')} at {c['t']:.2f} s, "
              f"{c['speed_m_per_s']:.3f} m/s, impulse {c['impulse_N_s']:.2f} N s")
    if s.get("why"):
        print(f"  why: {s['why']['line']}")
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
    ap.add_argument("--paper", action="store_true",
                    help="the paper's method exactly (config/paper_mode.toml)")
    ap.add_argument("--max-sim-time-s", type=float, default=None,
                    help="cap on simulated time, s (default: the mission's budget plus the safe state's time)")
    ap.add_argument("--runs", default=None, help="runs folder (default: runs/)")
    ap.add_argument("--no-figures", action="store_true", help="skip the matplotlib figures")
    ap.add_argument("--no-fork-server", action="store_true",
                    help="start each Python service with python -m instead of forking it "
                         "from a server that has imported their modules")
    ap.add_argument("--transport", default=TRANSPORT, choices=TRANSPORTS,
                    help="how the services listen: auto (lockstep: ipc sockets in the run folder; "
                         "realtime: loopback TCP), ipc or tcp")
    ap.add_argument("--view", action="store_true",
                    help="serve the live web view of the run on loopback (its URL is printed)")
    ap.add_argument("--engine", default=ENGINE, choices=ENGINES,
                    help="services: a process per level (the default; real time, the console); "
                         "inproc: world, tactical and execution in one process (lockstep only)")
    ap.add_argument("--cpu", default="auto",
                    help="CPUs of the run's processes: auto (lockstep: the least busy CPU; "
                         "realtime: not pinned), none, or numbers such as 1 or 0,1")
    args = ap.parse_args(argv)
    from view.launch import ViewError
    install_stop_signals()
    try:
        s = run_mission(args.mission, args.scenario, args.seed, args.mode, args.warp,
                        runs_root=args.runs, overrides=args.set, figures=not args.no_figures,
                        cpu=args.cpu, fork_server=not args.no_fork_server, transport=args.transport,
                        paper=args.paper, max_sim_time_s=args.max_sim_time_s, view=args.view,
                        engine=args.engine)
    except MissionRefused as exc:
        print(f"mission refused, nothing started:\n{exc}", file=sys.stderr)
        return 2
    except ViewError as exc:
        print(f"mission: {exc}", file=sys.stderr)
        return 1
    except BrokenPipeError:          # the reader of our summary went away (| head)
        sys.stdout = open(os.devnull, "w")
        return 1
    return 0 if s["outcome"] == "success" else 1


if __name__ == "__main__":
    sys.exit(main())
