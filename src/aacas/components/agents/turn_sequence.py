"""Scripted pursuers that steer by turn rate: a sequence of rates, or bang-bang turns.

Both kinds are the counterexamples of a falsification search (:mod:`aacas.studies.falsify`):
they ignore the evader and fly a fixed turn-rate history from their start pose.

- ``turn_sequence``: piecewise-constant turn rates ``rates[k]`` (rad/s), each held for
  ``segment`` seconds; the last is held after the list ends. Rate ``k`` applies while
  ``floor(t / segment) = k``, ``t`` the episode's clock at the start of the step.
- ``bang_bang``: a full turn ``sign * u_max`` that changes direction at each of the
  ``switches`` times (s): the rate at time ``t`` is ``sign * u_max * (-1)^n``, ``n`` the
  number of switch times ``<= t``.

The engine clips every rate to the pursuer's ``u_max``. Each list entry is a scenario
field of its own (``pursuers[0].rates[3]``, ``pursuers[0].switches[1]``) that a sweep
may set per episode; the list's length is fixed per batch (the compiled engine builds
its kernel for it).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Annotated, Any

import numba as nb
import numpy as np
from numpy.typing import NDArray
from pydantic import Field, model_validator

from aacas.components.base import (
    MAX_LENGTH,
    MAX_RATE,
    CompiledRule,
    Memory,
    Params,
    Positive,
    Pursuer,
    PursuerConfig,
    PursuerView,
    Rate,
    register,
)
from aacas.core.errors import ConfigError
from aacas.core.kinematics import Array
from aacas.core.units import MAX_ENTRIES

#: A signed turn rate (rad/s).
TurnRate = Annotated[float, Field(ge=-MAX_RATE, le=MAX_RATE)]
#: A time of the episode (s).
Time = Annotated[float, Field(ge=0.0, le=MAX_LENGTH)]


class TurnSequenceConfig(PursuerConfig):
    """A pursuer flying piecewise-constant turn rates."""

    kind: str = Field("turn_sequence", description="which component steers this agent")
    u_max: Rate = Field(
        2.0 * math.pi,
        description="turn-rate bound (rad/s), the rates are clipped to it; the default is "
        "the bound of a gain-2 heading law",
    )
    rates: list[TurnRate] = Field(
        default_factory=lambda: [0.0],
        min_length=1,
        max_length=MAX_ENTRIES,
        description="turn rate of each segment, clipped to u_max (rad/s)",
    )
    segment: Positive = Field(1.0, description="how long each rate is held (s)")


class BangBangConfig(PursuerConfig):
    """A pursuer turning at its full rate, changing direction at given times."""

    kind: str = Field("bang_bang", description="which component steers this agent")
    u_max: Rate = Field(1.0, description="turn-rate bound (rad/s), the rate it turns at")
    sign: float = Field(
        1.0, ge=-1.0, le=1.0, description="first turn: >= 0 left (+u_max), < 0 right (-)"
    )
    switches: list[Time] = Field(
        default_factory=list,
        max_length=MAX_ENTRIES,
        description="times the turn changes direction, increasing (s)",
    )

    @model_validator(mode="after")
    def _increasing(self) -> BangBangConfig:
        if any(b <= a for a, b in zip(self.switches, self.switches[1:], strict=False)):
            raise ValueError(f"switches must increase, got {self.switches}")
        return self


def _entries(columns: Mapping[str, NDArray[Any]], name: str) -> list[NDArray[np.float64]]:
    """A list field's per-episode columns ``name[0]``, ``name[1]``, ... in order."""
    out: list[NDArray[np.float64]] = []
    while f"{name}[{len(out)}]" in columns:
        out.append(np.asarray(columns[f"{name}[{len(out)}]"], dtype=np.float64))
    return out


# ---- turn_sequence ---------------------------------------------------------------------------
@nb.njit(inline="always", error_model="numpy")
def _sequence_row(s, ints, i, W, A, P, M, E):  # type: ignore[no-untyped-def]
    """Turn rate (rad/s): ``P = (segment, rate0, rate1, ...)``, rate ``floor(t / segment)``."""
    k = math.floor(s[W[0] + i] / s[P[0] + i])
    u = s[P[1] + i]
    for j in range(2, len(P)):
        u = s[P[j] + i] if k >= j - 1 else u
    return u, 0.0, 0.0


@register
class TurnSequence(Pursuer):
    """Flies piecewise-constant turn rates, each held for a segment (a scripted pursuer)."""

    kind = "turn_sequence"
    Config = TurnSequenceConfig
    steers = "turn_rate"
    compiled = CompiledRule(row=_sequence_row, params=("segment", "rate0"))

    def prepare(self, columns: Mapping[str, NDArray[Any]]) -> dict[str, Array]:
        """``segment`` and ``rate0``, ``rate1``, ...: one ``(B,)`` array per entry."""
        rates = _entries(columns, "rates")
        out = {"segment": np.asarray(columns["segment"], dtype=float)}
        out |= {f"rate{k}": r for k, r in enumerate(rates)}
        return out

    def compiled_params(self, params: Params) -> tuple[str, ...]:
        """``segment``, then one rate per entry: the kernel is built for their number."""
        return ("segment", *(f"rate{k}" for k in range(_count(params, "rate"))))

    def command(self, view: PursuerView, params: Params, memory: Memory) -> tuple[Array, Memory]:
        """Turn rate (rad/s): the rate of the segment the clock is in (the last after)."""
        k = np.floor(view.t / params["segment"])
        u = params["rate0"]
        for j in range(1, _count(params, "rate")):
            u = np.where(k >= j, params[f"rate{j}"], u)
        return np.array(u, dtype=float, copy=True), memory


# ---- bang_bang -------------------------------------------------------------------------------
@nb.njit(inline="always", error_model="numpy")
def _bang_row(s, ints, i, W, A, P, M, E):  # type: ignore[no-untyped-def]
    """Turn rate (rad/s): ``P = (rate, switch0, switch1, ...)``; flips at each switch passed."""
    t = s[W[0] + i]
    u = s[P[0] + i]
    for j in range(1, len(P)):
        u = -u if t >= s[P[j] + i] else u
    return u, 0.0, 0.0


@register
class BangBang(Pursuer):
    """Turns at its full rate, changing direction at given switch times (a scripted pursuer)."""

    kind = "bang_bang"
    Config = BangBangConfig
    steers = "turn_rate"
    compiled = CompiledRule(row=_bang_row, params=("rate",))

    def prepare(self, columns: Mapping[str, NDArray[Any]]) -> dict[str, Array]:
        """``rate = sign * u_max`` (``sign >= 0``: +1) and ``switch0``, ``switch1``, ...

        Raises:
            ConfigError: an unbounded ``u_max`` in some episode.
        """
        u_max = np.asarray(columns["u_max"], dtype=float)
        if not np.all(np.isfinite(u_max)):
            raise ConfigError("u_max: a bang_bang pursuer needs a finite turn-rate bound")
        sign = np.where(np.asarray(columns["sign"], dtype=float) >= 0.0, 1.0, -1.0)
        out = {"rate": sign * u_max}
        out |= {f"switch{k}": v for k, v in enumerate(_entries(columns, "switches"))}
        return out

    def compiled_params(self, params: Params) -> tuple[str, ...]:
        """``rate``, then one switch time per entry."""
        return ("rate", *(f"switch{k}" for k in range(_count(params, "switch"))))

    def command(self, view: PursuerView, params: Params, memory: Memory) -> tuple[Array, Memory]:
        """Turn rate (rad/s): ``rate``, its sign flipped at every switch time passed."""
        u = np.array(params["rate"], dtype=float, copy=True)
        for j in range(_count(params, "switch")):
            u = np.where(view.t >= params[f"switch{j}"], -u, u)
        return u, memory


def _count(params: Params, stem: str) -> int:
    n = 0
    while f"{stem}{n}" in params:
        n += 1
    return n


__all__ = ["BangBang", "BangBangConfig", "MAX_ENTRIES", "TurnSequence", "TurnSequenceConfig"]
