"""The outcome-path planner (tools/paths_runs.py `plan`): which mechanisms a
path's run gets, checked on hand-written paths (no run is started)."""

from tools.paths_runs import FORCE_TIMEOUT_S, SILENCE_PUSHED_S, SONAR_FAIL_DELAY_S, plan

COMMANDS = {"dive": "dive", "search": "sweep", "pose1": "pose", "recover": "sweep",
            "search2": "sweep", "abort": "surface"}
NOMINAL = {"dive": 0.0, "search": 12.1, "pose1": 17.6, "abort": 40.0}


def _steps(*pairs):
    return [{"phase": ph, "outcome": oc} for ph, oc in pairs]


def test_target_lost_then_abort_pushes_the_silence_fault_past_the_run():
    # target lost, the recovery times out, the abort must reach the surface:
    # the silence fault 30 s after the sonar failed would end the ascent first
    spec, why = plan(_steps(("dive", "reached"), ("search", "target_found"), ("pose1", "target_lost"),
                            ("recover", "timeout"), ("abort", "reached")),
                     COMMANDS, NOMINAL, "paper_tank", 1, "lost_target")
    assert why == ""
    assert f"sonar.fail_at_s={17.6 + SONAR_FAIL_DELAY_S:.2f}" in spec["overrides"]
    assert "sonar.fail_mode=silent" in spec["overrides"]
    assert spec["mission_edits"] == {"recover": {"time_limit": FORCE_TIMEOUT_S}}
    assert spec["tactical"] == {"sonar_silence_s": SILENCE_PUSHED_S}


def test_a_path_that_asks_for_the_sonar_fault_keeps_it():
    spec, why = plan(_steps(("dive", "reached"), ("search", "target_found"), ("pose1", "target_lost"),
                            ("search2", "fault"), ("abort", "reached")),
                     COMMANDS, NOMINAL, "paper_tank", 1, "five_pose")
    assert why == ""
    assert "sonar.fail_mode=silent" in spec["overrides"]
    assert "tactical" not in spec


def test_nominal_path_has_no_fault_mechanism():
    spec, why = plan(_steps(("dive", "reached"), ("search", "target_found"), ("pose1", "reached"),
                            ("abort", "reached")),
                     COMMANDS, NOMINAL, "paper_tank", 1, "five_pose")
    assert why == "" and "tactical" not in spec
    assert not any(o.startswith("sonar.") for o in spec["overrides"])


def test_reached_after_a_gyro_fault_is_not_forceable():
    spec, why = plan(_steps(("dive", "reached"), ("search", "target_found"), ("pose1", "fault"),
                            ("abort", "reached")),
                     COMMANDS, NOMINAL, "paper_tank", 1, "five_pose")
    assert spec is None and "gyro failed" in why
