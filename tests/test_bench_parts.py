"""The benchmarks' machinery (no speed is asserted: speed is for ``make bench``).

`engine.bench.levels_timed` must time the levels' calls without changing
what they do, put every class back afterwards, and count each call once;
``tools.bench`` must refuse a part it does not know.
"""

from __future__ import annotations

import math

import pytest

from engine import bench as ebench
from execution.level import ExecutionLevel
from sim.world import World
from tactical.navigator import TacticalNavigator


def test_levels_timed_wraps_and_restores_every_call():
    before = {(cls, n): cls.__dict__[n] for cls, names in ebench.LEVEL_CALLS.values() for n in names}
    assert {cls for cls, _ in ebench.LEVEL_CALLS.values()} == {World, ExecutionLevel, TacticalNavigator}
    with ebench.levels_timed() as acc:
        assert set(acc) == {"world", "execution", "tactical"}
        for (cls, n), fn in before.items():
            assert cls.__dict__[n] is not fn
    for (cls, n), fn in before.items():
        assert cls.__dict__[n] is fn


def test_split_ticks_parts_add_up_and_the_run_is_the_same(tmp_path):
    # the same ticks with and without the timing give the same telemetry bytes
    def run(timed: bool) -> bytes:
        d = tmp_path / ("timed" if timed else "plain")
        d.mkdir()
        eng, _ack = ebench.make_engine(str(d))
        try:
            if timed:
                with ebench.levels_timed() as acc:
                    for _ in range(150):
                        eng.sim.svc.poll(0)
                        eng.sim.step()
                assert all(v > 0.0 for v in acc.values()), acc
            else:
                for _ in range(150):
                    eng.sim.svc.poll(0)
                    eng.sim.step()
        finally:
            eng.close()
        return (d / "telemetry.csv").read_bytes()
    assert run(True) == run(False)
    out = ebench.split_ticks(60, warmup=20)
    assert set(out) == {"tick_us", "compute_us", "rest_us", "world_us", "execution_us", "tactical_us"}
    assert all(math.isfinite(v) and v > 0.0 for k, v in out.items() if k != "rest_us")
    # medians of parts need not add up exactly, but the compute is within the tick
    assert out["compute_us"] <= out["tick_us"]


def test_bench_refuses_an_unknown_part(capsys):
    from tools import bench
    assert bench.main(["ticks", "nonsense"]) == 2
    assert "nonsense" in capsys.readouterr().err


def test_spread_check_and_replay_compute_by_hand():
    from tools import bench
    assert bench._spread_check([100.0, 104.0], [103.0, 120.0]) == "within spread"
    assert bench._spread_check([100.0, 101.0], [101.0, 102.0]) == "within spread"   # touching ranges
    out = bench._spread_check([78.0, 86.0], [101.0, 103.0])
    assert out.startswith("outside spread") and "78.0-86.0" in out and "101.0-103.0" in out
    # the sum of the levels' medians (2 + 10 us), and the median of the per-tick sums;
    # a tick that only one level has counts that level alone
    reps = {"a": {"ticks": [0, 1, 2], "tick_s": [1e-6, 2e-6, 4e-6], "median_us": 2.0},
            "b": {"ticks": [0, 1, 2, 3], "tick_s": [10e-6, 10e-6, 10e-6, 3e-6], "median_us": 10.0}}
    total, pertick = bench._replay_compute(reps)
    assert total == 12.0
    assert abs(pertick - 11.5) < 1e-9          # per-tick sums 11, 12, 14, 3: median 11.5


def test_round_ratios_and_rtts_by_hand():
    # the goal ratios of the tick bench, round by round: each run over the mean
    # of the replays right before and right after it, then the median of the rounds
    import statistics
    from tools import bench
    before, after = [20.0, 30.0, 18.0], [22.0, 34.0, 18.0]
    assert bench.bracketed(before, after) == [21.0, 32.0, 18.0]
    ticks = [31.5, 40.0, 36.0]
    ratios = bench.round_ratios(ticks, before, after)
    assert ratios == pytest.approx([1.5, 1.25, 2.0])             # 31.5/21, 40/32, 36/18
    assert statistics.median(ratios) == pytest.approx(1.5)
    # one slow replay (the second round's) or one slow run (the third's) moves
    # its own round alone: the median is the first round's
    assert statistics.median(bench.round_ratios([31.5, 31.5, 63.0], [20.0, 40.0, 21.0],
                                                [22.0, 22.0, 21.0])) == pytest.approx(1.5)
    # against the old estimator, the median tick over the median of other replays
    assert 36.0 / statistics.median([30.0, 20.0, 18.0]) == pytest.approx(1.8)
    # (S - C) / r with each round's own round trip: (140-20)/40, (130-10)/30, (200-20)/60
    rtts = bench.round_rtts([140.0, 130.0, 200.0], [19.0, 12.0, 20.0], [21.0, 8.0, 20.0], [40.0, 30.0, 60.0])
    assert rtts == pytest.approx([3.0, 4.0, 3.0])
    assert statistics.median(rtts) == pytest.approx(3.0)
    with pytest.raises(ValueError):                                # a round without its second replay
        bench.round_ratios([30.0, 31.0], [20.0, 20.0], [20.0])
    with pytest.raises(ValueError):
        bench.round_rtts([140.0], [20.0], [20.0], [])
    assert bench.BRACKET_ORDER == ("services", "inproc")


def test_bench_ticks_brackets_each_goal_run_by_hand(tmp_path, monkeypatch):
    # bench_ticks with every run and replay faked (no process, no timing): the
    # rounds run C, services, C, inproc, C on one placement, and the goal keys
    # are the medians of the rounds' figures against the replays around each run
    import contextlib
    import statistics
    import engine.bench
    import execution.bench
    import run.placement
    import sim.bench
    import tactical.bench
    from tools import bench
    C = [[20.0, 22.0, 24.0], [30.0, 40.0, 20.0], [21.0, 21.0, 21.0]]   # per round: C0, C1, C2
    S = [140.0, 150.0, 160.0]                                          # services median ticks
    R = [40.0, 50.0, 46.5]                                             # their in-run round trips
    I = [34.5, 45.0, 63.0]                                             # in-process median ticks
    log, left = [], {"C": [c for rnd in C for c in rnd], "S": list(S), "R": list(R), "I": list(I)}

    def replay_levels(cpus=None, alone=True, together=True):
        log.append(("C", tuple(cpus)) if together else ("apart", tuple(cpus)))
        lv = lambda us: {"ticks": [0, 1], "tick_s": [us * 1e-6] * 2, "median_us": us, "calls": 2}
        reps = {}
        if together:
            c = left["C"].pop(0)
            reps = {"world": lv(c / 2), "execution": lv(c / 4), "tactical": lv(c / 4)}
        return reps, ({k: lv(1.0) for k in bench.REPLAY_KEYS} if alone else {})

    def tick_run(engine_, cpus, run_dir, split=None, record=None, transport="auto", pin="all", rtt=None,
                 info=None):
        kind = "split" if split is not None else ("services_tcp" if transport == "tcp" else engine_)
        log.append((kind, tuple(cpus)))
        if info is not None:
            info.update(loop_s=0.1, ticks=1000, ring=True, cpu_us_per_tick={"world": {"main": 1.0}})
        if split is not None:
            return [(30e-6, 5e-6, 10e-6, 5e-6)] * 200
        if rtt is not None:
            r = left["R"].pop(0)
            rtt["before"], rtt["after"] = [r - 1.0, r], [r, r + 1.0]
        us = {"services": left["S"].pop(0) if kind == "services" else 0.0, "services_tcp": 300.0,
              "inproc": left["I"].pop(0) if kind == "inproc" else 0.0}[kind]
        return [us * 1e-6] * 200

    cpus = iter(range(100))

    @contextlib.contextmanager
    def place(option):
        yield type("P", (), {"cpus": {next(cpus)}})()
    monkeypatch.setattr(bench, "BENCH_DIR", str(tmp_path))
    monkeypatch.setattr(bench, "record_five_pose", lambda: "unused")
    monkeypatch.setattr(bench, "replay_levels", replay_levels)
    monkeypatch.setattr(bench, "_tick_run", tick_run)
    monkeypatch.setattr(run.placement, "place", place)
    for mod, name in ((sim.bench, "bench_tick"), (execution.bench, "bench_tick"),
                      (tactical.bench, "bench_ping"), (engine.bench, "bench_tick")):
        monkeypatch.setattr(mod, name, lambda n: 1.0)
    results = {}
    bench.bench_ticks(results)
    kinds = [k for k, _ in log]
    assert kinds == ["apart", "C", "services", "C", "inproc", "C", "services_tcp", "split"] * 3
    # the five steps of a bracket share one placement (one CPU)
    for rnd in range(3):
        bracket = log[8 * rnd + 1: 8 * rnd + 6]
        assert len({c for _, c in bracket}) == 1, bracket
    # by hand: I/C per round 34.5/23, 45/30, 63/21 = 1.5, 1.5, 3.0;
    # (S - C)/r per round (140-21)/40, (150-35)/50, (160-21)/46.5 = 2.975, 2.3, 2.989...
    assert results["tick_ratio_inproc_compute"] == pytest.approx(1.5)
    assert results["tick_ratio_inproc_compute_rounds"] == "1.500 1.500 3.000"
    assert results["compute_us_per_tick_around_inproc"] == pytest.approx(23.0)     # of 23, 30, 21
    assert results["tick_rtts_services_in_run"] == pytest.approx(2.975)
    assert results["tick_rtts_services_in_run_rounds"] == "2.975 2.300 2.989"
    assert results["compute_us_per_tick_around_services"] == pytest.approx(21.0)   # of 21, 35, 21
    # the old estimators: medians over the rounds, C the rounds' first replays (20, 30, 21)
    assert results["compute_us_per_tick"] == pytest.approx(21.0)
    assert results["tick_us_inproc"] == pytest.approx(45.0)
    assert results["tick_ratio_inproc_compute_medians"] == pytest.approx(45.0 / 21.0)
    r_run = statistics.median([39.0, 40.0, 40.0, 41.0, 49.0, 50.0, 50.0, 51.0, 45.5, 46.5, 46.5, 47.5])
    assert results["bridge_rtt_us_in_run"] == pytest.approx(r_run)
    assert results["tick_rtts_services_in_run_medians"] == pytest.approx((150.0 - 21.0) / r_run)
    assert results["compute_us_per_tick_bracket_range"] == "20.0-40.0"
    assert results["tick_bracket_rounds"] == ("20.0 140.0 22.0 34.5 24.0 / 30.0 150.0 40.0 45.0 20.0 / "
                                              "21.0 160.0 21.0 63.0 21.0")
    assert results["ticks_bench_wall_s"] >= results["ticks_bench_bracket_replays_s"] >= 0.0


@pytest.mark.process
def test_tick_run_as_make_mission_runs_it(tmp_path, monkeypatch):
    # the services tick run binds the run folder's Unix sockets, pins every
    # thread of the world's process (the ZeroMQ I/O threads too) on the run's
    # CPU, and measures round trips on the run's own sockets before and after
    import os
    from tools import bench
    monkeypatch.setattr(bench, "RUN_RTT_N", 50)
    cpu = max(os.sched_getaffinity(0))
    rtt, info = {}, {}
    before = os.sched_getaffinity(0)
    samples = bench._tick_run("services", {cpu}, str(tmp_path / "run"), rtt=rtt, info=info)
    assert os.sched_getaffinity(0) == before               # put back
    assert len(samples) == info["ticks"] > 100
    assert {"ZMQbg/IO/0", "ZMQbg/Reaper"} <= set(info["threads"])
    assert set(info["threads"].values()) == {str(cpu)}, info["threads"]
    assert len(rtt["before"]) == len(rtt["after"]) == 2 * 50
    assert all(0.0 < x < 5e6 for x in rtt["before"] + rtt["after"])
    assert 0.0 < info["loop_s"] < 600.0
    per_tick = info["cpu_us_per_tick"]
    assert set(per_tick) == {"world", "execution", "tactical"}
    assert all(c["main"] > 0.0 and any(t.startswith("ZMQbg") for t in c) for c in per_tick.values()), per_tick
    assert not list((tmp_path / "run").glob("*.sock"))      # removed as run.supervisor.stop does
    with pytest.raises(ValueError, match="transport"):
        bench._tick_run("services", {cpu}, str(tmp_path / "bad"), transport="udp")
