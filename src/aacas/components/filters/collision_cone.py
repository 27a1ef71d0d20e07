"""The collision-cone control barrier function, C3BF (``"collision_cone"``).

Relative degree 1: ``h = D_r.v_r + |v_r| sqrt(|D_r|^2 - R^2) >= 0`` while the relative
velocity points outside the cone of the disc of radius ``R`` around the nearest
obstacle. The math is :func:`aacas.components.filters.barriers.cone_constraint`.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray

from aacas.components.base import register
from aacas.components.filters.barriers import (
    BuiltinFilterConfig,
    barrier_inputs,
    barrier_setup,
    cone_constraint,
    cone_row,
    qp_clip,
)
from aacas.components.filters.base import FilterRule, FilterView, Mask, SafetyFilter
from aacas.components.filters.hocbf_distance import STATIC
from aacas.core.kinematics import Array


@register
class CollisionCone(SafetyFilter):
    """The collision-cone barrier (C3BF) against the nearest obstacle."""

    kind = "collision_cone"
    Config = BuiltinFilterConfig
    compiled = FilterRule(
        row=cone_row, params=("radius", "bound", "gamma", "tie"), per_obstacle=("amax",)
    )

    def static_fields(self, config: Any) -> frozenset[str]:
        """As ``hocbf_distance``'s."""
        return STATIC

    def setup(
        self, config: Any, columns: Mapping[str, Array], context: Any
    ) -> tuple[dict[str, Array], dict[str, Any]]:
        """``radius``, ``bound``, ``amax`` and the gain ``gamma``."""
        params, static = barrier_setup(config, columns, context)
        params["gamma"] = np.asarray(columns["gamma"], dtype=float)
        return params, static

    def apply(
        self, view: FilterView, params: Mapping[str, Array], tables: Mapping[str, NDArray[Any]]
    ) -> tuple[Array, Mask]:
        """The clip of ``u_nom`` to the barrier's interval."""
        a, b = cone_constraint(*barrier_inputs(view, params), params["gamma"])
        return qp_clip(view.u_nom, a, b, params["bound"], params["tie"])


__all__ = ["CollisionCone"]
