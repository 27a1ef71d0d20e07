"""Vector fields of the AACAS planner and the laws for its two tuned parameters.

The planner blends a go-to-goal attraction and orbit fields around obstacles. Two
parameters set the orbit: the safety radius ``r_safe`` (m) and the convergence gain
``k_conv`` (1/m^2 scale). Each is chosen by a *law*, a plain function picked by name
from a registry, so a user can add their own with the same signature.

Laws (see ``docs/reproduction.md`` for where each comes from):

========================  ====================================================
radius law                ``r_safe``
========================  ====================================================
``constant``              ``r_min``
``v1``                    ``max(r_min, v_a + v_o)`` (Eqn 7 floored, original V1 code)
``v2``                    ``max(r_min, (v_a + v_o)(1 + 1/u_max^2))`` (original V2 code)
``eqn7``                  ``v_a + v_o`` (Eqn 7 as printed)
``eqn8``                  ``(v_a + v_o) / u_max^2`` (Eqn 8 as printed)
========================  ====================================================

========================  ====================================================
convergence law           ``k_conv``
========================  ====================================================
``constant``              ``k_conv``
``v1``                    ``0.0001 + 2 exp(-d_o)`` (original V1 code)
``v2``                    ``0.01 + 2 exp(-d_o)`` (original V2 code)
``eqn9``                  ``0.001 + 2 exp(-d_o)`` (Eqn 9 as printed)
========================  ====================================================
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from aacas.kinematics import Array

#: ``(v_agent, v_obstacle, r_min, u_max) -> r_safe``; speeds in m/s, radii in m, u_max in rad/s.
RadiusLaw = Callable[[Array, Array, Array, Array], Array]
#: ``(d_obstacle, k_conv) -> k``; distance in m.
ConvergenceLaw = Callable[[Array, Array], Array]


def radius_constant(v_agent: Array, v_obstacle: Array, r_min: Array, u_max: Array) -> Array:
    """Constant safety radius ``r_min`` (the original AACAS)."""
    return np.broadcast_to(r_min, np.broadcast_shapes(np.shape(v_obstacle), np.shape(r_min)))


def radius_v1(v_agent: Array, v_obstacle: Array, r_min: Array, u_max: Array) -> Array:
    """Sum of speeds floored at ``r_min``: the V1 code's reading of Eqn 7."""
    return np.maximum(r_min, v_agent + v_obstacle)


def radius_v2(v_agent: Array, v_obstacle: Array, r_min: Array, u_max: Array) -> Array:
    """``max(r_min, (v_a + v_o)(1 + 1/u_max^2))``: the V2 code's maneuverability rule."""
    return np.maximum(r_min, (v_agent + v_obstacle) * (1.0 + 1.0 / (u_max * u_max)))


def radius_eqn7(v_agent: Array, v_obstacle: Array, r_min: Array, u_max: Array) -> Array:
    """Eqn 7 as printed: ``v_a + v_o`` with no floor."""
    return v_agent + v_obstacle


def radius_eqn8(v_agent: Array, v_obstacle: Array, r_min: Array, u_max: Array) -> Array:
    """Eqn 8 as printed: ``(v_a + v_o) / u_max^2``."""
    return (v_agent + v_obstacle) / (u_max * u_max)


def convergence_constant(distance: Array, k_conv: Array) -> Array:
    """Constant convergence gain ``k_conv`` (the original AACAS)."""
    return np.broadcast_to(k_conv, np.broadcast_shapes(np.shape(distance), np.shape(k_conv)))


def _exponential(floor: float) -> ConvergenceLaw:
    def law(distance: Array, k_conv: Array) -> Array:
        return floor + 2.0 * np.exp(-distance)

    law.__doc__ = f"Adaptive convergence ``{floor:g} + 2 exp(-d_o)``."
    return law


RADIUS_LAWS: dict[str, RadiusLaw] = {
    "constant": radius_constant,
    "v1": radius_v1,
    "v2": radius_v2,
    "eqn7": radius_eqn7,
    "eqn8": radius_eqn8,
}
CONVERGENCE_LAWS: dict[str, ConvergenceLaw] = {
    "constant": convergence_constant,
    "v1": _exponential(0.0001),
    "v2": _exponential(0.01),
    "eqn9": _exponential(0.001),
}
#: Radius laws that read the evader's turn-rate bound ``u_max``.
RADIUS_LAWS_NEEDING_U_MAX = frozenset({"v2", "eqn8"})


def go_to_goal(x: Array, y: Array, goal_x: Array, goal_y: Array) -> tuple[Array, Array]:
    """Attraction field ``goal - p`` (m); only its direction is used by the planner."""
    return goal_x - x, goal_y - y


def orbit_field(
    ex: Array, ey: Array, r_safe: Array, k_conv: Array, direction: Array
) -> tuple[Array, Array]:
    """Orbit field about an obstacle centre, unnormalised.

    With ``e = p_agent - c`` and ``gamma = k_conv (r_safe^2 - |e|^2)`` the field is
    ``[[gamma, w], [-w, gamma]] @ e``. ``w = +1`` circles clockwise, ``w = -1``
    counter-clockwise; on the circle ``|e| = r_safe`` the field is tangent, inside it
    points outward and outside inward, so the circle is the limit cycle.

    Args:
        ex: x of ``p_agent - c`` (m).
        ey: y of ``p_agent - c`` (m).
        r_safe: orbit radius (m).
        k_conv: convergence gain.
        direction: ``w``, +1 (clockwise) or -1 (counter-clockwise).
    """
    gamma = k_conv * (r_safe * r_safe - (ex * ex + ey * ey))
    return gamma * ex + direction * ey, gamma * ey - direction * ex
