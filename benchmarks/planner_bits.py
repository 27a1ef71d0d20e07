"""Outcomes of the comparison planners' games, to compare two trees bit for bit.

Run: ``.venv/bin/python benchmarks/planner_bits.py SRC OUT.npz`` for each tree, then
``.venv/bin/python benchmarks/planner_bits.py --compare A.npz B.npz``. 48 games (24,000
episodes) of ``velocity_obstacle`` and ``daidalus_bands``: the paper grid, wind, two
pursuers and two obstacles, an obstacle alone; periods 0.1, 0 and 0.25; default and other
parameters; compiled engine. Every ``Outcomes`` field, NaN-aware. Not part of the suite.
"""

import dataclasses
import sys

if sys.argv[1] == "--compare":
    import numpy as np

    a, b = np.load(sys.argv[2]), np.load(sys.argv[3])
    assert set(a.files) == set(b.files), set(a.files) ^ set(b.files)
    bad = [
        k
        for k in a.files
        if not (
            a[k].shape == b[k].shape
            and np.array_equal(a[k], b[k], equal_nan=a[k].dtype.kind == "f")
        )
    ]
    print(len(a.files), "arrays compared;", len(bad), "differ", bad[:20])
    sys.exit(1 if bad else 0)
sys.path.insert(0, sys.argv[1])
import numpy as np

from aacas import Scenario
from aacas.engines import simulate
from aacas.scenario.build import build_setup


def grid(n):
    x, y = np.meshgrid(np.linspace(0.0, 20.0, n), np.linspace(-10.0, 10.0, n))
    return {"pursuer.x": x.ravel(), "pursuer.y": y.ravel()}


rng = np.random.default_rng(7)
cases = []
for kind in ("velocity_obstacle", "daidalus_bands"):
    extra_kind = (
        [{}, {"horizon": None, "candidates": 37}]
        if kind == "velocity_obstacle"
        else [{}, {"hysteresis": 0.6, "tracks": 37, "tau": 0.0}]
    )
    for period in (0.1, 0.0, 0.25):
        for ek in extra_kind:
            ev = {"kind": kind, "period": period, **ek}
            cases.append((f"{kind} p{period} {ek} grid", {"evader": ev}, grid(30)))
            cases.append(
                (
                    f"{kind} p{period} {ek} wind",
                    {"evader": ev, "wind_x": 1.0, "wind_y": -1.5},
                    grid(20),
                )
            )
            n = 400
            over = {
                "pursuer.x": rng.uniform(-15, 25, n),
                "pursuer.y": rng.uniform(-15, 15, n),
                "obstacles[0].coeffs_x[0]": rng.uniform(0, 30, n),
                "obstacles[0].coeffs_y[0]": rng.uniform(-10, 10, n),
                "obstacles[0].coeffs_x[1]": rng.uniform(-3, 3, n),
                "obstacles[0].coeffs_y[1]": rng.uniform(-3, 3, n),
                "obstacles[1].coeffs_x[0]": rng.uniform(0, 30, n),
                "obstacles[1].coeffs_y[0]": rng.uniform(-10, 10, n),
            }
            cases.append(
                (
                    f"{kind} p{period} {ek} many",
                    {
                        "evader": ev,
                        "wind_y": 0.7,
                        "pursuers": [
                            {"kind": "lead_point", "x": 10.0, "y": 5.0},
                            {"kind": "pure_pursuit", "x": 10.0, "y": 10.0},
                        ],
                        "obstacles": [
                            {"coeffs_x": [20.0, -2.0], "coeffs_y": [0.0, 0.0]},
                            {"coeffs_x": [10.0, 0.0, 0.0], "coeffs_y": [3.0, 0.5, 0.01]},
                        ],
                    },
                    over,
                )
            )
            n = 300
            over = {
                "obstacles[0].coeffs_x[0]": rng.uniform(-20, 25, n),
                "obstacles[0].coeffs_y[0]": rng.uniform(-20, 20, n),
                "obstacles[0].coeffs_x[1]": rng.uniform(-3, 3, n),
                "obstacles[0].coeffs_y[1]": rng.uniform(-3, 3, n),
            }
            cases.append(
                (
                    f"{kind} p{period} {ek} obstacle",
                    {
                        "t_max": 15.0,
                        "evader": {**ev, "goal_x": 40.0},
                        "pursuers": [],
                        "obstacles": [{"coeffs_x": [20.0, -2.0], "coeffs_y": [0.0, 0.0]}],
                    },
                    over,
                )
            )
res = {}
total = 0
for name, data, over in cases:
    out = simulate(build_setup(Scenario.from_dict(data), over), engine="numba")
    total += len(out.steps)
    for f in dataclasses.fields(out):
        v = getattr(out, f.name)
        if dataclasses.is_dataclass(v):
            for g in dataclasses.fields(v):
                res[f"{name}|{f.name}.{g.name}"] = np.asarray(getattr(v, g.name))
        elif isinstance(v, (list, tuple)):
            for k, item in enumerate(v):
                for g in dataclasses.fields(item):
                    res[f"{name}|{f.name}[{k}].{g.name}"] = np.asarray(getattr(item, g.name))
        elif v is not None and not isinstance(v, str):
            res[f"{name}|{f.name}"] = np.asarray(v)
np.savez(sys.argv[2], **res)
print(len(cases), "cases", total, "episodes", len(res), "arrays")
