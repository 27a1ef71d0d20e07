"""Plain scalar reference implementation of the AACAS evader-pursuer game.

This module is a test oracle: a direct, per-episode, pure-Python transliteration
of the game described in ``REFERENCE.md`` (the facts of the original code behind
"Safety Analysis for AACAS"). It uses only the :mod:`math` module and is written
to be obviously correct, not fast. It must not depend on the rest of the package.

Units throughout: positions and distances in metres (m), times in seconds (s),
speeds in m/s, headings and angles in radians (rad), turn rates in rad/s, heading
gains in 1/s.

The game, one step of length ``dt``:

1. The evader observes every obstacle at the step's start (the pursuer's current
   state, and each scripted obstacle at ``p(t)``), computes its desired velocity
   with the AACAS vector field, turns that into a heading command
   ``u = gain * wrap(th_des - th)`` (optionally clipped) and takes one explicit
   Euler step.
2. The pursuer observes the evader's *new* state, aims at a lead point in front
   of it and takes one Euler step with the same heading controller.
3. ``t += dt`` (a running floating-point sum).
4. End conditions, in order: collision (any obstacle strictly closer than the
   collision radius, at the step's end, optionally also swept through the step),
   then goal (strictly inside the goal radius), then time-out (``t > t_max``,
   which counts as a successful avoidance).

Example:
    >>> result = run_episode(RefScenario(pursuer_x=10.0, pursuer_y=8.0))
    >>> result.outcome in ("collision", "goal", "timeout")
    True
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

__all__ = ["RefResult", "RefScenario", "run_episode"]

_RADIUS_LAWS = ("constant", "v1", "v2", "eqn7", "eqn8")
_CONVERGENCE_LAWS = ("constant", "v1", "v2", "eqn9")

Vec = tuple[float, float]
"""A 2-D vector ``(x, y)``."""

Coefficients = tuple[tuple[float, float], ...]
"""Polynomial path coefficients ``((c0x, c0y), (c1x, c1y), ...)``."""


@dataclass(frozen=True)
class RefScenario:
    """One episode of the game, every setting explicit.

    The defaults are the paper's position test (V1, variant "original") with the
    pursuer at (10, 0).

    Attributes:
        evader_x: Evader initial x position (m).
        evader_y: Evader initial y position (m).
        evader_heading: Evader initial heading (rad).
        evader_speed: Evader constant speed, also its ``vmax`` (m/s).
        goal_x: Goal x position (m).
        goal_y: Goal y position (m).
        evader_u_max: Evader turn-rate clip (rad/s); ``None`` means unbounded.
        evader_gain: Evader heading-controller gain (1/s).
        radius_law: Safety-radius law: ``"constant"`` (``r_min``), ``"v1"``
            (``max(r_min, va + vo)``), ``"v2"``
            (``max(r_min, (va + vo) * (1 + 1 / u_max**2))``), ``"eqn7"``
            (``va + vo``) or ``"eqn8"`` (``(va + vo) / u_max**2``), with
            ``u_max = evader_u_max``.
        convergence_law: Convergence-gain law: ``"constant"`` (``k_conv``),
            ``"v1"`` (``0.0001 + 2 exp(-d)``), ``"v2"`` (``0.01 + 2 exp(-d)``)
            or ``"eqn9"`` (``0.001 + 2 exp(-d)``), with ``d`` in m.
        r_min: Minimum / constant safety radius (m).
        k_conv: Constant convergence gain (1/m^2, as it multiplies m^2 terms
            of a direction-only field).
        velocity_avoid_mod: Factor on the obstacle's lateral velocity in the
            orbit-direction prediction (dimensionless).
        ignore_behind: An obstacle whose goal-frame forward coordinate is not
            greater than this is ignored (m).
        orbit_change_wait: Time an obstacle must have been not close before a
            new orbit direction is decided (s).
        refresh_last_close: ``True``: the last-close time is refreshed on every
            close step (the original code); ``False``: only when a decision is
            made.
        has_pursuer: Whether the lead-point pursuer takes part.
        pursuer_x: Pursuer initial x position (m).
        pursuer_y: Pursuer initial y position (m).
        pursuer_heading: Pursuer initial heading (rad); ``None`` points it at
            the initial aim point.
        pursuer_speed: Pursuer constant speed (m/s).
        lead: Lead factor: the aim point is ``lead * distance`` ahead of the
            evader (dimensionless).
        pursuer_u_max: Pursuer turn-rate clip (rad/s); ``None`` = unbounded.
        pursuer_gain: Pursuer heading-controller gain (1/s).
        obstacles: Scripted "ignorant" obstacles, each a tuple of polynomial
            coefficients ``((c0x, c0y), (c1x, c1y), (c2x, c2y))`` with
            ``p(t) = sum c_i t**i`` (m, with t in s); the velocity is
            ``dp/dt`` (m/s).
        dt: Time step (s).
        t_max: The episode times out once ``t > t_max`` (s).
        collision_radius: Collision if a distance is strictly below this (m).
        goal_radius: Goal reached if the distance is strictly below this (m).
        swept_collision: Also collide if the closest approach within a step
            (relative motion linear between the step's start and end
            positions) is below ``collision_radius``.
    """

    evader_x: float = 0.0
    evader_y: float = 0.0
    evader_heading: float = 0.0
    evader_speed: float = 4.0
    goal_x: float = 20.0
    goal_y: float = 0.0
    evader_u_max: float | None = None
    evader_gain: float = 2.0
    radius_law: str = "constant"
    convergence_law: str = "constant"
    r_min: float = 5.0
    k_conv: float = 0.01
    velocity_avoid_mod: float = 1.75
    ignore_behind: float = -1.5
    orbit_change_wait: float = 0.1
    refresh_last_close: bool = True
    has_pursuer: bool = True
    pursuer_x: float = 10.0
    pursuer_y: float = 0.0
    pursuer_heading: float | None = None
    pursuer_speed: float = 4.0
    lead: float = 0.5
    pursuer_u_max: float | None = None
    pursuer_gain: float = 2.0
    obstacles: tuple[tuple[tuple[float, float], ...], ...] = ()
    dt: float = 0.01
    t_max: float = 15.0
    collision_radius: float = 2.0
    goal_radius: float = 1.0
    swept_collision: bool = False

    @classmethod
    def from_config(cls, scenario: Any) -> RefScenario:
        """The episode an ``aacas.Scenario`` describes (read by attribute, no import).

        Only the paper's components are modelled: an AACAS evader and at most one
        lead-point pursuer (the first), without wind.
        """
        ev = scenario.evader
        pursuers = [p for p in scenario.pursuers if p.enabled]
        pu = pursuers[0] if pursuers else scenario.pursuers[0] if scenario.pursuers else None
        radius, convergence = _variant_laws(ev.variant, ev.rules, ev.radius_law, ev.convergence_law)
        return cls(
            evader_x=ev.x,
            evader_y=ev.y,
            evader_heading=ev.heading,
            evader_speed=ev.speed,
            goal_x=ev.goal_x,
            goal_y=ev.goal_y,
            evader_u_max=ev.u_max,
            evader_gain=ev.gain,
            radius_law=radius,
            convergence_law=convergence,
            r_min=ev.r_min,
            k_conv=ev.k_conv,
            velocity_avoid_mod=ev.velocity_avoid_mod,
            ignore_behind=ev.ignore_behind,
            orbit_change_wait=ev.orbit_change_wait,
            refresh_last_close=ev.refresh_last_close,
            has_pursuer=bool(pursuers),
            pursuer_x=pu.x if pu is not None else 0.0,
            pursuer_y=pu.y if pu is not None else 0.0,
            pursuer_heading=None if pu is None or pu.heading == "aim" else pu.heading,
            pursuer_speed=pu.speed if pu is not None else 1.0,
            lead=pu.lead if pu is not None else 0.0,
            pursuer_u_max=pu.u_max if pu is not None else None,
            pursuer_gain=pu.gain if pu is not None else 1.0,
            obstacles=tuple(
                tuple(zip(o.coeffs_x, o.coeffs_y, strict=True)) for o in scenario.obstacles
            ),
            dt=scenario.dt,
            t_max=scenario.t_max,
            collision_radius=scenario.collision_radius,
            goal_radius=scenario.goal_radius,
            swept_collision=scenario.collision_check == "swept",
        )

    def __post_init__(self) -> None:
        """Reject unknown law names and laws that need a missing turn-rate bound.

        Raises:
            ValueError: If ``radius_law`` or ``convergence_law`` is unknown, or
                ``radius_law`` is ``"v2"`` or ``"eqn8"`` while ``evader_u_max``
                is ``None`` or not positive.
        """
        if self.radius_law not in _RADIUS_LAWS:
            raise ValueError(f"radius_law must be one of {_RADIUS_LAWS}, got {self.radius_law!r}")
        if self.convergence_law not in _CONVERGENCE_LAWS:
            raise ValueError(
                f"convergence_law must be one of {_CONVERGENCE_LAWS}, got {self.convergence_law!r}"
            )
        if self.radius_law in ("v2", "eqn8") and (
            self.evader_u_max is None or not self.evader_u_max > 0.0
        ):
            raise ValueError(
                f"radius_law {self.radius_law!r} needs a positive evader_u_max, "
                f"got {self.evader_u_max!r}"
            )


@dataclass(frozen=True)
class RefResult:
    """Outcome of one episode.

    Attributes:
        outcome: ``"collision"``, ``"goal"`` or ``"timeout"`` (a time-out is an
            avoidance success; only collisions are failures).
        steps: Number of steps taken (1501 for a time-out with the defaults).
        end_time: The running-sum time ``t`` at the end (s).
        collision_time: ``t`` at the collision (s); ``math.nan`` if none.
        min_separation: Minimum, over the initial state and every step's end, of
            the distance from the evader to the nearest obstacle (pursuer or
            scripted) (m); ``math.inf`` if there are no obstacles.
        evader: Final evader ``(x, y, heading)`` (m, m, rad).
        pursuer: Final pursuer ``(x, y, heading)`` (m, m, rad); all ``math.nan``
            if there is no pursuer.
    """

    outcome: str
    steps: int
    end_time: float
    collision_time: float
    min_separation: float
    evader: tuple[float, float, float]
    pursuer: tuple[float, float, float]


def _variant_laws(
    variant: str, rules: str, radius_law: str | None, convergence_law: str | None
) -> tuple[str, str]:
    """(radius law, convergence law) of an AACAS variant under a code version's rules.

    ``original``: both constant; ``convergence``: the rules' convergence law;
    ``radius``: the rules' radius law; ``both``: both. Explicit laws override.
    """
    radius = rules if variant in ("radius", "both") else "constant"
    convergence = rules if variant in ("convergence", "both") else "constant"
    return radius_law or radius, convergence_law or convergence


# ---------------------------------------------------------------------------
# Small numeric helpers
# ---------------------------------------------------------------------------


def _wrap(angle: float) -> float:
    """Wrap an angle to ``[-pi, pi)`` as ``(angle + pi) mod 2pi - pi``.

    Args:
        angle: Angle (rad).

    Returns:
        The wrapped angle (rad).
    """
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


def _clip(value: float, bound: float | None) -> float:
    """Clip a value to ``[-bound, bound]``; no clipping when ``bound`` is None.

    Args:
        value: The value to clip.
        bound: The symmetric bound, or ``None`` for unbounded.

    Returns:
        The clipped value.
    """
    if bound is None:
        return value
    return max(-bound, min(bound, value))


def _div(numerator: float, denominator: float) -> float:
    """Divide with IEEE-754 semantics instead of raising on a zero denominator.

    The original (numpy) code does not guard its divisions: ``x / 0`` gives
    ``+-inf`` and ``0 / 0`` gives NaN. This reproduces that.

    Args:
        numerator: The dividend.
        denominator: The divisor.

    Returns:
        ``numerator / denominator`` as IEEE-754 arithmetic defines it.
    """
    if denominator != 0.0:
        return numerator / denominator
    if numerator == 0.0 or math.isnan(numerator):
        return math.nan
    return math.copysign(math.inf, numerator) * math.copysign(1.0, denominator)


def _norm(v: Vec) -> float:
    """Euclidean length of a 2-D vector.

    Args:
        v: The vector.

    Returns:
        Its length (same unit as the components).
    """
    return math.hypot(v[0], v[1])


def _scaled_to(v: Vec, length: float) -> Vec:
    """Rescale a 2-D vector to a given length, keeping its direction.

    Args:
        v: The vector.
        length: The wanted length.

    Returns:
        ``v / |v| * length`` (NaN components if ``v`` is zero, as in numpy).
    """
    n = _norm(v)
    return (_div(v[0], n) * length, _div(v[1], n) * length)


# ---------------------------------------------------------------------------
# Kinematics
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class _Unicycle:
    """A constant-speed unicycle.

    Attributes:
        x: Position x (m).
        y: Position y (m).
        heading: Heading (rad), kept in ``[-pi, pi)`` after every step.
        speed: Constant speed (m/s).
    """

    x: float
    y: float
    heading: float
    speed: float

    @property
    def position(self) -> Vec:
        """The position ``(x, y)`` (m)."""
        return (self.x, self.y)

    @property
    def velocity(self) -> Vec:
        """The velocity ``speed * (cos heading, sin heading)`` (m/s)."""
        return (
            self.speed * math.cos(self.heading),
            self.speed * math.sin(self.heading),
        )

    def as_tuple(self) -> tuple[float, float, float]:
        """Return ``(x, y, heading)`` (m, m, rad)."""
        return (self.x, self.y, self.heading)


def _euler_step(agent: _Unicycle, turn_rate: float, dt: float) -> _Unicycle:
    """Advance a unicycle by one explicit Euler step.

    The position advances with the *old* heading, then the heading advances by
    ``turn_rate * dt`` and is wrapped to ``[-pi, pi)``.

    Args:
        agent: The state at the step's start.
        turn_rate: The commanded turn rate ``u`` (rad/s).
        dt: The time step (s).

    Returns:
        The state at the step's end.
    """
    x = agent.x + agent.speed * math.cos(agent.heading) * dt
    y = agent.y + agent.speed * math.sin(agent.heading) * dt
    heading = _wrap(agent.heading + turn_rate * dt)
    return _Unicycle(x=x, y=y, heading=heading, speed=agent.speed)


def _heading_command(
    heading: float, desired_heading: float, gain: float, u_max: float | None
) -> float:
    """Heading controller ``u = gain * wrap(th_des - th)``, optionally clipped.

    Args:
        heading: Current heading (rad).
        desired_heading: Desired heading (rad).
        gain: Proportional gain (1/s).
        u_max: Turn-rate bound (rad/s), or ``None`` for unbounded.

    Returns:
        The turn-rate command (rad/s).
    """
    return _clip(gain * _wrap(desired_heading - heading), u_max)


# ---------------------------------------------------------------------------
# Scripted obstacles
# ---------------------------------------------------------------------------


def _poly_position(coefficients: Coefficients, t: float) -> Vec:
    """Position ``p(t) = sum_i c_i t**i`` of a scripted obstacle.

    Args:
        coefficients: ``((c0x, c0y), (c1x, c1y), ...)`` (m, m/s, m/s^2, ...).
        t: Time (s).

    Returns:
        The position (m).
    """
    x = 0.0
    y = 0.0
    for i, (cx, cy) in enumerate(coefficients):
        x += cx * t**i
        y += cy * t**i
    return (x, y)


def _poly_velocity(coefficients: Coefficients, t: float) -> Vec:
    """Velocity ``dp/dt = sum_i i c_i t**(i-1)`` of a scripted obstacle.

    Args:
        coefficients: ``((c0x, c0y), (c1x, c1y), ...)`` (m, m/s, m/s^2, ...).
        t: Time (s).

    Returns:
        The velocity (m/s).
    """
    vx = 0.0
    vy = 0.0
    for i, (cx, cy) in enumerate(coefficients):
        if i == 0:
            continue
        vx += i * cx * t ** (i - 1)
        vy += i * cy * t ** (i - 1)
    return (vx, vy)


# ---------------------------------------------------------------------------
# The AACAS evader
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class _Observation:
    """What the evader sees of one obstacle.

    Attributes:
        position: Obstacle position (m).
        velocity: Obstacle velocity (m/s).
    """

    position: Vec
    velocity: Vec

    @property
    def speed(self) -> float:
        """The obstacle's speed ``|velocity|`` (m/s)."""
        return _norm(self.velocity)


@dataclass
class _OrbitMemory:
    """The evader's per-obstacle memory of its orbit decision.

    Attributes:
        last_close: Evader clock at the last close step that updated it (s);
            ``None`` until the obstacle has been close once.
        direction: Orbit direction ``w``: ``+1`` clockwise, ``-1``
            counter-clockwise.
    """

    last_close: float | None = None
    direction: float = 1.0


def _safety_radius(s: RefScenario, v_agent: float, v_obstacle: float) -> float:
    """Safety radius ``r_safe`` by the scenario's radius law.

    Args:
        s: The scenario (law, ``r_min``, ``evader_u_max``).
        v_agent: The evader's speed (m/s).
        v_obstacle: The obstacle's speed (m/s).

    Returns:
        ``r_safe`` (m; the velocity laws use the speeds' values as metres).

    Raises:
        ValueError: If the law is unknown or needs a missing ``evader_u_max``.
    """
    law = s.radius_law
    if law == "constant":
        return s.r_min
    if law == "v1":
        return max(s.r_min, v_agent + v_obstacle)
    if law == "eqn7":
        return v_agent + v_obstacle
    if s.evader_u_max is None:
        raise ValueError(f"radius_law {law!r} needs evader_u_max")
    u_max = s.evader_u_max
    if law == "v2":
        return max(s.r_min, (v_agent + v_obstacle) * (1.0 + 1.0 / u_max**2))
    if law == "eqn8":
        return (v_agent + v_obstacle) / u_max**2
    raise ValueError(f"unknown radius_law {law!r}")


def _convergence_gain(s: RefScenario, distance: float) -> float:
    """Orbit convergence gain ``k_conv`` by the scenario's convergence law.

    Args:
        s: The scenario (law, constant ``k_conv``).
        distance: Distance from the evader to the obstacle ``d_o`` (m).

    Returns:
        The gain.

    Raises:
        ValueError: If the law is unknown.
    """
    law = s.convergence_law
    if law == "constant":
        return s.k_conv
    if law == "v1":
        return 0.0001 + 2.0 * math.exp(-distance)
    if law == "v2":
        return 0.01 + 2.0 * math.exp(-distance)
    if law == "eqn9":
        return 0.001 + 2.0 * math.exp(-distance)
    raise ValueError(f"unknown convergence_law {law!r}")


def _to_goal_frame(v: Vec, goal_direction: Vec) -> tuple[float, float]:
    """Express a vector in the goal frame (the direction to the goal is +y).

    Args:
        v: The vector (a position relative to the evader, or a velocity).
        goal_direction: Unit vector from the evader towards its goal.

    Returns:
        ``(lateral, forward)``: the component along the goal direction rotated
        by -90 deg (positive = right of the line to the goal) and the component
        along the goal direction.
    """
    gx, gy = goal_direction
    right = (gy, -gx)  # goal direction rotated by -90 degrees
    lateral = v[0] * right[0] + v[1] * right[1]
    forward = v[0] * gx + v[1] * gy
    return (lateral, forward)


def _orbit_field(
    evader_position: Vec,
    centre: Vec,
    r_safe: float,
    k_conv: float,
    direction: float,
    vmax: float,
) -> Vec:
    """Orbit field about an obstacle centre, scaled to length ``vmax``.

    With ``e = p_a - c`` and ``gamma = k_conv * (r_safe**2 - |e|**2)`` the field
    is ``[[gamma, w], [-w, gamma]] @ e``; ``w = +1`` turns clockwise.

    Args:
        evader_position: The evader's position ``p_a`` (m).
        centre: The obstacle's position ``c`` (m).
        r_safe: Safety (orbit) radius (m).
        k_conv: Convergence gain.
        direction: Orbit direction ``w`` (+1 or -1).
        vmax: The evader's speed, the field's length (m/s).

    Returns:
        The desired velocity from this obstacle (m/s).
    """
    ex = evader_position[0] - centre[0]
    ey = evader_position[1] - centre[1]
    gamma = k_conv * (r_safe**2 - (ex * ex + ey * ey))
    w = direction
    g = (gamma * ex + w * ey, -w * ex + gamma * ey)
    return _scaled_to(g, vmax)


def _evader_desired_velocity(
    s: RefScenario,
    evader: _Unicycle,
    observations: list[_Observation],
    memories: list[_OrbitMemory],
    clock: float,
) -> Vec:
    """The AACAS vector field: go to goal, or orbit the close obstacles.

    Updates ``memories`` (one per observation, same order) in place: the orbit
    direction and the last-close time.

    Args:
        s: The scenario.
        evader: The evader's state at the step's start.
        observations: Every obstacle as seen at the step's start: the pursuer
            first (if present), then the scripted obstacles in order.
        memories: The evader's orbit memory for each obstacle.
        clock: The evader's clock, read before it advances (s).

    Returns:
        The desired velocity (m/s; only its direction is used).
    """
    vmax = evader.speed
    p_a = evader.position
    to_goal = (s.goal_x - p_a[0], s.goal_y - p_a[1])
    goal_distance = _norm(to_goal)
    goal_direction = (
        _div(to_goal[0], goal_distance),
        _div(to_goal[1], goal_distance),
    )

    close_fields: list[tuple[Vec, float]] = []  # (orbit field, distance d_o)
    for observation, memory in zip(observations, memories, strict=True):
        relative = (
            observation.position[0] - p_a[0],
            observation.position[1] - p_a[1],
        )
        distance = _norm(relative)
        r_safe = _safety_radius(s, vmax, observation.speed)
        k_conv = _convergence_gain(s, distance)
        lateral, forward = _to_goal_frame(relative, goal_direction)
        is_close = forward > s.ignore_behind and distance < r_safe
        if not is_close:
            continue

        must_decide = memory.last_close is None or clock - memory.last_close > s.orbit_change_wait
        if must_decide:
            lateral_velocity, forward_velocity = _to_goal_frame(
                observation.velocity, goal_direction
            )
            t_y = _div(forward, vmax - forward_velocity)
            lateral_pred = lateral + s.velocity_avoid_mod * lateral_velocity * t_y
            # NaN >= 0 is False, so an undefined prediction gives w = -1.
            memory.direction = 1.0 if lateral_pred >= 0.0 else -1.0
        if must_decide or s.refresh_last_close:
            memory.last_close = clock

        field = _orbit_field(p_a, observation.position, r_safe, k_conv, memory.direction, vmax)
        close_fields.append((field, distance))

    if not close_fields:
        return to_goal

    total_x = 0.0
    total_y = 0.0
    for field, distance in close_fields:
        weight = _div(1.0, distance)
        total_x += weight * field[0]
        total_y += weight * field[1]
    return _scaled_to((total_x, total_y), vmax)


# ---------------------------------------------------------------------------
# The lead-point pursuer
# ---------------------------------------------------------------------------


def _aim_point(evader: _Unicycle, pursuer_position: Vec, lead: float) -> Vec:
    """The pursuer's aim point ``p_e + L (cos th_e, sin th_e)``.

    Args:
        evader: The evader's state.
        pursuer_position: The pursuer's position (m).
        lead: Lead factor; ``L = lead * |p_e - p_p|``.

    Returns:
        The aim point (m).
    """
    distance = math.hypot(evader.x - pursuer_position[0], evader.y - pursuer_position[1])
    lead_distance = lead * distance
    return (
        evader.x + lead_distance * math.cos(evader.heading),
        evader.y + lead_distance * math.sin(evader.heading),
    )


def _pursuer_desired_heading(evader: _Unicycle, pursuer_position: Vec, lead: float) -> float:
    """Heading from the pursuer towards its aim point.

    Args:
        evader: The evader's state (the pursuer sees it perfectly).
        pursuer_position: The pursuer's position (m).
        lead: Lead factor.

    Returns:
        The desired heading (rad).
    """
    aim = _aim_point(evader, pursuer_position, lead)
    return math.atan2(aim[1] - pursuer_position[1], aim[0] - pursuer_position[0])


# ---------------------------------------------------------------------------
# Collision geometry
# ---------------------------------------------------------------------------


def _closest_approach(
    evader_start: Vec, evader_end: Vec, other_start: Vec, other_end: Vec
) -> float:
    """Closest distance within a step, both moving linearly start to end.

    Args:
        evader_start: Evader position at the step's start (m).
        evader_end: Evader position at the step's end (m).
        other_start: Obstacle position at the step's start (m).
        other_end: Obstacle position at the step's end (m).

    Returns:
        ``min over s in [0, 1]`` of the distance between the two (m).
    """
    r0 = (evader_start[0] - other_start[0], evader_start[1] - other_start[1])
    r1 = (evader_end[0] - other_end[0], evader_end[1] - other_end[1])
    dr = (r1[0] - r0[0], r1[1] - r0[1])
    dr2 = dr[0] * dr[0] + dr[1] * dr[1]
    if dr2 == 0.0:
        return _norm(r0)
    fraction = -(r0[0] * dr[0] + r0[1] * dr[1]) / dr2
    fraction = max(0.0, min(1.0, fraction))
    return _norm((r0[0] + fraction * dr[0], r0[1] + fraction * dr[1]))


def _distance(a: Vec, b: Vec) -> float:
    """Distance between two points (m).

    Args:
        a: First point (m).
        b: Second point (m).

    Returns:
        ``|a - b|`` (m).
    """
    return math.hypot(a[0] - b[0], a[1] - b[1])


# ---------------------------------------------------------------------------
# The episode
# ---------------------------------------------------------------------------


def run_episode(s: RefScenario) -> RefResult:
    """Play one episode of the game, step by step.

    Args:
        s: The scenario.

    Returns:
        The episode's outcome, step count, times, minimum separation and final
        states.
    """
    evader = _Unicycle(s.evader_x, s.evader_y, s.evader_heading, s.evader_speed)

    pursuer: _Unicycle | None = None
    if s.has_pursuer:
        pursuer_position = (s.pursuer_x, s.pursuer_y)
        if s.pursuer_heading is None:
            heading = _pursuer_desired_heading(evader, pursuer_position, s.lead)
        else:
            heading = s.pursuer_heading
        pursuer = _Unicycle(s.pursuer_x, s.pursuer_y, heading, s.pursuer_speed)

    n_obstacles = (1 if pursuer is not None else 0) + len(s.obstacles)
    memories = [_OrbitMemory() for _ in range(n_obstacles)]

    t = 0.0
    steps = 0

    # Separation at the initial state.
    separations = [_distance(evader.position, _poly_position(c, t)) for c in s.obstacles]
    if pursuer is not None:
        separations.append(_distance(evader.position, pursuer.position))
    min_separation = min(separations, default=math.inf)

    outcome = ""
    collision_time = math.nan
    while True:
        # 1. The evader observes every obstacle at the step's start and moves.
        observations: list[_Observation] = []
        if pursuer is not None:
            observations.append(_Observation(pursuer.position, pursuer.velocity))
        for coefficients in s.obstacles:
            observations.append(
                _Observation(_poly_position(coefficients, t), _poly_velocity(coefficients, t))
            )
        clock = t  # the evader's clock equals the running-sum time here
        desired = _evader_desired_velocity(s, evader, observations, memories, clock)
        desired_heading = math.atan2(desired[1], desired[0])
        u_evader = _heading_command(evader.heading, desired_heading, s.evader_gain, s.evader_u_max)
        evader_start = evader.position
        evader = _euler_step(evader, u_evader, s.dt)

        # 2. The pursuer observes the evader's new state and moves.
        pursuer_start: Vec | None = None
        if pursuer is not None:
            pursuer_start = pursuer.position
            pursuer_desired = _pursuer_desired_heading(evader, pursuer.position, s.lead)
            u_pursuer = _heading_command(
                pursuer.heading, pursuer_desired, s.pursuer_gain, s.pursuer_u_max
            )
            pursuer = _euler_step(pursuer, u_pursuer, s.dt)

        # 3. Time advances (running floating-point sum).
        t_start = t
        t += s.dt
        steps += 1

        # 4. End conditions, in order.
        collided = False
        if pursuer is not None and pursuer_start is not None:
            d = _distance(evader.position, pursuer.position)
            min_separation = min(min_separation, d)
            if d < s.collision_radius:
                collided = True
            if s.swept_collision:
                swept = _closest_approach(
                    evader_start, evader.position, pursuer_start, pursuer.position
                )
                if swept < s.collision_radius:
                    collided = True
        for coefficients in s.obstacles:
            start = _poly_position(coefficients, t_start)
            end = _poly_position(coefficients, t)
            d = _distance(evader.position, end)
            min_separation = min(min_separation, d)
            if d < s.collision_radius:
                collided = True
            if s.swept_collision:
                swept = _closest_approach(evader_start, evader.position, start, end)
                if swept < s.collision_radius:
                    collided = True

        if collided:
            outcome = "collision"
            collision_time = t
            break
        if _distance(evader.position, (s.goal_x, s.goal_y)) < s.goal_radius:
            outcome = "goal"
            break
        if t > s.t_max:
            outcome = "timeout"
            break

    final_pursuer = pursuer.as_tuple() if pursuer is not None else (math.nan, math.nan, math.nan)
    return RefResult(
        outcome=outcome,
        steps=steps,
        end_time=t,
        collision_time=collision_time,
        min_separation=min_separation,
        evader=evader.as_tuple(),
        pursuer=final_pursuer,
    )
