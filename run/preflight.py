"""The run's hull preflight: refuse a mission whose held poses the hull cannot fit.

The strategic level validates a mission against what it knows of the tank
(the walls, the cylinder, the sonar head's offset: strategic/mission.pl)
and lists the poses the mission holds, with their lines
(``run.pl --validate-only --info``).  Only the world knows the vehicle's
hull outline (``[hull] outline_m`` of the scenario, sim/hull.py).  Before
anything starts, `hull_refusals` checks every held pose (every ``pose`` and
``station`` phase) against the outline at that pose's heading, with the
world's own geometry (`common.hull.least_clearance`, which the world's
contacts of sim/hull.py share): a pose at which the
outline would come closer than ``hull_clearance_m`` to a wall or to the
cylinder's surface is refused, because no controller can hold it without
the hull touching (the world's contacts, sim/world.py).

``hull_clearance_m`` (config/mission_defaults.json, default 0.05 m: the
world's ``tank.wall_clearance_m`` for the centre of mass and the sonar
head) is the hull limit: the least distance the outline must keep, at the
pose itself, from every wall and from the cylinder, so that a vehicle
settling within a few centimetres of the pose does not touch.

Transits (`transit_refusals`): the move into each held pose is checked
too. The validator's ``--info`` also gives the mission's phase graph, from
which `transits` finds, for every held pose, the held poses (or the
scenario's start pose) the vehicle may be holding when that phase is
entered (walking back through dive, sweep, wait and surface phases, which
keep the vehicle where it is). For each such move the preflight asks the
guidance's own planner (`tactical.guidance.plan`, with the limits the run's
tactical level plans with: `planned_limits`) for the trajectory, samples
it every ``hull_transit_step_s`` (config/mission_defaults.json, default
0.05 s) and refuses the held pose when the outline along the way comes
closer than ``hull_clearance_m`` to a wall or the cylinder, with the file,
the line of the pose's phase, where on the path and how close. The plan is
the nominal one: from the previous pose reached, the estimate just after a
fix (``unc_fix_m``), the scenario's ping period. With the paper's step
set-point (``guidance = "step"``) there is no planned path and the
transits are not checked. docs/GUIDANCE.md ("Hull limits before anything
moves") has the measurements.

A scenario without an outline is not checked (nothing changes for it).
The console (tools/console.py) runs the same checks, through
`run.supervisor.prepare`, on every mission started at its prompt.
"""

from __future__ import annotations

import dataclasses
import json
import math

from common.config import config_path
from common.hull import least_clearance

__all__ = ["hull_clearance_m", "hull_transit_step_s", "hull_refusals", "transits", "planned_limits",
           "transit_refusals", "hull_guidance_params"]

#: Float rounding allowed on a clearance, m: a pose exactly at the limit is
#: accepted (five_pose's pose 5 on short_hull: -2.74 - 0.25 + 3.04 is
#: 0.04999999999999982 in floating point, against the 0.05 m limit).
ROUNDING_M = 1e-9

_NAMES = {"west_wall": "west wall", "east_wall": "east wall", "south_wall": "south wall",
          "north_wall": "north wall", "cylinder": "cylinder"}


def _default(key: str, unit: str, path: str | None, positive: bool = False) -> float:
    with open(path or config_path("mission_defaults.json"), encoding="utf-8") as fh:
        value = json.load(fh)[key]
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0 \
            or (positive and value == 0):
        raise ValueError(f"config/mission_defaults.json {key} must be a number {'>' if positive else '>='} 0 "
                         f"({unit}), got {value!r}")
    return float(value)


def hull_clearance_m(path: str | None = None) -> float:
    """The hull limit, m: ``hull_clearance_m`` of config/mission_defaults.json."""
    return _default("hull_clearance_m", "m", path)


def hull_transit_step_s(path: str | None = None) -> float:
    """Time step at which a transit's planned trajectory is checked, s:
    ``hull_transit_step_s`` of config/mission_defaults.json (default 0.05 s:
    at the guidance's default limits, 0.30 m/s and 0.15 rad/s, no point of
    a 0.6 m outline moves more than 2 cm between two samples)."""
    return _default("hull_transit_step_s", "s", path, positive=True)


def hull_refusals(mission_path: str, poses, scenario, clearance_m: float | None = None) -> list[str]:
    """Every held pose the scenario's hull outline cannot keep ``clearance_m`` at.

    Parameters
    ----------
    mission_path : str
        The mission file (named in each message).
    poses : list of dict
        The validator's held poses (``--info`` ``poses``): ``phase``,
        ``line``, ``x_m``, ``y_m`` (m) and ``psi_rad`` (rad).
    scenario : sim.scenario.Scenario
        Gives the outline (``hull.outline_m``), the walls and the cylinder.
    clearance_m : float, optional
        The hull limit, m; default `hull_clearance_m` ().

    Returns
    -------
    list of str
        One ``FILE:LINE: message`` per refused pose, in the mission's line
        order, naming the limit, the obstacle, the outline's nearest part
        and its distance (empty: every pose fits, or the scenario has no
        outline).
    """
    outline = scenario.hull.outline_m
    if not outline:
        return []
    limit = hull_clearance_m() if clearance_m is None else float(clearance_m)
    bounds, r_cyl = scenario.tank_bounds, scenario.tank.cylinder_radius_m
    out = []
    for p in poses:
        X, Y, psi = float(p["x_m"]), float(p["y_m"]), float(p["psi_rad"])
        gap, obstacle, feature = least_clearance(X, Y, psi, outline, bounds, r_cyl)
        if gap >= limit - ROUNDING_M:
            continue
        what = _NAMES[obstacle] + ("'s surface" if obstacle == "cylinder" else "")
        where = (f"comes {gap:.4f} m from the {what}" if gap >= 0 else
                 f"crosses the {what} by {-gap:.4f} m")
        out.append(f"{mission_path}:{p['line']}: pose ({X:.4f}, {Y:.4f}, {psi:.4f} rad) of phase {p['phase']} "
                   f"cannot be held: the hull outline at heading {math.degrees(psi):.1f} deg {where} "
                   f"(hull {feature}), closer than the hull limit hull_clearance_m = {limit:g} m "
                   "(config/mission_defaults.json)")
    return out


def _where(gap: float, obstacle: str) -> str:
    what = _NAMES[obstacle] + ("'s surface" if obstacle == "cylinder" else "")
    return f"comes {gap:.4f} m from the {what}" if gap >= 0 else f"crosses the {what} by {-gap:.4f} m"


def transits(info: dict) -> list[tuple[str | None, str]]:
    """The moves into held poses that a mission can make.

    Parameters
    ----------
    info : dict
        The validator's ``--info``: ``poses`` (the held phases, in line
        order), ``initial`` and ``phases`` (``{"name", "next"}``: each
        phase's non-terminal successors).

    Returns
    -------
    list of (from, to)
        ``to`` a held phase, ``from`` a held phase whose pose the vehicle
        may be holding when ``to`` is entered, or None for the start pose
        (``to`` reachable from the initial phase through phases that hold
        no pose); in the line order of ``to``, then None first and the
        line order of ``from``. A phase that follows itself (through a
        search, say) is no move and is left out.
    """
    order = {p["phase"]: i for i, p in enumerate(info.get("poses", []))}
    preds: dict = {}
    for ph in info.get("phases", []):
        for n in ph["next"]:
            preds.setdefault(n, []).append(ph["name"])
    initial = info.get("initial")
    out = []
    for p in info.get("poses", []):
        to = p["phase"]
        froms, seen, stack = set(), {to}, [to]
        while stack:
            q = stack.pop()
            if q == initial:
                froms.add(None)
            for a in preds.get(q, ()):
                if a in order:
                    froms.add(a)
                elif a not in seen:
                    seen.add(a)
                    stack.append(a)
        froms.discard(to)
        out += [(a, to) for a in sorted(froms, key=lambda a: -1 if a is None else order[a])]
    return out


def planned_limits(scenario, tank: str, tactical_params: dict):
    """The guidance limits the run's tactical level plans with, or None.

    As the tactical level builds them (`tactical.navigator.guidance_limits`
    of its `TacticalParams`: the tank of ``tank``, then
    ``tactical_params``), with the yaw and line-of-sight rates scaled to
    the scenario's ping period (`tactical.navigator.rate_scale`). None when
    the guidance is the paper's step (no planned path) or the parameters
    are not valid ones (the tactical level refuses them when it starts).
    """
    from tactical.navigator import guidance_limits, rate_scale
    from tactical.params import TacticalParams
    from tactical.service import parse_tank
    try:
        p = TacticalParams(**{**parse_tank(tank), **dict(tactical_params)})
    except (TypeError, ValueError, SystemExit):     # TacticalParamError is a ValueError
        return None
    if p.guidance != "trajectory":
        return None
    lim = guidance_limits(p)
    k = rate_scale(p, 1.0 / scenario.sonar.ping_rate_hz)
    if k != 1.0:
        lim = dataclasses.replace(lim, yaw_rate_max_rad_s=k * lim.yaw_rate_max_rad_s,
                                  los_rate_max_rad_s=k * lim.los_rate_max_rad_s)
    return lim


def transit_least_clearance(traj, outline, bounds, r_cyl: float, step_s: float):
    """The least hull clearance along a planned trajectory, sampled every ``step_s`` (and at its end).

    Returns
    -------
    (clearance_m, obstacle, feature, t_s, (X, Y, psi))
        As `common.hull.least_clearance`, with the time into the move and the
        pose of the sample where it is least.
    """
    n = int(math.ceil(traj.duration / step_s)) if traj.duration > 0 else 0
    best = None
    for k in range(n + 1):
        t = min(traj.duration, k * step_s)
        X, Y, psi = traj.sample(traj.t0 + t)[:3]
        gap, obstacle, feature = least_clearance(X, Y, psi, outline, bounds, r_cyl)
        if best is None or gap < best[0]:
            best = (gap, obstacle, feature, t, (X, Y, psi))
    return best


def transit_refusals(mission_path: str, info: dict, scenario, limits, clearance_m: float | None = None,
                     step_s: float | None = None) -> list[str]:
    """Every held pose whose move into it (`transits`) takes the hull closer than the hull limit.

    Parameters
    ----------
    mission_path : str
        The mission file (named in each message).
    info : dict
        The validator's ``--info`` (`transits`).
    scenario : sim.scenario.Scenario
        The outline, the walls, the cylinder and the start pose.
    limits : tactical.guidance.GuidanceLimits or None
        What the tactical level plans with (`planned_limits`); None: no
        planned path (the paper's step), nothing is checked.
    clearance_m, step_s : float, optional
        The hull limit, m, and the sampling step, s; defaults
        `hull_clearance_m` () and `hull_transit_step_s` ().

    Returns
    -------
    list of str
        One ``FILE:LINE: message`` per refused move (LINE: the phase of the
        pose moved to), naming where on the planned path the outline comes
        closest, the obstacle, the outline's part and the limit. A pose
        that `hull_refusals` refuses itself is not checked again here.
    """
    from tactical.guidance import plan
    outline = scenario.hull.outline_m
    if not outline or limits is None:
        return []
    limit = hull_clearance_m() if clearance_m is None else float(clearance_m)
    step = hull_transit_step_s() if step_s is None else float(step_s)
    bounds, r_cyl = scenario.tank_bounds, scenario.tank.cylinder_radius_m
    held = {p["phase"]: p for p in info.get("poses", [])}
    st = scenario.start
    start_pose = (float(st.X_m), float(st.Y_m), float(st.psi_rad))
    out, done = [], {}
    for a, b in transits(info):
        pb = held[b]
        goal = (float(pb["x_m"]), float(pb["y_m"]), float(pb["psi_rad"]))
        if least_clearance(*goal, outline, bounds, r_cyl)[0] < limit - ROUNDING_M:
            continue                                # refused for the pose itself (hull_refusals)
        start = start_pose if a is None else (float(held[a]["x_m"]), float(held[a]["y_m"]),
                                               float(held[a]["psi_rad"]))
        if start == goal:
            continue
        key = (start, goal)
        if key not in done:
            traj = plan(0.0, start, goal, limits, limits.unc_fix_m)
            done[key] = (traj, transit_least_clearance(traj, outline, bounds, r_cyl, step))
        traj, (gap, obstacle, feature, t, (X, Y, psi)) = done[key]
        if gap >= limit - ROUNDING_M:
            continue
        frm = (f"the start pose ({start[0]:.4f}, {start[1]:.4f}, {start[2]:.4f} rad) of scenario {scenario.name}"
               if a is None else f"phase {a} ({start[0]:.4f}, {start[1]:.4f}, {start[2]:.4f} rad)")
        out.append(f"{mission_path}:{pb['line']}: the move to pose ({goal[0]:.4f}, {goal[1]:.4f}, {goal[2]:.4f} rad) "
                   f"of phase {b} from {frm} cannot be made: on the guidance's planned path ({traj.kind}, "
                   f"{traj.duration:.1f} s) the hull outline {_where(gap, obstacle)} (hull {feature}) at "
                   f"({X:.3f}, {Y:.3f}, {math.degrees(psi):.1f} deg), {t:.1f} s into the move, closer than "
                   f"the hull limit hull_clearance_m = {limit:g} m (config/mission_defaults.json)")
    return out


def hull_guidance_params(scenario) -> dict:
    """The TacticalParams fields that make the guidance plan with the
    scenario's hull outline and the hull limit: ``guide_hull_outline_m``
    (the outline, m), ``guide_hull_clearance_m`` (`hull_clearance_m`) and
    ``guide_hull_step_s`` (`hull_transit_step_s`); empty without an outline."""
    outline = scenario.hull.outline_m
    if not outline:
        return {}
    return {"guide_hull_outline_m": [list(v) for v in outline], "guide_hull_clearance_m": hull_clearance_m(),
            "guide_hull_step_s": hull_transit_step_s()}
