"""Gyro (heading, yaw rate) and depth sensor of the simulated vehicle.

The paper (section 6) calls the gyro heading and yaw rate "synchronous and
highly accurate"; by default they are exact.  A scenario may add a constant
bias and white Gaussian noise to each (``sensors.*`` keys).  The measured
heading is wrapped to (-pi, pi].
"""

from __future__ import annotations


import numpy as np

from common.angles import wrap_pi
from sim.draws import NormalDraws
from sim.scenario import SensorParams

__all__ = ["Sensors", "wrap_pi"]


class Sensors:
    """Measurement models; each instance owns one random stream.

    Parameters
    ----------
    params : SensorParams
    rng : numpy.random.Generator
    """

    def __init__(self, params: SensorParams, rng: np.random.Generator):
        self.p = params
        self._n = NormalDraws(rng, 1024)
        self._draw = self._n.next
        #: the stream's iterator (`sim.draws.NormalDraws.chain`), for the compiled world
        self.chain = self._n.chain
        # the parameters read every tick, as plain attributes
        self._psi_bias, self._psi_noise = params.gyro_psi_bias_rad, params.gyro_psi_noise_rad
        self._r_bias, self._r_noise = params.gyro_r_bias_rad_s, params.gyro_r_noise_rad_s
        self._d_bias, self._d_noise = params.depth_bias_m, params.depth_noise_m

    def heading(self, psi_rad: float) -> float:
        """Gyro heading, rad in (-pi, pi], for a true heading psi_rad."""
        if self._psi_noise > 0.0:
            return wrap_pi(psi_rad + self._psi_bias + self._psi_noise * self._draw())
        return wrap_pi(psi_rad + self._psi_bias)

    def yaw_rate(self, r_rad_s: float) -> float:
        """Gyro yaw rate, rad/s."""
        noise = self._r_noise * self._draw() if self._r_noise > 0.0 else 0.0
        return r_rad_s + self._r_bias + noise

    def depth(self, depth_m: float) -> float:
        """Depth sensor, m, positive down."""
        noise = self._d_noise * self._draw() if self._d_noise > 0.0 else 0.0
        return depth_m + self._d_bias + noise
