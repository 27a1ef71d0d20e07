"""Both batched engines agree outcome for outcome with the scalar reference."""

from __future__ import annotations

import math
import zlib

import numpy as np
import pytest

import aacas
from conftest import hard_scenario
from reference import RefScenario, run_episode

OUTCOME = {0: "collision", 1: "goal", 2: "timeout"}


def _random_cases(rng: np.random.Generator, n: int) -> list[dict[str, float]]:
    cases = []
    for _ in range(n):
        cases.append(
            {
                "evader.heading": float(rng.uniform(-math.pi, math.pi)),
                "evader.speed": float(rng.uniform(1, 11)),
                "evader.goal_x": float(rng.uniform(5, 40)),
                "evader.goal_y": float(rng.uniform(-10, 10)),
                "pursuer.x": float(rng.uniform(-5, 30)),
                "pursuer.y": float(rng.uniform(-15, 15)),
                "pursuer.speed": float(rng.uniform(1, 11)),
                "pursuer.lead": float(rng.uniform(0, 1)),
            }
        )
    return cases


def _check(base: aacas.Scenario, cases: list[dict[str, float]], engine: str = "auto") -> None:
    overrides = {k: np.array([c[k] for c in cases]) for k in cases[0]}
    out = aacas.simulate(aacas.build_setup(base, overrides), engine=engine)
    mismatches = []
    for i, case in enumerate(cases):
        ref = run_episode(RefScenario.from_config(base.with_values(case)))
        if OUTCOME[int(out.outcome[i])] != ref.outcome or int(out.steps[i]) != ref.steps:
            mismatches.append((case, OUTCOME[int(out.outcome[i])], ref.outcome))
            continue
        assert abs(out.evader.x[i] - ref.evader[0]) < 1e-8
        assert abs(out.evader.y[i] - ref.evader[1]) < 1e-8
        if base.collision_check == "endpoint":
            assert abs(out.min_separation[i] - ref.min_separation) < 1e-8
    assert not mismatches, mismatches[:3]


@pytest.mark.parametrize("engine", ["numpy", "numba"])
@pytest.mark.parametrize(
    ("preset", "variant"),
    [("paper-v1", v) for v in aacas.scenario.models.VARIANTS] + [("paper-v2", "both")],
)
def test_random_episodes_agree_with_reference(preset: str, variant: str, engine: str) -> None:
    rng = np.random.default_rng(zlib.crc32(f"{preset}/{variant}".encode()))
    _check(aacas.preset(preset, evader__variant=variant), _random_cases(rng, 60), engine)


@pytest.mark.parametrize("engine", ["numpy", "numba"])
def test_bounded_pursuer_swept_check_and_no_refresh_agree(engine: str) -> None:
    rng = np.random.default_rng(7)
    _check(hard_scenario(), _random_cases(rng, 40), engine)


def test_scripted_obstacles_agree() -> None:
    rng = np.random.default_rng(11)
    base = aacas.Scenario.from_dict(
        {
            "evader": {"variant": "both"},
            "obstacles": [
                {"path": [[10.0, 3.0], [-0.5, -0.4]]},
                {"path": [[6.0, -8.0], [0.0, 1.5], [0.05, -0.02]]},
                {"path": [[15.0, 0.5]]},
            ],
        },
        base=aacas.preset("paper-v1"),
    )
    _check(base, _random_cases(rng, 30))
    _check(base.with_values({"pursuer.enabled": False}), _random_cases(rng, 30))
