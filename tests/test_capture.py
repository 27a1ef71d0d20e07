"""The capture-time solver against closed forms and against hj_reachability.

Small grids keep this file fast (a few seconds, plus one 41^3 hj_reachability table,
cached in the user cache like test_reach.py's).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from aacas.core import capture, hj, reach_tables
from aacas.core.errors import ConfigError

TWO_PI = 2.0 * math.pi


def _states(key: capture.CaptureKey) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    g = key.grid
    x, y, psi = np.meshgrid(g.axis(0), g.axis(1), g.axis(2), indexing="ij")
    return x, y, psi


def _straight_capture_time(key: capture.CaptureKey) -> np.ndarray:
    """Zero turn rates: the first ``t >= 0`` with ``|p + t w(psi)| <= R`` (inf: never)."""
    x, y, psi = _states(key)
    wx = -key.evader_speed + key.pursuer_speed * np.cos(psi)
    wy = key.pursuer_speed * np.sin(psi)
    a = wx * wx + wy * wy
    b = 2.0 * (x * wx + y * wy)
    c = x * x + y * y - key.radius**2
    disc = b * b - 4.0 * a * c
    with np.errstate(invalid="ignore", divide="ignore"):
        t = (-b - np.sqrt(disc)) / (2.0 * a)
    t = np.where((disc >= 0.0) & (t >= 0.0), t, np.inf)
    return np.where(c <= 0.0, 0.0, t)


def _near_boundary(inside: np.ndarray, cells: int) -> np.ndarray:
    """Nodes within ``cells`` nodes (any axis; psi periodic) of a node on the other side."""
    out = np.zeros_like(inside)
    for dx in range(-cells, cells + 1):
        for dy in range(-cells, cells + 1):
            for dz in range(-cells, cells + 1):
                out |= np.roll(inside, (dx, dy, dz), axis=(0, 1, 2)) != inside
    return out


def test_a_straight_evader_against_an_instant_turner_meets_the_intercept_time() -> None:
    # the evader flies straight at 4 m/s; the pursuer (6 m/s) takes any heading at once,
    # so its best is the collision course: the least t with |p_e(t) - p_p| <= R + v_p t
    ve, vp, radius = 4.0, 6.0, 2.0
    key = capture.CaptureKey(ve, vp, 0.0, math.inf, radius, horizon=4.0, nodes=51)
    table = capture.capture_table(key=key, cache=False)
    x, y, _ = _states(key)
    a = ve * ve - vp * vp
    b = -2.0 * (x * ve + radius * vp)
    c = x * x + y * y - radius**2
    exact = np.where(c <= 0.0, 0.0, (-b - np.sqrt(b * b - 4.0 * a * c)) / (2.0 * a))
    sel = (exact <= 3.5) & (np.abs(x) < 20.0) & (np.abs(y) < 12.0)  # away from the edges
    assert sel.sum() > 0.2 * sel.size
    err = table.capture_time[sel] - exact[sel]
    assert np.abs(err).max() <= 0.25 * key.dt, np.abs(err).max()  # measured 0.012 s, dt 0.071
    # on the evader's track pure pursuit is the collision course: tail chase and head-on
    j = int(np.argmin(np.abs(key.grid.axis(1))))
    assert key.grid.axis(1)[j] == pytest.approx(0.0, abs=1e-9)
    for xp in (-6.0, 10.0, 20.0):
        i = int(np.argmin(np.abs(key.grid.axis(0) - xp)))
        r0 = abs(key.grid.axis(0)[i])
        pure_pursuit = (r0 - radius) / (vp - ve if xp < 0 else vp + ve)
        got = table.capture_time[i, j, :]
        assert np.abs(got - pure_pursuit).max() <= 0.25 * key.dt, (xp, got, pure_pursuit)


def test_a_head_on_start_without_turns() -> None:
    key = capture.CaptureKey(4.0, 4.0, 0.0, 0.0, horizon=3.0, nodes=51)
    table = capture.capture_table(key=key, cache=False)
    g = key.grid
    j = int(np.argmin(np.abs(g.axis(1))))
    m = int(np.argmin(np.abs(g.axis(2) + math.pi)))  # psi = -pi: flying at the evader
    for xp in (6.0, 12.0, 20.0):
        i = int(np.argmin(np.abs(g.axis(0) - xp)))
        exact = (g.axis(0)[i] - key.radius) / 8.0  # the collision triangle, closing at 8 m/s
        assert table.capture_time[i, j, m] == pytest.approx(exact, abs=0.25 * key.dt)


def test_zero_turn_rates_match_the_analytic_set_and_times() -> None:
    key = capture.CaptureKey(4.0, 4.0, 0.0, 0.0, horizon=2.0, nodes=51)
    table = capture.capture_table(key=key, cache=False)
    exact = _straight_capture_time(key)
    for horizon in (1.0, 2.0):
        truth = exact <= horizon
        differ = table.unavoidable(horizon) != truth
        assert truth.sum() > 0.02 * truth.size  # a real set, not a speck
        assert differ.mean() <= 1e-3, (horizon, differ.mean())  # measured 0.060 % at 2 s
        assert not np.any(differ & ~_near_boundary(truth, 2))
    both = np.isfinite(exact) & (exact <= 2.0) & np.isfinite(table.capture_time)
    err = table.capture_time[both] - exact[both]
    assert np.abs(err).max() <= key.dt, np.abs(err).max()  # measured 0.078 s, dt 0.087
    assert abs(err.mean()) <= 0.05 * key.dt


def test_the_paper_game_agrees_with_hj_reachability() -> None:
    pytest.importorskip("hj_reachability")
    ref = hj.unavoidable_set(4.0, 4.0, TWO_PI, TWO_PI, nodes=41, horizon=3.0)
    key = capture.CaptureKey.from_reach_key(ref.key)
    table = capture.capture_table(key=key, cache=False)
    ours, theirs = table.unavoidable(), ref.unavoidable
    differ = ours != theirs
    assert theirs.sum() > 500
    # measured: 35 of 68,921 nodes, all captured here and not there, |V| <= 0.19 m
    assert differ.sum() <= 1e-3 * differ.size, differ.sum()
    cell = max(ref.grid.spacing[:2])
    assert np.abs(ref.value[differ]).max() <= cell  # within one cell of the boundary


def test_a_faster_pursuer_with_bounded_turns_agrees_with_hj_reachability() -> None:
    # a game where the turn bounds matter (a pursuer at half its bound loses 50 % of U)
    pytest.importorskip("hj_reachability")
    ref = hj.unavoidable_set(4.0, 5.0, 1.0, 2.0, nodes=31, horizon=3.0)
    table = capture.capture_table(key=capture.CaptureKey.from_reach_key(ref.key), cache=False)
    differ = table.unavoidable() != ref.unavoidable
    assert ref.unavoidable.sum() > 1000
    # measured: 237 of 29,791 nodes (hj_reachability's coarse tube is the larger), |V| <= 0.57 m
    assert differ.sum() <= 0.01 * differ.size, differ.sum()
    assert np.abs(ref.value[differ]).max() <= max(ref.grid.spacing[:2])  # one cell: 1.2 m


def test_sets_grow_with_the_horizon_and_agree_with_the_value() -> None:
    key = capture.CaptureKey(4.0, 4.0, 2.0, TWO_PI, horizon=3.0, nodes=31)
    table = capture.capture_table(key=key, cache=False)
    sizes = [table.unavoidable(t).sum() for t in (0.5, 1.0, 2.0, 3.0)]
    assert sizes == sorted(sizes) and sizes[0] < sizes[-1]
    np.testing.assert_array_equal(table.unavoidable(3.0), table.unavoidable())
    assert np.all(table.capture_time[table.value > 0.0] == np.inf)
    inside = np.hypot(*np.meshgrid(key.grid.axis(0), key.grid.axis(1), indexing="ij")) <= 2.0
    assert np.all(table.capture_time[inside] == 0.0)
    with pytest.raises(ConfigError, match="stops at"):
        table.unavoidable(4.0)


def test_a_faster_or_nimbler_pursuer_catches_more() -> None:
    base = dict(horizon=3.0, nodes=31)
    keys = [
        capture.CaptureKey(4.0, 4.0, 2.0, 2.0, **base),
        capture.CaptureKey(4.0, 4.0, 2.0, TWO_PI, **base),
        capture.CaptureKey(4.0, 5.0, 2.0, TWO_PI, **base),
    ]
    tables = capture.capture_tables(keys, cache=False)
    sets = [t.unavoidable() for t in tables]
    for small, big in zip(sets, sets[1:], strict=False):
        assert (small & ~big).sum() <= 1e-3 * small.size
        assert big.sum() > small.sum()


def test_a_batch_gives_each_games_own_table() -> None:
    keys = [
        capture.CaptureKey(4.0, 4.0, 2.0, TWO_PI, horizon=2.0, nodes=25),
        capture.CaptureKey(3.0, 5.0, 1.0, 3.0, horizon=1.5, nodes=25),
    ]
    batch = capture.capture_tables(keys, cache=False)
    for key, table in zip(keys, batch, strict=True):
        alone = capture.capture_table(key=key, cache=False)
        np.testing.assert_array_equal(table.capture_time, alone.capture_time)
        np.testing.assert_array_equal(table.value, alone.value)


def test_tables_are_cached_by_their_key(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.setenv("AACAS_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(capture, "_MEMORY", {})
    key = capture.CaptureKey(4.0, 4.0, horizon=1.0, nodes=21)
    first = capture.capture_table(key=key)
    assert not first.cached and capture.cache_path(key).is_file()
    assert capture.cache_path(key).parent == hj.cache_dir()
    monkeypatch.setattr(capture, "_MEMORY", {})
    second = capture.capture_table(key=key)
    assert second.cached
    np.testing.assert_array_equal(first.capture_time, second.capture_time)
    other = capture.CaptureKey(4.0, 4.0, horizon=1.0, nodes=21, courant=0.5)
    assert capture.cache_path(other) != capture.cache_path(key)
    capture.cache_path(key).write_bytes(b"damaged")
    monkeypatch.setattr(capture, "_MEMORY", {})
    assert not capture.capture_table(key=key).cached


@pytest.mark.parametrize(
    ("options", "match"),
    [
        ({"courant": 0.0}, "courant"),
        ({"evader_levels": 4}, "odd"),
        ({"nodes": 3}, "nodes"),
        ({"horizon": -1.0}, "horizon"),
    ],
)
def test_bad_parameters_name_themselves(options: dict[str, float], match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        capture.capture_table(4.0, 4.0, **options)  # type: ignore[arg-type]


def test_unknown_options_are_refused() -> None:
    with pytest.raises(ConfigError, match="accuracy"):
        capture.capture_table(4.0, 4.0, accuracy="low")


def test_unavoidable_set_takes_the_capture_solver_by_name(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    monkeypatch.setenv("AACAS_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(reach_tables, "_MEMORY", {})
    default = hj.game_key(4.0, 4.0, nodes=21, horizon=1.0)
    assert default.solver == "hj_reachability" and "solver" not in default.describe()
    key = hj.game_key(4.0, 4.0, nodes=21, horizon=1.0, solver="capture")
    assert hj.cache_path(key) != hj.cache_path(default)
    table = hj.unavoidable_set(key=key)
    direct = capture.capture_table(key=capture.CaptureKey.from_reach_key(key), cache=False)
    np.testing.assert_array_equal(table.unavoidable, direct.unavoidable())
    assert table.s_e.shape == table.dv_dpsi.shape == key.shape
    # the capture table is the one cached on disk (the switching functions are derived)
    assert capture.cache_path(capture.CaptureKey.from_reach_key(key)).is_file()
    assert not hj.cache_path(key).is_file()
    with pytest.raises(ConfigError, match="solver"):
        hj.game_key(4.0, 4.0, solver="fast")
    with pytest.raises(ConfigError, match="closed-loop"):
        hj.ReachKey(4.0, 4.0, policy="flee", solver="capture")


def test_the_hj_filter_and_pursuer_on_capture_tables_keep_aacas_outside_the_tube(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    # The hj filter's guarantee with tables of the capture-time solver (no JAX): from
    # every start beyond a band of U(T) the filtered evader escapes the HJ-optimal
    # pursuer, where AACAS alone is caught; both engines agree.
    import aacas
    from aacas.studies import reach

    monkeypatch.setenv("AACAS_CACHE_DIR", str(tmp_path))
    table = {"nodes": 41, "horizon": 2.5, "solver": "capture"}
    margin = 1.0  # above this table's grid error (41 nodes over 36 m, 0.9 m spacing)
    sc = aacas.Scenario.from_dict(
        {
            "t_max": table["horizon"],
            "evader": {
                "variant": "both",
                "filter": {"kind": "hj", "margin": margin, "small_margin": True, **table},
            },
            "pursuers": [{"kind": "hj_optimal", **table}],
        },
        base=aacas.preset("paper-v1"),
    )
    cfg = aacas.SweepConfig(
        name="hj-filter, capture tables",
        scenario=sc,
        axes=[
            aacas.Axis(field="pursuer.x", linspace=(0.0, 20.0, 24)),
            aacas.Axis(field="pursuer.y", linspace=(-10.0, 10.0, 24)),
            aacas.Axis(field="pursuer.heading", linspace=(-3.0, 3.0, 6)),
        ],
    )
    got = reach.readout(cfg, **table)
    assert got.attrs["reach_solver"] == "capture"
    outside = got["value"].values > margin + 0.5  # plus a band for the grid error
    assert outside.sum() > 1500
    ds = aacas.run_sweep(cfg, engine="numba")
    assert not ds["collided"].values[outside].any()
    bare = aacas.run_sweep(
        cfg.model_copy(update={"scenario": sc.with_values({"evader.filter": None})}),
        engine="numba",
    )
    assert bare["collided"].values[outside].sum() > 20
    small = cfg.model_copy(
        update={"axes": [aacas.Axis(field="pursuer.x", linspace=(2.0, 18.0, 8)), *cfg.axes[1:2]]}
    )
    a = aacas.run_sweep(small, engine="numpy")
    b = aacas.run_sweep(small, engine="numba")
    assert np.array_equal(a["outcome"].values, b["outcome"].values)
    assert np.array_equal(a["steps"].values, b["steps"].values)
    assert list(tmp_path.glob("reach/capture-*.npz"))  # cached under the solver's key
