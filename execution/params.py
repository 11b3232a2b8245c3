"""Parameters of the execution level.

The vehicle model and the controller gains have one source of truth,
``config/vehicle.toml`` (Marco & Healey, Table 2, plus the documented
assumptions). They are loaded here into frozen dataclasses; no number of
that file is repeated in code. The execution level's own tunables (fix update
mode, watchdog times, ...) live in :class:`ExecutionParams` with documented
defaults.

Use :func:`load_params` to get an :class:`ExecutionParams`; ``overrides``
lets a campaign give the controller a model that differs from the truth
(parameter errors) or change any tunable.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path

from common.config import ConfigError, config_path, read_toml

__all__ = ["VehicleParams", "ControlParams", "ExecutionParams",
           "ParamsError", "load_params"]


class ParamsError(ConfigError):
    """A parameter file or override is wrong; the message names the key.

    Attributes
    ----------
    key : str
        Dotted name of the offending key (e.g. ``'model.b_x_kg_m'``).
    """

    def __init__(self, reason, key=""):
        super().__init__(f"{key}: {reason}" if key else reason)
        self.key = key


@dataclass(frozen=True)
class VehicleParams:
    """The controller's model of the NPS Phoenix (eqs 1-7, Table 2).

    No defaults in code: the values come from ``config/vehicle.toml``
    sections ``[model]``, ``[heave]`` and ``[thrusters]``.

    Attributes
    ----------
    m_kg : float
        Vehicle mass, kg.
    m_ax_kg, m_ay_kg : float
        Surge and sway added mass, kg.
    I_zz_kgm2, I_azz_kgm2 : float
        Yaw inertia and yaw added inertia, kg m^2.
    b_x_kg_m, b_y_kg_m : float
        Surge and sway square-law drag, kg/m.
    b_psi_kgm2 : float
        Yaw square-law drag, kg m^2.
    alpha_x_N_V2 : float
        Thrust per squared volt of one rear screw, N/V^2.
    alpha_y_N_V2 : float
        Thrust per squared volt of one lateral thruster, N/V^2.
    l_lr_m : float
        Lateral thruster arm, m (documentation; the model uses alpha_psi).
    alpha_psi_Nm_V2 : float
        Yaw moment per squared volt of one lateral thruster, N m/V^2.
    M_z_kg : float
        Heave mass including added mass, kg (ASSUMED, [heave]).
    b_z_kg_m : float
        Heave square-law drag, kg/m (ASSUMED).
    alpha_z_N_V2 : float
        Thrust per squared volt of one vertical thruster, N/V^2 (ASSUMED;
        two vertical thrusters).
    v_max_V : float
        Voltage limit of every thruster, V.
    """

    m_kg: float
    m_ax_kg: float
    m_ay_kg: float
    I_zz_kgm2: float
    I_azz_kgm2: float
    b_x_kg_m: float
    b_y_kg_m: float
    b_psi_kgm2: float
    alpha_x_N_V2: float
    alpha_y_N_V2: float
    l_lr_m: float
    alpha_psi_Nm_V2: float
    M_z_kg: float
    b_z_kg_m: float
    alpha_z_N_V2: float
    v_max_V: float

    # Eqs 1-3's masses of the controller's model; the plant's are its own
    # (sim/params.py PlantParams, independent on purpose, see there).
    @property
    def M_x_kg(self) -> float:
        """Surge mass m + m_ax, kg (eq 1)."""
        return self.m_kg + self.m_ax_kg

    @property
    def M_y_kg(self) -> float:
        """Sway mass m + m_ay, kg (eq 2)."""
        return self.m_kg + self.m_ay_kg

    @property
    def I_z_kgm2(self) -> float:
        """Yaw inertia I_zz + I_azz, kg m^2 (eq 3)."""
        return self.I_zz_kgm2 + self.I_azz_kgm2


@dataclass(frozen=True)
class ControlParams:
    """Sliding-mode gains (Table 2) and the depth loop's (ASSUMED).

    No defaults in code: the values come from ``config/vehicle.toml``
    section ``[control]``.

    Attributes
    ----------
    lambda_x_per_s, lambda_y_per_s, lambda_psi_per_s : float
        Sliding surface slopes S2 = diag(lambda), 1/s (eq 10).
    eta_x_m_s2, eta_y_m_s2 : float
        Reaching gains, m/s^2 (eq 13).
    eta_psi_rad_s2 : float
        Reaching gain, rad/s^2.
    phi_x_m_s, phi_y_m_s : float
        Boundary layer widths, m/s.
    phi_psi_rad_s : float
        Boundary layer width, rad/s.
    lambda_z_per_s : float
        Depth surface slope, 1/s.
    eta_z_m_s2 : float
        Depth reaching gain, m/s^2.
    phi_z_m_s : float
        Depth boundary layer, m/s.
    dt_s : float
        Control period, s (10 Hz).
    """

    lambda_x_per_s: float
    lambda_y_per_s: float
    lambda_psi_per_s: float
    eta_x_m_s2: float
    eta_y_m_s2: float
    eta_psi_rad_s2: float
    phi_x_m_s: float
    phi_y_m_s: float
    phi_psi_rad_s: float
    lambda_z_per_s: float
    eta_z_m_s2: float
    phi_z_m_s: float
    dt_s: float


FIX_MODES = ("reset", "variance", "kalman")
REACHING = ("sat", "tanh")
CLOCK_MODES = ("lockstep", "realtime")
FIX_VAR_SOURCES = ("reported", "fixed")
DEPTH_RATE_MODES = ("model", "filter")
CONSISTENCY_SCOPES = ("always", "station")
GATE_ACTIONS = ("reject", "inflate")


@dataclass(frozen=True)
class ExecutionParams:
    """Everything the execution level needs.

    Attributes
    ----------
    vehicle : VehicleParams
        The controller's model (from ``config/vehicle.toml``).
    control : ControlParams
        The gains (from ``config/vehicle.toml``).
    fix_mode : str
        ``'kalman'`` (default): a Kalman filter on (X, Y, u, v) whose
        process is the model (eqs 4, 5, linearised along the prediction)
        and whose measurement is the fix; a fix corrects the velocity as
        well as the position (``execution.predictor`` module doc).
        ``'reset'``: the paper's eq 24, K = 1 on the position only, the
        velocity untouched. ``'variance'``: eq 22 with K of eq 23 from a
        scalar model variance that grows between fixes, position only.
    sonar_var_m2 : float
        Variance of a sonar fix sigma_s^2, m^2, per axis (``'variance'``
        mode, and the position variance after a fix in ``'reset'`` mode).
        Default 0.0025 (5 cm standard deviation).
    kf_fix_var_m2 : float
        ``'kalman'``: variance of a sonar fix per axis, m^2 (R of the
        filter). Default 1e-3 (3 cm standard deviation; the fixes of the
        clean-tank sonar scatter about 2 cm about the truth,
        docs/ESTIMATION.md, and a noisier sonar should not be trusted more).
        With ``fix_var_source`` 'reported' it is R only for a fix that comes
        without a variance.
    fix_var_source : str
        ``'kalman'``: where R of a fix comes from. ``'reported'`` (default):
        the variance the tactical level sends with the fix (``nav.fix_var``,
        from the fit's range residuals and geometry, TacticalParams
        ``fix_var_*``), at least ``kf_fix_var_floor_m2``; ``'fixed'``:
        ``kf_fix_var_m2`` for every fix (the filter of before).
    kf_fix_var_scale : float
        ``'reported'``: R is this times the reported variance (then at least
        the floor), dimensionless. The reported variance is that of one fix
        alone; the fixes of one station share their geometry, so their
        errors are not independent from fix to fix, and a filter that
        averages them as independent follows them too closely. Default
        1.0 (3 and 6 did not hold better on noisy_sonar, docs/ESTIMATION.md).
    kf_fix_var_floor_m2 : float
        Smallest R taken from a reported variance, m^2. Default 1e-3 (the
        fixed R: the clean sonar's fixes scatter about 2 cm, more than its
        1 cm range noise alone predicts, so a reported variance below this
        is not believed; docs/ESTIMATION.md).
    kf_accel_psd_m2_s3 : float
        ``'kalman'``: spectral density of the unmodelled body acceleration
        on u and on v (white, isotropic) off station, the part that does
        not depend on the force, m^2/s^3. Default 5e-7 (with the force
        term: about 1e-6 when cruising, 2e-5 at the guidance's 0.03 m/s^2).
        Large, the estimate follows every noisy fix; small and flat, it
        lags the worlds whose screws do not match the model's lag; hence a
        small floor that grows with the force (the runs that chose it:
        docs/ESTIMATION.md, "Holding on noisy fixes").
    kf_thrust_accel_s : float
        ``'kalman'``: off station the acceleration noise grows by this
        times a_x^2 + a_y^2, the squared thrust accelerations of the model
        (alpha_x (O_ls|O_ls| + O_rs|O_rs|) / M_x, alpha_y (O_blr|O_blr| +
        O_slr|O_slr|) / M_y at the tick's start): the model's force error
        scales with the force, s. Default 0.02. 0: a flat noise.
    kf_thrust_adapt_fixes : int
        ``'kalman'``: the force term of the transit noise
        (``kf_thrust_accel_s``) is scaled by a factor s: with m the mean
        normalised innovation squared (NIS, e^T S^-1 e with S = C_pp + R I,
        the innovation gate's) of the last this many new fixes, accepted or
        not (the first fix of a run, whose prior is the unknown initial
        position, left out), s = 0 at m <= ``kf_thrust_adapt_nis_lo``, 1 at
        m >= ``kf_thrust_adapt_nis``, linear between; s = 1 until
        ``kf_thrust_adapt_min_fixes`` such fixes have come. A filter
        whose innovations are smaller than its covariance claims (the model
        matches the plant: paper_tank, noisy_sonar) carries less force
        noise into the next move, so it
        stops weighting the fixes as if the model were poor; where the
        model's force is wrong (other screws, a current) the innovations
        are large and the term stays whole. Judged once per new fix (a
        delayed fix's replay uses the scale in force). 0: off (the full
        term always; paper mode). Default 6 (docs/ESTIMATION.md,
        "Consistency at the reach").
    kf_thrust_adapt_min_fixes : int
        Fewest fixes for the scale to be judged (1 <= it <=
        ``kf_thrust_adapt_fixes``). Default 2.
    kf_thrust_adapt_nis : float
        The mean NIS at and above which the force term is whole, 1
        (dimensionless; 2 is the mean of a consistent filter's NIS, a
        chi-square with 2 degrees of freedom). Default 2.0.
    kf_thrust_adapt_nis_lo : float
        The mean NIS at and below which the force term is off, 1 (>= 0,
        below ``kf_thrust_adapt_nis``). Default 1.0: with the fix variance
        floor (``kf_fix_var_floor_m2``) above the noisy sonar's real
        scatter, a model that matches the plant gives a mean NIS of about
        0.5 on noisy_sonar and 0.03 on paper_tank, a plant that differs
        2.4-4.8 (docs/ESTIMATION.md, "Consistency at the reach").
    kf_pos_psd_m2_s : float
        ``'kalman'``: spectral density of an unmodelled drift of the
        position (a current the model does not have) off station, m^2/s.
        Default 1e-5 (docs/ESTIMATION.md, "Holding on noisy fixes").
    kf_station_accel_psd_m2_s3 : float
        ``'kalman'``: the acceleration noise density that replaces
        ``kf_accel_psd_m2_s3`` over a station tick (the vehicle holds a fixed
        set-point and is near it, see ``kf_station_radius_m``), m^2/s^3.
        Default 1e-7: holding, the thrusts are small and the model's motion
        over a fix interval errs far less than a noisy fix (measured:
        docs/ESTIMATION.md, "Holding on noisy fixes"), so the filter may
        average several fixes instead of following each, as the transit
        value there would make it do.
    kf_station_pos_psd_m2_s : float
        ``'kalman'``: the position drift density that replaces
        ``kf_pos_psd_m2_s`` over a station tick, m^2/s. Default 1e-6.
    kf_station_radius_m : float
        A tick is a station tick when the mode is 'hold', a fix has come,
        the commanded rates and accelerations are zero (a fixed set-point,
        not a trajectory), the estimate is within this of the set-point
        and its body rates are at most ``kf_station_speed_m_s``, m.
        Default 0.15 (twice eq 27's 8 cm thresholds: the last part of the
        approach counts, so the estimate is smooth when "reached" is
        judged). inf with a speed of inf: every hold tick; 0: never (the
        transit noise everywhere).
    kf_station_speed_m_s : float
        Largest |u^|, |v^| of a station tick, m/s. Default 0.05.
    kf_station_position_only : bool
        ``'kalman'``: a fix whose time falls in a station tick corrects the
        position only (the gain's velocity rows zero, Joseph form), as a
        current-updating fix does. Holding, the model knows the velocity
        to about a millimetre per second, while the velocity gain turns a
        noisy fix into a velocity error that moves the vehicle for the rest
        of the station. Default False, the velocity is corrected at every
        fix: True held a little better on noisy_sonar but slowed five_pose
        in the current worlds by up to a minute (docs/ESTIMATION.md,
        "Gating the fixes").
    station_lambda_per_s : float
        Sliding surface slope lambda of eq 10 on x and y over a station tick
        (the tick the filter's station noise is used on, see
        ``kf_station_radius_m``), 1/s. The Table 2 lambda (0.2 1/s) is a 5 s
        time constant: after a fix moves the estimate, the gap to the
        set-point closes by only about half before the next fix, so a 20 s
        station holds most of each fix's jump. Heading keeps its lambda.
        0: off, the [control] lambda on every tick (the paper). Default 0.1:
        it lowers the noisy sonar's station error (a gentler hold follows
        less of each fix's scatter, which there is most of the error;
        steeper slopes, 0.4-1.0, made it worse). Alone it raised the error
        where a current pushes the vehicle; with the innovation test below
        it does not (docs/ESTIMATION.md, "Holding the station").
    station_lambda_max_current_m_s : float
        ``station_lambda_per_s`` is used only while the magnitude of the
        current estimate (``current_*``) is at most this, m/s: where a
        current pushes the vehicle, the position error is the current's, not
        the sonar's, and a gentler hold lets it grow. Default 0.005 (the
        estimate stayed below 3.1 mm/s in the still worlds measured, and is
        mostly 5-25 mm/s in the current worlds). inf: whatever the current.
    station_lambda_test_fixes : int
        ``station_lambda_per_s`` is used only while the last this many fix
        innovations pass a zero-mean test (``execution.innovation_test``,
        Student's t per axis on the innovations normalised by their
        reported sqrt(S)): a hold limited by sonar noise has zero-mean
        innovations, one limited by a disturbance innovations of one sign.
        0: no test. Default 4 (a 20 s station has about five fixes;
        docs/ESTIMATION.md, "Holding the station").
    station_lambda_test_alpha : float
        Joint false-alarm rate of that test (both axes), 1: zero-mean noise
        fails it this often. Default 0.05 (0.2 threw away the noisy sonar's
        gain: docs/ESTIMATION.md, "Holding the station").
    kf_gate_nis_chi2 : float
        Innovation gate: a fix whose normalised innovation squared
        e^T S^-1 e, e = z - (X^-, Y^-) at its time T and S = C_pp + R I
        (the prior position covariance plus the fix variance R the update
        would use; ``sonar_var_m2`` outside 'kalman' mode), exceeds this
        is rejected (``kf_gate_action``), 1 (a chi-square quantile with 2
        degrees of freedom: 9.21 is its 99 % point, 13.8 the 99.9 %). Default
        inf: off (the prior covariance on noisy_sonar is large when the
        worst fixes come, so they pass; docs/ESTIMATION.md, "Gating the
        fixes").
    kf_consistency_gate_m : float
        Consistency gate: a fix is rejected (``kf_gate_action``) when it
        lies more than this from the median of the recent fixes carried to
        its time by the model, m (see ``kf_consistency_follow_last``). Each fix is kept as its offset from the
        model's own track (the estimate less the corrections the fixes
        made: z - (X^- - J)); the median is over the last
        ``kf_consistency_fixes`` of them within ``kf_consistency_window_s``
        (at least ``kf_consistency_min_fixes``, else no test). Default inf:
        off. 0.10 is the value measured (the noisy sonar's good fixes
        scatter 2-3 cm per axis about the truth, its worst 10-20 cm): it
        rejects most of the worst fixes but did not lower the noisy_sonar
        station error at p95 and slowed five_pose where the model drifts
        from the truth (currents, shrouded screws); docs/ESTIMATION.md,
        "Gating the fixes".
    kf_consistency_fixes : int
        Recent fixes (accepted or not) whose median the consistency gate
        uses. Default 4.
    kf_consistency_min_fixes : int
        Fewest recent fixes for the consistency gate to judge. Default 3.
    kf_consistency_window_s : float
        Age limit of those fixes, s. Default 13.0 (three fix intervals:
        over a longer gap the model's own drift makes older fixes disagree
        with good new ones; 30 s locked good fixes out after a 12 s gap,
        docs/ESTIMATION.md).
    kf_consistency_follow_last : bool
        True: a fix that fails the consistency gate is still accepted when
        it lies within ``kf_consistency_gate_m`` of the last accepted fix
        (on the model's track), so a truth drifting off the model (a
        current not yet learnt) is followed fix by fix instead of through
        the recovery rule. Default False: on noisy_sonar it let a second
        bad fix in after a middling one and then locked the good ones out
        (docs/ESTIMATION.md, "Gating the fixes").
    kf_consistency_scope : str
        ``'always'`` (default): the consistency gate judges every fix;
        ``'station'``: only a fix whose time falls in a station tick
        (``kf_station_*``).
    kf_gate_max_rejects : int
        Recovery: after this many consecutive rejected fixes the next one
        is accepted whatever the gates say (logged as recovered), so a
        filter whose estimate has left the truth is never locked out of
        it. Rejected fixes also enter the consistency gate's history, so
        fixes that agree among themselves move its median. Default 2.
    kf_gate_action : str
        What a failed gate does: ``'reject'`` (default), the fix is not
        applied (logged in fixes.csv with ``accepted`` 0); ``'inflate'``,
        it is applied with its R multiplied by the largest of
        NIS / ``kf_gate_nis_chi2`` and (distance / ``kf_consistency_gate_m``)^2
        (a robust, Cauchy-like weight instead of a hard rejection).
    kf_initial_pos_var_m2 : float
        ``'kalman'``: position variance before the first fix, m^2. Default
        100.0 (the position is unknown; the first fix gets K ~ 1).
    kf_initial_vel_var_m2_s2 : float
        ``'kalman'``: velocity variance at the start, m^2/s^2. Default
        1e-4 (the vehicle starts at rest).
    lag_compensation : bool
        True (default): the predictor carries a shaft state Omega per
        horizontal thruster, dOmega/dt = a (V|V| - Omega|Omega|), thrust
        alpha Omega|Omega| (the open-screw force lag of section 8,
        Yoerger; Healey et al.), and the voltage command accounts for the
        build-up (``execution.lag`` module doc). False: the paper's model,
        thrust alpha V|V| at once (eq 6).
    screw_lag_a : float
        The execution level's own lag coefficient a of each rear screw,
        1/(V s). Default 0.08, fitted to the surge rate of a five_pose run
        (``python -m tools.calibrate_lag --fit``; docs/ESTIMATION.md,
        "Calibration of the lag coefficients").
    lateral_lag_a : float
        Lag coefficient of each lateral (tunnel) thruster, 1/(V s).
        Default 1.0, fitted to the sway rate of the same run.
    lag_command_tau_s : float
        Time constant with which the command drives the modelled shaft
        towards the one that gives the demanded thrust, s. Default 0.3
        (three ticks: faster overdrives the screws on every correction,
        slower gives back the lag).
    model_var_rate_m2_s : float
        Growth rate of the model's position variance sigma_m^2 between
        fixes, m^2/s (``'variance'`` mode only). Default 0.01.
    model_var_initial_m2 : float
        Model position variance before the first fix, m^2. Default inf
        (so the first fix always gets K = 1).
    reaching : str
        Reaching function F_i of eq 13 with the boundary layer: ``'sat'``
        (default, the paper's sat(sigma/phi)) or ``'tanh'`` (tanh(sigma/phi)).
    apply_at_arrival : bool
        False (default): a fix stamped at its detection time T is applied at
        T and the estimate carried to now by replaying the stored per-tick
        inputs. True: the paper's behaviour, the estimate is reset when the
        fix arrives, whatever T.
    history_s : float
        Length of the per-tick history kept for replay, s. Default 30.0.
        A fix older than this is applied at arrival and counted as stale.
    predictor_substeps : int
        RK4 steps per control tick in the predictor (eqs 4, 5). Default 1.
    hold_requires_fix : bool
        True (default): in mode 'hold' the horizontal thrusters stay at zero
        until a first fix has come (before it the position is unknown and
        the estimate is X = Y = 0 by convention).
    sensors_timeout_s : float
        Wall-clock time without a ``sensors`` message after which
        :meth:`ExecutionLevel.check_watchdog` raises a fault, s. Default 0.5.
    nav_timeout_s : float
        Time without a ``nav`` message after which the thrusters are cut,
        s. Measured in simulated time (sensors' t) in lockstep and on the
        wall clock in real time. Default 1.0.
    clock_mode : str
        ``'lockstep'`` (default) or ``'realtime'``; selects the clock of the
        nav timeout.
    gyro_frozen_ticks : int
        A gyro whose psi and r are bitwise identical over this many
        consecutive ticks while a yaw moment is commanded is declared
        frozen. Default 10 (1 s).
    gyro_frozen_min_yaw_Nm : float
        Smallest commanded yaw moment alpha_psi (u_blr - u_slr) that counts
        as "yaw commanded" for the frozen-gyro test, N m. Default 0.5
        (about 5 % of the 9.2 N m available at 24 V).
    depth_rate : str
        How the depth rate w is estimated from the depth sensor: ``'model'``
        (default: an alpha-beta filter whose prediction integrates the heave
        model with the commanded v_vert) or ``'filter'`` (alpha-beta filter
        with a constant-rate prediction).
    depth_alpha : float
        Position gain of the depth alpha-beta filter, 1. Default 0.5.
    depth_beta : float
        Rate gain of the depth alpha-beta filter, 1 (the rate correction is
        beta/dt times the residual). Default 0.15 (close to the critically
        damped beta = alpha^2/(2 - alpha)).
    current_estimation : bool
        True (default): estimate the nav-frame current u_c of eq 5 from the
        fix innovations and use it in the predictor (eq 5) and in the
        sliding surface and control (zdot = h x + u_c^ in eqs 8-17); see
        ``execution.predictor.current_update`` and docs/ROBUSTNESS.md (or,
        with ``kf_current_state``, as a state of the Kalman filter).
        False: the paper's model, u_c = 0 (eq 9).
    current_gain : float
        k_c, the fraction of a quiet interval's innovation rate added to
        the current estimate per fix, 1. Default 0.3 (the estimate error
        shrinks by 0.7 per fix, about 4 s: 90 % in about 25 s).
    current_rate_var_m2_s2 : float
        s_c^2: with ``fix_var_source`` 'reported' the gain of a fix is
        ``current_gain`` s_c^2 / (s_c^2 + 2 R / dt^2), R the fix's reported
        variance and dt the fix interval (``execution.predictor``
        ``current_update``), m^2/s^2. Default 2.5e-5 ((5 mm/s)^2). inf: the
        gain as it is.
    current_max_m_s : float
        Bound on |u_c^|, m/s; an innovation rate above it is not taken as
        a current (a lag transient, a false fix). Default 0.1 (five times
        the 0.02 m/s of the 'current' scenario; the vehicle's sway speed at
        24 V is 0.16 m/s).
    current_min_interval_s, current_max_interval_s : float
        A fix interval (time since the previous fix) outside this range
        does not update the estimate, s. Defaults 1.0 (shorter: the
        innovation is sonar noise over a tiny interval) and 15.0 (longer:
        the model's own error has grown too much; re-searches).
    current_quiet_speed_m_s : float
        A tick is quiet (counts for the current estimate) only when
        |u^| and |v^| are at most this, m/s. Default 0.05: holding, not
        moving between poses.
    current_quiet_V : float
        ... and the rear-screw voltages |v_ls|, |v_rs| are at most this, V.
        Default 10.0: the unmodelled open-screw lag (section 7) makes the
        model's X error between fixes large while the screws work hard
        (paper_tank: 0.05-0.08 m/s innovation rates at 11-16 V).
    current_settle_fixes : int
        The current estimate switches on (and a tick counts as quiet) only
        once the position has settled too, judged on the sonar: the last
        this many fixes since the set-point was given lie within
        ``current_settle_spread_m`` of each other on each axis and the
        oldest of them is at most ``current_settle_window_s`` old.
        Default 3 (two fix intervals). Judging on the fixes, not the
        model, is the point: the model can believe the vehicle stopped
        while the lag carries it on.
    current_settle_spread_m : float
        Largest spread (max - min, per axis) of those fixes, m. Default
        0.05 (sonar scatter is 1-2 cm; a vehicle still drifting at 1 cm/s
        spreads them 8 cm over two 4 s intervals).
    current_settle_window_s : float
        Age limit of the oldest of those fixes, s. Default 15.0.
    current_quiet_grace_s : float
        Ticks this soon after a fix do not break a quiet interval, s.
        Default 3.0: right after a reset (eq 24) the controller corrects
        with a short kick of the screws (up to ~16 V, |u^| up to ~0.06 m/s
        for about 2 s); without this grace every interval of a vehicle held
        off its set-point by a wrong current estimate counts as busy and the
        estimate is never corrected (seen with the sparse sonar: held 0.3 m
        short of pose 5 for 150 s).
    kf_force_bias : bool
        True: the ``'kalman'`` filter's state is augmented with a body-frame
        acceleration bias (b_u, b_v) added to eq 4, a random walk learnt
        from the fix innovations (``execution.predictor.propagate_cov_bias``;
        docs/ESTIMATION.md, "Following a plant that differs from the
        model"). Default False (measured, not better: see that section);
        the paper's model has no bias.
    kf_bias_psd_m2_s5 : float
        Density of the bias's random walk, m^2/s^5 (a bias that wanders by
        sqrt(q t) m/s^2 over t s). Default 1e-6 ((1e-3 m/s^2)^2 per s: the
        bias of a lag mismatch changes with the command within seconds).
    kf_bias_initial_var_m2_s4 : float
        The bias's initial variance, m^2/s^4. Default 1e-4 ((0.01 m/s^2)^2,
        about the model's thrust acceleration at 3 V on the rear screws).
    kf_bias_max_m_s2 : float
        Largest magnitude of the bias estimate (clipped after each fix),
        m/s^2. Default 0.02.
    kf_lag_gain : bool
        True (with ``lag_compensation``): the same augmented state, but the
        bias is a gain k per axis times the lag deficit, the thrust
        acceleration alpha (V|V| - Omega|Omega|) / M that the model's shafts
        have not built up yet: k = 1 is a plant without lag, k < 0 one that
        lags more than the model. Exclusive with ``kf_force_bias``.
        Default False (docs/ESTIMATION.md, "Following a plant that differs
        from the model").
    kf_lag_gain_psd_per_s : float
        Density of the gain's random walk, 1/s. Default 1e-3.
    kf_lag_gain_initial_var : float
        The gain's initial variance, 1. Default 4.0 (a gain of +-2: from a
        plant without lag to one lagging much more; smaller learns the
        lag_off plant's k = 1 too slowly).
    kf_lag_gain_max : float
        Largest magnitude of each gain (clipped, as a vector, after each
        fix), 1. Default 2.0.
    kf_current_state : bool
        True (with ``current_estimation`` and ``fix_mode`` 'kalman'): the
        nav-frame current (u_c, v_c) of eq 5 is a state of the Kalman
        filter, a random walk that enters the position rates (zdot =
        h x + u_c) on every tick, moving or not, and is learnt at every fix
        through its covariance with the position
        (``execution.predictor.propagate_cov_current``); it replaces the
        settled-only estimate (``current_gain``, ``current_quiet_*``,
        ``current_settle_*`` are then unused), and the law takes it as a
        feed-forward on every hold tick. Exclusive with ``kf_force_bias``
        and ``kf_lag_gain``. False: the settled-only estimate
        (``execution.predictor.current_update``). Default False
        (docs/ESTIMATION.md, "A current state in the Kalman filter").
    kf_current_psd_m2_s3 : float
        Density of the current's random walk on each nav axis, m^2/s^3
        (the current wanders by sqrt(q t) m/s over t s). Default 5e-6
        (2.2 mm/s in 1 s, 1.4 cm/s in 40 s; a Gauss-Markov current of std
        sigma and correlation time tau has 2 sigma^2 / tau, 7e-6 for
        gm_current's 0.01 m/s and 30 s). 1e-6 held the steady current a
        little worse and gm_current much worse, 2e-5 gm_current a little
        better and the still worlds worse (docs/ESTIMATION.md, "A current
        state in the Kalman filter").
    kf_current_initial_var_m2_s2 : float
        The current's variance before the first fix, per axis, m^2/s^2.
        Default 4e-4 ((0.02 m/s)^2, a tank current of a few cm/s).
    kf_current_feedforward : bool
        True (default): with ``kf_current_state`` the law takes the filter's
        current as a feed-forward (zdot = h x + u_c^ in eqs 8-17) on every
        hold tick once a fix has come; False: the law is given no current
        (the filter still carries it in eq 5).
    kf_current_auto : bool
        True (with ``current_estimation``, ``fix_mode`` 'kalman' and
        ``kf_current_state`` False): the filter starts with the settled-only
        estimate, as with ``kf_current_state`` off, and switches the current
        state on by itself, for the rest of the run, once the mean NIS of
        the last ``kf_current_auto_fixes`` new fixes has exceeded
        ``kf_current_auto_nis`` at ``kf_current_auto_count`` fixes in a row
        (``execution.predictor.CurrentLatch``); the current's variance then
        starts at ``kf_current_initial_var_m2_s2`` at the oldest stored
        record, and the stored history's fixes are re-applied. Inert with
        ``kf_force_bias`` and ``kf_lag_gain``: with either on it does
        nothing. Default True: the still worlds never switch it on, so their
        results are those of the settled-only estimate, and the measured
        worlds with a current or a mismatched model were not made worse
        (docs/ESTIMATION.md, "Switching the current state on by itself").
    kf_current_auto_fixes : int
        Window of the mean NIS, new fixes (>= 1). Default 4 (6 before the
        mean test, ``kf_current_auto_mean_alpha``, was on).
    kf_current_auto_nis : float
        Threshold on that mean, 1 (> 0; a consistent filter's mean is 2,
        the NIS having 2 degrees of freedom). Default 3.0 (4.0 without the
        mean test).
    kf_current_auto_count : int
        Consecutive new fixes whose window mean exceeds the threshold
        before the switch closes, fixes (>= 1). Default 2 (6 without the
        mean test).
    kf_current_auto_mean_alpha : float
        0: the switch looks at the NIS alone. In (0, 1): a fix
        counts towards ``kf_current_auto_count`` only if, as well, the last
        ``kf_current_auto_mean_fixes`` normalised nav-frame fix innovations
        fail Student's t test of a zero mean at this joint false-alarm level
        (``execution.innovation_test``), 1: a current drifts one way in the
        nav frame, a mismatched lag pushes along a command that changes sign.
        Default 0.01: with it the switch closes earlier in a current and
        stayed off in every shrouded, lag_off, noisy_sonar and paper_tank
        envelope run measured (docs/ESTIMATION.md, "Switching the current
        state on by itself").
    kf_current_auto_mean_fixes : int
        Innovations in that test, fixes (>= 2). Default 6.
    kf_current_nis_max : float
        A fix whose normalised innovation squared e^T S^-1 e (S = C_pp +
        R I, the prior position covariance plus the fix variance; 2
        degrees of freedom) exceeds this does not correct the current (the
        position and velocity take it as usual): a current moves the
        position slowly, within the covariance it builds up, while a false
        fix jumps, 1. Default inf (every fix).
    """

    vehicle: VehicleParams
    control: ControlParams
    fix_mode: str = "kalman"
    sonar_var_m2: float = 0.0025
    kf_fix_var_m2: float = 1e-3
    fix_var_source: str = "reported"
    kf_fix_var_floor_m2: float = 1e-3
    kf_fix_var_scale: float = 1.0
    kf_accel_psd_m2_s3: float = 5e-7
    kf_pos_psd_m2_s: float = 1e-5
    kf_station_accel_psd_m2_s3: float = 1e-7
    kf_thrust_accel_s: float = 0.02
    kf_thrust_adapt_fixes: int = 6
    kf_thrust_adapt_min_fixes: int = 2
    kf_thrust_adapt_nis: float = 2.0
    kf_thrust_adapt_nis_lo: float = 1.0
    kf_station_pos_psd_m2_s: float = 1e-6
    kf_station_radius_m: float = 0.15
    kf_station_speed_m_s: float = 0.05
    kf_station_position_only: bool = False
    station_lambda_per_s: float = 0.1
    station_lambda_max_current_m_s: float = 0.005
    station_lambda_test_fixes: int = 4
    station_lambda_test_alpha: float = 0.05
    kf_gate_nis_chi2: float = math.inf
    kf_consistency_gate_m: float = math.inf
    kf_consistency_fixes: int = 4
    kf_consistency_min_fixes: int = 3
    kf_consistency_window_s: float = 13.0
    kf_consistency_scope: str = "always"
    kf_consistency_follow_last: bool = False
    kf_gate_max_rejects: int = 2
    kf_gate_action: str = "reject"
    kf_initial_pos_var_m2: float = 100.0
    kf_initial_vel_var_m2_s2: float = 1e-4
    lag_compensation: bool = True
    screw_lag_a: float = 0.08
    lateral_lag_a: float = 1.0
    lag_command_tau_s: float = 0.3
    model_var_rate_m2_s: float = 0.01
    model_var_initial_m2: float = math.inf
    reaching: str = "sat"
    apply_at_arrival: bool = False
    history_s: float = 30.0
    predictor_substeps: int = 1
    hold_requires_fix: bool = True
    sensors_timeout_s: float = 0.5
    nav_timeout_s: float = 1.0
    clock_mode: str = "lockstep"
    gyro_frozen_ticks: int = 10
    gyro_frozen_min_yaw_Nm: float = 0.5
    depth_rate: str = "model"
    depth_alpha: float = 0.5
    depth_beta: float = 0.15
    current_estimation: bool = True
    current_gain: float = 0.3
    current_rate_var_m2_s2: float = 2.5e-5
    current_max_m_s: float = 0.1
    current_min_interval_s: float = 1.0
    current_max_interval_s: float = 15.0
    current_quiet_speed_m_s: float = 0.05
    current_quiet_V: float = 10.0
    current_quiet_grace_s: float = 3.0
    current_settle_fixes: int = 3
    current_settle_spread_m: float = 0.05
    current_settle_window_s: float = 15.0
    kf_force_bias: bool = False
    kf_bias_psd_m2_s5: float = 1e-6
    kf_bias_initial_var_m2_s4: float = 1e-4
    kf_bias_max_m_s2: float = 0.02
    kf_lag_gain: bool = False
    kf_lag_gain_psd_per_s: float = 1e-3
    kf_lag_gain_initial_var: float = 4.0
    kf_lag_gain_max: float = 2.0
    kf_current_state: bool = False
    kf_current_psd_m2_s3: float = 5e-6
    kf_current_initial_var_m2_s2: float = 4e-4
    kf_current_nis_max: float = math.inf
    kf_current_feedforward: bool = True
    kf_current_auto: bool = True
    kf_current_auto_fixes: int = 4
    kf_current_auto_nis: float = 3.0
    kf_current_auto_count: int = 2
    kf_current_auto_mean_alpha: float = 0.01
    kf_current_auto_mean_fixes: int = 6

    def __post_init__(self):
        _check_choice("execution.fix_mode", self.fix_mode, FIX_MODES)
        _check_choice("execution.fix_var_source", self.fix_var_source,
                      FIX_VAR_SOURCES)
        _check_choice("execution.reaching", self.reaching, REACHING)
        _check_choice("execution.kf_consistency_scope",
                      self.kf_consistency_scope, CONSISTENCY_SCOPES)
        _check_choice("execution.kf_gate_action", self.kf_gate_action,
                      GATE_ACTIONS)
        for name in ("kf_gate_nis_chi2", "kf_consistency_gate_m", "kf_current_nis_max"):
            v = getattr(self, name)
            if not isinstance(v, (int, float)) or isinstance(v, bool) \
                    or math.isnan(v) or v <= 0:
                raise ParamsError(f"must be a number > 0 (inf: off), got {v!r}",
                                  f"execution.{name}")
        v = self.kf_consistency_window_s
        if not isinstance(v, (int, float)) or isinstance(v, bool) \
                or not math.isfinite(v) or v <= 0:
            raise ParamsError(f"must be a finite number > 0, got {v!r}",
                              "execution.kf_consistency_window_s")
        for name in ("kf_consistency_fixes", "kf_consistency_min_fixes"):
            v = getattr(self, name)
            if not isinstance(v, int) or isinstance(v, bool) or v < 1:
                raise ParamsError(f"must be an integer >= 1, got {v!r}",
                                  f"execution.{name}")
        if self.kf_consistency_min_fixes > self.kf_consistency_fixes:
            raise ParamsError("must be at most kf_consistency_fixes",
                              "execution.kf_consistency_min_fixes")
        v = self.kf_gate_max_rejects
        if not isinstance(v, int) or isinstance(v, bool) or v < 0:
            raise ParamsError(f"must be an integer >= 0, got {v!r}",
                              "execution.kf_gate_max_rejects")
        _check_choice("execution.clock_mode", self.clock_mode, CLOCK_MODES)
        _check_choice("execution.depth_rate", self.depth_rate,
                      DEPTH_RATE_MODES)
        for name in ("sonar_var_m2", "model_var_rate_m2_s",
                     "model_var_initial_m2"):
            v = getattr(self, name)
            if not isinstance(v, (int, float)) or isinstance(v, bool) \
                    or math.isnan(v) or v < 0:
                raise ParamsError(f"must be a number >= 0, got {v!r}",
                                  f"execution.{name}")
        for name in ("history_s", "sensors_timeout_s", "nav_timeout_s"):
            v = getattr(self, name)
            if not isinstance(v, (int, float)) or isinstance(v, bool) \
                    or not math.isfinite(v) or v <= 0:
                raise ParamsError(f"must be a finite number > 0, got {v!r}",
                                  f"execution.{name}")
        for name in ("kf_station_radius_m", "kf_station_speed_m_s",
                     "station_lambda_max_current_m_s"):
            v = getattr(self, name)
            if not isinstance(v, (int, float)) or isinstance(v, bool) \
                    or math.isnan(v) or v < 0:
                raise ParamsError(f"must be a number >= 0, got {v!r}",
                                  f"execution.{name}")
        v = self.station_lambda_test_fixes
        if not isinstance(v, int) or isinstance(v, bool) or v < 0 or v == 1:
            raise ParamsError(f"must be 0 or an int >= 2, got {v!r}",
                              "execution.station_lambda_test_fixes")
        v = self.kf_thrust_adapt_fixes
        if not isinstance(v, int) or isinstance(v, bool) or v < 0:
            raise ParamsError(f"must be an integer >= 0, got {v!r}",
                              "execution.kf_thrust_adapt_fixes")
        v = self.kf_thrust_adapt_min_fixes
        if not isinstance(v, int) or isinstance(v, bool) or v < 1 \
                or (self.kf_thrust_adapt_fixes and v > self.kf_thrust_adapt_fixes):
            raise ParamsError(f"must be an integer >= 1 and at most kf_thrust_adapt_fixes, got {v!r}",
                              "execution.kf_thrust_adapt_min_fixes")
        v = self.kf_thrust_adapt_nis
        if not isinstance(v, (int, float)) or isinstance(v, bool) \
                or not math.isfinite(v) or v <= 0:
            raise ParamsError(f"must be a finite number > 0, got {v!r}",
                              "execution.kf_thrust_adapt_nis")
        v = self.kf_thrust_adapt_nis_lo
        if not isinstance(v, (int, float)) or isinstance(v, bool) \
                or not 0.0 <= v < self.kf_thrust_adapt_nis:
            raise ParamsError(f"must be a number >= 0 and below kf_thrust_adapt_nis, got {v!r}",
                              "execution.kf_thrust_adapt_nis_lo")
        v = self.station_lambda_test_alpha
        if not isinstance(v, (int, float)) or isinstance(v, bool) \
                or not 0.0 < v < 1.0:
            raise ParamsError(f"must be a number in (0, 1), got {v!r}",
                              "execution.station_lambda_test_alpha")
        for name in ("station_lambda_per_s",
                     "kf_fix_var_m2", "kf_fix_var_floor_m2", "kf_fix_var_scale",
                     "kf_accel_psd_m2_s3", "kf_pos_psd_m2_s",
                     "kf_station_accel_psd_m2_s3", "kf_station_pos_psd_m2_s",
                     "kf_thrust_accel_s",

                     "kf_initial_pos_var_m2",
                     "kf_initial_vel_var_m2_s2", "current_settle_window_s",
                     "current_settle_spread_m"):
            v = getattr(self, name)
            if not isinstance(v, (int, float)) or isinstance(v, bool) \
                    or not math.isfinite(v) or v < 0:
                raise ParamsError(f"must be a finite number >= 0, got {v!r}",
                                  f"execution.{name}")
        for name in ("screw_lag_a", "lateral_lag_a", "lag_command_tau_s"):
            v = getattr(self, name)
            if not isinstance(v, (int, float)) or isinstance(v, bool) \
                    or not math.isfinite(v) or v <= 0:
                raise ParamsError(f"must be a finite number > 0, got {v!r}",
                                  f"execution.{name}")
        for name in ("predictor_substeps", "gyro_frozen_ticks",
                     "current_settle_fixes"):
            v = getattr(self, name)
            if not isinstance(v, int) or isinstance(v, bool) or v < 1:
                raise ParamsError(f"must be an integer >= 1, got {v!r}",
                                  f"execution.{name}")
        v = self.current_rate_var_m2_s2
        if not isinstance(v, (int, float)) or isinstance(v, bool) \
                or math.isnan(v) or v <= 0:
            raise ParamsError(f"must be a number > 0 (inf allowed), got {v!r}",
                              "execution.current_rate_var_m2_s2")
        for name in ("current_gain", "current_max_m_s",
                     "current_min_interval_s", "current_quiet_speed_m_s",
                     "current_quiet_V", "current_quiet_grace_s"):
            v = getattr(self, name)
            if not isinstance(v, (int, float)) or isinstance(v, bool) \
                    or not math.isfinite(v) or v < 0:
                raise ParamsError(f"must be a finite number >= 0, got {v!r}",
                                  f"execution.{name}")
        if not 0.0 < self.current_gain <= 1.0:
            raise ParamsError("must be in (0, 1]", "execution.current_gain")
        v = self.current_max_interval_s
        if not isinstance(v, (int, float)) or isinstance(v, bool) \
                or math.isnan(v) or v < self.current_min_interval_s:
            raise ParamsError("must be a number >= current_min_interval_s",
                              "execution.current_max_interval_s")
        for name in ("apply_at_arrival", "hold_requires_fix",
                     "current_estimation", "lag_compensation",
                     "kf_station_position_only", "kf_consistency_follow_last"):
            if not isinstance(getattr(self, name), bool):
                raise ParamsError("must be true or false",
                                  f"execution.{name}")
        for name in ("kf_force_bias", "kf_lag_gain", "kf_current_state",
                     "kf_current_feedforward", "kf_current_auto"):
            if not isinstance(getattr(self, name), bool):
                raise ParamsError("must be true or false", f"execution.{name}")
        if self.kf_current_state and (self.kf_force_bias or self.kf_lag_gain):
            raise ParamsError("kf_current_state excludes kf_force_bias and kf_lag_gain",
                              "execution.kf_current_state")
        for name in ("kf_current_auto_fixes", "kf_current_auto_count"):
            v = getattr(self, name)
            if not isinstance(v, int) or isinstance(v, bool) or v < 1:
                raise ParamsError(f"must be an integer >= 1, got {v!r}",
                                  f"execution.{name}")
        v = self.kf_current_auto_nis
        if not isinstance(v, (int, float)) or isinstance(v, bool) \
                or not math.isfinite(v) or v <= 0:
            raise ParamsError(f"must be a finite number > 0, got {v!r}",
                              "execution.kf_current_auto_nis")
        v = self.kf_current_auto_mean_alpha
        if not isinstance(v, (int, float)) or isinstance(v, bool) \
                or not math.isfinite(v) or not 0.0 <= v < 1.0:
            raise ParamsError(f"must be a number in [0, 1), got {v!r}",
                              "execution.kf_current_auto_mean_alpha")
        v = self.kf_current_auto_mean_fixes
        if not isinstance(v, int) or isinstance(v, bool) or v < 2:
            raise ParamsError(f"must be an integer >= 2, got {v!r}",
                              "execution.kf_current_auto_mean_fixes")
        if self.kf_force_bias and self.kf_lag_gain:
            raise ParamsError("kf_force_bias and kf_lag_gain exclude each other",
                              "execution.kf_lag_gain")
        for name in ("kf_bias_psd_m2_s5", "kf_bias_initial_var_m2_s4",
                     "kf_bias_max_m_s2", "kf_lag_gain_psd_per_s",
                     "kf_lag_gain_initial_var", "kf_lag_gain_max",
                     "kf_current_psd_m2_s3", "kf_current_initial_var_m2_s2"):
            v = getattr(self, name)
            if not isinstance(v, (int, float)) or isinstance(v, bool) \
                    or not math.isfinite(v) or v < 0:
                raise ParamsError(f"must be a finite number >= 0, got {v!r}",
                                  f"execution.{name}")
        if not 0.0 < self.depth_alpha <= 1.0:
            raise ParamsError("must be in (0, 1]", "execution.depth_alpha")
        if not 0.0 <= self.depth_beta < 4.0 - 2.0 * self.depth_alpha:
            raise ParamsError("must be in [0, 4 - 2 alpha) for a stable "
                              "filter", "execution.depth_beta")
        if self.gyro_frozen_min_yaw_Nm < 0:
            raise ParamsError("must be >= 0",
                              "execution.gyro_frozen_min_yaw_Nm")


def _check_choice(key, value, choices):
    if value not in choices:
        raise ParamsError(f"must be one of {', '.join(choices)}, got "
                          f"{value!r}", key)


# toml section -> dataclass for the vehicle; [sonar_mount] is not ours.
_VEHICLE_SECTIONS = ("model", "heave", "thrusters")
_CONTROL_SECTION = "control"


def _flatten_overrides(overrides):
    """Turn ``{'model': {'b_x_kg_m': 1}}`` and ``{'model.b_x_kg_m': 1}`` into pairs."""
    out = {}
    if overrides is None:
        return out
    if not isinstance(overrides, dict):
        raise ParamsError("overrides must be a dict")
    for key, value in overrides.items():
        if not isinstance(key, str):
            raise ParamsError("override keys must be strings", str(key))
        if isinstance(value, dict):
            for sub, v in value.items():
                out[(key, str(sub))] = v
        elif "." in key:
            sec, _, sub = key.partition(".")
            out[(sec, sub)] = value
        else:
            raise ParamsError("expected 'section.key' or a section dict", key)
    return out


def _number(key, value):
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParamsError(f"must be a number, got {value!r}", key)
    value = float(value)
    if not math.isfinite(value):
        raise ParamsError("must be finite", key)
    return value


def load_params(path=None, overrides=None) -> ExecutionParams:
    """Load the execution level's parameters.

    Parameters
    ----------
    path : str or Path, optional
        The vehicle file; default ``config/vehicle.toml`` under the
        repository root (`common.config.config_path`).
    overrides : dict, optional
        Changes applied after loading, either nested by section
        (``{'model': {'b_x_kg_m': 70.0}, 'execution': {'fix_mode': 'variance'}}``)
        or dotted (``{'model.b_x_kg_m': 70.0}``). Sections: ``model``, ``heave``,
        ``thrusters`` (-> :class:`VehicleParams`), ``control``
        (-> :class:`ControlParams`), ``execution`` (-> the other fields of
        :class:`ExecutionParams`). Use it to give the controller a model
        with parameter errors.

    Returns
    -------
    ExecutionParams

    Raises
    ------
    ParamsError
        Unknown or missing key, non-numeric value, or a file that cannot
        be read or is not TOML (the message names the file or the key).
    """
    path = Path(path) if path is not None else config_path("vehicle.toml")
    try:
        doc = read_toml(path)
    except ConfigError as exc:
        raise ParamsError(str(exc)) from None
    ov = _flatten_overrides(overrides)

    vfields = {f.name for f in dataclasses.fields(VehicleParams)}
    cfields = {f.name for f in dataclasses.fields(ControlParams)}
    efields = {f.name for f in dataclasses.fields(ExecutionParams)} \
        - {"vehicle", "control"}

    vals_v, vals_c, vals_e = {}, {}, {}
    vsec = {}                      # vehicle key -> its toml section
    for sec in _VEHICLE_SECTIONS + (_CONTROL_SECTION,):
        table = doc.get(sec)
        if not isinstance(table, dict):
            raise ParamsError(f"{path}: missing section [{sec}]", sec)
        target, allowed = ((vals_c, cfields) if sec == _CONTROL_SECTION
                           else (vals_v, vfields))
        for k, v in table.items():
            if k not in allowed:
                raise ParamsError(f"{path}: unknown key", f"{sec}.{k}")
            target[k] = _number(f"{sec}.{k}", v)
            if sec != _CONTROL_SECTION:
                vsec[k] = sec
    for (sec, k), v in ov.items():
        key = f"{sec}.{k}"
        if sec in _VEHICLE_SECTIONS:
            if k not in vfields:
                raise ParamsError("unknown key", key)
            vals_v[k] = _number(key, v)
            vsec[k] = sec
        elif sec == _CONTROL_SECTION:
            if k not in cfields:
                raise ParamsError("unknown key", key)
            vals_c[k] = _number(key, v)
        elif sec == "execution":
            if k not in efields:
                raise ParamsError("unknown key", key)
            vals_e[k] = v
        else:
            raise ParamsError("unknown section", sec)
    for name in vfields - vals_v.keys():
        raise ParamsError(f"{path}: missing key", f"vehicle.{name}")
    for name in cfields - vals_c.keys():
        raise ParamsError(f"{path}: missing key", f"control.{name}")
    for name in ("M_z_kg", "b_z_kg_m", "alpha_z_N_V2", "m_kg", "I_zz_kgm2", "I_azz_kgm2",
                 "alpha_x_N_V2", "alpha_y_N_V2", "alpha_psi_Nm_V2", "v_max_V"):
        if vals_v[name] <= 0:
            raise ParamsError("must be > 0", f"{vsec[name]}.{name}")
    for name in cfields:
        if vals_c[name] <= 0:
            raise ParamsError("must be > 0", f"control.{name}")
    return ExecutionParams(vehicle=VehicleParams(**vals_v),
                           control=ControlParams(**vals_c), **vals_e)
