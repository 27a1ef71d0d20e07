"""Hypothesis strategies over the config models: any input validates or is one clean error.

Beside the seeded corpus of ``test_bad_inputs.py``, these draw scenario tables,
axes, sweeps and per-episode overrides from the field table itself (every field,
in-range and out-of-range numbers, wrong types, misspelt keys). Each draw either
validates or raises :class:`aacas.ConfigError` with one line naming a field it was
given; nothing else (no other exception, no multi-line message) is allowed.
Derandomised, so the normal test command runs the same draws every time.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import aacas
from aacas.scenario.fields import scenario_fields
from aacas.scenario.paths import canonical
from aacas.scenario.presets import preset

BASE = preset("paper-v1")
SPECS = scenario_fields(BASE)
NUMERIC = [s for s in SPECS if not s.categorical and s.bounds is not None]
PER_EPISODE = [s for s in NUMERIC if s.per_episode and s.path != "seed"]
FUZZ = settings(
    max_examples=400,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much],
)

anything = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(10**20), 10**20),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=6),
    st.lists(st.floats(-10, 10), max_size=3),
    st.dictionaries(st.text(max_size=3), st.integers(), max_size=2),
)


def _in_range(spec: Any) -> st.SearchStrategy[Any]:
    (low, low_open), (high, high_open) = spec.bounds
    low, high = max(low, -1e3), min(high, 1e3)
    return st.floats(low, high, exclude_min=low_open, exclude_max=high_open)


@st.composite
def numbers(draw: st.DrawFn, spec: Any) -> Any:
    """A value for a numeric field: in range, at or past a bound, or of a wrong type."""
    (low, _), (high, _) = spec.bounds
    edges = [v for v in (low, high) if not math.isinf(v)]
    past = [v + d for v in edges for d in (-1.0, 1.0, -1e-9, 1e-9)]
    return draw(
        st.one_of(
            _in_range(spec),
            st.sampled_from([*edges, *past] or [0.0]),
            anything,
        )
    )


def _typo(path: str) -> st.SearchStrategy[str]:
    head, _, leaf = path.rpartition(".")
    return st.sampled_from([leaf + "x", leaf[:-1], leaf[1:] + leaf[0]]).map(
        lambda w: f"{head}.{w}" if head else w
    )


@st.composite
def scenario_tables(draw: st.DrawFn) -> tuple[dict[str, Any], list[str]]:
    """A [scenario] table setting 1-3 fields (some misspelt), and the paths it sets."""
    specs = draw(st.lists(st.sampled_from(SPECS), min_size=1, max_size=3, unique_by=id))
    data: dict[str, Any] = {}
    paths = []
    for spec in specs:
        path = canonical(spec.path).replace("pursuers[0].", "pursuer.")
        if draw(st.integers(0, 9)) == 0:
            path = draw(_typo(path))
        value = draw(numbers(spec)) if spec in NUMERIC else draw(anything)
        node = data
        parts = path.split(".")
        for p in parts[:-1]:
            node = node.setdefault(p, {})
            if not isinstance(node, dict):
                break
        else:
            node[parts[-1]] = value
            paths.append(path)
    return data, paths


def _names_one(message: str, paths: list[str]) -> bool:
    leaves = {p.rpartition(".")[2] for p in paths} | {"dt", "t_max"}
    return any(leaf in message for leaf in leaves)


def _clean(exc: aacas.ConfigError) -> str:
    text = str(exc)
    assert text and "\n" not in text, text
    return text


@FUZZ
@given(scenario_tables())
def test_any_scenario_table_validates_or_is_one_clean_error(
    table: tuple[dict[str, Any], list[str]],
) -> None:
    data, paths = table
    try:
        aacas.Scenario.from_dict(data, base=BASE)
    except aacas.ConfigError as exc:
        assert _names_one(_clean(exc), paths), (data, str(exc))


@st.composite
def axes(draw: st.DrawFn) -> dict[str, Any]:
    spec = draw(st.sampled_from(SPECS))
    field = spec.path if draw(st.integers(0, 9)) else draw(_typo(spec.path))
    how = draw(st.sampled_from(["values", "linspace", "range"]))
    if how == "values":
        value: Any = draw(st.lists(numbers(spec) if spec in NUMERIC else anything, max_size=4))
    elif how == "linspace":
        value = draw(st.tuples(anything, anything, st.one_of(st.integers(-3, 6), anything)))
    else:
        value = draw(st.tuples(numbers(spec), numbers(spec)) if spec in NUMERIC else anything)
    kw = {"field": field, how: value}
    if draw(st.booleans()):
        kw["name"] = draw(st.one_of(st.text(max_size=6), anything))
    return kw


@FUZZ
@given(axes(), st.one_of(st.none(), st.integers(-2, 8), anything))
def test_any_axis_and_sweep_validate_or_are_one_clean_error(kw: dict[str, Any], n: Any) -> None:
    try:
        axis = aacas.Axis(**kw)
    except aacas.ConfigError as exc:
        assert _clean(exc).startswith("axis"), str(exc)
        return
    sampling = None if n is None else {"n": n}
    try:
        aacas.SweepConfig(scenario=BASE, axes=[axis], sampling=sampling)
    except aacas.ConfigError as exc:
        _clean(exc)


arrays = st.one_of(
    st.lists(st.floats(allow_nan=True, allow_infinity=True), min_size=0, max_size=4).map(np.array),
    st.lists(st.integers(-5, 5), min_size=1, max_size=3).map(np.array),
    st.lists(st.booleans(), min_size=1, max_size=3).map(np.array),
    st.lists(st.text(max_size=3), min_size=1, max_size=3).map(lambda v: np.array(v, object)),
    anything,
)


@FUZZ
@given(st.lists(st.sampled_from(PER_EPISODE), min_size=1, max_size=2, unique_by=id), arrays, arrays)
def test_any_override_builds_a_batch_or_is_one_clean_error(
    specs: list[Any], a: Any, b: Any
) -> None:
    over = {spec.path: v for spec, v in zip(specs, (a, b), strict=False)}
    try:
        setup = aacas.build_setup(BASE, over)
    except aacas.ConfigError as exc:
        assert _names_one(_clean(exc), list(over)) or "episodes" in str(exc), str(exc)
        return
    assert setup.n >= 0
