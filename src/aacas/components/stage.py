"""What the filter, sense and disturb stages share: a component base and a batch part.

Each stage (``aacas.components.filters``, ``.sensors``, ``.disturbances``) has its own
protocol class, derived from :class:`StageComponent`, and its own batch object,
derived from :class:`StagePart`: the component, its per-episode parameters and its
static values. :func:`checked_params` turns a setup's parameters into float arrays of
the batch's length, and :func:`load_kinds` imports the kind modules of a stage's package.
"""

from __future__ import annotations

import importlib
import pkgutil
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any, ClassVar, TypeVar

import numpy as np
from numpy.typing import NDArray

from aacas.core import batching
from aacas.core.kinematics import Array

P = TypeVar("P", bound="StagePart")


class StageComponent:
    """Base of a stage's component: its stage, kind, config model and compiled rule."""

    stage: ClassVar[str]
    kind: ClassVar[str]
    Config: ClassVar[type[Any]]
    #: The compiled engine's rule, if the component has one.
    compiled: ClassVar[Any] = None

    def static_fields(self, config: Any) -> frozenset[str]:
        """Config fields that are one value per batch (the default: ``kind`` only)."""
        return frozenset({"kind"})

    def describe(self) -> str:
        """A one-line description (the class docstring's first line)."""
        return (type(self).__doc__ or self.kind).strip().splitlines()[0]


def component_name(role: str, component: Any) -> str:
    """``role 'kind' (module.Class)``, how errors name a component."""
    cls = type(component)
    return f"{role} {component.kind!r} ({cls.__module__}.{cls.__name__})"


def checked_params(
    name: str, params: Mapping[str, Any], n: int, columns: int | None = None
) -> dict[str, Array]:
    """A setup's parameters as float arrays of ``n`` rows: ``(n,)``, or ``(n, columns)``.

    A scalar becomes ``(n,)``.

    Raises:
        TypeError: an array of another shape (``name`` says whose).
    """
    shapes = [(n,)] + ([] if columns is None else [(n, columns)])
    out: dict[str, Array] = {}
    for key, value in params.items():
        a = np.array(value, dtype=float)
        if a.ndim == 0:
            a = np.full(n, float(a))
        if a.shape not in shapes:
            want = " or ".join(str(s) for s in shapes)
            raise TypeError(f"{name}: parameter {key!r} has shape {a.shape}, not {want}")
        out[str(key)] = a
    return out


def checked_memory(name: str, memory: Mapping[str, Any], n: int) -> dict[str, NDArray[Any]]:
    """A component's per-episode memory, checked: arrays with ``n`` episodes on axis 0.

    Raises:
        TypeError: an entry that is not such an array (``name`` says whose).
    """
    for key, arr in memory.items():
        if not isinstance(arr, np.ndarray) or arr.ndim == 0 or arr.shape[0] != n:
            raise TypeError(f"{name}: memory {key!r} is not an array of {n} episodes")
    return dict(memory)


@dataclass(frozen=True)
class StagePart:
    """A stage's component in ``B`` episodes: the component, parameters and static values.

    Attributes:
        component: the component (shared by the batch).
        params: its per-episode parameters, ``(B, ...)`` arrays.
        static: its static values, ``(name, value)`` pairs sorted by name: batches with
            other values never merge.
    """

    component: Any
    params: Mapping[str, Array]
    static: tuple[tuple[str, Any], ...] = ()
    #: What the parts are called in errors ("filters", ...).
    what: ClassVar[str] = "components"

    @property
    def kind(self) -> str:
        """The component's kind."""
        return str(self.component.kind)

    def key(self) -> tuple[Any, ...]:
        """What two batches must share to run together."""
        return (type(self.component), tuple(sorted(self.params)), self.static)

    def take(self: P, index: NDArray[np.intp]) -> P:
        """Rows ``index``."""
        return batching.take(self, index)

    @classmethod
    def concat(cls: type[P], parts: list[P]) -> P:
        """One batch over the episodes of ``parts`` (they must share :meth:`key`)."""
        if any(p.key() != parts[0].key() for p in parts):
            raise ValueError(f"cannot merge batches with different {cls.what}")
        return batching.concat(parts)


def load_kinds(package: str, path: Iterable[str], support: frozenset[str]) -> None:
    """Import every module of ``package`` (at ``path``) but ``support`` and private ones."""
    for info in sorted(pkgutil.iter_modules(list(path)), key=lambda m: m.name):
        if info.name not in support and not info.name.startswith("_"):
            importlib.import_module(f"{package}.{info.name}")


__all__ = [
    "StageComponent",
    "StagePart",
    "checked_memory",
    "checked_params",
    "component_name",
    "load_kinds",
]
