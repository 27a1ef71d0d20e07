"""The potential-field evader (``evader.kind = "potential_field"``), Khatib 1986.

Checked against things known without its code: the force is minus the gradient of the
potential (central finite differences of a plain-``math`` potential); with an agent on
the line from the evader to its goal the force lies along the line and vanishes at the
closed-form equilibrium (Cardano's root for the conic attraction, a bisection for the
quadratic one); the heading turns with the world and mirrors with it; a plain-``math``
re-implementation gives the same headings on random views; the position test mirrors
about the x axis; and the two engines agree.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import aacas
from aacas.components.agents.potential_field import (
    PotentialField,
    attraction,
    potential_field_heading,
    repulsion,
)
from aacas.components.base import EvaderView, Goal, Obstacles
from aacas.core.kinematics import Unicycle


# ---- the scalar oracles ------------------------------------------------------------------
def potential(
    x: float,
    y: float,
    goal: tuple[float, float],
    agents: list[tuple[float, float]],
    k_att: float,
    k_rep: float,
    rho0: float,
    quadratic: bool,
) -> float:
    """``U = U_att + sum U_rep`` (u) at ``(x, y)``, from Khatib's definition."""
    d = math.hypot(goal[0] - x, goal[1] - y)
    u = 0.5 * k_att * d * d if quadratic else k_att * d
    for ax, ay in agents:
        rho = math.hypot(x - ax, y - ay)
        if rho <= rho0:
            u += 0.5 * k_rep * (1.0 / rho - 1.0 / rho0) ** 2
    return u


def force_oracle(
    x: float,
    y: float,
    goal: tuple[float, float],
    agents: list[tuple[float, float]],
    k_att: float,
    k_rep: float,
    rho0: float,
    quadratic: bool,
) -> tuple[float, float]:
    """``F = -grad U`` (u/m), written out."""
    gx, gy = goal[0] - x, goal[1] - y
    gd = math.hypot(gx, gy)
    n = 1.0 if quadratic or gd == 0.0 else gd
    fx, fy = k_att * gx / n, k_att * gy / n
    for ax, ay in agents:
        ex, ey = x - ax, y - ay
        rho = math.hypot(ex, ey)
        if 0.0 < rho <= rho0:
            c = k_rep * (1.0 / rho - 1.0 / rho0) / rho**2
            fx, fy = fx + c * ex / rho, fy + c * ey / rho
    return fx, fy


def heading_oracle(h: float, force: tuple[float, float]) -> float:
    """The desired heading: the force's direction, the current heading for no force."""
    if force == (0.0, 0.0):
        return math.atan2(math.sin(h), math.cos(h))
    return math.atan2(force[1], force[0])


def _force(
    x: np.ndarray,
    y: np.ndarray,
    goal: tuple[float, float],
    agents: list[tuple[float, float]],
    k_att: float,
    k_rep: float,
    rho0: float,
    quadratic: bool,
) -> tuple[np.ndarray, np.ndarray]:
    """The module's force (its ``attraction`` and ``repulsion``) at many points."""
    gx, gy = goal[0] - x, goal[1] - y
    fx, fy = attraction(gx, gy, np.hypot(gx, gy), np.asarray(k_att), np.asarray(float(quadratic)))
    for ax, ay in agents:
        ex, ey = x - ax, y - ay
        rx, ry = repulsion(ex, ey, np.hypot(ex, ey), np.asarray(k_rep), np.asarray(rho0))
        fx, fy = fx + rx, fy + ry
    return fx, fy


@pytest.mark.parametrize("quadratic", [False, True])
def test_the_force_is_minus_the_gradient_of_the_potential(quadratic: bool) -> None:
    rng = np.random.default_rng(5)
    goal = (20.0, 3.0)
    agents = [(8.0, 1.0), (11.0, -2.0), (5.0, 6.0)]
    k_att, k_rep, rho0 = 1.3, 120.0, 7.0
    x, y = rng.uniform(-2.0, 22.0, 4000), rng.uniform(-8.0, 10.0, 4000)
    # away from the agents (|U| large) and the goal (the conic potential's kink)
    far = np.ones(len(x), dtype=bool)
    for ax, ay in [*agents, goal]:
        far &= np.hypot(x - ax, y - ay) > 0.5
    x, y = x[far], y[far]
    fx, fy = _force(x, y, goal, agents, k_att, k_rep, rho0, quadratic)
    h = 1e-6
    for j in range(len(x)):

        def u(px: float, py: float) -> float:
            return potential(px, py, goal, agents, k_att, k_rep, rho0, quadratic)

        gx = (u(x[j] + h, y[j]) - u(x[j] - h, y[j])) / (2 * h)
        gy = (u(x[j], y[j] + h) - u(x[j], y[j] - h)) / (2 * h)
        scale = 1.0 + math.hypot(gx, gy)
        assert abs(fx[j] + gx) < 1e-5 * scale and abs(fy[j] + gy) < 1e-5 * scale
    # points inside some agent's influence radius were tested, and outside every one
    inside = np.zeros(len(x), dtype=bool)
    for ax, ay in agents:
        inside |= np.hypot(x - ax, y - ay) <= rho0
    assert inside.sum() > 500 and (~inside).sum() > 500


def _cardano(k_att: float, k_rep: float, rho0: float) -> float:
    """The root of ``k_att = k_rep (1/rho - 1/rho0) / rho^2``: ``rho^3 + p rho + q = 0``."""
    p, q = k_rep / (k_att * rho0), -k_rep / k_att
    s = math.sqrt(q * q / 4 + p**3 / 27)
    return math.cbrt(-q / 2 + s) + math.cbrt(-q / 2 - s)


def _bisect(f: object, lo: float, hi: float) -> float:
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if (f(lo) > 0) == (f(mid) > 0):  # type: ignore[operator]
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


@pytest.mark.parametrize(("k_att", "k_rep", "rho0"), [(1.0, 200.0, 10.0), (2.0, 30.0, 5.0)])
def test_on_the_line_to_the_goal_the_force_vanishes_at_the_closed_form_equilibrium(
    k_att: float, k_rep: float, rho0: float
) -> None:
    goal, b = (30.0, 0.0), 15.0  # the agent at (b, 0), the goal beyond it
    x = np.linspace(b - rho0 - 2.0, b - 0.2, 2001)
    for quadratic in (False, True):
        fx, fy = _force(x, np.zeros_like(x), goal, [(b, 0.0)], k_att, k_rep, rho0, quadratic)
        assert np.all(fy == 0.0)  # along the line
        if quadratic:
            # k_att (G - b + rho) = k_rep (1/rho - 1/rho0) / rho^2, rho in (0, rho0)
            def gap(r: float) -> float:
                return k_rep * (1 / r - 1 / rho0) / r**2 - k_att * (goal[0] - b + r)

            rho = _bisect(gap, 1e-3, rho0)
        else:
            rho = _cardano(k_att, k_rep, rho0)
            assert k_rep * (1 / rho - 1 / rho0) / rho**2 == pytest.approx(k_att, rel=1e-12)
        x_eq = b - rho
        # toward the goal before it, away from it after: one sign change, at x_eq
        change = x[np.flatnonzero(np.diff(np.sign(fx)) != 0)]
        assert len(change) == 1 and abs(change[0] - x_eq) <= x[1] - x[0]
        at = _force(np.array([x_eq]), np.zeros(1), goal, [(b, 0.0)], k_att, k_rep, rho0, quadratic)
        assert abs(float(at[0][0])) < 1e-9 * k_att * max(1.0, goal[0])


def _view(rng: np.random.Generator, b: int, k: int) -> tuple[EvaderView, dict[str, np.ndarray]]:
    x, y = rng.uniform(-5, 5, b), rng.uniform(-5, 5, b)
    h = rng.uniform(-math.pi, math.pi, b)
    gx, gy = rng.uniform(-30, 30, b), rng.uniform(-30, 30, b)
    ex, ey = rng.uniform(-12, 12, (b, k)), rng.uniform(-12, 12, (b, k))
    view = EvaderView(
        agent=Unicycle.at(x, y, h, np.full(b, 4.0)),
        goal=Goal(gx - x, gy - y, np.hypot(gx - x, gy - y)),
        obstacles=Obstacles(
            ex, ey, ex * ex + ey * ey, np.sqrt(ex * ex + ey * ey), ex * 0, ey * 0, ex * 0
        ),
        t=np.zeros(b),
        rng=None,  # type: ignore[arg-type]  # the rule draws nothing
    )
    params = {
        "k_att": rng.uniform(0.2, 3.0, b),
        "k_rep": rng.uniform(0.0, 400.0, b),
        "rho0": rng.uniform(2.0, 12.0, b),
        "quadratic": (rng.random(b) < 0.5).astype(float),
    }
    return view, params


def test_the_heading_is_the_scalar_oracles_on_random_views() -> None:
    rng = np.random.default_rng(6)
    view, p = _view(rng, 3000, 3)
    got = potential_field_heading(view, p)
    a, o = view.agent, view.obstacles
    want = []
    for j in range(len(got)):
        x, y = a.x[j], a.y[j]
        agents = [(x - o.ex[j, q], y - o.ey[j, q]) for q in range(3)]
        goal = (x + view.goal.dx[j], y + view.goal.dy[j])
        f = force_oracle(
            x, y, goal, agents, p["k_att"][j], p["k_rep"][j], p["rho0"][j], bool(p["quadratic"][j])
        )
        want.append(heading_oracle(a.heading[j], f))
    diff = np.abs(np.angle(np.exp(1j * (got - np.array(want)))))
    assert diff.max() < 1e-9
    # repulsion turned the heading more than 0.1 rad off the goal's in a fifth of them
    goal_dir = np.arctan2(view.goal.dy, view.goal.dx)
    assert (np.abs(np.angle(np.exp(1j * (got - goal_dir)))) > 0.1).mean() > 0.2


def test_no_force_keeps_the_heading_and_nobody_near_heads_for_the_goal() -> None:
    # The goal 10 m ahead along +x, an agent 1 m ahead, exact numbers: conic k_att = 1,
    # rho0 = 2, rho = 1, k_rep = 2: the push k_rep (1 - 1/2) / 1 = 1 cancels the pull.
    h = np.array([0.7])
    view = EvaderView(
        agent=Unicycle.at(np.zeros(1), np.zeros(1), h, np.full(1, 4.0)),
        goal=Goal(np.array([10.0]), np.zeros(1), np.array([10.0])),
        obstacles=Obstacles(*(np.array([[v]]) for v in (-1.0, 0.0, 1.0, 1.0, 0.0, 0.0, 0.0))),
        t=np.zeros(1),
        rng=None,  # type: ignore[arg-type]
    )
    p = {"k_att": np.ones(1), "k_rep": np.full(1, 2.0), "rho0": np.full(1, 2.0)}
    p["quadratic"] = np.zeros(1)
    assert potential_field_heading(view, p)[0] == pytest.approx(0.7, abs=1e-15)
    p["rho0"] = np.full(1, 0.5)  # out of range: the goal's direction
    assert potential_field_heading(view, p)[0] == 0.0


def test_the_heading_turns_with_the_world_and_mirrors_with_it() -> None:
    rng = np.random.default_rng(7)
    view, p = _view(rng, 2000, 2)
    base = potential_field_heading(view, p)
    a, g, o = view.agent, view.goal, view.obstacles

    def moved(c: float, s: float, flip: float) -> EvaderView:
        def rot(vx: np.ndarray, vy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            return c * vx - s * flip * vy, s * vx + c * flip * vy

        gx, gy = rot(g.dx, g.dy)
        ex, ey = rot(o.ex, o.ey)
        hx, hy = rot(a.cos, a.sin)
        return EvaderView(
            agent=Unicycle.at(a.x, a.y, np.arctan2(hy, hx), a.speed),
            goal=Goal(gx, gy, g.distance),
            obstacles=Obstacles(ex, ey, o.distance_sq, o.distance, o.vx, o.vy, o.speed),
            t=view.t,
            rng=None,  # type: ignore[arg-type]
        )

    for alpha in (0.3, -2.0, math.pi / 2):
        got = potential_field_heading(moved(math.cos(alpha), math.sin(alpha), 1.0), p)
        assert np.abs(np.angle(np.exp(1j * (got - base - alpha)))).max() < 1e-9
    mirrored = potential_field_heading(moved(1.0, 0.0, -1.0), p)
    assert np.abs(np.angle(np.exp(1j * (mirrored + base)))).max() < 1e-9


# ---- in the game, both engines -----------------------------------------------------------
def _position_test(n: int = 12) -> aacas.GameSetup:
    sc = aacas.Scenario.from_dict(
        {"evader": {"kind": "potential_field"}, "t_max": 8.0}, base=aacas.preset("paper-v1")
    )
    xs, ys = np.meshgrid(np.linspace(0, 20, n), np.linspace(-10, 10, n), indexing="ij")
    xs, ys = xs.ravel(), ys.ravel()
    return aacas.build_setup(
        sc, {"pursuer.x": np.concatenate([xs, xs]), "pursuer.y": np.concatenate([ys, -ys])}
    )


def test_the_position_test_mirrors_about_the_x_axis() -> None:
    res = aacas.simulate(_position_test(), engine="numpy")
    half = len(res.outcome) // 2
    for name in ("outcome", "steps", "collided_with"):
        a = getattr(res, name)
        np.testing.assert_array_equal(a[:half], a[half:], err_msg=name)
    np.testing.assert_allclose(res.min_separation[:half], res.min_separation[half:], atol=1e-9)
    assert len(np.unique(res.outcome)) >= 2


def _three() -> aacas.Scenario:
    """The paper's game with two scripted obstacles more (one compiled game for the checks)."""
    return aacas.Scenario.from_dict(
        {
            "evader": {"kind": "potential_field"},
            "obstacles": [
                {"coeffs_x": [15.0, -2.0], "coeffs_y": [6.0, -1.0]},
                {"coeffs_x": [8.0, 0.0], "coeffs_y": [-9.0, 2.5]},
            ],
            "t_max": 8.0,
        },
        base=aacas.preset("paper-v1"),
    )


def test_check_component_on_both_engines() -> None:
    report = aacas.check_component(PotentialField, _three())
    assert report.engines == ["numpy", "numba"] and not report.problems


def test_both_engines_agree_with_three_obstacles_and_mixed_parameters() -> None:
    sc = _three()
    n = 400
    rng = np.random.default_rng(8)
    setup = aacas.build_setup(
        sc,
        {
            "pursuer.x": rng.uniform(0, 20, n),
            "pursuer.y": rng.uniform(-10, 10, n),
            "evader.k_rep": rng.uniform(10.0, 400.0, n),
            "evader.rho0": rng.uniform(3.0, 12.0, n),
            "evader.attraction": np.where(rng.random(n) < 0.5, "conic", "quadratic").astype(object),
        },
    )
    a = aacas.simulate(setup, engine="numpy")
    b = aacas.simulate(setup, engine="numba")
    same = (a.outcome == b.outcome) & (a.steps == b.steps)
    assert same.mean() >= 0.98
    assert len(np.unique(a.outcome)) >= 2
    np.testing.assert_allclose(a.min_separation[same], b.min_separation[same], atol=1e-6)


def test_it_is_a_registered_kind_of_a_config() -> None:
    sc = aacas.Scenario.from_dict({"evader": {"kind": "potential_field", "rho0": 8.0}})
    assert type(sc.evader).__name__ == "PotentialFieldConfig" and sc.evader.rho0 == 8.0
    assert aacas.engines.choose("auto", aacas.build_setup(sc)).engine == "numba"
    with pytest.raises(aacas.ConfigError, match="rho0"):
        aacas.Scenario.from_dict({"evader": {"kind": "potential_field", "rho0": -1.0}})
