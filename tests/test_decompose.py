"""The decompose stage: CoACD parts, fallbacks, cache, determinism, the parts file, the CLI.

Meshes are tiny (a box, an L-shape) and CoACD runs at a cheap setting, so each CoACD call costs
mostly the start of its child process (~1 s)."""

from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import trimesh
import yaml
from stages.decompose import app
from typer.testing import CliRunner

from opengraspgen.config import ParamsError, from_dict, to_dict
from opengraspgen.objects.manifest import ObjectRecord, write_manifest
from opengraspgen.parts.decompose import (
    CoacdSetting,
    DecomposeParams,
    decompose_mesh,
    part_quality,
    run_decompose,
)
from opengraspgen.parts.format import PartsError, load_parts, parts_to_bytes, read_parts

SETTING = CoacdSetting(
    threshold=0.05,
    max_convex_hull=8,
    preprocess_mode="off",
    preprocess_resolution=30,
    resolution=500,
    mcts_iterations=20,
    mcts_nodes=10,
    mcts_max_depth=2,
    merge=True,
    decimate=False,
    max_ch_vertex=64,
    seed=0,
)
PARAMS = DecomposeParams(
    coacd=SETTING,
    coarse=dataclasses.replace(SETTING, threshold=0.2, max_convex_hull=2),
    time_limit_s=60.0,
    coarse_time_limit_s=60.0,
    min_part_volume=1e-12,
    quality_samples=5000,
    workers=1,
)


def l_shape() -> trimesh.Trimesh:
    """Two 2 cm bars joined at a corner: concave, so one convex hull is a poor fit."""
    a = trimesh.creation.box((0.06, 0.02, 0.02))
    b = trimesh.creation.box((0.02, 0.06, 0.02))
    b.apply_translation((-0.02, 0.02, 0.0))
    return trimesh.boolean.union([a, b], engine="manifold")


def offset_box() -> trimesh.Trimesh:
    box = trimesh.creation.box((0.05, 0.03, 0.02))
    box.apply_translation((0.1, -0.2, 0.3))  # not centred: parts must stay in the mesh frame
    return box


def _record(oid: str, file: str, status: str = "ok") -> ObjectRecord:
    return ObjectRecord(
        id=oid,
        source="procedural",
        name=oid,
        file=file,
        scale=1.0,
        density=150.0,
        mass=0.1,
        volume=1e-4,
        com=(0.0, 0.0, 0.0),
        inertia=((1e-4, 0, 0), (0, 1e-4, 0), (0, 0, 1e-4)),
        extents=(0.05, 0.05, 0.05),
        split="train",
        status=status,
        reason="",
    )


@pytest.fixture(scope="module")
def objects_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("objects")
    (d / "meshes").mkdir()
    offset_box().export(d / "meshes" / "box.ply")
    l_shape().export(d / "meshes" / "ell.ply")
    (d / "meshes" / "broken.ply").write_bytes(b"ply\nthis is not a mesh\n")
    write_manifest(
        d,
        [
            _record("box", "meshes/box.ply"),
            _record("ell", "meshes/ell.ply"),
            _record("broken", "meshes/broken.ply"),
            _record("rejected", "", status="rejected"),
        ],
    )
    return d


@pytest.fixture(scope="module")
def runs(objects_dir: Path, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """Three runs: fresh (cache A), fresh again in 2 processes (cache B), then cached (cache A).
    Each name maps to its output folder; "timings" maps each name to the run's timings."""
    root = tmp_path_factory.mktemp("runs")
    two = dataclasses.replace(PARAMS, workers=2)
    out: dict[str, Any] = {"root": root, "timings": {}}
    plan = [("fresh", "a", PARAMS), ("fresh2", "b", two), ("cached", "a", PARAMS)]
    for name, cache, params in plan:
        _, timings = run_decompose(
            objects_dir=objects_dir,
            out_dir=root / name,
            cache_dir=root / f"cache_{cache}",
            params=params,
            progress=False,
        )
        out[name], out["timings"][name] = root / name, timings
    return out


def _tree_bytes(d: Path) -> dict[str, bytes]:
    return {str(p.relative_to(d)): p.read_bytes() for p in sorted(d.rglob("*")) if p.is_file()}


def test_box_is_one_part_in_the_mesh_frame():
    box = offset_box()
    dec = decompose_mesh(box, PARAMS)
    assert dec.method == "coacd" and dec.reason == ""
    assert len(dec.parts) == 1
    assert dec.hull_volume_ratio == pytest.approx(1.0, abs=1e-6)
    v, _ = dec.parts[0]
    np.testing.assert_allclose([v.min(axis=0), v.max(axis=0)], box.bounds, atol=1e-9)


def test_l_shape_gives_several_convex_parts_covering_it():
    mesh = l_shape()
    dec = decompose_mesh(mesh, PARAMS)
    assert dec.method == "coacd"
    assert 2 <= len(dec.parts) <= SETTING.max_convex_hull
    for v, f in dec.parts:
        assert v.dtype == np.float64 and f.dtype == np.int32
        part = trimesh.Trimesh(v, f, process=False)
        assert part.is_convex and part.is_volume
    q = part_quality(mesh, dec.parts, 20000, seed=0)
    assert 0.99 <= q["hull_volume_ratio"] <= 1.2
    assert q["missed_volume_fraction"] < 0.02
    assert q["excess_volume_fraction"] < 0.05
    # The single convex hull of the L fills its notch: the metrics must see that.
    hull = [(mesh.convex_hull.vertices, mesh.convex_hull.faces.astype(np.int32))]
    assert part_quality(mesh, hull, 20000, seed=0)["excess_volume_fraction"] > 0.3


def test_time_limit_falls_back_and_says_why():
    mesh = l_shape()
    # A limit shorter than a process start: the first attempt is killed, the coarse one runs.
    dec = decompose_mesh(mesh, dataclasses.replace(PARAMS, time_limit_s=0.01))
    assert dec.method == "coacd_coarse"
    assert "coacd: time limit 0.01 s exceeded" in dec.reason
    assert 1 <= len(dec.parts) <= 2  # the coarse setting's cap
    # Both attempts too slow: the convex hull, one part.
    too_slow = dataclasses.replace(PARAMS, time_limit_s=0.01, coarse_time_limit_s=0.01)
    dec = decompose_mesh(mesh, too_slow)
    assert dec.method == "convex_hull" and len(dec.parts) == 1
    assert "coacd_coarse: time limit" in dec.reason
    assert dec.seconds < 10  # the children were killed, not waited for


def test_coacd_crash_falls_back_to_the_convex_hull():
    box = trimesh.creation.box((0.05, 0.03, 0.02))
    faces = box.faces.copy()
    faces[0, 0] = 10**7  # CoACD reads far out of bounds and segfaults: the parent must survive
    broken = trimesh.Trimesh(box.vertices, faces, process=False, validate=False)
    dec = decompose_mesh(broken, PARAMS)
    assert dec.method == "convex_hull" and len(dec.parts) == 1
    assert "coacd: CoACD process died" in dec.reason
    assert "coacd_coarse: CoACD process died" in dec.reason


def test_report_methods_errors_and_parts(runs: dict[str, Path]):
    report = json.loads((runs["fresh"] / "report.json").read_text())
    rows = {r["id"]: r for r in report["objects"]}
    assert list(rows) == ["box", "broken", "ell"]  # sorted; the rejected object is not decomposed
    assert rows["box"]["method"] == "coacd" and rows["box"]["n_parts"] == 1
    assert rows["ell"]["n_parts"] >= 2 and rows["ell"]["error"] == ""
    assert rows["broken"]["method"] is None and "broken.ply" in rows["broken"]["error"]
    assert report["summary"]["n_errors"] == 1 and report["summary"]["methods"]["coacd"] == 2
    parts = load_parts(runs["fresh"], "ell")
    assert len(parts) == rows["ell"]["n_parts"]
    assert not (runs["fresh"] / "parts" / "broken.npz").exists()


def test_second_run_hits_the_cache_with_identical_bytes(runs: dict[str, Path]):
    fresh, cached = runs["timings"]["fresh"], runs["timings"]["cached"]
    assert fresh["summary"]["cache_hits"] == 0
    assert cached["objects"]["box"]["cache_hit"] and cached["objects"]["ell"]["cache_hit"]
    assert not cached["objects"]["broken"]["cache_hit"]
    assert cached["objects"]["ell"]["seconds"] < 0.5 < fresh["objects"]["ell"]["seconds"]
    assert _tree_bytes(runs["cached"]) == _tree_bytes(runs["fresh"])


def test_fresh_runs_are_byte_identical_whatever_the_workers(runs: dict[str, Path]):
    # A fresh cache, two processes instead of one: CoACD is seeded, the zip entries carry no dates.
    assert _tree_bytes(runs["fresh2"]) == _tree_bytes(runs["fresh"])
    assert len(list((runs["fresh"] / "parts").iterdir())) == 2


def test_corrupt_cache_entry_is_recomputed(objects_dir: Path, runs: dict[str, Path]):
    cache = runs["root"] / "cache_a"
    entries = sorted(cache.glob("*.npz"))
    assert len(entries) == 2
    for e in entries:
        e.write_bytes(b"garbage")
    out = runs["root"] / "recomputed"
    _, timings = run_decompose(
        objects_dir=objects_dir, out_dir=out, cache_dir=cache, params=PARAMS, progress=False
    )
    assert timings["summary"]["cache_hits"] == 0
    assert _tree_bytes(out) == _tree_bytes(runs["fresh"])
    assert all(read_parts(e).parts for e in entries)  # the cache was repaired


def test_corrupt_or_missing_parts_file_names_the_file(tmp_path: Path):
    (tmp_path / "parts").mkdir()
    with pytest.raises(PartsError, match=r"nothere\.npz: parts file not found"):
        load_parts(tmp_path, "nothere")
    bad = tmp_path / "parts" / "bad.npz"
    bad.write_bytes(b"not a zip")
    with pytest.raises(PartsError, match=r"bad\.npz: corrupt parts file"):
        load_parts(tmp_path, "bad")
    box = trimesh.creation.box()
    good = parts_to_bytes([(box.vertices, box.faces)], {"method": "coacd"})
    bad.write_bytes(good[: len(good) // 2])  # truncated
    with pytest.raises(PartsError, match=r"bad\.npz: corrupt parts file"):
        load_parts(tmp_path, "bad")
    out_of_range = box.faces.copy()
    out_of_range[0, 0] = 99
    bad.write_bytes(parts_to_bytes([(box.vertices, out_of_range)], {}))
    with pytest.raises(PartsError, match=r"bad\.npz: .*face index out of range"):
        load_parts(tmp_path, "bad")


def test_parts_file_round_trip_is_deterministic(tmp_path: Path, monkeypatch: pytest.MonkeyPatch):
    box = trimesh.creation.box()
    parts = [(box.vertices, box.faces), (box.vertices + 2.0, box.faces)]
    data = parts_to_bytes(parts, {"method": "coacd", "n_parts": 2})
    # Another day, another key order: the same bytes (no zip entry carries the time of writing).
    monkeypatch.setattr(time, "time", lambda: 2.0e9)
    assert data == parts_to_bytes(parts, {"n_parts": 2, "method": "coacd"})
    monkeypatch.undo()
    (tmp_path / "parts").mkdir()
    (tmp_path / "parts" / "x.npz").write_bytes(data)
    back = read_parts(tmp_path / "parts" / "x.npz")
    assert back.meta == {"method": "coacd", "n_parts": 2}
    for (v, f), (v2, f2) in zip(parts, back.parts):
        np.testing.assert_array_equal(v, v2)
        np.testing.assert_array_equal(f, f2)
    with np.load(tmp_path / "parts" / "x.npz") as z:  # plain numpy can read it too
        assert z["vertex_offsets"].tolist() == [0, 8, 16]


def test_params_are_strict():
    raw = to_dict(PARAMS)
    assert from_dict(DecomposeParams, raw, "decompose") == PARAMS
    del raw["coarse"]["seed"]
    with pytest.raises(ParamsError, match=r"decompose\.coarse\.seed: missing key"):
        from_dict(DecomposeParams, raw, "decompose")
    raw = to_dict(PARAMS) | {"time_limit_s": 0}
    with pytest.raises(ParamsError, match="time_limit_s"):
        from_dict(DecomposeParams, raw, "decompose")


def test_cli_runs_the_stage(objects_dir: Path, tmp_path: Path):
    params = tmp_path / "params.yaml"
    params.write_text(yaml.safe_dump({"decompose": to_dict(PARAMS)}))
    out = tmp_path / "out"
    timings = tmp_path / "metrics" / "timings.json"
    args = [
        "--params",
        str(params),
        "--objects",
        str(objects_dir),
        "--out",
        str(out),
        "--cache-dir",
        str(tmp_path / "cache"),
        "--timings",
        str(timings),
        "--no-progress",
    ]
    result = CliRunner().invoke(app, args)
    assert result.exit_code == 0, result.output
    assert "decomposed 2/3 objects" in result.output
    assert len(load_parts(out, "ell")) >= 2
    assert sorted(p.name for p in out.iterdir()) == [
        ".opengraspgen-owner",
        "parts",
        "report.json",
    ]  # timings kept out
    assert set(json.loads(timings.read_text())["objects"]) == {"box", "broken", "ell"}

    params.write_text(yaml.safe_dump({"decompose": {**to_dict(PARAMS), "bogus": 1}}))
    result = CliRunner().invoke(app, args)
    assert result.exit_code == 2
    assert "decompose.bogus: unknown key" in result.output
