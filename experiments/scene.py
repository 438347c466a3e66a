"""`make bench-scene`: the trained models on objects resting on a table, with the table in the
collision check (`infer --scene`, opengraspgen.deploy.scene) -> reports/bench/scene.json.

Each test-split object is set on a table top (z = 0) in its most probable stable pose
(`trimesh.poses.compute_stable_poses`). The robot sees the object's surface less the face it
stands on (a complete cloud without the points within 3 mm of the table) and a 0.6 m square of
table around it (5 mm grid); both get the clouds' depth noise (1.5 mm, along z for the table).
`GraspPredictor.predict` runs as `make infer` does (200 samples, the cloud filter, top 100),
once without and once with the scene (then, as `infer --scene`, up to 6 tries until 10 grasps
survive it; its sampling steered clear of the scene at the last reverse steps, and once more
without that steering, the retries alone). Per object: the grasps returned, those whose open gripper
reaches below the table top (any box corner below z = 0), and the lowest corner; overall the
bar's two numbers: every object >= 10 grasps, none below the table.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import numpy as np
import trimesh
import typer

from opengraspgen.cli import dag_paths, user_errors
from opengraspgen.config import load_sections
from opengraspgen.deploy import options as opt
from opengraspgen.deploy.cloud_filter import DEFAULT as FILTER_DEFAULT
from opengraspgen.deploy.infer import tries_for
from opengraspgen.deploy.predictor import GraspPredictor
from opengraspgen.deploy.scene import DEFAULT as SCENE_DEFAULT
from opengraspgen.evaluation.table import CONTACT, lowest_reach, stable_pose, table_grid
from opengraspgen.grippers import GripperDescription
from opengraspgen.io import write_json
from opengraspgen.objects.manifest import load_object_mesh, read_manifest
from opengraspgen.pointcloud import CloudParams, complete_cloud

app = typer.Typer(add_completion=False, help=__doc__)


def on_table(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    """The mesh in its most probable stable pose, standing on z = 0, centred over the origin."""
    m = mesh.copy()
    m.apply_transform(stable_pose(mesh))
    return m


def lowest_corner(poses: np.ndarray, gripper: GripperDescription) -> np.ndarray:
    """(G,) the lowest z of any corner of the open gripper's collision boxes (poses in the
    table's frame)."""
    return lowest_reach(poses, np.eye(4), gripper, approach=0.0)


def run_object(pred, mesh, gripper, clouds: CloudParams, seed: int) -> dict:
    rng = np.random.default_rng(seed)
    m = on_table(mesh)
    pts = complete_cloud(m, 4 * pred.num_points, rng)
    pts = pts[pts[:, 2] > CONTACT]
    pts = pts + rng.normal(0.0, clouds.depth_noise, pts.shape).astype(np.float32)
    table = table_grid(rng, clouds.depth_noise).astype(np.float32)
    row = {}
    with_scene = (table, gripper, SCENE_DEFAULT)
    for name, scene, guide in (
        ("object_only", None, None),
        ("with_scene", with_scene, None),  # as infer --scene: guided (SCENE_GUIDE_STEPS)
        ("with_scene_unguided", with_scene, 0),  # the retries alone
    ):
        tries = tries_for(scene)  # as infer
        p, n = pred.predict_tries(
            pts,
            *tries,
            seed=seed,
            n_samples=200,
            top_k=100,
            cloud_filter=(gripper, FILTER_DEFAULT),
            scene=scene,
            guide_steps=guide,
        )
        low = lowest_corner(p.poses, gripper)
        row[name] = {
            "grasps": len(p.poses),
            "below_table": int((low < 0).sum()),
            "lowest_corner_m": round(float(low.min()), 4) if len(low) else None,
            "scene_dropped": p.scene_dropped,
            "tries": n,
        }
    return row


@app.command()
@dag_paths()
def main(
    params: Path,
    objects: Path,
    generator: opt.GeneratorOpt = opt.GENERATOR,
    discriminator: opt.DiscriminatorOpt = opt.DISCRIMINATOR,
    out: Annotated[Path, typer.Option(help="Report JSON.")] = Path("reports/bench/scene.json"),
    seed: Annotated[int, typer.Option(help="Seed of the clouds and the sampling.")] = 0,
) -> None:
    """Infer on the test objects resting on a table, without and with the table in the check."""
    with user_errors():
        clouds = load_sections(params, clouds=CloudParams).clouds
        pred = GraspPredictor.load(generator, discriminator)
        gripper = pred.gripper_description()
        rows = {}
        for r in read_manifest(objects):
            if r.ok and r.split == "test":
                mesh = load_object_mesh(objects, r)
                rows[r.id] = run_object(pred, mesh, gripper, clouds, seed)
                typer.echo(f"{r.id}: {rows[r.id]}", err=True)
        under = lambda name: [v[name] for v in rows.values()]
        summary = {
            "objects": len(rows),
            **{
                name: {
                    "min_grasps": min(v["grasps"] for v in under(name)),
                    "objects_under_10": sum(v["grasps"] < 10 for v in under(name)),
                    "grasps_below_table": sum(v["below_table"] for v in under(name)),
                }
                for name in ("with_scene", "with_scene_unguided")
            },
            "object_only": {
                "min_grasps": min(v["grasps"] for v in under("object_only")),
                "grasps_below_table": sum(v["below_table"] for v in under("object_only")),
                "grasps": sum(v["grasps"] for v in under("object_only")),
            },
        }
        write_json(out, {"summary": summary, "objects": rows})
    typer.echo(summary)


if __name__ == "__main__":
    app()
