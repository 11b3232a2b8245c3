"""The execution level's model of the thrusters' force lag, and the command
that accounts for it (paper section 8: compensate the open rear screws' lag
in the model; Yoerger, Cooke & Slotine; Healey et al.).

Each horizontal thruster i has a shaft state Omega_i in volt-equivalent units
(Omega = V in steady state) with the square-law lag

    dOmega/dt = a (V|V| - Omega|Omega|),            thrust = alpha Omega|Omega|

so the steady thrust is the paper's alpha V|V| (eqs 1-3, 6), and the
linearised time constant about Omega is 1 / (2 a |Omega|): the smaller the
command, the slower the build-up. The coefficients a are the execution
level's own (``ExecutionParams.screw_lag_a``, ``lateral_lag_a``), fitted to
logged motion; nothing here reads the simulated world's parameters.

The command: the sliding-mode law (eqs 14-17) asks for a thrust per thruster,
in V^2 units W_des = V|V| (eq 6). Instead of applying V = sgn sqrt|W_des| and
waiting for the shaft, the command drives the modelled shaft towards
Omega_des = sgn(W_des) sqrt|W_des| with the time constant tau
(``lag_command_tau_s``), i.e. it asks for

    dOmega/dt = (Omega_des - Omega) / tau
    =>  V|V| = Omega|Omega| + (Omega_des - Omega) / (a tau),

but never a slower approach than the plain command V = Omega_des gives
(for a fast shaft, a large a, the plain command already gets there quicker
than tau), and clipped to the voltage limit. In steady state
V = Omega = Omega_des.

Order everywhere: (ls, rs, blr, slr) = left screw, right screw, bow lateral,
stern lateral. Plain floats: this runs every tick.
"""

from __future__ import annotations

import math

__all__ = ["coefficients", "shaft_rate", "steady_omega", "command_voltage",
           "time_constant"]


def coefficients(params):
    """Lag coefficients a per thruster (ls, rs, blr, slr), 1/(V s).

    Parameters
    ----------
    params : ExecutionParams

    Returns
    -------
    tuple of 4 floats, or None when ``lag_compensation`` is off (the
    paper's model: thrust alpha V|V| at once).
    """
    if not params.lag_compensation:
        return None
    a_s, a_l = params.screw_lag_a, params.lateral_lag_a
    return (a_s, a_s, a_l, a_l)


def shaft_rate(a, w_cmd, omega):
    """dOmega/dt = a (V|V| - Omega|Omega|), V/s.

    Parameters
    ----------
    a : float
        Lag coefficient, 1/(V s).
    w_cmd : float
        Applied V|V|, V^2.
    omega : float
        Shaft state, V.
    """
    return a * (w_cmd - omega * abs(omega))


def steady_omega(w_cmd):
    """The shaft state at rest under a constant V|V| = w_cmd: sgn sqrt|w|, V."""
    return math.copysign(math.sqrt(abs(w_cmd)), w_cmd) if w_cmd else 0.0


def time_constant(a, omega):
    """Linearised time constant 1 / (2 a |Omega|) about Omega, s (inf at 0)."""
    d = 2.0 * a * abs(omega)
    return 1.0 / d if d > 0.0 else math.inf


def command_voltage(a, omega, w_des, tau, v_max):
    """The voltage that drives the shaft towards the demanded thrust.

    Parameters
    ----------
    a : float
        Lag coefficient, 1/(V s) (> 0).
    omega : float
        Modelled shaft state now, V.
    w_des : float
        Demanded thrust in V^2 units (alpha w_des is the force), V^2.
    tau : float
        Time constant of the approach, s (> 0).
    v_max : float
        Voltage limit, V.

    Returns
    -------
    float
        V in [-v_max, v_max] with V|V| = Omega|Omega| + (Omega_des - Omega)
        / (a tau), Omega_des = sgn(w_des) sqrt|w_des| clipped to v_max,
        or Omega_des|Omega_des| when that approaches faster.
    """
    od = steady_omega(w_des)
    if od > v_max:
        od = v_max
    elif od < -v_max:
        od = -v_max
    w = omega * abs(omega) + (od - omega) / (a * tau)
    plain = od * abs(od)
    # never slower than the plain command (the paper's V = Omega_des)
    if (od > omega and plain > w) or (od < omega and plain < w):
        w = plain
    v = math.copysign(math.sqrt(abs(w)), w) if w else 0.0
    if v > v_max:
        return v_max
    if v < -v_max:
        return -v_max
    return v
