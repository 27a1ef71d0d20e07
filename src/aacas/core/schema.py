"""The result schema: every per-episode result variable, its dtype, units and flags.

One source for the engines (:class:`Outcomes`), the labelled Datasets of sweeps and
the Zarr stores.

========================  =======  =====  =================================================
variable                  dtype    units  meaning
========================  =======  =====  =================================================
``outcome``               int8            0 collision, 1 goal, 2 time-out (-1: not computed)
``collided``              bool            the episode ended in a collision
``collided_with``         int8            index of the agent hit (pursuers, then scripted
                                          obstacles), -1 if none
``steps``                 int32           steps taken
``end_time``              float64  s      time at the end
``collision_time``        float64  s      time of the collision (NaN if none)
``min_separation``        float64  m      smallest distance to any other agent
``agent_min_separation``  float64  m      smallest distance to each agent (dim ``agent``)
``t_closest``             float64  s      time the smallest distance was first reached
``lowc_time``             float64  s      first loss of well clear (NaN if never)
``lowc_duration``         float64  s      time in loss of well clear
``near_collisions``       int32           entries into the near-collision radius
========================  =======  =====  =================================================

The last four are the detect-and-avoid metrics (group ``well_clear``): the engines
compute them only for a scenario with a ``[well_clear]`` table (see
:mod:`aacas.components.monitors`), and sweep results and stores hold them only then.
``filter_infeasible_steps`` (int32, group ``filter``): steps where the evader's safety
filter had no feasible turn rate (:mod:`aacas.components.filters`); sweep results and stores hold
it only for a scenario with a filter.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum
from typing import Any

import numpy as np
from numpy.typing import NDArray

from aacas.core.kinematics import Array, Unicycle


class Outcome(IntEnum):
    """How an episode ended."""

    COLLISION = 0
    GOAL = 1
    TIMEOUT = 2


#: The dimension of per-agent variables.
AGENT_DIM = "agent"


@dataclass(frozen=True)
class Variable:
    """A result variable: dtype, fill value before it is computed, CF attributes."""

    dtype: Any
    fill: Any
    attrs: dict[str, Any]
    per_agent: bool = False
    #: ``""`` for the variables every result has; ``"well_clear"`` for the DAA metrics.
    group: str = ""


VARIABLES: dict[str, Variable] = {
    "outcome": Variable(
        np.int8,
        -1,
        {
            "long_name": "how the episode ended",
            "flag_values": [0, 1, 2],
            "flag_meanings": "collision goal timeout",
        },
    ),
    "collided": Variable(np.bool_, False, {"long_name": "episode ended in a collision"}),
    "collided_with": Variable(
        np.int8,
        -1,
        {"long_name": "index of the agent hit (pursuers, then scripted obstacles); -1 if none"},
    ),
    "steps": Variable(np.int32, 0, {"long_name": "steps taken"}),
    "end_time": Variable(np.float64, np.nan, {"long_name": "time at the end", "units": "s"}),
    "collision_time": Variable(
        np.float64, np.nan, {"long_name": "time of collision (NaN if none)", "units": "s"}
    ),
    "min_separation": Variable(
        np.float64, np.nan, {"long_name": "smallest evader-obstacle distance", "units": "m"}
    ),
    "agent_min_separation": Variable(
        np.float64,
        np.nan,
        {"long_name": "smallest distance from the evader to each agent", "units": "m"},
        per_agent=True,
    ),
    "t_closest": Variable(
        np.float64,
        np.nan,
        {"long_name": "time of closest approach (min_separation first reached)", "units": "s"},
        group="well_clear",
    ),
    "lowc_time": Variable(
        np.float64,
        np.nan,
        {"long_name": "time of the first loss of well clear (NaN if never)", "units": "s"},
        group="well_clear",
    ),
    "lowc_duration": Variable(
        np.float64,
        np.nan,
        {"long_name": "time in loss of well clear (dt per step end in it)", "units": "s"},
        group="well_clear",
    ),
    "near_collisions": Variable(
        np.int32,
        -1,
        {"long_name": "entries into the near-collision (NMAC) radius, any agent"},
        group="well_clear",
    ),
    "filter_infeasible_steps": Variable(
        np.int32,
        0,
        {
            "long_name": "steps where the evader's safety filter had no feasible turn rate "
            "(0 without a filter)"
        },
        group="filter",
    ),
}
#: Variables the engines compute (``collided`` is derived from ``outcome``).
COMPUTED: tuple[str, ...] = tuple(k for k in VARIABLES if k != "collided")
#: Per-episode computed variables (no agent dim) every result has, name -> dtype.
RESULT_VARIABLES: dict[str, Any] = {
    k: VARIABLES[k].dtype for k in COMPUTED if not VARIABLES[k].per_agent and not VARIABLES[k].group
}
#: The DAA metrics (group ``well_clear``), name -> dtype.
METRIC_VARIABLES: dict[str, Any] = {
    k: v.dtype for k, v in VARIABLES.items() if v.group == "well_clear"
}


#: The safety filter's results (group ``filter``), name -> dtype.
FILTER_VARIABLES: dict[str, Any] = {k: v.dtype for k, v in VARIABLES.items() if v.group == "filter"}


def result_variables(metrics: bool = False, filtered: bool = False) -> dict[str, Any]:
    """Per-episode result variables, name -> dtype.

    With the DAA metrics if ``metrics``, then the safety filter's if ``filtered``.
    """
    out = dict(RESULT_VARIABLES)
    if metrics:
        out.update(METRIC_VARIABLES)
    if filtered:
        out.update(FILTER_VARIABLES)
    return out


def variable_attrs(name: str) -> dict[str, Any]:
    """CF attributes of a result variable (``flag_values`` typed like the variable)."""
    attrs = dict(VARIABLES[name].attrs)
    if "flag_values" in attrs:
        attrs["flag_values"] = np.asarray(attrs["flag_values"], dtype=VARIABLES[name].dtype)
    return attrs


@dataclass(frozen=True)
class Outcomes:
    """Per-episode results of a batch, ``(B,)`` arrays (see the module table).

    Attributes:
        outcome: :class:`Outcome` codes (int8).
        steps: steps taken (int32).
        end_time: time (s) at the end of the episode.
        collision_time: time (s) of the collision, NaN if none.
        min_separation: smallest distance (m) from the evader to any obstacle, over the
            initial state and every step end (and within steps for a swept check).
        collided_with: the agent hit (index into pursuers then obstacles), -1 if none.
        agent_min_separation: ``(B, K)``: ``min_separation`` to each agent (m).
        t_closest: time (s) at which ``min_separation`` was first reached (the step end;
            0 for the start); NaN without DAA metrics.
        lowc_time: time (s) of the first sampled state in loss of well clear, NaN if none.
        lowc_duration: ``dt`` times the step ends in loss of well clear (s).
        near_collisions: entries into separation below the NMAC radius (-1 without
            DAA metrics).
        filter_infeasible_steps: steps where the evader's safety filter found no feasible
            turn rate (int32; 0 without a filter, :mod:`aacas.components.filters`).
        evader: final evader states.
        pursuers: final states of each pursuer.
        engine: the engine that ran the batch, ``"numba"`` or ``"numpy"`` (``None``
            where not known: a part of a batch).
    """

    outcome: NDArray[np.int8]
    steps: NDArray[np.int32]
    end_time: Array
    collision_time: Array
    min_separation: Array
    collided_with: NDArray[np.int8]
    agent_min_separation: Array
    t_closest: Array
    lowc_time: Array
    lowc_duration: Array
    near_collisions: NDArray[np.int32]
    filter_infeasible_steps: NDArray[np.int32]
    evader: Unicycle
    pursuers: tuple[Unicycle, ...]
    engine: str | None = None

    @property
    def collided(self) -> NDArray[np.bool_]:
        """True where the episode ended in a collision."""
        return self.outcome == Outcome.COLLISION

    @property
    def pursuer(self) -> Unicycle | None:
        """Final states of the first pursuer (``None`` without one)."""
        return self.pursuers[0] if self.pursuers else None

    def __repr__(self) -> str:
        n = len(self.outcome)
        counts = {o.name.lower(): int((self.outcome == o).sum()) for o in Outcome}
        text = f"Outcomes({n} episodes: " + ", ".join(f"{v} {k}" for k, v in counts.items())
        return text + (f"; {self.engine} engine)" if self.engine else ")")


__all__ = [
    "AGENT_DIM",
    "COMPUTED",
    "FILTER_VARIABLES",
    "METRIC_VARIABLES",
    "Outcome",
    "Outcomes",
    "RESULT_VARIABLES",
    "VARIABLES",
    "Variable",
    "result_variables",
    "variable_attrs",
]
