"""Run the fuzz corpus of ``tests/test_bad_inputs.py`` and count its outcomes by class.

Each case goes through its door (``aacas simulate --set``, ``aacas sweep FILE``, or a
Python call) and is classed:

- ``clean``: a bad input refused as it should be: one ``error:`` line naming the
  field, exit 2, nothing left behind (API: one-line :class:`aacas.ConfigError`);
- ``clean, field not named``: refused in one line, but without the field's name;
- ``partial output``: refused, but an output file or folder was left behind;
- ``traceback``: any other exception, or a traceback on the terminal;
- ``hang``: still running after ``--timeout`` seconds;
- ``silently accepted``: a bad input that ran (exit 0, no error);
- ``valid, ran`` / ``valid, refused``: the corpus's valid inputs.

Run from the repository root::

    .venv/bin/python benchmarks/bad_inputs.py [--timeout 30] [--show 5]

``--by-class`` instead runs the whole fault corpus of ``tests/`` (each test case one
input or fault, its test the contract it must meet) and counts, per class of fault,
the cases that meet it; ``--src DIR`` runs the same cases against another checkout's
``src`` (cases its code cannot even run count as failing)::

    .venv/bin/python benchmarks/bad_inputs.py --by-class [--src /tmp/prev/src]
"""

from __future__ import annotations

import argparse
import collections
import os
import signal
import subprocess
import sys
import tempfile
import time
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

CLASSES = (
    "clean",
    "clean, field not named",
    "partial output",
    "traceback",
    "hang",
    "silently accepted",
    "valid, ran",
    "valid, refused",
)


#: The fault corpus by class: the tests (files, or ``file::test`` prefixes) of each.
FAULT_CLASSES: tuple[tuple[str, tuple[str, ...]], ...] = (
    (
        "user components that misbehave",
        ("tests/test_component_errors.py", "tests/test_user_components_cli.py"),
    ),
    ("output paths", ("tests/test_output_paths.py",)),
    (
        "damaged or foreign stores and files",
        ("tests/test_store_faults.py", "tests/test_store_damage.py"),
    ),
    (
        "the Python API and small CLI inputs",
        ("tests/test_api_inputs.py", "tests/test_bad_inputs.py"),
    ),
    ("RL envs", ("tests/test_rl_inputs.py",)),
    (
        "filter guarantees",
        (
            "tests/test_filters.py::test_the_filter_keeps_its_set",
            "tests/test_filters.py::test_at_the_default_bound",
            "tests/test_filters.py::test_the_tie_break",
            "tests/test_filters.py::test_the_hj_filter",
            "tests/test_velocity_obstacle.py",
        ),
    ),
)


def _pytest(args: list[str], src: Path | None, junit: Path | None = None) -> str:
    env = dict(os.environ)
    if src is not None:
        env["PYTHONPATH"] = os.pathsep.join([str(src.resolve()), str(ROOT)])
    extra = ["--junitxml", str(junit)] if junit is not None else []
    cmd = [sys.executable, "-m", "pytest", "-p", "no:cacheprovider", "-q", *extra, *args]
    return subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True).stdout


def _collect(selectors: tuple[str, ...]) -> list[str]:
    """This checkout's test ids under ``selectors``."""
    files = sorted({s.split("::")[0] for s in selectors if (ROOT / s.split("::")[0]).is_file()})
    if not files:
        return []
    out = _pytest(["--collect-only", "-n", "0", *files], None)
    ids = [line.strip() for line in out.splitlines() if "::" in line]
    return [i for i in ids if any(i.startswith(s) for s in selectors)]


def _passed(ids: list[str], src: Path | None, workers: int) -> tuple[set[str], set[str]]:
    """Those of ``ids`` that pass, and those skipped (against ``src`` where given)."""
    with tempfile.TemporaryDirectory() as tmp:
        junit = Path(tmp) / "junit.xml"
        _pytest(["-n", str(workers), *ids], src, junit)
        if not junit.is_file():
            return set(), set()
        passed, skipped = set(), set()
        for case in ET.parse(junit).getroot().iter("testcase"):
            tags = {child.tag for child in case}
            path = case.get("classname", "").replace(".", "/") + ".py"
            name = f"{path}::{case.get('name')}"
            if "skipped" in tags:
                skipped.add(name)
            elif not tags & {"failure", "error"}:
                passed.add(name)
        return passed, skipped


def count_by_class(src: Path | None, workers: int) -> int:
    """Print each class's cases and how many meet their contract; 1 if any does not."""
    where = "this checkout" if src is None else str(src)
    print(f"the fault corpus of tests/, run against {where}:")
    total = ok = skips = 0
    for name, selectors in FAULT_CLASSES:
        ids = _collect(selectors)
        passed, skipped = _passed(ids, src, workers) if ids else (set(), set())
        good = sum(1 for i in ids if i in passed)
        skip = sum(1 for i in ids if i in skipped)
        bad = len(ids) - good - skip
        total, ok, skips = total + len(ids), ok + good, skips + skip
        print(f"  {name:<38} {len(ids):>5} cases, {good:>5} clean, {bad:>4} not, {skip:>3} skipped")
    bad = total - ok - skips
    print(f"  {'all':<38} {total:>5} cases, {ok:>5} clean, {bad:>4} not, {skips:>3} skipped")
    return 0 if bad == 0 else 1


class Hang(Exception):
    """The case ran past its time limit."""


def _alarm(signum: int, frame: Any) -> None:
    raise Hang


def _classify_cli(case: Any, tmp: Path, corpus: Any) -> str:
    args, out = corpus.cli_args(case, tmp)
    r = corpus.runner.invoke(corpus.app, args)
    if isinstance(r.exception, Hang):
        raise Hang
    if "Traceback" in r.output or (r.exit_code not in (0, 2) and r.exception is not None):
        return "traceback"
    if case.needle is None:
        return "valid, ran" if r.exit_code == 0 and out.exists() else "valid, refused"
    if r.exit_code == 0:
        return "silently accepted"
    lines = r.stderr.strip().splitlines()
    if r.exit_code != 2 or len(lines) != 1 or not lines[0].startswith("error: "):
        return "traceback"
    if out.exists():
        return "partial output"
    return "clean" if case.needle in lines[0] else "clean, field not named"


def _classify_api(case: Any, corpus: Any) -> str:
    import aacas

    if case.needle is None:
        try:
            corpus._run_valid(case)
        except aacas.ConfigError:
            return "valid, refused"
        return "valid, ran"
    try:
        corpus._call(case)
    except aacas.ConfigError as exc:
        text = str(exc)
        if "\n" in text:
            return "traceback"
        return "clean" if case.needle in text else "clean, field not named"
    return "silently accepted"


def classify(case: Any, corpus: Any, timeout: float) -> str:
    """The class of one case (see the module docstring)."""
    signal.signal(signal.SIGALRM, _alarm)
    signal.setitimer(signal.ITIMER_REAL, timeout)
    try:
        with tempfile.TemporaryDirectory() as tmp:
            if case.door in ("set", "toml"):
                return _classify_cli(case, Path(tmp), corpus)
            return _classify_api(case, corpus)
    except Hang:
        return "hang"
    except Exception:  # noqa: BLE001 - any other exception is what we count
        return "traceback"
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)


def main(argv: list[str] | None = None) -> int:
    """Print the counts; exit 1 if any bad input was not a clean error."""
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--timeout", type=float, default=30.0, help="seconds per case (default 30)")
    p.add_argument("--show", type=int, default=5, help="cases to show per failing class")
    p.add_argument("--by-class", action="store_true", help="the whole corpus, by class")
    p.add_argument("--src", type=Path, default=None, help="with --by-class: another src")
    p.add_argument("--workers", type=int, default=2, help="with --by-class: pytest workers")
    args = p.parse_args(argv)
    if args.by_class:
        return count_by_class(args.src, args.workers)
    from tests import test_bad_inputs as corpus

    start = time.perf_counter()
    by_class: dict[str, list[Any]] = collections.defaultdict(list)
    doors: dict[str, collections.Counter[str]] = collections.defaultdict(collections.Counter)
    for case in corpus.CORPUS:
        cls = classify(case, corpus, args.timeout)
        by_class[cls].append(case)
        doors[case.door][cls] += 1
    took = time.perf_counter() - start
    bad = sum(1 for c in corpus.CORPUS if c.needle is not None)
    good = len(corpus.CORPUS) - bad
    print(f"{len(corpus.CORPUS)} cases ({bad} bad inputs, {good} valid) in {took:.0f} s")
    for cls in CLASSES:
        print(f"  {cls:<24} {len(by_class[cls]):>5}")
    print("by door: " + "; ".join(f"{d} {dict(c)}" for d, c in sorted(doors.items())))
    for cls in CLASSES:
        if cls in ("clean", "valid, ran") or not by_class[cls]:
            continue
        for case in by_class[cls][: args.show]:
            print(f"  [{cls}] {case}")
    failing = sum(len(by_class[c]) for c in CLASSES if c not in ("clean", "valid, ran"))
    return 1 if failing else 0


if __name__ == "__main__":
    sys.exit(main())
