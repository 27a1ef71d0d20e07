"""Lookup tables for component rules: numpy and compiled engines, batching, kernel reuse.

A toy pursuer (named by import path, not registered) steers by a turn rate read from a
3-D table over the evader's relative position and its own heading:
``u = rate * clip(interp(table, x_rel, y_rel, heading), -1, 1)``. Its static field
``law`` picks the table: ``"sine"`` (float32, ``sin(bearing - heading + phase)``, a
pursuit law) or ``"linear"`` (float64, ``y_rel / 10``, which trilinear interpolation
reproduces, so a closed-form twin without tables is a second implementation).
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path
from typing import Any, Literal

import numba as nb
import numpy as np
import pytest
from pydantic import Field

import aacas
from aacas.components.base import CompiledRule
from aacas.core.tables import Grid3, grid_names, grid_tables, interp3, interpolate, read_grid
from aacas.engines import compiled
from aacas.scenario.setup import GameSetup

#: Relative position (m) on [-30, 30]^2 every 1 m; heading periodic, 36 nodes.
GRID = Grid3(
    (-30.0, -30.0, -math.pi), (1.0, 1.0, 2 * math.pi / 36), (61, 61, 36), (False, False, True)
)
#: Every call of ``TablePursuer.tables``: the static values it got.
CALLS: list[dict[str, Any]] = []


def table_values(law: str, phase: float) -> np.ndarray:
    """The analytic table on :data:`GRID` (float32 for ``sine``, float64 for ``linear``)."""
    x, y, z = np.meshgrid(*(GRID.axis(a) for a in range(3)), indexing="ij")
    if law == "linear":
        return y / 10.0
    return np.sin(np.arctan2(y, x) - z + phase).astype(np.float32)


class TablePursuerConfig(aacas.PursuerConfig):
    """The table pursuer: which table, its phase, and the turn rate at a table value of 1."""

    law: Literal["sine", "linear"] = Field("sine", description="which table steers it")
    phase: float = Field(0.0, ge=-math.pi, le=math.pi, description="sine table's phase (rad)")
    rate: float = Field(2.0, gt=0, le=10.0, description="turn rate at table value 1 (rad/s)")


@nb.njit(inline="always", error_model="numpy")
def _table_row(s, ints, i, W, A, P, M, E, T):  # type: ignore[no-untyped-def]
    dx = s[E[0] + i] - s[A[0] + i]
    dy = s[E[1] + i] - s[A[1] + i]
    v, _inside = interp3(T[0], T[1], T[2], T[3], T[4], dx, dy, s[A[2] + i])
    v = -1.0 if v < -1.0 else (1.0 if v > 1.0 else v)
    return s[P[0] + i] * v, 0.0, 0.0


class TablePursuer(aacas.Pursuer):
    """Turn rate ``rate * clip(table(x_rel, y_rel, heading), -1, 1)`` (a test kind)."""

    kind = "test_table_pursuer"
    Config = TablePursuerConfig
    steers = "turn_rate"
    static_fields = frozenset({"law", "phase"})
    compiled = CompiledRule(row=_table_row, params=("rate",), tables=grid_names("turn"))

    def tables(self, static: Any) -> dict[str, np.ndarray]:
        CALLS.append(dict(static))
        return grid_tables("turn", GRID, table_values(static["law"], static["phase"]))

    def command(self, view, params, memory):  # type: ignore[no-untyped-def]
        grid, values = read_grid(view.tables, "turn")
        p, e = view.agent, view.target
        v, _inside = interpolate(grid, values, e.x - p.x, e.y - p.y, p.heading)
        return params["rate"] * np.clip(v, -1.0, 1.0), memory


class LinearTwinConfig(aacas.PursuerConfig):
    """The closed-form twin of the ``linear`` table."""

    rate: float = Field(2.0, gt=0, le=10.0, description="turn rate at y_rel = 10 m (rad/s)")


@nb.njit(inline="always", error_model="numpy")
def _twin_row(s, ints, i, W, A, P, M, E):  # type: ignore[no-untyped-def]
    v = (s[E[1] + i] - s[A[1] + i]) / 10.0
    v = -1.0 if v < -1.0 else (1.0 if v > 1.0 else v)
    return s[P[0] + i] * v, 0.0, 0.0


class LinearTwin(aacas.Pursuer):
    """Turn rate ``rate * clip(y_rel / 10, -1, 1)``, without a table (a test kind)."""

    kind = "test_linear_twin"
    Config = LinearTwinConfig
    steers = "turn_rate"
    compiled = CompiledRule(row=_twin_row, params=("rate",))

    def command(self, view, params, memory):  # type: ignore[no-untyped-def]
        v = (view.target.y - view.agent.y) / 10.0
        return params["rate"] * np.clip(v, -1.0, 1.0), memory


class Forgetful(TablePursuer):
    """Declares a table it does not give (a broken test kind)."""

    def tables(self, static: Any) -> dict[str, np.ndarray]:
        return {}


TABLE = f"{__name__}:TablePursuer"
TWIN = f"{__name__}:LinearTwin"


def scenario(kind: str = TABLE, **fields: Any) -> aacas.Scenario:
    """AACAS ``both`` against one pursuer of ``kind`` (turn rate bounded at 3 rad/s)."""
    pursuer = {"kind": kind, "u_max": 3.0, "speed": 5.0, **fields}
    return aacas.Scenario.from_dict(
        {"evader": {"variant": "both"}, "pursuers": [pursuer]}, base=aacas.preset("paper-v1")
    )


def starts(n: int = 10, seed: int = 0) -> dict[str, np.ndarray]:
    """Pursuer starts on an ``n x n`` grid, a random turn rate scale per episode."""
    x, y = np.meshgrid(np.linspace(2.0, 20.0, n), np.linspace(-10.0, 10.0, n), indexing="ij")
    rate = np.random.default_rng(seed).uniform(0.5, 4.0, n * n)
    return {"pursuer.x": x.ravel(), "pursuer.y": y.ravel(), "pursuer.rate": rate}


def same_results(a: aacas.Outcomes, b: aacas.Outcomes, atol: float = 1e-9) -> None:
    """Outcome for outcome, step for step; min separations within ``atol`` (m)."""
    np.testing.assert_array_equal(a.outcome, b.outcome)
    np.testing.assert_array_equal(a.steps, b.steps)
    np.testing.assert_allclose(a.min_separation, b.min_separation, rtol=0, atol=atol)


def test_the_grid_tables_round_trip_and_read_the_analytic_function() -> None:
    t = grid_tables("turn", GRID, table_values("sine", 0.3))
    assert list(t) == list(grid_names("turn"))
    grid, values = read_grid(t, "turn")
    assert grid == GRID and values is t["turn"]
    # At the nodes the table is the function (to float32 rounding).
    x, y, z = np.array([3.0, -7.0, 0.0]), np.array([4.0, 2.0, -5.0]), GRID.axis(2)[[5, 0, 30]]
    v, inside = interpolate(grid, values, x, y, z)
    assert inside.all()
    np.testing.assert_allclose(v, np.sin(np.arctan2(y, x) - z + 0.3), atol=1e-7)
    with pytest.raises(ValueError, match="shape"):
        grid_tables("turn", GRID, np.zeros((2, 2, 2)))


@pytest.mark.parametrize("engine", ["numpy", "numba"])
def test_a_linear_table_flies_as_its_closed_form_twin(engine: str) -> None:
    table = aacas.build_setup(scenario(law="linear"), starts())
    twin = aacas.build_setup(scenario(TWIN), starts())
    assert aacas.engines.resolve(engine, table) == engine
    a = aacas.simulate(table, engine=engine)
    b = aacas.simulate(twin, engine=engine)
    same_results(a, b)
    assert 0 < np.count_nonzero(a.outcome == aacas.Outcome.COLLISION) < len(a.outcome)


def test_numpy_and_compiled_engines_agree_with_tables() -> None:
    setup = aacas.build_setup(scenario(), starts(12, seed=1))
    assert aacas.engines.choose("auto", setup).engine == "numba"
    del CALLS[:]
    a = aacas.simulate(setup, engine="numpy")
    b = aacas.simulate(setup, engine="numba")
    assert CALLS == [{"law": "sine", "phase": 0.0}]  # once per batch, whatever the engines
    same_results(a, b)
    collided = np.count_nonzero(a.outcome == aacas.Outcome.COLLISION)
    assert 0 < collided < len(a.outcome)
    # Across threads and working-row counts, the same bits.
    c = aacas.simulate(setup, engine="numba", workers=2, chunk_size=7)
    assert c.min_separation.tobytes() == b.min_separation.tobytes()


def test_a_static_field_is_one_value_per_batch() -> None:
    sine = aacas.build_setup(scenario(), starts(3))
    linear = aacas.build_setup(scenario(law="linear"), starts(3))
    assert sine.pursuers[0].static == (("law", "sine"), ("phase", 0.0))
    assert sine.static_key() != linear.static_key()
    with pytest.raises(ValueError, match="static"):
        GameSetup.concat([sine, linear])
    with pytest.raises(aacas.ConfigError, match="cannot vary within a batch"):
        aacas.build_setup(scenario(), {"pursuer.law": np.array(["sine", "linear"], dtype=object)})


@pytest.mark.parametrize("engine", ["numpy", "numba"])
def test_a_sweep_over_static_values_runs_each_batch_with_its_own_table(engine: str) -> None:
    config = aacas.SweepConfig(
        name="tables",
        scenario=scenario(rate=2.5),
        axes=[
            aacas.Axis(field="pursuer.law", values=["sine", "linear"]),
            aacas.Axis(field="pursuer.phase", values=[0.0, 0.6]),
            aacas.Axis(field="pursuer.x", linspace=(2.0, 20.0, 6)),
            aacas.Axis(field="pursuer.y", linspace=(-10.0, 10.0, 6)),
        ],
    )
    del CALLS[:]
    ds = aacas.run_sweep(config, engine=engine)
    assert ds.attrs["engine"] == engine
    assert sorted(CALLS, key=repr) == sorted(
        ({"law": law, "phase": ph} for law in ("sine", "linear") for ph in (0.0, 0.6)), key=repr
    )
    x, y = np.meshgrid(np.linspace(2.0, 20.0, 6), np.linspace(-10.0, 10.0, 6), indexing="ij")
    seps = {}
    for law in ("sine", "linear"):
        for phase in (0.0, 0.6):
            alone = aacas.simulate(
                aacas.build_setup(
                    scenario(rate=2.5, law=law, phase=phase),
                    {"pursuer.x": x.ravel(), "pursuer.y": y.ravel()},
                ),
                engine=engine,
            )
            cell = ds.sel(pursuer_law=law, pursuer_phase=phase)
            got = cell["min_separation"].values.ravel()
            assert got.tobytes() == alone.min_separation.tobytes(), (law, phase)
            seps[law, phase] = got
    assert not np.array_equal(seps["sine", 0.0], seps["linear", 0.0])
    assert not np.array_equal(seps["sine", 0.0], seps["sine", 0.6])
    # The linear table ignores the phase: the same results.
    assert seps["linear", 0.0].tobytes() == seps["linear", 0.6].tobytes()


def test_new_table_contents_reuse_the_compiled_kernel() -> None:
    over = starts(8, seed=2)
    first = aacas.build_setup(scenario(phase=0.0), over)
    out0 = aacas.simulate(first, engine="numba")
    k = compiled.kernel(first)
    assert k.tables == [(1, grid_names("turn"))]
    signatures = list(k.module.advance.signatures)  # one per table dtype seen so far
    assert any("float32, 3" in str(sig) for sig in signatures)
    for phase in (0.4, -1.0):
        other = aacas.build_setup(scenario(phase=phase), over)
        out = aacas.simulate(other, engine="numba")
        assert compiled.kernel(other) is k
        assert list(k.module.advance.signatures) == signatures  # nothing recompiled
        assert not np.array_equal(out.min_separation, out0.min_separation)
        same_results(out, aacas.simulate(other, engine="numpy"))
    # The kernel text does not hold the table: the phase is nowhere in it.
    text = Path(k.module.__file__).read_text()
    assert "TP0" in text and "0.4" not in text


def test_a_fresh_process_loads_the_cached_kernel_for_new_table_contents() -> None:
    over = starts(4, seed=3)
    aacas.simulate(aacas.build_setup(scenario(phase=0.2), over), engine="numba")
    code = f"""
import json, sys
sys.path.insert(0, {str(Path(__file__).parent)!r})
import numpy as np, aacas
from aacas.engines import compiled
from aacas.scenario.setup import GameSetup
from test_compiled_tables import scenario, starts
setup = aacas.build_setup(scenario(phase=-0.9), starts(4, seed=3))
out = aacas.simulate(setup, engine="numba")
stats = compiled.kernel(setup).module.advance.stats
print(json.dumps({{"hits": sum(stats.cache_hits.values()),
                  "misses": sum(stats.cache_misses.values()),
                  "sep": out.min_separation.tolist()}}))
"""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    run = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=300
    )
    assert run.returncode == 0, run.stderr
    got = json.loads(run.stdout.strip().splitlines()[-1])
    assert got["hits"] >= 1 and got["misses"] == 0
    here = aacas.simulate(aacas.build_setup(scenario(phase=-0.9), over), engine="numba")
    assert np.array(got["sep"]).tobytes() == here.min_separation.tobytes()


def test_a_table_a_compiled_rule_names_but_is_not_given_is_an_error() -> None:
    setup = aacas.build_setup(scenario(f"{__name__}:Forgetful"), starts(2))
    with pytest.raises(TypeError, match=r"Forgetful.*\['turn', 'turn.lo'"):
        aacas.simulate(setup, engine="numba")


def test_tables_are_read_only() -> None:
    setup = aacas.build_setup(scenario(), starts(2))
    tables = aacas.components.base.batch_tables(setup.pursuers[0])
    assert not tables["turn"].flags.writeable and tables["turn"].flags.c_contiguous
    assert tables["turn"].dtype == np.float32 and tables["turn.shape"].dtype == np.int64


def test_games_without_tables_keep_their_kernel() -> None:
    # The paper's game: no table argument, no extra argument to any rule.
    src = compiled._build(aacas.build_setup(aacas.preset("paper-v1")))[0]
    assert "final, ams, hit):" in src and ", TE" not in src and ", TP0" not in src
    assert compiled._build(aacas.build_setup(scenario(TWIN)))[4] == []
    with_table = compiled._build(aacas.build_setup(scenario()))[0]
    assert "final, ams, hit, TP0):" in with_table
