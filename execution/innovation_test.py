"""A test of whether the recent fix innovations look like sonar noise.

A hold limited by the sonar's scatter sees fix innovations (fix less the
predicted position) that are zero-mean; a hold limited by a disturbance the
model does not know (a current, a thrust error) sees innovations of
consistent sign, because the model drifts the same way between fixes. The
execution level uses :func:`noise_limited` to keep the station's gentler
slope (``ExecutionParams.station_lambda_per_s``) only while the hold looks
noise-limited (``ExecutionParams.station_lambda_test_fixes``).

The test is Student's one-sample t test of a zero mean, per axis, on the
last n normalised innovations e / sqrt(S) (S the innovation variance the
filter reported, C_pp + R). The t statistic uses the sample's own spread,
so a mis-scaled S does not change its false-alarm rate; normalising only
makes fixes of different reported variance comparable. The two axes are
tested at the Sidak level 1 - sqrt(1 - alpha) each, so that for independent
axes the chance that zero-mean noise fails is alpha.
"""
import math

# Student's t quantile: scipy.special's stdtrit is what scipy.stats.t.ppf
# computes (the same double), without the 0.4-0.5 s that importing
# scipy.stats adds to the start-up of every run's execution level
from scipy.special import stdtrit


def axis_level(alpha):
    """The per-axis false-alarm rate giving a joint rate alpha over two
    independent axes (Sidak), 1."""
    return 1.0 - math.sqrt(1.0 - alpha)


def t_threshold(n, alpha):
    """The two-sided threshold on |t| for n samples (n - 1 degrees of
    freedom) at the per-axis level of :func:`axis_level`, 1."""
    if not isinstance(n, int) or isinstance(n, bool) or n < 2:
        raise ValueError(f"n must be an int >= 2, got {n!r}")
    if not isinstance(alpha, (int, float)) or not 0.0 < alpha < 1.0:
        raise ValueError(f"alpha must be in (0, 1), got {alpha!r}")
    return float(stdtrit(n - 1, 1.0 - 0.5 * axis_level(alpha)))


def t_statistic(xs):
    """Student's t of a zero mean: mean / (s / sqrt(n)), s the sample
    standard deviation (n - 1); inf when every sample is equal and nonzero,
    0 when all are zero."""
    n = len(xs)
    m = sum(xs) / n
    ss = sum((x - m) ** 2 for x in xs)
    if ss <= 0.0:
        return 0.0 if m == 0.0 else math.inf
    return m / math.sqrt(ss / (n - 1) / n)


def noise_limited(innov, n, alpha, threshold=None):
    """True when the last n innovations pass the zero-mean test on both axes.

    Parameters
    ----------
    innov : sequence of (float, float)
        Normalised innovations (e_X / sqrt(S_XX), e_Y / sqrt(S_YY)), oldest
        first, 1.
    n : int
        Number of the most recent innovations tested (>= 2). Fewer than n
        available: False (not yet shown to be noise).
    alpha : float
        Joint false-alarm rate of zero-mean noise, 1.
    threshold : float, optional
        |t| threshold, precomputed by :func:`t_threshold` (n, alpha).

    Returns
    -------
    bool
    """
    if threshold is None:
        threshold = t_threshold(n, alpha)
    if len(innov) < n:
        return False
    last = innov[-n:]
    return (abs(t_statistic([e[0] for e in last])) <= threshold
            and abs(t_statistic([e[1] for e in last])) <= threshold)
