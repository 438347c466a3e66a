"""Faults of the deployment paths (`make infer`, the grasp server) and what each now gives: a full
disk keeps the previous output set whole, a folder / a non-coordinate .npy / broken weights are
one line naming the file, a big cloud is down-sampled before any heavy step, a timed-out request
stops its worker, a big message does not stall `health`, and `metadata` names no absolute path.
Each test fails on the code before its fix (docs/serving.md, "What each fault gives")."""

from __future__ import annotations

import errno
import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import msgpack
import numpy as np
import pytest
import torch
import trimesh
import zmq
from experiments.serve import ServerProcess
from typer.testing import CliRunner

from opengraspgen import pointcloud as pc
from opengraspgen.deploy import infer as infer_mod
from opengraspgen.deploy.cloud_io import InputError, load_points
from opengraspgen.deploy.grasp_service import GraspService, Limits, parse_infer
from opengraspgen.deploy.predictor import GraspPredictor
from opengraspgen.deploy.serve import GraspServer, ServerConfig
from opengraspgen.grippers import GripperParams, load_description
from opengraspgen.model.checkpoint import CheckpointError, load_generator
from opengraspgen.model.discriminator import load_discriminator
from tests.helpers import (
    ProtocolClient,
    box_cloud,
    cli_args,
    graspgen_infer,
    nd_encode,
    save_small_networks,
    server_args,
)

ROOT = Path(__file__).resolve().parents[1]


def infer_args(ckpt, cloud: Path, out: Path, *extra: str) -> list[str]:
    return [
        str(cloud),
        "--out",
        str(out),
        "--generator",
        str(ckpt / "gen"),
        "--discriminator",
        str(ckpt / "disc"),
        "--samples",
        "16",
        "--top-k",
        "5",
        "--no-pictures",
        "--no-remove-outliers",
        *extra,
    ]


def one_line(res, code: int, *needles: str) -> None:
    assert res.exit_code == code, res.output
    assert "Traceback" not in res.output and res.output.count("\n") == 1, res.output
    assert res.output.startswith("error: "), res.output
    for n in needles:
        assert n in res.output, res.output


def surface(n: int = 600, seed: int = 0) -> np.ndarray:
    box = trimesh.creation.box((0.05, 0.04, 0.12))
    return trimesh.sample.sample_surface(box, n, seed=seed)[0]


# -- 1. a full disk mid-set ---------------------------------------------------------------------
def test_full_disk_mid_set_keeps_the_old_set_whole_in_one_line(ckpt, tmp_path, monkeypatch):
    np.save(tmp_path / "obj.npy", surface())
    out = tmp_path / "o"
    first = CliRunner().invoke(infer_mod.app, infer_args(ckpt, tmp_path / "obj.npy", out))
    assert first.exit_code == 0, first.output
    old = {p.name: p.read_bytes() for p in out.iterdir()}
    assert {"grasps.json", "grasps_isaac.yaml"} <= old.keys()

    def full(path, data):  # the 4th file of the set: grasps.json, .npz, _graspgen.json are out
        raise OSError(errno.ENOSPC, "No space left on device", str(path))

    monkeypatch.setattr(infer_mod, "write_bytes", full)
    res = CliRunner().invoke(
        infer_mod.app, infer_args(ckpt, tmp_path / "obj.npy", out, "--seed", "7")
    )
    one_line(res, 1, f"error: {out}: No space left on device", "is as it was")
    assert {p.name: p.read_bytes() for p in out.iterdir()} == old  # not a mixed set
    assert sorted(p.name for p in tmp_path.iterdir()) == ["o", "obj.npy"]  # no staging left


def test_out_folder_of_someone_else_is_refused_before_any_work(ckpt, tmp_path):
    np.save(tmp_path / "obj.npy", surface())
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "notes.txt").write_text("keep me")
    res = CliRunner().invoke(
        infer_mod.app, infer_args(ckpt, tmp_path / "obj.npy", tmp_path / "mine")
    )
    one_line(res, 2, str(tmp_path / "mine"), "nothing was deleted")
    assert [p.name for p in (tmp_path / "mine").iterdir()] == ["notes.txt"]


# -- 2. a folder as the input -------------------------------------------------------------------
def test_a_folder_given_as_input_is_called_a_folder(ckpt, tmp_path):
    (tmp_path / "scans").mkdir()
    with pytest.raises(InputError, match="is a directory, expected a point cloud or mesh file"):
        load_points(tmp_path / "scans")
    res = CliRunner().invoke(infer_mod.app, infer_args(ckpt, tmp_path / "scans", tmp_path / "o"))
    one_line(res, 2, f"{tmp_path / 'scans'}: is a directory")


# -- 3. .npy files that are not plain coordinates -----------------------------------------------
def test_structured_npy_with_x_y_z_fields_is_read(tmp_path):
    pts = surface(300)
    rec = np.zeros(300, dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("rgb", "<u4")])
    for i, a in enumerate("xyz"):
        rec[a] = pts[:, i]
    np.save(tmp_path / "pcl.npy", rec)
    got, mesh = load_points(tmp_path / "pcl.npy")
    assert mesh is None and got.shape == (300, 3)
    np.testing.assert_allclose(got, pts, atol=1e-7)


@pytest.mark.parametrize(
    "make, needle",
    [
        (lambda p: np.save(p, np.array([["0.1", "0.2", "0.3"]] * 100)), "<U3"),
        (
            lambda p: np.save(
                p, np.array([[0.1, 0.2, 0.3]] * 100, dtype=object), allow_pickle=True
            ),
            "Python objects",
        ),
        (lambda p: np.save(p, surface(300) + 1j * surface(300, seed=1)), "complex"),
        (lambda p: np.save(p, np.ones((100, 3), dtype=bool)), "bool"),
        (
            lambda p: np.save(p, np.zeros(100, dtype=[("x", "<f4"), ("y", "<f4")])),
            "without field(s) ['z']",
        ),
    ],
    ids=["strings", "objects", "complex", "bool", "no z field"],
)
def test_npy_that_is_not_coordinates_is_refused_naming_the_file(tmp_path, make, needle):
    p = tmp_path / "bad.npy"
    make(p)
    with pytest.raises(InputError) as e:
        load_points(p)
    message = str(e.value)
    assert message.startswith(f"{p}: ") and needle in message and "\n" not in message


# -- 4. NaN outputs of broken weights ----------------------------------------------------------
def nan_predictor(d: Path, part: str) -> GraspPredictor:
    """The small checkpoints, loaded, then one head's weights made NaN in memory: the checkpoint
    loader refuses NaN weights on disk, so this is the path it cannot see (weights that go bad
    after loading, a loader bypassed): predict is the last line of defence."""
    g, gi = load_generator(d / "gen")
    disc, di = load_discriminator(d / "disc")
    net = g if part == "generator" else disc
    with torch.no_grad():
        for name, w in net.named_parameters():
            if not name.startswith("encoder."):
                w.fill_(float("nan"))
    return GraspPredictor(g, gi, disc, di, sources=(str(d / "gen"), str(d / "disc")))


@pytest.mark.parametrize(
    "part, names", [("generator", "gen"), ("discriminator", "disc")], ids=["poses", "scores"]
)
def test_nan_outputs_are_refused_naming_the_checkpoint(ckpt, part, names):
    pred = nan_predictor(ckpt, part)
    panda = load_description("franka_panda")
    from opengraspgen.deploy.cloud_filter import DEFAULT

    for filt in (None, (panda, DEFAULT)):  # with the filter on, NaN poses were "0 grasps"
        with pytest.raises(CheckpointError) as e:
            pred.predict(surface(), n_samples=16, remove_outliers=False, cloud_filter=filt)
        assert str(e.value).startswith(f"{part} checkpoint {ckpt / names}: 16 of 16 ")
        assert "NaN or infinite" in str(e.value)


def test_nan_weights_on_disk_fail_infer_in_one_line(tmp_path):
    save_small_networks(tmp_path)
    w = tmp_path / "gen" / "weights.pt"
    state = torch.load(w, weights_only=True)
    state = {k: v.fill_(float("nan")) if k.startswith("head.") else v for k, v in state.items()}
    torch.save(state, w)
    cfg = json.loads((tmp_path / "gen" / "config.json").read_text())
    from opengraspgen.io import file_sha256

    cfg["weights_sha256"] = file_sha256(w, 64)  # a consistent but broken checkpoint
    (tmp_path / "gen" / "config.json").write_text(json.dumps(cfg))
    np.save(tmp_path / "obj.npy", surface())
    for extra in ((), ("--no-cloud-filter",)):
        res = CliRunner().invoke(
            infer_mod.app, infer_args(tmp_path, tmp_path / "obj.npy", tmp_path / "o", *extra)
        )
        one_line(res, 2, str(tmp_path / "gen"))
        assert not (tmp_path / "o").exists()


# -- 5. a big cloud ------------------------------------------------------------------------------
def test_a_big_cloud_is_down_sampled_before_the_heavy_steps(ckpt, tmp_path, monkeypatch):
    pred = GraspPredictor.load(ckpt / "gen", ckpt / "disc")
    assert pred.max_points == 16 * pred.num_points == 4096
    big = surface(10_000, seed=2)
    seen, real = [], pc.remove_outliers

    def spy(points, *a, **k):  # the first O(N) step: it must see the down-sampled cloud
        seen.append(len(points))
        return real(points, *a, **k)

    monkeypatch.setattr(pc, "remove_outliers", spy)
    a = pred.predict(big, n_samples=16, seed=3)
    b = pred.predict(big, n_samples=16, seed=3)
    c = pred.predict(pred.downsample(big, 3), n_samples=16, seed=3)
    assert seen == [4096, 4096, 4096] and a.points_used <= 4096
    assert np.array_equal(a.poses, b.poses) and np.array_equal(a.poses, c.poses)
    assert np.array_equal(pred.downsample(big[:4096], 3), big[:4096])  # small clouds: untouched
    np.save(tmp_path / "big.npy", big)
    res = CliRunner().invoke(
        infer_mod.app, infer_args(ckpt, tmp_path / "big.npy", tmp_path / "o", "--seed", "3")
    )
    assert res.exit_code == 0, res.output
    want = (
        f"infer: {tmp_path / 'big.npy'}: 10000 points, down-sampled at random (seed 3) to 4096 "
        "(16 x the 256 points the networks see)"
    )
    assert [x for x in res.output.splitlines() if "down-sampled" in x] == [want]


def test_a_cloud_at_the_servers_point_limit_is_answered_in_time(ckpt):
    """The server's default --max-points, with its defaults (outlier removal and the cloud filter
    on): answered well inside the default --timeout (before: the k-NN filter and the cloud filter
    ran on all 10^6 points)."""
    pred = GraspPredictor.load(ckpt / "gen", ckpt / "disc")
    limits = Limits()
    service = GraspService(pred, load_description("franka_panda"), ckpt / "gen", ckpt / "disc")
    cloud = surface(limits.max_points, seed=5).astype(np.float32)
    r = parse_infer({"point_cloud": cloud, "max_tries": 1}, limits)
    t0 = time.monotonic()
    reply = service.infer(r, deadline=t0 + limits.timeout_s)
    assert time.monotonic() - t0 < limits.timeout_s / 6
    assert reply["tries"] == 1 and 0 < reply["points_used"] <= pred.max_points
    assert limits.max_points * 12 <= ServerConfig().max_bytes  # a float32 cloud at the limit fits


@pytest.mark.slow
def test_peak_rss_of_a_4m_point_infer(tmp_path):
    """`make infer` (pictures on) on a 4 M-point cloud with networks of params.yaml's size: peak
    RSS of the process (ru_maxrss). Before the down-sample: 12.6 GiB. Prints the number."""
    from experiments.serve import checkpoints

    gen, disc, _ = checkpoints(ROOT / "params.yaml", tmp_path / "none", tmp_path / "none", tmp_path)
    rng = np.random.default_rng(0)
    cloud = surface(4_000_000, seed=1) + rng.normal(0, 0.001, (4_000_000, 3))
    np.save(tmp_path / "big.npy", cloud.astype(np.float32))
    del cloud
    rss_mb, wall = peak_rss_mb(
        [sys.executable, "-m", "opengraspgen.deploy.infer", str(tmp_path / "big.npy"), *cli_args(out=tmp_path / "o", generator=gen, discriminator=disc)]
    )  # fmt: skip
    print(f"\npeak RSS of a 4 M-point infer: {rss_mb:.0f} MiB in {wall:.0f} s")
    assert rss_mb < 2000 and (tmp_path / "o" / "grasps.png").is_file()


def peak_rss_mb(cmd: list[str]) -> tuple[float, float]:
    """(peak RSS in MB, wall s) of `cmd`, run as the only child of a fresh Python."""
    probe = (
        "import resource, subprocess, sys, time; t = time.monotonic(); "
        "rc = subprocess.run(sys.argv[1:]).returncode; "
        "print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024, "
        "time.monotonic() - t, rc)"
    )
    out = subprocess.run(
        [sys.executable, "-c", probe, *cmd], capture_output=True, text=True, check=True
    )
    mb, wall, rc = out.stdout.split()[-3:]
    assert rc == "0", out.stderr[-2000:]
    return float(mb), float(wall)


# -- 6. the server: a timed-out request stops, a big message does not stall health ---------------
def test_a_timed_out_request_stops_its_worker(ckpt):
    pred = GraspPredictor.load(ckpt / "gen", ckpt / "disc")
    steps: list[float] = []

    def slow_step(module, args):  # 10 steps of 0.2 s: a 2 s try
        steps.append(time.monotonic())
        time.sleep(0.2)

    hook = pred.generator.head.register_forward_pre_hook(slow_step)
    service = GraspService(pred, load_description("franka_panda"), ckpt / "gen", ckpt / "disc")
    server = GraspServer(service, ServerConfig(port=0, workers=1, max_queue=0))
    stop, ready = threading.Event(), threading.Event()
    thread = threading.Thread(target=server.serve, args=(stop, lambda _: ready.set()))
    thread.start()
    c = None
    try:
        assert ready.wait(30)
        c = ProtocolClient(server.endpoint, timeout_ms=20_000)
        request = graspgen_infer(box_cloud(), num_grasps=16, max_tries=1, cloud_filter=False)
        t0 = time.monotonic()
        late = c.call({**request, "timeout_s": 0.3})
        assert late["error"].startswith("timeout: no result within 0.3 s")
        time.sleep(1.0)  # the old worker ran its whole try (2 s, 10 steps) after the timeout
        assert len(steps) <= 3 and steps[-1] - t0 < 0.8, [round(s - t0, 2) for s in steps]
        hook.remove()
        t1 = time.monotonic()
        ok = c.call(request)  # the one worker is free at once
        assert ok["num_grasps"] == 16 and time.monotonic() - t1 < 5
    finally:
        if c is not None:
            c.close()
        stop.set()
        thread.join(30)


def test_health_answers_while_a_big_message_is_decoded(ckpt, tmp_path):
    """A 27 MiB list-of-lists cloud (10^6 points): the C unpacker held the GIL, and so the broker,
    for the whole decode (0.85 s on an idle machine, 2.4 s on a busy one). The decoded path's
    replies are tested in tests/test_serve.py (test_a_big_list_cloud_is_decoded_off_the_broker)."""
    args = server_args(ckpt, "--max-points", "1000000", "--max-bytes", str(40 * 2**20))
    cloud = surface(1_000_000, seed=3).tolist()
    big = msgpack.packb(
        {**graspgen_infer(np.zeros((1, 3))), "point_cloud": cloud}, default=nd_encode
    )
    del cloud
    assert len(big) > 25 * 2**20
    srv = ServerProcess(args, tmp_path / "server.log")
    d = ProtocolClient(srv.endpoint, kind=zmq.DEALER)
    h = ProtocolClient(srv.endpoint)
    try:
        assert h.call({"action": "health"}) == {"status": "ok"}
        d.sock.send_multipart([b"", big])
        time.sleep(0.15)  # the message is in: the server is decoding it
        waits = []
        for _ in range(5):
            t0 = time.monotonic()
            assert h.call({"action": "health"}) == {"status": "ok"}
            waits.append(time.monotonic() - t0)
            time.sleep(0.05)
        assert max(waits) < 0.5, waits
    finally:
        d.close()
        h.close()
        srv.stop(signal.SIGKILL)  # not worth waiting for the decode (~5 s)


# -- 7. metadata names no absolute path ----------------------------------------------------------
def strings(obj) -> list[str]:
    if isinstance(obj, dict):
        return [s for v in obj.values() for s in strings(v)]
    if isinstance(obj, (list, tuple)):
        return [s for v in obj for s in strings(v)]
    return [obj] if isinstance(obj, str) else []


def test_metadata_names_no_absolute_path(ckpt, tmp_path, monkeypatch):
    pred = GraspPredictor.load(ckpt / "gen", ckpt / "disc")
    yaml_path = tmp_path / "my_hand.yaml"
    yaml_path.write_text((ROOT / "src/opengraspgen/grippers/data/franka_panda.yaml").read_text())
    desc = GripperParams(str(yaml_path)).load()
    assert os.path.isabs(desc.source)
    meta = GraspService(pred, desc, ckpt / "gen", ckpt / "disc").metadata
    assert not [s for s in strings(meta) if "/" in s and os.path.isabs(s)], meta
    assert meta["generator"] == "gen" and meta["discriminator"] == "disc"  # outside the cwd
    assert meta["gripper"]["source"] == "my_hand.yaml"
    assert (
        len(meta["generator_sha256"]) == 16
        and meta["generator_sha256"] != meta["discriminator_sha256"]
    )
    assert pred.sources == ("gen", "disc")  # as its NaN-output errors name them to clients
    monkeypatch.chdir(ckpt.parent)  # inside the working folder (the repository): relative
    meta = GraspService(pred, desc, ckpt / "gen", ckpt / "disc").metadata
    assert meta["generator"] == f"{ckpt.name}/gen"


@pytest.mark.slow
def test_server_numbers_on_networks_of_params_size(tmp_path):
    """The numbers of docs/serving.md, "What each fault gives", on networks of params.yaml's size
    (untrained; one worker): health latency while a 10^6-point list cloud is decoded, the time a
    10^6-point request takes (ndarray and list, GraspGen's defaults), and how soon the one worker
    takes the next request after a timeout. Prints them."""
    from experiments.serve import checkpoints

    from opengraspgen.deploy.wire import packb

    gen, disc, _ = checkpoints(ROOT / "params.yaml", tmp_path / "none", tmp_path / "none", tmp_path)
    args = cli_args(generator=gen, discriminator=disc, workers="1")
    pts = surface(1_000_000).astype(np.float32)
    defaults = graspgen_infer(pts)  # 200 grasps, min_grasps 40, max_tries 6, outliers removed
    with ServerProcess(args, tmp_path / "server.log") as srv:
        c = ProtocolClient(srv.endpoint, timeout_ms=120_000)
        d = ProtocolClient(srv.endpoint, timeout_ms=120_000, kind=zmq.DEALER)
        try:
            took = {}
            for name, cloud in (("ndarray", pts), ("list", pts.tolist())):
                t0 = time.monotonic()
                reply = c.send_raw(packb({**defaults, "point_cloud": cloud}))
                took[name] = time.monotonic() - t0
                assert "error" not in reply, reply
            big = packb({**defaults, "point_cloud": pts.tolist(), "max_tries": 1})
            d.sock.send_multipart([b"", big])
            waits, t0 = [], time.monotonic()
            while time.monotonic() - t0 < 3:
                t = time.monotonic()
                assert c.call({"action": "health"}) == {"status": "ok"}
                waits.append(time.monotonic() - t)
                time.sleep(0.05)
            d.sock.recv_multipart()
            small = {**graspgen_infer(pts[:2048]), "max_tries": 1, "remove_outliers": False}
            small["cloud_filter"] = False
            t = time.monotonic()
            c.send_raw(packb(small))
            alone = time.monotonic() - t
            long = {**small, "num_grasps": 4000, "max_tries": 20, "grasp_threshold": 2.0}
            late = c.call({**long, "cloud_filter": True, "timeout_s": 1.0})
            t = time.monotonic()
            c.send_raw(packb(small))
            after = time.monotonic() - t
        finally:
            c.close()
            d.close()
    print(
        f"\n10^6 points, GraspGen's defaults: ndarray {took['ndarray']:.1f} s, list "
        f"{took['list']:.1f} s\nhealth during a {len(big) / 2**20:.1f} MiB list decode: max "
        f"{max(waits) * 1000:.0f} ms, median {np.median(waits) * 1000:.1f} ms ({len(waits)} probes)"
        f"\nafter a timeout ({late['error']!r}) the one worker answered the next request in "
        f"{after:.2f} s (alone: {alone:.2f} s)"
    )
    assert max(took.values()) < 30 and max(waits) < 0.5 and after < alone + 2
