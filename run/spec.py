"""The run specification: everything that says what one run is and how it goes.

`RunSpec` is built once, by whoever asks for a run (``make mission``, the
regression suite, the campaigns, the envelope, the console), and handed to
the supervisor (`run.supervisor.run`), which reads nothing else. Its JSON
form (`RunSpec.to_dict`, `RunSpec.from_dict`) is what the regression suite,
the campaigns and a run folder's ``spec.json`` store::

    {"mission": "five_pose",          # name in missions/ or a path
     "scenario": "paper_tank",        # name in sim/scenarios/ or a path
     "seed": 1,
     "overrides": ["sonar.range_noise_m=0.05"],   # scenario keys (sim/README.md)
     "tactical": {"psi_sw_deg": 120},             # TacticalParams fields (optional)
     "execution": {"current_estimation": False},  # ExecutionParams fields (optional)
     "paper": False,                   # paper mode (config/paper_mode.toml; optional)
     "mission_edits": {"search": {"time_limit": 2.0}},  # phase options (optional)
     "max_sim_time_s": 3000.0, "max_wall_time_s": 600.0}   # optional

The JSON form holds what the run *is* (the case); where its folder lies and
how its processes are placed and started (`PLACE_FIELDS`) are left out,
since a stored case may be run again elsewhere.

A run's policy on contacts is the scenario's (``tank.contacts``, set with an
override like any scenario key), not a field here: one source for it.
"""

from __future__ import annotations

import dataclasses
import shlex
from dataclasses import dataclass, field
from typing import Any

#: The ``mode`` choices: ``lockstep`` (the world waits for every level each
#: tick) or ``realtime`` (the world's clock runs at ``warp`` times wall time).
MODES = ("lockstep", "realtime")
#: How the world, tactical and execution levels run (``engine``, docs/ENGINES.md):
#: ``services``, a process each (real time, the console, hardware), or
#: ``inproc``, one process (`engine.inproc`; lockstep only).
ENGINES = ("services", "inproc")
#: The default engine of ``make mission``.
ENGINE = "services"
#: How the run's services listen (``transport``): ``auto`` is ``ipc`` for
#: lockstep runs (a Unix socket in the run folder, a little faster than loopback
#: TCP: docs/PERFORMANCE.md section 9) and ``tcp`` (loopback, port chosen
#: by the OS) for real-time ones, which a user may want to reach from elsewhere.
TRANSPORTS = ("auto", "ipc", "tcp")
#: The default transport.
TRANSPORT = "auto"
#: Default wall-clock cap on a whole run, s.
MAX_WALL_TIME_S = 600.0
#: Default time without a tick before the run is declared stalled and the
#: frozen process is looked for, s (wall clock, in lockstep as in real time:
#: a frozen process stops simulated time itself). Generous, so that a loaded
#: machine that keeps a live process off its CPU for a while is not taken for
#: a fault: in lockstep nothing is lost by waiting. A frozen Python level is
#: usually found sooner, when the world stops because a level stopped
#: answering it (sim.service.PEER_TIMEOUT_S); also the reply timeout of the
#: launcher's status requests, and twice that of its pings
#: (`run.supervisor.frozen`).
STALL_TIMEOUT_S = 10.0
#: Fields that say where and how a run executes, not what it is: left out of
#: the JSON form (`RunSpec.to_dict`).
PLACE_FIELDS = ("engine", "transport", "cpu", "fork_server", "runs", "run_dir", "view", "figures", "quiet")
#: Fields the JSON form always holds; the others only when they differ from
#: their default.
ALWAYS_FIELDS = ("mission", "scenario", "seed", "overrides")


class SpecError(ValueError):
    """A run specification that names an unknown field or a bad value."""


@dataclass(frozen=True)
class RunSpec:
    """One run: the mission, the world, the method, the clock and the limits.

    Parameters
    ----------
    mission : str
        Name in missions/ (``five_pose``) or a path to a ``.pl`` file.
    scenario : str
        Name in sim/scenarios/ or a path to a TOML file.
    seed : int
        Seed of the world's random draws.
    overrides : tuple of str
        Scenario keys, ``KEY=VALUE`` with the value in TOML syntax
        (`sim.scenario.parse_overrides`).
    tactical, execution : dict
        TacticalParams / ExecutionParams fields to change (``--param``); in
        paper mode these win over the paper's values.
    paper : bool
        The paper's method exactly (config/paper_mode.toml).
    mission_edits : dict
        ``{phase: {option: value}}``: a copy of the mission with these phase
        options is written into the run folder and run instead
        (`run.batch.edit_mission_file`).
    mode : str
        `MODES`.
    warp : float
        Real time only: simulated seconds per wall second.
    max_sim_time_s : float or None
        The world's cap on simulated time, s; None: the mission's budget plus
        the safe state's time (`run.supervisor.sim_time_cap`).
    max_wall_time_s, stall_timeout_s : float
        The run's wall-clock cap and stall limit, s (`MAX_WALL_TIME_S`,
        `STALL_TIMEOUT_S`).
    engine : str
        `ENGINES`.
    transport : str
        `TRANSPORTS` (`run.supervisor.bind_endpoint`).
    cpu : str or None
        Where the run's processes execute (`run.placement.place`: ``auto``,
        ``none`` or CPU numbers such as ``0,1``).
    fork_server : bool
        Fork the Python services from a server that has imported their
        modules (`run.launcher.fork_server`); one installed already (a pool
        worker's) is used as it is.
    runs : str or None
        Root of the run folders: the run gets a fresh
        ``<runs>/<mission>-<seed>-<time>/`` and ``<runs>/latest`` points to it
        (default: runs/ of the repository). Ignored when ``run_dir`` is set.
    run_dir : str or None
        The run's folder exactly (created; must not exist).
    view : bool
        Serve the live web view of the run (its URL printed).
    figures : bool
        Draw the matplotlib figures into the run folder.
    quiet : bool
        No progress display in real time.
    """

    mission: str
    scenario: str = "paper_tank"
    seed: int = 1
    overrides: tuple[str, ...] = ()
    tactical: dict = field(default_factory=dict)
    execution: dict = field(default_factory=dict)
    paper: bool = False
    mission_edits: dict = field(default_factory=dict)
    mode: str = "lockstep"
    warp: float = 1.0
    max_sim_time_s: float | None = None
    max_wall_time_s: float = MAX_WALL_TIME_S
    stall_timeout_s: float = STALL_TIMEOUT_S
    engine: str = ENGINE
    transport: str = TRANSPORT
    cpu: str | None = "auto"
    fork_server: bool = True
    runs: str | None = None
    run_dir: str | None = None
    view: bool = False
    figures: bool = True
    quiet: bool = False

    def __post_init__(self):
        # copies, so that the caller's lists and dicts cannot change the spec afterwards
        put = object.__setattr__
        put(self, "mission", str(self.mission))
        put(self, "scenario", str(self.scenario))
        put(self, "seed", int(self.seed))
        if isinstance(self.overrides, str):
            raise SpecError(f"overrides {self.overrides!r}: expected a list of KEY=VALUE strings")
        put(self, "overrides", tuple(str(o) for o in self.overrides))
        for name in ("tactical", "execution"):
            put(self, name, dict(getattr(self, name) or {}))
        put(self, "mission_edits", {str(ph): dict(opts) for ph, opts in (self.mission_edits or {}).items()})
        put(self, "warp", float(self.warp))
        if self.max_sim_time_s is not None:         # kept as given (the JSON form shows it so)
            if isinstance(self.max_sim_time_s, bool) or not isinstance(self.max_sim_time_s, (int, float)):
                raise SpecError(f"max_sim_time_s {self.max_sim_time_s!r}: expected a number of seconds")
        put(self, "max_wall_time_s", float(self.max_wall_time_s))
        put(self, "stall_timeout_s", float(self.stall_timeout_s))
        if self.mode not in MODES:
            raise SpecError(f"mode {self.mode!r}: expected one of {', '.join(MODES)}")
        if self.engine not in ENGINES:
            raise SpecError(f"engine {self.engine!r}: expected one of {', '.join(ENGINES)}")
        if self.engine == "inproc" and self.mode != "lockstep":
            raise SpecError("engine inproc runs lockstep only (real time: engine services)")
        if self.transport not in TRANSPORTS:
            raise SpecError(f"transport {self.transport!r}: expected auto, ipc or tcp")
        if self.warp <= 0:
            raise SpecError(f"warp {self.warp}: must be positive")

    __hash__ = None     # the dict fields are not hashable; a spec is compared, not hashed

    def replace(self, **changes) -> "RunSpec":
        """This spec with some fields changed (`dataclasses.replace`)."""
        return dataclasses.replace(self, **changes)

    @classmethod
    def from_dict(cls, doc: dict, **changes) -> "RunSpec":
        """A spec from its JSON form (module docstring), with ``changes`` on top.

        Raises
        ------
        SpecError
            A key that names no field, or no ``mission``.
        """
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(doc) - names)
        if unknown:
            raise SpecError(f"run spec: unknown key {', '.join(map(repr, unknown))} "
                            f"(known: {', '.join(sorted(names))})")
        merged = {**doc, **changes}
        if "mission" not in merged:
            raise SpecError("run spec: no mission")
        return cls(**merged)

    def to_dict(self) -> dict:
        """The JSON form: `ALWAYS_FIELDS`, and every other field that is not
        one of `PLACE_FIELDS` and differs from its default."""
        out: dict[str, Any] = {}
        for f in dataclasses.fields(self):
            if f.name in PLACE_FIELDS:
                continue
            value = getattr(self, f.name)
            default = f.default_factory() if f.default_factory is not dataclasses.MISSING else f.default
            if f.name in ALWAYS_FIELDS or value != default:
                out[f.name] = list(value) if isinstance(value, tuple) else value
        return out

    def command(self) -> str:
        """The shell command that redoes this run by hand (from the repository
        root): ``make mission``'s CLI, or the case runner's for what that one
        cannot say (TacticalParams/ExecutionParams fields, mission edits)."""
        plain = not self.tactical and not self.mission_edits and not self.execution
        mod = "tools.mission" if plain else "tools.runcase"
        argv = ["PYTHONPATH=.", ".venv/bin/python", "-m", mod, "--mission", self.mission,
                "--scenario", self.scenario, "--seed", str(self.seed)]
        for o in self.overrides:
            argv += ["--set", o]
        if self.paper:
            argv += ["--paper"]
        if self.max_sim_time_s is not None:
            argv += ["--max-sim-time-s", str(self.max_sim_time_s)]
        if not plain:
            for k, v in self.tactical.items():
                argv += ["--tactical", f"{k}={v}"]
            for k, v in self.execution.items():
                argv += ["--execution", f"{k}={v}"]
            for ph, opts in self.mission_edits.items():
                for k, v in opts.items():
                    argv += ["--edit", f"{ph}.{k}={v}"]
        return " ".join(a if a.startswith("PYTHONPATH") else shlex.quote(a) for a in argv)
