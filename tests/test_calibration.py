"""The paper's finding (a), section 7, holds in the default world: with the
unshrouded rear screws the paper's model (the execution level in paper mode)
over-predicts the X displacement at the first fix of the long move to pose 5
(ratio in the band 1.6-2.9 of docs/MODEL.md section 8), the Y prediction
stays right, and every run still succeeds (seeds 1-3); with the default
execution level, whose model has the lag, the ratio is about 1 and every run
succeeds.
``tools/calibrate_lag.py --default-only --check`` decides it from the runs."""

from __future__ import annotations

import subprocess
import sys

import pytest

from run.testing import ROOT, child_env

pytestmark = pytest.mark.process


def test_finding_a_holds_on_the_default_lag(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "tools.calibrate_lag", "--default-only", "--check",
                           "--runs", str(tmp_path / "runs"),
                           # the paper's set-point step touches the east wall near 35 s; finding (a)
                           # is measured over the whole of five_pose, so the contact is only logged
                           "--set", 'tank.contacts="allowed"'], capture_output=True, text=True, cwd=ROOT,
                          env=child_env(), timeout=600)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-2000:]
    assert "finding holds" in proc.stdout
