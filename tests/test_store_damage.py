"""A damaged store is never read silently; verify names the damage, repair undoes it.

One small clean store is made once; each test damages a copy of it one way and runs
one reader on it: ``summary``, ``report``, ``replay`` (one line on stderr, exit 2),
``verify`` (names the damage, exit 1) or ``verify --repair`` (the store is then the
same, file for file, as the clean one).
"""

from __future__ import annotations

import json
import shutil
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
import xarray as xr
from typer.testing import CliRunner

from aacas.cli import app
from aacas.core.errors import AacasError
from aacas.sweeps.results import open_result
from aacas.sweeps.store import SweepStore

runner = CliRunner()

GRID = """
preset = "paper-v1"
name = "damage"
[scenario.evader]
variant = "both"
[[axes]]
field = "pursuer.x"
linspace = [0, 20, 6]
[[axes]]
field = "pursuer.y"
linspace = [-10, 10, 8]
"""
CELL = "pursuer_x=0,pursuer_y=-10"  # in tile 0


def _files(root: Path) -> dict[str, bytes]:
    return {
        str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()
    }


@pytest.fixture(scope="session")
def clean(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A clean store of 48 episodes in 6 tiles of 8, made once."""
    tmp = tmp_path_factory.mktemp("clean")
    cfg = tmp / "grid.toml"
    cfg.write_text(GRID)
    out = tmp / "clean.zarr"
    r = runner.invoke(app, ["sweep", str(cfg), "--out", str(out), "--tile-size", "12"])
    assert r.exit_code == 0, r.output
    return out


def _chunk(store: Path, name: str, tile: int) -> Path:
    return SweepStore.open(store).chunk_files(tile)[
        SweepStore.open(store).tile_variables.index(name)
    ]


def _garbage(f: Path) -> None:
    f.write_bytes(b"\x00garbage, not a chunk\xff" * 3)


def _truncate(f: Path) -> None:
    f.write_bytes(f.read_bytes()[:7])


def _swap(a: Path, b: Path) -> None:
    da, db = a.read_bytes(), b.read_bytes()
    assert da != db
    a.write_bytes(db)
    b.write_bytes(da)


def _edit_manifest(store: Path, **changes: object) -> None:
    f = store / "aacas.json"
    data = json.loads(f.read_text())
    data.update(changes)
    f.write_text(json.dumps(data))


#: Damage kind -> (what it does to a store, what verify prints about it).
DAMAGE: dict[str, tuple[Callable[[Path], None], str]] = {
    "garbage-chunk": (lambda s: _garbage(_chunk(s, "outcome", 1)), "damaged tile 1: outcome/c/1/0"),
    "truncated-chunk": (
        lambda s: _truncate(_chunk(s, "min_separation", 2)),
        "damaged tile 2: min_separation/c/2/0",
    ),
    "deleted-chunk": (lambda s: _chunk(s, "outcome", 1).unlink(), "damaged tile 1: outcome/c/1/0"),
    "swapped-chunks": (
        lambda s: _swap(_chunk(s, "outcome", 0), _chunk(s, "outcome", 1)),
        "damaged tile 0: outcome/c/0/0",
    ),
    "garbage-coordinate": (
        lambda s: _garbage(s / "pursuer_x" / "c" / "0"),
        "damaged coordinate pursuer_x/c/0: changed",
    ),
    "deleted-coordinate": (
        lambda s: (s / "pursuer_y" / "c" / "0").unlink(),
        "damaged coordinate pursuer_y/c/0: missing",
    ),
    "garbage-tile-done": (
        lambda s: _garbage(s / "tile_done" / "c" / "1"),
        "damaged tile 1: its tile_done flag",
    ),
    "garbage-metadata": (
        lambda s: _garbage(s / "zarr.json"),
        "damaged metadata zarr.json: changed",
    ),
    "garbage-array-metadata": (
        lambda s: _garbage(s / "outcome" / "zarr.json"),
        "damaged metadata outcome/zarr.json: changed",
    ),
    "garbage-checksums": (
        lambda s: _garbage(s / "tile_sha256" / "c" / "1" / "0" / "0"),
        "damaged tile 1: its checksums cannot be read",
    ),
}
#: Damage that cannot be repaired: the store's identity itself.
BROKEN: dict[str, tuple[Callable[[Path], None], str]] = {
    "zero-tiles": (lambda s: _edit_manifest(s, aacas_tile=[0, 0]), "aacas.json is damaged"),
    "empty-shape": (lambda s: _edit_manifest(s, aacas_shape=[0, 0]), "aacas.json is damaged"),
    "garbage-manifest": (lambda s: _garbage(s / "aacas.json"), "aacas.json is damaged"),
    "deleted-manifest": (lambda s: (s / "aacas.json").unlink(), "aacas.json is missing or damaged"),
}


def _damaged(tmp_path: Path, clean: Path, kind: str) -> Path:
    out = tmp_path / "run.zarr"
    shutil.copytree(clean, out)
    (DAMAGE | BROKEN)[kind][0](out)
    return out


def _one_error_line(r: object, *needles: str) -> str:
    code, stderr = r.exit_code, r.stderr  # type: ignore[attr-defined]
    assert code == 2, (code, r.output)  # type: ignore[attr-defined]
    assert "Traceback" not in stderr
    lines = [ln for ln in stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: "), stderr
    for needle in needles:
        assert needle in lines[0], (needle, lines[0])
    return lines[0]


READERS: dict[str, Callable[[Path, Path], list[str]]] = {
    "summary": lambda s, tmp: ["summary", str(s)],
    "report": lambda s, tmp: ["report", str(s), "--out", str(tmp / "r.html")],
    "replay": lambda s, tmp: ["replay", str(s), "--cell", CELL, "--out", str(tmp / "replay")],
    "plot": lambda s, tmp: [
        "plot",
        str(s),
        "--x",
        "pursuer_x",
        "--y",
        "pursuer_y",
        "--out",
        str(tmp / "m.png"),
    ],  # fmt: skip
}


def test_the_clean_store_reads(clean: Path, tmp_path: Path) -> None:
    for reader, args in READERS.items():
        r = runner.invoke(app, args(clean, tmp_path))
        assert r.exit_code == 0, (reader, r.output)
    r = runner.invoke(app, ["verify", str(clean)])
    assert r.exit_code == 0 and "all 6 finished tiles intact" in r.stdout, r.output


@pytest.mark.parametrize("reader", sorted(READERS))
@pytest.mark.parametrize("kind", sorted(DAMAGE))
def test_readers_refuse_a_damaged_store(
    clean: Path, tmp_path: Path, kind: str, reader: str
) -> None:
    out = _damaged(tmp_path, clean, kind)
    r = runner.invoke(app, READERS[reader](out, tmp_path))
    _one_error_line(r, str(out), "damaged", f"aacas verify {out} --repair")
    assert not (tmp_path / "r.html").exists() and not (tmp_path / "m.png").exists()


@pytest.mark.parametrize("reader", sorted(READERS))
@pytest.mark.parametrize("kind", sorted(BROKEN))
def test_readers_refuse_a_store_without_identity(
    clean: Path, tmp_path: Path, kind: str, reader: str
) -> None:
    out = _damaged(tmp_path, clean, kind)
    r = runner.invoke(app, READERS[reader](out, tmp_path))
    _one_error_line(r, str(out), BROKEN[kind][1])


@pytest.mark.parametrize("kind", sorted(DAMAGE))
def test_the_api_raises_a_store_error(clean: Path, tmp_path: Path, kind: str) -> None:
    out = _damaged(tmp_path, clean, kind)
    with pytest.raises(AacasError, match="damaged") as info:
        open_result(out).dataset()
    assert str(out) in str(info.value) and "--repair" in str(info.value)


@pytest.mark.parametrize("kind", sorted(DAMAGE))
def test_verify_names_the_damage(clean: Path, tmp_path: Path, kind: str) -> None:
    out = _damaged(tmp_path, clean, kind)
    r = runner.invoke(app, ["verify", str(out)])
    assert r.exit_code == 1, r.output
    assert DAMAGE[kind][1] in r.stdout, r.stdout
    assert "Traceback" not in r.output
    assert f"run 'aacas verify {out} --repair'" in r.stdout


@pytest.mark.parametrize("kind", sorted(DAMAGE))
def test_repair_restores_the_clean_store(clean: Path, tmp_path: Path, kind: str) -> None:
    out = _damaged(tmp_path, clean, kind)
    r = runner.invoke(app, ["verify", str(out), "--repair"])
    assert r.exit_code == 0, r.output
    assert _files(out) == _files(clean)
    assert runner.invoke(app, ["verify", str(out)]).exit_code == 0
    with xr.open_zarr(out) as a, xr.open_zarr(clean) as b:
        xr.testing.assert_identical(a.load(), b.load())


@pytest.mark.parametrize("repair", [False, True])
@pytest.mark.parametrize("kind", sorted(BROKEN))
def test_verify_says_what_cannot_be_repaired(
    clean: Path, tmp_path: Path, kind: str, repair: bool
) -> None:
    out = _damaged(tmp_path, clean, kind)
    before = _files(out)
    r = runner.invoke(app, ["verify", str(out), *(["--repair"] if repair else [])])
    _one_error_line(r, str(out), BROKEN[kind][1], "cannot be repaired")
    assert _files(out) == before


def test_several_damaged_tiles_are_named_in_one_line(clean: Path, tmp_path: Path) -> None:
    out = tmp_path / "run.zarr"
    shutil.copytree(clean, out)
    for tile in (0, 2, 3):
        _chunk(out, "steps", tile).unlink()
    r = runner.invoke(app, ["summary", str(out)])
    line = _one_error_line(r, "tiles 0, 2, 3")
    assert "steps/c/0/0" in line


def test_a_store_being_written_still_reads(clean: Path, tmp_path: Path) -> None:
    # Tiles not flagged yet are not checked: a running sweep's store reads.
    out = tmp_path / "run.zarr"
    shutil.copytree(clean, out)
    (out / "tile_done" / "c" / "3").unlink()
    for f in SweepStore.open(out).chunk_files(3):
        f.unlink()
    r = runner.invoke(app, ["summary", str(out)])
    assert r.exit_code == 0 and "40 of 48 episodes computed" in r.stdout, r.output


# ---- files that are not stores ---------------------------------------------------------------


def _reach_map(path: Path) -> None:
    """A reach map's shape (``aacas reach``): a sweep's grid, ``value`` and ``inside``."""
    from aacas.sweeps.sweep import SweepConfig, empty_dataset

    toml = path.with_suffix(".toml")
    toml.write_text(GRID)
    cfg = SweepConfig.from_toml(toml)
    ds = empty_dataset(cfg)
    ds["value"] = (list(cfg.dims), np.zeros(cfg.shape))
    ds["inside"] = (list(cfg.dims), np.ones(cfg.shape, bool))
    ds.to_netcdf(path, engine="h5netcdf")


@pytest.mark.parametrize("reader", ["report", "replay"])
def test_report_and_replay_refuse_what_is_not_a_result(tmp_path: Path, reader: str) -> None:
    fake = tmp_path / "fake.nc"
    fake.write_text("not netCDF")
    folder = tmp_path / "folder.nc"
    folder.mkdir()
    reach = tmp_path / "reach.nc"
    _reach_map(reach)
    for path, needle in [
        (fake, "is not a NetCDF file"),
        (folder, "a folder, not a netCDF file"),
        (reach, "not an aacas sweep result"),
    ]:
        r = runner.invoke(app, READERS[reader](path, tmp_path))
        _one_error_line(r, str(path), needle)


# ---- a store made before coordinates and flags had checksums ---------------------------------


def _older(tmp_path: Path, clean: Path) -> Path:
    out = tmp_path / "old.zarr"
    shutil.copytree(clean, out)
    f = out / "aacas.json"
    data = json.loads(f.read_text())
    del data["coordinate_sha256"], data["tile_done_sha256"]
    f.write_text(json.dumps(data))
    return out


def test_an_older_store_reads_and_verifies(clean: Path, tmp_path: Path) -> None:
    out = _older(tmp_path, clean)
    assert runner.invoke(app, ["summary", str(out)]).exit_code == 0
    assert runner.invoke(app, ["verify", str(out)]).exit_code == 0
    _garbage(out / "tile_done" / "c" / "2")  # its flags are decoded, and this one cannot be
    r = runner.invoke(app, ["summary", str(out)])
    _one_error_line(r, str(out), "tile 2: its tile_done flag (tile_done/c/2) is damaged")
    r = runner.invoke(app, ["verify", str(out), "--repair"])
    assert r.exit_code == 0 and "1 tiles recomputed" in r.stdout, r.output
    assert runner.invoke(app, ["verify", str(out)]).exit_code == 0
    assert _files(out) == _files(_older(tmp_path / "again", clean))


def test_a_resume_recomputes_a_tile_whose_flag_is_damaged(clean: Path, tmp_path: Path) -> None:
    out = _damaged(tmp_path, clean, "garbage-tile-done")
    cfg = clean.parent / "grid.toml"
    r = runner.invoke(app, ["sweep", str(cfg), "--out", str(out)])
    assert r.exit_code == 0 and "5 of 6 tiles already written" in r.output, r.output
    assert _files(out) == _files(clean)


@pytest.mark.parametrize("kind", ["garbage-chunk", "swapped-chunks", "garbage-coordinate"])
def test_running_the_sweep_again_does_not_print_a_damaged_stores_rates(
    clean: Path, tmp_path: Path, kind: str
) -> None:
    # The same sweep command on a finished store reads it back to print its rates:
    # a damaged one is refused as every other reader refuses it.
    out = _damaged(tmp_path, clean, kind)
    cfg = clean.parent / "grid.toml"
    r = runner.invoke(app, ["sweep", str(cfg), "--out", str(out)])
    _one_error_line(r, str(out), "is damaged", "--repair")
