"""Control vector (eq 6, squared volts) <-> thruster voltages.

Eq 6: u = (v_x|v_x|, v_blr|v_blr|, v_slr|v_slr|) with
v_x|v_x| = (v_ls|v_ls| + v_rs|v_rs|)/2. Forward: v = sgn(u) sqrt(|u|),
v_ls = v_rs = v_x, each voltage clipped to [-v_max, v_max] (per thruster).
"""

from __future__ import annotations

import math

__all__ = ["signed_sqrt", "clip", "to_voltages", "to_control",
           "is_saturated"]


def signed_sqrt(q):
    """sgn(q) sqrt(|q|): squared volts (V^2) to volts (V)."""
    return math.copysign(math.sqrt(abs(q)), q) if q != 0.0 else 0.0


def clip(v, v_max):
    """Clip a voltage to [-v_max, v_max], V."""
    if v > v_max:
        return v_max
    if v < -v_max:
        return -v_max
    return v


def to_voltages(u, v_max):
    """Control vector -> the four horizontal voltages.

    Parameters
    ----------
    u : tuple of 3 floats
        (ux, ublr, uslr), V^2 (eq 6).
    v_max : float
        Voltage limit, V (> 0).

    Returns
    -------
    tuple of 4 floats
        (v_ls, v_rs, v_blr, v_slr), V, each in [-v_max, v_max].
    """
    vx = clip(signed_sqrt(u[0]), v_max)
    return (vx, vx, clip(signed_sqrt(u[1]), v_max),
            clip(signed_sqrt(u[2]), v_max))


def to_control(v_ls, v_rs, v_blr, v_slr):
    """Voltages (V) -> control vector (V^2), eq 6 (the inverse of
    :func:`to_voltages` wherever it does not clip)."""
    return (0.5 * (v_ls * abs(v_ls) + v_rs * abs(v_rs)),
            v_blr * abs(v_blr), v_slr * abs(v_slr))


def is_saturated(u, v_max):
    """True when some component of u (V^2) needs more than v_max volts."""
    lim = v_max * v_max
    return abs(u[0]) > lim or abs(u[1]) > lim or abs(u[2]) > lim
