"""What every engine shares: the clock, step limits, end checks and the result rows.

Each episode's clock is the running floating-point sum of ``dt`` over its own steps
(the original's clock, which matters for the AACAS planner's 0.1 s wait), read from
a table. The end checks run after every agent has moved, in order: collision
(separation strictly below the collision radius, to any agent) -> failure; goal
(distance strictly below the goal radius) -> success; ``t > t_max`` -> time-out,
counted as a success but reported on its own.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from aacas.core.kinematics import Array, Unicycle
from aacas.core.schema import COMPUTED, VARIABLES, Outcome, Outcomes
from aacas.scenario.setup import GameSetup

#: Refill the working batch once this fraction of its rows has finished.
REFILL_FRACTION = 16
#: Once nothing is left to start, compact when this fraction of rows is dead.
COMPACT_FRACTION = 8


def clock_table(dt: float, t_max: float) -> Array:
    """Times after 0, 1, 2, ... steps: the running sum of ``dt``, past ``t_max``."""
    n = int(math.ceil(t_max / dt)) + 3
    return np.concatenate([[0.0], np.add.accumulate(np.full(n, dt))])


def step_count_limit(dt: float, t_max: float) -> int:
    """Steps until the running sum of ``dt`` first exceeds ``t_max`` (1501 for 0.01, 15)."""
    return int(np.searchsorted(clock_table(dt, t_max), t_max, side="right"))


def step_limits(clock: Array, t_max: Array) -> NDArray[np.int64]:
    """Per-episode step limits: the first step whose clock exceeds ``t_max``."""
    return np.searchsorted(clock, t_max, side="right").astype(np.int64)


def end_codes(
    collided: NDArray[np.bool_], reached: NDArray[np.bool_], timed_out: NDArray[np.bool_]
) -> NDArray[np.int8]:
    """Outcome codes in the checks' order (collision before goal before time-out); -1 going on."""
    code = np.full(len(collided), -1, dtype=np.int8)
    code[timed_out] = Outcome.TIMEOUT
    code[reached] = Outcome.GOAL
    code[collided] = Outcome.COLLISION
    return code


def first_hit(sep: Array, radius: Array) -> NDArray[np.int8]:
    """Index of the first agent strictly inside ``radius`` (per row of ``(B, K)``), -1 if none."""
    if sep.shape[1] == 0:
        return np.full(sep.shape[0], -1, dtype=np.int8)
    if sep.shape[1] == 1:
        return np.where(sep[:, 0] < radius, 0, -1).astype(np.int8)
    hit = sep < radius[:, None]
    return np.where(hit.any(axis=1), np.argmax(hit, axis=1), -1).astype(np.int8)


class Results:
    """Full-size result arrays of a batch (the schema's variables), filled as episodes end."""

    def __init__(self, setup: GameSetup) -> None:
        n, k = setup.n, setup.n_obstacles
        self.arrays: dict[str, np.ndarray] = {}
        for name in COMPUTED:
            var = VARIABLES[name]
            shape = (n, k) if var.per_agent else (n,)
            self.arrays[name] = np.full(shape, var.fill, dtype=var.dtype)
        self.evader = _final_states(setup.evader.state)
        self.pursuers = tuple(_final_states(p.state) for p in setup.pursuers)

    def store(self, ids: NDArray[np.intp], values: dict[str, np.ndarray], clock: Array) -> None:
        """Write finished episodes ``ids``: ``outcome``, ``steps``, separations, ``collided_with``.

        The times follow from the steps and the clock.
        """
        a = self.arrays
        for name, v in values.items():
            a[name][ids] = v
        end = clock[a["steps"][ids]]
        a["end_time"][ids] = end
        a["collision_time"][ids] = np.where(a["outcome"][ids] == Outcome.COLLISION, end, np.nan)

    def outcomes(self) -> Outcomes:
        """The :class:`Outcomes` (final states with their ``cos`` and ``sin``)."""

        def done(u: Unicycle) -> Unicycle:
            return Unicycle.at(u.x, u.y, u.heading, u.speed)

        computed: dict[str, Any] = {k: self.arrays[k] for k in COMPUTED}
        return Outcomes(
            **computed,
            evader=done(self.evader),
            pursuers=tuple(done(p) for p in self.pursuers),
        )


def _final_states(initial: Unicycle) -> Unicycle:
    nan = np.full(initial.x.shape, np.nan)
    return Unicycle(
        nan.copy(), nan.copy(), nan.copy(), initial.speed.copy(), nan.copy(), nan.copy()
    )


def store_pose(
    target: Unicycle, ids: NDArray[np.intp], state: Unicycle, where: NDArray[np.bool_] | None = None
) -> None:
    """Write the poses of ``state`` (its rows ``where``, default all) to ``target[ids]``."""
    for name in ("x", "y", "heading"):
        values = getattr(state, name)
        getattr(target, name)[ids] = values if where is None else values[where]


def merge_parts(results: Results, parts: list[tuple[NDArray[np.intp], Outcomes]]) -> Outcomes:
    """Results of a batch split into parts (episodes ``idx`` of each part's outcomes)."""
    for idx, part in parts:
        for name in COMPUTED:
            results.arrays[name][idx] = getattr(part, name)
        store_pose(results.evader, idx, part.evader)
        for target, p in zip(results.pursuers, part.pursuers, strict=True):
            store_pose(target, idx, p)
    return results.outcomes()


__all__ = [
    "Results",
    "clock_table",
    "end_codes",
    "first_hit",
    "merge_parts",
    "step_count_limit",
    "step_limits",
    "store_pose",
]
