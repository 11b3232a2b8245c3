"""What the operator's view draws, computed from a run's own data (pure functions).

The tank frame is the navigation frame: the cylinder at the origin, X along
heading 0, Y along heading 90 deg (sim/scenario.py). Body axes: x forward,
y to starboard, so a body point (x_b, y_b) of a vehicle at (X, Y, psi) lies at
``X + x_b cos psi - y_b sin psi, Y + x_b sin psi + y_b cos psi``.
"""

from __future__ import annotations

import json
import math

from common.angles import wrap_pi
from common.config import config_path


def mission_defaults(path: str | None = None) -> dict:
    """The mission validator's defaults (``config/mission_defaults.json`` under
    the repository root, `common.config.repo_root`, which honours
    ``$PHOENIX_ROOT``; or the file at ``path``)."""
    with open(path or config_path("mission_defaults.json"), encoding="utf-8") as fh:
        return json.load(fh)


def _keep_out_margin_m() -> float:
    """The mission validator's keep-out margin, m (config/mission_defaults.json)."""
    return float(mission_defaults()["keep_out_margin_m"])


#: Keep-out radius around the cylinder's centre when the scenario names none:
#: the cylinder's radius plus this margin, m (the validator's, strategic/mission.pl).
KEEP_OUT_MARGIN_M = _keep_out_margin_m()
#: Scenario keys (``tank.*``) that give the keep-out, looked for in this order:
#: a radius (m) as it is, or a margin (m) added to the cylinder's radius.
KEEP_OUT_RADIUS_KEYS = ("keep_out_radius_m",)
KEEP_OUT_MARGIN_KEYS = ("keep_out_margin_m",)


def keep_out_radius(tank: dict) -> float:
    """Keep-out radius around the cylinder's centre, m, from a scenario's ``[tank]``."""
    for k in KEEP_OUT_RADIUS_KEYS:
        if tank.get(k) is not None:
            return float(tank[k])
    margin = KEEP_OUT_MARGIN_M
    for k in KEEP_OUT_MARGIN_KEYS:
        if tank.get(k) is not None:
            margin = float(tank[k])
            break
    return float(tank["cylinder_radius_m"]) + margin


def scene(resolved: dict) -> dict:
    """The fixed part of the picture from a resolved scenario (``scenario.json``'s
    ``resolved``, or `sim.scenario.Scenario.to_dict`): walls, cylinder, keep-out
    (m, tank frame), the head's position on the body (m), its longest range (m),
    the default eq 27 thresholds (config/mission_defaults.json)."""
    tank, sonar = resolved["tank"], resolved["sonar"]
    return {
        "name": resolved.get("name", ""),
        "walls": {k: float(tank[k]) for k in ("x_min_m", "x_max_m", "y_min_m", "y_max_m")},
        "cylinder_radius_m": float(tank["cylinder_radius_m"]),
        "keep_out_radius_m": keep_out_radius(tank),
        "sonar_x_m": float(sonar.get("x_s_m") or 0.0),
        "sonar_y_m": float(sonar.get("y_s_m") or 0.0),
        "sonar_max_range_m": float(sonar.get("max_range_m", 10.0)),
        "thresholds": thresholds(),
        "dt_s": float(resolved.get("run", {}).get("dt_s", 0.1)),
    }


def thresholds(path: str | None = None) -> dict:
    """The default eq 27 completion thresholds and weights (config/mission_defaults.json)."""
    d = mission_defaults(path)
    return {"sigma_x_m": d["sigma_x_m"], "sigma_y_m": d["sigma_y_m"], "sigma_psi_rad": d["sigma_psi_rad"],
            "w_e": d["w_e"], "w_edot": d["w_edot"]}


def ping_point(X: float, Y: float, psi: float, bearing: float, rng: float,
               x_s: float, y_s: float = 0.0) -> tuple[float, float]:
    """Where a return of range ``rng`` (m) at head bearing ``bearing`` (rad, body)
    lies in the tank frame, the vehicle at (X, Y, psi) (m, m, rad) and the head at
    body (x_s, y_s) (m)."""
    c, s = math.cos(psi), math.sin(psi)
    hx, hy = X + x_s * c - y_s * s, Y + x_s * s + y_s * c
    a = psi + bearing
    return hx + rng * math.cos(a), hy + rng * math.sin(a)


class SigmaTracker:
    """Eq 27 per fix, recomputed for display from what the view receives:
    ``sigma_i = w_e |e_i| + w_edot |edot_i|`` with e = (X_com - X_v, Y_com - Y_v,
    wrap(psi_com - psi)) and edot = (-Xdot, -Ydot, -r), Xdot and Ydot from the
    last two fixes (as the tactical level computes them), psi and r the
    vehicle's at the fix's detection time. The executive's own values decide
    the phases; these are the operator's picture of them."""

    def __init__(self, w_e: float = 1.0, w_edot: float = 1.0):
        self.w_e, self.w_edot = w_e, w_edot
        self.prev: tuple[float, float, float] | None = None

    def fix(self, t: float, X_v: float, Y_v: float, X_com: float, Y_com: float,
            psi_com: float, psi: float, r: float) -> tuple[float, float, float]:
        """sigma (x m, y m, psi rad) at a fix detected at ``t`` (s) at (X_v, Y_v) (m)."""
        Xdot = Ydot = 0.0
        if self.prev is not None and t > self.prev[0]:
            Xdot = (X_v - self.prev[1]) / (t - self.prev[0])
            Ydot = (Y_v - self.prev[2]) / (t - self.prev[0])
        self.prev = (t, X_v, Y_v)
        we, wd = self.w_e, self.w_edot
        return (we * abs(X_com - X_v) + wd * abs(Xdot),
                we * abs(Y_com - Y_v) + wd * abs(Ydot),
                we * abs(wrap_pi(psi_com - psi)) + wd * abs(r))
