"""Every figure kind, read back from its drawn artists: nothing clipped, axes with units.

After ``fig.canvas.draw()``, each visible text (titles, labels, tick labels, keys,
colour-bar labels) lies inside the figure, every axis label ends with its unit in
parentheses (``(m)``, ``(no unit)``), and every key lies inside the figure.
"""

from __future__ import annotations

import re
from collections.abc import Iterator
from pathlib import Path
from types import SimpleNamespace

import matplotlib.pyplot as plt
import numpy as np
import pytest
import xarray as xr
from matplotlib.figure import Figure
from matplotlib.text import Text

import aacas
from aacas.outputs.reproduce import POSITION_MARKS

UNIT = re.compile(r"\([^()]+\)$")


@pytest.fixture(scope="module")
def heading() -> xr.Dataset:
    """Position x heading: 3 headings on a 9 x 7 grid (maps averaged over the heading)."""
    config = aacas.experiments.position_test(("both",), n=9)
    axes = [aacas.Axis(field="pursuer.heading", linspace=(-3.0, 3.0, 3)), *config.axes]
    config = config.model_copy(update={"axes": axes, "name": "position x heading, both variant"})
    return aacas.run_sweep(config)


def _sampled() -> xr.Dataset:
    rng = np.random.default_rng(3)
    px = np.r_[0.004689, rng.uniform(0.0, 20.0, 4094), 19.99]
    py = np.r_[-9.998, rng.uniform(-10.0, 10.0, 4094), 9.997]
    collided = (px < 10.0) & (np.abs(py) < 5.0)
    ds = xr.Dataset(
        {"outcome": (("sample",), np.where(collided, 0, 2).astype(np.int8))},
        coords={"pursuer_x": ("sample", px), "pursuer_y": ("sample", py)},
    )
    for dim in ("pursuer_x", "pursuer_y"):
        ds[dim].attrs["units"] = "m"
    return ds


def _crowded() -> aacas.Scenario:
    return aacas.Scenario.from_dict(
        {
            "pursuers": [
                {"kind": "lead_point", "x": 12.0, "y": 5.0},
                {"kind": "pure_pursuit", "x": 15.0, "y": -6.0, "speed": 3.0, "u_max": 1.5},
            ],
            "obstacles": [{"coeffs_x": [30.0, -2.0, 0.0], "coeffs_y": [1.0, 0.0, 0.05]}],
        },
        base=aacas.preset("paper-v1"),
    )


def _figures(heading: xr.Dataset) -> Iterator[tuple[str, Figure]]:
    from aacas.plots import (
        animation,
        failure_map,
        reach_map,
        sample_map,
        trajectories,
        vector_field,
    )

    title = "position x heading, both variant: averaged over pursuer_heading\n96.96 % success"
    one = heading.isel(pursuer_heading=1)
    yield "outcome map", failure_map(one, "pursuer_x", "pursuer_y", marks=POSITION_MARKS)
    yield "averaged map", failure_map(heading, "pursuer_x", "pursuer_y", title=title)
    yield (
        "min_separation map",
        failure_map(
            heading,
            "pursuer_x",
            "pursuer_y",
            var="min_separation",
            title=title,
            marks=POSITION_MARKS,
        ),
    )
    unavoidable = np.hypot(one["pursuer_x"], one["pursuer_y"]) < 3.0
    yield (
        "reach map",
        reach_map(
            one["collided"],
            unavoidable.transpose(*one["collided"].dims),
            "pursuer_x",
            "pursuer_y",
            title="position\n93.36 % success of 2,500 episodes",
            marks=POSITION_MARKS,
        ),
    )
    yield (
        "sample map",
        sample_map(_sampled(), "pursuer_x", "pursuer_y", title="sampled", marks=POSITION_MARKS),
    )
    scenario = _crowded()
    _, traj = aacas.record(aacas.build_setup(scenario))
    long = f"{title}: pursuer_heading = 0, pursuer_x = 6.154, pursuer_y = -1.795\ngoal after 8 s"
    yield "trajectories", trajectories(traj, title=long, goal=(20.0, 0.0), collision_radius=2.0)
    anim = animation(traj, title=long, goal=(20.0, 0.0), collision_radius=2.0, max_frames=10)
    anim.update(int(anim.frames[len(anim.frames) // 2]))
    yield "animation frame", anim.figure
    yield "vector field", vector_field()


def _report_figures(heading: xr.Dataset, monkeypatch: pytest.MonkeyPatch) -> list[Figure]:
    from aacas.outputs import report

    figs: list[Figure] = []
    monkeypatch.setattr(report, "_png", lambda fig, dpi=90: figs.append(fig) or b"")
    config = aacas.experiments.position_test(("both",), n=9)
    axes = [aacas.Axis(field="pursuer.heading", linspace=(-3.0, 3.0, 3)), *config.axes]
    report._maps(config.model_copy(update={"axes": axes}), heading)
    return figs


def _rl_frame() -> Figure:
    from aacas.rl import render
    from aacas.rl.game import Game

    game = Game(_crowded(), 1)
    game.start([0])
    renderer = render.Renderer(game)
    renderer.frame(0)
    assert renderer._figure is not None
    return renderer._figure[0]


def _check(name: str, fig: Figure) -> list[str]:
    """What is wrong with ``fig``'s layout, one line each."""
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()  # type: ignore[attr-defined]
    box = fig.bbox
    problems = []

    def inside(extent: object) -> bool:
        x0, y0, x1, y1 = extent.extents  # type: ignore[attr-defined]
        return x0 >= box.x0 - 1 and y0 >= box.y0 - 1 and x1 <= box.x1 + 1 and y1 <= box.y1 + 1

    hidden = set()  # labels of ticks outside the axes' view are not drawn
    for ax in fig.axes:
        for axis in (ax.xaxis, ax.yaxis):
            lo, hi = sorted(axis.get_view_interval())
            for tick in axis.get_major_ticks() + axis.get_minor_ticks():
                if not lo - 1e-9 <= tick.get_loc() <= hi + 1e-9:
                    hidden |= {id(tick.label1), id(tick.label2)}
    for text in fig.findobj(Text):
        if id(text) in hidden or not text.get_visible() or not text.get_text().strip():
            continue
        if not inside(text.get_window_extent(renderer)):
            problems.append(f"{name}: text {text.get_text()!r} is clipped")
    for ax in fig.axes:
        if not ax.get_visible():
            continue
        for label in (ax.get_xlabel(), ax.get_ylabel()):
            if label and not UNIT.search(label):
                problems.append(f"{name}: axis label {label!r} has no unit")
        legends = [ax.get_legend()] if ax.get_legend() else []
        for leg in legends:
            if not inside(leg.get_window_extent(renderer)):
                problems.append(f"{name}: a key is cut off")
    for leg in fig.legends:
        if not inside(leg.get_window_extent(renderer)):
            problems.append(f"{name}: a key is cut off")
    return problems


def test_every_figure_kind_fits_its_figure_and_labels_its_units(
    heading: xr.Dataset, monkeypatch: pytest.MonkeyPatch
) -> None:
    problems: list[str] = []
    for name, fig in _figures(heading):
        problems += _check(name, fig)
        plt.close(fig)
    for k, fig in enumerate(_report_figures(heading, monkeypatch)):
        problems += _check(f"report map {k}", fig)
        plt.close(fig)
    problems += _check("RL frame", _rl_frame())
    assert not problems, "\n".join(problems)


def test_reproduction_figures_fit(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from aacas.outputs import reproduce

    small = {
        "position": aacas.run_sweep(aacas.experiments.position_test(n=9)),
        "velocity": aacas.run_sweep(aacas.experiments.velocity_test(n=9)),
        "restricted": aacas.run_sweep(aacas.experiments.restricted_test(n=9)),
    }
    cases = [(t, str(v)) for t in ("position", "velocity") for v in small[t]["variant"].values]
    cases += [("restricted", f"u_max={u:g}") for u in small["restricted"]["u_max"].values]
    rows = [SimpleNamespace(test=t, case=c, ours=50.0) for t, c in cases]
    problems: list[str] = []
    titles: list[str] = []

    def check(fig: Figure, path: Path, dpi: int) -> Path:
        problems.extend(_check(path.name, fig))
        titles.append(" ".join(t.get_text() for t in fig.findobj(Text)))
        return path

    monkeypatch.setattr(reproduce, "_save", check)
    for job in reproduce._figure_jobs(small, rows, tmp_path):  # type: ignore[arg-type]
        if isinstance(job, reproduce._Maps):
            reproduce._draw_maps(job)
        else:
            reproduce._draw(job)
    assert len(titles) == 9
    assert not problems, "\n".join(problems)


def test_sample_map_bins_follow_the_sample_count_and_sparse_bins_show() -> None:
    from aacas.plots import default_bins, sample_map

    assert default_bins(4096) == 20 and default_bins(65536) == 81 and default_bins(3) == 2
    ds = _sampled()
    fig = sample_map(ds, "pursuer_x", "pursuer_y", min_samples=9)
    texts = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert texts[0].startswith("4,096 samples in 20 x 20 bins")
    hatched = fig.axes[0].collections[1]
    assert hatched.get_hatch() == "///" and hatched.get_alpha() != 0.0
    assert [t.get_text() for t in fig.axes[0].get_xticklabels()][0] == "0"
    assert [t.get_text() for t in fig.axes[0].get_yticklabels()][0] == "-10"
    plt.close(fig)


def test_every_figure_kind_draws_the_same_marks() -> None:
    from matplotlib.colors import to_hex

    from aacas import style
    from aacas.plots import animation, failure_map, trajectories

    _, traj = aacas.record(aacas.build_setup(_crowded()))
    fig = trajectories(traj, goal=(20.0, 0.0), collision_radius=2.0)
    anim = animation(traj, goal=(20.0, 0.0), collision_radius=2.0, max_frames=5)
    one = aacas.run_sweep(aacas.experiments.position_test(("both",), n=5))
    mapped = failure_map(one, "pursuer_x", "pursuer_y", marks=POSITION_MARKS)
    for f in (fig, anim.figure, mapped):
        lines = f.axes[0].get_lines()
        starts = [x for x in lines if x.get_marker() == "o" and x.get_markerfacecolor() == "white"]
        goals = [x for x in lines if x.get_marker() == "*"]
        assert starts and len(goals) == 1
        assert to_hex(goals[0].get_markerfacecolor()) == to_hex("gold")
        assert to_hex(starts[0].get_markeredgecolor()) == to_hex(style.EVADER_COLOUR)
        plt.close(f)
