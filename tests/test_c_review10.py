"""Review findings in session 10's compiled code (engine/_fused.c,
bridge/_schemacheck.c, and the compiled twins merged later): each test
fails on the code before its fix (docs/PERFORMANCE.md 16.review). A state
the Python code takes (a navigator's nav of another mapping type, an
on_estimate that gives something else than a pair) must give the Python
reference's outcome, or a clear error: never a crash, never a hang."""

from __future__ import annotations

import collections
import os
import subprocess
import sys
import textwrap

import pytest

from engine import fused
from tactical.navigator import TacticalNavigator
from tests.test_engine_fused import _both, recorder  # noqa: F401  (the fixture)

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

needs_fused = pytest.mark.skipif(not fused.COMPILED, reason=f"engine/_fused.so not built ({fused.COMPILED_REASON})")


def _child(code: str, **env) -> subprocess.CompletedProcess:
    """Run code in a fresh interpreter (a crash there is a failed test here)."""
    return subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True,
                          timeout=300, cwd=ROOT, env=dict(os.environ, PYTHONPATH=ROOT, PHOENIX_ROOT=ROOT, **env))


@needs_fused
@pytest.mark.process
def test_a_tick_not_initialised_raises_instead_of_crashing():
    """Tick.__new__ alone, or a Tick whose __init__ failed half-way, left its
    references NULL and a call dereferenced them (SIGSEGV)."""
    r = _child("""
        from engine import _fused
        t = _fused.Tick.__new__(_fused.Tick)
        try:
            t()
        except TypeError as exc:
            print("raised", exc)
        try:
            _fused.Tick({"ss": 1})          # refs lacks the rest: __init__ fails
        except KeyError as exc:
            print("init refused", exc)
        t2 = _fused.Tick.__new__(_fused.Tick)
        try:
            t2.__init__({"ss": 1})
        except KeyError:
            pass
        try:
            t2()
        except TypeError as exc:
            print("raised again", exc)
    """)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "raised engine._fused.Tick: not initialised" in r.stdout
    assert "init refused" in r.stdout and "raised again" in r.stdout


@needs_fused
def test_a_nav_of_another_mapping_type_with_a_fix_gives_the_python_run(tmp_path, recorder, monkeypatch):
    """The tactical service sends a fix's nav as ``request("nav", **nav_req)``:
    any mapping. The compiled tick handed a non-dict to PyObject_Call as its
    keywords (undefined behaviour: a crash or garbage keywords)."""
    orig = TacticalNavigator.__dict__["on_sonar"]
    fixes = [0]

    def on_sonar(self, msg):
        nav = orig(self, msg)
        fixes[0] += bool(nav["fix"])
        return collections.UserDict(nav)
    monkeypatch.setattr(TacticalNavigator, "on_sonar", on_sonar)
    py, c = _both(tmp_path, recorder, 700)
    assert fixes[0] > 10, "no fix: the case tests nothing"
    assert py[2] is None and c[3][0] == 700


class _NotAMapping:
    """Items by key, no keys(): ``**`` of it is the interpreter's TypeError."""

    def __init__(self, d):
        self.d = d

    def __getitem__(self, k):
        return self.d[k]

    def __setitem__(self, k, v):
        self.d[k] = v

    def __repr__(self):
        return repr(self.d)


@needs_fused
def test_a_fix_nav_that_is_no_mapping_gets_the_python_refusal(tmp_path, recorder, monkeypatch):
    orig = TacticalNavigator.__dict__["on_sonar"]

    def on_sonar(self, msg):
        nav = orig(self, msg)
        return _NotAMapping(nav) if nav["fix"] else nav
    monkeypatch.setattr(TacticalNavigator, "on_sonar", on_sonar)
    py, c = _both(tmp_path, recorder, 700)
    assert py[2][0] == "refused" and "argument after ** must be a mapping, not _NotAMapping" in py[2][1]


@needs_fused
@pytest.mark.parametrize("kind", ["not_iterable", "three_items", "one_item"])
def test_an_estimate_answer_that_is_no_pair_gets_the_python_error(tmp_path, recorder, monkeypatch, kind):
    """``head, events = self.nav.on_estimate(est)``: the compiled tick made a
    tuple of the whole answer (every item drawn: an endless iterator never
    returned) and named a non-iterable in other words than the interpreter."""
    orig = TacticalNavigator.__dict__["on_estimate"]
    draws: list = []

    def items(head, events):
        draws.append(0)
        for x in ((head, events, None, None, None, None, None) if kind == "three_items" else (head,)):
            draws[-1] += 1
            yield x

    def on_estimate(self, est):
        head, events = orig(self, est)
        if est["t"] < 8.0:
            return head, events
        return 42 if kind == "not_iterable" else items(head, events)
    monkeypatch.setattr(TacticalNavigator, "on_estimate", on_estimate)
    py, c = _both(tmp_path, recorder, 200)
    want = {"not_iterable": "cannot unpack non-iterable int object",
            "three_items": "too many values to unpack (expected 2)",
            "one_item": "not enough values to unpack (expected 2, got 1)"}[kind]
    assert py[2][:2] == ("refused", f"sonar refused: {want}")
    assert draws == ([] if kind == "not_iterable" else [3, 3] if kind == "three_items" else [1, 1])


@needs_fused
@pytest.mark.process
def test_a_handed_nav_whose_key_lookup_changes_the_list_does_not_crash():
    """The handed navs (SimService._handed) were walked by index up to the
    length read before the loop, while each nav's lookups could run a key's
    __eq__ that empties the list: a read past its end (SIGSEGV)."""
    r = _child("import tempfile\n" + _ENGINE_CHILD)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "stepped" in r.stdout


#: a child's engine held on the first pose, 50 ticks in, with two handed
#: navs, the first of which has a key whose __eq__ empties the list
_ENGINE_CHILD = '''
from bridge.inproc import Received
from engine import bench
from engine.inproc import Engine
from sim.scenario import load_scenario
from sim.world import World

run_dir = tempfile.mkdtemp()
eng = Engine(World(load_scenario("paper_tank", {"run.max_sim_time_s": 1e6}), 1), run_dir)
assert eng.sim.fused is not None
eng.sim.on_start({"mode": "lockstep", "warp": 1.0, "max_sim_time_s": 1e6}, None)
ack = bench._Acknowledger(eng)
ack.send(bench.HOLD)
for k in range(50):
    eng.sim.svc.poll(0)
    eng.sim.step()
    if eng.sim._handed:
        nav = dict(eng.sim._handed[0].msg)
        break

class Evil:
    def __hash__(self):
        return hash("type")
    def __eq__(self, other):
        eng.sim._handed.clear()
        return False

bad = dict(nav)
del bad["type"]
bad[Evil()] = 0
bad["type"] = "nav"
eng.sim._handed = [Received(bad), Received(dict(nav))]
try:
    eng.sim.svc.poll(0)
    eng.sim.step()
except Exception as exc:
    print("raised", type(exc).__name__, exc)
print("stepped")
eng.close()
'''


@pytest.mark.process
def test_the_fit_twins_are_not_used_where_math_hypot_is_another_algorithm():
    """common/_pymath.h is CPython 3.11's math.hypot; 3.12 and 3.13 answer
    otherwise for subnormal arguments (966 of 200 000 such cases differ,
    docs/PERFORMANCE.md 16.review), so tactical/_fit.c would not give the
    Python references' bits there: it is used only before 3.12."""
    code = ("import sys; sys.version_info = (3, 12, 1, 'final', 0)\n"
            "from tactical import compiled\n"
            "print(compiled.FIT_COMPILED, compiled.fit is None, compiled.cruise_speed is None)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, cwd=ROOT,
                       env=dict(os.environ, PYTHONPATH=ROOT, PHOENIX_ROOT=ROOT))
    assert r.returncode == 0, r.stderr[-2000:]
    assert r.stdout.split() == ["False", "True", "True"]
    from tactical import _fit  # noqa: F401  (built here: the guard, not a missing module, decides)


def _noise_compiled():
    from execution import predictor_c
    return predictor_c.NOISE_LIMITED


@pytest.mark.skipif(_noise_compiled() is None, reason="execution/_predictor.c's noise_limited not built or not used")
def test_the_compiled_noise_test_declines_where_the_variance_underflows():
    """t_statistic: ss > 0 but ss / (n - 1) / n rounds to 0 for innovations
    near 1e-162, and the Python reference's m / sqrt(0.0) raises
    ZeroDivisionError; the compiled test answered False (240 of 200 000
    random cases at such scales). It must decline (None: the Python runs)."""
    import random
    from execution import innovation_test
    fast = _noise_compiled()
    innov = ((0.0, 0.1), (0.0, -0.1), (3e-162, 0.05))
    with pytest.raises(ZeroDivisionError):
        innovation_test.noise_limited(innov, 3, 0.01, 5.0)
    assert fast(innov, 3, 5.0) is None
    rng = random.Random(1916)
    answered = 0
    for _ in range(20000):
        scale = 10.0 ** rng.uniform(-170, 2)
        n = rng.randrange(2, 8)
        inn = tuple((rng.choice([0.0, rng.uniform(-scale, scale)]), rng.uniform(-scale, scale))
                    for _ in range(rng.randrange(0, 10)))
        thr = rng.uniform(0.0, 6.0)
        got = fast(inn, n, thr)
        try:
            want = innovation_test.noise_limited(inn, n, 0.01, thr)
        except (ZeroDivisionError, OverflowError):
            assert got is None, (inn, n, thr)
            continue
        if got is not None:
            answered += 1
            assert got is want, (inn, n, thr)
    assert answered > 15000
