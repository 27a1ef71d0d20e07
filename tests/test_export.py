"""``aacas export`` and ``aacas trajectories``: rows as stored, round trips, paths as replayed."""

from __future__ import annotations

import os
import shutil
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import xarray as xr
from matplotlib.lines import Line2D
from typer.testing import CliRunner

from aacas.cli import app
from aacas.outputs.export import MAX_TRAJECTORY_CELLS, resimulate, select_cells
from aacas.plots import many_trajectories
from aacas.sweeps.results import open_result
from conftest import demo_store

runner = CliRunner()
VARIABLES = ("collided", "collided_with", "collision_time", "end_time", "min_separation", "steps")


@pytest.fixture(scope="module")
def store(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Three headings over a 6 x 5 pursuer grid: collisions, goals and time-outs."""
    return demo_store(
        tmp_path_factory.mktemp("export"),
        '[[axes]]\nfield = "pursuer.heading"\nlinspace = [-3.0, 3.0, 3]\n'
        '[[axes]]\nfield = "pursuer.x"\nlinspace = [0, 20, 6]\n'
        '[[axes]]\nfield = "pursuer.y"\nlinspace = [-10, 10, 5]\n',
    )


@pytest.fixture(scope="module")
def stored(store: Path) -> xr.Dataset:
    return xr.open_zarr(store).load()


def _export(store: Path, out: Path, *args: str) -> pd.DataFrame:
    r = runner.invoke(app, ["export", str(store), *args, "--out", str(out)])
    assert r.exit_code == 0, r.output
    return pd.read_parquet(out) if out.suffix == ".parquet" else pd.read_csv(out)


def _check_rows(frame: pd.DataFrame, ds: xr.Dataset) -> None:
    dims = list(ds["outcome"].dims)
    names = {0: "collision", 1: "goal", 2: "timeout"}
    for _, row in frame.iterrows():
        at = {d: row[d] for d in dims}
        cell = ds.sel(at)
        flat = np.ravel_multi_index(
            tuple(int(np.flatnonzero(ds[d].values == row[d])[0]) for d in dims), ds["outcome"].shape
        )
        assert row["cell"] == flat
        assert row["outcome"] == names[int(cell["outcome"])]
        for var in VARIABLES:
            want = cell[var].values.item()
            got = row[var]
            if isinstance(want, float) and np.isnan(want):
                assert np.isnan(got), var
            else:
                assert got == want, (var, got, want)


def test_all_rows_equal_the_store(store: Path, stored: xr.Dataset, tmp_path: Path) -> None:
    frame = _export(store, tmp_path / "all.csv", "--all")
    assert len(frame) == stored["outcome"].size
    assert list(frame.columns) == [
        "cell",
        *stored["outcome"].dims,
        *sorted(VARIABLES + ("outcome",)),
    ]
    assert (frame["cell"] == np.arange(len(frame))).all()
    _check_rows(frame, stored)


def test_csv_and_parquet_round_trip(store: Path, stored: xr.Dataset, tmp_path: Path) -> None:
    csv = _export(store, tmp_path / "a.csv", "--all")
    parquet = _export(store, tmp_path / "a.parquet", "--all")
    pd.testing.assert_frame_equal(csv, parquet, check_dtype=False)
    assert parquet["steps"].dtype == stored["steps"].dtype
    assert parquet["collided"].dtype == bool
    direct = pd.DataFrame(
        {v: stored[v].values.ravel() for v in ("end_time", "min_separation", "collision_time")}
    )
    for frame in (csv, parquet):  # every float as stored, to the last bit
        pd.testing.assert_frame_equal(frame[list(direct)], direct, check_exact=True)


def test_selections(store: Path, stored: xr.Dataset, tmp_path: Path) -> None:
    hit = _export(store, tmp_path / "c.csv", "--outcome", "collision")
    assert len(hit) == int((stored["outcome"] == 0).sum()) > 0
    assert set(hit["outcome"]) == {"collision"}
    _check_rows(hit, stored)
    part = _export(store, tmp_path / "w.csv", "--where", "pursuer_heading=0.2", "--outcome", "goal")
    want = stored.sel(pursuer_heading=0.0)
    assert len(part) == int((want["outcome"] == 1).sum()) > 0
    assert set(part["pursuer_heading"]) == {0.0}
    one = _export(
        store, tmp_path / "one.csv", "--cell", "pursuer_heading=3,pursuer_x=7.9,pursuer_y=-5"
    )
    assert len(one) == 1 and one.loc[0, "pursuer_x"] == 8.0
    _check_rows(one, stored)


def test_trajectories_equal_replays(store: Path, stored: xr.Dataset, tmp_path: Path) -> None:
    out = str(tmp_path / "e.csv")
    args = ["export", str(store), "--where", "pursuer_heading=0", "--trajectories", "--out", out]
    r = runner.invoke(app, args)
    assert r.exit_code == 0, r.output
    rows = pd.read_csv(tmp_path / "e.csv")
    paths = pd.read_csv(tmp_path / "e_trajectories.csv")
    assert list(paths.columns) == ["cell", "t", "agent", "x", "y", "heading"]
    assert sorted(set(paths["cell"])) == sorted(rows["cell"])
    assert set(paths["agent"]) == {"evader", "pursuer"}
    for _, row in rows.iterrows():  # one row per agent per recorded time
        n = int(((paths["cell"] == row["cell"]) & (paths["agent"] == "evader")).sum())
        assert n == row["steps"] + 1
    # One collision and one goal cell, each as 'aacas replay' writes it.
    for outcome in ("collision", "goal"):
        row = rows[rows["outcome"] == outcome].iloc[0]
        cell = ",".join(f"{d}={float(row[d])!r}" for d in stored["outcome"].dims)
        out = tmp_path / f"replay-{outcome}"
        r = runner.invoke(app, ["replay", str(store), "--cell", cell, "--out", str(out)])
        assert r.exit_code == 0, r.output
        assert "(as stored)" in r.output
        replayed = pd.read_csv(out / "trajectory.csv")
        mine = paths[paths["cell"] == row["cell"]]
        for agent in ("evader", "pursuer"):
            got = mine[mine["agent"] == agent]
            np.testing.assert_allclose(got["t"], replayed["t"], rtol=1e-8)
            for q in ("x", "y", "heading"):
                np.testing.assert_allclose(
                    got[q], replayed[f"{agent}_{q}"], rtol=1e-8, atol=1e-8, err_msg=f"{agent} {q}"
                )


def test_trajectories_parquet_round_trip(store: Path, tmp_path: Path) -> None:
    out = tmp_path / "c.parquet"
    args = ["--outcome", "collision", "--trajectories"]
    r = runner.invoke(app, ["export", str(store), *args, "--out", str(out)])
    assert r.exit_code == 0, r.output
    r = runner.invoke(app, ["export", str(store), *args, "--out", str(tmp_path / "c.csv")])
    assert r.exit_code == 0, r.output
    pd.testing.assert_frame_equal(
        pd.read_parquet(tmp_path / "c_trajectories.parquet"),
        pd.read_csv(tmp_path / "c_trajectories.csv"),
        check_dtype=False,
    )


def test_the_figure_draws_a_line_per_cell_and_agent(store: Path, stored: xr.Dataset) -> None:
    result = open_result(store)
    ds = result.load()
    sel = select_cells(result, ds, outcome="collision")
    sim = resimulate(result, sel.cells)
    assert sim.count == len(sel.cells) == int((stored["outcome"] == 0).sum())
    assert all(o == 0 for o in sim.outcome_of().values())  # every one ends as stored
    fig = many_trajectories(sim.trajectories, title="t", goal=(20.0, 0.0))
    ax = fig.axes[0]
    lines = [a for a in ax.get_children() if isinstance(a, Line2D)]
    assert sum(a.get_gid() == "evader" for a in lines) == sim.count
    assert sum(a.get_gid() == "pursuer" for a in lines) == sim.count
    assert ax.get_legend() is not None and not ax.yaxis_inverted()
    assert ax.get_xlabel() == "x (m)" and ax.get_ylabel() == "y (m)"


def test_the_trajectories_command(store: Path, stored: xr.Dataset, tmp_path: Path) -> None:
    out = tmp_path / "fig" / "collisions.png"
    (tmp_path / "fig").mkdir()
    r = runner.invoke(
        app, ["trajectories", str(store), "--outcome", "collision", "--out", str(out)]
    )
    n = int((stored["outcome"] == 0).sum())
    assert r.exit_code == 0, r.output
    assert f"wrote {out} ({n} cells)" in r.output
    assert out.stat().st_size > 5000
    r = runner.invoke(
        app, ["trajectories", str(store), "--all", "--limit", "7", "--out", str(tmp_path / "a.svg")]
    )
    assert r.exit_code == 0 and "(7 cells)" in r.output, r.output


# ---- bad input: one line, exit 2, nothing written -----------------------------------------------
def _refused(args: list[str], folder: Path, *needles: str) -> None:
    before = sorted(p.name for p in folder.iterdir())
    r = runner.invoke(app, args)
    assert r.exit_code == 2, r.output
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: "), r.stderr
    for needle in needles:
        assert needle in lines[0], (needle, lines[0])
    assert sorted(p.name for p in folder.iterdir()) == before


@pytest.mark.parametrize(
    ("extra", "needles"),
    [
        ([], ("select cells with --cell, --where, --outcome or --all",)),
        (["--where", "pursuer_hedding=0"], ("--where pursuer_hedding", "nearest: pursuer_heading")),
        (["--where", "pursuer_x=abc"], ("--where pursuer_x=abc: expects a number",)),
        (["--where", "pursuer_x"], ("--where expects AXIS=VALUE",)),
        (["--cell", "pursuer_xx=1"], ("--cell pursuer_xx", "nearest: pursuer_x")),
        (["--cell", "pursuer_x=1"], ("--cell needs a value for every axis",)),
        (["--outcome", "crash"], ("--outcome crash: choose from collision, goal, timeout",)),
        (["--all", "--outcome", "goal"], ("--all selects on its own",)),
        (["--all", "--limit", "3"], ("--limit", "--trajectories")),
    ],
)
def test_bad_selections(store: Path, tmp_path: Path, extra: list[str], needles: tuple[str]) -> None:
    _refused(["export", str(store), *extra, "--out", str(tmp_path / "x.csv")], tmp_path, *needles)


def test_trajectories_are_capped(
    store: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import aacas.outputs.export

    assert MAX_TRAJECTORY_CELLS == 500  # as the help and docs say
    monkeypatch.setattr(aacas.outputs.export, "MAX_TRAJECTORY_CELLS", 20)
    args = ["export", str(store), "--all", "--trajectories", "--out", str(tmp_path / "x.csv")]
    _refused(args, tmp_path, "holds 90 cells, more than the 20", "--limit N")
    _refused(
        ["trajectories", str(store), "--all", "--out", str(tmp_path / "x.png")],
        tmp_path,
        "--limit N",
    )
    r = runner.invoke(app, [*args, "--limit", "25"])
    assert r.exit_code == 0, r.output
    assert set(pd.read_csv(tmp_path / "x_trajectories.csv")["cell"]) == set(range(25))


def test_bad_stores_and_outputs(store: Path, tmp_path: Path) -> None:
    out = str(tmp_path / "x.csv")
    _refused(
        ["export", str(tmp_path / "no.zarr"), "--all", "--out", out], tmp_path, "no such store"
    )
    _refused(["export", str(store), "--all", "--out", str(tmp_path / "x.txt")], tmp_path, ".txt")
    _refused(["export", str(store), "--all", "--out", "/proc/x.csv"], tmp_path, "system folder")
    (tmp_path / "dir.csv").mkdir()
    _refused(
        ["export", str(store), "--all", "--out", str(tmp_path / "dir.csv")], tmp_path, "a folder"
    )
    shut = tmp_path / "shut"
    shut.mkdir()
    shut.chmod(0o500)
    try:
        if not os.access(shut, os.W_OK):  # root writes anywhere
            _refused(
                ["export", str(store), "--all", "--out", str(shut / "x.csv")],
                tmp_path,
                "cannot write",
            )
    finally:
        shut.chmod(0o700)
    _refused(
        ["trajectories", str(store), "--all", "--out", str(tmp_path / "x.gif")], tmp_path, ".gif"
    )
    fig = str(tmp_path / "f.png")
    args = ["trajectories", str(store), "--outcome", "collision", "--where", "nope=1"]
    _refused([*args, "--out", fig], tmp_path, "--where nope")


def test_an_existing_file_is_replaced_whole(store: Path, tmp_path: Path) -> None:
    out = tmp_path / "x.csv"
    out.write_text("old\n")
    _refused(["export", str(store), "--where", "nope=1", "--out", str(out)], tmp_path, "nope")
    assert out.read_text() == "old\n"  # refused: the old file as it was
    frame = _export(store, out, "--outcome", "collision")
    assert len(frame) > 0 and [p.name for p in tmp_path.iterdir()] == ["x.csv"]


def test_a_damaged_store_is_refused(store: Path, tmp_path: Path) -> None:
    damaged = tmp_path / "d.zarr"
    shutil.copytree(store, damaged)
    chunk = next(p for p in sorted((damaged / "outcome" / "c").rglob("*")) if p.is_file())
    chunk.write_bytes(b"garbage")
    for command in ("export", "trajectories"):
        out = str(tmp_path / ("x.png" if command == "trajectories" else "x.csv"))
        _refused(
            [command, str(damaged), "--all", "--out", out],
            tmp_path,
            "damaged",
            f"aacas verify {damaged} --repair",
        )


def test_parquet_without_pyarrow_names_the_extra(
    store: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setitem(sys.modules, "pyarrow", None)  # import pyarrow: ImportError
    _refused(
        ["export", str(store), "--all", "--out", str(tmp_path / "x.parquet")],
        tmp_path,
        "needs pyarrow",
        "pip install 'aacas[export]'",
    )


def test_a_worst_case_map_exports_but_does_not_replay(tmp_path: Path) -> None:
    toml = tmp_path / "g.toml"
    toml.write_text(
        'name = "g"\n[scenario.evader]\nvariant = "both"\n'
        '[[axes]]\nfield = "pursuer.x"\nlinspace = [5.0, 15.0, 2]\n'
        '[[axes]]\nfield = "pursuer.y"\nlinspace = [-5.0, 5.0, 2]\n'
        "[falsify]\nbudget = 50\npopulation = 25\nturns = { segments = 6, u_max = 3.0 }\n"
    )
    grid = tmp_path / "g.zarr"
    r = runner.invoke(app, ["falsify", str(toml), "--grid", "--out", str(grid), "--tile-size", "2"])
    assert r.exit_code == 0, r.output
    frame = _export(grid, tmp_path / "g.csv", "--all")
    ds = xr.open_zarr(grid).load()
    assert len(frame) == 4
    for var in ("best_rho", "falsified", "simulations"):
        np.testing.assert_array_equal(frame[var].to_numpy(), ds[var].values.ravel())
    _refused(
        ["export", str(grid), "--outcome", "collision", "--out", str(tmp_path / "h.csv")],
        tmp_path,
        "falsify --grid map",
    )
    _refused(
        ["export", str(grid), "--all", "--trajectories", "--out", str(tmp_path / "h.csv")],
        tmp_path,
        "falsify --grid map",
    )
