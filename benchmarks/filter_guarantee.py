"""Where the barrier filters keep their set: admissible starts that break it, by family.

Run: ``.venv/bin/python benchmarks/filter_guarantee.py [--n 300] [--engine numpy]``

An evader that flies straight for its goal (no avoidance of its own) behind the
``hocbf_distance`` or ``collision_cone`` filter (radius R = 2 m) meets one scripted
constant-velocity obstacle. The collision radius is 1e-3 m, far below R, so that an
episode does not end when it enters the protected disc: it goes on, and its smallest
separation says how far inside it went. A start is admissible when the barrier holds
at t = 0 (HOCBF: ``h(0) >= 0`` and ``psi1(0) >= 0``; cone: ``h(0) >= 0``). An
admissible start *breaks* the barrier when its smallest separation falls below
``R - (v_e + v_o) dt`` (one Euler step of relative motion). Families:

- ``random``: obstacle start uniform in x [3, 25], y [-8, 8] m, speed [0, 5] m/s in a
  uniform direction; evader heading [-0.5, 0.5] rad, goal y [-10, 10] m;
- ``head-on``: the obstacle on the evader's path, flying straight at it (0.5-5 m/s);
- ``tail chase``: ahead on the path, flying the same way, slower (0.5-3.5 m/s);
- ``faster from behind``: behind on the path, flying the same way, faster (4.5-8 m/s);
- ``crossing``: 90 degrees, timed to meet the evader (1-5 m/s).

Printed per filter, turn bound (the default w dt = 0.5, and 0.5 rad/s) and
``tie_break``: admissible starts, starts that break the barrier, and how many of those
had no infeasible step (the guarantee: none). Not part of the test suite.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import time
from typing import Any

import numpy as np

import aacas
from aacas.components.filters.barriers import cone_value, hocbf_value
from aacas.scenario.build import build_setup

R = 2.0
V = 4.0
FAMILIES = ("random", "head-on", "tail chase", "faster from behind", "crossing")


class GoHome(aacas.Evader):
    """Steers straight for its goal and avoids nothing (the filter's nominal command)."""

    kind = "go_home_benchmark"
    steers = "heading"

    def command(self, view: Any, params: Any, memory: Any) -> tuple[np.ndarray, Any]:
        """The heading of the goal."""
        return np.arctan2(view.goal.dy, view.goal.dx), memory


def starts(family: str, n: int, seed: int = 0) -> dict[str, np.ndarray]:
    """Per-episode values of one family (obstacle path, evader heading and goal)."""
    rng = np.random.default_rng(seed)
    zero = np.zeros(n)
    if family == "random":
        speed, angle = rng.uniform(0.0, 5.0, n), rng.uniform(-math.pi, math.pi, n)
        x0, y0 = rng.uniform(3.0, 25.0, n), rng.uniform(-8.0, 8.0, n)
        vx, vy = speed * np.cos(angle), speed * np.sin(angle)
        heading, goal_y = rng.uniform(-0.5, 0.5, n), rng.uniform(-10.0, 10.0, n)
    else:
        heading, goal_y, y0, vy = zero, zero, zero, zero
        if family == "head-on":
            x0, vx = rng.uniform(6.0, 25.0, n), -rng.uniform(0.5, 5.0, n)
        elif family == "tail chase":
            x0, vx = rng.uniform(4.0, 15.0, n), rng.uniform(0.5, 3.5, n)
        elif family == "faster from behind":
            x0, vx = -rng.uniform(4.0, 15.0, n), rng.uniform(4.5, 8.0, n)
        elif family == "crossing":
            xc, s = rng.uniform(6.0, 18.0, n), rng.uniform(1.0, 5.0, n)
            x0, vx = xc, zero
            y0, vy = -s * xc / V, s
        else:
            raise ValueError(family)
    return {
        "obstacles[0].coeffs_x[0]": x0,
        "obstacles[0].coeffs_y[0]": y0,
        "obstacles[0].coeffs_x[1]": vx,
        "obstacles[0].coeffs_y[1]": vy,
        "evader.heading": heading,
        "evader.goal_y": goal_y,
    }


def admissible(kind: str, over: dict[str, np.ndarray]) -> np.ndarray:
    """Starts where the barrier holds at t = 0."""
    th = over["evader.heading"]
    dx, dy = -over["obstacles[0].coeffs_x[0]"], -over["obstacles[0].coeffs_y[0]"]
    dvx = V * np.cos(th) - over["obstacles[0].coeffs_x[1]"]
    dvy = V * np.sin(th) - over["obstacles[0].coeffs_y[1]"]
    if kind == "hocbf_distance":
        h, psi1 = hocbf_value(dx, dy, dvx, dvy, R, 2.0)
        return np.asarray((h >= 0) & (psi1 >= 0))
    return np.asarray(cone_value(dx, dy, dvx, dvy, R) >= 0)


def scenario(kind: str, u_max: float | None, tie_break: str | None) -> aacas.Scenario:
    """The evader behind the filter and one scripted obstacle; collision radius 1e-3 m."""
    flt: dict[str, Any] = {"kind": kind, "radius": R}
    if tie_break is not None:
        flt["tie_break"] = tie_break
    return aacas.Scenario.from_dict(
        {
            "t_max": 8.0,
            "collision_radius": 1e-3,
            "evader": {"kind": "straight", "u_max": u_max, "goal_x": 30.0, "filter": flt},
            "pursuers": [],
            "obstacles": [{"coeffs_x": [12.0, -2.0], "coeffs_y": [0.0, 0.0]}],
        }
    )


def run(
    kind: str, family: str, u_max: float | None, tie_break: str | None, n: int, engine: str
) -> tuple[int, int, int]:
    """(admissible starts, starts that break the barrier, of those without infeasible steps)."""
    over = starts(family, n)
    ok = admissible(kind, over)
    over = {k: v[ok] for k, v in over.items()}
    if not ok.any():
        return 0, 0, 0
    setup = build_setup(scenario(kind, u_max, tie_break), over)
    setup = dataclasses.replace(setup, evader=dataclasses.replace(setup.evader, component=GoHome()))
    out = aacas.simulate(setup, engine=engine)
    speed = np.hypot(over["obstacles[0].coeffs_x[1]"], over["obstacles[0].coeffs_y[1]"])
    broke = out.min_separation < R - (V + speed) * setup.dt
    clean = np.asarray(out.filter_infeasible_steps) == 0
    return int(ok.sum()), int(broke.sum()), int((broke & clean).sum())


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--n", type=int, default=300, help="starts drawn per family")
    p.add_argument("--engine", default="numpy")
    args = p.parse_args()
    t0 = time.perf_counter()
    print("| filter | turn bound | tie_break | " + " | ".join(FAMILIES) + " |")
    print("|---|---|---|" + "---|" * len(FAMILIES))
    for kind in ("hocbf_distance", "collision_cone"):
        for u_max, label in ((None, "w dt = 0.5"), (0.5, "0.5 rad/s")):
            for tie in ("none", "left"):
                cells = []
                for family in FAMILIES:
                    adm, broke, clean = run(kind, family, u_max, tie, args.n, args.engine)
                    cells.append(f"{broke} of {adm} ({clean})")
                print(f"| {kind} | {label} | {tie} | " + " | ".join(cells) + " |")
    print(f"\n{args.n} starts drawn per family; {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
