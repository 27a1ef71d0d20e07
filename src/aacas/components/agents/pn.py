"""Proportional navigation: turn in proportion to the line of sight's rotation (``"pn"``).

With ``d = p_e - p_p`` and ``d_v = v_e - v_p`` (the evader as the pursuer sees it,
after the evader's move this step), the line of sight turns at

    lambda_dot = (d_x d_vy - d_y d_vx) / |d|^2        (rad/s)

and closes at ``V_c = -d . d_v / |d|`` (m/s). The pursuer's turn rate is

- pure PN (``variant = "pure"``): ``u = N lambda_dot``, the heading turns ``N`` times
  as fast as the line of sight;
- true PN (``variant = "true"``): ``u = N V_c lambda_dot / v_p``, the classical
  ``a = N V_c lambda_dot`` divided by the pursuer's speed (a fixed-speed unicycle
  accelerates only across its velocity, so this heading-rate form approximates the
  command normal to the line of sight). While the range opens (``V_c < 0``) it turns
  the other way, as the law does.

``N`` is the navigation constant (typically 3 to 5). ``d_v`` is the difference of
the two ground velocities; a uniform wind adds to both, so it is computed from the
air velocities, which is the same difference. At ``|d| = 0`` both ``lambda_dot`` and
``V_c`` are taken as 0.

The rule steers by turn rate, clipped to ``u_max``. Its default, 2 pi rad/s, is the
bound the paper's gain-2 heading-controlled pursuers obey implicitly
(``|2 wrap(.)| <= 2 pi``), so the two are equally agile; the compiled engine needs a
finite bound with ``u_max * dt < pi``. ``u_max = none`` (unbounded) runs on the
numpy engine. ``heading = "aim"`` starts the pursuer along the line of sight
(``start = "los"``) or on the collision course where one exists (``start =
"collision"``, see :mod:`aacas.components.agents.collision_course`), where PN does not turn.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any, Literal

import numba as nb
import numpy as np
from numpy.typing import NDArray
from pydantic import Field

from aacas.components.agents.collision_course import collision_heading
from aacas.components.base import (
    MAX_RATE,
    CompiledRule,
    Memory,
    Params,
    Pursuer,
    PursuerConfig,
    PursuerView,
    Rate,
    register,
)
from aacas.core.kinematics import Array, Unicycle

#: The default turn-rate bound (rad/s): what gain 2 with a wrapped heading error allows.
PN_U_MAX = 2.0 * math.pi


class PNConfig(PursuerConfig):
    """The proportional-navigation pursuer."""

    kind: str = Field("pn", description="which component steers this agent")
    variant: Literal["pure", "true"] = Field(
        "pure", description="'pure': u = N lambda_dot; 'true': u = N V_c lambda_dot / v_p"
    )
    N: float = Field(3.0, gt=0, le=MAX_RATE, description="navigation constant (-)")
    start: Literal["los", "collision"] = Field(
        "los",
        description="where heading = 'aim' points it: the line of sight, or the collision "
        "course where one exists",
    )
    u_max: Rate | None = Field(
        PN_U_MAX,
        description="turn-rate bound (rad/s); none = unbounded (numpy engine only)",
    )


def pn_turn_rate(
    agent: Unicycle, target: Unicycle, N: Array, true_pn: Array
) -> tuple[Array, Array, Array]:
    """PN's turn rate (rad/s), and ``lambda_dot`` (rad/s) and ``V_c`` (m/s) it comes from.

    Args:
        agent: the pursuer.
        target: the evader (air velocity from its speed and heading).
        N: navigation constant (-).
        true_pn: 1.0 for true PN, 0.0 for pure PN.
    """
    dx = target.x - agent.x
    dy = target.y - agent.y
    dvx = target.speed * target.cos - agent.speed * agent.cos
    dvy = target.speed * target.sin - agent.speed * agent.sin
    r2 = dx * dx + dy * dy
    apart = r2 > 0.0
    lam_dot = np.divide(dx * dvy - dy * dvx, r2, out=np.zeros_like(r2), where=apart)
    r = np.sqrt(r2)
    closing = np.divide(-(dx * dvx + dy * dvy), r, out=np.zeros_like(r2), where=apart)
    scale = np.where(true_pn != 0.0, closing / agent.speed, 1.0)
    return N * lam_dot * scale, lam_dot, closing


@nb.njit(inline="always", error_model="numpy")
def _row(s, ints, i, W, A, P, M, E):  # type: ignore[no-untyped-def]
    """PN's turn rate for the pursuer ``A`` and the evader ``E`` (as :func:`pn_turn_rate`)."""
    dx = s[E[0] + i] - s[A[0] + i]
    dy = s[E[1] + i] - s[A[1] + i]
    ve = s[E[5] + i]
    vp = s[A[5] + i]
    dvx = ve * s[E[3] + i] - vp * s[A[3] + i]
    dvy = ve * s[E[4] + i] - vp * s[A[4] + i]
    r2 = dx * dx + dy * dy
    apart = r2 > 0.0
    lam_dot = (dx * dvy - dy * dvx) / r2 if apart else 0.0
    r = math.sqrt(r2)
    closing = -(dx * dvx + dy * dvy) / r if apart else 0.0
    scale = closing / vp if s[P[1] + i] != 0.0 else 1.0
    return s[P[0] + i] * lam_dot * scale, 0.0, 0.0


@register
class PN(Pursuer):
    """Proportional navigation: turns N times the line of sight's rate (pure or true PN)."""

    kind = "pn"
    Config = PNConfig
    steers = "turn_rate"
    compiled = CompiledRule(row=_row, params=("N", "true_pn"))

    def prepare(self, columns: Mapping[str, NDArray[Any]]) -> dict[str, Array]:
        """``N``, and the variant and start as 1.0 / 0.0 flags, per episode."""
        return {
            "N": np.asarray(columns["N"], dtype=float),
            "true_pn": (np.asarray(columns["variant"]) == "true").astype(float),
            "collision_start": (np.asarray(columns["start"]) == "collision").astype(float),
        }

    def command(self, view: PursuerView, params: Params, memory: Memory) -> tuple[Array, Memory]:
        """Turn rate (rad/s): ``N lambda_dot`` (pure) or ``N V_c lambda_dot / v_p`` (true)."""
        u, _, _ = pn_turn_rate(view.agent, view.target, params["N"], params["true_pn"])
        return u, memory

    def initial_heading(self, agent: Unicycle, target: Unicycle, params: Params) -> Array:
        """Along the line of sight, or on the collision course (``start = "collision"``)."""
        los = np.arctan2(target.y - agent.y, target.x - agent.x)
        return np.where(params["collision_start"] != 0.0, collision_heading(agent, target), los)


__all__ = ["PN", "PNConfig", "PN_U_MAX", "pn_turn_rate"]
