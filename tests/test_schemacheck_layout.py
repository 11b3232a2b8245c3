"""bridge/_schemacheck.c's learned layouts: ``accept_spec`` through a layout it
learned gives what ``accept`` itself gives, on messages with the learned keys
in the learned order and on messages that differ from them in every way
(a value of each wrong kind, a key missing, extra, renamed, moved, the same
name as another string object)."""

from __future__ import annotations

import math
import random

import pytest

from bridge import schema

pytestmark = pytest.mark.skipif(schema._accept_spec is None, reason="bridge/_schemacheck.so not built")

BAD_VALUES = [None, True, False, 0, 1, -1, 2 ** 70, 0.5, math.nan, math.inf, -math.inf, "", "x" * 5000,
              "hold", "sector", [], [0.1, 0.2], [1], [math.nan], ["a"], (0.1,), {}, b"x"]


def _valid(mtype: str, rng: random.Random) -> dict:
    """A message of ``mtype`` that conforms as it is, fields in the schema's order."""
    msg = {"type": mtype, "seq": rng.randrange(0, 10 ** 6)}
    for name, f in schema.SCHEMA.fields(mtype).items():
        kind = f["type"]
        msg[name] = (rng.uniform(-5, 5) if kind == "float" else rng.randrange(-3, 3) if kind == "int"
                     else rng.random() < 0.5 if kind == "bool" else "ok" if kind == "string"
                     else rng.choice(f["values"]) if kind == "enum"
                     else [rng.uniform(-1, 1) for _ in range(rng.randrange(4))])
    return msg


def _variants(msg: dict, rng: random.Random):
    keys = [k for k in msg if k != "type"]
    for k in keys:                          # each value of each wrong kind
        for v in BAD_VALUES:
            yield {**msg, k: v}
    yield {k: v for k, v in msg.items() if k != keys[-1]}          # a key missing
    yield {**msg, "extra": 1.0}                                    # one too many
    d = dict(msg)
    d[keys[0]] = d.pop(keys[0])                                    # a key moved to the end
    yield d
    if len(keys) > 2:
        a, b = rng.sample(keys, 2)                                 # two keys in each other's places
        yield {(b if k == a else a if k == b else k): v for k, v in msg.items()}
    d = {}
    for k, v in msg.items():                                       # equal names, other string objects
        d["".join(list(k))] = v
    yield d
    yield {**msg, "seq": -1}


@pytest.mark.parametrize("mtype", sorted(schema.SCHEMA.types))
def test_a_learned_layout_answers_as_accept_does(mtype):
    from bridge import _schemacheck
    rng = random.Random(f"layout-{mtype}")
    # a spec of its own (the same values, another tuple; tuple(t) would be t
    # itself): the layouts are learned per spec object, once, and the
    # engine's runs earlier in the session may have taught the shared spec
    # another key order, which these messages would never match (accept_spec
    # would then only ever ask accept itself, and the comparisons below could
    # not fail)
    spec = tuple(list(schema._FAST[mtype]))
    assert spec == schema._FAST[mtype] and spec is not schema._FAST[mtype]
    assert len(_schemacheck.learned_layouts()) < _schemacheck.N_LAYOUTS, "no room left to learn this spec's layout"
    first = _valid(mtype, rng)
    assert _schemacheck.accept_spec(first, spec) is True
    n = len(_schemacheck.learned_layouts())
    assert any(s is spec for s in _schemacheck.learned_layouts())
    checked = 0
    for _ in range(20):
        msg = _valid(mtype, rng)
        assert _schemacheck.accept_spec(msg, spec) is _schemacheck.accept(msg, *spec) is True
        for m in _variants(msg, rng):
            assert _schemacheck.accept_spec(m, spec) is _schemacheck.accept(m, *spec), m
            checked += 1
    assert len(_schemacheck.learned_layouts()) == n   # nothing more learned, nothing forgotten
    assert checked > 100


@pytest.mark.parametrize("mtype", sorted(schema.SCHEMA.types))
def test_a_layout_is_read_the_same_from_every_table_shape(mtype):
    """The learned layout's walk reads a dict of str keys with no hole as its
    entries (common/_dictwalk.h) and any other table with PyDict_Next: the
    same answer, accept()'s, for the same pairs in every shape, a value
    wrong or not."""
    from bridge import _schemacheck
    from tests.compiled_helpers import dict_shapes
    rng = random.Random(f"shapes-{mtype}")
    spec = tuple(list(schema._FAST[mtype]))
    assert len(_schemacheck.learned_layouts()) < _schemacheck.N_LAYOUTS, "no room left to learn this spec's layout"
    assert _schemacheck.accept_spec(_valid(mtype, rng), spec) is True
    assert any(s is spec for s in _schemacheck.learned_layouts())
    for _ in range(10):
        msg = _valid(mtype, rng)
        for m in [msg] + [{**msg, k: v} for k in rng.sample(list(msg), 2) for v in rng.sample(BAD_VALUES, 4)]:
            want = _schemacheck.accept(m, *spec)
            for shaped in dict_shapes(m):
                assert _schemacheck.accept_spec(shaped, spec) is want, (m, shaped)


def test_an_enum_s_member_found_once_is_known_by_identity():
    """The walk keeps, per enum field, the str it last found in the field's
    frozenset, and takes that very object without the set's look-up: each
    answer is still accept()'s, for that object, an equal str of another
    object, a str not in the set, and a str subclass."""
    from bridge import _schemacheck
    rng = random.Random("enum-members")

    class S(str):
        pass

    checked = 0
    for mtype in sorted(schema.SCHEMA.types):
        enums = [(n, f["values"]) for n, f in schema.SCHEMA.fields(mtype).items() if f["type"] == "enum"]
        if not enums:
            continue
        spec = tuple(list(schema._FAST[mtype]))
        assert _schemacheck.accept_spec(_valid(mtype, rng), spec) is True
        for name, values in enums:
            for v in list(values) + ["".join(list(v)) for v in values] + ["nope", S(values[0]), ""]:
                for _ in range(2):
                    m = {**_valid(mtype, rng), name: v}
                    assert _schemacheck.accept_spec(m, spec) is _schemacheck.accept(m, *spec), (mtype, name, v)
                    checked += 1
    assert checked > 10


def test_the_c_api_is_accept_spec():
    """bridge._schemacheck.C_ACCEPT, the capsule engine/_fused.c calls
    accept_spec through (bridge/_schemacheck_api.h): the module's own
    accept_spec is that C function, so the Python call and the C one give
    the same answers; the engine takes it only for that very function."""
    from bridge import _schemacheck
    assert type(_schemacheck.C_ACCEPT).__name__ == "PyCapsule"
    assert "bridge._schemacheck.C_ACCEPT" in repr(_schemacheck.C_ACCEPT)
    with pytest.raises(TypeError):
        _schemacheck.accept_spec({}, (1, 2))
    with pytest.raises(TypeError):
        _schemacheck.accept_spec({})


def test_a_meddling_enum_set_is_not_learned():
    """An enum's frozenset holding a str subclass: the set's look-up of an
    equal str calls that element's __eq__, which can change the message
    under the walk (here: its table resized, a later value replaced).  The
    learned walk reads the dict's table in place (common/_dictwalk.h), so
    it must not run Python code: a spec whose sets are not of exact str
    alone is not learned, and accept() answers every time (here False: it
    checks the lists after the enums and sees the replaced value)."""
    from bridge import _schemacheck
    state = {"msg": None}

    class S(str):
        __hash__ = str.__hash__

        def __eq__(self, other):
            m, state["msg"] = state["msg"], None
            if m is not None:
                m.update({f"x{i}": 0.0 for i in range(20)})
                m["vals"] = [math.nan]
            return str.__eq__(self, other)

    spec = (4, (), (), (), (), 64, (("mode", frozenset({S("idle")})),), ("vals",), 8)

    def make():
        return {"type": "t", "seq": 1, "mode": "".join(["id", "le"]), "vals": [1.0]}

    assert _schemacheck.accept_spec(make(), spec) is _schemacheck.accept(make(), *spec) is True
    keep = []                               # the replaced lists stay alive: a stale table reads them
    for _ in range(3):
        m, ref = make(), make()
        keep += [m["vals"], ref["vals"]]
        state["msg"] = ref
        want = _schemacheck.accept(ref, *spec)
        state["msg"] = m
        assert _schemacheck.accept_spec(m, spec) is want is False
        assert len(m) == len(ref) == 24 and m["vals"][0] != m["vals"][0]
    assert not any(s is spec for s in _schemacheck.learned_layouts())
