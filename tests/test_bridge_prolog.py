"""The Prolog side of the bridge driven from pytest: swipl in subprocesses.

Checks what plunit cannot do from inside one swipl process: Ctrl-C (SIGINT)
during a blocking receive, agreement of the Prolog and Python schema code on
the same bytes, interop with the lead's ``bridge.service`` framework, the exit
status of ``tests/prolog/run_all.pl`` and the output of the RTT benchmark.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time

import pytest

from bridge import schema as pyschema

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PROLOG = os.path.join(ROOT, "bridge", "prolog")
PEER = os.path.join(ROOT, "tests", "peers", "echo_peer.py")
#: Guard against a hung child, s (not a speed requirement).
HANG_GUARD_S = 20.0

pytestmark = [pytest.mark.process, pytest.mark.skipif(shutil.which("swipl") is None, reason="swipl not installed")]


def swipl_args(goal: str) -> list[str]:
    """A non-interactive swipl that loads the bridge modules and runs ``goal``."""
    load = ("use_module('%s/zmq'), use_module('%s/schema'), use_module('%s/bridge_client')"
            % (PROLOG, PROLOG, PROLOG))
    return ["swipl", "-q", "-g", load, "-g", goal, "-t", "halt"]


def run_goal(goal: str, stdin: str = "") -> subprocess.CompletedProcess:
    return subprocess.run(swipl_args(goal), input=stdin, capture_output=True, text=True,
                          timeout=HANG_GUARD_S, cwd=ROOT)


@pytest.fixture
def peer():
    """The raw pyzmq echo peer (``pong`` mode); yields (process, endpoint)."""
    procs = []

    def start(*args: str):
        p = subprocess.Popen([sys.executable, PEER, *args], stdout=subprocess.PIPE, text=True)
        line = p.stdout.readline()
        assert line.startswith("READY "), line
        procs.append(p)
        return p, line.split()[1]

    yield start
    for p in procs:
        p.terminate()
        p.wait(5)


def _blocked_then_sigint(goal: str) -> subprocess.CompletedProcess:
    """Start swipl on ``goal``, wait for its 'blocking' line, send SIGINT."""
    p = subprocess.Popen(swipl_args(goal), stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True, cwd=ROOT)
    assert p.stdout.readline().strip() == "blocking"
    time.sleep(0.3)                      # let it enter the wait
    p.send_signal(signal.SIGINT)
    try:
        out, err = p.communicate(timeout=HANG_GUARD_S)
    except subprocess.TimeoutExpired:
        p.kill()
        out, err = p.communicate()
        pytest.fail(f"swipl was not interrupted: {out!r} {err!r}")
    return subprocess.CompletedProcess(p.args, p.returncode, out, err)


def test_sigint_interrupts_blocking_receive():
    # Non-interactive swipl leaves SIGINT at the OS default (the process
    # dies); with on_signal(int, _, throw) Ctrl-C raises
    # error(signal(int, 2), _) out of the blocked receive.
    goal = ("on_signal(int, _, throw), zmq_socket_new(pull, S), "
            "zmq_bind(S, 'tcp://127.0.0.1:*', _), writeln(blocking), flush_output, "
            "catch(zmq_recv_multipart(S, _, infinite), E, true), print(E), nl, "
            "(E = error(signal(int, _), _) -> writeln(interrupted) ; true), "
            "zmq_socket_close(S)")
    r = _blocked_then_sigint(goal)
    assert r.returncode == 0, r.stderr
    assert "signal(int,2)" in r.stdout
    assert r.stdout.strip().endswith("interrupted")


def test_sigint_default_kills_noninteractive_swipl():
    goal = ("zmq_socket_new(pull, S), zmq_bind(S, 'tcp://127.0.0.1:*', _), "
            "writeln(blocking), flush_output, zmq_recv_multipart(S, _, infinite)")
    r = _blocked_then_sigint(goal)
    assert r.returncode == -signal.SIGINT


def test_sigint_interrupts_infinite_bridge_request(peer):
    _, ep = peer("--drop", "1000000")
    goal = ("on_signal(int, _, throw), bridge_open('%s', C, [timeout(infinite)]), "
            "writeln(blocking), flush_output, "
            "catch(bridge_request(C, _{type: ping}, _), E, true), "
            "(E = error(signal(int, _), _) -> writeln(interrupted) ; print(E)), "
            "bridge_close(C)" % ep)
    r = _blocked_then_sigint(goal)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "interrupted"


# Messages in Prolog syntax, and the same messages as Python values.
CASES = [
    ('_{type: ping, seq: 1}', {"type": "ping", "seq": 1}),
    ('_{type: start, seq: 2, mode: lockstep, warp: 3, max_sim_time_s: 12.5}',
     {"type": "start", "seq": 2, "mode": "lockstep", "warp": 3.0, "max_sim_time_s": 12.5}),
    ('_{type: error, seq: 3, reason: "q\\"b\\\\s\\nt\\u0001 \\u00e9\\u2713\\U0001F600", field: \'\'}',
     {"type": "error", "seq": 3, "reason": "q\"b\\s\nt\x01 \u00e9\u2713\U0001F600", "field": ""}),
    ('_{type: sonar, seq: 4, tick: 7, t: 0.7, ping_t: [0.61, 0.65], ping_bearing: [-3.0e-5, 3], '
     'ping_range: [0, 12.25], ping_psi: [1.0e300, -0.0]}',
     {"type": "sonar", "seq": 4, "tick": 7, "t": 0.7, "ping_t": [0.61, 0.65],
      "ping_bearing": [-3.0e-5, 3.0], "ping_range": [0.0, 12.25], "ping_psi": [1.0e300, -0.0]}),
    ('_{type: sim_status, seq: 5, t: 1, tick: 10, running: true, ended: false, reason: "", '
     'loop_wall_s: 2}',
     {"type": "sim_status", "seq": 5, "t": 1.0, "tick": 10, "running": True, "ended": False,
      "reason": "", "loop_wall_s": 2.0}),
]


def test_prolog_encoding_is_valid_for_python():
    goal = ("forall(member(D, [%s]), (schema_encode(D, B), writeln(B)))"
            % ", ".join(c for c, _ in CASES))
    r = run_goal(goal)
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    assert len(lines) == len(CASES)
    for line, (_, expected) in zip(lines, CASES):
        assert line.isascii()
        assert json.loads(line) == expected            # independent parser
        assert pyschema.decode(line.encode()) == expected


def test_python_encoding_is_decoded_by_prolog():
    # Python encodes (UTF-8, non-ASCII raw), Prolog decodes the bytes and
    # re-encodes; Python reads back the same values.
    msgs = [expected for _, expected in CASES]
    raw = "".join(json.dumps(m, ensure_ascii=False) + "\n" for m in msgs).encode()
    goal = ("set_stream(user_input, encoding(octet)), "
            "repeat, read_line_to_string(user_input, L), "
            "(L == end_of_file -> ! ; schema_decode(L, D), schema_encode(D, B), writeln(B), fail)")
    r = subprocess.run(swipl_args(goal), input=raw, capture_output=True, timeout=HANG_GUARD_S,
                       cwd=ROOT)
    assert r.returncode == 0, r.stderr
    back = [json.loads(x) for x in r.stdout.decode().splitlines()]
    assert back == msgs


# Malformed bytes on which both sides must agree (refused, same field).
MALFORMED = [
    b"not json",
    b'{"type":"pong","seq":1,"service":"x"}',
    b'{"type":"pong","seq":1,"service":"x","pid":1,"zz":0}',
    b'{"type":"pong","seq":1,"service":"x","pid":"1"}',
    b'{"type":"pong","seq":1,"service":"x","pid":1.5}',
    b'{"type":"pong","seq":-3,"service":"x","pid":1}',
    b'{"type":"nope","seq":1}',
    b'{"seq":1}',
    b'{"type":"sensors","seq":1,"tick":1,"t":NaN,"psi":0,"r":0,"depth":0,"gyro_valid":true}',
    b'{"type":"sensors","seq":1,"tick":1,"t":0,"psi":Infinity,"r":0,"depth":0,"gyro_valid":true}',
    b'{"type":"sensors","seq":1,"tick":1,"t":0,"psi":0,"r":true,"depth":0,"gyro_valid":true}',
    b'{"type":"start","seq":1,"mode":"warp","warp":1,"max_sim_time_s":1}',
    b'{"type":"pong","seq":1,"service":"\xff","pid":1}',
    b'{"type":"pong","seq":1,"service":"' + b"a" * 257 + b'","pid":1}',
    b"[1, 2]",
    b" " * 65537,
]


def test_prolog_and_python_refuse_the_same_messages():
    expected = []
    for m in MALFORMED:
        with pytest.raises(pyschema.SchemaError) as info:
            pyschema.decode(m)
        expected.append(info.value.field)
    data = b"".join(m.hex().encode() + b"\n" for m in MALFORMED)
    goal = ("repeat, read_line_to_string(user_input, L), "
            "(L == end_of_file -> ! ; "
            " hex_bytes(L, Bs), string_codes(B, Bs), "
            " catch((schema_decode(B, _), writeln('ACCEPTED')), "
            "       error(bridge_error(_, F), _), writeln(F)), fail)")
    r = subprocess.run(swipl_args(goal), input=data, capture_output=True, timeout=HANG_GUARD_S,
                       cwd=ROOT)
    assert r.returncode == 0, r.stderr
    got = r.stdout.decode().splitlines()
    assert got == expected


def test_interop_with_bridge_service(echo_service):
    _, ep = echo_service
    goal = ("bridge_open('%s', C, []), "
            "bridge_request(C, _{type: ping}, P), get_dict(service, P, Svc), writeln(Svc), "
            "bridge_request(C, _{type: state_query}, S), get_dict(type, S, T), writeln(T), "
            "catch(bridge_request(C, _{type: status}, _), error(bridge_refused(R, F), _), "
            "      (writeln(F), writeln(R))), "
            "bridge_close(C)" % ep)
    r = run_goal(goal)
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    assert lines[0] == "echo"
    assert lines[1] == "state"
    assert lines[2] == "type"                 # echo service does not handle status
    assert "status" in lines[3]


def _run_all_copy(tmp_path, test_text: str) -> int:
    d = tmp_path / "prolog"
    d.mkdir()
    shutil.copy(os.path.join(ROOT, "tests", "prolog", "run_all.pl"), d / "run_all.pl")
    (d / "test_sample.pl").write_text(test_text)
    r = subprocess.run(["swipl", "-q", str(d / "run_all.pl")], capture_output=True, text=True,
                       timeout=HANG_GUARD_S)
    return r.returncode


def test_run_all_status_pass(tmp_path):
    text = ":- begin_tests(s).\ntest(a) :- X is 1+1, X =:= 2.\n:- end_tests(s).\n"
    assert _run_all_copy(tmp_path, text) == 0


def test_run_all_status_fail(tmp_path):
    text = ":- begin_tests(s).\ntest(a) :- 1 =:= 2.\ntest(b).\n:- end_tests(s).\n"
    assert _run_all_copy(tmp_path, text) == 1


def test_run_all_status_load_error(tmp_path):
    text = ":- begin_tests(s).\ntest(a) :- .\n:- end_tests(s).\n"
    assert _run_all_copy(tmp_path, text) == 1


def test_bench_rtt_output(peer):
    _, ep = peer()
    r = subprocess.run(["swipl", os.path.join(PROLOG, "bench_rtt.pl"), ep, "50"],
                       capture_output=True, text=True, timeout=HANG_GUARD_S, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout.strip().splitlines()[-1])
    assert out["n"] == 50
    assert 0 < out["median_us"] <= out["p99_us"]


def test_bench_rtt_usage():
    r = subprocess.run(["swipl", os.path.join(PROLOG, "bench_rtt.pl")], capture_output=True,
                       text=True, timeout=HANG_GUARD_S, cwd=ROOT)
    assert r.returncode == 2
    assert "usage" in r.stderr


# -- zmq_json_parse/2 against Python's json on generated documents ----------

from hypothesis import given, settings, strategies as st  # noqa: E402

_text = st.text(alphabet=st.characters(blacklist_categories=("Cs",)), max_size=20)
_json = st.recursive(
    st.none() | st.booleans() | st.integers(min_value=-10**30, max_value=10**30)
    | st.floats(allow_nan=False, allow_infinity=False) | _text,
    lambda kids: st.lists(kids, max_size=5) | st.dictionaries(_text, kids, max_size=5),
    max_leaves=20)


@settings(max_examples=1, deadline=None)
@given(st.lists(_json, min_size=150, max_size=150))
def test_json_parse_agrees_with_python(docs):
    # One swipl process parses every document (bytes as hex, one a line) and
    # writes it back with library(http/json); Python reads the values back.
    data = b"".join(json.dumps(d, ensure_ascii=False).encode().hex().encode() + b"\n"
                    for d in docs)
    goal = ("use_module(library(http/json)), set_stream(user_output, encoding(utf8)), "
            "repeat, read_line_to_string(user_input, L), "
            "(L == end_of_file -> ! ; hex_bytes(L, Bs), string_codes(B, Bs), "
            " zmq_json_parse(B, T), json_write_dict(user_output, T, [width(0)]), nl, fail)")
    r = subprocess.run(swipl_args(goal), input=data, capture_output=True, timeout=HANG_GUARD_S,
                       cwd=ROOT)
    assert r.returncode == 0, r.stderr
    back = [json.loads(line) for line in r.stdout.decode("utf-8").splitlines()]
    assert back == docs
