"""The settle test of the execution level's compiled tick (execution/_law.c
``settled_now``, through ``sensors_tick``) against its reference,
ExecutionLevel._settled: random fix lists (lengths around
``current_settle_fixes``, times around the window, spreads around the limit,
NaNs, signed zeros) give the same answer; fixes of another shape and a spec
that is not the level's are called back; a subclass's ``_settled`` keeps the
call; whole compiled runs still match the Python lines (tests/test_law_compiled.py,
tests/test_sensors_usual_compiled.py)."""

from __future__ import annotations

import dataclasses
import math
import random

import pytest

from execution import law
from execution.level import ExecutionLevel
from execution.params import load_params

P = load_params()

pytestmark = pytest.mark.skipif(law.sensors_usual is None, reason="execution/_law.so not built or switched off")

from execution import _law  # noqa: E402  (built: law.sensors_usual is there)


def spec_of(lvl):
    return lvl._tick_c.args[-2]


def values(rnd, base):
    return base + rnd.choice([0.0, 0.0, 0.0, -0.0, rnd.uniform(-0.06, 0.06), 0.05, -0.05, 0.025, math.nan, 1e-9])


def test_the_level_binds_its_list_and_limits():
    lvl = ExecutionLevel(P, clock=lambda: 0.0)
    spec = spec_of(lvl)
    assert type(spec) is tuple and spec[1] is lvl._settle_fixes and spec[0] == lvl._settled
    assert spec[2:] == (P.current_settle_fixes, float(P.current_settle_window_s), float(P.current_settle_spread_m))


@pytest.mark.parametrize("seed", range(4))
def test_random_fix_lists_give_the_pythons_answer(seed):
    rnd = random.Random(seed)
    p = dataclasses.replace(P, current_settle_fixes=rnd.choice([1, 2, 3, 5]),
                            current_settle_spread_m=rnd.choice([0.05, 0.0, 0.1]),
                            current_settle_window_s=rnd.choice([15.0, 2.0]))
    lvl = ExecutionLevel(p, clock=lambda: 0.0)
    spec = spec_of(lvl)
    seen = set()
    for _ in range(3000):
        n = rnd.randint(0, p.current_settle_fixes + 2)
        t = rnd.uniform(0, 30)
        bx, by = rnd.choice([0.0, -0.0, rnd.uniform(-2, 2)]), rnd.uniform(-2, 2)
        lvl._settle_fixes[:] = [(t - rnd.choice([0.0, p.current_settle_window_s, rnd.uniform(0, 20)]),
                                 values(rnd, bx), values(rnd, by)) for _ in range(n)]
        got = _law.settled(spec, t)
        assert got == lvl._settled(t)
        seen.add(got)
    assert seen == {True, False}


def test_other_shapes_are_called_back():
    lvl = ExecutionLevel(P, clock=lambda: 0.0)
    spec = spec_of(lvl)
    calls = []
    probe = (lambda t: calls.append(t) or "yes", *spec[1:])
    lvl._settle_fixes[:] = [(1.0, 0.0, 0.0)] * 3
    assert _law.settled(probe, 2.0) is True and calls == []
    for fixes in ([[1.0, 0.0, 0.0]] * 3, [(1.0, 0.0)] * 3, [(1, 0.0, 0.0)] * 3, [(1.0, 0.0, 0)] * 3):
        lvl._settle_fixes[:] = fixes
        assert _law.settled(probe, 2.0) is True
    assert calls == [2.0] * 4
    assert _law.settled(probe, 2) is True and calls[-1] == 2          # an int time
    assert _law.settled((lambda t: 0,), 2.0) is False                  # the method alone
    lvl._settle_fixes[:] = [[1.0, 0.0, 0.0]]                            # too few: no call needed
    assert _law.settled(probe, 2.0) is False and len(calls) == 5


def test_a_subclass_keeps_its_own_test():
    class Level(ExecutionLevel):
        def _settled(self, t):
            return True
    lvl = Level(P, clock=lambda: 0.0)
    assert spec_of(lvl) == lvl._settled


def test_a_raising_test_raises():
    def boom(t):
        raise ZeroDivisionError("settle")
    with pytest.raises(ZeroDivisionError, match="settle"):
        _law.settled((boom, [[0.0]] * 3, 3, 15.0, 0.05), 1.0)


def test_no_fixes_and_none_needed_is_the_pythons_error():
    # current_settle_fixes below 1 (ExecutionParams refuses it; the spec does
    # not): the Python indexes the empty list and raises, the compiled test
    # must not read a first fix that is not there
    p = dataclasses.replace(P)
    object.__setattr__(p, "current_settle_fixes", 0)
    lvl = ExecutionLevel(p, clock=lambda: 0.0)
    spec = spec_of(lvl)
    assert type(spec) is tuple and spec[2] == 0 and lvl._settle_fixes == []
    with pytest.raises(IndexError):
        lvl._settled(1.0)
    with pytest.raises(IndexError):
        _law.settled(spec, 1.0)
    lvl._settle_fixes[:] = [(0.5, 0.0, 0.0)]
    assert _law.settled(spec, 1.0) is lvl._settled(1.0) is True

