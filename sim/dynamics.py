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
import os

from sim.params import PlantParams

__all__ = ["plant_constants", "rhs", "rk4_plant_step", "rk4_plant_step_python", "COMPILED", "N_STATE"]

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
        1.0 / p.M_x_kg, p.b_x_kg_m, 1.0 / p.M_y_kg, p.b_y_kg_m, 1.0 / p.I_z_kgm2, p.b_psi_kgm2,
        p.alpha_x_N_V2, p.alpha_y_N_V2, p.alpha_psi_Nm_V2,
        1.0 / p.M_z_kg, p.b_z_kg_m, p.alpha_z_N_V2, p.net_buoyancy_N,
        *lag_a,
    )


def _kernel(k: tuple, cmd: tuple):
    """The plant's equations with the constants and the held command bound.

    Returns ``f(u, v, r, psi, w, W_ls, W_rs, W_blr, W_slr, W_vert)`` ->
    (du, dv, dr, dX, dY, dw, dW_ls, dW_rs, dW_blr, dW_slr, dW_vert) per
    second; dpsi = r and dd = w (the state's own), and no derivative depends
    on X, Y or d. The one place the equations are written (:func:`rhs` and
    :func:`rk4_plant_step` both use it).
    """
    iMx, bx, iMy, by, iIz, bpsi, ax, ay, apsi, iMz, bz, az, buoy, al, ar, ab, as_, av = k
    ql, qr, qb, qs, qv, cX, cY = cmd

    def f(u, v, r, psi, w, wl, wr, wb, ws, wv):
        tl = wl * abs(wl)
        tr = wr * abs(wr)
        tb = wb * abs(wb)
        ts = ws * abs(ws)
        tv = wv * abs(wv)
        c = _cos(psi)
        s = _sin(psi)
        return ((ax * (tl + tr) - bx * u * abs(u)) * iMx,      # eq 1
                (ay * (tb + ts) - by * v * abs(v)) * iMy,      # eq 2
                (apsi * (tb - ts) - bpsi * r * abs(r)) * iIz,  # eq 3
                c * u - s * v + cX,                            # eqs 5, 7
                s * u + c * v + cY,
                (2.0 * az * tv - bz * w * abs(w) - buoy) * iMz,  # heave
                al * (ql - tl),                                # thruster lag
                ar * (qr - tr),
                ab * (qb - tb),
                as_ * (qs - ts),
                av * (qv - tv))
    return f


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
    du, dv, dr, dX, dY, dw, dl, dr_, db, ds, dv_ = _kernel(k, cmd)(u, v, r, psi, w, wl, wr, wb, ws, wv)
    return (du, dv, dr, dX, dY, r, dw, w, dl, dr_, db, ds, dv_)


def rk4_plant_step_python(y: tuple, h: float, k: tuple, cmd: tuple) -> tuple:
    """One classical RK4 step of :func:`rhs`, fused for speed (the reference
    of the compiled `rk4_plant_step`).

    The same floating-point operations in the same order as
    ``sim.integrator.rk4_step(rhs, y, h, k, cmd)``, so the result is
    bit-for-bit the same (tests/test_sim_dynamics.py checks it); written out
    on scalars instead of 13-tuples, it takes about half the time. The world
    makes 50 steps per simulated second, with the compiled `rk4_plant_step`
    (sim/_plant.c, the same bits) when it is built and with this one when not.

    Parameters
    ----------
    y : tuple of 13 floats
        State at the start of the step.
    h : float
        Step length, s.
    k, cmd : tuple
        As for :func:`rhs`.

    Returns
    -------
    tuple of 13 floats
        State after the step.
    """
    u, v, r, X, Y, psi, w, d, wl, wr, wb, ws, wv = y
    f = _kernel(k, cmd)
    hh = 0.5 * h

    # k1 .. k4 in the order of rk4_step; (dpsi, dd) = (r, w) of the stage's state
    a1, b1, c1, x1, y1, e1, l1, m1, n1, o1, p1 = f(u, v, r, psi, w, wl, wr, wb, ws, wv)
    r1, w1 = r, w
    u2, v2, rr2, psi2, ww2 = u + hh * a1, v + hh * b1, r + hh * c1, psi + hh * r1, w + hh * e1
    a2, b2, c2, x2, y2, e2, l2, m2, n2, o2, p2 = f(
        u2, v2, rr2, psi2, ww2, wl + hh * l1, wr + hh * m1, wb + hh * n1, ws + hh * o1, wv + hh * p1)
    r2, w2 = rr2, ww2
    u3, v3, rr3, psi3, ww3 = u + hh * a2, v + hh * b2, r + hh * c2, psi + hh * r2, w + hh * e2
    a3, b3, c3, x3, y3, e3, l3, m3, n3, o3, p3 = f(
        u3, v3, rr3, psi3, ww3, wl + hh * l2, wr + hh * m2, wb + hh * n2, ws + hh * o2, wv + hh * p2)
    r3, w3 = rr3, ww3
    u4, v4, rr4, psi4, ww4 = u + h * a3, v + h * b3, r + h * c3, psi + h * r3, w + h * e3
    a4, b4, c4, x4, y4, e4, l4, m4, n4, o4, p4 = f(
        u4, v4, rr4, psi4, ww4, wl + h * l3, wr + h * m3, wb + h * n3, ws + h * o3, wv + h * p3)
    r4, w4 = rr4, ww4
    h6 = h / 6.0
    return (
        u + h6 * (a1 + 2.0 * (a2 + a3) + a4),
        v + h6 * (b1 + 2.0 * (b2 + b3) + b4),
        r + h6 * (c1 + 2.0 * (c2 + c3) + c4),
        X + h6 * (x1 + 2.0 * (x2 + x3) + x4),
        Y + h6 * (y1 + 2.0 * (y2 + y3) + y4),
        psi + h6 * (r1 + 2.0 * (r2 + r3) + r4),
        w + h6 * (e1 + 2.0 * (e2 + e3) + e4),
        d + h6 * (w1 + 2.0 * (w2 + w3) + w4),
        wl + h6 * (l1 + 2.0 * (l2 + l3) + l4),
        wr + h6 * (m1 + 2.0 * (m2 + m3) + m4),
        wb + h6 * (n1 + 2.0 * (n2 + n3) + n4),
        ws + h6 * (o1 + 2.0 * (o2 + o3) + o4),
        wv + h6 * (p1 + 2.0 * (p2 + p3) + p4),
    )


#: Environment variable: ``0`` makes the world use :func:`rk4_plant_step_python`
#: even when the compiled step is built (for comparisons; the logs are the same).
COMPILED_ENV = "PHOENIX_SIM_COMPILED"

try:
    from sim._plant import rk4_plant_step as _rk4_compiled
except ImportError:       # not built (``make setup`` builds it): the Python step
    _rk4_compiled = None

#: Whether `rk4_plant_step` is the compiled one (sim/_plant.c, built by ``make
#: setup``): the same bits as :func:`rk4_plant_step_python`
#: (tests/test_sim_dynamics.py), in a fraction of the time (docs/PERFORMANCE.md
#: section 9).
COMPILED = _rk4_compiled is not None and os.environ.get(COMPILED_ENV, "1") != "0"

#: ``rk4_plant_step(y, h, k, cmd)``: the step the world uses; the compiled
#: sim/_plant.c when built, else :func:`rk4_plant_step_python`. Arguments and
#: result as for :func:`rk4_plant_step_python`.
rk4_plant_step = _rk4_compiled if COMPILED else rk4_plant_step_python
