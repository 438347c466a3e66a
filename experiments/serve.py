"""`make bench-serve`: the grasp server under load on loopback -> reports/bench/serve.json.

A real server process (`python -m opengraspgen.deploy.serve`, its defaults: 2 workers sharing every core) is
started on 127.0.0.1 and measured from this process:
- latency: p50 / p99 wall ms per infer request and throughput (requests/s) for 1, 2 and 8
  concurrent clients (each its own REQ socket and thread, a fixed number of requests each). One
  request = GraspGen's defaults (200 sampled, top 100) on a 2048-point cloud with one try, no
  outlier removal and no cloud filter: the same work as `make bench-infer`, so the difference is
  the serving overhead;
- soak: server RSS (/proc/PID/status VmRSS) over `--soak` requests (health / metadata, every 50th
  an infer), sampled every 500; growth after the first 20 % of requests, against a noise bound;
- a client SIGKILLed while its infer is running, then good requests;
- a malformed-request storm (garbage, non-maps, wrong dtype / shape, NaN, empty, 10^8 points
  claimed, more than --max-points, a message over --max-bytes, raw TCP garbage, unknown and
  missing actions, bad parameters, pickled arrays) in one thread while another sends good
  requests whose replies must equal the reference reply;
- SIGTERM with an infer in flight: that reply arrives, the process exits 0.
Uses the trained checkpoints when they exist (`weights: trained`), else freshly initialised
networks of params.yaml's architecture. `--smoke`: a few requests of each, for CI (~1 min).
"""

from __future__ import annotations

import json
import os
import re
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Annotated

import msgpack
import numpy as np
import typer
import zmq

from opengraspgen.cli import dag_paths
from opengraspgen.deploy import options as opt
from opengraspgen.deploy.client import GraspClient, ServerError
from opengraspgen.deploy.wire import packb, unpackb
from opengraspgen.io import write_json

app = typer.Typer(add_completion=False, help=__doc__)
READY = re.compile(r"listening on (tcp://\S+)")


class ServerProcess:
    """`python -m opengraspgen.deploy.serve ARGS --port 0` in a subprocess, its log in `log`; waits (at
    most `start_s`) for the "listening on" line. Also a context manager (stop() on exit)."""

    def __init__(self, args: list[str], log: Path, start_s: float = 120.0):
        self.log = Path(log)
        self._log_file = open(self.log, "wb")  # noqa: SIM115 - the server writes it until stop()
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "opengraspgen.deploy.serve", *args, "--port", "0"],
            stdout=self._log_file,
            stderr=subprocess.STDOUT,
        )
        deadline = time.monotonic() + start_s
        self.endpoint = ""
        while not self.endpoint:
            m = READY.search(self.log.read_text(errors="replace"))
            if m:
                self.endpoint = m.group(1)
            elif self.proc.poll() is not None or time.monotonic() > deadline:
                self.stop(signal.SIGKILL)
                raise RuntimeError(
                    f"the server did not start: {self.log.read_text(errors='replace')[-2000:]}"
                )
            else:
                time.sleep(0.1)
        self.host, self.port = self.endpoint[len("tcp://") :].rsplit(":", 1)

    @property
    def pid(self) -> int:
        return self.proc.pid

    def rss_mb(self) -> float:
        for line in Path(f"/proc/{self.pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
        raise RuntimeError("no VmRSS")

    def client(self, timeout_ms: int = 60_000) -> GraspClient:
        return GraspClient(self.host, int(self.port), timeout_ms)

    def stop(self, sig: int = signal.SIGTERM, wait_s: float = 60.0) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
            try:
                self.proc.wait(wait_s)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(10)
        self._log_file.close()
        return self.proc.returncode

    def __enter__(self):
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()


def bench_cloud(n: int) -> np.ndarray:
    import trimesh

    from opengraspgen.pointcloud import complete_cloud

    return complete_cloud(
        trimesh.creation.capsule(height=0.12, radius=0.03), n, np.random.default_rng(0)
    ).astype(np.float32)


def checkpoints(params: Path, gen: Path, disc: Path, tmp: Path) -> tuple[Path, Path, str]:
    """The trained checkpoints, or random-init ones of the params' architecture saved under tmp."""
    if (gen / "weights.pt").is_file() and (disc / "weights.pt").is_file():
        return gen, disc, "trained"
    from experiments.infer import predictor
    from opengraspgen.model.checkpoint import CheckpointInfo, save_checkpoint

    pred, _ = predictor(params, gen, disc, "cpu")
    info = CheckpointInfo(kappa=pred.kappa, num_points=pred.num_points, gripper=pred.gripper)
    save_checkpoint(tmp / "gen", "generator", pred.generator, pred.generator.cfg, info)
    save_checkpoint(tmp / "disc", "discriminator", pred.disc, pred.disc.cfg, info)
    return tmp / "gen", tmp / "disc", "untrained (random init)"


def stats(ms: list[float], wall_s: float) -> dict:
    return {
        "requests": len(ms),
        "p50_ms": round(float(np.percentile(ms, 50)), 1),
        "p99_ms": round(float(np.percentile(ms, 99)), 1),
        "max_ms": round(max(ms), 1),
        "throughput_rps": round(len(ms) / wall_s, 2),
    }


def concurrency(srv: ServerProcess, request: dict, clients: int, each: int) -> dict:
    lat: list[float] = []
    inside: list[float] = []  # the server's own infer_ms of each reply (its try loop)
    errors: list[str] = []
    lock = threading.Lock()

    def run() -> None:
        with srv.client() as c:
            for _ in range(each):
                t0 = time.perf_counter()
                try:
                    reply = c.request(request)
                except (ServerError, RuntimeError) as e:
                    with lock:
                        errors.append(str(e))
                    continue
                with lock:
                    lat.append((time.perf_counter() - t0) * 1000)
                    inside.append(float(reply["timing"]["infer_ms"]))

    threads = [threading.Thread(target=run) for _ in range(clients)]
    t0 = time.perf_counter()
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    wall = time.perf_counter() - t0
    # what the server adds to its model work: round trip minus its own infer_ms, per request
    overhead = [a - b for a, b in zip(lat, inside)]
    return {
        "clients": clients,
        **stats(lat, wall),
        "server_infer_ms_p50": round(float(np.median(inside)), 2) if inside else None,
        "overhead_ms_p50": round(float(np.median(overhead)), 2) if overhead else None,
        "errors": len(errors),
    }


def soak(srv: ServerProcess, request: dict, n: int) -> dict:
    samples, every = [], 500
    with srv.client() as c:
        for i in range(n):
            if i % 50 == 49:
                c.request(request)
            else:
                c.request({"action": "health" if i % 2 else "metadata"})
            if (i + 1) % every == 0:
                samples.append(round(srv.rss_mb(), 1))
    base = samples[max(0, len(samples) // 5 - 1)]  # after the first 20 % (allocator warm-up)
    growth = samples[-1] - base
    bound = max(8.0, 0.05 * base)
    return {
        "requests": n,
        "infer_every": 50,
        "rss_mb_samples": samples,
        "rss_mb_after_warmup": base,
        "rss_mb_end": samples[-1],
        "rss_mb_max": max(samples),
        "rss_growth_mb": round(growth, 1),
        "noise_bound_mb": round(bound, 1),
        "rss_stable": growth <= bound,
    }


KILLED_CLIENT = """
import sys, time, zmq
from opengraspgen.deploy.wire import packb
from experiments.serve import bench_cloud
s = zmq.Context().socket(zmq.REQ)
s.connect(sys.argv[1])
s.send(packb({"action": "infer", "point_cloud": bench_cloud(2048), "num_grasps": 2000, "max_tries": 1,
              "cloud_filter": False, "remove_outliers": False}))
print("sent", flush=True)
time.sleep(120)
"""


def same_reply(a: dict, b: dict) -> bool:
    return (
        a["num_grasps"] == b["num_grasps"]
        and np.allclose(a["grasps"], b["grasps"], atol=1e-5)
        and np.allclose(a["confidences"], b["confidences"], atol=1e-6)
    )


def killed_client(srv: ServerProcess, request: dict, reference: dict) -> dict:
    p = subprocess.Popen(
        [sys.executable, "-c", KILLED_CLIENT, srv.endpoint], stdout=subprocess.PIPE, text=True
    )
    line = p.stdout.readline().strip()  # the client prints once its request is on the wire
    time.sleep(0.05)
    p.kill()
    p.wait(10)
    p.stdout.close()
    t0 = time.perf_counter()
    with srv.client(timeout_ms=120_000) as c:
        alive = c.health()
        good = [same_reply(c.request(request), reference) for _ in range(3)]
    return {
        "client_sent": line == "sent",
        "client_killed": p.returncode == -signal.SIGKILL,
        "server_alive": alive,
        "good_after": len(good),
        "good_after_correct": sum(good),
        "recover_ms": round((time.perf_counter() - t0) * 1000, 1),
    }


def bad_requests(max_points: int, max_bytes: int) -> list[tuple[str, bytes]]:
    """(name, message bytes), each of which must be answered with {"error": ...}."""
    cloud = bench_cloud(512)

    def infer(**kw) -> bytes:
        return packb({"action": "infer", "point_cloud": cloud, **kw})

    fake = {
        b"nd": True,
        b"type": "<f4",
        b"kind": b"",
        b"shape": [100_000_000, 3],
        b"data": bytes(12),
    }
    pickled = {b"nd": True, b"type": "|O", b"kind": b"O", b"shape": [1], b"data": b"\x80\x04K\x01."}
    out = [
        ("garbage", os.urandom(64)),
        ("empty message", b""),
        ("not a map", packb([1, 2, 3])),
        ("missing action", packb({"point_cloud": cloud})),
        ("unknown action", packb({"action": "grasp_please"})),
        ("action not a string", packb({"action": 7})),
        ("missing point_cloud", packb({"action": "infer"})),
        ("wrong shape", packb({"action": "infer", "point_cloud": cloud[:, :2]})),
        (
            "wrong dtype (strings)",
            packb({"action": "infer", "point_cloud": [["a", "b", "c"]] * 100}),
        ),
        (
            "wrong dtype (complex)",
            packb({"action": "infer", "point_cloud": cloud.astype(np.complex64)}),
        ),
        (
            "NaN",
            packb(
                {
                    "action": "infer",
                    "point_cloud": np.where(np.arange(512)[:, None] % 7 == 0, np.nan, cloud),
                }
            ),
        ),
        ("empty cloud", packb({"action": "infer", "point_cloud": np.zeros((0, 3), np.float32)})),
        ("10^8 points claimed", msgpack.packb({"action": "infer", "point_cloud": fake})),
        ("pickled array", msgpack.packb({"action": "infer", "point_cloud": pickled})),
        ("too few points", packb({"action": "infer", "point_cloud": cloud[:10]})),
        ("num_grasps text", infer(num_grasps="many")),
        ("num_grasps 10^9", infer(num_grasps=10**9)),
        ("max_tries 0", infer(max_tries=0)),
        ("threshold NaN", infer(grasp_threshold=float("nan"))),
        ("remove_outliers text", infer(remove_outliers="yes")),
        ("truncated", infer()[:-100]),
        (
            f"{max_points + 1} points",
            packb({"action": "infer", "point_cloud": np.resize(cloud, (max_points + 1, 3))}),
        ),
    ]
    assert all(len(m) < max_bytes for _, m in out)
    return out


def storm(
    srv: ServerProcess,
    request: dict,
    reference: dict,
    rounds: int,
    good_n: int,
    max_points: int,
    max_bytes: int,
) -> dict:
    bad = bad_requests(max_points, max_bytes)
    res = {
        "bad_sent": 0,
        "bad_answered_error": 0,
        "bad_not_answered": [],
        "good_sent": 0,
        "good_correct": 0,
    }

    def good() -> None:
        with srv.client(timeout_ms=120_000) as c:
            for i in range(good_n):
                res["good_sent"] += 1
                try:
                    ok = c.health() if i % 2 else same_reply(c.request(request), reference)
                except RuntimeError:  # ServerError / ServerTimeout: counted as not correct
                    ok = False
                res["good_correct"] += bool(ok)

    t = threading.Thread(target=good)
    t.start()
    ctx = zmq.Context()
    try:
        for r in range(rounds):
            for name, msg in bad:
                s = ctx.socket(zmq.REQ)
                s.setsockopt(zmq.LINGER, 0)
                s.setsockopt(zmq.RCVTIMEO, 60_000)
                s.connect(srv.endpoint)
                s.send(msg)
                res["bad_sent"] += 1
                try:
                    reply = unpackb(s.recv())
                    if isinstance(reply, dict) and isinstance(reply.get("error"), str):
                        res["bad_answered_error"] += 1
                    else:
                        res["bad_not_answered"].append(name)
                except zmq.Again:
                    res["bad_not_answered"].append(name)
                s.close()
            # refused below Python, by design: no reply expected, the server must stay up
            s = ctx.socket(zmq.REQ)
            s.setsockopt(zmq.LINGER, 0)
            s.setsockopt(zmq.RCVTIMEO, 1000)
            s.connect(srv.endpoint)
            s.send(bytes(max_bytes + 1))
            try:
                s.recv()
                res.setdefault("oversize_answered", 0)
                res["oversize_answered"] += 1
            except zmq.Again:
                res["oversize_dropped"] = res.get("oversize_dropped", 0) + 1
            s.close()
            d = ctx.socket(zmq.DEALER)  # a multi-frame message without the REQ envelope
            d.setsockopt(zmq.LINGER, 0)
            d.setsockopt(zmq.RCVTIMEO, 60_000)
            d.connect(srv.endpoint)
            d.send_multipart([b"", packb({"action": "health"}), b"extra frame"])
            res["bad_sent"] += 1
            try:
                frames = d.recv_multipart()
                res["bad_answered_error"] += "error" in unpackb(frames[-1])
            except zmq.Again:
                res["bad_not_answered"].append("multi-frame")
            d.close()
            host, port = srv.endpoint[len("tcp://") :].rsplit(":", 1)
            with socket.create_connection((host, int(port)), timeout=5) as raw:  # not even ZMTP
                raw.sendall(os.urandom(4096))
            res["raw_tcp_garbage"] = res.get("raw_tcp_garbage", 0) + 1
    finally:
        t.join()
        ctx.destroy(linger=0)
    with srv.client() as c:
        res["server_alive_after"] = c.health()
    res["bad_kinds"] = [name for name, _ in bad]
    return res


def shutdown(srv: ServerProcess, request: dict) -> dict:
    ctx = zmq.Context()
    d = ctx.socket(zmq.DEALER)
    d.setsockopt(zmq.LINGER, 0)
    d.setsockopt(zmq.RCVTIMEO, 60_000)
    d.connect(srv.endpoint)
    d.send_multipart([b"", packb(request)])
    time.sleep(0.05)
    t0 = time.perf_counter()
    srv.proc.send_signal(signal.SIGTERM)
    try:
        answered = "grasps" in unpackb(d.recv_multipart()[-1])
    except zmq.Again:
        answered = False
    code = srv.stop()
    ctx.destroy(linger=0)
    return {
        "signal": "SIGTERM",
        "in_flight_answered": answered,
        "exit_code": code,
        "exit_s": round(time.perf_counter() - t0, 2),
    }


@app.command()
@dag_paths()
def main(
    params: Path,
    generator: opt.GeneratorOpt = opt.GENERATOR,
    discriminator: opt.DiscriminatorOpt = opt.DISCRIMINATOR,
    out: Annotated[Path, typer.Option(help="Benchmark JSON.")] = Path("reports/bench/serve.json"),
    smoke: Annotated[bool, typer.Option(help="A few requests of each (CI-sized).")] = False,
    workers: Annotated[int, typer.Option(help="Server --workers.")] = 2,
    torch_threads: Annotated[int, typer.Option(help="Server --torch-threads (0: all).")] = 0,
    requests: Annotated[
        int, typer.Option(help="Infer requests per latency level, split over its clients.")
    ] = 200,
    soak_requests: Annotated[
        int, typer.Option("--soak", help="Requests of the RSS soak.")
    ] = 10_000,
    latency_only: Annotated[
        bool,
        typer.Option(help="Only the latency levels (to compare --workers / --torch-threads)."),
    ] = False,
) -> None:
    """Latency, throughput, memory and robustness of `make serve` on 127.0.0.1."""
    if smoke:
        requests, soak_requests = min(requests, 16), min(soak_requests, 1000)
    with tempfile.TemporaryDirectory(prefix="bench-serve-") as tmp:
        gen, disc, weights = checkpoints(params, generator, discriminator, Path(tmp))
        args = [
            "--generator",
            str(gen),
            "--discriminator",
            str(disc),
            "--host",
            "127.0.0.1",
            "--workers",
            str(workers),
            "--torch-threads",
            str(torch_threads),
        ]
        t0 = time.perf_counter()
        srv = ServerProcess(args, Path(tmp) / "server.log")
        start_s = time.perf_counter() - t0
        try:
            request = {
                "action": "infer",
                "point_cloud": bench_cloud(2048),
                "num_grasps": 200,
                "topk_num_grasps": 100,
                "max_tries": 1,
                "remove_outliers": False,
                "cloud_filter": False,
                "seed": 0,
            }
            with srv.client() as c:
                meta = c.metadata()
                max_points, max_bytes = meta["limits"]["max_points"], meta["limits"]["max_bytes"]
                for _ in range(3):  # warm-up
                    reference = c.request(request)
            levels = [concurrency(srv, request, n, max(1, requests // n)) for n in (1, 2, 8)]
            if latency_only:
                write_json(
                    out,
                    {
                        "workers": workers,
                        "torch_threads": torch_threads,
                        "weights": weights,
                        "latency_only": True,
                        "latency": {str(lv["clients"]): lv for lv in levels},
                    },
                )
                typer.echo(json.dumps(levels, indent=1))
                return
            rss = soak(srv, request, soak_requests)
            killed = killed_client(srv, request, reference)
            bad = storm(
                srv,
                request,
                reference,
                1 if smoke else 5,
                6 if smoke else 40,
                max_points,
                max_bytes,
            )
            down = shutdown(srv, request)
        except Exception:
            tail = srv.log.read_text(errors="replace").splitlines()[-20:]
            typer.secho(
                "bench-serve failed; the server log ends:\n" + "\n".join(tail),
                fg=typer.colors.RED,
                err=True,
            )
            raise
        finally:
            srv.stop(signal.SIGKILL)
        log_lines = sum(
            " serve: action=" in line
            for line in (Path(tmp) / "server.log").read_text().splitlines()
        )
    checks = {
        "no_errors_under_load": all(lv["errors"] == 0 for lv in levels),
        "rss_stable": rss["rss_stable"],
        "survives_killed_client": killed["server_alive"]
        and killed["good_after_correct"] == killed["good_after"],
        "every_bad_request_answered_with_error": bad["bad_answered_error"] == bad["bad_sent"],
        "every_good_request_correct": bad["good_correct"] == bad["good_sent"]
        and bad["server_alive_after"],
        "graceful_sigterm": down["in_flight_answered"] and down["exit_code"] == 0,
    }
    result = {
        "smoke": smoke,
        "weights": weights,
        "checks": checks,
        "server_start_s": round(start_s, 2),
        "workers": workers,
        "torch_threads": torch_threads,
        "limits": meta["limits"],
        "cpus": os.cpu_count(),
        "request": {k: v for k, v in request.items() if k not in ("action", "point_cloud")},
        "points": 2048,
        "diffusion_steps": meta["diffusion_steps"],
        "encoder": meta["encoder"],
        "latency": {str(lv["clients"]): lv for lv in levels},
        "soak": rss,
        "killed_client": killed,
        "malformed_storm": bad,
        "shutdown": down,
        "server_log_request_lines": log_lines,
    }
    write_json(out, result)
    typer.echo(
        json.dumps({k: result[k] for k in ("weights", "checks", "latency", "shutdown")}, indent=1)
    )
    typer.echo(
        json.dumps(
            {
                "soak": {k: v for k, v in rss.items() if k != "rss_mb_samples"},
                "killed_client": killed,
                "storm": {k: v for k, v in bad.items() if k != "bad_kinds"},
            },
            indent=1,
        )
    )


if __name__ == "__main__":
    app()
