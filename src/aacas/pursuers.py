"""Adversarial pursuers: controllers that drive an agent into the evader.

The paper's pursuer aims at a lead point ahead of the evader,
``p_e + L [cos th_e, sin th_e]`` with ``L = lead * |p_e - p_p|`` (``lead`` = 0.5 in
the original V1 code, 0.4 in V2; the paper's Eqn 10 omits the factor).
"""

from __future__ import annotations

import numpy as np

from aacas.kinematics import Array, Unicycle


def lead_point(
    evader: Unicycle, pursuer_x: Array, pursuer_y: Array, lead: Array
) -> tuple[Array, Array]:
    """Aim point (m) ``p_e + lead |p_e - p_p| [cos th_e, sin th_e]``."""
    dx = evader.x - pursuer_x
    dy = evader.y - pursuer_y
    reach = lead * np.sqrt(dx * dx + dy * dy)
    return evader.x + reach * evader.cos, evader.y + reach * evader.sin


def lead_point_heading(evader: Unicycle, pursuer_x: Array, pursuer_y: Array, lead: Array) -> Array:
    """Desired pursuer heading (rad): the direction from the pursuer to the lead point."""
    ax, ay = lead_point(evader, pursuer_x, pursuer_y, lead)
    return np.arctan2(ay - pursuer_y, ax - pursuer_x)
