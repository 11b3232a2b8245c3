"""Shared fixtures: Python services as real processes."""

from __future__ import annotations

import pytest

from bridge.testing import ROOT, child_env, start_service, stop  # noqa: F401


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
