"""Start the processes of one run, learn their endpoints, stop them all.

`Launcher` starts each service in its own session (so a Ctrl-C at the
terminal reaches only the launcher, which then stops the children in order),
reads the ``READY <endpoint>`` line every service prints once bound, pings it
until it answers, records the endpoints in ``endpoints.json`` and, on exit, on
error and on SIGINT/SIGTERM, stops every process it started: ``shutdown``
request first, then SIGTERM, then SIGKILL. Each child also asks the kernel
for SIGTERM when the launcher dies, so even a launcher killed with SIGKILL
leaves no process behind. Each child's standard error goes to
``<run_dir>/<name>.log``.

A process may install a fork server (`use_zygote`, `run.zygote`): every
Launcher of that process then forks the Python services it starts
(``python -m`` of a module the server preloaded, with the server's
environment) from the server instead of starting a new interpreter, with the
same session, pinning, fds, logs and exit statuses (a forked child's death
signal is on the server, and the server's SIGKILL on the launcher's process,
so nothing outlives a killed launcher either); anything else (the strategic
level, another environment) is started with Popen as always, and so is a
service the server fails to fork. The local campaign and regression pool
does this (`run.batch`), and so does ``make mission`` (`fork_server`, one
server per run).
"""

from __future__ import annotations

import contextlib
import json
import os
import select
import signal
import subprocess
import sys
import time

from .children import child_env, die_with_parent
from bridge.client import BridgeRefused, BridgeTimeout, Client

#: Default wait for a service's READY line, s (Python start-up and imports).
READY_TIMEOUT_S = 20.0
#: Default grace period between shutdown request, SIGTERM and SIGKILL, s.
STOP_GRACE_S = 2.0
#: The fork server every Launcher of this process uses (`use_zygote`).
_ZYGOTE = None
#: ``Launcher(zygote=...)`` default: the one installed with `use_zygote`, if any.
INSTALLED = "installed"


def use_zygote(zygote) -> None:
    """Install ``zygote`` (a `run.zygote.Zygote`, or None to remove it) for
    every Launcher this process makes from now on."""
    global _ZYGOTE
    _ZYGOTE = zygote


def installed_zygote():
    """The fork server installed with `use_zygote`, or None."""
    return _ZYGOTE


@contextlib.contextmanager
def fork_server(cpus: set[int] | None = None, stderr=None):
    """A fork server (`run.zygote`) installed for this process's launchers
    while the ``with`` block runs; yields it, or None when one is installed
    already (it is used) or it could not start (the services then start with
    ``python -m``, and the reason goes to ``stderr``). Closed at the end.

    Besides a cheaper start-up, services forked from one server share the
    pages of the modules it imported, and a lockstep run, whose processes take
    turns on one CPU, runs faster for it (docs/PERFORMANCE.md).
    """
    if installed_zygote() is not None:
        yield None
        return
    from .zygote import Zygote, ZygoteError
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    try:
        z = Zygote(child_env(root), root, cpus=cpus, stderr=stderr)
    except (ZygoteError, OSError) as exc:
        print(f"no fork server ({exc}); starting the services with python -m",
              file=stderr if stderr is not None else sys.stderr, flush=True)
        yield None
        return
    use_zygote(z)
    try:
        yield z
    finally:
        if installed_zygote() is z:
            use_zygote(None)
        z.close()


class LaunchError(RuntimeError):
    """A service could not be started or did not answer."""


class Launcher:
    """The processes of one run.

    Parameters
    ----------
    run_dir : str
        The run folder (logs and ``endpoints.json`` go there).
    env : dict, optional
        Environment for the children (default: this process's, with the
        repository on ``PYTHONPATH``).
    cpus : set of int, optional
        CPUs every child is pinned to (`run.placement`); None: not pinned.
        The launcher itself is not pinned.
    zygote : run.zygote.Zygote or None, optional
        Fork server for the Python services it accepts (`Zygote.accepts`);
        default `INSTALLED` (the one of `use_zygote`, if any); None: none.
    """

    def __init__(self, run_dir: str, env: dict | None = None, cpus: set[int] | None = None,
                 zygote=INSTALLED):
        self.run_dir = run_dir
        self.cpus = set(cpus) if cpus else None
        self.root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
        self.env = child_env(self.root) if env is None else env
        self.zygote = _ZYGOTE if zygote is INSTALLED else zygote
        self.procs: dict[str, subprocess.Popen] = {}
        self.endpoints: dict[str, str] = {}
        self._logs = {}

    # -- starting ---------------------------------------------------------
    def spawn(self, name: str, argv: list[str], stdout=subprocess.PIPE) -> subprocess.Popen:
        """Start a child process in its own session, stderr to ``name.log``
        (forked by the fork server if it accepts ``argv``, else Popen)."""
        log = open(os.path.join(self.run_dir, f"{name}.log"), "w", encoding="utf-8")
        self._logs[name] = log
        proc = None
        if self.zygote is not None and self.zygote.accepts(argv, self.env):
            from .zygote import ZygoteError
            try:
                proc = self.zygote.spawn(argv, stdout=stdout, stderr=log, cwd=self.root, cpus=self.cpus)
            except ZygoteError as exc:      # the run goes on with a new interpreter
                print(f"launcher: {name} not forked ({exc}); starting python -m", file=sys.stderr)
        if proc is None:
            proc = subprocess.Popen(argv, stdout=stdout, stderr=log, stdin=subprocess.DEVNULL,
                                    cwd=self.root, env=self.env, start_new_session=True, text=True,
                                    preexec_fn=self._child_setup)
        self.procs[name] = proc
        return proc

    def _child_setup(self) -> None:
        """In the child, before exec: die with the launcher; pin to `cpus`."""
        die_with_parent()        # SIGTERM when the launcher dies (even by SIGKILL)
        if self.cpus:
            os.sched_setaffinity(0, self.cpus)

    def start_services(self, specs: dict[str, list[str]], timeout_s: float = READY_TIMEOUT_S) -> dict:
        """Start several services at once and wait for each one's READY line.

        Parameters
        ----------
        specs : dict
            name -> argv (each prints ``READY <endpoint>`` when bound; a
            process that serves several names them after it, ``READY <endpoint>
            NAME=<endpoint> ...``, each recorded in `endpoints` too).

        Returns
        -------
        dict
            name -> endpoint.
        """
        for name, argv in specs.items():
            self.spawn(name, argv)
        deadline = time.monotonic() + timeout_s
        waiting = {self.procs[n].stdout.fileno(): n for n in specs}
        partial = {n: "" for n in specs}
        while waiting:
            left = deadline - time.monotonic()
            if left <= 0:
                raise LaunchError(f"{', '.join(waiting.values())} did not report READY in {timeout_s} s")
            ready, _, _ = select.select(list(waiting), [], [], min(left, 0.2))
            for fd in ready:
                name = waiting[fd]
                chunk = os.read(fd, 4096).decode()
                if not chunk:
                    code = self.procs[name].wait()
                    raise LaunchError(f"{name} exited with status {code} before READY; "
                                      f"see {name}.log: {self.tail_log(name)}")
                partial[name] += chunk
                if "\n" in partial[name]:
                    line = partial[name].split("\n", 1)[0]
                    if not line.startswith("READY "):
                        raise LaunchError(f"{name} printed {line!r} instead of READY")
                    words = line.split()
                    self.endpoints[name] = words[1]
                    # a process that serves several (engine.inproc): READY <ep> NAME=<ep> ...
                    self.endpoints.update(w.split("=", 1) for w in words[2:] if "=" in w)
                    del waiting[fd]
        for name in specs:
            self.ping(name)
        self.write_endpoints()
        return {n: self.endpoints[n] for n in specs}

    def ping(self, name: str, timeout_s: float = 2.0, retries: int = 2) -> dict:
        """Ping a started service; raise `LaunchError` if it does not answer."""
        try:
            with Client(self.endpoints[name], timeout_s=timeout_s, retries=retries) as c:
                return c.request("ping")
        except (BridgeTimeout, BridgeRefused) as exc:
            raise LaunchError(f"{name} does not answer ping: {exc}") from None

    def request(self, name: str, msg_type: str, timeout_s: float = 5.0, **fields) -> dict:
        """One request to a started service."""
        with Client(self.endpoints[name], timeout_s=timeout_s, retries=0) as c:
            return c.request(msg_type, **fields)

    def write_endpoints(self) -> None:
        """``endpoints.json``: each service's endpoint, each process's pid, and
        the fork server's pid for each process it forked (``forked_by``)."""
        path = os.path.join(self.run_dir, "endpoints.json")
        with open(path, "w", encoding="utf-8") as fh:
            json.dump({"endpoints": self.endpoints,
                       "pids": {n: p.pid for n, p in self.procs.items()},
                       "forked_by": {n: p.zygote.pid for n, p in self.procs.items() if hasattr(p, "zygote")}},
                      fh, indent=2)

    def tail_log(self, name: str, lines: int = 5) -> str:
        try:
            with open(os.path.join(self.run_dir, f"{name}.log"), encoding="utf-8") as fh:
                return " | ".join(fh.read().strip().splitlines()[-lines:])
        except OSError:
            return ""

    # -- stopping ---------------------------------------------------------
    def alive(self) -> dict[str, bool]:
        return {n: p.poll() is None for n, p in self.procs.items()}

    def stop_all(self, grace_s: float = STOP_GRACE_S) -> dict[str, int]:
        """Stop every child: shutdown request, then SIGTERM, then SIGKILL.

        Returns
        -------
        dict
            name -> exit status.
        """
        for name, proc in self.procs.items():
            if proc.poll() is None and name in self.endpoints:
                try:
                    with Client(self.endpoints[name], timeout_s=0.5, retries=0) as c:
                        c.request("shutdown")
                except (BridgeTimeout, BridgeRefused):
                    pass
        deadline = time.monotonic() + grace_s
        for sig in (signal.SIGTERM, signal.SIGKILL):
            for proc in self.procs.values():
                while proc.poll() is None and time.monotonic() < deadline:
                    time.sleep(0.01)
            for proc in self.procs.values():
                if proc.poll() is None:
                    try:
                        os.killpg(proc.pid, sig)
                    except ProcessLookupError:
                        pass
            deadline = time.monotonic() + grace_s
        codes = {}
        for name, proc in self.procs.items():
            codes[name] = proc.wait()
            if proc.stdout:
                proc.stdout.close()
        for log in self._logs.values():
            log.close()
        return codes


def install_stop_signals() -> None:
    """Turn SIGTERM into KeyboardInterrupt so that ``finally`` blocks run."""
    def _raise(signum, frame):
        raise KeyboardInterrupt(f"signal {signum}")
    signal.signal(signal.SIGTERM, _raise)
    if sys.platform != "win32":
        signal.signal(signal.SIGHUP, _raise)
