"""The orbit field, the laws, the pursuer's aim point."""

from __future__ import annotations

import math

import numpy as np
import pytest

from aacas.fields import CONVERGENCE_LAWS, RADIUS_LAWS, orbit_field
from aacas.kinematics import Unicycle
from aacas.pursuers import lead_point, lead_point_heading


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


def test_radius_laws() -> None:
    va, vo, rmin, u = np.array([1.0, 4.0]), np.array([1.0, 4.0]), np.array([5.0, 5.0]), 2.0
    assert list(RADIUS_LAWS["constant"](va, vo, rmin, u)) == [5.0, 5.0]
    assert list(RADIUS_LAWS["v1"](va, vo, rmin, u)) == [5.0, 8.0]
    assert list(RADIUS_LAWS["v2"](va, vo, rmin, u)) == [5.0, 10.0]
    assert list(RADIUS_LAWS["eqn7"](va, vo, rmin, u)) == [2.0, 8.0]
    assert list(RADIUS_LAWS["eqn8"](va, vo, rmin, u)) == [0.5, 2.0]


def test_convergence_laws() -> None:
    d = np.array([0.0, 1.0])
    assert np.allclose(CONVERGENCE_LAWS["v1"](d, 0.01), 0.0001 + 2 * np.exp(-d))
    assert np.allclose(CONVERGENCE_LAWS["v2"](d, 0.01), 0.01 + 2 * np.exp(-d))
    assert np.allclose(CONVERGENCE_LAWS["eqn9"](d, 0.01), 0.001 + 2 * np.exp(-d))
    assert list(CONVERGENCE_LAWS["constant"](d, np.array([0.01]))) == [0.01, 0.01]


def test_lead_point_geometry() -> None:
    # Evader at the origin heading +y; pursuer 10 m away: the aim is 5 m ahead.
    ax, ay = lead_point(
        np.array([0.0]),
        np.array([0.0]),
        np.array([math.pi / 2]),
        np.array([6.0]),
        np.array([8.0]),
        np.array([0.5]),
    )
    assert abs(ax[0]) < 1e-12 and ay[0] == 5.0
    evader = Unicycle(np.array([0.0]), np.array([0.0]), np.array([0.0]), np.array([4.0]))
    th = lead_point_heading(evader, np.array([20.0]), np.array([0.0]), np.array([0.5]))
    assert th[0] == math.pi  # head-on: aim at (10, 0) from (20, 0)
    th = lead_point_heading(evader, np.array([0.0]), np.array([-4.0]), np.array([0.4]))
    assert math.isclose(th[0], math.atan2(4.0, 1.6))
