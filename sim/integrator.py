"""Fixed-step classical Runge-Kutta (RK4) on tuples of plain floats.

The world advances each 0.1 s tick in ``integrator.substeps`` equal RK4
steps (scenario key, default 5, i.e. h = 0.02 s) with the voltages and the
current held over the tick.  Plain Python floats: for a 13-element state
numpy's cost per call outweighs what its vector arithmetic saves.
"""

from __future__ import annotations

from typing import Callable

__all__ = ["rk4_step", "rk4_tick"]


def rk4_step(f: Callable[..., tuple], y: tuple, h: float, *args) -> tuple:
    """One RK4 step of ``dy/dt = f(y, *args)`` (autonomous over the step).

    Parameters
    ----------
    f : callable
        ``f(y, *args) -> tuple`` of the same length as y.
    y : tuple of floats
        State at the start of the step.
    h : float
        Step length, s.

    Returns
    -------
    tuple of floats
        State after the step.
    """
    hh = 0.5 * h
    k1 = f(y, *args)
    k2 = f(tuple([a + hh * b for a, b in zip(y, k1)]), *args)
    k3 = f(tuple([a + hh * b for a, b in zip(y, k2)]), *args)
    k4 = f(tuple([a + h * b for a, b in zip(y, k3)]), *args)
    h6 = h / 6.0
    return tuple([a + h6 * (b + 2.0 * (c + d) + e) for a, b, c, d, e in zip(y, k1, k2, k3, k4)])


def rk4_tick(f: Callable[..., tuple], y: tuple, dt: float, substeps: int, *args) -> tuple:
    """Advance ``y`` over ``dt`` seconds in ``substeps`` RK4 steps."""
    if not (isinstance(substeps, int) and substeps >= 1):
        raise ValueError(f"substeps must be a positive integer, got {substeps!r}")
    h = dt / substeps
    for _ in range(substeps):
        y = rk4_step(f, y, h, *args)
    return y
