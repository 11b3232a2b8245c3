"""Hull-outline contacts (sim/hull.py, sim/world.py "Contacts", scenario key hull.outline_m).

Hand-computed cases: a rectangle rotated 30 deg whose corner meets the east
wall (the deepest vertex is the one of largest c x - s y), and a rectangle
whose long edge meets the cylinder between its two vertices (the foot of the
perpendicular from the cylinder's centre), each stopped exactly on the
obstacle; the outline's validation; and that a scenario without a hull
resolves and integrates exactly as before.
"""

import json
import math

import pytest

from sim import World, load_scenario
from sim.hull import cylinder_hit, nearest_boundary_point, validate_outline, wall_hits
from sim.scenario import ScenarioError

#: x from -0.25 (aft) to 0.6 (fore), y +-0.2: fits the tank at every Table 1 pose.
RECT = [[0.6, 0.2], [-0.25, 0.2], [-0.25, -0.2], [0.6, -0.2]]
PSI = math.radians(30.0)


def test_validate_outline_accepts_a_polygon_round_the_centre_of_mass():
    assert validate_outline(RECT) == ((0.6, 0.2), (-0.25, 0.2), (-0.25, -0.2), (0.6, -0.2))
    assert validate_outline([]) == ()


@pytest.mark.parametrize("outline, words", [
    ([[0.5, 0.2], [-0.2, 0.2]], "at least 3"),
    ([[0.5, 0.2], [-0.2, -0.2], [-0.2, 0.2], [0.5, -0.2]], "cross"),          # a bow tie
    ([[1.0, 0.2], [2.0, 0.2], [2.0, -0.2], [1.0, -0.2]], "centre of mass"),   # CoM outside
    ([[0.5, 0.2], [0.5, 0.2], [-0.2, 0.0]], "repeats"),
    ([[0.5, "a"], [-0.2, 0.2], [-0.2, -0.2]], "finite numbers"),
    ([[0.5], [-0.2, 0.2], [-0.2, -0.2]], "pair"),
    ("0.5, 0.2", "list"),
])
def test_validate_outline_refuses_with_a_reason(outline, words):
    with pytest.raises(ValueError, match=words):
        validate_outline(outline)


def test_scenario_refuses_bad_or_misfit_outlines_naming_the_key():
    with pytest.raises(ScenarioError) as e:
        load_scenario("paper_tank", {"hull.outline_m": [[0.5, 0.2], [-0.2, -0.2], [-0.2, 0.2], [0.5, -0.2]]})
    assert e.value.key == "hull.outline_m" and "cross" in str(e.value)
    # 0.4 m aft of the centre of mass does not fit at pose 5 (X = -2.74, west wall -3.04)
    with pytest.raises(ScenarioError) as e:
        load_scenario("paper_tank", {"hull.outline_m": [[0.6, 0.2], [-0.4, 0.2], [-0.4, -0.2], [0.6, -0.2]]})
    assert e.value.key == "hull.outline_m" and "Table 1 pose 5" in str(e.value) and "west wall" in str(e.value)
    with pytest.raises(ScenarioError) as e:
        load_scenario("paper_tank", {"hull.outline_cm": RECT})
    assert "wrong unit" in str(e.value)


def test_wall_hits_rotated_rectangle_hand_computed():
    c, s = math.cos(PSI), math.sin(PSI)
    reach = c * 0.6 + s * 0.2          # vertex 3 (0.6, -0.2): X offset c x - s y = 0.6196 m
    X = 2.96 - reach + 0.01            # 1 cm beyond the east wall
    hits = wall_hits(X, 0.0, PSI, validate_outline(RECT), (-3.04, 2.96, -3.0, 3.0))
    assert len(hits) == 1
    obstacle, depth, i, (ox, oy) = hits[0]
    assert (obstacle, i) == ("east_wall", 3)
    assert depth == pytest.approx(0.01, abs=1e-12)
    assert (ox, oy) == pytest.approx((reach, s * 0.6 - c * 0.2), abs=1e-12)


def test_cylinder_hit_on_an_edge_between_two_vertices_hand_computed():
    # heading 0, the starboard edge y = 0.2 (vertices 0 and 1) lies at Y = -0.46 + 0.2 = -0.26 ... here -0.24
    X, Y = -0.1, -0.44
    push, (nx, ny), feature, (bx, by), (ox, oy) = cylinder_hit(X, Y, 0.0, validate_outline(RECT), 0.25)
    assert feature == "edge 0-1"
    assert push == pytest.approx(0.25 - 0.24, abs=1e-12)
    assert (nx, ny) == pytest.approx((0.0, -1.0), abs=1e-12)
    assert (bx, by) == pytest.approx((0.1, 0.2), abs=1e-12)     # the foot at nav X = 0: body x = 0 - X
    assert (ox, oy) == pytest.approx((0.1, 0.2), abs=1e-12)
    assert cylinder_hit(X, -0.46, 0.0, validate_outline(RECT), 0.25) is None


def test_nearest_boundary_point_vertex_and_edge():
    sq = [(1.0, 1.0), (-1.0, 1.0), (-1.0, -1.0), (1.0, -1.0)]
    d, q, i, t = nearest_boundary_point(3.0, 4.0, sq)
    assert (d, q, i, t) == (pytest.approx(math.hypot(2.0, 3.0)), (1.0, 1.0), 0, 0.0)     # a vertex
    d, q, i, t = nearest_boundary_point(0.5, 3.0, sq)
    assert d == pytest.approx(2.0) and q == pytest.approx((0.5, 1.0)) and i == 0 and 0.0 < t < 1.0


def test_world_stops_a_rotated_rectangle_on_the_east_wall():
    c, s = math.cos(PSI), math.sin(PSI)
    reach = c * 0.6 + s * 0.2
    sc = load_scenario("lag_off", {"hull.outline_m": RECT, "start.X_m": 2.96 - reach - 0.02, "start.Y_m": 0.0,
                                   "start.psi_rad": PSI, "start.u_m_s": 0.3})
    w = World(sc, 0)
    for _ in range(3):
        w.step((0, 0, 0, 0, 0))
    assert [(k.body, k.obstacle, k.feature, k.x_b_m, k.y_b_m) for k in w.contact_log] == \
        [("hull", "east_wall", "vertex 3", 0.6, -0.2)]
    k = w.contact_log[0]
    tr = w.truth()
    assert tr["X"] == pytest.approx(2.96 - reach, abs=1e-12)     # the corner exactly on the wall
    assert tr["psi"] == pytest.approx(PSI, abs=1e-12)
    # the corner's speed into the wall: the CoM's X velocity (no yaw), u cos(psi) less a little drag
    assert 0.25 < k.speed_m_per_s <= 0.3 * c
    assert k.as_dict()["feature"] == "vertex 3"
    dX = 3 * 0.1 * 0.3 * c
    assert w.truth()["X"] < sc.start.X_m + dX                  # held: did not pass the wall


def test_world_stops_an_edge_on_the_cylinder_between_its_vertices():
    sc = load_scenario("lag_off", {"hull.outline_m": RECT, "start.X_m": -0.1, "start.Y_m": -0.47,
                                   "start.v_m_s": 0.15})
    w = World(sc, 0)
    for _ in range(5):
        w.step((0, 0, 0, 0, 0))
    got = [(k.body, k.obstacle, k.feature) for k in w.contact_log]
    assert got == [("hull", "cylinder", "edge 0-1")]
    k = w.contact_log[0]
    assert k.x_b_m == pytest.approx(0.1, abs=1e-9) and k.y_b_m == pytest.approx(0.2, abs=1e-12)
    tr = w.truth()
    assert tr["Y"] == pytest.approx(-0.25 - 0.2, abs=1e-12)     # the edge tangent to the circle
    assert tr["X"] == pytest.approx(-0.1, abs=1e-12) and tr["v"] <= 0.0
    assert 0.0 < k.speed_m_per_s <= 0.15
    assert k.impulse_N_s == pytest.approx(sc.plant.M_y_kg * k.speed_m_per_s, rel=1e-9)


def test_no_hull_resolves_and_integrates_as_before():
    sc = load_scenario("paper_tank")
    assert "hull" not in sc.to_dict() and sc.hull.outline_m == ()
    # a hull within the wall clearance round the centre of mass (0.04 < 0.05 m) never touches anything
    # the centre of mass does not: bit-for-bit the same truth, also through the CoM's and head's contacts
    tiny = load_scenario("paper_tank", {"hull.outline_m": [[0.04, 0.02], [-0.04, 0.02], [-0.04, -0.02],
                                                           [0.04, -0.02]]})
    assert json.loads(json.dumps(tiny.to_dict()))["hull"]["outline_m"][0] == [0.04, 0.02]
    a, b = World(sc, 3), World(tiny, 3)
    for k in range(300):
        volts = (20.0, 20.0, 10.0, -10.0, 5.0) if k < 150 else (-5.0, -5.0, 0.0, 0.0, 0.0)
        assert a.step(volts) == b.step(volts)
    assert a.truth() == b.truth() and a.contact_log == b.contact_log
    assert a.contact_log and all(k.body != "hull" for k in b.contact_log)


def test_short_hull_scenario_has_an_outline():
    sc = load_scenario("short_hull")
    assert len(sc.hull.outline_m) == 5 and "hull" in sc.to_dict()
