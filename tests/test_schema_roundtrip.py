"""Every message type of bridge/schema.json round-trips Prolog -> Python -> Prolog.

SWI-Prolog builds one message of each declared type, encodes it with
``bridge/prolog/schema.pl`` and sends it over the project's foreign library to
a Python peer, which decodes and validates it with ``bridge/schema.py`` and
sends back its own re-encoding; Prolog decodes that and compares it with what
it sent. Both sides must agree on every field of every type.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import threading

import pytest
import zmq

from bridge import schema as pyschema
from run.testing import ROOT

pytestmark = [pytest.mark.process, pytest.mark.skipif(shutil.which("swipl") is None, reason="swipl not installed")]

PROLOG = os.path.join(ROOT, "bridge", "prolog")

#: A non-trivial sample value per field type (Prolog syntax, Python value).
SAMPLES = {
    "float": ("-1.25e-3", -1.25e-3),
    "int": ("42", 42),
    "bool": ("true", True),
    "string": ('"caf\\u00e9 \\"q\\""', 'caf\u00e9 "q"'),
    "float_list": ("[0.1, -2.0, 3]", [0.1, -2.0, 3.0]),
}


def prolog_message(mtype: str, seq: int) -> tuple[str, dict]:
    """(Prolog dict text, the Python dict it stands for) for one message of a type."""
    parts = [f"type: {mtype}", f"seq: {seq}"]
    py = {"type": mtype, "seq": seq}
    for name, spec in pyschema.SCHEMA.types[mtype]["fields"].items():
        if spec["type"] == "enum":
            value = spec["values"][-1]
            pl, v = f"'{value}'", value
        else:
            pl, v = SAMPLES[spec["type"]]
        parts.append(f"'{name}': {pl}")
        py[name] = v
    return "_{" + ", ".join(parts) + "}", py


def python_peer(sock: zmq.Socket, n: int, seen: list) -> None:
    for _ in range(n):
        if not sock.poll(15000):
            return
        data = sock.recv()
        try:
            msg = pyschema.decode(data)
        except pyschema.SchemaError as exc:
            seen.append(("refused", str(exc)))
            sock.send(b'{"refused": true}')
            continue
        seen.append(("ok", msg))
        sock.send(pyschema.encode(msg))


def test_every_type_round_trips_prolog_python_prolog():
    types = sorted(pyschema.SCHEMA.types)
    msgs = [prolog_message(t, i + 1) for i, t in enumerate(types)]
    ctx = zmq.Context()
    rep = ctx.socket(zmq.REP)
    rep.setsockopt(zmq.LINGER, 0)
    port = rep.bind_to_random_port("tcp://127.0.0.1")
    seen: list = []
    th = threading.Thread(target=python_peer, args=(rep, len(msgs), seen), daemon=True)
    th.start()
    goal = (
        "zmq_socket_new(req, S), zmq_connect(S, 'tcp://127.0.0.1:%d'), "
        "forall(member(M, [%s]), ("
        "  schema_encode(M, B), zmq_send_multipart(S, [B]), "
        "  ( zmq_recv_multipart(S, [R], 10000) -> true ; R = timeout ), "
        "  ( catch(schema_decode(R, D), E, (print_message(error, E), fail)) "
        "    -> ( get_dict(type, M, T), "
        "         ( M.put(seq, 0) =@= D.put(seq, 0) -> format('same ~w~n', [T]) "
        "         ; normalise_cmp(M, D) -> format('same ~w~n', [T]) "
        "         ; format('DIFFER ~w ~q ~q~n', [T, M, D]) ) ) "
        "    ;  get_dict(type, M, T), format('UNDECODED ~w ~w~n', [T, R]) ) )), "
        "zmq_socket_close(S)" % (port, ", ".join(pl for pl, _ in msgs)))
    helper = (
        "assertz((normalise_cmp(M, D) :- dict_pairs(M, _, PM), dict_pairs(D, _, PD), "
        "maplist(eqv, PM, PD))), "
        "assertz((eqv(K-A, K-B) :- ( number(A), number(B) -> A =:= B "
        "; is_list(A) -> maplist([X,Y]>>(X =:= Y), A, B) "
        "; atom(A), string(B) -> atom_string(A, B) "
        "; string(A), atom(B) -> atom_string(B, A) ; A == B )))")
    load = ("use_module('%s/zmq'), use_module('%s/schema')" % (PROLOG, PROLOG))
    r = subprocess.run(["swipl", "-q", "-g", load, "-g", helper, "-g", goal, "-t", "halt"],
                       capture_output=True, text=True, timeout=60, cwd=ROOT)
    th.join(20)
    rep.close()
    ctx.term()
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    assert lines == [f"same {t}" for t in types], r.stdout + r.stderr
    # and Python saw exactly the values Prolog meant to send
    assert [s for s, _ in seen] == ["ok"] * len(types), seen
    for (_, got), (_, expected) in zip(seen, msgs):
        assert got == expected
