"""The view in a real browser (Debian's headless Chromium, tools/setup.sh): the
live page during a lockstep run and the replay page on the finished run. The
page records what it drew (``window.phoenixView``): the vehicle marker must
have moved and the phase text changed. A screenshot of each goes to the run
folder. Every wait is for a condition, with a timeout."""

from __future__ import annotations

import os
import queue
import subprocess
import sys
import threading

import pytest

from run.testing import ROOT, child_env
from test_view import _lines, _wait_line
from view.browser import Browser, find_chromium

pytestmark = pytest.mark.skipif(find_chromium() is None,
                                reason="chromium not installed (tools/setup.sh installs it)")

#: Wall s allowed for each condition (a loaded machine is slow, never stuck).
WAIT_S = 120


def _real_phases(rec):
    return [p for p in rec["phases"] if not p.startswith("(")]


@pytest.fixture(scope="module")
def live_run(tmp_path_factory):
    """A lockstep five_pose with --view, watched in Chromium from its start."""
    runs = str(tmp_path_factory.mktemp("browserruns"))
    proc = subprocess.Popen([sys.executable, "-m", "tools.mission", "--mission", "five_pose", "--view",
                             "--runs", runs, "--no-figures"], stdout=subprocess.PIPE, text=True,
                            cwd=ROOT, env=child_env())
    q: queue.Queue = queue.Queue()
    threading.Thread(target=_lines, args=(proc, q), daemon=True).start()
    try:
        url = _wait_line(q, "view: http", WAIT_S).split()[1]
        with Browser(timeout_s=WAIT_S) as b:
            b.open(url)           # the run starts when this page is connected
            b.wait_for("document.getElementById('status').textContent.startsWith('run over')", WAIT_S)
            rec = b.eval("window.phoenixView")
            run_dir = os.path.join(runs, next(d for d in os.listdir(runs) if d.startswith("five_pose-")))
            b.screenshot(os.path.join(run_dir, "view_live.png"))
        assert proc.wait(timeout=WAIT_S) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
    return rec, run_dir


def test_live_page_follows_a_lockstep_run(live_run):
    rec, run_dir = live_run
    assert rec["mode"] == "live" and rec["ticks"] > 1500
    assert rec["markerMoves"] >= 5, rec
    assert len(set(_real_phases(rec))) >= 2, rec
    assert os.path.getsize(os.path.join(run_dir, "view_live.png")) > 10_000


def test_replay_page_plays_the_finished_run(live_run):
    _, run_dir = live_run
    proc = subprocess.Popen([sys.executable, "-m", "view.server", "replay", run_dir], stdout=subprocess.PIPE,
                            text=True, cwd=ROOT, env=child_env())
    q: queue.Queue = queue.Queue()
    threading.Thread(target=_lines, args=(proc, q), daemon=True).start()
    try:
        url = _wait_line(q, "VIEW url=", WAIT_S).split()[1][len("url="):]
        with Browser(timeout_s=WAIT_S) as b:
            b.open(url)
            b.wait_for("window.phoenixView && window.phoenixView.ticks > 1500 && window.phoenixView.frames > 1", WAIT_S)
            first = b.eval("window.phoenixView")
            assert first["markerMoves"] == 0              # paused at the start until play
            b.eval("document.getElementById('speed').value = '50'; document.getElementById('play').click()")
            rec = b.wait_for("window.phoenixView.markerMoves >= 5 && "
                             "window.phoenixView.phases.filter(p => !p.startsWith('(')).length >= 2 && "
                             "window.phoenixView", WAIT_S)
            # the slider moves the picture too
            b.eval("document.getElementById('play').click()")
            b.eval("const s = document.getElementById('slider'); s.value = 120; s.dispatchEvent(new Event('input'))")
            b.wait_for("document.getElementById('time').textContent.startsWith('t = 120.0 s')", WAIT_S)
            b.screenshot(os.path.join(run_dir, "view_replay.png"))
    finally:
        proc.terminate()
        proc.wait(timeout=30)
    assert rec["mode"] == "replay"
    assert len(set(_real_phases(rec))) >= 2
    assert os.path.getsize(os.path.join(run_dir, "view_replay.png")) > 10_000
