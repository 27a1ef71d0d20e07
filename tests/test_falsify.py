"""Falsification: the searches, the objective, the scripted pursuers, replay, maps and errors."""

from __future__ import annotations

import math
import re
import sys
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, get_args

import numpy as np
import pytest
from typer.testing import CliRunner

import aacas
from aacas import AacasError, ConfigError
from aacas.cli import app
from aacas.engines import record, simulate
from aacas.outputs.episode import run_episode
from aacas.scenario.build import build_setup
from aacas.scenario.models import Scenario
from aacas.scenario.presets import preset
from aacas.studies.falsify import (
    OPTIMISERS,
    FalsifyConfig,
    FalsifySweep,
    Method,
    Optimiser,
    Problem,
    UniformRandom,
    compute_cells,
    falsify,
    falsify_grid,
    open_grid,
    problem,
    search,
)

runner = CliRunner()
TWO_PI = 2.0 * math.pi
K = 6  # segments in these tests: one kernel, compiled once


def cfg(**fields: Any) -> FalsifyConfig:
    base: dict[str, Any] = {"budget": 200, "population": 50, "turns": {"segments": K, "u_max": 3.0}}
    return FalsifyConfig(**{**base, **fields})


def paper(**fields: Any) -> Scenario:
    return preset("paper-v1", evader__variant="both", **fields)


# ---- the search methods on known functions ----------------------------------------------------
@dataclass(frozen=True)
class Sphere(Problem):
    """A shifted sphere ``|x - c|^2 - offset`` in place of the simulations."""

    centre: np.ndarray = field(default_factory=lambda: np.zeros(1))
    offset: float = 0.0

    def evaluate(
        self, live: np.ndarray, x: np.ndarray, engine: str = "auto", workers: int = 1
    ) -> np.ndarray:
        return ((x - self.centre) ** 2).sum(axis=-1) - self.offset


def sphere(centre: list[float], cells: int = 1, offset: float = 0.0) -> Sphere:
    d = len(centre)
    lo, hi = np.full((cells, d), -5.0), np.full((cells, d), 5.0)
    names = tuple(f"x{i}" for i in range(d))
    return Sphere(preset("paper-v1"), names, {}, {}, lo, hi, None, np.array(centre), offset)


@pytest.mark.parametrize("method", ["ce", "cmaes"])
def test_ce_and_cmaes_find_the_minimum_of_a_shifted_sphere(method: str) -> None:
    centre = [1.0, -2.0, 0.5, 3.0]
    config = cfg(method=method, budget=3000, population=100, stop_at_first=False)
    res = search(sphere(centre, offset=-1.0), config)  # rho >= 1: never falsified
    assert res.simulations[0] == 3000
    assert res.best_rho[0] - 1.0 < 5e-3  # CE: within its spread floor (0.02 of the range)
    np.testing.assert_allclose(res.decision[0], centre, atol=0.05)
    baseline = search(sphere(centre, offset=-1.0), config.model_copy(update={"method": "random"}))
    assert baseline.best_rho[0] - 1.0 > 10 * (res.best_rho[0] - 1.0)


def test_ce_minimises_a_quadratic_in_every_cell_at_once() -> None:
    # Three cells of a quadratic: each cell's search is its own (keyed by its cell index).
    config = cfg(budget=2000, population=100, stop_at_first=False)
    res = search(sphere([0.5, -4.0], cells=3), config, np.array([7, 8, 9]))
    np.testing.assert_allclose(res.decision, [[0.5, -4.0]] * 3, atol=0.05)
    alone = search(sphere([0.5, -4.0], cells=1), config, np.array([8]))
    assert alone.best_rho[0] == res.best_rho[1]
    np.testing.assert_array_equal(alone.decision[0], res.decision[1])


def test_a_search_stops_at_its_first_falsification() -> None:
    # The sphere dips below 0 within 1 of the centre: found, then stopped.
    res = search(sphere([2.0, 2.0], offset=1.0), cfg(budget=5000, population=50))
    assert res.falsified[0] and res.best_rho[0] < 0
    assert res.simulations[0] < 5000 and res.simulations[0] % 50 == 0
    assert 0 < res.first_falsified[0] <= res.simulations[0]


# ---- the optimisers' ask-tell protocol --------------------------------------------------------
CENTRE = np.array([1.0, -2.0, 0.5])


def minimise(opt: Optimiser, budget: int, population: int) -> tuple[float, np.ndarray]:
    """Drive ``opt`` by hand on ``|x - CENTRE|^2`` over [-5, 5]^3: the best value and point."""
    best, best_x, used = math.inf, np.full(3, np.nan), 0
    while used < budget:
        n = min(population, budget - used)
        x = opt.ask(n)
        assert x.shape == (n, 3) and np.all((x >= -5.0) & (x <= 5.0))
        f = ((x - CENTRE) ** 2).sum(axis=1)
        opt.tell(x, f)
        if f.min() < best:
            best, best_x = float(f.min()), x[np.argmin(f)]
        used += n
    return best, best_x


@pytest.mark.parametrize(
    ("method", "tol_f", "tol_x"), [("ce", 5e-3, 0.05), ("cmaes", 1e-8, 1e-3), ("random", 1.0, 1.0)]
)
def test_each_optimiser_minimises_a_quadratic_through_ask_and_tell(
    method: str, tol_f: float, tol_x: float
) -> None:
    config = cfg(method=method, budget=2010, population=50)
    lo, hi = np.full(3, -5.0), np.full(3, 5.0)
    opt = OPTIMISERS[method](config, lo, hi, 0)
    assert isinstance(opt, Optimiser)
    best, x = minimise(opt, 2010, 50)  # the last population is short: 10
    assert best < tol_f
    np.testing.assert_allclose(x, CENTRE, atol=tol_x)
    again, _ = minimise(OPTIMISERS[method](config, lo, hi, 0), 2010, 50)
    assert again == best  # the same seed and cell: the same candidates
    other, _ = minimise(OPTIMISERS[method](config, lo, hi, 1), 2010, 50)
    assert other != best  # another cell: its own random numbers


def test_every_method_has_its_optimiser() -> None:
    assert set(OPTIMISERS) == set(get_args(Method))


class Compass:
    """A user's optimiser: compass search from the box's centre, its step halved when stuck."""

    def __init__(self, config: FalsifyConfig, lo: np.ndarray, hi: np.ndarray, cell: int) -> None:
        self.x, self.step, self.f = (lo + hi) / 2.0, (hi - lo) / 4.0, math.inf
        self.cell = cell

    def ask(self, n: int) -> np.ndarray:
        d = self.x.size
        moves = np.concatenate([np.zeros((1, d)), np.eye(d), -np.eye(d)]) * self.step
        return (self.x + moves)[np.arange(n) % (2 * d + 1)]

    def tell(self, x: np.ndarray, rho: np.ndarray) -> None:
        assert x.shape == (rho.size, self.x.size)
        if rho.min() < self.f:
            self.f, self.x = float(rho.min()), x[np.argmin(rho)]
        else:
            self.step = self.step / 2.0


def test_a_user_optimiser_class_runs_through_the_protocol() -> None:
    made: list[Compass] = []

    def compass(config: FalsifyConfig, lo: np.ndarray, hi: np.ndarray, cell: int) -> Compass:
        made.append(Compass(config, lo, hi, cell))
        return made[-1]

    config = cfg(method="cmaes", budget=605, population=10, stop_at_first=False)
    res = search(sphere([0.5, -4.0], cells=2), config, np.array([3, 9]), optimiser=compass)
    assert [m.cell for m in made] == [3, 9]  # one per cell, keyed by its grid index
    assert res.simulations.tolist() == [605, 605]
    np.testing.assert_allclose(res.decision, [[0.5, -4.0]] * 2, atol=1e-3)
    assert res.best_rho.tolist() == [m.f for m in made]
    # The class itself, on a scenario: the search's bookkeeping is the optimiser's.
    found = falsify(paper(pursuer__x=14.0, pursuer__y=6.0), cfg(budget=120), optimiser=Compass)
    assert found.simulations == 120 or (found.falsified and found.simulations % 50 == 0)
    assert found.history.attrs["optimiser"] == "Compass"
    assert found.history["best_rho"].values[-1] == found.best_rho


def test_a_registered_optimiser_passed_in_is_the_method() -> None:
    sc = paper(pursuer__x=14.0, pursuer__y=6.0)
    config = cfg(budget=150, stop_at_first=False)
    given = falsify(sc, config, optimiser=UniformRandom)  # method "ce", replaced
    named = falsify(sc, config.model_copy(update={"method": "random"}))
    assert given.best_rho == named.best_rho and given.decision == named.decision
    assert given.history.equals(named.history)  # values, not attributes


def test_an_optimiser_asking_the_wrong_shape_is_an_error() -> None:
    class Short(UniformRandom):
        def ask(self, n: int) -> np.ndarray:
            return super().ask(n)[:-1]

    with pytest.raises(AacasError, match=r"optimiser Short: asked for 50 candidates of 2"):
        search(sphere([0.0, 0.0]), cfg(), optimiser=Short)


# ---- the objective ------------------------------------------------------------------------------
@pytest.mark.parametrize("engine", ["numpy", "numba"])
def test_rho_is_the_recorded_min_distance_less_the_radius(engine: str) -> None:
    sc = paper(pursuer__x=12.0, pursuer__y=4.0, collision_radius=1.5)
    prob = problem(sc, cfg())
    x = np.random.default_rng(3).uniform(-3.0, 3.0, (1, 5, K))
    rho = prob.evaluate(np.array([0]), x, engine)[0]
    for j in range(5):
        _, traj = record(build_setup(prob.counterexample(0, x[0, j])))
        e, p = traj.evader, traj.pursuers[0]
        d = np.hypot(e.x - p.x, e.y - p.y)[:, 0]
        expected = np.nanmin(d) - 1.5
        tol = 0.0 if engine == "numpy" else 1e-9
        assert abs(rho[j] - expected) <= tol, (j, rho[j], expected)


def test_rho_is_negative_exactly_when_the_episode_collides() -> None:
    sc = paper(pursuer__x=5.0, pursuer__y=0.0)  # just ahead: some turn sequences collide
    prob = problem(sc, cfg())
    x = np.random.default_rng(5).uniform(-3.0, 3.0, (1, 64, K))
    rho = prob.evaluate(np.array([0]), x, "numba")[0]
    over = {n: x[0, :, d] for d, n in enumerate(prob.names)}
    over |= {k: np.repeat(v, 64) for k, v in prob.fixed.items()}
    out = simulate(build_setup(prob.scenario, over, 64, episodes=np.zeros(64, int)), engine="numba")
    np.testing.assert_array_equal(rho < 0, out.collided)
    assert out.collided.any() and not out.collided.all()


# ---- the scripted pursuers --------------------------------------------------------------------
def lone(pursuer: dict[str, Any], t_max: float = 3.0, dt: float = 1e-3) -> Scenario:
    """A pursuer far from an evader whose goal is farther still: nothing ends early."""
    return Scenario.from_dict(
        {"t_max": t_max, "dt": dt, "evader": {"goal_x": 1e4}, "pursuer": {"x": 500.0, **pursuer}}
    )


def circle(x0: float, y0: float, h0: float, v: float, u: float, t: np.ndarray) -> np.ndarray:
    """Closed form of a constant turn rate ``u``: a circle of radius ``v / u``."""
    return np.stack(
        [
            x0 + v / u * (np.sin(h0 + u * t) - math.sin(h0)),
            y0 - v / u * (np.cos(h0 + u * t) - math.cos(h0)),
        ]
    )


def test_a_constant_turn_rate_flies_a_circle_of_radius_v_over_u() -> None:
    sc = lone({"kind": "turn_sequence", "u_max": 5.0, "heading": 0.3, "speed": 3.0,
               "rates": [0.8], "segment": 1.0})  # fmt: skip
    _, traj = record(build_setup(sc))
    p = traj.pursuers[0]
    want = circle(500.0, 0.0, 0.3, 3.0, 0.8, traj.t)
    err = np.hypot(p.x[:, 0] - want[0], p.y[:, 0] - want[1])
    assert err.max() < 3.0 * 1e-3 * 2  # Euler: O(v dt) over the arc
    r = np.hypot(p.x[:, 0] - (500.0 - 3.0 / 0.8 * math.sin(0.3)),
                 p.y[:, 0] - (3.0 / 0.8 * math.cos(0.3)))  # fmt: skip
    np.testing.assert_allclose(r, 3.0 / 0.8, atol=0.01)


def _piecewise(h0: float, v: float, rates: list[float], times: list[float], t: float) -> tuple:
    """Closed form of piecewise-constant turn rates ``rates`` starting at ``times``."""
    x = y = 0.0
    h = h0
    ends = [*times[1:], t]
    for u, a, b in zip(rates, times, ends, strict=True):
        if b <= a:
            continue
        xy = circle(x, y, h, v, u, np.array([b - a]))[:, 0]
        x, y, h = xy[0], xy[1], h + u * (b - a)
    return x, y, h


@pytest.mark.parametrize(
    ("pursuer", "rates", "starts"),
    [
        ({"kind": "turn_sequence", "u_max": 2.5, "rates": [1.0, -2.0, 4.0], "segment": 1.0},
         [1.0, -2.0, 2.5], [0.0, 1.0, 2.0]),  # the last rate is clipped to u_max
        ({"kind": "bang_bang", "u_max": 1.5, "sign": -1.0, "switches": [0.5, 2.0]},
         [-1.5, 1.5, -1.5], [0.0, 0.5, 2.0]),
    ],
    ids=["turn_sequence", "bang_bang"],
)  # fmt: skip
def test_scripted_pursuers_match_the_closed_form_on_both_engines(
    pursuer: dict[str, Any], rates: list[float], starts: list[float]
) -> None:
    sc = lone({**pursuer, "heading": -0.4, "speed": 2.0})
    setup = build_setup(sc)
    ends = {e: simulate(setup, engine=e).pursuers[0] for e in ("numpy", "numba")}
    x, y, h = _piecewise(-0.4, 2.0, rates, starts, 3.0)
    for p in ends.values():
        assert math.hypot(p.x[0] - 500.0 - x, p.y[0] - y) < 0.02
        assert abs(math.remainder(p.heading[0] - h, TWO_PI)) < 0.01
    a, b = ends["numpy"], ends["numba"]
    assert abs(a.x[0] - b.x[0]) < 1e-9 and abs(a.y[0] - b.y[0]) < 1e-9


def test_list_entries_sweep_per_episode_by_index() -> None:
    sc = lone({"kind": "turn_sequence", "u_max": 5.0, "heading": 0.0, "rates": [0.0] * K,
               "segment": 0.5})  # fmt: skip
    rates = np.array([-1.0, 0.0, 2.0])
    setup = build_setup(sc, {"pursuers[0].rates[0]": rates})
    outs = [simulate(setup, engine=e).pursuers[0].heading for e in ("numpy", "numba")]
    np.testing.assert_allclose(outs[0], rates * 0.5, atol=1e-9)
    np.testing.assert_allclose(outs[0], outs[1], atol=1e-12)
    assert sc.get("pursuers[0].rates[3]") == 0.0
    spec = aacas.scenario.fields.field_spec("pursuers[0].rates[3]", sc)
    assert spec.per_episode and spec.units == "rad/s"


# ---- searches of the game ---------------------------------------------------------------------
def test_a_pursuer_just_ahead_is_caught_within_a_small_budget() -> None:
    sc = paper(pursuer__x=5.0, pursuer__y=0.0)
    res = falsify(sc, cfg(budget=200))
    assert res.falsified and res.best_rho < 0
    assert res.simulations <= 200 and 0 < res.first_falsified <= res.simulations


def test_a_far_slow_pursuer_is_not_falsified() -> None:
    sc = paper(pursuer__x=0.0, pursuer__y=60.0, pursuer__speed=0.5)
    res = falsify(sc, cfg(budget=150))
    assert not res.falsified and res.first_falsified == -1
    assert res.simulations == 150
    assert res.best_rho > 60.0 - 0.5 * 15.0 - 25.0  # far beyond reach


def test_initial_states_and_bang_bang_searches_run() -> None:
    sc = paper()
    res = falsify(sc, cfg(turns=None, initial={"pursuer.x": [4.0, 16.0], "pursuer.y": [-3.0, 3.0]}))
    assert 4.0 <= res.decision["pursuers[0].x"] <= 16.0
    assert res.counterexample.pursuer.kind == "lead_point"
    bang = falsify(sc, cfg(turns=None, bang_bang={"switches": 3, "u_max": 2.0}, budget=100))
    switches = [bang.decision[f"pursuers[0].switches[{j}]"] for j in range(3)]
    assert switches == sorted(switches)
    assert bang.counterexample.pursuer.kind == "bang_bang"


def test_the_same_seed_gives_the_same_result() -> None:
    sc = paper(pursuer__x=14.0, pursuer__y=6.0)
    config = cfg(budget=150, stop_at_first=False)
    a, b = falsify(sc, config), falsify(sc, config)
    assert a.best_rho == b.best_rho and a.decision == b.decision
    assert a.history.equals(b.history)
    c = falsify(sc, config.model_copy(update={"seed": 1}))
    assert c.decision != a.decision


def test_the_counterexample_replays_through_aacas_simulate(tmp_path: Path) -> None:
    text = """
[evader]
variant = "both"
[pursuer]
x = 12.0
y = 5.0
[falsify]
budget = 100
population = 50
turns = { segments = 6, u_max = 3.0 }
"""
    (tmp_path / "f.toml").write_text(text)
    out = tmp_path / "out"
    r = runner.invoke(app, ["falsify", str(tmp_path / "f.toml"), "--out", str(out), "--seed", "2"])
    assert r.exit_code == 0, r.output
    rho = float(re.search(r"best rho = (\S+) m", r.output).group(1))  # type: ignore[union-attr]
    assert (out / "counterexample.toml").is_file() and (out / "history.nc").is_file()
    # The file reads back, as 'aacas simulate' reads it, to the same min separation.

    data = tomllib.loads((out / "counterexample.toml").read_text())
    replay = Scenario.from_dict(data, base=preset(data.pop("preset")))
    ep = run_episode(replay)
    result = falsify(paper(pursuer__x=12.0, pursuer__y=5.0), cfg(budget=100, seed=2))
    assert abs(float(ep.outcomes.min_separation[0]) - 2.0 - result.best_rho) < 1e-9
    assert abs(rho - result.best_rho) < 1e-5  # printed to 6 digits
    r = runner.invoke(
        app, ["simulate", str(out / "counterexample.toml"), "--out", str(tmp_path / "ep")]
    )
    assert r.exit_code == 0, r.output
    printed = float(re.search(r"min separation (\S+) m", r.output).group(1))  # type: ignore[union-attr]
    assert abs(printed - (result.best_rho + 2.0)) < 1e-3


# ---- worst-case maps --------------------------------------------------------------------------
def grid_config(budget: int = 100) -> FalsifySweep:
    return FalsifySweep.from_dict(  # type: ignore[return-value]
        {
            "scenario": {"evader": {"variant": "both"}},
            "axes": [
                {"field": "pursuer.x", "linspace": [4.0, 16.0, 3]},
                {"field": "pursuer.y", "linspace": [-6.0, 6.0, 4]},
            ],
            "falsify": {"budget": budget, "population": 50, "turns": {"segments": K, "u_max": 3.0}},
        }
    )


def test_a_map_cell_is_the_search_of_its_scenario() -> None:
    config = grid_config()
    ds = falsify_grid(config, workers=1)
    assert ds["best_rho"].shape == (3, 4) and ds["decision_vector"].shape == (3, 4, K)
    assert (ds["simulations"] > 0).all()
    np.testing.assert_array_equal(ds["falsified"], ds["best_rho"] < 0)
    # Cell 0 keys its random numbers as a single search does.
    alone = falsify(paper(pursuer__x=4.0, pursuer__y=-6.0), config.falsify, workers=1)
    assert alone.best_rho == float(ds["best_rho"][0, 0])
    np.testing.assert_array_equal(alone.x, ds["decision_vector"][0, 0].values)


def test_the_map_store_resumes_after_an_interruption(tmp_path: Path) -> None:
    config = grid_config()
    whole = compute_cells(config, np.arange(config.size), workers=1)
    path = tmp_path / "map.zarr"
    finished = []

    def stop_after_two(cells: int) -> None:
        finished.append(cells)
        if len(finished) == 2:
            raise KeyboardInterrupt

    with open_grid(path, config, tile_size=2, workers=1) as store:
        assert store.tiling.count == 6
        with pytest.raises(KeyboardInterrupt):
            store.run(progress=stop_after_two)
        assert len(store.missing()) == 4
    with open_grid(path, config, tile_size=2, workers=1) as store:
        assert store.run() == 4
        assert store.missing() == [] and store.verify() == {}
        ds = store.dataset().load()
    np.testing.assert_array_equal(ds["best_rho"].values.ravel(), whole["best_rho"])
    np.testing.assert_array_equal(ds["decision_vector"].values.reshape(-1, K), whole["decision"])
    np.testing.assert_array_equal(ds["simulations"].values.ravel(), whole["simulations"])
    with pytest.raises(ConfigError, match="different config"):
        open_grid(path, grid_config(budget=50), tile_size=2)


def test_a_single_search_writes_progress_in_simulations(tmp_path: Path) -> None:
    toml = tmp_path / "toy.toml"
    toml.write_text(
        't_max = 1.0\n[evader]\nkind = "straight"\ngoal_x = 1e5\n'
        '[pursuer]\nkind = "turn_sequence"\nx = 0.0\ny = 10.0\nheading = 0.0\n'
        "[falsify]\nbudget = 100\npopulation = 50\n"
        "disturbance = { segments = 3, bound = 1.0 }\n"
    )
    r = runner.invoke(app, ["falsify", str(toml), "--out", str(tmp_path / "toy"), "--workers", "1"])
    assert r.exit_code == 0, r.output
    assert "falsify: 100/100 simulations done, 100 %" in r.stderr, r.stderr


def test_the_cli_maps_a_grid_and_resumes(tmp_path: Path) -> None:
    toml = tmp_path / "g.toml"
    toml.write_text(
        'name = "g"\n[scenario.evader]\nvariant = "both"\n'
        '[[axes]]\nfield = "pursuer.x"\nlinspace = [5.0, 15.0, 2]\n'
        '[[axes]]\nfield = "pursuer.y"\nlinspace = [-5.0, 5.0, 2]\n'
        f"[falsify]\nbudget = 50\npopulation = 25\nturns = {{ segments = {K}, u_max = 3.0 }}\n"
    )
    out = tmp_path / "g.zarr"
    r = runner.invoke(app, ["falsify", str(toml), "--grid", "--out", str(out), "--tile-size", "2"])
    assert r.exit_code == 0, r.output
    assert re.search(r"\d+ of 4 cells falsified", r.output)
    assert "g: 4/4 cells done, 100 %" in r.stderr, r.stderr  # counts cells, not episodes
    r = runner.invoke(app, ["sweep", str(toml), "--out", str(out)])
    assert r.exit_code == 0 and "nothing to do" in r.output, r.output


def test_a_grid_store_opens_as_a_worst_case_map(tmp_path: Path) -> None:
    import json

    from aacas.sweeps.results import FALSIFY_GRID, MapStore, map_table, open_result

    toml = tmp_path / "g.toml"
    toml.write_text(
        'name = "g"\n[scenario.evader]\nvariant = "both"\n'
        '[[axes]]\nfield = "pursuer.x"\nlinspace = [2.0, 15.0, 3]\n'
        '[[axes]]\nfield = "pursuer.y"\nlinspace = [-5.0, 5.0, 2]\n'
        f"[falsify]\nbudget = 50\npopulation = 25\nturns = {{ segments = {K}, u_max = 3.0 }}\n"
    )
    out = tmp_path / "g.zarr"
    r = runner.invoke(app, ["falsify", str(toml), "--grid", "--out", str(out), "--tile-size", "2"])
    assert r.exit_code == 0, r.output
    with open_grid(out, FalsifySweep.from_toml(toml), tile_size=2) as written:
        expected = written.dataset().load()

    result = open_result(out)
    assert result.kind == FALSIFY_GRID and isinstance(result.store, MapStore)
    assert result.name == "g" and result.search["budget"] == 50
    assert [a.dim for a in result.sweep_config().grid_axes] == ["pursuer_x", "pursuer_y"]
    assert result.store.verify() == {} and result.store.verify_metadata() == []
    ds = result.load()
    np.testing.assert_array_equal(ds["best_rho"].values, expected["best_rho"].values)
    rows = map_table(ds, "pursuer_x")
    assert [r["cells"] for r in rows] == [2, 2, 2]
    assert sum(r["falsified"] for r in rows) == int(expected["falsified"].sum())
    least = float(expected["best_rho"].min())

    # summary: the cells falsified and the least robustness, as a table or as data
    r = runner.invoke(app, ["summary", str(out), "--by", "pursuer_y"])
    assert r.exit_code == 0, r.output
    assert "g: 6 of 6 cells computed, a ce search of 50 simulations each" in r.stdout
    assert f"{least:.4g}" in r.stdout and "by pursuer_y" in r.stdout
    r = runner.invoke(app, ["summary", str(out), "--by", "pursuer_x", "--format", "json"])
    assert r.exit_code == 0, r.output
    records = json.loads(r.stdout)
    assert [x["label"] for x in records] == ["all", "2", "8.5", "15"]
    assert records[0]["least_rho"] == least and records[0]["cells"] == 6
    assert records[0]["falsified"] == int(expected["falsified"].sum())
    assert records[0]["simulations"] == int(expected["simulations"].sum())
    r = runner.invoke(app, ["summary", str(out), "--by", "nope"])
    assert r.exit_code == 2 and "--by nope: 'nope' is not a grid axis of the map" in r.stderr

    # plot: the least robustness per cell (the default), or the cells falsified
    for var in (None, "falsified"):
        png = tmp_path / f"{var}.png"
        args = ["plot", str(out), "--x", "pursuer_x", "--y", "pursuer_y", "--out", str(png)]
        r = runner.invoke(app, args + ([] if var is None else ["--var", var]))
        assert r.exit_code == 0, r.output
        assert f"of 6 cells falsified; least rho {least:.4g} m. Wrote {png}" in r.stdout
        assert png.read_bytes()[:4] == b"\x89PNG"
    r = runner.invoke(
        app, ["plot", str(out), "--x", "pursuer_x", "--y", "pursuer_y", "--var", "outcome"]
    )
    assert r.exit_code == 2 and "--var outcome: a falsify --grid map has best_rho" in r.stderr

    # report: a page of its own; verify: checked as a sweep's store
    page = tmp_path / "g.html"
    r = runner.invoke(app, ["report", str(out), "--out", str(page)])
    assert r.exit_code == 0, r.output
    text = page.read_text()
    assert "aacas worst-case map report: g" in text and "<h2>Worst-case maps</h2>" in text
    assert text.count("data:image/png;base64,") == 2 and f"<td>{least:.4g}</td>" in text
    r = runner.invoke(app, ["verify", str(out)])
    assert r.exit_code == 0 and "all 3 finished tiles intact" in r.stdout, r.output
    (out / "best_rho" / "c" / "1" / "0").unlink()  # tile 1's chunk of best_rho is lost
    r = runner.invoke(app, ["summary", str(out)])
    assert (
        r.exit_code == 2 and "is damaged: tile 1: best_rho/c/1/0 (best_rho) is missing" in r.stderr
    )
    r = runner.invoke(app, ["verify", str(out)])
    assert r.exit_code == 1 and "damaged tile 1: best_rho/c/1/0 (best_rho) is missing" in r.stdout
    r = runner.invoke(app, ["verify", str(out), "--repair", "--workers", "1"])
    assert r.exit_code == 0 and "1 tiles recomputed" in r.stdout, r.output
    np.testing.assert_array_equal(open_result(out).load()["best_rho"], expected["best_rho"])

    # replay cannot apply: one line that says why
    r = runner.invoke(app, ["replay", str(out), "--cell", "pursuer_x=2,pursuer_y=5"])
    assert r.exit_code == 2 and len(r.stderr.strip().splitlines()) == 1
    assert "a falsify --grid map holds one search per cell" in r.stderr


def test_a_grid_in_a_netcdf_file_opens_as_a_worst_case_map(tmp_path: Path) -> None:
    from aacas.outputs.report import build
    from aacas.sweeps.results import FALSIFY_GRID, map_table, open_result

    ds = falsify_grid(grid_config(budget=50), workers=1)
    path = tmp_path / "map.nc"
    ds.to_netcdf(path, engine="h5netcdf")
    result = open_result(path)
    assert (result.kind, result.store, result.search["budget"]) == (FALSIFY_GRID, None, 50)
    assert map_table(result.dataset())[0]["least_rho"] == float(ds["best_rho"].min())
    assert "aacas worst-case map report: sweep" in build(path)
    result.close()


# ---- bad input ------------------------------------------------------------------------------
BAD_TABLES = [
    ({"budget": 0, "turns": {"segments": 3}}, "falsify.budget"),
    ({"method": "nelder", "turns": {"segments": 3}}, "falsify.method"),
    ({"turns": {"segments": 0}}, "falsify.turns.segments"),
    ({"turns": {"segments": 3, "u_max": -1.0}}, "falsify.turns.u_max"),
    ({"elite": 1.5, "turns": {"segments": 3}}, "falsify.elite"),
    ({"turns": {"segments": 3}, "colour": 1}, "falsify.colour: unknown key"),
    ({}, "exactly one of turns, bang_bang or initial"),
    ({"turns": {"segments": 3}, "initial": {"pursuer.x": [0, 1]}}, "got turns, initial"),
    ({"initial": {"pursuer.x": [3.0, 1.0]}}, "falsify.initial.pursuer.x"),
    ({"initial": {"pursuer.x": [0.0]}}, "falsify.initial.pursuer.x"),
    ({"initial": {"pursuer.x": ["a", 1.0]}}, "falsify.initial.pursuer.x"),
]


@pytest.mark.parametrize(("table", "needle"), BAD_TABLES)
def test_bad_falsify_tables_name_the_field(table: dict[str, Any], needle: str) -> None:
    with pytest.raises(ConfigError, match=re.escape(needle)):
        FalsifyConfig.from_table(table)


@pytest.mark.parametrize(
    ("table", "needle"),
    [
        ({"turns": {"segments": 3}}, "falsify.turns.u_max"),  # the paper's pursuer is unbounded
        ({"initial": {"evader.variant": [0.0, 1.0]}}, "falsify.initial.evader.variant"),
        ({"initial": {"pursuer.z": [0.0, 1.0]}}, "falsify.initial.pursuer.z"),
        ({"initial": {"pursuer.speed": [-1.0, 1.0]}}, "falsify.initial.pursuer.speed"),
    ],
)
def test_tables_that_do_not_fit_the_scenario_name_the_field(
    table: dict[str, Any], needle: str
) -> None:
    with pytest.raises(ConfigError, match=re.escape(needle)):
        problem(paper(), FalsifyConfig.from_table(table))


def test_cmaes_without_the_cma_package_is_a_clear_error(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "cma", None)
    with pytest.raises(ConfigError, match=r"pip install 'aacas\[cma\]'"):
        falsify(paper(), cfg(method="cmaes", budget=50))


def test_the_cli_reports_bad_input_in_one_line(tmp_path: Path) -> None:
    toml = tmp_path / "bad.toml"
    toml.write_text("[falsify]\nbudget = -3\nturns = { segments = 4, u_max = 2.0 }\n")
    r = runner.invoke(app, ["falsify", str(toml), "--out", str(tmp_path / "o")])
    assert r.exit_code == 2
    assert "falsify.budget" in r.output and "Traceback" not in r.output
    assert len(r.output.strip().splitlines()) == 1
    (tmp_path / "none.toml").write_text("[pursuer]\nx = 3.0\n")
    r = runner.invoke(app, ["falsify", str(tmp_path / "none.toml")])
    assert r.exit_code == 2 and "no [falsify] table" in r.output
    r = runner.invoke(app, ["falsify", str(tmp_path / "bad.toml"), "--method", "nope"])
    assert r.exit_code == 2 and "falsify.method" in r.output
    good = tmp_path / "g.toml"
    good.write_text("[falsify]\nbudget = 10\nturns = { segments = 4, u_max = 2.0 }\n")
    r = runner.invoke(app, ["falsify", str(good), "--grid"])
    assert r.exit_code == 2 and "--grid" in r.output


def test_turn_segments_can_cover_less_than_the_episode() -> None:
    from aacas.studies.falsify import FalsifyConfig, problem

    sc = aacas.preset("paper-v1", evader__variant="both")
    cfg = FalsifyConfig(turns={"segments": 4, "u_max": 2.0, "duration": 2.0})
    prob = problem(sc, cfg, {}, 1)
    assert prob.fixed["pursuers[0].segment"].tolist() == [0.5]
    long = FalsifyConfig(turns={"segments": 4, "u_max": 2.0, "duration": 20.0})
    with pytest.raises(aacas.ConfigError, match=r"falsify\.turns\.duration"):
        problem(sc, long, {}, 1)
