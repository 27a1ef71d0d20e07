"""One episode end to end: simulate it, keep its trajectories, write them as files."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from aacas.core.atomic import atomic_folder, placed, write_file, write_text
from aacas.core.schema import Outcome, Outcomes
from aacas.engines import Trajectories, record
from aacas.scenario.build import build_setup
from aacas.scenario.models import Scenario


@dataclass(frozen=True)
class Episode:
    """A recorded episode: its scenario, outcome and trajectories."""

    scenario: Scenario
    outcomes: Outcomes
    trajectories: Trajectories

    @property
    def steps(self) -> int:
        """Steps taken."""
        return int(self.outcomes.steps[0])

    @property
    def outcome(self) -> str:
        """``"collision"``, ``"goal"`` or ``"timeout"``."""
        return Outcome(int(self.outcomes.outcome[0])).name.lower()

    def columns(self) -> dict[str, np.ndarray]:
        """The trajectories as named columns, one row per recorded time (t = 0 included)."""
        traj = self.trajectories
        n = self.steps + 1 if traj.steps is None else int((traj.steps <= self.steps).sum())
        cols = {
            "t": traj.t[:n],
            "evader_x": traj.evader.x[:n, 0],
            "evader_y": traj.evader.y[:n, 0],
            "evader_heading": traj.evader.heading[:n, 0],
        }
        for j, p in enumerate(traj.pursuers):
            name = "pursuer" if j == 0 else f"pursuer{j}"
            cols |= {
                f"{name}_x": p.x[:n, 0],
                f"{name}_y": p.y[:n, 0],
                f"{name}_heading": p.heading[:n, 0],
            }
        for k in range(traj.obstacles_x.shape[2]):
            cols |= {
                f"obstacle{k}_x": traj.obstacles_x[:n, 0, k],
                f"obstacle{k}_y": traj.obstacles_y[:n, 0, k],
            }
        return cols

    def summary(self) -> str:
        """One line: outcome, steps, time and minimum separation."""
        o = self.outcomes
        return (
            f"{self.outcome}: {self.steps} steps, t = {float(o.end_time[0]):.2f} s, "
            f"min separation {float(o.min_separation[0]):.3f} m"
        )

    def write_csv(self, path: Path, option: str | None = None) -> Path:
        """Write :meth:`columns` as a CSV file (a header line, then one row per time).

        Raises:
            ConfigError: the file cannot be written.
        """
        cols = self.columns()
        table = np.column_stack(list(cols.values()))
        return write_file(
            path,
            lambda tmp: np.savetxt(
                tmp, table, delimiter=",", header=",".join(cols), comments="", fmt="%.9g"
            ),
            option,
        )

    def write(self, out: Path) -> list[Path]:
        """Write ``trajectory.csv``, ``scenario.json`` and ``trajectory.png`` under ``out``.

        All or none of them (:func:`~aacas.core.atomic.atomic_folder`).

        Raises:
            ConfigError: ``out`` cannot be written (a file in its way, no space left, ...).
        """
        out = Path(out)
        with atomic_folder(out) as stage:
            files = self._write(stage)
        return placed(files, stage, out)

    def _write(self, out: Path) -> list[Path]:
        from aacas.outputs.replay import scenario_label
        from aacas.plots import trajectories

        csv = self.write_csv(out / "trajectory.csv")
        config = write_text(out / "scenario.json", self.scenario.model_dump_json(indent=2))
        sc = self.scenario
        end = float(self.outcomes.end_time[0])
        fig = trajectories(
            self.trajectories,
            title=f"{scenario_label(sc)}\n{self.outcome} after {end:.2f} s",
            goal=(sc.evader.goal_x, sc.evader.goal_y),
            collision_radius=sc.collision_radius,
        )
        png = write_file(out / "trajectory.png", lambda tmp: fig.savefig(tmp, dpi=110))
        return [csv, png, config]


def run_episode(scenario: Scenario, stride: int | None = None) -> Episode:
    """Simulate one episode of ``scenario`` and keep its trajectories.

    Args:
        scenario: the episode.
        stride: keep every ``stride``-th step (default: :func:`aacas.engines.record_stride`,
            every step up to 10,000 steps, else at most 10,000 frames).
    """
    out, traj = record(build_setup(scenario), stride=stride)
    return Episode(scenario, out, traj)


__all__ = ["Episode", "run_episode"]
