"""The compiled AACAS planner's sum over several obstacles, bit for bit against its definition.

The compiled rule writes its sum over the obstacles out term by term for the number
of obstacles of the game (``aacas.components.agents.aacas._obstacles``; a loop beyond
``UNROLL_MAX``). Here it runs on random working rows, for 1 to 9 obstacles, against
the rule written again in plain Python from its definition (docs/controllers.md,
``aacas_heading``): each close obstacle's orbit field weighted by ``1 / (|field| d)``
and added in the obstacles' order, the orbit memory written as it goes. Python's
floats are IEEE doubles, as the compiled arithmetic is (no fast-math), so the two
agree to the bit.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
import pytest

from aacas.components.agents import aacas as planner

ROWS = 64


def _layout(k: int) -> tuple[tuple[int, ...], ...]:
    """Field offsets (times ROWS) of a working state with ``k`` obstacles: W, A, P, M, X."""
    count = iter(range(1000))

    def new(n: int) -> tuple[int, ...]:
        return tuple(next(count) * ROWS for _ in range(n))

    W = (*new(4), -1, -1, 0, 0, 0)  # (T, GX, GY, GD, WX, WY, STEP, KEY, WIND): no wind
    A = (*new(6), 0)
    P = new(8)
    M = tuple(new(4) for _ in range(k))
    X = tuple((*new(6), 1) for _ in range(k))  # pursuers: (x, y, cos, sin, speed, d, 1)
    return W, A, P, M, X, (next(count),)


def _state(k: int, seed: int) -> tuple[np.ndarray, tuple[tuple[int, ...], ...]]:
    """A random working state: close and far obstacles, rows that decide and rows that wait."""
    W, A, P, M, X, (n,) = _layout(k)
    rng = np.random.default_rng(seed)
    s = np.zeros(n * ROWS)

    def put(field: int, values: np.ndarray) -> None:
        s[field : field + ROWS] = values

    put(A[0], rng.uniform(-5, 5, ROWS))
    put(A[1], rng.uniform(-5, 5, ROWS))
    put(A[5], rng.uniform(1, 11, ROWS))
    put(W[0], rng.uniform(0, 3, ROWS))
    put(W[1], rng.uniform(10, 40, ROWS))
    put(W[2], rng.uniform(-10, 10, ROWS))
    gx = s[W[1] : W[1] + ROWS] - s[A[0] : A[0] + ROWS]
    gy = s[W[2] : W[2] + ROWS] - s[A[1] : A[1] + ROWS]
    put(W[3], np.sqrt(gx * gx + gy * gy))
    put(P[0], rng.uniform(3, 7, ROWS))  # radius floor
    put(P[1], np.where(rng.random(ROWS) < 0.5, 0.0, rng.uniform(0, 1, ROWS)))  # multiplier
    put(P[2], rng.uniform(0, 0.05, ROWS))  # k0
    put(P[3], np.where(rng.random(ROWS) < 0.5, 0.0, rng.uniform(0, 1, ROWS)))  # k1: both laws
    put(P[5], rng.uniform(-3, 0, ROWS))  # ignore behind
    put(P[6], rng.uniform(0, 0.5, ROWS))  # wait
    put(P[7], (rng.random(ROWS) < 0.5).astype(float))  # refresh
    for m, o in zip(M, X, strict=True):
        put(m[0], rng.choice([-1.0, 0.0, 1.0], ROWS))  # direction
        put(m[1], np.where(rng.random(ROWS) < 0.3, -math.inf, rng.uniform(0, 3, ROWS)))
        put(m[3], rng.uniform(0, 1, ROWS))  # exp(-d), as the prep pass leaves it
        put(o[0], s[A[0] : A[0] + ROWS] + rng.uniform(-9, 9, ROWS))
        put(o[1], s[A[1] : A[1] + ROWS] + rng.uniform(-9, 9, ROWS))
        h = rng.uniform(-math.pi, math.pi, ROWS)
        put(o[2], np.cos(h))
        put(o[3], np.sin(h))
        put(o[4], rng.uniform(1, 11, ROWS))
        ex = s[A[0] : A[0] + ROWS] - s[o[0] : o[0] + ROWS]
        ey = s[A[1] : A[1] + ROWS] - s[o[1] : o[1] + ROWS]
        put(o[5], np.sqrt(ex * ex + ey * ey))
    return s, (W, A, P, M, X)


@nb.njit(error_model="numpy")
def _compiled(s, ints, W, A, P, M, X):  # type: ignore[no-untyped-def]
    out = np.empty((ROWS, 3))
    for i in range(ROWS):
        out[i, 0], out[i, 1], out[i, 2] = planner._row(s, ints, i, W, A, P, M, X)
    return out


def _definition(s: np.ndarray, W, A, P, M, X) -> np.ndarray:  # type: ignore[no-untyped-def]
    """The planner's target vector per row, from its definition, in plain Python."""
    out = np.empty((ROWS, 3))
    for i in range(ROWS):
        x, y, v = s[A[0] + i], s[A[1] + i], s[A[5] + i]
        t = s[W[0] + i]
        gx, gy = s[W[1] + i] - x, s[W[2] + i] - y
        ux, uy = gx / s[W[3] + i], gy / s[W[3] + i]
        tx = ty = 0.0
        any_close = any_decide = False
        for m, o in zip(M, X, strict=True):
            ex, ey = x - s[o[0] + i], y - s[o[1] + i]
            forward = -(ex * ux + ey * uy)
            r = max(s[P[0] + i], s[P[1] + i] * (v + s[o[4] + i]))
            close = forward > s[P[5] + i] and s[o[5] + i] < r
            last = s[m[1] + i]
            decide = close and t - last > s[P[6] + i]
            stamp = close if s[P[7] + i] != 0.0 else decide
            s[m[1] + i] = t if stamp else last
            s[m[2] + i] = 1.0 if decide else 0.0
            k1 = s[P[3] + i]
            gain = s[P[2] + i] + k1 * s[m[3] + i] if k1 != 0.0 else s[P[2] + i]
            gamma = gain * (r * r - (ex * ex + ey * ey))
            w = s[m[0] + i]
            fx, fy = gamma * ex + w * ey, gamma * ey - w * ex
            if close:
                weight = 1.0 / (math.sqrt(fx * fx + fy * fy) * s[o[5] + i])
                tx += fx * weight
                ty += fy * weight
            any_close |= close
            any_decide |= decide
        out[i, :2] = (tx, ty) if any_close else (gx, gy)
        out[i, 2] = 1.0 if any_decide else 0.0
    return out


@pytest.mark.parametrize("k", [1, 3, 4, 8, planner.UNROLL_MAX + 1])
def test_the_sum_over_obstacles_is_its_definition_bit_for_bit(k: int) -> None:
    s, (W, A, P, M, X) = _state(k, seed=k)
    ints = np.zeros(5 * ROWS, dtype=np.int64)
    want_s = s.copy()
    want = _definition(want_s, W, A, P, M, X)
    got = _compiled(s, ints, W, A, P, M, X)
    assert got.tobytes() == want.tobytes()
    assert s.tobytes() == want_s.tobytes()  # the orbit memory, written alike
    # The random state exercises what it should: close and far, deciding and waiting.
    decided = np.array([[want_s[m[2] + i] for m in M] for i in range(ROWS)])
    assert 0 < (want[:, 2] != 0).sum() < ROWS and decided.any()
    goal = np.array([want_s[W[1] + i] - want_s[A[0] + i] for i in range(ROWS)])
    assert (got[:, 0] != goal).any()  # some row orbits


def test_the_sum_is_written_out_for_the_games_obstacles() -> None:
    # Straight-line code per obstacle count: no loop left for LLVM to give up unrolling.
    impl = planner._obstacles_unrolled(*([None] * 6), tuple(range(4)))
    code = impl.__code__
    assert "X" in code.co_varnames and code.co_filename == "<aacas._obstacles, 4 obstacles>"
    assert "range" not in code.co_names
    # Beyond UNROLL_MAX obstacles, the loop (slow to compile written out).
    many = tuple(range(planner.UNROLL_MAX + 1))
    assert planner._obstacles_unrolled(*([None] * 6), many) is planner._obstacles_loop
