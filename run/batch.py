"""Many isolated runs: one `RunSpec` in a folder of its own, and many of them
in parallel.

The regression suite (`tools.regress`), the outcome-path coverage
(`tools.paths_runs`), the campaigns (`tools.campaign`) and the envelope
(`tools.envelope`) describe each run as a `run.spec.RunSpec` (stored in its
JSON form, `RunSpec.to_dict`) with its own ``run_dir``; `case` builds one the
way they do. `run_case(spec)` runs it through the same entry as ``make
mission`` (`run.supervisor.run`: same services, same order of start-up, the
same watch for dead or frozen processes, endpoints in the run's own folder or
OS-chosen, so runs in parallel never share a socket) and returns a small
result dict. Each run folder also holds ``spec.json``.

``engine`` (a field of the spec): ``services`` (the default, as ``make
mission``) or ``inproc`` (`engine.inproc`, one process for the world, tactical
and execution levels; the default of the regression suite and the campaigns,
`BATCH_ENGINE`); the logs are the same bytes (docs/ENGINES.md).

`run_many(specs, workers)` runs specs in a local process pool.
A lockstep run is a serial chain of messages between its processes, so each
pool worker owns one CPU slot (`run.placement.cpu_for_slot`): the worker
(the run's launcher) and every process of its runs execute on that CPU, and
two parallel runs never share one (``RunSpec.cpu`` places a run
by hand; outside a pool, ``auto`` is the least busy CPU, as for
``make mission``, and that is what a Dask worker's runs get).

Each pool worker also starts a fork server (`run.zygote`, `USE_ZYGOTE`)
that has imported the Python services' modules once: every run still gets
three fresh service processes, but forked in milliseconds instead of three
interpreters importing numpy and pyzmq again, with byte-identical logs
(docs/CAMPAIGNS.md and docs/PERFORMANCE.md section 6 have the measurements).
A serial `run_many`
(``workers=1``) does the same from `ZYGOTE_MIN_RUNS` runs on. A server
whose code changed on disk is replaced before the next run
(`run.zygote.Zygote.stale`).
"""

from __future__ import annotations

import os
import sys

from run.placement import claim, cpu_for_slot
from run.spec import RunSpec
from run.supervisor import ROOT, MissionRefused
from run.supervisor import run as supervise

#: The default engine of the regression suite and the campaigns
#: (`run.spec.ENGINES`): the in-process one, several times faster than
#: the services and with the same logs (docs/ENGINES.md); `case` uses it.
BATCH_ENGINE = "inproc"
#: Local pool workers (and serial runs of `ZYGOTE_MIN_RUNS` or more) fork
#: the Python services from a fork server (`run.zygote`), as ``make
#: mission`` does; False: every service is a new ``python -m`` interpreter.
USE_ZYGOTE = True
#: A serial `run_many` starts a fork server from this many runs on: from one,
#: since forked services also run the tick loop faster (docs/PERFORMANCE.md
#: section 6).
ZYGOTE_MIN_RUNS = 1
#: Pin each local pool worker process itself (the runs' launcher, whose
#: monitor wakes every `run.supervisor.POLL_S`) to its slot's CPU, so that it
#: never wakes on the CPU of another worker's run.
PIN_WORKER = True
#: This process's slot in a local pool (None outside one).
_SLOT: int | None = None
#: The claim this pool worker holds on its slot's CPU (`run.placement.claim`).
_CPU_CLAIM: int | None = None
#: The fork server this module started and installed (it replaces or closes
#: only that one, never a server its caller installed).
_OWN_ZYGOTE = None


def case(doc: dict, run_dir: str, engine: str = BATCH_ENGINE, figures: bool = False, **changes) -> RunSpec:
    """A batch run: the spec of JSON form ``doc`` (`RunSpec.from_dict`) in
    ``run_dir``, on ``engine``, with the figures or not, its services forked
    from the batch's own fork server if there is one (never one per run).

    Raises
    ------
    run.spec.SpecError
        ``doc`` names an unknown field or a bad value.
    """
    return RunSpec.from_dict(doc, run_dir=run_dir, engine=engine, figures=figures, fork_server=False, **changes)


def run_case(spec: RunSpec) -> dict:
    """Run one spec in ``spec.run_dir`` (created; must not exist); return the result.

    The result: ``{"spec", "run_dir", "host", "launcher_pid", "cpus", "engine",
    "command", "outcome", "cause", "summary"}`` with ``spec`` the JSON form,
    ``summary`` the run's ``summary.json`` minus the per-fix list and ``cpus``
    the CPUs its processes ran on (None: not pinned); on a refused mission,
    scenario or CPU option, ``outcome`` is ``"refused"``, ``refusal`` says
    what refused it (``"mission"`` or ``"hull limit"``, `MissionRefused`)
    and there is no summary.
    ``spec.cpu`` ``auto``: the CPU of this process's pool slot in a
    `run_many` pool, else the least busy CPU.
    """
    if not spec.run_dir:
        raise ValueError("run_case: the spec has no run_dir")
    base = {"spec": spec.to_dict(), "run_dir": os.path.abspath(spec.run_dir), "host": os.uname().nodename,
            "launcher_pid": os.getpid(), "cpus": None, "engine": spec.engine, "command": spec.command()}
    try:
        summary = supervise(spec, slot=_SLOT)
    except MissionRefused as exc:
        return {**base, "outcome": "refused", "cause": str(exc), "refusal": exc.refusal, "summary": None}
    small = {k: v for k, v in summary.items() if k != "fixes"}
    return {**base, "cpus": summary.get("cpus"), "outcome": summary["outcome"], "cause": summary["cause"],
            "summary": small}


def error_result(spec: RunSpec, exc: BaseException) -> dict:
    """The result of a run that broke in the batch machinery itself."""
    return {"spec": spec.to_dict(), "run_dir": spec.run_dir, "host": os.uname().nodename, "outcome": "error",
            "cause": f"{type(exc).__name__}: {exc}", "summary": None, "command": spec.command()}


def _run_job(spec: RunSpec) -> dict:
    try:
        _refresh_zygote()
        return run_case(spec)
    except Exception as exc:  # noqa: BLE001 - one broken run must not sink the others
        return error_result(spec, exc)


def default_workers() -> int:
    """Local parallel runs: one per core (``os.cpu_count()``)."""
    return max(1, os.cpu_count() or 1)


def _start_zygote(cpus: set[int] | None):
    """A fork server for this process's launchers (`run.zygote`), installed;
    None (services started by Popen) if it cannot start."""
    from run.launcher import child_env, use_zygote
    from run.zygote import Zygote, ZygoteError
    try:
        z = Zygote(child_env(ROOT), ROOT, cpus=cpus)
    except (ZygoteError, OSError) as exc:
        print(f"runcase: no fork server ({exc}); starting services with python -m", file=sys.stderr)
        return None
    global _OWN_ZYGOTE
    use_zygote(z)
    _OWN_ZYGOTE = z
    return z


def _close_zygote() -> None:
    """Close and remove the fork server `_start_zygote` installed, if any."""
    global _OWN_ZYGOTE
    from run.launcher import installed_zygote, use_zygote
    z, _OWN_ZYGOTE = _OWN_ZYGOTE, None
    if z is not None:
        if installed_zygote() is z:
            use_zygote(None)
        z.close()


def _refresh_zygote() -> None:
    """Before a run: replace the fork server `_start_zygote` installed if it
    died or its code changed on disk (`run.zygote.Zygote.stale`)."""
    from run.launcher import installed_zygote
    z = _OWN_ZYGOTE
    if z is not None and installed_zygote() is z and not z.usable():
        _close_zygote()
        _start_zygote(z.cpus)


def _init_worker(slots, zygote: bool, pin: bool) -> None:
    """Pool worker start: claim a slot (its CPU), pin to it, start a fork server.

    The worker also holds its CPU's claim (`run.placement.claim`) for its
    life, so that a ``make mission`` started meanwhile picks another CPU."""
    global _SLOT, _CPU_CLAIM
    _SLOT = slots.get()
    cpu = cpu_for_slot(_SLOT)
    _CPU_CLAIM = claim(cpu)           # None if someone holds it: the slot is used anyway
    if pin:
        os.sched_setaffinity(0, {cpu})
    if zygote:
        from multiprocessing.util import Finalize
        _start_zygote({cpu})
        Finalize(None, _close_zygote, exitpriority=10)   # at worker exit (it dies with us anyway)


def run_many(specs: list[RunSpec], workers: int | None = None, on_result=None) -> list[dict]:
    """Run specs (each with its own ``run_dir``: `case`) in a pool of
    ``workers`` processes (default `default_workers`); return their results
    (`run_case`).

    Worker ``k`` (of at most ``min(workers, len(specs))``) runs on CPU
    ``cpu_for_slot(k)`` with all its runs' processes, and forks their Python
    services from its own fork server (`USE_ZYGOTE`, `PIN_WORKER`). Results
    come back in the order of ``specs``; ``on_result(i, result)`` is called as
    each one finishes.
    """
    import concurrent.futures as cf
    import multiprocessing as mp

    from run.launcher import installed_zygote

    workers = workers or default_workers()
    jobs = list(specs)
    out: list = [None] * len(jobs)
    if not jobs:
        return out
    if workers == 1:
        own = USE_ZYGOTE and installed_zygote() is None and len(jobs) >= ZYGOTE_MIN_RUNS
        if own:
            _start_zygote(None)
        try:
            for i, j in enumerate(jobs):
                out[i] = _run_job(j)
                if on_result:
                    on_result(i, out[i])
        finally:
            if own:
                _close_zygote()
        return out
    n = min(workers, len(jobs))
    ctx = mp.get_context("forkserver")
    slots = ctx.SimpleQueue()
    for k in range(n):
        slots.put(k)
    with cf.ProcessPoolExecutor(max_workers=n, mp_context=ctx, initializer=_init_worker,
                                initargs=(slots, USE_ZYGOTE, PIN_WORKER)) as ex:
        futs = {ex.submit(_run_job, j): i for i, j in enumerate(jobs)}
        for f in cf.as_completed(futs):
            i = futs[f]
            out[i] = f.result()
            if on_result:
                on_result(i, out[i])
    return out
