"""The held (fix and event) ticks' own paths against their Python references.

- `run.runlog.CsvLog` with the compiled row formatter (``line_mapped``, the
  in-process engine's fixes.csv) writes the bytes of its Python lines, on
  random rows of every kind of cell, non-finite floats included (which the
  Python lines write as orjson does, ``null``), and refuses a row missing a
  column with the same KeyError.
- The in-process five_pose played back from its directives writes the same
  fixes.csv with the compiled formatter and without (``PHOENIX_CSV_COMPILED=0``
  in a child process), and the md5 the project's logs have had since session 8.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import random
import struct
import subprocess
import sys

import pytest

from run.runlog import CsvLog
from sim import csvrow

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DIRECTIVES = os.path.join(ROOT, "tests", "data", "five_pose_seed1_directives.json")
#: fixes.csv of five_pose seed 1 paper_tank (the md5 every engine gives)
FIXES_MD5 = "092f6c48"

needs_compiled = pytest.mark.skipif(not csvrow.COMPILED, reason="sim/_csvrow.so not built (make setup)")


class Sub(float):
    def __repr__(self):
        return "sub!"


def _cell(rnd: random.Random):
    k = rnd.randrange(12)
    if k < 5:                                   # every bit pattern, the logs' magnitudes
        return struct.unpack("<d", struct.pack("<Q", rnd.getrandbits(64)))[0]
    if k < 8:
        return rnd.uniform(-10.0, 10.0) * 10.0 ** rnd.randint(-9, 18)
    return rnd.choice([0.0, -0.0, 1e-05, 9.99999e-5, 0.0001, 1e16, 5e-324, math.inf, -math.inf, math.nan,
                       True, False, 0, -17, 10 ** 20, "", "hold", "a,b", 'q"x', "line\nbreak", "nan",
                       None, Sub(2.5)])


@needs_compiled
def test_csvlog_compiled_rows_are_the_python_lines_bytes(tmp_path):
    rnd = random.Random(20261216)
    cols = [f"c{i}" for i in range(16)]
    rows = [dict(zip(cols, (_cell(rnd) for _ in cols))) for _ in range(3000)]
    # fix-like rows: finite floats and one bool, the formatter's usual case
    rows += [dict(zip(cols, [rnd.uniform(-3, 3) * 10.0 ** rnd.randint(-7, 2) for _ in range(13)]
                      + [rnd.random() < 0.5, rnd.random(), -1.0])) for _ in range(3000)]
    ref = CsvLog(str(tmp_path / "ref.csv"), cols)
    mine = CsvLog(str(tmp_path / "mine.csv"), cols, line_mapped=csvrow.csv_line_mapped)
    for r in rows:
        ref.write(r)
        mine.write(r)
    ref.close()
    mine.close()
    data = (tmp_path / "mine.csv").read_bytes()
    assert data == (tmp_path / "ref.csv").read_bytes()
    assert b"null" in data and b"sub!" in data      # the cases the test means to cover came


@needs_compiled
def test_csvlog_compiled_row_missing_a_column_raises_the_same_and_writes_nothing(tmp_path):
    cols = ["a", "b", "c"]
    for line_mapped in (None, csvrow.csv_line_mapped):
        log = CsvLog(str(tmp_path / "x.csv"), cols, line_mapped=line_mapped)
        with pytest.raises(KeyError) as exc:
            log.write({"a": 1.0, "c": 2.0})
        assert exc.value.args == ("b",)
        log.write({"a": 1.0, "b": 2.0, "c": 3.0, "d": "extra"})
        log.close()
        assert (tmp_path / "x.csv").read_text() == "a,b,c\n1.0,2.0,3.0\n"


def _played_fixes(run_dir: str, env: dict) -> str:
    code = ("import json, sys; from engine import scripted; "
            "print(json.dumps(scripted.run(sys.argv[1], sys.argv[2])))")
    out = subprocess.run([sys.executable, "-c", code, DIRECTIVES, run_dir], env=env, cwd=ROOT,
                         capture_output=True, text=True, timeout=600, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])["md5"]["fixes.csv"]


@pytest.mark.process
@needs_compiled
def test_five_pose_fixes_csv_the_same_with_and_without_the_compiled_rows(tmp_path):
    from engine.inproc import Engine
    from sim.scenario import load_scenario
    from sim.world import World
    os.makedirs(tmp_path / "built")
    eng = Engine(World(load_scenario("paper_tank"), 1), str(tmp_path / "built"))
    try:                                # the in-process engine hands the formatter in
        assert eng.fixes._line_mapped is csvrow.csv_line_mapped
    finally:
        eng.close()
    env = dict(os.environ, PYTHONPATH=ROOT, PHOENIX_ROOT=ROOT)
    got = {}
    for name, extra in (("compiled", {}), ("python", {"PHOENIX_CSV_COMPILED": "0"})):
        got[name] = _played_fixes(str(tmp_path / name), dict(env, **extra))
    assert got["compiled"] == got["python"]
    assert got["compiled"].startswith(FIXES_MD5)
    with open(tmp_path / "compiled" / "fixes.csv", "rb") as fh:
        assert hashlib.md5(fh.read()).hexdigest() == got["compiled"]


# -- the nav request with a fix in one call (engine/_held.c) ----------------

needs_held = pytest.mark.skipif(not __import__("engine.held", fromlist=["COMPILED"]).COMPILED,
                                reason="engine/_held.so not built (make setup), or PHOENIX_HELD_COMPILED=0")


def _engine_at(run_dir: str, ticks: int, compiled: bool):
    """An in-process five_pose engine played back (engine.scripted's player)
    to ``ticks``, with the compiled nav request or the Python one."""
    from engine.inproc import Engine
    from engine.scripted import _Player
    from sim.scenario import load_scenario
    from sim.world import World
    with open(DIRECTIVES, encoding="utf-8") as fh:
        rec = json.load(fh)
    os.makedirs(run_dir, exist_ok=True)
    eng = Engine(World(load_scenario(rec["scenario"]), rec["seed"]), run_dir, heartbeat_s=1e9)
    client = eng.tactical.execution
    if compiled:
        assert type(vars(client)["request"]).__name__ == "FixNav", eng.fix_path
    else:
        del client.request                 # the class's: the Python reference
    player = _Player(eng, rec["directives"])
    eng.sim.on_start({"mode": "lockstep", "warp": 1.0, "max_sim_time_s": rec["max_sim_time_s"]}, None)
    player.send()
    while eng.sim.tick < ticks:
        eng.sim.svc.poll(0)
        eng.sim.step()
    return eng


def _outcome(eng, fields: dict, args=("nav",)):
    """What request(*args, **fields) gives on ``eng`` and what it leaves."""
    client, ex = eng.tactical.execution, eng.execution
    try:
        got = ("reply", repr(client.request(*args, **fields)))
    except BaseException as exc:       # noqa: BLE001 - the outcome compared
        got = ("raised", type(exc).__name__, str(exc))
    phase = eng.execution.handlers["nav"].__closure__
    return (got, ex.handled, ex.rejected, repr(client._seq), len(eng.group.queue),
            repr(eng.level.estimate()), repr([c.cell_contents for c in phase if isinstance(c.cell_contents, dict)]))


class _Boom(Exception):
    pass


@needs_held
def test_compiled_nav_request_gives_the_python_requests_replies_errors_and_counters(tmp_path):
    engines = {c: _engine_at(str(tmp_path / str(c)), 150, c) for c in (True, False)}
    try:
        t = engines[True].sim.world.t_s - 0.1          # the last sensors' t (tick 149)
        assert t == engines[False].sim.world.t_s - 0.1
        base = {"t": t, "mode": "hold", "X_com": -2.0, "Y_com": -2.0, "psi_com": 0.0, "depth_com": 0.4,
                "Xdot_com": 0.0, "Ydot_com": 0.0, "psidot_com": 0.0, "Xddot_com": 0.0, "Yddot_com": 0.0,
                "psiddot_com": 0.0, "fix": False, "fix_t": 0.0, "fix_X": 0.0, "fix_Y": 0.0, "fix_var": 0.0,
                "phase": "pose1"}
        fix = dict(base, fix=True, fix_t=t - 0.6, fix_X=-2.01, fix_Y=-1.99, fix_var=0.001)
        cases = [
            ("usual", base, None, True),
            ("a fix", fix, None, True),
            ("another fix", dict(fix, fix_t=t - 0.3, fix_X=-2.0), None, True),
            ("no phase key", {k: v for k, v in fix.items() if k != "phase"}, None, False),
            ("an int in a float field", dict(base, X_com=-2), None, False),
            ("a bad value", dict(fix, fix_X=None), None, False),
            ("NaN", dict(fix, fix_X=math.nan), None, False),
            ("an unknown mode", dict(base, mode="cruise"), None, False),
            ("a seq field", dict(base, seq=7), None, False),
            ("a timeout", dict(base, timeout_s=1.0), None, False),
            ("a negative variance (the level refuses)", dict(fix, fix_var=-1.0), None, True),
            ("the level fails", fix, "boom", True),
            ("the level's estimate is invalid", fix, "bad_estimate", True),
            ("the level's estimate has an int", fix, "int_estimate", True),
            ("the level's estimate is no dict", fix, "no_dict", True),
            ("after the sensors' t", dict(base, t=t + 0.01), None, False),
            ("usual again", base, None, True),
        ]
        for name, fields, patch, compiled in cases:
            got = {}
            for c, eng in engines.items():
                level = eng.level
                if patch == "boom":
                    level.on_nav = lambda msg, reply=True: (_ for _ in ()).throw(_Boom("no"))
                elif patch == "bad_estimate":
                    level.on_nav = lambda msg, reply=True, lv=level: dict(lv.estimate(), X_hat=math.nan)
                elif patch == "int_estimate":
                    level.on_nav = lambda msg, reply=True, lv=level: dict(lv.estimate(), X_hat=1)
                elif patch == "no_dict":
                    level.on_nav = lambda msg, reply=True: [("X_hat", 1.0)]
                before = vars(eng.tactical.execution)["request"].counts if c else None
                got[c] = _outcome(eng, fields)
                if c:
                    after = vars(eng.tactical.execution)["request"].counts
                    assert (after[0] - before[0], after[1] - before[1]) == ((1, 0) if compiled else (0, 1)), name
                vars(level).pop("on_nav", None)
            assert got[True] == got[False], name
        # the interpreter names the callable in a `**` of a non-mapping: the Python request's words
        class NotAMapping:
            pass
        msgs = []
        for eng in engines.values():
            with pytest.raises(TypeError) as exc:
                eng.tactical.execution.request("nav", **NotAMapping())
            msgs.append(str(exc.value))
        assert msgs[0] == msgs[1] == ("bridge.inproc.LocalClient.request() argument after ** must be a mapping, "
                                      "not NotAMapping")
        # a handler registered anew: the Python request, whatever it is
        for c, eng in engines.items():
            eng.execution.on("nav", lambda msg, pending: {"type": "estimate", **eng.level.estimate()})
        assert _outcome(engines[True], base)[0] == _outcome(engines[False], base)[0]
        assert vars(engines[True].tactical.execution)["request"].counts[1] >= 8
    finally:
        for eng in engines.values():
            eng.close()


@needs_held
def test_compiled_nav_request_lets_a_keyboard_interrupt_through(tmp_path):
    eng = _engine_at(str(tmp_path / "k"), 130, True)
    try:
        def stop(msg, reply=True):
            raise KeyboardInterrupt
        eng.level.on_nav = stop
        t = eng.sim.world.t_s - 0.1
        fields = {"t": t, "mode": "depth", "X_com": 0.0, "Y_com": 0.0, "psi_com": 0.0, "depth_com": 0.4,
                  "Xdot_com": 0.0, "Ydot_com": 0.0, "psidot_com": 0.0, "Xddot_com": 0.0, "Yddot_com": 0.0,
                  "psiddot_com": 0.0, "fix": False, "fix_t": 0.0, "fix_X": 0.0, "fix_Y": 0.0, "fix_var": 0.0,
                  "phase": "dive"}
        rejected = eng.execution.rejected
        with pytest.raises(KeyboardInterrupt):
            eng.tactical.execution.request("nav", **fields)
        assert eng.execution.rejected == rejected
    finally:
        eng.close()


@pytest.mark.process
@needs_held
def test_five_pose_the_same_with_the_compiled_nav_request_and_without(tmp_path):
    env = dict(os.environ, PYTHONPATH=ROOT, PHOENIX_ROOT=ROOT)
    code = ("import json, sys; from engine import scripted, held, inproc; got = {}; "
            "orig = inproc.Engine.__init__\n"
            "def init(self, *a, **k):\n"
            "    orig(self, *a, **k); got['req'] = vars(self.tactical.execution).get('request'); got['ex'] = self.execution\n"
            "inproc.Engine.__init__ = init\n"
            "r = scripted.run(sys.argv[1], sys.argv[2]); req = got['req']\n"
            "print(json.dumps([r, getattr(req, 'counts', None), got['ex'].handled, got['ex'].rejected]))")
    out = {}
    for name, extra in (("compiled", {}), ("python", {"PHOENIX_HELD_COMPILED": "0"})):
        res = subprocess.run([sys.executable, "-c", code, DIRECTIVES, str(tmp_path / name)],
                             env=dict(env, **extra), cwd=ROOT, capture_output=True, text=True, timeout=600,
                             check=True)
        out[name] = json.loads(res.stdout.strip().splitlines()[-1])
    assert out["compiled"][0] == out["python"][0] and out["compiled"][2:] == out["python"][2:]
    assert out["compiled"][0]["md5"]["fixes.csv"].startswith(FIXES_MD5)
    assert out["compiled"][1] == [41, 0] and out["python"][1] is None     # every fix's nav, compiled
