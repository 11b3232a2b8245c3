"""The fix gates of the Kalman update (execution/predictor.py, "Gates";
ExecutionParams.kf_gate_*, kf_consistency_*): hand-computed thresholds, the
recovery rule, delayed fixes judged at their own time, and a textbook
gated Kalman filter (tests/test_execution_kalman.py's) as the reference.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from execution.level import ExecutionLevel
from execution.params import ParamsError, load_params
from execution.predictor import _C, Predictor
from tests.test_execution_kalman import DT, PSI, R, TextbookKF, linear_params, truth_fixes

#: The 99 % point of the chi-square distribution with 2 degrees of freedom,
#: closed form -2 ln(1 - p).
CHI2_99 = -2.0 * math.log(0.01)


def still_params(**kw):
    """A filter with no process noise and no velocity uncertainty: its
    position covariance stays at the initial P0 until a fix, so S = P0 + R
    per axis by hand."""
    base = dict(fix_mode="kalman", fix_var_source="fixed", kf_fix_var_m2=1e-3,
                kf_initial_pos_var_m2=1e-3, kf_initial_vel_var_m2_s2=0.0,
                kf_accel_psd_m2_s3=0.0, kf_pos_psd_m2_s=0.0, kf_thrust_accel_s=0.0,
                kf_station_accel_psd_m2_s3=0.0, kf_station_pos_psd_m2_s=0.0,
                current_estimation=False, kf_consistency_gate_m=math.inf)
    base.update(kw)
    return load_params(overrides={"execution": base})


def started(p, n=3):
    pr = Predictor(p)
    for k in range(n):
        pr.step(k * DT, 0.0, 0.0)
        pr.set_control(0.0, 0.0, 0.0)
    return pr


@pytest.mark.parametrize("factor, accepted", [(0.99, 1), (1.01, 0)])
def test_nis_gate_at_the_closed_form_radius(factor, accepted):
    """S = (P0 + R) I = 2e-3 I, so a fix of innovation e has NIS |e|^2 / 2e-3
    and the 99 % gate passes |e| up to sqrt(9.21 x 2e-3) = 13.57 cm; the
    innovation is split over both axes (3, 4, 5) to exercise the 2-D form."""
    p = still_params(kf_gate_nis_chi2=CHI2_99)
    pr = started(p)
    e = factor * math.sqrt(CHI2_99 * 2e-3)
    rec = pr.add_fix(0.2, 0.6 * e, 0.8 * e)
    assert rec["nis"] == pytest.approx(factor ** 2 * CHI2_99, rel=1e-9)
    assert rec["accepted"] == accepted
    X, Y = pr.estimate()[:2]
    if accepted:
        # K = P0 / (P0 + R) = 0.5 on each axis
        assert (X, Y) == pytest.approx((0.3 * e, 0.4 * e), rel=1e-9)
        assert pr.fixes == 1 and pr.rejected_fixes == 0
    else:
        assert (X, Y) == (0.0, 0.0)
        assert rec["X_hat_after"] == rec["X_hat_before"] == 0.0
        assert pr.fixes == 0 and pr.rejected_fixes == 1
        assert pr.covariance[0] == pytest.approx(1e-3)


def test_nis_uses_the_full_innovation_covariance():
    """A correlated prior: S = [[P0 + R, c], [c, P0 + R]]; the NIS of
    e = (a, a) is 2 a^2 / (P0 + R + c), by hand."""
    p = still_params(kf_gate_nis_chi2=1e9)
    pr = started(p)
    c = 5e-4
    st = pr._hist[-1]
    C = list(st[_C])
    C[1] = C[4] = c
    st[_C] = tuple(C)
    a = 0.05
    rec = pr.add_fix(0.2, a, a)
    assert rec["nis"] == pytest.approx(2 * a * a / (2e-3 + c), rel=1e-9)


def test_recovery_after_max_rejects():
    """Far fixes in a row: the first kf_gate_max_rejects are rejected, the
    next one is accepted (code 2), and the count starts again."""
    p = still_params(kf_gate_nis_chi2=CHI2_99, kf_gate_max_rejects=2)
    pr = started(p, 30)
    codes = [pr.add_fix(0.5 + 0.5 * k, 0.5, 0.0)["accepted"] for k in range(4)]
    assert codes == [0, 0, 2, 0]
    assert pr.rejected_fixes == 3 and pr.fixes == 1


def test_max_rejects_zero_accepts_everything():
    p = still_params(kf_gate_nis_chi2=CHI2_99, kf_gate_max_rejects=0)
    pr = started(p)
    assert pr.add_fix(0.2, 1.0, 0.0)["accepted"] == 2


def test_inflate_scales_r_by_the_nis_ratio():
    """'inflate': a fix at NIS = 4 x the threshold is applied with R x 4:
    K = P0 / (P0 + 4 R) = 0.2."""
    thr = 2.0
    p = still_params(kf_gate_nis_chi2=thr, kf_gate_action="inflate")
    pr = started(p)
    e = math.sqrt(4 * thr * 2e-3)
    rec = pr.add_fix(0.2, e, 0.0)
    assert rec["accepted"] == 3 and rec["R_m2"] == pytest.approx(4e-3)
    assert pr.estimate()[0] == pytest.approx(0.2 * e, rel=1e-9)


def consistency_params(**kw):
    base = dict(kf_consistency_gate_m=0.10, kf_consistency_fixes=4, kf_consistency_min_fixes=3,
                kf_consistency_window_s=30.0, kf_consistency_scope="always",
                kf_gate_max_rejects=2)
    base.update(kw)
    return still_params(**base)


def feed(pr, t0, fixes, every_s=4.0):
    """Tick at rest and give the fixes (X, Y) one every every_s; the records."""
    out = []
    t = pr.t
    for i, (X, Y) in enumerate(fixes):
        T = t0 + i * every_s
        while t < T:
            t = round(t + DT, 10)
            pr.step(t, 0.0, 0.0)
            pr.set_control(0.0, 0.0, 0.0)
        out.append(pr.add_fix(T, X, Y))
    return out


def test_consistency_gate_rejects_a_fix_far_from_the_recent_median():
    """Fixes at 0, 0.02, -0.01, -0.005 (median of the last four: -0.0025 on
    X): a fix at 0.0965 is 9.9 cm from it and passes; one at 0.0985 (10.1 cm
    from the median, 10.35 cm from the last fix) does not; one at 0.0985
    after a last (accepted) fix at 0.0 (9.85 cm from it) passes with
    kf_consistency_follow_last (without it, the median alone decides:
    test_consistency_gate_follows_a_real_offset, the textbook test). Fewer than
    kf_consistency_min_fixes: not judged (-1)."""
    for x, last, code in ((0.0965, -0.005, 1), (0.0985, -0.005, 0), (0.0985, 0.0, 1)):
        pr = started(consistency_params(kf_consistency_follow_last=True))
        recs = feed(pr, 0.2, [(0.0, 0.0), (0.02, 0.0), (-0.01, 0.0), (last, 0.0), (x, 0.0)])
        assert [r["gate_dist_m"] for r in recs[:3]] == [-1.0, -1.0, -1.0]
        # the model's own track: the estimate less the corrections, here at rest
        med = {-0.005: -0.0025, 0.0: 0.0}[last]
        assert recs[-1]["gate_dist_m"] == pytest.approx(x - med, abs=1e-9)
        assert recs[-1]["accepted"] == code


def test_consistency_gate_follows_a_real_offset():
    """The truth really moves 0.3 m (the model missed it): two fixes are
    rejected, the third accepted by the recovery rule, and since rejected
    fixes enter the history the median moves over and the later ones pass;
    the estimate converges on the offset."""
    pr = started(consistency_params(kf_pos_psd_m2_s=1e-5, kf_station_pos_psd_m2_s=1e-5))
    recs = feed(pr, 0.2, [(0.0, 0.0)] * 5 + [(0.3, 0.0)] * 25)
    assert all(r["accepted"] == 1 for r in recs[:5])
    assert [r["accepted"] for r in recs[5:8]] == [0, 0, 2]
    assert all(r["accepted"] == 1 for r in recs[8:])
    assert pr.estimate()[0] == pytest.approx(0.3, abs=0.01)


def test_consistency_gate_compares_on_the_model_track():
    """The model moves (no drag, a constant velocity): fixes on the true
    track are consistent although their positions differ by metres; one
    12 cm off the track is rejected."""
    p = linear_params(kf_consistency_gate_m=0.10, kf_accel_psd_m2_s3=1e-6, kf_pos_psd_m2_s=1e-6,
                      kf_initial_vel_var_m2_s2=1e-2)
    rng = np.random.default_rng(5)
    pr = Predictor(p)
    fixes = truth_fixes(rng, 800, 40, vel=(0.1, 0.0))
    bad = 12
    fixes[bad] = (fixes[bad][0], fixes[bad][1] + 0.12, fixes[bad][2])
    recs = []
    fi = 0
    for k in range(800):
        pr.step(k * DT, PSI, 0.0)
        pr.set_control(0.0, 0.0, 0.0)
        while fi < len(fixes) and fixes[fi][0] <= k * DT:
            recs.append(pr.add_fix(*fixes[fi]))
            fi += 1
    assert [i for i, r in enumerate(recs) if r["accepted"] != 1] == [bad]


def gated_textbook(p, fixes, thr, gate_m):
    """TextbookKF with both gates and the recovery rule written out here."""
    kf = TextbookKF(p)
    J = np.zeros(2)
    hist = []
    rejects = 0
    codes = []
    H = np.hstack([np.eye(2), np.zeros((2, 2))])
    for T, X, Y in fixes:
        kf.predict(T)
        e = np.array([X, Y]) - H @ kf.x
        S = H @ kf.P @ H.T + R * np.eye(2)
        nis = float(e @ np.linalg.solve(S, e))
        o = e + J
        recent = [h for h in hist if T - p.kf_consistency_window_s <= h[0] <= T][-4:]
        far = False
        if len(recent) >= 3:
            med = np.median(np.array([h[1] for h in recent]), axis=0)
            last = [h for h in recent if h[2]] if p.kf_consistency_follow_last else []
            far = np.hypot(*(o - med)) > gate_m and (
                not last or np.hypot(*(o - last[-1][1])) > gate_m)
        if nis > thr or far:
            if rejects < 2:
                rejects += 1
                codes.append(0)
                hist.append((T, o, False))
                continue
            codes.append(2)
        else:
            codes.append(1)
        hist.append((T, o, True))
        rejects = 0
        before = H @ kf.x
        kf.update((X, Y))
        J += H @ kf.x - before
    return kf, codes


@pytest.mark.parametrize("follow", [False, True])
@pytest.mark.parametrize("delay_ticks", [0, 7])
def test_gated_filter_equals_a_gated_textbook_kf_with_delayed_fixes(delay_ticks, follow):
    """Fixes with outliers (0.25 m on some), given on time or 7 ticks late
    (replayed from their time): the decisions and the final state equal a
    textbook filter's that judges each fix at its own time."""
    thr, gate_m = CHI2_99, 0.10
    p = linear_params(kf_gate_nis_chi2=thr, kf_consistency_gate_m=gate_m,
                      kf_consistency_follow_last=follow)
    rng = np.random.default_rng(11)
    n = 600
    fixes = truth_fixes(rng, n - 10, 23)
    for i in (6, 7, 13, 20):
        fixes[i] = (fixes[i][0], fixes[i][1] + 0.25, fixes[i][2] - 0.05)
    due = {}
    for f in fixes:
        due.setdefault(int(math.ceil(f[0] / DT)) + delay_ticks, []).append(f)
    pred = Predictor(p)
    recs = []
    for k in range(n):
        for f in due.get(k, []):
            r = pred.add_fix(*f)
            if r is not None:
                recs.append(r)
        recs.extend(pred.step(k * DT, PSI, 0.0))
        pred.set_control(0.0, 0.0, 0.0)
    kf, codes = gated_textbook(p, fixes, thr, gate_m)
    kf.predict((n - 1) * DT)
    assert [r["accepted"] for r in recs] == codes
    assert 0 in codes and (follow or 2 in codes)   # the gate and the recovery were exercised
    assert np.allclose(pred.estimate(), kf.x, rtol=1e-9, atol=1e-11)
    assert np.allclose(np.array(pred.covariance).reshape(4, 4), kf.P, rtol=1e-8, atol=1e-13)


def test_the_level_logs_a_rejected_fix_and_keeps_its_estimate():
    rows = []
    p = still_params(kf_gate_nis_chi2=CHI2_99)
    lvl = ExecutionLevel(p, fix_log=rows.append)
    nav = {"t": 0.0, "mode": "off", "X_com": 0.0, "Y_com": 0.0, "psi_com": 0.0, "depth_com": 0.0}
    lvl.on_nav(nav)
    lvl.on_sensors({"t": 0.0, "psi": 0.0, "r": 0.0, "depth": 0.0})
    lvl.on_sensors({"t": 0.1, "psi": 0.0, "r": 0.0, "depth": 0.0})
    est = lvl.on_nav({**nav, "t": 0.1, "fix": True, "fix_t": 0.05, "fix_X": 1.0, "fix_Y": 0.0,
                      "fix_var": 1e-3})
    assert len(rows) == 1 and rows[0]["accepted"] == 0 and rows[0]["nis"] > CHI2_99
    assert est["X_hat"] == 0.0 and est["fixes"] == 0


@pytest.mark.parametrize("kw", [{"kf_gate_nis_chi2": 0.0}, {"kf_consistency_gate_m": -1.0},
                                {"kf_consistency_fixes": 2, "kf_consistency_min_fixes": 3},
                                {"kf_gate_max_rejects": -1}, {"kf_gate_action": "drop"},
                                {"kf_consistency_scope": "never"}])
def test_bad_gate_parameters_are_refused_by_name(kw):
    with pytest.raises(ParamsError) as ei:
        load_params(overrides={"execution": kw})
    assert next(iter(kw)) in str(ei.value)


def test_paper_mode_has_no_gate():
    from common.config import config_path, read_toml
    paper = read_toml(config_path("paper_mode.toml"))["execution"]
    assert paper["kf_gate_nis_chi2"] == math.inf and paper["kf_consistency_gate_m"] == math.inf
