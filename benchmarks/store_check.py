"""What the read-side check of a sweep store costs: ``SweepStore.check()``, best of N.

Run: ``.venv/bin/python benchmarks/store_check.py [--repeats 20]``

Writes two stores of the paper-v1 position test into a temporary folder with
``aacas sweep`` (2,500 episodes in one tile; the same grid in tiles of 50, 50 tiles)
and times ``check()`` and a whole read (``open_result(...).dataset()``) of each.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from typer.testing import CliRunner

from aacas.cli import app
from aacas.sweeps.results import open_result
from aacas.sweeps.store import SweepStore

GRID = """
preset = "paper-v1"
name = "store-check"
[scenario.evader]
variant = "both"
[[axes]]
field = "pursuer.x"
linspace = [0, 20, 50]
[[axes]]
field = "pursuer.y"
linspace = [-10, 10, 50]
"""


def _best(fn: object, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()  # type: ignore[operator]
        times.append(time.perf_counter() - t0)
    return min(times)


def main() -> None:
    """Print one line per store."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=20)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        cfg = Path(tmp) / "grid.toml"
        cfg.write_text(GRID)
        for tile in (2500, 50):
            out = Path(tmp) / f"tiles{tile}.zarr"
            r = CliRunner().invoke(
                app, ["sweep", str(cfg), "--out", str(out), "--tile-size", str(tile)]
            )
            assert r.exit_code == 0, r.output
            store = SweepStore.open(out)
            size = sum(p.stat().st_size for p in out.rglob("*") if p.is_file())
            check = _best(store.check, args.repeats)
            read = _best(lambda out=out: open_result(out).dataset().load(), args.repeats)
            print(
                f"2,500 episodes in {store.tiling.count} tile(s) of {tile} ({size / 1e3:.0f} kB): "
                f"check {check * 1e3:.1f} ms, open and read with the check {read * 1e3:.1f} ms "
                f"(best of {args.repeats})"
            )


if __name__ == "__main__":
    main()
