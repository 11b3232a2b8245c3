"""Every service endpoint fuzzed while a mission runs (hypothesis).

A five_pose mission runs in real time (warp 15) while hypothesis sends the
world, tactical and execution services random bytes, truncated and huge
frames, JSON of the wrong shape, messages of every declared type with a
field dropped, added or given a wrong, NaN or infinite value, extra frames,
and replayed and out-of-order sequence numbers. Every request must get an
``error`` reply (only harmless valid requests - ping, stats, state_query - are
answered normally), each service's ``rejected`` counter must count them, and
the mission must still complete.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time

import pytest
import zmq
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from bridge.schema import SCHEMA, SchemaError, validate
from bridge.testing import ROOT, child_env
from tests.guidance_pending import ALLOW_CONTACTS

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


@pytest.fixture(scope="module")
def live_mission(tmp_path_factory):
    runs = str(tmp_path_factory.mktemp("runs"))
    proc = subprocess.Popen([sys.executable, "-m", "tools.mission", "--runs", runs, "--no-figures",
                             "--mode", "realtime", "--warp", "15",
                             *ALLOW_CONTACTS],        # guidance_pending (tests/guidance_pending.py)
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT,
                            env=child_env())
    deadline = time.monotonic() + 60
    endpoints = None
    while time.monotonic() < deadline and endpoints is None:
        for d in (os.listdir(runs) if os.path.isdir(runs) else []):
            try:
                with open(os.path.join(runs, d, "endpoints.json"), encoding="utf-8") as fh:
                    eps = json.load(fh)["endpoints"]
                if all(s in eps for s in SERVICES):
                    endpoints = eps
            except (OSError, ValueError):
                pass
        time.sleep(0.05)
    assert endpoints, "mission did not start"
    ctx = zmq.Context()
    socks = {}
    for name in SERVICES:
        s = ctx.socket(zmq.DEALER)
        s.setsockopt(zmq.LINGER, 0)
        s.connect(endpoints[name])
        socks[name] = s
    sent = {name: 0 for name in SERVICES}
    yield proc, socks, sent, endpoints
    for s in socks.values():
        s.close()
    ctx.term()
    if proc.poll() is None:
        proc.kill()


def exchange(sock, frames: list, timeout_ms: int = 3000) -> dict:
    sock.send_multipart(frames)
    assert sock.poll(timeout_ms), "no reply: the service did not answer"
    reply = sock.recv_multipart()
    return json.loads(reply[-1])


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                  HealthCheck.filter_too_much])
@given(service=st.sampled_from(SERVICES), payload=payloads, extra=st.lists(st.binary(max_size=8), max_size=2))
def test_fuzzed_requests_get_error_replies(live_mission, service, payload, extra):
    proc, socks, sent, _ = live_mission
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
    _, socks, sent, _ = live_mission
    s = socks["tactical"]
    base = 10**9                     # above anything the fuzzer used on this socket
    seqs = [base, base + 1, base + 1, base - 5, base + 2]
    kinds = [exchange(s, [b"", json.dumps({"type": "ping", "seq": q}).encode()])["type"] for q in seqs]
    assert kinds == ["pong", "pong", "error", "error", "pong"]
    sent["tactical"] += 2


def test_rejected_counters_and_the_mission_still_completes(live_mission):
    proc, socks, sent, _ = live_mission
    assert sum(sent.values()) > 100
    for name in SERVICES:
        st_reply = exchange(socks[name], [b"", json.dumps({"type": "stats", "seq": 2 * 10**9}).encode()])
        assert st_reply["type"] == "service_stats"
        assert st_reply["rejected"] >= sent[name], (name, st_reply, sent)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 0, out + err
    assert "SUCCESS" in out
