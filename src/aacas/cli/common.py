"""What the commands share: consoles, help, errors, signals, progress, options, tables."""

from __future__ import annotations

import functools
import inspect
import io
import os
import signal
import sys
import time
import tomllib
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Annotated, Any, TypeVar

import typer
from rich.console import Console
from rich.markup import escape
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn
from rich.table import Table
from typer.core import TyperCommand, TyperGroup, TyperOption

try:  # newer typer carries its own copy of click
    from typer._click.exceptions import NoArgsIsHelpError, UsageError
except ImportError:  # pragma: no cover - older typer runs on click itself
    from click.exceptions import NoArgsIsHelpError, UsageError  # type: ignore[assignment]

from aacas.core.atomic import write_file
from aacas.core.errors import AacasError, ConfigError

console = Console(soft_wrap=True)  # a long path stays on one line (logs, copy and paste)
err_console = Console(stderr=True, soft_wrap=True)


F = TypeVar("F", bound=Callable[..., Any])


class _PlainHelp:
    """Help as written: square brackets print (``[scenario]``); a flag shows no value type.

    The help is Rich markup, where ``[word]`` is a style tag and vanishes: every help
    text of the command and its parameters is escaped once, when the command is made.
    Typer shows a flag's type (``<bool>``) as if it took a value: a flag's metavar is
    set empty, which hides it.
    """

    help: str | None
    short_help: str | None
    epilog: str | None
    params: list[Any]

    def _plain_help(self) -> None:
        for owner in (self, *self.params):
            for attr in ("help", "short_help", "epilog"):
                text = getattr(owner, attr, None)
                if text:
                    setattr(owner, attr, escape(_reflow(text)))

    def make_context(self, *args: Any, **kwargs: Any) -> Any:
        """Parse the arguments; a usage error is one line ``error: ...``, exit status 2."""
        with _usage_errors():
            return super().make_context(*args, **kwargs)  # type: ignore[misc]

    def get_params(self, ctx: Any) -> list[Any]:
        params: list[Any] = super().get_params(ctx)  # type: ignore[misc]
        for param in params:
            if isinstance(param, TyperOption) and param.is_flag and param.metavar is None:
                param.metavar = ""
        return params


def _reflow(text: str) -> str:
    """Each paragraph of a help text on one line, for the console to wrap at its width.

    A docstring's line breaks are where its source lines end; printed as they are, a
    console narrower than the source wraps each long line again and leaves a word or
    two alone on a line. A paragraph whose lines start with ``-`` or ``*`` (a list),
    or are indented, keeps its lines.
    """
    paragraphs = inspect.cleandoc(text).split("\n\n")
    out = []
    for p in paragraphs:
        lines = p.splitlines()
        if any(x.lstrip().startswith(("- ", "* ")) or x.startswith(" ") for x in lines):
            out.append(p)
        else:
            out.append(" ".join(" ".join(lines).split()))
    return "\n\n".join(out)


class PlainCommand(_PlainHelp, TyperCommand):
    """A command whose help prints as written (:class:`_PlainHelp`); give it as ``cls``."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._plain_help()


class PlainGroup(_PlainHelp, TyperGroup):
    """A group whose help prints as written (:class:`_PlainHelp`); give it as ``cls``."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._plain_help()

    def resolve_command(self, ctx: Any, args: list[str]) -> Any:
        """The command ``args`` name; an unknown one is one line ``error: ...``, status 2."""
        with _usage_errors():
            return super().resolve_command(ctx, args)


@contextmanager
def _usage_errors() -> Iterator[None]:
    """A usage error as one line ``error: ...`` on stderr, exit status 2, no usage box.

    A bad option value, an unknown option or command, a missing argument.
    """
    try:
        yield
    except UsageError as exc:
        if isinstance(exc, NoArgsIsHelpError):
            raise
        where = exc.ctx.command_path if exc.ctx is not None else "aacas"
        message = " ".join(exc.format_message().split()).rstrip(".")
        err_console.print(
            f"[bold red]error:[/] {escape(message)} (see '{escape(where)} --help')",
            highlight=False,
            soft_wrap=True,
        )
        raise typer.Exit(2) from None


class Terminated(KeyboardInterrupt):
    """SIGTERM, handled like Ctrl-C: stop, keep what is written, exit 143 (128 + 15)."""


def _interrupt_status(exc: KeyboardInterrupt) -> int:
    return 143 if isinstance(exc, Terminated) else 130


def _raise_terminated(signum: int, frame: Any) -> None:
    raise Terminated()


@contextmanager
def _writer_signals() -> Iterator[None]:
    """Signals while a command writes files: SIGTERM acts like Ctrl-C, SIGXFSZ is ignored.

    With SIGXFSZ ignored, a write past ``ulimit -f`` fails with EFBIG (reported in one
    line) instead of killing the process. The previous handlers are restored after.
    """
    saved: dict[int, Any] = {}
    try:
        saved[signal.SIGTERM] = signal.signal(signal.SIGTERM, _raise_terminated)
        if hasattr(signal, "SIGXFSZ"):
            saved[signal.SIGXFSZ] = signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    except ValueError:  # not the main thread: leave the signals alone
        pass
    try:
        yield
    finally:
        for signum, handler in saved.items():
            signal.signal(signum, handler)


def _guarded(fn: F) -> F:
    """Turn user errors into one line on stderr and exit status 2."""

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return fn(*args, **kwargs)
        except AacasError as exc:
            err_console.print(
                f"[bold red]error:[/] {escape(str(exc))}", highlight=False, soft_wrap=True
            )
            raise typer.Exit(2) from None
        except KeyboardInterrupt as exc:
            err_console.print("[bold red]interrupted[/]")
            raise typer.Exit(_interrupt_status(exc)) from None

    return wrapper  # type: ignore[return-value]


def _writes(fn: F) -> F:
    """Run the command under :func:`_writer_signals`."""

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        with _writer_signals():
            return fn(*args, **kwargs)

    return wrapper  # type: ignore[return-value]


@contextmanager
def _progress(
    total: int, label: str, unit: str = "episodes", *, fractional: bool = False
) -> Iterator[Callable[[float], None]]:
    """A progress callback ``advance(k)``: a bar on a terminal, else a line every few seconds.

    ``unit``: what is counted (``episodes``, ``cells``, ``simulations``, ``frames``,
    ``tables``). ``fractional``: ``k`` may be a fraction (a table partly solved), and
    the count is shown to a tenth.
    """
    count = (
        TextColumn("{task.completed:.1f}/{task.total:g}") if fractional else MofNCompleteColumn()
    )
    columns = (
        TextColumn("{task.description}"),
        BarColumn(),
        count,
        TextColumn(unit),
        TimeRemainingColumn(),
    )
    if not err_console.is_terminal:  # a log or a pipe: a plain line every few seconds
        from aacas.core.progress import LogProgress

        log = LogProgress(total, label, sys.stderr, unit=unit, fractional=fractional)
        yield log
        log.finish()
        return
    # No refresh thread: the numpy engine and the outputs fork worker processes,
    # and forking a threaded process is unsafe. The bar redraws when it advances.
    with Progress(*columns, console=err_console, auto_refresh=False) as bar:
        task = bar.add_task(label, total=total)

        last = [0.0]

        def advance(k: float) -> None:
            bar.advance(task, k)
            now = time.monotonic()
            if now - last[0] > 0.1 or bar.finished:  # redraw at most 10 times a second
                last[0] = now
                bar.refresh()

        yield advance


def _process_age() -> float:
    """Seconds since this process started (Linux: from /proc; elsewhere 0)."""
    try:
        start_ticks = int(open("/proc/self/stat").read().rsplit(")", 1)[1].split()[19])
        uptime = float(open("/proc/uptime").read().split()[0])
        return max(0.0, uptime - start_ticks / os.sysconf("SC_CLK_TCK"))
    except (OSError, ValueError, IndexError):
        return 0.0


def _parse_sets(sets: list[str] | None) -> dict[str, Any]:
    values: dict[str, Any] = {}
    for item in sets or []:
        if "=" not in item:
            raise ConfigError(f"--set expects FIELD=VALUE, got {item!r}")
        key, raw = item.split("=", 1)
        if not key.isprintable():
            raise ConfigError(f"--set {item!r}: the field holds a line break or control character")
        if not raw.isprintable():
            raise ConfigError(
                f"--set {key.strip()}={raw!r}: the value holds a line break or control "
                "character; give one FIELD=VALUE per --set"
            )
        try:
            value = tomllib.loads(f"v = {raw}")["v"]
        except tomllib.TOMLDecodeError:
            value = raw
        values[key.strip()] = value
    return values


def _load_scenario(config: Path | None, preset_name: str, sets: list[str] | None) -> Any:
    """``config`` (a scenario file) or the preset, then ``--set``.

    A scenario TOML's ``preset`` names its base; a ``scenario.json`` aacas wrote holds
    every field.
    """
    from aacas.scenario.models import Scenario
    from aacas.scenario.presets import preset
    from aacas.sweeps.sweep import load_config

    data = load_config(config) if config is not None else {}
    base = preset(str(data.pop("preset", preset_name)))
    return Scenario.from_dict(data, base=base).with_values(_parse_sets(sets))


WorkersOption = Annotated[int | None, typer.Option(min=1, help="CPUs to use (default: all).")]


EngineOption = Annotated[
    str,
    typer.Option(help="Simulation engine: auto (numba where it models the game), numpy or numba."),
]


SetOption = Annotated[
    list[str] | None,
    typer.Option("--set", "-s", help="FIELD=VALUE, e.g. pursuer.x=5 (repeatable)."),
]


FORMATS = ("table", "csv", "json")


FormatOption = Annotated[
    str,
    typer.Option(
        "--format",
        help="How to print the rates: table, csv or json (csv and json: data only on stdout).",
    ),
]


ByOption = Annotated[
    list[str] | None,
    typer.Option("--by", help="Axis to break the rates down by (repeatable)."),
]


def _print_fitting(table: Table, narrow: Callable[[], None], width: int | None = None) -> None:
    """``table`` where it fits the console whole, else the ``narrow`` layout.

    ``width``: the width the table needs (default: its natural width, every cell on
    one line). A table is never printed narrower than that, so no header or cell is
    cut short (Rich would end it with an ellipsis).
    """
    if width is None:
        width = console.measure(table, options=console.options.update_width(1_000_000)).maximum
    if width <= console.width:
        console.print(table)
    else:
        narrow()


def _check_format(fmt: str) -> None:
    if fmt not in FORMATS:
        raise ConfigError(f"--format {fmt}: choose from {', '.join(FORMATS)}")


def _load_sweep(config: Path, sets: list[str] | None) -> Any:
    from aacas.sweeps.sweep import SweepConfig

    cfg = SweepConfig.from_toml(config)
    values = _parse_sets(sets)
    return cfg.with_values(values) if values else cfg


def _check_engine(engine: str, scenario: Any = None) -> None:
    """Fail early for an unknown engine or numba on a game it cannot run.

    Says when ``auto`` falls back to numpy, and why.
    """
    from aacas.engines import check_engine_name, choose
    from aacas.scenario.build import build_setup

    check_engine_name(engine)
    if scenario is not None:
        choice = choose(engine, build_setup(scenario))
        if engine == "auto" and choice.reason is not None:
            err_console.print(f"engine: numpy ({choice.reason})", highlight=False, soft_wrap=True)


def _check_sweep_engine(engine: str, config: Any) -> None:
    """:func:`_check_engine` for each group of a sweep's cells; says which engine runs which.

    Prints e.g. ``engine: numba+numpy (numpy for evader_kind = ...: why)`` where ``auto``
    runs some groups (an ``evader.kind`` axis's values) on numpy.
    """
    from aacas.sweeps.sweep import describe_engines, engine_parts

    text = describe_engines(engine_parts(config, engine))
    if engine == "auto" and text is not None:
        err_console.print(text, highlight=False, soft_wrap=True)


def _executor(workers: int | None, dask: str | None, dask_local: int | None, engine: str) -> Any:
    from aacas.core.processes import default_workers
    from aacas.sweeps.executors import DaskExecutor, InProcess, LocalProcesses

    if dask is not None and dask_local is not None:
        raise ConfigError("give --dask or --dask-local, not both")
    if dask is not None or dask_local is not None:
        return DaskExecutor(address=dask, local_workers=dask_local, engine=engine)
    if workers is not None and workers > 1:
        return LocalProcesses(workers, engine)
    return InProcess(engine, default_workers() if workers is None else 1)


#: The formats a figure is written in, by the file's suffix (none: PNG).
IMAGE_FORMATS = ("png", "pdf", "svg")


def check_image(out: Path, option: str = "--out") -> str:
    """The image format of ``out`` by its suffix (none: ``png``), before any work.

    Raises:
        ConfigError: a suffix other than ``.png``, ``.pdf`` or ``.svg``.
    """
    fmt = out.suffix.lstrip(".").lower() or "png"
    if fmt not in IMAGE_FORMATS:
        raise ConfigError(
            f"{option} {out}: cannot write a figure as .{fmt}; use .png, .pdf or .svg"
        )
    return fmt


def _save_figure(fig: Any, out: Path, option: str = "--out", palette: bool = False) -> None:
    """Save ``fig`` by its suffix; ``palette``: a PNG of 256 colours (a third of the size)."""
    fmt = check_image(out, option)
    if palette and fmt == "png":
        write_file(out, lambda tmp: _save_palette_png(fig, tmp), option)
    else:
        write_file(out, lambda tmp: fig.savefig(tmp, dpi=110, format=fmt), option)


def _save_palette_png(fig: Any, path: Path) -> None:
    from PIL import Image

    buffer = io.BytesIO()
    fig.savefig(buffer, dpi=110, format="png")
    buffer.seek(0)
    with Image.open(buffer) as image:
        image.convert("RGB").quantize(colors=256).save(path, format="PNG", optimize=True)


def _run_store(
    store: Any, executor: Any, todo: int, label: str, out: str, unit: str = "episodes"
) -> None:
    """Compute a store's missing tiles; on Ctrl-C or SIGTERM, one line and exit 130/143."""
    if todo == 0:
        return
    interrupted: KeyboardInterrupt | None = None
    with _progress(todo, label, unit) as advance:
        try:
            if executor is not None:
                store.run(executor, progress=advance)
        except KeyboardInterrupt as exc:
            interrupted = exc
    if interrupted is not None:
        left = len(store.missing())
        how = "interrupted by SIGTERM" if isinstance(interrupted, Terminated) else "interrupted"
        err_console.print(
            f"{how}: {store.tiling.count - left} of {store.tiling.count} "
            f"tiles are written to {out}; run the same command to resume",
            soft_wrap=True,
            highlight=False,
        )
        raise typer.Exit(_interrupt_status(interrupted))


def _marks(config: Any, x: str, y: str) -> dict[str, Any] | None:
    """Evader start, goal and collision circle on a map of the pursuer's start position."""
    from aacas.outputs.report import map_marks

    return None if config is None else map_marks(config, x, y)


def _animate(
    scenario: Any,
    traj: Any,
    path: Path,
    title: str,
    option: str = "--gif",
    name: str | None = None,
) -> None:
    from aacas.outputs.replay import animate

    frames = animate(
        scenario,
        traj,
        path,
        title=title,
        option=option,
        name=name,
        progress=lambda n: _progress(n, str(path), "frames"),
    )
    console.print(f"wrote {path} ({frames} frames)", highlight=False)


def _study_workers(workers: int | None) -> int:
    from aacas.core.processes import default_workers

    return default_workers() if workers is None else workers
