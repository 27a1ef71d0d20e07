"""Process utilities: how worker processes start, how many CPUs to use, and their lifetime."""

from __future__ import annotations

import os
import sys
import threading
import time
from multiprocessing import get_all_start_methods, get_context
from multiprocessing.context import BaseContext

#: ``prctl`` option: the signal a process gets when its parent dies (Linux).
_PR_SET_PDEATHSIG = 1


def process_context() -> BaseContext:
    """How worker processes start: ``fork`` where the platform has it, else ``spawn``.

    Forking is fast and shares the parent's imported modules; the CLI keeps its
    process free of threads (no progress-refresh thread) so that forking is safe.
    """
    methods = get_all_start_methods()
    return get_context("fork" if "fork" in methods else "spawn")


def default_workers() -> int:
    """Processes to use by default: the CPUs this process may run on."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not on Linux
        return max(1, os.cpu_count() or 1)


def _set_parent_death_signal() -> bool:
    """Ask Linux to SIGKILL this process when its parent dies; False where unavailable."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        import ctypes
        import signal

        libc = ctypes.CDLL(None, use_errno=True)
        return int(libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)) == 0
    except (OSError, AttributeError):  # pragma: no cover - no libc / no prctl
        return False


def _watch_parent(parent: int, interval: float) -> None:  # pragma: no cover - not Linux
    while os.getppid() == parent:
        time.sleep(interval)
    os._exit(1)


def die_with_parent(parent: int | None = None, interval: float = 0.5) -> None:
    """Make this (worker) process end when its parent process ends, however it ends.

    Call it first thing in a worker process. On Linux the kernel kills the worker
    with SIGKILL the moment its parent dies (``prctl(PR_SET_PDEATHSIG)``), even by
    ``kill -9``; elsewhere a daemon thread polls the parent's pid every
    ``interval`` seconds and ends the process once it has changed.

    Args:
        parent: pid of the process that started this one (``os.getpid()`` taken in
            the parent before it forked). If the parent died before this call, the
            worker has already been re-parented and ends at once. Default: the
            current parent.
        interval: seconds between the watchdog thread's polls (not on Linux).
    """
    expected = os.getppid() if parent is None else parent
    if not _set_parent_death_signal():  # pragma: no cover - not Linux
        threading.Thread(
            target=_watch_parent, args=(expected, interval), daemon=True, name="die-with-parent"
        ).start()
    if os.getppid() != expected:
        os._exit(1)  # the parent died before the death signal was armed


__all__ = ["default_workers", "die_with_parent", "process_context"]
