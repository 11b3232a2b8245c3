"""The hull preflight (run/preflight.py, sim/hull.py least_clearance):

- the least clearance of an outline at a heading, hand-computed against a
  wall and against the cylinder;
- a mission holding a pose the scenario's hull cannot keep the hull limit at
  is refused with the file, the line of the pose, the limit and the distance;
- such a run starts no level process (only the strategic validator runs);
- without an outline nothing is checked.
"""

from __future__ import annotations

import math
import os
import subprocess

import pytest

from sim.hull import least_clearance

#: A 0.8 m x 0.4 m rectangle, 0.5 m ahead and 0.3 m behind the centre of mass.
RECT = ((0.5, 0.2), (-0.3, 0.2), (-0.3, -0.2), (0.5, -0.2))
BOX = (-3.0, 3.0, -3.0, 3.0)
R_CYL = 0.25


def test_least_clearance_against_a_wall_at_45_deg_hand_computed():
    # at 45 deg the nav offset of vertex 0 (0.5, 0.2) is (c x - s y, s x + c y)
    # = (0.3/sqrt 2, 0.7/sqrt 2) = (0.2121, 0.4950) m, the outline's northmost
    psi = math.pi / 4
    Y = 3.0 - 0.7 / math.sqrt(2) - 0.02                      # 2 cm short of the north wall
    gap, obstacle, feature = least_clearance(1.0, Y, psi, RECT, BOX, R_CYL)
    assert (obstacle, feature) == ("north_wall", "vertex 0")
    assert gap == pytest.approx(0.02, abs=1e-12)
    # 1 cm beyond it: negative
    gap, obstacle, _ = least_clearance(1.0, Y + 0.03, psi, RECT, BOX, R_CYL)
    assert obstacle == "north_wall" and gap == pytest.approx(-0.01, abs=1e-12)
    # the same position at -45 deg: nav y offsets s x + c y = (y - x)/sqrt 2, the
    # largest (0.2 + 0.3)/sqrt 2 at vertex 1 (-0.3, 0.2): the heading matters
    gap2, obstacle2, feature2 = least_clearance(1.0, Y, -psi, RECT, BOX, R_CYL)
    assert (obstacle2, feature2) == ("north_wall", "vertex 1")
    assert gap2 == pytest.approx(3.0 - Y - 0.5 / math.sqrt(2), abs=1e-12)


def test_least_clearance_against_the_cylinder_depends_on_the_heading():
    # at (1, 0) facing the cylinder (psi = pi) the front edge 3-0 is at X = 0.5,
    # its foot on the cylinder's centre line: 0.5 - 0.25 = 0.25 m
    gap, obstacle, feature = least_clearance(1.0, 0.0, math.pi, RECT, BOX, R_CYL)
    assert (obstacle, feature) == ("cylinder", "edge 3-0")
    assert gap == pytest.approx(0.25, abs=1e-12)
    # facing away, the back edge 1-2 is at X = 0.7: 0.45 m
    gap, obstacle, feature = least_clearance(1.0, 0.0, 0.0, RECT, BOX, R_CYL)
    assert (obstacle, feature) == ("cylinder", "edge 1-2")
    assert gap == pytest.approx(0.45, abs=1e-12)
    # the cylinder's centre inside the outline: -(distance to the edge + radius)
    gap, obstacle, _ = least_clearance(0.1, 0.0, 0.0, RECT, BOX, R_CYL)
    assert obstacle == "cylinder" and gap == pytest.approx(-(0.2 + R_CYL), abs=1e-12)


def test_least_clearance_needs_an_outline():
    with pytest.raises(ValueError, match="needs a hull outline"):
        least_clearance(1.0, 0.0, 0.0, (), BOX, R_CYL)


def _short_hull():
    from sim.scenario import load_scenario
    return load_scenario("short_hull")


def _nose_north_pose(gap_m: float) -> dict:
    """A short_hull pose facing north (psi = pi/2) with its nose vertex 0
    (0.6, 0) m ``gap_m`` short of the north wall Y = 3.0 m: nav offset (0, 0.6)."""
    return {"phase": "p", "line": 7, "x_m": 1.5, "y_m": 3.0 - 0.6 - gap_m, "psi_rad": math.pi / 2}


def test_hull_refusals_names_file_line_limit_and_distance():
    from run.preflight import hull_clearance_m, hull_refusals
    sc = _short_hull()
    assert hull_clearance_m() == 0.05                       # config/mission_defaults.json
    out = hull_refusals("m.pl", [_nose_north_pose(0.03), _nose_north_pose(0.06)], sc)
    assert len(out) == 1, out
    msg = out[0]
    assert msg.startswith("m.pl:7: pose (1.5000, 2.3700, 1.5708 rad) of phase p cannot be held")
    assert "comes 0.0300 m from the north wall (hull vertex 0)" in msg
    assert "hull limit hull_clearance_m = 0.05 m" in msg
    # a smaller limit accepts it; a pose beyond the wall is said to cross it
    assert hull_refusals("m.pl", [_nose_north_pose(0.03)], sc, clearance_m=0.02) == []
    (msg,) = hull_refusals("m.pl", [_nose_north_pose(-0.01)], sc)
    assert "crosses the north wall by 0.0100 m" in msg


def test_no_outline_no_hull_check():
    from run.preflight import hull_refusals
    from sim.scenario import load_scenario
    assert hull_refusals("m.pl", [_nose_north_pose(-0.5)], load_scenario("paper_tank")) == []


def _envelope_mission(tmp_path, pose) -> tuple[str, int, int]:
    """An envelope mission file (tools/envelope.py) holding ``pose``; its path
    and the lines of its pose and station phases (counted in the text)."""
    from tools.envelope import EnvelopeSpec, mission_text
    text = mission_text("hullcase", pose, EnvelopeSpec(seed=7))
    path = tmp_path / "hullcase.pl"
    path.write_text(text)
    lines = text.splitlines()
    pose_line = 1 + next(i for i, ln in enumerate(lines) if ln.startswith("phase(pose,"))
    station_line = 1 + next(i for i, ln in enumerate(lines) if ln.startswith("phase(station,"))
    return str(path), pose_line, station_line


@pytest.mark.process
def test_a_pose_the_hull_cannot_hold_is_refused_before_any_level_starts(tmp_path, monkeypatch):
    """env_027 of the seed-7 envelope on short_hull: the outline 2.0 cm beyond
    the north wall.  The run is refused; the only process started is the
    strategic validator (swipl run.pl --validate-only); no run folder."""
    from run import supervisor
    from run.spec import RunSpec
    path, pose_line, station_line = _envelope_mission(tmp_path, (-2.039, 2.476, math.radians(56.8)))
    started = []
    real_init = subprocess.Popen.__init__

    def record(self, args, *a, **kw):
        started.append(list(args))
        real_init(self, args, *a, **kw)
    monkeypatch.setattr(subprocess.Popen, "__init__", record)

    def no_start(*a, **kw):
        raise AssertionError("the run went on to start its services")
    monkeypatch.setattr(supervisor, "execute", no_start)
    monkeypatch.setattr(supervisor, "start_fork_server", no_start)
    runs = tmp_path / "runs"
    with pytest.raises(supervisor.HullRefused) as exc:
        supervisor.run(RunSpec(mission=path, scenario="short_hull", runs=str(runs), fork_server=False,
                               quiet=True, figures=False))
    msg = str(exc.value)
    assert f"{path}:{pose_line}: pose (-2.0390, 2.4760, 0.9913 rad) of phase pose cannot be held" in msg
    assert f"{path}:{station_line}: " in msg
    assert "crosses the north wall by 0.0203 m (hull vertex 1)" in msg
    assert "hull_clearance_m = 0.05 m" in msg
    assert exc.value.refusal == "hull limit"
    assert started and all(a[0] == "swipl" and "--validate-only" in a for a in started), started
    assert not runs.exists() or os.listdir(runs) == []


@pytest.mark.process
def test_the_same_pose_runs_its_preflight_clean_without_a_hull(tmp_path):
    """paper_tank (no outline): the same mission passes the preflight."""
    from run.supervisor import prepare
    from run.spec import RunSpec
    path, _, _ = _envelope_mission(tmp_path, (-2.039, 2.476, math.radians(56.8)))
    plan = prepare(RunSpec(mission=path, scenario="paper_tank", runs=str(tmp_path / "runs")))
    assert os.path.isdir(plan.run_dir)
