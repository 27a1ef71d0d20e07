"""A sampled velocity-obstacle filter (``"velocity_obstacle"``).

Each step the filter tries the nominal turn rate and ``candidates`` turn rates evenly
spaced over ``[-w, w]``. A turn rate ``u`` gives the next heading ``theta + u dt`` and so
the evader's next ground velocity ``v_e`` (wind included); it is *safe* if, for every
obstacle, the relative motion ``D + (v_e - v_o) t`` (``D = p_e - p_o``, the obstacle at
constant velocity) stays outside the disc of radius ``R`` for ``0 <= t <= horizon``:
``v_e - v_o`` lies outside the obstacle's velocity obstacle truncated at ``horizon``.
The filter keeps ``u_nom`` if it is safe, else flies the safe turn rate nearest to it;
where none is safe it counts an infeasible step and flies the one whose first collision
comes latest (ties: nearest ``u_nom``, then the lowest rate).

The first time of contact is closed form (:func:`time_to_collision`): with
``c = |D|^2 - R^2``, ``b = D.D_v``, ``a = |D_v|^2``, it is 0 if ``c <= 0`` (inside the
disc), none if ``b >= 0`` (moving apart) or ``b^2 - a c <= 0`` (a miss), else
``(-b - sqrt(b^2 - a c)) / a``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numba as nb
import numpy as np
from numpy.typing import NDArray
from pydantic import Field

from aacas.components.base import register
from aacas.components.filters.barriers import barrier_bound
from aacas.components.filters.base import (
    FilterConfig,
    FilterContext,
    FilterRule,
    FilterView,
    Mask,
    SafetyFilter,
)
from aacas.components.rows import obstacle_velocity
from aacas.core.kinematics import Array


class VelocityObstacleConfig(FilterConfig):
    """The velocity-obstacle filter's fields."""

    kind: str = Field("velocity_obstacle", description="which filter")
    horizon: float = Field(
        5.0, gt=0, le=1e4, description="contacts later than this do not count (s)"
    )
    candidates: int = Field(
        41, ge=3, le=1001, description="turn rates tried, evenly over [-w, w] (-); static"
    )


def time_to_collision(dx: Array, dy: Array, dvx: Array, dvy: Array, radius: Array) -> Array:
    """First time (s) at which ``|D + D_v t| = R`` for ``t >= 0``; ``inf`` for none, 0 inside."""
    c = dx * dx + dy * dy - radius * radius
    b = dx * dvx + dy * dvy
    a = dvx * dvx + dvy * dvy
    disc = b * b - a * c
    with np.errstate(invalid="ignore", divide="ignore"):
        t = (-b - np.sqrt(np.maximum(disc, 0.0))) / a
    t = np.where((b >= 0.0) | (disc <= 0.0), math.inf, t)
    return np.where(c <= 0.0, 0.0, t)


@nb.njit(inline="always", error_model="numpy")
def _contact_row(dx, dy, dvx, dvy, radius):  # type: ignore[no-untyped-def]
    c = dx * dx + dy * dy - radius * radius
    if c <= 0.0:
        return 0.0
    b = dx * dvx + dy * dvy
    a = dvx * dvx + dvy * dvy
    disc = b * b - a * c
    if b >= 0.0 or disc <= 0.0:
        return math.inf
    return (-b - math.sqrt(disc)) / a


@nb.njit(inline="always", error_model="numpy")
def vo_row(s, i, W, A, F, X, u):  # type: ignore[no-untyped-def]
    """The filter on one row: ``(u, infeasible)``; ``F = (RADIUS, BOUND, HORIZON, DT, COUNT)``."""
    radius = s[F[0] + i]
    w = s[F[1] + i]
    horizon = s[F[2] + i]
    dt = s[F[3] + i]
    m = int(s[F[4] + i])
    wx = s[W[4] + i] if W[8] else 0.0
    wy = s[W[5] + i] if W[8] else 0.0
    safe_u = u
    safe_cost = math.inf
    late_u = u
    late_t = -1.0
    late_cost = math.inf
    for c in range(m + 1):
        uc = u if c == 0 else -w + 2.0 * w * ((c - 1) / (m - 1))
        th = s[A[2] + i] + uc * dt
        evx = s[A[5] + i] * math.cos(th) + wx
        evy = s[A[5] + i] * math.sin(th) + wy
        first = math.inf
        for k in range(len(X)):
            o = X[k]
            ovx, ovy = obstacle_velocity(s, i, W, o)
            dx = s[A[0] + i] - s[o[0] + i]
            dy = s[A[1] + i] - s[o[1] + i]
            t = _contact_row(dx, dy, evx - ovx, evy - ovy, radius)
            first = t if t < first else first
        cost = abs(uc - u)
        if first > horizon:
            if cost < safe_cost:
                safe_cost = cost
                safe_u = uc
        elif first > late_t or (first == late_t and cost < late_cost):
            late_t = first
            late_cost = cost
            late_u = uc
    if safe_cost < math.inf:
        return safe_u, 0.0
    return late_u, 1.0


@register
class VelocityObstacle(SafetyFilter):
    """The turn rate nearest the nominal one whose velocity leaves every velocity obstacle."""

    kind = "velocity_obstacle"
    Config = VelocityObstacleConfig
    compiled = FilterRule(row=vo_row, params=("radius", "bound", "horizon", "dt", "candidates"))

    def static_fields(self, config: Any) -> frozenset[str]:
        """``kind`` and ``candidates`` (the loop's length)."""
        return frozenset({"kind", "candidates"})

    def setup(
        self, config: Any, columns: Mapping[str, Array], context: FilterContext
    ) -> tuple[dict[str, Array], dict[str, Any]]:
        """``radius`` (the collision radius where none, plus ``margin``), ``bound``, ...

        The bound is the evader's ``u_max``, else ``0.5 / dt`` as for the barrier kinds.
        """
        n = context.n
        radius = np.asarray(columns["radius"], dtype=float)
        radius = np.where(np.isnan(radius), context.collision_radius, radius)
        margin = np.asarray(columns["margin"], dtype=float)
        params = {
            "radius": radius + np.where(np.isnan(margin), 0.0, margin),
            "bound": barrier_bound(context.evader.u_max, context.dt),
            "horizon": np.asarray(columns["horizon"], dtype=float),
            "dt": np.full(n, context.dt),
            "candidates": np.full(n, float(config.candidates)),
        }
        return params, {"candidates": int(config.candidates)}

    def apply(
        self, view: FilterView, params: Mapping[str, Array], tables: Mapping[str, NDArray[Any]]
    ) -> tuple[Array, Mask]:
        """The safe turn rate nearest ``u_nom`` (batched over candidates and obstacles)."""
        e, obs = view.evader, view.obstacles
        w = params["bound"][:, None]
        m = int(params["candidates"][0]) if len(w) else 3
        frac = np.arange(m) / (m - 1)
        u = np.concatenate([view.u_nom[:, None], -w + 2.0 * w * frac], axis=1)  # (B, 1 + m)
        th = e.heading[:, None] + u * params["dt"][:, None]
        evx = e.speed[:, None] * np.cos(th)
        evy = e.speed[:, None] * np.sin(th)
        if view.wind is not None:
            evx, evy = evx + view.wind[0][:, None], evy + view.wind[1][:, None]
        first = time_to_collision(
            obs.ex[:, None, :],
            obs.ey[:, None, :],
            evx[:, :, None] - obs.vx[:, None, :],
            evy[:, :, None] - obs.vy[:, None, :],
            params["radius"][:, None, None],
        ).min(axis=2)  # (B, 1 + m)
        cost = np.abs(u - view.u_nom[:, None])
        safe = first > params["horizon"][:, None]
        feasible = safe.any(axis=1)
        pick_safe = np.argmin(np.where(safe, cost, math.inf), axis=1)
        latest = first.max(axis=1, keepdims=True)
        pick_late = np.argmin(np.where(first == latest, cost, math.inf), axis=1)
        pick = np.where(feasible, pick_safe, pick_late)
        return u[np.arange(len(u)), pick], ~feasible


__all__ = ["VelocityObstacle", "VelocityObstacleConfig", "time_to_collision", "vo_row"]
