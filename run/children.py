"""How the processes that a run starts are set up: their environment and
their death signal. Shared by the launcher (`run.launcher`), the fork
server (`run.zygote`) and the tests' helpers (`run.testing`)."""

from __future__ import annotations

import os
import signal

#: prctl option: signal to receive when the parent dies (linux/prctl.h).
PR_SET_PDEATHSIG = 1
#: The repository this package is in.
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def child_env(root: str | None = None) -> dict:
    """This process's environment with the repository (``root``, default
    `ROOT`) first on ``PYTHONPATH``."""
    env = dict(os.environ)
    env["PYTHONPATH"] = (root or ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    return env


def set_death_signal(sig: int) -> None:
    """Ask the kernel to send this process ``sig`` when its parent dies
    (``PR_SET_PDEATHSIG``, Linux).

    Raises
    ------
    OSError
        The call failed or is not available (not Linux).
    """
    import ctypes
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        prctl = libc.prctl
    except (OSError, AttributeError) as exc:
        raise OSError(f"prctl is not available: {exc}") from None
    if prctl(PR_SET_PDEATHSIG, int(sig), 0, 0, 0) != 0:
        raise OSError(ctypes.get_errno(), "prctl(PR_SET_PDEATHSIG) failed")


def die_with_parent(sig: int = signal.SIGTERM) -> None:
    """`set_death_signal` where it works; elsewhere nothing (the launcher's
    own clean-up still stops the process)."""
    try:
        set_death_signal(sig)
    except OSError:
        pass
