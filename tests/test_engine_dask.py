"""A campaign on a Dask cluster of separate processes gives the local pool's results.

The test starts ``dask scheduler`` and two ``dask worker`` processes itself,
on loopback (not a LocalCluster inside the test process), runs a small
campaign through ``tools.campaign --address``-style submission, runs the same
spec on the local process pool, and compares every run: outcome, cause, phases,
fixes and the bytes of its logs. Both use the default batch engine (inproc).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import pytest

distributed = pytest.importorskip("distributed")

#: they run whole missions (not in `make test-fast`)
pytestmark = [pytest.mark.process, pytest.mark.mission]

from run.testing import ROOT, child_env  # noqa: E402
from test_campaign import tiny_spec  # noqa: E402
from tools import campaign  # noqa: E402

SPEC = tiny_spec("dask_vs_pool", 20, 5)
#: Summary keys that depend on where and how fast a run went, not on what it did.
VOLATILE = {"wall_time_s", "loop_wall_time_s", "rtf", "cpus", "run_dir", "exit_codes"}
LOGS = ("telemetry.csv", "sonar.csv", "fixes.csv", "events.jsonl")
DASK = os.path.join(os.path.dirname(sys.executable), "dask")


def _start(argv: list[str], log) -> subprocess.Popen:
    return subprocess.Popen(argv, cwd=ROOT, env=child_env(), stdout=log, stderr=subprocess.STDOUT,
                            stdin=subprocess.DEVNULL, start_new_session=True)


def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGTERM)
        try:
            proc.wait(15)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(5)


@pytest.fixture
def cluster(tmp_path):
    """(scheduler address, worker pids): a scheduler and two one-thread workers
    as separate processes on 127.0.0.1."""
    if not os.path.exists(DASK):
        pytest.skip("the dask command is not installed")
    sched_file = tmp_path / "scheduler.json"
    log = open(tmp_path / "dask.log", "w", encoding="utf-8")
    procs = [_start([DASK, "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                     "--scheduler-file", str(sched_file)], log)]
    try:
        deadline = time.monotonic() + 60
        while not sched_file.exists() or not sched_file.read_text().strip():
            assert procs[0].poll() is None and time.monotonic() < deadline, (tmp_path / "dask.log").read_text()
            time.sleep(0.1)
        time.sleep(0.2)                          # the file is written in one go, but be sure it is whole
        address = json.loads(sched_file.read_text())["address"]
        assert address.startswith("tcp://127.0.0.1:")
        for _ in range(2):
            procs.append(_start([DASK, "worker", address, "--nthreads", "1", "--nworkers", "1", "--no-nanny",
                                 "--host", "127.0.0.1", "--no-dashboard"], log))
        with distributed.Client(address, timeout=60) as c:
            c.wait_for_workers(2, timeout=120)
            pids = set(c.run(os.getpid).values())
        yield address, pids
    finally:
        for p in reversed(procs):
            _stop(p)
        log.close()


def _comparable(result: dict) -> dict:
    s = {k: v for k, v in (result.get("summary") or {}).items() if k not in VOLATILE}
    return {"outcome": result["outcome"], "cause": result["cause"], "drawn": result["drawn"],
            "spec": result["spec"], "summary": s}


def test_a_campaign_on_separate_dask_processes_gives_the_local_pools_results(tmp_path, cluster):
    address, worker_pids = cluster
    p = tmp_path / "spec.toml"
    p.write_text(SPEC)
    c = campaign.load_spec(str(p))
    on_dask = campaign.run_campaign(c, str(tmp_path / "dask"), address=address, quiet=True)
    on_pool = campaign.run_campaign(c, str(tmp_path / "pool"), workers=2, quiet=True)
    assert on_dask["finished"] == on_pool["finished"] == 4
    assert on_dask["this_invocation"]["workers"] == 2
    assert "dask distributed" in on_dask["this_invocation"]["engine"]
    plan = campaign.draw_runs(c)
    silent = {r["id"] for r in plan if r["drawn"]["sonar.fail_mode"] == "silent"}
    assert 0 < len(silent) < 4, "draw_seed should give both kinds of run"
    launchers = set()
    for r in plan:
        got = {}
        for where in ("dask", "pool"):
            with open(tmp_path / where / c["name"] / "results" / f"{r['id']}.json", encoding="utf-8") as fh:
                got[where] = json.load(fh)
        assert _comparable(got["dask"]) == _comparable(got["pool"]), r["id"]
        assert got["dask"]["engine"] == got["pool"]["engine"] == "inproc"
        launchers.add(got["dask"]["launcher_pid"])
        for name in LOGS:
            a = open(os.path.join(got["dask"]["run_dir"], name), "rb").read()
            b = open(os.path.join(got["pool"]["run_dir"], name), "rb").read()
            assert a and a == b, (r["id"], name)
        assert (got["dask"]["outcome"] == "success") == (r["id"] not in silent), got["dask"]["cause"]
    # the runs were launched by the worker processes, not by this one
    assert launchers <= worker_pids and os.getpid() not in launchers
    assert on_dask["success_rate"] == on_pool["success_rate"] == (4 - len(silent)) / 4
