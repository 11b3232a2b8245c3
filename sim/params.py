"""Plant parameters of the simulated NPS Phoenix, loaded from config/vehicle.toml.

``config/vehicle.toml`` is the one source of the vehicle parameters (Marco &
Healey, AUV '96, Table 2, plus the documented assumptions for heave and the
voltage limit).  The simulated world reads its *defaults* from it; a scenario
may override single plant values (``plant.*`` keys) to model parameter errors
between the plant and the controller's model, but never repeats the defaults.

Derived quantities follow the paper's eqs 1-3:
``M_x = m + m_ax``, ``M_y = m + m_ay``, ``I_z = I_zz + I_azz``.
"""

from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass, field
from pathlib import Path

from common.config import ConfigError, config_path, read_toml, toml_number

__all__ = [
    "PlantParams",
    "SonarMount",
    "vehicle_toml_path",
    "load_vehicle_toml",
    "plant_from_vehicle",
    "mount_from_vehicle",
]


class VehicleConfigError(ConfigError):
    """config/vehicle.toml is missing a value or holds an impossible one."""


def _doc(text: str, check: str = "positive") -> dict:
    return {"doc": text, "check": check}


@dataclass(frozen=True)
class PlantParams:
    """Rigid-body, drag and thruster coefficients of the simulated plant.

    Each field is a scenario key ``plant.<name>``; its default comes from
    config/vehicle.toml (see :func:`plant_from_vehicle`), so no default is
    repeated here.  SI units, in the name suffix.
    """

    m_kg: float = field(metadata=_doc("vehicle mass m (Table 2)"))
    m_ax_kg: float = field(metadata=_doc("surge added mass m_ax (Table 2)", "nonnegative"))
    m_ay_kg: float = field(metadata=_doc("sway added mass m_ay (Table 2)", "nonnegative"))
    I_zz_kgm2: float = field(metadata=_doc("yaw inertia I_zz (Table 2)"))
    I_azz_kgm2: float = field(metadata=_doc("yaw added inertia I_azz (Table 2)", "nonnegative"))
    b_x_kg_m: float = field(metadata=_doc("surge square-law drag b_x, eq 1"))
    b_y_kg_m: float = field(metadata=_doc("sway square-law drag b_y, eq 2"))
    b_psi_kgm2: float = field(metadata=_doc("yaw square-law drag b_psi, eq 3"))
    alpha_x_N_V2: float = field(metadata=_doc("thrust per rear screw per V^2, eq 1"))
    alpha_y_N_V2: float = field(metadata=_doc("thrust per lateral thruster per V^2, eq 2"))
    alpha_psi_Nm_V2: float = field(metadata=_doc("yaw moment per lateral thruster per V^2, eq 3"))
    M_z_kg: float = field(metadata=_doc("heave mass incl. added mass (ASSUMED = M_y)"))
    b_z_kg_m: float = field(metadata=_doc("heave square-law drag (ASSUMED = b_y)"))
    alpha_z_N_V2: float = field(metadata=_doc("thrust per vertical thruster per V^2 (ASSUMED = alpha_y)"))
    v_max_V: float = field(metadata=_doc("voltage saturation of every thruster (ASSUMED)"))
    net_buoyancy_N: float = field(
        default=0.0,
        metadata=_doc("net buoyancy, positive pushes up (not in vehicle.toml; default neutral)", "finite"),
    )

    # Eqs 1-3's masses of the plant. execution/params.py (VehicleParams) has the
    # same three for the controller's model, on purpose: a level imports no
    # other, and the two models are independent (a scenario may give the plant
    # other values); tests/test_units_naming.py checks they agree on one file.
    @property
    def M_x_kg(self) -> float:
        """Surge mass incl. added mass, eq 1: m + m_ax (kg)."""
        return self.m_kg + self.m_ax_kg

    @property
    def M_y_kg(self) -> float:
        """Sway mass incl. added mass, eq 2: m + m_ay (kg)."""
        return self.m_kg + self.m_ay_kg

    @property
    def I_z_kgm2(self) -> float:
        """Yaw inertia incl. added inertia, eq 3: I_zz + I_azz (kg m^2)."""
        return self.I_zz_kgm2 + self.I_azz_kgm2


@dataclass(frozen=True)
class SonarMount:
    """Position of the sonar head in body coordinates (eq 19's x_s, y_s), m."""

    x_s_m: float
    y_s_m: float


def vehicle_toml_path() -> Path:
    """Path of config/vehicle.toml (``$PHOENIX_ROOT`` or the repository root,
    `common.config.config_path`)."""
    return config_path("vehicle.toml")


def load_vehicle_toml(path: str | os.PathLike | None = None) -> dict:
    """Parse config/vehicle.toml.

    Parameters
    ----------
    path : path-like, optional
        Another vehicle file; default :func:`vehicle_toml_path`.

    Returns
    -------
    dict
        The parsed TOML tables.

    Raises
    ------
    VehicleConfigError
        The file cannot be read or is not TOML (the message names it).
    """
    try:
        return read_toml(path if path is not None else vehicle_toml_path())
    except ConfigError as exc:
        raise VehicleConfigError(str(exc)) from None


def _get(doc: dict, table: str, key: str) -> float:
    try:
        return toml_number(doc, table, key)
    except ConfigError as exc:
        raise VehicleConfigError(str(exc)) from None


def plant_from_vehicle(doc: dict | None = None) -> PlantParams:
    """Build the default :class:`PlantParams` from the parsed vehicle file.

    Parameters
    ----------
    doc : dict, optional
        Parsed config/vehicle.toml; read from disk when omitted.
    """
    d = load_vehicle_toml() if doc is None else doc
    g = lambda t, k: _get(d, t, k)  # noqa: E731
    return PlantParams(
        m_kg=g("model", "m_kg"),
        m_ax_kg=g("model", "m_ax_kg"),
        m_ay_kg=g("model", "m_ay_kg"),
        I_zz_kgm2=g("model", "I_zz_kgm2"),
        I_azz_kgm2=g("model", "I_azz_kgm2"),
        b_x_kg_m=g("model", "b_x_kg_m"),
        b_y_kg_m=g("model", "b_y_kg_m"),
        b_psi_kgm2=g("model", "b_psi_kgm2"),
        alpha_x_N_V2=g("model", "alpha_x_N_V2"),
        alpha_y_N_V2=g("model", "alpha_y_N_V2"),
        alpha_psi_Nm_V2=g("model", "alpha_psi_Nm_V2"),
        M_z_kg=g("heave", "M_z_kg"),
        b_z_kg_m=g("heave", "b_z_kg_m"),
        alpha_z_N_V2=g("heave", "alpha_z_N_V2"),
        v_max_V=g("thrusters", "v_max_V"),
    )


def mount_from_vehicle(doc: dict | None = None) -> SonarMount:
    """Default sonar head position (x_s, y_s) from [sonar_mount], m."""
    d = load_vehicle_toml() if doc is None else doc
    return SonarMount(x_s_m=_get(d, "sonar_mount", "x_s_m"), y_s_m=_get(d, "sonar_mount", "y_s_m"))


def plant_fields() -> tuple[dataclasses.Field, ...]:
    """The dataclass fields of :class:`PlantParams` (scenario keys ``plant.*``)."""
    return dataclasses.fields(PlantParams)
