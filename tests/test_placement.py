"""CPU placement of a run's processes (bridge/placement.py): the option's
meaning, its errors, and that the launcher really pins every child."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from bridge import placement
from bridge.launcher import Launcher
from bridge.placement import PlacementError, resolve_cpus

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


def test_least_busy_cpu_prefers_an_idle_cpu_to_a_busy_one():
    """A busy loop pinned to one CPU: the sampler must pick another one."""
    if len(CPUS) < 2:
        pytest.skip("needs two CPUs")
    busy = CPUS[-1]
    hog = subprocess.Popen([sys.executable, "-c", "while True: pass"],
                           preexec_fn=lambda: os.sched_setaffinity(0, {busy}))
    try:
        picks = [placement.least_busy_cpu(sample_s=0.1) for _ in range(3)]
    finally:
        hog.kill()
        hog.wait()
    assert picks.count(busy) <= 1, picks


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


def test_a_claim_dies_with_its_process(tmp_path):
    claims = str(tmp_path / "claims")
    cpu = CPUS[-1]
    code = ("import sys, time; from bridge import placement; "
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
