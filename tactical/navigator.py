"""Tactical navigator: the tactical level's per-tick logic, free of I/O.

The service (``tactical/service.py``) calls, each lockstep tick
(docs/INTERFACES.md):

1. :meth:`TacticalNavigator.on_sonar` with the ``sonar`` message: every ping
   goes through pass detection, segmentation (Figure 3), the cylinder test
   (Figure 4) and, for a cylinder, the fix of eqs 19-20 at the central
   ping's time T; returns the ``nav`` message for the execution level;
2. :meth:`TacticalNavigator.on_estimate` with the ``estimate`` reply: the
   sonar manager picks the head command (eq 21 from the estimate) and the
   events for the strategic level are produced;
3. :meth:`TacticalNavigator.on_directive` whenever a ``directive`` arrives;
4. :meth:`TacticalNavigator.on_contact` with a ``contact`` message from the
   world (a contact with a wall or the cylinder): passed on as a ``contact``
   event at the next :meth:`on_estimate`.

Messages are dicts with the fields of ``bridge/schema.json``; the keys
``type`` and ``seq`` may be present and are ignored.

A tick of ``on_sonar`` whose pings are all valid and a tick of
``on_estimate`` without events run compiled (tactical/_tact.c, through
`tactical.compiled`; ``PHOENIX_TACT_COMPILED=0`` selects the Python code):
the compiled tick decides first whether the tick is its own, and otherwise
leaves the whole tick to the Python methods ``_on_sonar_python`` and
``_on_estimate_python``, the reference (the same bits,
tests/test_tactical_compiled.py).
"""

from __future__ import annotations

import collections
import dataclasses
import math
from typing import Callable

from tactical import guidance
from tactical.cylinder import central_range, classify
from tactical.errors import TacticalInputError
from tactical.params import TacticalParams
from common.angles import wrap_pi
from tactical.relpos import cylinder_fix, segment_centre, vehicle_position
from tactical.segmentation import Segment, Segmenter
from tactical import compiled
from tactical.sonar_manager import new_manager

ACTIONS = ("idle", "dive", "sweep", "hold", "surface", "safe", "end")
#: Segments kept for the account of a lost target (the latest ones since the last fix).
LOSS_SEGMENTS_KEPT = 24
#: Sector commands kept for the account of a lost target.
LOSS_SECTORS_KEPT = 40
#: Ping period assumed to advance the heading to the next ping, s (10 pings/s).
PING_PERIOD_S = 0.1
#: Ping intervals kept to measure the sonar's ping period (their median).
PING_INTERVALS_KEPT = 21
_SONAR_ACTIONS = ("sweep", "hold")
#: The sonar message's ping lists, in the order they are checked.
_PING_LISTS = ("ping_t", "ping_bearing", "ping_range", "ping_psi")
_PI = math.pi
_isfinite = math.isfinite
#: the compiled common case of `TacticalNavigator._pose_now`, or None
_pose_c = compiled.pose_now
#: the compiled tick of `TacticalNavigator.on_estimate` without events, or None
_estimate_c = compiled.estimate
#: the compiled tick of `TacticalNavigator.on_sonar` with valid pings, or None
_sonar_c = compiled.sonar
#: round(x, n) for the log records: tactical/_fit.c's round_dec (the same
#: answers, without CPython's decimal string) where it is built, else round
_round = compiled.round_dec or round
#: the compiled pooled range noise (`TacticalNavigator._range_var`), or None
_range_var_c = compiled.range_var


def guidance_limits(p: TacticalParams) -> guidance.GuidanceLimits:
    """The guidance's limits and geometry from the tactical parameters."""
    return guidance.GuidanceLimits(
        surge_max_m_s=p.guide_surge_max_m_s, sway_max_m_s=p.guide_sway_max_m_s,
        accel_max_m_s2=p.guide_accel_max_m_s2, yaw_rate_max_rad_s=p.guide_yaw_rate_max_rad_s,
        yaw_accel_max_rad_s2=p.guide_yaw_accel_max_rad_s2, los_rate_max_rad_s=p.guide_los_rate_max_rad_s,
        walls=(p.wall_x_min_m, p.wall_x_max_m, p.wall_y_min_m, p.wall_y_max_m), r_cyl_m=p.r_cyl_m,
        x_s_m=p.x_s_m, y_s_m=p.y_s_m, wall_com_m=p.guide_wall_com_m, wall_head_m=p.guide_wall_head_m,
        cyl_com_m=p.guide_cyl_com_m, cyl_head_m=p.guide_cyl_head_m, snap_m=p.guide_snap_m,
        snap_rad=p.guide_snap_rad, unc_fix_m=p.unc_fix_m, unc_rate_m_s=p.unc_rate_m_s, unc_per_m=p.unc_per_m,
        unc_sigmas=p.guide_unc_sigmas, hull_outline_m=p.guide_hull_outline_m,
        hull_clearance_m=p.guide_hull_clearance_m, hull_step_s=p.guide_hull_step_s)


def rate_scale(p: TacticalParams, ping_period_s: float | None) -> float:
    """Factor on the guidance's yaw and line-of-sight rate limits for the
    measured ping period (``TacticalParams.guide_ping_period_ref_s``): 1 up
    to 5 % beyond the reference period, the ratio beyond."""
    if ping_period_s is None or ping_period_s <= 1.05 * p.guide_ping_period_ref_s:
        return 1.0
    return p.guide_ping_period_ref_s / ping_period_s


def _num(msg: dict, key: str, what: str) -> float:
    if key not in msg:
        raise TacticalInputError(f"{what}: missing field '{key}'")
    v = msg[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise TacticalInputError(f"{what}: field '{key}' must be a finite number, got {v!r}")
    return float(v)


def _opt_num(v) -> float:
    """An optional number field's value: the number as a float, or 0.0 if it
    is not a finite int or float (a bool is not a number here)."""
    return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) else 0.0


#: A nav's fix fields (fix_t, fix_X, fix_Y, fix_var) on a tick without a fix.
_NO_FIX = (0.0, 0.0, 0.0, 0.0)
#: The estimate's required number fields, in the order they are checked.
_EST_NUMS = ("t", "X_hat", "Y_hat", "psi", "r", "depth")


class TacticalNavigator:
    """The tactical level (sonar manager, segmentation, cylinder test, fixes,
    events).

    Parameters
    ----------
    params : TacticalParams, optional
        Defaults to ``TacticalParams()``.
    log : callable(str), optional
        Receives one line per noteworthy thing (invalid pings, rejected
        fixes, faults). None: silent.

    Attributes
    ----------
    counters : dict
        ``pings`` (valid pings processed), ``invalid_pings`` (dict reason ->
        count), ``ignored_pings`` (valid pings while the sonar was off or the
        head not yet at the fixed bearing), ``segments``, ``cylinders``,
        ``fixes`` (sent to the execution level), ``rejected_fixes`` (failed
        the fix gate), ``not_cylinder`` (dict Figure 4 reason -> count),
        ``plans`` and ``replans`` (trajectories planned, and planned again
        because the estimate left the trajectory), ``losses``,
        ``candidates`` (identifications that would start a track, held for
        confirmation), ``confirmed`` (tracks started on agreeing
        identifications) and ``unconfirmed`` (candidates dropped: no
        agreeing identification within ``confirm_timeout_s``, or replaced
        by one that disagreed).
    plans : list of dict
        One record per planned trajectory (the service writes and clears
        them): ``t``, ``goal`` and ``start`` (X, Y, psi: m, m, rad),
        ``kind``, ``duration_s``, ``path_m``, ``clearance_margin_m``,
        ``replan``.
    losses : list of dict
        One record per lost target, appended when it happens (the service
        writes and clears them): ``t``, ``last_fix`` (t, X, Y or None),
        ``estimate`` (t, X_hat, Y_hat, psi as used), ``uncertainty_m``,
        ``predicted_bearing_deg`` (body and nav), ``range_m`` (predicted,
        head to the cylinder's centre), ``sectors`` (the sector commands
        since the last fix: t, centre body and nav, width, all deg),
        ``segments`` (the latest closed segments since the last fix: t, n,
        central range, nav bearing of the centre, Figure 4 verdict),
        ``pings_since_fix``.
    """

    def __init__(self, params: TacticalParams | None = None,
                 log: Callable[[str], None] | None = None) -> None:
        self.p = params if params is not None else TacticalParams()
        self._log = log
        self.seg = Segmenter.from_params(self.p)
        self.manager = new_manager(self.p)
        self.counters = {"pings": 0, "invalid_pings": {}, "ignored_pings": 0, "segments": 0,
                         "cylinders": 0, "fixes": 0, "rejected_fixes": 0, "reaccepted_fixes": 0,
                         "not_cylinder": {}}
        # directive in force
        self.action = "none"
        self.X_com = 0.0
        self.Y_com = 0.0
        self.psi_com = 0.0
        self.depth_com = 0.0
        self.wake_at = -1.0
        self._timer_done = True
        self._depth_reached_sent = False
        self._target_found_sent = False
        self._surfaced_sent = False
        self._surface_hold = False      # a surface directive holds the pose (surface_mode)
        # time and estimate
        self.t = 0.0
        self._last_ping_t = -math.inf
        self._est = {"t": 0.0, "X_hat": 0.0, "Y_hat": 0.0, "u_hat": 0.0, "v_hat": 0.0,
                     "psi": 0.0, "r": 0.0, "depth": 0.0, "fixes": 0, "fault": ""}
        self._have_est = False
        self._started = False
        self._fault_seen = ""
        self._sonar_fault = False
        self._sonar_on_since = None
        self._last_feasible_t = -math.inf
        # fixes: (T_s, X_m, Y_m, psi_rad)
        self._fixes: list = []
        self._gate_rejected: list = []     # (X, Y) of the consecutive fixes the gate refused
        self._tick_fix = None
        self._lost = False
        self._tick_new_track = False
        # tracking: newest ping heading, distance moved since the last fix
        self._ping_psi = None
        self._moved_m = 0.0
        self._est_t_prev = None
        self._last_fix_t = None
        self._fit_resid = []             # (sum of squared range residuals m^2, n - 2) of recent fits
        self._unc_m = self.p.unc_fix_m
        self._seg_log: list = []
        self._sector_log: list = []
        self._pings_since_fix = 0
        self.losses: list = []
        self.plans: list = []
        # guidance
        self._limits = guidance_limits(self.p)
        self._traj: guidance.Trajectory | None = None
        self.counters.update(plans=0, replans=0, losses=0, fitted_fixes=0, unfit_fixes=0, partial_fixes=0,
                             outside_fixes=0, candidates=0, confirmed=0, unconfirmed=0)
        # an identification that would start a track, waiting for an agreeing one
        # (TacticalParams.confirm_*): T, X, Y, psi of the fix, the estimate's X_hat, Y_hat then, count
        self._cand: dict | None = None
        self._ping_dt = collections.deque(maxlen=PING_INTERVALS_KEPT)
        self._limits_scaled = (1.0, self._limits)
        self._contacts: list = []          # contact events not yet handed to the strategic level

    # ------------------------------------------------------------------
    def _note(self, text: str) -> None:
        if self._log is not None:
            self._log(text)

    def _invalid(self, reason: str, detail: str) -> None:
        inv = self.counters["invalid_pings"]
        n = inv.get(reason, 0) + 1
        inv[reason] = n
        if n == 1 or n % self.p.log_every == 0:
            self._note(f"tactical: invalid ping ({reason}, {n} so far): {detail}")

    @property
    def sonar_on(self) -> bool:
        """The directive in force needs the sonar (sweep, hold, or a surface
        that holds the pose: TacticalParams.surface_mode)."""
        return self.action in _SONAR_ACTIONS or (self.action == "surface" and self._surface_hold)

    # ------------------------------------------------------------------
    def on_directive(self, msg: dict) -> None:
        """Take a ``directive``.

        ``idle`` keeps the action and set-points in force; its ``wake_at``
        sets a new timer only when >= 0 (a negative one leaves the timer
        alone). Any other action replaces the set-points, and its
        ``wake_at`` replaces the timer (negative: no timer). The
        once-per-directive events (depth_reached, target_found, surfaced) are
        re-armed by each non-idle directive.

        Raises
        ------
        TacticalInputError
            If ``action`` is unknown or a number field is missing or not
            finite.
        """
        action = msg.get("action")
        if action not in ACTIONS:
            raise TacticalInputError(f"directive: field 'action' must be one of {ACTIONS}, got {action!r}")
        wake = _num(msg, "wake_at", "directive")
        if action == "idle":
            if wake >= 0.0:
                self.wake_at = wake
                self._timer_done = False
            return
        vals = {k: _num(msg, k, "directive") for k in ("X_com", "Y_com", "psi_com", "depth_com")}
        self.action = action
        self.X_com = vals["X_com"]
        self.Y_com = vals["Y_com"]
        self.psi_com = vals["psi_com"]
        self.depth_com = vals["depth_com"]
        self.wake_at = wake
        self._timer_done = wake < 0.0
        self._depth_reached_sent = False
        self._target_found_sent = False
        self._surfaced_sent = False
        self._surface_hold = False
        if action == "surface" and self.p.surface_mode == "hold" and self._have_est \
                and self._est.get("fixes", 0) > 0:
            # hold the pose while ascending (TacticalParams.surface_mode): the
            # directive's set-point when the vehicle is on it, else where it is
            e = self._est
            if math.hypot(e["X_hat"] - self.X_com, e["Y_hat"] - self.Y_com) > self.p.surface_setpoint_radius_m:
                self.X_com, self.Y_com, self.psi_com = e["X_hat"], e["Y_hat"], e["psi"]
            self._surface_hold = True

    # ------------------------------------------------------------------
    def _on_segment(self, seg: Segment) -> None:
        c = self.counters
        c["segments"] += 1
        p = self.p
        # the pooled range noise, m: the Figure 4 test's and the fit's (nothing
        # between the two changes it)
        noise_m = math.sqrt(self._range_var())
        why = classify(seg, p.n_cyl_min, p.n_max, p.front_margin_m, p.centre_margin_m, p, noise_m)
        if seg.pings:
            T0, b0, _, psi0 = seg.pings[len(seg.pings) // 2]
            self._seg_log.append((_round(T0, 2), seg.n, _round(central_range(seg.ranges), 3),
                                  _round(math.degrees(wrap_pi(psi0 + b0)), 1), why))
            del self._seg_log[:-LOSS_SEGMENTS_KEPT]
        if why != "cylinder":
            nc = c["not_cylinder"]
            nc[why] = nc.get(why, 0) + 1
            return
        c["cylinders"] += 1
        # the fix (TacticalParams.fix_method, fit_*, fix_extent_min_frac)
        if p.fix_method == "fit" and self._have_est:
            e = self._est
            ce, se = math.cos(e["psi"]), math.sin(e["psi"])
            u, v = e.get("u_hat", 0.0), e.get("v_hat", 0.0)
            vel = (ce * u - se * v, se * u + ce * v)
        else:
            vel = (0.0, 0.0)
        outcome, T, X, Y, psi, f, wb = cylinder_fix(seg, p, vel, noise_m)
        if outcome == "partial":
            # the segment saw part of the cylinder only: its bearing is off
            c["partial_fixes"] += 1
            self._note(f"tactical: cylinder at T={T:.2f} s not used: its segment spans too little of the "
                       f"cylinder's width")
            return
        if outcome == "unfit":
            # the pixels are not a cylinder seen from about the eq 20 fix: no fix
            c["unfit_fixes"] += 1
            T0, R0, b0, psi0 = segment_centre(seg, p.bearing_from_edges)
            X0, Y0 = vehicle_position(R0, b0, psi0, p.x_s_m, p.y_s_m, p.r_cyl_m)
            self._note(f"tactical: cylinder at T={T:.2f} s not used: its pixels fit one "
                       f"{math.hypot(X - X0, Y - Y0):.2f} m from its eq 20 fix")
            return
        gdop = None
        if f is not None:                # else (too few pixels fit) the eq 20 fix stands
            c["fitted_fixes"] += 1
            # pooled range noise (TacticalParams.fix_var_pool_fixes); the edge
            # bearing takes one degree of freedom of the two off the ranges
            dof = f[2] - (1 if wb else 2)
            if dof > 0:
                self._fit_resid.append((f[3], dof))
                del self._fit_resid[:-p.fix_var_pool_fixes]
            gdop = f[4]
        if p.fix_in_tank and not (p.wall_x_min_m < X < p.wall_x_max_m and p.wall_y_min_m < Y < p.wall_y_max_m):
            # a fix outside the walls is impossible (TacticalParams.fix_in_tank)
            c["outside_fixes"] = c.get("outside_fixes", 0) + 1
            self._note(f"tactical: fix at T={T:.2f} s outside the tank ({X:.2f}, {Y:.2f}), not used")
            return
        if math.isfinite(p.fix_gate_m) and self._fixes and self._have_est:
            # the fix gate (TacticalParams.fix_gate_*): an implausible jump from the
            # prediction is not applied, unless enough rejected fixes agree
            e = self._est
            d = math.hypot(X - e["X_hat"], Y - e["Y_hat"])
            recent = T - self._fixes[-1][0] <= p.fix_gate_window_s
            # the gate narrows with the estimate's uncertainty since the last fix
            # (TacticalParams.fix_gate_min_m, fix_gate_sigmas)
            gate = min(p.fix_gate_m, p.fix_gate_min_m + p.fix_gate_sigmas * self._unc_m)
            if d > gate and recent:
                agree = [q for q in self._gate_rejected if math.hypot(q[0] - X, q[1] - Y) <= p.fix_gate_m]
                if len(agree) + 1 >= p.fix_gate_reaccept:
                    c["reaccepted_fixes"] += 1
                    self._note(f"tactical: fix at T={T:.2f} s accepted after {len(agree)} agreeing "
                               f"rejections, {d:.2f} m from the estimate")
                    self._gate_rejected.clear()
                else:
                    c["rejected_fixes"] += 1
                    self._gate_rejected.append((X, Y))
                    del self._gate_rejected[:-p.fix_gate_reaccept]
                    self._note(f"tactical: fix at T={T:.2f} s rejected, {d:.2f} m from the estimate")
                    return
            else:
                self._gate_rejected.clear()
        self._tick_fix = (T, X, Y, psi, self._fix_var(gdop))

    def _range_var(self) -> float:
        """The pooled range noise s^2 of the recent fits, m^2
        (``TacticalParams.fix_var_pool_fixes``); ``fix_var_default_m2``
        before any fit. Compiled (tactical/_fit.c ``range_var``, the same
        bits) where it applies."""
        if _range_var_c is not None:
            v = _range_var_c(self._fit_resid, self.p.fix_var_default_m2)
            if v is not NotImplemented:
                return v
        return self._range_var_python()

    def _range_var_python(self) -> float:
        """`_range_var` in Python (the reference)."""
        dof = sum(d for _, d in self._fit_resid)
        if dof <= 0:
            return self.p.fix_var_default_m2
        return sum(q for q, _ in self._fit_resid) / dof

    def _fix_var(self, gdop: float | None) -> float:
        """Variance per axis of a fix, m^2 (``TacticalParams.fix_var_*``):
        the pooled range noise s^2 times the fit's geometry factor, or for a
        fix without a fit the larger of s^2 and ``fix_var_default_m2``."""
        p = self.p
        if not self._fit_resid:
            return p.fix_var_default_m2
        s2 = self._range_var()
        if gdop is None:
            return max(p.fix_var_default_m2, s2)
        return s2 * gdop

    def on_sonar(self, msg: dict) -> dict:
        """Process the pings of one tick and make the ``nav`` message.

        Parameters
        ----------
        msg : dict
            Fields of schema ``sonar``: tick, t (s), ping_t (s),
            ping_bearing (rad, (-pi, pi]), ping_range (m, 0 = no return),
            ping_psi (rad); lists of equal length.

        Returns
        -------
        dict
            Fields of schema ``nav``: t, mode, X_com, Y_com, psi_com,
            depth_com, fix, fix_t, fix_X, fix_Y, fix_var (fix_* are 0 without a fix).

        Raises
        ------
        TacticalInputError
            Only if ``t`` or the ping lists themselves are missing or not
            lists; single bad pings are counted and skipped.
        """
        if _sonar_c is not None:
            # a tick whose pings are all valid, compiled (the same bits); None:
            # this tick needs the Python code
            out = _sonar_c(self, msg)
            if out is not None:
                return out
        return self._on_sonar_python(msg)

    def _on_sonar_python(self, msg: dict) -> dict:
        """`on_sonar` in Python (the reference)."""
        g = msg.get
        t = g("t")
        if type(t) is not float or t - t != 0.0:        # not a finite float: the checks and their messages
            t = _num(msg, "t", "sonar")
        pt, pb, pr, pp = g("ping_t"), g("ping_bearing"), g("ping_range"), g("ping_psi")
        if not (type(pt) is list and type(pb) is list and type(pr) is list and type(pp) is list):
            for key, v in zip(_PING_LISTS, (pt, pb, pr, pp)):
                if not isinstance(v, (list, tuple)):
                    raise TacticalInputError(f"sonar: field '{key}' must be a list, got {type(v).__name__}")
        n = len(pt)
        if not (len(pb) == n and len(pr) == n and len(pp) == n):
            n = min(len(pt), len(pb), len(pr), len(pp))
            m = max(len(pt), len(pb), len(pr), len(pp))
            for _ in range(m - n):
                self._invalid("length_mismatch", "ping lists of unequal length")
        self.t = t
        self._tick_fix = None
        seg = self.seg
        man = self.manager
        c = self.counters
        on = man.mode != "off"
        init = man.mode == "init"
        r_max = self.p.r_max_m
        pass_gap_s = self.p.pass_gap_s
        for i in range(n):
            ti, bi, ri, psii = pt[i], pb[i], pr[i], pp[i]
            # the common case in one test: numbers whose sum is finite are each
            # finite; otherwise (a non-number, a non-finite value, an overflow)
            # the checks one by one decide, with their reasons
            try:
                fin = _isfinite(ti + bi + ri + psii)
            except Exception:            # noqa: BLE001 - the checks below name the problem
                fin = False
            if not fin:
                try:
                    ok = _isfinite(ti) and _isfinite(bi) and _isfinite(ri) and _isfinite(psii)
                except TypeError:
                    self._invalid("not_a_number", f"ping {i}: {ti!r}, {bi!r}, {ri!r}, {psii!r}")
                    continue
                if not ok:
                    self._invalid("not_finite", f"ping {i}: t={ti!r} bearing={bi!r} range={ri!r} psi={psii!r}")
                    continue
            if ri < 0.0:
                self._invalid("negative_range", f"ping {i}: range {ri!r} m")
                continue
            if not -_PI < bi <= _PI:
                self._invalid("bearing_out_of_range", f"ping {i}: bearing {bi!r} rad")
                continue
            last_t = self._last_ping_t
            if ti < last_t:
                self._invalid("time_backwards", f"ping {i}: t {ti!r} s after {last_t!r} s")
                continue
            if 0.0 < ti - last_t < pass_gap_s:
                self._ping_dt.append(ti - last_t)
            self._last_ping_t = ti
            self._ping_psi = (ti, psii)
            self._pings_since_fix += 1
            c["pings"] += 1
            if not on or (init and not man.accepts_init_ping(bi)):
                c["ignored_pings"] += 1
                continue
            if 0.0 < ri <= r_max:
                self._last_feasible_t = ti
            if man.pass_boundary(ti, bi):
                closed = seg.end_pass()
                if closed is not None:
                    self._on_segment(closed)
            closed = seg.add(ti, bi, ri, psii)
            if closed is not None:
                self._on_segment(closed)
        return self._nav_reply(t)

    def _nav_reply(self, t: float) -> dict:
        """The end of `on_sonar`, once the tick's pings are taken: the tick's
        fix (if any) taken, the execution level's mode and set-point (the
        trajectory's sample), the ``nav`` message."""
        man = self.manager
        c = self.counters
        fix = self._tick_fix
        self._tick_new_track = False
        confirmed = False
        if fix is not None and self.p.confirm_detections > 1 and (not man.tracking or self._cand is not None):
            # a fix that would start a track waits for an agreeing one (TacticalParams.confirm_*)
            fix, confirmed = self._confirm(fix, t), True
            self._tick_fix = fix
        if fix is not None:
            self._fixes.append(fix)
            if len(self._fixes) > 2:
                del self._fixes[0]
            c["fixes"] += 1
            self._tick_new_track = man.on_fix(t) or confirmed
            self._last_fix_t = fix[0]
            self._moved_m = 0.0
            self._seg_log.clear()
            self._sector_log.clear()
            self._pings_since_fix = 0
        # the execution level's mode (a hold needs a fix first) and the set-point
        a = self.action
        if a == "surface" and self._surface_hold:
            mode = "hold"
        elif a in ("dive", "sweep", "surface"):
            mode = "depth"
        elif a == "hold":
            mode = "hold" if self._fixes else "depth"
        else:
            mode = "off"
        g = self._guided(t) if mode == "hold" else self._no_guidance()
        if g is None:
            # the paper's set-point step: rates and accelerations zero
            g = (self.X_com, self.Y_com, self.psi_com, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        X_c, Y_c, psi_c, Xd, Yd, psid, Xdd, Ydd, psidd = g
        fix_t, fix_X, fix_Y, fix_var = _NO_FIX if fix is None else (fix[0], fix[1], fix[2], fix[4])
        return {"t": t, "mode": mode, "X_com": X_c, "Y_com": Y_c, "psi_com": psi_c,
                "depth_com": 0.0 if a == "surface" else self.depth_com,
                "Xdot_com": Xd, "Ydot_com": Yd, "psidot_com": psid,
                "Xddot_com": Xdd, "Yddot_com": Ydd, "psiddot_com": psidd,
                "fix": fix is not None, "fix_t": fix_t, "fix_X": fix_X, "fix_Y": fix_Y, "fix_var": fix_var}

    def _confirm(self, fix: tuple, t: float):
        """The fix if it confirms the candidate (TacticalParams.confirm_*),
        else None: it becomes the candidate, and the sector is aimed at it."""
        p = self.p
        c = self.counters
        T, X, Y = fix[:3]
        Xh, Yh = self._est["X_hat"], self._est["Y_hat"]
        cand = self._cand
        if cand is not None:
            # agreement after the estimate's own displacement between the two
            d = math.hypot(X - cand["X"] - (Xh - cand["X_hat"]), Y - cand["Y"] - (Yh - cand["Y_hat"]))
            if d <= p.confirm_gate_m and T - cand["T"] <= p.confirm_timeout_s:
                n = cand["n"] + 1
                if n >= p.confirm_detections:
                    self._cand = None
                    c["confirmed"] += 1
                    self._note(f"tactical: cylinder at T={T:.2f} s ({X:.2f}, {Y:.2f}) confirms the one at "
                               f"T={cand['T']:.2f} s ({d:.2f} m apart): track started")
                    return fix
                cand.update(T=T, X=X, Y=Y, X_hat=Xh, Y_hat=Yh, n=n)
                return None
            c["unconfirmed"] += 1
            self._note(f"tactical: cylinder at T={T:.2f} s ({X:.2f}, {Y:.2f}) does not confirm the one at "
                       f"T={cand['T']:.2f} s ({cand['X']:.2f}, {cand['Y']:.2f}), {d:.2f} m apart: "
                       "it is the candidate now")
        c["candidates"] += 1
        self._cand = {"T": T, "X": X, "Y": Y, "X_hat": Xh, "Y_hat": Yh, "n": 1, "t0": T}
        self.manager.on_fix(t)           # the sector about it is the confirming look
        self._note(f"tactical: cylinder at T={T:.2f} s ({X:.2f}, {Y:.2f}) held for confirmation")
        return None

    # ------------------------------------------------------------------
    def _no_guidance(self) -> None:
        self._traj = None
        return None

    def _pose_now(self, t: float) -> tuple[float, float, float]:
        """The vehicle's pose as best known at tick time t: the execution
        level's estimate advanced from its own time by its velocity (or the
        last fix if the estimate has not seen a fix yet), and the newest
        gyro heading (ping or estimate). The common case compiled
        (`tactical.compiled.pose_now`, the same bits) when it is built; it
        declines (None) where `_pose_now_python` takes another way."""
        if _pose_c is not None:
            q = _pose_c(self._est, t, self._ping_psi, self._cand, self._fixes)
            if q is not None:
                return q
        return self._pose_now_python(t)

    def _pose_now_python(self, t: float) -> tuple[float, float, float]:
        """`_pose_now` in Python (the reference)."""
        e = self._est                    # it always holds every field (__init__, on_estimate)
        et = e["t"]
        psi_e = psi = e["psi"]
        pp = self._ping_psi
        if pp is not None and pp[0] >= et:
            psi = pp[1]
        cand = self._cand
        if cand is not None:
            # aiming at a candidate: it, moved by the estimate since
            if e["fixes"] <= 0:
                return cand["X"], cand["Y"], psi
            return cand["X"] + e["X_hat"] - cand["X_hat"], cand["Y"] + e["Y_hat"] - cand["Y_hat"], psi
        if e["fixes"] <= 0 and self._fixes:
            return self._fixes[-1][1], self._fixes[-1][2], psi
        dt = t - et
        if not dt > 0.0:                 # max(0.0, dt)
            dt = 0.0
        c, s = math.cos(psi_e), math.sin(psi_e)
        u, v = e["u_hat"], e["v_hat"]
        return e["X_hat"] + (c * u - s * v) * dt, e["Y_hat"] + (s * u + c * v) * dt, psi

    def _guided(self, t: float):
        """Commanded pose, rates and accelerations of the trajectory at tick
        time t, or None for the paper's step (TacticalParams.guidance)."""
        p = self.p
        if p.guidance != "trajectory" or not self._have_est:
            self._traj = None
            return None
        goal = (self.X_com, self.Y_com, self.psi_com)
        tr = self._traj
        if tr is None or tr.goal != goal:
            start = self._pose_now(t)
            tr = guidance.plan(t, start, goal, self._plan_limits(), self._unc_m)
            self.counters["plans"] += 1
            self._plan_record(t, start, tr, False)
            self._note(f"tactical: t={t:.1f} s planned {tr.kind} from ({start[0]:.2f}, {start[1]:.2f}, "
                       f"{math.degrees(start[2]):.0f} deg) to ({goal[0]:.2f}, {goal[1]:.2f}, "
                       f"{math.degrees(goal[2]):.0f} deg): {tr.duration:.1f} s, path {tr.path.length:.2f} m, "
                       f"clearance margin {tr.min_clearance_m:.2f} m")
        elif not tr.done(t) and self._est["fixes"] > 0:
            # the estimate's distance from the set-point (the pose is needed only here)
            start = self._pose_now(t)
            q = tr.sample(t)
            off = math.hypot(start[0] - q[0], start[1] - q[1])
            if off <= p.guide_replan_m:
                return q                 # the tick's sample, taken once
            tr = guidance.plan(t, start, goal, self._plan_limits(), self._unc_m)
            self.counters["replans"] += 1
            self._plan_record(t, start, tr, True)
            self._note(f"tactical: t={t:.1f} s estimate {off:.2f} m off the trajectory; planned again "
                       f"({tr.kind}, {tr.duration:.1f} s)")
        self._traj = tr
        return tr.sample(t)

    def ping_period_s(self) -> float | None:
        """The sonar's ping period, s: the median of the latest intervals
        between valid pings (None before two)."""
        if not self._ping_dt:
            return None
        return sorted(self._ping_dt)[len(self._ping_dt) // 2]

    def _plan_limits(self) -> guidance.GuidanceLimits:
        """The guidance's limits with the yaw and line-of-sight rates scaled
        to the measured ping period (TacticalParams.guide_ping_period_ref_s)."""
        k = rate_scale(self.p, self.ping_period_s())
        if k != self._limits_scaled[0]:
            lim = self._limits
            self._limits_scaled = (k, dataclasses.replace(
                lim, yaw_rate_max_rad_s=k * lim.yaw_rate_max_rad_s, los_rate_max_rad_s=k * lim.los_rate_max_rad_s))
        return self._limits_scaled[1]

    def _plan_record(self, t: float, start: tuple, tr: guidance.Trajectory, replan: bool) -> None:
        # the set-point's path as points (for the operator's view); a turn on the spot: its one point
        xs, ys = tr.path.polyline() if tr.path.pieces else ([tr.goal[0]], [tr.goal[1]])
        self.plans.append({"t": t, "goal": list(tr.goal), "start": list(start), "kind": tr.kind,
                           "duration_s": tr.duration, "path_m": tr.path.length,
                           "clearance_margin_m": (tr.min_clearance_m if math.isfinite(tr.min_clearance_m)
                                                  else None), "replan": replan,
                           "path_X": xs, "path_Y": ys})

    def _loss_record(self, t: float, pose: tuple) -> dict:
        man = self.manager
        last = self._fixes[-1] if self._fixes else None
        pred = man.predicted_rad
        return {
            "t": t,
            "phase_action": self.action,
            "last_fix": None if last is None else {"t": last[0], "X": last[1], "Y": last[2]},
            "since_fix_s": None if self._last_fix_t is None else t - self._last_fix_t,
            "estimate": {"t": self._est["t"], "X_hat": pose[0], "Y_hat": pose[1],
                         "psi_deg": math.degrees(pose[2])},
            "uncertainty_m": self._unc_m,
            "moved_since_fix_m": self._moved_m,
            "predicted_bearing_deg": {"body": math.degrees(pred),
                                      "nav": math.degrees(wrap_pi(pred + pose[2]))},
            "range_m": man.range_m,
            "sectors": [list(x) for x in self._sector_log],
            "segments": [list(x) for x in self._seg_log],
            "pings_since_fix": self._pings_since_fix,
        }

    def on_contact(self, msg: dict) -> None:
        """Take a ``contact`` message of the world; it becomes a ``contact`` event.

        The event's ``t`` is the contact's time and its ``detail``
        ``body=B obstacle=O speed_m_s=V impulse_N_s=J`` (what the strategic
        level logs and routes).

        Raises
        ------
        TacticalInputError
            A number field missing or not finite, or body/obstacle not a string.
        """
        t = _num(msg, "t", "contact")
        speed = _num(msg, "speed", "contact")
        impulse = _num(msg, "impulse", "contact")
        body, obstacle = msg.get("body"), msg.get("obstacle")
        if not isinstance(body, str) or not isinstance(obstacle, str):
            raise TacticalInputError("contact: fields 'body' and 'obstacle' must be strings")
        self._contacts.append((t, f"body={body} obstacle={obstacle} speed_m_s={speed:.4f} impulse_N_s={impulse:.4f}"))
        self._note(f"tactical: contact at t={t} s: {body} with {obstacle}, {speed:.3f} m/s, {impulse:.3f} N s")

    # ------------------------------------------------------------------
    def _event(self, kind: str, t: float, detail: str = "", psi: float | None = None) -> dict:
        e = self._est
        if self._fixes:
            X, Y = self._fixes[-1][1], self._fixes[-1][2]
        else:
            X = Y = 0.0
        Xdot = Ydot = 0.0
        if len(self._fixes) == 2:
            (t0, x0, y0), (t1, x1, y1) = (f[:3] for f in self._fixes)
            if t1 > t0:
                Xdot = (x1 - x0) / (t1 - t0)
                Ydot = (y1 - y0) / (t1 - t0)
        return {"kind": kind, "t": t, "X_v": X, "Y_v": Y, "Xdot": Xdot, "Ydot": Ydot,
                "psi": e["psi"] if psi is None else psi, "r": e["r"], "depth": e["depth"],
                "detail": detail}

    def _log_sector(self, t: float, psi: float) -> None:
        """Record a new sector command (for the account of a lost target);
        ``psi`` is the heading the sector was aimed from, rad."""
        man = self.manager
        self._sector_log.append((_round(t, 2), _round(math.degrees(man.center_rad), 1),
                                 _round(math.degrees(wrap_pi(man.center_rad + psi)), 1),
                                 _round(math.degrees(man.width_rad), 1)))
        del self._sector_log[:-LOSS_SECTORS_KEPT]

    def on_estimate(self, est: dict) -> tuple[dict, list]:
        """Take the execution level's ``estimate``; choose the head command
        and produce the events of this tick.

        Parameters
        ----------
        est : dict
            Fields of schema ``estimate``: t, X_hat, Y_hat (m), u_hat, v_hat
            (m/s), psi (rad), r (rad/s), depth (m), fixes, fault.

        Returns
        -------
        head_command : dict
            Fields of schema ``head_command`` (end False).
        events : list of dict
            Fields of schema ``event``, in the order they happened.

        Raises
        ------
        TacticalInputError
            If a number field is missing or not finite.
        """
        if _estimate_c is not None:
            # a tick with no event but a fix's and no candidate, compiled (the
            # same bits; the fix event made by _event, called back); None:
            # this tick needs the Python code
            out = _estimate_c(self, est, PING_PERIOD_S)
            if out is not None:
                return out
        return self._on_estimate_python(est)

    def _on_estimate_python(self, est: dict) -> tuple[dict, list]:
        """`on_estimate` in Python (the reference)."""
        # the common case in one test: six floats whose sum is finite are each
        # finite (an infinity or a NaN makes the sum one); anything else (a
        # missing field, an int, a bool, a non-number, a sum that overflows)
        # goes through the field-by-field checks and their error messages
        try:
            et, X_hat, Y_hat, psi_e, r_e, depth = est["t"], est["X_hat"], est["Y_hat"], est["psi"], est["r"], \
                est["depth"]
            ok = (type(et) is float and type(X_hat) is float and type(Y_hat) is float and type(psi_e) is float
                  and type(r_e) is float and type(depth) is float
                  and _isfinite(et + X_hat + Y_hat + psi_e + r_e + depth))
        except (KeyError, TypeError):
            ok = False
        if not ok:
            et, X_hat, Y_hat, psi_e, r_e, depth = [_num(est, k, "estimate") for k in _EST_NUMS]
        try:
            u_hat, v_hat, nfix, fault = est["u_hat"], est["v_hat"], est["fixes"], est["fault"]
        except KeyError:                 # optional fields (0 or "" when absent)
            g = est.get
            u_hat, v_hat, nfix, fault = g("u_hat", 0.0), g("v_hat", 0.0), g("fixes", 0.0), g("fault", "")
        if type(u_hat) is not float or u_hat - u_hat != 0.0:     # not a finite float
            u_hat = _opt_num(u_hat)
        if type(v_hat) is not float or v_hat - v_hat != 0.0:
            v_hat = _opt_num(v_hat)
        nfix = float(nfix) if type(nfix) is int else _opt_num(nfix)
        if not isinstance(fault, str):
            raise TacticalInputError(f"estimate: field 'fault' must be a string, got {fault!r}")
        e = self._est
        e["t"] = et
        e["X_hat"] = X_hat
        e["Y_hat"] = Y_hat
        e["psi"] = psi_e
        e["r"] = r_e
        e["depth"] = depth
        e["u_hat"] = u_hat
        e["v_hat"] = v_hat
        e["fixes"] = nfix
        e["fault"] = fault
        self._have_est = True
        t = self.t
        p = self.p
        events = []
        if not self._started:
            self._started = True
            events.append(self._event("started", t))
        if self._contacts:
            for tc, detail in self._contacts:
                events.append(self._event("contact", tc, detail))
            self._contacts.clear()
        if fault and fault != self._fault_seen:
            events.append(self._event("fault", t, fault))
            self._note(f"tactical: execution fault '{fault}' at t={t:.2f} s")
        self._fault_seen = fault
        # sonar health (the directive, hence sonar_on, does not change in this call)
        a = self.action
        on = self.sonar_on
        if on:
            on_since = self._sonar_on_since
            if on_since is None:
                self._sonar_on_since = on_since = t
            feasible_t = self._last_feasible_t
            quiet_since = feasible_t if feasible_t > on_since else on_since     # max(on_since, feasible_t)
            if t - quiet_since > p.sonar_silence_s:
                if not self._sonar_fault:
                    self._sonar_fault = True
                    detail = f"sonar: no feasible return for {t - quiet_since:.1f} s"
                    events.append(self._event("fault", t, detail))
                    self._note(f"tactical: {detail}")
            else:
                self._sonar_fault = False
        else:
            self._sonar_on_since = None
            self._sonar_fault = False
        if not self._timer_done and t >= self.wake_at:
            self._timer_done = True
            events.append(self._event("timer", t))
        if a == "dive" and not self._depth_reached_sent and abs(depth - self.depth_com) < p.depth_tol_m:
            self._depth_reached_sent = True
            events.append(self._event("depth_reached", t))
        if a == "surface" and not self._surfaced_sent and depth < p.surface_tol_m:
            self._surfaced_sent = True
            events.append(self._event("surfaced", t))
        fix = self._tick_fix
        if fix is not None:
            if self._tick_new_track and self._lost:
                self._lost = False
                events.append(self._event("reacquired", fix[0], psi=fix[3]))
            self._tick_fix = None
        man = self.manager
        if a == "sweep" and not self._target_found_sent and man.tracking and self._cand is None:
            self._target_found_sent = True
            ft = fix[0] if fix is not None else t
            events.append(self._event("target_found", ft))
        if a == "hold" and fix is not None:
            events.append(self._event("fix", fix[0], psi=fix[3]))
        self._tick_new_track = False
        # position uncertainty since the last fix (TacticalParams.unc_*)
        t_prev = self._est_t_prev
        if t_prev is not None and t > t_prev:
            self._moved_m += math.hypot(u_hat, v_hat) * (t - t_prev)
        self._est_t_prev = t
        since = t - self._last_fix_t if self._last_fix_t is not None else 0.0
        unc = p.unc_fix_m + p.unc_rate_m_s * (since if since > 0.0 else 0.0) + p.unc_per_m * self._moved_m
        self._unc_m = unc
        cand = self._cand
        if cand is not None and (t - cand["t0"] > p.confirm_timeout_s or not on):
            # no agreeing identification came: back to the continuous sweep
            self._cand = None
            self.counters["unconfirmed"] += 1
            man.abandon()
            self._note(f"tactical: the cylinder at T={cand['t0']:.2f} s ({cand['X']:.2f}, {cand['Y']:.2f}) "
                       f"was not confirmed by t={t:.1f} s; sweeping on")
            cand = None
        if p.sector_tracking == "gyro":
            X, Y, psi = self._pose_now(t)
            # the heading at the next ping: the newest one advanced by the yaw rate
            pp = self._ping_psi
            t_ref = pp[0] if (pp is not None and pp[1] == psi) else et
            dt = t + PING_PERIOD_S - t_ref
            psi = wrap_pi(psi + r_e * (dt if dt > 0.0 else 0.0))
        elif cand is not None:
            # the paper's inputs, but aimed at the candidate (the estimate has not seen it)
            X, Y, psi = *self._pose_now(t)[:2], psi_e
        else:
            X, Y, psi = X_hat, Y_hat, psi_e
        old = (man.mode, man.center_rad, man.width_rad)
        lost = man.update(t, on, self.seg.initialised, X, Y, psi, unc, cand is not None)
        if man.mode == "sector" and (man.mode, man.center_rad, man.width_rad) != old:
            self._log_sector(t, psi)
        if lost:
            self._lost = True
            self.counters["losses"] += 1
            rec = self._loss_record(t, (X, Y, psi))
            self.losses.append(rec)
            lf = rec["last_fix"]
            self._note(f"tactical: target lost at t={t:.1f} s: last fix "
                       + (f"at t={lf['t']:.1f} s ({lf['X']:.2f}, {lf['Y']:.2f})" if lf else "none")
                       + f", predicted bearing {rec['predicted_bearing_deg']['body']:.0f} deg (body), "
                       f"uncertainty {unc:.2f} m, {len(rec['segments'])} segments since")
            events.append(self._event("target_lost", t,
                                      f"no fix for {p.reacquire_timeout_s:.1f} s in the sector sweep"))
        return man.head_command(), events

    # ------------------------------------------------------------------
    def state(self) -> dict:
        """Latest vehicle state (fields of schema ``state``)."""
        e = self._est
        last = self._fixes[-1] if self._fixes else None
        return {"t": self.t, "action": self.action, "sonar_mode": self.manager.mode,
                "X_hat": e["X_hat"], "Y_hat": e["Y_hat"], "psi": e["psi"], "r": e["r"],
                "depth": e["depth"],
                "X_v": last[1] if last else 0.0, "Y_v": last[2] if last else 0.0,
                "last_fix_t": last[0] if last else -1.0,
                "fixes": self.counters["fixes"],
                "fault": self._fault_seen or ("sonar" if self._sonar_fault else "")}
