"""The command line's text at 80 columns and in a pipe: nothing cut, lost or garbled.

Every field name ``list-fields`` prints, every header and cell of a table, every
bracketed word of a help text prints whole; flags show no value placeholder.
"""

from __future__ import annotations

import csv
import io
import json
import os
import re
import typing
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
import typer
import typer.main
from typer.testing import CliRunner

from aacas.cli import app
from aacas.cli.common import console, err_console
from aacas.scenario.fields import scenario_fields
from aacas.scenario.models import Scenario
from aacas.scenario.presets import preset
from aacas.sweeps.sweep import load_toml

runner = CliRunner()
NARROW = {"COLUMNS": "80"}

SEVERAL_PURSUERS = """
preset = "paper-v1"
[evader.filter]
kind = "hocbf_distance"
[[pursuers]]
x = 8.0
[[pursuers]]
kind = "pure_pursuit"
x = 12.0
[[pursuers]]
kind = "pn"
y = 5.0
"""


def _scenario(config: Path) -> Scenario:
    """The scenario of a config as ``simulate`` reads it (a preset, then the tables)."""
    data = load_toml(config)
    return Scenario.from_dict(data, base=preset(str(data.pop("preset", "paper-v1"))))


def _whole(word: str, text: str) -> bool:
    """``word`` in ``text`` with no name character either side (a path's ``.[]`` count)."""
    return re.search(rf"(?<![\w.\[\]]){re.escape(word)}(?![\w.\[\]])", text) is not None


@pytest.fixture(autouse=True)
def _width(monkeypatch: pytest.MonkeyPatch) -> None:
    """The consoles read COLUMNS when they are made: let each command read it anew."""
    for c in (console, err_console):
        monkeypatch.setattr(c, "_width", None)
        monkeypatch.setattr(c, "_environ", os.environ)


def _invoke(args: list[str], **env: str) -> str:
    r = runner.invoke(app, args, env={**NARROW, **env})
    assert r.exit_code == 0, r.output
    return r.stdout


def test_list_fields_prints_every_name_whole_at_80_columns() -> None:
    out = _invoke(["list-fields"])
    paths = [spec.path for spec in scenario_fields(Scenario())]
    assert "evader.refresh_last_close" in paths and "pursuers[0].aim_lead" in paths
    missing = [p for p in paths if not _whole(p, out)]
    assert not missing, out
    assert "…" not in out, out
    for spec in scenario_fields(Scenario()):
        assert spec.description.split("(")[0].split()[0] in out


def test_list_fields_of_a_config_with_several_pursuers(tmp_path: Path) -> None:
    cfg = tmp_path / "three.toml"
    cfg.write_text(SEVERAL_PURSUERS)
    scenario = _scenario(cfg)
    specs = scenario_fields(scenario)
    assert any(s.path == "pursuers[2].kind" for s in specs)
    for args in (["list-fields", str(cfg)], ["list-fields", str(cfg), "--set", "dt=0.02"]):
        out = _invoke(args)
        missing = [s.path for s in specs if not _whole(s.path, out)]
        assert not missing, out
        assert "…" not in out
    assert _whole("0.02", _invoke(["list-fields", str(cfg), "--set", "dt=0.02"]))


@pytest.mark.parametrize("width", ["40", "80", "120", "250"])
def test_list_fields_names_and_kinds_whole_at_any_width(width: str) -> None:
    out = _invoke(["list-fields", "--filter", "hocbf_distance"], COLUMNS=width)
    specs = scenario_fields(Scenario().with_values({"evader.filter": {"kind": "hocbf_distance"}}))
    assert not [s.path for s in specs if not _whole(s.path, out)], out
    for kind in ("collision_course", "turn_sequence", "hj_optimal", "lead_point"):
        assert _whole(kind, out), out
    assert "…" not in out


def test_list_fields_table_has_a_description_column() -> None:
    out = _invoke(["list-fields"], COLUMNS="250")
    header = next(line for line in out.splitlines() if line.strip().startswith("field"))
    assert header.split()[-1] == "description", out
    row = next(line for line in out.splitlines() if line.strip().startswith("evader.speed "))
    assert "constant speed (m/s)" in row and "[0.001, 1000]" in row


def _records_by_path(fmt: str, args: list[str]) -> list[dict[str, Any]]:
    out = _invoke(["list-fields", "--format", fmt, *args])
    if fmt == "json":
        return list(json.loads(out))
    return list(csv.DictReader(io.StringIO(out)))


@pytest.mark.parametrize("fmt", ["csv", "json"])
def test_list_fields_machine_formats(fmt: str, tmp_path: Path) -> None:
    cfg = tmp_path / "three.toml"
    cfg.write_text(SEVERAL_PURSUERS)
    for args, scenario in (([], Scenario()), ([str(cfg)], _scenario(cfg))):
        specs = scenario_fields(scenario)
        records = _records_by_path(fmt, args)
        assert [r["path"] for r in records] == [s.path for s in specs]
        keys = {"path", "value", "per_episode", "categorical", "bounds", "description"}
        assert all(keys <= set(r) for r in records)
        by_path = {r["path"]: r for r in records}
        speed, kind = by_path["evader.speed"], by_path["pursuers[0].kind"]
        assert speed["description"] == "constant speed (m/s)"
        assert speed["bounds"] == "[0.001, 1000]"
        if fmt == "json":
            assert speed["value"] == 4.0 and speed["per_episode"] is True
            assert kind["value"] == "lead_point" and kind["categorical"] is True
            assert kind["per_episode"] is False and kind["bounds"] is None
        else:
            assert json.loads(speed["value"]) == 4.0 and speed["per_episode"] == "true"
            assert json.loads(kind["value"]) == "lead_point" and kind["categorical"] == "true"
            assert kind["per_episode"] == "false" and kind["bounds"] == ""


def test_list_fields_rejects_an_unknown_format() -> None:
    r = runner.invoke(app, ["list-fields", "--format", "xml"])
    assert r.exit_code == 2 and "--format xml" in r.output


def _commands(group: Any, path: tuple[str, ...] = ()) -> Iterator[tuple[tuple[str, ...], Any]]:
    """Every (sub)command of the click tree, by its words on the command line."""
    yield path, group
    for name, command in getattr(group, "commands", {}).items():
        yield from _commands(command, (*path, name))


COMMANDS = [path for path, _ in _commands(typer.main.get_command(app))]


def _help(path: tuple[str, ...]) -> str:
    return _invoke([*path, "--help"])


@pytest.mark.parametrize("path", COMMANDS, ids=" ".join)
def test_help_is_never_cut_and_shows_flags_as_flags(path: tuple[str, ...]) -> None:
    out = _help(path)
    assert "…" not in out, out
    assert all(len(line) <= 80 for line in out.splitlines()), out
    assert "<bool>" not in out and "BOOLEAN" not in out, out


@pytest.mark.parametrize("path", COMMANDS, ids=" ".join)
def test_help_paragraphs_fill_their_lines(path: tuple[str, ...]) -> None:
    """A description's lines are filled to the width: no word or two left on a line
    mid-paragraph (the source's line breaks printed as they are, then wrapped again)."""
    out = _help(path)
    description = out.split("╭")[0].split("Usage:")[-1].splitlines()[1:]
    paragraph: list[str] = []
    for line in [*description, ""]:
        text = line.strip()
        if text:
            paragraph.append(text)
            continue
        for inner in paragraph[:-1]:
            assert len(inner) >= 50, f"a short line mid-paragraph: {inner!r}\n{out}"
        paragraph = []


def _source_texts(typer_app: typer.Typer, path: tuple[str, ...] = ()) -> Iterator[Any]:
    """(command words, help text as written in the source) of every command and option."""
    for info in typer_app.registered_commands:
        fn: Callable[..., Any] = info.callback  # type: ignore[assignment]
        words = (*path, info.name or typer.main.get_command_name(fn.__name__))
        yield words, info.help or fn.__doc__ or ""
        for hint in typing.get_type_hints(fn, include_extras=True).values():
            for meta in getattr(hint, "__metadata__", ()):
                if getattr(meta, "help", None):
                    yield words, meta.help
    for group in typer_app.registered_groups:
        assert group.typer_instance is not None and group.name is not None
        yield from _source_texts(group.typer_instance, (*path, group.name))


BRACKETED = sorted(
    {
        (words, word)
        for words, text in _source_texts(app)
        for word in re.findall(r"\S*\[\S*\]\S*", text)
    }
)


def test_the_source_help_has_bracketed_words() -> None:
    found = {(" ".join(w), word) for w, word in BRACKETED}
    for expected in [
        ("sweep", "[scenario],"),
        ("sweep", "[[axes]]."),
        ("falsify", "[falsify]"),
        ("study worst-case", "[reach]"),
    ]:
        assert expected in found, found


@pytest.mark.parametrize(
    ("words", "word"), BRACKETED, ids=lambda v: " ".join(v) if isinstance(v, tuple) else v
)
def test_help_keeps_bracketed_words(words: tuple[str, ...], word: str) -> None:
    out = _help(words)
    assert word in out.replace("│", " ").split(), out


def test_flags_take_no_value() -> None:
    falsify_help = _help(("falsify",))
    line = next(line for line in falsify_help.splitlines() if "--grid " in line)
    assert "<" not in line.split("One search")[0], falsify_help
    plot_help = _help(("plot",))
    line = next(line for line in plot_help.splitlines() if "--y-down" in line)
    assert "<" not in line.split("The paper")[0], plot_help


def test_flag_spellings_still_parse(tmp_path: Path) -> None:
    missing, store = str(tmp_path / "none.toml"), str(tmp_path / "none.nc")
    for args in (
        ["falsify", missing, "--grid"],
        ["plot", store, "--x", "pursuer_x", "--y", "pursuer_y", "--y-down"],
        ["verify", missing, "--repair"],
        ["verify", missing, "--no-repair"],
    ):
        r = runner.invoke(app, args)
        assert r.exit_code == 2 and args[1] in r.output, (args, r.output)
        assert "Usage" not in r.output and "option" not in r.output.lower(), r.output
    r = runner.invoke(app, ["reproduce", "--no-figures", "--engine", "jax"])
    assert r.exit_code == 2 and "unknown engine 'jax'" in r.output, r.output
    r = runner.invoke(app, ["reproduce", "--figures", "--engine", "jax"])
    assert r.exit_code == 2 and "unknown engine 'jax'" in r.output, r.output


def _fake_reproduction(monkeypatch: pytest.MonkeyPatch) -> None:
    from aacas.outputs import reproduce as module
    from aacas.outputs.reproduce import Reproduction, Row

    rows = [
        Row(test, case, 12.34, 12.34, 100, 2300, 100, 0)
        for test in ("position", "velocity")
        for case in ("original", "radius", "convergence", "both")
    ]
    rows += [Row("restricted", f"u_max={u:g}", 50.0, 50.0, 0, 0, 0, None) for u in (1, 2, 4, 6)]

    def fake(out: Path, **kwargs: Any) -> Reproduction:
        return Reproduction(datasets={}, rows=rows, timings={"simulation": 1.0})

    monkeypatch.setattr(module, "reproduce", fake)
    monkeypatch.setattr(module, "sweeps", list)
    monkeypatch.setattr(module, "episode_steps", lambda datasets: 1_000_000)


@pytest.mark.parametrize("width", ["80", "60", "200"])
def test_table_one_headers_and_cells_whole(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path, width: str
) -> None:
    _fake_reproduction(monkeypatch)
    out = _invoke(["reproduce", "--out", str(tmp_path), "--no-figures"], COLUMNS=width)
    assert "…" not in out, out
    if width != "60":  # a table at 80 columns and wider; at 60, a line a row
        for word in ("test", "case", "ours", "paper", "diff", "(pp)", "time-outs", "figure"):
            assert _whole(word, out), out
    for word in ("position", "velocity", "restricted", "convergence", "u_max=6", "n/a"):
        assert _whole(word, out), out
    if width != "60":
        table = out.split("episode-steps")[0]
        assert all(len(line) <= int(width) for line in table.splitlines()), out
