"""Sweeps to a store under faults: killed parents, crashes, damage, rivals, full disks."""

from __future__ import annotations

import os
import resource
import shutil
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
import zarr
from typer.testing import CliRunner

import aacas
from aacas.cli import app
from aacas.core.errors import ConfigError
from aacas.sweeps.store import SweepStore

runner = CliRunner()

GRID = """
preset = "paper-v1"
name = "faults"
[scenario.evader]
variant = "both"
[[axes]]
field = "pursuer.heading"
linspace = [-3.0, 3.0, {headings}]
[[axes]]
field = "pursuer.x"
linspace = [0, 20, 20]
[[axes]]
field = "pursuer.y"
linspace = [-10, 10, 25]
"""


def _config(tmp_path: Path, headings: int = 4, name: str = "grid.toml") -> Path:
    p = tmp_path / name
    p.write_text(GRID.format(headings=headings))
    return p


def _cmd(cfg: Path, out: Path, *extra: str, tile_size: int = 250) -> list[str]:
    return [
        sys.executable,
        "-m",
        "aacas.cli",
        "sweep",
        str(cfg),
        "--out",
        str(out),
        "--tile-size",
        str(tile_size),
        *extra,
    ]


def _files(root: Path) -> dict[str, bytes]:
    return {
        str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()
    }


def _tiles_done(out: Path) -> int:
    try:
        return int((zarr.open_array(str(out / "tile_done"), mode="r")[:] == 1).sum())
    except Exception:  # noqa: BLE001 - not created yet, or metadata mid-write
        return 0


def _wait_for_tiles(out: Path, k: int, proc: subprocess.Popen[bytes], limit: float = 60) -> None:
    start = time.monotonic()
    while time.monotonic() - start < limit:
        if _tiles_done(out) >= k:
            return
        if proc.poll() is not None:
            pytest.fail("the sweep finished before it could be interrupted")
        time.sleep(0.02)
    pytest.fail("no tiles were written in time")


def _children(pid: int) -> list[int]:
    kids = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            kids.append(int(stat.parent.name))
    return kids


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"  # a zombie has ended; only its exit status is left


def _gone_within(pids: list[int], seconds: float) -> bool:
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        if not any(_alive(p) for p in pids):
            return True
        time.sleep(0.05)
    return False


linux_only = pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc")


# ---- 1. workers end with their parent --------------------------------------------------------


@linux_only
@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM])
def test_workers_die_with_their_parent(tmp_path: Path, sig: signal.Signals) -> None:
    out = tmp_path / "run.zarr"
    cmd = _cmd(_config(tmp_path, headings=24), out, "--workers", "2")
    proc = subprocess.Popen(
        cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True
    )
    try:
        _wait_for_tiles(out, 2, proc)
        workers = _children(proc.pid)
        assert len(workers) == 2
        os.kill(proc.pid, sig)
        proc.wait(timeout=30)
        assert _gone_within(workers, 5), "workers outlived their parent"
        _, err = proc.communicate(timeout=10)  # the workers held the pipes open too
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    if sig == signal.SIGTERM:
        assert proc.returncode == 143, err
        assert b"Traceback" not in err
        lines = [ln for ln in err.decode().splitlines() if "episodes" not in ln]
        assert len(lines) == 1 and "run the same command to resume" in lines[0], err
    else:
        assert proc.returncode == -signal.SIGKILL


def test_die_with_parent_ends_an_orphan_at_once() -> None:
    # The parent died before the worker armed the death signal: it ends at once.
    code = "from aacas.core.processes import die_with_parent; die_with_parent(1); print('alive')"
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 1 and "alive" not in r.stdout


# ---- a reference store, made once -----------------------------------------------------------


@pytest.fixture(scope="module")
def reference(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The small grid's store, made by one uninterrupted run (2,000 episodes, 8 tiles)."""
    tmp = tmp_path_factory.mktemp("ref")
    out = tmp / "ref.zarr"
    subprocess.run(_cmd(_config(tmp), out), check=True, capture_output=True)
    return out


def _sweep_config(tmp_path: Path) -> aacas.SweepConfig:
    return aacas.SweepConfig.from_toml(_config(tmp_path))


def _one_line_error(r: subprocess.CompletedProcess[str], needle: str) -> None:
    assert r.returncode == 2, (r.stdout, r.stderr)
    # The progress bar's last state is drawn too; everything else is one line.
    lines = [ln for ln in r.stderr.splitlines() if ln.strip() and " episodes " not in ln]
    assert len(lines) == 1 and needle in lines[0], r.stderr
    assert "Traceback" not in r.stderr


# ---- 2. a store is created whole or not at all -----------------------------------------------


def test_failed_creation_leaves_nothing(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    def crash(*args: object, **kwargs: object) -> None:
        raise RuntimeError("simulated crash")

    monkeypatch.setattr(zarr, "consolidate_metadata", crash)
    with pytest.raises(RuntimeError):
        SweepStore.create_or_resume(tmp_path / "s.zarr", _sweep_config(tmp_path), 250)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["grid.toml"]


def test_killed_creation_resumes_to_the_same_store(tmp_path: Path, reference: Path) -> None:
    # A kill mid-creation (here: the process ends in the middle) leaves only a hidden
    # temporary folder; the next run removes it and makes the whole store.
    cfg = _config(tmp_path)
    out = tmp_path / "run.zarr"
    code = (
        "import os, zarr, aacas\n"
        "from aacas.sweeps.store import SweepStore\n"
        "zarr.consolidate_metadata = lambda *a, **k: os._exit(9)\n"
        f"cfg = aacas.SweepConfig.from_toml({str(cfg)!r})\n"
        f"SweepStore.create_or_resume({str(out)!r}, cfg, 250)\n"
    )
    assert subprocess.run([sys.executable, "-c", code]).returncode == 9
    assert not out.exists() and any(".creating-" in p.name for p in tmp_path.iterdir())
    r = subprocess.run(_cmd(cfg, out), capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert not any(".creating-" in p.name for p in tmp_path.iterdir())
    assert _files(out) == _files(reference)


# ---- 3. verify and repair --------------------------------------------------------------------


def test_verify_finds_damaged_tiles_and_repair_restores_the_store(
    tmp_path: Path, reference: Path
) -> None:
    out = tmp_path / "run.zarr"
    shutil.copytree(reference, out)
    store = SweepStore.open(out)
    assert store.verify() == {} and store.verify_metadata() == []
    deleted, truncated, edited = store.chunk_files(1)[0], store.chunk_files(4)[5], 6
    deleted.unlink()
    truncated.write_bytes(truncated.read_bytes()[:7])
    sha = zarr.open_array(str(out / "tile_sha256"), mode="r+")
    record = np.asarray(sha[edited]).copy()
    record[2, 0] ^= 1
    sha[edited] = record  # the tile's checksum record no longer matches its chunks
    meta = out / "steps" / "zarr.json"
    meta.write_text(meta.read_text().replace("steps taken", "steps TAKEN"))
    assert sorted(store.verify()) == [1, 4, edited]
    assert store.verify_metadata() == ["steps/zarr.json: changed"]

    r = runner.invoke(app, ["verify", str(out)])
    assert r.exit_code == 1
    lines = r.stdout.splitlines()
    assert [ln.split(":")[0] for ln in lines if ln.startswith("damaged tile")] == [
        "damaged tile 1",
        "damaged tile 4",
        f"damaged tile {edited}",
    ]
    assert "damaged metadata steps/zarr.json: changed" in lines
    r = runner.invoke(app, ["summary", str(out)])  # a truncated chunk: one line, no crash
    assert r.exit_code == 2 and "aacas verify" in r.stderr and "Traceback" not in r.stderr

    # A resume sees the missing chunk file (cheaply) and recomputes that tile only.
    assert 1 in store.missing() and len(store.missing()) == 1

    r = runner.invoke(app, ["verify", str(out), "--repair"])
    assert r.exit_code == 0, r.output
    assert "1 metadata files rebuilt, 3 tiles recomputed" in r.stdout
    assert runner.invoke(app, ["verify", str(out)]).exit_code == 0
    assert _files(out) == _files(reference)


# ---- 4. the engine is part of the store's identity -------------------------------------------


def test_resume_with_another_engine_is_refused(tmp_path: Path) -> None:
    pytest.importorskip("numba")
    cfg = _sweep_config(tmp_path)
    with SweepStore.create_or_resume(tmp_path / "s.zarr", cfg, 250, engine="numpy") as s:
        assert s.engine == "numpy"
    with pytest.raises(ConfigError, match="computed with the numpy engine, not numba"):
        SweepStore.create_or_resume(tmp_path / "s.zarr", cfg, 250, engine="auto")
    r = runner.invoke(app, ["sweep", str(_config(tmp_path)), "--out", str(tmp_path / "s.zarr")])
    assert r.exit_code == 2 and "--engine numpy" in r.stderr
    with SweepStore.create_or_resume(tmp_path / "s.zarr", cfg, 250, engine="numpy") as s:
        assert s.engine == "numpy"
    with SweepStore.create_or_resume(tmp_path / "n.zarr", cfg, 250, engine="auto") as s:
        assert s.engine == "numba"  # auto is resolved before anything is computed


# ---- 5. one writer at a time -----------------------------------------------------------------


def test_a_second_writer_is_turned_away(tmp_path: Path) -> None:
    cfg = _config(tmp_path)
    out = tmp_path / "run.zarr"
    # This process writes the store (it holds its lock); a sweep started meanwhile
    # is turned away at once and changes nothing.
    with SweepStore.create_or_resume(out, _sweep_config(tmp_path), 250):
        before = _files(out)
        r = subprocess.run(_cmd(cfg, out), capture_output=True, text=True)
        _one_line_error(r, f"is being written by another process (pid {os.getpid()})")
        assert _files(out) == before
    r = subprocess.run(_cmd(cfg, out), capture_output=True, text=True)
    assert r.returncode == 0, r.stderr  # once it is released, the sweep runs
    # Started together: one makes the store, the other is turned away (or, if the
    # first is already done by then, finds nothing left to do).
    out2 = tmp_path / "together.zarr"
    cmd2 = _cmd(_config(tmp_path, headings=12), out2)
    procs = [
        subprocess.Popen(cmd2, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        for _ in range(2)
    ]
    results = [(p.wait(timeout=120), p.communicate()[1]) for p in procs]
    codes = sorted(code for code, _ in results)
    assert codes in ([0, 0], [0, 2]), results
    assert all("Traceback" not in err for _, err in results)
    assert SweepStore.open(out2).verify() == {} and SweepStore.open(out2).done().all()


# ---- 6. a full disk or a file size limit -----------------------------------------------------


def _limit_file_size(limit: int) -> Callable[[], None]:
    def apply() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    return apply


@linux_only
def test_file_size_limit_gives_one_line_and_resumes(tmp_path: Path, reference: Path) -> None:
    cfg = _config(tmp_path)
    out = tmp_path / "run.zarr"
    # Too small for the store's metadata: nothing is left behind.
    r = subprocess.run(
        _cmd(cfg, out), capture_output=True, text=True, preexec_fn=_limit_file_size(1000)
    )
    _one_line_error(r, "File too large")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["grid.toml"]
    # Metadata fits, results do not: the written tiles stay, the rest resumes.
    SweepStore.create_or_resume(out, _sweep_config(tmp_path), 250).close()
    r = subprocess.run(
        _cmd(cfg, out), capture_output=True, text=True, preexec_fn=_limit_file_size(1500)
    )
    _one_line_error(r, "File too large")
    assert "run the same command to resume" in r.stderr
    r = subprocess.run(_cmd(cfg, out), capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert _files(out) == _files(reference)


# ---- 7. Dask options are checked before anything is made -------------------------------------


@pytest.mark.parametrize("address", ["closed", "tcp://127.0.0.1:notaport", "bad address::"])
def test_unreachable_dask_scheduler_fails_fast(tmp_path: Path, address: str) -> None:
    pytest.importorskip("distributed")
    if address == "closed":
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            address = f"tcp://127.0.0.1:{s.getsockname()[1]}"  # closed once we leave
    out = tmp_path / "x.zarr"
    start = time.monotonic()
    r = runner.invoke(app, ["sweep", str(_config(tmp_path)), "--out", str(out), "--dask", address])
    assert time.monotonic() - start < 15
    assert r.exit_code == 2, r.output
    assert f"--dask {address}: cannot connect" in r.stderr
    assert not out.exists()


# ---- 8. paths that are not stores, outputs that cannot be written ----------------------------


def test_not_a_store_and_unwritable_outputs(tmp_path: Path, reference: Path) -> None:
    folder = tmp_path / "folder"
    folder.mkdir()
    (folder / "something").write_text("x")
    plain = tmp_path / "plain.txt"
    plain.write_text("not a store")
    fake_nc = tmp_path / "fake.nc"
    fake_nc.write_text("not NetCDF")
    cfg = str(_config(tmp_path))
    before = sorted(p.name for p in tmp_path.iterdir())
    plot = ["--x", "pursuer_x", "--y", "pursuer_y"]
    cases = [
        (["summary", str(folder)], "is not an aacas sweep store"),
        (["summary", str(plain)], "is not an aacas sweep store"),
        (["summary", str(fake_nc)], "is not a NetCDF file"),
        (["plot", str(folder), *plot], "is not an aacas sweep store"),
        (["plot", str(plain), *plot], "is not an aacas sweep store"),
        (["sweep", cfg, "--out", str(folder)], "is not an aacas sweep store"),
        (["sweep", cfg, "--out", str(plain)], "a file that is not an aacas sweep store"),
        (["sweep", cfg, "--out", str(tmp_path / "no" / "s.zarr")], "no such folder"),
        (["sweep", cfg, "--out", str(tmp_path / "no" / "s.nc")], "no such folder"),
        (["sweep", cfg, "--out", str(plain / "s.zarr")], "not a folder"),
        (["plot", str(reference), *plot, "--out", str(tmp_path / "no" / "m.png")], "no such"),
        (["plot", str(reference), *plot, "--out", str(folder)], "a folder, not a file"),
        (
            ["plot", str(reference), *plot, "--out", str(tmp_path / "m.xyz")],
            "cannot write a figure as .xyz",
        ),
    ]
    for args, needle in cases:
        r = runner.invoke(app, args)
        assert r.exit_code == 2, (args, r.output)
        lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
        assert len(lines) == 1 and needle in lines[0], (args, r.stderr)
    assert sorted(p.name for p in tmp_path.iterdir()) == before  # nothing partial
    assert sorted(p.name for p in folder.iterdir()) == ["something"]
