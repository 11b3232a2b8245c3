"""Water current in the tank, nav frame: zero, constant or first-order Gauss-Markov.

The paper's eq 5 carries a current u_c; the tank current is fixed in the nav
frame, so it is modelled there as (X_c, Y_c) (see sim/dynamics.py for the
body-fixed components).  The mean is ``speed_m_s`` towards
``direction_rad``; the Gauss-Markov model adds to each nav component an
independent fluctuation integrated exactly for the tick length dt::

    x_{k+1} = e^{-dt/tau} x_k + sigma sqrt(1 - e^{-2 dt/tau}) w_k,  w_k ~ N(0, 1)

started from its stationary law x_0 ~ N(0, sigma^2).  The current is held
constant over each tick.
"""

from __future__ import annotations

import math

import numpy as np

from sim.draws import NormalDraws
from sim.scenario import CurrentParams

__all__ = ["CurrentModel", "gauss_markov_step"]


def gauss_markov_step(x: float, dt_s: float, tau_s: float, sigma: float, w: float) -> float:
    """One exact step of the first-order Gauss-Markov process.

    Parameters
    ----------
    x : float
        Value at t_k.
    dt_s, tau_s : float
        Step and correlation time, s.
    sigma : float
        Stationary standard deviation (units of x).
    w : float
        A standard-normal draw.
    """
    phi = math.exp(-dt_s / tau_s)
    return phi * x + sigma * math.sqrt(1.0 - phi * phi) * w


class CurrentModel:
    """The tank current (X_c, Y_c) in m/s, nav frame, advanced tick by tick.

    Parameters
    ----------
    params : CurrentParams
    dt_s : float
        Tick length, s.
    rng : numpy.random.Generator
        The current's own stream.
    """

    def __init__(self, params: CurrentParams, dt_s: float, rng: np.random.Generator):
        self.params = params
        self._dt = dt_s
        self._gm = params.model == "gauss_markov" and params.sigma_m_s > 0.0
        #: whether `advance` changes the value (it draws only then)
        self.moves = self._gm
        if params.model == "zero":
            self._mean = (0.0, 0.0)
        else:
            sp = params.speed_m_s
            self._mean = (sp * math.cos(params.direction_rad), sp * math.sin(params.direction_rad))
        self._draws = NormalDraws(rng, 256)
        self._phi = math.exp(-dt_s / params.tau_s)
        self._gain = params.sigma_m_s * math.sqrt(1.0 - self._phi * self._phi)
        if self._gm:
            s = params.sigma_m_s
            self._fx = s * self._draws.next()
            self._fy = s * self._draws.next()
        else:
            self._fx = self._fy = 0.0
        #: (X_c, Y_c), m/s, nav frame, over the current tick (set by `advance`)
        self.value: tuple[float, float] = (self._mean[0] + self._fx, self._mean[1] + self._fy)

    def advance(self) -> None:
        """Move to the next tick (exact Gauss-Markov step of length dt)."""
        if self._gm:
            self._fx = self._phi * self._fx + self._gain * self._draws.next()
            self._fy = self._phi * self._fy + self._gain * self._draws.next()
            self.value = (self._mean[0] + self._fx, self._mean[1] + self._fy)
