"""The MPPI evader (``evader.kind = "mppi"``): a sampling MPC of the turn rate.

Checked against what is known without its code: a plain-``math`` rollout of a turn-rate
sequence written from the cost's definition (the cost of every candidate, the softmax
weights and the weighted mean), the cost of the weighted plan against the nominal's on a
fixed head-on case, two invariants (with no noise and nothing around it flies to its
goal; with an intruder on a collision course it keeps more separation than the same
planner without its separation cost, which flies straight into it), and the compiled
rule against the numpy rule on random views (both engines, to 1e-9: their ``sin``,
``cos`` and ``atan2`` differ in the last bits, see ``aacas.core.trig``).

Every simulated game here is the paper's (one lead-point pursuer, no wind), so the
compiled engine builds one kernel for the whole file.
"""

from __future__ import annotations

import math
from typing import Any

import numba as nb
import numpy as np
import pytest

import aacas
import aacas.components.agents.mppi as mppi
from aacas.components.base import EvaderView, Goal, Obstacles
from aacas.core.errors import ConfigError
from aacas.core.kinematics import Unicycle
from aacas.core.random import Randoms, episode_keys
from aacas.core.schema import Outcome

DEFAULTS = {
    name: float(field.default)
    for name, field in mppi.MppiConfig.model_fields.items()
    if name in mppi._PARAMS and field.default is not None
}


def _params(n: int, **over: float) -> dict[str, np.ndarray]:
    values = {**DEFAULTS, "gain": 2.0, **over}
    return {k: np.full(n, float(values[k])) for k in mppi._PARAMS}


def _view(
    x: np.ndarray,
    y: np.ndarray,
    heading: np.ndarray,
    goal: tuple[float, float],
    obs: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]],
    t: np.ndarray,
    keys: np.ndarray,
    step: np.ndarray,
    speed: float = 4.0,
) -> EvaderView:
    n = len(x)
    agent = Unicycle.at(x, y, heading, np.full(n, speed))
    dx, dy = goal[0] - x, goal[1] - y
    ex = np.stack([x - ox for ox, _, _, _ in obs], axis=1) if obs else np.zeros((n, 0))
    ey = np.stack([y - oy for _, oy, _, _ in obs], axis=1) if obs else np.zeros((n, 0))
    vx = np.stack([v for _, _, v, _ in obs], axis=1) if obs else np.zeros((n, 0))
    vy = np.stack([v for _, _, _, v in obs], axis=1) if obs else np.zeros((n, 0))
    d2 = ex * ex + ey * ey
    o = Obstacles(ex, ey, d2, np.sqrt(d2), vx, vy, np.hypot(vx, vy))
    return EvaderView(agent, Goal(dx, dy, np.hypot(dx, dy)), o, t, Randoms(keys, step, 0))


# ---- a plain-math rollout, from the definition -------------------------------------------
def _rollout_cost(
    seq: list[float],
    heading: float,
    speed: float,
    goal: tuple[float, float],
    obs: list[tuple[float, float, float, float]],
    p: dict[str, float],
) -> float:
    """The cost of flying ``seq`` (rad/s, one per plan step) from the origin, with ``math``.

    ``obs``: each obstacle's position relative to the evader and its velocity. Euler steps
    of ``dt_plan`` (position with the old heading), as the engine moves; the cost is
    ``w_goal mean_h |p_h - goal| + sum_h sum_k [w_sep max(0, r_safe - d)^2 + w_col (d <
    r_collide)]`` at the plan times ``(h + 1) dt_plan``.
    """
    x = y = 0.0
    th = heading
    cost = 0.0
    H = len(seq)
    dtp = p["dt_plan"]
    for h, u in enumerate(seq):
        x += speed * math.cos(th) * dtp
        y += speed * math.sin(th) * dtp
        th += u * dtp
        tau = (h + 1) * dtp
        for ox, oy, vx, vy in obs:
            d = math.hypot(x - (ox + vx * tau), y - (oy + vy * tau))
            cost += p["w_sep"] * max(0.0, p["r_safe"] - d) ** 2
            cost += p["w_collision"] if d < p["r_collide"] else 0.0
        cost += p["w_goal"] / H * math.hypot(goal[0] - x, goal[1] - y)
    return cost


HEAD_ON = [(12.0, 0.5, -4.0, 0.0)]  # 12 m ahead, 0.5 m off the path, closing at 4 m/s


def _head_on_view(n: int = 1, step: int = 0) -> EvaderView:
    z = np.zeros(n)
    ox, oy, vx, vy = HEAD_ON[0]
    return _view(
        z,
        z,
        z,
        (20.0, 0.0),
        [(z + ox, z + oy, z + vx, z + vy)],
        z,
        episode_keys(0, np.arange(n)),
        np.full(n, step, dtype=np.int64),
    )


def test_every_candidates_cost_weight_and_the_mean_match_a_plain_rollout() -> None:
    view = _head_on_view(n=3, step=5)
    params = _params(3)
    H = int(DEFAULTS["horizon_steps"])
    nominal = np.tile(np.linspace(-0.5, 0.5, H), (3, 1))
    u, cost, w, mean = mppi.mppi_sequences(view, params, nominal)
    S = int(DEFAULTS["samples"])
    assert u.shape == (3, S + 2, H) and cost.shape == (3, S + 2)
    p = {**DEFAULTS}
    for i in range(3):
        for j in range(S + 2):
            ref = _rollout_cost(list(u[i, j]), 0.0, 4.0, (20.0, 0.0), HEAD_ON, p)
            assert math.isclose(cost[i, j], ref, rel_tol=1e-9, abs_tol=1e-9), (i, j)
        lo = min(cost[i])
        ws = [math.exp(-(c - lo) / p["temperature"]) for c in cost[i]]
        np.testing.assert_allclose(w[i], ws, rtol=1e-12)
        want = [sum(wj * u[i, j, h] for j, wj in enumerate(ws)) / sum(ws) for h in range(H)]
        np.testing.assert_allclose(mean[i], want, rtol=1e-12, atol=1e-15)
    # candidate 0 is the nominal, clipped; the perturbed ones differ; all within u_max
    np.testing.assert_array_equal(u[:, 0], nominal)
    assert np.all(np.abs(u) <= DEFAULTS["u_max"])
    assert np.ptp(u[0, 1:-1, 0]) > 0.5


def test_the_weighted_plan_costs_less_than_the_nominal_on_a_head_on_case() -> None:
    # Nominal: fly straight (0 rad/s) into the intruder. The plain rollout scores both.
    view = _head_on_view()
    params = _params(1)
    H = int(DEFAULTS["horizon_steps"])
    nominal = np.zeros((1, H))
    p = {**DEFAULTS}
    straight = _rollout_cost([0.0] * H, 0.0, 4.0, (20.0, 0.0), HEAD_ON, p)
    for step in range(10):
        view = _head_on_view(step=step)
        mean = mppi.mppi_sequences(view, params, nominal)[3][0]
        got = _rollout_cost(list(mean), 0.0, 4.0, (20.0, 0.0), HEAD_ON, p)
        assert got <= straight, step
    # ... and it turns away from the intruder's side (+y): clockwise, u < 0
    assert mean[0] < 0.0


def test_the_nominal_is_the_previous_plan_shifted_by_the_time_elapsed() -> None:
    H = 5
    plan = np.zeros((2, mppi.MAX_HORIZON))
    plan[:, :H] = [1.0, 2.0, 3.0, 4.0, 5.0]
    f = np.array([1.0, 0.25])  # one plan step, a quarter of one
    got = mppi._shifted(plan, f, H, np.arange(H, dtype=float))
    np.testing.assert_array_equal(got[0], [2.0, 3.0, 4.0, 5.0, 5.0])
    np.testing.assert_allclose(got[1], [1.25, 2.25, 3.25, 4.25, 5.0])
    never = mppi._shifted(plan, np.array([np.inf, np.inf]), H, np.arange(H, dtype=float))
    np.testing.assert_array_equal(never, 5.0)  # expired: its last knot held


# ---- the compiled rule against the numpy rule ---------------------------------------------
ROWS = 16


def _layout(k_obs: int) -> tuple[Any, ...]:
    count = iter(range(1000))

    def new() -> int:
        return next(count) * ROWS

    W = (*(new() for _ in range(6)), 1 * ROWS, 4 * ROWS, 0)  # STEP, KEY in ints; no wind
    A = (*(new() for _ in range(6)), 0)
    P = tuple(new() for _ in mppi._PARAMS)
    M = tuple(new() for _ in mppi._MEMORY)
    X = tuple((new(), new(), new(), new(), new(), new(), 0) for _ in range(k_obs))
    return W, A, P, M, X, next(count)


@nb.njit(error_model="numpy")
def _run_rows(s, ints, W, A, P, M, X, rows):  # type: ignore[no-untyped-def]
    out = np.empty(rows)
    for i in range(rows):
        u, _, r = mppi._row(s, ints, i, W, A, P, M, X)
        if r != 0.0:
            u, _, _ = mppi._rare(s, ints, i, W, A, P, M, X)
        out[i] = u
    return out


@pytest.mark.parametrize("replan", [0.0, 0.05])
def test_the_compiled_rule_gives_the_numpy_rules_turn_rates_and_plans(replan: float) -> None:
    rng = np.random.default_rng(7)
    n, K = ROWS, 2
    W, A, P, M, X, nfields = _layout(K)
    s = np.zeros(nfields * ROWS)
    ints = np.zeros(5 * ROWS, dtype=np.int64)
    x, y = rng.uniform(-5, 5, n), rng.uniform(-5, 5, n)
    heading = rng.uniform(-math.pi, math.pi, n)
    obs = [
        (
            rng.uniform(-10, 15, n),
            rng.uniform(-8, 8, n),
            rng.uniform(-4, 4, n),
            rng.uniform(-4, 4, n),
        )
        for _ in range(K)
    ]
    t = rng.uniform(0.0, 5.0, n)
    keys = episode_keys(3, np.arange(n))
    step = rng.integers(0, 1000, n)
    params = _params(n, samples=12.0, horizon_steps=9.0, replan=replan)
    plan = np.zeros((n, mppi.MAX_HORIZON))
    plan[:, :9] = rng.uniform(-2, 2, (n, 9))
    t_plan = t - rng.uniform(0.0, 0.2, n)
    t_plan[:3] = -np.inf
    view = _view(x, y, heading, (20.0, 0.0), obs, t, keys, step)
    u_np, mem = mppi.mppi_plan(view, params, {"plan": plan, "t_plan": t_plan})

    def put(off: int, v: np.ndarray) -> None:
        s[off : off + n] = v

    put(W[0], t)
    put(W[1], np.full(n, 20.0))
    put(W[2], np.zeros(n))
    pose = (x, y, heading, np.cos(heading), np.sin(heading), np.full(n, 4.0))
    for off, v in zip(A[:6], pose, strict=True):
        put(off, v)
    for off, name in zip(P, mppi._PARAMS, strict=True):
        put(off, params[name])
    for h in range(mppi.MAX_HORIZON):
        put(M[h], plan[:, h])
    put(M[mppi.MAX_HORIZON], t_plan)
    for o, (ox, oy, vx, vy) in zip(X, obs, strict=True):
        for off, v in zip(o[:4], (ox, oy, vx, vy), strict=True):
            put(off, v)
    ints[W[6] : W[6] + n] = step
    ints[W[7] : W[7] + n] = keys.view(np.int64)
    u_nb = _run_rows(s, ints, W, A, P, M, X, n)
    np.testing.assert_allclose(u_nb, u_np, rtol=0, atol=1e-9)
    for h in range(9):
        np.testing.assert_allclose(s[M[h] : M[h] + n], mem["plan"][:, h], rtol=0, atol=1e-9)
    np.testing.assert_array_equal(s[M[mppi.MAX_HORIZON] : M[mppi.MAX_HORIZON] + n], mem["t_plan"])
    if replan > 0:
        held = mem["t_plan"] == t_plan
        assert held.any() and (~held).any()  # some rows hold their plan, some replan


# ---- games --------------------------------------------------------------------------------
def _scenario(evader: dict[str, Any], pursuer: dict[str, Any] | None = None) -> aacas.Scenario:
    data: dict[str, Any] = {"evader": {"kind": "mppi", **evader}}
    if pursuer is not None:
        data["pursuers"] = [{"kind": "lead_point", **pursuer}]
    return aacas.Scenario.from_dict(data, base=aacas.preset("paper-v1"))


def test_check_component_passes() -> None:
    report = aacas.check_component(
        mppi.Mppi, episodes=32, overrides={"evader.samples": 6, "evader.horizon_steps": 8}
    )
    assert report.engines == ["numpy", "numba"] and not report.problems


def test_with_no_noise_and_no_one_around_it_flies_to_its_goal() -> None:
    headings = np.linspace(-math.pi, math.pi, 8, endpoint=False)
    sc = _scenario({"sigma": 0.0}, {"enabled": False})
    out = aacas.simulate(aacas.build_setup(sc, {"evader.heading": headings}), engine="numpy")
    assert np.all(out.outcome == Outcome.GOAL)
    # 19 m to go at 4 m/s, plus at most a half turn at the gain-2 heading controller's rate
    assert np.all(out.end_time <= 19.0 / 4.0 + 2.5)


@pytest.mark.parametrize("engine", ["numpy", "numba"])
def test_against_an_intruder_on_a_collision_course_it_keeps_more_separation(engine: str) -> None:
    # The intruder flies straight at the evader (a lead-point pursuer with a negligible
    # gain keeps its start heading: the paper's kernel, no new compile); flying straight,
    # they would pass 0.5 m apart. Without its separation cost the planner does.
    intruder = {"x": 20.0, "y": 0.5, "heading": math.pi, "gain": 1e-9}
    sc = _scenario({}, intruder).with_values({"t_max": 4.0})
    blind = sc.with_values({"evader.w_sep": 0.0, "evader.w_collision": 0.0, "evader.sigma": 0.0})
    a = aacas.simulate(aacas.build_setup(sc, n=4), engine=engine)
    b = aacas.simulate(aacas.build_setup(blind, n=4), engine=engine)
    assert np.all(b.outcome == Outcome.COLLISION)
    assert np.all(a.outcome != Outcome.COLLISION)
    assert np.all(a.min_separation > b.min_separation + 1.5)


def test_its_config_is_checked() -> None:
    base = aacas.preset("paper-v1")
    for bad, word in (
        ({"u_max": None}, "u_max"),
        ({"u_max": 40.0}, "pi"),
        ({"samples": 33}, "samples"),
        ({"horizon_steps": 0}, "horizon_steps"),
        ({"temperature": 0.0}, "temperature"),
    ):
        with pytest.raises(ConfigError, match=word):
            aacas.Scenario.from_dict({"evader": {"kind": "mppi", **bad}}, base=base)
