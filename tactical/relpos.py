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
from tactical import compiled
from tactical.cylinder import apparent_width
from tactical.params import TacticalParams
from tactical.segmentation import Segment

#: the compiled fit's loop (tactical/_fit.c), or None (the Python reference runs)
_fit_c = compiled.fit
#: the compiled pixels of `fit_position` (tactical/_fit.c), or None
_pixels_c = compiled.pixels
#: the compiled edge walk (tactical/_fit.c: `_edge_python`), or None
_edge_c = compiled.edge_walk
#: the compiled `cylinder_fix` (tactical/_fit.c: `_cylinder_fix_python`), or None
_cylinder_fix_c = compiled.cylinder_fix

#: Outcomes of :func:`cylinder_fix`.
FIX_OUTCOMES = ("fit", "eq20", "unfit", "partial")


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


def model_range(hx: float, hy: float, a_rad: float, half_beam_rad: float, r_cyl_m: float) -> float | None:
    """:func:`beam_first_return`, continued past the cylinder's edge.

    A beam that misses the cylinder gets the range of its nearest ray's
    closest approach plus the distance by which that ray misses the
    surface, ``D cos(alpha) + (D |sin(alpha)| - r_cyl)``: equal to the first
    return at the grazing ray and growing as the beam misses by more. So a
    fit's cost stays continuous when a pixel's beam moves off the
    cylinder's edge, instead of that pixel dropping out of it (which made
    fits toggle between two sets of pixels and never settle). None only
    with the head at or inside the cylinder's radius.
    """
    dx, dy = -hx, -hy
    D = math.hypot(dx, dy)
    if D <= r_cyl_m:
        return None
    d = wrap_pi(a_rad - math.atan2(dy, dx))
    al = 0.0 if abs(d) <= half_beam_rad else d - math.copysign(half_beam_rad, d)
    if abs(al) >= 0.5 * math.pi:
        return D + (D - r_cyl_m)                 # pointing away: as missing by the full distance
    s = D * math.sin(al)
    q = r_cyl_m * r_cyl_m - s * s
    if q >= 0.0:
        return D * math.cos(al) - math.sqrt(q)
    return D * math.cos(al) + (abs(s) - r_cyl_m)


def _edge(raw: list, k: int, step: int, r_seg_m: float, dr_m: float, r_max_m: float, beyond_m: float):
    """One side of :func:`edge_bearing`, walking from raw[k] by ``step``:
    (outermost ping that saw the segment's object, first of two pings that
    saw past it) or None. Compiled (tactical/_fit.c ``edge_walk``, the same
    answer) where it is built; it declines where `_edge_python` would raise
    or compare another type than a float."""
    if _edge_c is not None:
        got = _edge_c(raw, k, step, r_seg_m, dr_m, r_max_m, beyond_m)
        if got is not NotImplemented:
            return got
    return _edge_python(raw, k, step, r_seg_m, dr_m, r_max_m, beyond_m)


def _edge_python(raw: list, k: int, step: int, r_seg_m: float, dr_m: float, r_max_m: float, beyond_m: float):
    """`_edge` in Python (the reference)."""
    def kind(q: tuple) -> int:
        r = q[2]
        if 0.0 < r <= r_max_m and abs(r - r_seg_m) <= dr_m:
            return 1                            # sees the segment's object
        if r_seg_m + beyond_m < r <= r_max_m:
            return -1                           # sees past it
        return 0                                # no return, something in front (a false range), or a
                                                # range the object's grazing edge may give under noise
    kinds = [kind(q) for q in raw]
    on = raw[k]
    pending = None
    k += step
    while 0 <= k < len(raw):
        c = kinds[k]
        if c == 1:
            on, pending = raw[k], None
        elif c == -1:
            if pending is None:
                pending = raw[k]
            else:
                # two returns from beyond: the edge is passed, unless two agreeing
                # returns follow (then these were two false ranges on the object)
                seen = []
                m = k + step
                while 0 <= m < len(raw) and len(seen) < 2:
                    if kinds[m] != 0:
                        seen.append(kinds[m])
                    m += step
                if seen != [1, 1]:
                    return on, pending
                pending = None
        k += step
    return None


def edge_bearing(seg: Segment, dr_m: float, r_max_m: float,
                 r_cyl_m: float = 0.0) -> tuple[float, float, float, float] | None:
    """Nav-frame direction of a cylinder segment's centre from its bracketed edges.

    Walking out from the segment's central ping on each side through the
    raw pings (``Segment.raw``, ranges as measured), the edge lies between
    the outermost ping whose range agrees with the segment's mean range
    (within ``dr_m``: the beam caught the object) and the first of two
    pings, before any further agreeing one, whose ranges are beyond it by
    more than ``r_cyl_m + dr_m`` (the beam passed it: a cylinder's grazing
    edge returns up to r_cyl beyond its nearest point, and a noisy edge
    pixel there is not taken for a miss) and that are not followed by two
    more agreeing returns (else they were two false ranges on the object).
    A single return from beyond, or no return, between pings that saw the
    object is not taken for the edge, and a false range that agrees with the
    object beyond the edge is not taken for part of it, whatever the
    segmentation made of them. The edge is taken at the middle
    of its bracket, the centre at the middle of the two edges. With clean
    pings the brackets are one head step wide and the centre is the mean of
    the first and last pixels' directions.

    Parameters
    ----------
    seg : Segment
        A closed segment (with ``raw``).
    dr_m : float
        Agreement band, m (``TacticalParams.dr_m``).
    r_max_m : float
        Largest feasible range, m.
    r_cyl_m : float
        Cylinder radius, m.

    Returns
    -------
    (a_rad, var_rad2, width_rad, slack_rad) or None
        ``a``: the centre's nav-frame direction (wrapped), rad; ``var``: its
        variance if each edge is uniform in its bracket, ``(w1^2 + w2^2) /
        48`` with w1, w2 the bracket widths, rad^2; ``width``: the angle
        between the two edge estimates, rad (compare with
        :func:`tactical.cylinder.apparent_width`); ``slack``: by how much
        the true width may differ from it, ``(w1 + w2) / 2``, rad. None
        without raw pings,
        or when a side has no two returns from beyond the object (the
        segment touches a pass end).
    """
    raw = seg.raw
    if not raw:
        return None
    c = seg.raw_first + len(seg.pings) // 2
    if c >= len(raw):
        return None
    r_seg = seg.r_mean_m
    s1 = _edge(raw, c, -1, r_seg, dr_m, r_max_m, r_cyl_m + dr_m)
    s2 = _edge(raw, c, 1, r_seg, dr_m, r_max_m, r_cyl_m + dr_m)
    if s1 is None or s2 is None:
        return None
    (on1, off1), (on2, off2) = s1, s2
    a_on1, a_off1 = on1[3] + on1[1], off1[3] + off1[1]
    a_on2, a_off2 = on2[3] + on2[1], off2[3] + off2[1]
    d1 = wrap_pi(a_off1 - a_on1)
    d2 = wrap_pi(a_off2 - a_on2)
    e1 = a_on1 + 0.5 * d1
    e2 = a_on2 + 0.5 * d2
    de = wrap_pi(e2 - e1)
    return wrap_pi(e1 + 0.5 * de), (d1 * d1 + d2 * d2) / 48.0, abs(de), 0.5 * (abs(d1) + abs(d2))


def fit_position(seg: Segment, T_s: float, X0_m: float, Y0_m: float, vel: tuple[float, float],
                 x_s_m: float, y_s_m: float, r_cyl_m: float, beam_width_rad: float,
                 outlier_m: float = 0.15, iterations: int = 30, psi_T_rad: float | None = None,
                 bearing: tuple[float, float] | None = None,
                 sigma_r_m: float = 0.05) -> tuple[float, float, int, float, float] | None:
    """Vehicle position at T from every measured pixel of a cylinder segment.

    The geometry of eqs 19-20 applied to each pixel instead of the central
    one: pixel i, pinged at t_i with heading psi_i along nav direction
    ``a_i = psi_i + bearing_i``, came from the head at
    ``P + V (t_i - T) + h(psi_i) (x_s, y_s)`` (P the position at T sought, V
    the estimate's nav-frame velocity) and its range is the first return of
    the beam (:func:`model_range`: the first return, continued past the
    cylinder's edge). Gauss-Newton on the range residuals, from the eq 20
    fix (X0, Y0), with the step halved while it does not lower the cost. When the fit has settled, the pixel
    with the largest range residual is dropped if that residual exceeds
    ``outlier_m`` and the fit is redone from there, until no residual does
    (a false range that slipped into the segment cannot pull the fix).

    The ranges see the fix along the line of sight well and across it
    poorly: the range profile is flat at the cylinder's centre. With
    ``bearing = (a, var)`` (:func:`edge_bearing`) the cost also holds the
    direction from the head at T (heading ``psi_T_rad``) to the cylinder's
    centre, weighted ``sigma_r^2 / var``, so that the cross-range part of
    the fix comes mostly from the segment's edges.

    Returns
    -------
    (X_m, Y_m, n_used, ssr_m2, gdop) or None
        ``ssr_m2`` is the sum of the squared range residuals of the used
        pixels at the solution, m^2, and ``gdop`` the mean of the diagonal
        of (J^T J + w g g^T)^-1 (J the ranges' derivatives by X, Y; g the
        bearing's and w its weight, 0 without ``bearing``; in m^2/m^2):
        with independent range errors of variance sigma_r^2 the fix's
        variance per axis is sigma_r^2 gdop (the Gauss-Newton covariance),
        and ssr_m2 / (n_used - 2) estimates sigma_r^2 (n_used - 1 with the
        bearing). None when fewer than 3 pixels (2 with ``bearing``) can be
        used or the solution does not settle within ``iterations`` steps;
        the caller then keeps the eq 20 fix.
    """
    pix = _pixels_c(seg.pings, seg.measured, T_s, vel, x_s_m, y_s_m) if _pixels_c is not None else NotImplemented
    if pix is NotImplemented:
        pix = _pixels_python(seg, T_s, vel, x_s_m, y_s_m)
    n_min = 2 if bearing is not None else 3
    if len(pix) < n_min:
        return None
    hb = 0.5 * beam_width_rad
    bear = None
    if bearing is not None:
        pT = psi_T_rad if psi_T_rad is not None else seg.pings[len(seg.pings) // 2][3]
        cT, sT = math.cos(pT), math.sin(pT)
        hox, hoy = cT * x_s_m - sT * y_s_m, sT * x_s_m + cT * y_s_m
        a_b, var_b = bearing
        bear = (a_b, sigma_r_m * sigma_r_m / max(var_b, 1e-12), hox, hoy)
    if _fit_c is not None:
        f = _fit_c(pix, X0_m, Y0_m, hb, r_cyl_m, n_min, outlier_m, iterations, bear)
        if f is not NotImplemented:
            return f
    return _fit_core_python(pix, X0_m, Y0_m, hb, r_cyl_m, n_min, outlier_m, iterations, bear)


def _pixels_python(seg: Segment, T_s: float, vel: tuple, x_s_m: float, y_s_m: float) -> list:
    """`fit_position`'s pixels in Python (the reference; compiled:
    tactical/_fit.c ``pixels``): each measured ping as (the head's offset at
    T in X and Y, m, its beam's nav direction, rad, its range, m)."""
    pix = []
    for (t, b, r, psi), m in zip(seg.pings, seg.measured):
        if not m:
            continue
        c, s = math.cos(psi), math.sin(psi)
        ox = c * x_s_m - s * y_s_m + vel[0] * (t - T_s)
        oy = s * x_s_m + c * y_s_m + vel[1] * (t - T_s)
        pix.append((ox, oy, psi + b, r))
    return pix


def _fit_core_python(pix: list, X0_m: float, Y0_m: float, hb: float, r_cyl_m: float, n_min: int,
                     outlier_m: float, iterations: int, bear: tuple | None):
    """The Gauss-Newton loop of :func:`fit_position` (the Python reference of
    its compiled twin, tactical/_fit.c ``fit``).

    ``pix``: the used pixels, each (ox, oy, a, r): the head's offset from the
    vehicle's position at T, m, the beam's nav-frame direction, rad, the
    range, m; ``hb``: the half beam width, rad; ``n_min``: the fewest pixels
    a fit needs; ``bear``: None, or the edge bearing's term (a_b, rad, its
    weight w_b, the head's offset at T hox, hoy, m). Returns what
    :func:`fit_position` returns.
    """
    h = 1e-5
    if bear is not None:
        a_b, w_b, hox, hoy = bear

    def terms(X: float, Y: float, use: list):
        """Normal equations, the range SSR and the cost at (X, Y)."""
        jtj00 = jtj01 = jtj11 = jtr0 = jtr1 = ssr = 0.0
        used = 0
        for k in use:
            ox, oy, a, r = pix[k]
            rho = model_range(X + ox, Y + oy, a, hb, r_cyl_m)
            if rho is None:
                continue
            rx = model_range(X + h + ox, Y + oy, a, hb, r_cyl_m)
            ry = model_range(X + ox, Y + h + oy, a, hb, r_cyl_m)
            if rx is None or ry is None:
                continue
            res = r - rho
            gx, gy = (rx - rho) / h, (ry - rho) / h
            jtj00 += gx * gx
            jtj01 += gx * gy
            jtj11 += gy * gy
            jtr0 += gx * res
            jtr1 += gy * res
            ssr += res * res
            used += 1
        cost = ssr
        if bear is not None:
            # direction from the head at T to the cylinder's centre (at the origin)
            def ang(x: float, y: float) -> float:
                return math.atan2(-(y + hoy), -(x + hox))
            a0 = ang(X, Y)
            res = wrap_pi(a_b - a0)
            gx = wrap_pi(ang(X + h, Y) - a0) / h
            gy = wrap_pi(ang(X, Y + h) - a0) / h
            jtj00 += w_b * gx * gx
            jtj01 += w_b * gx * gy
            jtj11 += w_b * gy * gy
            jtr0 += w_b * gx * res
            jtr1 += w_b * gy * res
            cost += w_b * res * res
        return jtj00, jtj01, jtj11, jtr0, jtr1, ssr, used, cost

    def residuals(X: float, Y: float, use: list) -> list:
        out = []
        for k in use:
            ox, oy, a, r = pix[k]
            rho = model_range(X + ox, Y + oy, a, hb, r_cyl_m)
            if rho is not None:
                out.append((abs(r - rho), k))
        return out

    X, Y = X0_m, Y0_m
    use = list(range(len(pix)))
    while True:
        settled = False
        its = 0
        while its < iterations:
            its += 1
            jtj00, jtj01, jtj11, jtr0, jtr1, ssr, used, cost = terms(X, Y, use)
            det = jtj00 * jtj11 - jtj01 * jtj01
            if used < n_min or det <= 1e-12:
                return None
            dX = (jtj11 * jtr0 - jtj01 * jtr1) / det
            dY = (jtj00 * jtr1 - jtj01 * jtr0) / det
            lam = 1.0
            for _ in range(6):
                if terms(X + lam * dX, Y + lam * dY, use)[7] <= cost:
                    break
                lam *= 0.5
            else:
                # no step along the Gauss-Newton direction lowers the cost: at
                # the minimum (the model range has kinks at the beam's edge)
                settled = True
                break
            X += lam * dX
            Y += lam * dY
            if math.hypot(lam * dX, lam * dY) < 1e-4:
                settled = True
                break
        if not settled:
            return None
        worst = max(residuals(X, Y, use), default=None)
        if worst is None or worst[0] <= outlier_m or len(use) <= n_min:
            break
        use.remove(worst[1])               # reject the worst pixel and refit from here
    jtj00, jtj01, jtj11, _, _, ssr, used, _ = terms(X, Y, use)
    det = jtj00 * jtj11 - jtj01 * jtj01
    if used < n_min or det <= 1e-12:
        return None
    return X, Y, used, ssr, 0.5 * (jtj00 + jtj11) / det


def cylinder_fix(seg: Segment, p: TacticalParams, vel: tuple[float, float] = (0.0, 0.0),
                 sigma_r_m: float = 0.05):
    """The fix of a cylinder segment, as the tactical level takes it
    (:func:`_cylinder_fix_python`, the reference). Compiled
    (tactical/_fit.c ``cylinder_fix``, the same bits: the whole of it on the
    segment's and the parameters' numbers) where it is built; it declines
    where the reference would raise or meets a value of another type than
    the level gives it, and the reference runs. It reads every attribute
    first, so only for a Segment and TacticalParams themselves (a
    subclass's property would see other reads than the reference's)."""
    if _cylinder_fix_c is not None and type(seg) is Segment and type(p) is TacticalParams:
        got = _cylinder_fix_c(seg, p, vel, sigma_r_m)
        if got is not NotImplemented:
            return got
    return _cylinder_fix_python(seg, p, vel, sigma_r_m)


def _cylinder_fix_python(seg: Segment, p: TacticalParams, vel: tuple[float, float] = (0.0, 0.0),
                         sigma_r_m: float = 0.05):
    """The fix of a cylinder segment, as the tactical level takes it.

    Eqs 19-20 from the central ping (``segment_centre``); with
    ``p.fix_method == "fit"`` then :func:`fit_position` from there, with the
    edge bearing (:func:`edge_bearing`) in its cost when
    ``p.fit_bearing_prior``. Segment integrity (``"fit"`` method with the
    edge bearing): the segment's bracketed angular width is compared with
    the width a cylinder at its central range spans
    (:func:`tactical.cylinder.apparent_width`): when even the widest width
    the brackets allow (width plus slack, :func:`edge_bearing`) is below
    ``p.fix_extent_min_frac`` of it, the segment saw part of the cylinder
    only (an edge cut off by drop-outs or false ranges) and gives no fix;
    otherwise any mismatch beyond the slack, x, adds ``x^2 / 4`` to the
    bearing's variance (one of the two edges is off by x, the centre by
    x / 2). A segment whose edges cannot be bracketed at all is refused the
    same way.

    Parameters
    ----------
    seg : Segment
        A segment that passed Figure 4.
    p : TacticalParams
    vel : (float, float)
        The estimate's nav-frame velocity, m/s (the fit moves each pixel's
        head position by it).
    sigma_r_m : float
        Range noise the fit weighs the ranges against the edge bearing with, m.

    Returns
    -------
    (outcome, T_s, X_m, Y_m, psi_rad, fit, with_bearing)
        ``outcome`` one of :data:`FIX_OUTCOMES`: ``"fit"`` (X, Y from the
        fit; ``fit`` its tuple), ``"eq20"`` (X, Y from eqs 19-20: the
        ``"centre"`` method, or a fit that did not settle; ``fit`` None),
        ``"unfit"`` (the fit settled more than ``fit_max_shift_m`` from the
        eq 20 fix: no fix) or ``"partial"`` (no fix, see above). T and psi
        are the detection time and the gyro heading there; ``with_bearing``
        whether the fit held the edge bearing.
    """
    T, R, psi_s, psi = segment_centre(seg, p.bearing_from_edges)
    X, Y = vehicle_position(R, psi_s, psi, p.x_s_m, p.y_s_m, p.r_cyl_m)
    if p.fix_method != "fit":
        return "eq20", T, X, Y, psi, None, False
    bearing = None
    if p.fit_bearing_prior:
        eb = edge_bearing(seg, p.dr_m, p.r_max_m, p.r_cyl_m)
        if eb is None:
            # an edge that cannot be bracketed (false ranges and drop-outs all
            # the way to the end of the raw pings): the segment's extent is unknown
            return "partial", T, X, Y, psi, None, True
        a, var, width, slack = eb
        w_exp = apparent_width(R + p.r_cyl_m, p.r_cyl_m, p.beam_width_rad)
        if width + slack < p.fix_extent_min_frac * w_exp:
            return "partial", T, X, Y, psi, None, True
        x = max(0.0, abs(width - w_exp) - slack)
        bearing = (a, var + 0.25 * x * x)
    f = fit_position(seg, T, X, Y, vel, p.x_s_m, p.y_s_m, p.r_cyl_m, p.beam_width_rad, p.fit_outlier_m,
                     p.fit_iterations, psi, bearing, sigma_r_m)
    wb = bearing is not None
    if f is None:
        return "eq20", T, X, Y, psi, None, wb
    if math.hypot(f[0] - X, f[1] - Y) > p.fit_max_shift_m:
        return "unfit", T, f[0], f[1], psi, f, wb
    return "fit", T, f[0], f[1], psi, f, wb
