"""The built-in sensor: noisy, range-limited, sampled position fixes and a tracker.

``[scenario.evader.sensor]`` (``kind = "noisy"``, the default kind; :class:`NoisyConfig`):
every ``period = round(1 / (rate dt))`` steps the sensor takes a frame. A frame measures
each obstacle's true state ``latency`` steps old (a ring buffer of past true states); it
detects the obstacle with probability ``p_detect`` if its distance from the evader at
that time is at most ``range``, and then measures its position with independent
``N(0, sigma^2)`` noise per axis. A tracker turns measurements into the estimate the
evader's rule sees (position, velocity, speed); between frames and on missed detections
the estimate coasts at constant velocity. Before its first detection an obstacle is
reported at ``(FAR, FAR)`` with zero velocity and speed, so far away that no rule
reacts to it.

Random numbers: obstacle ``k``'s detection draw is stream ``SENSOR_STREAMS + 8 k``, its
noise streams ``+ 1 .. + 4`` (:mod:`aacas.components.noise`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any, Literal

import numba as nb
import numpy as np
from numpy.typing import NDArray
from pydantic import Field, model_validator

from aacas.components.base import register
from aacas.components.noise import normal, normal_row, uniform_row
from aacas.components.sensors.base import (
    FAR,
    SENSOR_STREAMS,
    STREAMS_PER_OBSTACLE,
    Estimate,
    Sensor,
    SensorConfig,
    SensorContext,
    SensorRule,
    Truth,
)
from aacas.core.kinematics import Array
from aacas.core.random import uniform
from aacas.core.units import NonNegative, Positive, Rate

#: The AACAS flight values of ``[scenario.evader.sensor] preset = "flight"``.
FLIGHT_SENSOR: dict[str, Any] = {
    "sigma": 0.3,
    "p_detect": 0.9,
    "range": 10.0,
    "rate": 10.0,
    "tracker": "kalman",
}
TRACKERS = ("none", "alpha_beta", "kalman")
#: The parameters, in the order of the compiled rule's ``P``.
PARAMS = ("sigma", "range", "p_detect", "period", "alpha", "beta", "q", "v0")
#: The estimate and tracker state of one obstacle, in the order of the compiled ``M``.
ESTIMATE = ("x", "y", "vx", "vy", "speed", "track", "p11", "p12", "p22")


class NoisyConfig(SensorConfig):
    """How the evader senses the other agents (``docs/sensing.md``); absent = perfect sensing."""

    kind: str = Field("noisy", description="which sensor")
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


class Noisy(Sensor):
    """Noisy, range-limited position fixes at a frame rate, with latency and a tracker."""

    kind = "noisy"
    Config = NoisyConfig

    def static_fields(self, config: SensorConfig) -> frozenset[str]:
        """The kind, the preset, the tracker and the latency (the ring buffer's length)."""
        return frozenset({"kind", "preset", "tracker", "latency"})

    def setup(
        self, config: SensorConfig, columns: Mapping[str, Array], context: SensorContext
    ) -> tuple[dict[str, Array], dict[str, Any]]:
        """Per-episode noise, range, detection, frame period and tracker gains."""
        assert isinstance(config, NoisyConfig)
        rate = columns["rate"]
        with np.errstate(divide="ignore", invalid="ignore"):
            period = np.where(
                np.isnan(rate), 1.0, np.maximum(1.0, np.round(1.0 / (rate * context.dt)))
            )
        alpha = columns["alpha"]
        beta = np.where(np.isnan(columns["beta"]), alpha**2 / (2.0 - alpha), columns["beta"])
        params = {
            "sigma": columns["sigma"],
            "range": columns["range"],
            "p_detect": columns["p_detect"],
            "period": period,
            "alpha": alpha,
            "beta": beta,
            "q": columns["q"],
            "v0": columns["v0"],
        }
        static = {"latency": round(config.latency / context.dt), "tracker": config.tracker}
        return params, static

    def memory(self, static: Mapping[str, Any], n: int, k: int) -> dict[str, NDArray[Any]]:
        """The estimate (at FAR, still), the tracker's state and the ring buffer of truths.

        ``buffer`` ``(n, L + 1, 6, k)``: true x, y, vx, vy, speed and distance of the last
        ``L + 1`` steps (``L`` the latency in steps).
        """
        out = {name: np.zeros((n, k)) for name in ESTIMATE}
        out["x"][:] = FAR
        out["y"][:] = FAR
        out["buffer"] = np.zeros((n, int(static["latency"]) + 1, 6, k))
        return out

    def observe(
        self,
        truth: Truth,
        params: Mapping[str, Array],
        static: Mapping[str, Any],
        memory: dict[str, NDArray[Any]],
    ) -> Estimate:
        """Advance the estimate to this step and return it."""
        lat = int(static["latency"])
        steps = truth.steps
        values = (truth.x, truth.y, truth.vx, truth.vy, truth.speed, truth.distance)
        if lat:
            buf = memory["buffer"]
            rows = np.arange(len(steps))
            slot = steps % (lat + 1)
            for c, arr in enumerate(values):
                buf[rows, slot, c] = arr
            past = (steps - lat) % (lat + 1)
            values = tuple(buf[rows, past, c] for c in range(6))
        per = params["period"].astype(np.int64)
        frame = (steps % per == 0) & (steps >= lat)
        with np.errstate(invalid="ignore", divide="ignore"):  # 0/0 in rows not tracked
            return _observe(params, str(static["tracker"]), truth, values, memory, frame, per)


def _observe(
    p: Mapping[str, Array],
    tracker: str,
    truth: Truth,
    values: tuple[Array, ...],
    m: dict[str, NDArray[Any]],
    frame: NDArray[np.bool_],
    per: NDArray[np.int64],
) -> Estimate:
    tx, ty, tvx, tvy, tsp, td = values
    key, steps, dt = truth.key, truth.steps, truth.dt
    t = per * dt
    track = m["track"] != 0.0
    # Constant-velocity prediction to this step (tracked obstacles only).
    m["x"] = np.where(track, m["x"] + m["vx"] * dt, m["x"])
    m["y"] = np.where(track, m["y"] + m["vy"] * dt, m["y"])
    sigma = p["sigma"]
    for k in range(tx.shape[1]):
        base = SENSOR_STREAMS + STREAMS_PER_OBSTACLE * k
        u = uniform(key, steps, base)
        det = frame & (u < p["p_detect"]) & (td[:, k] <= p["range"])
        if not det.any() and tracker != "kalman":
            continue
        zx = tx[:, k] + sigma * normal(key, steps, base + 1, base + 2)
        zy = ty[:, k] + sigma * normal(key, steps, base + 3, base + 4)
        trk = track[:, k]
        first = det & ~trk
        x, y, vx, vy, speed = m["x"], m["y"], m["vx"], m["vy"], m["speed"]
        if tracker == "none":
            vx[:, k] = np.where(det, tvx[:, k], vx[:, k])
            vy[:, k] = np.where(det, tvy[:, k], vy[:, k])
            speed[:, k] = np.where(det, tsp[:, k], speed[:, k])
            x[:, k] = np.where(det, zx, x[:, k])
            y[:, k] = np.where(det, zy, y[:, k])
            m["track"][:, k] = np.where(det, 1.0, m["track"][:, k])
            continue
        upd = det & trk
        rx = zx - x[:, k]
        ry = zy - y[:, k]
        if tracker == "alpha_beta":
            a = p["alpha"]
            g = p["beta"] / t
            nx = x[:, k] + a * rx
            ny = y[:, k] + a * ry
            nvx = vx[:, k] + g * rx
            nvy = vy[:, k] + g * ry
        else:
            p11, p12, p22 = m["p11"][:, k], m["p12"][:, k], m["p22"][:, k]
            pred = frame & trk
            q = p["q"]
            p11 = np.where(pred, p11 + t * (2.0 * p12 + t * p22) + q * t * t * t / 3.0, p11)
            p12 = np.where(pred, p12 + t * p22 + q * t * t / 2.0, p12)
            p22 = np.where(pred, p22 + q * t, p22)
            s = p11 + sigma * sigma
            k1 = p11 / s
            k2 = p12 / s
            nx = x[:, k] + k1 * rx
            ny = y[:, k] + k1 * ry
            nvx = vx[:, k] + k2 * rx
            nvy = vy[:, k] + k2 * ry
            r0 = sigma * sigma
            v0 = p["v0"] * p["v0"]
            m["p11"][:, k] = np.where(first, r0, np.where(upd, (1.0 - k1) * p11, p11))
            m["p12"][:, k] = np.where(first, 0.0, np.where(upd, (1.0 - k1) * p12, p12))
            m["p22"][:, k] = np.where(first, v0, np.where(upd, p22 - k2 * p12, p22))
        nsp = np.sqrt(nvx * nvx + nvy * nvy)
        x[:, k] = np.where(first, zx, np.where(upd, nx, x[:, k]))
        y[:, k] = np.where(first, zy, np.where(upd, ny, y[:, k]))
        vx[:, k] = np.where(first, 0.0, np.where(upd, nvx, vx[:, k]))
        vy[:, k] = np.where(first, 0.0, np.where(upd, nvy, vy[:, k]))
        speed[:, k] = np.where(first, 0.0, np.where(upd, nsp, speed[:, k]))
        m["track"][:, k] = np.where(det, 1.0, m["track"][:, k])
    return m["x"], m["y"], m["vx"], m["vy"], m["speed"]


# ---- compiled -------------------------------------------------------------------------------
# ---- the sensor, compiled -----------------------------------------------------------------------
@nb.njit(inline="always", error_model="numpy")
def sense_row(s, i, key, k, frame, dt, base, tracker, S, E, tx, ty, tvx, tvy, tsp, td):  # type: ignore[no-untyped-def]
    """:meth:`Noisy.observe` for one row and one obstacle (the same operations).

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
    u = uniform_row(key, k, base)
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


@nb.njit(inline="always", error_model="numpy")
def noisy_row(s, i, key, k, dt, stride, base, P, M, tx, ty, tvx, tvy, tsp, td, tracker, lat):  # type: ignore[no-untyped-def]
    """:class:`Noisy`'s compiled rule (:class:`aacas.components.sensors.base.SensorRule`).

    ``tracker`` (0 none, 1 alpha-beta, 2 Kalman) and ``lat`` (the latency, steps) are the
    constants; ``M``: the nine :data:`ESTIMATE` fields, then the ring
    buffer of ``6 (latency + 1)`` fields (truth ``c`` of slot ``j`` at ``M[9] + (6 j + c)
    stride``).
    """
    if lat:
        ring = M[9]
        slot = (k % (lat + 1)) * 6 * stride
        past = ((k - lat) % (lat + 1)) * 6 * stride
        s[ring + slot + i] = tx
        s[ring + stride + slot + i] = ty
        s[ring + 2 * stride + slot + i] = tvx
        s[ring + 3 * stride + slot + i] = tvy
        s[ring + 4 * stride + slot + i] = tsp
        s[ring + 5 * stride + slot + i] = td
        tx = s[ring + past + i]
        ty = s[ring + stride + past + i]
        tvx = s[ring + 2 * stride + past + i]
        tvy = s[ring + 3 * stride + past + i]
        tsp = s[ring + 4 * stride + past + i]
        td = s[ring + 5 * stride + past + i]
    per = int(s[P[3] + i])
    frame = (k % per == 0) and (k >= lat)
    E = (M[0], M[1], M[2], M[3], M[4], M[5], M[6], M[7], M[8])
    sense_row(s, i, key, k, frame, dt, base, tracker, P, E, tx, ty, tvx, tvy, tsp, td)
    return s[M[0] + i], s[M[1] + i], s[M[2] + i], s[M[3] + i], s[M[4] + i]


def _memory(static: Mapping[str, Any]) -> tuple[float, ...]:
    return (FAR, FAR, *(0.0,) * 7, *(0.0,) * (6 * (int(static["latency"]) + 1)))


def _constants(static: Mapping[str, Any]) -> tuple[int, ...]:
    return TRACKERS.index(str(static["tracker"])), int(static["latency"])


Noisy.compiled = SensorRule(noisy_row, PARAMS, _memory, _constants, estimate=(0, 1, 2, 3, 4))
register(Noisy)


__all__ = ["FLIGHT_SENSOR", "Noisy", "NoisyConfig", "TRACKERS", "noisy_row", "sense_row"]
