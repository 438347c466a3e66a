"""Grasps for your object: `python -m opengraspgen.deploy.infer INPUT --out DIR` (or `make infer`).

INPUT is a point cloud (.ply, .pcd, .npy, .xyz) or a mesh (.obj, .stl, .ply, ...) in any frame and
in metres (`--scale` converts); points with NaN / infinite coordinates are refused unless
`--drop-nan` drops them. The trained checkpoints default to the DVC outputs. Grasps that the
cloud itself shows colliding with the open gripper, or with nothing between its pads, are dropped
(`--no-cloud-filter` keeps them); `--scene SCENE` (a cloud or mesh of the whole scene in INPUT's
frame: the table, the neighbours) also drops the grasps whose open gripper or last 5 cm of
approach would hit it (opengraspgen.deploy.scene), and steers the sampling clear of it at the
last reverse steps (`--guide-steps`, GraspPredictor.guide); `--refine` first corrects each grasp against the cloud
(opengraspgen.deploy.refine), and `--align` before that turns it onto the cloud's normals
(opengraspgen.deploy.align). Writes, in the input frame, best first:
- grasps.json: {"poses": [4x4, ...], "scores": [...], ...} (our format; deterministic)
- grasps.npz: poses (K, 4, 4), scores (K,)
- grasps_graspgen.json: GraspGen's per-object grasp file layout (object, grasps.transforms,
  grasps.object_in_gripper = score >= 0.5, plus grasps.confidence)
- grasps_isaac.yaml: the isaac_grasp YAML (position, orientation {w, xyz}, confidence) that
  GraspGen's inference exports
- grasps.png / grasps.html: the object with the grasps coloured by score (the scene faint grey)

The set is written whole or not at all (opengraspgen.io.replace_dir): every file goes into a
staging folder beside `--out`, which replaces it only once all are written, so a full disk, a
late error or Ctrl-C leaves the previous set exactly as it was. `--out` must be new, empty or
a folder this command wrote (marked `.opengraspgen-owner`: infer). A cloud of more than
GraspPredictor.max_points points is down-sampled at random (seeded) first, with a line on stderr.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import replace
from pathlib import Path
from typing import Annotated

import numpy as np
import typer
import yaml

from opengraspgen.cli import OptionError, check_out_dir, user_errors
from opengraspgen.deploy import options as opt
from opengraspgen.deploy.align import DEFAULT as ALIGN_DEFAULT
from opengraspgen.deploy.cloud_filter import DEFAULT
from opengraspgen.deploy.cloud_io import check_output_dir, load_points, output_set
from opengraspgen.deploy.predictor import (
    MAX_POINTS_FACTOR,
    NOISE_SCALE,
    SAMPLE_STEPS,
    GraspPredictor,
    Prediction,
)
from opengraspgen.deploy.refine import DEFAULT as REFINE_DEFAULT
from opengraspgen.deploy.scene import DEFAULT as SCENE_DEFAULT
from opengraspgen.deploy.scene import crop_scene
from opengraspgen.io import atomic_path, write_bytes, write_json
from opengraspgen.se3 import mat_to_quat

# With --scene: sample again (seed + 1, ...) until this many grasps survive the scene, at most
# this many tries (GraspGen's min_grasps / max_tries loop; the generator learnt objects floating
# free, so most of its grasps of an object on a table go under the table: make bench-scene).
SCENE_MIN_GRASPS = 10
SCENE_MAX_TRIES = 6


def tries_for(scene) -> tuple[int, int]:
    """(min grasps, max tries) of `predict_tries` as infer runs it: one try without a scene."""
    return (1, 1) if scene is None else (SCENE_MIN_GRASPS, SCENE_MAX_TRIES)


# Whether `make infer` refines unless told otherwise: on only where the evaluation measured that
# it helps (docs/learning.md, "Fitting or generalising? ...").
REFINE_BY_DEFAULT = False
# Whether `make infer` turns grasps onto the cloud's normals unless told otherwise (`make
# bench-align` measures it; docs/learning.md, "Turning the jaws onto the normals").
ALIGN_BY_DEFAULT = False

app = typer.Typer(add_completion=False, help=__doc__)

# The finger joint the pre-grasp opening is written for; None: a gripper without one (suction).
FINGER_JOINT = {
    "franka_panda": "panda_finger_joint1",
    "robotiq_2f_140": "finger_joint",
    "suction_30mm": None,
}


def isaac_grasp_yaml(
    pred: Prediction, object_file: str, gripper_name: str, max_opening: float
) -> str:
    grasps = {}
    joint = FINGER_JOINT.get(gripper_name, "finger_joint")
    for i, (T, s) in enumerate(zip(pred.poses, pred.scores)):
        q = mat_to_quat(T[:3, :3])
        grasps[f"grasp_{i}"] = {
            "confidence": float(s),
            "position": [float(v) for v in T[:3, 3]],
            "orientation": {"w": float(q[0]), "xyz": [float(v) for v in q[1:]]},
            "pregrasp_cspace_position": {} if joint is None else {joint: float(max_opening / 2)},
        }
    doc = {
        "format": "isaac_grasp",
        "format_version": "1.0",
        "created_with": "opengraspgen",
        "object_file": object_file,
        "object_scale": 1.0,
        "gripper": gripper_name,
        "grasps": grasps,
    }
    return yaml.safe_dump(doc, sort_keys=False)


def graspgen_json(pred: Prediction, object_file: str) -> dict:
    return {
        "object": {"file": object_file, "scale": 1.0},
        "grasps": {
            "transforms": [T.tolist() for T in pred.poses],
            "object_in_gripper": [bool(s >= 0.5) for s in pred.scores],
            "confidence": [float(s) for s in pred.scores],
        },
    }


def write_outputs(
    out: Path, pred: Prediction, input_path: Path, gripper_name: str, max_opening: float
) -> None:
    """The grasp files in `out` (infer's staging folder: replace_dir makes them the set)."""
    out.mkdir(parents=True, exist_ok=True)
    write_json(
        out / "grasps.json",
        {
            "input": input_path.name,
            "frame": "input",
            "gripper": gripper_name,
            "poses": [T.tolist() for T in pred.poses],
            "scores": [float(s) for s in pred.scores],
            "points_used": pred.points_used,
        },
    )
    with atomic_path(out / "grasps.npz") as tmp, open(tmp, "wb") as f:
        np.savez(f, poses=pred.poses, scores=pred.scores)
    write_json(out / "grasps_graspgen.json", graspgen_json(pred, input_path.name))
    write_bytes(
        out / "grasps_isaac.yaml",
        isaac_grasp_yaml(pred, input_path.name, gripper_name, max_opening).encode(),
    )


def check_options(
    samples: int,
    top_k: int,
    threshold: float | None,
    scale: float,
    seed: int,
    filter_margin: float,
    noise_scale: float = NOISE_SCALE,
    sample_steps: int = SAMPLE_STEPS,
) -> None:
    """Refuse option values that cannot work, one line naming the option (OptionError)."""
    checks = [
        (samples >= 1, f"--samples must be >= 1, got {samples}"),
        (top_k >= 1, f"--top-k must be >= 1, got {top_k}"),
        (
            threshold is None or 0 <= threshold <= 1,
            f"--threshold must be a score in [0, 1], got {threshold}",
        ),
        (
            math.isfinite(scale) and scale > 0,
            f"--scale must be a positive number (0.001 for mm), got {scale}",
        ),
        (seed >= 0, f"--seed must be >= 0, got {seed}"),
        (
            math.isfinite(filter_margin) and filter_margin >= 0,
            f"--filter-margin must be >= 0 m, got {filter_margin}",
        ),
        (
            0 <= noise_scale <= 1,
            f"--noise-scale must be in [0, 1] (1 = the DDPM sampler as trained), got {noise_scale}",
        ),
        (sample_steps >= 0, f"--sample-steps must be >= 0 (0 = all), got {sample_steps}"),
    ]
    for ok, message in checks:
        if not ok:
            raise OptionError(message)


@app.command()
def main(
    input: opt.InputArg,
    out: opt.OutOpt = Path("infer_out"),
    generator: opt.GeneratorOpt = opt.GENERATOR,
    discriminator: opt.DiscriminatorOpt = opt.DISCRIMINATOR,
    samples: opt.SamplesOpt = 200,
    top_k: Annotated[
        int, typer.Option(help="Keep at most this many, best first (official: 100).")
    ] = 100,
    threshold: Annotated[
        float | None, typer.Option(help="Keep only scores >= this (default: no threshold).")
    ] = None,
    scale: opt.ScaleOpt = 1.0,
    remove_outliers: opt.RemoveOutliersOpt = True,
    seed: opt.SeedOpt = 0,
    pictures: opt.PicturesOpt = True,
    gripper: opt.GripperOpt = None,
    cloud_filter: opt.CloudFilterOpt = True,
    refine: opt.RefineOpt = REFINE_BY_DEFAULT,
    align: opt.AlignOpt = ALIGN_BY_DEFAULT,
    filter_margin: opt.FilterMarginOpt = DEFAULT.margin,
    noise_scale: opt.NoiseScaleOpt = NOISE_SCALE,
    sample_steps: opt.SampleStepsOpt = SAMPLE_STEPS,
    drop_nan: opt.DropNanOpt = False,
    scene: opt.SceneOpt = None,
    guide_steps: opt.GuideStepsOpt = None,
) -> None:
    """Predict grasps for one object and write them in the input frame."""
    with user_errors():
        check_options(
            samples=samples,
            top_k=top_k,
            threshold=threshold,
            scale=scale,
            seed=seed,
            filter_margin=filter_margin,
            noise_scale=noise_scale,
            sample_steps=sample_steps,
        )
        check_out_dir(out)
        check_output_dir(out)  # refused before any work, nothing touched
        warn = lambda m: typer.secho(m, fg=typer.colors.YELLOW, err=True)
        points, mesh = load_points(
            input,
            scale=scale,
            seed=seed,
            drop_nan=drop_nan,
            warn=warn,
        )
        surroundings = None
        if scene is not None:  # read before the models: a bad file costs no loading
            surroundings, _ = load_points(
                scene, scale=scale, seed=seed, drop_nan=drop_nan, warn=warn
            )
        pred_model = GraspPredictor.load(generator, discriminator)
        gripper_desc = pred_model.gripper_description(gripper)
        used = pred_model.downsample(points, seed)
        if len(used) < len(points):
            typer.secho(
                f"infer: {input}: {len(points)} points, down-sampled at random (seed {seed}) to "
                f"{len(used)} ({MAX_POINTS_FACTOR} x the {pred_model.num_points} points the "
                "networks see)",
                err=True,
            )
        points = used
        t0 = time.perf_counter()
        filt = (gripper_desc, replace(DEFAULT, margin=filter_margin)) if cloud_filter else None
        # with a scene, GraspGen's loop: more tries until SCENE_MIN_GRASPS survive it
        tries = tries_for(surroundings)
        pred, n_tries = pred_model.predict_tries(
            points,
            *tries,
            n_samples=samples,
            top_k=top_k,
            threshold=threshold,
            remove_outliers=remove_outliers,
            seed=seed,
            cloud_filter=filt,
            refine=(gripper_desc, REFINE_DEFAULT) if refine else None,
            align=(gripper_desc, ALIGN_DEFAULT) if align else None,
            noise_scale=noise_scale,
            scene=None if surroundings is None else (surroundings, gripper_desc, SCENE_DEFAULT),
            guide_steps=guide_steps,
            sample_steps=sample_steps,
        )
        ms = (time.perf_counter() - t0) * 1000
        with output_set(out) as staging:  # the whole set, or the old one untouched
            write_outputs(staging, pred, input, gripper_desc.name, gripper_desc.max_opening)
            if pictures:
                from opengraspgen.deploy.figures import grasps_figure

                grasps_figure(
                    staging / "grasps",
                    points=points if mesh is None else None,
                    mesh=mesh,
                    poses=pred.poses,
                    scores=pred.scores,
                    gripper=gripper_desc,
                    title=f"{input.name}: top {len(pred.scores)} of {samples}",
                    surroundings=None
                    if surroundings is None
                    else crop_scene(surroundings, pred.poses, gripper_desc, SCENE_DEFAULT),
                )
    top = ", ".join(f"{s:.3f}" for s in pred.scores[:10])
    dropped = (
        f"; {pred.filtered_out} of {samples} dropped by the cloud filter" if cloud_filter else ""
    )
    if scene is not None:
        dropped += f"; {pred.scene_dropped} more hit the scene ({n_tries} tries of {samples})"
    typer.echo(
        f"infer: {len(pred.scores)} grasps in {ms:.0f} ms{dropped}; top-10 scores {top}; -> {out}"
    )
    typer.echo(json.dumps({"latency_ms": round(ms, 1)}))


if __name__ == "__main__":
    app()
