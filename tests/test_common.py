"""The shared helpers (common/) against closed forms and a second method, and
the levels' use of them: every level finds and reads config/vehicle.toml the
same way, and none keeps a copy of a helper."""

from __future__ import annotations

import ast
import math
import random
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

from common.angles import wrap_pi
from common.config import ConfigError, config_path, read_toml, repo_root, toml_number
from execution.params import ParamsError, load_params
from sim.params import load_vehicle_toml, mount_from_vehicle, plant_from_vehicle
from tactical.errors import TacticalParamError
from tactical.params import load_sonar_mount

PI = math.pi


@pytest.mark.parametrize("a, expected", [
    (0.0, 0.0), (0.1, 0.1), (-0.1, -0.1),
    # the edges: pi stays, -pi goes to pi; one ulp inside stays put
    (PI, PI), (-PI, PI), (math.nextafter(PI, 0.0), math.nextafter(PI, 0.0)),
    (math.nextafter(-PI, 0.0), math.nextafter(-PI, 0.0)),
    # odd multiples of pi land on pi, even ones on 0
    (3 * PI, PI), (-3 * PI, PI), (2 * PI, 0.0), (-2 * PI, 0.0),
    (3 * PI / 2, -PI / 2), (-3 * PI / 2, PI / 2),
    (-7.0, -7.0 + 2 * PI), (100.0, 100.0 - 32 * PI),
])
def test_wrap_pi_closed_forms(a, expected):
    assert wrap_pi(a) == pytest.approx(expected, abs=1e-12)
    assert -PI < wrap_pi(a) <= PI


def test_wrap_pi_keeps_the_sign_of_zero_and_just_past_pi_goes_to_minus_pi():
    assert math.copysign(1.0, wrap_pi(0.0)) == 1.0
    assert math.copysign(1.0, wrap_pi(-0.0)) == -1.0
    above = math.nextafter(PI, 4.0)
    assert wrap_pi(above) == pytest.approx(-PI, abs=1e-15) and wrap_pi(above) > -PI
    below = math.nextafter(-PI, -4.0)
    assert wrap_pi(below) == pytest.approx(PI, abs=1e-15) and wrap_pi(below) <= PI


def test_wrap_pi_is_the_exact_remainder_by_the_float_two_pi():
    """A second method: IEEE ``remainder`` by the float 2 pi is exact and lies
    in [-pi, pi]; the one value it may give outside (-pi, pi] is -pi."""
    rng = random.Random(7)
    values = [rng.uniform(-50.0, 50.0) for _ in range(20000)] + [PI, -PI, 2 * PI, 0.0, -0.0, 1e6, -1e6]
    for a in values:
        r = math.remainder(a, 2.0 * PI)
        assert wrap_pi(a) == (PI if r <= -PI else r), a


@given(st.floats(-1e4, 1e4, allow_nan=False))
def test_wrap_pi_range_and_the_same_direction(a):
    w = wrap_pi(a)
    assert -PI < w <= PI
    assert math.cos(w) == pytest.approx(math.cos(a), abs=1e-9)
    assert math.sin(w) == pytest.approx(math.sin(a), abs=1e-9)
    assert wrap_pi(w) == w


def test_the_config_file_is_under_phoenix_root_or_the_repository(monkeypatch, tmp_path):
    monkeypatch.delenv("PHOENIX_ROOT", raising=False)
    assert repo_root() == Path(__file__).resolve().parent.parent
    assert config_path("vehicle.toml") == repo_root() / "config" / "vehicle.toml"
    assert config_path("vehicle.toml").is_file()
    monkeypatch.setenv("PHOENIX_ROOT", "")              # empty: the repository
    assert repo_root() == Path(__file__).resolve().parent.parent
    monkeypatch.setenv("PHOENIX_ROOT", str(tmp_path))
    assert config_path("vehicle.toml") == tmp_path / "config" / "vehicle.toml"


def test_every_level_reads_the_vehicle_file_under_phoenix_root(monkeypatch, tmp_path):
    """One vehicle file under another root, with two values changed: the
    world, the execution level and the tactical level all read the new ones."""
    (tmp_path / "config").mkdir()
    text = config_path("vehicle.toml").read_text(encoding="utf-8")
    doc = read_toml(config_path("vehicle.toml"))
    b_x, x_s = doc["model"]["b_x_kg_m"], doc["sonar_mount"]["x_s_m"]
    lines = text.splitlines(keepends=True)
    section, out = "", []
    for line in lines:
        s = line.strip()
        if s.startswith("["):
            section = s
        key = s.split("=")[0].strip() if "=" in s and not s.startswith("#") else ""
        if (section, key) == ("[model]", "b_x_kg_m"):
            line = f"b_x_kg_m = {b_x + 1.5}\n"
        elif (section, key) == ("[sonar_mount]", "x_s_m"):
            line = f"x_s_m = {x_s + 0.25}\n"
        out.append(line)
    (tmp_path / "config" / "vehicle.toml").write_text("".join(out), encoding="utf-8")
    monkeypatch.setenv("PHOENIX_ROOT", str(tmp_path))
    assert load_params().vehicle.b_x_kg_m == pytest.approx(b_x + 1.5)
    assert load_sonar_mount()[0] == pytest.approx(x_s + 0.25)
    assert plant_from_vehicle(load_vehicle_toml()).b_x_kg_m == pytest.approx(b_x + 1.5)
    assert mount_from_vehicle(load_vehicle_toml()).x_s_m == pytest.approx(x_s + 0.25)


def test_the_view_reads_the_mission_defaults_under_phoenix_root(monkeypatch, tmp_path):
    """view/scene.py reads config/mission_defaults.json through common.config:
    under another root, with two values changed, both its readers (the eq 27
    thresholds and the keep-out margin) give the new ones."""
    import json

    from view.scene import _keep_out_margin_m, mission_defaults, thresholds
    d = json.loads(config_path("mission_defaults.json").read_text(encoding="utf-8"))
    assert mission_defaults() == d
    (tmp_path / "config").mkdir()
    (tmp_path / "config" / "mission_defaults.json").write_text(
        json.dumps(dict(d, sigma_x_m=d["sigma_x_m"] + 0.5, keep_out_margin_m=d["keep_out_margin_m"] + 0.25)),
        encoding="utf-8")
    monkeypatch.setenv("PHOENIX_ROOT", str(tmp_path))
    assert thresholds()["sigma_x_m"] == pytest.approx(d["sigma_x_m"] + 0.5)
    assert _keep_out_margin_m() == pytest.approx(d["keep_out_margin_m"] + 0.25)


def test_toml_errors_name_the_file_and_the_key(tmp_path):
    doc = {"model": {"m_kg": 194.8, "flag": True, "bad": float("inf")}}
    assert toml_number(doc, "model", "m_kg") == 194.8
    with pytest.raises(ConfigError, match=r"x\.toml: missing \[model\] b_x"):
        toml_number(doc, "model", "b_x_kg_m", source="x.toml")
    with pytest.raises(ConfigError, match=r"missing \[heave\] M_z"):
        toml_number(doc, "heave", "M_z_kg")
    for key in ("flag", "bad"):
        with pytest.raises(ConfigError, match=rf"\[model\] {key} must be a finite number"):
            toml_number(doc, "model", key)
    bad = tmp_path / "bad.toml"
    bad.write_text("m_kg = = 3\n")
    with pytest.raises(ConfigError, match="bad.toml: cannot read"):
        read_toml(bad)
    with pytest.raises(ConfigError, match="nothing.toml: cannot read"):
        read_toml(tmp_path / "nothing.toml")


def test_the_levels_refuse_a_bad_vehicle_file_naming_it(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("m_kg = = 3\n")
    for path in (bad, tmp_path / "nothing.toml"):
        with pytest.raises(ParamsError, match=f"{path.name}: cannot read") as ei:
            load_params(path)
        assert isinstance(ei.value, ConfigError)
        with pytest.raises(TacticalParamError, match=f"{path.name}: cannot read"):
            load_sonar_mount(path)
    mount = tmp_path / "mount.toml"
    mount.write_text("[sonar_mount]\nx_s_m = 0.3\ny_s_m = true\n")
    with pytest.raises(TacticalParamError, match=r"mount.toml: \[sonar_mount\] y_s\w* must be a finite number"):
        load_sonar_mount(mount)
    mount.write_text("[sonar_mount]\ny_s_m = 0.0\n")
    with pytest.raises(TacticalParamError, match=r"mount.toml: missing \[sonar_mount\] x_s"):
        load_sonar_mount(mount)



def test_the_campaign_and_case_readers_refuse_a_bad_file_naming_it(tmp_path):
    from tools.campaign import SpecError, load_spec
    from tools.regress import CaseError, load_case
    bad = tmp_path / "bad.toml"
    bad.write_text("[campaign\n")
    for path in (bad, tmp_path / "nothing.toml"):
        for load, err in ((load_spec, SpecError), (load_case, CaseError)):
            with pytest.raises(err, match=f"{path.name}: cannot read") as ei:
                load(str(path))
            assert isinstance(ei.value, ConfigError)

# ------------------------------------------------------------ the one home
#: The Python levels (strategic/ is Prolog). The layering rule itself (a level
#: imports no other level; bridge/ and common/ are what every level may use) is
#: tests/test_layering.py's; here: that the levels use common/ and keep no copy.
LEVELS = ("sim", "execution", "tactical")


def _imported_packages(path):
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            yield from (a.name.split(".")[0] for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0:
            yield (node.module or "").split(".")[0]


@pytest.mark.parametrize("level", LEVELS)
def test_every_level_uses_common(level):
    used = {pkg for path in (repo_root() / level).glob("*.py") for pkg in _imported_packages(path)}
    assert "common" in used, f"{level}/ does not use common/"


def test_common_imports_no_level_and_nothing_outside_the_standard_library():
    for path in sorted((repo_root() / "common").glob("*.py")):
        pkgs = set(_imported_packages(path))
        assert pkgs <= {"__future__", "math", "os", "tomllib", "pathlib", "common"}, (path, pkgs)


def test_no_level_keeps_a_copy_of_the_shared_helpers():
    """The helpers have one home: no module of a level defines an angle wrap or
    resolves the repository root by itself."""
    for level in LEVELS:
        for path in sorted((repo_root() / level).glob("*.py")):
            tree = ast.parse(path.read_text(encoding="utf-8"))
            names = {n.name for n in ast.walk(tree) if isinstance(n, ast.FunctionDef)}
            assert not any(n.startswith("wrap") for n in names), path
            assert not names & {"repo_root", "config_path"}, path
            consts = {n.value for n in ast.walk(tree) if isinstance(n, ast.Constant)}
            assert "PHOENIX_ROOT" not in consts, path

