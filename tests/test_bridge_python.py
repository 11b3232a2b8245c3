"""Python side of the bridge: schema checks, a live service refusing every kind
of malformed message and going on, and the Lazy Pirate client against an
absent, slow and restarting peer."""

from __future__ import annotations

import json
import math
import signal
import time

import pytest
import zmq

from bridge import schema
from bridge.client import BridgeRefused, BridgeTimeout, Client
from conftest import start_service, stop

STATE_FIELDS = set(schema.SCHEMA.fields("state"))


def raw_request(endpoint: str, payload: bytes, timeout_ms: int = 3000) -> dict:
    """Send raw bytes on a fresh REQ socket and decode the JSON reply."""
    ctx = zmq.Context()
    s = ctx.socket(zmq.REQ)
    s.setsockopt(zmq.LINGER, 0)
    s.connect(endpoint)
    try:
        s.send(payload)
        assert s.poll(timeout_ms), "service did not reply"
        return json.loads(s.recv())
    finally:
        s.close()
        ctx.term()


# -- schema ----------------------------------------------------------------

def test_every_type_has_fields_with_known_types_and_units_documented():
    for name, spec in schema.SCHEMA.types.items():
        assert "doc" in spec and "sender" in spec, name
        for fname, f in spec["fields"].items():
            assert f["type"] in {"float", "int", "bool", "string", "enum", "float_list"}
            assert f.get("doc"), f"{name}.{fname} has no doc"
            if f["type"] in ("float", "float_list"):
                assert "unit" in f or "rad" in f["doc"] or name in ("start",), f"{name}.{fname}: no unit"


def test_declared_replies_exist():
    for name, spec in schema.SCHEMA.types.items():
        if "reply" in spec:
            assert spec["reply"] in schema.SCHEMA.types


def good_state(seq=1):
    return {"type": "state", "seq": seq, "t": 1.0, "action": "idle", "sonar_mode": "off",
            "X_hat": 0.0, "Y_hat": 0.0, "psi": 0.0, "r": 0.0, "depth": 0.0,
            "X_v": 0.0, "Y_v": 0.0, "last_fix_t": -1.0, "fixes": 0, "fault": ""}


@pytest.mark.parametrize("mutate, field", [
    (lambda m: m.pop("psi"), "psi"),
    (lambda m: m.update(extra=1), "extra"),
    (lambda m: m.update(psi="0.1"), "psi"),
    (lambda m: m.update(psi=math.nan), "psi"),
    (lambda m: m.update(psi=math.inf), "psi"),
    (lambda m: m.update(fixes=1.5), "fixes"),
    (lambda m: m.update(fixes=True), "fixes"),
    (lambda m: m.update(type="nonsense"), "type"),
    (lambda m: m.update(seq=-1), "seq"),
    (lambda m: m.update(fault="x" * 1000), "fault"),
])
def test_validate_names_the_field(mutate, field):
    m = good_state()
    mutate(m)
    with pytest.raises(schema.SchemaError) as ei:
        schema.validate(m)
    assert ei.value.field == field


def test_compiled_check_accepts_only_what_the_field_checks_accept_unchanged():
    """bridge/_schemacheck.c (built by ``make setup``) against the per-field
    checks of bridge.schema: over random valid messages of every type and
    one-field mutations of them (missing, extra, each wrong kind, NaN,
    infinities, overlong strings and lists, ints in float fields, bad seq),
    whatever the compiled check accepts the field checks accept too and
    leave unchanged; every valid message takes the compiled path; and the
    refused ones get the field checks' error (validate raises as before)."""
    import random

    from bridge import _schemacheck

    assert schema._accept is _schemacheck.accept
    rng = random.Random(3)
    sch = schema.SCHEMA
    bad_values = [None, True, 1, -1, 2 ** 70, 1.5, math.nan, math.inf, -math.inf, "x", "off",
                  "x" * (sch.max_string + 1), [], [1.0, math.nan], [1.0, 2], [0.5] * (sch.max_list + 1),
                  {"a": 1}, [[1.0]], 1e308, (1.0,)]

    def good(spec):
        out = {}
        for name, f in spec["fields"].items():
            out[name] = {"float": lambda: rng.uniform(-1e3, 1e3),
                         "int": lambda: rng.randint(0, 10 ** 6),
                         "bool": lambda: rng.random() < 0.5,
                         "string": lambda: rng.choice(["", "pose1", "a,b", "x" * sch.max_string]),
                         "enum": lambda: rng.choice(f.get("values", [""])),
                         "float_list": lambda: [rng.uniform(-4.0, 4.0) for _ in range(rng.randint(0, 3))],
                         }[f["type"]]()
        return out

    accepted_bad = refused = 0
    for _ in range(300):
        for mtype, spec in sch.types.items():
            fast = schema._FAST[mtype]
            msg = {"type": mtype, "seq": rng.randint(0, 99), **good(spec)}
            assert schema._accept(msg, *fast), msg
            assert schema.validate(msg) is msg
            variants = [{**msg, "seq": bad} for bad in (-1, 1.0, True, None)]
            for name in spec["fields"]:
                variants += [{**msg, name: bad} for bad in rng.sample(bad_values, 5)]
                variants.append({k: v for k, v in msg.items() if k != name})
            variants.append({**msg, "extra": 1.0})
            for m in variants:
                try:
                    expected = schema._validate_fields(m, sch)
                except schema.SchemaError:
                    expected = None
                if schema._accept(m, *fast):
                    accepted_bad += 1
                    assert expected == m and all(type(expected[k]) is type(m[k]) for k in m), m
                else:
                    refused += 1
                    if expected is None:
                        with pytest.raises(schema.SchemaError):
                            schema.validate(m)
                    else:                      # normalised (an int in a float field)
                        assert schema.validate(m) == expected
    # bad values that a field takes as they are (1.5 in a float field, True in a
    # bool field, "off" in an enum that has it) were met, and many refusals
    assert accepted_bad > 0 and refused > 100 * len(sch.types)


def test_decode_refuses_nan_literal_and_non_json_and_oversize():
    with pytest.raises(schema.SchemaError, match="non-finite"):
        schema.decode(json.dumps(good_state()).replace('"psi": 0.0', '"psi": NaN').encode())
    with pytest.raises(schema.SchemaError, match="not JSON"):
        schema.decode(b"{not json")
    with pytest.raises(schema.SchemaError, match="exceeds"):
        schema.decode(b" " * (schema.SCHEMA.max_message_bytes + 1))
    with pytest.raises(schema.SchemaError, match="UTF-8"):
        schema.decode(b"\xff\xfe")


def test_encode_decode_round_trip_is_exact():
    m = good_state()
    m["psi"] = 0.1 + 0.2          # a float with a long repr
    assert schema.decode(schema.encode(m)) == m


# -- a live service ----------------------------------------------------------

MALFORMED = [
    (b"not json at all", "not JSON"),
    (b"[1, 2, 3]", "not a JSON object"),
    (json.dumps({"type": "warp_drive", "seq": 1}).encode(), "unknown message type"),
    (json.dumps({"type": "ping"}).encode(), "seq"),
    (json.dumps({"type": "ping", "seq": 2, "bogus": 1}).encode(), "unexpected field"),
    (json.dumps({"type": "sensors", "seq": 3, "tick": 1, "t": 0.1, "psi": "north",
                 "r": 0.0, "depth": 0.0}).encode(), "expected a number"),
    (b'{"type": "sensors", "seq": 4, "tick": 1, "t": 0.1, "psi": NaN, "r": 0.0, "depth": 0.0}',
     "non-finite"),
    (b'{"type": "sensors", "seq": 5, "tick": 1, "t": 0.1, "psi": Infinity, "r": 0.0, "depth": 0.0}',
     "non-finite"),
    (json.dumps({"type": "ping", "seq": 6, "pad": "x" * 70000}).encode(), "exceeds"),
    (json.dumps({"type": "sensors", "seq": 7, "tick": 1, "t": 0.1, "psi": 0.0, "r": 0.0,
                 "depth": 0.0, "gyro_valid": True}).encode(), "does not handle"),
]


@pytest.mark.process
def test_live_service_refuses_each_malformed_message_and_goes_on(echo_service):
    proc, ep = echo_service
    for payload, expect in MALFORMED:
        reply = raw_request(ep, payload)
        assert reply["type"] == "error", payload[:60]
        assert expect in reply["reason"], (expect, reply)
        # and the service still answers a good request
        with Client(ep, timeout_s=30.0, retries=0) as c:       # far longer than the delay
            assert c.request("ping")["type"] == "pong"
    assert proc.poll() is None


@pytest.mark.process
def test_error_reply_echoes_seq_of_a_parsable_request(echo_service):
    _, ep = echo_service
    reply = raw_request(ep, json.dumps({"type": "ping", "seq": 41, "bogus": 1}).encode())
    assert reply["seq"] == 41 and reply["field"] == "bogus"


@pytest.mark.process
def test_client_raises_refused_on_error_reply(echo_service):
    _, ep = echo_service
    with Client(ep, timeout_s=2.0, retries=0) as c:
        with pytest.raises(BridgeRefused) as ei:
            c.request("sensors", tick=0, t=0.0, psi=0.0, r=0.0, depth=0.0, gyro_valid=True)
        assert "does not handle" in ei.value.reason


def test_client_refuses_to_send_an_invalid_request():
    with Client("tcp://127.0.0.1:9", timeout_s=0.1, retries=0) as c:
        with pytest.raises(schema.SchemaError):
            c.request("sensors", tick=0, t=0.0, psi=math.nan, r=0.0, depth=0.0)


@pytest.mark.process
def test_state_round_trip_has_every_field(echo_service):
    _, ep = echo_service
    with Client(ep) as c:
        reply = c.request("state_query")
    assert set(reply) - {"type", "seq"} == STATE_FIELDS


# -- Lazy Pirate -------------------------------------------------------------

@pytest.mark.process
def test_absent_peer_times_out_after_all_tries(tmp_path):
    endpoint = f"ipc://{tmp_path}/nobody.sock"     # nothing ever binds it
    t0 = time.monotonic()
    with Client(endpoint, timeout_s=0.1, retries=2) as c:
        with pytest.raises(BridgeTimeout) as ei:
            c.request("ping")
    assert ei.value.tries == 3
    assert time.monotonic() - t0 >= 0.25     # 3 tries of 0.1 s (poll rounds to ms)


@pytest.mark.process
def test_slow_peer_times_out_then_succeeds_with_longer_timeout():
    proc, ep = start_service("bridge.echo_service", "--delay-s", "0.4")
    try:
        with Client(ep, timeout_s=0.1, retries=1) as c:
            with pytest.raises(BridgeTimeout):
                c.request("ping")
        with Client(ep, timeout_s=30.0, retries=0) as c:       # far longer than the delay
            assert c.request("ping")["type"] == "pong"
    finally:
        stop(proc)


@pytest.mark.process
def test_peer_restart_is_survived_by_retry():
    proc, ep = start_service("bridge.echo_service")
    c = Client(ep, timeout_s=0.3, retries=200)    # tries for a minute: a loaded machine starts it slowly
    try:
        assert c.request("ping")["type"] == "pong"
        stop(proc)
        proc, ep2 = start_service("bridge.echo_service", "--bind", ep)
        assert ep2 == ep
        assert c.request("ping")["type"] == "pong"
    finally:
        c.close()
        stop(proc)


@pytest.mark.process
def test_service_exits_cleanly_on_sigterm_and_sigint():
    for sig in (signal.SIGTERM, signal.SIGINT):
        proc, _ = start_service("bridge.echo_service")
        proc.send_signal(sig)
        assert proc.wait(5) == 0


@pytest.mark.process
def test_replayed_and_out_of_order_seq_are_refused_and_counted(echo_service):
    _, ep = echo_service
    ctx = zmq.Context()
    s = ctx.socket(zmq.REQ)
    s.setsockopt(zmq.LINGER, 0)
    s.connect(ep)
    try:
        replies = []
        for seq in (5, 6, 6, 3, 7):       # 6 replayed, 3 out of order
            s.send(json.dumps({"type": "ping", "seq": seq}).encode())
            assert s.poll(3000)
            replies.append(json.loads(s.recv()))
    finally:
        s.close()
        ctx.term()
    assert [r["type"] for r in replies] == ["pong", "pong", "error", "error", "pong"]
    assert "replayed or out-of-order" in replies[2]["reason"] and replies[2]["field"] == "seq"
    with Client(ep) as c:
        st = c.request("stats")
    assert st["rejected"] == 2 and st["handled"] >= 3


def test_run_log_csv_quotes_text_and_reads_back(tmp_path):
    from run.runlog import CsvLog
    from run.report import read_csv
    log = CsvLog(str(tmp_path / "t.csv"), ["t", "phase", "fault"])
    log.write({"t": 0.1 + 0.2, "phase": "pose1", "fault": 'gyro: frozen (psi, r "stuck")'})
    log.close()
    rows = read_csv(str(tmp_path / "t.csv"))
    assert rows == [{"t": 0.1 + 0.2, "phase": "pose1", "fault": 'gyro: frozen (psi, r "stuck")'}]


def test_csv_row_fast_path_writes_exactly_what_repr_writes(tmp_path):
    """A CSV row's floats go through one orjson.dumps, the cells whose form
    may differ from repr's written again with repr (run.runlog._float_cells);
    over values from every range (tiny, huge, random bit patterns, rounded
    decimals, the exponent boundaries), the file is the same text as repr per
    float gives, and most cells are orjson's."""
    import random
    import struct

    from run import runlog
    if runlog._dumps is None:
        pytest.skip("orjson is not installed")
    rng = random.Random(5)
    edges = [0.0, -0.0, 1e-4, -1e-4, 9.999999999999999e-05, 1e-05, 0.00012, 1e15, 1e16,
             9999999999999998.0, 1.2345678901234567e16, 5e-324, 1.7976931348623157e308, 0.1 + 0.2]

    def value():
        k = rng.random()
        if k < 0.3:
            return rng.uniform(-5.0, 5.0)
        if k < 0.55:
            return rng.uniform(-1.0, 1.0) * 10.0 ** rng.uniform(-9.0, 20.0)
        if k < 0.7:
            x = struct.unpack("<d", struct.pack("<Q", rng.getrandbits(64)))[0]
            return x if math.isfinite(x) else 1.5
        if k < 0.85:
            return round(rng.uniform(-100.0, 100.0), rng.randint(0, 6))
        return rng.choice(edges)

    columns = [f"c{i}" for i in range(8)] + ["phase", "n", "ok"]
    rows = [{**{f"c{i}": value() for i in range(8)}, "phase": rng.choice(["", "pose1", "a,b"]),
             "n": rng.randint(-3, 3), "ok": rng.random() < 0.5} for _ in range(30000)]
    # most cells are orjson's text (no exponent, no 0.0000 run), not repr's again
    cells = [runlog._dumps(r[c]).decode() for r in rows for c in columns[:8]]
    assert sum("e" not in x and ".0000" not in x for x in cells) > 0.5 * len(cells)
    log = runlog.CsvLog(str(tmp_path / "t.csv"), columns)
    for r in rows:
        log.write(r)
    log.close()
    expected = ",".join(columns) + "\n" + "".join(
        ",".join(repr(r[c]) if type(r[c]) is float else runlog.fmt(r[c]) for c in columns) + "\n"
        for r in rows)
    assert (tmp_path / "t.csv").read_text(encoding="utf-8") == expected
    # and value by value, where most rows of a run are: one float per call
    for _ in range(200000):
        x = value()
        assert runlog._float_cells([x]) == [repr(x)], x


def test_fast_codec_and_standard_library_agree_bit_for_bit():
    """orjson (the fast path) and the standard library's json write texts that
    parse back to the very same floats, in both directions, so a run's logs do
    not depend on which codec a machine has."""
    import random
    import struct

    if schema._orjson is None:
        pytest.skip("orjson is not installed")
    rng = random.Random(11)
    bits = lambda x: struct.pack("<d", x)
    for _ in range(20000):
        x = rng.choice([rng.uniform(-1e3, 1e3), rng.gauss(0.0, 1e-6), 10.0 ** rng.uniform(-300, 300),
                        struct.unpack("<d", struct.pack("<Q", rng.getrandbits(62)))[0]])
        fast = schema._orjson.dumps(x)
        std = json.dumps(x).encode()
        assert bits(json.loads(fast)) == bits(x)
        assert bits(schema._orjson.loads(std)) == bits(x)
    m = good_state()
    m["psi"] = 0.1 + 0.2
    assert json.loads(schema.encode(m)) == m       # what encode wrote, read by the standard library


def test_codec_fallback_names_what_the_fast_path_refuses():
    """Text the strict fast decoder refuses reaches the standard library's, which
    either names the problem or accepts it as before."""
    with pytest.raises(schema.SchemaError, match="non-finite number NaN"):
        schema.decode(b'{"type":"ping","seq":1,"x":NaN}')
    with pytest.raises(schema.SchemaError, match="integer too large for a float"):
        schema.decode(('{"type":"sensors","seq":1,"tick":1,"t":1' + "0" * 400 +
                       ',"psi":0.0,"r":0.0,"depth":0.0,"gyro_valid":true}').encode())
