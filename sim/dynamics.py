"""Right-hand side of the simulated plant: Marco & Healey eqs 1-3, 5, 7, heave and thruster lag.

State vector (tuple of 13 floats, SI, radians)::

    0 u    surge rate, body x forward, m/s
    1 v    sway rate, body y starboard, m/s
    2 r    yaw rate, clockwise seen from above, rad/s
    3 X    nav-frame X (origin at the cylinder centre, X along heading 0), m
    4 Y    nav-frame Y (along heading 90 deg), m
    5 psi  heading, clockwise from X, rad (kept unwrapped in the state)
    6 w    heave rate, down positive, m/s
    7 d    depth, positive down, m
    8-12   shaft states Omega of (ls, rs, blr, slr, vert), V

Equations (constants are per unit mass where convenient)::

    M_x du/dt = -b_x u|u| + alpha_x (W_ls|W_ls| + W_rs|W_rs|)          eq 1
    M_y dv/dt = -b_y v|v| + alpha_y (W_blr|W_blr| + W_slr|W_slr|)      eq 2
    I_z dr/dt = -b_psi r|r| + alpha_psi (W_blr|W_blr| - W_slr|W_slr|)  eq 3
    (dX, dY, dpsi)/dt = h(psi) (u, v, r) + (X_c, Y_c, 0)               eqs 5, 7
    M_z dw/dt = -b_z w|w| + 2 alpha_z W_v|W_v| - B                      heave (ASSUMED)
    dd/dt = w
    dW_i/dt = a_i (V_i|V_i| - W_i|W_i|)                                 thruster lag

With Omega = V (no lag) eq 1's right side is ``2 alpha_x v_x|v_x|`` with
``v_x|v_x| = (v_ls|v_ls| + v_rs|v_rs|)/2``, as in the paper.

The current: eq 5 adds the paper's body-fixed current rates u_c to zdot.  A
tank current is fixed in the *nav* frame, so the world keeps it there,
(X_c, Y_c), and adds it to (dX, dY) directly; the body-fixed components that
eq 5 speaks of are ``(u_c, v_c) = h(psi)^T (X_c, Y_c)`` (reported by
World.truth).  No rotational current (r_c = 0).
"""

from __future__ import annotations

import math

from sim.params import PlantParams

__all__ = ["plant_constants", "rhs", "N_STATE"]

N_STATE = 13

_cos = math.cos
_sin = math.sin


def plant_constants(p: PlantParams, lag_a: tuple[float, float, float, float, float]) -> tuple[float, ...]:
    """Pack the plant's constants for :func:`rhs`.

    Parameters
    ----------
    p : PlantParams
        Plant coefficients.
    lag_a : tuple of 5 floats
        Lag coefficients a, 1/(V s), per thruster (ls, rs, blr, slr, vert).

    Returns
    -------
    tuple of 18 floats
        (1/M_x, b_x, 1/M_y, b_y, 1/I_z, b_psi, alpha_x, alpha_y, alpha_psi,
        1/M_z, b_z, alpha_z, B, a_ls, a_rs, a_blr, a_slr, a_vert).
    """
    return (
        1.0 / p.M_x_kg, p.b_x_kg_per_m, 1.0 / p.M_y_kg, p.b_y_kg_per_m, 1.0 / p.I_z_kg_m2, p.b_psi_kg_m2,
        p.alpha_x_N_per_V2, p.alpha_y_N_per_V2, p.alpha_psi_N_m_per_V2,
        1.0 / p.M_z_kg, p.b_z_kg_per_m, p.alpha_z_N_per_V2, p.net_buoyancy_N,
        *lag_a,
    )


def rhs(y: tuple, k: tuple, cmd: tuple) -> tuple:
    """Time derivative of the state (see the module docstring).

    Parameters
    ----------
    y : tuple of 13 floats
        State.
    k : tuple of 18 floats
        From :func:`plant_constants`.
    cmd : tuple of 7 floats
        (V|V| of ls, rs, blr, slr, vert in V^2, X_c, Y_c in m/s): held over
        the tick (zero-order hold of the voltages and the current).

    Returns
    -------
    tuple of 13 floats
        dy/dt.
    """
    u, v, r, _X, _Y, psi, w, _d, wl, wr, wb, ws, wv = y
    iMx, bx, iMy, by, iIz, bpsi, ax, ay, apsi, iMz, bz, az, buoy, al, ar, ab, as_, av = k
    ql, qr, qb, qs, qv, cX, cY = cmd
    tl = wl * abs(wl)
    tr = wr * abs(wr)
    tb = wb * abs(wb)
    ts = ws * abs(ws)
    tv = wv * abs(wv)
    c = _cos(psi)
    s = _sin(psi)
    return (
        (ax * (tl + tr) - bx * u * abs(u)) * iMx,      # eq 1
        (ay * (tb + ts) - by * v * abs(v)) * iMy,      # eq 2
        (apsi * (tb - ts) - bpsi * r * abs(r)) * iIz,  # eq 3
        c * u - s * v + cX,                            # eqs 5, 7
        s * u + c * v + cY,
        r,
        (2.0 * az * tv - bz * w * abs(w) - buoy) * iMz,
        w,
        al * (ql - tl),                                # thruster lag
        ar * (qr - tr),
        ab * (qb - tb),
        as_ * (qs - ts),
        av * (qv - tv),
    )
