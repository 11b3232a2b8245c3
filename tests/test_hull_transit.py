"""The hull on the move between poses (run/preflight.py transit_refusals,
tactical/guidance.py with ``hull_outline_m``), and the same checks for a
mission started at the console (tools/console.py, strategic/console.pl).

- `transits` finds the moves into held poses from the phase graph;
- the guidance plans around a clip when a candidate can (checked against
  the outline's clearance sampled ten times finer than the planner does);
- a move no candidate can make without the outline coming within the hull
  limit is refused before anything moves, with the file, the line, the
  limit and where, and no level process starts;
- the same at the console, for a held pose and for a transit; a mission
  that fits starts as before;
- the tactical level's defaults agree with config/mission_defaults.json.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys

import pytest

from common.config import config_path
from common.hull import least_clearance

pytestmark = pytest.mark.timeout(300)

HEADER = """mission({name}, [budget(900)]).
initial(dive).
phase(dive, dive(0.4), [time_limit(60)], [reached -> search, timeout -> abort, fault -> abort]).
phase(search, sweep, [time_limit(120)], [target_found -> a, timeout -> abort, fault -> abort]).
"""
TAIL = """phase(finish, surface, [time_limit(60)], [reached -> success, timeout -> failure, fault -> failure]).
phase(abort, surface, [time_limit(60)], [reached -> failure, timeout -> failure, fault -> failure]).
"""


def two_pose_mission(tmp_path, name: str, a: str, b: str) -> str:
    """A mission: dive, sweep, pose a, pose b (line 7), surface."""
    text = HEADER.format(name=name) + f"""phase(a, pose({a}), [time_limit(300)],
      [reached -> b, target_lost -> abort, timeout -> abort, fault -> abort]).
phase(b, pose({b}), [time_limit(300)],
      [reached -> finish, target_lost -> abort, timeout -> abort, fault -> abort]).
""" + TAIL
    path = tmp_path / f"{name}.pl"
    path.write_text(text)
    assert text.splitlines()[6].startswith("phase(b,")
    return str(path)


#: A turn on the spot 0.37 m from the north wall, east to south: the short
#: way swings short_hull's tail corner 3.0 cm from the wall (it came 2.2 cm
#: from it in truth before this check), the long way its nose through it.
TURN = ("0.0, 2.63, 0.0", "0.0, 2.63, deg(-90)")
#: Off the south wall, a long move north: at the goal heading the first turn
#: swings a tail corner 3.0 cm from the south wall; at the start heading
#: (translate first) it keeps 14 cm.
CLIP = ("-0.6, -2.63, 0.0", "-0.69, 1.33, deg(60)")


def _short_hull():
    from sim.scenario import load_scenario
    return load_scenario("short_hull")


def _limits(sc, with_hull: bool):
    from run.preflight import hull_guidance_params, planned_limits
    from run.supervisor import tank_arg
    return planned_limits(sc, tank_arg(sc), hull_guidance_params(sc) if with_hull else {})


def _fine_least(traj, sc, dt=0.005):
    """The outline's least clearance along ``traj`` every ``dt`` s (independent of the planner's step)."""
    n = int(traj.duration / dt) + 1
    return min(least_clearance(*traj.sample(traj.t0 + min(traj.duration, k * dt))[:3], sc.hull.outline_m,
                               sc.tank_bounds, sc.tank.cylinder_radius_m)[0] for k in range(n + 1))


# ---------------------------------------------------------------- the graph
def test_transits_from_the_start_through_searches_and_not_to_itself():
    from run.preflight import transits
    info = {"initial": "dive",
            "poses": [{"phase": "p1"}, {"phase": "p2"}, {"phase": "st"}],
            "phases": [{"name": "dive", "next": ["search"]}, {"name": "search", "next": ["p1"]},
                       {"name": "p1", "next": ["p2", "lost"]}, {"name": "lost", "next": ["p1", "p2"]},
                       {"name": "p2", "next": ["st"]}, {"name": "st", "next": ["wait"]},
                       {"name": "wait", "next": ["p1"]}]}
    assert transits(info) == [(None, "p1"), ("st", "p1"),        # p1 -> lost -> p1 is no move
                              ("p1", "p2"), ("p2", "st")]
    # a mission whose initial phase is a pose: from the start pose
    assert transits({"initial": "p", "poses": [{"phase": "p"}], "phases": [{"name": "p", "next": []}]}) == \
        [(None, "p")]


# ---------------------------------------------------------------- the guidance
def test_the_guidance_plans_around_a_clip_when_it_can():
    import math as m

    from tactical.guidance import plan
    sc = _short_hull()
    a = (-0.6, -2.63, 0.0)
    b = (-0.69, 1.33, m.radians(60))
    blind, aware = _limits(sc, False), _limits(sc, True)
    assert blind.hull_outline_m == () and aware.hull_outline_m == sc.hull.outline_m
    t_blind = plan(0.0, a, b, blind, blind.unc_fix_m)
    t_aware = plan(0.0, a, b, aware, aware.unc_fix_m)
    assert t_blind.kind == "goal_heading" and _fine_least(t_blind, sc) < 0.035
    assert t_aware.kind == "start_heading" and t_aware.min_clearance_m >= 0.0
    assert _fine_least(t_aware, sc) >= 0.05 - 1e-3                 # the 0.005 s samples agree with 0.05 s
    # the same move without an outline is planned as before
    assert plan(0.0, a, b, blind, blind.unc_fix_m).duration == pytest.approx(t_blind.duration)


def test_tactical_hull_defaults_are_the_mission_defaults():
    from tactical.params import TacticalParams
    d = json.loads(config_path("mission_defaults.json").read_text(encoding="utf-8"))
    p = TacticalParams()
    assert p.guide_hull_outline_m == ()
    assert p.guide_hull_clearance_m == d["hull_clearance_m"]
    assert p.guide_hull_step_s == d["hull_transit_step_s"]


def test_a_bad_outline_parameter_is_refused_by_name():
    from tactical.params import TacticalParamError, TacticalParams
    with pytest.raises(TacticalParamError, match="guide_hull_outline_m needs at least 3 vertices"):
        TacticalParams(guide_hull_outline_m=[[0.5, 0.0], [-0.2, 0.1]])
    assert TacticalParams(guide_hull_outline_m=[[0.5, 0.0], [-0.2, 0.1], [-0.2, -0.1]]).guide_hull_outline_m == \
        ((0.5, 0.0), (-0.2, 0.1), (-0.2, -0.1))


# ---------------------------------------------------------------- the preflight
def _turn_info():
    return {"initial": "dive",
            "poses": [{"phase": "a", "line": 5, "x_m": 0.0, "y_m": 2.63, "psi_rad": 0.0},
                      {"phase": "b", "line": 7, "x_m": 0.0, "y_m": 2.63, "psi_rad": -math.pi / 2}],
            "phases": [{"name": "dive", "next": ["abort", "search"]}, {"name": "search", "next": ["a", "abort"]},
                       {"name": "a", "next": ["abort", "b"]}, {"name": "b", "next": ["abort", "finish"]},
                       {"name": "finish", "next": []}, {"name": "abort", "next": []}]}


def test_a_turn_no_candidate_can_make_is_refused_with_line_limit_and_where():
    from run.preflight import transit_refusals
    sc = _short_hull()
    (msg,) = transit_refusals("m.pl", _turn_info(), sc, _limits(sc, True))
    assert msg.startswith("m.pl:7: the move to pose (0.0000, 2.6300, -1.5708 rad) of phase b "
                          "from phase a (0.0000, 2.6300, 0.0000 rad) cannot be made"), msg
    assert "planned path (turn," in msg and "from the north wall" in msg
    assert "closer than the hull limit hull_clearance_m = 0.05 m (config/mission_defaults.json)" in msg
    # hand check: at -45 deg the tail corner (-0.25, 0.23) is s x + c y = (0.25 + 0.23) / sqrt 2
    # north of the centre of mass, 0.3394 m; the wall is 0.37 m away: 3.06 cm
    gap = 0.37 - 0.48 / math.sqrt(2)
    got = float(msg.split("comes ")[1].split(" m")[0])
    assert gap - 0.002 <= got <= gap + 1e-4
    # a smaller limit lets it through; no outline, nothing is checked
    assert transit_refusals("m.pl", _turn_info(), sc, _limits(sc, True), clearance_m=0.02) == []
    from sim.scenario import load_scenario
    pt = load_scenario("paper_tank")
    assert transit_refusals("m.pl", _turn_info(), pt, _limits(pt, True)) == []
    # the paper's step set-point has no planned path: nothing to check
    from run.preflight import planned_limits
    from run.supervisor import tank_arg
    assert planned_limits(sc, tank_arg(sc), {"guidance": "step"}) is None


@pytest.mark.process
def test_a_mission_with_a_clipping_transit_is_refused_before_any_level_starts(tmp_path, monkeypatch):
    from run import supervisor
    from run.spec import RunSpec
    path = two_pose_mission(tmp_path, "turn", *TURN)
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
    assert msg.startswith(f"{path}:7: the move to pose (0.0000, 2.6300, -1.5708 rad) of phase b"), msg
    assert "hull_clearance_m = 0.05 m" in msg and exc.value.refusal == "hull limit"
    assert started and all(a[0] == "swipl" and "--validate-only" in a for a in started), started
    assert not runs.exists() or os.listdir(runs) == []


@pytest.mark.process
def test_unaffected_missions_pass_the_preflight(tmp_path):
    """A clip the guidance plans around, five_pose (its pose 5 exactly at the
    limit) on short_hull, and the turn on paper_tank (no outline)."""
    from run.spec import RunSpec
    from run.supervisor import prepare
    runs = str(tmp_path / "runs")
    clip = two_pose_mission(tmp_path, "clip", *CLIP)
    plan = prepare(RunSpec(mission=clip, scenario="short_hull", runs=runs))
    # the run's tactical level plans with the outline and the hull limit
    assert plan.tactical_params["guide_hull_outline_m"] == [list(v) for v in _short_hull().hull.outline_m]
    assert plan.tactical_params["guide_hull_clearance_m"] == 0.05
    prepare(RunSpec(mission="five_pose", scenario="short_hull", runs=runs))
    turn = two_pose_mission(tmp_path, "turn", *TURN)
    plan = prepare(RunSpec(mission=turn, scenario="paper_tank", runs=runs))
    assert "guide_hull_outline_m" not in plan.tactical_params


# ---------------------------------------------------------------- the console
@pytest.mark.process
@pytest.mark.timeout(400)
def test_the_console_refuses_what_a_run_refuses_and_starts_the_rest(tmp_path):
    """At the prompt (make console --scenario short_hull): a held pose whose
    outline crosses the wall, and a clipping turn, are refused before
    anything starts, naming the limit; a mission that fits starts."""
    from run.testing import ROOT, child_env
    held = tmp_path / "held.pl"
    held.write_text(HEADER.format(name="held") + """phase(a, pose(-2.039, 2.476, deg(56.8)), [time_limit(300)],
      [reached -> finish, target_lost -> abort, timeout -> abort, fault -> abort]).
""" + TAIL)
    turn = two_pose_mission(tmp_path, "turn", *TURN)
    clip = two_pose_mission(tmp_path, "clip", *CLIP)
    queries = (f"mission_start('{held}').\n"
               f"mission_start('{turn}').\n"
               f"mission_start('{clip}').\n"
               "mission_stop.\n"
               "mission_wait(O), format(\"OUT ~q~n\", [O]).\n"
               "halt.\n")
    runs = tmp_path / "runs"
    proc = subprocess.run([sys.executable, "-m", "tools.console", "--scenario", "short_hull", "--warp", "50",
                           "--runs", str(runs), "--no-figures"], input=queries, capture_output=True, text=True,
                          cwd=ROOT, env=child_env(), timeout=300)
    out = proc.stdout + proc.stderr
    assert proc.returncode == 0, out
    errors = [x for x in out.splitlines() if x.startswith("ERROR:")]
    assert len(errors) == 2, out
    for e, f, line in zip(errors, (held, turn), (5, 7)):
        assert e.startswith(f"ERROR: mission {f} refused before anything started: the hull limit "
                            f"hull_clearance_m = 0.05 m (config/mission_defaults.json), at line {line}"), e
    # the full messages, with file and line, on the console's standard error
    assert f"{held}:5: pose (-2.0390, 2.4760, 0.9913 rad) of phase a cannot be held" in proc.stderr
    assert f"{turn}:7: the move to pose (0.0000, 2.6300, -1.5708 rad) of phase b" in proc.stderr
    # only the mission that fits got a run folder
    assert sorted(d.split("-")[0] for d in os.listdir(runs) if d != "latest") == ["clip"], os.listdir(runs)
    assert any(x.startswith("OUT failure(") for x in out.splitlines()), out     # stopped: abort
