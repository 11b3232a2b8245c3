"""`Service.run`'s loop: one request a turn, the idle work after each.

A burst of requests is answered completely and in arrival order, the idle
work runs after every request (so a level's idle checks, e.g. the execution
level's held navs, see each request's effect), and the loop stops at the
first turn after `stopping` is set; a malformed request in the burst gets its
``error`` and the others are answered.
"""

from __future__ import annotations

import time

import pytest
import zmq

from bridge.client import Client
from bridge.schema import decode
from bridge.service import Service

WAIT_S = 10.0


@pytest.fixture
def svc():
    s = Service("echo", log=lambda text: None)
    yield s
    s.close()


def test_a_burst_is_answered_in_order_with_the_idle_work_after_each(svc):
    clients = [Client(svc.endpoint, timeout_s=WAIT_S, retries=0) for _ in range(5)]
    try:
        calls = [c.send_request("ping") for c in clients]
        # let the burst reach the socket (whether or not it all has, every
        # request gets a turn of its own, so this cannot make the test fail;
        # it makes a loop that drains bursts fail it)
        time.sleep(0.2)
        handled_at_idle, replies = [], []

        def idle():
            handled_at_idle.append(svc.handled)
            if svc.handled == len(clients):
                # every reply has been sent (before run closes the socket)
                replies.extend(c.wait_reply(call)["type"] for c, call in zip(clients, calls))
                svc.stopping = True
        svc.run(idle=idle, poll_ms=int(WAIT_S * 1000))
        # one request a turn (each turn's wait is long enough for the next to come):
        # the idle work ran after each of them
        assert handled_at_idle == [1, 2, 3, 4, 5]
        assert replies == ["pong"] * 5
        assert svc.sock.closed            # run closes the socket when it stops
    finally:
        for c in clients:
            c.close()


def test_a_malformed_request_in_a_burst_is_refused_and_the_rest_answered(svc):
    good = Client(svc.endpoint, timeout_s=WAIT_S, retries=0)
    bad = Client(svc.endpoint, timeout_s=WAIT_S, retries=0)
    ctx = zmq.Context()
    try:
        bad_call = bad.send_request("ping")
        # between two good requests, a raw frame the schema refuses
        raw = ctx.socket(zmq.REQ)
        raw.setsockopt(zmq.LINGER, 0)
        raw.connect(svc.endpoint)
        raw.send(b'{"type": "nope", "seq": 1}')
        good_call = good.send_request("ping")

        got = {}

        def idle():
            if svc.handled + svc.rejected >= 3:
                got["good"] = good.wait_reply(good_call)["type"]
                got["bad"] = bad.wait_reply(bad_call)["type"]
                assert raw.poll(int(WAIT_S * 1000))
                got["raw"] = decode(raw.recv())
                svc.stopping = True
        svc.run(idle=idle, poll_ms=int(WAIT_S * 1000))
        assert svc.handled == 2 and svc.rejected == 1
        assert got["good"] == got["bad"] == "pong"
        assert got["raw"]["type"] == "error" and "unknown message type" in got["raw"]["reason"]
        raw.close(linger=0)
    finally:
        good.close()
        bad.close()
        ctx.destroy(linger=0)
