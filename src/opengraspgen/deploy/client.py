"""A client of the grasp server (`make serve`) that needs neither torch nor MuJoCo: for the robot.

    from opengraspgen.deploy.client import GraspClient
    with GraspClient("127.0.0.1", 5556) as client:
        reply = client.infer(points, topk_num_grasps=100)   # points (N, 3), metres, any frame
        reply.grasps, reply.confidences                      # (K, 4, 4), (K,) best first

It speaks GraspGen's protocol (opengraspgen.deploy.grasp_service lists the keys), so it also talks to
GraspGen's own server; GraspGen's `GraspGenClient` talks to ours. CLI:

    python -m opengraspgen.deploy.client INPUT --out DIR [--host H --port P ...]

reads INPUT with `make infer`'s rules (opengraspgen.deploy.cloud_io: .ply .pcd .npy .xyz clouds, meshes
become 4096 surface samples, `--scale`, `--drop-nan`), asks the server, and writes what
`make infer` writes first: DIR/grasps.json ({"input", "frame", "gripper", "poses", "scores",
"points_used"}) and DIR/grasps.npz, plus grasps.png / .html with `--pictures` (matplotlib and
plotly, drawn with the built-in gripper the server names). As `make infer`, DIR is replaced
whole or not at all (a full disk keeps the previous set) and must be new, empty or a grasps
folder (`.opengraspgen-owner`: infer). Imports: numpy, pyzmq, msgpack, trimesh,
scipy, typer; a test runs it with torch and mujoco made unimportable.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any

import numpy as np
import typer
import zmq

from opengraspgen.cli import OptionError, check_out_dir, user_errors
from opengraspgen.deploy import options as opt
from opengraspgen.deploy.cloud_io import check_output_dir, load_points, output_set
from opengraspgen.deploy.wire import packb, unpackb
from opengraspgen.io import atomic_path, write_json

DEFAULT_PORT = 5556


class ServerError(RuntimeError):
    """The server answered {"error": ...}."""


class ServerTimeout(RuntimeError):
    """No reply in time (no server there, or it is busy / the message was over its size limit)."""


@dataclass
class InferReply:
    grasps: np.ndarray  # (K, 4, 4) float32, best first, in the cloud's frame
    confidences: np.ndarray  # (K,) float32
    raw: dict = field(repr=False)  # the whole reply (timing, widths, points_used, ...)


class GraspClient:
    """One REQ socket to tcp://host:port; every call waits at most `timeout_ms` (then the socket is
    replaced, so the next call starts clean) and raises ServerTimeout."""

    def __init__(self, host: str = "127.0.0.1", port: int = DEFAULT_PORT, timeout_ms: int = 60_000):
        self.address, self.timeout_ms = f"tcp://{host}:{port}", timeout_ms
        self._ctx = zmq.Context()
        self._sock: zmq.Socket | None = None

    def _socket(self) -> zmq.Socket:
        if self._sock is None:
            s = self._ctx.socket(zmq.REQ)
            for option, v in (
                (zmq.LINGER, 0),
                (zmq.RCVTIMEO, self.timeout_ms),
                (zmq.SNDTIMEO, self.timeout_ms),
            ):
                s.setsockopt(option, v)
            s.connect(self.address)
            self._sock = s
        return self._sock

    def request(self, payload: dict) -> dict:
        """Send one map, return the reply map; ServerError for {"error": ...}."""
        sock = self._socket()
        try:
            sock.send(packb(payload))
            reply = unpackb(sock.recv())
        except zmq.Again:
            self._sock = None
            sock.close(linger=0)
            raise ServerTimeout(
                f"no reply from {self.address} within {self.timeout_ms / 1000:g} s "
                "(is the server running? `make serve`)"
            ) from None
        if isinstance(reply, dict) and "error" in reply:
            raise ServerError(f"server at {self.address}: {reply['error']}")
        if not isinstance(reply, dict):
            raise ServerError(f"server at {self.address} sent a {type(reply).__name__}, not a map")
        return reply

    def health(self) -> bool:
        try:
            return self.request({"action": "health"}).get("status") == "ok"
        except (ServerError, ServerTimeout):
            return False

    def metadata(self) -> dict:
        return self.request({"action": "metadata"})

    def infer(
        self,
        points: np.ndarray,
        *,
        num_grasps: int = 200,
        topk_num_grasps: int = -1,
        grasp_threshold: float = -1.0,
        min_grasps: int = 40,
        max_tries: int = 6,
        remove_outliers: bool = True,
        **extras: Any,
    ) -> InferReply:
        """GraspGen's infer (its defaults); `extras`: cloud_filter, filter_margin, seed, timeout_s."""
        pts = np.ascontiguousarray(points, dtype=np.float32)
        if pts.ndim != 2 or pts.shape[1] != 3:
            raise ValueError(f"point_cloud must be (N, 3), got {pts.shape}")
        reply = self.request(
            {
                "action": "infer",
                "point_cloud": pts,
                "num_grasps": num_grasps,
                "topk_num_grasps": topk_num_grasps,
                "grasp_threshold": grasp_threshold,
                "min_grasps": min_grasps,
                "max_tries": max_tries,
                "remove_outliers": remove_outliers,
                **extras,
            }
        )
        grasps = np.asarray(reply["grasps"], dtype=np.float32).reshape(-1, 4, 4)
        return InferReply(
            grasps, np.asarray(reply["confidences"], dtype=np.float32).reshape(-1), reply
        )

    def close(self) -> None:
        if self._sock is not None:
            self._sock.close(linger=0)
            self._sock = None
        self._ctx.term()

    def __enter__(self):
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def write_outputs(out: Path, reply: InferReply, input_path: Path, gripper_name: str) -> None:
    """grasps.json and grasps.npz as `make infer` writes them (poses as float64 lists)."""
    out.mkdir(parents=True, exist_ok=True)
    poses, scores = reply.grasps.astype(np.float64), reply.confidences.astype(np.float64)
    write_json(
        out / "grasps.json",
        {
            "input": input_path.name,
            "frame": "input",
            "gripper": gripper_name,
            "poses": [T.tolist() for T in poses],
            "scores": [float(s) for s in scores],
            "points_used": int(reply.raw.get("points_used", 0)),
        },
    )
    with atomic_path(out / "grasps.npz") as tmp, open(tmp, "wb") as f:
        np.savez(f, poses=poses, scores=scores)


def draw(out: Path, reply: InferReply, points: np.ndarray, mesh, meta: dict, title: str) -> None:
    """grasps.png / .html with the built-in gripper the server names (others: a warning)."""
    from opengraspgen.deploy.figures import grasps_figure
    from opengraspgen.grippers import BUILTIN, load_description

    name = meta.get("gripper_name", "")
    if name not in BUILTIN:
        typer.secho(
            f"warning: no pictures: gripper {name!r} is not built in",
            fg=typer.colors.YELLOW,
            err=True,
        )
        return
    grasps_figure(
        out / "grasps",
        points=points if mesh is None else None,
        mesh=mesh,
        poses=reply.grasps,
        scores=reply.confidences,
        gripper=load_description(name),
        title=title,
    )


app = typer.Typer(add_completion=False, help=__doc__)


@app.command()
def main(
    input: opt.InputArg,
    out: opt.OutOpt = Path("infer_out"),
    host: Annotated[str, typer.Option(help="Server host.")] = "127.0.0.1",
    port: Annotated[int, typer.Option(help="Server port.")] = DEFAULT_PORT,
    samples: opt.SamplesOpt = 200,
    top_k: Annotated[
        int, typer.Option(help="topk_num_grasps: keep at most this many per try (-1: no cap).")
    ] = 100,
    threshold: Annotated[
        float, typer.Option(help="grasp_threshold: keep scores >= this (-1: none).")
    ] = -1.0,
    min_grasps: Annotated[
        int,
        typer.Option(
            help="Try again (up to --max-tries) until this many (0: one try, as make infer)."
        ),
    ] = 0,
    max_tries: Annotated[int, typer.Option(help="Most tries.")] = 6,
    scale: opt.ScaleOpt = 1.0,
    remove_outliers: opt.RemoveOutliersOpt = True,
    cloud_filter: opt.CloudFilterOpt = True,
    seed: opt.SeedOpt = 0,
    drop_nan: opt.DropNanOpt = False,
    timeout: Annotated[float, typer.Option(help="s to wait for the reply.")] = 60.0,
    pictures: opt.PicturesOpt = False,
) -> None:
    """Send one object to the grasp server and write its grasps in the input frame."""
    with user_errors():
        for ok, message in (
            (samples >= 1, f"--samples must be >= 1, got {samples}"),
            (top_k >= 1 or top_k == -1, f"--top-k must be >= 1 or -1, got {top_k}"),
            (math.isfinite(scale) and scale > 0, f"--scale must be a positive number, got {scale}"),
            (seed >= 0, f"--seed must be >= 0, got {seed}"),
            (timeout > 0, f"--timeout must be > 0 s, got {timeout}"),
        ):
            if not ok:
                raise OptionError(message)
        check_out_dir(out)
        check_output_dir(out)  # refused before asking the server, nothing touched
        points, mesh = load_points(
            input,
            scale=scale,
            seed=seed,
            drop_nan=drop_nan,
            warn=lambda m: typer.secho(m, fg=typer.colors.YELLOW, err=True),
        )
        with GraspClient(host, port, timeout_ms=int(timeout * 1000)) as client:
            meta = client.metadata()
            reply = client.infer(
                points,
                num_grasps=samples,
                topk_num_grasps=top_k,
                grasp_threshold=threshold,
                min_grasps=min_grasps,
                max_tries=max_tries,
                remove_outliers=remove_outliers,
                cloud_filter=cloud_filter,
                seed=seed,
            )
        with output_set(out) as staging:  # the whole set, or the old one untouched
            write_outputs(staging, reply, input, str(meta.get("gripper_name", "")))
            if pictures:
                draw(
                    staging,
                    reply,
                    points,
                    mesh,
                    meta,
                    f"{input.name}: top {len(reply.confidences)} of {samples}",
                )
    top = ", ".join(f"{s:.3f}" for s in reply.confidences[:10])
    ms = float(reply.raw.get("timing", {}).get("infer_ms", float("nan")))
    typer.echo(
        f"client: {len(reply.confidences)} grasps from {client.address} (server {ms:.0f} ms); "
        f"top-10 scores {top}; -> {out}"
    )
    typer.echo(json.dumps({"infer_ms": round(ms, 1)}))


if __name__ == "__main__":
    app()
