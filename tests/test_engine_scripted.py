"""engine.scripted: a five_pose played back from recorded directives makes the run's logs.

The playback is what the in-process engine's instruction counts are taken on
(docs/PERFORMANCE.md 15.engine), so it must make the very run: the same
logs, byte for byte, as the run whose directives were recorded. The
reference here is independent of the playback: a run of the in-process
engine with the real strategic level (SWI-Prolog), recorded by
`engine.scripted.record` in the same test.
"""

import hashlib
import json
import os
import shutil

import pytest

from engine import scripted

#: The directives of five_pose, paper_tank, seed 1, as recorded on 2026-12-16
#: (kept in the repository so that a count needs no SWI-Prolog).
RECORDED = os.path.join(os.path.dirname(__file__), "data", "five_pose_seed1_directives.json")


def _md5(path):
    with open(path, "rb") as fh:
        return hashlib.md5(fh.read()).hexdigest()


@pytest.mark.process
@pytest.mark.mission
@pytest.mark.skipif(shutil.which("swipl") is None, reason="needs SWI-Prolog for the reference run")
def test_playback_makes_the_recorded_runs_logs(tmp_path):
    # record a live run's directives, keeping its logs
    live = tmp_path / "live"
    path = tmp_path / "dirs.json"
    n = scripted.record(str(path), run_dir=str(live))
    assert n >= 10                               # five poses: dive, sweep, poses, surface, end
    res = scripted.run(str(path), str(tmp_path / "played"))
    for name in scripted.LOGS:
        assert res["md5"][name] == _md5(live / name), name
    with open(live / "telemetry.csv", encoding="utf-8") as fh:
        assert res["ticks"] == sum(1 for _ in fh) - 1


def test_committed_directives_play_a_whole_run(tmp_path):
    with open(RECORDED, encoding="utf-8") as fh:
        rec = json.load(fh)
    assert rec["seed"] == 1 and rec["scenario"] == "paper_tank"
    res = scripted.run(RECORDED, str(tmp_path / "a"))
    # the run ends on the mission's end (the last directive), not at the time cap
    assert rec["directives"][-1]["action"] == "end"
    assert 1000 < res["ticks"] < 3000
    # a window (the ticks counted under callgrind) changes nothing of the run
    res_w = scripted.run(RECORDED, str(tmp_path / "b"), window=(100, 300))
    assert res_w == res


def test_stopping_early_gives_the_runs_first_lines(tmp_path):
    full = scripted.run(RECORDED, str(tmp_path / "full"))
    part = scripted.run(RECORDED, str(tmp_path / "part"), ticks=400)
    assert part["ticks"] == 400 < full["ticks"]
    with open(tmp_path / "full" / "telemetry.csv", encoding="utf-8") as a, \
            open(tmp_path / "part" / "telemetry.csv", encoding="utf-8") as b:
        full_lines, part_lines = a.readlines(), b.readlines()
    assert len(part_lines) == 401 and full_lines[:401] == part_lines
