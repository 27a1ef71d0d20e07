"""Planar unicycle (Dubins-car) kinematics on batches of agents.

All quantities are SI: positions in m, headings in rad, speeds in m/s, turn rates
in rad/s, time in s. Every array has a leading batch axis (one row per episode).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, fields

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]

TWO_PI = 2.0 * math.pi

#: A disturbance ``D`` of the paper's Eqn 1: ``(t, state) -> (dx, dy, dheading)``,
#: rates added to the nominal ones (m/s, m/s, rad/s). ``None`` means no disturbance.
Disturbance = Callable[[float, "Unicycle"], tuple[Array, Array, Array]]


def wrap_angle(angle: Array) -> Array:
    """Wrap angles (rad) to [-pi, pi) as ``(a + pi) mod 2pi - pi`` (the original's rule)."""
    return np.mod(angle + math.pi, TWO_PI) - math.pi


@dataclass(frozen=True)
class Unicycle:
    """A batch of unicycles: position (m), heading (rad), constant speed (m/s)."""

    x: Array
    y: Array
    heading: Array
    speed: Array

    def take(self, index: NDArray[np.intp]) -> Unicycle:
        """Return the rows ``index`` of every field (used to compact a batch)."""
        return Unicycle(*(getattr(self, f.name)[index] for f in fields(self)))


def heading_rate(
    desired: Array, heading: Array, gain: Array | float, u_max: Array | None = None
) -> Array:
    """Turn-rate command ``u = gain * wrap(desired - heading)`` (rad/s), clipped to ``u_max``.

    Args:
        desired: desired heading (rad).
        heading: current heading (rad).
        gain: proportional gain (1/s).
        u_max: turn-rate bound (rad/s) per row, ``inf`` for unbounded; ``None`` skips the clip.
    """
    u = gain * wrap_angle(desired - heading)
    if u_max is not None:
        u = np.clip(u, -u_max, u_max)
    return u


def euler_step(
    state: Unicycle,
    turn_rate: Array,
    dt: float,
    disturbance: tuple[Array, Array, Array] | None = None,
) -> Unicycle:
    """Advance one explicit-Euler step of length ``dt`` (s), as the original code does.

    The position advances with the *old* heading, then the heading turns by
    ``turn_rate * dt`` and is wrapped to [-pi, pi).

    Args:
        state: the batch before the step.
        turn_rate: commanded turn rate (rad/s).
        dt: step length (s).
        disturbance: optional ``(dx, dy, dheading)`` rates (m/s, m/s, rad/s) added to
            the nominal rates (the paper's ``D``).
    """
    vx = state.speed * np.cos(state.heading)
    vy = state.speed * np.sin(state.heading)
    rate = turn_rate
    if disturbance is not None:
        dx, dy, dth = disturbance
        vx = vx + dx
        vy = vy + dy
        rate = rate + dth
    return Unicycle(
        x=state.x + vx * dt,
        y=state.y + vy * dt,
        heading=wrap_angle(state.heading + rate * dt),
        speed=state.speed,
    )
