"""Keyed randomness: counter-based uniform and normal numbers per (seed, episode, step, stream).

SplitMix64 in integer arithmetic, the same bits in numpy and in compiled rules, so an
episode gives the same bytes whatever the batch it runs in.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from aacas.core.kinematics import Array

_M1 = np.uint64(0x9E3779B97F4A7C15)
_M2 = np.uint64(0xBF58476D1CE4E5B9)
_M3 = np.uint64(0x94D049BB133111EB)
_STEP = np.uint64(0xD1B54A32D192ED03)
_STREAM = np.uint64(0x8CB92BA72F3D8DD7)


def _mix(z: NDArray[np.uint64]) -> NDArray[np.uint64]:
    """SplitMix64's finaliser (wrapping uint64 arithmetic)."""
    z = (z ^ (z >> np.uint64(30))) * _M2
    z = (z ^ (z >> np.uint64(27))) * _M3
    return z ^ (z >> np.uint64(31))


def episode_keys(
    seed: int | NDArray[np.integer[Any]], episodes: NDArray[np.integer[Any]]
) -> NDArray[np.uint64]:
    """Per-episode random keys from seeds and episode indices (SplitMix64 of both)."""
    with np.errstate(over="ignore"):
        e = np.asarray(episodes).astype(np.uint64)
        s = np.asarray(seed).astype(np.uint64)
        return np.asarray(_mix(_mix(e * _M1 + s) + _M1), dtype=np.uint64)


def uniform(
    key: NDArray[np.uint64], step: NDArray[np.integer[Any]], stream: int
) -> NDArray[np.float64]:
    """Counter-based uniform numbers in [0, 1): one per episode for (step, stream).

    A pure function of its arguments, in integer arithmetic, so that every engine
    draws the same bits for an episode whatever the batch it runs in.
    """
    with np.errstate(over="ignore"):
        z = key + np.asarray(step).astype(np.uint64) * _STEP + np.uint64(stream) * _STREAM
        return (_mix(z) >> np.uint64(11)).astype(np.float64) * (1.0 / 9007199254740992.0)


def uniform_scalar(key: int, step: int, stream: int) -> float:
    """:func:`uniform` for one episode, in numba-compilable form (wrapping uint64 arithmetic).

    Compiled rules call ``numba.njit(uniform_scalar)`` with the row's key and step
    (``ints[W[7] + i]``, ``ints[W[6] + i]``) and get the bits the numpy rule gets.
    """
    z = np.uint64(key) + np.uint64(step) * _STEP + np.uint64(stream) * _STREAM
    z = (z ^ (z >> np.uint64(30))) * _M2
    z = (z ^ (z >> np.uint64(27))) * _M3
    z = z ^ (z >> np.uint64(31))
    return float(z >> np.uint64(11)) * (1.0 / 9007199254740992.0)


@dataclass(frozen=True)
class Randoms:
    """A rule's random numbers this step: ``(B,)`` per call, streams kept apart per agent."""

    key: NDArray[np.uint64]
    step: NDArray[np.int64]
    base: int

    def uniform(self, stream: int = 0) -> Array:
        """Uniform numbers in [0, 1), one per episode; ``stream`` < 64 picks independent ones."""
        return uniform(self.key, self.step, self.base * 64 + stream)

    def normal(self, stream: int = 0) -> Array:
        """Standard normal numbers, one per episode (Box-Muller on streams 2s and 2s + 1)."""
        u1 = 1.0 - self.uniform(2 * stream)  # (0, 1]
        u2 = self.uniform(2 * stream + 1)
        return np.sqrt(-2.0 * np.log(u1)) * np.cos(2.0 * math.pi * u2)


__all__ = ["Randoms", "episode_keys", "uniform", "uniform_scalar"]
