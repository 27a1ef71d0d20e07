"""The scalar fields of a scenario: paths, descriptions, units, bounds, which are per-episode."""

from __future__ import annotations

import math
import re
import typing
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from pydantic import (
    BaseModel,
)
from pydantic.fields import FieldInfo

from aacas.components.base import (
    component,
)
from aacas.core.errors import ConfigError
from aacas.scenario.models import Scenario
from aacas.scenario.paths import canonical


@dataclass(frozen=True)
class FieldSpec:
    """A scalar field of a scenario.

    Attributes:
        path: its canonical path.
        description: the model's description (units in parentheses).
        default: its value in the scenario the spec was read from.
        per_episode: may differ between the episodes of one batch.
        categorical: names or flags rather than numbers.
    """

    path: str
    description: str
    default: Any
    per_episode: bool
    categorical: bool
    bounds: Bounds = None

    @property
    def units(self) -> str:
        """Units, read from the description (``""`` if none)."""
        match = _UNIT.search(self.description)
        return match.group(1) if match else ""

    @property
    def range(self) -> str:
        """The valid values of a number, e.g. ``(0, 1000]`` (``""`` for other fields)."""
        if self.categorical:
            return ""
        if self.bounds is None:
            return "finite"
        (low, low_open), (high, high_open) = self.bounds
        return f"{'(' if low_open else '['}{low:g}, {high:g}{')' if high_open else ']'}"

    def check(self, values: NDArray[Any]) -> None:
        """Raise :class:`ConfigError` naming the first value of ``values`` out of range.

        ``values`` is a float column: NaN stands for ``'aim'`` in a pursuer's heading and
        for none in its ``aim_lead``, ``inf`` for an unbounded ``u_max``; nowhere else are
        they valid.
        """
        v = np.atleast_1d(np.asarray(values, dtype=float))  # a scalar is one value
        special = np.zeros(v.shape, dtype=bool)
        if self.path.endswith(".u_max"):
            special = np.isposinf(v)
        elif self.path.startswith("pursuers[") and self.path.endswith((".heading", ".aim_lead")):
            special = np.isnan(v)
        bad = ~np.isfinite(v) & ~special
        if self.bounds is not None:
            (low, low_open), (high, high_open) = self.bounds
            with np.errstate(invalid="ignore"):
                bad |= ~special & ((v <= low) if low_open else (v < low))
                bad |= ~special & ((v >= high) if high_open else (v > high))
        fraction = np.isfinite(v) & (v != np.round(v))
        if self.path == "seed" and fraction.any():
            raise ConfigError(f"seed = {float(v[fraction][0])!r}: not a whole number")
        if bad.any():
            first = v[np.flatnonzero(bad)[0]]
            raise ConfigError(
                f"{self.path} = {float(first)!r}: out of range; valid: {self.range or 'finite'}"
                f" ({int(bad.sum())} of {v.size} values)"
            )


#: A number's bounds, ``((low, open), (high, open))``, or ``None`` (any finite value).
Bounds = tuple[tuple[float, bool], tuple[float, bool]] | None
#: Units: the first parenthesised group that ends a clause ("gain (1/s), for ...").
_UNIT = re.compile(r"\(([^()]*)\)(?=\s*(?:$|[,;]))")
#: Scenario-level fields shared by a whole batch; sweeping them runs one batch per value.
STATIC_FIELDS = frozenset({"dt", "collision_check"})
#: Optional sub-tables (listed with their fields, all static, where present).
_SUBTABLES = frozenset({"sensor", "turbulence"})


def _is_numeric(annotation: Any) -> bool:
    if annotation in (float, int):
        return annotation is not bool
    args = typing.get_args(annotation)
    if typing.get_origin(annotation) is typing.Annotated:
        return _is_numeric(args[0])
    return any(_is_numeric(a) for a in args if a is not type(None))


def _constraints(info: Any, annotation: Any) -> list[Any]:
    """Every constraint object of a field: its own and those of its (nested) types."""
    found = list(getattr(info, "metadata", None) or [])
    for arg in typing.get_args(annotation):
        if isinstance(arg, FieldInfo):
            found += arg.metadata
        elif not isinstance(arg, str | int | float):
            found += _constraints(None, arg)
    return found


def field_bounds(info: Any) -> Bounds:
    """A numeric field's bounds from its model (``None`` if it has none)."""
    low, high = (-math.inf, False), (math.inf, False)
    for c in _constraints(info, info.annotation):
        if getattr(c, "gt", None) is not None:
            low = (float(c.gt), True)
        elif getattr(c, "ge", None) is not None:
            low = (float(c.ge), False)
        if getattr(c, "lt", None) is not None:
            high = (float(c.lt), True)
        elif getattr(c, "le", None) is not None:
            high = (float(c.le), False)
    if math.isinf(low[0]) and math.isinf(high[0]):
        return None
    return low, high


def _model_fields(model: BaseModel, prefix: str, static: frozenset[str]) -> Iterator[FieldSpec]:
    for name, info in type(model).model_fields.items():
        value = getattr(model, name)
        path = f"{prefix}.{name}" if prefix else name
        if value is None and name in _SUBTABLES:
            continue
        if isinstance(value, BaseModel) or (
            isinstance(value, list) and value and isinstance(value[0], BaseModel)
        ):
            continue
        desc = info.description or ""
        bounds = field_bounds(info)
        if isinstance(value, list):
            for j, v in enumerate(value):
                yield FieldSpec(f"{path}[{j}]", desc, v, True, False, bounds)
            continue
        yield FieldSpec(
            path,
            desc,
            value,
            per_episode=name not in static,
            categorical=not _is_numeric(info.annotation) or isinstance(value, bool),
            bounds=bounds,
        )


def scenario_fields(scenario: Scenario) -> list[FieldSpec]:
    """Every scalar field of ``scenario`` (its kinds decide which), in config order."""
    out = [s for s in _model_fields(scenario, "", STATIC_FIELDS) if s.path != "well_clear"]
    ev = scenario.evader
    out += (
        s
        for s in _model_fields(
            ev, "evader", frozenset({"kind"}) | component("evader", ev.kind).static_fields
        )
        if s.path != "evader.filter"  # a table (its fields follow), or none
    )
    if ev.filter is not None:
        static = component("filter", ev.filter.kind).static_fields(ev.filter)
        out += _model_fields(ev.filter, "evader.filter", static)
    if ev.sensor is not None:
        static = component("sensor", ev.sensor.kind).static_fields(ev.sensor)
        out += _model_fields(ev.sensor, "evader.sensor", static)
    for i, p in enumerate(scenario.pursuers):
        static = frozenset({"kind", "enabled"}) | component("pursuer", p.kind).static_fields
        out += _model_fields(p, f"pursuers[{i}]", static)
    for i, o in enumerate(scenario.obstacles):
        out += _model_fields(o, f"obstacles[{i}]", frozenset({"kind"}))
    if scenario.well_clear is not None:
        out += _model_fields(scenario.well_clear, "well_clear", frozenset())
    if scenario.turbulence is not None:
        turb = scenario.turbulence
        static = component("disturbance", turb.kind).static_fields(turb)
        out += _model_fields(turb, "turbulence", static)
    return out


def field_spec(path: str, scenario: Scenario) -> FieldSpec:
    """The spec of one field (``pursuer.`` short form allowed).

    Raises:
        ConfigError: not a scalar field of this scenario, with the nearest names.
    """
    specs = {s.path: s for s in scenario_fields(scenario)}
    key = canonical(path)
    if key in specs:
        return specs[key]
    if key.startswith("well_clear.") and scenario.well_clear is None:
        raise ConfigError(
            f"{path}: the scenario has no well_clear table; add [scenario.well_clear] "
            "(empty for the defaults) to compute the DAA metrics"
        )
    import difflib

    near = difflib.get_close_matches(key, list(specs), n=3, cutoff=0.6)
    hint = f"; did you mean {', '.join(near)}?" if near else "; 'aacas fields' lists them"
    raise ConfigError(f"unknown scenario field {path!r}{hint}")
