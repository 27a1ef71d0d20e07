"""Validated scenario configuration (pydantic), field paths, batches and the paper presets.

A :class:`Scenario` describes one episode: the evader, any number of pursuers, each
steered by a component chosen by ``kind`` (:mod:`aacas.components.base`), scripted
obstacles, wind, and the game's clock and end conditions. Configs reject unknown
keys, NaN and infinities, and name the field in every error. Units are SI (m, s,
rad, m/s, rad/s).

Fields are named by dotted paths with list indices: ``evader.speed``,
``pursuers[1].x``, ``obstacles[0].coeffs_x[1]``; ``pursuer.x`` is short for
``pursuers[0].x``.

Presets:

- ``paper-v1``: the original code that produced Table I and Figs. 5-8, 10-13
  (unbounded turn rate, lead factor 0.5, V1 adaptive rules).
- ``paper-v2``: the later code behind Fig. 9 (evader turn rate clipped to
  ``u_max = 2``, pursuer unclipped, lead factor 0.4, V2 adaptive rules).
"""

from __future__ import annotations

import copy
import math
import re
import typing
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from typing import Any, Literal, cast

import numpy as np
from numpy.typing import NDArray
from pydantic import (
    BaseModel,
    Field,
    SerializeAsAny,
    ValidationError,
    field_validator,
    model_serializer,
    model_validator,
)
from pydantic.fields import FieldInfo

from aacas.components.agents.lead_point import lead_point_heading
from aacas.components.base import (
    DEFAULT_DISTURBANCE,
    DEFAULT_SENSOR,
    MAX_RATE,
    STRICT,
    Agent,
    AgentConfig,
    EvaderConfig,
    Position,
    Positive,
    PursuerConfig,
    component,
    episode_keys,
)
from aacas.components.disturbances.base import (
    DisturbanceConfig,
    DisturbanceContext,
    disturbance_setup,
)
from aacas.components.filters.base import FilterConfig, FilterContext, filter_setup
from aacas.components.monitors import FIELDS as WELL_CLEAR_FIELDS
from aacas.components.monitors import WellClear
from aacas.components.sensors.base import SensorConfig, SensorContext, sensor_setup
from aacas.core.errors import ConfigError
from aacas.core.kinematics import Unicycle, wrap_angle
from aacas.core.obstacles import PolynomialPaths
from aacas.scenario.setup import GameSetup

VARIANTS: tuple[str, ...] = ("original", "convergence", "radius", "both")
DEFAULT_EVADER = "aacas"
DEFAULT_PURSUER = "lead_point"
#: The shortest and longest Euler step (s), and the longest time limit (s).
MIN_DT, MAX_DT, MAX_T = 1e-5, 1.0, 1e5
#: The largest seed: every seed up to it is exact as a float64 column.
MAX_SEED = 2**53


class ObstacleConfig(BaseModel):
    """A scripted obstacle on the path ``p(t) = c0 + c1 t + c2 t^2`` (m, t in s)."""

    model_config = STRICT

    kind: Literal["polynomial"] = Field("polynomial", description="obstacle model")
    coeffs_x: list[Position] = Field(
        min_length=1, max_length=3, description="x coefficients c0, c1, c2 (m, m/s, m/s^2)"
    )
    coeffs_y: list[Position] = Field(
        min_length=1, max_length=3, description="y coefficients c0, c1, c2 (m, m/s, m/s^2)"
    )

    @model_validator(mode="before")
    @classmethod
    def _from_path(cls, data: Any) -> Any:
        # ``path = [[c0x, c0y], [c1x, c1y], ...]`` is the same obstacle, pairwise.
        if isinstance(data, Mapping) and "path" in data:
            data = dict(data)
            path = data.pop("path")
            if not isinstance(path, list | tuple) or not all(
                isinstance(p, list | tuple) and len(p) == 2 for p in path
            ):
                raise ValueError("path must be a list of [cx, cy] pairs")
            data["coeffs_x"] = [p[0] for p in path]
            data["coeffs_y"] = [p[1] for p in path]
        return data

    @model_validator(mode="after")
    def _same_degree(self) -> ObstacleConfig:
        if len(self.coeffs_x) != len(self.coeffs_y):
            raise ValueError("coeffs_x and coeffs_y need the same number of coefficients")
        return self


class _KindErrors(ValueError):
    """Errors of a component's parameter model, already formatted with their paths."""


def _agent_config(role: str, data: Any, where: str) -> AgentConfig:
    """Validate one agent's table with its kind's model (``where`` prefixes error paths)."""
    if isinstance(data, AgentConfig):
        return data
    if not isinstance(data, Mapping):
        raise _KindErrors(f"{where}: expected a table of fields, got {data!r}")
    kind = data.get("kind", DEFAULT_EVADER if role == "evader" else DEFAULT_PURSUER)
    if not isinstance(kind, str):
        raise _KindErrors(f"{where}.kind = {kind!r}: expected a kind name")
    try:
        comp = component(role, kind)
    except ConfigError as exc:
        raise _KindErrors(f"{where}.kind = {kind!r}: {exc}") from None
    data = {**data, "kind": kind}
    if role == "evader":
        for part in ("filter", "sensor"):
            if isinstance(data.get(part), Mapping):
                data[part] = _part_config(part, data[part], f"{where}.{part}")
    try:
        return cast(AgentConfig, comp.Config.model_validate(data))
    except ValidationError as exc:
        raise _KindErrors(format_validation_error(exc, where, comp.Config)) from None


def _part_config(role: str, data: Mapping[str, Any], where: str) -> FilterConfig | SensorConfig:
    """Validate a filter's or a sensor's table with its kind's model (errors name ``where``).

    A sensor's table without a kind is the built-in noisy sensor's.
    """
    kind = data.get("kind", DEFAULT_SENSOR if role == "sensor" else None)
    if not isinstance(kind, str):
        raise _KindErrors(f"{where}.kind = {kind!r}: expected a {role} kind name")
    try:
        model = component(role, kind).Config
    except ConfigError as exc:
        raise _KindErrors(f"{where}.kind = {kind!r}: {exc}") from None
    try:
        return cast(FilterConfig | SensorConfig, model.model_validate({**data, "kind": kind}))
    except ValidationError as exc:
        raise _KindErrors(format_validation_error(exc, where, model)) from None


def _default_evader() -> EvaderConfig:
    return cast(EvaderConfig, _agent_config("evader", {}, "evader"))


def _default_pursuer() -> PursuerConfig:
    return cast(PursuerConfig, _agent_config("pursuer", {}, "pursuers[0]"))


class Scenario(BaseModel):
    """One episode of the game."""

    model_config = STRICT

    dt: float = Field(0.01, ge=MIN_DT, le=MAX_DT, description="Euler step (s)")
    t_max: float = Field(
        15.0, gt=0, le=MAX_T, description="time limit (s); a time-out counts as success"
    )
    collision_radius: Positive = Field(2.0, description="collision when separation < this (m)")
    goal_radius: Positive = Field(1.0, description="goal reached when distance < this (m)")
    collision_check: Literal["endpoint", "swept"] = Field(
        "endpoint",
        description="test separations at step ends only, as the original, or also within steps",
    )
    wind_x: float = Field(
        0.0, ge=-MAX_RATE, le=MAX_RATE, description="constant wind x, moves every aircraft (m/s)"
    )
    wind_y: float = Field(
        0.0, ge=-MAX_RATE, le=MAX_RATE, description="constant wind y, moves every aircraft (m/s)"
    )
    seed: int = Field(
        0, ge=0, le=MAX_SEED, description="seed of the per-episode random streams (-)"
    )
    evader: SerializeAsAny[EvaderConfig] = Field(default_factory=lambda: _default_evader())
    pursuers: list[SerializeAsAny[PursuerConfig]] = Field(
        default_factory=lambda: [_default_pursuer()]
    )
    obstacles: list[ObstacleConfig] = Field(default_factory=list)
    well_clear: WellClear | None = Field(
        None, description="thresholds of the DAA metrics; none: the metrics are not computed"
    )
    turbulence: SerializeAsAny[DisturbanceConfig] | None = Field(
        None, description="gusts on every aircraft (none = no turbulence; docs/sensing.md)"
    )

    @model_serializer(mode="wrap")
    def _drop_absent(self, handler: Any) -> Any:
        # No turbulence table is left out, so scenarios without one dump as before.
        out = handler(self)
        if isinstance(out, dict) and out.get("turbulence", 0) is None:
            out.pop("turbulence")
        return out

    def __init__(self, **data: Any) -> None:
        try:
            super().__init__(**data)
        except ValidationError as exc:
            raise ConfigError(format_validation_error(exc, model=type(self))) from None

    @model_validator(mode="before")
    @classmethod
    def _kinds(cls, data: Any) -> Any:
        if not isinstance(data, Mapping):
            return data
        data = dict(data)
        if "pursuer" in data:
            # ``pursuer`` is short for the first of ``pursuers``.
            one = data.pop("pursuer")
            rest = list(data.get("pursuers") or [{}])
            first = rest[0] if rest else {}
            if isinstance(one, Mapping) and isinstance(first, Mapping | AgentConfig):
                base = first.model_dump() if isinstance(first, AgentConfig) else dict(first)
                rest[0] = _merge_agent(base, one)
            else:
                rest[0] = one
            data["pursuers"] = rest
        if "evader" in data:
            data["evader"] = _agent_config("evader", data["evader"], "evader")
        if "pursuers" in data:
            if not isinstance(data["pursuers"], list | tuple):
                raise _KindErrors(f"pursuers = {data['pursuers']!r}: expected a list of tables")
            data["pursuers"] = [
                _agent_config("pursuer", p, f"pursuers[{i}]")
                for i, p in enumerate(data["pursuers"])
            ]
        return data

    @field_validator("turbulence", mode="before")
    @classmethod
    def _turbulence_kind(cls, value: Any) -> Any:
        # The table's kind picks its model: "dryden" (the default), "sequence", or another
        # registered disturbance.
        if not isinstance(value, Mapping):
            return value
        kind = value.get("kind", DEFAULT_DISTURBANCE)
        if not isinstance(kind, str):
            raise ValueError(f"turbulence.kind = {kind!r}: expected a disturbance kind name")
        try:
            model = component("disturbance", kind).Config
        except ConfigError as exc:
            raise ValueError(f"turbulence.kind = {kind!r}: {exc}") from None
        try:
            return model.model_validate({**value, "kind": kind})
        except ValidationError as exc:
            raise ValueError(format_validation_error(exc, "turbulence", model)) from None

    @model_validator(mode="after")
    def _step_fits(self) -> Scenario:
        if self.dt > self.t_max:
            raise ValueError(f"dt ({self.dt}) is longer than t_max ({self.t_max})")
        return self

    @field_validator("evader")
    @classmethod
    def _evader_kind(cls, value: EvaderConfig) -> EvaderConfig:
        if component("evader", value.kind).Config is not type(value):
            raise ValueError(f"the config of kind {value.kind!r} must be its kind's model")
        return value

    @property
    def pursuer(self) -> PursuerConfig:
        """The first pursuer's config."""
        if not self.pursuers:
            raise ConfigError("pursuer: the scenario has no pursuers")
        return self.pursuers[0]

    @property
    def active_pursuers(self) -> list[PursuerConfig]:
        """The pursuers that take part (``enabled``)."""
        return [p for p in self.pursuers if p.enabled]

    # ---- construction helpers -------------------------------------------------------
    @classmethod
    def from_dict(cls, data: Mapping[str, Any], base: Scenario | None = None) -> Scenario:
        """Validate ``data`` (nested dict) on top of ``base``; errors raise :class:`ConfigError`."""
        if not isinstance(data, Mapping):
            raise ConfigError(f"scenario = {data!r}: expected a table of fields")
        merged = _merge_scenario(base.model_dump() if base is not None else {}, data)
        try:
            return cls.model_validate(merged)
        except ValidationError as exc:
            raise ConfigError(format_validation_error(exc, model=cls)) from None

    def with_values(self, values: Mapping[str, Any]) -> Scenario:
        """A copy with fields set by path, e.g. ``{"pursuer.x": 3.0}``, validated."""
        data = self.model_dump()
        for path, value in values.items():
            parts = parse_path(canonical(path))
            if parts[-1] == "kind" and parts[0] in ("evader", "pursuers") and "filter" not in parts:
                # A new kind keeps only the fields its model has, and brings its own
                # defaults, so that a later path of these values may set one of them.
                agent = _merge_agent(_get(data, parts[:-1]), {"kind": value})
                _set(data, parts[:-1], _with_defaults(parts[0], agent), path)
                continue
            part = parts[1] if len(parts) == 3 and parts[0] == "evader" else None
            if part in ("filter", "sensor") and parts[2] == "kind":
                old = data["evader"].get(part)
                if isinstance(old, dict):
                    # A new filter or sensor kind keeps only the fields its model has.
                    try:
                        names = component(part, value).Config.model_fields
                    except (ConfigError, TypeError):
                        names = old
                    data["evader"][part] = {k: v for k, v in old.items() if k in names}
            if parts[0] == "well_clear" and data.get("well_clear") is None:
                data["well_clear"] = WellClear().model_dump()  # a threshold turns the metrics on
            _set(data, parts, value, path)
        return Scenario.from_dict(data)

    def get(self, path: str) -> Any:
        """The value at a field path, e.g. ``"evader.speed"`` or ``"pursuers[1].x"``."""
        obj: Any = self
        for part in parse_path(canonical(path)):
            obj = obj[part] if isinstance(part, int) else getattr(obj, part)
        return obj


def _merge_agent(base: Mapping[str, Any], update: Mapping[str, Any]) -> dict[str, Any]:
    """An agent's table updated by ``update``; a new kind keeps only the fields it has."""
    new_kind = update.get("kind")
    if new_kind is not None and new_kind != base.get("kind"):
        role = "evader" if "goal_x" in base else "pursuer"
        if not isinstance(new_kind, str):
            return {**base, **update}
        try:
            names = component(role, new_kind).Config.model_fields
        except ConfigError:
            names = {}
        try:
            old = component(role, base["kind"]).Config.model_fields
        except (ConfigError, KeyError, TypeError):
            old = {}
        # A field left at the old kind's default takes the new kind's (a pursuer kind
        # with a finite default u_max gets it even where the old kind's was none).
        base = {
            k: v
            for k, v in base.items()
            if k in names
            and not (k in old and v == old[k].default and names[k].default != old[k].default)
        }
    return {**base, **update}


def _with_defaults(where: Any, agent: dict[str, Any]) -> dict[str, Any]:
    """``agent`` with its kind's defaults for the fields it lacks (as it is if it is invalid)."""
    role = "evader" if where == "evader" else "pursuer"
    try:
        config = component(role, agent["kind"]).Config
        defaults = config.model_validate(agent).model_dump()
    except (ConfigError, ValidationError, KeyError, TypeError):
        return agent
    return {**defaults, **agent}


def _merge_scenario(base: dict[str, Any], update: Mapping[str, Any]) -> dict[str, Any]:
    out = copy.deepcopy(base)
    for key, value in update.items():
        if key == "evader" and isinstance(value, Mapping) and isinstance(out.get(key), dict):
            out[key] = _merge_agent(out[key], value)
        elif key == "pursuer" and isinstance(value, Mapping) and out.get("pursuers"):
            out["pursuers"][0] = _merge_agent(out["pursuers"][0], value)
        elif key == "well_clear" and isinstance(value, Mapping) and isinstance(out.get(key), dict):
            out[key] = {**out[key], **value}
        else:
            out[key] = value
    return out


def format_validation_error(
    exc: ValidationError, prefix: str = "", model: type[BaseModel] | None = None
) -> str:
    """One line per problem: ``field.path = value: message``.

    ``model``: the model validated; an unknown key then names the nearest known one.
    """
    lines = []
    for err in exc.errors():
        msg = err["msg"].removeprefix("Value error, ")
        loc = format_path([prefix, *err["loc"]] if prefix else list(err["loc"]))
        if not err["loc"] and err["type"] == "value_error" and not prefix:
            lines.append(msg)  # already formatted by a nested model, or a model-wide rule
        elif err["type"] == "extra_forbidden":
            near = nearest_key(model, err["loc"])
            hint = ""
            if near:
                head = [prefix, *err["loc"][:-1]] if prefix else list(err["loc"][:-1])
                hint = f"; did you mean {format_path([*head, near])}?"
            lines.append(f"{loc}: unknown key{hint}")
        elif err["type"] == "missing":
            lines.append(f"{loc}: missing")
        elif loc and msg.startswith(loc):
            lines.append(msg)  # a nested model's error, already naming its path
        elif "input" in err and not isinstance(err["input"], dict):
            lines.append(f"{loc or 'config'} = {err['input']!r}: {msg}")
        else:
            lines.append(f"{loc or 'config'}: {msg}")
    return "; ".join(lines)


def nearest_key(model: type[BaseModel] | None, loc: tuple[Any, ...]) -> str:
    """The known key of ``model`` nearest the unknown one at ``loc`` (``""`` if none is near)."""
    import difflib
    import typing

    def inner(annotation: Any) -> type[BaseModel] | None:
        if isinstance(annotation, type) and issubclass(annotation, BaseModel):
            return annotation
        for arg in typing.get_args(annotation):
            found = inner(arg)
            if found is not None:
                return found
        return None

    cls = model
    for part in loc[:-1]:
        if cls is None:
            return ""
        if isinstance(part, int):
            continue
        info = cls.model_fields.get(str(part))
        cls = inner(info.annotation) if info is not None else None
    if cls is None or not loc:
        return ""
    keys = [a for name, f in cls.model_fields.items() for a in (name, f.alias) if a]
    near = difflib.get_close_matches(str(loc[-1]), keys, n=1, cutoff=0.6)
    return near[0] if near else ""


# ---- field paths ---------------------------------------------------------------------------
_PART = re.compile(r"([A-Za-z_][A-Za-z0-9_]*)((?:\[\d+\])*)")


def parse_path(path: str) -> list[str | int]:
    """``"pursuers[1].x"`` -> ``["pursuers", 1, "x"]``."""
    parts: list[str | int] = []
    for chunk in path.split("."):
        m = _PART.fullmatch(chunk)
        if m is None:
            raise ConfigError(f"{path!r} is not a field path (like evader.speed or pursuers[1].x)")
        parts.append(m.group(1))
        parts.extend(int(i) for i in re.findall(r"\[(\d+)\]", m.group(2)))
    return parts


def format_path(parts: list[Any]) -> str:
    """``["pursuers", 1, "x"]`` -> ``"pursuers[1].x"``."""
    out = ""
    for p in parts:
        if isinstance(p, int):
            out += f"[{p}]"
        elif p != "":
            out += f".{p}" if out else str(p)
    return out


def canonical(path: str) -> str:
    """The path with the ``pursuer.`` short form spelled out (``pursuers[0].``)."""
    if path.startswith("pursuer."):
        return "pursuers[0]." + path[len("pursuer.") :]
    return path


def _get(data: Any, parts: list[str | int]) -> Any:
    for part in parts:
        data = data[part]
    return data


def _set(data: dict[str, Any], parts: list[str | int], value: Any, path: str) -> None:
    node: Any = data
    for i, part in enumerate(parts[:-1]):
        if isinstance(part, int):
            if not isinstance(node, list) or part >= len(node):
                have = len(node) if isinstance(node, list) else 0
                raise ConfigError(f"{path}: no entry {part} ({format_path(parts[:i])} has {have})")
            node = node[part]
        else:
            if not isinstance(node, dict) or part not in node:
                raise ConfigError(f"unknown scenario field {path!r}{_did_you_mean(node, parts, i)}")
            node = node[part]
    last = parts[-1]
    if isinstance(last, int):
        if not isinstance(node, list) or last >= len(node):
            raise ConfigError(f"{path}: no entry {last}")
    elif not isinstance(node, dict) or (last not in node and not _optional_table(parts)):
        hint = _did_you_mean(node, parts, len(parts) - 1)
        raise ConfigError(f"unknown scenario field {path!r}{hint}")
    node[last] = value


#: Optional tables that a dump leaves out when absent (``evader.filter``, ...): a path may
#: set them whole.
OPTIONAL_TABLES = {("evader", "filter"), ("evader", "sensor"), ("turbulence",), ("well_clear",)}


def _optional_table(parts: list[str | int]) -> bool:
    return tuple(parts) in OPTIONAL_TABLES


def _did_you_mean(node: Any, parts: list[str | int], i: int) -> str:
    """``"; did you mean evader.speed?"``: the key of ``node`` nearest ``parts[i]``."""
    import difflib

    keys = [str(k) for k in node] if isinstance(node, dict) else []
    near = difflib.get_close_matches(str(parts[i]), keys, n=1, cutoff=0.6)
    return f"; did you mean {format_path([*parts[:i], near[0]])}?" if near else ""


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


# ---- batches -------------------------------------------------------------------------------
def _optional(value: Any, none: float) -> float:
    return none if value is None or value == "aim" else float(value)


def _columns(
    model: BaseModel,
    prefix: str,
    overrides: Mapping[str, np.ndarray],
    n: int,
) -> dict[str, NDArray[Any]]:
    """Per-episode columns of every field of an agent's model but ``kind``."""
    out: dict[str, NDArray[Any]] = {}
    for name, info in type(model).model_fields.items():
        if name in ("kind", "filter"):
            continue
        path = f"{prefix}.{name}"
        value = getattr(model, name)
        if isinstance(value, list):  # one float column per entry: name[0], name[1], ...
            for j, v in enumerate(value):
                key = f"{path}[{j}]"
                raw = overrides[key] if key in overrides else float(v)
                out[f"{name}[{j}]"] = np.array(np.broadcast_to(np.asarray(raw, float), (n,)))
            continue
        numeric = _is_numeric(info.annotation) and not isinstance(getattr(model, name), bool)
        none = math.inf if name == "u_max" else math.nan
        if path in overrides:
            raw = np.asarray(overrides[path], dtype=float if numeric else object)
            out[name] = np.array(np.broadcast_to(raw, (n,)))
        elif numeric:
            out[name] = np.full(n, _optional(getattr(model, name), none))
        else:
            out[name] = np.full(n, getattr(model, name), dtype=object)
    return out


def _agent(
    role: str, cfg: AgentConfig, prefix: str, overrides: Mapping[str, np.ndarray], n: int
) -> tuple[Agent, NDArray[np.float64], dict[str, NDArray[Any]]]:
    comp = component(role, cfg.kind)
    cols = _columns(cfg, prefix, overrides, n)
    heading = np.asarray(cols["heading"], dtype=float)
    # Any finite heading is the same angle wrapped (NaN, 'aim', stays NaN).
    heading = np.where(np.abs(heading) > math.pi, wrap_angle(heading), heading)
    state = Unicycle.at(
        np.asarray(cols["x"], dtype=float),
        np.asarray(cols["y"], dtype=float),
        np.nan_to_num(heading),
        np.asarray(cols["speed"], dtype=float),
    )
    agent = Agent(
        comp,
        state,
        np.asarray(cols["gain"], dtype=float),
        np.asarray(cols["u_max"], dtype=float),
        comp.prepare(cols),
        _static_values(comp, cfg),
    )
    return agent, heading, cols


def _static_values(comp: Any, cfg: AgentConfig) -> tuple[tuple[str, Any], ...]:
    """The batch's value of each of the component's static fields, sorted by name.

    Static fields cannot be overridden per episode (:func:`build_setup` refuses), so
    the config's value is the whole batch's: a float for a number, else the value
    (a list as a tuple, so that batches can be keyed by it).

    Raises:
        TypeError: a static field that its config does not have (a component bug).
    """
    out = []
    for name in sorted(comp.static_fields):
        if name not in type(cfg).model_fields:
            raise TypeError(
                f"{type(comp).__name__}.static_fields names {name!r}, not a field of its Config"
            )
        value = getattr(cfg, name)
        if isinstance(value, int | float) and not isinstance(value, bool):
            value = float(value)
        elif isinstance(value, list):
            value = tuple(value)
        out.append((name, value))
    return tuple(out)


def _override(scenario: Scenario, spec: FieldSpec, values: Any) -> np.ndarray:
    """One field's per-episode values, checked: a scalar or a 1-D array of valid values."""
    raw = np.asarray(values, dtype=object if spec.categorical else None)
    if raw.ndim > 1:
        raise ConfigError(f"{spec.path}: expected one value per episode, got shape {raw.shape}")
    if spec.categorical:
        seen: dict[str, Any] = {}
        for v in raw.reshape(-1):
            seen.setdefault(repr(v), v)
        for v in seen.values():
            value = v.item() if isinstance(v, np.generic) else v
            scenario.with_values({spec.path: value})  # raises, naming the field and value
        return raw
    if raw.dtype == object:
        bad = [v for v in raw.reshape(-1) if isinstance(v, bool | np.bool_) or not _number(v)]
        if bad:
            raise ConfigError(f"{spec.path} = {bad[0]!r}: expected a number")
        none = math.inf if spec.path.endswith(".u_max") else math.nan
        raw = np.array([none if v is None else v for v in raw.reshape(-1)], dtype=float)
    elif raw.dtype.kind not in "iuf":
        first = raw.reshape(-1)[0].item() if raw.size else ""
        raise ConfigError(f"{spec.path} = {first!r}: expected numbers, got {raw.dtype} values")
    column = np.asarray(raw, dtype=float)
    spec.check(column)
    return column


def _number(value: Any) -> bool:
    return isinstance(value, int | float | np.integer | np.floating) or value is None


def build_setup(
    scenario: Scenario,
    overrides: Mapping[str, np.ndarray] | None = None,
    n: int | None = None,
    episodes: NDArray[np.integer[Any]] | None = None,
) -> GameSetup:
    """Arrays for a batch of ``n`` episodes of ``scenario``, fields overridden per episode.

    Args:
        scenario: the base scenario (its static fields apply to the whole batch).
        overrides: per-episode values, ``(n,)`` arrays keyed by per-episode field paths;
            NaN in a pursuer's ``heading`` means 'aim', ``inf`` in a ``u_max`` means
            unbounded; names and flags as object arrays.
        n: batch size (default: the overrides' length, else 1).
        episodes: each episode's index in its sweep (keys its random stream; default
            ``0..n-1``).
    """
    specs = {s.path: s for s in scenario_fields(scenario)}
    given = dict(overrides or {})
    over: dict[str, np.ndarray] = {}
    for path, values in given.items():
        key = canonical(path)
        spec = specs.get(key)
        if spec is None:
            field_spec(path, scenario)  # raises, naming the nearest fields
        elif not spec.per_episode:
            raise ConfigError(f"{path!r} cannot vary within a batch (one batch per value)")
        else:
            over[key] = _override(scenario, spec, values)
    lengths = {k: len(v) for k, v in over.items() if v.ndim == 1}
    if n is None:
        n = next(iter(lengths.values())) if lengths else 1
    if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 0:
        raise ConfigError(f"n = {n!r}: the batch size must be a whole number >= 0")
    n = int(n)
    for key, length in lengths.items():
        if length != n:
            raise ConfigError(f"{key}: {length} values for a batch of {n} episodes")
    if "t_max" in over and n and np.any(over["t_max"] < scenario.dt):
        t_max = np.atleast_1d(over["t_max"])  # a scalar override is one value for all
        short = float(t_max[np.argmax(t_max < scenario.dt)])
        raise ConfigError(f"t_max = {short!r}: shorter than dt ({scenario.dt})")

    def col(path: str) -> np.ndarray:
        if path in over:
            return np.array(np.broadcast_to(np.asarray(over[path], dtype=float), (n,)))
        return np.full(n, float(scenario.get(path)))

    evader, _, _ = _agent("evader", scenario.evader, "evader", over, n)
    cols = _columns(scenario.evader, "evader", over, n)
    pursuers = []
    for i, cfg in enumerate(scenario.pursuers):
        if not cfg.enabled:
            continue
        agent, heading, pcols = _agent("pursuer", cfg, f"pursuers[{i}]", over, n)
        aim = np.isnan(heading)
        if aim.any():
            first = agent.component.initial_heading(agent.state, evader.state, agent.params)
            lead = np.asarray(pcols["aim_lead"], dtype=float)
            if np.isfinite(lead).any():
                s = agent.state
                paper = lead_point_heading(evader.state, s.x, s.y, np.nan_to_num(lead))
                first = np.where(np.isfinite(lead), paper, first)
            heading = np.where(aim, first, heading)
            s = agent.state
            agent = Agent(
                agent.component,
                Unicycle.at(s.x, s.y, heading, s.speed),
                agent.gain,
                agent.u_max,
                agent.params,
                agent.static,
            )
        pursuers.append(agent)
    paths = None
    if scenario.obstacles:
        degree = max(len(o.coeffs_x) for o in scenario.obstacles)
        coeffs = np.zeros((n, len(scenario.obstacles), degree, 2))
        for k, o in enumerate(scenario.obstacles):
            for j in range(len(o.coeffs_x)):
                coeffs[:, k, j, 0] = col(f"obstacles[{k}].coeffs_x[{j}]")
                coeffs[:, k, j, 1] = col(f"obstacles[{k}].coeffs_y[{j}]")
        paths = PolynomialPaths(coeffs)
    flt = None
    if scenario.evader.filter is not None:
        fcfg = scenario.evader.filter
        fcols = {
            k: v for k, v in _columns(fcfg, "evader.filter", over, n).items() if v.dtype != object
        }
        context = FilterContext(
            n=n,
            dt=scenario.dt,
            collision_radius=col("collision_radius"),
            evader=evader,
            evader_config=scenario.evader,
            pursuers=tuple(pursuers),
            n_paths=len(scenario.obstacles),
        )
        flt = filter_setup(component("filter", fcfg.kind), fcfg, fcols, context)
    seeds = col("seed").astype(np.int64)
    ids = np.arange(n) if episodes is None else np.asarray(episodes, dtype=np.int64)
    if len(ids) != n:
        raise ConfigError(f"episodes: {len(ids)} indices for {n} episodes")
    return GameSetup(
        evader=evader,
        goal_x=np.asarray(cols["goal_x"], dtype=float),
        goal_y=np.asarray(cols["goal_y"], dtype=float),
        pursuers=tuple(pursuers),
        paths=paths,
        wind_x=col("wind_x"),
        wind_y=col("wind_y"),
        key=episode_keys(seeds, ids),
        collision_radius=col("collision_radius"),
        goal_radius=col("goal_radius"),
        t_max=col("t_max"),
        dt=scenario.dt,
        swept=scenario.collision_check == "swept",
        well_clear=None
        if scenario.well_clear is None
        else np.stack([col(f) for f in WELL_CLEAR_FIELDS], axis=1),
        filter=flt,
        sensor=_sensor(scenario, over, n),
        turbulence=_disturbance(scenario, over, n, [evader, *pursuers]),
    )


def _disturbance(
    scenario: Scenario, over: Mapping[str, np.ndarray], n: int, aircraft: list[Agent]
) -> Any:
    """The batch's disturbance (``None``: none, or one that moves no aircraft)."""
    cfg = scenario.turbulence
    if cfg is None:
        return None
    cols = {k: v for k, v in _columns(cfg, "turbulence", over, n).items() if v.dtype != object}
    context = DisturbanceContext(
        n=n,
        dt=scenario.dt,
        speeds=tuple(a.state.speed for a in aircraft),
        enabled=tuple(p.enabled for p in scenario.pursuers),
    )
    return disturbance_setup(component("disturbance", cfg.kind), cfg, cols, context)


def _sensor(scenario: Scenario, over: Mapping[str, np.ndarray], n: int) -> Any:
    """The evader's sensor for ``n`` episodes (``None``: perfect sensing)."""
    cfg = scenario.evader.sensor
    if cfg is None:
        return None
    cols = {k: v for k, v in _columns(cfg, "evader.sensor", over, n).items() if v.dtype != object}
    k = sum(p.enabled for p in scenario.pursuers) + len(scenario.obstacles)
    context = SensorContext(n=n, dt=scenario.dt, n_obstacles=k)
    return sensor_setup(component("sensor", cfg.kind), cfg, cols, context)


# ---- presets -----------------------------------------------------------------------------
def _paper_v1() -> Scenario:
    return Scenario()


def _paper_v2() -> Scenario:
    return Scenario.from_dict({"evader": {"rules": "v2", "u_max": 2.0}, "pursuer": {"lead": 0.4}})


PRESETS = {"paper-v1": _paper_v1, "paper-v2": _paper_v2}


def preset(name: str, **fields: Any) -> Scenario:
    """A named preset, optionally with fields set (``preset("paper-v1", **{...})``).

    Args:
        name: ``paper-v1`` or ``paper-v2``.
        **fields: values keyed by dotted path with ``__`` for the dot, e.g.
            ``evader__variant="both"``.
    """
    if name not in PRESETS:
        raise ConfigError(f"unknown preset {name!r}; presets are: {', '.join(PRESETS)}")
    base = PRESETS[name]()
    if fields:
        base = base.with_values({k.replace("__", "."): v for k, v in fields.items()})
    return base
