"""Shared fixtures: Python services as real processes; a CPU claim folder
of this test session's own; hypothesis without wall-clock deadlines."""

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
