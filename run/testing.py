"""Start a Python service as a real process and stop it (tests, benchmarks)."""

from __future__ import annotations

import subprocess
import sys

from .children import ROOT, child_env  # noqa: F401 - the tests' helpers


def start_service(module: str, *args: str):
    """Start ``python -m module args``; return (process, endpoint) once READY."""
    proc = subprocess.Popen([sys.executable, "-m", module, *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, cwd=ROOT, env=child_env())
    line = proc.stdout.readline()
    if not line.startswith("READY "):
        proc.kill()
        raise RuntimeError(f"{module} did not start: {line!r} {proc.stderr.read()}")
    return proc, line.split()[1]


def stop(proc, timeout_s: float = 5.0) -> int:
    """SIGTERM, then SIGKILL after ``timeout_s``; return the exit status."""
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    return proc.returncode
