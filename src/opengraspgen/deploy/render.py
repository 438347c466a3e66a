"""Command line for `opengraspgen.deploy.figures`: pictures of a labelled shard or of convex parts.

    python -m opengraspgen.deploy.render shard SHARD --objects data/objects --out OUT [--top N | --all]
    python -m opengraspgen.deploy.render decomposition OBJECT_ID --objects ... --parts ... --out ...

(`python -m opengraspgen.deploy.render ...` is the same.) Each writes OUT.png and OUT.html.
A shard picture draws up to 10 held and 10 failed grasps by default (`--top N` for N of each,
`--all` for every grasp). Bad input is reported the project's one way
(`opengraspgen.cli.user_errors`): one `error: ...` line on stderr and exit code 2.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import trimesh
import typer

from opengraspgen.cli import OptionError, user_errors
from opengraspgen.deploy.figures import DEFAULT_SHARD_TOP, decomposition_figure, shard_figure

app = typer.Typer(add_completion=False, no_args_is_help=True, help=__doc__.split("\n")[0])

ObjectsOpt = Annotated[Path, typer.Option("--objects", help="objects stage output (manifest).")]
OutOpt = Annotated[Path, typer.Option("--out", help="output stem: writes OUT.png and OUT.html.")]


def _object_mesh(objects_dir: Path, object_id: str) -> trimesh.Trimesh:
    from opengraspgen.objects.manifest import load_object_mesh, read_manifest

    for record in read_manifest(objects_dir):
        if record.id == object_id:
            return load_object_mesh(objects_dir, record)
    raise ValueError(f"{objects_dir / 'manifest.json'}: no object with id {object_id!r}")


@app.command("shard")
def shard_cmd(
    shard_path: Annotated[Path, typer.Argument(help="a grasp shard (.parquet)")],
    out: OutOpt,
    objects: ObjectsOpt = Path("data/objects"),
    gripper: Annotated[
        str | None, typer.Option("--gripper", help="gripper name or YAML (default: the shard's).")
    ] = None,
    top: Annotated[
        int, typer.Option("--top", help="draw up to N held and N failed grasps (evenly spaced).")
    ] = DEFAULT_SHARD_TOP,
    all_grasps: Annotated[
        bool, typer.Option("--all", help="draw every grasp of the shard (not simulated ones too).")
    ] = False,
) -> None:
    """Held/failed grasps of one shard over its object mesh."""
    from opengraspgen.grippers import GripperParams
    from opengraspgen.shards import read_shard

    with user_errors():
        if top < 1 and not all_grasps:
            raise OptionError(f"--top {top}: must be at least 1 (or pass --all)")
        if not shard_path.is_file():
            raise FileNotFoundError(f"{shard_path}: shard not found")
        table, meta = read_shard(shard_path)
        ids = sorted(set(table.column("object_id").to_pylist()))
        if len(ids) != 1:
            raise ValueError(f"{shard_path}: expected one object id, found {ids[:5]}")
        mesh = _object_mesh(objects, ids[0])
        desc = GripperParams(gripper or meta.gripper).load()
        png, html = shard_figure(out, shard_path, mesh, desc, top=None if all_grasps else top)
    typer.echo(f"wrote {png} and {html}")


@app.command("decomposition")
def decomposition_cmd(
    object_id: Annotated[str, typer.Argument(help="object id from the manifest")],
    out: OutOpt,
    objects: ObjectsOpt = Path("data/objects"),
    parts_dir: Annotated[
        Path, typer.Option("--parts", help="decompose stage output (holding parts/).")
    ] = Path("data/decompose"),
) -> None:
    """Convex parts of one object, one colour each, over its mesh."""
    from opengraspgen.parts.format import load_parts

    with user_errors():
        parts = load_parts(parts_dir, object_id)
        mesh = _object_mesh(objects, object_id)
        png, html = decomposition_figure(out, parts, mesh, title=f"{object_id}: {len(parts)} parts")
    typer.echo(f"wrote {png} and {html}")


if __name__ == "__main__":
    app()
