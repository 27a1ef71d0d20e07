"""Start-up and warm ``aacas reproduce`` wall times of two source trees, run alternately.

Run: ``.venv/bin/python benchmarks/startup.py OLD_SRC NEW_SRC [--rounds 5] [--reproduce]``

``OLD_SRC`` and ``NEW_SRC`` are ``src`` folders (``git worktree add /tmp/old <commit>``
and ``/tmp/old/src``). Each round runs, for each tree in turn, a fresh process that
imports ``aacas.cli`` (timing the import inside the process, and the whole process
from outside), and with ``--reproduce`` a fresh ``python -m aacas.cli reproduce`` into a
temporary folder (whole process, wall clock, and the CPU seconds of its processes
together). A first, untimed ``reproduce`` per tree warms each tree's kernel cache.
Prints every round, then the best and the median of each. Not part of the test suite.
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time

_IMPORT = "import time; t = time.perf_counter(); import aacas.cli; print(time.perf_counter() - t)"


def _env(src: str) -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": src}


def _import(src: str) -> tuple[float, float]:
    t = time.perf_counter()
    out = subprocess.run(
        [sys.executable, "-c", _IMPORT], env=_env(src), capture_output=True, text=True, check=True
    )
    return float(out.stdout.strip().splitlines()[-1]), time.perf_counter() - t


def _children_cpu() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def _reproduce(src: str) -> tuple[float, float]:
    """Wall seconds of one ``reproduce`` and the CPU seconds of its processes together."""
    with tempfile.TemporaryDirectory() as d:
        cpu = _children_cpu()
        t = time.perf_counter()
        subprocess.run(
            [sys.executable, "-m", "aacas.cli", "reproduce", "--out", os.path.join(d, "r")],
            env=_env(src),
            capture_output=True,
            check=True,
        )
        return time.perf_counter() - t, _children_cpu() - cpu


def _line(name: str, values: list[float]) -> str:
    return f"best {min(values):.3f} s, median {statistics.median(values):.3f} s ({name})"


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("old")
    p.add_argument("new")
    p.add_argument("--rounds", type=int, default=5)
    p.add_argument("--reproduce", action="store_true", help="also time warm reproduce runs")
    args = p.parse_args()
    trees = (args.old, args.new)
    imports: dict[str, list[float]] = {s: [] for s in trees}
    procs: dict[str, list[float]] = {s: [] for s in trees}
    repro: dict[str, list[float]] = {s: [] for s in trees}
    repro_cpu: dict[str, list[float]] = {s: [] for s in trees}
    if args.reproduce:
        for src in trees:
            _reproduce(src)  # compiles and caches this tree's kernels
    for r in range(args.rounds):
        for src in trees:
            inner, outer = _import(src)
            imports[src].append(inner)
            procs[src].append(outer)
            msg = f"round {r + 1}: {src}: import aacas.cli {inner:.3f} s (process {outer:.3f} s)"
            if args.reproduce:
                wall, cpu = _reproduce(src)
                repro[src].append(wall)
                repro_cpu[src].append(cpu)
                msg += f", reproduce {wall:.3f} s ({cpu:.2f} CPU-s)"
            print(msg, flush=True)
    for src in trees:
        print(f"{src}: import aacas.cli: {_line('in process', imports[src])}")
        print(f"{src}: python -c 'import aacas.cli': {_line('whole process', procs[src])}")
        if args.reproduce:
            print(f"{src}: aacas reproduce (warm): {_line('whole process', repro[src])}")
            print(f"{src}: aacas reproduce (warm), CPU: {_line('its processes', repro_cpu[src])}")


if __name__ == "__main__":
    main()
