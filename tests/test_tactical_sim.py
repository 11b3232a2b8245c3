"""Detection on simulated scans from the world model (sim/world.py).

Truth comes from the World; the tactical code only sees the pings. The
rates printed here are the measured ones (run pytest with -s to see them);
the asserted bounds are loose margins around them, with fixed seeds."""

import math
import statistics

import pytest

from sim.scenario import load_scenario
from sim.world import World
from tactical.cylinder import classify
from tactical.navigator import TacticalNavigator
from tactical.params import TacticalParams
from tactical.relpos import segment_centre, vehicle_position
from tactical.segmentation import Segmenter

#: Table 1 poses (X m, Y m, psi rad).
TABLE1 = [(2.13, -2.13, 0.0), (2.13, 0.0, 0.0), (2.13, 2.13, 0.0), (2.13, 0.0, 0.5236),
          (-2.74, -2.13, 0.0)]
#: A fix farther than this from the truth is a false fix, m.
FALSE_FIX_M = 0.2
REVS_PER_POSE = 20


def world_at(scenario, pose, seed):
    X, Y, psi = pose
    sc = load_scenario(scenario, {"start.X_m": X, "start.Y_m": Y, "start.psi_rad": psi,
                                  "start.depth_m": 0.4})
    return World(sc, seed)


def continuous_sweeps(scenario, pose, seed, revs, p):
    """Fixed pose, zero voltages, continuous clockwise sweep after the
    fixed-bearing initialisation. Returns (fixes [(T, error_m)], t0, T_rev)."""
    w = world_at(scenario, pose, seed)
    seg = Segmenter.from_params(p)
    w.set_head("sector", p.init_bearing_rad, 0.0, p.head_step_rad)
    while not seg.initialised:
        for q in w.step((0.0,) * 5):
            seg.add(*q)
    w.set_head("continuous", 0.0, 0.0, p.head_step_rad)
    n_rev = round(2 * math.pi / p.head_step_rad)
    t0 = w.t_s
    fixes = []
    for _ in range(revs * n_rev + 30):        # 30 more pings close the last crossing
        for q in w.step((0.0,) * 5):
            s = seg.add(*q)
            if s is not None and classify(s, p.n_cyl_min, p.n_max, p.front_margin_m,
                                          p.centre_margin_m) == "cylinder":
                T, R, b, psi = segment_centre(s, p.bearing_from_edges)
                X, Y = vehicle_position(R, b, psi, p.x_s_m, p.y_s_m, p.r_cyl_m)
                fixes.append((T, math.hypot(X - pose[0], Y - pose[1])))
    return fixes, t0, n_rev * 0.1


def sweep_stats(scenario, seed):
    p = TacticalParams()
    detected = false = total = 0
    errors = []
    for pose in TABLE1:
        fixes, t0, t_rev = continuous_sweeps(scenario, pose, seed, REVS_PER_POSE, p)
        hit = [0] * REVS_PER_POSE
        for T, e in fixes:
            if e > FALSE_FIX_M:
                false += 1
                continue
            k = int((T - t0) // t_rev)
            if k < REVS_PER_POSE:
                hit[k] += 1
            errors.append(e)
        detected += sum(1 for h in hit if h)
        total += len(fixes)
    return detected / (len(TABLE1) * REVS_PER_POSE), false, total, errors


def test_clean_tank_every_sweep_finds_the_cylinder_and_no_false_fix():
    rate, false, total, errors = sweep_stats("paper_tank", seed=3)
    med = statistics.median(errors)
    print(f"\npaper_tank, 100 continuous sweeps: detection {rate:.2f}, false fixes {false}/{total}, "
          f"median error {100 * med:.2f} cm, max {100 * max(errors):.2f} cm")
    # measured (seed 3): detection 0.99, no false fix, median 1.8 cm. The
    # clean tank still has 2 % drop-outs and 0.5 % false ranges: the one miss
    # is a false range among the cylinder's ~6 pixels.
    assert rate >= 0.98
    assert false == 0
    assert med < 0.03


def test_perfect_sonar_every_sweep_finds_the_cylinder():
    rate, false, total, errors = sweep_stats("lag_off", seed=3)
    print(f"\nlag_off (perfect sonar), 100 continuous sweeps: detection {rate:.2f}, "
          f"false fixes {false}/{total}, median error {100 * statistics.median(errors):.2f} cm")
    assert rate == 1.0
    assert false == 0 and total == 100


def test_noisy_sonar_rates():
    rate, false, total, errors = sweep_stats("noisy_sonar", seed=3)
    ff = false / total
    print(f"\nnoisy_sonar, 100 continuous sweeps: detection {rate:.2f}, false-fix rate {ff:.3f} "
          f"({false}/{total}), median error {100 * statistics.median(errors):.2f} cm")
    # measured (seed 3): detection 0.75, false-fix rate 0.038 (3/78)
    assert 0.55 <= rate <= 0.95
    assert ff <= 0.12


def run_navigator(scenario, pose, seed, n_ticks, volts=(0.0,) * 5, action="hold"):
    """Lockstep loop: World pings -> on_sonar; truth-based estimate ->
    on_estimate -> head command. Returns (nav, [(T, fix error m)], events)."""
    w = world_at(scenario, pose, seed)
    nav = TacticalNavigator(TacticalParams())
    nav.on_directive({"action": action, "X_com": pose[0], "Y_com": pose[1], "psi_com": pose[2],
                      "depth_com": 0.4, "wake_at": -1.0})
    pings, hist, errs, events = [], {}, [], []
    for k in range(n_ticks):
        tr = w.truth()
        hist[k] = (tr["X"], tr["Y"])
        m = nav.on_sonar({"tick": k, "t": tr["t"], "ping_t": [q[0] for q in pings],
                          "ping_bearing": [q[1] for q in pings], "ping_range": [q[2] for q in pings],
                          "ping_psi": [q[3] for q in pings]})
        if m["fix"]:
            # truth at T, interpolated between ticks (T is a ping time or the
            # midpoint of two)
            f = m["fix_t"] * 10.0
            k0 = int(math.floor(f + 1e-9))
            a, b = hist[k0], hist.get(k0 + 1, hist[k0])
            x = a[0] + (f - k0) * (b[0] - a[0])
            y = a[1] + (f - k0) * (b[1] - a[1])
            errs.append((m["fix_t"], math.hypot(m["fix_X"] - x, m["fix_Y"] - y)))
        cmd, ev = nav.on_estimate({"t": tr["t"], "X_hat": tr["X"], "Y_hat": tr["Y"], "u_hat": tr["u"],
                                   "v_hat": tr["v"], "psi": tr["psi"], "r": tr["r"],
                                   "depth": tr["depth"], "fixes": 0, "fault": ""})
        events += ev
        w.set_head(cmd["mode"], cmd["center"], cmd["width"], cmd["step"])
        pings = w.step(volts)
    return nav, errs, events


def test_fix_accuracy_in_the_sector_sweep_clean_tank():
    errs = []
    for pose in TABLE1:
        nav, e, _ = run_navigator("paper_tank", pose, 1, 400)
        assert nav.counters["fixes"] >= 5
        errs += [x for _, x in e]
    med = statistics.median(errs)
    print(f"\npaper_tank sector sweep at the Table 1 poses: {len(errs)} fixes, median error "
          f"{100 * med:.2f} cm, max {100 * max(errs):.2f} cm")
    assert med < 0.03
    assert max(errs) < FALSE_FIX_M


@pytest.mark.parametrize("volts,pose", [
    ((0.0, 0.0, 6.0, -6.0, 0.0), (2.13, -2.13, 0.0)),     # turning in place, > one full turn
    ((2.0, 2.0, 6.0, -4.0, 0.0), (-1.5, -2.0, 0.0)),      # moving and turning
])
def test_sector_sweep_tracks_a_moving_vehicle(volts, pose):
    nav, errs, events = run_navigator("paper_tank", pose, 1, 900, volts=volts)
    fix_t = [e["t"] for e in events if e["kind"] == "fix"]
    gaps = [b - a for a, b in zip(fix_t, fix_t[1:])]
    print(f"\nmoving {volts}: {len(fix_t)} fixes, largest gap {max(gaps):.1f} s, "
          f"median error {100 * statistics.median(x for _, x in errs):.2f} cm")
    assert "target_lost" not in [e["kind"] for e in events]
    assert len(fix_t) >= 10
    assert max(gaps) < 12.0            # the paper: "up to 10 seconds between target detections"
    assert statistics.median(x for _, x in errs) < 0.04
    assert max(x for _, x in errs) < FALSE_FIX_M


def test_invalid_pings_from_a_real_scan_do_not_break_detection():
    w = world_at("paper_tank", TABLE1[0], 2)
    nav = TacticalNavigator(TacticalParams())
    nav.on_directive({"action": "sweep", "X_com": 0.0, "Y_com": 0.0, "psi_com": 0.0,
                      "depth_com": 0.4, "wake_at": -1.0})
    pings, found, k = [], [], 0
    for k in range(500):
        if k % 7 == 3 and pings:   # corrupt one tick in seven, skipped by the navigator
            t, b, r, psi = pings[0]
            pings = [(t, b, float("nan"), psi), (t, 4.0, r, psi)] + pings
        m = nav.on_sonar({"tick": k, "t": w.t_s, "ping_t": [q[0] for q in pings],
                          "ping_bearing": [q[1] for q in pings],
                          "ping_range": [q[2] for q in pings], "ping_psi": [q[3] for q in pings]})
        tr = w.truth()
        cmd, ev = nav.on_estimate({"t": tr["t"], "X_hat": tr["X"], "Y_hat": tr["Y"], "u_hat": 0.0,
                                   "v_hat": 0.0, "psi": tr["psi"], "r": 0.0, "depth": 0.4,
                                   "fixes": 0, "fault": ""})
        found += [e for e in ev if e["kind"] == "target_found"]
        w.set_head(cmd["mode"], cmd["center"], cmd["width"], cmd["step"])
        pings = w.step((0.0,) * 5)
    inv = nav.counters["invalid_pings"]
    assert inv["not_finite"] == inv["bearing_out_of_range"] >= 60
    assert len(found) == 1
    assert math.hypot(found[0]["X_v"] - TABLE1[0][0], found[0]["Y_v"] - TABLE1[0][1]) < 0.1
