"""The in-process engine (engine/inproc.py over bridge/inproc.py).

- The in-process bridge keeps the services' own rules: queued requests are
  handled first sent first, a nav that overtakes its tick's sensors is held by
  the execution service's own code until they are handled, deferred replies
  arrive when the service answers (while the group's sockets are served),
  refusals and handler failures come back as ``error``, bad messages are
  refused before anything is handled, and no list is shared between sender
  and receiver.
- ``make mission ENGINE=inproc`` and ``ENGINE=services`` on the same mission,
  scenario and seed write the same bytes: five_pose on paper_tank, and
  lost_target on sonar_fail (the recovery and abort path).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
import time

import pytest

from bridge.client import BridgeRefused, BridgeTimeout, Client
from bridge.inproc import Group
from bridge.schema import SchemaError
from bridge.service import DEFER, Service
from run.testing import ROOT, child_env
from execution.service import serve_level

LOGS = ("telemetry.csv", "sonar.csv", "fixes.csv", "events.jsonl")


def sensors(tick: int) -> dict:
    return {"tick": tick, "t": 0.1 * tick, "psi": 0.0, "r": 0.0, "depth": 0.4, "gyro_valid": True}


def nav(tick: int) -> dict:
    return {"t": 0.1 * tick, "mode": "hold", "X_com": 0.0, "Y_com": 0.0, "psi_com": 0.0, "depth_com": 0.4,
            "fix": False, "fix_t": 0.0, "fix_X": 0.0, "fix_Y": 0.0, "fix_var": 0.0, "phase": "p",
            "Xdot_com": 0.0, "Ydot_com": 0.0, "psidot_com": 0.0, "Xddot_com": 0.0, "Yddot_com": 0.0,
            "psiddot_com": 0.0}


def fill(msg_type: str, **given) -> dict:
    """A reply of ``msg_type`` with every schema field (zeros, first enum value)."""
    from bridge.schema import SCHEMA
    out = {"type": msg_type}
    for k, f in SCHEMA.fields(msg_type).items():
        out[k] = {"float": 0.0, "int": 0, "bool": False, "string": "", "float_list": []}.get(
            f["type"], (f.get("values") or [""])[0])
    out.update(given)
    return out


class RecordingLevel:
    """Stands in for ExecutionLevel under the execution service's own handlers."""

    def __init__(self):
        self.calls = []

    def on_sensors(self, msg):
        self.calls.append(("sensors", msg["tick"]))
        return {k: v for k, v in fill("actuators", t=msg["t"]).items() if k != "type"}

    def on_nav(self, msg):
        self.calls.append(("nav", round(msg["t"] * 10)))
        return {k: v for k, v in fill("estimate", t=msg["t"]).items() if k != "type"}


@pytest.fixture
def trio():
    """World, tactical and execution stand-ins in one group; the execution
    service's real handlers (execution.service.serve_level) on a recording level."""
    world, tac, exe = Service("sim"), Service("tactical"), Service("execution")
    level = RecordingLevel()
    idle = serve_level(exe, level, "lockstep")
    g = Group([world, tac, exe], idles=[(exe, idle)])
    yield g, world, tac, exe, level
    for s in (world, tac, exe):
        s.close()


def test_a_nav_sent_from_a_handler_comes_after_the_ticks_sensors(trio):
    g, world, tac, exe, level = trio
    to_exe = g.client(exe, owner=tac)

    def on_sonar(msg, pending):
        est = to_exe.request("nav", **nav(msg["tick"]))      # as the tactical level does
        assert est["type"] == "estimate"
        return fill("head_command", mode="sector")
    tac.on("sonar", on_sonar)
    to_tac, to_exe_w = g.client(tac, owner=world), g.client(exe, owner=world)
    for k in range(3):
        # the world's order: sonar then sensors sent, then both waited for
        sc = to_tac.send_request("sonar", tick=k, t=0.1 * k, ping_t=[], ping_bearing=[], ping_range=[], ping_psi=[])
        ac = to_exe_w.send_request("sensors", **sensors(k))
        assert level.calls[-1:] != [("sensors", k)]           # nothing is handled before a wait
        assert to_exe_w.wait_reply(ac, serve=world)["type"] == "actuators"
        assert to_tac.wait_reply(sc, serve=world)["mode"] == "sector"
    assert level.calls == [(kind, k) for k in range(3) for kind in ("sensors", "nav")]


def test_a_nav_that_overtakes_the_sensors_is_held_by_the_execution_service(trio):
    g, world, tac, exe, level = trio
    c = g.client(exe, owner=world)
    nc = c.send_request("nav", **nav(1))
    sc = c.send_request("sensors", **sensors(1))
    est = c.wait_reply(nc, serve=world)       # the nav is answered only once the sensors were handled
    assert est["type"] == "estimate" and sc.reply is not None
    assert level.calls == [("sensors", 1), ("nav", 1)]


def test_a_deferred_reply_comes_when_a_socket_request_releases_it(trio):
    g, world, tac, exe, level = trio
    held = []
    tac.on("sonar", lambda msg, pending: held.append(pending) or DEFER)

    def on_status(msg, pending):               # a request over the socket answers the held one
        tac.reply(held.pop(), fill("head_command", mode="continuous"))
        return fill("sim_status", reason="released")
    tac.on("status", on_status)
    got = []

    def peer():
        time.sleep(0.1)
        with Client(tac.endpoint, timeout_s=10.0, retries=0) as cl:
            got.append(cl.request("status"))
    th = threading.Thread(target=peer, daemon=True)
    th.start()
    to_tac = g.client(tac, owner=world, timeout_s=10.0)
    call = to_tac.send_request("sonar", tick=0, t=0.0, ping_t=[], ping_bearing=[], ping_range=[], ping_psi=[])
    assert to_tac.wait_reply(call, serve=world)["mode"] == "continuous"
    th.join(10.0)
    assert got and got[0]["reason"] == "released"


def test_a_reply_of_the_wrong_type_becomes_an_internal_error_both_ways(trio):
    """A handler that answers with a valid message of another type than the
    schema's reply: the caller gets an ``error`` naming both types, in-process
    and over the socket alike (`Service.reply`), and the service goes on."""
    g, world, tac, exe, level = trio
    tac.on("sonar", lambda msg, pending: fill("sim_status", reason="not a head_command"))
    tac.on("status", lambda msg, pending: fill("head_command", mode="sector"))
    with pytest.raises(BridgeRefused, match="internal error: reply type 'sim_status' does not answer sonar"):
        g.client(tac, owner=world).request("sonar", tick=0, t=0.0, ping_t=[], ping_bearing=[], ping_range=[],
                                           ping_psi=[])
    got = []

    def peer():
        with Client(tac.endpoint, timeout_s=10.0, retries=0) as cl:
            try:
                cl.request("status")
            except BridgeRefused as exc:
                got.append(str(exc))
    th = threading.Thread(target=peer, daemon=True)
    th.start()
    deadline = time.monotonic() + 30.0
    while th.is_alive() and time.monotonic() < deadline:
        g.poll(50)
    th.join(1.0)
    assert got and "internal error: reply type 'head_command' does not answer status" in got[0], got
    tac.on("sonar", lambda msg, pending: fill("head_command", mode="sector"))      # and it goes on
    assert g.client(tac, owner=world).request("sonar", tick=1, t=0.1, ping_t=[], ping_bearing=[], ping_range=[],
                                              ping_psi=[])["mode"] == "sector"


def test_a_reply_held_for_ever_times_out(trio):
    g, world, tac, exe, level = trio
    tac.on("sonar", lambda msg, pending: DEFER)
    to_tac = g.client(tac, owner=world, timeout_s=0.2)
    t0 = time.monotonic()
    with pytest.raises(BridgeTimeout):
        to_tac.request("sonar", tick=0, t=0.0, ping_t=[], ping_bearing=[], ping_range=[], ping_psi=[],
                       serve=world)
    assert time.monotonic() - t0 >= 0.2


def test_refusals_failures_and_bad_messages(trio):
    g, world, tac, exe, level = trio
    c = g.client(tac, owner=world)

    def bad_field(msg, pending):
        raise ValueError("no such pose")
    tac.on("sonar", bad_field)
    with pytest.raises(BridgeRefused, match="no such pose"):
        c.request("sonar", tick=0, t=0.0, ping_t=[], ping_bearing=[], ping_range=[], ping_psi=[])
    tac.on("sonar", lambda msg, pending: {"type": "head_command", "mode": "sector"})   # fields missing
    with pytest.raises(BridgeRefused, match="internal error"):
        c.request("sonar", tick=0, t=0.0, ping_t=[], ping_bearing=[], ping_range=[], ping_psi=[])
    assert tac.rejected == 1
    with pytest.raises(BridgeRefused, match="does not handle"):
        g.client(exe, owner=world).request("sonar", tick=0, t=0.0, ping_t=[], ping_bearing=[], ping_range=[],
                                           ping_psi=[])
    # a request that does not conform is refused before anything is queued, as on the wire
    with pytest.raises(SchemaError) as e:
        c.send_request("sonar", tick=0, t=float("nan"), ping_t=[], ping_bearing=[], ping_range=[], ping_psi=[])
    assert e.value.field == "t" and not g.queue
    with pytest.raises(SchemaError):
        c.send_request("sonar", tick=0, t=0.0, ping_t=[], ping_bearing=[], ping_range=[])
    assert not g.queue


def test_no_list_is_shared_and_ints_become_floats_as_off_the_wire(trio):
    g, world, tac, exe, level = trio
    seen = []
    tac.on("sonar", lambda msg, pending: seen.append(msg) or fill("head_command"))
    pings = [0.25, 0.5]
    g.client(tac, owner=world).request("sonar", tick=0, t=0, ping_t=pings, ping_bearing=[1, 2],
                                       ping_range=[1.0, 0.0], ping_psi=[0.0, 0.0])
    msg = seen[0]
    assert msg["ping_t"] == pings and msg["ping_t"] is not pings
    assert type(msg["t"]) is float and [type(b) for b in msg["ping_bearing"]] == [float, float]
    pings.append(9.0)
    assert msg["ping_t"] == [0.25, 0.5]


# -- whole missions: the two engines write the same bytes -----------------------------

@pytest.mark.process
@pytest.mark.mission
@pytest.mark.parametrize("mission, extra, status", [
    ("five_pose", [], 0),
    ("lost_target", ["--scenario", "sonar_fail"], 1),
])
def test_both_engines_write_the_same_bytes(shared_runs, mission, extra, status):
    """The services' run is the session's default run of the mission
    (conftest.py `shared_runs`; tests/test_mission_e2e.py reads it too), the
    in-process one with ``--engine inproc``."""
    dirs = {}
    for engine, args in (("services", ()), ("inproc", ("--engine", "inproc"))):
        proc, dirs[engine], _ = shared_runs.mission("--mission", mission, *extra, *args)
        assert dirs[engine] is not None and proc.returncode == status, proc.stdout + proc.stderr
    with open(os.path.join(dirs["services"], "endpoints.json"), encoding="utf-8") as fh:
        assert sorted(json.load(fh)["pids"]) == ["execution", "sim", "strategic", "tactical"]
    for name in LOGS:
        with open(os.path.join(dirs["services"], name), "rb") as fa, open(os.path.join(dirs["inproc"], name), "rb") as fb:
            a, b = fa.read(), fb.read()
        assert a and a == b, name
    with open(os.path.join(dirs["inproc"], "endpoints.json"), encoding="utf-8") as fh:
        eps = json.load(fh)
    # one Python process with the three levels' sockets, and the strategic level
    assert sorted(eps["pids"]) == ["engine", "strategic"]
    assert {"sim", "tactical", "execution", "engine"} <= set(eps["endpoints"])
    with open(os.path.join(dirs["inproc"], "summary.json"), encoding="utf-8") as fh:
        s = json.load(fh)
    assert s["exit_codes"] == {"engine": 0, "strategic": status}
    if mission == "lost_target":
        trail = [(p["name"], p["outcome"]) for p in s["phases"]]
        assert ("pose1", "target_lost") in trail and trail[-1][0] == "abort", trail
    assert not [f for f in os.listdir(dirs["inproc"]) if f.endswith(".sock")]


@pytest.mark.process
def test_the_inproc_engine_refuses_real_time_before_anything_starts(tmp_path):
    runs = tmp_path / "runs"
    proc = subprocess.run([sys.executable, "-m", "tools.mission", "--runs", str(runs), "--no-figures",
                           "--engine", "inproc", "--mode", "realtime"],
                          capture_output=True, text=True, cwd=ROOT, env=child_env(), timeout=120)
    assert proc.returncode == 2 and "lockstep only" in proc.stderr, proc.stderr
    assert not runs.exists() or not [d for d in os.listdir(runs) if d != "latest"]


def test_regress_names_the_logs_that_differ(tmp_path):
    from tools.regress import ENGINE_LOGS, engines_differ
    a, b = tmp_path / "a", tmp_path / "b"
    for d in (a, b):
        d.mkdir()
        for name in ENGINE_LOGS:
            (d / name).write_text("t\n0.1\n")
    assert engines_differ(str(a), str(b)) == []
    (b / "fixes.csv").write_text("t\n0.2\n")
    (a / "sonar.csv").unlink()
    assert engines_differ(str(a), str(b)) == ["sonar.csv", "fixes.csv"]
