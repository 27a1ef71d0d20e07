"""Pure pursuit: the pursuer steers straight at the evader's current position (``"pure_pursuit"``).

The lead-point pursuer with ``lead = 0``; its ``heading = "aim"`` start points it at
the evader.
"""

from __future__ import annotations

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
from aacas.core.kinematics import Array


class PurePursuitConfig(PursuerConfig):
    """The pure-pursuit pursuer: the base pursuer fields only."""

    kind: str = Field("pure_pursuit", description="which component steers this agent")


@nb.njit(inline="always", error_model="numpy")
def _row(s, ints, i, W, A, P, M, E):  # type: ignore[no-untyped-def]
    """Target vector from the pursuer ``A`` to the evader ``E``."""
    return s[E[0] + i] - s[A[0] + i], s[E[1] + i] - s[A[1] + i], 0.0


@register
class PurePursuit(Pursuer):
    """Steers straight at the evader (the lead point with lead 0)."""

    kind = "pure_pursuit"
    Config = PurePursuitConfig
    compiled = CompiledRule(row=_row)

    def command(self, view: PursuerView, params: Params, memory: Memory) -> tuple[Array, Memory]:
        """Desired heading (rad): toward the evader."""
        p, e = view.agent, view.target
        return np.arctan2(e.y - p.y, e.x - p.x), memory


__all__ = ["PurePursuit", "PurePursuitConfig"]
