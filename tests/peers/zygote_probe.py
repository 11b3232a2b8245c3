"""A child that reports its own process state, to compare a fork-server child
(run/zygote.py) with a ``python -m`` one (tests/test_zygote.py).

``python -m tests.peers.zygote_probe [--exit N | --raise | --serve]``:
prints one JSON line (argv, path, environment, folder, std streams, signal
dispositions, session, death signal, CPUs, open fds), writes ``probe stderr``
to stderr, leaves ``probe tail`` unflushed on stdout and ``atexit ran`` for an
atexit handler, then exits with status N (default 0), raises, or (``--serve``)
prints ``READY probe`` and sleeps until a signal ends it.
"""

from __future__ import annotations

import atexit
import ctypes
import json
import os
import signal
import sys
import time

#: prctl option: read the parent-death signal (linux/prctl.h).
PR_GET_PDEATHSIG = 2


def state() -> dict:
    libc = ctypes.CDLL(None, use_errno=True)
    sig = ctypes.c_int(0)
    libc.prctl(PR_GET_PDEATHSIG, ctypes.byref(sig), 0, 0, 0)
    streams = {}
    for name in ("stdin", "stdout", "stderr"):
        s = getattr(sys, name)
        streams[name] = {"fileno": s.fileno(), "encoding": s.encoding, "errors": s.errors,
                         "line_buffering": s.line_buffering, "write_through": s.write_through,
                         "mode": s.mode, "name": s.name, "isatty": s.isatty(),
                         "dunder_same": getattr(sys, f"__{name}__") is s}
    mask = os.umask(0)
    os.umask(mask)
    return {
        "argv": sys.argv, "path": sys.path, "env": dict(os.environ), "cwd": os.getcwd(),
        "name": __name__, "spec": __spec__.name if __spec__ else None,
        "module_imported_too": "tests.peers.zygote_probe" in sys.modules,
        "streams": streams, "stdin_read": sys.stdin.read(),
        "signals": {s.name: str(signal.getsignal(s)) for s in (signal.SIGINT, signal.SIGTERM, signal.SIGPIPE,
                                                               signal.SIGCHLD, signal.SIGHUP, signal.SIGXFSZ)},
        "session_leader": os.getsid(0) == os.getpid(), "group_leader": os.getpgid(0) == os.getpid(),
        "pdeathsig": sig.value, "cpus": sorted(os.sched_getaffinity(0)),
        "fds": sorted(int(f) for f in os.listdir("/proc/self/fd")),
        "umask": mask, "nice": os.nice(0), "flags": list(sys.flags),
    }


def main() -> None:
    atexit.register(lambda: sys.stderr.write("atexit ran\n"))
    if "--serve" in sys.argv:
        print("READY probe", flush=True)
        while True:
            time.sleep(1.0)
    print(json.dumps(state()), flush=True)
    sys.stderr.write("probe stderr\n")
    sys.stdout.write("probe tail")          # not flushed: the interpreter's exit must flush it
    if "--raise" in sys.argv:
        raise RuntimeError("probe raised")
    if "--exit" in sys.argv:
        sys.exit(int(sys.argv[sys.argv.index("--exit") + 1]))


if __name__ == "__main__":
    main()
