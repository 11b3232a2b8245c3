"""The pre-drawn blocks (sim/draws.py) give the generator's own stream, in
order, across refills, and refuse an empty block."""

from __future__ import annotations

import numpy as np
import pytest

from sim.draws import NormalDraws, UniformDraws


@pytest.mark.parametrize("cls, method", [(NormalDraws, "standard_normal"), (UniformDraws, "random")])
def test_blocks_are_the_generators_stream_across_refills(cls, method):
    draws = cls(np.random.default_rng(11), block_size=7)
    got = [draws.next() for _ in range(30)]          # four refills and a part
    ref = np.random.default_rng(11)
    want = [x for _ in range(5) for x in getattr(ref, method)(7).tolist()][:30]
    assert got == want


def test_a_uniform_and_a_normal_stream_on_one_generator_interleave_by_block():
    rng = np.random.default_rng(3)
    u, n = UniformDraws(rng, 4), NormalDraws(rng, 4)
    got = [u.next(), n.next(), u.next(), n.next()]
    ref = np.random.default_rng(3)
    ub, nb = ref.random(4).tolist(), ref.standard_normal(4).tolist()
    assert got == [ub[0], nb[0], ub[1], nb[1]]
    assert all(0.0 <= x < 1.0 for x in ub)


def test_an_empty_block_is_refused():
    with pytest.raises(ValueError, match="block_size must be >= 1"):
        NormalDraws(np.random.default_rng(0), 0)
