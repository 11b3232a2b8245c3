"""Run one mission end to end: ``make mission MISSION=five_pose``.

The command line of the run supervisor (`run.supervisor.run`): the flags
make one `run.spec.RunSpec`, the supervisor checks the scenario and the
mission (a bad one is refused, exit status 2, before any service starts),
makes the run folder ``runs/<mission>-<seed>-<time>/`` and ``runs/latest``,
starts the world, tactical, execution and strategic levels, waits for the
mission's end and writes ``summary.json`` and the figures; this prints a
short summary. Exit status 0 only if the mission succeeded.

The world's time cap is the mission's budget plus the time the failure safe
state may need after it, unless the user sets one (``--max-sim-time-s``, or
the scenario key ``run.max_sim_time_s`` written in the scenario file or with
``--set``); a cap below the budget is refused before anything starts.
``--paper`` runs the paper's method exactly (config/paper_mode.toml). A run
with a contact (sim/world.py "Contacts") is never a success unless the
scenario sets ``tank.contacts = "allowed"``.
"""

from __future__ import annotations

import argparse
import os
import sys

from run.launcher import install_stop_signals
from run.spec import ENGINE, ENGINES, TRANSPORT, TRANSPORTS, RunSpec, SpecError
from run.supervisor import MissionRefused, run


def run_label(s: dict) -> str:
    """``seed 1, lockstep, paper mode, set sonar.range_noise_m=0.05``: what the header line shows."""
    parts = [f"seed {s['seed']}", s["mode"]]
    if s.get("paper"):
        parts.append("paper mode")
    if s.get("overrides"):
        parts.append("set " + " ".join(s["overrides"]))
    return ", ".join(parts)


def eq27_text(eq: dict | None) -> str:
    """``sigma x 0.070<0.08 y 0.026<0.08 psi 0.000<0.1, dwell 1/1``: eq 27 at a phase's exit."""
    if not eq or not eq.get("sigma") or not eq.get("sigma_o"):
        return ""
    sig, so = eq["sigma"], eq["sigma_o"]
    axes = " ".join(f"{k} {sig[k]:.3f}{'<' if sig[k] < so[k] else '>='}{so[k]:g}" for k in ("x", "y", "psi"))
    return f"; eq 27 sigma {axes}, dwell {eq.get('dwell')}/{eq.get('dwell_required')}"


def print_summary(s: dict) -> None:
    print(f"mission {s['mission']} on {s['scenario']} ({run_label(s)}): "
          f"{s['outcome'].upper()}" + (f" - {s['cause']}" if s.get("cause") else ""))
    contacts = s.get("contacts") or []
    print(f"  simulated {s['sim_time_s']:.1f} s in {s['wall_time_s']:.2f} s wall "
          f"(real-time factor {s.get('rtf', 0):.0f}), {s['fix_count']} fixes, "
          f"largest gap {s['max_fix_gap_s']:.1f} s, {len(contacts)} contact{'' if len(contacts) == 1 else 's'}"
          + (" (allowed)" if contacts and s.get("contacts_allowed") else ""))
    for p in s["phases"]:
        extra = ""
        if p.get("final_error_m") is not None:
            extra = f"  final error {100 * p['final_error_m']:.1f} cm, {p['final_error_rad']:.3f} rad"
            if p["outcome"] == "reached":
                extra += eq27_text(p.get("eq27"))
        print(f"  {p['name']:<12} {p['outcome']:<13} {p['t_start']:7.1f} -> {p['t_end']:7.1f} s{extra}")
    for c in contacts:
        print(f"  contact      {c['body']} with the {c['obstacle'].replace('_', ' ')} at {c['t']:.2f} s, "
              f"{c['speed_m_per_s']:.3f} m/s, impulse {c['impulse_N_s']:.2f} N s")
    if s.get("why"):
        print(f"  why: {s['why']['line']}")
    print(f"  run folder: {s['run_dir']}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--mission", default="five_pose", help="name in missions/ or a path to a .pl file")
    ap.add_argument("--scenario", default="paper_tank", help="name in sim/scenarios/ or a path")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--mode", choices=["lockstep", "realtime"], default="lockstep")
    ap.add_argument("--warp", type=float, default=1.0, help="realtime speed-up (simulated s per wall s)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="override a scenario key, e.g. sonar.range_noise_m=0.05")
    ap.add_argument("--paper", action="store_true",
                    help="the paper's method exactly (config/paper_mode.toml)")
    ap.add_argument("--max-sim-time-s", type=float, default=None,
                    help="cap on simulated time, s (default: the mission's budget plus the safe state's time)")
    ap.add_argument("--runs", default=None, help="runs folder (default: runs/)")
    ap.add_argument("--no-figures", action="store_true", help="skip the matplotlib figures")
    ap.add_argument("--no-fork-server", action="store_true",
                    help="start each Python service with python -m instead of forking it "
                         "from a server that has imported their modules")
    ap.add_argument("--transport", default=TRANSPORT, choices=TRANSPORTS,
                    help="how the services listen: auto (lockstep: ipc sockets in the run folder; "
                         "realtime: loopback TCP), ipc or tcp")
    ap.add_argument("--view", action="store_true",
                    help="serve the live web view of the run on loopback (its URL is printed)")
    ap.add_argument("--engine", default=ENGINE, choices=ENGINES,
                    help="services: a process per level (the default; real time, the console); "
                         "inproc: world, tactical and execution in one process (lockstep only)")
    ap.add_argument("--cpu", default="auto",
                    help="CPUs of the run's processes: auto (lockstep: the least busy CPU; "
                         "realtime: not pinned), none, or numbers such as 1 or 0,1")
    args = ap.parse_args(argv)
    from view.launch import ViewError
    install_stop_signals()
    try:
        spec = RunSpec(args.mission, args.scenario, args.seed, overrides=args.set, paper=args.paper,
                       mode=args.mode, warp=args.warp, max_sim_time_s=args.max_sim_time_s,
                       engine=args.engine, transport=args.transport, cpu=args.cpu,
                       fork_server=not args.no_fork_server, runs=args.runs, view=args.view,
                       figures=not args.no_figures)
        s = run(spec)
        print_summary(s)
    except (MissionRefused, SpecError) as exc:
        print(f"mission refused, nothing started:\n{exc}", file=sys.stderr)
        return 2
    except ViewError as exc:
        print(f"mission: {exc}", file=sys.stderr)
        return 1
    except BrokenPipeError:          # the reader of our summary went away (| head)
        sys.stdout = open(os.devnull, "w")
        return 1
    return 0 if s["outcome"] == "success" else 1


if __name__ == "__main__":
    sys.exit(main())
