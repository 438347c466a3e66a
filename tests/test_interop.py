"""ACRONYM import and GraspGen JSON import/export (opengraspgen.interop)."""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np
import pytest
import trimesh
from typer.testing import CliRunner

from opengraspgen.interop import cli
from opengraspgen.interop.acronym_import import import_acronym
from opengraspgen.interop.graspgen import (
    FRANKA_PANDA_FORK_OFFSET,
    GraspGenFormatError,
    graspgen_to_shards,
    read_graspgen_object,
    shards_to_graspgen,
    write_graspgen_object,
)
from opengraspgen.objects.manifest import load_object_mesh, read_manifest, to_source_frame
from opengraspgen.shards import MOTION_COLUMNS, list_shards, poses_of, read_shard

REF = Path(__file__).resolve().parents[2] / "shared/reference/acronym"
MUG_H5 = REF / "grasps/Mug_10f6e09036350e92b3f21f1137c3c347_0.0002682457830986903.h5"
needs_ref = pytest.mark.skipif(
    not MUG_H5.is_file(), reason=f"ACRONYM reference sample not at {REF}"
)
_FLEX = "grasps/qualities/flex/"
from tests.helpers import cli_args


def bits(a: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=np.float64).view(np.uint64)


def shard_of(folder: Path):
    (path,) = list_shards(folder)
    return read_shard(path)


@pytest.fixture(scope="module")
def mug(tmp_path_factory):
    """The reference Mug imported, with a missing .h5 in the same list."""
    if not MUG_H5.is_file():
        pytest.skip(f"ACRONYM reference sample not at {REF}")
    root = tmp_path_factory.mktemp("acronym")
    missing = root / "Bottle_0000_0.01.h5"
    records = import_acronym(
        [MUG_H5, missing],
        REF / "meshes",
        root / "objects",
        root / "shards",
        test_fraction=0.2,
        seed=0,
    )
    return root, records


@needs_ref
def test_acronym_import_keeps_the_file_exactly(mug):
    root, records = mug
    assert sorted(r.status for r in records) == ["ok", "rejected"]
    ok = next(r for r in records if r.ok)
    table, meta = shard_of(root / "shards")
    with h5py.File(MUG_H5, "r") as f:
        T = f["grasps/transforms"][()]
        held = f[_FLEX + "object_in_gripper"][()].astype(bool)
        motion = {c: f[_FLEX + c][()] for c in MOTION_COLUMNS}
        mass, scale, density = (
            float(f[k][()]) for k in ("object/mass", "object/scale", "object/density")
        )
        com = f["object/com"][()]
    assert table.num_rows == 2000
    # The mesh is recentred (ACRONYM's sit away from their origin): rotations are kept bit for bit,
    # translations move by the record's origin and map back to the file's frame.
    poses = poses_of(table)
    assert np.array_equal(bits(poses[:, :3, :3]), bits(T[:, :3, :3]))
    assert np.linalg.norm(ok.origin) > 0.001
    assert np.allclose(to_source_frame(ok, poses), T, rtol=0, atol=1e-12)
    assert np.array_equal(table.column("label").to_numpy(zero_copy_only=False), held)
    assert set(table.column("outcome").to_numpy()) == {0, 1}
    for c in MOTION_COLUMNS:
        assert np.array_equal(bits(table.column(c).to_numpy()), bits(motion[c])), c
    assert np.isnan(table.column("clearance").to_numpy()).all()
    assert set(table.column("source").to_pylist()) == {"imported"}
    assert table.column("object_id")[0].as_py() == ok.id
    assert meta.get("imported_from") == MUG_H5.name
    assert meta.sim_params_hash == "imported:acronym"
    assert ok.source == "acronym" and ok.name == "Mug"
    assert ok.mass == mass and ok.scale == scale and ok.density == density
    assert np.allclose(np.asarray(ok.com) + ok.origin, com, rtol=0, atol=1e-12)
    assert ok.split in ("train", "test")
    mesh = load_object_mesh(root / "objects", ok)  # watertight, volume matches the manifest
    assert 0.07 < mesh.extents.min() and mesh.extents.max() < 0.11  # metres: the scale was applied
    assert read_manifest(root / "objects") == records


@needs_ref
def test_acronym_missing_file_is_rejected_and_the_rest_imports(mug):
    root, records = mug
    bad = next(r for r in records if not r.ok)
    assert bad.id == "acronym-Bottle_0000_0.01" and bad.file == ""
    assert "not found" in bad.reason
    assert len(list_shards(root / "shards")) == 1


def _box_dataset(root: Path, rng: np.random.Generator) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Two boxes (one per GraspGen split) with random rigid grasps, as a GraspGen folder."""
    meshes, data = root / "meshes", {}
    for i, (key, extents, n) in enumerate(
        [("objs/box_a.obj", (0.10, 0.12, 0.14), 37), ("objs/box_b.obj", (0.08, 0.06, 0.16), 5)]
    ):
        (meshes / key).parent.mkdir(parents=True, exist_ok=True)
        trimesh.creation.box(extents=extents).export(meshes / key)
        T = np.stack(
            [trimesh.transformations.random_rotation_matrix(rng.random(3)) for _ in range(n)]
        )
        T[:, :3, 3] = rng.normal(0, 0.05, (n, 3))
        T[0, 0, 3] = -0.0  # a negative zero must survive too
        ok = rng.random(n) < 0.5
        write_graspgen_object(root / "gg/grasp_data" / f"{i}.json", key, 0.5, T, ok)
        data[key] = (T, ok)
    (root / "gg/splits").mkdir(parents=True)
    (root / "gg/splits/train.txt").write_text("objs/box_a.obj\n\n")
    (root / "gg/splits/valid.txt").write_text("objs/box_b.obj\n")
    return data


def test_graspgen_json_roundtrip_is_lossless(tmp_path):
    data = _box_dataset(tmp_path, np.random.default_rng(1))
    records = graspgen_to_shards(
        tmp_path / "gg",
        tmp_path / "meshes",
        tmp_path / "objects",
        tmp_path / "shards",
        gripper_name="franka_panda",
    )
    assert [(r.status, r.split, r.source) for r in records] == [
        ("ok", "train", "graspgen"),
        ("ok", "test", "graspgen"),
    ]
    box = next(r for r in records if r.name == "box_a")
    assert box.scale == 0.5 and np.allclose(box.extents, (0.05, 0.06, 0.07))  # scale applied
    for path in list_shards(tmp_path / "shards"):
        table, meta = read_shard(path)
        assert meta.sim_params_hash == "imported:graspgen"
        assert np.isnan(table.column(MOTION_COLUMNS[0]).to_numpy()).all()
        assert set(table.column("outcome").to_numpy()) <= {0, 1}
    summary = shards_to_graspgen(tmp_path / "shards", tmp_path / "objects", tmp_path / "out")
    assert summary["objects"] == 2 and summary["grasps"] == 42
    uuid_map = json.loads((tmp_path / "out/grasp_data/map_uuid_to_path.json").read_text())
    valid = (tmp_path / "out/splits/valid.txt").read_text().split()
    train = (tmp_path / "out/splits/train.txt").read_text().split()
    assert sorted(uuid_map) == sorted(train + valid) and len(train) == len(valid) == 1
    for rec in records:
        back = read_graspgen_object(tmp_path / "out/grasp_data" / uuid_map[rec.file])
        T, ok = data[f"objs/{rec.name}.obj"]
        assert back.key == rec.file and back.scale == 1.0  # our PLY is already scaled
        assert np.array_equal(bits(back.transforms), bits(T))
        assert np.array_equal(back.success, ok)
        assert (rec.file in valid) == (rec.split == "test")


def test_graspgen_offset_is_applied_and_inverted_exactly(tmp_path):
    data = _box_dataset(tmp_path, np.random.default_rng(2))
    graspgen_to_shards(
        tmp_path / "gg",
        tmp_path / "meshes",
        tmp_path / "objects",
        tmp_path / "shards",
        offset=FRANKA_PANDA_FORK_OFFSET,
    )
    table, _ = read_shard(list_shards(tmp_path / "shards")[0])
    T, _ = data["objs/box_a.obj"]
    ours = poses_of(table)
    assert np.allclose(ours, T @ FRANKA_PANDA_FORK_OFFSET, atol=0)  # ours = json @ offset
    assert np.array_equal(ours[:, :3, 0], -T[:, :3, 1])  # fingers: our x is the asset's -y
    shards_to_graspgen(
        tmp_path / "shards", tmp_path / "objects", tmp_path / "out", offset=FRANKA_PANDA_FORK_OFFSET
    )
    back = read_graspgen_object(tmp_path / "out/grasp_data" / f"{table['object_id'][0]}.json")
    assert np.array_equal(bits(back.transforms), bits(T))
    assert np.array_equal(back.offset, FRANKA_PANDA_FORK_OFFSET)  # recorded in the gripper block
    # Re-importing without an explicit offset uses the one the file records.
    graspgen_to_shards(tmp_path / "out", tmp_path / "objects", tmp_path / "o2", tmp_path / "s2")
    again, _ = read_shard(list_shards(tmp_path / "s2")[0])
    assert np.array_equal(bits(poses_of(again)), bits(ours))


@needs_ref
def test_mug_shards_graspgen_shards_roundtrip(mug, tmp_path):
    root, records = mug
    ok = next(r for r in records if r.ok)
    shards_to_graspgen(root / "shards", root / "objects", tmp_path / "gg")
    back = graspgen_to_shards(
        tmp_path / "gg", root / "objects", tmp_path / "objects", tmp_path / "shards"
    )
    assert [(r.status, r.split) for r in back] == [("ok", ok.split)]
    orig, _ = shard_of(root / "shards")
    new, meta = shard_of(tmp_path / "shards")
    assert np.array_equal(bits(poses_of(new)), bits(poses_of(orig)))
    assert np.array_equal(
        new.column("label").to_numpy(zero_copy_only=False),
        orig.column("label").to_numpy(zero_copy_only=False),
    )
    assert meta.get("imported_from") == f"{ok.id}.json"
    assert np.isclose(back[0].volume, ok.volume, rtol=1e-9)  # the same mesh came back


@needs_ref
def test_exports_are_deterministic(mug, tmp_path):
    root, _ = mug
    for out in ("a", "b"):
        shards_to_graspgen(root / "shards", root / "objects", tmp_path / out)
    files = sorted(
        p.relative_to(tmp_path / "a") for p in (tmp_path / "a").rglob("*") if p.is_file()
    )
    assert len(files) == 5  # the owner marker, one grasp JSON, the uuid map, train.txt, valid.txt
    for rel in files:
        assert (tmp_path / "a" / rel).read_bytes() == (tmp_path / "b" / rel).read_bytes(), rel


def test_missing_grasps_key_names_file_and_key(tmp_path):
    p = tmp_path / "bad_object.json"
    p.write_text(json.dumps({"object": {"file": "x.obj", "scale": 1.0}}))
    with pytest.raises(GraspGenFormatError, match=r"bad_object\.json.*'grasps'"):
        read_graspgen_object(p)
    p.write_text(
        json.dumps({"object": {"file": "x.obj", "scale": 1.0}, "grasps": {"transforms": []}})
    )
    with pytest.raises(GraspGenFormatError, match=r"bad_object\.json.*'grasps\.object_in_gripper'"):
        read_graspgen_object(p)


def test_bad_json_in_a_dataset_is_rejected_and_the_rest_imports(tmp_path):
    _box_dataset(tmp_path, np.random.default_rng(3))
    (tmp_path / "gg/grasp_data/zz_broken.json").write_text('{"object": ')
    records = graspgen_to_shards(
        tmp_path / "gg", tmp_path / "meshes", tmp_path / "objects", tmp_path / "shards"
    )
    bad = [r for r in records if not r.ok]
    assert len(bad) == 1 and "not valid JSON" in bad[0].reason
    assert len(list_shards(tmp_path / "shards")) == 2


@pytest.mark.parametrize("command", ["acronym", "to-graspgen", "from-graspgen"])
def test_cli_help(command):
    result = CliRunner().invoke(cli.app, [command, "--help"])
    assert result.exit_code == 0, result.output
    assert "Usage" in result.output


def test_cli_error_is_one_line_exit_2(tmp_path):
    result = CliRunner().invoke(
        cli.app,
        [
            "from-graspgen",
            str(tmp_path / "nope"),
            *cli_args(meshes=tmp_path, objects_out=tmp_path / "o", shards_out=tmp_path / "s"),
        ],
    )
    assert result.exit_code == 2
    lines = [s for s in result.output.splitlines() if s.strip()]
    assert len(lines) == 1 and "GraspGen folder not found" in lines[0]


@needs_ref
def test_cli_acronym_then_to_graspgen(tmp_path):
    runner = CliRunner()
    result = runner.invoke(
        cli.app,
        [
            "acronym",
            str(MUG_H5),
            *cli_args(meshes=REF / "meshes", objects_out=tmp_path / "o", shards_out=tmp_path / "s"),
        ],
    )
    assert result.exit_code == 0, result.output
    assert "1 ok / 0 rejected" in result.output
    result = runner.invoke(
        cli.app,
        [
            "to-graspgen",
            *cli_args(shards=tmp_path / "s", objects=tmp_path / "o", out=tmp_path / "gg"),
        ],
    )
    assert result.exit_code == 0, result.output
    assert '"grasps": 2000' in result.output
    result = runner.invoke(
        cli.app,
        [
            "to-graspgen",
            *cli_args(shards=tmp_path / "s", objects=tmp_path / "o", out=tmp_path / "s"),
        ],
    )
    assert result.exit_code == 2 and "would be erased" in result.output
