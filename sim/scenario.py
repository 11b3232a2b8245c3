"""Scenarios of the simulated world: load, validate, resolve.

A scenario is a TOML file ``sim/scenarios/NAME.toml`` whose tables are the
sections below; every key carries its unit in its name (``_m``, ``_s``,
``_rad``, ``_hz``; an angle key ``*_rad`` / ``*_rad_s`` may instead be
written in degrees as ``*_deg`` / ``*_deg_s``).  Keys left out take the
defaults documented here (and, for ``plant.*`` and ``sonar.x_s_m``/``y_s_m``,
from config/vehicle.toml, the one source of the vehicle parameters).

Frames (Marco & Healey section 5): the navigation frame has its origin at the
cylinder's centre, X along heading 0 and Y along heading 90 deg; headings are
clockwise seen from above; the body frame has x forward and y to starboard.
The tank walls are given *relative to the cylinder* (``tank.x_min_m`` ...), so
"placing the cylinder" in the tank means choosing the four wall offsets.

Everything is validated before a world is built: unknown keys, wrong types,
wrong units, impossible values (negative mass, ...), the cylinder outside the
tank, a start pose outside the walls, and any pose of the paper's Table 1 that
would put the centre of mass or the sonar head outside the walls.  A
:class:`ScenarioError` names the offending dotted key.
"""

from __future__ import annotations

import dataclasses
import math
import os
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

from sim.hull import fits as hull_fits, validate_outline
from sim.params import PlantParams, SonarMount, load_vehicle_toml, mount_from_vehicle, plant_from_vehicle

__all__ = [
    "ScenarioError",
    "Scenario",
    "RunParams",
    "TankParams",
    "StartParams",
    "ThrusterParams",
    "CurrentParams",
    "SonarParams",
    "SensorParams",
    "IntegratorParams",
    "HullParams",
    "TABLE1_POSES",
    "SCENARIO_DIR",
    "load_scenario",
    "parse_overrides",
    "scenario_names",
    "key_table",
    "pose_problem",
]

SCENARIO_DIR = Path(__file__).resolve().parent / "scenarios"

#: Marco & Healey, Table 1: the commanded poses (X_com m, Y_com m, psi_com rad).
TABLE1_POSES: tuple[tuple[float, float, float], ...] = (
    (2.13, -2.13, 0.0),
    (2.13, 0.0, 0.0),
    (2.13, 2.13, 0.0),
    (2.13, 0.0, 0.5236),
    (-2.74, -2.13, 0.0),
)


class ScenarioError(ValueError):
    """A scenario was refused; ``key`` is the offending dotted key ('' if none)."""

    def __init__(self, key: str, message: str):
        super().__init__(f"{key}: {message}" if key else message)
        self.key = key


def _f(default: Any, doc: str, check: str = "finite", type_: str = "float", values: tuple = ()) -> Any:
    return field(default=default, metadata={"doc": doc, "check": check, "type": type_, "values": values})


@dataclass(frozen=True)
class RunParams:
    """[run]: ticking of the world."""

    dt_s: float = _f(0.1, "tick period (the execution level's 10 Hz control period)", "positive")
    max_sim_time_s: float = _f(1500.0, "the world stops ticking at this simulated time", "positive")


@dataclass(frozen=True)
class TankParams:
    """[tank]: walls relative to the cylinder (the navigation-frame origin)."""

    x_min_m: float = _f(-3.04, "west wall X (nav frame, cylinder at origin)")
    x_max_m: float = _f(2.96, "east wall X")
    y_min_m: float = _f(-3.0, "south wall Y")
    y_max_m: float = _f(3.0, "north wall Y")
    depth_m: float = _f(1.8, "water depth of the tank (bottom), depth positive down", "positive")
    cylinder_radius_m: float = _f(0.25, "target cylinder radius r_cyl (0.5 m diameter, section 4)", "positive")
    wall_clearance_m: float = _f(
        0.05, "least distance from every wall of the centre of mass and the sonar head: the start and Table 1 "
              "poses must keep it, and the world's inelastic bumper holds the vehicle there (sim/world.py)",
        "nonnegative",
    )
    contacts: str = _f(
        "fault", "what a contact of the centre of mass or the sonar head with a wall or the cylinder is: fault "
                 "(default: the strategic level routes it like a fault, and a run with a contact is never a "
                 "success) | allowed (logged and counted only)", "enum", "str", ("fault", "allowed"))

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """(X_min, X_max, Y_min, Y_max) of the walls in the nav frame, m."""
        return (self.x_min_m, self.x_max_m, self.y_min_m, self.y_max_m)


@dataclass(frozen=True)
class StartParams:
    """[start]: the vehicle's initial state (nav frame)."""

    X_m: float = _f(-2.0, "initial X of the centre of mass (2.8 m from the cylinder, which spans about 8 pixels at 1.8 deg steps from here; the way to pose 1 keeps 2 m clear of it)")
    Y_m: float = _f(-2.0, "initial Y of the centre of mass")
    psi_rad: float = _f(0.0, "initial heading (clockwise from X)")
    depth_m: float = _f(0.0, "initial depth, positive down", "nonnegative")
    u_m_s: float = _f(0.0, "initial surge rate (body)")
    v_m_s: float = _f(0.0, "initial sway rate (body, starboard positive)")
    r_rad_s: float = _f(0.0, "initial yaw rate (clockwise positive)")
    w_m_s: float = _f(0.0, "initial heave rate (down positive)")


@dataclass(frozen=True)
class ThrusterParams:
    """[thrusters]: shaft force-lag model, dOmega/dt = a (V|V| - Omega|Omega|)."""

    lag: bool = _f(True, "false: thrust = alpha V|V| at once (plant equals the controller's model)", "", "bool")
    shrouded: bool = _f(False, "true: rear screws get the near-ideal lateral_lag_a (shrouds fitted)", "", "bool")
    screw_lag_a: float = _f(0.08, "lag coefficient a of the open rear screws, 1/(V s); ASSUMED, calibrated against "
                                  "the paper's section 7 findings (a)-(c) in paper mode (docs/CALIBRATION.md, "
                                  "'Why paper-mode five_pose touches the walls'); 0.05 is scenario strong_lag",
                            "positive")
    lateral_lag_a: float = _f(1.0, "lag coefficient a of the tunnel (lateral) thrusters, 1/(V s); near-ideal",
                              "positive")
    vertical_lag_a: float = _f(1.0, "lag coefficient a of the vertical thrusters, 1/(V s); near-ideal", "positive")


@dataclass(frozen=True)
class CurrentParams:
    """[current]: water current, given in the nav (tank) frame."""

    model: str = _f("zero", "zero | constant | gauss_markov", "enum", "str", ("zero", "constant", "gauss_markov"))
    speed_m_s: float = _f(0.0, "mean current speed (constant and gauss_markov)", "nonnegative")
    direction_rad: float = _f(0.0, "direction the current flows towards, nav frame (0 = +X)")
    tau_s: float = _f(60.0, "Gauss-Markov correlation time", "positive")
    sigma_m_s: float = _f(0.0, "Gauss-Markov stationary std of each nav component", "nonnegative")


@dataclass(frozen=True)
class SonarParams:
    """[sonar]: the Tritech ST1000 profiling head (section 4)."""

    x_s_m: float = _f(None, "head position ahead of the centre of mass (default config/vehicle.toml)")
    y_s_m: float = _f(None, "head position to starboard (default config/vehicle.toml)")
    ping_rate_hz: float = _f(10.0, "pings per second (one per 0.1 s tick)", "positive")
    max_range_m: float = _f(10.0, "longest range returned; beyond it: no return (0)", "positive")
    beam_width_rad: float = _f(math.radians(1.8), "full beam width spanned by the rays", "nonnegative")
    n_rays: int = _f(5, "rays cast across the beam; the nearest return wins", "positive", "int")
    range_noise_m: float = _f(0.01, "Gaussian range noise sigma", "nonnegative")
    dropout_prob: float = _f(0.02, "probability a ping returns nothing (range 0)", "prob")
    false_range_prob: float = _f(0.005, "probability of a uniform false range in (0, max_range_m)", "prob")
    min_step_rad: float = _f(math.radians(0.9), "stepper motor resolution; head steps are multiples", "positive")
    initial_bearing_rad: float = _f(0.0, "head bearing at start (body-relative; rounded to the motor grid)")
    fail_mode: str = _f("none", "none | silent (no pings) | no_return (range 0) | garbage (uniform ranges)",
                        "enum", "str", ("none", "silent", "no_return", "garbage"))
    fail_at_s: float = _f(0.0, "simulated time at which fail_mode starts", "nonnegative")

    @property
    def mount(self) -> SonarMount:
        """Head position (x_s, y_s) in body coordinates, m."""
        return SonarMount(self.x_s_m, self.y_s_m)


@dataclass(frozen=True)
class SensorParams:
    """[sensors]: gyro (heading, yaw rate) and depth sensor."""

    gyro_psi_noise_rad: float = _f(0.0, "heading noise sigma (the paper: highly accurate)", "nonnegative")
    gyro_psi_bias_rad: float = _f(0.0, "constant heading bias")
    gyro_r_noise_rad_s: float = _f(0.0, "yaw-rate noise sigma", "nonnegative")
    gyro_r_bias_rad_s: float = _f(0.0, "constant yaw-rate bias")
    depth_noise_m: float = _f(0.0, "depth noise sigma", "nonnegative")
    depth_bias_m: float = _f(0.0, "constant depth bias")
    gyro_fail_mode: str = _f("none", "none | frozen (heading and rate stuck at their last values) | nan "
                             "(non-finite readings), from gyro_fail_at_s on", "enum", "str",
                             ("none", "frozen", "nan"))
    gyro_fail_at_s: float = _f(0.0, "simulated time at which gyro_fail_mode starts", "nonnegative")


@dataclass(frozen=True)
class IntegratorParams:
    """[integrator]: fixed-step RK4."""

    substeps: int = _f(5, "RK4 sub-steps per tick (0.02 s at the 0.1 s tick)", "positive", "int")


@dataclass(frozen=True)
class HullParams:
    """[hull]: the vehicle's outline, collided with the walls and the cylinder (sim/hull.py)."""

    outline_m: tuple = _f((), "hull outline: a list of [x, y] vertices in the body frame (x forward, y to "
                              "starboard), m, containing the centre of mass; the world keeps it inside the walls "
                              "and outside the cylinder and reports its contacts as body hull (empty: no hull, "
                              "only the centre of mass and the sonar head collide)", "outline", "outline")


_SECTIONS: dict[str, type] = {
    "run": RunParams,
    "tank": TankParams,
    "start": StartParams,
    "plant": PlantParams,
    "thrusters": ThrusterParams,
    "current": CurrentParams,
    "sonar": SonarParams,
    "sensors": SensorParams,
    "integrator": IntegratorParams,
    "hull": HullParams,
}

_UNIT_SUFFIXES = ("_rad_s", "_deg_s", "_m_s", "_Nm_V2", "_N_V2", "_kg_m", "_kgm2",
                  "_rad", "_deg", "_hz", "_kg", "_m", "_s", "_V", "_N")


@dataclass(frozen=True)
class Scenario:
    """A resolved, validated scenario (every key has its value)."""

    name: str
    source: str
    description: str
    run: RunParams
    tank: TankParams
    start: StartParams
    plant: PlantParams
    thrusters: ThrusterParams
    current: CurrentParams
    sonar: SonarParams
    sensors: SensorParams
    integrator: IntegratorParams
    hull: HullParams
    #: the canonical dotted keys the file or the overrides wrote (the rest took defaults)
    explicit: tuple = ()

    @property
    def tank_bounds(self) -> tuple[float, float, float, float]:
        """(X_min, X_max, Y_min, Y_max) of the walls in the nav frame, m."""
        return self.tank.bounds

    def get(self, key: str) -> Any:
        """Value of a dotted key such as ``'sonar.range_noise_m'``."""
        sec, _, name = key.partition(".")
        if sec not in _SECTIONS or name not in {f.name for f in dataclasses.fields(_SECTIONS[sec])}:
            raise ScenarioError(key, "unknown key")
        return getattr(getattr(self, sec), name)

    def to_dict(self) -> dict:
        """Plain JSON-able dict of the resolved scenario (for the run folder)."""
        out: dict[str, Any] = {"name": self.name, "source": self.source, "description": self.description}
        for sec in _SECTIONS:
            if sec == "hull" and not self.hull.outline_m:
                continue                    # no hull: the section is left out (of the dict and scenario.json)
            out[sec] = dataclasses.asdict(getattr(self, sec))
        if "hull" in out:
            out["hull"]["outline_m"] = [list(p) for p in self.hull.outline_m]
        return out


def scenario_names() -> list[str]:
    """Names of the scenarios shipped in sim/scenarios/."""
    return sorted(p.stem for p in SCENARIO_DIR.glob("*.toml"))


def key_table() -> list[tuple[str, str, str, str]]:
    """Every scenario key as (dotted key, type, default, doc), for the docs."""
    rows = []
    for sec, cls in _SECTIONS.items():
        for f in dataclasses.fields(cls):
            default = "config/vehicle.toml" if f.default is dataclasses.MISSING or f.default is None else repr(f.default)
            rows.append((f"{sec}.{f.name}", f.metadata.get("type", "float"), default, f.metadata["doc"]))
    return rows


# ---------------------------------------------------------------- validation

def _flatten(doc: Mapping[str, Any], where: str) -> dict[str, Any]:
    flat: dict[str, Any] = {}
    for sec, table in doc.items():
        if sec == "description":
            if not isinstance(table, str):
                raise ScenarioError("description", f"must be a string ({where})")
            continue
        if sec not in _SECTIONS:
            raise ScenarioError(sec, f"unknown section [{sec}] ({where}); known: {', '.join(_SECTIONS)}")
        if not isinstance(table, Mapping):
            raise ScenarioError(sec, f"must be a table [{sec}] ({where})")
        for key, value in table.items():
            if isinstance(value, Mapping):
                raise ScenarioError(f"{sec}.{key}", f"nested tables are not allowed ({where})")
            flat[f"{sec}.{key}"] = value
    return flat


def _stem(name: str) -> str:
    for suf in _UNIT_SUFFIXES:
        if name.endswith(suf):
            return name[: -len(suf)]
    return name


def _canonical(key: str, value: Any, fields_by_key: dict[str, dataclasses.Field]) -> tuple[str, Any]:
    """Map a written key to its canonical key; converts degree keys to radians."""
    if key in fields_by_key:
        return key, value
    for deg, rad in (("_deg_s", "_rad_s"), ("_deg", "_rad")):
        if key.endswith(deg):
            rkey = key[: -len(deg)] + rad
            if rkey in fields_by_key:
                if isinstance(value, bool) or not isinstance(value, (int, float)):
                    raise ScenarioError(key, f"must be a number (degrees), got {type(value).__name__}")
                return rkey, math.radians(float(value))
    sec, _, name = key.partition(".")
    if sec not in _SECTIONS:
        raise ScenarioError(key, f"unknown section '{sec}'; known: {', '.join(_SECTIONS)}")
    for known in fields_by_key:
        ksec, _, kname = known.partition(".")
        stem = _stem(kname)
        if ksec == sec and stem != kname and name.startswith(stem + "_"):
            raise ScenarioError(key, f"wrong unit: write {known} (unit {kname[len(stem) + 1:]})")
    raise ScenarioError(key, "unknown key")


def _check_value(key: str, f: dataclasses.Field, value: Any) -> Any:
    t = f.metadata.get("type", "float")
    check = f.metadata.get("check", "finite")
    if t == "outline":
        try:
            return validate_outline(value)
        except ValueError as exc:
            raise ScenarioError(key, str(exc)) from None
    if t == "bool":
        if not isinstance(value, bool):
            raise ScenarioError(key, f"must be true or false, got {type(value).__name__} {value!r}")
        return value
    if t == "str":
        if not isinstance(value, str):
            raise ScenarioError(key, f"must be a string, got {type(value).__name__}")
        if check == "enum" and value not in f.metadata["values"]:
            raise ScenarioError(key, f"must be one of {', '.join(f.metadata['values'])}, got {value!r}")
        return value
    if t == "int":
        if isinstance(value, bool) or not isinstance(value, int):
            raise ScenarioError(key, f"must be an integer, got {type(value).__name__} {value!r}")
        v: Any = int(value)
    else:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ScenarioError(key, f"must be a number, got {type(value).__name__} {value!r}")
        v = float(value)
        if not math.isfinite(v):
            raise ScenarioError(key, f"must be finite, got {v}")
    if check == "positive" and not v > 0:
        raise ScenarioError(key, f"must be > 0, got {v}")
    if check == "nonnegative" and not v >= 0:
        raise ScenarioError(key, f"must be >= 0, got {v}")
    if check == "prob" and not 0.0 <= v <= 1.0:
        raise ScenarioError(key, f"must be a probability in [0, 1], got {v}")
    return v


def pose_problem(tank: TankParams, sonar: SonarParams, X_m: float, Y_m: float,
                 psi_rad: float) -> tuple[str, str, str] | None:
    """Why a pose does not fit in the tank, or None when it fits.

    The centre of mass and the sonar head (at ``h(psi) (x_s, y_s)``, eq 19)
    must both be at least ``tank.wall_clearance_m`` inside the walls and
    outside the cylinder.

    Returns
    -------
    (wall_key, axis, reason) or None
        ``wall_key`` the tank key violated, ``axis`` 'X' or 'Y'.
    """
    c, s = math.cos(psi_rad), math.sin(psi_rad)
    head = (X_m + c * sonar.x_s_m - s * sonar.y_s_m, Y_m + s * sonar.x_s_m + c * sonar.y_s_m)
    g = tank.wall_clearance_m
    for what, (x, y) in (("centre of mass", (X_m, Y_m)), ("sonar head", head)):
        if x < tank.x_min_m + g:
            return ("tank.x_min_m", "X", f"{what} at X={x:.3f} m is not {g} m inside the west wall X={tank.x_min_m}")
        if x > tank.x_max_m - g:
            return ("tank.x_max_m", "X", f"{what} at X={x:.3f} m is not {g} m inside the east wall X={tank.x_max_m}")
        if y < tank.y_min_m + g:
            return ("tank.y_min_m", "Y", f"{what} at Y={y:.3f} m is not {g} m inside the south wall Y={tank.y_min_m}")
        if y > tank.y_max_m - g:
            return ("tank.y_max_m", "Y", f"{what} at Y={y:.3f} m is not {g} m inside the north wall Y={tank.y_max_m}")
        if math.hypot(x, y) <= tank.cylinder_radius_m:
            return ("tank.cylinder_radius_m", "X", f"{what} at ({x:.3f}, {y:.3f}) m is inside the cylinder")
    return None


def _cross_check(sc: Scenario) -> None:
    t = sc.tank
    r = t.cylinder_radius_m
    for key, ok in (("tank.x_min_m", t.x_min_m < -r), ("tank.x_max_m", t.x_max_m > r),
                    ("tank.y_min_m", t.y_min_m < -r), ("tank.y_max_m", t.y_max_m > r)):
        if not ok:
            raise ScenarioError(key, f"the cylinder (radius {r} m at the nav origin) is outside the tank walls "
                                     f"{t.bounds}")
    st = sc.start
    prob = pose_problem(t, sc.sonar, st.X_m, st.Y_m, st.psi_rad)
    if prob:
        wall, axis, why = prob
        raise ScenarioError(f"start.{axis}_m", f"start pose outside: {why} ({wall})")
    if st.depth_m > t.depth_m:
        raise ScenarioError("start.depth_m", f"{st.depth_m} m is below the tank bottom tank.depth_m={t.depth_m}")
    for i, (X, Y, psi) in enumerate(TABLE1_POSES, start=1):
        prob = pose_problem(t, sc.sonar, X, Y, psi)
        if prob:
            wall, _axis, why = prob
            raise ScenarioError(wall, f"Table 1 pose {i} (X={X}, Y={Y}, psi={psi}) does not fit: {why} "
                                      f"(sonar.x_s_m={sc.sonar.x_s_m}, sonar.y_s_m={sc.sonar.y_s_m})")
    outline = sc.hull.outline_m
    if outline:
        for what, (X, Y, psi) in [("start pose", (st.X_m, st.Y_m, st.psi_rad))] + \
                [(f"Table 1 pose {i}", p) for i, p in enumerate(TABLE1_POSES, start=1)]:
            why = hull_fits(X, Y, psi, outline, t.bounds, r)
            if why:
                raise ScenarioError("hull.outline_m", f"{what} (X={X}, Y={Y}, psi={psi}) does not fit: {why}")
    so = sc.sonar
    n_steps = 2.0 * math.pi / so.min_step_rad
    if abs(n_steps - round(n_steps)) > 1e-6 or round(n_steps) < 2:
        raise ScenarioError("sonar.min_step_rad", f"{so.min_step_rad} rad does not divide a revolution into whole steps")
    if so.beam_width_rad >= math.pi / 2:
        raise ScenarioError("sonar.beam_width_rad", f"must be below pi/2 rad, got {so.beam_width_rad}")
    if so.fail_mode != "none" and so.fail_at_s >= sc.run.max_sim_time_s:
        raise ScenarioError("sonar.fail_at_s", f"{so.fail_at_s} s is after run.max_sim_time_s")
    if so.dropout_prob + so.false_range_prob > 1.0:
        raise ScenarioError("sonar.false_range_prob", "dropout_prob + false_range_prob must not exceed 1")
    # RK4 stability of the shaft lag: the linearised rate 2 a v_max times the
    # sub-step must stay well inside RK4's stability interval (|z| < 2.78).
    if sc.thrusters.lag:
        h = sc.run.dt_s / sc.integrator.substeps
        a_screw = sc.thrusters.lateral_lag_a if sc.thrusters.shrouded else sc.thrusters.screw_lag_a
        for key, a in (("thrusters.screw_lag_a", a_screw), ("thrusters.lateral_lag_a", sc.thrusters.lateral_lag_a),
                       ("thrusters.vertical_lag_a", sc.thrusters.vertical_lag_a)):
            z = 2.0 * a * sc.plant.v_max_V * h
            if z > _RK4_STABLE_Z:
                raise ScenarioError("integrator.substeps",
                                    f"sub-step {h} s too long for {key}={a}: 2 a v_max h = {z:.2f} > "
                                    f"{_RK4_STABLE_Z}; raise integrator.substeps")


#: Largest |h * rate| accepted for the thruster lag under RK4 (stability limit 2.785).
_RK4_STABLE_Z = 2.5


def _resolve_path(name_or_path: str | os.PathLike) -> Path:
    p = Path(name_or_path)
    if p.suffix == ".toml" or os.sep in str(name_or_path) or p.exists():
        if not p.exists():
            raise ScenarioError("", f"scenario file not found: {p}")
        return p
    name = str(name_or_path)
    if not name.replace("_", "").replace("-", "").isalnum():
        raise ScenarioError("", f"bad scenario name {name!r}")
    q = SCENARIO_DIR / f"{name}.toml"
    if not q.exists():
        raise ScenarioError("", f"unknown scenario {name!r}; known: {', '.join(scenario_names())}")
    return q


def load_scenario(name_or_path: str | os.PathLike = "paper_tank",
                  overrides: Mapping[str, Any] | None = None,
                  vehicle: Mapping[str, Any] | None = None) -> Scenario:
    """Load, validate and resolve a scenario.

    Parameters
    ----------
    name_or_path : str or path-like
        A name resolving to ``sim/scenarios/NAME.toml``, or a TOML path.
    overrides : mapping, optional
        Dotted keys such as ``{'sonar.range_noise_m': 0.05}``, validated like
        the file's keys and applied on top of it.
    vehicle : mapping, optional
        Parsed vehicle file; default config/vehicle.toml.

    Returns
    -------
    Scenario

    Raises
    ------
    ScenarioError
        Naming the key that was wrong.
    """
    path = _resolve_path(name_or_path)
    try:
        with open(path, "rb") as fh:
            doc = tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError("", f"{path}: not valid TOML: {exc}") from None
    flat = _flatten(doc, str(path))
    if overrides is not None:
        if not isinstance(overrides, Mapping):
            raise ScenarioError("", "overrides must be a mapping of dotted keys")
        for k, v in overrides.items():
            if not isinstance(k, str) or "." not in k:
                raise ScenarioError(str(k), "override keys must be dotted 'section.key' strings")
            flat[k] = v
    return _build(path, doc.get("description", ""), flat, vehicle)


def _build(path: Path, description: str, flat: dict[str, Any], vehicle: Mapping[str, Any] | None) -> Scenario:
    fields_by_key = {f"{sec}.{f.name}": f for sec, cls in _SECTIONS.items() for f in dataclasses.fields(cls)}
    values: dict[str, Any] = {}
    written: dict[str, str] = {}
    for key, value in flat.items():
        ckey, cval = _canonical(key, value, fields_by_key)
        if ckey in written and written[ckey] != key:
            raise ScenarioError(key, f"given twice (also as {written[ckey]})")
        written[ckey] = key
        values[ckey] = _check_value(key, fields_by_key[ckey], cval)
    vdoc = dict(vehicle) if vehicle is not None else load_vehicle_toml()
    plant_default = plant_from_vehicle(vdoc)
    mount = mount_from_vehicle(vdoc)
    sections: dict[str, Any] = {}
    for sec, cls in _SECTIONS.items():
        kw = {f.name: values[f"{sec}.{f.name}"] for f in dataclasses.fields(cls) if f"{sec}.{f.name}" in values}
        if cls is PlantParams:
            sections[sec] = dataclasses.replace(plant_default, **kw)
        elif cls is SonarParams:
            kw.setdefault("x_s_m", mount.x_s_m)
            kw.setdefault("y_s_m", mount.y_s_m)
            sections[sec] = cls(**kw)
        else:
            sections[sec] = cls(**kw)
    sc = Scenario(name=path.stem, source=str(path), description=description, **sections,
                  explicit=tuple(sorted(values)))
    _cross_check(sc)
    return sc


def parse_overrides(items) -> dict[str, Any]:
    """Scenario overrides as given on a command line (``--set KEY=VALUE``,
    ``make mission SET=...``) -> the mapping `load_scenario` takes.

    ``['sonar.range_noise_m=0.05', 'tank.contacts=allowed']`` ->
    ``{'sonar.range_noise_m': 0.05, 'tank.contacts': 'allowed'}``: each value
    is read as TOML (numbers, ``inf``, ``true``/``false``, quoted strings), a
    bare word is a string (`common.config.parse_assignment`). The keys are
    checked by `load_scenario`, not here.

    Raises
    ------
    ScenarioError
        An item that is not ``KEY=VALUE`` (the message names it).
    """
    from common.config import parse_assignment
    out: dict[str, Any] = {}
    for item in items:
        try:
            key, value = parse_assignment(item, flag="--set")
        except SystemExit as exc:
            raise ScenarioError("", str(exc)) from None
        out[key] = value
    return out
