"""The worst-case study: adversaries from the paper's starts, tables, maps, ground truth, CLI."""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import xarray as xr
from typer.testing import CliRunner

import aacas
from aacas.cli import app
from aacas.studies import worst_case as studies

SMALL = {"n": 6, "nodes": 25}


def test_every_adversary_starts_from_the_papers_start_states() -> None:
    base = studies.test_sweep("position", 6)
    paper = aacas.build_setup(
        base.scenario, {"pursuer.x": np.array([3.0, 9.0]), "pursuer.y": np.array([4.0, -2.0])}
    )
    for adv in studies.LAWS:
        cfg = studies.adversary_sweep(base, adv, {"nodes": 21, "horizon": 0.5})
        assert cfg.scenario.pursuer.kind == adv.pursuer["kind"]  # type: ignore[index]
        setup = aacas.build_setup(
            cfg.scenario, {"pursuer.x": np.array([3.0, 9.0]), "pursuer.y": np.array([4.0, -2.0])}
        )
        p = setup.pursuers[0].state
        assert p.heading.tobytes() == paper.pursuers[0].state.heading.tobytes(), adv.name
        assert p.speed.tobytes() == paper.pursuers[0].state.speed.tobytes()
    with pytest.raises(ValueError):
        studies.adversary_sweep(base, studies.SEARCHES[0])
    assert studies.adversary_sweep(base, studies.LAWS[2]).scenario.pursuer.N == 3.0  # type: ignore[attr-defined]


def test_a_law_column_is_its_sweep_and_any_is_the_union() -> None:
    base = studies.test_sweep("position", 6, ("original", "both"))
    col = studies.run_law(base, studies.LAWS[0])
    ds = aacas.run_sweep(base)
    assert np.array_equal(col.failed.values, ds["collided"].values)
    assert col.rate("both") == pytest.approx(
        100 * (1 - float(ds["collided"].sel(variant="both").mean()))
    )
    other = studies.run_law(base, studies.LAWS[1])
    union = studies._any([col, other])
    assert np.array_equal(union.failed.values, col.failed.values | other.failed.values)


def test_a_search_column_finds_at_least_what_its_first_uniform_batch_finds() -> None:
    base = studies.test_sweep("position", 4, ("original", "both"))
    small = studies.Adversary("s", "s", search={"method": "ce", "budget": 40, "population": 20})
    more = studies.Adversary("m", "m", search={"method": "ce", "budget": 200, "population": 20})
    a = studies.run_search(base, small)
    b = studies.run_search(base, more)
    # the same seed: a bigger budget continues the same search, so it keeps every find
    assert not np.any(a.failed.values & ~b.failed.values)
    assert b.failed.dims == ("variant", "pursuer_x", "pursuer_y")


def test_the_study_writes_its_tables_data_and_maps(tmp_path: Path) -> None:
    picked = [
        studies.LAWS[0],
        studies.LAWS[5],
        studies.Adversary("ce", "CE", search={"method": "ce", "budget": 40, "population": 20}),
    ]
    s = studies.worst_case(
        tmp_path,
        tests=["position", "velocity"],
        variants=("original", "both"),
        adversaries=picked,
        velocity_nodes=21,
        **SMALL,
    )
    names = {p.name for p in s.files}
    assert {"worst-case.md", "worst-case.csv", "worst-case-position.nc"} <= names
    assert "worst-case-velocity-both.png" in names
    # the velocity test reads one capture-time table per speed pair, over its 15 s
    for test in ("position", "velocity"):
        assert [c.adversary.name for c in s.columns[test]] == [
            "lead_point",
            "hj_optimal",
            "ce",
            "any",
        ]
    assert s.horizons == {"position": studies.HORIZON, "velocity": 15.0}
    u = s.unavoidable["velocity"].values
    assert 0 < u.sum() < u.size and s.unjudged.get("velocity", 0) == 0
    hj = s.columns["velocity"][1]
    assert hj.failed.values[:, u].all()  # the HJ-optimal pursuer catches every cell of U
    rows = list(csv.DictReader((tmp_path / "worst-case.csv").open()))
    assert len(rows) == 2 * 4 + 2 * 4
    for r in rows:
        counts = [int(r[k]) for k in studies.CLASS_COLUMNS]
        assert sum(counts) == int(r["cells"]) == 36
        assert counts[0] + counts[1] == int(r["failed_cells"])
        assert float(r["success_%"]) == pytest.approx(
            100 * (1 - int(r["failed_cells"]) / 36), abs=0.01
        )
    ds = xr.open_dataset(tmp_path / "worst-case-position.nc")
    assert ds["failed"].dims == ("adversary", "variant", "pursuer_x", "pursuer_y")
    assert int(ds["unavoidable"].sum()) == int(s.unavoidable["position"].sum())
    md = (tmp_path / "worst-case.md").read_text()
    assert "| original | 7.44 |" in md and "U(4.75 s)" in md and "U(15 s)" in md


def test_the_hj_pursuer_catches_every_start_in_u() -> None:
    base = studies.test_sweep("position", 12, ("original", "both"))
    table = {"nodes": 41, "horizon": studies.HORIZON}
    col = studies.run_law(base, studies.LAWS[5], reach=table)
    from aacas.studies.reach import readout

    u = readout(base, **table)["unavoidable"].values
    assert u.sum() >= 4
    assert np.all(col.failed.values[u])


def test_falsification_is_sound_against_the_closed_loop_set() -> None:
    # 41^3 nodes (0.9 m cells): a band of about a cell; 91^3 needs 0.25 m (docs)
    g = studies.ground_truth(n=20, nodes=41, budget=300, band=1.0)
    assert g.inside >= 4
    assert g.sound == 0
    assert g.recall >= 0.95
    assert g.caught_in_u == 1.0


def test_the_cli_study_and_its_bad_input(tmp_path: Path) -> None:
    runner = CliRunner()
    out = tmp_path / "wc"
    r = runner.invoke(
        app,
        [
            "study",
            "worst-case",
            "--out",
            str(out),
            "--n",
            "4",
            "--tests",
            "velocity",
            "--adversaries",
            "lead_point,pn3",
        ],
    )
    assert r.exit_code == 0, r.output
    assert (out / "worst-case.md").exists()
    for args, word in (
        (["--tests", "speed"], "--tests"),
        (["--adversaries", "nobody"], "--adversaries"),
        (["--n", "1"], "--n"),
        (["--engine", "gpu"], "engine"),
    ):
        r = runner.invoke(app, ["study", "worst-case", "--out", str(tmp_path / "x"), *args])
        assert r.exit_code == 2, (args, r.output)
        assert word in r.output and "Traceback" not in r.output


def test_plot_holds_a_sweep_against_a_reach_map(tmp_path: Path) -> None:
    toml = tmp_path / "pos.toml"
    toml.write_text(
        'preset = "paper-v1"\nname = "p"\n[scenario.evader]\nvariant = "both"\n'
        '[[axes]]\nfield = "pursuer.x"\nlinspace = [0, 20, 8]\n'
        '[[axes]]\nfield = "pursuer.y"\nlinspace = [-10, 10, 8]\n'
    )
    runner = CliRunner()
    run, u, png = tmp_path / "run.nc", tmp_path / "u.nc", tmp_path / "m.png"
    assert runner.invoke(app, ["sweep", str(toml), "--out", str(run)]).exit_code == 0
    r = runner.invoke(app, ["reach", str(toml), "--nodes", "25", "--out", str(u)])
    assert r.exit_code == 0, r.output
    r = runner.invoke(
        app,
        [
            "plot",
            str(run),
            "--x",
            "pursuer_x",
            "--y",
            "pursuer_y",
            "--reach",
            str(u),
            "--out",
            str(png),
        ],
    )
    assert r.exit_code == 0, r.output
    assert png.stat().st_size > 1000
    other = tmp_path / "other.toml"
    other.write_text(toml.read_text().replace("[0, 20, 8]", "[0, 10, 8]"))
    u2 = tmp_path / "u2.nc"
    assert (
        runner.invoke(app, ["reach", str(other), "--nodes", "25", "--out", str(u2)]).exit_code == 0
    )
    r = runner.invoke(
        app,
        [
            "plot",
            str(run),
            "--x",
            "pursuer_x",
            "--y",
            "pursuer_y",
            "--reach",
            str(u2),
            "--out",
            str(png),
        ],
    )
    assert r.exit_code == 2 and "pursuer_x axis is not the sweep's" in r.output


def straight(x: Any, y: Any, psi: Any) -> Any:
    """A relative-state evader policy that never turns (for ``--evader-policy``)."""
    return 0.0 * x


def test_reach_maps_the_closed_loop_set_of_an_evader_policy(tmp_path: Path) -> None:
    runner = CliRunner()
    base = ["reach", "--nodes", "25", "--horizon", "1.5"]
    outs = {}
    for name, extra in (
        ("u", []),
        ("hj", ["--evader-policy", "hj_optimal"]),
        ("straight", ["--evader-policy", "test_studies:straight"]),
    ):
        path = tmp_path / f"{name}.nc"
        r = runner.invoke(app, [*base, "--out", str(path), *extra])
        assert r.exit_code == 0, r.output
        outs[name] = xr.open_dataset(path)["unavoidable"].values
    # a fixed evader does no better than the optimal one; a straight one is caught more
    assert not np.any(outs["u"] & ~outs["hj"])
    assert not np.any(outs["u"] & ~outs["straight"])
    assert outs["straight"].sum() > outs["u"].sum()
    r = runner.invoke(app, [*base, "--out", str(tmp_path / "x.nc"), "--evader-policy", "nope"])
    assert r.exit_code == 2 and "--evader-policy" in r.output
