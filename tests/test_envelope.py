"""The envelope benchmark's parts: the draws, the mission text, the contact
check on a track, the summary figures (tools/envelope.py)."""

from __future__ import annotations

import math
import os

import pytest

from sim.scenario import load_scenario
from tools import envelope as env
from run.supervisor import tank_arg, validate_mission

BOUNDS = (-3.04, 2.96, -3.0, 3.0)
X_S = 0.5


def test_drawn_poses_lie_in_the_envelope_and_repeat_with_the_seed():
    lim = env.EnvelopeLimits()
    poses = env.draw_poses(300, 5, lim, BOUNDS, X_S)
    assert poses == env.draw_poses(300, 5, lim, BOUNDS, X_S)
    assert poses != env.draw_poses(300, 6, lim, BOUNDS, X_S)
    for X, Y, psi in poses:
        # checked by hand here, not with EnvelopeLimits.contains
        assert math.hypot(X, Y) >= 1.2
        assert -3.04 + 0.35 <= X <= 2.96 - 0.35 and -3.0 + 0.35 <= Y <= 3.0 - 0.35
        hx, hy = X + X_S * math.cos(psi), Y + X_S * math.sin(psi)
        assert -3.04 + 0.1 <= hx <= 2.96 - 0.1 and -3.0 + 0.1 <= hy <= 3.0 - 0.1
    # any heading: every quadrant of heading is drawn
    quads = {int((psi + math.pi) // (math.pi / 2)) for _, _, psi in poses}
    assert quads == {0, 1, 2, 3}


def test_limits_refuse_each_edge():
    lim = env.EnvelopeLimits()
    assert lim.contains(1.5, 1.5, 0.0, BOUNDS, X_S)
    assert not lim.contains(1.0, 0.5, 0.0, BOUNDS, X_S)            # 1.12 m from the cylinder
    assert not lim.contains(2.70, 0.0, math.pi, BOUNDS, X_S)       # CoM 0.26 m from the east wall
    assert lim.contains(2.50, 0.0, math.pi, BOUNDS, X_S)           # facing away: the head is inside
    assert not lim.contains(2.50, 0.0, 0.0, BOUNDS, X_S)           # head at 3.00 m: beyond the wall
    assert not lim.contains(2.40, 0.0, 0.0, BOUNDS, X_S)           # head 0.06 m from the wall (< 0.10)
    assert lim.contains(2.35, 0.0, 0.0, BOUNDS, X_S)               # head 0.11 m from the wall


def test_an_empty_envelope_is_refused_not_looped_on():
    with pytest.raises(ValueError, match="empty"):
        env.draw_poses(3, 1, env.EnvelopeLimits(d_min_m=10.0), BOUNDS, X_S)


@pytest.mark.process
def test_generated_missions_pass_the_strategic_validator(tmp_path):
    spec = env.EnvelopeSpec(n=3, seed=3)
    cases, scenario = env.plan(spec, "paper_tank")
    assert [c["seed"] for c in cases] == [3, 4, 5]
    for c in cases:
        p = tmp_path / f"{c['id']}.pl"
        p.write_text(c["text"], encoding="utf-8")
        validate_mission(str(p), tank_arg(scenario))        # raises MissionRefused if not


def _row(t, X, Y, psi):
    return {"t": t, "X": X, "Y": Y, "psi": psi}


def test_track_contacts_names_each_onset_once():
    g, r = 0.05, 0.25
    track = [_row(0.0, 2.0, 0.0, 0.0),
             _row(0.1, 2.41, 0.0, 0.0),               # head at 2.91 = 2.96 - 0.05: held by the bumper
             _row(0.2, 2.41, 0.0, 0.0),               # still in contact: no new onset
             _row(0.3, 2.0, 0.0, 0.0),
             _row(0.4, -0.6, 0.0, 0.0),               # head at -0.1: inside the cylinder
             _row(0.5, 0.0, -2.95, -math.pi / 2)]     # CoM and head past the south wall's clearance
    got = env.track_contacts(track, BOUNDS, g, r, X_S)
    assert [(c["t"], c["body"], c["obstacle"]) for c in got] == [
        (0.1, "head", "east wall"), (0.4, "head", "cylinder"),
        (0.5, "com", "south wall"), (0.5, "head", "south wall")]


def test_summary_counts_contacts_as_failures():
    rows = [{"success": True, "contacts": [], "reached": True, "completion_error_m": 0.02,
             "station_error_m": 0.03, "max_fix_gap_s": 4.0, "cause": ""},
            {"success": False, "contacts": [{"t": 1.0}], "reached": True, "completion_error_m": 0.04,
             "station_error_m": 0.05, "max_fix_gap_s": 6.0, "cause": ""},
            {"success": False, "contacts": [], "reached": False, "completion_error_m": None,
             "station_error_m": None, "max_fix_gap_s": 30.0, "cause": "pose:target_lost"}]
    s = env.summarise(rows)
    assert s["runs"] == 3 and s["successes"] == 1 and s["runs_with_contact"] == 1
    assert s["completion_error_m"]["median"] == pytest.approx(0.03)
    assert s["completion_error_m"]["max"] == pytest.approx(0.04)
    assert s["max_fix_gap_s"]["max"] == 30.0
    assert s["causes"] == {"contact": 1, "pose:target_lost": 1}


def test_summary_counts_hull_refusals_apart_from_failures():
    """A pose refused for the hull limit is neither a success nor a failure:
    it is left out of the success rate and of the causes."""
    ok = {"success": True, "contacts": [], "reached": True, "completion_error_m": 0.01,
          "station_error_m": 0.02, "max_fix_gap_s": 5.0, "cause": "", "hull_refused": False}
    refused = {"success": False, "contacts": [], "reached": False, "completion_error_m": None,
               "station_error_m": None, "max_fix_gap_s": None, "cause": "m.pl:11: ... hull limit",
               "hull_refused": True}
    lost = {**ok, "success": False, "reached": False, "cause": "pose:target_lost"}
    s = env.summarise([ok, ok, ok, refused, lost])
    assert (s["runs"], s["refused_hull_limit"], s["attempted"], s["successes"]) == (5, 1, 4, 3)
    assert s["success_rate"] == pytest.approx(3 / 4)
    assert s["causes"] == {"pose:target_lost": 1}
    # rows without the key (no hull): as before
    s = env.summarise([{k: v for k, v in ok.items() if k != "hull_refused"}])
    assert (s["refused_hull_limit"], s["attempted"], s["success_rate"]) == (0, 1, 1.0)


@pytest.mark.process
@pytest.mark.mission
def test_a_small_envelope_runs_end_to_end_and_writes_its_report(tmp_path):
    spec = env.EnvelopeSpec(n=2, seed=77, scenarios=("paper_tank",))
    rep = env.run_envelope(spec, out=str(tmp_path), workers=1)
    s = rep["scenarios"]["paper_tank"]
    assert s["runs"] == 2 and len(s["cases"]) == 2
    for name in ("report.md", "report.json", "map_paper_tank.png"):
        assert os.path.getsize(tmp_path / name) > 0
    text = (tmp_path / "report.md").read_text(encoding="utf-8")
    assert "| paper_tank |" in text
    for c in s["cases"]:
        # a mission that ran has a trace starting with the dive
        assert c["trace"] and c["trace"][0].startswith("dive:")
        sc = load_scenario("paper_tank")
        assert env.EnvelopeLimits().contains(*c["pose"], sc.tank.bounds, sc.sonar.x_s_m)
