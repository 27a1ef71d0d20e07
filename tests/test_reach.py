"""Hamilton-Jacobi ground truth: air3d tubes, the cache, transforms and the HJ players.

Small grids and short horizons keep this file fast; the tables are cached (the user
cache, as the compiled kernels), so a second run skips the solver.
"""

from __future__ import annotations

import math
import re
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import xarray as xr
from typer.testing import CliRunner

import aacas
from aacas.cli import app
from aacas.components.agents.hj_optimal import (
    evader_turn_rate,
    fallback_turn_rate,
    pursuer_turn_rate,
)
from aacas.components.base import Agent, PursuerView, component
from aacas.core import reach_tables
from aacas.core.kinematics import Unicycle
from aacas.core.schema import Outcome
from aacas.studies import reach

pytest.importorskip("hj_reachability")

TWO_PI = 2.0 * math.pi
#: The simulation cross-check's table: the paper's speeds and gain-2 bounds, short T.
SIM = {"nodes": 41, "horizon": 2.5}


def _analytic_tube(key: reach.ReachKey) -> np.ndarray:
    """``min_{t in [0, T]} |p + t w(psi)| <= R`` at the nodes: the tube without turns."""
    g = key.grid
    x, y, psi = np.meshgrid(g.axis(0), g.axis(1), g.axis(2), indexing="ij")
    wx = -key.evader_speed + key.pursuer_speed * np.cos(psi)
    wy = key.pursuer_speed * np.sin(psi)
    ww = wx * wx + wy * wy
    t = np.clip(-(x * wx + y * wy) / np.where(ww > 0, ww, 1.0), 0.0, key.horizon)
    return np.hypot(x + t * wx, y + t * wy) <= key.radius


def _near_boundary(inside: np.ndarray, cells: int) -> np.ndarray:
    """Nodes within ``cells`` nodes (any axis; psi periodic) of a node on the other side."""
    out = np.zeros_like(inside)
    for dx in range(-cells, cells + 1):
        for dy in range(-cells, cells + 1):
            for dz in range(-cells, cells + 1):
                shifted = np.roll(inside, (dx, dy, dz), axis=(0, 1, 2))
                out |= shifted != inside
    return out


def test_zero_turn_rates_match_the_analytic_tube() -> None:
    # medium accuracy: 0.18 % of the nodes differ, very_high: 0.06 % (n = 51)
    key = reach.game_key(4.0, 4.0, 0.0, 0.0, nodes=51, horizon=2.0, accuracy="very_high")
    table = reach.unavoidable_set(key=key)
    exact = _analytic_tube(key)
    differ = table.unavoidable != exact
    assert exact.sum() > 0.03 * exact.size  # a real set, not a speck
    assert differ.mean() <= 1e-3, differ.mean()
    # every disagreement sits within two cells of the exact boundary
    assert not np.any(differ & ~_near_boundary(exact, 2))


def test_the_tube_grows_with_the_horizon_and_the_pursuers_bound() -> None:
    base = {"nodes": 31, "evader_u_max": 2.0}
    short = reach.unavoidable_set(4.0, 4.0, pursuer_u_max=2.0, horizon=1.0, **base)
    long = reach.unavoidable_set(4.0, 4.0, pursuer_u_max=2.0, horizon=2.0, **base)
    agile = reach.unavoidable_set(4.0, 4.0, pursuer_u_max=4.0, horizon=2.0, **base)
    assert long.unavoidable.sum() > short.unavoidable.sum()
    assert not np.any(short.unavoidable & ~long.unavoidable)
    assert agile.unavoidable.sum() > long.unavoidable.sum()
    assert not np.any(long.unavoidable & ~agile.unavoidable)
    # V0 = |(x, y)| - R: the tube contains the collision disc at every psi
    g = long.grid
    x, y = np.meshgrid(g.axis(0), g.axis(1), indexing="ij")
    disc = np.hypot(x, y) < 2.0 - 1e-6
    assert np.all(long.unavoidable[disc])


def test_the_grid_is_hj_reachabilitys() -> None:
    import hj_reachability as hj

    key = reach.game_key(4.0, 4.0, 2.0, 2.0, nodes=(21, 25, 19), horizon=0.5)
    table = reach.unavoidable_set(key=key)
    x0, x1, y0, y1 = key.domain
    grid = hj.Grid.from_lattice_parameters_and_boundary_conditions(
        hj.sets.Box(np.array([x0, y0, -math.pi]), np.array([x1, y1, math.pi])),
        key.shape,
        periodic_dims=2,
    )
    for a in range(3):
        assert np.allclose(table.grid.axis(a), np.asarray(grid.coordinate_vectors[a]), atol=1e-5)
    rng = np.random.default_rng(1)
    pts = np.stack(
        [rng.uniform(x0, x1, 200), rng.uniform(y0, y1, 200), rng.uniform(-8.0, 8.0, 200)], 1
    )
    mine, inside = table.lookup("value", pts[:, 0], pts[:, 1], pts[:, 2])
    theirs = np.array([float(grid.interpolate(table.value, p)) for p in pts])
    assert inside.all()
    assert np.allclose(mine, theirs, atol=1e-4)


def test_tables_are_cached_by_their_key(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.setenv("AACAS_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(reach_tables, "_MEMORY", {})
    key = reach.game_key(4.0, 4.0, 2.0, 2.0, nodes=21, horizon=0.5)
    first = reach.unavoidable_set(key=key)
    assert not first.cached
    path = reach.cache_path(key)
    assert path.parent == tmp_path / "reach" and path.is_file()
    monkeypatch.setattr(reach_tables, "_MEMORY", {})
    second = reach.unavoidable_set(key=key)
    assert second.cached and second.seconds < 1.0
    for name in ("value", "dv_dpsi", "s_e"):
        a, b = getattr(first, name), getattr(second, name)
        assert a.dtype == b.dtype == np.float32
        assert np.array_equal(a, b)
    other = reach.game_key(4.0, 4.0, 2.0, 2.0, nodes=21, horizon=0.6)
    assert reach.cache_path(other) != path
    reach.unavoidable_set(key=other)
    assert len(list((tmp_path / "reach").glob("*.npz"))) == 2
    # a damaged file is not trusted (it is recomputed and overwritten)
    path.write_bytes(b"not a table")
    assert reach_tables._load(key) is None


def test_world_and_air3d_coordinates_round_trip() -> None:
    # by hand: evader at the origin heading +y, pursuer 3 m ahead, 1 m to its right
    x, y, psi = reach.to_relative(0.0, 0.0, math.pi / 2, 1.0, 3.0, 0.0)
    assert np.allclose([x, y, psi], [3.0, -1.0, -math.pi / 2])
    rng = np.random.default_rng(0)
    ex, ey, px, py = rng.uniform(-20, 20, (4, 500))
    eth, pth = rng.uniform(-math.pi, math.pi, (2, 500))
    x, y, psi = reach.to_relative(ex, ey, eth, px, py, pth)
    assert np.allclose(np.hypot(x, y), np.hypot(px - ex, py - ey))
    wx, wy, wth = reach.to_world(ex, ey, eth, x, y, psi)
    assert np.allclose(wx, px) and np.allclose(wy, py)
    assert np.allclose(np.cos(wth - pth), 1.0)


def test_the_switching_rules_and_fallback() -> None:
    s = np.array([-1.0, 0.0, 2.0])
    assert pursuer_turn_rate(s, np.full(3, 3.0)).tolist() == [3.0, 3.0, -3.0]
    assert evader_turn_rate(s, np.full(3, 2.0)).tolist() == [-2.0, 2.0, 2.0]
    u = fallback_turn_rate(np.array([1.0, 3.0]), np.zeros(2), np.full(2, 2.0), np.full(2, 4.0))
    assert np.allclose(u, [2.0, 4.0])


def test_outside_its_domain_the_pursuer_flies_pure_pursuit() -> None:
    sc = aacas.preset("paper-v1").with_values({"pursuer.kind": "hj_optimal"})
    sc = sc.with_values({"pursuer.nodes": 21, "pursuer.horizon": 0.5, "pursuer.x": 40.0})
    setup = aacas.build_setup(sc, {"pursuer.y": np.array([-30.0, 0.0, 1.0, 30.0])})
    p, e = setup.pursuers[0], setup.evader
    view = PursuerView(p.state, e.state, np.zeros(4), None)  # type: ignore[arg-type]
    u, _ = p.component.command(view, p.params, {})
    los = np.arctan2(e.state.y - p.state.y, e.state.x - p.state.x)
    expected = np.clip(
        2.0 * ((los - p.state.heading + math.pi) % TWO_PI - math.pi), -TWO_PI, TWO_PI
    )
    assert np.allclose(u, expected)
    # the aim start points it straight at the evader: no turn yet
    assert np.allclose(u, 0.0, atol=1e-12)


def _sim_scenario(evader: dict[str, Any]) -> aacas.Scenario:
    return aacas.Scenario.from_dict(
        {
            "t_max": SIM["horizon"],
            "evader": evader,
            "pursuers": [{"kind": "hj_optimal", **SIM}],
        },
        base=aacas.preset("paper-v1"),
    )


def _position_sweep(sc: aacas.Scenario, n: int = 25) -> aacas.SweepConfig:
    return aacas.SweepConfig(
        name="cross-check",
        scenario=sc,
        axes=[
            aacas.Axis(field="pursuer.x", linspace=(0.0, 20.0, n)),
            aacas.Axis(field="pursuer.y", linspace=(-10.0, 10.0, n)),
        ],
    )


@pytest.mark.parametrize(
    "evader",
    [{"variant": "both"}, {"kind": "hj_optimal", **SIM}],
    ids=["aacas-both", "hj-optimal"],
)
def test_starts_well_inside_the_tube_are_caught_within_t(evader: dict[str, Any]) -> None:
    cfg = _position_sweep(_sim_scenario(evader), n=30)
    truth = reach.readout(cfg, **SIM)
    assert truth.attrs["reach_nodes"] == [41, 41, 41]
    ds = aacas.run_sweep(cfg, engine="numpy")
    inside = truth["value"].values < -0.3
    assert inside.sum() >= 15
    outcome = ds["outcome"].values
    assert np.all(outcome[inside] == Outcome.COLLISION)
    assert np.all(ds["collision_time"].values[inside] <= SIM["horizon"])


@pytest.mark.parametrize(
    "evader",
    [{"variant": "both"}, {"kind": "hj_optimal", **SIM}],
    ids=["aacas-both", "hj-optimal"],
)
def test_the_compiled_rules_give_the_numpy_outcomes(evader: dict[str, Any]) -> None:
    cfg = _position_sweep(_sim_scenario(evader), n=30)
    cfg = cfg.model_copy(update={"scenario": cfg.scenario.with_values({"t_max": 8.0})})
    setup = aacas.build_setup(cfg.scenario, n=1)
    assert aacas.engines.resolve("auto", setup) == "numba"
    a = aacas.run_sweep(cfg, engine="numba")
    b = aacas.run_sweep(cfg, engine="numpy")
    assert a.attrs["engine"] == "numba" and b.attrs["engine"] == "numpy"
    assert np.array_equal(a["outcome"].values, b["outcome"].values)
    assert np.array_equal(a["steps"].values, b["steps"].values)
    np.testing.assert_allclose(a["min_separation"], b["min_separation"], atol=1e-9)
    # starts outside the table's domain (x up to 40 m): the pure-pursuit branch too
    sc = cfg.scenario
    xs, ys = np.meshgrid(np.linspace(-20.0, 40.0, 13), np.linspace(-25.0, 25.0, 11))
    over = {"pursuer.x": xs.ravel(), "pursuer.y": ys.ravel()}
    c = aacas.simulate(aacas.build_setup(sc, over), engine="numba")
    d = aacas.simulate(aacas.build_setup(sc, over), engine="numpy")
    assert np.array_equal(c.outcome, d.outcome) and np.array_equal(c.steps, d.steps)
    np.testing.assert_allclose(c.min_separation, d.min_separation, atol=1e-9)
    assert (np.abs(xs) > 28).any() and (np.abs(ys) > 18).any()


def test_the_optimal_evader_escapes_from_well_outside_its_closed_loop_set() -> None:
    key = reach.game_key(4.0, 4.0, **SIM)
    table = reach.unavoidable_set(key=key)
    closed = reach.closed_loop_set(reach.table_policy(table), key, name="hj_optimal-evader")
    # a fixed policy does no better than the optimal evader: U is inside B, node-wise
    assert not np.any(table.unavoidable & ~closed.unavoidable)
    assert closed.unavoidable.sum() >= table.unavoidable.sum()
    cfg = _position_sweep(_sim_scenario({"kind": "hj_optimal", **SIM}), n=30)
    st = reach.start_states(cfg)
    x, y, psi = reach.to_relative(
        st["evader_x"],
        st["evader_y"],
        st["evader_heading"],
        st["pursuer_x"],
        st["pursuer_y"],
        st["pursuer_heading"],
    )
    v, inside = closed.lookup("value", x, y, psi)
    # margin: about one cell (0.9 m here); at V in (0, 0.7] a few head-on and close
    # starts are caught (the grid's value error; the same at dt = 0.002 s)
    outside = inside & (v > 1.0)
    assert outside.sum() >= 100
    ds = aacas.run_sweep(cfg, engine="numpy")
    outcome = ds["outcome"].values.reshape(-1)
    assert not np.any(outcome[outside] == Outcome.COLLISION)


def test_table_fields_are_static_and_keep_batches_apart() -> None:
    small = {"kind": "hj_optimal", "nodes": 21, "horizon": 1.0}
    sc = aacas.Scenario.from_dict(
        {"t_max": 2.0, "pursuers": [small]}, base=aacas.preset("paper-v1")
    )
    spec = {s.path: s for s in aacas.scenario.fields.scenario_fields(sc)}
    for f in ("speed", "u_max", "nodes", "horizon", "evader_speed", "accuracy"):
        assert not spec[f"pursuers[0].{f}"].per_episode, f
    assert spec["pursuers[0].gain"].per_episode
    with pytest.raises(aacas.ConfigError, match="cannot vary within a batch"):
        aacas.build_setup(sc, {"pursuer.speed": np.array([4.0, 5.0])})
    cfg = aacas.SweepConfig(
        name="speeds",
        scenario=sc,
        axes=[
            aacas.Axis(field="pursuer.speed", values=[4.0, 5.0]),
            aacas.Axis(field="pursuer.x", linspace=(2.0, 18.0, 5)),
        ],
    )
    both = aacas.run_sweep(cfg, engine="numpy")
    for j, speed in enumerate((4.0, 5.0)):
        one = aacas.SweepConfig(
            name="one",
            scenario=sc.with_values({"pursuer.speed": speed}),
            axes=[aacas.Axis(field="pursuer.x", linspace=(2.0, 18.0, 5))],
        )
        alone = aacas.run_sweep(one, engine="numpy")
        for var in ("outcome", "steps", "min_separation"):
            assert np.array_equal(both[var].values[j], alone[var].values), (speed, var)
    a = aacas.build_setup(sc)
    b = aacas.build_setup(sc.with_values({"pursuer.speed": 5.0}))
    assert a.static_key() != b.static_key()
    with pytest.raises(ValueError, match="static"):
        aacas.GameSetup.concat([a, b])


def test_bad_table_fields_name_the_field() -> None:
    base = aacas.preset("paper-v1")
    for fields, word in (
        ({"horizon": 0.0}, "pursuers[0].horizon"),
        ({"nodes": 3}, "pursuers[0].nodes"),
        ({"table_x_min": 1.0}, "domain"),
        ({"accuracy": "best"}, "pursuers[0].accuracy"),
    ):
        with pytest.raises(aacas.ConfigError, match=word.replace("[", r"\[").replace("]", r"\]")):
            aacas.Scenario.from_dict({"pursuers": [{"kind": "hj_optimal", **fields}]}, base=base)
    with pytest.raises(aacas.ConfigError, match="accuracy"):
        reach.game_key(accuracy="best")
    with pytest.raises(aacas.ConfigError, match="nodes"):
        reach.game_key(nodes=(10, 10))
    wander = aacas.Scenario.from_dict(
        {"pursuers": [{"kind": "pure_pursuit", "u_max": None}]}, base=base
    )
    setup = aacas.build_setup(wander)
    assert np.allclose(reach.turn_bound(setup.pursuers[0], "pursuers[0]"), TWO_PI)  # gain * pi
    turn_rate_kind = aacas.Scenario.from_dict(
        {"evader": {"kind": "hj_optimal", "u_max": None, "nodes": 21, "horizon": 0.5}}, base=base
    )
    agent = aacas.build_setup(turn_rate_kind).evader
    assert np.allclose(reach.turn_bound(agent, "evader"), TWO_PI)  # none means 2 pi here
    bare = Agent(_Straight(), agent.state, agent.gain, np.array([np.inf]), {})
    with pytest.raises(aacas.ConfigError, match=r"evader.u_max: unbounded turn rate"):
        reach.turn_bound(bare, "evader")


class _Straight(aacas.Evader):
    """A turn-rate kind without a bound of its own."""

    kind = "straight_test"
    steers = "turn_rate"


def test_without_the_extra_a_one_line_error(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    monkeypatch.setitem(sys.modules, "hj_reachability", None)  # import fails
    monkeypatch.setattr(reach_tables, "_MEMORY", {})
    monkeypatch.setenv("AACAS_CACHE_DIR", str(tmp_path))
    with pytest.raises(aacas.ConfigError, match=r"pip install 'aacas\[reach\]'"):
        reach.unavoidable_set(4.0, 4.0, nodes=21, horizon=0.5)
    r = CliRunner().invoke(app, ["reach", "--nodes", "21", "--out", str(tmp_path / "r.nc")])
    assert r.exit_code == 2
    assert "aacas[reach]" in r.output and len(r.output.strip().splitlines()) == 1


def test_the_reach_command(tmp_path: Path) -> None:
    toml = tmp_path / "grid.toml"
    toml.write_text(
        'preset = "paper-v1"\n'
        '[[axes]]\nfield = "pursuer.x"\nlinspace = [0, 20, 6]\n'
        '[[axes]]\nfield = "pursuer.y"\nlinspace = [-10, 10, 5]\n'
    )
    out = tmp_path / "map.nc"
    args = ["reach", str(toml), "--out", str(out), "--nodes", "21", "--horizon", "1"]
    r = CliRunner().invoke(app, args)
    assert r.exit_code == 0, r.output
    ds = xr.load_dataset(out)
    assert ds["value"].dims == ("pursuer_x", "pursuer_y") and ds["value"].shape == (6, 5)
    count = int(ds["unavoidable"].sum())
    assert f"{count:,} of 30 start states in U(1 s)" in r.output
    # progress on stderr: the tables to solve, then a line as they are done
    lines = r.stderr.splitlines()
    assert lines[0] == "sweep: U(1 s): 1 value table(s) to solve or read from the cache"
    assert lines[-1].startswith("sweep: U(1 s): 1.0/1 tables done, 100 %"), r.stderr
    # the read-out is the table's value at the start states (evader at the origin, +x)
    key = reach.game_key(4.0, 4.0, nodes=21, horizon=1.0)
    table = reach.unavoidable_set(key=key)
    sc = aacas.preset("paper-v1", pursuer__x=20.0, pursuer__y=10.0)
    setup = aacas.build_setup(sc)
    v, _ = table.lookup("value", 20.0, 10.0, setup.pursuers[0].state.heading)
    assert np.isclose(float(ds["value"].values[-1, -1]), float(v[0]))
    config = aacas.SweepConfig.from_toml(toml)
    again = reach.readout(config, table=table)
    assert np.array_equal(again["value"].values, ds["value"].values, equal_nan=True)
    other = reach.unavoidable_set(key=reach.game_key(4.0, 5.0, nodes=21, horizon=1.0))
    with pytest.raises(aacas.ConfigError, match="another game"):
        reach.readout(config, table=other)
    for bad in (["--nodes", "2"], ["--horizon", "-1"], ["--domain", "1,2,3"], ["--accuracy", "x"]):
        r = CliRunner().invoke(app, ["reach", str(toml), "--out", str(out), *bad])
        assert r.exit_code == 2, (bad, r.output)
        assert len(r.output.strip().splitlines()) == 1, r.output


@pytest.mark.parametrize("solver", ["capture", "hj_reachability"])
def test_a_long_solve_reports_its_progress(
    solver: str, monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    """Progress inside one table's solve: fractions of it, the table's values unchanged."""
    key = reach.game_key(4.0, 4.0, 2.0, 2.0, nodes=21, horizon=0.55, solver=solver)
    seen: list[float] = []
    quiet = reach.unavoidable_set(key=key, cache=False)
    loud = reach.unavoidable_set(key=key, cache=False, progress=seen.append)
    assert np.array_equal(quiet.value, loud.value)  # the hook changes nothing it computes
    # after every time step (the capture solver's 3 steps of 0.18 s; hj_reachability's CFL steps)
    assert len(seen) >= 3 and seen == sorted(seen) and seen[-1] == pytest.approx(1.0)
    assert 0.0 < seen[0] < 0.5
    # on the command line, a log gets lines with the part of the table solved
    monkeypatch.setenv("AACAS_CACHE_DIR", str(tmp_path / "cold"))
    monkeypatch.setenv("AACAS_PROGRESS_INTERVAL", "0")
    reach_tables._MEMORY.clear()
    toml = tmp_path / "grid.toml"
    toml.write_text('preset = "paper-v1"\n[[axes]]\nfield = "pursuer.x"\nlinspace = [0, 20, 3]\n')
    args = ["reach", str(toml), "--out", str(tmp_path / "m.nc"), "--nodes", "21"]
    r = CliRunner().invoke(app, [*args, "--horizon", "0.55", "--solver", solver])
    assert r.exit_code == 0, r.output
    parts = re.findall(r"U\(0.55 s\): (\d\.\d)/1 tables done", r.stderr)
    assert any(0.0 < float(p) < 1.0 for p in parts), r.stderr
    assert parts[-1] == "1.0"


def test_both_kinds_are_registered() -> None:
    assert component("pursuer", "hj_optimal").steers == "turn_rate"
    assert component("evader", "hj_optimal").steers == "turn_rate"
    assert Unicycle is not None
