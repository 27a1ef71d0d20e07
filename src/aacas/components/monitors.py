"""Detect-and-avoid (DAA) metrics per episode: closest approach, loss of well clear, NMACs.

A scenario with a ``[well_clear]`` table (:class:`WellClear`) has both engines track,
in their step loops, for every episode:

- ``t_closest`` (s): the clock when the overall smallest separation (``min_separation``)
  was first reached (0 for the start state; with the swept check, the end of the step
  within which it was reached);
- ``lowc_time`` (s): the first sampled state (the start, then every step end) in loss
  of well clear with any other agent, NaN if none;
- ``lowc_duration`` (s): ``dt`` times the number of step ends in loss of well clear;
- ``near_collisions``: how often the separation to the nearest agent went from at or
  above the NMAC radius to strictly below it (a start inside counts as one entry).

Loss of well clear is DAIDALUS' horizontal ``WCV_TAUMOD`` test, with ``s`` the
evader's position relative to the other agent and ``v`` its ground velocity relative
to the other's (wind included for both; a scripted obstacle's velocity is its path's
derivative)::

    WCV  <=>  |s| <= DTHR  or  (dcpa <= DTHR and 0 <= tau_mod <= TTHR)
    tau_mod = (DTHR^2 - |s|^2) / (s . v)   for s . v < 0 (else undefined: no WCV by time)
    tcpa = -(s . v) / |v|^2,  dcpa = |s + tcpa v|

The engines evaluate it without division or square root, in a form equal to it
wherever ``s . v < 0`` and ``|s| > DTHR`` (then ``|v| > 0`` and ``tau_mod > 0``)::

    |s|^2 <= DTHR^2  or  (s . v < 0  and  |s|^2 |v|^2 - (s . v)^2 <= DTHR^2 |v|^2
                          and  |s|^2 - DTHR^2 <= -TTHR (s . v))

A scenario without the table computes none of this: the compiled kernel's text, its
cache and its speed are those of the game without metrics.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from pydantic import BaseModel, Field

from aacas.core.kinematics import Array
from aacas.core.units import STRICT, Positive

#: The most look-ahead time TTHR a config may give (s).
MAX_TAU = 1e5


class WellClear(BaseModel):
    """Thresholds of the DAA metrics (the scenario's ``[well_clear]`` table).

    The defaults are drone-scale: DTHR = 5 m is the AACAS planner's default minimum
    safety radius ``r_min``; TTHR = 2 s is about twice the look-ahead of its v1
    radius law (``r_safe = (v_a + v_o) * 1 s``), 16 m at the paper's 8 m/s closing
    speed; the NMAC radius 4 m is twice the default collision radius, a miss by
    less than one more collision radius.
    """

    model_config = STRICT

    distance: Positive = Field(5.0, description="well-clear distance threshold DTHR (m)")
    tau: float = Field(
        2.0, ge=0.0, le=MAX_TAU, description="well-clear time threshold TTHR on tau_mod (s)"
    )
    nmac: Positive = Field(4.0, description="near-collision (NMAC) radius (m)")

    def columns(self, n: int) -> NDArray[np.float64]:
        """``(n, 3)``: DTHR (m), TTHR (s) and the NMAC radius (m) for ``n`` episodes."""
        return np.tile(np.array([self.distance, self.tau, self.nmac], dtype=float), (n, 1))


#: Field paths of the table's numbers, in the order of :meth:`WellClear.columns`.
FIELDS: tuple[str, ...] = ("well_clear.distance", "well_clear.tau", "well_clear.nmac")


def wcv(sx: Array, sy: Array, vx: Array, vy: Array, dthr: Array, tthr: Array) -> NDArray[np.bool_]:
    """Horizontal well-clear violation (DAIDALUS ``WCV_TAUMOD``), division-free.

    Args:
        sx: relative position x (m), the evader's minus the other agent's.
        sy: relative position y (m).
        vx: relative ground velocity x (m/s), the evader's minus the other's.
        vy: relative ground velocity y (m/s).
        dthr: distance threshold DTHR (m), broadcast against the others.
        tthr: time threshold TTHR (s).
    """
    ss = sx * sx + sy * sy
    sv = sx * vx + sy * vy
    vv = vx * vx + vy * vy
    d2 = dthr * dthr
    closing = (sv < 0.0) & (ss * vv - sv * sv <= d2 * vv) & (ss - d2 <= -tthr * sv)
    return (ss <= d2) | closing


@dataclass
class Tracker:
    """The DAA metrics of a working batch of the numpy engine, ``(B,)`` arrays."""

    msep: Array
    t_closest: Array
    lowc_time: Array
    lowc_steps: NDArray[np.int64]
    near: NDArray[np.int32]
    inside: NDArray[np.bool_]

    @staticmethod
    def start(nearest: Array, violation: NDArray[np.bool_], nmac: Array, t: Array) -> Tracker:
        """The metrics at the start states (time ``t``)."""
        inside = nearest < nmac
        return Tracker(
            nearest.copy(),
            t.copy(),
            np.where(violation, t, np.nan),
            np.zeros(len(t), dtype=np.int64),
            inside.astype(np.int32),
            inside,
        )

    def update(
        self,
        nearest: Array,
        violation: NDArray[np.bool_],
        nmac: Array,
        t: Array,
    ) -> None:
        """One step end at time ``t`` (a finished row's values were read before it)."""
        better = nearest < self.msep
        self.t_closest[better] = t[better]
        self.msep[better] = nearest[better]
        first = violation & np.isnan(self.lowc_time)
        self.lowc_time[first] = t[first]
        self.lowc_steps += violation
        inside = nearest < nmac
        self.near += inside & ~self.inside
        self.inside = inside

    def take(self, rows: NDArray[np.intp]) -> Tracker:
        """The rows ``rows``."""
        return Tracker(
            self.msep[rows],
            self.t_closest[rows],
            self.lowc_time[rows],
            self.lowc_steps[rows],
            self.near[rows],
            self.inside[rows],
        )

    def put(self, rows: NDArray[np.intp], other: Tracker) -> None:
        """Write ``other``'s rows into ``rows`` (in place)."""
        self.msep[rows] = other.msep
        self.t_closest[rows] = other.t_closest
        self.lowc_time[rows] = other.lowc_time
        self.lowc_steps[rows] = other.lowc_steps
        self.near[rows] = other.near
        self.inside[rows] = other.inside

    def values(self, done: NDArray[np.bool_], dt: float) -> dict[str, np.ndarray]:
        """The result variables of the rows ``done``."""
        return {
            "t_closest": self.t_closest[done],
            "lowc_time": self.lowc_time[done],
            "lowc_duration": self.lowc_steps[done] * dt,
            "near_collisions": self.near[done],
        }


__all__ = ["FIELDS", "Tracker", "WellClear", "wcv"]
