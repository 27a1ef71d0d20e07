"""A seeded corpus of bad inputs: each gives one clean error naming the field, or runs.

Three doors: ``aacas simulate --set FIELD=VALUE``, sweep TOML files through
``aacas sweep FILE --out DIR``, and Python API calls. On the command line a bad
input exits with status 2, prints exactly one stderr line that starts ``error:``
and names the field, no traceback, and leaves no output behind; through the API it
raises :class:`aacas.ConfigError` naming the field. Valid inputs of the corpus run
(a 2-episode grid at most) or validate.
"""

from __future__ import annotations

import math
import random
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import xarray as xr
from typer.testing import CliRunner

import aacas
from aacas.cli import app
from aacas.scenario.fields import scenario_fields
from aacas.scenario.paths import canonical
from aacas.scenario.presets import preset
from aacas.sweeps import analysis

runner = CliRunner()
SEED = 20_260_521
SPECS = scenario_fields(preset("paper-v1"))
NUMERIC = [s for s in SPECS if not s.categorical and s.bounds is not None]
CATEGORICAL = {
    "evader.variant": ["'varient'", "5", "1.5", "true", "''"],
    "evader.rules": ["'v3'", "2", "false"],
    "evader.radius_law": ["'fast'", "3"],
    "evader.convergence_law": ["'slow'", "[1, 2]"],
    "collision_check": ["'sweep'", "1", "true"],
    "evader.refresh_last_close": ["'yes'", "1", "0.0", "'true'"],
    "pursuers[0].enabled": ["'no'", "0", "1.0"],
    "evader.kind": ["'acas'", "7"],
    "pursuers[0].kind": ["'lead'", "false"],
}
RESERVED = sorted(aacas.sweeps.sweep.RESERVED_NAMES)


def _bad_numbers(spec: Any, rng: random.Random) -> list[str]:
    """TOML literals that are not valid values of a numeric field."""
    (low, low_open), (high, high_open) = spec.bounds
    out = ["true", "false", '"0.01"', '"abc"', "nan", "inf", "-inf", "1e300", "-1e300"]
    out += ["[1, 2]", "{ a = 1 }"]
    if not math.isinf(low):
        out.append(repr(low) if low_open else repr(low - max(1.0, abs(low)) * rng.uniform(0.1, 2)))
    if not math.isinf(high):
        out.append(repr(high) if high_open else repr(high * rng.uniform(1.5, 100) + 1))
    if spec.path == "seed":
        out += ["1.5", "-1", str(2**63 - 1)]
    return out


def _good_number(spec: Any, rng: random.Random) -> float | int:
    """A valid value of a numeric field (one the presets' other fields accept)."""
    if spec.path == "dt":
        return rng.choice([0.005, 0.01, 0.02])
    if spec.path == "seed":
        return rng.randrange(0, 1000)
    (low, _), (high, _) = spec.bounds
    low, high = max(low, -50.0), min(high, 50.0)
    if spec.path == "t_max":
        low = 1.0
    return round(rng.uniform(low, high), 3) or 0.5 * high


@dataclass(frozen=True)
class Case:
    """One input: how to feed it, and the text its error must contain (``None``: valid)."""

    door: str
    payload: Any
    needle: str | None

    def __str__(self) -> str:
        return f"{self.door}:{str(self.payload)[:60]}"


def _cli_set_cases(rng: random.Random) -> list[Case]:
    cases = []
    for spec in NUMERIC:
        for bad in _bad_numbers(spec, rng):
            path = spec.path
            if path.startswith("pursuers[0].") and rng.random() < 0.5:
                path = "pursuer." + path.removeprefix("pursuers[0].")
            cases.append(Case("set", [f"{path}={bad}"], spec.path))
    for path, bads in CATEGORICAL.items():
        cases += [Case("set", [f"{path}={bad}"], path) for bad in bads]
    # In range, but too long to record: refused before the episode starts.
    cases.append(Case("set", ["t_max=100000"], "t_max / dt"))
    cases.append(Case("set", ["dt=0.00001"], "t_max / dt"))
    cases.append(Case("set", ["dt=0.5", "t_max=0.1"], "t_max"))
    for path in ("evader.speeed", "pursuers[3].x", "wind", "evader.goal.x", "pursuers[0].lead_"):
        cases.append(Case("set", [f"{path}=1"], path))
    # A line break inside a value would set a second field.
    for value in ("1\nt_max=3", "1\r\nt_max=3", "1\x00", "'a\nb'"):
        cases.append(Case("set", [f"evader.x={value}"], "evader.x"))
    cases.append(Case("set", ["evader.x\n=1"], "--set"))
    # A speed too slow to move an aircraft.
    for path in ("evader.speed", "pursuer.speed"):
        for value in ("1e-300", "5e-324", "0.0009"):
            cases.append(Case("set", [f"{path}={value}"], canonical(path)))
    return cases


BASE_SWEEP = """preset = "paper-v1"
name = "corpus"
{top}
[scenario]
t_max = 0.3
{scenario}
[[axes]]
field = "pursuer.x"
values = [5.0, 8.0]
{axes}
"""


def _sweep(top: str = "", scenario: str = "", axes: str = "") -> str:
    return BASE_SWEEP.format(top=top, scenario=scenario, axes=axes)


def _toml_key(path: str) -> str:
    """A scenario field path as a TOML dotted key under [scenario]."""
    return canonical(path).replace("pursuers[0].", "pursuer.")


def _sweep_cases(rng: random.Random) -> list[Case]:
    cases = []
    for spec in rng.sample(NUMERIC, 12):
        if spec.path in ("t_max",) or "[" in spec.path.removeprefix("pursuers[0]"):
            continue
        for bad in rng.sample(_bad_numbers(spec, rng), 3):
            if bad.startswith("{"):
                continue
            cases.append(
                Case("toml", _sweep(scenario=f"{_toml_key(spec.path)} = {bad}"), spec.path)
            )
    for spec in rng.sample([s for s in NUMERIC if s.path != "seed"], 10):
        field = _toml_key(spec.path)
        if field == "pursuer.x":
            field = "pursuer.y"
        bad = rng.choice(["-1e300", "1e300", "true", '"3"'])
        axis = f'[[axes]]\nfield = "{field}"\nvalues = [{bad}, 1.0]'
        cases.append(Case("toml", _sweep(axes=axis), spec.path.removeprefix("pursuers[0].")))
        lin = f'[[axes]]\nfield = "{field}"\nlinspace = [1.5, 1.5, 3]'
        cases.append(Case("toml", _sweep(axes=lin), field))
    for field in ("evader.variant", "evader.refresh_last_close", "collision_check"):
        lin = f'[[axes]]\nfield = "{field}"\nlinspace = [0, 1, 3]'
        cases.append(Case("toml", _sweep(axes=lin), field))
        rng_axis = f'[[axes]]\nfield = "{field}"\nrange = [0, 1]\n[sampling]\nn = 4'
        cases.append(Case("toml", _sweep(axes=rng_axis), field))
    for name in [*RESERVED, "", " ", "a/b", "../up", "x\\\\y"]:
        axis = f'[[axes]]\nfield = "pursuer.y"\nname = "{name}"\nvalues = [1.0, 2.0]'
        cases.append(Case("toml", _sweep(axes=axis), "pursuer.y"))
    for num in (10**9, 10**9 + 1, 10**12, 2**63 - 1):
        lin = f'[[axes]]\nfield = "pursuer.y"\nlinspace = [0, 1, {num}]'
        cases.append(Case("toml", _sweep(axes=lin), "episodes" if num == 10**9 else "pursuer.y"))
        samp = f'[[axes]]\nfield = "pursuer.y"\nrange = [0, 1]\n[sampling]\nn = {num}'
        needle = "episodes" if num == 10**9 else "sampling.n"
        cases.append(Case("toml", _sweep(axes=samp), needle))
    for n in ("true", '"5"', "0", "-1", "2.5"):
        samp = f'[[axes]]\nfield = "pursuer.y"\nrange = [0, 1]\n[sampling]\nn = {n}'
        cases.append(Case("toml", _sweep(axes=samp), "sampling.n"))
    for bad in ("[1, 1]", "[2, 1]", "[true, 2]", '["0", 1]', "[0, inf]"):
        samp = f'[[axes]]\nfield = "pursuer.y"\nrange = {bad}\n[sampling]\nn = 4'
        cases.append(Case("toml", _sweep(axes=samp), "pursuer.y"))
    for bad in ('[0, "1", 3]', "[0, 1, 2.5]", "[0, 1, true]", "[0, nan, 3]", "[0, 1]"):
        lin = f'[[axes]]\nfield = "pursuer.y"\nlinspace = {bad}'
        cases.append(Case("toml", _sweep(axes=lin), "pursuer.y"))
    axis = '[[axes]]\nfield = "pursuer.z"\nvalues = [1.0, 2.0]'
    cases.append(Case("toml", _sweep(axes=axis), "pursuer.z"))
    cases.append(Case("toml", _sweep(axes="[[axes]]\nvalues = [1, 2]"), "field: missing"))
    cases += [
        Case(
            "toml", 'scenario = 5\n[[axes]]\nfield = "pursuer.x"\nvalues = [1.0, 2.0]', "scenario"
        ),
        Case("toml", 'preset = 5\n[[axes]]\nfield = "pursuer.x"\nvalues = [1.0, 2.0]', "preset"),
        Case(
            "toml", 'preset = "paper-v9"\n[[axes]]\nfield = "pursuer.x"\nvalues = [1, 2]', "paper"
        ),
        Case("toml", "axes = 5", "axes"),
        Case("toml", "axes = []", "axes"),
        Case("toml", b"name = '\xff\xfe'\n", "not UTF-8"),
        Case("toml", "x = " + "[" * 2000 + "]" * 2000, "nested too deep"),
        Case("toml", "x = [", "invalid TOML"),
        Case("toml", Path("/dev/null"), "/dev/null"),
        Case("toml", "DIRECTORY", "is a folder"),
        Case(
            "toml",
            _sweep(scenario="dt = 1e-05\nt_max = 100000.0").replace("t_max = 0.3\n", ""),
            "t_max / dt",
        ),
    ]
    cases.append(Case("toml", _sweep(), None))  # valid: a 2-episode grid that runs
    return cases


def _fake_result() -> xr.Dataset:
    outcome = np.array([[0, 1], [2, 1]], dtype=np.int8)
    return xr.Dataset(
        {
            "outcome": (("pursuer_x", "pursuer_y"), outcome),
            "collided": (("pursuer_x", "pursuer_y"), outcome == 0),
        },
        coords={"pursuer_x": [1.0, 2.0], "pursuer_y": [3.0, 4.0]},
    )


def _sweep_of(**axis: Any) -> Any:
    return aacas.SweepConfig(axes=[aacas.Axis(**axis)])


def _small() -> Any:
    return aacas.build_setup(preset("paper-v1"), n=2)


#: API calls with a wrong argument, each with the text its ConfigError must contain.
API_CALLS: dict[str, tuple[Callable[[], Any], str]] = {
    "simulate(None)": (lambda: aacas.simulate(None), "setup = None"),  # type: ignore[arg-type]
    "simulate(5)": (lambda: aacas.simulate(5), "setup = 5"),  # type: ignore[arg-type]
    "simulate(paper-v9)": (lambda: aacas.simulate("paper-v9"), "paper-v9"),  # type: ignore[arg-type]
    "simulate(progress=5)": (lambda: aacas.simulate(_small(), progress=5), "progress = 5"),  # type: ignore[arg-type]
    "simulate(progress=str)": (
        lambda: aacas.simulate(_small(), progress="bar"),  # type: ignore[arg-type]
        "progress = 'bar'",
    ),
    "simulate(engine=5)": (lambda: aacas.simulate(_small(), engine=5), "engine"),  # type: ignore[arg-type]
    "record(None)": (lambda: aacas.record(None), "setup = None"),  # type: ignore[arg-type]
    "run_sweep(None)": (lambda: aacas.run_sweep(None), "config = None"),  # type: ignore[arg-type]
    "run_sweep(progress=1)": (
        lambda: aacas.run_sweep(
            _sweep_of(field="pursuer.x", values=[1.0, 2.0]),
            progress=1,  # type: ignore[arg-type]
        ),
        "progress = 1",
    ),
    "build_setup(None)": (lambda: aacas.build_setup(None), "scenario = None"),  # type: ignore[arg-type]
    "build_setup(paper-v9)": (lambda: aacas.build_setup("paper-v9"), "paper-v9"),  # type: ignore[arg-type]
    "build_setup(n=1e12)": (
        lambda: aacas.build_setup(preset("paper-v1"), n=10**12),
        "n = 1,000,000,000,000",
    ),
    "build_setup(n=2**62)": (lambda: aacas.build_setup(preset("paper-v1"), n=2**62), "n = "),
    "build_setup(overrides=5)": (
        lambda: aacas.build_setup(preset("paper-v1"), 5),  # type: ignore[arg-type]
        "overrides = 5",
    ),
    "build_setup(overrides={5: x})": (
        lambda: aacas.build_setup(preset("paper-v1"), {5: np.ones(2)}),  # type: ignore[dict-item]
        "overrides: key 5",
    ),
    "build_setup(episodes=-1)": (
        lambda: aacas.build_setup(preset("paper-v1"), n=2, episodes=np.array([-1, 2])),
        "episodes: -1",
    ),
    "build_setup(episodes=0.5)": (
        lambda: aacas.build_setup(preset("paper-v1"), n=2, episodes=np.array([0.5, 1.0])),
        "episodes: 0.5",
    ),
    "build_setup(episodes=2d)": (
        lambda: aacas.build_setup(preset("paper-v1"), n=2, episodes=np.zeros((1, 2))),
        "episodes",
    ),
    "with_values({5: 1})": (lambda: preset("paper-v1").with_values({5: 1.0}), "key 5"),  # type: ignore[dict-item]
    "with_values(list)": (lambda: preset("paper-v1").with_values([1.0]), "values = [1.0]"),  # type: ignore[arg-type]
    "with_values(None)": (lambda: preset("paper-v1").with_values(None), "values = None"),  # type: ignore[arg-type]
    "get(nope)": (lambda: preset("paper-v1").get("nope"), "unknown scenario field 'nope'"),
    "get(evader.sped)": (
        lambda: preset("paper-v1").get("evader.sped"),
        "did you mean evader.speed",
    ),
    "get(pursuers[9].x)": (lambda: preset("paper-v1").get("pursuers[9].x"), "pursuers[9].x: no"),
    "get(filter.alpha1)": (
        lambda: preset("paper-v1").get("evader.filter.alpha1"),
        "evader.filter.alpha1: the scenario has no evader.filter",
    ),
    "get(obstacles[0])": (lambda: preset("paper-v1").get("obstacles[0].coeffs_x[0]"), "obstacles"),
    "get(evader.speed.x)": (lambda: preset("paper-v1").get("evader.speed.x"), "evader.speed.x"),
    "get(5)": (lambda: preset("paper-v1").get(5), "5"),  # type: ignore[arg-type]
    "SweepConfig(axes=[5])": (lambda: aacas.SweepConfig(axes=[5]), "axes"),  # type: ignore[list-item]
    "SweepConfig(repeats='2')": (
        lambda: aacas.SweepConfig(
            axes=[aacas.Axis(field="pursuer.x", values=[1.0, 2.0])],
            repeats="2",  # type: ignore[arg-type]
        ),
        "repeats",
    ),
    "SweepConfig(sampling=5)": (
        lambda: aacas.SweepConfig(
            axes=[aacas.Axis(field="pursuer.x", range=[1.0, 2.0])],
            sampling=5,  # type: ignore[arg-type]
        ),
        "sampling",
    ),
    "SweepConfig(name='')": (
        lambda: aacas.SweepConfig(axes=[aacas.Axis(field="pursuer.x", values=[1.0, 2.0])], name=""),
        "name",
    ),
    "SweepConfig(name=two lines)": (
        lambda: aacas.SweepConfig(
            axes=[aacas.Axis(field="pursuer.x", values=[1.0, 2.0])], name="a\nb"
        ),
        "name",
    ),
    "SweepConfig.with_values(5)": (
        lambda: _sweep_of(field="pursuer.x", values=[1.0, 2.0]).with_values(5),  # type: ignore[arg-type]
        "values = 5",
    ),
    "SweepConfig.from_toml(None)": (
        lambda: aacas.SweepConfig.from_toml(None),  # type: ignore[arg-type]
        "path = None",
    ),
    "from_dict({5: 1})": (lambda: aacas.Scenario.from_dict({5: 1}), "key 5"),  # type: ignore[dict-item]
    "from_dict(base=5)": (lambda: aacas.Scenario.from_dict({}, base=5), "base = 5"),  # type: ignore[arg-type]
    "Axis(field=5)": (lambda: aacas.Axis(field=5, values=[1.0, 2.0]), "field"),  # type: ignore[arg-type]
    "Axis(values=[0.0, -0.0])": (
        lambda: _sweep_of(field="pursuer.x", values=[0.0, -0.0]),
        "values repeat",
    ),
    "Axis(values=[1, 1.0])": (lambda: _sweep_of(field="pursuer.x", values=[1, 1.0]), "repeat"),
    "Axis(also=self)": (
        lambda: aacas.Axis(field="pursuer.x", values=[1.0, 2.0], also=["pursuer.x"]),
        "also",
    ),
    "Axis(also=self long)": (
        lambda: aacas.Axis(field="pursuer.x", values=[1.0, 2.0], also=["pursuers[0].x"]),
        "also",
    ),
    "Axis(also=twice)": (
        lambda: aacas.Axis(field="pursuer.x", values=[1.0, 2.0], also=["evader.x", "evader.x"]),
        "also",
    ),
    **{
        f"Axis(name={name!r})": (
            lambda name=name: aacas.Axis(field="pursuer.x", values=[1.0, 2.0], name=name),
            "axis name",
        )
        for name in ("a\x00b", "x\ny", " x", "x ", ".hidden", "C:", "a*b", "x" * 300)
    },
    "wilson(5, 3)": (lambda: analysis.wilson_interval(5, 3), "successes = 5"),
    "wilson(-1, 3)": (lambda: analysis.wilson_interval(-1, 3), "successes = -1"),
    "wilson(1.5, 3)": (lambda: analysis.wilson_interval(1.5, 3), "successes = 1.5"),  # type: ignore[arg-type]
    "wilson(1, -3)": (lambda: analysis.wilson_interval(1, -3), "n = -3"),
    "wilson(1, 0)": (lambda: analysis.wilson_interval(1, 0), "successes = 1"),
    "wilson(z=-1)": (lambda: analysis.wilson_interval(1, 3, -1.0), "z = -1.0"),
    "wilson(z=nan)": (lambda: analysis.wilson_interval(1, 3, math.nan), "z = nan"),
    "ds.wilson(z=str)": (lambda: _fake_result().aacas.wilson("a"), "z = 'a'"),  # type: ignore[arg-type]
    "rates(z=0)": (lambda: analysis.rates(_fake_result(), z=0.0), "z = 0.0"),
    "rates(None)": (lambda: analysis.rates(None), "ds = None"),  # type: ignore[arg-type]
    "statistics(None)": (lambda: analysis.statistics(None), "ds = None"),  # type: ignore[arg-type]
    "success_rate(5)": (lambda: analysis.success_rate(5), "ds = 5"),  # type: ignore[arg-type]
    "counts(empty)": (lambda: analysis.outcome_counts(xr.Dataset()), "outcome"),
    "rate_table(list)": (lambda: analysis.rate_table([]), "ds = []"),  # type: ignore[arg-type]
    "rate_table(by=nope)": (lambda: analysis.rate_table(_fake_result(), by="nope"), "'nope'"),
    "rate_table(bins=0)": (lambda: analysis.rate_table(_fake_result(), bins=0), "bins = 0"),
    "map_differences(Dataset)": (
        lambda: analysis.map_differences(_fake_result(), _fake_result()),  # type: ignore[arg-type]
        "a: not an array of flags",
    ),
    "map_differences(None)": (
        lambda: analysis.map_differences(None, np.zeros(2)),  # type: ignore[arg-type]
        "a = None",
    ),
    "map_differences(shapes)": (
        lambda: analysis.map_differences(np.zeros(2), np.zeros(3)),
        "maps differ in shape",
    ),
    "check_component(episodes=-1)": (
        lambda: aacas.check_component(aacas.Evader, episodes=-1),
        "episodes = -1",
    ),
    "check_component(episodes=2.5)": (
        lambda: aacas.check_component(aacas.Evader, episodes=2.5),  # type: ignore[arg-type]
        "episodes = 2.5",
    ),
    "check_component(tolerance=2)": (
        lambda: aacas.check_component(aacas.Evader, tolerance=2.0),
        "tolerance = 2.0",
    ),
}


def _api_cases(rng: random.Random) -> list[Case]:
    cases: list[Case] = []
    for spec in rng.sample(NUMERIC, 14):
        for bad in (True, "0.01", math.nan, math.inf, 1e300, -1e300):
            data: dict[str, Any] = {}
            node = data
            parts = _toml_key(spec.path).split(".")
            for p in parts[:-1]:
                node = node.setdefault(p, {})
            node[parts[-1]] = bad
            cases.append(Case("dict", data, spec.path))
    per_episode = [s for s in NUMERIC if s.per_episode and s.path != "seed"]
    bad_arrays: list[Callable[[], Any]] = [
        lambda: np.array([1.0, np.nan]),
        lambda: np.array([np.inf, 1.0]),
        lambda: np.array([-1e300, 1.0]),
        lambda: np.array([1e300, 1.0]),
        lambda: np.zeros((2, 2)),
        lambda: np.array(["1", "2"]),
        lambda: np.array([True, False]),
        lambda: np.array([1.0, "x"], dtype=object),
        lambda: [1.0, 2.0, 3.0],  # three values where the batch has two
    ]
    for spec in rng.sample(per_episode, 12):
        for make in bad_arrays:
            values = make()
            special = spec.path.endswith(".u_max") or spec.path == "pursuers[0].heading"
            if special and isinstance(values, np.ndarray) and values.dtype == float:
                values = np.array([1.0, -1e300])  # NaN and inf mean 'aim' and 'unbounded'
            anchor = "evader.goal_y" if spec.path == "pursuers[0].x" else "pursuers[0].x"
            cases.append(Case("override", {anchor: [1.0, 2.0], spec.path: values}, spec.path))
    for path in (
        "evader.speed",
        "pursuers[0].speed",
        "evader.gain",
        "evader.u_max",
        "evader.r_min",
    ):
        for v in (0.0, -1.0):
            cases.append(Case("override", {path: np.array([1.0, v])}, path))
    for v in ("varient", 3, None):
        over = {"evader.variant": np.array(["both", v], dtype=object)}
        cases.append(Case("override", over, "evader.variant"))
    cases.append(Case("override", {"t_max": np.array([1.0, 1e-3])}, "t_max"))
    cases.append(Case("override", {"evader.speeed": np.array([1.0, 2.0])}, "evader.speeed"))
    for field, kw in [
        ("evader.speed", {"values": [-1.0, 1.0]}),
        ("pursuer.speed", {"values": [0.0, 1.0]}),
        ("dt", {"values": [1e-12, 0.01]}),
        ("pursuer.x", {"linspace": [3.0, 3.0, 4]}),
        ("evader.variant", {"linspace": [0.0, 1.0, 3]}),
        ("pursuer.enabled", {"range": [0.0, 1.0]}),
        ("pursuer.y", {"linspace": [0.0, 1.0, 10**12]}),
        ("pursuer.y", {"values": [1.0, 2.0], "name": "steps"}),
        ("pursuer.y", {"values": [1.0, 2.0], "name": "a/b"}),
        ("pursuer.y", {"values": [1.0, 2.0], "name": ""}),
        ("pursuer.y", {"values": [True, 2.0]}),
        ("pursuer.y", {"linspace": [True, 2.0, 3]}),
    ]:
        cases.append(Case("axis", (field, kw), canonical(field).removeprefix("pursuers[0].")))
    for kw in (
        {"chunk_size": 0},
        {"chunk_size": -1},
        {"workers": 0},
        {"workers": -1},
        {"workers": True},
    ):
        cases.append(Case("simulate", kw, next(iter(kw))))
    for dim in ("varient", "pursuer.x", "sample"):
        cases.append(Case("rate", dim, dim))
    cases += [Case("api", label, needle) for label, (_, needle) in API_CALLS.items()]
    # Valid values: they validate and build a batch (no simulation).
    for spec in rng.sample(NUMERIC, 20):
        cases.append(Case("with_values", {spec.path: _good_number(spec, rng)}, None))
    return cases


def _corpus() -> list[Case]:
    rng = random.Random(SEED)
    return _cli_set_cases(rng) + _sweep_cases(rng) + _api_cases(rng)


CORPUS = _corpus()


def test_the_corpus_is_large() -> None:
    assert len(CORPUS) >= 300
    assert {c.door for c in CORPUS} >= {"set", "toml", "dict", "override", "axis", "simulate"}


def _check_cli(args: list[str], needle: str | None, out: Path) -> None:
    r = runner.invoke(app, args)
    assert "Traceback" not in r.output, r.output
    if needle is None:
        assert r.exit_code == 0, r.output
        assert out.exists()
        return
    assert r.exit_code == 2, (r.exit_code, r.output, r.exception)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert lines[0].startswith("error: "), r.stderr
    assert needle in lines[0], (needle, r.stderr)
    assert not out.exists()


def cli_args(case: Case, tmp_path: Path) -> tuple[list[str], Path]:
    """The command line of a ``set`` or ``toml`` case (its files written under ``tmp_path``)."""
    if case.door == "set":
        out = tmp_path / "out"
        return (
            ["simulate", "--out", str(out), *(a for s in case.payload for a in ("--set", s))],
            out,
        )
    if isinstance(case.payload, Path):
        config = case.payload
    elif case.payload == "DIRECTORY":
        config = tmp_path / "a_folder"
        config.mkdir()
    else:
        config = tmp_path / "sweep.toml"
        if isinstance(case.payload, bytes):
            config.write_bytes(case.payload)
        else:
            config.write_text(case.payload)
    out = tmp_path / "out.zarr"
    return ["sweep", str(config), "--out", str(out), "--engine", "numpy", "--workers", "1"], out


@pytest.mark.parametrize("case", CORPUS, ids=str)
def test_bad_input(case: Case, tmp_path: Path) -> None:
    if case.door in ("set", "toml"):
        args, out = cli_args(case, tmp_path)
        _check_cli(args, case.needle, out)
        return
    if case.needle is None:
        _run_valid(case)
        return
    with pytest.raises(aacas.ConfigError) as info:
        _call(case)
    assert case.needle in str(info.value), (case.needle, str(info.value))
    assert "\n" not in str(info.value)


def _call(case: Case) -> Any:
    sc = preset("paper-v1")
    if case.door == "dict":
        return aacas.Scenario.from_dict(case.payload, base=sc)
    if case.door == "override":
        return aacas.build_setup(sc, case.payload)
    if case.door == "axis":
        field, kw = case.payload
        axes = [aacas.Axis(field=field, **kw)]
        sampling = aacas.sweeps.sweep.Sampling(n=2) if "range" in kw else None
        return aacas.SweepConfig(axes=axes, sampling=sampling)
    if case.door == "simulate":
        return aacas.simulate(aacas.build_setup(sc), **case.payload)
    if case.door == "rate":
        return _fake_result().aacas.success_rate(case.payload)
    if case.door == "api":
        return API_CALLS[case.payload][0]()
    raise AssertionError(case.door)


def _run_valid(case: Case) -> None:
    sc = preset("paper-v1").with_values(case.payload)
    over = {k: np.full(2, v) for k, v in case.payload.items() if k != "dt"}
    setup = aacas.build_setup(sc, over, n=2)
    assert setup.n == 2


def test_list_fields_shows_ranges() -> None:
    r = runner.invoke(app, ["list-fields"], terminal_width=200)
    assert r.exit_code == 0, r.output
    assert "range" in r.stdout
    names = (["evader.speed"], ["evader.speed:"])
    # a table row where it fits, else a line a field ("evader.speed: ...")
    row = next(line for line in r.stdout.splitlines() if line.split()[:1] in names)
    assert "[0.001, 1000]" in row


@pytest.mark.parametrize("what", ["folder", "/dev/null"])
def test_simulate_config_that_is_not_a_file(tmp_path: Path, what: str) -> None:
    config = Path("/dev/null") if what == "/dev/null" else tmp_path
    out = tmp_path / "ep"
    _check_cli(["simulate", str(config), "--out", str(out)], str(config), out)
