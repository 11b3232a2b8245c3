"""The services engine's three services as threads of one process (not the product).

`ThreadedServices` runs the execution and tactical services (their own
handlers and levels, each `Service.run` loop in a thread of this process)
and a world (`sim.service.SimService`, paper_tank seed 1) with clients of
both, wired as `engine.tickprof.world_with_services` wires the forked
services: the world's ticks go through the lockstep ring (or the two round
trips with ``PHOENIX_RING=0``) over real ZeroMQ sockets, with no other
process. The ring's tests use it (tests/test_ring.py and the tests of the
compiled ring turns), and ``python -m tools.ringcount`` counts a ring
tick's instructions per thread with it under callgrind.
"""

from __future__ import annotations

import threading

from bridge.service import Service

__all__ = ["ThreadedServices"]


class ThreadedServices:
    """The execution and tactical services (their own handlers and levels) each
    served by a thread of this process, and a world (`SimService`) of paper_tank
    seed 1 with clients of both, as `engine.tickprof.world_with_services`
    wires them. The tactical level does not wait for a strategic level (no
    directive: its ticks are not held)."""

    def __init__(self, run_dir: str, peer_timeout_s: float = 5.0, poll_ms: int = 20):
        from execution.service import make_level, serve_level
        from sim.scenario import load_scenario
        from sim.service import SimService
        from sim.world import World
        from tactical.service import TacticalService
        self.exec_svc = Service("execution", log=lambda s: None)
        self.level, self.fixes = make_level(run_dir, "lockstep", log=lambda s: None)
        self.exec_idle = serve_level(self.exec_svc, self.level, "lockstep")
        from engine.bench import HOLD
        self.ts = TacticalService(mode="lockstep")
        self.ts.svc.log = lambda s: None
        # pose 1 held, as `engine.bench.make_engine` holds it (the sonar, the
        # fixes and the navs all run), without a strategic level to answer events
        self.ts.nav.on_directive({"type": "directive", "seq": 1, **HOLD})
        self.ts.phase = HOLD["phase"]
        self.ts.awaiting_ack = False
        self.ts.on_peers({"execution": self.exec_svc.endpoint, "tactical": self.ts.svc.endpoint}, None)
        self.threads = [threading.Thread(target=self.exec_svc.run, kwargs={"idle": self.exec_idle, "poll_ms": poll_ms}),
                        threading.Thread(target=self.ts.svc.run, kwargs={"idle": self.ts.idle, "poll_ms": poll_ms})]
        for th in self.threads:
            th.start()
        self.ss = SimService(World(load_scenario("paper_tank"), 1), run_dir, peer_timeout_s=peer_timeout_s)
        self.ss.svc.log = lambda s: None
        self.ss.on_peers({"tactical": self.ts.svc.endpoint, "execution": self.exec_svc.endpoint}, None)

    def start(self) -> None:
        self.ss.on_start({"mode": "lockstep", "warp": 1.0, "max_sim_time_s": 3000.0}, None)

    def close(self) -> None:
        self.exec_svc.stopping = self.ts.svc.stopping = True
        for th in self.threads:
            th.join(10)
        self.ss.finish()
        self.ss.svc.close()
        self.fixes.close()
        self.ts.close()
