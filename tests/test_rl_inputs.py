"""The RL environments' inputs (actions, seeds, agents, order of calls) and their frames."""

from __future__ import annotations

import os
import subprocess
import sys
import warnings
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest

import aacas

gym = pytest.importorskip("gymnasium")
pytest.importorskip("pettingzoo")

from gymnasium.utils.env_checker import check_env  # noqa: E402

import aacas.rl as rl  # noqa: E402

POSITION_RANGES = {"pursuer.x": (0.0, 20.0), "pursuer.y": (-10.0, 10.0)}


def _crowded() -> aacas.Scenario:
    """Two pursuers, a scripted obstacle and wind (as ``tests/test_rl.py``'s)."""
    return aacas.Scenario.from_dict(
        {
            "wind_x": 0.5,
            "pursuers": [
                {"kind": "lead_point", "x": 12.0, "y": 5.0},
                {"kind": "pure_pursuit", "x": 15.0, "y": -6.0, "speed": 3.0, "u_max": 1.5},
            ],
            "obstacles": [{"coeffs_x": [30.0, -2.0, 0.0], "coeffs_y": [1.0, 0.0, 0.05]}],
        },
        base=aacas.preset("paper-v1"),
    )


def _no_pursuer() -> aacas.Scenario:
    return aacas.preset("paper-v1").with_values({"pursuers[0].enabled": False})


# ---- actions -----------------------------------------------------------------------------
BAD_ACTIONS: list[tuple[str, Any, str]] = [
    ("nan", np.array([np.nan]), "= [nan]: not a finite turn rate (rad/s)"),
    ("inf", np.array([np.inf]), "= [inf]: not a finite turn rate"),
    ("-inf", [-np.inf], "not a finite turn rate"),
    ("two values", np.zeros(2), "shape (2,), expected (1,)"),
    ("a scalar", 0.5, "= 0.5: shape (), expected (1,)"),
    ("a column", np.zeros((1, 1)), "shape (1, 1), expected (1,)"),
    ("a string", "left", "= 'left': not numbers"),
    ("strings", ["0.5"], "not numbers"),
    ("None", None, "= None: not numbers"),
    ("complex", np.array([1j]), "not numbers"),
    ("ragged", [[0.0], [0.0, 1.0]], "not an array of numbers"),
]


@pytest.mark.parametrize(
    ("case", "action", "message"), BAD_ACTIONS, ids=[c[0] for c in BAD_ACTIONS]
)
def test_single_env_refuses_a_bad_action(case: str, action: Any, message: str) -> None:
    env = rl.EvaderEnv()
    env.reset(seed=0)
    with pytest.raises(rl.ActionError) as exc:
        env.step(action)
    text = str(exc.value)
    assert text.startswith("EvaderEnv.step: the action of agent 'evader'"), text
    assert message in text and "\n" not in text, text
    assert isinstance(exc.value, ValueError) and isinstance(exc.value, aacas.AacasError)
    # Nothing moved: the next good step is the episode's first.
    _, _, _, _, info = env.step(np.zeros(1))
    assert info["steps"] == 1


def test_gym_make_reports_the_same_error() -> None:
    env = gym.make(rl.EVADER_ID)
    env.reset(seed=0)
    with pytest.raises(rl.ActionError, match=r"'evader' = \[nan\]: not a finite"):
        env.step(np.array([np.nan]))


def test_finite_actions_outside_the_box_are_still_clipped() -> None:
    env = rl.EvaderEnv("paper-v2")  # u_max 2 rad/s
    env.reset(seed=0)
    env.step(np.array([1e9]))
    assert env.game.stepper.evader.heading[0] == pytest.approx(2.0 * 0.01)


@pytest.mark.parametrize(
    ("actions", "message"),
    [
        (
            np.array([[0.0], [np.nan], [0.0], [np.inf]]),
            "in 2 of 4 sub-environments: 1 (nan), 3 (inf)",
        ),
        (
            np.zeros((3, 1)),
            "shape (3, 1), expected (4, 1) (one turn rate in rad/s per sub-environment)",
        ),
        (np.zeros(4), "shape (4,), expected (4, 1)"),
        ("x", "= 'x': not numbers (turn rates in rad/s, shape (4, 1))"),
    ],
)
def test_vector_env_refuses_bad_actions(actions: Any, message: str) -> None:
    vec = rl.EvaderVectorEnv(4)
    vec.reset(seed=0)
    with pytest.raises(rl.ActionError) as exc:
        vec.step(actions)
    text = str(exc.value)
    assert text.startswith("EvaderVectorEnv.step: the actions of agent 'evader'"), text
    assert message in text and "\n" not in text, text
    assert (vec.step(np.zeros((4, 1)))[4]["steps"] == 1).all()


def test_vector_env_names_at_most_five_bad_sub_environments() -> None:
    vec = rl.EvaderVectorEnv(12)
    vec.reset(seed=0)
    with pytest.raises(
        rl.ActionError, match=r"in 12 of 12 sub-environments: 0 \(nan\), .*, 4 \(nan\), \.\.\.$"
    ):
        vec.step(np.full((12, 1), np.nan))


@pytest.mark.parametrize(
    ("actions", "message"),
    [
        ({"evader": np.array([np.nan])}, "the action of agent 'evader' = [nan]: not a finite"),
        (
            {"pursuer_1": np.array([np.inf])},
            "the action of agent 'pursuer_1' = [inf]: not a finite",
        ),
        ({"pursuer_0": np.zeros(3)}, "agent 'pursuer_0' = [0., 0., 0.]: shape (3,), expected (1,)"),
        ({"pursuer_0": "hard left"}, "agent 'pursuer_0' = 'hard left': not numbers"),
        (
            {"evader": np.zeros(1), "pursuer_9": np.zeros(1)},
            "an action for agent 'pursuer_9', not an agent of this game; "
            "the agents are 'evader', 'pursuer_0', 'pursuer_1'",
        ),
        ([np.zeros(1)], "actions = list: expected a dict from agent name to its action"),
    ],
)
def test_parallel_env_refuses_bad_actions(actions: Any, message: str) -> None:
    env = rl.PursuitParallelEnv(_crowded())
    env.reset(seed=0)
    with pytest.raises(rl.ActionError) as exc:
        env.step(actions)
    text = str(exc.value)
    assert text.startswith("PursuitParallelEnv.step: "), text
    assert message in text, text
    assert env.step({})[4]["evader"]["steps"] == 1


def test_parallel_env_spaces_of_an_unknown_agent_list_the_agents() -> None:
    env = rl.PursuitParallelEnv()
    for method in (env.observation_space, env.action_space):
        with pytest.raises(aacas.ConfigError, match=r"agent = 'ghost': .* 'evader', 'pursuer_0'$"):
            method("ghost")


# ---- order of calls ----------------------------------------------------------------------
def _play_out(env: rl.EvaderEnv) -> dict[str, Any]:
    term = trunc = False
    info: dict[str, Any] = {}
    while not (term or trunc):
        _, _, term, trunc, info = env.step(np.zeros(1))
    return info


def test_single_env_refuses_a_step_after_the_end() -> None:
    env = rl.EvaderEnv(_no_pursuer())
    env.reset(seed=0)
    assert _play_out(env)["steps"] == 476
    with pytest.raises(gym.error.ResetNeeded, match=r"ended at the goal \(step 476\); call reset"):
        env.step(np.zeros(1))
    env.reset()
    assert env.step(np.zeros(1))[4]["steps"] == 1
    # Truncated too (the time limit, circling at the bound).
    env.reset(seed=0)
    term = trunc = False
    while not (term or trunc):
        _, _, term, trunc, _ = env.step(np.full(1, 6.0))
    with pytest.raises(gym.error.ResetNeeded, match="ended at the time limit"):
        env.step(np.zeros(1))


def test_step_before_reset_names_the_env() -> None:
    with pytest.raises(gym.error.ResetNeeded, match=r"^EvaderEnv.step: call reset\(\) before"):
        rl.EvaderEnv().step(np.zeros(1))
    with pytest.raises(RuntimeError, match=r"^PursuitParallelEnv.step: call reset\(\) before"):
        rl.PursuitParallelEnv().step({})


def test_parallel_env_refuses_a_step_after_the_end() -> None:
    env = rl.PursuitParallelEnv()
    env.reset(seed=0)
    while env.agents:
        env.step({})
    with pytest.raises(RuntimeError, match="has ended for every agent; call reset"):
        env.step({})


# ---- seeds -------------------------------------------------------------------------------
def _start(env: Any, seed: Any) -> np.ndarray:
    obs = env.reset(seed=seed)[0]
    return obs["evader"] if isinstance(obs, dict) else obs


@pytest.mark.parametrize(
    "make", [rl.EvaderEnv, rl.PursuitParallelEnv, lambda **k: rl.EvaderVectorEnv(1, **k)]
)
def test_a_seed_of_any_size_is_taken_as_gymnasium_takes_it(make: Any) -> None:
    env = make(randomize=POSITION_RANGES)
    big = _start(env, 2**70)
    assert np.array_equal(big, _start(env, 2**70))  # deterministic
    assert not np.array_equal(big, _start(env, 2**70 + 1))
    assert not np.array_equal(big, _start(env, 2**70 % 2**64))  # not wrapped to 64 bits
    assert not np.array_equal(_start(env, 2**64 + 5), _start(env, 5))
    assert np.array_equal(_start(env, np.int64(5)), _start(env, 5))
    top = _start(env, 2**64 - 1)  # the largest 64-bit seed is itself
    assert np.array_equal(top, _start(make(randomize=POSITION_RANGES), 2**64 - 1))


@pytest.mark.parametrize(
    ("seed", "message"),
    [
        (-1, "seed = -1: must be >= 0"),
        (1.5, "seed = 1.5: expected a whole number >= 0"),
        ("7", "seed = '7': expected a whole number >= 0"),
        (True, "seed = True: expected a whole number >= 0"),
    ],
)
@pytest.mark.parametrize(
    "make", [rl.EvaderEnv, rl.PursuitParallelEnv, lambda: rl.EvaderVectorEnv(2)]
)
def test_a_bad_seed_is_one_config_error(make: Any, seed: Any, message: str) -> None:
    env = make()
    with pytest.raises(aacas.ConfigError) as exc:
        env.reset(seed=seed)
    assert str(exc.value).endswith(f".reset: {message}"), str(exc.value)


@pytest.mark.parametrize(
    ("seed", "message"),
    [
        ([3, -1, 4], "seed[1] = -1: must be >= 0"),
        (np.array([3, 4, -2]), "seed[2] = -2: must be >= 0"),
        ([1.0, 2.0, 3.0], "seed[0] = 1.0: expected a whole number >= 0"),
        ([1, 2], "seed: 2 seeds for 3 environments"),
        (np.zeros((3, 1), dtype=int), "seed: shape (3, 1), expected (3,)"),
    ],
)
def test_vector_env_refuses_bad_seed_lists(seed: Any, message: str) -> None:
    with pytest.raises(aacas.ConfigError) as exc:
        rl.EvaderVectorEnv(3).reset(seed=seed)
    assert str(exc.value) == f"EvaderVectorEnv.reset: {message}"


def test_vector_env_seeds_of_any_size_match_single_envs() -> None:
    n = 3
    vec = rl.EvaderVectorEnv(n, randomize=POSITION_RANGES)
    single = rl.EvaderEnv(randomize=POSITION_RANGES)
    for base in (2**64 - 2, 2**70):  # seed + i crosses 2 ** 64, or lies beyond it
        obs = vec.reset(seed=base)[0]
        assert all(np.array_equal(obs[i], single.reset(seed=base + i)[0]) for i in range(n))
        listed = vec.reset(seed=[base + i for i in range(n)])[0]
        assert np.array_equal(listed, obs)


# ---- rendering ---------------------------------------------------------------------------
BLUE = (31, 119, 180)  # tab:blue, the evader
RED = (214, 39, 40)  # tab:red, the first pursuer
GOLD = (255, 215, 0)  # the goal


def _pixels(frame: np.ndarray, colour: tuple[int, int, int]) -> np.ndarray:
    """(row, column) of the pixels of exactly ``colour``."""
    return np.argwhere((frame == np.array(colour, dtype=np.uint8)).all(axis=2))


def _check_frame(frame: Any) -> np.ndarray:
    assert isinstance(frame, np.ndarray)
    assert frame.shape == (480, 480, 3) and frame.dtype == np.uint8
    assert len(np.unique(frame.reshape(-1, 3), axis=0)) > 20  # not blank
    for colour in (BLUE, RED, GOLD):
        assert len(_pixels(frame, colour)) > 10, colour
    return frame


def test_render_modes_are_declared(monkeypatch: pytest.MonkeyPatch) -> None:
    from aacas.rl.render import display_problem

    human = ["human"] if display_problem() is None else []
    for cls in (rl.EvaderEnv, rl.PursuitParallelEnv):
        assert cls.metadata["render_modes"] == ["rgb_array", *human]
    assert rl.EvaderVectorEnv.metadata["render_modes"] == ["rgb_array"]
    assert rl.EvaderEnv().metadata["render_fps"] == pytest.approx(100.0)  # 1 / dt
    monkeypatch.delenv("DISPLAY", raising=False)
    for cls in (rl.EvaderEnv, rl.PursuitParallelEnv):
        with pytest.raises(
            aacas.ConfigError,
            match=rf"{cls.__name__}: render_mode = 'human' needs a window, and here there is "
            r"no display \(DISPLAY is not set\); use render_mode = 'rgb_array'",
        ):
            cls(render_mode="human")
    with pytest.raises(aacas.ConfigError, match=r"EvaderVectorEnv: render_mode = 'human': exp"):
        rl.EvaderVectorEnv(2, render_mode="human")
    with pytest.raises(aacas.ConfigError, match="PursuitParallelEnv: render_mode = 'ansi'"):
        rl.PursuitParallelEnv(render_mode="ansi")


@pytest.fixture(scope="module")
def display() -> Iterator[str]:
    """An X display: a virtual one (Xvfb) of its own, where Xvfb is installed."""
    import shutil

    if shutil.which("Xvfb") is None:
        pytest.skip("no Xvfb to make a display (apt install xvfb); .ci/run installs it")
    proc = subprocess.Popen(
        ["Xvfb", "-displayfd", "1", "-screen", "0", "800x600x24", "-nolisten", "tcp"],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
    )
    try:
        assert proc.stdout is not None
        number = proc.stdout.readline().strip()
        assert number.isdigit(), "Xvfb did not start"
        yield f":{number}"
    finally:
        proc.terminate()
        proc.wait(10)


_HUMAN = """
import time, numpy as np, aacas, aacas.rl as rl
from aacas.rl.render import Renderer
from pettingzoo.test import render_test
from pettingzoo.utils.conversions import parallel_to_aec
from gymnasium.utils.env_checker import check_env

assert rl.EvaderEnv.metadata["render_modes"] == ["rgb_array", "human"]
env = rl.EvaderEnv(aacas.preset("paper-v1", pursuer__x=10.0, pursuer__y=8.0), render_mode="human")
env.reset(seed=0)
w = env._window
assert w.is_open and w.shown == 1
frame = Renderer(env.game).frame(0)
rng = np.random.default_rng(0)
for x, y in rng.integers(0, 480, size=(200, 2)):
    assert w.pixel(int(x), int(y)) == tuple(int(c) for c in frame[y, x]), (x, y)
t = time.monotonic()
for _ in range(10):
    env.step(np.zeros(1))
took = time.monotonic() - t
assert w.shown == 11 and took >= 0.09, took  # one frame a step, 100 a second at most
assert env.render() is None and w.shown == 12
env.close()
assert not w.is_open
check_env(rl.EvaderEnv(render_mode="human"))
render_test(lambda render_mode=None: parallel_to_aec(rl.parallel_env(render_mode=render_mode)))
print("ok")
"""


def test_human_mode_shows_every_step_in_a_window(display: str) -> None:
    env = {**os.environ, "DISPLAY": display}
    out = subprocess.run(
        [sys.executable, "-c", _HUMAN], capture_output=True, text=True, env=env, timeout=300
    )
    assert out.returncode == 0 and out.stdout.split()[-1:] == ["ok"], out.stderr[-3000:]


def test_rgb_array_frame_shows_the_state_with_y_up() -> None:
    # Evader at the origin, goal at (20, 0) to its right, the pursuer above it at (10, 8).
    scenario = aacas.preset("paper-v1", pursuer__x=10.0, pursuer__y=8.0)
    env = gym.make(rl.EVADER_ID, scenario=scenario, render_mode="rgb_array")
    env.reset(seed=0)
    frame = _check_frame(env.render())
    blue = _pixels(frame, BLUE).mean(axis=0)
    red = _pixels(frame, RED).mean(axis=0)
    gold = _pixels(frame, GOLD).mean(axis=0)
    assert gold[1] > red[1] > blue[1]  # x to the right
    assert red[0] < blue[0] - 50  # y up: the pursuer (y = 8 m) is higher in the image
    assert abs(gold[0] - blue[0]) < 5  # the goal at the evader's y
    obs = env.unwrapped.game.observe([0])[0].copy()
    again = env.render()
    assert np.array_equal(frame, again)  # rendering changes nothing
    assert np.array_equal(obs, env.unwrapped.game.observe([0])[0])
    for _ in range(50):
        env.step(np.zeros(1))
    moved = env.render()
    assert not np.array_equal(moved, frame)
    assert _pixels(moved, BLUE).mean(axis=0)[1] > blue[1]  # the evader flew right
    env.close()


def test_check_env_with_rgb_array() -> None:
    env = gym.make(rl.EVADER_ID, scenario=_crowded(), render_mode="rgb_array").unwrapped
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env)
    messages = [str(w.message) for w in caught]
    assert all("normalized" in m for m in messages), messages


def test_rgb_array_list_through_gymnasium() -> None:
    env = gym.make(rl.EVADER_ID, render_mode="rgb_array_list")  # gymnasium's RenderCollection
    env.reset(seed=0)
    env.step(np.zeros(1))
    frames = env.render()
    assert len(frames) == 2 and all(f.shape == (480, 480, 3) for f in frames)


def test_render_without_a_mode_or_before_reset() -> None:
    env = rl.EvaderEnv()
    env.reset(seed=0)
    with pytest.warns(UserWarning, match='render_mode="rgb_array"'):
        assert env.render() is None
    with pytest.raises(gym.error.ResetNeeded, match="render: call reset"):
        rl.EvaderEnv(render_mode="rgb_array").render()
    with pytest.raises(RuntimeError, match="render: call reset"):
        rl.PursuitParallelEnv(render_mode="rgb_array").render()


def test_vector_env_renders_each_sub_environment() -> None:
    vec = gym.make_vec(rl.EVADER_ID, num_envs=3, randomize=POSITION_RANGES, render_mode="rgb_array")
    assert vec.render_mode == "rgb_array"
    vec.reset(seed=0)
    frames = vec.render()
    assert isinstance(frames, tuple) and len(frames) == 3
    for f in frames:
        _check_frame(f)
    assert not np.array_equal(frames[0], frames[1])  # other pursuer starts
    vec.close()


def test_parallel_env_with_rgb_array() -> None:
    from pettingzoo.test import parallel_api_test

    env = rl.parallel_env(_crowded(), randomize=POSITION_RANGES, render_mode="rgb_array")
    parallel_api_test(env, num_cycles=300)
    env.reset(seed=0)
    frame = _check_frame(env.render())
    assert len(_pixels(frame, (148, 103, 189))) > 10  # the second pursuer, C4 (tab:purple)
    env.close()


def test_parallel_env_takes_the_scenario_positionally() -> None:
    env = rl.parallel_env("paper-v2")
    assert env.action_space("evader").high[0] == 2.0  # paper-v2's evader u_max
    assert rl.parallel_env(scenario="paper-v2").action_space("evader").high[0] == 2.0
    assert rl.parallel_env().possible_agents == ["evader", "pursuer_0"]


def test_render_marks_follow_the_trajectory_figures() -> None:
    from matplotlib.colors import to_hex

    from aacas.plots import trajectories
    from aacas.rl import render

    setup = aacas.build_setup(_crowded())
    _, traj = aacas.record(setup)
    fig = trajectories(traj, goal=(20.0, 0.0), collision_radius=2.0)
    lines = {line.get_label(): line for line in fig.axes[0].get_lines()}
    assert to_hex(lines["evader"].get_color()) == to_hex(render.EVADER_COLOUR)
    assert to_hex(lines["pursuer 0"].get_color()) == to_hex(render.pursuer_colour(0))
    assert to_hex(lines["pursuer 1"].get_color()) == to_hex(render.pursuer_colour(1))
    assert render.pursuer_colour(0) != render.pursuer_colour(1)  # one colour per pursuer
    assert to_hex(lines["obstacle"].get_color()) == to_hex(render.OBSTACLE_COLOUR)
    goal = lines["goal"]
    assert goal.get_marker() == render.GOAL_STYLE["marker"]
    assert to_hex(goal.get_color()) == to_hex(render.GOAL_STYLE["color"])
    circle = fig.axes[0].patches[0]
    assert to_hex(circle.get_edgecolor()) == to_hex(render.COLLISION_COLOUR)
    colours = {render.pursuer_colour(j) for j in range(1, 8)}
    assert len(colours) == 7 and not colours & {"C0", "C3", "C7"}  # never blue, red or grey


def test_rendering_loads_matplotlib_only_when_drawing_and_leaves_the_backend() -> None:
    code = (
        "import sys, numpy as np, aacas.rl as rl\n"
        "env = rl.EvaderEnv(render_mode='rgb_array'); env.reset(seed=0); env.step(np.zeros(1))\n"
        "print('matplotlib' in sys.modules)\n"
        "import matplotlib; matplotlib.use('svg')\n"
        "env.render()\n"
        "print(matplotlib.get_backend(), 'matplotlib.pyplot' in sys.modules)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "svg", "False"]
