"""The objects stage: procedural families, repair/rejection of bad meshes, YCB selection,
mass properties, split, determinism, mesh round trip and the CLI."""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

import numpy as np
import pytest
import trimesh
import yaml
from typer.testing import CliRunner

from opengraspgen.config import ParamsError, from_dict
from opengraspgen.grippers import GripperParams
from opengraspgen.objects import procedural
from opengraspgen.objects.build import (
    FolderParams,
    ObjectsParams,
    ProceduralParams,
    YcbParams,
    assign_splits,
    build_objects,
    ply_bytes,
)
from opengraspgen.objects.manifest import ObjectMeshError, load_object_mesh, read_manifest
from opengraspgen.objects.repair import mass_properties

FRANKA = GripperParams("franka_panda").load()

BASE = {
    "procedural": {"families": ["box", "mug"], "count": 1, "seed": 0},
    "ycb": {"enabled": False, "include": [], "exclude": [], "max_objects": 0},
    "folder": {"path": "", "scale": 1.0},
    "density": 150.0,
    "test_fraction": 0.3,
    "seed": 0,
    "max_faces": 5000,
    "min_size": 0.005,
    "max_size": 2.0,
    "workers": 1,
}


def make_params(**over) -> ObjectsParams:
    raw = {**BASE, **over}
    return from_dict(ObjectsParams, raw, "test: objects")


def by_id(records):
    return {r.id: r for r in records}


# --- procedural -------------------------------------------------------------------------------


@pytest.mark.parametrize("family", sorted(procedural.FAMILIES))
def test_family_gives_one_watertight_graspable_body(family):
    for index in range(3):
        rng = np.random.default_rng(1000 + index)
        mesh = procedural.sample_object(family, rng, FRANKA.max_opening, 5000)
        assert mesh.is_watertight and mesh.is_winding_consistent
        assert len(mesh.split(only_watertight=False)) == 1
        assert mesh.volume > 1e-7  # > 0.1 cm^3
        assert len(mesh.faces) <= 5000
        assert procedural.MIN_SIZE <= mesh.extents.max() <= procedural.MAX_SIZE
        thin = mesh.bounding_box_oriented.primitive.extents.min()
        assert thin < FRANKA.max_opening, f"{family}: min extent {thin:.3f} m does not fit"


def test_procedural_samples_follow_their_seed():
    a = procedural.sample_object("bottle", np.random.default_rng(7), 0.08, 5000)
    b = procedural.sample_object("bottle", np.random.default_rng(7), 0.08, 5000)
    c = procedural.sample_object("bottle", np.random.default_rng(8), 0.08, 5000)
    assert np.array_equal(a.vertices, b.vertices) and np.array_equal(a.faces, b.faces)
    assert not np.allclose(a.extents, c.extents)


def test_mug_has_a_cavity_and_a_handle():
    mug = procedural.sample_object("mug", np.random.default_rng(3), 0.08, 5000)
    # A cavity: much less volume than its convex hull. A handle: genus 1 (Euler number 0).
    assert mug.volume < 0.6 * mug.convex_hull.volume
    assert mug.euler_number == 0


def test_sizes_follow_the_gripper():
    wide = procedural.sample_object("cylinder", np.random.default_rng(0), 0.14, 5000)
    narrow = procedural.sample_object("cylinder", np.random.default_rng(0), 0.08, 5000)
    assert wide.extents[0] > narrow.extents[0]


# --- mass properties ----------------------------------------------------------------------------


def test_mass_properties_of_an_offset_box_match_the_formulas():
    box = trimesh.creation.box((0.1, 0.2, 0.3))
    box.apply_translation((1.0, 2.0, 3.0))
    mp = mass_properties(box, 150.0)
    assert mp.mass == pytest.approx(150.0 * 0.006)
    assert mp.com == pytest.approx((1.0, 2.0, 3.0))
    # Inertia about the COM (not the origin): m/12 (b^2 + c^2) etc.
    expected = 0.9 / 12 * np.array([0.2**2 + 0.3**2, 0.1**2 + 0.3**2, 0.1**2 + 0.2**2])
    assert np.allclose(np.diag(mp.inertia), expected)
    assert np.allclose(np.asarray(mp.inertia) - np.diag(expected), 0.0, atol=1e-15)


# --- bad input, nothing lost --------------------------------------------------------------------

CUBE_V = np.array(
    [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]], float
)
CUBE_F = [  # two triangles a face, wound outwards
    *([0, 2, 1], [0, 3, 2]),  # z = 0
    *([4, 5, 6], [4, 6, 7]),  # z = 1
    *([0, 1, 5], [0, 5, 4]),  # y = 0
    *([1, 2, 6], [1, 6, 5]),  # x = 1
    *([2, 3, 7], [2, 7, 6]),  # y = 1
    *([3, 0, 4], [3, 4, 7]),  # x = 0
]


def _write(path: Path, mesh: trimesh.Trimesh) -> None:
    if path.suffix == ".ply":
        path.write_bytes(ply_bytes(mesh.vertices, mesh.faces))  # float64, exact
    else:
        mesh.export(path)


def _cube(size: float, faces=CUBE_F) -> trimesh.Trimesh:
    return trimesh.Trimesh(CUBE_V * size, faces, process=False)


def bad_and_good_folder(root: Path) -> dict[str, tuple[bool, str]]:
    """Writes one file per kind of input; returns id -> (accepted?, expected reason fragment)."""
    root.mkdir()
    expect = {}

    def add(
        name: str,
        ok: bool,
        reason: str,
        mesh: trimesh.Trimesh | None = None,
        raw: bytes | None = None,
    ) -> None:
        path = root / name
        if raw is not None:
            path.write_bytes(raw)
        else:
            _write(path, mesh)
        expect[f"folder-{Path(name).stem}"] = (ok, reason)

    add("empty.stl", False, "empty file", raw=b"")
    garbage = b"ply\nformat ascii 1.0\nelement vertex 3\nnonsense\n"
    add("garbage.ply", False, "unreadable", raw=garbage)
    nan = _cube(0.05)
    nan.vertices[3] = np.nan
    add("nan_vertex.ply", False, "NaN or infinite", raw=ply_bytes(nan.vertices, nan.faces))
    flat = trimesh.Trimesh(CUBE_V[:4] * 0.05, [[0, 2, 1], [0, 3, 2]], process=False)
    add("flat.stl", False, "zero volume", flat)
    two = trimesh.util.concatenate([_cube(0.04), _cube(0.04).apply_translation((0.1, 0, 0))])
    add("two_bodies.stl", False, "several bodies", two)
    # Two triangles removed that meet at one vertex: two holes share it, no standard repair.
    pinched = _cube(0.05, [f for f in CUBE_F if f not in ([0, 3, 2], [3, 4, 7])])
    add("pinched_holes.ply", False, "non-manifold beyond repair", pinched)
    add("in_millimetres.stl", False, "wrong units? extents are 120 m", _cube(120.0))
    add("tiny.stl", False, "wrong units? extents are 0.001 m", _cube(0.001))
    add("too_wide.stl", False, "too wide for gripper: min extent 0.120 m > 0.08 m", _cube(0.12))
    add("notes.txt", False, "unsupported format '.txt'", raw=b"not a mesh")
    # Good ones, some needing a standard repair.
    add("good.obj", True, "", _cube(0.05))
    inverted = trimesh.Trimesh(CUBE_V * 0.05, np.array(CUBE_F)[:, ::-1], process=False)
    add("inverted.stl", True, "flipped inverted faces", inverted)
    cyl = trimesh.creation.cylinder(0.02, 0.1, sections=24)
    open_top = cyl.faces[cyl.triangles_center[:, 2] < 0.049]
    add("open_top.ply", True, "closed 1 hole", trimesh.Trimesh(cyl.vertices, open_top))
    speck = trimesh.creation.box((0.002, 0.002, 0.002)).apply_translation((0.2, 0, 0))
    with_speck = trimesh.util.concatenate([_cube(0.05), speck])
    add("with_speck.stl", True, "dropped 1 fragment", with_speck)
    shifted = _cube(0.05).apply_translation((0.03, 0.0, 0.0))
    overlap = trimesh.util.concatenate([_cube(0.05), shifted])
    add("overlapping.stl", True, "united 2 overlapping bodies", overlap)
    return expect


def test_bad_meshes_are_rejected_with_their_reason_and_good_ones_pass(tmp_path):
    expect = bad_and_good_folder(tmp_path / "meshes_in")
    params = make_params(
        procedural={"families": [], "count": 0, "seed": 0},
        folder={"path": str(tmp_path / "meshes_in"), "scale": 1.0},
    )
    records = by_id(build_objects(params, FRANKA, tmp_path / "out"))
    assert set(records) == set(expect)
    for oid, (ok, reason) in expect.items():
        r = records[oid]
        assert r.ok == ok, f"{oid}: status {r.status} ({r.reason})"
        assert reason in r.reason, f"{oid}: reason {r.reason!r} lacks {reason!r}"
        if ok:
            mesh = load_object_mesh(tmp_path / "out", r)
            assert mesh.is_watertight and r.mass == pytest.approx(150.0 * mesh.volume)
        else:
            assert r.file == "" and r.split == "" and r.mass == 0.0
    # The open top is closed flat, so the volume is the whole (24-sided) cylinder's; the
    # overlapping cubes count their shared part once.
    cyl = trimesh.creation.cylinder(0.02, 0.1, sections=24)
    assert records["folder-open_top"].volume == pytest.approx(
        cyl.volume, rel=1e-6
    )  # 1 nm recentring grid
    # (STL stores float32, hence rel=1e-6.)
    assert records["folder-overlapping"].volume == pytest.approx(0.05 * 0.05 * 0.08, rel=1e-6)
    assert records["folder-with_speck"].volume == pytest.approx(0.05**3, rel=1e-6)
    assert read_manifest(tmp_path / "out") == sorted(records.values(), key=lambda r: r.id)


def test_folder_scale_converts_units(tmp_path):
    (tmp_path / "in").mkdir()
    _cube(50.0).export(tmp_path / "in" / "cube_mm.stl")  # a 50 mm cube, in millimetres
    params = make_params(
        procedural={"families": [], "count": 0, "seed": 0},
        folder={"path": str(tmp_path / "in"), "scale": 0.001},
    )
    (r,) = build_objects(params, FRANKA, tmp_path / "out")
    assert r.ok and r.scale == 0.001
    assert r.extents == pytest.approx((0.05, 0.05, 0.05))
    assert r.mass == pytest.approx(150.0 * 0.05**3)


def test_missing_folder_is_a_params_error_and_keeps_old_output(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "keep.txt").write_text("old")
    params = make_params(folder={"path": str(tmp_path / "nowhere"), "scale": 1.0})
    with pytest.raises(ParamsError, match="objects.folder.path"):
        build_objects(params, FRANKA, out)
    assert (out / "keep.txt").exists()


# --- YCB ------------------------------------------------------------------------------------------


def test_ycb_selects_what_the_gripper_can_grasp(tmp_path):
    ycb = {
        "enabled": True,
        "include": ["002_master_chef_can", "011_banana", "062_dice"],
        "exclude": [],
        "max_objects": 0,
    }
    params = make_params(procedural={"families": [], "count": 0, "seed": 0}, ycb=ycb)
    records = by_id(build_objects(params, FRANKA, tmp_path / "out"))
    assert set(records) == {"ycb-002_master_chef_can", "ycb-011_banana", "ycb-062_dice"}
    can = records["ycb-002_master_chef_can"]
    assert can.status == "rejected"
    assert can.reason.startswith("too wide for gripper: min extent 0.102 m")
    banana = records["ycb-011_banana"]
    assert banana.ok and banana.source == "ycb" and banana.scale == 1.0
    assert 0.15 < max(banana.extents) < 0.2  # metres, file frame kept
    # the YCB set's published mass, the inertia of a uniform solid of that mass (objects.masses)
    assert banana.mass == 0.066 and "published mass" in banana.reason
    assert banana.density == pytest.approx(0.066 / banana.volume)
    solid = mass_properties(load_object_mesh(tmp_path / "out", banana), banana.density)
    np.testing.assert_allclose(banana.inertia, solid.inertia, rtol=1e-6)
    assert len(load_object_mesh(tmp_path / "out", banana).faces) <= 5000  # simplified from 16384
    assert records["ycb-062_dice"].ok


def test_ycb_include_exclude_and_limit(tmp_path):
    names = ["002_master_chef_can", "011_banana", "062_dice", "077_rubiks_cube"]
    ycb = {"enabled": True, "include": names, "exclude": ["077_rubiks_cube"], "max_objects": 1}
    params = make_params(procedural={"families": [], "count": 0, "seed": 0}, ycb=ycb)
    records = build_objects(params, FRANKA, tmp_path / "out")
    # Sorted order: the can is rejected (kept in the manifest), the banana is the one accepted.
    got = [(r.id, r.status) for r in records]
    assert got == [("ycb-002_master_chef_can", "rejected"), ("ycb-011_banana", "ok")]
    bad = dict(ycb, include=["025_mugg"], exclude=[])
    with pytest.raises(ParamsError, match="unknown YCB name '025_mugg'"):
        build_objects(make_params(ycb=bad), FRANKA, tmp_path / "out2")


# --- split and determinism ----------------------------------------------------------------------


def test_split_is_deterministic_by_id_and_never_leaves_a_side_empty():
    ids = [f"obj-{i:03d}" for i in range(400)]
    a = assign_splits(ids, 0, 0.2)
    assert a == assign_splits(list(reversed(ids)), 0, 0.2)
    assert 0.15 < sum(v == "test" for v in a.values()) / len(ids) < 0.25
    assert assign_splits(ids, 1, 0.2) != a
    # Adding objects does not move existing ones.
    more = assign_splits(ids + ["extra-1", "extra-2"], 0, 0.2)
    assert all(more[i] == a[i] for i in ids)
    for frac in (0.001, 0.999):
        s = assign_splits(["a", "b"], 0, frac)
        assert sorted(s.values()) == ["test", "train"]
    assert assign_splits(["only"], 0, 0.5)["only"] in ("train", "test")


def _tree_bytes(root: Path) -> dict[str, bytes]:
    files = sorted(p for p in root.rglob("*") if p.is_file())
    return {str(p.relative_to(root)): p.read_bytes() for p in files}


def test_two_builds_are_byte_identical_serial_or_pooled(tmp_path):
    (tmp_path / "in").mkdir()
    _cube(0.05).export(tmp_path / "in" / "cube.stl")
    over = {
        "procedural": {"families": ["bowl", "blob", "torus"], "count": 2, "seed": 5},
        "ycb": {"enabled": True, "include": ["011_banana"], "exclude": [], "max_objects": 0},
        "folder": {"path": str(tmp_path / "in"), "scale": 1.0},
    }
    build_objects(make_params(**over), FRANKA, tmp_path / "a")
    build_objects(make_params(**over), FRANKA, tmp_path / "b")
    build_objects(make_params(**over, workers=2), FRANKA, tmp_path / "c")
    a = _tree_bytes(tmp_path / "a")
    assert len(a) == 2 + 8  # owner marker + manifest + 6 procedural + banana + cube
    assert a == _tree_bytes(tmp_path / "b") == _tree_bytes(tmp_path / "c")
    records = read_manifest(tmp_path / "a")
    assert {r.split for r in records} == {"train", "test"}
    # A different shape seed changes the shapes but not which objects exist.
    reseeded = {**over, "procedural": {**over["procedural"], "seed": 6}}
    build_objects(make_params(**reseeded), FRANKA, tmp_path / "d")
    d = _tree_bytes(tmp_path / "d")
    bowl = "meshes/procedural-bowl-000.ply"
    assert d.keys() == a.keys() and d[bowl] != a[bowl]


# --- reading meshes back ------------------------------------------------------------------------


def test_load_object_mesh_names_the_file_when_missing_or_corrupt(tmp_path):
    records = build_objects(make_params(), FRANKA, tmp_path / "out")
    r = records[0]
    path = tmp_path / "out" / r.file
    assert load_object_mesh(tmp_path / "out", r).volume == pytest.approx(r.volume)
    path.write_bytes(path.read_bytes()[: len(path.read_bytes()) // 2])
    with pytest.raises(ObjectMeshError, match=str(path)):
        load_object_mesh(tmp_path / "out", r)
    path.unlink()
    with pytest.raises(ObjectMeshError, match="mesh file missing"):
        load_object_mesh(tmp_path / "out", r)
    rejected = dataclasses.replace(r, status="rejected", reason="empty file", file="")
    with pytest.raises(ObjectMeshError, match="was rejected"):
        load_object_mesh(tmp_path / "out", rejected)


def test_params_are_strict():
    with pytest.raises(ParamsError, match="density: missing key"):
        from_dict(ObjectsParams, {k: v for k, v in BASE.items() if k != "density"}, "objects")
    with pytest.raises(ParamsError, match="unknown family 'teapot'"):
        make_params(procedural={"families": ["teapot"], "count": 1, "seed": 0})
    with pytest.raises(ParamsError, match="test_fraction"):
        make_params(test_fraction=0.0)
    assert isinstance(make_params().folder, FolderParams)
    assert isinstance(make_params().procedural, ProceduralParams)
    assert isinstance(make_params().ycb, YcbParams)


# --- the stage ------------------------------------------------------------------------------------


def test_stage_cli_builds_objects_and_reports_bad_params(tmp_path):
    from stages.objects import app

    (tmp_path / "in").mkdir()
    _cube(0.05).export(tmp_path / "in" / "cube.stl")
    (tmp_path / "in" / "readme.txt").write_text("hello")
    objects = dict(
        BASE,
        folder={"path": str(tmp_path / "in"), "scale": 1.0},
        ycb={"enabled": True, "include": ["062_dice"], "exclude": [], "max_objects": 0},
    )
    params = tmp_path / "params.yaml"
    params.write_text(yaml.safe_dump({"gripper": {"name": "franka_panda"}, "objects": objects}))
    runner = CliRunner()
    args = ["--params", str(params), "--out", str(tmp_path / "out"), "--no-progress"]
    res = runner.invoke(app, args)
    assert res.exit_code == 0, res.output
    assert "4 ok / 1 rejected" in res.output and "folder 1 ok / 1 rejected" in res.output
    assert len(list((tmp_path / "out" / "meshes").glob("*.ply"))) == 4

    bad = {"gripper": {"name": "franka_panda"}, "objects": dict(objects, colour=1)}
    params.write_text(yaml.safe_dump(bad))
    res = runner.invoke(app, ["--params", str(params), "--out", str(tmp_path / "out2")])
    assert res.exit_code == 2
    assert "objects.colour: unknown key" in res.output
    assert "--params" in runner.invoke(app, ["--help"]).output


def test_heavy_ycb_objects_weigh_what_the_ycb_set_publishes(tmp_path):
    names = ["006_mustard_bottle", "035_power_drill", "042_adjustable_wrench", "038_padlock"]
    ycb = {"enabled": True, "include": names, "exclude": [], "max_objects": 0}
    params = make_params(procedural={"families": [], "count": 0, "seed": 0}, ycb=ycb)
    records = by_id(build_objects(params, FRANKA, tmp_path / "out"))
    published = {"006_mustard_bottle": 0.603, "035_power_drill": 0.895}
    published |= {"042_adjustable_wrench": 0.252, "038_padlock": 0.208}
    for name, kg in published.items():
        r = records[f"ycb-{name}"]
        assert r.ok and abs(r.mass - kg) <= 0.1 * kg, (name, r.mass)  # the bar: 10 %
        assert r.mass == kg  # exactly, in fact
        assert r.density > 150.0  # all four are heavier than ACRONYM's density makes them


def test_a_folder_gives_its_meshes_masses_in_a_side_file(tmp_path):
    root = tmp_path / "in"
    root.mkdir()
    for name in ("a.stl", "b.stl"):
        trimesh.creation.box([0.05, 0.05, 0.05]).export(root / name)
    (root / "masses.csv").write_text("file,mass_kg\na.stl,0.5\n")
    params = make_params(
        procedural={"families": [], "count": 0, "seed": 0}, folder={"path": str(root), "scale": 1.0}
    )
    records = by_id(build_objects(params, FRANKA, tmp_path / "out"))
    assert set(records) == {"folder-a", "folder-b"}  # masses.csv is not a mesh
    a, b = records["folder-a"], records["folder-b"]
    assert a.mass == 0.5 and "masses.csv" in a.reason
    assert b.mass == pytest.approx(150.0 * 0.05**3) and b.density == 150.0
    np.testing.assert_allclose(np.asarray(a.inertia), np.asarray(b.inertia) * 0.5 / b.mass)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("name,kg\na.stl,0.5\n", "header 'file,mass_kg'"),
        ("file,mass_kg\nc.stl,0.5\n", "row 2: no file 'c.stl'"),
        ("file,mass_kg\na.stl,heavy\n", "row 2: mass_kg 'heavy' is not a number"),
        ("file,mass_kg\na.stl,500000\n", "row 2: mass 500000.0 kg is outside"),
        ("file,mass_kg\na.stl,0.5\na.stl,0.6\n", "row 3: 'a.stl' is given twice"),
    ],
)
def test_a_bad_side_file_is_refused_naming_the_row(tmp_path, text, message):
    root = tmp_path / "in"
    root.mkdir()
    trimesh.creation.box([0.05, 0.05, 0.05]).export(root / "a.stl")
    (root / "masses.csv").write_text(text)
    params = make_params(
        procedural={"families": [], "count": 0, "seed": 0}, folder={"path": str(root), "scale": 1.0}
    )
    with pytest.raises(ParamsError, match=re.escape(message)) as e:
        build_objects(params, FRANKA, tmp_path / "out")
    assert "masses.csv" in str(e.value)
