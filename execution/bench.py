"""Micro-benchmark of one execution tick (predictor + controller).

``bench_tick(n)`` returns the median wall time of ``on_sensors`` in
microseconds over n ticks of a hold manoeuvre (a hot loop: key
``tick_us_execution_hot`` of ``make bench``); `replay_level` builds the level
for a replay of a real run's calls (`engine.replay`; key ``tick_us_execution``).
Run ``python -m execution.bench`` for a JSON line.
"""

from __future__ import annotations

import json
import math
import statistics
import time

from execution.level import ExecutionLevel
from execution.params import load_params

__all__ = ["REPLAY_TIMED", "bench_tick", "main", "replay_level"]

#: The execution level's calls a replay times (`engine.replay`), as
#: `engine.bench.LEVEL_CALLS` has them.
REPLAY_TIMED = ("on_sensors", "on_nav", "estimate")


def replay_level(meta: dict):
    """The execution level of a recorded lockstep run for `engine.replay`,
    built by the service's own `execution.service.make_level` (its
    ``fixes.csv`` in a temporary folder, written as in the run); returns
    (level, `REPLAY_TIMED`, None). ``meta`` is not used: the run's level has
    the default parameters."""
    import atexit
    import shutil
    import tempfile
    from execution.service import make_level
    d = tempfile.mkdtemp(prefix="execution-replay-")
    level, fixes = make_level(d, "lockstep")

    def done():
        fixes.close()
        shutil.rmtree(d, ignore_errors=True)
    atexit.register(done)
    return level, REPLAY_TIMED, None


def bench_tick(n=2000, params=None):
    """Median time of one ``on_sensors`` call, us.

    Parameters
    ----------
    n : int
        Ticks timed (>= 1).
    params : ExecutionParams, optional

    Returns
    -------
    float
        Median microseconds per tick.
    """
    if n < 1:
        raise ValueError(f"n: must be >= 1, got {n!r}")
    p = params or load_params()
    lvl = ExecutionLevel(p)
    dt = p.control.dt_s
    nav = {"t": 0.0, "mode": "hold", "X_com": 2.13, "Y_com": 0.0,
           "psi_com": 0.5236, "depth_com": 0.4, "fix": True,
           "fix_t": 0.0, "fix_X": 1.0, "fix_Y": -0.5, "fix_var": 1e-3}
    lvl.on_nav(nav)
    nav["fix"] = False
    times = []
    perf = time.perf_counter_ns
    for k in range(1, n + 1):
        t = k * dt
        msg = {"t": t, "psi": 0.3 * math.sin(0.05 * t),
               "r": 0.015 * math.cos(0.05 * t),
               "depth": 0.4 * (1.0 - math.exp(-0.1 * t)), "tick": k}
        nav["t"] = t
        lvl.on_nav(nav)          # the tactical level's nav (not timed)
        t0 = perf()
        out = lvl.on_sensors(msg)
        times.append(perf() - t0)
        if out["fault"]:
            raise RuntimeError(f"bench tick faulted: {out['fault']}")
    return statistics.median(times) / 1000.0


def main():
    print(json.dumps({"tick_us_execution_hot": round(bench_tick(), 2)}))


if __name__ == "__main__":
    main()
