"""Try the tactical level on generated single-pose missions (a developer's check).

``python -m tools.tactical_tryout --seed 7 -n 20 --scenario paper_tank``

Draws ``n`` poses from a seed over the envelope (centre of mass at least
``--d-min`` from the cylinder's centre, at least ``--wall-min`` inside the
walls with the sonar head inside them too, any heading), writes for each a
mission in the mission language (dive, sweep, one ``pose``, a 20 s
``station`` on the same pose, surface), runs them on a local pool
(`run.batch.run_many`) and prints, per run and overall: the outcome,
the true error when the pose was reached, the largest true error during the
station, wall and cylinder contacts seen in the telemetry (true pose; the
head ``x_s`` ahead of the centre of mass) and the largest fix gap.

A quick check while working on the tactical level; the project's own
envelope benchmark is ``make envelope`` (tools/envelope.py,
docs/GUIDANCE.md). It never uses Table 1's poses.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import random
import sys

from run.batch import case, run_many
from run.spec import ENGINE

WALLS = (-3.04, 2.96, -3.0, 3.0)
R_CYL = 0.25
X_S = 0.5

MISSION = """\
mission({name}, [budget(900), description("generated single pose")]).
initial(dive).
phase(dive, dive(0.4), [time_limit(60)], [reached -> search, timeout -> abort, fault -> abort]).
phase(search, sweep, [time_limit(120)], [target_found -> approach, timeout -> abort, fault -> abort]).
phase(approach, pose({X:.4f}, {Y:.4f}, {psi:.5f}), [time_limit(300), no_progress(120)],
      [reached -> station, target_lost -> abort, timeout -> abort, no_progress -> abort, fault -> abort]).
phase(station, station({X:.4f}, {Y:.4f}, {psi:.5f}, 20), [time_limit(60)],
      [reached -> finish, target_lost -> abort, timeout -> abort, fault -> abort]).
phase(finish, surface, [time_limit(60)], [reached -> success, timeout -> failure, fault -> failure]).
phase(abort, surface, [time_limit(60)], [reached -> failure, timeout -> failure, fault -> failure]).
"""


def clearance(X: float, Y: float, psi: float) -> tuple[float, float]:
    """(wall clearance of the centre of mass and the head, m; head distance to the cylinder surface, m)."""
    hx, hy = X + X_S * math.cos(psi), Y + X_S * math.sin(psi)
    x0, x1, y0, y1 = WALLS
    wall = min(X - x0, x1 - X, Y - y0, y1 - Y, hx - x0, x1 - hx, hy - y0, y1 - hy)
    cyl = min(math.hypot(X, Y), math.hypot(hx, hy)) - R_CYL
    return wall, cyl


def draw_poses(seed: int, n: int, d_min: float, wall_min: float) -> list[tuple[float, float, float]]:
    rng = random.Random(seed)
    x0, x1, y0, y1 = WALLS
    out = []
    while len(out) < n:
        X = rng.uniform(x0 + wall_min, x1 - wall_min)
        Y = rng.uniform(y0 + wall_min, y1 - wall_min)
        psi = rng.uniform(-math.pi, math.pi)
        if math.hypot(X, Y) < d_min:
            continue
        hx, hy = X + X_S * math.cos(psi), Y + X_S * math.sin(psi)
        if not (x0 + 0.05 < hx < x1 - 0.05 and y0 + 0.05 < hy < y1 - 0.05):
            continue
        out.append((X, Y, psi))
    return out


def analyse(run_dir: str, pose: tuple) -> dict:
    """True errors, contacts and fix gap from a run folder."""
    X0, Y0, _ = pose
    rows = []
    path = os.path.join(run_dir, "telemetry.csv")
    if not os.path.exists(path):
        return {}
    with open(path, encoding="utf-8") as fh:
        for r in csv.DictReader(fh):
            rows.append((float(r["t"]), r["phase"], float(r["X"]), float(r["Y"]), float(r["psi"])))
    min_wall, min_cyl = 9.0, 9.0
    for _, _, X, Y, psi in rows:
        w, c = clearance(X, Y, psi)
        min_wall, min_cyl = min(min_wall, w), min(min_cyl, c)
    reach = [r for r in rows if r[1] == "station"]
    comp = math.hypot(reach[0][2] - X0, reach[0][3] - Y0) if reach else None
    stat = max(math.hypot(r[2] - X0, r[3] - Y0) for r in reach) if reach else None
    gap = None
    try:
        with open(os.path.join(run_dir, "summary.json"), encoding="utf-8") as fh:
            gap = json.load(fh).get("max_fix_gap_s")
    except OSError:
        pass
    losses = 0
    lp = os.path.join(run_dir, "tactical_losses.jsonl")
    if os.path.exists(lp):
        with open(lp, encoding="utf-8") as fh:
            losses = sum(1 for _ in fh)
    return {"completion_m": comp, "station_max_m": stat, "min_wall_m": min_wall, "min_cyl_m": min_cyl,
            "contact": min_wall <= 1e-3 or min_cyl <= 0.0, "max_fix_gap_s": gap, "losses": losses}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seed", type=int, default=7, help="seed of the poses (and of the world)")
    ap.add_argument("-n", type=int, default=10)
    ap.add_argument("--scenario", default="paper_tank")
    ap.add_argument("--d-min", type=float, default=1.2)
    ap.add_argument("--wall-min", type=float, default=0.35)
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--out", default="runs/tryout")
    ap.add_argument("--tactical", default="{}", help="TacticalParams changes as JSON")
    args = ap.parse_args(argv)
    poses = draw_poses(args.seed, args.n, args.d_min, args.wall_min)
    tag = f"{args.scenario}-s{args.seed}"
    root = os.path.abspath(os.path.join(args.out, tag))
    os.makedirs(root, exist_ok=True)
    specs, dirs = [], []
    for i, (X, Y, psi) in enumerate(poses):
        name = f"try{i:03d}"
        mpath = os.path.join(root, f"{name}.pl")
        with open(mpath, "w", encoding="utf-8") as fh:
            fh.write(MISSION.format(name=name, X=X, Y=Y, psi=psi))
        k = 0
        while os.path.exists(os.path.join(root, f"{name}-{k}")):
            k += 1
        dirs.append(os.path.join(root, f"{name}-{k}"))
        specs.append(case({"mission": mpath, "scenario": args.scenario, "seed": args.seed + i,
                           "tactical": json.loads(args.tactical), "max_wall_time_s": 600.0}, dirs[-1], engine=ENGINE))
    results = run_many(specs, workers=args.workers)
    ok = 0
    comps, stats = [], []
    for (X, Y, psi), res, d in zip(poses, results, dirs):
        a = analyse(d, (X, Y, psi))
        good = (res["outcome"] == "success" and not a.get("contact"))
        ok += good
        if a.get("completion_m") is not None:
            comps.append(a["completion_m"])
        if a.get("station_max_m") is not None:
            stats.append(a["station_max_m"])
        fmt = lambda v: "  -  " if v is None else f"{100 * v:5.1f}"   # noqa: E731
        print(f"{'OK ' if good else 'BAD'} ({X:6.2f},{Y:6.2f},{math.degrees(psi):7.1f}) d={math.hypot(X, Y):4.2f} "
              f"{res['outcome']:8s} comp {fmt(a.get('completion_m'))} cm stat {fmt(a.get('station_max_m'))} cm "
              f"wall {fmt(a.get('min_wall_m'))} cyl {fmt(a.get('min_cyl_m'))} gap {a.get('max_fix_gap_s')} "
              f"losses {a.get('losses')} {res.get('cause', '')[:60]} {os.path.basename(d)}")
    comps.sort()
    stats.sort()
    med = comps[len(comps) // 2] if comps else float("nan")
    print(f"{tag}: {ok}/{len(poses)} success without contact; completion median {100 * med:.1f} cm, "
          f"worst {100 * max(comps or [math.nan]):.1f} cm; station max p95 "
          f"{100 * (stats[int(0.95 * (len(stats) - 1))] if stats else math.nan):.1f} cm")
    return 0


if __name__ == "__main__":
    sys.exit(main())
