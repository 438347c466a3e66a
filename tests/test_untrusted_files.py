"""Files the user did not write are data, never instructions: a planted parts cache must not run
code, and a mesh path inside an ACRONYM .h5, a GraspGen JSON or its uuid map must not lead an
import (or `validate_labels`) outside the mesh root the user gave with --meshes.

The meshes the escaping paths point at are valid: before the path rule they were imported as
good objects (an absolute path was only stopped when its extension happened not to be a mesh's).
"""

from __future__ import annotations

import json
import pickle
from pathlib import Path
from types import SimpleNamespace

import h5py
import numpy as np
import pytest
import trimesh
from typer.testing import CliRunner

from opengraspgen.config import load_section
from opengraspgen.interop import acronym_import, cli
from opengraspgen.interop.acronym import AcronymError, resolve_mesh
from opengraspgen.interop.acronym_import import import_acronym
from opengraspgen.interop.graspgen import graspgen_to_shards, write_graspgen_object
from opengraspgen.interop.graspgen import importer as graspgen_mod
from opengraspgen.labels import validation as validate_labels
from opengraspgen.labels.validate import app as validate_app
from opengraspgen.parts.decompose import DecomposeParams
from opengraspgen.parts.format import read_parts
from opengraspgen.shards import list_shards

ROOT = Path(__file__).resolve().parents[1]
_FLEX = "grasps/qualities/flex/"
from tests.helpers import cli_args

# ------------------------------------------------------------------------------ parts cache


class _Plant:
    """Unpickling this creates `marker`: what a planted cache file could do instead."""

    def __init__(self, marker: Path):
        self.marker = marker

    def __reduce__(self):
        return (Path.touch, (self.marker,))


def _planted_pickle(marker: Path) -> bytes:
    return pickle.dumps(_Plant(marker))


def _planted_npz(marker: Path) -> bytes:
    """A well-formed .npz whose arrays are pickled objects (np.load runs them if allowed to)."""
    import io

    buf = io.BytesIO()
    obj = np.array([_Plant(marker)], dtype=object)
    np.savez(buf, vertices=obj, faces=obj, vertex_offsets=obj, face_offsets=obj, meta=obj)
    return buf.getvalue()


def test_the_planted_payloads_are_live(tmp_path):
    """The control: each payload does run code when loaded the trusting way."""
    a, b = tmp_path / "a", tmp_path / "b"
    pickle.loads(_planted_pickle(a))
    (tmp_path / "x.npz").write_bytes(_planted_npz(b))
    with np.load(tmp_path / "x.npz", allow_pickle=True) as z:
        z["vertices"]
    assert a.exists() and b.exists()


@pytest.mark.parametrize("payload", [_planted_pickle, _planted_npz], ids=["pickle", "npz"])
def test_a_planted_parts_cache_never_runs(payload, tmp_path, monkeypatch, capsys):
    box = trimesh.creation.box(extents=(0.05, 0.06, 0.07))
    mesh_file = tmp_path / "box.obj"
    box.export(mesh_file)
    hull = (np.asarray(box.vertices, np.float64), np.asarray(box.faces, np.int32))
    decomposed = []

    def fake_decompose(mesh, params):  # CoACD is slow and beside the point
        decomposed.append(1)
        return SimpleNamespace(parts=[hull])

    monkeypatch.setattr(validate_labels, "decompose_mesh", fake_decompose)
    monkeypatch.setattr(validate_labels, "cache_key", lambda sha, params: "k")
    params = load_section(ROOT / "params.yaml", "decompose", DecomposeParams)
    cache, marker = tmp_path / "cache", tmp_path / "pwned"
    cache.mkdir()
    for name in ("k-s1-recentred.pkl", "k-s1-recentred.npz"):  # the old name and the new one
        (cache / name).write_bytes(payload(marker))

    parts = validate_labels._parts(box, mesh_file, 1.0, params, cache)
    assert not marker.exists(), "the planted cache file ran code"
    assert decomposed == [1]  # ignored and recomputed
    err = [s for s in capsys.readouterr().err.splitlines() if s.strip()]
    assert len(err) == 1 and str(cache / "k-s1-recentred.npz") in err[0]
    # the recomputed parts replaced the planted file, as data, and are what the next run reads
    assert np.array_equal(read_parts(cache / "k-s1-recentred.npz").parts[0][0], hull[0])
    again = validate_labels._parts(box, mesh_file, 1.0, params, cache)
    assert decomposed == [1] and np.array_equal(again[0][1], parts[0][1])
    assert not marker.exists()


# ------------------------------------------------------------------- paths inside data files


def _box(path: Path, extents=(0.05, 0.06, 0.07)) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    trimesh.creation.box(extents=extents).export(path)
    return path


def _write_acronym(path: Path, object_file: str, n: int = 3) -> Path:
    """A minimal ACRONYM grasp file naming `object_file`."""
    T = np.tile(np.eye(4), (n, 1, 1))
    T[:, 2, 3] = 0.2
    with h5py.File(path, "w") as f:
        f["grasps/transforms"] = T
        f[_FLEX + "object_in_gripper"] = (np.arange(n) % 2).astype(np.int64)
        for c in ("closing", "shaking"):
            for m in ("linear", "angular"):
                f[f"{_FLEX}object_motion_during_{c}_{m}"] = np.zeros(n)
        f["gripper/type"] = "panda"
        f["gripper/configuration"] = np.array([0.04])
        f["object/file"] = object_file
        for key, value in (("scale", 1.0), ("density", 150.0), ("friction", 1.0), ("mass", 0.03)):
            f[f"object/{key}"] = value
        f["object/com"] = np.zeros(3)
        f["object/inertia"] = np.eye(3) * 1e-5
    return path


@pytest.fixture
def tree(tmp_path) -> SimpleNamespace:
    """A mesh root with one good mesh and a symlink out of it, and a valid mesh outside it."""
    outside = _box(tmp_path / "outside/secret.obj")
    root = tmp_path / "meshes"
    _box(root / "Box/good.obj")
    (root / "Box/link.obj").symlink_to(outside)
    return SimpleNamespace(tmp=tmp_path, root=root, outside=outside)


# (case, the path the data file names); the good one first
def _acronym_cases(t: SimpleNamespace) -> dict[str, str]:
    return {
        "good": "meshes/Box/good.obj",
        "dotdot": "../outside/secret.obj",
        "absolute": str(t.outside),
        "symlink": "meshes/Box/link.obj",
    }


@pytest.fixture
def spy_reads(monkeypatch):
    """Every mesh path the imports open."""
    opened: list[Path] = []
    for module in (acronym_import, graspgen_mod):
        real = module.read_mesh

        def spy(path, scale, real=real):
            opened.append(Path(path))
            return real(path, scale)

        monkeypatch.setattr(module, "read_mesh", spy)
    return opened


def _assert_stayed_inside(opened: list[Path], root: Path) -> None:
    assert opened, "nothing was read at all"
    for p in opened:
        assert p.resolve().is_relative_to(root.resolve()), f"read {p} outside {root}"


def test_acronym_import_refuses_paths_out_of_the_mesh_root(tree, spy_reads):
    cases = _acronym_cases(tree)
    h5 = {c: _write_acronym(tree.tmp / f"{c}.h5", named) for c, named in cases.items()}
    records = import_acronym(list(h5.values()), tree.root, tree.tmp / "o", tree.tmp / "s")
    by = {r.id.removeprefix("acronym-"): r for r in records}
    assert by["good"].ok and len(list_shards(tree.tmp / "s")) == 1  # the rest imports
    for case in ("dotdot", "absolute", "symlink"):
        r = by[case]
        assert r.status == "rejected", (case, r.reason)
        assert str(h5[case]) in r.reason and repr(cases[case]) in r.reason, r.reason
        assert "outside the mesh root" in r.reason and "\n" not in r.reason
    assert str(tree.outside.resolve()) in by["symlink"].reason  # says where the link leads
    _assert_stayed_inside(spy_reads, tree.root)


def test_resolve_mesh_never_looks_outside(tree):
    """`..` that climbs out, also where only the fallbacks (`<category>/<name>`) would have
    used it; `..` or an absolute path that stays inside is fine."""
    for named in ("Box/../../outside/secret.obj", "../Box/good.obj", "/etc/passwd"):
        with pytest.raises(AcronymError, match=r"^x\.h5: mesh path .* outside the mesh root"):
            resolve_mesh(named, tree.root, "x.h5")
    good = tree.root / "Box/good.obj"
    assert resolve_mesh("meshes/Box/good.obj", tree.root) == good
    assert resolve_mesh("Box/../Box/good.obj", tree.root).resolve() == good.resolve()
    assert resolve_mesh(str(good), tree.root) == good


def _graspgen_dataset(t: SimpleNamespace) -> dict[str, Path]:
    keys = {
        "good": "Box/good.obj",
        "dotdot": "../outside/secret.obj",
        "absolute": str(t.outside),
        "symlink": "Box/link.obj",
        "mapped": "uuid-0001",  # the uuid map sends it out of the root
    }
    (t.root / "map_uuid_to_path.json").write_text(
        json.dumps({"uuid-0001": "../outside/secret.obj"})
    )
    T = np.tile(np.eye(4), (2, 1, 1))
    files = {}
    for case, key in keys.items():
        files[case] = t.tmp / "gg/grasp_data" / f"{case}.json"
        write_graspgen_object(files[case], key, 1.0, T, np.array([True, False]))
    return files


def test_graspgen_import_refuses_paths_out_of_the_mesh_root(tree, spy_reads):
    files = _graspgen_dataset(tree)
    records = graspgen_to_shards(tree.tmp / "gg", tree.root, tree.tmp / "o", tree.tmp / "s")
    assert [r.name for r in records if r.ok] == ["good"] and len(list_shards(tree.tmp / "s")) == 1
    rejected = [r for r in records if not r.ok]
    assert len(rejected) == 4, [(r.id, r.reason) for r in records]
    for r in rejected:
        assert "outside the mesh root" in r.reason and "\n" not in r.reason, r.reason
    reasons = " | ".join(r.reason for r in rejected)
    for case in ("dotdot", "absolute", "symlink"):
        assert str(files[case]) in reasons, case  # the JSON that named the path
    assert str(tree.root / "map_uuid_to_path.json") in reasons  # the map that named it
    _assert_stayed_inside(spy_reads, tree.root)


def test_cli_exits_1_when_every_object_is_refused(tree):
    bad = [
        _write_acronym(tree.tmp / f"{c}.h5", named)
        for c, named in _acronym_cases(tree).items()
        if c != "good"
    ]
    out = ["--meshes", str(tree.root), "--objects-out", str(tree.tmp / "o")]
    out += ["--shards-out", str(tree.tmp / "s")]
    res = CliRunner().invoke(cli.app, ["acronym", *map(str, bad), *out])
    assert res.exit_code == 1, res.output
    lines = [s for s in res.output.splitlines() if s.strip()]
    assert len(lines) == 1 and "every one of 3 units failed" in lines[0], res.output
    assert "outside the mesh root" in lines[0]
    good = _write_acronym(tree.tmp / "good.h5", "meshes/Box/good.obj")
    res = CliRunner().invoke(cli.app, ["acronym", str(good), *map(str, bad), *out])
    assert res.exit_code == 0 and "1 ok / 3 rejected" in res.output, res.output


def test_validate_labels_refuses_a_path_out_of_the_mesh_root(tree):
    h5 = _write_acronym(tree.tmp / "dotdot.h5", "../outside/secret.obj")
    args = cli_args(params=ROOT / "params.yaml", h5=h5, meshes=tree.root)
    res = CliRunner().invoke(validate_app, [*args, "--out", str(tree.tmp / "r.json")])
    assert res.exit_code == 2, res.output
    lines = [s for s in res.output.splitlines() if s.strip()]
    assert len(lines) == 1 and str(h5) in lines[0] and "'../outside/secret.obj'" in lines[0]
    assert not (tree.tmp / "r.json").exists()
