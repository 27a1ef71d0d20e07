"""The disturbance stage: its protocol, what a batch carries, and its registry.

A disturbance adds a velocity, a gust, to some aircraft's ground velocity in the Euler
step, as the constant wind is (stage ``disturb`` of the step, ``docs/architecture.md``).
At the start of each step the engine asks it for every aircraft's gust (the evader is
aircraft 0, the ``j``-th active pursuer ``j + 1``) from the states at the start of the
step; the evader and its filter see a pursuer's ground velocity with its gust in it.
After every aircraft has moved, the disturbance may advance its own state. An engine
never names a disturbance kind: it calls this protocol.

Writing one::

    class Push(Disturbance):
        kind = "push"

        class Config(DisturbanceConfig):
            kind: str = Field("push", description="which disturbance")
            vy: float = Field(0.0, ge=-50, le=50, description="push on the evader (m/s)")

        def setup(self, config, columns, context):
            return {"vy": columns["vy"]}, {}

        def moves(self, static, count):
            return (0,)  # the evader only

        def gusts(self, view, params, static, memory):
            return [(np.zeros_like(params["vy"]), params["vy"])]

    aacas.register(Push)

``[scenario.turbulence] kind = "push"`` then chooses it (or ``"module:Class"``).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray
from pydantic import BaseModel, Field

from aacas.components.stage import (
    StageComponent,
    StagePart,
    checked_memory,
    checked_params,
    component_name,
)
from aacas.core.kinematics import Array
from aacas.core.units import STRICT

#: First random stream of the disturbance; aircraft ``a`` owns ``+ 16 a + (0..15)``.
DISTURBANCE_STREAMS = 2048
#: Random streams per aircraft.
STREAMS_PER_AIRCRAFT = 16

#: One aircraft's gust ``(x, y)`` (m/s), ``(B,)`` each.
Gust = tuple[Array, Array]


class DisturbanceConfig(BaseModel):
    """Fields every disturbance has (``[scenario.turbulence]``); a kind adds its own."""

    model_config = STRICT

    kind: str = Field(description="which disturbance")


@dataclass(frozen=True)
class DisturbanceContext:
    """What a disturbance's :meth:`Disturbance.setup` may read of its batch of ``n`` episodes.

    Attributes:
        n: episodes.
        dt: the step (s).
        speeds: each aircraft's airspeed (m/s), ``(n,)``: the evader, then the active
            pursuers.
        enabled: every pursuer of the scenario's ``enabled`` (aircraft ``j + 1`` is the
            ``j``-th of those enabled).
    """

    n: int
    dt: float
    speeds: tuple[Array, ...]
    enabled: tuple[bool, ...]

    @property
    def aircraft(self) -> int:
        """Aircraft in the game: the evader and the active pursuers."""
        return len(self.speeds)


@dataclass(frozen=True)
class GustView:
    """What a disturbance sees of ``B`` episodes at the start of a step (or after it).

    Attributes:
        t: each episode's clock at the start of the step (s), ``(B,)``.
        key: per-episode random keys, ``(B,)``.
        steps: each episode's step counter, ``(B,)`` (0 at its start).
        dt: the step (s).
        headings: per aircraft, the ``(cos, sin)`` of its heading at the start of the
            step, ``(B,)`` each.
    """

    t: Array
    key: NDArray[np.uint64]
    steps: NDArray[np.int64]
    dt: float
    headings: tuple[tuple[Array, Array], ...]


@dataclass(frozen=True)
class DisturbanceRule:
    """A disturbance's rules for the compiled engine: numba functions it inlines.

    Per moved aircraft, on working row ``i``, with ``key`` and ``k`` the episode's random
    key and step, ``base`` the aircraft's first random stream, ``C`` :attr:`constants`
    (literal integers, the rules' last arguments, one each, so that the compiler folds
    branches on them),
    ``P`` the offsets of the aircraft's parameters (:attr:`params`; a ``(B, A)``
    parameter gives each aircraft its own column), ``M`` of its memory fields:

    Attributes:
        gust: ``gust(s, i, key, k, t, dt, base, P, M, c, sn, *C)`` -> ``(gx, gy)``, ``t``
            the clock at the start of the step, ``c``, ``sn`` the aircraft's heading.
        params: ``params(static)``: the parameter names, in the order of ``P``.
        memory: ``memory(static)``: the start value of each memory field of one aircraft.
        init: ``init(s, i, key, base, P, M, *C)`` at an episode's start (after its
            memory and parameters are loaded), or ``None``.
        advance: ``advance(s, i, key, k, base, P, M, *C)`` after every aircraft moved,
            or ``None``.
        constants: ``constants(static)``: integers the rules take last, as ``*C``.
    """

    gust: Callable[..., Any]
    params: Callable[[Mapping[str, Any]], tuple[str, ...]]
    memory: Callable[[Mapping[str, Any]], tuple[float, ...]] = lambda static: ()
    init: Callable[..., Any] | None = None
    advance: Callable[..., Any] | None = None
    constants: Callable[[Mapping[str, Any]], tuple[int, ...]] = lambda static: ()


class Disturbance(StageComponent):
    """Base of every disturbance: a kind, a config model, a setup and batched rules."""

    stage: ClassVar[str] = "disturb"
    Config: ClassVar[type[DisturbanceConfig]] = DisturbanceConfig
    #: The compiled engine's rules, if the disturbance has them.
    compiled: ClassVar[DisturbanceRule | None] = None

    def setup(
        self,
        config: DisturbanceConfig,
        columns: Mapping[str, Array],
        context: DisturbanceContext,
    ) -> tuple[dict[str, Array], dict[str, Any]]:
        """The batch's parameters, ``(n,)`` or ``(n, A)`` (a column per aircraft), and statics.

        ``columns``: every numeric field of ``config`` as a ``(n,)`` float column (NaN
        for none; a list field ``dx`` as ``dx[0]``, ``dx[1]``, ...).

        Raises:
            ConfigError: a value the disturbance cannot take, naming its field.
        """
        raise NotImplementedError

    def moves(self, static: Mapping[str, Any], count: int) -> tuple[int, ...]:
        """The aircraft it moves, of ``count`` (default: every one)."""
        return tuple(range(count))

    def memory(
        self,
        params: Mapping[str, Array],
        static: Mapping[str, Any],
        key: NDArray[np.uint64],
    ) -> dict[str, NDArray[Any]]:
        """Per-episode memory at the start of the episodes of ``params`` (default: none)."""
        return {}

    def gusts(
        self,
        view: GustView,
        params: Mapping[str, Array],
        static: Mapping[str, Any],
        memory: dict[str, NDArray[Any]],
    ) -> list[Gust]:
        """The gust of each aircraft of :meth:`moves`, in that order, ``(B,)`` arrays."""
        raise NotImplementedError

    def advance(
        self,
        view: GustView,
        params: Mapping[str, Array],
        static: Mapping[str, Any],
        memory: dict[str, NDArray[Any]],
    ) -> None:
        """After every aircraft moved: advance the memory (default: nothing)."""


def _name(component: Any) -> str:
    return component_name("disturbance", component)


@dataclass(frozen=True)
class BatchDisturbance(StagePart):
    """The disturbance of ``B`` episodes: its component, parameters and static values.

    Attributes:
        component: the disturbance (shared by the batch).
        params: :meth:`Disturbance.setup`'s ``(B,)`` or ``(B, A)`` arrays.
        static: its static values, ``(name, value)`` pairs sorted by name.
        agents: the aircraft it moves (:meth:`Disturbance.moves`).
    """

    agents: tuple[int, ...] = ()
    what: ClassVar[str] = "disturbances"

    def key(self) -> tuple[Any, ...]:
        """What two batches must share to run together."""
        shapes = tuple(sorted((k, np.ndim(v)) for k, v in self.params.items()))
        return (type(self.component), shapes, self.static, self.agents)

    def memory(self, key: NDArray[np.uint64]) -> dict[str, NDArray[Any]]:
        """The memory of the batch's episodes at their start, checked."""
        out = self.component.memory(self.params, dict(self.static), key)
        return checked_memory(_name(self.component), out, len(key))

    def gusts(self, view: GustView, memory: dict[str, NDArray[Any]]) -> list[Gust | None]:
        """Per aircraft (the evader, then the pursuers): its gust, ``None`` where none."""
        got = self.component.gusts(view, self.params, dict(self.static), memory)
        if len(got) != len(self.agents):
            raise TypeError(
                f"{_name(self.component)}: {len(got)} gusts for {len(self.agents)} aircraft"
            )
        out: list[Gust | None] = [None] * len(view.headings)
        for a, (gx, gy) in zip(self.agents, got, strict=True):
            out[a] = (np.asarray(gx, dtype=float), np.asarray(gy, dtype=float))
        return out

    def advance(self, view: GustView, memory: dict[str, NDArray[Any]]) -> None:
        """:meth:`Disturbance.advance` of the batch."""
        self.component.advance(view, self.params, dict(self.static), memory)


def disturbance_setup(
    component: Disturbance,
    config: DisturbanceConfig,
    columns: Mapping[str, Array],
    context: DisturbanceContext,
) -> BatchDisturbance | None:
    """The batch's disturbance: :meth:`Disturbance.setup`, checked; ``None`` if it moves no one.

    Raises:
        TypeError: an array of another shape (naming the disturbance).
    """
    params, static = component.setup(config, columns, context)
    out = checked_params(_name(component), params, context.n, context.aircraft)
    agents = tuple(int(a) for a in component.moves(static, context.aircraft))
    if not agents:
        return None
    if any(not 0 <= a < context.aircraft for a in agents):
        raise TypeError(f"{_name(component)}: moves aircraft {agents} of {context.aircraft}")
    return BatchDisturbance(component, out, tuple(sorted(static.items())), agents)


#: The registered disturbance kinds.
DISTURBANCES: dict[str, type[Disturbance]] = {}


__all__ = [
    "DISTURBANCES",
    "DISTURBANCE_STREAMS",
    "STREAMS_PER_AIRCRAFT",
    "BatchDisturbance",
    "Disturbance",
    "DisturbanceConfig",
    "DisturbanceContext",
    "DisturbanceRule",
    "Gust",
    "GustView",
    "disturbance_setup",
]
