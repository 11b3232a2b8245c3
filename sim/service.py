"""The world as a service: ``python -m sim.service --scenario paper_tank --seed 1 --run-dir DIR``.

The world stands where the vehicle's hardware would. It owns the tick: each
tick k it sends the sonar pings of the last interval to the tactical level
(``sonar`` -> ``head_command``), the gyro and depth readings to the execution
level (``sensors`` -> ``actuators``), then integrates the plant over
[t_k, t_k+1) with the voltages it got, and logs one ``telemetry.csv`` row
(truth at t_k plus what the execution level reported) and one ``sonar.csv``
row per ping, flushed every tick.  Every contact onset of the integration
(sim/world.py "Contacts") is written to ``contacts.csv`` and sent to the
tactical level as a ``contact`` message (answered ``ok``) right after the tick
in which it happened, before the next tick's ``sonar``.

lockstep: the next tick starts when both levels have answered (the tactical
level may hold its answer while the strategic level decides). The tick's
messages carry the execution level's estimate to the tactical level and the
tactical level's nav back to the execution level (attached messages,
docs/INTERFACES.md). With socket peers they go round a ring of three one-way
messages (sensors to the execution level, which sends the sonar on to the
tactical level, which sends the head command and the actuators back here;
"The lockstep ring"); with in-process peers, or ``PHOENIX_RING=0``, a tick
is two round trips, one after the other.
realtime: ticks are paced by the wall clock, ``dt / warp`` apart.

Control requests (from the launcher): ``peers``, ``start``, ``status``,
``ping``, ``shutdown``. The world stops ticking when a ``head_command``
carries ``end``, at ``max_sim_time_s``, or when a level stops answering
(``--peer-timeout-s``); then it sets every voltage to zero, flushes its logs
and waits for ``shutdown``.
"""

from __future__ import annotations

import argparse
import os
import time
from math import isfinite
from operator import itemgetter

from bridge import oneway as _oneway
from bridge import wire
from bridge.client import SERVE_SLICE_MS, BridgeAborted, BridgeRefused, BridgeTimeout, Client, RingTimeout, Sender
from bridge.schema import SchemaError, encode
from run.runlog import CsvLog
from bridge.service import DEFAULT_BIND, DEFER, Service

from . import dynamics
from .csvrow import LOCKSTEP_FLUSH_EVERY, LineLog, csv_line_mapped, csv_lines
from .scenario import load_scenario, parse_overrides
from .world import World, WorldEnded, compiled_calls, plain_t_s

TELEMETRY_COLUMNS = [
    "t", "phase", "X", "Y", "psi", "u", "v", "r", "depth",
    "X_hat", "Y_hat", "u_hat", "v_hat",
    "X_com", "Y_com", "psi_com",
    "v_ls", "v_rs", "v_blr", "v_slr",
    "surf_x", "surf_y", "surf_psi",
    "v_vert", "mode", "fault",
    "P_X", "P_Y", "P_u", "P_v", "cX_hat", "cY_hat", "current_on",
]
SONAR_COLUMNS = ["t", "bearing", "range", "valid"]
CONTACT_COLUMNS = ["t", "body", "obstacle", "speed_m_per_s", "impulse_N_s", "X", "Y"]
#: A telemetry row: t_k, the execution level's phase, the truth at t_k
#: (`World.truth`), then the execution level's report (its ``actuators`` reply).
_TRUTH_COLUMNS = ("X", "Y", "psi", "u", "v", "r", "depth")
assert TELEMETRY_COLUMNS[:2] == ["t", "phase"] and tuple(TELEMETRY_COLUMNS[2:9]) == _TRUTH_COLUMNS
_REPORT_COLUMNS = tuple(TELEMETRY_COLUMNS[9:])
_truth_cells = itemgetter(*_TRUTH_COLUMNS)
_report_cells = itemgetter(*_REPORT_COLUMNS)

#: Attached to the sensors in lockstep (encoded once): the execution level
#: attaches its estimate to the actuators.
_ESTIMATE_QUERY = [encode({"type": "estimate_query", "seq": 0})]

#: The clock of the tick's cost accounting (`SimService.cost_s`), looked up once.
_clock = time.perf_counter

#: Default time to wait for a level's answer to one tick before declaring it dead, s.
PEER_TIMEOUT_S = 5.0
#: ``PHOENIX_RING=0``: a lockstep world over sockets ticks with two round trips
#: (the relay) instead of the ring of three one-way messages (docs/INTERFACES.md).
RING_ENV = "PHOENIX_RING"
#: When the ring has not come back within the peer timeout, each level is asked
#: for a ``ping`` with this timeout, s, to name the one that stopped answering.
RING_PING_S = 0.5


class SimService:
    """Ticks a `World` against the tactical and execution services."""

    def __init__(self, world: World, run_dir: str, bind: str = DEFAULT_BIND,
                 peer_timeout_s: float = PEER_TIMEOUT_S, max_sim_time_s: float | None = None,
                 publish: str | None = None):
        self.world = world
        self.run_dir = run_dir
        self.peer_timeout_s = peer_timeout_s
        self.max_sim_time_s = max_sim_time_s
        self.svc = Service("sim", bind=bind)
        self.tactical: Client | None = None
        self.execution: Client | None = None
        self.running = False
        self.ended = False
        self.reason = ""
        self.mode = "lockstep"
        self.warp = 1.0
        self.tick = 0
        self.pings: list = []
        #: lockstep relay (`on_start`): the estimate goes from the execution level to
        #: the tactical level, and a nav back, through the world's tick messages
        self.relay = False
        #: the nav frames the tactical level handed over with the last head command
        self._handed: list = []
        #: the lockstep ring over sockets (`on_start`, docs/INTERFACES.md): the
        #: `bridge.client.Sender` to the execution level; None: requests and replies
        self.ring: Sender | None = None
        #: the seq of this tick's ring message, and what came back: (head_command,
        #: actuators), or the ``error`` of a refusal on the ring (the first one)
        self._ring_seq = 0
        self._ring_got = None
        self._ring_error = None
        #: wall seconds spent per tick waiting for each level and in the world itself
        self.cost_s = {"tactical": 0.0, "execution": 0.0, "world": 0.0}
        #: perf_counter when tick 0 was released (both levels answered) and at the end
        #: of the last tick: the tick loop's wall time, start-up excluded
        self.wall_first: float | None = None
        self.wall_last = 0.0
        #: pings dropped because the gyro heading at their time was not finite
        self.dropped_pings = 0
        #: the in-process engine's compiled tick (`engine.fused`): ``fused()`` does
        #: the usual tick and returns True, or returns False having changed nothing
        #: and `step` runs its Python lines; None: always the Python lines. Its
        #: ``loop`` (None, or its ``run``) is what `run` calls in place of `step`.
        #: (No attribute is added for the loop: with a 30th attribute of this
        #: object a tick cost about 1 000 instructions more, CPython 3.11's
        #: shared keys of a class holding at most 30 names; docs/PERFORMANCE.md 18.loop.)
        self.fused = None
        # the per-tick logs take lines made in one call (sim/csvrow.py: the same
        # text as CsvLog), each handed to the OS as it is written (once per tick)
        self.telemetry = LineLog(os.path.join(run_dir, "telemetry.csv"), TELEMETRY_COLUMNS)
        self.sonar_log = LineLog(os.path.join(run_dir, "sonar.csv"), SONAR_COLUMNS)
        self.contact_log = CsvLog(os.path.join(run_dir, "contacts.csv"), CONTACT_COLUMNS)
        s = self.svc
        s.on("peers", self.on_peers)
        s.on("start", self.on_start)
        s.on("status", self.on_status)
        s.on("head_command", self._on_ring_head, attached=("actuators",))
        s.on("error", self._on_ring_error)
        s.on_shutdown = self.finish
        #: the operator's view (``--publish``): a PUB socket, None when no view was asked for
        self.view = ViewPublisher(self.svc.ctx, publish) if publish else None

    def on_peers(self, msg, pending):
        for c in (self.tactical, self.execution):
            if c is not None:
                c.close()
        self.tactical = Client(msg["tactical"], timeout_s=self.peer_timeout_s, retries=0, context=self.svc.ctx)
        self.execution = Client(msg["execution"], timeout_s=self.peer_timeout_s, retries=0, context=self.svc.ctx)
        return {"type": "ok"}

    def on_start(self, msg, pending):
        if self.tactical is None:
            raise ValueError("no peers yet (send peers first)")
        if msg["warp"] <= 0:
            raise ValueError("warp must be positive")
        self.mode = msg["mode"]
        self.warp = msg["warp"]
        # lockstep: the logs' lines go to the OS every LOCKSTEP_FLUSH_EVERY ticks (and
        # at stop and close); real time: each tick's at once
        every = LOCKSTEP_FLUSH_EVERY if self.mode == "lockstep" else 1
        self.telemetry.flush_every = self.sonar_log.flush_every = every
        # the lockstep relay of the estimate and the nav (docs/INTERFACES.md), when
        # both peers' clients can attach (the sockets' and the in-process engine's)
        self.relay = (self.mode == "lockstep" and getattr(self.tactical, "attaches", False)
                      and getattr(self.execution, "attaches", False))
        self._handed = []
        self._open_ring()
        # the launcher's cap is the run's (run/supervisor.py: the mission's budget plus
        # the safe state's time, or the user's cap); the world adopts it
        self.max_sim_time_s = msg["max_sim_time_s"]
        self.world.max_sim_time_s = msg["max_sim_time_s"]
        self.svc.log(f"{self.mode} start; "
                     + ("tick compiled (sim/_world.c)" if self.world._tick_cfg is not None else
                        "plant step compiled (sim/_plant.c), tick in Python" if dynamics.COMPILED else
                        "in Python (sim/_plant.so not built, or PHOENIX_SIM_COMPILED=0)"))
        self.running = True
        return {"type": "ok"}

    # -- the lockstep ring (docs/INTERFACES.md, "The lockstep ring") -------
    def _open_ring(self) -> None:
        """In lockstep with both levels over sockets (and `RING_ENV` not 0),
        tell the execution level to send on to the tactical level and the
        tactical level to send on to this world (``ring`` requests; refusals
        to this world), and open `ring`. A level that refuses ``ring`` leaves
        the relay's requests and replies in force."""
        self._close_ring()
        if not (self.relay and os.environ.get(RING_ENV, "1") != "0"
                and type(self.execution) is Client and type(self.tactical) is Client):
            return
        own = self.svc.endpoint
        try:
            self.execution.request("ring", next=self.tactical.endpoint, owner=own)
            self.tactical.request("ring", next=own, owner=own)
        except BridgeRefused as exc:
            self.svc.log(f"no ring, requests and replies ({exc})")
            return
        self.ring = Sender(self.execution.endpoint, context=self.svc.ctx)
        self.ring.layout = self._ring_frames()
        self.svc.refused_oneway = self._on_ring_refused
        self._ring_got = self._ring_error = None
        self.cost_s.setdefault("ring", 0.0)

    def _ring_frames(self) -> bool:
        """Binary frames on the ring (bridge/ringframe.py) when this world and
        both levels take the same layout (``ring_frames``, docs/INTERFACES.md):
        True; else the ring stays JSON (a level that does not know
        ``ring_frames``, or has ``PHOENIX_RING_COMPILED=0``, refuses it; the
        execution level, if it took it first, is told "" again). Not asked
        at all when this world has no binary frames (`bridge.oneway.FRAMES`)."""
        offer = _oneway.FRAMES
        if not offer:
            return False
        took = []                       # the levels that took the layout so far
        for level in (self.execution, self.tactical):
            try:
                level.request("ring_frames", layout=offer)
            except BridgeRefused as exc:
                self.svc.log(f"ring frames: JSON ({exc})")
                for other in took:
                    other.request("ring_frames", layout="")
                return False
            took.append(level)
        return True

    def _close_ring(self) -> None:
        if self.ring is not None:
            self.ring.close()
            self.ring = None
        self.svc.refused_oneway = None

    def _on_ring_head(self, msg, pending):
        """The ring's last message: this tick's head command, with the
        execution level's actuators and, passed on, the nav for the next sensors."""
        if not pending.oneway:
            raise ValueError("head_command comes one way, on the ring, not as a request")
        if msg["seq"] != self._ring_seq:
            raise SchemaError(f"head_command of seq {msg['seq']} does not answer this tick's sensors "
                              f"(seq {self._ring_seq})", "seq")
        if len(pending.attached) != 1:
            raise ValueError(f"head_command on the ring carries the actuators, not {len(pending.attached)} "
                             "messages")
        self._ring_got = (msg, pending.attached[0], pending.passed)
        return DEFER

    def _on_ring_error(self, msg, pending):
        """A level refused a message of the ring: this tick stops with it."""
        if not pending.oneway:
            raise ValueError("error is a reply, not a request")
        if self._ring_error is None:
            self._ring_error = msg
        return DEFER

    def _on_ring_refused(self, error: dict) -> None:
        """This world refused a one-way message (the ring's last): as a level's refusal."""
        if self._ring_error is None:
            self._ring_error = error

    def _ring_wait(self, seq: int, deadline=None, *, _started: bool = False):
        """Serve this world's socket until the ring's message of ``seq`` comes
        back: ``(head_command, actuators, nav frames)``. (``deadline`` with
        ``_started``: the wait's ``time.monotonic()`` deadline, or None for
        none, when sim/_ringtick.c began it and hands over what is not usual.)

        Raises
        ------
        BridgeRefused
            A level (or this world) refused a message of the ring.
        RingTimeout
            Nothing came back within ``peer_timeout_s`` (`_ring_silent`).
        BridgeAborted
            This world is stopping (``shutdown``).
        """
        svc = self.svc
        sock, pollin = svc.sock, svc._pollin
        self._ring_seq = seq
        if not _started:
            timeout = self.peer_timeout_s
            deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            got = self._ring_got
            if got is not None:
                self._ring_got = None
                return got
            err = self._ring_error
            if err is not None:
                self._ring_error = None
                raise BridgeRefused(err["reason"], err["field"])
            if svc.stopping:
                raise BridgeAborted(f"{svc.name} is stopping")
            wait_ms = SERVE_SLICE_MS
            if deadline is not None:
                left = deadline - time.monotonic()
                if left <= 0:
                    raise self._ring_silent()
                wait_ms = min(wait_ms, int(left * 1000) + 1)
            # one message a turn (as Service.run): the ring's, or a status, ping, ...
            if wire.zmq_poll(pollin, wait_ms) and not sock.closed:
                svc.handle_frames(wire.recv_frames(sock))

    def _ring_silent(self) -> RingTimeout:
        """The ring did not come back: ask each level for a ``ping`` (`RING_PING_S`)
        to name the one that stopped answering."""
        silent = []
        for name, client in (("execution", self.execution), ("tactical", self.tactical)):
            try:
                client.request("ping", timeout_s=RING_PING_S)
            except (BridgeTimeout, BridgeRefused):
                silent.append(name)
        who = (" and ".join(silent) + " did not answer a ping") if silent else "both levels answer a ping"
        return RingTimeout(f"no head_command came back on the ring for tick {self.tick} within "
                           f"{self.peer_timeout_s} s of its sensors to {self.execution.endpoint} ({who})")

    def on_status(self, msg, pending):
        loop = self.wall_last - self.wall_first if self.wall_first is not None else 0.0
        return {"type": "sim_status", "t": self.world.t_s, "tick": self.tick,
                "running": self.running, "ended": self.ended, "reason": self.reason,
                "loop_wall_s": loop}

    # -- one tick -------------------------------------------------------
    def step(self) -> None:
        """Tick k: sonar -> tactical, sensors -> execution, integrate, log."""
        fused = self.fused
        if fused is not None and fused():
            return                      # the usual in-process tick, compiled (engine/_fused.c)
        ring_step = _ring_step
        if ring_step is not None and self.ring is not None and ring_step(self):
            return                      # the usual tick on the ring, compiled (sim/_ringtick.c)
        w = self.world
        t = w.t_s
        pings = self.pings
        for p in pings:                 # a loop, not all(...) of a generator: no frame a tick
            if not isfinite(p[3]):
                # pings without a heading cannot be placed: the driver drops them
                self.dropped_pings += sum(1 for p in pings if not isfinite(p[3]))
                pings = [p for p in pings if isfinite(p[3])]
                break
        clock = _clock
        c0 = clock()
        sens = w.sensors()
        # a driver cannot put a non-finite reading on the wire: it flags it instead
        psi, r = sens["psi"], sens["r"]
        gyro_ok = isfinite(psi) and isfinite(r)
        if not gyro_ok:
            psi = r = 0.0
        tick = self.tick
        # the pings by column, each its own list
        ping_t, ping_bearing, ping_range, ping_psi = map(list, zip(*pings)) if pings else ([], [], [], [])
        # the requests' fields go as keywords (no dict of them made and unpacked)
        # in the messages' field order: sensors (tick, t, psi, r, depth,
        # gyro_valid), sonar (tick, t, ping_t, ping_bearing, ping_range, ping_psi)
        execution, svc = self.execution, self.svc
        ring = self.ring
        if ring is not None and self.relay:
            # lockstep over sockets, the ring (docs/INTERFACES.md): one message out to
            # the execution level, carrying the nav the tactical level handed over last
            # tick and, to pass on to the tactical level, the sonar; one back from the
            # tactical level: the head command with the actuators and the next nav
            seq = ring.send({"type": "sensors", "tick": tick, "t": t, "psi": psi, "r": r, "depth": sens["depth"],
                             "gyro_valid": gyro_ok}, attach=self._handed,
                            passed=({"type": "sonar", "tick": tick, "t": t, "ping_t": ping_t,
                                     "ping_bearing": ping_bearing, "ping_range": ping_range,
                                     "ping_psi": ping_psi},))
            c1 = clock()
            head, act, self._handed = self._ring_wait(seq)
            c2 = None
        elif self.relay:
            # lockstep (docs/INTERFACES.md): sensors first, carrying the nav the
            # tactical level handed over last tick and asking for the estimate;
            # then the sonar, carrying that estimate; the head command comes back
            # with the nav, if any, for the next sensors
            sensors_call = execution.send_request("sensors", attach=self._handed + _ESTIMATE_QUERY,
                                                  tick=tick, t=t, psi=psi, r=r, depth=sens["depth"],
                                                  gyro_valid=gyro_ok)
            c1 = clock()
            act = execution.wait_reply(sensors_call, serve=svc)
            c2 = clock()
            sonar_call = self.tactical.send_request("sonar", attach=sensors_call.attached, tick=tick, t=t,
                                                    ping_t=ping_t, ping_bearing=ping_bearing,
                                                    ping_range=ping_range, ping_psi=ping_psi)
            head = self.tactical.wait_reply(sonar_call, serve=svc)
            self._handed = sonar_call.attached
        else:
            # tick k's sonar and sensors go out together; the execution level handles
            # the sensors before any nav the sonar causes (docs/INTERFACES.md)
            sonar_call = self.tactical.send_request("sonar", tick=tick, t=t, ping_t=ping_t,
                                                    ping_bearing=ping_bearing, ping_range=ping_range,
                                                    ping_psi=ping_psi)
            sensors_call = execution.send_request("sensors", tick=tick, t=t, psi=psi, r=r, depth=sens["depth"],
                                                  gyro_valid=gyro_ok)
            c1 = clock()
            act = execution.wait_reply(sensors_call, serve=svc)
            c2 = clock()
            head = self.tactical.wait_reply(sonar_call, serve=svc)
        c3 = clock()
        if self.wall_first is None:
            self.wall_first = c3
        w.set_head(head["mode"], head["center"], head["width"], head["step"])
        truth = w.truth()
        # the row (t, phase, the truth's cells, the report's) made and written in one call
        self.telemetry.write(csv_line_mapped((t, act["phase"]), ((truth, _TRUTH_COLUMNS), (act, _REPORT_COLUMNS))))
        self.pings = w.step((act["v_ls"], act["v_rs"], act["v_blr"], act["v_slr"], act["v_vert"]))
        if self.pings:                  # the tick's sonar lines in one write
            _sonar_lines(self, self.pings)
        if w.contact_log:               # rare: the world touched a wall or the cylinder
            self.report_contacts()
        if self.view is not None:
            cells = (t, act["phase"], *_truth_cells(truth), *_report_cells(act))
            self.view.tick(self.tick, dict(zip(TELEMETRY_COLUMNS, cells)), head, self.pings)
        c4 = clock()
        self.wall_last = c4
        cost = self.cost_s
        if c2 is None:                  # the ring: one wait for both levels
            cost["ring"] += c3 - c1
        else:
            cost["execution"] += c2 - c1
            cost["tactical"] += c3 - c2
        cost["world"] += c4 - c3 + c1 - c0
        self.tick += 1
        self.check_end(head)

    def report_contacts(self) -> None:
        """The contact onsets of the tick just integrated: each one logged and
        sent to the tactical level (answered ``ok``)."""
        for c in self.world.take_contacts():
            self.contact_log.write(c.as_dict())
            self.tactical.wait_reply(self.tactical.send_request(
                "contact", t=c.t_s, body=c.body, obstacle=c.obstacle, speed=c.speed_m_per_s,
                impulse=c.impulse_N_s, X=c.X_m, Y=c.Y_m), serve=self.svc)

    def check_end(self, head: dict) -> None:
        """After a tick: stop when the head command says the mission is over, or
        at the run's time cap."""
        if head["end"]:
            self.stop("mission ended")
        elif self.max_sim_time_s is not None and self.world.t_s >= self.max_sim_time_s:
            self.stop(f"max_sim_time_s {self.max_sim_time_s} reached")

    def stop(self, reason: str) -> None:
        self.running = False
        self.ended = True
        self.reason = reason
        self.telemetry.flush()          # the run's last lines on disk now, not at close
        self.sonar_log.flush()
        n = max(1, self.tick)
        self.svc.log(f"stopped at t={self.world.t_s:.1f} s after {self.tick} ticks: {reason}; "
                     + ", ".join(f"{k} {1e6 * v / n:.0f} us/tick" for k, v in self.cost_s.items()))

    def run(self) -> None:
        next_wall = None
        while not self.svc.stopping:
            if not self.running:
                self.svc.poll(50)
                next_wall = None
                continue
            self.svc.poll(0)
            if not self.running:        # the poll stopped the run (a shutdown request): no tick more
                continue
            if self.mode == "realtime":
                now = time.monotonic()
                if next_wall is None:
                    next_wall = now
                if now < next_wall:
                    self.svc.poll(max(0, int((next_wall - now) * 1000)))
                    continue
                next_wall += self.world.dt_s / self.warp
            try:
                # the compiled loop (the tick's ``loop``) makes this turn's tick and
                # every next one whose turn would only poll(0) to no effect; 0: it
                # made none, step does
                fused = self.fused
                loop = None if fused is None else getattr(fused, "loop", None)
                if loop is None or not loop():
                    self.step()
            except (BridgeTimeout, BridgeRefused) as exc:
                self.stop(f"level stopped answering: {exc}")
            except WorldEnded as exc:
                self.stop(str(exc))
            except BridgeAborted:
                self.stop("shutdown requested during a tick")
        self.finish()
        self.svc.close()

    def finish(self) -> None:
        """Stop ticking (the world's thrusters are not driven any more) and flush every log."""
        self.running = False
        self._close_ring()
        self.telemetry.close()
        self.sonar_log.close()
        self.contact_log.close()
        for c in (self.tactical, self.execution):
            if c is not None:
                c.close()
        self.tactical = self.execution = None
        if self.view is not None:
            pub = self.view.pub
            self.svc.log(f"view: {pub.sent} ticks published, {pub.dropped} dropped")
            self.view.close()
            self.view = None


class ViewPublisher:
    """The world's ticks for an operator's view (view/): ``view_tick`` messages
    on a `bridge.viewpub.ViewPub` (a PUB socket that never blocks the tick:
    what the view cannot take is dropped, so every log is the same with or
    without it). Only made when a view is asked for."""

    def __init__(self, ctx, endpoints: str):
        from bridge.viewpub import ViewPub
        self.pub = ViewPub(ctx, endpoints)

    def tick(self, tick: int, row: dict, head: dict, pings: list) -> None:
        msg = {"type": "view_tick", "seq": tick, "tick": tick, "t": row["t"],
               "phase": row["phase"], "mode": row["mode"],
               "head_mode": head["mode"], "head_center": head["center"], "head_width": head["width"],
               "ping_t": [p[0] for p in pings], "ping_bearing": [p[1] for p in pings],
               "ping_range": [p[2] for p in pings]}
        for k in ("X", "Y", "psi", "r", "depth", "X_hat", "Y_hat", "X_com", "Y_com", "psi_com",
                  "v_ls", "v_rs", "v_blr", "v_slr", "v_vert"):
            msg[k] = row[k]
        self.pub.publish(msg)     # False: the view is behind, or a non-finite value: not shown

    def close(self) -> None:
        """Close the socket; its last ticks may take `ViewPub.LINGER_MS` to leave."""
        self.pub.close()


def _sonar_lines(ss: SimService, pings) -> None:
    """The tick's sonar lines in one write: `SimService.step`'s, and
    sim/_ringtick.c's for pings of an unusual shape (it writes the usual
    ones itself)."""
    rows = []                           # a loop, not a comprehension: no frame a tick
    for p in pings:
        rows.append((p[0], p[1], p[2], 1 if p[2] > 0 else 0))
    ss.sonar_log.write(csv_lines(rows))


def _load_ring_step():
    """`sim._ringtick.step` bound to this module's objects: the ring's usual
    tick of `SimService.step` in one C call; None (the Python lines) when
    not built, with ``PHOENIX_RING_COMPILED=0``, or without the compiled
    receive (bridge/oneway.py) or the compiled log lines (sim/csvrow.py)."""
    from . import csvrow
    if os.environ.get(_oneway.COMPILED_ENV, "1") == "0" or _oneway.receive is None or not csvrow.COMPILED:
        return None
    try:
        from . import _csvrow, _ringtick
    except ImportError:
        return None
    import math
    from bridge import client
    from bridge.service import Service as _Service
    _ringtick.init(sim_type=SimService, ring_wait=SimService._ring_wait, sender_type=Sender,
                   sender_send=Sender.send, service_type=_Service, handle_frames=_Service.handle_frames,
                   linelog_type=csvrow.LineLog, clock=_clock, monotonic=time.monotonic, isfinite=math.isfinite,
                   zmq_poll=wire.zmq_poll, recv=wire.recv_frames,
                   recv_c=wire._zmqio.recv_frames if wire._zmqio is not None else None,
                   oneway=_oneway, truth_cols=_TRUTH_COLUMNS,
                   report_cols=_REPORT_COLUMNS, sonar_lines=_sonar_lines, slice_ms=client.SERVE_SLICE_MS,
                   csv_api=_csvrow.C_API, t_s_prop=plain_t_s(), world_calls=compiled_calls())
    return _ringtick.step


#: `SimService.step`'s ring branch in one C call (`_load_ring_step`), or None
_ring_step = _load_ring_step()


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--scenario", default="paper_tank", help="name in sim/scenarios or a path")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="override a scenario key (dotted), value in TOML syntax")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--run-dir", required=True)
    ap.add_argument("--bind", default=DEFAULT_BIND, help="endpoint to bind (loopback by default)")
    ap.add_argument("--peer-timeout-s", type=float, default=PEER_TIMEOUT_S)
    ap.add_argument("--publish", default=None, metavar="ENDPOINT",
                    help="publish each tick (view_tick) to the operator's view listening there "
                         "(several: comma-separated)")
    args = ap.parse_args(argv)
    overrides = parse_overrides(args.set)
    scenario = load_scenario(args.scenario, overrides=overrides)
    world = World(scenario, args.seed)
    ss = SimService(world, args.run_dir, bind=args.bind, peer_timeout_s=args.peer_timeout_s,
                    publish=args.publish)
    ss.svc.install_signal_handlers(interrupt=True)
    ss.svc.announce()
    try:
        ss.run()
    finally:
        ss.finish()
        ss.svc.close()


if __name__ == "__main__":
    main()
