"""Run the Python tests as N concurrent pytest processes (and the plunit suites
beside them): what `make test` and `make test-fast` run.

    python tests/shards.py --shards 2 --prolog            # make test
    python tests/shards.py --shards 2 --prolog -m "not process"   # make test-fast
    python tests/shards.py --shards 1 -k faults           # one process, as plain pytest

Each pytest process gets ``PHOENIX_TEST_SHARD=K/N`` and keeps its share of
the collected tests (tests/conftest.py, `assign_shards`: whole modules, and
all the tests on the session's shared runs together). Most of the slow tests
wait on processes or on the wall clock (stall limits, pings, real-time
runs); two processes overlap those waits and use the second core. Each one
writes to a file of its own; the outputs are printed one after the other
when all have ended, and the exit status is the first non-zero one (a shard
that selected no test, status 5, counts as passed). Every argument after the
options goes to each pytest; PYTEST_ADDOPTS is passed on (e.g.
``--durations=30``).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
#: Wall-clock limit of the whole run, s: a guard (each test has its own
#: timeout, pyproject.toml), far above the suite's time on a loaded machine.
TOTAL_TIMEOUT_S = 3600.0
#: pytest's status when a selection holds no test.
NO_TESTS = 5


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--shards", type=int, default=2, help="pytest processes at once (default 2)")
    ap.add_argument("--prolog", action="store_true", help="also run the plunit suites (tests/prolog/run_all.pl)")
    args, pytest_args = ap.parse_known_args(argv)
    if args.shards < 1:
        ap.error("--shards must be at least 1")
    jobs = []
    if args.prolog:
        jobs.append(("plunit", ["swipl", "-q", "tests/prolog/run_all.pl"], {}))
    for k in range(1, args.shards + 1):
        env = {"PHOENIX_TEST_SHARD": f"{k}/{args.shards}"} if args.shards > 1 else {}
        jobs.append((f"pytest shard {k}/{args.shards}",
                     [sys.executable, "-m", "pytest", "-q", *(pytest_args or ["tests"])], env))
    print(f"==== {', '.join(name for name, _, _ in jobs)}: at once; each output follows when all have ended",
          flush=True)
    t0 = time.monotonic()
    with tempfile.TemporaryDirectory(prefix="phoenix-shards-") as tmp:
        running = []
        for i, (name, cmd, extra) in enumerate(jobs):
            log = open(os.path.join(tmp, f"{i}.log"), "w+", encoding="utf-8")
            proc = subprocess.Popen(cmd, cwd=ROOT, stdout=log, stderr=subprocess.STDOUT,
                                    env={**os.environ, **extra})
            running.append((name, cmd, proc, log))
        status, empty = 0, 0
        for name, cmd, proc, log in running:
            try:
                rc = proc.wait(timeout=max(1.0, TOTAL_TIMEOUT_S - (time.monotonic() - t0)))
            except subprocess.TimeoutExpired:
                proc.kill()
                rc = proc.wait()
                print(f"{name}: killed after {TOTAL_TIMEOUT_S:.0f} s", flush=True)
            log.seek(0)
            print(f"==== {name}: {' '.join(cmd[1:] if cmd[0] == sys.executable else cmd)}", flush=True)
            sys.stdout.write(log.read())
            log.close()
            print(f"==== {name}: exit status {rc}", flush=True)
            if rc == NO_TESTS and name.startswith("pytest") and args.shards > 1:
                rc, empty = 0, empty + 1
            status = status or rc
        if empty == args.shards:
            status = status or NO_TESTS           # no shard selected any test
    print(f"==== all done in {time.monotonic() - t0:.1f} s wall, exit status {status}", flush=True)
    return status


if __name__ == "__main__":
    sys.exit(main())
