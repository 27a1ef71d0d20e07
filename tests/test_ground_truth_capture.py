"""The ground truth with capture-solver tables: U(T) caught, nothing caught outside it.

On the position grid (12 x 12 cells, 41^3 nodes: cells of about 0.9 m, so a band of
half a cell, 0.5 m) against the HJ-optimal evader, at T = 4.75 s and over 15 s:

1. the HJ-optimal pursuer catches every cell of U(T) against AACAS ``both``,
   ``original`` and the HJ-optimal evader (U(T) is where capture is unavoidable);
2. no adversary (every pursuit law and both searches over the pursuer's turns) catches
   the HJ-optimal evader from a cell outside U(T) beyond the band (outside U(T) the
   optimal evader escapes whatever the pursuer does).

The oracle is the game's own definition of U(T) (the capture-time table), held against
simulated episodes of the same length; an evader that does not play the table's optimal
turns (one flying straight) is caught outside U(T) and fails property 2.
"""

from __future__ import annotations

import numpy as np
import pytest

from aacas.core.errors import ConfigError
from aacas.studies import worst_case as studies

N, NODES, BUDGET, BAND = 12, 41, 100, 0.5


@pytest.fixture(scope="module", params=[studies.HORIZON, 15.0], ids=["T=4.75", "T=15"])
def truth(request: pytest.FixtureRequest) -> studies.GroundTruth:
    return studies.ground_truth(
        n=N, nodes=NODES, budget=BUDGET, band=BAND, solver="capture", horizon=request.param
    )


def test_the_hj_pursuer_catches_every_cell_of_u(truth: studies.GroundTruth) -> None:
    u = truth.value.values <= 0.0
    assert u.sum() >= 4
    assert set(truth.caught) == set(studies.GROUND_TRUTH_EVADERS)
    assert truth.caught == {e: 1.0 for e in studies.GROUND_TRUTH_EVADERS}
    assert truth.caught_in_u == 1.0
    assert truth.failed is not None
    assert np.all(truth.failed.sel(adversary="hj_optimal").values[u])


def test_no_adversary_catches_the_hj_evader_outside_u(truth: studies.GroundTruth) -> None:
    assert truth.failed is not None
    names = [str(a) for a in truth.failed["adversary"].values]
    assert names == [a.name for a in studies.LAWS] + [f"ce{BUDGET}", f"random{BUDGET}"]
    v = truth.value.values
    beyond = v > BAND
    assert beyond.sum() >= 100  # most of the grid is judged
    for name in names:  # each adversary's map, straight from the definition
        caught = truth.failed.sel(adversary=name).values.astype(bool)
        assert not np.any(caught & beyond), name
    judged = truth.judge()
    assert truth.sound == judged["any"]["outside"] == 0
    assert all(j["outside"] == 0 for j in judged.values())
    # the searches find the cells inside, and the counts follow the band
    assert truth.inside == int((v < -BAND).sum()) >= 1
    assert truth.recall == 1.0
    assert judged["any"]["found"] == judged["any"]["inside"] == truth.inside
    assert truth.judge(0.0)["any"]["inside"] == int((v < 0.0).sum())
    assert truth.solver == "capture" and truth.horizon in (studies.HORIZON, 15.0)


def test_the_searched_turns_keep_their_resolution_over_long_episodes() -> None:
    assert studies.search_turns(4.75) == {**studies.TURNS, "duration": 4.75}
    long = studies.search_turns(15.0)
    assert long["duration"] / long["segments"] == 0.25
    assert long["duration"] == 5.0


def test_bad_solvers_and_horizons_are_refused() -> None:
    with pytest.raises(ConfigError, match="solver"):
        studies.ground_truth(n=2, solver="nope")
    with pytest.raises(ConfigError, match="4.75"):
        studies.ground_truth(n=2, horizon=15.0)


def test_the_cli_runs_the_capture_check_and_refuses_a_long_closed_loop_set() -> None:
    from typer.testing import CliRunner

    from aacas.cli import app

    runner = CliRunner()
    args = ["study", "ground-truth", "--n", str(N), "--nodes", str(NODES)]
    r = runner.invoke(
        app, [*args, "--budget", str(BUDGET), "--band", str(BAND), "--solver", "capture"]
    )
    assert r.exit_code == 0, r.output
    assert f"caught outside U(T) beyond {BAND:g} m by any adversary: 0;" in r.output
    assert "| hj_optimal |" in r.output and "| any |" in r.output
    r = runner.invoke(app, [*args, "--horizon", "15"])
    assert r.exit_code != 0
    assert "4.75" in r.output
