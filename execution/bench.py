"""Micro-benchmark of one execution tick (predictor + controller).

``bench_tick(n)`` returns the median wall time of ``on_sensors`` in
microseconds over n ticks of a hold manoeuvre (key ``tick_us_execution``
for ``make bench``). Run ``python -m execution.bench`` for a JSON line.
"""

from __future__ import annotations

import json
import math
import statistics
import time

from execution.level import ExecutionLevel
from execution.params import load_params

__all__ = ["bench_tick", "main"]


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
    print(json.dumps({"tick_us_execution": round(bench_tick(), 2)}))


if __name__ == "__main__":
    main()
