"""Calibrate the rear-screw force lag against the paper's section 7 finding (a), (b), (c).

Runs the five-pose mission (lockstep, fixed seeds, no figures, one run at a
time) for a grid of rear-screw lag settings and measures, from each run's
``fixes.csv``, ``summary.json``, ``telemetry.csv`` and ``scenario.json``:

(i)   at the first fix after the pose-5 phase starts (the 4.87 m move along
      X), the ratio of the displacement the model predicted since the previous
      fix, ``X_hat_before(k) - X_v(k-1)``, to the one the sonar measured,
      ``X_v(k) - X_v(k-1)`` (tools/report.py, ``fix_statistics``); the same
      for Y;
(ii)  the median of those ratios over every fix interval inside a pose phase
      whose sonar displacement on that axis exceeds ``--min-disp`` (0.2 m);
(iii) mission outcome, simulated time, the largest final pose error, the
      largest gap between fixes and the wall contacts (onsets of telemetry
      ticks with the centre of mass or the sonar head on the clearance box,
      sim/world.py "Wall contact").

Prints the table and writes it as Markdown (``--out``, default
``RUNS/calibration.md``); ``--check`` makes the exit status a regression test
of the finding for the default scenario (see :func:`finding_holds`).

    python -m tools.calibrate_lag                       # the default grid
    python -m tools.calibrate_lag --a 0.02 0.03 --seeds 1 2 --no-reference
    python -m tools.calibrate_lag --default-only --check  # regression of the finding
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import statistics
import subprocess
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PY = sys.executable

#: Default grid of thrusters.screw_lag_a, 1/(V s).
DEFAULT_A = (0.005, 0.01, 0.015, 0.02, 0.03, 0.05, 0.1)
#: Default seeds (each configuration is run once per seed).
DEFAULT_SEEDS = (1, 2, 3)
#: Least |sonar displacement| on an axis for a fix interval to enter the median ratio, m.
MIN_DISP_M = 0.2
#: Distance from the clearance box that counts as touching it, m (the bumper puts the pose exactly on it).
CONTACT_TOL_M = 1e-6
#: The finding, as checked by --check: the median over the seeds of the first-fix X ratio in this
#: range (paper "about double", read as 1.6 to 2.9: docs/MODEL.md section 8). One run's ratio is one
#: noisy sample (it depends on when the first fix of the move comes), hence the median ...
X_RATIO_RANGE = (1.6, 2.9)
#: ... and every run's first-fix X ratio at least this (the model clearly over-predicts) ...
X_RATIO_MIN_EACH = 1.3
#: ... Y "much better": the median Y ratio over the moves within this of 1, and the first-fix Y ratio
#: closer to 1 than the X ratio at the same fix (the first fix falls in the 30 deg turn from pose 4, where
#: the lagging surge also moves Y, so it is not near 1 itself) ...
Y_MEDIAN_TOL = 0.1
#: ... and every pose reached to within this, m ("positioned to centimetres").
FINAL_ERROR_MAX_M = 0.10


def run_mission(runs_dir: str, seed: int, scenario: str, overrides: dict, timeout_s: float = 600.0,
                paper: bool = False) -> str:
    """Run five_pose once (``paper``: in paper mode); return its run folder."""
    os.makedirs(runs_dir, exist_ok=True)
    argv = [PY, "-m", "tools.mission", "--mission", "five_pose", "--scenario", scenario, "--seed", str(seed),
            "--mode", "lockstep", "--no-figures", "--runs", runs_dir] + (["--paper"] if paper else [])
    for k, v in overrides.items():
        argv += ["--set", f"{k}={v}"]
    env = dict(os.environ)
    env["PYTHONPATH"] = ROOT + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    res = subprocess.run(argv, cwd=ROOT, env=env, capture_output=True, text=True, timeout=timeout_s)
    for line in res.stdout.splitlines():
        if "run folder:" in line:
            return line.split("run folder:", 1)[1].strip()
    raise RuntimeError(f"mission did not report a run folder (status {res.returncode}):\n{res.stdout}\n{res.stderr}")


def _rows(path: str) -> list[dict]:
    with open(path, encoding="utf-8", newline="") as fh:
        out = []
        for r in csv.DictReader(fh):
            row = {}
            for k, v in r.items():
                try:
                    row[k] = float(v)
                except (TypeError, ValueError):
                    row[k] = v
            out.append(row)
        return out


def _ratio(model: float, sonar: float) -> float:
    return model / sonar if sonar != 0.0 else math.nan


def wall_contacts(telemetry: list[dict], scenario: dict) -> int:
    """Onsets of ticks where the centre of mass or the sonar head is on the wall-clearance box."""
    t = scenario["tank"]
    g = t["wall_clearance_m"]
    xs, ys = scenario["sonar"]["x_s_m"], scenario["sonar"]["y_s_m"]
    box = (t["x_min_m"] + g, t["x_max_m"] - g, t["y_min_m"] + g, t["y_max_m"] - g)
    n, prev = 0, False
    for r in telemetry:
        c, s = math.cos(r["psi"]), math.sin(r["psi"])
        pts = ((r["X"], r["Y"]), (r["X"] + c * xs - s * ys, r["Y"] + s * xs + c * ys))
        on = any(x <= box[0] + CONTACT_TOL_M or x >= box[1] - CONTACT_TOL_M or
                 y <= box[2] + CONTACT_TOL_M or y >= box[3] - CONTACT_TOL_M for x, y in pts)
        if on and not prev:
            n += 1
        prev = on
    return n


def measure(run_dir: str, min_disp_m: float = MIN_DISP_M) -> dict:
    """The calibration metrics (i)-(iii) of one run folder."""
    with open(os.path.join(run_dir, "summary.json"), encoding="utf-8") as fh:
        summary = json.load(fh)
    with open(os.path.join(run_dir, "scenario.json"), encoding="utf-8") as fh:
        scenario = json.load(fh)
    scenario = scenario.get("resolved", scenario)
    fixes = _rows(os.path.join(run_dir, "fixes.csv"))
    telemetry = _rows(os.path.join(run_dir, "telemetry.csv"))
    phases = {p["name"]: p for p in summary["phases"]}
    poses = [p for p in summary["phases"] if str(p["name"]).startswith("pose")]
    out = {"run_dir": run_dir, "outcome": summary["outcome"], "sim_time_s": summary["sim_time_s"],
           "fix_count": summary["fix_count"], "max_fix_gap_s": summary["max_fix_gap_s"],
           "final_error_max_m": max((p["final_error_m"] for p in poses if p["final_error_m"] is not None),
                                    default=math.nan),
           "poses_reached": sum(p["outcome"] == "reached" for p in poses),
           # the world's own record (sim/world.py "Contacts") where the run has it
           "contacts": (len(summary["contacts"]) if "contacts" in summary
                        else wall_contacts(telemetry, scenario))}
    # (i) the first fix interval of the pose-5 move
    out.update(rx5=math.nan, ry5=math.nan, mx5=math.nan, sx5=math.nan, my5=math.nan, sy5=math.nan, dt5=math.nan)
    p5 = phases.get("pose5")
    if p5 is not None:
        for k in range(1, len(fixes)):
            if fixes[k]["t_detect"] > p5["t_start"] + 1e-6:
                f, q = fixes[k], fixes[k - 1]
                mx, sx = f["X_hat_before"] - q["X_v"], f["X_v"] - q["X_v"]
                my, sy = f["Y_hat_before"] - q["Y_v"], f["Y_v"] - q["Y_v"]
                out.update(rx5=_ratio(mx, sx), ry5=_ratio(my, sy), mx5=mx, sx5=sx, my5=my, sy5=sy,
                           dt5=f["t_detect"] - q["t_detect"], t5=f["t_detect"] - p5["t_start"])
                break
    # (ii) median ratios over the fix intervals of the moves
    spans = [(p["t_start"], p["t_end"]) for p in poses]
    rx, ry = [], []
    for k in range(1, len(fixes)):
        f, q = fixes[k], fixes[k - 1]
        if not any(a < f["t_detect"] <= b + 1e-6 for a, b in spans):
            continue
        sx, sy = f["X_v"] - q["X_v"], f["Y_v"] - q["Y_v"]
        if abs(sx) > min_disp_m:
            rx.append((f["X_hat_before"] - q["X_v"]) / sx)
        if abs(sy) > min_disp_m:
            ry.append((f["Y_hat_before"] - q["Y_v"]) / sy)
    out.update(rx_med=statistics.median(rx) if rx else math.nan, nx=len(rx),
               ry_med=statistics.median(ry) if ry else math.nan, ny=len(ry))
    return out


def finding_holds(m: dict) -> bool:
    """Section 7's (a), (b), (c) on one run: X over-predicted, Y much better, centimetres, success."""
    return (m["outcome"] == "success" and m["rx5"] >= X_RATIO_MIN_EACH
            and abs(m["ry_med"] - 1.0) <= Y_MEDIAN_TOL and abs(m["ry5"] - 1.0) < abs(m["rx5"] - 1.0)
            and m["final_error_max_m"] <= FINAL_ERROR_MAX_M)


def finding_holds_over_seeds(ms: list) -> bool:
    """The median first-fix X ratio over the default runs is about double (`X_RATIO_RANGE`)."""
    ratios = [m["rx5"] for m in ms if math.isfinite(m["rx5"])]
    return bool(ratios) and X_RATIO_RANGE[0] <= statistics.median(ratios) <= X_RATIO_RANGE[1]


COLUMNS = [("config", "{}"), ("seed", "{}"), ("outcome", "{}"), ("X ratio 1st fix p5", "{:.2f}"),
           ("model/sonar dX (m)", "{}"), ("Y ratio 1st fix p5", "{:.2f}"), ("fix dt (s)", "{:.1f}"),
           ("median X ratio (n)", "{}"), ("median Y ratio (n)", "{}"), ("sim time (s)", "{:.1f}"),
           ("max final err (cm)", "{:.1f}"), ("max fix gap (s)", "{:.1f}"), ("contacts", "{}")]


def row_cells(label: str, seed: int, m: dict) -> list[str]:
    return [label, str(seed), m["outcome"], f"{m['rx5']:.2f}", f"{m['mx5']:.2f}/{m['sx5']:.2f}",
            f"{m['ry5']:.2f}", f"{m['dt5']:.1f}", f"{m['rx_med']:.2f} ({m['nx']})", f"{m['ry_med']:.2f} ({m['ny']})",
            f"{m['sim_time_s']:.1f}", f"{100 * m['final_error_max_m']:.1f}", f"{m['max_fix_gap_s']:.1f}",
            str(m["contacts"])]


def markdown(rows: list[list[str]]) -> str:
    head = [c for c, _ in COLUMNS]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines) + "\n"


def configs(args) -> list[tuple[str, str, dict]]:
    out = []
    if args.default_only:
        return [("default", "paper_tank", dict(args.extra))]
    for a in args.a:
        out.append((f"a={a:g}", "paper_tank", {"thrusters.screw_lag_a": a, **args.extra}))
    if not args.no_reference:
        out.append(("shrouded", "shrouded", dict(args.extra)))
        out.append(("lag_off", "paper_tank", {"thrusters.lag": "false", **args.extra}))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--a", type=float, nargs="+", default=list(DEFAULT_A), help="screw_lag_a grid, 1/(V s)")
    ap.add_argument("--seeds", type=int, nargs="+", default=list(DEFAULT_SEEDS))
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="extra scenario override for every grid run (e.g. thrusters.screw_lag_tau_s=0.5)")
    ap.add_argument("--no-reference", action="store_true", help="skip the shrouded and lag_off reference runs")
    ap.add_argument("--default-only", action="store_true", help="only the default paper_tank scenario")
    ap.add_argument("--paper", action="store_true", help="every run in paper mode (config/paper_mode.toml)")
    ap.add_argument("--check", action="store_true", help="exit 1 unless the finding holds for every default run")
    ap.add_argument("--runs", default="/tmp/calibrate_lag", help="runs folder (default /tmp/calibrate_lag)")
    ap.add_argument("--out", default=None, help="Markdown table path (default RUNS/calibration.md)")
    ap.add_argument("--min-disp", type=float, default=MIN_DISP_M, help="m, see (ii)")
    args = ap.parse_args(argv)
    args.extra = dict(kv.split("=", 1) for kv in args.set)
    rows, ok = [], True
    defaults: list = []          # the metrics of the default runs (for the median)
    t0 = time.monotonic()
    print(" | ".join(c for c, _ in COLUMNS), flush=True)
    for label, scenario, ov in configs(args):
        sub = os.path.join(args.runs, label.replace("=", "_"))
        for seed in args.seeds:
            try:
                m = measure(run_mission(sub, seed, scenario, ov, paper=args.paper), args.min_disp)
            except Exception as exc:  # a run that dies is a row, not a crash of the calibration
                print(f"{label} seed {seed}: run failed: {exc}", file=sys.stderr)
                rows.append([label, str(seed), "run failed"] + [""] * (len(COLUMNS) - 3))
                ok = False
                continue
            cells = row_cells(label, seed, m)
            rows.append(cells)
            print(" | ".join(cells), flush=True)
            if label == "default":
                defaults.append(m)
                if not finding_holds(m):
                    ok = False
    md = markdown(rows)
    out = args.out or os.path.join(args.runs, "calibration.md")
    os.makedirs(os.path.dirname(os.path.abspath(out)), exist_ok=True)
    with open(out, "w", encoding="utf-8") as fh:
        fh.write(md)
    print(f"\n{md}\nwrote {out} ({time.monotonic() - t0:.0f} s)")
    if args.check:
        ok = ok and finding_holds_over_seeds(defaults)
        print("finding holds" if ok else "FINDING DOES NOT HOLD")
        return 0 if ok else 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
