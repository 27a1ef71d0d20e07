"""The compiled row interface: numba helpers that compiled rules and the kernel share.

A compiled rule works on one working row ``i`` of the kernel's flat state ``s``; the
offsets it reads (an agent's ``A``, the world's ``W``, an obstacle's ``o``) are passed
to it as integer tuples (``docs/controllers.md``). These helpers read those offsets for
the rules, so that a rule and the kernel compute a velocity or a move the same way.
"""

from __future__ import annotations

import math

import numba as nb

from aacas.core.random import uniform_scalar

_TWO_PI = 2.0 * math.pi


@nb.njit(inline="always", error_model="numpy")
def wrap_near(a: float) -> float:
    """``aacas.core.kinematics.wrap_near`` for one angle (bit for bit), branch-free."""
    r = a + math.pi
    r = r + _TWO_PI if r < 0.0 else (r - _TWO_PI if r >= _TWO_PI else r)
    return r - math.pi


#: :func:`aacas.components.base.uniform_scalar` compiled, for rules: the same bits as numpy's draws.
uniform_row = nb.njit(inline="always")(uniform_scalar)


@nb.njit(inline="always", error_model="numpy")
def clip(u: float, u_max: float) -> float:
    """``u`` clipped to ``[-u_max, u_max]``."""
    return -u_max if u < -u_max else (u_max if u > u_max else u)


@nb.njit(inline="always", error_model="numpy")
def move(s, rows, dt, swept, heading, A, G, W, ang, start):  # type: ignore[no-untyped-def]
    """Turn-rate command and one Euler step for one agent (position with the old heading).

    ``heading``: the command in ``ang`` is a desired heading (else a turn rate);
    ``G = (GAIN, UMAX)``; ``start = (X0, Y0)`` keeps the start for the swept check.
    """
    x, y, h, c, sn, v = A[:6]
    if swept:
        for i in range(rows):
            s[start[0] + i] = s[x + i]
            s[start[1] + i] = s[y + i]
    for i in range(rows):
        head = s[h + i]
        if heading:
            u = clip(wrap_near(s[ang + i] - head) * s[G[0] + i], s[G[1] + i])
        else:
            u = clip(s[ang + i], s[G[1] + i])
        speed = s[v + i]
        if W[8]:  # wind (a zero wind changes no bit: v c + 0 = v c)
            s[x + i] = s[x + i] + (speed * s[c + i] + s[W[4] + i]) * dt
            s[y + i] = s[y + i] + (speed * s[sn + i] + s[W[5] + i]) * dt
        else:
            s[x + i] = s[x + i] + speed * s[c + i] * dt
            s[y + i] = s[y + i] + speed * s[sn + i] * dt
        s[h + i] = wrap_near(head + u * dt)


@nb.njit(inline="always", error_model="numpy")
def move_gust(s, rows, dt, swept, heading, A, G, W, ang, start, GU):  # type: ignore[no-untyped-def]
    """``aacas.components.rows.move`` with the agent's gust ``GU = (GX, GY)`` added."""
    x, y, h, c, sn, v = A[:6]
    if swept:
        for i in range(rows):
            s[start[0] + i] = s[x + i]
            s[start[1] + i] = s[y + i]
    for i in range(rows):
        head = s[h + i]
        if heading:
            u = clip(wrap_near(s[ang + i] - head) * s[G[0] + i], s[G[1] + i])
        else:
            u = clip(s[ang + i], s[G[1] + i])
        speed = s[v + i]
        if W[8]:
            s[x + i] = s[x + i] + (speed * s[c + i] + (s[W[4] + i] + s[GU[0] + i])) * dt
            s[y + i] = s[y + i] + (speed * s[sn + i] + (s[W[5] + i] + s[GU[1] + i])) * dt
        else:
            s[x + i] = s[x + i] + (speed * s[c + i] + s[GU[0] + i]) * dt
            s[y + i] = s[y + i] + (speed * s[sn + i] + s[GU[1] + i]) * dt
        s[h + i] = wrap_near(head + u * dt)


@nb.njit(inline="always", error_model="numpy")
def obstacle_velocity(s, i, W, o):  # type: ignore[no-untyped-def]
    """Ground velocity (m/s) of obstacle ``o`` as the evader sees it, wind included.

    A pursuer's tuple holds its ``cos``, ``sin`` and speed (``o[6] == 1``); a scripted
    obstacle's holds its velocity (``o[6] == 0``).
    """
    if o[6] == 1:
        vx = s[o[4] + i] * s[o[2] + i]
        vy = s[o[4] + i] * s[o[3] + i]
        if W[8]:
            return vx + s[W[4] + i], vy + s[W[5] + i]
        return vx, vy
    return s[o[2] + i], s[o[3] + i]


@nb.njit(inline="always", error_model="numpy")
def agent_velocity(s, i, W, A):  # type: ignore[no-untyped-def]
    """Ground velocity (m/s) of the agent ``A`` (the evader, for a pursuer), wind included."""
    vx = s[A[5] + i] * s[A[3] + i]
    vy = s[A[5] + i] * s[A[4] + i]
    if W[8]:
        return vx + s[W[4] + i], vy + s[W[5] + i]
    return vx, vy


__all__ = [
    "agent_velocity",
    "clip",
    "move",
    "move_gust",
    "obstacle_velocity",
    "uniform_row",
    "wrap_near",
]
