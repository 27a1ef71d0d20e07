"""``aacas replay``: re-simulate one cell of a sweep and draw (or animate) it.

A cell is named by its coordinates (``pursuer_x=6.1,pursuer_y=-2``); each value is
matched to the nearest grid value (numeric axes) or exactly (categorical axes,
whose values are strings), and a sampled sweep's ``sample`` by its index. The
cell's scenario is the sweep's scenario with every field of each axis (the axis's
``field`` and its ``also`` fields) set to the cell's value; it is re-simulated
with :func:`aacas.record`, which keeps every state, and its outcome is compared
with the stored one.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from contextlib import AbstractContextManager, nullcontext
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from aacas.core.args import nearest_index
from aacas.core.atomic import check_output_file, write_file
from aacas.core.errors import ConfigError
from aacas.engines.game import Outcome, Outcomes, Trajectories, record
from aacas.scenario.build import build_setup
from aacas.scenario.models import Scenario
from aacas.sweeps.sweep import SAMPLE_DIM, SweepConfig

#: Animations are subsampled to at most this many frames.
MAX_FRAMES = 150


def parse_cell(items: Sequence[str]) -> dict[str, str]:
    """``["a=1,b=2", "c=x"]`` -> ``{"a": "1", "b": "2", "c": "x"}``."""
    out: dict[str, str] = {}
    for item in items:
        for part in item.split(","):
            if not part.strip():
                continue
            if "=" not in part:
                raise ConfigError(f"--cell expects AXIS=VALUE[,AXIS=VALUE...], got {part!r}")
            key, value = part.split("=", 1)
            out[key.strip()] = value.strip()
    return out


@dataclass(frozen=True)
class Cell:
    """A picked cell: its index along each dim, the values there, what was asked."""

    index: dict[str, int]
    values: dict[str, Any]
    asked: dict[str, str]

    def describe(self) -> str:
        """E.g. ``pursuer_x = 6.122 (nearest to 6.1), pursuer_y = -2.041 (nearest to -2)``."""
        parts = []
        for dim, value in self.values.items():
            text = f"{dim} = {_fmt(value)}"
            asked = self.asked.get(dim)
            if asked is not None and isinstance(value, float) and not _same(asked, value):
                text += f" (nearest to {asked})"
            parts.append(text)
        return ", ".join(parts)

    def coordinates(self) -> str:
        """The cell's values, e.g. ``pursuer_x = 6.122, pursuer_y = -2.041`` (4 figures)."""
        return ", ".join(
            f"{dim} = {value:.4g}" if isinstance(value, float) else f"{dim} = {value}"
            for dim, value in self.values.items()
        )


def scenario_label(scenario: Scenario) -> str:
    """One line naming an episode by its start: each pursuer's start and the evader's goal."""
    parts = [
        f"evader variant {getattr(scenario.evader, 'variant', scenario.evader.kind)}, goal "
        f"({scenario.evader.goal_x:g}, {scenario.evader.goal_y:g})"
    ]
    active = [p for p in scenario.pursuers if getattr(p, "enabled", True)]
    for j, p in enumerate(active):
        name = "pursuer" if len(active) == 1 else f"pursuer {j}"
        heading = f"{p.heading:.3g} rad" if isinstance(p.heading, float) else str(p.heading)
        parts.append(f"{name} from ({p.x:g}, {p.y:g}), heading {heading}")
    return "; ".join(parts)


def _fmt(value: Any) -> str:
    return f"{value:.6g}" if isinstance(value, float) else str(value)


def _same(asked: str, value: float) -> bool:
    try:
        return bool(np.isclose(float(asked), value, rtol=1e-6, atol=1e-9))
    except ValueError:
        return False


def pick_cell(ds: Any, spec: Mapping[str, str]) -> Cell:
    """The grid cell nearest ``spec`` (``{dim: value as text}``) in a sweep result.

    Every dim of the result must be named, except those of length one.
    """
    dims = [str(d) for d in ds["outcome"].dims]
    unknown = [k for k in spec if k not in dims]
    if unknown:
        raise ConfigError(f"--cell {unknown[0]}: not an axis of this sweep; axes: {dims}")
    index: dict[str, int] = {}
    values: dict[str, Any] = {}
    missing = [d for d in dims if d not in spec and ds.sizes[d] > 1]
    if missing:
        ranges = "; ".join(_range(ds, d) for d in missing)
        raise ConfigError(f"--cell needs a value for every axis; missing: {ranges}")
    for dim in dims:
        coord = ds[dim].values if dim in ds.coords else np.arange(ds.sizes[dim])
        raw = spec.get(dim)
        if raw is None:
            i = 0
        elif dim == SAMPLE_DIM:
            try:
                i = int(raw)
            except ValueError:
                raise ConfigError(f"--cell sample={raw}: expects a sample index") from None
            if not 0 <= i < ds.sizes[dim]:
                raise ConfigError(f"--cell sample={raw}: out of range 0-{ds.sizes[dim] - 1}")
        elif np.issubdtype(np.asarray(coord).dtype, np.number):
            try:
                target = float(raw)
            except ValueError:
                raise ConfigError(f"--cell {dim}={raw}: expects a number") from None
            i = nearest_index(f"--cell {dim}", coord, target)
        else:
            names = [str(v) for v in coord]
            if raw not in names:
                raise ConfigError(f"--cell {dim}={raw}: not a value of the axis; values: {names}")
            i = names.index(raw)
        index[dim] = i
        if dim == SAMPLE_DIM:
            values[dim] = i
        else:
            value = coord[i]
            values[dim] = value.item() if hasattr(value, "item") else value
    return Cell(index, values, dict(spec))


def _range(ds: Any, dim: str) -> str:
    if dim == SAMPLE_DIM:
        return f"sample (index 0-{ds.sizes[dim] - 1})"
    values = ds[dim].values
    if np.issubdtype(values.dtype, np.number):
        return f"{dim} ({_fmt(float(values.min()))} to {_fmt(float(values.max()))})"
    return f"{dim} ({', '.join(str(v) for v in values)})"


def cell_values(config: SweepConfig, cell: Cell) -> dict[str, Any]:
    """The scenario fields a cell sets: each axis's field and ``also`` fields."""
    values: dict[str, Any] = {}
    for axis in config.grid_axes:
        value = axis.points()[cell.index[axis.dim]]
        for f in axis.fields:
            values[f] = value
    if config.sampling is not None:
        samples = config.samples()
        for axis in config.sampled_axes:
            value = float(samples[axis.dim][cell.index[SAMPLE_DIM]])
            for f in axis.fields:
                values[f] = value
    return values


def cell_scenario(config: SweepConfig, cell: Cell) -> Scenario:
    """The scenario of one cell of a sweep."""
    return config.scenario.with_values(cell_values(config, cell))


@dataclass(frozen=True)
class Replay:
    """A re-simulated cell."""

    cell: Cell
    scenario: Scenario
    stored: int
    outcomes: Outcomes
    trajectories: Trajectories

    @property
    def outcome(self) -> int:
        """The replayed outcome (0 collision, 1 goal, 2 time-out)."""
        return int(self.outcomes.outcome[0])

    @property
    def matches(self) -> bool:
        """True when the replayed outcome equals the stored one."""
        return self.outcome == self.stored


def outcome_name(code: int) -> str:
    """``collision``, ``goal``, ``timeout`` (``not computed`` for -1)."""
    return "not computed" if code < 0 else Outcome(code).name.lower()


def replay(config: SweepConfig, ds: Any, spec: Mapping[str, str]) -> Replay:
    """Pick the cell nearest ``spec``, rebuild its scenario and re-simulate it."""
    cell = pick_cell(ds, spec)
    scenario = cell_scenario(config, cell)
    dims = [str(d) for d in ds["outcome"].dims]
    stored = int(ds["outcome"].isel({d: cell.index[d] for d in dims}).values)
    # The cell's own episode index (its flat index in the result) keys its random draws.
    flat = int(np.ravel_multi_index(tuple(cell.index[d] for d in dims), ds["outcome"].shape))
    outcomes, traj = record(build_setup(scenario, episodes=np.array([flat])))
    return Replay(cell, scenario, stored, outcomes, traj)


def check_animation_path(path: Path, option: str | None = None) -> None:
    """Fail early (before simulating) where an animation cannot be written.

    Its missing folders may be made (:func:`~aacas.core.atomic.check_output_file`).
    """
    from matplotlib.animation import FFMpegWriter

    suffix = path.suffix.lower()
    if suffix == ".mp4" and not FFMpegWriter.isAvailable():
        raise ConfigError(f"--mp4 {path}: ffmpeg is not installed (not on PATH); use --gif")
    if suffix not in (".gif", ".mp4"):
        raise ConfigError(f"{path}: an animation is written as .gif or .mp4")
    check_output_file(path, option, parents=True)


def episode_title(outcomes: Outcomes) -> str:
    """E.g. ``collision after 3.21 s``."""
    return f"{outcome_name(int(outcomes.outcome[0]))} after {float(outcomes.end_time[0]):.2f} s"


def draw(scenario: Scenario, outcomes: Outcomes, traj: Trajectories, title: str) -> Any:
    """The trajectories' figure (evader, pursuer, goal, collision circle)."""
    from aacas.plots import trajectories

    return trajectories(
        traj,
        title=title,
        goal=(scenario.evader.goal_x, scenario.evader.goal_y),
        collision_radius=scenario.collision_radius,
    )


def animate(
    scenario: Scenario,
    traj: Trajectories,
    path: Path,
    *,
    title: str | None = None,
    max_frames: int = MAX_FRAMES,
    fps: int = 15,
    option: str | None = None,
    name: str | None = None,
    progress: Callable[[int], AbstractContextManager[Callable[[int], None]]] | None = None,
) -> int:
    """Write an animation of one episode (``.gif`` or ``.mp4``); return its frame count.

    Its title's first line is ``name`` (default: :func:`scenario_label`), then ``title``.

    Whole or not at all, its missing folders made (and removed again on failure).
    ``progress(frames)``, if given, is entered around the writing; the callback it
    gives is called with 1 after each frame.

    Raises:
        ConfigError: ``path`` cannot be written; ``option`` (the command-line option
            that named it) starts the message.
    """
    import matplotlib.pyplot as plt

    from aacas.plots import animation, save_animation

    check_animation_path(path, option)
    heading = scenario_label(scenario) if name is None else name
    anim = animation(
        traj,
        title=heading + (f"\n{title}" if title else ""),
        goal=(scenario.evader.goal_x, scenario.evader.goal_y),
        collision_radius=scenario.collision_radius,
        max_frames=max_frames,
    )
    try:
        with progress(len(anim.frames)) if progress else nullcontext(None) as advance:
            write_file(
                path,
                lambda tmp: save_animation(anim, tmp, fps=fps, progress=advance),
                option,
                parents=True,
            )
    except RuntimeError as exc:
        raise ConfigError(str(exc)) from None
    finally:
        plt.close(anim.figure)
    return len(anim.frames)
