"""Reading a result block by block: the same rates as in memory, never more than a budget."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import xarray as xr
from typer.testing import CliRunner

from aacas.cli import app
from aacas.sweeps import reading
from aacas.sweeps.analysis import rate_table

runner = CliRunner()


def _result(seed: int = 3) -> xr.Dataset:
    """A synthetic result: two grid dims and samples, some cells not computed (-1)."""
    rng = np.random.default_rng(seed)
    outcome = rng.integers(-1, 3, size=(5, 7, 11)).astype(np.int8)
    return xr.Dataset(
        {"outcome": (("a", "b", "sample"), outcome)},
        coords={
            "a": np.linspace(0.0, 1.0, 5),
            "b": [f"v{i}" for i in range(7)],
            "speed": ("sample", rng.uniform(1.0, 3.0, 11)),
        },
    )


@pytest.mark.parametrize("budget", [1, 5, 13, 77, 10**9])
@pytest.mark.parametrize("by", [None, "a", "b", "speed"])
def test_rates_in_blocks_equal_the_rates_in_memory(budget: int, by: str | None) -> None:
    ds = _result()
    assert reading.rate_table(ds, by, bins=4, budget=budget) == rate_table(ds, by, bins=4)


@pytest.mark.parametrize("budget", [1, 6, 40, 385, 10**9])
def test_regions_cover_the_array_once_within_the_budget(budget: int) -> None:
    da = _result()["outcome"].chunk({"a": 2, "b": 3, "sample": 11})
    seen = np.zeros(da.shape, int)
    for region in reading.regions(da, budget):
        size = int(np.prod([s.stop - s.start for s in region]))
        assert size * da.dtype.itemsize <= max(budget, 1)
        # Inside one chunk: no region straddles a chunk boundary.
        for s, c in zip(region, (2, 3, 11), strict=True):
            assert s.start // c == (s.stop - 1) // c
        seen[region] += 1
    assert (seen == 1).all()


def test_a_bad_budget_is_refused() -> None:
    with pytest.raises(ValueError, match="budget"):
        list(reading.regions(_result()["outcome"], 0))


@pytest.fixture(scope="module")
def store(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("reading")
    config = folder / "s.toml"
    config.write_text(
        'preset = "paper-v1"\nname = "blocks"\n[scenario]\nt_max = 0.3\n'
        '[[axes]]\nfield = "pursuer.x"\nlinspace = [0.0, 20.0, 9]\n'
        '[[axes]]\nfield = "pursuer.y"\nlinspace = [-10.0, 10.0, 8]\n'
    )
    out = folder / "s.zarr"
    r = runner.invoke(
        app, ["sweep", str(config), "--out", str(out), "--tile-size", "16", "--engine", "numpy"]
    )
    assert r.exit_code == 0, r.output
    return out


def test_summary_reads_the_store_per_chunk(store: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    whole = runner.invoke(app, ["summary", str(store), "--by", "pursuer_x", "--format", "json"])
    assert whole.exit_code == 0, whole.output
    sizes: list[int] = []
    real = reading._multi_blocks

    def spy(ds: xr.Dataset, names: list[str], budget: int | None = None):  # type: ignore[no-untyped-def]
        for region, block in real(ds, names, budget):
            sizes.append(sum(v.nbytes for v in block.values()))
            yield region, block

    monkeypatch.setattr(reading, "_multi_blocks", spy)
    monkeypatch.setattr(reading, "DEFAULT_BUDGET", 8)
    small = runner.invoke(app, ["summary", str(store), "--by", "pursuer_x", "--format", "json"])
    assert small.exit_code == 0, small.output
    assert small.stdout == whole.stdout
    assert sizes and max(sizes) <= 8
    assert sum(sizes) == 3 * 72  # the title's count, the overall row and --by: 72 cells each


def test_summary_of_a_store_equals_the_loaded_result(store: Path) -> None:
    ds = xr.open_zarr(str(store), chunks=None)
    loaded = ds.load()
    for by in (None, "pursuer_x", "pursuer_y"):
        assert reading.rate_table(ds, by, budget=10) == rate_table(loaded, by)


def test_plot_reads_through_dask_chunks(store: Path, tmp_path: Path) -> None:
    lazy = reading.lazy_variables(xr.open_zarr(str(store), chunks=None), ["outcome", "collided"])
    assert lazy["outcome"].chunks is not None  # Dask: computed chunk by chunk
    assert set(lazy.data_vars) == {"outcome", "collided"}
    tiles = xr.open_zarr(str(store))["outcome"].chunks
    assert lazy["outcome"].chunks == tiles
    out = tmp_path / "m.png"
    r = runner.invoke(
        app, ["plot", str(store), "--x", "pursuer_x", "--y", "pursuer_y", "--out", str(out)]
    )
    assert r.exit_code == 0, r.output
    assert out.stat().st_size > 0


def _with_metrics(seed: int = 5) -> xr.Dataset:
    """A synthetic result with the DAA metrics and ties (many equal end times)."""
    ds = _result(seed)
    rng = np.random.default_rng(seed)
    shape = ds["outcome"].shape
    lowc = np.where(rng.random(shape) < 0.4, rng.uniform(0, 3, shape), np.nan)
    ends = np.where(rng.random(shape) < 0.5, 15.0, rng.uniform(0, 15, shape))
    dims = ds["outcome"].dims
    return ds.assign(
        lowc_time=(dims, lowc),
        near_collisions=(dims, rng.integers(0, 3, shape).astype(np.int32)),
        min_separation=(dims, rng.normal(3.0, 1.0, shape)),
        end_time=(dims, ends),
    )


@pytest.mark.parametrize("budget", [1, 24, 333, 10**9])
@pytest.mark.parametrize("by", [None, "a", "speed"])
def test_event_rates_in_blocks_equal_the_rates_in_memory(budget: int, by: str | None) -> None:
    ds = _with_metrics()
    blocks = reading.rate_table(ds, by, bins=3, budget=budget)
    assert blocks == rate_table(ds, by, bins=3)
    assert "lowc" in blocks[0] and "nmac_high" in blocks[0]


@pytest.mark.parametrize("budget", [64, 10**9])
@pytest.mark.parametrize("collect", [3, 1 << 20])
def test_statistics_in_blocks_are_exact(
    budget: int, collect: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    from aacas.sweeps.analysis import rates, statistics

    monkeypatch.setattr(reading, "_COLLECT", collect)  # force the histogram passes
    ds = _with_metrics()
    got = reading.statistics(ds, budget=budget)
    want = statistics(ds)
    assert [r["variable"] for r in got] == [r["variable"] for r in want]
    for g, w in zip(got, want, strict=True):
        assert g["values"] == w["values"] and g["units"] == w["units"]
        for k in ("mean", "p5", "p50", "p95"):
            assert g[k] == pytest.approx(w[k], rel=1e-12, abs=1e-12), (g["variable"], k)
    assert reading.rates(ds, budget=budget) == rates(ds)
