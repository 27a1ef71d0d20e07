"""Sweeps over grids and samples, tiles, the Zarr store, executors, reading and analysis."""

from aacas.core.lazy import submodule as _submodule


def __getattr__(name: str) -> object:
    """Import the module ``name`` of this package on first use."""
    return _submodule(__name__, name)
