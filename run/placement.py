"""Where the processes of a run execute: one CPU for a lockstep run.

A lockstep tick is a chain: the world asks the execution and tactical levels,
each answers, the world integrates, and nothing of the next tick starts before
that. There is nothing to run in parallel inside a run, but every ZeroMQ
message wakes threads in two processes (each process's I/O thread, then the
receiving thread), and a wake-up that crosses cores costs far more than one
on the same core on a virtual machine (docs/PERFORMANCE.md, "CPU placement",
has the measurements). So a lockstep run puts every process it starts on one
CPU, and parallel runs (regressions, campaigns) each get their own CPU.

The choice is an option of the run (``make mission CPU=...``):

- ``auto`` (the default): lockstep runs on the least busy CPU this process
  may use (sampled from ``/proc/stat`` over `CPU_SAMPLE_S`) that no other run
  holds (`place`: a lock on a file per CPU in the claim folder, held for the
  run and dropped by the kernel if the run's launcher dies, so that two runs
  started at the same moment, by hand or by Dask workers, do not both pick
  the same idle CPU; if every CPU is held, the least busy one); real-time
  runs are not pinned (their ticks are paced by the clock, not chained);
- ``none``: no pinning;
- ``N`` or ``N,M,...``: these CPUs.

The claim folder is `claim_folder`: `CLAIM_DIR_ENV` if set (the tests give each
test session its own, so that their runs do not meet the claims of other runs
of the machine), else `CLAIM_DIR`.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import tempfile
import time

#: How long ``auto`` watches the CPUs' busy time before it picks one, s.
CPU_SAMPLE_S = 0.03
#: Default folder of the claim files of ``auto`` placement (``cpu<N>.lock``),
#: one per user: shared by every run of this user on the machine.
CLAIM_DIR = os.path.join(tempfile.gettempdir(), f"phoenix-cpus-{os.getuid()}")
#: Environment variable that names another claim folder (inherited by the
#: processes a run starts, so one test session's runs share theirs).
CLAIM_DIR_ENV = "PHOENIX_CPU_CLAIMS"


class PlacementError(ValueError):
    """A CPU option that names no usable CPU."""


def allowed_cpus() -> list[int]:
    """The CPUs this process may run on, in order."""
    try:
        return sorted(os.sched_getaffinity(0))
    except (AttributeError, OSError):          # not Linux
        return list(range(os.cpu_count() or 1))


def claim_folder() -> str:
    """The folder of the CPU claims: `CLAIM_DIR_ENV` if set and not empty, else `CLAIM_DIR`."""
    return os.environ.get(CLAIM_DIR_ENV) or CLAIM_DIR


def parse_busy_jiffies(text: str) -> dict[int, int]:
    """CPU -> busy time so far (user+nice+system+irq+softirq+steal), jiffies,
    from the text of ``/proc/stat``."""
    out = {}
    for line in text.splitlines():
        if line.startswith("cpu") and line[3:4].isdigit():
            f = line.split()
            user, nice, system, _idle, _iowait, irq, softirq, *rest = (int(x) for x in f[1:])
            steal = rest[0] if rest else 0
            out[int(f[0][3:])] = user + nice + system + irq + softirq + steal
    return out


def _busy_jiffies() -> dict[int, int]:
    """`parse_busy_jiffies` of this machine's ``/proc/stat`` now."""
    with open("/proc/stat", encoding="ascii") as fh:
        return parse_busy_jiffies(fh.read())


def order_by_load(cpus: list[int], before: dict[int, int], after: dict[int, int]) -> list[int]:
    """``cpus``, least busy between two `parse_busy_jiffies` readings first;
    ties go to the highest-numbered CPU (CPU 0 takes most device interrupts)."""
    return sorted(reversed(cpus), key=lambda c: after.get(c, 0) - before.get(c, 0))


def cpus_by_load(sample_s: float = CPU_SAMPLE_S) -> list[int]:
    """The allowed CPUs, least busy over the next ``sample_s`` seconds first
    (`order_by_load`). Without ``/proc/stat``: from the last allowed CPU down.
    """
    cpus = allowed_cpus()
    try:
        a = _busy_jiffies()
        time.sleep(sample_s)
        b = _busy_jiffies()
    except (OSError, ValueError):
        return cpus[::-1]
    return order_by_load(cpus, a, b)


def least_busy_cpu(sample_s: float = CPU_SAMPLE_S) -> int:
    """The allowed CPU with the least busy time over the next ``sample_s`` seconds
    (`cpus_by_load`'s first)."""
    return cpus_by_load(sample_s)[0]


def claim(cpu: int, claim_dir: str | None = None) -> int | None:
    """Hold CPU ``cpu`` for this process: the fd of its locked claim file, or
    None if another process holds it (or the claim cannot be made). Release
    with `release`; the kernel releases it when the process ends.
    ``claim_dir``: the folder of the claims (default: `claim_folder`)."""
    folder = claim_dir or claim_folder()
    try:
        os.makedirs(folder, mode=0o700, exist_ok=True)
        fd = os.open(os.path.join(folder, f"cpu{cpu}.lock"), os.O_RDWR | os.O_CREAT, 0o600)
    except OSError:
        return None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        os.close(fd)
        return None
    return fd


def release(fd: int | None) -> None:
    """Drop a claim made by `claim` (None: nothing)."""
    if fd is not None:
        try:
            os.close(fd)             # closing the only fd drops the lock
        except OSError:
            pass


class Placement:
    """Where a run's processes execute, and the claim that holds the CPU.

    Attributes
    ----------
    cpus : set of int or None
        CPUs to pin to (None: not pinned).
    claim_fd : int or None
        The held claim (`claim`) of an ``auto`` choice, else None.
    """

    def __init__(self, cpus: set[int] | None, claim_fd: int | None = None):
        self.cpus, self.claim_fd = cpus, claim_fd

    @contextlib.contextmanager
    def away(self):
        """While the ``with`` block runs, this thread runs on the allowed CPUs
        other than `cpus` (if there are any; else where it was). Restored after."""
        mine = os.sched_getaffinity(0)
        others = mine - self.cpus if self.cpus else set()
        if others:
            os.sched_setaffinity(0, others)
        try:
            yield
        finally:
            if others:
                os.sched_setaffinity(0, mine)

    def release(self) -> None:
        """Drop the claim (the CPU set stays as it was)."""
        release(self.claim_fd)
        self.claim_fd = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.release()


def cpu_for_slot(slot: int) -> int:
    """The CPU of parallel run slot ``slot`` (0, 1, ...): the allowed CPUs in turn."""
    cpus = allowed_cpus()
    return cpus[slot % len(cpus)]


def place(option: str | None, mode: str = "lockstep", slot: int | None = None,
          claim_dir: str | None = None) -> Placement:
    """`resolve_cpus`, holding the CPU of an ``auto`` choice without a slot:
    the least busy CPU that no other process holds (`claim`); if all are
    held, the least busy one, unheld. Release the placement when the run ends.

    Raises
    ------
    PlacementError
        As `resolve_cpus`.
    """
    text = "auto" if option is None else str(option).strip().lower()
    if text != "auto" or mode != "lockstep" or slot is not None:
        return Placement(resolve_cpus(option, mode, slot))
    order = cpus_by_load()
    for cpu in order:
        fd = claim(cpu, claim_dir)
        if fd is not None:
            return Placement({cpu}, fd)
    return Placement({order[0]})


def resolve_cpus(option: str | None, mode: str = "lockstep", slot: int | None = None) -> set[int] | None:
    """The CPU set for a run's processes, or None for no pinning (nothing held:
    a run should use `place`).

    Parameters
    ----------
    option : str or None
        ``"auto"`` (or None), ``"none"``, or a comma-separated list of CPU numbers.
    mode : str
        ``"lockstep"`` or ``"realtime"``; ``auto`` pins lockstep runs only.
    slot : int, optional
        For ``auto``: the run's parallel slot; its CPU is `cpu_for_slot`
        instead of the least busy one.

    Raises
    ------
    PlacementError
        Not ``auto``/``none``/numbers, or a CPU this process may not use.
    """
    text = "auto" if option is None else str(option).strip().lower()
    if text == "none":
        return None
    if text == "auto":
        if mode != "lockstep":
            return None
        return {cpu_for_slot(slot) if slot is not None else least_busy_cpu()}
    try:
        cpus = {int(x) for x in text.split(",") if x.strip()}
    except ValueError:
        raise PlacementError(f"CPU option {option!r}: expected auto, none or CPU numbers "
                             "such as 1 or 0,1") from None
    if not cpus:
        raise PlacementError(f"CPU option {option!r} names no CPU")
    bad = sorted(cpus - set(allowed_cpus()))
    if bad:
        raise PlacementError(f"CPU option {option!r}: CPU {bad[0]} is not one this process may use "
                             f"(allowed: {','.join(map(str, allowed_cpus()))})")
    return cpus
