"""The fenced code blocks of README.md and docs/*.md, and how the docs test runs each.

A block's kind is its fence's language: ``bash`` and ``console`` blocks are shell,
``python`` blocks are Python (a block with ``>>>`` prompts is a doctest), ``toml``
blocks are configuration, and a ``text`` block that starts with ``$ `` is a shell
session with its output. Other blocks (plain text, tables of output) are not run.

A marker on the line just above a fence says how a block is run where not as is:

- ``<!-- docs-test: long -->``: not run; every command line carries its measured time
  (``about 4 min``, ``12 s``) in its comment.
- ``<!-- docs-test: ci -->``: run by ``.ci/run`` itself, which holds each of its lines.
- ``<!-- docs-test: install -->``: ``pip install 'aacas[EXTRA]'`` lines; each extra
  exists and its requirements are installed.
- ``<!-- docs-test: file PATH -->``: a TOML block that is ``PATH`` in the checkout, or
  a run of its lines.
- ``<!-- docs-test: write NAME -->``: a block written to ``NAME`` in the document's
  folder for the blocks after it (a config or a module a later command uses).
- ``<!-- docs-test: before COMMAND -->``: a shell command run first (the situation a
  session shows: a store made with another config, say).
- ``<!-- docs-test: transcript TESTFILE::TEST -->``: a session the docs test cannot
  make (a full disk, a damaged store's exact tiles); not run; the named test of
  ``tests/`` exists and makes it.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
RUN = ("bash", "console", "python", "toml", "text")
MARKS = ("long", "ci", "install", "file", "write", "before", "transcript")

_FENCE = re.compile(r"^```(\S*)\s*$")
_MARK = re.compile(r"^<!--\s*docs-test:\s*(\S+)\s*(.*?)\s*-->\s*$")


@dataclass(frozen=True)
class Block:
    """One fenced block: where it is, its language, its text and its marker."""

    doc: Path
    line: int  # the opening fence's line, from 1
    lang: str
    text: str
    mark: str | None = None
    arg: str = ""

    @property
    def where(self) -> str:
        """``docs/x.md:12`` for messages."""
        return f"{self.doc.relative_to(ROOT)}:{self.line}"

    @property
    def runs(self) -> bool:
        """Whether the docs test runs or checks this block."""
        if self.lang == "text":
            return self.text.startswith("$ ")
        return self.lang in RUN


def blocks(doc: Path) -> list[Block]:
    """Every fenced block of ``doc``, in order."""
    lines = doc.read_text(encoding="utf-8").splitlines()
    out: list[Block] = []
    i = 0
    while i < len(lines):
        m = _FENCE.match(lines[i])
        if not m:
            i += 1
            continue
        start, lang = i, m.group(1)
        j = i + 1
        while j < len(lines) and lines[j].rstrip() != "```":
            j += 1
        if j == len(lines):
            raise ValueError(f"{doc}:{start + 1}: a code fence that is never closed")
        mark = _MARK.match(lines[start - 1]) if start > 0 else None
        if mark and mark.group(1) not in MARKS:
            raise ValueError(f"{doc}:{start}: unknown docs-test marker {mark.group(1)!r}")
        text = "\n".join(lines[start + 1 : j]) + "\n"
        out.append(
            Block(
                doc,
                start + 1,
                lang,
                text,
                mark.group(1) if mark else None,
                mark.group(2) if mark else "",
            )
        )
        i = j + 1
    return out


def shell_commands(text: str) -> list[str]:
    """The command lines of a shell block, continuation lines (``\\``) joined."""
    out: list[str] = []
    pending = ""
    for raw in text.splitlines():
        line = raw.rstrip()
        if pending:
            line = pending + " " + line.lstrip()
            pending = ""
        if line.endswith("\\"):
            pending = line[:-1]
            continue
        if line.strip() and not line.lstrip().startswith("#"):
            out.append(line)
    return out


def session(text: str) -> list[tuple[str, list[str]]]:
    """A ``$ `` session: each command and the output lines shown after it.

    An indented ``#`` line after a command continues its comment; ``...`` in an
    output line stands for any text.
    """
    out: list[tuple[str, list[str]]] = []
    for line in text.splitlines():
        if line.startswith("$ "):
            out.append((line[2:], []))
        elif out and not line.lstrip().startswith("#"):  # a comment goes on the command
            out[-1][1].append(line.rstrip())
    return out


_TIME = re.compile(r"\b\d+(\.\d+)?\s*(s|min|minutes|h|hours?)\b")


def has_time(line: str) -> bool:
    """Whether a command line's comment gives a time (``about 4 min``, ``30 s``)."""
    comment = line.partition("#")[2]
    return bool(_TIME.search(comment))
