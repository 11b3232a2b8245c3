"""Relative position from a cylinder detection (Marco & Healey eqs 19, 20)
and the sonar scan direction between fixes (eq 21).

Navigation frame: origin at the cylinder centre, X along heading 0, Y along
heading 90 deg; psi increases clockwise seen from above, so a body vector
(x, y) maps to the nav frame by ``h(psi) = [[c, -s], [s, c]]`` and a beam at
body-relative bearing psi_s points along nav direction ``psi + psi_s``.
"""

from __future__ import annotations

import math

from tactical.segmentation import Segment

_TWO_PI = 2.0 * math.pi


def wrap_pi(a_rad: float) -> float:
    """Wrap an angle to (-pi, pi], rad.

    The same algorithm as common.angles.wrap_pi, bit for bit
    (tests/test_common.py); this level keeps its copy until its modules move
    onto common/ (another branch edits them now).
    """
    a = math.fmod(a_rad, _TWO_PI)
    if a <= -math.pi:
        a += _TWO_PI
    elif a > math.pi:
        a -= _TWO_PI
    return a


def vehicle_position(R_m: float, psi_s_rad: float, psi_rad: float, x_s_m: float, y_s_m: float,
                     r_cyl_m: float) -> tuple[float, float]:
    """Vehicle position at detection time T, eqs 19 and 20.

    ``R_v = -(r_s + R_cyl)``, ``r_s = h(psi) (x_s, y_s)``,
    ``R_cyl = (R + r_cyl) (cos(psi + psi_s), sin(psi + psi_s))``.

    Parameters
    ----------
    R_m : float
        Sonar range to the cylinder surface at T, m.
    psi_s_rad : float
        Body-relative beam bearing at T, rad.
    psi_rad : float
        Gyro heading at T, rad.
    x_s_m, y_s_m : float
        Sonar head position in body coordinates, m.
    r_cyl_m : float
        Cylinder radius, m.

    Returns
    -------
    (X_v_m, Y_v_m) : tuple of float
        Position of the vehicle's body origin in the nav frame, m.
    """
    c = math.cos(psi_rad)
    s = math.sin(psi_rad)
    # eq 19: r_s = h(psi) (x_s, y_s)
    rs_x = c * x_s_m - s * y_s_m
    rs_y = s * x_s_m + c * y_s_m
    # eq 20
    d = R_m + r_cyl_m
    a = psi_rad + psi_s_rad
    return -(rs_x + d * math.cos(a)), -(rs_y + d * math.sin(a))


def scan_direction(X_hat_m: float, Y_hat_m: float, psi_rad: float, x_s_m: float,
                   y_s_m: float) -> float:
    """Body-relative bearing from the sonar head to the cylinder, eq 21.

    ``psi_sd = atan2(-(Y^ + x_s sin psi + y_s cos psi),
    -(X^ + x_s cos psi - y_s sin psi)) - psi``, wrapped to (-pi, pi]. The
    printed X term reads ``+ y_s sin psi``; the rotation h(psi) of eq 19
    gives ``- y_s sin psi`` (docs/MODEL.md section 5), used here.

    Parameters
    ----------
    X_hat_m, Y_hat_m : float
        Estimated vehicle position (execution level), m.
    psi_rad : float
        Gyro heading, rad.
    x_s_m, y_s_m : float
        Sonar head position in body coordinates, m.

    Returns
    -------
    float
        Scan direction psi_sd, rad, in (-pi, pi].
    """
    c = math.cos(psi_rad)
    s = math.sin(psi_rad)
    ay = -(Y_hat_m + x_s_m * s + y_s_m * c)
    ax = -(X_hat_m + x_s_m * c - y_s_m * s)
    return wrap_pi(math.atan2(ay, ax) - psi_rad)


def segment_centre(seg: Segment, bearing_from_edges: bool = True) -> tuple[float, float, float, float]:
    """Detection time and geometry of a cylinder segment.

    Parameters
    ----------
    seg : Segment
        The cylinder segment (n >= 1 stored pixels).
    bearing_from_edges : bool
        True: psi_s(T) from the mean of the nav-frame beam directions of the
        first and last pixels, referred to psi(T). False: the central
        pixel's bearing (the two middle ones' mean for even n).

    Returns
    -------
    (T_s, R_m, psi_s_rad, psi_rad) : tuple of float
        T: time of the central ping (the mean of the two middle pings' times
        for even n); R: central range; psi_s: beam bearing at T in
        (-pi, pi]; psi: gyro heading at T (wrap-safe mean for even n).
    """
    pings = seg.pings
    n = len(pings)
    if n == 0:
        raise ValueError("segment_centre: empty segment")
    h = n // 2
    if n % 2:
        T, b, R, psi = pings[h]
    else:
        t0, b0, r0, p0 = pings[h - 1]
        t1, b1, r1, p1 = pings[h]
        T = 0.5 * (t0 + t1)
        R = 0.5 * (r0 + r1)
        psi = wrap_pi(p0 + 0.5 * wrap_pi(p1 - p0))
        b = wrap_pi(b0 + 0.5 * wrap_pi(b1 - b0))
    if bearing_from_edges:
        _, bf, _, pf = pings[0]
        _, bl, _, pl = pings[-1]
        af = pf + bf
        al = pl + bl
        mid = af + 0.5 * wrap_pi(al - af)
        b = wrap_pi(mid - psi)
    return T, R, b, psi
