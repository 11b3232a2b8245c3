"""Benchmark of the in-process engine's whole tick, without the strategic level.

``bench_tick(n)`` runs `n` lockstep ticks of `engine.inproc.Engine` (world,
tactical and execution levels, their logs and the in-process bridge) in a
hot loop and returns the median microseconds of one tick. The
strategic level's part is played in-process by `_Acknowledger`: every event
is answered at once with an ``idle`` directive through the same queue a
socket request would take, so the held ticks are released as the real
strategic level releases them, without its decision time. The vehicle
holds the paper's first pose (a ``hold`` directive), so the sonar sector,
segmentation, fixes and the navs at the tactical level's period all run.

``make bench`` reports it as ``tick_us_inproc_alone``; ``python -m
engine.bench`` prints it, ``--profile`` prints where the time goes
(cProfile on the thread's CPU clock).
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time

from bridge.service import Pending

__all__ = ["bench_tick", "make_engine"]

#: The directive the benchmark holds: pose 1 of Table 1 at the mission depth.
HOLD = {"action": "hold", "X_com": 2.13, "Y_com": -2.13, "psi_com": 0.0, "depth_com": 0.4,
        "wake_at": -1.0, "phase": "bench",
        "sigma_o_x": 0.08, "sigma_o_y": 0.08, "sigma_o_psi": 0.1, "w_e": 1.0, "w_edot": 1.0}


class _Acknowledger:
    """Answers every event at once with an ``idle`` directive (queued, as a
    directive from the socket would be handled)."""

    def __init__(self, eng):
        self.eng = eng
        self.seq = 0
        self.events = 0

    def send(self, fields: dict) -> None:
        self.seq += 1
        msg = {"type": "directive", "seq": self.seq, **fields}
        svc = self.eng.tactical.svc
        self.eng.group.queue.append((svc, msg, Pending(None, self.seq, "directive", 0.0, local=self.on_event)))

    def on_event(self, ev: dict) -> None:
        self.events += 1
        self.send({**HOLD, "action": "idle"})


def make_engine(run_dir: str, scenario: str = "paper_tank", seed: int = 1):
    """An `Engine` of ``scenario`` in ``run_dir`` started in lockstep, with the
    acknowledger's first directive queued; returns (engine, acknowledger)."""
    from engine.inproc import Engine
    from sim.scenario import load_scenario
    from sim.world import World
    sc = load_scenario(scenario, {"run.max_sim_time_s": 1e6})
    eng = Engine(World(sc, seed), run_dir)
    eng.sim.on_start({"mode": "lockstep", "warp": 1.0, "max_sim_time_s": 1e6}, None)
    ack = _Acknowledger(eng)
    ack.send(HOLD)
    return eng, ack


def bench_tick(n_ticks: int = 3000, warmup: int = 300) -> float:
    """Median wall microseconds of one in-process tick over ``n_ticks`` ticks,
    after ``warmup`` ticks (the dive towards the first pose). Each tick is
    timed alone: on a busy machine a batch's mean would count the time the
    process was preempted, the median of single ticks does not."""
    if n_ticks < 1:
        raise ValueError(f"n_ticks must be >= 1, got {n_ticks}")
    with tempfile.TemporaryDirectory(prefix="engine-bench-") as d:
        eng, _ack = make_engine(d)
        try:
            step, poll, perf = eng.sim.step, eng.sim.svc.poll, time.perf_counter
            for _ in range(warmup):
                poll(0)
                step()
            per = []
            for _ in range(n_ticks):
                t0 = perf()
                poll(0)                  # as SimService.run does before every tick
                step()
                per.append(perf() - t0)
        finally:
            eng.close()
    return 1e6 * statistics.median(per)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--ticks", type=int, default=3000)
    ap.add_argument("--profile", action="store_true", help="cProfile of the ticks (thread CPU time)")
    args = ap.parse_args(argv)
    if not args.profile:
        print(f"tick_us_inproc_alone {bench_tick(args.ticks):.1f}")
        return
    import cProfile
    import pstats
    with tempfile.TemporaryDirectory(prefix="engine-bench-") as d:
        eng, _ack = make_engine(d)
        for _ in range(300):
            eng.sim.svc.poll(0)
            eng.sim.step()
        pr = cProfile.Profile(time.thread_time_ns, 1e-9)
        pr.enable()
        for _ in range(args.ticks):
            eng.sim.svc.poll(0)
            eng.sim.step()
        pr.disable()
        eng.close()
    st = pstats.Stats(pr)
    st.sort_stats("tottime").print_stats(40)
    print(f"{args.ticks} ticks; per tick: {1e6 * st.total_tt / args.ticks:.1f} us (profiled)")


if __name__ == "__main__":
    main()
