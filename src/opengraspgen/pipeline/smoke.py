"""`make smoke-test`: run the real DVC pipeline on tiny params in a throw-away workspace.

The workspace gets a copy of `dvc.yaml`, `launch.yaml` (or `--launch`'s launcher), `stages/` and
`src/` (so DVC can hash the code deps) and a `params.yaml` made of the repo's params with the
overrides file merged on top (an override key that does not exist in params.yaml is an error, so
the smoke params cannot drift silently).
It runs `dvc repro`, checks that every declared metric exists, and prints the wall time.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Annotated, Any

import typer
import yaml

from opengraspgen.config import load_yaml
from opengraspgen.pipeline.overrides import deep_merge

app = typer.Typer(add_completion=False, help=__doc__)


def make_workspace(
    repo: Path,
    overrides: Path | list[Path],
    workdir: Path,
    scm: bool = False,
    launch: str | None = None,
) -> Path:
    """Copy the pipeline into workdir with merged params and initialise DVC there; with `scm`,
    as a git repository with one commit (what `dvc exp` needs), else with `dvc init --no-scm`.
    `launch` replaces launch.yaml's `train` (how the training stages start, e.g. torchrun)."""
    for name in ("dvc.yaml", "launch.yaml"):
        shutil.copy2(repo / name, workdir / name)
    if launch is not None:
        (workdir / "launch.yaml").write_text(yaml.safe_dump({"launch": {"train": launch}}))
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", "*.egg-info")
    for d in ("stages", "src"):
        shutil.copytree(repo / d, workdir / d, ignore=ignore)
    params: dict[str, Any] = load_yaml((repo / "params.yaml").read_text())
    for o in [overrides] if isinstance(overrides, Path) else overrides:  # later files win
        params = deep_merge(params, load_yaml(o.read_text()) or {})
    (workdir / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False))
    env = _env(workdir)
    if scm:
        subprocess.run(["git", "init", "-q"], cwd=workdir, check=True, env=env)
        (workdir / ".gitignore").write_text("__pycache__/\n*.pyc\n")
        subprocess.run([*DVC, "init", "-q"], cwd=workdir, check=True, env=env)
    else:
        subprocess.run([*DVC, "init", "--no-scm", "-q"], cwd=workdir, check=True, env=env)
    subprocess.run([*DVC, "config", "core.analytics", "false"], cwd=workdir, check=True, env=env)
    if scm:
        git = ["git", "-c", "user.name=opengraspgen", "-c", "user.email=opengraspgen@localhost"]
        subprocess.run(["git", "add", "-A"], cwd=workdir, check=True, env=env)
        subprocess.run([*git, "commit", "-q", "-m", "pipeline"], cwd=workdir, check=True, env=env)
    return workdir


# DVC of this interpreter, and this interpreter's bin/ first on PATH so that the stages' `python`
# is the one with the project installed, even when the venv is not activated (as under make/CI).
DVC = [sys.executable, "-m", "dvc"]


def _env(workdir: Path) -> dict[str, str]:
    bindir = str(Path(sys.executable).parent)
    return {
        **os.environ,
        "PATH": bindir + os.pathsep + os.environ.get("PATH", ""),
        "PYTHONPATH": str(workdir),
        "DVC_NO_ANALYTICS": "1",
    }


def declared_metrics(workdir: Path) -> list[Path]:
    dvc = yaml.safe_load((workdir / "dvc.yaml").read_text())
    paths = []
    for stage in dvc["stages"].values():
        for m in stage.get("metrics", []):
            paths.append(workdir / (next(iter(m)) if isinstance(m, dict) else m))
    return paths


@app.command()
def main(
    repo: Annotated[
        Path, typer.Option(help="Repository root (holds dvc.yaml, params.yaml).")
    ] = Path("."),
    overrides: Annotated[
        list[Path],
        typer.Option(
            help="YAML merged over params.yaml; repeat it to merge several, later ones win."
        ),
    ] = [Path("smoke-params.yaml")],  # noqa: B006 - typer reads the default, never mutates it
    keep: Annotated[bool, typer.Option(help="Keep the workspace and print its path.")] = False,
    launch: Annotated[
        str | None,
        typer.Option(
            help="How the training stages start, instead of launch.yaml's (e.g. 'torchrun "
            "--standalone --nproc_per_node=2' for DDP)."
        ),
    ] = None,
) -> None:
    """Run `dvc repro` of the whole DAG on tiny params in a temporary workspace.

    Example, the suction gripper: python -m opengraspgen.pipeline.smoke --overrides smoke-params.yaml
    --overrides smoke-suction.yaml"""
    repo = repo.resolve()
    workdir = Path(tempfile.mkdtemp(prefix="opengraspgen-smoke-"))
    try:
        make_workspace(
            repo, [o if o.is_absolute() else repo / o for o in overrides], workdir, launch=launch
        )
        env = _env(workdir)
        t0 = time.perf_counter()
        proc = subprocess.run([*DVC, "repro"], cwd=workdir, env=env, check=False)
        wall = time.perf_counter() - t0
        if proc.returncode != 0:
            typer.secho(
                f"smoke-test: dvc repro failed (workspace kept at {workdir})", fg="red", err=True
            )
            keep = True
            raise typer.Exit(1)
        missing = [
            str(p.relative_to(workdir)) for p in declared_metrics(workdir) if not p.is_file()
        ]
        if missing:
            keep = True
            typer.secho(
                f"smoke-test: metrics not written: {missing} ({workdir})", fg="red", err=True
            )
            raise typer.Exit(1)
        shown = subprocess.run(
            [*DVC, "metrics", "show", "--json"],
            cwd=workdir,
            env=env,
            check=True,
            capture_output=True,
            text=True,
        )
        json.loads(shown.stdout)  # `dvc metrics show` reads every metrics file
        subprocess.run(
            [*DVC, "plots", "show", "-o", str(workdir / "plots")],
            cwd=workdir,
            env=env,
            check=True,
            capture_output=True,
        )
        if not (workdir / "plots" / "index.html").is_file():
            keep = True
            typer.secho(
                f"smoke-test: `dvc plots show` wrote no index.html ({workdir})", fg="red", err=True
            )
            raise typer.Exit(1)
        ev = workdir / "reports/evaluate/metrics.json"
        if ev.is_file():
            m = json.loads(ev.read_text())
            heads = (
                "auc/on_generator",
                "auc/offline",
                "auc/no_discriminator",
                "precision_top10/on_generator",
            )
            typer.echo(
                "smoke-test (tiny models, numbers not meaningful): "
                + ", ".join(f"{k} {m.get(k)}" for k in heads)
            )
        timings = workdir / "reports/train_generator/timings.json"
        if timings.is_file():  # git-ignored, not declared: written by every run of the stage
            n = json.loads(timings.read_text()).get("processes")
            typer.echo(f"smoke-test: the generator trained in {n} process(es)")
        typer.echo(
            f"smoke-test: whole DAG OK in {wall:.1f} s (dvc metrics show + dvc plots show OK)"
        )
    finally:
        if keep:
            typer.echo(f"workspace: {workdir}")
        else:
            shutil.rmtree(workdir, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(app())
