"""Batched rollout of the evader-pursuer game and its outcomes.

One step, for every live episode at once (the original's order):

1. the evader observes the obstacles' current states (the pursuer, then any
   scripted obstacles at the current time) and moves;
2. the pursuer observes the evader's *new* state and moves;
3. ``t += dt``;
4. end checks with the new ``t``, in order: collision (separation strictly below the
   collision radius) -> failure; goal (distance below the goal radius) -> success;
   ``t > t_max`` -> time-out, counted as a success but reported on its own.

Episodes are simulated in chunks (cache-sized batches); finished episodes are
compacted out of a chunk so that they stop costing work.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, fields
from enum import IntEnum

import numpy as np
from numpy.typing import NDArray

from aacas.evaders import AacasParams, Obstacles, OrbitMemory, aacas_heading
from aacas.kinematics import Array, Unicycle, euler_step, heading_rate
from aacas.obstacles import PolynomialPaths
from aacas.pursuers import lead_point_heading

#: Default number of episodes simulated together (fits the working set in cache).
DEFAULT_CHUNK = 4096


class Outcome(IntEnum):
    """How an episode ended."""

    COLLISION = 0
    GOAL = 1
    TIMEOUT = 2


@dataclass(frozen=True)
class GameSetup:
    """Everything a batch of ``B`` episodes needs; numeric fields are ``(B,)`` arrays.

    Attributes:
        evader: initial evader states (its speed is also the planner's ``vmax``).
        goal_x: goal x (m).
        goal_y: goal y (m).
        evader_gain: heading-controller gain (1/s).
        evader_u_max: evader turn-rate bound (rad/s), ``inf`` for unbounded.
        planner: AACAS planner parameters.
        pursuer: initial pursuer states, or ``None`` for a game without a pursuer.
        pursuer_lead: lead factor of the aim point.
        pursuer_gain: pursuer heading-controller gain (1/s).
        pursuer_u_max: pursuer turn-rate bound (rad/s), ``inf`` for unbounded.
        paths: scripted obstacles, or ``None``.
        collision_radius: collision when the separation is strictly below this (m).
        goal_radius: goal reached when the distance is strictly below this (m).
        dt: step (s), shared by the batch.
        t_max: time limit (s), shared by the batch.
        swept: also test the closest approach within each step for collision.
    """

    evader: Unicycle
    goal_x: Array
    goal_y: Array
    evader_gain: Array
    evader_u_max: Array
    planner: AacasParams
    pursuer: Unicycle | None
    pursuer_lead: Array
    pursuer_gain: Array
    pursuer_u_max: Array
    paths: PolynomialPaths | None
    collision_radius: Array
    goal_radius: Array
    dt: float
    t_max: float
    swept: bool = False

    @property
    def n(self) -> int:
        """Number of episodes ``B``."""
        return int(self.evader.x.shape[0])

    @property
    def n_obstacles(self) -> int:
        """Number of obstacles the evader sees (pursuer included)."""
        return (self.pursuer is not None) + (self.paths.count if self.paths is not None else 0)

    def take(self, index: NDArray[np.intp]) -> GameSetup:
        """The episodes ``index`` of this batch."""
        values = {}
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, np.ndarray):
                v = v[index]
            elif hasattr(v, "take"):
                v = v.take(index)
            values[f.name] = v
        return GameSetup(**values)


@dataclass(frozen=True)
class Outcomes:
    """Per-episode results of a batch, ``(B,)`` arrays.

    Attributes:
        outcome: :class:`Outcome` codes (int8).
        steps: steps taken (int32).
        end_time: time (s) at the end of the episode.
        collision_time: time (s) of the collision, NaN if none.
        min_separation: smallest distance (m) from the evader to any obstacle, over the
            initial state and every step end (and within steps for a swept check).
        evader: final evader states.
        pursuer: final pursuer states (``None`` without a pursuer).
    """

    outcome: NDArray[np.int8]
    steps: NDArray[np.int32]
    end_time: Array
    collision_time: Array
    min_separation: Array
    evader: Unicycle
    pursuer: Unicycle | None

    @property
    def collided(self) -> NDArray[np.bool_]:
        """True where the episode ended in a collision."""
        return self.outcome == Outcome.COLLISION


@dataclass(frozen=True)
class Trajectories:
    """Recorded states, ``(T + 1, B)`` arrays, NaN after an episode has ended.

    Attributes:
        t: times (s), ``(T + 1,)``.
        evader: evader states over time.
        pursuer: pursuer states over time (``None`` without a pursuer).
        obstacles_x: scripted obstacles' x (m), ``(T + 1, B, K)``.
        obstacles_y: scripted obstacles' y (m), ``(T + 1, B, K)``.
    """

    t: Array
    evader: Unicycle
    pursuer: Unicycle | None
    obstacles_x: Array
    obstacles_y: Array


def initial_pursuer_heading(setup: GameSetup) -> Array:
    """Heading (rad) that points each pursuer at its initial aim point."""
    assert setup.pursuer is not None
    return lead_point_heading(setup.evader, setup.pursuer.x, setup.pursuer.y, setup.pursuer_lead)


def _observe(
    pursuer: Unicycle | None, paths: PolynomialPaths | None, t: float, n: int
) -> Obstacles:
    """Obstacle positions and velocities the evader sees at time ``t``, ``(B, K)``."""
    parts: list[tuple[Array, Array, Array, Array]] = []
    if pursuer is not None:
        parts.append(
            (
                pursuer.x[:, None],
                pursuer.y[:, None],
                (pursuer.speed * np.cos(pursuer.heading))[:, None],
                (pursuer.speed * np.sin(pursuer.heading))[:, None],
            )
        )
    if paths is not None:
        parts.append((*paths.position(t), *paths.velocity(t)))
    if not parts:
        empty = np.zeros((n, 0))
        return Obstacles(empty, empty, empty, empty)
    if len(parts) == 1:
        return Obstacles(*parts[0])
    return Obstacles(*(np.concatenate(cols, axis=1) for cols in zip(*parts, strict=True)))


def _positions(
    pursuer: Unicycle | None, paths: PolynomialPaths | None, t: float, n: int
) -> tuple[Array, Array]:
    """Obstacle positions (m) at time ``t``, ``(B, K)``."""
    xs: list[Array] = []
    ys: list[Array] = []
    if pursuer is not None:
        xs.append(pursuer.x[:, None])
        ys.append(pursuer.y[:, None])
    if paths is not None:
        px, py = paths.position(t)
        xs.append(px)
        ys.append(py)
    if not xs:
        return np.zeros((n, 0)), np.zeros((n, 0))
    if len(xs) == 1:
        return xs[0], ys[0]
    return np.concatenate(xs, axis=1), np.concatenate(ys, axis=1)


def _min_over_obstacles(d: Array) -> Array:
    return d.min(axis=1) if d.shape[1] else np.full(d.shape[0], np.inf)


def _closest_approach(
    x0: Array, y0: Array, x1: Array, y1: Array, ox0: Array, oy0: Array, ox1: Array, oy1: Array
) -> Array:
    """Smallest separation (m) within a step when both move linearly, ``(B, K)``."""
    rx0 = x0[:, None] - ox0
    ry0 = y0[:, None] - oy0
    drx = (x1[:, None] - ox1) - rx0
    dry = (y1[:, None] - oy1) - ry0
    dd = drx * drx + dry * dry
    with np.errstate(divide="ignore", invalid="ignore"):
        tau = np.clip(np.where(dd > 0.0, -(rx0 * drx + ry0 * dry) / dd, 0.0), 0.0, 1.0)
    return np.hypot(rx0 + tau * drx, ry0 + tau * dry)


def step_count_limit(dt: float, t_max: float) -> int:
    """Steps until the running sum of ``dt`` first exceeds ``t_max`` (1501 for 0.01, 15)."""
    t = 0.0
    n = 0
    guess = math.floor(t_max / dt) - 2
    # Sum exactly like the rollout does: a running floating-point sum.
    while n < guess:
        t += dt
        n += 1
    while not t > t_max:
        t += dt
        n += 1
    return n


def simulate(
    setup: GameSetup,
    *,
    chunk_size: int = DEFAULT_CHUNK,
    progress: Callable[[int], None] | None = None,
) -> Outcomes:
    """Roll out every episode of ``setup`` to its end and return the outcomes.

    Args:
        setup: the batch.
        chunk_size: episodes simulated together.
        progress: called with the number of episodes that just finished.
    """
    n = setup.n
    result = _empty_outcomes(setup)
    for start in range(0, n, chunk_size):
        index = np.arange(start, min(n, start + chunk_size))
        _run_chunk(setup.take(index), result, index, progress)
    return Outcomes(**result)  # type: ignore[arg-type]


def record(setup: GameSetup) -> tuple[Outcomes, Trajectories]:
    """Roll out a (small) batch and keep every state; for plots and single episodes."""
    result = _empty_outcomes(setup)
    frames: list[tuple[Array, ...]] = []
    _run_chunk(setup, result, np.arange(setup.n), None, frames=frames)
    out = Outcomes(**result)  # type: ignore[arg-type]
    stacked = [np.stack(col) for col in zip(*frames, strict=True)]
    steps = np.arange(len(frames))[:, None]
    ended = steps > out.steps[None, :]
    for a in stacked:
        a[ended if a.ndim == 2 else np.broadcast_to(ended[..., None], a.shape)] = np.nan
    ex, ey, eth, px, py, pth, ox, oy = stacked
    t = np.zeros(len(frames))
    for i in range(1, len(frames)):
        t[i] = t[i - 1] + setup.dt
    speed_e = np.broadcast_to(setup.evader.speed, ex.shape)
    evader = Unicycle(ex, ey, eth, speed_e)
    pursuer = None
    if setup.pursuer is not None:
        pursuer = Unicycle(px, py, pth, np.broadcast_to(setup.pursuer.speed, px.shape))
    return out, Trajectories(t, evader, pursuer, ox, oy)


def _empty_outcomes(setup: GameSetup) -> dict[str, object]:
    n = setup.n
    nan = np.full(n, np.nan)
    return {
        "outcome": np.full(n, -1, dtype=np.int8),
        "steps": np.zeros(n, dtype=np.int32),
        "end_time": nan.copy(),
        "collision_time": nan.copy(),
        "min_separation": nan.copy(),
        "evader": Unicycle(nan.copy(), nan.copy(), nan.copy(), setup.evader.speed.copy()),
        "pursuer": (
            None
            if setup.pursuer is None
            else Unicycle(nan.copy(), nan.copy(), nan.copy(), setup.pursuer.speed.copy())
        ),
    }


def _store(
    result: dict[str, object],
    rows: NDArray[np.intp],
    state: Unicycle,
    key: str,
    where: NDArray[np.bool_],
) -> None:
    target = result[key]
    assert isinstance(target, Unicycle)
    target.x[rows] = state.x[where]
    target.y[rows] = state.y[where]
    target.heading[rows] = state.heading[where]


def _run_chunk(
    s: GameSetup,
    result: dict[str, object],
    index: NDArray[np.intp],
    progress: Callable[[int], None] | None,
    frames: list[tuple[Array, ...]] | None = None,
) -> None:
    """Simulate the chunk ``s`` (rows ``index`` of the result) until every episode ends."""
    dt = s.dt
    n = s.n
    k = s.n_obstacles
    evader = s.evader
    pursuer = s.pursuer
    memory = OrbitMemory.empty(n, k)
    evader_clip = s.evader_u_max if np.isfinite(s.evader_u_max).any() else None
    pursuer_clip = s.pursuer_u_max if np.isfinite(s.pursuer_u_max).any() else None
    alive = index.copy()  # result rows of the working batch
    finished = np.zeros(n, dtype=bool)  # ended, not yet compacted away
    ox, oy = _positions(pursuer, s.paths, 0.0, n)
    sep = np.hypot(evader.x[:, None] - ox, evader.y[:, None] - oy)
    min_sep = _min_over_obstacles(sep)
    outcome = result["outcome"]
    steps = result["steps"]
    end_time = result["end_time"]
    collision_time = result["collision_time"]
    min_separation = result["min_separation"]
    assert isinstance(outcome, np.ndarray) and isinstance(steps, np.ndarray)
    assert isinstance(end_time, np.ndarray) and isinstance(collision_time, np.ndarray)
    assert isinstance(min_separation, np.ndarray)

    if frames is not None:
        frames.append(_frame(evader, pursuer, s.paths, 0.0, n))

    t = 0.0
    step = 0
    with np.errstate(divide="ignore", invalid="ignore"):
        while alive.size:
            step += 1
            observed = _observe(pursuer, s.paths, t, evader.x.shape[0])
            desired, memory = aacas_heading(
                evader, s.goal_x, s.goal_y, observed, memory, t, s.planner
            )
            u = heading_rate(desired, evader.heading, s.evader_gain, evader_clip)
            new_evader = euler_step(evader, u, dt)
            new_pursuer = pursuer
            if pursuer is not None:
                aim = lead_point_heading(new_evader, pursuer.x, pursuer.y, s.pursuer_lead)
                up = heading_rate(aim, pursuer.heading, s.pursuer_gain, pursuer_clip)
                new_pursuer = euler_step(pursuer, up, dt)
            t_new = t + dt

            ox1, oy1 = _positions(new_pursuer, s.paths, t_new, new_evader.x.shape[0])
            sep = np.hypot(new_evader.x[:, None] - ox1, new_evader.y[:, None] - oy1)
            if s.swept:
                ox0, oy0 = _positions(pursuer, s.paths, t, evader.x.shape[0])
                sep = np.minimum(
                    sep,
                    _closest_approach(
                        evader.x, evader.y, new_evader.x, new_evader.y, ox0, oy0, ox1, oy1
                    ),
                )
            nearest = _min_over_obstacles(sep)
            min_sep = np.minimum(min_sep, nearest)
            collided = nearest < s.collision_radius
            reached = ~collided & (
                np.hypot(new_evader.x - s.goal_x, new_evader.y - s.goal_y) < s.goal_radius
            )
            if t_new > s.t_max:
                code = np.where(collided, 0, np.where(reached, 1, 2)).astype(np.int8)
                done = ~finished
            else:
                code = np.where(collided, 0, 1).astype(np.int8)
                done = (collided | reached) & ~finished
            evader, pursuer, t = new_evader, new_pursuer, t_new
            if frames is not None:
                frames.append(_frame(evader, pursuer, s.paths, t, n))

            if done.any():
                rows = alive[done]
                outcome[rows] = code[done]
                steps[rows] = step
                end_time[rows] = t
                collision_time[rows] = np.where(collided[done], t, np.nan)
                min_separation[rows] = min_sep[done]
                _store(result, rows, evader, "evader", done)
                if pursuer is not None:
                    _store(result, rows, pursuer, "pursuer", done)
                finished |= done
                if progress is not None:
                    progress(int(done.sum()))
                if frames is None and finished.sum() * 8 >= finished.size or finished.all():
                    keep = np.flatnonzero(~finished)
                    alive = alive[keep]
                    finished = finished[keep]
                    evader = evader.take(keep)
                    pursuer = None if pursuer is None else pursuer.take(keep)
                    memory = memory.take(keep)
                    min_sep = min_sep[keep]
                    s = s.take(keep)
                    if evader_clip is not None:
                        evader_clip = s.evader_u_max
                    if pursuer_clip is not None:
                        pursuer_clip = s.pursuer_u_max


def _frame(
    evader: Unicycle, pursuer: Unicycle | None, paths: PolynomialPaths | None, t: float, n: int
) -> tuple[Array, ...]:
    nan = np.full(n, np.nan)
    ox, oy = (np.zeros((n, 0)), np.zeros((n, 0))) if paths is None else paths.position(t)
    p = pursuer if pursuer is not None else Unicycle(nan, nan, nan, nan)
    return (
        evader.x.copy(),
        evader.y.copy(),
        evader.heading.copy(),
        p.x.copy(),
        p.y.copy(),
        p.heading.copy(),
        ox,
        oy,
    )


__all__ = [
    "DEFAULT_CHUNK",
    "GameSetup",
    "Outcome",
    "Outcomes",
    "Trajectories",
    "initial_pursuer_heading",
    "record",
    "simulate",
    "step_count_limit",
]
