"""Current models: constant mean, exact Gauss-Markov discretisation statistics."""

import math

import numpy as np
import pytest

from sim import World, load_scenario
from sim.current import CurrentModel, gauss_markov_step


def test_gauss_markov_step_is_the_exact_discretisation():
    # x_{k+1} = e^{-dt/tau} x_k + sigma sqrt(1 - e^{-2 dt/tau}) w_k
    x = gauss_markov_step(0.5, 0.1, 2.0, 0.3, 1.2)
    phi = math.exp(-0.05)
    assert x == pytest.approx(phi * 0.5 + 0.3 * math.sqrt(1 - phi * phi) * 1.2, rel=1e-15)
    assert gauss_markov_step(0.5, 0.1, 2.0, 0.3, 0.0) == pytest.approx(0.5 * phi)


def test_gauss_markov_stationary_variance_and_correlation():
    sc = load_scenario("gm_current", {"current.tau_s": 1.0, "current.sigma_m_s": 0.02})
    cm = CurrentModel(sc.current, 0.1, np.random.default_rng(4))
    mean_x = -sc.current.speed_m_s
    xs = []
    for _ in range(40000):
        xs.append(cm.value[0] - mean_x)
        cm.advance()
    a = np.array(xs)
    # stationary std sigma; lag-1 autocorrelation e^{-dt/tau}
    assert a.std() == pytest.approx(0.02, rel=0.05)
    assert abs(a.mean()) < 0.004
    rho = np.corrcoef(a[:-1], a[1:])[0, 1]
    assert rho == pytest.approx(math.exp(-0.1), abs=0.01)


def test_gm_current_world_is_reproducible_and_body_components_rotate():
    sc = load_scenario("gm_current", {"start.psi_rad": 0.7})
    w1, w2 = World(sc, 9), World(sc, 9)
    for _ in range(50):
        w1.step((0, 0, 0, 0, 0))
        w2.step((0, 0, 0, 0, 0))
    t1 = w1.truth()
    assert t1 == w2.truth()
    # |(u_c, v_c)| is the nav current's speed whatever the heading (a rotation, eq 5)
    cX, cY = w1._current.value
    assert math.hypot(t1["u_c"], t1["v_c"]) == pytest.approx(math.hypot(cX, cY), rel=1e-12)
    assert t1["u_c"] == pytest.approx(math.cos(0.7) * cX + math.sin(0.7) * cY, rel=1e-12)


def test_zero_current_model():
    sc = load_scenario("paper_tank")
    cm = CurrentModel(sc.current, 0.1, np.random.default_rng(0))
    cm.advance()
    assert cm.value == (0.0, 0.0)
