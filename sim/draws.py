"""Pre-drawn blocks of random numbers, so the per-ping cost stays flat.

numpy's cost per call dominates a single draw; a block of ``block_size``
draws converted to a Python list costs a fraction of it per value.  Every block comes from the one Generator it was given, so a
seeded stream is reproducible.
"""

from __future__ import annotations

import numpy as np

__all__ = ["NormalDraws", "UniformDraws", "DEFAULT_BLOCK"]

#: Values drawn per refill.
DEFAULT_BLOCK = 4096


class NormalDraws:
    """Standard-normal values from ``rng``, one at a time (:meth:`next`)."""

    def __init__(self, rng: np.random.Generator, block_size: int = DEFAULT_BLOCK):
        if block_size < 1:
            raise ValueError(f"block_size must be >= 1, got {block_size}")
        self._rng = rng
        self._n = block_size
        self._buf: list[float] = []
        self._i = 0

    def _block(self) -> list[float]:
        """The next ``block_size`` values of the stream."""
        return self._rng.standard_normal(self._n).tolist()

    def next(self) -> float:
        """Next value (N(0, 1) here, U[0, 1) in `UniformDraws`)."""
        if self._i >= len(self._buf):
            self._buf = self._block()
            self._i = 0
        x = self._buf[self._i]
        self._i += 1
        return x


class UniformDraws(NormalDraws):
    """Uniform [0, 1) values from ``rng``, one at a time (:meth:`next`)."""

    def _block(self) -> list[float]:
        return self._rng.random(self._n).tolist()
