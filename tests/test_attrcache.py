"""The compiled tick's attribute sites (common/_attrcache.h: an instance's
attribute read and written at the index the interpreter's specialised
bytecode uses) against Python's own getattr and setattr.

`engine._fused.attr_get` / `attr_set` go through one site each, the code the
tick's sites run; each case compares them with the builtins on the same
object: the value (the same object), or the exception's type and words, and
what a setter or a __getattr__ saw. The sites must also have learned where
they should (`attr_sites`), so the cases cannot pass by the generic code
alone. Then five_pose played back with the sites on and off: the same logs.
"""

from __future__ import annotations

import gc
import os
import random
import sys
import weakref

import pytest

from engine import fused

pytestmark = pytest.mark.skipif(not fused.COMPILED, reason=f"engine/_fused.so not built ({fused.COMPILED_REASON})")

if fused.COMPILED:
    from engine import _fused as F

#: the sites are used on this interpreter (CPython 3.11's layout)
CACHED = sys.version_info[:2] == (3, 11)


def _get(obj, name):
    try:
        return ("ok", getattr(obj, name))
    except Exception as exc:               # noqa: BLE001 - compared as they are
        return ("err", type(exc), str(exc))


def _cget(obj, name):
    try:
        return ("ok", F.attr_get(obj, name))
    except Exception as exc:               # noqa: BLE001
        return ("err", type(exc), str(exc))


def _same_get(obj, name):
    a, b = _cget(obj, name), _get(obj, name)
    # the same object, or an equal one made by each call (a property's, a __getattr__'s)
    same = a[1] is b[1] or (type(a[1]) is type(b[1]) and a[1] == b[1]) if a[0] == "ok" else a[1:] == b[1:]
    assert a[0] == b[0] and same, (name, a, b)
    return a


def _set_both(make, name, value):
    """setattr on one fresh object and attr_set on another; the outcomes and the objects' attributes."""
    out = []
    for how in (setattr, F.attr_set):
        obj = make()
        try:
            how(obj, name, value)
            r = ("ok",)
        except Exception as exc:           # noqa: BLE001
            r = ("err", type(exc), str(exc))
        out.append((r, _get(obj, name), sorted(vars(obj)) if hasattr(obj, "__dict__") else None))
    assert out[0] == out[1], out
    return out[0]


@pytest.fixture(autouse=True)
def _sites_on():
    was = F.attr_cache(True)
    yield
    F.attr_cache(was)


class Plain:
    kind = "class default"

    def __init__(self):
        self.a = [1]
        self.b = None
        self.c = 2.5

    def method(self):
        return self.a


def test_an_instances_own_value_is_read_at_its_index():
    p = Plain()
    for name in ("a", "b", "c"):
        assert _same_get(p, name)[1] is getattr(p, name)
    if CACHED:
        tag, no_tag, ix = F.attr_sites()[0]
        assert tag != 0 and ix == 2        # c, the third of the shared keys
    # another instance of the same type: its own values
    q = Plain()
    q.c = 7.0
    assert _same_get(q, "c")[1] == 7.0


def test_missing_class_and_method_attributes_are_the_generic_codes():
    p = Plain()
    _same_get(p, "missing")                 # AttributeError, its words
    assert _same_get(p, "kind")[1] == "class default"
    p.kind = "own"
    assert _same_get(p, "kind")[1] == "own"  # the instance's value before the class's
    del p.kind
    assert _same_get(p, "kind")[1] == "class default"
    del p.b
    _same_get(p, "b")                       # deleted: AttributeError
    p.b = 3
    assert _same_get(p, "b")[1] == 3
    m = F.attr_get(p, "method")
    assert m() is p.a                       # a bound method, from the class


def test_a_data_descriptor_is_called_and_is_never_learned():
    seen = []

    class Prop:
        def __init__(self):
            self.__dict__["x"] = "shadowed"

        @property
        def x(self):
            seen.append("get")
            return "property"

    p = Prop()
    other = Plain()
    other.x = 1
    _same_get(other, "x")                   # the site learns Plain's x first
    before = F.attr_sites()[0]
    assert _same_get(p, "x")[1] == "property"
    assert seen == ["get", "get"]
    if CACHED:
        assert before[0] != 0 and F.attr_sites()[0][0] == before[0]   # still Plain's: Prop not learned
        assert F.attr_sites()[0][1] != 0           # Prop refused once, remembered


def test_a_class_changed_after_the_site_learned_is_seen_at_once():
    class C:
        def __init__(self):
            self.v = "own"

    c = C()
    assert _same_get(c, "v")[1] == "own"
    C.v = property(lambda self: "from the property")
    assert _same_get(c, "v")[1] == "from the property"
    assert _same_get(c, "v")[1] == "from the property"   # the new tag given by the first read
    if CACHED:
        assert F.attr_sites()[0][1] != 0    # C's new tag refused: a data descriptor
    del C.v
    assert _same_get(c, "v")[1] == "own"

    class Base:
        pass

    class Sub(Base):
        def __init__(self):
            self.w = 1

    s = Sub()
    assert _same_get(s, "w")[1] == 1
    Base.w = property(lambda self: "base's property")   # a base's change renews the subclass's tag
    assert _same_get(s, "w")[1] == "base's property"


def test_a_class_attribute_whose_own_class_gains_a_setter_is_seen_at_once():
    # The class attribute's class is a Python class: giving it __set__ later makes
    # the attribute a data descriptor without a new tag for the class holding it
    # (specialize.c's MUTABLE: the interpreter never specialises such a name).
    class Descr:
        def __get__(self, obj, tp=None):
            return "from the descriptor"

    class Holder:
        x = Descr()

        def __init__(self):
            self.x = "own"

    h = Holder()
    for _ in range(2):
        assert _same_get(h, "x")[1] == "own"
    set_seen = []
    Descr.__set__ = lambda self, obj, v: set_seen.append(v)
    assert _same_get(h, "x")[1] == "from the descriptor"
    out = _set_both(Holder, "x", "stored")
    assert out[1] == ("ok", "from the descriptor") and set_seen == ["own", "stored"] * 2


def test_a_materialised_or_replaced_dict_and_a_new_class_are_read_as_python_reads():
    p = Plain()
    _same_get(p, "c")
    vars(p)["c"] = "through vars"          # the values become a dict
    assert _same_get(p, "c")[1] == "through vars"
    p.__dict__ = {"c": "a new dict"}
    assert _same_get(p, "c")[1] == "a new dict"

    class Other:
        def __init__(self):
            self.c = "other"

    q = Plain()
    _same_get(q, "c")
    q.__class__ = Other
    assert _same_get(q, "c")[1] == 2.5     # q's own values, now read for Other's type
    _same_get(q, "kind")                    # Other has no class default


def test_an_instance_with_a_dict_is_read_from_its_entry_at_the_hint():
    """More attributes than the shared keys hold (30): the values become a
    dict, read at the entry's index; keys added, deleted, the dict
    resized, a non-str key and a dict subclass put in its place."""
    class Many:
        def __init__(self):
            for i in range(40):
                setattr(self, f"a{i}", i)

    m = Many()
    for name in ("a0", "a35", "a39", "a35"):
        assert _same_get(m, name)[1] == int(name[1:])
    for i in range(40, 200):                # resized: the entries move
        setattr(m, f"a{i}", i)
    assert _same_get(m, "a35")[1] == 35
    del m.a3
    del m.a35
    _same_get(m, "a35")                     # AttributeError
    m.a35 = "back"
    assert _same_get(m, "a35")[1] == "back"
    _same_get(m, "a199")
    vars(m)[1] = "an int key"               # a dict of any keys: the generic code
    assert _same_get(m, "a199")[1] == 199

    class D(dict):
        def __getitem__(self, k):
            return "never asked"

    m.__dict__ = D(a199="in the subclass")
    assert _same_get(m, "a199")[1] == "in the subclass"
    n = Many()
    vars(n)                                 # a split dict (the shared keys and values)
    n.a39 = 39.5
    assert _same_get(n, "a39")[1] == 39.5
    p = Plain()
    vars(p)
    assert _same_get(p, "c")[1] == 2.5
    del p.c
    _same_get(p, "c")


def test_getattr_getattribute_slots_and_builtins_are_the_generic_codes():
    calls = []

    class Hook:
        def __init__(self):
            self.here = 1

        def __getattr__(self, name):
            calls.append(name)
            return f"hooked {name}"

    class Every:
        def __init__(self):
            self.here = 1

        def __getattribute__(self, name):
            calls.append(("all", name))
            return object.__getattribute__(self, name)

    class Slots:
        __slots__ = ("s",)

        def __init__(self):
            self.s = "slot"

    h, e, s = Hook(), Every(), Slots()
    assert _same_get(h, "here")[1] == 1
    assert _same_get(h, "nowhere")[1] == "hooked nowhere"
    assert calls == ["nowhere", "nowhere"]
    calls.clear()
    assert _same_get(e, "here")[1] == 1
    assert calls == [("all", "here")] * 2
    assert _same_get(s, "s")[1] == "slot"
    _same_get(s, "t")
    for obj, name in ((1, "real"), (sys, "path"), (Plain, "kind"), ({}, "get"), ("x", "upper"), (None, "x")):
        _same_get(obj, name)

    class Name(str):
        pass
    p = Plain()
    assert F.attr_get(p, Name("a")) is p.a
    with pytest.raises(TypeError):
        F.attr_get(p, 3)


def test_stores_replace_in_place_and_everything_else_is_setattr():
    assert _set_both(Plain, "c", 9.0)[1] == ("ok", 9.0)       # a value replaced
    assert _set_both(Plain, "new", 1)[2] == ["a", "b", "c", "new"]   # a new attribute
    seen = []

    class Prop:
        def __init__(self):
            self.other = 0

        @property
        def x(self):
            return "p"

        @x.setter
        def x(self, v):
            seen.append(v)

    _set_both(Prop, "x", 5)
    assert seen == [5, 5]

    class RO:
        def __init__(self):
            object.__setattr__(self, "v", 1)

        def __setattr__(self, name, value):
            raise AttributeError(f"{name} is read-only")

    _set_both(RO, "v", 2)

    class Slots:
        __slots__ = ("s",)

    _set_both(Slots, "s", 1)
    _set_both(Slots, "t", 1)

    def deleted():
        p = Plain()
        del p.b
        return p
    assert _set_both(deleted, "b", "back")[1] == ("ok", "back")   # the insertion order's own path

    p = Plain()
    F.attr_set(p, "c", 1.0)
    if CACHED:
        assert F.attr_sites()[1][0] != 0
    vars(p)
    F.attr_set(p, "c", "in the dict")
    assert p.c == "in the dict" and vars(p)["c"] == "in the dict"


def test_the_references_are_the_builtins():
    class Obj:
        pass

    p = Plain()
    old = Obj()
    p.c = old
    r = weakref.ref(old)
    del old
    got = F.attr_get(p, "c")
    assert sys.getrefcount(got) == 3        # p's, got's, the call's argument
    del got
    new = Obj()
    n0 = sys.getrefcount(new)
    F.attr_set(p, "c", new)
    gc.collect()
    assert r() is None                      # the old value released
    assert sys.getrefcount(new) == n0 + 1   # held by p once
    for _ in range(10_000):
        F.attr_set(p, "c", new)
        F.attr_get(p, "c")
    assert sys.getrefcount(new) == n0 + 1


def test_random_operations_read_as_python_reads():
    """Gets, sets, deletes, class attributes and properties, dicts made
    and classes swapped at random on a few objects: attr_get always agrees
    with getattr, and attr_set leaves what setattr leaves."""
    rnd = random.Random(20261217)
    names = ["a", "b", "c", "d"]

    class K1:
        pass

    class K2:
        pass

    objs = []
    for i in range(4):
        o = (K1 if i % 2 else K2)()
        for n in names[: 2 + i % 3]:
            setattr(o, n, i)
        objs.append(o)
    for step in range(3000):
        o = rnd.choice(objs)
        n = rnd.choice(names)
        op = rnd.random()
        if op < 0.5:
            _same_get(o, n)
        elif op < 0.75:
            said = []
            for how in (F.attr_set, setattr):   # the same store twice: the same outcome
                try:
                    how(o, n, step)
                    said.append(None)
                except AttributeError as exc:   # a property without a setter
                    said.append(str(exc))
            assert said[0] == said[1]
        elif op < 0.82:
            try:
                delattr(o, n)
            except AttributeError:
                pass
        elif op < 0.88:
            cls = rnd.choice((K1, K2))
            if n in cls.__dict__:
                delattr(cls, n)
            else:
                setattr(cls, n, property(lambda self, n=n: f"prop {n}") if rnd.random() < 0.5 else f"class {n}")
        elif op < 0.92:
            o.__class__ = K2 if type(o) is K1 else K1
        elif op < 0.94:
            vars(o)                         # made a dict
        for x in objs:
            for m in names:
                _same_get(x, m)


def test_five_pose_playback_gives_the_same_logs_with_the_sites_off(tmp_path):
    from engine import scripted
    path = os.path.join(os.path.dirname(__file__), "data", "five_pose_seed1_directives.json")
    got = []
    for on in (True, False):
        F.attr_cache(on)
        got.append(scripted.run(path, str(tmp_path / str(on)))["md5"])
    assert got[0] == got[1]
    assert got[0]["telemetry.csv"].startswith("4566aaa0")
