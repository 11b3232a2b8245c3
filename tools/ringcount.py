"""Instructions of one services-engine ring tick, per thread: ``python -m tools.ringcount``.

The services engine's three services run as threads of one process
(`engine.threaded.ThreadedServices`: the world, the execution and the
tactical services, each with its own ZeroMQ sockets and I/O thread) and the
world makes ``--short`` ticks, then, in a second process, ``--long`` ticks,
each under ``valgrind --tool=callgrind --separate-threads=yes``. A thread's
count of one tick is the difference of its two totals over the difference
of the tick counts, so the set-up (imports, sockets, the first ticks)
cancels out. Instruction counts do not depend on how fast the machine is
that day: they are how docs/PERFORMANCE.md compares two versions of the
code (sections 21 and 22).

Threads are named by their number in callgrind's output: on CPython 3.11
with pyzmq 1 is the world (the main thread), 6 the execution service, 7 the
tactical service, and 3, 5 and 9 the ZeroMQ I/O threads (the order the
threads are started in; ``--keep DIR`` keeps the callgrind files for
``callgrind_annotate``).

``python -m tools.ringcount --child N`` is what runs under callgrind: N ring
ticks and nothing else (``PHOENIX_RING=1``).
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile

__all__ = ["per_tick", "thread_totals", "ticks"]

#: Default tick counts of the two runs (the per-tick figure is their difference over 500).
SHORT_TICKS = 300
LONG_TICKS = 800
#: Longest a callgrind run may take, s (a run of 800 ticks takes about 2-3 min).
RUN_TIMEOUT_S = 1800


def ticks(n: int) -> None:
    """Make ``n`` ring ticks of `engine.threaded.ThreadedServices` (in this process)."""
    if n < 1:
        raise ValueError(f"ticks must be >= 1, got {n}")
    from engine.threaded import ThreadedServices
    old = os.environ.get("PHOENIX_RING")
    os.environ["PHOENIX_RING"] = "1"          # read when the world's ring opens
    try:
        with tempfile.TemporaryDirectory(prefix="ringcount-") as d:
            lv = ThreadedServices(d)
            try:
                lv.start()
                if lv.ss.ring is None:
                    raise RuntimeError("the world's ring did not open (PHOENIX_RING=1)")
                for _ in range(n):
                    lv.ss.step()
            finally:
                lv.close()
    finally:
        if old is None:
            del os.environ["PHOENIX_RING"]
        else:
            os.environ["PHOENIX_RING"] = old


def thread_totals(folder: str) -> dict[int, int]:
    """Thread number -> total instructions, from the callgrind files of one run
    (``cg.out.<pid>-<thread>``, thread 1 the main one; with
    ``--separate-threads=yes`` callgrind also leaves an empty
    ``cg.out.<pid>``, which is skipped)."""
    out = {}
    for name in sorted(os.listdir(folder)):
        if not name.startswith("cg.out."):
            continue
        m = re.search(r"-(\d+)$", name)
        if m is None and os.path.getsize(os.path.join(folder, name)) == 0:
            continue
        tid = int(m.group(1)) if m else 1
        total = None
        with open(os.path.join(folder, name), encoding="utf-8", errors="replace") as fh:
            for line in fh:
                if line.startswith(("summary:", "totals:")):
                    total = int(line.split()[1])
        if total is None:
            raise ValueError(f"{name}: no summary or totals line (callgrind did not finish?)")
        out[tid] = total
    return out


def per_tick(short: dict[int, int], long: dict[int, int], n_short: int, n_long: int) -> dict[int, float]:
    """Thread -> instructions a tick: (long - short) / (n_long - n_short); a
    thread missing from one run counts 0 there."""
    if n_long <= n_short:
        raise ValueError(f"the long run must have more ticks than the short one, got {n_short} and {n_long}")
    return {t: (long.get(t, 0) - short.get(t, 0)) / (n_long - n_short) for t in sorted(set(short) | set(long))}


def _callgrind(n: int, folder: str, log: str) -> None:
    os.makedirs(folder, exist_ok=True)
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    env = {**os.environ, "PYTHONHASHSEED": "0", "OPENBLAS_NUM_THREADS": "1",
           "PYTHONPATH": root, "PHOENIX_ROOT": root}
    argv = ["valgrind", "--tool=callgrind", "--separate-threads=yes",
            f"--callgrind-out-file={folder}/cg.out.%p", sys.executable, "-m", "tools.ringcount", "--child", str(n)]
    with open(log, "w", encoding="utf-8") as fh:
        rc = subprocess.run(argv, cwd=root, env=env, stdout=fh, stderr=subprocess.STDOUT,
                            timeout=RUN_TIMEOUT_S).returncode
    if rc != 0:
        raise RuntimeError(f"callgrind of {n} ticks failed (exit {rc}): see {log}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--short", type=int, default=SHORT_TICKS, help=f"ticks of the first run (default {SHORT_TICKS})")
    ap.add_argument("--long", type=int, default=LONG_TICKS, help=f"ticks of the second run (default {LONG_TICKS})")
    ap.add_argument("--keep", default=None, help="keep the callgrind files in this folder")
    ap.add_argument("--child", type=int, default=None, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child is not None:
        ticks(args.child)
        return 0
    if shutil.which("valgrind") is None:
        print("ringcount: valgrind is not installed (apt-get install valgrind)", file=sys.stderr)
        return 2
    if args.long <= args.short or args.short < 1:
        print(f"ringcount: need 1 <= --short < --long, got {args.short} and {args.long}", file=sys.stderr)
        return 2
    work = args.keep or tempfile.mkdtemp(prefix="ringcount-")
    try:
        got = {}
        for n in (args.short, args.long):
            d = os.path.join(work, str(n))
            shutil.rmtree(d, ignore_errors=True)
            _callgrind(n, d, os.path.join(work, f"{n}.log"))
            got[n] = thread_totals(d)
        rows = per_tick(got[args.short], got[args.long], args.short, args.long)
        for t, v in rows.items():
            print(f"thread {t:3d}: {got[args.short].get(t)} -> {got[args.long].get(t)}  per tick {v:10.0f}")
        print(f"all: {sum(rows.values()):.0f}")
    finally:
        if args.keep is None:
            shutil.rmtree(work, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
