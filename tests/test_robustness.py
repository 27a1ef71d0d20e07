"""`aacas study robustness`: the table's cells, its files and its command."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import pytest
from typer.testing import CliRunner

from aacas.cli import app
from aacas.studies import experiments
from aacas.studies.robustness import COLUMNS, ROWS, case_scenario, robustness
from aacas.sweeps.analysis import wilson_interval

runner = CliRunner()
BY_NAME = {c.name: c for c in COLUMNS}
VARIANT_ROWS = [r for r in ROWS if "evader.filter" not in r.values]


def test_the_lead_point_column_is_table_one() -> None:
    table = robustness(None, n=50, rows=VARIANT_ROWS, columns=[BY_NAME["lead_point"]])
    for r in VARIANT_ROWS:
        cell = table.cells[r.name, "lead_point"]
        assert cell.episodes == 2500
        published = experiments.PUBLISHED_TABLE1["position", r.name]
        assert cell.success == pytest.approx(published, abs=1e-9)
        lo, hi = wilson_interval(2500 - cell.collisions, 2500)
        assert cell.interval == pytest.approx((100 * lo, 100 * hi))
        assert lo * 100 < cell.success < hi * 100


def test_conditions_change_what_they_name_and_nothing_else() -> None:
    row = ROWS[3]  # both
    base = case_scenario(row, BY_NAME["lead_point"])
    pn = case_scenario(row, BY_NAME["pn4"])
    assert pn.pursuer.kind == "pn" and pn.pursuer.N == 4.0
    assert pn.pursuer.aim_lead == pytest.approx(0.5)  # the paper's start heading
    fast = case_scenario(row, BY_NAME["fast"])
    assert fast.pursuer.speed == 1.5 * base.pursuer.speed
    two = case_scenario(row, BY_NAME["two"])
    assert len(two.active_pursuers) == 2 and two.pursuers[0] == base.pursuers[0]
    wind = case_scenario(row, BY_NAME["wind"])
    assert (wind.wind_x, wind.wind_y) == (0.0, 2.0)
    assert wind.model_copy(update={"wind_y": 0.0}) == base


def test_files_and_a_second_pursuer_only_hurts(tmp_path: Path) -> None:
    cols = [BY_NAME["lead_point"], BY_NAME["two"]]
    table = robustness(tmp_path, n=12, rows=VARIANT_ROWS[2:], columns=cols)
    names = sorted(p.name for p in table.files)
    assert names == ["robustness.csv", "robustness.md", "robustness.nc", "robustness.png"]
    for r in VARIANT_ROWS[2:]:
        one = table.cells[r.name, "lead_point"].collided
        two = table.cells[r.name, "two"].collided
        # the first pursuer is the same in both: a second can take starts away, and
        # only a handful of starts may be saved by the evader's changed path
        assert float(two.mean()) >= float(one.mean())
    with (tmp_path / "robustness.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 4
    both = next(x for x in rows if x["controller"] == "both" and x["condition"] == "lead_point")
    cell = table.cells["both", "lead_point"]
    assert float(both["success_%"]) == pytest.approx(cell.success, abs=5e-3)
    assert int(both["collisions"]) == cell.collisions and int(both["episodes"]) == 144
    assert math.isnan(float(both["infeasible_steps"]))
    md = (tmp_path / "robustness.md").read_text()
    assert "| both | " in md and "two pursuers" in md


def test_the_command_checks_its_names_before_any_work(tmp_path: Path) -> None:
    r = runner.invoke(
        app, ["study", "robustness", "--controllers", "bothh", "--out", str(tmp_path / "x")]
    )
    assert r.exit_code == 2 and "--controllers 'bothh'" in r.output
    assert not (tmp_path / "x").exists()
    r = runner.invoke(
        app, ["study", "robustness", "--conditions", "rain", "--out", str(tmp_path / "y")]
    )
    assert r.exit_code == 2 and "choose from lead_point" in r.output
    out = tmp_path / "z"
    args = ["study", "robustness", "--controllers", "radius,both", "--conditions", "lead_point"]
    r = runner.invoke(app, [*args, "--n", "6", "--out", str(out), "--workers", "1"])
    assert r.exit_code == 0, r.output
    assert (out / "robustness.md").exists() and "lead point (paper): radius" in r.output
