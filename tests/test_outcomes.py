"""Honest outcomes, end to end (``python -m tools.mission`` on the real processes).

- a contact with a wall is a fault: five_pose, which touches the east wall on
  the way to pose 1 today, fails with the contact as its cause, and a mission
  that drives into the wall on purpose and routes the contact still does not
  succeed, unless the scenario allows contacts;
- the cause in summary.json and the printed line is the executive's, and the
  run folder's why.json explains it;
- the world's time cap follows the mission's budget; a cap below it is refused;
- a pose inside the cylinder's keep-out circle is refused with file and line;
- the overrides are in the header line and in summary.json, ``make mission``
  passes SET= and PAPER=;
- simulated times in the files are the exact decimals of their counts;
- the regression and campaign reports carry the cause and count the contacts.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from run.testing import ROOT, child_env
from run.report import read_csv, read_events

pytestmark = [pytest.mark.process, pytest.mark.mission]

INTO_WALL = os.path.join(ROOT, "tests", "missions", "into_wall.pl")
#: The scenario override that allows contacts (tank.contacts, sim/scenario.py).
ALLOW_CONTACTS = ["--set", 'tank.contacts="allowed"']
#: The whole runs here are not about the services or their processes: one process for
#: the three levels (docs/ENGINES.md; the same logs, tests/test_engine.py).
INPROC = ["--engine", "inproc"]


def run(runs: str, *args: str) -> tuple[subprocess.CompletedProcess, str | None, dict | None]:
    """Run a mission; return the process, its run folder and its summary (None if none)."""
    os.makedirs(runs, exist_ok=True)
    before = set(os.listdir(runs))
    proc = subprocess.run([sys.executable, "-m", "tools.mission", "--runs", runs, "--no-figures", *args],
                          capture_output=True, text=True, cwd=ROOT, env=child_env(), timeout=600)
    made = sorted(set(os.listdir(runs)) - before - {"latest"})
    if not made:
        return proc, None, None
    run_dir = os.path.join(runs, made[-1])
    with open(os.path.join(run_dir, "summary.json"), encoding="utf-8") as fh:
        return proc, run_dir, json.load(fh)


#: five_pose in paper mode on strong_lag, in process (conftest.py `shared_runs`; also
#: tests/test_paper_mode.py's run on strong_lag).
PAPER_STRONG_LAG = ("--mission", "five_pose", "--paper", "--scenario", "strong_lag",
                    "--set", "sonar.range_noise_m=0.01", "--engine", "inproc")


@pytest.fixture(scope="module")
def five_pose_contact(shared_runs):
    """five_pose in paper mode on strong_lag (the old plant, a = 0.05: docs/CALIBRATION.md),
    contacts a fault (the default), with an override that changes nothing
    (sonar.range_noise_m at its default) to see it reported: the paper's set-point
    step overshoots pose 1 and the head touches the east wall. On the in-process
    engine: nothing here is about the processes, and its logs are the services' bytes."""
    return shared_runs.mission(*PAPER_STRONG_LAG)


def test_five_pose_touching_the_east_wall_is_a_failure_with_the_contact_as_cause(five_pose_contact):
    # the paper's method (set-point step, no lag in the model) overshoots pose 1 in X
    proc, run_dir, s = five_pose_contact
    assert proc.returncode == 1, proc.stdout + proc.stderr
    c = s["contacts"][0]
    assert (c["body"], c["obstacle"]) == ("head", "east_wall")
    assert s["outcome"] == "failure" and s["cause"] == f"contact: east wall at {c['t']!r} s (head)"
    assert c["speed_m_per_s"] > 0 and c["impulse_N_s"] > 0
    # the head is held at the bumper: X + x_s = 2.96 - 0.05
    assert c["X"] + 0.5 == pytest.approx(2.91, abs=1e-9)
    # the executive logged it and took the fault path (pose1 does not route contact)
    events = read_events(os.path.join(run_dir, "events.jsonl"))
    ev = [e for e in events if e["event"] == "contact"]
    assert ev and ev[0]["t"] == c["t"] and ev[0]["routed"] == "fault" and ev[0]["obstacle"] == "east_wall"
    assert [(p["name"], p["outcome"]) for p in s["phases"]][2:] == [("pose1", "fault"), ("abort", "reached")]
    assert events[-1]["event"] == "mission_end" and events[-1]["cause"] == s["cause"]
    # printed: the cause in the header line, the contact counted and listed, the why line
    out = proc.stdout.splitlines()
    assert out[0].endswith(f"FAILURE - {s['cause']}")
    assert "1 contact" in out[1]
    assert any(ln.strip().startswith("contact      head with the east wall") for ln in out)
    why = json.load(open(os.path.join(run_dir, "why.json"), encoding="utf-8"))
    assert why["cause"] == s["cause"] and why["line"].startswith(s["cause"])
    assert any(ln.strip() == f"why: {why['line']}" for ln in out)
    # the contacts.csv of the world is the record
    assert read_csv(os.path.join(run_dir, "contacts.csv"))[0]["t"] == c["t"]


def test_overrides_are_in_the_header_line_and_the_summary(five_pose_contact):
    proc, _, s = five_pose_contact
    assert s["overrides"] == ["sonar.range_noise_m=0.01"] and s["paper"] is True and s["paper_overrides"]
    assert proc.stdout.splitlines()[0].startswith(
        "mission five_pose on strong_lag (seed 1, lockstep, paper mode, set sonar.range_noise_m=0.01): ")


def test_simulated_times_in_the_files_are_exact_decimals(five_pose_contact):
    _, run_dir, _ = five_pose_contact

    def decimals(x: float) -> int:
        text = repr(float(x))
        return len(text.split(".")[1]) if "." in text and "e" not in text else 99

    tel = read_csv(os.path.join(run_dir, "telemetry.csv"))
    assert [r["t"] for r in tel] == [round(k / 10, 1) for k in range(len(tel))]
    assert all(decimals(r["t"]) <= 1 for r in read_csv(os.path.join(run_dir, "sonar.csv")))
    assert all(decimals(r["t"]) <= 2 for r in read_csv(os.path.join(run_dir, "contacts.csv")))
    assert all(decimals(f["t_applied"]) <= 1 for f in read_csv(os.path.join(run_dir, "fixes.csv")))
    ticks = [e["t"] for e in read_events(os.path.join(run_dir, "events.jsonl")) if e["event"] == "phase_enter"]
    assert ticks and all(decimals(t) <= 2 for t in ticks)


def test_a_mission_driving_into_the_wall_on_purpose(tmp_path):
    """The contact is routed back and the executive ends in success; the run is still a
    failure (never a success with a contact), unless the scenario allows contacts."""
    # paper mode: its set-point step overshoots the pose into the wall
    proc, run_dir, s = run(str(tmp_path / "a"), "--mission", INTO_WALL, "--paper", *INPROC)
    assert proc.returncode == 1, proc.stdout + proc.stderr
    trace = [(p["name"], p["outcome"]) for p in s["phases"]]
    assert trace[2] == ("wall", "contact") and trace[3][0] == "back" and trace[-1] == ("finish", "reached")
    ends = [e for e in read_events(os.path.join(run_dir, "events.jsonl")) if e["event"] == "mission_end"]
    assert ends[-1]["outcome"] == "success"                # the executive's view: routed, reached
    c = s["contacts"][0]
    assert (c["body"], c["obstacle"]) == ("head", "east_wall")
    assert s["outcome"] == "failure" and s["cause"] == f"contact: east wall at {c['t']!r} s (head)"
    ev = [e for e in read_events(os.path.join(run_dir, "events.jsonl")) if e["event"] == "contact"]
    assert ev[0]["routed"] == "contact"
    proc, run_dir, s = run(str(tmp_path / "b"), "--mission", INTO_WALL, "--paper", *ALLOW_CONTACTS, *INPROC)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert s["outcome"] == "success" and s["contacts_allowed"] and s["contacts"]
    assert "(allowed)" in proc.stdout.splitlines()[1]
    ev = [e for e in read_events(os.path.join(run_dir, "events.jsonl")) if e["event"] == "contact"]
    assert ev and all(e["routed"] == "logged" for e in ev)


def test_reports_carry_the_cause_and_count_the_contacts(five_pose_contact, tmp_path):
    from tools import campaign, regress
    _, run_dir, s = five_pose_contact
    small = {k: v for k, v in s.items() if k != "fixes"}
    result = {"summary": small, "run_dir": run_dir, "outcome": s["outcome"], "cause": s["cause"],
              "command": "x", "id": "r0", "spec": {"seed": 1}, "drawn": {}, "host": "h"}
    case = regress.load_case(os.path.join(regress.CASES_DIR, "five_pose_paper_tank.toml"))
    v = regress.check_case(case, result)
    assert v["cause"] == s["cause"] and v["contacts"] == 1
    table = regress.table_markdown([v])
    assert f"failure ({s['cause']})" in table and "| 1 |" in table
    assert regress.metrics(small)["contacts"] == 1
    out = tmp_path / "camp"
    (out / "results").mkdir(parents=True)
    (out / "results" / "r0.json").write_text(json.dumps(result))
    rep = campaign.make_report({"name": "c", "mission": "five_pose", "scenario": "paper_tank"}, str(out),
                               [{"id": "r0"}])
    assert rep["causes"] == {s["cause"]: 1} and rep["contacts"] == 1 and rep["runs_with_contacts"] == 1
    assert rep["failures"][0]["cause"] == s["cause"] and rep["failures"][0]["contacts"] == 1
    campaign.write_report(rep, str(out))
    md = (out / "report.md").read_text()
    assert f"| {s['cause']} | 1 |" in md and "Contacts with a wall or the cylinder: 1 in 1 runs." in md


def test_the_time_cap_follows_the_budget(tmp_path):
    """A mission longer than the scenario's default cap (run.max_sim_time_s, 1500 s) runs
    to its end: the cap is its budget plus the safe state's time (60 + 1 s) plus 5 s."""
    m = tmp_path / "long_wait.pl"
    m.write_text("mission(long_wait, [budget(1600)]).\ninitial(w).\n"
                 "phase(w, wait(1550), [], [reached -> success, fault -> failure]).\n")
    proc, _, s = run(str(tmp_path / "runs"), "--mission", str(m), *ALLOW_CONTACTS, *INPROC)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert s["sim_time_cap_s"] == 1600 + 61 + 5
    assert 1550 <= s["sim_time_s"] < 1560


def test_a_cap_below_the_budget_is_refused_before_anything_starts(tmp_path):
    proc, run_dir, _ = run(str(tmp_path / "runs"), "--mission", "five_pose", "--max-sim-time-s", "100")
    assert proc.returncode == 2 and run_dir is None
    assert "100.0 s" in proc.stderr and "budget (2400.0 s)" in proc.stderr
    proc, run_dir, _ = run(str(tmp_path / "runs"), "--mission", "five_pose", "--set", "run.max_sim_time_s=1000")
    assert proc.returncode == 2 and run_dir is None
    assert "run.max_sim_time_s (1000.0 s" in proc.stderr and "budget (2400.0 s)" in proc.stderr


def test_sim_time_cap_closed_cases():
    from sim.scenario import load_scenario
    from run.supervisor import MissionRefused, sim_time_cap
    sc = load_scenario("paper_tank")
    info = {"budget": 2400.0, "safe_time_s": 61.0}
    assert sim_time_cap(sc, info) == 2466.0
    assert sim_time_cap(sc, {"budget": None, "safe_time_s": 61.0}) == 1500.0     # the scenario's default
    assert sim_time_cap(sc, info, 2400.0) == 2400.0                           # the user's, at the budget
    with pytest.raises(MissionRefused, match=r"2399.0 s.*budget \(2400.0 s\)"):
        sim_time_cap(sc, info, 2399.0)
    sc2 = load_scenario("paper_tank", {"run.max_sim_time_s": 3000.0})
    assert sim_time_cap(sc2, info) == 3000.0


def test_a_pose_inside_the_cylinders_keep_out_is_refused_with_file_and_line(tmp_path):
    m = tmp_path / "inside.pl"
    m.write_text("mission(inside, []).\ninitial(p).\n"
                 "phase(p, pose(0.05, 0.0, 0.0), [],\n"
                 "      [reached -> success, target_lost -> failure, fault -> failure]).\n")
    proc, run_dir, _ = run(str(tmp_path / "runs"), "--mission", str(m))
    assert proc.returncode == 2 and run_dir is None
    assert f"{m}:3: pose (0.0500, 0.0000, 0.0000 rad) is inside the cylinder's keep-out circle" in proc.stderr


def test_make_mission_passes_set_and_paper():
    res = subprocess.run(["make", "-n", "mission", "SET=sonar.range_noise_m=0.02 tank.contacts=\"allowed\"",
                          "PAPER=1"], capture_output=True, text=True, cwd=ROOT, timeout=60)
    line = next(ln for ln in res.stdout.replace("\\\n", " ").splitlines() if "tools.mission" in ln)
    assert "--set 'sonar.range_noise_m=0.02' --set 'tank.contacts=\"allowed\"'" in line
    assert line.rstrip().endswith("--paper")
    assert line.split()[0] == ".venv/bin/python"           # no activated venv needed


def test_the_tactical_level_passes_a_contact_on_as_an_event():
    from tactical.navigator import TacticalNavigator
    nav = TacticalNavigator()
    nav.on_sonar({"t": 3.1, "ping_t": [], "ping_bearing": [], "ping_range": [], "ping_psi": []})
    nav.on_contact({"t": 3.06, "body": "head", "obstacle": "cylinder", "speed": 0.05, "impulse": 10.25,
                    "X": -0.75, "Y": 0.0})
    est = {"t": 3.1, "X_hat": 0.0, "Y_hat": 0.0, "u_hat": 0.0, "v_hat": 0.0, "psi": 0.0, "r": 0.0,
           "depth": 0.4, "fixes": 0, "fault": ""}
    _, events = nav.on_estimate(est)
    contact = [e for e in events if e["kind"] == "contact"]
    assert len(contact) == 1 and contact[0]["t"] == 3.06
    assert contact[0]["detail"] == "body=head obstacle=cylinder speed_m_s=0.0500 impulse_N_s=10.2500"
    _, events = nav.on_estimate(est)
    assert not [e for e in events if e["kind"] == "contact"]          # handed over once
