"""The Tritech ST1000 profiling sonar (Marco & Healey section 4): head stepping, ray casting, noise.

Conventions
-----------
Body frame: x forward, y to starboard; bearings are body-relative, measured
clockwise seen from above (from x towards y), in (-pi, pi].  "Clockwise"
therefore means *increasing* bearing.  The beam's nav-frame direction is
``psi + bearing`` (as in eq 20).

Head
----
The stepper motor has a resolution ``min_step_rad`` (0.9 deg): the head's
position is an integer number of motor steps, bearing = steps * min_step.
Each ping is made at the head's current bearing, then the head moves one
``step`` (a positive multiple of the motor step) for the next ping:

- ``continuous``: clockwise, wrapping through +-pi.
- ``sector``: back and forth between the edges center -+ width/2 (rounded to
  the motor grid).  A step that would pass an edge stops *at* the edge (the
  edge is pinged) and the sweep reverses there.  If the head is outside the
  sector when the mode is set, it slews to the nearer edge before the next
  ping (slew time neglected) and sweeps from there towards the other edge.
  Width 0: the head stays at the centre bearing.
- ``off``: no pings; the head stays where it is.

Repeating the current command changes nothing (the sweep is not restarted).

Range
-----
``n_rays`` rays spread evenly across ``beam_width_rad`` are cast from the head
position against the cylinder (a circle of radius r_cyl at the nav origin) and
the four walls; the nearest hit over all rays is the first return, so the
cylinder's acoustic shadow on the wall follows.  Beyond ``max_range_m``: no
return (range 0).  Then the noise model: with probability ``dropout_prob``
the range is 0; else with probability ``false_range_prob`` a uniform false
range in (0, max_range); else the range plus N(0, range_noise_m^2), and 0 if
that is not in (0, max_range].
"""

from __future__ import annotations

import math

import numpy as np

from sim import dynamics
from sim.draws import NormalDraws, UniformDraws
from sim.scenario import SonarParams

__all__ = ["SonarHead", "ray_range", "beam_range", "beam_range_python", "ray_offsets", "SonarNoise", "HEAD_MODES"]

HEAD_MODES = ("off", "continuous", "sector")
_INF = math.inf
_TWO_PI = 2.0 * math.pi


def ray_range(px: float, py: float, theta: float, bounds: tuple[float, float, float, float],
              r_cyl: float) -> float:
    """Distance from (px, py) along nav direction theta to the first surface, m.

    Parameters
    ----------
    px, py : float
        Ray origin in the nav frame, m (inside the walls).
    theta : float
        Ray direction, rad, clockwise from X (direction (cos, sin)).
    bounds : (X_min, X_max, Y_min, Y_max)
        Tank walls, m.
    r_cyl : float
        Radius of the cylinder at the origin, m.

    Returns
    -------
    float
        Distance to the nearest of the cylinder and the walls (inf if none).
    """
    dx = math.cos(theta)
    dy = math.sin(theta)
    best = _INF
    # cylinder: |p + t d|^2 = r^2 -> t^2 + 2 b t + c = 0, b = p.d, c = |p|^2 - r^2
    b = px * dx + py * dy
    c = px * px + py * py - r_cyl * r_cyl
    disc = b * b - c
    if disc >= 0.0 and c > 0.0:
        t = -b - math.sqrt(disc)
        if t > 0.0:
            best = t
    x0, x1, y0, y1 = bounds
    if dx > 1e-15:
        t = (x1 - px) / dx
        if t < best:
            best = t
    elif dx < -1e-15:
        t = (x0 - px) / dx
        if t < best:
            best = t
    if dy > 1e-15:
        t = (y1 - py) / dy
        if t < best:
            best = t
    elif dy < -1e-15:
        t = (y0 - py) / dy
        if t < best:
            best = t
    return best


def ray_offsets(beam_width_rad: float, n_rays: int) -> tuple[float, ...]:
    """Angular offsets of the rays across the beam, rad (evenly spaced, edges included)."""
    if n_rays < 1:
        raise ValueError(f"n_rays must be >= 1, got {n_rays}")
    if n_rays == 1:
        return (0.0,)
    return tuple(-0.5 * beam_width_rad + beam_width_rad * i / (n_rays - 1) for i in range(n_rays))


def beam_range_python(px: float, py: float, theta: float, offsets: tuple[float, ...],
                      bounds: tuple[float, float, float, float], r_cyl: float, max_range_m: float) -> float:
    """First return of the beam: the nearest ray hit (`ray_range`), or 0 beyond max_range_m, m.

    The reference of the compiled `beam_range` (sim/_world.c: the same
    bits, tests/test_sim_tick_compiled.py).
    """
    best = _INF
    for off in offsets:
        t = ray_range(px, py, theta + off, bounds, r_cyl)
        if t < best:
            best = t
    return best if best <= max_range_m else 0.0


try:
    from sim._world import beam_range as _beam_range_compiled
except ImportError:       # not built (``make setup`` builds it): the Python cast
    _beam_range_compiled = None

#: ``beam_range(px, py, theta, offsets, bounds, r_cyl, max_range_m)``: the
#: beam's first return, m; the compiled sim/_world.c when built (and not
#: ``PHOENIX_SIM_COMPILED=0``), else `beam_range_python`. Arguments and
#: result as for `beam_range_python`.
beam_range = _beam_range_compiled if _beam_range_compiled is not None and dynamics.COMPILED \
    else beam_range_python


class SonarNoise:
    """Drop-outs, false ranges and Gaussian range noise (section 4: "drop outs and false ranges").

    Draws three numbers per ping (event, noise, false range) from its own
    stream, whatever happens, so the stream stays aligned.
    """

    def __init__(self, p: SonarParams, rng: np.random.Generator):
        self.p = p
        self._u = UniformDraws(rng)
        self._n = NormalDraws(rng)
        self._next_u, self._next_n = self._u.next, self._n.next
        #: the two streams' iterators (`sim.draws.NormalDraws.chain`), for the compiled world
        self.uniform_chain, self.normal_chain = self._u.chain, self._n.chain

    def apply(self, true_range_m: float) -> float:
        """Measured range for a true first-return range (0 = none), m."""
        p = self.p
        e = self._next_u()
        f = self._next_u()
        n = self._next_n()
        if e < p.dropout_prob:
            return 0.0
        if e < p.dropout_prob + p.false_range_prob:
            return f * p.max_range_m
        if true_range_m <= 0.0:
            return 0.0
        r = true_range_m + p.range_noise_m * n
        return r if 0.0 < r <= p.max_range_m else 0.0

    def garbage(self) -> float:
        """A uniform range in [0, max_range) (failed head, 'garbage' mode), m."""
        self._u.next()
        self._n.next()
        return self._u.next() * self.p.max_range_m


class SonarHead:
    """The stepped head: mode, bearing and the sweep (see the module docstring).

    Parameters
    ----------
    min_step_rad : float
        Motor resolution, rad; 2 pi must be a whole number of steps.
    initial_bearing_rad : float
        Start bearing (rounded to the grid), rad.
    """

    def __init__(self, min_step_rad: float, initial_bearing_rad: float = 0.0):
        n = _TWO_PI / min_step_rad
        if abs(n - round(n)) > 1e-6 or round(n) < 2:
            raise ValueError(f"min_step_rad={min_step_rad} must divide 2 pi into whole steps")
        self.q = min_step_rad
        self.n_steps = int(round(n))
        self.pos = int(math.floor(initial_bearing_rad / min_step_rad + 0.5))
        self.mode = "off"
        self._cmd: tuple = ("off", 0.0, 0.0, 0.0)
        self._k = 1
        self._lo = self._hi = 0
        self._dir = 1

    @property
    def bearing(self) -> float:
        """Current head bearing, body-relative, rad in (-pi, pi]."""
        w = math.remainder(self.pos * self.q, _TWO_PI)
        return math.pi if w <= -math.pi + 1e-12 else w

    def set(self, mode: str, center_rad: float, width_rad: float, step_rad: float) -> None:
        """Command the head (see the module docstring); repeating the command is a no-op.

        Raises
        ------
        ValueError
            Unknown mode, non-finite numbers, a step that is not a positive
            multiple of the motor step, or a width outside [0, 2 pi].
        """
        last = self._cmd
        if (mode == last[0] and center_rad == last[1] and width_rad == last[2] and step_rad == last[3]
                and type(center_rad) is float and type(width_rad) is float and type(step_rad) is float):
            return                  # the usual case: the command of the last tick again, floats
        if mode not in HEAD_MODES:
            raise ValueError(f"head mode must be one of {HEAD_MODES}, got {mode!r}")
        for name, x in (("center_rad", center_rad), ("width_rad", width_rad), ("step_rad", step_rad)):
            if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
                raise ValueError(f"{name} must be a finite number, got {x!r}")
        cmd = (mode, float(center_rad), float(width_rad), float(step_rad))
        if cmd == self._cmd:
            return
        if mode == "off":
            self.mode = "off"
            self._cmd = cmd
            return
        k = step_rad / self.q
        if not (round(k) >= 1 and abs(k - round(k)) < 1e-6):
            raise ValueError(f"step_rad={step_rad} is not a positive multiple of the "
                             f"{math.degrees(self.q):.4g} deg motor step")
        k = int(round(k))
        if mode == "continuous":
            self.pos %= self.n_steps
            self._k = k
            self.mode = mode
            self._cmd = cmd
            return
        if not 0.0 <= width_rad <= _TWO_PI + 1e-9:
            raise ValueError(f"width_rad must be in [0, 2 pi], got {width_rad}")
        lo = int(math.floor((center_rad - 0.5 * width_rad) / self.q + 0.5))
        hi = int(math.floor((center_rad + 0.5 * width_rad) / self.q + 0.5))
        span = hi - lo
        off = (self.pos - lo) % self.n_steps
        was_sector = self.mode == "sector"
        if off <= span:  # inside: keep sweeping, clockwise unless already reversing
            self.pos = lo + off
            d = self._dir if was_sector else 1
        elif self.n_steps - off <= off - span:  # nearer to the low edge (ahead, clockwise)
            self.pos = lo
            d = 1
        else:
            self.pos = hi
            d = -1
        if self.pos >= hi:
            d = -1
        elif self.pos <= lo:
            d = 1
        self._lo, self._hi, self._k, self._dir = lo, hi, k, d
        self.mode = mode
        self._cmd = cmd

    def advance(self) -> None:
        """Move one step after a ping."""
        if self.mode == "continuous":
            self.pos = (self.pos + self._k) % self.n_steps
        elif self.mode == "sector":
            lo, hi = self._lo, self._hi
            if lo == hi:
                self.pos = lo
                return
            nxt = self.pos + self._dir * self._k
            if nxt >= hi:
                nxt, self._dir = hi, -1
            elif nxt <= lo:
                nxt, self._dir = lo, 1
            self.pos = nxt
