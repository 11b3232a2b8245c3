"""tools/ringcount.py: the per-thread arithmetic on callgrind's totals, and the ticks it counts.

The callgrind runs themselves take minutes and are not part of ``make
test``; what is tested is what turns their files into the figures, against
hand-computed cases, and that ``--child``'s ticks are real ring ticks.
"""

from __future__ import annotations

import pytest

from tools import ringcount


def _write(folder, name, total):
    (folder / name).write_text(f"version: 1\ncreator: callgrind\nevents: Ir\nfn=x\n1 5\nsummary: {total}\ntotals: {total}\n")


def test_thread_totals_name_each_file_by_its_thread(tmp_path):
    (tmp_path / "cg.out.4242").write_text("")      # --separate-threads leaves it empty
    _write(tmp_path, "cg.out.4242-01", 1000)
    _write(tmp_path, "cg.out.4242-06", 250)
    _write(tmp_path, "cg.out.4242-07", 300)
    (tmp_path / "other.txt").write_text("summary: 9\n")
    assert ringcount.thread_totals(str(tmp_path)) == {1: 1000, 6: 250, 7: 300}


def test_a_file_without_totals_is_an_error_naming_it(tmp_path):
    (tmp_path / "cg.out.1-03").write_text("version: 1\n")
    with pytest.raises(ValueError, match="cg.out.1-03"):
        ringcount.thread_totals(str(tmp_path))


def test_per_tick_is_the_difference_over_the_ticks():
    short = {1: 10_000, 6: 4_000, 3: 900}
    long = {1: 60_000, 6: 9_000, 3: 900, 9: 500}
    # (60 000 - 10 000) / 500 = 100; (9 000 - 4 000) / 500 = 10; 0; 500 / 500 = 1
    assert ringcount.per_tick(short, long, 300, 800) == {1: 100.0, 3: 0.0, 6: 10.0, 9: 1.0}
    with pytest.raises(ValueError, match="more ticks"):
        ringcount.per_tick(short, long, 800, 800)


def test_the_child_makes_ring_ticks(monkeypatch):
    from engine import threaded
    seen = []
    orig = threaded.ThreadedServices.close

    def close(self):
        seen.append((self.ss.tick, self.ss.ring is not None, self.exec_svc.handled))
        return orig(self)
    monkeypatch.setattr(threaded.ThreadedServices, "close", close)
    ringcount.ticks(3)
    (tick, ring, handled), = seen
    assert tick == 3 and ring
    assert handled >= 3                 # the execution service took each tick's sensors
    with pytest.raises(ValueError):
        ringcount.ticks(0)
