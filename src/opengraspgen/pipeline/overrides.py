"""Named configurations as override files merged over params.yaml (smoke-params.yaml,
params-large.yaml, ...).

An override file holds only the keys it changes, nested as in params.yaml; a key that params.yaml
does not have is an error (an override cannot drift silently when params.yaml changes). Two ways
to use one:

- `make smoke-test` builds a throw-away workspace with the merged params (opengraspgen.pipeline.smoke);
- `python -m opengraspgen.pipeline.overrides exp-run params-large.yaml` writes the overrides into
  params.yaml (round-trip: comments and quotes stay) and runs `dvc exp run -n params-large`, so
  `dvc exp show` lists it next to the default run; `check` only validates.

Why not `dvc exp run -S key=value`: DVC rewrites the whole file and drops the quotes of
`preprocess_mode: "off"`, which PyYAML (YAML 1.1) then reads as the boolean False.
"""

from __future__ import annotations

import io
import subprocess
import sys
from pathlib import Path
from typing import Annotated, Any

import typer
from ruamel.yaml import YAML
from ruamel.yaml.comments import CommentedMap, CommentedSeq

from opengraspgen.config import ParamsError, load_yaml
from opengraspgen.io import write_text

app = typer.Typer(add_completion=False, help=__doc__, no_args_is_help=True)


def deep_merge(base: dict, over: dict, where: str = "") -> dict:
    """`over` merged into a copy of `base`; a key of `over` missing from `base` is a KeyError."""
    out = dict(base)
    for k, v in over.items():
        key = f"{where}.{k}" if where else k
        if k not in base:
            raise KeyError(f"override {key!r} does not exist in params.yaml")
        out[k] = (
            deep_merge(base[k], v, key) if isinstance(v, dict) and isinstance(base[k], dict) else v
        )
    return out


def merged(params: Path, overrides: list[Path]) -> dict:
    """params.yaml with the override files merged on top (later ones win)."""
    raw: dict[str, Any] = load_yaml(params.read_text())
    for o in overrides:
        try:
            raw = deep_merge(raw, load_yaml(o.read_text()) or {})
        except KeyError as e:
            raise ParamsError(f"{o}: {e.args[0]}") from None
    return raw


def apply_text(params_text: str, overrides: list[dict]) -> str:
    """params.yaml's text with the override mappings written into it, round-trip: comments,
    quotes and flow-style lists stay as they are, only the overridden values change."""
    y = YAML()
    y.preserve_quotes = True
    y.width = 4096  # never re-wrap a long comment line
    doc = y.load(params_text)
    for over in overrides:
        _assign(doc, over, "")
    buf = io.StringIO()
    y.dump(doc, buf)
    return buf.getvalue()


def _assign(node: CommentedMap, over: dict, where: str) -> None:
    for k, v in over.items():
        key = f"{where}.{k}" if where else str(k)
        if k not in node:
            raise KeyError(f"override {key!r} does not exist in params.yaml")
        old = node[k]
        if isinstance(v, dict) and isinstance(old, dict):
            _assign(old, v, key)
            continue
        if isinstance(v, list) and isinstance(old, CommentedSeq) and old.fa.flow_style():
            v = CommentedSeq(v)
            v.fa.set_flow_style()
        node[k] = v


def check_file(params: Path, overrides: list[Path]) -> dict:
    """Merge and validate every section with the strict loaders; returns the merged mapping."""
    import tempfile

    import yaml

    from opengraspgen.pipeline.params import load_all

    raw = merged(params, overrides)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / f"{overrides[-1].stem}.merged.yaml"
        path.write_text(yaml.safe_dump(raw, sort_keys=False))
        load_all(path)
    return raw


def _check_or_exit(params: Path, overrides: list[Path]) -> None:
    try:
        check_file(params, overrides)
    except (ParamsError, FileNotFoundError) as e:
        typer.secho(f"error: {e}", fg="red", err=True)
        raise typer.Exit(1) from None


ParamsFile = Annotated[Path, typer.Option(help="The base params file.")]


@app.command()
def check(
    overrides: Annotated[list[Path], typer.Argument(help="Override files, later ones win.")],
    params: ParamsFile = Path("params.yaml"),
) -> None:
    """Merge the override files over params.yaml and validate every section (exit 1 on error)."""
    _check_or_exit(params, overrides)
    typer.echo(f"{', '.join(map(str, overrides))} over {params}: every section valid")


@app.command("exp-run")
def exp_run(
    overrides: Annotated[list[Path], typer.Argument(help="Override files, later ones win.")],
    params: ParamsFile = Path("params.yaml"),
    name: Annotated[
        str, typer.Option(help="Experiment name (default: the last file's stem).")
    ] = "",
    queue: Annotated[bool, typer.Option(help="Queue it (`dvc queue start` runs it).")] = False,
) -> None:
    """Validate, write the overrides into params.yaml (comments and quotes kept) and run
    `dvc exp run -n NAME`. As with `dvc exp run -S`, the workspace keeps the experiment's
    params.yaml afterwards (`git checkout params.yaml` restores the default); with --queue it is
    restored at once, the queued experiment holds the overrides."""
    _check_or_exit(params, overrides)
    original = params.read_text()
    write_text(params, apply_text(original, [load_yaml(o.read_text()) or {} for o in overrides]))
    cmd = [sys.executable, "-m", "dvc", "exp", "run", "-n", name or overrides[-1].stem]
    typer.echo(" ".join(["dvc", *cmd[3:], *(["--queue"] if queue else [])]))
    try:
        rc = subprocess.run(cmd + (["--queue"] if queue else []), check=False).returncode
    finally:
        if queue:
            write_text(params, original)
    raise typer.Exit(rc)


if __name__ == "__main__":
    app()
