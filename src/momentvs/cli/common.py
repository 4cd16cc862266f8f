"""Pieces every `momentvs` sub-command shares: one-line errors and the sub-app settings."""

from __future__ import annotations

import typer


def fail(problem) -> None:
    """Print ``error: <problem>`` on one line (no traceback) and exit with status 2."""
    typer.echo(f"error: {problem}", err=True)
    raise typer.Exit(code=2)


def sub_app(help: str) -> typer.Typer:
    """A typer sub-app with the project's settings: help without args, plain help text
    (brackets shown literally), no shell-completion options, no pretty tracebacks."""
    return typer.Typer(
        help=help,
        no_args_is_help=True,
        add_completion=False,
        pretty_exceptions_enable=False,
        rich_markup_mode=None,
    )
