"""Plug-in components: the examples, every registered kind, randomness, agents, wind, configs.

Components defined here are named by import path (``test_components:Straight``) rather
than registered, so that the registry other tests see holds only the built-in kinds;
the examples register theirs while this module runs and are taken out afterwards.
"""

from __future__ import annotations

import math
import re
import sys
import tomllib
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from pydantic import Field

import aacas
import aacas.engines
import aacas.engines.numpy
from aacas import ConfigError
from aacas.components.base import EVADERS, PURSUERS, _instances, kinds
from aacas.scenario.fields import scenario_fields
from aacas.sweeps.tiles import Tiling, compute_tile

ROOT = str(Path(__file__).resolve().parent.parent)
EXAMPLE_EVADERS = {"turn_away": "examples.turn_away"}
EXAMPLE_PURSUERS = {"intercept": "examples.my_pursuer"}
ENGINES = ["numpy", "numba"]


@pytest.fixture(scope="module", autouse=True)
def examples() -> Any:
    """Import the examples (registering their kinds); unregister them afterwards."""
    added = ROOT not in sys.path
    if added:
        sys.path.insert(0, ROOT)
    before = set(sys.modules)
    import examples.my_pursuer
    import examples.turn_away

    yield examples
    for registry, mine in ((EVADERS, EXAMPLE_EVADERS), (PURSUERS, EXAMPLE_PURSUERS)):
        for kind, module in mine.items():
            if kind in registry and registry[kind].__module__ == module:
                del registry[kind]
    for key in [
        k for k in _instances if k[1].startswith("examples.") or k[1] in {"turn_away", "intercept"}
    ]:
        del _instances[key]
    for name in set(sys.modules) - before:
        if name == "examples" or name.startswith("examples."):
            del sys.modules[name]
    if added:
        sys.path.remove(ROOT)


# ---- components of the tests, by import path --------------------------------------------
class Straight(aacas.Evader):
    """Flies its start heading (turn rate 0)."""

    kind = "straight"
    steers = "turn_rate"

    def command(self, view, params, memory):
        return np.zeros_like(view.t), memory


class Wander(aacas.Pursuer):
    """A random walk: turn rate uniform in [-1, 1] rad/s, drawn afresh every step."""

    kind = "wander"
    steers = "turn_rate"

    def command(self, view, params, memory):
        return 2.0 * view.rng.uniform() - 1.0, memory


SEEN: dict[str, Any] = {}


class Spy(aacas.Pursuer):
    """Flies straight and keeps what it saw first."""

    kind = "spy"

    def command(self, view, params, memory):
        SEEN.setdefault(
            "target", (view.target_vx.copy(), view.target_vy.copy(), view.target.heading)
        )
        return view.agent.heading, memory


class Watch(aacas.Evader):
    """Flies straight and keeps what it saw first."""

    kind = "watch"

    def command(self, view, params, memory):
        o = view.obstacles
        SEEN.setdefault("obstacles", (o.vx.copy(), o.vy.copy(), o.speed.copy()))
        return view.agent.heading, memory


class Flee(aacas.Evader):
    """Heads straight away from the nearest other agent, whatever its goal."""

    kind = "flee"

    def command(self, view, params, memory):
        o = view.obstacles
        rows = np.arange(len(view.t))
        k = np.argmin(o.distance, axis=1)
        return np.arctan2(o.ey[rows, k], o.ex[rows, k]), memory


class StickyConfig(aacas.EvaderConfig):
    """TurnAway's fields and how long it keeps fleeing."""

    radius: float = Field(6.0, gt=0, description="flee within this (m)")
    hold: float = Field(1.0, ge=0, description="keep fleeing this long after (s)")


class Sticky(aacas.Evader):
    """TurnAway with memory: it keeps fleeing for ``hold`` s after someone was close."""

    kind = "sticky"
    Config = StickyConfig

    def memory(self, n, n_obstacles):
        return {"until": np.full(n, -np.inf)}

    def command(self, view, params, memory):
        o = view.obstacles
        rows = np.arange(len(view.t))
        k = np.argmin(o.distance, axis=1)
        close = o.distance[rows, k] < params["radius"]
        until = np.where(close, view.t + params["hold"], memory["until"])
        away = np.arctan2(o.ey[rows, k], o.ex[rows, k])
        goal = np.arctan2(view.goal.dy, view.goal.dx)
        return np.where(view.t <= until, away, goal), {"until": until}


STRAIGHT = f"{__name__}:Straight"
STICKY = f"{__name__}:Sticky"
FLEE = f"{__name__}:Flee"
WANDER = f"{__name__}:Wander"


def sim(setup: aacas.GameSetup, **kw: Any) -> aacas.Outcomes:
    """``aacas.simulate`` on the numpy engine unless told otherwise."""
    return aacas.simulate(setup, **{"engine": "numpy", **kw})


def sweep(config: aacas.SweepConfig, **kw: Any) -> Any:
    """``aacas.run_sweep`` on the numpy engine unless told otherwise."""
    return aacas.run_sweep(config, **{"engine": "numpy", **kw})


def scenario(data: dict[str, Any], preset: str = "paper-v1") -> aacas.Scenario:
    return aacas.Scenario.from_dict(data, base=aacas.preset(preset))


def grid_sweep(sc: aacas.Scenario, nx: int, ny: int, name: str = "sweep") -> aacas.SweepConfig:
    return aacas.SweepConfig(
        name=name,
        scenario=sc,
        axes=[
            aacas.Axis(field="pursuer.x", linspace=(0.0, 20.0, nx)),
            aacas.Axis(field="pursuer.y", linspace=(-10.0, 10.0, ny)),
        ],
    )


def grid(nx: int, ny: int) -> tuple[np.ndarray, np.ndarray]:
    X, Y = np.meshgrid(np.linspace(0.0, 20.0, nx), np.linspace(-10.0, 10.0, ny), indexing="ij")
    return X.ravel(), Y.ravel()


def claim(engine: str, setup: aacas.GameSetup) -> bool:
    """Whether ``engine`` claims ``setup`` (numpy always does); a refusal names a component."""
    try:
        aacas.engines.choose(engine, setup)
    except ConfigError as exc:
        assert engine == "numba" and "has no compiled rule" in str(exc)
        return False
    return True


def small_workers(monkeypatch: pytest.MonkeyPatch) -> None:
    """Let a few dozen episodes be split over workers (processes or threads)."""
    monkeypatch.setattr(aacas.engines.numpy, "MIN_EPISODES_PER_WORKER", 8)
    if aacas.engines.numba_available():
        import aacas.engines.compiled as compiled

        monkeypatch.setattr(compiled, "MIN_EPISODES_PER_THREAD", 8, raising=False)


OUTCOME_FIELDS = (
    "outcome",
    "steps",
    "end_time",
    "collision_time",
    "min_separation",
    "collided_with",
    "agent_min_separation",
)


def all_bytes(out: aacas.Outcomes, rows: Any = slice(None)) -> list[bytes]:
    """Every result of ``rows``, final poses included, as bytes."""
    arrays = [getattr(out, f)[rows] for f in OUTCOME_FIELDS]
    for u in (out.evader, *out.pursuers):
        arrays += [u.x[rows], u.y[rows], u.heading[rows]]
    return [np.ascontiguousarray(a).tobytes() for a in arrays]


def same_dataset(a: Any, b: Any) -> None:
    for key in (
        "outcome",
        "steps",
        "end_time",
        "collision_time",
        "min_separation",
        "collided_with",
    ):
        assert a[key].values.tobytes() == b[key].values.tobytes(), key
    assert a["agent_min_separation"].values.tobytes() == b["agent_min_separation"].values.tobytes()


def check_invariants(out: aacas.Outcomes) -> None:
    assert np.isin(out.outcome, [0, 1, 2]).all()
    assert not np.isnan(out.min_separation).any()
    assert (out.steps >= 1).all()
    assert out.agent_min_separation.shape == (len(out.outcome), len(out.pursuers))
    assert np.array_equal(out.agent_min_separation.min(axis=1), out.min_separation)
    hit = out.outcome == aacas.Outcome.COLLISION
    assert ((out.collided_with >= 0) == hit).all()
    assert (out.min_separation[hit] < 2.0).all() and (out.min_separation[~hit] >= 2.0).all()
    assert np.isfinite(out.evader.x).all() and np.isfinite(out.evader.heading).all()


# ---- the examples -------------------------------------------------------------------------
def test_the_examples_sweep_the_position_test() -> None:
    from examples import my_pursuer, turn_away

    for config in (turn_away.position_test(n=6), my_pursuer.position_test(n=6)):
        ds = sweep(config)
        assert ds["outcome"].shape == (6, 6)
        assert np.isin(ds["outcome"].values, [0, 1, 2]).all()
        assert 0.0 <= float(ds.aacas.success_rate()) <= 1.0
    assert turn_away.position_test().scenario.evader.kind == "turn_away"
    assert my_pursuer.position_test().scenario.pursuer.kind == "intercept"


def test_turn_away_keeps_its_distance_from_a_fixed_obstacle() -> None:
    # A fixed obstacle near the straight line to the goal. Flying straight at it, the
    # evader turns about with u = 2 wrap(pi - ...) and closes at most
    # v int cos(pi exp(-2 t)) dt ~ 0.8 m after it first comes within ``radius``.
    radii = [0.1, 3.0, 4.5, 6.0, 8.0]
    sc = scenario(
        {
            "evader": {"kind": "turn_away"},
            "pursuers": [],
            "obstacles": [{"coeffs_x": [10.0], "coeffs_y": [0.5]}],
        }
    )
    ds = sweep(
        aacas.SweepConfig(
            scenario=sc,
            axes=[
                aacas.Axis(field="evader.radius", values=radii),
                aacas.Axis(field="obstacles[0].coeffs_y[0]", values=[-1.5, -0.5, 0.0, 0.5]),
            ],
        )
    )
    sep = ds["min_separation"].values
    outcome = ds["outcome"].values
    # Without avoidance to speak of it flies into the obstacle ...
    assert (outcome[0] == aacas.Outcome.COLLISION).all()
    # ... with it, it never comes closer than radius - 0.85 m, and gets around.
    r = np.array(radii)[1:, None]
    assert (sep[1:] > r - 0.85).all() and (sep[1:] < r).all()
    assert (outcome[1:] == aacas.Outcome.GOAL).all()


def test_turn_away_heads_for_the_goal_when_nobody_is_near() -> None:
    # Far from everyone it flies the AACAS planner's go-to-goal heading, bit for bit.
    for pursuers in ([], [FAR]):
        games = [
            scenario({"evader": {"kind": kind, "goal_y": 5.0}, "pursuers": pursuers})
            for kind in ("turn_away", "aacas")
        ]
        a, b = (sim(aacas.build_setup(sc)) for sc in games)
        assert a.outcome[0] == aacas.Outcome.GOAL and a.min_separation[0] > 6.0
        assert all_bytes(a) == all_bytes(b)
    assert a.end_time[0] == pytest.approx((math.hypot(20.0, 5.0) - 1.0) / 4.0, abs=0.1)


def test_intercept_catches_a_straight_flying_evader() -> None:
    def caught(horizon: float) -> np.ndarray:
        sc = scenario(
            {
                "evader": {"kind": STRAIGHT, "goal_x": 1000.0},
                "pursuers": [{"kind": "intercept", "horizon": horizon}],
            }
        )
        ds = sweep(grid_sweep(sc, 11, 11))
        return ds["outcome"].values == aacas.Outcome.COLLISION

    ahead = np.linspace(0.0, 20.0, 11) >= 6.0
    one = caught(1.0)
    # Every pursuer that starts 6 m or more down the evader's path intercepts it ...
    assert one[ahead].all()
    # ... and leading by 1 s catches more than pure pursuit (horizon 0) does.
    pure = caught(0.0)
    assert one.sum() > pure.sum()


def test_intercept_aims_at_the_predicted_point() -> None:
    from examples.my_pursuer import Intercept

    comp = Intercept()
    target = aacas.core.kinematics.Unicycle.at(
        np.array([0.0]), np.array([0.0]), np.array([0.5]), np.array([4.0])
    )
    agent = aacas.core.kinematics.Unicycle.at(
        np.array([10.0]), np.array([-3.0]), np.array([0.0]), np.array([4.0])
    )
    params = {"horizon": np.array([2.0])}
    vx, vy = 4.0 * math.cos(0.5) + 1.0, 4.0 * math.sin(0.5)  # a wind of 1 m/s along x
    wind = (np.array([1.0]), np.array([0.0]))
    view = aacas.PursuerView(agent, target, np.zeros(1), None, wind)  # type: ignore[arg-type]
    assert view.target_vx[0] == pytest.approx(vx) and view.target_vy[0] == pytest.approx(vy)
    heading, _ = comp.command(view, params, {})
    assert heading[0] == pytest.approx(math.atan2(2.0 * vy + 3.0, 2.0 * vx - 10.0))
    start = comp.initial_heading(agent, target, params)
    assert start[0] == pytest.approx(
        math.atan2(8.0 * math.sin(0.5) + 3.0, 8.0 * math.cos(0.5) - 10.0)
    )


def _random_views(rng: np.random.Generator, n: int, k: int) -> tuple[Any, Any]:
    U = aacas.core.kinematics.Unicycle
    from aacas.components.base import Goal, Obstacles

    def pose() -> Any:
        return U.at(
            rng.uniform(-20, 20, n), rng.uniform(-20, 20, n), rng.uniform(-3, 3, n), np.full(n, 4.0)
        )

    me, other = pose(), pose()
    gx, gy = rng.uniform(-30, 30, n), rng.uniform(-30, 30, n)
    ex, ey = rng.uniform(-10, 10, (n, k)), rng.uniform(-10, 10, (n, k))
    d2 = ex * ex + ey * ey
    vx, vy = rng.uniform(-5, 5, (n, k)), rng.uniform(-5, 5, (n, k))
    obstacles = Obstacles(ex, ey, d2, np.sqrt(d2), vx, vy, np.hypot(vx, vy))
    goal = Goal(gx, gy, np.hypot(gx, gy))
    evader = aacas.EvaderView(me, goal, obstacles, np.zeros(n), None)
    tvx, tvy = rng.uniform(-5, 5, n), rng.uniform(-5, 5, n)
    # A wind that gives the target these ground velocities.
    wind = (tvx - other.speed * other.cos, tvy - other.speed * other.sin)
    pursuer = aacas.PursuerView(me, other, np.zeros(n), None, wind)  # type: ignore[arg-type]
    return evader, pursuer


def test_the_examples_rules_match_a_scalar_implementation() -> None:
    from examples.my_pursuer import Intercept
    from examples.turn_away import TurnAway

    rng = np.random.default_rng(11)
    n, k = 500, 3
    ev, pv = _random_views(rng, n, k)
    radius, horizon = rng.uniform(1, 12, n), rng.uniform(0, 3, n)
    flee, _ = TurnAway().command(ev, {"radius": radius}, {})
    aim, _ = Intercept().command(pv, {"horizon": horizon}, {})
    o, g, e, p = ev.obstacles, ev.goal, pv.target, pv.agent
    n_close = 0
    for i in range(n):
        j = min(range(k), key=lambda m: math.hypot(o.ex[i, m], o.ey[i, m]))
        if math.hypot(o.ex[i, j], o.ey[i, j]) < radius[i]:
            n_close += 1
            want = math.atan2(o.ey[i, j], o.ex[i, j])
        else:
            want = math.atan2(g.dy[i], g.dx[i])
        assert flee[i] == pytest.approx(want, abs=1e-12)
        ax = e.x[i] + horizon[i] * pv.target_vx[i]
        ay = e.y[i] + horizon[i] * pv.target_vy[i]
        assert aim[i] == pytest.approx(math.atan2(ay - p.y[i], ax - p.x[i]), abs=1e-12)
    assert 50 < n_close < n - 50  # both branches exercised


def test_memory_is_per_episode_whatever_the_batch(monkeypatch: pytest.MonkeyPatch) -> None:
    xs, ys = grid(8, 8)
    over = {"pursuer.x": xs, "pursuer.y": ys}

    def run(evader: dict[str, Any], **kw: Any) -> aacas.Outcomes:
        sc = scenario({"t_max": 8.0, "evader": evader, "pursuer": {"speed": 3.0}})
        return sim(aacas.build_setup(sc, over), **kw)

    held = run({"kind": STICKY, "hold": 1.0})
    check_invariants(held)
    small_workers(monkeypatch)
    for kw in ({"chunk_size": 5}, {"chunk_size": 16, "workers": 2}):
        assert all_bytes(run({"kind": STICKY, "hold": 1.0}, **kw)) == all_bytes(held), kw
    # Holding for 0 s is TurnAway, bit for bit; holding longer changes the game.
    assert all_bytes(run({"kind": STICKY, "hold": 0.0})) == all_bytes(run({"kind": "turn_away"}))
    assert not np.array_equal(held.steps, run({"kind": "turn_away"}).steps)


# ---- every registered kind, on every engine that claims it ------------------------------
#: Small value tables for the HJ kinds (the defaults take a minute to compute once).
SMALL_TABLE = {"nodes": 21, "horizon": 1.0}


def _kind_scenario(role: str, kind: str) -> aacas.Scenario:
    if role == "evader":
        extra = {"variant": "both"} if kind == "aacas" else {}
        extra = SMALL_TABLE if kind == "hj_optimal" else extra
        return scenario({"evader": {"kind": kind, **extra}})
    extra = SMALL_TABLE if kind == "hj_optimal" else {}
    return scenario({"evader": {"variant": "both"}, "pursuers": [{"kind": kind, **extra}]})


KINDS = [("evader", k) for k in sorted(set(kinds("evader")) | set(EXAMPLE_EVADERS))] + [
    ("pursuer", k) for k in sorted(set(kinds("pursuer")) | set(EXAMPLE_PURSUERS))
]


@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.parametrize(("role", "kind"), KINDS, ids=[f"{r}-{k}" for r, k in KINDS])
def test_every_kind_runs_and_does_not_depend_on_batching(
    monkeypatch: pytest.MonkeyPatch, role: str, kind: str, engine: str
) -> None:
    assert kind in kinds(role)
    config = grid_sweep(_kind_scenario(role, kind).with_values({"t_max": 8.0}), 10, 10)
    xs, ys = grid(10, 10)
    setup = aacas.build_setup(config.scenario, {"pursuer.x": xs, "pursuer.y": ys})
    if not claim(engine, setup):
        return  # the engine said so, naming the component (checked in claim)
    out = sim(setup, engine=engine)
    check_invariants(out)
    ds = sweep(config, engine=engine)
    for key in ("outcome", "steps", "min_separation", "collided_with"):
        assert ds[key].values.ravel().tobytes() == getattr(out, key).tobytes(), key
    reference = all_bytes(out)
    assert all_bytes(sim(setup, engine=engine, chunk_size=64)) == reference
    small_workers(monkeypatch)
    seen: list[int] = []
    split = sim(setup, engine=engine, workers=2, chunk_size=16, progress=seen.append)
    assert all_bytes(split) == reference
    assert sum(seen) == setup.n


MIRRORED = [
    ({"variant": "original"}, "lead_point"),
    ({"variant": "both"}, "lead_point"),
    ({"variant": "radius", "rules": "v2", "u_max": 2.0}, "lead_point"),
    ({"kind": "turn_away"}, "lead_point"),
    ({"variant": "both"}, "intercept"),
]


@pytest.mark.parametrize(
    ("evader", "pursuer"),
    MIRRORED,
    ids=["-".join(map(str, e.values())) + f"-{p}" for e, p in MIRRORED],
)
def test_the_position_test_is_mirror_symmetric(evader: dict[str, Any], pursuer: str) -> None:
    # Evader at the origin heading +x to (20, 0): the game is symmetric about the x
    # axis. Every outcome, step count and hit mirrors exactly; the floating-point
    # values agree to rounding only (wrap(-a) is not -wrap(a) bit for bit).
    sc = scenario({"evader": evader, "pursuers": [{"kind": pursuer}]})
    xs, ys = grid(9, 11)
    a = sim(aacas.build_setup(sc, {"pursuer.x": xs, "pursuer.y": ys}))
    b = sim(aacas.build_setup(sc, {"pursuer.x": xs, "pursuer.y": -ys}))
    for f in ("outcome", "steps", "collided_with"):
        assert np.array_equal(getattr(a, f), getattr(b, f)), f
    assert np.allclose(a.min_separation, b.min_separation, rtol=0, atol=1e-8)
    off = ys != 0.0
    for u, v in ((a.evader, b.evader), (a.pursuer, b.pursuer)):
        assert np.allclose(u.x[off], v.x[off], rtol=0, atol=1e-8)
        assert np.allclose(u.y[off], -v.y[off], rtol=0, atol=1e-8)
        assert np.allclose(u.cos[off], v.cos[off], rtol=0, atol=1e-8)
        assert np.allclose(u.sin[off], -v.sin[off], rtol=0, atol=1e-8)


def _first_side(evader: dict[str, Any], x: float) -> float:
    """The sign of the evader's y when it first leaves the x axis (pursuer at (x, 0))."""
    sc = scenario({"evader": evader, "pursuer": {"x": x, "y": 0.0}})
    _, traj = aacas.record(aacas.build_setup(sc))
    y = np.nan_to_num(traj.evader.y[:, 0])
    return float(np.sign(y[np.flatnonzero(y)[0]]))


def test_on_the_axis_tie_breaks_pick_a_side() -> None:
    # A pursuer on the axis makes the game its own mirror image, and two ties decide
    # the side the evader leaves to: AACAS decides its orbit with lateral_pred == 0,
    # and ``>= 0`` orbits clockwise (w = +1), to +y; an exact reversal (TurnAway's
    # "away" is heading + pi) is wrapped to -pi, a clockwise turn, to -y.
    for variant in ("original", "both"):
        for x in (10.0, 16.0):
            assert _first_side({"variant": variant}, x) == 1.0
    for x in (6.0, 10.0, 16.0):
        assert _first_side({"kind": "turn_away"}, x) == -1.0


# ---- randomness ---------------------------------------------------------------------------
def _wander(seed: int = 0) -> aacas.Scenario:
    return scenario({"seed": seed, "evader": {"variant": "both"}, "pursuers": [{"kind": WANDER}]})


def test_random_episodes_do_not_depend_on_their_batch(monkeypatch: pytest.MonkeyPatch) -> None:
    sc = _wander()
    x, y, episode = 8.0, 3.0, 17

    def run(xs: Any, ys: Any, ids: Any, **kw: Any) -> aacas.Outcomes:
        over = {"pursuer.x": np.asarray(xs, float), "pursuer.y": np.asarray(ys, float)}
        setup = aacas.build_setup(sc, over, episodes=np.asarray(ids))
        return sim(setup, **kw)

    alone = all_bytes(run([x], [y], [episode]))
    copies = run([x] * 40, [y] * 40, [episode] * 40)
    for i in range(40):
        assert all_bytes(copies, slice(i, i + 1)) == alone
    rng = np.random.default_rng(5)
    n, at = 120, 77
    xs, ys = rng.uniform(0, 20, n), rng.uniform(-10, 10, n)
    ids = rng.integers(0, 10_000, n)
    xs[at], ys[at], ids[at] = x, y, episode
    others = run(xs, ys, ids)
    assert all_bytes(others, slice(at, at + 1)) == alone
    small_workers(monkeypatch)
    for kw in ({"chunk_size": 16}, {"workers": 2, "chunk_size": 64}):
        assert all_bytes(run(xs, ys, ids, **kw)) == all_bytes(others), kw
    # The walk really is random: episodes with other indices go elsewhere.
    moved = run([x] * 20, [y] * 20, np.arange(20))
    assert len(np.unique(moved.pursuer.x)) == 20


def test_random_sweep_equals_its_tiles_and_its_episodes() -> None:
    config = grid_sweep(_wander(), 7, 9)
    ds = sweep(config)
    tiling = Tiling(config.shape, (3, 4))
    for tile in range(tiling.count):
        got = compute_tile(config, tiling, tile)
        region = tiling.region(tile)
        for key, values in got.items():
            assert values.tobytes() == ds[key].values[region].tobytes(), (tile, key)
    # A cell is the episode with its flat index, run alone.
    i, j = 4, 6
    sc = config.scenario.with_values(
        {"pursuer.x": float(ds["pursuer_x"][i]), "pursuer.y": float(ds["pursuer_y"][j])}
    )
    one = sim(aacas.build_setup(sc, episodes=np.array([i * 9 + j])))
    for key in ("outcome", "steps", "min_separation", "end_time"):
        assert getattr(one, key)[0] == ds[key].values[i, j], key


def test_the_seed_changes_random_episodes() -> None:
    xs, ys = grid(5, 5)
    over = {"pursuer.x": xs, "pursuer.y": ys}
    a = sim(aacas.build_setup(_wander(0), over))
    b = sim(aacas.build_setup(_wander(1), over))
    again = sim(aacas.build_setup(_wander(0), over))
    assert all_bytes(a) == all_bytes(again)
    assert (a.pursuer.x != b.pursuer.x).mean() > 0.9


def test_random_numbers_are_uniform_and_keyed() -> None:
    from aacas.components.base import Randoms, episode_keys

    key = episode_keys(0, np.arange(20_000))
    u = Randoms(key, np.zeros(20_000, dtype=np.int64), 1).uniform()
    assert (u >= 0).all() and (u < 1).all()
    assert abs(u.mean() - 0.5) < 0.01 and abs(u.var() - 1 / 12) < 0.005
    z = Randoms(key, np.full(20_000, 3, dtype=np.int64), 1).normal(2)
    assert abs(z.mean()) < 0.03 and abs(z.std() - 1.0) < 0.03
    # Rows are independent of each other: row 7's numbers are row 7's, in any batch.
    sub = Randoms(key[[7, 3]], np.zeros(2, dtype=np.int64), 1).uniform()
    assert sub[0] == u[7] and sub[1] == u[3]
    other_stream = Randoms(key, np.zeros(20_000, dtype=np.int64), 1).uniform(1)
    other_agent = Randoms(key, np.zeros(20_000, dtype=np.int64), 2).uniform()
    assert abs(np.corrcoef(u, other_stream)[0, 1]) < 0.03
    assert abs(np.corrcoef(u, other_agent)[0, 1]) < 0.03


# ---- several agents -------------------------------------------------------------------------
FAR = {"kind": "lead_point", "x": 0.0, "y": 40.0, "speed": 1.0}
HEAD_ON = {"kind": "lead_point", "x": 12.0, "y": 0.5, "heading": math.pi}


def test_collided_with_names_the_pursuer_hit() -> None:
    for pursuers, hit in (([FAR, HEAD_ON], 1), ([HEAD_ON, FAR], 0)):
        sc = scenario({"evader": {"kind": STRAIGHT, "goal_x": 1000.0}, "pursuers": pursuers})
        out = sim(aacas.build_setup(sc))
        check_invariants(out)
        assert out.outcome[0] == aacas.Outcome.COLLISION
        assert out.collided_with[0] == hit
        assert out.agent_min_separation.shape == (1, 2)
        assert out.agent_min_separation[0, hit] < 2.0 < out.agent_min_separation[0, 1 - hit]
        assert len(out.pursuers) == 2


def test_a_second_pursuers_field_sweeps() -> None:
    sc = scenario({"evader": {"kind": STRAIGHT, "goal_x": 1000.0}, "pursuers": [FAR, HEAD_ON]})
    xs = [8.0, 12.0, 16.0, 20.0]
    config = aacas.SweepConfig(
        scenario=sc,
        axes=[
            aacas.Axis(field="pursuers[1].x", values=xs),
            aacas.Axis(field="pursuers[0].speed", values=[1.0, 2.0]),
        ],
    )
    ds = sweep(config)
    assert ds["outcome"].dims == ("pursuers_1_x", "pursuers_0_speed")
    assert ds["pursuers_1_x"].attrs["units"] == "m"
    assert list(ds["agent"].values) == ["pursuers[0]", "pursuers[1]"]
    assert (ds["collided_with"] == 1).all()
    # Head-on at a closing speed of 8 m/s: hit when the gap (x - 2 m) is closed.
    t = ds["collision_time"].values[:, 0]
    assert np.allclose(t, (np.array(xs) - 2.0) / 8.0, atol=0.03)
    per = ds["agent_min_separation"]
    assert per.dims == ("pursuers_1_x", "pursuers_0_speed", "agent")
    assert np.array_equal(per.min("agent").values, ds["min_separation"].values)
    # The first pursuer is faster in the second column, so it gets closer.
    assert (per.sel(agent="pursuers[0]").diff("pursuers_0_speed") < 0).all()


def test_scripted_obstacles_sweep_by_index() -> None:
    sc = scenario(
        {
            "evader": {"kind": STRAIGHT, "goal_x": 1000.0},
            "pursuers": [FAR],
            "obstacles": [{"coeffs_x": [10.0, 0.0], "coeffs_y": [0.0, 0.0]}],
        }
    )
    specs = {s.path for s in scenario_fields(sc)}
    assert {"obstacles[0].coeffs_x[0]", "obstacles[0].coeffs_y[1]"} <= specs
    cs = [6.0, 10.0, 14.0]
    config = aacas.SweepConfig(
        scenario=sc,
        axes=[
            aacas.Axis(field="obstacles[0].coeffs_x[0]", values=cs),
            aacas.Axis(field="obstacles[0].coeffs_x[1]", values=[0.0, -2.0]),
        ],
    )
    ds = sweep(config)
    assert list(ds["agent"].values) == ["pursuers[0]", "obstacles[0]"]
    assert (ds["collided_with"] == 1).all()  # pursuers first, then scripted obstacles
    c = np.array(cs)[:, None]
    speed = 4.0 - np.array([0.0, -2.0])[None, :]  # closing speed (m/s)
    assert np.allclose(ds["collision_time"].values, (c - 2.0) / speed, atol=0.02)


def test_no_pursuer_and_a_disabled_one() -> None:
    none = sim(aacas.build_setup(scenario({"pursuers": []})))
    off = sim(aacas.build_setup(scenario({"pursuer": {"enabled": False}})))
    for out in (none, off):
        assert out.outcome[0] == aacas.Outcome.GOAL
        assert out.agent_min_separation.shape == (1, 0) and out.min_separation[0] == math.inf
        assert out.collided_with[0] == -1
    assert all_bytes(none) == all_bytes(off)


# ---- wind -------------------------------------------------------------------------------------
def _windy(data: dict[str, Any], wind: tuple[float, float]) -> tuple[aacas.Outcomes, Any]:
    xs, ys = grid(5, 5)
    sc = scenario({**data, "wind_x": wind[0], "wind_y": wind[1]})
    return aacas.record(aacas.build_setup(sc, {"pursuer.x": xs, "pursuer.y": ys}))


def _relative_gap(a: Any, b: Any) -> float:
    """Largest difference (m) between two recordings' pursuer-minus-evader positions."""
    n = min(len(a.t), len(b.t))
    gaps = [
        (getattr(a.pursuer, f) - getattr(a.evader, f))[:n]
        - (getattr(b.pursuer, f) - getattr(b.evader, f))[:n]
        for f in ("x", "y")
    ]
    return float(max(np.nanmax(np.abs(g)) for g in gaps))


def test_uniform_wind_moves_a_same_time_game_with_it() -> None:
    # The evader flees the pursuer it sees at the same instant; the pursuer's rule does
    # not look at positions. Both depend on relative state only, so the same wind on
    # both carries the whole game with it: the relative motion agrees to rounding.
    data = {"seed": 3, "evader": {"kind": FLEE, "goal_x": 1000.0}, "pursuers": [{"kind": WANDER}]}
    calm, a = _windy(data, (0.0, 0.0))
    windy, b = _windy(data, (1.5, -0.7))
    assert np.array_equal(calm.outcome, windy.outcome)
    assert np.array_equal(calm.steps, windy.steps)
    assert np.allclose(calm.min_separation, windy.min_separation, rtol=0, atol=1e-9)
    assert _relative_gap(a, b) < 1e-9
    assert np.allclose(a.evader.heading, b.evader.heading, rtol=0, atol=1e-9, equal_nan=True)
    assert np.allclose(a.pursuer.heading, b.pursuer.heading, rtol=0, atol=1e-9, equal_nan=True)
    # ... while the game as a whole drifts with the wind.
    ok = ~np.isnan(a.evader.x)
    t = np.broadcast_to(a.t[:, None], ok.shape)
    assert np.allclose((b.evader.x - a.evader.x)[ok], 1.5 * t[ok], rtol=0, atol=1e-9)
    assert np.allclose((b.evader.y - a.evader.y)[ok], -0.7 * t[ok], rtol=0, atol=1e-9)


def test_wind_changes_a_pursuit_only_at_first_order_in_dt() -> None:
    # A pursuer sees the evader *after* the evader's move this step, wind drift
    # included, from where it stood before its own move: under wind its aim is off by
    # wind * dt. A lead-point pursuit of a straight flier is thus wind-invariant only
    # as dt -> 0: the relative motion differs by O(dt).
    gaps = []
    for dt in (0.01, 0.005):
        data = {"dt": dt, "t_max": 3.0, "evader": {"kind": STRAIGHT, "goal_x": 1000.0}}
        calm, a = _windy(data, (0.0, 0.0))
        windy, b = _windy(data, (1.5, -0.7))
        assert np.array_equal(calm.outcome, windy.outcome)
        gaps.append(_relative_gap(a, b))
    assert 1e-4 < gaps[0] < 0.05
    assert 0.4 < gaps[1] / gaps[0] < 0.6


def test_constant_wind_drifts_a_lone_evader() -> None:
    def run(wx: float, wy: float) -> tuple[aacas.Outcomes, Any]:
        sc = scenario(
            {
                "wind_x": wx,
                "wind_y": wy,
                "pursuers": [],
                "evader": {"kind": STRAIGHT, "goal_x": 1000.0, "heading": 0.3},
            }
        )
        return aacas.record(aacas.build_setup(sc))

    calm, a = run(0.0, 0.0)
    windy, b = run(-2.0, 1.0)
    assert calm.outcome[0] == windy.outcome[0] == aacas.Outcome.TIMEOUT
    assert calm.steps[0] == windy.steps[0] == 1501
    t = a.t
    assert np.allclose(a.evader.x[:, 0], 4.0 * math.cos(0.3) * t, rtol=0, atol=1e-9)
    assert np.allclose(b.evader.x[:, 0] - a.evader.x[:, 0], -2.0 * t, rtol=0, atol=1e-9)
    assert np.allclose(b.evader.y[:, 0] - a.evader.y[:, 0], 1.0 * t, rtol=0, atol=1e-9)
    assert np.array_equal(a.evader.heading, b.evader.heading)
    end = windy.end_time[0]
    assert windy.evader.x[0] == pytest.approx(calm.evader.x[0] - 2.0 * end, abs=1e-9)


def test_wind_shows_in_what_the_agents_see() -> None:
    # The pursuer sees the evader's ground velocity (air velocity plus wind), the
    # evader sees each pursuer's ground velocity and its airspeed.
    SEEN.clear()
    sc = scenario(
        {
            "wind_x": 1.0,
            "wind_y": 2.0,
            "t_max": 0.05,
            "evader": {"kind": f"{__name__}:Watch", "heading": 0.4},
            "pursuers": [{"kind": f"{__name__}:Spy", "x": 30.0, "heading": 2.0, "speed": 3.0}],
        }
    )
    sim(aacas.build_setup(sc))
    vx, vy, h = SEEN["target"]
    assert vx[0] == pytest.approx(4.0 * math.cos(h[0]) + 1.0)
    assert vy[0] == pytest.approx(4.0 * math.sin(h[0]) + 2.0)
    ox, oy, speed = SEEN["obstacles"]
    assert ox[0, 0] == pytest.approx(3.0 * math.cos(2.0) + 1.0)
    assert oy[0, 0] == pytest.approx(3.0 * math.sin(2.0) + 2.0)
    assert speed[0, 0] == 3.0


# ---- configs ------------------------------------------------------------------------------------
SMALL_TOML = """
preset = "paper-v1"

[scenario.evader]
kind = "turn_away"
radius = 4.0

[[scenario.pursuers]]
kind = "{pursuer}"
horizon = 0.5

[[axes]]
field = "pursuer.x"
linspace = [0, 20, 5]

[[axes]]
field = "evader.radius"
values = [3.0, 6.0]
"""


def test_kinds_by_name_and_by_import_path_from_toml() -> None:
    from examples import my_pursuer

    by_name = aacas.SweepConfig.from_dict(tomllib.loads(SMALL_TOML.format(pursuer="intercept")))
    path = "examples.my_pursuer:Intercept"
    by_path = aacas.SweepConfig.from_dict(tomllib.loads(SMALL_TOML.format(pursuer=path)))
    assert by_path.scenario.pursuer.kind == path
    assert by_path.scenario.pursuer.horizon == 0.5  # type: ignore[attr-defined]
    assert by_name.scenario.evader.radius == 4.0  # type: ignore[attr-defined]
    same_dataset(sweep(by_name), sweep(by_path))
    # The example's own TOML, by path, is the registered kind's sweep.
    config = my_pursuer.from_toml()
    assert config.scenario.pursuer.kind == path and config.shape == (50, 50)
    assert config.scenario.evader.variant == "both"  # type: ignore[attr-defined]


def test_a_dict_names_a_kind_by_import_path() -> None:
    sc = aacas.Scenario.from_dict(
        {"evader": {"kind": STRAIGHT}, "pursuers": [{"kind": "examples.my_pursuer:Intercept"}]}
    )
    out = sim(aacas.build_setup(sc))
    check_invariants(out)
    assert type(sc.pursuer).__name__ == "InterceptConfig"


@pytest.mark.parametrize(
    ("data", "needle"),
    [
        ({"pursuers": [{"kind": "nope"}]}, "pursuers[0].kind = 'nope'"),
        ({"pursuers": [{}, {"kind": "nope"}]}, "pursuers[1].kind = 'nope'"),
        ({"pursuer": {"kind": "nope"}}, "pursuers[0].kind = 'nope'"),
        ({"evader": {"kind": "nope"}}, "evader.kind = 'nope'"),
        ({"pursuers": [{"kind": "examples.my_pursuer:Nope"}]}, "cannot import"),
        ({"pursuers": [{"kind": "no_such_module:Thing"}]}, "cannot import"),
        ({"evader": {"kind": "examples.my_pursuer:Intercept"}}, "not an aacas.Evader"),
        ({"pursuers": [{"kind": "intercept", "horizn": 1.0}]}, "pursuers[0].horizn: unknown key"),
        ({"pursuers": [{"kind": "intercept", "horizon": -1.0}]}, "pursuers[0].horizon = -1.0"),
        ({"evader": {"kind": "turn_away", "radius": 0.0}}, "evader.radius = 0.0"),
        ({"evader": {"kind": "turn_away", "variant": "both"}}, "evader.variant: unknown key"),
    ],
)
def test_config_errors_name_the_field(data: dict[str, Any], needle: str) -> None:
    with pytest.raises(ConfigError) as err:
        aacas.Scenario.from_dict(data, base=aacas.preset("paper-v1"))
    assert needle in str(err.value)


def test_an_unknown_kind_in_a_sweep_file_names_the_field() -> None:
    text = SMALL_TOML.format(pursuer="intercpt")
    with pytest.raises(ConfigError, match=r"pursuers\[0\]\.kind = 'intercpt'.*intercept"):
        aacas.SweepConfig.from_dict(tomllib.loads(text))


def test_a_kinds_fields_are_scenario_fields() -> None:
    sc = scenario(
        {
            "evader": {"kind": "turn_away"},
            "pursuers": [{"kind": "lead_point"}, {"kind": "intercept", "horizon": 2.0}],
        }
    )
    specs = {s.path: s for s in scenario_fields(sc)}
    assert specs["evader.radius"].units == "m" and specs["evader.radius"].default == 6.0
    assert specs["pursuers[1].horizon"].units == "s" and specs["pursuers[1].horizon"].default == 2.0
    assert specs["pursuers[0].lead"].units == "-"
    assert specs["evader.radius"].per_episode and not specs["evader.radius"].categorical
    assert "evader.variant" not in specs and "pursuers[1].lead" not in specs
    assert sc.get("pursuers[1].horizon") == 2.0
    assert sc.with_values({"evader.radius": 3.0}).get("evader.radius") == 3.0
    # A kind's fields sweep like any other, per episode.
    setup = aacas.build_setup(sc, {"evader.radius": np.array([2.0, 4.0])})
    assert np.array_equal(setup.evader.params["radius"], [2.0, 4.0])
    assert np.array_equal(setup.pursuers[1].params["horizon"], [2.0, 2.0])


def test_register_takes_a_config_without_a_kind_default() -> None:
    class Bare(aacas.Evader):
        kind = "bare_test_kind"

        class Config(aacas.EvaderConfig):
            radius: float = Field(6.0, gt=0, description="turn away within this (m)")

        def command(self, view, params, memory):
            return np.arctan2(view.goal.dy, view.goal.dx), memory

    try:
        aacas.register(Bare)
        sc = aacas.Scenario.from_dict({"evader": {"kind": "bare_test_kind"}})
        assert sc.evader.kind == "bare_test_kind"
    finally:
        EVADERS.pop("bare_test_kind", None)
        _instances.pop(("evader", "bare_test_kind"), None)


def test_every_numeric_field_has_units() -> None:
    sc = scenario({"pursuers": [{"kind": "lead_point"}, {"kind": "intercept"}]})
    missing = [s.path for s in scenario_fields(sc) if not s.categorical and not s.units]
    assert missing == []


# ---- engines ---------------------------------------------------------------------------------
USER_GAMES = {
    "turn_away": {"evader": {"kind": "turn_away"}},
    "intercept": {"pursuers": [{"kind": "intercept"}]},
    "straight": {"evader": {"kind": STRAIGHT}},
}


@pytest.mark.parametrize("which", list(USER_GAMES))
def test_components_without_a_compiled_rule_run_on_numpy(which: str) -> None:
    setup = aacas.build_setup(scenario(USER_GAMES[which]))
    with pytest.raises(ConfigError, match="engine"):
        aacas.engines.choose("numba", setup)
    with pytest.raises(ConfigError):
        sim(setup, engine="numba")
    choice = aacas.engines.choose("auto", setup)
    assert choice.engine == "numpy" and choice.reason
    assert aacas.engines.choose("numpy", setup) == aacas.engines.Choice("numpy")
    auto = sim(setup, engine="auto")
    assert all_bytes(auto) == all_bytes(sim(setup))


@pytest.mark.parametrize("which", list(USER_GAMES))
def test_the_fallback_names_the_component(which: str) -> None:
    paper = aacas.build_setup(aacas.preset("paper-v1"))
    if aacas.engines.choose("auto", paper).engine != "numba":
        pytest.skip(
            "the compiled engine does not run the built-in game here: "
            f"{aacas.engines.choose('auto', paper).reason}"
        )
    setup = aacas.build_setup(scenario(USER_GAMES[which]))
    # The kind or the class, e.g. turn_away or TurnAway.
    name = re.compile(which.replace("_", "_?"), re.IGNORECASE)
    with pytest.raises(ConfigError, match=name):
        aacas.engines.choose("numba", setup)
    reason = aacas.engines.choose("auto", setup).reason
    assert reason is not None and name.search(reason)
