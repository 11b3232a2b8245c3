"""The paper's section 7 findings hold on the default plant, and the tool that
checks them says so (docs/CALIBRATION.md, "Checking the findings").

``python -m tools.calibrate_lag --default-only --check`` runs five_pose on
paper_tank, seeds 1-3, lockstep, in-process, in paper mode (``paper``: the
RunSpec's paper flag, config/paper_mode.toml) and with the default method
(``default``), and applies the criteria of `tools.paper_findings`, which
these tests apply too (one definition):

- (a) the paper's model over-predicts the X displacement at the first fix of
  the long move to pose 5 about twice;
- (b) its Y prediction is right;
- (c) every pose is reached within centimetres and nothing touches a wall;
- with the default method, whose model has the lag, that first-fix ratio is
  about 1 and every run succeeds.

The criteria must also be able to fail: with the plant's lag switched off
the model and the plant have the same surge dynamics, so the ratio is 1 (not
about 2) and the same command exits 1 naming finding (a)."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from run.testing import ROOT, child_env
from tools.paper_findings import compensated, finding_a, finding_b, finding_c

pytestmark = pytest.mark.process

SEEDS = ("1", "2", "3")


def _check(runs: str, *extra: str) -> tuple[int, dict, str]:
    """Run ``tools.calibrate_lag --default-only --check`` into ``runs``; (exit status, its JSON, stdout)."""
    env = child_env()
    env.pop("PHOENIX_EXECUTION_PARAMS", None)
    env.pop("PHOENIX_TACTICAL_PARAMS", None)
    proc = subprocess.run([sys.executable, "-m", "tools.calibrate_lag", "--default-only", "--check",
                           "--runs", runs, *extra], capture_output=True, text=True, cwd=ROOT, env=env,
                          timeout=900)
    path = os.path.join(runs, "calibration.json")
    assert os.path.exists(path), proc.stdout[-3000:] + proc.stderr[-3000:]
    with open(path, encoding="utf-8") as fh:
        return proc.returncode, json.load(fh), proc.stdout


@pytest.fixture(scope="module")
def default_plant(tmp_path_factory):
    return _check(str(tmp_path_factory.mktemp("findings")), "--seeds", *SEEDS)


def _summary(m: dict) -> dict:
    with open(os.path.join(m["run_dir"], "summary.json"), encoding="utf-8") as fh:
        return json.load(fh)


def test_check_passes_on_the_default_plant(default_plant):
    rc, res, out = default_plant
    assert rc == 0 and out.rstrip().endswith("finding holds"), out[-3000:]
    assert [m["seed"] for m in res["paper"]["runs"]] == [int(s) for s in SEEDS]
    # the paper configuration is paper mode as `make mission PAPER=1` runs it, the other the default
    assert all(_summary(m)["paper"] is True for m in res["paper"]["runs"])
    assert all(_summary(m)["paper"] is False for m in res["default"]["runs"])


def test_finding_a_paper_model_over_predicts_the_surge_about_double(default_plant):
    ms = default_plant[1]["paper"]["runs"]
    assert finding_a(ms) == [], [m["rx5"] for m in ms]


def test_finding_b_paper_model_predicts_the_sway(default_plant):
    ms = default_plant[1]["paper"]["runs"]
    assert finding_b(ms) == [], [(m["ry_med"], m["ny"], m["ry5"]) for m in ms]


def test_finding_c_paper_five_pose_reaches_every_pose_without_contact(default_plant):
    ms = default_plant[1]["paper"]["runs"]
    assert finding_c(ms) == [], [(_summary(m)["cause"], _summary(m)["contacts"]) for m in ms]


def test_default_method_compensates_the_lag(default_plant):
    ms = default_plant[1]["default"]["runs"]
    assert compensated(ms) == [], [(m["outcome"], m["rx5"], m["final_error_max_m"]) for m in ms]


def test_check_fails_when_the_plant_has_no_lag(tmp_path):
    rc, res, out = _check(str(tmp_path), "--seeds", "1", "--set", "thrusters.lag=false")
    assert rc == 1 and out.rstrip().endswith("FINDING DOES NOT HOLD"), out[-3000:]
    (m,) = res["paper"]["runs"]
    # no lag in the plant nor in the paper's model: the same surge dynamics, the ratio is 1
    assert abs(m["rx5"] - 1.0) < 0.1, m["rx5"]
    assert res["paper"]["failures"]["a"], res["paper"]["failures"]
    assert finding_a([m]) == res["paper"]["failures"]["a"]
