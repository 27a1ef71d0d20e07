"""The API's answers to slips: typed errors naming the nearest field, short reprs, units."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from typer.testing import CliRunner

import aacas
from aacas.cli import app
from aacas.scenario.presets import preset
from aacas.studies import experiments
from aacas.sweeps.sweep import field_units

ROOT = Path(__file__).resolve().parent.parent


@pytest.mark.parametrize(
    ("make", "needle"),
    [
        (lambda: aacas.Axis(feild="pursuer.x", values=[1.0, 2.0]), "did you mean field?"),
        (lambda: aacas.Axis(field="pursuer.x", valuse=[1.0, 2.0]), "did you mean values?"),
        (lambda: aacas.sweeps.sweep.Sampling(n=2, methd="sobol"), "did you mean sampling.method?"),
        (
            lambda: aacas.Scenario.from_dict({"evader": {"speeed": 1.0}}, base=preset("paper-v1")),
            "evader.speeed: unknown key; did you mean evader.speed?",
        ),
        (
            lambda: aacas.Scenario.from_dict(
                {"pursuers": [{"kind": "lead_point", "leed": 1.0}]}, base=preset("paper-v1")
            ),
            "pursuers[0].leed: unknown key; did you mean pursuers[0].lead?",
        ),
        (
            lambda: preset("paper-v1").with_values({"evader.speeed": 1.0}),
            "unknown scenario field 'evader.speeed'; did you mean evader.speed?",
        ),
        (
            lambda: aacas.build_setup(preset("paper-v1"), {"evader.speeed": np.ones(2)}),
            "unknown scenario field 'evader.speeed'; did you mean evader.speed",
        ),
        (
            lambda: aacas.SweepConfig(
                axes=[aacas.Axis(field="pursuer.x", values=[1.0, 2.0])], scenaro={}
            ),
            "scenaro: unknown key; did you mean scenario?",
        ),
    ],
)
def test_a_typo_is_a_config_error_naming_the_nearest_field(make, needle: str) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(aacas.ConfigError) as info:
        make()
    assert needle in str(info.value), str(info.value)
    assert "\n" not in str(info.value)


def test_an_unknown_key_far_from_any_field_names_none() -> None:
    with pytest.raises(aacas.ConfigError) as info:
        aacas.Scenario.from_dict({"evader": {"colour": 1}}, base=preset("paper-v1"))
    assert str(info.value) == "evader.colour: unknown key"


def test_a_static_field_in_build_setup_says_it_cannot_vary() -> None:
    with pytest.raises(aacas.ConfigError, match="'dt' cannot vary within a batch"):
        aacas.build_setup(preset("paper-v1"), {"dt": np.array([0.01, 0.02])})


def test_one_variant_is_a_sweep_without_a_variant_dim() -> None:
    one = experiments.position_test(variants=("both",), n=4)
    assert [a.dim for a in one.axes] == ["pursuer_x", "pursuer_y"]
    assert getattr(one.scenario.evader, "variant", None) == "both"
    two = experiments.position_test(variants=("original", "both"), n=4)
    a = aacas.run_sweep(one, engine="numpy")
    b = aacas.run_sweep(two, engine="numpy").sel(variant="both")
    assert np.array_equal(a["outcome"].values, b["outcome"].values)
    assert np.array_equal(a["min_separation"].values, b["min_separation"].values)
    vel = experiments.velocity_test(variants=("radius",), n=3)
    assert getattr(vel.scenario.evader, "variant", None) == "radius" and len(vel.axes) == 2
    res = experiments.restricted_test(u_max=(2.0,), n=3, clamp_pursuer=True)
    assert res.scenario.evader.u_max == 2.0 and res.scenario.pursuer.u_max == 2.0
    assert [a.dim for a in res.axes] == ["pursuer_x", "pursuer_y"]
    # The defaults are the paper's sweeps, unchanged.
    assert [a.dim for a in experiments.position_test().axes][0] == "variant"
    assert experiments.position_test().scenario == preset("paper-v1")


def test_outcomes_print_short() -> None:
    out = aacas.simulate(aacas.build_setup(preset("paper-v1"), {"pursuer.x": np.full(3000, 5.0)}))
    text = repr(out)
    assert len(text) < 200 and "3000 episodes" in text, text
    assert str(out) == text


def test_headings_have_units() -> None:
    assert field_units("pursuer.heading") == "rad" and field_units("evader.heading") == "rad"
    cfg = aacas.SweepConfig(
        scenario=preset("paper-v1").with_values({"t_max": 0.1}),
        axes=[aacas.Axis(field="pursuer.heading", values=[0.0, 1.0])],
    )
    ds = aacas.run_sweep(cfg, engine="numpy")
    assert ds["pursuer_heading"].attrs["units"] == "rad"


def test_the_rate_does_not_carry_the_outcome_flags() -> None:
    cfg = aacas.SweepConfig(
        scenario=preset("paper-v1").with_values({"t_max": 0.1}),
        axes=[aacas.Axis(field="pursuer.x", values=[5.0, 8.0])],
    )
    ds = aacas.run_sweep(cfg, engine="numpy")
    assert "flag_meanings" in ds["outcome"].attrs  # the source has them ...
    for rate in (ds.aacas.success_rate(), ds.aacas.success_rate("pursuer_x")):
        assert "flag_meanings" not in rate.attrs and "flag_values" not in rate.attrs
        assert rate.attrs["units"] == "1"
    counts = ds.aacas.counts()
    assert all("flag_meanings" not in counts[k].attrs for k in counts)


def test_user_docs_point_inside_the_repository() -> None:
    docs = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
    docs.append(ROOT / "src" / "aacas" / "data" / "paper_maps" / "README.md")
    for doc in docs:
        text = doc.read_text()
        assert not re.search(r"\.\./shared|`shared/|/work/", text), doc


def test_the_digitiser_without_figures_ends_in_one_line(tmp_path: Path) -> None:
    script = str(ROOT / "scripts" / "digitize_paper_figures.py")
    out = str(tmp_path / "maps")
    for extra in ([], ["--figures", str(tmp_path / "none")], ["--figures", str(tmp_path)]):
        r = subprocess.run(
            [sys.executable, script, "--out", out, *extra], capture_output=True, text=True
        )
        assert r.returncode == 2, r.stderr
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("error: --figures"), r.stderr
        assert not Path(out).exists()
    (tmp_path / "position_orig.png").write_bytes(b"not a png")
    for name in ("position_both", "position_converge", "position_radius"):
        (tmp_path / f"{name}.png").write_bytes(b"x")
    for name in ("space_with_control",):
        (tmp_path / f"position_{name}.png").write_bytes(b"x")
    for name in ("both", "converge", "orig", "radius"):
        (tmp_path / f"velocity_{name}.png").write_bytes(b"x")
    r = subprocess.run(
        [sys.executable, script, "--out", out, "--figures", str(tmp_path)],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
    assert r.stderr.strip().count("\n") == 0 and "not a readable PNG" in r.stderr


def _one_error_line(r: Any) -> str:
    assert r.exit_code == 2, (r.exit_code, r.output)
    assert "Traceback" not in r.output and "Usage" not in r.output, r.output
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), r.stderr
    return str(lines[0])


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["sweep", "CONFIG", "--workers", "0"], "--workers"),
        (["sweep", "CONFIG", "--workers", "many"], "--workers"),
        (["sweep", "CONFIG", "--tile-size", "0"], "--tile-size"),
        (["sweep", "CONFIG", "--nope"], "--nope"),
        (["sweep"], "config"),
        (["simulate", "--workers", "x"], "--workers"),
        (["no-such-command"], "no-such-command"),
        (["study", "no-such-study"], "no-such-study"),
    ],
)
def test_a_usage_error_is_one_line(args: list[str], needle: str, tmp_path: Path) -> None:
    config = tmp_path / "s.toml"
    config.write_text(_TWO_AXES)
    out = tmp_path / "out.zarr"
    args = [str(config) if a == "CONFIG" else a for a in args]
    r = CliRunner().invoke(app, [*args, "--out", str(out)] if args[0] == "sweep" else args)
    assert needle in _one_error_line(r)
    assert not out.exists()


_TWO_AXES = """preset = "paper-v1"
[scenario]
t_max = 0.2
[[axes]]
field = "pursuer.x"
values = [5.0, 8.0]
[[axes]]
field = "pursuer.y"
values = [1.0, 2.0]
"""


@pytest.mark.parametrize("suffix", [".gif", ".jpg", ".webp", ".txt", ".PNG.bak"])
def test_an_image_of_an_unsupported_format_is_refused_before_any_work(
    suffix: str, tmp_path: Path
) -> None:
    image = tmp_path / f"fields{suffix}"
    line = _one_error_line(CliRunner().invoke(app, ["fields-plot", "--out", str(image)]))
    assert ".png, .pdf or .svg" in line and str(image) in line
    assert list(tmp_path.iterdir()) == []
    config = tmp_path / "s.toml"
    config.write_text(_TWO_AXES)
    out = tmp_path / "out.zarr"
    figure = tmp_path / f"map{suffix}"
    sweep = ["sweep", str(config), "--out", str(out), "--engine", "numpy", "--workers", "1"]
    line = _one_error_line(CliRunner().invoke(app, [*sweep, "--figure", str(figure)]))
    assert "--figure" in line and ".png, .pdf or .svg" in line
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.toml"]


def test_a_figure_a_sweep_cannot_draw_is_refused_before_the_sweep(tmp_path: Path) -> None:
    config = tmp_path / "s.toml"
    config.write_text(_TWO_AXES.split('[[axes]]\nfield = "pursuer.y"')[0])  # one axis
    for out in (tmp_path / "out.zarr", tmp_path / "out.nc"):
        args = ["sweep", str(config), "--out", str(out), "--engine", "numpy", "--workers", "1"]
        r = CliRunner().invoke(app, [*args, "--figure", str(tmp_path / "map.png")])
        assert "two grid axes" in _one_error_line(r)
        assert sorted(p.name for p in tmp_path.iterdir()) == ["s.toml"]


def test_a_preset_name_or_a_scenario_is_one_episode() -> None:
    by_name = aacas.simulate("paper-v1", engine="numpy")
    by_scenario = aacas.simulate(preset("paper-v1"), engine="numpy")
    by_setup = aacas.simulate(aacas.build_setup(preset("paper-v1")), engine="numpy")
    for out in (by_name, by_scenario):
        assert len(out.outcome) == 1
        assert np.array_equal(out.outcome, by_setup.outcome)
        assert np.array_equal(out.steps, by_setup.steps)
    assert aacas.build_setup("paper-v2", n=3).n == 3
    outcomes, traj = aacas.record("paper-v1")
    assert len(outcomes.outcome) == 1 and traj.t.size > 1


def test_scenario_get_reads_every_kind_of_path() -> None:
    sc = preset("paper-v1").with_values({"evader.filter": {"kind": "hocbf_distance"}})
    assert sc.get("pursuer.x") == sc.get("pursuers[0].x") == sc.pursuers[0].x
    assert sc.get("evader.filter.alpha1") == 2.0
    assert sc.get("evader").speed == sc.get("evader.speed")
    with pytest.raises(aacas.ConfigError, match=r"did you mean evader\.filter\.gamma"):
        sc.get("evader.filter.gama")


def test_the_slowest_speed_still_moves_and_presets_validate() -> None:
    from aacas.core.units import MIN_SPEED

    for name in ("paper-v1", "paper-v2"):
        preset(name)  # validates
    sc = preset("paper-v1").with_values({"evader.speed": MIN_SPEED, "dt": 1e-5, "t_max": 1e-3})
    sc = sc.with_values({"evader.x": 1e6 - 1.0, "evader.goal_x": 1e6, "pursuer.x": -1e6})
    _, traj = aacas.record(sc)
    assert traj.evader.x[-1, 0] > traj.evader.x[0, 0]  # every step moved it
    assert np.all(np.diff(traj.evader.x[:, 0]) > 0)


def test_negative_zero_and_one_are_the_same_axis_value() -> None:
    for values in ([0.0, -0.0], [1, 1.0], [2.0, 3.0, 2]):
        with pytest.raises(aacas.ConfigError, match="repeat"):
            aacas.Axis(field="pursuer.x", values=values)
    aacas.Axis(field="evader.variant", values=["both", "original"])
    aacas.Axis(field="pursuer.heading", values=[None, 0.0])
