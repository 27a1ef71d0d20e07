"""Lookup tables on regular 3-D grids: trilinear interpolation in numpy and in numba.

A table holds values at the nodes of a regular grid, node ``k`` of axis ``a`` at
``lo[a] + k * spacing[a]`` for ``k < shape[a]``. A periodic axis (an angle) wraps with
period ``shape[a] * spacing[a]``: the node after the last is node 0 again. Off a
non-periodic axis's range the query is clamped to the edge and reported outside.

Both implementations compute the same weights in the same order, so a compiled rule
that reads a table agrees with its numpy rule to the last bits of float64 arithmetic.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numba as nb
import numpy as np
from numpy.typing import NDArray

from aacas.core.kinematics import Array


@dataclass(frozen=True)
class Grid3:
    """A regular 3-D grid: first node ``lo``, node spacing, node counts, periodic axes."""

    lo: tuple[float, float, float]
    spacing: tuple[float, float, float]
    shape: tuple[int, int, int]
    periodic: tuple[bool, bool, bool] = (False, False, False)

    def __post_init__(self) -> None:
        if any(n < 2 for n in self.shape):
            raise ValueError(f"a grid needs at least 2 nodes per axis, got {self.shape}")
        if any(not (h > 0 and math.isfinite(h)) for h in self.spacing):
            raise ValueError(f"grid spacing must be positive and finite, got {self.spacing}")

    @property
    def hi(self) -> tuple[float, float, float]:
        """The last node of each axis (for a periodic axis, one spacing short of the period)."""
        lo, h, n = self.lo, self.spacing, self.shape
        return (lo[0] + (n[0] - 1) * h[0], lo[1] + (n[1] - 1) * h[1], lo[2] + (n[2] - 1) * h[2])

    def axis(self, a: int) -> NDArray[np.float64]:
        """The node coordinates of axis ``a``."""
        return self.lo[a] + self.spacing[a] * np.arange(self.shape[a], dtype=float)

    def arrays(
        self,
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.int64], NDArray[np.int64]]:
        """``(lo, spacing, shape, periodic)`` as arrays, the arguments of :func:`interp3`."""
        return (
            np.asarray(self.lo, dtype=np.float64),
            np.asarray(self.spacing, dtype=np.float64),
            np.asarray(self.shape, dtype=np.int64),
            np.asarray(self.periodic, dtype=np.int64),
        )


def _axis_weights(
    q: Array, lo: float, h: float, n: int, periodic: bool
) -> tuple[NDArray[np.int64], NDArray[np.int64], Array, NDArray[np.bool_]]:
    """Lower and upper node indices, the upper node's weight, and whether ``q`` is inside."""
    u = (q - lo) / h
    if periodic:
        u = u - n * np.floor(u / n)
        i0 = np.minimum(np.floor(u), n - 1).astype(np.int64)
        w = u - i0
        return i0, np.where(i0 + 1 >= n, 0, i0 + 1), w, np.isfinite(q)
    inside = (u >= 0.0) & (u <= n - 1)
    u = np.clip(u, 0.0, n - 1.0)
    i0 = np.minimum(np.floor(u), n - 2).astype(np.int64)
    return i0, i0 + 1, u - i0, inside


def interpolate(
    grid: Grid3, values: NDArray[np.floating], x: Array, y: Array, z: Array
) -> tuple[Array, NDArray[np.bool_]]:
    """Trilinear interpolation of ``values`` (``grid.shape``) at points ``(x, y, z)``.

    Returns:
        The interpolated values (float64) and whether each point is inside the grid
        (on every non-periodic axis; outside, the value is the clamped edge's).
    """
    if values.shape != grid.shape:
        raise ValueError(f"values of shape {values.shape} on a grid of shape {grid.shape}")
    x, y, z = np.broadcast_arrays(np.asarray(x, float), np.asarray(y, float), np.asarray(z, float))
    ix = _axis_weights(x, grid.lo[0], grid.spacing[0], grid.shape[0], grid.periodic[0])
    iy = _axis_weights(y, grid.lo[1], grid.spacing[1], grid.shape[1], grid.periodic[1])
    iz = _axis_weights(z, grid.lo[2], grid.spacing[2], grid.shape[2], grid.periodic[2])
    v = values
    out = np.zeros(x.shape)
    for a, wa in ((ix[0], 1.0 - ix[2]), (ix[1], ix[2])):
        for b, wb in ((iy[0], 1.0 - iy[2]), (iy[1], iy[2])):
            for c, wc in ((iz[0], 1.0 - iz[2]), (iz[1], iz[2])):
                out = out + (wa * wb) * wc * v[a, b, c].astype(np.float64)
    return out, ix[3] & iy[3] & iz[3]


#: The suffixes of a gridded table's metadata, in the order of :func:`interp3`'s arguments.
GRID_PARTS = ("", ".lo", ".spacing", ".shape", ".periodic")


def grid_tables(name: str, grid: Grid3, values: NDArray[np.floating]) -> dict[str, NDArray[Any]]:
    """A gridded table as component tables: the values and the grid's metadata arrays.

    Keys ``name``, ``name.lo``, ``name.spacing``, ``name.shape``, ``name.periodic``
    (:data:`GRID_PARTS`), for :meth:`aacas.components.base.Component.tables`. A compiled rule
    that declares ``tables=grid_names(name)`` gets them in that order, so
    ``interp3(*T[:5], x, y, z)`` (or ``interp3(T[0], T[1], T[2], T[3], T[4], ...)``)
    reads the table; :func:`read_grid` gives them back to a numpy rule.

    Raises:
        ValueError: ``values`` does not have the grid's shape.
    """
    if values.shape != grid.shape:
        raise ValueError(f"values of shape {values.shape} on a grid of shape {grid.shape}")
    return dict(zip(grid_names(name), (values, *grid.arrays()), strict=True))


def grid_names(name: str) -> tuple[str, ...]:
    """The table names :func:`grid_tables` gives for ``name``, in :func:`interp3`'s order."""
    return tuple(name + part for part in GRID_PARTS)


def read_grid(tables: Mapping[str, NDArray[Any]], name: str) -> tuple[Grid3, NDArray[np.floating]]:
    """The grid and values of the gridded table ``name`` (:func:`grid_tables`' keys)."""
    values, lo, h, n, periodic = (tables[k] for k in grid_names(name))
    grid = Grid3(
        (float(lo[0]), float(lo[1]), float(lo[2])),
        (float(h[0]), float(h[1]), float(h[2])),
        (int(n[0]), int(n[1]), int(n[2])),
        (bool(periodic[0]), bool(periodic[1]), bool(periodic[2])),
    )
    return grid, values


@nb.njit(inline="always", error_model="numpy")
def _axis_weights_scalar(q, lo, h, n, periodic):  # type: ignore[no-untyped-def]
    """:func:`_axis_weights` for one coordinate (on a clamped axis ``int`` is ``floor``)."""
    u = (q - lo) / h
    if periodic != 0:
        u = u - n * math.floor(u / n)
        i0 = math.floor(u)
        i0 = n - 1 if i0 > n - 1 else i0
        i1 = 0 if i0 + 1 >= n else i0 + 1
        return i0, i1, u - i0, math.isfinite(q)
    inside = u >= 0.0 and u <= n - 1
    u = 0.0 if u < 0.0 else (n - 1.0 if u > n - 1.0 else u)
    i0 = int(u)
    i0 = n - 2 if i0 > n - 2 else i0
    return i0, i0 + 1, u - i0, inside


@nb.njit(inline="always", error_model="numpy")
def interp3(values, lo, h, n, periodic, x, y, z):  # type: ignore[no-untyped-def]
    """:func:`interpolate` at one point, for compiled rules: ``(value, inside)``.

    ``values`` is the 3-D table; ``lo``, ``h``, ``n``, ``periodic`` are
    :meth:`Grid3.arrays`.
    """
    a0, a1, wx, ina = _axis_weights_scalar(x, lo[0], h[0], n[0], periodic[0])
    b0, b1, wy, inb = _axis_weights_scalar(y, lo[1], h[1], n[1], periodic[1])
    c0, c1, wz, inc = _axis_weights_scalar(z, lo[2], h[2], n[2], periodic[2])
    out = 0.0
    ux = 1.0 - wx
    uy = 1.0 - wy
    uz = 1.0 - wz
    out = out + (ux * uy) * uz * values[a0, b0, c0]
    out = out + (ux * uy) * wz * values[a0, b0, c1]
    out = out + (ux * wy) * uz * values[a0, b1, c0]
    out = out + (ux * wy) * wz * values[a0, b1, c1]
    out = out + (wx * uy) * uz * values[a1, b0, c0]
    out = out + (wx * uy) * wz * values[a1, b0, c1]
    out = out + (wx * wy) * uz * values[a1, b1, c0]
    out = out + (wx * wy) * wz * values[a1, b1, c1]
    return out, ina and inb and inc


def frozen_tables(
    raw: Mapping[str, Any], who: str, wanted: tuple[str, ...] = ()
) -> dict[str, NDArray[Any]]:
    """A component's tables as C-contiguous, read-only copies of arrays of numbers.

    Args:
        raw: the tables as the component gave them.
        who: the component, for errors.
        wanted: names its compiled rule reads.

    Raises:
        TypeError: a table is not an array of numbers, or a wanted table is missing.
    """
    out: dict[str, NDArray[Any]] = {}
    for key, value in raw.items():
        a = np.array(value, order="C", copy=True)
        if a.dtype.kind not in "biuf":
            raise TypeError(f"{who}: table {key!r} is not an array of numbers ({a.dtype})")
        a.setflags(write=False)
        out[str(key)] = a
    missing = sorted({t for t in wanted if t not in out})
    if missing:
        raise TypeError(f"{who}: its compiled rule reads tables it does not give: {missing}")
    return out


__all__ = [
    "frozen_tables",
    "GRID_PARTS",
    "Grid3",
    "grid_names",
    "grid_tables",
    "interp3",
    "interpolate",
    "read_grid",
]
