"""The least-restrictive HJ filter (``"hj"``).

``u_nom`` while the air3d value of the nearest obstacle's relative state is above the
margin, ``V > margin``; else the HJ-optimal evader's turn ``w sign(S_e)``. The value
``V`` and the switching function ``S_e`` are read from one table per batch
(:func:`aacas.core.hj.unavoidable_set`), keyed by the evader's speed and bound, the
pursuer's, the radius, the horizon and the grid.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numba as nb
import numpy as np
from numpy.typing import NDArray

from aacas.components.base import register
from aacas.components.filters.barriers import (
    BuiltinFilterConfig,
    check_hj_margin,
    hj_margin,
    nearest_row,
)
from aacas.components.filters.base import FilterRule, FilterView, Mask, SafetyFilter
from aacas.components.filters.hocbf_distance import STATIC
from aacas.core.errors import ConfigError
from aacas.core.hj import DEFAULT_DOMAIN, TWO_PI, ReachKey, to_relative, unavoidable_set
from aacas.core.kinematics import Array
from aacas.core.tables import grid_names, grid_tables, interp3, interpolate, read_grid

#: The compiled filter's tables, in the order of its ``T`` tuple.
HJ_TABLES = (*grid_names("hj_value"), "hj_s_e")


@nb.njit(inline="always", error_model="numpy")
def hj_row(s, i, W, A, F, X, u, T):  # type: ignore[no-untyped-def]
    """The HJ filter on one row: ``(u, 0.0)``; ``F = (MARGIN, BOUND)``, ``T``: :data:`HJ_TABLES`."""
    dx, dy, ovx, ovy, _ax, _ay, _k = nearest_row(s, i, W, A, X)
    c = s[A[3] + i]
    sn = s[A[4] + i]
    # The obstacle in the evader's frame (air3d x, y) and its heading relative to it.
    x = -(c * dx + sn * dy)
    y = -(-sn * dx + c * dy)
    psi = math.atan2(c * ovy - sn * ovx, c * ovx + sn * ovy)
    v, inside = interp3(T[0], T[1], T[2], T[3], T[4], x, y, psi)
    if inside and v <= s[F[0] + i]:
        s_e, _ = interp3(T[5], T[1], T[2], T[3], T[4], x, y, psi)
        w = s[F[1] + i]
        return (w if s_e >= 0.0 else -w), 0.0
    return u, 0.0


@register
class HjFilter(SafetyFilter):
    """Least restrictive: the nominal turn unless the air3d value is within the margin."""

    kind = "hj"
    Config = BuiltinFilterConfig
    compiled = FilterRule(row=hj_row, params=("margin", "bound"), tables=HJ_TABLES)

    def static_fields(self, config: Any) -> frozenset[str]:
        """The built-in static fields and ``radius`` (it keys the table)."""
        return STATIC | {"radius"}

    def setup(
        self, config: Any, columns: Mapping[str, Array], context: Any
    ) -> tuple[dict[str, Array], dict[str, Any]]:
        """``margin`` and ``bound`` (``u_max``, else ``2 pi``), and the table's key.

        Raises:
            ConfigError: the evader's speed, bound or the radius differ within the batch.
        """
        n = context.n
        margin = np.asarray(columns["margin"], dtype=float)
        margin = np.where(np.isnan(margin), hj_margin(config.nodes, DEFAULT_DOMAIN), margin)
        check_hj_margin(margin, config.nodes, config.small_margin)
        u_max = np.asarray(context.evader.u_max, dtype=float)
        bound = np.where(np.isfinite(u_max), u_max, TWO_PI)
        speed = np.asarray(context.evader.state.speed, dtype=float)
        radius = np.asarray(columns["radius"], dtype=float)
        radius = np.where(np.isnan(radius), context.collision_radius, radius)
        for name, values in (("speed", speed), ("u_max", bound), ("filter.radius", radius)):
            if len(values) and np.any(values != values[0]):
                raise ConfigError(
                    f"evader.{name}: the hj filter's table needs one value per batch "
                    "(do not vary it within a batch)"
                )
        table = ReachKey(
            float(context.evader_config.speed),
            config.pursuer_speed,
            float(bound[0]) if n else TWO_PI,
            config.pursuer_u_max,
            radius=float(radius[0]) if n else float(config.radius or 2.0),
            horizon=config.horizon,
            nodes=config.nodes,
            domain=DEFAULT_DOMAIN,
            accuracy=config.accuracy,
            solver=config.solver,
        )
        return {"margin": margin, "bound": bound}, {"table": table}

    def tables(self, static: Mapping[str, Any]) -> dict[str, NDArray[Any]]:
        """``V`` on its grid and ``S_e`` (:func:`aacas.core.hj.unavoidable_set`)."""
        table = unavoidable_set(key=static["table"])
        out = grid_tables("hj_value", table.grid, table.value)
        out["hj_s_e"] = table.s_e
        return {k: np.ascontiguousarray(v) for k, v in out.items()}

    def apply(
        self, view: FilterView, params: Mapping[str, Array], tables: Mapping[str, NDArray[Any]]
    ) -> tuple[Array, Mask]:
        """``w sign(S_e)`` where ``V <= margin`` inside the table, else ``u_nom``."""
        obs, e = view.obstacles, view.evader
        rows = np.arange(len(view.u_nom))
        j = view.nearest()
        dx, dy = obs.ex[rows, j], obs.ey[rows, j]
        ovx, ovy = obs.vx[rows, j], obs.vy[rows, j]
        theta_p = np.arctan2(ovy, ovx)
        x, y, psi = to_relative(e.x, e.y, e.heading, e.x - dx, e.y - dy, theta_p)
        grid, value = read_grid(tables, "hj_value")
        v, inside = interpolate(grid, value, x, y, psi)
        s_e, _ = interpolate(grid, tables["hj_s_e"], x, y, psi)
        act = inside & (v <= params["margin"])
        w = params["bound"]
        u = np.where(act, np.where(s_e >= 0.0, w, -w), view.u_nom)
        return u, np.zeros(len(u), dtype=bool)


__all__ = ["HJ_TABLES", "HjFilter", "hj_row"]
