"""The compiled predictor interval (execution/_predictor.c, execution/predictor_c.py)
against the Python reference it replaces (execution.predictor.advance and
propagate_cov inside Predictor._adv): the same bits on random and hand-built
intervals and over whole random runs with delayed fixes, and the Python
reference where the Python code raises or a number is not finite."""

from __future__ import annotations

import dataclasses
import math
import os
import random
import struct
import subprocess
import sys

import pytest

from execution import predictor_c
from execution.params import load_params
from execution.predictor import _SHAFT_STEP_MAX, Predictor

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DEFAULT = load_params()
#: the parameter sets whose compiled path differs: the default (lag on,
#: kalman), the paper's (lag off, reset), lag off with a kalman filter,
#: the variance mode (its model variance rate), more substeps, no thrust term
VARIANTS = {
    "default": DEFAULT,
    "paper": dataclasses.replace(DEFAULT, lag_compensation=False, fix_mode="reset"),
    "nolag_kalman": dataclasses.replace(DEFAULT, lag_compensation=False),
    "variance": dataclasses.replace(DEFAULT, fix_mode="variance", model_var_initial_m2=0.01),
    "substeps3": dataclasses.replace(DEFAULT, predictor_substeps=3, kf_thrust_accel_s=0.0),
}


def bits(x):
    """Everything in a (nested) state tuple as exact bits (-0.0 and 0.0
    differ; a bool stays a bool, None stays None)."""
    out = []
    for v in x:
        if isinstance(v, tuple):
            out.append(bits(v))
        elif isinstance(v, float):
            out.append(struct.pack("<d", v))
        else:
            out.append((type(v).__name__, v))
    return tuple(out)


def pair(params):
    """(compiled, python): two predictors on the same parameters."""
    a, b = Predictor(params), Predictor(params)
    assert a._cint is not None, "the compiled predictor is not in use"
    b._cint = None
    return a, b


def test_the_compiled_library_is_built_and_used():
    """``make setup`` (which ``make test`` runs) builds it, and a predictor
    uses it unless told not to."""
    assert predictor_c.LOAD_ERROR is None and predictor_c.COMPILED
    assert Predictor(DEFAULT)._cint is not None


def _rand(rng, scale):
    return rng.choice([0.0, -0.0, rng.uniform(-scale, scale), rng.uniform(-1e-9, 1e-9)])


def random_interval(rng):
    """A state tuple, a record and an interval as Predictor._adv takes them."""
    C = [rng.uniform(-1e-3, 1e-3) for _ in range(16)]
    for i in (0, 5, 10, 15):
        C[i] = rng.choice([rng.uniform(0.0, 10.0), 1e-6, 0.0])
    state = (_rand(rng, 3.0), _rand(rng, 3.0), _rand(rng, 0.5), _rand(rng, 0.5),
             rng.choice([math.inf, rng.uniform(0.0, 1.0)]),
             _rand(rng, 0.05), _rand(rng, 0.05), rng.uniform(-5.0, 5.0), rng.random() < 0.5,
             _rand(rng, 24.0), _rand(rng, 24.0), _rand(rng, 24.0), _rand(rng, 24.0),
             tuple(C), _rand(rng, 0.3), _rand(rng, 0.3), 0.0, 0.0, None)
    t0 = rng.uniform(0.0, 200.0)
    span = rng.choice([0.1, 0.1, rng.uniform(0.0, 0.1), 0.0, -0.05, rng.uniform(0.1, 2.0)])
    ta = t0 - rng.choice([0.0, 0.0, rng.uniform(0.0, 0.1)])
    rec = [0.0] * 29
    rec[0] = ta                                   # _T
    for i in range(20, 24):                       # _W1.._W4: V|V|
        rec[i] = rng.choice([0.0, -0.0, rng.uniform(-576.0, 576.0)])
    rec[24] = rng.uniform(-10.0, 10.0)            # _PSI (unwrapped)
    rec[25] = rng.uniform(-0.3, 0.3)              # _R
    rec[26], rec[27], rec[28] = (rng.random() < 0.5 for _ in range(3))  # quiet, drift, station
    kpsi = rng.choice([0.0, rng.uniform(-0.5, 0.5), rng.uniform(-30.0, 30.0)])
    return state, rec, t0, t0 + span, kpsi


@pytest.mark.parametrize("variant", sorted(VARIANTS))
def test_an_interval_is_bit_identical_to_the_python_one(variant):
    """Predictor._adv, compiled and Python, on 4000 random intervals per
    parameter set: zeros of both signs, tiny and large values, an infinite
    model variance, empty and negative intervals, fast headings and shafts
    that need more RK4 steps."""
    a, b = pair(VARIANTS[variant])
    rng = random.Random(sum(map(ord, variant)))
    for _ in range(4000):
        state, rec, t0, t1, kpsi = random_interval(rng)
        assert bits(a._adv(state, rec, t0, t1, kpsi)) == bits(b._adv(state, rec, t0, t1, kpsi))


def test_hand_built_intervals_are_bit_identical():
    """The vehicle at rest, a full-power start with the shafts at zero (the
    largest step count), a reversal, and a long interval."""
    a, b = pair(DEFAULT)
    C = (100.0, 0.0, 0.0, 0.0, 0.0, 100.0, 0.0, 0.0, 0.0, 0.0, 1e-4, 0.0, 0.0, 0.0, 0.0, 1e-4)
    rest = (0.0, 0.0, 0.0, 0.0, math.inf, 0.0, 0.0, -math.inf, False, 0.0, 0.0, 0.0, 0.0, C,
            0.0, 0.0, 0.0, 0.0, None)
    cases = []
    for w, om, uv in (((0.0,) * 4, (0.0,) * 4, (0.0, 0.0)),
                      ((576.0, 576.0, -576.0, 576.0), (0.0,) * 4, (0.0, 0.0)),
                      ((-576.0, -576.0, 0.0, 0.0), (24.0, 24.0, 0.0, 0.0), (0.4, 0.0)),
                      ((100.0, 90.0, 5.0, -5.0), (10.0, 9.5, 2.2, -2.2), (0.2, -0.01))):
        st = (0.5, -1.0, *uv, *rest[4:9], *om, *rest[13:])
        rec = [0.0] * 29
        rec[20:24] = w
        rec[24] = 1.0
        for span in (0.1, 1.0):
            cases.append((st, rec, 3.0, 3.0 + span, 0.05))
    for st, rec, t0, t1, kpsi in cases:
        ra, rb = a._adv(st, rec, t0, t1, kpsi), b._adv(st, rec, t0, t1, kpsi)
        assert bits(ra) == bits(rb)
    # the full-power start needs more than one RK4 step (the shaft limit)
    lag = a._lag
    rate = 2.0 * lag[0] * math.sqrt(576.0)
    assert math.ceil(1.0 * rate / _SHAFT_STEP_MAX) > 1


@pytest.mark.parametrize("variant", ["default", "paper"])
def test_whole_runs_are_bit_identical(variant):
    """Two predictors, compiled and Python, fed the same random run: ticks
    with random controls and flags, fixes on time, delayed (replayed over
    the stored ticks), out of order and ahead of the last tick; every
    estimate, covariance, shaft state and fix record the same bits."""
    a, b = pair(VARIANTS[variant])
    rng = random.Random(5 if variant == "default" else 6)
    t, psi = 0.0, 0.3
    for k in range(1500):
        t += 0.1
        psi += rng.uniform(-0.05, 0.05)
        ra, rb = a.step(t, psi, 0.01), b.step(t, psi, 0.01)
        assert [sorted(r.items()) for r in ra] == [sorted(r.items()) for r in rb]
        ctrl = (rng.uniform(-500, 500), rng.uniform(-200, 200), rng.uniform(-200, 200))
        kw = dict(quiet=rng.random() < 0.3, drift=rng.random() < 0.3, station=rng.random() < 0.3,
                  screws=(ctrl[0], ctrl[0] * 0.9) if rng.random() < 0.5 else None)
        a.set_control(*ctrl, **kw)
        b.set_control(*ctrl, **kw)
        if k % 7 == 3:
            T = t - rng.choice([0.0, 0.05, 0.35, 1.23, 4.0]) + rng.choice([0.0, 0.0, 0.05])
            X, Y = a.estimate()[:2]
            fix = (T, X + rng.gauss(0.0, 0.05), Y + rng.gauss(0.0, 0.05), rng.choice([None, 0.0004]))
            fa, fb = a.add_fix(*fix), b.add_fix(*fix)
            assert (fa is None) == (fb is None)
            if fa is not None:
                assert sorted(fa.items()) == sorted(fb.items())
        assert bits(a._state()) == bits(b._state())
    assert a.fixes == b.fixes > 50 and a.current_updates == b.current_updates


def test_where_python_raises_the_compiled_path_does_too():
    """A non-finite heading rate: the compiled interval declines (None) and
    the Python reference raises as it always did."""
    a, b = pair(DEFAULT)
    state, rec, t0, t1, _ = random_interval(random.Random(3))
    t1 = t0 + 0.1
    with pytest.raises(ValueError):
        b._adv(state, rec, t0, t1, math.inf)
    with pytest.raises(ValueError):
        a._adv(state, rec, t0, t1, math.inf)
    C = state[13]
    assert a._cint.run(*state[:7], *state[9:13], C, *rec[20:24], t0, t1, rec[0], rec[24],
                       math.nan, 0.0, 0.0, False) is None


def test_a_non_finite_result_falls_back_to_the_python_reference():
    """A covariance that overflows: the compiled interval declines, and the
    predictor's result is the Python reference's (infinities and all)."""
    a, b = pair(DEFAULT)
    state, rec, t0, _, _ = random_interval(random.Random(4))
    # heading 0, held: C_pp' = A + 2 G B^T + ... with A, B near the largest double
    rec[0], rec[24], kpsi = t0, 0.0, 0.0
    C = (1.7e308,) * 16
    state = (*state[:13], C, *state[14:])
    out = a._cint.run(*state[:7], *state[9:13], C, *rec[20:24], t0, t0 + 0.1, rec[0], rec[24],
                      kpsi, 0.0, 0.0, False)
    assert out is None
    ra, rb = a._adv(state, rec, t0, t0 + 0.1, kpsi), b._adv(state, rec, t0, t0 + 0.1, kpsi)
    assert math.inf in ra[13] and bits(ra) == bits(rb)


def test_the_augmented_filter_stays_in_python():
    """kf_force_bias carries a 6 x 6 covariance: the compiled interval is not
    used for it, and the results are those of the Python code."""
    p = dataclasses.replace(DEFAULT, kf_force_bias=True)
    a, b = pair(p)
    rng = random.Random(8)
    t = 0.0
    for k in range(200):
        t += 0.1
        a.step(t, 0.1, 0.0)
        b.step(t, 0.1, 0.0)
        ctrl = (rng.uniform(-300, 300), 20.0, -20.0)
        a.set_control(*ctrl)
        b.set_control(*ctrl)
        if k % 10 == 5:
            a.add_fix(t - 0.3, 0.1, 0.2)
            b.add_fix(t - 0.3, 0.1, 0.2)
        assert bits(a._state()) == bits(b._state())


def test_interval_refuses_bad_constants():
    with pytest.raises(ValueError, match="substeps must be an int"):
        predictor_c.Interval(DEFAULT.vehicle, None, 0, 0.0, 1.0, 1.0, 1.0, 1.0, 0.0, 0.5)
    with pytest.raises(ValueError, match="substeps must be an int"):
        predictor_c.Interval(DEFAULT.vehicle, None, True, 0.0, 1.0, 1.0, 1.0, 1.0, 0.0, 0.5)
    with pytest.raises(ValueError, match="lag must be 4 coefficients"):
        predictor_c.Interval(DEFAULT.vehicle, (1.0, 2.0), 1, 0.0, 1.0, 1.0, 1.0, 1.0, 0.0, 0.5)


def _child(code, **env):
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                          cwd=ROOT, env=dict(os.environ, PYTHONPATH=ROOT, **env))


@pytest.mark.process
def test_the_environment_switch_selects_the_python_reference():
    code = ("from execution import predictor_c; from execution.params import load_params;"
            "from execution.predictor import Predictor;"
            "print(predictor_c.COMPILED, Predictor(load_params())._cint is None)")
    off = _child(code, PHOENIX_EXEC_COMPILED="0")
    on = _child(code)
    assert off.returncode == 0 and off.stdout.split() == ["False", "True"], off.stderr
    assert on.returncode == 0 and on.stdout.split() == ["True", "False"], on.stderr


@pytest.mark.process
def test_a_missing_or_stale_library_is_not_used(tmp_path, monkeypatch):
    """No library: not used, and the reason names the file and ``make lib``;
    a library of another layout (an old build): likewise."""
    monkeypatch.setattr(predictor_c, "LIBRARY", str(tmp_path / "none.so"))
    fn, why = predictor_c._load()
    assert fn is None and "none.so is not built (make lib)" in why
    src = tmp_path / "old.c"
    src.write_text("int phoenix_predictor_layout(int w) { return 7; }\n"
                   "int phoenix_predictor_adv(const double *k, const double *i, double *o)"
                   " { return 0; }\n")
    lib = tmp_path / "old.so"
    subprocess.run(["cc", "-shared", "-fPIC", "-o", str(lib), str(src)], check=True, timeout=120)
    monkeypatch.setattr(predictor_c, "LIBRARY", str(lib))
    fn, why = predictor_c._load()
    assert fn is None and "layout (7, 7, 7)" in why and "rebuild it (make lib)" in why


def test_the_bench_names_the_compiled_paths_in_use():
    """``make bench`` records which compiled helpers it ran with (its key
    ``compiled``): the predictor is named exactly when it is in use."""
    from bridge import wire
    from engine import fused
    from execution import law
    from sim import world
    from tactical import compiled as tact
    from tools.bench import compiled_paths
    names = compiled_paths().split(",")
    assert ("predictor" in names) == predictor_c.COMPILED
    assert ("law" in names) == law.COMPILED
    assert ("world" in names) == world.COMPILED
    assert ("tact" in names) == tact.COMPILED
    assert ("wire" in names) == wire.COMPILED
    assert ("fit" in names) == tact.FIT_COMPILED
    assert ("fused" in names) == fused.COMPILED
    from bridge import oneway
    assert ("oneway" in names) == (oneway.receive is not None)
    assert ("frames" in names) == bool(oneway.FRAMES)
    from engine import held
    assert ("held" in names) == held.COMPILED
