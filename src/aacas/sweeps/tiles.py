"""Tiles: blocks of a sweep's result computed and stored as units.

A sweep's result has shape ``config.shape`` (grid dims, then ``sample``). It is cut
into rectangular blocks of about ``tile_size`` cells, filling the trailing dims
first, so that a tile is one chunk of every stored array. Tiles are numbered in
C order over the grid of blocks. Computing a tile is a pure function of the config
and the tile number, so any process (or Dask worker) can compute any tile.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from aacas.core.schema import result_variables
from aacas.sweeps.sweep import SweepConfig, cell_groups, simulate_groups

#: Default cells per tile: big enough to keep the engine's batch full, small
#: enough to bound memory (about 30 MB of working state).
DEFAULT_TILE_SIZE = 65_536


def tile_shape(shape: tuple[int, ...], tile_size: int = DEFAULT_TILE_SIZE) -> tuple[int, ...]:
    """Block shape of about ``tile_size`` cells, trailing dims filled first."""
    left = max(1, tile_size)
    block = []
    for n in reversed(shape):
        b = max(1, min(n, left))
        block.append(b)
        left = max(1, left // b)
    return tuple(reversed(block))


@dataclass(frozen=True)
class Tiling:
    """How a result of ``shape`` is cut into blocks of ``block``."""

    shape: tuple[int, ...]
    block: tuple[int, ...]

    @property
    def grid(self) -> tuple[int, ...]:
        """Number of blocks along each dim."""
        return tuple(math.ceil(n / b) for n, b in zip(self.shape, self.block, strict=True))

    @property
    def count(self) -> int:
        """Number of tiles."""
        return math.prod(self.grid)

    def region(self, tile: int) -> tuple[slice, ...]:
        """The slices of the result that tile ``tile`` covers."""
        pos = np.unravel_index(tile, self.grid)
        return tuple(
            slice(int(i) * b, min(n, (int(i) + 1) * b))
            for i, b, n in zip(pos, self.block, self.shape, strict=True)
        )

    def cells(self, tile: int) -> np.ndarray:
        """Flat C-order indices of the tile's cells, in the block's C order."""
        ranges = [np.arange(s.start, s.stop) for s in self.region(tile)]
        grids = np.meshgrid(*ranges, indexing="ij")
        return np.ravel_multi_index(tuple(g.ravel() for g in grids), self.shape)


def compute_tile(
    config: SweepConfig, tiling: Tiling, tile: int, engine: str = "auto", workers: int = 1
) -> dict[str, np.ndarray]:
    """Simulate one tile with ``engine`` on ``workers`` CPUs.

    Returns each result variable shaped like the tile's block; the values do not
    depend on ``engine`` (outcomes) or ``workers`` (anything).
    """
    region = tiling.region(tile)
    block = tuple(s.stop - s.start for s in region)
    groups = cell_groups(config, tiling.cells(tile))
    values = simulate_groups([groups], engine=engine, workers=workers)[0]
    order = np.concatenate([g.cells for g in groups])
    out = {}
    for key, dtype in result_variables(config.metrics, config.filtered).items():
        arr = np.zeros(math.prod(block), dtype=dtype)
        # Cells came back grouped; put them in the block's order.
        arr[np.searchsorted(tiling.cells(tile), order)] = values[key]
        out[key] = arr.reshape(block)
    return out
