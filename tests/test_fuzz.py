"""Every service endpoint fuzzed while a mission runs (hypothesis).

A five_pose mission runs in lockstep, held by the test: a gate between the
world and the execution level (`TickGate`) lets one tick through per fuzzed
request, so the run waits for the fuzzer instead of racing it. Hypothesis
sends the world, tactical and execution services random bytes, truncated and
huge frames, JSON of the wrong shape, messages of every declared type with a
field dropped, added or given a wrong, NaN or infinite value, extra frames,
and replayed and out-of-order sequence numbers. Every request must get an
``error`` reply (only harmless valid requests - ping, stats, state_query - are
answered normally), each service's ``rejected`` counter must count them, and
the mission, let go at the end, must still complete.

The gate holds the world's tick at its ``sensors`` request, so the world
ticks with requests and replies here (``PHOENIX_RING=0``): the lockstep
ring's one-way messages are fuzzed in tests/test_ring.py.

The examples are the same every run (``derandomize``) and a failure is
reported as found, without shrinking, so that a failing run ends soon.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time

import pytest
import zmq
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st

from run.children import child_env
from run.launcher import Launcher
from sim.service import RING_ENV
from bridge.schema import SCHEMA, SchemaError, validate
from bridge.service import DEFAULT_BIND
from run.supervisor import EXIT_SUCCESS, resolve_mission, strategic_argv, tank_arg

pytestmark = [pytest.mark.process, pytest.mark.mission]

HARMLESS = {"ping", "stats", "state_query"}
SERVICES = ("sim", "tactical", "execution")

SAMPLE = {"float": 0.5, "int": 3, "bool": True, "string": "x", "float_list": [0.1, 0.2]}


def valid_message(mtype: str, seq: int = 1) -> dict:
    msg = {"type": mtype, "seq": seq}
    for name, spec in SCHEMA.types[mtype]["fields"].items():
        msg[name] = spec["values"][0] if spec["type"] == "enum" else SAMPLE[spec["type"]]
    return msg


json_scalar = st.one_of(st.none(), st.booleans(), st.integers(-2**70, 2**70),
                        st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=40))
json_value = st.recursive(json_scalar, lambda ch: st.lists(ch, max_size=4)
                          | st.dictionaries(st.text(max_size=8), ch, max_size=4), max_leaves=12)


@st.composite
def mutated(draw):
    msg = valid_message(draw(st.sampled_from(sorted(SCHEMA.types))), draw(st.integers(0, 10**6)))
    fields = [k for k in msg if k not in ("type", "seq")]
    how = draw(st.sampled_from(["drop", "add", "retype", "nan", "inf", "seq", "type"]))
    if how == "drop" and fields:
        del msg[draw(st.sampled_from(fields))]
    elif how == "add":
        msg[draw(st.text(min_size=1, max_size=8))] = draw(json_value)
    elif how == "retype" and fields:
        msg[draw(st.sampled_from(fields))] = draw(json_value)
    elif how in ("nan", "inf") and fields:
        msg[draw(st.sampled_from(fields))] = float("nan") if how == "nan" else float("-inf")
    elif how == "seq":
        msg["seq"] = draw(json_value)
    else:
        msg["type"] = draw(json_value)
    return json.dumps(msg, allow_nan=True).encode()


@st.composite
def truncated(draw):
    data = json.dumps(valid_message(draw(st.sampled_from(sorted(SCHEMA.types))))).encode()
    return data[: draw(st.integers(0, len(data) - 1))]


payloads = st.one_of(
    st.binary(max_size=600),
    st.just(b"{" * 70000),
    st.just(json.dumps({"type": "ping", "seq": 1, "pad": "y" * 70000}).encode()),
    json_value.map(lambda v: json.dumps(v, allow_nan=True).encode()),
    mutated(),
    truncated(),
)


def is_harmful(payload: bytes) -> bool:
    """A payload that is a valid request the services would act on."""
    try:
        msg = validate(json.loads(payload.decode()))
    except (SchemaError, ValueError, UnicodeDecodeError, RecursionError):
        return False
    return msg["type"] not in HARMLESS


#: How long the world waits for a level's answer to one tick in the held run,
#: wall s (the gate holds each tick between two fuzzed requests).
HELD_PEER_TIMEOUT_S = 120.0
#: Longest wait for one message through the gate, wall s.
GATE_WAIT_S = 60.0
#: Longest wall time the mission may take once let go, s.
FREE_RUN_S = 300.0


class TickGate:
    """Between the world and the execution level: the world's ``sensors``
    request goes on to the execution level at once, and its ``actuators``
    reply is held until `advance`, so that the world (which waits for that
    reply before it integrates) makes one tick per `advance`. The tactical
    level's ``nav`` of the held tick is answered as usual (the execution level
    has its sensors). A plain ROUTER/DEALER relay of the frames otherwise.
    """

    def __init__(self, ctx: zmq.Context, execution_endpoint: str):
        self.front = ctx.socket(zmq.ROUTER)          # the world connects here
        self.front.setsockopt(zmq.LINGER, 0)
        port = self.front.bind_to_random_port("tcp://127.0.0.1")
        self.endpoint = f"tcp://127.0.0.1:{port}"
        self.back = ctx.socket(zmq.DEALER)           # to the execution level
        self.back.setsockopt(zmq.LINGER, 0)
        self.back.connect(execution_endpoint)
        self.held = None
        self.ticks = 0

    def advance(self, wait_s: float = GATE_WAIT_S) -> bool:
        """Release the held reply, pass the world's next request on and hold
        its reply; False when the world sent no request within ``wait_s``."""
        if self.held is not None:
            self.front.send_multipart(self.held)
            self.held = None
            self.ticks += 1
        if not self.front.poll(int(wait_s * 1000)):
            return False
        self.back.send_multipart(self.front.recv_multipart())
        assert self.back.poll(int(GATE_WAIT_S * 1000)), "the execution level did not answer a tick"
        self.held = self.back.recv_multipart()
        return True

    def close(self) -> None:
        self.front.close()
        self.back.close()


@pytest.fixture(scope="module")
def live_mission(tmp_path_factory):
    """five_pose in lockstep with its world behind a `TickGate`: (strategic
    process, fuzzing sockets per service, counts of refused requests sent,
    endpoints, gate, run folder). Started as run/supervisor.py starts a run,
    loopback TCP, not pinned."""
    from sim.scenario import load_scenario
    run_dir = str(tmp_path_factory.mktemp("held_run"))
    # the world's requests and replies, which the gate holds (module docstring)
    launcher = Launcher(run_dir, zygote=None, env={**child_env(), RING_ENV: "0"})
    ctx = zmq.Context()
    gate = None
    socks = {}
    try:
        py = sys.executable
        eps = launcher.start_services({
            "execution": [py, "-m", "execution.service", "--run-dir", run_dir, "--bind", DEFAULT_BIND],
            "tactical": [py, "-m", "tactical.service", "--bind", DEFAULT_BIND],
            "sim": [py, "-m", "sim.service", "--scenario", "paper_tank", "--seed", "1", "--run-dir", run_dir,
                    "--bind", DEFAULT_BIND, "--peer-timeout-s", str(HELD_PEER_TIMEOUT_S)]
        })
        gate = TickGate(ctx, eps["execution"])
        launcher.request("sim", "peers", execution=gate.endpoint, tactical=eps["tactical"])
        launcher.request("tactical", "peers", execution=eps["execution"], tactical=eps["tactical"])
        mission = resolve_mission("five_pose")
        strat = launcher.spawn("strategic", strategic_argv(
            mission, tank_arg(load_scenario("paper_tank")), "--tactical", eps["tactical"], "--run-dir", run_dir),
            stdout=subprocess.DEVNULL)
        launcher.request("sim", "start", mode="lockstep", warp=1.0, max_sim_time_s=3000.0)
        assert gate.advance(), "the world did not start ticking"
        for name in SERVICES:
            s = ctx.socket(zmq.DEALER)
            s.setsockopt(zmq.LINGER, 0)
            s.connect(eps[name])
            socks[name] = s
        sent = {name: 0 for name in SERVICES}
        yield strat, socks, sent, eps, gate, run_dir
    finally:
        for s in socks.values():
            s.close()
        if gate is not None:
            gate.close()
        launcher.stop_all(grace_s=2.0)
        ctx.term()


def exchange(sock, frames: list, timeout_ms: int = 3000) -> dict:
    sock.send_multipart(frames)
    assert sock.poll(timeout_ms), "no reply: the service did not answer"
    reply = sock.recv_multipart()
    return json.loads(reply[-1])


@settings(max_examples=300, deadline=None, derandomize=True, database=None,
          phases=(Phase.explicit, Phase.generate),
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much,
                                 HealthCheck.function_scoped_fixture])
@given(service=st.sampled_from(SERVICES), payload=payloads, extra=st.lists(st.binary(max_size=8), max_size=2))
def test_fuzzed_requests_get_error_replies(live_mission, service, payload, extra):
    _, socks, sent, _, gate, _ = live_mission
    assert gate.advance(), "the world stopped ticking"      # one tick of the mission per example
    if is_harmful(payload):
        return                          # a valid command would legitimately change the mission
    reply = exchange(socks[service], [b"", *extra, payload])
    harmless_valid = False
    try:
        harmless_valid = validate(json.loads(payload.decode()))["type"] in HARMLESS
    except (SchemaError, ValueError, UnicodeDecodeError, RecursionError):
        pass
    if not harmless_valid:
        assert reply["type"] == "error", (payload[:80], reply)
        assert reply["reason"]
        sent[service] += 1


def test_replayed_and_out_of_order_sequence_numbers(live_mission):
    _, socks, sent, _, gate, _ = live_mission
    s = socks["tactical"]
    base = 10**9                     # above anything the fuzzer used on this socket
    seqs = [base, base + 1, base + 1, base - 5, base + 2]
    kinds = []
    for q in seqs:
        assert gate.advance()
        kinds.append(exchange(s, [b"", json.dumps({"type": "ping", "seq": q}).encode()])["type"])
    assert kinds == ["pong", "pong", "error", "error", "pong"]
    sent["tactical"] += 2


def stats(sock, seq: int) -> dict:
    reply = exchange(sock, [b"", json.dumps({"type": "stats", "seq": seq}).encode()])
    assert reply["type"] == "service_stats", reply
    return reply


def test_rejected_counters_count_every_refused_request(live_mission):
    """Each service's ``rejected`` counter: at least what the fuzzer had
    refused, and exactly one more for each of five garbage requests (the run's
    own traffic to it is valid)."""
    _, socks, sent, _, gate, _ = live_mission
    for name in SERVICES:
        before = stats(socks[name], 2 * 10**9)
        assert before["rejected"] >= sent[name], (name, before, sent)
        for _ in range(5):
            assert gate.advance()
            assert exchange(socks[name], [b"", b"\xff not json"])["type"] == "error"
        after = stats(socks[name], 2 * 10**9 + 1)
        assert after["rejected"] - before["rejected"] == 5, (name, before, after)


def test_the_mission_still_completes(live_mission):
    strat, _, _, _, gate, run_dir = live_mission
    assert gate.held is not None            # the run is held in a tick until now
    deadline = time.monotonic() + FREE_RUN_S
    while strat.poll() is None and time.monotonic() < deadline:
        gate.advance(wait_s=0.2)            # let it go: every tick through at once
    assert strat.poll() == EXIT_SUCCESS, f"strategic level: {strat.poll()}"
    with open(os.path.join(run_dir, "events.jsonl"), encoding="utf-8") as fh:
        ends = [e for e in map(json.loads, fh) if e.get("event") == "mission_end"]
    assert [e["outcome"] for e in ends] == ["success"], ends
