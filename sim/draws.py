"""Pre-drawn blocks of random numbers, so the per-ping cost stays flat.

numpy's cost per call dominates a single draw; a block of ``block_size``
draws converted to a Python list costs a fraction of it per value.  Every block comes from the one Generator it was given, so a
seeded stream is reproducible.
"""

from __future__ import annotations

from itertools import chain

import numpy as np

__all__ = ["NormalDraws", "UniformDraws", "DEFAULT_BLOCK"]

#: Values drawn per refill.
DEFAULT_BLOCK = 4096


class NormalDraws:
    """Standard-normal values from ``rng``, one at a time (``next()``).

    ``next`` is the ``__next__`` of a chain of the blocks (`chain`), each
    drawn when the one before is used up (so the stream is the generator's,
    in order, and a block is drawn no earlier than its first value is asked
    for): one call into C per value, no Python frame.  The compiled world
    (sim/_world.c) draws from the same `chain`, so both see one stream.
    """

    def __init__(self, rng: np.random.Generator, block_size: int = DEFAULT_BLOCK):
        if block_size < 1:
            raise ValueError(f"block_size must be >= 1, got {block_size}")
        self._rng = rng
        self._n = block_size
        #: the values, an iterator over the blocks in order
        self.chain = chain.from_iterable(iter(self._block, None))
        #: ``next()``: the next value (N(0, 1) here, U[0, 1) in `UniformDraws`)
        self.next = self.chain.__next__

    def _block(self) -> list[float]:
        """The next ``block_size`` values of the stream."""
        return self._rng.standard_normal(self._n).tolist()


class UniformDraws(NormalDraws):
    """Uniform [0, 1) values from ``rng``, one at a time (``next()``)."""

    def _block(self) -> list[float]:
        return self._rng.random(self._n).tolist()
