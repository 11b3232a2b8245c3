"""Depth hold on the vertical thrusters.

The paper holds depth "by a separate controller" and gives no heave model;
we use the ASSUMED model of docs/MODEL.md section 8 (``[heave]`` of
config/vehicle.toml), depth d positive down, heave rate w = ddot:

    M_z wdot = -b_z w|w| + 2 alpha_z v_vert|v_vert|     (v_vert > 0 pushes down)

and a one-axis sliding-mode law of the same form as eqs 10-17:

    sigma_z = (w_com - w) + lambda_z (d_com - d)
    sigmadot_z = -F_z,  F_z = eta_z sat(sigma_z / phi_z)  (or tanh)
    => v_vert|v_vert| = [M_z (wdot_com + lambda_z (w_com - w) + F_z)
                         + b_z w|w|] / (2 alpha_z)

The depth rate w is not measured. :class:`DepthEstimator` runs an alpha-beta
filter on the depth sensor: prediction over a tick either by the heave model
with the commanded v_vert (``depth_rate='model'``) or at constant rate
(``'filter'``), then d += alpha e, w += (beta / dt) e with e the residual.
"""

from __future__ import annotations

import math

from execution.allocation import clip, signed_sqrt
from execution.dynamics import heave_accel
from execution.sliding_mode import reaching_term

__all__ = ["depth_control", "DepthEstimator", "filter_step"]


def depth_control(vp, cp, d_com, d, w, reaching="sat", w_com=0.0,
                  wdot_com=0.0):
    """Sliding-mode depth law (one axis of eqs 10-17).

    Parameters
    ----------
    vp : VehicleParams
    cp : ControlParams
    d_com, d : float
        Commanded and estimated depth, m, positive down.
    w : float
        Estimated heave rate, m/s, positive down.
    reaching : {'sat', 'tanh'}
    w_com, wdot_com : float, optional
        Commanded heave rate (m/s) and acceleration (m/s^2).

    Returns
    -------
    (v_vert, sigma_z) : tuple of floats
        Voltage of both vertical thrusters (V, clipped at v_max, positive
        pushes down) and the surface (m/s).
    """
    sigma = (w_com - w) + cp.lambda_z_per_s * (d_com - d)
    F = reaching_term(sigma, cp.eta_z_m_s2, cp.phi_z_m_s, reaching)
    wdot_des = wdot_com + cp.lambda_z_per_s * (w_com - w) + F
    q = (vp.M_z_kg * wdot_des + vp.b_z_kg_m * w * abs(w)) / (2.0 * vp.alpha_z_N_V2)
    return clip(signed_sqrt(q), vp.v_max_V), sigma


class DepthEstimator:
    """Alpha-beta filter for depth d (m) and heave rate w (m/s).

    Parameters
    ----------
    params : ExecutionParams
        Uses depth_rate, depth_alpha, depth_beta and the heave model.
    """

    def __init__(self, params):
        self.vp = params.vehicle
        self.use_model = params.depth_rate == "model"
        self.alpha = params.depth_alpha
        self.beta = params.depth_beta
        self.t = math.nan
        self.d = 0.0
        self.w = 0.0

    def update(self, t, d_meas, v_vert):
        """Take the depth reading at t.

        Parameters
        ----------
        t : float
            Time, s.
        d_meas : float
            Depth sensor, m, positive down (finite).
        v_vert : float
            Vertical voltage applied since the previous reading, V.

        Returns
        -------
        (d, w) : tuple of floats
            Filtered depth (m) and heave rate (m/s).
        """
        self.t, self.d, self.w = filter_step(self.vp, self.use_model, self.alpha, self.beta,
                                             self.t, self.d, self.w, t, d_meas, v_vert)
        return self.d, self.w


def filter_step(vp, use_model, alpha, beta, t_prev, d, w, t, d_meas, v_vert):
    """One reading of the alpha-beta filter (`DepthEstimator`), on its state.

    Parameters
    ----------
    vp : VehicleParams
        The heave model.
    use_model : bool
        Predict by the heave model (``depth_rate='model'``), else at
        constant rate.
    alpha, beta : float
        The filter's gains.
    t_prev, d, w : float
        The state: time of the last reading (s, nan before the first),
        depth (m) and heave rate (m/s).
    t, d_meas, v_vert : float
        As `DepthEstimator.update`.

    Returns
    -------
    (t, d, w) : tuple of floats
        The state after the reading.
    """
    if t_prev != t_prev:          # first reading
        return t, d_meas, 0.0
    dt = t - t_prev
    if dt <= 0.0:
        return t_prev, d, w
    if use_model:
        # two RK2 half steps of the heave model
        n = 2
        h = dt / n
        for _ in range(n):
            a1 = heave_accel(vp, w, v_vert)
            wm = w + 0.5 * h * a1
            a2 = heave_accel(vp, wm, v_vert)
            d += h * wm
            w += h * a2
    else:
        d += w * dt
    e = d_meas - d
    return t, d + alpha * e, w + (beta / dt) * e
