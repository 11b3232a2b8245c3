"""Shared fixtures: start Python services as real processes and stop them."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PY = sys.executable


def env():
    e = dict(os.environ)
    e["PYTHONPATH"] = ROOT + os.pathsep + e.get("PYTHONPATH", "")
    return e


def start_service(module: str, *args: str, timeout_s: float = 10.0):
    """Start ``python -m module args``; return (process, endpoint) once READY."""
    proc = subprocess.Popen([PY, "-m", module, *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, cwd=ROOT, env=env())
    line = proc.stdout.readline()
    if not line.startswith("READY "):
        proc.kill()
        raise RuntimeError(f"{module} did not start: {line!r} {proc.stderr.read()}")
    return proc, line.split()[1]


def stop(proc, timeout_s: float = 5.0) -> int:
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    return proc.returncode


@pytest.fixture
def echo_service():
    proc, ep = start_service("bridge.echo_service")
    yield proc, ep
    stop(proc)
