"""A batch of episodes as arrays: what every engine takes (:class:`GameSetup`)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from aacas.components.base import Agent, batch_tables
from aacas.components.filters.base import EvaderFilter, filter_tables
from aacas.core import batching
from aacas.core.kinematics import Array, Unicycle
from aacas.core.obstacles import PolynomialPaths

#: Each agent's tables (the evader's, then each pursuer's; then the safety filter's, if any).
Tables = tuple[Mapping[str, NDArray[Any]], ...]


@dataclass(frozen=True)
class GameSetup:
    """Everything a batch of ``B`` episodes needs; numeric fields are ``(B,)`` arrays.

    Attributes:
        evader: the evader (component, start states, parameters).
        goal_x: goal x (m).
        goal_y: goal y (m).
        pursuers: the pursuers, in order (none for a game without one).
        paths: scripted obstacles, or ``None``.
        wind_x: constant wind x (m/s), added to every aircraft's velocity.
        wind_y: constant wind y (m/s).
        key: per-episode random keys (from the seed and the episode's index).
        collision_radius: collision when the separation is strictly below this (m).
        goal_radius: goal reached when the distance is strictly below this (m).
        t_max: time limit (s).
        dt: step (s), shared by the batch.
        swept: also test the closest approach within each step for collision.
        well_clear: ``(B, 3)`` DAA thresholds per episode (DTHR m, TTHR s, NMAC radius m;
            :mod:`aacas.components.monitors`), or ``None``: no DAA metrics (static per batch).
        filter: the evader's safety filter (:mod:`aacas.components.filters`), or ``None``.
        sensor: the evader's sensor (:class:`aacas.components.sensors.base.EvaderSensor`),
            or ``None`` (perfect sensing).
        turbulence: Dryden filter coefficients per agent, or ``None`` for none.
    """

    evader: Agent
    goal_x: Array
    goal_y: Array
    pursuers: tuple[Agent, ...]
    paths: PolynomialPaths | None
    wind_x: Array
    wind_y: Array
    key: NDArray[np.uint64]
    collision_radius: Array
    goal_radius: Array
    t_max: Array
    dt: float
    swept: bool = False
    well_clear: NDArray[np.float64] | None = None
    filter: EvaderFilter | None = None
    sensor: Any = None
    turbulence: Any = None
    _tables: list[Tables] = field(default_factory=list, init=False, repr=False, compare=False)

    def tables(self) -> Tables:
        """Every agent's tables for the batch, computed once per batch and kept.

        The evader's, then each pursuer's (:meth:`aacas.components.base.Component.tables`
        of its static values), then the safety filter's if there is one
        (:func:`aacas.components.filters.base.filter_tables`). The engines take them from
        here: they never compute a table themselves. A batch made from this one by
        :meth:`take` or :meth:`concat` keeps them (its static values are the same).
        """
        if not self._tables:
            out = tuple(batch_tables(a) for a in (self.evader, *self.pursuers))
            if self.filter is not None:
                out = (*out, filter_tables(self.filter))
            self._tables.append(out)
        return self._tables[0]

    @property
    def n(self) -> int:
        """Number of episodes ``B``."""
        return int(self.goal_x.shape[0])

    @property
    def n_obstacles(self) -> int:
        """Number of obstacles the evader sees: the pursuers, then the scripted obstacles."""
        return len(self.pursuers) + (self.paths.count if self.paths is not None else 0)

    @property
    def pursuer(self) -> Unicycle | None:
        """The first pursuer's start states (``None`` without a pursuer)."""
        return self.pursuers[0].state if self.pursuers else None

    def agent_names(self) -> list[str]:
        """Labels of the obstacles the evader sees, in order (``pursuers[0]``, ...)."""
        k = self.paths.count if self.paths is not None else 0
        return [f"pursuers[{j}]" for j in range(len(self.pursuers))] + [
            f"obstacles[{j}]" for j in range(k)
        ]

    def static_key(self) -> tuple[Any, ...]:
        """What must agree for two setups to run as one batch.

        Each agent's kind, parameter names and static field values (so that a batch
        never mixes the code paths, or the tables, of two static values).
        """
        key = (
            self.dt,
            self.swept,
            type(self.evader.component),
            tuple(sorted(self.evader.params)),
            self.evader.static,
            tuple((type(p.component), tuple(sorted(p.params)), p.static) for p in self.pursuers),
            None if self.paths is None else self.paths.coeffs.shape[1:],
            self.well_clear is not None,
            None if self.sensor is None else self.sensor.key(),
            None if self.turbulence is None else self.turbulence.static,
        )
        return key if self.filter is None else (*key, self.filter.key())

    @staticmethod
    def concat(setups: list[GameSetup]) -> GameSetup:
        """One batch of the episodes of ``setups`` (their static fields must agree)."""
        if len(setups) == 1:
            return setups[0]
        first = setups[0]
        if any(s.static_key() != first.static_key() for s in setups):
            raise ValueError("cannot merge batches that differ in static settings")
        out = batching.concat(setups)
        out._tables.extend(first._tables)
        return out

    def take(self, index: NDArray[np.intp]) -> GameSetup:
        """The episodes ``index`` of this batch."""
        out = batching.take(self, index)
        out._tables.extend(self._tables)
        return out


__all__ = ["GameSetup", "Tables"]
