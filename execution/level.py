"""The execution level: predictor, fix update, sliding-mode control, depth
hold and watchdog, driven by the ``nav`` and ``sensors`` messages.

Messages are dicts with the fields of bridge/schema.json ('nav', 'sensors'
in; 'estimate', 'actuators' out); 'type' and 'seq' keys are ignored. The
service (execution/service.py) validates against the schema and puts this
class on the bus; this class checks again what it relies on and raises
:class:`ExecutionInputError` (a ValueError) naming the field. Nothing
received is evaluated.

Per lockstep tick k: ``on_nav`` for tick k (maybe carrying a fix with
T <= t_k) comes before ``on_sensors`` for tick k. ``on_sensors``:

1. runs the watchdog (nav age, gyro, depth);
2. predicts from t_{k-1} to t_k with the control applied over that interval
   and the gyro (eqs 4, 5), applying pending fixes at their T;
3. computes the control for [t_k, t_k+1) from the estimate and set-point:
   sliding mode in X, Y, psi (eqs 8-18), depth hold on v_vert; with
   ``lag_compensation`` the voltages drive the modelled shafts towards the
   thrust the law asks for (``execution.lag``);
4. returns the voltages and the estimate.

Conventions:

- mode 'off' or any fault: every voltage is 0 (the predictor keeps running
  with a zero control, which is what the thrusters then do).
- mode 'depth': only v_vert; the horizontal voltages and the reported
  surfaces surf_x, surf_y, surf_psi are 0.
- mode 'hold': pose and depth. Before the first fix the position is unknown:
  the estimate is X_hat = Y_hat = 0 and (with ``hold_requires_fix``, the
  default) the horizontal thrusters stay at 0 and the surfaces are reported
  as 0 until a fix has come.
- a fix with T later than the last sensors time is kept pending and applied
  at T when the next sensors message brings the gyro reading that closes the
  interval (the estimate replied to that nav does not include it yet).
- a sensors message with the same t as the previous one (a retried request)
  gets the previous reply again; an earlier t is refused.
- before the first sensors message the estimate's t is the nav's t and
  psi = r = depth = 0.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import operator
import struct
import time

from execution import depth as depth_mod, innovation_test, law, predictor_c
from execution.errors import ExecutionInputError
from execution.params import ExecutionParams, load_params
from execution.predictor import Predictor
from execution.watchdog import Watchdog

__all__ = ["ExecutionLevel", "MODES", "FIX_FIELDS"]

_NO_CURRENT = (0.0, 0.0)

MODES = ("off", "depth", "hold")

#: The fields of a fix record given to ``fix_log`` (the columns of fixes.csv),
#: see :class:`execution.predictor.FixRecord`.
FIX_FIELDS = ("t_detect", "t_applied", "X_v", "Y_v", "X_hat_before",
              "Y_hat_before", "X_hat_after", "Y_hat_after", "u_hat_before",
              "v_hat_before", "u_hat_after", "v_hat_after", "R_m2",
              "accepted", "nis", "gate_dist_m")


def _num(msg, key, finite=True):
    try:
        v = msg[key]
    except KeyError:
        raise ExecutionInputError("missing", key) from None
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ExecutionInputError(f"must be a number, got "
                                  f"{type(v).__name__}", key)
    v = float(v)
    if finite and not math.isfinite(v):
        raise ExecutionInputError("must be finite", key)
    return v


#: The numbers of a nav (`ExecutionLevel.on_nav`), its fix's apart.
_NAV_NUMBERS = operator.itemgetter("t", "X_com", "Y_com", "psi_com", "depth_com",
                                   "Xdot_com", "Ydot_com", "psidot_com",
                                   "Xddot_com", "Yddot_com", "psiddot_com")
#: The numbers of a nav's fix (`ExecutionLevel.on_nav`).
_FIX_NUMBERS = operator.itemgetter("fix_t", "fix_X", "fix_Y", "fix_var")
#: A fix record's values in `FIX_FIELDS` order (`ExecutionLevel._log`).
_FIX_ROW = operator.itemgetter(*FIX_FIELDS)
#: The numbers of a sensors message (`ExecutionLevel.on_sensors`).
_SENSORS_NUMBERS = operator.itemgetter("t", "psi", "r", "depth")
_FLOAT_ONLY = {float}


def _nav_numbers_python(msg):
    """A nav's numbers split as `ExecutionLevel.on_nav` keeps them, (t,
    z_com, depth_com, zdot_com, zddot_com), when all eleven are there,
    floats and finite (`_floats`); else None. execution/_law.c's
    ``nav_numbers`` is the same, compiled."""
    vals = _floats(msg, _NAV_NUMBERS)
    if vals is None:
        return None
    return vals[0], vals[1:4], vals[4], vals[5:8], vals[8:11]


#: `_nav_numbers_python`, compiled where `law.COMPILED` (the same values)
_nav_numbers = law.nav_numbers if law.nav_numbers is not None else _nav_numbers_python


def _floats(msg, get):
    """The fields ``get`` (an `operator.itemgetter`) takes from ``msg`` when
    they are all there, all floats and all finite, the usual message,
    checked in a few calls; else None, and `_num` field by field says what
    is wrong. A sum of floats is finite only when every term is (one that
    overflows just takes the field-by-field path)."""
    try:
        vals = get(msg)
    except KeyError:
        return None
    if set(map(type, vals)) == _FLOAT_ONLY:
        total = sum(vals)
        if total - total == 0.0:
            return vals
    return None


class ExecutionLevel:
    """The execution level of the tri-level controller.

    Parameters
    ----------
    params : ExecutionParams, optional
        Default: :func:`execution.params.load_params()`.
    fix_log : callable, optional
        Called once per fix applied with a dict of :data:`FIX_FIELDS`:
        t_detect, t_applied, X_v, Y_v, X_hat_before, Y_hat_before (the
        estimate at t_detect just before the fix; in ``apply_at_arrival``
        mode the model's estimate at t_detect, while the fix itself replaces
        the estimate at arrival), X_hat_after, Y_hat_after (just after it),
        u_hat_before, v_hat_before, u_hat_after, v_hat_after (the body
        rates before and after), R_m2 (the fix variance the update used),
        accepted (1 passed the gates, 0 rejected: the estimate unchanged,
        the after fields equal the before ones; 2 failed but accepted by
        the recovery rule; 3 applied with an inflated R), nis (the
        normalised innovation squared, -1 when undefined) and gate_dist_m
        (the distance from the recent fixes' median, m, -1 when not
        judged); see ``ExecutionParams.kf_gate_*``,
        ``kf_consistency_*``. Every fix received is logged, rejected or
        not.
    clock : callable, optional
        Wall clock in s (default ``time.monotonic``), used for the wall
        watchdog stamps.
    """

    def __init__(self, params: ExecutionParams | None = None, fix_log=None,
                 clock=time.monotonic):
        if params is None:
            params = load_params()
        if not isinstance(params, ExecutionParams):
            raise TypeError("params must be an ExecutionParams")
        self.p = params
        self.vp = params.vehicle
        self.cp = params.control
        # the gains of a station tick (ExecutionParams.station_lambda_per_s):
        # the station slope on x and y, heading and the rest as Table 2
        ls = params.station_lambda_per_s
        self.cp_station = (dataclasses.replace(
            params.control, lambda_x_per_s=ls, lambda_y_per_s=ls)
            if ls > 0 else params.control)
        self._t_thr = (innovation_test.t_threshold(
            params.station_lambda_test_fixes, params.station_lambda_test_alpha)
            if params.station_lambda_test_fixes else None)
        # (innovations_added, result) of the last station test: the test's
        # inputs change only when a fix adds an innovation
        self._noise_test = (-1, False)
        self.fix_log = fix_log
        self.clock = clock
        self.predictor = Predictor(params)
        self.depth_est = depth_mod.DepthEstimator(params)
        self.watchdog = Watchdog(params)
        self.mode = "off"
        self.z_com = (0.0, 0.0, 0.0)
        self._holding = False      # latched: the vehicle has settled on the set-point in force
        self.depth_com = 0.0
        self.zdot_com = (0.0, 0.0, 0.0)     # commanded rates, m/s, m/s, rad/s
        self.zddot_com = (0.0, 0.0, 0.0)    # commanded accelerations, m/s^2, m/s^2, rad/s^2
        self.fault = ""
        self._psi = 0.0
        self._r = 0.0
        self._depth = 0.0
        self._gyro_ok = None          # last finite (psi, r)
        self._ctrl = (0.0, 0.0, 0.0)  # control vector in force, V^2
        self._v_vert = 0.0
        self._volts = (0.0, 0.0, 0.0, 0.0)   # last output v_ls, v_rs, ...
        self._last_reply = None
        self._last_t = None
        # the tick's law (depth filter and law, sliding mode, voltages) with
        # its constants bound (execution.law)
        self._law = law.LawConstants(params, self.cp_station)
        # the usual tick in one compiled call (on_sensors), its level-bound
        # arguments bound: the predictor's history, constants and grace and
        # the level's two tests; None: the Python lines
        fast = self.predictor.compiled_step
        self._settle_fixes = []    # (T, X_v, Y_v) of the fixes since the set-point was given
        # the settle test (_settled) made by the compiled tick itself when it
        # is this class's: its list and limits bound (the limits as doubles
        # where that changes no comparison); else the method, called back
        sw = (params.current_settle_window_s, params.current_settle_spread_m)
        settled = ((self._settled, self._settle_fixes, params.current_settle_fixes, *map(float, sw))
                   if type(self)._settled is ExecutionLevel._settled
                   and all(type(x) is float or (type(x) is int and float(x) == x) for x in sw)
                   else self._settled)
        self._tick_c = (functools.partial(self._law.sensors_tick, *fast, settled,
                                          self._innovations_noise_limited)
                        if fast is not None and self._law.sensors_tick is not None else None)
        # the estimate's dict in one compiled call (estimate), the
        # predictor's history bound; None: the Python lines
        self._estimate_c = (functools.partial(law.estimate_reply, fast[0])
                            if fast is not None and law.estimate_reply is not None else None)
        self._alpha_psi = params.vehicle.alpha_psi_Nm_V2
        # the whole usual on_sensors in one compiled call (execution/_law.c
        # sensors_usual: the lines of on_sensors and of the watchdog's check
        # around the compiled tick `_tick_c`), the watchdog's limits bound as
        # doubles where that changes no comparison; None: the Python lines
        wl = (params.nav_timeout_s, params.gyro_frozen_min_yaw_Nm, params.gyro_frozen_ticks)
        self._sensors_c = (functools.partial(law.sensors_usual, struct.pack("<3d", *map(float, wl)))
                           if law.sensors_usual is not None and self._tick_c is not None
                           and all(type(x) is float or (type(x) is int and float(x) == x) for x in wl)
                           else None)

    # -- messages -----------------------------------------------------------
    def on_nav(self, msg, reply=True):
        """Take a ``nav`` message; return the ``estimate`` fields.

        ``reply``: False when the caller has no use for the estimate (the
        service with a nav attached to the sensors, which it does not
        answer, docs/INTERFACES.md): then None is returned, and the estimate
        is not made.

        Raises
        ------
        ExecutionInputError
            A field is missing or malformed (named in ``.field``).
        """
        if not isinstance(msg, dict):
            raise ExecutionInputError("nav must be a dict")
        mode = msg.get("mode")
        if mode not in MODES:
            raise ExecutionInputError(f"must be one of {', '.join(MODES)}, "
                                      f"got {mode!r}", "mode")
        vals = _nav_numbers(msg)
        if vals is not None:         # the usual nav: every number there, a finite float
            t, z_com, d_com, zdot_com, zddot_com = vals
        else:                        # field by field, naming the first wrong one
            t = _num(msg, "t")
            z_com = (_num(msg, "X_com"), _num(msg, "Y_com"), _num(msg, "psi_com"))
            d_com = _num(msg, "depth_com")
            # commanded rates and accelerations (a guidance trajectory); absent or
            # zero: a set-point step, the paper's case
            zdot_com = tuple(_num(msg, k) if k in msg else 0.0
                             for k in ("Xdot_com", "Ydot_com", "psidot_com"))
            zddot_com = tuple(_num(msg, k) if k in msg else 0.0
                              for k in ("Xddot_com", "Yddot_com", "psiddot_com"))
        fix = msg.get("fix", False)
        if not isinstance(fix, bool):
            raise ExecutionInputError("must be true or false", "fix")
        if fix:
            fv = _floats(msg, _FIX_NUMBERS)
            if fv is not None:       # the usual fix: four finite floats
                T, Xv, Yv, Rv = fv
            else:                    # field by field, naming the first wrong one
                T = _num(msg, "fix_t")
                Xv = _num(msg, "fix_X")
                Yv = _num(msg, "fix_Y")
                Rv = _num(msg, "fix_var")
            if Rv < 0:
                raise ExecutionInputError(f"must be >= 0, got {Rv!r}", "fix_var")
        if mode != self.mode or z_com != self.z_com:
            self._holding = False          # a new set-point: the current is learnt afresh to be used
            self._settle_fixes.clear()     # and the position must settle on it afresh
        self.mode = mode
        self.z_com = z_com
        self.depth_com = d_com
        self.zdot_com = zdot_com
        self.zddot_com = zddot_com
        self.watchdog.on_nav(self._last_t, self.clock(), mode)
        if fix:
            self._settle_fixes.append((T, Xv, Yv))
            del self._settle_fixes[:-self.p.current_settle_fixes]
            rec = self.predictor.add_fix(T, Xv, Yv, Rv)
            if rec is not None:
                self._log(rec)
        return self.estimate(t_default=t) if reply else None

    def on_sensors(self, msg):
        """Take a ``sensors`` message; return the ``actuators`` fields.

        psi, r and depth may be non-finite (a sensor fault: the thrusters
        are cut and the prediction uses the last finite gyro reading).

        Raises
        ------
        ExecutionInputError
            A field is missing or malformed, or t is earlier than the
            previous sensors time.
        """
        if self._sensors_c is not None:
            # a usual tick, whole, in one compiled call: these lines with the
            # watchdog's (None: they do the tick, nothing has changed)
            wd, pred, de = self.watchdog, self.predictor, self.depth_est
            out = self._sensors_c(msg, self._tick_c, self.clock, wd, self, self._last_t, self._ctrl,
                                  self._alpha_psi, wd.realtime, wd.nav_stamp, wd.frozen, wd._same,
                                  wd._last_gyro, pred._pending, pred._engage, pred._cint,
                                  pred._cstate, pred._hist, self.mode, pred.fixes, self._holding,
                                  self._volts, self._v_vert, de.t, de.d, de.w, self.depth_com,
                                  self.z_com, self.zdot_com, self.zddot_com)
            if out is not None:
                (copy, reply, t, psi, r, dep, wd.sensors_wall, wd._same, wd._last_gyro,
                 self._gyro_ok, de.t, de.d, de.w, self._v_vert, self._volts, self._ctrl,
                 self._holding, trim) = out
                wd.wall_fault = ""
                if trim:
                    pred.trim_history()
                self._depth = dep
                self._psi, self._r = psi, r
                self._last_t = t
                self.fault = ""
                self._last_reply = reply
                return copy
        if not isinstance(msg, dict):
            raise ExecutionInputError("sensors must be a dict")
        try:
            t, psi, r, dep = _SENSORS_NUMBERS(msg)
        except KeyError:
            t = None
        # the usual sensors: four floats, t finite (psi, r, depth may not be);
        # else field by field, naming the first wrong one
        if not (type(t) is float and type(psi) is float and type(r) is float
                and type(dep) is float and t - t == 0.0):
            t = _num(msg, "t")
            psi = _num(msg, "psi", finite=False)
            r = _num(msg, "r", finite=False)
            dep = _num(msg, "depth", finite=False)
        if self._last_t is not None:
            if t == self._last_t and self._last_reply is not None:
                return dict(self._last_reply)
            if t < self._last_t:
                raise ExecutionInputError(
                    f"{t!r} is earlier than the previous sensors time "
                    f"{self._last_t!r}", "t")
        prev = self._ctrl
        yaw_prev = self._alpha_psi * (prev[1] - prev[2])
        fault = self.watchdog.on_sensors(t, self.clock(), psi, r, dep,
                                         yaw_prev)
        if psi - psi == 0.0 and r - r == 0.0:          # both finite
            self._gyro_ok = (psi, r)
        gp, gr = self._gyro_ok if self._gyro_ok is not None else (0.0, 0.0)
        pred = self.predictor
        de = self.depth_est
        if self._tick_c is not None and pred.usual_tick():
            # the usual tick (no fix to apply) in one compiled call: the lines
            # below from the predictor's step to the reply (execution/_law.c
            # sensors_tick; None where these lines must run)
            out = self._tick_c(t, gp, gr, dep, fault, self.mode, pred.fixes, self._holding,
                               self._volts, self._v_vert, de.t, de.d, de.w, self.depth_com,
                               self.z_com, self.zdot_com, self.zddot_com)
            if out is not None:
                (reply, de.t, de.d, de.w, self._v_vert, self._volts, self._ctrl,
                 self._holding, trim) = out
                if trim:
                    pred.trim_history()
                if dep - dep == 0.0:
                    self._depth = dep
                self._psi, self._r = gp, gr
                self._last_t = t
                self.fault = fault
                self._last_reply = reply
                return reply.copy()
        recs = pred.step(t, gp, gr)
        if recs:
            for rec in recs:
                self._log(rec)
        if dep - dep == 0.0:
            self._depth = dep
        self._psi, self._r = gp, gr
        self._last_t = t
        self.fault = fault

        X, Y, u, v = pred.estimate()
        p = self.p
        mode = self.mode
        fixes = pred.fixes
        hold = mode == "hold" and not fault
        # quiet tick (ExecutionParams.current_*): holding near the set-point,
        # judged on the estimate now and the rear-screw voltages in force;
        # only then does the current estimate enter the control and eq 5
        slow = (p.current_estimation and hold and fixes > 0
                and abs(u) <= p.current_quiet_speed_m_s
                and abs(v) <= p.current_quiet_speed_m_s
                and self._settled(t))
        # The current enters the control and eq 5 once the vehicle has settled
        # on the set-point in force (latched until the set-point or the mode
        # changes). Gating it tick by tick on the speed or the voltages it
        # itself produces made a limit cycle (the screws flipping between about
        # +13 and -10 V every tick). Whether a tick counts for the estimate's
        # update (quiet) still depends on the speed and the screw voltages.
        if slow:
            self._holding = True
        holding = self._holding and p.current_estimation and hold
        if pred.current_in_state:
            # kf_current_state: the filter's current is in eq 5 on every tick;
            # the law takes it as a feed-forward on every hold tick after a fix
            holding = (hold and fixes > 0 and p.kf_current_feedforward)
        quiet = (slow and abs(self._volts[0]) <= p.current_quiet_V
                 and abs(self._volts[1]) <= p.current_quiet_V)
        current = pred.current
        z_com = self.z_com
        # station tick (ExecutionParams.kf_station_*): a fixed set-point, the
        # estimate near it and slow; the filter's process noise is then the
        # station's, so the estimate averages fixes instead of following each,
        # and the surface takes the station's slope (station_lambda_per_s)
        station = (hold and fixes > 0
                   and not any(self.zdot_com) and not any(self.zddot_com)
                   and math.hypot(X - z_com[0], Y - z_com[1])
                   <= p.kf_station_radius_m
                   and abs(u) <= p.kf_station_speed_m_s
                   and abs(v) <= p.kf_station_speed_m_s)
        run_depth = not fault and mode != "off"
        run_pose = (run_depth and mode == "hold"
                    and (fixes > 0 or not p.hold_requires_fix))
        # the station's gentler slope, unless a current pushes the vehicle
        # (ExecutionParams.station_lambda_*), and while the recent fix
        # innovations look like noise, not drift (station_lambda_test_fixes,
        # execution.innovation_test)
        gentle = (run_pose and station
                  and math.hypot(*current) <= p.station_lambda_max_current_m_s
                  and (p.station_lambda_test_fixes == 0
                       or self._innovations_noise_limited()))
        # the depth filter's reading, the depth and pose laws and the
        # voltages (execution.law: one compiled call, or the Python reference)
        lc = self._law
        args = (run_depth, run_pose, gentle, t, dep, self._v_vert, de.t, de.d, de.w,
                self.depth_com, X, Y, gp, u, v, gr, z_com, self.zdot_com, self.zddot_com,
                current if holding else _NO_CURRENT, pred.shafts)
        # law.tick without its Python frame: the compiled call, or where it is
        # not used or declines, the Python reference
        out = lc.compiled(*args) if lc.compiled is not None else None
        if out is None:
            out = law.tick_python(lc, *args)
        (de.t, de.d, de.w, v_vert, sx, sy, sp, v_ls, v_rs, v_blr, v_slr,
         ux, ublr, uslr) = out
        pred.set_control(ux, ublr, uslr, quiet, holding,
                         (v_ls * abs(v_ls), v_rs * abs(v_rs)), station)
        self._volts = (v_ls, v_rs, v_blr, v_slr)
        self._ctrl = (ux, ublr, uslr)
        self._v_vert = v_vert
        P_X, P_Y, P_u, P_v = pred.variances
        reply = {
            "t": t,
            "v_ls": v_ls, "v_rs": v_rs,
            "v_blr": v_blr, "v_slr": v_slr, "v_vert": v_vert,
            "X_hat": X, "Y_hat": Y, "u_hat": u, "v_hat": v,
            "X_com": z_com[0], "Y_com": z_com[1], "psi_com": z_com[2],
            "surf_x": sx, "surf_y": sy, "surf_psi": sp,
            "mode": mode, "fault": fault,
            "P_X": P_X, "P_Y": P_Y, "P_u": P_u, "P_v": P_v,
            "cX_hat": current[0], "cY_hat": current[1],
            "current_on": 1 if holding else 0,
        }
        self._last_reply = reply
        return reply.copy()

    def check_watchdog(self, now_s):
        """Wall-clock watchdog, for the service to call between messages.

        Parameters
        ----------
        now_s : float
            Wall time, s, on the level's ``clock``.

        Returns
        -------
        str
            The fault ('' when none). A sensors timeout (and in real time a
            nav timeout) is kept as the level's fault until the next sensors
            message; the service should then hold the thrusters at zero
            (in this architecture the voltages travel only in replies to
            sensors, so the next reply after a gap is the first to act).
        """
        wall = self.watchdog.check_wall(now_s)
        return wall

    # -- views ---------------------------------------------------------------
    @property
    def current_fault(self):
        """The tick's fault and any wall-clock fault, '; '-joined."""
        f, w = self.fault, self.watchdog.wall_fault
        return f + "; " + w if f and w else f or w

    def estimate(self, t_default=0.0):
        """The ``estimate`` message fields at the last sensors time."""
        if self._estimate_c is not None:
            # execution/_law.c estimate_reply: these lines, compiled (None
            # where they must run)
            est = self._estimate_c(self._last_t, self._psi, self._r, self._depth,
                                   self.predictor.fixes, self.fault, self.watchdog.wall_fault)
            if est is not None:
                return est
        X, Y, u, v = self.predictor.estimate()
        started = self._last_t is not None
        return {
            "t": self._last_t if started else t_default,
            "X_hat": X, "Y_hat": Y, "u_hat": u, "v_hat": v,
            "psi": self._psi if math.isfinite(self._psi) else 0.0,
            "r": self._r if math.isfinite(self._r) else 0.0,
            "depth": self._depth,
            "fixes": self.predictor.fixes,
            "fault": self.current_fault,
        }

    def _innovations_noise_limited(self):
        """`innovation_test.noise_limited` on the predictor's innovations
        (``station_lambda_test_*``), worked out once per new innovation
        rather than on every station tick."""
        n = self.predictor.innovations_added
        if self._noise_test[0] != n:
            p = self.p
            # compiled with the compiled predictor (the same result), or the Python reference
            got = predictor_c.noise_limited(self.predictor.innovations, p.station_lambda_test_fixes,
                                            p.station_lambda_test_alpha, self._t_thr,
                                            compiled=self.predictor.compiled_step is not None)
            self._noise_test = (n, got)
        return self._noise_test[1]

    def _settled(self, t):
        """True when the position has settled on the set-point in force,
        judged on the sonar (``ExecutionParams.current_settle_*``)."""
        p = self.p
        fx = self._settle_fixes
        if len(fx) < p.current_settle_fixes or t - fx[0][0] > p.current_settle_window_s:
            return False
        xs = [f[1] for f in fx]
        ys = [f[2] for f in fx]
        lim = p.current_settle_spread_m
        return max(xs) - min(xs) <= lim and max(ys) - min(ys) <= lim

    def _log(self, rec):
        if self.fix_log is not None:
            # the predictor's records have exactly these keys in this order:
            # a copy is the row (a third of the cost of building it key by key)
            self.fix_log(dict(rec) if tuple(rec) == FIX_FIELDS
                         else dict(zip(FIX_FIELDS, _FIX_ROW(rec))))
