"""Sliding-mode pose control, eqs 8-18 of Marco & Healey (AUV '96).

The consistent form of docs/MODEL.md section 3 (errors are commanded
minus actual, S1 = I, S2 = diag(lambda)):

- tracking errors (eqs 8, 9): z~ = z_com - z, zdot~ = zdot_com - zdot with
  zdot = h x + u_c (eq 5); the paper takes u_c = 0 (eq 9: zdot~ = h x~);
  here u_c is the nav-frame current estimate (cX, cY, 0), zero by default
  in these functions; the heading error is wrapped to (-pi, pi];
- surface (eq 10): sigma = h x~ + S2 z~ = zdot~ + S2 z~;
- reaching law (eq 13 with the boundary layer): sigmadot = -F,
  F_i = eta_i sat(sigma_i / phi_i) (or tanh(sigma_i / phi_i));
- control (eqs 14-17; eq 18 printed with flipped signs, docs/MODEL.md section 3):

      u = g^-1 [ M xdot_com - f                       (u1, eq 15)
               + M h^T (hdot h^T + S2) zdot~          (u2, eq 16)
               + M h^T F ]                            (u3, eq 17)

  with commanded body accelerations from commanded global rates and
  accelerations: xdot_com = h^T (-hdot h^T zdot_com + zddot_com)
  (zero for a set-point).

  With a constant current u_c the same steps give (sigmadot = zddot_com -
  hdot x - h xdot + S2 zdot~ = -F):

      xdot = h^T [ zddot_com - hdot x + S2 zdot~ + F ],
      zdot~ = zdot_com - h x - u_c,

  i.e. the form above with zdot~ in the S2 term and in sigma replaced by
  zdot~ - u_c, while the hdot term keeps zdot_com - h x (hdot x does not
  involve the current); u = g^-1 (M xdot - f) as before. With u_c = 0 it
  is the paper's law, bit for bit.

Plain floats throughout: this runs every 0.1 s tick.
"""

from __future__ import annotations

import math

from common.angles import wrap_pi

__all__ = ["reaching_term", "surface", "control", "ControlOutput"]

_ZERO3 = (0.0, 0.0, 0.0)


def reaching_term(sigma, eta, phi, kind="sat"):
    """F_i of eq 13 with the boundary layer.

    Parameters
    ----------
    sigma : float
        Surface value sigma_i (m/s or rad/s).
    eta : float
        Reaching gain eta_i (m/s^2 or rad/s^2).
    phi : float
        Boundary layer phi_i, same unit as sigma.
    kind : {'sat', 'tanh'}
        sat(sigma/phi) (paper) or tanh(sigma/phi).

    Returns
    -------
    float
        F_i, same unit as eta.
    """
    q = sigma / phi
    if kind == "sat":
        if q > 1.0:
            return eta
        if q < -1.0:
            return -eta
        return eta * q
    if kind == "tanh":
        return eta * math.tanh(q)
    raise ValueError(f"reaching: must be 'sat' or 'tanh', got {kind!r}")


def surface(cp, z_com, z, x, zdot_com=_ZERO3, current=(0.0, 0.0)):
    """Sliding surface sigma of eq 10 (S1 = I, S2 = diag(lambda)).

    Parameters
    ----------
    cp : ControlParams
    z_com : tuple of 3 floats
        Commanded pose (X, Y, psi), m, m, rad.
    z : tuple of 3 floats
        Pose (X, Y, psi), m, m, rad.
    x : tuple of 3 floats
        Body rates (u, v, r), m/s, m/s, rad/s.
    zdot_com : tuple of 3 floats, optional
        Commanded global rates, m/s, m/s, rad/s (zero for a set-point).
    current : tuple of 2 floats, optional
        Nav-frame current (cX, cY) of eq 5, m/s (default 0: the paper).

    Returns
    -------
    tuple of 3 floats
        (sigma_x, sigma_y, sigma_psi), m/s, m/s, rad/s.
    """
    psi = z[2]
    c = math.cos(psi)
    s = math.sin(psi)
    u, v, r = x
    ex = z_com[0] - z[0]
    ey = z_com[1] - z[1]
    ep = wrap_pi(z_com[2] - psi)
    return (zdot_com[0] - (c * u - s * v) - current[0] + cp.lambda_x_per_s * ex,
            zdot_com[1] - (s * u + c * v) - current[1] + cp.lambda_y_per_s * ey,
            zdot_com[2] - r + cp.lambda_psi_per_s * ep)


class ControlOutput(tuple):
    """(u, sigma): control vector (ux, ublr, uslr) in V^2 and the surface
    (sigma_x, sigma_y, sigma_psi) in m/s, m/s, rad/s."""

    __slots__ = ()

    @property
    def u(self):
        return self[0]

    @property
    def sigma(self):
        return self[1]


def control(vp, cp, z_com, z, x, zdot_com=_ZERO3, zddot_com=_ZERO3,
            reaching="sat", current=(0.0, 0.0)):
    """The sliding-mode control vector (eqs 14-17) and the surface (eq 10).

    Parameters
    ----------
    vp : VehicleParams
        The model estimates M^, f^, g^ (eq 4).
    cp : ControlParams
        lambda, eta, phi (Table 2).
    z_com, z : tuple of 3 floats
        Commanded and actual (estimated) pose (X, Y, psi), m, m, rad.
    x : tuple of 3 floats
        Body rates (u, v, r), m/s, m/s, rad/s (u, v from the predictor, r
        from the gyro).
    zdot_com : tuple of 3 floats, optional
        Commanded global rates (m/s, m/s, rad/s); zero for a set-point.
    zddot_com : tuple of 3 floats, optional
        Commanded global accelerations (m/s^2, m/s^2, rad/s^2).
    reaching : {'sat', 'tanh'}
    current : tuple of 2 floats, optional
        Estimated nav-frame current (cX, cY) of eq 5, m/s (default 0, the
        paper's eq 9); see the module doc for the law with a current.

    Returns
    -------
    ControlOutput
        ``(u, sigma)``: u = (ux, ublr, uslr) in V^2 (eq 6, before voltage
        saturation), sigma as :func:`surface`.
    """
    psi = z[2]
    c = math.cos(psi)
    s = math.sin(psi)
    u, v, r = x
    cX, cY = current
    # zdot~ = zdot_com - (h x + u_c) (eqs 8, 9 with eq 5's current)
    edx = zdot_com[0] - (c * u - s * v) - cX
    edy = zdot_com[1] - (s * u + c * v) - cY
    edp = zdot_com[2] - r
    lx, ly, lp = cp.lambda_x_per_s, cp.lambda_y_per_s, cp.lambda_psi_per_s
    sx = edx + lx * (z_com[0] - z[0])           # eq 10
    sy = edy + ly * (z_com[1] - z[1])
    sp = edp + lp * wrap_pi(z_com[2] - psi)
    fx = reaching_term(sx, cp.eta_x_m_s2, cp.phi_x_m_s, reaching)   # eq 13
    fy = reaching_term(sy, cp.eta_y_m_s2, cp.phi_y_m_s, reaching)
    fp = reaching_term(sp, cp.eta_psi_rad_s2, cp.phi_psi_rad_s, reaching)
    # hdot h^T = r [[0, -1, 0], [1, 0, 0], [0, 0, 0]] (eq 7 and its rate)
    # w = hdot h^T (zdot_com - h x) + S2 zdot~ + F   (eqs 16, 17 before
    # M h^T; zdot_com - h x = zdot~ + u_c)
    wx = -r * (edy + cY) + lx * edx + fx
    wy = r * (edx + cX) + ly * edy + fy
    wp = lp * edp + fp
    # xdot_com = h^T (-hdot h^T zdot_com + zddot_com)
    ax = zddot_com[0] + r * zdot_com[1]
    ay = zddot_com[1] - r * zdot_com[0]
    ap = zddot_com[2]
    # body-frame demand h^T (a + w)
    bx = c * (ax + wx) + s * (ay + wy)
    by = -s * (ax + wx) + c * (ay + wy)
    bp = ap + wp
    # g u = M (xdot_com + h^T w) - f   (eq 15 + 16 + 17)
    Fx = vp.M_x_kg * bx + vp.b_x_kg_m * u * abs(u)
    Fy = vp.M_y_kg * by + vp.b_y_kg_m * v * abs(v)
    Nz = vp.I_z_kgm2 * bp + vp.b_psi_kgm2 * r * abs(r)
    sy_ = Fy / vp.alpha_y_N_V2
    sp_ = Nz / vp.alpha_psi_Nm_V2
    uvec = (Fx / (2.0 * vp.alpha_x_N_V2), 0.5 * (sy_ + sp_), 0.5 * (sy_ - sp_))
    return ControlOutput((uvec, (sx, sy, sp)))
