"""Faults on the in-process engine (``--engine inproc``): every one that still
applies ends the run safe, named, with readable logs and no process left.

The engine is one process (``engine`` in endpoints.json): killed or frozen,
it is named; the strategic level killed or frozen is named as on the
services engine; Ctrl-C and SIGTERM to the mission, a launcher killed with
SIGKILL, a failed gyro and a garbage sonar behave as there
(tests/test_faults.py). docs/ENGINES.md lists which fault applies to which
engine.
"""

from __future__ import annotations

import json
import os
import signal

import pytest

from test_faults import (DETECT_S, alive, assert_logs_parse, assert_nothing_left, run_to_end, start_mission,
                         wait_for_run)
from tools.report import read_csv, read_events

ENGINE = ("--engine", "inproc")


@pytest.mark.parametrize("victim", ["engine", "strategic"])
@pytest.mark.parametrize("how", ["kill", "freeze"])
def test_a_killed_or_frozen_process_ends_the_run_safe_and_named(tmp_path, victim, how):
    import time
    runs = str(tmp_path / "runs")
    proc = start_mission(runs, *ENGINE)
    run_dir, pids = wait_for_run(runs, proc)
    assert sorted(pids) == ["engine", "strategic"]
    t0 = time.monotonic()
    os.kill(pids[victim], signal.SIGKILL if how == "kill" else signal.SIGSTOP)
    try:
        out, err = proc.communicate(timeout=30)
    finally:
        if how == "freeze" and alive(pids[victim]):
            os.kill(pids[victim], signal.SIGKILL)
    assert proc.returncode == 1, out + err
    assert time.monotonic() - t0 < DETECT_S + 5
    with open(os.path.join(run_dir, "summary.json"), encoding="utf-8") as fh:
        s = json.load(fh)
    assert s["outcome"] == "failure"
    if victim == "strategic" and how == "kill":
        assert "strategic" in s["cause"], s["cause"]
    else:
        word = "died" if how == "kill" else "frozen"
        assert f"process {word}: {victim}" in s["cause"], s["cause"]
    events = assert_logs_parse(run_dir)
    faults = [e for e in events if e.get("event") == "fault" and e.get("source") == "launcher"]
    assert faults and victim in faults[-1]["detail"]
    assert [e["outcome"] for e in events if e.get("event") == "mission_end"] == ["failure"]
    assert_nothing_left(pids)


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_ctrl_c_or_sigterm_to_the_mission_stops_cleanly(tmp_path, sig):
    runs = str(tmp_path / "runs")
    proc = start_mission(runs, *ENGINE)
    run_dir, pids = wait_for_run(runs, proc)
    proc.send_signal(sig)
    out, err = proc.communicate(timeout=30)
    assert proc.returncode == 1, out + err
    with open(os.path.join(run_dir, "summary.json"), encoding="utf-8") as fh:
        s = json.load(fh)
    assert s["outcome"] == "failure" and "interrupted" in s["cause"]
    events = assert_logs_parse(run_dir)
    assert [e["outcome"] for e in events if e.get("event") == "mission_end"] == ["failure"]
    assert_nothing_left(pids)


def test_a_launcher_killed_with_sigkill_leaves_a_readable_run_and_no_process(tmp_path):
    runs = str(tmp_path / "runs")
    proc = start_mission(runs, *ENGINE)
    run_dir, pids = wait_for_run(runs, proc)
    proc.kill()
    proc.communicate(timeout=10)
    assert_nothing_left(pids, timeout_s=10.0)
    events = assert_logs_parse(run_dir)
    assert events and events[0]["event"] == "phase_enter"


def test_a_failed_gyro_is_a_fault_and_the_vehicle_ends_safe(tmp_path):
    fail_at = 60.0
    proc, run_dir = run_to_end(str(tmp_path / "runs"), *ENGINE, "--set", 'sensors.gyro_fail_mode="nan"',
                               "--set", f"sensors.gyro_fail_at_s={fail_at}")
    assert proc.returncode == 1, proc.stdout + proc.stderr
    events = read_events(os.path.join(run_dir, "events.jsonl"))
    faults = [e for e in events if e.get("event") == "fault"]
    assert faults and "gyro" in faults[0]["detail"] and fail_at <= faults[0]["t"] <= fail_at + 0.5, faults
    tel = read_csv(os.path.join(run_dir, "telemetry.csv"))
    after = [r for r in tel if r["t"] > faults[0]["t"] + 0.2]
    assert after and all(r[k] == 0.0 for r in after for k in ("v_ls", "v_rs", "v_blr", "v_slr", "v_vert"))
    assert events[-1]["event"] == "mission_end" and events[-1]["outcome"] == "failure"


def test_a_garbage_sonar_makes_no_fix_and_the_mission_takes_its_recovery_path(tmp_path):
    proc, run_dir = run_to_end(str(tmp_path / "runs"), *ENGINE, "--mission", "lost_target",
                               "--scenario", "sonar_fail", "--set", 'sonar.fail_mode="garbage"')
    assert proc.returncode == 1, proc.stdout + proc.stderr
    fixes = read_csv(os.path.join(run_dir, "fixes.csv"))
    assert fixes and all(f["t_detect"] < 40.0 for f in fixes)
    with open(os.path.join(run_dir, "summary.json"), encoding="utf-8") as fh:
        trail = [(p["name"], p["outcome"]) for p in json.load(fh)["phases"]]
    assert ("pose1", "target_lost") in trail and trail[-1][0] == "abort", trail
