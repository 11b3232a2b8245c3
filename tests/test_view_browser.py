"""The view in a real browser (Debian's headless Chromium, tools/setup.sh): the
live page during a lockstep run and the replay page on the finished run, and
the replay of a paper-mode run. The page records what it drew
(``window.phoenixView``): the vehicle marker must have moved and the phase
text changed; on a guidance move the planned path is drawn as a polyline of
more than 2 points with the set-point on it (the paper's step when there is
no plan); sigma is shown against the mission's own thresholds. A screenshot
of each goes to the run folder. Every wait is for a condition, with a timeout."""

from __future__ import annotations

import contextlib
import json
import os
import subprocess
import sys

import pytest

from run.testing import ROOT, child_env
from test_view import OWN, OWN_THRESHOLDS, _start, _wait_line, load_csv_rows
from view.browser import Browser, find_chromium

pytestmark = [pytest.mark.process, pytest.mark.mission,
              pytest.mark.skipif(find_chromium() is None,
                                 reason="chromium not installed (tools/setup.sh installs it)")]

#: Wall s allowed for each condition (a loaded machine is slow, never stuck).
WAIT_S = 120


@contextlib.contextmanager
def _replay_server(run_dir):
    """``python -m view.server replay RUN_DIR`` running; yields its URL, stops it after."""
    proc, q = _start("view.server", "replay", run_dir)
    try:
        yield _wait_line(q, "VIEW url=", WAIT_S).split()[1][len("url="):]
    finally:
        proc.terminate()
        proc.wait(timeout=30)


def _real_phases(rec):
    return [p for p in rec["phases"] if not p.startswith("(")]


@pytest.fixture(scope="module")
def live_run(tmp_path_factory):
    """A lockstep run of the mission with its own thresholds (two guidance
    moves) with --view, watched in Chromium from its start."""
    runs = str(tmp_path_factory.mktemp("browserruns"))
    proc, q = _start("tools.mission", "--mission", OWN_THRESHOLDS, "--view", "--runs", runs, "--no-figures")
    try:
        url = _wait_line(q, "view: http", WAIT_S).split()[1]
        with Browser(timeout_s=WAIT_S) as b:
            b.open(url)           # the run starts when this page is connected
            b.wait_for("document.getElementById('status').textContent.startsWith('run over')", WAIT_S)
            # a lockstep run may end before the live picture, which runs behind
            # the newest tick, has left its first phase (a run of 0.5 s wall);
            # once the run is over the picture goes on to its last tick, so
            # wait for that rather than read what the page drew by a moment
            b.wait_for("window.phoenixView.lastT !== undefined && "
                       "window.phoenixView.shownT >= window.phoenixView.lastT - 0.05", WAIT_S)
            rec = b.eval("window.phoenixView")
            run_dir = os.path.join(runs, next(d for d in os.listdir(runs) if d.startswith("view_thresholds-")))
            b.screenshot(os.path.join(run_dir, "view_live.png"))
        assert proc.wait(timeout=WAIT_S) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
    return rec, run_dir


def _own(phase):
    th = OWN[phase]
    return [th["sigma_x_m"], th["sigma_y_m"], th["sigma_psi_rad"], "mission"]


def _assert_pose_thresholds_are_the_missions(rec):
    """Every pose phase the page showed had the mission's own thresholds; returns those shown."""
    shown = {p: v for p, v in rec["thresholds"].items() if p in OWN}
    for p, v in shown.items():
        assert v == pytest.approx(_own(p)), (p, v)
    return shown


def test_live_page_follows_a_lockstep_run(live_run):
    rec, run_dir = live_run
    # the page got the run's end and every tick the server took; the server
    # took what the world published (its log: the whole run, none dropped at
    # its socket) unless the world's socket had to give up its last ones at
    # close (`ViewPub.LINGER_MS`, a server held up for seconds)
    with open(os.path.join(run_dir, "view.log"), encoding="utf-8") as fh:
        end = [line for line in fh if line.startswith("view: run end")]
    assert len(end) == 1 and rec["ended"] is True, (end, rec)
    taken = json.loads(end[0].split("taken ", 1)[1].rsplit("}", 1)[0] + "}")
    assert rec["mode"] == "live" and rec["ticks"] == taken["view_tick"] > 700, (end, rec["ticks"])
    ticks = len(load_csv_rows(run_dir, "telemetry.csv"))
    with open(os.path.join(run_dir, "sim.log"), encoding="utf-8") as fh:
        assert f"view: {ticks} ticks published, 0 dropped" in fh.read()
    # a lockstep run does not wait for the page's frames: on a loaded machine
    # the page may draw only a few while the run goes (4 were seen), and a
    # fast run may end while the picture is still in its first phase, so the
    # fixture waits for the picture to reach the run's last tick and the test
    # asks that the marker moved, not how often
    assert rec["markerMoves"] >= 2, rec
    assert len(set(_real_phases(rec))) >= 2, rec
    # the page showed at least one of the two pose phases (it follows a fast
    # lockstep run as it can): there, the planned path and the mission's thresholds
    assert _assert_pose_thresholds_are_the_missions(rec), rec
    assert rec["plansDrawn"] > 0 and rec["planPoints"] > 2, rec
    assert rec["spOffPath"] < 0.01, rec
    assert os.path.getsize(os.path.join(run_dir, "view_live.png")) > 10_000


def test_replay_page_plays_the_finished_run(live_run):
    _, run_dir = live_run
    with _replay_server(run_dir) as url, Browser(timeout_s=WAIT_S) as b:
        b.open(url)
        b.wait_for("window.phoenixView && window.phoenixView.ticks > 700 && window.phoenixView.frames > 1", WAIT_S)
        first = b.eval("window.phoenixView")
        assert first["markerMoves"] == 0              # paused at the start until play
        b.eval("document.getElementById('speed').value = '50'; document.getElementById('play').click()")
        rec = b.wait_for("window.phoenixView.markerMoves >= 5 && "
                         "window.phoenixView.phases.filter(p => !p.startsWith('(')).length >= 2 && "
                         "window.phoenixView", WAIT_S)
        # the slider moves the picture too: into each pose's guidance move
        b.eval("document.getElementById('play').click()")
        moves = {}
        for phase, t in (("pose1", 30), ("pose2", 55)):
            _seek(b, t)
            moves[phase] = b.eval("[window.phoenixView.plansDrawn, document.getElementById('phase').textContent, "
                                  "document.getElementById('plan').textContent]")
            if phase == "pose1":
                b.screenshot(os.path.join(run_dir, "view_replay.png"))
        rec = b.eval("window.phoenixView")
    assert rec["mode"] == "replay"
    assert len(set(_real_phases(rec))) >= 2
    for phase, (drawn, shown, plan) in moves.items():
        assert shown == phase and drawn > 0 and not plan.startswith("step"), (phase, shown, plan)
    assert _assert_pose_thresholds_are_the_missions(rec).keys() == OWN.keys(), rec
    assert rec["planPoints"] > 2 and rec["spOffPath"] < 0.01, rec
    assert os.path.getsize(os.path.join(run_dir, "view_replay.png")) > 10_000


def _seek(b, t):
    """Move the replay's slider to ``t`` (s) and wait until the page drew it."""
    b.eval(f"{{ const s = document.getElementById('slider'); s.value = {t}; s.dispatchEvent(new Event('input')); }}")
    b.wait_for(f"document.getElementById('time').textContent.startsWith('t = {t:.1f} s')", WAIT_S)
    n = b.eval("window.phoenixView.frames")
    b.wait_for(f"window.phoenixView.frames > {n}", WAIT_S)


def test_replay_page_shows_the_papers_step(tmp_path):
    """Paper mode (guidance "step", no plans): the page draws the set-point's
    step, not a planned path."""
    runs = str(tmp_path / "runs")
    # the run only gives the replay its logs: in process (the services' bytes, docs/ENGINES.md)
    res = subprocess.run([sys.executable, "-m", "tools.mission", "--mission", OWN_THRESHOLDS, "--paper",
                          "--engine", "inproc", "--runs", runs, "--no-figures"], capture_output=True, text=True,
                         cwd=ROOT, env=child_env(), timeout=300)
    run_dir = os.path.join(runs, next(d for d in os.listdir(runs) if d.startswith("view_thresholds-")))
    assert not os.path.exists(os.path.join(run_dir, "tactical_plans.jsonl")), res.stdout
    with _replay_server(run_dir) as url, Browser(timeout_s=WAIT_S) as b:
        b.open(url)
        b.wait_for("window.phoenixView && window.phoenixView.ticks > 300 && window.phoenixView.frames > 1", WAIT_S)
        _seek(b, 25)
        rec = b.eval("window.phoenixView")
        plan = b.eval("document.getElementById('plan').textContent")
        b.screenshot(os.path.join(run_dir, "view_replay_step.png"))
    assert rec["stepsDrawn"] > 0 and rec["plansDrawn"] == 0, rec
    # the step is at the first tick of pose1 in the telemetry
    from run.report import read_csv
    t_step = next(r["t"] for r in read_csv(os.path.join(run_dir, "telemetry.csv")) if r["phase"] == "pose1")
    assert plan.startswith(f"step at t = {t_step:.1f} s"), plan
    assert rec["thresholds"]["pose1"] == pytest.approx(_own("pose1"))
