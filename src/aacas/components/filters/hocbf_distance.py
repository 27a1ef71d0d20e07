"""A second-order control barrier function on the distance (``"hocbf_distance"``).

``h = |D|^2 - R^2`` against the nearest obstacle, relative degree 2; the QP
``min (u - u_nom)^2`` s.t. ``psi1' + alpha2 psi1 >= 0``, ``|u| <= w`` solved exactly by a
clip (:func:`aacas.components.filters.barriers.qp_clip`). The math is
:func:`aacas.components.filters.barriers.hocbf_constraint`.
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
    hocbf_constraint,
    hocbf_row,
    qp_clip,
)
from aacas.components.filters.base import FilterRule, FilterView, Mask, SafetyFilter
from aacas.core.kinematics import Array


@register
class HocbfDistance(SafetyFilter):
    """A second-order barrier on the distance to the nearest obstacle."""

    kind = "hocbf_distance"
    Config = BuiltinFilterConfig
    compiled = FilterRule(
        row=hocbf_row,
        params=("radius", "bound", "alpha1", "alpha2", "tie"),
        per_obstacle=("amax",),
    )

    def static_fields(self, config: Any) -> frozenset[str]:
        """``kind`` and ``robust``, and the ``hj`` table's fields (unused here)."""
        return STATIC

    def setup(
        self, config: Any, columns: Mapping[str, Array], context: Any
    ) -> tuple[dict[str, Array], dict[str, Any]]:
        """``radius``, ``bound``, ``amax`` and the gains ``alpha1``, ``alpha2``."""
        params, static = barrier_setup(config, columns, context)
        params["alpha1"] = np.asarray(columns["alpha1"], dtype=float)
        params["alpha2"] = np.asarray(columns["alpha2"], dtype=float)
        return params, static

    def apply(
        self, view: FilterView, params: Mapping[str, Array], tables: Mapping[str, NDArray[Any]]
    ) -> tuple[Array, Mask]:
        """The clip of ``u_nom`` to the barrier's interval."""
        a, b = hocbf_constraint(*barrier_inputs(view, params), params["alpha1"], params["alpha2"])
        return qp_clip(view.u_nom, a, b, params["bound"], params["tie"])


#: The built-in filters' static fields: one batch per value.
STATIC = frozenset(
    {
        "kind",
        "tie_break",
        "robust",
        "pursuer_speed",
        "pursuer_u_max",
        "horizon",
        "nodes",
        "accuracy",
    }
)

__all__ = ["HocbfDistance", "STATIC"]
