"""The orbit field, the laws, the pursuer's aim point."""

from __future__ import annotations

import math

import numpy as np
import pytest

from aacas.components.agents.lead_point import lead_point, lead_point_heading
from aacas.components.fields import (
    CONVERGENCE_LAWS,
    RADIUS_LAWS,
    convergence_gain,
    orbit_field,
    safety_radius,
)
from aacas.core.kinematics import Unicycle


@pytest.mark.parametrize("r0", [0.5, 3.0, 8.0, 12.0])
@pytest.mark.parametrize("w", [1.0, -1.0])
def test_orbit_field_limit_cycle_is_the_safety_radius(r0: float, w: float) -> None:
    # A point moving along the unit field at 1 m/s converges to |e| = r_safe.
    r_safe, k = 5.0, 0.05
    e = np.array([r0, 0.0])
    for _ in range(20000):
        gx, gy = orbit_field(e[0], e[1], r_safe, k, w)
        g = np.array([gx, gy]) / math.hypot(gx, gy)
        e = e + 0.005 * g
    assert abs(math.hypot(*e) - r_safe) < 0.02


def test_orbit_direction_sign() -> None:
    # On the circle the field is tangent: w = +1 clockwise, w = -1 counter-clockwise.
    gx, gy = orbit_field(5.0, 0.0, 5.0, 0.01, 1.0)
    assert gx == 0.0 and gy < 0  # at (5, 0) moving -y: clockwise
    gx, gy = orbit_field(5.0, 0.0, 5.0, 0.01, -1.0)
    assert gy > 0
    # Inside the circle the radial part points outward, outside inward.
    assert orbit_field(2.0, 0.0, 5.0, 0.01, 1.0)[0] > 0
    assert orbit_field(8.0, 0.0, 5.0, 0.01, 1.0)[0] < 0


def _radius(law: str, va: np.ndarray, vo: np.ndarray, rmin: float, u: float) -> list[float]:
    floor, mult = RADIUS_LAWS[law](np.full(len(va), rmin), np.full(len(va), u))
    return list(safety_radius(floor, mult, va, vo))


def test_radius_laws() -> None:
    va, vo = np.array([1.0, 4.0]), np.array([1.0, 4.0])
    assert _radius("constant", va, vo, 5.0, 2.0) == [5.0, 5.0]
    assert _radius("v1", va, vo, 5.0, 2.0) == [5.0, 8.0]
    assert _radius("v2", va, vo, 5.0, 2.0) == [5.0, 10.0]
    assert _radius("eqn7", va, vo, 5.0, 2.0) == [2.0, 8.0]
    assert _radius("eqn8", va, vo, 5.0, 2.0) == [0.5, 2.0]
    # The coefficient forms give the formulas' floating-point values exactly.
    s = np.array([3.3, 7.1]) + np.array([2.9, 0.4])
    floor, mult = RADIUS_LAWS["v2"](np.full(2, 5.0), np.full(2, 0.7))
    assert list(safety_radius(floor, mult, np.array([3.3, 7.1]), np.array([2.9, 0.4]))) == [
        max(5.0, x * (1 + 1 / 0.7**2)) for x in s
    ]


def test_convergence_laws() -> None:
    d = np.array([0.0, 1.0, 7.5])
    k = np.full(3, 0.01)
    for law, floor in (("v1", 0.0001), ("v2", 0.01), ("eqn9", 0.001)):
        k0, k1 = CONVERGENCE_LAWS[law](k)
        assert list(convergence_gain(k0, k1, d)) == list(floor + 2 * np.exp(-d))
    k0, k1 = CONVERGENCE_LAWS["constant"](k)
    assert list(convergence_gain(k0, k1, d)) == [0.01] * 3
    assert convergence_gain(k0, k1, None) is k0


def test_lead_point_geometry() -> None:
    # Evader at the origin heading +y; pursuer 10 m away: the aim is 5 m ahead.
    north = Unicycle.at(np.array([0.0]), np.array([0.0]), np.array([math.pi / 2]), np.ones(1))
    ax, ay = lead_point(north, np.array([6.0]), np.array([8.0]), np.array([0.5]))
    assert abs(ax[0]) < 1e-12 and ay[0] == 5.0
    evader = Unicycle.at(np.array([0.0]), np.array([0.0]), np.array([0.0]), np.array([4.0]))
    th = lead_point_heading(evader, np.array([20.0]), np.array([0.0]), np.array([0.5]))
    assert th[0] == math.pi  # head-on: aim at (10, 0) from (20, 0)
    th = lead_point_heading(evader, np.array([0.0]), np.array([-4.0]), np.array([0.4]))
    assert math.isclose(th[0], math.atan2(4.0, 1.6))


def test_a_registered_law_is_accepted_by_the_config_and_runs() -> None:
    import aacas
    from aacas.components.fields import RADIUS_LAWS

    with pytest.raises(aacas.ConfigError, match="unknown radius law"):
        aacas.preset("paper-v1", evader__radius_law="double")
    # r_safe = max(2 r_min, 0): a constant radius of 10 m, as the constant law with r_min = 10.
    RADIUS_LAWS["double"] = lambda r_min, u_max: (2.0 * r_min, np.zeros_like(r_min))
    try:
        mine = aacas.preset("paper-v1", evader__radius_law="double", pursuer__y=4.0)
        same = aacas.preset("paper-v1", evader__r_min=10.0, pursuer__y=4.0)
        for engine in ("numpy", "numba"):
            a = aacas.simulate(aacas.build_setup(mine), engine=engine)
            b = aacas.simulate(aacas.build_setup(same), engine=engine)
            assert a.steps[0] == b.steps[0] and a.min_separation[0] == b.min_separation[0]
    finally:
        del RADIUS_LAWS["double"]
