"""Progress in a log: plain lines every few seconds where stderr is not a terminal."""

from __future__ import annotations

import io
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from aacas.core.progress import LogProgress, duration, interval, line

LINE = re.compile(
    r"^(?P<label>\w+): (?P<done>[\d,]+)/(?P<total>[\d,]+) episodes done, (?P<pct>\d+) %, "
    r"\d+ (s|min|h) elapsed(, ~[\d.]+ (s|min|h) left)?$"
)


def test_a_line_every_interval_not_on_every_step() -> None:
    now = [0.0]
    out = io.StringIO()
    log = LogProgress(120, "sweep", out, every=5.0, clock=lambda: now[0])
    for _ in range(119):  # one unit a second
        now[0] += 1.0
        log(1)
    assert log.lines == 23  # at 5, 10, ..., 115 s
    now[0] += 1.0
    log(1)
    log.finish()
    lines = out.getvalue().splitlines()
    assert len(lines) == 24
    assert lines[1] == "sweep: 10/120 episodes done, 8 %, 10 s elapsed, ~2 min left"
    assert lines[-1] == "sweep: 120/120 episodes done, 100 %, 2 min elapsed"
    assert all(LINE.match(x) for x in lines)


def test_a_slow_start_does_not_inflate_the_time_left() -> None:
    """A kernel compiling for 60 s before the first unit: the rate counts from that unit."""
    now = [0.0]
    out = io.StringIO()
    log = LogProgress(10, "reach", out, every=5.0, clock=lambda: now[0], unit="tables")
    now[0] = 60.0
    log(1)  # at 60 s: no rate yet, so no estimate
    for _ in range(5):
        now[0] += 1.0
        log(1)
    lines = out.getvalue().splitlines()
    assert lines == [
        "reach: 1/10 tables done, 10 %, 60 s elapsed",
        "reach: 6/10 tables done, 60 %, 65 s elapsed, ~4 s left",
    ]


def test_fractions_of_a_table_to_a_tenth() -> None:
    now = [0.0]
    out = io.StringIO()
    log = LogProgress(2, "U(4.75 s)", out, every=0.0, clock=lambda: now[0], unit="tables")
    log.fractional = True
    for _ in range(4):
        now[0] += 10.0
        log(0.25)
    assert out.getvalue().splitlines()[-1] == (
        "U(4.75 s): 1.0/2 tables done, 50 %, 40 s elapsed, ~40 s left"
    )


def test_nothing_when_nothing_ran() -> None:
    out = io.StringIO()
    log = LogProgress(0, "sweep", out, every=0.0)
    log.finish()
    assert out.getvalue() == ""


def test_durations_and_the_interval(monkeypatch: pytest.MonkeyPatch) -> None:
    assert [duration(s) for s in (35, 89, 300, 7200)] == ["35 s", "89 s", "5 min", "2.0 h"]
    assert line("s", 30, 120, 10.0) == "s: 30/120 episodes done, 25 %, 10 s elapsed, ~30 s left"
    for raw, want in (("2", 2.0), ("0", 0.0), ("x", 5.0), ("-1", 5.0), ("nan", 5.0)):
        monkeypatch.setenv("AACAS_PROGRESS_INTERVAL", raw)
        assert interval() == want


def test_a_sweep_whose_stderr_is_a_pipe_writes_progress_lines(tmp_path: Path) -> None:
    config = tmp_path / "s.toml"
    config.write_text(
        'preset = "paper-v1"\nname = "piped"\n[scenario]\nt_max = 0.3\n'
        '[[axes]]\nfield = "pursuer.x"\nlinspace = [0.0, 20.0, 8]\n'
        '[[axes]]\nfield = "pursuer.y"\nlinspace = [-10.0, 10.0, 8]\n'
    )
    env = {**os.environ, "AACAS_PROGRESS_INTERVAL": "0"}
    cmd = [sys.executable, "-m", "aacas", "sweep", str(config), "--out", str(tmp_path / "s.zarr")]
    cmd += ["--tile-size", "8", "--engine", "numpy", "--workers", "1"]
    r = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=300)
    assert r.returncode == 0, r.stderr
    lines = [ln for ln in r.stderr.splitlines() if LINE.match(ln)]
    assert len(lines) >= 3, r.stderr  # several lines, not one at the end
    done = [int(LINE.match(ln)["done"].replace(",", "")) for ln in lines]  # type: ignore[index]
    assert done == sorted(done) and done[-1] == 64
    assert lines[-1].startswith("piped: 64/64 episodes done, 100 %")
    assert "\r" not in r.stderr and "\x1b[" not in r.stderr  # no bar drawing in a log
