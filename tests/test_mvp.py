"""The MVP evader (``evader.kind = "mvp"``): BlueSky's Modified Voltage Potential resolution.

Checked against things known without its code: BlueSky's own ``MVP`` function where
``bluesky-simulator`` can be imported (in this interpreter, or in the one that
``AACAS_BLUESKY_PYTHON`` names); a plain-``math`` re-implementation written from the
definition, push for push on random geometries and heading for heading on random
views; the closed forms of a head-on encounter and a 90-degree crossing; the
separation it keeps against a straight-flying intruder on a collision course; and the
two engines, which must agree.
"""

from __future__ import annotations

import importlib.util
import math
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import aacas
from aacas.components.agents.mvp import TCPA_MIN, W2_MIN, Mvp, mvp_heading, mvp_pushes
from aacas.components.base import EvaderView, Goal, Obstacles
from aacas.core.kinematics import Unicycle

NAMES = ("r_pz", "lookahead", "resofach", "dcpa_min", "erratum", "los")


# ---- the scalar oracle -------------------------------------------------------------------
def push_oracle(
    ex: float, ey: float, wx: float, wy: float, p: dict[str, float]
) -> tuple[float, float, bool]:
    """One obstacle's push (m/s) and conflict flag, from the definition (BlueSky's MVP).

    ``r = (ex, ey) = p_own - p_intruder``, ``w = (wx, wy) = v_own - v_intruder``.
    """
    r_pz = p["r_pz"]
    w2 = wx * wx + wy * wy
    if w2 < W2_MIN:
        w2 = W2_MIN
    tcpa = -(ex * wx + ey * wy) / w2
    mx, my = ex + wx * tcpa, ey + wy * tcpa
    dcpa = math.hypot(mx, my)
    dist = math.hypot(ex, ey)
    if not dcpa < r_pz:
        return 0.0, 0.0, False
    if p["los"]:
        h = math.sqrt(r_pz * r_pz - dcpa * dcpa) / math.sqrt(w2)
        if not (tcpa - h < p["lookahead"] and tcpa + h > 0.0):
            return 0.0, 0.0, False
    elif not 0.0 < tcpa < p["lookahead"]:
        return 0.0, 0.0, False
    rz = r_pz * p["resofach"]
    if dcpa <= p["dcpa_min"]:  # head-on: across the line of sight, as BlueSky
        d = p["dcpa_min"]
        ux, uy = (ey / dist, -ex / dist) if dist > 0.0 else (0.0, 0.0)
    else:
        d = dcpa
        ux, uy = mx / dcpa, my / dcpa
    if p["erratum"] and rz < dist and d < dist:
        size = rz / math.cos(math.asin(rz / dist) - math.asin(d / dist)) - d
    else:
        size = rz - dcpa
    t = max(abs(tcpa), TCPA_MIN)
    return size / t * ux, size / t * uy, True


def heading_oracle(
    x: float,
    y: float,
    h: float,
    v: float,
    gx: float,
    gy: float,
    obstacles: list[tuple[float, float, float, float]],
    p: dict[str, float],
) -> float:
    """The MVP evader's desired heading (rad), one episode; obstacles ``(x, y, vx, vy)``."""
    vx, vy = v * math.cos(h), v * math.sin(h)
    sx = sy = 0.0
    conflict = False
    for ox, oy, ovx, ovy in obstacles:
        px, py, c = push_oracle(x - ox, y - oy, vx - ovx, vy - ovy, p)
        sx, sy, conflict = sx + px, sy + py, conflict or c
    if not conflict:
        return math.atan2(gy - y, gx - x)
    nx, ny = vx + sx, vy + sy
    if nx == 0.0 and ny == 0.0:
        return h
    return math.atan2(ny, nx)


def _random_params(rng: np.random.Generator, n: int) -> dict[str, np.ndarray]:
    return {
        "r_pz": rng.uniform(1.0, 8.0, n),
        "lookahead": rng.uniform(0.5, 10.0, n),
        "resofach": rng.uniform(0.8, 1.5, n),
        "dcpa_min": np.where(rng.random(n) < 0.2, 0.0, rng.uniform(0.0, 1.0, n)),
        "erratum": (rng.random(n) < 0.7).astype(float),
        "los": (rng.random(n) < 0.3).astype(float),
    }


def _geometries(n: int, seed: int = 1) -> dict[str, np.ndarray]:
    """Random ``r``, ``w`` and parameters; a tenth exactly head-on (``dcpa = 0``)."""
    rng = np.random.default_rng(seed)
    g = {
        "ex": rng.uniform(-30.0, 30.0, n),
        "ey": rng.uniform(-30.0, 30.0, n),
        "wx": rng.uniform(-10.0, 10.0, n),
        "wy": rng.uniform(-10.0, 10.0, n),
    }
    # Exactly head-on: integer r, w = -r / 2, so tcpa = 2 and m = 0 without rounding.
    head = rng.random(n) < 0.1
    ix = rng.integers(-12, 13, n).astype(float)
    iy = rng.integers(-12, 13, n).astype(float)
    g["ex"] = np.where(head, ix, g["ex"])
    g["ey"] = np.where(head, iy, g["ey"])
    g["wx"] = np.where(head, -0.5 * ix, g["wx"])
    g["wy"] = np.where(head, -0.5 * iy, g["wy"])
    return {**g, **_random_params(rng, n)}


def test_the_pushes_are_the_scalar_oracles_on_20000_random_geometries() -> None:
    g = _geometries(20_000)
    p = {k: g[k] for k in NAMES}
    distance = np.sqrt(g["ex"] ** 2 + g["ey"] ** 2)
    px, py, conflict = mvp_pushes(g["ex"], g["ey"], g["wx"], g["wy"], distance, p)
    want = np.array(
        [
            push_oracle(g["ex"][j], g["ey"][j], g["wx"][j], g["wy"][j], {k: g[k][j] for k in NAMES})
            for j in range(len(px))
        ]
    )
    np.testing.assert_array_equal(conflict, want[:, 2].astype(bool))
    # enough of every kind of case: conflicts, head-on ones, intrusions (los, tcpa <= 0)
    rz = p["r_pz"] * p["resofach"]
    w2 = np.maximum(g["wx"] ** 2 + g["wy"] ** 2, W2_MIN)
    tcpa = -(g["ex"] * g["wx"] + g["ey"] * g["wy"]) / w2
    dcpa = np.hypot(g["ex"] + g["wx"] * tcpa, g["ey"] + g["wy"] * tcpa)
    assert conflict.sum() > 2500
    assert (conflict & (dcpa == 0.0)).sum() > 200
    assert (conflict & (dcpa > 0.0) & (dcpa <= p["dcpa_min"])).sum() > 20
    assert (conflict & (tcpa <= 0.0)).sum() > 50
    assert (conflict & (p["erratum"] != 0) & (rz < distance)).sum() > 1000
    scale = rz / np.maximum(np.abs(tcpa), TCPA_MIN)
    for got, exp in ((px, want[:, 0]), (py, want[:, 1])):
        assert np.all(np.abs(got - exp) <= 1e-9 * np.abs(exp) + 1e-12 * scale)


def test_the_heading_is_the_scalar_oracles_on_random_views() -> None:
    rng = np.random.default_rng(2)
    b, k = 3000, 3
    x, y = rng.uniform(-5, 5, b), rng.uniform(-5, 5, b)
    h = rng.uniform(-math.pi, math.pi, b)
    v = rng.uniform(1.0, 6.0, b)
    gx, gy = rng.uniform(-30, 30, b), rng.uniform(-30, 30, b)
    ox, oy = x[:, None] + rng.uniform(-15, 15, (b, k)), y[:, None] + rng.uniform(-15, 15, (b, k))
    ovx, ovy = rng.uniform(-6, 6, (b, k)), rng.uniform(-6, 6, (b, k))
    params = _random_params(rng, b)
    ex, ey = x[:, None] - ox, y[:, None] - oy
    view = EvaderView(
        agent=Unicycle.at(x, y, h, v),
        goal=Goal(gx - x, gy - y, np.hypot(gx - x, gy - y)),
        obstacles=Obstacles(ex, ey, ex * ex + ey * ey, np.sqrt(ex * ex + ey * ey), ovx, ovy, v),
        t=np.zeros(b),
        rng=None,  # type: ignore[arg-type]  # the rule draws nothing
    )
    got = mvp_heading(view, params)
    want = np.array(
        [
            heading_oracle(
                x[j],
                y[j],
                h[j],
                v[j],
                gx[j],
                gy[j],
                [(ox[j, q], oy[j, q], ovx[j, q], ovy[j, q]) for q in range(k)],
                {n: params[n][j] for n in NAMES},
            )
            for j in range(b)
        ]
    )
    # a few episodes of each kind: no conflict (the goal), one, several
    conflicts = np.stack(
        [
            mvp_pushes(
                ex[:, q],
                ey[:, q],
                v * np.cos(h) - ovx[:, q],
                v * np.sin(h) - ovy[:, q],
                np.hypot(ex[:, q], ey[:, q]),
                params,
            )[2]
            for q in range(k)
        ]
    ).sum(axis=0)
    assert (conflicts == 0).sum() > 100 and (conflicts == 1).sum() > 100
    assert (conflicts >= 2).sum() > 50
    diff = np.abs(np.angle(np.exp(1j * (got - want))))
    assert diff.max() < 1e-9


# ---- closed forms ------------------------------------------------------------------------
P1 = {"r_pz": 5.0, "lookahead": 5.0, "resofach": 1.05, "dcpa_min": 0.01, "erratum": 1.0, "los": 0.0}


def _one(ex: float, ey: float, wx: float, wy: float, **over: float) -> tuple[float, float, bool]:
    p = {k: np.array(val) for k, val in {**P1, **over}.items()}
    px, py, c = mvp_pushes(
        np.array(ex), np.array(ey), np.array(wx), np.array(wy), np.array(math.hypot(ex, ey)), p
    )
    return float(px), float(py), bool(c)


def test_head_on_pushes_the_evader_left_by_the_closed_form() -> None:
    # Evader at 0 flying +x at 4 m/s, intruder at (D, 0) flying -x at 4 m/s: r = (-D, 0),
    # w = (8, 0), tcpa = D / 8, dcpa = 0 (head-on): the push is across the line of sight,
    # (r_y, -r_x) / |r| = (0, 1), the evader turns left.
    for d in (12.0, 20.0, 39.0):
        t = d / 8.0
        rz = 5.0 * 1.05
        size = rz / math.cos(math.asin(rz / d) - math.asin(0.01 / d)) - 0.01
        px, py, c = _one(-d, 0.0, 8.0, 0.0)
        assert c
        assert px == 0.0
        assert py == pytest.approx(size / t, rel=1e-12)
        # without the erratum: (R - dcpa) / tcpa, the velocity change that puts the CPA at R
        assert _one(-d, 0.0, 8.0, 0.0, erratum=0.0)[1] == pytest.approx(rz / t, rel=1e-12)
    # beyond the look-ahead (D = 40: tcpa = 5 s) no conflict, and no push
    assert _one(-40.0, 0.0, 8.0, 0.0) == (0.0, 0.0, False)
    # the desired heading: atan2 of (4, 0) + push
    view_heading = math.atan2(_one(-20.0, 0.0, 8.0, 0.0)[1], 4.0)
    assert 0.0 < view_heading < math.pi / 2


def test_a_90_degree_crossing_pushes_along_the_miss_vector_by_the_closed_form() -> None:
    # Evader at 0 flying +x, intruder at (a + c, -a) flying +y, both 4 m/s: it crosses
    # the evader's path c m ahead of it. r = (-a - c, a), w = (4, -4),
    # tcpa = (2a + c) / 8, m = (-c/2, -c/2): the evader is pushed back and right.
    a, c = 10.0, 2.0
    t = (2 * a + c) / 8.0
    dcpa = c / math.sqrt(2.0)
    dist = math.hypot(a + c, a)
    rz = 5.25
    size = rz / math.cos(math.asin(rz / dist) - math.asin(dcpa / dist)) - dcpa
    px, py, conflict = _one(-a - c, a, 4.0, -4.0)
    assert conflict
    assert px == pytest.approx(-size / t / math.sqrt(2.0), rel=1e-12)
    assert py == pytest.approx(-size / t / math.sqrt(2.0), rel=1e-12)
    px, py, _ = _one(-a - c, a, 4.0, -4.0, erratum=0.0)
    assert px == pytest.approx(-(rz - dcpa) / t / math.sqrt(2.0), rel=1e-12)
    # the intruder passing 8 m ahead misses the 5 m zone: no conflict
    assert _one(-a - 8.0, a, 4.0, -4.0)[2] is False


def test_an_intrusion_in_progress_counts_only_with_los_detection() -> None:
    # 3 m abeam (inside r_pz = 5 m) and closing at 1 m/s: tcpa = 3 s, both tests count it.
    # Inside the zone and moving apart (tcpa < 0): only 'los', which pushes on away.
    assert _one(0.0, 3.0, 0.0, -1.0)[2] and _one(0.0, 3.0, 0.0, -1.0, los=1.0)[2]
    assert not _one(0.0, 3.0, 0.0, 0.5)[2]
    px, py, c = _one(0.0, 3.0, 1.0, 0.5, los=1.0)
    assert c and py > 0.0  # pushed on away from it


# ---- BlueSky itself ----------------------------------------------------------------------
_BLUESKY = r"""
import sys
from types import SimpleNamespace as NS
import numpy as np
from bluesky.traffic.asas.mvp import MVP

g = np.load(sys.argv[1])
out = np.empty((len(g["ex"]), 2))
self = NS(resofach=float(g["resofach"]), resofacv=1.0)
for j in range(len(out)):
    rpz = float(g["r_pz"])
    conf = NS(rpz=np.array([rpz, rpz]), hpz=np.ones(2), dtlookahead=np.full(2, 300.0))
    own = NS(alt=np.zeros(1), gseast=g["vex"][j : j + 1], gsnorth=g["vey"][j : j + 1],
             vs=np.zeros(1))
    oth = NS(alt=np.zeros(1), gseast=g["vox"][j : j + 1], gsnorth=g["voy"][j : j + 1],
             vs=np.zeros(1))
    # qdr: the compass bearing (deg) of the intruder from the ownship, x east, y north
    qdr = np.degrees(np.arctan2(-g["ex"][j], -g["ey"][j]))
    with np.errstate(all="ignore"):
        dv, _ = MVP.MVP(self, own, oth, conf, qdr, g["dist"][j], g["tcpa"][j], 1.0, 0, 0)
    out[j] = -dv[:2]  # the ownship flies v - dv_mvp
np.save(sys.argv[2], out)
"""


def _bluesky_python() -> str | None:
    if importlib.util.find_spec("bluesky") is not None:
        return sys.executable
    return os.environ.get("AACAS_BLUESKY_PYTHON") or None


@pytest.mark.skipif(
    _bluesky_python() is None,
    reason="bluesky-simulator is not importable: `pip install bluesky-simulator` (its base "
    "dependencies, no GUI extra), or set AACAS_BLUESKY_PYTHON to a python that has it",
)
def test_the_pushes_are_bluesky_mvps(tmp_path: Path) -> None:
    # BlueSky's scale: r_pz = 5 NM, its fixed 10 m head-on threshold, the erratum on;
    # conflicts only (BlueSky calls MVP for those), a tenth of them exactly head-on.
    n = 2000
    rng = np.random.default_rng(3)
    rpz, fac = 9260.0, 1.05
    vex, vey = rng.uniform(-250, 250, n), rng.uniform(-250, 250, n)
    dist = rng.uniform(0.3, 4.0, n) * rpz
    bearing = rng.uniform(-math.pi, math.pi, n)
    ex, ey = dist * np.cos(bearing), dist * np.sin(bearing)
    # the relative motion w = (m0 - r) / tc: a miss m0 across the line of sight, 0 for a tenth
    tc = rng.uniform(30.0, 280.0, n)
    miss = rng.uniform(-1.0, 1.0, n) * rpz * np.where(rng.random(n) < 0.1, 0.0, 1.0)
    wx = (-miss * np.sin(bearing) - ex) / tc
    wy = (miss * np.cos(bearing) - ey) / tc
    vox, voy = vex - wx, vey - wy
    p = {"r_pz": rpz, "lookahead": 300.0, "resofach": fac, "dcpa_min": 10.0, "erratum": 1.0}
    p["los"] = 1.0
    px, py, conflict = mvp_pushes(ex, ey, wx, wy, np.hypot(ex, ey), p)
    keep = conflict
    assert keep.sum() > 1000
    w2 = np.maximum(wx * wx + wy * wy, W2_MIN)
    tcpa = -(ex * wx + ey * wy) / w2
    data = {
        "ex": ex[keep], "ey": ey[keep], "vex": vex[keep], "vey": vey[keep], "vox": vox[keep],
        "voy": voy[keep], "dist": np.hypot(ex, ey)[keep], "tcpa": tcpa[keep],
        "r_pz": np.array(rpz), "resofach": np.array(fac),
    }  # fmt: skip
    np.savez(tmp_path / "g.npz", **data)
    subprocess.run(
        [_bluesky_python(), "-c", _BLUESKY, str(tmp_path / "g.npz"), str(tmp_path / "out.npy")],
        check=True,
        capture_output=True,
        cwd=tmp_path,
        timeout=120,
    )
    want = np.load(tmp_path / "out.npy")
    head = np.hypot(ex + wx * tcpa, ey + wy * tcpa)[keep] <= 10.0
    assert head.sum() > 50
    scale = rpz * fac / np.abs(tcpa[keep])
    for got, exp in ((px[keep], want[:, 0]), (py[keep], want[:, 1])):
        assert np.all(np.abs(got - exp) <= 1e-8 * scale)


# ---- in the game -------------------------------------------------------------------------
def _crossing(theta_deg: np.ndarray, u_max: np.ndarray, dt: float, **evader: Any) -> Any:
    """One straight-flying intruder crossing the evader's path at ``theta`` to it.

    Evader at 0 flying +x at 4 m/s toward (40, 0); the intruder, also 4 m/s, would hit it
    at (20, 0) at t = 5 s. The collision radius is small so that no episode ends early.
    """
    th = np.radians(theta_deg)
    vx, vy = 4.0 * np.cos(th), 4.0 * np.sin(th)
    sc = aacas.Scenario.from_dict(
        {
            "evader": {"kind": "mvp", "goal_x": 40.0, "goal_y": 0.0, **evader},
            "pursuers": [{"enabled": False}],
            "obstacles": [{"coeffs_x": [0.0, 0.0], "coeffs_y": [0.0, 0.0]}],
            "t_max": 12.0,
            "dt": dt,
            "collision_radius": 0.5,
        }
    )
    return aacas.build_setup(
        sc,
        {
            "obstacles[0].coeffs_x[0]": 20.0 - 5.0 * vx,
            "obstacles[0].coeffs_x[1]": vx,
            "obstacles[0].coeffs_y[0]": -5.0 * vy,
            "obstacles[0].coeffs_y[1]": vy,
            "evader.u_max": u_max,
        },
    )


@pytest.mark.parametrize("dt", [0.01, 0.05])
def test_it_keeps_the_protected_radius_from_a_straight_intruder_on_a_collision_course(
    dt: float,
) -> None:
    # From every crossing angle of 90 to 180 degrees, with a turn bound of 8 or only
    # 0.25 rad/s, the evader keeps r_pz = 5 m less a slack below (|w|_max dt)^2 / 4 =
    # 16 dt^2 m (measured: 0.0006 m at dt = 0.01 s, 0.041 m at 0.05 s).
    theta = np.tile(np.arange(90.0, 181.0, 5.0), 2)
    u_max = np.repeat([8.0, 0.25], len(theta) // 2)
    res = aacas.simulate(_crossing(theta, u_max, dt), engine="numpy")
    assert np.all(res.min_separation >= 5.0 - 16.0 * dt * dt)
    # (with u_max = 8 it reaches its goal; at 0.25 rad/s, a 16 m turn radius, it may
    # circle it until the time-out)
    assert np.all(res.outcome[u_max == 8.0] == int(aacas.core.schema.Outcome.GOAL))
    # ... and it did avoid: flying on, it would have passed through the intruder,
    assert np.all(res.min_separation > 4.9)
    # while from a shallow crossing (60 degrees: the push is mostly backward, and a
    # constant-speed evader can only turn) it does not keep it.
    shallow = aacas.simulate(_crossing(np.array([60.0]), np.array([8.0]), dt), engine="numpy")
    assert shallow.min_separation[0] < 4.0


def test_without_a_conflict_in_view_it_flies_into_the_intruder() -> None:
    # the same starts with a look-ahead too short to see the conflict in time
    theta = np.arange(90.0, 181.0, 30.0)
    res = aacas.simulate(
        _crossing(theta, np.full(len(theta), 8.0), 0.01, lookahead=0.05), engine="numpy"
    )
    assert np.all(res.min_separation < 2.0)


# ---- both engines ------------------------------------------------------------------------
def _three() -> aacas.Scenario:
    """The paper's game with two scripted obstacles more (one compiled game for the checks)."""
    return aacas.Scenario.from_dict(
        {
            "evader": {"kind": "mvp"},
            "obstacles": [
                {"coeffs_x": [15.0, -2.0], "coeffs_y": [6.0, -1.0]},
                {"coeffs_x": [8.0, 0.0], "coeffs_y": [-9.0, 2.5]},
            ],
            "t_max": 8.0,
        },
        base=aacas.preset("paper-v1"),
    )


def test_check_component_on_both_engines() -> None:
    report = aacas.check_component(Mvp, _three())
    assert report.engines == ["numpy", "numba"] and not report.problems


def test_both_engines_agree_with_three_obstacles_and_mixed_parameters() -> None:
    sc = _three()
    n = 400
    rng = np.random.default_rng(4)
    setup = aacas.build_setup(
        sc,
        {
            "pursuer.x": rng.uniform(0, 20, n),
            "pursuer.y": rng.uniform(-10, 10, n),
            "evader.r_pz": rng.uniform(3.0, 7.0, n),
            "evader.lookahead": rng.uniform(1.0, 6.0, n),
            "evader.erratum": rng.random(n) < 0.5,
            "evader.detection": np.where(rng.random(n) < 0.5, "cpa", "los").astype(object),
            "evader.dcpa_min": rng.uniform(0.0, 0.5, n),
        },
    )
    a = aacas.simulate(setup, engine="numpy")
    b = aacas.simulate(setup, engine="numba")
    same = (a.outcome == b.outcome) & (a.steps == b.steps)
    assert same.mean() >= 0.98
    assert len(np.unique(a.outcome)) >= 2
    np.testing.assert_allclose(a.min_separation[same], b.min_separation[same], atol=1e-6)


def test_it_is_a_registered_kind_of_a_config() -> None:
    sc = aacas.Scenario.from_dict({"evader": {"kind": "mvp", "r_pz": 6.0}})
    assert type(sc.evader).__name__ == "MvpConfig" and sc.evader.r_pz == 6.0
    assert aacas.engines.choose("auto", aacas.build_setup(sc)).engine == "numba"
    with pytest.raises(aacas.ConfigError, match="lookahead"):
        aacas.Scenario.from_dict({"evader": {"kind": "mvp", "lookahead": 0.0}})
