"""The AACAS evader: a hybrid go-to-goal / orbit vector-field planner, batched.

The planner is a pure function of the agent's state, what it observes of the
obstacles, its orbit memory and its clock; it returns a desired heading and the
updated memory. Its rules are those of the original implementation
(``../shared/REFERENCE.md``, mirrored in ``docs/reproduction.md``).
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace

import numpy as np
from numpy.typing import NDArray

from aacas.fields import convergence_gain, orbit_field, safety_radius
from aacas.kinematics import Array, Unicycle


@dataclass(frozen=True)
class Obstacles:
    """What the evader observes of ``K`` obstacles in each of ``B`` episodes, ``(B, K)``.

    Attributes:
        ex: x of ``p_evader - p_obstacle`` (m).
        ey: y of ``p_evader - p_obstacle`` (m).
        distance_sq: ``ex^2 + ey^2`` (m^2).
        distance: ``sqrt(distance_sq)`` (m).
        vx: obstacle velocity x (m/s).
        vy: obstacle velocity y (m/s).
        speed: obstacle speed (m/s).
    """

    ex: Array
    ey: Array
    distance_sq: Array
    distance: Array
    vx: Array
    vy: Array
    speed: Array


@dataclass(frozen=True)
class Goal:
    """Where the goal lies from each evader, ``(B,)``: ``goal - p`` (m) and its length (m)."""

    dx: Array
    dy: Array
    distance: Array


@dataclass(frozen=True)
class AacasParams:
    """Planner parameters, ``(B,)`` arrays (one value per episode).

    Attributes:
        radius_floor: ``floor`` of the radius law (m), see :mod:`aacas.fields`.
        radius_mult: ``mult`` of the radius law.
        conv_k0: ``k0`` of the convergence law.
        conv_k1: ``k1`` of the convergence law.
        velocity_avoid_mod: weight of the obstacle's lateral velocity in the orbit
            direction prediction (s/s).
        ignore_behind: obstacles with goal-frame forward coordinate <= this (m) are ignored.
        orbit_change_wait: time (s) an obstacle must have been not close before a new
            orbit direction is decided for it.
        refresh_last_close: refresh the last-close time on every close step (the
            original) rather than only when an orbit direction is decided (bool).
    """

    radius_floor: Array
    radius_mult: Array
    conv_k0: Array
    conv_k1: Array
    velocity_avoid_mod: Array
    ignore_behind: Array
    orbit_change_wait: Array
    refresh_last_close: NDArray[np.bool_]

    def take(self, index: NDArray[np.intp]) -> AacasParams:
        """Rows ``index``."""
        return replace(self, **{f.name: getattr(self, f.name)[index] for f in fields(self)})


@dataclass(frozen=True)
class OrbitMemory:
    """Per-obstacle memory of the planner, arrays of shape ``(B, K)``.

    Attributes:
        direction: the orbit direction ``w`` last decided (+1 clockwise, -1
            counter-clockwise, 0 never decided).
        last_close: the evader clock (s) at the last step the obstacle was close,
            ``-inf`` if never (so that ``clock - last > wait`` holds).
    """

    direction: Array
    last_close: Array

    @staticmethod
    def empty(n: int, k: int) -> OrbitMemory:
        """Memory for ``n`` episodes and ``k`` obstacles, nothing seen yet."""
        return OrbitMemory(np.zeros((n, k)), np.full((n, k), -np.inf))

    def take(self, index: NDArray[np.intp]) -> OrbitMemory:
        """Rows ``index``."""
        return OrbitMemory(self.direction[index], self.last_close[index])


def aacas_heading(
    agent: Unicycle,
    goal: Goal,
    obstacles: Obstacles,
    memory: OrbitMemory,
    clock: Array,
    params: AacasParams,
    *,
    adaptive_convergence: bool = True,
    any_refresh_off: bool = True,
) -> tuple[Array, OrbitMemory]:
    """Desired heading (rad) of the AACAS planner for a batch, and the new memory.

    Args:
        agent: the evaders (``(B,)`` arrays); ``agent.speed`` is also its ``vmax``.
        goal: the goal relative to each evader.
        obstacles: the obstacles relative to each evader, ``(B, K)``.
        memory: orbit memory, ``(B, K)``.
        clock: each evader's clock (s) before it advances this step, ``(B,)``.
        params: planner parameters.
        adaptive_convergence: False promises every ``conv_k1`` is 0 (skips the exp).
        any_refresh_off: False promises ``refresh_last_close`` is True everywhere.
    """
    vmax = agent.speed[:, None]
    # Goal frame: +y along the unit vector (ux, uy) to the goal; lateral (+x) = right.
    ux = (goal.dx / goal.distance)[:, None]
    uy = (goal.dy / goal.distance)[:, None]
    ex, ey = obstacles.ex, obstacles.ey  # e = p_agent - c; the obstacle is at -e
    forward = -(ex * ux + ey * uy)
    distance = obstacles.distance

    r_safe = safety_radius(
        params.radius_floor[:, None], params.radius_mult[:, None], vmax, obstacles.speed
    )
    close = (forward > params.ignore_behind[:, None]) & (distance < r_safe)
    last = memory.last_close
    wait = params.orbit_change_wait[:, None]
    decide = close & (clock[:, None] - last > wait)

    direction = memory.direction
    if decide.any():
        # Few rows decide at a time: predict only there.
        rows = np.flatnonzero(decide.any(axis=1))
        rux, ruy = ux[rows], uy[rows]
        vx, vy = obstacles.vx[rows], obstacles.vy[rows]
        lateral = -(ex[rows] * ruy - ey[rows] * rux)
        v_forward = vx * rux + vy * ruy
        v_lateral = vx * ruy - vy * rux
        t_y = forward[rows] / (vmax[rows] - v_forward)
        lateral_pred = lateral + params.velocity_avoid_mod[rows, None] * v_lateral * t_y
        # NaN >= 0 is False: an undefined prediction orbits counter-clockwise, as coded.
        direction = direction.copy()
        direction[rows] = np.where(
            decide[rows], np.where(lateral_pred >= 0.0, 1.0, -1.0), direction[rows]
        )
    if any_refresh_off:
        stamp = np.where(params.refresh_last_close[:, None], close, decide)
    else:
        stamp = close
    new_memory = OrbitMemory(direction, np.where(stamp, clock[:, None], last))

    if not close.any():
        return np.arctan2(goal.dy, goal.dx), new_memory
    k_conv = convergence_gain(
        params.conv_k0[:, None],
        params.conv_k1[:, None],
        distance if adaptive_convergence else None,
    )
    ox, oy = orbit_field(ex, ey, r_safe, k_conv, direction, norm_sq=obstacles.distance_sq)
    if ox.shape[1] == 1:
        # One obstacle: the field's direction is all that matters.
        dx, dy = ox[:, 0], oy[:, 0]
        any_close: NDArray[np.bool_] = close[:, 0]
    else:
        # Each close obstacle's field scaled to unit length (vmax drops out of the
        # direction), weighted by 1 / distance, summed.
        weight = np.where(close, 1.0 / (np.sqrt(ox * ox + oy * oy) * distance), 0.0)
        dx = (ox * weight).sum(axis=1)
        dy = (oy * weight).sum(axis=1)
        any_close = np.asarray(close.any(axis=1))
    return (
        np.arctan2(np.where(any_close, dy, goal.dy), np.where(any_close, dx, goal.dx)),
        new_memory,
    )
