"""The world's held wait compiled (engine/_held.c HeldWait, engine.held.attach_wait)
against the Python `bridge.inproc.LocalClient.wait_reply` it stands for.

Each case runs twice on fresh services: once with the client's Python wait,
once with a HeldWait set on the client, and compares what the caller gets
(the reply, or the exception's type and words), what the services counted,
what a peer over the socket got, and the order of the handlers' calls:

- a reply deferred by the tactical stand-in, released by a request that
  comes over the socket while the world waits (the held tick's path), with
  a status request and pings from other peers served meanwhile;
- a reply held for ever (BridgeTimeout), a stopping group (BridgeAborted),
  an ``error`` reply (BridgeRefused), a handler's failure;
- requests queued before and during the wait, handled first queued first;
- Group.poll, Group.stopping, bridge.wire's zmq_poll / recv_frames /
  has_input replaced by wrappers (a profiler's): each one called, the same
  results;
- a signal handler that raises during the poll, and a KeyboardInterrupt
  from a handler, go through;
- the calls it does not make (no ``serve``, another call type) go to the
  Python wait;
- five_pose played back with and without ``PHOENIX_HELD_WAIT_COMPILED=0``:
  the same logs, every held wait compiled.

No timing assertions: the peers' delays only order the messages; every wait
has a deadline.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time

import pytest

from bridge import inproc, wire
from bridge.client import BridgeAborted, BridgeRefused, BridgeTimeout, Client
from bridge.inproc import Group
from bridge.service import DEFER, Service
from engine import held

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DIRECTIVES = os.path.join(ROOT, "tests", "data", "five_pose_seed1_directives.json")

needs_compiled = pytest.mark.skipif(not held.COMPILED or wire._zmqio is None,
                                    reason="engine/_held.so or bridge/_zmqio.so not built (make setup)")
pytestmark = needs_compiled

SONAR = dict(tick=0, t=0.0, ping_t=[], ping_bearing=[], ping_range=[], ping_psi=[])


def fill(msg_type: str, **given) -> dict:
    from bridge.schema import SCHEMA
    out = {"type": msg_type}
    for k, f in SCHEMA.fields(msg_type).items():
        out[k] = {"float": 0.0, "int": 0, "bool": False, "string": "", "float_list": []}.get(
            f["type"], (f.get("values") or [""])[0])
    out.update(given)
    return out


class Rig:
    """World, tactical and execution stand-ins in one group, with idle work
    that records its calls; ``compiled``: the world's client of the tactical
    stand-in waits with a HeldWait."""

    def __init__(self, compiled: bool, timeout_s: float = 10.0):
        self.log = []
        self.world, self.tac, self.exe = Service("sim"), Service("tactical"), Service("execution")
        self.group = Group([self.world, self.tac, self.exe],
                           idles=[(self.tac, lambda: self.log.append("idle-tac")),
                                  (self.exe, lambda: self.log.append("idle-exe"))])
        self.client = self.group.client(self.tac, owner=self.world, timeout_s=timeout_s)
        self.held = None
        if compiled:
            self.held = held.held_wait(self.client)
            assert not isinstance(self.held, str), self.held
            self.client.wait_reply = self.held

    def close(self):
        for s in (self.world, self.tac, self.exe):
            s.close()

    def counts(self):
        return [(s.name, s.handled, s.rejected) for s in (self.world, self.tac, self.exe)]


def outcome(fn):
    try:
        return ("ok", fn())
    except (BridgeAborted, BridgeRefused, BridgeTimeout, ValueError, KeyboardInterrupt) as exc:
        return (type(exc).__name__, str(exc))


def both(case):
    """case(rig) -> a comparable record, run with the Python wait and the compiled one."""
    out = {}
    for compiled in (False, True):
        rig = Rig(compiled)
        try:
            out[compiled] = case(rig)
            if compiled:
                out["counts"] = rig.held.counts
        finally:
            rig.close()
    assert out[False] == out[True]
    return out


def peer_requests(endpoint, types, delay_s=0.05):
    """A thread that sends each request of ``types`` in turn over the socket; its replies."""
    got = []

    def run():
        time.sleep(delay_s)
        with Client(endpoint, timeout_s=10.0, retries=0) as cl:
            for t in types:
                try:
                    got.append(cl.request(t)["type"])
                except BridgeRefused as exc:
                    got.append(f"refused: {exc}")
    th = threading.Thread(target=run, daemon=True)
    th.start()
    return th, got


def test_a_held_reply_released_over_the_socket_with_other_peers_served_meanwhile():
    def case(rig):
        held_p = []
        rig.tac.on("sonar", lambda msg, pending: held_p.append(pending) or DEFER)
        rig.world.on("status", lambda msg, pending: rig.log.append("status") or fill("sim_status", reason="w"))

        def release(msg, pending):              # the strategic level's directive, as it were
            rig.log.append("release")
            rig.tac.reply(held_p.pop(), fill("head_command", mode="continuous"))
            return fill("sim_status", reason="released")
        th1, got1 = peer_requests(rig.world.endpoint, ["status", "status"], 0.02)
        th1.join(10.0)                      # answered by a poll before the wait: the world's
        rig.tac.on("status", release)
        th2, got2 = peer_requests(rig.tac.endpoint, ["status"], 0.05)
        call = rig.client.send_request("sonar", **SONAR)
        res = outcome(lambda: rig.client.wait_reply(call, serve=rig.world))
        th2.join(10.0)
        return res, got2, rig.counts(), [x for x in rig.log if x != "idle-tac" and x != "idle-exe"], \
            "idle-tac" in rig.log

    out = both(case)
    assert out[True][0] == ("ok", {**fill("head_command", mode="continuous"), "seq": 1})
    assert out["counts"][0] == 1 and out["counts"][1] == 0 and out["counts"][2] == 0


def test_a_status_and_pings_while_held_then_the_release():
    def case(rig):
        held_p = []
        seen = []
        rig.tac.on("sonar", lambda msg, pending: held_p.append(pending) or DEFER)
        rig.world.on("status", lambda msg, pending: seen.append("w-status") or fill("sim_status", reason="w"))

        def release(msg, pending):
            seen.append("release")
            rig.tac.reply(held_p.pop(), fill("head_command", mode="sector"))
            return fill("sim_status", reason="released")
        rig.tac.on("status", release)
        call = rig.client.send_request("sonar", **SONAR)
        th1, got1 = peer_requests(rig.world.endpoint, ["status", "ping", "status"], 0.02)

        def later():
            th1.join(10.0)
            th2, got2 = peer_requests(rig.tac.endpoint, ["status"], 0.0)
            th2.join(10.0)
        th = threading.Thread(target=later, daemon=True)
        th.start()
        res = outcome(lambda: rig.client.wait_reply(call, serve=rig.world))
        th.join(10.0)
        return res, got1, seen, rig.counts()

    out = both(case)
    assert out[True][1] == ["sim_status", "pong", "sim_status"] and out[True][2][-1] == "release"


def test_queued_requests_are_handled_first_queued_first_during_the_wait():
    def case(rig):
        order = []
        held_p = []

        def sonar(msg, pending):
            order.append(("sonar", msg["tick"]))
            held_p.append(pending)
            # a request queued from inside the handler (the tactical level's nav, as it were)
            rig.group.client(rig.exe, owner=rig.tac).send_request("status")
            return DEFER
        rig.tac.on("sonar", sonar)

        def exe_status(msg, pending):
            order.append("exe-status")
            rig.tac.reply(held_p.pop(), fill("head_command", mode="sector"))
            return fill("sim_status", reason="x")
        rig.exe.on("status", exe_status)
        call = rig.client.send_request("sonar", **SONAR)
        res = outcome(lambda: rig.client.wait_reply(call, serve=rig.world))
        return res, order, rig.counts(), len(rig.group.queue)

    out = both(case)
    assert out[True][1] == [("sonar", 0), "exe-status"]


def test_a_reply_held_for_ever_times_out_with_the_same_words():
    def case(rig):
        rig.tac.on("sonar", lambda msg, pending: DEFER)
        c = rig.group.client(rig.tac, owner=rig.world, timeout_s=0.15)
        if rig.held is not None:
            c.wait_reply = held.held_wait(c)
        call = c.send_request("sonar", **SONAR)
        t0 = time.monotonic()
        res = outcome(lambda: c.wait_reply(call, serve=rig.world))
        return res, time.monotonic() - t0 >= 0.15, rig.counts()

    out = both(case)
    assert out[True][0][0] == "BridgeTimeout" and out[True][1]


def test_a_stopping_group_aborts_the_wait():
    def case(rig):
        def sonar(msg, pending):
            rig.exe.stopping = True
            return DEFER
        rig.tac.on("sonar", sonar)
        call = rig.client.send_request("sonar", **SONAR)
        return outcome(lambda: rig.client.wait_reply(call, serve=rig.world)), rig.counts()

    out = both(case)
    assert out[True][0][0] == "BridgeAborted"
    assert out["counts"][1] == 0        # given to the Python wait, which raises it


def test_an_error_reply_and_a_failing_handler_are_refused_the_same():
    def case(rig):
        got = []
        rig.tac.on("sonar", lambda msg, pending: (_ for _ in ()).throw(ValueError("no such pose")))
        got.append(outcome(lambda: rig.client.wait_reply(rig.client.send_request("sonar", **SONAR),
                                                         serve=rig.world)))
        held_p = []
        rig.tac.on("sonar", lambda msg, pending: held_p.append(pending) or DEFER)

        def release(msg, pending):
            rig.tac._refuse_pending(held_p.pop(), "the directive says no", "phase")
            return fill("sim_status", reason="refused it")
        rig.tac.on("status", release)
        th, got2 = peer_requests(rig.tac.endpoint, ["status"], 0.02)
        got.append(outcome(lambda: rig.client.wait_reply(rig.client.send_request("sonar", **SONAR),
                                                         serve=rig.world)))
        th.join(10.0)
        return got, got2, rig.counts()

    out = both(case)
    assert [g[0] for g in out[True][0]] == ["BridgeRefused", "BridgeRefused"]


def test_replaced_functions_are_called_each_turn():
    """Wrappers put in after the wait was made (a profiler's, as engine.tickprof
    wraps Group.poll) are called by the compiled wait as by the Python one."""
    calls = {}

    def case_with(targets):
        def case(rig):
            saved = []
            for obj, name in targets:
                orig = getattr(obj, name)

                def w(*a, _orig=orig, _key=name, **k):
                    if threading.current_thread() is threading.main_thread():   # not the peer's Client
                        calls[_key] = calls.get(_key, 0) + 1
                    return _orig(*a, **k)
                saved.append((obj, name, orig))
                setattr(obj, name, w)
            try:
                held_p = []
                rig.tac.on("sonar", lambda msg, pending: held_p.append(pending) or DEFER)

                def release(msg, pending):
                    rig.tac.reply(held_p.pop(), fill("head_command", mode="sector"))
                    return fill("sim_status", reason="released")
                rig.tac.on("status", release)
                th, got = peer_requests(rig.tac.endpoint, ["status"], 0.05)
                res = outcome(lambda: rig.client.wait_reply(rig.client.send_request("sonar", **SONAR),
                                                            serve=rig.world))
                th.join(10.0)
                return res, got, rig.counts()
            finally:
                for obj, name, orig in reversed(saved):
                    setattr(obj, name, orig)
        return case

    plain = both(case_with([]))
    assert plain["counts"] == (1, 0, 0) and plain[True][0][0] == "ok"

    def no_zmqio(rig):                  # wire's Python receive (as tests of the wire's Python path set it)
        saved = wire._zmqio
        wire._zmqio = None
        try:
            return case_with([])(rig)
        finally:
            wire._zmqio = saved
    got = both(no_zmqio)
    assert got[True] == plain[True] and got["counts"][2] >= 1
    for targets in ([(wire, "zmq_poll")], [(wire, "recv_frames")], [(wire, "has_input")],
                    [(Group, "poll")], [(Group, "stopping")]):
        name = targets[0][1]
        calls.clear()
        got = both(case_with(targets))
        assert got[True] == plain[True], name
        assert got["counts"][2] >= 1, name          # turns made by the Python function
        # the Python wait's calls and the compiled wait's: at least one each
        assert calls.get(name, 0) >= 2, (name, calls)


def test_a_signal_handlers_exception_ends_the_wait_the_same():
    class Stop(Exception):
        pass

    def handler(signum, frame):
        raise Stop("alarm")

    def case(rig):
        rig.tac.on("sonar", lambda msg, pending: DEFER)
        call = rig.client.send_request("sonar", **SONAR)
        old = signal.signal(signal.SIGALRM, handler)
        signal.setitimer(signal.ITIMER_REAL, 0.05)
        try:
            try:
                rig.client.wait_reply(call, serve=rig.world)
                res = "returned"
            except Stop as exc:
                res = f"Stop: {exc}"
        finally:
            signal.setitimer(signal.ITIMER_REAL, 0)
            signal.signal(signal.SIGALRM, old)
        return res, rig.counts()

    out = both(case)
    assert out[True][0] == "Stop: alarm"


def test_a_keyboard_interrupt_from_a_handler_goes_through():
    def case(rig):
        def sonar(msg, pending):
            raise KeyboardInterrupt
        rig.tac.on("sonar", sonar)
        return outcome(lambda: rig.client.wait_reply(rig.client.send_request("sonar", **SONAR),
                                                     serve=rig.world))

    out = both(case)
    assert out[True][0] == "KeyboardInterrupt"


def test_other_calls_go_to_the_python_wait():
    rig = Rig(True)
    try:
        rig.tac.on("sonar", lambda msg, pending: fill("head_command", mode="sector"))
        call = rig.client.send_request("sonar", **SONAR)
        assert rig.client.wait_reply(call)["mode"] == "sector"                   # no serve
        call = rig.client.send_request("sonar", **SONAR)
        assert rig.client.wait_reply(call, serve=None)["mode"] == "sector"       # serve None
        with pytest.raises(AttributeError):
            rig.client.wait_reply(object(), serve=rig.world)                      # not a LocalCall
        assert rig.held.counts == (0, 3, 0)
        assert rig.held.__qualname__ == "LocalClient.wait_reply"
        with pytest.raises(TypeError):
            held._held.HeldWait()(None)
    finally:
        rig.close()


@pytest.mark.process
def test_the_engine_attaches_it_and_five_pose_plays_back_the_same(tmp_path):
    env = dict(os.environ, PYTHONPATH=ROOT, PHOENIX_ROOT=ROOT)
    code = ("import json, sys; from engine import scripted, inproc; got = {}; "
            "orig = inproc.Engine.__init__\n"
            "def init(self, *a, **k):\n"
            "    orig(self, *a, **k); got['w'] = vars(self.sim.tactical).get('wait_reply'); got['p'] = self.wait_path\n"
            "inproc.Engine.__init__ = init\n"
            "r = scripted.run(sys.argv[1], sys.argv[2])\n"
            "print(json.dumps([r, getattr(got['w'], 'counts', None), got['p']]))")
    out = {}
    for name, extra in (("compiled", {}), ("python", {"PHOENIX_HELD_WAIT_COMPILED": "0"})):
        res = subprocess.run([sys.executable, "-c", code, DIRECTIVES, str(tmp_path / name)],
                             env=dict(env, **extra), cwd=ROOT, capture_output=True, text=True, timeout=600,
                             check=True)
        out[name] = json.loads(res.stdout.strip().splitlines()[-1])
    assert out["compiled"][0] == out["python"][0]
    assert out["compiled"][0]["md5"]["telemetry.csv"].startswith("4566aaa0")
    assert out["compiled"][2] == "engine/_held.c HeldWait" and out["python"][1] is None
    assert "PHOENIX_HELD_WAIT_COMPILED=0" in out["python"][2]
    done, python, turns = out["compiled"][1]
    assert done >= 40 and python == 0 and turns == 0       # every held wait compiled
