"""The command line: outputs, and one-line errors with exit status 2."""

from __future__ import annotations

import csv
import errno
import os
import re
import stat
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
import xarray as xr
from typer.testing import CliRunner

from aacas.cli import app
from aacas.core.errors import ConfigError
from conftest import Reproduced

runner = CliRunner()

SWEEP = """
preset = "paper-v1"
name = "demo"
[scenario.evader]
variant = "both"
[[axes]]
field = "pursuer.x"
linspace = [0, 20, 6]
[[axes]]
field = "pursuer.y"
linspace = [-10, 10, 5]
"""


def _write(tmp_path: Path, text: str, name: str = "sweep.toml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["simulate", "--set", "evader.speed=-1"], "evader.speed = -1"),
        (["simulate", "--set", "pursuer.speed=nan"], "pursuers[0].speed = nan"),
        (["simulate", "--set", "evader.variant=fancy"], "evader.variant = 'fancy'"),
        (["simulate", "--set", "evader.convergence_law=fast"], "evader.convergence_law"),
        (["simulate", "--set", "evader.speeed=3"], "unknown scenario field 'evader.speeed'"),
        (["simulate", "--set", "pursuer.x"], "FIELD=VALUE"),
        (["simulate", "--preset", "paper-v9"], "unknown preset 'paper-v9'"),
        (["simulate", "does-not-exist.toml"], "config file not found"),
        (["sweep", "does-not-exist.toml"], "config file not found"),
        (["reproduce", "--engine", "jax"], "engine: unknown engine 'jax'"),
        (
            [
                "simulate",
                "--set",
                "evader.variant=radius",
                "--set",
                "evader.rules=v2",
                "--set",
                "evader.u_max=null",
            ],
            "evader.u_max",
        ),
    ],
)
def test_bad_input_is_one_line_exit_2(args: list[str], needle: str) -> None:
    r = runner.invoke(app, args)
    assert r.exit_code == 2, r.output
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and needle in lines[0], r.stderr
    assert "Traceback" not in r.output


@pytest.mark.parametrize(
    ("edit", "needle"),
    [
        (("linspace = [0, 20, 6]", "linspace = [0, 20, 1]"), "at least 2 points"),
        (("linspace = [0, 20, 6]", "values = []"), "at least 2 values"),
        (("linspace = [0, 20, 6]", "values = [3.0]"), "at least 2 values"),
        (('field = "pursuer.x"', 'field = "pursuer.z"'), "unknown scenario field"),
        (('variant = "both"', 'variant = "best"'), "evader.variant = 'best'"),
        (('variant = "both"', "speed = -4"), "evader.speed = -4"),
        (
            (
                'field = "pursuer.x"\nlinspace = [0, 20, 6]',
                'field = "pursuer.speed"\nvalues = [1, -2]',
            ),
            "[pursuer_speed]: pursuers[0].speed = -2.0",
        ),
        (('name = "demo"', 'name = "demo"\ncolour = "red"'), "colour: unknown key"),
        (("[[axes]]", "axes = 3\n[[axxes]]"), "axes"),
    ],
)
def test_bad_sweep_configs(tmp_path: Path, edit: tuple[str, str], needle: str) -> None:
    text = SWEEP.replace(*edit, 1)
    r = runner.invoke(app, ["sweep", str(_write(tmp_path, text))])
    assert r.exit_code == 2, r.output
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0], r.stderr


def test_numba_engine_on_a_game_it_cannot_run(tmp_path: Path) -> None:
    args = ["sweep", str(_write(tmp_path, SWEEP)), "--out", str(tmp_path / "s.zarr")]
    r = runner.invoke(app, [*args, "--engine", "numba", "--set", "evader.gain=200"])
    assert r.exit_code == 2, r.output
    assert "numba engine cannot run this game: evader: a turn step can reach pi" in r.stderr
    assert not (tmp_path / "s.zarr").exists()


def test_invalid_toml(tmp_path: Path) -> None:
    r = runner.invoke(app, ["simulate", str(_write(tmp_path, "x = [", "bad.toml"))])
    assert r.exit_code == 2 and "invalid TOML" in r.stderr


def test_real_process_exit_status_and_no_traceback(tmp_path: Path) -> None:
    p = subprocess.run(
        [sys.executable, "-m", "aacas.cli", "simulate", "--set", "evader.speed=-1"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
    )
    assert p.returncode == 2
    assert (
        p.stderr.strip()
        == "error: evader.speed = -1: Input should be greater than or equal to 0.001"
    )


def test_sweep_writes_dataset_and_figure(tmp_path: Path) -> None:
    out = tmp_path / "demo.nc"
    png = tmp_path / "demo.png"
    r = runner.invoke(
        app,
        [
            "sweep",
            str(_write(tmp_path, SWEEP)),
            "--out",
            str(out),
            "--figure",
            str(png),
            "--set",
            "pursuer.speed=3.5",
        ],
    )
    assert r.exit_code == 0, r.output
    ds = xr.open_dataset(out, engine="h5netcdf")
    assert ds["collided"].shape == (6, 5) and ds["collided"].dtype == bool
    assert '"speed":3.5' in ds.attrs["scenario"]
    assert png.stat().st_size > 1000


def test_simulate_writes_trajectory(tmp_path: Path) -> None:
    cfg = _write(tmp_path, 'preset = "paper-v2"\n[pursuer]\nx = 8.0\ny = 4.0\n', "ep.toml")
    r = runner.invoke(app, ["simulate", str(cfg), "--out", str(tmp_path / "ep")])
    assert r.exit_code == 0, r.output
    header = (tmp_path / "ep" / "trajectory.csv").read_text().splitlines()[0]
    assert header.startswith("t,evader_x,evader_y,evader_heading,pursuer_x")
    assert (tmp_path / "ep" / "trajectory.png").exists()
    assert '"lead": 0.4' in (tmp_path / "ep" / "scenario.json").read_text()


def test_simulate_runs_the_scenario_json_it_wrote(tmp_path: Path) -> None:
    cfg = _write(tmp_path, 'preset = "paper-v2"\n[pursuer]\nx = 8.0\ny = 4.0\n', "ep.toml")
    r = runner.invoke(app, ["simulate", str(cfg), "--out", str(tmp_path / "ep")])
    assert r.exit_code == 0, r.output
    written = tmp_path / "ep" / "scenario.json"
    again = runner.invoke(app, ["simulate", str(written), "--out", str(tmp_path / "again")])
    assert again.exit_code == 0, again.output
    assert again.stdout.split(". Wrote")[0] == r.stdout.split(". Wrote")[0]  # the same episode
    assert (tmp_path / "again" / "scenario.json").read_text() == written.read_text()
    bad = _write(tmp_path, '{\n  "dt": 0.01,\n  "t_max": 15.0,,\n}\n', "bad.json")
    r = runner.invoke(app, ["simulate", str(bad), "--out", str(tmp_path / "no")])
    assert r.exit_code == 2, r.output
    assert r.stderr.strip() == (
        f"error: {bad}: invalid JSON at line 3, column 17: Expecting property name enclosed "
        "in double quotes"
    )
    assert not (tmp_path / "no").exists()


def test_simulate_says_which_engine_ran(tmp_path: Path) -> None:
    import aacas
    from aacas.engines import numba_available

    numba = "numba" if numba_available() else "numpy"
    assert aacas.simulate("paper-v1").engine == numba
    assert aacas.simulate("paper-v1", engine="numpy").engine == "numpy"
    assert "numpy engine)" in repr(aacas.simulate("paper-v1", engine="numpy"))
    assert aacas.record("paper-v1")[0].engine == "numpy"
    r = runner.invoke(app, ["simulate", "--set", "t_max=0.2", "--out", str(tmp_path / "ep")])
    assert r.exit_code == 0, r.output
    assert "engine: numpy (an episode is recorded state by state on the numpy engine)" in (r.stderr)


def test_a_sweep_says_which_engine_runs_which_kind(tmp_path: Path) -> None:
    from aacas.engines import numba_available

    if not numba_available():
        pytest.skip("numba is not installed: every group runs on numpy")
    text = 'preset = "paper-v1"\nname = "kinds"\n[scenario]\nt_max = 0.3\n'
    text += '[[axes]]\nfield = "evader.kind"\nvalues = ["aacas", "examples.turn_away:TurnAway"]\n'
    text += '[[axes]]\nfield = "pursuer.x"\nlinspace = [0, 20, 3]\n'
    out = tmp_path / "k.nc"
    r = runner.invoke(app, ["sweep", str(_write(tmp_path, text)), "--out", str(out)])
    assert r.exit_code == 0, r.output
    assert (
        "engine: numba+numpy (numpy for evader_kind = examples.turn_away:TurnAway: evader "
        "(kind 'turn_away', examples.turn_away.TurnAway) has no compiled rule)"
    ) in r.stderr
    assert xr.open_dataset(out, engine="h5netcdf").attrs["engine"] == "numba+numpy"
    r = runner.invoke(
        app, ["sweep", str(_write(tmp_path, text)), "--out", str(tmp_path / "k.zarr")]
    )
    assert r.exit_code == 0 and "engine: numba+numpy (numpy for evader_kind" in r.stderr
    # The store records what ran, as the .nc file does; its identity keeps the base engine.
    from aacas.sweeps.results import open_result

    stored = open_result(tmp_path / "k.zarr").dataset()
    assert stored.attrs["engine"] == "numba+numpy"
    assert "has no compiled rule" in stored.attrs["engine_reason"]
    r = runner.invoke(
        app,
        [
            "sweep",
            str(_write(tmp_path, text)),
            "--out",
            str(tmp_path / "n.zarr"),
            "--engine",
            "numba",
        ],
    )
    assert r.exit_code == 2 and "the numba engine cannot run this game: evader" in r.stderr
    assert not (tmp_path / "n.zarr").exists()


def test_fields_lists_units() -> None:
    r = runner.invoke(app, ["fields"])
    assert r.exit_code == 0 and "pursuers[0].lead" in r.stdout and "m/s" in r.stdout


def test_reproduce_writes_tables_figures_and_data(reproduced: Reproduced) -> None:
    out = reproduced.out
    rows = (out / "table1.csv").read_text().splitlines()
    assert rows[0].startswith("test,case,paper_%,ours_%,difference_pp")
    assert len(rows) == 13
    for row in rows[1:]:
        cells = row.split(",")
        assert cells[4] == "+0.00" and cells[-1] == "0", row  # rate and every cell match
    assert "| position | 7.44 (paper 7.44, +0.00)" in (out / "table1.md").read_text()
    figures = sorted(p.name for p in (out / "figures").glob("*.png"))
    assert len(figures) == 9 and figures[0] == "fig05_position_original.png"
    ds = xr.open_dataset(out / "data" / "restricted.nc", engine="h5netcdf")
    assert ds["collided"].dims == ("u_max", "pursuer_x", "pursuer_y")
    assert '"rules":"v2"' in ds.attrs["scenario"]
    assert "Table I" in reproduced.stdout and "episode-steps" in reproduced.stdout
    assert (out / "report.html").stat().st_size > 100_000
    assert "report.html" in reproduced.stdout


def test_reproduce_leaves_xarray_and_matplotlib_to_its_output_process(
    reproduced: Reproduced, tmp_path: Path
) -> None:
    """A fresh process imports neither; its files are the in-process run's, byte for byte."""
    out = tmp_path / "r"
    code = (
        "import sys; from aacas.cli import app; "
        f"app(['reproduce', '--out', {str(out)!r}, '--workers', '2'], standalone_mode=False); "
        "print(sorted(m for m in ('xarray', 'matplotlib', 'h5netcdf', 'dask') if m in sys.modules))"
    )
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert p.stdout.strip().splitlines()[-1] == "[]", p.stdout
    names = sorted(
        str(f.relative_to(out)) for f in out.rglob("*") if f.is_file() and f.suffix != ".json"
    )
    assert len(names) == 3 + 9 + 3  # the tables and report, the figures, the data files
    for name in names:
        if name != "report.html":  # it shows the run's timings
            assert (out / name).read_bytes() == (reproduced.out / name).read_bytes(), name


def test_version() -> None:
    import aacas

    r = runner.invoke(app, ["--version"])
    assert r.exit_code == 0 and r.stdout.strip() == f"aacas {aacas.__version__}"
    p = subprocess.run(
        [sys.executable, "-m", "aacas", "--version"], capture_output=True, text=True, timeout=120
    )
    assert p.returncode == 0 and p.stdout.strip() == f"aacas {aacas.__version__}"


def test_list_fields_and_its_hidden_alias() -> None:
    r = runner.invoke(app, ["list-fields"])
    assert r.exit_code == 0 and "pursuers[0].lead" in r.stdout
    help_text = runner.invoke(app, ["--help"]).stdout
    commands = [line.split()[1] for line in help_text.splitlines() if line.startswith("│ ")]
    assert "list-fields" in commands and "fields" not in commands
    assert runner.invoke(app, ["fields"]).stdout == r.stdout


def test_resumed_finished_sweep_has_nothing_to_do(tmp_path: Path) -> None:
    args = ["sweep", str(_write(tmp_path, SWEEP)), "--out", str(tmp_path / "s.zarr")]
    assert runner.invoke(app, args).exit_code == 0
    r = runner.invoke(app, args)
    assert r.exit_code == 0, r.output
    assert "nothing to do: every tile of" in r.stdout
    assert "0/0" not in r.output and "episodes" not in r.stderr  # no empty progress bar


@pytest.fixture(scope="module")
def three_axes(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("plot")
    text = SWEEP.replace(
        "[[axes]]", '[[axes]]\nfield = "pursuer.heading"\nvalues = [0.0, 1.5]\n\n[[axes]]', 1
    )
    out = root / "s.nc"
    r = runner.invoke(app, ["sweep", str(_write(root, text)), "--out", str(out)])
    assert r.exit_code == 0, r.output
    return out


def test_plot_title_names_the_slice_and_the_rate(three_axes: Path, tmp_path: Path) -> None:
    ds = xr.open_dataset(three_axes, engine="h5netcdf")
    png = tmp_path / "m.png"
    args = ["plot", str(three_axes), "--x", "pursuer_x", "--y", "pursuer_y", "--out", str(png)]
    r = runner.invoke(app, [*args, "--where", "pursuer_heading=1.2"])
    assert r.exit_code == 0, r.output
    part = ds["outcome"].sel(pursuer_heading=1.5)
    rate = float((part != 0).mean()) * 100
    assert "demo: pursuer_heading = 1.5 (nearest to 1.2)" in r.stdout
    assert f"{rate:.2f} % success of 30 episodes" in r.stdout and png.stat().st_size > 5000
    r = runner.invoke(app, args)
    assert "averaged over pursuer_heading" in r.stdout


@pytest.mark.parametrize("var", ["min_separation", "collision_time", "outcome", "collided"])
def test_plot_variables(three_axes: Path, tmp_path: Path, var: str) -> None:
    png = tmp_path / f"{var}.png"
    args = ["plot", str(three_axes), "--x", "pursuer_x", "--y", "pursuer_y", "--out", str(png)]
    r = runner.invoke(app, [*args, "--var", var, "--where", "pursuer_heading=0", "--y-down"])
    assert r.exit_code == 0, r.output
    assert png.stat().st_size > 5000


def test_plot_bad_variable_and_outcome_needing_a_slice(three_axes: Path) -> None:
    args = ["plot", str(three_axes), "--x", "pursuer_x", "--y", "pursuer_y"]
    r = runner.invoke(app, [*args, "--var", "steps"])
    assert r.exit_code == 2 and "--var steps: choose from collided, outcome" in r.stderr
    r = runner.invoke(app, [*args, "--var", "outcome"])
    assert r.exit_code == 2 and "select pursuer_heading with where/--where" in r.stderr


def test_plot_names_a_misspelt_axis_with_the_axes_and_the_nearest(
    three_axes: Path, tmp_path: Path
) -> None:
    png = tmp_path / "m.png"
    r = runner.invoke(
        app, ["plot", str(three_axes), "--x", "pursuer_x", "--y", "pursuer_yy", "--out", str(png)]
    )
    assert r.exit_code == 2, r.output
    assert r.stderr.strip() == (
        "error: --y pursuer_yy: not an axis of the result (grid axes: pursuer_heading, "
        "pursuer_x, pursuer_y) (did you mean pursuer_y?)"
    )
    one = tmp_path / "one.nc"
    text = 'preset = "paper-v1"\n[scenario]\nt_max = 0.2\n'
    text += '[[axes]]\nfield = "pursuer.x"\nlinspace = [0, 20, 3]\n'
    r = runner.invoke(app, ["sweep", str(_write(tmp_path, text)), "--out", str(one)])
    assert r.exit_code == 0, r.output
    r = runner.invoke(app, ["plot", str(one), "--x", "pursuer_x", "--y", "pursuer_y"])
    assert r.exit_code == 2, r.output
    assert r.stderr.startswith("error: --y pursuer_y: not an axis of the result (grid axes: ")
    assert not png.exists() and "Traceback" not in r.output


def test_a_where_value_halfway_between_two_grid_values_is_refused(
    three_axes: Path, tmp_path: Path
) -> None:
    png = tmp_path / "m.png"
    args = ["plot", str(three_axes), "--x", "pursuer_x", "--y", "pursuer_y", "--out", str(png)]
    r = runner.invoke(app, [*args, "--where", "pursuer_heading=0.75"])
    assert r.exit_code == 2, r.output
    assert r.stderr.strip() == (
        "error: pursuer_heading = 0.75 is halfway between 0 and 1.5; give one of them"
    )
    assert not png.exists()
    r = runner.invoke(app, [*args, "--where", "pursuer_heading=0.7500001"])  # not a tie
    assert r.exit_code == 0 and "pursuer_heading = 1.5 (nearest to 0.75)" in r.stdout, r.output


def _rate_cells(ds: xr.Dataset, by: str | None) -> list[list[str]]:
    """Every cell the rates table of ``by`` should show, as text."""
    from aacas.cli.summary import _cells
    from aacas.sweeps.analysis import rate_table

    return [[str(r["label"]), *_cells(r)] for r in rate_table(ds, by)]


def test_sweep_prints_a_short_summary_and_breakdowns_on_request(tmp_path: Path) -> None:
    cfg = _write(tmp_path, SWEEP)
    r = runner.invoke(app, ["sweep", str(cfg), "--out", str(tmp_path / "a.nc")])
    assert r.exit_code == 0, r.output
    ds = xr.open_dataset(tmp_path / "a.nc", engine="h5netcdf")
    _, n, rate, interval, collisions, goals, timeouts = _rate_cells(ds, None)[0]
    lines = r.stdout.strip().splitlines()
    assert lines[0] == (
        f"demo: 30 episodes, {rate} % success (95 % Wilson {interval}); "
        f"{collisions} collisions, {goals} goals, {timeouts} time-outs"
    )
    assert lines[1:] == [f"wrote {tmp_path / 'a.nc'}"]  # no table by the first axis
    r = runner.invoke(
        app, ["sweep", str(cfg), "--out", str(tmp_path / "b.nc"), "--by", "pursuer_y"]
    )
    assert r.exit_code == 0, r.output
    assert "by pursuer_y" in r.stdout and "by pursuer_x" not in r.stdout
    for row in _rate_cells(ds, "pursuer_y"):
        assert any(line.split() == row for line in r.stdout.splitlines()), row


def test_sweep_by_an_unknown_axis_fails_before_running(tmp_path: Path) -> None:
    out = tmp_path / "s.zarr"
    r = runner.invoke(app, ["sweep", str(_write(tmp_path, SWEEP)), "--out", str(out), "--by", "x"])
    assert r.exit_code == 2 and "--by x: not an axis of this sweep" in r.stderr
    assert not out.exists()
    r = runner.invoke(app, ["sweep", str(_write(tmp_path, SWEEP)), "--format", "xml"])
    assert r.exit_code == 2 and "--format xml: choose from table, csv, json" in r.stderr


@pytest.fixture(scope="module")
def small_store(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("formats")
    out = root / "s.zarr"
    r = runner.invoke(app, ["sweep", str(_write(root, SWEEP)), "--out", str(out)])
    assert r.exit_code == 0, r.output
    return out


def _expected_records(ds: xr.Dataset, by: list[str]) -> list[dict[str, object]]:
    from aacas.sweeps.analysis import rate_table

    out = []
    for group in [None, *by]:
        for r in rate_table(ds, group):
            out.append(
                {
                    "by": group,
                    "label": r["label"],
                    "episodes": r["episodes"],
                    "successes": r["successes"],
                    "success_rate": r["rate"],
                    "wilson_low": r["low"],
                    "wilson_high": r["high"],
                    "collisions": r["collisions"],
                    "goals": r["goals"],
                    "timeouts": r["timeouts"],
                }
            )
    return out


def test_summary_json_and_csv_are_data_only(small_store: Path, tmp_path: Path) -> None:
    import csv
    import io
    import json

    ds = xr.open_zarr(small_store).load()
    by = ["--by", "pursuer_x", "--by", "pursuer_y"]
    expected = _expected_records(ds, ["pursuer_x", "pursuer_y"])
    assert len(expected) == 1 + 6 + 5
    r = runner.invoke(app, ["summary", str(small_store), *by, "--format", "json"])
    assert r.exit_code == 0, r.output
    assert json.loads(r.stdout) == expected
    r = runner.invoke(app, ["summary", str(small_store), *by, "--format", "csv"])
    assert r.exit_code == 0, r.output
    rows = list(csv.DictReader(io.StringIO(r.stdout)))
    assert list(rows[0]) == list(expected[0])
    assert [row["label"] for row in rows] == [e["label"] for e in expected]
    assert [row["by"] for row in rows] == [e["by"] or "" for e in expected]
    for row, e in zip(rows, expected, strict=True):
        assert int(row["collisions"]) == e["collisions"] and int(row["goals"]) == e["goals"]
        assert float(row["wilson_low"]) == e["wilson_low"]
    # The sweep's closing table: the same records, and stdout holds nothing else.
    out = tmp_path / "again.nc"
    cfg = _write(tmp_path, SWEEP)
    r = runner.invoke(app, ["sweep", str(cfg), "--out", str(out), "--format", "json", *by])
    assert r.exit_code == 0, r.output
    assert json.loads(r.stdout) == expected and f"wrote {out}" in r.stderr


def _at_80_columns(monkeypatch: pytest.MonkeyPatch) -> None:
    """Every command module's console 80 columns wide."""
    from rich.console import Console

    import aacas.cli

    console = Console(width=80)
    modules = [m for n, m in sys.modules.items() if n == "aacas.cli" or n.startswith("aacas.cli.")]
    assert aacas.cli.common in modules
    for module in modules:
        if hasattr(module, "console"):
            monkeypatch.setattr(module, "console", console)


def test_summary_table_fits_80_columns(small_store: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    _at_80_columns(monkeypatch)
    ds = xr.open_zarr(small_store).load()
    r = runner.invoke(app, ["summary", str(small_store), "--by", "pursuer_x"])
    assert r.exit_code == 0, r.output
    lines = r.stdout.splitlines()
    assert max(len(line) for line in lines) <= 80
    assert "…" not in r.stdout
    for row in _rate_cells(ds, None) + _rate_cells(ds, "pursuer_x"):
        assert any(line.split() == row for line in lines), row


def test_wide_rates_use_a_narrow_layout_with_every_value(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import numpy as np

    _at_80_columns(monkeypatch)
    rng = np.random.default_rng(0)
    n = 1_200_000
    ds = xr.Dataset(
        {"outcome": (("sample",), rng.integers(0, 3, n).astype(np.int8))},
        coords={"pursuer_heading_offset": ("sample", rng.uniform(-0.123456, 0.567891, n))},
    )
    ds.to_netcdf(tmp_path / "big.nc", engine="h5netcdf")
    r = runner.invoke(app, ["summary", str(tmp_path / "big.nc"), "--by", "pursuer_heading_offset"])
    assert r.exit_code == 0, r.output
    assert "…" not in r.stdout
    rows = _rate_cells(ds, None) + _rate_cells(ds, "pursuer_heading_offset")
    assert len(rows) == 11
    for label, *values in rows:
        line = next(line for line in r.stdout.splitlines() if f" {label}: " in line)
        n_, rate, interval, collisions, goals, timeouts = values
        assert f"{rate} % success of {n_} (95 % Wilson {interval})" in line
        assert f"{collisions} collisions, {goals} goals, {timeouts} time-outs" in line


def test_plot_of_samples_chooses_its_bins_from_the_sample_count(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Without --bins, a map of 4,096 samples has 20 x 20 bins (about 10 samples each)."""
    import numpy as np

    import aacas.cli.plot as cli_plot

    rng = np.random.default_rng(1)
    n = 4096
    ds = xr.Dataset(
        {"outcome": (("sample",), rng.integers(0, 3, n).astype(np.int8))},
        coords={
            "pursuer_x": ("sample", rng.uniform(0, 20, n)),
            "pursuer_y": ("sample", rng.uniform(-10, 10, n)),
        },
    )
    ds.to_netcdf(tmp_path / "s.nc", engine="h5netcdf")
    drawn: list[Any] = []
    monkeypatch.setattr(cli_plot, "_save_figure", lambda fig, out, *a, **k: drawn.append(fig))
    for extra, bins in (([], 20), (["--bins", "8"], 8)):
        args = ["plot", str(tmp_path / "s.nc"), "--x", "pursuer_x", "--y", "pursuer_y"]
        r = runner.invoke(app, [*args, "--out", str(tmp_path / "m.png"), *extra])
        assert r.exit_code == 0, r.output
        mesh = next(c for c in drawn[-1].axes[0].collections if hasattr(c, "get_array"))
        assert mesh.get_array().shape == (bins, bins), (extra, mesh.get_array().shape)


def test_fields_plot_writes_a_small_png(tmp_path: Path) -> None:
    out = tmp_path / "fields.png"
    args = ["fields-plot", "--out", str(out), "--r-safe", "3", "--direction", "ccw"]
    r = runner.invoke(app, args)
    assert r.exit_code == 0, r.output
    assert r.stdout.strip() == f"wrote {out}"
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and 20_000 < out.stat().st_size < 150_000
    for args, needle in [
        (["--direction", "up"], "--direction up: choose from cw, ccw"),
        (["--r-safe", "0"], "--r-safe 0: must be a positive"),
        (["--k-conv", "-1"], "--k-conv -1: must be zero or positive"),
    ]:
        r = runner.invoke(app, ["fields-plot", "--out", str(tmp_path / "x.png"), *args])
        assert r.exit_code == 2 and needle in r.stderr, r.output


# ---- one atomic write ---------------------------------------------------------------------


def _half_then_fail(error: BaseException) -> Callable[[Path], None]:
    """A writer that writes part of its file, then fails with ``error``."""

    def write(tmp: Path) -> None:
        tmp.write_bytes(b"half a file")
        raise error

    return write


@pytest.mark.parametrize(
    "error",
    [OSError(errno.ENOSPC, "No space left on device"), KeyboardInterrupt(), ValueError("bug")],
)
def test_an_atomic_write_that_fails_midway_leaves_the_old_file(
    tmp_path: Path, error: BaseException
) -> None:
    from aacas.core.atomic import write_file

    out = tmp_path / "result.nc"
    out.write_bytes(b"the old file")
    if isinstance(error, OSError):
        with pytest.raises(ConfigError) as exc:
            write_file(out, _half_then_fail(error), "--out")
        assert str(exc.value) == f"--out {out}: cannot write it: No space left on device"
    else:
        with pytest.raises(type(error)):
            write_file(out, _half_then_fail(error))
    assert out.read_bytes() == b"the old file"
    assert [p.name for p in tmp_path.iterdir()] == ["result.nc"]  # no temporary left


def test_an_atomic_write_puts_a_normal_file_in_place(tmp_path: Path) -> None:
    from aacas.core.atomic import atomic_open, atomic_path, write_text

    seen: list[Path] = []
    old = os.umask(0o022)
    try:
        with atomic_path(tmp_path / "a.png") as tmp:
            seen.append(tmp)
            assert tmp.parent == tmp_path and tmp.name.startswith(".a.png.writing-")
            assert tmp.suffix == ".png"  # writers that pick a format by the suffix still do
            tmp.write_text("new")
        write_text(tmp_path / "b.txt", "text")
        with atomic_open(tmp_path / "c.csv", newline="") as fh:
            csv.writer(fh).writerow(["x", 1])
    finally:
        os.umask(old)
    assert not seen[0].exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.png", "b.txt", "c.csv"]
    for name in ("a.png", "b.txt", "c.csv"):
        assert stat.S_IMODE((tmp_path / name).stat().st_mode) == 0o644  # not mkstemp's 0600
    assert (tmp_path / "c.csv").read_bytes() == b"x,1\r\n"


def test_a_command_whose_write_fails_keeps_the_old_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from PIL import Image

    out = tmp_path / "fields.png"
    out.write_bytes(b"the old map")

    save = Image.Image.save

    def full_disk(self: Any, fp: Any, *args: Any, **kwargs: Any) -> None:
        if not isinstance(fp, str | os.PathLike):  # matplotlib's own PNG, in memory
            return save(self, fp, *args, **kwargs)
        Path(fp).write_bytes(b"\x89PNG half")
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(Image.Image, "save", full_disk)
    r = runner.invoke(app, ["fields-plot", "--out", str(out)])
    assert r.exit_code == 2
    assert r.stderr.strip() == f"error: --out {out}: cannot write it: No space left on device"
    assert out.read_bytes() == b"the old map"
    assert [p.name for p in tmp_path.iterdir()] == ["fields.png"]


def test_outputs_are_checked_before_any_work(tmp_path: Path) -> None:
    from aacas.core.atomic import check_output, check_output_file, check_output_folder

    plain = tmp_path / "plain"
    plain.write_text("x")
    cases: list[tuple[Callable[[Path, str], None], Path, str]] = [
        (check_output, tmp_path / "no" / "s.zarr", f"--out {tmp_path}/no/s.zarr: no such folder"),
        (check_output, plain / "s.zarr", f"--out {plain}/s.zarr: {plain} is a file, not a folder"),
        (check_output_file, tmp_path, f"--out {tmp_path}: a folder, not a file"),
        (check_output_folder, plain, f"--out {plain}: a file, not a folder"),
    ]
    for check, path, message in cases:
        with pytest.raises(ConfigError) as exc:
            check(path, "--out")
        assert str(exc.value).startswith(message), exc.value
    check_output_folder(tmp_path / "new", "--out")  # to be made: fine
    r = runner.invoke(app, ["study", "robustness", "--out", str(plain)])
    assert r.exit_code == 2 and r.stderr.strip() == f"error: --out {plain}: a file, not a folder"


# ---- one result opener ----------------------------------------------------------------------


def test_a_wrong_result_is_named_with_its_cause(tmp_path: Path) -> None:
    import json

    import numpy as np

    from aacas.sweeps.results import open_result
    from aacas.sweeps.store import MANIFEST, SweepStore
    from aacas.sweeps.sweep import SweepConfig

    folder_nc = tmp_path / "folder.nc"
    folder_nc.mkdir()
    (tmp_path / "text.nc").write_text("not NetCDF")
    (tmp_path / "empty.nc").write_bytes(b"")
    (tmp_path / "classic.nc").write_bytes(b"CDF\x01" + bytes(28))
    (tmp_path / "plain").mkdir()
    cfg = SweepConfig.from_toml(_write(tmp_path, SWEEP))
    # A store and a .nc file written with a user's component whose module is gone now.
    gone = cfg.model_dump_json().replace('"kind":"aacas"', '"kind":"gone_module_xyz:Evader"')
    SweepStore.create_or_resume(tmp_path / "gone.zarr", cfg, 10).close()
    manifest = json.loads((tmp_path / "gone.zarr" / MANIFEST).read_text())
    manifest["config"] = gone
    (tmp_path / "gone.zarr" / MANIFEST).write_text(json.dumps(manifest))
    ds = xr.Dataset({"outcome": (("pursuer_x",), np.zeros(3, np.int8))}, attrs={"config": gone})
    ds.to_netcdf(tmp_path / "gone.nc", engine="h5netcdf")
    xr.Dataset({"unavoidable": (("x",), np.zeros(2, bool))}).to_netcdf(
        tmp_path / "reach.nc", engine="h5netcdf"
    )
    module = "written with the component 'gone_module_xyz:Evader', whose module 'gone_module_xyz'"
    cases = {
        "missing.zarr": "no such store or file: {p}",
        "folder.nc": "{p}: a folder, not a netCDF file (and not an aacas sweep store",
        "text.nc": "{p} is not a NetCDF file (no HDF5 signature)",
        "empty.nc": "{p} is not a NetCDF file (an empty file)",
        "classic.nc": "{p} is not a NetCDF file (a classic netCDF-3 file",
        "plain": "{p} is not an aacas sweep store (no zarr.json)",
        "sweep.toml": "{p} is not an aacas sweep store (a file, not a folder)",
        "gone.zarr": "{p}: " + module + " cannot be imported now (ModuleNotFoundError",
        "reach.nc": "{p} is a netCDF file but not an aacas sweep result (no outcome)",
    }
    for name, message in cases.items():
        p = tmp_path / name
        with pytest.raises(ConfigError) as exc:
            open_result(p)
        assert str(exc.value).startswith(message.format(p=p)), exc.value
        png = str(tmp_path / "m.png")
        for command in (
            ["summary", str(p)],
            ["plot", str(p), "--x", "a", "--y", "b", "--out", png],
        ):
            r = runner.invoke(app, command)
            lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
            assert r.exit_code == 2 and len(lines) == 1, (command, r.output)
            assert message.format(p=p) in lines[0]
    # A .nc file's config is read when a command needs it: report and replay say why not.
    gone_nc = tmp_path / "gone.nc"
    message = f"{gone_nc}: {module} cannot be imported now (ModuleNotFoundError"
    with pytest.raises(ConfigError, match=re.escape(message)):
        open_result(gone_nc).sweep_config()
    for command in (
        ["report", str(gone_nc), "--out", str(tmp_path / "r.html")],
        ["replay", str(gone_nc), "--cell", "pursuer_x=0", "--out", str(tmp_path / "r")],
    ):
        r = runner.invoke(app, command)
        lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
        assert r.exit_code == 2 and len(lines) == 1 and message in lines[0], r.output
    r = runner.invoke(app, ["summary", str(gone_nc)])
    assert r.exit_code == 0 and "3 of 3 episodes computed" in r.stdout, r.output
    ds.attrs["config"] = cfg.model_dump_json()
    ds.to_netcdf(tmp_path / "fine.nc", engine="h5netcdf")
    r = runner.invoke(app, ["verify", str(tmp_path / "fine.nc")])
    assert r.exit_code == 2 and "a netCDF file has no tiles or checksums" in r.stderr
    opened = open_result(tmp_path / "fine.nc")
    assert (opened.kind, opened.store, opened.config) == ("sweep", None, cfg)
    opened.close()
