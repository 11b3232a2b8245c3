"""Measure the estimate's error between fixes, to ground the tactical level's
uncertainty model (``TacticalParams.unc_*``).

``python -m tactical.calibrate_uncertainty RUN_DIR [RUN_DIR ...]`` reads each
run folder's ``telemetry.csv`` (the truth X, Y and the execution level's
estimate X_hat, Y_hat, u_hat, v_hat at every tick) and ``fixes.csv`` (each
fix's detection time T and the time the execution level applied it), and
prints, per bin of the time since the last fix and of the distance the
estimate moved since it, the number of ticks and the median, p95 and p99 of
the position error |estimate - truth|; then, for the uncertainty law
``u = unc_fix_m + unc_rate_m_s * t + unc_per_m * d`` (t since the fix's T, d
moved), the share of ticks whose error exceeds u.

Only ticks after the first applied fix count (before it the estimate knows
nothing), and only while the vehicle is under way (depth > 0.2 m). A folder
argument that holds no ``telemetry.csv`` but has subfolders that do (an
envelope's ``runs/``) is searched one level down.
"""

from __future__ import annotations

import argparse
import csv
import math
import os
import sys

from tactical.params import TacticalParams

#: Bin edges of the time since the last fix, s.
SINCE_EDGES_S = (0.0, 2.0, 4.0, 6.0, 8.0, 12.0, 16.0, 20.0, 25.0, 35.0, math.inf)
#: Bin edges of the distance the estimate moved since the last fix, m.
MOVED_EDGES_M = (0.0, 0.25, 0.5, 1.0, 1.5, 2.0, 3.0, 4.0, math.inf)


def _rows(path: str) -> list[dict]:
    with open(path, newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def samples(run_dir: str) -> list[tuple[float, float, float]]:
    """(since_s, moved_m, error_m) for every tick after the first applied fix.

    ``since_s`` is the tick's time minus the detection time T of the newest
    fix applied at or before the tick (what the tactical level's
    ``_last_fix_t`` holds); ``moved_m`` the path length of the estimate
    (``hypot(u_hat, v_hat) dt``) since that fix was applied."""
    tel = _rows(os.path.join(run_dir, "telemetry.csv"))
    fx = _rows(os.path.join(run_dir, "fixes.csv"))
    fixes = sorted((float(r["t_applied"]), float(r["t_detect"])) for r in fx)
    out = []
    k = -1
    moved = 0.0
    t_prev = None
    for r in tel:
        t = float(r["t"])
        while k + 1 < len(fixes) and fixes[k + 1][0] <= t + 1e-9:
            k += 1
            moved = 0.0
            t_prev = t
        if k < 0:
            continue
        if t_prev is not None and t > t_prev:
            moved += math.hypot(float(r["u_hat"]), float(r["v_hat"])) * (t - t_prev)
        t_prev = t
        if float(r["depth"]) < 0.2:
            continue
        err = math.hypot(float(r["X_hat"]) - float(r["X"]), float(r["Y_hat"]) - float(r["Y"]))
        out.append((t - fixes[k][1], moved, err))
    return out


def run_dirs(paths: list[str]) -> list[str]:
    """The run folders among ``paths`` (one level down where needed)."""
    dirs = []
    for p in paths:
        if os.path.isfile(os.path.join(p, "telemetry.csv")):
            dirs.append(p)
            continue
        for name in sorted(os.listdir(p)):
            q = os.path.join(p, name)
            if os.path.isfile(os.path.join(q, "telemetry.csv")) and os.path.isfile(os.path.join(q, "fixes.csv")):
                dirs.append(q)
    return dirs


def quantile(xs: list[float], q: float) -> float:
    """The q-quantile (0..1) of xs by the nearest-rank rule."""
    s = sorted(xs)
    return s[min(len(s) - 1, max(0, math.ceil(q * len(s)) - 1))]


def table(data: list[tuple[float, float, float]], col: int, edges: tuple) -> list[tuple]:
    """Per bin of column ``col`` of the samples: (lo, hi, n, median, p95, p99) of the error."""
    rows = []
    for lo, hi in zip(edges[:-1], edges[1:]):
        e = [s[2] for s in data if lo <= s[col] < hi]
        if e:
            rows.append((lo, hi, len(e), quantile(e, 0.5), quantile(e, 0.95), quantile(e, 0.99)))
    return rows


def exceedance(data: list[tuple[float, float, float]], p: TacticalParams) -> float:
    """Share of the samples whose error exceeds the law's uncertainty."""
    n = sum(1 for since, moved, err in data
            if err > p.unc_fix_m + p.unc_rate_m_s * since + p.unc_per_m * moved)
    return n / len(data) if data else float("nan")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("paths", nargs="+", help="run folders, or folders of run folders")
    ap.add_argument("--unc-fix", type=float, default=None, help="unc_fix_m to check (default: TacticalParams')")
    ap.add_argument("--unc-rate", type=float, default=None, help="unc_rate_m_s to check")
    ap.add_argument("--unc-per-m", type=float, default=None, help="unc_per_m to check")
    a = ap.parse_args(argv)
    dirs = run_dirs(a.paths)
    if not dirs:
        print("no run folder with telemetry.csv and fixes.csv among the paths", file=sys.stderr)
        return 2
    data = [s for d in dirs for s in samples(d)]
    print(f"{len(dirs)} runs, {len(data)} ticks after a first fix")
    for name, col, edges, unit in (("since the fix", 0, SINCE_EDGES_S, "s"), ("moved", 1, MOVED_EDGES_M, "m")):
        print(f"\nerror by {name} ({unit}): n, median / p95 / p99 (cm)")
        for lo, hi, n, med, p95, p99 in table(data, col, edges):
            print(f"  {lo:5.2f} - {hi:5.2f}  {n:7d}  {100 * med:6.1f} / {100 * p95:6.1f} / {100 * p99:6.1f}")
    d = TacticalParams()
    kw = {k: v for k, v in (("unc_fix_m", a.unc_fix), ("unc_rate_m_s", a.unc_rate), ("unc_per_m", a.unc_per_m))
          if v is not None}
    p = TacticalParams(**{**{k: getattr(d, k) for k in ("unc_fix_m", "unc_rate_m_s", "unc_per_m")}, **kw})
    print(f"\nlaw u = {p.unc_fix_m} m + {p.unc_rate_m_s} m/s t + {p.unc_per_m} d: "
          f"{100 * exceedance(data, p):.2f} % of ticks have an error above u")
    return 0


if __name__ == "__main__":
    sys.exit(main())
