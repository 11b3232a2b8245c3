"""Binary frames for the lockstep ring's usual one-way messages.

The ring (docs/INTERFACES.md, "The lockstep ring") carries the same six
message types every tick. Their JSON text costs orjson's ``loads`` and
``dumps`` and the schema check at each end (docs/PERFORMANCE.md 17.svc,
19.ring). Once the ring's three services agree on it at the ring's set-up
(the ``ring_frames`` request), those messages may travel as a fixed binary
layout instead, derived here, at import, from ``bridge/schema.json`` (the one
source of truth: no field is listed here):

- byte 0: `MARKER` (0x00, which no JSON text starts with), byte 1: the kind,
  ``1 + RING_TYPES.index(type)``;
- the ``seq``: 8 bytes, little-endian signed;
- the keys' order: one byte per key of the message (``n + 2`` for ``n``
  declared fields), in the order of the message's keys, each the key's index
  in ``type``, the fields in the schema's order, ``seq`` (0, 1..n, n + 1): the
  levels make their dicts in orders of their own, and the receiver's dict has
  the keys in the order the JSON path would give them;
- each declared field in the schema's order: ``float`` 8 bytes (IEEE 754
  double, little-endian: the same bits), ``int`` 8 bytes (little-endian
  signed), ``bool`` 1 byte (0 or 1), ``enum`` 1 byte (the index of the value
  in the schema's ``values``), ``string`` a 2-byte little-endian byte count
  and that many bytes of UTF-8, ``float_list`` a 2-byte item count and that
  many doubles.

The receiver builds the dict the JSON path would have built: the same keys in
the same order (that of ``{**msg, "seq": seq}``, the sender's dict with its
seq set), the same values, the same float bits. The layout is the check of the fields'
presence and types; what the schema says of the values (finite floats, the
enums' values, the lengths of strings and lists, a non-negative seq) is still
checked. A frame that is not what its layout says (too short or too long, an
unknown kind, a key order that is not one of the layout's keys each once, a
bool byte other than 0 or 1, an enum index out of range, text
that is not UTF-8) is refused with a `SchemaError` naming the field, as a
JSON message would be; a NaN or an overlong list is refused by
`bridge.schema.validate`, with its own words.

`encode` answers None for any message it does not take as it is (another
type, a missing or extra key, an int in a float field, a NaN, an int beyond
64 bits...): that message then goes as JSON, whose encoder normalises or
refuses it as before. A receiver takes either kind of frame.

This module is the reference: ``bridge/_oneway.c`` encodes and decodes the
same bytes (tests/test_ringframe.py compares them); `PHOENIX_RING_COMPILED=0`
offers no binary frames at all (today's JSON frames, byte for byte).
"""

from __future__ import annotations

import hashlib
import math
import struct
import sys

from .schema import SCHEMA, Schema, SchemaError, validate

__all__ = ["MARKER", "RING_TYPES", "LAYOUTS", "DIGEST", "is_frame", "encode", "decode", "describe"]

#: The first byte of a binary frame (no JSON text starts with it).
MARKER = 0x00
#: The message types the ring carries on its usual path, whose frames may be
#: binary (their fields come from the schema; the order gives each its kind).
RING_TYPES = ("sensors", "sonar", "estimate", "actuators", "head_command", "nav")

#: Field kinds, as numbered in the layout given to bridge/_oneway.c.
KINDS = {"float": 0, "int": 1, "bool": 2, "enum": 3, "string": 4, "float_list": 5}

_D = struct.Struct("<d")
_Q = struct.Struct("<q")
_H = struct.Struct("<H")
_INT64 = (-(1 << 63), (1 << 63) - 1)


def _layouts(schema: Schema) -> dict:
    """Per ring type: ``(kind, type, ((name, field kind, enum values), ...))``,
    names interned (the keys of the dicts the levels make are)."""
    out = {}
    for i, t in enumerate(RING_TYPES):
        fields = tuple((sys.intern(n), KINDS[f["type"]], tuple(f.get("values", ())))
                       for n, f in schema.types[t]["fields"].items())
        out[sys.intern(t)] = (i + 1, sys.intern(t), fields)
    return out


#: The layouts of `RING_TYPES`, by type.
LAYOUTS = _layouts(SCHEMA)
_BY_KIND = {k: (t, fields) for t, (k, _t, fields) in LAYOUTS.items()}
#: Per ring type, each key's index in the keys' order bytes: type 0, the fields 1..n, seq n + 1.
_INDEX = {t: {"type": 0, **{f[0]: i + 1 for i, f in enumerate(fields)}, "seq": len(fields) + 1}
          for t, (_k, _t, fields) in LAYOUTS.items()}
_NAMES = {t: tuple(ix) for t, ix in _INDEX.items()}


def describe(schema: Schema = SCHEMA) -> str:
    """The layout in words, one line per type (what `DIGEST` digests)."""
    lines = [f"phoenix ring frames 2: marker, kind, seq, keys' order, fields; "
             f"max_string {schema.max_string} max_list {schema.max_list}"]
    for t, (k, _t, fields) in _layouts(schema).items():
        lines.append(f"{k} {t} seq:int " + " ".join(
            f"{n}:{[a for a, b in KINDS.items() if b == fk][0]}" + (f"({'|'.join(v)})" if v else "")
            for n, fk, v in fields))
    return "\n".join(lines)


#: What the ring's services compare at the set-up (``ring_frames``'s
#: ``layout``): the same layout on both sides, or JSON.
DIGEST = "ring1-" + hashlib.sha256(describe().encode()).hexdigest()[:16]


def is_frame(data: bytes) -> bool:
    """``data`` is a binary frame (not JSON text)."""
    return len(data) > 0 and data[0] == MARKER


def encode(msg: dict, seq: int, schema: Schema = SCHEMA) -> bytes | None:
    """The binary frame of ``{**msg, "seq": seq}``, or None when it is not a
    ring type's usual message as it is (then it goes as JSON)."""
    if type(msg) is not dict or schema is not SCHEMA:
        return None
    t = msg.get("type")
    lay = LAYOUTS.get(t) if type(t) is str else None
    if lay is None or type(seq) is not int or not 0 <= seq <= _INT64[1]:
        return None
    kind, t, fields = lay
    index = _INDEX[t]
    full = {**msg, "seq": seq}
    if len(full) != len(fields) + 2:
        return None
    order = []
    for key in full:
        i = index.get(key) if type(key) is str else None
        if i is None:
            return None
        order.append(i)
    out = [bytes((MARKER, kind)), _Q.pack(seq), bytes(order)]
    for name, fk, values in fields:
        v = msg[name]
        if fk == 0:
            if type(v) is not float or not math.isfinite(v):
                return None
            out.append(_D.pack(v))
        elif fk == 1:
            if type(v) is not int or not _INT64[0] <= v <= _INT64[1]:
                return None
            out.append(_Q.pack(v))
        elif fk == 2:
            if type(v) is not bool:
                return None
            out.append(b"\x01" if v else b"\x00")
        elif fk == 3:
            if type(v) is not str or v not in values:
                return None
            out.append(bytes((values.index(v),)))
        elif fk == 4:
            if type(v) is not str or len(v) > schema.max_string:
                return None
            try:
                b = v.encode("utf-8")
            except UnicodeEncodeError:      # a lone surrogate: JSON's encoder decides
                return None
            out.append(_H.pack(len(b)))
            out.append(b)
        else:
            if type(v) is not list or len(v) > schema.max_list:
                return None
            for x in v:
                if type(x) is not float or not math.isfinite(x):
                    return None
            out.append(_H.pack(len(v)))
            out.append(struct.pack(f"<{len(v)}d", *v))
    data = b"".join(out)
    return data if len(data) <= schema.max_message_bytes else None


def _short(t: str, n: int, name: str):
    return SchemaError(f"binary {t} frame of {n} bytes ends inside a field", name)


def decode(data: bytes, schema: Schema = SCHEMA) -> dict:
    """The message of a binary frame, validated (`bridge.schema.validate`).

    Raises
    ------
    SchemaError
        Oversize, an unknown kind, a frame that is not its layout (naming the
        field where it went wrong), or a value the schema does not allow.
    """
    n = len(data)
    if n > schema.max_message_bytes:
        raise SchemaError(f"message of {n} bytes exceeds {schema.max_message_bytes}")
    if n < 2 or data[0] != MARKER:
        raise SchemaError("not a binary ring frame")
    lay = _BY_KIND.get(data[1])
    if lay is None:
        raise SchemaError(f"unknown binary frame kind {data[1]}", "type")
    t, fields = lay
    if n < 10:
        raise _short(t, n, "seq")
    seq = _Q.unpack_from(data, 2)[0]
    nk = len(fields) + 2
    if n < 10 + nk:
        raise SchemaError(f"binary {t} frame of {n} bytes ends inside its keys' order")
    order = data[10:10 + nk]
    if sorted(order) != list(range(nk)):
        raise SchemaError(f"binary {t} frame's keys' order is not each of its {nk} keys once")
    pos = 10 + nk
    got = [t]
    for name, fk, values in fields:
        if fk == 0 or fk == 1:
            if pos + 8 > n:
                raise _short(t, n, name)
            got.append((_D if fk == 0 else _Q).unpack_from(data, pos)[0])
            pos += 8
        elif fk == 2 or fk == 3:
            if pos + 1 > n:
                raise _short(t, n, name)
            b = data[pos]
            pos += 1
            if fk == 2:
                if b > 1:
                    raise SchemaError(f"expected a boolean, got the byte {b}", name)
                got.append(b == 1)
            else:
                if b >= len(values):
                    raise SchemaError(f"expected one of {list(values)}, got the index {b}", name)
                got.append(values[b])
        else:
            if pos + 2 > n:
                raise _short(t, n, name)
            count = _H.unpack_from(data, pos)[0]
            pos += 2
            size = count if fk == 4 else 8 * count
            if pos + size > n:
                raise _short(t, n, name)
            if fk == 4:
                try:
                    got.append(data[pos:pos + size].decode("utf-8"))
                except UnicodeDecodeError:
                    raise SchemaError("string is not UTF-8", name) from None
            else:
                got.append(list(struct.unpack_from(f"<{count}d", data, pos)))
            pos += size
    if pos != n:
        raise SchemaError(f"binary {t} frame of {n} bytes, its layout takes {pos}")
    got.append(seq)
    names = _NAMES[t]
    msg = {names[i]: got[i] for i in order}
    return validate(msg, schema)


def salvage_seq(data: bytes) -> int | None:
    """The seq of a binary frame long enough to hold one (non-negative), else None."""
    if len(data) >= 10 and data[0] == MARKER:
        seq = _Q.unpack_from(data, 2)[0]
        return seq if seq >= 0 else 0
    return None
