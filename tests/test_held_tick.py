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
