"""``make console``: services in real time and an ordinary swipl prompt, driven
through its standard input: start a mission in its own thread, query the live
state while it runs, stop it (safe state), quit - and no process is left."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time

import pytest

from bridge.testing import ROOT, child_env

pytestmark = [pytest.mark.process, pytest.mark.mission]

#: The console's queries: wait (polling, up to a minute of wall time, not a
#: fixed sleep) until more than 12 simulated seconds have passed - the
#: station_keep mission is then still diving or searching, far from its end -,
#: read the live state, stop the mission and wait for it to end.
QUERIES = """\
mission_start(station_keep).
between(1, 1200, _), sleep(0.05), vehicle_state(S0), get_dict(t, S0, T0), T0 > 12.0, !.
current_phase(P), format("PHASE ~w~n", [P]).
vehicle_state(S), get_dict(t, S, T), get_dict(depth, S, D), format("STATE ~w ~w~n", [T, D]).
mission_outcome(O1), format("RUNNING ~w~n", [O1]).
mission_stop.
mission_wait(O), format("OUTCOME ~q~n", [O]).
halt.
"""


def test_console_queries_live_state_stops_and_leaves_nothing(tmp_path):
    runs = str(tmp_path / "runs")
    proc = subprocess.run([sys.executable, "-m", "tools.console", "--warp", "10", "--runs", runs],
                          input=QUERIES, capture_output=True, text=True, cwd=ROOT, env=child_env(),
                          timeout=120)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    lines = proc.stdout.splitlines()
    phase = [x for x in lines if x.startswith("PHASE ")]
    assert phase and phase[0].split()[1] not in ("none", ""), proc.stdout
    state = [x.split() for x in lines if x.startswith("STATE ")]
    assert state and float(state[0][1]) > 12.0, proc.stdout          # simulated seconds have passed
    assert any(x == "RUNNING running" for x in lines), proc.stdout + proc.stderr
    outcome = [x for x in lines if x.startswith("OUTCOME ")]
    assert outcome and "failure" in outcome[0] and "abort" in outcome[0], proc.stdout
    # nothing left behind
    run_dir = os.path.join(runs, [d for d in os.listdir(runs) if d.startswith("console-")][0])
    with open(os.path.join(run_dir, "endpoints.json"), encoding="utf-8") as fh:
        pids = json.load(fh)["pids"]
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline and any(os.path.exists(f"/proc/{p}") for p in pids.values()):
        time.sleep(0.05)
    assert not [p for p in pids.values() if os.path.exists(f"/proc/{p}")]
