"""Cylinder shape test on a closed segment: Marco & Healey, Figure 4.

A segment is the cylinder when it

1. has a pixel count ``n`` with ``n_cyl_min <= n <= n_max`` (paper:
   n_max = 10; a longer segment is a wall);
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
"""

from __future__ import annotations

from tactical.params import TacticalParams
from tactical.segmentation import Segment

#: Reasons :func:`classify` gives; "cylinder" means the test passed.
REASONS = ("cylinder", "too_few", "too_many", "no_neighbour", "behind_neighbour", "not_convex")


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


def classify(seg: Segment, n_cyl_min: int, n_max: int, front_margin_m: float,
             centre_margin_m: float) -> str:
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

    Returns
    -------
    str
        One of :data:`REASONS`: ``"cylinder"`` or why it is not one.
    """
    n = seg.n
    if n < n_cyl_min:
        return "too_few"
    if n > n_max:
        return "too_many"
    pings = seg.pings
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
    edges = _edges(seg)
    if edges is None or not (rc + centre_margin_m < edges[0] and rc + centre_margin_m < edges[1]):
        return "not_convex"
    return "cylinder"


def is_cylinder(seg: Segment, p: TacticalParams) -> bool:
    """True when ``seg`` passes Figure 4 with the parameters ``p``."""
    return classify(seg, p.n_cyl_min, p.n_max, p.front_margin_m, p.centre_margin_m) == "cylinder"
