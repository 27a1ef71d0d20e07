"""A quantised position sensor with a constant bias: what a coarse position report gives.

``[scenario.evader.sensor] kind = "quantised"`` (:class:`QuantisedConfig`): at every step
each obstacle within ``range`` of the evader is reported at its true position plus a
constant bias, rounded to a grid of step ``resolution`` on each axis::

    x_hat = q floor((x + bias_x) / q + 1/2),   y_hat = q floor((y + bias_y) / q + 1/2)

so ``|x_hat - (x + bias_x)| <= q / 2``; its velocity and speed are reported exactly (as a
transponder reports them). Out of range, a tracked obstacle coasts at its last reported
velocity; one never detected is reported at ``(FAR, FAR)``, still. No random numbers.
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
from aacas.components.sensors.base import (
    FAR,
    Estimate,
    Sensor,
    SensorConfig,
    SensorContext,
    SensorRule,
    Truth,
)
from aacas.core.kinematics import Array
from aacas.core.units import Position, Positive

#: The parameters, in the order of the compiled rule's ``P``.
PARAMS = ("resolution", "bias_x", "bias_y", "range")


class QuantisedConfig(SensorConfig):
    """Positions rounded to a grid, after a constant bias; exact velocities."""

    kind: str = Field("quantised", description="which sensor")
    resolution: Positive = Field(1.0, description="grid step q of the reported positions (m)")
    bias_x: Position = Field(0.0, description="constant bias added to x before rounding (m)")
    bias_y: Position = Field(0.0, description="constant bias added to y before rounding (m)")
    range: float = Field(
        math.inf, gt=0, allow_inf_nan=True, description="detection range (m); inf = unlimited"
    )


class Quantised(Sensor):
    """Positions rounded to a grid after a constant bias, exact velocities, within a range."""

    kind = "quantised"
    Config = QuantisedConfig

    def setup(
        self, config: SensorConfig, columns: Mapping[str, Array], context: SensorContext
    ) -> tuple[dict[str, Array], dict[str, Any]]:
        """Per-episode resolution, bias and range."""
        return {p: columns[p] for p in PARAMS}, {}

    def memory(self, static: Mapping[str, Any], n: int, k: int) -> dict[str, NDArray[Any]]:
        """The last report (at FAR, still, before the first) and whether there was one."""
        out = {name: np.zeros((n, k)) for name in ("x", "y", "vx", "vy", "speed", "track")}
        out["x"][:] = FAR
        out["y"][:] = FAR
        return out

    def observe(
        self,
        truth: Truth,
        params: Mapping[str, Array],
        static: Mapping[str, Any],
        memory: dict[str, NDArray[Any]],
    ) -> Estimate:
        """This step's reports; the coasted last report where an obstacle is out of range."""
        m = memory
        q = params["resolution"][:, None]
        det = truth.distance <= params["range"][:, None]
        track = m["track"] != 0.0
        zx = q * np.floor((truth.x + params["bias_x"][:, None]) / q + 0.5)
        zy = q * np.floor((truth.y + params["bias_y"][:, None]) / q + 0.5)
        m["x"] = np.where(det, zx, np.where(track, m["x"] + m["vx"] * truth.dt, m["x"]))
        m["y"] = np.where(det, zy, np.where(track, m["y"] + m["vy"] * truth.dt, m["y"]))
        m["vx"] = np.where(det, truth.vx, m["vx"])
        m["vy"] = np.where(det, truth.vy, m["vy"])
        m["speed"] = np.where(det, truth.speed, m["speed"])
        m["track"] = np.where(det, 1.0, m["track"])
        return m["x"], m["y"], m["vx"], m["vy"], m["speed"]


@nb.njit(inline="always", error_model="numpy")
def quantised_row(s, i, key, k, dt, stride, base, P, M, tx, ty, tvx, tvy, tsp, td):  # type: ignore[no-untyped-def]
    """:meth:`Quantised.observe` for one row and one obstacle (the same operations).

    ``M = (X, Y, VX, VY, SPEED, TRACK)``.
    """
    if td <= s[P[3] + i]:
        q = s[P[0] + i]
        s[M[0] + i] = q * math.floor((tx + s[P[1] + i]) / q + 0.5)
        s[M[1] + i] = q * math.floor((ty + s[P[2] + i]) / q + 0.5)
        s[M[2] + i] = tvx
        s[M[3] + i] = tvy
        s[M[4] + i] = tsp
        s[M[5] + i] = 1.0
    elif s[M[5] + i] != 0.0:
        s[M[0] + i] = s[M[0] + i] + s[M[2] + i] * dt
        s[M[1] + i] = s[M[1] + i] + s[M[3] + i] * dt
    return s[M[0] + i], s[M[1] + i], s[M[2] + i], s[M[3] + i], s[M[4] + i]


Quantised.compiled = SensorRule(
    quantised_row,
    PARAMS,
    memory=lambda static: (FAR, FAR, 0.0, 0.0, 0.0, 0.0),
    estimate=(0, 1, 2, 3, 4),
)
register(Quantised)


__all__ = ["Quantised", "QuantisedConfig", "quantised_row"]
