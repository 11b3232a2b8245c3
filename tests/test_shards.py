"""The split of the suite between concurrent pytest processes (tests/shards.py,
tests/conftest.py `assign_shards`): every test in exactly one shard, the tests
on the session's shared runs together, whole modules together, the heaviest
first to the lightest shard; a bad PHOENIX_TEST_SHARD is refused by name."""

from __future__ import annotations

import pytest

from conftest import SHARD_ENV, assign_shards, shard_of


class _Mark:
    pass


class FakeItem:
    """What `assign_shards` reads of a pytest item: nodeid, fixturenames, markers."""

    def __init__(self, nodeid: str, marks=(), fixtures=()):
        self.nodeid, self._marks, self.fixturenames = nodeid, set(marks), list(fixtures)

    def get_closest_marker(self, name):
        return _Mark() if name in self._marks else None


def key(it):
    return "shared_runs" if "shared_runs" in it.fixturenames else it.nodeid.split("::")[0]


def test_every_test_goes_to_one_shard_with_its_module_and_the_shared_runs_together():
    items = ([FakeItem(f"tests/test_a.py::t{i}", ["process", "mission"]) for i in range(5)]      # 30
             + [FakeItem(f"tests/test_b.py::t{i}", ["process"]) for i in range(6)]                # 18
             + [FakeItem("tests/test_c.py::t0", ["process", "mission"], ["shared_runs"]),
                FakeItem("tests/test_d.py::t0", ["process", "mission"], ["shared_runs"])]        # 12
             + [FakeItem(f"tests/test_e.py::t{i}") for i in range(40)])                           # 2
    owner = assign_shards(items, 2)
    assert set(owner) == {"tests/test_a.py", "tests/test_b.py", "shared_runs", "tests/test_e.py"}
    # greedy, heaviest first: a (30) -> 0; b (18) -> 1; shared (12) -> 1; e (2) -> 0
    assert owner == {"tests/test_a.py": 0, "tests/test_b.py": 1, "shared_runs": 1, "tests/test_e.py": 0}
    shards = [[it.nodeid for it in items if owner[key(it)] == k] for k in range(2)]
    assert sorted(shards[0] + shards[1]) == sorted(it.nodeid for it in items)
    assert not set(shards[0]) & set(shards[1])
    assert "tests/test_c.py::t0" in shards[1] and "tests/test_d.py::t0" in shards[1]
    # one shard: everything in it
    assert set(assign_shards(items, 1).values()) == {0}


def test_a_bad_shard_is_refused_by_name():
    assert shard_of("2/3") == (2, 3)
    for bad in ("3", "0/2", "3/2", "a/b"):
        with pytest.raises(pytest.UsageError, match=SHARD_ENV):
            shard_of(bad)
