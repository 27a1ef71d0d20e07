"""The compiled engine (numba) against the numpy engine, and its own invariants."""

from __future__ import annotations

import math

import numba as nb
import numpy as np
import pytest

import aacas
import aacas.engines.compiled
from aacas.components.rows import uniform_row
from aacas.engines.game import resolve_engine
from conftest import hard_scenario


def _setup(base: aacas.Scenario, n: int, seed: int) -> aacas.engines.game.GameSetup:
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
    out = aacas.engines.compiled.rollout(
        setup, progress=lambda k: calls.append((k, threading.get_ident())), threads=2
    )
    assert sum(k for k, _ in calls) == 4000 and all(t == here for _, t in calls)
    ref = aacas.engines.compiled.rollout(setup)
    np.testing.assert_array_equal(out.steps, ref.steps)
    np.testing.assert_array_equal(out.evader.heading, ref.evader.heading)


def test_an_interrupt_stops_every_thread(monkeypatch) -> None:
    # Ctrl-C arrives in the calling thread (here: raised from its progress callback);
    # the other threads stop within one kernel call and nothing is left running.
    import threading

    claims: list[aacas.engines.compiled._Claims] = []

    class Recorded(aacas.engines.compiled._Claims):
        def __init__(self, n: int) -> None:
            super().__init__(n)
            claims.append(self)

    monkeypatch.setattr(aacas.engines.compiled, "_Claims", Recorded)
    setup = _setup(CASES["v1-original"], 20_000, seed=13)
    before = threading.active_count()

    def interrupt(k: int) -> None:
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        aacas.engines.compiled.rollout(setup, progress=interrupt, threads=2)
    assert threading.active_count() == before
    assert claims[0].next < 20_000 // 4  # the other thread did not go on to the end


def test_empty_and_single_episode_batches() -> None:
    setup = _setup(CASES["v1-both"], 1, seed=9)
    one = aacas.simulate(setup, engine="numba")
    assert one.outcome.shape == (1,) and one.outcome[0] >= 0
    for engine in ("numpy", "numba"):
        empty = aacas.simulate(setup.take(np.arange(0)), engine=engine)
        assert empty.outcome.shape == (0,)


class _Straight(aacas.Evader):
    """Flies its start heading (no compiled rule)."""

    kind = "test_straight"

    def command(self, view, params, memory):
        return view.agent.heading, memory


def test_games_it_does_not_model_fall_back_or_fail_clearly() -> None:
    user = aacas.preset("paper-v1").with_values({"evader.kind": "test_compiled:_Straight"})
    setup = aacas.build_setup(user)
    choice = aacas.engines.choose("auto", setup)
    assert choice.engine == "numpy" and "has no compiled rule" in str(choice.reason)
    assert "test_straight" in str(choice.reason) or "_Straight" in str(choice.reason)
    with pytest.raises(ValueError, match="engine: the numba engine cannot run this game"):
        aacas.simulate(setup, engine="numba")
    fast_turn = aacas.build_setup(aacas.preset("paper-v1", evader__gain=200.0))
    assert resolve_engine("auto", fast_turn) == "numpy"
    with pytest.raises(ValueError, match="engine: unknown engine 'jax'"):
        aacas.simulate(setup, engine="jax")
    assert resolve_engine("auto", aacas.build_setup(aacas.preset("paper-v1"))) == "numba"


@pytest.mark.parametrize("swept", [False, True])
def test_several_pursuers_and_scripted_obstacles_match_the_numpy_engine(swept: bool) -> None:
    # Four pursuers (lead points of their own) and four scripted obstacles, V2 both.
    base = aacas.Scenario.from_dict(
        {
            "collision_check": "swept" if swept else "endpoint",
            "evader": {"variant": "both", "goal_x": 40.0},
            "pursuers": [
                {"x": 12.0, "y": 6.0},
                {"x": 18.0, "y": -7.0, "speed": 3.0},
                {"x": 25.0, "y": 2.0, "lead": 0.2},
                {"x": 30.0, "y": -3.0, "speed": 5.0, "u_max": 1.0},
            ],
            "obstacles": [
                {"coeffs_x": [10.0, -0.3], "coeffs_y": [3.0, -0.2]},
                {"coeffs_x": [20.0], "coeffs_y": [-2.0]},
                {"coeffs_x": [28.0, -1.0, 0.02], "coeffs_y": [5.0, 0.0, -0.03]},
                {"coeffs_x": [35.0, -2.0], "coeffs_y": [-6.0, 0.5]},
            ],
            "wind_x": 0.3,
            "wind_y": -0.2,
        },
        base=aacas.preset("paper-v2"),
    )
    rng = np.random.default_rng(3)
    n = 400
    setup = aacas.build_setup(
        base,
        {
            "pursuers[0].x": rng.uniform(5, 20, n),
            "pursuers[1].y": rng.uniform(-10, 10, n),
            "obstacles[0].coeffs_y[0]": rng.uniform(-5, 5, n),
            "wind_x": rng.uniform(-1, 1, n),
        },
    )
    assert resolve_engine("auto", setup) == "numba"
    a = aacas.simulate(setup, engine="numba")
    b = aacas.simulate(setup, engine="numpy")
    assert np.array_equal(a.outcome, b.outcome)
    assert np.array_equal(a.steps, b.steps)
    assert np.array_equal(a.collided_with, b.collided_with)
    assert set(np.unique(a.outcome)) >= {0}
    np.testing.assert_allclose(a.agent_min_separation, b.agent_min_separation, atol=1e-7)
    np.testing.assert_allclose(a.min_separation, a.agent_min_separation.min(axis=1))


# ---- a random component with both rules: the same draws on either engine -----------------
class Jitter(aacas.Pursuer):
    """Pursues the evader's position with a random turn-rate kick each step (a test kind)."""

    kind = "test_jitter"
    steers = "turn_rate"
    compiled = None  # set below, once the numba rule exists

    def command(self, view, params, memory):
        p, e = view.agent, view.target
        bearing = np.arctan2(e.y - p.y, e.x - p.x)
        err = np.mod(bearing - p.heading + np.pi, 2 * np.pi) - np.pi
        kick = 2.0 * view.rng.uniform(3) - 1.0
        return 2.0 * err + kick, memory


@nb.njit(inline="always", error_model="numpy")
def _jitter_row(s, ints, i, W, A, P, M, E):  # type: ignore[no-untyped-def]
    dx = s[E[0] + i] - s[A[0] + i]
    dy = s[E[1] + i] - s[A[1] + i]
    err = math.atan2(dy, dx) - s[A[2] + i] + math.pi
    err = err - 2.0 * math.pi * math.floor(err / (2.0 * math.pi)) - math.pi
    kick = 2.0 * uniform_row(ints[W[7] + i], ints[W[6] + i], A[6] + 3) - 1.0
    return 2.0 * err + kick, 0.0, 0.0


Jitter.compiled = aacas.components.base.CompiledRule(row=_jitter_row)


def test_random_draws_are_the_same_bits_on_both_engines() -> None:
    keys = aacas.components.base.episode_keys(11, np.arange(2000))
    steps = np.arange(2000) * 7

    @nb.njit
    def draw(k, s, stream):  # type: ignore[no-untyped-def]
        out = np.empty(len(k))
        for i in range(len(k)):
            out[i] = uniform_row(k[i], s[i], stream)
        return out

    u = aacas.components.base.uniform(keys, steps, 130)
    assert np.array_equal(draw(keys.view(np.int64), steps, 130), u)
    assert ((u >= 0) & (u < 1)).all() and abs(u.mean() - 0.5) < 0.02


def test_a_random_pursuer_does_not_depend_on_batching_or_engine() -> None:
    sc = aacas.preset("paper-v1", evader__variant="both").with_values(
        {"pursuer.kind": "test_compiled:Jitter", "pursuer.u_max": 3.0, "seed": 5}
    )
    xs, ys = np.meshgrid(np.linspace(2, 18, 12), np.linspace(-8, 8, 12), indexing="ij")
    over = {"pursuer.x": xs.ravel(), "pursuer.y": ys.ravel()}
    setup = aacas.build_setup(sc, over, episodes=np.arange(144) + 1000)
    assert resolve_engine("auto", setup) == "numba"
    a = aacas.simulate(setup, engine="numba")
    b = aacas.simulate(setup, engine="numpy")
    assert np.array_equal(a.outcome, b.outcome) and np.array_equal(a.steps, b.steps)
    np.testing.assert_allclose(a.min_separation, b.min_separation, atol=1e-7)
    # The same episode alone, among others, and in another order: the same bytes.
    for engine, ref in (("numba", a), ("numpy", b)):
        alone = aacas.simulate(setup.take(np.array([37])), engine=engine)
        assert alone.min_separation.tobytes() == ref.min_separation[37:38].tobytes()
        order = np.random.default_rng(0).permutation(144)
        shuffled = aacas.simulate(setup.take(order), engine=engine, chunk_size=16)
        assert shuffled.min_separation.tobytes() == ref.min_separation[order].tobytes()
    # Another seed, or other episode indices, draw other numbers.
    other = aacas.simulate(aacas.build_setup(sc.with_values({"seed": 6}), over), engine="numba")
    assert not np.array_equal(other.min_separation, a.min_separation)
