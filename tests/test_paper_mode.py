"""Paper mode still means what it says (config/paper_mode.toml, ``--paper``).

- every key of the file names a field of TacticalParams ([tactical]) or
  ExecutionParams ([execution]), read here from the dataclasses themselves;
- a file with a key that names no field is refused;
- in a ``--paper`` run each service logs the parameters that differ from its
  defaults; they are exactly the file's entries that differ from the
  defaults, with the file's values, so every switch is off in the running
  processes; summary.json records the mode and what it changed, and the
  header line says it.
"""

from __future__ import annotations

import ast
import dataclasses
import math
import os
import tomllib

import pytest

from run.testing import ROOT
from execution.params import ExecutionParams, load_params
from tactical.params import TacticalParams

pytestmark = [pytest.mark.process, pytest.mark.mission]

PAPER_FILE = os.path.join(ROOT, "config", "paper_mode.toml")


def paper_file() -> dict:
    with open(PAPER_FILE, "rb") as fh:
        return tomllib.load(fh)


def defaults() -> dict:
    ex = load_params()
    return {"tactical": {f.name: getattr(TacticalParams(), f.name) for f in dataclasses.fields(TacticalParams)},
            "execution": {f.name: getattr(ex, f.name) for f in dataclasses.fields(ExecutionParams)
                          if f.name not in ("vehicle", "control")}}


def test_every_key_names_a_real_field():
    doc = paper_file()
    assert set(doc) <= {"tactical", "execution"} and doc
    d = defaults()
    for sec, table in doc.items():
        for key, value in table.items():
            assert key in d[sec], f"[{sec}] {key} is not a field"
            assert type(value) is type(d[sec][key]) or isinstance(d[sec][key], float), (sec, key, value)


def test_the_paper_switches_named_by_the_issue_are_off():
    doc = paper_file()
    assert doc["tactical"]["fix_gate_m"] == math.inf          # no fix gate
    assert doc["execution"]["current_estimation"] is False    # no current estimate
    assert doc["execution"]["fix_mode"] == "reset"            # K = 1 (eq 24)
    assert doc["execution"]["lag_compensation"] is False      # no force-lag model
    assert "apply_at_arrival" not in doc["execution"]         # eq 22 at the fix's time T (the default)
    assert doc["tactical"]["bearing_from_edges"] is False     # eq 20 from the central ping


def test_a_key_that_names_no_field_is_refused(tmp_path):
    from run.supervisor import MissionRefused, load_paper_mode
    p = tmp_path / "paper.toml"
    p.write_text("[tactical]\nfix_gate_meters = inf\n")
    with pytest.raises(MissionRefused, match="fix_gate_meters is not a field of TacticalParams"):
        load_paper_mode(str(p))
    p.write_text("[world]\nx = 1\n")
    with pytest.raises(MissionRefused, match=r"unknown section \[world\]"):
        load_paper_mode(str(p))


def test_execution_service_refuses_an_unknown_param():
    from execution.service import parse_params
    assert parse_params(["current_estimation=false", 'fix_mode="variance"', "history_s=12", "model.b_x_kg_m=70"]) == {
        "execution": {"current_estimation": False, "fix_mode": "variance", "history_s": 12},
        "model": {"b_x_kg_m": 70}}
    with pytest.raises(SystemExit, match="unknown ExecutionParams field 'no_such'"):
        parse_params(["no_such=1"])


def logged_changes(path: str) -> dict:
    """The 'params changed from the defaults' line of a service's log, as a dict."""
    with open(path, encoding="utf-8") as fh:
        line = next(ln for ln in fh if "params changed from the defaults: " in ln)
    text = line.split("params changed from the defaults: ", 1)[1].strip()
    if text == "none":
        return {}
    out = {}
    for item in text.split(", "):
        k, _, v = item.partition("=")
        out[k] = math.inf if v == "inf" else ast.literal_eval(v)
    return out


#: five_pose in paper mode on paper_tank, seed 1, on the services (each service logs its
#: parameters): shared by the two tests below (conftest.py `shared_runs`).
PAPER_FIVE_POSE = ("--mission", "five_pose", "--paper")
#: five_pose in paper mode on strong_lag: tests/test_outcomes.py's run (the override is
#: the default value: the same run as without it).
PAPER_STRONG_LAG = ("--mission", "five_pose", "--paper", "--scenario", "strong_lag",
                    "--set", "sonar.range_noise_m=0.01", "--engine", "inproc")


def test_a_paper_run_gives_every_service_its_paper_values(shared_runs):
    proc, run_dir, s = shared_runs.mission(*PAPER_FIVE_POSE)
    assert s is not None, proc.stdout + proc.stderr
    doc, d = paper_file(), defaults()
    assert s["paper"] is True and s["paper_overrides"] == doc
    assert "paper mode" in proc.stdout.splitlines()[0]
    for sec, log in (("tactical", "tactical.log"), ("execution", "execution.log")):
        got = logged_changes(os.path.join(run_dir, log))
        want = {k: v for k, v in doc.get(sec, {}).items() if v != d[sec][k]}
        assert got == want, (sec, got, want)
        # every entry is in force: changed as logged, or already the default
        for k, v in doc.get(sec, {}).items():
            assert got.get(k, d[sec][k]) == v


def test_paper_five_pose_succeeds_without_contact(shared_runs):
    """five_pose in paper mode (issue 14), seed 1: every pose reached, no contact (the run of
    the test above). On the strong_lag plant (the old default lag) it touches a wall:
    docs/CALIBRATION.md, 'Why paper-mode five_pose touches the walls'."""
    proc, _, s = shared_runs.mission(*PAPER_FIVE_POSE)
    assert s is not None, proc.stdout + proc.stderr
    assert s["seed"] == 1 and s["scenario"] == "paper_tank"
    assert s["paper"] is True
    assert s["contacts"] == [], s["contacts"]
    assert s["outcome"] == "success", s["cause"]
    assert [p["outcome"] for p in s["phases"] if str(p["name"]).startswith("pose")] == ["reached"] * 5


def test_paper_five_pose_touches_a_wall_on_strong_lag(shared_runs):
    """The robustness scenario strong_lag (the old plant, a = 0.05) keeps the known overshoot: the paper's
    method passes pose 1 by about 0.33 m, more than the 0.28 m the tank leaves ahead of the head
    (docs/CALIBRATION.md), so the head touches the east wall and the run fails on the contact."""
    proc, _, s = shared_runs.mission(*PAPER_STRONG_LAG)
    assert s is not None, proc.stdout + proc.stderr
    assert s["seed"] == 1 and s["scenario"] == "strong_lag" and s["paper"] is True
    assert s["outcome"] == "failure", s["cause"]
    first = s["contacts"][0]
    assert (first["obstacle"], first["body"]) == ("east_wall", "head"), s["contacts"]
    assert 30.0 < first["t"] < 45.0, first
