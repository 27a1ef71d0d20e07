"""A plug-in pursuer: aim where the evader will be in ``horizon`` seconds if it flies straight.

Run the paper's position test against the AACAS ``both`` variant with it, and the same
game configured from TOML by import path::

    python -m examples.my_pursuer
"""

from __future__ import annotations

import sys
import tomllib
from pathlib import Path

import numpy as np
from pydantic import Field

import aacas
from aacas.components import Memory, Params
from aacas.core.kinematics import Unicycle


class InterceptConfig(aacas.PursuerConfig):
    """The intercepting pursuer: the base pursuer fields and its look-ahead."""

    kind: str = Field("intercept", description="which component steers this agent")
    horizon: float = Field(
        1.0, ge=0, description="aim where the evader will be after this time (s)"
    )


@aacas.register
class Intercept(aacas.Pursuer):
    """Aims at ``p_e + horizon * v_e``, where the evader will be if it flies straight on."""

    kind = "intercept"
    Config = InterceptConfig

    def command(
        self, view: aacas.PursuerView, params: Params, memory: Memory
    ) -> tuple[np.ndarray, Memory]:
        """Desired heading (rad), ``(B,)``: toward the predicted point."""
        p, e, h = view.agent, view.target, params["horizon"]
        aim_x = e.x + h * view.target_vx
        aim_y = e.y + h * view.target_vy
        return np.arctan2(aim_y - p.y, aim_x - p.x), memory

    def initial_heading(self, agent: Unicycle, target: Unicycle, params: Params) -> np.ndarray:
        """Start heading for ``heading = "aim"``: toward the first predicted point (no wind)."""
        h = params["horizon"]
        aim_x = target.x + h * target.speed * target.cos
        aim_y = target.y + h * target.speed * target.sin
        return np.arctan2(aim_y - agent.y, aim_x - agent.x)


def position_test(n: int = 50) -> aacas.SweepConfig:
    """The paper's position test (``paper-v1``, AACAS ``both``) against ``Intercept``."""
    return aacas.SweepConfig(
        name="position, both vs intercept",
        scenario=aacas.Scenario.from_dict(
            {"evader": {"variant": "both"}, "pursuers": [{"kind": "intercept"}]},
            base=aacas.preset("paper-v1"),
        ),
        axes=[
            aacas.Axis(field="pursuer.x", linspace=(0.0, 20.0, n)),
            aacas.Axis(field="pursuer.y", linspace=(-10.0, 10.0, n)),
        ],
    )


#: The pursuer's import path: usable as a kind without registering.
PATH = "examples.my_pursuer:Intercept"

#: The same sweep as a TOML file would give it, the pursuer named by import path.
TOML = f"""
preset = "paper-v1"
name = "position, both vs intercept (by import path)"

[scenario.evader]
variant = "both"

[[scenario.pursuers]]
kind = "{PATH}"
horizon = 1.0

[[axes]]
field = "pursuer.x"
linspace = [0, 20, 50]

[[axes]]
field = "pursuer.y"
linspace = [-10, 10, 50]
"""

#: The repository root: ``examples.my_pursuer`` imports from here.
ROOT = str(Path(__file__).resolve().parent.parent)


def from_toml(text: str = TOML) -> aacas.SweepConfig:
    """The sweep of a TOML text, with the repository root importable for ``examples.*`` kinds."""
    if ROOT not in sys.path:
        sys.path.insert(0, ROOT)
    return aacas.SweepConfig.from_dict(tomllib.loads(text))


def main() -> None:
    """Sweep the position test against AACAS ``both``, registered and by import path."""
    print("AACAS both vs intercept (horizon 1 s), position test (paper-v1), 50 x 50 starts")
    for label, config in (("intercept", position_test()), (PATH, from_toml())):
        ds = aacas.run_sweep(config)
        counts = ds.aacas.counts()
        print(
            f"  kind {label!r}: success rate {float(ds.aacas.success_rate()):.4f}"
            f" ({int(counts.collisions)} collisions, {int(counts.goals)} goals,"
            f" {int(counts.timeouts)} time-outs of {ds.outcome.size})"
        )


if __name__ == "__main__":
    main()
