"""``aacas estimate``: the command, its outputs, resuming, determinism and bad inputs."""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest
from scipy.stats import norm
from typer.testing import CliRunner

from aacas.cli import app
from aacas.core.errors import ConfigError
from aacas.studies.estimate.run import EstimateConfig, estimate, load

#: A straight evader and a straight crossing intruder with miss ~ N(6, 2^2) m, r = 2 m.
TOY = """
preset = "paper-v1"
collision_check = "swept"

[evader]
kind = "straight"

[[pursuers]]
kind = "turn_sequence"
rates = [0.0]

[estimate]
method = "{method}"
seed = 3
samples = 4000
level_samples = 500
particles = 200
batch = 1500

[estimate.encounter.variables]
t_cpa = 2.0
relative_heading = 1.5707963267948966
intruder_speed = 4.0
miss_distance = {{ dist = "normal", mean = 6.0, std = 2.0 }}
"""
EXACT = float(norm.cdf((2 - 6) / 2) - norm.cdf((-2 - 6) / 2))
runner = CliRunner()


def _toy(tmp_path: Path, method: str = "cross_entropy") -> Path:
    path = tmp_path / f"toy-{method}.toml"
    path.write_text(TOY.format(method=method))
    return path


@pytest.mark.parametrize("method", ["monte_carlo", "cross_entropy", "splitting"])
def test_each_method_brackets_the_closed_form(tmp_path: Path, method: str) -> None:
    """The printed interval holds the exact P = Phi(-2) - Phi(-4) of the toy."""
    out = tmp_path / "out"
    res = runner.invoke(app, ["estimate", str(_toy(tmp_path, method)), "--out", str(out)])
    assert res.exit_code == 0, res.output
    assert f"by {method}" in res.output
    rec = json.loads((out / "estimate.json").read_text())
    est = rec["estimate"]
    assert est["low"] <= EXACT <= est["high"]
    assert est["method"] == method and est["n_sims"] > 0
    assert rec["config"]["encounter"]["variables"]["t_cpa"] == 2.0


def test_the_most_likely_failure_is_the_design_point_and_replays(tmp_path: Path) -> None:
    """The toy's most likely collision is miss = r (z = -2): found, written, replayed."""
    out = tmp_path / "out"
    res = runner.invoke(app, ["estimate", str(_toy(tmp_path)), "--out", str(out)])
    assert res.exit_code == 0, res.output
    ml = json.loads((out / "estimate.json").read_text())["most_likely"]
    assert ml["found"] and ml["margin"] <= 0
    assert ml["z"][0] == pytest.approx(-2.0, abs=0.05)
    assert ml["log_likelihood"] == pytest.approx(-2.0 - 0.5 * math.log(2 * math.pi), abs=0.1)
    assert (out / "most_likely.png").stat().st_size > 1000
    sim = runner.invoke(
        app, ["simulate", str(out / "most_likely.toml"), "--out", str(tmp_path / "ep")]
    )
    assert sim.exit_code == 0, sim.output
    assert "collision" in sim.output.lower()


def test_a_rerun_reads_the_logged_simulations_and_gives_the_same_bits(tmp_path: Path) -> None:
    """An interrupted estimate (log partly written) resumes to the same result."""
    cfg_path = _toy(tmp_path, "splitting")
    out = tmp_path / "out"
    assert runner.invoke(app, ["estimate", str(cfg_path), "--out", str(out)]).exit_code == 0
    first = json.loads((out / "estimate.json").read_text())["estimate"]
    logged = sorted((out / "evaluations").iterdir())
    assert len(logged) > 3
    kept = 0
    for k, f in enumerate(logged):  # as if killed half-way
        if k >= len(logged) // 2:
            f.unlink()
        else:
            with np.load(f) as data:
                kept += len(data["margin"])
    (out / "estimate.json").unlink()
    res = runner.invoke(app, ["estimate", str(cfg_path), "--out", str(out)])
    assert res.exit_code == 0, res.output
    assert "resuming" in res.output
    rec = json.loads((out / "estimate.json").read_text())
    assert rec["read_back"] == kept > 0
    assert rec["estimate"] == first


def test_a_log_of_another_estimate_is_refused(tmp_path: Path) -> None:
    out = tmp_path / "out"
    assert runner.invoke(app, ["estimate", str(_toy(tmp_path)), "--out", str(out)]).exit_code == 0
    res = runner.invoke(app, ["estimate", str(_toy(tmp_path)), "--out", str(out), "--seed", "9"])
    assert res.exit_code == 2
    assert "logged simulations of another estimate" in res.output


def test_the_estimate_does_not_depend_on_workers_or_batches(tmp_path: Path) -> None:
    scenario, cfg = load(_toy(tmp_path, "splitting"))
    one = estimate(scenario, cfg, workers=1)
    other = cfg.model_copy(update={"batch": 97})
    two = estimate(scenario, other, workers=2)
    assert one.estimate == two.estimate
    assert np.array_equal(one.most_likely.z, two.most_likely.z)  # type: ignore[union-attr]


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda t: t.replace('method = "cross_entropy"', 'method = "magic"'), "estimate.method"),
        (lambda t: t.split("[estimate]")[0], "no [estimate] table"),
        (
            lambda t: t.replace("seed = 3", 'seed = 3\nfailure = "loss_of_well_clear"'),
            "needs the DAA metrics",
        ),
        (lambda t: t.replace("t_cpa = 2.0\n", ""), "given without t_cpa"),
        (lambda t: t.replace("samples = 4000", "samples = 0"), "estimate.samples"),
    ],
)
def test_bad_configs_give_one_error_and_leave_nothing(tmp_path: Path, edit, message: str) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(edit(TOY.format(method="cross_entropy")))
    out = tmp_path / "out"
    res = runner.invoke(app, ["estimate", str(path), "--out", str(out)])
    assert res.exit_code == 2, res.output
    assert message in res.output
    assert "Traceback" not in res.output
    assert not out.exists()


def test_the_python_api_raises_config_errors(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="estimate.particles"):
        EstimateConfig.from_table({"particles": 1, "encounter": {"preset": "paper-grid"}})
    shutil.rmtree(tmp_path, ignore_errors=True)


def test_a_scenario_with_a_sensor_and_a_filter_writes_as_toml_and_reads_back() -> None:
    """A found failure's scenario (nested sensor and filter tables) replays as written."""
    import tomllib

    from aacas.scenario.models import Scenario
    from aacas.scenario.presets import preset
    from aacas.studies.falsify.io import scenario_toml

    sc = Scenario.from_dict(
        {
            "evader": {
                "variant": "both",
                "sensor": {"preset": "flight"},
                "filter": {"kind": "hocbf_distance"},
            },
            "turbulence": {"kind": "dryden"},
        }
    )
    data = tomllib.loads(scenario_toml(sc))
    name = data.pop("preset")
    assert Scenario.from_dict(data, base=preset(name)) == sc


def test_the_probability_study_writes_its_table(tmp_path: Path) -> None:
    """Two rows, one failure: the table, the CSV and each row's replay."""
    out = tmp_path / "prob"
    res = runner.invoke(
        app,
        [
            "study",
            "probability",
            str(_toy(tmp_path)),
            "--out",
            str(out),
            "--rows",
            "straight,aacas",
            "--failures",
            "collision",
            "--workers",
            "1",
        ],
    )
    assert res.exit_code == 0, res.output
    md = (out / "probability.md").read_text()
    assert "\n| straight | " in md and "\n| AACAS (both) | " in md
    rows = (out / "probability.csv").read_text().splitlines()
    assert len(rows) == 3 and rows[1].startswith("straight,collision,")
    p_straight = float(rows[1].split(",")[2])
    assert p_straight == pytest.approx(EXACT, rel=0.2)
    assert (out / "straight-collision" / "most_likely.toml").is_file()
    bad = runner.invoke(
        app,
        [
            "study",
            "probability",
            str(_toy(tmp_path)),
            "--out",
            str(tmp_path / "x"),
            "--rows",
            "nope",
        ],
    )
    assert bad.exit_code == 2 and "nope" in bad.output
    assert not (tmp_path / "x").exists()


def test_the_report_of_an_estimate_shows_the_table_and_the_failure(tmp_path: Path) -> None:
    out = tmp_path / "out"
    assert runner.invoke(app, ["estimate", str(_toy(tmp_path)), "--out", str(out)]).exit_code == 0
    p = json.loads((out / "estimate.json").read_text())["estimate"]["p"]
    res = runner.invoke(app, ["report", str(out), "--out", str(tmp_path / "r.html")])
    assert res.exit_code == 0, res.output
    page = (tmp_path / "r.html").read_text()
    assert f"<td>{p:.4g}</td>" in page
    assert "data:image/png;base64," in page and "most_likely.toml" in page


def test_a_stalled_cross_entropy_says_so() -> None:
    """Levels that never reached 0 get a note; reached ones and other methods do not."""
    from aacas.studies.estimate import Estimate
    from aacas.studies.estimate.run import stall_note

    base = {
        "p": 0.03,
        "low": 0.02,
        "high": 0.04,
        "confidence": 0.95,
        "std_error": 0.005,
        "n_sims": 1000,
        "ess": 100.0,
        "failures": 30,
    }
    stalled = Estimate(
        "cross_entropy", **base, detail={"reached": False, "levels": [{"level": 0.7}]}
    )
    assert "stopped at margin 0.7 after 1 levels" in stall_note(stalled)
    done = Estimate("cross_entropy", **base, detail={"reached": True, "levels": [{"level": 0.0}]})
    assert stall_note(done) == ""
    assert stall_note(Estimate("splitting", **base, detail={"reached": False})) == ""
