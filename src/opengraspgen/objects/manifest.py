"""The objects manifest: one record per object, written by the `objects` stage.

File: `<objects_dir>/manifest.json` = {"schema_version": 1, "objects": [record, ...]} sorted by id.
Mesh files live at `<objects_dir>/<record.file>` in metres, in the object mesh frame (grasps are
expressed in this frame). Rejected objects keep a record with status "rejected" and a reason.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path, PurePosixPath

import numpy as np
import trimesh

from opengraspgen.io import write_json
from opengraspgen.provenance import OBJECT_LIBRARIES, library_versions

MANIFEST_NAME = "manifest.json"
SPLITS = ("train", "test")  # the object splits the objects stage and the importers assign
MANIFEST_VERSION = 1


class ManifestError(ValueError):
    pass


@dataclass(frozen=True)
class ObjectRecord:
    id: str  # unique, filesystem-safe, e.g. "procedural-mug-003", "ycb-025_mug"
    source: str  # "procedural" | "ycb" | "folder" | "acronym" | "graspgen"
    name: str  # family or original file stem
    file: str  # mesh path relative to the objects dir ("" when rejected before writing)
    scale: float  # scale applied to the source file's coordinates
    density: float  # kg/m^3
    mass: float  # kg, from the watertight mesh
    volume: float  # m^3
    com: tuple[float, float, float]  # centre of mass, mesh frame
    inertia: tuple[tuple[float, float, float], ...]  # 3x3 about the COM, mesh-frame axes
    extents: tuple[float, float, float]  # axis-aligned bounding-box size, m
    split: str  # "train" | "test"
    status: str  # "ok" | "rejected"
    reason: str  # why rejected / what was repaired ("" when nothing to say)
    # Where the mesh frame's origin lies in the source file's frame (after `scale`, metres): every
    # mesh is recentred on its bounding-box centre, since MuJoCo labels a mesh far from its origin
    # wrongly (a 5 cm box held 48/48 at the origin, 31/48 at 1 m, 0/48 at 10 m). A pose in the
    # mesh frame is `translate(origin) @ pose` in the file's frame (`to_source_frame`).
    origin: tuple[float, float, float] = (0.0, 0.0, 0.0)

    @property
    def ok(self) -> bool:
        return self.status == "ok"


def to_source_frame(record: ObjectRecord, poses):
    """(N, 4, 4) poses in the object mesh frame -> the same poses in the source file's frame."""
    out = np.array(poses, dtype=np.float64, copy=True)
    out[..., :3, 3] += np.asarray(record.origin, dtype=np.float64)
    return out


def write_manifest(objects_dir: str | Path, records: list[ObjectRecord]) -> Path:
    path = Path(objects_dir) / MANIFEST_NAME
    ids = [r.id for r in records]
    if len(set(ids)) != len(ids):
        raise ManifestError(f"{path}: duplicate object ids")
    rows = [asdict(r) for r in sorted(records, key=lambda r: r.id)]
    libraries = library_versions(
        OBJECT_LIBRARIES
    )  # what shaped the meshes and their mass properties
    write_json(path, {"schema_version": MANIFEST_VERSION, "libraries": libraries, "objects": rows})
    return path


def read_manifest(objects_dir: str | Path) -> list[ObjectRecord]:
    path = Path(objects_dir) / MANIFEST_NAME
    if not path.is_file():
        raise ManifestError(f"{path}: manifest not found (run the objects stage first)")
    try:
        raw = json.loads(path.read_text())
    except json.JSONDecodeError as e:
        raise ManifestError(f"{path}: not valid JSON ({e})") from None
    if raw.get("schema_version") != MANIFEST_VERSION:
        raise ManifestError(
            f"{path}: schema_version {raw.get('schema_version')} != {MANIFEST_VERSION}"
        )
    out = []
    for i, row in enumerate(raw.get("objects", [])):
        try:
            row = dict(row)
            row["com"] = tuple(row["com"])
            row["extents"] = tuple(row["extents"])
            row["inertia"] = tuple(tuple(r) for r in row["inertia"])
            row["origin"] = tuple(row.get("origin", (0.0, 0.0, 0.0)))
            rec = ObjectRecord(**row)
        except (TypeError, KeyError) as e:
            raise ManifestError(f"{path}: objects[{i}] is malformed ({e})") from None
        if rec.file and not _inside(rec.file):
            raise ManifestError(
                f"{path}: objects[{i}] ({rec.id}) names the mesh {rec.file!r}, outside the "
                "objects folder: a manifest's paths must stay inside it"
            )
        out.append(rec)
    return out


def _inside(file: str) -> bool:
    """A relative POSIX path that stays in its folder (no absolute path, no `..`)."""
    p = PurePosixPath(file)
    return (
        isinstance(file, str) and not p.is_absolute() and ".." not in p.parts and "\\" not in file
    )


class ObjectMeshError(ValueError):
    """A written object mesh is missing, unreadable or no longer matches the manifest."""


def load_object_mesh(objects_dir: str | Path, record: ObjectRecord) -> trimesh.Trimesh:
    """The watertight mesh of an accepted object, checked against its manifest record."""
    path = Path(objects_dir) / record.file
    if not record.ok:
        manifest = Path(objects_dir) / "manifest.json"
        raise ObjectMeshError(
            f"{manifest}: object {record.id} was rejected ({record.reason}); it has no mesh"
        )
    if not path.is_file():
        raise ObjectMeshError(f"{path}: mesh file missing; rerun the objects stage")
    try:
        mesh = trimesh.load(path, file_type="ply", force="mesh", process=False)
    except Exception as e:  # noqa: BLE001 - any reader failure is a bad file
        raise ObjectMeshError(
            f"{path}: unreadable mesh ({type(e).__name__}: {e}); rerun the objects stage"
        ) from None
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise ObjectMeshError(f"{path}: no triangles in the mesh; rerun the objects stage")
    if not (np.isfinite(mesh.vertices).all() and mesh.is_watertight):
        raise ObjectMeshError(
            f"{path}: mesh is not a finite watertight solid; rerun the objects stage"
        )
    if not np.isclose(mesh.volume, record.volume, rtol=1e-6, atol=0.0):
        raise ObjectMeshError(
            f"{path}: volume {mesh.volume:.6g} m^3 does not match the manifest "
            f"({record.volume:.6g} m^3); the file is stale, rerun the objects stage"
        )
    return mesh
