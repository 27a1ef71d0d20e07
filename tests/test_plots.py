"""Figures that explain themselves: keys, orientation, ticks, marks, and the same data."""

from __future__ import annotations

import signal
from multiprocessing.connection import Connection
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pytest
import xarray as xr

import aacas
from aacas.outputs.reproduce import POSITION_MARKS, _draw, _Figure
from aacas.plots import (
    animation,
    failure_map,
    failure_maps,
    frame_indices,
    panel,
    position_marks,
    save_animation,
)
from conftest import Reproduced


@pytest.fixture(scope="module")
def small() -> xr.Dataset:
    """Position test, two variants, on a 9 x 7 grid."""
    return aacas.run_sweep(aacas.experiments.position_test(("original", "both"), n=9))


def _legend_texts(fig: plt.Figure) -> list[str]:
    legends = [leg for ax in fig.axes if (leg := ax.get_legend())] + list(fig.legends)
    return [t.get_text() for leg in legends for t in leg.get_texts()]


def test_key_counts_the_three_outcomes_and_the_marks(small: xr.Dataset) -> None:
    one = small.sel(variant="both")
    fig = failure_map(one, "pursuer_x", "pursuer_y", marks=POSITION_MARKS)
    texts = _legend_texts(fig)
    counts = [int((one["outcome"] == k).sum()) for k in range(3)]
    assert f"collision: {counts[0]:,}" in texts
    assert f"goal reached: {counts[1]:,}" in texts
    assert f"time-out (counts as success): {counts[2]:,}" in texts
    assert {"evader start", "goal", "collision radius 2 m"} <= set(texts)
    plt.close(fig)


def test_y_points_up_by_default_ticks_at_the_ends_marks_unclipped(small: xr.Dataset) -> None:
    one = small.sel(variant="both")
    fig = failure_map(one, "pursuer_x", "pursuer_y", marks=POSITION_MARKS)
    ax = fig.axes[0]
    assert not ax.yaxis_inverted()
    assert {0.0, 20.0} <= set(ax.get_xticks()) and {-10.0, 10.0} <= set(ax.get_yticks())
    step = 20 / 8
    assert ax.get_xlim() == pytest.approx((-step / 2, 20 + step / 2))  # the grid's cells
    dots = [line for line in ax.get_lines() if line.get_marker() in ("o", "*")]
    assert len(dots) == 2 and not any(d.get_clip_on() for d in dots)
    plt.close(fig)
    fig = failure_map(one, "pursuer_x", "pursuer_y", y_down=True)
    assert fig.axes[0].yaxis_inverted()
    plt.close(fig)


def test_averaged_maps_say_over_what_and_variables_have_units(small: xr.Dataset) -> None:
    fig = failure_map(small, "pursuer_x", "pursuer_y")  # averaged over variant
    assert fig.axes[-1].get_ylabel() == "collision fraction over variant (no unit)"
    plt.close(fig)
    with pytest.raises(ValueError, match="outcome needs one episode per cell"):
        failure_map(small, "pursuer_x", "pursuer_y", var="outcome")
    fig = failure_map(
        small, "pursuer_x", "pursuer_y", var="min_separation", where={"variant": "both"}
    )
    assert fig.axes[-1].get_ylabel() == "smallest evader-obstacle distance (m)"
    plt.close(fig)
    fig = failure_map(small.sel(variant="both"), "pursuer_x", "pursuer_y", var="collided")
    hits = int(small["collided"].sel(variant="both").sum())
    assert f"collision: {hits:,}" in _legend_texts(fig)
    plt.close(fig)


def _png(fig: plt.Figure) -> bytes:
    import io

    buf = io.BytesIO()
    fig.savefig(buf, dpi=70)
    return buf.getvalue()


def test_a_series_of_maps_draws_what_each_map_alone_draws(small: xr.Dataset) -> None:
    """One figure for the series, each PNG byte for byte :func:`failure_map`'s."""
    partial = small.sel(variant="both").copy(deep=True)
    partial["outcome"][0, 0] = -1  # a cell not computed: a key with one more entry
    other_grid = small.sel(variant="original").isel(pursuer_x=slice(0, 5))
    maps = [
        (small.sel(variant="original"), "first"),
        (small.sel(variant="both"), "second"),
        (partial, None),
        (other_grid, "another grid"),
        (small.sel(variant="both"), "back"),
    ]
    dims = ("pursuer_x", "pursuer_y")
    alone = []
    for ds, title in maps:
        fig = failure_map(ds, *dims, title=title, marks=POSITION_MARKS, y_down=True)
        alone.append(_png(fig))
        plt.close(fig)
    before = plt.get_fignums()
    drawn = [_png(f) for f in failure_maps(maps, *dims, marks=POSITION_MARKS, y_down=True)]
    assert drawn == alone
    assert plt.get_fignums() == before


def test_outputs_over_processes_are_the_ones_written_in_one(
    small: xr.Dataset, tmp_path: Path
) -> None:
    import multiprocessing

    from aacas.outputs.reproduce import _Maps, _NetCDF, write_outputs

    dims = ("pursuer_x", "pursuer_y")

    def jobs(out: Path) -> list[object]:
        out.mkdir()
        maps = tuple(
            _Figure(out / f"{v}.png", small.sel(variant=v), dims, v, dict(POSITION_MARKS))
            for v in ("original", "both")
        )
        panel = _Figure(out / "p.png", small, dims, "t", None, "variant", ("a", "b"), 60)
        return [_NetCDF(out / "s.nc", small), _Maps(maps), panel]

    one, cpu_one = write_outputs(jobs(tmp_path / "one"), workers=1)  # type: ignore[arg-type]
    three, cpu = write_outputs(jobs(tmp_path / "three"), workers=3)  # type: ignore[arg-type]
    assert (
        [p.name for p in one]
        == [p.name for p in three]
        == ["p.png", "original.png", "both.png", "s.nc"]
    )
    assert all(a.read_bytes() == b.read_bytes() for a, b in zip(one, three, strict=True))
    assert list(cpu) == list(cpu_one) == ["io", "figures"]
    assert multiprocessing.active_children() == []


def test_an_output_that_fails_in_another_process_fails_here(
    small: xr.Dataset, tmp_path: Path
) -> None:
    import multiprocessing

    from aacas.core.errors import ConfigError
    from aacas.outputs.reproduce import _NetCDF, write_outputs

    jobs = [_NetCDF(tmp_path / "no such folder" / "s.nc", small), _NetCDF(tmp_path / "s.nc", small)]
    for order in (jobs, jobs[::-1]):  # whichever process takes the failing one
        with pytest.raises(ConfigError, match="no such folder"):
            write_outputs(order, workers=2)  # type: ignore[arg-type]
    assert multiprocessing.active_children() == []


def test_the_output_process_raises_what_fails_and_ends_with_its_block(tmp_path: Path) -> None:
    from aacas.core.errors import ConfigError
    from aacas.outputs.reproduce import _Work, output_process
    from aacas.sweeps.sweep import simulate_sweeps

    with output_process(1) as none:
        assert none is None
    with output_process(2, figures=False) as unused:
        assert unused is not None
    assert not unused._proc.is_alive()
    parts = simulate_sweeps([aacas.experiments.position_test(("both",), n=3)])[0]
    work = _Work(tmp_path / "nowhere", {"position": parts}, [], False, 1, {}, 0.0)
    with output_process(2, figures=False) as proc:
        assert proc is not None
        with pytest.raises(ConfigError, match="nowhere"):
            proc.write(work)
    assert not proc._proc.is_alive()


def test_panel_has_one_key(small: xr.Dataset) -> None:
    fig = panel(small, "variant", "pursuer_x", "pursuer_y", marks=POSITION_MARKS)
    assert len(fig.legends) == 1 and all(ax.get_legend() is None for ax in fig.axes)
    assert "time-out (counts as success)" in _legend_texts(fig)
    plt.close(fig)


def test_reproduce_figures_show_the_data_cell_for_cell(
    reproduced: Reproduced, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import aacas.plots

    drawn: list[plt.Figure] = []

    def keep(*args: object, **kwargs: object) -> plt.Figure:
        drawn.append(failure_map(*args, **kwargs))  # type: ignore[arg-type]
        return drawn[-1]

    monkeypatch.setattr(aacas.plots, "failure_map", keep)
    monkeypatch.setattr(plt, "close", lambda fig: None)
    ds = xr.open_dataset(reproduced.out / "data" / "position.nc", engine="h5netcdf")
    both = ds.sel(variant="both")
    dims = ("pursuer_x", "pursuer_y")
    _draw(_Figure(tmp_path / "f.png", both, dims, "t", dict(POSITION_MARKS)))
    ax = drawn[0].axes[0]
    shown = np.asarray(ax.collections[0].get_array()).reshape(50, 50)
    assert np.array_equal(shown, both["outcome"].transpose("pursuer_y", "pursuer_x").values)
    assert np.array_equal(shown == 0, both["collided"].values.T)
    assert not ax.yaxis_inverted()  # y up, as every figure draws it
    plt.close(drawn[0])


def test_reproduce_y_down_draws_every_figure_in_the_papers_orientation(
    reproduced: Reproduced, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """``aacas reproduce --y-down`` reaches every figure job; each job draws y down."""
    from typer.testing import CliRunner

    import aacas.outputs.reproduce as rep
    from aacas.cli import app

    datasets = {
        name: xr.open_dataset(reproduced.out / "data" / f"{name}.nc", engine="h5netcdf")
        for name in ("position", "velocity", "restricted")
    }
    seen: list[bool] = []
    real = rep._figure_jobs

    def jobs(*args: object, **kwargs: object) -> list[rep.Job]:
        made = real(*args, **kwargs)  # type: ignore[arg-type]
        for job in made:
            for fig in job.maps if isinstance(job, rep._Maps) else (job,):
                seen.append(fig.y_down)
        return made

    monkeypatch.setattr(rep, "_figure_jobs", jobs)
    r = CliRunner().invoke(
        app, ["reproduce", "--out", str(tmp_path / "r"), "--workers", "1", "--y-down"]
    )
    assert r.exit_code == 0, r.output
    assert len(seen) == 9 and all(seen), seen
    drawn: list[plt.Figure] = []
    import aacas.plots

    monkeypatch.setattr(
        aacas.plots, "failure_map", lambda *a, **k: drawn.append(failure_map(*a, **k)) or drawn[-1]
    )
    monkeypatch.setattr(plt, "close", lambda fig: None)
    both = datasets["position"].sel(variant="both")
    fig = _Figure(tmp_path / "f.png", both, ("pursuer_x", "pursuer_y"), "t", None, y_down=True)
    _draw(fig)
    assert drawn[0].axes[0].yaxis_inverted()
    plt.close(drawn[0])


def test_reproduce_titles_state_the_geometry_and_whose_u_max(reproduced: Reproduced) -> None:
    """Figs. 5-8 and 10-13 state their test's start geometry; Fig. 9 whose u_max it is."""
    import aacas.outputs.reproduce as rep

    datasets = {
        name: xr.open_dataset(reproduced.out / "data" / f"{name}.nc", engine="h5netcdf")
        for name in ("position", "velocity", "restricted")
    }
    rows = [
        type("Row", (), {"test": t, "case": c, "ours": 50.0})()
        for t, cases in (
            ("position", ("original", "convergence", "radius", "both")),
            ("velocity", ("original", "convergence", "radius", "both")),
            ("restricted", ("u_max=0.5", "u_max=1", "u_max=2", "u_max=3")),
        )
        for c in cases
    ]
    jobs = rep._figure_jobs(datasets, rows, Path("figures"))  # type: ignore[arg-type]
    maps = [m for j in jobs if isinstance(j, rep._Maps) for m in j.maps]
    assert len(maps) == 8
    for m in maps:
        test = "position" if "position" in m.path.name else "velocity"
        assert rep.GEOMETRY[test] in m.title, m.title
    (fig9,) = [j for j in jobs if isinstance(j, rep._Figure)]
    assert all(t.startswith("evader u_max = ") for t in fig9.titles), fig9.titles
    assert rep.GEOMETRY["restricted"] in fig9.title and "the pursuer's not" in fig9.title


def test_position_marks_of_a_scenario() -> None:
    marks = position_marks(aacas.preset("paper-v1", evader__goal_x=30.0))
    assert marks == {"evader": (0.0, 0.0), "goal": (30.0, 0.0), "collision_radius": 2.0}


def test_frames_are_subsampled_with_both_ends() -> None:
    frames = frame_indices(1500, 150)
    assert len(frames) == 150 and frames[0] == 0 and frames[-1] == 1500
    assert list(frame_indices(7, 150)) == list(range(8))


def test_animation_writes_a_gif_with_one_frame_per_step_shown(tmp_path: Path) -> None:
    from PIL import Image

    scenario = aacas.preset("paper-v1", pursuer__x=4.0, pursuer__y=0.0, evader__variant="both")
    out, traj = aacas.record(aacas.build_setup(scenario))
    anim = animation(traj, goal=(20.0, 0.0), collision_radius=2.0, max_frames=20)
    assert len(anim.frames) == min(20, int(out.steps[0]) + 1)
    save_animation(anim, tmp_path / "a.gif", fps=10, dpi=50)
    with Image.open(tmp_path / "a.gif") as im:
        assert im.n_frames == len(anim.frames)
    texts = [t.get_text() for t in anim.figure.axes[0].texts]
    assert texts[0].startswith("t = ") and texts[0].endswith(" s")
    assert {"evader", "pursuer", "goal", "collision radius 2 m"} <= set(_legend_texts(anim.figure))
    with pytest.raises(RuntimeError, match="use .gif or .mp4"):
        save_animation(anim, tmp_path / "a.avi")
    plt.close(anim.figure)


def _quivers(ax: plt.Axes) -> list[tuple[np.ndarray, np.ndarray]]:
    """Each quiver of ``ax`` as (positions (n, 2), vectors (n, 2))."""
    from matplotlib.quiver import Quiver

    out = []
    for q in ax.collections:
        if isinstance(q, Quiver):
            xy = np.column_stack([np.ravel(q.X), np.ravel(q.Y)])
            uv = np.column_stack([np.ma.filled(q.U, np.nan), np.ma.filled(q.V, np.nan)])
            out.append((xy, uv))
    return out


@pytest.mark.parametrize(("direction", "sign"), [("cw", -1.0), ("ccw", 1.0)])
def test_vector_field_draws_the_orbit_field_and_its_safety_circle(
    direction: str, sign: float
) -> None:
    from matplotlib.collections import LineCollection
    from matplotlib.patches import Circle

    from aacas.plots import vector_field

    r_safe = 4.0
    fig = vector_field(r_safe=r_safe, k_conv=0.02, direction=direction)
    goal_ax, orbit_ax = fig.axes
    for ax in (goal_ax, orbit_ax):
        circles = [p for p in ax.patches if isinstance(p, Circle)]
        assert [(c.get_radius(), tuple(c.center)) for c in circles] == [(r_safe, (0.0, 0.0))]
    assert any(isinstance(c, LineCollection) for c in orbit_ax.collections)  # stream lines
    (grid_xy, grid_uv), (ring_xy, ring_uv) = _quivers(orbit_ax)
    for uv in (grid_uv, ring_uv):
        assert np.allclose(np.hypot(uv[:, 0], uv[:, 1]), 1.0)  # unit vectors
    # On the circle: tangent, turning the chosen way (cross product e x v).
    assert len(ring_xy) >= 12
    assert np.allclose(np.hypot(ring_xy[:, 0], ring_xy[:, 1]), r_safe)
    radial = (ring_xy * ring_uv).sum(axis=1) / r_safe
    assert np.abs(radial).max() < 1e-9
    cross = ring_xy[:, 0] * ring_uv[:, 1] - ring_xy[:, 1] * ring_uv[:, 0]
    assert np.all(np.sign(cross) == sign)
    # Off the circle: outward inside, inward outside.
    dist = np.hypot(grid_xy[:, 0], grid_xy[:, 1])
    radial = (grid_xy * grid_uv).sum(axis=1) / dist
    inside, outside = dist < r_safe * 0.95, dist > r_safe * 1.05
    assert inside.sum() >= 4 and outside.sum() >= 100
    assert np.all(radial[inside] > 0) and np.all(radial[outside] < 0)
    # The go-to-goal panel: every arrow points at the goal marker.
    ((xy, uv),) = _quivers(goal_ax)
    goal = next(
        np.array(line.get_xydata())[0] for line in goal_ax.lines if line.get_label() == "goal"
    )
    to_goal = goal - xy
    to_goal /= np.hypot(to_goal[:, 0], to_goal[:, 1])[:, None]
    assert np.allclose(uv, to_goal)
    plt.close(fig)


def test_reach_classes_are_the_four_combinations_and_the_map_counts_them() -> None:
    from aacas.plots import REACH_CLASSES, reach_classes, reach_map

    coords = {"pursuer_x": [0.0, 1.0], "pursuer_y": [0.0, 1.0]}
    caught = xr.DataArray([[True, True], [False, False]], coords=coords, dims=list(coords))
    unavoidable = xr.DataArray([[True, False], [True, False]], coords=coords, dims=list(coords))
    code = reach_classes(caught, unavoidable)
    assert code.values.tolist() == [[0, 1], [2, 3]]
    fig = reach_map(caught, unavoidable, "pursuer_x", "pursuer_y", title="t")
    labels = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert labels == [f"{name}: 1" for name, _ in REACH_CLASSES]
    with pytest.raises(ValueError):
        reach_classes(caught, unavoidable.assign_coords(pursuer_x=[0.0, 2.0]))


def test_sample_maps_have_a_key_end_ticks_and_mark_sparse_and_empty_bins() -> None:
    from aacas.plots import sample_map

    rng = np.random.default_rng(3)
    n = 4_000
    px = rng.uniform(0.0, 20.0, n)
    py = rng.uniform(-10.0, 10.0, n)
    keep = ~((px > 15.0) & (py > 5.0))  # a corner without samples
    px, py = px[keep], py[keep]
    collided = (px < 10.0) & (np.abs(py) < 5.0)
    ds = xr.Dataset(
        {"outcome": (("sample",), np.where(collided, 0, 2).astype(np.int8))},
        coords={"pursuer_x": ("sample", px), "pursuer_y": ("sample", py)},
    )
    fig = sample_map(ds, "pursuer_x", "pursuer_y", bins=8, marks=POSITION_MARKS, min_samples=70)
    ax = fig.axes[0]
    lo_x, hi_x = px.min(), px.max()
    assert ax.get_xlim() == pytest.approx((lo_x, hi_x))
    assert ax.get_xticks()[0] == pytest.approx(lo_x) and ax.get_xticks()[-1] == pytest.approx(hi_x)
    texts = _legend_texts(fig)
    counts, _, _ = np.histogram2d(
        px, py, [np.linspace(lo_x, hi_x, 9), np.linspace(py.min(), py.max(), 9)]
    )
    assert f"{keep.sum():,} samples in 8 x 8 bins" in texts[0]
    assert f"{int(counts[counts > 0].min())}-{int(counts.max())} per bin" in texts[0]
    assert f"no samples: {int(np.sum(counts == 0)):,} bins" in texts
    sparse = int(np.sum((counts > 0) & (counts < 70)))
    assert sparse > 0 and f"fewer than 70 samples: {sparse:,} bins" in texts
    assert "evader start" in texts and "goal" in texts
    # the shading is the collision fraction: bins wholly inside the collided block are black
    mesh = ax.collections[0]
    frac = np.asarray(mesh.get_array()).reshape(8, 8)  # (y, x)
    assert frac[3, 0] == 1.0 and frac[0, 7] == 0.0
    plt.close(fig)
    with pytest.raises(ValueError, match="bins"):
        sample_map(ds, "pursuer_x", "pursuer_y", bins=0)


def _deaf(conn: Connection, parent: int, figures: bool) -> None:
    """An output process that ignores SIGTERM and waits on the pipe for ever."""
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    conn.recv()


def test_closing_an_output_process_that_does_not_stop_kills_it(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Its inherited copy of the parent's pipe end hides the close: it must not hang."""
    import time

    from aacas.outputs import reproduce as module

    monkeypatch.setattr(module, "_serve", _deaf)
    proc = module.OutputProcess(figures=False)
    time.sleep(0.5)  # past the child's start: SIGTERM is ignored from here
    start = time.monotonic()
    proc.close()
    assert not proc._proc.is_alive()
    assert time.monotonic() - start < 30.0
