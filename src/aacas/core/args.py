"""Checks of the public functions' arguments: each refuses with a :class:`ConfigError`.

Every message is one line that names the argument and the cause, e.g.
``workers = 0: must be a whole number >= 1``.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray

from aacas.core.errors import ConfigError


def _short(value: Any) -> str:
    text = repr(value).replace("\n", " ")
    return text if len(text) <= 60 else text[:57] + "..."


def is_whole(value: Any) -> bool:
    """True for an ``int`` or numpy integer (not a ``bool``)."""
    return isinstance(value, int | np.integer) and not isinstance(value, bool | np.bool_)


def whole(name: str, value: Any, low: int = 0, high: int | None = None) -> int:
    """``value`` as an ``int``, if a whole number in ``[low, high]``.

    Raises:
        ConfigError: a bool, a float (even ``2.0``), a string, or out of range.
    """
    span = f">= {low}" if high is None else f"from {low} to {high:,}"
    if not is_whole(value) or value < low or (high is not None and value > high):
        raise ConfigError(f"{name} = {_short(value)}: must be a whole number {span}")
    return int(value)


def number(name: str, value: Any, *, positive: bool = False) -> float:
    """``value`` as a finite ``float`` (``positive``: > 0).

    Raises:
        ConfigError: not a real number (a bool, a string), NaN, infinite, or <= 0.
    """
    ok = isinstance(value, int | float | np.integer | np.floating) and not isinstance(
        value, bool | np.bool_
    )
    if not ok or not math.isfinite(float(value)) or (positive and not float(value) > 0):
        what = "a finite number > 0" if positive else "a finite number"
        raise ConfigError(f"{name} = {_short(value)}: must be {what}")
    return float(value)


def callback(name: str, value: Any) -> Callable[..., Any] | None:
    """``value`` if ``None`` or callable.

    Raises:
        ConfigError: anything else.
    """
    if value is not None and not callable(value):
        raise ConfigError(f"{name} = {_short(value)}: must be a function or None")
    return value


def field_values(name: str, value: Any) -> Mapping[str, Any]:
    """``value`` if a mapping of field paths (strings) to values.

    Raises:
        ConfigError: not a mapping, or a key that is not a string.
    """
    if not isinstance(value, Mapping):
        raise ConfigError(
            f"{name} = {_short(value)}: expected a mapping of field paths to values, "
            'like {"pursuer.x": 3.0}'
        )
    for key in value:
        if not isinstance(key, str):
            raise ConfigError(
                f"{name}: key {_short(key)} is not a field path (a string like 'pursuer.x')"
            )
    return value


def indices(name: str, value: Any, n: int) -> NDArray[np.int64]:
    """``value`` as ``n`` whole numbers >= 0 (a 1-D array).

    Raises:
        ConfigError: not 1-D, not ``n`` long, fractional, negative or not numbers.
    """
    raw = np.asarray(value)
    if raw.ndim != 1:
        raise ConfigError(f"{name}: expected one index per episode, got shape {raw.shape}")
    if len(raw) != n:
        raise ConfigError(f"{name}: {len(raw)} indices for {n} episodes")
    if raw.size and raw.dtype.kind not in "iu":
        if raw.dtype.kind != "f" or not np.all(np.isfinite(raw)) or np.any(raw != np.round(raw)):
            first = next((v for v in raw.tolist() if not is_whole(v)), raw.tolist()[0])
            raise ConfigError(f"{name}: {_short(first)} is not a whole number")
    if raw.size and np.any(raw < 0):
        raise ConfigError(f"{name}: {int(raw[np.argmax(raw < 0)])} is negative; indices are >= 0")
    if raw.size and np.any(raw > np.iinfo(np.int64).max):
        raise ConfigError(f"{name}: indices must be below 2**63")
    return raw.astype(np.int64)


def nearest_index(name: str, values: Any, target: float) -> int:
    """The index of the value of ``values`` nearest ``target`` (a grid axis's values).

    Raises:
        ConfigError: ``target`` is halfway between two values (to 1e-9 of their
            spacing): which one is meant is the user's to say, e.g.
            ``pursuer_heading = 0.5 is halfway between 0 and 1; give one of them``.
    """
    v = np.asarray(values, dtype=float)
    try:
        t = float(target)
    except (TypeError, ValueError):
        raise ConfigError(f"{name} = {_short(target)}: expects a number") from None
    grid = np.unique(v[np.isfinite(v)])
    k = int(np.searchsorted(grid, t))
    if 0 < k < len(grid) and grid[k] != t:
        lo, hi = float(grid[k - 1]), float(grid[k])
        if abs((t - lo) - (hi - t)) <= 1e-9 * (hi - lo):
            raise ConfigError(
                f"{name} = {t:.6g} is halfway between {lo:.6g} and {hi:.6g}; give one of them"
            )
    return int(np.argmin(np.abs(v - t)))


def memory_bytes() -> int | None:
    """This machine's physical memory in bytes (``None`` where unknown)."""
    try:
        return int(os.sysconf("SC_PAGE_SIZE")) * int(os.sysconf("SC_PHYS_PAGES"))
    except (AttributeError, OSError, ValueError):
        return None


def check_fits(name: str, n: int, bytes_each: int) -> None:
    """Refuse ``n`` items of ``bytes_each`` bytes that cannot fit in this machine's memory.

    Raises:
        ConfigError: ``n * bytes_each`` is more than the physical memory.
    """
    total = memory_bytes()
    need = n * bytes_each
    if total is not None and need > total:
        raise ConfigError(
            f"{name} = {n:,}: its arrays need about {need / 2**30:,.0f} GiB, more than this "
            f"machine's {total / 2**30:,.0f} GiB of memory; use fewer episodes at once"
        )
