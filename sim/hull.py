"""Contact geometry of a hull outline: a polygon in the body frame against the tank.

A scenario may give the vehicle's hull as a polygon (``hull.outline_m``,
body frame: x forward, y to starboard, metres; sim/README.md).  The world
(sim/world.py, "Contacts") then keeps the whole outline inside the walls and
outside the cylinder, as it keeps the centre of mass and the sonar head, and
reports each onset as body ``hull`` with the touching vertex or edge point.

The outline's own geometry (validation, the nav-frame vertices, the nearest
boundary point, the least clearance that the run's preflight and the
guidance use) is common/hull.py, shared with the levels that plan; this
module re-exports it and adds the contact responses (``wall_hits``,
``cylinder_hit``, ``fits``), in the same conventions.
"""

from __future__ import annotations

import math

from common.hull import (feature_name, least_clearance, nav_points, nearest_boundary_point, outline_radius,
                         point_in_polygon, validate_outline)

__all__ = ["validate_outline", "outline_radius", "nav_points", "nearest_boundary_point",
           "point_in_polygon", "wall_hits", "cylinder_hit", "fits", "least_clearance"]


def _body_point(outline, i: int, t: float) -> tuple[float, float]:
    n = len(outline)
    ax, ay = outline[i]
    bx, by = outline[(i + 1) % n]
    return (ax + t * (bx - ax), ay + t * (by - ay))


def wall_hits(X: float, Y: float, psi: float, outline, box):
    """Vertices of the outline beyond the walls.

    Parameters
    ----------
    X, Y, psi : float
        Pose of the centre of mass, m, m, rad.
    outline : tuple of (x, y)
        Body-frame vertices (:func:`validate_outline`).
    box : (x_min, x_max, y_min, y_max)
        Where the outline must stay, nav frame, m.

    Returns
    -------
    list of (obstacle, depth_m, vertex_index, (ox, oy))
        One entry per wall crossed (at most one of west/east and one of
        south/north): the deepest vertex, how far beyond the wall it is and
        its nav-frame offset from the centre of mass.
    """
    c, s = math.cos(psi), math.sin(psi)
    offs = [(c * x - s * y, s * x + c * y) for x, y in outline]
    x0, x1, y0, y1 = box
    out = []
    for obstacle, axis, sign, limit in (("west_wall", 0, -1.0, x0), ("east_wall", 0, 1.0, x1),
                                        ("south_wall", 1, -1.0, y0), ("north_wall", 1, 1.0, y1)):
        base = X if axis == 0 else Y
        best_i, best_d = -1, 0.0
        for i, o in enumerate(offs):
            depth = sign * (base + o[axis] - limit)
            if depth > best_d:
                best_i, best_d = i, depth
        if best_i >= 0:
            out.append((obstacle, best_d, best_i, offs[best_i]))
    return out


def cylinder_hit(X: float, Y: float, psi: float, outline, r_cyl: float):
    """The outline's overlap with the cylinder (radius r_cyl at the nav origin), or None.

    Returns
    -------
    None or (push_m, (nx, ny), feature, (bx, by), (ox, oy))
        ``push_m`` how far the pose must move along the unit vector
        (nx, ny) (away from the cylinder's centre) for the outline to touch
        the circle from outside; ``feature`` ``"vertex i"`` or
        ``"edge i-j"``; (bx, by) the touching point in the body frame and
        (ox, oy) its nav-frame offset from the centre of mass.
    """
    pts = nav_points(X, Y, psi, outline)
    d, (qx, qy), i, t = nearest_boundary_point(0.0, 0.0, pts)
    inside = point_in_polygon(0.0, 0.0, pts)
    if d >= r_cyl and not inside:
        return None
    if d > 0.0:
        nx, ny = qx / d, qy / d
    else:
        nx, ny = 1.0, 0.0
    if inside:                                      # the centre inside the outline: out through the nearest edge
        nx, ny = -nx, -ny
        push = d + r_cyl
    else:
        push = r_cyl - d
    return push, (nx, ny), feature_name(i, t, len(pts)), _body_point(outline, i, t), (qx - X, qy - Y)


def fits(X: float, Y: float, psi: float, outline, bounds, r_cyl: float) -> str | None:
    """Why the outline at pose (X, Y, psi) crosses a wall or the cylinder, or None when it fits.

    ``bounds`` (x_min, x_max, y_min, y_max) are the walls themselves (the
    outline is the hull's skin: no clearance).
    """
    for obstacle, depth, i, _o in wall_hits(X, Y, psi, outline, bounds):
        return f"hull vertex {i} {outline[i]} is {depth:.3f} m beyond the {obstacle.replace('_', ' ')}"
    hit = cylinder_hit(X, Y, psi, outline, r_cyl)
    if hit is not None:
        return f"hull {hit[2]} is {hit[0]:.3f} m inside the cylinder"
    return None
