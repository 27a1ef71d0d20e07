"""Safety filters on the evader's turn rate (``aacas.components.filters``): math, engines.

Checked against things known without the code: a QP solver (OSQP) for the closed-form
clip, finite differences of exactly integrated motion for the Lie derivatives, the
forward invariance a barrier promises against constant-velocity obstacles, a plain
scalar re-implementation, and ``U(T)`` for the HJ filter.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import math
from pathlib import Path
from typing import Any

import numba as nb
import numpy as np
import pytest

import aacas
from aacas.components import filters
from aacas.components.filters import (
    cone_constraint,
    cone_value,
    hocbf_constraint,
    hocbf_value,
    qp_clip,
    qp_clip_row,
    reference_filter,
)
from aacas.core.schema import Outcome
from aacas.scenario.build import build_setup
from aacas.scenario.fields import scenario_fields

R = 2.0


# ---- the closed form ----------------------------------------------------------------------
def _instances(n: int, rng: np.random.Generator) -> tuple[np.ndarray, ...]:
    a = rng.normal(0.0, 3.0, n)
    a[: n // 50] = 0.0  # the degenerate case: obstacle dead ahead or behind
    a[n // 50 : n // 25] *= 1e-6
    b = rng.normal(0.0, 5.0, n)
    u_nom = rng.normal(0.0, 3.0, n)
    w = rng.uniform(0.2, 6.0, n)
    return a, b, u_nom, w


def test_the_clip_is_the_qp_solution() -> None:
    osqp = pytest.importorskip("osqp")
    from scipy import sparse

    rng = np.random.default_rng(1)
    a, b, u_nom, w = _instances(10_000, rng)
    u, bad = qp_clip(u_nom, a, b, w)
    # min (u - u_nom)^2  s.t.  -w <= u <= w,  a u >= b
    prob = osqp.OSQP()
    prob.setup(
        sparse.csc_matrix([[2.0]]),
        np.zeros(1),
        sparse.csc_matrix(np.array([[1.0], [1.0]])),
        np.array([-1.0, 0.0]),
        np.array([1.0, np.inf]),
        eps_abs=1e-12,
        eps_rel=1e-12,
        eps_prim_inf=1e-9,
        polishing=True,
        max_iter=200_000,
        verbose=False,
    )
    solved = infeasible = 0
    for k in range(len(a)):
        prob.update(
            q=np.array([-2.0 * u_nom[k]]),
            l=np.array([-w[k], b[k]]),
            u=np.array([w[k], np.inf]),
            Ax=np.array([1.0, a[k]]),
        )
        res = prob.solve(raise_error=False)  # infeasible instances are expected
        status = res.info.status
        if "infeasible" in status:
            assert bad[k], (k, a[k], b[k], w[k])
            assert u[k] == w[k] * np.sign(a[k])
            infeasible += 1
            continue
        assert status == "solved", status
        assert not bad[k]
        assert abs(res.x[0] - u[k]) <= 1e-8, (k, res.x[0], u[k])
        solved += 1
    assert solved > 5000 and infeasible > 500  # both branches well covered


@nb.njit
def _rows(u_nom, a, b, w, tie=0.0):  # type: ignore[no-untyped-def]
    u = np.empty_like(u_nom)
    bad = np.empty_like(u_nom)
    for i in range(len(u)):
        u[i], bad[i] = qp_clip_row(u_nom[i], a[i], b[i], w[i], tie)
    return u, bad


def test_the_compiled_clip_gives_the_numpy_bits() -> None:
    a, b, u_nom, w = _instances(20_000, np.random.default_rng(2))
    u, bad = qp_clip(u_nom, a, b, w)
    v, vbad = _rows(u_nom, a, b, w)
    assert np.array_equal(u, v) and np.array_equal(bad, vbad != 0.0)


def test_the_tie_break_turns_left_only_where_the_turn_rate_cannot_help() -> None:
    a, b, u_nom, w = _instances(20_000, np.random.default_rng(3))
    u0, bad0 = qp_clip(u_nom, a, b, w)
    u1, bad1 = qp_clip(u_nom, a, b, w, 1.0)
    tie = (a == 0.0) & (b > 0.0)  # infeasible, and no turn rate changes the constraint
    assert tie.sum() > 50 and np.array_equal(bad0, bad1)
    assert (u0[tie] == 0.0).all() and np.array_equal(u1[tie], w[tie])
    assert np.array_equal(u0[~tie], u1[~tie])
    v, vbad = _rows(u_nom, a, b, w, 1.0)
    assert np.array_equal(u1, v) and np.array_equal(bad1, vbad != 0.0)


# ---- the barriers' formulas ---------------------------------------------------------------
def _random_states(n: int, rng: np.random.Generator) -> dict[str, np.ndarray]:
    th = rng.uniform(-math.pi, math.pi, n)
    return {
        "ex": rng.uniform(-10, 10, n),
        "ey": rng.uniform(-10, 10, n),
        "th": th,
        "v": rng.uniform(1, 6, n),
        "ox": rng.uniform(-10, 10, n),
        "oy": rng.uniform(-10, 10, n),
        "ovx": rng.uniform(-5, 5, n),
        "ovy": rng.uniform(-5, 5, n),
        "oax": rng.uniform(-2, 2, n),
        "oay": rng.uniform(-2, 2, n),
        "u": rng.uniform(-3, 3, n),
    }


def _exact(st: dict[str, np.ndarray], t: float) -> tuple[np.ndarray, ...]:
    """Evader on its arc of constant turn rate, obstacle on its parabola, at time ``t``."""
    th, v, u = st["th"], st["v"], st["u"]
    ex = st["ex"] + v / u * (np.sin(th + u * t) - np.sin(th))
    ey = st["ey"] - v / u * (np.cos(th + u * t) - np.cos(th))
    evx, evy = v * np.cos(th + u * t), v * np.sin(th + u * t)
    ox = st["ox"] + st["ovx"] * t + 0.5 * st["oax"] * t * t
    oy = st["oy"] + st["ovy"] * t + 0.5 * st["oay"] * t * t
    ovx, ovy = st["ovx"] + st["oax"] * t, st["ovy"] + st["oay"] * t
    return ex - ox, ey - oy, evx - ovx, evy - ovy


@pytest.mark.parametrize("kind", ["hocbf_distance", "collision_cone"])
def test_lie_derivatives_equal_finite_differences(kind: str) -> None:
    st = _random_states(2000, np.random.default_rng(3))
    d0 = _exact(st, 0.0)
    far = np.hypot(d0[0], d0[1]) > R + 0.5
    st = {k: v[far] for k, v in st.items()}
    d0 = _exact(st, 0.0)
    th, v = st["th"], st["v"]
    nx, ny = -np.sin(th), np.cos(th)
    acc = (st["oax"], st["oay"], 0.0, v, nx, ny, R)
    eps = 1e-5
    if kind == "hocbf_distance":
        a1, a2 = 1.3, 2.7
        a, b = hocbf_constraint(*d0, *acc, a1, a2)

        def psi1(t: float) -> np.ndarray:
            return hocbf_value(*_exact(st, t), R, a1)[1]

        # psi1' + alpha2 psi1 = a u - b along the motion
        lhs = (psi1(eps) - psi1(-eps)) / (2 * eps) + a2 * psi1(0.0)
        h, _ = hocbf_value(*d0, R, a1)
        hd = hocbf_value(*_exact(st, eps), R, a1)[0] - hocbf_value(*_exact(st, -eps), R, a1)[0]
        assert np.allclose(hd / (2 * eps), 2 * (d0[0] * d0[2] + d0[1] * d0[3]), rtol=1e-6,
                           atol=1e-6)  # fmt: skip
    else:
        g = 0.7
        a, b = cone_constraint(*d0, *acc, g)

        def hc(t: float) -> np.ndarray:
            return cone_value(*_exact(st, t), R)

        lhs = (hc(eps) - hc(-eps)) / (2 * eps) + g * hc(0.0)
    rhs = a * st["u"] - b
    scale = 1.0 + np.abs(rhs)
    assert np.max(np.abs(lhs - rhs) / scale) < 1e-5
    assert len(rhs) > 1000


@pytest.mark.parametrize("kind", ["hocbf_distance", "collision_cone"])
def test_the_batched_and_compiled_forms_equal_the_scalar_reference(kind: str) -> None:
    st = _random_states(3000, np.random.default_rng(4))
    amax = np.random.default_rng(5).uniform(0, 3, 3000)
    d = (st["ex"] - st["ox"], st["ey"] - st["oy"])
    evx, evy = st["v"] * np.cos(st["th"]), st["v"] * np.sin(st["th"])
    args = (d[0], d[1], evx - st["ovx"], evy - st["ovy"], st["oax"], st["oay"], amax, st["v"],
            -np.sin(st["th"]), np.cos(st["th"]), np.full(3000, R))  # fmt: skip
    w = np.full(3000, 2.5)
    if kind == "hocbf_distance":
        a, b = hocbf_constraint(*args, 2.0, 1.5)
        row = nb.njit(filters.hocbf_constraint)
        extra: tuple[float, ...] = (2.0, 1.5)
    else:
        a, b = cone_constraint(*args, 1.2)
        row = nb.njit(filters.cone_constraint)
        extra = (1.2,)
    u, bad = qp_clip(st["u"], a, b, w)
    for i in range(0, 3000, 7):
        ref, rbad = reference_filter(
            kind,
            float(st["u"][i]),
            (float(st["ex"][i]), float(st["ey"][i]), float(st["th"][i]), float(st["v"][i])),
            tuple(float(st[k][i]) for k in ("ox", "oy", "ovx", "ovy", "oax", "oay")),  # type: ignore[arg-type]
            radius=R,
            bound=2.5,
            alpha1=2.0,
            alpha2=1.5,
            gamma=1.2,
            amax=float(amax[i]),
        )
        assert rbad == bool(bad[i])
        assert abs(ref - u[i]) <= 1e-9 * (1 + abs(ref))
        ca, cb = row(*(float(x[i]) if isinstance(x, np.ndarray) else x for x in args), *extra)
        assert abs(ca - a[i]) <= 1e-12 * (1 + abs(a[i]))
        assert abs(cb - b[i]) <= 1e-10 * (1 + abs(b[i]))


# ---- scenarios ----------------------------------------------------------------------------
class GoHome(aacas.Evader):
    """Steers straight for its goal and avoids nothing (the filter's nominal command)."""

    kind = "go_home"
    steers = "heading"

    def command(self, view: Any, params: Any, memory: Any) -> tuple[np.ndarray, Any]:
        return np.arctan2(view.goal.dy, view.goal.dx), memory


def _obstacle_scenario(kind: str, u_max: float | None = None, **flt: Any) -> aacas.Scenario:
    """An evader (no turn bound) and one scripted straight-line obstacle."""
    return aacas.Scenario.from_dict(
        {
            "t_max": 6.0,
            "evader": {"kind": "straight", "u_max": u_max, "filter": {"kind": kind, **flt}},
            "pursuers": [],
            "obstacles": [{"coeffs_x": [12.0, -2.0], "coeffs_y": [0.0, 0.0]}],
        }
    )


def _go_home(setup: Any) -> Any:
    """``setup`` with its evader steered by :class:`GoHome` (heading controller, gain 2)."""
    return dataclasses.replace(setup, evader=dataclasses.replace(setup.evader, component=GoHome()))


def _obstacle_starts(n: int, seed: int) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    speed = rng.uniform(0.0, 5.0, n)
    angle = rng.uniform(-math.pi, math.pi, n)
    return {
        "obstacles[0].coeffs_x[0]": rng.uniform(3.0, 25.0, n),
        "obstacles[0].coeffs_y[0]": rng.uniform(-8.0, 8.0, n),
        "obstacles[0].coeffs_x[1]": speed * np.cos(angle),
        "obstacles[0].coeffs_y[1]": speed * np.sin(angle),
        "evader.heading": rng.uniform(-0.5, 0.5, n),
        "evader.goal_y": rng.uniform(-10.0, 10.0, n),
    }


def _admissible(kind: str, over: dict[str, np.ndarray], alpha1: float = 2.0) -> np.ndarray:
    th = over["evader.heading"]
    dx, dy = -over["obstacles[0].coeffs_x[0]"], -over["obstacles[0].coeffs_y[0]"]
    dvx = 4.0 * np.cos(th) - over["obstacles[0].coeffs_x[1]"]
    dvy = 4.0 * np.sin(th) - over["obstacles[0].coeffs_y[1]"]
    if kind == "hocbf_distance":
        h, psi1 = hocbf_value(dx, dy, dvx, dvy, R, alpha1)
        return (h >= 0) & (psi1 >= 0)
    return cone_value(dx, dy, dvx, dvy, R) >= 0


def _families() -> Any:
    """``benchmarks/filter_guarantee.py``: the start families and their scenario."""
    path = Path(__file__).parents[1] / "benchmarks" / "filter_guarantee.py"
    spec = importlib.util.spec_from_file_location("filter_guarantee", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _run_family(fg: Any, kind: str, family: str, u_max: Any, tie: str, bare: bool = False) -> Any:
    over = fg.starts(family, 300)
    ok = fg.admissible(kind, over)
    over = {k: v[ok] for k, v in over.items()}
    sc = fg.scenario(kind, u_max, tie)
    if bare:
        sc = sc.with_values({"evader.filter": None})
    setup = _go_home(build_setup(sc, over))
    out = aacas.simulate(setup, engine="numpy")
    speed = np.hypot(over["obstacles[0].coeffs_x[1]"], over["obstacles[0].coeffs_y[1]"])
    inside = fg.R - out.min_separation  # how far into the protected disc (m)
    allowed = (fg.V + speed) * setup.dt  # one Euler step of relative motion
    return inside, allowed, np.asarray(out.filter_infeasible_steps), int(ok.sum())


@pytest.mark.parametrize("kind", ["hocbf_distance", "collision_cone"])
def test_the_filter_keeps_its_set_wherever_it_was_feasible_throughout(kind: str) -> None:
    # The collision radius (1e-3 m) is far below the filter's R (2 m): an episode does
    # not end as it enters the disc, so its smallest separation is the test.
    fg = _families()
    admissible = 0
    for family in fg.FAMILIES:
        inside, allowed, infeasible, n = _run_family(fg, kind, family, 0.5, "left")
        clean = infeasible == 0
        assert not (inside[clean] > allowed[clean]).any(), family
        admissible += n
        if kind == "hocbf_distance" and family == "random":
            assert (inside > allowed).sum() >= 5  # broken only with infeasible steps
    assert admissible >= 240
    # The same starts without the filter go deep inside (the test can fail).
    inside, allowed, _, _ = _run_family(fg, kind, "random", 0.5, "left", bare=True)
    assert (inside > allowed).sum() > 20


def test_at_the_default_bound_a_feasible_hocbf_enters_by_its_sampling_error_at_most() -> None:
    # 0.5 rad per step: the barrier holds in continuous time; sampled, two crossing
    # starts (of 300) enter by up to 0.31 m without an infeasible step.
    fg = _families()
    worst = 0.0
    for family in fg.FAMILIES:
        inside, _, infeasible, _ = _run_family(fg, "hocbf_distance", family, None, "left")
        worst = max(worst, float(inside[infeasible == 0].max(initial=0.0)))
    assert 0.0 < worst <= 0.35


def test_the_tie_break_turns_away_from_an_obstacle_dead_ahead() -> None:
    fg = _families()
    for family in ("head-on", "tail chase"):
        none, allowed, _, n = _run_family(fg, "hocbf_distance", family, None, "none")
        left, allowed, _, _ = _run_family(fg, "hocbf_distance", family, None, "left")
        assert n > 250
        assert (none > allowed).sum() > 0.75 * n  # straight on: it flies through
        assert not (left > allowed).any()


def test_a_tight_turn_bound_makes_steps_infeasible() -> None:
    over = _obstacle_starts(1500, seed=7)
    ok = _admissible("hocbf_distance", over)
    over = {k: v[ok] for k, v in over.items()}
    sc = _obstacle_scenario("hocbf_distance")
    loose = aacas.simulate(_go_home(build_setup(sc, over)))
    tight = aacas.simulate(_go_home(build_setup(sc.with_values({"evader.u_max": 0.3}), over)))
    assert tight.filter_infeasible_steps.sum() > 10 * max(1, loose.filter_infeasible_steps.sum())
    assert (tight.filter_infeasible_steps > 0).sum() > 50
    assert (tight.outcome == Outcome.COLLISION).sum() > (loose.outcome == Outcome.COLLISION).sum()
    none = aacas.simulate(_go_home(build_setup(sc.with_values({"evader.filter": None}), over)))
    assert not none.filter_infeasible_steps.any()


@pytest.mark.parametrize("game", ["pursuer", "scripted"])
@pytest.mark.parametrize("kind", ["hocbf_distance", "collision_cone"])
def test_the_engines_agree_with_a_filter(kind: str, game: str) -> None:
    rng = np.random.default_rng(8)
    n = 400
    over = {
        "evader.filter.alpha1": rng.uniform(1.0, 3.0, n),
        "evader.filter.gamma": rng.uniform(0.5, 2.0, n),
        "evader.filter.margin": rng.uniform(0.0, 0.5, n),
        "wind_x": rng.uniform(-0.5, 0.5, n),
    }
    if game == "pursuer":  # the paper's game
        extra: dict[str, Any] = {}
        over["pursuer.x"] = rng.uniform(0.0, 20.0, n)
        over["pursuer.y"] = rng.uniform(-10.0, 10.0, n)
    else:  # two scripted obstacles, one accelerating: the nearest one counts
        extra = {
            "pursuers": [],
            "obstacles": [
                {"path": [[10.0, -6.0], [0.0, 1.0], [0.05, 0.0]]},
                {"path": [[10.0, 0.0], [-1.0, 0.0]]},
            ],
        }
        over["obstacles[0].coeffs_x[0]"] = rng.uniform(3.0, 20.0, n)
        over["obstacles[1].coeffs_y[0]"] = rng.uniform(-5.0, 5.0, n)
    sc = aacas.Scenario.from_dict(
        {"t_max": 10.0, "evader": {"variant": "both", "filter": {"kind": kind}}, **extra}
    )
    setup = build_setup(sc, over)
    assert aacas.engines.resolve("auto", setup) == "numba"
    a = aacas.simulate(setup, engine="numpy")
    b = aacas.simulate(setup, engine="numba")
    differ = (a.outcome != b.outcome) | (a.steps != b.steps)
    differ |= a.filter_infeasible_steps != b.filter_infeasible_steps
    assert a.filter_infeasible_steps.any()
    if kind == "hocbf_distance" and game == "pursuer":
        # Against the lead-point pursuer the HOCBF bound b/a (a = 2 v D.n near 0) can
        # blow the engines' last-bit differences (sin, cos, atan2) up within a second:
        # a few episodes of 1000 part (6 of 1000 on four seeds, most with infeasible steps).
        assert differ.sum() <= 0.02 * n
        same = ~differ
    else:
        assert not differ.any()
        same = np.ones(n, dtype=bool)
    np.testing.assert_allclose(a.min_separation[same], b.min_separation[same], atol=1e-9)
    # and the filter changed something
    plain = {k: v for k, v in over.items() if not k.startswith("evader.filter.")}
    bare = aacas.simulate(build_setup(sc.with_values({"evader.filter": None}), plain))
    assert not np.array_equal(bare.min_separation, a.min_separation)
    assert not bare.filter_infeasible_steps.any()


def test_the_robust_hocbf_keeps_clear_of_a_turning_pursuer() -> None:
    # a pure-pursuit pursuer turning at up to 1 rad/s: |a_o| <= 4 m/s^2
    rng = np.random.default_rng(9)
    n = 800
    over = {
        "pursuer.x": rng.uniform(3.0, 25.0, n),
        "pursuer.y": rng.uniform(-10.0, 10.0, n),
        "evader.goal_y": rng.uniform(-10.0, 10.0, n),
        "evader.heading": rng.uniform(-0.5, 0.5, n),
    }
    sc = aacas.Scenario.from_dict(
        {
            "t_max": 8.0,
            "evader": {"kind": "straight", "u_max": None,
                       "filter": {"kind": "hocbf_distance", "robust": True}},
            "pursuers": [{"kind": "pure_pursuit", "u_max": 1.0}],
        }
    )  # fmt: skip
    setup = build_setup(sc, over)
    assert setup.filter is not None and np.allclose(setup.filter.params["amax"], 4.0)
    p, e = setup.pursuers[0].state, setup.evader.state
    dvx, dvy = 4.0 * (e.cos - p.cos), 4.0 * (e.sin - p.sin)
    h, psi1 = hocbf_value(e.x - p.x, e.y - p.y, dvx, dvy, R, 2.0)
    ok = (h >= 0) & (psi1 >= 0)
    assert ok.sum() > 500
    out = aacas.simulate(_go_home(setup), engine="numpy")
    assert out.min_separation[ok].min() >= R - 9.0 * sc.dt
    plain = aacas.simulate(_go_home(build_setup(sc.with_values({"evader.filter.robust": False}),
                                                over)))  # fmt: skip
    # the worst-case term keeps it further off than the constant-velocity assumption
    assert out.min_separation[ok].min() > plain.min_separation[ok].min() + 0.5
    bare = aacas.simulate(_go_home(build_setup(sc.with_values({"evader.filter": None}), over)))
    assert (bare.outcome[ok] == Outcome.COLLISION).sum() > 100


def test_the_robust_bound_comes_from_each_pursuers_turn_bound() -> None:
    sc = aacas.Scenario.from_dict(
        {
            "evader": {"filter": {"kind": "hocbf_distance", "robust": True}},
            "pursuers": [{"gain": 1.5}, {"kind": "pure_pursuit", "u_max": 0.8, "speed": 3.0}],
            "obstacles": [{"path": [[10.0, -6.0]]}],
        }
    )
    flt = build_setup(sc).filter
    assert flt is not None
    # lead_point steers by heading: gain * pi; pure_pursuit: its u_max; scripted: known
    np.testing.assert_allclose(flt.params["amax"][0], [4.0 * 1.5 * math.pi, 3.0 * 0.8, 0.0])
    plain = build_setup(sc.with_values({"evader.filter.robust": False})).filter
    assert plain is not None and not plain.params["amax"].any()


# ---- config ---------------------------------------------------------------------------------
def test_filter_fields_are_sweepable_and_checked() -> None:
    sc = aacas.Scenario.from_dict({"evader": {"filter": {"kind": "hocbf_distance"}}})
    specs = {s.path: s for s in scenario_fields(sc)}
    assert specs["evader.filter.alpha1"].per_episode
    assert specs["evader.filter.radius"].per_episode
    assert not specs["evader.filter.kind"].per_episode
    assert not specs["evader.filter.robust"].per_episode
    assert "evader.filter.alpha1" not in {s.path for s in scenario_fields(aacas.Scenario())}
    with pytest.raises(aacas.ConfigError, match=r"evader\.filter\.alpha1"):
        aacas.Scenario.from_dict({"evader": {"filter": {"kind": "hocbf_distance", "alpha1": -1}}})
    with pytest.raises(aacas.ConfigError, match=r"evader\.filter\.kind"):
        aacas.Scenario.from_dict({"evader": {"filter": {"kind": "qp"}}})
    with pytest.raises(aacas.ConfigError, match=r"evader\.filter\.alpha1"):
        build_setup(sc, {"evader.filter.alpha1": np.array([1.0, 0.0])})
    with pytest.raises(aacas.ConfigError, match="cannot vary"):
        build_setup(sc, {"evader.filter.robust": np.array([True, False], dtype=object)})
    other = sc.with_values({"evader.filter.kind": "collision_cone", "evader.filter.gamma": 3.0})
    assert other.evader.filter is not None and other.evader.filter.gamma == 3.0
    # the radius defaults to the collision radius, plus the margin
    flt = build_setup(sc.with_values({"collision_radius": 1.5, "evader.filter.margin": 0.2})).filter
    assert flt is not None and np.allclose(flt.params["radius"], 1.7)
    # the evader's kind can change under its filter
    assert sc.with_values({"evader.kind": "straight"}).evader.filter == sc.evader.filter


def test_a_sweep_over_a_filter_gain() -> None:
    sc = aacas.Scenario.from_dict(
        {"t_max": 4.0, "evader": {"variant": "both", "filter": {"kind": "hocbf_distance"}}}
    )
    cfg = aacas.SweepConfig(
        name="alpha",
        scenario=sc,
        axes=[
            aacas.Axis(field="evader.filter.alpha1", values=[0.5, 4.0]),
            aacas.Axis(field="pursuer.y", linspace=(-6.0, 6.0, 7)),
        ],
    )
    ds = aacas.run_sweep(cfg, engine="numpy")
    assert ds["filter_infeasible_steps"].dtype == np.int32
    dims = ds["filter_infeasible_steps"].dims
    assert dims == ds["outcome"].dims and len(dims) == 2
    assert not np.array_equal(
        ds["min_separation"].isel({dims[0]: 0}).values,
        ds["min_separation"].isel({dims[0]: 1}).values,
    )
    assert ds["filter_infeasible_steps"].values.any()
    with pytest.raises(aacas.ConfigError, match=r"evader\.filter\.alpha1"):  # no filter
        aacas.run_sweep(
            cfg.model_copy(update={"scenario": sc.with_values({"evader.filter": None})})
        )
    bare = aacas.run_sweep(
        cfg.model_copy(
            update={"scenario": sc.with_values({"evader.filter": None}), "axes": cfg.axes[1:]}
        )
    )
    assert "filter_infeasible_steps" not in bare  # only a filtered sweep has it


# ---- the HJ filter --------------------------------------------------------------------------
HJ = {"nodes": 41, "horizon": 2.5}


def test_the_hj_filter_keeps_aacas_outside_the_tube() -> None:
    pytest.importorskip("hj_reachability")
    from aacas.studies import reach

    margin = 1.0  # above this table's grid error (41 nodes over 36 m, 0.9 m spacing)
    sc = aacas.Scenario.from_dict(
        {
            "t_max": HJ["horizon"],
            "evader": {
                "variant": "both",
                "filter": {"kind": "hj", "margin": margin, "small_margin": True, **HJ},
            },
            "pursuers": [{"kind": "hj_optimal", **HJ}],
        },
        base=aacas.preset("paper-v1"),
    )
    cfg = aacas.SweepConfig(
        name="hj-filter",
        scenario=sc,
        axes=[
            aacas.Axis(field="pursuer.x", linspace=(0.0, 20.0, 24)),
            aacas.Axis(field="pursuer.y", linspace=(-10.0, 10.0, 24)),
            aacas.Axis(field="pursuer.heading", linspace=(-3.0, 3.0, 6)),
        ],
    )
    value = reach.readout(cfg, **HJ)["value"].values
    outside = value > margin + 0.5  # plus a band for the grid error
    assert outside.sum() > 1500
    ds = aacas.run_sweep(cfg, engine="numba")
    assert ds.attrs["engine"] == "numba"
    assert not ds["collided"].values[outside].any()
    assert not ds["filter_infeasible_steps"].values.any()
    # unfiltered AACAS is caught from some of those starts; the filter is what saves it
    bare = aacas.run_sweep(
        cfg.model_copy(update={"scenario": sc.with_values({"evader.filter": None})}),
        engine="numba",
    )
    assert bare["collided"].values[outside].sum() > 20
    # the numpy engine agrees
    small = cfg.model_copy(
        update={"axes": [aacas.Axis(field="pursuer.x", linspace=(2.0, 18.0, 12)), *cfg.axes[1:2]]}
    )
    a = aacas.run_sweep(small, engine="numpy")
    b = aacas.run_sweep(small, engine="numba")
    assert np.array_equal(a["outcome"].values, b["outcome"].values)
    assert np.array_equal(a["steps"].values, b["steps"].values)


def test_the_hj_filter_needs_one_table_per_batch() -> None:
    sc = aacas.Scenario.from_dict({"evader": {"filter": {"kind": "hj", **HJ}}})
    specs = {s.path: s for s in scenario_fields(sc)}
    assert not specs["evader.filter.radius"].per_episode
    assert not specs["evader.filter.horizon"].per_episode
    with pytest.raises(aacas.ConfigError, match=r"evader\.speed"):
        build_setup(sc, {"evader.speed": np.array([4.0, 5.0])})
    with pytest.raises(aacas.ConfigError, match="value table"):
        aacas.Scenario.from_dict({"evader": {"filter": {"kind": "hj", "nodes": 301}}})


def test_an_hj_margin_below_the_validated_one_needs_asking_for() -> None:
    from aacas.components.filters.barriers import HJ_MARGIN_CELLS, hj_margin

    least = hj_margin(51)
    assert least == pytest.approx(HJ_MARGIN_CELLS * 36.0 / 50)  # 1.5 cells of 0.72 m
    with pytest.raises(aacas.ConfigError, match=r"margin = 0\.5 m: below 1\.08 m.*small_margin"):
        aacas.Scenario.from_dict({"evader": {"filter": {"kind": "hj", "margin": 0.5}}})
    aacas.Scenario.from_dict({"evader": {"filter": {"kind": "hj", "margin": least}}})
    aacas.Scenario.from_dict({"evader": {"filter": {"kind": "hj", "margin": 0.6, "nodes": 91}}})
    ok = {"kind": "hj", "margin": 0.5, "small_margin": True}
    aacas.Scenario.from_dict({"evader": {"filter": ok}})
    # a per-episode margin is checked when the batch is built
    sc = aacas.Scenario.from_dict({"evader": {"filter": {"kind": "hj"}}})
    with pytest.raises(aacas.ConfigError, match=r"evader\.filter\.margin = 0\.3 m"):
        build_setup(sc, {"evader.filter.margin": np.array([1.0, 0.3])})
    # the barrier kinds take any margin
    aacas.Scenario.from_dict({"evader": {"filter": {"kind": "hocbf_distance", "margin": 0.1}}})


@pytest.mark.parametrize("kind", ["hocbf_distance", "velocity_obstacle"])
def test_refilled_rows_take_their_own_filter_parameters(kind: str) -> None:
    # A small working batch refills rows with new episodes: each brings its own values.
    rng = np.random.default_rng(11)
    n = 300
    over = {
        "pursuer.x": rng.uniform(0.0, 20.0, n),
        "pursuer.y": rng.uniform(-10.0, 10.0, n),
        "evader.filter.margin": rng.uniform(0.0, 1.0, n),
    }
    sc = aacas.Scenario.from_dict({"t_max": 6.0, "evader": {"filter": {"kind": kind}}})
    whole = aacas.simulate(build_setup(sc, over), engine="numpy")
    rows = aacas.simulate(build_setup(sc, over), engine="numpy", chunk_size=8)
    np.testing.assert_array_equal(whole.steps, rows.steps)
    np.testing.assert_array_equal(whole.min_separation, rows.min_separation)
    np.testing.assert_array_equal(whole.filter_infeasible_steps, rows.filter_infeasible_steps)
    assert whole.filter_infeasible_steps.any() or kind == "velocity_obstacle"
