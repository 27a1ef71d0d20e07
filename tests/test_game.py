"""End conditions, step counts and the paper's geometric facts."""

from __future__ import annotations

import math

import numpy as np
import pytest

import aacas
import aacas.engines.numpy
from aacas.engines.game import Outcome, record, step_count_limit
from conftest import grid, one


def test_timeout_after_1501_steps_counts_as_success() -> None:
    assert step_count_limit(0.01, 15.0) == 1501
    # A pursuer far behind that never catches up, goal out of reach in 15 s.
    sc = aacas.preset("paper-v1", evader__goal_x=200.0, pursuer__x=-60.0, pursuer__speed=1.0)
    out = one(sc)
    assert out.outcome[0] == Outcome.TIMEOUT and out.steps[0] == 1501
    assert not out.collided[0]
    assert out.end_time[0] > 15.0 and math.isnan(out.collision_time[0])


def test_goal_reached_when_alone_at_the_expected_step() -> None:
    sc = aacas.preset("paper-v1", pursuer__enabled=False)
    out = one(sc)
    # Straight line at 4 m/s from 0 to within 1 m of 20: x > 19 first after 476 steps.
    assert out.outcome[0] == Outcome.GOAL
    assert out.steps[0] == 476
    assert math.isinf(out.min_separation[0])


def test_collision_is_checked_before_goal() -> None:
    # A static obstacle on the goal, equal radii: both conditions first hold at the same step.
    sc = aacas.Scenario.from_dict(
        {
            "pursuer": {"enabled": False},
            "obstacles": [{"path": [[20.0, 0.0]]}],
            "collision_radius": 1.0,
            "evader": {"r_min": 0.1},
        },
        base=aacas.preset("paper-v1"),
    )
    out = one(sc)
    assert out.outcome[0] == Outcome.COLLISION and out.steps[0] == 476
    alone = one(sc.with_values({"collision_radius": 0.5}))
    assert alone.outcome[0] == Outcome.GOAL and alone.steps[0] == 476


def test_goal_is_checked_before_timeout() -> None:
    # Reach the goal exactly on the last step: t > t_max and |p - goal| < 1 together.
    sc = aacas.preset("paper-v1", pursuer__enabled=False, t_max=4.75)
    assert step_count_limit(0.01, 4.75) == 476
    out = one(sc)
    assert out.steps[0] == 476 and out.outcome[0] == Outcome.GOAL


def test_46_cells_of_the_position_grid_collide_at_step_one(paper_results) -> None:
    ds = paper_results["position"]
    first = ds["steps"].sel(variant="original").values == 1
    assert first.sum() == 46
    assert np.flatnonzero(first.any(axis=1)).max() == 5  # the first six x-columns
    for variant in aacas.scenario.models.VARIANTS:
        steps = ds["steps"].sel(variant=variant).values
        assert (steps == 1).sum() == 46
        assert np.all(ds["collided"].sel(variant=variant).values[first])
    r = paper_results["restricted"]["steps"].values
    assert [int((r[i] == 1).sum()) for i in range(4)] == [22] * 4


def test_position_maps_are_mirror_symmetric_about_y0(paper_results) -> None:
    for name in ("position", "restricted"):
        c = paper_results[name]["collided"].values
        assert np.array_equal(c, c[..., ::-1]), name


def test_both_variant_time_outs(paper_results) -> None:
    counts = paper_results["position"].aacas.counts("variant").sel(variant="both")
    assert int(counts["timeouts"]) == 2174
    assert int(counts["collisions"]) == 166


def test_swept_check_catches_a_pass_through() -> None:
    # A fast scripted obstacle crosses the evader's path between two step ends.
    obstacle = {"path": [[2.0, -45.0], [0.0, 3000.0]]}  # 30 m per step along +y at x = 2
    base = aacas.Scenario.from_dict(
        {"pursuer": {"enabled": False}, "obstacles": [obstacle]}, base=aacas.preset("paper-v1")
    )
    swept = base.with_values({"collision_check": "swept"})
    x_end = one(base)
    x_swept = one(swept)
    assert x_end.outcome[0] == Outcome.GOAL
    assert x_swept.outcome[0] == Outcome.COLLISION and x_swept.steps[0] == 2
    assert x_swept.min_separation[0] < 2.0 < x_end.min_separation[0]


def test_record_matches_simulate_and_ends_with_nan() -> None:
    xs, ys = grid(np.array([4.0, 12.0]), np.array([-6.0, 3.0]))
    setup = aacas.build_setup(aacas.preset("paper-v1"), {"pursuer.x": xs, "pursuer.y": ys})
    a = aacas.simulate(setup)
    b, traj = record(setup)
    assert np.array_equal(a.outcome, b.outcome) and np.array_equal(a.steps, b.steps)
    for i in range(4):
        n = a.steps[i]
        assert traj.evader.x[n, i] == a.evader.x[i]
        assert np.all(np.isnan(traj.evader.x[n + 1 :, i]))


def test_chunking_does_not_change_results() -> None:
    xs, ys = grid(np.linspace(0, 20, 12), np.linspace(-10, 10, 12))
    setup = aacas.build_setup(
        aacas.preset("paper-v1", evader__variant="both"), {"pursuer.x": xs, "pursuer.y": ys}
    )
    a = aacas.simulate(setup)
    b = aacas.simulate(setup, chunk_size=50)
    for f in ("outcome", "steps", "end_time", "min_separation"):
        assert np.array_equal(getattr(a, f), getattr(b, f)), f
    assert np.array_equal(a.evader.x, b.evader.x)


def _split_small_batches(monkeypatch) -> None:
    import aacas.engines.compiled

    monkeypatch.setattr(aacas.engines.numpy, "MIN_EPISODES_PER_WORKER", 1)
    monkeypatch.setattr(aacas.engines.compiled, "MIN_EPISODES_PER_THREAD", 1)


@pytest.mark.parametrize("engine", ["numpy", "numba"])
def test_workers_do_not_change_results(monkeypatch, engine: str) -> None:
    _split_small_batches(monkeypatch)
    xs, ys = grid(np.linspace(0, 20, 15), np.linspace(-10, 10, 15))
    setup = aacas.build_setup(
        aacas.preset("paper-v2", evader__variant="both"), {"pursuer.x": xs, "pursuer.y": ys}
    )
    a = aacas.simulate(setup, engine=engine)
    seen: list[int] = []
    b = aacas.simulate(setup, workers=3, chunk_size=64, progress=seen.append, engine=engine)
    assert sum(seen) == setup.n and all(k >= 0 for k in seen)
    for f in ("outcome", "steps", "end_time", "min_separation", "collision_time"):
        assert np.array_equal(getattr(a, f), getattr(b, f), equal_nan=True), f
    assert np.array_equal(a.evader.heading, b.evader.heading)
    assert np.array_equal(a.pursuer.x, b.pursuer.x)


def test_spawned_workers_give_the_same_results(monkeypatch) -> None:
    # Platforms without fork start workers with spawn: same results. (Only the numpy
    # engine uses processes; the compiled one uses threads.)
    import multiprocessing

    engine = "numpy"

    _split_small_batches(monkeypatch)
    monkeypatch.setattr(
        aacas.engines.numpy, "process_context", lambda: multiprocessing.get_context("spawn")
    )
    xs, ys = grid(np.linspace(2, 18, 6), np.linspace(-8, 8, 6))
    setup = aacas.build_setup(aacas.preset("paper-v1"), {"pursuer.x": xs, "pursuer.y": ys})
    a = aacas.simulate(setup, engine=engine)
    b = aacas.simulate(setup, workers=2, engine=engine)
    assert np.array_equal(a.steps, b.steps) and np.array_equal(a.evader.x, b.evader.x)


@pytest.mark.parametrize("engine", ["numpy", "numba"])
@pytest.mark.parametrize("heading", [20.0, -20.0, 7.0, 20.0 - 6 * math.pi, 1e3])
def test_a_start_heading_is_the_same_angle_wrapped(engine: str, heading: float) -> None:
    from aacas.core.kinematics import wrap_angle
    from reference import RefScenario, run_episode

    sc = aacas.preset("paper-v1", evader__variant="both", pursuer__y=5.0)
    xs = np.linspace(4, 16, 7)
    a = aacas.simulate(
        aacas.build_setup(sc.with_values({"evader.heading": heading}), {"pursuer.x": xs}),
        engine=engine,
    )
    wrapped = float(wrap_angle(np.array(heading)))
    b = aacas.simulate(
        aacas.build_setup(sc.with_values({"evader.heading": wrapped}), {"pursuer.x": xs}),
        engine=engine,
    )
    assert a.min_separation.tobytes() == b.min_separation.tobytes()
    assert a.steps.tobytes() == b.steps.tobytes()
    for k, x in enumerate(xs):
        ref = run_episode(
            RefScenario.from_config(sc.with_values({"evader.heading": heading, "pursuer.x": x}))
        )
        assert ref.steps == a.steps[k] and ref.outcome == Outcome(a.outcome[k]).name.lower()


def test_an_episode_does_not_depend_on_the_rest_of_its_batch() -> None:
    # A fast-turning pursuer elsewhere in the batch changes how headings are wrapped
    # for the whole batch; no episode's result may change with it.
    sc = aacas.preset("paper-v1", evader__variant="both", evader__heading=20.0, pursuer__y=5.0)
    n = 64
    gains = np.full(n, 2.0)
    gains[7] = 150.0
    xs = np.linspace(3, 18, n)
    mixed = aacas.simulate(
        aacas.build_setup(sc, {"pursuer.x": xs, "pursuer.gain": gains}), engine="numpy"
    )
    alone = aacas.simulate(aacas.build_setup(sc, {"pursuer.x": xs}), engine="numpy")
    keep = np.arange(n) != 7
    assert mixed.min_separation[keep].tobytes() == alone.min_separation[keep].tobytes()
    assert mixed.evader.x[keep].tobytes() == alone.evader.x[keep].tobytes()
    single = aacas.simulate(aacas.build_setup(sc, {"pursuer.x": xs[3:4]}), engine="numpy")
    assert single.min_separation.tobytes() == alone.min_separation[3:4].tobytes()
