"""Run every block of one document in order, in one folder: ``python docrun.py DOC DIR``.

The folder holds copies of the checkout's ``configs/`` and ``examples/``; shell blocks
run there with the venv's ``aacas`` and ``python`` first on ``PATH``, Python blocks
share one namespace per document (a later block uses an earlier block's names), and
each block's result is printed. The exit status is the number of failed blocks.
See ``tests/docblocks.py`` for the block kinds and the markers.
"""

from __future__ import annotations

import doctest
import importlib.metadata
import os
import re
import subprocess
import sys
import time
import tomllib
import traceback
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))

from docblocks import ROOT, Block, blocks, has_time, session, shell_commands  # noqa: E402

TIMEOUT = 900  # s, one shell block


class Failed(Exception):
    """A block did not do what its document says."""


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{env.get('PATH', '')}"
    env.setdefault("COLUMNS", "80")
    return env


def _shell(command: str, timeout: float = TIMEOUT) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        ["bash", "-euo", "pipefail", "-c", command],
        capture_output=True,
        text=True,
        env=_env(),
        timeout=timeout,
    )


def run_bash(block: Block) -> str:
    """The block as one script (``set -euo pipefail``): it must exit 0."""
    r = _shell(block.text)
    if r.returncode != 0:
        raise Failed(f"exit status {r.returncode}\n{r.stdout[-3000:]}{r.stderr[-3000:]}")
    _uncut(r.stdout + r.stderr)
    return f"{len(shell_commands(block.text))} commands"


def _uncut(output: str) -> None:
    """No line cut short: Rich ends a cell or line it cuts with an ellipsis."""
    cut = [line for line in output.splitlines() if "\u2026" in line]
    if cut:
        raise Failed(f"output cut short at 80 columns in a pipe: {cut[0]!r}")


def _norm(line: str) -> str:
    return " ".join(line.split())


def _matches(want: str, line: str) -> bool:
    """``line`` is ``want`` (whitespace aside), ``...`` in ``want`` standing for any text."""
    parts = [re.escape(p) for p in _norm(want).split("...")]
    return re.fullmatch(".*".join(parts), line) is not None


def run_session(block: Block) -> str:
    """Each ``$`` command; its exit status as shown (2 after an ``error:`` line, else 0)
    and every output line shown appears in what it prints."""
    for command, shown in session(block.text):
        r = _shell(command)
        _uncut(r.stdout + r.stderr)
        lines = [_norm(x) for x in (r.stdout + r.stderr).splitlines()]
        expect = 2 if any(x.startswith("error:") for x in shown) else 0
        if r.returncode != expect:
            raise Failed(
                f"$ {command}: exit status {r.returncode}, not {expect}\n{r.stdout}{r.stderr}"
            )
        for want in shown:
            if want.strip() and not any(_matches(want, x) for x in lines):
                raise Failed(f"$ {command}: no line {want!r} in its output:\n{r.stdout}{r.stderr}")
    return f"{len(session(block.text))} commands"


def run_python(block: Block, ns: dict[str, Any]) -> str:
    """Exec the block in the document's namespace; with ``>>>`` prompts, as a doctest."""
    if re.search(r"^>>> ", block.text, re.M):
        test = doctest.DocTestParser().get_doctest(block.text, ns, block.where, block.where, 0)
        flags = doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE | doctest.IGNORE_EXCEPTION_DETAIL
        runner = doctest.DocTestRunner(optionflags=flags)
        report: list[str] = []
        runner.run(test, out=report.append, clear_globs=False)
        if runner.failures:
            raise Failed(f"{runner.failures} of {runner.tries} examples failed:\n{''.join(report)}")
        return f"{runner.tries} examples"
    exec(compile(block.text, block.where, "exec"), ns)
    return "ran"


def check_toml(path: Path) -> str:
    """Load a config file as the command that reads it would: its kind from its tables."""
    from aacas.cli.common import _load_scenario
    from aacas.scenario.models import Scenario
    from aacas.scenario.presets import preset
    from aacas.studies.falsify.io import load, load_config
    from aacas.sweeps.sweep import SweepConfig

    data = tomllib.loads(path.read_text(encoding="utf-8"))
    if "estimate" in data:
        from aacas.studies.estimate.run import load as load_estimate

        load_estimate(path)
        return "an estimate config"
    if "falsify" in data:
        load_config(path)
        if "axes" not in data:
            load(path)
        return "a falsification config"
    if "axes" in data:
        SweepConfig.from_toml(path).check_values()
        return "a sweep config"
    if "scenario" in data:
        Scenario.from_dict(data["scenario"], base=preset(str(data.get("preset", "paper-v1"))))
        return "a sweep's scenario"
    _load_scenario(path, "paper-v1", None)
    return "a scenario"


def run_toml(block: Block, folder: Path) -> str:
    path = folder / f"_block_{block.line}.toml"
    path.write_text(block.text, encoding="utf-8")
    try:
        return check_toml(path)
    finally:
        path.unlink()


def check_file(block: Block) -> str:
    """The block is the file, or a run of its lines."""
    path = ROOT / block.arg
    if not path.is_file():
        raise Failed(f"{block.arg} is not a file of the checkout")
    have = [x.rstrip() for x in path.read_text(encoding="utf-8").splitlines()]
    want = [x.rstrip() for x in block.text.splitlines()]
    n = len(want)
    if not any(have[i : i + n] == want for i in range(len(have) - n + 1)):
        raise Failed(f"the block is not {block.arg} or a run of its lines")
    return f"is {block.arg}: {check_toml(path)}" if path.suffix == ".toml" else f"is {block.arg}"


def check_long(block: Block) -> str:
    commands = shell_commands(block.text)
    untimed = [c for c in commands if not has_time(c)]
    if untimed:
        raise Failed(f"a long block's command without its measured time: {untimed[0]!r}")
    return f"{len(commands)} long commands, each with its time"


def check_ci(block: Block) -> str:
    ci = (ROOT / ".ci" / "run").read_text(encoding="utf-8")
    for command in shell_commands(block.text):
        if command.strip() not in ci:
            raise Failed(f".ci/run does not run {command!r}")
    return "run by .ci/run"


def check_install(block: Block) -> str:
    extras = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"][
        "optional-dependencies"
    ]
    found = re.findall(r"aacas\[([a-z0-9_,-]+)\]", block.text)
    if not found:
        raise Failed("an install block names no extra")
    for names in found:
        for name in names.split(","):
            if name not in extras:
                raise Failed(f"no extra {name!r} in pyproject.toml")
            for req in extras[name]:
                dist = re.split(r"[<>=!\[ ;]", req)[0]
                importlib.metadata.version(dist)  # raises if not installed
    return f"extras {', '.join(found)} installed"


def check_transcript(block: Block) -> str:
    """The test that makes a session the docs test cannot make exists."""
    names = block.arg.split()
    if not names:
        raise Failed("a transcript names no test")
    for name in names:
        file, _, test = name.partition("::")
        path = ROOT / file
        pattern = rf"^\s*(async )?def {test}\("
        if not path.is_file() or not re.search(pattern, path.read_text(), re.M):
            raise Failed(f"no test {name} in the checkout")
    return f"a transcript of {', '.join(names)}"


def run_block(block: Block, folder: Path, ns: dict[str, Any]) -> str:
    if block.mark == "before":
        r = _shell(block.arg)
        if r.returncode != 0:
            raise Failed(f"its setup {block.arg!r} failed: {r.stdout}{r.stderr}")
    if block.mark == "transcript":
        return check_transcript(block)
    if block.mark == "long":
        return check_long(block)
    if block.mark == "ci":
        return check_ci(block)
    if block.mark == "install":
        return check_install(block)
    if block.mark == "file":
        return check_file(block)
    if block.mark == "write":
        target = folder / block.arg
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_text(block.text, encoding="utf-8")
        what = f": {check_toml(target)}" if target.suffix == ".toml" else ""
        return f"wrote {block.arg}{what}"
    if block.lang == "bash":
        return run_bash(block)
    if block.lang in ("console", "text"):
        return run_session(block)
    if block.lang == "python":
        return run_python(block, ns)
    if block.lang == "toml":
        return run_toml(block, folder)
    raise Failed(f"no way to run a {block.lang!r} block")


def main(doc: Path, folder: Path) -> int:
    os.chdir(folder)
    sys.path.insert(0, str(folder))
    os.environ["PATH"] = _env()["PATH"]
    ns: dict[str, Any] = {"__name__": "__docs__"}
    failed = 0
    for block in blocks(doc):
        if not block.runs:
            continue
        t0 = time.perf_counter()
        try:
            what = run_block(block, folder, ns)
        except Exception as exc:  # report every block, then fail
            failed += 1
            detail = str(exc) if isinstance(exc, Failed) else traceback.format_exc()
            print(f"FAIL {block.where} ({block.lang}): {detail}", flush=True)
        else:
            print(f"ok   {block.where} ({block.lang}, {time.perf_counter() - t0:.1f} s): {what}")
    return failed


if __name__ == "__main__":
    sys.exit(main(Path(sys.argv[1]).resolve(), Path(sys.argv[2]).resolve()))
