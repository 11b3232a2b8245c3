"""One unit naming convention for the parameters of sim/ and execution/
(docs/MODEL.md section 1, "Units in names"): every float parameter ends in
its unit, and the quantities the world and the controller share have one
name, read from the same key of config/vehicle.toml."""

from __future__ import annotations

import dataclasses
import re

import pytest

from common.config import config_path, read_toml
from execution.params import ControlParams, ExecutionParams, VehicleParams, load_params
from sim import scenario
from sim.params import PlantParams, SonarMount, plant_from_vehicle

#: A unit, its powers and products (kg, m2, kgm2, Nm, V2, ...).
_UNIT = r"(?:kg|m|s|rad|N|V|hz)\d?(?:(?:kg|m|s|rad|N|V)\d?)*"
#: ``_<unit>``, ``_<unit>_<unit>`` (a quotient) or ``_per_<unit>`` (a reciprocal).
SUFFIX = re.compile(rf"_(?:{_UNIT}(?:_{_UNIT})?|per_{_UNIT})$")
#: A quotient is ``_m_s``, never ``_m_per_s``.
PER_AFTER_UNIT = re.compile(rf"_{_UNIT}_per_")
#: Float parameters without a unit, each dimensionless or documented in its docstring.
UNITLESS = {"dropout_prob", "false_range_prob",                       # probabilities
            "depth_alpha", "depth_beta", "current_gain",              # filter gains, 1
            "kf_fix_var_scale",                                       # a ratio of variances
            "kf_gate_nis_chi2", "kf_current_nis_max",                 # chi-square quantiles, 1
            "kf_thrust_adapt_nis", "kf_thrust_adapt_nis_lo",          # mean NIS levels, 1
            "kf_current_auto_nis",                                    # a mean NIS level, 1
            "station_lambda_test_alpha",                              # a false-alarm probability, 1
            "kf_current_auto_mean_alpha",                             # a false-alarm probability, 1
            "kf_lag_gain_initial_var", "kf_lag_gain_max",             # a gain's variance and bound, 1
            "screw_lag_a", "lateral_lag_a", "vertical_lag_a"}         # 1/(V s)



def _float_fields(cls):
    return [f.name for f in dataclasses.fields(cls) if f.type in (float, "float")]


def _follows(name):
    return bool(SUFFIX.search(name)) and not PER_AFTER_UNIT.search(name)


#: The parameter classes of sim/ and execution/ that have float fields.
CLASSES = [c for c in dict.fromkeys((PlantParams, SonarMount, VehicleParams, ControlParams, ExecutionParams,
                                     *scenario._SECTIONS.values())) if _float_fields(c)]


@pytest.mark.parametrize("cls", CLASSES, ids=lambda c: c.__name__)
def test_every_float_parameter_ends_in_its_unit(cls):
    bad = [n for n in _float_fields(cls) if not _follows(n) and n not in UNITLESS]
    assert not bad, f"{cls.__name__}: no unit suffix on {bad}"


def test_the_suffix_rule_itself():
    for good in ("m_kg", "I_zz_kgm2", "b_x_kg_m", "alpha_psi_Nm_V2", "speed_m_s", "eta_x_m_s2",
                 "lambda_x_per_s", "kf_accel_psd_m2_s3", "ping_rate_hz", "gyro_frozen_min_yaw_Nm"):
        assert _follows(good), good
    for bad in ("m", "b_x", "speed_m_per_s", "alpha_x_N_per_V2", "I_zz_kg_per_m2", "dt", "current_quiet_volts"):
        assert not _follows(bad), bad


def test_the_vehicle_file_keys_follow_the_rule():
    doc = read_toml(config_path("vehicle.toml"))
    keys = [k for table in doc.values() for k in table]
    assert keys and all(_follows(k) for k in keys), [k for k in keys if not _follows(k)]


def test_the_world_and_the_controller_name_a_shared_quantity_alike():
    """Every vehicle quantity of the controller's model that the plant also has
    is a field of the same name, with the same value from config/vehicle.toml."""
    vp, plant = load_params().vehicle, plant_from_vehicle()
    shared = {f.name for f in dataclasses.fields(VehicleParams)} & {f.name for f in dataclasses.fields(PlantParams)}
    # l_lr_m is the controller's documentation of alpha_psi; the plant has no use for it
    assert shared == {f.name for f in dataclasses.fields(VehicleParams)} - {"l_lr_m"}
    for name in sorted(shared) + ["M_x_kg", "M_y_kg", "I_z_kgm2"]:
        assert getattr(vp, name) == getattr(plant, name), name
    doc = read_toml(config_path("vehicle.toml"))
    file_keys = {k for sec in ("model", "heave", "thrusters") for k in doc[sec]}
    assert file_keys == {f.name for f in dataclasses.fields(VehicleParams)}
    assert set(doc["control"]) == {f.name for f in dataclasses.fields(ControlParams)}


def test_an_old_scenario_key_is_refused_with_its_new_name():
    with pytest.raises(scenario.ScenarioError, match=r"wrong unit: write plant\.b_x_kg_m"):
        scenario.load_scenario("paper_tank", {"plant.b_x_kg_per_m": 70.0})
    with pytest.raises(scenario.ScenarioError, match=r"wrong unit: write current\.speed_m_s"):
        scenario.load_scenario("paper_tank", {"current.speed_m_per_s": 0.1})
    assert scenario.load_scenario("paper_tank", {"start.r_deg_s": 10.0}).start.r_rad_s == pytest.approx(
        0.17453292519943295)
