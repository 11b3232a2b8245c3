"""Cylinder shape test on a closed segment: Marco & Healey, Figure 4.

A segment is the cylinder when it

1. has a pixel count ``n`` within bounds (paper: ``n_cyl_min <= n <=
   n_max = 10``; a longer segment is a wall; see below for the bounds from
   the range);
2. lies in front of the tank walls: its central range is shorter, by at
   least ``front_margin_m``, than the mean range of both neighbouring
   segments in the same pass (the one before and the one after it in the
   scan). Both must exist: a segment cut by the start or end of a sweep pass
   has an unknown extent (it may be the middle of a wall), so it is never
   taken for the cylinder; the sector sweep is centred on the cylinder, so
   the cylinder always has both neighbours there;
3. has a central range closer than both its edges, by ``centre_margin_m``;
   the edges are the first and last *measured* pixels (a pixel replaced by
   ``r_bar`` says nothing about the shape).

The central range is the middle pixel's range for odd ``n`` and the mean of
the two middle pixels' ranges for even ``n``.

Test 1 has two forms (``TacticalParams.cylinder_test``):

- ``"fixed"``: the paper's bounds ``n_cyl_min <= n <= n_max``. The paper's
  n_max = 10 fits its own poses (2.1 m or more from the cylinder); facing the
  cylinder from closer, it spans more pixels than that and is never found.
- ``"range"`` (default): the bounds come from the range. A cylinder of radius
  r_cyl whose centre is D from the head subtends ``2 asin(r_cyl / D)``; a
  beam of width ``beam`` catches it over that plus ``beam``. D is taken from
  the segment itself, ``D = R_c + r_cyl`` with R_c its central range (the
  range the segment would have if it were the cylinder; the estimate's
  predicted range is off by the model error exactly when a fix is most
  needed). The angle between consecutive pixels in the nav frame is the head
  step plus the yaw between the pings, from the segment's own first and
  last pixels (each ping carries its gyro heading), so a vehicle that turns
  while it scans is judged right. The expected count ``n_exp = width /
  step`` then bounds n with the tolerances of :func:`count_bounds`.
"""

from __future__ import annotations

import math
import statistics

from tactical import compiled
from tactical.params import TacticalParams
from common.angles import wrap_pi
from tactical.segmentation import Segment

#: Reasons :func:`classify` gives; "cylinder" means the test passed.
REASONS = ("cylinder", "too_few", "too_many", "no_neighbour", "behind_neighbour", "not_convex")

#: `classify` with the "range" test compiled (tactical/_fit.c ``classify``, the
#: same comparisons on the same numbers; NotImplemented where this module's
#: lines must run), or None (`compiled.FIT_COMPILED` off): the Python lines
_classify_c = compiled.classify


def _edges(seg: Segment) -> tuple[float, float] | None:
    meas = seg.measured
    first = last = None
    for i, m in enumerate(meas):
        if m:
            first = i
            break
    if first is None:
        return None
    for i in range(len(meas) - 1, -1, -1):
        if meas[i]:
            last = i
            break
    return seg.pings[first][2], seg.pings[last][2]


def _edge_means(seg: Segment) -> tuple[float, float] | None:
    """Mean range of the outer measured pixels on each side: the first and
    last ``max(1, n_measured // 5)`` measured pixels (``"range"`` test)."""
    meas = [q[2] for q, m in zip(seg.pings, seg.measured) if m]
    if not meas:
        return None
    k = max(1, len(meas) // 5)
    return sum(meas[:k]) / k, sum(meas[-k:]) / k


def central_range(ranges: list) -> float:
    """Central range of a segment, m.

    Parameters
    ----------
    ranges : sequence of float, length n >= 1
        Pixel ranges in scan order, m.

    Returns
    -------
    float
        ``ranges[n // 2]`` for odd n, the mean of the two middle ranges for
        even n.
    """
    n = len(ranges)
    if n == 0:
        raise ValueError("central_range: empty segment")
    h = n // 2
    if n % 2:
        return ranges[h]
    return 0.5 * (ranges[h - 1] + ranges[h])


def apparent_width(D_m: float, r_cyl_m: float, beam_width_rad: float = 0.0) -> float:
    """Angle over which a beam catches a cylinder, rad.

    Parameters
    ----------
    D_m : float
        Distance from the sonar head to the cylinder's centre, m.
    r_cyl_m : float
        Cylinder radius, m.
    beam_width_rad : float
        Full beam width, rad.

    Returns
    -------
    float
        ``2 asin(r_cyl / D) + beam_width`` (``pi + beam`` when the head is
        at or inside the cylinder's radius).
    """
    if D_m <= r_cyl_m:
        return math.pi + beam_width_rad
    return 2.0 * math.asin(r_cyl_m / D_m) + beam_width_rad


def nav_step(seg: Segment, head_step_rad: float) -> float:
    """Mean nav-frame angle between consecutive stored pixels of a segment, rad.

    The nav-frame direction of a pixel is ``psi + bearing`` (eq 20); the
    step is ``|wrap(a_last - a_first)| / (n_stored - 1)``. With fewer than
    two stored pixels, or a vehicle whose yaw cancels the head's step to
    less than a quarter of it, ``max(step, head_step / 4)``.
    """
    pings = seg.pings
    if len(pings) < 2:
        return head_step_rad
    af = pings[0][3] + pings[0][1]
    al = pings[-1][3] + pings[-1][1]
    step = abs(wrap_pi(al - af)) / (len(pings) - 1)
    return max(step, 0.25 * head_step_rad)


def count_bounds(R_c_m: float, step_rad: float, p: TacticalParams) -> tuple[int, int]:
    """Pixel-count bounds of the ``"range"`` cylinder test.

    Parameters
    ----------
    R_c_m : float
        Central range of the segment, m.
    step_rad : float
        Nav-frame angle between consecutive pixels, rad (:func:`nav_step`).
    p : TacticalParams
        Uses r_cyl_m, beam_width_rad, n_cyl_min, cyl_count_tol_lo,
        cyl_count_tol_hi, cyl_count_slack.

    Returns
    -------
    (n_lo, n_hi) : tuple of int
        ``n_lo = max(n_cyl_min, floor(n_exp (1 - tol_lo)))``,
        ``n_hi = ceil(n_exp (1 + tol_hi)) + slack``, with
        ``n_exp = apparent_width(R_c + r_cyl) / step``.
    """
    n_exp = apparent_width(R_c_m + p.r_cyl_m, p.r_cyl_m, p.beam_width_rad) / step_rad
    n_lo = max(p.n_cyl_min, int(math.floor(n_exp * (1.0 - p.cyl_count_tol_lo))))
    n_hi = int(math.ceil(n_exp * (1.0 + p.cyl_count_tol_hi))) + p.cyl_count_slack
    return n_lo, max(n_lo, n_hi)


def classify(seg: Segment, n_cyl_min: int, n_max: int, front_margin_m: float,
             centre_margin_m: float, p: TacticalParams | None = None, noise_m: float = 0.0) -> str:
    """Figure 4 test of one segment.

    Parameters
    ----------
    seg : Segment
        A closed segment from :class:`~tactical.segmentation.Segmenter`.
    n_cyl_min, n_max : int
        Pixel count bounds (inclusive).
    front_margin_m : float
        Required margin in front of each neighbouring segment, m.
    centre_margin_m : float
        Required margin of the centre in front of both edges, m.
    p : TacticalParams, optional
        When given and ``p.cylinder_test == "range"``, the count bounds come
        from :func:`count_bounds` instead of ``n_cyl_min``, ``n_max``.
    noise_m : float
        ``"range"`` test: the range noise, m (the tactical level's pooled
        estimate). A segment whose nearest measured pixel is at an end is
        not convex only when that pixel is nearer than the median of the
        measured ranges by more than ``p.convex_end_sigmas * noise_m`` (default 0: any
        amount); at 5 cm noise the flat middle of a cylinder 2.5 m away
        often has its nearest pixel at an end.

    Returns
    -------
    str
        One of :data:`REASONS`: ``"cylinder"`` or why it is not one.
    """
    if _classify_c is not None and p is not None:
        why = _classify_c(seg, n_cyl_min, n_max, front_margin_m, centre_margin_m, p, noise_m)
        if why is not NotImplemented:
            return why
    return _classify_python(seg, n_cyl_min, n_max, front_margin_m, centre_margin_m, p, noise_m)


def _classify_python(seg: Segment, n_cyl_min: int, n_max: int, front_margin_m: float,
                     centre_margin_m: float, p: TacticalParams | None = None, noise_m: float = 0.0) -> str:
    """`classify` in Python (the reference)."""
    n = seg.n
    pings = seg.pings
    if n < 1 or not pings:
        return "too_few"
    if p is not None and p.cylinder_test == "range":
        if n > len(pings):
            return "too_many"            # longer than the stored maximum: a wall
        rc = central_range([q[2] for q in pings])
        n_lo, n_hi = count_bounds(rc, nav_step(seg, p.head_step_rad), p)
    else:
        n_lo, n_hi = n_cyl_min, n_max
    if n < n_lo:
        return "too_few"
    if n > n_hi:
        return "too_many"
    h = n // 2
    if n % 2:
        rc = pings[h][2]
    else:
        rc = 0.5 * (pings[h - 1][2] + pings[h][2])
    prev_r, next_r = seg.prev_r_m, seg.next_r_m
    if prev_r is None or next_r is None:
        return "no_neighbour"
    if not (rc + front_margin_m < prev_r and rc + front_margin_m < next_r):
        return "behind_neighbour"
    if p is not None and p.cylinder_test == "range":
        meas = [q[2] for q, m in zip(pings, seg.measured) if m]
        if len(meas) >= 4 and min(meas) in (meas[0], meas[-1]) \
                and min(meas) < statistics.median(meas) - p.convex_end_sigmas * noise_m:
            return "not_convex"          # nearest at an end: part of one (cut by a pass end) or a slope
        edges = _edge_means(seg)
        margin = centre_margin_m - p.convex_tol_m
    else:
        edges = _edges(seg)
        margin = centre_margin_m
    if edges is None or not (rc + margin < edges[0] and rc + margin < edges[1]):
        return "not_convex"
    return "cylinder"


def is_cylinder(seg: Segment, p: TacticalParams) -> bool:
    """True when ``seg`` passes Figure 4 with the parameters ``p``."""
    return classify(seg, p.n_cyl_min, p.n_max, p.front_margin_m, p.centre_margin_m, p) == "cylinder"
