"""benchmarks/bad_inputs.py classes each case by what really happened."""

from __future__ import annotations

import importlib.util
from pathlib import Path
from typing import Any

import pytest

import test_bad_inputs as corpus
from test_bad_inputs import Case

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def script() -> Any:
    spec = importlib.util.spec_from_file_location(
        "bad_inputs", ROOT / "benchmarks" / "bad_inputs.py"
    )
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize(
    ("case", "want"),
    [
        (Case("dict", {"evader": {"speed": -1.0}}, "evader.speed"), "clean"),
        (Case("dict", {"evader": {"speed": -1.0}}, "pursuer.x"), "clean, field not named"),
        (Case("dict", {"evader": {"speed": 2.0}}, "evader.speed"), "silently accepted"),
        (Case("no-such-door", None, "x"), "traceback"),
        (Case("set", ["evader.speed=2"], "evader.speed"), "silently accepted"),
        (Case("set", ["evader.speed=-2"], "evader.speed"), "clean"),
        (Case("toml", corpus._sweep(), None), "valid, ran"),
        (Case("with_values", {"evader.speed": 2.0}, None), "valid, ran"),
    ],
    ids=str,
)
def test_each_class_is_recognised(script: Any, case: Case, want: str) -> None:
    assert script.classify(case, corpus, timeout=60.0) == want


def test_a_case_past_its_time_limit_is_a_hang(script: Any) -> None:
    case = Case("toml", corpus._sweep(), None)  # a valid run, given far too little time
    assert script.classify(case, corpus, timeout=0.01) == "hang"


def test_by_class_counts_the_cases_that_meet_their_contract(
    script: Any, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setattr(
        script, "FAULT_CLASSES", (("trig", ("tests/test_trig.py::test_atan2",)), ("none", ()))
    )
    ids = script._collect(("tests/test_trig.py::test_atan2",))
    assert ids and all(i.startswith("tests/test_trig.py::test_atan2") for i in ids)
    assert script.count_by_class(None, 1) == 0
    out = capsys.readouterr().out
    assert f"{len(ids)} cases, {len(ids):>5} clean,    0 not,   0 skipped" in out
    # a case that fails is counted as not clean
    monkeypatch.setattr(script, "_passed", lambda ids, src, workers: (set(ids[1:]), set()))
    assert script.count_by_class(None, 1) == 1
    assert "1 not" in capsys.readouterr().out
