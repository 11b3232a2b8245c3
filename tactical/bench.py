"""Micro-benchmark of the tactical level per ping.

``bench_ping(n)`` returns the median wall time, in microseconds, of
:meth:`TacticalNavigator.on_sonar` on a one-ping ``sonar`` message (pass
detection by the sonar manager, Figure 3 segmentation, the Figure 4 test
and, when a cylinder closes, the eq 19-20 fix), over n pings of a sector
sweep about the cylinder from Table 1 pose 1 (a hot loop: key
``ping_us_tactical_hot`` of ``make bench``). `replay_level` builds the
navigator for a replay of a real run's calls (`engine.replay`; key
``ping_us_tactical``, goal < 50 us). The pings are ray-cast here against the
paper's tank with the world's own ray caster (``sim.sonar.ray_range``).
Run ``python -m tactical.bench`` for a JSON line.
"""

from __future__ import annotations

import json
import math
import statistics
import time

from tactical.navigator import TacticalNavigator
from tactical.params import TacticalParams
from sim.sonar import ray_range as _sim_ray_range
from common.angles import wrap_pi
from tactical.relpos import scan_direction

__all__ = ["REPLAY_TIMED", "bench_ping", "main", "replay_level"]

#: The tactical navigator's calls a replay times (`engine.replay`), as
#: `engine.bench.LEVEL_CALLS` has them: a tick's ``on_sonar`` and ``on_estimate``.
REPLAY_TIMED = ("on_sonar", "on_estimate")


def _take_records(nav: TacticalNavigator, method: str) -> None:
    """What the service does after ``on_estimate``: it takes the navigator's
    loss and plan records (to write them to files)."""
    if method == "on_estimate" and (nav.losses or nav.plans):
        nav.losses, nav.plans = [], []


def replay_level(meta: dict):
    """The tactical navigator of a recorded run for `engine.replay`, built as
    `tactical.service.TacticalService` builds it (default parameters, a log
    function; here the log lines go to the null device); returns
    (navigator, `REPLAY_TIMED`, the service's record taking)."""
    import os
    sink = open(os.devnull, "w", encoding="utf-8")  # noqa: SIM115 - lives as long as the process
    nav = TacticalNavigator(None, log=lambda text: print(f"[tactical] {text}", file=sink, flush=True))
    return nav, REPLAY_TIMED, _take_records

#: Tank walls (X_min, X_max, Y_min, Y_max) in the nav frame, m (docs/MODEL.md section 8).
BENCH_WALLS_M = (-3.04, 2.96, -3.0, 3.0)
#: Vehicle pose of the benchmark (Table 1 pose 1): X m, Y m, psi rad.
BENCH_POSE = (2.13, -2.13, 0.0)


def ray_range(px_m: float, py_m: float, theta_rad: float, r_cyl_m: float) -> float:
    """Range from (px, py) along nav direction theta to the cylinder or a wall of the bench tank, m."""
    return _sim_ray_range(px_m, py_m, theta_rad, BENCH_WALLS_M, r_cyl_m)


def _sector_pings(n: int, p: TacticalParams) -> list:
    X, Y, psi = BENCH_POSE
    cx = X + p.x_s_m * math.cos(psi) - p.y_s_m * math.sin(psi)
    cy = Y + p.x_s_m * math.sin(psi) + p.y_s_m * math.cos(psi)
    centre = scan_direction(X, Y, psi, p.x_s_m, p.y_s_m)
    half = 0.5 * p.psi_sw_rad
    b, d = centre - half, 1.0
    out = []
    for j in range(n):
        out.append((0.1 * j, wrap_pi(b), ray_range(cx, cy, psi + b, p.r_cyl_m), psi))
        b += d * p.head_step_rad
        if b >= centre + half:
            b, d = centre + half, -1.0
        elif b <= centre - half:
            b, d = centre - half, 1.0
    return out


def bench_ping(n: int = 3000, params: TacticalParams | None = None) -> float:
    """Median time of ``on_sonar`` on a one-ping message, us.

    Parameters
    ----------
    n : int
        Pings timed (>= 1).
    params : TacticalParams, optional

    Returns
    -------
    float
        Median microseconds per ping.
    """
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ValueError(f"n: must be an int >= 1, got {n!r}")
    p = params or TacticalParams()
    nav = TacticalNavigator(p)
    nav.on_directive({"action": "hold", "X_com": 2.13, "Y_com": -2.13, "psi_com": 0.0,
                      "depth_com": 0.4, "wake_at": -1.0})
    X, Y, psi = BENCH_POSE
    est = {"t": 0.0, "X_hat": X, "Y_hat": Y, "u_hat": 0.0, "v_hat": 0.0, "psi": psi, "r": 0.0,
           "depth": 0.4, "fixes": 0, "fault": ""}
    nav.on_estimate(est)
    # initialise the filter at the fixed bearing, then let the manager switch
    r0 = ray_range(X + p.x_s_m, Y, psi + p.init_bearing_rad, p.r_cyl_m)
    for j in range(p.n_init):
        nav.on_sonar({"t": 0.1 * j, "ping_t": [0.1 * j], "ping_bearing": [p.init_bearing_rad],
                      "ping_range": [r0], "ping_psi": [psi]})
    nav.on_estimate(est)
    t_off = 0.1 * p.n_init
    times = []
    perf = time.perf_counter_ns
    msg = {"t": 0.0, "ping_t": [0.0], "ping_bearing": [0.0], "ping_range": [0.0], "ping_psi": [0.0]}
    for (t, b, r, ps) in _sector_pings(n, p):
        t += t_off
        msg["t"] = t
        msg["ping_t"][0] = t
        msg["ping_bearing"][0] = b
        msg["ping_range"][0] = r
        msg["ping_psi"][0] = ps
        t0 = perf()
        nav.on_sonar(msg)
        times.append(perf() - t0)
        est["t"] = t
        nav.on_estimate(est)
    if nav.counters["fixes"] == 0:
        raise RuntimeError("bench_ping: the benchmark sweep made no fix (the pipeline is broken)")
    return statistics.median(times) / 1000.0


def main() -> None:
    """Print ``{"ping_us_tactical_hot": ...}`` (the hot loop) as one JSON line."""
    print(json.dumps({"ping_us_tactical_hot": round(bench_ping(3000), 2)}))


if __name__ == "__main__":
    main()
