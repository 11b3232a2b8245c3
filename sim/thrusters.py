"""Thruster force lag of the simulated plant (refs [12] Yoerger et al., [13] Healey et al.).

Each thruster has a shaft state Omega (in volt-equivalent units) with the
square-law lag of the Yoerger, Cooke & Slotine family::

    dOmega/dt = a (V|V| - Omega|Omega|)

so that in steady state Omega = V exactly and the thrust
``alpha * Omega|Omega|`` equals the paper's steady-state thrust ``alpha V|V|``
of eqs 1-3; the linearised time constant ``1 / (2 a |Omega|)`` grows as the
command shrinks.  The unshrouded rear screws are slow (``screw_lag_a``,
default 0.08 1/(V s), an assumed value calibrated so that the paper's method
on the five-pose run shows the paper's section 7 findings (a)-(c): see
docs/CALIBRATION.md, "Why paper-mode five_pose touches the walls"; the older,
stronger lag is scenario ``strong_lag``); the
tunnel (lateral) and vertical thrusters are near-ideal.  With
``thrusters.lag = false`` every a is 0 and Omega is set to V at each tick, so
the thrust is ``alpha V|V|`` at once (the plant equals the controller's model).

Thruster order everywhere: (ls, rs, blr, slr, vert) = left screw, right screw,
bow lateral, stern lateral, vertical pair.
"""

from __future__ import annotations

from sim.scenario import ThrusterParams

__all__ = ["THRUSTER_NAMES", "lag_coefficients", "shaft_rate"]

#: Order of the voltage tuple and of the shaft states.
THRUSTER_NAMES = ("v_ls", "v_rs", "v_blr", "v_slr", "v_vert")


def lag_coefficients(thr: ThrusterParams) -> tuple[float, float, float, float, float]:
    """Lag coefficients a, 1/(V s), per thruster in :data:`THRUSTER_NAMES` order.

    Returns zeros when ``thr.lag`` is false (ideal thrusters, Omega := V).
    ``thr.shrouded`` gives the rear screws the lateral thrusters' value.
    """
    if not thr.lag:
        return (0.0, 0.0, 0.0, 0.0, 0.0)
    a_s = thr.lateral_lag_a if thr.shrouded else thr.screw_lag_a
    return (a_s, a_s, thr.lateral_lag_a, thr.lateral_lag_a, thr.vertical_lag_a)


def shaft_rate(a_per_V_s: float, v_V: float, omega_V: float) -> float:
    """dOmega/dt = a (V|V| - Omega|Omega|), V/s.

    Parameters
    ----------
    a_per_V_s : float
        Lag coefficient a, 1/(V s).
    v_V : float
        Applied (clipped) voltage, V.
    omega_V : float
        Shaft state, V.
    """
    return a_per_V_s * (v_V * abs(v_V) - omega_V * abs(omega_V))
