"""The scripted disturbance (aacas.components.disturbances) on both engines; falsification."""

from __future__ import annotations

import math
import re
import tomllib
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from typer.testing import CliRunner

import aacas
from aacas.cli import app
from aacas.engines import simulate
from aacas.engines.compiled import _build
from aacas.outputs.episode import run_episode
from aacas.scenario.build import build_setup
from aacas.scenario.fields import field_spec
from aacas.scenario.models import Scenario
from aacas.scenario.presets import preset
from aacas.studies.falsify import DisturbanceProblem, FalsifyConfig, falsify, problem

ENGINES = ["numpy", "numba"]
runner = CliRunner()
DT = 0.01


def straight_pair(**fields: Any) -> dict[str, Any]:
    """A straight evader from the origin heading +x at 4 m/s; a scripted pursuer."""
    data: dict[str, Any] = {
        "t_max": 3.0,
        "evader": {"kind": "straight", "goal_x": 1e5},
        "pursuer": {
            "kind": "turn_sequence",
            "x": 30.0,
            "y": 30.0,
            "heading": 0.0,
            "rates": [0.3, -0.2],
            "segment": 1.5,
        },
    }
    return {**data, **fields}


def seq(dx: list[float], dy: list[float], **fields: Any) -> dict[str, Any]:
    return {"turbulence": {"kind": "sequence", "dx": dx, "dy": dy, **fields}}


# ---- the closed form and the wind -------------------------------------------------------------
@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.parametrize("agent", ["evader", "pursuers[0]"])
def test_a_constant_sequence_is_a_wind_on_that_agent_only(engine: str, agent: str) -> None:
    d = (0.7, -0.4)
    calm = simulate(build_setup(Scenario.from_dict(straight_pair()), n=1), engine=engine)
    windy = simulate(
        build_setup(Scenario.from_dict(straight_pair(wind_x=d[0], wind_y=d[1])), n=1),
        engine=engine,
    )
    sc = Scenario.from_dict(straight_pair(**seq([d[0]] * 3, [d[1]] * 3, agent=agent, bound=1.0)))
    out = simulate(build_setup(sc, n=1), engine=engine)
    assert out.steps[0] == calm.steps[0] == windy.steps[0] > 250
    moved, still = (
        (out.evader, out.pursuers[0]) if agent == "evader" else (out.pursuers[0], out.evader)
    )
    w_moved, w_still = (
        (windy.evader, windy.pursuers[0])
        if agent == "evader"
        else (windy.pursuers[0], windy.evader)
    )
    c_still = calm.pursuers[0] if agent == "evader" else calm.evader
    # The disturbed aircraft flies as in the wind; the other one as in calm air, bit for bit.
    np.testing.assert_allclose([moved.x[0], moved.y[0]], [w_moved.x[0], w_moved.y[0]], atol=1e-12)
    assert (still.x[0], still.y[0], still.heading[0]) == (
        c_still.x[0],
        c_still.y[0],
        c_still.heading[0],
    )
    assert (w_still.x[0], w_still.y[0]) != (c_still.x[0], c_still.y[0])  # the wind moved it
    if agent == "evader":  # a straight evader drifts by d t: x = (4 + dx) t, y = dy t
        t = out.steps[0] * DT
        np.testing.assert_allclose(
            [moved.x[0], moved.y[0]], [(4.0 + d[0]) * t, d[1] * t], atol=1e-9
        )


@pytest.mark.parametrize("engine", ENGINES)
def test_each_value_is_held_for_its_segment_and_the_last_after(engine: str) -> None:
    # Segments of 0.505 s put every switch between two steps, clear of rounding.
    dx, dy, seg = [1.0, -2.0, 0.5], [0.0, 1.5, -1.0], 0.505
    sc = Scenario.from_dict(straight_pair(**seq(dx, dy, segment=seg)))
    out = simulate(build_setup(sc, n=1), engine=engine)
    k = np.floor(np.arange(out.steps[0]) * DT / seg).astype(int)
    k = np.minimum(k, 2)
    ex = 4.0 * out.steps[0] * DT + DT * np.take(dx, k).sum()
    ey = DT * np.take(dy, k).sum()
    np.testing.assert_allclose([out.evader.x[0], out.evader.y[0]], [ex, ey], atol=1e-9)


# ---- both engines -----------------------------------------------------------------------------
def _random_starts(n: int, seed: int = 0) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    return {"pursuer.x": rng.uniform(-5.0, 25.0, n), "pursuer.y": rng.uniform(-15.0, 15.0, n)}


CASES = [
    seq([1.0, -1.5, 0.5, 2.0], [0.5, 1.0, -2.0, 0.0], segment=2.0),
    seq([0.0, 1.0, -1.0], [-1.5, 1.0, 0.5], segment=3.0, agent="pursuers[0]", bound=2.0),
    {  # two pursuers and an obstacle; the second pursuer disturbed, with a crosswind
        **seq([0.8, -0.8], [1.2, 0.0], segment=4.0, agent="pursuers[1]"),
        "wind_x": 0.5,
        "pursuers": [{}, {"kind": "pure_pursuit", "x": 20.0, "y": 8.0}],
        "obstacles": [{"coeffs_x": [15.0, -1.0, 0.01], "coeffs_y": [-3.0, 0.5, 0.0]}],
    },
]


@pytest.mark.parametrize("case", CASES)
def test_numpy_and_compiled_agree_with_a_disturbance(case: dict[str, Any]) -> None:
    sc = Scenario.from_dict(case, preset("paper-v1", evader__variant="both"))
    setup = build_setup(sc, _random_starts(200), n=200)
    a = simulate(setup, engine="numpy")
    b = simulate(setup, engine="numba")
    # No random numbers: the engines differ only by rounding (measured: 7e-14 m at most).
    assert (a.outcome == b.outcome).all() and (a.steps == b.steps).all()
    assert np.abs(a.min_separation - b.min_separation).max() < 1e-9
    calm = simulate(
        build_setup(preset("paper-v1", evader__variant="both"), _random_starts(200), n=200),
        engine="numba",
    )
    assert not np.array_equal(calm.min_separation, b.min_separation)


def test_per_episode_values_agree_on_both_engines_to_rounding() -> None:
    # The lists are fields of their own, set per episode; scripted agents, no feedback.
    n = 64
    rng = np.random.default_rng(1)
    over = {
        f"turbulence.{c}[{j}]": rng.uniform(-1.4, 1.4, n) for c in "dx dy".split() for j in range(3)
    }
    over["turbulence.segment"] = rng.uniform(0.3, 1.2, n)
    sc = Scenario.from_dict(straight_pair(**seq([0.0] * 3, [0.0] * 3, bound=2.0)))
    setup = build_setup(sc, over, n=n)
    a, b = (simulate(setup, engine=e) for e in ENGINES)
    for q in ("x", "y", "heading"):
        np.testing.assert_allclose(getattr(a.evader, q), getattr(b.evader, q), atol=1e-9)
    np.testing.assert_allclose(a.min_separation, b.min_separation, atol=1e-9)
    assert np.ptp(a.evader.y) > 0.5  # the episodes differ
    # A small working batch refills and compacts its rows: the same bits.
    c = simulate(setup, engine="numpy", chunk_size=8)
    np.testing.assert_array_equal(c.min_separation, a.min_separation)
    np.testing.assert_array_equal(c.evader.y, a.evader.y)
    spec = field_spec("turbulence.dx[2]", sc)
    assert spec.per_episode and spec.units == "m/s"
    assert not field_spec("turbulence.agent", sc).per_episode
    assert field_spec("turbulence.segment", sc).per_episode


def test_the_kernel_moves_only_the_disturbed_aircraft_with_it() -> None:
    sc = Scenario.from_dict(straight_pair(**seq([1.0, 0.0], [0.0, 1.0], agent="pursuers[0]")))
    src = _build(build_setup(sc, n=2))[0]
    assert src.count("move_gust(") == 1 and "D_ADV" not in src
    assert "sequence_gust as D_GUST" in src and src.count("D_GUST(") == 1


# ---- errors -----------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("table", "field"),
    [
        (
            {"dx": [1.0, 3.0], "dy": [0.0, 2.5], "bound": 3.5},
            r"turbulence\.dx\[1\], turbulence\.dy\[1\]",
        ),
        ({"dx": [1.0, 2.0], "dy": [0.0]}, r"turbulence\.dy"),
        ({"dx": [2e3], "dy": [0.0]}, r"turbulence\.dx\[0\]"),
        ({"agent": "wingman"}, r"turbulence\.agent"),
        ({"bound": -1.0}, r"turbulence\.bound"),
        ({"segment": 0.0}, r"turbulence\.segment"),
        ({"bogus": 1.0}, r"turbulence\.bogus"),
        ({"kind": "gale"}, r"turbulence\.kind"),
    ],
)
def test_bad_disturbance_fields_are_config_errors_naming_them(
    table: dict[str, Any], field: str
) -> None:
    with pytest.raises(aacas.ConfigError, match=field):
        Scenario.from_dict({"turbulence": {"kind": "sequence", **table}})


def test_batch_values_beyond_the_bound_and_missing_agents_are_errors() -> None:
    sc = Scenario.from_dict(straight_pair(**seq([0.0, 0.0], [0.0, 0.0], bound=1.0)))
    build_setup(sc, {"turbulence.dx[1]": np.array([0.6, -1.0])})  # on the circle is within
    with pytest.raises(aacas.ConfigError, match=r"turbulence\.dx\[1\].*episode 1.*bound"):
        build_setup(
            sc, {"turbulence.dx[1]": np.array([0.6, 1.2]), "turbulence.dy[1]": np.array([0.7, 0.0])}
        )
    with pytest.raises(aacas.ConfigError, match=r"turbulence\.dx\[0\].*bound = 0\.5"):
        build_setup(sc, {"turbulence.dx[0]": np.array([0.6]), "turbulence.bound": np.array([0.5])})
    far = Scenario.from_dict(straight_pair(**seq([1.0], [0.0], agent="pursuers[2]")))
    with pytest.raises(aacas.ConfigError, match=r"turbulence\.agent = 'pursuers\[2\]'"):
        build_setup(far)
    off = Scenario.from_dict(
        {**straight_pair(**seq([1.0], [0.0], agent="pursuers[0]")), "pursuer": {"enabled": False}},
        preset("paper-v1"),
    )
    assert build_setup(off).turbulence is None  # a disabled pursuer: no one is moved


def test_the_cli_reports_a_bad_disturbance_in_one_line(tmp_path: Path) -> None:
    toml = tmp_path / "bad.toml"
    toml.write_text('[turbulence]\nkind = "sequence"\ndx = [3.0]\ndy = [4.0]\nbound = 4.9\n')
    r = runner.invoke(app, ["simulate", str(toml), "--out", str(tmp_path / "o")])
    assert r.exit_code == 2, r.output
    assert "turbulence.dx[0], turbulence.dy[0]" in r.output and "Traceback" not in r.output
    assert len(r.output.strip().splitlines()) == 1


# ---- the relative-metamorphic property -------------------------------------------------------
@pytest.mark.parametrize(
    ("engine", "evader"),
    [
        ("numpy", {"kind": "examples.turn_away:TurnAway", "radius": 1e3}),
        ("numba", {"kind": "straight"}),
    ],
)
def test_moving_the_evader_by_d_is_moving_the_pursuer_by_minus_d(
    engine: str, evader: dict[str, Any]
) -> None:
    # turn_away heads straight away from the pursuer (relative positions only) and the
    # scripted pursuer reads nothing: only the relative motion matters, the same both ways.
    n = 40
    rng = np.random.default_rng(4)
    starts = {"pursuer.x": rng.uniform(6.0, 12.0, n), "pursuer.y": rng.uniform(-5.0, 5.0, n)}
    dx, dy = [1.5, -0.5, 2.0], [-0.7, 1.0, 0.3]
    out = []
    for agent, sign in (("evader", 1.0), ("pursuers[0]", -1.0)):
        sc = Scenario.from_dict(
            {
                "t_max": 2.0,
                "evader": {"goal_x": 1e5, **evader},
                "pursuer": {"kind": "turn_sequence", "rates": [1.0, -1.0], "segment": 0.5},
                **seq([sign * v for v in dx], [sign * v for v in dy], segment=0.7, agent=agent),
            }
        )
        out.append(simulate(build_setup(sc, starts, n=n), engine=engine))
    a, b = out
    assert (a.outcome == b.outcome).all() and (a.steps == b.steps).all()
    for q in ("x", "y"):
        rel = [getattr(o.pursuers[0], q) - getattr(o.evader, q) for o in out]
        np.testing.assert_allclose(rel[0], rel[1], atol=1e-9)
    np.testing.assert_allclose(a.min_separation, b.min_separation, atol=1e-9)
    assert np.median(np.abs(a.evader.x - b.evader.x)) > 0.5  # not the same tracks


# ---- falsification ----------------------------------------------------------------------------
def test_the_decode_keeps_every_pair_in_the_disc() -> None:
    bound = 1.7
    sc = Scenario.from_dict(straight_pair())
    prob = problem(sc, FalsifyConfig(disturbance={"segments": 3, "bound": bound}))
    assert isinstance(prob, DisturbanceProblem)
    assert prob.names == tuple(f"turbulence.{c}[{j}]" for j in range(3) for c in ("dx", "dy"))
    assert (prob.lo == -bound).all() and (prob.hi == bound).all()
    x = np.random.default_rng(0).uniform(-bound, bound, (2, 500, 6))
    xd = prob.decode(x)
    pairs, raw = xd.reshape(2, 500, 3, 2), x.reshape(2, 500, 3, 2)
    r = np.hypot(raw[..., 0], raw[..., 1])
    rd = np.hypot(pairs[..., 0], pairs[..., 1])
    assert (rd <= bound).all() and all(math.hypot(*p) <= bound for p in pairs.reshape(-1, 2))
    inside = r <= bound
    np.testing.assert_array_equal(pairs[inside], raw[inside])
    np.testing.assert_allclose(rd[~inside], bound, rtol=1e-14)
    cross = pairs[..., 0] * raw[..., 1] - pairs[..., 1] * raw[..., 0]  # same direction
    assert np.abs(cross).max() < 1e-12 and (pairs * raw).sum(axis=-1).min() >= 0.0


def _toy(miss: float) -> Scenario:
    """A straight evader and a pursuer flying alongside it ``miss`` m to its left."""
    return Scenario.from_dict(
        {
            "t_max": 3.0,
            "evader": {"kind": "straight", "goal_x": 1e5},
            "pursuer": {"kind": "turn_sequence", "x": 0.0, "y": miss, "heading": 0.0},
        }
    )


@pytest.mark.parametrize("method", ["ce", "cmaes"])
def test_the_search_finds_the_closed_form_worst_case(method: str) -> None:
    # The pair flies in formation; a disturbance of at most d on the evader closes the gap
    # by at most d T (T the steps times dt), straight at the pursuer: rho* = m - d T - R.
    miss, d, radius = 10.0, 1.0, 2.0
    sc = _toy(miss)
    push = simulate(build_setup(Scenario.from_dict(seq([0.0], [d]), sc)), engine="numpy")
    t = push.steps[0] * DT
    closed = miss - d * t - radius
    assert push.min_separation[0] - radius == pytest.approx(closed, abs=1e-9)
    config = FalsifyConfig(
        method=method, budget=1000, population=50, disturbance={"segments": 3, "bound": d}
    )
    res = falsify(sc, config, workers=1)
    assert not res.falsified
    assert closed - 1e-9 <= res.best_rho <= closed + 0.05
    pairs = np.array(list(res.decision.values())).reshape(3, 2)
    assert (np.hypot(pairs[:, 0], pairs[:, 1]) <= d).all()
    assert (pairs[:, 1] > 0.9 * d).all()  # towards the pursuer
    # With d T beyond m - R the search collides, and quickly.
    strong_config = FalsifyConfig(
        method=method, budget=1000, population=50, disturbance={"segments": 3, "bound": 3.0}
    )
    strong = falsify(sc, strong_config, workers=1)
    assert strong.falsified and strong.simulations <= 500


def test_the_disturbance_counterexample_replays_through_aacas_simulate(tmp_path: Path) -> None:
    # The disturbance on the pursuer, searched together with its turns.
    text = """
[evader]
variant = "both"
[pursuer]
x = 14.0
y = 7.0
[falsify]
budget = 100
population = 50
stop_at_first = false
turns = { segments = 3, u_max = 3.0 }
disturbance = { segments = 2, bound = 1.5, agent = "pursuers[0]" }
"""
    (tmp_path / "f.toml").write_text(text)
    out = tmp_path / "out"
    r = runner.invoke(app, ["falsify", str(tmp_path / "f.toml"), "--out", str(out)])
    assert r.exit_code == 0, r.output
    data = tomllib.loads((out / "counterexample.toml").read_text())
    replay = Scenario.from_dict(data, base=preset(data.pop("preset")))
    assert replay.turbulence is not None and replay.turbulence.kind == "sequence"
    assert replay.pursuer.kind == "turn_sequence" and replay.turbulence.agent == "pursuers[0]"
    cfg = FalsifyConfig(
        budget=100,
        population=50,
        stop_at_first=False,
        turns={"segments": 3, "u_max": 3.0},
        disturbance={"segments": 2, "bound": 1.5, "agent": "pursuers[0]"},
    )
    result = falsify(
        preset("paper-v1", evader__variant="both", pursuer__x=14.0, pursuer__y=7.0), cfg
    )
    assert list(result.decision)[:3] == [f"pursuers[0].rates[{j}]" for j in range(3)]
    assert replay == result.counterexample
    ep = run_episode(replay)
    assert abs(float(ep.outcomes.min_separation[0]) - 2.0 - result.best_rho) < 1e-9
    rho = float(re.search(r"best rho = (\S+) m", r.output).group(1))  # type: ignore[union-attr]
    assert abs(rho - result.best_rho) < 1e-5  # printed to 6 digits
    r = runner.invoke(
        app, ["simulate", str(out / "counterexample.toml"), "--out", str(tmp_path / "ep")]
    )
    assert r.exit_code == 0, r.output


@pytest.mark.parametrize(
    ("table", "scenario", "needle"),
    [
        ({"disturbance": {"segments": 2}}, {}, r"falsify\.disturbance\.bound"),
        (
            {"disturbance": {"segments": 2, "bound": 1.0, "agent": "wing"}},
            {},
            r"falsify\.disturbance\.agent",
        ),
        (
            {"disturbance": {"segments": 2, "bound": 1.0, "agent": "pursuers[3]"}},
            {},
            r"falsify\.disturbance\.agent",
        ),
        (
            {"disturbance": {"segments": 2, "bound": 1.0}},
            {"turbulence": {}},
            r"falsify\.disturbance: the scenario has a turbulence",
        ),
        (
            {"disturbance": {"segments": 2, "bound": 1.0, "duration": 99.0}},
            {},
            r"falsify\.disturbance\.duration",
        ),
        (
            {
                "turns": {"segments": 2},
                "bang_bang": {"switches": 1},
                "disturbance": {"segments": 2, "bound": 1.0},
            },
            {},
            r"exactly one",
        ),
    ],
)
def test_bad_disturbance_searches_name_the_field(
    table: dict[str, Any], scenario: dict[str, Any], needle: str
) -> None:
    with pytest.raises(aacas.ConfigError, match=needle):
        problem(Scenario.from_dict(scenario, preset("paper-v1")), FalsifyConfig(**table))
