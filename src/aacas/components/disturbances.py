"""A scripted disturbance: a piecewise-constant velocity added to one aircraft's ground velocity.

``[scenario.turbulence] kind = "sequence"`` (:class:`DisturbanceConfig`): the aircraft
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
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Annotated, Any, ClassVar, Literal

import numpy as np
from numpy.typing import NDArray
from pydantic import BaseModel, Field, field_validator, model_validator

from aacas.core.batching import concat, take
from aacas.core.errors import ConfigError
from aacas.core.kinematics import Array
from aacas.core.units import MAX_ENTRIES, MAX_RATE, STRICT, NonNegative, Positive

#: A disturbance velocity component (m/s).
Velocity = Annotated[float, Field(ge=-MAX_RATE, le=MAX_RATE)]
_AGENT = re.compile(r"evader|pursuers\[(\d+)\]")


class DisturbanceConfig(BaseModel):
    """A piecewise-constant disturbance velocity on one aircraft (a scripted disturbance)."""

    model_config = STRICT

    kind: Literal["sequence"] = Field("sequence", description="disturbance model")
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

    #: Fields fixed per batch (the compiled kernel is built for them).
    static_fields: ClassVar[frozenset[str]] = frozenset({"kind", "agent"})

    @field_validator("agent")
    @classmethod
    def _agent_name(cls, value: str) -> str:
        if _AGENT.fullmatch(value) is None:
            raise ValueError("expected 'evader' or 'pursuers[j]'")
        return value

    @model_validator(mode="after")
    def _lists(self) -> DisturbanceConfig:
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


@dataclass(frozen=True)
class DisturbanceSetup:
    """A scripted disturbance for a batch of ``B`` episodes.

    Attributes:
        agent: the aircraft moved, as engines number them (0 the evader, ``j + 1`` the
            ``j``-th enabled pursuer); static.
        segment: how long each value is held (s), ``(B,)``.
        dx: disturbance velocity x per segment (m/s), ``(B, K)``.
        dy: disturbance velocity y per segment (m/s), ``(B, K)``.
    """

    agent: int
    segment: Array
    dx: Array
    dy: Array

    @property
    def static(self) -> tuple[str, int, int]:
        """What changes the code path: the kind, the agent and the number of segments."""
        return "sequence", self.agent, int(self.dx.shape[1])

    def take(self, index: NDArray[np.intp]) -> DisturbanceSetup:
        """Rows ``index``."""
        return take(self, index)

    @staticmethod
    def concat(parts: list[DisturbanceSetup]) -> DisturbanceSetup:
        """One batch over the episodes of ``parts`` (their static values agree)."""
        return concat(parts)

    def velocity(self, t: Array) -> tuple[Array, Array]:
        """The disturbance (m/s) at clock ``t`` (s, ``(B,)``): value ``floor(t / segment)``."""
        k = np.floor(t / self.segment)
        gx, gy = self.dx[:, 0], self.dy[:, 0]
        for j in range(1, self.dx.shape[1]):
            later = k >= j
            gx = np.where(later, self.dx[:, j], gx)
            gy = np.where(later, self.dy[:, j], gy)
        return gx, gy

    def gusts(self, t: Array, agents: int) -> list[tuple[Array, Array] | None]:
        """Per aircraft (evader, then pursuers): its disturbance (m/s), ``None`` if none."""
        out: list[tuple[Array, Array] | None] = [None] * agents
        out[self.agent] = self.velocity(t)
        return out


def disturbance_setup(
    cfg: DisturbanceConfig,
    enabled: Sequence[bool],
    overrides: Mapping[str, NDArray[Any]],
    n: int,
) -> DisturbanceSetup | None:
    """The batch arrays of a disturbance config, fields overridden per episode.

    Args:
        cfg: the config.
        enabled: each of the scenario's pursuers' ``enabled``.
        overrides: per-episode values by field path (``turbulence.dx[0]``, ...).
        n: episodes.

    Returns:
        The setup, or ``None`` where the disturbed pursuer is not enabled.

    Raises:
        ConfigError: ``agent`` names no pursuer of the scenario, or some episode's value
            exceeds its ``bound``.
    """
    a = agent_index(cfg.agent)
    if a > len(enabled):
        raise ConfigError(
            f"turbulence.agent = {cfg.agent!r}: the scenario has {len(enabled)} pursuer(s)"
        )
    if a > 0:
        if not enabled[a - 1]:
            return None
        a = 1 + sum(bool(e) for e in enabled[: a - 1])

    def col(path: str, value: float) -> Array:
        raw = overrides[path] if path in overrides else value
        return np.array(np.broadcast_to(np.asarray(raw, dtype=float), (n,)))

    k = len(cfg.dx)
    dx = np.stack([col(f"turbulence.dx[{j}]", cfg.dx[j]) for j in range(k)], axis=1)
    dy = np.stack([col(f"turbulence.dy[{j}]", cfg.dy[j]) for j in range(k)], axis=1)
    bound = col("turbulence.bound", math.inf if cfg.bound is None else cfg.bound)
    bound = np.where(np.isnan(bound), math.inf, bound)  # NaN: none
    over = np.hypot(dx, dy) > bound[:, None]
    if over.any():
        e, j = (int(v[0]) for v in np.nonzero(over))
        where = f" in episode {e}" if n > 1 else ""
        raise ConfigError(_too_large(j, float(dx[e, j]), float(dy[e, j]), float(bound[e]), where))
    return DisturbanceSetup(a, col("turbulence.segment", cfg.segment), dx, dy)


def kernel_lines(
    dist: DisturbanceSetup,
    new: Callable[[], int],
    tab: Callable[[str, Any], int],
    time: int,
) -> tuple[list[str], tuple[int, int]]:
    """Compiled-kernel step lines for :meth:`DisturbanceSetup.velocity` (the same operations).

    Args:
        dist: the batch's disturbance.
        new: allocates a scratch field.
        tab: ``tab(what, how)`` allocates a field loaded from the episode table.
        time: the field of the clock ``t`` at the start of the step (``W[0]``).

    Returns:
        The lines (a ``for i in range(rows):`` loop, left open for more lines of the same
        row) and the fields ``(GX, GY)`` they write the disturbance to.
    """
    k = int(dist.dx.shape[1])
    seg = tab("turbulence.segment", lambda s: s.turbulence.segment)
    DX = [tab(f"turbulence.dx[{j}]", lambda s, j=j: s.turbulence.dx[:, j]) for j in range(k)]
    DY = [tab(f"turbulence.dy[{j}]", lambda s, j=j: s.turbulence.dy[:, j]) for j in range(k)]
    GX, GY = new(), new()
    lines = [
        "for i in range(rows):",
        f"    dk = math.floor(s[{time} + i] / s[{seg} + i])",
        f"    dgx = s[{DX[0]} + i]",
        f"    dgy = s[{DY[0]} + i]",
    ]
    for j in range(1, k):
        lines += [
            f"    dgx = s[{DX[j]} + i] if dk >= {j} else dgx",
            f"    dgy = s[{DY[j]} + i] if dk >= {j} else dgy",
        ]
    lines += [f"    s[{GX} + i] = dgx", f"    s[{GY} + i] = dgy"]
    return lines, (GX, GY)


__all__ = [
    "DisturbanceConfig",
    "DisturbanceSetup",
    "agent_index",
    "disturbance_setup",
    "kernel_lines",
]
