"""The shared helpers (common/) against closed forms, and the copies that
the execution and tactical levels still keep against them, bit for bit."""

from __future__ import annotations

import math
import random

import pytest

from common.angles import wrap_pi
from common.config import ConfigError, config_path, read_toml, repo_root, toml_number
from execution.params import default_config_path
from execution.sliding_mode import wrap_angle as execution_wrap
from tactical.params import vehicle_config_path
from tactical.relpos import wrap_pi as tactical_wrap


@pytest.mark.parametrize("a, expected", [
    (0.0, 0.0), (math.pi, math.pi), (-math.pi, math.pi), (3 * math.pi / 2, -math.pi / 2),
    (-7.0, -7.0 + 2 * math.pi), (2 * math.pi, 0.0), (0.1, 0.1), (-0.1, -0.1), (100.0, 100.0 - 32 * math.pi),
])
def test_wrap_pi_closed_forms(a, expected):
    assert wrap_pi(a) == pytest.approx(expected, abs=1e-12)
    assert -math.pi < wrap_pi(a) <= math.pi


def test_wrap_pi_is_the_exact_remainder_and_the_levels_copies_agree_to_the_bit():
    rng = random.Random(7)
    values = [rng.uniform(-50.0, 50.0) for _ in range(20000)] + [math.pi, -math.pi, 2 * math.pi, 0.0, -0.0]
    for a in values:
        w = wrap_pi(a)
        r = math.remainder(a, 2.0 * math.pi)
        assert w == (math.pi if r <= -math.pi else r), a
        assert execution_wrap(a) == w and tactical_wrap(a) == w, a


def test_the_config_file_is_found_the_same_way_by_every_level(monkeypatch, tmp_path):
    assert config_path("vehicle.toml") == default_config_path() == vehicle_config_path()
    assert (repo_root() / "config" / "vehicle.toml").is_file()
    monkeypatch.setenv("PHOENIX_ROOT", str(tmp_path))
    assert config_path("vehicle.toml") == default_config_path() == vehicle_config_path() \
        == tmp_path / "config" / "vehicle.toml"


def test_toml_errors_name_the_file_and_the_key(tmp_path):
    doc = {"model": {"m": 194.8, "flag": True, "bad": float("inf")}}
    assert toml_number(doc, "model", "m") == 194.8
    with pytest.raises(ConfigError, match=r"x\.toml: missing \[model\] b_x"):
        toml_number(doc, "model", "b_x", source="x.toml")
    with pytest.raises(ConfigError, match=r"missing \[heave\] M_z"):
        toml_number(doc, "heave", "M_z")
    for key in ("flag", "bad"):
        with pytest.raises(ConfigError, match=rf"\[model\] {key} must be a finite number"):
            toml_number(doc, "model", key)
    bad = tmp_path / "bad.toml"
    bad.write_text("m = = 3\n")
    with pytest.raises(ConfigError, match="bad.toml: cannot read"):
        read_toml(bad)
    with pytest.raises(ConfigError, match="nothing.toml: cannot read"):
        read_toml(tmp_path / "nothing.toml")
