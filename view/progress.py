"""A one-line progress display of a running mission, from the run's own messages.

`Progress` binds a ZeroMQ SUB socket that the world and the execution level
publish to (``--publish``, the same ``view_tick``/``view_fix`` messages as the
web view) and prints, on a terminal, one line rewritten in place:

    t   123.4 s  pose2        to set-point  0.42 m  fixes 17

When the output is not a terminal it prints plain lines instead: one at each
phase change and one every `PLAIN_PERIOD_S`.
"""

from __future__ import annotations

import math
import sys
import threading
import time

#: Wall seconds between rewrites of the line on a terminal.
TTY_PERIOD_S = 0.25
#: Wall seconds between plain lines when the output is not a terminal.
PLAIN_PERIOD_S = 10.0


def progress_line(t: float, phase: str, dist_m: float | None, fixes: int) -> str:
    """The progress text: simulated time (s), phase, distance to the set-point (m), fixes."""
    d = "-" if dist_m is None or not math.isfinite(dist_m) else f"{dist_m:.2f} m"
    return f"t {t:7.1f} s  {phase or '(before the start)':<12} to set-point {d:>7}  fixes {fixes}"


class Progress:
    """Receives the run's messages in a thread and prints the progress line."""

    def __init__(self, out=None, endpoint: str = "tcp://127.0.0.1:*"):
        import zmq
        self.out = out or sys.stdout
        self.tty = bool(getattr(self.out, "isatty", lambda: False)())
        self._zmq = zmq
        self.sock = zmq.Context.instance().socket(zmq.SUB)
        self.sock.setsockopt(zmq.LINGER, 0)
        self.sock.setsockopt(zmq.SUBSCRIBE, b"")
        self.sock.bind(endpoint)
        self.endpoint = self.sock.getsockopt_string(zmq.LAST_ENDPOINT)
        self.t, self.phase, self.dist, self.fixes = 0.0, "", None, 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="progress", daemon=True)
        self._printed = False

    def start(self) -> "Progress":
        self._thread.start()
        return self

    def take(self, msg: dict) -> bool:
        """One message; True when the phase changed."""
        if msg["type"] == "view_fix":
            self.fixes += 1
            return False
        if msg["type"] != "view_tick":       # the tactical level's plans and phases: not shown here
            return False
        self.t = msg["t"]
        moving = msg["mode"] == "hold"        # a horizontal set-point in force
        self.dist = math.hypot(msg["X_com"] - msg["X"], msg["Y_com"] - msg["Y"]) if moving else None
        changed = msg["phase"] != self.phase
        self.phase = msg["phase"]
        return changed

    def _emit(self) -> None:
        line = progress_line(self.t, self.phase, self.dist, self.fixes)
        if self.tty:
            self.out.write("\r" + line + "\x1b[K")
        else:
            self.out.write(line + "\n")
        self.out.flush()
        self._printed = True

    def _run(self) -> None:
        from bridge.schema import SchemaError, decode
        zmq = self._zmq
        poller = zmq.Poller()
        poller.register(self.sock, zmq.POLLIN)
        period = TTY_PERIOD_S if self.tty else PLAIN_PERIOD_S
        next_emit = time.monotonic() + period
        while not self._stop.is_set():
            changed = False
            if poller.poll(50):
                while True:
                    try:
                        data = self.sock.recv(zmq.NOBLOCK)
                    except zmq.Again:
                        break
                    try:
                        changed |= self.take(decode(data))
                    except SchemaError:
                        continue
            now = time.monotonic()
            if now >= next_emit or (changed and not self.tty):
                self._emit()
                next_emit = now + period

    def stop(self) -> None:
        """Stop the thread; end the terminal line so that what follows starts afresh."""
        self._stop.set()
        if self._thread.ident is not None:      # started
            self._thread.join(timeout=5)
        self.sock.close(0)
        if self.tty and self._printed:
            self.out.write("\n")
            self.out.flush()
