"""The lockstep ring's binary frames (bridge/ringframe.py, the reference, and
bridge/_oneway.c's codec): the same bytes and the same messages both ways,
the same message as the JSON path's, refusals that name the field, the
negotiation at the ring's set-up and the same logs as JSON frames."""

from __future__ import annotations

import hashlib
import math
import os
import random
import struct
import sys

import orjson
import pytest
import zmq

import bridge.service  # noqa: F401  (binds bridge.oneway)
from bridge import oneway, ringframe, wire
from bridge.client import BridgeRefused, Sender
from bridge.schema import SCHEMA, SchemaError

from test_ring import Levels

C = None
if oneway.FRAMES:
    from bridge import _oneway as C

compiled = pytest.mark.skipif(C is None, reason=f"no compiled frames ({oneway.COMPILED_REASON})")

LOGS = ("telemetry.csv", "fixes.csv", "sonar.csv")


def _float(rng: random.Random) -> float:
    return rng.choice([0.0, -0.0, 1.0, -1.5, 5e-324, 1e308, -2.2250738585072014e-308, math.pi,
                       rng.uniform(-1e6, 1e6), rng.gauss(0, 1), struct.unpack("<d", rng.randbytes(8))[0]])


def _finite(rng):
    x = _float(rng)
    return x if math.isfinite(x) else 0.25


def _string(rng: random.Random, n: int | None = None) -> str:
    n = rng.choice([0, 1, 7, SCHEMA.max_string]) if n is None else n
    alphabet = "abc XYZ_-" + "é€日\U0001f600" * rng.randint(0, 1)
    return "".join(rng.choice(alphabet) for _ in range(n))


def valid(rng: random.Random, t: str) -> dict:
    """A ring message of type ``t`` as the levels make them (schema order, no seq)."""
    m = {"type": t}
    for name, f in SCHEMA.types[t]["fields"].items():
        k = f["type"]
        if k == "float":
            m[name] = _finite(rng)
        elif k == "int":
            m[name] = rng.choice([0, 1, -1, 2**63 - 1, -2**63, rng.randint(-10**6, 10**6)])
        elif k == "bool":
            m[name] = rng.random() < 0.5
        elif k == "enum":
            m[name] = rng.choice(f["values"])
        elif k == "string":
            m[name] = _string(rng)
        else:
            m[name] = [_finite(rng) for _ in range(rng.choice([0, 1, 5, SCHEMA.max_list]))]
    return m


def shuffled(rng: random.Random, m: dict) -> dict:
    """``m`` with its keys in another order (type and seq anywhere, as the levels make them)."""
    items = list(m.items())
    if rng.random() < 0.3:
        items.append(("seq", rng.choice([0, "x", None])))   # {**m, "seq": seq} keeps its place
    rng.shuffle(items)
    return dict(items)


class Str(str):
    pass


def mutated(rng: random.Random, m: dict) -> dict:
    """``m`` with one thing that is not a layout's usual message."""
    m = dict(m)
    names = [k for k in m if k not in ("type", "seq")]
    name = rng.choice(names)
    kind = SCHEMA.types[m["type"]]["fields"][name]["type"]
    how = rng.randrange(14)
    if how == 0:
        m[name] = 3                                     # an int (in a float field: JSON normalises it)
    elif how == 1:
        m[name] = float("nan")
    elif how == 2:
        m[name] = float("-inf")
    elif how == 3:
        m[name] = True if kind != "bool" else 1
    elif how == 4:
        m[name] = 2**64
    elif how == 5:
        del m[name]
    elif how == 6:
        m["extra"] = 1.0
    elif how == 7:                                      # the same keys in another order
        v = m.pop(name)
        m[name] = v
    elif how == 8:
        m["seq"] = 4                                    # a seq of its own: {**m, "seq": ...} keeps its place
    elif how == 9:
        m[Str(name)] = m.pop(name)
    elif how == 10:
        m[name] = _string(rng, SCHEMA.max_string + 1) if kind == "string" else [1.0] * (SCHEMA.max_list + 1)
    elif how == 11:
        m[name] = [1.0, 2, float("nan")][rng.randrange(3):] if kind == "float_list" else "\ud800"
    elif how == 12:
        m[name] = "nope" if kind == "enum" else None
    else:
        m["type"] = rng.choice(["ping", "error", Str(m["type"])])
    return m


def _same(a: dict, b: dict) -> bool:
    """The same keys in the same order, the same values of the same types, the
    same float bits."""
    if list(a) != list(b):
        return False
    for k in a:
        x, y = a[k], b[k]
        if type(x) is not type(y):
            return False
        if type(x) is float:
            if struct.pack("<d", x) != struct.pack("<d", y):
                return False
        elif type(x) is list:
            if len(x) != len(y) or any(type(p) is not float or struct.pack("<d", p) != struct.pack("<d", q)
                                       for p, q in zip(x, y)):
                return False
        elif x != y:
            return False
    return True


def test_the_layouts_come_from_the_schema():
    for t in ringframe.RING_TYPES:
        kind, name, fields = ringframe.LAYOUTS[t]
        assert name == t and kind == 1 + ringframe.RING_TYPES.index(t)
        assert [f[0] for f in fields] == list(SCHEMA.types[t]["fields"])
    assert ringframe.DIGEST.startswith("ring1-")


def test_a_frame_decodes_to_the_json_paths_message():
    rng = random.Random(1217)
    for i in range(3000):
        t = ringframe.RING_TYPES[i % len(ringframe.RING_TYPES)]
        m, seq = valid(rng, t), rng.choice([0, 1, 2**63 - 1, rng.randint(0, 10**9)])
        if i % 2:
            m = shuffled(rng, m)
        data = ringframe.encode(m, seq)
        assert data is not None and data[0] == ringframe.MARKER
        assert len(data) < len(orjson.dumps({**m, "seq": seq}))
        assert _same(ringframe.decode(data), orjson.loads(orjson.dumps({**m, "seq": seq})))


@compiled
def test_the_compiled_codec_makes_and_reads_the_same_bytes_as_the_python():
    rng = random.Random(20261217)
    taken = declined = 0
    for i in range(6000):
        t = ringframe.RING_TYPES[i % len(ringframe.RING_TYPES)]
        m = valid(rng, t)
        if rng.random() < 0.5:
            m = shuffled(rng, m)
        if rng.random() < 0.5:
            m = mutated(rng, m)
        seq = rng.choice([0, 5, 2**63 - 1, 2**63, -1])
        py = ringframe.encode(m, seq)
        assert C.frame_encode(m, seq) == py, (m, seq)
        if py is None:
            declined += 1
            continue
        taken += 1
        assert _same(C.frame_decode(py), ringframe.decode(py))
    assert taken > 1500 and declined > 2000


def _broken(rng: random.Random, data: bytes) -> bytes:
    b = bytearray(data)
    how = rng.randrange(7)
    if how == 0:
        return bytes(b[:rng.randrange(len(b))])         # cut short
    if how == 1:
        return bytes(b) + rng.randbytes(rng.randint(1, 9))
    if how == 2:
        b[1] = rng.choice([0, 7, 200])                  # an unknown kind
    elif how == 3:
        b[2:10] = struct.pack("<q", -rng.randint(1, 9))   # a negative seq
    elif how == 4:                                      # a NaN or an infinity somewhere
        i = rng.randrange(10, max(11, len(b) - 8))
        b[i:i + 8] = struct.pack("<d", rng.choice([math.nan, math.inf, -math.inf]))
    else:
        for _ in range(rng.randint(1, 3)):
            b[rng.randrange(len(b))] = rng.randrange(256)
    return bytes(b)


@compiled
def test_a_broken_frame_is_refused_by_both():
    rng = random.Random(17)
    refused = 0
    for i in range(8000):
        t = ringframe.RING_TYPES[i % len(ringframe.RING_TYPES)]
        data = _broken(rng, ringframe.encode(valid(rng, t), rng.randint(0, 99)))
        try:
            py = ringframe.decode(data)
        except SchemaError:
            py = None
        c = C.frame_decode(data)
        if py is None:
            refused += 1
            assert c is None, data
        else:
            assert c is not None and _same(c, py), data
    assert refused > 3000


def _at(t: str, field: str) -> int:
    """Where ``field`` starts in a frame of ``t`` (the fields before it fixed-width)."""
    _k, _t, fields = ringframe.LAYOUTS[t]
    pos = 10 + len(fields) + 2
    for name, fk, _v in fields:
        if name == field:
            return pos
        assert fk <= 3
        pos += 8 if fk <= 1 else 1
    raise KeyError(field)


def _sensors_frame(**change) -> bytearray:
    m = {"type": "sensors", "tick": 3, "t": 0.3, "psi": 0.1, "r": 0.0, "depth": 0.4, "gyro_valid": True}
    m.update(change)
    return bytearray(ringframe.encode(m, 9))


def test_refusals_name_the_field():
    b = _sensors_frame()
    cases = []
    x = bytearray(b)
    x[-1] = 2                                            # gyro_valid, the last byte
    cases.append((x, "gyro_valid", "expected a boolean"))
    x = bytearray(b)
    t_at = _at("sensors", "t")
    x[t_at:t_at + 8] = struct.pack("<d", math.nan)
    cases.append((x, "t", "number is not finite"))
    cases.append((b[:_at("sensors", "psi") + 3], "psi", "ends inside a field"))
    x = bytearray(b)
    x[1] = 99
    cases.append((x, "type", "unknown binary frame kind"))
    x = bytearray(b)
    x[2:10] = struct.pack("<q", -3)
    cases.append((x, "seq", "seq"))
    nav = {"type": "nav", **{n: 0.0 for n in SCHEMA.types["nav"]["fields"]}}
    nav.update(mode="hold", fix=False, phase="go")
    x = bytearray(ringframe.encode(nav, 2))
    x[_at("nav", "mode")] = 3                            # mode: index 3 of three values
    cases.append((x, "mode", "expected one of"))
    x = bytearray(b)
    x[10] = x[11]                                        # one key twice in the keys' order
    cases.append((x, "", "keys' order"))
    for data, field, words in cases:
        with pytest.raises(SchemaError, match=words) as exc:
            ringframe.decode(bytes(data))
        assert exc.value.field == field, (field, exc.value)
        if C is not None:
            assert C.frame_decode(bytes(data)) is None
    with pytest.raises(SchemaError) as exc:
        ringframe.decode(bytes(b) + b"\0")
    assert "its layout takes" in exc.value.reason


@compiled
def test_a_broken_frame_on_the_ring_stops_the_tick_naming_the_field(tmp_path):
    lv = Levels(str(tmp_path))
    try:
        lv.start()
        assert lv.ss.ring.layout and lv.exec_svc.ring.layout and lv.ts.svc.ring.layout
        lv.ss.step()
        handed = lv.ss._handed
        assert len(handed) == 1 and handed[0][0] == ringframe.MARKER  # tactical's nav, binary, handed on
        bad = bytearray(handed[0])
        bad[_at("nav", "mode")] = 7                      # its mode
        lv.ss._handed = [bytes(bad)]
        with pytest.raises(BridgeRefused, match="attached message") as exc:
            lv.ss.step()
        assert exc.value.field == "mode"
        assert lv.exec_svc.rejected == 1
    finally:
        lv.close()


def _md5s(run_dir: str) -> dict:
    out = {}
    for log in LOGS:
        with open(os.path.join(run_dir, log), "rb") as fh:
            out[log] = hashlib.md5(fh.read()).hexdigest()
    return out


def _ticks(run_dir: str, ticks: int, frames: str, seen: dict | None = None, patch=None):
    os.makedirs(run_dir)
    lv = Levels(run_dir)
    real = oneway.FRAMES
    oneway.FRAMES = frames
    receive = oneway.receive
    if seen is not None and receive is not None:
        def counted(service, frames_):
            for f in frames_[2:]:
                if f not in (wire.ATTACHED, wire.PASSED):
                    seen["binary" if f[:1] == b"\0" else "json"] += 1
            return receive(service, frames_)
        oneway.receive = counted
    try:
        if patch is not None:
            patch(lv)
        lv.start()
        layouts = (lv.ss.ring.layout, lv.exec_svc.ring.layout, lv.ts.svc.ring.layout)
        for _ in range(ticks):
            lv.ss.step()
    finally:
        oneway.FRAMES = real
        oneway.receive = receive
        lv.close()
    return _md5s(run_dir), layouts


@pytest.mark.timeout(600)
def test_the_ring_in_binary_frames_writes_the_same_logs_as_in_json(tmp_path):
    seen = {"binary": 0, "json": 0}
    md5_b, lay_b = _ticks(str(tmp_path / "b"), 600, oneway.FRAMES or ringframe.DIGEST, seen)
    md5_j, lay_j = _ticks(str(tmp_path / "j"), 600, "")
    assert md5_b == md5_j
    assert lay_b == (True, True, True) and lay_j == (False, False, False)
    if oneway.receive is not None:
        # sensors, sonar, estimate, actuators, head command and the navs handed over, all binary
        assert seen["json"] == 0 and seen["binary"] > 6 * 600 - 600


def test_a_level_that_does_not_know_ring_frames_keeps_json(tmp_path):
    if not oneway.FRAMES:
        pytest.skip("this world offers no binary frames")

    def old_tactical(lv):
        del lv.ts.svc.handlers["ring_frames"]            # a tactical level of before
    md5_o, lay = _ticks(str(tmp_path / "o"), 200, oneway.FRAMES, patch=old_tactical)
    assert lay == (False, False, False)                   # the execution level was told "" again
    md5_j, _ = _ticks(str(tmp_path / "j"), 200, "")
    assert md5_o == md5_j


def test_a_level_without_frames_refuses_a_layout(tmp_path):
    lv = Levels(str(tmp_path))
    real = oneway.FRAMES
    try:
        lv.start()
        oneway.FRAMES = ""                                # as PHOENIX_RING_COMPILED=0 makes it
        with pytest.raises(BridgeRefused, match="not taken here"):
            lv.ss.execution.request("ring_frames", layout=ringframe.DIGEST)
        oneway.FRAMES = real
        with pytest.raises(BridgeRefused, match="not taken here"):
            lv.ss.execution.request("ring_frames", layout="ring1-0000")
        lv.ss.execution.request("ring_frames", layout="")
        assert lv.exec_svc.ring.layout is False
    finally:
        oneway.FRAMES = real
        lv.close()


@compiled
def test_a_sender_with_frames_sends_the_same_bytes_compiled_and_in_python():
    rng = random.Random(5)
    ctx = zmq.Context()
    router = ctx.socket(zmq.ROUTER)
    port = router.bind_to_random_port("tcp://127.0.0.1")
    s = Sender(f"tcp://127.0.0.1:{port}", context=ctx)
    s.layout = True
    real = oneway.send
    try:
        for i in range(300):
            t = ringframe.RING_TYPES[i % len(ringframe.RING_TYPES)]
            msgs = [valid(rng, t), valid(rng, "nav"), valid(rng, "actuators")]
            if rng.random() < 0.3:
                msgs[rng.randrange(3)]["fault" if t == "estimate" else "t"] = 1   # JSON for that one
            got = []
            for send in (real, None):
                oneway.send = send
                try:
                    s.send(msgs[0], seq=i + 1, attach=[msgs[1]], passed=[msgs[2], b"{}"])
                    err = None
                except SchemaError as exc:
                    err = str(exc)
                got.append(err if err else router.recv_multipart()[1:])
            assert got[0] == got[1]
    finally:
        oneway.send = real
        s.close()
        router.close(0)
        ctx.term()


@pytest.mark.process
@pytest.mark.parametrize("env", ["PHOENIX_RING_FRAMES", "PHOENIX_RING_COMPILED"])
def test_either_switch_keeps_json_frames(env):
    import subprocess
    import sys
    # the other switch not inherited from this process's environment: the reason names this one
    others = {k: v for k, v in os.environ.items() if k not in ("PHOENIX_RING_FRAMES", "PHOENIX_RING_COMPILED")}
    r = subprocess.run([sys.executable, "-c", "import bridge.service; from bridge import oneway; "
                        "print(repr(oneway.FRAMES), oneway.FRAMES_REASON)"],
                       env={**others, env: "0"}, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith("'' ") and env in r.stdout


@compiled
def test_receive_takes_binary_frames_as_the_python_paths_do():
    """bridge/_oneway.c's receive of binary frames (good, broken, mixed with
    JSON ones) against `Service._handle_oneway` and the general path: the
    same handler calls, refusals, log lines, counts and seqs."""
    from test_oneway_compiled import _nav, _sensors, handled_alike, three_services
    rnd = random.Random(1712)

    def frame(m):
        seq = m.pop("seq", 0)
        return ringframe.encode(m, seq)

    def broken(data):
        # a broken frame, its seq left as it was unless made negative (a valid
        # frame with a flipped seq byte would put the peer's seq out of reach)
        b = _broken(rnd, data)
        if len(b) >= 10 and struct.unpack_from("<q", b, 2)[0] >= 0:
            b = b[:2] + data[2:10] + b[10:]
        return b
    with three_services() as (svcs, counts):
        for i in range(3000):
            seq = rnd.choice([i + 10, i + 10, i + 10, 5, 0])
            tick = rnd.choice([1, 2, 2, 2, -1, 7, 8])
            sensors = frame(_sensors(tick, seq))
            nav = frame({**_nav(), "seq": seq})
            good = [sensors, sensors, nav, frame(_sensors(tick, seq, gyro_valid=False))]
            bad = [broken(sensors), broken(nav), sensors[:-1], b"\0", b"\0\x01",
                   frame({"type": "estimate", **{n: 0.0 for n in SCHEMA.types["estimate"]["fields"]},
                          "fixes": 0, "fault": "", "seq": seq})]
            first = rnd.choice(good + bad[:2])
            att = rnd.sample([nav, nav, rnd.choice(bad), orjson.dumps({**_nav(), "seq": seq})],
                             rnd.randint(0, 3))
            body = [wire.ONEWAY, first]
            if att or rnd.random() < 0.5:
                body += [wire.ATTACHED, *att]
                if rnd.random() < 0.5:
                    body += [wire.PASSED, *[rnd.choice([b"passed", sensors])] * rnd.randint(0, 2)]
            frames = [rnd.choice([b"peer-1", b"peer-2"])] + body
            handled_alike(svcs, frames, i)
        rec = svcs[0][1]
        assert {r[0] for r in rec} >= {"got", "refused"}
        assert counts["handled"] > 300 and counts["declined"] > 300, counts


@compiled
def test_frames_decoded_again_are_new_dicts_the_same_as_the_python():
    """A frame's dict is a copy of its layout's template filled in when its
    keys' order is the last frame's (common/_dictlayout.h): each decode of
    the same frame, and of frames whose orders change and come back, gives a
    dict of its own, the same as the reference's (keys' order, values' types
    and bits), held by the collector exactly when the reference is (a list
    among its values)."""
    import gc
    rng = random.Random(2117)
    frames = []
    for t in ringframe.RING_TYPES:
        m = valid(rng, t)
        frames += [ringframe.encode(m, 3), ringframe.encode(shuffled(rng, m), 4)]
    frames += [ringframe.encode({**m, "seq": 7}, 5) for m in [valid(rng, "sensors")]]
    seen = []
    for i in range(4000):
        data = frames[i % len(frames)] if i < 2000 else rng.choice(frames)
        d, py = C.frame_decode(data), ringframe.decode(data)
        assert _same(d, py), data
        assert gc.is_tracked(d) == gc.is_tracked(py), data
        assert all(d is not s for s in seen)
        d["type"] = "changed"                           # a dict of its own: the next is not
        d["extra"] = 1
        seen = seen[-3:] + [d]
    again = C.frame_decode(frames[0])
    assert again["type"] == ringframe.decode(frames[0])["type"] and "extra" not in again


@compiled
def test_decoded_frames_leave_no_references():
    import gc
    from compiled_helpers import assert_no_objects_left
    rng = random.Random(4)
    frames = [ringframe.encode(valid(rng, t), 1) for t in ringframe.RING_TYPES]
    frames += [ringframe.encode(shuffled(rng, valid(rng, t)), 2) for t in ringframe.RING_TYPES]
    names = {n for t in ringframe.RING_TYPES for n in SCHEMA.types[t]["fields"]} | {"type", "seq"}
    names = [sys.intern(n) for n in names]

    def run(n):
        for i in range(n):
            C.frame_decode(frames[i % len(frames)])
            C.frame_decode(frames[(i * 7) % len(frames)])
    run(100)
    gc.collect()
    refs = [sys.getrefcount(n) for n in names]
    assert_no_objects_left(run, 3000)
    assert [sys.getrefcount(n) for n in names] == refs
