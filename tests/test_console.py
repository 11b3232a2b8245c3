"""``make console``: an ordinary swipl prompt driven through its standard input.
Each mission gets a fresh run of its own (run folder, services, the world's
clock from 0) and its summary.json and figures at its end; any number run one
after another; errors are one line; queries before the first fix say so; and no
process is left behind."""

from __future__ import annotations

import glob
import json
import os
import subprocess
import sys
import time

import pytest

from run.testing import ROOT, child_env

pytestmark = [pytest.mark.process, pytest.mark.mission]

# sleep(2) at warp 50 is 100 simulated s before the start: more than the dive's
# 60 s time limit, so a timer that counted from the world's start would fail it.
QUERIES = """\
sigma(S0).
mission_stop.
sleep(2).
mission_start(five_pose).
current_phase(P0), format("PHASE0 ~w~n", [P0]), sigma(S1).
mission_wait(O1), format("OUT1 ~q~n", [O1]).
mission_stop.
mission_start(station_keep).
sleep(2), current_phase(P), format("PHASE ~w~n", [P]).
vehicle_state(S), get_dict(t, S, T), format("STATE ~w~n", [T]).
mission_outcome(R), format("RUNNING ~w~n", [R]).
mission_stop.
mission_wait(O2), format("OUT2 ~q~n", [O2]).
mission_start(nope).
phoenix_help.
halt.
"""


def test_console_runs_missions_one_after_another_and_leaves_nothing(tmp_path):
    runs = str(tmp_path / "runs")
    proc = subprocess.run([sys.executable, "-m", "tools.console", "--warp", "50", "--runs", runs],
                          input=QUERIES, capture_output=True, text=True, cwd=ROOT, env=child_env(),
                          timeout=300)
    out = proc.stdout + proc.stderr
    assert proc.returncode == 0, out
    lines = out.splitlines()
    # the banner, the help, one-line errors, no backtrace
    assert any("phoenix_help" in x for x in proc.stderr.splitlines()[:10]), out
    assert any(x.strip().startswith("mission_start(+NameOrFile)") for x in lines), out
    assert "no mission was started yet" in out
    assert "no mission is running" in out
    assert "no mission nope" in out
    assert "ERROR: In:" not in out and "toplevel_call" not in out, out
    # before the first fix: said so
    assert "sigma: no fix yet" in out, out
    # the first mission: timers from its own start, whatever the wait before it
    assert "OUT1 success" in lines, out
    state = [float(x.split()[1]) for x in lines if x.startswith("STATE ")]
    assert state and state[0] > 10.0                   # the second run's clock runs
    assert "RUNNING running" in lines
    assert [x for x in lines if x.startswith("OUT2 ")][0].startswith("OUT2 failure(") and "abort" in out
    # two runs, each with its own folder, summary.json and figures
    folders = {os.path.basename(d).split("-")[0]: d for d in glob.glob(os.path.join(runs, "*-1-*"))}
    assert set(folders) == {"five_pose", "station_keep"}, folders
    for name, d in folders.items():
        with open(os.path.join(d, "summary.json"), encoding="utf-8") as fh:
            s = json.load(fh)
        assert s["mission"] == name and s["mode"] == "realtime"
        assert os.path.isfile(os.path.join(d, "fig8_poses.png"))
        with open(os.path.join(d, "events.jsonl"), encoding="utf-8") as fh:
            first = json.loads(fh.readline())
        assert first["event"] == "phase_enter" and first["phase"] == "dive" and first["t"] < 1.0, first
    with open(os.path.join(folders["five_pose"], "summary.json"), encoding="utf-8") as fh:
        s = json.load(fh)
    assert s["outcome"] == "success" and [p["name"] for p in s["phases"]][:2] == ["dive", "search"]
    # nothing left behind
    pids = []
    for d in folders.values():
        with open(os.path.join(d, "endpoints.json"), encoding="utf-8") as fh:
            pids += list(json.load(fh)["pids"].values())
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline and any(os.path.exists(f"/proc/{p}") for p in pids):
        time.sleep(0.05)
    assert not [p for p in pids if os.path.exists(f"/proc/{p}")]
