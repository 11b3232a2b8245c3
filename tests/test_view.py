"""The operator's view (view/): geometry in closed form, eq 27 against the
executive's own values, the live data path end to end (a lockstep run with
``--view``, read by a WebSocket client as a page would) against the replay of
the same run folder, logs byte-identical with and without the view, and the
server's read-only, loopback-only edges."""

from __future__ import annotations

import hashlib
import json
import math
import os
import queue
import subprocess
import sys
import threading
import time
import urllib.error
import urllib.request

import pytest

from run.testing import ROOT, child_env
from view.model import RunFolderError, load_run
from view.scene import SigmaTracker, keep_out_radius, ping_point, wrap_pi

pytestmark = [pytest.mark.process, pytest.mark.mission]

LOGS = ("telemetry.csv", "sonar.csv", "events.jsonl", "fixes.csv", "tactical_plans.jsonl")
#: A short mission with eq 27 thresholds and weights of its own (not the defaults),
#: one of them per phase, and two guidance moves.
OWN_THRESHOLDS = os.path.join(ROOT, "tests", "missions", "view_thresholds.pl")
#: Its thresholds by phase, from the mission file (sigma_psi(deg(6)) = 0.10472 rad).
OWN = {"pose1": {"sigma_x_m": 0.09, "sigma_y_m": 0.07, "sigma_psi_rad": math.radians(6), "w_e": 1.0, "w_edot": 1.5},
       "pose2": {"sigma_x_m": 0.1, "sigma_y_m": 0.07, "sigma_psi_rad": 0.12, "w_e": 1.0, "w_edot": 1.5}}


# -- pure parts ------------------------------------------------------------------
def test_ping_point_closed_form():
    # heading 90 deg: body x along tank +Y; head 0.5 m ahead; a return 1 m dead ahead
    x, y = ping_point(1.0, 2.0, math.pi / 2, 0.0, 1.0, 0.5)
    assert (x, y) == pytest.approx((1.0, 3.5), abs=1e-12)
    # heading 0, head bearing +90 deg (starboard = +Y), range 2
    x, y = ping_point(0.0, 0.0, 0.0, math.pi / 2, 2.0, 0.5)
    assert (x, y) == pytest.approx((0.5, 2.0), abs=1e-12)


def test_keep_out_radius_from_the_scenario():
    assert keep_out_radius({"cylinder_radius_m": 0.25}) == pytest.approx(0.5)
    assert keep_out_radius({"cylinder_radius_m": 0.25, "keep_out_margin_m": 0.4}) == pytest.approx(0.65)
    assert keep_out_radius({"cylinder_radius_m": 0.25, "keep_out_radius_m": 0.9}) == pytest.approx(0.9)


def test_sigma_hand_computed():
    s = SigmaTracker(w_e=1.0, w_edot=2.0)
    # first fix: no rates yet
    assert s.fix(10.0, 1.0, 2.0, 1.5, 1.0, 0.1, 0.0, 0.02) == pytest.approx((0.5, 1.0, 0.1 + 0.04))
    # second, 2 s later: Xdot = 0.1, Ydot = -0.05 m/s
    assert s.fix(12.0, 1.2, 1.9, 1.5, 1.0, 0.0, 0.0, 0.0) == pytest.approx((0.3 + 0.2, 0.9 + 0.1, 0.0))
    assert wrap_pi(3 * math.pi / 2) == pytest.approx(-math.pi / 2)


def test_plan_polyline_of_a_line_closed_form():
    from tactical.guidance import plan_path
    path = plan_path((1.0, -2.0), (1.0, 2.0), 0.75)            # clears the keep-out: a line
    xs, ys = path.polyline(step_m=0.1)
    assert len(xs) == 41 and set(xs) == {1.0}
    assert ys == pytest.approx([-2.0 + 0.1 * k for k in range(41)], abs=1e-9)
    xs, ys = path.polyline(step_m=0.01, max_points=64)           # 401 would be needed: capped
    assert len(xs) == 64 and (ys[0], ys[-1]) == (-2.0, 2.0)


def test_plan_polyline_around_the_cylinder_closed_form():
    """(-2, 0) to (2, 0) around a disc of radius 1: tangents of length sqrt(3)
    touching at 60 deg from the axis, an arc of 60 deg through (0, +-1)."""
    from tactical.guidance import plan_path
    path = plan_path((-2.0, 0.0), (2.0, 0.0), 1.0)
    assert path.length == pytest.approx(2 * math.sqrt(3) + math.pi / 3)
    xs, ys = path.polyline(step_m=0.1)
    assert len(xs) == 47 and (xs[0], ys[0], xs[-1], ys[-1]) == (-2.0, 0.0, 2.0, 0.0)
    assert max(abs(y) for y in ys) == pytest.approx(1.0, abs=2e-4)            # the middle point, (0, +-1)
    assert min(math.hypot(x, y) for x, y in zip(xs, ys)) >= 1.0 - 2e-4     # never inside the disc
    chords = [math.hypot(xs[k + 1] - xs[k], ys[k + 1] - ys[k]) for k in range(len(xs) - 1)]
    assert max(chords) <= path.length / (len(xs) - 1) + 1e-4


def test_plans_and_thresholds_read_from_a_run_folders_logs():
    from view.model import phase_thresholds, plan_row
    from view.scene import thresholds
    d = thresholds()
    # a record from before the path was logged: the straight line start -> goal
    old = {"t": 3.0, "goal": [2.0, 1.0, 0.0], "start": [-1.0, -2.0, 0.5], "kind": "face", "duration_s": 9.0,
           "replan": False, "phase": "pose1"}
    assert plan_row(old) == (3.0, "pose1", "face", 9.0, False, [-1.0, 2.0], [-2.0, 1.0])
    assert plan_row(dict(old, path_X=[0, 1, 2], path_Y=[3, 4, 5]))[5:] == ([0, 1, 2], [3, 4, 5])
    events = [{"event": "phase_enter", "phase": "dive", "t": 0.0},
              {"event": "phase_enter", "phase": "p1", "t": 1.0, "sigma_o": {"x": 0.1, "y": 0.2, "psi": 0.3},
               "w_e": 2.0, "w_edot": 0.5, "dwell_required": 1},
              {"event": "phase_exit", "phase": "p1", "t": 2.0, "sigma_o": {"x": 9, "y": 9, "psi": 9}},
              # a run logged before phase_enter carried the completion: the exit's, default weights
              {"event": "phase_exit", "phase": "p2", "t": 3.0, "sigma_o": {"x": 0.4, "y": 0.5, "psi": 0.6}}]
    assert phase_thresholds(events) == {
        "p1": {"sigma_x_m": 0.1, "sigma_y_m": 0.2, "sigma_psi_rad": 0.3, "w_e": 2.0, "w_edot": 0.5},
        "p2": {"sigma_x_m": 0.4, "sigma_y_m": 0.5, "sigma_psi_rad": 0.6, "w_e": d["w_e"], "w_edot": d["w_edot"]}}


def test_the_view_sigma_takes_the_phases_own_weights():
    """eq 27 with w_e = 2, w_edot = 0.5 (hand computed as in
    test_a_fix_that_overtakes_its_tick_waits_for_it: e = (0.2, 0.1, 0.05),
    edot = (0, 0, 0.1)); a phase without its own: the defaults (1, 1)."""
    from view.model import TICK_COLUMNS, RunModel
    from view.scene import scene
    sc = scene({"tank": {"x_min_m": -3, "x_max_m": 3, "y_min_m": -3, "y_max_m": 3, "cylinder_radius_m": 0.25},
                "sonar": {"x_s_m": 0.5}})
    out = []
    for phase in ("pose1", "pose2"):
        m = RunModel(sc)
        m.set_thresholds("pose1", 0.1, 0.1, 0.1, 2.0, 0.5)
        for k in range(10):
            m.add_tick(dict({c: 0.0 for c in TICK_COLUMNS}, t=0.1 * k, phase=phase, mode="hold", psi=0.01 * k,
                            r=0.1, X_com=1.0, Y_com=2.0))
        m.add_fix(0.5, 0.9, 0.8, 1.9)
        out.append(m.fixes[0][4:])
    assert out[0] == pytest.approx([0.4, 0.2, 0.1 + 0.05])
    assert out[1] == pytest.approx([0.2, 0.1, 0.05 + 0.1])
    assert m.thresholds_of("pose2") == sc["thresholds"]


def test_the_view_messages_are_in_the_schema():
    from bridge.schema import SchemaError, decode, encode
    plan = {"type": "view_plan", "seq": 0, "t": 16.7, "phase": "pose1", "kind": "goal_heading",
            "duration_s": 23.8, "replan": False, "path_X": [0.0, 0.1], "path_Y": [1.0, 1.1]}
    assert decode(encode(plan)) == plan
    phase = {"type": "view_phase", "seq": 0, "phase": "pose1", "action": "hold", "sigma_o_x": 0.09,
             "sigma_o_y": 0.07, "sigma_o_psi": 0.1, "w_e": 1.0, "w_edot": 1.5}
    assert decode(encode(phase)) == phase
    with pytest.raises(SchemaError, match="path_X"):
        encode(dict(plan, path_X=[0.0] * 65))                   # more points than max_list
    directive = {"type": "directive", "seq": 1, "action": "hold", "X_com": 1.0, "Y_com": 0.0, "psi_com": 0.0,
                 "depth_com": 0.4, "wake_at": -1.0, "phase": "p"}
    with pytest.raises(SchemaError, match="sigma_o_x"):
        encode(directive)                                       # the thresholds are required


def test_progress_ignores_the_tactical_levels_messages():
    import io

    from view.progress import Progress
    p = Progress(out=io.StringIO())
    assert p.take({"type": "view_plan", "t": 5.0}) is False
    assert p.take({"type": "view_phase", "phase": "pose1"}) is False
    assert (p.t, p.phase) == (0.0, "")
    p.stop()


def test_replay_refuses_what_is_not_a_run_folder(tmp_path):
    with pytest.raises(RunFolderError, match="no such run folder"):
        load_run(str(tmp_path / "nope"))
    with pytest.raises(RunFolderError, match="no scenario.json"):
        load_run(str(tmp_path))
    res = subprocess.run([sys.executable, "-m", "view.server", "replay", str(tmp_path)], capture_output=True,
                         text=True, cwd=ROOT, env=child_env(), timeout=60)
    assert res.returncode == 2 and res.stderr.count("\n") == 1 and "no scenario.json" in res.stderr


# -- a lockstep run with the view, read as a page would ------------------------------
def _md5(path):
    with open(path, "rb") as fh:
        return hashlib.md5(fh.read()).hexdigest()


def _run_dir(runs, mission="five_pose"):
    return os.path.join(runs, sorted(d for d in os.listdir(runs) if d.startswith(mission + "-"))[-1])


def _lines(proc, q):
    for line in proc.stdout:
        q.put(line.rstrip("\n"))
    q.put(None)


def _start(*args, **popen):
    """``python -m ARGS`` in the repository, its stdout lines queued as they come
    (None at its end) by a reader thread: (process, queue)."""
    proc = subprocess.Popen([sys.executable, "-m", *args], stdout=subprocess.PIPE, text=True, cwd=ROOT,
                            env=child_env(), **popen)
    q: queue.Queue = queue.Queue()
    threading.Thread(target=_lines, args=(proc, q), daemon=True).start()
    return proc, q


def _wait_line(q, prefix, timeout_s):
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            line = q.get(timeout=max(0.01, deadline - time.monotonic()))
        except queue.Empty:
            line = None
        if line is None:
            raise AssertionError(f"no line starting {prefix!r} in {timeout_s} s")
        if line.startswith(prefix):
            return line


@pytest.fixture(scope="module")
def viewed_run(tmp_path_factory):
    """The mission with its own thresholds in lockstep with --view; a WebSocket
    client collects what a page gets."""
    from websockets.sync.client import connect
    runs = str(tmp_path_factory.mktemp("viewruns"))
    proc, q = _start("tools.mission", "--mission", OWN_THRESHOLDS, "--view", "--runs", runs, "--no-figures")
    try:
        url = _wait_line(q, "view: http", 120).split()[1]
        msgs = []
        with connect(url.replace("http://", "ws://") + "ws", open_timeout=30, max_size=None) as ws:
            ws.send("anything: the page is read-only")       # dropped by the server
            msgs += _until_closed(ws)
        assert proc.wait(timeout=300) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
    return url, msgs, _run_dir(runs, "view_thresholds")


def _until_closed(ws, timeout_s: float = 120.0) -> list:
    """Every message a view's WebSocket sends until the server closes it (at
    the run's or the console's end), each waited for at most ``timeout_s``."""
    out = []
    try:
        while True:
            out.append(json.loads(ws.recv(timeout=timeout_s)))
    except Exception:  # noqa: BLE001 - the server closed
        pass
    return out


def load_csv_rows(run_dir: str, name: str) -> list:
    """The data rows of a run CSV (header left out), counted independently of the view."""
    with open(os.path.join(run_dir, name), encoding="utf-8") as fh:
        return fh.read().splitlines()[1:]


def test_live_page_data_is_the_replay_of_the_same_run(viewed_run):
    _, msgs, run_dir = viewed_run
    assert msgs[0]["kind"] == "hello" and msgs[0]["mode"] == "live"
    cols = msgs[0]["tick_columns"]
    live = {"ticks": [], "pings": [], "fixes": [], "plans": []}
    thresholds = None
    for m in msgs:
        if m["kind"] == "data":
            for k in live:
                live[k] += m[k]
            thresholds = m["thresholds"] if m["thresholds"] is not None else thresholds
    replay = load_run(run_dir)
    # every tick, with the same numbers (the head's sector is live only)
    keep = [i for i, c in enumerate(cols) if c not in ("head_center", "head_width")]
    assert len(live["ticks"]) == len(replay.ticks) > 700
    assert [[r[i] for i in keep] for r in live["ticks"]] == [[r[i] for i in keep] for r in replay.ticks]
    assert all(r[cols.index("head_width")] is not None for r in live["ticks"])
    assert live["pings"] == replay.pings and len(live["pings"]) > 400
    assert live["fixes"] == replay.fixes and len(live["fixes"]) == len(load_csv_rows(run_dir, "fixes.csv")) > 10
    # the guidance's plans (tactical level, view_plan) and the mission's thresholds (strategic
    # level's directives, view_phase) are those the run folder's logs record
    with open(os.path.join(run_dir, "tactical_plans.jsonl"), encoding="utf-8") as fh:
        assert live["plans"] == replay.plans and len(live["plans"]) == len(fh.read().splitlines()) >= 2
    assert thresholds == replay.thresholds
    for phase, th in OWN.items():
        assert thresholds[phase] == pytest.approx(th), phase


def test_planned_path_is_the_guidance_plan_and_holds_the_set_point(viewed_run):
    """Each plan's points run from the plan's start to its goal
    (tactical_plans.jsonl), at most 0.1 m apart, and the set-point of every
    tick of its phase's move lies on the polyline (within 5 mm: the chords of
    an arc)."""
    from run.report import read_events
    _, msgs, run_dir = viewed_run
    model = load_run(run_dir)
    recs = read_events(os.path.join(run_dir, "tactical_plans.jsonl"))
    cols = list(msgs[0]["tick_columns"])
    iX, iY, it, iph, imode = (cols.index(k) for k in ("X_com", "Y_com", "t", "phase", "mode"))
    for rec, plan in zip(recs, model.plans):
        xs, ys = plan[5], plan[6]
        assert len(xs) == len(ys) > 2
        assert (xs[0], ys[0]) == pytest.approx(tuple(rec["start"][:2]), abs=1e-4)
        assert (xs[-1], ys[-1]) == pytest.approx(tuple(rec["goal"][:2]), abs=1e-4)
        steps = [math.hypot(xs[k + 1] - xs[k], ys[k + 1] - ys[k]) for k in range(len(xs) - 1)]
        assert max(steps) <= 0.1 + 1e-3 and sum(steps) == pytest.approx(rec["path_m"], rel=1e-3)
        during = [r for r in model.ticks if plan[0] <= r[it] <= plan[0] + plan[3] and r[iph] == plan[1]
                  and r[imode] == "hold"]
        assert len(during) > 100
        for r in during:
            assert _off_polyline(r[iX], r[iY], xs, ys) < 5e-3, r[it]


def _off_polyline(x, y, xs, ys):
    """Distance (m) from (x, y) to the polyline (xs, ys)."""
    best = math.inf
    for k in range(len(xs) - 1):
        dx, dy = xs[k + 1] - xs[k], ys[k + 1] - ys[k]
        L2 = dx * dx + dy * dy
        u = 0.0 if L2 == 0 else min(1.0, max(0.0, ((x - xs[k]) * dx + (y - ys[k]) * dy) / L2))
        best = min(best, math.hypot(xs[k] + u * dx - x, ys[k] + u * dy - y))
    return best


def test_view_sigma_is_the_executives(viewed_run):
    """At the last fix of each pose phase the view's eq 27 is the executive's
    (phase_exit in events.jsonl): x and y exactly (same fixes, same rates);
    psi within 1e-3 rad (the view takes the true heading, the executive the gyro's)."""
    from run.report import read_events
    _, _, run_dir = viewed_run
    model = load_run(run_dir)
    exits = [e for e in read_events(os.path.join(run_dir, "events.jsonl")) if e.get("sigma")]
    assert len(exits) == 2
    for e in exits:
        # the mission's own thresholds (and w_edot = 1.5 in the sigma below)
        assert e["sigma_o"] == pytest.approx({"x": OWN[e["phase"]]["sigma_x_m"], "y": OWN[e["phase"]]["sigma_y_m"],
                                              "psi": OWN[e["phase"]]["sigma_psi_rad"]})
        f = [f for f in model.fixes if f[0] <= e["t"] + 1e-9][-1]
        assert (f[2], f[3]) == (e["X_v"], e["Y_v"])
        assert f[4] == pytest.approx(e["sigma"]["x"], abs=1e-12)
        assert f[5] == pytest.approx(e["sigma"]["y"], abs=1e-12)
        assert f[6] == pytest.approx(e["sigma"]["psi"], abs=1e-3)


def test_logs_byte_identical_with_and_without_the_view(viewed_run, tmp_path):
    _, _, viewed = viewed_run
    runs = str(tmp_path / "runs")
    res = subprocess.run([sys.executable, "-m", "tools.mission", "--mission", OWN_THRESHOLDS, "--runs", runs,
                          "--no-figures"], capture_output=True, text=True, cwd=ROOT, env=child_env(), timeout=300)
    assert res.returncode == 0, res.stdout + res.stderr
    plain = _run_dir(runs, "view_thresholds")
    for name in LOGS:
        assert _md5(os.path.join(viewed, name)) == _md5(os.path.join(plain, name)), name


# -- the server's edges ----------------------------------------------------------
@pytest.fixture
def replay_server(viewed_run):
    _, _, run_dir = viewed_run
    proc, q = _start("view.server", "replay", run_dir)
    try:
        line = _wait_line(q, "VIEW url=", 60)
        yield line.split()[1][len("url="):]
    finally:
        proc.terminate()
        proc.wait(timeout=30)


def test_the_servers_end_waits_for_its_publishers_not_for_a_quiet_gap():
    """At SIGTERM the live server reads its SUB socket until every publisher has
    gone, then sends each page its last batch: a message that comes after a
    quiet gap longer than DRAIN_QUIET_S (a loaded machine: the server behind the
    run, a publisher still lingering) reaches the page, and the page is told the
    run ended. (With the old quiet-gap drain the late plan was lost.)"""
    import zmq
    from websockets.sync.client import connect

    from bridge.viewpub import ViewPub
    from view.server import DRAIN_QUIET_S
    proc, q = _start("view.server", "live")
    ctx = zmq.Context()
    try:
        fields = dict(f.split("=", 1) for f in _wait_line(q, "VIEW url=", 60).split()[1:])
        pub = ViewPub(ctx, fields["sub"])
        plan = {"type": "view_plan", "t": 1.0, "phase": "pose1", "kind": "goal_heading", "duration_s": 2.0,
                "replan": False, "path_X": [0.0, 0.1], "path_Y": [1.0, 1.1]}
        with connect(fields["url"].replace("http://", "ws://") + "ws", open_timeout=30, max_size=None) as ws:
            # a PUB drops what it sends before the server's subscription reached it:
            # the first plan again until the page has it
            deadline, seen = time.monotonic() + 60, []
            while not seen:
                assert time.monotonic() < deadline, "the first plan never reached the page"
                pub.publish(dict(plan))
                try:
                    m = json.loads(ws.recv(timeout=0.5))
                except TimeoutError:
                    continue
                seen = m.get("plans", [])
            proc.terminate()                        # the server's end begins ...
            time.sleep(3 * DRAIN_QUIET_S)           # ... a quiet gap ...
            assert pub.publish(dict(plan, t=2.0))   # ... the publisher's last message ...
            pub.close()                             # ... and it goes
            msgs = _until_closed(ws)
        assert proc.wait(timeout=60) == 0
    finally:
        ctx.term()
        if proc.poll() is None:
            proc.kill()
    plans = [p for m in msgs if m["kind"] == "data" for p in m["plans"]]
    assert plans and plans[-1][0] == 2.0, plans
    assert msgs[-1]["kind"] == "data" and msgs[-1]["ended"] is True


def test_the_view_end_bounds_fit_together():
    """A level's view socket lingers less than the launcher's grace before
    SIGTERM; the view's launcher waits for the server longer than the server's
    own end takes at most (its drain and its pages' last batches)."""
    from bridge.viewpub import ViewPub
    from run.launcher import STOP_GRACE_S
    from view.launch import STOP_TIMEOUT_S
    from view.server import DRAIN_MAX_S, DRAIN_QUIET_S, FINAL_MAX_S
    assert ViewPub.LINGER_MS / 1000 < STOP_GRACE_S
    assert DRAIN_QUIET_S < DRAIN_MAX_S and DRAIN_MAX_S + FINAL_MAX_S < STOP_TIMEOUT_S


def test_server_is_loopback_and_serves_only_its_page(replay_server):
    url = replay_server
    assert url.startswith("http://127.0.0.1:")
    with urllib.request.urlopen(url, timeout=30) as r:
        body = r.read().decode()
        assert "view.js" in body and "default-src 'self'" in r.headers["Content-Security-Policy"]
    assert "http" not in body.split("<body>", 1)[1]       # nothing fetched from elsewhere
    for path in ("../README.md", "view/server.py", "%2e%2e/Makefile"):
        with pytest.raises(urllib.error.HTTPError) as e:
            urllib.request.urlopen(url + path, timeout=30)
        e.value.close()     # its connection, else the server waits out its close timeout (10 s) at the end
        assert e.value.code == 404


def test_server_refuses_a_cross_origin_websocket(replay_server):
    from websockets.exceptions import InvalidStatus
    from websockets.sync.client import connect
    ws_url = replay_server.replace("http://", "ws://") + "ws"
    with pytest.raises(InvalidStatus) as e:
        connect(ws_url, origin="http://evil.example", open_timeout=30)
    assert e.value.response.status_code == 403
    with connect(ws_url, open_timeout=30, max_size=None) as ws:   # same origin (none): served
        assert json.loads(ws.recv(timeout=30))["mode"] == "replay"


# -- the progress display ------------------------------------------------------------
def test_progress_line_text():
    from view.progress import progress_line
    assert progress_line(123.44, "pose2", 0.4213, 17) == "t   123.4 s  pose2        to set-point  0.42 m  fixes 17"
    assert progress_line(0.0, "", None, 0).startswith("t     0.0 s  (before the start)")


def test_progress_on_a_terminal_rewrites_one_line():
    import io

    from view.progress import Progress

    class Tty(io.StringIO):
        def isatty(self):
            return True
    out = Tty()
    p = Progress(out=out)
    tick = {"type": "view_tick", "t": 20.0, "phase": "pose1", "mode": "hold",
            "X": 1.0, "Y": 1.0, "X_com": 4.0, "Y_com": 5.0}
    p.take(tick)
    p.take({"type": "view_fix"})
    p._emit()
    p.take(dict(tick, t=20.1, X=4.0, Y=5.0))
    p._emit()
    p.stop()
    text = out.getvalue()
    assert text.count("\n") == 1 and text.endswith("\n")          # one line, ended at the end
    assert text.startswith("\rt    20.0 s  pose1        to set-point  5.00 m  fixes 1\x1b[K\r")
    assert "t    20.1 s  pose1        to set-point  0.00 m  fixes 1" in text


def test_realtime_mission_prints_progress_and_its_clock_starts_with_the_strategic_level(tmp_path):
    """A real-time run prints plain progress lines when its output is not a
    terminal (one per phase change); the world's clock waits for the strategic
    level's first directive, so the dive is under way within a second of
    simulated time, give or take the strategic level's start on a loaded
    machine: when the world started first, the dive began 30 s and more into
    the run at warp 50. The bound, 10 s, is 0.2 s of wall clock at warp 50:
    ten times the nominal delay, a third of the failure's."""
    from run.report import read_csv
    runs = str(tmp_path / "runs")
    res = subprocess.run([sys.executable, "-m", "tools.mission", "--mission", "five_pose", "--mode", "realtime",
                          "--warp", "50", "--runs", runs, "--no-figures"], capture_output=True, text=True,
                         cwd=ROOT, env=child_env(), timeout=300)
    assert res.returncode == 0, res.stdout + res.stderr
    progress = [x.split()[3] for x in res.stdout.splitlines() if x.startswith("t ") and " fixes " in x]
    for phase in ("dive", "search", "pose1", "pose5", "finish"):
        assert phase in progress, res.stdout
    assert "\r" not in res.stdout
    tele = read_csv(os.path.join(_run_dir(runs), "telemetry.csv"))
    assert next(r["t"] for r in tele if r["phase"] == "dive") < 10.0


def test_replay_of_a_run_that_died_halfway(viewed_run, tmp_path):
    """A torn last telemetry line and no fixes.csv (the writers died): the
    replay shows what was written, to the last whole line."""
    import shutil
    _, _, run_dir = viewed_run
    for name in ("scenario.json", "sonar.csv"):
        shutil.copy(os.path.join(run_dir, name), tmp_path / name)
    with open(os.path.join(run_dir, "telemetry.csv"), encoding="utf-8") as fh:
        lines = fh.readlines()
    with open(tmp_path / "telemetry.csv", "w", encoding="utf-8") as fh:
        fh.writelines(lines[:501])
        fh.write(lines[501][:20])                       # torn mid-row
    model = load_run(str(tmp_path))
    assert len(model.ticks) == 500 and model.fixes == [] and model.plans == []
    assert model.ticks[-1][0] == pytest.approx(49.9)
    assert model.pings and all(p[0] < 50.0 + 1e-9 for p in model.pings)


def test_console_view_shows_each_mission_in_turn(tmp_path):
    """make console VIEW=1: one page follows every mission of the session; a
    new run starts a new picture (a reset, then ticks from t = 0)."""
    from websockets.sync.client import connect
    runs = str(tmp_path / "runs")
    proc, q = _start("tools.console", "--warp", "50", "--view", "--runs", runs, "--no-figures",
                     stdin=subprocess.PIPE, stderr=subprocess.DEVNULL)
    msgs = []
    try:
        url = _wait_line(q, "view: http", 120).split()[1]
        with connect(url.replace("http://", "ws://") + "ws", open_timeout=30, max_size=None) as ws:
            assert json.loads(ws.recv(timeout=30))["mode"] == "live"
            proc.stdin.write("".join("mission_start(station_keep).\nsleep(1), mission_stop.\n"
                                     "mission_wait(_).\n" for _ in range(2)) + "halt.\n")
            proc.stdin.close()
            msgs += _until_closed(ws)
        assert proc.wait(timeout=120) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
    runs_seen, current = [], None
    for m in msgs:
        if m["kind"] == "reset":
            current = []
            runs_seen.append(current)
        elif m["kind"] == "data" and current is not None:
            current += m["ticks"]
    runs_seen = [r for r in runs_seen if r]
    assert len(runs_seen) == 2, [len(r) for r in runs_seen]
    for ticks in runs_seen:
        assert ticks[0][0] < 1.0 and ticks[-1][0] > 10.0


def test_a_fix_that_overtakes_its_tick_waits_for_it():
    """Live, a fix (execution level) may arrive before the world's tick of its
    detection time: its eq 27 is the same as in order."""
    from view.model import TICK_COLUMNS, RunModel
    from view.scene import scene
    sc = scene({"tank": {"x_min_m": -3, "x_max_m": 3, "y_min_m": -3, "y_max_m": 3, "cylinder_radius_m": 0.25},
                "sonar": {"x_s_m": 0.5}})
    rows = [dict({k: 0.0 for k in TICK_COLUMNS}, t=0.1 * k, phase="pose1", mode="hold", psi=0.01 * k,
                 r=0.1, X_com=1.0, Y_com=2.0) for k in range(10)]
    in_order, early = RunModel(sc), RunModel(sc)
    for r in rows:
        in_order.add_tick(r)
    in_order.add_fix(0.5, 0.9, 0.8, 1.9)
    for r in rows[:3]:
        early.add_tick(r)
    early.add_fix(0.5, 0.9, 0.8, 1.9)
    assert early.fixes == []
    for r in rows[3:]:
        early.add_tick(r)
    assert early.fixes == in_order.fixes
    assert in_order.fixes[0][4:] == pytest.approx([0.2, 0.1, 0.05 + 0.1])
