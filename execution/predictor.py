"""Model-based predictor (eqs 4, 5) with the sonar fix update (eqs 22-24).

Between fixes the estimate (X, Y, u, v) is carried forward each 0.1 s tick
by integrating eq 4 (surge and sway, with the voltages held over the tick)
and eq 5 (kinematics zdot = h x + u_c, with the estimated nav-frame current
u_c^; zero when ``current_estimation`` is off, the paper's model), using
the gyro's heading instead of the model's (paper section 5: the gyro is
"synchronous and highly accurate"). Over a tick [t_a, t_b] the heading is
taken as the linear interpolation of the gyro readings psi_a, psi_b (the
shorter way round); eq 4 in surge and sway is uncoupled from r in this
model, so r enters only through psi. Integration: classical RK4,
``predictor_substeps`` steps per tick (more when a fast shaft needs them).

Force lag (``lag_compensation``, default on; paper section 8): the state
also carries a shaft state Omega per horizontal thruster (ls, rs, blr, slr)
with dOmega/dt = a (V|V| - Omega|Omega|) and thrust alpha Omega|Omega| in
eqs 1, 2 (``execution.lag``). Off: the thrust is alpha V|V| at once (eq 6),
the paper's model.

Fix update (eq 22): X^(T) = (1 - K) X^-(T) + K X_v(T), same for Y, with

- ``fix_mode='kalman'`` (default): a Kalman filter on (X, Y, u, v). The
  covariance C (4 x 4) is propagated along the prediction with the model
  linearised about it, over a tick of length h at the mid-tick heading psi:
  Phi = [[I, R(psi) G], [0, D]] with D = diag(exp(d_u h), exp(d_v h)),
  d_u = -2 b_x |u| / M_x, d_v = -2 b_y |v| / M_y (eq 4's drag derivatives)
  and G = diag((exp(d h) - 1) / d), R(psi) the rotation of eq 7; the
  process noise is a white body acceleration of density q on u and v and a
  white position drift of density q_p (``kf_accel_psd_m2_s3``, ``kf_pos_psd_m2_s``):
  Q = [[(q h^3/3 + q_p h) I, q h^2/2 R], [q h^2/2 R^T, q h I]] (the drag's
  damping neglected inside Q). Over a station tick (flagged by the level
  through :meth:`Predictor.set_control`: a fixed set-point, the estimate
  near it and slow) q and q_p are ``kf_station_accel_psd_m2_s3`` and
  ``kf_station_pos_psd_m2_s``, so the filter averages fixes instead of following
  each; otherwise q = ``kf_accel_psd_m2_s3`` + ``kf_thrust_accel_s`` s (a_x^2 +
  a_y^2), a the model's thrust accelerations at the tick's start (the
  force error scales with the force) and s in [0, 1] a scale judged from
  the recent fixes' normalised innovations squared (``kf_thrust_adapt_*``,
  :func:`thrust_noise_scale`: innovations no larger than the filter claims
  say the model's force is right, and the term falls away; s = 1 with the
  switch off). The fix is the measurement z = (X, Y) + n,
  n of variance s_s^2 = ``kf_fix_var_m2`` per axis: S = C_pp + s_s^2 I,
  K = C[:, pos] S^-1 (4 x 2), x += K (z - x_pos), C -= K S K^T. So a fix
  corrects the velocity through the position-velocity covariance that the
  model built up since the last fix. Except at a fix that updates the
  current estimate (the interval was quiet: the vehicle held its pose): its
  innovation is taken as the current's, and the gain's velocity rows are
  zero (Joseph form for C). Without that the filter's velocity absorbs a
  steady current as a slow drift through the water, which at a standstill
  (square-law drag nil) the fixes cannot tell apart, and the current
  estimate learnt a third of a 0.02 m/s current;
- ``fix_mode='reset'``: K = 1 on the position only, the paper's choice
  (eq 24, sigma_s = 0, sigma_m = inf); the velocity is untouched;
- ``fix_mode='variance'``: K = s_m^2 / (s_m^2 + s_s^2) (eq 23), where the
  model's position variance s_m^2 grows at ``model_var_rate_m2_s`` between
  fixes (it starts at ``model_var_initial_m2``, inf by default, so the first
  fix gets K = 1) and becomes (1 - K) s_m^2 after a fix; s_s^2 is
  ``sonar_var_m2``; position only.

The covariance C is propagated in every mode (it is logged); in 'reset' and
'variance' mode a fix sets its position block to the fix's variance
(s_s^2, or (1 - K) s_m^2) and the position-velocity block to zero. Both the
scalar variance and C are part of the state, so replay treats them like the
position.

Gates (beyond the paper; ``ExecutionParams.kf_gate_*``,
``kf_consistency_*``): each new fix is judged once, on the prior state
carried to its own time T (a delayed fix at T, not at its arrival), before
it is applied:

- the innovation gate: NIS = e^T S^-1 e, e = z - (X^-, Y^-), S = C_pp + R I;
  NIS > ``kf_gate_nis_chi2`` (a chi-square quantile, 2 dof) fails;
- the consistency gate: the fix as an offset from the model's own track,
  o = z - (X^- - J), J the sum of the position corrections the fixes have
  made (part of the state, so replayed), against the median of the last
  ``kf_consistency_fixes`` such offsets within ``kf_consistency_window_s``:
  |o - median| > ``kf_consistency_gate_m`` fails (with
  ``kf_consistency_follow_last``, unless the fix lies within that distance
  of the last accepted one's offset too (a truth drifting off
  the model's track, as in a current not yet learnt, moves every fix by
  a few centimetres per interval; an outlier is far from both). The model's motion
  cancels between fixes, so fixes taken metres apart on a move compare as
  well as fixes of one station;
- a failed fix is not applied (``kf_gate_action`` 'reject': it is not
  stored for replay either) or applied with its R inflated ('inflate');
  after ``kf_gate_max_rejects`` rejected fixes in a row the next is
  accepted whatever the gates say (recovery), and every fix, rejected or
  not, enters the consistency history, so fixes that agree among
  themselves move its median: a filter that has left the truth is never
  locked out of it.

The decision is stored with an applied fix (its R factor), so a replay
re-applies it as it was; the gates judge only new fixes.

Current estimate (beyond the paper, its section 8 "handling currents"):
u_c^ is part of the state; each fix whose interval since the previous fix
was quiet (every tick flagged by the level through :meth:`set_control`:
holding near the set-point, see ``ExecutionParams.current_quiet_*``) moves
it by a fraction of the innovation rate, see :func:`current_update`. It
enters eq 5 over quiet ticks only: during a transit the model's error is
dominated by the unmodelled rear-screw lag (section 7, up to 0.5-0.9 m per
fix interval), which an estimate learnt at a pose cannot tell from a
current, and applying it there moved the eq 21 sector off the cylinder on
the long pose 4 -> pose 5 move (docs/ROBUSTNESS.md). Being state, it is
rewritten by replay like the position.

Delayed fixes: a fix is stamped with its detection time T, earlier than
now. Unless ``apply_at_arrival`` is set, it is applied AT T: the stored
state of the tick t_j <= T is integrated to T with that tick's inputs, the
fix applied, and the estimate carried to now by replaying the stored
per-tick inputs (control vector, gyro psi); the stored states are rewritten
and fixes applied earlier inside the replayed span are re-applied at their
own times, so the result is the same as if every fix had come on time.
A fix stamped later than the last tick (T in (t_last, ...)) is kept
pending and applied at T inside the next prediction step (when the gyro
reading that ends the interval is known). A fix older than the history
(``history_s``) is applied at arrival and counted in ``stale_fixes``.
With ``apply_at_arrival`` (the paper's behaviour) every fix is applied to
the current estimate when it arrives, whatever T.

Current state (``kf_current_state``, 'kalman' mode; beyond the paper):
instead of the settled-only estimate above, (u_c^, v_c^) is part of the
Kalman filter's state, a random walk of density ``kf_current_psd_m2_s3``
per nav axis that enters eq 5 on every tick (:func:`propagate_cov_current`);
every fix corrects it through its covariance with the position, moving or
not, and :func:`current_update` is not used. Observability: the fixes see
the sum of the body velocity rotated into the nav frame and the current;
the two are told apart by the model's response to the thrust and the drag
(the drag derivative vanishes at rest) and, at rest, by the ratio of their
noise densities: the station's small acceleration noise leaves a steady
drift to the current.

Automatic current state (``kf_current_auto``; beyond the paper): the
filter starts as with ``kf_current_state`` off (the settled-only estimate
above) and watches the mean NIS of its recent new fixes
(:class:`CurrentLatch`); once that mean has stayed above
``kf_current_auto_nis`` for ``kf_current_auto_count`` fixes in a row the
model is taken to be missing a drift and the current state is switched on
for the rest of the run (latched: once the current is learnt the NIS falls,
and switching it off again would bring the drift back). On switching, every
stored history record's covariance is augmented with the current's block
(``kf_current_initial_var_m2_s2`` on the diagonal, no correlation,
:func:`augment_current_cov`), its mean the settled-only estimate at that
record, and the fixes applied inside the stored history (``history_s``) are
re-applied from its oldest record, as they were, so that the current state
learns from them at once and a fix replayed later learns it too. Before the
latch the filter, the law and the logs are exactly those of
``kf_current_state`` off.

Plain floats and lists only: this runs every tick. The interval's
arithmetic (:func:`advance`, :func:`propagate_cov` and the variance's
growth in ``Predictor._adv``) runs compiled when ``make lib`` has built
execution/_predictor.so (`execution.predictor_c`; the same bits, one call
per interval, and on a tick with no fix to apply one call from the last
history record to the next; ``PHOENIX_EXEC_COMPILED=0`` selects this Python code, which
stays the reference and also does the augmented ``kf_force_bias`` /
``kf_lag_gain`` filter).
"""

from __future__ import annotations

import bisect
import collections
import functools
import math
import operator

from common.angles import wrap_pi
from execution import innovation_test
from execution import lag as lag_mod
from execution import predictor_c

__all__ = ["Predictor", "advance", "propagate_cov", "kalman_update",
           "fix_gain", "current_update", "FixRecord", "propagate_cov_bias",
           "kalman_update_bias", "thrust_noise_scale", "propagate_cov_current",
           "CurrentLatch", "augment_current_cov"]

# history record layout (a list, rewritten by replay). The state part
# rec[_X:_S_END] is (X, Y, u, v, P, cX, cY, t_fix, quiet, O_ls, O_rs, O_blr,
# O_slr, C, JX, JY): position, body rates, scalar model variance, the current
# estimate (nav frame), the time of the last fix applied and whether every
# tick since it was quiet, the modelled shaft states (V) and the covariance
# of (X, Y, u, v) as a flat row-major 16-tuple, and the sum (JX, JY) of the
# position corrections the fixes made (the estimate less it is the model's
# own track, on which the consistency gate compares fixes). The inputs part is the
# applied V|V| per thruster (ls, rs, blr, slr), the gyro reading, the tick's
# quiet flag (counts for the current's update), its drift flag (the
# current enters eq 5) and its station flag (the station process noise).
# With ``kf_force_bias`` the state also carries (BU, BV, CA): the body-frame
# acceleration bias of eq 4 (m/s^2) and the covariance of (X, Y, u, v, BU,
# BV) as a flat row-major 36-tuple (C is then its top-left block); CA is
# None with the switch off. With ``kf_current_state`` CA is instead the
# covariance of (X, Y, u, v, cX, cY), the current in its usual slots.
(_T, _X, _Y, _U, _V, _P, _CX, _CY, _TF, _Q, _O1, _O2, _O3, _O4, _C, _JX, _JY,
 _BU, _BV, _CA,
 _W1, _W2, _W3, _W4, _PSI, _R, _QT, _DR, _ST) = range(29)
_S_END = _CA + 1
#: A record's time and an event's first item, as sort and bisect keys (a C
#: callable: no Python frame for every comparison)
_REC_T = operator.itemgetter(_T)
_FIRST = operator.itemgetter(0)

#: Largest h * (linearised shaft rate 2 a |Omega|) per RK4 step; more
#: substeps are taken when a fast shaft needs them (RK4's stability limit
#: is 2.785; this keeps the error small as well).
_SHAFT_STEP_MAX = 0.5


def advance(vp, X, Y, u, v, om, w, t0, t1, ta, psia, kpsi, substeps,
            lag=None, cX=0.0, cY=0.0, bu=0.0, bv=0.0):
    """Integrate eqs 4 and 5 (and the shaft lag) from t0 to t1, inputs held.

    Eq 5 with its current term: zdot = h(psi) x + u_c, u_c here the
    (constant over the interval) nav-frame drift (cX, cY); u, v are rates
    through the water. Thrust: surge alpha_x (T_ls + T_rs), sway
    alpha_y (T_blr + T_slr) (eqs 1, 2, 6) with T_i = Omega_i |Omega_i| when
    ``lag`` is given (dOmega_i/dt = a_i (w_i - Omega_i|Omega_i|)) and
    T_i = w_i otherwise (the paper's model).

    Parameters
    ----------
    vp : VehicleParams
    X, Y : float
        Position at t0, m.
    u, v : float
        Surge and sway rates at t0, m/s.
    om : tuple of 4 floats
        Shaft states (ls, rs, blr, slr) at t0, V.
    w : tuple of 4 floats
        Applied V|V| per thruster (ls, rs, blr, slr), held, V^2.
    t0, t1 : float
        Interval, s (t1 >= t0).
    ta, psia, kpsi : float
        Heading model psi(s) = psia + kpsi (s - ta): reference time (s),
        heading (rad) and rate (rad/s) of the gyro interpolation.
    substeps : int
        Least number of RK4 steps.
    lag : tuple of 4 floats or None
        Lag coefficients a_i, 1/(V s); None: no lag.
    cX, cY : float, optional
        Nav-frame current u_c of eq 5, m/s (default 0, the paper's model).
    bu, bv : float, optional
        Body-frame acceleration bias added to eq 4's surge and sway rates,
        m/s^2 (``kf_force_bias``; default 0, the paper's model).

    Returns
    -------
    tuple
        (X, Y, u, v, om) at t1, om a tuple of 4 floats.
    """
    span = t1 - t0
    if span <= 0.0:
        return X, Y, u, v, om
    Mx, My = vp.M_x_kg, vp.M_y_kg
    bx, by = vp.b_x_kg_m, vp.b_y_kg_m
    ax2, ay = vp.alpha_x_N_V2, vp.alpha_y_N_V2
    cos, sin = math.cos, math.sin
    if lag is None:
        # eq 6: thrust alpha V|V| at once; the shafts sit at their steady value
        tx = ax2 * (w[0] + w[1]) + Mx * bu
        ty = ay * (w[2] + w[3]) + My * bv
        n = substeps
        h = span / n
        hh = 0.5 * h
        h6 = h / 6.0
        for i in range(n):
            s0 = t0 + i * h
            p1 = psia + kpsi * (s0 - ta)
            p2 = p1 + kpsi * hh
            p4 = p1 + kpsi * h
            c1, s1 = cos(p1), sin(p1)
            c2, s2 = cos(p2), sin(p2)
            c4, s4 = cos(p4), sin(p4)
            k1u = (tx - bx * u * abs(u)) / Mx
            k1v = (ty - by * v * abs(v)) / My
            k1X = c1 * u - s1 * v
            k1Y = s1 * u + c1 * v
            u2 = u + hh * k1u
            v2 = v + hh * k1v
            k2u = (tx - bx * u2 * abs(u2)) / Mx
            k2v = (ty - by * v2 * abs(v2)) / My
            k2X = c2 * u2 - s2 * v2
            k2Y = s2 * u2 + c2 * v2
            u3 = u + hh * k2u
            v3 = v + hh * k2v
            k3u = (tx - bx * u3 * abs(u3)) / Mx
            k3v = (ty - by * v3 * abs(v3)) / My
            k3X = c2 * u3 - s2 * v3
            k3Y = s2 * u3 + c2 * v3
            u4 = u + h * k3u
            v4 = v + h * k3v
            k4u = (tx - bx * u4 * abs(u4)) / Mx
            k4v = (ty - by * v4 * abs(v4)) / My
            k4X = c4 * u4 - s4 * v4
            k4Y = s4 * u4 + c4 * v4
            X += h6 * (k1X + 2.0 * (k2X + k3X) + k4X)
            Y += h6 * (k1Y + 2.0 * (k2Y + k3Y) + k4Y)
            u += h6 * (k1u + 2.0 * (k2u + k3u) + k4u)
            v += h6 * (k1v + 2.0 * (k2v + k3v) + k4v)
        om = tuple(lag_mod.steady_omega(wi) for wi in w)
        return X + cX * span, Y + cY * span, u, v, om
    # with the lag: RK4 on (X, Y, u, v, O1..O4)
    rate = max(2.0 * a * max(abs(o), math.sqrt(abs(wi)))
               for a, o, wi in zip(lag, om, w))
    n = max(substeps, math.ceil(span * rate / _SHAFT_STEP_MAX))
    h = span / n
    hh = 0.5 * h
    h6 = h / 6.0
    a1, a2, a3, a4 = lag
    w1, w2, w3, w4 = w
    o1, o2, o3, o4 = om
    # written out (this runs every tick and on every replayed tick)
    for i in range(n):
        s0 = t0 + i * h
        p1 = psia + kpsi * (s0 - ta)
        p2 = p1 + kpsi * hh
        p4 = p1 + kpsi * h
        c1, s1 = cos(p1), sin(p1)
        c2, s2 = cos(p2), sin(p2)
        c4, s4 = cos(p4), sin(p4)
        # stage 1
        k1X = c1 * u - s1 * v
        k1Y = s1 * u + c1 * v
        k1u = (ax2 * (o1 * abs(o1) + o2 * abs(o2)) - bx * u * abs(u)) / Mx + bu
        k1v = (ay * (o3 * abs(o3) + o4 * abs(o4)) - by * v * abs(v)) / My + bv
        k11 = a1 * (w1 - o1 * abs(o1))
        k12 = a2 * (w2 - o2 * abs(o2))
        k13 = a3 * (w3 - o3 * abs(o3))
        k14 = a4 * (w4 - o4 * abs(o4))
        # stage 2
        u2, v2 = u + hh * k1u, v + hh * k1v
        q1, q2, q3, q4 = o1 + hh * k11, o2 + hh * k12, o3 + hh * k13, o4 + hh * k14
        k2X = c2 * u2 - s2 * v2
        k2Y = s2 * u2 + c2 * v2
        k2u = (ax2 * (q1 * abs(q1) + q2 * abs(q2)) - bx * u2 * abs(u2)) / Mx + bu
        k2v = (ay * (q3 * abs(q3) + q4 * abs(q4)) - by * v2 * abs(v2)) / My + bv
        k21 = a1 * (w1 - q1 * abs(q1))
        k22 = a2 * (w2 - q2 * abs(q2))
        k23 = a3 * (w3 - q3 * abs(q3))
        k24 = a4 * (w4 - q4 * abs(q4))
        # stage 3
        u3, v3 = u + hh * k2u, v + hh * k2v
        q1, q2, q3, q4 = o1 + hh * k21, o2 + hh * k22, o3 + hh * k23, o4 + hh * k24
        k3X = c2 * u3 - s2 * v3
        k3Y = s2 * u3 + c2 * v3
        k3u = (ax2 * (q1 * abs(q1) + q2 * abs(q2)) - bx * u3 * abs(u3)) / Mx + bu
        k3v = (ay * (q3 * abs(q3) + q4 * abs(q4)) - by * v3 * abs(v3)) / My + bv
        k31 = a1 * (w1 - q1 * abs(q1))
        k32 = a2 * (w2 - q2 * abs(q2))
        k33 = a3 * (w3 - q3 * abs(q3))
        k34 = a4 * (w4 - q4 * abs(q4))
        # stage 4
        u4, v4 = u + h * k3u, v + h * k3v
        q1, q2, q3, q4 = o1 + h * k31, o2 + h * k32, o3 + h * k33, o4 + h * k34
        k4X = c4 * u4 - s4 * v4
        k4Y = s4 * u4 + c4 * v4
        k4u = (ax2 * (q1 * abs(q1) + q2 * abs(q2)) - bx * u4 * abs(u4)) / Mx + bu
        k4v = (ay * (q3 * abs(q3) + q4 * abs(q4)) - by * v4 * abs(v4)) / My + bv
        k41 = a1 * (w1 - q1 * abs(q1))
        k42 = a2 * (w2 - q2 * abs(q2))
        k43 = a3 * (w3 - q3 * abs(q3))
        k44 = a4 * (w4 - q4 * abs(q4))
        X += h6 * (k1X + 2.0 * (k2X + k3X) + k4X)
        Y += h6 * (k1Y + 2.0 * (k2Y + k3Y) + k4Y)
        u += h6 * (k1u + 2.0 * (k2u + k3u) + k4u)
        v += h6 * (k1v + 2.0 * (k2v + k3v) + k4v)
        o1 += h6 * (k11 + 2.0 * (k21 + k31) + k41)
        o2 += h6 * (k12 + 2.0 * (k22 + k32) + k42)
        o3 += h6 * (k13 + 2.0 * (k23 + k33) + k43)
        o4 += h6 * (k14 + 2.0 * (k24 + k34) + k44)
    return X + cX * span, Y + cY * span, u, v, (o1, o2, o3, o4)


def propagate_cov(vp, C, u, v, psi, h, q, qp):
    """Covariance of (X, Y, u, v) carried over h: Phi C Phi^T + Q.

    See the module doc for Phi and Q (the model linearised about the body
    rates u, v at heading psi).

    Parameters
    ----------
    vp : VehicleParams
    C : sequence of 16 floats
        Covariance, row-major, units m^2, m^2/s, m^2/s^2.
    u, v : float
        Body rates of the linearisation, m/s.
    psi : float
        Heading of the linearisation, rad.
    h : float
        Interval, s (>= 0).
    q : float
        Body acceleration noise density, m^2/s^3.
    qp : float
        Position drift noise density, m^2/s.

    Returns
    -------
    tuple of 16 floats
    """
    if h <= 0.0:
        return tuple(C)
    du = -2.0 * vp.b_x_kg_m * abs(u) / vp.M_x_kg
    dv = -2.0 * vp.b_y_kg_m * abs(v) / vp.M_y_kg
    Du = math.exp(du * h)
    Dv = math.exp(dv * h)
    gu = (Du - 1.0) / du if du else h
    gv = (Dv - 1.0) / dv if dv else h
    c, s = math.cos(psi), math.sin(psi)
    # blocks of C: A = C_pp, B = C_pv, E = C_vv; Phi = [[I, G], [0, D]]
    a00, a01, a11 = C[0], C[1], C[5]
    b00, b01, b10, b11 = C[2], C[3], C[6], C[7]
    e00, e01, e11 = C[10], C[11], C[15]
    g00, g01, g10, g11 = c * gu, -s * gv, s * gu, c * gv
    # G E
    ge00 = g00 * e00 + g01 * e01
    ge01 = g00 * e01 + g01 * e11
    ge10 = g10 * e00 + g11 * e01
    ge11 = g10 * e01 + g11 * e11
    # G B^T
    gb00 = g00 * b00 + g01 * b01
    gb01 = g00 * b10 + g01 * b11
    gb10 = g10 * b00 + g11 * b01
    gb11 = g10 * b10 + g11 * b11
    qpp = q * h * h * h / 3.0 + qp * h
    qpv = 0.5 * q * h * h
    qvv = q * h
    # C_pp' = A + G B^T + B G^T + G E G^T + Q_pp
    p00 = a00 + 2.0 * gb00 + ge00 * g00 + ge01 * g01 + qpp
    p01 = a01 + gb01 + gb10 + ge00 * g10 + ge01 * g11
    p11 = a11 + 2.0 * gb11 + ge10 * g10 + ge11 * g11 + qpp
    # C_pv' = (B + G E) D + Q_pv, Q_pv = qpv R(psi)
    v00 = (b00 + ge00) * Du + qpv * c
    v01 = (b01 + ge01) * Dv - qpv * s
    v10 = (b10 + ge10) * Du + qpv * s
    v11 = (b11 + ge11) * Dv + qpv * c
    # C_vv' = D E D + Q_vv
    w00 = Du * Du * e00 + qvv
    w01 = Du * Dv * e01
    w11 = Dv * Dv * e11 + qvv
    return (p00, p01, v00, v01,
            p01, p11, v10, v11,
            v00, v10, w00, w01,
            v01, v11, w01, w11)


def _joseph(C, K, r, n):
    """(I - K H) C (I - K H)^T + r K K^T for a position fix (H picks X, Y):
    C flat row-major n x n, K n rows of 2; a flat n*n tuple, symmetric."""
    # A = I - K H: A[i][j] = d_ij - K[i][j] for j < 2
    A = [[(1.0 if i == j else 0.0) - (K[i][j] if j < 2 else 0.0)
          for j in range(n)] for i in range(n)]
    AC = [[sum(A[i][k] * C[n * k + j] for k in range(n)) for j in range(n)]
          for i in range(n)]
    out = [0.0] * (n * n)
    for i in range(n):
        for j in range(i, n):
            y = (sum(AC[i][k] * A[j][k] for k in range(n))
                 + r * (K[i][0] * K[j][0] + K[i][1] * K[j][1]))
            out[n * i + j] = y
            out[n * j + i] = y
    return tuple(out)


def kalman_update(x, C, z, r, position_only=False):
    """Kalman measurement update of (X, Y, u, v) by a position fix.

    ``position_only``: the gain's velocity rows are zero (the innovation is
    not taken as a velocity error: the level's quiet intervals, where it is
    the current estimate's, see the module doc); the covariance then takes
    the Joseph form (I - K H) C (I - K H)^T + K r K^T, right for any gain.

    Parameters
    ----------
    x : sequence of 4 floats
        Prior (X, Y, u, v), m, m, m/s, m/s.
    C : sequence of 16 floats
        Prior covariance, row-major.
    z : tuple of 2 floats
        The fix (X_v, Y_v), m.
    r : float
        Fix variance per axis, m^2 (> 0, or the prior position block must
        be non-singular).

    Returns
    -------
    (x, C) : tuple of 4 floats, tuple of 16 floats
        Posterior; C - K S K^T, symmetrised.
    """
    s00 = C[0] + r
    s01 = C[1]
    s10 = C[4]
    s11 = C[5] + r
    det = s00 * s11 - s01 * s10
    i00, i01, i10, i11 = s11 / det, -s01 / det, -s10 / det, s00 / det
    # K = C[:, 0:2] S^-1
    K = [(C[4 * i] * i00 + C[4 * i + 1] * i10,
          C[4 * i] * i01 + C[4 * i + 1] * i11) for i in range(4)]
    e0 = z[0] - x[0]
    e1 = z[1] - x[1]
    if position_only:
        K[2] = K[3] = (0.0, 0.0)
        xn = (x[0] + K[0][0] * e0 + K[0][1] * e1,
              x[1] + K[1][0] * e0 + K[1][1] * e1, x[2], x[3])
        return xn, _joseph(C, K, r, 4)
    xn = tuple(x[i] + K[i][0] * e0 + K[i][1] * e1 for i in range(4))
    # C - K (H C), H C = rows 0, 1 of C
    out = [0.0] * 16
    for i in range(4):
        for j in range(i, 4):
            y = C[4 * i + j] - K[i][0] * C[j] - K[i][1] * C[4 + j]
            out[4 * i + j] = y
            out[4 * j + i] = y
    return xn, tuple(out)


def propagate_cov_bias(vp, CA, u, v, psi, h, q, qp, qb, su=1.0, sv=1.0):
    """Covariance of (X, Y, u, v, b_u, b_v) carried over h: Phi C Phi^T + Q.

    The state of :func:`propagate_cov` augmented with a body-frame
    acceleration bias b (``kf_force_bias``), a random walk: eq 4 becomes
    udot = f(u) + b_u (likewise v), so over h, linearised as in
    :func:`propagate_cov` (d the drag derivative, D = exp(d h),
    g = (D - 1) / d, k = (g - h) / d, the integral of g; h^2 / 2 at d = 0):

        Phi = [[I, R(psi) G, R(psi) K], [0, D, G], [0, 0, I]]

    with G = diag(g_u, g_v), K = diag(k_u, k_v). Q is that of
    :func:`propagate_cov` with qb h I added on the bias block (the bias
    noise's small cross terms with u and the position neglected).

    Parameters
    ----------
    vp : VehicleParams
    CA : sequence of 36 floats
        Covariance, row-major (m^2, m^2/s, m^2/s^2, m^2/s^3, m^2/s^4).
    u, v : float
        Body rates of the linearisation, m/s.
    psi : float
        Heading of the linearisation, rad.
    h : float
        Interval, s (>= 0).
    q, qp : float
        As in :func:`propagate_cov`, m^2/s^3 and m^2/s.
    qb : float
        Bias random-walk density, m^2/s^5 (1/s for a gain).
    su, sv : float, optional
        The bias state's regressors: the acceleration is b_u su, b_v sv
        (1: the state is the acceleration; ``kf_lag_gain``: the state is a
        gain on the lag deficit su, sv, m/s^2), so its columns of Phi are
        scaled by them.

    Returns
    -------
    tuple of 36 floats
    """
    if h <= 0.0:
        return tuple(CA)
    du = -2.0 * vp.b_x_kg_m * abs(u) / vp.M_x_kg
    dv = -2.0 * vp.b_y_kg_m * abs(v) / vp.M_y_kg

    def gk(d):
        if abs(d * h) < 1e-6:
            return math.exp(d * h), h + 0.5 * d * h * h, 0.5 * h * h + d * h ** 3 / 6.0
        D = math.exp(d * h)
        g = (D - 1.0) / d
        return D, g, (g - h) / d

    Du, gu, ku = gk(du)
    Dv, gv, kv = gk(dv)
    c, s = math.cos(psi), math.sin(psi)
    F = ((1.0, 0.0, c * gu, -s * gv, c * ku * su, -s * kv * sv),
         (0.0, 1.0, s * gu, c * gv, s * ku * su, c * kv * sv),
         (0.0, 0.0, Du, 0.0, gu * su, 0.0),
         (0.0, 0.0, 0.0, Dv, 0.0, gv * sv),
         (0.0, 0.0, 0.0, 0.0, 1.0, 0.0),
         (0.0, 0.0, 0.0, 0.0, 0.0, 1.0))
    FC = [[sum(F[i][k] * CA[6 * k + j] for k in range(6) if F[i][k])
           for j in range(6)] for i in range(6)]
    out = [0.0] * 36
    for i in range(6):
        for j in range(i, 6):
            y = sum(FC[i][k] * F[j][k] for k in range(6) if F[j][k])
            out[6 * i + j] = y
            out[6 * j + i] = y
    qpp = q * h * h * h / 3.0 + qp * h
    qpv = 0.5 * q * h * h
    out[0] += qpp
    out[7] += qpp
    for i, j, y in ((0, 2, qpv * c), (0, 3, -qpv * s), (1, 2, qpv * s),
                    (1, 3, qpv * c)):
        out[6 * i + j] += y
        out[6 * j + i] += y
    out[14] += q * h
    out[21] += q * h
    out[28] += qb * h
    out[35] += qb * h
    return tuple(out)


def kalman_update_bias(x, CA, z, r, learn=(True,) * 6):
    """Kalman update of (X, Y, u, v, b_u, b_v) by a position fix.

    K = C[:, pos] S^-1, S = C_pp + r I; the rows of K whose ``learn`` entry
    is False are zero (that state is not corrected by this fix), and the
    covariance takes the Joseph form (I - K H) C (I - K H)^T + r K K^T,
    right for any gain.

    Parameters
    ----------
    x : sequence of 6 floats
        Prior, m, m, m/s, m/s, m/s^2, m/s^2.
    CA : sequence of 36 floats
        Prior covariance, row-major.
    z : tuple of 2 floats
        The fix (X_v, Y_v), m.
    r : float
        Fix variance per axis, m^2.
    learn : sequence of 6 bools

    Returns
    -------
    (x, CA) : tuple of 6 floats, tuple of 36 floats
    """
    s00 = CA[0] + r
    s01 = CA[1]
    s10 = CA[6]
    s11 = CA[7] + r
    det = s00 * s11 - s01 * s10
    i00, i01, i10, i11 = s11 / det, -s01 / det, -s10 / det, s00 / det
    K = [((CA[6 * i] * i00 + CA[6 * i + 1] * i10,
           CA[6 * i] * i01 + CA[6 * i + 1] * i11) if learn[i] else (0.0, 0.0))
         for i in range(6)]
    e0 = z[0] - x[0]
    e1 = z[1] - x[1]
    xn = tuple(x[i] + K[i][0] * e0 + K[i][1] * e1 for i in range(6))
    return xn, _joseph(CA, K, r, 6)


def propagate_cov_current(vp, CA, u, v, psi, h, q, qp, qc):
    """Covariance of (X, Y, u, v, u_c, v_c) carried over h: Phi C Phi^T + Q.

    The state of :func:`propagate_cov` augmented with the nav-frame current
    (u_c, v_c) of eq 5 (``kf_current_state``), a random walk of density qc
    on each axis that enters the position rates: zdot = h(psi) x + u_c, so
    over h (G, D as in :func:`propagate_cov`)

        Phi = [[I, R(psi) G, h I], [0, D, 0], [0, 0, I]]

    and Q is that of :func:`propagate_cov` plus the current's own, exact
    for a random walk integrated into the position:
    qc [[h^3/3 I, 0, h^2/2 I], [0, 0, 0], [h^2/2 I, 0, h I]].

    Parameters
    ----------
    vp : VehicleParams
    CA : sequence of 36 floats
        Covariance, row-major (m^2, m^2/s, m^2/s^2).
    u, v : float
        Body rates of the linearisation, m/s.
    psi : float
        Heading of the linearisation, rad.
    h : float
        Interval, s (>= 0).
    q, qp : float
        As in :func:`propagate_cov`, m^2/s^3 and m^2/s.
    qc : float
        Density of the current's random walk per nav axis, m^2/s^3.

    Returns
    -------
    tuple of 36 floats
    """
    if h <= 0.0:
        return tuple(CA)
    C4 = propagate_cov(vp, _top4(CA), u, v, psi, h, q, qp)
    du = -2.0 * vp.b_x_kg_m * abs(u) / vp.M_x_kg
    dv = -2.0 * vp.b_y_kg_m * abs(v) / vp.M_y_kg
    Du = math.exp(du * h)
    Dv = math.exp(dv * h)
    gu = (Du - 1.0) / du if du else h
    gv = (Dv - 1.0) / dv if dv else h
    c, s = math.cos(psi), math.sin(psi)
    g00, g01, g10, g11 = c * gu, -s * gv, s * gu, c * gv
    # blocks: F = C_pc (rows X, Y; columns u_c, v_c), H = C_wc (rows u, v), J = C_cc
    f00, f01, f10, f11 = CA[4], CA[5], CA[10], CA[11]
    h00, h01, h10, h11 = CA[16], CA[17], CA[22], CA[23]
    j00, j01, j11 = CA[28], CA[29], CA[35]
    # G H
    gh00 = g00 * h00 + g01 * h10
    gh01 = g00 * h01 + g01 * h11
    gh10 = g10 * h00 + g11 * h10
    gh11 = g10 * h01 + g11 * h11
    hh = h * h
    qpp = qc * hh * h / 3.0
    qpc = 0.5 * qc * hh
    # C_pp' = (4-state) + h (F + F^T) + h (G H + (G H)^T) + h^2 J + qc h^3/3
    p00 = C4[0] + 2.0 * h * (f00 + gh00) + hh * j00 + qpp
    p01 = C4[1] + h * (f01 + f10 + gh01 + gh10) + hh * j01
    p11 = C4[5] + 2.0 * h * (f11 + gh11) + hh * j11 + qpp
    # C_pw' = (4-state) + h H^T D
    b00 = C4[2] + h * h00 * Du
    b01 = C4[3] + h * h10 * Dv
    b10 = C4[6] + h * h01 * Du
    b11 = C4[7] + h * h11 * Dv
    # C_pc' = F + G H + h J + qc h^2/2
    n00 = f00 + gh00 + h * j00 + qpc
    n01 = f01 + gh01 + h * j01
    n10 = f10 + gh10 + h * j01
    n11 = f11 + gh11 + h * j11 + qpc
    # C_wc' = D H
    m00, m01, m10, m11 = Du * h00, Du * h01, Dv * h10, Dv * h11
    # C_cc' = J + qc h
    k00, k01, k11 = j00 + qc * h, j01, j11 + qc * h
    w00, w01, w11 = C4[10], C4[11], C4[15]
    return (p00, p01, b00, b01, n00, n01,
            p01, p11, b10, b11, n10, n11,
            b00, b10, w00, w01, m00, m01,
            b01, b11, w01, w11, m10, m11,
            n00, n10, m00, m10, k00, k01,
            n01, n11, m01, m11, k01, k11)


def augment_current_cov(C, cv0):
    """The 6 x 6 covariance of (X, Y, u, v, u_c, v_c) from the 4 x 4 one of
    (X, Y, u, v) and an uncorrelated current of variance ``cv0`` per axis.

    Parameters
    ----------
    C : sequence of 16 floats
        Covariance of (X, Y, u, v), row-major (m^2, m^2/s, m^2/s^2).
    cv0 : float
        The current's variance per nav axis, m^2/s^2.

    Returns
    -------
    tuple of 36 floats
    """
    return tuple((C[4 * i + j] if i < 4 and j < 4 else
                  (cv0 if i == j else 0.0)) for i in range(6) for j in range(6))


class CurrentLatch:
    """The switch of ``ExecutionParams.kf_current_auto``: on (for good) once
    the mean of the last ``fixes`` NIS values has exceeded ``nis`` at
    ``count`` new fixes in a row.

    A consistent filter's position NIS is chi-square with 2 degrees of
    freedom (mean 2); the mean of ``fixes`` of them is chi-square with
    2 ``fixes`` degrees of freedom over ``fixes``. The false-alarm rates per
    fix on such innovations, of the NIS alone (6 fixes, 4.0, 6 in a row)
    and of the defaults with the mean test, are documented in
    docs/ESTIMATION.md ("Switching the current state on by itself") and
    checked by tests/test_execution_current_auto.py and
    tests/test_execution_current_auto_mean.py.

    Parameters
    ----------
    fixes : int
        Window of the mean, fixes (>= 1).
    nis : float
        Threshold on the window's mean NIS, 1 (> 0).
    count : int
        Consecutive fixes (with a full window) above it, fixes (>= 1).
    mean_alpha : float
        0 (default): the NIS alone. In (0, 1): a fix counts towards the run
        only when, besides the NIS, the last ``mean_fixes`` normalised
        nav-frame innovations fail the zero-mean t test of
        :func:`execution.innovation_test.noise_limited` at this joint level
        (1). A current is a constant drift in the nav frame, so its
        innovations keep one sign; a mismatched thrust lag pushes along the
        command, which changes sign, so its mean stays near zero.
    mean_fixes : int
        Number of innovations in that test, fixes (>= 2).
    """

    def __init__(self, fixes, nis, count, mean_alpha=0.0, mean_fixes=6):
        self._win = collections.deque(maxlen=fixes)
        self._nis = nis
        self._count = count
        self._run = 0
        self._alpha = mean_alpha
        self._innov = collections.deque(maxlen=max(2, mean_fixes))
        self._t_thr = (innovation_test.t_threshold(max(2, mean_fixes), mean_alpha)
                       if mean_alpha > 0.0 else None)
        self.on = False
        #: new fixes seen before the latch closed (None while open)
        self.fixes_to_on = None
        self._seen = 0

    def update(self, nis, innov=None):
        """Take one new fix's NIS (>= 0, 1) and, with ``mean_alpha``, its
        normalised nav-frame innovation (e_X / sqrt(S_XX), e_Y /
        sqrt(S_YY)), 1; return :attr:`on`."""
        if self.on:
            return True
        self._seen += 1
        self._win.append(nis)
        drift = True
        if self._t_thr is not None:
            if innov is None:
                raise ValueError("CurrentLatch with mean_alpha > 0 needs innov")
            self._innov.append(innov)
            drift = len(self._innov) == self._innov.maxlen
            if drift:
                drift = not predictor_c.noise_limited(tuple(self._innov), self._innov.maxlen,
                                                      self._alpha, self._t_thr)
        if drift and len(self._win) == self._win.maxlen and \
                math.fsum(self._win) / len(self._win) > self._nis:
            self._run += 1
        else:
            self._run = 0
        if self._run >= self._count:
            self.on = True
            self.fixes_to_on = self._seen
        return self.on


def _top4(CA):
    """The (X, Y, u, v) block of a 6 x 6 covariance, flat 16-tuple."""
    return tuple(CA[6 * i + j] for i in range(4) for j in range(4))


def thrust_noise_scale(nis, nis_lo, nis_ref):
    """The factor on the force term of the transit noise
    (``ExecutionParams.kf_thrust_adapt_*``): with m the mean of ``nis``,
    0 at m <= nis_lo, 1 at m >= nis_ref, linear between.

    Parameters
    ----------
    nis : sequence of float
        Normalised innovations squared of the last fixes (each >= 0), 1.
    nis_lo, nis_ref : float
        The mean NIS below which the term is off and above which it is
        whole, 0 <= nis_lo < nis_ref, 1.

    Returns
    -------
    float
        In [0, 1], 1.
    """
    m = math.fsum(nis) / len(nis)
    return min(1.0, max(0.0, (m - nis_lo) / (nis_ref - nis_lo)))


def _fix_cov(C, pos_var):
    """The covariance after a position-only fix: position block pos_var I,
    position-velocity block zero, velocity block kept ('reset', 'variance')."""
    return (pos_var, 0.0, 0.0, 0.0,
            0.0, pos_var, 0.0, 0.0,
            0.0, 0.0, C[10], C[11],
            0.0, 0.0, C[14], C[15])


def fix_gain(P, sonar_var):
    """K of eq 23 and the model variance after the fix.

    Parameters
    ----------
    P : float
        Model position variance s_m^2 before the fix, m^2 (inf allowed).
    sonar_var : float
        Sonar variance s_s^2, m^2.

    Returns
    -------
    (K, P_after) : tuple of floats
        K in [0, 1]; P_after = (1 - K) P (= s_s^2 when P is inf).
    """
    if P == math.inf:
        return 1.0, sonar_var
    total = P + sonar_var
    if total <= 0.0:
        return 1.0, 0.0
    K = P / total
    return K, P * sonar_var / total


def current_update(p, cX, cY, dX, dY, dt, fix_var=None):
    """One step of the current estimate from a fix innovation.

    Between two fixes the predictor integrates eq 5 with the estimate
    u_c^ = (cX, cY); with K = 1 (eq 24) the estimate was reset to the
    previous fix, so the innovation (X_v - X^-, Y_v - Y^-) at this fix,
    divided by the interval dt, is the mean drift the model missed:
    u_c - u_c^ plus the model's other errors over the interval (which the
    level keeps small by updating only over quiet intervals). The update is

        u_c^ <- u_c^ + k_c (X_v - X^-, Y_v - Y^-) / dt

    with k_c = ``current_gain``, skipped when dt is outside
    [``current_min_interval_s``, ``current_max_interval_s``] or the drift
    rate exceeds ``current_max_m_s`` (not a current: a lag transient or a
    false fix), and the result clipped to |u_c^| <= ``current_max_m_s``.
    With a reported fix variance R (``fix_var``) k_c is scaled by
    s_c^2 / (s_c^2 + 2 R / dt^2), s_c^2 = ``current_rate_var_m2_s2``: the
    innovation rate of two fixes of variance R scatters by 2 R / dt^2, so
    a noisy sonar's innovations teach the current less.

    Parameters
    ----------
    p : ExecutionParams
    cX, cY : float
        Current estimate before the fix, m/s (nav frame).
    dX, dY : float
        Innovation at the fix, m.
    dt : float
        Time since the previous fix, s.
    fix_var : float, optional
        The fix's reported variance per axis, m^2 (None: k_c as it is).

    Returns
    -------
    (cX, cY) or None
        The new estimate, m/s, or None when the fix is not used.
    """
    if not p.current_min_interval_s <= dt <= p.current_max_interval_s:
        return None
    rX = dX / dt
    rY = dY / dt
    cmax = p.current_max_m_s
    if math.hypot(rX, rY) > cmax:
        return None
    k = p.current_gain
    if fix_var is not None and math.isfinite(p.current_rate_var_m2_s2):
        c2 = p.current_rate_var_m2_s2
        k *= c2 / (c2 + 2.0 * fix_var / (dt * dt))
    cX += k * rX
    cY += k * rY
    n = math.hypot(cX, cY)
    if n > cmax:
        cX *= cmax / n
        cY *= cmax / n
    return cX, cY


class FixRecord(dict):
    """One applied fix, as passed to the level's ``fix_log``.

    Keys: t_detect (T, s), t_applied (simulated time at which the corrected
    estimate became current, s), X_v, Y_v (the fix, m), X_hat_before,
    Y_hat_before (the model's estimate at T just before the fix, m),
    u_hat_before, v_hat_before (its body rates, m/s), X_hat_after,
    Y_hat_after, u_hat_after, v_hat_after (the estimate just after the fix),
    R_m2 (the fix variance the update used, m^2: ``Predictor.fix_var`` in
    'kalman' mode, ``sonar_var_m2`` otherwise), and the gates' accepted, nis,
    gate_dist_m; a returned record has them in the order of
    ``execution.level.FIX_FIELDS``.
    """


def _median(xs):
    xs = sorted(xs)
    n = len(xs)
    return xs[n // 2] if n % 2 else 0.5 * (xs[n // 2 - 1] + xs[n // 2])


def _gated(rec, g):
    """Fill a FixRecord's gate fields from :meth:`Predictor._gate`'s
    result: accepted, nis, gate_dist_m."""
    rec["accepted"] = g[0]
    rec["nis"] = g[2]
    rec["gate_dist_m"] = g[3]
    return rec


def _after(rec, before, after, r_used=None):
    """Fill a FixRecord's rate and after-the-fix fields from state tuples,
    and R_m2 (the fix variance the update used, m^2)."""
    # in the order of execution.level.FIX_FIELDS (the level's fix log then
    # copies the record as it is)
    rec["X_hat_after"] = after[0]
    rec["Y_hat_after"] = after[1]
    rec["u_hat_before"] = before[2]
    rec["v_hat_before"] = before[3]
    rec["u_hat_after"] = after[2]
    rec["v_hat_after"] = after[3]
    rec["R_m2"] = r_used
    return rec


class Predictor:
    """The execution level's position estimator (see the module doc).

    Parameters
    ----------
    params : ExecutionParams

    Attributes
    ----------
    fixes : int
        Fixes applied so far (new fixes; re-applications during replay are
        not counted).
    stale_fixes : int
        Fixes older than the history, applied at arrival.
    current_updates : int
        Fixes that updated the current estimate (re-applications during
        replay included).
    """

    def __init__(self, params):
        self.vp = params.vehicle
        self.p = params
        self._mode = params.fix_mode
        self._var_rate = (params.model_var_rate_m2_s
                          if self._mode == "variance" else 0.0)
        self._sub = params.predictor_substeps
        self._lag = lag_mod.coefficients(params)
        self._q = params.kf_accel_psd_m2_s3
        self._qp = params.kf_pos_psd_m2_s
        self._q_st = params.kf_station_accel_psd_m2_s3
        self._q_f = params.kf_thrust_accel_s
        self._qp_st = params.kf_station_pos_psd_m2_s
        # the compiled interval (execution/_predictor.c, the same bits as
        # advance + propagate_cov below); None: the Python code
        # (PHOENIX_EXEC_COMPILED=0, or the library not built)
        self._cint = (predictor_c.Interval(
            self.vp, self._lag, self._sub, self._var_rate, self._q, self._qp,
            self._q_st, self._qp_st, self._q_f, _SHAFT_STEP_MAX)
            if predictor_c.COMPILED else None)
        # a delayed fix with none applied after it takes _replay_new (False:
        # the general lines of _replay_fix, the same result; for the tests)
        self._one_fix_path = True
        self._hist = []            # records, oldest first
        self._applied = []         # (T_eff, X_v, Y_v, var), sorted by T_eff
        self._pending = []         # (T, X_v, Y_v, var), sorted, T > t_last
        self.fixes = 0
        self.stale_fixes = 0
        self.current_updates = 0
        self.rejected_fixes = 0
        self._cons = []            # (T, oX, oY, accepted): recent fixes' offsets from the model's own track
        self._rejects = 0          # consecutive rejected fixes
        # the last fixes' normalised innovations (e_X / sqrt(S_XX), e_Y /
        # sqrt(S_YY)), oldest first, for ExecutionParams.station_lambda_test_*
        self._innov = collections.deque(maxlen=max(2, params.station_lambda_test_fixes))
        #: innovations appended so far (``innovations`` changes only when it grows)
        self.innovations_added = 0
        # the last new fixes' NIS, for the force term's scale
        # (ExecutionParams.kf_thrust_adapt_*)
        self._nis = collections.deque(maxlen=max(1, params.kf_thrust_adapt_fixes))
        self._q_f_scale = 1.0
        # kf_current_state: the current is a state of the Kalman filter (the
        # covariance CA of (X, Y, u, v, cX, cY)), learnt at every fix and in
        # eq 5 on every tick; the settled-only estimate is then off
        self._cstate = (params.kf_current_state and params.current_estimation
                        and self._mode == "kalman")
        self._qc = params.kf_current_psd_m2_s3
        self._cur_on = params.current_estimation and not self._cstate
        # kf_current_auto: the current state switched on by the fixes'
        # NIS (module doc); engaged at the start of the next public call
        # so that no replay is cut in two
        self._latch = None
        self._engage = False
        if (params.kf_current_auto and not self._cstate
                and params.current_estimation and self._mode == "kalman"
                and not (params.kf_force_bias or params.kf_lag_gain)):
            self._latch = CurrentLatch(params.kf_current_auto_fixes,
                                       params.kf_current_auto_nis,
                                       params.kf_current_auto_count,
                                       params.kf_current_auto_mean_alpha,
                                       params.kf_current_auto_mean_fixes)
        self._grace = params.current_quiet_grace_s
        pv, vv = params.kf_initial_pos_var_m2, params.kf_initial_vel_var_m2_s2
        self._gain = params.kf_lag_gain
        self._qb = params.kf_lag_gain_psd_per_s if self._gain else params.kf_bias_psd_m2_s5
        self._bmax = params.kf_lag_gain_max if self._gain else params.kf_bias_max_m_s2
        CA = None
        if (params.kf_force_bias or self._gain) and self._mode == "kalman":
            bv0 = (params.kf_lag_gain_initial_var if self._gain
                   else params.kf_bias_initial_var_m2_s4)
            CA = tuple((pv, pv, vv, vv, bv0, bv0)[i] if i == j else 0.0
                       for i in range(6) for j in range(6))
        elif self._cstate:
            cv0 = params.kf_current_initial_var_m2_s2
            CA = tuple((pv, pv, vv, vv, cv0, cv0)[i] if i == j else 0.0
                       for i in range(6) for j in range(6))
        # (X, Y, u, v, P, cX, cY, t_fix, quiet, shafts, C, JX, JY, BU, BV,
        # CA) before the first tick
        self._init = (0.0, 0.0, 0.0, 0.0, params.model_var_initial_m2,
                      0.0, 0.0, -math.inf, False, 0.0, 0.0, 0.0, 0.0,
                      (pv, 0.0, 0.0, 0.0, 0.0, pv, 0.0, 0.0,
                       0.0, 0.0, vv, 0.0, 0.0, 0.0, 0.0, vv), 0.0, 0.0,
                      0.0, 0.0, CA)

    # -- state -----------------------------------------------------------
    @property
    def started(self):
        """True once the first gyro reading has set the time origin."""
        return bool(self._hist)

    @property
    def t(self):
        """Time of the estimate, s (nan before the first tick)."""
        return self._hist[-1][_T] if self._hist else math.nan

    def estimate(self):
        """(X, Y, u, v) at :attr:`t`, m, m, m/s, m/s."""
        if not self._hist:
            return self._init[0], self._init[1], self._init[2], self._init[3]
        rec = self._hist[-1]
        return rec[_X], rec[_Y], rec[_U], rec[_V]

    @property
    def variance(self):
        """Model position variance s_m^2 at :attr:`t`, m^2."""
        return self._hist[-1][_P] if self._hist else self._init[4]

    @property
    def covariance(self):
        """Covariance of (X, Y, u, v) at :attr:`t`, flat row-major 16-tuple
        (m^2, m^2/s, m^2/s^2)."""
        return self._hist[-1][_C] if self._hist else self._init[_C - 1]

    @property
    def variances(self):
        """(P_X, P_Y, P_u, P_v): the diagonal of :attr:`covariance`,
        m^2, m^2, m^2/s^2, m^2/s^2."""
        C = self._hist[-1][_C] if self._hist else self._init[_C - 1]
        return C[0], C[5], C[10], C[15]

    @property
    def shafts(self):
        """Modelled shaft states (ls, rs, blr, slr) at :attr:`t`, V (the
        steady sgn sqrt|V|V|| of the applied voltages with the lag off)."""
        if not self._hist:
            st = self._init
            return st[_O1 - 1], st[_O2 - 1], st[_O3 - 1], st[_O4 - 1]
        rec = self._hist[-1]
        return rec[_O1], rec[_O2], rec[_O3], rec[_O4]

    def _state(self):
        """The state tuple (X, ..., C) at :attr:`t`."""
        return tuple(self._hist[-1][_X:_S_END]) if self._hist else self._init

    @property
    def bias(self):
        """Estimated body-frame acceleration bias (b_u, b_v) of eq 4 at
        :attr:`t`, m/s^2; (0, 0) with ``kf_force_bias`` off."""
        st = self._state()
        return st[_BU - 1], st[_BV - 1]

    @property
    def innovations(self):
        """The last new fixes' normalised innovations, oldest first: tuples
        (e_X / sqrt(S_XX), e_Y / sqrt(S_YY)), e the fix less the prior
        position at its time, S the innovation covariance, 1 (at most
        ``station_lambda_test_fixes``, at least 2, kept)."""
        return tuple(self._innov)

    @property
    def current_in_state(self):
        """True when the current is a state of the Kalman filter
        (``kf_current_state`` with ``current_estimation`` and ``fix_mode``
        'kalman'): it then enters eq 5 on every tick."""
        return self._cstate

    @property
    def current_switched_on_at(self):
        """With ``kf_current_auto``: the time the current state was switched
        on, s (None while off, and without the switch)."""
        return getattr(self, "_t_on", None)

    def _engage_current(self):
        """Switch the current state on (``kf_current_auto``, module doc)."""
        self._engage = False
        cv0 = self.p.kf_current_initial_var_m2_s2
        for rec in self._hist:
            rec[_CA] = augment_current_cov(rec[_C], cv0)
        init = list(self._init)
        init[_CA - 1] = augment_current_cov(init[_C - 1], cv0)
        self._init = tuple(init)
        self._cstate = True
        self._cur_on = False
        self._t_on = self._hist[-1][_T] if self._hist else 0.0
        if len(self._hist) > 1:
            self._replay_history()

    def _replay_history(self):
        """Re-run the stored history from its oldest record with the fixes
        applied inside it (as they were: same times, values and R factors),
        so that the current state learns from them at once
        (``kf_current_auto``, module doc)."""
        hist = self._hist
        a = hist[0]
        k = bisect.bisect_right(self._applied, (a[_T], math.inf, math.inf))
        events = self._applied[k:]
        state = tuple(a[_X:_S_END])
        ei = 0
        for m in range(len(hist) - 1):
            a = hist[m]
            b = hist[m + 1]
            kpsi = self._kpsi(m)
            t0 = a[_T]
            while ei < len(events) and events[ei][0] < b[_T]:
                e = events[ei]
                ei += 1
                state = self._adv(state, a, t0, e[0], kpsi)
                state = self._update(state, e[1], e[2], e[0], e[3], e[4], a[_ST])
                t0 = e[0]
            state = self._adv(state, a, t0, b[_T], kpsi)
            while ei < len(events) and events[ei][0] <= b[_T]:
                e = events[ei]
                ei += 1
                state = self._update(state, e[1], e[2], e[0], e[3], e[4], a[_ST])
            b[_X:_S_END] = state

    @property
    def current_variance(self):
        """Variances (P_cX, P_cY) of the current state at :attr:`t`,
        m^2/s^2; (0, 0) when the current is not a state of the filter."""
        if not self._cstate:
            return 0.0, 0.0
        CA = self._state()[_CA - 1]
        return CA[28], CA[35]

    @property
    def current(self):
        """Estimated nav-frame current u_c of eq 5 (cX, cY) at :attr:`t`,
        m/s; (0, 0) with ``current_estimation`` off."""
        src = self._hist[-1] if self._hist else None
        if src is None:
            return self._init[5], self._init[6]
        return src[_CX], src[_CY]

    # -- per tick --------------------------------------------------------
    @property
    def compiled_step(self):
        """(history list, constants, ``current_quiet_grace_s``) of the
        compiled record step (`predictor_c.Interval.step`), which the level's
        compiled tick (execution/_law.c ``sensors_tick``) makes in place of
        :meth:`step` when :meth:`usual_tick` says so; None without it (the
        Python code, or ``kf_lag_gain``)."""
        cint = self._cint
        if cint is None or cint.step is None or self._gain:
            return None
        return self._hist, cint.constants, self._grace

    def usual_tick(self):
        """True when the next :meth:`step` would be the compiled record step
        alone (a history, no pending fix, no current state to engage, the 4 x
        4 covariance): the level may then make it in its compiled tick and
        call :meth:`trim_history` when that says so. execution/_law.c
        ``sensors_usual`` makes the same test on the attributes it is handed."""
        return (not self._pending and not self._engage and self._cint is not None
                and not self._cstate and bool(self._hist))

    def trim_history(self):
        """Drop the records older than ``history_s`` (what :meth:`step` does
        after each tick)."""
        self._trim()

    def step(self, t, psi, r):
        """Predict to t with the control held since the last tick.

        Parameters
        ----------
        t : float
            Time of the gyro reading, s (> the last tick's).
        psi : float
            Gyro heading at t, rad.
        r : float
            Gyro yaw rate at t, rad/s (stored for replay and telemetry).

        Returns
        -------
        list of FixRecord
            Pending fixes that this step applied.
        """
        if self._engage:
            self._engage_current()
        hist = self._hist
        cint = self._cint
        if hist and not self._pending and cint is not None and cint.step is not None \
                and not self._gain:
            # the usual tick, no fix to apply: the compiled interval builds the
            # next record from the last (what _adv and the lines below do;
            # None where they must: an augmented state, t not after the last
            # tick, a number the compiled code declines)
            rec = cint.step(hist[-1], t, psi, r, self._grace)
            if rec is not None:
                hist.append(rec)
                self._trim()
                return []
        done = []
        if not self._hist:
            self._hist.append([t, *self._init, 0.0, 0.0, 0.0, 0.0, psi, r,
                               False, False, False])
        else:
            a = self._hist[-1]
            if t <= a[_T]:
                raise ValueError(f"t: {t!r} is not after the last tick "
                                 f"{a[_T]!r}")
            kpsi = wrap_pi(psi - a[_PSI]) / (t - a[_T])
            state = tuple(a[_X:_S_END])
            t0 = a[_T]
            while self._pending and self._pending[0][0] < t:
                T, Xv, Yv, Rv = self._pending.pop(0)
                state = self._adv(state, a, t0, T, kpsi)
                rec = self._fix_at(state, T, Xv, Yv, Rv, a[_ST])
                state = rec.pop("_state")
                rec["t_applied"] = t
                done.append(rec)
                if rec["accepted"]:
                    self._applied.append((T, Xv, Yv, Rv, rec.pop("_scale")))
                else:
                    rec.pop("_scale")
                t0 = T
            state = self._adv(state, a, t0, t, kpsi)
            self._hist.append([t, *state, 0.0, 0.0, 0.0, 0.0, psi, r,
                               False, False, False])
        # a fix stamped exactly at this tick
        while self._pending and self._pending[0][0] <= t:
            T, Xv, Yv, Rv = self._pending.pop(0)
            done.append(self._fix_record_now(T, Xv, Yv, t, var=Rv))
        self._trim()
        return done

    def set_control(self, ux, ublr, uslr, quiet=False, drift=None,
                    screws=None, station=False):
        """Store the control vector (V^2, eq 6) applied from the last tick
        on; the next :meth:`step` integrates with it.

        ``screws``: (v_ls|v_ls|, v_rs|v_rs|) of the two rear screws, V^2,
        when they differ; default both ``ux``.

        ``quiet``: the vehicle holds near its set-point over this tick (the
        level's test, see ``ExecutionParams.current_quiet_*``); a fix
        interval whose ticks were all quiet updates the current estimate.
        ``drift``: the current estimate enters eq 5 over this tick (the
        control assumed it); default: the same as ``quiet``.
        ``station``: the vehicle holds a fixed set-point near it over this
        tick (the level's test, ``ExecutionParams.kf_station_*``); the
        covariance then grows with the station process noise.
        """
        rec = self._hist[-1]
        if screws is None:
            rec[_W1] = rec[_W2] = ux
        else:
            rec[_W1], rec[_W2] = screws
        rec[_W3] = ublr
        rec[_W4] = uslr
        rec[_QT] = bool(quiet)
        rec[_DR] = bool(quiet if drift is None else drift)
        rec[_ST] = bool(station)

    # -- fixes -------------------------------------------------------------
    def add_fix(self, T, Xv, Yv, var=None):
        """Take a sonar fix X_v(T), Y_v(T) (eq 19) stamped at time T.

        Parameters
        ----------
        T : float
            Detection time, s.
        Xv, Yv : float
            Sonar-derived position, m.
        var : float, optional
            The fix's variance per axis as its sender reported it, m^2;
            ``'kalman'`` mode takes R from it (:meth:`fix_var`).

        Returns
        -------
        FixRecord or None
            The applied fix, or None when it was kept pending (T after the
            last tick; :meth:`step` applies it and returns its record).
        """
        if _FIX_NEW is not None:
            # the usual delayed fix in one compiled call (these lines and
            # those of _replay_fix and _replay_new; None: nothing changed,
            # the lines below run)
            rec = _FIX_NEW(self, T, Xv, Yv, var)
            if rec is not None:
                return rec
        if self._engage:
            self._engage_current()
        if not self._hist:
            # no time origin yet: take the fix as the initial position
            before = self._init
            g = self._gate(before, T, Xv, Yv, var, False)
            if g[0]:
                self._init = self._update(self._init, Xv, Yv, T, var, g[1])
                self.fixes += 1
            return _gated(_after(FixRecord(t_detect=T, t_applied=T, X_v=Xv,
                                           Y_v=Yv, X_hat_before=0.0,
                                           Y_hat_before=0.0),
                                 before, self._init,
                                 self._r_used(var) * g[1]), g)
        t_last = self._hist[-1][_T]
        if self.p.apply_at_arrival:
            before = self._state_at(T)
            rec = self._fix_record_now(T, Xv, Yv, t_last, before=before,
                                       var=var)
            return rec
        if T > t_last:
            bisect.insort(self._pending, (T, Xv, Yv, var), key=lambda e: e[:3])
            return None
        if T < self._hist[0][_T]:
            self.stale_fixes += 1
            return self._fix_record_now(T, Xv, Yv, t_last,
                                        before=self.estimate()[:2], var=var)
        return self._replay_fix(T, Xv, Yv, t_last, var)

    def fix_var(self, var=None):
        """R of the ``'kalman'`` update for a fix whose sender reported
        ``var`` (m^2, None: not reported): ``ExecutionParams.fix_var_source``
        'reported' takes max(``kf_fix_var_scale`` var,
        ``kf_fix_var_floor_m2``), 'fixed' (or no report) ``kf_fix_var_m2``,
        m^2."""
        if var is None or self.p.fix_var_source == "fixed":
            return self.p.kf_fix_var_m2
        return max(self.p.kf_fix_var_scale * var, self.p.kf_fix_var_floor_m2)

    # -- internals -----------------------------------------------------
    def _adv(self, state, rec, t0, t1, kpsi):
        cint = self._cint
        if cint is not None and cint.adv_state is not None and not self._gain:
            # the 4 x 4 state in one compiled call (the lines below, the same
            # bits; None where they must run)
            out = cint.adv_state(state, rec, t0, t1, kpsi, self._grace)
            if out is not None:
                return out
        return self._adv_python(state, rec, t0, t1, kpsi)

    def _adv_python(self, state, rec, t0, t1, kpsi):
        """`_adv`'s lines after the compiled interval's ``adv_state``."""
        X, Y, u, v, P, cX, cY, tf, q, o1, o2, o3, o4, C, jX, jY, bu, bv, CA = state
        quiet = rec[_QT]
        w = (rec[_W1], rec[_W2], rec[_W3], rec[_W4])
        # the current enters eq 5 over the ticks whose control assumed it (module doc)
        su = sv = 1.0
        if self._gain and self._lag is not None:
            # kf_lag_gain: the bias is the state times the lag deficit, the
            # thrust acceleration the model's shafts have not built up yet
            # (a plant without lag gives it at once), held over the tick at
            # its value from the start (module doc of propagate_cov_bias)
            vp = self.vp
            su = vp.alpha_x_N_V2 * (w[0] + w[1] - o1 * abs(o1) - o2 * abs(o2)) / vp.M_x_kg
            sv = vp.alpha_y_N_V2 * (w[2] + w[3] - o3 * abs(o3) - o4 * abs(o4)) / vp.M_y_kg
        elif self._gain:
            su = sv = 0.0
        if CA is None and self._cint is not None:
            drift = rec[_DR]
            out = self._cint.run(X, Y, u, v, P, cX if drift else 0.0,
                                 cY if drift else 0.0, o1, o2, o3, o4, C, *w,
                                 t0, t1, rec[_T], rec[_PSI], kpsi, bu * su,
                                 bv * sv, rec[_ST])
            if out is not None:
                return (*out[:5], cX, cY, tf,
                        q and (quiet or t1 <= t0 or t1 - tf <= self._grace),
                        *out[5:9], out[9:], jX, jY, bu, bv, CA)
        if rec[_DR] or self._cstate:
            X2, Y2, u2, v2, om = advance(
                self.vp, X, Y, u, v, (o1, o2, o3, o4), w, t0, t1, rec[_T],
                rec[_PSI], kpsi, self._sub, self._lag, cX, cY, bu * su, bv * sv)
        else:
            X2, Y2, u2, v2, om = advance(
                self.vp, X, Y, u, v, (o1, o2, o3, o4), w, t0, t1, rec[_T],
                rec[_PSI], kpsi, self._sub, self._lag, bu=bu * su, bv=bv * sv)
        span = t1 - t0
        if P != math.inf:
            P += self._var_rate * span
        # linearised about the mid-interval heading and the mean rates
        psi_m = rec[_PSI] + kpsi * (0.5 * (t0 + t1) - rec[_T])
        if rec[_ST]:
            qa, qd = self._q_st, self._qp_st
        else:
            qa, qd = self._q, self._qp
            if self._q_f:
                # the model's force error grows with the force: the modelled
                # thrust accelerations at the interval's start (module doc)
                vp = self.vp
                ax = vp.alpha_x_N_V2 * (o1 * abs(o1) + o2 * abs(o2)) / vp.M_x_kg
                ay = vp.alpha_y_N_V2 * (o3 * abs(o3) + o4 * abs(o4)) / vp.M_y_kg
                qa += self._q_f * self._q_f_scale * (ax * ax + ay * ay)
        if CA is None:
            C = propagate_cov(self.vp, C, 0.5 * (u + u2), 0.5 * (v + v2),
                              psi_m, span, qa, qd)
        elif self._cstate:
            CA = propagate_cov_current(self.vp, CA, 0.5 * (u + u2),
                                       0.5 * (v + v2), psi_m, span, qa, qd,
                                       self._qc)
            C = _top4(CA)
        else:
            CA = propagate_cov_bias(self.vp, CA, 0.5 * (u + u2),
                                    0.5 * (v + v2), psi_m, span, qa, qd,
                                    self._qb, su, sv)
            C = _top4(CA)
        # a tick within the grace after the last fix does not break the
        # interval's quiet (ExecutionParams.current_quiet_grace_s)
        return (X2, Y2, u2, v2, P, cX, cY, tf,
                q and (quiet or t1 <= t0 or t1 - tf <= self._grace),
                *om, C, jX, jY, bu, bv, CA)

    def _update(self, state, Xv, Yv, T, var=None, r_scale=1.0, station=False):
        """The fix update (module doc) on a state tuple, and the current
        estimate from the innovation (see :func:`current_update`); the
        corrections' sum (JX, JY) grows by the position change.
        ``r_scale``: the fix variance multiplied by it (the 'inflate'
        gate action). ``station``: T falls in a station tick (with
        ``kf_station_position_only`` the gain's velocity rows are zero)."""
        fu = predictor_c.FIX_UPDATE
        if (fu is not None and self._cint is not None and self._mode == "kalman"
                and not self._cstate and not (self._cur_on and state[_Q - 1])
                and state[_CA - 1] is None):
            # compiled: the 'kalman' branch of _update_core and the lines
            # below in one call (the same bits; None where they must run)
            out = fu(state, Xv, Yv, T, self.fix_var(var) * r_scale,
                     station and self.p.kf_station_position_only)
            if out is not None:
                return out
        return self._update_python(state, Xv, Yv, T, var, r_scale, station)

    def _update_python(self, state, Xv, Yv, T, var=None, r_scale=1.0, station=False):
        """`_update`'s lines after the compiled ``FIX_UPDATE``."""
        new, bias = self._update_core(state[:_C], Xv, Yv, T, var, r_scale,
                                      station, state[_BU - 1:])
        return (*new, state[_JX - 1] + new[0] - state[0],
                state[_JY - 1] + new[1] - state[1], *bias)

    def _update_core(self, state, Xv, Yv, T, var, r_scale, station, bias):
        X, Y, u, v, P, cX, cY, tf, q, o1, o2, o3, o4, C = state
        bu, bv, CA = bias
        new_c = None
        if self._cur_on and q:
            new_c = current_update(self.p, cX, cY, Xv - X, Yv - Y, T - tf,
                                   None if var is None or self.p.fix_var_source == "fixed" else var)
            if new_c is not None:
                cX, cY = new_c
                self.current_updates += 1
        if self._cstate:
            # the current state (kf_current_state): every fix corrects the
            # current through its covariance with the position; the velocity
            # rows as below
            vel = not (station and self.p.kf_station_position_only)
            r = self.fix_var(var) * r_scale
            cur = True
            if self.p.kf_current_nis_max != math.inf:
                # an innovation the prior covariance cannot explain is not the
                # current's (kf_current_nis_max)
                eX, eY = Xv - X, Yv - Y
                s00, s01, s11 = CA[0] + r, CA[1], CA[7] + r
                det = s00 * s11 - s01 * s01
                cur = det > 0.0 and ((s11 * eX * eX - 2.0 * s01 * eX * eY
                                      + s00 * eY * eY) / det
                                     <= self.p.kf_current_nis_max)
            (X, Y, u, v, cX, cY), CA = kalman_update_bias(
                (X, Y, u, v, cX, cY), CA, (Xv, Yv), r,
                (True, True, vel, vel, cur, cur))
            n = math.hypot(cX, cY)
            cmax = self.p.current_max_m_s
            if n > cmax:
                cX *= cmax / n
                cY *= cmax / n
            return ((X, Y, u, v, P, cX, cY, T, True, o1, o2, o3, o4,
                     _top4(CA)), bias[:2] + (CA,))
        if self._mode == "kalman" and CA is not None:
            # the augmented filter (kf_force_bias): the velocity rows as
            # below; the bias learns at every fix but one whose innovation
            # was taken as the current's
            vel = not (new_c is not None or (
                station and self.p.kf_station_position_only))
            (X, Y, u, v, bu, bv), CA = kalman_update_bias(
                (X, Y, u, v, bu, bv), CA, (Xv, Yv),
                self.fix_var(var) * r_scale,
                (True, True, vel, vel, new_c is None, new_c is None))
            n = math.hypot(bu, bv)
            bmax = self._bmax
            if n > bmax:
                bu *= bmax / n
                bv *= bmax / n
            return ((X, Y, u, v, P, cX, cY, T, True, o1, o2, o3, o4,
                     _top4(CA)), (bu, bv, CA))
        if self._mode == "kalman":
            # an innovation that updated the current is the current's, not a
            # velocity error: position-only gain (module doc)
            args = ((X, Y, u, v), C, (Xv, Yv), self.fix_var(var) * r_scale,
                    new_c is not None or (station and self.p.kf_station_position_only))
            # compiled (execution/_predictor.c, the same bits) with the
            # compiled interval, or where it is not used or declines, the
            # Python reference
            kc = predictor_c.KALMAN_UPDATE if self._cint is not None else None
            out = kc(*args) if kc is not None else None
            (X, Y, u, v), C = out if out is not None else kalman_update(*args)
            return (X, Y, u, v, P, cX, cY, T, True, o1, o2, o3, o4, C), bias
        if self._mode == "reset":
            return (Xv, Yv, u, v, P, cX, cY, T, True, o1, o2, o3, o4,
                    _fix_cov(C, self.p.sonar_var_m2)), bias
        K, P2 = fix_gain(P, self.p.sonar_var_m2 * r_scale)
        return ((1.0 - K) * X + K * Xv, (1.0 - K) * Y + K * Yv, u, v, P2,
                cX, cY, T, True, o1, o2, o3, o4, _fix_cov(C, P2)), bias

    def _fix_at(self, state, T, Xv, Yv, var=None, station=False):
        """A new fix at T on the state carried to T: gated, then applied
        (the record's '_state' is the state after it, '_scale' the R
        factor of its update)."""
        g = self._gate(state, T, Xv, Yv, var, station)
        new = state
        if g[0]:
            new = self._update(state, Xv, Yv, T, var, g[1], station)
            self.fixes += 1
        return _gated(_after(FixRecord(t_detect=T, t_applied=T, X_v=Xv,
                                       Y_v=Yv, X_hat_before=state[0],
                                       Y_hat_before=state[1], _state=new,
                                       _scale=g[1]),
                             state, new, self._r_used(var) * g[1]), g)

    def _r_used(self, var):
        """The fix variance the update used, m^2 (the fixes.csv column
        R_m2): R in 'kalman' mode, sigma_s^2 otherwise."""
        return self.fix_var(var) if self._mode == "kalman" else self.p.sonar_var_m2

    def _fix_record_now(self, T, Xv, Yv, t_now, before=None, var=None):
        """Apply a fix to the current (last) record."""
        rec = self._hist[-1]
        state = tuple(rec[_X:_S_END])
        # judged and applied at t_now: that is where the interval ends
        g = self._gate(state, t_now, Xv, Yv, var, rec[_ST])
        new = state
        if g[0]:
            new = self._update(state, Xv, Yv, t_now, var, g[1], rec[_ST])
            rec[_X:_S_END] = new
            self.fixes += 1
            self._applied.append((t_now, Xv, Yv, var, g[1]))
        b = before if before is not None else state[:2]
        return _gated(_after(FixRecord(t_detect=T, t_applied=t_now, X_v=Xv,
                                       Y_v=Yv, X_hat_before=b[0],
                                       Y_hat_before=b[1]),
                             state, new, self._r_used(var) * g[1]), g)

    def _kpsi(self, j):
        a = self._hist[j]
        b = self._hist[j + 1]
        return wrap_pi(b[_PSI] - a[_PSI]) / (b[_T] - a[_T])

    def _index(self, T):
        """j with t_j <= T (< t_{j+1} when j is not the last)."""
        if self._cint is not None and predictor_c.FIND is not None:
            j = predictor_c.FIND(self._hist, T)     # compiled, the same search
            if j is not None:
                return j
        return bisect.bisect_right(self._hist, T, key=_REC_T) - 1

    def _state_at(self, T):
        """The stored estimate carried to T (no change), X, Y in m."""
        if T < self._hist[0][_T]:
            return self.estimate()[:2]
        j = self._index(T)
        a = self._hist[j]
        if j == len(self._hist) - 1:
            return a[_X], a[_Y]
        state = tuple(a[_X:_S_END])
        s = self._adv(state, a, a[_T], T, self._kpsi(j))
        return s[0], s[1]

    def _replay_fix(self, T, Xv, Yv, t_now, var=None):
        hist = self._hist
        j = self._index(T)
        a = hist[j]
        # earlier-applied fixes inside the replayed span (t_j, now]
        k = bisect.bisect_right(self._applied, (a[_T], math.inf, math.inf))
        cint = self._cint
        if (k == len(self._applied) and cint is not None
                and cint.replay is not None and not self._gain and self._one_fix_path):
            # the usual delayed fix: none applied after t_j (T in [t_j, t_{j+1}),
            # or T = t_j the last): what the lines below do with the one
            # event, without them
            return self._replay_new(hist, j, a, T, Xv, Yv, t_now, var)
        redo = self._applied[k:]
        del self._applied[k:]
        # (T, X, Y, var, R factor) re-applied as they were; the new fix (no
        # factor yet) judged by the gates on the state carried to its T
        events = sorted(redo + [(T, Xv, Yv, var, None)], key=_FIRST)
        out = []

        def apply(e, state, rec):
            if e[4] is not None:
                self._applied.append(e)
                return self._update(state, e[1], e[2], e[0], e[3], e[4],
                                    rec[_ST])
            r = self._fix_at(state, T, Xv, Yv, var, rec[_ST])
            new = r.pop("_state")
            scale = r.pop("_scale")
            r["t_applied"] = t_now
            if r["accepted"]:
                self._applied.append((T, Xv, Yv, var, scale))
            out.append(r)
            return new

        state = tuple(a[_X:_S_END])
        ei = 0
        # a fix exactly at t_j acts on the stored record j
        while ei < len(events) and events[ei][0] <= a[_T]:
            state = apply(events[ei], state, a)
            ei += 1
        a[_X:_S_END] = state
        cint = self._cint
        replay = cint.replay if cint is not None and not self._gain else None
        m, end = j, len(hist) - 1
        while m < end and ei < len(events):      # then the ticks after the last event
            if replay is not None:
                # the ticks before the next fix in one compiled call (the
                # lines below on each, the same bits), up to where it stops
                m2 = replay(hist, m, end, events[ei][0], self._grace)
                if m2 != m:
                    m = m2
                    state = tuple(hist[m][_X:_S_END])
                    continue
            a = hist[m]
            b = hist[m + 1]
            m += 1
            kpsi = self._kpsi(m - 1)
            t0 = a[_T]
            while ei < len(events) and events[ei][0] < b[_T]:
                e = events[ei]
                ei += 1
                state = self._adv(state, a, t0, e[0], kpsi)
                state = apply(e, state, a)
                t0 = e[0]
            state = self._adv(state, a, t0, b[_T], kpsi)
            while ei < len(events) and events[ei][0] <= b[_T]:
                state = apply(events[ei], state, a)
                ei += 1
            b[_X:_S_END] = state
        self._replay_rest(hist, m, replay)
        return out[0]

    def _replay_rest(self, hist, m, replay):
        """The stored ticks after record m carried again to the last, with
        no fix left to apply: each record's state (items X .. CA) becomes the
        one carried from the record before it over its tick (`_adv`), in one
        compiled call (``replay``, the compiled interval's; None: the Python
        lines) up to where it stops. The state carried into a tick is the
        record's own (the same objects), so none is passed along."""
        end = len(hist) - 1
        while m < end:
            if replay is not None:
                m2 = replay(hist, m, end, math.inf, self._grace)
                if m2 != m:
                    m = m2
                    continue
            a = hist[m]
            b = hist[m + 1]
            m += 1
            b[_X:_S_END] = self._adv(tuple(a[_X:_S_END]), a, a[_T], b[_T], self._kpsi(m - 1))

    def _replay_new(self, hist, j, a, T, Xv, Yv, t_now, var):
        """`_replay_fix` of a new fix at T, t_j <= T < t_{j+1} (or T = t_j
        the last record's time), with no fix applied after t_j and the
        compiled replay in use: the state carried to T (at T = t_j it is
        record j's own), the fix judged (`_gate`) and applied (`_update`)
        there, the tick j -> j + 1 finished (at T = t_j the fix's state is
        record j's), and the stored ticks after it replayed
        (`_replay_rest`); the fix's record as `_fix_at` makes it (the same
        keys in the same order, that of execution.level.FIX_FIELDS)."""
        station = a[_ST]
        at_tick = T == a[_T]
        state = tuple(a[_X:_S_END])
        if not at_tick:
            kpsi = self._kpsi(j)
            state = self._adv(state, a, a[_T], T, kpsi)
        g = self._gate(state, T, Xv, Yv, var, station)
        new = state
        if g[0]:
            new = self._update(state, Xv, Yv, T, var, g[1], station)
            self.fixes += 1
            self._applied.append((T, Xv, Yv, var, g[1]))
        rec = FixRecord(t_detect=T, t_applied=t_now, X_v=Xv, Y_v=Yv,
                        X_hat_before=state[0], Y_hat_before=state[1],
                        X_hat_after=new[0], Y_hat_after=new[1],
                        u_hat_before=state[2], v_hat_before=state[3],
                        u_hat_after=new[2], v_hat_after=new[3],
                        R_m2=self._r_used(var) * g[1],
                        accepted=g[0], nis=g[2], gate_dist_m=g[3])
        if at_tick:
            # a fix exactly at t_j acts on the stored record j
            a[_X:_S_END] = new
            self._replay_rest(hist, j, self._cint.replay)
        else:
            b = hist[j + 1]
            b[_X:_S_END] = self._adv(new, a, T, b[_T], kpsi)
            self._replay_rest(hist, j + 1, self._cint.replay)
        return rec

    def _gate(self, state, T, Xv, Yv, var, station):
        """Judge a new fix at T against the prior state carried to T.

        The innovation gate (``ExecutionParams.kf_gate_nis_chi2``) and the
        consistency gate (``kf_consistency_*``), with the recovery rule
        ``kf_gate_max_rejects`` (module doc, "Gates"). Every new fix
        enters the consistency history, rejected or not.

        Returns
        -------
        (accepted, r_scale, nis, dist_m) : tuple
            accepted 0 (rejected), 1 (passed), 2 (failed, accepted by the
            recovery rule) or 3 (failed, applied with its R times
            r_scale, ``kf_gate_action`` 'inflate'); nis the normalised
            innovation squared (-1 when S is singular); dist_m the
            distance from the recent fixes' median, m (-1 when not judged).
        """
        if self._cint is not None and predictor_c.GATE is not None:
            # compiled, the predictor's state changed as the lines below change
            # it (execution/_predictor.c gate; None where they must run)
            got = predictor_c.GATE(self, state, T, Xv, Yv, self._r_used(var), station)
            if got is not None:
                return got
        return self._gate_python(state, T, Xv, Yv, var, station)

    def _gate_python(self, state, T, Xv, Yv, var, station):
        """`_gate` in Python (the reference)."""
        p = self.p
        eX = Xv - state[0]
        eY = Yv - state[1]
        C = state[_C - 1]
        r = self._r_used(var)
        s00, s01, s11 = C[0] + r, C[1], C[5] + r
        det = s00 * s11 - s01 * s01
        nis = ((s11 * eX * eX - 2.0 * s01 * eX * eY + s00 * eY * eY) / det
               if det > 0.0 else -1.0)
        z = None
        if s00 > 0.0 and s11 > 0.0:
            z = (eX / math.sqrt(s00), eY / math.sqrt(s11))
            self._innov.append(z)
            self.innovations_added += 1
        # the force term's scale (kf_thrust_adapt_*), from the fixes after
        # the first (whose prior is the unknown initial position)
        if p.kf_thrust_adapt_fixes and nis >= 0.0 and self.fixes > 0:
            self._nis.append(nis)
            if len(self._nis) >= p.kf_thrust_adapt_min_fixes:
                self._q_f_scale = thrust_noise_scale(self._nis, p.kf_thrust_adapt_nis_lo,
                                                     p.kf_thrust_adapt_nis)
                if self._cint is not None:      # the compiled interval's copy of the density
                    self._cint.set_q_thrust(self._q_f * self._q_f_scale)
        # kf_current_auto: the same fixes' NIS into the latch
        if self._latch is not None and nis >= 0.0 and z is not None and self.fixes > 0 \
                and not self._latch.on and self._latch.update(nis, z):
            self._engage = True
        # the fix as an offset from the model's own track (the estimate less
        # the fixes' corrections): the model's motion cancels between fixes
        oX = eX + state[_JX - 1]
        oY = eY + state[_JY - 1]
        cons = self._cons
        lo = T - p.kf_consistency_window_s
        dist = -1.0
        fail_c = False
        judged = station or p.kf_consistency_scope == "always"
        cc = (predictor_c.CONSISTENCY if self._cint is not None and judged
              and not p.kf_consistency_follow_last else None)
        # compiled (the distance, -1.0 when too few fixes to judge; None where
        # the lines below must run)
        got = cc(cons, lo, T, p.kf_consistency_fixes, p.kf_consistency_min_fixes,
                 oX, oY) if cc is not None else None
        if got is not None:
            if got != -1.0:
                dist = got
                fail_c = dist > p.kf_consistency_gate_m
        else:
            recent = [c for c in cons if lo <= c[0] <= T][-p.kf_consistency_fixes:]
            if len(recent) >= p.kf_consistency_min_fixes and judged:
                mX = _median([c[1] for c in recent])
                mY = _median([c[2] for c in recent])
                dist = math.hypot(oX - mX, oY - mY)
                # with kf_consistency_follow_last, a fix that agrees with the
                # last accepted one is kept though far from the median (a
                # truth drifting off the model's track, a current not yet
                # learnt, moves every fix a little)
                last = (next((c for c in reversed(recent) if c[3]), None)
                        if p.kf_consistency_follow_last else None)
                fail_c = dist > p.kf_consistency_gate_m and (
                    last is None or math.hypot(oX - last[1], oY - last[2])
                    > p.kf_consistency_gate_m)
        fail_n = nis > p.kf_gate_nis_chi2
        code, f = 1, 1.0
        if fail_n or fail_c:
            if p.kf_gate_action == "inflate":
                code = 3
                f = max(nis / p.kf_gate_nis_chi2 if fail_n else 1.0,
                        (dist / p.kf_consistency_gate_m) ** 2 if fail_c else 1.0)
            elif self._rejects >= p.kf_gate_max_rejects:
                code = 2
            else:
                code = 0
        bisect.insort(cons, (T, oX, oY, code != 0))
        del cons[:max(0, len(cons) - 4 * p.kf_consistency_fixes)]
        if code:
            self._rejects = 0
            return code, f, nis, dist
        self._rejects += 1
        self.rejected_fixes += 1
        return 0, 1.0, nis, dist

    def _trim(self):
        hist = self._hist
        # compiled with the compiled interval (predictor_c.TRIM: the same
        # cut, the dropped records kept for the compiled record step to
        # reuse), or where it declines, the lines below
        cint = self._cint
        if cint is not None and cint.trim is not None and \
                cint.trim(hist, self._applied, self.p.history_s) is not None:
            return
        t_min = hist[-1][_T] - self.p.history_s
        if len(hist) > 8 and hist[len(hist) // 8][_T] < t_min:
            k = bisect.bisect_left(hist, t_min, key=_REC_T)
            del hist[:max(0, k - 1)]
            t0 = hist[0][_T]
            ka = bisect.bisect_left(self._applied, (t0,))
            del self._applied[:ka]


#: `Predictor.add_fix`'s usual delayed fix in one compiled call
#: (`predictor_c.FIX_NEW`, its spec bound: the class, the record type, the
#: class's own functions of the lines it makes, which it checks at each call,
#: and predictor_c's dict, whose FIND, GATE and FIX_UPDATE it reads where the
#: lines read them); None: the Python lines (``PHOENIX_EXEC_COMPILED=0``)
_FIX_NEW = (functools.partial(predictor_c.FIX_NEW, (
    Predictor, FixRecord,
    tuple(Predictor.__dict__[n] for n in ("add_fix", "_replay_fix", "_index", "_replay_new",
                                          "_kpsi", "_adv", "_gate", "_update", "_r_used",
                                          "fix_var", "_replay_rest")),
    vars(predictor_c))) if predictor_c.FIX_NEW is not None else None)
