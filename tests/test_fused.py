"""The compiled engine (numba) against the numpy engine, and its own invariants."""

from __future__ import annotations

import math

import numpy as np
import pytest

import aacas
import aacas.fused
from aacas.game import resolve_engine
from conftest import hard_scenario


def _setup(base: aacas.Scenario, n: int, seed: int) -> aacas.game.GameSetup:
    rng = np.random.default_rng(seed)
    overrides = {
        "evader.heading": rng.uniform(-math.pi, math.pi, n),
        "evader.speed": rng.uniform(1, 11, n),
        "evader.goal_x": rng.uniform(5, 40, n),
        "evader.goal_y": rng.uniform(-10, 10, n),
        "pursuer.x": rng.uniform(-5, 30, n),
        "pursuer.y": rng.uniform(-15, 15, n),
        "pursuer.speed": rng.uniform(1, 11, n),
        "pursuer.heading": rng.uniform(-math.pi, math.pi, n),
        "pursuer.lead": rng.uniform(0, 1, n),
    }
    return aacas.build_setup(base, overrides)


CASES = {
    "v1-original": aacas.preset("paper-v1", evader__variant="original"),
    "v1-both": aacas.preset("paper-v1", evader__variant="both"),
    "v2-bounded-swept-norefresh": hard_scenario(),
    "v2-convergence": aacas.preset("paper-v2", evader__variant="convergence"),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_numba_agrees_with_numpy_outcome_for_outcome(case: str) -> None:
    setup = _setup(CASES[case], 400, seed=len(case))
    a = aacas.simulate(setup, engine="numpy")
    b = aacas.simulate(setup, engine="numba")
    np.testing.assert_array_equal(a.outcome, b.outcome)
    np.testing.assert_array_equal(a.steps, b.steps)
    np.testing.assert_array_equal(a.end_time, b.end_time)
    np.testing.assert_array_equal(np.isnan(a.collision_time), np.isnan(b.collision_time))
    # Only sin/cos/atan2 differ (by a few ulp), so trajectories stay close.
    for u, v in ((a.evader, b.evader), (a.pursuer, b.pursuer)):
        assert u is not None and v is not None
        np.testing.assert_allclose(v.x, u.x, rtol=0, atol=1e-7)
        np.testing.assert_allclose(v.y, u.y, rtol=0, atol=1e-7)
    np.testing.assert_allclose(b.min_separation, a.min_separation, rtol=0, atol=1e-7)


def test_results_do_not_depend_on_rows_or_threads() -> None:
    setup = _setup(CASES["v1-both"], 5000, seed=3)
    ref = aacas.simulate(setup, engine="numba", chunk_size=4096)  # capped at ROWS
    for kwargs in (
        {"chunk_size": 1},
        {"chunk_size": 37},
        {"workers": 2},
        {"workers": 3, "chunk_size": 5},
    ):
        out = aacas.simulate(setup, engine="numba", **kwargs)
        for name in ("outcome", "steps", "min_separation"):
            np.testing.assert_array_equal(getattr(out, name), getattr(ref, name), err_msg=name)
        np.testing.assert_array_equal(out.evader.x, ref.evader.x)
        assert out.pursuer is not None and ref.pursuer is not None
        np.testing.assert_array_equal(out.pursuer.heading, ref.pursuer.heading)


def test_progress_counts_every_episode_once() -> None:
    setup = _setup(CASES["v1-original"], 3000, seed=5)
    seen: list[int] = []
    out = aacas.simulate(setup, engine="numba", chunk_size=256, progress=seen.append)
    assert sum(seen) == 3000 and len(seen) > 1
    assert (out.outcome >= 0).all()


def test_threads_share_the_work_and_report_progress_here() -> None:
    import threading

    setup = _setup(CASES["v2-convergence"], 4000, seed=11)
    here = threading.get_ident()
    calls: list[tuple[int, int]] = []
    out = aacas.fused.rollout(
        setup, progress=lambda k: calls.append((k, threading.get_ident())), threads=2
    )
    assert sum(k for k, _ in calls) == 4000 and all(t == here for _, t in calls)
    ref = aacas.fused.rollout(setup)
    np.testing.assert_array_equal(out.steps, ref.steps)
    np.testing.assert_array_equal(out.evader.heading, ref.evader.heading)


def test_an_interrupt_stops_every_thread(monkeypatch) -> None:
    # Ctrl-C arrives in the calling thread (here: raised from its progress callback);
    # the other threads stop within one kernel call and nothing is left running.
    import threading

    claims: list[aacas.fused._Claims] = []

    class Recorded(aacas.fused._Claims):
        def __init__(self, n: int) -> None:
            super().__init__(n)
            claims.append(self)

    monkeypatch.setattr(aacas.fused, "_Claims", Recorded)
    setup = _setup(CASES["v1-original"], 20_000, seed=13)
    before = threading.active_count()

    def interrupt(k: int) -> None:
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        aacas.fused.rollout(setup, progress=interrupt, threads=2)
    assert threading.active_count() == before
    assert claims[0].next < 20_000 // 4  # the other thread did not go on to the end


def test_empty_and_single_episode_batches() -> None:
    setup = _setup(CASES["v1-both"], 1, seed=9)
    one = aacas.simulate(setup, engine="numba")
    assert one.outcome.shape == (1,) and one.outcome[0] >= 0
    for engine in ("numpy", "numba"):
        empty = aacas.simulate(setup.take(np.arange(0)), engine=engine)
        assert empty.outcome.shape == (0,)


def test_games_it_does_not_model_fall_back_or_fail_clearly() -> None:
    scripted = aacas.Scenario.from_dict(
        {"obstacles": [{"path": [[10.0, 3.0], [-0.5, -0.4]]}]}, base=aacas.preset("paper-v1")
    )
    setup = aacas.build_setup(scripted)
    assert resolve_engine("auto", setup) == "numpy"
    with pytest.raises(ValueError, match="engine: the numba engine cannot run this game"):
        aacas.simulate(setup, engine="numba")
    fast_turn = aacas.build_setup(aacas.preset("paper-v1", evader__gain=200.0))
    assert resolve_engine("auto", fast_turn) == "numpy"
    with pytest.raises(ValueError, match="engine: unknown engine 'jax'"):
        aacas.simulate(setup, engine="jax")
    assert resolve_engine("auto", aacas.build_setup(aacas.preset("paper-v1"))) == "numba"
