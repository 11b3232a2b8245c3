"""The controller's vehicle model, eqs 1-7 of Marco & Healey (AUV '96).

Body rates x = (u, v, r) [m/s, m/s, rad/s], global pose z = (X, Y, psi)
[m, m, rad], control vector in squared volts (eq 6)
u = (v_x|v_x|, v_blr|v_blr|, v_slr|v_slr|) [V^2].

Everything is written with plain floats and tuples (the per-tick path must
be cheap); :func:`h_matrix` and :func:`hdot_matrix` give the matrices as
nested tuples for tests and tools.
"""

from __future__ import annotations

import math

__all__ = ["mass", "drag", "input_force", "input_gain_inverse",
           "body_accel", "kinematics", "h_matrix", "hdot_matrix",
           "heave_accel"]


def mass(vp):
    """Diagonal of M (eq 4): (M_x, M_y, I_z) in kg, kg, kg m^2."""
    return (vp.M_x_kg, vp.M_y_kg, vp.I_z_kgm2)


def drag(vp, u, v, r):
    """f(x, b) of eq 4: square-law drag (N, N, N m).

    Parameters
    ----------
    vp : VehicleParams
    u, v : float
        Surge and sway rates, m/s.
    r : float
        Yaw rate, rad/s.

    Returns
    -------
    tuple of 3 floats
        (-b_x u|u|, -b_y v|v|, -b_psi r|r|).
    """
    return (-vp.b_x_kg_m * u * abs(u), -vp.b_y_kg_m * v * abs(v),
            -vp.b_psi_kgm2 * r * abs(r))


def input_force(vp, ux, ublr, uslr):
    """g(alpha) u of eq 4: forces and moment of the control (N, N, N m).

    Parameters
    ----------
    ux, ublr, uslr : float
        Control vector of eq 6, V^2.
    """
    return (2.0 * vp.alpha_x_N_V2 * ux,
            vp.alpha_y_N_V2 * (ublr + uslr),
            vp.alpha_psi_Nm_V2 * (ublr - uslr))


def input_gain_inverse(vp, fx, fy, n):
    """g(alpha)^-1 applied to (fx [N], fy [N], n [N m]) -> control, V^2.

    g = [[2 a_x, 0, 0], [0, a_y, a_y], [0, a_psi, -a_psi]] (eq 4).
    """
    sy = fy / vp.alpha_y_N_V2
    sp = n / vp.alpha_psi_Nm_V2
    return (fx / (2.0 * vp.alpha_x_N_V2), 0.5 * (sy + sp), 0.5 * (sy - sp))


def body_accel(vp, u, v, r, ux, ublr, uslr):
    """xdot = M^-1 (f(x) + g u), eqs 1-4: (udot, vdot, rdot).

    Units m/s^2, m/s^2, rad/s^2.
    """
    fx, fy, n = input_force(vp, ux, ublr, uslr)
    return ((fx - vp.b_x_kg_m * u * abs(u)) / vp.M_x_kg,
            (fy - vp.b_y_kg_m * v * abs(v)) / vp.M_y_kg,
            (n - vp.b_psi_kgm2 * r * abs(r)) / vp.I_z_kgm2)


def kinematics(psi, u, v, r, uc=0.0, vc=0.0, rc=0.0):
    """zdot = h(psi) x + u_c, eq 5: (Xdot, Ydot, psidot) in m/s, m/s, rad/s.

    The current u_c = (uc, vc, rc) is added as printed in eq 5 (the
    controller's model takes it as zero).
    """
    c = math.cos(psi)
    s = math.sin(psi)
    return (c * u - s * v + uc, s * u + c * v + vc, r + rc)


def h_matrix(psi):
    """h(psi) of eq 7 (body to global), 3x3 nested tuples."""
    c = math.cos(psi)
    s = math.sin(psi)
    return ((c, -s, 0.0), (s, c, 0.0), (0.0, 0.0, 1.0))


def hdot_matrix(psi, psidot):
    """Time derivative of h (after eq 7), 3x3 nested tuples, 1/s."""
    c = math.cos(psi)
    s = math.sin(psi)
    return ((-psidot * s, -psidot * c, 0.0),
            (psidot * c, -psidot * s, 0.0),
            (0.0, 0.0, 0.0))


def heave_accel(vp, w, v_vert):
    """wdot of the ASSUMED heave model M_z wdot = -b_z w|w| + 2 a_z v|v|.

    Parameters
    ----------
    w : float
        Heave rate, m/s, positive down.
    v_vert : float
        Voltage of the two vertical thrusters, V, positive pushes down.

    Returns
    -------
    float
        m/s^2.
    """
    return (2.0 * vp.alpha_z_N_V2 * v_vert * abs(v_vert)
            - vp.b_z_kg_m * w * abs(w)) / vp.M_z_kg
