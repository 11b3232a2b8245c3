"""End to end: ``python -m tools.mission`` drives the real processes (world,
execution, tactical in Python; the strategic level in SWI-Prolog) over ZeroMQ.

- five_pose completes all five Table 1 poses in lockstep with the default seed;
- eq 27 recomputed here from ``fixes.csv`` agrees with the executive at every
  pose: reached at the fix that ended the phase, not at any fix before it;
- the same mission, scenario and seed give byte-identical logs;
- a bad mission is refused with file and line before any process starts;
- the lost-target mission takes its recovery and abort path and ends safe.
"""

from __future__ import annotations

import bisect
import json
import math
import os
import subprocess
import sys

import pytest

from run.testing import ROOT, child_env
from run.report import read_csv, read_events, wrap_pi

pytestmark = [pytest.mark.process, pytest.mark.mission]

with open(os.path.join(ROOT, "config", "mission_defaults.json"), encoding="utf-8") as fh:
    DEFAULTS = json.load(fh)

TABLE1 = [(2.13, -2.13, 0.0), (2.13, 0.0, 0.0), (2.13, 2.13, 0.0), (2.13, 0.0, 0.5236), (-2.74, -2.13, 0.0)]


def run(runs: str, *args: str) -> tuple[subprocess.CompletedProcess, str | None]:
    """Run a mission; return the process and its run folder (None if none was made)."""
    os.makedirs(runs, exist_ok=True)
    before = set(os.listdir(runs))
    proc = subprocess.run([sys.executable, "-m", "tools.mission", "--runs", runs, "--no-figures", *args],
                          capture_output=True, text=True, cwd=ROOT, env=child_env(), timeout=600)
    made = sorted(set(os.listdir(runs)) - before - {"latest"})
    return proc, (os.path.join(runs, made[-1]) if made else None)


#: The session's five_pose run with every default (services engine, lockstep, seed 1;
#: conftest.py `shared_runs`): also the services' side of tests/test_engine.py.
FIVE_POSE = ("--mission", "five_pose")
#: The lost-target mission on the failing sonar (also tests/test_engine.py's).
LOST_TARGET = ("--mission", "lost_target", "--scenario", "sonar_fail")


@pytest.fixture(scope="module")
def five_pose(shared_runs):
    proc, run_dir, summary = shared_runs.mission(*FIVE_POSE)
    assert run_dir is not None, proc.stdout + proc.stderr
    return proc, run_dir, summary


def test_five_pose_completes_every_pose(five_pose):
    proc, run_dir, s = five_pose
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert s["outcome"] == "success" and s["mode"] == "lockstep" and s["seed"] == 1
    # the pose phases (eq 27 at their exit); the surface phase holds a pose too
    # (TacticalParams.surface_mode) but is not one the mission asked for
    poses = [p for p in s["phases"] if p.get("pose") and "eq27" in p]
    assert [tuple(round(v, 4) for v in p["pose"]) for p in poses] == TABLE1
    assert all(p["outcome"] == "reached" for p in poses)
    # eq 27 holds the sonar position within 0.08 m (plus |rate|); the truth is within the
    # threshold plus the sonar's own error (a few cm)
    assert all(p["final_error_m"] < 0.15 and p["final_error_rad"] < 0.1 for p in poses)
    for key in ("mission", "scenario", "seed", "mode", "outcome", "sim_time_s", "wall_time_s",
                "phases", "fix_count", "max_fix_gap_s", "fixes"):
        assert key in s
    assert s["fix_count"] > 20
    for f in s["fixes"]:
        assert {"t_detect", "dX_m", "dY_m"} <= set(f)
    for name in ("telemetry.csv", "sonar.csv", "fixes.csv", "events.jsonl", "endpoints.json"):
        assert os.path.getsize(os.path.join(run_dir, name)) > 0
    # a lockstep run's services listened on ipc sockets in the run folder
    # (run.supervisor.bind_endpoint), removed when the run ended
    with open(os.path.join(run_dir, "endpoints.json"), encoding="utf-8") as fh:
        eps = json.load(fh)["endpoints"]
    assert sorted(eps) == ["execution", "sim", "tactical"]
    for n, e in eps.items():
        assert e.startswith("ipc://") and e.endswith(f"/{n}.sock"), e
        assert os.path.samefile(os.path.dirname(e[len("ipc://"):]), run_dir)
    assert not [f for f in os.listdir(run_dir) if f.endswith(".sock")]


def nearest(rows, t):
    ts = [r["t"] for r in rows]
    i = bisect.bisect_left(ts, t - 1e-9)
    return rows[min(i, len(rows) - 1)]


def sigma27(fix, prev, pose, tel):
    """Eq 27 from the logs: e from the sonar fix, edot from the last two fixes, gyro psi
    at the fix's time T and gyro r of the tick that made the fix event (the fix event
    carries the ping's heading and the estimate's yaw rate then, t_applied): the two
    differ when the vehicle is still turning at the fix."""
    w_e, w_d = DEFAULTS["w_e"], DEFAULTS["w_edot"]
    dt = fix["t_detect"] - prev["t_detect"]
    xdot = (fix["X_v"] - prev["X_v"]) / dt
    ydot = (fix["Y_v"] - prev["Y_v"]) / dt
    row = nearest(tel, fix["t_detect"])
    now = nearest(tel, fix["t_applied"])
    return (w_e * abs(pose[0] - fix["X_v"]) + w_d * abs(xdot),
            w_e * abs(pose[1] - fix["Y_v"]) + w_d * abs(ydot),
            w_e * abs(wrap_pi(pose[2] - row["psi"])) + w_d * abs(now["r"]))


def test_eq27_recomputed_from_fixes_agrees_with_the_executive(five_pose):
    _, run_dir, s = five_pose
    fixes = read_csv(os.path.join(run_dir, "fixes.csv"))
    tel = read_csv(os.path.join(run_dir, "telemetry.csv"))
    thr = (DEFAULTS["sigma_x_m"], DEFAULTS["sigma_y_m"], DEFAULTS["sigma_psi_rad"])
    margin = 1e-3     # gyro r is read from the nearest tick; skip decisions this close to a threshold
    checked = 0
    for p in (p for p in s["phases"] if p.get("pose") and "eq27" in p):
        idx = [i for i, f in enumerate(fixes) if p["t_start"] + 1e-9 < f["t_detect"] <= p["t_end"] + 1e-9]
        assert idx, f"no fix during {p['name']}"
        last = fixes[idx[-1]]
        assert abs(last["t_detect"] - p["t_end"]) < 1e-6, "the phase ended at a fix"
        sig = sigma27(last, fixes[idx[-1] - 1], p["pose"], tel)
        assert all(v < th + margin for v, th in zip(sig, thr)), (p["name"], sig)
        for i in idx[:-1]:
            sig = sigma27(fixes[i], fixes[i - 1], p["pose"], tel)
            if all(abs(v - th) > margin for v, th in zip(sig, thr)):
                assert not all(v < th for v, th in zip(sig, thr)), (p["name"], fixes[i]["t_detect"], sig)
                checked += 1
    assert checked > 10


def test_eq27_of_every_reached_pose_is_in_the_summary(five_pose):
    """summary.json and the printed line give, at every reached pose, eq 27's sigma
    per axis against its threshold and the dwell: the sigma is the one recomputed
    here from the phase's last fix, the thresholds the mission's."""
    proc, run_dir, s = five_pose
    fixes = read_csv(os.path.join(run_dir, "fixes.csv"))
    tel = read_csv(os.path.join(run_dir, "telemetry.csv"))
    thr = {"x": DEFAULTS["sigma_x_m"], "y": DEFAULTS["sigma_y_m"], "psi": DEFAULTS["sigma_psi_rad"]}
    poses = [p for p in s["phases"] if p.get("pose") and "eq27" in p and p["outcome"] == "reached"]
    assert len(poses) == 5
    for p in poses:
        eq = p["eq27"]
        assert eq["sigma_o"] == thr
        assert eq["dwell"] >= eq["dwell_required"] == DEFAULTS["dwell_fixes"]
        assert all(eq["sigma"][k] < thr[k] for k in thr)
        idx = [i for i, f in enumerate(fixes) if p["t_start"] + 1e-9 < f["t_detect"] <= p["t_end"] + 1e-9]
        mine = sigma27(fixes[idx[-1]], fixes[idx[-1] - 1], p["pose"], tel)
        assert [eq["sigma"][k] for k in ("x", "y")] == pytest.approx(list(mine[:2]), abs=1e-9)
        assert eq["sigma"]["psi"] == pytest.approx(mine[2], abs=1e-3)   # r from the nearest tick
        line = next(ln for ln in proc.stdout.splitlines() if ln.strip().startswith(p["name"] + " "))
        assert f"final error {100 * p['final_error_m']:.1f} cm" in line
        assert f"eq 27 sigma x {eq['sigma']['x']:.3f}<0.08 y {eq['sigma']['y']:.3f}<0.08" in line
        assert f"dwell {eq['dwell']}/{eq['dwell_required']}" in line


def test_same_seed_gives_byte_identical_logs(five_pose, tmp_path):
    """Again, and this time not pinned to one CPU and with the services started
    by ``python -m`` (the first run was pinned, its services forked from a fork
    server, by default): where and how the processes run changes nothing in the logs."""
    _, run_dir, _ = five_pose
    proc, again = run(str(tmp_path / "runs"), "--mission", "five_pose", "--cpu", "none", "--no-fork-server")
    assert proc.returncode == 0
    for name in ("telemetry.csv", "sonar.csv", "fixes.csv", "events.jsonl"):
        with open(os.path.join(run_dir, name), "rb") as a, open(os.path.join(again, name), "rb") as b:
            assert a.read() == b.read(), name


def test_a_bad_mission_is_refused_before_anything_starts(tmp_path):
    bad = tmp_path / "bad.pl"
    bad.write_text("mission(bad, []).\ninitial(p1).\n"
                   "phase(p1, pose(9.0, 0.0, 0.0), [time_limit(60)], [reached -> success, timeout -> failure, fault -> failure]).\n"
                   "phase(p2, fly_to_the_moon, [], [reached -> success]).\n")
    runs = str(tmp_path / "runs")
    proc, run_dir = run(runs, "--mission", str(bad))
    assert proc.returncode == 2
    assert run_dir is None, "a run folder was made: something started"
    assert f"{bad}:3:" in proc.stderr and f"{bad}:4:" in proc.stderr, proc.stderr
    assert "fly_to_the_moon" in proc.stderr


def test_a_bad_scenario_key_is_refused_before_anything_starts(tmp_path):
    runs = str(tmp_path / "runs")
    proc, run_dir = run(runs, "--mission", "five_pose", "--set", "plant.m_kg=-3")
    assert proc.returncode == 2 and run_dir is None
    assert "plant.m_kg" in proc.stderr and "must be > 0" in proc.stderr


def test_a_cpu_the_run_may_not_use_is_refused_before_anything_starts(tmp_path):
    runs = str(tmp_path / "runs")
    proc, run_dir = run(runs, "--mission", "five_pose", "--cpu", "4096")
    assert proc.returncode == 2 and run_dir is None
    assert "CPU 4096 is not one this process may use" in proc.stderr


def s_cause(run_dir: str) -> str:
    with open(os.path.join(run_dir, "summary.json"), encoding="utf-8") as fh:
        return json.load(fh)["cause"]


def test_lost_target_takes_recovery_and_abort_path_and_ends_safe(shared_runs):
    proc, run_dir, _ = shared_runs.mission(*LOST_TARGET)
    assert proc.returncode == 1, proc.stdout + proc.stderr
    # the cause is the executive's, and why.json tells what the sonar saw: the last fix
    # before the loss, the gap, and no ping after the failure at 40 s (sonar_fail.toml)
    assert s_cause(run_dir) == "pose1:target_lost"
    with open(os.path.join(run_dir, "why.json"), encoding="utf-8") as fh:
        why = json.load(fh)
    lost = next(i for i in why["items"] if i["phase"] == "pose1" and i["outcome"] == "target_lost")
    fixes = read_csv(os.path.join(run_dir, "fixes.csv"))
    assert lost["last_fix"]["t"] == max(f["t_detect"] for f in fixes if f["t_detect"] <= lost["t"])
    assert lost["fix_gap_s"] == pytest.approx(lost["t"] - lost["last_fix"]["t"])
    assert lost["sector"]["last_ping_t"] < 40.0 <= lost["t"]
    assert why["line"] == lost["text"] and why["line"].startswith("pose1: target lost at")
    with open(os.path.join(run_dir, "summary.json"), encoding="utf-8") as fh:
        s = json.load(fh)
    trail = [(p["name"], p["outcome"]) for p in s["phases"]]
    assert ("pose1", "target_lost") in trail
    names = [n for n, _ in trail]
    assert names.index("recover") > names.index("pose1")
    assert names[-1] == "abort"
    events = read_events(os.path.join(run_dir, "events.jsonl"))
    assert events[-1]["event"] == "mission_end" and events[-1]["outcome"] == "failure"
    assert any(e["event"] == "safe_state" for e in events)
    tel = read_csv(os.path.join(run_dir, "telemetry.csv"))
    last = tel[-1]
    assert all(last[k] == 0.0 for k in ("v_ls", "v_rs", "v_blr", "v_slr", "v_vert")), last
    assert last["depth"] < 0.1          # surfaced (the abort phase surfaces first)
    assert math.isfinite(last["X"])


def test_two_runs_at_once_do_not_clash(tmp_path):
    runs = [str(tmp_path / f"runs{i}") for i in (1, 2)]
    procs = [subprocess.Popen([sys.executable, "-m", "tools.mission", "--runs", r, "--no-figures",
                               "--mission", "station_keep", "--seed", str(i + 1)],
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT,
                              env=child_env()) for i, r in enumerate(runs)]
    outs = [p.communicate(timeout=300) for p in procs]
    assert [p.returncode for p in procs] == [0, 0], outs
    eps, cpus = [], []
    for r in runs:
        run_dir = os.path.realpath(os.path.join(r, "latest"))
        with open(os.path.join(run_dir, "endpoints.json"), encoding="utf-8") as fh:
            eps.append(set(json.load(fh)["endpoints"].values()))
        with open(os.path.join(run_dir, "summary.json"), encoding="utf-8") as fh:
            s = json.load(fh)
        assert s["outcome"] == "success"
        cpus.append(s["cpus"])
    assert not (eps[0] & eps[1]), eps
    # started together, each held its CPU (run/placement.py): never the same one
    assert all(c is not None and len(c) == 1 for c in cpus), cpus
    if len(os.sched_getaffinity(0)) >= 2:
        assert cpus[0] != cpus[1], cpus


def test_screw_voltages_do_not_chatter(five_pose):
    """The boundary layer (eqs 13-17, sat(sigma/phi)) is there against chatter:
    tick-to-tick reversals of the screw voltage by more than 3 V stay rare (a
    limit cycle in the current-estimate gating once flipped the screws between
    about +13 and -10 V every tick, 23 % of the ticks)."""
    _, run_dir, _ = five_pose
    v = [r["v_ls"] for r in read_csv(os.path.join(run_dir, "telemetry.csv"))]
    reversals = sum(1 for a, b, c in zip(v, v[1:], v[2:]) if (b - a) * (c - b) < 0 and abs(b - a) > 3.0)
    assert reversals < 0.05 * len(v), (reversals, len(v))


def test_bind_endpoint_by_transport_and_mode(tmp_path):
    """run.supervisor.bind_endpoint: ipc sockets in the run folder for lockstep
    runs, loopback TCP for real-time ones and for a folder too deep for a Unix
    socket's path; a transport that does not exist is refused."""
    from run.supervisor import IPC_PATH_MAX, bind_endpoint
    run_dir = str(tmp_path)
    assert bind_endpoint(run_dir, "sim", "auto", "lockstep") == f"ipc://{os.path.join(run_dir, 'sim.sock')}"
    assert bind_endpoint(run_dir, "sim", "auto", "realtime") == "tcp://127.0.0.1:*"
    assert bind_endpoint(run_dir, "sim", "tcp", "lockstep") == "tcp://127.0.0.1:*"
    assert bind_endpoint(run_dir, "sim", "ipc", "realtime").startswith("ipc://")
    deep = os.path.join(run_dir, "d" * (IPC_PATH_MAX - len(run_dir)))
    assert len(os.path.join(deep, "sim.sock")) > IPC_PATH_MAX
    assert bind_endpoint(deep, "sim", "ipc", "lockstep") == "tcp://127.0.0.1:*"
    with pytest.raises(ValueError, match="transport 'udp'"):
        bind_endpoint(run_dir, "sim", "udp", "lockstep")
