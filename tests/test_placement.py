"""CPU placement of a run's processes (run/placement.py): the option's
meaning, its errors, and that the launcher really pins every child."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from run import placement
from run.launcher import Launcher
from run.placement import PlacementError, resolve_cpus

CPUS = placement.allowed_cpus()


def test_none_and_realtime_auto_do_not_pin():
    assert resolve_cpus("none") is None
    assert resolve_cpus("NONE", "lockstep") is None
    assert resolve_cpus("auto", "realtime") is None
    assert resolve_cpus(None, "realtime") is None


def test_auto_lockstep_is_one_allowed_cpu():
    for option in ("auto", None, " Auto "):
        got = resolve_cpus(option, "lockstep")
        assert len(got) == 1 and got <= set(CPUS)


def test_slots_take_the_allowed_cpus_in_turn():
    n = len(CPUS)
    assert [placement.cpu_for_slot(i) for i in range(2 * n)] == CPUS + CPUS
    assert resolve_cpus("auto", "lockstep", slot=n) == {CPUS[0]}


def test_explicit_cpus_are_taken_as_given():
    assert resolve_cpus(str(CPUS[-1])) == {CPUS[-1]}
    assert resolve_cpus(",".join(map(str, CPUS))) == set(CPUS)
    assert resolve_cpus(f" {CPUS[0]} , ") == {CPUS[0]}


@pytest.mark.parametrize("bad, message", [
    ("fast", "expected auto, none or CPU numbers"),
    ("1.5", "expected auto, none or CPU numbers"),
    (",", "names no CPU"),
    ("4096", "CPU 4096 is not one this process may use"),
])
def test_bad_cpu_options_are_refused_by_name(bad, message):
    with pytest.raises(PlacementError, match=message) as ei:
        resolve_cpus(bad)
    assert repr(bad) in str(ei.value)
    assert isinstance(ei.value, ValueError)


#: Two readings of /proc/stat, 100 jiffies apart: CPU 1 busy (user 90 + system
#: 8 + irq 1 + softirq 1 = 100 busy), CPU 0 idle but for 3 of steal.
STAT_BEFORE = """cpu  2000 0 900 50000 10 5 5 0 0 0
cpu0 1000 0 400 25000 5 2 3 0 0 0
cpu1 1000 0 500 25000 5 3 2 0 0 0
intr 12345 0 0
ctxt 999
"""
STAT_AFTER = """cpu  2090 0 908 50097 10 6 6 3 0 0
cpu0 1000 0 400 25097 5 2 3 3 0 0
cpu1 1090 0 508 25000 5 4 3 0 0 0
intr 12400 0 0
ctxt 1010
"""


def test_busy_time_is_read_per_cpu_from_proc_stat_text():
    """Busy = user + nice + system + irq + softirq + steal; the total line,
    the idle and iowait columns and the other lines are not counted."""
    assert placement.parse_busy_jiffies(STAT_BEFORE) == {0: 1405, 1: 1505}
    assert placement.parse_busy_jiffies(STAT_AFTER) == {0: 1408, 1: 1605}
    assert placement.parse_busy_jiffies("cpu0 1 2 3 4 5 6 7\n") == {0: 1 + 2 + 3 + 6 + 7}   # no steal column


def test_the_least_busy_cpu_comes_first_and_ties_go_to_the_highest():
    a, b = placement.parse_busy_jiffies(STAT_BEFORE), placement.parse_busy_jiffies(STAT_AFTER)
    assert placement.order_by_load([0, 1], a, b) == [0, 1]        # CPU 1 was busy
    assert placement.order_by_load([0, 1], b, b) == [1, 0]        # no change: highest first
    assert placement.order_by_load([0, 1, 2], a, b) == [2, 0, 1]  # CPU 2 not in the readings: 0


def test_this_machines_proc_stat_has_every_allowed_cpu():
    if not os.path.exists("/proc/stat"):
        pytest.skip("no /proc/stat")
    with open("/proc/stat", encoding="ascii") as fh:
        busy = placement.parse_busy_jiffies(fh.read())
    assert set(CPUS) <= set(busy) and all(v >= 0 for v in busy.values())
    assert sorted(placement.cpus_by_load(sample_s=0.0)) == CPUS


def test_the_claim_folder_is_a_parameter(tmp_path, monkeypatch):
    monkeypatch.setenv(placement.CLAIM_DIR_ENV, str(tmp_path / "mine"))
    assert placement.claim_folder() == str(tmp_path / "mine")
    fd = placement.claim(CPUS[0])
    try:
        assert os.path.exists(tmp_path / "mine" / f"cpu{CPUS[0]}.lock")
    finally:
        placement.release(fd)
    monkeypatch.setenv(placement.CLAIM_DIR_ENV, "")
    assert placement.claim_folder() == placement.CLAIM_DIR


@pytest.mark.process
def test_launcher_pins_every_child_and_not_itself(tmp_path):
    cpu = CPUS[-1]
    before = os.sched_getaffinity(0)
    launcher = Launcher(str(tmp_path), cpus={cpu})
    proc = launcher.spawn("probe", [sys.executable, "-c",
                                    "import os, time; print(sorted(os.sched_getaffinity(0)), flush=True); "
                                    "time.sleep(30)"])
    try:
        line = proc.stdout.readline().strip()
        assert line == f"[{cpu}]"
        with open(f"/proc/{proc.pid}/status", encoding="ascii") as fh:
            allowed = [ln.split(":", 1)[1].strip() for ln in fh if ln.startswith("Cpus_allowed_list")]
        assert allowed == [str(cpu)]
        assert os.sched_getaffinity(0) == before
    finally:
        launcher.stop_all(grace_s=0.5)


@pytest.mark.process
def test_unpinned_launcher_leaves_children_on_every_cpu(tmp_path):
    launcher = Launcher(str(tmp_path))
    proc = launcher.spawn("probe", [sys.executable, "-c",
                                    "import os; print(sorted(os.sched_getaffinity(0)), flush=True)"])
    try:
        assert proc.stdout.readline().strip() == str(sorted(os.sched_getaffinity(0)))
    finally:
        launcher.stop_all(grace_s=0.5)


def test_auto_skips_a_cpu_another_run_holds(tmp_path):
    """Every CPU but one held by someone else: ``auto`` takes the free one,
    whatever the load, and holds it in turn; with every CPU held it still
    places the run (least busy), holding nothing."""
    claims = str(tmp_path / "claims")
    free = CPUS[0]
    held = [placement.claim(c, claims) for c in CPUS if c != free]
    assert all(fd is not None for fd in held)
    try:
        with placement.place("auto", "lockstep", claim_dir=claims) as p:
            assert p.cpus == {free} and p.claim_fd is not None
            assert placement.claim(free, claims) is None           # now it is held
            with placement.place("auto", "lockstep", claim_dir=claims) as q:
                assert len(q.cpus) == 1 and q.claim_fd is None     # all held: placed anyway
        fd = placement.claim(free, claims)                          # released at the end
        assert fd is not None
        placement.release(fd)
    finally:
        for fd in held:
            placement.release(fd)


@pytest.mark.process
def test_a_claim_dies_with_its_process(tmp_path):
    claims = str(tmp_path / "claims")
    cpu = CPUS[-1]
    code = ("import sys, time; from run import placement; "
            f"fd = placement.claim({cpu}, {claims!r}); print(fd is not None, flush=True); time.sleep(30)")
    holder = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True,
                              env=dict(os.environ, PYTHONPATH=os.path.dirname(os.path.dirname(__file__))))
    try:
        assert holder.stdout.readline().strip() == "True"
        assert placement.claim(cpu, claims) is None
    finally:
        holder.kill()
        holder.wait()
    fd = placement.claim(cpu, claims)
    assert fd is not None
    placement.release(fd)


def test_explicit_none_and_realtime_placements_hold_nothing(tmp_path):
    claims = str(tmp_path / "claims")
    for option, mode in (("none", "lockstep"), (str(CPUS[0]), "lockstep"), ("auto", "realtime")):
        with placement.place(option, mode, claim_dir=claims) as p:
            assert p.claim_fd is None
    with placement.place("auto", "lockstep", slot=0, claim_dir=claims) as p:
        assert p.cpus == {CPUS[0]} and p.claim_fd is None


def test_away_moves_this_thread_off_the_run_cpus_and_back():
    if len(CPUS) < 2:
        pytest.skip("needs two CPUs")
    before = os.sched_getaffinity(0)
    p = placement.Placement({CPUS[-1]})
    with p.away():
        assert os.sched_getaffinity(0) == before - {CPUS[-1]}
    assert os.sched_getaffinity(0) == before
    with placement.Placement(None).away():          # not pinned: stays
        assert os.sched_getaffinity(0) == before
