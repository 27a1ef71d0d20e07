"""The velocity-obstacle filter (``evader.filter.kind = "velocity_obstacle"``).

Checked against things known without its code: the first contact time against a fine
sampling of the relative motion, the half-angle ``asin(R / d)`` of the cone of a static
obstacle dead ahead, a plain scalar re-implementation of the choice, and the separation
it promises against constant-velocity obstacles with the collision radius far below
the radius it keeps clear (so that no episode ends for reaching it).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

import aacas
from aacas.components.filters.velocity_obstacle import time_to_collision
from aacas.core.schema import Outcome
from aacas.scenario.build import build_setup

R = 2.0


class GoHome(aacas.Evader):
    """Steers straight for its goal and avoids nothing (the filter's nominal command)."""

    kind = "go_home"

    def command(self, view: Any, params: Any, memory: Any) -> tuple[np.ndarray, Any]:
        return np.arctan2(view.goal.dy, view.goal.dx), memory


def _go_home(setup: Any) -> Any:
    return dataclasses.replace(setup, evader=dataclasses.replace(setup.evader, component=GoHome()))


@settings(max_examples=300, deadline=None)
@given(
    st.floats(-20, 20),
    st.floats(-20, 20),
    st.floats(-8, 8),
    st.floats(-8, 8),
    st.floats(0.5, 4.0),
)
def test_the_first_contact_is_the_sampled_one(
    dx: float, dy: float, vx: float, vy: float, r: float
) -> None:
    t = float(
        time_to_collision(np.array(dx), np.array(dy), np.array(vx), np.array(vy), np.array(r))
    )
    ts = np.linspace(0.0, 30.0, 300_001)
    inside = np.hypot(dx + vx * ts, dy + vy * ts) < r
    if abs(math.hypot(dx, dy) - r) <= 1e-12 * r:
        # on the circle, rounding decides: inside now, never, or where the motion
        # crosses the circle (a slow start takes long to leave a rounding error)
        on = math.isfinite(t) and abs(math.hypot(dx + vx * t, dy + vy * t) - r) <= 1e-9 * r
        assert t == 0.0 or math.isinf(t) or on
    elif math.hypot(dx, dy) <= r:
        assert t == 0.0
    elif not inside.any():
        # a miss, or a contact after the sampled span, or a graze between samples
        assert math.isinf(t) or t > 30.0 - 1e-3 or abs(_closest(dx, dy, vx, vy) - r) < 1e-3
    else:
        assert abs(t - ts[np.argmax(inside)]) <= 2e-4 + 1e-6 * t


def _closest(dx: float, dy: float, vx: float, vy: float) -> float:
    a = vx * vx + vy * vy
    t = max(0.0, -(dx * vx + dy * vy) / a) if a > 0 else 0.0
    return math.hypot(dx + vx * t, dy + vy * t)


def _reference(u_nom, heading, speed, obstacles, *, radius, bound, horizon, dt, m):  # type: ignore[no-untyped-def]
    """The filter's choice written out with ``math`` only (no shared code)."""
    best = None
    for c in range(m + 1):
        u = u_nom if c == 0 else -bound + 2.0 * bound * ((c - 1) / (m - 1))
        th = heading + u * dt
        vx, vy = speed * math.cos(th), speed * math.sin(th)
        first = math.inf
        for dx, dy, ovx, ovy in obstacles:  # D = p_e - p_o
            rvx, rvy = vx - ovx, vy - ovy
            if dx * dx + dy * dy <= radius * radius:
                first = 0.0
                continue
            # smallest t >= 0 with |D + Dv t| = R
            a = rvx * rvx + rvy * rvy
            b = dx * rvx + dy * rvy
            disc = b * b - a * (dx * dx + dy * dy - radius * radius)
            if b < 0 and disc > 0:
                first = min(first, (-b - math.sqrt(disc)) / a)
        safe = first > horizon
        key = (0, abs(u - u_nom)) if safe else (1, -first, abs(u - u_nom))
        if best is None or key < best[0]:
            best = (key, u, not safe)
    assert best is not None
    return best[1], best[2]


def _scenario(**flt: object) -> aacas.Scenario:
    return aacas.Scenario.from_dict(
        {
            "t_max": 12.0,
            "collision_radius": 0.01,
            "evader": {
                "kind": "straight",
                "goal_x": 30.0,
                "u_max": 1.5,
                "filter": {"kind": "velocity_obstacle", "radius": R, **flt},
            },
            "pursuers": [],
            "obstacles": [
                {"coeffs_x": [15.0, -1.0], "coeffs_y": [2.0, 0.0]},
                {"coeffs_x": [25.0, 0.0], "coeffs_y": [-6.0, 1.0]},
            ],
        }
    )


def _starts(n: int, seed: int) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    out = {"evader.heading": rng.uniform(-0.3, 0.3, n)}
    for k in range(2):
        speed = rng.uniform(0.0, 2.5, n)
        angle = rng.uniform(-math.pi, math.pi, n)
        out[f"obstacles[{k}].coeffs_x[0]"] = rng.uniform(8.0, 30.0, n)
        out[f"obstacles[{k}].coeffs_y[0]"] = rng.uniform(-8.0, 8.0, n)
        out[f"obstacles[{k}].coeffs_x[1]"] = speed * np.cos(angle)
        out[f"obstacles[{k}].coeffs_y[1]"] = speed * np.sin(angle)
    return out


def test_the_batched_form_equals_the_scalar_reference() -> None:
    from aacas.components.base import Obstacles, component
    from aacas.components.filters.base import FilterView
    from aacas.core.kinematics import Unicycle

    rng = np.random.default_rng(3)
    n, k, m = 2000, 2, 9
    e = Unicycle.at(np.zeros(n), np.zeros(n), rng.uniform(-math.pi, math.pi, n), np.full(n, 4.0))
    ex, ey = rng.uniform(-15, 15, (n, k)), rng.uniform(-15, 15, (n, k))
    vx, vy = rng.uniform(-3, 3, (n, k)), rng.uniform(-3, 3, (n, k))
    d2 = ex * ex + ey * ey
    obs = Obstacles(ex, ey, d2, np.sqrt(d2), vx, vy, np.hypot(vx, vy))
    u_nom = rng.uniform(-1.5, 1.5, n)
    params = {
        "radius": np.full(n, R),
        "bound": np.full(n, 1.5),
        "horizon": rng.uniform(1.0, 6.0, n),
        "dt": np.full(n, 0.1),
        "candidates": np.full(n, float(m)),
    }
    view = FilterView(u_nom, e, obs, (np.zeros((n, k)), np.zeros((n, k))), None)
    u, bad = component("filter", "velocity_obstacle").apply(view, params, {})
    want = [
        _reference(u_nom[i], e.heading[i], 4.0, list(zip(ex[i], ey[i], vx[i], vy[i], strict=True)),
                   radius=R, bound=1.5, horizon=params["horizon"][i], dt=0.1, m=m)
        for i in range(n)
    ]  # fmt: skip
    np.testing.assert_array_equal(u, [w[0] for w in want])
    np.testing.assert_array_equal(bad, [w[1] for w in want])
    assert 0 < bad.sum() < n and (u != u_nom).sum() > n // 20  # every branch is taken


def test_a_static_obstacle_dead_ahead_is_passed_at_the_cone_half_angle() -> None:
    # Obstacle at distance d ahead: headings within asin(R / d) of it collide.
    from aacas.components.base import Obstacles, component
    from aacas.components.filters.base import FilterView
    from aacas.core.kinematics import Unicycle

    d = np.linspace(2.5, 30.0, 200)
    n, m, dt, w = len(d), 61, 0.1, 1.5
    e = Unicycle.at(np.zeros(n), np.zeros(n), np.zeros(n), np.full(n, 4.0))
    zero = np.zeros((n, 1))
    obs = Obstacles(-d[:, None], zero, d[:, None] ** 2, d[:, None], zero, zero, zero)
    params = {"radius": np.full(n, R), "bound": np.full(n, w), "horizon": np.full(n, 1e3),
              "dt": np.full(n, dt), "candidates": np.full(n, float(m))}  # fmt: skip
    view = FilterView(np.zeros(n), e, obs, (zero, zero), None)
    u, bad = component("filter", "velocity_obstacle").apply(view, params, {})
    beta = np.arcsin(R / d)
    cands = -w + 2.0 * w * (np.arange(m) / (m - 1))
    for i in range(n):
        safe = np.abs(cands * dt) > beta[i] + 1e-12
        if not safe.any():  # the cone is wider than one step's turn
            assert bad[i]
            continue
        assert not bad[i]
        # the smallest turn out of the cone, the right-hand one of a tie
        assert u[i] == cands[safe][np.argmin(np.abs(cands[safe]))]
    assert (~bad).sum() > n // 2 and bad.sum() > 0


def test_it_keeps_clear_of_constant_velocity_obstacles_when_feasible() -> None:
    over = _starts(1500, seed=5)
    sc = _scenario()
    out = aacas.simulate(_go_home(build_setup(sc, over)), engine="numpy")
    feasible = out.filter_infeasible_steps == 0
    assert feasible.sum() >= 1000
    # the evader flies the velocity checked a step earlier: R - one step at 6.5 m/s
    assert out.min_separation[feasible].min() >= R - 6.5 * sc.dt
    assert (out.outcome == Outcome.GOAL).sum() > len(out.outcome) // 2  # it still gets home
    # without the filter the same starts come inside R (the test can fail)
    bare = aacas.simulate(_go_home(build_setup(sc.with_values({"evader.filter": None}), over)))
    assert (bare.min_separation < R - 6.5 * sc.dt).sum() > 100


def test_the_engines_agree() -> None:
    over = _starts(400, seed=8)
    rng = np.random.default_rng(8)
    over["evader.filter.horizon"] = rng.uniform(1.0, 6.0, 400)
    over["wind_x"] = rng.uniform(-0.5, 0.5, 400)
    setup = build_setup(_scenario(), over)
    assert aacas.engines.resolve("auto", setup) == "numba"
    a = aacas.simulate(setup, engine="numpy")
    b = aacas.simulate(setup, engine="numba")
    assert a.filter_infeasible_steps.any()
    np.testing.assert_array_equal(a.outcome, b.outcome)
    np.testing.assert_array_equal(a.steps, b.steps)
    np.testing.assert_array_equal(a.filter_infeasible_steps, b.filter_infeasible_steps)
    np.testing.assert_allclose(a.min_separation, b.min_separation, atol=1e-6)
