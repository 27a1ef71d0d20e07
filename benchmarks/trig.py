"""Per-element cost of the compiled engine's transcendental functions against glibc and numpy.

Run: ``.venv/bin/python benchmarks/trig.py``

Times, in ns per element (best of 5): ``aacas.core.trig``'s vectorised ``sincos``,
``atan2`` and ``exp(-x)`` on 128-element arrays (the engine's working rows), glibc's
``atan2`` and ``exp`` in the same compiled loop, and numpy's float64 ``sin``, ``cos``,
``arctan2`` and ``exp`` on 8,192-element arrays (the numpy engine's batch).
Not part of the test suite.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import numba as nb
import numpy as np

from aacas.core import trig


@nb.njit(error_model="numpy")
def _sincos(a, b, out, out2, k):  # noqa: D103
    for _ in range(k):
        trig.sincos_array(a, out, out2)


@nb.njit(error_model="numpy")
def _atan2(a, b, out, out2, k):  # noqa: D103
    for _ in range(k):
        trig.atan2_array(a, b, out)


@nb.njit(error_model="numpy")
def _exp(a, b, out, out2, k):  # noqa: D103
    for _ in range(k):
        trig.exp_neg_array(b, out)


@nb.njit(error_model="numpy")
def _glibc_atan2(a, b, out, out2, k):  # noqa: D103
    for _ in range(k):
        for i in range(a.shape[0]):
            out[i] = math.atan2(a[i], b[i])


@nb.njit(error_model="numpy")
def _glibc_exp(a, b, out, out2, k):  # noqa: D103
    for _ in range(k):
        for i in range(a.shape[0]):
            out[i] = math.exp(-b[i])


def _best(run: Callable[[int], object], n: int, calls: int) -> float:
    run(1)
    best = math.inf
    for _ in range(5):
        t0 = time.perf_counter()
        run(calls)
        best = min(best, (time.perf_counter() - t0) / calls / n * 1e9)
    return best


def main() -> None:
    rng = np.random.default_rng(0)
    a, b = rng.uniform(-3, 3, 128), rng.uniform(0, 30, 128)
    out, out2 = np.empty(128), np.empty(128)
    print("| function | ns per element |\n|---|---|")
    for name, kernel in (
        ("aacas.core.trig sincos (sin and cos)", _sincos),
        ("aacas.core.trig atan2", _atan2),
        ("aacas.core.trig exp", _exp),
        ("glibc atan2, compiled loop", _glibc_atan2),
        ("glibc exp, compiled loop", _glibc_exp),
    ):
        t = _best(lambda k, f=kernel: f(a, b, out, out2, k), 128, 100_000)
        print(f"| {name} | {t:.2f} |")
    x, y, o = rng.uniform(-3, 3, 8192), rng.uniform(-3, 3, 8192), np.empty(8192)
    for name, fn in (
        ("numpy sin", lambda: np.sin(x, out=o)),
        ("numpy cos", lambda: np.cos(x, out=o)),
        ("numpy arctan2", lambda: np.arctan2(y, x, out=o)),
        ("numpy exp", lambda: np.exp(-x, out=o)),
    ):

        def run(k: int, fn: Callable[[], object] = fn) -> None:
            for _ in range(k):
                fn()

        print(f"| {name} (8,192 elements) | {_best(run, 8192, 500):.2f} |")


if __name__ == "__main__":
    main()
