"""Start and stop the live view server (``python -m view.server live``) for a run.

Used by ``make mission VIEW=1`` (run/supervisor.py) and ``make console VIEW=1``
(tools/console.py): the server is started first, its SUB endpoint is handed
to the world and the execution level (``--publish``), its URL is printed.
"""

from __future__ import annotations

import queue
import subprocess
import sys
import threading
import time

#: Wall seconds to wait for the view server to say where it listens.
START_TIMEOUT_S = 30.0
#: Wall seconds a lockstep run waits for a page to open before it starts
#: anyway (a lockstep run is over in seconds: the page should see it from t = 0).
VIEWER_WAIT_S = 120.0
#: Wall seconds `LiveView.stop` waits for the server to exit after SIGTERM
#: before it kills it: above the server's own bounds at the end (its drain,
#: `view.server.DRAIN_MAX_S`, and its pages' last batches, `FINAL_MAX_S`).
STOP_TIMEOUT_S = 20.0


class ViewError(RuntimeError):
    """The view server did not start."""


class LiveView:
    """A running view server: `url`, `sub` (its SUB endpoint), `wait_viewer`, `stop`."""

    def __init__(self, scenario: str, overrides: list[str] | None = None, log_path: str | None = None):
        argv = [sys.executable, "-m", "view.server", "live", "--scenario", scenario]
        for o in overrides or []:
            argv += ["--set", o]
        self._log = open(log_path, "w", encoding="utf-8") if log_path else subprocess.DEVNULL
        self.proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=self._log, text=True)
        self._lines: queue.Queue = queue.Queue()
        threading.Thread(target=self._read, daemon=True).start()
        self.url = self.sub = ""
        deadline = time.monotonic() + START_TIMEOUT_S
        while not self.url:
            line = self._next(deadline)
            if line is None:
                self.stop()
                raise ViewError("the view server did not start" + (f" (see {log_path})" if log_path else ""))
            if line.startswith("VIEW url="):
                fields = dict(f.split("=", 1) for f in line.split()[1:])
                self.url, self.sub = fields["url"], fields["sub"]
        self.viewer = threading.Event()

    def _read(self) -> None:
        for line in self.proc.stdout:
            self._lines.put(line.strip())
        self._lines.put(None)

    def _next(self, deadline: float):
        try:
            return self._lines.get(timeout=max(0.0, deadline - time.monotonic()))
        except queue.Empty:
            return None

    def wait_viewer(self, timeout_s: float = VIEWER_WAIT_S) -> bool:
        """Wait until a page has connected (or ``timeout_s``); True if one did."""
        deadline = time.monotonic() + timeout_s
        while not self.viewer.is_set():
            line = self._next(deadline)
            if line is None:
                return False
            if line == "VIEW viewer":
                self.viewer.set()
        return True

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=STOP_TIMEOUT_S)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=5)
        if self._log is not subprocess.DEVNULL:
            self._log.close()
