"""The run specification (run/spec.py) and the supervisor's preparation of a
run (run/supervisor.py `prepare`), without starting any process."""

from __future__ import annotations

import dataclasses
import json
import os

import pytest

from run.spec import MAX_WALL_TIME_S, PLACE_FIELDS, RunSpec, SpecError
from run.supervisor import MissionRefused, prepare


def test_the_json_form_is_the_batch_spec_and_round_trips():
    doc = {"mission": "five_pose", "scenario": "noisy_sonar", "seed": 4, "overrides": ["sonar.range_noise_m=0.05"],
           "tactical": {"psi_sw_deg": 120}, "paper": True, "mission_edits": {"search": {"time_limit": 2.0}},
           "max_sim_time_s": 3000}
    spec = RunSpec.from_dict(doc, run_dir="/tmp/x", engine="inproc", figures=False)
    assert spec.to_dict() == doc                     # where and how it runs is not part of it
    assert RunSpec.from_dict(spec.to_dict()) == spec.replace(run_dir=None, engine="services", figures=True)
    assert json.loads(json.dumps(spec.to_dict())) == doc
    plain = RunSpec("station_keep")
    assert plain.to_dict() == {"mission": "station_keep", "scenario": "paper_tank", "seed": 1, "overrides": []}


def test_a_spec_is_frozen_and_owns_its_lists():
    overrides, tactical = ["a.b=1"], {"k": 1}
    spec = RunSpec("five_pose", overrides=overrides, tactical=tactical)
    overrides.append("c.d=2")
    tactical["k"] = 2
    assert spec.overrides == ("a.b=1",) and spec.tactical == {"k": 1}
    with pytest.raises(dataclasses.FrozenInstanceError):
        spec.seed = 2
    assert spec.replace(seed=2).seed == 2 and spec.seed == 1


@pytest.mark.parametrize("changes, words", [
    ({"mode": "fast"}, "mode 'fast'"),
    ({"engine": "gpu"}, "engine 'gpu'"),
    ({"engine": "inproc", "mode": "realtime"}, "lockstep only"),
    ({"transport": "udp"}, "transport 'udp'"),
    ({"warp": 0}, "warp 0"),
    ({"overrides": "a.b=1"}, "list of KEY=VALUE"),
    ({"max_sim_time_s": "long"}, "max_sim_time_s 'long'"),
])
def test_bad_fields_are_refused_naming_the_field(changes, words):
    with pytest.raises(SpecError, match=words):
        RunSpec("five_pose", **changes)


def test_the_json_form_refuses_unknown_keys_and_needs_a_mission():
    with pytest.raises(SpecError, match="'sed'"):
        RunSpec.from_dict({"mission": "five_pose", "sed": 3})
    with pytest.raises(SpecError, match="no mission"):
        RunSpec.from_dict({"seed": 3})


def test_place_fields_are_fields():
    names = {f.name for f in dataclasses.fields(RunSpec)}
    assert set(PLACE_FIELDS) <= names
    assert RunSpec("m").max_wall_time_s == MAX_WALL_TIME_S


def test_the_command_redoes_the_run():
    plain = RunSpec("five_pose", seed=3, overrides=['tank.contacts="allowed"'], paper=True, max_sim_time_s=900)
    assert plain.command() == ("PYTHONPATH=. .venv/bin/python -m tools.mission --mission five_pose --scenario "
                               "paper_tank --seed 3 --set 'tank.contacts=\"allowed\"' --paper --max-sim-time-s 900")
    edited = RunSpec("five_pose", tactical={"psi_sw_deg": 120}, mission_edits={"search": {"time_limit": 2.0}})
    assert edited.command().endswith("-m tools.runcase --mission five_pose --scenario paper_tank --seed 1 "
                                     "--tactical psi_sw_deg=120 --edit search.time_limit=2.0")


def test_a_bad_scenario_is_refused_before_any_folder_is_made(tmp_path):
    runs = tmp_path / "runs"
    with pytest.raises(MissionRefused, match="sonar.range_noise_m"):
        prepare(RunSpec("five_pose", overrides=["sonar.range_noise_m=-1"], runs=str(runs)))
    with pytest.raises(MissionRefused, match="expected NAME=VALUE"):
        prepare(RunSpec("five_pose", overrides=["sonar.range_noise_m"], runs=str(runs)))
    with pytest.raises(MissionRefused, match="mission file not found"):
        prepare(RunSpec("no_such_mission", runs=str(runs)))
    assert not runs.exists()


def test_the_console_prepares_a_run_folder_without_validating(tmp_path):
    """validate=False (the console): the mission is only a name, the cap is the spec's."""
    spec = RunSpec("my_mission", mode="realtime", max_sim_time_s=36000.0, runs=str(tmp_path), seed=5,
                   overrides=["sonar.range_noise_m=0.05"])
    plan = prepare(spec, validate=False)
    assert os.path.basename(plan.run_dir).startswith("my_mission-5-")
    assert os.readlink(tmp_path / "latest") == os.path.basename(plan.run_dir)
    assert plan.sim_time_cap_s == 36000.0 and plan.contacts == plan.scenario.tank.contacts
    with open(os.path.join(plan.run_dir, "spec.json"), encoding="utf-8") as fh:
        assert RunSpec.from_dict(json.load(fh)) == spec.replace(runs=None)
    with open(os.path.join(plan.run_dir, "scenario.json"), encoding="utf-8") as fh:
        sc = json.load(fh)
    assert sc["overrides"] == ["sonar.range_noise_m=0.05"] and sc["resolved"]["sonar"]["range_noise_m"] == 0.05
