"""Benchmarks of the simulated world.

`bench_tick` is a hot loop of ``sensors`` and ``step`` (``make bench``:
``tick_us_sim_hot``); `replay_level` builds the world for a replay of a real
run's calls (`engine.replay`; ``make bench``: ``tick_us_sim``).

Run ``python -m sim.bench`` for a printout.  Speed is measured here, never in
tests.
"""

from __future__ import annotations

import math
import statistics
import time
from dataclasses import dataclass

from sim.scenario import load_scenario
from sim.world import World

__all__ = ["BenchParams", "REPLAY_TIMED", "bench_tick", "real_time_factor", "replay_level"]

#: The world's calls a replay times (`engine.replay`): those of a tick
#: (`sim.service.SimService.step`), as `engine.bench.LEVEL_CALLS` has them.
REPLAY_TIMED = ("sensors", "truth", "set_head", "step")


@dataclass(frozen=True)
class BenchParams:
    """Benchmark settings."""

    scenario: str = "paper_tank"      #: scenario benchmarked (lag on, one ping per tick)
    seed: int = 1                      #: world seed
    #: ticks timed together, the median over batches reported; 1 (each tick
    #: alone): a batch's mean counts the time the process was preempted, which
    #: on a busy machine is most of it (docs/PERFORMANCE.md section 12)
    batch_ticks: int = 1
    head_step_rad: float = math.radians(1.8)  #: continuous sweep step, rad


def _voltages(k: int) -> tuple[float, float, float, float, float]:
    """A varying command (signs change) so that no branch is favoured."""
    s = math.sin(0.05 * k)
    return (20.0 * s, 18.0 * s, 10.0 * math.cos(0.03 * k), -8.0 * s, 3.0)


def bench_tick(n_ticks: int = 3000, params: BenchParams = BenchParams()) -> float:
    """Median wall-clock microseconds per World.step tick with one ping per tick.

    Parameters
    ----------
    n_ticks : int
        Ticks to time (at least one batch).
    params : BenchParams

    Returns
    -------
    float
        Median over batches of ``params.batch_ticks`` ticks (single ticks by
        default), microseconds per tick.
    """
    if n_ticks < 1:
        raise ValueError(f"n_ticks must be >= 1, got {n_ticks}")
    dt = load_scenario(params.scenario).run.dt_s
    sc = load_scenario(params.scenario, {"run.max_sim_time_s": (n_ticks + 10) * dt})
    w = World(sc, params.seed)
    w.set_head("continuous", 0.0, 0.0, params.head_step_rad)
    batch = max(1, min(params.batch_ticks, n_ticks))
    per_tick = []
    k = 0
    while k < n_ticks:
        m = min(batch, n_ticks - k)
        t0 = time.perf_counter()
        for j in range(k, k + m):
            w.sensors()
            w.step(_voltages(j))
        per_tick.append((time.perf_counter() - t0) / m * 1e6)
        k += m
    return statistics.median(per_tick)


def replay_level(meta: dict):
    """The world of a recorded run for `engine.replay`, built as the world
    service has it: ``World(scenario, seed)`` with the run's ``max_sim_time_s``
    (``meta``: ``scenario``, ``seed``, ``max_sim_time_s``); returns
    (world, `REPLAY_TIMED`, None)."""
    w = World(load_scenario(meta["scenario"]), meta["seed"])
    w.max_sim_time_s = meta["max_sim_time_s"]
    return w, REPLAY_TIMED, None


def real_time_factor(n_ticks: int = 3000, params: BenchParams = BenchParams()) -> float:
    """Simulated seconds per wall second of the world alone (no messaging)."""
    us = bench_tick(n_ticks, params)
    return load_scenario(params.scenario).run.dt_s / (us * 1e-6)


if __name__ == "__main__":
    print(f"tick_us_sim_hot {bench_tick():.1f}")
    print(f"real_time_factor_sim {real_time_factor():.0f}")
