"""Sweeps: axis order, static vs per-episode fields, labels and round trips."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

import aacas
from aacas import Axis, SweepConfig, run_sweep


def _small(order: list[Axis]) -> xr.Dataset:
    return run_sweep(SweepConfig(scenario=aacas.preset("paper-v1"), axes=order))


def test_axis_order_does_not_change_cells() -> None:
    x = Axis(field="pursuer.x", linspace=(2.0, 14.0, 4))
    v = Axis(field="evader.variant", name="variant", values=["original", "both"])
    y = Axis(field="pursuer.y", values=[-6.0, 0.5, 7.0])
    a = _small([v, x, y])
    b = _small([x, v, y])
    c = _small([y, x, v])
    assert a["collided"].dims == ("variant", "pursuer_x", "pursuer_y")
    assert b["collided"].dims == ("pursuer_x", "variant", "pursuer_y")
    for other in (b, c):
        assert (a["steps"] == other["steps"].transpose(*a["steps"].dims)).all()
    # And each cell equals a single-episode run.
    sc = aacas.preset("paper-v1", evader__variant="both", pursuer__x=10.0, pursuer__y=7.0)
    one = aacas.simulate(aacas.build_setup(sc))
    assert int(a["steps"].sel(variant="both", pursuer_x=10.0, pursuer_y=7.0)) == one.steps[0]


def test_coords_carry_field_and_units_and_config_round_trips(tmp_path: Path) -> None:
    cfg = aacas.experiments.velocity_test(variants=("original", "radius"), n=4)
    ds = run_sweep(cfg)
    assert ds["evader_speed"].attrs == {"field": "evader.speed", "units": "m/s"}
    assert list(ds["variant"].values) == ["original", "radius"]
    assert SweepConfig.model_validate_json(ds.attrs["config"]) == cfg
    assert ds.attrs["aacas_version"] == aacas.__version__
    path = tmp_path / "v.nc"
    ds.to_netcdf(path, engine="h5netcdf")
    back = xr.open_dataset(path, engine="h5netcdf")
    assert back["collided"].dtype == bool
    xr.testing.assert_identical(back.load(), ds)


def test_also_sets_linked_fields() -> None:
    both = aacas.experiments.restricted_test(u_max=(0.5, 1.0), n=20, clamp_pursuer=True)
    evader_only = aacas.experiments.restricted_test(u_max=(0.5, 1.0), n=20)
    a = run_sweep(both)
    b = run_sweep(evader_only)
    assert json.loads(a["u_max"].attrs["also"]) == ["pursuer.u_max"]
    assert not (a["steps"] == b["steps"]).all()  # the pursuer's clamp changes the game


def test_static_numeric_axis_runs_one_batch_per_value() -> None:
    ds = _small(
        [Axis(field="dt", values=[0.01, 0.02]), Axis(field="pursuer.y", values=[-8.0, 8.0])]
    )
    assert ds["dt"].dtype == float
    assert (ds["steps"].sel(dt=0.02) < ds["steps"].sel(dt=0.01)).all()


def test_rates_and_wilson() -> None:
    ds = run_sweep(aacas.experiments.position_test(variants=("radius", "both"), n=10))
    rate = float(ds.aacas.success_rate())
    lo, hi = ds.aacas.wilson()
    assert lo < rate < hi
    counts = ds.aacas.counts()
    assert int(counts["collisions"] + counts["goals"] + counts["timeouts"]) == 200
    assert aacas.sweeps.analysis.wilson_interval(0, 10)[0] == 0.0


@pytest.mark.parametrize(
    "bad",
    [
        {"axes": []},
        {"axes": [{"field": "pursuer.x", "values": [1, 2], "linspace": [0, 1, 2]}]},
        {"axes": [{"field": "pursuer.x", "values": [1, 1]}]},
        {
            "axes": [
                {"field": "pursuer.x", "values": [1, 2]},
                {"field": "pursuer.x", "values": [3, 4]},
            ]
        },
    ],
)
def test_invalid_sweeps_raise_config_error(bad: dict) -> None:
    with pytest.raises(aacas.ConfigError):
        SweepConfig.from_dict(bad)


def test_per_episode_heading_aim_and_nan_free() -> None:
    ds = _small(
        [
            Axis(field="pursuer.heading", values=["aim", 0.0, 3.0]),
            Axis(field="pursuer.y", linspace=(-9.0, 9.0, 5)),
        ]
    )
    assert np.isfinite(ds["min_separation"].values).all()
    assert list(ds["pursuer_heading"].values) == ["aim", "0.0", "3.0"]
