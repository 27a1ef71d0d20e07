"""``aacas estimate``: the probability of a failure under an encounter distribution."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Annotated, Any

import typer

from aacas.cli.common import (
    EngineOption,
    SetOption,
    WorkersOption,
    _check_engine,
    _guarded,
    _parse_sets,
    _writes,
    console,
    err_console,
)
from aacas.core.atomic import check_output_folder


class _Ticker:
    """Progress on stderr: a line of simulations done every few seconds (no total is known).

    Each estimator calls it with its own running count; a count that falls starts the
    next search (the most likely failure's), whose count adds to the earlier ones.
    """

    def __init__(self) -> None:
        from aacas.core.progress import interval

        self.t0 = time.monotonic()
        self.last = self.t0
        self.every = interval()
        self.base = 0
        self.count = 0
        self.done = 0

    def __call__(self, done: int) -> None:
        from aacas.core.progress import duration

        if done < self.count:
            self.base += self.count
        self.count = int(done)
        self.done = self.base + self.count
        now = time.monotonic()
        if now - self.last >= self.every:
            self.last = now
            err_console.print(
                f"estimate: {self.done:,} simulations done, {duration(now - self.t0)} elapsed",
                highlight=False,
            )


@_guarded
@_writes
def estimate(
    config: Annotated[Path, typer.Argument(help="Scenario TOML with an [estimate] table.")],
    out: Annotated[Path, typer.Option(help="Output folder.")] = Path("estimate"),
    method: Annotated[
        str | None,
        typer.Option(help="monte_carlo, cross_entropy or splitting (overrides the file)."),
    ] = None,
    failure: Annotated[
        str | None,
        typer.Option(help="collision or loss_of_well_clear (overrides the file)."),
    ] = None,
    seed: Annotated[
        int | None, typer.Option(help="Seed of the estimator (overrides the file).")
    ] = None,
    sets: SetOption = None,
    workers: WorkersOption = None,
    engine: EngineOption = "auto",
) -> None:
    """Estimate P(failure) under the config's encounter distribution, and the most likely failure.

    Prints the estimate with its interval, the simulations used and the effective
    sample size; writes OUT/estimate.json, and OUT/most_likely.toml (replay it with
    'aacas simulate') and OUT/most_likely.png where a failure was found. The
    simulated batches are logged under OUT/evaluations: rerun the same command to
    resume an interrupted estimate.
    """
    from aacas.studies.estimate.run import estimate as run_estimate
    from aacas.studies.estimate.run import load, stall_note, write_outputs

    _check_engine(engine)
    overrides: dict[str, Any] = {
        k: v for k, v in (("method", method), ("failure", failure), ("seed", seed)) if v is not None
    }
    scenario, cfg = load(config, overrides, _parse_sets(sets))
    check_output_folder(out)
    log = out / "evaluations"
    if log.is_dir() and any(log.iterdir()):
        err_console.print(f"resuming: reading the simulations logged in {log}", highlight=False)
    run = run_estimate(
        scenario, cfg, engine=engine, workers=workers or 1, log=log, progress=_Ticker()
    )
    written = write_outputs(run, cfg, out)
    est = run.estimate
    pct = int(round(100 * est.confidence))
    console.print(
        f"P({cfg.failure.replace('_', ' ')}) = {est.p:.4g} ({pct} % interval "
        f"{est.low:.3g} to {est.high:.3g}; relative standard error {est.rel_error:.3g}) by "
        f"{est.method}, {est.n_sims:,} simulations, effective sample size {est.ess:,.0f}",
        highlight=False,
        soft_wrap=True,
    )
    note = stall_note(est)
    if note:
        err_console.print(f"note: {note}", highlight=False, soft_wrap=True)
    if run.most_likely is not None:
        f = run.most_likely
        line = (
            f"most likely failure: log-likelihood {f.log_likelihood:.4g} (latent), margin "
            f"{f.margin:.4g}, after {f.n_sims:,} simulations"
            if f.found
            else f"most likely failure: none found in {f.n_sims:,} simulations"
        )
        console.print(line, highlight=False, soft_wrap=True)
    again = f" ({run.read_back:,} read back from the log)" if run.read_back else ""
    console.print(
        f"{run.simulations:,} simulations{again} in {run.wall:.1f} s. Wrote "
        + ", ".join(map(str, written))
        + ".",
        highlight=False,
        soft_wrap=True,
    )
