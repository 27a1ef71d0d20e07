from __future__ import annotations

import numpy as np
import pytest

import aacas


@pytest.fixture(scope="session")
def paper_results() -> dict[str, object]:
    """The paper's three sweeps, run once per test session (about 7 s)."""
    return {
        cfg.name: aacas.run_sweep(cfg)
        for cfg in (
            aacas.experiments.position_test(),
            aacas.experiments.velocity_test(),
            aacas.experiments.restricted_test(),
        )
    }


def one(scenario: aacas.Scenario) -> aacas.Outcomes:
    return aacas.simulate(aacas.build_setup(scenario))


def grid(xs: np.ndarray, ys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    X, Y = np.meshgrid(xs, ys, indexing="ij")
    return X.ravel(), Y.ravel()
