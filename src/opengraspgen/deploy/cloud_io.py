"""Reading a user's object: a point cloud (ply, pcd, npy, xyz/txt) or a mesh (obj, stl, ply with
faces, off, glb), and checking that it is something the models can use.

`load_points` returns an (N, 3) float64 cloud in the file's frame (times `scale`); a mesh becomes
surface samples (a complete cloud). `check_points` turns the usual mistakes into errors that say
what to do: an empty file, NaN / inf values (invalid depth pixels; `drop_nan` drops them instead),
too few points, and wrong units (a cloud 100x or 1000x object size is in centimetres or
millimetres; one of a few metres may also be a whole scene, to segment).
"""

from __future__ import annotations

import contextlib
import sys
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import trimesh

from opengraspgen.io import check_dir, replace_dir
from opengraspgen.pointcloud import complete_cloud

CLOUD_SUFFIXES = (".npy", ".xyz", ".txt", ".pcd", ".ply")
MESH_SUFFIXES = (".obj", ".stl", ".ply", ".off", ".glb", ".gltf")
MIN_POINTS = 64
MAX_EXTENT_M = 2.0  # larger: wrong units (mm?) or a whole scene, not a segmented object
MIN_EXTENT_M = 0.005  # smaller: wrong units (km?) or a degenerate segment
# A wrong-units cloud is told apart from a scene by what a unit change makes of its extent: an
# object of plausible size (OBJECT_SIZE_M) at x0.01 (centimetres) or x0.001 (millimetres). Up to
# SCENE_MAX_M a metre-scale scene (a room) is as likely, so the hint names both.
OBJECT_SIZE_M = (0.02, 0.6)
UNITS = (("centimetres", 0.01), ("millimetres", 0.001))
SCENE_MAX_M = 20.0


class InputError(ValueError):
    """The input file cannot be used; the message names the file and says what to do."""


# The output folder of one object's grasps, as `make infer` and the server's client write it:
# its owner mark and every file that may be in it (opengraspgen.io.replace_dir).
OUTPUT_STAGE = "infer"
OUTPUT_FILES = (
    "grasps.json",
    "grasps.npz",
    "grasps_graspgen.json",
    "grasps_isaac.yaml",
    "grasps.png",
    "grasps.html",
)


def check_output_dir(out: Path) -> Path:
    """Refuse `out` before any work unless it is new, empty or a grasps folder (nothing touched)."""
    return check_dir(out, OUTPUT_STAGE, OUTPUT_FILES)


@contextlib.contextmanager
def output_set(out: Path) -> Iterator[Path]:
    """A staging folder for one object's grasp files, which replaces `out` whole when the block
    succeeds; when it fails `out` is exactly as it was (opengraspgen.io.replace_dir). An OSError
    (a full disk) names `out`, not the staging folder, and says that nothing changed."""
    try:
        with replace_dir(out, OUTPUT_STAGE, OUTPUT_FILES) as staging:
            yield staging
    except OSError as e:
        if e.errno is None:
            raise
        raise OSError(
            e.errno, f"{e.strerror}; nothing written, {out} is as it was", str(out)
        ) from None


def _read_pcd(path: Path) -> np.ndarray:
    """PCD v0.7, DATA ascii or binary (not binary_compressed); the x, y, z fields."""
    raw = path.read_bytes()
    header, fields, sizes, types, counts, points = {}, [], [], [], [], 0
    pos = 0
    while True:
        end = raw.find(b"\n", pos)
        if end < 0:
            raise InputError(f"{path}: PCD header has no DATA line")
        line = raw[pos:end].decode("ascii", "replace").strip()
        pos = end + 1
        if not line or line.startswith("#"):
            continue
        key, *vals = line.split()
        header[key.upper()] = vals
        if key.upper() == "DATA":
            break
    fields = header.get("FIELDS", [])
    sizes = [int(s) for s in header.get("SIZE", [])]
    types = header.get("TYPE", [])
    counts = [int(c) for c in header.get("COUNT", ["1"] * len(fields))]
    points = int(header.get("POINTS", ["0"])[0])
    if not {"x", "y", "z"} <= set(fields):
        raise InputError(f"{path}: PCD has no x, y, z fields (fields: {fields})")
    mode = header["DATA"][0].lower()
    cols = []
    for f, c in zip(fields, counts):
        cols += [f] * c
    if mode == "ascii":
        arr = np.loadtxt(raw[pos:].decode("ascii").splitlines(), ndmin=2)
        return np.stack([arr[:, cols.index(a)] for a in "xyz"], 1)
    if mode == "binary":
        kinds = {
            ("F", 4): "f4",
            ("F", 8): "f8",
            ("I", 1): "i1",
            ("I", 2): "i2",
            ("I", 4): "i4",
            ("U", 1): "u1",
            ("U", 2): "u2",
            ("U", 4): "u4",
        }
        dt = np.dtype(
            [
                (f"{f}_{i}", "<" + kinds[(t, s)])
                for i, (f, t, s, c) in enumerate(zip(fields, types, sizes, counts))
                for _ in range(c)
            ]
        )
        rec = np.frombuffer(raw[pos : pos + dt.itemsize * points], dtype=dt, count=points)
        names = {
            f: n for n, f in zip(rec.dtype.names, [n.rsplit("_", 1)[0] for n in rec.dtype.names])
        }
        return np.stack([rec[names[a]].astype(np.float64) for a in "xyz"], 1)
    raise InputError(f"{path}: PCD DATA {mode!r} is not supported (save it as ascii or binary)")


def _load_npy(path: Path) -> np.ndarray:
    """np.load without pickles: an object array (pickled Python objects) is refused, never run."""
    try:
        return np.load(path, allow_pickle=False)
    except ValueError as e:
        if "allow_pickle" not in str(e):
            raise
        raise InputError(
            f"{path}: holds Python objects (a pickled object array), which are never loaded; "
            "save an (N, 3) array of numbers"
        ) from None


def _npy_points(arr: np.ndarray, path: Path) -> np.ndarray:
    """A .npy's coordinates: a plain (N, >= 3) numeric array, or a structured one (a PCL / Open3D
    export: fields x, y, z, maybe rgb, ...) whose x, y, z fields are stacked. Refused, naming the
    file: strings or objects (not coordinates), complex numbers (dropping the imaginary part
    would silently make up a cloud), structured arrays without x, y, z."""
    if arr.dtype.names is not None:
        missing = [a for a in "xyz" if a not in arr.dtype.names]
        if missing:
            raise InputError(
                f"{path}: structured array without field(s) {missing} (fields: {list(arr.dtype.names)})"
            )
        fields = [arr[a] for a in "xyz"]
        bad = [f"{a}: {f.dtype}" for a, f in zip("xyz", fields) if f.dtype.kind not in "iuf"]
        if bad or any(f.shape != arr.shape for f in fields):
            raise InputError(
                f"{path}: fields x, y, z must be plain numbers, got {bad or 'sub-arrays'}"
            )
        arr = np.stack([f.reshape(-1).astype(np.float64) for f in fields], 1)
    if arr.dtype.kind == "c":
        raise InputError(
            f"{path}: complex numbers ({arr.dtype}); expected real x, y, z coordinates"
        )
    if arr.dtype.kind not in "iuf":
        raise InputError(f"{path}: expected an (N, 3) array of numbers, got dtype {arr.dtype}")
    return arr


def _stderr(message: str) -> None:
    print(message, file=sys.stderr)


def load_points(
    path: str | Path,
    scale: float = 1.0,
    mesh_points: int = 4096,
    seed: int = 0,
    drop_nan: bool = False,
    warn: Callable[[str], None] = _stderr,
) -> tuple[np.ndarray, trimesh.Trimesh | None]:
    """(points (N, 3) in metres, the mesh if the input was one). `drop_nan`: drop the points with
    a NaN / infinite coordinate (invalid depth pixels) and `warn` how many, instead of refusing."""
    path = Path(path)
    if path.is_dir():
        raise InputError(f"{path}: is a directory, expected a point cloud or mesh file")
    if not path.is_file():
        raise InputError(f"{path}: file not found")
    if path.stat().st_size == 0:
        raise InputError(f"{path}: the file is empty")
    suffix = path.suffix.lower()
    mesh = None
    try:
        if suffix == ".npy":
            pts = _npy_points(_load_npy(path), path)
        elif suffix in (".xyz", ".txt"):
            pts = np.loadtxt(path, ndmin=2, comments="#")
        elif suffix == ".pcd":
            pts = _read_pcd(path)
        elif suffix in MESH_SUFFIXES:
            geom = trimesh.load(path, force=None)
            if isinstance(geom, trimesh.Scene):
                geom = geom.dump(concatenate=True)
            if isinstance(geom, trimesh.Trimesh) and len(geom.faces):
                mesh = geom.copy()
                mesh.apply_scale(scale)
                pts = None
            else:
                pts = np.asarray(geom.vertices)
        else:
            raise InputError(
                f"{path}: unsupported format {suffix!r} (clouds: {CLOUD_SUFFIXES}, meshes: {MESH_SUFFIXES})"
            )
    except InputError:
        raise
    except Exception as e:  # noqa: BLE001 - any parser failure is a bad file
        raise InputError(f"{path}: could not read it ({type(e).__name__}: {e})") from None
    if mesh is not None:
        if not np.all(np.isfinite(mesh.vertices)):
            raise InputError(f"{path}: the mesh has NaN or infinite vertex coordinates")
        check_extent(np.asarray(mesh.vertices), path, scale)
        return complete_cloud(mesh, mesh_points, np.random.default_rng(seed)).astype(
            np.float64
        ), mesh
    pts = np.asarray(pts)
    if pts.dtype.kind not in "iuf":  # a parser's strings / objects, or bool
        raise InputError(f"{path}: expected numbers, got an array of {pts.dtype}")
    if pts.ndim != 2 or pts.shape[1] < 3:
        raise InputError(
            f"{path}: expected an (N, 3) array of x, y, z (extra columns are ignored), got shape {pts.shape}"
        )
    pts = np.asarray(pts[:, :3], dtype=np.float64)
    if scale != 1.0:
        pts = pts * scale
    if drop_nan:
        keep = np.all(np.isfinite(pts), axis=1)
        if not keep.all():
            warn(
                f"warning: {path}: dropped {int((~keep).sum())} of {len(pts)} points with NaN or infinite "
                "coordinates (--drop-nan)"
            )
            pts = pts[keep]
    return check_points(pts, path, scale), None


def units_hint(ext: float, scale: float = 1.0) -> str:
    """What to do about an extent `ext` (m, after `scale`) above MAX_EXTENT_M: the units that make
    it object-sized (--scale to pass, times the current `scale`), or segmenting a scene."""
    lo, hi = OBJECT_SIZE_M
    fits = [(name, f) for name, f in UNITS if lo <= ext * f <= hi]
    if not fits:
        return "segment the object from the scene first, and check its units (--scale converts them to metres)"
    names = " or ".join(name for name, _ in fits)
    sizes = ", ".join(f"x{f:g}: {ext * f:.2g} m" for _, f in fits)
    scales = " or ".join(f"{f * scale:g}" for _, f in fits)
    hint = f"looks like {names} ({sizes}): pass --scale {scales}"
    if ext <= SCENE_MAX_M:
        hint += "; if it is a scene in metres, segment the object from it first"
    return hint


def check_extent(pts: np.ndarray, where, scale: float) -> None:
    ext = float(np.max(pts.max(0) - pts.min(0)))
    if ext > MAX_EXTENT_M:
        raise InputError(
            f"{where}: the object spans {ext:.3g} m, more than {MAX_EXTENT_M} m: {units_hint(ext, scale)}"
        )
    if ext < MIN_EXTENT_M:
        raise InputError(
            f"{where}: the object spans only {ext * 1000:.3g} mm: wrong units? (pass --scale to convert to metres)"
        )


def check_points(pts: np.ndarray, where, scale: float = 1.0) -> np.ndarray:
    """Validate a cloud (N, 3) in metres; returns it unchanged or raises InputError."""
    if len(pts) == 0:
        raise InputError(f"{where}: the point cloud is empty")
    bad = ~np.all(np.isfinite(pts), axis=1)
    if bad.any():
        raise InputError(
            f"{where}: {int(bad.sum())} of {len(pts)} points are NaN or infinite "
            "(invalid depth pixels?): drop them first (infer: pass --drop-nan)"
        )
    if len(pts) < MIN_POINTS:
        raise InputError(
            f"{where}: only {len(pts)} points; at least {MIN_POINTS} are needed "
            "(a closer or larger segment of the object)"
        )
    check_extent(pts, where, scale)
    return pts
