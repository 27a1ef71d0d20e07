"""The AACAS evader: a hybrid go-to-goal / orbit vector-field planner, batched.

The planner is a pure function of the agent's state, what it observes of the
obstacles, its orbit memory and the clock; it returns a desired heading and the
updated memory. Its rules are those of the original implementation
(``../shared/REFERENCE.md``, mirrored in ``docs/reproduction.md``).
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace

import numpy as np
from numpy.typing import NDArray

from aacas.fields import CONVERGENCE_LAWS, RADIUS_LAWS, orbit_field
from aacas.kinematics import Array, Unicycle


@dataclass(frozen=True)
class Obstacles:
    """What the evader observes of ``K`` obstacles in each of ``B`` episodes.

    Arrays have shape ``(B, K)``: position (m) and velocity (m/s).
    """

    x: Array
    y: Array
    vx: Array
    vy: Array


@dataclass(frozen=True)
class AacasParams:
    """Planner parameters. Numeric fields are ``(B,)`` arrays (one value per episode).

    Attributes:
        radius_law: name in :data:`aacas.fields.RADIUS_LAWS` (static).
        convergence_law: name in :data:`aacas.fields.CONVERGENCE_LAWS` (static).
        refresh_last_close: refresh the last-close time on every close step (the
            original) rather than only when an orbit direction is decided (static).
        r_min: minimum / constant safety radius (m).
        k_conv: constant convergence gain.
        velocity_avoid_mod: weight of the obstacle's lateral velocity in the orbit
            direction prediction (s/s).
        ignore_behind: obstacles with goal-frame forward coordinate <= this (m) are ignored.
        orbit_change_wait: time (s) an obstacle must have been not close before a new
            orbit direction is decided for it.
        u_max: the evader's turn-rate bound (rad/s) as read by the radius laws ``v2`` and
            ``eqn8`` (``inf`` when unbounded).
    """

    radius_law: str
    convergence_law: str
    refresh_last_close: bool
    r_min: Array
    k_conv: Array
    velocity_avoid_mod: Array
    ignore_behind: Array
    orbit_change_wait: Array
    u_max: Array

    def take(self, index: NDArray[np.intp]) -> AacasParams:
        """Rows ``index`` of the per-episode fields."""
        per_episode = {
            f.name: getattr(self, f.name)[index]
            for f in fields(self)
            if isinstance(getattr(self, f.name), np.ndarray)
        }
        return replace(self, **per_episode)


@dataclass(frozen=True)
class OrbitMemory:
    """Per-obstacle memory of the planner, arrays of shape ``(B, K)``.

    Attributes:
        direction: the orbit direction ``w`` last decided (+1 clockwise, -1
            counter-clockwise, 0 never decided).
        last_close: the evader clock (s) at the last step the obstacle was close,
            NaN if never.
    """

    direction: Array
    last_close: Array

    @staticmethod
    def empty(n: int, k: int) -> OrbitMemory:
        """Memory for ``n`` episodes and ``k`` obstacles, nothing seen yet."""
        return OrbitMemory(np.zeros((n, k)), np.full((n, k), np.nan))

    def take(self, index: NDArray[np.intp]) -> OrbitMemory:
        """Rows ``index``."""
        return OrbitMemory(self.direction[index], self.last_close[index])


def aacas_heading(
    agent: Unicycle,
    goal_x: Array,
    goal_y: Array,
    obstacles: Obstacles,
    memory: OrbitMemory,
    clock: float,
    params: AacasParams,
) -> tuple[Array, OrbitMemory]:
    """Desired heading (rad) of the AACAS planner for a batch, and the new memory.

    Args:
        agent: the evaders (``(B,)`` arrays); ``agent.speed`` is also its ``vmax``.
        goal_x: goal x (m), ``(B,)``.
        goal_y: goal y (m), ``(B,)``.
        obstacles: observed obstacle positions and velocities, ``(B, K)``.
        memory: orbit memory, ``(B, K)``.
        clock: the evader's clock (s) before it advances this step.
        params: planner parameters.
    """
    px = agent.x[:, None]
    py = agent.y[:, None]
    vmax = agent.speed[:, None]
    # Goal frame: +y along the unit vector (ux, uy) to the goal, lateral = +x = right.
    gx = goal_x - agent.x
    gy = goal_y - agent.y
    dg = np.hypot(gx, gy)
    ux = (gx / dg)[:, None]
    uy = (gy / dg)[:, None]

    rx = obstacles.x - px
    ry = obstacles.y - py
    forward = rx * ux + ry * uy
    lateral = rx * uy - ry * ux
    distance = np.hypot(rx, ry)

    v_obstacle = np.hypot(obstacles.vx, obstacles.vy)
    r_safe = RADIUS_LAWS[params.radius_law](
        vmax, v_obstacle, params.r_min[:, None], params.u_max[:, None]
    )
    k_conv = CONVERGENCE_LAWS[params.convergence_law](distance, params.k_conv[:, None])

    close = (forward > params.ignore_behind[:, None]) & (distance < r_safe)
    last = memory.last_close
    decide = close & (np.isnan(last) | (clock - last > params.orbit_change_wait[:, None]))

    direction = memory.direction
    if decide.any():
        v_forward = obstacles.vx * ux + obstacles.vy * uy
        v_lateral = obstacles.vx * uy - obstacles.vy * ux
        with np.errstate(divide="ignore", invalid="ignore"):
            t_y = forward / (vmax - v_forward)
            lateral_pred = lateral + params.velocity_avoid_mod[:, None] * v_lateral * t_y
        # NaN >= 0 is False: an undefined prediction orbits counter-clockwise, as coded.
        direction = np.where(decide, np.where(lateral_pred >= 0.0, 1.0, -1.0), direction)
    stamp = close if params.refresh_last_close else decide
    new_memory = OrbitMemory(direction, np.where(stamp, clock, last))

    any_close = close.any(axis=1)
    dx = gx
    dy = gy
    if any_close.any():
        ox, oy = orbit_field(-rx, -ry, r_safe, k_conv, direction)
        # Each close obstacle's field scaled to unit length (vmax drops out of the
        # direction), weighted by 1 / distance, summed.
        with np.errstate(divide="ignore", invalid="ignore"):
            weight = np.where(close, 1.0 / (np.hypot(ox, oy) * distance), 0.0)
        sx = (ox * weight).sum(axis=1)
        sy = (oy * weight).sum(axis=1)
        dx = np.where(any_close, sx, gx)
        dy = np.where(any_close, sy, gy)
    return np.arctan2(dy, dx), new_memory
