"""The label stage end to end on tiny real inputs: determinism, resume after a kill, Ray, kappa.

Objects, parts, sampler and simulator are the real ones (params.yaml's calibrated protocol); only
the sizes are small (few objects, few grasps)."""

from __future__ import annotations

import dataclasses
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml
from typer.testing import CliRunner

from opengraspgen.config import load_section
from opengraspgen.decompose import DecomposeParams, run_decompose
from opengraspgen.grippers import GripperParams
from opengraspgen.label import LabelParams, run_label
from opengraspgen.objects.build import ObjectsParams, build_objects
from opengraspgen.sampler import SamplerParams
from opengraspgen.shards import ShardError, list_shards, read_shards
from opengraspgen.sim import SimParams
from opengraspgen.smoke import deep_merge

ROOT = Path(__file__).resolve().parents[1]
N_GRASPS = 12
OVERRIDES = {
    "objects": {
        "procedural": {"families": ["box", "cylinder", "mug", "torus"], "count": 1},
        "ycb": {"enabled": False},
        "workers": 1,
    },
    "decompose": {"workers": 1},
    "sampler": {"n_grasps": N_GRASPS},
    "label": {"workers": 1, "executor": "local"},
}


@pytest.fixture(scope="module")
def workspace(tmp_path_factory):
    """A params file + objects + parts, shared by the tests of this module (read-only)."""
    ws = tmp_path_factory.mktemp("label")
    params = deep_merge(yaml.safe_load((ROOT / "params.yaml").read_text()), OVERRIDES)
    (ws / "params.yaml").write_text(yaml.safe_dump(params))
    p = ws / "params.yaml"
    gripper = load_section(p, "gripper", GripperParams).load()
    build_objects(load_section(p, "objects", ObjectsParams), gripper, ws / "objects")
    run_decompose(ws / "objects", ws / "parts", ws / "cache", load_section(p, "decompose", DecomposeParams))
    return ws


def _run(ws: Path, out: Path, **label_overrides):
    p = ws / "params.yaml"
    lp = dataclasses.replace(load_section(p, "label", LabelParams), **label_overrides)
    return run_label(
        ws / "objects",
        ws / "parts",
        out,
        load_section(p, "gripper", GripperParams).load(),
        load_section(p, "sampler", SamplerParams),
        load_section(p, "sim", SimParams),
        lp,
        progress=False,
    )


def _bytes(folder: Path) -> dict[str, bytes]:
    return {q.name: q.read_bytes() for q in list_shards(folder)}


@pytest.fixture(scope="module")
def reference(workspace):
    out = workspace / "ref"
    report, timings = _run(workspace, out)
    return out, report


def test_labels_every_object_with_the_schema(reference):
    out, report = reference
    table, metas = read_shards(out)
    assert report["n_objects"] == 4 and not report["objects_failed"]
    assert table.num_rows == 4 * N_GRASPS == report["n_grasps"]
    assert len({m.sim_params_hash for m in metas}) == 1
    assert set(table.column("source").to_pylist()) == {"offline"}


def test_two_runs_are_byte_identical(workspace, reference):
    out, report = reference
    again = workspace / "again"
    report2, _ = _run(workspace, again)
    assert _bytes(again) == _bytes(out)
    assert report2 == report


def test_resume_after_corruption_and_deletion(workspace, reference):
    out, _ = reference
    work = workspace / "resume"
    _run(workspace, work)
    shards = list_shards(work)
    shards[0].unlink()
    shards[1].write_bytes(shards[1].read_bytes()[:100])  # truncated, as a killed writer would not leave
    (work / ".x.parquet.tmp").write_bytes(b"leftover")
    _, timings = _run(workspace, work)
    assert timings["objects_resumed"] == 2 and timings["objects_run"] == 2
    assert _bytes(work) == _bytes(out)
    assert sorted(p.name for p in work.iterdir()) == sorted(_bytes(out))


def test_resume_after_sigkill_equals_uninterrupted_run(workspace, reference):
    out, _ = reference
    work = workspace / "killed"
    cmd = [
        sys.executable, "-m", "stages.label", "--params", str(workspace / "params.yaml"),
        "--objects", str(workspace / "objects"), "--parts", str(workspace / "parts"), "--out", str(work),
        "--report", str(workspace / "killed-report.json"), "--timings", str(workspace / "killed-t.json"),
    ]
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    deadline = time.time() + 120
    while time.time() < deadline and not (work.is_dir() and list(work.glob("*.parquet"))):
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    assert len(list(work.glob("*.parquet"))) < 4, "the run finished before it could be killed"
    subprocess.run(cmd, cwd=ROOT, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    assert _bytes(work) == _bytes(out)


def test_changed_params_relabel_everything(workspace, reference):
    out, _ = reference
    work = workspace / "reseed"
    _run(workspace, work)
    _, timings = _run(workspace, work, seed=12345)
    assert timings["objects_resumed"] == 0 and timings["objects_run"] == 4
    assert _bytes(work) != _bytes(out)


def test_two_local_processes_match_one(workspace, reference):
    out, _ = reference
    work = workspace / "two"
    _run(workspace, work, workers=2)
    assert _bytes(work) == _bytes(out)


@pytest.mark.ray
def test_ray_executor_matches_local(workspace, reference):
    out, report = reference
    work = workspace / "ray"
    report_ray, _ = _run(workspace, work, executor="ray", workers=2)
    assert _bytes(work) == _bytes(out)
    assert report_ray == report


def test_stage_cli_and_kappa_cli(workspace, tmp_path):
    from stages import kappa as kappa_stage
    from stages import label as label_stage

    shards = tmp_path / "shards"
    res = CliRunner().invoke(label_stage.app, [
        "--params", str(workspace / "params.yaml"), "--objects", str(workspace / "objects"),
        "--parts", str(workspace / "parts"), "--out", str(shards),
        "--report", str(tmp_path / "report.json"), "--timings", str(tmp_path / "timings.json"),
    ])
    assert res.exit_code == 0, res.output
    assert "label: 4 objects" in res.output
    res = CliRunner().invoke(kappa_stage.app, [
        "--params", str(workspace / "params.yaml"), "--objects", str(workspace / "objects"),
        "--shards", str(shards), "--out", str(tmp_path / "kappa.json"),
    ])
    if res.exit_code != 0:  # only possible when no train object got a positive: say so
        assert "no objects with positive grasps" in res.output
    else:
        import json

        k = json.loads((tmp_path / "kappa.json").read_text())
        assert 1.0 < k["kappa"] < 100.0


def test_bad_params_key_is_named(workspace, tmp_path):
    from stages import label as label_stage

    raw = yaml.safe_load((workspace / "params.yaml").read_text())
    raw["sim"]["timestepp"] = raw["sim"].pop("timestep")
    bad = tmp_path / "params.yaml"
    bad.write_text(yaml.safe_dump(raw))
    res = CliRunner().invoke(label_stage.app, ["--params", str(bad), "--out", str(tmp_path / "s")])
    assert res.exit_code == 2
    assert "sim.timestepp: unknown key" in res.output


def test_corrupt_shard_named_on_read(reference, tmp_path):
    out, _ = reference
    victim = tmp_path / list_shards(out)[0].name
    victim.write_bytes(list_shards(out)[0].read_bytes()[:-20])
    with pytest.raises(ShardError, match=victim.name):
        read_shards(tmp_path)
