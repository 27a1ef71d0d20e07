"""Comparing failure maps cell by cell (numpy only: no xarray needed)."""

from __future__ import annotations

from typing import Any

import numpy as np

from aacas.core.errors import ConfigError, first_line


def map_differences(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Indices ``(i, j, ...)`` where two boolean maps differ, one row per cell.

    Raises:
        ConfigError: a map that is not an array of flags, or maps of two shapes.
    """
    a = _flags("a", a)
    b = _flags("b", b)
    if a.shape != b.shape:
        raise ConfigError(f"maps differ in shape: {a.shape} vs {b.shape}")
    return np.argwhere(a != b)


def _flags(name: str, value: Any) -> np.ndarray:
    try:
        raw = np.asarray(value)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{name}: not an array of flags ({first_line(exc)})") from None
    if raw.dtype.kind not in "biuf" or raw.ndim == 0:
        raise ConfigError(f"{name} = {value!r:.60}: expected an array of flags (a failure map)")
    return raw.astype(bool)


__all__ = ["map_differences"]
