"""The run's hull preflight: refuse a mission whose held poses the hull cannot fit.

The strategic level validates a mission against what it knows of the tank
(the walls, the cylinder, the sonar head's offset: strategic/mission.pl)
and lists the poses the mission holds, with their lines
(``run.pl --validate-only --info``).  Only the world knows the vehicle's
hull outline (``[hull] outline_m`` of the scenario, sim/hull.py).  Before
anything starts, `hull_refusals` checks every held pose (every ``pose`` and
``station`` phase) against the outline at that pose's heading, with the
world's own geometry (`sim.hull.least_clearance`): a pose at which the
outline would come closer than ``hull_clearance_m`` to a wall or to the
cylinder's surface is refused, because no controller can hold it without
the hull touching (the world's contacts, sim/world.py).

``hull_clearance_m`` (config/mission_defaults.json, default 0.05 m: the
world's ``tank.wall_clearance_m`` for the centre of mass and the sonar
head) is the hull limit: the least distance the outline must keep, at the
pose itself, from every wall and from the cylinder, so that a vehicle
settling within a few centimetres of the pose does not touch.

A scenario without an outline is not checked (nothing changes for it).
"""

from __future__ import annotations

import json
import math

from common.config import config_path
from sim.hull import least_clearance

__all__ = ["hull_clearance_m", "hull_refusals"]

_NAMES = {"west_wall": "west wall", "east_wall": "east wall", "south_wall": "south wall",
          "north_wall": "north wall", "cylinder": "cylinder"}


def hull_clearance_m(path: str | None = None) -> float:
    """The hull limit, m: ``hull_clearance_m`` of config/mission_defaults.json."""
    with open(path or config_path("mission_defaults.json"), encoding="utf-8") as fh:
        value = json.load(fh)["hull_clearance_m"]
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0:
        raise ValueError(f"config/mission_defaults.json hull_clearance_m must be a number >= 0 (m), got {value!r}")
    return float(value)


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
        if gap >= limit:
            continue
        what = _NAMES[obstacle] + ("'s surface" if obstacle == "cylinder" else "")
        where = (f"comes {gap:.4f} m from the {what}" if gap >= 0 else
                 f"crosses the {what} by {-gap:.4f} m")
        out.append(f"{mission_path}:{p['line']}: pose ({X:.4f}, {Y:.4f}, {psi:.4f} rad) of phase {p['phase']} "
                   f"cannot be held: the hull outline at heading {math.degrees(psi):.1f} deg {where} "
                   f"(hull {feature}), closer than the hull limit hull_clearance_m = {limit:g} m "
                   "(config/mission_defaults.json)")
    return out
