"""The wiring of the stage CLIs (and of the experiments): the DAG's paths, each declared once,
output checks before any work, and clean one-line errors.

A stage command names its path parameters and `dag_paths` gives each its option: the path
`dvc.yaml` passes (the default) and the help text, from `DAG_PATHS`:

    @app.command()
    @dag_paths("resimulate")
    def main(params: Path, objects: Path, parts: Path, out: Path, ...) -> None:
"""

from __future__ import annotations

import contextlib
import inspect
import json
import os
import signal
import threading
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Annotated, TypeVar

import typer

# --- the DAG's paths, each declared once ------------------------------------------------------
# Every folder and file the stage CLIs read or write: option name ("stage.option" for a stage's own
# outputs) -> (the path dvc.yaml passes, which is the default; the help text). Inputs are shared by
# every command that reads them. tests/test_dvc_consistency.py holds the defaults to dvc.yaml.
_OFFLINE = ("data/label/shards", "Offline label shards (`label` stage).")
DAG_PATHS: dict[str, tuple[str, str]] = {
    "params": ("params.yaml", "params.yaml to read (one section per stage)."),
    # the stages' inputs
    "objects": ("data/objects", "Output folder of the `objects` stage."),
    "parts": ("data/decompose", "Output folder of the `decompose` stage."),
    "offline": _OFFLINE,
    "shards": _OFFLINE,
    "kappa": ("reports/kappa/kappa.json", "kappa JSON of the `kappa` stage."),
    "generator": ("data/train_generator", "Generator checkpoint (`train_generator` stage)."),
    "grasps": ("data/sample_on_generator/shards", "Unlabelled shards (`sample_on_generator`)."),
    "on_generator": ("data/resimulate/shards", "Re-simulated on-generator shards (`resimulate`)."),
    "disc_on_generator": (
        "data/train_discriminator/on_generator",
        "On-generator discriminator checkpoint.",
    ),
    "disc_offline": ("data/train_discriminator/offline", "Offline-only discriminator checkpoint."),
    # each stage's outputs (the folder it owns; reports; timings, which vary run to run)
    "objects.out": ("data/objects", "Output folder this stage owns: meshes/ and manifest.json."),
    "decompose.out": ("data/decompose", "Output folder this stage owns: parts/ and report.json."),
    "decompose.timings": (
        "reports/decompose/timings.json",
        "Wall seconds and cache hits per object (varies run to run).",
    ),
    "decompose.cache_dir": (
        ".cache/decompose",
        "Decomposition cache (mesh hash + params); delete it to recompute.",
    ),
    "label.out": ("data/label/shards", "Shard folder this stage owns."),
    "label.report": ("data/label/report.json", "Deterministic label report JSON."),
    "label.timings": ("reports/label/timings.json", "Throughput JSON (varies run to run)."),
    "kappa.out": ("reports/kappa/kappa.json", "kappa metrics JSON this stage writes."),
    "train_generator.out": ("data/train_generator", "Checkpoint folder this stage owns."),
    "train_generator.plots": (
        "reports/train_generator/plots",
        "Folder of the loss/validation curves (CSV).",
    ),
    "train_generator.metrics": (
        "reports/train_generator/metrics.json",
        "Final training/validation metrics JSON.",
    ),
    "train_generator.timings": (
        "reports/train_generator/timings.json",
        "Wall-clock timings JSON (varies run to run).",
    ),
    "sample_on_generator.out": ("data/sample_on_generator/shards", "Shard folder this stage owns."),
    "sample_on_generator.report": ("data/sample_on_generator/report.json", "Report JSON."),
    "resimulate.out": ("data/resimulate/shards", "Shard folder this stage owns."),
    "resimulate.report": ("data/resimulate/report.json", "Report JSON."),
    "resimulate.timings": (
        "reports/resimulate/timings.json",
        "Throughput JSON (varies run to run).",
    ),
    "evaluate.metrics": ("reports/evaluate/metrics.json", "Metrics JSON."),
    "evaluate.curves": (
        "reports/evaluate/curves",
        "Folder of precision-coverage curves, one JSON per ranking.",
    ),
}

F = TypeVar("F", bound=Callable)


def _dag_key(name: str, stage: str | None) -> str | None:
    """The `DAG_PATHS` key of the path option `name`: `stage`'s own output first, then the
    shared name; None when the table has neither."""
    for key in (f"{stage}.{name}" if stage else None, name):
        if key in DAG_PATHS:
            return key
    return None


def _option(name: str) -> str:
    """The command-line spelling of a parameter name: `on_generator` -> `--on-generator`."""
    return "--" + name.replace("_", "-")


def dag_option(name: str, stage: str | None = None) -> tuple[object, Path]:
    """(annotation, default) of the path option `name` (of `stage`'s own outputs first)."""
    default, help_text = DAG_PATHS[_dag_key(name, stage)]
    if name == "params":
        option = typer.Option("--params", "-p", help=help_text, dir_okay=False)
    else:
        option = typer.Option(help=help_text)
    return Annotated[Path, option], Path(default)


def dag_paths(stage: str | None = None) -> Callable[[F], F]:
    """Give a command's path parameters (those named in `DAG_PATHS`, declared without a default)
    their typer options: default and help from the table. Put it under `@app.command()`."""

    def wrap(fn: F) -> F:
        sig = inspect.signature(fn, eval_str=True)  # annotations as objects, as typer reads them
        params = []
        for p in sig.parameters.values():
            if _dag_key(p.name, stage) and p.default is inspect.Parameter.empty:
                annotation, default = dag_option(p.name, stage)
                p = p.replace(annotation=annotation, default=default)
            params.append(p)
        fn.__signature__ = sig.replace(parameters=params)
        return fn

    return wrap


# The same options as types, for commands outside the DAG (infer, the experiments).
ParamsOpt = dag_option("params")[0]
ObjectsOpt = dag_option("objects")[0]
ShardsOpt = dag_option("shards")[0]
KappaOpt = dag_option("kappa")[0]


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


def check_outputs(
    folders: dict[str, Path | None] | None = None, files: dict[str, Path | None] | None = None
) -> None:
    """`check_out_dir` for each output folder and `check_out_file` for each output file, keyed by
    option name (`on_generator` -> --on-generator), before any work is done."""
    for name, path in (folders or {}).items():
        check_out_dir(path, _option(name))
    for name, path in (files or {}).items():
        check_out_file(path, _option(name))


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
        option = _option(name)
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
