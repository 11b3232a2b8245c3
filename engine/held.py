"""The in-process engine's held (fix) ticks: the nav request with a fix in one call (engine/_held.c).

On a tick where the tactical level makes a fix, its service sends the nav
to the execution level at once, ``self.execution.request("nav", **nav_req)``
(tactical/service.py ``TacticalService.on_sonar``; the compiled usual tick,
engine/_fused.c, calls the same). `attach` sets that client's ``request``
to an `engine._held.FixNav`, which does the usual such request (the
LocalClient's send and wait, the execution service's ``nav`` handler with
``ExecutionLevel.on_nav``, its checked reply) in one C call and hands
anything else to the client's own Python ``request`` before anything
changed (engine/_held.c's head says what, and why the result is the same).

``PHOENIX_HELD_COMPILED=0`` (or the extension not built) leaves the Python
request alone: the reference. tests/test_held_tick.py checks both give the
same replies, errors, counters and logs.
"""

from __future__ import annotations

import os

__all__ = ["COMPILED", "COMPILED_REASON", "ENV_COMPILED", "attach"]

#: The switch: ``PHOENIX_HELD_COMPILED=0`` keeps the Python request.
ENV_COMPILED = "PHOENIX_HELD_COMPILED"

try:
    if os.environ.get(ENV_COMPILED, "1") == "0":
        raise ImportError(f"{ENV_COMPILED}=0")
    from engine import _held
    COMPILED_REASON = "engine/_held.c"
except ImportError as _exc:         # not built (``make setup`` builds it), or switched off
    _held = None
    COMPILED_REASON = f"Python ({_exc})"
COMPILED = _held is not None



def attach(engine) -> str:
    """Give the tactical service's client of the execution level (of an
    `engine.inproc.Engine`) the compiled nav request when the wiring is the
    one it stands for; returns what makes the request (for the log): the
    compiled one, or why the Python request stays."""
    if _held is None:
        return COMPILED_REASON
    from bridge import inproc
    from bridge.schema import _FAST, _accept_spec, SCHEMA, validate
    from engine.fused import _closure, dispatch_failed
    from execution.service import T_EPS_S

    client, ex = engine.tactical.execution, engine.execution
    if type(client) is not inproc.LocalClient or client.service is not ex or client.schema is not SCHEMA:
        return "Python (the tactical level's execution client is not the group's LocalClient)"
    handler = ex.handlers.get("nav")
    cells = _closure(handler)
    answer = cells.get("answer_nav")
    inner = _closure(answer)
    if (getattr(handler, "__qualname__", "") != "serve_level.<locals>.on_nav"
            or getattr(answer, "__qualname__", "") != "serve_level.<locals>.answer_nav"
            or "last_sensors_t" not in cells or not {"phase", "level"} <= set(inner)):
        return "Python (the execution service's nav handler is not serve_level's)"
    if inner["level"] is not engine.level:
        return "Python (the nav handler serves another level)"
    if _accept_spec is None or not all(t in _FAST for t in ("nav", "estimate")):
        return "Python (the schema's compiled check is not built)"
    if "nav" in inproc._LISTS or "estimate" in inproc._LISTS:
        return "Python (nav or estimate carries lists, which the in-process bridge copies)"
    refs = {
        "client": client, "orig": inproc.LocalClient.request.__get__(client), "group": client.group,
        "exec_svc": ex, "exec_handlers": ex.handlers, "nav_handler": handler,
        "level": inner["level"], "phase": inner["phase"], "last_t": cells["last_sensors_t"],
        "t_eps": float(T_EPS_S), "schema": SCHEMA, "inproc": inproc,
        "accept": _accept_spec, "spec_nav": _FAST["nav"], "spec_est": _FAST["estimate"],
        "local_call": inproc.LocalCall, "pending": inproc.Pending, "dispatch_failed": dispatch_failed,
        "validate": validate,
    }
    client.request = _held.FixNav(refs)
    return COMPILED_REASON
