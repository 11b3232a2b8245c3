"""The variance sent with each fix (tactical, TacticalParams.fix_var_*) and
the Kalman gain that takes it as R (execution, ExecutionParams.fix_var_source).

The tactical side is checked against a Monte Carlo of hand-built pings with
known Gaussian range noise: beams cast by sim.sonar.beam_range (independent
code) from a still vehicle, the head stepping 1.8 deg across the cylinder;
the scatter of the fitted positions over the draws must match the variance
the fit reports (sigma^2 (J^T J)^-1 of the Gauss-Newton fit), and the
residual variance must match the noise put in. The execution side is
checked against the Kalman gain computed here with numpy from the
predictor's own prior covariance."""

import math
import random

import numpy as np
import pytest

from common.angles import wrap_pi
from execution.level import ExecutionLevel
from execution.errors import ExecutionInputError
import dataclasses

from execution.params import ParamsError, load_params
from execution.predictor import Predictor
from tactical.cylinder import classify
from tactical.navigator import TacticalNavigator
from tactical.params import TacticalParams, TacticalParamError
from tactical.relpos import fit_position, segment_centre, vehicle_position
from tactical.segmentation import Segmenter

WALLS = (-3.04, 2.96, -3.0, 3.0)
R_CYL = 0.25
STEP = math.radians(1.8)


def _pass(rng, pose, sigma, p):
    """The cylinder segments of one +-35 deg pass from a still vehicle at
    ``pose``, 5-ray beam, every range plus N(0, sigma^2)."""
    from sim.sonar import beam_range, ray_offsets
    offs = ray_offsets(STEP, 5)
    X, Y, psi = pose
    seg = Segmenter.from_params(p)
    hx, hy = X + 0.5 * math.cos(psi), Y + 0.5 * math.sin(psi)
    for k in range(p.n_init):
        seg.add(-1 + 0.1 * k, 0.0, beam_range(hx, hy, psi, offs, WALLS, R_CYL, 10.0), psi)
    seg.end_pass()
    b0 = wrap_pi(math.atan2(-hy, -hx) - psi) - math.radians(35) + rng.uniform(0.0, STEP)
    segs = []
    for k in range(40):
        b = wrap_pi(b0 + k * STEP)
        r = beam_range(hx, hy, psi + b, offs, WALLS, R_CYL, 10.0) + rng.gauss(0.0, sigma)
        s = seg.add(0.1 * k, b, r, psi)
        if s is not None:
            segs.append(s)
    s = seg.end_pass()
    if s is not None:
        segs.append(s)
    return [s for s in segs
            if classify(s, p.n_cyl_min, p.n_max, p.front_margin_m, p.centre_margin_m, p) == "cylinder"]


@pytest.mark.parametrize("pose", [(-2.0, -2.0, math.radians(45)), (0.0, 1.6, math.radians(-100))])
def test_the_fit_reports_the_variance_of_its_fix(pose):
    """sigma = 2 cm range noise, 300 passes from one pose: the mean of
    ssr / (n - 2) is sigma^2 (+-15 %), and the scatter of the fitted X, Y
    about the truth per axis (the mean of the two) is sigma^2 gdop (+-30 %)."""
    p = TacticalParams()
    rng = random.Random(11)
    sigma = 0.02
    s2, pred, err2 = [], [], []
    while len(pred) < 300:
        for s in _pass(rng, pose, sigma, p):
            T, R, ps, pT = segment_centre(s, True)
            Xc, Yc = vehicle_position(R, ps, pT, p.x_s_m, p.y_s_m, p.r_cyl_m)
            f = fit_position(s, T, Xc, Yc, (0.0, 0.0), p.x_s_m, p.y_s_m, p.r_cyl_m, p.beam_width_rad)
            if f is None:
                continue
            X, Y, n, ssr, gdop = f
            s2.append(ssr / (n - 2))
            pred.append(sigma * sigma * gdop)
            err2.append(0.5 * ((X - pose[0]) ** 2 + (Y - pose[1]) ** 2))
    assert np.mean(s2) == pytest.approx(sigma * sigma, rel=0.15)
    assert np.mean(err2) == pytest.approx(np.mean(pred), rel=0.30)


def test_the_fit_without_noise_has_no_residual():
    p = TacticalParams()
    pose = (-2.0, -2.0, math.radians(45))
    segs = _pass(random.Random(3), pose, 0.0, p)
    assert segs
    s = segs[0]
    T, R, ps, pT = segment_centre(s, True)
    Xc, Yc = vehicle_position(R, ps, pT, p.x_s_m, p.y_s_m, p.r_cyl_m)
    X, Y, n, ssr, gdop = fit_position(s, T, Xc, Yc, (0.0, 0.0), p.x_s_m, p.y_s_m, p.r_cyl_m, p.beam_width_rad)
    assert ssr < 1e-8 and 0.0 < gdop < 1.0 and n >= 3


def test_the_navigator_pools_the_residuals_of_recent_fits():
    """Hand-computed: residual sums 0.004 m^2 over 2 dof and 0.001 over 3
    give s^2 = 1e-3; the fix variance is s^2 gdop; a fix without a fit gets
    the larger of s^2 and the default; only the last fix_var_pool_fixes fits
    count."""
    nav = TacticalNavigator(TacticalParams(fix_var_pool_fixes=2, fix_var_default_m2=5e-4))
    assert nav._fix_var(0.5) == 5e-4              # nothing pooled yet: the default
    nav._fit_resid[:] = [(1.0, 1), (0.004, 2), (0.001, 3)][-2:]
    assert nav._fix_var(0.5) == pytest.approx(5e-4)
    assert nav._fix_var(None) == pytest.approx(1e-3)
    with pytest.raises(TacticalParamError, match="fix_var_pool_fixes"):
        TacticalParams(fix_var_pool_fixes=0)
    with pytest.raises(TacticalParamError, match="fix_var_default_m2"):
        TacticalParams(fix_var_default_m2=0.0)


def _prior(params):
    """A predictor after its first fix and 4 s of still water: the velocity
    and position covariances are of the size a station sees."""
    pr = Predictor(params)
    pr.step(0.0, 0.0, 0.0)
    pr.set_control(0.0, 0.0, 0.0)
    pr.add_fix(0.0, 1.0, 0.5, var=1e-3)
    t = 0.0
    for _ in range(40):
        t = round(t + 0.1, 10)
        pr.step(t, 0.0, 0.0)
        pr.set_control(0.0, 0.0, 0.0)
    return pr, t


@pytest.mark.parametrize("source, var, R", [("reported", 4e-3, 4e-3), ("reported", 1e-5, 1e-3),
                                            ("fixed", 4e-3, 1e-3)])
def test_the_gain_takes_the_reported_variance_as_R(source, var, R):
    """K = C H^T (H C H^T + R I)^-1 from the predictor's own prior (numpy),
    R = max(var, floor) when reported, kf_fix_var_m2 when fixed."""
    params = dataclasses.replace(load_params(), fix_var_source=source, kf_fix_var_m2=1e-3,
                                 kf_fix_var_floor_m2=1e-3)
    pr, t = _prior(params)
    x = np.array(pr.estimate())
    C = np.array(pr.covariance).reshape(4, 4)
    z = np.array([1.06, 0.47])
    rec = pr.add_fix(t, z[0], z[1], var=var)
    K = C[:, :2] @ np.linalg.inv(C[:2, :2] + R * np.eye(2))
    want = x + K @ (z - x[:2])
    got = (rec["X_hat_after"], rec["Y_hat_after"], rec["u_hat_after"], rec["v_hat_after"])
    assert got == pytest.approx(tuple(want), rel=1e-9, abs=1e-12)
    assert rec["R_m2"] == R
    # the gain falls as R grows: a noisier fix moves the estimate less
    assert abs(want[0] - x[0]) < abs(z[0] - x[0])


def test_a_larger_reported_variance_moves_the_estimate_less():
    params = load_params()
    moves = []
    for var in (1e-3, 4e-3, 1.6e-2):
        pr, t = _prior(params)
        X0 = pr.estimate()[0]
        rec = pr.add_fix(t, X0 + 0.05, pr.estimate()[1], var=var)
        moves.append(rec["X_hat_after"] - X0)
    assert 0.05 > moves[0] > moves[1] > moves[2] > 0.0


def test_a_delayed_fix_keeps_its_variance_through_the_replay():
    """A fix stamped 1 s back is replayed from its time; a second one,
    later but applied first, is re-applied with its own variance: the result
    equals the two applied in time order on a twin predictor."""
    params = load_params()
    a, t = _prior(params)
    b, _ = _prior(params)
    # b: in time order (the first at t - 1.0, the second at t - 0.5), both late
    b.add_fix(t - 1.0, 1.03, 0.52, var=5e-3)
    b.add_fix(t - 0.5, 1.01, 0.49, var=2e-3)
    # a: the later one arrives first
    a.add_fix(t - 0.5, 1.01, 0.49, var=2e-3)
    a.add_fix(t - 1.0, 1.03, 0.52, var=5e-3)
    assert a.estimate() == pytest.approx(b.estimate(), rel=1e-12, abs=1e-12)
    assert a.covariance == pytest.approx(b.covariance, rel=1e-12, abs=1e-15)


def test_the_level_requires_a_valid_fix_variance():
    lvl = ExecutionLevel(load_params())
    m = {"t": 0.0, "mode": "off", "X_com": 0.0, "Y_com": 0.0, "psi_com": 0.0, "depth_com": 0.0,
         "fix": True, "fix_t": 0.0, "fix_X": 0.0, "fix_Y": 0.0}
    with pytest.raises(ExecutionInputError, match="fix_var"):
        lvl.on_nav(dict(m))
    with pytest.raises(ExecutionInputError, match="fix_var"):
        lvl.on_nav(dict(m, fix_var=-1e-3))
    with pytest.raises(ParamsError, match="fix_var_source"):
        dataclasses.replace(load_params(), fix_var_source="guess")


def test_a_noisy_fix_teaches_the_current_less():
    """Hand-computed: s_c^2 = 2.5e-5, R = 1e-4, dt = 4 s: 2 R / dt^2 =
    1.25e-5, the gain 0.3 x 2/3 = 0.2; an innovation of 2 cm over 4 s
    (5 mm/s) adds 1 mm/s. No variance: the full 0.3."""
    from execution.predictor import current_update
    p = dataclasses.replace(load_params(), current_gain=0.3, current_rate_var_m2_s2=2.5e-5)
    cX, cY = current_update(p, 0.0, 0.0, 0.02, -0.01, 4.0, fix_var=1e-4)
    assert (cX, cY) == pytest.approx((0.001, -0.0005), rel=1e-12)
    cX, cY = current_update(p, 0.0, 0.0, 0.02, -0.01, 4.0)
    assert (cX, cY) == pytest.approx((0.0015, -0.00075), rel=1e-12)
    q = dataclasses.replace(p, current_rate_var_m2_s2=math.inf)
    assert current_update(q, 0.0, 0.0, 0.02, -0.01, 4.0, fix_var=1e-4) == pytest.approx((0.0015, -0.00075))
    with pytest.raises(ParamsError, match="current_rate_var_m2_s2"):
        dataclasses.replace(p, current_rate_var_m2_s2=0.0)
