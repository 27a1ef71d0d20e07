"""Imperfect sensing of the other agents by the evader, and Dryden turbulence.

Both are absent by default; absent, no engine does any of this work and every result is
what it was without them, bit for bit (``docs/sensing.md``).

**Sensing** (``[scenario.evader.sensor]``, :class:`SensorConfig`): every
``period = round(1 / (rate dt))`` steps the sensor takes a frame. A frame measures each
obstacle's true state ``latency`` steps old (a ring buffer of past true states); it detects
the obstacle with probability ``p_detect`` if its distance from the evader at that time is
at most ``range``, and then measures its position with independent ``N(0, sigma^2)`` noise
per axis. A tracker turns measurements into the estimate the evader's rule sees (position,
velocity, speed); between frames and on missed detections the estimate coasts at constant
velocity. Before its first detection an obstacle is reported at ``(FAR, FAR)`` with zero
velocity and speed, so far away that no rule reacts to it.

**Turbulence** (``[scenario.turbulence] kind = "dryden"``, :class:`TurbulenceConfig`):
MIL-F-8785C Dryden gusts for each aircraft, a longitudinal component ``u`` along its heading
(first-order filter) and a lateral ``v`` to its left (second-order), added to its ground
velocity in the Euler step as the constant wind is. The filters are discretised exactly
(stationary from the start of an episode: the states start from their stationary law).

Random numbers come only from the counter-based streams of :mod:`aacas.components.base`, keyed
by (seed, episode, step, stream), so both engines draw the same bits and an episode's
result does not depend on the batch it runs in. Streams: the sensor's for obstacle ``k``
are ``SENSOR_STREAMS + 8 k + (0..4)``, the turbulence's for agent ``a`` (0 the evader,
``j + 1`` pursuer ``j``) ``TURBULENCE_STREAMS + 16 a + (0..11)``, apart from the components'
(``64 base + stream``, bases 0..8).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Literal

import numba as nb
import numpy as np
from numpy.typing import NDArray
from pydantic import BaseModel, Field, model_validator

from aacas.core.batching import concat, take
from aacas.core.kinematics import Array
from aacas.core.random import uniform, uniform_scalar
from aacas.core.units import STRICT, NonNegative, Positive, Rate

#: The AACAS flight values of ``[scenario.evader.sensor] preset = "flight"``.
FLIGHT_SENSOR: dict[str, Any] = {
    "sigma": 0.3,
    "p_detect": 0.9,
    "range": 10.0,
    "rate": 10.0,
    "tracker": "kalman",
}


class SensorConfig(BaseModel):
    """How the evader senses the other agents (``docs/sensing.md``); absent = perfect sensing."""

    model_config = STRICT

    preset: Literal["flight"] | None = Field(
        None,
        description="'flight': the AACAS flight values (sigma 0.3 m, p_detect 0.9, range 10 m, "
        "10 Hz) for the fields not given",
    )
    sigma: NonNegative = Field(0.0, description="position noise std per axis (m)")
    range: float = Field(
        math.inf,
        gt=0,
        allow_inf_nan=True,
        description="detection range (m); inf = unlimited",
    )
    p_detect: float = Field(1.0, ge=0, le=1, description="detection probability per frame (-)")
    latency: float = Field(
        0.0, ge=0, le=10.0, description="measurement age (s), rounded to whole steps"
    )
    rate: Rate | None = Field(
        None,
        description="frames per second (Hz), a frame every round(1/(rate dt)) steps; "
        "none = every step",
    )
    tracker: Literal["none", "alpha_beta", "kalman"] = Field(
        "none",
        description="velocity estimate: 'none' = the target's reported velocity, "
        "'alpha_beta' or 'kalman' = estimated from the positions",
    )
    alpha: float = Field(0.5, gt=0, lt=2, description="alpha-beta position gain (-)")
    beta: float | None = Field(
        None,
        gt=0,
        lt=4,
        description="alpha-beta velocity gain (-); none = Benedict-Bordner alpha^2 / (2 - alpha)",
    )
    q: Positive = Field(4.0, description="Kalman white-acceleration spectral density (m^2/s^3)")
    v0: Rate = Field(10.0, description="Kalman initial velocity std (m/s)")

    @model_validator(mode="before")
    @classmethod
    def _preset(cls, data: Any) -> Any:
        if isinstance(data, Mapping) and data.get("preset") == "flight":
            return {**FLIGHT_SENSOR, **data}
        return data


#: Where an obstacle not yet detected is reported (m, both axes), with zero velocity.
FAR = 1.0e9
#: First random stream of the sensor (obstacle ``k``: ``+ 8 k``).
SENSOR_STREAMS = 1024
#: First random stream of the turbulence (agent ``a``: ``+ 16 a``).
TURBULENCE_STREAMS = 2048
#: Feet per metre (the Dryden low-altitude formulas take feet).
FT = 1.0 / 0.3048
#: The lowest and highest altitudes of the low-altitude formulas (m): 10 ft and 1,000 ft.
MIN_ALTITUDE = 10.0 * 0.3048
MAX_ALTITUDE = 1000.0 * 0.3048
TRACKERS = ("none", "alpha_beta", "kalman")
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


# ---- batches -------------------------------------------------------------------------------
@dataclass(frozen=True)
class SensorSetup:
    """The evader's sensor for a batch: ``(B,)`` arrays, and what is static.

    Attributes:
        sigma: position noise std per axis (m).
        range: detection range (m), ``inf`` for unlimited.
        p_detect: detection probability per frame (-).
        period: steps between frames (>= 1).
        alpha: alpha-beta position gain (-).
        beta: alpha-beta velocity gain (-).
        q: Kalman white-acceleration spectral density (m^2/s^3).
        v0: Kalman initial velocity std (m/s).
        latency: measurement age (steps), static.
        tracker: ``"none"``, ``"alpha_beta"`` or ``"kalman"``, static.
    """

    sigma: Array
    range: Array
    p_detect: Array
    period: NDArray[np.int64]
    alpha: Array
    beta: Array
    q: Array
    v0: Array
    latency: int
    tracker: str

    @property
    def static(self) -> tuple[int, str]:
        """What changes the code path: latency (steps) and the tracker."""
        return self.latency, self.tracker

    def take(self, index: NDArray[np.intp]) -> SensorSetup:
        """Rows ``index``."""
        return take(self, index)

    @staticmethod
    def concat(parts: list[SensorSetup]) -> SensorSetup:
        """One sensor over the episodes of ``parts`` (their static values agree)."""
        return concat(parts)


def sensor_setup(cfg: SensorConfig, dt: float, n: int) -> SensorSetup:
    """The batch arrays of a sensor config (``n`` episodes, step ``dt`` s)."""
    period = 1 if cfg.rate is None else max(1, round(1.0 / (cfg.rate * dt)))
    beta = cfg.alpha**2 / (2.0 - cfg.alpha) if cfg.beta is None else cfg.beta

    def full(v: float) -> Array:
        return np.full(n, float(v))

    return SensorSetup(
        sigma=full(cfg.sigma),
        range=full(cfg.range),
        p_detect=full(cfg.p_detect),
        period=np.full(n, period, dtype=np.int64),
        alpha=full(cfg.alpha),
        beta=full(beta),
        q=full(cfg.q),
        v0=full(cfg.v0),
        latency=round(cfg.latency / dt),
        tracker=cfg.tracker,
    )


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


# ---- random numbers --------------------------------------------------------------------------
def normal(key: NDArray[np.uint64], step: NDArray[np.integer[Any]], s1: int, s2: int) -> Array:
    """Standard normal numbers from streams ``s1``, ``s2`` (Box-Muller, as ``Randoms.normal``)."""
    u1 = 1.0 - uniform(key, step, s1)
    u2 = uniform(key, step, s2)
    return np.sqrt(-2.0 * np.log(u1)) * np.cos(2.0 * math.pi * u2)


def normal_pair(
    key: NDArray[np.uint64], step: NDArray[np.integer[Any]], s1: int, s2: int
) -> tuple[Array, Array]:
    """Two independent standard normals from streams ``s1``, ``s2`` (both Box-Muller outputs)."""
    r = np.sqrt(-2.0 * np.log(1.0 - uniform(key, step, s1)))
    a = 2.0 * math.pi * uniform(key, step, s2)
    return r * np.cos(a), r * np.sin(a)


_uniform_nb = nb.njit(inline="always")(uniform_scalar)


@nb.njit(inline="always", error_model="numpy")
def normal_row(key, step, s1, s2):  # type: ignore[no-untyped-def]
    """:func:`normal` for one episode (compiled)."""
    u1 = 1.0 - _uniform_nb(key, step, s1)
    u2 = _uniform_nb(key, step, s2)
    return math.sqrt(-2.0 * math.log(u1)) * math.cos(2.0 * math.pi * u2)


@nb.njit(inline="always", error_model="numpy")
def normal_pair_row(key, step, s1, s2):  # type: ignore[no-untyped-def]
    """:func:`normal_pair` for one episode (compiled)."""
    r = math.sqrt(-2.0 * math.log(1.0 - _uniform_nb(key, step, s1)))
    a = 2.0 * math.pi * _uniform_nb(key, step, s2)
    return r * math.cos(a), r * math.sin(a)


# ---- the sensor, numpy -----------------------------------------------------------------------
class SensorState:
    """The evader's estimate of each obstacle, ``(B, K)``, and the ring buffer of truths.

    Attributes: ``x``, ``y`` (m), ``vx``, ``vy``, ``speed`` (m/s): the estimate;
    ``track`` 1 once detected; ``p11``, ``p12``, ``p22``: the Kalman covariance (per axis,
    the same for both); ``buffer`` ``(L + 1, 6, B, K)``: true x, y, vx, vy, speed and
    distance of the last ``L + 1`` steps (``latency`` > 0 only).
    """

    def __init__(self, n: int, k: int, latency: int) -> None:
        self.x = np.full((n, k), FAR)
        self.y = np.full((n, k), FAR)
        self.vx = np.zeros((n, k))
        self.vy = np.zeros((n, k))
        self.speed = np.zeros((n, k))
        self.track = np.zeros((n, k))
        self.p11 = np.zeros((n, k))
        self.p12 = np.zeros((n, k))
        self.p22 = np.zeros((n, k))
        self.buffer = np.zeros((latency + 1, 6, n, k)) if latency else None

    def _arrays(self) -> list[str]:
        return ["x", "y", "vx", "vy", "speed", "track", "p11", "p12", "p22"]

    def put(self, rows: NDArray[np.intp], fresh: SensorState) -> None:
        """Restart rows ``rows`` from ``fresh`` (a state of ``len(rows)`` episodes)."""
        for name in self._arrays():
            getattr(self, name)[rows] = getattr(fresh, name)
        if self.buffer is not None:
            self.buffer[:, :, rows] = 0.0

    def take(self, rows: NDArray[np.intp]) -> SensorState:
        """Rows ``rows`` only."""
        out = SensorState.__new__(SensorState)
        for name in self._arrays():
            setattr(out, name, getattr(self, name)[rows])
        out.buffer = None if self.buffer is None else self.buffer[:, :, rows]
        return out

    def observe(
        self,
        sensor: SensorSetup,
        key: NDArray[np.uint64],
        steps: NDArray[np.int64],
        dt: float,
        truth: tuple[Array, Array, Array, Array, Array, Array],
    ) -> tuple[Array, Array, Array, Array, Array]:
        """Advance the estimate to this step and return it.

        Args:
            sensor: the batch's sensor.
            key: per-episode random keys.
            steps: each episode's step (the frame test and the random counter).
            dt: step (s).
            truth: true x, y (m), ground vx, vy, speed (m/s), distance from the evader (m),
                ``(B, K)`` each, at this step.

        Returns:
            The estimated x, y (m), vx, vy, speed (m/s), ``(B, K)``.
        """
        lat = sensor.latency
        if self.buffer is not None:
            slot = steps % (lat + 1)
            rows = np.arange(len(steps))
            for c, arr in enumerate(truth):
                self.buffer[slot, c, rows] = arr
            past = (steps - lat) % (lat + 1)
            truth = tuple(self.buffer[past, c, rows] for c in range(6))
        tx, ty, tvx, tvy, tsp, td = truth
        per = sensor.period
        frame = (steps % per == 0) & (steps >= lat)
        tf = np.asarray(per * dt, dtype=float)[:, None]
        sig = sensor.sigma[:, None]
        track = self.track != 0.0
        with np.errstate(invalid="ignore", divide="ignore"):  # 0/0 in rows not tracked
            return self._observe(sensor, key, steps, dt, truth, track, frame, tf, sig)

    def _observe(
        self,
        sensor: SensorSetup,
        key: NDArray[np.uint64],
        steps: NDArray[np.int64],
        dt: float,
        truth: tuple[Array, ...],
        track: NDArray[np.bool_],
        frame: NDArray[np.bool_],
        tf: Array,
        sig: Array,
    ) -> tuple[Array, Array, Array, Array, Array]:
        tx, ty, tvx, tvy, tsp, td = truth
        # Constant-velocity prediction to this step (tracked obstacles only).
        self.x = np.where(track, self.x + self.vx * dt, self.x)
        self.y = np.where(track, self.y + self.vy * dt, self.y)
        for k in range(tx.shape[1]):
            base = SENSOR_STREAMS + 8 * k
            u = uniform(key, steps, base)
            det = frame & (u < sensor.p_detect) & (td[:, k] <= sensor.range)
            if not det.any() and sensor.tracker != "kalman":
                continue
            zx = tx[:, k] + sensor.sigma * normal(key, steps, base + 1, base + 2)
            zy = ty[:, k] + sensor.sigma * normal(key, steps, base + 3, base + 4)
            trk = track[:, k]
            first = det & ~trk
            if sensor.tracker == "none":
                set_ = det
                self.vx[:, k] = np.where(set_, tvx[:, k], self.vx[:, k])
                self.vy[:, k] = np.where(set_, tvy[:, k], self.vy[:, k])
                self.speed[:, k] = np.where(set_, tsp[:, k], self.speed[:, k])
                self.x[:, k] = np.where(set_, zx, self.x[:, k])
                self.y[:, k] = np.where(set_, zy, self.y[:, k])
                self.track[:, k] = np.where(set_, 1.0, self.track[:, k])
                continue
            upd = det & trk
            rx = zx - self.x[:, k]
            ry = zy - self.y[:, k]
            t = tf[:, 0]
            if sensor.tracker == "alpha_beta":
                a = sensor.alpha
                g = sensor.beta / t
                nx = self.x[:, k] + a * rx
                ny = self.y[:, k] + a * ry
                nvx = self.vx[:, k] + g * rx
                nvy = self.vy[:, k] + g * ry
            else:
                p11, p12, p22 = self.p11[:, k], self.p12[:, k], self.p22[:, k]
                pred = frame & trk
                q = sensor.q
                p11 = np.where(pred, p11 + t * (2.0 * p12 + t * p22) + q * t * t * t / 3.0, p11)
                p12 = np.where(pred, p12 + t * p22 + q * t * t / 2.0, p12)
                p22 = np.where(pred, p22 + q * t, p22)
                s = p11 + sig[:, 0] * sig[:, 0]
                k1 = p11 / s
                k2 = p12 / s
                nx = self.x[:, k] + k1 * rx
                ny = self.y[:, k] + k1 * ry
                nvx = self.vx[:, k] + k2 * rx
                nvy = self.vy[:, k] + k2 * ry
                r0 = sig[:, 0] * sig[:, 0]
                v0 = sensor.v0 * sensor.v0
                self.p11[:, k] = np.where(first, r0, np.where(upd, (1.0 - k1) * p11, p11))
                self.p12[:, k] = np.where(first, 0.0, np.where(upd, (1.0 - k1) * p12, p12))
                self.p22[:, k] = np.where(first, v0, np.where(upd, p22 - k2 * p12, p22))
            nsp = np.sqrt(nvx * nvx + nvy * nvy)
            self.x[:, k] = np.where(first, zx, np.where(upd, nx, self.x[:, k]))
            self.y[:, k] = np.where(first, zy, np.where(upd, ny, self.y[:, k]))
            self.vx[:, k] = np.where(first, 0.0, np.where(upd, nvx, self.vx[:, k]))
            self.vy[:, k] = np.where(first, 0.0, np.where(upd, nvy, self.vy[:, k]))
            self.speed[:, k] = np.where(first, 0.0, np.where(upd, nsp, self.speed[:, k]))
            self.track[:, k] = np.where(det, 1.0, self.track[:, k])
        return self.x, self.y, self.vx, self.vy, self.speed


# ---- the sensor, compiled -----------------------------------------------------------------------
@nb.njit(inline="always", error_model="numpy")
def sense_row(s, i, key, k, frame, dt, base, tracker, S, E, tx, ty, tvx, tvy, tsp, td):  # type: ignore[no-untyped-def]
    """:meth:`SensorState.observe` for one row and one obstacle (the same operations).

    ``S = (SIGMA, RANGE, PDET, PERIOD, ALPHA, BETA, Q, V0)`` (field offsets),
    ``E = (X, Y, VX, VY, SPD, TRK, P11, P12, P22)``; ``tracker`` 0 none, 1 alpha-beta,
    2 Kalman (a constant); ``frame``: a frame with a measurement this step.
    """
    trk = s[E[5] + i] != 0.0
    if trk:
        s[E[0] + i] = s[E[0] + i] + s[E[2] + i] * dt
        s[E[1] + i] = s[E[1] + i] + s[E[3] + i] * dt
    if not frame:
        return
    t = s[S[3] + i] * dt
    if tracker == 2 and trk:
        p11 = s[E[6] + i]
        p12 = s[E[7] + i]
        p22 = s[E[8] + i]
        q = s[S[6] + i]
        s[E[6] + i] = p11 + t * (2.0 * p12 + t * p22) + q * t * t * t / 3.0
        s[E[7] + i] = p12 + t * p22 + q * t * t / 2.0
        s[E[8] + i] = p22 + q * t
    u = _uniform_nb(key, k, base)
    if not (u < s[S[2] + i] and td <= s[S[1] + i]):
        return
    sig = s[S[0] + i]
    zx = tx + sig * normal_row(key, k, base + 1, base + 2)
    zy = ty + sig * normal_row(key, k, base + 3, base + 4)
    if tracker == 0:
        s[E[2] + i] = tvx
        s[E[3] + i] = tvy
        s[E[4] + i] = tsp
        s[E[0] + i] = zx
        s[E[1] + i] = zy
        s[E[5] + i] = 1.0
        return
    if not trk:
        s[E[0] + i] = zx
        s[E[1] + i] = zy
        s[E[2] + i] = 0.0
        s[E[3] + i] = 0.0
        s[E[4] + i] = 0.0
        s[E[5] + i] = 1.0
        if tracker == 2:
            s[E[6] + i] = sig * sig
            s[E[7] + i] = 0.0
            s[E[8] + i] = s[S[7] + i] * s[S[7] + i]
        return
    rx = zx - s[E[0] + i]
    ry = zy - s[E[1] + i]
    if tracker == 1:
        a = s[S[4] + i]
        g = s[S[5] + i] / t
        nx = s[E[0] + i] + a * rx
        ny = s[E[1] + i] + a * ry
        nvx = s[E[2] + i] + g * rx
        nvy = s[E[3] + i] + g * ry
    else:
        p11 = s[E[6] + i]
        p12 = s[E[7] + i]
        p22 = s[E[8] + i]
        sq = p11 + sig * sig
        k1 = p11 / sq
        k2 = p12 / sq
        nx = s[E[0] + i] + k1 * rx
        ny = s[E[1] + i] + k1 * ry
        nvx = s[E[2] + i] + k2 * rx
        nvy = s[E[3] + i] + k2 * ry
        s[E[6] + i] = (1.0 - k1) * p11
        s[E[7] + i] = (1.0 - k1) * p12
        s[E[8] + i] = p22 - k2 * p12
    s[E[0] + i] = nx
    s[E[1] + i] = ny
    s[E[2] + i] = nvx
    s[E[3] + i] = nvy
    s[E[4] + i] = math.sqrt(nvx * nvx + nvy * nvy)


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
            u = _clip(_wrap_near(s[ang + i] - head) * s[G[0] + i], s[G[1] + i])
        else:
            u = _clip(s[ang + i], s[G[1] + i])
        speed = s[v + i]
        if W[8]:
            s[x + i] = s[x + i] + (speed * s[c + i] + (s[W[4] + i] + s[GU[0] + i])) * dt
            s[y + i] = s[y + i] + (speed * s[sn + i] + (s[W[5] + i] + s[GU[1] + i])) * dt
        else:
            s[x + i] = s[x + i] + (speed * s[c + i] + s[GU[0] + i]) * dt
            s[y + i] = s[y + i] + (speed * s[sn + i] + s[GU[1] + i]) * dt
        s[h + i] = _wrap_near(head + u * dt)


_TWO_PI = 2.0 * math.pi


@nb.njit(inline="always", error_model="numpy")
def _wrap_near(a):  # type: ignore[no-untyped-def]
    r = a + math.pi
    r = r + _TWO_PI if r < 0.0 else (r - _TWO_PI if r >= _TWO_PI else r)
    return r - math.pi


@nb.njit(inline="always", error_model="numpy")
def _clip(u, u_max):  # type: ignore[no-untyped-def]
    return -u_max if u < -u_max else (u_max if u > u_max else u)


__all__ = [
    "FAR",
    "SENSOR_STREAMS",
    "TRACKERS",
    "TURBULENCE_STREAMS",
    "SensorSetup",
    "SensorState",
    "TurbulenceConfig",
    "TurbulenceSetup",
    "TurbulenceState",
    "dryden_parameters",
    "normal",
    "sensor_setup",
    "turbulence_setup",
]
