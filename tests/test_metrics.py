"""DAA metrics (closest approach, loss of well clear, NMAC entries) and repeated episodes.

The metrics are checked against closed forms (head-on and parallel encounters with a
scripted obstacle), against an independent computation on recorded trajectories
(DAIDALUS' ``WCV_TAUMOD`` written out literally, with its divisions and square
roots), and between the two engines. Repeats: a deterministic game repeats itself,
a random pursuer does not, and either gives the same bytes however it is cut up.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from pathlib import Path

import numpy as np
import pytest
import xarray as xr
from typer.testing import CliRunner

import aacas
from aacas.cli import app
from aacas.components.monitors import wcv
from aacas.core.errors import ConfigError
from aacas.engines import Trajectories
from aacas.engines.batch import clock_table
from aacas.engines.compiled import _build
from aacas.scenario.build import build_setup
from aacas.scenario.models import Scenario
from aacas.scenario.presets import preset
from aacas.sweeps.executors import InProcess, LocalProcesses
from aacas.sweeps.store import SweepStore
from aacas.sweeps.sweep import SweepConfig, run_sweep

METRICS = ("t_closest", "lowc_time", "lowc_duration", "near_collisions")
runner = CliRunner()


# ---- DAIDALUS written out literally (independent of aacas.components.monitors) ---------
def tcpa(s: np.ndarray, v: np.ndarray) -> float:
    """Horizontal time of closest approach, NaN for zero relative velocity."""
    vv = float(v @ v)
    return math.nan if vv == 0.0 else -float(s @ v) / vv


def dcpa(s: np.ndarray, v: np.ndarray) -> float:
    return float(np.linalg.norm(s + tcpa(s, v) * v))


def tau_mod(s: np.ndarray, v: np.ndarray, dthr: float) -> float:
    sv = float(s @ v)
    return (dthr**2 - float(s @ s)) / sv if sv < 0 else -1.0


def daidalus_wcv(s: np.ndarray, v: np.ndarray, dthr: float, tthr: float) -> bool:
    if float(np.linalg.norm(s)) <= dthr:
        return True
    if dcpa(s, v) <= dthr:  # NaN (no relative motion) compares False
        return 0.0 <= tau_mod(s, v, dthr) <= tthr
    return False


# ---- hand cases of the formulas --------------------------------------------------------------
def test_head_on_tcpa_is_range_over_closing_speed_and_dcpa_the_lateral_offset() -> None:
    # Evader at the origin flying +x at 4 m/s, the other at (d, b) flying -x at 3 m/s.
    for d, b in [(20.0, 0.0), (20.0, 3.0), (35.0, -4.5), (9.0, 7.0)]:
        s = np.array([0.0 - d, 0.0 - b])
        v = np.array([4.0 - (-3.0), 0.0])
        assert tcpa(s, v) == pytest.approx(d / 7.0, rel=1e-14)
        assert dcpa(s, v) == pytest.approx(abs(b), abs=1e-12)
        # tau_mod = (|s|^2 - DTHR^2) / (d * closing speed)
        assert tau_mod(s, v, 5.0) == pytest.approx((d * d + b * b - 25.0) / (7.0 * d), rel=1e-12)


def test_parallel_flight_at_the_same_velocity_is_a_violation_by_distance_only() -> None:
    v = np.zeros(2)
    assert math.isnan(tcpa(np.array([3.0, 4.0]), v))
    for r in (4.9, 5.0, 5.1, 50.0):
        s = np.array([r * 0.6, r * 0.8])
        want = r <= 5.0
        assert daidalus_wcv(s, v, 5.0, 1e5) is want
        got = wcv(s[:1], s[1:], v[:1], v[1:], np.array([5.0]), np.array([1e5]))
        assert bool(got[0]) is want


def test_the_division_free_form_equals_daidalus_on_random_geometry() -> None:
    rng = np.random.default_rng(7)
    n = 20_000
    s = rng.uniform(-30, 30, (n, 2))
    v = rng.uniform(-10, 10, (n, 2))
    v[: n // 10] = 0.0  # no relative motion
    v[n // 10 : n // 5] = -s[n // 10 : n // 5] * rng.uniform(0.1, 3, (n // 10, 1))  # head-on
    dthr = rng.uniform(1, 10, n)
    tthr = rng.uniform(0, 6, n)
    got = wcv(s[:, 0], s[:, 1], v[:, 0], v[:, 1], dthr, tthr)
    want = np.array([daidalus_wcv(s[i], v[i], dthr[i], tthr[i]) for i in range(n)])
    assert np.array_equal(got, want)
    assert 0.05 < want.mean() < 0.95  # both classes occur


# ---- engine hand cases: a straight evader against a scripted straight obstacle ---------------
def _encounter(
    obstacle_x: list[float], obstacle_y: list[float], well_clear: dict[str, float]
) -> Scenario:
    return Scenario.from_dict(
        {
            "t_max": 4.0,
            "evader": {
                "kind": "straight",
                "x": 0.0,
                "y": 0.0,
                "heading": 0.0,
                "speed": 4.0,
                "goal_x": 100.0,
                "goal_y": 0.0,
            },  # fmt: skip
            "pursuers": [],
            "obstacles": [{"coeffs_x": obstacle_x, "coeffs_y": obstacle_y}],
            "well_clear": well_clear,
        }
    )


def _first_sample_at_or_after(t: float, dt: float) -> float:
    k = math.ceil(t / dt - 1e-9)
    assert abs(k * dt - t) > 1e-6, "a boundary on a sample: pick other numbers"
    return k * dt


@pytest.mark.parametrize("engine", ["numpy", "numba"])
def test_head_on_encounter_metrics_match_the_closed_form(engine: str) -> None:
    d, b, vo, D, T = 20.0, 3.1, 4.0, 5.0, 2.0
    sc = _encounter([d, -vo], [b, 0.0], {"distance": D, "tau": T, "nmac": 4.0})
    out = aacas.simulate(build_setup(sc), engine=engine)
    dt, closing = sc.dt, 4.0 + vo
    t_cpa = d / closing
    clock = clock_table(dt, sc.t_max)
    assert out.outcome[0] == aacas.Outcome.TIMEOUT
    assert out.min_separation[0] == pytest.approx(b, abs=1e-9)  # dcpa
    assert out.t_closest[0] == clock[round(t_cpa / dt)]  # tcpa = d / closing speed
    # In: tau_mod = (x^2 + b^2 - D^2) / (closing x) <= T with x = d - closing t;
    # out: |s| <= D until x = -sqrt(D^2 - b^2).
    x_in = closing * T / 2 + math.sqrt((closing * T / 2) ** 2 + D * D - b * b)
    t_in = _first_sample_at_or_after((d - x_in) / closing, dt)
    t_out = (d + math.sqrt(D * D - b * b)) / closing
    last = _first_sample_at_or_after(t_out, dt) - dt
    assert out.lowc_time[0] == pytest.approx(t_in, abs=1e-9)
    assert out.lowc_duration[0] == pytest.approx(last - t_in + dt, abs=1e-9)
    assert out.near_collisions[0] == 1  # b = 3.1 < 4 m, entered once
    # Below the offset, the NMAC radius is never entered; TTHR = 0 leaves distance only.
    sc2 = _encounter([d, -vo], [b, 0.0], {"distance": D, "tau": 0.0, "nmac": 3.0})
    out2 = aacas.simulate(build_setup(sc2), engine=engine)
    t_dist = _first_sample_at_or_after((d - math.sqrt(D * D - b * b)) / closing, dt)
    assert out2.near_collisions[0] == 0
    assert out2.lowc_time[0] == pytest.approx(t_dist, abs=1e-9)
    assert out2.lowc_duration[0] == pytest.approx(last - t_dist + dt, abs=1e-9)


@pytest.mark.parametrize("engine", ["numpy", "numba"])
@pytest.mark.parametrize("offset", [3.5, 4.9, 5.1])
def test_parallel_flight_loses_well_clear_by_distance_alone(engine: str, offset: float) -> None:
    # The obstacle flies beside the evader at its velocity: no closure, tau_mod undefined.
    sc = _encounter([0.0, 4.0], [offset, 0.0], {"distance": 5.0, "tau": 1e5, "nmac": 4.0})
    out = aacas.simulate(build_setup(sc), engine=engine)
    steps = int(out.steps[0])
    assert out.min_separation[0] == pytest.approx(offset, abs=1e-9)
    if offset <= 5.0:
        assert out.lowc_time[0] == 0.0
        assert out.lowc_duration[0] == pytest.approx(steps * sc.dt, abs=1e-12)
    else:
        assert math.isnan(out.lowc_time[0]) and out.lowc_duration[0] == 0.0
    assert out.near_collisions[0] == (1 if offset < 4.0 else 0)  # a start inside is an entry


# ---- an independent computation on recorded trajectories -----------------------------------
def _game(n: int, seed: int = 0) -> aacas.GameSetup:
    """Two pursuers, a scripted obstacle and wind; per-episode thresholds."""
    sc = Scenario.from_dict(
        {
            "evader": {"variant": "both"},
            "pursuers": [{}, {"kind": "pure_pursuit", "x": 20.0, "y": 8.0, "speed": 3.0}],
            "obstacles": [{"coeffs_x": [12.0, -0.5, 0.01], "coeffs_y": [-6.0, 0.4, 0.0]}],
            "wind_x": 0.3,
            "wind_y": -0.2,
            "well_clear": {},
        },
        base=preset("paper-v1"),
    )
    rng = np.random.default_rng(seed)
    over = {
        "pursuers[0].x": rng.uniform(0, 20, n),
        "pursuers[0].y": rng.uniform(-10, 10, n),
        "well_clear.distance": rng.uniform(2, 8, n),
        "well_clear.tau": rng.uniform(0, 4, n),
        "well_clear.nmac": rng.uniform(2, 6, n),
    }
    return build_setup(sc, over)


def _from_trajectories(setup: aacas.GameSetup, traj: Trajectories, steps: np.ndarray) -> dict:
    wc = setup.well_clear
    assert wc is not None
    e = traj.evader
    wx, wy = setup.wind_x, setup.wind_y
    c = setup.paths.coeffs if setup.paths is not None else None
    out: dict[str, list[float]] = {k: [] for k in METRICS}
    for b in range(setup.n):
        last = int(steps[b])
        lost, nearest = [], []
        for k in range(last + 1):
            t = traj.t[k]
            p = np.array([e.x[k, b], e.y[k, b]])
            ve = np.array(
                [e.speed[k, b] * e.cos[k, b] + wx[b], e.speed[k, b] * e.sin[k, b] + wy[b]]
            )
            others = []
            for q in traj.pursuers:
                vq = [q.speed[k, b] * q.cos[k, b] + wx[b], q.speed[k, b] * q.sin[k, b] + wy[b]]
                others.append((np.array([q.x[k, b], q.y[k, b]]), np.array(vq)))
            if c is not None:
                for m in range(c.shape[1]):
                    pos = np.array([traj.obstacles_x[k, b, m], traj.obstacles_y[k, b, m]])
                    vel = c[b, m, 1] + 2.0 * c[b, m, 2] * t
                    others.append((pos, vel))
            seps = [math.sqrt(float((p - q) @ (p - q))) for q, _ in others]
            nearest.append(min(seps))
            lost.append(any(daidalus_wcv(p - q, ve - vq, wc[b, 0], wc[b, 1]) for q, vq in others))
        first = next((k for k, x in enumerate(lost) if x), None)
        inside = np.array(nearest) < wc[b, 2]
        out["t_closest"].append(traj.t[int(np.argmin(nearest))])
        out["lowc_time"].append(math.nan if first is None else traj.t[first])
        out["lowc_duration"].append(sum(lost[1:]) * setup.dt)
        out["near_collisions"].append(int(inside[0]) + int((inside[1:] & ~inside[:-1]).sum()))
    return {k: np.array(v) for k, v in out.items()}


def test_engine_metrics_equal_an_independent_computation_on_recorded_trajectories() -> None:
    setup = _game(40)
    out, traj = aacas.record(setup)
    want = _from_trajectories(setup, traj, out.steps)
    for k in METRICS:
        np.testing.assert_array_equal(getattr(out, k), want[k], err_msg=k)
    assert np.isfinite(want["lowc_time"]).any() and np.isnan(want["lowc_time"]).any()
    assert (want["near_collisions"] > 1).any() or (want["near_collisions"] == 1).any()
    # The batched rollout (refilled working rows) gives the same as the recording.
    again = aacas.simulate(setup, engine="numpy", chunk_size=7)
    for k in METRICS:
        np.testing.assert_array_equal(getattr(again, k), want[k], err_msg=k)


@pytest.mark.parametrize("swept", [False, True])
def test_numpy_and_compiled_engines_agree_on_the_metrics(swept: bool) -> None:
    setup = _game(600, seed=1)
    if swept:
        setup = dataclasses.replace(setup, swept=True)
    a = aacas.simulate(setup, engine="numpy")
    b = aacas.simulate(setup, engine="numba")
    assert np.array_equal(a.outcome, b.outcome) and np.array_equal(a.steps, b.steps)
    assert np.array_equal(a.near_collisions, b.near_collisions)
    for k in ("t_closest", "lowc_time", "lowc_duration"):
        np.testing.assert_array_equal(getattr(a, k), getattr(b, k), err_msg=k)
    assert (a.near_collisions >= 0).all() and (a.lowc_duration >= 0).all()
    # Threads and a small working set give the same bytes.
    c = aacas.simulate(setup, engine="numba", workers=2, chunk_size=16)
    for k in METRICS:
        assert getattr(c, k).tobytes() == getattr(b, k).tobytes()


def test_without_a_well_clear_table_nothing_is_computed_and_the_kernel_is_unchanged() -> None:
    setup = build_setup(preset("paper-v1"))
    assert setup.well_clear is None
    out = aacas.simulate(setup, engine="numba")
    assert np.isnan(out.t_closest).all() and (out.near_collisions == -1).all()
    # The paper's kernel text, pinned: the metrics leave it as it is (and so its cache and
    # speed); the pin changes only with the kernel template or the import paths in it.
    text = _build(setup)[0]
    assert hashlib.sha256(text.encode()).hexdigest()[:16] == "5946482239f3081a"
    on = build_setup(Scenario.from_dict({"well_clear": {}}, base=preset("paper-v1")))
    assert "wd2" in _build(on)[0] and "wd2" not in text
    # The paper's outcomes do not change with the metrics on.
    both = aacas.simulate(on, engine="numba")
    assert np.array_equal(both.outcome, out.outcome) and np.array_equal(both.steps, out.steps)


def test_well_clear_config_errors_name_the_field() -> None:
    with pytest.raises(ConfigError, match="well_clear.distance"):
        Scenario.from_dict({"well_clear": {"distance": -1.0}})
    with pytest.raises(ConfigError, match="well_clear.tau"):
        Scenario.from_dict({"well_clear": {"tau": -0.5}})
    with pytest.raises(ConfigError, match="well_clear.size: unknown key"):
        Scenario.from_dict({"well_clear": {"size": 1.0}})
    with pytest.raises(ConfigError, match="repeats"):
        SweepConfig.from_dict({"repeats": 0, "axes": [{"field": "pursuer.x", "values": [1, 2]}]})
    with pytest.raises(ConfigError, match="repeats"):
        SweepConfig.from_dict({"repeats": 2.5, "axes": [{"field": "pursuer.x", "values": [1, 2]}]})
    with pytest.raises(ConfigError, match="reserved"):
        SweepConfig.from_dict(
            {"axes": [{"field": "pursuer.x", "name": "repeat", "values": [1, 2]}]}
        )
    # A base table merges with the fields given later.
    sc = Scenario.from_dict({"well_clear": {"tau": 3.0}})
    assert Scenario.from_dict({"well_clear": {"nmac": 2.5}}, base=sc).well_clear == (
        aacas.components.monitors.WellClear(tau=3.0, nmac=2.5)
    )


# ---- repeats -----------------------------------------------------------------------------
def _sweep(kind: str, repeats: int, metrics: bool = True) -> SweepConfig:
    scenario: dict = {"seed": 5, "evader": {"variant": "both"}}
    if kind != "lead_point":
        scenario["pursuer"] = {"kind": kind, "u_max": 3.0}
    if metrics:
        scenario["well_clear"] = {"tau": 3.0}
    return SweepConfig.from_dict(
        {
            "name": "rep",
            "repeats": repeats,
            "scenario": scenario,
            "axes": [
                {"field": "pursuer.x", "linspace": [2.0, 18.0, 4]},
                {"field": "pursuer.y", "linspace": [-8.0, 8.0, 3]},
            ],
        }
    )


def test_a_deterministic_game_repeats_itself_exactly() -> None:
    ds = run_sweep(_sweep("lead_point", 3))
    assert ds["outcome"].dims == ("pursuer_x", "pursuer_y", "repeat")
    assert list(ds["repeat"].values) == [0, 1, 2]
    for name in ("outcome", "steps", "min_separation", *METRICS):
        v = ds[name].values
        assert v.tobytes() == np.repeat(v[..., :1], 3, axis=-1).tobytes(), name
    one = run_sweep(_sweep("lead_point", 1))
    assert "repeat" not in one.dims
    assert one["min_separation"].values.tobytes() == ds["min_separation"][..., 0].values.tobytes()


def test_a_random_pursuer_repeats_differently_and_the_same_however_it_is_cut(
    tmp_path: Path,
) -> None:
    cfg = _sweep("test_compiled:Jitter", 4)
    ref = run_sweep(cfg)
    sep = ref["min_separation"].values
    assert not np.array_equal(sep[..., 0], sep[..., 1])  # each repeat its own draws
    # Repeat r of cell c is episode c * R + r: the same as a 1-repeat sweep of R times the cells.
    flat = sep.reshape(-1)
    setups = []
    for g in aacas.sweeps.sweep.cell_groups(cfg):
        setups.append(build_setup(g.scenario, g.overrides, len(g.cells), episodes=g.cells))
    direct = aacas.simulate(aacas.GameSetup.concat(setups), engine="numba")
    order = np.concatenate([g.cells for g in aacas.sweeps.sweep.cell_groups(cfg)])
    assert direct.min_separation.tobytes() == flat[order].tobytes()
    # Chunk sizes, workers, tiles and executors: the same bytes.
    small = run_sweep(cfg, chunk_size=3, workers=2)
    for tile_size, executor in ((5, InProcess()), (12, LocalProcesses(2)), (1000, InProcess())):
        path = tmp_path / f"s{tile_size}.zarr"
        with SweepStore.create_or_resume(path, cfg, tile_size=tile_size) as store:
            store.run(executor)
            assert store.verify() == {}
            assert "near_collisions" in store.tile_variables
        got = xr.open_zarr(path).load()
        for name in ("outcome", "steps", "min_separation", *METRICS):
            assert got[name].values.tobytes() == ref[name].values.tobytes(), (tile_size, name)
            assert small[name].values.tobytes() == ref[name].values.tobytes(), name
    # The numpy engine: the same outcomes.
    np_ds = run_sweep(cfg, engine="numpy")
    assert np.array_equal(np_ds["outcome"].values, ref["outcome"].values)


def test_a_store_resumes_with_repeats(tmp_path: Path) -> None:
    cfg = _sweep("test_compiled:Jitter", 3)
    path = tmp_path / "r.zarr"
    with SweepStore.create_or_resume(path, cfg, tile_size=6) as store:
        todo = store.missing()
        for tile, values in InProcess().run(cfg, store.tiling, todo[: len(todo) // 2]):
            store.write(tile, values)
    with SweepStore.create_or_resume(path, cfg, tile_size=6) as store:
        assert 0 < len(store.missing()) < store.tiling.count
        store.run()
        assert store.missing() == [] and store.verify() == {}
    got = xr.open_zarr(path).load()
    ref = run_sweep(cfg)
    assert got["lowc_duration"].values.tobytes() == ref["lowc_duration"].values.tobytes()


def test_stores_without_the_metrics_or_repeats_open_and_summarise(tmp_path: Path) -> None:
    cfg = _sweep("lead_point", 1, metrics=False)
    path = tmp_path / "old.zarr"
    with SweepStore.create_or_resume(path, cfg) as store:
        store.run()
        assert not set(METRICS) & set(store.tile_variables)
    ds = xr.open_zarr(path)
    assert not set(METRICS) & set(ds.data_vars) and "repeat" not in ds.dims
    # A config written before repeats and well_clear existed reads as this one.
    data = json.loads(cfg.model_dump_json())
    del data["repeats"], data["scenario"]["well_clear"]
    assert SweepConfig.model_validate_json(json.dumps(data)) == cfg
    r = runner.invoke(app, ["summary", str(path)])
    assert r.exit_code == 0, r.output
    assert "collision" in r.output and "near collision" not in r.output
    r = runner.invoke(app, ["summary", str(path), "--format", "json"])
    assert "lowc" not in r.stdout


def test_summary_gives_every_rate_a_wilson_interval_and_metric_statistics(tmp_path: Path) -> None:
    from aacas.sweeps.analysis import rates, statistics, wilson_interval

    cfg = _sweep("test_compiled:Jitter", 4)
    path = tmp_path / "m.zarr"
    with SweepStore.create_or_resume(path, cfg) as store:
        store.run()
    ds = xr.open_zarr(path).load()
    rows = {r["event"]: r for r in rates(ds)}
    assert set(rows) == {"collision", "goal", "time-out", "loss of well clear", "near collision"}
    n = ds["outcome"].size
    nmac = int((ds["near_collisions"].values > 0).sum())
    assert rows["near collision"]["count"] == nmac and rows["near collision"]["episodes"] == n
    assert (rows["near collision"]["low"], rows["near collision"]["high"]) == wilson_interval(
        nmac, n
    )
    stats = {r["variable"]: r for r in statistics(ds)}
    lowc = ds["lowc_time"].values
    assert stats["lowc_time"]["values"] == int(np.isfinite(lowc).sum())
    assert stats["t_closest"]["mean"] == pytest.approx(float(ds["t_closest"].mean()))
    assert stats["t_closest"]["p50"] == pytest.approx(float(np.median(ds["t_closest"].values)))
    r = runner.invoke(app, ["summary", str(path)])
    assert r.exit_code == 0, r.output
    assert "4 repeats per cell" in r.output and "near collision" in r.output
    assert "t_closest (s)" in r.output
    r = runner.invoke(app, ["summary", str(path), "--by", "pursuer_x", "--format", "json"])
    records = json.loads(r.stdout)
    assert records[0]["nmac"] == nmac
    assert records[0]["nmac_low"] == pytest.approx(wilson_interval(nmac, n)[0])
    assert sum(rec["nmac"] for rec in records[1:]) == nmac
    r = runner.invoke(app, ["summary", str(path), "--format", "csv"])
    assert r.stdout.splitlines()[0].endswith("nmac,nmac_rate,nmac_low,nmac_high")


def test_a_map_of_repeats_shows_the_collision_probability(tmp_path: Path) -> None:
    from aacas.plots import failure_map

    ds = run_sweep(_sweep("test_compiled:Jitter", 4))
    fig = failure_map(ds, "pursuer_x", "pursuer_y")
    bars = [a for a in fig.axes if a.get_label() == "<colorbar>"]
    assert len(bars) == 1 and "probability over 4 repeats" in bars[0].get_ylabel()
    mesh = fig.axes[0].collections[0]
    want = ds["collided"].mean("repeat").transpose("pursuer_y", "pursuer_x").values
    assert np.allclose(np.asarray(mesh.get_array()).reshape(want.shape), want)
    out = tmp_path / "map.png"
    r = runner.invoke(
        app,
        ["plot", str(_nc(ds, tmp_path)), "--x", "pursuer_x", "--y", "pursuer_y", "--out", str(out)],
    )
    assert r.exit_code == 0, r.output and out.is_file()


def _nc(ds: xr.Dataset, tmp_path: Path) -> Path:
    path = tmp_path / "r.nc"
    ds.to_netcdf(path)
    return path


def test_replay_of_a_repeat_draws_that_repeats_numbers() -> None:
    from aacas.outputs.replay import replay

    cfg = _sweep("test_compiled:Jitter", 4)
    ds = run_sweep(cfg)
    sep = ds["min_separation"]
    for r in range(4):
        spec = {"pursuer_x": "7.33", "pursuer_y": "0", "repeat": str(r)}
        got = replay(cfg, ds, spec)
        assert got.matches
        stored = float(sep.isel(pursuer_x=1, pursuer_y=1, repeat=r))
        assert got.outcomes.min_separation[0] == pytest.approx(stored, abs=1e-7)
    assert len(set(np.round(sep.isel(pursuer_x=1, pursuer_y=1).values, 9))) == 4


def test_a_threshold_needs_or_makes_the_well_clear_table() -> None:
    base = preset("paper-v1")
    assert base.with_values(
        {"well_clear.tau": 3.0}
    ).well_clear == aacas.components.monitors.WellClear(tau=3.0)
    with pytest.raises(ConfigError, match=r"well_clear.tau: the scenario has no well_clear table"):
        SweepConfig.from_dict({"axes": [{"field": "well_clear.tau", "values": [1.0, 2.0]}]})
    cfg = SweepConfig.from_dict(
        {
            "scenario": {"well_clear": {}},
            "axes": [{"field": "well_clear.tau", "values": [0.0, 3.0]}],
        }
    )
    ds = run_sweep(cfg)  # a per-episode axis: one batch
    assert ds["lowc_time"].dims == ("well_clear_tau",)
    assert ds["lowc_time"].values[0] >= ds["lowc_time"].values[1]  # a longer look-ahead, sooner
