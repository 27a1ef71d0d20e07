"""``aacas replay``: the nearest cell, its scenario, the same outcome, drawings and animations."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import xarray as xr
from typer.testing import CliRunner

import aacas
from aacas.cli import app
from aacas.core.errors import ConfigError
from aacas.outputs.replay import cell_scenario, parse_cell, pick_cell, replay
from aacas.sweeps.sweep import Axis, SweepConfig
from conftest import demo_store

runner = CliRunner()


@pytest.fixture(scope="module")
def grid() -> tuple[SweepConfig, xr.Dataset]:
    """Two variants over a 6 x 5 pursuer grid."""
    cfg = aacas.experiments.position_test(("original", "both"), n=6)
    return cfg, aacas.run_sweep(cfg)


@pytest.fixture(scope="module")
def store(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return demo_store(
        tmp_path_factory.mktemp("replay"),
        '[[axes]]\nfield = "pursuer.x"\nlinspace = [0, 20, 6]\n'
        '[[axes]]\nfield = "pursuer.y"\nlinspace = [-10, 10, 5]\n',
    )


def test_parse_cell() -> None:
    assert parse_cell(["a=1,b=x", "c=-2.5"]) == {"a": "1", "b": "x", "c": "-2.5"}
    with pytest.raises(ConfigError, match="AXIS=VALUE"):
        parse_cell(["a"])


def test_pick_cell_nearest_numeric_and_exact_categorical(
    grid: tuple[SweepConfig, xr.Dataset],
) -> None:
    _, ds = grid
    cell = pick_cell(ds, {"variant": "both", "pursuer_x": "6.1", "pursuer_y": "-2.1"})
    assert cell.index == {"variant": 1, "pursuer_x": 2, "pursuer_y": 2}
    assert cell.values == {"variant": "both", "pursuer_x": 8.0, "pursuer_y": -2.0}
    text = cell.describe()
    assert (
        text == "variant = both, pursuer_x = 8 (nearest to 6.1), pursuer_y = -2 (nearest to -2.1)"
    )
    with pytest.raises(ConfigError, match="missing: variant"):
        pick_cell(ds, {"pursuer_x": "1", "pursuer_y": "1"})
    with pytest.raises(ConfigError, match="not a value of the axis"):
        pick_cell(ds, {"variant": "best", "pursuer_x": "1", "pursuer_y": "1"})
    with pytest.raises(ConfigError, match="not an axis of this sweep"):
        pick_cell(ds, {"variant": "both", "pursuer_x": "1", "pursuer_y": "1", "u": "2"})
    with pytest.raises(ConfigError, match="expects a number"):
        pick_cell(ds, {"variant": "both", "pursuer_x": "far", "pursuer_y": "1"})
    with pytest.raises(ConfigError, match="pursuer_x = 2 is halfway between 0 and 4; give"):
        pick_cell(ds, {"variant": "both", "pursuer_x": "2", "pursuer_y": "1"})


def test_replay_refuses_a_cell_halfway_between_two_grid_values(store: Path, tmp_path: Path) -> None:
    out = tmp_path / "r"
    r = runner.invoke(
        app, ["replay", str(store), "--cell", "pursuer_x=2,pursuer_y=0", "--out", str(out)]
    )
    assert r.exit_code == 2, r.output
    assert r.stderr.strip() == (
        "error: --cell pursuer_x = 2 is halfway between 0 and 4; give one of them"
    )
    assert not out.exists()


def test_every_cell_replays_to_its_stored_outcome(grid: tuple[SweepConfig, xr.Dataset]) -> None:
    cfg, ds = grid
    for v in ds["variant"].values:
        for x in ds["pursuer_x"].values:
            for y in ds["pursuer_y"].values[:3]:  # the grid is mirror symmetric in y
                r = replay(cfg, ds, {"variant": str(v), "pursuer_x": str(x), "pursuer_y": str(y)})
                assert r.matches, (v, x, y, r.outcome, r.stored)
                assert r.scenario.evader.variant == v and r.scenario.pursuer.x == x


def test_cell_scenario_sets_also_fields() -> None:
    cfg = SweepConfig(
        scenario=aacas.preset("paper-v2", evader__variant="both"),
        axes=[
            Axis(field="evader.u_max", name="u_max", values=[0.5, 2.0], also=["pursuer.u_max"]),
            Axis(field="pursuer.x", linspace=(0, 10, 3)),
        ],
    )
    ds = aacas.run_sweep(cfg)
    cell = pick_cell(ds, {"u_max": "1.9", "pursuer_x": "5"})
    scenario = cell_scenario(cfg, cell)
    assert scenario.evader.u_max == 2.0 and scenario.pursuer.u_max == 2.0
    assert scenario.pursuer.x == 5.0
    r = replay(cfg, ds, {"u_max": "2", "pursuer_x": "10"})
    assert r.matches


def test_a_sampled_sweep_replays_by_sample_index() -> None:
    cfg = SweepConfig.from_dict(
        {
            "preset": "paper-v1",
            "sampling": {"method": "sobol", "n": 8, "seed": 3},
            "axes": [
                {"field": "pursuer.x", "range": [0, 20]},
                {"field": "pursuer.y", "range": [-10, 10]},
            ],
        }
    )
    ds = aacas.run_sweep(cfg)
    for i in range(8):
        r = replay(cfg, ds, {"sample": str(i)})
        assert r.matches and r.scenario.pursuer.x == pytest.approx(float(ds["pursuer_x"][i]))
    with pytest.raises(ConfigError, match="out of range 0-7"):
        pick_cell(ds, {"sample": "8"})


def test_replay_command_draws_and_animates(store: Path, tmp_path: Path) -> None:
    from PIL import Image

    gif = tmp_path / "a.gif"
    r = runner.invoke(
        app,
        [
            "replay",
            str(store),
            "--cell",
            "pursuer_x=4.3,pursuer_y=0.2",
            "--out",
            str(tmp_path / "d"),
            "--gif",
            str(gif),
        ],
    )
    assert r.exit_code == 0, r.output
    assert "cell: pursuer_x = 4 (nearest to 4.3), pursuer_y = 0 (nearest to 0.2)" in r.stdout
    assert "replayed: collision after 0.31 s (as stored)" in r.stdout
    assert (tmp_path / "d" / "trajectory.png").stat().st_size > 5000
    assert '"x": 4.0' in (tmp_path / "d" / "scenario.json").read_text()
    with Image.open(gif) as im:
        assert 2 <= im.n_frames <= 150


def test_replay_titles_name_the_sweep_and_the_cell(
    store: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The PNG's and the animation's titles name the sweep and the cell's values."""
    import aacas.outputs.replay as rep

    titles: list[str] = []
    real_draw = rep.draw

    def draw(*args: object, **kwargs: object) -> object:
        titles.append(str(args[3] if len(args) > 3 else kwargs["title"]))
        return real_draw(*args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(rep, "draw", draw)
    import aacas.plots

    real = aacas.plots.animation

    def animation(*args: object, **kwargs: object) -> object:
        titles.append(str(kwargs["title"]))
        return real(*args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(aacas.plots, "animation", animation)
    cell = "pursuer_x=4.3,pursuer_y=0.2"
    args = ["replay", str(store), "--cell", cell, "--out", str(tmp_path / "d")]
    r = runner.invoke(app, [*args, "--gif", str(tmp_path / "a.gif")])
    assert r.exit_code == 0, r.output
    assert len(titles) == 2, titles
    for title in titles:
        assert title.startswith("demo: pursuer_x = 4, pursuer_y = 0"), title
        assert "collision" in title, title


def test_replay_warns_when_the_outcome_differs(store: Path, tmp_path: Path) -> None:
    ds = xr.open_zarr(store).load()
    ds["outcome"][1, 2] = 1  # pursuer_x = 4, pursuer_y = 0 collides; pretend it did not
    nc = tmp_path / "tampered.nc"
    ds.to_netcdf(nc, engine="h5netcdf")
    args = ["replay", str(nc), "--cell", "pursuer_x=4,pursuer_y=0", "--out", str(tmp_path / "d")]
    r = runner.invoke(app, args)
    assert r.exit_code == 0
    assert "warning: replayed outcome collision differs from the stored goal" in r.stderr


def test_mp4_without_ffmpeg_is_one_line(
    store: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("PATH", str(tmp_path))  # no ffmpeg there
    mp4 = tmp_path / "a.mp4"
    r = runner.invoke(
        app, ["replay", str(store), "--cell", "pursuer_x=4,pursuer_y=0", "--mp4", str(mp4)]
    )
    assert r.exit_code == 2
    assert (
        r.stderr.strip() == f"error: --mp4 {mp4}: ffmpeg is not installed (not on PATH); use --gif"
    )


def test_mp4_with_ffmpeg(store: Path, tmp_path: Path) -> None:
    import shutil

    if shutil.which("ffmpeg") is None:
        pytest.skip("ffmpeg is not installed")
    mp4 = tmp_path / "a.mp4"
    args = ["replay", str(store), "--cell", "pursuer_x=4,pursuer_y=0", "--mp4", str(mp4)]
    r = runner.invoke(app, [*args, "--out", str(tmp_path / "d")])
    assert r.exit_code == 0, r.output
    assert mp4.stat().st_size > 1000


def test_simulate_mp4(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import shutil

    if shutil.which("ffmpeg") is None:
        pytest.skip("ffmpeg is not installed")
    mp4 = tmp_path / "ep.mp4"
    args = ["simulate", "--set", "pursuer.x=6", "--out", str(tmp_path / "ep"), "--mp4", str(mp4)]
    r = runner.invoke(app, args)
    assert r.exit_code == 0, r.output
    assert f"wrote {mp4} (" in r.stdout
    head = mp4.read_bytes()[:12]
    assert head[4:8] == b"ftyp" and int.from_bytes(head[:4], "big") >= 8  # an MP4's first box
    monkeypatch.setenv("PATH", str(tmp_path))  # no ffmpeg there
    other = tmp_path / "b.mp4"
    r = runner.invoke(app, ["simulate", "--out", str(tmp_path / "ep2"), "--mp4", str(other)])
    assert r.exit_code == 2
    assert (
        r.stderr.strip()
        == f"error: --mp4 {other}: ffmpeg is not installed (not on PATH); use --gif"
    )
    assert not (tmp_path / "ep2").exists() and not other.exists()


def test_simulate_gif(tmp_path: Path) -> None:
    from PIL import Image

    gif = tmp_path / "ep.gif"
    r = runner.invoke(
        app,
        ["simulate", "--set", "pursuer.x=6", "--out", str(tmp_path / "ep"), "--gif", str(gif)],
    )
    assert r.exit_code == 0, r.output
    steps = int(np.loadtxt(tmp_path / "ep" / "trajectory.csv", delimiter=",", skiprows=1).shape[0])
    with Image.open(gif) as im:
        assert im.n_frames == min(150, steps)
    frames = min(150, steps)  # progress while the frames are written (stderr not a terminal)
    assert f"{gif}: {frames}/{frames} frames done, 100 %" in r.stderr, r.stderr
    r = runner.invoke(app, ["simulate", "--gif", str(tmp_path / "x.png")])
    assert r.exit_code == 2 and "written as .gif or .mp4" in r.stderr
