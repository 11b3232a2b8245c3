"""The message schema, Python side.

Reads ``bridge/schema.json`` (the one declaration of every message type that
crosses a process boundary; the Prolog side reads the same file in
``bridge/prolog/schema.pl``) and validates, encodes and decodes messages.

A message is a JSON object ``{"type": T, "seq": N, ...fields}`` with exactly
the fields that ``T`` declares. Nothing received is ever evaluated: decoding is
``json.loads`` on bytes, followed by a check of every field's type.
"""

from __future__ import annotations

import json
import math
import os
import sys
from dataclasses import dataclass
from typing import Any

SCHEMA_PATH = os.path.join(os.path.dirname(os.path.abspath(__file__)), "schema.json")

#: Keys every message carries besides its declared fields.
ENVELOPE = ("type", "seq")


class SchemaError(ValueError):
    """A message does not conform to the schema.

    Attributes
    ----------
    reason : str
        What was wrong, in words.
    field : str
        The offending field, or ``''`` when the message as a whole is wrong.
    """

    def __init__(self, reason: str, field: str = ""):
        super().__init__(f"{reason}" + (f" (field '{field}')" if field else ""))
        self.reason = reason
        self.field = field


@dataclass(frozen=True)
class Schema:
    """The parsed schema: message types with their field specifications."""

    types: dict
    max_message_bytes: int
    max_string: int
    max_list: int

    def fields(self, msg_type: str) -> dict:
        """Field specifications of ``msg_type``; raises `SchemaError` if unknown."""
        try:
            return self.types[msg_type]["fields"]
        except KeyError:
            raise SchemaError(f"unknown message type {msg_type!r}", "type") from None

    def reply_type(self, msg_type: str) -> str | None:
        """The declared reply type of a request type (``None`` if it has none)."""
        return self.types[msg_type].get("reply")


def load_schema(path: str = SCHEMA_PATH) -> Schema:
    """Load and sanity-check the schema file."""
    with open(path, encoding="utf-8") as fh:
        raw = json.load(fh)
    types = raw["types"]
    known = {"float", "int", "bool", "string", "enum", "float_list"}
    for name, spec in types.items():
        for fname, fspec in spec["fields"].items():
            if fspec["type"] not in known:
                raise SchemaError(f"schema: {name}.{fname} has unknown type {fspec['type']!r}", fname)
            if fspec["type"] == "enum" and not fspec.get("values"):
                raise SchemaError(f"schema: enum {name}.{fname} has no values", fname)
    return Schema(types=types,
                  max_message_bytes=int(raw["max_message_bytes"]),
                  max_string=int(raw["max_string"]),
                  max_list=int(raw["max_list"]))


SCHEMA = load_schema()


def _is_number(x: Any) -> bool:
    return (isinstance(x, (int, float)) and not isinstance(x, bool))


def _float(name: str, value: Any) -> float:
    if type(value) is float:
        if value - value != 0.0:          # inf - inf and nan - nan are nan
            raise SchemaError("number is not finite", name)
        return value
    if type(value) is int:
        try:
            return float(value)
        except OverflowError:
            raise SchemaError("integer too large for a float", name) from None
    raise SchemaError(f"expected a number, got {type(value).__name__}", name)


def _compile_field(schema_max_string: int, schema_max_list: int, name: str, spec: dict):
    """A checker ``check(value) -> normalised value`` for one field."""
    kind = spec["type"]
    if kind == "float":
        return lambda v: _float(name, v)
    if kind == "int":
        def check_int(v):
            if type(v) is not int:
                raise SchemaError(f"expected an integer, got {type(v).__name__}", name)
            return v
        return check_int
    if kind == "bool":
        def check_bool(v):
            if type(v) is not bool:
                raise SchemaError(f"expected a boolean, got {type(v).__name__}", name)
            return v
        return check_bool
    if kind == "string":
        def check_string(v):
            if type(v) is not str:
                raise SchemaError(f"expected a string, got {type(v).__name__}", name)
            if len(v) > schema_max_string:
                raise SchemaError(f"string longer than {schema_max_string} characters", name)
            return v
        return check_string
    if kind == "enum":
        values = frozenset(spec["values"])
        listed = list(spec["values"])

        def check_enum(v):
            if type(v) is not str or v not in values:
                raise SchemaError(f"expected one of {listed}, got {v!r}", name)
            return v
        return check_enum
    if kind == "float_list":
        def check_list(v):
            if type(v) is not list:
                raise SchemaError(f"expected a list of numbers, got {type(v).__name__}", name)
            if len(v) > schema_max_list:
                raise SchemaError(f"list longer than {schema_max_list} items", name)
            out = []
            for item in v:
                if not _is_number(item):
                    raise SchemaError(f"list item is not a number: {item!r}", name)
                try:
                    item = float(item)
                except OverflowError:
                    raise SchemaError("list item too large for a float", name) from None
                if item - item != 0.0:
                    raise SchemaError("list item is not finite", name)
                out.append(item)
            return out
        return check_list
    raise SchemaError(f"unknown field type {kind!r}", name)  # pragma: no cover


try:
    from bridge._schemacheck import accept as _accept
    # accept(msg, *spec) in one call, without the argument tuple (`validate`)
    from bridge._schemacheck import accept_spec as _accept_spec
except ImportError:     # not built (``make setup`` builds it): the per-field checks alone
    _accept = _accept_spec = None


def _fast_check(schema: Schema, spec: dict) -> tuple:
    """The arguments after ``msg`` of the compiled check
    ``bridge._schemacheck.accept(msg, ...)`` for one message type.

    ``accept`` is True when ``msg`` conforms as it is, nothing to normalise:
    exactly the declared fields, each float a finite float, each int an int,
    each bool a bool, each string within the length limit, each enum one of
    its values, each list a list of at most ``max_list`` finite floats.
    Anything else goes through `validate`'s field-by-field checks, which
    accept it after normalising (an int in a float field) or name what is
    wrong. The compiled check costs a small fraction of the per-field checks
    (docs/PERFORMANCE.md section 9 has the instruction counts).
    """
    kinds: dict = {}
    for name, f in spec["fields"].items():
        kinds.setdefault(f["type"], []).append(name)
    # interned, so that a key made in Python code (keyword arguments) is found by identity
    names = lambda kind: tuple(map(sys.intern, kinds.get(kind, ())))
    enums = tuple((sys.intern(n), frozenset(spec["fields"][n]["values"])) for n in kinds.get("enum", ()))
    return (len(spec["fields"]) + len(ENVELOPE), names("float"), names("int"), names("bool"),
            names("string"), schema.max_string, enums, names("float_list"), schema.max_list)


def _compiled(schema: Schema) -> dict:
    """Per message type: a tuple of (field name, is_float, checker), built once per schema."""
    cache = _COMPILED.get(id(schema))
    if cache is None or cache[0] is not schema:
        # (name, is_float_field, checker): a finite float in a float field is
        # accepted inline, everything else goes through its checker
        table = {t: tuple((n, f["type"] == "float",
                           _compile_field(schema.max_string, schema.max_list, n, f))
                          for n, f in spec["fields"].items())
                 for t, spec in schema.types.items()}
        cache = (schema, table)
        _COMPILED[id(schema)] = cache
    return cache[1]


_COMPILED: dict = {}

#: The default schema's compiled-check arguments by message type (empty when
#: the check is not built), so that `validate` finds them in one lookup.
_FAST: dict = ({t: _fast_check(SCHEMA, spec) for t, spec in SCHEMA.types.items()}
               if _accept is not None else {})


def validate(msg: Any, schema: Schema = SCHEMA) -> dict:
    """Check a message against the schema and return it normalised.

    Parameters
    ----------
    msg : dict
        ``{"type": T, "seq": N, ...fields}``.

    Returns
    -------
    dict
        The message itself when it conforms as it is (the usual case, the
        compiled check of `_fast_check`); else a copy with ints in float
        fields converted to float.

    Raises
    ------
    SchemaError
        Not an object, unknown type, bad ``seq``, a missing or extra field, a
        value of the wrong type, a non-finite number, an overlong string/list.
    """
    if type(msg) is dict and schema is SCHEMA:
        # the usual case: the compiled check of the message as it is
        mtype = msg.get("type")
        if type(mtype) is str:
            fast = _FAST.get(mtype)
            if fast is not None and _accept_spec(msg, fast):
                return msg
    return _validate_fields(msg, schema)


def _validate_fields(msg: Any, schema: Schema) -> dict:
    """`validate` field by field: normalises, or names what is wrong."""
    if type(msg) is not dict:
        raise SchemaError("message is not a JSON object")
    mtype = msg.get("type")
    if type(mtype) is not str:
        raise SchemaError("missing or non-string 'type'", "type")
    fields = _compiled(schema).get(mtype)
    if fields is None:
        raise SchemaError(f"unknown message type {mtype!r}", "type")
    seq = msg.get("seq")
    if type(seq) is not int or seq < 0:
        raise SchemaError("missing or invalid 'seq' (a non-negative integer)", "seq")
    if len(msg) != len(fields) + 2:
        declared = {n for n, _, _ in fields}
        for key in msg:
            if key not in declared and key not in ENVELOPE:
                raise SchemaError(f"unexpected field for {mtype}", str(key))
    out = {"type": mtype, "seq": seq}
    for name, is_float, check in fields:
        try:
            value = msg[name]
        except KeyError:
            raise SchemaError(f"missing field for {mtype}", name) from None
        if is_float and type(value) is float and value - value == 0.0:
            out[name] = value           # the common case, checked inline
        else:
            out[name] = check(value)
    return out


def encode(msg: dict, schema: Schema = SCHEMA) -> bytes:
    """Validate and serialise a message to UTF-8 JSON bytes."""
    valid = validate(msg, schema)
    data = None
    if _orjson is not None:
        try:
            data = _orjson.dumps(valid)
        except TypeError:      # e.g. an int beyond 64 bits: the standard library's way
            data = None
    if data is None:
        data = _ENCODER.encode(valid).encode()
    if len(data) > schema.max_message_bytes:
        raise SchemaError(f"message of {len(data)} bytes exceeds {schema.max_message_bytes}")
    return data


def _no_constants(token: str):
    raise SchemaError(f"non-finite number {token} is not allowed")


#: One encoder and one decoder for every message (``json.dumps``/``json.loads``
#: with options would build a new one per call).
_ENCODER = json.JSONEncoder(allow_nan=False, separators=(",", ":"))
_DECODER = json.JSONDecoder(parse_constant=_no_constants)

# orjson (requirements.txt), when installed, parses and writes the messages
# faster than the standard library (figures: docs/PERFORMANCE.md section 2).
# It is a strict RFC 8259 codec: whatever it refuses (NaN literals, ints
# beyond 64 bits, malformed text) goes to the standard library's decoder
# above, which either accepts it or names what is wrong. Floats round-trip
# exactly either way (shortest repr), so a run's logs do not depend on it.
try:
    import orjson as _orjson
except ImportError:     # pragma: no cover - the standard library alone works too
    _orjson = None


def decode(data: bytes, schema: Schema = SCHEMA) -> dict:
    """Parse and validate received bytes.

    Raises
    ------
    SchemaError
        Oversize, not UTF-8, not JSON, or not conforming to the schema.
    """
    if len(data) > schema.max_message_bytes:
        raise SchemaError(f"message of {len(data)} bytes exceeds {schema.max_message_bytes}")
    if _orjson is not None:
        try:
            return validate(_orjson.loads(data), schema)
        except _orjson.JSONDecodeError:
            pass               # the standard library's decoder names the problem
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        raise SchemaError("message is not UTF-8 text") from None
    try:
        obj = _DECODER.decode(text)
    except SchemaError:
        raise
    except (ValueError, RecursionError) as exc:
        raise SchemaError(f"message is not JSON: {exc}") from None
    return validate(obj, schema)


def make(msg_type: str, seq: int = 0, **fields) -> dict:
    """Build a message dict (not yet validated)."""
    msg = {"type": msg_type, "seq": seq}
    msg.update(fields)
    return msg


def error_reply(seq: int, reason: str, field: str = "") -> dict:
    """The ``error`` reply for a refused request, ``reason`` clipped to fit."""
    return {"type": "error", "seq": seq, "reason": reason[: SCHEMA.max_string],
            "field": field[: SCHEMA.max_string]}
