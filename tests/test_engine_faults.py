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

import pytest

#: they run whole missions (not in `make test-fast`)
pytestmark = [pytest.mark.process, pytest.mark.mission, pytest.mark.timeout(1800)]

from conftest import job_result, run_concurrently
from test_faults import CONCURRENT_RUNS, DETECT_S, assert_logs_parse, fault_jobs, kill_or_freeze_run

ENGINE = ("--engine", "inproc")


def _job(name: str, params: dict, runs: str):
    """The fault run of test ``name`` with ``params`` (tests/test_faults.py, `fault_jobs`)."""
    if name == "test_a_killed_or_frozen_process_ends_the_run_safe_and_named":
        return lambda: kill_or_freeze_run(runs, params["victim"], params["how"], *ENGINE, detect_s=30)
    return None


@pytest.fixture(scope="module")
def fault_runs(request):
    """The records of this module's fault runs, by test name (run a few at once)."""
    return run_concurrently(fault_jobs(request, _job), max_workers=CONCURRENT_RUNS)


@pytest.mark.parametrize("victim", ["engine", "strategic"])
@pytest.mark.parametrize("how", ["kill", "freeze"])
def test_a_killed_or_frozen_process_ends_the_run_safe_and_named(fault_runs, request, victim, how):
    r = job_result(fault_runs, request.node.name)
    out, err, run_dir = r["out"], r["err"], r["run_dir"]
    assert sorted(r["pids"]) == ["engine", "strategic"]
    assert r["returncode"] == 1, out + err
    assert r["elapsed"] < DETECT_S + 5
    s = r["summary"]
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
    assert not r["left"], f"processes left behind: {r['left']}"
