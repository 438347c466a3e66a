"""Named configurations as override files merged over params.yaml (smoke-params.yaml,
params-large.yaml, ...).

An override file holds only the keys it changes, nested as in params.yaml; a key that params.yaml
does not have is an error (an override cannot drift silently when params.yaml changes). Two ways
to use one:

- `make smoke-test` builds a throw-away workspace with the merged params (opengraspgen.smoke);
- `python -m opengraspgen.overrides exp-run params-large.yaml` runs a DVC experiment in this
  workspace with every override as a `dvc exp run -S key=value`, so `dvc exp show` lists it next
  to the default run and params.yaml itself is left as it is (`check` only validates).
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path
from typing import Annotated, Any

import typer

from opengraspgen.config import ParamsError, load_yaml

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


def leaves(over: dict, where: str = "") -> list[tuple[str, Any]]:
    """The dotted keys and values an override file sets (a mapping value is descended into)."""
    out = []
    for k, v in over.items():
        key = f"{where}.{k}" if where else str(k)
        out.extend(leaves(v, key) if isinstance(v, dict) else [(key, v)])
    return out


def hydra_value(v: Any) -> str:
    """A value in the override grammar of `dvc exp run -S` (Hydra's): strings quoted."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if v is None:
        return "null"
    if isinstance(v, (int, float)):
        return repr(v)
    if isinstance(v, (list, tuple)):
        return "[" + ",".join(hydra_value(x) for x in v) + "]"
    if isinstance(v, str):
        return "'" + v.replace("\\", "\\\\").replace("'", "\\'") + "'"
    raise TypeError(f"cannot pass {v!r} to dvc exp run -S")


def set_params(over: dict) -> list[str]:
    """`-S key=value` arguments of `dvc exp run` for every leaf of an override mapping."""
    args = []
    for key, v in leaves(over):
        args += ["-S", f"{key}={hydra_value(v)}"]
    return args


def check_file(params: Path, overrides: list[Path]) -> dict:
    """Merge and validate every section with the strict loaders; returns the merged mapping."""
    import tempfile

    import yaml

    from opengraspgen.params import load_all

    raw = merged(params, overrides)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / f"{overrides[-1].stem}.merged.yaml"
        path.write_text(yaml.safe_dump(raw, sort_keys=False))
        load_all(path)
    return raw


ParamsFile = Annotated[Path, typer.Option(help="The base params file.")]


@app.command()
def check(
    overrides: Annotated[list[Path], typer.Argument(help="Override files, later ones win.")],
    params: ParamsFile = Path("params.yaml"),
) -> None:
    """Merge the override files over params.yaml and validate every section (exit 1 on error)."""
    try:
        check_file(params, overrides)
    except (ParamsError, FileNotFoundError) as e:
        typer.secho(f"error: {e}", fg="red", err=True)
        raise typer.Exit(1) from None
    typer.echo(f"{', '.join(map(str, overrides))} over {params}: every section valid")


@app.command("exp-run")
def exp_run(
    overrides: Annotated[list[Path], typer.Argument(help="Override files, later ones win.")],
    params: ParamsFile = Path("params.yaml"),
    name: Annotated[
        str, typer.Option(help="Experiment name (default: the last file's stem).")
    ] = "",
    queue: Annotated[bool, typer.Option(help="Queue it (`dvc queue start` runs it).")] = False,
    dry: Annotated[bool, typer.Option(help="Print the dvc command and stop.")] = False,
) -> None:
    """Validate, then `dvc exp run -n NAME -S key=value ...` with every override."""
    try:
        check_file(params, overrides)
    except (ParamsError, FileNotFoundError) as e:
        typer.secho(f"error: {e}", fg="red", err=True)
        raise typer.Exit(1) from None
    args = []
    for o in overrides:
        args += set_params(load_yaml(o.read_text()) or {})
    cmd = [sys.executable, "-m", "dvc", "exp", "run", "-n", name or overrides[-1].stem]
    cmd += (["--queue"] if queue else []) + args
    typer.echo(" ".join(cmd[1:]))
    if not dry:
        raise typer.Exit(subprocess.run(cmd, check=False).returncode)


if __name__ == "__main__":
    app()
