"""Where two languages must agree, they do: the wall rule of the world
(sim/scenario.py ``pose_problem``) and of the mission validator
(strategic/mission.pl, a pose too close to a wall) give the same verdict on
the same poses, and use the same margin; the strategic level's angle wrap
(strategic/completion.pl) and common/angles.py give the same bits. (The
event kinds and the fields
the strategic level reads against bridge/schema.json:
tests/prolog/test_strategic_schema.pl.)"""

from __future__ import annotations

import math
import random
import re
import shutil
import subprocess

import pytest

from run.testing import ROOT, child_env
from common.angles import wrap_pi
from sim.scenario import load_scenario, pose_problem
from run.supervisor import strategic_argv, tank_arg

pytestmark = [pytest.mark.process,
              pytest.mark.skipif(shutil.which("swipl") is None, reason="swipl not installed")]

HEADINGS = (0.0, math.pi / 2, math.pi, -math.pi / 2, 0.5236, -2.5)


def cases(sc) -> list[tuple[float, float, float]]:
    """Poses near each wall (the centre of mass or the sonar head just
    inside, on, or just outside the margin) at several headings; none near
    the cylinder, whose keep-out is not a wall rule."""
    t, g, xs = sc.tank, sc.tank.wall_clearance_m, sc.sonar.x_s_m
    out = []
    for psi in HEADINGS:
        for d in (-0.01, -1e-6, 0.0, 1e-6, 0.01, 0.2):
            for base in (t.x_min_m + g + d, t.x_max_m - g - d,                      # centre of mass
                         t.x_min_m + g + d - xs * math.cos(psi), t.x_max_m - g - d - xs * math.cos(psi)):
                out.append((base, 1.5, psi))
            for base in (t.y_min_m + g + d, t.y_max_m - g - d,
                         t.y_min_m + g + d - xs * math.sin(psi), t.y_max_m - g - d - xs * math.sin(psi)):
                out.append((1.5, base, psi))
    return [c for c in out if math.hypot(c[0], c[1]) > 1.0]


def prolog_refused(tmp_path, sc, poses) -> set[int]:
    """Indices of the poses that the mission validator refuses as outside the tank."""
    lines = ["mission(walls, []).", "initial(p0)."]
    first = len(lines) + 1
    for i, (X, Y, psi) in enumerate(poses):
        nxt = f"p{i + 1}" if i + 1 < len(poses) else "success"
        lines.append(f"phase(p{i}, pose({X!r}, {Y!r}, {psi!r}), [], "
                     f"[reached -> {nxt}, target_lost -> failure, fault -> failure]).")
    path = tmp_path / "walls.pl"
    path.write_text("\n".join(lines) + "\n")
    res = subprocess.run(strategic_argv(str(path), tank_arg(sc), "--validate-only"), capture_output=True,
                         text=True, cwd=ROOT, env=child_env(), timeout=120)
    refused = {int(m.group(1)) - first for m in re.finditer(r"walls\.pl:(\d+): pose .* is outside the tank",
                                                           res.stderr)}
    others = [ln for ln in res.stderr.splitlines() if ln.strip() and "is outside the tank" not in ln]
    assert not others, others
    assert res.returncode == (2 if refused else 0), res.stderr
    return refused


def test_the_margins_are_the_same():
    sc = load_scenario("paper_tank")
    res = subprocess.run(["swipl", "-q", "-g", "use_module(strategic/mission)",
                          "-g", "mission_parameter(wall_margin_m, M), write(M)", "-t", "halt"],
                         capture_output=True, text=True, cwd=ROOT, env=child_env(), timeout=60)
    assert float(res.stdout) == sc.tank.wall_clearance_m, res.stdout + res.stderr


@pytest.mark.parametrize("scenario", ["paper_tank", "shrouded"])
def test_the_wall_rules_agree_pose_by_pose(tmp_path, scenario):
    sc = load_scenario(scenario)
    poses = cases(sc)
    assert len(poses) > 200
    python = {i for i, (X, Y, psi) in enumerate(poses) if pose_problem(sc.tank, sc.sonar, X, Y, psi)}
    prolog = prolog_refused(tmp_path, sc, poses)
    assert 0 < len(python) < len(poses)              # both verdicts occur
    assert python == prolog, [(poses[i], i in python) for i in sorted(python ^ prolog)][:10]


def test_the_angle_wraps_agree_to_the_bit():
    """completion.pl's wrap_angle/2 (floor-based, for eq 27's heading error)
    against common.angles.wrap_pi (the exact remainder) on the angles the
    levels form (differences of headings, |a| < 50 rad) and the edges."""
    rng = random.Random(5)
    values = [rng.uniform(-50.0, 50.0) for _ in range(2000)] + [
        math.pi, -math.pi, 3 * math.pi, -3 * math.pi, 2 * math.pi, 0.0,
        math.nextafter(math.pi, 4.0), math.nextafter(-math.pi, -4.0), math.nextafter(math.pi, 0.0)]
    goal = ("forall(member(A, [%s]), (completion:wrap_angle(A, W), format('~17g~n', [W])))"
            % ",".join(repr(v) for v in values))
    res = subprocess.run(["swipl", "-q", "-g", "use_module(strategic/completion)", "-g", goal, "-t", "halt"],
                         capture_output=True, text=True, cwd=ROOT, env=child_env(), timeout=120)
    got = [float(w) for w in res.stdout.split()]
    assert len(got) == len(values), res.stderr
    assert [(a, w) for a, w in zip(values, got) if w != wrap_pi(a)] == []
