"""A plug-in evader: head for the goal, turn straight away from the nearest agent when close.

Run the paper's position test (preset ``paper-v1``, the lead-point pursuer started on
a 50 x 50 grid) with it::

    python -m examples.turn_away
"""

from __future__ import annotations

import numpy as np
from pydantic import Field

import aacas
from aacas.components import Memory, Params


class TurnAwayConfig(aacas.EvaderConfig):
    """The turn-away evader: the base evader fields and the distance at which it flees."""

    kind: str = Field("turn_away", description="which component steers this agent")
    radius: float = Field(
        6.0, gt=0, description="flee the nearest agent when it is closer than this (m)"
    )


@aacas.register
class TurnAway(aacas.Evader):
    """Head for the goal; within ``radius`` of another agent, head straight away from it."""

    kind = "turn_away"
    Config = TurnAwayConfig

    def command(
        self, view: aacas.EvaderView, params: Params, memory: Memory
    ) -> tuple[np.ndarray, Memory]:
        """Desired heading (rad), ``(B,)``, for every episode of the batch at once."""
        goal = np.arctan2(view.goal.dy, view.goal.dx)
        obstacles = view.obstacles
        if obstacles.distance.shape[1] == 0:  # nothing else in the game
            return goal, memory
        rows = np.arange(len(goal))
        nearest = np.argmin(obstacles.distance, axis=1)
        # (ex, ey) = p_evader - p_obstacle already points away from the obstacle.
        away = np.arctan2(obstacles.ey[rows, nearest], obstacles.ex[rows, nearest])
        close = obstacles.distance[rows, nearest] < params["radius"]
        return np.where(close, away, goal), memory


def position_test(n: int = 50) -> aacas.SweepConfig:
    """The paper's position test (``paper-v1``) with the turn-away evader."""
    return aacas.SweepConfig(
        name="position, turn_away",
        scenario=aacas.Scenario.from_dict(
            {"evader": {"kind": "turn_away"}}, base=aacas.preset("paper-v1")
        ),
        axes=[
            aacas.Axis(field="pursuer.x", linspace=(0.0, 20.0, n)),
            aacas.Axis(field="pursuer.y", linspace=(-10.0, 10.0, n)),
        ],
    )


def main() -> None:
    """Run the position test with the turn-away evader and print its success rate."""
    ds = aacas.run_sweep(position_test())
    counts = ds.aacas.counts()
    print("turn_away (radius 6 m) vs lead_point, position test (paper-v1), 50 x 50 starts")
    print(
        f"  success rate {float(ds.aacas.success_rate()):.4f}"
        f" ({int(counts.collisions)} collisions, {int(counts.goals)} goals,"
        f" {int(counts.timeouts)} time-outs of {ds.outcome.size})"
    )


if __name__ == "__main__":
    main()
