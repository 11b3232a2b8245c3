"""The fork server (run/zygote.py) keeps every property of the launcher.

A child forked by the server must be indistinguishable, for the launcher and
for itself, from the ``python -m`` child a Popen would start: the same argv,
path, environment, folder, std streams (and their buffering), signal
dispositions, session, death signal, CPUs, fds and exit statuses; a server
or launcher killed leaves no process; runs through it write byte-identical
logs, and a process killed or frozen in such a run is named and stopped as
in ``make mission`` (tests/test_faults.py).
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import textwrap
import threading
import time

import pytest

from run.launcher import Launcher, child_env, installed_zygote, use_zygote
from run.placement import allowed_cpus, cpu_for_slot
from run.testing import ROOT
from conftest import LONG_MISSION, run_progress
from run.zygote import LOST_STATUS, PRELOAD, Zygote, ZygoteChild
from run import batch
from run.report import read_csv

pytestmark = pytest.mark.process

PROBE = "tests.peers.zygote_probe"
#: A short mission that succeeds (dive and surface, about 24 s simulated).
SHORT_SPEC = {"mission": os.path.join(ROOT, "tests", "missions", "dive_surface.pl"), "scenario": "paper_tank",
              "seed": 1, "overrides": []}
#: Telemetry rows (0.1 s each) to wait for before a fault is injected.
WARM_ROWS = 100


def gone(pid: int) -> bool:
    """No such process, not even a zombie."""
    return not os.path.exists(f"/proc/{pid}")


def parent_of(pid: int) -> int:
    with open(f"/proc/{pid}/stat", encoding="utf-8") as fh:
        return int(fh.read().rsplit(") ", 1)[1].split()[1])


def wait_gone(pids, timeout_s: float = 5.0) -> list[int]:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and not all(gone(p) for p in pids):
        time.sleep(0.02)
    left = [p for p in pids if not gone(p)]
    for p in left:
        try:
            os.kill(p, signal.SIGKILL)
        except ProcessLookupError:
            pass
    return left


@pytest.fixture(scope="module", params=["unbuffered", "buffered"])
def env(request):
    e = child_env(ROOT)
    if request.param == "unbuffered":
        e["PYTHONUNBUFFERED"] = "1"
    else:
        e.pop("PYTHONUNBUFFERED", None)
    return e


@pytest.fixture(scope="module")
def zygote(env):
    z = Zygote(env, ROOT, preload=(PROBE,) + PRELOAD)
    yield z
    assert z.close() == 0


def probe(tmp_path, env, zygote, *args, cpus=None):
    """Run the probe through a Launcher, with or without the server: (proc, stdout, log, status)."""
    run_dir = tmp_path / ("z" if zygote else "p")
    run_dir.mkdir(exist_ok=True)
    lau = Launcher(str(run_dir), env=env, cpus=cpus, zygote=zygote)
    proc = lau.spawn("probe", [sys.executable, "-m", PROBE, *args])
    out = b""
    while True:
        chunk = os.read(proc.stdout.fileno(), 65536)
        if not chunk:
            break
        out += chunk
    status = lau.stop_all()["probe"]
    return proc, out.decode(), (run_dir / "probe.log").read_text(), status


def test_a_forked_child_is_what_python_m_would_start(tmp_path, env, zygote):
    cpu = allowed_cpus()[-1]
    p, p_out, p_log, p_status = probe(tmp_path, env, None, "--exit", "0", cpus={cpu})
    z, z_out, z_log, z_status = probe(tmp_path, env, zygote, "--exit", "0", cpus={cpu})
    assert isinstance(z, ZygoteChild) and isinstance(p, subprocess.Popen)
    a, b = json.loads(p_out.splitlines()[0]), json.loads(z_out.splitlines()[0])
    assert a == b
    assert b["name"] == "__main__" and b["spec"] == PROBE and not b["module_imported_too"]
    assert b["session_leader"] and b["group_leader"] and b["pdeathsig"] == signal.SIGTERM
    assert b["cpus"] == [cpu] and b["fds"] == [0, 1, 2, 3] and b["stdin_read"] == ""
    assert b["cwd"] == ROOT and b["env"] == env
    assert p_out.endswith("probe tail") and z_out.endswith("probe tail")   # flushed at exit
    assert p_log == z_log == "probe stderr\natexit ran\n"
    assert p_status == z_status == 0


def test_without_cpus_a_child_runs_where_the_launcher_may(tmp_path, env, zygote):
    _, out, _, _ = probe(tmp_path, env, zygote)
    assert json.loads(out.splitlines()[0])["cpus"] == sorted(os.sched_getaffinity(0))


@pytest.mark.parametrize("args, status, in_log", [(["--exit", "3"], 3, "atexit ran"),
                                                   (["--raise"], 1, "RuntimeError: probe raised"),
                                                   (["--bogus-option", "--exit", "0"], 0, "probe stderr")])
def test_exit_statuses_and_logs_are_those_of_python_m(tmp_path, env, zygote, args, status, in_log):
    _, p_out, p_log, p_status = probe(tmp_path, env, None, *args)
    _, z_out, z_log, z_status = probe(tmp_path, env, zygote, *args)
    assert p_status == z_status == status
    assert in_log in p_log and in_log in z_log


@pytest.mark.parametrize("how, status", [("term", -signal.SIGTERM), ("kill", -signal.SIGKILL),
                                         ("freeze", -signal.SIGKILL)])
def test_a_signalled_child_reports_the_signal(tmp_path, env, zygote, how, status):
    lau = Launcher(str(tmp_path), env=env, zygote=zygote)
    proc = lau.spawn("probe", [sys.executable, "-m", PROBE, "--serve"])
    assert isinstance(proc, ZygoteChild)
    assert proc.stdout.readline() == b"READY probe\n"
    assert proc.poll() is None
    if how == "freeze":                   # stop_all's SIGTERM waits, its SIGKILL ends it
        os.kill(proc.pid, signal.SIGSTOP)
        codes = lau.stop_all(grace_s=0.3)
    else:
        os.killpg(proc.pid, signal.SIGTERM if how == "term" else signal.SIGKILL)
        assert proc.wait(5.0) == status
        codes = lau.stop_all()
    assert codes == {"probe": status}
    assert wait_gone([proc.pid]) == []     # released: not even a zombie


def test_the_server_takes_only_what_it_starts_exactly(env, zygote):
    py = sys.executable
    assert zygote.accepts([py, "-m", PROBE], env)
    assert zygote.accepts([py, "-m", "sim.service", "--seed", "2"], env)
    assert not zygote.accepts([py, "-m", "bridge.echo_service"], env)       # not preloaded
    assert not zygote.accepts(["swipl", "run.pl"], env)
    assert not zygote.accepts([py, "-c", "pass"], env)
    assert not zygote.accepts([py, "-m", PROBE], {**env, "EXTRA": "1"})
    assert not zygote.accepts([py + "x", "-m", PROBE], env)


def test_the_server_itself_runs_no_module_it_did_not_preload(env, zygote):
    """Asked directly (past `accepts`), the server refuses a module outside its
    preload list and forks nothing; it goes on serving."""
    from run.zygote import ZygoteError
    with pytest.raises(ZygoteError, match="'bridge.echo_service'"):
        zygote.spawn([sys.executable, "-m", "bridge.echo_service"], stdout=subprocess.DEVNULL)
    assert zygote.usable()
    child = zygote.spawn([sys.executable, "-m", PROBE, "--exit", "0"], stdout=subprocess.DEVNULL)
    assert child.wait(10) == 0


def test_a_spawn_the_server_fails_is_started_with_python_m(tmp_path, env, zygote, monkeypatch):
    from run.zygote import ZygoteError

    def refuse(*a, **k):
        raise ZygoteError("refused for the test")
    monkeypatch.setattr(zygote, "spawn", refuse)
    proc, out, log, status = probe(tmp_path, env, zygote, "--exit", "4")
    assert isinstance(proc, subprocess.Popen) and status == 4 and "probe tail" in out


def test_a_server_whose_code_changed_starts_nothing_more(tmp_path, env):
    code = tmp_path / "code"
    code.mkdir()
    (code / "mod.py").write_text("x = 1\n")
    z = Zygote(env, ROOT, preload=(PROBE,), code_dirs=(str(code),))
    try:
        argv = [sys.executable, "-m", PROBE]
        assert z.accepts(argv, env) and not z.stale()
        (code / "mod.py").write_text("x = 22\n")
        assert z.stale() and not z.usable() and not z.accepts(argv, env)
        proc, _, _, status = probe(tmp_path, env, z, "--exit", "0")
        assert isinstance(proc, subprocess.Popen) and status == 0
    finally:
        z.close()


def test_the_pool_replaces_a_stale_or_dead_server(monkeypatch):
    old = batch._start_zygote(None)
    try:
        batch._refresh_zygote()
        assert installed_zygote() is old                 # usable: kept
        monkeypatch.setattr(old, "stale", lambda: True)
        batch._refresh_zygote()
        new = installed_zygote()
        assert new is not None and new is not old and new.pid != old.pid and new.usable()
        assert old.proc.poll() is not None               # the stale one is gone
        new.proc.kill()
        new.proc.wait()
        batch._refresh_zygote()
        assert installed_zygote() not in (None, new)
    finally:
        batch._close_zygote()
    assert installed_zygote() is None


def test_a_killed_server_takes_its_children_with_it(tmp_path):
    z = Zygote(child_env(ROOT), ROOT, preload=(PROBE,))
    lau = Launcher(str(tmp_path), zygote=z)
    proc = lau.spawn("probe", [sys.executable, "-m", PROBE, "--serve"])
    assert proc.stdout.readline() == b"READY probe\n"
    z.proc.kill()
    assert proc.wait(5.0) == LOST_STATUS          # it got SIGTERM; its status is lost with the server
    assert lau.stop_all() == {"probe": LOST_STATUS}
    assert z.close() == -signal.SIGKILL
    assert wait_gone([proc.pid]) == []
    assert not z.accepts([sys.executable, "-m", PROBE], z.env)


def test_a_launcher_killed_with_sigkill_leaves_neither_server_nor_child(tmp_path):
    code = textwrap.dedent(f"""
        import sys, time
        from run.launcher import Launcher
        from run.zygote import Zygote
        from run.launcher import child_env
        z = Zygote(child_env({ROOT!r}), {ROOT!r}, preload=({PROBE!r},))
        lau = Launcher({str(tmp_path)!r}, zygote=z)
        p = lau.spawn("probe", [sys.executable, "-m", {PROBE!r}, "--serve"])
        assert p.stdout.readline() == b"READY probe\\n"
        print(z.pid, p.pid, flush=True)
        time.sleep(600)
    """)
    drv = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True, cwd=ROOT,
                           env=child_env(ROOT))
    try:
        pids = [int(x) for x in drv.stdout.readline().split()]
        assert len(pids) == 2 and not any(gone(p) for p in pids)
    finally:
        drv.kill()
        drv.wait()
    assert wait_gone(pids) == []


# -- whole runs ------------------------------------------------------------

@contextlib.contextmanager
def installed():
    """A fork server installed for every Launcher of this process. Made in the
    test's body: pytest changes ``PYTEST_CURRENT_TEST`` in the environment
    between a fixture and the test, and a server only starts children with
    its own environment (`Zygote.accepts`)."""
    assert installed_zygote() is None
    z = Zygote(child_env(ROOT), ROOT)
    use_zygote(z)
    try:
        yield z
    finally:
        use_zygote(None)
        assert z.close() == 0


def test_runs_through_the_server_write_the_same_bytes(tmp_path):
    spec = {"mission": "station_keep", "scenario": "paper_tank", "seed": 3, "overrides": []}
    plain = batch.run_case(batch.case(spec, str(tmp_path / "plain"), engine="services"))
    with installed() as z:
        forked = batch.run_case(batch.case(spec, str(tmp_path / "forked"), engine="services"))
    ends = {}
    for kind in ("plain", "forked"):
        with open(tmp_path / kind / "endpoints.json", encoding="utf-8") as fh:
            ends[kind] = json.load(fh)
    assert ends["plain"]["forked_by"] == {}
    assert ends["forked"]["forked_by"] == {"execution": z.pid, "tactical": z.pid, "sim": z.pid}
    assert plain["outcome"] == forked["outcome"] == "success"
    assert forked["summary"]["exit_codes"] == {"execution": 0, "tactical": 0, "sim": 0, "strategic": 0}
    for name in ("telemetry.csv", "fixes.csv", "sonar.csv", "events.jsonl"):
        assert (tmp_path / "plain" / name).read_bytes() == (tmp_path / "forked" / name).read_bytes(), name
    assert wait_gone(list(ends["forked"]["pids"].values())) == []


def _run_in_thread(spec, run_dir):
    out = []
    th = threading.Thread(target=lambda: out.append(batch.run_case(batch.case(spec, run_dir, engine="services"))),
                          daemon=True)
    th.start()
    return th, out


def _wait_under_way(run_dir: str, running, timeout_s: float = 60.0) -> dict:
    """The pids of the run's processes once `WARM_ROWS` ticks are logged
    (``running()`` false: the run ended first)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and running():
        pids, rows = run_progress(run_dir)
        if rows > WARM_ROWS and "strategic" in pids:
            return pids
        time.sleep(0.002)
    raise AssertionError("the run did not get under way")


@pytest.mark.parametrize("victim, how", [("execution", "kill"), ("tactical", "kill"), ("sim", "kill"),
                                         ("sim", "freeze"), ("execution", "freeze")])
def test_a_killed_or_frozen_forked_service_is_named_and_the_next_run_is_clean(tmp_path, victim, how):
    # a mission that is still running when the fault lands (conftest.LONG_MISSION)
    spec = {"mission": LONG_MISSION, "scenario": "paper_tank", "seed": 1, "overrides": []}
    run_dir = str(tmp_path / "faulty")
    with installed() as z:
        th, out = _run_in_thread(spec, run_dir)
        pids = _wait_under_way(run_dir, th.is_alive)
        assert parent_of(pids[victim]) == z.pid, "the service should be the server's child"
        os.kill(pids[victim], signal.SIGKILL if how == "kill" else signal.SIGSTOP)
        th.join(60.0)
        assert not th.is_alive()
        res = out[0]
        word = "died" if how == "kill" else "frozen"
        assert res["outcome"] == "failure" and f"process {word}: {victim}" in res["cause"], res["cause"]
        assert res["summary"]["exit_codes"][victim] == -signal.SIGKILL
        assert wait_gone(list(pids.values())) == []
        # the rows logged before the fault are all there (the header made the
        # line count that _wait_under_way waited for)
        assert len(read_csv(os.path.join(run_dir, "telemetry.csv"))) >= WARM_ROWS
        # the server is unharmed: the next run through it succeeds (a short mission: what
        # is asked is that the server starts a clean run, not what the run does)
        again = batch.run_case(batch.case(SHORT_SPEC, str(tmp_path / "next"), engine="services"))
        assert again["outcome"] == "success", again["cause"]
        with open(tmp_path / "next" / "endpoints.json", encoding="utf-8") as fh:
            assert json.load(fh)["forked_by"]["sim"] == z.pid


def test_a_launcher_killed_mid_run_leaves_no_process(tmp_path):
    runs = tmp_path / "runs"
    code = textwrap.dedent(f"""
        from run.batch import case, run_many
        spec = {{"mission": "five_pose", "scenario": "paper_tank", "seed": 1, "overrides": []}}
        run_many([case(spec, {str(runs / 'a')!r}, engine="services"),
                  case(spec, {str(runs / 'b')!r}, engine="services")], workers=1)
    """)
    drv = subprocess.Popen([sys.executable, "-c", code], cwd=ROOT, env=child_env(ROOT))
    try:
        pids = _wait_under_way(str(runs / "a"), lambda: drv.poll() is None)
        server = parent_of(pids["sim"])
        assert parent_of(server) == drv.pid        # forked by the launcher's server
    finally:
        drv.kill()
        drv.wait()
    assert wait_gone([server, *pids.values()], timeout_s=10.0) == []


def test_pool_workers_each_own_a_cpu(tmp_path):
    # a short run: the dive times out at 2 s, the mission aborts (a cap below the budget
    # would be refused, run.supervisor.sim_time_cap)
    spec = {"mission": "station_keep", "scenario": "paper_tank", "seed": 1,
            "mission_edits": {"dive": {"time_limit": 2.0}}}
    n = min(2, len(allowed_cpus()))
    res = batch.run_many([batch.case(spec, str(tmp_path / f"r{i}"), engine="services") for i in range(2 * n)],
                         workers=n)
    assert all(r["summary"] for r in res), [r["cause"] for r in res]
    by_worker: dict = {}
    for r in res:
        by_worker.setdefault(r["launcher_pid"], set()).add(tuple(r["cpus"]))
    assert len(by_worker) == n                                    # every worker ran some
    assert all(len(c) == 1 for c in by_worker.values())            # each on its one CPU
    assert {c for cs in by_worker.values() for c in cs} == {(cpu_for_slot(k),) for k in range(n)}
