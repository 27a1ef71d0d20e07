"""The one marker and colour language of every figure kind.

Failure maps, trajectory plots, animations and RL frames (:mod:`aacas.rl.render`)
draw each thing the same way; ``docs/report.md`` has the table. Plain values only,
so that importing this module does not import matplotlib.

=====================  ==============================================================
thing                  drawn as
=====================  ==============================================================
evader                 blue (``tab:blue``): its path a line, its position a filled dot
pursuer ``j``          :func:`pursuer_colour` ``(j)``: red, then purple, brown, ...
start position         a hollow circle in the agent's colour
current / end position a filled circle in the agent's colour
goal                   a gold star, black edge
collision circle       a red dotted circle about the evader (its current / end position;
                       its start on maps)
scripted obstacles     grey: their paths lines, their positions crosses
=====================  ==============================================================
"""

from __future__ import annotations

from typing import Any

#: The evader's colour.
EVADER_COLOUR = "tab:blue"
#: Pursuer 0's colour; the others take :data:`OTHER_PURSUER_COLOURS` in turn.
PURSUER_COLOUR = "tab:red"
#: Colours of pursuers 1, 2, ...: matplotlib's cycle without the evader's blue (C0), the
#: first pursuer's red (C3) and the obstacles' grey (C7).
OTHER_PURSUER_COLOURS = ("C4", "C5", "C6", "C8", "C9", "C1", "C2")
OBSTACLE_COLOUR = "tab:gray"
COLLISION_COLOUR = "red"

#: Marker keywords (``ax.plot(x, y, ls="", **STYLE[...], color=...)``).
START_STYLE: dict[str, Any] = {
    "marker": "o",
    "markersize": 8,
    "markerfacecolor": "white",
    "markeredgewidth": 2,
}
POSITION_STYLE: dict[str, Any] = {"marker": "o", "markersize": 8}
GOAL_STYLE: dict[str, Any] = {
    "marker": "*",
    "color": "gold",
    "markersize": 16,
    "markeredgecolor": "k",
}
OBSTACLE_STYLE: dict[str, Any] = {
    "marker": "x",
    "color": OBSTACLE_COLOUR,
    "markersize": 9,
    "mew": 2,
}
#: The collision circle's keywords (a :class:`matplotlib.patches.Circle`).
COLLISION_STYLE: dict[str, Any] = {
    "fill": False,
    "color": COLLISION_COLOUR,
    "linestyle": ":",
    "linewidth": 2,
}


def pursuer_colour(j: int) -> str:
    """Pursuer ``j``'s colour: ``tab:red`` for the first, then :data:`OTHER_PURSUER_COLOURS`."""
    if j == 0:
        return PURSUER_COLOUR
    return OTHER_PURSUER_COLOURS[(j - 1) % len(OTHER_PURSUER_COLOURS)]


def agent_colour(a: int) -> str:
    """Aircraft ``a``'s colour: 0 the evader, ``j + 1`` pursuer ``j``."""
    return EVADER_COLOUR if a == 0 else pursuer_colour(a - 1)


def pursuer_name(j: int, count: int) -> str:
    """``pursuer`` where there is one, else ``pursuer 0``, ``pursuer 1``, ..."""
    return "pursuer" if count == 1 else f"pursuer {j}"


#: Every style above by name, for looking up in one place.
STYLE: dict[str, Any] = {
    "evader": EVADER_COLOUR,
    "pursuer": pursuer_colour,
    "start": START_STYLE,
    "position": POSITION_STYLE,
    "goal": GOAL_STYLE,
    "obstacle": OBSTACLE_STYLE,
    "collision": COLLISION_STYLE,
}
