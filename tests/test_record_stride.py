"""Recording at a stride: bounded memory, and stride 1 is every step as before."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from typer.testing import CliRunner

import aacas
from aacas import engines
from aacas.cli import app
from aacas.core.schema import Outcomes
from aacas.scenario.presets import preset
from aacas.scenario.setup import GameSetup

runner = CliRunner()


def _setup() -> GameSetup:
    return aacas.build_setup(preset("paper-v1"), {"pursuer.x": np.array([5.0, 12.0, 30.0])})


def _every_step(setup: GameSetup) -> tuple[Outcomes, list[Any]]:
    """Every step, without the stride machinery: the numpy rollout's frames, stacked."""
    from aacas.engines.numpy import rollout

    frames: list[Any] = []
    out = rollout(setup, setup.n, None, frames=frames)
    return out, frames


def test_stride_one_keeps_every_step() -> None:
    setup = _setup()
    out, frames = _every_step(setup)
    rec, traj = aacas.record(setup, stride=1)
    assert np.array_equal(rec.outcome, out.outcome) and np.array_equal(rec.steps, out.steps)
    assert len(traj.t) == len(frames) == int(out.steps.max()) + 1
    assert traj.steps is not None and traj.stride == 1
    assert np.array_equal(traj.steps, np.arange(len(frames)))
    # Frame k holds the states after k steps (NaN once an episode has ended).
    for k in (0, 1, 40, len(frames) - 1):
        live = k <= out.steps
        assert np.array_equal(traj.evader.x[k][live], frames[k][0][0][live])
        assert np.array_equal(traj.pursuers[0].y[k][live], frames[k][1][0][1][live])
        assert np.isnan(traj.evader.x[k][~live]).all()
    np.testing.assert_allclose(np.diff(traj.t), setup.dt, rtol=1e-9)


@pytest.mark.parametrize("stride", [2, 7, 50, 10_000])
def test_a_stride_keeps_every_nth_step_and_the_last(stride: int) -> None:
    setup = _setup()
    full_out, full = aacas.record(setup, stride=1)
    out, traj = aacas.record(setup, stride=stride)
    assert np.array_equal(out.outcome, full_out.outcome)
    last = int(out.steps.max())
    want = sorted({*range(0, last + 1, stride), last})
    assert traj.steps is not None
    assert traj.steps.tolist() == want and traj.stride == stride
    for a, b in (
        (full.evader.x, traj.evader.x),
        (full.evader.heading, traj.evader.heading),
        (full.pursuers[0].x, traj.pursuers[0].x),
        (full.obstacles_x, traj.obstacles_x),
    ):
        assert np.array_equal(a[traj.steps], b, equal_nan=True)
    assert np.array_equal(full.t[traj.steps], traj.t)


def test_the_default_stride_bounds_the_frames(monkeypatch: pytest.MonkeyPatch) -> None:
    sc = preset("paper-v1").with_values(
        {"t_max": 20.0, "evader.goal_x": 5000.0, "pursuers[0].enabled": False}
    )
    setup = aacas.build_setup(sc)
    assert engines.record_stride(setup) == 1  # 2,000 steps: every step
    monkeypatch.setattr(engines, "RECORD_FRAMES", 150)
    out, traj = aacas.record(setup)  # a time-out after 2,000 steps
    assert int(out.steps[0]) == 2000
    assert traj.stride == 14 and len(traj.t) == 144  # ceil(2001 / 150); 0..1988 and 2000
    assert len(traj.t) <= 150
    for a in (traj.evader.x, traj.evader.y, traj.evader.heading, traj.t[:, None]):
        assert a.shape == (144, 1)
    assert float(traj.t[-1]) == pytest.approx(20.0)


def test_a_bad_stride_is_a_config_error() -> None:
    for bad in (0, -1, 1.5, True, "2"):
        with pytest.raises(aacas.ConfigError, match="stride"):
            aacas.record(_setup(), stride=bad)  # type: ignore[arg-type]


def test_simulate_writes_one_row_per_kept_step(tmp_path: Path) -> None:
    args = ["simulate", "--set", "t_max=5", "--set", "pursuers[0].enabled=false"]
    args += ["--set", "evader.goal_x=5000"]
    r1 = runner.invoke(app, [*args, "--out", str(tmp_path / "a"), "--stride", "1"])
    r9 = runner.invoke(app, [*args, "--out", str(tmp_path / "b"), "--stride", "9"])
    assert r1.exit_code == 0 and r9.exit_code == 0, (r1.output, r9.output)
    every = np.loadtxt(tmp_path / "a" / "trajectory.csv", delimiter=",", skiprows=1)
    strided = np.loadtxt(tmp_path / "b" / "trajectory.csv", delimiter=",", skiprows=1)
    n = len(every)
    assert n == 502  # t = 0 and ceil(5 / 0.01) = 501 steps (5 / 0.01 > 500 in floating point)
    rows = sorted({*range(0, n, 9), n - 1})
    assert np.array_equal(every[rows], strided)
    bad = runner.invoke(app, [*args, "--out", str(tmp_path / "c"), "--stride", "0"])
    assert bad.exit_code == 2 and "--stride" in bad.output
