"""Shared fixtures: Python services as real processes; a CPU claim folder
of this test session's own; hypothesis without wall-clock deadlines; whole
missions run once per session and shared.

Markers (pyproject.toml): ``process`` for a test that starts any process,
``mission`` (with ``process``) for one that runs whole missions. `make
test-fast` runs ``-m "not process"``; an unmarked test that starts a process
fails (`unit_tests_start_no_process`).

Shared runs (`shared_runs`, session scope). A mission that several tests
read, each for something else, runs once per test session::

    @pytest.fixture(scope="module")
    def five_pose(shared_runs):
        return shared_runs.mission("--mission", "five_pose", "--engine", "inproc")

    def test_something(five_pose):
        proc, run_dir, summary = five_pose      # a `MissionRun`

``shared_runs.mission(*args)`` runs ``python -m tools.mission --runs TMP
--no-figures *args`` the first time it is asked for those exact arguments
and hands every later caller the same `MissionRun` (its completed process,
with stdout and stderr; its run folder; its summary.json, or None). The run
folder is shared: read it, never write into it (copy what you must change to
your own ``tmp_path``). A test that must see a fresh run (byte-identical
logs of two runs, a fault injected mid-run) runs its own. Prefer ``--engine
inproc`` unless the test is about the services or their processes: the
in-process engine writes the same logs byte for byte
(tests/test_engine.py::test_both_engines_write_the_same_bytes). Only a
``process``/``mission`` test (or its fixture) may ask for a run.

`make test` runs the suite as concurrent pytest processes (tests/shards.py;
each keeps its share, `pytest_collection_modifyitems` below): the tests that
use `shared_runs` stay together in one. tests/README.md has the whole picture.

`run_concurrently` runs independent jobs (each a function, typically a
whole fault run that mostly waits on the wall clock) in threads at once and
returns what each returned or raised; the tests then assert on their own
job's record (tests/test_faults.py).
"""

from __future__ import annotations

import os

import pytest
from hypothesis import settings

from run import placement

# A loaded machine may take far longer than hypothesis's default deadline
# (200 ms) for one example: no test fails on the time an example takes.
settings.register_profile("phoenix", deadline=None)
settings.load_profile("phoenix")

from run.testing import ROOT, child_env, start_service, stop  # noqa: F401


class MissionRun(tuple):
    """(completed process, run folder or None, summary.json as a dict or None)."""

    __slots__ = ()

    def __new__(cls, proc, run_dir, summary):
        return super().__new__(cls, (proc, run_dir, summary))

    proc = property(lambda self: self[0])
    run_dir = property(lambda self: self[1])
    summary = property(lambda self: self[2])


def run_mission(runs: str, *args: str, timeout_s: float = 600.0, env: dict | None = None) -> MissionRun:
    """``python -m tools.mission --runs RUNS --no-figures ARGS`` to its end (at
    most ``timeout_s`` wall s); the `MissionRun` of the folder it made."""
    import json
    import subprocess
    import sys
    os.makedirs(runs, exist_ok=True)
    before = set(os.listdir(runs))
    proc = subprocess.run([sys.executable, "-m", "tools.mission", "--runs", runs, "--no-figures", *args],
                          capture_output=True, text=True, cwd=ROOT, env=env or child_env(), timeout=timeout_s)
    made = sorted(set(os.listdir(runs)) - before - {"latest"})
    if not made:
        return MissionRun(proc, None, None)
    run_dir = os.path.join(runs, made[-1])
    summary = None
    if os.path.exists(os.path.join(run_dir, "summary.json")):
        with open(os.path.join(run_dir, "summary.json"), encoding="utf-8") as fh:
            summary = json.load(fh)
    return MissionRun(proc, run_dir, summary)


class SharedRuns:
    """Missions run once per session, keyed by their exact arguments (module docstring)."""

    def __init__(self, base: str):
        import threading
        self._base = base
        self._runs: dict[tuple, MissionRun] = {}
        self._lock = threading.Lock()

    def mission(self, *args: str) -> MissionRun:
        """The `MissionRun` of ``tools.mission ARGS``, run now if no test asked for it before."""
        with self._lock:
            if args not in self._runs:
                # a short path: a lockstep run's sockets are in its folder, and a Unix
                # socket's path is short (run.supervisor.IPC_PATH_MAX)
                runs = os.path.join(self._base, f"r{len(self._runs)}")
                self._runs[args] = run_mission(runs, *args)
            return self._runs[args]


@pytest.fixture(scope="session")
def shared_runs(tmp_path_factory) -> SharedRuns:
    """The session's `SharedRuns` (module docstring): ``shared_runs.mission(*args)``."""
    return SharedRuns(str(tmp_path_factory.mktemp("sr")))


def run_concurrently(jobs: dict, max_workers: int | None = None) -> dict:
    """Run each job of ``jobs`` (name -> function of no argument) in its own
    thread, at most ``max_workers`` at once (default: all); return name ->
    ("ok", value) or ("raised", exception). Each job must bound its own waits
    (timeouts): this waits for all of them."""
    from concurrent.futures import ThreadPoolExecutor
    out = {}
    with ThreadPoolExecutor(max_workers=max_workers or max(1, len(jobs))) as pool:
        futures = {name: pool.submit(fn) for name, fn in jobs.items()}
        for name, fut in futures.items():
            try:
                out[name] = ("ok", fut.result())
            except BaseException as exc:  # noqa: BLE001 - handed to the test that owns the job
                out[name] = ("raised", exc)
    return out


def job_result(results: dict, name):
    """The value of job ``name`` of `run_concurrently`; re-raises what it raised."""
    kind, value = results[name]
    if kind == "raised":
        raise value
    return value


@pytest.fixture(scope="session", autouse=True)
def own_cpu_claims(tmp_path_factory):
    """The runs of this test session claim their CPUs (run/placement.py) in
    a folder of their own, inherited by every process they start: they meet
    each other's claims (two runs at once take two CPUs) but not those of the
    other runs of the machine."""
    old = os.environ.get(placement.CLAIM_DIR_ENV)
    os.environ[placement.CLAIM_DIR_ENV] = str(tmp_path_factory.mktemp("cpu-claims"))
    yield
    if old is None:
        os.environ.pop(placement.CLAIM_DIR_ENV, None)
    else:
        os.environ[placement.CLAIM_DIR_ENV] = old


@pytest.fixture
def echo_service():
    proc, ep = start_service("bridge.echo_service")
    yield proc, ep
    stop(proc)


def run_progress(run_dir: str) -> tuple[dict, int]:
    """(pids of the run's processes from endpoints.json, telemetry rows so far);
    ({}, 0) while either file is not there or not complete yet."""
    import json
    import os
    try:
        with open(os.path.join(run_dir, "endpoints.json"), encoding="utf-8") as fh:
            pids = json.load(fh)["pids"]
        with open(os.path.join(run_dir, "telemetry.csv"), encoding="utf-8") as fh:
            rows = sum(1 for _ in fh)
    except (OSError, ValueError, KeyError):
        return {}, 0
    return pids, rows


@pytest.fixture(autouse=True)
def unit_tests_start_no_process(request, monkeypatch):
    """A test without the ``process`` (or ``mission``) marker may start no
    process: `make test-fast` selects the unit tiers by these markers, so an
    unmarked test that spawns one would slow it down unseen."""
    if request.node.get_closest_marker("process") or request.node.get_closest_marker("mission"):
        return
    import subprocess

    def refuse(self, args, *a, **kw):
        raise AssertionError(f"{request.node.nodeid} starts a process ({args!r}) but has no "
                             "process marker (pyproject.toml [tool.pytest.ini_options] markers)")
    monkeypatch.setattr(subprocess.Popen, "__init__", refuse)


# -- shards: `make test` runs the suite as concurrent pytest processes ---------------
#
# tests/shards.py starts N pytest processes with PHOENIX_TEST_SHARD=K/N; each keeps
# its share of the collected tests (`pytest_collection_modifyitems`), whole groups
# at a time: a test module, or every test that reads the session's shared runs
# (`shared_runs`: they stay in one process, so each shared run is made once).
# Groups go to the lightest shard, heaviest first, by `shard_weight`.

SHARD_ENV = "PHOENIX_TEST_SHARD"


def shard_weight(item) -> float:
    """A guess of a test's wall time, s, from its markers (a whole mission, a
    process, or neither); only the balance of the shards depends on it."""
    if item.get_closest_marker("mission"):
        return 6.0
    if item.get_closest_marker("process"):
        return 3.0
    return 0.05


def shard_of(spec: str) -> tuple[int, int]:
    """``"K/N"`` -> (K, N), 1 <= K <= N; a clear error otherwise."""
    try:
        k, n = (int(x) for x in spec.split("/"))
    except ValueError:
        raise pytest.UsageError(f"{SHARD_ENV}={spec!r}: expected K/N, e.g. 1/2") from None
    if not 1 <= k <= n:
        raise pytest.UsageError(f"{SHARD_ENV}={spec!r}: K must be in 1..N")
    return k, n


def assign_shards(items, n: int) -> dict:
    """Group key -> shard index 0..n-1 (greedy: heaviest group to the lightest shard)."""
    groups: dict[str, float] = {}
    for it in items:
        key = "shared_runs" if "shared_runs" in getattr(it, "fixturenames", ()) else it.nodeid.split("::")[0]
        groups[key] = groups.get(key, 0.0) + shard_weight(it)
    load = [0.0] * n
    owner = {}
    for key in sorted(groups, key=lambda g: (-groups[g], g)):
        i = min(range(n), key=lambda j: (load[j], j))
        owner[key] = i
        load[i] += groups[key]
    return owner


@pytest.hookimpl(trylast=True)
def pytest_collection_modifyitems(config, items):
    spec = os.environ.get(SHARD_ENV, "")
    if not spec:
        return
    k, n = shard_of(spec)
    owner = assign_shards(items, n)
    keep, drop = [], []
    for it in items:
        key = "shared_runs" if "shared_runs" in getattr(it, "fixturenames", ()) else it.nodeid.split("::")[0]
        (keep if owner[key] == k - 1 else drop).append(it)
    if drop:
        config.hook.pytest_deselected(items=drop)
    items[:] = keep


#: The logs a lockstep five_pose writes, whose bytes `lockstep_world_run` returns the md5 of.
LOCKSTEP_LOGS = ("telemetry.csv", "sonar.csv", "fixes.csv", "events.jsonl")

#: The tactical level's heartbeat period in `lockstep_world_run`, s (its
#: default is 0.5). A heartbeat is a directive more for the tactical level to
#: handle, sent when no event came for that long of wall time: on a busy
#: machine 0.5 s without an event happens in one run and not in the other, and
#: the tests that compare the levels' `handled` counts of two runs would see
#: it. 4 s stays under the strategic level's 5 s wait for an event
#: (strategic/driver.pl event_timeout_s), which a heartbeat must beat.
LOCKSTEP_HEARTBEAT_S = 4.0

#: A mission that lasts (a pose, then 3000 s of station keeping, about 30 000
#: ticks), for the fault runs: the fault must land while the run is going, and
#: five_pose's last 1 500 ticks after the 300 rows they wait for last only
#: about 0.1 s in the in-process engine (tests/README.md).
LONG_MISSION = os.path.join(ROOT, "tests", "missions", "long_station.pl")


def lockstep_world_run(run_dir: str, configure) -> dict:
    """five_pose on paper_tank, seed 1, lockstep: the world in this process,
    the tactical and execution levels and the strategic level as processes
    (as `tools/bench.py` runs its tick benchmark). ``configure(ss)`` is
    called on the started `sim.service.SimService` before its first tick.

    Returns ``{"md5": {log: md5}, "stats": {level: its stats reply, its
    "handled" the requests handled after the launcher's set-up (the ring's
    opening, the ticks' messages, the navs, the directives)},
    "ticks": ticks, "world_handled": requests the world's socket handled}``."""
    import hashlib
    import subprocess
    from run.launcher import Launcher
    from run.supervisor import PY, resolve_mission, strategic_argv, tank_arg
    from sim.scenario import load_scenario
    from sim.service import SimService
    from sim.world import World
    os.makedirs(run_dir)
    sc = load_scenario("paper_tank")
    launcher = Launcher(run_dir, zygote=None)
    try:
        eps = launcher.start_services({
            "execution": [PY, "-m", "execution.service", "--run-dir", run_dir],
            "tactical": [PY, "-m", "tactical.service", "--run-dir", run_dir,
                         "--heartbeat-s", str(LOCKSTEP_HEARTBEAT_S)]})
        launcher.request("tactical", "peers", execution=eps["execution"], tactical=eps["tactical"])
        ss = SimService(World(sc, 1), run_dir, peer_timeout_s=120.0)
        ss.on_peers({"tactical": eps["tactical"], "execution": eps["execution"]}, None)
        # the levels' counts so far: the launcher's pings and peers, which a busy
        # machine may retry (Lazy Pirate), so that "handled" below is the run's own
        base = {n: launcher.request(n, "stats")["handled"] for n in ("execution", "tactical")}
        strat = launcher.spawn("strategic", strategic_argv(resolve_mission("five_pose"), tank_arg(sc),
                                                           "--tactical", eps["tactical"], "--run-dir", run_dir),
                               stdout=subprocess.DEVNULL)
        ss.on_start({"mode": "lockstep", "warp": 1.0, "max_sim_time_s": 3000.0}, None)
        configure(ss)
        step = ss.step

        def one():
            step()
            if ss.ended:
                ss.svc.stopping = True
        ss.step = one
        ss.run()
        assert ss.reason == "mission ended"
        assert strat.wait(120) == 0
        stats = {n: launcher.request(n, "stats") for n in ("execution", "tactical")}
        for n, st in stats.items():      # from the first stats request on (it counts once)
            st["handled"] -= base[n] + 1
        world_handled = ss.svc.handled
        ticks = ss.tick
    finally:
        launcher.stop_all()
    md5 = {}
    for name in LOCKSTEP_LOGS:
        with open(os.path.join(run_dir, name), "rb") as fh:
            md5[name] = hashlib.md5(fh.read()).hexdigest()
    return {"md5": md5, "stats": stats, "ticks": ticks, "world_handled": world_handled}
