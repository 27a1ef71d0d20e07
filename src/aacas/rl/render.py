"""Frames of a game's current state: ``render_mode="rgb_array"`` and ``"human"``.

Frames are drawn with matplotlib's Agg. ``"human"`` shows them in a window of its own
(a Tk window, from the standard library's ``tkinter``), one per step at most
``render_fps`` a second; it is offered where a display exists (``DISPLAY`` set on
Linux, or macOS or Windows) and refused with one clear error elsewhere.

Matplotlib is imported on the first frame, never by ``import aacas.rl``, and only through
its object-oriented API (a :class:`matplotlib.figure.Figure` on an Agg canvas): no
pyplot, and the user's backend is left as it is. The marks are the
language of :mod:`aacas.style`, as every figure of :mod:`aacas.plots` draws it: each
aircraft's current position a filled dot in its colour (the evader blue, pursuer 0 red,
the others :func:`~aacas.style.pursuer_colour`), its start a hollow circle, the goal a
gold star, the collision radius a red dotted circle around the evader, the scripted
obstacles grey crosses; each aircraft has a short line along its heading. x points right and y
up, on equal axes that hold the episode's start, the goal and every agent now.
"""

from __future__ import annotations

import math
import os
import sys
import time
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from aacas import style
from aacas.core.errors import ConfigError
from aacas.core.schema import Outcome
from aacas.rl.game import Game

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure


def display_problem() -> str | None:
    """Why a window cannot be shown here (no display, no ``tkinter``), or ``None``."""
    if sys.platform not in ("darwin", "win32") and not os.environ.get("DISPLAY"):
        return "no display (DISPLAY is not set)"
    try:
        import tkinter  # noqa: F401
    except ImportError as exc:
        return f"tkinter cannot be imported ({exc}; on Debian: apt install python3-tk)"
    return None


#: The render modes of the single environments: ``"human"`` where a display exists.
RENDER_MODES = ["rgb_array"] + (["human"] if display_problem() is None else [])
#: The vector environment's: frames only.
VECTOR_RENDER_MODES = ["rgb_array"]
#: A frame's width and height (px).
FRAME_PX = 480
_DPI = 80

#: Colours and marks: :mod:`aacas.style`, as every figure of :mod:`aacas.plots` draws them.
EVADER_COLOUR = style.EVADER_COLOUR
OBSTACLE_COLOUR = style.OBSTACLE_COLOUR
COLLISION_COLOUR = style.COLLISION_COLOUR
GOAL_STYLE = style.GOAL_STYLE
OTHER_PURSUER_COLOURS = style.OTHER_PURSUER_COLOURS
pursuer_colour = style.pursuer_colour


def check_render_mode(mode: Any, where: str, modes: list[str] | None = None) -> str | None:
    """``mode`` if it is ``None`` or one of ``modes`` (default :data:`RENDER_MODES`).

    ``"human"`` is checked against the display now (it may have been set since import).

    Raises:
        ConfigError: another mode (naming the environment and the modes), or
            ``"human"`` without a display (saying why).
    """
    modes = RENDER_MODES if modes is None else modes
    if mode == "human" and modes is RENDER_MODES:
        why = display_problem()
        if why is not None:
            raise ConfigError(
                f"{where}: render_mode = 'human' needs a window, and here there is {why}; "
                "use render_mode = 'rgb_array' for frames"
            )
        return "human"
    if mode is not None and mode not in modes:
        raise ConfigError(f"{where}: render_mode = {mode!r}: expected None or one of {modes}")
    return mode


class Window:
    """A window of its own (Tk) that shows frames, at most ``fps`` a second.

    Made on the first frame; closing it by hand drops it, and the next frame opens
    a new one.
    """

    def __init__(self, title: str, fps: float) -> None:
        self.title = title
        self.fps = fps
        self._root: Any = None
        self._label: Any = None
        self._image: Any = None
        self._last = -math.inf
        self.shown = 0

    def show(self, frame: NDArray[np.uint8]) -> None:
        """Show ``frame`` (``(H, W, 3)`` uint8 RGB), keeping to real time."""
        import tkinter

        if self._root is None:
            self._root = tkinter.Tk()
            self._root.title(self.title)
            self._root.protocol("WM_DELETE_WINDOW", self.close)
            self._label = tkinter.Label(self._root, borderwidth=0)
            self._label.pack()
        h, w = frame.shape[:2]
        ppm = b"P6 %d %d 255\n" % (w, h) + np.ascontiguousarray(frame, dtype=np.uint8).tobytes()
        self._image = tkinter.PhotoImage(master=self._root, data=ppm, format="PPM")
        self._label.configure(image=self._image)
        wait = self._last + 1.0 / self.fps - time.monotonic()
        if wait > 0:
            time.sleep(wait)
        self._root.update()
        self._last = time.monotonic()
        self.shown += 1

    def pixel(self, x: int, y: int) -> tuple[int, int, int]:
        """The shown image's RGB at column ``x``, row ``y`` (for tests)."""
        r, g, b = self._image.get(x, y)
        return int(r), int(g), int(b)

    @property
    def is_open(self) -> bool:
        """Whether the window is on the screen."""
        return self._root is not None

    def close(self) -> None:
        """Close the window, if open."""
        if self._root is not None:
            root, self._root, self._image = self._root, None, None
            root.destroy()


class Renderer:
    """Draws row ``row`` of a :class:`Game` as it is now, into a reused figure."""

    def __init__(self, game: Game) -> None:
        self.game = game
        self._figure: tuple[Figure, FigureCanvasAgg] | None = None

    def _canvas(self) -> tuple[Figure, FigureCanvasAgg]:
        if self._figure is None:
            from matplotlib.backends.backend_agg import FigureCanvasAgg
            from matplotlib.figure import Figure

            size = FRAME_PX / _DPI
            fig = Figure(figsize=(size, size), dpi=_DPI)
            self._figure = fig, FigureCanvasAgg(fig)
        return self._figure

    def frame(self, row: int = 0) -> NDArray[np.uint8]:
        """Row ``row`` now: an ``(FRAME_PX, FRAME_PX, 3)`` uint8 RGB image."""
        fig, canvas = self._canvas()
        fig.clear()
        ax = fig.add_subplot()
        fig.subplots_adjust(left=0.13, right=0.97, bottom=0.1, top=0.97)
        self._draw(ax, row)
        canvas.draw()
        return np.array(canvas.buffer_rgba(), dtype=np.uint8)[:, :, :3]

    def _draw(self, ax: Axes, row: int) -> None:
        from matplotlib.patches import Circle

        st = self.game.stepper
        s = st.batch
        aircraft = [st.evader, *st.pursuers]
        starts = [s.evader.state, *(p.state for p in s.pursuers)]
        ox, oy = st.obstacle_positions()
        xs = [a.x[row] for a in aircraft] + [a.x[row] for a in starts] + list(ox[row])
        ys = [a.y[row] for a in aircraft] + [a.y[row] for a in starts] + list(oy[row])
        if s.paths is not None:
            sx, sy = s.paths.position(np.zeros(st.n))
            xs += list(sx[row])
            ys += list(sy[row])
        gx, gy = float(s.goal_x[row]), float(s.goal_y[row])
        xs.append(gx)
        ys.append(gy)
        radius = float(s.collision_radius[row])
        x0, x1 = float(np.min(xs)), float(np.max(xs))
        y0, y1 = float(np.min(ys)), float(np.max(ys))
        half = 0.55 * max(x1 - x0, y1 - y0) + radius + 1.0
        cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
        ax.set_xlim(cx - half, cx + half)
        ax.set_ylim(cy - half, cy + half)
        ax.set_aspect("equal")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        arrow = 0.08 * half

        ax.plot(gx, gy, ls="", zorder=3, **GOAL_STYLE)
        for k in range(ox.shape[1]):
            ax.plot(ox[row, k], oy[row, k], ls="", **style.OBSTACLE_STYLE)
        for a, (state, start) in enumerate(zip(aircraft, starts, strict=True)):
            colour = style.agent_colour(a)
            ax.plot(
                float(start.x[row]), float(start.y[row]), ls="", color=colour, **style.START_STYLE
            )
            x, y = float(state.x[row]), float(state.y[row])
            c, sn = float(state.cos[row]), float(state.sin[row])
            ax.plot([x, x + arrow * c], [y, y + arrow * sn], color=colour, lw=2, zorder=4)
            ax.plot(x, y, ls="", color=colour, zorder=5, **style.POSITION_STYLE)
        e = st.evader
        ax.add_patch(
            Circle(
                (float(e.x[row]), float(e.y[row])),
                radius,
                **style.COLLISION_STYLE,
            )
        )
        text = f"t = {float(st.t[row]):5.2f} s"
        code = int(st.outcome[row])
        if code >= 0:
            text += f"  {Outcome(code).name.lower().replace('timeout', 'time-out')}"
        ax.text(0.02, 0.97, text, transform=ax.transAxes, va="top", family="monospace")

    def close(self) -> None:
        """Drop the figure (a later frame makes a new one)."""
        self._figure = None


__all__ = [
    "RENDER_MODES",
    "VECTOR_RENDER_MODES",
    "Renderer",
    "Window",
    "check_render_mode",
    "display_problem",
    "pursuer_colour",
]
