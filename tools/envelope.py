"""``make envelope``: how well the vehicle reaches and holds poses users write.

The benchmark draws ``n`` single-pose missions from a seed over the feasible
envelope of the tank (`EnvelopeLimits`), writes each as a mission file in the
mission language, runs them on the campaign pool (`run.batch.run_many`)
on each scenario asked for, and reports, per scenario:

- the success rate (a run succeeds when its mission succeeded and nothing
  touched a wall or the cylinder);
- the true pose error when the pose phase ended (``completion error``);
- the largest true position error during the station that follows
  (``station error``: the vehicle keeps station on the same pose for
  `EnvelopeSpec.station_s` seconds after eq 27 said reached);
- contacts (runs with any), from ``summary.json`` ``contacts`` when the
  world reports them, else from the true track in ``telemetry.csv``
  (`track_contacts`);
- the largest gap between fixes;
- the poses refused for the scenario's hull outline (``refused: hull
  limit``: the run's hull preflight, run/preflight.py, refuses a pose at
  which the outline would come closer than ``hull_clearance_m`` to a wall
  or the cylinder), apart from the failures and out of the success rate:
  they are the envelope's limit for that hull (no scenario without an
  outline has any);

with a map of the tank that shows every pose coloured by its result
(``map_<scenario>.png``), ``report.md`` and ``report.json`` in the output
folder (default ``runs/envelope/``).

Each mission is: dive to `EnvelopeSpec.depth_m`, sweep until the cylinder is
found, the pose (eq 27 decides when it is reached), a station on the same
pose, surface. Losing the target, a timeout or a fault on the way aborts the
mission: the benchmark counts what a user would get from the plainest
mission, with no recovery path to hide a loss.

``--poses K`` (K > 1) makes each mission a tour instead: K poses drawn the
same way, visited in the order drawn (so in any order, with transits of any
length and turn between them), each reached and held for the station time,
with the same abort-on-anything rule (`tour_text`). The errors are then
pooled over every pose reached, and a mission succeeds only when all its
poses did.

The benchmark's own seed (`DEFAULT_SEED`) is not one to tune on: tune with
another ``--seed`` and confirm with the default.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import shutil
import statistics
import sys

import numpy as np

from common.angles import wrap_pi
from run.supervisor import ROOT

#: Default output folder.
ENVELOPE_ROOT = os.path.join(ROOT, "runs", "envelope")
#: The benchmark's own seed of the pose draws (tune on other seeds).
DEFAULT_SEED = 2026
#: Default missions per scenario (at least 200, so that 95 % means something).
DEFAULT_N = 200
#: Default scenarios.
DEFAULT_SCENARIOS = ("paper_tank", "noisy_sonar")
#: A position within this of the world's contact clearance counts as touching, m
#: (the world's bumper puts the body exactly on the clearance; the track is
#: written with 17 significant digits).
CONTACT_EPS_M = 1e-6
#: ``refusal`` of a run refused for the scenario's hull outline (run.supervisor.HullRefused).
HULL_LIMIT = "hull limit"


@dataclasses.dataclass(frozen=True)
class EnvelopeLimits:
    """Where a pose may be put (the feasible envelope of the tank).

    Attributes
    ----------
    d_min_m : float
        Least distance from the centre of mass to the cylinder's centre, m.
        Default 1.2 m.
    d_max_m : float
        Largest distance from the centre of mass to the cylinder's centre,
        m. Default inf (the walls bound it).
    com_wall_m : float
        Least distance from the centre of mass to every wall, m. Default
        0.35 m.
    head_wall_m : float
        Least distance from the sonar head to every wall, m. Default 0.10 m:
        the world's contact clearance is 0.05 m (a head closer than that
        touches by definition), and a pose must leave room for the few
        centimetres of a settling vehicle.
    """

    d_min_m: float = 1.2
    d_max_m: float = math.inf
    com_wall_m: float = 0.35
    head_wall_m: float = 0.10

    def contains(self, X: float, Y: float, psi: float, bounds, x_s_m: float, y_s_m: float = 0.0) -> bool:
        """Whether the pose (X, Y, psi) (m, m, rad) lies in the envelope.

        ``bounds``: the walls (x_min, x_max, y_min, y_max), m, in the nav
        frame (cylinder at the origin); ``x_s_m, y_s_m``: the sonar head in
        body coordinates, m.
        """
        x0, x1, y0, y1 = bounds
        d = math.hypot(X, Y)
        if d < self.d_min_m or d > self.d_max_m:
            return False
        g = self.com_wall_m
        if not (x0 + g <= X <= x1 - g and y0 + g <= Y <= y1 - g):
            return False
        c, s = math.cos(psi), math.sin(psi)
        hx, hy = X + c * x_s_m - s * y_s_m, Y + s * x_s_m + c * y_s_m
        g = self.head_wall_m
        return x0 + g <= hx <= x1 - g and y0 + g <= hy <= y1 - g


@dataclasses.dataclass(frozen=True)
class EnvelopeSpec:
    """One envelope benchmark.

    Attributes
    ----------
    n : int
        Missions per scenario.
    seed : int
        Seed of the pose draws; run i gets world seed ``seed + i``.
    scenarios : tuple of str
        Scenario names (sim/scenarios) or paths.
    limits : EnvelopeLimits
    station_s : float
        Station on the pose after it is reached, s. Default 20 s.
    depth_m : float
        Dive depth, m. Default 0.4 m (the paper's).
    pose_time_limit_s, pose_no_progress_s : float
        The pose phase's time_limit and no_progress options, s. Defaults
        300 s and 120 s (as five_pose).
    poses : int
        Poses per mission. Default 1: the benchmark's single-pose missions.
        With more, each mission is a tour: the poses are visited in the order
        they were drawn (so in any order), each reached (eq 27) and then held
        for ``station_s``, with no recovery path between them
        (`tour_text`); the errors are pooled over every pose of every tour.
    overrides : tuple of str
        Scenario keys set for every run (``key=value``).
    tactical : dict
        TacticalParams fields set for every run.
    execution : dict
        ExecutionParams fields set for every run.
    """

    n: int = DEFAULT_N
    seed: int = DEFAULT_SEED
    scenarios: tuple = DEFAULT_SCENARIOS
    limits: EnvelopeLimits = EnvelopeLimits()
    station_s: float = 20.0
    depth_m: float = 0.4
    pose_time_limit_s: float = 300.0
    pose_no_progress_s: float = 120.0
    poses: int = 1
    overrides: tuple = ()
    tactical: dict = dataclasses.field(default_factory=dict)
    execution: dict = dataclasses.field(default_factory=dict)


def draw_poses(n: int, seed: int, limits: EnvelopeLimits, bounds, x_s_m: float,
               y_s_m: float = 0.0) -> list[tuple[float, float, float]]:
    """``n`` poses drawn uniformly over the envelope (rejection sampling).

    Positions are uniform over the tank's area inside the limits and the
    heading is uniform over (-pi, pi]; a draw outside `EnvelopeLimits` is
    drawn again. Rounded to millimetres and tenths of a degree, as a user
    would write them. Same arguments, same poses.

    Returns
    -------
    list of (X_m, Y_m, psi_rad)
    """
    if n < 0:
        raise ValueError(f"n must be >= 0, got {n}")
    rng = np.random.default_rng(seed)
    x0, x1, y0, y1 = bounds
    g = limits.com_wall_m
    out = []
    tries = 0
    while len(out) < n:
        tries += 1
        if tries > 1000 * (n + 1):
            raise ValueError("the envelope is empty or nearly so: no pose satisfies the limits")
        X = round(float(rng.uniform(x0 + g, x1 - g)), 3)
        Y = round(float(rng.uniform(y0 + g, y1 - g)), 3)
        psi_deg = round(float(rng.uniform(-180.0, 180.0)), 1)
        psi = math.radians(psi_deg)
        if limits.contains(X, Y, psi, bounds, x_s_m, y_s_m):
            out.append((X, Y, psi))
    return out


def mission_text(name: str, pose: tuple[float, float, float], spec: EnvelopeSpec) -> str:
    """The mission file of one envelope case, in the mission language."""
    X, Y, psi = pose
    deg = round(math.degrees(psi), 1)
    st = spec.station_s
    return f"""% Envelope case {name}: generated by tools/envelope.py (seed {spec.seed}).
% Dive, find the cylinder, reach the pose (eq 27), keep station on it for
% {st:g} s, surface. Any loss, timeout or fault aborts: no recovery path.
mission({name}, [budget({spec.pose_time_limit_s + st + 400:g}),
                 description("envelope pose ({X}, {Y}, {deg} deg)")]).
initial(dive).
phase(dive,    dive({spec.depth_m}), [time_limit(60)],
      [reached -> search, timeout -> abort, fault -> abort]).
phase(search,  sweep, [time_limit(120)],
      [target_found -> pose, timeout -> abort, fault -> abort]).
phase(pose,    pose({X}, {Y}, deg({deg})),
      [time_limit({spec.pose_time_limit_s:g}), no_progress({spec.pose_no_progress_s:g})],
      [reached -> station, target_lost -> abort, timeout -> abort,
       no_progress -> abort, fault -> abort]).
phase(station, station({X}, {Y}, deg({deg}), {st:g}), [time_limit({st + 60:g})],
      [reached -> finish, target_lost -> abort, timeout -> abort, fault -> abort]).
phase(finish,  surface, [time_limit(60)],
      [reached -> success, timeout -> failure, fault -> failure]).
phase(abort,   surface, [time_limit(60)],
      [reached -> failure, timeout -> failure, fault -> failure]).
"""


def tour_text(name: str, poses: list, spec: EnvelopeSpec) -> str:
    """The mission file of one tour: several poses in the order given.

    Dive, sweep, then for pose k (1-based) a phase ``pose<k>`` (eq 27 decides
    when it is reached) and a phase ``station<k>`` on the same pose for
    ``spec.station_s``; after the last station, surface. As in
    `mission_text`, any loss, timeout or fault aborts.
    """
    if len(poses) < 2:
        raise ValueError(f"a tour needs at least 2 poses, got {len(poses)}")
    st = spec.station_s
    budget = len(poses) * (spec.pose_time_limit_s + st) + 400
    lines = [f"% Envelope tour {name}: generated by tools/envelope.py (seed {spec.seed}).",
             f"% Dive, find the cylinder, then {len(poses)} poses in the order drawn: each reached",
             f"% (eq 27) and held for {st:g} s; surface. Any loss, timeout or fault aborts.",
             f"mission({name}, [budget({budget:g}),",
             f"                 description(\"envelope tour of {len(poses)} poses\")]).",
             "initial(dive).",
             f"phase(dive,    dive({spec.depth_m}), [time_limit(60)],",
             "      [reached -> search, timeout -> abort, fault -> abort]).",
             "phase(search,  sweep, [time_limit(120)],",
             "      [target_found -> pose1, timeout -> abort, fault -> abort])."]
    for k, (X, Y, psi) in enumerate(poses, start=1):
        deg = round(math.degrees(psi), 1)
        nxt = f"pose{k + 1}" if k < len(poses) else "finish"
        lines += [f"phase(pose{k}, pose({X}, {Y}, deg({deg})),",
                  f"      [time_limit({spec.pose_time_limit_s:g}), no_progress({spec.pose_no_progress_s:g})],",
                  f"      [reached -> station{k}, target_lost -> abort, timeout -> abort,",
                  "       no_progress -> abort, fault -> abort]).",
                  f"phase(station{k}, station({X}, {Y}, deg({deg}), {st:g}), [time_limit({st + 60:g})],",
                  f"      [reached -> {nxt}, target_lost -> abort, timeout -> abort, fault -> abort])."]
    lines += ["phase(finish,  surface, [time_limit(60)],",
              "      [reached -> success, timeout -> failure, fault -> failure]).",
              "phase(abort,   surface, [time_limit(60)],",
              "      [reached -> failure, timeout -> failure, fault -> failure])."]
    return "\n".join(lines) + "\n"


def phase_names(k: int, n_poses: int) -> tuple[str, str]:
    """(pose phase, station phase) of the k-th pose (0-based) of a mission of ``n_poses``."""
    return ("pose", "station") if n_poses == 1 else (f"pose{k + 1}", f"station{k + 1}")


# ------------------------------------------------------------------ metrics
def track_contacts(telemetry: list[dict], bounds, wall_clearance_m: float, r_cyl_m: float,
                   x_s_m: float, y_s_m: float = 0.0) -> list[dict]:
    """Contacts seen in the true track (one per onset), for worlds that do not report them.

    A tick is in contact when the centre of mass or the sonar head is within
    ``wall_clearance_m`` (+ `CONTACT_EPS_M`) of a wall, where the world's
    bumper holds it, or inside the cylinder.

    Returns
    -------
    list of dict
        ``{"t", "body", "obstacle"}`` at each onset.
    """
    x0, x1, y0, y1 = bounds
    g = wall_clearance_m + CONTACT_EPS_M
    out = []
    was = set()
    for row in telemetry:
        X, Y, psi = row["X"], row["Y"], row["psi"]
        c, s = math.cos(psi), math.sin(psi)
        now = set()
        for body, (px, py) in (("com", (X, Y)), ("head", (X + c * x_s_m - s * y_s_m, Y + s * x_s_m + c * y_s_m))):
            for obstacle, hit in (("west wall", px <= x0 + g), ("east wall", px >= x1 - g),
                                  ("south wall", py <= y0 + g), ("north wall", py >= y1 - g),
                                  ("cylinder", math.hypot(px, py) <= r_cyl_m)):
                if hit:
                    now.add((body, obstacle))
        for key in sorted(now - was):
            out.append({"t": row["t"], "body": key[0], "obstacle": key[1]})
        was = now
    return out


def case_metrics(run_dir: str, summary: dict | None, pose, scenario, poses=None) -> dict:
    """The envelope figures of one finished run (from its folder).

    ``pose``: the mission's pose (X_m, Y_m, psi_rad); ``poses``: for a tour,
    all of its poses in order (``pose`` is then the first). The mission-level
    ``completion_error_m``, ``station_error_m`` (and ``_rad``) are the first
    pose's; ``per_pose`` has them for every pose (None where not reached),
    and ``reached`` is True when every pose was reached.
    """
    from run.report import read_csv
    telemetry = read_csv(os.path.join(run_dir, "telemetry.csv"))
    poses = list(poses) if poses else [pose]
    per = [{"reached": False, "completion_error_m": None, "completion_error_rad": None,
            "station_error_m": None, "station_error_rad": None} for _ in poses]
    out = {"completion_error_m": None, "completion_error_rad": None, "station_error_m": None,
           "station_error_rad": None, "max_fix_gap_s": None, "contacts": [], "reached": False,
           "trace": []}
    names = [phase_names(k, len(poses)) for k in range(len(poses))]
    if summary:
        out["max_fix_gap_s"] = summary.get("max_fix_gap_s")
        out["trace"] = [f"{p['name']}:{p['outcome']}" for p in summary.get("phases", [])]
        for p in summary.get("phases", []):
            for k, (pose_phase, _) in enumerate(names):
                if p["name"] == pose_phase and p["outcome"] == "reached":
                    per[k]["reached"] = True
                    per[k]["completion_error_m"] = p.get("final_error_m")
                    per[k]["completion_error_rad"] = p.get("final_error_rad")
        if "contacts" in summary:
            out["contacts"] = list(summary["contacts"])
    if not (summary and "contacts" in summary):
        tank = scenario.tank
        out["contacts"] = track_contacts(telemetry, tank.bounds, tank.wall_clearance_m,
                                         tank.cylinder_radius_m, scenario.sonar.x_s_m, scenario.sonar.y_s_m)
    for k, ((X, Y, psi), (_, station_phase)) in enumerate(zip(poses, names)):
        st = [r for r in telemetry if r["phase"] == station_phase]
        if st:
            per[k]["station_error_m"] = max(math.hypot(r["X"] - X, r["Y"] - Y) for r in st)
            per[k]["station_error_rad"] = max(abs(wrap_pi(r["psi"] - psi)) for r in st)
    for key in ("completion_error_m", "completion_error_rad", "station_error_m", "station_error_rad"):
        out[key] = per[0][key]
    out["reached"] = all(p["reached"] for p in per)
    if len(poses) > 1:
        out["per_pose"] = per
    return out


def _dist(vals) -> dict:
    vals = [v for v in vals if v is not None]
    if not vals:
        return {"n": 0}
    q = np.percentile(vals, [50, 95])
    return {"n": len(vals), "median": float(q[0]), "p95": float(q[1]), "max": float(max(vals)),
            "mean": statistics.fmean(vals)}


# ------------------------------------------------------------------ running
def plan(spec: EnvelopeSpec, scenario_name: str):
    """(cases, scenario): the cases of one scenario, each a dict with id, pose, spec, mission text."""
    from sim.scenario import load_scenario
    from sim.scenario import parse_overrides
    scenario = load_scenario(scenario_name, overrides=parse_overrides(list(spec.overrides)))
    if spec.poses < 1:
        raise ValueError(f"poses per mission must be at least 1, got {spec.poses}")
    k = spec.poses
    poses = draw_poses(spec.n * k, spec.seed, spec.limits, scenario.tank.bounds,
                       scenario.sonar.x_s_m, scenario.sonar.y_s_m)
    cases = []
    for i in range(spec.n):
        group = poses[i * k:(i + 1) * k]
        if k == 1:
            cid = f"env_{i:03d}"
            cases.append({"id": cid, "pose": group[0], "text": mission_text(cid, group[0], spec),
                          "seed": spec.seed + i})
        else:
            cid = f"tour_{i:03d}"
            cases.append({"id": cid, "pose": group[0], "poses": group,
                          "text": tour_text(cid, group, spec), "seed": spec.seed + i})
    return cases, scenario


def run_envelope(spec: EnvelopeSpec, out: str = ENVELOPE_ROOT, workers: int | None = None,
                 progress=None, engine: str | None = None) -> dict:
    """Run the benchmark; write the report into ``out``; return the report dict.

    ``engine``: `run.spec.ENGINES`; default `run.batch.BATCH_ENGINE`
    (the same logs either way, docs/ENGINES.md)."""
    from run.batch import BATCH_ENGINE, case, run_many
    engine = engine or BATCH_ENGINE
    os.makedirs(out, exist_ok=True)
    report = {"engine": engine, "seed": spec.seed, "n": spec.n, "poses": spec.poses,
              "limits": dataclasses.asdict(spec.limits),
              "station_s": spec.station_s, "overrides": list(spec.overrides), "tactical": spec.tactical,
              "execution": spec.execution,
              "scenarios": {}}
    for scenario_name in spec.scenarios:
        name = os.path.splitext(os.path.basename(scenario_name))[0]
        folder = os.path.join(out, name)
        if os.path.isdir(folder):
            shutil.rmtree(folder)
        os.makedirs(os.path.join(folder, "missions"))
        cases, scenario = plan(spec, scenario_name)
        specs = []
        for c in cases:
            path = os.path.join(folder, "missions", f"{c['id']}.pl")
            with open(path, "w", encoding="utf-8") as fh:
                fh.write(c["text"])
            s = {"mission": path, "scenario": scenario_name, "seed": c["seed"],
                 "overrides": list(spec.overrides)}
            if spec.tactical:
                s["tactical"] = dict(spec.tactical)
            if spec.execution:
                s["execution"] = dict(spec.execution)
            specs.append(case(s, os.path.join(folder, "runs", c["id"]), engine=engine))

        def done(i, result, _n=len(cases), _name=name):
            if progress:
                progress(f"{_name}: {i + 1}/{_n} {cases[i]['id']} {result['outcome']}")
        results = run_many(specs, workers=workers, on_result=done)
        rows = []
        for c, r in zip(cases, results):
            hull = r["outcome"] == "refused" and r.get("refusal") == HULL_LIMIT
            if hull:                                # refused before anything moved: no logs
                m = {"completion_error_m": None, "completion_error_rad": None, "station_error_m": None,
                     "station_error_rad": None, "max_fix_gap_s": None, "contacts": [], "reached": False,
                     "trace": []}
            else:
                m = case_metrics(r["run_dir"], r.get("summary"), c["pose"], scenario, c.get("poses"))
            ok = r["outcome"] == "success" and not m["contacts"]
            if "poses" in c:
                m["poses"] = [list(p) for p in c["poses"]]
            rows.append({"id": c["id"], "pose": list(c["pose"]), "seed": c["seed"], "outcome": r["outcome"],
                         "cause": r.get("cause", ""), "success": ok, "hull_refused": hull,
                         "run_dir": r["run_dir"], "command": r.get("command", ""), **m})
        report["scenarios"][name] = summarise(rows)
        report["scenarios"][name]["cases"] = rows
        draw_map(rows, scenario, os.path.join(out, f"map_{name}.png"), f"{name}, seed {spec.seed}")
    with open(os.path.join(out, "report.json"), "w", encoding="utf-8") as fh:
        json.dump(report, fh, indent=2)
    write_markdown(report, os.path.join(out, "report.md"))
    return report


def summarise(rows: list[dict]) -> dict:
    """Success rate and the distributions over the cases of one scenario.

    A case refused for the scenario's hull outline (``hull_refused``: the
    run's hull preflight, run/preflight.py) is the envelope's limit for
    that hull, not a failure: it is counted as ``refused_hull_limit`` and
    left out of ``attempted`` and of the success rate
    (``successes / attempted``).  Any other refusal is a failure.

    A tour's rows (``per_pose``) give one completion and one station error
    per pose reached: the distributions pool them over every pose of every
    tour, and ``poses_reached`` counts them.
    """
    n = len(rows)
    ok = [r for r in rows if r["success"]]
    refused = sum(1 for r in rows if r.get("hull_refused"))
    tried = n - refused
    return {
        "runs": n, "refused_hull_limit": refused, "attempted": tried, "successes": len(ok),
        "success_rate": len(ok) / tried if tried else None,
        "runs_with_contact": sum(1 for r in rows if r["contacts"]),
        "reached": sum(1 for r in rows if r["reached"]),
        "poses_reached": len(_pose_values(rows, "completion_error_m")),
        "completion_error_m": _dist(_pose_values(rows, "completion_error_m")),
        "station_error_m": _dist(_pose_values(rows, "station_error_m")),
        "max_fix_gap_s": _dist([r["max_fix_gap_s"] for r in rows]),
        "causes": _count(r["cause"] or ("contact" if r["contacts"] else "?")
                         for r in rows if not r["success"] and not r.get("hull_refused")),
    }


def _pose_values(rows: list[dict], key: str) -> list:
    """``key`` of every pose reached: one per single-pose row, one per pose of a tour."""
    out = []
    for r in rows:
        if "per_pose" in r:
            out += [p[key] for p in r["per_pose"] if p["reached"]]
        elif r["reached"]:
            out.append(r[key])
    return out


def _count(items) -> dict:
    out: dict = {}
    for k in items:
        out[k] = out.get(k, 0) + 1
    return dict(sorted(out.items(), key=lambda kv: -kv[1]))


def draw_map(rows: list[dict], scenario, path: str, title: str) -> None:
    """The tank with every pose as an arrow, coloured by its result."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    x0, x1, y0, y1 = scenario.tank.bounds
    r_cyl = scenario.tank.cylinder_radius_m
    fig, ax = plt.subplots(figsize=(7, 7))
    # nav frame X north (up), Y east (right), as the paper's Figure 8
    ax.plot([y0, y1, y1, y0, y0], [x0, x0, x1, x1, x0], "k-", lw=2)
    ax.add_patch(plt.Circle((0, 0), r_cyl, color="0.4"))
    colours = {"success": "tab:green", "contact": "tab:orange", "failure": "tab:red", "refused": "tab:purple"}
    seen = set()
    leg_label = "tour order (straight: not the path flown)"
    for r in rows:
        kind = "success" if r["success"] else ("refused" if r.get("hull_refused") else
                                                ("contact" if r["contacts"] else "failure"))
        label = None if kind in seen else {"success": "success", "contact": "contact (mission may have succeeded)",
                                           "failure": "failure", "refused": "refused: hull limit"}[kind]
        seen.add(kind)
        poses = r.get("poses") or [r["pose"]]
        if len(poses) > 1:                          # a tour: its legs, in order, thin
            ax.plot([p[1] for p in poses], [p[0] for p in poses], "-", color=colours[kind], lw=0.6, alpha=0.5,
                    label=leg_label)
            leg_label = None
        for X, Y, psi in poses:
            ax.plot(Y, X, "o", color=colours[kind], ms=4, label=label)
            label = None
            ax.arrow(Y, X, 0.18 * math.sin(psi), 0.18 * math.cos(psi), color=colours[kind], width=0.004,
                     head_width=0.05, length_includes_head=True)
    ax.set_xlabel("Y (m, east)")
    ax.set_ylabel("X (m, north)")
    ax.set_aspect("equal")
    ax.set_xlim(y0 - 0.2, y1 + 0.2)
    ax.set_ylim(x0 - 0.2, x1 + 0.2)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper right", fontsize=8)
    n = len(rows)
    ok = sum(1 for r in rows if r["success"])
    refused = sum(1 for r in rows if r.get("hull_refused"))
    ax.set_title(f"Envelope {title}: {ok}/{n - refused} succeeded"
                 + (f", {refused} refused: hull limit" if refused else ""))
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def _cm(d: dict, k: str) -> str:
    return f"{100 * d[k]:.1f}" if d.get("n") else "-"


def write_markdown(report: dict, path: str) -> None:
    lim = report["limits"]
    k = report.get("poses", 1)
    what = ("single-pose missions" if k == 1 else
            f"tours of {k} poses each (visited in the order drawn, each reached and held; errors pooled "
            f"over every pose)")
    md = ["# Envelope benchmark\n",
          f"{report['n']} {what} per scenario, poses drawn with seed {report['seed']} "
          f"over the envelope: centre of mass at least {lim['d_min_m']} m from the cylinder's centre and "
          f"{lim['com_wall_m']} m inside every wall, sonar head at least {lim['head_wall_m']} m inside, "
          f"any heading. Each mission: dive, sweep, "
          + ("the pose" if k == 1 else "each pose in turn") +
          f" (eq 27), a {report['station_s']:g} s station "
          "on it, surface; any loss, timeout or fault aborts. Success: the mission succeeded and nothing "
          "touched a wall or the cylinder. With a hull outline in the scenario, a pose at which the outline "
          "would come closer than the hull limit to a wall or the cylinder is refused before anything moves "
          "(run/preflight.py): it is the envelope's limit for that hull, counted as refused: hull limit and "
          "left out of the success rate.\n",
          "| scenario | success | refused: hull limit | runs with contact | completion error median / max (cm) | "
          "station error p95 / max (cm) | largest fix gap median / max (s) |",
          "|---|---|---|---|---|---|---|"]
    for name, s in report["scenarios"].items():
        ce, se, fg = s["completion_error_m"], s["station_error_m"], s["max_fix_gap_s"]
        tried = s.get("attempted", s["runs"])
        md.append(f"| {name} | {s['successes']}/{tried} ({100 * (s['success_rate'] or 0):.1f} %) | "
                  f"{s.get('refused_hull_limit', 0)} | "
                  f"{s['runs_with_contact']} | {_cm(ce, 'median')} / {_cm(ce, 'max')} | "
                  f"{_cm(se, 'p95')} / {_cm(se, 'max')} | "
                  f"{fg.get('median', 0):.1f} / {fg.get('max', 0):.1f} |")
    for name, s in report["scenarios"].items():
        md.append(f"\n## {name}\n")
        md.append(f"![map](map_{name}.png)\n")
        if s["causes"]:
            md.append("Causes of failure: " + ", ".join(f"{k} ({v})" for k, v in s["causes"].items()) + "\n")
        refused = [r for r in s["cases"] if r.get("hull_refused")]
        if refused:
            md.append("Refused: hull limit (the poses this hull cannot hold; the first line of the refusal): "
                      + "; ".join(f"{r['id']} ({r['pose'][0]:.3f}, {r['pose'][1]:.3f}, "
                                  f"{math.degrees(r['pose'][2]):.1f} deg): "
                                  f"{r['cause'].splitlines()[0].split(': ', 1)[-1]}" for r in refused) + "\n")
        bad = [r for r in s["cases"] if not r["success"] and not r.get("hull_refused")]
        if bad:
            md.append("| case | pose (X m, Y m, psi deg) | outcome | cause | contacts | trace |")
            md.append("|---|---|---|---|---|---|")
            for r in bad:
                X, Y, psi = r["pose"]
                contacts = "; ".join(f"{c.get('body')} {c.get('obstacle')} at {c.get('t', 0):.1f} s"
                                     for c in r["contacts"][:3])
                md.append(f"| {r['id']} | {X:.3f}, {Y:.3f}, {math.degrees(psi):.1f} | {r['outcome']} | "
                          f"{r['cause']} | {contacts} | {' '.join(r['trace'])} |")
    with open(path, "w", encoding="utf-8") as fh:
        fh.write("\n".join(md) + "\n")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=DEFAULT_N, help=f"missions per scenario (default {DEFAULT_N})")
    ap.add_argument("--seed", type=int, default=DEFAULT_SEED,
                    help=f"seed of the pose draws (default {DEFAULT_SEED}, the benchmark's own: tune on others)")
    ap.add_argument("--scenario", action="append", default=None,
                    help="scenario name or path (repeatable; default: " + ", ".join(DEFAULT_SCENARIOS) + ")")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="scenario override")
    ap.add_argument("--tactical", action="append", default=[], metavar="NAME=VALUE",
                    help="TacticalParams field for every run (value in JSON)")
    ap.add_argument("--execution", action="append", default=[], metavar="NAME=VALUE",
                    help="ExecutionParams field for every run (value in JSON)")
    ap.add_argument("--workers", type=int, default=None, help="parallel runs (default: one per core)")
    ap.add_argument("--engine", default=None, choices=("services", "inproc"),
                    help="services or inproc (default: inproc, run.batch.BATCH_ENGINE)")
    ap.add_argument("--station-s", type=float, default=20.0, help="station after reaching, s (default 20)")
    ap.add_argument("--poses", type=int, default=1,
                    help="poses per mission (default 1; more: tours visiting them in the order drawn)")
    ap.add_argument("--out", default=ENVELOPE_ROOT, help="output folder (default runs/envelope)")
    args = ap.parse_args(argv)
    if args.n < 1:
        print("envelope: --n must be at least 1", file=sys.stderr)
        return 2
    if args.poses < 1:
        print("envelope: --poses must be at least 1", file=sys.stderr)
        return 2
    tactical = {}
    for item in args.tactical:
        k, sep, v = item.partition("=")
        if not sep:
            print(f"envelope: --tactical {item!r}: expected NAME=VALUE", file=sys.stderr)
            return 2
        tactical[k] = json.loads(v)
    execution = {}
    for item in args.execution:
        k, sep, v = item.partition("=")
        if not sep:
            print(f"envelope: --execution {item!r}: expected NAME=VALUE", file=sys.stderr)
            return 2
        execution[k] = json.loads(v)
    spec = EnvelopeSpec(n=args.n, seed=args.seed, scenarios=tuple(args.scenario or DEFAULT_SCENARIOS),
                        station_s=args.station_s, poses=args.poses, overrides=tuple(args.set), tactical=tactical,
                        execution=execution)
    tty = sys.stdout.isatty()

    def progress(line):
        if tty:
            print("\r" + line[:100].ljust(100), end="", flush=True)
    rep = run_envelope(spec, out=args.out, workers=args.workers, progress=progress, engine=args.engine)
    if tty:
        print()
    with open(os.path.join(args.out, "report.md"), encoding="utf-8") as fh:
        print("".join(fh.readlines()[:4 + 2 + len(rep["scenarios"])]))
    print(f"report: {os.path.join(args.out, 'report.md')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
