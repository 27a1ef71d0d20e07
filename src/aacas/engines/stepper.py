"""A batch of episodes stepped one step at a time, with turn rates given from outside.

:class:`Stepper` runs the numpy engine's step (:mod:`aacas.engines.numpy`) on a
:class:`~aacas.scenario.setup.GameSetup`, one call per step, and lets any agent's turn rate
come from the caller instead of its component's rule: the reinforcement-learning
environments (:mod:`aacas.rl`) are built on it. Every agent not commanded from
outside is steered by its own component's numpy rule, every agent moves by
:func:`aacas.core.kinematics.euler_step`, and the end checks are the engines'
(:mod:`aacas.engines.batch`), so a batch stepped with no outside commands ends, step
for step and bit for bit, as :func:`aacas.simulate` on the numpy engine ends it.

A given turn rate (rad/s) is clipped to the agent's ``u_max`` (unbounded: not
clipped) and replaces the agent's rule for that step; the rule's memory is then
left as it was. Rows whose episode has ended keep moving until they are
:meth:`Stepper.reset`; their outcome stays the one they ended with.

Example::

    stepper = Stepper(aacas.build_setup(scenario, n=4))
    while not stepper.finished.all():
        result = stepper.step(evader=np.zeros(4))   # fly straight; pursuers by their rules
    stepper.outcome                                  # (4,) Outcome codes
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import ArrayLike, NDArray

from aacas.components.base import Goal, Obstacles
from aacas.core.kinematics import Array, Unicycle
from aacas.engines.batch import clock_table, end_codes
from aacas.engines.numpy import StepFlags, Tables, WorkingBatch, observe, step, tables_of, wind_of
from aacas.scenario.setup import GameSetup


@dataclass(frozen=True)
class StepResult:
    """What one step did to each of ``B`` rows.

    Attributes:
        collided: a separation fell strictly below the collision radius this step.
        reached: the goal distance fell strictly below the goal radius this step.
        timed_out: the row's clock passed its ``t_max`` this step.
        ended: the episode ended with this step (its first end; ``False`` for a row
            that had ended before).
        outcome: each row's outcome so far (:class:`aacas.Outcome` codes; -1 going on).
        separation: distance (m) to each other agent after the step, ``(B, K)``.
        evader_u: the evader's applied turn rate (rad/s).
        pursuer_u: each pursuer's applied turn rate (rad/s).
    """

    collided: NDArray[np.bool_]
    reached: NDArray[np.bool_]
    timed_out: NDArray[np.bool_]
    ended: NDArray[np.bool_]
    outcome: NDArray[np.int8]
    separation: Array
    evader_u: Array
    pursuer_u: tuple[Array, ...]


class Stepper:
    """A batch of ``B`` episodes, advanced one step per :meth:`step` call.

    Args:
        setup: the episodes (one per row).
        t_max: the longest ``t_max`` (s) any episode started by :meth:`reset` will have
            (default: the longest in ``setup``); sizes the clock table.
        tables: every agent's tables (:func:`aacas.engines.numpy.tables_of`), computed
            here if not given.
    """

    def __init__(
        self, setup: GameSetup, t_max: float | None = None, tables: Tables | None = None
    ) -> None:
        longest = float(np.max(setup.t_max, initial=setup.dt))
        self.t_max = longest if t_max is None else max(float(t_max), longest)
        self.setup = setup
        self.clock = clock_table(setup.dt, self.t_max)
        self.tables = tables_of(setup) if tables is None else tables
        self._flags = StepFlags.of(setup)
        # Outside commands carry no bound on their turn per step: use the general wrap
        # (bit for bit the same wherever the cheaper one applies).
        self._free = replace(self._flags, small_turn=False)
        self._batch = WorkingBatch(setup, np.arange(setup.n), self.clock)
        self.outcome = np.full(setup.n, -1, dtype=np.int8)

    # ---- state ----------------------------------------------------------------------
    @property
    def n(self) -> int:
        """Number of rows ``B``."""
        return len(self._batch.ids)

    @property
    def dt(self) -> float:
        """Step (s)."""
        return self.setup.dt

    @property
    def batch(self) -> GameSetup:
        """The episodes in the rows now (start states, parameters, radii, ``t_max``)."""
        return self._batch.s

    @property
    def evader(self) -> Unicycle:
        """The evaders' states now."""
        return self._batch.evader

    @property
    def pursuers(self) -> tuple[Unicycle, ...]:
        """Each pursuer's states now."""
        return tuple(self._batch.pursuers)

    @property
    def steps(self) -> NDArray[np.int64]:
        """Steps each row's episode has taken."""
        return self._batch.steps

    @property
    def t(self) -> Array:
        """Each row's clock (s): the running sum of ``dt`` over its steps."""
        return self.clock.take(self._batch.steps, mode="clip")

    @property
    def goal(self) -> Goal:
        """The goal relative to each evader now (m)."""
        return self._batch.geo.goal

    @property
    def finished(self) -> NDArray[np.bool_]:
        """Rows whose episode has ended."""
        return self._batch.finished

    @property
    def separation(self) -> Array:
        """Distance (m) to each other agent now (end points), ``(B, K)``."""
        return self._batch.geo.distance

    @property
    def min_separation(self) -> Array:
        """The smallest separation (m) from each other agent so far, ``(B, K)``."""
        return self._batch.agent_sep

    def obstacles(self) -> Obstacles:
        """What the evader observes now of the other agents, ``(B, K)`` (as its rule sees it)."""
        b = self._batch
        return observe(b, self.t, wind_of(b.s, self._flags))

    def obstacle_positions(self) -> tuple[Array, Array]:
        """Positions (m) of the scripted obstacles now, each ``(B, K_obstacles)``."""
        paths = self._batch.s.paths
        if paths is None:
            empty = np.zeros((self.n, 0))
            return empty, empty.copy()
        return paths.position(self.t)

    # ---- control --------------------------------------------------------------------
    def reset(self, rows: ArrayLike | None = None, episodes: GameSetup | None = None) -> None:
        """Start new episodes in ``rows`` (default: every row).

        Args:
            rows: row indices.
            episodes: the new episodes, one per row, of the same game (kinds, ``dt``,
                static fields) as the stepper's setup; default: the setup's own
                episodes of those rows.

        Raises:
            ValueError: ``episodes`` has another number of rows, another game, or a
                ``t_max`` beyond the stepper's.
        """
        idx = np.arange(self.n) if rows is None else np.asarray(rows, dtype=np.intp).reshape(-1)
        if episodes is None:
            episodes = self.setup.take(idx)
        if episodes.n != len(idx):
            raise ValueError(f"{episodes.n} episodes for {len(idx)} rows")
        if episodes.static_key() != self.setup.static_key():
            raise ValueError("the episodes are of another game than the stepper's setup")
        if episodes.n and float(np.max(episodes.t_max)) > self.t_max:
            raise ValueError(f"t_max beyond the stepper's {self.t_max} s")
        if not len(idx):
            return
        self._batch.refill(idx, idx, self.clock, source=episodes)
        self.outcome[idx] = -1

    def step(
        self,
        evader: ArrayLike | None = None,
        pursuers: Sequence[ArrayLike | None] | None = None,
    ) -> StepResult:
        """Advance every row one step.

        Args:
            evader: the evader's turn rate (rad/s), ``(B,)`` or a scalar; ``None``: its
                component's rule.
            pursuers: one turn rate (rad/s, ``(B,)``, a scalar or ``None`` for the
                pursuer's own rule) per pursuer; ``None``: every pursuer by its rule.
        """
        b = self._batch
        p = len(b.pursuers)
        given_p: tuple[Array | None, ...] = (None,) * p
        if pursuers is not None:
            if len(pursuers) != p:
                raise ValueError(f"{len(pursuers)} pursuer commands for {p} pursuers")
            given_p = tuple(None if u is None else self._rates(u) for u in pursuers)
        given_e = None if evader is None else self._rates(evader)
        outside = given_e is not None or any(u is not None for u in given_p)
        flags = self._free if outside else self._flags
        with np.errstate(all="ignore"):
            collided, reached, timeout, sep = step(
                b, self.clock, self.dt, flags, self.tables, (given_e, given_p)
            )
        ended = (collided | reached | timeout) & ~b.finished
        code = end_codes(collided, reached, timeout)
        self.outcome[ended] = code[ended]
        b.finished |= ended
        assert b.applied is not None
        u, ups = b.applied
        return StepResult(collided, reached, timeout, ended, self.outcome.copy(), sep, u, ups)

    def _rates(self, u: ArrayLike) -> Array:
        a = np.asarray(u, dtype=float)
        if a.ndim == 0:
            return np.full(self.n, float(a))
        if a.shape != (self.n,):
            raise ValueError(f"turn rates of shape {a.shape} for {self.n} rows")
        return a


__all__ = ["StepResult", "Stepper"]
