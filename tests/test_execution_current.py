"""Current estimation (beyond the paper: its section 8 asks for currents).

The plant here is eqs 1-3 and eq 5 WITH a constant nav-frame current
(zdot = h x + u_c), written from config/vehicle.toml and integrated with
solve_ivp; it shares no code with execution/. Fixes are the truth."""

from __future__ import annotations

import dataclasses
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from execution import sliding_mode
from execution.level import ExecutionLevel
from execution.params import ParamsError, load_params
from execution.predictor import Predictor, current_update

ROOT = Path(__file__).resolve().parent.parent
with open(ROOT / "config" / "vehicle.toml", "rb") as _fh:
    TOML = tomllib.load(_fh)
MD, CT = TOML["model"], TOML["control"]
M_X = MD["m_kg"] + MD["m_ax_kg"]
M_Y = MD["m_kg"] + MD["m_ay_kg"]
I_Z = MD["I_zz_kgm2"] + MD["I_azz_kgm2"]
DT = CT["dt_s"]
# The plant here is eqs 1-5 without a force lag, so the controller's model
# is the paper's too; the current's algebra (current_update) assumes the K = 1
# reset of eq 24, so 'reset' is the mode under test unless named.
P = dataclasses.replace(load_params(), lag_compensation=False, fix_mode="reset")


def rhs(t, s, uvec, cur):
    X, Y, psi, u, v, r = s
    ux, ub, us = uvec
    c, sn = math.cos(psi), math.sin(psi)
    return [c * u - sn * v + cur[0], sn * u + c * v + cur[1], r,
            (2 * MD["alpha_x_N_V2"] * ux - MD["b_x_kg_m"] * u * abs(u)) / M_X,
            (MD["alpha_y_N_V2"] * (ub + us) - MD["b_y_kg_m"] * v * abs(v)) / M_Y,
            (MD["alpha_psi_Nm_V2"] * (ub - us) - MD["b_psi_kgm2"] * r * abs(r)) / I_Z]


def volts_to_u(out):
    vls, vrs = out["v_ls"], out["v_rs"]
    return ((vls * abs(vls) + vrs * abs(vrs)) / 2,
            out["v_blr"] * abs(out["v_blr"]),
            out["v_slr"] * abs(out["v_slr"]))


def hold_in_current(cur, com, t_end, params, fix_every_s=4.0,
                    start_off=(0.05, -0.05)):
    """Lockstep hold at com in a current; a truth fix every fix_every_s."""
    lvl = ExecutionLevel(params)
    s = np.array([com[0] + start_off[0], com[1] + start_off[1], com[2],
                  0.0, 0.0, 0.0])
    every = int(round(fix_every_s / DT))
    errs = []
    for k in range(int(round(t_end / DT))):
        t = k * DT
        msg = {"t": t, "mode": "hold", "X_com": com[0], "Y_com": com[1],
               "psi_com": com[2], "depth_com": 0.0, "fix": k % every == 0}
        if msg["fix"]:
            msg.update(fix_t=t, fix_X=float(s[0]), fix_Y=float(s[1]), fix_var=1e-5)
        lvl.on_nav(msg)
        out = lvl.on_sensors({"t": t, "psi": float(s[2]), "r": float(s[5]),
                              "depth": 0.0})
        assert out["fault"] == ""
        sol = solve_ivp(rhs, (t, t + DT), s, args=(volts_to_u(out), cur),
                        rtol=1e-9, atol=1e-11)
        s = sol.y[:, -1]
        errs.append(math.hypot(s[0] - com[0], s[1] - com[1]))
    return s, lvl, errs


@pytest.mark.parametrize("cur,com", [((0.0, 0.02), (2.13, -2.13, 0.0)),
                                     ((-0.015, 0.01), (2.13, 0.0, 0.5236))])
def test_constant_current_is_learnt_and_the_pose_held(cur, com):
    """Perfect fixes every 4 s in a constant current: the estimate
    converges to it (within 1 mm/s) and the pose is held within 1 cm over
    the last 40 s. With the consistency gate on (0.10 m) and following the
    last accepted fix (kf_consistency_follow_last): no fix of the drifting
    truth is rejected."""
    s, lvl, errs = hold_in_current(cur, com, 200.0,
                                   dataclasses.replace(P, kf_consistency_gate_m=0.10,
                                                       kf_consistency_follow_last=True))
    assert lvl.predictor.rejected_fixes == 0
    cX, cY = lvl.predictor.current
    assert abs(cX - cur[0]) < 1e-3 and abs(cY - cur[1]) < 1e-3, (cX, cY)
    assert lvl.predictor.current_updates >= 30
    assert max(errs[-400:]) < 0.01, max(errs[-400:])


@pytest.mark.parametrize("cur,com", [((0.0, 0.02), (2.13, -2.13, 0.0)),
                                     ((-0.015, 0.01), (2.13, 0.0, 0.5236))])
def test_the_consistency_gate_still_learns_the_current(cur, com):
    """The same with the consistency gate on (0.10 m, the median alone):
    while the current is not yet learnt the drifting fixes disagree with
    the recent median and some are rejected (the recovery rule lets every
    third in), but the current is still learnt and the pose held as above."""
    s, lvl, errs = hold_in_current(cur, com, 200.0,
                                   dataclasses.replace(P, kf_consistency_gate_m=0.10))
    assert lvl.predictor.rejected_fixes > 0
    cX, cY = lvl.predictor.current
    assert abs(cX - cur[0]) < 1e-3 and abs(cY - cur[1]) < 1e-3, (cX, cY)
    assert max(errs[-400:]) < 0.01, max(errs[-400:])


@pytest.mark.parametrize("cur,com", [((0.0, 0.02), (2.13, -2.13, 0.0)),
                                     ((-0.015, 0.01), (2.13, 0.0, 0.5236))])
def test_kalman_mode_holds_the_pose_in_a_current(cur, com):
    """The same with the Kalman fix update: the pose is held within 1 cm
    over the last 40 s. (The split of the drift between the current and a
    slow through-the-water velocity is not observable at a standstill,
    where the square-law drag is nil, so the current estimate itself is
    not asserted here.)"""
    s, lvl, errs = hold_in_current(cur, com, 200.0,
                                   dataclasses.replace(P, fix_mode="kalman"))
    assert lvl.predictor.current_updates >= 30
    assert max(errs[-400:]) < 0.01, max(errs[-400:])
    if com[2] == 0.0:
        # heading 0, current across: the fix that updates the current does
        # not also move the velocity (position-only gain), so it is learnt
        assert abs(lvl.predictor.current[1] - cur[1]) < 1e-3, lvl.predictor.current


def test_without_estimation_the_current_leaves_an_offset():
    """The paper's model (u_c = 0) in the same current: the vehicle sits
    several cm downstream between fixes (why the option exists)."""
    off = dataclasses.replace(P, current_estimation=False)
    s, lvl, errs = hold_in_current((0.0, 0.02), (2.13, -2.13, 0.0), 200.0,
                                   off)
    assert lvl.predictor.current == (0.0, 0.0)
    assert lvl.predictor.current_updates == 0
    assert max(errs[-400:]) > 0.05


def test_control_law_finite_difference_with_current():
    """Eq 14 with the current: on a plant drifting with u_c and the law
    given the same u_c, (sigma(+h) - sigma(-h)) / 2h equals -F."""
    rng = np.random.default_rng(42)
    eta = np.array([CT["eta_x_m_s2"], CT["eta_y_m_s2"], CT["eta_psi_rad_s2"]])
    phi = np.array([CT["phi_x_m_s"], CT["phi_y_m_s"], CT["phi_psi_rad_s"]])
    S2 = np.diag([CT["lambda_x_per_s"], CT["lambda_y_per_s"], CT["lambda_psi_per_s"]])
    for _ in range(6):
        s = np.concatenate([rng.uniform(-2, 2, 2), rng.uniform(-3, 3, 1),
                            rng.uniform(-0.5, 0.5, 2),
                            rng.uniform(-0.3, 0.3, 1)])
        z0 = rng.uniform(-2, 2, 3)
        zd = rng.uniform(-0.1, 0.1, 3)
        zdd = rng.uniform(-0.05, 0.05, 3)
        cur = tuple(rng.uniform(-0.05, 0.05, 2))
        out = sliding_mode.control(P.vehicle, P.control, tuple(z0),
                                   tuple(s[:3]), tuple(s[3:6]), tuple(zd),
                                   tuple(zdd), current=cur)

        def sig(state, com, zdc):
            X, Y, psi, u, v, r = state
            h = np.array([[math.cos(psi), -math.sin(psi), 0],
                          [math.sin(psi), math.cos(psi), 0], [0, 0, 1]])
            zt = com - np.array([X, Y, psi])
            zt[2] = (zt[2] + math.pi) % (2 * math.pi) - math.pi
            return zdc - h @ np.array([u, v, r]) - np.array([*cur, 0.0]) \
                + S2 @ zt

        sig0 = sig(s, z0, zd)
        assert np.allclose(sig0, out.sigma, atol=1e-12)
        assert np.allclose(sliding_mode.surface(P.control, tuple(z0),
                                                tuple(s[:3]), tuple(s[3:6]),
                                                tuple(zd), cur), sig0,
                           atol=1e-12)
        F = eta * np.clip(sig0 / phi, -1, 1)
        h = 1e-3

        def at(dt_):
            sol = solve_ivp(rhs, (0.0, dt_), s, args=(out.u, cur),
                            rtol=1e-12, atol=1e-13, method="DOP853")
            return sig(sol.y[:, -1], z0 + zd * dt_ + 0.5 * zdd * dt_ ** 2,
                       zd + zdd * dt_)

        sdot = (at(h) - at(-h)) / (2 * h)
        assert np.allclose(sdot, -F, atol=2e-6, rtol=0), (sdot, -F)


def test_zero_current_is_the_papers_law_bit_for_bit():
    rng = np.random.default_rng(3)
    for _ in range(50):
        z, x, zc = (tuple(rng.uniform(-2, 2, 3)) for _ in range(3))
        a = sliding_mode.control(P.vehicle, P.control, zc, z, x)
        b = sliding_mode.control(P.vehicle, P.control, zc, z, x,
                                 current=(0.0, 0.0))
        assert a == b


def test_current_update_gain_bound_and_rejections():
    p = P
    k = p.current_gain
    # innovation 0.08 m over 4 s = 0.02 m/s -> k * 0.02
    assert current_update(p, 0.0, 0.0, 0.0, 0.08, 4.0) == \
        pytest.approx((0.0, k * 0.02))
    # interval too short / too long: not used
    assert current_update(p, 0.0, 0.0, 0.0, 0.001,
                          0.5 * p.current_min_interval_s) is None
    assert current_update(p, 0.0, 0.0, 0.0, 0.1,
                          p.current_max_interval_s + 1.0) is None
    # a drift rate above the bound is not a current (lag, false fix)
    assert current_update(p, 0.0, 0.0, 4.0 * 1.01 * p.current_max_m_s, 0.0,
                          4.0) is None
    # the estimate stays within the bound
    cX, cY = current_update(p, 0.09, 0.0, 0.38, 0.0, 4.0)
    assert math.hypot(cX, cY) == pytest.approx(p.current_max_m_s)


def test_only_quiet_intervals_update_and_current_enters_eq5_when_quiet():
    """A fix whose interval had a non-quiet tick leaves the estimate; over
    quiet ticks the prediction drifts by u_c^ dt (eq 5)."""
    pred = Predictor(P)
    pred.add_fix(0.0, 0.0, 0.0)
    busy = int(round((P.current_quiet_grace_s + 0.5) / DT))   # after the grace
    for k in range(41):
        pred.step(k * DT, 0.0, 0.0)
        pred.set_control(0.0, 0.0, 0.0, quiet=(k != busy))
    pred.add_fix(40 * DT, 0.0, 0.08)
    assert pred.current == (0.0, 0.0) and pred.current_updates == 0
    for k in range(41, 81):
        pred.step(k * DT, 0.0, 0.0)
        pred.set_control(0.0, 0.0, 0.0, quiet=True)
    pred.add_fix(80 * DT, 0.0, 0.16)          # 0.08 m more in 4 s
    cY = pred.current[1]
    assert cY == pytest.approx(P.current_gain * 0.02)
    Y0 = pred.estimate()[1]
    for k in range(81, 91):
        pred.step(k * DT, 0.0, 0.0)
        pred.set_control(0.0, 0.0, 0.0, quiet=True)
    assert pred.estimate()[1] - Y0 == pytest.approx(cY * 1.0, rel=1e-9)
    # the flag set at tick 90 covers [t_90, t_91]; the next ten do not drift
    for k in range(91, 101):
        pred.step(k * DT, 0.0, 0.0)
        pred.set_control(0.0, 0.0, 0.0, quiet=False)
    assert pred.estimate()[1] - Y0 == pytest.approx(cY * 1.1, rel=1e-9)


def test_busy_ticks_in_the_grace_after_a_fix_do_not_break_the_interval():
    """The correction kick right after a reset (eq 24) is busy; within
    current_quiet_grace_s it does not stop the interval from counting."""
    grace_ticks = int(P.current_quiet_grace_s / DT)
    for busy_until, counts in ((grace_ticks - 1, True), (grace_ticks + 2, False)):
        pred = Predictor(P)
        pred.add_fix(0.0, 0.0, 0.0)
        for k in range(41):
            pred.step(k * DT, 0.0, 0.0)
            pred.set_control(0.0, 0.0, 0.0, quiet=k > busy_until)
        pred.add_fix(40 * DT, 0.0, 0.08)
        assert (pred.current_updates == 1) is counts, (busy_until, pred.current)
        if counts:
            assert pred.current[1] == pytest.approx(P.current_gain * 0.02)


def test_delayed_fix_replay_carries_the_current_estimate():
    """A fix delivered 2 s late updates the current as if on time."""
    def run(k_fix):
        pred = Predictor(P)
        pred.add_fix(0.0, 0.0, 0.0)
        for k in range(100):
            if k == k_fix:
                pred.add_fix(40 * DT, 0.01, 0.06)
            pred.step(k * DT, 0.1, 0.0)
            pred.set_control(10.0, 5.0, 5.0, quiet=True)
        return pred
    a, b = run(40), run(60)
    assert a.current == pytest.approx(b.current, abs=1e-15)
    assert a.current[1] > 0.0
    assert np.allclose(a.estimate(), b.estimate(), atol=1e-12, rtol=0)


@pytest.mark.parametrize("key,val", [("current_gain", 0.0),
                                     ("current_gain", 1.5),
                                     ("current_max_m_s", -0.1),
                                     ("current_quiet_V", math.inf),
                                     ("current_quiet_grace_s", -1.0),
                                     ("current_max_interval_s", 0.5),
                                     ("current_estimation", 1)])
def test_bad_current_params_name_the_key(key, val):
    with pytest.raises(ParamsError) as exc:
        load_params(overrides={"execution": {key: val}})
    assert exc.value.key == f"execution.{key}"


# -- the switch-on waits for the position to settle (on the sonar) ------------

def _hold_with_fixes(lvl, t0, fixes_at, n, com=(1.0, 0.0, 0.0)):
    """Hold com for n ticks from t0; fixes_at(k) -> (X, Y) or None. The gyro
    reads zero; returns the replies."""
    outs = []
    for k in range(n):
        t = t0 + k * DT
        f = fixes_at(k)
        msg = {"t": t, "mode": "hold", "X_com": com[0], "Y_com": com[1],
               "psi_com": com[2], "depth_com": 0.0, "fix": f is not None}
        if f is not None:
            msg.update(fix_t=t, fix_X=f[0], fix_Y=f[1], fix_var=1e-5)
        lvl.on_nav(msg)
        outs.append(lvl.on_sensors({"t": t, "psi": 0.0, "r": 0.0, "depth": 0.0}))
    return outs


@pytest.mark.parametrize("mode", ["reset", "kalman"])
def test_current_waits_until_the_fixes_settle(mode):
    """The model believes the vehicle stopped on the set-point, but the fixes
    show it sliding on at 2 cm/s (a lag error, not a current): the current
    estimate stays off and learns nothing. Once the fixes agree within
    current_settle_spread_m it switches on; a new set-point switches it off
    until the fixes have settled on that one. (The settled-only estimate:
    kf_current_auto off, which would take the slide for a current.)"""
    p = dataclasses.replace(P, fix_mode=mode, kf_current_auto=False)
    lvl = ExecutionLevel(p)
    every = 40
    slide = _hold_with_fixes(lvl, 0.0, lambda k: (1.0 + 0.002 * k, 0.0) if k % every == 0 else None,
                             400)
    assert all(o["current_on"] == 0 for o in slide)
    assert lvl.predictor.current_updates == 0 and lvl.predictor.current == (0.0, 0.0)
    X = slide[-1]["X_hat"]
    still = _hold_with_fixes(lvl, 40.0, lambda k: (X, 0.0) if k % every == 0 else None, 200)
    on = [i for i, o in enumerate(still) if o["current_on"]]
    assert on, "never switched on"
    # the third fix in the still water comes at tick 80
    assert on[0] == 2 * every
    moved = _hold_with_fixes(lvl, 60.0, lambda k: (X, 0.0) if k % every == 0 else None, 50,
                             com=(1.5, 0.0, 0.0))
    assert all(o["current_on"] == 0 for o in moved)


def test_settle_is_judged_on_a_window():
    p = dataclasses.replace(P, current_settle_window_s=5.0)
    lvl = ExecutionLevel(p)
    # three agreeing fixes, but 8 s apart: older than the window
    outs = _hold_with_fixes(lvl, 0.0, lambda k: (1.0, 0.0) if k % 80 == 0 else None, 200)
    assert all(o["current_on"] == 0 for o in outs)
