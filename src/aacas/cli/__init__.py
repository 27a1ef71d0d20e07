"""The ``aacas`` command line: reproduce the paper, simulate an episode, run a sweep.

The commands are in this package's modules (:mod:`~aacas.cli.run`, :mod:`~aacas.cli.sweep`,
:mod:`~aacas.cli.falsify`, :mod:`~aacas.cli.summary`, :mod:`~aacas.cli.plot`,
:mod:`~aacas.cli.fields`, :mod:`~aacas.cli.report`, :mod:`~aacas.cli.reach`,
:mod:`~aacas.cli.study`, :mod:`~aacas.cli.export`), what they share in
:mod:`~aacas.cli.common`; ``app`` registers them in the order ``aacas --help`` lists them,
each with :class:`~aacas.cli.common.PlainCommand` (help printed as written, flags shown as
flags).
"""

from __future__ import annotations

import os
import sys
from typing import Annotated

import typer

from aacas.cli import (
    estimate,
    export,
    falsify,
    fields,
    plot,
    reach,
    report,
    run,
    study,
    summary,
    sweep,
)
from aacas.cli.common import PlainCommand, PlainGroup, console

app = typer.Typer(
    cls=PlainGroup,
    add_completion=False,
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    help="Safety analysis for the AACAS detect-and-avoid planner.",
)


def _show_version(value: bool) -> None:
    if value:
        from aacas.core.version import __version__

        console.print(f"aacas {__version__}", highlight=False)
        raise typer.Exit()


@app.callback()
def _root(
    version: Annotated[
        bool,
        typer.Option(
            "--version", callback=_show_version, is_eager=True, help="Print the version and exit."
        ),
    ] = False,
) -> None:
    """Safety analysis for the AACAS detect-and-avoid planner."""


app.command(cls=PlainCommand)(run.reproduce)
app.command(cls=PlainCommand)(run.simulate)
app.command(cls=PlainCommand)(sweep.sweep)
app.command("falsify", cls=PlainCommand)(falsify.falsify_command)
app.command(cls=PlainCommand)(sweep.verify)
app.command(cls=PlainCommand)(summary.summary)
app.command(cls=PlainCommand)(plot.plot)
app.command("fields-plot", cls=PlainCommand)(plot.fields_plot)
app.command("list-fields", cls=PlainCommand)(fields.list_fields)
app.command("fields", cls=PlainCommand, hidden=True, help="Alias of 'list-fields'.")(
    fields.list_fields
)
app.command(cls=PlainCommand)(report.report)
app.command(cls=PlainCommand)(report.replay)
app.command(cls=PlainCommand)(export.export)
app.command(cls=PlainCommand)(export.trajectories)
app.command(cls=PlainCommand)(reach.reach)
app.command(cls=PlainCommand)(estimate.estimate)
app.add_typer(study.study_app, name="study")


def main() -> None:
    """Entry point of the ``aacas`` command.

    Ends the process without the interpreter's teardown (freeing every object of
    numpy, xarray, matplotlib and numba takes about 0.4 s): every command has closed
    its files and processes by the time it returns.
    """
    code: int | str | None = 0
    try:
        app()
    except SystemExit as e:
        code = e.code
    sys.stdout.flush()
    sys.stderr.flush()
    if isinstance(code, str):
        print(code, file=sys.stderr)
        code = 1
    os._exit(code or 0)


if __name__ == "__main__":
    main()
