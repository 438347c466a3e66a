"""Helpers shared by several test modules (fixtures are in conftest.py)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import msgpack
import numpy as np
import torch
import trimesh
import yaml
import zmq

from opengraspgen.config import from_dict, load_section, read_params, to_dict
from opengraspgen.grippers import GripperParams
from opengraspgen.labels.label import LabelParams, run_label
from opengraspgen.labels.sampler import SamplerParams
from opengraspgen.model.checkpoint import (
    CheckpointInfo,
    save_checkpoint,
)
from opengraspgen.model.discriminator import DiscriminatorConfig, GraspDiscriminator
from opengraspgen.model.encoders import DEFAULT_PTV3_CONFIG
from opengraspgen.model.generator import GeneratorConfig, GraspGenerator
from opengraspgen.model.local_geometry import LocalGeometryConfig
from opengraspgen.objects.build import ObjectsParams, build_objects
from opengraspgen.parts.decompose import DecomposeParams, run_decompose
from opengraspgen.sim import SimObject, SimParams

ROOT = Path(__file__).resolve().parents[1]
SIM = read_params(ROOT / "params.yaml")["sim"]
WAIT_MS = 60_000  # how long a test waits for the grasp server


def params(**over) -> SimParams:
    return from_dict(SimParams, {**SIM, **over}, "test.sim")


def box_object(size: float = 0.04, density: float = 500.0, mass: float | None = None) -> SimObject:
    b = trimesh.creation.box([size] * 3)
    b.density = density
    m = b.mass if mass is None else mass
    inertia = b.moment_inertia * (m / b.mass)
    return SimObject("box", [(b.vertices, b.faces.astype(np.int32))], m, b.center_mass, inertia)


def centred_at_pads(gripper, offset=(0.0, 0.0, 0.0)) -> np.ndarray:
    """Gripper base pose (object frame) putting the object origin at the pad centre + offset."""
    T = np.eye(4)
    T[:3, 3] = -(np.array([0.0, 0.0, gripper.depth]) + np.asarray(offset))
    return T


SMALL_ENCODER = {
    "kind": "pointnet2",
    "pointnet2": {
        "npoints": [64, 16],
        "radii": [0.15, 0.3],
        "nsamples": [16, 16],
        "mlps": [[32, 32], [32, 64]],
        "global_mlp": [64, 128],
        "out_dim": 64,
    },
    "ptv3": to_dict(DEFAULT_PTV3_CONFIG),
}


SCHED = {
    "kind": "log_snr_linear",
    "num_steps": 10,
    "beta_start": 1e-4,
    "beta_end": 0.02,
    "cosine_s": 0.008,
    "max_beta": 0.999,
}


# a small local-geometry block for test discriminators (the product's default reads one)
SMALL_LOCAL = LocalGeometryConfig(
    points=16, cloud_points=128, scale=0.05, widths=(8, 16), tcp=(0.0, 0.0, 0.1034), kappa=4.0
)


def small_generator_config(**over) -> GeneratorConfig:
    """A small generator's config (SMALL_ENCODER, width 32, one block); `over` replaces keys of
    its params form (e.g. rotation="6d", local=to_dict(SMALL_LOCAL))."""
    raw = {
        "encoder": SMALL_ENCODER,
        "hidden": 32,
        "n_res_blocks": 1,
        "time_embed_dim": 16,
        "fourier_bands": 2,
        "translation_schedule": SCHED,
        "rotation_schedule": SCHED,
        **over,
    }
    return from_dict(GeneratorConfig, raw, "t")


def save_small_networks(
    d, local: bool = True, generator_local: bool = False, **generator
) -> GraspDiscriminator:
    """Small untrained networks saved as real checkpoints d/gen and d/disc (seeded); `generator`
    overrides entries of the generator config; `local` / `generator_local`: the discriminator /
    the generator reads the local geometry (SMALL_LOCAL). Returns the discriminator."""
    torch.manual_seed(0)
    over = {"local": to_dict(SMALL_LOCAL)} if generator_local else {}
    gcfg = small_generator_config(**over, **generator)
    g = GraspGenerator(gcfg)
    dcfg = DiscriminatorConfig(gcfg.encoder, 32, 1, 2, SMALL_LOCAL if local else None)
    disc = GraspDiscriminator(dcfg, encoder=g.encoder)
    info = CheckpointInfo(kappa=4.0, num_points=256, gripper="franka_panda")
    save_checkpoint(d / "gen", "generator", g, gcfg, info)
    save_checkpoint(d / "disc", "discriminator", disc, disc.cfg, info)
    return disc


def nd_encode(obj):
    if isinstance(obj, np.ndarray):
        return {
            b"nd": True,
            b"type": obj.dtype.str,
            b"kind": b"",
            b"shape": obj.shape,
            b"data": obj.tobytes(),
        }
    raise TypeError(type(obj))


class ProtocolClient:
    def __init__(self, endpoint: str, timeout_ms: int = WAIT_MS, kind: int = zmq.REQ):
        self.ctx = zmq.Context()
        self.sock = self.ctx.socket(kind)
        for opt, v in ((zmq.LINGER, 0), (zmq.RCVTIMEO, timeout_ms), (zmq.SNDTIMEO, timeout_ms)):
            self.sock.setsockopt(opt, v)
        self.sock.connect(endpoint)

    def send_raw(self, raw: bytes) -> dict:
        self.sock.send(raw)
        return msgpack.unpackb(self.sock.recv(), raw=False, object_hook=nd_decode)

    def call(self, payload: dict) -> dict:
        return self.send_raw(msgpack.packb(payload, use_bin_type=True, default=nd_encode))

    def close(self) -> None:
        self.ctx.destroy(linger=0)


def graspgen_infer(point_cloud, **kw) -> dict:
    """The payload GraspGen's GraspGenClient.infer sends (its defaults)."""
    return {
        "action": "infer",
        "point_cloud": np.asarray(point_cloud, np.float32),
        "grasp_threshold": -1.0,
        "num_grasps": 200,
        "topk_num_grasps": -1,
        "min_grasps": 40,
        "max_tries": 6,
        "remove_outliers": True,
        **kw,
    }


def box_cloud(n: int = 1000, seed: int = 0) -> np.ndarray:
    return trimesh.sample.sample_surface(trimesh.creation.box((0.05, 0.04, 0.12)), n, seed=seed)[
        0
    ].astype(np.float32)


def server_args(ckpt, *extra: str) -> list[str]:
    return [
        "--generator",
        str(ckpt / "gen"),
        "--discriminator",
        str(ckpt / "disc"),
        "--no-cloud-filter",
        "--max-points",
        "20000",
        "--max-bytes",
        "1000000",
        "--workers",
        "2",
        *extra,
    ]


def nd_decode(obj):  # msgpack-numpy's rule: bin keys, nd is True
    if b"nd" in obj and obj[b"nd"] is True:
        return np.ndarray(buffer=obj[b"data"], dtype=np.dtype(obj[b"type"]), shape=obj[b"shape"])
    return obj


# Four small procedural objects, 12 candidates each, one process: labelled in seconds.
TINY_LABEL_OVERRIDES = {
    "objects": {
        "procedural": {"families": ["box", "cylinder", "mug", "torus"], "count": 1},
        "ycb": {"enabled": False},
        "workers": 1,
    },
    "decompose": {"workers": 1},
    "sampler": {"n_grasps": 12},
    "label": {"workers": 1, "executor": "local"},
}


def prepare_workspace(ws: Path, params: dict) -> Path:
    """Write `params` to ws/params.yaml, build ws/objects and decompose them into ws/parts."""
    ws.mkdir(parents=True, exist_ok=True)
    p = ws / "params.yaml"
    p.write_text(yaml.safe_dump(params))
    gripper = load_section(p, "gripper", GripperParams).load()
    build_objects(load_section(p, "objects", ObjectsParams), gripper, ws / "objects")
    run_decompose(
        objects_dir=ws / "objects",
        out_dir=ws / "parts",
        cache_dir=ws / "cache",
        params=load_section(p, "decompose", DecomposeParams),
        progress=False,
    )
    return ws


def run_tiny_label(ws: Path, out: Path, **label_overrides):
    """`run_label` on a workspace of `prepare_workspace` (label params overridden), no progress bar."""
    p = ws / "params.yaml"
    lp = dataclasses.replace(load_section(p, "label", LabelParams), **label_overrides)
    return run_label(
        objects_dir=ws / "objects",
        parts_dir=ws / "parts",
        out_dir=out,
        gripper=load_section(p, "gripper", GripperParams).load(),
        sampler=load_section(p, "sampler", SamplerParams),
        sim=load_section(p, "sim", SimParams),
        params=lp,
        progress=False,
    )


def cli_args(**options) -> list[str]:
    """Command-line options from keywords: cli_args(out=p, cache_dir=d) -> ["--out", "p",
    "--cache-dir", "d"] (values through str)."""
    out = []
    for name, value in options.items():
        out += ["--" + name.replace("_", "-"), str(value)]
    return out


def label_args(
    ws: Path, out: Path, report: Path, params: Path | None = None, parts: Path | None = None
) -> list[str]:
    """`stages.label` options for workspace `ws` (its params.yaml, objects and parts unless
    `params` or `parts`), the shards into `out`, the timings beside the report."""
    return cli_args(
        params=params or ws / "params.yaml",
        objects=ws / "objects",
        parts=parts or ws / "parts",
        out=out,
        report=report,
        timings=report.with_name("timings.json"),
    )


def infer_args(cloud: Path, out: Path, ckpt: Path, *options: str) -> list[str]:
    """`opengraspgen.deploy.infer` arguments: `cloud` into `out` with the networks ckpt/gen and
    ckpt/disc, then `options`."""
    return [
        str(cloud),
        *cli_args(out=out, generator=ckpt / "gen", discriminator=ckpt / "disc"),
        *options,
    ]


def mjcf_hand(worldbody: str, kp: int, head: str = "", **actuators: str) -> str:
    """A user's MJCF hand: `head` (XML before the worldbody), the bodies `worldbody` and one
    position actuator of gain kp per name=joint keyword."""
    positions = "".join(
        f'    <position name="{a}" joint="{j}" kp="{kp}"/>\n' for a, j in actuators.items()
    )
    return (
        f"\n<mujoco>\n{head}  <worldbody>\n{worldbody}  </worldbody>\n"
        f"  <actuator>\n{positions}  </actuator>\n</mujoco>\n"
    )


def raw_description(name: str, kind: str, max_opening: float, depth: float, **more) -> dict:
    """A gripper description as its YAML file holds it, the grasp centre `depth` along z."""
    return {
        "name": name,
        "kind": kind,
        "max_opening": max_opening,
        "depth": depth,
        "grasp_center": [0, 0, depth],
        **more,
    }
