"""Faults on the in-process engine (``--engine inproc``): every one that still
applies ends the run safe, named, with readable logs and no process left.

The engine is one process (``engine`` in endpoints.json): killed or frozen,
it is named; the strategic level killed or frozen is named as on the
services engine. Ctrl-C and SIGTERM to the mission, a launcher killed with
SIGKILL, a failed gyro and a garbage sonar are tested on both engines in
tests/test_faults.py. docs/ENGINES.md lists which fault applies to which
engine.
"""

from __future__ import annotations

import json
import os
import signal

import pytest

#: they run whole missions (not in `make test-fast`)
pytestmark = [pytest.mark.process, pytest.mark.mission]

from test_faults import DETECT_S, alive, assert_logs_parse, assert_nothing_left, start_mission, wait_for_run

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
