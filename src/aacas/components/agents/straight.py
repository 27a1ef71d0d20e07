"""An evader that flies its start heading at constant speed (``"straight"``).

It ignores its goal and every other agent: a target whose path is known in closed
form, ``p(t) = p0 + (v [cos th0, sin th0] + wind) t``, for checking pursuers against
pursuit-curve and intercept formulas. It steers by turn rate, always 0; its ``u_max``
defaults to 2 pi rad/s only so that the compiled engine (which needs a finite bound
for a turn-rate rule) runs it; the bound never acts.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
from pydantic import Field

from aacas.components.base import (
    CompiledRule,
    Evader,
    EvaderConfig,
    EvaderView,
    Memory,
    Params,
    Rate,
    register,
)
from aacas.core.kinematics import Array


class StraightConfig(EvaderConfig):
    """The straight-flying evader: the base evader fields only."""

    kind: str = Field("straight", description="which component steers this agent")
    u_max: Rate | None = Field(
        2.0 * math.pi,
        description="turn-rate bound (rad/s; never reached: the turn rate is 0); "
        "none = unbounded (numpy engine only)",
    )


@nb.njit(inline="always", error_model="numpy")
def _row(s, ints, i, W, A, P, M, X):  # type: ignore[no-untyped-def]
    """Turn rate 0."""
    return 0.0, 0.0, 0.0


@register
class Straight(Evader):
    """Flies its start heading at constant speed; a target for closed-form checks."""

    kind = "straight"
    Config = StraightConfig
    steers = "turn_rate"
    compiled = CompiledRule(row=_row)

    def command(self, view: EvaderView, params: Params, memory: Memory) -> tuple[Array, Memory]:
        """Turn rate (rad/s): 0 in every episode."""
        return np.zeros_like(view.t), memory


__all__ = ["Straight", "StraightConfig"]
