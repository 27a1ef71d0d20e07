"""The velocity-obstacle evader (``evader.kind = "velocity_obstacle"``).

Checked against what is known without its code: the collision cone in its angle form
(a relative velocity within ``asin(R / |D|)`` of the line of sight, closing), a plain
``math`` re-implementation of the choice (truncation, inside the disc, the fallback),
the protected radius kept against one constant-velocity intruder, and parity of the
two engines (``aacas.check_component``).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

import aacas
from aacas.components.agents.velocity_obstacle import (
    VelocityObstacleEvader,
    grid,
    vo_heading,
)
from aacas.components.base import EvaderView, Goal, Obstacles, component
from aacas.components.filters.velocity_obstacle import VelocityObstacle
from aacas.core.kinematics import Unicycle
from aacas.core.schema import Outcome
from aacas.scenario.build import build_setup

N = 36  # grid headings in the direct tests


def _view(goal: tuple[float, float], obstacles: list[tuple[float, ...]], speed: float = 4.0) -> Any:
    """One row: the evader at the origin, ``obstacles`` as ``(ex, ey, vx, vy)`` each."""
    k = len(obstacles)
    a = np.array(obstacles, dtype=float).reshape(k, 4)
    ex, ey, vx, vy = (a[None, :, c] for c in range(4))
    d2 = ex * ex + ey * ey
    gx, gy = np.array([goal[0]]), np.array([goal[1]])
    c, s = grid(N)
    return EvaderView(
        agent=Unicycle.at(np.zeros(1), np.zeros(1), np.zeros(1), np.full(1, speed)),
        goal=Goal(gx, gy, np.hypot(gx, gy)),
        obstacles=Obstacles(ex, ey, d2, np.sqrt(d2), vx, vy, np.hypot(vx, vy)),
        t=np.zeros(1),
        rng=None,  # type: ignore[arg-type]
        tables={"cos": c, "sin": s},
    )


def _candidates(gx: float, gy: float) -> list[float]:
    """The goal direction, then the grid headings ``2 pi j / N``."""
    return [math.atan2(gy, gx)] + [2.0 * math.pi * j / N for j in range(N)]


def _in_cone_angle(theta: float, speed: float, ob: tuple[float, ...], r: float) -> float:
    """Signed margin (rad) of the angle form: > 0 inside the untruncated cone, < 0 outside.

    ``w = v_e - v_o`` is inside iff it closes on the obstacle and its angle to the line
    of sight ``-D`` is below the half-angle ``asin(R / |D|)`` (``|D| > R``).
    """
    ex, ey, vx, vy = ob
    wx, wy = speed * math.cos(theta) - vx, speed * math.sin(theta) - vy
    lx, ly = -ex, -ey  # line of sight, evader to obstacle
    if wx * lx + wy * ly <= 0.0:
        return -1.0  # not closing
    angle = math.atan2(abs(wx * ly - wy * lx), wx * lx + wy * ly)
    return math.asin(r / math.hypot(ex, ey)) - angle


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def test_the_evader_and_the_filter_of_the_same_name_are_apart() -> None:
    assert type(component("evader", "velocity_obstacle")) is VelocityObstacleEvader
    assert type(component("filter", "velocity_obstacle")) is VelocityObstacle
    assert VelocityObstacleEvader.Config is not VelocityObstacle.Config
    sc = aacas.Scenario.from_dict(
        {"evader": {"kind": "velocity_obstacle", "filter": {"kind": "velocity_obstacle"}}}
    )
    assert sc.evader.kind == "velocity_obstacle" and sc.evader.filter.kind == "velocity_obstacle"
    assert aacas.engines.resolve("auto", build_setup(sc)) == "numba"


obstacle = st.tuples(
    st.floats(-25, 25), st.floats(-25, 25), st.floats(-3.5, 3.5), st.floats(-3.5, 3.5)
)


@settings(max_examples=300, deadline=None)
@given(
    st.floats(-math.pi, math.pi),
    st.lists(obstacle, min_size=1, max_size=3),
    st.floats(0.5, 4.0),
)
def test_the_chosen_heading_is_outside_every_cone_when_one_is_free(
    goal: float, obstacles: list[tuple[float, ...]], r: float
) -> None:
    assume(all(math.hypot(o[0], o[1]) > r * 1.001 for o in obstacles))
    gx, gy = 20.0 * math.cos(goal), 20.0 * math.sin(goal)
    margins = [max(_in_cone_angle(th, 4.0, o, r) for o in obstacles) for th in _candidates(gx, gy)]
    assume(all(abs(m) > 1e-7 for m in margins))  # no candidate on a cone's edge
    params = {"radius": np.array([r]), "horizon": np.array([np.finfo(float).max])}
    chosen = float(vo_heading(_view((gx, gy), obstacles), params)[0])
    free = [th for th, m in zip(_candidates(gx, gy), margins, strict=True) if m < 0.0]
    if not free:
        return
    assert max(_in_cone_angle(chosen, 4.0, o, r) for o in obstacles) < 0.0
    # ... and it is the free candidate nearest the goal direction
    nearest = min(abs(_wrap(th - goal)) for th in free)
    assert abs(abs(_wrap(chosen - goal)) - nearest) < 1e-9


def _reference(
    goal: tuple[float, float], obstacles: list[tuple[float, ...]], r: float, h: float
) -> float:
    """The choice written out with ``math`` only, from the definitions (no shared code)."""
    gx, gy = goal
    g = math.atan2(gy, gx)
    best: tuple[Any, ...] | None = None
    for j, th in enumerate(_candidates(gx, gy)):
        wxs = [(4.0 * math.cos(th) - o[2], 4.0 * math.sin(th) - o[3]) for o in obstacles]
        first = math.inf
        for (ex, ey, _, _), (wx, wy) in zip(obstacles, wxs, strict=True):
            closing = ex * wx + ey * wy < 0.0
            if ex * ex + ey * ey <= r * r:
                t = 0.0 if closing else math.inf  # inside: the half-plane of closing w
            else:
                # smallest t >= 0 with |D + w t| = R, if the ray meets the disc
                a, b = wx * wx + wy * wy, ex * wx + ey * wy
                disc = b * b - a * (ex * ex + ey * ey - r * r)
                t = (-b - math.sqrt(disc)) / a if closing and disc > 0.0 else math.inf
            first = min(first, t)
        near = 0.0 if j == 0 else abs(_wrap(th - g))
        key = (0, near, j) if first > h else (1, -first, near, j)
        if best is None or key < best[0]:
            best = (key, th)
    assert best is not None
    return float(best[1])


def test_the_batched_rule_equals_a_scalar_reference() -> None:
    rng = np.random.default_rng(11)
    n, k = 1500, 2
    ang = rng.uniform(-math.pi, math.pi, n)
    goals = np.stack([20.0 * np.cos(ang), 20.0 * np.sin(ang)], axis=1)
    obs = np.stack(
        [rng.uniform(-12, 12, (n, k)), rng.uniform(-12, 12, (n, k)),
         rng.uniform(-3.5, 3.5, (n, k)), rng.uniform(-3.5, 3.5, (n, k))], axis=2
    )  # fmt: skip
    r = rng.uniform(1.0, 5.0, n)
    h = np.where(rng.uniform(size=n) < 0.3, np.finfo(float).max, rng.uniform(0.5, 6.0, n))
    c, s = grid(N)
    d2 = obs[..., 0] ** 2 + obs[..., 1] ** 2
    view = EvaderView(
        agent=Unicycle.at(np.zeros(n), np.zeros(n), np.zeros(n), np.full(n, 4.0)),
        goal=Goal(goals[:, 0], goals[:, 1], np.hypot(goals[:, 0], goals[:, 1])),
        obstacles=Obstacles(obs[..., 0], obs[..., 1], d2, np.sqrt(d2), obs[..., 2], obs[..., 3],
                            np.hypot(obs[..., 2], obs[..., 3])),
        t=np.zeros(n), rng=None, tables={"cos": c, "sin": s},  # type: ignore[arg-type]
    )  # fmt: skip
    got = vo_heading(view, {"radius": r, "horizon": h})
    want = [_reference(tuple(goals[i]), [tuple(o) for o in obs[i]], r[i], h[i]) for i in range(n)]
    diff = np.abs([_wrap(a - b) for a, b in zip(got, want, strict=True)])
    assert diff.max() < 1e-12
    # every branch is taken: the goal direction, a grid heading, inside a disc, no free one
    goal_dir = np.abs([_wrap(a - b) for a, b in zip(got, ang, strict=True)]) < 1e-12
    inside = (d2 < r[:, None] ** 2).any(axis=1)
    assert 100 < goal_dir.sum() < n - 100 and inside.sum() > 50


Starts = dict[str, np.ndarray]


def _intruder(gain: float, radius: float) -> tuple[aacas.Scenario, Starts, np.ndarray]:
    sc = aacas.Scenario.from_dict(
        {
            "t_max": 12.0,
            "collision_radius": 0.01,
            "evader": {"kind": "velocity_obstacle", "goal_x": 40.0, "radius": radius,
                       "horizon": None, "gain": gain},
            "pursuers": [],
            "obstacles": [{"coeffs_x": [20.0, -2.0], "coeffs_y": [0.0, 0.0]}],
        }
    )  # fmt: skip
    rng = np.random.default_rng(1)
    n = 600
    d, b = rng.uniform(3.0, 25.0, n), rng.uniform(-math.pi, math.pi, n)
    sp, ang = rng.uniform(0.0, 3.0, n), rng.uniform(-math.pi, math.pi, n)
    over = {
        "obstacles[0].coeffs_x[0]": d * np.cos(b),
        "obstacles[0].coeffs_y[0]": d * np.sin(b),
        "obstacles[0].coeffs_x[1]": sp * np.cos(ang),
        "obstacles[0].coeffs_y[1]": sp * np.sin(ang),
    }
    return sc, over, d


def test_it_keeps_the_protected_radius_from_a_constant_velocity_intruder() -> None:
    # One intruder at 0 to 3 m/s in any direction, starting 3 to 25 m away; the evader
    # (4 m/s) heads for (40, 0). Measured: with gain 20 (turns within ~0.1 s) it keeps
    # R = 3 m to 1e-3 m from every start 4 m or more away; with the default gain 2 (a
    # time constant of 0.5 s, closing up to 7 m/s meanwhile) from every start 8 m away.
    r, slack = 3.0, 7.0 * 0.01  # one step at the largest closing speed
    for gain, far in ((20.0, 4.0), (2.0, 8.0)):
        sc, over, d = _intruder(gain, r)
        out = aacas.simulate(build_setup(sc, over), engine="numpy")
        assert (out.outcome == Outcome.GOAL).all()
        assert out.min_separation[d >= far].min() >= r - slack
    # the test can fail: with a tiny protected radius it passes far closer
    sc, over, d = _intruder(20.0, 0.1)
    out = aacas.simulate(build_setup(sc, over), engine="numpy")
    assert (out.min_separation[d >= 4.0] < r - slack).sum() > 30


def test_both_engines_agree() -> None:
    report = aacas.check_component(VelocityObstacleEvader, episodes=64)
    assert report.engines == ["numpy", "numba"] and not report.problems


# ---- the decision period --------------------------------------------------------------------
def _circling(k: int, dt: float) -> tuple[float, ...]:
    """A still intruder 6 m away whose bearing sweeps past the goal's at 4 rad/s, step by
    step: the bare choice (the free heading nearest the goal) changes every few steps."""
    b = math.atan2(5.0, 20.0) - 1.2 + 4.0 * k * dt
    return (-6.0 * math.cos(b), -6.0 * math.sin(b), 0.0, 0.0)


def _decision_steps(period: float, dt: float, steps: int) -> list[int]:
    """The steps that decide, from the definition (in whole steps: clocks are sums of steps)."""
    out: list[int] = []
    for k in range(steps):
        if not out or (k - out[-1]) * dt >= period - 1e-12:
            out.append(k)
    return out


def _fly_period(period: float, steps: int = 60, dt: float = 0.01) -> tuple[list[float], ...]:
    """The component's headings with ``period`` and the bare rule's, step by step."""
    ev = VelocityObstacleEvader()
    memory = ev.memory(1, 1)
    params = {"radius": np.array([5.0]), "horizon": np.array([5.0]), "period": np.array([period])}
    got, bare = [], []
    t = 0.0
    for k in range(steps):
        view = _view((20.0, 5.0), [_circling(k, dt)])
        view = EvaderView(
            view.agent, view.goal, view.obstacles, np.array([t]), view.rng, view.tables
        )
        heading, memory = ev.command(view, params, memory)
        got.append(float(heading[0]))
        bare.append(float(vo_heading(view, params)[0]))
        t += dt
    return got, bare


def test_period_zero_is_the_every_step_rule() -> None:
    got, bare = _fly_period(0.0)
    assert got == bare  # bit for bit
    assert len(set(bare)) > 10  # the choice does change from step to step


def test_a_period_holds_the_heading_between_decisions() -> None:
    for period in (0.035, 0.1):
        got, bare = _fly_period(period)
        decide = _decision_steps(period, 0.01, len(bare))
        assert decide[:3] == ([0, 4, 8] if period == 0.035 else [0, 10, 20])
        want = [bare[max(d for d in decide if d <= k)] for k in range(len(bare))]
        assert got == want
        assert got != bare  # holding matters here


@pytest.mark.parametrize("period", [0.0, 0.035])
def test_both_engines_agree_at_other_periods(period: float) -> None:
    report = aacas.check_component(
        VelocityObstacleEvader, episodes=64, overrides={"evader.period": period}
    )
    assert report.engines == ["numpy", "numba"] and not report.problems
