"""sim/csvrow.py and its compiled formatter (sim/_csvrow.cc) against the logs' own rules.

The world's telemetry and sonar lines must be the bytes `run.runlog.CsvLog`
writes (`run.runlog.fmt` per cell, ``repr`` for floats): checked here
against ``repr`` on random doubles of every magnitude, and against
`CsvLog`'s file for rows with every kind of cell.
"""

from __future__ import annotations

import math
import os
import random
import struct

import pytest

from run.runlog import CsvLog, fmt
from sim import csvrow

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
BUILT = os.path.exists(os.path.join(ROOT, "sim", "_csvrow.so"))

EDGES = [0.0, -0.0, 1.0, -1.0, 0.1, 0.5, 1e16, 1e15, 9.999999999999998e15, 1.0000000000000002e16,
         1e-4, 1e-5, 0.00011, 9.99999e-5, 5e-324, -5e-324, 2.2250738585072014e-308,
         1.7976931348623157e308, -1.7976931348623157e308, 1e22, 1e23, 1e100, 1e-100, 123456789.0,
         100.00001100666667, -3.1202292762389124e-05, 0.30000000000000004, 2.0 ** 53, 2.0 ** 53 + 2,
         math.pi, -math.e, math.inf, -math.inf, math.nan, -math.nan]


class Sub(float):
    def __repr__(self):
        return "sub!"


class Weird:
    def __str__(self):
        return 'a,"b"'


ROWS = [
    [0.0, "", -2.0, 1e-05, 0.0001, "hold", "", True, False, 0, -17, 10 ** 20],
    [49.9, "pose2", 2.129226962812067, -1.3290963427009879, "a,b", 'q"x', "line\nbreak", "cr\r", None],
    [Sub(1.5), Weird(), "ünïcode", math.inf, -math.inf, math.nan, 3, 1],
    [],
]


def _random_doubles(n: int, seed: int):
    rnd = random.Random(seed)
    for _ in range(n):
        yield struct.unpack("<d", struct.pack("<Q", rnd.getrandbits(64)))[0]     # every bit pattern
        yield rnd.uniform(-10.0, 10.0) * 10.0 ** rnd.randint(-9, 18)            # the logs' magnitudes
        yield round(rnd.uniform(-5.0, 5.0), rnd.randint(0, 6))                  # short decimals


@pytest.mark.skipif(not BUILT, reason="sim/_csvrow.so not built (make setup builds it)")
def test_the_compiled_formatter_is_used_and_writes_floats_as_repr():
    from sim._csvrow import float_repr
    assert csvrow.COMPILED and csvrow.csv_line is not csvrow.csv_line_python
    for x in EDGES:
        assert float_repr(x) == repr(x), x
    bad = [x for x in _random_doubles(150_000, seed=17) if float_repr(x) != repr(x)]
    assert not bad, [(repr(x), float_repr(x)) for x in bad[:5]]


def _edge_doubles():
    """Doubles where shortest digits are hard: each power of two from the
    smallest subnormal up with its neighbours (the bounds' asymmetry at a
    power of two), each power of ten and its neighbours, integers around
    2**53, short decimals, the extremes."""
    for e in range(-1074, 1024):
        v = math.ldexp(1.0, e)
        below, above = math.nextafter(v, 0.0), math.nextafter(v, math.inf)
        yield from (v, below, math.nextafter(below, 0.0), above, math.nextafter(above, math.inf))
    for p in range(-325, 309):
        v = float(f"1e{p}")
        yield from (v, math.nextafter(v, 0.0), math.nextafter(v, math.inf))
    for i in range(1, 100_000):
        yield from (float(i), i / 1000, float(2 ** 53 + i), i * 1e-300, i * 1e300)
    yield from (5e-324, 2.2250738585072014e-308, 2.225073858507201e-308, 1.7976931348623157e308)


@pytest.mark.skipif(not BUILT, reason="sim/_csvrow.so not built (make setup builds it)")
def test_the_shortest_digits_are_repr_and_to_chars_on_millions_of_doubles():
    """common/_shortest.h (Ryu's algorithm) against two other methods: repr itself
    (David Gay's dtoa) on 1.5 million doubles of every bit pattern, of the
    logs' magnitudes and of the hard cases, and std::to_chars' digits (the way
    these lines were written before) on 6 million more, compared in C."""
    import array
    from sim._csvrow import float_repr, float_repr_tochars, floats_differ
    edges = [x for x in _edge_doubles() if math.isfinite(x)]
    rnd = random.Random(20261216)
    for x in EDGES:
        assert float_repr_tochars(x) == repr(x), x                # the second method itself
    bad = [x for x in edges if float_repr(x) != repr(x)]
    bad += [x for x in _random_doubles(350_000, seed=29) if float_repr(x) != repr(x)]
    assert not bad, [(repr(x), float_repr(x)) for x in bad[:5]]
    bits = array.array("Q", (rnd.getrandbits(64) for _ in range(4_000_000)))
    xs = array.array("d")
    xs.frombytes(bits.tobytes())                                  # every bit pattern
    xs.extend(rnd.uniform(-10.0, 10.0) * 10.0 ** rnd.randint(-12, 18) for _ in range(2_000_000))
    xs.extend(edges)
    assert len(xs) > 6_000_000
    differ = floats_differ(xs)
    assert not differ, [(repr(xs[i]), float_repr(xs[i]), float_repr_tochars(xs[i])) for i in differ[:5]]


def test_a_time_s_thousandths_digits_are_repr():
    """A line's first cell and a ping's t (usually a time) have their digits
    found as thousandths first (common/_shortest.h phx_thousandths): that text
    against the Ryu text (itself repr, above) on every n / 1000 below 2000,
    random ones below 1e9 with their neighbours (which are not), the bounds
    0.001 and 1e9, both signs, every bit pattern; and against repr itself in
    the lines."""
    import array
    from sim._csvrow import buffer_pings, csv_line_mapped as c_mapped, LineBuffer, times_differ
    rnd = random.Random(20261217)
    xs = array.array("d")
    for n in range(2_000_000):
        xs.append(n / 1000)
    for _ in range(300_000):
        x = rnd.randrange(1, 10 ** 12) / rnd.choice((10, 100, 1000))
        xs.extend((x, math.nextafter(x, 0.0), math.nextafter(x, math.inf), rnd.uniform(0.0, 1e9)))
    xs.extend((0.001, math.nextafter(0.001, 0.0), 0.0005, 0.0015, 1e9, math.nextafter(1e9, 0.0), 999999999.999,
               1 / 3, 2.0 ** -10, 1e15, 123456789012.5))
    xs.extend([-x for x in xs])
    bits = array.array("Q", (rnd.getrandbits(64) for _ in range(500_000)))
    xs.frombytes(bits.tobytes())
    xs.extend(x for x in EDGES)
    differ = times_differ(xs)
    assert not differ, [repr(xs[i]) for i in differ[:5]]
    for t in (31.4, 0.001, 12.25, 179.1, -0.5, 1e9, 0.0, 5e-4, float("nan"), 100.0, 2.675):
        assert c_mapped((t, "pose1"), ()) == f"{t!r},pose1\n"
        buf = LineBuffer()
        buffer_pings(buf, [(t, 0.5, 2.0)])
        assert buf.pending_bytes() == f"{t!r},0.5,2.0,1\n".encode()


def test_the_shortest_digits_tables_are_their_generators_text():
    """common/_ryu_tables.h is what common/ryu_tables.py makes of exact integers."""
    from common import ryu_tables
    with open(ryu_tables.HEADER, encoding="ascii") as fh:
        assert fh.read() == ryu_tables.table_text()
    assert ryu_tables.pow5_inv_split(0) == 1 << 125 | 1 and ryu_tables.pow5_split(1) == 5 << 122


@pytest.mark.parametrize("impl", ["compiled", "python"])
def test_lines_are_the_bytes_of_csvlog(tmp_path, impl):
    if impl == "compiled" and not BUILT:
        pytest.skip("sim/_csvrow.so not built")
    line = csvrow.csv_line if impl == "compiled" else csvrow.csv_line_python
    lines = csvrow.csv_lines if impl == "compiled" else csvrow.csv_lines_python
    rnd = random.Random(5)
    rows = ROWS + [[rnd.choice([x, fmt(x)]) for x in EDGES] for _ in range(20)]
    rows += [list(_random_doubles(12, seed=k)) for k in range(50)]
    for row in rows:
        assert line(row) == ",".join(fmt(v) for v in row) + "\n"
        assert line(tuple(row)) == line(row)
    # against the file CsvLog writes for the same rows; finite floats only: CsvLog's
    # orjson path writes a non-finite float as ``null`` where its fmt (and repr)
    # write ``inf``/``nan`` (no world log row holds one: the values are checked
    # finite on the way)
    rows = [[v for v in r if not (type(v) is float and not math.isfinite(v))] for r in rows]
    width = max(len(r) for r in rows)
    cols = [f"c{i}" for i in range(width)]
    full = [r + [""] * (width - len(r)) for r in rows]
    ref = CsvLog(str(tmp_path / "ref.csv"), cols)
    for r in full:
        ref.write(dict(zip(cols, r)))
    ref.close()
    mine = csvrow.LineLog(str(tmp_path / "mine.csv"), cols)
    mine.write(lines(full[:7]))
    for r in full[7:]:
        mine.write(line(r))
    mine.flush()
    mine.close()
    mine.close()                                   # idempotent
    assert (tmp_path / "mine.csv").read_bytes() == (tmp_path / "ref.csv").read_bytes()
    assert lines([]) == ""


@pytest.mark.skipif(not BUILT, reason="sim/_csvrow.so not built")
def test_bad_rows_raise():
    with pytest.raises(TypeError):
        csvrow.csv_line(3.0)
    with pytest.raises(TypeError):
        csvrow.csv_lines([1.0])

    class Broken:
        def __str__(self):
            raise RuntimeError("no text")
    with pytest.raises(RuntimeError, match="no text"):
        csvrow.csv_line([1.0, Broken()])


@pytest.mark.parametrize("impl", ["compiled", "python"])
def test_mapped_lines_are_the_lines_of_the_cells_they_name(impl):
    """csv_line_mapped(head, ((m, keys), ...)) is csv_line of the head's cells
    and then each mapping's named cells: every kind of cell, ints beyond 64
    bits, heads and key lists of every length, a mapping that is not a dict."""
    if impl == "compiled" and not BUILT:
        pytest.skip("sim/_csvrow.so not built")
    mapped = csvrow.csv_line_mapped if impl == "compiled" else csvrow.csv_line_mapped_python
    rnd = random.Random(9)
    cells = [c for r in ROWS for c in r] + EDGES + list(_random_doubles(30, seed=3)) + [2 ** 63, -2 ** 63 - 1]
    for _ in range(300):
        row = [rnd.choice(cells) for _ in range(rnd.randint(0, 40))]
        cut = sorted(rnd.randint(0, len(row)) for _ in range(2))
        head, a, b = row[:cut[0]], row[cut[0]:cut[1]], row[cut[1]:]
        da = {f"a{i}": v for i, v in enumerate(a)}
        db = {f"b{i}": v for i, v in enumerate(b)}
        ka, kb = tuple(da)[::-1], tuple(db)                 # any key order: the keys' order is the line's
        want = csvrow.csv_line_python([*head, *[da[k] for k in ka], *b])
        assert mapped(tuple(head), ((da, ka), (db, kb))) == want
    import types
    proxy = types.MappingProxyType({"x": 1.5, "y": "s"})
    assert mapped((0.1,), ((proxy, ("y", "x")),)) == "0.1,s,1.5\n"
    with pytest.raises(KeyError, match="'nope'"):
        mapped((1.0,), (({"x": 1.0}, ("x", "nope")),))


def test_line_log_hands_each_write_to_the_os(tmp_path):
    """What a LineLog has written is in the file before any flush or close
    (the world's once-per-tick flush), header first; non-ASCII text as UTF-8."""
    path = tmp_path / "t.csv"
    log = csvrow.LineLog(str(path), ["a", "b"])
    assert path.read_bytes() == b"a,b\n"
    log.write("1.0,ünï\n")
    assert path.read_bytes() == "a,b\n1.0,ünï\n".encode("utf-8")
    log.close()
    log.close()


@pytest.mark.skipif(not BUILT, reason="sim/_csvrow.so not built")
def test_the_c_api_bytes_are_the_utf8_of_the_text():
    """The C API engine/_fused.c writes the logs with (sim/_csvrow_api.h,
    reached from Python as ``mapped_bytes`` / ``lines_bytes``) gives the UTF-8
    bytes of the Python formatter's text (what ``LineLog.write`` writes), for
    every kind of cell, non-ASCII text, empty heads; and the same errors."""
    from sim import _csvrow
    rnd = random.Random(21)
    cells = [c for r in ROWS for c in r] + EDGES + list(_random_doubles(30, seed=5)) + [2 ** 63, -2 ** 63 - 1]
    for _ in range(300):
        row = [rnd.choice(cells) for _ in range(rnd.randint(0, 40))]
        cut = sorted(rnd.randint(0, len(row)) for _ in range(2))
        head, a, b = row[:cut[0]], row[cut[0]:cut[1]], row[cut[1]:]
        da = {f"a{i}": v for i, v in enumerate(a)}
        db = {f"b{i}": v for i, v in enumerate(b)}
        ka, kb = tuple(da)[::-1], tuple(db)
        want = csvrow.csv_line_python([*head, *[da[k] for k in ka], *b]).encode("utf-8")
        assert _csvrow.mapped_bytes(tuple(head), ((da, ka), (db, kb))) == want
        rows = [row[:cut[0]], row[cut[0]:], row]
        assert _csvrow.lines_bytes(rows) == csvrow.csv_lines_python(rows).encode("utf-8")
    with pytest.raises(KeyError, match="'nope'"):
        _csvrow.mapped_bytes((1.0,), (({"x": 1.0}, ("x", "nope")),))
    with pytest.raises(TypeError, match="keys must be a tuple"):
        _csvrow.mapped_bytes((1.0,), (({"x": 1.0}, ["x"]),))
    with pytest.raises(TypeError):
        _csvrow.lines_bytes([1.0])
    with pytest.raises(UnicodeEncodeError):          # a lone surrogate: as str.encode("utf-8")
        _csvrow.lines_bytes([["\ud800"]])
    with pytest.raises(UnicodeEncodeError):
        "\ud800".encode("utf-8")


@pytest.mark.skipif(not BUILT, reason="sim/_csvrow.so not built (make setup builds it)")
def test_texts_longer_than_the_stack_buffer_are_whole():
    """sim/_csvrow.cc builds each text in a 1 KiB buffer on the stack that moves
    to the heap when it outgrows it: lines and runs of lines far beyond it
    (long quoted cells, hundreds of floats, thousands of rows, the first
    cell's comma dropped after the move) are the Python formatter's text."""
    from sim._csvrow import csv_line_mapped as c_mapped, csv_lines as c_lines, csv_line as c_line
    rnd = random.Random(1216)
    long_cell = 'a,"b"\n' * 700 + "ü" * 300
    row = [long_cell] + list(_random_doubles(150, seed=3)) + ["x" * 2000]
    assert len(csvrow.csv_line_python(row)) > 8000
    assert c_line(row) == csvrow.csv_line_python(row)
    rows = [[rnd.random(), rnd.choice(["", "p,q", "r"]), rnd.getrandbits(70), long_cell[: rnd.randint(0, 900)]]
            for _ in range(3000)]
    assert c_lines(rows) == csvrow.csv_lines_python(rows)
    keys = tuple(f"k{i}" for i in range(400))
    m = {k: rnd.uniform(-1e6, 1e6) for k in keys}
    for head in ((), (long_cell,), (1.5, "x")):
        assert c_mapped(head, ((m, keys),)) == csvrow.csv_line_mapped_python(head, ((m, keys),))


@pytest.mark.skipif(not BUILT, reason="sim/_csvrow.so not built (make setup builds it)")
def test_mapped_cells_found_by_a_learned_walk_are_the_lookups_cells():
    """sim/_csvrow.cc learns, per keys tuple, where its keys sit in the first
    dict it formats, and then finds a dict's cells in one walk when the dict
    has the same key objects in the same places. Against the Python
    formatter: dicts of the learned layout, with the keys moved, one more or
    one less, equal keys of other objects, a key missing, and a cell whose
    repr changes the dict while the line is made (every cell is gathered
    before any is formatted, as the Python formatter makes its row first)."""
    from sim._csvrow import csv_line_mapped as c_mapped
    rnd = random.Random(77)
    names = [f"c{i}" for i in range(30)]
    keys = tuple(rnd.sample(names, 20))                 # a tuple of its own: learned here

    def cell():
        return rnd.choice([rnd.uniform(-9, 9), rnd.randint(-5, 5), "s,t", "", True, 2 ** 80, -0.0])

    target = {}

    class Meddler(float):
        def __repr__(self):
            d = target["d"]
            d.pop(keys[-1], None)                        # the dict changes under the line
            d[keys[-1]] = 123.25
            return "meddled"

    for case in range(600):
        order = list(names)
        kind = case % 6
        if kind == 1:
            rnd.shuffle(order)
        m = {k: cell() for k in order}
        if kind == 2:
            m["extra"] = 1.0
        elif kind == 3:
            del m[rnd.choice(keys)]
        elif kind == 4:
            k = rnd.choice(keys)
            v = m.pop(k)
            m["".join(list(k))] = v                      # equal key, another object, at the end
        if kind == 5:                                    # the same dict twice, each with its meddler
            m1, m2 = dict(m), dict(m)
            m1[keys[0]] = m2[keys[0]] = Meddler(1.0)
            target["d"] = m1
            want = csvrow.csv_line_mapped_python((1.0,), ((m1, keys),))
            target["d"] = m2
            assert c_mapped((1.0,), ((m2, keys),)) == want, case
            assert "123.25" not in want and m2[keys[-1]] == 123.25   # gathered before it meddled
            continue
        try:
            want = csvrow.csv_line_mapped_python((1.0,), ((dict(m), keys),))
        except KeyError:
            with pytest.raises(KeyError):
                c_mapped((1.0,), ((m, keys),))
            continue
        assert c_mapped((1.0,), ((m, keys),)) == want, case


def test_mapped_cells_are_read_the_same_from_every_table_shape():
    """The learned walk reads a dict of str keys with no hole as its entries
    (common/_dictwalk.h) and any other table with PyDict_Next: the same line
    as the Python formatter's from every shape of the same pairs."""
    from sim._csvrow import csv_line_mapped as c_mapped
    from tests.compiled_helpers import dict_shapes
    rnd = random.Random(78)
    names = [f"c{i}" for i in range(25)]
    keys = tuple(rnd.sample(names, 18))                 # a tuple of its own: learned here
    assert c_mapped((0.5,), (({k: 1.0 for k in names}, keys),)) == "0.5," + ",".join(["1.0"] * 18) + "\n"
    for case in range(100):
        m = {k: rnd.choice([rnd.uniform(-9, 9), rnd.randint(-5, 5), "a,b", True, -0.0]) for k in names}
        want = csvrow.csv_line_mapped_python((case,), ((dict(m), keys),))
        for shaped in dict_shapes(m):
            assert c_mapped((case,), ((shaped, keys),)) == want, case


@pytest.mark.skipif(not BUILT, reason="sim/_csvrow.so not built (make setup builds it)")
def test_a_repeated_double_s_kept_text_is_its_repr():
    """sim/_csvrow.cc keeps the text of the double last written in each of a
    mapped line's first cells and copies it for a cell whose double has the
    same bits as the one above it or as its left neighbour: against the
    Python formatter on lines of every width (more cells than are kept too)
    whose doubles repeat above and to the left, mixed with other cells and
    lines of other shapes: edge doubles, every bit pattern (NaNs of other
    payloads, the two zeros), floats that are equal but not the same bits."""
    from sim._csvrow import csv_line_mapped as c_mapped
    rnd = random.Random(99)
    pool = EDGES + list(_random_doubles(40, 7)) + [struct.unpack("<d", struct.pack("<Q", 0x7ff8000000000001))[0],
                                                   struct.unpack("<d", struct.pack("<Q", 0xfff0000000000001))[0]]
    others = ["pose1", "", True, 3, Sub(2.0), None, "a,b"]
    shapes = {}
    for line in range(3000):
        width = rnd.choice((1, 3, 29, 63, 64, 65, 90))
        names = shapes.setdefault(width, tuple(f"w{width}c{i}" for i in range(width)))
        last = shapes.get(("last", width))
        row = {}
        for i, k in enumerate(names):
            op = rnd.random()
            if last is not None and op < 0.4:
                v = last[k]                                  # the cell above
            elif i and op < 0.55:
                v = row[names[i - 1]]                        # the left neighbour
            elif op < 0.6:
                v = rnd.choice(others)
            else:
                v = rnd.choice(pool)
            row[k] = v
        shapes[("last", width)] = row
        head = (rnd.choice(pool),) if rnd.random() < 0.5 else ()
        want = csvrow.csv_line_mapped_python(head, ((dict(row), names),))
        assert c_mapped(head, ((row, names),)) == want, line
    for x in pool:                                           # the same double in every cell, then another
        for y in pool[:5]:
            row = {"a": x, "b": x, "c": y, "d": x}
            want = csvrow.csv_line_mapped_python((), ((row, ("a", "b", "c", "d")),))
            assert c_mapped((), ((row, ("a", "b", "c", "d")),)) == want


def _buffer_kinds():
    kinds = [csvrow.LineBufferPython]
    if BUILT:
        from sim import _csvrow
        kinds.append(_csvrow.LineBuffer)
    return kinds


def test_the_compiled_line_buffer_is_the_python_ones():
    """sim/_csvrow.cc's LineBuffer against csvrow.LineBufferPython on random
    adds and writes to raw writes that take all, a few bytes, nothing (0),
    None (a file that would block) or raise part-way: the same answers of
    `add`, the same bytes handed over in the same calls, the same pending
    writes and bytes after every step, the same errors."""
    if not BUILT:
        pytest.skip("sim/_csvrow.so not built")
    rnd = random.Random(19)
    for case in range(300):
        every = rnd.randint(1, 6)
        bufs = [kind(every) for kind in _buffer_kinds()]
        calls = [[] for _ in bufs]
        plan = []                                   # the raw write's answers, the same for both
        for step in range(rnd.randint(1, 40)):
            if rnd.random() < 0.7:
                data = bytes(rnd.randrange(256) for _ in range(rnd.randint(0, 30)))
                got = [b.add(data) for b in bufs]
                assert got[0] == got[1] and type(got[1]) is bool
            else:
                plan = [rnd.choice(["all", "all", "few", "zero", "none", "raise"]) for _ in range(200)]
                outs = []
                for b, seen in zip(bufs, calls):
                    answers = iter(plan + ["all"] * 1000)

                    def raw(d, seen=seen, answers=answers):
                        a = next(answers)
                        seen.append((a, bytes(d)))
                        if a == "raise":
                            raise OSError("disk")
                        return {"all": len(d), "few": min(len(d), 3), "zero": 0, "none": None}[a]
                    try:
                        b.write_to(raw)
                        outs.append(None)
                    except OSError as exc:
                        outs.append(str(exc))
                assert outs[0] == outs[1]
                assert calls[0] == calls[1]
            assert bufs[0].pending == bufs[1].pending
            assert bufs[0].pending_bytes() == bufs[1].pending_bytes()
        for b in bufs:
            b.close()
            assert b.closed
            with pytest.raises(ValueError, match="closed file"):
                b.add(b"x\n")
            with pytest.raises(TypeError):
                type(b)(1).add("text, not bytes")
            for bad in (0, -3):
                with pytest.raises(ValueError, match="flush_every"):
                    type(b)(bad)
                with pytest.raises(ValueError, match="flush_every"):
                    b.flush_every = bad
            b.flush_every = 7
            assert b.flush_every == 7


@pytest.mark.parametrize("kind", _buffer_kinds(), ids=lambda k: k.__name__)
def test_a_buffered_line_log_holds_whole_lines_and_writes_every_kth(tmp_path, monkeypatch, kind):
    """With ``flush_every`` K a LineLog's file holds its header and a multiple
    of K writes at any moment, always whole lines (each write handed over in
    one raw write every K writes), the rest at `flush` and `close`; a write
    after close raises as a closed file does; flush_every 1 is the
    unbuffered log's (each write at once)."""
    monkeypatch.setattr(csvrow, "LineBuffer", kind)
    path = tmp_path / "t.csv"
    log = csvrow.LineLog(str(path), ["a", "b"])
    assert type(log._lines) is kind and log.flush_every == 1
    log.write("0.0,x\n")
    assert path.read_bytes() == b"a,b\n0.0,x\n"
    log.flush_every = 4
    raws = []
    raw = log._raw_write

    def counted(d):
        raws.append(len(d))
        return raw(d)
    log._raw_write = counted
    lines = ["a,b\n", "0.0,x\n"]
    for i in range(1, 23):
        text = "".join(f"{i}.5,ü{j}\n" for j in range(i % 3))     # a write of 0 to 2 lines
        log.write(text)
        lines.append(text)
        on_disk = path.read_bytes().decode("utf-8")
        assert on_disk == "".join(lines[:2 + 4 * (i // 4)])
    assert len(raws) == 5
    log.flush()
    assert path.read_bytes().decode("utf-8") == "".join(lines)
    log.write("9.0,y\n")
    log.flush_every = 1                 # pending writes as many as the new K: handed over now
    assert path.read_bytes().decode("utf-8").endswith("9.0,y\n")
    log.write("9.5,z\n")
    assert path.read_bytes().decode("utf-8").endswith("9.5,z\n")
    log.flush_every = 8
    log.write("10.0,w\n")
    log.close()
    assert path.read_bytes().decode("utf-8").endswith("9.5,z\n10.0,w\n")
    with pytest.raises(ValueError):
        log.write("11.0,v\n")
    log.close()


@pytest.mark.skipif(not BUILT, reason="sim/_csvrow.so not built")
def test_the_pings_sonar_lines_are_the_rows_lines():
    """sim/_csvrow.cc's sonar lines made from a tick's pings (the C API's
    ``buffer_pings``, engine/_fused.c's usual way) are csv_lines of the rows
    SimService.step makes, ``(p[0], p[1], p[2], 1 if p[2] > 0 else 0)``, on
    random and edge floats (NaN, -0.0, the infinities, negative ranges),
    3- and 4-tuples; pings of any other shape are left alone (None, nothing
    added) for the rows' way."""
    from sim import _csvrow
    rnd = random.Random(23)
    pool = EDGES + list(_random_doubles(200, seed=9)) + [-1.0, -0.5, 1e-300, -1e-300]
    for case in range(500):
        pings = [tuple(rnd.choice(pool) for _ in range(rnd.choice((3, 4)))) for _ in range(rnd.randint(1, 5))]
        buf = _csvrow.LineBuffer(2)
        assert _csvrow.buffer_pings(buf, pings) is False
        rows = [(p[0], p[1], p[2], 1 if p[2] > 0 else 0) for p in pings]
        assert buf.pending_bytes() == csvrow.csv_lines_python(rows).encode()
        assert _csvrow.buffer_pings(buf, pings) is True and buf.pending == 2

    class L(list):
        pass

    class T(tuple):
        pass

    class F(float):
        pass
    for odd in ([], L([(1.0, 2.0, 3.0)]), [T((1.0, 2.0, 3.0))], [(1.0, 2.0)], [(1.0, 2.0, 3)],
                [(F(1.0), 2.0, 3.0)], [(1.0, 2.0, 3.0), [1.0, 2.0, 3.0]], ((1.0, 2.0, 3.0),)):
        buf = _csvrow.LineBuffer()
        assert _csvrow.buffer_pings(buf, odd) is None, odd
        assert buf.pending == 0 and buf.pending_bytes() == b""
    closed = _csvrow.LineBuffer()
    closed.close()
    with pytest.raises(ValueError, match="closed"):
        _csvrow.buffer_pings(closed, [(1.0, 2.0, 3.0)])
