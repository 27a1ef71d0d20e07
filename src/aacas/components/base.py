"""Components of the game: evaders and pursuers as plug-in controllers, and their registry.

An agent of the game is a unicycle (:mod:`aacas.core.kinematics`) steered by a
*component*: a class with a ``kind`` (the name configs choose it by), a parameter
model (pydantic, unknown keys rejected, units in the field descriptions), optional
per-episode memory, and a batched numpy rule that maps what the agent observes to a
command for every episode of a batch at once. A component may also carry a
compiled rule (:class:`CompiledRule`) that the numba engine inlines into its fused
step; components without one run on the numpy engine.

Writing one::

    class TurnAway(aacas.Evader):
        kind = "turn_away"

        class Config(aacas.EvaderConfig):
            radius: float = Field(6.0, gt=0, description="turn away within this (m)")

        def command(self, view, params, memory):
            ...  # (B,) desired headings (rad), and the new memory
            return heading, memory

    aacas.register(TurnAway)

A config then names it, ``[scenario.evader] kind = "turn_away"``, or names the
class by import path without registering, ``kind = "mypackage.module:TurnAway"``.

Rules see the world through views (:class:`EvaderView`, :class:`PursuerView`) and
return either a desired heading (``steers = "heading"``: the engine applies the
agent's heading controller ``u = gain * wrap(desired - heading)``) or a turn rate
(``steers = "turn_rate"``, rad/s); the engine clips it to the agent's ``u_max``.
Random components draw from ``view.rng``: numbers keyed by (seed, episode, step,
stream), so an episode gives the same bytes whatever the batch it runs in.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, ClassVar, Literal

import numpy as np
from numpy.typing import NDArray
from pydantic import BaseModel, Field, SerializeAsAny, field_validator, model_serializer

from aacas.components.disturbances.base import DISTURBANCES, Disturbance
from aacas.components.filters.base import FILTERS, FilterConfig, SafetyFilter
from aacas.components.sensors.base import SENSORS, Sensor, SensorConfig
from aacas.core import batching
from aacas.core.errors import ConfigError, first_line
from aacas.core.kinematics import Array, Unicycle
from aacas.core.random import Randoms, episode_keys, uniform, uniform_scalar
from aacas.core.tables import frozen_tables
from aacas.core.units import (
    MAX_LENGTH,
    MAX_RATE,
    STRICT,
    Angle,
    NonNegative,
    Position,
    Positive,
    Rate,
    Speed,
)

Memory = dict[str, Array]
Params = Mapping[str, Array]


# ---- parameter models ------------------------------------------------------------------
class AgentConfig(BaseModel):
    """Fields every agent has: its kind, start pose, speed and heading controller."""

    model_config = STRICT

    kind: str = Field(description="which component steers this agent")
    x: Position = Field(0.0, description="start x (m)")
    y: Position = Field(0.0, description="start y (m)")
    speed: Speed = Field(4.0, description="constant speed (m/s)")
    gain: Rate = Field(
        2.0, description="heading-controller gain (1/s), for kinds that steer by heading"
    )
    u_max: Rate | None = Field(None, description="turn-rate bound (rad/s); none = unbounded")


class EvaderConfig(AgentConfig):
    """Fields every evader has: an agent with a goal."""

    heading: Angle = Field(0.0, description="start heading (rad)")
    goal_x: Position = Field(20.0, description="goal x (m)")
    goal_y: Position = Field(0.0, description="goal y (m)")
    filter: SerializeAsAny[FilterConfig] | None = Field(
        None, description="a safety filter on the turn rate (docs/safety-filters.md); none = off"
    )
    sensor: SerializeAsAny[SensorConfig] | None = Field(
        None,
        description="how it senses the other agents (docs/sensing.md); none = perfect sensing",
    )

    @field_validator("filter", mode="before")
    @classmethod
    def _filter_kind(cls, value: Any) -> Any:
        # The table's kind picks its model (the registered filter's Config).
        if not isinstance(value, Mapping):
            return value
        kind = value.get("kind")
        if not isinstance(kind, str):
            raise ValueError(f"filter.kind = {kind!r}: expected a filter kind name")
        try:
            model = component("filter", kind).Config
        except ConfigError as exc:
            raise ValueError(f"filter.kind = {kind!r}: {exc}") from None
        return model.model_validate(dict(value))

    @field_validator("sensor", mode="before")
    @classmethod
    def _sensor_kind(cls, value: Any) -> Any:
        # The table's kind (default: the built-in noisy sensor) picks its model.
        if not isinstance(value, Mapping):
            return value
        kind = value.get("kind", DEFAULT_SENSOR)
        if not isinstance(kind, str):
            raise ValueError(f"sensor.kind = {kind!r}: expected a sensor kind name")
        try:
            model = component("sensor", kind).Config
        except ConfigError as exc:
            raise ValueError(f"sensor.kind = {kind!r}: {exc}") from None
        return model.model_validate({**value, "kind": kind})

    @model_serializer(mode="wrap")
    def _drop_absent(self, handler: Any) -> Any:
        # An absent sensor or filter is left out, so configs without one dump as before.
        out = handler(self)
        if isinstance(out, dict):
            for key in ("sensor", "filter"):
                if key in out and out[key] is None:
                    out.pop(key)
        return out


class PursuerConfig(AgentConfig):
    """Fields every pursuer has."""

    enabled: bool = Field(True, description="false: leave this pursuer out of the game")
    x: Position = Field(10.0, description="start x (m)")
    heading: Angle | Literal["aim"] = Field(
        "aim", description="start heading (rad), or 'aim' to point it by its kind's first aim"
    )
    aim_lead: NonNegative | None = Field(
        None,
        description=(
            "with heading 'aim': point at the lead point aim_lead * distance ahead of the "
            "evader (the paper's start: 0.5) instead of by the kind's own aim (-)"
        ),
    )


#: Fields of :class:`AgentConfig` and its role bases that the engine itself reads.
BASE_FIELDS = frozenset(
    {"kind", "x", "y", "heading", "speed", "gain", "u_max", "enabled", "aim_lead"}
)
EVADER_BASE_FIELDS = BASE_FIELDS | {"goal_x", "goal_y", "filter", "sensor"}


# ---- what a rule sees ------------------------------------------------------------------
@dataclass(frozen=True)
class Goal:
    """Where the goal lies from each evader, ``(B,)``: ``goal - p`` (m) and its length (m)."""

    dx: Array
    dy: Array
    distance: Array


@dataclass(frozen=True)
class Obstacles:
    """What the evader observes of ``K`` obstacles in each of ``B`` episodes, ``(B, K)``.

    The obstacles are the pursuers in order, then the scripted obstacles.

    Attributes:
        ex: x of ``p_evader - p_obstacle`` (m).
        ey: y of ``p_evader - p_obstacle`` (m).
        distance_sq: ``ex^2 + ey^2`` (m^2).
        distance: ``sqrt(distance_sq)`` (m).
        vx: obstacle ground velocity x (m/s).
        vy: obstacle ground velocity y (m/s).
        speed: obstacle speed (m/s): a pursuer's airspeed, a scripted obstacle's ``|v|``.
    """

    ex: Array
    ey: Array
    distance_sq: Array
    distance: Array
    vx: Array
    vy: Array
    speed: Array


@dataclass(frozen=True)
class EvaderView:
    """What an evader's rule sees at the start of a step, for ``B`` episodes.

    Attributes:
        agent: the evader itself (its ``speed`` is also the AACAS planner's ``vmax``).
        goal: its goal relative to it.
        obstacles: every other agent relative to it, ``(B, K)``.
        t: each episode's clock (s) before it advances this step.
        rng: random numbers for this step.
        tables: the component's read-only tables for this batch
            (:meth:`Component.tables`), computed once per batch.
    """

    agent: Unicycle
    goal: Goal
    obstacles: Obstacles
    t: Array
    rng: Randoms
    tables: Mapping[str, NDArray[Any]] = field(default_factory=dict)


@dataclass(frozen=True)
class PursuerView:
    """What a pursuer's rule sees, for ``B`` episodes: itself and the evader after its move.

    Attributes:
        agent: the pursuer.
        target: the evader, already moved this step.
        t: each episode's clock (s) before it advances this step.
        rng: random numbers for this step.
        wind: the wind (m/s, x and y), or ``None`` where the batch has none.
        tables: the component's read-only tables for this batch
            (:meth:`Component.tables`), computed once per batch.
    """

    agent: Unicycle
    target: Unicycle
    t: Array
    rng: Randoms
    wind: tuple[Array, Array] | None = None
    tables: Mapping[str, NDArray[Any]] = field(default_factory=dict)

    @property
    def target_vx(self) -> Array:
        """The evader's ground velocity x (m/s), wind included."""
        vx = self.target.speed * self.target.cos
        return vx if self.wind is None else vx + self.wind[0]

    @property
    def target_vy(self) -> Array:
        """The evader's ground velocity y (m/s), wind included."""
        vy = self.target.speed * self.target.sin
        return vy if self.wind is None else vy + self.wind[1]


# ---- components ------------------------------------------------------------------------
@dataclass(frozen=True)
class CompiledRule:
    """A component's rule for the compiled engine: numba functions it inlines.

    Each function works on one working row ``i`` of the engine's flat state ``s``
    (float64) and ``ints`` (int64); the engine passes the offsets of the fields the
    rule reads and writes as tuples of integer constants (see
    :mod:`aacas.engines.compiled`, which documents each tuple).

    Attributes:
        row: ``row(s, ints, i, W, A, P, M, X)`` -> ``(tx, ty)`` for a rule that
            steers by heading (the engine takes ``atan2(ty, tx)``), or the turn rate.
            A rule that declares ``tables`` takes them as one more argument, ``T``:
            ``row(s, ints, i, W, A, P, M, X, T)`` (and so do its ``rare`` and ``prep``).
        params: names of the per-episode parameters (keys of :meth:`Component.prepare`'s
            result) in the order of the tuple ``P``.
        memory: names of per-episode memory fields in the order of ``M``, each with
            its initial value; per obstacle for evaders if ``per_obstacle``.
        per_obstacle: the memory fields repeat for every obstacle (``M`` is then a
            tuple of such tuples, one per obstacle).
        rare: optional ``rare(s, ints, i, W, A, P, M, X)`` run, after ``row`` and only
            where ``row`` set the field ``M[...]``-independent flag ``W[FLAG]`` to 1,
            for work too rare to vectorise; it returns what ``row`` does.
        prep: optional vector pass ``prep(s, rows, P, M, X)`` before the row loop.
        one: optional rule for an evader that sees exactly one obstacle (the paper's
            game), used there instead; it compiles faster and may skip the sum.
        tables: names of the component's tables (keys of :meth:`Component.tables`'
            result) in the order of the tuple ``T``: read-only arrays that the kernel
            takes as arguments (never as compiled-in constants), so that other
            contents of the same dtypes and dimensions reuse the compiled kernel.
    """

    row: Callable[..., Any]
    params: tuple[str, ...] = ()
    memory: tuple[tuple[str, float], ...] = ()
    per_obstacle: bool = False
    rare: Callable[..., Any] | None = None
    prep: Callable[..., Any] | None = None
    one: CompiledRule | None = None
    tables: tuple[str, ...] = ()


class Component:
    """Base of every component: a kind, a parameter model, memory and a batched rule.

    Subclass :class:`Evader` or :class:`Pursuer`, not this class.
    """

    kind: ClassVar[str]
    role: ClassVar[Literal["evader", "pursuer"]]
    Config: ClassVar[type[AgentConfig]]
    #: ``"heading"``: the rule returns a desired heading (rad); ``"turn_rate"``: rad/s.
    steers: ClassVar[Literal["heading", "turn_rate"]] = "heading"
    #: Config fields that change the code path: one batch per value (never per episode).
    static_fields: ClassVar[frozenset[str]] = frozenset()
    #: The compiled engine's rule, if the component has one.
    compiled: ClassVar[CompiledRule | None] = None

    def prepare(self, columns: Mapping[str, NDArray[Any]]) -> dict[str, Array]:
        """Turn per-episode config columns into the arrays the rule reads.

        ``columns`` holds every field of :attr:`Config` but ``kind`` as a ``(B,)``
        array: floats for numbers (``inf`` for an unbounded ``u_max``), objects for
        names and flags; a list field gives one column per entry, ``name[0]``,
        ``name[1]``, ... The default keeps the numeric fields that are not base
        fields (pose, speed, gain, ``u_max``: the engine reads those itself).
        """
        return {
            k: np.asarray(v, dtype=float)
            for k, v in columns.items()
            if k not in EVADER_BASE_FIELDS and v.dtype != object
        }

    def memory(self, n: int, n_obstacles: int) -> Memory:
        """Per-episode memory at the start of ``n`` episodes (default: none)."""
        return {}

    def tables(self, static: Mapping[str, Any]) -> dict[str, NDArray[Any]]:
        """Read-only arrays the rule reads (lookup tables), for one batch (default: none).

        Called once per engine batch. ``static`` holds the batch's value of each of
        :attr:`static_fields` (a float for a number, else the value itself); the
        tables may depend on nothing else, so that every episode of a batch, and
        every tile of a stored sweep, reads the same ones. The numpy rule finds them
        in ``view.tables``, the compiled rule gets those its ``CompiledRule.tables``
        names as the tuple ``T``. Cache expensive tables in the component (keyed by
        ``static``); the engines copy them and make the copies read-only.
        """
        return {}

    def compiled_params(self, params: Params) -> tuple[str, ...]:
        """Names of the compiled rule's parameters for a batch, in the order of ``P``.

        The default is ``compiled.params``. A kind whose parameter count depends on its
        config (a list field, one parameter per entry) returns the names for the batch's
        ``params`` (:meth:`prepare`'s result); the compiled engine builds a kernel per
        tuple of names.
        """
        return self.compiled.params if self.compiled is not None else ()

    def describe(self) -> str:
        """A one-line description (the class docstring's first line)."""
        return (type(self).__doc__ or self.kind).strip().splitlines()[0]


class Evader(Component):
    """An evader: reaches its goal while it avoids the other agents."""

    role = "evader"
    Config = EvaderConfig

    def command(self, view: EvaderView, params: Params, memory: Memory) -> tuple[Array, Memory]:
        """Desired heading (rad) or turn rate (rad/s), ``(B,)``, and the new memory."""
        raise NotImplementedError


class Pursuer(Component):
    """A pursuer: steers into the evader."""

    role = "pursuer"
    Config = PursuerConfig

    def command(self, view: PursuerView, params: Params, memory: Memory) -> tuple[Array, Memory]:
        """Desired heading (rad) or turn rate (rad/s), ``(B,)``, and the new memory."""
        raise NotImplementedError

    def initial_heading(
        self, agent: Unicycle, target: Unicycle, params: Params
    ) -> Array:  # pragma: no cover - overridden where it matters
        """Start heading (rad) for ``heading = "aim"``: by default, straight at the evader."""
        return np.arctan2(target.y - agent.y, target.x - agent.x)


# ---- registry --------------------------------------------------------------------------
EVADERS: dict[str, type[Evader]] = {}
PURSUERS: dict[str, type[Pursuer]] = {}
#: The roles a component plays, each with its registry and base class.
ROLES = ("evader", "pursuer", "filter", "sensor", "disturbance")
#: The sensor kind of an ``evader.sensor`` table that names none.
DEFAULT_SENSOR = "noisy"
#: The disturbance kind of a ``turbulence`` table that names none.
DEFAULT_DISTURBANCE = "dryden"
#: The entry-point group through which installed packages offer components.
ENTRY_POINTS = "aacas.components"


def _registry(role: str) -> dict[str, Any]:
    registries: dict[str, dict[str, Any]] = {
        "evader": EVADERS,
        "pursuer": PURSUERS,
        "filter": FILTERS,
        "sensor": SENSORS,
        "disturbance": DISTURBANCES,
    }
    return registries[role]


def _base(role: str) -> type:
    bases = {
        "evader": Evader,
        "pursuer": Pursuer,
        "filter": SafetyFilter,
        "sensor": Sensor,
        "disturbance": Disturbance,
    }
    return bases[role]


def role_of(cls: Any) -> str | None:
    """A component class's role: evader, pursuer, filter, sensor or disturbance, or ``None``."""
    if not isinstance(cls, type):
        return None
    return next((r for r in ROLES if issubclass(cls, _base(r))), None)


def register(cls: Any) -> Any:
    """Register a component class under its ``kind`` (usable as a class decorator).

    The class is an :class:`Evader`, a :class:`Pursuer`, a
    :class:`aacas.components.filters.base.SafetyFilter`, a
    :class:`aacas.components.sensors.base.Sensor` or a
    :class:`aacas.components.disturbances.base.Disturbance`.
    """
    role = role_of(cls)
    if role is None:
        raise TypeError(
            f"{cls!r} is not an Evader, Pursuer, SafetyFilter, Sensor or Disturbance subclass"
        )
    kind = getattr(cls, "kind", None)
    if not isinstance(kind, str) or not kind or ":" in kind:
        raise TypeError(f"{cls.__name__}.kind must be a name without ':', got {kind!r}")
    default = cls.Config.model_fields["kind"].default
    if isinstance(default, str) and default != kind:
        raise TypeError(f"{cls.__name__}.Config.kind defaults to another kind ({default!r})")
    _registry(role)[kind] = cls
    _instances.pop((role, kind), None)
    return cls


_instances: dict[tuple[str, str], Any] = {}


def _entry_point(kind: str) -> Any:
    """The class an installed package offers under ``kind`` (:data:`ENTRY_POINTS`), or ``None``.

    Raises:
        ConfigError: the entry point's module does not import, or names no class.
    """
    from importlib.metadata import entry_points

    for ep in entry_points(group=ENTRY_POINTS):
        if ep.name == kind:
            try:
                return ep.load()
            except Exception as exc:  # noqa: BLE001 - a plug-in that fails as it imports
                raise ConfigError(
                    f"the component {kind!r} of the installed package entry point "
                    f"{ep.value!r} ({ENTRY_POINTS}) cannot be loaded: {first_line(exc)}"
                ) from None
    return None


def _instance(cls: Any, kind: str) -> Any:
    try:
        return cls()
    except Exception as exc:  # noqa: BLE001 - a user class that cannot be built
        raise ConfigError(
            f"the component {kind!r} ({cls.__module__}.{cls.__name__}) cannot be created "
            f"without arguments: {first_line(exc)}"
        ) from None


def component(role: str, kind: str) -> Any:
    """The component instance for ``kind``: a registered name or ``"module:Class"``.

    Raises:
        ConfigError: unknown kind, a path that does not import, or a class of the
            wrong role.
    """
    key = (role, kind)
    _load_builtins()
    if key in _instances:
        return _instances[key]
    registry = _registry(role)
    base = _base(role)
    if kind in registry:
        cls: Any = registry[kind]
    elif ":" in kind:
        module, _, name = kind.partition(":")
        try:
            cls = getattr(importlib.import_module(module), name)
        except (ImportError, AttributeError) as exc:
            raise ConfigError(f"cannot import {kind!r}: {exc}") from None
        if not (isinstance(cls, type) and issubclass(cls, base)):
            raise ConfigError(f"{kind!r} is not an aacas.{base.__name__} subclass")
    else:
        cls = _entry_point(kind)
        if cls is None:
            known = ", ".join(sorted(registry)) or "none"
            raise ConfigError(
                f"unknown {role} kind {kind!r}; kinds are: {known} "
                "(or 'module:Class' to import one)"
            )
        if not (isinstance(cls, type) and issubclass(cls, base)):
            raise ConfigError(
                f"the entry point {kind!r} ({ENTRY_POINTS}) is not an aacas.{base.__name__} "
                "subclass"
            )
    instance = _instance(cls, kind)
    _instances[key] = instance
    return instance


def unimportable_component(data: Any) -> str | None:
    """Why a config's data cannot be read now, if a ``"module:Class"`` kind's module is gone.

    Walks the data (nested tables and lists, as a stored config's JSON holds them) for
    ``kind`` entries of the form ``"module:Class"`` and imports each module.

    Returns:
        One line for the first whose module does not import (``written with the
        component 'pkg.mod:Cls', whose module 'pkg.mod' cannot be imported now
        (ModuleNotFoundError: ...)``), or ``None``.
    """
    stack = [data]
    while stack:
        item = stack.pop()
        if isinstance(item, Mapping):
            kind = item.get("kind")
            if isinstance(kind, str) and ":" in kind:
                module = kind.partition(":")[0]
                try:
                    importlib.import_module(module)
                except Exception as exc:  # noqa: BLE001 - not found, or fails as it imports
                    return (
                        f"written with the component {kind!r}, whose module {module!r} cannot "
                        f"be imported now ({first_line(exc)}); install it or put it on PYTHONPATH"
                    )
            stack.extend(reversed(list(item.values())))
        elif isinstance(item, list):
            stack.extend(reversed(item))
    return None


def kinds(role: str) -> list[str]:
    """The registered kinds of a role."""
    _load_builtins()
    return sorted(_registry(role))


_loaded: list[bool] = []


def _load_builtins() -> None:
    if _loaded:
        return
    import aacas.components.agents  # noqa: F401  (registers the built-in kinds)
    from aacas.components.disturbances import load_kinds as load_disturbances
    from aacas.components.filters import load_kinds
    from aacas.components.sensors import load_kinds as load_sensors

    load_kinds()
    load_sensors()
    load_disturbances()
    _loaded.append(True)


# ---- an agent of a batch ---------------------------------------------------------------
@dataclass(frozen=True)
class Agent:
    """One agent in each of ``B`` episodes: its component, state and parameters.

    Attributes:
        component: the component that steers it (shared by the batch).
        state: start states, ``(B,)`` arrays.
        gain: heading-controller gain (1/s).
        u_max: turn-rate bound (rad/s), ``inf`` for unbounded.
        params: the rule's per-episode parameters (:meth:`Component.prepare`).
        static: the batch's value of each of the component's ``static_fields``,
            ``(name, value)`` pairs sorted by name (what :meth:`Component.tables` gets):
            batches with other values never merge.
    """

    component: Any
    state: Unicycle
    gain: Array
    u_max: Array
    params: Mapping[str, Array]
    static: tuple[tuple[str, Any], ...] = ()

    @property
    def kind(self) -> str:
        """The component's kind."""
        return str(self.component.kind)

    def take(self, index: NDArray[np.intp]) -> Agent:
        """Rows ``index``."""
        return batching.take(self, index)

    @staticmethod
    def concat(agents: list[Agent]) -> Agent:
        """One agent over the episodes of ``agents``.

        They must share the component, the parameter names and the static values.
        """
        first = agents[0]
        if any(type(a.component) is not type(first.component) for a in agents):
            raise ValueError("cannot merge agents of different kinds")
        if any(a.params.keys() != first.params.keys() for a in agents):
            raise ValueError("cannot merge agents with different parameters")
        if any(a.static != first.static for a in agents):
            raise ValueError("cannot merge agents with different static fields")
        return batching.concat(agents)


def batch_tables(agent: Agent) -> dict[str, NDArray[Any]]:
    """The agent's tables for one batch: :meth:`Component.tables` of its static values.

    Each table is copied to a C-contiguous, read-only array of numbers.

    Raises:
        TypeError: a table is not an array of numbers, or the component's compiled
            rule names a table its ``tables`` does not return (naming the component).
    """
    comp = agent.component
    name = f"kind {comp.kind!r} ({type(comp).__module__}.{type(comp).__name__})"
    rule = comp.compiled
    rules = [] if rule is None else [rule] + ([rule.one] if rule.one is not None else [])
    wanted = tuple(t for r in rules for t in r.tables)
    return frozen_tables(comp.tables(dict(agent.static)), name, wanted)


__all__ = [
    "MAX_LENGTH",
    "MAX_RATE",
    "STRICT",
    "Memory",
    "Params",
    "Agent",
    "AgentConfig",
    "Angle",
    "CompiledRule",
    "Component",
    "ENTRY_POINTS",
    "EVADERS",
    "FILTERS",
    "FilterConfig",
    "Evader",
    "EvaderConfig",
    "EvaderView",
    "Goal",
    "Obstacles",
    "NonNegative",
    "PURSUERS",
    "Position",
    "Positive",
    "Pursuer",
    "PursuerConfig",
    "PursuerView",
    "DEFAULT_DISTURBANCE",
    "DEFAULT_SENSOR",
    "DISTURBANCES",
    "Disturbance",
    "ROLES",
    "Randoms",
    "Rate",
    "SENSORS",
    "Sensor",
    "SensorConfig",
    "batch_tables",
    "component",
    "episode_keys",
    "kinds",
    "register",
    "role_of",
    "SafetyFilter",
    "uniform",
    "uniform_scalar",
    "unimportable_component",
]
