"""The in-process engine's usual lockstep tick as one compiled call (engine/_fused.c).

`attach` gives an `engine.inproc.Engine`'s world service a ``fused`` tick:
`sim.service.SimService.step` calls it first, and it either does the whole
usual tick (the world's sensors, the sensors request and the execution
service's handler with its reply, the sonar request and the tactical
service's ``on_sonar`` with its reply, the world's head, truth, logs and
integration, the cost accounting) and returns True, or returns False having
changed nothing, and `step` runs its Python lines. What it leaves to Python,
and why its messages need no other check, is in engine/_fused.c's head.

It also gives the tick a ``loop``, its own `run` method:
`SimService.run`'s loop calls it in place of `step`, and it makes
ticks one after the other for as long as the loop's turns between them
would do nothing (its zero-timeout poll returning at once: no request
queued, the look at the sockets not due; not stopping, still running),
so that those turns cost no Python (engine/_fused.c, ``Tick_run``).

The Python lines are the reference: ``PHOENIX_ENGINE_COMPILED=0`` (or the
extension not built) runs them alone; ``PHOENIX_LOOP_COMPILED=0`` keeps the
compiled tick and runs the world's loop in Python. tests/test_engine_fused.py
and tests/test_fused_loop.py check that every way gives the same bytes,
replies and counters.
"""

from __future__ import annotations

import os

__all__ = ["COMPILED", "COMPILED_REASON", "ENV_COMPILED", "ENV_LOOP", "LOOP_COMPILED", "attach",
           "dispatch_failed"]

#: The switch: ``PHOENIX_ENGINE_COMPILED=0`` runs the Python tick alone.
ENV_COMPILED = "PHOENIX_ENGINE_COMPILED"
#: The loop's switch: ``PHOENIX_LOOP_COMPILED=0`` runs the world's loop in
#: Python (`SimService.run`'s turns), each tick still the compiled one.
ENV_LOOP = "PHOENIX_LOOP_COMPILED"

try:
    if os.environ.get(ENV_COMPILED, "1") == "0":
        raise ImportError(f"{ENV_COMPILED}=0")
    from engine import _fused
    COMPILED_REASON = "engine/_fused.c"
except ImportError as _exc:         # not built (``make setup`` builds it), or switched off
    _fused = None
    COMPILED_REASON = f"Python ({_exc})"
COMPILED = _fused is not None

from bridge.inproc import Group as _Group       # noqa: E402 - after the switch, as the rest
from bridge.service import Service as _Service  # noqa: E402
from sim.service import SimService as _SimService  # noqa: E402

#: The world loop's own calls as this module found them when imported: the
#: compiled loop (`Tick.run`) stands for the loop's turns only while the
#: world service's ``step``, its service's ``poll`` and the group's ``poll``
#: are these (a wrapper put in place later, a profiler's, sees every turn).
_LOOP_CALLS = {"step_fn": _SimService.step, "svc_poll_fn": _Service.poll, "group_poll_fn": _Group.poll}
#: The world's loop runs its quiet turns in C (`Tick.run`) when the tick does.
LOOP_COMPILED = COMPILED and os.environ.get(ENV_LOOP, "1") != "0"

#: The names the execution service's ``sensors`` handler closes over
#: (execution/service.py serve_level) that the compiled tick works on.
_EXEC_CELLS = ("level", "phase", "last_sensors_t", "waiting_navs", "release_navs")


def dispatch_failed(svc, msg: dict, pending, exc: Exception) -> None:
    """`bridge.service.Service.dispatch`'s answer to a handler that raised
    ``exc`` (a refusal, or an internal error logged), given by ``dispatch``
    itself: the compiled tick ran the handler's lines, so ``dispatch`` is
    handed a stand-in handler that raises what they raised."""
    def raise_it(_msg, _pending):
        raise exc
    handlers = svc.handlers
    kind = msg["type"]
    own = handlers[kind]
    handlers[kind] = raise_it
    try:
        svc.dispatch(msg, pending)
    finally:
        handlers[kind] = own


def _closure(fn) -> dict:
    """``fn``'s free variables by name (their current values)."""
    code = getattr(fn, "__code__", None)
    cells = getattr(fn, "__closure__", None) or ()
    return dict(zip(code.co_freevars, (c.cell_contents for c in cells))) if code is not None else {}


def _log_writes(ss) -> dict:
    """The compiled tick's way to the world's two logs: sim/_csvrow.cc's C API
    (the same text, added straight to each `LineLog`'s pending lines, its
    ``_lines``) and each LineLog's raw write (for when they are due), when
    the formatting is compiled and both logs are plain LineLogs whose
    ``write`` and ``flush`` are the class's, each with a compiled
    ``LineBuffer``; else None each, and the tick calls ``csv_line_mapped`` /
    ``csv_lines`` and ``LineLog.write`` as `SimService.step` does.

    Safe to hold: ``_raw_write`` is the file's own bound ``write`` and
    ``_lines`` its buffer, each set once in ``LineLog.__init__`` and written
    by nobody after; a closed log raises from them as from ``LineLog.write``
    (the buffer's ValueError)."""
    from sim import csvrow
    none = {"csv_api": None, "tel_raw": None, "sonar_raw": None, "tel_buf": None, "sonar_buf": None}
    if not csvrow.COMPILED:
        return none
    from sim import _csvrow
    logs = (ss.telemetry, ss.sonar_log)
    if not all(type(g) is csvrow.LineLog and "write" not in vars(g) and "flush" not in vars(g)
               and type(vars(g).get("_lines")) is _csvrow.LineBuffer for g in logs):
        return none
    return {"csv_api": _csvrow.C_API, "tel_raw": ss.telemetry._raw_write,
            "sonar_raw": ss.sonar_log._raw_write, "tel_buf": ss.telemetry._lines,
            "sonar_buf": ss.sonar_log._lines}


def _world_t_s():
    """`sim.world.World.t_s` when engine/_fused.c's ``world_t_s`` may read it
    without its getter (`sim.world.plain_t_s`), else None."""
    from sim.world import plain_t_s
    return plain_t_s()


def _world_calls():
    """What engine/_fused.c calls World's four methods of the tick with
    (`sim.world.compiled_calls`: their compiled branch without the frame when
    the method found is World's own), or None: the methods' calls."""
    from sim.world import compiled_calls
    return compiled_calls()


def _received_init(self, msg):
    """What engine/_fused.c's ``received_new`` does in place of `bridge.inproc.Received.__init__`."""
    self.msg = msg


def _received_plain() -> dict:
    """`bridge.inproc.Received`'s parts that engine/_fused.c's ``received_new``
    checks each time it makes one without calling the class: its ``__init__``
    (a Python function whose instructions are `_received_init`'s) and its
    code, the ``__new__`` it finds (object's), the ``msg`` slot; when the
    class's metaclass is ``type``, its ``__new__`` and ``__setattr__`` are
    object's and its slots are ``("msg",)``. Else None each, and the tick calls the class."""
    import dis
    import types
    from bridge.inproc import Received
    none = {"received_init": None, "received_code": None, "received_new": None, "received_slot": None}
    init, slot = Received.__dict__.get("__init__"), Received.__dict__.get("msg")
    # (its __setattr__ object's: `self.msg = msg` goes through it, the C sets the slot's descriptor)
    if (type(Received) is not type or Received.__new__ is not object.__new__
            or Received.__setattr__ is not object.__setattr__
            or Received.__dict__.get("__slots__") != ("msg",)
            or type(init) is not types.FunctionType or type(slot) is not types.MemberDescriptorType):
        return none

    def steps(fn):
        return [(i.opname, i.argval) for i in dis.get_instructions(fn) if i.opname not in ("RESUME", "NOP")]
    if steps(init) != steps(_received_init):
        return none
    return {"received_init": init, "received_code": init.__code__, "received_new": object.__dict__["__new__"],
            "received_slot": slot}


def attach(engine) -> str:
    """Give ``engine.sim`` the compiled tick when it can take the engine's
    ticks; returns what runs them (for the log): the compiled tick, or why
    the Python lines run alone."""
    if _fused is None:
        return COMPILED_REASON
    from bridge import inproc, wire
    from bridge.inproc import LocalCall, Received
    from bridge.schema import _FAST, _accept_spec, SCHEMA
    from bridge.service import Pending
    from execution.service import T_EPS_S
    from sim import service as sim_service
    from sim.csvrow import csv_line_mapped, csv_lines
    from tactical.service import _nav_key

    ss, ts, ex = engine.sim, engine.tactical, engine.execution
    handler = ex.handlers.get("sensors")
    cells = _closure(handler)
    missing = [n for n in _EXEC_CELLS if n not in cells]
    if missing or getattr(handler, "__qualname__", "") != "serve_level.<locals>.on_sensors":
        return f"Python (the execution service's sensors handler is not serve_level's: {missing})"
    if cells["level"] is not engine.level:
        return "Python (the sensors handler serves another level)"
    if not ({"nav", "estimate_query"} <= ex.attachable.get("sensors", frozenset())
            and "estimate" in ts.svc.attachable.get("sonar", ())):
        return "Python (the services do not take the lockstep relay's attached messages)"
    if _accept_spec is None or not all(t in _FAST for t in ("actuators", "estimate", "head_command", "nav")):
        return "Python (the schema's compiled check is not built)"
    refs = {
        "ss": ss, "world": ss.world, "sim_svc": ss.svc, "tact_client": ss.tactical,
        "exec_client": ss.execution, "group": engine.group, "queue": engine.group.queue,
        "exec_svc": ex, "exec_handlers": ex.handlers, "exec_handler": handler,
        "level": cells["level"], "phase": cells["phase"], "last_t": cells["last_sensors_t"],
        "waiting": cells["waiting_navs"], "release_navs": cells["release_navs"],
        "ts": ts, "tact_svc": ts.svc, "tact_handlers": ts.svc.handlers,
        "tact_handler": ts.svc.handlers.get("sonar"), "nav": ts.nav, "nav_key": _nav_key,
        "t_eps": float(T_EPS_S), "accept": _accept_spec,
        "spec_act": _FAST["actuators"], "spec_est": _FAST["estimate"],
        "spec_head": _FAST["head_command"], "spec_nav": _FAST["nav"],
        "telemetry": ss.telemetry, "sonar_log": ss.sonar_log,
        "csv_mapped": csv_line_mapped, "csv_lines": csv_lines,
        "truth_cols": sim_service._TRUTH_COLUMNS, "report_cols": sim_service._REPORT_COLUMNS,
        "clock": sim_service._clock, "received": Received, "local_call": LocalCall,
        "pending": Pending, "dispatch_failed": dispatch_failed,
        "max_list": SCHEMA.max_list, "max_attached": wire.MAX_ATTACHED,
        # the world's loop around the tick (`Tick.run`): the group's clock and the
        # loop's own calls (`_LOOP_CALLS`)
        "monotonic": inproc.time.monotonic, **_LOOP_CALLS,
        # World.t_s, whose two reads the tick makes without its getter (world_t_s)
        "t_s_prop": _world_t_s(),
        # World's four calls of the tick without their frames (sim/_worldcall.h)
        "world_calls": _world_calls(),
    }
    refs.update(_log_writes(ss))
    refs.update(_received_plain())
    tick = ss.fused = _fused.Tick(refs)
    if LOOP_COMPILED:
        tick.loop = tick.run            # on the Tick, not the world service (see SimService.run)
    return COMPILED_REASON
