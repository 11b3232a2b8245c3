"""Where a lockstep run's tick loop goes, tick by tick: ``python -m engine.tickprof``.

One five_pose run (paper_tank, seed 1 unless told otherwise) on the
in-process engine (`engine.inproc.Engine`, the world in this process) or on
the services engine (the tactical and execution levels forked from a fork
server, as `tools.bench` runs them), with the real strategic level
(SWI-Prolog), every process on one CPU as ``make mission`` places them.
Nothing of this is in the product: the hooks below wrap the run's objects
in this process only.

Per tick it records:

- ``wall`` and ``cpu``: `SimService.step`'s wall time and this thread's CPU
  time in it (`time.perf_counter_ns`, `time.thread_time_ns`);
- ``gap``: the wall time from the end of the previous step to this one's
  start (the world's loop: its zero-timeout poll, the status requests).
  Wrapping ``step`` makes the world's compiled loop (``fused.loop``)
  decline, so every turn here is the Python loop plus the wrappers: about
  12 800 instructions a tick more than the product's loop turn of about
  550 (callgrind, docs/PERFORMANCE.md 20.gap). The gaps, and the loop's
  total, are therefore larger than in a product run;
- ``wait``: the part of the step spent in blocking polls, i.e. waiting for
  a message from another process: with the in-process engine, a reply held
  for the strategic level's next directive (`bridge.inproc.Group.poll` with
  a timeout); with the services, every wait for a level;
- ``events``: the events the tactical level handed to the strategic level in
  the tick, by kind (in-process only: the services engine's tactical level
  is another process), and ``strategic``: the wall time from handing each
  event to the directive that answered it coming in;
- ``gc``: the cyclic garbage collector's passes in the tick and their CPU
  time (`gc.callbacks`; the thread's CPU clock, so that a preemption is not
  counted), and per generation the passes of the run.

`summarize` turns the records into the figures docs/PERFORMANCE.md quotes: a
histogram of the tick durations with the wall time in each bin, the held
ticks and what they waited for, tick 0, the collector, and the loop's wall
time as the world's real-time factor counts it (from the release of tick 0
to the end of the last tick).

``--gc``: what is moved into the collector's permanent generation
(`gc.freeze`): ``zygote`` (the default) the modules imported before the run
is built, as the fork server that ``make mission`` forks the engine and the
services from does (`run.zygote.FREEZE_GC`); ``setup`` that and, after the
engine is built, its set-up too; ``none`` nothing.
"""

from __future__ import annotations

import argparse
import collections
import contextlib
import gc
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time

__all__ = ["profile_run", "summarize", "world_with_services", "BINS_US"]

#: The engines `profile_run` runs.
ENGINES = ("inproc", "services")
#: The choices of ``--gc`` (module docstring).
GC_CHOICES = ("zygote", "setup", "none")
#: Upper edges of the histogram's bins, us (the last bin is open).
BINS_US = (100, 125, 150, 175, 200, 250, 300, 400, 500, 750, 1000, 2000, 5000, 10000)


#: Per-tick records made before the run (`_Tick`), so that recording a tick
#: allocates no container the collector counts: the run's collector passes
#: are the engine's own (a record and two lists a tick made 7 of a live
#: five_pose's 9 passes, docs/PERFORMANCE.md 18.loop). A longer run makes more.
POOL_TICKS = 20_000


class _Tick:
    __slots__ = ("wall", "cpu", "gap", "wait", "events", "strategic", "gc_n", "gc_ns", "tick", "compute")

    def __init__(self, tick):
        self.reset(tick)

    def reset(self, tick):
        self.tick = tick
        self.wall = self.cpu = self.gap = self.wait = self.gc_ns = self.compute = 0
        self.gc_n = 0
        # tuples, made only for a tick that has some (no container a usual tick)
        self.events: tuple = ()
        self.strategic: tuple = ()


def world_with_services(launcher, world, run_dir: str, bind: dict, timeout_s: float = 5.0):
    """The services engine with the world in this process, as the tick
    measurements (this module, ``tools/bench.py``'s tick runs) run it: the
    execution and tactical levels started by ``launcher`` (a
    `run.launcher.Launcher`; forked from its fork server when one runs),
    bound to ``bind[name]``, wired to each other by a ``peers`` request, and
    a `sim.service.SimService` of ``world`` (bound to ``bind["sim"]``)
    with a client of each, ``timeout_s`` each, no retries.

    Returns (the SimService, the two services' endpoints by name)."""
    from bridge.client import Client
    from run.supervisor import PY
    from sim.service import SimService
    eps = launcher.start_services({
        "execution": [PY, "-m", "execution.service", "--run-dir", run_dir, "--bind", bind["execution"]],
        "tactical": [PY, "-m", "tactical.service", "--bind", bind["tactical"]]})
    launcher.request("tactical", "peers", execution=eps["execution"], tactical=eps["tactical"])
    ss = SimService(world, run_dir, bind=bind["sim"])
    ss.tactical = Client(eps["tactical"], timeout_s=timeout_s, retries=0, context=ss.svc.ctx)
    ss.execution = Client(eps["execution"], timeout_s=timeout_s, retries=0, context=ss.svc.ctx)
    return ss, eps


def profile_run(engine: str = "inproc", seed: int = 1, mission: str = "five_pose",
                scenario: str = "paper_tank", gc_freeze: str = "zygote", run_dir: str | None = None,
                split: bool = False, transport: str = "auto") -> dict:
    """Run one mission with the hooks of the module docstring; return
    ``{"ticks": [dict per tick], "loop_wall_s", "sim_s", "rtf", "engine", "load"}``.

    ``split`` (in-process only): also time the levels' own calls in every
    tick (`engine.bench.levels_timed`, about two clock readings a call more),
    each tick's ``compute_ns``. ``transport``: how the sockets listen, as
    ``make mission TRANSPORT=`` (`run.supervisor.bind_endpoint`; ``auto``:
    a Unix socket in the run folder, as ``make mission`` binds in lockstep)."""
    if engine not in ENGINES:
        raise ValueError(f"engine: one of {', '.join(ENGINES)}, got {engine!r}")
    if gc_freeze not in GC_CHOICES:
        raise ValueError(f"gc_freeze: one of {', '.join(GC_CHOICES)}, got {gc_freeze!r}")
    if split and engine != "inproc":
        raise ValueError("split: the in-process engine only (the levels run in this process)")
    from bridge.inproc import Group
    from engine.inproc import Engine
    from run.launcher import Launcher, fork_server
    from run.placement import place
    from run.supervisor import bind_endpoint, resolve_mission, sim_time_cap, strategic_argv, tank_arg, validate_mission
    from sim.scenario import load_scenario
    from sim.world import World
    from bridge import wire

    sc = load_scenario(scenario)
    mission_path = resolve_mission(mission)
    cap = sim_time_cap(sc, validate_mission(mission_path, tank_arg(sc)))
    records: list[_Tick] = []
    cur = [None]
    hooks: list = []                       # (object, attribute, original)
    pending_events: collections.deque = collections.deque()   # (ns, kind) handed, not yet answered
    between: list = []                     # kinds of the events handed between ticks
    between_ns: list = []                  # event -> directive of the directives that came between ticks
    perf, cpu_ns = time.perf_counter_ns, time.thread_time_ns
    gc_t0 = [0]
    gc_gens = [0, 0, 0]

    def on_gc(phase, info):
        r = cur[0]
        if r is None:
            return
        if phase == "start":
            gc_t0[0] = cpu_ns()
        else:
            r.gc_n += 1
            r.gc_ns += cpu_ns() - gc_t0[0]
            gc_gens[info["generation"]] += 1

    def hook(obj, name, make):
        orig = getattr(obj, name)
        hooks.append((obj, name, orig, name in vars(obj) if not isinstance(obj, type) else True))
        setattr(obj, name, make(orig))

    def timed_wait(orig):
        def poll(*args, **kwargs):
            timeout = args[1] if len(args) > 1 else kwargs.get("timeout_ms", 0)
            r = cur[0]
            if r is None or timeout == 0:
                return orig(*args, **kwargs)
            t0 = perf()
            try:
                return orig(*args, **kwargs)
            finally:
                r.wait += perf() - t0
        return poll

    tmp = None
    if run_dir is None:
        tmp = tempfile.TemporaryDirectory(prefix="tickprof-")
        run_dir = os.path.join(tmp.name, "run")
    os.makedirs(run_dir, exist_ok=True)
    bind = {n: bind_endpoint(run_dir, n, transport) for n in ("execution", "tactical", "sim")}
    mine = os.sched_getaffinity(0)
    eng = None
    pool = [_Tick(0) for _ in range(POOL_TICKS)]
    if gc_freeze != "none":
        gc.collect()
        gc.freeze()
    load = os.getloadavg()
    from engine.bench import levels_timed
    try:
        with place("auto") as p, (levels_timed() if split else contextlib.nullcontext()) as acc, (fork_server(cpus=p.cpus) if engine == "services"
                                  else contextlib.nullcontext()):
            # pinned before this process makes its ZeroMQ context: its I/O
            # threads inherit the CPUs, as a service's forked on them do
            # (an I/O thread on the other CPU makes every message cross cores)
            os.sched_setaffinity(0, p.cpus)
            launcher = Launcher(run_dir, cpus=p.cpus)
            try:
                if engine == "inproc":
                    eng = Engine(World(sc, seed), run_dir, bind=bind)
                    ss, tactical_ep = eng.sim, eng.tactical.svc.endpoint
                    hook(Group, "poll", timed_wait)
                    ts = eng.tactical

                    def deliver(orig):
                        def _deliver():
                            before = ts.pending_directive
                            n = len(ts.events)
                            kind = ts.events[0]["kind"] if n else None
                            orig()
                            if before is not None and ts.pending_directive is None:
                                pending_events.append((perf(), kind))
                                if cur[0] is not None:
                                    cur[0].events += (kind,)
                                else:
                                    between.append(kind)
                        return _deliver

                    def directive(orig):
                        def on_directive(msg, pending):
                            if pending_events:
                                sent, kind = pending_events.popleft()
                                if cur[0] is not None:
                                    cur[0].strategic += (perf() - sent,)
                                else:
                                    between_ns.append(perf() - sent)
                            return orig(msg, pending)
                        return on_directive
                    hook(ts, "_deliver", deliver)
                    # the handler table holds the bound method: replace it there
                    orig_dir = ts.svc.handlers["directive"]
                    ts.svc.handlers["directive"] = directive(orig_dir)
                else:
                    ss, eps = world_with_services(launcher, World(sc, seed), run_dir, bind)
                    tactical_ep = eps["tactical"]
                    hook(wire, "zmq_poll", lambda orig: _timed_zmq_poll(orig, cur, perf))
                strat = launcher.spawn("strategic", strategic_argv(mission_path, tank_arg(sc), "--tactical",
                                                                   tactical_ep, "--run-dir", run_dir),
                                       stdout=subprocess.DEVNULL)
                os.sched_setaffinity(0, p.cpus)
                ss.on_start({"mode": "lockstep", "warp": 1.0, "max_sim_time_s": cap}, None)
                if gc_freeze == "setup":
                    gc.freeze()
                gc.callbacks.append(on_gc)
                step = ss.step
                last_end = [None]

                def timed_step():
                    n = len(records)
                    if n < len(pool):
                        r = pool[n]
                        r.reset(ss.tick)
                    else:
                        r = _Tick(ss.tick)
                    cur[0] = r
                    if acc is not None:
                        for k in acc:
                            acc[k] = 0.0
                    t0 = perf()
                    c0 = cpu_ns()
                    if last_end[0] is not None:
                        r.gap = t0 - last_end[0]
                    step()
                    r.cpu = cpu_ns() - c0
                    last_end[0] = perf()
                    r.wall = last_end[0] - t0
                    if acc is not None:
                        r.compute = int(1e9 * sum(acc.values()))
                    records.append(r)
                    cur[0] = None
                    if ss.ended:
                        ss.svc.stopping = True
                ss.step = timed_step
                ss.run()
                strat.wait(60)
            finally:
                if on_gc in gc.callbacks:
                    gc.callbacks.remove(on_gc)
                if gc_freeze != "none":
                    gc.unfreeze()
                for obj, name, orig, _own in reversed(hooks):
                    setattr(obj, name, orig)
                hooks.clear()
                os.sched_setaffinity(0, mine)
                if eng is not None:
                    eng.close()
                launcher.stop_all()
    finally:
        loop = (ss.wall_last - ss.wall_first) if ss.wall_first is not None else 0.0
        sim_s = ss.world.t_s
        if tmp is not None:
            tmp.cleanup()
    ticks = [{"tick": r.tick, "wall_ns": r.wall, "cpu_ns": r.cpu, "gap_ns": r.gap, "wait_ns": r.wait,
              "events": list(r.events), "strategic_ns": list(r.strategic), "gc_n": r.gc_n, "gc_ns": r.gc_ns, "compute_ns": r.compute}
             for r in records]
    return {"engine": engine, "ticks": ticks, "loop_wall_s": loop, "sim_s": sim_s,
            "rtf": sim_s / loop if loop > 0 else 0.0, "load": load, "gc_freeze": gc_freeze,
            "gc_generations": gc_gens, "events_between_ticks": between, "transport": transport,
            "strategic_between_ticks_ns": between_ns}


def _timed_zmq_poll(orig, cur, perf):
    def zmq_poll(socks, timeout=-1):
        r = cur[0]
        if r is None or timeout == 0:
            return orig(socks, timeout)
        t0 = perf()
        try:
            return orig(socks, timeout)
        finally:
            r.wait += perf() - t0
    return zmq_poll


def summarize(res: dict) -> dict:
    """The figures of one `profile_run` (see the module docstring); times in us
    unless the key says s."""
    ticks = res["ticks"]
    first, rest = ticks[0], ticks[1:]
    # the real-time factor's loop: from the release of tick 0 (its reply came
    # back: about its end) to the end of the last tick
    hist = []
    lo = 0
    edges = list(BINS_US) + [None]
    for hi in edges:
        sel = [t for t in rest if t["wall_ns"] / 1e3 >= lo and (hi is None or t["wall_ns"] / 1e3 < hi)]
        hist.append({"from_us": lo, "to_us": hi, "ticks": len(sel),
                     "wall_ms": sum(t["wall_ns"] for t in sel) / 1e6,
                     "held": sum(1 for t in sel if t["events"] or t["wait_ns"])})
        lo = hi
    held = [t for t in rest if t["wait_ns"] > 0]
    not_held = [t for t in rest if t["wait_ns"] == 0]
    kinds = collections.Counter(k for t in rest for k in t["events"])
    strat = [s for t in rest for s in t["strategic_ns"]]
    wall_sum = sum(t["wall_ns"] for t in rest) / 1e9
    gap_sum = sum(t["gap_ns"] for t in rest) / 1e9
    med = lambda xs: statistics.median(xs) if xs else 0.0
    out = {
        "engine": res["engine"], "load": res["load"], "gc_freeze": res["gc_freeze"],
        "transport": res.get("transport", ""),
        "ticks": len(ticks), "rtf": res["rtf"], "loop_wall_s": res["loop_wall_s"],
        "tick0_wall_ms": first["wall_ns"] / 1e6,
        "steps_wall_s": wall_sum, "gaps_wall_s": gap_sum,
        "median_tick_us": med([t["wall_ns"] for t in rest]) / 1e3,
        "mean_tick_us": 1e6 * wall_sum / max(1, len(rest)),
        "cpu_s": sum(t["cpu_ns"] for t in rest) / 1e9,
        "median_cpu_us": med([t["cpu_ns"] for t in rest]) / 1e3,
        "median_tick_us_not_held": med([t["wall_ns"] for t in not_held]) / 1e3,
        "not_held_wall_s": sum(t["wall_ns"] for t in not_held) / 1e9,
        "held_ticks": len(held),
        "held_wall_s": sum(t["wall_ns"] for t in held) / 1e9,
        "held_wait_s": sum(t["wait_ns"] for t in held) / 1e9,
        "held_cpu_s": sum(t["cpu_ns"] for t in held) / 1e9,
        "events_by_kind": dict(kinds),
        "strategic_n": len(strat),
        "strategic_median_us": med(strat) / 1e3,
        "strategic_max_us": max(strat) / 1e3 if strat else 0.0,
        "strategic_sum_s": sum(strat) / 1e9,
        "events_between_ticks": res.get("events_between_ticks", []),
        "strategic_between_ticks_us": [round(x / 1e3) for x in res.get("strategic_between_ticks_ns", [])],
        "compute_s": sum(t["compute_ns"] for t in rest) / 1e9,
        "held_compute_s": sum(t["compute_ns"] for t in held) / 1e9,
        "median_compute_us": med([t["compute_ns"] for t in rest]) / 1e3,
        "gc_passes": sum(t["gc_n"] for t in rest),
        "gc_s": sum(t["gc_ns"] for t in rest) / 1e9,
        "gc_generations": res["gc_generations"],
        "slow_not_held": [(t["tick"], round(t["wall_ns"] / 1e3), round(t["cpu_ns"] / 1e3))
                          for t in sorted(not_held, key=lambda t: -t["wall_ns"])[:10]],
        "hist": hist,
    }
    return out


def _print(s: dict) -> None:
    print(f"{s['engine']}: {s['ticks']} ticks, rtf {s['rtf']:.0f}, loop {s['loop_wall_s']:.3f} s "
          f"(load {s['load'][0]:.2f}; gc_freeze {s['gc_freeze']}; {s['transport']})")
    print(f"  tick 0 {s['tick0_wall_ms']:.1f} ms (outside the loop)")
    print(f"  steps {s['steps_wall_s']:.3f} s + gaps {s['gaps_wall_s']:.3f} s; thread CPU in steps {s['cpu_s']:.3f} s")
    print(f"  median tick {s['median_tick_us']:.0f} us (CPU {s['median_cpu_us']:.0f}), mean {s['mean_tick_us']:.0f} us")
    print(f"  held/waiting ticks {s['held_ticks']}: {s['held_wall_s']:.3f} s wall, {s['held_wait_s']:.3f} s "
          f"waiting, {s['held_cpu_s']:.3f} s CPU")
    print(f"  other ticks: {s['not_held_wall_s']:.3f} s, median {s['median_tick_us_not_held']:.0f} us")
    if s["strategic_n"]:
        print(f"  events {s['events_by_kind']}; event -> directive: {s['strategic_n']}, median "
              f"{s['strategic_median_us']:.0f} us, max {s['strategic_max_us']:.0f} us, sum {s['strategic_sum_s']:.3f} s; "
              f"between ticks: events {s['events_between_ticks']}, directives {s['strategic_between_ticks_us']} us")
    if s["compute_s"]:
        print(f"  levels' own calls: {s['compute_s']:.3f} s (held ticks {s['held_compute_s']:.3f} s), "
              f"median {s['median_compute_us']:.0f} us a tick; the rest of the steps "
              f"{s['steps_wall_s'] - s['compute_s'] - s['held_wait_s']:.3f} s beside the waits")
    print(f"  gc: {s['gc_passes']} passes (by generation {s['gc_generations']}), {1e3 * s['gc_s']:.2f} ms CPU")
    print(f"  slowest other ticks (tick, wall us, cpu us): {s['slow_not_held']}")
    print("  histogram (us: ticks, wall ms, of them held)")
    for h in s["hist"]:
        if h["ticks"]:
            hi = "" if h["to_us"] is None else h["to_us"]
            print(f"    {h['from_us']:>6}-{hi:<6} {h['ticks']:5d} {h['wall_ms']:8.1f} {h['held']:4d}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--engine", choices=ENGINES, default="inproc")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--runs", type=int, default=1, help="runs, each summarized")
    ap.add_argument("--gc", choices=GC_CHOICES, default="zygote",
                    help="what is frozen out of the collector's way (module docstring)")
    ap.add_argument("--transport", choices=("auto", "ipc", "tcp"), default="auto",
                    help="how the sockets listen, as make mission TRANSPORT= (auto: ipc in lockstep)")
    ap.add_argument("--split", action="store_true", help="time the levels' own calls in each tick (inproc)")
    ap.add_argument("--json", default=None, help="write every summary to this file")
    args = ap.parse_args(argv)
    out = []
    for _ in range(args.runs):
        s = summarize(profile_run(args.engine, args.seed, gc_freeze=args.gc, split=args.split,
                                  transport=args.transport))
        _print(s)
        out.append(s)
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump(out, fh, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
