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
(cProfile on the thread's CPU clock), ``--split`` how much of each tick the
levels' own calls take (`levels_timed`).

`levels_timed` times the levels' own calls (`LEVEL_CALLS`: the world's
sensors, truth, head and step, the execution level's ``on_sensors``,
``on_nav`` and ``estimate``, the tactical navigator's ``on_sonar`` and ``on_estimate``) inside
whatever runs meanwhile: ``make bench`` uses it on a whole five_pose run of
the engine to split each tick into the levels' compute and the rest (the
services' wrappers, the bridge, the logs), measured on the same ticks
(``compute_in_tick_us``, docs/PERFORMANCE.md section 12).
"""

from __future__ import annotations

import argparse
import contextlib
import statistics
import tempfile
import time

from bridge.service import Pending

__all__ = ["LEVEL_CALLS", "bench_tick", "levels_timed", "make_engine"]

#: The directive the benchmark holds: pose 1 of Table 1 at the mission depth.
HOLD = {"action": "hold", "X_com": 2.13, "Y_com": -2.13, "psi_com": 0.0, "depth_com": 0.4,
        "wake_at": -1.0, "phase": "bench",
        "sigma_o_x": 0.08, "sigma_o_y": 0.08, "sigma_o_psi": 0.1, "w_e": 1.0, "w_edot": 1.0}


def _level_calls() -> dict:
    from execution.level import ExecutionLevel
    from sim.world import World
    from tactical.navigator import TacticalNavigator
    return {"world": (World, ("sensors", "truth", "set_head", "step")),
            "execution": (ExecutionLevel, ("on_sensors", "on_nav", "estimate")),
            "tactical": (TacticalNavigator, ("on_sonar", "on_estimate"))}


#: The levels' own per-tick calls, by level: (class, method names). A call
#: made inside another of the same level (``on_nav`` returns ``estimate()``)
#: is counted once, in the outer one.
LEVEL_CALLS = _level_calls()


@contextlib.contextmanager
def levels_timed():
    """Within the block, every call of `LEVEL_CALLS` adds its wall time to a
    dict ``{level: seconds}``, yielded (the caller reads and clears it, e.g.
    once per tick). Each timed call costs about two `time.perf_counter` calls
    more; the classes are restored on exit."""
    acc = {level: 0.0 for level in LEVEL_CALLS}
    depth = {level: 0 for level in LEVEL_CALLS}
    perf = time.perf_counter
    saved = []

    def timed(level, fn):
        def call(*args, **kwargs):
            if depth[level]:
                return fn(*args, **kwargs)
            depth[level] = 1
            t0 = perf()
            try:
                return fn(*args, **kwargs)
            finally:
                acc[level] += perf() - t0
                depth[level] = 0
        return call

    try:
        for level, (cls, names) in LEVEL_CALLS.items():
            for name in names:
                fn = cls.__dict__[name]
                saved.append((cls, name, fn))
                setattr(cls, name, timed(level, fn))
        yield acc
    finally:
        for cls, name, fn in saved:
            setattr(cls, name, fn)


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


@contextlib.contextmanager
def _warm_engine(n_ticks: int, warmup: int):
    """A `make_engine` engine after ``warmup`` ticks (the dive towards the
    first pose); yields (poll, step, perf counter) for timing single ticks,
    closes it after."""
    if n_ticks < 1:
        raise ValueError(f"n_ticks must be >= 1, got {n_ticks}")
    with tempfile.TemporaryDirectory(prefix="engine-bench-") as d:
        eng, _ack = make_engine(d)
        try:
            step, poll = eng.sim.step, eng.sim.svc.poll
            for _ in range(warmup):
                poll(0)                  # as SimService.run does before every tick
                step()
            yield poll, step, time.perf_counter
        finally:
            eng.close()


def bench_tick(n_ticks: int = 3000, warmup: int = 300) -> float:
    """Median wall microseconds of one in-process tick over ``n_ticks`` ticks,
    after ``warmup`` ticks (the dive towards the first pose). Each tick is
    timed alone: on a busy machine a batch's mean would count the time the
    process was preempted, the median of single ticks does not."""
    with _warm_engine(n_ticks, warmup) as (poll, step, perf):
        per = []
        for _ in range(n_ticks):
            t0 = perf()
            poll(0)
            step()
            per.append(perf() - t0)
    return 1e6 * statistics.median(per)


def split_ticks(n_ticks: int = 3000, warmup: int = 300) -> dict:
    """`bench_tick`'s hot loop with `levels_timed`: medians over single ticks of
    the whole tick (``tick_us``), of the levels' calls in it (``compute_us``,
    and per level) and of the rest (``rest_us``), microseconds."""
    with _warm_engine(n_ticks, warmup) as (poll, step, perf):
        rows = []
        with levels_timed() as acc:
            for _ in range(n_ticks):
                for k in acc:
                    acc[k] = 0.0
                t0 = perf()
                poll(0)
                step()
                rows.append((perf() - t0, *acc.values()))
    med = lambda xs: 1e6 * statistics.median(xs)
    out = {"tick_us": med([r[0] for r in rows]), "compute_us": med([sum(r[1:]) for r in rows]),
           "rest_us": med([r[0] - sum(r[1:]) for r in rows])}
    for i, level in enumerate(LEVEL_CALLS):
        out[f"{level}_us"] = med([r[1 + i] for r in rows])
    return out


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--ticks", type=int, default=3000)
    ap.add_argument("--profile", action="store_true", help="cProfile of the ticks (thread CPU time)")
    ap.add_argument("--split", action="store_true",
                    help="per tick: the levels' own calls against the whole tick (medians)")
    args = ap.parse_args(argv)
    if args.split:
        print(" ".join(f"{k} {v:.1f}" for k, v in split_ticks(args.ticks).items()))
        return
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
