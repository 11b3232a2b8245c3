"""End to end: five_pose in the default world with the default execution
level (lag model, Kalman fix update, settled current estimate).

Independent references: the world's truth in telemetry.csv, the run before
this execution level (251.5 s of simulated time on seed 1, docs/ESTIMATION.md)
and the issue's failure (a current of -0.044 m/s learnt from the lag error in
still water at pose 2)."""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys

import pytest

#: they run whole missions (not in `make test-fast`)
pytestmark = [pytest.mark.process, pytest.mark.mission]

from run.testing import ROOT, child_env
from tools.calibrate_lag import measure

NEW_COLUMNS = ["P_X", "P_Y", "P_u", "P_v", "cX_hat", "cY_hat", "current_on"]


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    runs = tmp_path_factory.mktemp("exec_e2e")
    env = child_env()
    env.pop("PHOENIX_EXECUTION_PARAMS", None)
    # the first-fix ratio measures the model on the paper's set-point steps (long saturated moves)
    env["PHOENIX_TACTICAL_PARAMS"] = 'guidance="step"'
    proc = subprocess.run([sys.executable, "-m", "tools.mission", "--mission", "five_pose", "--seed", "1",
                           "--no-figures", "--runs", str(runs)], capture_output=True, text=True, cwd=ROOT,
                          env=env, timeout=600)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-2000:]
    line = [x for x in proc.stdout.splitlines() if "run folder:" in x][0]
    return line.split("run folder:", 1)[1].strip()


def test_telemetry_has_the_estimator_columns_at_the_end(run_dir):
    with open(os.path.join(run_dir, "telemetry.csv"), encoding="utf-8") as fh:
        head = next(csv.reader(fh))
    assert head[-len(NEW_COLUMNS):] == NEW_COLUMNS
    assert head[:4] == ["t", "phase", "X", "Y"]


def test_no_current_learnt_in_still_water(run_dir):
    with open(os.path.join(run_dir, "telemetry.csv"), encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    assert max(abs(float(r["cX_hat"])) + abs(float(r["cY_hat"])) for r in rows) < 0.01
    # the variances are finite and positive throughout
    assert all(0.0 < float(r["P_u"]) < 1.0 for r in rows)


def test_the_model_follows_the_sonar_and_the_run_is_faster(run_dir):
    m = measure(run_dir)
    with open(os.path.join(run_dir, "summary.json"), encoding="utf-8") as fh:
        s = json.load(fh)
    assert s["outcome"] == "success"
    assert 0.8 <= m["rx5"] <= 1.25, m["rx5"]           # the paper's model: about 2
    assert m["ve_before_med"] < 0.01 and m["ve_after_med"] < 0.01, m   # before: 3.2 cm/s
    assert m["contacts"] == 0
    assert s["sim_time_s"] < 251.5
