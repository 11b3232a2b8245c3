"""Relative position from a cylinder detection (Marco & Healey eqs 19, 20)
and the sonar scan direction between fixes (eq 21).

Navigation frame: origin at the cylinder centre, X along heading 0, Y along
heading 90 deg; psi increases clockwise seen from above, so a body vector
(x, y) maps to the nav frame by ``h(psi) = [[c, -s], [s, c]]`` and a beam at
body-relative bearing psi_s points along nav direction ``psi + psi_s``.
"""

from __future__ import annotations

import math

from common.angles import wrap_pi
from tactical.segmentation import Segment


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


def beam_first_return(hx: float, hy: float, a_rad: float, half_beam_rad: float, r_cyl_m: float) -> float | None:
    """First return from the cylinder (at the origin) of a beam from the head.

    The beam is a fan of half-width ``half_beam_rad`` about nav direction
    ``a_rad`` from the head at (hx, hy). A ray at angle alpha from the line
    to the cylinder's centre (distance D) meets the circle at
    ``D cos(alpha) - sqrt(r^2 - D^2 sin^2(alpha))``, which grows with
    |alpha|; the first return is therefore the ray of the fan nearest to
    that line.

    Returns
    -------
    float or None
        The range, m, or None when no ray of the fan meets the cylinder.
    """
    dx, dy = -hx, -hy
    D = math.hypot(dx, dy)
    if D <= r_cyl_m:
        return None
    d = wrap_pi(a_rad - math.atan2(dy, dx))
    if abs(d) <= half_beam_rad:
        al = 0.0
    else:
        al = d - math.copysign(half_beam_rad, d)
    s = D * math.sin(al)
    q = r_cyl_m * r_cyl_m - s * s
    if q < 0.0:
        return None
    return D * math.cos(al) - math.sqrt(q)


def fit_position(seg: Segment, T_s: float, X0_m: float, Y0_m: float, vel: tuple[float, float],
                 x_s_m: float, y_s_m: float, r_cyl_m: float, beam_width_rad: float,
                 outlier_m: float = 0.15, iterations: int = 8) -> tuple[float, float, int, float, float] | None:
    """Vehicle position at T from every measured pixel of a cylinder segment.

    The geometry of eqs 19-20 applied to each pixel instead of the central
    one: pixel i, pinged at t_i with heading psi_i along nav direction
    ``a_i = psi_i + bearing_i``, came from the head at
    ``P + V (t_i - T) + h(psi_i) (x_s, y_s)`` (P the position at T sought, V
    the estimate's nav-frame velocity) and its range is the first return of
    the beam (:func:`beam_first_return`). Gauss-Newton on the range
    residuals, from the eq 20 fix (X0, Y0); pixels whose beam misses the
    cylinder at the current P, or whose residual exceeds ``outlier_m`` after
    the first step, are left out.

    Returns
    -------
    (X_m, Y_m, n_used, ssr_m2, gdop) or None
        ``ssr_m2`` is the sum of the squared range residuals of the used
        pixels at the solution, m^2, and ``gdop`` the mean of the diagonal
        of (J^T J)^-1 (J the ranges' derivatives by X, Y; dimensionless):
        with independent range errors of variance sigma^2 the fix's
        variance per axis is sigma^2 gdop (the Gauss-Newton covariance
        sigma^2 (J^T J)^-1), and ssr_m2 / (n_used - 2) estimates sigma^2.
        None when fewer than 3 pixels can be used or the solution does not
        settle; the caller then keeps the eq 20 fix.
    """
    pix = []
    for (t, b, r, psi), m in zip(seg.pings, seg.measured):
        if not m:
            continue
        c, s = math.cos(psi), math.sin(psi)
        ox = c * x_s_m - s * y_s_m + vel[0] * (t - T_s)
        oy = s * x_s_m + c * y_s_m + vel[1] * (t - T_s)
        pix.append((ox, oy, psi + b, r))
    if len(pix) < 3:
        return None
    hb = 0.5 * beam_width_rad
    X, Y = X0_m, Y0_m
    used = 0
    for it in range(iterations):
        jtj00 = jtj01 = jtj11 = jtr0 = jtr1 = ssr = 0.0
        used = 0
        h = 1e-5
        for ox, oy, a, r in pix:
            rho = beam_first_return(X + ox, Y + oy, a, hb, r_cyl_m)
            if rho is None:
                continue
            res = r - rho
            if it > 0 and abs(res) > outlier_m:
                continue
            rx = beam_first_return(X + h + ox, Y + oy, a, hb, r_cyl_m)
            ry = beam_first_return(X + ox, Y + h + oy, a, hb, r_cyl_m)
            if rx is None or ry is None:
                continue
            gx, gy = (rx - rho) / h, (ry - rho) / h
            jtj00 += gx * gx
            jtj01 += gx * gy
            jtj11 += gy * gy
            jtr0 += gx * res
            jtr1 += gy * res
            ssr += res * res
            used += 1
        det = jtj00 * jtj11 - jtj01 * jtj01
        if used < 3 or det <= 1e-12:
            return None
        dX = (jtj11 * jtr0 - jtj01 * jtr1) / det
        dY = (jtj00 * jtr1 - jtj01 * jtr0) / det
        X += dX
        Y += dY
        if math.hypot(dX, dY) < 1e-4:
            # the residuals and J of this last step are those at the solution
            # to within the 0.1 mm step just taken
            return X, Y, used, ssr, 0.5 * (jtj00 + jtj11) / det
    return None
