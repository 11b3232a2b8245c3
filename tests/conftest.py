"""Shared fixtures: Python services as real processes."""

from __future__ import annotations

import pytest

from bridge.testing import ROOT, child_env, start_service, stop  # noqa: F401


@pytest.fixture
def echo_service():
    proc, ep = start_service("bridge.echo_service")
    yield proc, ep
    stop(proc)
