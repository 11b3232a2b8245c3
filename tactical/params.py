"""Tunable parameters of the tactical level (sonar manager, segmentation,
cylinder test, relative position, navigator).

Every tunable lives here with its default, unit and source. The sonar head
offset (x_s, y_s) is not duplicated: it is read from ``config/vehicle.toml``
``[sonar_mount]`` (the one source shared with the simulation and the
execution level).

References are to Marco & Healey, "Local area navigation using sonar feature
extraction and model based predictive control", AUV '96 ("the paper").
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from pathlib import Path

from common.config import ConfigError, config_path, read_toml, toml_number
from common.hull import validate_outline
from tactical.errors import TacticalParamError

#: Mechanical resolution of the Tritech ST1000 head stepper (paper, section 4).
HEAD_RESOLUTION_RAD = math.radians(0.9)


def load_sonar_mount(path: Path | str | None = None) -> tuple[float, float]:
    """Read the sonar head position in body coordinates.

    Parameters
    ----------
    path : path-like, optional
        TOML file with a ``[sonar_mount]`` table holding ``x_s_m`` and ``y_s_m``
        (m). Default ``config/vehicle.toml`` under the repository root
        (`common.config.config_path`).

    Returns
    -------
    (x_s_m, y_s_m) : tuple of float
        Sonar head position ahead of (x) and to starboard of (y) the centre
        of mass, m (paper eq 19, ``r_s = h(psi) (x_s, y_s)``).

    Raises
    ------
    TacticalParamError
        If the file or the keys are missing or not finite numbers.
    """
    p = Path(path) if path is not None else config_path("vehicle.toml")
    try:
        doc = read_toml(p)
        return (toml_number(doc, "sonar_mount", "x_s_m", source=str(p)),
                toml_number(doc, "sonar_mount", "y_s_m", source=str(p)))
    except ConfigError as exc:
        raise TacticalParamError(str(exc)) from None


def _x_s_default() -> float:
    return load_sonar_mount()[0]


def _y_s_default() -> float:
    return load_sonar_mount()[1]


#: Allowed values of the string-valued fields of :class:`TacticalParams`.
CHOICES = {"cylinder_test": ("range", "fixed"), "fix_method": ("fit", "centre"), "sector_tracking": ("gyro", "paper"),
           "guidance": ("trajectory", "step"), "surface_mode": ("hold", "depth")}


@dataclass(frozen=True)
class TacticalParams:
    """Parameters of the tactical level. SI units, radians.

    Attributes
    ----------
    dr_m : float
        Half-width of the segmentation error band, m (Figure 3, ``+-dr``).
        Default 0.35 m: the cylinder's visible face spans less than r_cyl
        (0.25 m) in range from its centre to a grazing edge, close to all of
        it beyond 2 m; 0.1 m more keeps the edge pixels in the cylinder's
        segment under 5 cm range noise (with 0.25 m a noisy edge pixel split
        off as a one-pixel segment that then failed the front margin as the
        cylinder's "neighbour"); still far narrower than the gap between the
        cylinder and the wall behind it (> 2.5 m anywhere in the tank).
    r_max_m : float
        Maximum operating range, m (Figure 3): a range above it, or 0 (no
        return), is infeasible and replaced by ``r_bar``. Default 8.5 m, the
        diagonal of the 6 m x 6 m tank.
    n_min : int
        Returns that must agree with a candidate range ``r_new`` (after the
        one that opened it) before a new segment is declared (Figure 3).
        Default 3, the paper's clean-tank value.
    n_init : int
        Feasible pings at a fixed bearing averaged into the initial ``r_bar``
        (Figure 3, "initialized by pinging at a fixed bearing"). Default 5.
    init_bearing_rad : float
        Body-relative bearing of the initial fixed-bearing pings, rad.
        Default 0 (dead ahead).
    n_max : int
        Largest pixel count of a cylinder segment (Figure 4, paper: 10).
    n_cyl_min : int
        Smallest pixel count of a cylinder segment (Figure 4, "a sufficient
        number of pixels"). Default 3: the least that has a centre and two
        edges.
    front_margin_m : float
        Figure 4 "in front of the tank walls": the segment's central range
        must be shorter than the mean range of each neighbouring segment (the
        one before and the one after it in the scan, where they exist) by at
        least this margin, m. Default 0.5 m (the wall behind the cylinder is
        more than 1 m further at every Table 1 pose).
    neighbour_min_pixels : int
        Least pixels of a segment that counts as a neighbour in the
        ``front_margin_m`` test, and of a candidate whose range closes the
        segment before it as its next neighbour. Default 2: a lone return
        that agrees with neither side (a false range, section 4's "false
        ranges", or a drop-out's replacement) is not a surface, so the
        neighbour is the segment beyond it (the last one with at least this
        many pixels before; for the next, the range that opens the candidate
        after it). 1: every segment is a neighbour (the behaviour before; a
        false range next to the cylinder then refused it as
        ``behind_neighbour``, docs/GUIDANCE.md).
    centre_margin_m : float
        Figure 4 "central range closer than its edges": central range plus
        this margin must be below both edge ranges, m. Default 0 (strictly
        closer).
    bearing_from_edges : bool
        How the beam bearing psi_s(T) of eq 20 is taken from a cylinder
        segment. True (default): the mean of the nav-frame beam directions
        of the first and last pixels, referred to psi(T); this halves the
        quantisation error of the head step compared with the central ping's
        bearing alone. False: the central ping's bearing (the two middle
        pings' mean for an even count).
    r_cyl_m : float
        Radius of the cylinder, m (mission knowledge; paper section 4: 0.5 m
        diameter). Eq 20.
    x_s_m, y_s_m : float
        Sonar head position in body coordinates, m (eq 19). Default: read
        from ``config/vehicle.toml`` ``[sonar_mount]``.
    psi_sw_rad : float
        Sector sweep width psi_sw, rad (section 5). Default 70 deg, the
        paper's +-35 deg (Figure 2).
    head_step_rad : float
        Head step per ping, rad; a multiple of the ST1000's 0.9 deg. Default
        1.8 deg (Figure 2).
    recentre_tol_rad : float
        The sector centre sent to the head is updated to the eq 21 bearing
        only when they differ by more than this, rad, so the head is not
        re-commanded for sub-step changes. Default 1.8 deg (one step).
    reacquire_timeout_s : float
        Sector sweep without a fix for this long -> ``target_lost`` event and
        back to the continuous sweep, s (section 6, "within a specified
        time"; the paper gives no number). Default 25 s (about six +-35 deg
        passes at 10 pings/s): longer than the longest fix gaps of normal
        runs, the long pose 4 -> pose 5 move and a noisy sonar's holds
        (docs/ROBUSTNESS.md, "Tactical level: reacquisition timeout", has
        the measurements and why it is not shorter).
    pass_gap_rad : float
        A jump of the head bearing between consecutive pings larger than
        this ends the sweep pass (the head was re-commanded), rad. Default
        5 deg (under three 1.8 deg steps).
    pass_gap_s : float
        A gap in ping times longer than this ends the sweep pass (the sonar
        was off), s. Default 0.5 s (five ping periods).
    segment_store_max : int
        Pixels stored per segment; a longer segment (a wall) is still
        counted, only its pixels beyond this are not kept. Default 400
        (one revolution at 0.9 deg).
    fix_gate_m : float
        A fix farther than this from the execution level's current estimate
        is rejected (counted in ``rejected_fixes``, not applied), m: e.g. a
        wall segment mistaken for the cylinder. Default 1.5 m: above the
        largest model-versus-sonar difference at a fix in normal runs
        (docs/ROBUSTNESS.md, "Figures moved from code comments"). ``inf``
        switches the gate off (the paper trusts every
        identified cylinder).
    fix_gate_min_m, fix_gate_sigmas : float
        The gate is ``min(fix_gate_m, fix_gate_min_m + fix_gate_sigmas *
        u)``, with u the position uncertainty since the last fix (``unc_*``),
        m and a pure number. Defaults 0.3 m and 3: one fix interval (4 s)
        after a fix with the vehicle still (u about 0.11 m) the gate is
        0.64 m; after 25 s and 3 m moved (u about 0.24 m) 1.0 m. On noisy_sonar a wall
        piece taken for the cylinder 1 s after a good fix put the estimate
        1.4 m off, inside the 1.5 m gate, which then refused the true
        cylinder. ``fix_gate_sigmas = inf`` gives the fixed gate.
    fix_gate_window_s : float
        The gate applies only while the last accepted fix is at most this
        old, s: after a longer gap the estimate itself is doubtful. Default
        30 s.
    fix_gate_reaccept : int
        This many consecutive rejected fixes that agree with each other
        (within ``fix_gate_m``) are taken as the truth and the last one is
        accepted, so that a drifted estimate cannot lock out good fixes.
        Default 3.
    depth_tol_m : float
        ``depth_reached`` when |depth - depth_com| is below this, m.
        Default 0.05 m.
    surface_tol_m : float
        ``surfaced`` when depth is below this, m. Default 0.05 m.
    sonar_silence_s : float
        With the sonar on, no feasible return (or no valid ping) for this
        long raises a ``fault`` event, s. Default 30 s: longer than
        ``reacquire_timeout_s``, so a sonar that goes silent while tracking
        first loses the target (``target_lost``, back to the continuous
        sweep, the mission's recovery path) and is declared faulty only if
        the continuous sweep stays silent too.
    cylinder_test : str
        How Figure 4's pixel-count bounds are set. ``"range"`` (default): from
        the segment's own central range R_c: a cylinder of radius r_cyl whose
        centre is D = R_c + r_cyl from the head spans 2 asin(r_cyl / D) plus
        the beam width (``beam_width_rad``); divided by the nav-frame angle
        between consecutive pixels of the segment (the head step plus the yaw
        between pings, from each ping's gyro heading) it gives the expected
        count n_exp; the segment passes the count test when
        ``max(n_cyl_min, floor(n_exp (1 - cyl_count_tol_lo))) <= n <=
        ceil(n_exp (1 + cyl_count_tol_hi)) + cyl_count_slack``. ``"fixed"``:
        the paper's ``n_cyl_min <= n <= n_max``.
    convex_tol_m : float
        ``"range"`` test only: the outer pixels (mean of the outer fifth on
        each side) may be up to this much nearer than the central range and
        the segment still counts as convex, m. Default 0.10 m (twice the
        noisy sonar's range noise; see tactical/cylinder.py).
    convex_end_sigmas : float
        ``"range"`` test only: a segment whose nearest measured pixel is at
        one of its ends (half a cylinder, or a slope) is not convex when that
        pixel is nearer than the median measured range by more than this many times
        the pooled range noise (``fix_var_pool_fixes``), a pure number.
        Default 2: with 5 cm noise the cylinder's range profile, flat to a
        few centimetres across its middle, puts the nearest pixel at an end
        in about one pass in five, which lost the target on long moves
        (docs/GUIDANCE.md, "What makes a bad fix"). 0: any amount (as first
        built).
    fix_in_tank : bool
        True (default): a fix whose position lies outside the tank walls
        (``wall_*``) is not used (counted in ``outside_fixes``); False: the
        paper's, every identified cylinder is a fix.
    fix_method : str
        ``"fit"`` (default): the fix of eqs 19-20 from every measured pixel
        of the cylinder segment (tactical/relpos.py ``fit_position``: each
        pixel's own ping time, heading and head position, moved with the
        estimate's velocity, the range of a beam of ``beam_width_rad`` that
        first meets the cylinder, least squares from the eq 20 fix);
        ``"centre"``: the paper's, from the central ping's range and the
        segment's bearing alone. The fit errs less, most of all on noisy
        pings (measured: docs/GUIDANCE.md, "The fix from every pixel").
    fit_outlier_m : float
        Pixels whose range residual exceeds this after the first step of the
        fit are left out, m. Default 0.15 m (three times the noisy sonar's
        range noise).
    fit_max_shift_m : float
        A segment whose fit settles farther than this from its eq 20 fix
        gives no fix at all, m: its pixels are not a cylinder seen from
        there. A fit that does not settle (too few pixels meet the modelled
        beam) leaves the eq 20 fix. Default 0.3 m.
    fit_iterations : int
        Gauss-Newton steps the fit may take to settle, each time it starts
        (again after dropping an outlier pixel). Default 30: a fit whose
        pixels toggle between meeting and missing the modelled beam can need
        more than 10 (docs/GUIDANCE.md, "What makes a bad fix").
    fit_bearing_prior : bool
        True (default): the fit also holds the direction to the cylinder's
        centre taken from the segment's bracketed edges
        (tactical/relpos.py ``edge_bearing``), weighted by its variance
        against the range noise; the ranges alone see the cross-range part of
        the fix poorly. False: ranges only (the fit as first built).
    fix_extent_min_frac : float
        ``"fit"`` method with the edge bearing: a cylinder segment whose
        bracketed angular width, plus the slack of its brackets, is below
        this fraction of the width a cylinder at its central range spans
        saw part of the cylinder only
        (an edge cut off by a drop-out or an absorbed false range, which
        moves its bearing by up to half the missing width) and gives no
        fix; counted in ``partial_fixes``. Default 0.7 (a pure number;
        0 switches the test off).
    fix_var_pool_fixes : int
        The variance sent with each fix (``nav.fix_var``) is s^2 g: g the
        fit's geometry factor (the mean diagonal of (J^T J)^-1,
        tactical/relpos.py ``fit_position``) and s^2 the range noise
        estimated from the squared range residuals of the last this many
        fitted segments pooled (sum of squares over sum of n - 2), so that
        one segment's few pixels do not make its own fix look precise.
        Default 8.
    fix_var_default_m2 : float
        Variance per axis sent with a fix that has no fit (``fix_method``
        "centre", or a fit that does not settle) and with any fix before a
        fit has pooled residuals: the larger of this and s^2 (a central
        ping's range error is about one range error), m^2. Default 1e-3
        (the execution level's fixed R).
    beam_width_rad : float
        Full width of the sonar beam, rad: a beam catches the cylinder over
        its angular width plus the beam width. Default 1.8 deg (ST1000).
    cyl_count_tol_lo : float
        Fraction of the expected pixel count that may be missing (the edge
        pixels graze the cylinder; their ranges are the first to leave the
        segmentation band under noise). Default 0.5.
    cyl_count_tol_hi : float
        Fraction of the expected count that may be exceeded. Default 1.0:
        translating across the line of sight at the guidance's bearing-rate
        limit (0.15 rad/s, 0.86 deg per ping) slows the beam's sweep across
        the cylinder by up to half, doubling the count; false alarms absorbed
        into the segment add a few more.
    cyl_count_slack : int
        Pixels allowed beyond the upper bound (the quantisation of the head
        step: a segment can catch one more pixel at each edge). Default 2.
    sector_tracking : str
        Where eq 21's inputs come from for the sector centre. ``"gyro"``
        (default): at every tick, the heading of the newest ping (each ping
        carries its gyro heading) advanced by the yaw rate to the next ping,
        and the execution level's estimate advanced from its own time to the
        tick by its velocity; the width grows with the estimate's
        uncertainty (below). ``"paper"``: the heading and the position of the
        last estimate, width ``psi_sw_rad``.
    unc_fix_m : float
        Position uncertainty of the estimate just after a fix, m. Default
        0.10 m: about the p95 of the estimate's error in the first seconds
        after a fix on noisy_sonar (the fix's own noise; measured:
        docs/GUIDANCE.md, "The estimate's uncertainty, measured").
    unc_rate_m_s : float
        Growth of the uncertainty per second since the last fix, m/s.
        Default 0.003 m/s.
    unc_per_m : float
        Growth of the uncertainty per metre the estimate moved since the
        last fix. Default 0.02. The three defaults come from the estimate's
        error against the truth at every tick between fixes, as
        ``python -m tactical.calibrate_uncertainty`` measures it over
        envelope runs (the figures, dated: docs/GUIDANCE.md, "The estimate's
        uncertainty, measured"): with the execution level's lag-compensated
        Kalman model the error hardly grows between fixes; most of it is
        the fix's own noise.
    confirm_detections : int
        Identifications of the cylinder that must agree (``confirm_gate_m``)
        before a track starts (the first fix, ``target_found``, or
        ``reacquired`` after a loss). The first one only aims a short
        confirming sector at it (``confirm_timeout_s``); nothing is sent to
        the execution level or the strategic level before the last. Default
        2: a wall piece taken for the cylinder in the continuous sweep must
        not become the first fix, which the fix gate would then hold every
        true one against (the case: docs/GUIDANCE.md, "A track starts on two
        identifications"). 1 is the paper's single identification.
    confirm_gate_m : float
        Two identifications agree when their vehicle positions differ by at
        most this, after the estimate's own displacement between them is
        taken out, m. Default 0.3 m: three times the p95 fix error on
        noisy_sonar, a tenth of the false identification's offset.
    confirm_timeout_s : float
        A first identification that no agreeing one follows within this long
        is dropped and the continuous sweep goes on, s. Default 12 s (three
        passes of the 70 deg sector at 10 pings/s, one and a half at 5).
    sector_edge_pixels : int
        Pixels of the segments on either side of the cylinder that the
        sector must include beyond the cylinder's predicted edges (Figure 3
        needs ``n_min`` of them to close the cylinder's segment, and Figure 4
        needs both neighbours). Default 5.
    research_after_s : float
        In ``"gyro"`` tracking, after this long without a fix the sector is a
        local re-search: at least ``research_width_rad`` wide about the
        predicted bearing, until ``reacquire_timeout_s`` ends it with
        ``target_lost``, s. Default 12 s (three passes of the normal
        sector).
    research_width_rad : float
        Width of the local re-search sector, rad. Default 180 deg (one pass
        in about 10 s).
    guidance : str
        ``"trajectory"`` (default): a change of the commanded pose becomes a
        trajectory (tactical/guidance.py) with commanded rates and
        accelerations in the nav message; ``"step"``: the paper's set-point
        step (rates zero).
    surface_mode : str
        What a ``surface`` directive does horizontally. ``"hold"``
        (default): once the execution level has a fix, hold a pose in mode
        'hold' with depth 0 and the sonar tracking, so a vehicle near a wall
        does not drift into it while it ascends: the directive's set-point
        (the last pose) when the estimate is within
        ``surface_setpoint_radius_m`` of it, else the pose the estimate had
        when the directive came (an abort on the way). Before any fix, as
        ``"depth"``. ``"depth"``: the paper's, mode 'depth' (the horizontal
        thrusters off).
    surface_setpoint_radius_m : float
        See ``surface_mode``, m. Default 0.15 (about twice eq 27's 8 cm:
        the vehicle was holding the set-point).
    wall_x_min_m, wall_x_max_m, wall_y_min_m, wall_y_max_m : float
        Tank walls in the nav frame, m (defaults: the paper's tank, walls at
        X = -3.04 / 2.96, Y = -3 / 3). ``run/supervisor.py`` passes the
        scenario's.
    guide_surge_max_m_s, guide_sway_max_m_s : float
        Body-frame speed ellipse of the trajectory, m/s. Defaults 0.30 and
        0.12 (the saturated steady speeds of the vehicle model are about 1.0
        and 0.16 m/s; the rear screws' force lag and the sway thrusters'
        share in yaw leave the rest as margin).
    guide_accel_max_m_s2 : float
        Acceleration along the path and lateral on an arc, m/s^2. Default
        0.03 (the sway thrusters give about 0.06 m/s^2 at full voltage).
    guide_yaw_rate_max_rad_s, guide_yaw_accel_max_rad_s2 : float
        Turn limits, rad/s and rad/s^2. Defaults 0.15 rad/s (under the head's
        18 deg/s sweep, so the sector keeps up) and 0.03 rad/s^2.
    guide_los_rate_max_rad_s : float
        Largest turn rate of the cylinder's bearing from the head caused by
        the translation, rad/s. Default 0.15.
    guide_wall_com_m, guide_wall_head_m : float
        Clearance of the centre of mass and of the sonar head from the walls
        along the trajectory, m (relaxed to what the start or goal pose has
        when less). Defaults 0.35 and 0.30: the envelope's 0.35 m for the
        centre of mass; for the head, room for the model's error at the end
        of a move, where the truth can overshoot the estimate (docs/GUIDANCE.md,
        "Figures moved from code comments").
    guide_cyl_com_m, guide_cyl_head_m : float
        Clearance of the centre of mass and of the sonar head from the
        cylinder's surface, m. Defaults 0.50 and 0.40: the centre of mass
        keeps r_cyl + 0.40 + x_s = 1.15 m from the cylinder's centre, inside
        the envelope's 1.2 m, and the head 0.40 m from the surface at any
        heading.
    guide_unc_sigmas : float
        The four clearances above grow along a planned trajectory by this
        many times the position uncertainty the estimate would have there
        without a fix (``unc_*`` from the uncertainty at the plan's start,
        the time and the path length), so that the truth, not only the
        estimate, keeps them; a pure number. Default 1 (``unc_*`` is about
        a p95 already). 0: fixed clearances.
    guide_ping_period_ref_s : float
        The ping period for which ``guide_yaw_rate_max_rad_s`` and
        ``guide_los_rate_max_rad_s`` are set, s. When the sonar pings more
        slowly (the period is measured from the pings' times), both limits
        shrink in proportion, so that the beam still sweeps across the
        cylinder at least twice as fast as the cylinder's bearing turns
        (else the cylinder stays in the beam for a segment too long for
        Figure 4: docs/GUIDANCE.md, "five_pose on sparse_sonar"). Default
        0.1 s (10 pings/s).
    guide_hull_outline_m : tuple of (x, y)
        The vehicle's hull outline, body frame (x forward, y to starboard),
        m: the trajectory guidance then keeps the whole outline
        ``guide_hull_clearance_m`` from the walls and the cylinder on every
        planned move (tactical/guidance.py). Default empty: no outline. The
        run (run/supervisor.py) sets it from the scenario's
        ``hull.outline_m``.
    guide_hull_clearance_m, guide_hull_step_s : float
        With an outline: the least distance the outline keeps along a plan,
        m, and the time step at which the plan is checked, s. Defaults 0.05
        m and 0.05 s, the hull limit ``hull_clearance_m`` and
        ``hull_transit_step_s`` of config/mission_defaults.json, which the
        run passes (tests/test_hull_transit.py checks that they agree).
    guide_snap_m, guide_snap_rad : float
        Within this of the goal's position and heading the trajectory
        commands the goal itself with zero rates, m and rad. Defaults 0.01 m
        and 0.01 rad (a step of at most 1 cm and 2.4 cm/s in the law's
        surface, inside its 6 cm/s boundary layer).
    guide_replan_m : float
        When the estimate is farther than this from the trajectory's
        commanded position, the rest of the pose change is planned again from
        the estimate, m. Default 0.5.
    log_every : int
        Invalid pings of one reason are logged for the first one and then
        every ``log_every``-th, to keep a noisy sensor from flooding the log.
        Default 100.
    """

    dr_m: float = 0.35
    r_max_m: float = 8.5
    n_min: int = 3
    n_init: int = 5
    init_bearing_rad: float = 0.0
    n_max: int = 10
    n_cyl_min: int = 3
    front_margin_m: float = 0.5
    neighbour_min_pixels: int = 2
    centre_margin_m: float = 0.0
    bearing_from_edges: bool = True
    r_cyl_m: float = 0.25
    x_s_m: float = field(default_factory=_x_s_default)
    y_s_m: float = field(default_factory=_y_s_default)
    psi_sw_rad: float = math.radians(70.0)
    head_step_rad: float = math.radians(1.8)
    recentre_tol_rad: float = math.radians(1.8)
    reacquire_timeout_s: float = 25.0
    pass_gap_rad: float = math.radians(5.0)
    pass_gap_s: float = 0.5
    segment_store_max: int = 400
    fix_gate_m: float = 1.5
    fix_gate_min_m: float = 0.3
    fix_gate_sigmas: float = 3.0
    fix_gate_window_s: float = 30.0
    fix_gate_reaccept: int = 3
    depth_tol_m: float = 0.05
    surface_tol_m: float = 0.05
    sonar_silence_s: float = 30.0
    log_every: int = 100
    cylinder_test: str = "range"
    convex_tol_m: float = 0.10
    convex_end_sigmas: float = 2.0
    fix_method: str = "fit"
    fix_in_tank: bool = True
    fit_outlier_m: float = 0.15
    fit_max_shift_m: float = 0.3
    fit_iterations: int = 30
    fit_bearing_prior: bool = True
    fix_extent_min_frac: float = 0.7
    fix_var_pool_fixes: int = 8
    fix_var_default_m2: float = 1e-3
    beam_width_rad: float = math.radians(1.8)
    cyl_count_tol_lo: float = 0.5
    cyl_count_tol_hi: float = 1.0
    cyl_count_slack: int = 2
    sector_tracking: str = "gyro"
    unc_fix_m: float = 0.10
    unc_rate_m_s: float = 0.003
    unc_per_m: float = 0.02
    confirm_detections: int = 2
    confirm_gate_m: float = 0.3
    confirm_timeout_s: float = 12.0
    sector_edge_pixels: int = 5
    research_after_s: float = 12.0
    research_width_rad: float = math.radians(180.0)
    guidance: str = "trajectory"
    surface_mode: str = "hold"
    surface_setpoint_radius_m: float = 0.15
    wall_x_min_m: float = -3.04
    wall_x_max_m: float = 2.96
    wall_y_min_m: float = -3.0
    wall_y_max_m: float = 3.0
    guide_surge_max_m_s: float = 0.30
    guide_sway_max_m_s: float = 0.12
    guide_accel_max_m_s2: float = 0.03
    guide_yaw_rate_max_rad_s: float = 0.15
    guide_yaw_accel_max_rad_s2: float = 0.03
    guide_los_rate_max_rad_s: float = 0.15
    guide_wall_com_m: float = 0.35
    guide_wall_head_m: float = 0.30
    guide_cyl_com_m: float = 0.50
    guide_cyl_head_m: float = 0.40
    guide_replan_m: float = 0.5
    guide_snap_m: float = 0.01
    guide_unc_sigmas: float = 1.0
    guide_ping_period_ref_s: float = 0.1
    guide_snap_rad: float = 0.01
    guide_hull_outline_m: tuple = ()
    guide_hull_clearance_m: float = 0.05
    guide_hull_step_s: float = 0.05

    def __post_init__(self) -> None:
        for f in fields(self):
            val = getattr(self, f.name)
            if f.type == "tuple":
                try:
                    object.__setattr__(self, f.name, validate_outline(val))
                except ValueError as exc:
                    raise TacticalParamError(f"TacticalParams.{f.name} {exc}") from None
            elif f.type in ("int",):
                if isinstance(val, bool) or not isinstance(val, int):
                    raise TacticalParamError(f"TacticalParams.{f.name} must be an int, got {val!r}")
            elif f.type in ("bool",):
                if not isinstance(val, bool):
                    raise TacticalParamError(f"TacticalParams.{f.name} must be a bool, got {val!r}")
            elif f.type in ("str",):
                if val not in CHOICES[f.name]:
                    raise TacticalParamError(
                        f"TacticalParams.{f.name} must be one of {CHOICES[f.name]}, got {val!r}")
            else:
                if isinstance(val, bool) or not isinstance(val, (int, float)) or math.isnan(val):
                    raise TacticalParamError(f"TacticalParams.{f.name} must be a number, got {val!r}")
                if f.name not in ("fix_gate_m", "research_after_s", "fix_gate_sigmas") and not math.isfinite(val):
                    raise TacticalParamError(f"TacticalParams.{f.name} must be finite, got {val!r}")
        positive = ("dr_m", "r_max_m", "r_cyl_m", "psi_sw_rad", "head_step_rad",
                    "reacquire_timeout_s", "pass_gap_rad", "pass_gap_s", "fix_gate_m", "fix_gate_window_s",
                    "depth_tol_m", "surface_tol_m", "sonar_silence_s", "research_after_s",
                    "research_width_rad", "guide_surge_max_m_s", "guide_sway_max_m_s",
                    "guide_accel_max_m_s2", "guide_yaw_rate_max_rad_s", "guide_yaw_accel_max_rad_s2",
                    "guide_los_rate_max_rad_s", "guide_replan_m", "fit_outlier_m", "fit_max_shift_m",
                    "fix_gate_min_m", "fix_gate_sigmas", "confirm_gate_m", "confirm_timeout_s",
                    "guide_ping_period_ref_s", "fix_var_default_m2", "guide_hull_step_s")
        for name in positive:
            if getattr(self, name) <= 0:
                raise TacticalParamError(f"TacticalParams.{name} must be > 0, got {getattr(self, name)!r}")
        for name in ("front_margin_m", "centre_margin_m", "recentre_tol_rad", "beam_width_rad", "convex_tol_m",
                     "cyl_count_tol_hi", "unc_fix_m", "unc_rate_m_s", "unc_per_m", "guide_wall_com_m",
                     "guide_wall_head_m", "guide_cyl_com_m", "guide_cyl_head_m", "guide_snap_m", "guide_snap_rad",
                     "guide_unc_sigmas", "fix_extent_min_frac", "convex_end_sigmas", "guide_hull_clearance_m"):
            if getattr(self, name) < 0:
                raise TacticalParamError(f"TacticalParams.{name} must be >= 0, got {getattr(self, name)!r}")
        for name in ("n_min", "n_init", "n_max", "n_cyl_min", "segment_store_max", "log_every",
                     "fix_gate_reaccept", "sector_edge_pixels", "confirm_detections",
                     "fix_var_pool_fixes", "fit_iterations", "neighbour_min_pixels"):
            if getattr(self, name) < 1:
                raise TacticalParamError(f"TacticalParams.{name} must be >= 1, got {getattr(self, name)!r}")
        if self.n_cyl_min > self.n_max:
            raise TacticalParamError(
                f"TacticalParams.n_cyl_min ({self.n_cyl_min}) must not exceed n_max ({self.n_max})")
        if self.segment_store_max <= self.n_max:
            raise TacticalParamError(
                f"TacticalParams.segment_store_max ({self.segment_store_max}) must exceed n_max ({self.n_max})")
        if self.confirm_timeout_s >= self.reacquire_timeout_s:
            raise TacticalParamError(
                f"TacticalParams.confirm_timeout_s ({self.confirm_timeout_s!r}) must be shorter than "
                f"reacquire_timeout_s ({self.reacquire_timeout_s!r})")
        if self.cyl_count_slack < 0:
            raise TacticalParamError(f"TacticalParams.cyl_count_slack must be >= 0, got {self.cyl_count_slack!r}")
        if not 0.0 <= self.cyl_count_tol_lo < 1.0:
            raise TacticalParamError(
                f"TacticalParams.cyl_count_tol_lo must be in [0, 1), got {self.cyl_count_tol_lo!r}")
        if not (self.wall_x_min_m < 0.0 < self.wall_x_max_m and self.wall_y_min_m < 0.0 < self.wall_y_max_m):
            raise TacticalParamError(
                "TacticalParams.wall_*: the walls must enclose the cylinder at the origin, got X "
                f"{self.wall_x_min_m!r}..{self.wall_x_max_m!r}, Y {self.wall_y_min_m!r}..{self.wall_y_max_m!r}")
        if self.research_width_rad > 2 * math.pi:
            raise TacticalParamError(
                f"TacticalParams.research_width_rad must be <= 2 pi, got {self.research_width_rad!r}")
        if self.psi_sw_rad > 2 * math.pi:
            raise TacticalParamError(f"TacticalParams.psi_sw_rad must be <= 2 pi, got {self.psi_sw_rad!r}")
        if not -math.pi < self.init_bearing_rad <= math.pi:
            raise TacticalParamError(
                f"TacticalParams.init_bearing_rad must be in (-pi, pi], got {self.init_bearing_rad!r}")
        steps = self.head_step_rad / HEAD_RESOLUTION_RAD
        if abs(steps - round(steps)) > 1e-6:
            raise TacticalParamError(
                f"TacticalParams.head_step_rad must be a multiple of 0.9 deg, got "
                f"{math.degrees(self.head_step_rad)!r} deg")
