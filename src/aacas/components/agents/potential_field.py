"""The classical artificial potential field (kind ``"potential_field"``), Khatib 1986.

The evader heads along the total force ``F = F_att + sum_k F_rep,k``, ``F = -grad U``:

- attraction to the goal ``g`` (``d_g = g - p``): ``attraction = "conic"`` (default),
  ``U_att = k_att |d_g|``, a force of constant size ``k_att d_g / |d_g|``;
  ``"quadratic"`` (Khatib's), ``U_att = k_att |d_g|^2 / 2``, the force ``k_att d_g``;
- repulsion from every sensed agent within ``rho0`` of the evader (``rho = |p - p_k|``,
  ``e_k = (p - p_k) / rho`` pointing away from it): ``U_rep = k_rep (1/rho - 1/rho0)^2 / 2``
  for ``rho <= rho0`` (else 0), the force ``k_rep (1/rho - 1/rho0) / rho^2 e_k``, which
  vanishes at ``rho0`` and grows without bound as ``rho -> 0`` (an agent at
  ``rho = 0`` exactly adds nothing: it has no direction).

Potentials are in arbitrary units ``u``: ``k_att`` in u/m (conic) or u/m^2
(quadratic), ``k_rep`` in u m^2. Only the direction of ``F`` is used, so only the
ratio ``k_rep / k_att`` matters. The rule is memoryless and ignores velocities. The
desired heading is ``atan2(F_y, F_x)``; the engine's heading controller ``u = gain
wrap(desired - heading)``, clipped to ``u_max``, turns the evader toward it at its
constant speed (a unicycle cannot follow the force's size, only its direction). A
zero total force (a local minimum of ``U``: the goal and an agent on a line, at the
equilibrium) keeps the current heading.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, Literal

import numba as nb
import numpy as np
from numpy.typing import NDArray
from pydantic import Field

from aacas.components.base import (
    MAX_LENGTH,
    CompiledRule,
    Evader,
    EvaderConfig,
    EvaderView,
    Memory,
    Params,
    register,
)
from aacas.core.kinematics import Array


class PotentialFieldConfig(EvaderConfig):
    """The potential-field evader: attraction to the goal, repulsion from nearby agents."""

    kind: str = Field("potential_field", description="which component steers this agent")
    k_att: float = Field(
        1.0, gt=0, le=1e6, description="attraction gain (u/m conic, u/m^2 quadratic)"
    )
    k_rep: float = Field(200.0, ge=0, le=1e9, description="repulsion gain (u m^2)")
    rho0: float = Field(
        10.0, gt=0, le=MAX_LENGTH, description="influence radius: agents farther push nothing (m)"
    )
    attraction: Literal["conic", "quadratic"] = Field(
        "conic",
        description="attractive potential: k_att |d| ('conic', a unit-size force) or "
        "k_att |d|^2 / 2 ('quadratic', Khatib's, a force linear in the distance)",
    )


def repulsion(ex: Array, ey: Array, rho: Array, k_rep: Array, rho0: Array) -> tuple[Array, Array]:
    """Khatib's repulsive force ``k_rep (1/rho - 1/rho0) / rho^2 e`` (u/m), 0 beyond ``rho0``.

    ``(ex, ey) = p - p_k`` (m), ``rho = |(ex, ey)|``; any shapes that broadcast.
    """
    near = (rho <= rho0) & (rho > 0.0)
    r = np.where(near, rho, 1.0)
    c = np.where(near, k_rep * (1.0 / r - 1.0 / rho0) / (r * r), 0.0)
    return c * ex / r, c * ey / r


def attraction(
    gx: Array, gy: Array, gd: Array, k_att: Array, quadratic: Array
) -> tuple[Array, Array]:
    """The attractive force (u/m) toward the goal at ``(gx, gy) = g - p`` (m), ``gd = |g - p|``."""
    quad = quadratic != 0.0
    n = np.where(quad | (gd == 0.0), 1.0, gd)
    return k_att * gx / n, k_att * gy / n


def potential_field_heading(view: EvaderView, params: Params) -> Array:
    """Desired heading (rad): the direction of the total force, for a batch."""
    agent, goal, obs = view.agent, view.goal, view.obstacles
    fx, fy = attraction(goal.dx, goal.dy, goal.distance, params["k_att"], params["quadratic"])
    if obs.ex.shape[1]:
        rx, ry = repulsion(
            obs.ex, obs.ey, obs.distance, params["k_rep"][:, None], params["rho0"][:, None]
        )
        fx = fx + rx.sum(axis=1)
        fy = fy + ry.sum(axis=1)
    zero = (fx == 0.0) & (fy == 0.0)
    return np.arctan2(np.where(zero, agent.sin, fy), np.where(zero, agent.cos, fx))


# ---- the compiled rule -------------------------------------------------------------------
# P = (K_ATT, K_REP, RHO0, QUADRATIC); per obstacle X = (OX, OY, VA, VB, OSPD, D, MODE);
# W = (T, GX, GY, GD, ...); A = (X, Y, H, C, S, V, R): see aacas.engines.compiled.


@nb.njit(inline="always", error_model="numpy")
def _row(s, ints, i, W, A, P, M, X):  # type: ignore[no-untyped-def]
    """Target vector: the total force (the numpy rule's arithmetic, as selects)."""
    x = s[A[0] + i]
    y = s[A[1] + i]
    gx = s[W[1] + i] - x
    gy = s[W[2] + i] - y
    gd = s[W[3] + i]
    k_att = s[P[0] + i]
    k_rep = s[P[1] + i]
    rho0 = s[P[2] + i]
    n = 1.0 if (s[P[3] + i] != 0.0) or gd == 0.0 else gd
    ax = k_att * gx / n
    ay = k_att * gy / n
    rx = 0.0
    ry = 0.0
    for k in range(len(X)):
        o = X[k]
        rho = s[o[5] + i]
        near = (rho <= rho0) & (rho > 0.0)
        r = rho if near else 1.0
        c = k_rep * (1.0 / r - 1.0 / rho0) / (r * r) if near else 0.0
        rx += c * (x - s[o[0] + i]) / r
        ry += c * (y - s[o[1] + i]) / r
    fx = ax + rx
    fy = ay + ry
    zero = (fx == 0.0) & (fy == 0.0)
    return (s[A[3] + i] if zero else fx), (s[A[4] + i] if zero else fy), 0.0


_PARAMS = ("k_att", "k_rep", "rho0", "quadratic")


@register
class PotentialField(Evader):
    """Artificial potential field (Khatib 1986): heads along attraction plus repulsion."""

    kind = "potential_field"
    Config = PotentialFieldConfig
    compiled = CompiledRule(row=_row, params=_PARAMS)

    def prepare(self, columns: Mapping[str, NDArray[Any]]) -> dict[str, Array]:
        """The gains and radius, and ``quadratic`` (1 for ``attraction = "quadratic"``)."""
        out = {k: np.asarray(columns[k], dtype=float) for k in _PARAMS[:3]}
        out["quadratic"] = (np.asarray(columns["attraction"]).astype(str) == "quadratic").astype(
            float
        )
        return out

    def command(self, view: EvaderView, params: Params, memory: Memory) -> tuple[Array, Memory]:
        """Desired heading (rad), see :func:`potential_field_heading`."""
        return potential_field_heading(view, params), memory


__all__ = [
    "PotentialField",
    "PotentialFieldConfig",
    "attraction",
    "potential_field_heading",
    "repulsion",
]
