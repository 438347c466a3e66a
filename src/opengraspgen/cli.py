"""Shared pieces of the stage CLIs: the --params option, output-folder checks and clean one-line
errors."""

from __future__ import annotations

import contextlib
import json
from collections.abc import Iterator
from pathlib import Path
from typing import Annotated

import typer

ParamsOpt = Annotated[
    Path,
    typer.Option(
        "--params", "-p", help="params.yaml to read (one section per stage).", dir_okay=False
    ),
]


# The inputs most stages and benches read, with the paths dvc.yaml gives them as defaults.
ObjectsOpt = Annotated[Path, typer.Option(help="Output folder of the `objects` stage.")]
ShardsOpt = Annotated[Path, typer.Option(help="Offline label shards (`label` stage).")]
KappaOpt = Annotated[Path, typer.Option(help="kappa JSON of the `kappa` stage.")]


def read_kappa(path: Path) -> float:
    """The kappa of the `kappa` stage's JSON; a clear error when it has not run."""
    if not path.is_file():
        raise FileNotFoundError(f"{path}: kappa JSON not found (run the kappa stage)")
    return float(json.loads(path.read_text())["kappa"])


class OptionError(ValueError):
    """A command-line option has an unusable value; the message names the option."""


def fail(message: str, code: int = 2) -> typer.Exit:
    """Print `error: message` (one line, stderr) and return the Exit to raise."""
    typer.secho(f"error: {message}", fg=typer.colors.RED, err=True)
    return typer.Exit(code)


def check_out_dir(path: Path | None, option: str = "--out") -> Path | None:
    """Refuse an output-folder option that names an existing file (or lies under one), before any
    work is done: `--out X is a file, expected a folder`. Missing folders are fine (created later)."""
    if path is None:
        return None
    if path.exists() and not path.is_dir():
        raise OptionError(f"{option} {path} is a file, expected a folder")
    for parent in path.parents:
        if parent.exists():
            if not parent.is_dir():
                raise OptionError(f"{option} {path}: {parent} is a file, expected a folder")
            break
    return path


def exit_if_all_failed(
    stage: str, n_ok: int, failures: dict[str, str], where: Path | None = None
) -> None:
    """A run in which every unit failed must not look like success: print the count and the first
    reasons (the full list is in the report) and exit 1. Nothing to do (n_ok == 0 and no failure)
    is not a failure."""
    if n_ok or not failures:
        return
    first = "; ".join(f"{k}: {v}" for k, v in list(failures.items())[:3])
    more = f" (all reasons: {where})" if where else ""
    raise fail(f"{stage}: every one of {len(failures)} units failed{more}; first: {first}", code=1)


@contextlib.contextmanager
def user_errors() -> Iterator[None]:
    """Turn the project's input errors (bad params key, missing file, corrupt shard or checkpoint,
    bad gripper, bad option) into a one-line message and exit code 2 instead of a traceback."""
    try:
        yield
    except (
        typer.Exit,
        typer.Abort,
    ):  # click's exits are RuntimeErrors: let them through as they are
        raise
    except (ValueError, FileNotFoundError, RuntimeError) as e:
        raise fail(str(e)) from None
    except (
        KeyboardInterrupt
    ) as e:  # Ctrl-C: say what was kept (stages that resume say so), exit 130
        typer.secho(str(e) or "interrupted", fg=typer.colors.YELLOW, err=True)
        raise typer.Exit(130) from None
