"""A user's component by import path through the command line: stores, workers, Dask."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

import aacas

ROOT = Path(__file__).resolve().parents[1]

SWEEP = """
preset = "paper-v1"
name = "turn away, by import path"

[scenario.evader]
kind = "examples.turn_away:TurnAway"
radius = 5.0

[[axes]]
field = "pursuer.x"
linspace = [2, 18, 9]

[[axes]]
field = "pursuer.y"
linspace = [-8, 8, 8]
"""


def _aacas(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.run(
        [sys.executable, "-m", "aacas", *args],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )


@pytest.fixture(scope="module")
def expected() -> xr.Dataset:
    from aacas.components.base import EVADERS

    before = dict(EVADERS)
    sys.path.insert(0, str(ROOT))
    try:
        cfg = aacas.SweepConfig.from_dict(__import__("tomllib").loads(SWEEP))
        return aacas.run_sweep(cfg)
    finally:
        sys.path.remove(str(ROOT))
        EVADERS.clear()
        EVADERS.update(before)  # importing the example registered its kind


@pytest.mark.parametrize("where", [["--workers", "2"], ["--dask-local", "1"], []])
def test_a_user_evader_by_import_path_sweeps_to_a_store(
    tmp_path: Path, expected: xr.Dataset, where: list[str]
) -> None:
    (tmp_path / "sweep.toml").write_text(SWEEP)
    args = ["sweep", "sweep.toml", "--out", "run.zarr", "--tile-size", "16", *where]
    r = _aacas(*args, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    # auto says which engine ran and why: the user's rule has no compiled form.
    assert "engine: numpy" in r.stderr and "has no compiled rule" in r.stderr
    ds = xr.open_zarr(tmp_path / "run.zarr")
    for name in ("outcome", "steps", "min_separation", "collided_with"):
        assert np.array_equal(ds[name].values, expected[name].values), name
    again = _aacas(*args, cwd=tmp_path)
    assert again.returncode == 0 and "nothing to do" in again.stdout, again.stderr
