"""The execution level's control law of one tick, in one call.

After the predictor has carried the estimate to the tick's time, the level
turns it into voltages: the depth filter takes the depth reading
(`execution.depth.filter_step`), the depth law gives v_vert
(`execution.depth.depth_control`), the sliding-mode law gives the control
vector and the surfaces (`execution.sliding_mode.control`, eqs 10-17), and
the voltages come from the lag command (`execution.lag.command_voltage`)
or straight from eq 6 (`execution.allocation.to_voltages`); the control
the thrusters then apply is eq 6 again (`execution.allocation.to_control`).
Which parts run is the level's decision (mode, fault, fix, station test);
`tick` takes it as flags.

`tick_python` is that sequence in Python, the reference. `execution/_law.c`
does the same arithmetic in one compiled call, the same bits
(tests/test_law_compiled.py); `tick` is the compiled one when it is built
(``make lib``) and the environment variable ``PHOENIX_EXEC_COMPILED`` is not
``0`` (the predictor's switch, `execution.predictor_c`), else `tick_python`.
Where the Python code would raise (the cosine or the wrap of a non-finite
heading), the compiled call declines (returns None) and `tick` runs the
Python code, so even the exceptions are the same.

`LawConstants.sensors_tick` is the level's whole usual sensors tick in one
compiled call (the predictor's record step, the level's decisions, this
law, the reply: `execution.level.ExecutionLevel.on_sensors`'s lines, the
reference); `sensors_usual` is the whole of that method on a usual tick
(its checks and the watchdog's around `sensors_tick`); `nav_numbers` and
`estimate_reply` are the level's other compiled entries. All of them follow
the same switch.
"""

from __future__ import annotations

import functools
import math
import os
import struct

from execution import allocation, depth as depth_mod, lag as lag_mod, predictor_c, sliding_mode

__all__ = ["COMPILED", "LawConstants", "estimate_reply", "nav_numbers", "sensors_usual", "tick",
           "tick_python"]

try:
    from execution._law import (estimate_reply as _estimate_reply, nav_numbers as _nav_numbers,
                                sensors_tick as _sensors_tick, sensors_usual as _sensors_usual,
                                tick as _tick_compiled)
except ImportError:          # not built (``make lib``): the Python reference
    _tick_compiled = _sensors_tick = _estimate_reply = _nav_numbers = _sensors_usual = None

#: Whether `tick` may use execution/_law.c (built, and ``PHOENIX_EXEC_COMPILED``
#: is not ``0``).
COMPILED = _tick_compiled is not None and os.environ.get(predictor_c.COMPILED_ENV, "1") != "0"

#: execution/_law.c's other entries for the level (module doc there), None
#: where `COMPILED` is not: ``nav_numbers(msg)``, a nav's numbers
#: (`execution.level._nav_numbers_python`); ``estimate_reply(hist, t, psi,
#: r, depth, fixes, fault, wall_fault)``, the estimate's dict
#: (`execution.level.ExecutionLevel.estimate`), the predictor's record
#: layout bound.
nav_numbers = _nav_numbers if COMPILED else None
#: ``sensors_usual(wk, msg, ...)``: the level's whole usual ``on_sensors``
#: (`execution.level.ExecutionLevel.on_sensors`, the watchdog's check
#: included; its arguments in execution/_law.c), or None where `COMPILED` is not
sensors_usual = _sensors_usual if COMPILED else None
estimate_reply = (functools.partial(_estimate_reply, predictor_c.STEP_API)
                  if COMPILED and predictor_c.STEP_API is not None else None)


class LawConstants:
    """The constants of the law, bound once per level.

    Parameters
    ----------
    params : ExecutionParams
    cp_station : ControlParams
        The gains of a station tick (``ExecutionParams.station_lambda_per_s``).

    Attributes
    ----------
    k : bytes or None
        The constants as doubles in the order of execution/_law.c's enum
        ``K_*``; None when the compiled call must not be used (it is not
        built or is switched off, or a constant the law divides by is zero
        or a constant is not finite, where the Python code's behaviour is
        its own).
    compiled : callable or None
        The compiled call with ``k`` bound, taking `tick_python`'s arguments
        after ``lc`` (None where ``k`` is); the level calls it without
        `tick`'s Python frame.
    """

    __slots__ = ("vp", "cp", "cp_station", "reaching", "lag", "tau", "use_model", "alpha",
                 "beta", "k", "compiled", "kd", "sensors_tick")

    def __init__(self, params, cp_station):
        self.vp = vp = params.vehicle
        self.cp = cp = params.control
        self.cp_station = cs = cp_station
        self.reaching = params.reaching
        self.lag = lag_mod.coefficients(params)
        self.tau = params.lag_command_tau_s
        self.use_model = params.depth_rate == "model"
        self.alpha = params.depth_alpha
        self.beta = params.depth_beta
        a = self.lag if self.lag is not None else (1.0, 1.0, 1.0, 1.0)
        k = (vp.M_x_kg, vp.M_y_kg, vp.I_z_kgm2, vp.b_x_kg_m, vp.b_y_kg_m, vp.b_psi_kgm2,
             vp.alpha_x_N_V2, vp.alpha_y_N_V2, vp.alpha_psi_Nm_V2, vp.v_max_V,
             vp.M_z_kg, vp.b_z_kg_m, vp.alpha_z_N_V2,
             cp.lambda_x_per_s, cp.lambda_y_per_s, cp.lambda_psi_per_s,
             cp.eta_x_m_s2, cp.eta_y_m_s2, cp.eta_psi_rad_s2,
             cp.phi_x_m_s, cp.phi_y_m_s, cp.phi_psi_rad_s,
             cs.lambda_x_per_s, cs.lambda_y_per_s, cs.lambda_psi_per_s,
             cs.eta_x_m_s2, cs.eta_y_m_s2, cs.eta_psi_rad_s2,
             cs.phi_x_m_s, cs.phi_y_m_s, cs.phi_psi_rad_s,
             cp.lambda_z_per_s, cp.eta_z_m_s2, cp.phi_z_m_s,
             1.0 if self.reaching == "tanh" else 0.0,
             0.0 if self.lag is None else 1.0, *a, self.tau,
             1.0 if self.use_model else 0.0, self.alpha, self.beta)
        k = tuple(float(x) for x in k)
        divisors = (vp.M_x_kg, vp.M_y_kg, vp.M_z_kg, vp.alpha_x_N_V2, vp.alpha_y_N_V2,
                    vp.alpha_psi_Nm_V2, vp.alpha_z_N_V2, cp.phi_x_m_s, cp.phi_y_m_s,
                    cp.phi_psi_rad_s, cs.phi_x_m_s, cs.phi_y_m_s, cs.phi_psi_rad_s,
                    cp.phi_z_m_s, *(x * self.tau for x in a))
        usable = (COMPILED and self.reaching in ("sat", "tanh")
                  and all(math.isfinite(x) for x in k) and all(d != 0.0 for d in divisors))
        self.k = struct.pack(f"<{len(k)}d", *k) if usable else None
        #: the compiled call with ``k`` bound (`tick`'s first step), or None
        self.compiled = functools.partial(_tick_compiled, self.k) if usable else None
        # the level's whole usual tick (execution/_law.c sensors_tick): the
        # decisions' thresholds as doubles where that changes no comparison
        # (an int that a double holds exactly), the order of its enum D_*
        limits = (params.current_quiet_speed_m_s, params.current_quiet_V,
                  params.kf_station_radius_m, params.kf_station_speed_m_s,
                  params.station_lambda_max_current_m_s, params.history_s)
        exact = all(type(x) is float or (type(x) is int and float(x) == x) for x in limits)
        kd = ((1.0 if params.current_estimation else 0.0, *(float(x) for x in limits[:5]),
               0.0 if params.station_lambda_test_fixes == 0 else 1.0,
               1.0 if params.hold_requires_fix else 0.0, float(limits[5])) if exact else None)
        #: the decisions' constants (bytes of execution/_law.c's D_* doubles), or None
        self.kd = struct.pack(f"<{len(kd)}d", *kd) if kd is not None else None
        #: `sensors_tick` with the constants bound (the level binds its own
        #: state), or None: the level's Python lines
        self.sensors_tick = (functools.partial(_sensors_tick, self.k, self.kd, predictor_c.STEP_API)
                             if usable and self.kd is not None and predictor_c.STEP_API is not None
                             else None)


def tick_python(lc, run_depth, run_pose, gentle, t, dep, v_vert_prev, de_t, de_d, de_w,
                d_com, X, Y, psi, u, v, r, z_com, zdot_com, zddot_com, cur, shafts):
    """The tick's law (module doc), the Python reference.

    Parameters
    ----------
    lc : LawConstants
    run_depth : bool
        Run the depth law (no fault and a mode other than 'off'); else
        v_vert = 0.
    run_pose : bool
        Run the sliding-mode law too (mode 'hold' with a fix, or without
        ``hold_requires_fix``); else the control vector and surfaces are 0.
    gentle : bool
        The station's gains (``LawConstants.cp_station``) instead of Table 2's.
    t : float
        Tick time, s.
    dep : float
        Depth reading, m (non-finite: a fault; the filter is not updated).
    v_vert_prev : float
        Vertical voltage applied since the previous reading, V.
    de_t, de_d, de_w : float
        The depth filter's time (s, nan before its first reading), depth
        (m) and heave rate (m/s).
    d_com : float
        Commanded depth, m.
    X, Y, psi : float
        Estimated pose, m, m, rad (psi the gyro's, finite).
    u, v, r : float
        Body rates, m/s, m/s, rad/s.
    z_com, zdot_com, zddot_com : tuple of 3 floats
        Commanded pose, rates and accelerations (`sliding_mode.control`).
    cur : tuple of 2 floats
        The current entering the law, m/s.
    shafts : tuple of 4 floats
        Modelled shaft states (ls, rs, blr, slr), V (used with the lag).

    Returns
    -------
    tuple of 14 floats
        (de_t, de_d, de_w: the depth filter after the reading; v_vert, V;
        sigma_x, sigma_y, sigma_psi; v_ls, v_rs, v_blr, v_slr, V; the
        applied control vector (ux, ublr, uslr), V^2).
    """
    if math.isfinite(dep):
        de_t, de_d, de_w = depth_mod.filter_step(lc.vp, lc.use_model, lc.alpha, lc.beta,
                                                 de_t, de_d, de_w, t, dep, v_vert_prev)
    ctrl = (0.0, 0.0, 0.0)
    v_vert = 0.0
    sig = (0.0, 0.0, 0.0)
    if run_depth:
        v_vert, _ = depth_mod.depth_control(lc.vp, lc.cp, d_com, de_d, de_w, lc.reaching)
        if run_pose:
            ctrl, sig = sliding_mode.control(lc.vp, lc.cp_station if gentle else lc.cp,
                                             z_com, (X, Y, psi), (u, v, r),
                                             zdot_com=zdot_com, zddot_com=zddot_com,
                                             reaching=lc.reaching, current=cur)
    vm = lc.vp.v_max_V
    a = lc.lag
    if a is not None and ctrl != (0.0, 0.0, 0.0):
        # the command that accounts for the shafts' build-up (execution.lag)
        om, tau = shafts, lc.tau
        volts = (lag_mod.command_voltage(a[0], om[0], ctrl[0], tau, vm),
                 lag_mod.command_voltage(a[1], om[1], ctrl[0], tau, vm),
                 lag_mod.command_voltage(a[2], om[2], ctrl[1], tau, vm),
                 lag_mod.command_voltage(a[3], om[3], ctrl[2], tau, vm))
    else:
        volts = allocation.to_voltages(ctrl, vm)
    applied = allocation.to_control(*volts)
    return (de_t, de_d, de_w, v_vert, *sig, *volts, *applied)


def tick(lc, run_depth, run_pose, gentle, t, dep, v_vert_prev, de_t, de_d, de_w,
         d_com, X, Y, psi, u, v, r, z_com, zdot_com, zddot_com, cur, shafts):
    """The tick's law: execution/_law.c when usable (`LawConstants.k`), else
    (or where it declines) `tick_python`; arguments and result as there."""
    if lc.k is not None:
        out = _tick_compiled(lc.k, run_depth, run_pose, gentle, t, dep, v_vert_prev, de_t, de_d,
                             de_w, d_com, X, Y, psi, u, v, r, z_com, zdot_com, zddot_com, cur,
                             shafts)
        if out is not None:
            return out
    return tick_python(lc, run_depth, run_pose, gentle, t, dep, v_vert_prev, de_t, de_d, de_w,
                       d_com, X, Y, psi, u, v, r, z_com, zdot_com, zddot_com, cur, shafts)
