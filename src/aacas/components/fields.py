"""Vector fields of the AACAS planner and the laws for its two tuned parameters.

The planner blends a go-to-goal attraction and orbit fields around obstacles. Two
parameters set the orbit: the safety radius ``r_safe`` (m) and the convergence gain
``k_conv``. Each is chosen by a named *law*. Every law of the paper and its code
belongs to one of two small families, so a law is given by per-episode coefficients
and one batch can mix variants:

- radius: ``r_safe = max(floor, mult * (v_a + v_o))``;
- convergence: ``k_conv = k0 + k1 * exp(-d_o)``.

The registries map a law's name to a function that returns its coefficients; a
user can register another law of the same family.

============  ===========================================  =================================
radius law    ``r_safe``                                   (floor, mult)
============  ===========================================  =================================
``constant``  ``r_min``                                    (r_min, 0)
``v1``        ``max(r_min, v_a + v_o)`` (V1 code)          (r_min, 1)
``v2``        ``max(r_min, (v_a + v_o)(1 + 1/u_max^2))``   (r_min, 1 + 1/u_max^2) (V2 code)
``eqn7``      ``v_a + v_o`` (Eqn 7 as printed)             (-inf, 1)
``eqn8``      ``(v_a + v_o) / u_max^2`` (Eqn 8 as printed)  (-inf, 1/u_max^2)
============  ===========================================  =================================

===============  ============================================  ============
convergence law  ``k_conv``                                    (k0, k1)
===============  ============================================  ============
``constant``     ``k_conv``                                    (k_conv, 0)
``v1``           ``0.0001 + 2 exp(-d_o)`` (V1 code)            (0.0001, 2)
``v2``           ``0.01 + 2 exp(-d_o)`` (V2 code)              (0.01, 2)
``eqn9``         ``0.001 + 2 exp(-d_o)`` (Eqn 9 as printed)    (0.001, 2)
===============  ============================================  ============

The coefficient forms give the same floating-point values as the formulas for the
preset laws (``0 * s = 0``, ``1 * s = s``, ``k + 0 * e = k``).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from aacas.core.kinematics import Array

#: ``(r_min, u_max) -> (floor, mult)``, arrays (m, -); ``u_max`` in rad/s (inf if unbounded).
RadiusLaw = Callable[[Array, Array], tuple[Array, Array]]
#: ``k_conv -> (k0, k1)``, arrays.
ConvergenceLaw = Callable[[Array], tuple[Array, Array]]

RADIUS_LAWS: dict[str, RadiusLaw] = {
    "constant": lambda r_min, u_max: (r_min, np.zeros_like(r_min)),
    "v1": lambda r_min, u_max: (r_min, np.ones_like(r_min)),
    "v2": lambda r_min, u_max: (r_min, 1.0 + 1.0 / (u_max * u_max)),
    "eqn7": lambda r_min, u_max: (np.full_like(r_min, -np.inf), np.ones_like(r_min)),
    "eqn8": lambda r_min, u_max: (np.full_like(r_min, -np.inf), 1.0 / (u_max * u_max)),
}
CONVERGENCE_LAWS: dict[str, ConvergenceLaw] = {
    "constant": lambda k_conv: (k_conv, np.zeros_like(k_conv)),
    "v1": lambda k_conv: (np.full_like(k_conv, 0.0001), np.full_like(k_conv, 2.0)),
    "v2": lambda k_conv: (np.full_like(k_conv, 0.01), np.full_like(k_conv, 2.0)),
    "eqn9": lambda k_conv: (np.full_like(k_conv, 0.001), np.full_like(k_conv, 2.0)),
}
#: Radius laws that read the evader's turn-rate bound ``u_max``.
RADIUS_LAWS_NEEDING_U_MAX = frozenset({"v2", "eqn8"})


def safety_radius(floor: Array, mult: Array, v_agent: Array, v_obstacle: Array) -> Array:
    """``r_safe = max(floor, mult * (v_agent + v_obstacle))`` (m; speeds in m/s)."""
    return np.maximum(floor, mult * (v_agent + v_obstacle))


def convergence_gain(k0: Array, k1: Array, distance: Array | None) -> Array:
    """``k_conv = k0 + k1 * exp(-distance)``; ``distance=None`` means every ``k1`` is 0."""
    if distance is None:
        return k0
    return k0 + k1 * np.exp(-distance)


def orbit_field(
    ex: Array,
    ey: Array,
    r_safe: Array,
    k_conv: Array,
    direction: Array,
    norm_sq: Array | None = None,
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
        norm_sq: ``ex^2 + ey^2`` if already known (m^2).
    """
    if norm_sq is None:
        norm_sq = ex * ex + ey * ey
    gamma = k_conv * (r_safe * r_safe - norm_sq)
    return gamma * ex + direction * ey, gamma * ey - direction * ex
