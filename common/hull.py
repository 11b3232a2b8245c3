"""Geometry of a hull outline: a polygon in the body frame against the tank (pure functions).

A scenario may give the vehicle's hull as a polygon (``hull.outline_m``,
body frame: x forward, y to starboard, metres; sim/README.md). Three sides
use the same geometry, so it lives here, below every level:

- the world's contacts (sim/hull.py, sim/world.py);
- the run's hull preflight (run/preflight.py), at every held pose and along
  the planned move into it;
- the guidance (tactical/guidance.py), which plans a move that keeps the
  outline clear of the walls and the cylinder when it is given one.

Pure functions on float tuples; the nav-frame offset of a body point (x, y)
at heading psi is ``h(psi) (x, y) = (c x - s y, s x + c y)`` (eq 7, the same
rotation as the sonar head's ``r_s`` of eq 19).

Geometry used (hand-checked in tests/test_sim_hull.py and
tests/test_hull_preflight.py):

- Walls are axis-aligned half-planes, so the deepest point of a polygon
  beyond a wall is one of its vertices (a linear function on a polygon is
  extreme at a vertex); on a tie (an edge parallel to the wall) the first
  vertex in the outline's order is reported.
- The cylinder is a disc at the nav origin; the polygon's nearest boundary
  point to its centre is either a vertex or the foot of the perpendicular on
  an edge, found edge by edge (projection parameter clamped to [0, 1]).
"""

from __future__ import annotations

import math

__all__ = ["validate_outline", "outline_radius", "nav_points", "nearest_boundary_point",
           "point_in_polygon", "least_clearance", "feature_name"]

#: Projection parameters closer than this to 0 or 1 count as the vertex itself.
_T_EPS = 1e-9


def _cross(ax: float, ay: float, bx: float, by: float) -> float:
    return ax * by - ay * bx


def _segments_cross(p1, p2, q1, q2) -> bool:
    """True if segments p1p2 and q1q2 intersect (touching counts)."""
    def orient(a, b, c):
        v = _cross(b[0] - a[0], b[1] - a[1], c[0] - a[0], c[1] - a[1])
        return 0 if abs(v) < 1e-12 else (1 if v > 0 else -1)

    def on_seg(a, b, c):
        return min(a[0], b[0]) - 1e-12 <= c[0] <= max(a[0], b[0]) + 1e-12 and \
            min(a[1], b[1]) - 1e-12 <= c[1] <= max(a[1], b[1]) + 1e-12

    o1, o2, o3, o4 = orient(p1, p2, q1), orient(p1, p2, q2), orient(q1, q2, p1), orient(q1, q2, p2)
    if o1 != o2 and o3 != o4:
        return True
    return (o1 == 0 and on_seg(p1, p2, q1)) or (o2 == 0 and on_seg(p1, p2, q2)) or \
        (o3 == 0 and on_seg(q1, q2, p1)) or (o4 == 0 and on_seg(q1, q2, p2))


def point_in_polygon(px: float, py: float, pts) -> bool:
    """Even-odd test: is (px, py) strictly inside the polygon ``pts`` (list of (x, y))?"""
    inside = False
    n = len(pts)
    for i in range(n):
        x1, y1 = pts[i]
        x2, y2 = pts[(i + 1) % n]
        if (y1 > py) != (y2 > py):
            xc = x1 + (py - y1) * (x2 - x1) / (y2 - y1)
            if xc > px:
                inside = not inside
    return inside


def validate_outline(value) -> tuple[tuple[float, float], ...]:
    """Check a hull outline and return it as a tuple of (x_m, y_m) float pairs.

    Parameters
    ----------
    value : sequence of [x, y]
        Vertices in the body frame (x forward, y to starboard), m, in order
        around the outline (either sense); the last vertex joins the first.
        An empty sequence means no hull.

    Returns
    -------
    tuple of (float, float)

    Raises
    ------
    ValueError
        Not a list of at least 3 pairs of finite numbers, a repeated vertex,
        edges that cross (not a simple polygon), zero area, or the centre of
        mass (0, 0) not strictly inside; the message says which.
    """
    if isinstance(value, (str, bytes)) or not hasattr(value, "__len__"):
        raise ValueError(f"must be a list of [x, y] vertices in metres, got {type(value).__name__}")
    if len(value) == 0:
        return ()
    pts = []
    for i, v in enumerate(value):
        if isinstance(v, (str, bytes)) or not hasattr(v, "__len__") or len(v) != 2:
            raise ValueError(f"vertex {i} must be a pair [x, y] (m), got {v!r}")
        xy = []
        for c in v:
            if isinstance(c, bool) or not isinstance(c, (int, float)) or not math.isfinite(c):
                raise ValueError(f"vertex {i} must hold two finite numbers (m), got {v!r}")
            xy.append(float(c))
        pts.append((xy[0], xy[1]))
    n = len(pts)
    if n < 3:
        raise ValueError(f"needs at least 3 vertices, got {n}")
    for i in range(n):
        if pts[i] == pts[(i + 1) % n]:
            raise ValueError(f"vertex {i} repeats the next one {pts[i]}")
    for i in range(n):
        for j in range(i + 1, n):
            if j == i + 1 or (i == 0 and j == n - 1):
                continue                            # adjacent edges share a vertex
            if _segments_cross(pts[i], pts[(i + 1) % n], pts[j], pts[(j + 1) % n]):
                raise ValueError(f"edges {i}-{(i + 1) % n} and {j}-{(j + 1) % n} cross: not a simple polygon")
    area2 = sum(_cross(pts[i][0], pts[i][1], pts[(i + 1) % n][0], pts[(i + 1) % n][1]) for i in range(n))
    if abs(area2) < 1e-12:
        raise ValueError("has zero area")
    if not point_in_polygon(0.0, 0.0, pts):
        raise ValueError("must contain the centre of mass (0, 0) strictly inside")
    return tuple(pts)


def outline_radius(outline) -> float:
    """Largest distance of an outline vertex from the centre of mass, m (0 for no hull)."""
    return max((math.hypot(x, y) for x, y in outline), default=0.0)


def nav_points(X: float, Y: float, psi: float, outline) -> list[tuple[float, float]]:
    """The outline's vertices in the nav frame at pose (X, Y, psi): (X, Y) + h(psi) (x, y)."""
    c, s = math.cos(psi), math.sin(psi)
    return [(X + c * x - s * y, Y + s * x + c * y) for x, y in outline]


def nearest_boundary_point(px: float, py: float, pts):
    """Nearest point of the polygon's boundary to (px, py).

    Returns
    -------
    (distance_m, (qx, qy), i, t)
        The distance, the nearest point, the edge i (from vertex i to vertex
        i + 1, cyclic) and the parameter t in [0, 1] along it (t = 0: vertex
        i; t = 1 is reported as the next edge's t = 0).
    """
    best = None
    n = len(pts)
    for i in range(n):
        ax, ay = pts[i]
        bx, by = pts[(i + 1) % n]
        ex, ey = bx - ax, by - ay
        ee = ex * ex + ey * ey
        t = ((px - ax) * ex + (py - ay) * ey) / ee
        t = 0.0 if t < _T_EPS else (1.0 if t > 1.0 - _T_EPS else t)
        qx, qy = ax + t * ex, ay + t * ey
        d = math.hypot(px - qx, py - qy)
        if t == 1.0:                                # the next vertex: report it as (i + 1, 0)
            i_rep, t_rep = (i + 1) % n, 0.0
        else:
            i_rep, t_rep = i, t
        if best is None or d < best[0] - 1e-15:
            best = (d, (qx, qy), i_rep, t_rep)
    return best


def feature_name(i: int, t: float, n: int) -> str:
    """``"vertex i"`` (t = 0) or ``"edge i-j"``: the part of an outline of n vertices at edge i, parameter t."""
    return f"vertex {i}" if t == 0.0 else f"edge {i}-{(i + 1) % n}"


def least_clearance(X: float, Y: float, psi: float, outline, bounds, r_cyl: float):
    """How close the outline at pose (X, Y, psi) comes to the walls and the cylinder.

    The mission preflight (run/preflight.py) refuses a held pose whose
    clearance is below its limit; this is the geometry it uses, the same
    as the world's contacts (:func:`wall_hits`, :func:`cylinder_hit`).

    Parameters
    ----------
    X, Y, psi : float
        Pose of the centre of mass, m, m, rad.
    outline : tuple of (x, y)
        Body-frame vertices, m (:func:`validate_outline`); not empty.
    bounds : (x_min, x_max, y_min, y_max)
        The walls, nav frame, m.
    r_cyl : float
        Radius of the cylinder at the nav origin, m.

    Returns
    -------
    (clearance_m, obstacle, feature)
        The least signed distance, m, from the outline to an obstacle
        (negative: the outline crosses it by that much), the obstacle
        (``"west_wall"``, ``"east_wall"``, ``"south_wall"``, ``"north_wall"``
        or ``"cylinder"``) and the outline's nearest part (``"vertex i"``
        or ``"edge i-j"``).  Walls are half-planes, so a polygon's least
        distance to one is at a vertex; to the cylinder it is the distance
        from the cylinder's centre to the outline's boundary minus r_cyl
        (minus their sum when the centre is inside the outline).
    """
    if not outline:
        raise ValueError("least_clearance needs a hull outline (got none)")
    pts = nav_points(X, Y, psi, outline)
    x0, x1, y0, y1 = bounds
    best = None
    for obstacle, gap in (("west_wall", lambda p: p[0] - x0), ("east_wall", lambda p: x1 - p[0]),
                          ("south_wall", lambda p: p[1] - y0), ("north_wall", lambda p: y1 - p[1])):
        for i, p in enumerate(pts):                 # first vertex on a tie, as wall_hits
            g = gap(p)
            if best is None or g < best[0]:
                best = (g, obstacle, f"vertex {i}")
    d, _q, i, t = nearest_boundary_point(0.0, 0.0, pts)
    g = -(d + r_cyl) if point_in_polygon(0.0, 0.0, pts) else d - r_cyl
    if g < best[0]:
        best = (g, "cylinder", feature_name(i, t, len(pts)))
    return best
