"""The run supervisor: one mission end to end, as a `run.spec.RunSpec` says
(`run`; ``make mission`` is its command line, tools/mission.py).

1. Load and check the scenario (sim/scenarios) and the mission file
   (missions/NAME.pl, validated by the strategic level itself with
   ``--validate-only``): a bad one is refused here, before any service starts;
   so is a held pose that the scenario's hull outline cannot fit (the hull
   preflight, run/preflight.py: ``hull_clearance_m``).
2. Make the run folder ``runs/<mission>-<seed>-<time>/`` and ``runs/latest``.
3. Start the execution, tactical and world services in parallel on
   OS-chosen loopback endpoints (``endpoints.json``), tell the world and the
   tactical level their peers, start the strategic level (SWI-Prolog) on the
   mission, start the world's tick.
4. Wait for the strategic level to end the mission (or a process to die, or
   Ctrl-C), stop every process, write ``summary.json`` (and ``why.json`` when
   the run went off-nominal) and the figures, return the summary.

The world's time cap is the mission's budget plus the time the failure safe
state may need after it (`SAFE_MARGIN_S` more), unless the user sets one
(``RunSpec.max_sim_time_s``, or the scenario key ``run.max_sim_time_s``
written in the scenario file or with ``--set``); a cap below the budget is refused
before anything starts. ``RunSpec.paper`` runs the paper's method exactly
(config/paper_mode.toml). A run with a contact (sim/world.py "Contacts") is
never a success unless the scenario sets ``tank.contacts = "allowed"``.
"""

from __future__ import annotations

import contextlib
import dataclasses
import datetime as _dt
import json
import math
import os
import subprocess
import sys
import time
import tomllib

from bridge.service import DEFAULT_BIND
from run.launcher import LaunchError, Launcher
from run.launcher import fork_server as start_fork_server
from run.launcher import installed_zygote
from run.placement import PlacementError, place
from run.spec import TRANSPORT, TRANSPORTS, RunSpec

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PY = sys.executable

#: Strategic exit statuses (strategic/run.pl).
EXIT_SUCCESS, EXIT_FAILURE, EXIT_INVALID, EXIT_TRANSPORT = 0, 1, 2, 3
#: Ticks of margin beyond the budget and the safe state's time in the world's
#: cap, s: the end directive and its tick.
SAFE_MARGIN_S = 5.0
#: The paper's method: per level, the fields that switch off what the default adds.
PAPER_MODE_FILE = os.path.join(ROOT, "config", "paper_mode.toml")
#: While a pinned run goes, this process (the launcher, whose monitor wakes
#: every `POLL_S`) runs on the other CPUs, if there are any, so that it does not
#: take turns with the run's processes on theirs (docs/PERFORMANCE.md section 5).
LAUNCHER_OFF_RUN_CPUS = True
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

    #: What refused it (`run.batch.run_case` reports it as ``refusal``).
    refusal = "mission"


class HullRefused(MissionRefused):
    """A held pose of the mission cannot fit the scenario's hull outline (run/preflight.py)."""

    refusal = "hull limit"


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


#: (mission path, its mtime and size, tank) -> the validator's mission
#: information, for the mission files this process has validated already
#: (``run.pl`` checks the mission again when it starts anyway, so a bad one
#: still ends the run with status 2).
VALIDATE_CACHE: dict = {}


@dataclasses.dataclass(frozen=True)
class Plan:
    """What `prepare` made of a `RunSpec`: the checked scenario and mission,
    the run folder and what the levels are started with.

    Attributes
    ----------
    scenario : sim.scenario.Scenario
        The resolved scenario (``spec.overrides`` applied).
    mission_path, mission_name : str
        The mission file the strategic level runs (the edited copy in the run
        folder if ``spec.mission_edits``) and its name.
    tank : str
        `tank_arg` of the scenario.
    sim_time_cap_s : float
        The world's cap on simulated time (`sim_time_cap`).
    tactical_params, execution_params : dict
        TacticalParams / ExecutionParams fields the levels get (paper mode's,
        then the spec's).
    run_dir : str
        The run folder (made, with ``scenario.json`` and ``spec.json``).
    """

    scenario: object
    mission_path: str
    mission_name: str
    tank: str
    sim_time_cap_s: float
    tactical_params: dict
    execution_params: dict
    run_dir: str

    @property
    def contacts(self) -> str:
        """The scenario's policy on contacts (``tank.contacts``)."""
        return self.scenario.tank.contacts


def _line_of(message: str) -> int:
    """The line of a ``FILE:LINE: message`` (the preflight's refusals, sorted by it)."""
    try:
        return int(message.split(": ", 1)[0].rsplit(":", 1)[1])
    except (IndexError, ValueError):
        return 0


def _validated(mission_path: str, tank: str) -> dict:
    """`validate_mission`, once per mission file (as it is on disk) and tank."""
    st = os.stat(mission_path)
    key = (mission_path, st.st_mtime_ns, st.st_size, tank)
    if key not in VALIDATE_CACHE:
        VALIDATE_CACHE[key] = validate_mission(mission_path, tank)
    return VALIDATE_CACHE[key]


def prepare(spec: RunSpec, validate: bool = True) -> Plan:
    """Check the scenario and the mission of ``spec`` and make its run folder.

    ``spec.run_dir`` is made first (so a refusal still leaves the folder its
    caller named); a fresh folder under ``spec.runs`` only once everything
    is checked, unless mission edits need it earlier. ``validate``: run the
    strategic validator on the mission file (False: the console, whose
    strategic level checks the missions typed at its prompt; the mission is
    then a name only).

    Raises
    ------
    MissionRefused
        The scenario, the mission, the paper-mode file or the time cap was
        refused (nothing was started).
    """
    from sim.scenario import ScenarioError, load_scenario, parse_overrides

    from run.preflight import hull_guidance_params, hull_refusals, planned_limits, transit_refusals

    run_dir = None
    if spec.run_dir:
        os.makedirs(spec.run_dir)
        run_dir = spec.run_dir
    try:
        scenario = load_scenario(spec.scenario, overrides=parse_overrides(spec.overrides))
    except ScenarioError as exc:
        raise MissionRefused(f"scenario {spec.scenario}: {exc}") from None
    tank = tank_arg(scenario)
    runs_root = spec.runs or os.path.join(ROOT, "runs")
    if validate:
        mission_path = resolve_mission(spec.mission)
        mission_name = os.path.splitext(os.path.basename(mission_path))[0]
        if spec.mission_edits:
            if run_dir is None:
                os.makedirs(runs_root, exist_ok=True)
                run_dir = make_run_dir(runs_root, mission_name, spec.seed)
            edited = os.path.join(run_dir, f"{mission_name}.pl")
            try:
                edit_mission_file(mission_path, spec.mission_edits, edited)
            except ValueError as exc:
                raise MissionRefused(str(exc)) from None
            mission_path = edited
            info = validate_mission(mission_path, tank)
        else:
            info = _validated(mission_path, tank)
    else:
        mission_path = mission_name = spec.mission
        info = {}
    tactical_params, execution_params = dict(spec.tactical), dict(spec.execution)
    if spec.paper:
        paper = load_paper_mode()
        tactical_params = {**paper["tactical"], **tactical_params}
        execution_params = {**paper["execution"], **execution_params}
    if scenario.hull.outline_m:
        # the guidance plans every move with the hull outline (run/preflight.py)
        tactical_params = {**hull_guidance_params(scenario), **tactical_params}
    if validate:
        # what only the world knows: the hull outline at every held pose and on
        # the planned move into it (run/preflight.py)
        refused = hull_refusals(mission_path, info.get("poses", []), scenario)
        refused += transit_refusals(mission_path, info, scenario, planned_limits(scenario, tank, tactical_params))
        if refused:
            raise HullRefused("\n".join(sorted(refused, key=_line_of)))
    cap = sim_time_cap(scenario, info, spec.max_sim_time_s)
    if run_dir is None:
        os.makedirs(runs_root, exist_ok=True)
        run_dir = make_run_dir(runs_root, os.path.basename(mission_name) or "console", spec.seed)
    with open(os.path.join(run_dir, "scenario.json"), "w", encoding="utf-8") as fh:
        json.dump({"name": spec.scenario, "overrides": list(spec.overrides), "resolved": scenario.to_dict()},
                  fh, indent=2)
    with open(os.path.join(run_dir, "spec.json"), "w", encoding="utf-8") as fh:
        json.dump(spec.to_dict(), fh, indent=2)
    return Plan(scenario, mission_path, mission_name, tank, cap, tactical_params, execution_params, run_dir)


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


def run(spec: RunSpec, slot: int | None = None) -> dict:
    """Run one mission as ``spec`` says; return the summary dict (also written
    to summary.json). The one entry for ``make mission``, the regression
    suite, the campaigns and the envelope (`run.batch`).

    The run's processes are placed first (`run.placement.place`; ``slot``:
    the CPU slot of a `run.batch` pool worker, whose CPU the run takes),
    then `prepare` checks the scenario and mission and makes the run folder,
    a fork server is started for the run unless one is installed already
    (``spec.fork_server``; its log ``forkserver.log`` in the run folder), the
    live view and the progress display are started if asked for, and
    `execute` runs it.

    Raises
    ------
    MissionRefused
        The mission file, the scenario or the CPU option is invalid (nothing
        was started).
    """
    wall0 = time.monotonic()
    try:
        placement = place(spec.cpu, spec.mode, slot=slot)   # the CPU is held for this run until it ends
    except PlacementError as exc:
        raise MissionRefused(str(exc)) from None
    with placement, contextlib.ExitStack() as stack:
        cpus = placement.cpus
        if LAUNCHER_OFF_RUN_CPUS and slot is None:     # a pool worker stays on its slot's CPU
            stack.enter_context(placement.away())
        plan = prepare(spec)
        if spec.fork_server and installed_zygote() is None:
            log = stack.enter_context(open(os.path.join(plan.run_dir, "forkserver.log"), "w", encoding="utf-8"))
            stack.enter_context(start_fork_server(cpus=cpus, stderr=log))
        publish, on_ready = _view_hooks(stack, plan.run_dir, spec.scenario, list(spec.overrides), spec.mode,
                                        spec.view, spec.quiet)
        return execute(spec, plan, wall0, cpus=cpus, publish=publish, on_ready=on_ready)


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
    from run.report import read_events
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


def start_services(launcher: Launcher, spec: RunSpec, plan: Plan, publish: str | None = None) -> dict:
    """Start the execution, tactical and world services of a run (or the one
    ``engine`` process, ``spec.engine == "inproc"``) and tell the world and
    the tactical level their peers; return the endpoints they bind
    (``{name: endpoint}``, `bind_endpoint`).

    The tactical level gets the scenario's walls (``TacticalParams.wall_*``)
    and then ``plan.tactical_params``, the execution level
    ``plan.execution_params`` (``--param NAME=VALUE``); ``publish``: the
    view's SUB endpoints the world and the execution level publish to.

    Raises
    ------
    run.launcher.LaunchError
        A service did not start.
    """
    from tactical.service import parse_tank
    run_dir, mode = plan.run_dir, spec.mode
    pub = ["--publish", publish] if publish else []
    bind = {n: bind_endpoint(run_dir, n, spec.transport, mode) for n in ("execution", "tactical", "sim")}
    # the scenario's walls (TacticalParams.wall_*) first, the caller's changes after them
    tac = {**parse_tank(plan.tank), **plan.tactical_params}
    tactical_set = [a for k, v in tac.items() for a in ("--param", param_arg(k, v))]
    execution_set = [a for k, v in plan.execution_params.items() for a in ("--param", param_arg(k, v))]
    set_args = [a for o in spec.overrides for a in ("--set", o)]
    seed = str(spec.seed)
    if spec.engine == "inproc":         # one process, the three levels' sockets (engine.inproc)
        launcher.start_services({"engine": [
            PY, "-m", "engine.inproc", "--scenario", spec.scenario, "--seed", seed, "--run-dir", run_dir,
            *set_args, *tactical_set, *(x for v in execution_set[1::2] for x in ("--execution-param", v)),
            *pub, *(a for n, ep in bind.items() for a in (f"--bind-{n}", ep))]})
    else:
        launcher.start_services({
            "execution": [PY, "-m", "execution.service", "--run-dir", run_dir, "--mode", mode,
                          "--bind", bind["execution"], *pub, *execution_set],
            "tactical": [PY, "-m", "tactical.service", "--mode", mode, "--bind", bind["tactical"],
                         "--run-dir", run_dir, *pub, *tactical_set],
            "sim": [PY, "-m", "sim.service", "--scenario", spec.scenario, "--seed", seed,
                    "--run-dir", run_dir, "--bind", bind["sim"], *set_args, *pub],
        })
        peers = {"execution": launcher.endpoints["execution"], "tactical": launcher.endpoints["tactical"]}
        launcher.request("sim", "peers", **peers)
        launcher.request("tactical", "peers", **peers)
    return bind


def wait_world_end(launcher: Launcher, wait_s: float = WORLD_END_WAIT_S, poll_s: float = POLL_S) -> dict:
    """After the mission's end, wait at most ``wait_s`` for the world to stop
    ticking (it does right after the end directive); return its last status
    (``{}`` if it did not answer)."""
    status: dict = {}
    end_wait = time.monotonic() + wait_s
    while time.monotonic() < end_wait:
        try:
            status = launcher.request("sim", "status", timeout_s=wait_s)
        except Exception:  # noqa: BLE001 - the world may be gone already
            break
        if status.get("ended") or not status.get("running"):
            break
        time.sleep(poll_s)
    return status


def stop(launcher: Launcher, bind: dict | None) -> dict:
    """Stop every process of the run; remove its ipc sockets; return the exit codes."""
    codes = launcher.stop_all()
    for ep in (bind or {}).values():      # the ipc sockets: every process that used them is gone
        if ep.startswith("ipc://"):
            with contextlib.suppress(OSError):
                os.unlink(ep[len("ipc://"):])
    return codes


def summarize(spec: RunSpec, plan: Plan, outcome: str, cause: str, wall0: float, loop_wall_time_s: float,
              codes: dict, cpus: set[int] | None = None) -> dict:
    """Write the run's ``summary.json`` (and ``why.json``, the figures:
    `run.report.write_summary`); return the summary."""
    from run.report import write_summary
    return write_summary(
        plan.run_dir, mission=plan.mission_name, scenario=spec.scenario, seed=spec.seed, mode=spec.mode,
        outcome=outcome, cause=cause, wall_time_s=time.monotonic() - wall0,
        loop_wall_time_s=loop_wall_time_s, exit_codes=codes, figures=spec.figures, cpus=cpus, paper=spec.paper,
        paper_overrides={k: v for k, v in (("tactical", plan.tactical_params),
                                           ("execution", plan.execution_params)) if v}
        if spec.paper else {}, overrides=list(spec.overrides), contacts_allowed=plan.contacts == "allowed",
        sim_time_cap_s=plan.sim_time_cap_s)


def execute(spec: RunSpec, plan: Plan, wall0: float, cpus: set[int] | None = None,
            publish: str | None = None, on_ready=None) -> dict:
    """Start the services of the prepared run, run the (validated) mission,
    stop every process, write ``summary.json`` (and the figures); return the summary.

    ``cpus`` pins every process of the run (`run.placement`); ``publish``:
    the view's SUB endpoints (`start_services`); ``on_ready()`` is called
    right before the world starts ticking.
    """
    run_dir, mode = plan.run_dir, spec.mode
    launcher = Launcher(run_dir, cpus=cpus)
    outcome, cause = "failure", ""
    strategic_status = None
    t_started = None
    sim_status = {}
    bind = None
    try:
        bind = start_services(launcher, spec, plan, publish)
        handled0 = tactical_handled(launcher) if mode == "realtime" else 0
        strat = launcher.spawn("strategic", strategic_argv(
            plan.mission_path, plan.tank, "--tactical", launcher.endpoints["tactical"], "--run-dir", run_dir,
            "--contacts", plan.contacts), stdout=subprocess.DEVNULL)
        launcher.write_endpoints()
        if mode == "realtime":
            wait_first_directive(launcher, strat, handled0)
        if on_ready is not None:
            on_ready()
        launcher.request("sim", "start", mode=mode, warp=float(spec.warp), max_sim_time_s=float(plan.sim_time_cap_s))
        t_started = time.monotonic()
        deadline = t_started + spec.max_wall_time_s
        cause = monitor(launcher, strat, deadline, spec.stall_timeout_s)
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
                cause = silent(launcher, spec.stall_timeout_s) or cause
        # the world stops ticking right after the end directive; wait for it
        sim_status = wait_world_end(launcher)
    except KeyboardInterrupt:
        cause = "interrupted by the user"
        t_done = time.monotonic()
    except LaunchError as exc:
        cause = f"launch failed: {exc}"
        t_done = time.monotonic()
    finally:
        codes = stop(launcher, bind)
    if outcome != "success" and cause and strategic_status not in (EXIT_SUCCESS, EXIT_FAILURE):
        # not the strategic level's own, logged ending: the launcher tells what happened
        log_launcher_fault(run_dir, cause, sim_status)
    # the world's own measure of its tick loop (from the release of tick 0,
    # so the strategic level's start-up is excluded); else the launcher's
    loop = sim_status.get("loop_wall_s") or ((t_done - t_started) if t_started else 0.0)
    return summarize(spec, plan, outcome, cause, wall0, loop, codes, cpus=cpus)


def executive_cause(run_dir: str) -> str:
    """The cause of the mission_end record the executive wrote in events.jsonl ('' if none)."""
    from run.report import read_events
    ends = [e for e in read_events(os.path.join(run_dir, "events.jsonl"))
            if e.get("event") == "mission_end" and e.get("source") != "launcher"]
    return str(ends[-1].get("cause", "")) if ends else ""
