"""``aacas report``: a self-contained HTML page, checked as text and in headless Chromium."""

from __future__ import annotations

import base64
import json
import os
import re
import shlex
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from aacas.cli import app
from aacas.outputs.report import build
from conftest import Reproduced

runner = CliRunner()

SWEEP = """
preset = "paper-v1"
name = "variants"
[[axes]]
field = "evader.variant"
name = "variant"
values = ["original", "both"]
[[axes]]
field = "pursuer.x"
linspace = [0, 20, 6]
[[axes]]
field = "pursuer.y"
linspace = [-10, 10, 5]
"""

EMBEDDED = "data:image/png;base64,"


@pytest.fixture(scope="module")
def store(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 2 x 6 x 5 sweep store (variant, pursuer_x, pursuer_y)."""
    root = tmp_path_factory.mktemp("store")
    (root / "sweep.toml").write_text(SWEEP)
    out = root / "variants.zarr"
    r = runner.invoke(app, ["sweep", str(root / "sweep.toml"), "--out", str(out)])
    assert r.exit_code == 0, r.output
    return out


def _external_refs(text: str) -> list[str]:
    """``src``/``href`` values that would load something (anything but data: URIs)."""
    refs = re.findall(r"""(?:src|href)\s*=\s*["']([^"']*)["']""", text)
    return [r for r in refs if not r.startswith("data:")]


def _images(text: str) -> list[bytes]:
    return [base64.b64decode(m) for m in re.findall(EMBEDDED + r"([A-Za-z0-9+/=]+)", text)]


def test_reproduce_writes_a_self_contained_report(reproduced: Reproduced) -> None:
    out = reproduced.out
    text = (out / "report.html").read_text()
    assert _external_refs(text) == [] and "<script" not in text and "<link" not in text
    # Table I: every one of the 12 maps, ours vs the paper, with Wilson intervals.
    assert "Table I: ours vs the paper" in text
    assert "12 of 12 maps match the paper in rate and every cell" in text
    assert "<td>93.36</td>" in text and "<td>92.32-94.27</td>" in text  # both, position
    assert text.count("<tr>") >= 13
    # Every figure reproduce drew, embedded byte for byte (reused, not redrawn).
    figures = sorted((out / "figures").glob("*.png"))
    assert len(figures) == 9
    assert _images(text) == [p.read_bytes() for p in figures]
    # Run facts: version, episode-steps, run time; the configs as JSON.
    run = json.loads((out / "run.json").read_text())
    assert run["aacas_version"] == "0.1.0" and "aacas 0.1.0" in text
    assert f"{run['episode_steps']:,}" in text and run["episode_steps"] > 24_000_000
    assert "simulation" in run["timings_s"] and "run time" in text and "simulation " in text
    assert set(run["configs"]) == {"position", "velocity", "restricted"}
    assert "&quot;pursuer.x&quot;" in text  # the configs, pretty-printed and escaped


def test_report_command_on_a_reproduce_folder(reproduced: Reproduced, tmp_path: Path) -> None:
    folder = tmp_path / "results"
    shutil.copytree(reproduced.out, folder)
    (folder / "run.json").unlink()  # without it: steps and configs from data/*.nc
    (folder / "report.html").unlink()
    page = tmp_path / "page.html"
    r = runner.invoke(app, ["report", str(folder), "--out", str(page)])
    assert r.exit_code == 0, r.output
    text = page.read_text()
    assert "12 of 12 maps match" in text and len(_images(text)) == 9
    steps = json.loads((reproduced.out / "run.json").read_text())["episode_steps"]
    assert f"{steps:,}" in text and "not recorded" in text


def test_report_of_a_store(store: Path, tmp_path: Path) -> None:
    page = tmp_path / "store.html"
    r = runner.invoke(app, ["report", str(store), "--out", str(page)])
    assert r.exit_code == 0, r.output
    text = page.read_text()
    assert _external_refs(text) == []
    import xarray as xr

    ds = xr.open_zarr(store)
    outcome = ds["outcome"].values
    n_coll = int((outcome == 0).sum())
    # Summary with Wilson intervals, overall and by each axis.
    assert "95 % Wilson (%)" in text and "By variant:" in text and "By pursuer_x:" in text
    assert f"<dt>collisions</dt><dd>{n_coll:,}</dd>" in text
    assert f"<dt>time-outs</dt><dd>{int((outcome == 2).sum()):,}</dd>" in text
    assert f"{int(ds['steps'].sum()):,}" in text
    # Maps: one averaged over variant, one per variant; each says which.
    assert len(_images(text)) == 3
    assert "averaged over variant (2 values per cell)" in text
    assert "variant = original" in text and "variant = both" in text
    # Collision cells with their replay commands; the config as JSON.
    commands = re.findall(r"<code>(aacas replay [^<]*)</code>", text)
    assert 1 <= len(commands) <= 6 and len(commands) == min(6, n_coll)
    assert "&quot;evader.variant&quot;" in text


def test_report_replay_commands_reproduce_their_cells(store: Path, tmp_path: Path) -> None:
    import html

    text = build(store)
    commands = [html.unescape(c) for c in re.findall(r"<code>(aacas replay [^<]*)</code>", text)]
    for cmd in commands[:3]:
        args = shlex.split(cmd)[1:]
        r = runner.invoke(app, [*args, "--out", str(tmp_path / "replay")])
        assert r.exit_code == 0, r.output
        assert "replayed: collision" in r.stdout and "warning" not in r.output


def test_report_of_a_netcdf_file(reproduced: Reproduced) -> None:
    text = build(reproduced.out / "data" / "position.nc")
    assert "aacas sweep report: position" in text
    assert "averaged over variant (4 values per cell)" in text
    assert len(_images(text)) == 5  # averaged + one per variant
    assert "evader start" not in text  # the keys are inside the PNGs
    assert "aacas replay" in text and "variant=original" in text


def test_report_of_something_else_is_one_line(tmp_path: Path) -> None:
    r = runner.invoke(app, ["report", str(tmp_path), "--out", str(tmp_path / "x.html")])
    assert r.exit_code == 2
    assert r.stderr.count("\n") == 1 and "neither an 'aacas reproduce' folder" in r.stderr


# ---- in a real browser ----------------------------------------------------------------------

CHROMIUM_NAMES = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")


def _chromium() -> str | None:
    given = os.environ.get("AACAS_CHROMIUM")
    if given:
        return given
    return next((p for p in map(shutil.which, CHROMIUM_NAMES) if p), None)


needs_chromium = pytest.mark.skipif(
    _chromium() is None,
    reason=f"no Chromium binary found (tried {', '.join(CHROMIUM_NAMES)} and $AACAS_CHROMIUM)",
)


def render(page: Path, png: Path, tmp: Path, *extra: str) -> tuple[str, list[str]]:
    """Load ``page`` in headless Chromium; screenshot it; return stdout and console lines."""
    chromium = _chromium()
    assert chromium is not None
    cmd = [
        chromium,
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--hide-scrollbars",
        "--no-first-run",
        f"--user-data-dir={tmp / 'profile'}",
        "--enable-logging=stderr",
        "--v=0",
        *extra,
        page.resolve().as_uri(),
    ]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=180)
    assert p.returncode == 0, p.stderr[-2000:]
    console = [
        line
        for line in p.stderr.splitlines()
        if re.search(r":CONSOLE(\(\d+\)|:\d+)?\]", line) or "Uncaught" in line
    ]
    return p.stdout, console


def screenshot(page: Path, tmp: Path) -> tuple[np.ndarray, list[str]]:
    """The page's screenshot at 1200 x 2000 as a grey-level array, and console lines."""
    from PIL import Image

    png = tmp / "shot.png"
    _, console = render(page, png, tmp, f"--screenshot={png}", "--window-size=1200,2000")
    with Image.open(png) as im:
        assert im.size == (1200, 2000)
        return np.asarray(im.convert("L"), dtype=float), console


@needs_chromium
def test_browser_check_catches_script_errors(tmp_path: Path) -> None:
    """The console check itself: a page that throws is caught."""
    bad = tmp_path / "bad.html"
    bad.write_text("<!DOCTYPE html><h1>x</h1><script>throw new Error('kaput')</script>")
    _, console = screenshot(bad, tmp_path)
    assert any("Uncaught Error: kaput" in line for line in console), console


@needs_chromium
@pytest.mark.parametrize("source", ["reproduce", "store"])
def test_report_renders_in_chromium(
    source: str, reproduced: Reproduced, store: Path, tmp_path: Path
) -> None:
    if source == "reproduce":
        page = reproduced.out / "report.html"
    else:
        page = tmp_path / "store.html"
        page.write_text(build(store))
    pixels, console = screenshot(page, tmp_path)
    assert console == [], console
    assert pixels.var() > 500, "the screenshot is (nearly) blank"
    assert (pixels < 60).mean() > 0.005  # dark text, tables and the maps' black cells
    dom, console = render(page, tmp_path / "unused.png", tmp_path, "--dump-dom")
    assert console == []
    assert "<h2>Failure maps</h2>" in dom and dom.count(EMBEDDED) >= 3
    if source == "reproduce":
        assert "<h2>Table I: ours vs the paper</h2>" in dom
    else:
        assert "<h2>Replay a collision</h2>" in dom


def test_report_of_a_partial_store(tmp_path: Path) -> None:
    from aacas.sweeps.executors import InProcess
    from aacas.sweeps.store import SweepStore
    from aacas.sweeps.sweep import SweepConfig

    (tmp_path / "s.toml").write_text(SWEEP)
    cfg = SweepConfig.from_toml(tmp_path / "s.toml")
    store = SweepStore.create_or_resume(tmp_path / "part.zarr", cfg, 20)
    for tile, values in InProcess().run(cfg, store.tiling, [0]):
        store.write(tile, values)  # 20 of 60 cells
    text = build(tmp_path / "part.zarr")
    assert "<dt>episodes computed</dt><dd>20 of 60</dd>" in text
    assert '<td class="l">all</td><td>20</td>' in text


def test_replay_cells_list_collisions_after_the_first_step_first() -> None:
    import numpy as np
    import xarray as xr

    from aacas.outputs.report import replay_cells

    outcome = np.array([0, 0, 0, 1, 0, 2], dtype=np.int8)
    steps = np.array([1, 1, 40, 50, 12, 60])
    ds = xr.Dataset(
        {"outcome": (("pursuer_x",), outcome), "steps": (("pursuer_x",), steps)},
        coords={"pursuer_x": np.arange(6.0)},
    )
    picked = replay_cells(ds, limit=2)
    assert [c["index"] for c in picked] == [(2,), (4,)]
    assert not any(c["trivial"] for c in picked)
    padded = replay_cells(ds, limit=3)
    assert [c["trivial"] for c in padded] == [True, False, False]
