"""Shared pieces of the stage CLIs: the --params option, output-folder checks and clean one-line
errors."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import threading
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
    """Refuse an output-folder option before any work is done when the stage could not write
    there: it names an existing file (or lies under one), or the folder (or its first existing
    parent) is not writable (`--out X: not writable (read-only ...)`). Missing folders are fine
    (created later)."""
    if path is None:
        return None
    if path.exists() and not path.is_dir():
        raise OptionError(f"{option} {path} is a file, expected a folder")
    _check_writable(path, option, path)
    return path


def check_out_file(path: Path | None, option: str) -> Path | None:
    """The same for an output-file option (a report, metrics or timings JSON): it must not be a
    folder, and its folder must be writable, so a long run never ends on `Permission denied`."""
    if path is None:
        return None
    if path.is_dir():
        raise OptionError(f"{option} {path} is a folder, expected a file")
    _check_writable(path.parent, option, path)
    if path.exists() and not os.access(path, os.W_OK):
        raise OptionError(f"{option} {path}: not writable")
    return path


def _check_writable(folder: Path, option: str, path: Path) -> None:
    """The first existing folder at or above `folder` must be a writable folder."""
    for p in (folder, *folder.parents):
        if p.exists():
            if not p.is_dir():
                raise OptionError(f"{option} {path}: {p} is a file, expected a folder")
            if not os.access(p, os.W_OK | os.X_OK):
                raise OptionError(f"{option} {path}: {p} is not writable (read-only?)")
            return


def check_inputs(**folders: Path | None) -> None:
    """Each named input folder (keyword = option name, `on_generator` -> --on-generator) exists,
    checked before a stage resets or trains anything: `--shards X: not found`."""
    for name, path in folders.items():
        if path is None:
            continue
        option = "--" + name.replace("_", "-")
        if not path.exists():
            raise FileNotFoundError(f"{option} {path}: not found (run the stage that makes it)")
        if not path.is_dir():
            raise OptionError(f"{option} {path} is a file, expected a folder")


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


def os_error_line(e: OSError) -> str:
    """One line for an OSError, naming the path: `data/x: No space left on device`."""
    where = e.filename if e.filename is not None else ""
    what = e.strerror or str(e) or type(e).__name__
    return f"{where}: {what}" if where else what


class _Terminated(KeyboardInterrupt):
    """SIGTERM (a `kill`, a scheduler's stop): handled like Ctrl-C, so the stage stops its workers
    and says what it kept; the exit code is 143, as for a process the signal ended."""


def _on_sigterm(signum, frame) -> None:
    raise _Terminated()


@contextlib.contextmanager
def user_errors() -> Iterator[None]:
    """Turn the project's input errors (bad params key, missing file, corrupt shard or checkpoint,
    bad gripper, bad option) into a one-line message and exit code 2 instead of a traceback; an
    OSError of the machine (full disk, read-only or vanished folder) into one line naming the path
    and exit code 1. Ctrl-C exits 130 and SIGTERM 143, both after the stage's line saying what it
    kept."""
    main_thread = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, _on_sigterm) if main_thread else None
    try:
        yield
    except (
        typer.Exit,
        typer.Abort,
    ):  # click's exits are RuntimeErrors: let them through as they are
        raise
    except (ValueError, FileNotFoundError, RuntimeError) as e:
        raise fail(str(e)) from None
    except OSError as e:  # the disk or the folder, not the input: exit 1 like a failed run
        raise fail(os_error_line(e), code=1) from None
    except MemoryError:
        raise fail("out of memory (the input is too large for this machine)", code=1) from None
    except KeyboardInterrupt as e:  # Ctrl-C / SIGTERM: say what was kept (resuming stages say so)
        terminated = isinstance(e, _Terminated) or isinstance(e.__context__, _Terminated)
        message = str(e) or "interrupted"
        typer.secho(
            message + (" (SIGTERM)" if terminated else ""), fg=typer.colors.YELLOW, err=True
        )
        raise typer.Exit(143 if terminated else 130) from None
    finally:
        if main_thread:
            signal.signal(signal.SIGTERM, previous)
