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


# ------------------------------------------------------------------ tours (--poses K)
def test_single_pose_plan_is_unchanged_and_a_tour_groups_the_same_draws():
    one = env.EnvelopeSpec(n=6, seed=9)
    cases, sc = env.plan(one, "paper_tank")
    draws = env.draw_poses(6, 9, one.limits, sc.tank.bounds, sc.sonar.x_s_m, sc.sonar.y_s_m)
    assert [c["pose"] for c in cases] == draws
    assert [c["id"] for c in cases] == [f"env_{i:03d}" for i in range(6)]
    assert all("poses" not in c for c in cases)
    tours, _ = env.plan(env.EnvelopeSpec(n=2, seed=9, poses=3), "paper_tank")
    assert [c["id"] for c in tours] == ["tour_000", "tour_001"]
    assert [c["seed"] for c in tours] == [9, 10]
    # the first 6 draws of the seed, three per tour, in the order drawn
    assert tours[0]["poses"] == draws[:3] and tours[1]["poses"] == draws[3:]
    assert tours[0]["pose"] == draws[0]
    with pytest.raises(ValueError, match="at least 1"):
        env.plan(env.EnvelopeSpec(n=1, poses=0), "paper_tank")
    with pytest.raises(ValueError, match="at least 2"):
        env.tour_text("t", draws[:1], one)


def test_tour_text_chains_each_pose_and_its_station_in_order():
    spec = env.EnvelopeSpec(seed=4, station_s=15.0)
    poses = [(1.5, 1.5, 0.0), (-1.6, 0.2, math.radians(-90.0))]
    text = env.tour_text("tour_x", poses, spec)
    assert "phase(pose1, pose(1.5, 1.5, deg(0.0))," in text
    assert "[reached -> station1, target_lost -> abort" in text
    assert "phase(station1, station(1.5, 1.5, deg(0.0), 15), [time_limit(75)]," in text
    assert "[reached -> pose2, target_lost -> abort" in text
    assert "phase(pose2, pose(-1.6, 0.2, deg(-90.0))," in text
    assert "[reached -> finish, target_lost -> abort" in text
    assert "target_found -> pose1" in text
    assert env.phase_names(0, 1) == ("pose", "station")
    assert env.phase_names(1, 2) == ("pose2", "station2")


@pytest.mark.process
def test_generated_tours_pass_the_strategic_validator(tmp_path):
    cases, scenario = env.plan(env.EnvelopeSpec(n=2, seed=3, poses=4), "paper_tank")
    for c in cases:
        p = tmp_path / f"{c['id']}.pl"
        p.write_text(c["text"], encoding="utf-8")
        validate_mission(str(p), tank_arg(scenario))        # raises MissionRefused if not


def _write_telemetry(path, rows):
    with open(path, "w", encoding="utf-8") as fh:
        fh.write("t,X,Y,psi,phase\n")
        for t, X, Y, psi, phase in rows:
            fh.write(f"{t},{X},{Y},{psi},{phase}\n")


def test_tour_metrics_give_each_pose_its_own_errors_and_the_summary_pools_them(tmp_path):
    poses = [(1.0, 1.0, 0.0), (-1.0, 2.0, 0.5)]
    _write_telemetry(tmp_path / "telemetry.csv", [
        (0.0, 0.0, 0.0, 0.0, "dive"),
        (1.0, 1.03, 1.04, 0.0, "station1"),         # 5 cm off pose 1
        (1.1, 1.0, 1.02, 0.1, "station1"),          # 2 cm, 0.1 rad
        (2.0, -1.0, 2.0, 0.5, "pose2"),             # not a station row: ignored
        (3.0, -1.06, 2.08, 0.45, "station2")])      # 10 cm, 0.05 rad off pose 2
    summary = {"max_fix_gap_s": 4.5, "contacts": [], "phases": [
        {"name": "dive", "outcome": "reached"}, {"name": "search", "outcome": "target_found"},
        {"name": "pose1", "outcome": "reached", "final_error_m": 0.01, "final_error_rad": 0.0},
        {"name": "station1", "outcome": "reached"},
        {"name": "pose2", "outcome": "reached", "final_error_m": 0.03, "final_error_rad": 0.02},
        {"name": "station2", "outcome": "reached"}]}
    sc = load_scenario("paper_tank")
    m = env.case_metrics(str(tmp_path), summary, poses[0], sc, poses)
    assert m["reached"] and [p["reached"] for p in m["per_pose"]] == [True, True]
    assert [p["completion_error_m"] for p in m["per_pose"]] == [0.01, 0.03]
    assert m["per_pose"][0]["station_error_m"] == pytest.approx(0.05)
    assert m["per_pose"][0]["station_error_rad"] == pytest.approx(0.1)
    assert m["per_pose"][1]["station_error_m"] == pytest.approx(0.10)
    assert m["per_pose"][1]["station_error_rad"] == pytest.approx(0.05)
    assert m["completion_error_m"] == 0.01 and m["station_error_m"] == pytest.approx(0.05)
    # a tour whose second pose was lost: reached only for the first
    lost = {**summary, "phases": summary["phases"][:4] + [{"name": "pose2", "outcome": "target_lost"}]}
    m2 = env.case_metrics(str(tmp_path), lost, poses[0], sc, poses)
    assert not m2["reached"] and [p["reached"] for p in m2["per_pose"]] == [True, False]
    rows = [{**m, "success": True, "cause": ""}, {**m2, "success": False, "cause": "pose2:target_lost"}]
    s = env.summarise(rows)
    # pooled over the three poses reached: 0.01, 0.03, 0.01
    assert s["poses_reached"] == 3 and s["reached"] == 1
    assert s["completion_error_m"]["max"] == pytest.approx(0.03)
    assert s["completion_error_m"]["median"] == pytest.approx(0.01)
    # station errors of the poses reached: 0.05, 0.10 and 0.05
    assert s["station_error_m"]["max"] == pytest.approx(0.10)
    assert s["station_error_m"]["n"] == 3
    assert s["causes"] == {"pose2:target_lost": 1}


@pytest.mark.process
@pytest.mark.mission
def test_a_small_tour_runs_end_to_end(tmp_path):
    spec = env.EnvelopeSpec(n=1, seed=78, scenarios=("paper_tank",), poses=2, station_s=5.0)
    rep = env.run_envelope(spec, out=str(tmp_path), workers=1)
    s = rep["scenarios"]["paper_tank"]
    assert rep["poses"] == 2 and s["runs"] == 1
    c = s["cases"][0]
    assert len(c["poses"]) == 2 and len(c["per_pose"]) == 2
    assert c["trace"][:3] == ["dive:reached", "search:target_found", "pose1:reached"]
    text = (tmp_path / "report.md").read_text(encoding="utf-8")
    assert "tours of 2 poses" in text
