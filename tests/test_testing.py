"""``aacas.testing.check_component`` and components offered through entry points.

The checker must pass every built-in component and fail a component that breaks each
property it checks (so that its checks can fail).
"""

from __future__ import annotations

import sys
import textwrap
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from pydantic import Field

import aacas
from aacas.components.base import (
    DISTURBANCES,
    EVADERS,
    FILTERS,
    PURSUERS,
    SENSORS,
    component,
    kinds,
)
from aacas.testing import ComponentCheckError, check_component


@pytest.mark.parametrize(
    ("role", "kind"),
    [("evader", "aacas"), ("pursuer", "pure_pursuit"), ("filter", "velocity_obstacle"),
     ("filter", "collision_cone"), ("sensor", "noisy"), ("disturbance", "dryden")],
)  # fmt: skip
def test_built_in_components_pass(role: str, kind: str) -> None:
    registry = {"evader": EVADERS, "pursuer": PURSUERS, "filter": FILTERS, "sensor": SENSORS,
                "disturbance": DISTURBANCES}[role]  # fmt: skip
    component(role, kind)
    report = check_component(registry[kind], episodes=48)
    assert not report.problems
    assert report.engines == ["numpy", "numba"]
    assert len(report.passed) >= 9


class _Config(aacas.EvaderConfig):
    kind: str = Field("peeker", description="which component steers this agent")


class Peeker(aacas.Evader):
    """Steers by the batch's mean obstacle bearing: its result depends on its batch."""

    kind = "peeker"
    Config = _Config

    def command(self, view: Any, params: Any, memory: Any) -> tuple[np.ndarray, Any]:
        o = view.obstacles
        mean = np.full(len(o.ex), np.arctan2(o.ey.mean(), o.ex.mean()))
        return mean, memory


class Dice(aacas.Evader):
    """Steers by an unkeyed random draw: not deterministic."""

    kind = "dice"

    def command(self, view: Any, params: Any, memory: Any) -> tuple[np.ndarray, Any]:
        return np.random.default_rng().uniform(-3, 3, len(view.t)), memory


class Lazy(aacas.SafetyFilter):
    """A filter whose config fields have no descriptions and whose setup gives no bound."""

    kind = "lazy"

    class Config(aacas.FilterConfig):
        kind: str = "lazy"
        gain: float = 1.0

    def setup(self, config: Any, columns: Any, context: Any) -> Any:
        return {}, {}


def test_a_batch_dependent_evader_fails() -> None:
    with pytest.raises(ComponentCheckError, match="does not depend on its batch"):
        check_component(Peeker, episodes=32)
    assert "peeker" not in EVADERS  # the registry is restored


def test_a_nondeterministic_evader_fails() -> None:
    report = check_component(Dice, episodes=32, raise_on_failure=False)
    assert any("same batch twice" in p for p in report.problems)
    assert any("description" in p for p in report.problems) is False  # the base fields


def test_a_filter_without_a_bound_or_descriptions_fails() -> None:
    report = check_component(Lazy, raise_on_failure=False)
    assert any("description" in p and "gain" in p for p in report.problems)
    assert any("numpy engine" in p and "bound" in p for p in report.problems)
    assert report.engines == []


def test_a_component_is_found_through_its_entry_point(tmp_path: Path) -> None:
    pkg = tmp_path / "vo_plugin.py"
    pkg.write_text(
        textwrap.dedent(
            """
            from pydantic import Field
            import aacas
            from aacas.components.filters.velocity_obstacle import (
                VelocityObstacle,
                VelocityObstacleConfig,
            )

            class WideConfig(VelocityObstacleConfig):
                kind: str = Field("wide_vo", description="which filter")

            class WideVO(VelocityObstacle):
                '''The velocity-obstacle filter with 4 s more horizon.'''
                kind = "wide_vo"
                Config = WideConfig
            """
        )
    )
    dist = tmp_path / "vo_plugin-1.0.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: vo-plugin\nVersion: 1.0\n")
    (dist / "entry_points.txt").write_text(
        "[aacas.components]\nwide_vo = vo_plugin:WideVO\nbroken = vo_plugin_missing:Nope\n"
    )
    sys.path.insert(0, str(tmp_path))
    try:
        assert "wide_vo" not in kinds("filter")
        sc = aacas.Scenario.from_dict({"evader": {"filter": {"kind": "wide_vo"}}})
        assert type(component("filter", "wide_vo")).__name__ == "WideVO"
        assert sc.evader.filter is not None and sc.evader.filter.kind == "wide_vo"
        with pytest.raises(aacas.ConfigError, match=r"vo_plugin_missing:Nope.*cannot be loaded"):
            aacas.Scenario.from_dict({"evader": {"filter": {"kind": "broken"}}})
        with pytest.raises(aacas.ConfigError, match="not an aacas.Evader"):
            aacas.Scenario.from_dict({"evader": {"kind": "wide_vo"}})
    finally:
        sys.path.remove(str(tmp_path))
        FILTERS.pop("wide_vo", None)


def test_the_example_filter_passes_and_caps_the_turn_rate() -> None:
    from examples.rate_limit import RateLimit

    try:
        report = check_component(RateLimit, episodes=32)
        assert report.engines == ["numpy"] and not report.problems
        sc = aacas.Scenario.from_dict(
            {"t_max": 3.0, "evader": {"filter": {"kind": "rate_limit", "limit": 0.3}}}
        )
        _, traj = aacas.record(aacas.build_setup(sc), stride=1)
        turn = np.diff(np.unwrap(np.asarray(traj.evader.heading).ravel()))
        assert np.abs(turn).max() <= 0.3 * sc.dt + 1e-12
        assert np.abs(turn).max() > 0.29 * sc.dt  # the cap is reached (the test can fail)
    finally:
        FILTERS.pop("rate_limit", None)


def test_the_sensor_of_docs_sensing_runs_and_passes_its_checks() -> None:
    text = (Path(__file__).parents[1] / "docs" / "sensing.md").read_text()
    block = text.split("## Writing a sensor", 1)[1].split("```python", 1)[1].split("```", 1)[0]
    registry_before = dict(SENSORS)
    try:
        exec(compile(block, "docs/sensing.md", "exec"), {"__name__": "docs_sensing"})  # noqa: S102
        assert "offset" in SENSORS
    finally:
        SENSORS.clear()
        SENSORS.update(registry_before)


def test_the_disturbance_of_docs_sensing_runs_and_passes_its_checks() -> None:
    text = (Path(__file__).parents[1] / "docs" / "sensing.md").read_text()
    block = text.split("## Writing a disturbance", 1)[1].split("```python", 1)[1]
    block = block.split("```", 1)[0]
    registry_before = dict(DISTURBANCES)
    try:
        exec(compile(block, "docs/sensing.md", "exec"), {"__name__": "docs_sensing"})  # noqa: S102
        assert "push" in DISTURBANCES
    finally:
        DISTURBANCES.clear()
        DISTURBANCES.update(registry_before)
