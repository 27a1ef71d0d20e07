"""Rows of a batch: one generic ``take`` and ``concat`` over a dataclass's arrays.

A batch-shaped dataclass (a setup, a state, an agent) holds ``(B, ...)`` arrays with the
episode on the first axis, mappings of such arrays, tuples of them, nested dataclasses
(their own ``take`` / ``concat`` if they have one, else these) and static values that
are the same for every episode. :func:`take` keeps the rows ``index`` of every array;
:func:`concat` stacks several batches, after checking that their static values agree.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import fields, is_dataclass, replace
from typing import Any, TypeVar

import numpy as np
from numpy.typing import NDArray

T = TypeVar("T")


def _take(value: Any, index: NDArray[np.intp]) -> Any:
    if isinstance(value, np.ndarray):
        return value[index]
    if isinstance(value, Mapping):
        return {k: _take(v, index) for k, v in value.items()}
    if isinstance(value, tuple):
        return tuple(_take(v, index) for v in value)
    if is_dataclass(value) and not isinstance(value, type):
        return value.take(index) if hasattr(value, "take") else take(value, index)
    return value


def _concat(name: str, parts: Sequence[Any]) -> Any:
    first = parts[0]
    if isinstance(first, np.ndarray):
        return np.concatenate(parts)
    if isinstance(first, Mapping):
        if any(p.keys() != first.keys() for p in parts):
            raise ValueError(f"cannot merge batches: {name} has different keys")
        return {k: _concat(f"{name}[{k!r}]", [p[k] for p in parts]) for k in first}
    if isinstance(first, tuple):
        if any(len(p) != len(first) for p in parts):
            raise ValueError(f"cannot merge batches: {name} has different lengths")
        return tuple(
            _concat(f"{name}[{i}]", list(v)) for i, v in enumerate(zip(*parts, strict=True))
        )
    cls: Any = type(first)
    if is_dataclass(first) and not isinstance(first, type):
        return cls.concat(list(parts)) if hasattr(cls, "concat") else concat(parts)
    if any(p != first for p in parts[1:]):
        raise ValueError(f"cannot merge batches that differ in {name}")
    return first


def take(obj: T, index: NDArray[np.intp]) -> T:
    """The rows ``index`` of every array of the dataclass ``obj`` (static values kept)."""
    names = [f.name for f in fields(obj) if f.init]  # type: ignore[arg-type]
    values = {name: _take(getattr(obj, name), index) for name in names}
    return replace(obj, **values)  # type: ignore[type-var]


def concat(parts: Sequence[T]) -> T:
    """One batch of the episodes of ``parts``, dataclasses of one type.

    Raises:
        ValueError: their static values (anything not an array) differ, naming the field.
    """
    first = parts[0]
    if len(parts) == 1:
        return first
    values = {
        f.name: _concat(f.name, [getattr(p, f.name) for p in parts])
        for f in fields(first)  # type: ignore[arg-type]
        if f.init
    }
    return replace(first, **values)  # type: ignore[type-var]


__all__ = ["concat", "take"]
