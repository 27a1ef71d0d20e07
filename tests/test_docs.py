"""The docs are tests: every shell, Python and TOML block of README.md and docs/*.md runs.

Each document runs in its own folder (copies of ``configs/`` and ``examples/``), its
blocks in order (``tests/docrun.py``); a block runs as written unless a marker above
it says otherwise (``tests/docblocks.py``). Every config in ``configs/`` loads.
"""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from docblocks import DOCS, ROOT, RUN, blocks

HERE = Path(__file__).resolve().parent


def test_every_block_is_run_or_checked() -> None:
    """No block is skipped silently: its language is one the docs test runs, or text."""
    counts: dict[str, int] = {}
    for doc in DOCS:
        for b in blocks(doc):
            assert b.lang in (*RUN, ""), f"{b.where}: a {b.lang!r} block the docs test cannot run"
            if b.runs:
                key = b.mark or b.lang
                counts[key] = counts.get(key, 0) + 1
            elif b.lang == "":
                assert not b.text.lstrip().startswith(("$ ", "aacas ", ">>>")), (
                    f"{b.where}: a command block without a language"
                )
    assert sum(counts.values()) > 50, counts


@pytest.mark.parametrize("config", sorted((ROOT / "configs").glob("*.toml")), ids=lambda p: p.name)
def test_every_shipped_config_loads(config: Path) -> None:
    sys.path.insert(0, str(HERE))
    from docrun import check_toml

    assert check_toml(config)


def _run_document(doc: Path, tmp_path: Path) -> None:
    for part in ("configs", "examples"):
        shutil.copytree(ROOT / part, tmp_path / part, ignore=shutil.ignore_patterns("__pycache__"))
    r = subprocess.run(
        [sys.executable, str(HERE / "docrun.py"), str(doc), str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=3000,
    )
    assert r.returncode == 0, f"{r.returncode} blocks failed:\n{r.stdout}\n{r.stderr[-4000:]}"


def _document_test(doc: Path) -> Any:
    def test_every_block_runs(self: object, tmp_path: Path) -> None:
        _run_document(doc, tmp_path)

    test_every_block_runs.__doc__ = f"Every block of {doc.relative_to(ROOT)} runs, in order."
    return test_every_block_runs


# One class per document: pytest-xdist's ``--dist loadscope`` sends each class to a
# worker of its own, so the documents run side by side.
for _doc in (d for d in DOCS if any(b.runs for b in blocks(d))):
    _name = "TestDoc" + "".join(w.capitalize() for w in re.split(r"\W+", _doc.stem))
    globals()[_name] = type(_name, (), {"test_every_block_runs": _document_test(_doc)})
