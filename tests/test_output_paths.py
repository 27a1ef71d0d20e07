"""Every command that writes meets a bad output path with one line, exit 2 and nothing left.

Each writing command (its output option) meets each fault: a read-only folder, a file
(or a folder) in the way, a path under a file, a path under /proc, a full disk (a
write that fails with ENOSPC) and a file size limit (``ulimit -f``, in a subprocess).
Each time: exit status 2, one stderr line ``error: ...`` naming the path and the
cause, no traceback, and nothing left behind (an earlier output stays as it was).
"""

from __future__ import annotations

import errno
import multiprocessing
import os
import resource
import subprocess
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import pytest
from typer.testing import CliRunner

import aacas.core.atomic as atomic
from aacas.cli import app
from aacas.core.errors import ConfigError

runner = CliRunner()

EPISODE = 'preset = "paper-v1"\n[evader]\nvariant = "both"\n[pursuer]\nx = 8.0\ny = 4.0\n'
GRID = (
    'preset = "paper-v1"\nname = "g"\n[scenario.evader]\nvariant = "both"\n'
    '[[axes]]\nfield = "pursuer.x"\nlinspace = [0, 20, 4]\n'
    '[[axes]]\nfield = "pursuer.y"\nlinspace = [-10, 10, 3]\n'
)
FALSIFY_GRID = GRID.replace('name = "g"', 'name = "fg"') + (
    "[falsify]\nbudget = 10\npopulation = 5\nturns = { segments = 2, u_max = 3.0 }\n"
)
FALSIFY = (
    '[evader]\nvariant = "both"\n[pursuer]\nx = 12.0\ny = 5.0\n'
    "[falsify]\nbudget = 20\npopulation = 10\nturns = { segments = 3, u_max = 3.0 }\n"
)


@dataclass(frozen=True)
class Inputs:
    """What the commands read, and a folder for the outputs that are not under test."""

    root: Path
    store: Path  # a small sweep (.nc)
    grid: Path
    falsify: Path
    scratch: Path


@pytest.fixture(scope="module")
def inputs(tmp_path_factory: pytest.TempPathFactory) -> Inputs:
    root = tmp_path_factory.mktemp("inputs")
    (root / "grid.toml").write_text(GRID)
    (root / "falsify.toml").write_text(FALSIFY)
    (root / "falsify-grid.toml").write_text(FALSIFY_GRID)
    (root / "episode.toml").write_text(EPISODE)
    store = root / "sweep.nc"
    r = runner.invoke(app, ["sweep", str(root / "grid.toml"), "--out", str(store)])
    assert r.exit_code == 0, r.output
    scratch = root / "scratch"
    scratch.mkdir()
    r = runner.invoke(app, ["sweep", str(root / "grid.toml"), "--out", str(scratch / "s.zarr")])
    assert r.exit_code == 0, r.output  # made once: 'sweep --figure' then only draws
    return Inputs(root, store, root / "grid.toml", root / "falsify.toml", scratch)


@dataclass(frozen=True)
class Writer:
    """A command and the output it is tested on: a file (with its suffix) or a folder."""

    args: Callable[[Inputs, Path], list[str]]
    folder: bool
    suffix: str = ""
    #: ``ulimit -f`` in bytes: small enough for the output, large enough for the rest.
    limit: int = 2000
    #: What the error says of a file where the folder goes (a store says more).
    in_the_way: str = "a file, not a folder"
    #: A Zarr store is written by its own protocol (tests/test_store_faults.py fills
    #: its disk), not through the flush to disk that the full-disk test fails.
    zarr: bool = False


CELL = ["--cell", "pursuer_x=20,pursuer_y=10"]  # an episode of 150 frames: a large GIF
XY = ["--x", "pursuer_x", "--y", "pursuer_y"]

WRITERS: dict[str, Writer] = {
    "reproduce --out": Writer(
        lambda i, o: ["reproduce", "--no-figures", "--workers", "2", "--out", str(o)],
        folder=True,
        # First: it forks, best before a test here imports JAX. table1.csv fits the limit;
        # the data files, written by another process, do not.
        limit=65_536,
    ),
    "simulate --out": Writer(
        lambda i, o: [
            "simulate",
            str(i.root / "episode.toml"),
            "--set",
            "t_max=1",
            "--out",
            str(o),
        ],
        folder=True,
    ),
    "simulate --gif": Writer(
        lambda i, o: [
            *("simulate", "--set", "t_max=1", "--out", str(i.scratch / "ep"), "--gif", str(o))
        ],
        folder=False,
        suffix=".gif",
        limit=100_000,  # the episode's files fit, its animation does not
    ),
    "report --out": Writer(
        lambda i, o: ["report", str(i.store), "--out", str(o)], folder=False, suffix=".html"
    ),
    "replay --out": Writer(lambda i, o: ["replay", str(i.store), *CELL, "--out", str(o)], True),
    "replay --gif": Writer(
        lambda i, o: [
            *("replay", str(i.store), *CELL, "--out", str(i.scratch / "rp"), "--gif", str(o))
        ],
        folder=False,
        suffix=".gif",
        limit=300_000,  # the episode's files fit (its CSV about 100 kB), its animation does not
    ),
    "sweep --out .nc": Writer(
        lambda i, o: ["sweep", str(i.grid), "--out", str(o)], folder=False, suffix=".nc"
    ),
    "sweep --figure": Writer(
        lambda i, o: [
            *("sweep", str(i.grid), "--out", str(i.scratch / "s.zarr"), "--figure", str(o))
        ],
        folder=False,
        suffix=".png",
        limit=10_000,  # the store's files fit, the map does not
    ),
    "falsify --out": Writer(lambda i, o: ["falsify", str(i.falsify), "--out", str(o)], True),
    "sweep --out .zarr": Writer(
        lambda i, o: ["sweep", str(i.grid), "--out", str(o)],
        folder=True,
        suffix=".zarr",
        limit=1000,
        in_the_way="a file that is not an aacas sweep store",
        zarr=True,
    ),
    "falsify --grid --out": Writer(
        lambda i, o: ["falsify", str(i.root / "falsify-grid.toml"), "--grid", "--out", str(o)],
        folder=True,
        suffix=".zarr",
        limit=1000,
        in_the_way="a file that is not an aacas sweep store",
        zarr=True,
    ),
    "plot --out": Writer(
        lambda i, o: ["plot", str(i.store), *XY, "--out", str(o)], folder=False, suffix=".png"
    ),
    "fields-plot --out": Writer(
        lambda i, o: ["fields-plot", "--out", str(o)], folder=False, suffix=".png"
    ),
    "reach --out": Writer(
        lambda i, o: [*("reach", str(i.grid), "--nodes", "21", "--horizon", "1", "--out", str(o))],
        folder=False,
        suffix=".nc",
    ),
    "study robustness --out": Writer(
        lambda i, o: [
            *("study", "robustness", "--controllers", "radius", "--conditions", "lead_point"),
            *("--n", "3", "--workers", "1", "--out", str(o)),
        ],
        folder=True,
    ),
    "study worst-case --out": Writer(
        lambda i, o: [
            *("study", "worst-case", "--n", "3", "--tests", "velocity"),
            *("--adversaries", "lead_point", "--workers", "1", "--out", str(o)),
        ],
        folder=True,
    ),
}


def _tree(folder: Path) -> dict[str, bytes | None]:
    """Every path under ``folder`` (a file's bytes; None for a folder)."""
    return {
        str(p.relative_to(folder)): (p.read_bytes() if p.is_file() else None)
        for p in sorted(folder.rglob("*"))
    }


def _assert_one_error(exit_code: int, stderr: str, *needles: str) -> str:
    assert exit_code == 2, stderr
    assert "Traceback" not in stderr, stderr
    lines = [ln for ln in stderr.splitlines() if ln.strip()]
    errors = [ln for ln in lines if ln.startswith("error:")]
    assert len(errors) == 1 and lines[-1] == errors[0], stderr  # progress lines may come first
    for needle in needles:
        assert needle in errors[0], (needle, errors[0])
    return errors[0]


def _out(folder: Path, writer: Writer) -> Path:
    return folder / f"out{writer.suffix}"


IDS = list(WRITERS)


@pytest.mark.parametrize("name", IDS)
def test_a_read_only_folder(name: str, inputs: Inputs, tmp_path: Path) -> None:
    if os.geteuid() == 0:
        pytest.skip("root writes in a read-only folder (test_a_path_under_a_file instead)")
    writer = WRITERS[name]
    folder = tmp_path / "ro"
    folder.mkdir()
    folder.chmod(0o555)
    try:
        out = _out(folder, writer)
        r = runner.invoke(app, writer.args(inputs, out))
        _assert_one_error(r.exit_code, r.stderr, str(out), "permission denied")
        assert _tree(folder) == {}
    finally:
        folder.chmod(0o755)


@pytest.mark.parametrize("name", IDS)
def test_something_in_the_way(name: str, inputs: Inputs, tmp_path: Path) -> None:
    writer = WRITERS[name]
    out = _out(tmp_path, writer)
    if writer.folder:
        out.write_text("a file where the folder goes")
        needle = writer.in_the_way
    else:
        out.mkdir()
        (out / "inside").write_text("kept")
        needle = "a folder, not a file"
    before = _tree(tmp_path)
    r = runner.invoke(app, writer.args(inputs, out))
    _assert_one_error(r.exit_code, r.stderr, str(out), needle)
    assert _tree(tmp_path) == before


@pytest.mark.parametrize("name", IDS)
def test_a_path_under_a_file(name: str, inputs: Inputs, tmp_path: Path) -> None:
    writer = WRITERS[name]
    plain = tmp_path / "plain"
    plain.write_text("a file")
    out = _out(plain / "sub", writer)
    r = runner.invoke(app, writer.args(inputs, out))
    _assert_one_error(r.exit_code, r.stderr, str(out), f"{plain} is a file, not a folder")
    assert _tree(tmp_path) == {"plain": b"a file"}


@pytest.mark.skipif(not Path("/proc/self").exists(), reason="no /proc")
@pytest.mark.parametrize("name", IDS)
def test_a_path_under_proc(name: str, inputs: Inputs) -> None:
    writer = WRITERS[name]
    out = _out(Path("/proc"), writer)
    r = runner.invoke(app, writer.args(inputs, out))
    _assert_one_error(r.exit_code, r.stderr, str(out), "/proc, a system folder")
    assert not out.exists()


def _full_disk(path: Path) -> None:
    raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))


def _full_disk_under(folder: Path) -> Callable[[Path], None]:
    """:func:`atomic.flush_to_disk` failing as ENOSPC for the files under ``folder``."""
    flush = atomic.flush_to_disk

    def flush_or_fail(path: Path) -> None:
        if folder in path.parents:
            _full_disk(path)
        flush(path)

    return flush_or_fail


@pytest.mark.parametrize("name", IDS)
def test_a_full_disk_leaves_the_earlier_output(
    name: str, inputs: Inputs, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Every file is flushed to disk before it is renamed into place: fail that as ENOSPC."""
    writer = WRITERS[name]
    if writer.zarr:
        pytest.skip("a store's own writes: tests/test_store_faults.py fills its disk")
    out = _out(tmp_path, writer)
    if writer.folder:  # an earlier output folder
        out.mkdir()
        (out / "earlier.txt").write_text("an earlier run's file")
    else:
        out.write_bytes(b"an earlier output")
    before = _tree(tmp_path)
    monkeypatch.setattr(atomic, "flush_to_disk", _full_disk_under(tmp_path))  # forks see it too
    r = runner.invoke(app, writer.args(inputs, out))
    _assert_one_error(r.exit_code, r.stderr, str(out), "No space left on device")
    assert _tree(tmp_path) == before
    assert multiprocessing.active_children() == []


def _limit_file_size(limit: int) -> Callable[[], None]:
    def apply() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    return apply


@pytest.mark.skipif(sys.platform != "linux", reason="RLIMIT_FSIZE and /proc: Linux")
@pytest.mark.parametrize("name", IDS)
def test_a_file_size_limit(name: str, inputs: Inputs, tmp_path: Path) -> None:
    writer = WRITERS[name]
    out = _out(tmp_path / "here", writer)
    out.parent.mkdir()
    cmd = [sys.executable, "-m", "aacas.cli", *writer.args(inputs, out)]
    r = subprocess.run(
        cmd, capture_output=True, text=True, preexec_fn=_limit_file_size(writer.limit)
    )
    # The named file is the output (or a cache file the run needed first, when that cache
    # is cold: a file written the same way, whole or not at all).
    line = _assert_one_error(r.returncode, r.stderr, "file size limit")
    assert str(out) in line or "cache" in line, line
    assert _tree(out.parent) == {}
    stray = subprocess.run(["pgrep", "-f", str(out)], capture_output=True, text=True)
    assert stray.stdout == "", "a process of the command is left running"


# ---- the same through the Python API ----------------------------------------------------------


def test_the_api_raises_the_same_error(tmp_path: Path) -> None:
    import aacas
    from aacas.outputs import report
    from aacas.outputs.episode import run_episode

    plain = tmp_path / "plain"
    plain.write_text("a file")
    episode = run_episode(aacas.preset("paper-v1", t_max=1.0))
    with pytest.raises(ConfigError, match=f"^{plain}/ep: {plain} is a file, not a folder$"):
        episode.write(plain / "ep")
    with pytest.raises(ConfigError, match=f"^{plain}: a file, not a folder$"):
        episode.write(plain)
    with pytest.raises(ConfigError, match="^/proc/ep: under /proc, a system folder"):
        episode.write(Path("/proc/ep"))
    with pytest.raises(ConfigError, match=f"^{tmp_path}: a folder, not a file$"):
        report.write(plain, tmp_path)
    assert _tree(tmp_path) == {"plain": b"a file"}


def test_a_folder_output_is_moved_in_whole(tmp_path: Path) -> None:
    out = tmp_path / "a" / "b"
    with pytest.raises(ConfigError, match=f"^{out}/x.txt: cannot write it: No space"):
        with atomic.atomic_folder(out) as stage:
            atomic.write_text(stage / "y.txt", "y")
            atomic.write_file(stage / "x.txt", _full_disk)
    assert _tree(tmp_path) == {}  # the folders made for it are gone too
    with atomic.atomic_folder(out) as stage:
        atomic.write_text(stage / "y.txt", "y")
    assert _tree(tmp_path) == {"a": None, "a/b": None, "a/b/y.txt": b"y"}
    with atomic.atomic_folder(out) as stage:  # into an existing folder: over the old files
        (stage / "sub").mkdir()
        atomic.write_text(stage / "sub" / "z.txt", "z")
        atomic.write_text(stage / "y.txt", "new")
    assert _tree(out) == {"sub": None, "sub/z.txt": b"z", "y.txt": b"new"}


@pytest.mark.skipif(sys.platform != "linux", reason="/proc: Linux")
def test_sigterm_to_reproduce_leaves_no_process_and_no_output(tmp_path: Path) -> None:
    # SIGTERM while the output process is up (it starts first, within a second or
    # so): the run stops, every process it started is gone, and nothing is left.
    import signal
    import time

    out = tmp_path / "results"
    proc = subprocess.Popen(
        [sys.executable, "-m", "aacas.cli", "reproduce", "--out", str(out)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        start_new_session=True,
    )

    def children() -> list[int]:
        found = []
        for entry in Path("/proc").iterdir():
            try:
                stat = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            except (OSError, IndexError):
                continue
            if entry.name.isdigit() and int(stat[3]) == proc.pid:  # its session
                found.append(int(entry.name))
        return found

    try:
        deadline = time.monotonic() + 60
        while not [c for c in children() if c != proc.pid] and time.monotonic() < deadline:
            time.sleep(0.05)
        assert proc.poll() is None, "reproduce ended before it could be stopped"
        os.kill(proc.pid, signal.SIGTERM)
        _, stderr = proc.communicate(timeout=60)
        assert "Traceback" not in stderr.decode(), stderr.decode()
        for _ in range(100):  # the children go within moments of the parent
            if not children():
                break
            time.sleep(0.05)
        assert children() == []
    finally:
        for pid in children():  # whatever a failure left: gone, not left running
            os.kill(pid, signal.SIGKILL)
    assert not out.exists() and not [p for p in tmp_path.iterdir() if p.name.startswith(".")]
