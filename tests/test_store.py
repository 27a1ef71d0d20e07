"""Sweeps streamed to Zarr: equality with in-memory runs, resume after kill or Ctrl-C."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import xarray as xr
import zarr
from hypothesis import given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

import aacas
import aacas.engines.numpy
from aacas.cli import app
from aacas.sweeps.executors import InProcess, LocalProcesses
from aacas.sweeps.store import SweepStore
from aacas.sweeps.tiles import Tiling, tile_shape

runner = CliRunner()
VARIABLES = ("outcome", "collided", "steps", "end_time", "collision_time", "min_separation")

GRID = """
preset = "paper-v1"
name = "resume test"
[scenario.evader]
variant = "both"
[[axes]]
field = "pursuer.heading"
linspace = [-3.0, 3.0, 5]
[[axes]]
field = "pursuer.x"
linspace = [0, 20, 40]
[[axes]]
field = "pursuer.y"
linspace = [-10, 10, 50]
"""

SAMPLED = """
preset = "paper-v1"
name = "sampled"
[sampling]
method = "sobol"
n = 512
seed = 7
[[axes]]
field = "evader.variant"
name = "variant"
values = ["original", "both"]
[[axes]]
field = "pursuer.x"
range = [0, 20]
[[axes]]
field = "pursuer.y"
range = [-10, 10]
"""


def _write(tmp_path: Path, text: str, name: str) -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def _assert_same_results(a: xr.Dataset, b: xr.Dataset) -> None:
    for v in VARIABLES:
        assert np.array_equal(a[v].values, b[v].values, equal_nan=True), v


def _files(root: Path) -> dict[str, bytes]:
    return {
        str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()
    }


def test_tiling_covers_every_cell_once() -> None:
    shape = (5, 40, 50)
    tiling = Tiling(shape, tile_shape(shape, 500))
    assert tiling.block == (1, 10, 50)
    cells = np.concatenate([tiling.cells(t) for t in range(tiling.count)])
    assert np.array_equal(np.sort(cells), np.arange(np.prod(shape)))
    odd = Tiling((7, 3), tile_shape((7, 3), 6))
    assert sum(len(odd.cells(t)) for t in range(odd.count)) == 21


def test_store_equals_in_memory_run(tmp_path: Path) -> None:
    for text in (GRID, SAMPLED):
        cfg = aacas.SweepConfig.from_dict(__import__("tomllib").loads(text))
        store = SweepStore.create_or_resume(tmp_path / f"{cfg.name}.zarr", cfg, tile_size=700)
        assert store.run(LocalProcesses(2)) == store.tiling.count > 1
        ds = xr.open_zarr(store.path)
        _assert_same_results(ds.load(), aacas.run_sweep(cfg))
        assert int(ds["tile_done"].sum()) == store.tiling.count
        assert store.run() == 0  # nothing left to do


@pytest.mark.parametrize("engine", ["numpy", "numba"])
def test_tiles_split_over_cpus_in_this_process(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, engine: str
) -> None:
    # The CLI's default executor: this process, each tile over every CPU (threads for
    # the compiled engine, forked processes for numpy).
    import aacas.engines.compiled

    monkeypatch.setattr(aacas.engines.numpy, "MIN_EPISODES_PER_WORKER", 1)
    monkeypatch.setattr(aacas.engines.compiled, "MIN_EPISODES_PER_THREAD", 1)
    cfg = aacas.SweepConfig.from_dict(__import__("tomllib").loads(GRID))
    store = SweepStore.create_or_resume(tmp_path / "s.zarr", cfg, tile_size=700)
    assert store.run(InProcess(engine, workers=2)) == store.tiling.count > 1
    _assert_same_results(xr.open_zarr(store.path).load(), aacas.run_sweep(cfg, engine=engine))


def _sweep_cmd(cfg: Path, out: Path) -> list[str]:
    return [
        sys.executable,
        "-m",
        "aacas.cli",
        "sweep",
        str(cfg),
        "--out",
        str(out),
        "--tile-size",
        "500",
    ]


def _default_sigint() -> None:
    """In the child: Ctrl-C's default action, whatever the parent's (a background job's
    shell starts it ignored, and Python then never turns it into KeyboardInterrupt)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _wait_for_tiles(out: Path, k: int, proc: subprocess.Popen[bytes], limit: float = 60) -> int:
    start = time.monotonic()
    while time.monotonic() - start < limit:
        if (out / "tile_done").exists():
            try:
                done = int((zarr.open_array(str(out / "tile_done"), mode="r")[:] == 1).sum())
            except Exception:  # noqa: BLE001 - metadata may be mid-write
                done = 0
            if done >= k:
                return done
        if proc.poll() is not None:
            pytest.fail("the sweep finished before it could be interrupted")
        time.sleep(0.02)
    pytest.fail("no tiles were written in time")


@pytest.fixture(scope="module")
def reference_store(tmp_path_factory: pytest.TempPathFactory) -> Path:
    tmp = tmp_path_factory.mktemp("ref")
    cfg = _write(tmp, GRID, "grid.toml")
    out = tmp / "ref.zarr"
    subprocess.run(_sweep_cmd(cfg, out), check=True, capture_output=True)
    return out


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGINT])
def test_interrupted_sweep_resumes_to_the_same_store(
    tmp_path: Path, reference_store: Path, sig: signal.Signals
) -> None:
    cfg = _write(tmp_path, GRID, "grid.toml")
    out = tmp_path / "run.zarr"
    proc = subprocess.Popen(
        _sweep_cmd(cfg, out),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        preexec_fn=_default_sigint,
    )
    _wait_for_tiles(out, 3, proc)
    os.kill(proc.pid, sig)
    _, err = proc.communicate(timeout=60)
    done = SweepStore.open(out).done()
    assert 3 <= done.sum() < done.size, "interrupt landed after the end"
    if sig == signal.SIGINT:
        assert proc.returncode == 130
        assert b"run the same command to resume" in err
    else:
        assert proc.returncode == -signal.SIGKILL
    again = subprocess.run(_sweep_cmd(cfg, out), capture_output=True, text=True)
    assert again.returncode == 0, again.stderr
    assert "resuming" in again.stdout
    assert SweepStore.open(out).done().all()
    assert _files(out) == _files(reference_store)  # bit for bit, metadata included


def test_ctrl_c_while_the_numpy_engine_forks_keeps_written_tiles(tmp_path: Path) -> None:
    # Ctrl-C reaches the whole process group, the forked workers of a tile included:
    # the sweep still ends with one message, no traceback, and resumes.
    big = GRID.replace("linspace = [-3.0, 3.0, 5]", "linspace = [-3.0, 3.0, 10]")
    cfg = _write(tmp_path, big, "grid.toml")  # 20,000 episodes: 5 tiles of 4,096 or less
    out = tmp_path / "run.zarr"
    cmd = [*_sweep_cmd(cfg, out)[:-1], "4096", "--engine", "numpy"]
    proc = subprocess.Popen(
        cmd,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        start_new_session=True,
        preexec_fn=_default_sigint,
    )
    _wait_for_tiles(out, 1, proc)
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert b"Traceback" not in err and b"run the same command to resume" in err
    assert 1 <= SweepStore.open(out).done().sum() < 5
    again = subprocess.run(cmd, capture_output=True, text=True)
    assert again.returncode == 0, again.stderr
    assert SweepStore.open(out).done().all()


def test_resuming_with_another_config_is_refused(tmp_path: Path, reference_store: Path) -> None:
    cfg = _write(tmp_path, GRID.replace('variant = "both"', 'variant = "radius"'), "other.toml")
    r = runner.invoke(app, ["sweep", str(cfg), "--out", str(reference_store)])
    assert r.exit_code == 2
    assert "different config" in r.stderr


def test_dask_local_cluster_matches_in_process(tmp_path: Path) -> None:
    pytest.importorskip("distributed")
    cfg = _write(tmp_path, SAMPLED, "s.toml")
    r = runner.invoke(
        app,
        [
            "sweep",
            str(cfg),
            "--out",
            str(tmp_path / "d.zarr"),
            "--dask-local",
            "2",
            "--tile-size",
            "200",
        ],
    )
    assert r.exit_code == 0, r.output
    r = runner.invoke(
        app, ["sweep", str(cfg), "--out", str(tmp_path / "i.zarr"), "--tile-size", "200"]
    )
    assert r.exit_code == 0, r.output
    _assert_same_results(
        xr.open_zarr(tmp_path / "d.zarr").load(), xr.open_zarr(tmp_path / "i.zarr").load()
    )


def test_samples_are_seeded_and_in_range() -> None:
    import tomllib

    cfg = aacas.SweepConfig.from_dict(tomllib.loads(SAMPLED))
    a = cfg.samples()
    b = aacas.SweepConfig.from_dict(tomllib.loads(SAMPLED)).samples()
    assert np.array_equal(a["pursuer_x"], b["pursuer_x"])
    assert a["pursuer_x"].min() >= 0 and a["pursuer_x"].max() < 20
    other = aacas.SweepConfig.from_dict(tomllib.loads(SAMPLED.replace("seed = 7", "seed = 8")))
    assert not np.array_equal(a["pursuer_x"], other.samples()["pursuer_x"])
    for method in ("uniform", "halton"):
        c = aacas.SweepConfig.from_dict(
            tomllib.loads(SAMPLED.replace('method = "sobol"', f'method = "{method}"'))
        )
        assert c.samples()["pursuer_y"].shape == (512,)


@pytest.mark.parametrize(
    ("edit", "needle"),
    [
        (("range = [0, 20]", "range = [20, 0]"), "low < high"),
        (("n = 512", "n = 0"), "sampling.n"),
        (('method = "sobol"', 'method = "latin"'), "sampling.method"),
        (('[sampling]\nmethod = "sobol"\nn = 512\nseed = 7\n', ""), "range axes need a [sampling]"),
        (
            ('field = "pursuer.x"\nrange = [0, 20]', 'field = "evader.rules"\nrange = [0, 1]'),
            "cannot be sampled",
        ),
    ],
)
def test_bad_sampled_configs(tmp_path: Path, edit: tuple[str, str], needle: str) -> None:
    cfg = _write(tmp_path, SAMPLED.replace(*edit, 1), "bad.toml")
    r = runner.invoke(app, ["sweep", str(cfg), "--out", str(tmp_path / "x.zarr")])
    assert r.exit_code == 2, r.output
    assert needle in r.stderr, r.stderr


def test_summary_and_plot_of_a_sampled_store(tmp_path: Path) -> None:
    cfg = _write(tmp_path, SAMPLED, "s.toml")
    out = tmp_path / "s.zarr"
    assert runner.invoke(app, ["sweep", str(cfg), "--out", str(out)]).exit_code == 0
    r = runner.invoke(app, ["summary", str(out), "--by", "variant", "--by", "pursuer_x"])
    assert r.exit_code == 0, r.output
    assert "1,024 of 1,024 episodes" in r.stdout and "Wilson" in r.stdout
    png = tmp_path / "m.png"
    r = runner.invoke(
        app,
        [
            "plot",
            str(out),
            "--x",
            "pursuer_x",
            "--y",
            "pursuer_y",
            "--where",
            "variant=both",
            "--out",
            str(png),
            "--bins",
            "8",
        ],
    )
    assert r.exit_code == 0, r.output
    assert png.stat().st_size > 1000
    r = runner.invoke(app, ["plot", str(out), "--x", "pursuer_x", "--y", "nope"])
    assert r.exit_code == 2 and "nope" in r.stderr
    r = runner.invoke(app, ["summary", str(tmp_path / "missing.zarr")])
    assert r.exit_code == 2 and "no such store" in r.stderr


def test_missing_dask_says_how_to_install_and_writes_nothing(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setitem(sys.modules, "distributed", None)  # import now fails
    cfg = _write(tmp_path, SAMPLED, "s.toml")
    r = runner.invoke(
        app, ["sweep", str(cfg), "--out", str(tmp_path / "x.zarr"), "--dask-local", "2"]
    )
    assert r.exit_code == 2
    assert "pip install 'aacas[dask]'" in r.stderr
    assert not (tmp_path / "x.zarr").exists()


@settings(max_examples=60, deadline=None)
@given(
    st.lists(st.integers(1, 9), min_size=1, max_size=4),
    st.integers(1, 200),
)
def test_any_tiling_covers_every_cell_once(shape: list[int], size: int) -> None:
    tiling = Tiling(tuple(shape), tile_shape(tuple(shape), size))
    assert all(b <= n for b, n in zip(tiling.block, shape, strict=True))
    cells = np.concatenate([tiling.cells(t) for t in range(tiling.count)])
    assert np.array_equal(np.sort(cells), np.arange(int(np.prod(shape))))
    for t in range(tiling.count):
        block = [s.stop - s.start for s in tiling.region(t)]
        assert len(tiling.cells(t)) == int(np.prod(block))
    # A block holds at most tile_size cells unless one trailing row alone is larger.
    assert int(np.prod(tiling.block)) <= max(size, shape[-1])


def test_dask_scheduler_address(tmp_path: Path) -> None:
    distributed = pytest.importorskip("distributed")
    cfg = _write(tmp_path, SAMPLED.replace("n = 512", "n = 128"), "s.toml")
    with distributed.LocalCluster(
        n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster:
        r = runner.invoke(
            app,
            [
                "sweep",
                str(cfg),
                "--out",
                str(tmp_path / "a.zarr"),
                "--dask",
                cluster.scheduler_address,
                "--tile-size",
                "64",
            ],
        )
    assert r.exit_code == 0, r.output
    local = aacas.run_sweep(aacas.SweepConfig.from_toml(cfg))
    _assert_same_results(xr.open_zarr(tmp_path / "a.zarr").load(), local)


@pytest.mark.parametrize("sensor", ["sigma = 0.1", 'kind = "quantised"'])
def test_an_infinite_default_survives_the_store_and_the_netcdf_file(
    tmp_path: Path, sensor: str
) -> None:
    # A sensor's range defaults to inf: the store and the .nc file must read back, and
    # the same command must resume, not refuse, the store it wrote.
    text = f"""
[scenario]
t_max = 1.0
[scenario.evader.sensor]
{sensor}
[[axes]]
field = "pursuer.x"
values = [5.0, 10.0]
"""
    cfg = _write(tmp_path, text, "s.toml")
    for out in (tmp_path / "s.zarr", tmp_path / "s.nc"):
        r = runner.invoke(app, ["sweep", str(cfg), "--out", str(out), "--engine", "numpy"])
        assert r.exit_code == 0, r.output
        r = runner.invoke(app, ["summary", str(out)])
        assert r.exit_code == 0, r.output
    stored = SweepStore.open(tmp_path / "s.zarr").config
    assert stored.scenario.evader.sensor is not None
    assert stored.scenario.evader.sensor.range == float("inf")
    again = ["sweep", str(cfg), "--out", str(tmp_path / "s.zarr"), "--engine", "numpy"]
    r = runner.invoke(app, again)
    assert r.exit_code == 0, r.output
