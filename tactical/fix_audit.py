"""Audit the fixes of finished runs against the truth: how far off each fix
was, along the line of sight (range-wise) and across it (bearing-wise), and
what its cylinder segment looked like.

``python -m tactical.fix_audit RUN_DIR [RUN_DIR ...]`` replays each run
folder's ``sonar.csv`` (every ping: time, body-relative bearing, range)
through the segmentation (Figure 3) and the cylinder test (Figure 4), with
the heading of each ping taken from the truth in ``telemetry.csv``, and
matches each cylinder segment to the fix of ``fixes.csv`` with the same
detection time. For every matched fix it prints one row: the fix's error
against the true position at its detection time T, split into the component
along the true line of sight from the sonar head to the cylinder's centre
(``err_rng``, positive: the fix lies farther from the cylinder than the
truth) and across it (``err_x``); the true head-to-centre distance; the
segment's pixel count ``n`` against the count expected from the true range
(``n_exp``, :func:`tactical.cylinder.count_bounds`'s n_exp); and the kinds of
its pixels, judged against the noise-free range of each beam from the true
head position (:func:`tactical.relpos.beam_first_return`):

- ``drop``: no return (range 0; the segmentation stored ``r_bar``);
- ``false``: a measured range more than ``FALSE_M`` off the noise-free one,
  or a beam that misses the cylinder (a wall pixel glued to the segment);
- ``ok``: the rest.

``edge`` gives the kinds of the first and last pixels. A folder that holds
no ``telemetry.csv`` but has subfolders that do (an envelope's ``runs/``) is
searched one level down. ``--csv PATH`` writes the rows; ``--summary``
prints the table of docs/GUIDANCE.md ("What makes a bad fix").

This is a measuring tool for the developers, not part of a run: it reads
the truth, which the tactical level never sees in a run.
"""

from __future__ import annotations

import argparse
import bisect
import csv
import math
import os
import statistics
import sys

from common.angles import wrap_pi
from tactical.cylinder import apparent_width, classify
from tactical.params import TacticalParams
from tactical.relpos import beam_first_return
from tactical.segmentation import Segmenter
from tactical.sonar_manager import SonarManager

#: A measured range farther than this from the noise-free one is a false range, m.
FALSE_M = 0.20
#: A fix whose error exceeds this is "bad" in the summary, m.
BAD_M = 0.05
#: Columns of a row.
COLUMNS = ("run", "T", "phase", "err_m", "err_rng_m", "err_x_m", "D_m", "n", "n_exp", "n_drop", "n_false",
           "n_absorbed", "edge_first", "edge_last", "step_deg", "R_m2")


def _rows(path: str) -> list[dict]:
    with open(path, newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


class _Truth:
    """The true pose at any time, linear between telemetry rows."""

    def __init__(self, tel: list[dict]) -> None:
        self.t = [float(r["t"]) for r in tel]
        self.rows = [(float(r["X"]), float(r["Y"]), float(r["psi"])) for r in tel]
        self.phase = [r["phase"] for r in tel]

    def at(self, t: float) -> tuple[float, float, float]:
        k = bisect.bisect_left(self.t, t)
        if k <= 0:
            return self.rows[0]
        if k >= len(self.t):
            return self.rows[-1]
        t0, t1 = self.t[k - 1], self.t[k]
        w = (t - t0) / (t1 - t0) if t1 > t0 else 0.0
        a, b = self.rows[k - 1], self.rows[k]
        return (a[0] + w * (b[0] - a[0]), a[1] + w * (b[1] - a[1]), a[2] + w * wrap_pi(b[2] - a[2]))

    def phase_at(self, t: float) -> str:
        k = min(max(bisect.bisect_left(self.t, t), 0), len(self.t) - 1)
        return self.phase[k]


def audit_run(run_dir: str, p: TacticalParams | None = None) -> list[dict]:
    """One row (dict with :data:`COLUMNS`) per fix of ``fixes.csv`` matched
    by its detection time to a replayed cylinder segment."""
    p = p or TacticalParams()
    tel = _rows(os.path.join(run_dir, "telemetry.csv"))
    truth = _Truth(tel)
    fixes = {round(float(r["t_detect"]), 3): r for r in _rows(os.path.join(run_dir, "fixes.csv"))}
    seg = Segmenter.from_params(p)
    man = SonarManager(p)
    out = []
    hb = 0.5 * p.beam_width_rad
    for r in _rows(os.path.join(run_dir, "sonar.csv")):
        t, b, rng = float(r["t"]), float(r["bearing"]), float(r["range"])
        psi = truth.at(t)[2]
        closed = []
        if man.pass_boundary(t, b):
            closed.append(seg.end_pass())
        closed.append(seg.add(t, b, rng, psi))
        for s in closed:
            if s is None or classify(s, p.n_cyl_min, p.n_max, p.front_margin_m, p.centre_margin_m, p,
                                          math.sqrt(p.fix_var_default_m2)) != "cylinder":
                continue
            pings = s.pings
            h = len(pings) // 2
            T = pings[h][0] if len(pings) % 2 else 0.5 * (pings[h - 1][0] + pings[h][0])
            fx = fixes.get(round(T, 3))
            if fx is None:
                continue
            kinds = []
            for (ti, bi, ri, _), meas in zip(pings, s.measured):
                X, Y, ps = truth.at(ti)
                c, sn = math.cos(ps), math.sin(ps)
                hx, hy = X + c * p.x_s_m - sn * p.y_s_m, Y + sn * p.x_s_m + c * p.y_s_m
                rho = beam_first_return(hx, hy, ps + bi, hb, p.r_cyl_m)
                if not meas:
                    kinds.append("drop" if rho is not None else "false")
                elif rho is None or abs(ri - rho) > FALSE_M:
                    kinds.append("false")
                else:
                    kinds.append("ok")
            X, Y, ps = truth.at(T)
            c, sn = math.cos(ps), math.sin(ps)
            hx, hy = X + c * p.x_s_m - sn * p.y_s_m, Y + sn * p.x_s_m + c * p.y_s_m
            D = math.hypot(hx, hy)
            ux, uy = -hx / D, -hy / D            # line of sight, head -> cylinder centre
            ex, ey = float(fx["X_v"]) - X, float(fx["Y_v"]) - Y
            step = abs(wrap_pi(pings[-1][3] + pings[-1][1] - pings[0][3] - pings[0][1])) / max(1, len(pings) - 1)
            out.append({
                "run": os.path.basename(os.path.normpath(run_dir)), "T": T, "phase": truth.phase_at(T),
                "err_m": math.hypot(ex, ey), "err_rng_m": -(ex * ux + ey * uy), "err_x_m": ex * uy - ey * ux,
                "D_m": D, "n": s.n, "n_exp": apparent_width(D, p.r_cyl_m, p.beam_width_rad) / max(step, 1e-6),
                "n_drop": kinds.count("drop"), "n_false": kinds.count("false"), "n_absorbed": s.n_absorbed,
                "edge_first": kinds[0], "edge_last": kinds[-1], "step_deg": math.degrees(step),
                "R_m2": float(fx["R_m2"])})
    return out


def _dirs(args: list[str]) -> list[str]:
    out = []
    for a in args:
        if os.path.exists(os.path.join(a, "telemetry.csv")):
            out.append(a)
        else:
            out.extend(sorted(os.path.join(a, d) for d in os.listdir(a)
                              if os.path.exists(os.path.join(a, d, "telemetry.csv"))))
    return out


def _pc(xs: list[float], q: float) -> float:
    xs = sorted(xs)
    return xs[min(len(xs) - 1, int(q * len(xs)))] if xs else float("nan")


def summary(rows: list[dict]) -> str:
    """A markdown table: per group of fixes (all; by the segment's integrity),
    the count, the share of bad fixes (error > BAD_M) and the p50/p95 of the
    total, range-wise and cross-range errors (cm)."""
    groups = [
        ("all fixes", lambda r: True),
        ("clean segment (no drop-out, no false range)", lambda r: r["n_drop"] == 0 and r["n_false"] == 0),
        ("a drop-out inside", lambda r: r["n_drop"] > 0 and r["edge_first"] != "drop" and r["edge_last"] != "drop"),
        ("a drop-out at an edge", lambda r: "drop" in (r["edge_first"], r["edge_last"])),
        ("a false range inside", lambda r: r["n_false"] > 0 and "false" not in (r["edge_first"], r["edge_last"])),
        ("a false range at an edge", lambda r: "false" in (r["edge_first"], r["edge_last"])),
        ("n < 0.75 n_exp", lambda r: r["n"] < 0.75 * r["n_exp"]),
        ("n > 1.25 n_exp", lambda r: r["n"] > 1.25 * r["n_exp"]),
        ("D < 2 m", lambda r: r["D_m"] < 2.0),
        ("D > 3 m", lambda r: r["D_m"] > 3.0),
        ("station phase", lambda r: r["phase"] == "station"),
    ]
    lines = ["| fixes | count | bad (> 5 cm) | error p50 / p95 | range-wise abs p50 / p95 | "
             "cross-range abs p50 / p95 |", "|---|---|---|---|---|---|"]
    for name, f in groups:
        g = [r for r in rows if f(r)]
        if not g:
            continue
        bad = sum(1 for r in g if r["err_m"] > BAD_M)
        e = [100 * r["err_m"] for r in g]
        er = [100 * abs(r["err_rng_m"]) for r in g]
        ex = [100 * abs(r["err_x_m"]) for r in g]
        lines.append(f"| {name} | {len(g)} | {bad} ({100 * bad / len(g):.1f} %) | "
                     f"{_pc(e, .5):.1f} / {_pc(e, .95):.1f} | "
                     f"{_pc(er, .5):.1f} / {_pc(er, .95):.1f} | {_pc(ex, .5):.1f} / {_pc(ex, .95):.1f} |")
    bad = [r for r in rows if r["err_m"] > BAD_M]
    if bad:
        lines.append("")
        lines.append(f"Bad fixes: {len(bad)}; range-wise the larger part in "
                     f"{sum(1 for r in bad if abs(r['err_rng_m']) > abs(r['err_x_m']))}; median n / n_exp "
                     f"{statistics.median(r['n'] / r['n_exp'] for r in bad):.2f} (all fixes: "
                     f"{statistics.median(r['n'] / r['n_exp'] for r in rows):.2f}).")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m tactical.fix_audit", description=__doc__.split("\n\n")[0])
    ap.add_argument("runs", nargs="+", help="run folders, or folders of run folders")
    ap.add_argument("--csv", help="write the rows here")
    ap.add_argument("--summary", action="store_true", help="print the summary table")
    args = ap.parse_args(argv)
    rows = []
    for d in _dirs(args.runs):
        rows.extend(audit_run(d))
    if args.csv:
        with open(args.csv, "w", newline="", encoding="utf-8") as fh:
            w = csv.DictWriter(fh, fieldnames=COLUMNS)
            w.writeheader()
            w.writerows(rows)
    if args.summary:
        print(summary(rows))
    else:
        w = csv.DictWriter(sys.stdout, fieldnames=COLUMNS)
        w.writeheader()
        w.writerows(rows)
    return 0


if __name__ == "__main__":
    sys.exit(main())
