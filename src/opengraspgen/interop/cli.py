"""Import ACRONYM / GraspGen grasp data as objects + shards, or export shards as GraspGen JSON.

Errors (missing file, malformed data, bad option) print one line and exit with code 2. One bad
object (unreadable file, missing mesh, a mesh path that leaves --meshes) is a rejected record and
the import goes on; an import in which every object was rejected exits with code 1.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer

from opengraspgen.cli import exit_if_all_failed, user_errors
from opengraspgen.interop.acronym_import import import_acronym
from opengraspgen.interop.graspgen import graspgen_to_shards, parse_offset, shards_to_graspgen
from opengraspgen.objects.build import summary
from opengraspgen.objects.manifest import MANIFEST_NAME, ObjectRecord

app = typer.Typer(add_completion=False, help=__doc__, no_args_is_help=True)

ObjectsOut = Annotated[
    Path, typer.Option("--objects-out", help="Objects folder to write (rewritten).")
]
ShardsOut = Annotated[Path, typer.Option("--shards-out", help="Shard folder to write (rewritten).")]
Meshes = Annotated[
    Path, typer.Option("--meshes", help="Mesh root the grasp files' mesh paths are relative to.")
]
TestFraction = Annotated[
    float, typer.Option("--test-fraction", help="Share of objects hashed into the test split.")
]
Seed = Annotated[int, typer.Option("--seed", help="Seed of the train/test split hash.")]
Gripper = Annotated[str, typer.Option("--gripper", help="Our gripper name recorded in the shards.")]
_OFFSET_HELP = (
    "GraspGen's transform_offset_from_asset_to_graspgen_convention of the gripper: "
    "identity, franka_panda (-90 deg about z) or x,y,z,qx,qy,qz,qw."
)
OffsetIn = Annotated[
    str | None,
    typer.Option(
        "--gripper-offset", help=_OFFSET_HELP + " Default: the file's own, else identity."
    ),
]
OffsetOut = Annotated[
    str | None, typer.Option("--gripper-offset", help=_OFFSET_HELP + " Default: identity.")
]


def _finish(command: str, records: list[ObjectRecord], objects_out: Path) -> None:
    """An import that rejected every object must not look like success (as the stages: exit 1);
    otherwise the one-line summary."""
    exit_if_all_failed(
        command,
        sum(r.ok for r in records),
        {r.id: r.reason for r in records if not r.ok},
        objects_out / MANIFEST_NAME,
    )
    typer.echo(f"{command}: {summary(records)}")


@app.command("acronym")
def acronym_cmd(
    h5: Annotated[list[Path], typer.Argument(help="ACRONYM .h5 grasp files.")],
    meshes: Meshes,
    objects_out: ObjectsOut,
    shards_out: ShardsOut,
    test_fraction: TestFraction = 0.2,
    seed: Seed = 0,
    gripper: Gripper = "franka_panda",
) -> None:
    """Import ACRONYM .h5 files: one object + one shard (FleX labels and motion metrics) each."""
    with user_errors():
        records = import_acronym(h5, meshes, objects_out, shards_out, test_fraction, seed, gripper)
    _finish("acronym", records, objects_out)


@app.command("to-graspgen")
def to_graspgen_cmd(
    shards: Annotated[Path, typer.Option("--shards", help="Shard folder to export.")],
    objects: Annotated[
        Path, typer.Option("--objects", help="Objects folder (manifest) of the shards.")
    ],
    out: Annotated[Path, typer.Option("--out", help="GraspGen folder to write (rewritten).")],
    splits: Annotated[
        str, typer.Option("--splits", help="Our splits to export, comma-separated.")
    ] = "train,test",
    gripper_offset: OffsetOut = None,
) -> None:
    """Export shards as GraspGen JSON (grasp_data/*.json, splits/{train,valid}.txt)."""
    with user_errors():
        offset = parse_offset(gripper_offset) if gripper_offset else None
        result = shards_to_graspgen(
            shards, objects, out, tuple(s for s in splits.split(",") if s), offset
        )
    typer.echo(
        "to-graspgen: "
        + json.dumps(
            {k: v for k, v in result.items() if k != "skipped"}
            | {"skipped": len(result["skipped"])},
            sort_keys=True,
        )
    )


@app.command("from-graspgen")
def from_graspgen_cmd(
    graspgen_dir: Annotated[
        Path, typer.Argument(help="GraspGen folder (grasp JSONs + split files).")
    ],
    meshes: Meshes,
    objects_out: ObjectsOut,
    shards_out: ShardsOut,
    gripper: Gripper = "franka_panda",
    test_fraction: TestFraction = 0.2,
    seed: Seed = 0,
    gripper_offset: OffsetIn = None,
) -> None:
    """Import a GraspGen JSON folder: one object + one shard (success/failure only) per JSON."""
    with user_errors():
        offset = parse_offset(gripper_offset) if gripper_offset else None
        records = graspgen_to_shards(
            graspgen_dir, meshes, objects_out, shards_out, gripper, test_fraction, seed, offset
        )
    _finish("from-graspgen", records, objects_out)


if __name__ == "__main__":
    app()
