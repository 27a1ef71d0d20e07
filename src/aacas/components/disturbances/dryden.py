"""Dryden turbulence (MIL-F-8785C, low altitude) on every aircraft of the game.

``[scenario.turbulence] kind = "dryden"`` (the default kind; :class:`DrydenConfig`): a
longitudinal gust component ``u`` along each aircraft's heading (first-order filter) and
a lateral ``v`` to its left (second-order), added to its ground velocity in the Euler
step as the constant wind is. The filters are discretised exactly (stationary from the
start of an episode: the states start from their stationary law). Absent, no engine does
any of this work (``docs/sensing.md``).

Random numbers come from the keyed streams (:mod:`aacas.components.noise`): aircraft
``a``'s (0 the evader, ``j + 1`` pursuer ``j``) are ``DISTURBANCE_STREAMS + 16 a + (0..11)``.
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
from aacas.components.disturbances.base import (
    DISTURBANCE_STREAMS,
    STREAMS_PER_AIRCRAFT,
    Disturbance,
    DisturbanceConfig,
    DisturbanceContext,
    DisturbanceRule,
    Gust,
    GustView,
)
from aacas.components.noise import normal, normal_pair, normal_pair_row, normal_row
from aacas.core.kinematics import Array
from aacas.core.units import NonNegative

#: First random stream of the turbulence (aircraft ``a``: ``+ 16 a``).
TURBULENCE_STREAMS = DISTURBANCE_STREAMS
#: Feet per metre (the Dryden low-altitude formulas take feet).
FT = 1.0 / 0.3048
#: The lowest and highest altitudes of the low-altitude formulas (m): 10 ft and 1,000 ft.
MIN_ALTITUDE = 10.0 * 0.3048
MAX_ALTITUDE = 1000.0 * 0.3048
_H3 = math.sqrt(3.0) / 2.0
#: The filter coefficients, per aircraft, in the order of the compiled rules' ``P``.
PARAMS = ("su", "au", "bu", "sv", "f11", "f12", "f21", "f22", "l11", "l21", "l22")


class DrydenConfig(DisturbanceConfig):
    """Dryden turbulence (MIL-F-8785C, low altitude) on every aircraft of the game."""

    kind: str = Field("dryden", description="turbulence model")
    w20: NonNegative = Field(
        7.72, le=100.0, description="wind speed at 20 ft (m/s); 7.72 = 15 kt, 'light'"
    )
    altitude: float = Field(
        10.0,
        ge=MIN_ALTITUDE,
        le=MAX_ALTITUDE,
        description="flight altitude (m), 3.048 to 304.8 (10 to 1,000 ft)",
    )


def dryden_parameters(w20: float, altitude: float) -> tuple[float, float, float, float]:
    """MIL-F-8785C low-altitude intensities and scale lengths.

    With ``h`` the altitude in ft: ``sigma_w = 0.1 W20``, ``sigma_u = sigma_v = sigma_w /
    (0.177 + 0.000823 h)^0.4``, ``L_u = L_v = h / (0.177 + 0.000823 h)^1.2`` (ft).

    Args:
        w20: wind speed at 20 ft (m/s).
        altitude: altitude (m).

    Returns:
        ``(sigma_u, sigma_v, L_u, L_v)``: intensities (m/s) and scale lengths (m).
    """
    h = altitude * FT
    base = 0.177 + 0.000823 * h
    sigma = 0.1 * w20 / base**0.4
    length = h / base**1.2 / FT
    return sigma, sigma, length, length


def _lateral(tau: Array, dt: float) -> tuple[Array, ...]:
    """Exact discretisation of the lateral filter's shape, in unit-variance states.

    ``H(s) = (1 + sqrt(3) tau s) / (1 + tau s)^2`` (``tau = L_v / V``) as
    ``x' = F x + G w`` with ``F = [[0, 1], [-1/tau^2, -2/tau]]``, ``G = (0, 1)``,
    ``y = (x1 / tau^2 + sqrt(3) x2 / tau)``; for white ``w`` of unit intensity the
    stationary covariance is ``diag(tau^3 / 4, tau / 4)`` and ``var y = 1 / tau``. In the
    scaled states ``z = (2 x1 / tau^1.5, 2 x2 / tau^0.5)`` (unit stationary covariance)
    ``y sqrt(tau) = (z1 + sqrt(3) z2) / 2``. The step ``z' = Phi z + L n`` uses
    ``Phi = exp(F dt)`` in closed form (a double pole) and ``L L^T = Q``, the noise
    covariance ``int_0^dt exp(F s) G G^T exp(F s)^T ds`` by 48-point Gauss-Legendre
    quadrature.

    Returns:
        ``Phi`` (f11, f12, f21, f22) and the Cholesky factor (l11, l21, l22) of ``Q``.
    """
    h = dt / tau
    e = np.exp(-h)
    # exp(F dt) = exp(-dt/tau) (I + (F + I/tau) dt), then z = D^-1 x, D = diag(tau^1.5, tau^.5)/2
    f11 = e * (1.0 + h)
    f12 = e * dt / tau  # (dt) * sqrt(tau) / tau^1.5
    f21 = -e * h  # (-dt / tau^2) * tau^1.5 / sqrt(tau)
    f22 = e * (1.0 - h)
    nodes, weights = np.polynomial.legendre.leggauss(48)
    shape = (-1,) + (1,) * np.ndim(tau)
    s = (nodes.reshape(shape) + 1.0) * 0.5 * dt  # (48, *tau.shape)
    w = weights.reshape(shape) * 0.5 * dt
    g = np.exp(-s / tau)
    a = g * s / tau**1.5 * 2.0  # exp(F s) G, scaled
    b = g * (1.0 - s / tau) / np.sqrt(tau) * 2.0
    q11 = (w * a * a).sum(axis=0)
    q12 = (w * a * b).sum(axis=0)
    q22 = (w * b * b).sum(axis=0)
    l11 = np.sqrt(q11)
    l21 = q12 / l11
    l22 = np.sqrt(np.maximum(q22 - l21 * l21, 0.0))
    return f11, f12, f21, f22, l11, l21, l22


def coefficients(
    w20: Array | float, altitude: Array | float, speeds: Array, dt: float
) -> dict[str, Array]:
    """The filter coefficients for aircraft of airspeeds ``speeds`` (m/s, ``(B, A)``).

    ``w20`` and ``altitude`` are ``(B, 1)`` (or scalars). Frozen field: a gust of spatial
    scale ``L`` passes an aircraft at airspeed ``V`` in ``L / V`` s, so its filters have
    time constants ``L_u / V`` and ``L_v / V``. Returns ``(B, A)`` arrays: ``su`` and
    ``sv`` the intensities (m/s), ``au = exp(-V dt / L_u)``, ``bu = su sqrt(1 - au^2)``,
    ``f11 .. f22`` the lateral step matrix and ``l11, l21, l22`` its noise's Cholesky
    factor (unit-variance states).
    """
    sigma_u, sigma_v, lu, lv = dryden_parameters(w20, altitude)  # type: ignore[arg-type]
    v = np.asarray(speeds, dtype=float)
    au = np.exp(-v * dt / lu)
    f11, f12, f21, f22, l11, l21, l22 = _lateral(lv / v, dt)
    su = np.broadcast_to(sigma_u, v.shape) * np.ones_like(v)
    sv = np.broadcast_to(sigma_v, v.shape) * np.ones_like(v)
    return {
        "su": su,
        "au": au,
        "bu": su * np.sqrt(1.0 - au * au),
        "sv": sv,
        "f11": f11,
        "f12": f12,
        "f21": f21,
        "f22": f22,
        "l11": l11,
        "l21": l21,
        "l22": l22,
    }


class Dryden(Disturbance):
    """Dryden turbulence (MIL-F-8785C, low altitude) on every aircraft of the game."""

    kind = "dryden"
    Config = DrydenConfig

    def setup(
        self,
        config: DisturbanceConfig,
        columns: Mapping[str, Array],
        context: DisturbanceContext,
    ) -> tuple[dict[str, Array], dict[str, Any]]:
        """Per-episode, per-aircraft filter coefficients (:func:`coefficients`)."""
        speeds = np.stack([np.asarray(s, dtype=float) for s in context.speeds], axis=1)
        w20 = columns["w20"][:, None]
        altitude = columns["altitude"][:, None]
        return coefficients(w20, altitude, speeds, context.dt), {}

    def memory(
        self, params: Mapping[str, Array], static: Mapping[str, Any], key: NDArray[np.uint64]
    ) -> dict[str, NDArray[Any]]:
        """Each aircraft's filter states ``u`` (m/s), ``z1``, ``z2`` (-), ``(B, A)``, stationary."""
        su = params["su"]
        n, a = su.shape
        step = np.zeros(n, dtype=np.int64)
        out = {name: np.empty((n, a)) for name in ("u", "z1", "z2")}
        for j in range(a):
            b = DISTURBANCE_STREAMS + STREAMS_PER_AIRCRAFT * j
            out["u"][:, j] = su[:, j] * normal(key, step, b + 6, b + 7)
            out["z1"][:, j] = normal(key, step, b + 8, b + 9)
            out["z2"][:, j] = normal(key, step, b + 10, b + 11)
        return out

    def gusts(
        self,
        view: GustView,
        params: Mapping[str, Array],
        static: Mapping[str, Any],
        memory: dict[str, NDArray[Any]],
    ) -> list[Gust]:
        """Each aircraft's gust in the world frame: ``u`` along its heading, ``v`` to its left."""
        out = []
        for j, (cos, sin) in enumerate(view.headings):
            u = memory["u"][:, j]
            v = lateral(params, memory, j)
            out.append((u * cos - v * sin, u * sin + v * cos))
        return out

    def advance(
        self,
        view: GustView,
        params: Mapping[str, Array],
        static: Mapping[str, Any],
        memory: dict[str, NDArray[Any]],
    ) -> None:
        """One step of every filter, driven by the normals of the step."""
        p, m = params, memory
        for j in range(p["su"].shape[1]):
            b = DISTURBANCE_STREAMS + STREAMS_PER_AIRCRAFT * j
            nu, n1 = normal_pair(view.key, view.steps, b, b + 1)
            n2 = normal(view.key, view.steps, b + 2, b + 3)
            z1, z2 = m["z1"][:, j].copy(), m["z2"][:, j].copy()
            m["u"][:, j] = p["au"][:, j] * m["u"][:, j] + p["bu"][:, j] * nu
            m["z1"][:, j] = p["f11"][:, j] * z1 + p["f12"][:, j] * z2 + p["l11"][:, j] * n1
            m["z2"][:, j] = (
                p["f21"][:, j] * z1
                + p["f22"][:, j] * z2
                + (p["l21"][:, j] * n1 + p["l22"][:, j] * n2)
            )


def lateral(params: Mapping[str, Array], memory: Mapping[str, NDArray[Any]], j: int) -> Array:
    """Aircraft ``j``'s lateral gust ``v`` (m/s)."""
    return params["sv"][:, j] * (0.5 * memory["z1"][:, j] + _H3 * memory["z2"][:, j])


# ---- compiled: P = PARAMS' offsets, M = (U, Z1, Z2) ----------------------------------------
@nb.njit(inline="always", error_model="numpy")
def dryden_init(s, i, key, base, P, M):  # type: ignore[no-untyped-def]
    """:meth:`Dryden.memory` for one row and one aircraft."""
    s[M[0] + i] = s[P[0] + i] * normal_row(key, 0, base + 6, base + 7)
    s[M[1] + i] = normal_row(key, 0, base + 8, base + 9)
    s[M[2] + i] = normal_row(key, 0, base + 10, base + 11)


@nb.njit(inline="always", error_model="numpy")
def dryden_gust(s, i, key, k, t, dt, base, P, M, c, sn):  # type: ignore[no-untyped-def]
    """:meth:`Dryden.gusts` for one row and one aircraft."""
    u = s[M[0] + i]
    v = s[P[3] + i] * (0.5 * s[M[1] + i] + _H3 * s[M[2] + i])
    return u * c - v * sn, u * sn + v * c


@nb.njit(inline="always", error_model="numpy")
def dryden_advance(s, i, key, k, base, P, M):  # type: ignore[no-untyped-def]
    """:meth:`Dryden.advance` for one row and one aircraft."""
    nu, n1 = normal_pair_row(key, k, base, base + 1)
    n2 = normal_row(key, k, base + 2, base + 3)
    z1 = s[M[1] + i]
    z2 = s[M[2] + i]
    s[M[0] + i] = s[P[1] + i] * s[M[0] + i] + s[P[2] + i] * nu
    s[M[1] + i] = s[P[4] + i] * z1 + s[P[5] + i] * z2 + s[P[8] + i] * n1
    s[M[2] + i] = s[P[6] + i] * z1 + s[P[7] + i] * z2 + (s[P[9] + i] * n1 + s[P[10] + i] * n2)


Dryden.compiled = DisturbanceRule(
    gust=dryden_gust,
    params=lambda static: PARAMS,
    memory=lambda static: (0.0, 0.0, 0.0),
    init=dryden_init,
    advance=dryden_advance,
)
register(Dryden)


__all__ = [
    "FT",
    "MAX_ALTITUDE",
    "MIN_ALTITUDE",
    "PARAMS",
    "TURBULENCE_STREAMS",
    "Dryden",
    "DrydenConfig",
    "coefficients",
    "dryden_advance",
    "dryden_gust",
    "dryden_init",
    "dryden_parameters",
    "lateral",
]
