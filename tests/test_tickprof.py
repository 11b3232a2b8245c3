"""engine.tickprof: the per-tick accounting of a run's loop (no timed assertion)."""

import csv
import os

import pytest

from engine import tickprof


def _tick(n, wall_us, wait_us=0, events=(), strategic_us=(), gc_n=0, gc_us=0, cpu_us=None, compute_us=0):
    return {"tick": n, "wall_ns": int(wall_us * 1e3), "cpu_ns": int((wall_us if cpu_us is None else cpu_us) * 1e3),
            "gap_ns": 2000, "wait_ns": int(wait_us * 1e3), "events": list(events),
            "strategic_ns": [int(s * 1e3) for s in strategic_us], "gc_n": gc_n, "gc_ns": int(gc_us * 1e3),
            "compute_ns": int(compute_us * 1e3)}


def _res(ticks):
    return {"engine": "inproc", "ticks": ticks, "loop_wall_s": 0.01, "sim_s": 0.5, "rtf": 50.0,
            "load": (0.5, 0.5, 0.5), "gc_freeze": "zygote", "gc_generations": [1, 0, 0],
            "events_between_ticks": [], "strategic_between_ticks_ns": [], "transport": "auto"}


def test_summary_of_hand_made_ticks():
    ticks = [_tick(0, 150_000, wait_us=149_000, events=["started"], strategic_us=[140_000]),   # tick 0
             _tick(1, 120), _tick(2, 130, compute_us=90), _tick(3, 140, gc_n=1, gc_us=30),
             _tick(4, 1500, wait_us=1000, events=["fix"], strategic_us=[900], cpu_us=480),
             _tick(5, 3000, cpu_us=2900),             # a slow tick that waited for nothing
             _tick(6, 1200, wait_us=700, events=["fix", "target_found"], strategic_us=[300, 350])]
    s = tickprof.summarize(_res(ticks))
    assert s["ticks"] == 7
    assert s["tick0_wall_ms"] == pytest.approx(150.0)
    # tick 0 is outside the loop: every figure below counts ticks 1-6
    assert s["steps_wall_s"] == pytest.approx((120 + 130 + 140 + 1500 + 3000 + 1200) * 1e-6)
    assert s["gaps_wall_s"] == pytest.approx(6 * 2e-6)
    assert s["median_tick_us"] == pytest.approx((140 + 1200) / 2)
    assert s["held_ticks"] == 2
    assert s["held_wall_s"] == pytest.approx(2700e-6)
    assert s["held_wait_s"] == pytest.approx(1700e-6)
    assert s["held_cpu_s"] == pytest.approx((480 + 1200) * 1e-6)
    assert s["not_held_wall_s"] == pytest.approx((120 + 130 + 140 + 3000) * 1e-6)
    assert s["median_tick_us_not_held"] == pytest.approx((130 + 140) / 2)
    assert s["events_by_kind"] == {"fix": 2, "target_found": 1}
    assert s["strategic_n"] == 3 and s["strategic_median_us"] == pytest.approx(350)
    assert s["strategic_max_us"] == pytest.approx(900)
    assert s["strategic_sum_s"] == pytest.approx(1550e-6)
    assert s["gc_passes"] == 1 and s["gc_s"] == pytest.approx(30e-6)
    assert s["compute_s"] == pytest.approx(90e-6)
    assert s["slow_not_held"][0] == (5, 3000, 2900)
    # the histogram: every tick in exactly one bin, bins in order, the wall summed per bin
    hist = s["hist"]
    assert sum(h["ticks"] for h in hist) == 6
    assert sum(h["wall_ms"] for h in hist) == pytest.approx(s["steps_wall_s"] * 1e3)
    by_edge = {(h["from_us"], h["to_us"]): h for h in hist}
    assert by_edge[(100, 125)]["ticks"] == 1 and by_edge[(125, 150)]["ticks"] == 2
    assert by_edge[(1000, 2000)]["ticks"] == 2 and by_edge[(1000, 2000)]["held"] == 2
    assert by_edge[(2000, 5000)]["ticks"] == 1 and by_edge[(2000, 5000)]["held"] == 0
    assert hist[-1]["to_us"] is None and hist[0]["from_us"] == 0


def test_unknown_gc_choice_is_refused():
    with pytest.raises(ValueError, match="gc_freeze: one of zygote, setup, none"):
        tickprof.profile_run(gc_freeze="sometimes")


@pytest.mark.process
@pytest.mark.mission
def test_profile_of_a_real_five_pose_run(tmp_path):
    """One in-process five_pose with the real strategic level: every tick
    recorded (as many as telemetry rows), every event handed to the strategic
    level answered by a directive and its tick held, the levels' calls timed
    inside the ticks; the logs the profiled run writes are the run's."""
    run_dir = str(tmp_path / "run")
    res = tickprof.profile_run("inproc", run_dir=run_dir, split=True)
    with open(os.path.join(run_dir, "telemetry.csv"), newline="", encoding="utf-8") as fh:
        rows = sum(1 for _ in csv.reader(fh)) - 1
    assert len(res["ticks"]) == rows > 1000
    s = tickprof.summarize(res)
    n_events = sum(s["events_by_kind"].values())
    assert s["events_by_kind"]["fix"] > 10 and s["events_by_kind"].get("target_found") == 1
    assert s["strategic_n"] == n_events and not res["events_between_ticks"]
    # in lockstep a tick that hands an event waits for the directive: held, and only those
    assert s["held_ticks"] == sum(1 for t in res["ticks"][1:] if t["events"])
    assert all(t["wait_ns"] > 0 for t in res["ticks"][1:] if t["events"])
    assert 0 < s["compute_s"] < s["steps_wall_s"]
    assert res["sim_s"] == pytest.approx(0.1 * rows, abs=0.11)


def test_bad_arguments_are_refused_before_anything_starts():
    with pytest.raises(ValueError, match="engine: one of inproc, services"):
        tickprof.profile_run("threads")
    with pytest.raises(ValueError, match="split: the in-process engine only"):
        tickprof.profile_run("services", split=True)
