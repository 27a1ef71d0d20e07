"""Where compiling the paper's kernel goes: numba's passes per compiled function.

Run from an empty kernel cache (and without numba's cache files of the shared helpers,
``src/aacas/**/__pycache__/*.nbi``/``*.nbc``, for a compile from nothing)::

    XDG_CACHE_HOME=/tmp/cold-1 PYTHONPATH=src .venv/bin/python benchmarks/compile_time.py

Prints the CPU and wall seconds of ``warm_up`` (the kernel's compile), the seconds numba
spent in each compiled function (nested compiles included) and the largest passes of
``advance``. Not part of the test suite.
"""

from __future__ import annotations

import collections
import time
from typing import Any

from numba.core import event

from aacas.engines import compiled
from aacas.scenario.build import build_setup
from aacas.scenario.presets import preset


class _Compiles(event.Listener):
    """Wall seconds of every ``numba:compile`` event, by function name."""

    def __init__(self) -> None:
        self.start: list[float] = []
        self.seconds: collections.Counter[str] = collections.Counter()

    def on_start(self, ev: Any) -> None:
        self.start.append(time.perf_counter())

    def on_end(self, ev: Any) -> None:
        self.seconds[ev.data["dispatcher"].py_func.__name__] += (
            time.perf_counter() - self.start.pop()
        )


def main() -> None:
    setup = build_setup(preset("paper-v1"))
    built = compiled.kernel(setup)
    listener = _Compiles()
    event.register("numba:compile", listener)
    cpu, wall = time.process_time(), time.perf_counter()
    compiled.warm_up(setup)
    print(
        f"warm_up: {time.process_time() - cpu:.2f} s CPU, {time.perf_counter() - wall:.2f} s wall"
    )
    for name, seconds in listener.seconds.most_common():
        print(f"  compile {name}: {seconds:.2f} s (nested compiles included)")
    advance = built.module.advance
    if advance.signatures:
        times = advance.get_metadata(advance.signatures[0])["pipeline_times"]["nopython"]
        passes = collections.Counter(
            {k.split("_", 1)[1]: v.init + v.run + v.finalize for k, v in times.items()}
        )
        print("  advance:", ", ".join(f"{k} {v:.2f} s" for k, v in passes.most_common(5)))


if __name__ == "__main__":
    main()
