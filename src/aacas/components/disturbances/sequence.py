"""A scripted disturbance: a piecewise-constant velocity added to one aircraft's ground velocity.

``[scenario.turbulence] kind = "sequence"`` (:class:`SequenceConfig`): the aircraft
named by ``agent`` (``"evader"`` or ``"pursuers[j]"``) is carried by ``(dx[k], dy[k])``
(m/s) while ``floor(t / segment) = k``, ``t`` the episode's clock at the start of the step;
the last value is held after the lists end. It is added to that aircraft's ground velocity
in the Euler step, as the constant wind is (on top of any wind), and every other aircraft
is left alone. The evader (and its safety filter) sees a disturbed pursuer's ground
velocity with the disturbance in it, as it sees a pursuer's Dryden gust.

``bound`` (m/s, optional) bounds every value: ``|(dx[k], dy[k])| <= bound``, checked for
the config and for every episode of a batch. Each entry is a per-episode field
(``turbulence.dx[3]``) that a sweep or a falsification search sets; ``segment`` and
``bound`` are per-episode too, ``agent`` and the lists' length are fixed per batch.

A disturbance on a pursuer that is not ``enabled`` moves no one.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from typing import Annotated, Any

import numba as nb
import numpy as np
from numpy.typing import NDArray
from pydantic import Field, field_validator, model_validator

from aacas.components.base import register
from aacas.components.disturbances.base import (
    Disturbance,
    DisturbanceConfig,
    DisturbanceContext,
    DisturbanceRule,
    Gust,
    GustView,
)
from aacas.core.errors import ConfigError
from aacas.core.kinematics import Array
from aacas.core.units import MAX_ENTRIES, MAX_RATE, NonNegative, Positive

#: A disturbance velocity component (m/s).
Velocity = Annotated[float, Field(ge=-MAX_RATE, le=MAX_RATE)]
_AGENT = re.compile(r"evader|pursuers\[(\d+)\]")


class SequenceConfig(DisturbanceConfig):
    """A piecewise-constant disturbance velocity on one aircraft (a scripted disturbance)."""

    kind: str = Field("sequence", description="disturbance model")
    agent: str = Field("evader", description="the aircraft it moves: evader or pursuers[j]")
    segment: Positive = Field(1.0, description="how long each value is held (s)")
    dx: list[Velocity] = Field(
        default_factory=lambda: [0.0],
        min_length=1,
        max_length=MAX_ENTRIES,
        description="disturbance velocity x of each segment, the last held (m/s)",
    )
    dy: list[Velocity] = Field(
        default_factory=lambda: [0.0],
        min_length=1,
        max_length=MAX_ENTRIES,
        description="disturbance velocity y of each segment, the last held (m/s)",
    )
    bound: NonNegative | None = Field(
        None, description="largest |(dx, dy)| of a segment (m/s); none: no bound"
    )

    @field_validator("agent")
    @classmethod
    def _agent_name(cls, value: str) -> str:
        if _AGENT.fullmatch(value) is None:
            raise ValueError("expected 'evader' or 'pursuers[j]'")
        return value

    @model_validator(mode="after")
    def _lists(self) -> SequenceConfig:
        if len(self.dx) != len(self.dy):
            raise ValueError(
                f"turbulence.dy: {len(self.dy)} values, turbulence.dx has {len(self.dx)}; "
                "give one (dx, dy) pair per segment"
            )
        if self.bound is not None:
            for k, (x, y) in enumerate(zip(self.dx, self.dy, strict=True)):
                if math.hypot(x, y) > self.bound:
                    raise ValueError(_too_large(k, x, y, self.bound))
        return self


def _too_large(k: int, x: float, y: float, bound: float, where: str = "") -> str:
    return (
        f"turbulence.dx[{k}], turbulence.dy[{k}] = ({x!r}, {y!r}){where}: "
        f"|(dx, dy)| = {math.hypot(x, y):.6g} m/s exceeds turbulence.bound = {bound!r} m/s"
    )


def agent_index(agent: str) -> int:
    """The aircraft of ``agent`` as the scenario numbers it: 0 the evader, ``j + 1`` pursuer j."""
    m = _AGENT.fullmatch(agent)
    if m is None:
        raise ConfigError(f"turbulence.agent = {agent!r}: expected 'evader' or 'pursuers[j]'")
    return 0 if m.group(1) is None else int(m.group(1)) + 1


def _names(k: int) -> tuple[str, ...]:
    return ("segment", *(f"dx[{j}]" for j in range(k)), *(f"dy[{j}]" for j in range(k)))


class Sequence(Disturbance):
    """A piecewise-constant disturbance velocity on one aircraft (a scripted disturbance)."""

    kind = "sequence"
    Config = SequenceConfig

    def static_fields(self, config: DisturbanceConfig) -> frozenset[str]:
        """The kind and the aircraft it moves (the compiled kernel is built for them)."""
        return frozenset({"kind", "agent"})

    def setup(
        self,
        config: DisturbanceConfig,
        columns: Mapping[str, Array],
        context: DisturbanceContext,
    ) -> tuple[dict[str, Array], dict[str, Any]]:
        """Per-episode segment and values; the aircraft moved (-1: a pursuer not enabled).

        Raises:
            ConfigError: ``agent`` names no pursuer of the scenario, or some episode's
                value exceeds its ``bound``.
        """
        assert isinstance(config, SequenceConfig)
        n, enabled = context.n, context.enabled
        a = agent_index(config.agent)
        if a > len(enabled):
            raise ConfigError(
                f"turbulence.agent = {config.agent!r}: the scenario has {len(enabled)} pursuer(s)"
            )
        if a > 0:
            a = 1 + sum(bool(e) for e in enabled[: a - 1]) if enabled[a - 1] else -1
        k = len(config.dx)
        dx = np.stack([columns[f"dx[{j}]"] for j in range(k)], axis=1)
        dy = np.stack([columns[f"dy[{j}]"] for j in range(k)], axis=1)
        bound = np.where(np.isnan(columns["bound"]), math.inf, columns["bound"])  # NaN: none
        over = np.hypot(dx, dy) > bound[:, None]
        if over.any():
            e, j = (int(v[0]) for v in np.nonzero(over))
            where = f" in episode {e}" if n > 1 else ""
            raise ConfigError(
                _too_large(j, float(dx[e, j]), float(dy[e, j]), float(bound[e]), where)
            )
        params = {name: columns[name] for name in _names(k)}
        return params, {"agent": a, "segments": k}

    def moves(self, static: Mapping[str, Any], count: int) -> tuple[int, ...]:
        """The one aircraft of ``agent`` (none where it is a pursuer not enabled)."""
        a = int(static["agent"])
        return () if a < 0 else (a,)

    def gusts(
        self,
        view: GustView,
        params: Mapping[str, Array],
        static: Mapping[str, Any],
        memory: dict[str, NDArray[Any]],
    ) -> list[Gust]:
        """The disturbance (m/s) at the clock ``t``: value ``floor(t / segment)``."""
        k = np.floor(view.t / params["segment"])
        gx, gy = params["dx[0]"], params["dy[0]"]
        for j in range(1, int(static["segments"])):
            later = k >= j
            gx = np.where(later, params[f"dx[{j}]"], gx)
            gy = np.where(later, params[f"dy[{j}]"], gy)
        return [(gx, gy)]


@nb.njit(inline="always", error_model="numpy")
def sequence_gust(s, i, key, k, t, dt, base, P, M, c, sn, n):  # type: ignore[no-untyped-def]
    """:meth:`Sequence.gusts` for one row (the same operations).

    ``n`` the number of segments (the constant); ``P = (SEGMENT, DX0 .. DX[n-1], DY0 ..
    DY[n-1])``.
    """
    dk = math.floor(t / s[P[0] + i])
    dgx = s[P[1] + i]
    dgy = s[P[1 + n] + i]
    for j in range(1, n):
        dgx = s[P[1 + j] + i] if dk >= j else dgx
        dgy = s[P[1 + n + j] + i] if dk >= j else dgy
    return dgx, dgy


Sequence.compiled = DisturbanceRule(
    gust=sequence_gust,
    params=lambda static: _names(int(static["segments"])),
    constants=lambda static: (int(static["segments"]),),
)
register(Sequence)


__all__ = ["Sequence", "SequenceConfig", "agent_index", "sequence_gust"]
