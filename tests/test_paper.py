"""Regression: the paper's published rates and maps, reproduced exactly."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import aacas
from aacas.outputs.paper import PAPER_MAPS, paper_map
from aacas.studies.experiments import PUBLISHED_RESTRICTED, PUBLISHED_TABLE1

ROOT = Path(__file__).resolve().parents[1]
FIGURES = ROOT.parent / "shared" / "paper" / "figures"


def test_table1_rates_are_the_published_ones(paper_results) -> None:
    for test in ("position", "velocity"):
        rates = paper_results[test].aacas.success_rate("variant")
        for variant in aacas.scenario.models.VARIANTS:
            ours = round(float(rates.sel(variant=variant)) * 100, 2)
            assert ours == PUBLISHED_TABLE1[(test, variant)], (test, variant)


def test_restricted_rates_are_the_published_ones(paper_results) -> None:
    rates = paper_results["restricted"].aacas.success_rate("u_max")
    for u, published in PUBLISHED_RESTRICTED.items():
        assert round(float(rates.sel(u_max=u)) * 100, 2) == published


@pytest.mark.parametrize("name", sorted(PAPER_MAPS))
def test_maps_match_the_paper_figures_cell_for_cell(paper_results, name: str) -> None:
    test, key = PAPER_MAPS[name]
    dim = "u_max" if test == "restricted" else "variant"
    ours = paper_results[test]["collided"].sel({dim: key}).values
    published = paper_map(name)
    assert published is not None and published.shape == (50, 50)
    diff = np.argwhere(ours != published)
    assert diff.size == 0, f"{len(diff)} cells differ, first: {diff[:5].tolist()}"


def test_refreshing_last_close_only_on_decisions_changes_5106_cells(
    paper_results, engine: str
) -> None:
    changed = 0
    for cfg in (
        aacas.experiments.position_test(),
        aacas.experiments.velocity_test(),
        aacas.experiments.restricted_test(),
    ):
        alt = cfg.model_copy(
            update={"scenario": cfg.scenario.with_values({"evader.refresh_last_close": False})}
        )
        a = aacas.run_sweep(alt, engine=engine)["collided"].values
        changed += int((a != paper_results[cfg.name]["collided"].values).sum())
    assert changed == 5106


@pytest.mark.skipif(not FIGURES.is_dir(), reason="paper figures not beside the checkout")
def test_shipped_maps_are_what_the_digitiser_produces(tmp_path: Path) -> None:
    subprocess.run(
        [
            sys.executable,
            str(ROOT / "scripts" / "digitize_paper_figures.py"),
            "--figures",
            str(FIGURES),
            "--out",
            str(tmp_path),
        ],
        check=True,
        capture_output=True,
    )
    for name in PAPER_MAPS:
        shipped = ROOT / "src" / "aacas" / "data" / "paper_maps" / f"{name}.txt"
        assert (tmp_path / f"{name}.txt").read_text() == shipped.read_text(), name
