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

    def heading(self, psi_rad: float) -> float:
        """Gyro heading, rad in (-pi, pi], for a true heading psi_rad."""
        p = self.p
        if p.gyro_psi_noise_rad > 0.0:
            return wrap_pi(psi_rad + p.gyro_psi_bias_rad + p.gyro_psi_noise_rad * self._n.next())
        return wrap_pi(psi_rad + p.gyro_psi_bias_rad)

    def yaw_rate(self, r_rad_s: float) -> float:
        """Gyro yaw rate, rad/s."""
        p = self.p
        noise = p.gyro_r_noise_rad_s * self._n.next() if p.gyro_r_noise_rad_s > 0.0 else 0.0
        return r_rad_s + p.gyro_r_bias_rad_s + noise

    def depth(self, depth_m: float) -> float:
        """Depth sensor, m, positive down."""
        p = self.p
        noise = p.depth_noise_m * self._n.next() if p.depth_noise_m > 0.0 else 0.0
        return depth_m + p.depth_bias_m + noise
