"""The fast subset of the regression suite, through tools.regress (part of make test).

Runs the cases marked ``fast = true`` in tests/regression/ plus a copy of one
of them with an impossible bound, two at a time, and checks that pass and
fail are both detected.
"""

import copy
import os

import pytest

from tools import regress
from run.supervisor import edit_mission_file

pytestmark = [pytest.mark.process, pytest.mark.mission]


@pytest.fixture(scope="module")
def verdicts(tmp_path_factory):
    cases = regress.load_suite(fast_only=True)
    assert {c["name"] for c in cases} >= {"station_keep_paper_tank", "lost_target_sonar_fail"}
    bad = copy.deepcopy(next(c for c in cases if c["name"] == "lost_target_sonar_fail"))
    bad["name"] = "impossible_bound"
    bad["bounds"] = {"sim_time_s": [1.0e6, 2.0e6]}  # beyond the budget and max_sim_time_s
    out = tmp_path_factory.mktemp("regress")
    vs = regress.run_suite(cases + [bad], str(out), workers=2, quiet=True)
    regress.write_report(vs, str(out), 0.0, 2)
    return {v["name"]: v for v in vs}, out


def test_fast_cases_pass(verdicts):
    vs, _ = verdicts
    for name in ("station_keep_paper_tank", "lost_target_sonar_fail"):
        assert vs[name]["status"] == "pass", vs[name]["failed"]
        assert all(r["ok"] for r in vs[name]["metrics"]) and vs[name]["metrics"]


def test_impossible_bound_fails(verdicts):
    vs, out = verdicts
    v = vs["impossible_bound"]
    assert v["status"] == "FAIL" and regress.counts_as_failure(v)
    assert any(f.startswith("sim_time_s = ") for f in v["failed"])
    md = (out / "regress.md").read_text()
    assert "| impossible_bound | **FAIL** |" in md and (out / "bounds.png").exists()


def test_wrong_trace_and_outcome_detected(verdicts):
    vs, out = verdicts
    case = regress.load_case(os.path.join(regress.CASES_DIR, "station_keep_paper_tank.toml"))
    res = {"summary": __import__("json").load(open(os.path.join(vs[case["name"]]["run_dir"], "summary.json"))),
           "run_dir": vs[case["name"]]["run_dir"]}
    case["expect"] = {"outcome": "failure", "trace": ["dive:reached", "search:timeout"]}
    v = regress.check_case(case, res)
    assert not v["passed"]
    assert any("outcome success" in f for f in v["failed"])
    assert any("trace differs at step 2: search:target_found (expected search:timeout)" in f for f in v["failed"])
    case["known_failure"] = "marked"
    assert regress.status_of(case, False) == "xfail" and regress.status_of(case, True) == "XPASS"


def test_mission_edit_replaces_and_adds_options(tmp_path):
    """The edit is made on terms (strategic/mission_edit.pl): the phases'
    option lists are read back as the validator reads them."""
    src = os.path.join(regress.ROOT, "missions", "station_keep.pl")
    dst = str(tmp_path / "edited.pl")
    edit_mission_file(src, {"search": {"time_limit": 2.0}, "approach": {"no_progress": 1.0},
                            "finish": {"time_limit": 3}}, dst)
    new = open(dst).read()
    assert "phase(search, sweep, [time_limit(2.0)]" in new
    assert "[time_limit(300), no_progress(1.0)]" in new
    assert "phase(finish, surface, [time_limit(3.0)]" in new
    assert new.count("phase(") == open(src).read().count("\nphase(")
    with pytest.raises(ValueError, match="mission has no phase nosuch"):
        edit_mission_file(src, {"nosuch": {"time_limit": 1}}, str(tmp_path / "x.pl"))
    with pytest.raises(ValueError):                     # not a number
        edit_mission_file(src, {"search": {"time_limit": "soon"}}, str(tmp_path / "y.pl"))
