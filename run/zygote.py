"""A fork server for the Python services: their modules imported once, a run's
services forked from it in a few milliseconds.

Why
---
The three Python services' start-up is a sizeable part of a short lockstep
run (mostly imports: numpy, pyzmq, the levels' modules). A campaign runs the
same three services hundreds of times, so a process that has imported their
modules once and forks a child per service makes that start-up nearly free
(docs/PERFORMANCE.md sections 6 and 11 have the measurements), without
reusing a service across runs (every run still gets fresh processes, fresh
state, fresh endpoints) and without any change to a level. `FREEZE_GC`
keeps a forked service's exit as fast as a ``python -m`` one's (without it,
the exit walks, and so copies, the pages it shares with the server).

What a child is
---------------
`Zygote.spawn` is the same contract as ``subprocess.Popen([sys.executable,
"-m", MODULE, *args], ...)`` as `run.launcher.Launcher.spawn` uses it:

- the child runs ``MODULE`` as ``__main__`` (``runpy.run_module``, as ``-m``
  does: `PRELOAD`'s service modules are imported in the server only for their
  dependencies and then dropped from ``sys.modules``, so the service's own
  module is executed afresh, once, as ``__main__``); ``sys.argv``, ``sys.path``,
  the environment (the server's, which must equal the launcher's: see
  `Zygote.accepts`), the working folder and the standard streams (rebuilt on
  the launcher's fds with CPython's own start-up rules) are what ``python -m``
  would have; it ends through the interpreter's normal finalisation (atexit,
  non-daemon threads, flushing), so its exit status is the one ``python -m``
  would return (-N for a signal N);
- it is the leader of its own session (``setsid``), as with
  ``start_new_session=True``;
- it asks for SIGTERM when its parent dies (``PR_SET_PDEATHSIG``). Its parent
  is the server, and the server asks for SIGKILL when *its* parent (the
  launcher's process) dies and exits when the launcher's end of the control
  socket closes: a launcher killed with SIGKILL still leaves no process
  behind, one hop later;
- it is pinned to the CPUs given (``sched_setaffinity``), or to the
  launcher's own CPUs when none are given (what a Popen child inherits);
- stdin, stdout and stderr are the fds the launcher passes (SCM_RIGHTS):
  /dev/null, the pipe the READY line is read from, ``<run_dir>/<name>.log``;
  every other fd is closed, as ``close_fds=True`` does;
- its exit status is known: the server watches each child through a pidfd,
  reads the status without reaping it (``waitid(WNOWAIT)``) and sends it;
  the child stays a zombie, so its pid (and process group) cannot be reused,
  until the launcher has seen the status (`ZygoteChild.poll`), exactly as
  with a Popen child that has not been waited for yet.

If the server itself dies, its children get SIGTERM (their parent died);
`ZygoteChild.poll` then reports `LOST_STATUS` once the child is gone, since
no process can learn that status any more.

Used by the local pool of `run.batch.run_many` (one server per worker,
pinned to the worker's CPU) and by `make mission` (one server per run,
`run.launcher.fork_server`); Dask runs start their services with
``python -m`` (`run.launcher`).

Forked services also run faster: they share the physical pages of what the
server imported, and in a lockstep run, whose processes take turns on one
CPU, that leaves more of the caches to each (docs/PERFORMANCE.md section 6).
"""

from __future__ import annotations

import io
import json
import os
import select
import signal
import socket
import subprocess
import sys
import threading
import time
import traceback

from run.children import set_death_signal

#: The modules the server imports before it forks anything (each one's
#: dependencies stay imported; the module itself is dropped, see the module
#: docstring). Only these modules are started through a server.
PRELOAD = ("sim.service", "tactical.service", "execution.service", "engine.inproc")
#: The folders (under the server's working folder) whose files the preloaded
#: modules are or read when imported (``bridge/schema.json``, ``config/``): a
#: server whose files changed on disk since it started is stale (`Zygote.stale`).
CODE_DIRS = ("bridge", "run", "common", "sim", "tactical", "execution", "engine", "view", "config")
#: After `PRELOAD`, move every object the server has into the collector's
#: permanent generation (``gc.freeze``), so that a child's collections (and
#: its exit) do not walk, and so copy, the pages it shares with the server.
FREEZE_GC = True
#: Default wait for the server to import `PRELOAD` and report ready, s.
READY_TIMEOUT_S = 30.0
#: Default wait for the server to answer a spawn request, s.
SPAWN_TIMEOUT_S = 10.0
#: Default wait for the server to exit once its control socket is closed, s.
CLOSE_TIMEOUT_S = 2.0
#: Largest control message, bytes (a spawn request carries the argv).
MAX_MSG_BYTES = 1 << 18
#: Exit status reported for a child whose server died before it: unknown.
LOST_STATUS = 255
#: Exit status of a child whose set-up after the fork failed (the traceback
#: is in its log), as a shell reports a command it could not run.
SETUP_FAILED_STATUS = 127


class ZygoteError(RuntimeError):
    """The server could not be started, or did not answer a request."""


def code_fingerprint(root: str, dirs=CODE_DIRS) -> tuple:
    """(path, mtime_ns, size) of every file under ``root``/``dirs`` (bytecode
    caches left out), sorted: what a server's code was when it started."""
    out = []
    for d in dirs:
        for base, subdirs, files in os.walk(os.path.join(root, d)):
            subdirs[:] = sorted(x for x in subdirs if x != "__pycache__")
            for f in files:
                path = os.path.join(base, f)
                try:
                    st = os.stat(path)
                except FileNotFoundError:       # removed while we walked: changed anyway
                    continue
                out.append((path, st.st_mtime_ns, st.st_size))
    return tuple(sorted(out))


# ---------------------------------------------------------------------------
# The server (python -m run.zygote --fd N --parent PID)
# ---------------------------------------------------------------------------

def _preload(modules) -> None:
    """Import ``modules`` for their dependencies, then forget the modules
    themselves, so that ``runpy`` runs each one afresh as ``__main__`` (and
    does not warn that it is already imported)."""
    import importlib
    for name in modules:
        importlib.import_module(name)
        del sys.modules[name]
        parent, _, child = name.rpartition(".")
        if parent and parent in sys.modules and getattr(sys.modules[parent], child, None) is not None:
            delattr(sys.modules[parent], child)


def _send(sock: socket.socket, msg: dict, fds=()) -> None:
    data = json.dumps(msg).encode()
    if fds:
        socket.send_fds(sock, [data], list(fds))
    else:
        sock.sendall(data)


def _exit_status(pid: int) -> int:
    """The exit status of the dead child ``pid`` (Popen's convention), without reaping it."""
    info = os.waitid(os.P_PID, pid, os.WEXITED | os.WNOWAIT)
    if info is None:                  # not dead after all (cannot happen after the pidfd fired)
        raise ChildProcessError(pid)
    if info.si_code == os.CLD_EXITED:
        return info.si_status
    return -info.si_status            # CLD_KILLED, CLD_DUMPED


class _ChildJob:
    """What a forked child runs once the server's loop is left behind."""

    def __init__(self, module: str, args: list[str]):
        self.module, self.args = module, args

    def run(self):
        import runpy
        sys.argv = [self.module, *self.args]        # [0] is replaced by the module's path
        runpy.run_module(self.module, run_name="__main__", alter_sys=True)
        return 0


def _rebuild_stdio() -> None:
    """New ``sys.stdin/stdout/stderr`` on fds 0-2, made as CPython makes them
    at start-up (``create_stdio``): same encodings and error handlers as this
    interpreter's, buffering by ``-u``/PYTHONUNBUFFERED (read off this
    interpreter's own stdout, which start-up made write-through exactly
    then) and by isatty."""
    buffered = not (sys.stdout.write_through if sys.stdout else bool(os.environ.get("PYTHONUNBUFFERED")))
    enc = {"in": sys.stdin.encoding if sys.stdin else "utf-8",
           "out": sys.stdout.encoding if sys.stdout else "utf-8",
           "err": sys.stderr.encoding if sys.stderr else "utf-8"}
    err = {"in": sys.stdin.errors if sys.stdin else "strict",
           "out": sys.stdout.errors if sys.stdout else "strict",
           "err": sys.stderr.errors if sys.stderr else "backslashreplace"}

    def make(fd, key, name, write):
        buffering = 0 if (write and not buffered) else -1
        buf = io.open(fd, "wb" if write else "rb", buffering, closefd=False)
        raw = buf if buffering == 0 else buf.raw
        raw.name = name
        line = buffered and (raw.isatty() or fd == 2)
        stream = io.TextIOWrapper(buf, encoding=enc[key], errors=err[key], newline="\n",
                                  line_buffering=line, write_through=not buffered)
        stream.mode = "w" if write else "r"
        return stream
    sys.stdin = sys.__stdin__ = make(0, "in", "<stdin>", False)
    sys.stdout = sys.__stdout__ = make(1, "out", "<stdout>", True)
    sys.stderr = sys.__stderr__ = make(2, "err", "<stderr>", True)


def _become_child(server_pid: int, sock: socket.socket, req: dict, fds: list[int]) -> _ChildJob:
    """In the forked child: the launcher's process properties, then the job."""
    try:
        sock.detach()                 # the fd itself goes with closerange below
        os.setsid()
        set_death_signal(signal.SIGTERM)
        if os.getppid() != server_pid:          # the server died before prctl
            os.kill(os.getpid(), signal.SIGTERM)
        os.sched_setaffinity(0, set(req["cpus"]))
        for target, fd in zip((0, 1, 2), fds):
            os.dup2(fd, target)
        os.closerange(3, os.sysconf("SC_OPEN_MAX") if hasattr(os, "sysconf") else 65536)
        os.chdir(req["cwd"])
        _rebuild_stdio()
        return _ChildJob(req["module"], list(req["args"]))
    except BaseException:             # noqa: BLE001 - nothing of the server may run on in a child
        try:
            os.write(2, traceback.format_exc().encode())
        finally:
            os._exit(SETUP_FAILED_STATUS)


def serve(sock: socket.socket, modules=PRELOAD) -> _ChildJob | None:
    """The server's loop: fork children on request, report their exits.

    Only a module of ``modules`` (the preloaded ones) is ever run; a request
    for any other is refused. Returns None in the server when the launcher
    closed the control socket, and a `_ChildJob` in each forked child (which
    then runs it and exits through the interpreter's normal finalisation).
    """
    modules = frozenset(modules)
    me = os.getpid()
    watched: dict[int, int] = {}      # pidfd -> pid
    poller = select.poll()            # holds no fd of its own (a forked child must not own one)
    poller.register(sock.fileno(), select.POLLIN)
    while True:
        for fd, _ev in poller.poll():
            if fd != sock.fileno():
                pid = watched.pop(fd)
                poller.unregister(fd)
                os.close(fd)
                _send(sock, {"op": "exit", "pid": pid, "status": _exit_status(pid)})
                continue
            data, fds, _flags, _addr = socket.recv_fds(sock, MAX_MSG_BYTES, 3)
            if not data:
                return None           # the launcher is gone or done
            req = json.loads(data)
            if req["op"] == "release":
                try:
                    os.waitpid(req["pid"], 0)
                except ChildProcessError:
                    pass
                continue
            if req["op"] != "spawn" or len(fds) != 3 or req.get("module") not in modules:
                for f in fds:
                    os.close(f)
                _send(sock, {"op": "error", "error": f"bad request {req.get('op')!r} of module "
                                                    f"{req.get('module')!r} with {len(fds)} fds"})
                continue
            for s in (sys.stdout, sys.stderr):
                s.flush()
            try:
                pid = os.fork()
            except OSError as exc:
                for f in fds:
                    os.close(f)
                _send(sock, {"op": "error", "error": f"fork failed: {exc}"})
                continue
            if pid == 0:
                return _become_child(me, sock, req, fds)
            for f in fds:
                os.close(f)
            pidfd = os.pidfd_open(pid)
            watched[pidfd] = pid
            poller.register(pidfd, select.POLLIN)
            _send(sock, {"op": "spawned", "pid": pid})


def main(argv=None):
    import argparse
    ap = argparse.ArgumentParser(description="fork server of the Python services (run/zygote.py)")
    ap.add_argument("--fd", type=int, required=True, help="the control socket (inherited)")
    ap.add_argument("--parent", type=int, required=True, help="the launcher's pid")
    ap.add_argument("--preload", default=",".join(PRELOAD), help="modules to import first")
    args = ap.parse_args(argv)
    if os.getppid() != args.parent:   # the launcher died before our prctl took hold
        return 1
    sock = socket.socket(fileno=args.fd)
    try:
        _preload([m for m in args.preload.split(",") if m])
    except Exception:                 # noqa: BLE001 - tell the launcher why, then stop
        _send(sock, {"op": "error", "error": traceback.format_exc()})
        return 1
    if FREEZE_GC:
        import gc
        gc.collect()
        gc.freeze()
    _send(sock, {"op": "ready", "pid": os.getpid(), "preload": args.preload.split(",")})
    job = serve(sock, [m for m in args.preload.split(",") if m])
    if job is None:
        sock.close()
        return 0
    return job.run()                  # in a child: the service, as python -m would run it


# ---------------------------------------------------------------------------
# The launcher's side
# ---------------------------------------------------------------------------

class ZygoteChild:
    """A process forked by a `Zygote`: the part of ``subprocess.Popen`` the
    launcher uses (``pid``, ``stdout``, ``returncode``, ``poll``, ``wait``).

    Parameters
    ----------
    zygote : Zygote
        The server that forked it.
    pid : int
        Its pid (the leader of its own session and process group).
    args : list of str
        The argv it stands for (``python -m MODULE ...``).
    stdout : file or None
        The read end of its stdout pipe, if one was asked for.
    """

    def __init__(self, zygote: "Zygote", pid: int, args: list[str], stdout=None):
        self.zygote, self.pid, self.args, self.stdout = zygote, pid, args, stdout
        self.returncode: int | None = None
        try:
            self._pidfd = os.pidfd_open(pid)   # for a server that dies first
        except OSError:
            self._pidfd = None

    def poll(self) -> int | None:
        """The exit status if the process has ended, else None (never blocks)."""
        if self.returncode is None:
            self._settle(self.zygote._status_of(self.pid, timeout_s=0.0))
        return self.returncode

    def wait(self, timeout: float | None = None) -> int:
        """Wait for the process to end; return its exit status.

        Raises
        ------
        subprocess.TimeoutExpired
            ``timeout`` seconds passed first.
        """
        deadline = None if timeout is None else time.monotonic() + timeout
        while self.returncode is None:
            left = None if deadline is None else deadline - time.monotonic()
            if left is not None and left <= 0:
                raise subprocess.TimeoutExpired(self.args, timeout)
            self._settle(self.zygote._status_of(self.pid, timeout_s=0.05 if left is None else min(left, 0.05)))
        return self.returncode

    def _settle(self, status) -> None:
        if status is None and self.zygote.lost and self._gone():
            status = LOST_STATUS
        if status is not None:
            self.returncode = status
            if self._pidfd is not None:
                os.close(self._pidfd)
                self._pidfd = None

    def _gone(self) -> bool:
        if self._pidfd is None:
            return True
        r, _, _ = select.select([self._pidfd], [], [], 0)
        return bool(r)

    def __del__(self):
        if getattr(self, "_pidfd", None) is not None:
            try:
                os.close(self._pidfd)
            except OSError:
                pass


class Zygote:
    """A fork server started by (and dying with) this process.

    The server's death signal is tied, as every ``PR_SET_PDEATHSIG``, to the
    *thread* that started it: make it in a thread that outlives its use (the
    main thread of a pool worker, or the thread of a serial loop).

    The server holds the code as it was when it started. A ``python -m``
    child reads every file when it starts, so a file of `CODE_DIRS` edited
    since makes the server stale (`stale`): it accepts no more children (they
    get Popen, with the code on disk) and a pool replaces it before its next
    run (`run.batch`). A run therefore never mixes two versions of the code.

    Parameters
    ----------
    env : dict
        The server's environment, hence its children's (the launcher's
        children's environment: `run.children.child_env`).
    cwd : str
        The server's working folder (``sys.path[0]`` of ``python -m``).
    cpus : set of int, optional
        CPUs the server itself runs on (None: this process's).
    preload : tuple of str
        Modules imported before any fork (default `PRELOAD`); only these can
        be spawned.
    stderr : file or int, optional
        The server's own standard error (default: this process's).
    ready_timeout_s : float
        Wait for the server to report ready (default `READY_TIMEOUT_S`).
    code_dirs : tuple of str
        Folders (relative to ``cwd``, or absolute) whose files make the server
        stale when they change (default `CODE_DIRS`).

    Raises
    ------
    ZygoteError
        The server did not start or failed to import `preload`.
    """

    def __init__(self, env: dict, cwd: str, cpus: set[int] | None = None, preload: tuple = PRELOAD,
                 stderr=None, ready_timeout_s: float = READY_TIMEOUT_S, code_dirs: tuple = CODE_DIRS):
        self.env, self.cwd, self.preload = dict(env), cwd, tuple(preload)
        self.cpus = set(cpus) if cpus else None
        self.code_dirs = tuple(code_dirs)
        self.fingerprint = code_fingerprint(cwd, self.code_dirs)    # before the server imports anything
        self.executable = sys.executable
        self.lost = False
        self._lock = threading.RLock()
        self._exits: dict[int, int] = {}
        self._replies: list[dict] = []
        mine, theirs = socket.socketpair(socket.AF_UNIX, socket.SOCK_SEQPACKET)
        self._sock = mine
        parent = os.getpid()
        pin = set(cpus) if cpus else None

        def setup():                  # in the server, before exec
            set_death_signal(signal.SIGKILL)
            if pin:
                os.sched_setaffinity(0, pin)
        try:
            self.proc = subprocess.Popen(
                [self.executable, "-m", "run.zygote", "--fd", str(theirs.fileno()), "--parent", str(parent),
                 "--preload", ",".join(self.preload)],
                pass_fds=(theirs.fileno(),), stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                stderr=stderr, cwd=cwd, env=self.env, start_new_session=True, preexec_fn=setup)
        finally:
            theirs.close()
        msg = self._next_reply(ready_timeout_s)
        if msg.get("op") != "ready":
            self.close()
            raise ZygoteError(f"fork server did not start: {msg.get('error', msg)}")
        self.pid = msg["pid"]

    # -- requests ---------------------------------------------------------
    def stale(self) -> bool:
        """Whether a file of ``code_dirs`` changed since the server started."""
        return code_fingerprint(self.cwd, self.code_dirs) != self.fingerprint

    def usable(self) -> bool:
        """The server is alive and not `stale`."""
        return not self.lost and self.proc.poll() is None and not self.stale()

    def accepts(self, argv: list[str], env: dict) -> bool:
        """Whether ``argv`` (``[python, "-m", MODULE, ...]``) with ``env`` is a
        child this server starts exactly as ``python -m`` would: the same
        interpreter, a preloaded module, the same environment, the same code
        (`usable`)."""
        return (len(argv) >= 3 and argv[0] == self.executable and argv[1] == "-m"
                and argv[2] in self.preload and env == self.env and self.usable())

    def spawn(self, argv: list[str], stdout=subprocess.PIPE, stderr=None, cwd: str | None = None,
              cpus: set[int] | None = None, timeout_s: float = SPAWN_TIMEOUT_S) -> ZygoteChild:
        """Fork ``python -m MODULE args`` (see `accepts`).

        Parameters
        ----------
        argv : list of str
            ``[sys.executable, "-m", MODULE, *args]``.
        stdout : subprocess.PIPE or subprocess.DEVNULL
            A pipe (read it through ``child.stdout``) or /dev/null.
        stderr : file or int
            Where its standard error goes (an open file or an fd); None: /dev/null.
        cwd : str, optional
            Its working folder (default: the server's).
        cpus : set of int, optional
            CPUs it is pinned to; None: this process's own CPUs.

        Raises
        ------
        ZygoteError
            The server refused, failed or did not answer in ``timeout_s``.
        """
        devnull = os.open(os.devnull, os.O_RDWR)
        read_end = out_fd = None
        try:
            if stdout == subprocess.PIPE:
                read_end, out_fd = os.pipe()
            err_fd = devnull if stderr is None else (stderr if isinstance(stderr, int) else stderr.fileno())
            req = {"op": "spawn", "module": argv[2], "args": list(argv[3:]), "cwd": cwd or self.cwd,
                   "cpus": sorted(cpus) if cpus else sorted(os.sched_getaffinity(0))}
            with self._lock:
                try:
                    if self._sock is None:
                        raise OSError("closed")
                    _send(self._sock, req, fds=(devnull, devnull if out_fd is None else out_fd, err_fd))
                except OSError as exc:
                    self.lost = True
                    msg = {"op": "error", "error": f"fork server gone: {exc}"}
                else:
                    msg = self._next_reply(timeout_s)
        except BaseException:
            if read_end is not None:
                os.close(read_end)
            raise
        finally:
            os.close(devnull)
            if out_fd is not None:
                os.close(out_fd)
        if msg.get("op") != "spawned":
            if read_end is not None:
                os.close(read_end)
            raise ZygoteError(f"fork server: {msg.get('error', msg)}")
        out = open(read_end, "rb", buffering=0) if read_end is not None else None
        return ZygoteChild(self, msg["pid"], list(argv), stdout=out)

    def close(self, timeout_s: float = CLOSE_TIMEOUT_S) -> int | None:
        """Close the control socket: the server exits (its children, if any,
        get SIGTERM); wait for it, SIGKILL after ``timeout_s``. Returns its
        exit status."""
        with self._lock:
            if self._sock is not None:
                self._sock.close()
                self._sock = None
            self.lost = True
        try:
            return self.proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            return self.proc.wait()

    # -- messages ---------------------------------------------------------
    def _pump(self, timeout_s: float) -> None:
        """Read every control message available within ``timeout_s``."""
        if self._sock is None:
            return
        fd = self._sock.fileno()
        wait = timeout_s
        while True:
            r, _, _ = select.select([fd], [], [], wait)
            if not r:
                return
            try:
                data = self._sock.recv(MAX_MSG_BYTES)
            except OSError:
                data = b""
            if not data:
                self.lost = True
                return
            msg = json.loads(data)
            if msg.get("op") == "exit":
                self._exits[msg["pid"]] = msg["status"]
            else:
                self._replies.append(msg)
            wait = 0.0

    def _next_reply(self, timeout_s: float) -> dict:
        deadline = time.monotonic() + timeout_s
        with self._lock:
            while not self._replies:
                left = deadline - time.monotonic()
                if self.lost or left <= 0:
                    why = "exited" if self.lost else f"did not answer in {timeout_s} s"
                    code = self.proc.poll() if hasattr(self, "proc") else None
                    return {"op": "error", "error": f"fork server {why}"
                            + (f" (status {code})" if code is not None else "")}
                self._pump(min(left, 0.1))
            return self._replies.pop(0)

    def _status_of(self, pid: int, timeout_s: float) -> int | None:
        """``pid``'s exit status once reported (the zombie is then released)."""
        with self._lock:
            if pid not in self._exits:
                self._pump(timeout_s)
            if pid not in self._exits:
                return None
            status = self._exits.pop(pid)
            if self._sock is not None:
                try:
                    _send(self._sock, {"op": "release", "pid": pid})
                except OSError:
                    self.lost = True
            return status


if __name__ == "__main__":
    sys.exit(main())
