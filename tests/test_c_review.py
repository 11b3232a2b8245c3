"""Review findings in the compiled twins (tactical/_tact.c, bridge/_zmqio.c,
sim/_world.c): each test fails on the code before its fix
(docs/PERFORMANCE.md 15.review). States the Python code never makes
itself (a navigator attribute of another type, a callback that changes the
message being read) must give the Python reference's outcome, or a clear
error: never the tick taken twice, never a crash."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import pytest

from tactical import compiled
from tactical.navigator import TacticalNavigator
from tactical.params import TacticalParams
from tactical.sonar_manager import SonarManager

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

needs_tact = pytest.mark.skipif(not compiled.COMPILED, reason="tactical/_tact.c not built or switched off")


def _child(code: str, **env) -> subprocess.CompletedProcess:
    """Run code in a fresh interpreter (a crash there is a failed test here)."""
    return subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True,
                          timeout=120, cwd=ROOT, env=dict(os.environ, PYTHONPATH=ROOT, PHOENIX_ROOT=ROOT, **env))


def _started(python: bool):
    """A navigator sweeping, with one estimate: the compiled twins on, or
    the Python references (tests/test_tactical_compiled.python_paths)."""
    from tests.test_tactical_compiled import python_paths
    p = TacticalParams()
    logs: list = []
    directive = {"action": "sweep", "X_com": 0.0, "Y_com": 0.0, "psi_com": 0.0, "depth_com": 0.4,
                 "wake_at": -1.0, "phase": "p"}
    est = {"t": 0.1, "X_hat": 0.5, "Y_hat": 0.2, "u_hat": 0.0, "v_hat": 0.0, "psi": 0.0, "r": 0.0,
           "depth": 0.4, "fixes": 0, "fault": ""}
    if python:
        with python_paths():
            nav = TacticalNavigator(p, log=logs.append)
            nav.manager = SonarManager(p)
            nav.on_directive(directive)
            nav.on_estimate(est)
    else:
        nav = TacticalNavigator(p, log=logs.append)
        nav.on_directive(directive)
        nav.on_estimate(est)
    return nav, logs


def _sonar(nav, msg, python: bool):
    from tests.test_tactical_compiled import bits, python_paths
    if python:
        with python_paths():
            return bits(nav.on_sonar(msg))
    return bits(nav.on_sonar(msg))


@needs_tact
def test_a_sonar_tick_is_not_taken_twice_when_the_reply_needs_python():
    """_tact.sonar took the pings, then found _surface_hold not a bool and
    declined: the Python on_sonar took the same pings again (pings counted
    twice, a time_backwards invalid ping logged). Now the Python reply ends
    the tick, as the reference does."""
    got = {}
    for python in (False, True):
        nav, logs = _started(python)
        nav._surface_hold = 0                 # falsy, not a bool: the compiled reply does not take it
        msg = {"t": 0.2, "ping_t": [0.15, 0.2], "ping_bearing": [0.0, 0.0], "ping_range": [1.0, 1.2],
               "ping_psi": [0.0, 0.0]}
        out = _sonar(nav, msg, python)
        got[python] = (out, dict(nav.counters), nav._pings_since_fix, logs)
    assert got[False][1]["pings"] == 2
    assert got[False] == got[True]


@needs_tact
@pytest.mark.process
def test_a_callback_that_empties_the_message_lists_is_an_error_not_a_crash():
    """A segmenter whose add() empties the message's ping lists (Python code
    run by _tact.sonar's callbacks): the old code read the second ping from
    the freed list storage (a crash); now an IndexError, as the Python
    reference's pt[i]."""
    r = _child("""
        from tests.test_c_review import _started
        for python in (False, True):
            nav, _ = _started(python)
            msg = {"t": 0.2, "ping_t": [0.15, 0.2], "ping_bearing": [0.0, 0.0], "ping_range": [1.0, 1.2],
                   "ping_psi": [0.0, 0.0]}
            real = nav.seg
            class Seg:
                def __getattr__(self, name):
                    return getattr(real, name)
                def add(self, *a):
                    for k in ("ping_t", "ping_bearing", "ping_range", "ping_psi"):
                        msg[k].clear()
                    del msg["ping_t"], msg["t"]
                    return real.add(*a)
            nav.seg = Seg()
            from tests.test_c_review import _sonar
            try:
                _sonar(nav, msg, python)
                print("no error")
            except IndexError as exc:
                print("IndexError", exc)
    """)
    assert r.returncode == 0, r.stderr[-2000:]
    assert r.stdout.split("\n")[:2] == ["IndexError list index out of range"] * 2, r.stdout


@needs_tact
def test_a_huge_counter_is_incremented_as_python_does():
    """A counter past 2**63 - 1 (set between the checks and the pings by a
    callback): Python's += 1, not a C overflow."""
    got = {}
    for python in (False, True):
        nav, _ = _started(python)
        real = nav.seg

        class Seg:
            def __getattr__(self, name):
                return getattr(real, name)

            def add(self, *a, _nav=nav, _once=[]):
                if not _once:                 # after the first ping's increment
                    _nav._pings_since_fix = 2 ** 63 - 1
                    _once.append(1)
                return real.add(*a)
        nav.seg = Seg()
        msg = {"t": 0.2, "ping_t": [0.15, 0.2], "ping_bearing": [0.0, 0.0], "ping_range": [1.0, 1.2],
               "ping_psi": [0.0, 0.0]}
        got[python] = (_sonar(nav, msg, python), nav._pings_since_fix)
    assert got[False][1] == 2 ** 63
    assert got[False] == got[True]


# ----------------------------------------------------------------------
# bridge/_zmqio.c and its loader (bridge/wire.py)

SYSTEM_LIBZMQ = "/usr/lib/x86_64-linux-gnu/libzmq.so.5"


def _wire_compiled() -> bool:
    from bridge import wire
    return wire.COMPILED


needs_zmqio = pytest.mark.skipif(not _wire_compiled(), reason="bridge/_zmqio.c not built or switched off")


def _pyzmq_libzmq() -> str | None:
    """The libzmq pyzmq's backend extension needs, as the dynamic linker
    resolves it (ldd), or None when it has none (linked in)."""
    from bridge import wire
    out = subprocess.run(["ldd", wire._backend_file()], capture_output=True, text=True, timeout=60).stdout
    for line in out.splitlines():
        if line.strip().startswith("libzmq") and "=>" in line:
            return os.path.realpath(line.split("=>")[1].split("(")[0].strip())
    return None


@needs_zmqio
@pytest.mark.process
@pytest.mark.skipif(not os.path.exists(SYSTEM_LIBZMQ), reason="no system libzmq to load beside pyzmq's")
def test_another_libzmq_in_the_process_is_not_taken():
    """The old loader took the first "libzmq*" of /proc/self/maps: with the
    system's libzmq loaded after pyzmq (by ctypes here; a Prolog or C
    library in real life) it bound pyzmq's sockets to the other library.
    Now the functions come through pyzmq's own extension, and the reason
    says which file."""
    want = _pyzmq_libzmq()
    if want is None:
        pytest.skip("pyzmq's extension has libzmq linked in")
    r = _child(f"""
        import ctypes, zmq
        ctypes.CDLL({SYSTEM_LIBZMQ!r})
        from bridge import wire
        print(wire.COMPILED, wire.COMPILED_REASON.split(" (")[0])
    """)
    assert r.returncode == 0, r.stderr[-2000:]
    assert r.stdout.split() == ["True", want]


@needs_zmqio
@pytest.mark.process
def test_the_loader_falls_back_with_a_reason():
    """A backend file without libzmq's functions, a file not loaded, a second
    library after the first: ImportError naming what is wrong (the loader
    then chooses pyzmq's path with that reason), nothing half bound."""
    r = _child("""
        import zmq
        from bridge import _schemacheck, wire, _zmqio
        for path in (_schemacheck.__file__, "/nonexistent/libzmq.so.5"):
            try:
                _zmqio.init(path, wire._zmq_error)
                print("bound")
            except ImportError as exc:
                print("ImportError:", exc)
        print(_zmqio.init(wire._backend_file(), wire._zmq_error)[0] == wire.COMPILED_REASON.split(" (")[0] or
              __import__("os").path.realpath(_zmqio.init(wire._backend_file(), wire._zmq_error)[0]) ==
              wire.COMPILED_REASON.split(" (")[0])
        a, b = zmq.Context.instance().socket(zmq.PAIR), zmq.Context.instance().socket(zmq.PAIR)
        a.bind("inproc://x"); b.connect("inproc://x")
        wire.send_frames(a, [b"1", b"2"])
        print(wire.recv_frames(b))
        a.close(0); b.close(0)
    """)
    assert r.returncode == 0, r.stderr[-2000:]
    lines = r.stdout.splitlines()
    assert "export no zmq_msg_init" in lines[0]
    assert "is not loaded" in lines[1]
    assert lines[2:] == ["True", "[b'1', b'2']"]
    if os.path.exists(SYSTEM_LIBZMQ):
        r = _child(f"""
            import ctypes
            from bridge import wire, _zmqio
            ctypes.CDLL({SYSTEM_LIBZMQ!r})
            try:
                _zmqio.init({SYSTEM_LIBZMQ!r}, wire._zmq_error)
                print("bound again")
            except ImportError as exc:
                print("ImportError:", exc)
        """)
        assert r.returncode == 0, r.stderr[-2000:]
        assert "bound to" in r.stdout and "already" in r.stdout, r.stdout


_BLOCKED_PUSH = """
    import threading, time, zmq
    from bridge import wire
    ctx = zmq.Context()
    pull = ctx.socket(zmq.PULL); pull.setsockopt(zmq.RCVHWM, 1); pull.bind("inproc://q")
    push = ctx.socket(zmq.PUSH); push.setsockopt(zmq.SNDHWM, 1); push.setsockopt(zmq.LINGER, 0)
    push.connect("inproc://q")
    sent = 0
    while True:                      # the queue full: the next blocking send waits
        try:
            wire.send_frames(push, [b"fill"])
            sent += 1
        except zmq.Again:
            break
"""


@needs_zmqio
@pytest.mark.process
def test_a_blocked_send_keeps_its_frames_when_another_thread_empties_the_list():
    """send_frames(flags 0) releases the GIL around zmq_send: the old code
    then read the next frame from the list, which another thread had
    emptied meanwhile (its storage freed: a crash). Now the frames are held
    for the call, and the whole message arrives."""
    r = _child(_BLOCKED_PUSH + """
    frames = [b"a" * 100, b"b" * 100, b"c" * 100]
    entered, errors = threading.Event(), []
    def sender():
        entered.set()
        try:
            wire.send_parts(push, frames)
        except Exception as exc:
            errors.append(exc)
    th = threading.Thread(target=sender)
    th.start()
    entered.wait(60)
    time.sleep(0.5)                  # the sender is in zmq_send, the GIL released
    frames.clear()
    got = []
    while th.is_alive() or pull.poll(0):
        if pull.poll(100):
            got.append(pull.recv_multipart())
    th.join(60)
    print(errors, got[sent:] if len(got) > sent else got[-1:])
    push.close(0); pull.close(0); ctx.term()
    """)
    assert r.returncode == 0, (r.returncode, r.stderr[-2000:])
    assert r.stdout.strip() == "[] [[b'" + "a" * 100 + "', b'" + "b" * 100 + "', b'" + "c" * 100 + "']]"


@needs_zmqio
@pytest.mark.process
def test_a_signal_handler_that_raises_ends_a_blocked_send():
    """A blocked send interrupted by a signal (EINTR): pyzmq runs the
    handlers (PyErr_CheckSignals) and an exception one raises (Ctrl-C's
    KeyboardInterrupt) ends the call; the old code sent again without
    running them, so the send could not be interrupted at all."""
    r = _child(_BLOCKED_PUSH + """
    import signal
    class Alarm(Exception):
        pass
    def on_alarm(signum, frame):
        raise Alarm()
    signal.signal(signal.SIGALRM, on_alarm)
    signal.setitimer(signal.ITIMER_REAL, 0.3, 0.3)
    try:
        wire.send_parts(push, [b"x", b"y"])
        print("sent")
    except Alarm:
        print("Alarm")
    signal.setitimer(signal.ITIMER_REAL, 0)
    push.close(0); pull.close(0); ctx.term()
    """)
    assert r.returncode == 0, r.stderr[-2000:]
    assert r.stdout.strip() == "Alarm"


@needs_tact
@pytest.mark.process
def test_an_estimate_does_not_run_python_code_while_it_holds_the_estimates_fields():
    """_tact.estimate compared the estimate's fault with _fault_seen by
    PyObject_RichCompareBool: for a _fault_seen that is not a str that runs
    Python code (its __ne__), which may change the estimate dict whose
    fields the compiled tick holds borrowed (freed floats and str then
    stored into the navigator). Now a _fault_seen that is not a str
    declines to the Python code, and both paths end in the same state."""
    r = _child("""
        import gc
        from tests.test_c_review import _started
        from tests.test_tactical_compiled import nav_state, python_paths, bits
        states = []
        for python in (False, True):
            nav, logs = _started(python)
            calls = []
            class Seen:
                def __ne__(self, other, _calls=calls):
                    _calls.append(1)
                    est.clear()                      # the message's fields dropped
                    junk = [float(i) + 0.5 for i in range(100)]   # their memory used again
                    return False
                __hash__ = object.__hash__
            nav._fault_seen = Seen()
            # values made at run time (constants would stay alive in the code object)
            est = {k: float(v) for k, v in (("t", "0.2"), ("X_hat", "0.51"), ("Y_hat", "0.21"), ("u_hat", "0.01"),
                                            ("v_hat", "0"), ("psi", "0.01"), ("r", "0"), ("depth", "0.4"))}
            est.update(fixes=0, fault="".join(["gy", "ro"]))
            if python:
                with python_paths():
                    out = nav.on_estimate(est)
            else:
                out = nav.on_estimate(est)
            gc.collect()
            states.append((bits(out), nav_state(nav), len(calls)))
        print(states[0] == states[1], states[0][2], states[1][2])
        if states[0] != states[1]:
            print([(a, b) for a, b in zip(states[0][1], states[1][1]) if a != b][:3])
    """)
    assert r.returncode == 0, (r.returncode, r.stderr[-2000:])
    assert r.stdout.splitlines()[0] == "True 1 1", r.stdout


@needs_tact
@pytest.mark.process
def test_an_estimate_holds_its_fields_across_python_code_it_runs():
    """seg.initialised read by _tact.estimate may be Python code (a
    property): one that empties the estimate dict must not leave the
    compiled tick storing freed fields (a crash or wrong values on the old
    code); both paths end in the same state."""
    r = _child("""
        import gc
        from tests.test_c_review import _started
        from tests.test_tactical_compiled import nav_state, python_paths, bits
        states = []
        for python in (False, True):
            nav, logs = _started(python)
            real = nav.seg
            box = {}
            class Seg:
                def __getattr__(self, name):
                    return getattr(real, name)
                @property
                def initialised(self):
                    box["est"].clear()
                    junk = [float(i) + 0.25 for i in range(100)]
                    junk2 = ["".join(["x", str(i)]) for i in range(100)]
                    return real.initialised
            nav.seg = Seg()
            est = {k: float(v) for k, v in (("t", "0.2"), ("X_hat", "0.51"), ("Y_hat", "0.21"), ("u_hat", "0.01"),
                                            ("v_hat", "0"), ("psi", "0.01"), ("r", "0"), ("depth", "0.4"))}
            est.update(fixes=0, fault="".join(["gy", "ro"]))
            nav._fault_seen = "".join(["gy", "ro"])
            box["est"] = est
            if python:
                with python_paths():
                    out = nav.on_estimate(est)
            else:
                out = nav.on_estimate(est)
            gc.collect()
            states.append((bits(out), [kv for kv in nav_state(nav) if kv[0] != "seg"]))
        print(states[0] == states[1])
    """)
    assert r.returncode == 0, (r.returncode, r.stderr[-2000:])
    assert r.stdout.strip() == "True", r.stdout


# ----------------------------------------------------------------------
# sim/_world.c

def test_the_compiled_round_takes_ndigits_past_an_int_as_round_does():
    """_world.round_decimals read ndigits into a C int: 2**32 + 3 became 3
    (1.23456 -> 1.235, round gives 1.23456), 2**70 an OverflowError. Now
    ndigits past an int is Python's round itself."""
    from sim import _world
    for x in (1.23456, 0.1, 2.5, 1e300, 0.0):
        for nd in (2 ** 32 + 3, -2 ** 32 + 1, 2 ** 31, -2 ** 31 - 1, 2 ** 70, -2 ** 70, 3, -1):
            assert repr(_world.round_decimals(x, nd)) == repr(round(x, nd)), (x, nd)


@needs_tact
@pytest.mark.process
def test_a_packed_trajectory_with_an_impossible_piece_count_is_refused():
    """_tact.sample converted the packed count of pieces to an integer and
    multiplied it unchecked: a count of 2**61 made (head + n * PIECE) * 8
    wrap to the head's size, and the sample walked 2**61 pieces past the
    bytes. A NaN, negative, fractional or too large count is now the
    TypeError of bytes that are not a packed trajectory."""
    r = _child("""
        import math, struct
        from tactical import _tact
        H = _tact.PACKED_HEAD                 # the count is the head's last double
        for n in (2.0 ** 61, math.nan, -1.0, 0.5, 1.0e300, math.inf):
            head = [0.0] * H
            head[2], head[3], head[H - 1] = 10.0, 1.0, n     # t2 = 10 s, a move: the path is walked at t = 5 s
            try:
                _tact.sample(struct.pack(f"<{H}d", *head), 5.0)
                print("sampled")
            except TypeError as exc:
                print("TypeError")
    """)
    assert r.returncode == 0, (r.returncode, r.stderr[-2000:])
    assert r.stdout.split() == ["TypeError"] * 6
