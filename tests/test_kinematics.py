"""Physics of the unicycle step: closed forms and invariants."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from aacas.core.kinematics import Unicycle, euler_step, heading_rate, wrap_angle, wrap_near


def test_constant_turn_rate_traces_circle_of_radius_v_over_u() -> None:
    v = np.array([4.0, 2.0, 7.0])
    u = np.array([0.8, 2.0, -1.5])
    s = Unicycle.at(np.zeros(3), np.zeros(3), np.zeros(3), v)
    dt = 1e-4
    xs, ys = [s.x], [s.y]
    for _ in range(int(2 * math.pi / 0.8 / dt)):  # one full turn of the slowest
        s = euler_step(s, u, dt)
        xs.append(s.x)
        ys.append(s.y)
    x = np.array(xs)
    y = np.array(ys)
    # Centre of the circle for a start at the origin heading +x: (0, v/u).
    r = np.abs(v / u)
    cy = v / u
    dist = np.hypot(x, y - cy)
    # Euler drifts outward by O(v dt) per turn: the radius holds to 1e-3 relative.
    assert np.all(np.abs(dist / r - 1.0) < 1e-3)


def test_position_advances_with_old_heading() -> None:
    s = Unicycle.at(np.zeros(1), np.zeros(1), np.zeros(1), np.array([3.0]))
    n = euler_step(s, np.array([10.0]), 0.1)
    assert n.x[0] == 3.0 * 0.1 and n.y[0] == 0.0
    assert n.heading[0] == 1.0


def test_wrap_matches_original_rule_at_branch_points() -> None:
    a = np.array([math.pi, -math.pi, 3 * math.pi, 0.0, 2 * math.pi])
    w = wrap_angle(a)
    assert w[0] == -math.pi and w[1] == -math.pi
    assert np.all((w >= -math.pi) & (w < math.pi))


@settings(max_examples=200, deadline=None)
@given(
    st.lists(st.floats(-1e3, 1e3), min_size=1, max_size=20),
    st.floats(0.001, 0.1),
    st.floats(-50, 50),
)
def test_headings_stay_wrapped(headings: list[float], dt: float, u: float) -> None:
    h = np.array(headings)
    s = Unicycle.at(np.zeros_like(h), np.zeros_like(h), wrap_angle(h), np.ones_like(h))
    for _ in range(5):
        s = euler_step(s, np.full_like(h, u), dt)
        assert np.all((s.heading >= -math.pi) & (s.heading < math.pi))
        assert np.all(np.isfinite(s.x))


def test_heading_rate_takes_the_short_way_and_clips() -> None:
    desired = np.array([math.pi - 0.1, 0.5])
    heading = np.array([-math.pi + 0.1, 0.0])
    u = heading_rate(desired, heading, 2.0)
    assert u[0] < 0 and abs(u[0] + 0.4) < 1e-12
    assert heading_rate(desired, heading, 2.0, np.array([0.3, 0.3]))[1] == 0.3


def test_fast_wrap_is_bit_for_bit_the_mod_rule() -> None:
    rng = np.random.default_rng(3)
    a = np.concatenate(
        [
            rng.uniform(-2 * math.pi, 2 * math.pi, 100_000),
            np.array([-2 * math.pi, -math.pi, math.pi, 2 * math.pi, 0.0, -0.0]),
            -math.pi + np.array([-1e-300, -1e-17, 1e-17, 2 * math.pi - 1e-16]),
            math.pi + np.array([-1e-16, 1e-16, -2 * math.pi - 1e-16]),
            np.nextafter(math.pi, 0) + np.array([0.0, -2 * math.pi]),
        ]
    )
    assert np.array_equal(wrap_near(a), wrap_angle(a))
    assert np.array_equal(np.signbit(wrap_near(a)), np.signbit(wrap_angle(a)))
