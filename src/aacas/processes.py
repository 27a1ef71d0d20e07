"""Process utilities: how worker processes start and how many CPUs to use."""

from __future__ import annotations

import os
from multiprocessing import get_all_start_methods, get_context
from multiprocessing.context import BaseContext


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


def die_with_parent() -> None:
    """Ask the kernel to kill this (worker) process when its parent dies (Linux; else no-op)."""
    try:
        import ctypes
        import signal

        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):  # pragma: no cover - not Linux
        pass


__all__ = ["default_workers", "die_with_parent", "process_context"]
