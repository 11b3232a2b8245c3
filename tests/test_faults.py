"""Every failure ends safe and loses nothing: a process killed or frozen
mid-mission, Ctrl-C and SIGTERM to the mission, a launcher killed with SIGKILL.

Each test has its own run of ``python -m tools.mission`` on a mission that
lasts (`LONG_MISSION`: reach a pose, then keep station on it for 3000 s), which
waits until the run is well under way (telemetry rows written) and injects
the fault, and checks: the mission exits non-zero, the cause names the
process, ``events.jsonl`` records it, every log parses up to its last row,
and no process of the run is left. The runs are made a few at once by the
module's fixture `fault_runs` (they mostly wait on the wall clock); each test
asserts on its own.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import pytest

from run.testing import ROOT, child_env
from conftest import LONG_MISSION, job_result, run_concurrently, run_progress
from run.spec import MAX_WALL_TIME_S, STALL_TIMEOUT_S
from run.report import read_csv, read_events

#: the timeout: a guard (pyproject.toml) that here also covers the module's
#: fixture, which makes every fault run of the module (a few at once)
pytestmark = [pytest.mark.process, pytest.mark.mission, pytest.mark.timeout(1800)]

#: Rows of telemetry to wait for before injecting (a few simulated seconds in).
WARM_ROWS = 300

#: Upper bound on detection plus shutdown, wall seconds: the launcher waits
#: up to STALL_TIMEOUT_S for the world's status, then pings each service for
#: up to half that (run/supervisor.py), and stops every process; loose, so that
#: a loaded machine passes, but far below the run's wall-clock limit.
DETECT_S = 3 * STALL_TIMEOUT_S + 20.0


def start_mission(runs: str, *extra: str) -> subprocess.Popen:
    """`LONG_MISSION` started with ``extra`` options, its output piped."""
    return subprocess.Popen([sys.executable, "-m", "tools.mission", "--runs", runs, "--no-figures",
                             "--mission", LONG_MISSION, *extra],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT,
                            env=child_env())


def wait_for_run(runs: str, proc: subprocess.Popen, rows: int = WARM_ROWS,
                 timeout_s: float = 120.0) -> tuple[str, dict]:
    """The run folder and the pids of its processes, once ``rows`` ticks are logged."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            out, err = proc.communicate()
            raise AssertionError(f"the mission ended before the fault was injected: {out} {err}")
        dirs = [d for d in os.listdir(runs) if d != "latest"] if os.path.isdir(runs) else []
        if dirs:
            run_dir = os.path.join(runs, dirs[0])
            pids, n = run_progress(run_dir)
            if n > rows and "strategic" in pids:
                return run_dir, pids
        time.sleep(0.05)
    raise AssertionError("the mission did not get under way")


def alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # a zombie is gone for our purposes
    try:
        with open(f"/proc/{pid}/stat", encoding="utf-8") as fh:
            return fh.read().split(") ")[1][0] != "Z"
    except OSError:
        return False


def assert_logs_parse(run_dir: str) -> list[dict]:
    tel = read_csv(os.path.join(run_dir, "telemetry.csv"))
    assert len(tel) >= WARM_ROWS      # every row logged before the fault (the wait counted the header too)
    ts = [r["t"] for r in tel]
    assert ts == sorted(ts)
    read_csv(os.path.join(run_dir, "sonar.csv"))
    read_csv(os.path.join(run_dir, "fixes.csv"))
    return read_events(os.path.join(run_dir, "events.jsonl"))


# -- the fault runs -------------------------------------------------------------
#
# Every run below mostly waits on the wall clock (the stall limit, the pings,
# the shutdown), so the module runs them a few at a time (`fault_runs`: one
# job per selected test, `conftest.run_concurrently`) and each test asserts on
# the record of its own run. Each job makes the same run, injects the same
# fault with the same timeouts and measures the same things as when the test
# ran it alone; what waits for the processes to be gone (`left_after`) is
# measured in the job, right after the run ended, with the same bound.

#: Fault runs at once: their waits overlap; their compute (a few seconds of
#: CPU each) shares the machine as before.
CONCURRENT_RUNS = 4


def left_after(pids: dict, timeout_s: float = 5.0) -> dict:
    """The processes of ``pids`` still alive ``timeout_s`` after the call
    (killed, so that nothing is left behind either way)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and any(alive(p) for p in pids.values()):
        time.sleep(0.05)
    left = {n: p for n, p in pids.items() if alive(p)}
    for p in left.values():
        os.kill(p, signal.SIGKILL)
    return left


def _summary(run_dir: str) -> dict | None:
    path = os.path.join(run_dir, "summary.json")
    if not os.path.exists(path):
        return None
    with open(path, encoding="utf-8") as fh:
        return json.load(fh)


def kill_or_freeze_run(runs: str, victim: str, how: str, *extra: str, detect_s: float = DETECT_S) -> dict:
    """A mission under way, ``victim`` killed or frozen (SIGKILL or SIGSTOP):
    its exit status, output, the wall s from the fault to the exit, summary,
    the processes left after it."""
    proc = start_mission(runs, *extra)
    run_dir, pids = wait_for_run(runs, proc)
    t0 = time.monotonic()
    os.kill(pids[victim], signal.SIGKILL if how == "kill" else signal.SIGSTOP)
    try:
        out, err = proc.communicate(timeout=detect_s)
    finally:
        if how == "freeze" and alive(pids[victim]):
            os.kill(pids[victim], signal.SIGKILL)
        if proc.poll() is None:
            proc.kill()
    elapsed = time.monotonic() - t0
    return {"returncode": proc.returncode, "out": out, "err": err, "elapsed": elapsed, "run_dir": run_dir,
            "pids": pids, "summary": _summary(run_dir), "left": left_after(pids)}


def signal_run(runs: str, sig: int, engine: str) -> dict:
    """A mission under way, ``sig`` sent to the mission itself."""
    proc = start_mission(runs, "--engine", engine)
    run_dir, pids = wait_for_run(runs, proc)
    proc.send_signal(sig)
    try:
        out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    return {"returncode": proc.returncode, "out": out, "err": err, "run_dir": run_dir, "pids": pids,
            "summary": _summary(run_dir), "left": left_after(pids)}


def launcher_killed_run(runs: str, engine: str) -> dict:
    """A mission under way, the launcher killed with SIGKILL."""
    proc = start_mission(runs, "--engine", engine)
    run_dir, pids = wait_for_run(runs, proc)
    proc.kill()
    proc.communicate(timeout=10)
    # the children get SIGTERM from the kernel when their parent dies
    return {"run_dir": run_dir, "pids": pids, "left": left_after(pids, timeout_s=10.0)}


def run_to_end(runs: str, *args: str) -> tuple[subprocess.CompletedProcess, str]:
    proc = subprocess.run([sys.executable, "-m", "tools.mission", "--runs", runs, "--no-figures", *args],
                          capture_output=True, text=True, cwd=ROOT, env=child_env(), timeout=300)
    run_dir = os.path.realpath(os.path.join(runs, "latest"))
    return proc, run_dir


def _job(name: str, params: dict, runs: str):
    """The fault run of test ``name`` (its function name) with ``params`` (its parameters)."""
    if name == "test_a_killed_or_frozen_process_ends_the_run_safe_and_named":
        return lambda: kill_or_freeze_run(runs, params["victim"], params["how"])
    if name == "test_ctrl_c_or_sigterm_to_the_mission_stops_cleanly":
        return lambda: signal_run(runs, params["sig"], params["engine"])
    if name == "test_a_launcher_killed_with_sigkill_leaves_a_readable_run_and_no_process":
        return lambda: launcher_killed_run(runs, params["engine"])
    if name == "test_a_failed_gyro_is_a_fault_and_the_vehicle_ends_safe":
        return lambda: run_to_end(runs, "--engine", params["engine"],
                                  "--set", f'sensors.gyro_fail_mode="{params["mode"]}"',
                                  "--set", f"sensors.gyro_fail_at_s={GYRO_FAIL_AT_S}")
    if name == "test_a_garbage_sonar_makes_no_fix_and_the_mission_takes_its_recovery_path":
        return lambda: run_to_end(runs, "--engine", params["engine"], "--mission", "lost_target",
                                  "--scenario", "sonar_fail", "--set", 'sonar.fail_mode="garbage"')
    return None


def fault_jobs(request, make_job) -> dict:
    """One job per test of this module selected in the session that
    ``make_job(function name, parameters, runs folder)`` has a run for,
    keyed by the test's name; the longest waits (freezes) first."""
    jobs = {}
    items = [it for it in request.session.items if getattr(it, "module", None) is request.module]
    items.sort(key=lambda it: getattr(it, "callspec", None) is None
               or it.callspec.params.get("how") != "freeze")
    for it in items:
        params = it.callspec.params if hasattr(it, "callspec") else {}
        runs = str(request.getfixturevalue("tmp_path_factory").mktemp("fault"))
        job = make_job(it.originalname, params, os.path.join(runs, "runs"))
        if job is not None:
            jobs[it.name] = job
    return jobs


@pytest.fixture(scope="module")
def fault_runs(request):
    """The records of this module's fault runs, by test name (run a few at once)."""
    return run_concurrently(fault_jobs(request, _job), max_workers=CONCURRENT_RUNS)


@pytest.mark.parametrize("victim", ["execution", "tactical", "sim", "strategic"])
@pytest.mark.parametrize("how", ["kill", "freeze"])
def test_a_killed_or_frozen_process_ends_the_run_safe_and_named(fault_runs, request, victim, how):
    r = job_result(fault_runs, request.node.name)
    out, err, run_dir = r["out"], r["err"], r["run_dir"]
    assert r["returncode"] == 1, out + err
    assert r["elapsed"] < DETECT_S < MAX_WALL_TIME_S, r["elapsed"]
    s = r["summary"]
    assert s["outcome"] == "failure"
    if victim == "strategic" and how == "kill":
        assert "strategic" in s["cause"]
    else:
        word = "died" if how == "kill" else "frozen"
        assert f"{word}: {victim}" in s["cause"] or f"process {word}: {victim}" in s["cause"], s["cause"]
    events = assert_logs_parse(run_dir)
    faults = [e for e in events if e.get("event") == "fault" and e.get("source") == "launcher"]
    assert faults and victim in faults[-1]["detail"]
    ends = [e for e in events if e.get("event") == "mission_end"]
    assert len(ends) == 1 and ends[0]["outcome"] == "failure"
    assert "FAILURE" in out
    assert not r["left"], f"processes left behind: {r['left']}"


#: The engines the faults below apply to alike (docs/ENGINES.md): each test runs on both.
ENGINES = ("services", "inproc")


@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_ctrl_c_or_sigterm_to_the_mission_stops_cleanly(fault_runs, request, sig, engine):
    r = job_result(fault_runs, request.node.name)
    assert r["returncode"] == 1, r["out"] + r["err"]
    s = r["summary"]
    assert s is not None, r["out"] + r["err"]
    assert s["outcome"] == "failure" and "interrupted" in s["cause"], (s, r["out"] + r["err"])
    events = assert_logs_parse(r["run_dir"])
    assert [e["outcome"] for e in events if e.get("event") == "mission_end"] == ["failure"], events[-3:]
    assert not r["left"], f"processes left behind: {r['left']}"


@pytest.mark.parametrize("engine", ENGINES)
def test_a_launcher_killed_with_sigkill_leaves_a_readable_run_and_no_process(fault_runs, request, engine):
    r = job_result(fault_runs, request.node.name)
    assert not r["left"], f"processes left behind: {r['left']}"
    events = assert_logs_parse(r["run_dir"])
    assert events and events[0]["event"] == "phase_enter"


#: When the gyro fails in the gyro tests, simulated s.
GYRO_FAIL_AT_S = 60.0


@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.parametrize("mode, detail", [("nan", "not finite"), ("frozen", "frozen")])
def test_a_failed_gyro_is_a_fault_and_the_vehicle_ends_safe(fault_runs, request, mode, detail, engine):
    fail_at = GYRO_FAIL_AT_S
    proc, run_dir = job_result(fault_runs, request.node.name)
    assert proc.returncode == 1, proc.stdout + proc.stderr
    events = read_events(os.path.join(run_dir, "events.jsonl"))
    faults = [e for e in events if e.get("event") == "fault"]
    assert faults and "gyro" in faults[0]["detail"] and detail in faults[0]["detail"], faults
    assert faults[0]["t"] >= fail_at
    if mode == "nan":
        assert faults[0]["t"] <= fail_at + 0.5        # the next tick or two
    tel = read_csv(os.path.join(run_dir, "telemetry.csv"))
    after = [r for r in tel if r["t"] > faults[0]["t"] + 0.2]
    assert after and all(r[k] == 0.0 for r in after for k in ("v_ls", "v_rs", "v_blr", "v_slr", "v_vert"))
    assert events[-1]["event"] == "mission_end" and events[-1]["outcome"] == "failure"


@pytest.mark.parametrize("engine", ENGINES)
def test_a_garbage_sonar_makes_no_fix_and_the_mission_takes_its_recovery_path(fault_runs, request, engine):
    proc, run_dir = job_result(fault_runs, request.node.name)
    assert proc.returncode == 1, proc.stdout + proc.stderr
    fail_at = 40.0                                     # sim/scenarios/sonar_fail.toml
    fixes = read_csv(os.path.join(run_dir, "fixes.csv"))
    assert fixes and all(f["t_detect"] < fail_at for f in fixes), [f["t_detect"] for f in fixes]
    with open(os.path.join(run_dir, "summary.json"), encoding="utf-8") as fh:
        trail = [(p["name"], p["outcome"]) for p in json.load(fh)["phases"]]
    assert ("pose1", "target_lost") in trail and trail[-1][0] == "abort", trail


class _FakeLauncher:
    """Stands in for run.launcher.Launcher in `monitor`: ``sim`` dies while
    the launcher's status request to it is waiting (then times out)."""

    def __init__(self):
        self.sim_dead = False

    def alive(self):
        return {"execution": True, "tactical": True, "sim": not self.sim_dead, "strategic": True}

    def request(self, name, msg_type, timeout_s=5.0, **fields):
        assert (name, msg_type) == ("sim", "status")
        self.sim_dead = True              # killed while we wait for its answer
        raise TimeoutError("no reply")

    def ping(self, name, timeout_s=2.0, retries=2):
        if name == "sim" and self.sim_dead:
            from run.launcher import LaunchError
            raise LaunchError("no pong")
        return {"type": "pong"}

    def tail_log(self, name, lines=5):
        return "(log)"


class _Running:
    def poll(self):
        return None


def test_a_process_that_dies_during_a_status_request_is_named_dead_not_frozen():
    """The race that a real kill hits now and then: the world dies while the
    launcher waits for its status answer; the cause must say died, not frozen."""
    from run.supervisor import monitor
    cause = monitor(_FakeLauncher(), _Running(), time.monotonic() + 30, stall_timeout_s=0.2)
    assert cause.startswith("process died: sim"), cause
