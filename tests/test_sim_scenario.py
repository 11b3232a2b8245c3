"""Scenario loading and validation: every refusal names its key."""

import json
import math

import pytest

from sim import ScenarioError, load_scenario
from sim.params import load_vehicle_toml
from sim.scenario import SCENARIO_DIR, TABLE1_POSES, key_table, pose_problem, scenario_names

REQUIRED = {"paper_tank", "shrouded", "current", "noisy_sonar", "sonar_fail", "sparse_sonar", "lag_off"}


def test_required_scenarios_exist_and_load():
    assert REQUIRED <= set(scenario_names())
    for name in scenario_names():
        sc = load_scenario(name)
        json.dumps(sc.to_dict())  # plain JSON-able
        assert sc.name == name


def test_plant_defaults_come_from_vehicle_toml():
    v = load_vehicle_toml()
    sc = load_scenario("paper_tank")
    assert sc.plant.M_x_kg == pytest.approx(v["model"]["m_kg"] + v["model"]["m_ax_kg"])
    assert sc.plant.M_y_kg == pytest.approx(350.7, abs=0.01)  # docs/MODEL.md section 1
    assert sc.plant.I_z_kgm2 == pytest.approx(107.2)
    assert sc.plant.alpha_psi_Nm_V2 == v["model"]["alpha_psi_Nm_V2"]
    assert sc.plant.v_max_V == v["thrusters"]["v_max_V"]
    assert (sc.sonar.x_s_m, sc.sonar.y_s_m) == (v["sonar_mount"]["x_s_m"], v["sonar_mount"]["y_s_m"])
    assert sc.tank_bounds == (-3.04, 2.96, -3.0, 3.0)


def test_shipped_scenarios_do_not_repeat_vehicle_defaults():
    for path in SCENARIO_DIR.glob("*.toml"):
        assert "[plant]" not in path.read_text(), path.name


def test_overrides_apply_and_degrees_convert():
    sc = load_scenario("paper_tank", {"sonar.range_noise_m": 0.05, "plant.b_x_kg_m": 70.0,
                                      "start.psi_deg": 90.0})
    assert sc.sonar.range_noise_m == 0.05
    assert sc.plant.b_x_kg_m == 70.0
    assert sc.start.psi_rad == pytest.approx(math.pi / 2)


@pytest.mark.parametrize("overrides,key,words", [
    ({"sonar.range_noise": 0.05}, "sonar.range_noise", "unknown key"),
    ({"sonar.bogus_key_m": 1.0}, "sonar.bogus_key_m", "unknown key"),
    ({"engine.power_W": 1.0}, "engine.power_W", "unknown section"),
    ({"sonar.range_noise_m": "0.05"}, "sonar.range_noise_m", "number"),
    ({"sonar.n_rays": 3.0}, "sonar.n_rays", "integer"),
    ({"thrusters.lag": 1}, "thrusters.lag", "true or false"),
    ({"current.model": "tidal"}, "current.model", "one of"),
    ({"tank.x_min_cm": -304.0}, "tank.x_min_cm", "wrong unit"),
    ({"sonar.max_range_km": 0.01}, "sonar.max_range_km", "wrong unit"),
    ({"plant.m_kg": -194.8}, "plant.m_kg", "> 0"),
    ({"plant.b_x_kg_m": 0.0}, "plant.b_x_kg_m", "> 0"),
    ({"sonar.dropout_prob": 1.5}, "sonar.dropout_prob", "probability"),
    ({"sonar.range_noise_m": float("nan")}, "sonar.range_noise_m", "finite"),
    ({"run.dt_s": -0.1}, "run.dt_s", "> 0"),
    ({"tank.x_min_m": 0.1}, "tank.x_min_m", "cylinder"),
    ({"tank.y_max_m": 0.2}, "tank.y_max_m", "cylinder"),
    ({"start.X_m": -3.5}, "start.X_m", "start pose outside"),
    ({"start.Y_m": 3.2}, "start.Y_m", "start pose outside"),
    ({"start.X_m": 0.1, "start.Y_m": 0.0}, "start.X_m", "inside the cylinder"),
    ({"start.depth_m": 2.5}, "start.depth_m", "bottom"),
    ({"sonar.x_s_m": 1.0}, "tank.x_max_m", "Table 1 pose 1"),
    ({"tank.x_min_m": -2.7}, "tank.x_min_m", "Table 1 pose 5"),
    ({"tank.wall_clearance_m": 0.4}, "tank.x_max_m", "Table 1 pose"),
    ({"integrator.substeps": 1, "thrusters.lateral_lag_a": 5.0}, "integrator.substeps", "too long"),
    ({"sonar.fail_mode": "silent", "sonar.fail_at_s": 2000.0}, "sonar.fail_at_s", "max_sim_time"),
    ({"start.psi_deg": 10.0, "start.psi_rad": 0.1}, "start.psi_rad", "start.psi_deg"),
    ({"sonar.min_step_deg": 0.7}, "sonar.min_step_rad", "whole steps"),
    ({"sonar.n_rays": 0}, "sonar.n_rays", "> 0"),
])
def test_invalid_scenarios_refused_naming_key(overrides, key, words):
    with pytest.raises(ScenarioError) as ei:
        load_scenario("paper_tank", overrides)
    assert ei.value.key == key
    assert key in str(ei.value) and words in str(ei.value)
    assert isinstance(ei.value, ValueError)


def test_invalid_toml_file_refused(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text('[sonar]\nrange_noise_m = 0.01\nping_rate = 10.0\n')
    with pytest.raises(ScenarioError) as ei:
        load_scenario(p)
    assert ei.value.key == "sonar.ping_rate"
    p.write_text('[sonar\n')
    with pytest.raises(ScenarioError, match="not valid TOML"):
        load_scenario(p)
    p.write_text('[start]\nX_m = "far"\n')
    with pytest.raises(ScenarioError, match="start.X_m"):
        load_scenario(p)
    with pytest.raises(ScenarioError, match="unknown scenario"):
        load_scenario("no_such_scenario")


def test_table1_poses_fit_the_default_tank_with_margin():
    sc = load_scenario("paper_tank")
    assert len(TABLE1_POSES) == 5
    for X, Y, psi in TABLE1_POSES:
        assert pose_problem(sc.tank, sc.sonar, X, Y, psi) is None
    # the east wall is 0.33 m ahead of the sonar head at pose 1 (2.13 + 0.5 = 2.63 vs 2.96)
    assert pose_problem(sc.tank, sc.sonar, 2.13 + 0.34, 0.0, 0.0)[0] == "tank.x_max_m"


def test_key_table_is_documented_in_readme():
    readme = (SCENARIO_DIR.parent / "README.md").read_text()
    keys = [row[0] for row in key_table()]
    assert len(keys) == len(set(keys)) > 40
    missing = [k for k in keys if f"`{k}`" not in readme]
    assert not missing, missing


def test_command_line_overrides_read_as_toml_and_bad_ones_named():
    """``--set KEY=VALUE`` items (sim.scenario.parse_overrides): TOML values,
    a bare word as a string, and the result is what load_scenario takes."""
    from sim.scenario import parse_overrides
    got = parse_overrides(["sonar.range_noise_m=0.05", "tank.contacts=allowed", "run.max_sim_time_s=inf",
                           "a.flag=false", ' a.quoted = "fault"'])
    assert got == {"sonar.range_noise_m": 0.05, "tank.contacts": "allowed", "run.max_sim_time_s": math.inf,
                   "a.flag": False, "a.quoted": "fault"}
    sc = load_scenario("paper_tank", overrides=parse_overrides(["sonar.range_noise_m=0.05", "tank.contacts=allowed"]))
    assert sc.sonar.range_noise_m == 0.05 and sc.tank.contacts == "allowed"
    with pytest.raises(ScenarioError, match="sonar.range_noise_m"):
        parse_overrides(["sonar.range_noise_m"])
    with pytest.raises(ScenarioError, match="KEY|NAME=VALUE"):
        parse_overrides(["=3"])
