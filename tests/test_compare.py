"""``aacas study compare``: planners against adversaries and broken assumptions."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

import aacas
from aacas.cli import app
from aacas.studies import compare
from aacas.sweeps.sweep import run_sweep

runner = CliRunner()


def test_planner_names() -> None:
    assert compare.planner("aacas").values == {"evader.kind": "aacas", "evader.variant": "both"}
    assert compare.planner("aacas:radius").values["evader.variant"] == "radius"
    assert compare.planner("hj_optimal").values == {"evader.kind": "hj_optimal"}  # any kind
    assert {c.name for c in compare.PLANNERS} == {
        "aacas",
        "mvp",
        "velocity_obstacle",
        "daidalus_bands",
        "potential_field",
        "mppi",
    }
    for row in compare.PLANNERS:  # every default row is a registered kind with its defaults
        compare.scenario("position", row, compare.CONDITIONS[0])
    with pytest.raises(aacas.ConfigError, match="AACAS variants are"):
        compare.planner("aacas:fast")
    with pytest.raises(aacas.ConfigError, match="'nope': not a planner .*unknown evader kind"):
        compare.planner("nope")


def test_each_scenario_keeps_the_test_and_applies_the_condition() -> None:
    by = {c.name: c for c in compare.CONDITIONS}
    mvp = compare.planner("mvp")
    sc = compare.scenario("velocity", mvp, by["hj_optimal"])
    assert sc.evader.kind == "mvp" and sc.evader.goal_x == 100.0 and sc.evader.speed == 4.0
    assert sc.pursuer.kind == "hj_optimal" and sc.pursuer.solver == "capture"
    assert sc.pursuer.heading == math.pi and sc.pursuer.x == 20.0
    assert sc.well_clear is not None and sc.well_clear.distance == 5.0
    two = compare.scenario("position", mvp, by["two"])
    assert len(two.pursuers) == 2 and two.pursuers[1].x == 10.0
    pn = compare.scenario("position", compare.planner("aacas"), by["pn4"])
    assert pn.pursuer.kind == "pn" and pn.pursuer.aim_lead == 0.5  # the paper's start heading
    assert pn.evader.variant == "both"
    assert "velocity" not in by["fast"].tests and "velocity" not in by["hj_optimal"].tests


def test_the_table_is_the_sweeps_it_names(tmp_path: Path) -> None:
    by = {c.name: c for c in compare.CONDITIONS}
    rows = [compare.planner("aacas"), compare.planner("aacas:original")]
    cols = [by["lead_point"], by["ce1500"], by["two"]]
    out = tmp_path / "cmp"
    table = compare.compare(out, n=4, rows=rows, columns=cols, budget=4, nodes=21, workers=1)
    # every sweep cell is the sweep of the scenario it names, run on its own
    for test in ("position", "velocity"):
        for r in rows:
            for c in (by["lead_point"], by["two"]):
                ds = run_sweep(compare.sweep(test, r, c, 4))
                res = table.results[test, r.name, c.name]
                assert res.collisions == int((ds["outcome"] == 0).sum())
                assert res.episodes == 16 and res.goals == int((ds["outcome"] == 1).sum())
                assert res.separation == pytest.approx(float(ds["min_separation"].mean()))
                assert res.lowc == pytest.approx(float(np.isfinite(ds["lowc_time"]).mean()))
    # classes against U(T): four counts that add up to the starts
    u = table.unavoidable["position"]
    assert u.shape == (4, 4)
    for r in rows:
        for c in cols:
            k = table.classes("position", r.name, c.name)
            assert k is not None and sum(k.values()) == 16
            assert (
                k["caught_in_U"] + k["caught_outside_U"]
                == table.results["position", r.name, c.name].collisions
            )
    assert table.classes("velocity", "aacas", "lead_point") is None
    # the files: a CSV row per test, planner and condition; the table names the budget
    rows_csv = list(csv.DictReader((out / "compare.csv").open()))
    assert len(rows_csv) == 2 * 2 * 3
    assert {r["condition"] for r in rows_csv} == {"lead_point", "ce1500", "two"}
    md = (out / "compare.md").read_text()
    assert "falsification, CE, 4" in md and "| AACAS (original) |" in md
    assert sorted(p.name for p in out.iterdir()) == [
        "compare-position.nc",
        "compare-velocity.nc",
        "compare.csv",
        "compare.md",
        "compare.png",
    ]


def test_bad_input_is_one_line_and_writes_nothing(tmp_path: Path) -> None:
    out = tmp_path / "c"
    for args, says in (
        (["--planners", "aacas,nope"], "--planners: planner 'nope': not a planner"),
        (["--planners", "aacas:fast"], "AACAS variants are"),
        (["--tests", "speed"], "--tests speed: choose from position, velocity"),
        (["--conditions", "rain"], "--conditions 'rain': choose from lead_point"),
        (["--n", "1"], "--n"),
    ):
        r = runner.invoke(app, ["study", "compare", "--out", str(out), *args])
        assert r.exit_code == 2, (args, r.output)
        assert says in r.output and len(r.output.strip().splitlines()) == 1, r.output
        assert not out.exists()


def test_worst_case_and_robustness_take_planners_as_rows(tmp_path: Path) -> None:
    from aacas.studies import robustness, worst_case

    mvp = compare.planner("mvp")
    study = worst_case.worst_case(
        n=4,
        tests=["position"],
        variants=["both"],
        planners=[mvp],
        adversaries=[worst_case.LAWS[0]],
    )
    assert study.variants == ("both", "mvp")
    alone = run_sweep(worst_case.planner_sweep("position", 4, mvp))
    col = study.columns["position"][0]
    assert col.rate("mvp") == pytest.approx(100.0 * (1.0 - float(alone["collided"].mean())))
    assert alone.attrs["config"].count('"kind":"mvp"') == 1
    case = robustness.case_scenario(mvp, robustness.COLUMNS[0])
    assert case.evader.kind == "mvp" and case.evader.goal_x == 20.0
    r = runner.invoke(
        app,
        ["study", "robustness", "--controllers", "both,zzz", "--out", str(tmp_path / "r")],
    )
    assert r.exit_code == 2 and r.output.startswith(
        "error: --controllers 'zzz': choose from original, convergence"
    )
    assert "a planner (aacas, mvp" in r.output and len(r.output.strip().splitlines()) == 1
    r = runner.invoke(
        app, ["study", "worst-case", "--evaders", "aacas:both,zzz", "--out", str(tmp_path / "w")]
    )
    assert r.exit_code == 2 and "--evaders: planner 'zzz': not a planner" in r.output
    assert not (tmp_path / "w").exists()
