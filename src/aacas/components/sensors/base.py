"""The sensing stage: its protocol, what a batch carries, and its registry.

A sensor stands between the true state of the other agents and the evader's rule
(stage ``sense`` of the step, ``docs/architecture.md``). At every step the engine hands
it the truth of each obstacle (position, ground velocity, speed and distance from the
evader, gusts included) with the batch's random keys and step counters; the sensor
returns what the evader sees: an estimated position, velocity and speed per obstacle.
The engine recomputes the distances from the estimate. The evader's rule and its safety
filter read only the estimate. An engine never names a sensor kind: it calls this
protocol.

Writing one::

    class Offset(Sensor):
        kind = "offset"

        class Config(SensorConfig):
            kind: str = Field("offset", description="which sensor")
            dx: float = Field(0.0, description="position offset x (m)")

        def setup(self, config, columns, context):
            return {"dx": columns["dx"]}, {}

        def observe(self, truth, params, static, memory):
            x = truth.x + params["dx"][:, None]
            return x, truth.y, truth.vx, truth.vy, truth.speed

    aacas.register(Offset)

``[scenario.evader.sensor] kind = "offset"`` then chooses it (or ``"module:Class"``).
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

#: Where an obstacle not yet detected is reported (m, both axes), with zero velocity.
FAR = 1.0e9
#: First random stream of the sensor; obstacle ``k`` owns ``SENSOR_STREAMS + 8 k + (0..7)``.
SENSOR_STREAMS = 1024
#: Random streams per obstacle.
STREAMS_PER_OBSTACLE = 8

#: What a sensor returns: estimated x, y (m), vx, vy, speed (m/s), ``(B, K)`` each.
Estimate = tuple[Array, Array, Array, Array, Array]


class SensorConfig(BaseModel):
    """Fields every sensor has (``[scenario.evader.sensor]``); a kind adds its own."""

    model_config = STRICT

    kind: str = Field(description="which sensor")


@dataclass(frozen=True)
class SensorContext:
    """What a sensor's :meth:`Sensor.setup` may read of its batch of ``n`` episodes.

    Attributes:
        n: episodes.
        dt: the step (s).
        n_obstacles: obstacles the evader sees (the pursuers, then the scripted ones).
    """

    n: int
    dt: float
    n_obstacles: int


@dataclass(frozen=True)
class Truth:
    """What there is to sense at one step of ``B`` episodes, ``(B, K)`` arrays.

    Attributes:
        x: true x of each obstacle (m).
        y: true y (m).
        vx: true ground velocity x (m/s), wind and gusts included.
        vy: true ground velocity y (m/s).
        speed: true speed (m/s), as the obstacle's own rule has it.
        distance: true distance from the evader (m).
        key: per-episode random keys, ``(B,)``.
        steps: each episode's step counter, ``(B,)`` (0 at its start).
        dt: the step (s).
    """

    x: Array
    y: Array
    vx: Array
    vy: Array
    speed: Array
    distance: Array
    key: NDArray[np.uint64]
    steps: NDArray[np.int64]
    dt: float


@dataclass(frozen=True)
class SensorRule:
    """A sensor's rule for the compiled engine: a numba function it inlines.

    Attributes:
        row: ``row(s, i, key, k, dt, stride, base, P, M, tx, ty, tvx, tvy, tsp, td, *C)``
            -> ``(x, y, vx, vy, speed)``, the estimate of one obstacle in working row
            ``i``: ``key`` and ``k`` the episode's random key and step, ``base`` the
            obstacle's first random stream (:data:`SENSOR_STREAMS` ``+ 8 k``), ``C``
            :attr:`constants` of the batch (literal integers, one argument each, so
            that the compiler folds branches on them), ``P`` the offsets of the parameters
            :attr:`params` names, ``M`` the offsets of the obstacle's memory fields
            (consecutive, ``stride`` apart: field ``j`` is ``s[M[0] + j * stride + i]``),
            and the truth as :class:`Truth` has it.
        params: names of the sensor's ``(B,)`` parameters, in the order of ``P``.
        memory: ``memory(static)``: the initial value of each memory field of one
            obstacle, in the order of ``M`` (the start of every episode).
        constants: ``constants(static)``: integers the row takes last, as ``*C``.
        estimate: where the row leaves the estimate it returns, as indices into ``M``
            (x, y, vx, vy, speed), or ``None``: the engine then keeps what the row
            returns in fields of its own (five more stores per obstacle and step).
    """

    row: Callable[..., Any]
    params: tuple[str, ...] = ()
    memory: Callable[[Mapping[str, Any]], tuple[float, ...]] = lambda static: ()
    constants: Callable[[Mapping[str, Any]], tuple[int, ...]] = lambda static: ()
    estimate: tuple[int, int, int, int, int] | None = None


class Sensor(StageComponent):
    """Base of every sensor: a kind, a config model, a setup, memory and a batched rule."""

    stage: ClassVar[str] = "sense"
    Config: ClassVar[type[SensorConfig]] = SensorConfig
    #: The compiled engine's rule, if the sensor has one.
    compiled: ClassVar[SensorRule | None] = None

    def setup(
        self, config: SensorConfig, columns: Mapping[str, Array], context: SensorContext
    ) -> tuple[dict[str, Array], dict[str, Any]]:
        """The batch's parameters and static values.

        Args:
            config: the sensor's config.
            columns: every numeric field of ``config`` as a ``(n,)`` float column (NaN
                for none; a static field's column holds the batch's one value).
            context: the batch.

        Returns:
            ``(params, static)``: ``(n,)`` arrays, and the values every episode of the
            batch shares (hashable), which :meth:`memory` and :meth:`observe` receive.
        """
        raise NotImplementedError

    def memory(self, static: Mapping[str, Any], n: int, k: int) -> dict[str, NDArray[Any]]:
        """Per-episode memory at the start of ``n`` episodes with ``k`` obstacles.

        Arrays with the episodes on their first axis (default: none).
        """
        return {}

    def observe(
        self,
        truth: Truth,
        params: Mapping[str, Array],
        static: Mapping[str, Any],
        memory: dict[str, NDArray[Any]],
    ) -> Estimate:
        """The estimate at this step; may update ``memory`` (in place, or by new arrays)."""
        raise NotImplementedError


@dataclass(frozen=True)
class EvaderSensor(StagePart):
    """The evader's sensor in ``B`` episodes: its component, parameters and static values.

    Attributes:
        component: the sensor (shared by the batch).
        params: :meth:`Sensor.setup`'s ``(B,)`` arrays.
        static: its static values, ``(name, value)`` pairs sorted by name: batches with
            other values never merge.
    """

    what: ClassVar[str] = "sensors"

    def memory(self, n: int, k: int) -> dict[str, NDArray[Any]]:
        """The memory of ``n`` fresh episodes (:meth:`Sensor.memory`), checked.

        Raises:
            TypeError: an array whose first axis is not the episodes (naming the sensor).
        """
        out = self.component.memory(dict(self.static), n, k)
        return checked_memory(_name(self.component), out, n)

    def observe(
        self, truth: Truth, memory: dict[str, NDArray[Any]]
    ) -> tuple[Array, Array, Array, Array, Array]:
        """:meth:`Sensor.observe` of the batch, its estimate as ``(B, K)`` float arrays."""
        est = self.component.observe(truth, self.params, dict(self.static), memory)
        shape = truth.x.shape
        out = tuple(np.broadcast_to(np.asarray(a, dtype=float), shape) for a in est)
        if len(out) != 5:
            raise TypeError(f"{_name(self.component)}: observe gives {len(out)} arrays, not 5")
        return out


def _name(component: Any) -> str:
    return component_name("sensor", component)


def sensor_setup(
    component: Sensor,
    config: SensorConfig,
    columns: Mapping[str, Array],
    context: SensorContext,
) -> EvaderSensor:
    """The batch's sensor: :meth:`Sensor.setup`, checked.

    Raises:
        TypeError: an array of another length, or a compiled rule's parameter the setup
            does not give (naming the sensor).
    """
    params, static = component.setup(config, columns, context)
    out = checked_params(_name(component), params, context.n)
    rule = component.compiled
    if rule is not None:
        missing = [p for p in rule.params if p not in out]
        if missing:
            raise TypeError(
                f"{_name(component)}: its compiled rule reads parameters it does not give: "
                f"{missing}"
            )
    return EvaderSensor(component, out, tuple(sorted(static.items())))


#: The registered sensor kinds.
SENSORS: dict[str, type[Sensor]] = {}


__all__ = [
    "FAR",
    "SENSORS",
    "SENSOR_STREAMS",
    "STREAMS_PER_OBSTACLE",
    "Estimate",
    "EvaderSensor",
    "Sensor",
    "SensorConfig",
    "SensorContext",
    "SensorRule",
    "Truth",
    "sensor_setup",
]
