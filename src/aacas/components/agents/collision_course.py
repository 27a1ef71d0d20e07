"""Collision course (parallel navigation): head for the intercept point (``"collision_course"``).

With ``lambda`` the line-of-sight angle from the pursuer to the evader, the pursuer
heading ``theta_c`` meets an evader that flies straight on at constant speed when the
two velocity components across the line of sight agree,
``v_p sin(theta_c - lambda) = v_e sin(theta_e - lambda)``:

    s = (v_e / v_p) sin(theta_e - lambda),    theta_c = lambda + asin(s),

provided ``|s| <= 1`` and the intercept time

    t* = r / (v_p cos(theta_c - lambda) - v_e cos(theta_e - lambda))

is positive and finite (the pursuer closes along the line of sight, at more than
:data:`CLOSING_TOL` times ``v_p + v_e``). Otherwise there is no
collision course and the pursuer falls back to pure pursuit (it heads along the line
of sight). ``theta_e`` and the speeds are the evader's *air* heading and airspeeds,
so a uniform wind, which moves both aircraft alike, changes nothing in the triangle.

The rule is recomputed every step and steered by the pursuer's heading controller
(``gain``, ``u_max``); ``heading = "aim"`` starts the pursuer on the collision course
(or the line of sight where there is none). Everything is computed from the unit
line-of-sight vector and the cosine and sine of the evader's heading, without inverse
trigonometric functions: the desired direction is the line of sight rotated by
``asin(s)``, ``(u_x c - u_y s, u_y c + u_x s)`` with ``c = sqrt(1 - s^2)``.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
from pydantic import Field

from aacas.components.base import (
    CompiledRule,
    Memory,
    Params,
    Pursuer,
    PursuerConfig,
    PursuerView,
    register,
)
from aacas.core.kinematics import Array, Unicycle

#: The smallest closing speed, as a fraction of ``v_p + v_e``, that counts as an intercept
#: (``t*`` finite and positive). An equally fast pursuer behind the evader's beam closes
#: at exactly 0 in exact arithmetic; this keeps rounding from deciding its course.
CLOSING_TOL = 1e-9


class CollisionCourseConfig(PursuerConfig):
    """The collision-course pursuer: the base pursuer fields only."""

    kind: str = Field("collision_course", description="which component steers this agent")


def collision_vector(
    dx: Array,
    dy: Array,
    cos_e: Array,
    sin_e: Array,
    speed_e: Array,
    speed_p: Array,
) -> tuple[Array, Array, Array]:
    """A vector along the collision-course heading, and where one exists.

    Args:
        dx: x of ``p_e - p_p`` (m).
        dy: y of ``p_e - p_p`` (m).
        cos_e: cosine of the evader's air heading (-).
        sin_e: sine of the evader's air heading (-).
        speed_e: the evader's airspeed (m/s).
        speed_p: the pursuer's airspeed (m/s).

    Returns:
        ``(tx, ty, ok)``: the direction of ``theta_c`` (unit length) where ``ok``
        (``|s| <= 1`` and ``t* > 0``), else ``(dx, dy)``, the line of sight (m); ``ok``
        as 1.0 / 0.0. At ``r = 0`` the vector is zero.
    """
    r = np.sqrt(dx * dx + dy * dy)
    inv = np.divide(1.0, r, out=np.zeros_like(r), where=r > 0.0)
    ux = dx * inv
    uy = dy * inv
    s = (speed_e / speed_p) * (ux * sin_e - uy * cos_e)  # sin(theta_e - lambda) v_e / v_p
    along = ux * cos_e + uy * sin_e  # cos(theta_e - lambda)
    c2 = 1.0 - s * s
    c = np.sqrt(np.maximum(c2, 0.0))
    closing = speed_p * c - speed_e * along  # r / t*
    ok = (c2 >= 0.0) & (closing > CLOSING_TOL * (speed_p + speed_e))
    tx = np.where(ok, ux * c - uy * s, dx)
    ty = np.where(ok, uy * c + ux * s, dy)
    return tx, ty, ok.astype(float)


def intercept_time(
    dx: Array, dy: Array, cos_e: Array, sin_e: Array, speed_e: Array, speed_p: Array
) -> Array:
    """``t*`` (s) on the collision course, ``inf`` where there is none (see the module)."""
    r = np.sqrt(dx * dx + dy * dy)
    inv = np.divide(1.0, r, out=np.zeros_like(r), where=r > 0.0)
    ux, uy = dx * inv, dy * inv
    s = (speed_e / speed_p) * (ux * sin_e - uy * cos_e)
    c2 = 1.0 - s * s
    closing = speed_p * np.sqrt(np.maximum(c2, 0.0)) - speed_e * (ux * cos_e + uy * sin_e)
    ok = (c2 >= 0.0) & (closing > CLOSING_TOL * (speed_p + speed_e))
    return np.where(ok, r / np.where(ok, closing, 1.0), np.inf)


def collision_heading(agent: Unicycle, target: Unicycle) -> Array:
    """The collision-course heading (rad) from ``agent`` to ``target``, else the line of sight."""
    tx, ty, _ = collision_vector(
        target.x - agent.x,
        target.y - agent.y,
        target.cos,
        target.sin,
        target.speed,
        agent.speed,
    )
    return np.arctan2(ty, tx)


@nb.njit(inline="always", error_model="numpy")
def collision_vector_row(dx, dy, cos_e, sin_e, speed_e, speed_p):  # type: ignore[no-untyped-def]
    """:func:`collision_vector` for one row (the same operations, as selects)."""
    r = math.sqrt(dx * dx + dy * dy)
    inv = 1.0 / r if r > 0.0 else 0.0
    ux = dx * inv
    uy = dy * inv
    s = (speed_e / speed_p) * (ux * sin_e - uy * cos_e)
    along = ux * cos_e + uy * sin_e
    c2 = 1.0 - s * s
    c = math.sqrt(c2 if c2 > 0.0 else 0.0)
    closing = speed_p * c - speed_e * along
    ok = c2 >= 0.0 and closing > CLOSING_TOL * (speed_p + speed_e)
    tx = ux * c - uy * s if ok else dx
    ty = uy * c + ux * s if ok else dy
    return tx, ty


@nb.njit(inline="always", error_model="numpy")
def _row(s, ints, i, W, A, P, M, E):  # type: ignore[no-untyped-def]
    """Target vector along the collision course from the pursuer ``A`` to the evader ``E``."""
    tx, ty = collision_vector_row(
        s[E[0] + i] - s[A[0] + i],
        s[E[1] + i] - s[A[1] + i],
        s[E[3] + i],
        s[E[4] + i],
        s[E[5] + i],
        s[A[5] + i],
    )
    return tx, ty, 0.0


@register
class CollisionCourse(Pursuer):
    """Heads on the collision course with the evader (parallel navigation), else pure pursuit."""

    kind = "collision_course"
    Config = CollisionCourseConfig
    compiled = CompiledRule(row=_row)

    def command(self, view: PursuerView, params: Params, memory: Memory) -> tuple[Array, Memory]:
        """Desired heading (rad): the collision course, or the line of sight without one."""
        return collision_heading(view.agent, view.target), memory

    def initial_heading(self, agent: Unicycle, target: Unicycle, params: Params) -> Array:
        """Started on the collision course (the line of sight where there is none)."""
        return collision_heading(agent, target)


__all__ = [
    "CLOSING_TOL",
    "CollisionCourse",
    "CollisionCourseConfig",
    "collision_heading",
    "collision_vector",
    "intercept_time",
]
