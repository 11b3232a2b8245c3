"""A run's ``summary.json`` and the paper's Figures 8-10, from the run folder's logs.

Everything here is computed from the files the levels wrote as the run went
(``telemetry.csv``, ``fixes.csv``, ``events.jsonl``), so it can be redone on a
run folder at any time: ``python -m run.report runs/latest``.
"""

from __future__ import annotations

import csv
import json
import math
import os
import sys

from common.angles import wrap_pi

#: Successor names that end a mission (strategic/README.md); not phases.
TERMINALS = {"success", "failure"}
#: Telemetry (and contacts.csv) columns that are not numbers.
TEXT_COLUMNS = {"phase", "mode", "fault", "body", "obstacle"}
#: The eq 27 record a pose/station phase exit carries in events.jsonl (strategic/executive.pl).
EQ27_KEYS = ("sigma", "sigma_o", "dwell", "dwell_required", "best_sigma", "X_v", "Y_v")


def read_csv(path: str) -> list[dict]:
    """Rows of a run CSV with numbers converted; a torn last line is dropped."""
    rows = []
    if not os.path.exists(path):
        return rows
    with open(path, encoding="utf-8", newline="") as fh:
        reader = csv.DictReader(fh)
        for raw in reader:
            if None in raw.values() or None in raw:
                break                      # torn line (the writer died mid-row)
            row = {}
            try:
                for k, v in raw.items():
                    row[k] = v if k in TEXT_COLUMNS else float(v)
            except ValueError:
                break
            rows.append(row)
    return rows


def read_events(path: str) -> list[dict]:
    """Lines of ``events.jsonl`` (or any JSON-lines log of a run); a torn last line is dropped."""
    out = []
    if not os.path.exists(path):
        return out
    with open(path, encoding="utf-8") as fh:
        for line in fh:
            line = line.strip()
            if not line:
                continue
            try:
                out.append(json.loads(line))
            except json.JSONDecodeError:
                break
    return out


def event_name(e: dict) -> str:
    return e.get("event") or e.get("kind") or ""


def phases_from_events(events: list[dict], telemetry: list[dict], goals: list | None = None) -> list[dict]:
    """One entry per phase visit: name, outcome, t_start, t_end, pose errors.

    ``goals``: (t, X, Y, psi) of the tactical level's trajectories
    (``tactical_plans.jsonl``); when the guidance moved the set-point, a
    hold phase's pose and final error are those of the goal in force at its
    end, not of the moving set-point in the telemetry."""
    phases = []
    current = None
    for e in events:
        name = event_name(e)
        if name == "phase_enter" and e.get("phase") in TERMINALS:
            current = None
        elif name == "phase_enter":
            current = {"name": e.get("phase"), "outcome": "unfinished",
                       "t_start": float(e.get("t", 0.0)), "t_end": None,
                       "final_error_m": None, "final_error_rad": None}
            phases.append(current)
        elif name == "phase_exit" and current is not None:
            current["outcome"] = e.get("outcome", "unknown")
            current["t_end"] = float(e.get("t", current["t_start"]))
            if "sigma" in e:                 # a pose or station phase: eq 27 at its exit
                current["eq27"] = {k: e.get(k) for k in EQ27_KEYS}
            current = None
    last_t = telemetry[-1]["t"] if telemetry else 0.0
    for p in phases:
        if p["t_end"] is None:
            p["t_end"] = last_t
        rows = [r for r in telemetry if r["phase"] == p["name"] and p["t_start"] <= r["t"] <= p["t_end"] + 1e-9]
        if rows and rows[-1]["mode"] == "hold":
            r = rows[-1]
            p["final_error_m"] = math.hypot(r["X_com"] - r["X"], r["Y_com"] - r["Y"])
            p["final_error_rad"] = abs(wrap_pi(r["psi_com"] - r["psi"]))
            p["pose"] = [r["X_com"], r["Y_com"], r["psi_com"]]
            g = [q for q in (goals or ()) if q[0] <= p["t_end"] + 1e-9]
            if g:
                gx, gy, gpsi = g[-1][1:]
                p["final_error_m"] = math.hypot(gx - r["X"], gy - r["Y"])
                p["final_error_rad"] = abs(wrap_pi(gpsi - r["psi"]))
                p["pose"] = [gx, gy, gpsi]
    return phases


def read_goals(run_dir: str) -> list:
    """(t, X, Y, psi) of each trajectory in ``tactical_plans.jsonl`` (empty without one)."""
    path = os.path.join(run_dir, "tactical_plans.jsonl")
    out = []
    if os.path.exists(path):
        for rec in read_events(path):
            if isinstance(rec.get("goal"), list) and len(rec["goal"]) == 3:
                out.append((float(rec["t"]), *map(float, rec["goal"])))
    return out


def fix_statistics(fixes: list[dict]) -> dict:
    """Fix count, largest gap, and the model-versus-sonar differences per fix.

    For each fix k: ``dX_m = X_hat_before - X_v`` (model minus sonar at T), and
    over the interval since fix k-1 the displacement the model predicted,
    ``X_hat_before(k) - X_v(k-1)``, against the one the sonar measured,
    ``X_v(k) - X_v(k-1)`` (the paper's section 7 finding (a) compares these).
    """
    per_fix = []
    gaps = []
    prev = None
    for f in fixes:
        item = {"t_detect": f["t_detect"], "t_applied": f["t_applied"],
                "dX_m": f["X_hat_before"] - f["X_v"], "dY_m": f["Y_hat_before"] - f["Y_v"]}
        if prev is not None:
            gaps.append(f["t_detect"] - prev["t_detect"])
            item["model_disp_X_m"] = f["X_hat_before"] - prev["X_v"]
            item["sonar_disp_X_m"] = f["X_v"] - prev["X_v"]
            item["model_disp_Y_m"] = f["Y_hat_before"] - prev["Y_v"]
            item["sonar_disp_Y_m"] = f["Y_v"] - prev["Y_v"]
        per_fix.append(item)
        prev = f
    return {"fix_count": len(fixes), "max_fix_gap_s": max(gaps) if gaps else 0.0,
            "fixes": per_fix}


def read_contacts(run_dir: str) -> list[dict]:
    """The world's contact onsets (``contacts.csv``, sim/world.py "Contacts"), oldest first."""
    return read_csv(os.path.join(run_dir, "contacts.csv"))


def contact_text(c: dict) -> str:
    """``contact: east wall at 35.06 s (head)``: the cause a contact gives (as the executive words it)."""
    return f"contact: {str(c['obstacle']).replace('_', ' ')} at {c['t']!r} s ({c['body']})"


def contact_outcome(outcome: str, cause: str, contacts: list[dict], allowed: bool) -> tuple[str, str]:
    """A run with a contact is never a success unless contacts are allowed (tank.contacts)."""
    if contacts and not allowed and outcome == "success":
        return "failure", contact_text(contacts[0])
    return outcome, cause


def write_summary(run_dir: str, *, mission: str, scenario: str, seed: int, mode: str,
                  outcome: str, cause: str, wall_time_s: float, loop_wall_time_s: float,
                  exit_codes: dict | None = None, figures: bool = True,
                  cpus: set[int] | None = None, paper: bool = False, paper_overrides: dict | None = None,
                  overrides: list | None = None, contacts_allowed: bool = False,
                  sim_time_cap_s: float | None = None) -> dict:
    """Compute and write ``summary.json`` (and ``why.json``, the figures); return the summary.

    ``cpus``: the CPUs the run's processes were pinned to (None: not pinned),
    written as a sorted list (or null). ``paper``, ``paper_overrides``: paper
    mode and what it changed (config/paper_mode.toml); ``overrides``: the
    scenario keys set for this run (``--set``); ``contacts_allowed``: the
    scenario's ``tank.contacts == "allowed"`` (else a contact makes the run a
    failure, `contact_outcome`); ``sim_time_cap_s``: the world's time cap."""
    telemetry = read_csv(os.path.join(run_dir, "telemetry.csv"))
    fixes = read_csv(os.path.join(run_dir, "fixes.csv"))
    events = read_events(os.path.join(run_dir, "events.jsonl"))
    contacts = read_contacts(run_dir)
    sim_time_s = telemetry[-1]["t"] if telemetry else 0.0
    stats = fix_statistics(fixes)
    end = [e for e in events if event_name(e) == "mission_end"]
    if end and not cause and outcome != "success":
        cause = str(end[-1].get("cause", ""))
    outcome, cause = contact_outcome(outcome, cause, contacts, contacts_allowed)
    phases = phases_from_events(events, telemetry, read_goals(run_dir))
    summary = {
        "mission": mission, "scenario": scenario, "seed": seed, "mode": mode,
        "outcome": outcome, "cause": cause,
        "paper": bool(paper), "paper_overrides": paper_overrides or {},
        "overrides": list(overrides or []),
        "sim_time_s": sim_time_s, "wall_time_s": wall_time_s,
        "loop_wall_time_s": loop_wall_time_s,
        "sim_time_cap_s": sim_time_cap_s,
        "rtf": sim_time_s / loop_wall_time_s if loop_wall_time_s > 0 else 0.0,
        "phases": phases,
        "contacts": contacts, "contacts_allowed": bool(contacts_allowed),
        "fix_count": stats["fix_count"], "max_fix_gap_s": stats["max_fix_gap_s"],
        "fixes": stats["fixes"],
        "exit_codes": exit_codes or {},
        "cpus": sorted(cpus) if cpus else None,
        "run_dir": run_dir,
    }
    from run.why import explain
    why = explain(run_dir, summary, events, telemetry, fixes)
    summary["why"] = why
    why_path = os.path.join(run_dir, "why.json")
    if why is not None:
        with open(why_path, "w", encoding="utf-8") as fh:
            json.dump(why, fh, indent=2)
    elif os.path.exists(why_path):
        os.remove(why_path)
    with open(os.path.join(run_dir, "summary.json"), "w", encoding="utf-8") as fh:
        json.dump(summary, fh, indent=2)
    if figures and telemetry:
        draw_figures(run_dir, telemetry, fixes, summary)
    return summary


#: Poses closer than this share one label on Fig 8 ("2, 4"), m.
POSE_LABEL_MERGE_M = 0.05


def pose_labels(poses: list) -> list[tuple[float, float, str]]:
    """(X, Y, label) per distinct commanded position: poses at the same place
    (within `POSE_LABEL_MERGE_M`) share one label, their numbers in order."""
    groups: list[list] = []
    for i, (x, y, _psi) in enumerate(poses, 1):
        for g in groups:
            if math.hypot(g[0] - x, g[1] - y) < POSE_LABEL_MERGE_M:
                g[2].append(i)
                break
        else:
            groups.append([x, y, [i]])
    return [(x, y, ", ".join(str(i) for i in ids)) for x, y, ids in groups]


def read_tank(run_dir: str) -> dict | None:
    """The resolved scenario's ``[tank]`` of a run folder (``scenario.json``), or None."""
    try:
        with open(os.path.join(run_dir, "scenario.json"), encoding="utf-8") as fh:
            return json.load(fh)["resolved"]["tank"]
    except (OSError, ValueError, KeyError):
        return None


def phase_marks(ax, phases: list[dict], label: bool) -> None:
    """A vertical line at each phase's start (and its name, on top, if ``label``)."""
    for p in phases:
        ax.axvline(p["t_start"], color="0.6", lw=0.7, ls="--", zorder=0)
        if label:
            ax.text(p["t_start"], 1.0, " " + p["name"], transform=ax.get_xaxis_transform(),
                    rotation=90, va="top", ha="left", fontsize=7, color="0.35")


def draw_figures(run_dir: str, telemetry: list[dict], fixes: list[dict], summary: dict) -> None:
    """The paper's Figures 8 (poses and path in the tank), 9 (X^, Y^ with fixes),
    10 (the screw voltages and X), with the phase changes marked on 9 and 10."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle, Rectangle

    from view.scene import keep_out_radius

    t = [r["t"] for r in telemetry]
    col = lambda k: [r[k] for r in telemetry]  # noqa: E731
    phases = summary["phases"]

    fig, ax = plt.subplots(figsize=(6.4, 6.4))
    tank = read_tank(run_dir)
    if tank is not None:
        ax.add_patch(Rectangle((tank["y_min_m"], tank["x_min_m"]), tank["y_max_m"] - tank["y_min_m"],
                               tank["x_max_m"] - tank["x_min_m"], fill=False, lw=2, ec="k", label="tank walls"))
        ax.add_patch(Circle((0, 0), tank["cylinder_radius_m"], fc="0.6", ec="k", label="cylinder"))
        ax.add_patch(Circle((0, 0), keep_out_radius(tank), fill=False, ec="r", ls="--", label="keep-out"))
        ax.set_xlim(tank["y_min_m"] - 0.2, tank["y_max_m"] + 0.2)
        ax.set_ylim(tank["x_min_m"] - 0.2, tank["x_max_m"] + 0.2)
    else:
        ax.plot(0, 0, "o", ms=14, mfc="none", mec="r", label="cylinder")
    ax.plot(col("Y"), col("X"), lw=1, label="path (truth)")
    poses = [p["pose"] for p in phases if p.get("pose")]
    for x, y, psi in poses:
        ax.plot(y, x, "k^", ms=8)
        ax.arrow(y, x, 0.3 * math.sin(psi), 0.3 * math.cos(psi), head_width=0.06, color="k")
    for x, y, text in pose_labels(poses):
        ax.annotate(text, (y, x), textcoords="offset points", xytext=(6, 6))
    ax.set_xlabel("Y (m)")
    ax.set_ylabel("X (m)")
    ax.set_aspect("equal")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    ax.set_title(f"Fig 8: commanded poses and path ({summary['mission']})")
    fig.tight_layout()
    fig.savefig(os.path.join(run_dir, "fig8_poses.png"), dpi=90)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(9, 4.5))
    phase_marks(ax, phases, label=True)
    ax.plot(t, col("X_hat"), label="X^ (model)")
    ax.plot(t, col("Y_hat"), label="Y^ (model)")
    ax.plot(t, col("X"), ":", lw=0.8, label="X (truth)")
    ax.plot(t, col("Y"), ":", lw=0.8, label="Y (truth)")
    if fixes:
        ax.plot([f["t_detect"] for f in fixes], [f["X_v"] for f in fixes], "o", mfc="none", label="X_v (sonar)")
        ax.plot([f["t_detect"] for f in fixes], [f["Y_v"] for f in fixes], "*", label="Y_v (sonar)")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("position (m)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, ncol=3)
    ax.set_title("Fig 9: position response (dashed: phase changes)")
    fig.tight_layout()
    fig.savefig(os.path.join(run_dir, "fig9_position.png"), dpi=90)
    plt.close(fig)

    fig, (a1, a2) = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    phase_marks(a1, phases, label=True)
    phase_marks(a2, phases, label=False)
    a1.plot(t, col("v_ls"), label="v_ls (left screw)")
    a1.plot(t, col("v_rs"), "--", lw=0.9, label="v_rs (right screw)")
    a1.set_ylabel("screw voltage (V)")
    a1.grid(True, alpha=0.3)
    a1.legend(fontsize=8, loc="lower right")
    a2.plot(t, col("X_hat"), label="X^ (model)")
    a2.plot(t, col("X"), ":", label="X (truth)")
    if fixes:
        a2.plot([f["t_detect"] for f in fixes], [f["X_v"] for f in fixes], "o", mfc="none", label="X_v (sonar)")
    a2.set_xlabel("t (s)")
    a2.set_ylabel("X (m)")
    a2.grid(True, alpha=0.3)
    a2.legend(fontsize=8)
    a1.set_title("Fig 10: rear screw voltages v_ls (left), v_rs (right) and the longitudinal response")
    fig.tight_layout()
    fig.savefig(os.path.join(run_dir, "fig10_control.png"), dpi=90)
    plt.close(fig)


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) != 1:
        print("usage: python -m run.report RUN_DIR", file=sys.stderr)
        return 2
    run_dir = os.path.realpath(argv[0])
    try:
        with open(os.path.join(run_dir, "summary.json"), encoding="utf-8") as fh:
            old = json.load(fh)
    except (OSError, ValueError) as exc:
        print(f"report: {run_dir}: no readable summary.json to redo ({exc})", file=sys.stderr)
        return 2
    keep = {k: old[k] for k in ("mission", "scenario", "seed", "mode", "outcome", "cause",
                                "wall_time_s", "loop_wall_time_s")}
    for k in ("paper", "paper_overrides", "overrides", "contacts_allowed", "sim_time_cap_s"):
        if k in old:
            keep[k] = old[k]
    write_summary(run_dir, exit_codes=old.get("exit_codes"), **keep)
    return 0


if __name__ == "__main__":
    sys.exit(main())
