"""Shared pieces of the stage CLIs: the --params option and clean one-line errors."""

from __future__ import annotations

import contextlib
from pathlib import Path
from typing import Annotated, Iterator

import typer

ParamsOpt = Annotated[
    Path,
    typer.Option("--params", "-p", help="params.yaml to read (one section per stage).", dir_okay=False),
]


@contextlib.contextmanager
def user_errors() -> Iterator[None]:
    """Turn the project's input errors (bad params key, missing file, corrupt shard, bad gripper)
    into a one-line message and exit code 2 instead of a traceback."""
    try:
        yield
    except (ValueError, FileNotFoundError, RuntimeError) as e:
        typer.secho(f"error: {e}", fg=typer.colors.RED, err=True)
        raise typer.Exit(2) from None
