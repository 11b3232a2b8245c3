"""Angles, rad."""

from __future__ import annotations

import math

_TWO_PI = 2.0 * math.pi


def wrap_pi(a_rad: float) -> float:
    """``a_rad`` wrapped to (-pi, pi], rad.

    ``fmod`` is exact, and so is the one correction by 2 pi (Sterbenz), so
    the result is the remainder of ``a_rad`` by the float 2 pi, to the bit.
    """
    a = math.fmod(a_rad, _TWO_PI)
    if a <= -math.pi:
        a += _TWO_PI
    elif a > math.pi:
        a -= _TWO_PI
    return a
