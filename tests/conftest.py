from __future__ import annotations

import os
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from hypothesis import settings

import aacas

# Property tests draw the same examples on every run, so that a run's verdict is the
# code's and not the draw's; ``HYPOTHESIS_PROFILE=explore`` draws new ones each run.
settings.register_profile("repeatable", derandomize=True)
settings.register_profile("explore", derandomize=False)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "repeatable"))

# The checkout's root, so that tests import the example components (``examples.*``)
# as a user running from the checkout does.
_ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if _ROOT not in sys.path:
    sys.path.append(_ROOT)


@dataclass(frozen=True)
class Reproduced:
    """An ``aacas reproduce`` run: its output folder and what it printed."""

    out: Path
    stdout: str


@pytest.fixture(scope="session")
def reproduced(tmp_path_factory: pytest.TempPathFactory) -> Reproduced:
    """``aacas reproduce --out DIR --workers 2``, run once per session (about 3 s)."""
    from typer.testing import CliRunner

    from aacas.cli import app

    out = tmp_path_factory.mktemp("reproduce") / "results"
    r = CliRunner().invoke(app, ["reproduce", "--out", str(out), "--workers", "2"])
    assert r.exit_code == 0, r.output
    return Reproduced(out, r.stdout)


@pytest.fixture(scope="session", params=["numpy", "numba"])
def engine(request: pytest.FixtureRequest) -> str:
    """Each simulation engine in turn."""
    return str(request.param)


@pytest.fixture(scope="session")
def paper_results(engine: str) -> dict[str, object]:
    """The paper's three sweeps with ``engine``, run once per engine (numpy: about 7 s)."""
    return {
        cfg.name: aacas.run_sweep(cfg, engine=engine)
        for cfg in (
            aacas.experiments.position_test(),
            aacas.experiments.velocity_test(),
            aacas.experiments.restricted_test(),
        )
    }


def hard_scenario() -> aacas.Scenario:
    """V2 rules with bounded turn rates, the swept check and no last-close refresh."""
    return aacas.preset(
        "paper-v2",
        evader__variant="radius",
        evader__u_max=1.0,
        pursuer__u_max=1.5,
        collision_check="swept",
        evader__refresh_last_close=False,
    )


def one(scenario: aacas.Scenario) -> aacas.Outcomes:
    return aacas.simulate(aacas.build_setup(scenario))


def grid(xs: np.ndarray, ys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    X, Y = np.meshgrid(xs, ys, indexing="ij")
    return X.ravel(), Y.ravel()


def demo_store(root: Path, axes: str) -> Path:
    """``aacas sweep`` of a sweep named ``demo`` (variant both, the TOML ``axes``) to a store."""
    from typer.testing import CliRunner

    from aacas.cli import app

    (root / "s.toml").write_text(
        'preset = "paper-v1"\nname = "demo"\n[scenario.evader]\nvariant = "both"\n' + axes
    )
    out = root / "s.zarr"
    r = CliRunner().invoke(app, ["sweep", str(root / "s.toml"), "--out", str(out)])
    assert r.exit_code == 0, r.output
    return out
