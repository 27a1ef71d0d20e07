"""Sweeps to a store under faults: killed parents, crashes, damage, rivals, full disks."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import zarr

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
    code = "from aacas.processes import die_with_parent; die_with_parent(1); print('alive')"
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 1 and "alive" not in r.stdout
