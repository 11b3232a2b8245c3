"""Guidance between poses: a pose change becomes a trajectory (pure core, no I/O).

The paper commands a pose as a step of the set-point; the sliding-mode law
(eqs 8-18) then saturates, the model runs ahead of the truth, and nothing
keeps the vehicle or its sonar head away from the cylinder and the walls.
Here a change of the commanded pose becomes a time-parametrised trajectory
``z_com(t)`` with its rates ``zdot_com(t)`` and accelerations
``zddot_com(t)`` (global frame, the ``*_com`` fields of the ``nav``
message), which the execution level feeds to the same law.

A plan is a sequence of three pieces in time:

1. a turn on the spot from the start heading to the travel heading;
2. a translation along a path at the travel heading (held constant, or
   facing the cylinder all along);
3. a turn on the spot to the goal heading.

The path is the straight line from start to goal or, when that line passes
closer than the keep-out radius ``R_keep`` to the cylinder's centre, the
shortest way around it: tangent, arc of radius ``R_keep``, tangent (the side
that is shorter). ``R_keep = r_cyl + max(cyl_com_m, cyl_head_m + |r_s|)``,
so that the head clears the cylinder by ``cyl_head_m`` at any heading.

Speed along the path is a trapezoid (or triangle) in the path length with a
cruise speed that is the least, over the path, of

- the body-frame speed ellipse ``(u/u_max)^2 + (v/v_max)^2 <= 1`` (the
  rear screws push surge harder than the lateral thrusters push sway);
- the line-of-sight limit: the bearing of the cylinder seen from the sonar
  head must not turn faster than ``los_rate_max`` (rad/s), so that the
  sector sweep, re-aimed from the estimate, follows it;
- on an arc, the lateral acceleration ``v^2 / R <= a_max``.

Turns are trapezoids in the heading with ``yaw_rate_max``,
``yaw_accel_max``; each turn goes the shorter way unless that swings the
sonar head into a wall.

Candidate plans (travel heading = goal heading, = start heading, or facing
the cylinder; both turn directions) are sampled against the clearances
(centre of mass and sonar head from the walls and from the cylinder surface;
with a hull outline, ``GuidanceLimits.hull_outline_m``, also the outline's
least distance from the walls and the cylinder, `common.hull.least_clearance`,
against ``hull_clearance_m``, sampled every ``hull_step_s``)
and the fastest plan that keeps them is used. A clearance that the start or
the goal itself does not have is relaxed to what they have (a pose that the
user put nearer a wall than the standoff is still reachable). If no
candidate keeps the clearances, the one with the largest worst clearance is
taken.

Conventions as in :mod:`tactical.relpos`: nav frame with the cylinder at
the origin, heading psi clockwise from X, the head at ``h(psi) (x_s, y_s)``
from the centre of mass.
"""

from __future__ import annotations

import functools
import math
import operator
import struct
from dataclasses import dataclass

from common.angles import wrap_pi
from common.hull import least_clearance
from tactical import compiled

_TWO_PI = 2.0 * math.pi
#: the compiled `Trajectory.sample` (tactical/_tact.c), or None
_sample_c = compiled.sample
#: the compiled planner loops (tactical/_fit.c: `_cruise_speed_python`, `_worst_points_python`), or None
_cruise_c = compiled.cruise_speed
_worst_c = compiled.worst_points
#: the compiled polyline of `Path.polyline` (tactical/_fit.c), or None
_polyline_c = compiled.polyline
#: the compiled numbers of a `RestToRest` and of a `_turn` (tactical/_fit.c), or None
_rest_c = compiled.rest_numbers
_turn_c = compiled.turn_numbers


@dataclass(frozen=True)
class GuidanceLimits:
    """Limits and geometry of the guidance (SI units, radians).

    Attributes
    ----------
    surge_max_m_s, sway_max_m_s : float
        Semi-axes of the body-frame speed ellipse, m/s.
    accel_max_m_s2 : float
        Largest acceleration along the path and on an arc (lateral), m/s^2.
    yaw_rate_max_rad_s, yaw_accel_max_rad_s2 : float
        Turn limits, rad/s and rad/s^2.
    los_rate_max_rad_s : float
        Largest turn rate of the cylinder's bearing seen from the sonar head
        caused by the translation, rad/s.
    walls : tuple of 4 float
        (X_min, X_max, Y_min, Y_max) of the tank walls, m.
    r_cyl_m : float
        Cylinder radius, m (centre at the origin).
    x_s_m, y_s_m : float
        Sonar head in body coordinates, m.
    wall_com_m, wall_head_m : float
        Clearance from the walls of the centre of mass and of the head, m.
    cyl_com_m, cyl_head_m : float
        Clearance from the cylinder's surface of the centre of mass and of
        the head, m.
    unc_fix_m, unc_rate_m_s, unc_per_m, unc_sigmas : float
        The estimate's position uncertainty just after a fix (m), its growth
        without a fix per second and per metre moved (m/s and a pure
        number), and how many times its gain beyond ``unc_fix_m`` is added
        to every clearance: at a time t into the plan, after a path length
        s, each clearance wanted is its value plus :meth:`margin_m` ``(u0,
        t, s) = unc_sigmas * max(0, u0 + unc_rate_m_s * t + unc_per_m * s -
        unc_fix_m)``, with u0 the uncertainty at the plan's start
        (:func:`plan`). The fixed clearances are sized for an estimate just
        after a fix; they grow by what it loses since. The arc around the
        cylinder grows by the margin at the whole straight distance, covered
        at the sway speed (an upper bound of the margin anywhere on the arc). Defaults 0 (fixed clearances).
    hull_outline_m : tuple of (x, y)
        The vehicle's hull outline in the body frame, m (x forward, y to
        starboard; `common.hull.validate_outline`); empty (the default): no
        hull, only the centre of mass and the head are kept clear.
    hull_clearance_m : float
        With an outline: the least distance the outline must keep from the
        walls and the cylinder's surface along the plan, m (the run passes
        the hull limit ``hull_clearance_m`` of config/mission_defaults.json;
        relaxed, like the others, to what the start or the goal itself
        has). Default 0.05 m.
    hull_step_s : float
        With an outline: the time step at which the outline is checked
        along each candidate, s (the run passes ``hull_transit_step_s``).
        Default 0.05 s.
    snap_m, snap_rad : float
        Once the commanded pose is within ``snap_m`` of the goal's position
        and ``snap_rad`` of its heading, the goal itself is commanded, with
        zero rates, m and rad: the set-point then is the pose the user asked
        for (what the telemetry's ``X_com`` shows and eq 27 compares with)
        rather than the last centimetre of a slow tail.
    """

    surge_max_m_s: float = 0.30
    sway_max_m_s: float = 0.12
    accel_max_m_s2: float = 0.03
    yaw_rate_max_rad_s: float = 0.15
    yaw_accel_max_rad_s2: float = 0.03
    los_rate_max_rad_s: float = 0.15
    walls: tuple = (-3.04, 2.96, -3.0, 3.0)
    r_cyl_m: float = 0.25
    x_s_m: float = 0.5
    y_s_m: float = 0.0
    wall_com_m: float = 0.35
    wall_head_m: float = 0.30
    cyl_com_m: float = 0.50
    cyl_head_m: float = 0.40
    unc_fix_m: float = 0.0
    unc_rate_m_s: float = 0.0
    unc_per_m: float = 0.0
    unc_sigmas: float = 0.0
    snap_m: float = 0.01
    snap_rad: float = 0.01
    hull_outline_m: tuple = ()
    hull_clearance_m: float = 0.05
    hull_step_s: float = 0.05

    def hull_gap_m(self, X: float, Y: float, psi: float) -> float:
        """Least distance of the hull outline at (X, Y, psi) from the walls
        and the cylinder's surface, m (inf without an outline)."""
        if not self.hull_outline_m:
            return math.inf
        return least_clearance(X, Y, psi, self.hull_outline_m, self.walls, self.r_cyl_m)[0]

    def margin_m(self, u0_m: float, t_s: float, s_m: float) -> float:
        """Growth of every clearance at time ``t_s`` into a plan, after
        ``s_m`` of path, from the uncertainty ``u0_m`` at its start, m."""
        if self.unc_sigmas <= 0.0:
            return 0.0
        return self.unc_sigmas * max(0.0, u0_m + self.unc_rate_m_s * t_s + self.unc_per_m * s_m - self.unc_fix_m)

    @property
    def r_keep_m(self) -> float:
        """Keep-out radius of the centre of mass around the cylinder's centre, m."""
        return self.r_cyl_m + max(self.cyl_com_m, self.cyl_head_m + math.hypot(self.x_s_m, self.y_s_m))


# ----------------------------------------------------------------------
# one-dimensional rest-to-rest profile
class RestToRest:
    """Trapezoidal (or triangular) rest-to-rest profile over a distance.

    Parameters
    ----------
    length : float
        Distance to cover, >= 0 (m or rad).
    v_max, a_max : float
        Cruise rate and acceleration limits, > 0.

    Attributes
    ----------
    duration : float
        Time of the whole profile, s.
    """

    __slots__ = ("L", "a", "v", "t_acc", "t_cruise", "duration")

    def __init__(self, length: float, v_max: float, a_max: float) -> None:
        if not (v_max > 0 and a_max > 0) or length < 0:
            raise ValueError(f"RestToRest: need length >= 0, v_max, a_max > 0, got {length}, {v_max}, {a_max}")
        self.L = float(length)
        self.a = float(a_max)
        v = min(float(v_max), math.sqrt(self.a * self.L))
        self.v = v
        self.t_acc = v / self.a if v > 0 else 0.0
        d_acc = 0.5 * self.a * self.t_acc ** 2
        self.t_cruise = (self.L - 2 * d_acc) / v if v > 0 else 0.0
        self.duration = 2 * self.t_acc + self.t_cruise

    @classmethod
    def _of(cls, numbers: tuple) -> "RestToRest":
        """The profile whose (L, a, v, t_acc, t_cruise, duration) are
        ``numbers`` (`_rest_numbers`: what ``__init__`` computes)."""
        r = cls.__new__(cls)
        r.L, r.a, r.v, r.t_acc, r.t_cruise, r.duration = numbers
        return r

    def at(self, t: float) -> tuple[float, float, float]:
        """(s, sdot, sddot) at time t from the start (clamped to the ends)."""
        if t <= 0.0 or self.L == 0.0:
            return 0.0, 0.0, 0.0
        a, v, ta, tc = self.a, self.v, self.t_acc, self.t_cruise
        if t < ta:
            return 0.5 * a * t * t, a * t, a
        d_acc = 0.5 * a * ta * ta
        if t < ta + tc:
            return d_acc + v * (t - ta), v, 0.0
        if t < self.duration:
            r = self.duration - t
            return self.L - 0.5 * a * r * r, a * r, -a
        return self.L, 0.0, 0.0


# ----------------------------------------------------------------------
# paths
class Path:
    """A planar path made of lines and circular arcs about the origin.

    Attributes
    ----------
    pieces : list
        ``("line", (x0, y0), (x1, y1), length)`` or
        ``("arc", R, theta0, dtheta, length)`` (dtheta signed: > 0
        counter-clockwise in the X-Y plane, i.e. increasing atan2(Y, X)).
    length : float
        Total length, m.
    """

    def __init__(self, pieces: list) -> None:
        self.pieces = [p for p in pieces if p[-1] > 1e-12]
        self.length = sum(p[-1] for p in self.pieces)

    def at(self, s: float) -> tuple[float, float, float, float, float, float]:
        """Point at arc length s: (x, y, tx, ty, kx, ky) with the unit
        tangent t and the curvature vector k (d^2 r / ds^2), 1/m."""
        pieces = self.pieces
        if not pieces:
            raise ValueError("Path.at: empty path")
        # s clamped to [0, length], as min(max(s, 0.0), length) does it
        if 0.0 > s:
            s = 0.0
        if self.length < s:
            s = self.length
        last = pieces[-1]
        for p in pieces:
            L = p[-1]
            if s <= L or p is last:
                return _piece_at(p, L if L < s else s)      # min(s, L)
            s -= L
        raise AssertionError("unreachable")

    @property
    def start(self) -> tuple[float, float]:
        return self.at(0.0)[:2]

    @property
    def end(self) -> tuple[float, float]:
        return self.at(self.length)[:2]

    def polyline(self, step_m: float = 0.1, max_points: int = 64) -> tuple[list, list]:
        """The path as points equally spaced in arc length, at most ``step_m``
        apart (m) unless that needs more than ``max_points``; both ends
        included. Returns the X list and the Y list, m (rounded to 0.1 mm),
        for the logs and the operator's view."""
        if not self.pieces:
            raise ValueError("Path.polyline: empty path")
        n = min(max_points, max(2, math.ceil(self.length / step_m) + 1))
        if _polyline_c is not None:      # compiled (tactical/_fit.c, the same bits) where it applies
            packed = _path_packed(self)
            if packed is not None:
                got = _polyline_c(packed, self.length, n)
                if got is not NotImplemented:
                    return got
        return self._polyline_python(n)

    def _polyline_python(self, n: int) -> tuple[list, list]:
        """`polyline` at ``n`` points in Python (the reference)."""
        pts = [self.at(self.length * i / (n - 1))[:2] for i in range(n)]
        return [round(x, 4) for x, _ in pts], [round(y, 4) for _, y in pts]


def _piece_at(p, s):
    if p[0] == "line":
        (x0, y0), (x1, y1), L = p[1], p[2], p[3]
        tx, ty = (x1 - x0) / L, (y1 - y0) / L
        return x0 + tx * s, y0 + ty * s, tx, ty, 0.0, 0.0
    _, R, th0, dth, L = p
    sgn = 1.0 if dth > 0 else -1.0
    th = th0 + sgn * s / R
    c, si = math.cos(th), math.sin(th)
    return R * c, R * si, -sgn * si, sgn * c, -c / R, -si / R


def segment_distance_to_origin(p0, p1) -> float:
    """Least distance from the origin to the segment p0-p1, m."""
    x0, y0 = p0
    dx, dy = p1[0] - x0, p1[1] - y0
    L2 = dx * dx + dy * dy
    if L2 == 0.0:
        return math.hypot(x0, y0)
    u = min(1.0, max(0.0, -(x0 * dx + y0 * dy) / L2))
    return math.hypot(x0 + u * dx, y0 + u * dy)


def plan_path(p0: tuple, p1: tuple, R: float) -> Path:
    """Shortest path from p0 to p1 that stays outside the disc of radius R
    about the origin (both points at least R from it).

    Returns the straight line when it clears the disc, else tangent - arc -
    tangent on the shorter side.
    """
    d0, d1 = math.hypot(*p0), math.hypot(*p1)
    L = math.hypot(p1[0] - p0[0], p1[1] - p0[1])
    if L < 1e-9:
        return Path([])
    if segment_distance_to_origin(p0, p1) >= R - 1e-9 or d0 < R or d1 < R:
        return Path([("line", tuple(p0), tuple(p1), L)])
    f0, f1 = math.atan2(p0[1], p0[0]), math.atan2(p1[1], p1[0])
    a0, a1 = math.acos(min(1.0, R / d0)), math.acos(min(1.0, R / d1))
    l0, l1 = math.sqrt(max(0.0, d0 * d0 - R * R)), math.sqrt(max(0.0, d1 * d1 - R * R))
    best = None
    for sgn in (1.0, -1.0):          # +1: counter-clockwise (increasing atan2)
        th0 = f0 + sgn * a0
        th1 = f1 - sgn * a1
        dth = (sgn * (th1 - th0)) % _TWO_PI
        total = l0 + R * dth + l1
        if best is None or total < best[0]:
            best = (total, sgn, th0, th1, dth)
    _, sgn, th0, th1, dth = best
    t0 = (R * math.cos(th0), R * math.sin(th0))
    t1 = (R * math.cos(th1), R * math.sin(th1))
    return Path([("line", tuple(p0), t0, l0), ("arc", R, th0, sgn * dth, R * dth),
                 ("line", t1, tuple(p1), l1)])


# ----------------------------------------------------------------------
# trajectory
class Trajectory:
    """A planned pose change: turn, translate, turn.

    Attributes
    ----------
    t0 : float
        Start time, s.
    duration : float
        Length of the whole plan, s.
    kind : str
        Which candidate it is (``"goal_heading"``, ``"start_heading"``,
        ``"face"``, ``"turn"``, ``"none"``).
    min_clearance_m : float
        Worst clearance over the plan relative to what was required, m
        (>= 0: every clearance kept).
    """

    def __init__(self, t0, start, goal, path, psi_travel, turn1, turn2, move, kind, face, snap=(0.0, 0.0)):
        self.t0 = float(t0)
        self.start = start
        self.goal = goal
        self.path = path
        self.psi_travel = psi_travel
        self.turn1 = turn1          # (psi_from, signed angle, RestToRest)
        self.turn2 = turn2
        self.move = move            # RestToRest over the path length, or None
        self.kind = kind
        self.face = face
        self.snap = snap
        self.t1 = turn1[2].duration
        self.t2 = self.t1 + (move.duration if move is not None else 0.0)
        self.duration = self.t2 + turn2[2].duration
        self.min_clearance_m = math.inf

    @functools.cached_property
    def _packed(self) -> bytes | None:
        """The numbers `sample` needs packed for its compiled twin (None: the
        Python code samples), made on first use (a plan builds twelve
        candidates and samples one or two of them) and then kept in the
        instance's dict, where a tick's sample, and tactical/_tact.c, read it."""
        return self._pack() if _sample_c is not None else None

    def _pack(self) -> bytes | None:
        """The trajectory's numbers in tactical/_tact.c's layout (its enum
        ``P_*``, then each path piece), or None when one is not an exact
        float (the Python code keeps an int's own type in its samples)."""
        def prof(r):
            return (r.L, r.a, r.v, r.t_acc, r.t_cruise, r.duration)
        mv = self.move
        head = (self.t0, self.t1, self.t2, 0.0 if mv is None else 1.0, 1.0 if self.face else 0.0,
                *self.start[:2], *self.goal, *self.snap, self.psi_travel,
                self.turn1[0], self.turn1[1], *prof(self.turn1[2]), self.turn2[0], self.turn2[1],
                *prof(self.turn2[2]), *(prof(mv) if mv is not None else (0.0,) * 6),
                self.path.length if self.path.pieces else 0.0, float(len(self.path.pieces)))
        pieces = _piece_values(self.path)
        vals = head + tuple(pieces)
        if len(head) != compiled.PACKED_HEAD or len(pieces) != compiled.PIECE * len(self.path.pieces) \
                or not _all_floats(vals):
            return None
        return struct.pack(f"{len(vals)}d", *vals)

    def sample(self, t: float) -> tuple:
        """Commanded pose, rates and accelerations at time t, s (the goal
        itself within ``snap`` of it; see `GuidanceLimits`). Compiled
        (`tactical.compiled.sample`, the same bits) when it is built; it
        declines (None) where `sample_python` raises or takes another way.

        Returns
        -------
        tuple of 9 float
            As `raw_sample`.
        """
        if self._packed is not None:
            q = _sample_c(self._packed, t)
            if q is not None:
                return q
        return self.sample_python(t)

    def sample_python(self, t: float) -> tuple:
        """`sample` in Python (the reference)."""
        q = self.raw_sample(t)
        if t > self.t0:
            X1, Y1, p1 = self.goal
            sm, sr = self.snap
            if math.hypot(q[0] - X1, q[1] - Y1) <= sm and abs(wrap_pi(q[2] - p1)) <= sr:
                return (X1, Y1, p1, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        return q

    def raw_sample(self, t: float) -> tuple:
        """Commanded pose, rates and accelerations at time t, s.

        Returns
        -------
        tuple of 9 float
            (X, Y, psi, Xdot, Ydot, psidot, Xddot, Yddot, psiddot): m, rad,
            m/s, rad/s, m/s^2, rad/s^2; psi wrapped to (-pi, pi].
        """
        tau = t - self.t0
        if tau < self.t1:
            X0, Y0, _ = self.start
            psi0, ang, prof = self.turn1
            a, ad, add = prof.at(tau)
            sg = 1.0 if ang >= 0 else -1.0
            return (X0, Y0, wrap_pi(psi0 + sg * a), 0.0, 0.0, sg * ad, 0.0, 0.0, sg * add)
        if tau < self.t2 and self.move is not None:
            s, sd, sdd = self.move.at(tau - self.t1)
            x, y, tx, ty, kx, ky = self.path.at(s)
            Xd, Yd = tx * sd, ty * sd
            Xdd, Ydd = tx * sdd + kx * sd * sd, ty * sdd + ky * sd * sd
            if self.face:
                psi, pd, pdd = facing(x, y, Xd, Yd, Xdd, Ydd)
            else:
                psi, pd, pdd = self.psi_travel, 0.0, 0.0
            return (x, y, psi, Xd, Yd, pd, Xdd, Ydd, pdd)
        X1, Y1, _ = self.goal
        psi0, ang, prof = self.turn2
        a, ad, add = prof.at(tau - self.t2)
        sg = 1.0 if ang >= 0 else -1.0
        return (X1, Y1, wrap_pi(psi0 + sg * a), 0.0, 0.0, sg * ad, 0.0, 0.0, sg * add)

    def done(self, t: float) -> bool:
        """True once the plan has ended at time t."""
        return t - self.t0 >= self.duration


def facing(x, y, xd, yd, xdd, ydd) -> tuple[float, float, float]:
    """Heading that points the body x axis at the origin from (x, y), with
    its first and second time derivatives for a point moving with
    (xd, yd), (xdd, ydd). Returns (psi, psidot, psiddot), rad, rad/s, rad/s^2."""
    r2 = x * x + y * y
    psi = math.atan2(-y, -x)
    n = x * yd - y * xd
    dn = x * ydd - y * xdd
    dr2 = 2.0 * (x * xd + y * yd)
    return psi, n / r2, (dn * r2 - n * dr2) / (r2 * r2)


def _head(lim: GuidanceLimits, X, Y, psi):
    c, s = math.cos(psi), math.sin(psi)
    return X + c * lim.x_s_m - s * lim.y_s_m, Y + s * lim.x_s_m + c * lim.y_s_m


def clearances(lim: GuidanceLimits, X: float, Y: float, psi: float) -> tuple[float, float, float, float]:
    """(CoM-wall, head-wall, CoM-cylinder surface, head-cylinder surface), m."""
    hx, hy = _head(lim, X, Y, psi)
    x0, x1, y0, y1 = lim.walls
    cw = min(X - x0, x1 - X, Y - y0, y1 - Y)
    hw = min(hx - x0, x1 - hx, hy - y0, y1 - hy)
    return cw, hw, math.hypot(X, Y) - lim.r_cyl_m, math.hypot(hx, hy) - lim.r_cyl_m


#: Numbers a packed path piece takes (`_piece_values`; tactical/_path.h's
#: PHX_PATH_PIECE, which tests/test_fit_compiled.py checks it against).
PIECE_NUMBERS = 6


def _piece_values(path: Path) -> list:
    """The path's pieces as numbers, `PIECE_NUMBERS` a piece (tactical/_tact.c's
    and tactical/_fit.c's layout, tactical/_path.h): 0, x0, y0, x1, y1, L for
    a line; 1, R, theta0, dtheta, L, 0 for an arc."""
    vals = []
    for pc in path.pieces:
        if pc[0] == "line":
            vals += (0.0, *pc[1], *pc[2], pc[3])
        else:
            vals += (1.0, *pc[1:], 0.0)
    return vals


def _all_floats(vals) -> bool:
    """Whether every value is an exact float (``type(v) is float``; True for none)."""
    return set(map(type, vals)) <= _FLOAT_ONLY


_FLOAT_ONLY = frozenset((float,))


def _path_packed(path: Path) -> bytes | None:
    """The path's pieces packed for tactical/_fit.c (`_piece_values`), or
    None when a number is not an exact float (the Python code keeps an
    int's arithmetic)."""
    vals = _piece_values(path)
    if len(vals) != PIECE_NUMBERS * len(path.pieces) or not _all_floats(vals):
        return None
    return struct.pack(f"{len(vals)}d", *vals)


def _cruise_speed(lim: GuidanceLimits, path: Path, psi_travel: float, face: bool) -> float:
    """Least allowed speed over the path (ellipse, line of sight, arc), sampled every 2 cm.
    Compiled (tactical/_fit.c, the same bits) where it is built; it declines
    where `_cruise_speed_python` would raise or keep another type."""
    if _cruise_c is not None:
        packed = _path_packed(path)
        if packed is not None:
            v = _cruise_c(packed, path.length, psi_travel, face,
                          (lim.surge_max_m_s, lim.sway_max_m_s, lim.los_rate_max_rad_s, lim.yaw_rate_max_rad_s,
                           lim.accel_max_m_s2, lim.x_s_m, lim.y_s_m))
            if v is not NotImplemented:
                return v
    return _cruise_speed_python(lim, path, psi_travel, face)


def _cruise_speed_python(lim: GuidanceLimits, path: Path, psi_travel: float, face: bool) -> float:
    """`_cruise_speed` in Python (the reference)."""
    v = math.inf
    n = max(2, int(path.length / 0.02) + 1)
    for i in range(n):
        s = path.length * i / (n - 1)
        x, y, tx, ty, kx, ky = path.at(s)
        psi = math.atan2(-y, -x) if face else psi_travel
        c, si = math.cos(psi), math.sin(psi)
        ub, vb = c * tx + si * ty, -si * tx + c * ty          # body components of the unit tangent
        v = min(v, 1.0 / math.hypot(ub / lim.surge_max_m_s, vb / lim.sway_max_m_s))
        hx, hy = _head(lim, x, y, psi)
        D = math.hypot(hx, hy)
        if D > 1e-6:
            # bearing rate of the origin seen from a point moving at unit speed along t
            cross = abs(hx * ty - hy * tx) / D
            if cross > 1e-9:
                v = min(v, lim.los_rate_max_rad_s * D / cross)
            if face:
                # the heading turns with the CoM's line of sight
                rc = math.hypot(x, y)
                cc = abs(x * ty - y * tx) / rc
                if cc > 1e-9:
                    v = min(v, lim.yaw_rate_max_rad_s * rc / cc)
        k = math.hypot(kx, ky)
        if k > 1e-9:
            v = min(v, math.sqrt(lim.accel_max_m_s2 / k))
    return v


def _turn(psi_from: float, psi_to: float, lim: GuidanceLimits, long_way: bool):
    d = wrap_pi(psi_to - psi_from)
    if long_way and abs(d) > 1e-9:
        d = d - math.copysign(_TWO_PI, d)
    return (psi_from, d, RestToRest(abs(d), lim.yaw_rate_max_rad_s, lim.yaw_accel_max_rad_s2))


def _rest_numbers(length: float, v_max: float, a_max: float) -> tuple:
    """A `RestToRest`'s (L, a, v, t_acc, t_cruise, duration) without the
    object (`plan` builds one for the candidates it samples only); compiled
    (tactical/_fit.c, the same bits) where it applies, else from the
    object itself (and its ValueError)."""
    if _rest_c is not None:
        got = _rest_c(length, v_max, a_max)
        if got is not NotImplemented:
            return got
    r = RestToRest(length, v_max, a_max)
    return (r.L, r.a, r.v, r.t_acc, r.t_cruise, r.duration)


def _turn_spec(psi_from: float, psi_to: float, lim: GuidanceLimits, long_way: bool) -> tuple:
    """`_turn` as (psi_from, signed angle, its profile's `_rest_numbers`);
    compiled where it applies, else `_turn` itself (and its exceptions)."""
    if _turn_c is not None:
        got = _turn_c(psi_from, psi_to, lim.yaw_rate_max_rad_s, lim.yaw_accel_max_rad_s2, long_way)
        if got is not NotImplemented:
            return (psi_from, got[0], got[1:])
    psi, d, r = _turn(psi_from, psi_to, lim, long_way)
    return (psi, d, (r.L, r.a, r.v, r.t_acc, r.t_cruise, r.duration))


def _turn_of(spec: tuple) -> tuple:
    """The `_turn` of a `_turn_spec`: (psi_from, signed angle, RestToRest)."""
    return (spec[0], spec[1], RestToRest._of(spec[2]))


def _turn_pair(psi_from: float, psi_to: float, lim: GuidanceLimits) -> tuple:
    """(`_turn_spec` the short way, the long way); the one turn twice where
    the long way is the short one (a turn of at most 1e-9 rad, or NaN: the
    same value)."""
    short = _turn_spec(psi_from, psi_to, lim, False)
    if not abs(short[1]) > 1e-9:
        return short, short
    return short, _turn_spec(psi_from, psi_to, lim, True)


def _hull_worst(lim: GuidanceLimits, traj: Trajectory, need_m: float) -> float:
    """Least margin of the hull outline's clearance over ``need_m`` along
    the trajectory (sampled every ``lim.hull_step_s`` and at its end), m."""
    worst = math.inf
    step = lim.hull_step_s
    n = int(math.ceil(traj.duration / step)) if traj.duration > 0 else 0
    for k in range(n + 1):
        X, Y, psi = traj.sample(traj.t0 + min(traj.duration, k * step))[:3]
        worst = min(worst, lim.hull_gap_m(X, Y, psi) - need_m)
    return worst


def _worst(lim: GuidanceLimits, traj: Trajectory, need: tuple, dt: float = 0.2, unc_m: float = 0.0,
           floor: tuple | None = None, hull_need_m: float | None = None) -> float:
    """Least margin of the trajectory's clearances over ``need`` (sampled
    every ``dt``); with an uncertainty, ``need`` grows along the plan (see
    :class:`GuidanceLimits`) but never above ``floor`` (what the start or
    the goal itself has), m. ``hull_need_m``: with an outline, the hull's
    clearance wanted (`_hull_worst`)."""
    worst = _worst_points(lim, traj, need, dt, unc_m, floor)
    if hull_need_m is not None:
        worst = min(worst, _hull_worst(lim, traj, hull_need_m))
    return worst


def _worst_points(lim: GuidanceLimits, traj: Trajectory, need: tuple, dt: float, unc_m: float,
                  floor: tuple | None) -> float:
    """`_worst` for the centre of mass and the head. Compiled
    (tactical/_fit.c, the same bits; the samples are still `Trajectory.sample`'s)
    where it is built; it declines where `_worst_points_python` would raise
    or keep another type."""
    if _worst_c is not None and type(traj) is Trajectory:
        x0, x1, y0, y1 = lim.walls
        w = _worst_c(_sample_c, traj._packed, traj.sample_python, traj.t0, traj.duration, dt, unc_m, need, floor,
                     (x0, x1, y0, y1, lim.x_s_m, lim.y_s_m, lim.r_cyl_m, lim.unc_sigmas, lim.unc_fix_m,
                      lim.unc_rate_m_s, lim.unc_per_m))
        if w is not NotImplemented:
            return w
    return _worst_points_python(lim, traj, need, dt, unc_m, floor)


def _worst_points_python(lim: GuidanceLimits, traj: Trajectory, need: tuple, dt: float, unc_m: float,
                         floor: tuple | None) -> float:
    """`_worst_points` in Python (the reference)."""
    worst = math.inf
    n = int(traj.duration / dt) + 2
    grow = lim.unc_sigmas > 0.0
    X_p = Y_p = None
    s = 0.0
    for i in range(n):
        t = min(traj.duration, i * dt)
        X, Y, psi = traj.sample(traj.t0 + t)[:3]
        cl = clearances(lim, X, Y, psi)
        if grow:
            if X_p is not None:
                s += math.hypot(X - X_p, Y - Y_p)
            X_p, Y_p = X, Y
            m = lim.margin_m(unc_m, t, s)
            q_t = tuple(min(q + m, f) for q, f in zip(need, floor)) if floor is not None else \
                tuple(q + m for q in need)
            worst = min(worst, *(c - q for c, q in zip(cl, q_t)))
        else:
            worst = min(worst, *(c - q for c, q in zip(cl, need)))
    return worst


#: a candidate's duration (`plan`'s candidate tuples), its sort key
_DURATION = operator.itemgetter(0)


def plan(t0: float, start: tuple, goal: tuple, lim: GuidanceLimits, unc_m: float = 0.0) -> Trajectory:
    """Plan the pose change from ``start`` to ``goal`` beginning at ``t0``.

    Parameters
    ----------
    t0 : float
        Start time, s.
    start, goal : tuple of 3 float
        (X, Y, psi): m, m, rad.
    lim : GuidanceLimits
    unc_m : float, optional
        Position uncertainty of the estimate at ``t0``, m: with
        ``lim.unc_sigmas > 0`` the clearances grow from it along the plan.

    Returns
    -------
    Trajectory
        The fastest candidate that keeps the clearances (see the module
        docstring); ``min_clearance_m`` says by how much (negative: none
        did, and this is the one that came closest).
    """
    X0, Y0, p0 = start
    X1, Y1, p1 = goal
    cs, cg = clearances(lim, X0, Y0, p0), clearances(lim, X1, Y1, p1)
    want = (lim.wall_com_m, lim.wall_head_m, lim.cyl_com_m, lim.cyl_head_m)
    floor = tuple(min(a, b) - 1e-6 for a, b in zip(cs, cg))
    need = tuple(min(w, f) for w, f in zip(want, floor))
    hull_need = None
    if lim.hull_outline_m:
        hull_need = min(lim.hull_clearance_m, lim.hull_gap_m(X0, Y0, p0) - 1e-6, lim.hull_gap_m(X1, Y1, p1) - 1e-6)
    L = math.hypot(X1 - X0, Y1 - Y0)
    R_keep = lim.r_keep_m + lim.margin_m(unc_m, L / lim.sway_max_m_s, L)
    R = min(R_keep, math.hypot(X0, Y0) - 1e-6, math.hypot(X1, Y1) - 1e-6)
    snap = (lim.snap_m, lim.snap_rad)
    path = plan_path((X0, Y0), (X1, Y1), R)
    # the candidates as (duration, psi_travel, turn1, turn2, move, kind, face),
    # the turns as `_turn_spec`s and the move as `_rest_numbers` (element 5 of
    # each the duration): a Trajectory, its turns and its move are built only
    # for those the choice below samples (one or two of the twelve); the
    # duration is Trajectory's own sum, in its order
    cands = []
    deferred = None
    if path.length < 1e-6:
        first = _turn_spec(p0, p0, lim, False)
        for lw in (False, True):
            second = _turn_spec(p0, p1, lim, lw)
            cands.append((first[2][5] + 0.0 + second[2][5], p0, first, second, None, "turn", False))
    else:
        x_a, y_a = path.at(0.0)[:2]
        x_b, y_b = path.at(path.length)[:2]
        face0, face1 = math.atan2(-y_a, -x_a), math.atan2(-y_b, -x_b)
        options = [("goal_heading", p1, p1, False), ("start_heading", p0, p0, False),
                   ("face", face0, face1, True)]
        direct = None
        for kind, h_a, h_b, face in options:
            if face and _face_deferrable(lim, R):
                # its cruise speed (the dearest of the three) only if a
                # candidate facing the cylinder could come first (below)
                deferred = (_turn_pair(p0, h_a, lim), _turn_pair(h_b, p1, lim))
                continue
            v = _cruise_speed(lim, path, h_a, face)
            move = _rest_numbers(path.length, v, lim.accel_max_m_s2)
            # each turn once, shared by the candidates that make it (pure
            # values), in the order they were first made (the same first
            # exception): the turn from the start to the goal heading is the
            # goal-heading candidates' first and the start-heading ones' second
            if kind == "goal_heading":
                firsts = direct = _turn_pair(p0, p1, lim)
                seconds = _turn_pair(p1, p1, lim)
            elif kind == "start_heading":
                firsts, seconds = _turn_pair(p0, p0, lim), direct
            else:
                firsts, seconds = _turn_pair(p0, h_a, lim), _turn_pair(h_b, p1, lim)
            for turn1 in firsts:
                t2 = turn1[2][5] + move[5]
                for turn2 in seconds:
                    cands.append((t2 + turn2[2][5], h_a, turn1, turn2, move, kind, face))
    def choose(bound):
        """The fastest feasible candidate, ties to the order above (short
        turns first); else the one that came closest. With a ``bound`` (s),
        None where the choice needs a candidate of that duration or more."""
        best, best_bad = None, None
        for dur, h_a, turn1, turn2, move, kind, face in sorted(cands, key=_DURATION):
            if bound is not None and not dur < bound:
                return None
            tr = Trajectory(t0, start, goal, path, h_a, _turn_of(turn1), _turn_of(turn2),
                            None if move is None else RestToRest._of(move), kind, face, snap)
            w = _worst(lim, tr, need, unc_m=unc_m, floor=floor, hull_need_m=hull_need)
            tr.min_clearance_m = w
            if w >= -1e-6:
                best = tr
                break
            if best_bad is None or w > best_bad.min_clearance_m:
                best_bad = tr
        if best is None and bound is not None:
            return None
        return best if best is not None else best_bad

    if deferred is not None:
        # a candidate facing the cylinder takes at least its turns and the
        # move at the largest speed the ellipse allows (its cruise speed is
        # at most max(surge, sway): the move's duration falls as the speed
        # rises); a candidate shorter than that, with a margin far beyond the
        # roundings, sorts before every facing one, and if one of those is
        # feasible it is the choice the full list makes
        firsts, seconds = deferred
        v_hi = max(lim.surge_max_m_s, lim.sway_max_m_s) * (1.0 + 1e-9)
        bound = (min(f[2][5] for f in firsts) + _rest_numbers(path.length, v_hi, lim.accel_max_m_s2)[5]
                 + min(f[2][5] for f in seconds)) * (1.0 - 1e-9)
        tr = choose(bound)
        if tr is not None:
            return tr
        # otherwise the facing candidates too, after the others (their order)
        move = _rest_numbers(path.length, _cruise_speed(lim, path, face0, True), lim.accel_max_m_s2)
        for turn1 in firsts:
            t2 = turn1[2][5] + move[5]
            for turn2 in seconds:
                cands.append((t2 + turn2[2][5], face0, turn1, turn2, move, "face", True))
    return choose(None)


def _face_deferrable(lim: GuidanceLimits, R: float) -> bool:
    """Whether `plan` may leave the facing candidates' cruise speed until it
    knows it needs them: it cannot raise and is positive (every limit it
    reads positive and finite, and the path at least ``R`` > 1e-5 m from
    the cylinder's centre: the line of sight's distance never zero)."""
    vals = (lim.surge_max_m_s, lim.sway_max_m_s, lim.los_rate_max_rad_s, lim.yaw_rate_max_rad_s,
            lim.accel_max_m_s2)
    return R > 1e-5 and all(type(v) is float and 0.0 < v < math.inf for v in vals)
