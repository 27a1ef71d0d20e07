"""Dryden turbulence (MIL-F-8785C, low altitude) on every aircraft of the game.

``[scenario.turbulence] kind = "dryden"`` (:class:`TurbulenceConfig`): a longitudinal
gust component ``u`` along each aircraft's heading (first-order filter) and a lateral
``v`` to its left (second-order), added to its ground velocity in the Euler step as the
constant wind is. The filters are discretised exactly (stationary from the start of an
episode: the states start from their stationary law). Absent, no engine does any of
this work (``docs/sensing.md``).

Random numbers come from the keyed streams (:mod:`aacas.components.noise`): agent ``a``'s
(0 the evader, ``j + 1`` pursuer ``j``) are ``TURBULENCE_STREAMS + 16 a + (0..11)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numba as nb
import numpy as np
from numpy.typing import NDArray
from pydantic import BaseModel, Field

from aacas.components.noise import normal, normal_pair, normal_pair_row, normal_row
from aacas.components.rows import clip, wrap_near
from aacas.core.batching import concat, take
from aacas.core.kinematics import Array
from aacas.core.units import STRICT, NonNegative

#: First random stream of the turbulence (agent ``a``: ``+ 16 a``).
TURBULENCE_STREAMS = 2048
#: Feet per metre (the Dryden low-altitude formulas take feet).
FT = 1.0 / 0.3048
#: The lowest and highest altitudes of the low-altitude formulas (m): 10 ft and 1,000 ft.
MIN_ALTITUDE = 10.0 * 0.3048
MAX_ALTITUDE = 1000.0 * 0.3048
_H3 = math.sqrt(3.0) / 2.0


class TurbulenceConfig(BaseModel):
    """Dryden turbulence (MIL-F-8785C, low altitude) on every aircraft of the game."""

    model_config = STRICT

    kind: Literal["dryden"] = Field("dryden", description="turbulence model")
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


@dataclass(frozen=True)
class TurbulenceSetup:
    """Dryden filter coefficients for a batch, ``(B, A)`` per agent (evader, then pursuers).

    Attributes:
        su: longitudinal intensity ``sigma_u`` (m/s).
        au: ``exp(-V dt / L_u)``.
        bu: ``sigma_u sqrt(1 - au^2)`` (m/s).
        sv: lateral intensity ``sigma_v`` (m/s).
        f11, f12, f21, f22: the lateral step matrix (unit-variance states).
        l11, l21, l22: Cholesky factor of its noise covariance.
    """

    su: Array
    au: Array
    bu: Array
    sv: Array
    f11: Array
    f12: Array
    f21: Array
    f22: Array
    l11: Array
    l21: Array
    l22: Array

    @property
    def static(self) -> int:
        """The number of agents."""
        return int(self.su.shape[1])

    def take(self, index: NDArray[np.intp]) -> TurbulenceSetup:
        """Rows ``index``."""
        return take(self, index)

    @staticmethod
    def concat(parts: list[TurbulenceSetup]) -> TurbulenceSetup:
        """One batch over the episodes of ``parts``."""
        return concat(parts)


def turbulence_setup(cfg: TurbulenceConfig, speeds: list[Array], dt: float) -> TurbulenceSetup:
    """The filter coefficients for agents of airspeeds ``speeds`` (m/s, ``(B,)`` each).

    Frozen field: a gust of spatial scale ``L`` passes an aircraft at airspeed ``V`` in
    ``L / V`` s, so its filters have time constants ``L_u / V`` and ``L_v / V``.
    """
    sigma_u, sigma_v, lu, lv = dryden_parameters(cfg.w20, cfg.altitude)
    v = np.stack([np.asarray(s, dtype=float) for s in speeds], axis=1)
    au = np.exp(-v * dt / lu)
    f11, f12, f21, f22, l11, l21, l22 = _lateral(lv / v, dt)
    return TurbulenceSetup(
        su=np.full(v.shape, sigma_u),
        au=au,
        bu=sigma_u * np.sqrt(1.0 - au * au),
        sv=np.full(v.shape, sigma_v),
        f11=f11,
        f12=f12,
        f21=f21,
        f22=f22,
        l11=l11,
        l21=l21,
        l22=l22,
    )


# ---- turbulence -------------------------------------------------------------------------------
class TurbulenceState:
    """The Dryden filter states of every agent, ``(B, A)``: ``u`` (m/s), ``z1``, ``z2`` (-)."""

    def __init__(self, turb: TurbulenceSetup, key: NDArray[np.uint64]) -> None:
        n, a = turb.su.shape
        step = np.zeros(n, dtype=np.int64)
        self.u = np.empty((n, a))
        self.z1 = np.empty((n, a))
        self.z2 = np.empty((n, a))
        for j in range(a):
            b = TURBULENCE_STREAMS + 16 * j
            self.u[:, j] = turb.su[:, j] * normal(key, step, b + 6, b + 7)
            self.z1[:, j] = normal(key, step, b + 8, b + 9)
            self.z2[:, j] = normal(key, step, b + 10, b + 11)

    def put(self, rows: NDArray[np.intp], fresh: TurbulenceState) -> None:
        """Restart rows ``rows`` from ``fresh``."""
        for name in ("u", "z1", "z2"):
            getattr(self, name)[rows] = getattr(fresh, name)

    def take(self, rows: NDArray[np.intp]) -> TurbulenceState:
        """Rows ``rows`` only."""
        out = TurbulenceState.__new__(TurbulenceState)
        for name in ("u", "z1", "z2"):
            setattr(out, name, getattr(self, name)[rows])
        return out

    def lateral(self, turb: TurbulenceSetup, j: int) -> Array:
        """Agent ``j``'s lateral gust ``v`` (m/s)."""
        return turb.sv[:, j] * (0.5 * self.z1[:, j] + _H3 * self.z2[:, j])

    def gust(self, turb: TurbulenceSetup, j: int, cos: Array, sin: Array) -> tuple[Array, Array]:
        """Agent ``j``'s gust in the world frame (m/s): ``u`` along its heading, ``v`` left."""
        u = self.u[:, j]
        v = self.lateral(turb, j)
        return u * cos - v * sin, u * sin + v * cos

    def advance(
        self, turb: TurbulenceSetup, key: NDArray[np.uint64], steps: NDArray[np.int64]
    ) -> None:
        """One step of every filter, driven by the normals of ``steps``."""
        for j in range(turb.su.shape[1]):
            b = TURBULENCE_STREAMS + 16 * j
            nu, n1 = normal_pair(key, steps, b, b + 1)
            n2 = normal(key, steps, b + 2, b + 3)
            z1, z2 = self.z1[:, j].copy(), self.z2[:, j].copy()
            self.u[:, j] = turb.au[:, j] * self.u[:, j] + turb.bu[:, j] * nu
            self.z1[:, j] = turb.f11[:, j] * z1 + turb.f12[:, j] * z2 + turb.l11[:, j] * n1
            self.z2[:, j] = (
                turb.f21[:, j] * z1
                + turb.f22[:, j] * z2
                + (turb.l21[:, j] * n1 + turb.l22[:, j] * n2)
            )


@nb.njit(inline="always", error_model="numpy")
def gust_init(s, i, key, base, G, C):  # type: ignore[no-untyped-def]
    """:class:`TurbulenceState`'s start for one row: ``G = (U, Z1, Z2, GX, GY)``, ``C`` columns.

    ``C = (SU, AU, BU, SV, F11, F12, F21, F22, L11, L21, L22)``.
    """
    s[G[0] + i] = s[C[0] + i] * normal_row(key, 0, base + 6, base + 7)
    s[G[1] + i] = normal_row(key, 0, base + 8, base + 9)
    s[G[2] + i] = normal_row(key, 0, base + 10, base + 11)


@nb.njit(inline="always", error_model="numpy")
def gust_world(s, i, G, C, c, sn):  # type: ignore[no-untyped-def]
    """:meth:`TurbulenceState.gust` for one row, written to ``G[3]``, ``G[4]``."""
    u = s[G[0] + i]
    v = s[C[3] + i] * (0.5 * s[G[1] + i] + _H3 * s[G[2] + i])
    s[G[3] + i] = u * c - v * sn
    s[G[4] + i] = u * sn + v * c


@nb.njit(inline="always", error_model="numpy")
def gust_advance(s, i, key, k, base, G, C):  # type: ignore[no-untyped-def]
    """:meth:`TurbulenceState.advance` for one row and one agent."""
    nu, n1 = normal_pair_row(key, k, base, base + 1)
    n2 = normal_row(key, k, base + 2, base + 3)
    z1 = s[G[1] + i]
    z2 = s[G[2] + i]
    s[G[0] + i] = s[C[1] + i] * s[G[0] + i] + s[C[2] + i] * nu
    s[G[1] + i] = s[C[4] + i] * z1 + s[C[5] + i] * z2 + s[C[8] + i] * n1
    s[G[2] + i] = s[C[6] + i] * z1 + s[C[7] + i] * z2 + (s[C[9] + i] * n1 + s[C[10] + i] * n2)


@nb.njit(inline="always", error_model="numpy")
def move_gust(s, rows, dt, swept, heading, A, G, W, ang, start, GU):  # type: ignore[no-untyped-def]
    """``aacas.components.rows.move`` with the agent's gust ``GU = (GX, GY)`` added."""
    x, y, h, c, sn, v = A[:6]
    if swept:
        for i in range(rows):
            s[start[0] + i] = s[x + i]
            s[start[1] + i] = s[y + i]
    for i in range(rows):
        head = s[h + i]
        if heading:
            u = clip(wrap_near(s[ang + i] - head) * s[G[0] + i], s[G[1] + i])
        else:
            u = clip(s[ang + i], s[G[1] + i])
        speed = s[v + i]
        if W[8]:
            s[x + i] = s[x + i] + (speed * s[c + i] + (s[W[4] + i] + s[GU[0] + i])) * dt
            s[y + i] = s[y + i] + (speed * s[sn + i] + (s[W[5] + i] + s[GU[1] + i])) * dt
        else:
            s[x + i] = s[x + i] + (speed * s[c + i] + s[GU[0] + i]) * dt
            s[y + i] = s[y + i] + (speed * s[sn + i] + s[GU[1] + i]) * dt
        s[h + i] = wrap_near(head + u * dt)


__all__ = [
    "FT",
    "MAX_ALTITUDE",
    "MIN_ALTITUDE",
    "TURBULENCE_STREAMS",
    "TurbulenceConfig",
    "TurbulenceSetup",
    "TurbulenceState",
    "dryden_parameters",
    "gust_advance",
    "gust_init",
    "gust_world",
    "move_gust",
    "turbulence_setup",
]
