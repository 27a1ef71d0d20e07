"""The safety-filter stage: its protocol, what a batch carries, and its registry.

A safety filter sits between the evader's rule and its Euler step (stage ``filter`` of
the step, ``docs/architecture.md``). The engine turns the rule's command into a
nominal turn rate ``u_nom`` (``gain * wrap(desired - heading)`` for a rule that steers
by heading, else the rule's turn rate), clips it to the filter's bound (its parameter
``bound``, rad/s) and hands it to the filter with what the evader sees; the filter
returns the turn rate to fly and where it could not keep its constraint. An engine
never names a filter kind: it calls this protocol.

Writing one::

    class Brake(SafetyFilter):
        kind = "brake"

        class Config(FilterConfig):
            kind: str = Field("brake", description="which filter")
            within: Positive = Field(5.0, description="act within this distance (m)")

        def setup(self, config, columns, context):
            return {"bound": ..., "within": columns["within"]}, {}

        def apply(self, view, params, tables):
            ...  # (B,) turn rates and a (B,) bool mask of infeasible steps

    aacas.register(Brake)

``[scenario.evader.filter] kind = "brake"`` then chooses it (or ``"module:Class"``).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray
from pydantic import BaseModel, Field

from aacas.components.stage import StageComponent, StagePart, checked_params, component_name
from aacas.core.kinematics import Array, Unicycle
from aacas.core.tables import frozen_tables
from aacas.core.units import STRICT, NonNegative, Positive

Mask = NDArray[np.bool_]


class FilterConfig(BaseModel):
    """Fields every safety filter has (``[scenario.evader.filter]``); a kind adds its own."""

    model_config = STRICT

    kind: str = Field(description="which filter")
    radius: Positive | None = Field(
        None, description="the radius R the filter keeps clear (m); none = collision_radius"
    )
    margin: NonNegative | None = Field(
        None, description="added to the radius, or a kind's own margin (m); none = the kind's"
    )


@dataclass(frozen=True)
class FilterContext:
    """What a filter's :meth:`SafetyFilter.setup` may read of its batch of ``n`` episodes.

    Attributes:
        n: episodes.
        dt: the step (s).
        collision_radius: the scenario's collision radius per episode (m), ``(n,)``.
        evader: the evader (:class:`aacas.components.base.Agent`).
        evader_config: the evader's config.
        pursuers: the active pursuers' agents.
        n_paths: scripted obstacles (they follow the pursuers among the obstacles).
    """

    n: int
    dt: float
    collision_radius: Array
    evader: Any
    evader_config: Any
    pursuers: tuple[Any, ...]
    n_paths: int

    @property
    def n_obstacles(self) -> int:
        """Obstacles the evader sees: the pursuers, then the scripted obstacles."""
        return len(self.pursuers) + self.n_paths


@dataclass(frozen=True)
class FilterView:
    """What a filter sees of ``B`` episodes at the start of a step.

    Attributes:
        u_nom: the nominal turn rates (rad/s), already clipped to the bound, ``(B,)``.
        evader: the evader at the start of the step.
        obstacles: what it sees of the other agents (:class:`aacas.components.base.Obstacles`,
            sensed and with gusts where the game has them), ``(B, K)``.
        accel: the obstacles' known accelerations ``(ax, ay)`` (m/s^2), ``(B, K)``: a
            scripted obstacle's exactly, a pursuer's 0 (unknown).
        wind: the wind ``(x, y)`` (m/s), or ``None`` where the batch has none.
        tables: the filter's read-only tables for this batch (:meth:`SafetyFilter.tables`).
    """

    u_nom: Array
    evader: Unicycle
    obstacles: Any
    accel: tuple[Array, Array]
    wind: tuple[Array, Array] | None
    tables: Mapping[str, NDArray[Any]] = field(default_factory=dict)

    @property
    def velocity(self) -> tuple[Array, Array]:
        """The evader's ground velocity ``(x, y)`` (m/s), wind included."""
        e = self.evader
        vx, vy = e.speed * e.cos, e.speed * e.sin
        return (vx, vy) if self.wind is None else (vx + self.wind[0], vy + self.wind[1])

    def nearest(self) -> NDArray[np.intp]:
        """Per episode, the index of the nearest obstacle (the first of equal distances)."""
        return np.argmin(self.obstacles.distance, axis=1)


@dataclass(frozen=True)
class FilterRule:
    """A filter's rule for the compiled engine: a numba function it inlines.

    Attributes:
        row: ``row(s, i, W, A, F, X, u)`` -> ``(u, infeasible)`` for working row ``i``:
            ``W`` and ``A`` as for an agent's rule (the evader's ``A``), ``F`` the offsets
            of the parameters :attr:`params` names, in that order, ``X`` one tuple per
            obstacle ``(OX, OY, VA, VB, OSPD, D, MODE, AX, AY, *per_obstacle)``: the
            evader's view of it (read its ground velocity with
            :func:`aacas.components.rows.obstacle_velocity`), the fields of its known
            acceleration (-1: none, read as 0) and of the :attr:`per_obstacle`
            parameters; ``u`` the nominal turn rate, already clipped to the bound.
            ``infeasible`` is 1.0 where the filter could not keep its constraint, else
            0.0. A rule that declares :attr:`tables` takes them as one more argument,
            ``T``: ``row(s, i, W, A, F, X, u, T)``.
        params: names of the filter's ``(B,)`` parameters (keys of :meth:`SafetyFilter.setup`'s
            result), in the order of ``F``.
        per_obstacle: names of its ``(B, K)`` parameters, one column per obstacle.
        tables: names of its tables (keys of :meth:`SafetyFilter.tables`), in the order of ``T``.
    """

    row: Callable[..., Any]
    params: tuple[str, ...] = ()
    per_obstacle: tuple[str, ...] = ()
    tables: tuple[str, ...] = ()


class SafetyFilter(StageComponent):
    """Base of every safety filter: a kind, a config model, a setup and a batched rule."""

    stage: ClassVar[str] = "filter"
    Config: ClassVar[type[FilterConfig]] = FilterConfig
    #: The compiled engine's rule, if the filter has one.
    compiled: ClassVar[FilterRule | None] = None

    def setup(
        self, config: FilterConfig, columns: Mapping[str, Array], context: FilterContext
    ) -> tuple[dict[str, Array], dict[str, Any]]:
        """The batch's parameters and static values.

        Args:
            config: the filter's config.
            columns: every numeric field of ``config`` as a ``(n,)`` float column (NaN
                for none; a static field's column holds the batch's one value).
            context: the batch.

        Returns:
            ``(params, static)``: arrays ``(n,)`` or ``(n, K)`` (one column per obstacle),
            which must include ``bound``, the turn-rate bound (rad/s); and the values
            every episode of the batch shares (hashable), which :meth:`tables` receives.
        """
        raise NotImplementedError

    def tables(self, static: Mapping[str, Any]) -> dict[str, NDArray[Any]]:
        """Read-only arrays the rule reads, for one batch (default: none)."""
        return {}

    def apply(
        self, view: FilterView, params: Mapping[str, Array], tables: Mapping[str, NDArray[Any]]
    ) -> tuple[Array, Mask]:
        """The turn rates (rad/s) to fly, ``(B,)``, and where the constraint was infeasible."""
        raise NotImplementedError


@dataclass(frozen=True)
class EvaderFilter(StagePart):
    """The evader's filter in ``B`` episodes: its component, parameters and static values.

    Attributes:
        component: the filter (shared by the batch).
        params: :meth:`SafetyFilter.setup`'s arrays, ``(B,)`` or ``(B, K)``.
        static: its static values, ``(name, value)`` pairs sorted by name: batches with
            other values never merge.
    """

    what: ClassVar[str] = "filters"

    @property
    def bound(self) -> Array:
        """The turn-rate bound (rad/s), ``(B,)``."""
        return self.params["bound"]


def filter_tables(flt: EvaderFilter) -> dict[str, NDArray[Any]]:
    """The filter's tables for one batch, each a C-contiguous read-only array of numbers.

    Raises:
        TypeError: a table is not numeric, or the compiled rule names a table the
            filter does not give (naming the filter).
    """
    comp = flt.component
    name = component_name("filter", comp)
    rule = comp.compiled
    wanted = tuple(rule.tables) if rule is not None else ()
    return frozen_tables(comp.tables(dict(flt.static)), name, wanted)


def filter_setup(
    component: SafetyFilter,
    config: FilterConfig,
    columns: Mapping[str, Array],
    context: FilterContext,
) -> EvaderFilter:
    """The batch's filter: :meth:`SafetyFilter.setup`, checked.

    Raises:
        TypeError: the setup gives no ``bound``, an array of another length, or a
            compiled rule's parameter it lacks (naming the filter).
    """
    params, static = component.setup(config, columns, context)
    name = component_name("filter", component)
    out = checked_params(name, params, context.n, context.n_obstacles)
    if "bound" not in out:
        raise TypeError(f"{name}: its setup gives no 'bound' (the turn-rate bound, rad/s)")
    rule = component.compiled
    if rule is not None:
        missing = [p for p in (*rule.params, *rule.per_obstacle) if p not in out]
        if missing:
            raise TypeError(
                f"{name}: its compiled rule reads parameters it does not give: {missing}"
            )
    return EvaderFilter(component, out, tuple(sorted(static.items())))


#: The registered filter kinds.
FILTERS: dict[str, type[SafetyFilter]] = {}


__all__ = [
    "EvaderFilter",
    "FILTERS",
    "FilterConfig",
    "FilterContext",
    "FilterRule",
    "FilterView",
    "Mask",
    "SafetyFilter",
    "filter_setup",
    "filter_tables",
]
