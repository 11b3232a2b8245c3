"""The nav-frame mean test of the current latch
(``kf_current_auto_mean_alpha``, execution/predictor.py ``CurrentLatch``).

Checked against: hand-built innovation sequences whose switching fix is
counted by hand (a constant drift passes; large innovations of alternating
sign, whose NIS alone closes the latch, do not); the t test's own
false-alarm rate on zero-mean Gaussian innovations, which is the joint
level alpha by construction (Student's t, Sidak over two independent
axes); and bad values refused by name.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from execution.params import ParamsError, load_params
from execution.predictor import CurrentLatch, Predictor


def feed(L, zs):
    """Feed normalised innovations (NIS = z_X^2 + z_Y^2, uncorrelated axes);
    return the 1-based fix at which the latch closed, or None."""
    for k, z in enumerate(zs, 1):
        if L.update(z[0] ** 2 + z[1] ** 2, z):
            return k
    return None


def test_constant_drift_passes():
    """z = (2 +- 0.1, 0): NIS about 4 > 3; the X mean is 2 with spread 0.1,
    |t| far above any threshold. Both windows are full at fix 4 (run 1), so
    the latch closes at fix 5 (run 2)."""
    zs = [(2.0 + 0.1 * (-1) ** k, 0.0) for k in range(40)]
    L = CurrentLatch(4, 3.0, 2, mean_alpha=0.01, mean_fixes=4)
    assert feed(L, zs) == 5
    assert L.fixes_to_on == 5
    # latched: zero innovations afterwards do not open it
    assert all(L.update(0.0, (0.0, 0.0)) for _ in range(20))


def test_alternating_large_innovations_do_not_pass():
    """z = (+-3, +-0.2) alternating: NIS about 9, far above 3, so the NIS
    alone closes at fix 5; their mean is near zero (an even window's mean
    is exactly 0), so with the mean test the latch stays open."""
    zs = [((-1) ** k * 3.0, (-1) ** (k // 2) * 0.2) for k in range(400)]
    assert feed(CurrentLatch(4, 3.0, 2), zs) == 5
    L = CurrentLatch(4, 3.0, 2, mean_alpha=0.01, mean_fixes=4)
    assert feed(L, zs) is None and not L.on


def test_mean_test_false_alarm_rate_is_alpha():
    """Zero-mean unit Gaussian innovations, a fresh latch per block of n
    fixes with a NIS threshold that every block passes: the latch closes at
    the block's last fix exactly when the t test rejects, which it does
    with probability alpha (within 4 sigma of the binomial spread)."""
    alpha, n, blocks = 0.05, 6, 20_000
    rng = np.random.default_rng(20261216)
    z = rng.standard_normal((blocks, n, 2))
    on = 0
    for b in range(blocks):
        L = CurrentLatch(1, 1e-12, 1, mean_alpha=alpha, mean_fixes=n)
        k = feed(L, [(float(x), float(y)) for x, y in z[b]])
        assert k in (None, n)
        on += k == n
    sd = math.sqrt(blocks * alpha * (1 - alpha))
    assert abs(on - blocks * alpha) < 4 * sd, on


def test_innovation_required_with_the_mean_test():
    L = CurrentLatch(2, 3.0, 1, mean_alpha=0.01, mean_fixes=3)
    with pytest.raises(ValueError, match="innov"):
        L.update(5.0)


def test_defaults_and_predictor_wiring():
    p = load_params()
    assert p.kf_current_auto_mean_fixes == 6
    assert p.kf_current_auto_mean_alpha == DEFAULT_ALPHA
    p = load_params(overrides={"execution": {"kf_current_auto_mean_alpha": 0.02,
                                             "kf_current_auto_mean_fixes": 5}})
    L = Predictor(p)._latch
    assert L is not None and L._alpha == 0.02 and L._innov.maxlen == 5


#: the documented default of kf_current_auto_mean_alpha (docs/ESTIMATION.md)
DEFAULT_ALPHA = 0.01


@pytest.mark.parametrize("key,val", [("kf_current_auto_mean_alpha", -0.01),
                                     ("kf_current_auto_mean_alpha", 1.0),
                                     ("kf_current_auto_mean_alpha", math.nan),
                                     ("kf_current_auto_mean_alpha", "0.01"),
                                     ("kf_current_auto_mean_alpha", True),
                                     ("kf_current_auto_mean_fixes", 1),
                                     ("kf_current_auto_mean_fixes", 2.5),
                                     ("kf_current_auto_mean_fixes", True)])
def test_bad_values_refused_by_name(key, val):
    with pytest.raises(ParamsError, match=key):
        load_params(overrides={"execution": {key: val}})


def test_false_alarm_rate_of_the_defaults():
    """Independent unit Gaussian innovations (a consistent filter), the
    latch re-armed after each alarm: the alarms per fix of the defaults
    (window 4, 3.0, 2 in a row, mean test 0.01 over 6) match the rate
    measured by a separate 3e5-fix Monte Carlo (2.7e-4, docs/ESTIMATION.md)
    within 4 sigma."""
    p = load_params()
    rng = np.random.default_rng(11216)
    n = 200_000
    z = rng.standard_normal((n, 2))

    def mk():
        return CurrentLatch(p.kf_current_auto_fixes, p.kf_current_auto_nis,
                            p.kf_current_auto_count, p.kf_current_auto_mean_alpha,
                            p.kf_current_auto_mean_fixes)
    L, alarms = mk(), 0
    for x, y in z:
        if L.update(float(x * x + y * y), (float(x), float(y))):
            alarms += 1
            L = mk()
    expected = 2.7e-4 * n
    assert abs(alarms - expected) < 4.0 * math.sqrt(expected), alarms
