"""Trilinear lookup tables: exact on multilinear functions, periodic axes, numpy = numba."""

from __future__ import annotations

import math

import numba as nb
import numpy as np
import pytest
from scipy.interpolate import RegularGridInterpolator

from aacas.core.tables import Grid3, interp3, interpolate

GRID = Grid3(lo=(-2.0, 1.0, -math.pi), spacing=(0.5, 0.25, 2 * math.pi / 16), shape=(9, 7, 16))


def _multilinear(x, y, z):  # type: ignore[no-untyped-def]
    return 1.0 + 2.0 * x - 3.0 * y + 0.5 * z + 0.7 * x * y - 0.2 * y * z + 0.1 * x * y * z


@nb.njit
def _compiled(values, lo, h, n, periodic, x, y, z):  # type: ignore[no-untyped-def]
    out = np.empty(x.shape[0])
    inside = np.empty(x.shape[0], dtype=np.bool_)
    for i in range(x.shape[0]):
        out[i], inside[i] = interp3(values, lo, h, n, periodic, x[i], y[i], z[i])
    return out, inside


def _points(rng: np.random.Generator, m: int, margin: float = 0.0) -> tuple[np.ndarray, ...]:
    lo, hi = np.array(GRID.lo), np.array(GRID.hi)
    return tuple(rng.uniform(lo[a] - margin, hi[a] + margin, m) for a in range(3))


def test_trilinear_interpolation_is_exact_on_multilinear_functions() -> None:
    ax = [GRID.axis(a) for a in range(3)]
    values = _multilinear(*np.meshgrid(*ax, indexing="ij"))
    x, y, z = _points(np.random.default_rng(1), 500)
    v, inside = interpolate(GRID, values, x, y, z)
    assert inside.all()
    np.testing.assert_allclose(v, _multilinear(x, y, z), rtol=0, atol=1e-12)


def test_interpolation_matches_scipy_inside_the_grid() -> None:
    rng = np.random.default_rng(2)
    values = rng.normal(size=GRID.shape)
    x, y, z = _points(rng, 500)
    v, _ = interpolate(GRID, values, x, y, z)
    ref = RegularGridInterpolator([GRID.axis(a) for a in range(3)], values)(np.c_[x, y, z])
    np.testing.assert_allclose(v, ref, rtol=0, atol=1e-12)


def test_a_periodic_axis_wraps_and_others_clamp() -> None:
    grid = Grid3(GRID.lo, GRID.spacing, GRID.shape, periodic=(False, False, True))
    rng = np.random.default_rng(3)
    values = rng.normal(size=grid.shape)
    x, y, z = _points(rng, 300)
    period = grid.shape[2] * grid.spacing[2]
    a, ina = interpolate(grid, values, x, y, z)
    b, inb = interpolate(grid, values, x, y, z + 3 * period)
    c, _ = interpolate(grid, values, x, y, z - period)
    np.testing.assert_allclose(a, b, atol=1e-12)
    np.testing.assert_allclose(a, c, atol=1e-12)
    assert ina.all() and inb.all()
    # Between the last node and the period the value blends the last node with node 0.
    zl = grid.lo[2] + (grid.shape[2] - 0.5) * grid.spacing[2]
    v, _ = interpolate(grid, values, np.array([x[0]]), np.array([y[0]]), np.array([zl]))
    i, j = (
        round((x[0] - grid.lo[0]) / grid.spacing[0]),
        round((y[0] - grid.lo[1]) / grid.spacing[1]),
    )
    xs, ys = grid.lo[0] + i * grid.spacing[0], grid.lo[1] + j * grid.spacing[1]
    v, _ = interpolate(grid, values, np.array([xs]), np.array([ys]), np.array([zl]))
    assert v[0] == pytest.approx(0.5 * (values[i, j, -1] + values[i, j, 0]), abs=1e-12)
    # Off a non-periodic axis: outside, clamped to the edge.
    v, inside = interpolate(grid, values, np.array([100.0]), np.array([ys]), np.array([grid.lo[2]]))
    assert not inside[0]
    assert v[0] == pytest.approx(values[-1, j, 0], abs=1e-12)


@pytest.mark.parametrize(
    "periodic", [(False, False, False), (False, False, True), (True, True, True)]
)
def test_numba_and_numpy_give_the_same_bits(periodic: tuple[bool, bool, bool]) -> None:
    grid = Grid3(GRID.lo, GRID.spacing, GRID.shape, periodic=periodic)
    rng = np.random.default_rng(4)
    values = rng.normal(size=grid.shape).astype(np.float32)
    x, y, z = _points(rng, 1000, margin=2.0)
    a, ina = interpolate(grid, values, x, y, z)
    b, inb = _compiled(values, *grid.arrays(), x, y, z)
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(ina, inb)
    assert (~ina).any() or all(periodic)


def test_bad_grids_are_refused() -> None:
    with pytest.raises(ValueError, match="2 nodes"):
        Grid3((0.0, 0.0, 0.0), (1.0, 1.0, 1.0), (1, 3, 3))
    with pytest.raises(ValueError, match="spacing"):
        Grid3((0.0, 0.0, 0.0), (1.0, 0.0, 1.0), (3, 3, 3))
    with pytest.raises(ValueError, match="shape"):
        interpolate(GRID, np.zeros((2, 2, 2)), 0.0, 0.0, 0.0)
