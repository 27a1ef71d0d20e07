"""Planar unicycle (Dubins-car) kinematics on batches of agents.

All quantities are SI: positions in m, headings in rad, speeds in m/s, turn rates
in rad/s, time in s. Every array has a leading batch axis (one row per episode).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from aacas.core.batching import take

Array = NDArray[np.float64]

TWO_PI = 2.0 * math.pi


def wrap_angle(angle: Array) -> Array:
    """Wrap angles (rad) to [-pi, pi) as ``(a + pi) mod 2pi - pi`` (the original's rule)."""
    return np.mod(angle + math.pi, TWO_PI) - math.pi


def wrap_near(angle: Array) -> Array:
    """:func:`wrap_angle` for angles in [-2 pi, 2 pi], bit for bit, without ``mod``.

    With ``r = a + pi`` in [-pi, 3 pi], ``r mod 2 pi`` is ``r + 2 pi`` for ``r < 0``
    (rounded, as ``numpy.mod`` rounds it), ``r - 2 pi`` for ``r >= 2 pi`` (exact by
    Sterbenz's lemma, as ``fmod`` is) and ``r`` otherwise.
    """
    r = angle + math.pi
    low = r < 0.0
    high = r >= TWO_PI
    np.add(r, TWO_PI, out=r, where=low)
    np.subtract(r, TWO_PI, out=r, where=high)
    r -= math.pi
    return r


@dataclass(frozen=True)
class Unicycle:
    """A batch of unicycles: position (m), heading (rad), constant speed (m/s).

    ``cos`` and ``sin`` hold the cosine and sine of ``heading``: each step computes
    them once and both agents' controllers and the next step reuse them.
    """

    x: Array
    y: Array
    heading: Array
    speed: Array
    cos: Array
    sin: Array

    @staticmethod
    def at(x: Array, y: Array, heading: Array, speed: Array) -> Unicycle:
        """A batch at the given poses (computes ``cos`` and ``sin``)."""
        heading = np.asarray(heading, dtype=float)
        return Unicycle(x, y, heading, speed, np.cos(heading), np.sin(heading))

    def take(self, index: NDArray[np.intp]) -> Unicycle:
        """Return the rows ``index`` of every field (used to compact a batch)."""
        return take(self, index)


def heading_rate(
    desired: Array, heading: Array, gain: Array | float, u_max: Array | None = None
) -> Array:
    """Turn-rate command ``u = gain * wrap(desired - heading)`` (rad/s), clipped to ``u_max``.

    Args:
        desired: desired heading (rad), in [-pi, pi].
        heading: current heading (rad), in [-pi, pi].
        gain: proportional gain (1/s).
        u_max: turn-rate bound (rad/s) per row, ``inf`` for unbounded; ``None`` skips the clip.
    """
    u = wrap_near(desired - heading)
    u *= gain
    if u_max is not None:
        np.clip(u, -u_max, u_max, out=u)
    return u


def euler_step(
    state: Unicycle,
    turn_rate: Array,
    dt: float,
    disturbance: tuple[Array, Array, Array] | None = None,
    *,
    small_turn: bool = False,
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
        small_turn: promise that ``|turn_rate * dt| < 2 pi`` so that the cheaper
            exact wrap applies.
    """
    vx = state.speed * state.cos
    vy = state.speed * state.sin
    rate = turn_rate
    if disturbance is not None:
        dx, dy, dth = disturbance
        vx = vx + dx
        vy = vy + dy
        rate = rate + dth
    heading = state.heading + rate * dt
    heading = wrap_near(heading) if small_turn and disturbance is None else wrap_angle(heading)
    return Unicycle(
        x=state.x + vx * dt,
        y=state.y + vy * dt,
        heading=heading,
        speed=state.speed,
        cos=np.cos(heading),
        sin=np.sin(heading),
    )
