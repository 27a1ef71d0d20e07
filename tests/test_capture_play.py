"""The capture-time solver's fixed point, optimal play, domain and read-out over many games.

Small grids (21^3 to 41^3) keep this file to seconds once the kernels are compiled.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from aacas.core import capture, reach_tables
from aacas.studies import reach, worst_case

TWO_PI = 2.0 * math.pi


def test_a_game_the_evader_wins_stops_at_its_fixed_point_with_the_whole_march_tables() -> None:
    # a faster evader: the tube stops changing after about a second; the march stops there
    key = capture.CaptureKey(8.0, 4.0, horizon=6.0, nodes=25, domain=(-20, 20, -20, 20))
    ttc, v, conv = capture._solve_batch([key])
    full_ttc, full_v, full_conv = capture._solve_batch([key], stop=False)
    assert 0.0 < conv[0] < 3.0 and conv[0] == full_conv[0]
    np.testing.assert_array_equal(ttc, full_ttc)
    np.testing.assert_array_equal(v, full_v)
    # a faster pursuer keeps catching more: no fixed point before the horizon
    chase = capture.CaptureKey(4.0, 6.0, horizon=3.0, nodes=25, domain=(-20, 20, -20, 20))
    assert math.isinf(capture.capture_table(key=chase, cache=False).converged)


def test_the_horizon_of_convergence_survives_the_cache(
    monkeypatch: pytest.MonkeyPatch, tmp_path: object
) -> None:
    monkeypatch.setenv("AACAS_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(capture, "_MEMORY", {})
    key = capture.CaptureKey(8.0, 4.0, horizon=4.0, nodes=21, domain=(-20, 20, -20, 20))
    first = capture.capture_table(key=key)
    monkeypatch.setattr(capture, "_MEMORY", {})
    again = capture.capture_table(key=key)
    assert again.cached and again.converged == first.converged < key.horizon
    chase = capture.CaptureKey(4.0, 6.0, horizon=1.0, nodes=21)
    capture.capture_table(key=chase)
    monkeypatch.setattr(capture, "_MEMORY", {})
    assert math.isinf(capture.capture_table(key=chase).converged)  # inf round-trips


def _flee(x: float, y: float, ve: float, vp: float, ue: float, pursuer: str) -> float:
    """The certificate's evader (turn the pursuer astern, then fly straight away) against a
    pursuit law, simulated in the world frame: the least range over 20 s."""
    pe, th = np.zeros(2), 0.0
    pp = np.array([x, y])
    thp = math.atan2(-y, -x)  # the pursuer starts aimed at the evader
    dt, least = 0.002, math.hypot(x, y)
    los_prev = math.atan2(pe[1] - pp[1], pe[0] - pp[0])
    for _ in range(10_000):
        away = math.atan2(pe[1] - pp[1], pe[0] - pp[0])  # from the pursuer to the evader
        err = (away - th + math.pi) % TWO_PI - math.pi
        th += float(np.clip(err / dt, -ue, ue)) * dt
        los = away
        if pursuer == "pure":
            cmd = (los - thp + math.pi) % TWO_PI - math.pi
            thp += float(np.clip(cmd / dt, -TWO_PI, TWO_PI)) * dt
        else:  # proportional navigation, N = 4
            rate = ((los - los_prev + math.pi) % TWO_PI - math.pi) / dt
            thp += float(np.clip(4.0 * rate, -TWO_PI, TWO_PI)) * dt
        los_prev = los
        pe += dt * ve * np.array([math.cos(th), math.sin(th)])
        pp += dt * vp * np.array([math.cos(thp), math.sin(thp)])
        least = min(least, float(np.hypot(*(pe - pp))))
    return least


@settings(max_examples=25, deadline=None)
@given(
    r=st.floats(2.2, 30.0),
    bearing=st.floats(-math.pi, math.pi),
    speeds=st.tuples(st.floats(1.0, 10.0), st.floats(0.0, 1.0)),
    pursuer=st.sampled_from(["pure", "pn"]),
)
def test_the_flee_certificate_is_sound_against_pursuit_laws(
    r: float, bearing: float, speeds: tuple[float, float], pursuer: str
) -> None:
    ve, share = speeds
    vp, ue, radius = ve * share, TWO_PI, 2.0
    x, y = r * math.cos(bearing), r * math.sin(bearing)
    if capture._flee_certificate(x, y, r, ve, vp, ue, radius):
        assert _flee(x, y, ve, vp, ue, pursuer) > radius


def test_the_flee_certificate_needs_the_faster_evader_and_room() -> None:
    astern = (-20.0, 0.0, 20.0)
    assert capture._flee_certificate(*astern, 4.0, 4.0, TWO_PI, 2.0)
    assert not capture._flee_certificate(*astern, 4.0, 4.1, TWO_PI, 2.0)  # a faster pursuer
    assert not capture._flee_certificate(*astern, 4.0, 3.0, 0.0, 2.0)  # no turn at all
    assert not capture._flee_certificate(2.5, 0.0, 2.5, 4.0, 3.0, TWO_PI, 2.0)  # too close


@pytest.fixture(scope="module")
def paper_table() -> capture.CaptureTable:
    return capture.capture_table(4.0, 4.0, nodes=41, horizon=4.75, cache=False)


def test_optimal_play_on_the_paper_table_catches_u_and_spares_the_rest_beyond_a_band(
    paper_table: capture.CaptureTable,
) -> None:
    x, y, psi = reach.relative_starts(reach.start_states(reach.position_geometry(20)))
    played = capture.play(paper_table, x, y, psi)
    v, _ = paper_table.lookup(x, y, psi)
    caught = played.outcome == capture.CAUGHT
    cell = max(paper_table.grid.spacing[:2])
    assert played.judged.all()
    assert (v <= 0.0).sum() > 5 and caught[v <= 0.0].all()
    assert not caught[v > 2.0 * cell].any()  # the table's own grid error: 1.5 cells here
    # inside U the play is caught no later than the table's capture time allows, roughly
    t_star = capture.start_capture_time(paper_table, x, y, psi)
    both = caught & (v <= 0.0)
    assert np.all(played.time[both] <= t_star[both] + 1.0)


def test_a_domain_too_small_leaves_starts_unjudged_and_a_large_one_judges_them() -> None:
    # a faster pursuer that turns slowly (a 6 m turn radius), 8 m ahead flying the same
    # way: it must loop round to come back, out of a 10 m domain, inside the automatic one
    game = (4.0, 6.0, TWO_PI, 1.0)
    small = capture.capture_table(*game, nodes=31, horizon=4.0, domain=(-10, 10, -10, 10))
    played = capture.play(small, 8.0, 0.0, 0.0)
    assert played.outcome[0] == capture.LEFT and not played.judged[0]
    wide = capture.auto_domain([8.0], [0.0], [(*game, 2.0)], 4.0, 31)
    big = capture.capture_table(*game, nodes=31, horizon=4.0, domain=wide, cache=False)
    assert capture.play(big, 8.0, 0.0, 0.0).judged[0]


def test_the_auto_domain_covers_the_starts_and_the_turning_room() -> None:
    games = [(4.0, 6.0, TWO_PI, 2.0, 2.0), (1.0, 1.0, 0.0, TWO_PI, 3.0)]
    lo_x, hi_x, lo_y, hi_y = capture.auto_domain([3.0, -4.0], [4.0, 0.0], games, 2.0, 41)
    assert lo_x == lo_y == -hi_x == -hi_y
    # the farthest start (5 m) + R + min(2 v/u, v T) for each player, then 2 cells more
    need = max(5.0 + 2.0 + 2 * 4 / TWO_PI + 2 * 6 / 2.0, 5.0 + 3.0 + 1.0 * 2.0 + 2 / TWO_PI)
    assert hi_x == pytest.approx(need * 40 / 36, abs=0.011)


def test_the_capture_read_out_of_the_velocity_test_judges_every_cell_and_times_capture() -> None:
    cfg = worst_case.test_sweep("velocity", 4, ("both",))  # 16 speed pairs: beyond 8 tables
    ds = reach.readout(cfg, solver="capture", domain="auto", horizon=15.0, nodes=21, cache=False)
    assert ds.attrs["reach_table_count"] == 16
    assert ds.attrs["reach_domain"][1] > 20.0  # the start is 20 m away
    u = ds["unavoidable"].values
    t = ds["capture_time"].values
    assert ds["judged"].values.all()
    assert np.all(np.isfinite(t[u])) and np.all((t[u] > 0) & (t[u] <= 15.0))
    assert np.all(np.isinf(t[~u]))
    ve, vp = ds["evader_speed"], ds["pursuer_speed"]
    slower = (vp <= ve).broadcast_like(ds["unavoidable"]).values
    faster = (vp > ve).broadcast_like(ds["unavoidable"]).values
    assert slower.any() and faster.any()
    assert not u[slower].any()  # never a pursuer no faster than the evader
    assert u[faster].all()  # always a faster one, over 15 s (as fast and as agile)
    # the cells of a tile read alone, as a store reads them
    flat = np.array([1, 6, 14])
    part = reach.readout(
        cfg, solver="capture", domain="auto", horizon=15.0, nodes=21, cache=False, cells=flat
    )
    for name in ("value", "capture_time", "judged", "unavoidable"):
        np.testing.assert_array_equal(part[name], ds[name].values.reshape(-1)[flat])


def test_table_memory_forgets_the_least_recent_beyond_its_budget() -> None:
    memory = reach_tables.TableMemory(max_bytes=3 * 8000)

    class Table:
        def __init__(self) -> None:
            self.a = np.zeros(1000)  # 8,000 bytes

    for k in range(3):
        memory[k] = Table()
    assert list(memory) == [0, 1, 2]
    memory.get(0)  # now the most recent
    memory[3] = Table()
    assert list(memory) == [2, 0, 3]


def test_an_interrupted_read_out_run_again_solves_only_the_rest(
    monkeypatch: pytest.MonkeyPatch, tmp_path: object
) -> None:
    monkeypatch.setenv("AACAS_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(reach, "CAPTURE_CHUNK", 4)
    cfg = worst_case.test_sweep("velocity", 4, ("both",))  # 16 games, 4 batches
    solved: list[int] = []
    stop_at = [3]
    march = capture._solve_batch

    def counting(keys, progress=None, stop=True):  # type: ignore[no-untyped-def]
        solved.append(len(keys))
        if len(solved) == stop_at[0]:
            raise KeyboardInterrupt  # this batch never finishes
        return march(keys, progress, stop)

    monkeypatch.setattr(capture, "_solve_batch", counting)
    options = {"solver": "capture", "domain": "auto", "horizon": 6.0, "nodes": 15}
    monkeypatch.setattr(capture, "_MEMORY", {})
    with pytest.raises(KeyboardInterrupt):
        reach.readout(cfg, **options)
    assert solved == [4, 4, 4]
    # run again (a new process: only the disk cache): the two finished batches are read
    monkeypatch.setattr(capture, "_MEMORY", {})
    solved.clear()
    stop_at[0] = 0
    again = reach.readout(cfg, **options)
    assert solved == [4, 4]
    monkeypatch.setattr(capture, "_solve_batch", march)
    fresh = reach.readout(cfg, cache=False, **options)
    for name in ("value", "capture_time", "judged", "unavoidable"):
        np.testing.assert_array_equal(again[name].values, fresh[name].values)
    # the finished map itself is cached: the same read-out again opens one file
    monkeypatch.setattr(capture, "_MEMORY", {})
    stop_at[0] = 1  # any solve, or a table read, would now fail
    monkeypatch.setattr(capture, "_solve_batch", counting)
    monkeypatch.setattr(capture, "_load", None)
    solved.clear()
    hit = reach.readout(cfg, **options)
    assert solved == []
    for name in ("value", "capture_time", "judged", "unavoidable"):
        np.testing.assert_array_equal(hit[name].values, fresh[name].values)
    maps = list(Path(str(tmp_path)).glob("reach/readout-*.nc"))
    assert len(maps) == 1
    maps[0].write_bytes(b"damaged")  # a damaged map is made again
    monkeypatch.undo()
    monkeypatch.setenv("AACAS_CACHE_DIR", str(tmp_path))
    again = reach.readout(cfg, **options)
    np.testing.assert_array_equal(again["value"].values, fresh["value"].values)
    assert maps[0].read_bytes()[:4] != b"dama"
