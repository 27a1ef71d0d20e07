"""The paper's published maps, digitised from its figures, shipped as package data.

``scripts/digitize_paper_figures.py`` reads the PNGs in ``shared/paper/figures`` and
writes one text file per map (see ``data/paper_maps/README.md``): line ``i``,
character ``j`` is the cell with index ``i`` on the first swept axis and ``j`` on
the second, ``1`` = collision.
"""

from __future__ import annotations

from importlib import resources

import numpy as np

#: Map name -> (test, key): the position and velocity maps by variant, Fig. 9 by u_max.
PAPER_MAPS: dict[str, tuple[str, str | float]] = {
    **{f"position_{v}": ("position", v) for v in ("original", "convergence", "radius", "both")},
    **{f"velocity_{v}": ("velocity", v) for v in ("original", "convergence", "radius", "both")},
    **{f"restricted_umax_{u:g}": ("restricted", u) for u in (0.5, 1.0, 2.0, 3.0)},
}


def paper_map(name: str) -> np.ndarray | None:
    """The digitised map ``name`` (bool, 50 x 50), or ``None`` if it is not shipped."""
    path = resources.files("aacas") / "data" / "paper_maps" / f"{name}.txt"
    if not path.is_file():
        return None
    rows = [line.strip() for line in path.read_text().splitlines() if line.strip()]
    return np.array([[c == "1" for c in row] for row in rows], dtype=bool)
