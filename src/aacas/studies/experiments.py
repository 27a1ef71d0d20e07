"""The paper's three experiments as sweeps, and its published success rates.

- :func:`position_test`: Figs. 5-8, pursuer start on a 50 x 50 grid of positions.
- :func:`velocity_test`: Figs. 10-13, a 50 x 50 grid of evader and pursuer speeds.
- :func:`restricted_test`: Fig. 9, the position test under turn-rate bounds (V2 code).
"""

from __future__ import annotations

import math

from aacas.scenario.models import VARIANTS
from aacas.scenario.presets import preset
from aacas.sweeps.sweep import Axis, SweepConfig

#: Table I of the paper (success rate, %), keyed by (test, variant).
PUBLISHED_TABLE1: dict[tuple[str, str], float] = {
    ("position", "original"): 7.44,
    ("position", "convergence"): 20.72,
    ("position", "radius"): 85.36,
    ("position", "both"): 93.36,
    ("velocity", "original"): 7.20,
    ("velocity", "convergence"): 20.88,
    ("velocity", "radius"): 50.28,
    ("velocity", "both"): 52.08,
}
#: Fig. 9's rates (%, variant both, V2 code) by u_max (rad/s); the paper says "84-95%".
PUBLISHED_RESTRICTED: dict[float, float] = {0.5: 85.36, 1.0: 84.00, 2.0: 93.12, 3.0: 95.76}


def _variants(variants: tuple[str, ...]) -> tuple[list[Axis], dict[str, str]]:
    """Two or more variants: a ``variant`` axis; one: the scenario's variant, no axis."""
    if isinstance(variants, str):
        variants = (variants,)
    if len(variants) == 1:
        return [], {"evader__variant": variants[0]}
    return [Axis(field="evader.variant", name="variant", values=list(variants))], {}


def position_test(variants: tuple[str, ...] = VARIANTS, n: int = 50) -> SweepConfig:
    """Figs. 5-8: evader at the origin heading +x to (20, 0); pursuer on an n x n grid.

    With one variant the scenario holds it and the result has no ``variant`` dim.
    """
    axes, variant = _variants(variants)
    return SweepConfig(
        name="position",
        scenario=preset("paper-v1", **variant),
        axes=[
            *axes,
            Axis(field="pursuer.x", linspace=(0.0, 20.0, n)),
            Axis(field="pursuer.y", linspace=(-10.0, 10.0, n)),
        ],
    )


def velocity_test(variants: tuple[str, ...] = VARIANTS, n: int = 50) -> SweepConfig:
    """Figs. 10-13: head-on, goal (100, 0), pursuer at (20, 0) heading pi; speeds 1-11 m/s.

    With one variant the scenario holds it and the result has no ``variant`` dim.
    """
    axes, variant = _variants(variants)
    return SweepConfig(
        name="velocity",
        scenario=preset(
            "paper-v1",
            evader__goal_x=100.0,
            pursuer__x=20.0,
            pursuer__heading=math.pi,
            **variant,
        ),
        axes=[
            *axes,
            Axis(field="evader.speed", linspace=(1.0, 11.0, n)),
            Axis(field="pursuer.speed", linspace=(1.0, 11.0, n)),
        ],
    )


def restricted_test(
    u_max: tuple[float, ...] = (0.5, 1.0, 2.0, 3.0), n: int = 50, clamp_pursuer: bool = False
) -> SweepConfig:
    """Fig. 9: variant both (V2 rules), goal (30, 0), pursuer on a 30 x 30 m grid.

    Args:
        u_max: turn-rate bounds (rad/s) of the evader.
        n: grid points per position axis.
        clamp_pursuer: also bound the pursuer's turn rate (the paper's text); the
            original code, which produced Fig. 9, bounds the evader only.

    With one bound the scenario holds it and the result has no ``u_max`` dim.
    """
    fixed: dict[str, float] = {}
    axes: list[Axis] = []
    if len(u_max) == 1:  # one bound: the scenario holds it, no u_max dim
        fixed = {"evader__u_max": u_max[0]} | (
            {"pursuer__u_max": u_max[0]} if clamp_pursuer else {}
        )
    else:
        also = ["pursuer.u_max"] if clamp_pursuer else []
        axes = [Axis(field="evader.u_max", name="u_max", values=list(u_max), also=also)]
    return SweepConfig(
        name="restricted",
        scenario=preset("paper-v2", evader__variant="both", evader__goal_x=30.0, **fixed),
        axes=[
            *axes,
            Axis(field="pursuer.x", linspace=(0.0, 30.0, n)),
            Axis(field="pursuer.y", linspace=(-15.0, 15.0, n)),
        ],
    )
