"""``aacas report``: one self-contained HTML page describing a result.

The page needs no network and loads nothing: the figures are embedded as base64
PNGs, the style sheet is inline and there is no script. It is made from

- an ``aacas reproduce`` output folder (``table1.csv``, ``figures/*.png``,
  ``data/*.nc`` and ``run.json``): Table I, ours vs the paper, with 95 % Wilson
  intervals and the outcome counts of every map, the figures ``reproduce`` drew,
  the sweeps' configs, the episode-steps and the run time;
- a sweep store (a ``.zarr`` folder written by ``aacas sweep``) or a ``.nc`` file:
  the config, the success rates with 95 % Wilson intervals (overall and by each
  grid axis), the outcome counts, failure maps over the last two grid axes, and a
  few collision cells with the ``aacas replay`` command that re-simulates each;
- a worst-case map (the store of ``aacas falsify --grid``): the cells falsified with
  95 % Wilson intervals and the least robustness found (overall and by each grid
  axis), maps of both, the search and the config.

Stores and files are opened by :func:`aacas.sweeps.results.open_result`.
"""

from __future__ import annotations

import base64
import csv
import html
import io
import json
import math
import shlex
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from aacas.core.atomic import check_output_file, write_file, write_text
from aacas.core.errors import ConfigError

#: Written by ``aacas reproduce`` next to ``table1.csv``: version, timings, steps, configs.
RUN_FILE = "run.json"
#: At most this many maps of one extra axis's values in a store's report.
MAX_PANELS = 6
#: Collision cells listed with their replay command.
REPLAY_ROWS = 6

_STYLE = """
body { font-family: system-ui, -apple-system, "Segoe UI", Roboto, sans-serif;
       max-width: 1100px; margin: 1.5em auto; padding: 0 1em; color: #1b1f24; }
h1 { font-size: 1.6em; margin-bottom: 0.2em; }
h2 { font-size: 1.25em; border-bottom: 1px solid #d0d7de; padding-bottom: 0.2em;
     margin-top: 1.8em; }
p.meta { color: #57606a; margin-top: 0; }
table { border-collapse: collapse; margin: 0.6em 0; font-size: 0.92em; }
th, td { border: 1px solid #d0d7de; padding: 0.25em 0.6em; text-align: right; }
th { background: #f6f8fa; }
td.l, th.l { text-align: left; }
td.ok { color: #1a7f37; } td.bad { color: #cf222e; font-weight: bold; }
code, pre { font-family: ui-monospace, "SFMono-Regular", Menlo, Consolas, monospace;
            font-size: 0.88em; }
pre { background: #f6f8fa; padding: 0.8em; overflow-x: auto; border-radius: 6px; }
figure { display: inline-block; margin: 0.5em 0.8em 1em 0; vertical-align: top;
         width: 520px; max-width: 100%; }
figure.wide { width: 100%; max-width: 1000px; }
figure img { width: 100%; height: auto; border: 1px solid #d0d7de; }
figcaption { color: #57606a; font-size: 0.88em; }
details summary { cursor: pointer; margin: 0.4em 0; }
dl { display: grid; grid-template-columns: max-content auto; gap: 0.2em 1em; }
dt { color: #57606a; } dd { margin: 0; }
"""


@dataclass
class Page:
    """An HTML page being assembled: a title, a meta line and sections."""

    title: str
    meta: list[str] = field(default_factory=list)
    sections: list[tuple[str, str]] = field(default_factory=list)

    def add(self, heading: str, body: str) -> None:
        """Append a section (``body`` is HTML)."""
        self.sections.append((heading, body))

    def html(self) -> str:
        """The whole page."""
        parts = [
            "<!DOCTYPE html>",
            '<html lang="en">',
            "<head>",
            '<meta charset="utf-8">',
            '<meta name="viewport" content="width=device-width, initial-scale=1">',
            f"<title>{_e(self.title)}</title>",
            f"<style>{_STYLE}</style>",
            "</head>",
            "<body>",
            f"<h1>{_e(self.title)}</h1>",
            f'<p class="meta">{" · ".join(_e(m) for m in self.meta)}</p>',
        ]
        for heading, body in self.sections:
            anchor = "".join(c if c.isalnum() else "-" for c in heading.lower())
            parts += [f'<section id="{anchor}">', f"<h2>{_e(heading)}</h2>", body, "</section>"]
        parts += ["</body>", "</html>"]
        return "\n".join(parts) + "\n"


def _e(text: object) -> str:
    return html.escape(str(text), quote=True)


def table(
    header: Sequence[str],
    rows: Iterable[Sequence[object]],
    left: int | set[int] = 1,
    raw: bool = False,
) -> str:
    """An HTML table; columns in ``left`` (or the first ``left``) align left; ``raw``: HTML."""
    lefts = set(range(left)) if isinstance(left, int) else left

    def cls(i: int) -> str:
        return ' class="l"' if i in lefts else ""

    out = ["<table>", "<tr>"]
    out += [f"<th{cls(i)}>{_e(h)}</th>" for i, h in enumerate(header)]
    out.append("</tr>")
    for row in rows:
        cells = []
        for i, cell in enumerate(row):
            text = str(cell) if raw else _e(cell)
            cells.append(f"<td{cls(i)}>{text}</td>")
        out.append("<tr>" + "".join(cells) + "</tr>")
    out.append("</table>")
    return "\n".join(out)


def image(png: bytes, alt: str, caption: str | None = None) -> str:
    """A figure with the PNG embedded as a data URI."""
    data = base64.b64encode(png).decode("ascii")
    width = int.from_bytes(png[16:20], "big") if png[12:16] == b"IHDR" else 0
    img = f'<img alt="{_e(alt)}" src="data:image/png;base64,{data}">'
    cap = f"<figcaption>{_e(caption)}</figcaption>" if caption else ""
    wide = ' class="wide"' if width > 800 else ""  # a panel of maps: a row of its own
    return f"<figure{wide}>{img}{cap}</figure>"


def _pretty_json(text: str | Mapping[str, Any]) -> str:
    data = json.loads(text) if isinstance(text, str) else text
    return f"<pre>{_e(json.dumps(data, indent=2))}</pre>"


def _wilson(successes: int, n: int) -> str:
    from aacas.sweeps.analysis import wilson_interval

    low, high = wilson_interval(successes, n)
    return "n/a" if math.isnan(low) else f"{low * 100:.2f}-{high * 100:.2f}"


def _seconds(timings: Mapping[str, float]) -> str:
    return ", ".join(f"{k} {v:.2f} s" for k, v in timings.items())


def _version() -> str:
    from aacas.core.version import __version__

    return __version__


# ---- a reproduce folder ---------------------------------------------------------------------


def is_reproduction(path: Path) -> bool:
    """True for an ``aacas reproduce`` output folder."""
    return path.is_dir() and (path / "table1.csv").is_file()


def write_run_file(
    folder: Path,
    *,
    timings: Mapping[str, float],
    episode_steps: int,
    configs: Mapping[str, str],
) -> Path:
    """Write ``run.json`` (version, timings, episode-steps, configs) into ``folder``."""
    data = {
        "aacas_version": _version(),
        "episode_steps": int(episode_steps),
        "timings_s": {k: round(float(v), 4) for k, v in timings.items()},
        "configs": {k: json.loads(v) for k, v in configs.items()},
    }
    return write_text(folder / RUN_FILE, json.dumps(data, indent=2) + "\n")


def _run_info(folder: Path) -> dict[str, Any]:
    """``run.json`` where ``reproduce`` wrote one; else what ``data/*.nc`` tell."""
    path = folder / RUN_FILE
    if path.is_file():
        return dict(json.loads(path.read_text()))
    info: dict[str, Any] = {"configs": {}}
    files = sorted((folder / "data").glob("*.nc"))
    if files:
        import numpy as np
        import xarray as xr

        steps = 0
        for f in files:
            with xr.open_dataset(f, engine="h5netcdf") as ds:
                info["configs"][f.stem] = json.loads(ds.attrs.get("config", "{}"))
                info.setdefault("aacas_version", ds.attrs.get("aacas_version"))
                steps += int(np.sum(ds["steps"].values))
        info["episode_steps"] = steps
    return info


def reproduction_page(folder: Path) -> Page:
    """The report of an ``aacas reproduce`` output folder."""
    with (folder / "table1.csv").open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    info = _run_info(folder)
    page = Page("aacas: reproduction of Safety Analysis for AACAS")
    page.meta.append(f"aacas {_version()}")
    if info.get("aacas_version") and info["aacas_version"] != _version():
        page.meta.append(f"results written by aacas {info['aacas_version']}")
    page.meta.append(f"{len(rows)} maps")

    body = [
        "<p>Success rate = episodes without a collision / episodes of the map "
        "(time-outs count as success), with its 95 % Wilson interval. "
        "<em>cells ≠ figure</em>: cells of our map that differ from the paper's "
        "published figure (digitised).</p>"
    ]
    lines = []
    matched = 0
    for r in rows:
        collisions, goals, timeouts = (int(r[k]) for k in ("collisions", "goals", "timeouts"))
        n = collisions + goals + timeouts
        diff = r["cells_differing_from_figure"]
        same = r["difference_pp"] in ("+0.00", "-0.00") and diff in ("0", "")
        matched += same
        mark = "ok" if same else "bad"
        lines.append(
            [
                _e(r["test"]),
                _e(r["case"]),
                f'<span class="{mark}">{_e(r["ours_%"])}</span>',
                _e(r["paper_%"]),
                f'<span class="{mark}">{_e(r["difference_pp"])}</span>',
                _wilson(goals + timeouts, n),
                f"{collisions:,}",
                f"{goals:,}",
                f"{timeouts:,}",
                _e(diff or "n/a"),
            ]
        )
    body.append(
        table(
            [
                "test",
                "case",
                "ours %",
                "paper %",
                "diff (pp)",
                "95 % Wilson (%)",
                "collisions",
                "goals",
                "time-outs",
                "cells ≠ figure",
            ],
            lines,
            left=2,
            raw=True,
        )
    )
    body.append(f"<p>{matched} of {len(rows)} maps match the paper in rate and every cell.</p>")
    page.add("Table I: ours vs the paper", "\n".join(body))

    totals = [sum(int(r[k]) for r in rows) for k in ("collisions", "goals", "timeouts")]
    run = [
        ("episodes", f"{sum(totals):,}"),
        ("collisions", f"{totals[0]:,}"),
        ("goals reached", f"{totals[1]:,}"),
        ("time-outs", f"{totals[2]:,}"),
    ]
    if "episode_steps" in info:
        run.append(("episode-steps", f"{int(info['episode_steps']):,}"))
    timings = info.get("timings_s")
    run.append(("run time", _seconds(timings) if timings else "not recorded"))
    if timings and "simulation" in timings and "episode_steps" in info:
        rate = int(info["episode_steps"]) / float(timings["simulation"]) / 1e6
        run.append(("simulation speed", f"{rate:.1f} M episode-steps/s"))
    page.add("Run", _definitions(run))

    figures = sorted((folder / "figures").glob("*.png"))
    if figures:
        maps = [
            image(p.read_bytes(), p.stem, f"{p.name} ({_figure_caption(p.stem)})") for p in figures
        ]
        key = (
            "<p>Key: black, a collision; white, the goal reached; light blue, a time-out "
            "(counts as success). Hollow blue circle: evader start; gold star: goal; red "
            "dotted circle: collision radius. The y axes point up, as in every figure of "
            "aacas (<code>aacas plot --y-down</code> draws a map in the paper's orientation).</p>"
        )
        page.add("Failure maps", key + "\n" + "\n".join(maps))
    else:
        page.add("Failure maps", "<p>No figures in this folder (run without --no-figures).</p>")

    configs = info.get("configs", {})
    if configs:
        blocks = [
            f"<details><summary>{_e(name)}</summary>{_pretty_json(cfg)}</details>"
            for name, cfg in configs.items()
        ]
        page.add("Configuration", "\n".join(blocks))
    return page


def _figure_caption(stem: str) -> str:
    parts = stem.split("_")
    return " ".join(parts[1:]) if len(parts) > 1 else stem


# ---- a sweep store or .nc file --------------------------------------------------------------


def _png(fig: Any, dpi: int = 90) -> bytes:
    import matplotlib.pyplot as plt

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    plt.close(fig)
    return buf.getvalue()


def map_marks(config: Any, x: str, y: str) -> dict[str, Any] | None:
    """Evader start, goal and collision circle, on a map of the pursuer's start position."""
    from aacas.plots import position_marks

    axes = {a.dim: a for a in config.axes}
    if (x, y) != ("pursuer_x", "pursuer_y"):
        return None
    if axes.get(x) is None or axes[x].field != "pursuer.x" or axes[y].field != "pursuer.y":
        return None
    moved = {"evader.x", "evader.y", "evader.goal_x", "evader.goal_y", "collision_radius"}
    if any(f in moved for a in config.axes for f in a.fields):
        return None
    return position_marks(config.scenario)


def _item(v: Any) -> Any:
    """A numpy scalar as a Python one (strings of object arrays are already)."""
    return v.item() if hasattr(v, "item") else v


def _value(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.6g}"
    return str(v)


def _spread(flat: Any, limit: int) -> Any:
    """Up to ``limit`` of ``flat``, spread evenly over it."""
    import numpy as np

    if flat.size == 0 or limit <= 0:
        return flat[:0]
    return flat[np.unique(np.linspace(0, flat.size - 1, min(limit, flat.size)).astype(int))]


def replay_cells(ds: Any, limit: int = REPLAY_ROWS) -> list[dict[str, Any]]:
    """Up to ``limit`` collision cells, spread evenly over the collisions in grid order.

    Collisions after the first step come first; a collision at the first step (a
    pursuer that starts inside the collision radius: trivial) is listed only where
    there are fewer others, and its entry has ``"trivial": True``.
    """
    import numpy as np

    outcome = ds["outcome"]
    collided = outcome.values.ravel() == 0
    first = np.asarray(ds["steps"].values).ravel() <= 1 if "steps" in ds else collided & False
    real = _spread(np.flatnonzero(collided & ~first), limit)
    trivial = _spread(np.flatnonzero(collided & first), limit - real.size)
    picks = np.sort(np.concatenate([real, trivial]))
    cells = []
    for f in picks:
        idx = np.unravel_index(int(f), outcome.shape)
        cell: dict[str, Any] = {}
        for dim, i in zip(outcome.dims, idx, strict=True):
            if dim == "sample":
                cell["sample"] = int(i)
            else:
                cell[str(dim)] = _item(ds[dim].values[i])
        cells.append(
            {"cell": cell, "index": tuple(int(i) for i in idx), "trivial": bool(f in trivial)}
        )
    return cells


def replay_command(source: str, cell: Mapping[str, Any]) -> str:
    """The ``aacas replay`` command line for one cell."""
    spec = ",".join(f"{k}={_value(v)}" for k, v in cell.items())
    return f"aacas replay {shlex.quote(source)} --cell {shlex.quote(spec)}"


def _maps(config: Any, ds: Any) -> list[str]:
    """Failure maps of a sweep: over the last two grid axes (or two sampled axes)."""
    from aacas.plots import failure_map, sample_map

    grid = [a.dim for a in config.grid_axes]
    out: list[str] = []
    if len(grid) >= 2:
        x, y = grid[-2], grid[-1]
        others = grid[:-2]
        marks = map_marks(config, x, y)
        if not others:
            fig = failure_map(ds, x, y, marks=marks, title=f"{config.name}: outcome")
            out.append(image(_png(fig), config.name, f"Every cell over {x} and {y}."))
            return out
        fig = failure_map(ds, x, y, marks=marks, title=f"{config.name}: averaged")
        n_avg = math.prod(ds.sizes[d] for d in others)
        out.append(
            image(
                _png(fig),
                "averaged map",
                f"Collision fraction over {x} and {y}, averaged over {', '.join(others)} "
                f"({n_avg:,} values per cell).",
            )
        )
        first, rest = others[0], others[1:]
        at_first = {d: _item(ds[d].values[0]) for d in rest}
        fixed = ", ".join(f"{d} = {_value(v)}" for d, v in at_first.items())
        values = list(ds[first].values)
        for v in values[:MAX_PANELS]:
            where = {first: _item(v), **at_first}
            sel = ds.sel(where)
            rate = float((sel["outcome"] > 0).sum()) / max(1, int((sel["outcome"] >= 0).sum()))
            label = f"{first} = {_value(where[first])}"
            fig = failure_map(sel, x, y, marks=marks, title=f"{label}: {rate * 100:.2f} % success")
            caption = f"{label}" + (f"; other axes at their first value: {fixed}" if fixed else "")
            out.append(image(_png(fig), label, caption + "."))
        if len(values) > MAX_PANELS:
            out.append(
                f"<p>Maps for the first {MAX_PANELS} of {len(values)} values of {_e(first)}; "
                "draw the others with <code>aacas plot --where</code>.</p>"
            )
        return out
    sampled = [a.dim for a in config.sampled_axes]
    if len(sampled) >= 2:
        x, y = sampled[0], sampled[1]
        fig = sample_map(ds, x, y, title=f"{config.name}: samples")
        pooled = f", pooled over {', '.join(grid)}" if grid else ""
        out.append(
            image(_png(fig), "sample map", f"Collision fraction of the samples, binned{pooled}.")
        )
        return out
    return ["<p>No map: a map needs two grid axes or two sampled axes.</p>"]


def store_page(path: Path, source: str | None = None) -> Page:
    """The report of a sweep store (``.zarr`` folder) or a ``.nc`` result file.

    A worst-case map's store (``aacas falsify --grid``) gets :func:`map_page`.
    """
    import numpy as np

    from aacas.sweeps.analysis import rate_table
    from aacas.sweeps.results import FALSIFY_GRID, open_result

    result = open_result(path)
    if result.kind == FALSIFY_GRID:
        return map_page(result, source)
    config, ds = result.sweep_config(), result.load()
    source = source or str(path)
    page = Page(f"aacas sweep report: {config.name}")
    page.meta.append(f"aacas {_version()}")
    written = ds.attrs.get("aacas_version")
    if written and written != _version():
        page.meta.append(f"results written by aacas {written}")
    page.meta.append(f"{path.name}: {int(ds['outcome'].size):,} episodes")

    outcome = np.asarray(ds["outcome"].values)
    done = outcome >= 0
    summary = [
        "<p>Success = no collision (time-outs count as success), with its 95 % Wilson "
        "interval; cells not computed yet are left out.</p>"
    ]
    groups: list[str | None] = [None] + [a.dim for a in config.grid_axes if ds.sizes[a.dim] <= 20]
    for group in groups:
        rows = rate_table(ds, group)
        lines = [
            [
                r["label"],
                f"{r['episodes']:,}",
                f"{float(r['rate']) * 100:.2f}",  # type: ignore[arg-type]
                _wilson(int(r["successes"]), int(r["episodes"])),  # type: ignore[call-overload]
                f"{r['collisions']:,}",
                f"{r['goals']:,}",
                f"{r['timeouts']:,}",
            ]
            for r in rows
        ]
        head = [group or "episodes", "n", "success %", "95 % Wilson (%)"]
        if group is not None:
            summary.append(f"<p>By {_e(group)}:</p>")
        summary.append(table([*head, "collisions", "goals", "time-outs"], lines))
    page.add("Summary", "\n".join(summary))

    steps = int(np.sum(np.asarray(ds["steps"].values)[done]))
    run = [
        ("episodes computed", f"{int(done.sum()):,} of {outcome.size:,}"),
        ("collisions", f"{int((outcome == 0).sum()):,}"),
        ("goals reached", f"{int((outcome == 1).sum()):,}"),
        ("time-outs", f"{int((outcome == 2).sum()):,}"),
        ("episode-steps", f"{steps:,}"),
        ("run time", "not recorded in a sweep result"),
        ("dims", ", ".join(f"{d} ({n})" for d, n in ds["outcome"].sizes.items())),
    ]
    page.add("Run", _definitions(run))

    page.add("Failure maps", "\n".join(_maps(config, ds)))

    cells = replay_cells(ds)
    if cells:
        lines = []
        for c in cells:
            sel = ds.isel(dict(zip(ds["outcome"].dims, c["index"], strict=True)))
            cmd = replay_command(source, c["cell"])
            radius = float(c["cell"].get("collision_radius", config.scenario.collision_radius))
            closest = float(sel["min_separation"])
            when = f"{float(sel['collision_time']):.2f}"
            lines.append(
                [
                    _e(", ".join(f"{k} = {_value(v)}" for k, v in c["cell"].items())),
                    when + (" (trivial: starts inside the radius)" if c["trivial"] else ""),
                    f"{closest:.6g}",
                    f"{radius - closest:.3g}",
                    f"<code>{_e(cmd)}</code>",
                ]
            )
        body = (
            "<p>A few cells that end in a collision (spread over the grid), collisions after "
            "the first step first; each command re-simulates that episode and draws it "
            "(<code>--gif FILE</code> animates it). <em>min separation</em> is the smallest "
            "distance between the evader and a pursuer or obstacle over the episode, "
            f"below the collision radius ({config.scenario.collision_radius:g} m) by "
            "<em>inside by</em>.</p>"
            + table(
                ["cell", "collision at (s)", "min separation (m)", "inside by (m)", "replay"],
                lines,
                left={0, 1, 4},
                raw=True,
            )
        )
    else:
        body = "<p>No episode of this sweep ends in a collision.</p>"
    page.add("Replay a collision", body)
    page.add("Configuration", _pretty_json(config.model_dump_json()))
    return page


def map_page(result: Any, source: str | None = None) -> Page:
    """The report of a worst-case map (``aacas falsify --grid``): one search per grid cell.

    The cells falsified with 95 % Wilson intervals and the least robustness found,
    overall and by each grid axis; maps of the least robustness and of the cells
    falsified over the last two grid axes; the search and the config.
    """
    from aacas.plots import search_map
    from aacas.sweeps.results import map_table

    config, ds = result.sweep_config(), result.load()
    search = result.search
    page = Page(f"aacas worst-case map report: {config.name}")
    page.meta.append(f"aacas {_version()}")
    written = ds.attrs.get("aacas_version")
    if written and written != _version():
        page.meta.append(f"results written by aacas {written}")
    page.meta.append(f"{result.path.name}: {int(ds['best_rho'].size):,} cells")

    summary = [
        "<p>One falsification search per cell. Robustness rho = min separation - collision "
        "radius (m) of the worst episode found; rho &lt; 0 is a collision, and the cell is "
        "falsified. Cells not computed yet are left out.</p>"
    ]
    groups: list[str | None] = [None] + [a.dim for a in config.grid_axes if ds.sizes[a.dim] <= 20]
    for group in groups:
        lines = [
            [
                r["label"],
                f"{r['cells']:,}",
                f"{r['falsified']:,}",
                f"{r['falsified_rate'] * 100:.2f}",
                _wilson(r["falsified"], r["cells"]),
                f"{r['least_rho']:.4g}",
                f"{r['median_rho']:.4g}",
                f"{r['simulations']:,}",
            ]
            for r in map_table(ds, group)
        ]
        head = [group or "cells", "n", "falsified", "falsified %", "95 % Wilson (%)"]
        if group is not None:
            summary.append(f"<p>By {_e(group)}:</p>")
        summary.append(
            table([*head, "least rho (m)", "median rho (m)", "simulations"], lines, left=1)
        )
    page.add("Summary", "\n".join(summary))

    total = map_table(ds)[0]
    run = [
        ("cells computed", f"{total['cells']:,} of {int(ds['best_rho'].size):,}"),
        ("cells falsified", f"{total['falsified']:,}"),
        ("simulations", f"{total['simulations']:,}"),
        ("search", f"{search.get('method', '?')}, {search.get('budget', '?'):,} simulations"),
        ("dims", ", ".join(f"{d} ({n})" for d, n in ds["best_rho"].sizes.items())),
    ]
    page.add("Run", _definitions(run))

    grid = [a.dim for a in config.grid_axes]
    if len(grid) >= 2:
        x, y = grid[-2], grid[-1]
        marks = map_marks(config, x, y)
        over = f", averaged over {', '.join(grid[:-2])}" if len(grid) > 2 else ""
        maps = []
        for var, what in (("best_rho", "least robustness found"), ("falsified", "falsified")):
            fig = search_map(ds, x, y, var=var, marks=marks, title=f"{config.name}: {what}")
            maps.append(image(_png(fig), what, f"{what.capitalize()} over {x} and {y}{over}."))
        page.add("Worst-case maps", "\n".join(maps))
    else:
        page.add("Worst-case maps", "<p>No map: a map needs two grid axes.</p>")
    page.add(
        "Replay",
        "<p>A cell holds its search's best decision vector (<code>decision_vector</code>), not "
        "an episode: <code>aacas replay</code> re-simulates a sweep's cells only.</p>",
    )
    page.add("Configuration", _pretty_json(config.model_dump_json()))
    return page


def _definitions(items: Sequence[tuple[str, str]]) -> str:
    return "<dl>" + "".join(f"<dt>{_e(k)}</dt><dd>{_e(v)}</dd>" for k, v in items) + "</dl>"


# ---- failure probability (aacas estimate, aacas study probability) ---------------------------


def is_estimate(path: Path) -> bool:
    """An ``aacas estimate`` folder (``estimate.json``) or a ``study probability`` one."""
    return path.is_dir() and (
        (path / "estimate.json").is_file() or (path / "probability.csv").is_file()
    )


def _estimate_rows(folder: Path) -> list[tuple[str, dict[str, Any], Path]]:
    """``(row name, estimate.json's record, its folder)`` of each estimate under ``folder``."""
    found = []
    for path in [folder / "estimate.json", *sorted(folder.glob("*/estimate.json"))]:
        if path.is_file():
            try:
                rec = json.loads(path.read_text(encoding="utf-8"))
                rec["estimate"]["p"]
            except (ValueError, KeyError, TypeError) as exc:
                raise ConfigError(f"{path}: not an estimate written by aacas ({exc})") from None
            name = "" if path.parent == folder else path.parent.name
            found.append((name, rec, path.parent))
    return found


def estimate_page(folder: Path, source: str | None = None) -> Page:
    """The report of failure-probability estimates: the table, each most likely failure."""
    rows = _estimate_rows(folder)
    page = Page(
        "Failure probability",
        meta=[f"source: {source or folder}", f"aacas {_version()}", f"{len(rows)} estimates"],
    )
    body = []
    for name, rec, _ in rows:
        est, cfg = rec["estimate"], rec["config"]
        pct = round(100 * est["confidence"])
        ml = rec.get("most_likely") or {}
        body.append(
            (
                name or "this estimate",
                cfg["failure"].replace("_", " "),
                est["method"].replace("_", " "),
                f"{est['p']:.4g}",
                f"{est['low']:.3g} to {est['high']:.3g} ({pct} %)",
                f"{est['rel_error']:.3g}",
                f"{est['n_sims']:,}",
                f"{est['ess']:,.0f}",
                f"{ml['log_likelihood']:.3f}" if ml.get("found") else "none found",
            )
        )
    page.add(
        "Estimates",
        table(
            [
                "estimate",
                "failure",
                "method",
                "P",
                "interval",
                "rel. error",
                "simulations",
                "ESS",
                "most likely: log-lik.",
            ],
            body,
            left=3,
        )
        + "<p>Each interval is the estimator's own (docs/probability.md); the most likely "
        "failure's log-likelihood is that of its latent normals, log N(z; 0, I).</p>",
    )
    figures = []
    for name, _rec, where in rows:
        png = where / "most_likely.png"
        if png.is_file():
            toml = where / "most_likely.toml"
            cap = f"{name or 'most likely failure'}: replay with aacas simulate {toml}"
            figures.append(image(png.read_bytes(), f"most likely failure {name}", cap))
    if figures:
        page.add("The most likely failures", "\n".join(figures))
    configs = {json.dumps(rec["config"], sort_keys=True): rec["config"] for _, rec, _ in rows}
    page.add(
        "Configuration",
        "".join(
            f"<details><summary>estimate config</summary>{_pretty_json(c)}</details>"
            for c in configs.values()
        ),
    )
    return page


# ---- entry points ---------------------------------------------------------------------------


def build(source: Path, display: str | None = None) -> str:
    """The report's HTML for a reproduce folder, an estimate, a sweep store, a ``.nc`` or a map.

    A worst-case map is a ``falsify --grid`` store.
    """
    if is_reproduction(source):
        return reproduction_page(source).html()
    if is_estimate(source):
        return estimate_page(source, display).html()
    if source.suffix == ".nc" or (source.is_dir() and (source / "zarr.json").exists()):
        return store_page(source, display).html()
    if not source.exists():
        raise ConfigError(f"no such folder, store or file: {source}")
    raise ConfigError(
        f"{source} is neither an 'aacas reproduce' folder (no table1.csv), an 'aacas "
        "estimate' folder (no estimate.json), a sweep store (or a falsify --grid map) nor "
        "a .nc file"
    )


def write(source: Path, out: Path, display: str | None = None) -> Path:
    """Write the report of ``source`` to ``out``; return ``out``.

    Its missing folders are made (and removed again if it cannot be written).

    Raises:
        ConfigError: ``out`` cannot be written (checked before the report is built).
    """
    out = Path(out)
    check_output_file(out, None, parents=True)
    text = build(source, display)
    return write_file(out, lambda tmp: tmp.write_text(text, encoding="utf-8"), parents=True)
