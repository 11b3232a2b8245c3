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


def _check_field(schema: Schema, name: str, spec: dict, value: Any) -> Any:
    kind = spec["type"]
    if kind == "float":
        if not _is_number(value):
            raise SchemaError(f"expected a number, got {type(value).__name__}", name)
        value = float(value)
        if not math.isfinite(value):
            raise SchemaError("number is not finite", name)
        return value
    if kind == "int":
        if not isinstance(value, int) or isinstance(value, bool):
            raise SchemaError(f"expected an integer, got {type(value).__name__}", name)
        return value
    if kind == "bool":
        if not isinstance(value, bool):
            raise SchemaError(f"expected a boolean, got {type(value).__name__}", name)
        return value
    if kind == "string":
        if not isinstance(value, str):
            raise SchemaError(f"expected a string, got {type(value).__name__}", name)
        if len(value) > schema.max_string:
            raise SchemaError(f"string longer than {schema.max_string} characters", name)
        return value
    if kind == "enum":
        if not isinstance(value, str) or value not in spec["values"]:
            raise SchemaError(f"expected one of {spec['values']}, got {value!r}", name)
        return value
    if kind == "float_list":
        if not isinstance(value, list):
            raise SchemaError(f"expected a list of numbers, got {type(value).__name__}", name)
        if len(value) > schema.max_list:
            raise SchemaError(f"list longer than {schema.max_list} items", name)
        out = []
        for item in value:
            if not _is_number(item):
                raise SchemaError(f"list item is not a number: {item!r}", name)
            item = float(item)
            if not math.isfinite(item):
                raise SchemaError("list item is not finite", name)
            out.append(item)
        return out
    raise SchemaError(f"unknown field type {kind!r}", name)  # pragma: no cover


def validate(msg: Any, schema: Schema = SCHEMA) -> dict:
    """Check a message against the schema and return it normalised.

    Parameters
    ----------
    msg : dict
        ``{"type": T, "seq": N, ...fields}``.

    Returns
    -------
    dict
        The same message with ints in float fields converted to float.

    Raises
    ------
    SchemaError
        Not an object, unknown type, bad ``seq``, a missing or extra field, a
        value of the wrong type, a non-finite number, an overlong string/list.
    """
    if not isinstance(msg, dict):
        raise SchemaError("message is not a JSON object")
    mtype = msg.get("type")
    if not isinstance(mtype, str):
        raise SchemaError("missing or non-string 'type'", "type")
    fields = schema.fields(mtype)
    seq = msg.get("seq")
    if not isinstance(seq, int) or isinstance(seq, bool) or seq < 0:
        raise SchemaError("missing or invalid 'seq' (a non-negative integer)", "seq")
    for key in msg:
        if key not in fields and key not in ENVELOPE:
            raise SchemaError(f"unexpected field for {mtype}", str(key))
    out = {"type": mtype, "seq": seq}
    for name, spec in fields.items():
        if name not in msg:
            raise SchemaError(f"missing field for {mtype}", name)
        out[name] = _check_field(schema, name, spec, msg[name])
    return out


def encode(msg: dict, schema: Schema = SCHEMA) -> bytes:
    """Validate and serialise a message to UTF-8 JSON bytes."""
    data = json.dumps(validate(msg, schema), allow_nan=False, separators=(",", ":")).encode()
    if len(data) > schema.max_message_bytes:
        raise SchemaError(f"message of {len(data)} bytes exceeds {schema.max_message_bytes}")
    return data


def _no_constants(token: str):
    raise SchemaError(f"non-finite number {token} is not allowed")


def decode(data: bytes, schema: Schema = SCHEMA) -> dict:
    """Parse and validate received bytes.

    Raises
    ------
    SchemaError
        Oversize, not UTF-8, not JSON, or not conforming to the schema.
    """
    if len(data) > schema.max_message_bytes:
        raise SchemaError(f"message of {len(data)} bytes exceeds {schema.max_message_bytes}")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        raise SchemaError("message is not UTF-8 text") from None
    try:
        obj = json.loads(text, parse_constant=_no_constants)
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
