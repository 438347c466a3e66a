"""The grasp server (opengraspgen.deploy.serve) against a GraspGen-protocol client written here from the
protocol description alone (a plain zmq REQ socket, msgpack, the msgpack-numpy array layout; not
opengraspgen.deploy.client or opengraspgen.deploy.wire), plus our torch-free client and the server's defences.
The models are the small untrained checkpoints of tests/test_infer.py; the server is a real
process on 127.0.0.1; every socket wait is bounded."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time

import msgpack
import numpy as np
import pytest
import trimesh
import zmq
from experiments.serve import ServerProcess
from typer.testing import CliRunner

from opengraspgen.deploy.predictor import GraspPredictor
from opengraspgen.deploy.serve import app as serve_app
from tests.helpers import (
    ProtocolClient,
    box_cloud,
    cli_args,
    graspgen_infer,
    infer_args,
    nd_decode,
    nd_encode,
    server_args,
)

# -- a GraspGen client from the protocol description only -------------------------------------


@pytest.fixture(scope="module")
def server(ckpt, tmp_path_factory):
    srv = ServerProcess(server_args(ckpt), tmp_path_factory.mktemp("serve") / "server.log")
    yield srv
    assert srv.stop() == 0, srv.log.read_text()[-2000:]


@pytest.fixture
def client(server):
    c = ProtocolClient(server.endpoint)
    yield c
    c.close()


def test_graspgen_client_protocol(server, client):
    assert client.call({"action": "health"}) == {"status": "ok"}
    meta = client.call({"action": "metadata"})
    assert {"gripper_name", "model_name", "gripper_config"} <= meta.keys() and meta[
        "gripper_name"
    ] == "franka_panda"
    assert (
        meta["gripper"]["max_opening"] == pytest.approx(0.08)
        and meta["limits"]["max_points"] == 20000
    )
    r = client.call(graspgen_infer(box_cloud()))
    assert {"grasps", "confidences", "num_grasps", "timing"} <= r.keys()
    g, c = r["grasps"], r["confidences"]
    assert (
        g.dtype == np.float32
        and c.dtype == np.float32
        and g.shape == (100, 4, 4)
        and c.shape == (100,)
    )
    assert (
        r["num_grasps"] == 100
        and isinstance(r["timing"]["infer_ms"], float)
        and r["timing"]["infer_ms"] > 0
    )
    assert np.all(np.diff(c) <= 0) and np.all((c >= 0) & (c <= 1))
    R = g[:, :3, :3].astype(np.float64)
    assert np.allclose(R.transpose(0, 2, 1) @ R, np.eye(3), atol=1e-5) and np.allclose(
        np.linalg.det(R), 1, atol=1e-5
    )
    assert np.array_equal(g[:, 3], np.tile([0, 0, 0, 1], (100, 1)))
    assert r["widths"].shape == (100,) and r["tries"] == 1  # our extras
    empty = client.call(
        graspgen_infer(box_cloud(), grasp_threshold=1.0, max_tries=2)
    )  # nothing scores 1.0
    assert (
        empty["num_grasps"] == 0
        and empty["grasps"].shape == (0, 4, 4)
        and empty["confidences"].shape == (0,)
    )


def test_graspgen_try_loop_and_threshold(client):
    pts = box_cloud()
    r = client.call(
        graspgen_infer(pts, num_grasps=50, topk_num_grasps=10)
    )  # 10 per try until >= 40
    assert r["num_grasps"] == 40 and r["tries"] == 4 and np.all(np.diff(r["confidences"]) <= 0)
    assert (
        client.call(graspgen_infer(pts, num_grasps=50, topk_num_grasps=10, min_grasps=0))[
            "num_grasps"
        ]
        == 10
    )
    f = client.call(
        graspgen_infer(pts, num_grasps=32, max_tries=1, cloud_filter=True)
    )  # our extra key
    assert f["filtered_out"] > 0 and f["num_grasps"] + f["filtered_out"] == 32
    t = float(np.median(r["confidences"]))
    th = client.call(graspgen_infer(pts, num_grasps=50, grasp_threshold=t, max_tries=1))
    assert th["num_grasps"] >= 1 and np.all(th["confidences"] >= t)


def test_serves_what_the_predictor_predicts(ckpt, client):
    pts = box_cloud(600, seed=3)
    want = GraspPredictor.load(ckpt / "gen", ckpt / "disc").predict(
        pts, n_samples=32, top_k=10, remove_outliers=False, seed=5
    )
    got = client.call(
        graspgen_infer(
            pts, num_grasps=32, topk_num_grasps=10, max_tries=1, remove_outliers=False, seed=5
        )
    )
    assert np.allclose(got["grasps"], want.poses, atol=1e-6) and np.allclose(
        got["confidences"], want.scores, atol=1e-6
    )
    assert got["points_used"] == 600


def test_a_big_list_cloud_is_decoded_off_the_broker_and_answered_the_same(server, client):
    """A list-of-lists cloud of 20 000 points (a 560 kB message: the decoder thread's path, over
    serve.INLINE_BYTES) gets the reply its ndarray form (240 kB: decoded in the broker) gets;
    both are down-sampled to the predictor's max_points (16 x 256) first, seeded by `seed`."""
    from opengraspgen.deploy.serve import INLINE_BYTES

    pts = np.resize(box_cloud(5000, seed=6), (20000, 3))
    kw = {"num_grasps": 16, "max_tries": 1, "seed": 4}
    as_list = msgpack.packb(graspgen_infer(pts, **kw) | {"point_cloud": pts.tolist()})
    assert (
        len(as_list)
        > INLINE_BYTES
        > len(msgpack.packb(graspgen_infer(pts, **kw), default=nd_encode))
    )
    a, b = client.send_raw(as_list), client.call(graspgen_infer(pts, **kw))
    assert "error" not in a, a
    assert np.array_equal(a["grasps"], b["grasps"]) and a["points_used"] == b["points_used"]
    assert b["points_used"] <= 4096
    deadline = time.monotonic() + 10
    while "20000 points down-sampled" not in server.log.read_text() and time.monotonic() < deadline:
        time.sleep(0.1)
    assert "serve: 20000 points down-sampled at random (seed 4) to 4096" in server.log.read_text()


def bad_messages():
    cloud = box_cloud(300)
    ok = graspgen_infer(cloud)

    def pk(obj):
        return msgpack.packb(obj, use_bin_type=True, default=nd_encode)

    # 12 bytes of data claiming 10^8 points
    claim = {**nd_encode(np.zeros((1, 3), "<f4")), b"shape": [100_000_000, 3]}
    pickled = {b"nd": True, b"type": "|O", b"kind": b"O", b"shape": [1], b"data": b"\x80\x04K\x01."}
    return {
        "garbage": (os.urandom(200), "not a msgpack"),
        "empty": (b"", "not a msgpack"),
        "not a map": (pk([1, 2]), "msgpack map"),
        "missing action": (pk({"point_cloud": cloud}), "missing 'action'"),
        "unknown action": (pk({"action": "dance"}), "Unknown action"),
        "missing cloud": (pk({"action": "infer"}), "Missing required field 'point_cloud'"),
        "wrong shape": (
            pk({**ok, "point_cloud": cloud[:, :2]}),
            r"must be \(N, 3\), got \(300, 2\)",
        ),
        "wrong dtype": (pk({**ok, "point_cloud": cloud.astype(np.complex64)}), "real numbers"),
        "strings": (pk({**ok, "point_cloud": [["x", "y", "z"]] * 3}), "array of numbers"),
        "NaN": (
            pk({**ok, "point_cloud": np.where(np.arange(300)[:, None] == 5, np.nan, cloud)}),
            "1 of 300 points are NaN",
        ),
        "empty cloud": (pk({**ok, "point_cloud": np.zeros((0, 3), np.float32)}), "empty"),
        "10^8 points claimed": (
            pk({"action": "infer", "point_cloud": claim}),
            "needs 1200000000 bytes",
        ),
        "over max points": (
            pk({**ok, "point_cloud": np.resize(cloud, (20001, 3))}),
            "more than this server's limit of 20000",
        ),
        "pickled array": (pk({"action": "infer", "point_cloud": pickled}), "numeric dtypes only"),
        "too few points": (
            pk({**ok, "point_cloud": cloud[:20], "remove_outliers": False}),
            "at least 64",
        ),
        "num_grasps text": (pk({**ok, "num_grasps": "many"}), "num_grasps must be a number"),
        "num_grasps huge": (pk({**ok, "num_grasps": 10**9}), r"num_grasps must be in \[1, 4000\]"),
        "num_grasps fraction": (pk({**ok, "num_grasps": 2.5}), "num_grasps must be an integer"),
        "topk zero": (pk({**ok, "topk_num_grasps": 0}), "or -1"),
        "max_tries zero": (pk({**ok, "max_tries": 0}), "max_tries must be in"),
        "threshold NaN": (pk({**ok, "grasp_threshold": float("nan")}), "finite"),
        "flag text": (pk({**ok, "remove_outliers": "yes"}), "true or false"),
        "truncated": (pk(ok)[:-50], "not a msgpack"),
    }


@pytest.mark.parametrize("name", list(bad_messages()))
def test_bad_requests_are_answered_with_an_error(server, client, name):
    raw, match = bad_messages()[name]
    reply = client.send_raw(raw)
    assert list(reply) == ["error"], reply
    assert re.search(match, reply["error"]), reply["error"]
    assert client.call({"action": "health"}) == {"status": "ok"}


def test_oversize_message_is_dropped_below_python_and_the_server_stays_up(server):
    c = ProtocolClient(server.endpoint, timeout_ms=1500)
    c.sock.send(bytes(1_000_001))  # over --max-bytes: ZMQ disconnects the peer
    with pytest.raises(zmq.Again):
        c.sock.recv()
    c.close()
    c = ProtocolClient(server.endpoint)
    assert c.call({"action": "health"}) == {"status": "ok"}
    d = ProtocolClient(server.endpoint, kind=zmq.DEALER)  # extra frames after the body
    d.sock.send_multipart([b"", msgpack.packb({"action": "health"}), b"more"])
    assert "one message frame" in msgpack.unpackb(d.sock.recv_multipart()[-1])["error"]
    d.close()
    c.close()


def test_slow_request_does_not_block_others_and_timeouts_answer(server):
    slow = ProtocolClient(server.endpoint, kind=zmq.DEALER)
    slow.sock.send_multipart(
        [
            b"",
            msgpack.packb(
                graspgen_infer(
                    box_cloud(),
                    num_grasps=4000,
                    topk_num_grasps=-1,
                    grasp_threshold=2.0,
                    max_tries=3,
                ),
                default=nd_encode,
            ),
        ]
    )
    fast = ProtocolClient(server.endpoint)
    t0 = time.monotonic()
    assert fast.call({"action": "health"}) == {"status": "ok"}
    r = fast.call(graspgen_infer(box_cloud(), num_grasps=16, max_tries=1))
    fast_s = time.monotonic() - t0
    assert r["num_grasps"] == 16
    slow_reply = msgpack.unpackb(slow.sock.recv_multipart()[-1], object_hook=nd_decode)
    slow_s = time.monotonic() - t0
    assert slow_reply["num_grasps"] == 0 and slow_reply["tries"] == 3 and fast_s < slow_s
    late = fast.call(
        graspgen_infer(
            box_cloud(), num_grasps=4000, max_tries=20, grasp_threshold=2.0, timeout_s=0.05
        )
    )
    assert late["error"].startswith("timeout: no result within 0.05 s")
    assert fast.call({"action": "health"}) == {"status": "ok"}
    slow.close()
    fast.close()


KILLED = """
import sys, time, msgpack, numpy as np, zmq
s = zmq.Context().socket(zmq.REQ)
s.connect(sys.argv[1])
pts = np.random.default_rng(0).uniform(-0.04, 0.04, (2000, 3)).astype("<f4")
arr = {b"nd": True, b"type": "<f4", b"kind": b"", b"shape": [2000, 3], b"data": pts.tobytes()}
s.send(msgpack.packb({"action": "infer", "point_cloud": arr, "num_grasps": 4000, "max_tries": 2,
                      "grasp_threshold": 2.0, "remove_outliers": False}))
print("sent", flush=True)
time.sleep(60)
"""


def test_client_killed_mid_request_then_good_requests_are_answered(server, client):
    p = subprocess.Popen(
        [sys.executable, "-c", KILLED, server.endpoint], stdout=subprocess.PIPE, text=True
    )
    assert p.stdout.readline().strip() == "sent"
    time.sleep(0.1)
    p.kill()
    p.wait(10)
    p.stdout.close()
    pts = box_cloud()
    ref = client.call(graspgen_infer(pts, num_grasps=20, max_tries=1, seed=1))
    for _ in range(3):
        again = client.call(graspgen_infer(pts, num_grasps=20, max_tries=1, seed=1))
        assert np.array_equal(again["grasps"], ref["grasps"]) and np.array_equal(
            again["confidences"], ref["confidences"]
        )


def test_concurrent_clients_each_get_their_own_answer(server, client):
    import threading

    pts = box_cloud()
    want = {
        s: client.call(graspgen_infer(pts, num_grasps=24, max_tries=1, seed=s))["confidences"]
        for s in range(4)
    }
    got, errors = {}, []

    def run(seed):
        c = ProtocolClient(server.endpoint)
        try:
            for _ in range(3):
                got.setdefault(seed, []).append(
                    c.call(graspgen_infer(pts, num_grasps=24, max_tries=1, seed=seed))[
                        "confidences"
                    ]
                )
        except Exception as e:  # noqa: BLE001 - reported below
            errors.append(repr(e))
        finally:
            c.close()

    threads = [threading.Thread(target=run, args=(s,)) for s in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(120)
    assert not errors and all(np.allclose(c, want[s], atol=1e-6) for s in range(4) for c in got[s])


def test_one_log_line_per_request(server, client):
    client.call(graspgen_infer(box_cloud(777), num_grasps=12, max_tries=1))
    client.call({"action": "nope"})
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline:
        log = server.log.read_text()
        if "points=777" in log and "'nope'" in log:
            break
        time.sleep(0.1)
    assert "action=infer points=777 grasps=12 ms=" in log and "status=ok" in log
    assert (
        "action=? points=0 grasps=0" in log and "status=error error=\"Unknown action: 'nope'" in log
    )


# -- our client ---------------------------------------------------------------------------------
BLOCK = """
import importlib.abc, sys
class Block(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in ("torch", "mujoco"):
            raise ImportError(f"{name} is blocked in this test")
sys.meta_path.insert(0, Block())
import runpy
sys.argv = ["opengraspgen.deploy.client", *sys.argv[1:]]
try:
    runpy.run_module("opengraspgen.deploy.client", run_name="__main__")
finally:
    assert not {"torch", "mujoco"} & set(sys.modules), "heavy import"
"""


def run_blocked(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-c", BLOCK, *args],
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )


def client_args(cloud, out, server, *options: str) -> list[str]:
    """`opengraspgen.deploy.client` arguments: `cloud` to `server`, the grasps into `out`, then
    `options`."""
    return [str(cloud), *cli_args(out=out, host=server.host, port=server.port), *options]


def test_client_needs_neither_torch_nor_mujoco(server, tmp_path):
    assert run_blocked("--help").returncode == 0
    trimesh.creation.box((0.05, 0.04, 0.12)).export(tmp_path / "box.obj")
    opts = [*cli_args(samples=20, top_k=5), "--no-cloud-filter", "--pictures"]
    r = run_blocked(*client_args(tmp_path / "box.obj", tmp_path / "o", server, *opts))
    assert r.returncode == 0, r.stderr
    g = json.loads((tmp_path / "o/grasps.json").read_text())
    assert len(g["poses"]) == 5 and g["gripper"] == "franka_panda" and g["input"] == "box.obj"
    assert (tmp_path / "o/grasps.png").stat().st_size > 10_000
    down = run_blocked(
        str(tmp_path / "box.obj"), "--out", str(tmp_path / "x"), "--port", "1", "--timeout", "0.5"
    )
    assert down.returncode == 2 and down.stderr.strip().startswith(
        "error: no reply from tcp://127.0.0.1:1 within 0.5 s"
    )
    assert len(down.stderr.strip().splitlines()) == 1


def test_client_writes_what_make_infer_writes(ckpt, server, tmp_path):
    from opengraspgen.deploy.client import app as client_app
    from opengraspgen.deploy.infer import app as infer_app

    np.save(tmp_path / "obj.npy", box_cloud(500, seed=4))
    opts = [*cli_args(samples=20, top_k=5, seed=2), "--no-remove-outliers", "--no-cloud-filter"]
    cloud = tmp_path / "obj.npy"
    a = CliRunner().invoke(
        infer_app, infer_args(cloud, tmp_path / "i", ckpt, "--no-pictures", *opts)
    )
    b = CliRunner().invoke(client_app, client_args(cloud, tmp_path / "c", server, *opts))
    assert a.exit_code == 0 and b.exit_code == 0, a.output + b.output
    gi, gc = (json.loads((tmp_path / d / "grasps.json").read_text()) for d in ("i", "c"))
    assert gi.keys() == gc.keys() and {
        k: gi[k] for k in ("input", "frame", "gripper", "points_used")
    } == {k: gc[k] for k in ("input", "frame", "gripper", "points_used")}
    assert np.allclose(gi["poses"], gc["poses"], atol=1e-6) and np.allclose(
        gi["scores"], gc["scores"], atol=1e-6
    )
    zi, zc = np.load(tmp_path / "i/grasps.npz"), np.load(tmp_path / "c/grasps.npz")
    assert np.allclose(zi["poses"], zc["poses"], atol=1e-6) and np.allclose(
        zi["scores"], zc["scores"], atol=1e-6
    )


def test_client_on_a_full_disk_keeps_the_old_set(server, tmp_path, monkeypatch):
    """As `make infer`: the client's files are written whole or not at all."""
    import errno

    from opengraspgen.deploy import client as client_mod

    np.save(tmp_path / "obj.npy", box_cloud(500, seed=4))
    args = client_args(
        tmp_path / "obj.npy", tmp_path / "c", server, "--samples", "8", "--no-cloud-filter"
    )
    assert CliRunner().invoke(client_mod.app, args).exit_code == 0
    old = {p.name: p.read_bytes() for p in (tmp_path / "c").iterdir()}
    real = client_mod.write_json

    def full(path, obj):  # grasps.json is written, then the disk is full
        real(path, obj)
        raise OSError(errno.ENOSPC, "No space left on device", str(path))

    monkeypatch.setattr(client_mod, "write_json", full)
    res = CliRunner().invoke(client_mod.app, [*args, "--seed", "3"])
    assert res.exit_code == 1 and res.output.count("\n") == 1, res.output
    assert res.output.startswith(f"error: {tmp_path / 'c'}: No space left on device")
    assert {p.name: p.read_bytes() for p in (tmp_path / "c").iterdir()} == old
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c", "obj.npy"]


# -- the CLI and its stop ------------------------------------------------------------------------
def test_serve_cli_help_and_one_line_errors(tmp_path):
    r = CliRunner().invoke(serve_app, ["--help"])
    assert r.exit_code == 0 and "GraspGen" in r.output and "--max-points" in r.output
    bad = CliRunner().invoke(serve_app, ["--workers", "0"])
    assert bad.exit_code == 2 and "--workers must be >= 1" in bad.output
    missing = CliRunner().invoke(serve_app, ["--generator", str(tmp_path / "none"), "--port", "0"])
    assert missing.exit_code == 2 and str(tmp_path / "none") in missing.output


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "SIGINT"])
def test_busy_then_signal_finishes_running_requests_and_exits_0(ckpt, tmp_path, sig):
    srv = ServerProcess(
        server_args(ckpt, "--grace", "30", "--workers", "1", "--max-queue", "0"),
        tmp_path / "server.log",
    )
    try:
        d = ProtocolClient(srv.endpoint, kind=zmq.DEALER)
        d.sock.send_multipart(
            [
                b"",
                msgpack.packb(
                    graspgen_infer(box_cloud(), num_grasps=2000, max_tries=2, grasp_threshold=2.0),
                    default=nd_encode,
                ),
            ]
        )
        d.sock.send_multipart(
            [b"", msgpack.packb({"action": "health"})]
        )  # same pipe: read after the infer
        assert msgpack.unpackb(d.sock.recv_multipart()[-1]) == {"status": "ok"}
        other = ProtocolClient(srv.endpoint)  # the one worker is taken and no queue is allowed
        assert other.call(graspgen_infer(box_cloud(), num_grasps=8))["error"].startswith(
            "server busy: 1 infer"
        )
        other.close()
        srv.proc.send_signal(sig)  # the infer is running now
        reply = msgpack.unpackb(d.sock.recv_multipart()[-1], object_hook=nd_decode)
        assert reply["num_grasps"] == 0 and reply["tries"] == 2
        d.close()
        assert srv.proc.wait(60) == 0
        log = srv.log.read_text()
        assert "serve: stopping" in log and "serve: stopped after" in log
    finally:
        srv.stop(signal.SIGKILL)


# -- the bench's probes, on the small server (the whole `experiments.serve --smoke` run is slow) ------
def test_bench_probes_pass_on_the_small_server(server):
    from experiments import serve as bench

    request = {
        "action": "infer",
        "point_cloud": bench.bench_cloud(1024),
        "num_grasps": 32,
        "max_tries": 1,
        "remove_outliers": False,
        "cloud_filter": False,
    }
    with server.client() as c:
        reference = c.request(request)
    rss = bench.soak(server, request, 500)
    assert len(rss["rss_mb_samples"]) == 1 and rss["rss_mb_end"] > 50
    killed = bench.killed_client(server, request, reference)
    assert killed["client_killed"] and killed["server_alive"] and killed["good_after_correct"] == 3
    storm = bench.storm(server, request, reference, 1, 4, max_points=20000, max_bytes=1_000_000)
    assert storm["bad_answered_error"] == storm["bad_sent"] == len(storm["bad_kinds"]) + 1, storm[
        "bad_not_answered"
    ]
    assert storm["good_correct"] == storm["good_sent"] == 4 and storm["oversize_dropped"] == 1
    assert storm["server_alive_after"]


@pytest.mark.slow
def test_bench_serve_smoke(tmp_path):
    out = tmp_path / "serve.json"
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "experiments.serve",
            "--smoke",
            *cli_args(out=out, generator=tmp_path / "none", discriminator=tmp_path / "none"),
        ],
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )
    assert r.returncode == 0, r.stderr[-3000:]
    report = json.loads(out.read_text())
    assert all(report["checks"].values()), report["checks"]
    assert (
        set(report["latency"]) == {"1", "2", "8"} and report["weights"] == "untrained (random init)"
    )


def test_the_cores_are_shared_by_the_requests_in_flight():
    """ThreadShare: one request alone gets every core, two get half each, and the count comes
    back when they end (torch's thread count is process-wide: set at each start and end)."""
    import threading

    from opengraspgen.deploy.serve import ThreadShare

    calls: list[int] = []
    share = ThreadShare(4, calls.append)
    with share:
        assert calls[-1] == 4
        with share:
            assert calls[-1] == 2
            with share:
                assert calls[-1] == 1  # 4 // 3
            assert calls[-1] == 2  # two left in flight
        assert calls[-1] == 4
    assert share.running == 0 and calls[-1] == 4
    # from many threads at once: the count never goes wrong
    barrier = threading.Barrier(8)

    def run() -> None:
        barrier.wait()
        for _ in range(200):
            with share:
                pass

    ts = [threading.Thread(target=run) for _ in range(8)]
    for t in ts:
        t.start()
    for t in ts:
        t.join()
    assert share.running == 0 and calls[-1] == 4
    assert min(calls) >= 1
