"""Validated scenario configuration (pydantic): the :class:`Scenario` and its parts.

A :class:`Scenario` describes one episode: the evader, any number of pursuers, each
steered by a component chosen by ``kind`` (:mod:`aacas.components.base`), scripted
obstacles, wind, and the game's clock and end conditions. Configs reject unknown
keys, NaN and infinities, and name the field in every error. Units are SI (m, s,
rad, m/s, rad/s).

Fields are named by dotted paths (:mod:`aacas.scenario.paths`); the paper presets are
in :mod:`aacas.scenario.presets`.
"""

from __future__ import annotations

import copy
import typing
from collections.abc import Mapping
from typing import Any, Literal, cast

from pydantic import (
    BaseModel,
    Field,
    SerializeAsAny,
    ValidationError,
    field_validator,
    model_serializer,
    model_validator,
)

from aacas.components.base import (
    DEFAULT_DISTURBANCE,
    DEFAULT_SENSOR,
    MAX_RATE,
    STRICT,
    AgentConfig,
    EvaderConfig,
    Position,
    Positive,
    PursuerConfig,
    component,
)
from aacas.components.disturbances.base import (
    DisturbanceConfig,
)
from aacas.components.filters.base import FilterConfig
from aacas.components.monitors import WellClear
from aacas.components.sensors.base import SensorConfig
from aacas.core import args
from aacas.core.errors import ConfigError
from aacas.scenario.paths import _did_you_mean, _get, _set, canonical, format_path, parse_path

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
        for key in data:
            if not isinstance(key, str):
                raise ConfigError(f"scenario: key {key!r:.60} is not a field name (a string)")
        if base is not None and not isinstance(base, Scenario):
            raise ConfigError(f"base = {base!r:.60}: expected a Scenario or None")
        merged = _merge_scenario(base.model_dump() if base is not None else {}, data)
        try:
            return cls.model_validate(merged)
        except ValidationError as exc:
            raise ConfigError(format_validation_error(exc, model=cls)) from None

    def with_values(self, values: Mapping[str, Any]) -> Scenario:
        """A copy with fields set by path, e.g. ``{"pursuer.x": 3.0}``, validated."""
        data = self.model_dump()
        for path, value in args.field_values("values", values).items():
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
        """The value at a field path, e.g. ``"evader.speed"`` or ``"pursuers[1].x"``.

        Raises:
            ConfigError: no such field (naming the nearest), no such entry of a list,
                or a path into an optional table the scenario does not have.
        """
        parts = parse_path(canonical(path))
        obj: Any = self
        for i, part in enumerate(parts):
            where = format_path(parts[:i])
            if isinstance(part, int):
                if not isinstance(obj, list):
                    raise ConfigError(f"{path}: {where} is not a list")
                if part >= len(obj):
                    raise ConfigError(f"{path}: no entry {part} ({where} has {len(obj)})")
                obj = obj[part]
            elif obj is None:
                raise ConfigError(f"{path}: the scenario has no {where} table")
            elif isinstance(obj, BaseModel) and part in type(obj).model_fields:
                obj = getattr(obj, part)
            else:
                keys = list(type(obj).model_fields) if isinstance(obj, BaseModel) else []
                hint = _did_you_mean(dict.fromkeys(keys), parts, i) if keys else ""
                if not keys:
                    hint = f"; {where} is a value, not a table"
                raise ConfigError(f"unknown scenario field {path!r}{hint}")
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
