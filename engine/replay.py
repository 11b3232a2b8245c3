"""The levels' own compute per tick, timed on the recorded inputs of a real run.

`recording` wraps the methods every level's service calls on its level
object (`replayed`: the world's sensors, truth, head, step and contacts; the
execution level's ``on_sensors``, ``on_nav``, ``estimate``; the tactical
navigator's ``on_sonar``, ``on_estimate``, ``on_directive``, ``on_contact``,
``state``) and keeps, per level and in the order they came, every top-level
call: the tick it came in, the method, a deep copy of its arguments and the
``repr`` of what it returned (or the exception it raised). ``make bench``
records one in-process five_pose run that way (`tools.bench.bench_ticks`).

``python -m engine.replay all FILE`` then builds the three levels in a
process of their own, each the way its service builds it (``replay_level``
of ``sim.bench``, ``execution.bench``, ``tactical.bench``), makes every
recorded call again in the run's order (the levels' calls interleaved as in
the run's ticks, nothing else between them: no bridge, no service wrapper,
no log), and times the calls that the in-tick split times
(`engine.bench.LEVEL_CALLS`) tick by tick; the other calls (directives,
contacts, state queries) are made untimed so each level's state follows
the run. ``python -m engine.replay LEVEL FILE`` does the same for one level
alone. It prints one JSON line: per level, the per-tick seconds of the
timed calls, and how many calls returned something other than in the
recorded run (``mismatches``: 0 means the replay did exactly the run's work).

Why replayed: the levels' hot-loop benchmarks (``*_hot`` keys) time less work
than a five_pose tick asks of them (docs/PERFORMANCE.md section 12); a
replay makes the very calls of the run, with its data, so what it times is
each level's compute per tick and nothing of the engine or the bridge.
"""

from __future__ import annotations

import argparse
import contextlib
import copy
import gc
import importlib
import json
import pickle
import sys
import time

__all__ = ["LEVELS", "Recorder", "recording", "replay", "replayed"]


def replayed() -> dict:
    """The methods recorded and replayed, by level: (class, method names)
    (imported when asked: a replay process imports its own level only)."""
    from execution.level import ExecutionLevel
    from sim.world import World
    from tactical.navigator import TacticalNavigator
    return {"world": (World, ("sensors", "truth", "set_head", "step", "take_contacts")),
            "execution": (ExecutionLevel, ("on_sensors", "on_nav", "estimate", "check_watchdog")),
            "tactical": (TacticalNavigator, ("on_sonar", "on_estimate", "on_directive", "on_contact",
                                             "state"))}


#: The levels, each recorded and replayed apart.
LEVELS = ("world", "execution", "tactical")

#: The module whose ``replay_level(meta)`` builds each level for a replay.
LEVEL_MODULES = {"world": "sim.bench", "execution": "execution.bench", "tactical": "tactical.bench"}


class Recorder:
    """The calls of one run, by level; ``tick`` is set by the caller before each tick."""

    def __init__(self, meta: dict | None = None):
        self.tick = 0
        self.n = 0                      # calls recorded, all levels: the order across them
        self.meta = dict(meta or {})
        self.calls: dict = {level: [] for level in LEVELS}

    def save(self, path: str) -> None:
        with open(path, "wb") as fh:
            pickle.dump({"meta": self.meta, "calls": self.calls}, fh, protocol=pickle.HIGHEST_PROTOCOL)


@contextlib.contextmanager
def recording(meta: dict | None = None):
    """Within the block every top-level call of `replayed()` is recorded in the
    yielded `Recorder` (a call made from inside another recorded call of the
    same level, such as ``on_nav``'s ``estimate``, is part of it and is not
    recorded again); the classes are restored on exit."""
    rec = Recorder(meta)
    methods = replayed()
    depth = {level: 0 for level in LEVELS}
    saved = []

    def wrapped(level, name, fn):
        calls = rec.calls[level]

        def call(self, *args, **kwargs):
            if depth[level]:
                return fn(self, *args, **kwargs)
            rec.n += 1
            entry = [rec.tick, name, copy.deepcopy(args), copy.deepcopy(kwargs), None, None, rec.n]
            calls.append(entry)
            depth[level] += 1
            try:
                out = fn(self, *args, **kwargs)
            except Exception as exc:
                entry[5] = type(exc).__name__
                raise
            finally:
                depth[level] -= 1
            entry[4] = repr(out)
            return out
        return call

    try:
        for level, (cls, names) in methods.items():
            for name in names:
                fn = cls.__dict__[name]
                saved.append((cls, name, fn))
                setattr(cls, name, wrapped(level, name, fn))
        yield rec
    finally:
        for cls, name, fn in saved:
            setattr(cls, name, fn)


def replay(levels: dict, calls: dict) -> dict:
    """Make the recorded calls of ``levels`` again, all of them in the run's order.

    Parameters
    ----------
    levels : dict
        ``{level: (obj, timed, after)}``: the level built as its service builds
        it; the method names timed (their wall time summed per tick; the other
        calls are made untimed); ``after(obj, method)`` or None, called untimed
        after every call: what the service does with the level between calls
        (e.g. taking the tactical navigator's loss and plan records).
    calls : dict
        A `Recorder`'s ``calls``: per level, ``[tick, method, args, kwargs,
        repr of result, exception name, order]`` entries (``order``: the
        call's place among all levels' calls of the run). The calls of the
        levels given are interleaved by ``order``, as they came in the run.

    Returns
    -------
    dict
        Per level: ``ticks`` (the ticks that had a timed call, in order) and
        ``tick_s`` (their timed seconds); ``calls``, ``timed_calls``;
        ``mismatches``: calls whose result (``repr``, taken after all calls)
        or exception differ from the recorded run's, and ``first_mismatch``
        (tick, method) of the first.
    """
    merged = sorted((c[6], level, c) for level in levels for c in calls[level])
    perf = time.perf_counter
    per_tick: dict = {level: {} for level in levels}
    n_timed = dict.fromkeys(levels, 0)
    results = []
    # the comparison is made after the replay, so that nothing but the levels'
    # calls and their services' `after` runs between them
    for _order, level, (tick, name, args, kwargs, _want, _exc, _n) in merged:
        obj, timed, after = levels[level]
        fn = getattr(obj, name)
        if name in timed:
            n_timed[level] += 1
            t0 = perf()
            try:
                out = fn(*args, **kwargs)
            except Exception as exc:  # noqa: BLE001 - compared with the recorded run's
                out = exc
            acc = per_tick[level]
            acc[tick] = acc.get(tick, 0.0) + (perf() - t0)
        else:
            try:
                out = fn(*args, **kwargs)
            except Exception as exc:  # noqa: BLE001
                out = exc
        results.append(out)
        if after is not None:
            after(obj, name)
    out = {}
    for level in levels:
        ticks = sorted(per_tick[level])
        out[level] = {"ticks": ticks, "tick_s": [per_tick[level][k] for k in ticks],
                      "calls": len(calls[level]), "timed_calls": n_timed[level], "mismatches": 0,
                      "first_mismatch": None}
    for (_order, level, (tick, name, _a, _k, want, exc, _n)), got in zip(merged, results):
        ok = (type(got).__name__ == exc) if exc else (not isinstance(got, Exception) and repr(got) == want)
        if not ok:
            r = out[level]
            r["mismatches"] += 1
            if r["first_mismatch"] is None:
                r["first_mismatch"] = (tick, name)
    return out


def interned(obj):
    """``obj`` with every str key of its dicts, at any depth in dicts, lists
    and tuples, replaced by the interned string: the keys of the messages a
    level gets in a run are the interned names of the decoders and of the
    levels' own code, found by identity in a dict lookup, while a pickle
    gives each key back as a new string, which a lookup must compare by
    content (about 1 000 instructions a tick more per level, docs/PERFORMANCE.md
    20.xtick). Other objects are returned as they are."""
    t = type(obj)
    if t is dict:
        return {(sys.intern(k) if type(k) is str else k): interned(v) for k, v in obj.items()}
    if t is list:
        return [interned(v) for v in obj]
    if t is tuple:
        return tuple(interned(v) for v in obj)
    return obj


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("level", choices=sorted(LEVEL_MODULES) + ["all"],
                    help="a level alone, or all three in the run's order")
    ap.add_argument("recording", help="a file written by Recorder.save")
    args = ap.parse_args(argv)
    with open(args.recording, "rb") as fh:
        data = pickle.load(fh)
    # the calls' arguments as the run's messages were: their keys interned
    for level_calls in data["calls"].values():
        for entry in level_calls:
            entry[2], entry[3] = interned(entry[2]), interned(entry[3])
    names = LEVELS if args.level == "all" else (args.level,)
    levels = {level: importlib.import_module(LEVEL_MODULES[level]).replay_level(data["meta"])
              for level in names}
    # the recording's many objects out of the collector's way: a collection in
    # a level's call then costs what it costs in the run's process
    gc.collect()
    gc.freeze()
    print(json.dumps(replay(levels, data["calls"])))
    return 0


if __name__ == "__main__":
    sys.exit(main())
