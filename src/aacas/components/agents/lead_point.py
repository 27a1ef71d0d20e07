"""The paper's adversarial pursuer: it aims at a lead point ahead of the evader (``"lead_point"``).

The aim point is ``p_e + L [cos th_e, sin th_e]`` with ``L = lead * |p_e - p_p|``
(``lead`` = 0.5 in the original V1 code, 0.4 in V2; the paper's Eqn 10 omits the
factor). The pursuer steers toward it with its heading controller, and its
``heading = "aim"`` start points it at the first aim point.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
from pydantic import Field

from aacas.components.base import (
    MAX_RATE,
    CompiledRule,
    Memory,
    Params,
    Pursuer,
    PursuerConfig,
    PursuerView,
    register,
)
from aacas.core.kinematics import Array, Unicycle


class LeadPointConfig(PursuerConfig):
    """The lead-point pursuer."""

    kind: str = Field("lead_point", description="which component steers this agent")
    lead: float = Field(
        0.5, ge=0, le=MAX_RATE, description="lead factor: aim lead * distance ahead (-)"
    )


def lead_point(
    evader: Unicycle, pursuer_x: Array, pursuer_y: Array, lead: Array
) -> tuple[Array, Array]:
    """Aim point (m) ``p_e + lead |p_e - p_p| [cos th_e, sin th_e]``."""
    dx = evader.x - pursuer_x
    dy = evader.y - pursuer_y
    reach = lead * np.sqrt(dx * dx + dy * dy)
    return evader.x + reach * evader.cos, evader.y + reach * evader.sin


def lead_point_heading(evader: Unicycle, pursuer_x: Array, pursuer_y: Array, lead: Array) -> Array:
    """Desired pursuer heading (rad): the direction from the pursuer to the lead point."""
    ax, ay = lead_point(evader, pursuer_x, pursuer_y, lead)
    return np.arctan2(ay - pursuer_y, ax - pursuer_x)


@nb.njit(inline="always", error_model="numpy")
def _row(s, ints, i, W, A, P, M, E):  # type: ignore[no-untyped-def]
    """Target vector from the pursuer ``A`` to the lead point ahead of the evader ``E``."""
    x = s[E[0] + i]
    y = s[E[1] + i]
    qx = s[A[0] + i]
    qy = s[A[1] + i]
    dx = x - qx
    dy = y - qy
    reach = s[P[0] + i] * math.sqrt(dx * dx + dy * dy)
    return (x + reach * s[E[3] + i]) - qx, (y + reach * s[E[4] + i]) - qy, 0.0


@register
class LeadPoint(Pursuer):
    """Aims at a point ``lead * distance`` ahead of the evader (the paper's pursuer)."""

    kind = "lead_point"
    Config = LeadPointConfig
    compiled = CompiledRule(row=_row, params=("lead",))

    def command(self, view: PursuerView, params: Params, memory: Memory) -> tuple[Array, Memory]:
        """Desired heading (rad): toward the lead point."""
        p = view.agent
        return lead_point_heading(view.target, p.x, p.y, params["lead"]), memory

    def initial_heading(self, agent: Unicycle, target: Unicycle, params: Params) -> Array:
        """Pointed at the initial aim point."""
        return lead_point_heading(target, agent.x, agent.y, params["lead"])


__all__ = ["LeadPoint", "LeadPointConfig", "lead_point", "lead_point_heading"]
