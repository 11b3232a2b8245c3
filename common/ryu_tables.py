"""The tables of common/_shortest.h (Ryu's shortest digits of a double), made
exactly with Python's integers: ``python -m common.ryu_tables`` writes
common/_ryu_tables.h; tests/test_csvrow.py checks that the header is this
module's text.

For each power 5**i (i = 0..325) its 125 leading bits, and for each power
5**q (q = 0..341) the 125-bit reciprocal floor(2**(bitlength(5**q) - 1 +
125) / 5**q) + 1, each split in two 64-bit words (low word first): the
multipliers by which Ryu's algorithm (Ulf Adams, "Ryu: fast float-to-string
conversion", PLDI 2018) scales a double's binary interval to a decimal one.
"""

from __future__ import annotations

import os

#: Bits kept of each power and of each reciprocal (Ryu's DOUBLE_POW5_BITCOUNT
#: and DOUBLE_POW5_INV_BITCOUNT).
POW5_BITCOUNT = 125
POW5_INV_BITCOUNT = 125
#: Entries: 5**0 .. 5**325 (the largest binary exponent's need) and the
#: reciprocals of 5**0 .. 5**341.
POW5_TABLE_SIZE = 326
POW5_INV_TABLE_SIZE = 342

HEADER = os.path.join(os.path.dirname(os.path.abspath(__file__)), "_ryu_tables.h")

_MASK64 = (1 << 64) - 1


def pow5_split(i: int) -> int:
    """The 125 leading bits of 5**i."""
    p = 5 ** i
    shift = p.bit_length() - POW5_BITCOUNT
    return p >> shift if shift >= 0 else p << -shift


def pow5_inv_split(q: int) -> int:
    """floor(2**(bitlength(5**q) - 1 + 125) / 5**q) + 1."""
    p = 5 ** q
    return (1 << (p.bit_length() - 1 + POW5_INV_BITCOUNT)) // p + 1


def _rows(values) -> str:
    return "\n".join(f"  {{ {v & _MASK64}u, {v >> 64}u }}," for v in values)


def table_text() -> str:
    """The header's text."""
    return (
        "/* common/_ryu_tables.h: made by `python -m common.ryu_tables` (common/ryu_tables.py); do not edit.\n"
        "   Ryu's multipliers for common/_shortest.h, each { low 64 bits, high 64 bits }. */\n\n"
        "#ifndef PHX_RYU_TABLES_H\n#define PHX_RYU_TABLES_H\n\n"
        f"#define PHX_POW5_BITCOUNT {POW5_BITCOUNT}\n"
        f"#define PHX_POW5_INV_BITCOUNT {POW5_INV_BITCOUNT}\n\n"
        f"static const uint64_t PHX_POW5_INV_SPLIT[{POW5_INV_TABLE_SIZE}][2] = {{\n"
        + _rows(pow5_inv_split(q) for q in range(POW5_INV_TABLE_SIZE)) + "\n};\n\n"
        f"static const uint64_t PHX_POW5_SPLIT[{POW5_TABLE_SIZE}][2] = {{\n"
        + _rows(pow5_split(i) for i in range(POW5_TABLE_SIZE)) + "\n};\n\n"
        "#endif\n")


def main() -> int:
    with open(HEADER, "w", encoding="ascii") as fh:
        fh.write(table_text())
    print(f"wrote {HEADER}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
