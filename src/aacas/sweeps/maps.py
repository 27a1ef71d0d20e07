"""Comparing failure maps cell by cell (numpy only: no xarray needed)."""

from __future__ import annotations

import numpy as np


def map_differences(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Indices ``(i, j, ...)`` where two boolean maps differ, one row per cell."""
    a = np.asarray(a, dtype=bool)
    b = np.asarray(b, dtype=bool)
    if a.shape != b.shape:
        raise ValueError(f"maps differ in shape: {a.shape} vs {b.shape}")
    return np.argwhere(a != b)


__all__ = ["map_differences"]
