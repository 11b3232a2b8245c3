"""Calibrate the rear-screw force lag against the paper's section 7 finding (a), (b), (c).

Runs the five-pose mission (lockstep, fixed seeds, no figures, one run at a
time) for a grid of rear-screw lag settings and measures, from each run's
``fixes.csv``, ``summary.json``, ``telemetry.csv`` and ``scenario.json``:

(i)   at the first fix after the pose-5 phase starts (the 4.87 m move along
      X), the ratio of the displacement the model predicted since the previous
      fix, ``X_hat_before(k) - X_v(k-1)``, to the one the sonar measured,
      ``X_v(k) - X_v(k-1)`` (run/report.py, ``fix_statistics``); the same
      for Y;
(ii)  the median of those ratios over every fix interval inside a pose phase
      whose sonar displacement on that axis exceeds ``--min-disp`` (0.2 m);
(iii) mission outcome, simulated time, the largest final pose error, the
      largest gap between fixes and the wall contacts (onsets of telemetry
      ticks with the centre of mass or the sonar head on the clearance box,
      sim/world.py "Wall contact").

(iv)  the estimate's velocity error at the fixes, just before and just after each
      fix (:func:`velocity_errors`).

Every run is five_pose, lockstep, on the in-process engine (``--engine``),
through `run.supervisor.run` with a `run.spec.RunSpec`: paper mode is the
RunSpec's ``paper`` flag, so config/paper_mode.toml is loaded by the same
loader as ``make mission PAPER=1``. The grid runs the paper's method
(``--method default`` for the default one).

Prints the table and writes it as Markdown (``--out``, default
``RUNS/calibration.md``) and the metrics with each configuration's verdict as
JSON (``RUNS/calibration.json``). ``--check`` makes the exit status the test
of the paper's findings (a)-(c) (`tools.paper_findings`, the criteria that
tests/test_calibration.py asserts): on every configuration run in paper mode
the findings must hold; on every configuration run with the default method,
whose model has the lag, the first pose-5 fix X ratio must be about 1 and
every run succeed (`tools.paper_findings.compensated`). ``--default-only``
runs the two configurations that matter on the default plant: ``paper``
(paper mode) and ``default`` (the default method); ``--set`` changes the
plant of both (e.g. ``--set thrusters.lag=false``: a plant on which (a) fails).
``--exec NAME=VALUE`` changes the execution level's parameters of the grid
runs (over paper mode's); ``--fit RUN_DIR`` fits the execution level's own
lag coefficients to a run's logged motion (:func:`fit_lag`).

    python -m tools.calibrate_lag                       # the grid, paper mode
    python -m tools.calibrate_lag --a 0.07 0.08 --seeds 1 2 --no-reference
    python -m tools.calibrate_lag --default-only --check  # the findings on the default plant
    python -m tools.calibrate_lag --default-only --check --set thrusters.lag=false   # exits 1
    python -m tools.calibrate_lag --fit runs/latest       # the execution level's lag model
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import statistics
import sys
import time

from tools.paper_findings import compensated, paper_findings

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

#: Default grid of thrusters.screw_lag_a, 1/(V s) (the default plant is 0.08: docs/CALIBRATION.md).
DEFAULT_A = (0.03, 0.05, 0.065, 0.07, 0.08, 0.09, 0.1)
#: Default seeds (each configuration is run once per seed).
DEFAULT_SEEDS = (1, 2, 3)
#: Least |sonar displacement| on an axis for a fix interval to enter the median ratio, m.
MIN_DISP_M = 0.2
#: Distance from the clearance box that counts as touching it, m (the bumper puts the pose exactly on it).
CONTACT_TOL_M = 1e-6
#: The methods a configuration runs: the paper's (paper mode) or the default one.
METHODS = ("paper", "default")


def run_mission(runs_dir: str, seed: int, scenario: str, overrides: dict, paper: bool = False,
                execution: dict | None = None, engine: str = "inproc", timeout_s: float = 600.0) -> str:
    """Run five_pose once, lockstep; return its run folder.

    Parameters
    ----------
    runs_dir : str
        Root of the run folders.
    seed : int
        World seed.
    scenario : str
        Scenario name or path.
    overrides : dict
        Scenario keys to values in TOML syntax (``{"thrusters.lag": "false"}``).
    paper : bool
        Paper mode (`RunSpec.paper`: config/paper_mode.toml, the loader of ``make mission PAPER=1``).
    execution : dict or None
        ExecutionParams changes (win over paper mode's values).
    engine : str
        `run.spec.ENGINES`.
    timeout_s : float
        Wall-clock cap of the run, s.
    """
    from run.spec import RunSpec
    from run.supervisor import run
    os.makedirs(runs_dir, exist_ok=True)
    spec = RunSpec("five_pose", scenario, seed, overrides=tuple(f"{k}={v}" for k, v in overrides.items()),
                   execution=_typed(execution or {}), paper=paper, mode="lockstep", engine=engine,
                   runs=runs_dir, figures=False, quiet=True, cpu="none", max_wall_time_s=timeout_s)
    return run(spec)["run_dir"]


def _typed(params: dict) -> dict:
    """``--exec`` values (text) as TOML values: ``false`` -> False, ``0.5`` -> 0.5, ``"x"`` -> 'x'."""
    import tomllib
    out = {}
    for k, v in params.items():
        if not isinstance(v, str):
            out[k] = v
            continue
        try:
            out[k] = tomllib.loads(f"v = {v}")["v"]
        except tomllib.TOMLDecodeError:
            out[k] = v
    return out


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
    out.update(velocity_errors(run_dir))
    return out


def velocity_errors(run_dir: str) -> dict:
    """The estimate's body-rate error at the fixes, before and after each fix, m/s.

    For each fix in ``fixes.csv``: before = the last telemetry row at or before its
    detection time T (that estimate has not seen the fix), after = the first row at
    least half a tick after ``t_applied`` (the estimate that includes it); the error is
    hypot(u_hat - u, v_hat - v) with the truth u, v of the same row. Returns the median
    and the 90th percentile of each, over the fixes after the first, and their count.
    """
    fixes = _rows(os.path.join(run_dir, "fixes.csv"))
    tel = _rows(os.path.join(run_dir, "telemetry.csv"))
    ts = [r["t"] for r in tel]
    half = 0.5 * (ts[1] - ts[0]) if len(ts) > 1 else 0.05
    import bisect
    before, after = [], []
    for f in fixes[1:]:
        i = bisect.bisect_right(ts, f["t_detect"] + 1e-9) - 1
        j = bisect.bisect_left(ts, f["t_applied"] + half)
        if i < 0 or j >= len(tel):
            continue
        b, a = tel[i], tel[j]
        before.append(math.hypot(b["u_hat"] - b["u"], b["v_hat"] - b["v"]))
        after.append(math.hypot(a["u_hat"] - a["u"], a["v_hat"] - a["v"]))

    def p90(x):
        return sorted(x)[min(len(x) - 1, int(math.ceil(0.9 * len(x))) - 1)] if x else math.nan
    return {"ve_before_med": statistics.median(before) if before else math.nan, "ve_before_p90": p90(before),
            "ve_after_med": statistics.median(after) if after else math.nan, "ve_after_p90": p90(after),
            "ve_n": len(before)}


def fit_lag(run_dir: str, grid=None) -> dict:
    """Fit the lag coefficient a of the rear screws and of the lateral thrusters to a run's motion.

    The execution level's own calibration, from logs alone (as from trials): the logged
    voltages drive the shaft model dOmega/dt = a (V|V| - Omega|Omega|) from Omega = 0 at
    the start; the surge (sway) rate is predicted one tick ahead from the logged true rate
    with eq 1 (eq 2) and the thrust alpha Omega|Omega| (vehicle.toml's mass, drag and
    alpha); a minimises the sum of squared one-tick errors over a log grid (Euler on the
    shaft with 20 substeps a tick). Returns {'screw_lag_a', 'lateral_lag_a', 'rms_*'}.
    """
    from execution.params import load_params
    vp = load_params().vehicle
    tel = _rows(os.path.join(run_dir, "telemetry.csv"))
    grid = grid or [round(10 ** (k / 20.0), 6) for k in range(-50, 21)]       # 0.0032 .. 10

    def shafts(a, volts):
        om, out, n = 0.0, [], 20
        for k in range(len(tel) - 1):
            h = (tel[k + 1]["t"] - tel[k]["t"]) / n
            w = volts[k] * abs(volts[k])
            if a == math.inf:             # no lag: Omega = V at once
                out.append([volts[k]] * (n + 1))
                continue
            o = [om]
            for _ in range(n):
                om += h * a * (w - om * abs(om))
                o.append(om)
            out.append(o)
        return out

    def cost(a, names, rate, M, b, alpha):
        sh = [shafts(a, [r[nm] for r in tel]) for nm in names]
        err = 0.0
        for k in range(len(tel) - 1):
            x = tel[k][rate]
            n = len(sh[0][k]) - 1
            h = (tel[k + 1]["t"] - tel[k]["t"]) / n
            for i in range(n):
                thrust = alpha * sum(s[k][i] * abs(s[k][i]) for s in sh)
                x += h * (thrust - b * x * abs(x)) / M
            err += (x - tel[k + 1][rate]) ** 2
        return math.sqrt(err / max(1, len(tel) - 1))

    out = {}
    for key, names, rate, M, b, alpha in (("screw_lag_a", ("v_ls", "v_rs"), "u", vp.M_x_kg, vp.b_x_kg_m, vp.alpha_x_N_V2),
                                          ("lateral_lag_a", ("v_blr", "v_slr"), "v", vp.M_y_kg, vp.b_y_kg_m, vp.alpha_y_N_V2)):
        costs = [(cost(a, names, rate, M, b, alpha), a) for a in grid]
        best = min(costs)
        out[key], out["rms_" + key] = best[1], best[0]
        out["rms_no_lag_" + key] = cost(math.inf, names, rate, M, b, alpha)
    return out


#: Single-pose station missions (--stations): the pose is drawn this far from the cylinder, m ...
STATION_RANGE_M = (1.8, 3.0)
#: ... facing it within this, rad ...
STATION_FACING_RAD = math.radians(20.0)
#: ... with the centre of mass and the sonar head this far inside the walls, m ...
STATION_WALL_MARGIN_M = 0.35
#: ... and a station of this length on the pose once reached, s.
STATION_S = 20.0


def station_poses(n: int, seed: int, x_s_m: float = 0.5) -> list[tuple[float, float, float]]:
    """n poses (X, Y, psi) drawn from ``seed`` (module constants STATION_*; the default tank)."""
    import random
    rng = random.Random(seed)
    bounds = (-3.04, 2.96, -3.0, 3.0)
    out = []
    while len(out) < n:
        rng_m = rng.uniform(*STATION_RANGE_M)
        bearing = rng.uniform(-math.pi, math.pi)
        X, Y = rng_m * math.cos(bearing), rng_m * math.sin(bearing)
        psi = math.atan2(-Y, -X) + rng.uniform(-STATION_FACING_RAD, STATION_FACING_RAD)
        pts = ((X, Y), (X + x_s_m * math.cos(psi), Y + x_s_m * math.sin(psi)))
        g = STATION_WALL_MARGIN_M
        if all(bounds[0] + g <= x <= bounds[1] - g and bounds[2] + g <= y <= bounds[3] - g for x, y in pts):
            out.append((round(X, 3), round(Y, 3), round(math.atan2(math.sin(psi), math.cos(psi)), 4)))
    return out


def station_mission(path: str, pose: tuple[float, float, float]) -> str:
    """Write a single-pose mission with a STATION_S station on the pose (the mission language)."""
    X, Y, psi = pose
    text = f"""% generated by tools/calibrate_lag.py --stations
mission(station_probe, [budget(600), description("one pose, then a {STATION_S:g} s station")]).
initial(dive).
phase(dive, dive(0.4), [time_limit(60)], [reached -> search, timeout -> abort, fault -> abort]).
phase(search, sweep, [time_limit(120)], [target_found -> pose, timeout -> abort, fault -> abort]).
phase(pose, pose({X}, {Y}, {psi}), [time_limit(300), no_progress(120)],
      [reached -> station, target_lost -> abort, timeout -> abort, no_progress -> abort, fault -> abort]).
phase(station, station({X}, {Y}, {psi}, {STATION_S:g}), [time_limit(120), completion([sigma_psi(deg(5))])],
      [reached -> finish, target_lost -> abort, timeout -> abort, fault -> abort]).
phase(finish, surface, [time_limit(60)], [reached -> success, timeout -> failure, fault -> failure]).
phase(abort, surface, [time_limit(60)], [reached -> failure, timeout -> failure, fault -> failure]).
"""
    with open(path, "w", encoding="utf-8") as fh:
        fh.write(text)
    return path


def station_errors(run_dir: str, pose: tuple[float, float, float]) -> dict:
    """The true position error at the end of the pose phase (completion) and its largest value
    during the station phase, m, from telemetry.csv and summary.json."""
    with open(os.path.join(run_dir, "summary.json"), encoding="utf-8") as fh:
        summary = json.load(fh)
    tel = _rows(os.path.join(run_dir, "telemetry.csv"))
    ph = {p["name"]: p for p in summary["phases"]}
    out = {"outcome": summary["outcome"], "completion_m": math.nan, "station_max_m": math.nan,
           "sim_time_s": summary["sim_time_s"]}

    def err(r):
        return math.hypot(r["X"] - pose[0], r["Y"] - pose[1])
    if "pose" in ph and ph["pose"]["outcome"] == "reached":
        t_end = ph["pose"]["t_end"]
        done = [r for r in tel if r["t"] <= t_end + 1e-9]
        if done:
            out["completion_m"] = err(done[-1])
    if "station" in ph:
        a, b = ph["station"]["t_start"], ph["station"]["t_end"]
        st = [err(r) for r in tel if a <= r["t"] <= b + 1e-9]
        if st:
            out["station_max_m"] = max(st)
        out["station_outcome"] = ph["station"]["outcome"]
    return out


def run_stations(args) -> int:
    """--stations: the station missions with the default execution level and with the
    execution level of paper mode (config/paper_mode.toml [execution] only, through the
    supervisor's loader; the tactical level stays the default one)."""
    from run.spec import RunSpec
    from run.supervisor import load_paper_mode
    from run.supervisor import run as run_one
    poses = station_poses(args.stations, args.station_seed)
    os.makedirs(args.runs, exist_ok=True)
    lines = ["| execution | pose (X m, Y m, psi rad) | outcome | completion err (cm) | station max err (cm) |",
             "|---|---|---|---|---|"]
    summary = {}
    for label, ex in (("default", {}), ("paper_model", load_paper_mode()["execution"])):
        errs = []
        for i, pose in enumerate(poses):
            mission = station_mission(os.path.join(args.runs, f"station_{i}.pl"), pose)
            s = run_one(RunSpec(mission, "paper_tank", 1, execution=dict(ex), engine=args.engine,
                                runs=os.path.join(args.runs, label), figures=False, quiet=True, cpu="none"))
            m = station_errors(s["run_dir"], pose)
            errs.append(m)
            lines.append(f"| {label} | {pose} | {m['outcome']} | {100 * m['completion_m']:.1f} | "
                         f"{100 * m['station_max_m']:.1f} |")
            print(lines[-1], flush=True)
        ok = [m for m in errs if m["outcome"] == "success"]
        comp = [m["completion_m"] for m in errs if math.isfinite(m["completion_m"])]
        stm = [m["station_max_m"] for m in errs if math.isfinite(m["station_max_m"])]
        summary[label] = (len(ok), len(errs), statistics.median(comp) if comp else math.nan,
                          max(stm) if stm else math.nan, statistics.median(stm) if stm else math.nan)
    lines.append("")
    lines.append("| execution | success | completion err median (cm) | station max err median / worst (cm) |")
    lines.append("|---|---|---|---|")
    for label, (n_ok, n, cm, sw, smed) in summary.items():
        lines.append(f"| {label} | {n_ok}/{n} | {100 * cm:.1f} | {100 * smed:.1f} / {100 * sw:.1f} |")
    md = "\n".join(lines) + "\n"
    out = args.out or os.path.join(args.runs, "stations.md")
    with open(out, "w", encoding="utf-8") as fh:
        fh.write(md)
    print(f"\n{md}\nwrote {out}")
    return 0


COLUMNS = [("config", "{}"), ("seed", "{}"), ("outcome", "{}"), ("X ratio 1st fix p5", "{:.2f}"),
           ("model/sonar dX (m)", "{}"), ("Y ratio 1st fix p5", "{:.2f}"), ("fix dt (s)", "{:.1f}"),
           ("median X ratio (n)", "{}"), ("median Y ratio (n)", "{}"), ("sim time (s)", "{:.1f}"),
           ("max final err (cm)", "{:.1f}"), ("max fix gap (s)", "{:.1f}"), ("contacts", "{}"),
           ("vel err before fix med/p90 (cm/s)", "{}"), ("vel err after fix med/p90 (cm/s)", "{}")]


def row_cells(label: str, seed: int, m: dict) -> list[str]:
    return [label, str(seed), m["outcome"], f"{m['rx5']:.2f}", f"{m['mx5']:.2f}/{m['sx5']:.2f}",
            f"{m['ry5']:.2f}", f"{m['dt5']:.1f}", f"{m['rx_med']:.2f} ({m['nx']})", f"{m['ry_med']:.2f} ({m['ny']})",
            f"{m['sim_time_s']:.1f}", f"{100 * m['final_error_max_m']:.1f}", f"{m['max_fix_gap_s']:.1f}",
            str(m["contacts"]), f"{100 * m['ve_before_med']:.1f}/{100 * m['ve_before_p90']:.1f}",
            f"{100 * m['ve_after_med']:.1f}/{100 * m['ve_after_p90']:.1f}"]


def markdown(rows: list[list[str]]) -> str:
    head = [c for c, _ in COLUMNS]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines) + "\n"


def configs(args) -> list[tuple[str, str, dict, str, dict]]:
    """(label, scenario, scenario overrides, method, execution params) of every configuration.

    ``--default-only``: ``paper`` (paper mode) and ``default`` (the default method) on
    paper_tank with ``--set``; else the ``--a`` grid, and unless ``--no-reference`` the
    shrouded scenario and the lag switched off, all with ``--method`` and ``--exec``.
    """
    if args.default_only:
        return [("paper", "paper_tank", dict(args.extra), "paper", dict(args.execution)),
                ("default", "paper_tank", dict(args.extra), "default", dict(args.execution))]
    ex, meth = dict(args.execution), args.method
    out = [(f"a={a:g}", "paper_tank", {"thrusters.screw_lag_a": a, **args.extra}, meth, ex) for a in args.a]
    if not args.no_reference:
        out.append(("shrouded", "shrouded", dict(args.extra), meth, ex))
        out.append(("lag_off", "paper_tank", {"thrusters.lag": "false", **args.extra}, meth, ex))
    return out


def verdict(method: str, ms: list) -> dict[str, list[str]]:
    """The failures of one configuration's runs: findings (a)-(c) for the paper's method
    (`tools.paper_findings.paper_findings`), the compensation for the default one
    (`tools.paper_findings.compensated`); every list empty when it holds."""
    if method == "paper":
        return paper_findings(ms)
    return {"compensated": compensated(ms)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--a", type=float, nargs="+", default=list(DEFAULT_A), help="screw_lag_a grid, 1/(V s)")
    ap.add_argument("--seeds", type=int, nargs="+", default=list(DEFAULT_SEEDS))
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="scenario override for every run (e.g. thrusters.lag=false)")
    ap.add_argument("--no-reference", action="store_true", help="skip the shrouded and lag_off reference runs")
    ap.add_argument("--method", choices=METHODS, default="paper",
                    help="the grid's method: the paper's (paper mode, config/paper_mode.toml; default) "
                         "or the default one")
    ap.add_argument("--exec", action="append", default=[], metavar="NAME=VALUE",
                    help="ExecutionParams change for every run, over paper mode's (e.g. fix_mode=\"kalman\")")
    ap.add_argument("--default-only", action="store_true",
                    help="only paper_tank (with --set), in paper mode (paper) and with the default method "
                         "(default)")
    ap.add_argument("--check", action="store_true",
                    help="exit 1 unless the paper's findings (a)-(c) hold on every paper-mode configuration "
                         "and the lag is compensated (first-fix X ratio about 1, every run a success) on "
                         "every default-method one (tools/paper_findings.py)")
    ap.add_argument("--engine", choices=("inproc", "services"), default="inproc",
                    help="how the levels run (docs/ENGINES.md; default inproc)")
    ap.add_argument("--stations", type=int, default=0, metavar="N",
                    help="instead: N single-pose missions with a 20 s station, default and paper-mode "
                         "execution level, completion and station errors")
    ap.add_argument("--station-seed", type=int, default=13, help="seed of the station poses")
    ap.add_argument("--fit", metavar="RUN_DIR", help="fit the execution level's lag coefficients to "
                    "the motion logged in RUN_DIR and exit")
    ap.add_argument("--runs", default="/tmp/calibrate_lag", help="runs folder (default /tmp/calibrate_lag)")
    ap.add_argument("--out", default=None, help="Markdown table path (default RUNS/calibration.md; the JSON "
                    "beside it, .json)")
    ap.add_argument("--min-disp", type=float, default=MIN_DISP_M, help="m, see (ii)")
    args = ap.parse_args(argv)
    for opt, items in (("--set", args.set), ("--exec", args.exec)):
        bad = [kv for kv in items if "=" not in kv]
        if bad:
            ap.error(f"{opt} {bad[0]!r}: expected NAME=VALUE")
    args.extra = dict(kv.split("=", 1) for kv in args.set)
    args.execution = dict(kv.split("=", 1) for kv in args.exec)
    if args.stations:
        return run_stations(args)
    if args.fit:
        fit = fit_lag(args.fit)
        for k, v in fit.items():
            print(f"{k} = {v:.6g}")
        return 0
    rows, ok = [], True
    results: dict = {}
    t0 = time.monotonic()
    print(" | ".join(c for c, _ in COLUMNS), flush=True)
    for label, scenario, ov, method, ex in configs(args):
        sub = os.path.join(args.runs, label.replace("=", "_"))
        ms = []
        for seed in args.seeds:
            try:
                m = measure(run_mission(sub, seed, scenario, ov, paper=method == "paper", execution=ex,
                                        engine=args.engine), args.min_disp)
            except Exception as exc:  # a run that dies is a row, not a crash of the calibration
                print(f"{label} seed {seed}: run failed: {exc}", file=sys.stderr)
                rows.append([label, str(seed), "run failed"] + [""] * (len(COLUMNS) - 3))
                ok = False
                continue
            m["seed"] = seed
            ms.append(m)
            cells = row_cells(label, seed, m)
            rows.append(cells)
            print(" | ".join(cells), flush=True)
        results[label] = {"method": method, "scenario": scenario, "overrides": ov, "execution": ex,
                          "runs": ms, "failures": verdict(method, ms)}
    md = markdown(rows)
    out = args.out or os.path.join(args.runs, "calibration.md")
    os.makedirs(os.path.dirname(os.path.abspath(out)), exist_ok=True)
    with open(out, "w", encoding="utf-8") as fh:
        fh.write(md)
    with open(os.path.splitext(out)[0] + ".json", "w", encoding="utf-8") as fh:
        json.dump(results, fh, indent=1, default=str)
    print(f"\n{md}\nwrote {out} ({time.monotonic() - t0:.0f} s)")
    for label, r in results.items():
        fails = [f for fs in r["failures"].values() for f in fs]
        held = ", ".join(k for k, fs in r["failures"].items() if not fs) or "none"
        print(f"{label} ({r['method']} method): holds: {held}" + "".join(f"\n  {f}" for f in fails))
        ok = ok and not fails
    if args.check:
        print("finding holds" if ok else "FINDING DOES NOT HOLD")
        return 0 if ok else 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
