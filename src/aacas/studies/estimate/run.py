"""An estimate as a study: the ``[estimate]`` table, the run, its outputs and its resume log.

``aacas estimate CONFIG --out DIR`` reads a scenario TOML with an ``[estimate]`` table
(:class:`EstimateConfig`), estimates ``P(failure)`` under the table's encounter
distribution with one estimator, searches the most likely failure, and writes
``DIR/estimate.json``, ``DIR/most_likely.toml`` (replay it with ``aacas simulate``) and
``DIR/most_likely.png``. Every engine batch it simulates is logged under
``DIR/evaluations/`` as it finishes: the estimators are deterministic given the seed,
so a rerun of an interrupted estimate reads the logged batches back (each checked
against a hash of its inputs) instead of simulating them again.
"""

from __future__ import annotations

import hashlib
import json
import math
import time
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray
from pydantic import BaseModel, Field, ValidationError

from aacas.core.errors import ConfigError
from aacas.core.units import STRICT
from aacas.scenario.models import MAX_SEED, Scenario, format_validation_error
from aacas.studies.estimate import estimators
from aacas.studies.estimate.encounter import Encounter
from aacas.studies.estimate.problem import EncounterProblem, Failure, MarginFn

Method = Literal["monte_carlo", "cross_entropy", "splitting"]
#: The most simulations one option may ask for.
MAX_SIMS = 10**9


class EstimateConfig(BaseModel):
    """How to estimate ``P(failure)``: the ``[estimate]`` table of a scenario file."""

    model_config = STRICT

    method: Method = Field("cross_entropy", description="the estimator")
    failure: Failure = Field("collision", description="collision or loss_of_well_clear")
    seed: int = Field(0, ge=0, le=MAX_SEED, description="seed of the estimator's draws (-)")
    samples: int = Field(
        100_000,
        ge=1,
        le=MAX_SIMS,
        description="monte_carlo: episodes; cross_entropy: episodes of the final stage (-)",
    )
    level_samples: int = Field(
        2_000, ge=10, le=MAX_SIMS, description="cross_entropy: episodes per adaptive level (-)"
    )
    particles: int = Field(1_000, ge=10, le=MAX_SIMS, description="splitting: particles (-)")
    quantile: float = Field(
        0.1,
        gt=0.0,
        lt=1.0,
        description="cross_entropy: elite fraction; splitting: fraction killed per level (-)",
    )
    confidence: float = Field(0.95, gt=0.0, lt=1.0, description="level of the interval (-)")
    batch: int = Field(65_536, ge=1, le=MAX_SIMS, description="episodes per engine call (-)")
    most_likely: bool = Field(True, description="also search the most likely failure")
    encounter: Encounter = Field(description="the encounter distribution")

    @classmethod
    def from_table(cls, table: Mapping[str, Any]) -> EstimateConfig:
        """The table validated; errors as a :class:`ConfigError` naming the field."""
        try:
            return cls.model_validate(dict(table))
        except ValidationError as err:
            raise ConfigError(format_validation_error(err, "estimate", cls)) from None


def load(
    path: str | Path,
    overrides: Mapping[str, Any] | None = None,
    sets: Mapping[str, Any] | None = None,
) -> tuple[Scenario, EstimateConfig]:
    """A scenario file with an ``[estimate]`` table: the scenario and the config.

    Args:
        path: the TOML file; its top-level fields are a scenario over ``preset``.
        overrides: ``[estimate]`` values to set on top (the command line's options).
        sets: scenario fields to set (``--set``).
    """
    from aacas.scenario.presets import preset
    from aacas.sweeps.sweep import load_toml

    data = dict(load_toml(path))
    table = data.pop("estimate", None)
    if table is None:
        raise ConfigError(f"{path}: no [estimate] table (method, failure, the encounter)")
    if not isinstance(table, Mapping):
        raise ConfigError(f"estimate = {table!r}: expected a table")
    name = data.pop("preset", "paper-v1")
    if not isinstance(name, str):
        raise ConfigError(f"preset = {name!r}: expected a preset name")
    scenario = Scenario.from_dict(data, base=preset(name))
    if sets:
        scenario = scenario.with_values(sets)
    cfg = EstimateConfig.from_table({**table, **(overrides or {})})
    cfg.encounter.check(scenario)
    return scenario, cfg


@dataclass(frozen=True)
class EstimateRun:
    """An estimate and its most likely failure.

    Attributes:
        estimate: the estimator's result.
        most_likely: the most likely failure found (``None`` if not searched).
        replay: its scenario, which ``aacas simulate`` replays (``None`` if none found).
        physical_log_density: the log density of its drawn values in their own units.
        simulations: episodes simulated in all, logged batches read back included.
        read_back: of those, the episodes read back from the log.
        wall: seconds the run took.
    """

    estimate: estimators.Estimate
    most_likely: estimators.Failure | None
    replay: Scenario | None
    physical_log_density: float
    simulations: int
    read_back: int
    wall: float

    def record(self, cfg: EstimateConfig) -> dict[str, Any]:
        """What ``estimate.json`` holds."""
        est = asdict(self.estimate)
        est["rel_error"] = self.estimate.rel_error
        out: dict[str, Any] = {
            "config": cfg.model_dump(mode="json"),
            "estimate": est,
            "simulations": self.simulations,
            "read_back": self.read_back,
            "wall_s": self.wall,
        }
        if self.most_likely is not None:
            f = self.most_likely
            out["most_likely"] = {
                "found": f.found,
                "z": [float(v) for v in f.z],
                "id": int(f.id),
                "log_likelihood": f.log_likelihood,
                "physical_log_density": self.physical_log_density,
                "margin": f.margin,
                "simulations": f.n_sims,
            }
        return out


def stall_note(est: estimators.Estimate) -> str:
    """What to say of an estimate whose adaptive levels stopped short of failure, else ``""``.

    Cross-entropy's final estimate is unbiased for any proposal, but a proposal whose
    levels never reached 0 is not focused on the failures: its error is larger than it
    need be, and where the failure is not rare (a percent or more) Monte Carlo is as good.
    """
    levels = est.detail.get("levels") or []
    if est.method != "cross_entropy" or est.detail.get("reached", True) or not levels:
        return ""
    last = levels[-1].get("level")
    return (
        f"the cross-entropy levels stopped at margin {last:.3g} after {len(levels)} levels, "
        "short of 0: the estimate is unbiased but its proposal is not focused on the "
        "failures (for a failure of a percent or more, --method monte_carlo is as good)"
    )


class EvaluationLog:
    """A margin function that logs each call's margins under a folder, and reads them back.

    Call ``k`` is stored as ``NNNNNN.npz`` with a hash of its inputs: a rerun that makes
    the same calls (the estimators are deterministic given their seed) reads them back.

    Raises:
        ConfigError: a logged call whose inputs differ (the folder is another run's).
    """

    def __init__(self, margin: MarginFn, folder: Path | None) -> None:
        self.margin = margin
        self.folder = folder
        self.calls = 0
        self.reused = 0

    def __call__(self, z: NDArray[np.float64], ids: NDArray[np.int64]) -> NDArray[np.float64]:
        """The margins of ``z`` with nuisance ids ``ids``, simulated or read back."""
        z = np.ascontiguousarray(z, dtype=float)
        ids = np.ascontiguousarray(ids, dtype=np.int64)
        key = hashlib.sha256(z.tobytes() + ids.tobytes()).hexdigest()
        path = None if self.folder is None else self.folder / f"{self.calls:06d}.npz"
        self.calls += 1
        if path is not None and path.exists():
            with np.load(path) as f:
                if str(f["key"]) != key:
                    raise ConfigError(
                        f"{path.parent}: logged simulations of another estimate (the config "
                        "or the code changed); remove the folder or use another --out"
                    )
                self.reused += len(ids)
                return np.array(f["margin"], dtype=float)
        m = self.margin(z, ids)
        if path is not None:
            from aacas.core.atomic import atomic_path

            path.parent.mkdir(parents=True, exist_ok=True)
            with atomic_path(path) as tmp, open(tmp, "wb") as fh:
                np.savez(fh, key=np.array(key), margin=m)
        return m


def estimate(
    scenario: Scenario,
    cfg: EstimateConfig,
    *,
    engine: str = "auto",
    workers: int = 1,
    log: Path | None = None,
    progress: Callable[[int], None] | None = None,
) -> EstimateRun:
    """Estimate ``P(failure)`` of ``scenario`` under ``cfg``'s encounter distribution.

    Args:
        scenario: the game.
        cfg: the estimator, its options and the distribution.
        engine: the engine of every batch.
        workers: CPUs per batch.
        log: a folder to log the simulated batches in (an interrupted run resumes).
        progress: called with the number of episodes of each batch done.
    """
    t0 = time.perf_counter()
    problem = EncounterProblem(
        scenario, cfg.encounter, cfg.failure, engine=engine, workers=workers, batch=cfg.batch
    )
    margin = EvaluationLog(problem.margin, log)
    dim = problem.dim
    if dim == 0:
        raise ConfigError("estimate.encounter: no drawn variable (every one is a fixed number)")
    common: dict[str, Any] = {"seed": cfg.seed, "confidence": cfg.confidence, "progress": progress}
    if cfg.method == "monte_carlo":
        est = estimators.monte_carlo(margin, dim, n=cfg.samples, **common)
    elif cfg.method == "cross_entropy":
        est = estimators.cross_entropy(
            margin,
            dim,
            n_level=cfg.level_samples,
            quantile=cfg.quantile,
            n_final=cfg.samples,
            **common,
        )
    else:
        est = estimators.splitting(
            margin, dim, n_particles=cfg.particles, kill=cfg.quantile, **common
        )
    found: estimators.Failure | None = None
    replay: Scenario | None = None
    density = math.nan
    if cfg.most_likely:
        found = estimators.most_likely_failure(margin, dim, seed=cfg.seed, progress=progress)
        if found.found:
            replay = problem.replay(found.z, found.id)
            density = float(cfg.encounter.physical_log_density(found.z[None, :])[0])
    sims = problem.simulated[0] + margin.reused
    return EstimateRun(est, found, replay, density, sims, margin.reused, time.perf_counter() - t0)


def write_outputs(run: EstimateRun, cfg: EstimateConfig, out: Path) -> list[Path]:
    """``estimate.json``, and ``most_likely.toml`` and ``.png`` where a failure was found.

    All or none (:func:`~aacas.core.atomic.atomic_folder`).
    """
    from aacas.core.atomic import atomic_folder, placed

    with atomic_folder(out) as stage:
        files = _write(run, cfg, stage)
    return placed(files, stage, out)


def _write(run: EstimateRun, cfg: EstimateConfig, out: Path) -> list[Path]:
    from aacas.core.atomic import write_text
    from aacas.studies.falsify.io import scenario_toml

    written = [write_text(out / "estimate.json", json.dumps(run.record(cfg), indent=2) + "\n")]
    if run.replay is not None and run.most_likely is not None:
        toml = out / "most_likely.toml"
        header = (
            f"# aacas estimate: the most likely {cfg.failure} found, log-likelihood "
            f"{run.most_likely.log_likelihood:.6g} (latent), margin {run.most_likely.margin:.6g}; "
            f"replay with: aacas simulate {toml.name}\n"
        )
        written.append(write_text(toml, header + scenario_toml(run.replay)))
        written.append(_figure(run, cfg, out / "most_likely.png"))
    return written


def _figure(run: EstimateRun, cfg: EstimateConfig, path: Path) -> Path:
    from aacas.core.atomic import atomic_path
    from aacas.engines import record
    from aacas.plots import trajectories
    from aacas.scenario.build import build_setup

    assert run.replay is not None and run.most_likely is not None
    _, traj = record(build_setup(run.replay))
    title = (
        f"most likely {cfg.failure.replace('_', ' ')}: log-likelihood "
        f"{run.most_likely.log_likelihood:.2f}"
    )
    fig = trajectories(
        traj,
        title=title,
        goal=(run.replay.evader.goal_x, run.replay.evader.goal_y),
        collision_radius=run.replay.collision_radius,
    )
    import matplotlib.pyplot as plt

    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110)
    plt.close(fig)
    return path
