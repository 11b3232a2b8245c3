"""The fix path's compiled parts (execution/_predictor.c) against their Python
references: the Kalman fix update (``kalman_update``,
`execution.predictor_c.KALMAN_UPDATE`, against
`execution.predictor.kalman_update` with its Joseph form) and the
innovations' zero-mean test (``noise_limited``, against
`execution.innovation_test.noise_limited`): the same bits on random and
hand-built cases, None where the Python code must run (it raises, or a value
is of another type), and the fix path of whole levels the same with and
without them."""

from __future__ import annotations

import math
import random
import struct

import pytest

from execution import predictor_c
from execution.level import ExecutionLevel
from execution.errors import ExecutionInputError
from execution.params import load_params
from execution.predictor import Predictor, kalman_update

KU = predictor_c.KALMAN_UPDATE


def bits(x):
    """A nested result as exact bits (-0.0 and 0.0 differ, NaNs by payload)."""
    if isinstance(x, tuple):
        return tuple(bits(v) for v in x)
    assert isinstance(x, float), x
    return struct.pack("<d", x)


def _cov(rng):
    """A random symmetric 4 x 4 covariance-like matrix (not always positive
    definite: the update is arithmetic either way), row-major 16-tuple."""
    scale = 10.0 ** rng.uniform(-8, 2)
    m = [[0.0] * 4 for _ in range(4)]
    for i in range(4):
        for j in range(i, 4):
            v = rng.gauss(0.0, scale) if i != j else abs(rng.gauss(0.0, scale))
            m[i][j] = m[j][i] = v
    if rng.random() < 0.1:
        m[0][1] = m[1][0] = -0.0
    return tuple(m[i][j] for i in range(4) for j in range(4))


def test_the_compiled_update_is_in_use():
    assert predictor_c.COMPILED and KU is not None


@pytest.mark.parametrize("position_only", [False, True])
def test_random_updates_are_bit_identical(position_only):
    rng = random.Random(17 if position_only else 18)
    for _ in range(20000):
        x = tuple(rng.gauss(0.0, 10.0 ** rng.uniform(-3, 1)) for _ in range(4))
        C = _cov(rng)
        z = (x[0] + rng.gauss(0.0, 0.1), x[1] + rng.gauss(0.0, 0.1))
        r = rng.choice([0.0, 1e-3, 4e-4, 10.0 ** rng.uniform(-9, 1)])
        want = kalman_update(x, C, z, r, position_only)
        got = KU(x, C, z, r, position_only)
        assert got is not None
        assert bits(got) == bits(want)
        if position_only:                       # u, v passed through as the same objects
            assert got[0][2] is x[2] and got[0][3] is x[3]


def test_hand_built_updates_are_bit_identical():
    I4 = tuple(1.0 if i == j else 0.0 for i in range(4) for j in range(4))
    cases = [
        ((0.0, 0.0, 0.0, 0.0), I4, (1.0, -1.0), 1.0),                  # K = 1/2 on X, Y
        ((1.0, 2.0, 0.1, -0.1), tuple(0.0 for _ in range(16)), (1.5, 2.5), 1e-3),  # K = 0
        ((-0.0, 0.0, -0.0, 0.0), I4, (-0.0, -0.0), 0.0),               # negative zeros
        ((1e300, -1e300, 1.0, 1.0), I4, (-1e300, 1e300), 1.0),          # overflow to inf
        ((0.0, 0.0, 0.0, 0.0), I4, (math.inf, 0.0), 1.0),               # an infinite fix
        ((0.0, 0.0, 0.0, 0.0), I4, (math.nan, 0.0), 1.0),               # a NaN fix
    ]
    for x, C, z, r in cases:
        for po in (False, True):
            assert bits(KU(x, C, z, r, po)) == bits(kalman_update(x, C, z, r, po)), (x, z, r, po)


def test_where_python_must_run_the_compiled_update_declines():
    I4 = tuple(1.0 if i == j else 0.0 for i in range(4) for j in range(4))
    x, z = (0.0, 0.0, 0.0, 0.0), (1.0, 1.0)
    zero = tuple(0.0 for _ in range(16))
    # S singular: the Python code raises ZeroDivisionError, the compiled one declines
    with pytest.raises(ZeroDivisionError):
        kalman_update(x, zero, z, 0.0)
    assert KU(x, zero, z, 0.0, False) is None and KU(x, zero, z, 0.0, True) is None
    # another type anywhere: declined (the Python code takes ints, lists, truthy flags)
    assert KU((0, 0.0, 0.0, 0.0), I4, z, 1.0, False) is None
    assert KU(list(x), I4, z, 1.0, False) is None
    assert KU(x, I4[:15], z, 1.0, False) is None
    assert KU(x, I4, (1.0, 1), 1.0, False) is None
    assert KU(x, I4, z, 1, False) is None
    assert KU(x, I4, z, 1.0, 1) is None
    with pytest.raises(TypeError):
        KU(x, I4, z, 1.0)


def _fix_run(level, seed):
    """A level held on a pose with fixes, some delayed (a replay over the
    stored ticks): its estimates and fix records, as exact bits."""
    rng = random.Random(seed)
    rows = []
    level.fix_log = lambda row: rows.append(tuple(sorted(row.items())))
    out = []
    nav = {"t": 0.0, "mode": "hold", "X_com": 1.0, "Y_com": -0.5, "psi_com": 0.3,
           "depth_com": 0.4, "fix": False}
    for k in range(1, 900):
        t = round(0.1 * k, 10)
        act = level.on_sensors({"t": t, "psi": 0.3 + 0.01 * math.sin(0.1 * t), "r": 0.001,
                                "depth": 0.4})
        nav["t"] = t
        if k % 9 == 4:
            est = level.estimate()
            nav.update(fix=True, fix_t=t - rng.choice([0.0, 0.3, 0.8, 1.7]),
                       fix_X=est["X_hat"] + rng.gauss(0.0, 0.03) + (0.8 if k < 40 else 0.0),
                       fix_Y=est["Y_hat"] + rng.gauss(0.0, 0.03),
                       fix_var=rng.choice([4e-4, 1e-3]))
        else:
            nav["fix"] = False
        est = level.on_nav(dict(nav))
        out.append(tuple(sorted((k2, struct.pack("<d", v) if isinstance(v, float) else v)
                                for k2, v in {**act, **est}.items())))
    return out, rows


def test_a_levels_fix_path_is_the_same_with_and_without_it():
    p = load_params()
    a, b = ExecutionLevel(p), ExecutionLevel(p)
    assert a.predictor._cint is not None
    b.predictor._cint = None           # the Python reference (its kalman_update too)
    calls = []
    orig = predictor_c.KALMAN_UPDATE

    def counted(*args):
        calls.append(1)
        return orig(*args)
    predictor_c.KALMAN_UPDATE = counted
    try:
        ra, fa = _fix_run(a, 3)
    finally:
        predictor_c.KALMAN_UPDATE = orig
    rb, fb = _fix_run(b, 3)
    assert fa == fb and len(fa) > 80
    assert ra == rb
    assert len(calls) >= 80            # the compiled update made the accepted fixes


def test_a_fixs_malformed_field_is_still_named():
    lvl = ExecutionLevel(load_params())
    lvl.on_sensors({"t": 0.1, "psi": 0.0, "r": 0.0, "depth": 0.0})
    base = {"t": 0.1, "mode": "hold", "X_com": 0.0, "Y_com": 0.0, "psi_com": 0.0,
            "depth_com": 0.4, "fix": True, "fix_t": 0.1, "fix_X": 0.0, "fix_Y": 0.0,
            "fix_var": 1e-3}
    for key, bad, field in (("fix_t", None, "fix_t"), ("fix_X", "1.0", "fix_X"),
                            ("fix_Y", math.nan, "fix_Y"), ("fix_var", True, "fix_var"),
                            ("fix_var", -1.0, "fix_var")):
        msg = dict(base, **{key: bad})
        with pytest.raises(ExecutionInputError) as exc:
            lvl.on_nav(msg)
        assert exc.value.field == field
    msg = dict(base)
    del msg["fix_X"]
    with pytest.raises(ExecutionInputError) as exc:
        lvl.on_nav(msg)
    assert exc.value.field == "fix_X"
    # an int is taken as its float, as before
    lvl.on_nav(dict(base, fix_t=0, fix_X=0, fix_Y=0))
    assert lvl.predictor.fixes == 1


# -- the innovations' zero-mean test (execution/_predictor.c noise_limited) --

from execution import innovation_test  # noqa: E402

NL = predictor_c.NOISE_LIMITED


def test_the_compiled_noise_test_is_in_use():
    assert NL is not None


def test_random_noise_tests_give_the_python_result():
    rng = random.Random(23)
    n_true = n_false = 0
    for _ in range(20000):
        n = rng.randint(2, 12)
        k = rng.randint(max(0, n - 2), n + 4)
        bias = rng.choice([0.0, 0.0, 0.5, 2.0])
        innov = tuple((rng.gauss(bias, 1.0), rng.gauss(0.0, 1.0)) for _ in range(k))
        if rng.random() < 0.05 and k:            # equal samples: s = 0
            innov = ((1.0, 0.0),) * k if rng.random() < 0.5 else ((0.0, 0.0),) * k
        alpha = rng.choice([0.01, 0.05, 0.2])
        thr = innovation_test.t_threshold(n, alpha)
        want = innovation_test.noise_limited(innov, n, alpha, thr)
        got = NL(innov, n, thr)
        assert got is want, (innov, n, thr)
        n_true += want
        n_false += not want
    assert n_true > 3000 and n_false > 3000


def test_where_python_must_run_the_compiled_noise_test_declines():
    inn = ((0.1, 0.2), (0.3, -0.1), (-0.2, 0.0))
    assert NL(list(inn), 3, 2.0) is None                 # not a tuple
    assert NL(((0.1, 0.2), (1, 0.0), (0.0, 0.0)), 3, 2.0) is None     # an int
    assert NL(((0.1, 0.2), [0.3, 0.0], (0.0, 0.0)), 3, 2.0) is None   # a list
    assert NL(inn, 3.0, 2.0) is None and NL(inn, 1, 2.0) is None and NL(inn, 3, 2) is None
    assert NL(((1e300, 0.0), (-1e300, 0.0)), 2, 2.0) is None          # the square overflows
    with pytest.raises(OverflowError):
        innovation_test.noise_limited(((1e300, 0.0), (-1e300, 0.0)), 2, 0.05, 2.0)
    assert NL(inn, 4, 2.0) is False                      # too few: False, as the Python
    with pytest.raises(TypeError):
        NL(inn, 3)
