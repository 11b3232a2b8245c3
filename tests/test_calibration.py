"""The paper's section 7 findings hold on the default plant (docs/CALIBRATION.md,
"Why paper-mode five_pose touches the walls").

In paper mode (``--paper``: the paper's method, no lag in the model, K = 1),
five_pose on paper_tank, seeds 1-3:

- (a) the model over-predicts the X displacement at the first fix of the long
  move to pose 5 about twice (median over the seeds in the band 1.6-2.9 of
  docs/MODEL.md section 8; every run whose first fix of the move comes within
  `SHORT_FIX_S` at least 1.3: a later first fix falls when the move is nearly
  over and reads about 1 whatever the lag);
- (b) the Y prediction is right (median Y ratio over the moves within 0.1 of 1,
  and at that first fix nearer 1 than the X ratio);
- (c) every pose is reached within centimetres and nothing touches a wall.

With the default execution level, whose model has the lag, the same first-fix
ratio is about 1 and every run succeeds (``tools.calibrate_lag``'s "default"
configuration: the paper's set-point steps, the default estimator)."""

from __future__ import annotations

import json
import math
import os
import statistics
import subprocess
import sys

import pytest

from run.testing import ROOT, child_env
from tools.calibrate_lag import (FINAL_ERROR_MAX_M, PAPER_FINAL_ERROR_MAX_M, X_RATIO_MIN_EACH, X_RATIO_RANGE,
                                 Y_MEDIAN_TOL, compensated_ratio_holds, measure, run_mission)

pytestmark = pytest.mark.process

SEEDS = (1, 2, 3)
#: A first fix of the pose-5 move later than this (s after the previous fix) is not a reading of (a).
SHORT_FIX_S = 6.0


def _paper_run(runs: str, seed: int) -> str:
    env = child_env()
    env.pop("PHOENIX_EXECUTION_PARAMS", None)
    env.pop("PHOENIX_TACTICAL_PARAMS", None)
    proc = subprocess.run([sys.executable, "-m", "tools.mission", "--mission", "five_pose", "--paper",
                           "--engine", "inproc", "--seed", str(seed), "--no-figures", "--runs", runs],
                          capture_output=True, text=True, cwd=ROOT, env=env, timeout=600)
    line = [x for x in proc.stdout.splitlines() if "run folder:" in x]
    assert line, proc.stdout[-3000:] + proc.stderr[-2000:]
    return line[0].split("run folder:", 1)[1].strip()


@pytest.fixture(scope="module")
def paper_runs(tmp_path_factory):
    runs = str(tmp_path_factory.mktemp("paper_findings"))
    return [measure(_paper_run(runs, s)) for s in SEEDS]


def test_finding_c_paper_five_pose_reaches_every_pose_without_contact(paper_runs):
    for m in paper_runs:
        with open(os.path.join(m["run_dir"], "summary.json"), encoding="utf-8") as fh:
            s = json.load(fh)
        assert s["paper"] is True
        assert m["outcome"] == "success" and m["contacts"] == 0, (m["run_dir"], s["cause"], s["contacts"])
        assert m["poses_reached"] == 5
        assert m["final_error_max_m"] <= PAPER_FINAL_ERROR_MAX_M, m


def test_finding_a_paper_model_over_predicts_the_surge_about_double(paper_runs):
    ratios = [m["rx5"] for m in paper_runs]
    assert all(math.isfinite(r) for r in ratios), ratios
    assert X_RATIO_RANGE[0] <= statistics.median(ratios) <= X_RATIO_RANGE[1], ratios
    for m in paper_runs:
        if m["dt5"] <= SHORT_FIX_S:
            assert m["rx5"] >= X_RATIO_MIN_EACH, (m["run_dir"], m["rx5"], m["dt5"])
    assert any(m["dt5"] <= SHORT_FIX_S for m in paper_runs), [m["dt5"] for m in paper_runs]


def test_finding_b_paper_model_predicts_the_sway(paper_runs):
    for m in paper_runs:
        assert m["ny"] >= 5 and abs(m["ry_med"] - 1.0) <= Y_MEDIAN_TOL, (m["run_dir"], m["ry_med"], m["ny"])
        # at the same first fix of the pose-5 move the Y prediction is the better one
        if m["dt5"] <= SHORT_FIX_S:
            assert abs(m["ry5"] - 1.0) < abs(m["rx5"] - 1.0), (m["run_dir"], m["rx5"], m["ry5"])


def test_default_method_compensates_the_lag(tmp_path):
    ms = [measure(run_mission(str(tmp_path / "default"), s, "paper_tank", {}, execution={})) for s in SEEDS]
    for m in ms:
        assert m["outcome"] == "success" and m["contacts"] == 0, m
        assert m["final_error_max_m"] <= FINAL_ERROR_MAX_M, m
    assert compensated_ratio_holds(ms), [m["rx5"] for m in ms]
