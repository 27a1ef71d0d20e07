"""The reinforcement-learning adapters: API checks, determinism, parity with the engines."""

from __future__ import annotations

import math
import subprocess
import sys
import warnings

import numpy as np
import pytest

import aacas
from aacas.core.schema import Outcome
from aacas.engines.stepper import Stepper

gym = pytest.importorskip("gymnasium")
pytest.importorskip("pettingzoo")

from gymnasium.utils.env_checker import check_env  # noqa: E402

import aacas.rl as rl  # noqa: E402

POSITION_RANGES = {"pursuer.x": (0.0, 20.0), "pursuer.y": (-10.0, 10.0)}


def crowded() -> aacas.Scenario:
    """Two pursuers of other kinds, a scripted obstacle and wind."""
    return aacas.Scenario.from_dict(
        {
            "wind_x": 0.5,
            "evader": {"variant": "both"},
            "pursuers": [
                {"kind": "lead_point", "x": 12.0, "y": 5.0},
                {"kind": "pure_pursuit", "x": 15.0, "y": -6.0, "speed": 3.0, "u_max": 1.5},
            ],
            "obstacles": [{"coeffs_x": [30.0, -2.0, 0.0], "coeffs_y": [1.0, 0.0, 0.05]}],
        },
        base=aacas.preset("paper-v1"),
    )


def position_cells(step: int = 5) -> tuple[aacas.Scenario, dict[str, np.ndarray]]:
    """Every ``step``-th cell of the paper's position test (Figs. 5-8), every variant."""
    axis_x = np.linspace(0.0, 20.0, 50)[::step]
    axis_y = np.linspace(-10.0, 10.0, 50)[::step]
    v, x, y = np.meshgrid(np.array(aacas.scenario.models.VARIANTS, dtype=object), axis_x, axis_y)
    over = {"evader.variant": v.ravel(), "pursuer.x": x.ravel(), "pursuer.y": y.ravel()}
    return aacas.preset("paper-v1"), over


def rule_commands(setup: aacas.GameSetup) -> tuple[np.ndarray, Stepper]:
    """The evader's turn rates (rad/s) each step when its own rule steers, ``(T, B)``."""
    st = Stepper(setup)
    us = []
    while not st.finished.all():
        us.append(st.step().evader_u.copy())
    return np.array(us), st


# ---- packaging ---------------------------------------------------------------------------
def test_import_aacas_does_not_import_gymnasium() -> None:
    code = "import sys, aacas; print('gymnasium' in sys.modules, 'pettingzoo' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "False"]


def test_registered_id_makes_single_and_vector_envs() -> None:
    env = gym.make(rl.EVADER_ID, scenario="paper-v2")
    assert isinstance(env.unwrapped, rl.EvaderEnv)
    assert env.action_space.high[0] == 2.0  # paper-v2's evader u_max
    vec = gym.make_vec(rl.EVADER_ID, num_envs=3)
    assert isinstance(vec, rl.EvaderVectorEnv)
    assert vec.reset(seed=0)[0].shape == (3, 6)


# ---- API checks ---------------------------------------------------------------------------
def test_check_env_plain() -> None:
    env = gym.make(rl.EVADER_ID).unwrapped
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env)
    messages = [str(w.message) for w in caught]
    # Only the advice to normalise the action (the turn rate's bound is 2 pi rad/s).
    assert all("normalized" in m for m in messages), messages


def test_check_env_randomised_crowded() -> None:
    env = rl.EvaderEnv(crowded(), randomize=POSITION_RANGES)
    check_env(env)
    assert env.observation_space.shape == (2 + 4 * 3,)
    assert env.action_space.high[0] == pytest.approx(2.0 * math.pi)  # gain 2 x pi


def test_parallel_api() -> None:
    from pettingzoo.test import parallel_api_test

    env = rl.PursuitParallelEnv(scenario=crowded(), randomize=POSITION_RANGES)
    parallel_api_test(env, num_cycles=2000)
    assert env.possible_agents == ["evader", "pursuer_0", "pursuer_1"]
    assert env.action_space("pursuer_1").high[0] == 1.5  # its u_max


def test_observations_stay_in_their_bounds() -> None:
    env = rl.EvaderEnv(crowded(), randomize=POSITION_RANGES)
    env.action_space.seed(0)
    for episode in range(3):
        obs, _ = env.reset(seed=episode)
        done = False
        while not done:
            assert env.observation_space.contains(obs)
            obs, _, term, trunc, _ = env.step(env.action_space.sample())
            done = term or trunc
        assert env.observation_space.contains(obs)


# ---- definitions -------------------------------------------------------------------------
def test_observation_in_the_evaders_frame() -> None:
    # Evader at the origin heading +y (pi/2), goal (20, 0); a pursuer 10 m ahead at (0, 10)
    # aimed at it: the goal lies 20 m to the evader's right, the pursuer 10 m ahead,
    # closing at 4 + 4 m/s.
    scenario = aacas.preset(
        "paper-v1", evader__heading=math.pi / 2, pursuer__x=0.0, pursuer__y=10.0
    ).with_values({"pursuer.kind": "pure_pursuit"})
    obs, info = rl.EvaderEnv(scenario).reset(seed=0)
    np.testing.assert_allclose(obs, [0.0, -20.0, 10.0, 0.0, -8.0, 0.0], atol=1e-12)
    assert info["outcome"] == -1 and info["steps"] == 0 and info["separation"] == 10.0


def test_reward_and_goal_closed_form() -> None:
    # No pursuer; fly straight at 4 m/s from 20 m: the goal (radius 1 m) is reached once
    # 0.04 m x steps > 19 m, at step 476; the rewards sum to the progress (19.04 / 20) + 1.
    scenario = aacas.preset("paper-v1").with_values({"pursuers[0].enabled": False})
    env = rl.EvaderEnv(scenario)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (2,)
    total, steps, term, trunc = 0.0, 0, False, False
    while not (term or trunc):
        obs, r, term, trunc, info = env.step(np.zeros(1))
        total += r
        steps += 1
    assert term and not trunc and info["outcome"] == Outcome.GOAL
    assert steps == 476
    assert obs[0] == pytest.approx(20.0 - 0.04 * 476) and obs[1] == 0.0
    assert total == pytest.approx(1.0 + (0.04 * 476) / 20.0)


def test_collision_reward_and_truncation() -> None:
    # Head on, 20 m apart, both at 4 m/s straight: separation 20 - 0.08 k < 2 at k = 226.
    scenario = aacas.preset(
        "paper-v1", evader__goal_x=100.0, pursuer__x=20.0, pursuer__heading=math.pi
    ).with_values({"pursuer.kind": "pure_pursuit"})  # on the line of sight: flies straight
    env = rl.EvaderEnv(scenario, collision_reward=-5.0)
    env.reset(seed=0)
    k, term, trunc = 0, False, False
    while not (term or trunc):
        _, r, term, trunc, info = env.step(np.zeros(1))
        k += 1
    assert term and k == 226 and info["outcome"] == Outcome.COLLISION and not trunc
    assert r == pytest.approx(-5.0 + 0.04 / 100.0)
    # Circling (99 rad/s is clipped to 2 pi rad/s) with no pursuer: the time limit
    # (15 s) truncates at step 1501.
    env = rl.EvaderEnv(aacas.preset("paper-v1").with_values({"pursuers[0].enabled": False}))
    env.reset(seed=0)
    k, term, trunc = 0, False, False
    while not (term or trunc):
        _, r, term, trunc, info = env.step(np.full(1, 99.0))
        k += 1
    assert trunc and not term and info["outcome"] == Outcome.TIMEOUT and k == 1501


# ---- determinism -------------------------------------------------------------------------
def rollout(env: rl.EvaderEnv, seed: int | None, n: int = 40) -> list[np.ndarray]:
    obs, _ = env.reset(seed=seed)
    out = [obs]
    for k in range(n):
        obs, r, term, trunc, _ = env.step(np.array([math.sin(0.1 * k)]))
        out += [obs, np.array([r])]
        if term or trunc:  # a step after the end is refused
            break
    return out


def test_reset_seed_is_deterministic() -> None:
    env = rl.EvaderEnv(crowded(), randomize=POSITION_RANGES)
    a = rollout(env, 7)
    b_next = rollout(env, None)  # episode 1 of seed 7
    b = rollout(env, 7)
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    assert not np.array_equal(a[0], b_next[0])  # a new start position
    again = rl.EvaderEnv(crowded(), randomize=POSITION_RANGES)
    rollout(again, 7)
    assert all(np.array_equal(x, y) for x, y in zip(b_next, rollout(again, None), strict=True))
    assert not np.array_equal(a[0], rollout(again, 8)[0])


def test_random_starts_cover_their_ranges() -> None:
    vec = rl.EvaderVectorEnv(400, randomize=POSITION_RANGES)
    vec.reset(seed=1)
    start = vec.game.stepper.pursuers[0]
    assert 0.0 <= start.x.min() < 1.0 and 19.0 < start.x.max() < 20.0
    assert -10.0 <= start.y.min() < -9.0 and 9.0 < start.y.max() < 10.0
    assert abs(start.x.mean() - 10.0) < 1.0


# ---- parity with the engines -------------------------------------------------------------
def test_stepper_matches_the_engines_on_position_cells() -> None:
    scenario, over = position_cells(step=3)
    setup = aacas.build_setup(scenario, over)
    numpy_out = aacas.simulate(setup, engine="numpy")
    numba_out = aacas.simulate(setup, engine="numba")
    st = Stepper(setup)
    final = np.full((setup.n, 3), np.nan)
    steps = np.zeros(setup.n, dtype=np.int64)
    while not st.finished.all():
        r = st.step()
        e = st.evader
        final[r.ended] = np.stack([e.x, e.y, e.heading], axis=1)[r.ended]
        steps[r.ended] = st.steps[r.ended]
    assert np.array_equal(st.outcome, numpy_out.outcome)
    assert np.array_equal(steps, numpy_out.steps)
    ev = numpy_out.evader
    assert np.array_equal(final, np.stack([ev.x, ev.y, ev.heading], axis=1))
    assert np.array_equal(st.outcome, numba_out.outcome)
    assert np.array_equal(steps, numba_out.steps)
    assert len(set(st.outcome.tolist())) == 3  # collisions, goals and time-outs all occur


@pytest.mark.parametrize(("x", "y", "variant"), [(6.0, 3.0, "both"), (14.0, -2.0, "original")])
def test_env_replay_reproduces_the_recorded_trajectory(x: float, y: float, variant: str) -> None:
    scenario = aacas.preset("paper-v1", evader__variant=variant, pursuer__x=x, pursuer__y=y)
    setup = aacas.build_setup(scenario)
    out, traj = aacas.record(setup)
    us, _ = rule_commands(setup)
    env = rl.EvaderEnv(scenario)
    obs, _ = env.reset(seed=scenario.seed)
    for k, u in enumerate(us[:, 0], start=1):
        obs, _, term, trunc, info = env.step(np.array([u]))
        e = env.game.stepper.evader
        p = env.game.stepper.pursuers[0]
        assert (e.x[0], e.y[0], e.heading[0]) == (
            traj.evader.x[k, 0],
            traj.evader.y[k, 0],
            traj.evader.heading[k, 0],
        )
        assert (p.x[0], p.y[0]) == (traj.pursuers[0].x[k, 0], traj.pursuers[0].y[k, 0])
        if term or trunc:
            break
    assert k == out.steps[0] == len(us) and info["outcome"] == out.outcome[0]
    # The observed goal is the recorded one seen from the evader's frame.
    h = traj.evader.heading[k, 0]
    gx, gy = 20.0 - traj.evader.x[k, 0], 0.0 - traj.evader.y[k, 0]
    expected = [math.cos(h) * gx + math.sin(h) * gy, math.cos(h) * gy - math.sin(h) * gx]
    np.testing.assert_allclose(obs[:2], expected, rtol=1e-12, atol=1e-12)


def test_vector_env_replay_matches_simulate_on_position_cells() -> None:
    scenario, over = position_cells(step=5)
    setup = aacas.build_setup(scenario, over)
    expected = aacas.simulate(setup)
    us, _ = rule_commands(setup)
    n = setup.n
    vec = rl.EvaderVectorEnv(n, scenario, overrides=over)
    vec.reset(seed=[scenario.seed] * n)
    end_step = np.zeros(n, dtype=np.int64)
    outcome = np.full(n, -1)
    for k in range(len(us)):
        _, _, term, trunc, info = vec.step(us[k][:, None])
        new = (term | trunc) & (end_step == 0)
        end_step[new] = k + 1
        outcome[new] = info["outcome"][new]
    assert (end_step > 0).all()
    assert np.array_equal(end_step, expected.steps)
    assert np.array_equal(outcome, expected.outcome)


def test_pettingzoo_agents_by_commands_or_rules_match_the_engine() -> None:
    scenario = crowded()
    setup = aacas.build_setup(scenario)
    expected = aacas.simulate(setup, engine="numpy")
    st = Stepper(setup)
    record = []
    while not st.finished.all():
        r = st.step()
        record.append((r.evader_u[0], r.pursuer_u[0][0], r.pursuer_u[1][0]))
    for given in (("evader",), ("evader", "pursuer_0", "pursuer_1"), ()):
        env = rl.PursuitParallelEnv(scenario)
        env.reset(seed=0)
        names = ["evader", "pursuer_0", "pursuer_1"]
        k = 0
        while env.agents:
            u = record[k]
            actions = {a: np.array([v]) for a, v in zip(names, u, strict=True) if a in given}
            _, rewards, terms, truncs, infos = env.step(actions)
            k += 1
        assert k == expected.steps[0] == len(record), given
        assert terms["evader"] or truncs["evader"]
        assert infos["evader"]["outcome"] == expected.outcome[0]
        assert rewards["pursuer_0"] == -rewards["evader"]
        e = env.game.stepper.evader
        assert (e.x[0], e.y[0]) == (expected.evader.x[0], expected.evader.y[0])


# ---- vector env ---------------------------------------------------------------------------
def test_vector_env_equals_single_envs() -> None:
    n, seed, steps = 5, 11, 260
    base = crowded().with_values({"t_max": 1.0})
    speeds = np.array([2.0, 3.0, 4.0, 5.0, 6.0])
    vec = rl.EvaderVectorEnv(
        n, base, overrides={"pursuers[1].speed": speeds}, randomize=POSITION_RANGES
    )
    singles = [
        rl.EvaderEnv(base.with_values({"pursuers[1].speed": float(v)}), randomize=POSITION_RANGES)
        for v in speeds
    ]
    actions = np.random.default_rng(0).uniform(-6.0, 6.0, size=(steps, n, 1))
    vobs, _ = vec.reset(seed=seed)
    sobs = [env.reset(seed=seed + i)[0] for i, env in enumerate(singles)]
    assert np.array_equal(vobs, np.stack(sobs))
    pending = np.zeros(n, dtype=bool)
    ends = 0
    for k in range(steps):
        vobs, vrew, vterm, vtrunc, _ = vec.step(actions[k])
        for i, env in enumerate(singles):
            if pending[i]:  # next-step autoreset
                obs, r, term, trunc = env.reset()[0], 0.0, False, False
            else:
                obs, r, term, trunc, _ = env.step(actions[k, i])
            assert np.array_equal(vobs[i], obs), (k, i)
            assert (vrew[i], vterm[i], vtrunc[i]) == (r, term, trunc), (k, i)
            pending[i] = term or trunc
            ends += int(pending[i])
    assert ends >= n  # every sub-env went through at least one autoreset


# ---- bad input ----------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"scenario": "paper-v9"}, "not a preset"),
        ({"randomize": {"evader.variant": (0, 1)}}, "randomize['evader.variant']"),
        ({"randomize": {"pursuer.x": (3.0, 1.0)}}, "low <= high"),
        ({"randomize": {"pursuer.x": 3.0}}, "expected (low, high)"),
        ({"randomize": {"pursuer.q": (0, 1)}}, "pursuer.q"),
        ({"randomize": {"pursuer.speed": (-1.0, 1.0)}}, "pursuers[0].speed"),
        ({"goal_reward": float("nan")}, "goal_reward"),
    ],
)
def test_bad_config_names_the_field(kwargs: dict[str, object], message: str) -> None:
    with pytest.raises(aacas.ConfigError, match=None) as exc:
        rl.EvaderEnv(**kwargs)  # type: ignore[arg-type]
    assert message in str(exc.value)


def test_scenario_from_a_toml_file(tmp_path: object) -> None:
    from pathlib import Path

    path = Path(str(tmp_path)) / "s.toml"
    path.write_text('preset = "paper-v2"\n[pursuer]\nx = 8.0\ny = 4.0\n')
    env = rl.EvaderEnv(path)
    assert env.scenario.pursuer.x == 8.0 and env.scenario.evader.u_max == 2.0
    episode = Path(__file__).parents[1] / "configs" / "episode.toml"
    assert rl.load_scenario(episode).evader.variant == "both"


def test_the_documented_example_runs(
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    import importlib
    import os

    monkeypatch.syspath_prepend(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    rl_random_policy = importlib.import_module("examples.rl_random_policy")
    rl_random_policy.main()
    import re

    lines = capsys.readouterr().out.splitlines()
    assert re.fullmatch(r"episode: (collision|goal|timeout) after \d+ steps \(.*", lines[-2])
    counts = re.fullmatch(
        r"256 random-policy episodes: (\d+) collisions, (\d+) goals, (\d+) time-outs", lines[-1]
    )
    assert counts is not None and sum(int(c) for c in counts.groups()) == 256


def test_stepper_clips_outside_commands_and_checks_resets() -> None:
    setup = aacas.build_setup(aacas.preset("paper-v2"), n=3)  # evader u_max = 2 rad/s
    st = Stepper(setup)
    r = st.step(evader=np.array([100.0, -100.0, 0.5]), pursuers=[np.full(3, -7.0)])
    assert r.evader_u.tolist() == [2.0, -2.0, 0.5]
    assert r.pursuer_u[0].tolist() == [-7.0] * 3  # the pursuer is unbounded
    np.testing.assert_allclose(st.evader.heading, [0.02, -0.02, 0.005], atol=1e-15)
    st.reset([1])
    assert st.steps.tolist() == [1, 0, 1] and st.evader.heading[1] == 0.0
    other = aacas.build_setup(aacas.preset("paper-v1").with_values({"pursuer.kind": "pn"}))
    with pytest.raises(ValueError, match="another game"):
        st.reset([0], other)
    with pytest.raises(ValueError, match="2 episodes for 1 rows"):
        st.reset([0], setup.take(np.arange(2)))
