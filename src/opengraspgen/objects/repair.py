"""Reading, repairing and validating meshes; mass properties (docs/design.md §4). Shared by all sources.

A mesh either comes out of `repair_mesh` as one watertight, outward-wound body of sane size, or
`MeshRejected` is raised with a one-line reason that goes into the manifest; the caller records it
and moves on, so one bad file never stops a run.

Repairs applied, in order (each one standard and recorded in the notes):
1. merge duplicate vertices, drop degenerate / duplicate faces;
2. bodies: connected components whose convex-hull volume is below `FRAGMENT_FRACTION` of the
   largest one's are dropped as fragments (scan debris, stray triangles). If several substantial
   bodies remain and each is closed, they are united (manifold3d); the mesh is accepted only if
   the union is one body (parts that overlap or touch). Separate substantial bodies are rejected:
   which one is "the object" is not ours to guess;
3. winding made consistent and outward (`trimesh.repair.fix_normals`);
4. holes: boundary loops are closed with a fan around the loop centroid (the usual "close holes"
   repair; a planar cut of a scan is closed exactly). A vertex shared by two holes, or an edge used
   by three faces, is non-manifold beyond this repair and rejects the mesh;
5. validation: watertight, positive volume, finite, largest extent within [min_size, max_size].

`simplify` then brings a mesh under a face budget with a bounded surface error, and
`mass_properties` integrates the closed surface at a density.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import manifold3d as mf
import numpy as np
import trimesh

SUPPORTED_SUFFIXES = (".obj", ".stl", ".ply", ".glb", ".gltf", ".off")
# A component below 1 % of the main body's convex-hull volume is debris (scan specks, stray
# triangles): dropping it changes the mass by ~1 % at most for a compact object.
FRAGMENT_FRACTION = 0.01
# Volume below this fraction of the bounding box is a flat or degenerate sheet, not a solid.
MIN_FILL_FRACTION = 1e-6


class MeshRejected(Exception):
    """A mesh that cannot be used; `reason` is one line for the manifest."""

    def __init__(self, reason: str):
        super().__init__(reason)
        self.reason = reason


@dataclass(frozen=True)
class MassProperties:
    mass: float  # kg
    volume: float  # m^3
    com: tuple[float, float, float]  # centre of mass, mesh frame, m
    inertia: tuple[tuple[float, float, float], ...]  # 3x3 about the COM, mesh axes, kg m^2
    extents: tuple[float, float, float]  # axis-aligned bounding-box size, m


def _first_line(e: BaseException) -> str:
    text = str(e).strip().splitlines()
    return f"{type(e).__name__}: {text[0]}" if text else type(e).__name__


def read_mesh(path: Path, scale: float) -> trimesh.Trimesh:
    """Read a mesh file as one triangle soup (scene parts concatenated) and apply `scale`."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in SUPPORTED_SUFFIXES:
        supported = ", ".join(SUPPORTED_SUFFIXES)
        shown = suffix or "(no extension)"
        raise MeshRejected(f"unsupported format {shown!r} (supported: {supported})")
    if not path.is_file():
        raise MeshRejected(f"file not found: {path}")
    if path.stat().st_size == 0:
        raise MeshRejected("empty file")
    try:
        loaded = trimesh.load(path, force="mesh", process=False)
    except Exception as e:  # noqa: BLE001 - trimesh raises many kinds; all mean "unreadable"
        raise MeshRejected(f"unreadable mesh file ({_first_line(e)})") from None
    if not isinstance(loaded, trimesh.Trimesh) or len(loaded.faces) == 0:
        raise MeshRejected("no triangles in file")
    return scaled(loaded, scale)


def scaled(mesh: trimesh.Trimesh, scale: float) -> trimesh.Trimesh:
    """A bare copy (vertices and faces only) with non-finite coordinates rejected, then scaled."""
    v = np.asarray(mesh.vertices, np.float64)
    bad = int((~np.isfinite(v)).any(axis=1).sum())
    if bad:
        raise MeshRejected(f"{bad} vertices have NaN or infinite coordinates")
    return trimesh.Trimesh(v * scale, np.asarray(mesh.faces, np.int64), process=False)


def _clean(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    mesh = mesh.copy()
    mesh.merge_vertices()
    mesh.update_faces(mesh.nondegenerate_faces())
    mesh.update_faces(mesh.unique_faces())
    mesh.remove_unreferenced_vertices()
    return mesh


def _hull_volume(mesh: trimesh.Trimesh) -> float:
    try:
        return float(mesh.convex_hull.volume)
    except Exception:  # noqa: BLE001 - qhull fails on flat / collinear point sets: that is zero volume
        return 0.0


def _manifold(mesh: trimesh.Trimesh) -> mf.Manifold:
    return mf.Manifold(
        mf.Mesh64(
            vert_properties=np.asarray(mesh.vertices, np.float64),
            tri_verts=np.asarray(mesh.faces, np.uint64),
        )
    )


def _from_manifold(m: mf.Manifold) -> trimesh.Trimesh:
    out = m.to_mesh64()
    verts = np.asarray(out.vert_properties, np.float64)[:, :3]
    return trimesh.Trimesh(verts, np.asarray(out.tri_verts, np.int64), process=True)


def _close_holes(mesh: trimesh.Trimesh) -> int:
    """Close every boundary loop with a fan around its centroid, in place. Returns loops closed."""
    # Boundary edges are the directed face edges whose reverse does not exist; after fix_normals
    # they run consistently, so walking a -> b from each vertex traces each hole once.
    edges = mesh.edges  # (3F, 2) directed, in face winding order
    keys = {tuple(e) for e in edges.tolist()}
    boundary = [(a, b) for a, b in edges.tolist() if (b, a) not in keys]
    if not boundary:
        return 0
    nxt: dict[int, int] = {}
    for a, b in boundary:
        if a in nxt:
            raise MeshRejected("non-manifold beyond repair: a vertex is shared by two holes")
        nxt[a] = b
    verts, faces = list(mesh.vertices), mesh.faces.tolist()
    loops, seen = 0, set()
    for start in sorted(nxt):
        if start in seen:
            continue
        loop, v = [], start
        while v not in seen:
            seen.add(v)
            loop.append(v)
            v = nxt.get(v, -1)
            if v == -1:
                raise MeshRejected("non-manifold beyond repair: a hole boundary does not close")
        centre = len(verts)
        verts.append(np.mean(mesh.vertices[loop], axis=0))
        # The hole's edge a -> b belongs to a face wound a -> b, so the new face runs b -> a.
        faces += [[loop[(i + 1) % len(loop)], loop[i], centre] for i in range(len(loop))]
        loops += 1
    mesh.vertices, mesh.faces = np.asarray(verts), np.asarray(faces)
    return loops


def _single_body(mesh: trimesh.Trimesh, notes: list[str]) -> trimesh.Trimesh:
    parts = mesh.split(only_watertight=False)
    if len(parts) <= 1:
        return mesh
    sizes = np.array([_hull_volume(p) for p in parts])
    order = np.argsort(-sizes, kind="stable")
    if sizes[order[0]] <= 0:
        raise MeshRejected("zero volume: every part is flat or degenerate, not a solid")
    keep = [int(i) for i in order if sizes[i] >= FRAGMENT_FRACTION * sizes[order[0]]]
    dropped = len(parts) - len(keep)
    if dropped:
        notes.append(f"dropped {dropped} fragment(s) < {FRAGMENT_FRACTION:.0%} of the main body")
    if len(keep) == 1:
        return parts[keep[0]]
    bodies = [parts[i] for i in keep]
    volumes = ", ".join(f"{sizes[i] * 1e6:.1f}" for i in keep)
    desc = f"{len(bodies)} separate bodies (hull volumes {volumes} cm^3)"
    for b in bodies:
        trimesh.repair.fix_normals(b)
    if not all(b.is_watertight for b in bodies):
        raise MeshRejected(f"several bodies: {desc}; supply one body per file")
    union = mf.Manifold.batch_boolean([_manifold(b) for b in bodies], mf.OpType.Add)
    if union.status() != mf.Error.NoError or len(union.decompose()) != 1:
        raise MeshRejected(f"several bodies: {desc} that do not touch; supply one body per file")
    notes.append(f"united {len(bodies)} overlapping bodies")
    return _from_manifold(union)


def repair_mesh(
    mesh: trimesh.Trimesh, min_size: float, max_size: float
) -> tuple[trimesh.Trimesh, list[str]]:
    """One watertight, outward-wound body (a new mesh) and notes on what was repaired."""
    # Flat and degenerate inputs are expected here: trimesh then divides by a zero volume while
    # computing a centre of mass we do not use; the zero volume itself is rejected below.
    with np.errstate(divide="ignore", invalid="ignore"):
        return _repair(mesh, min_size, max_size)


def _repair(
    mesh: trimesh.Trimesh, min_size: float, max_size: float
) -> tuple[trimesh.Trimesh, list[str]]:
    notes: list[str] = []
    mesh = _single_body(_clean(mesh), notes)
    flipped = mesh.is_winding_consistent and mesh.volume < 0
    trimesh.repair.fix_normals(mesh)
    if flipped:
        notes.append("flipped inverted faces")
    if not mesh.is_watertight:
        closed = _close_holes(mesh)
        mesh = _clean(mesh)
        trimesh.repair.fix_normals(mesh)
        if not mesh.is_watertight:
            raise MeshRejected("non-manifold beyond repair: edges shared by more than two faces")
        notes.append(f"closed {closed} hole(s)")
    validate_mesh(mesh, min_size, max_size)
    return mesh, notes


def validate_mesh(mesh: trimesh.Trimesh, min_size: float, max_size: float) -> None:
    """Raise MeshRejected unless `mesh` is a finite, watertight solid of sane size."""
    if len(mesh.faces) == 0 or not np.isfinite(mesh.vertices).all():
        raise MeshRejected("no faces or non-finite vertices")
    if not (mesh.is_watertight and mesh.is_winding_consistent):
        raise MeshRejected("not watertight")
    size = float(mesh.extents.max())
    if size > max_size:
        raise MeshRejected(
            f"wrong units? extents are {size:.4g} m (limit {max_size} m): set the source's scale"
        )
    if size < min_size:
        raise MeshRejected(
            f"wrong units? extents are {size:.3g} m (minimum {min_size} m): set the source's scale"
        )
    if mesh.volume <= MIN_FILL_FRACTION * float(np.prod(mesh.extents)):
        raise MeshRejected(
            f"zero volume ({mesh.volume:.3g} m^3): a flat or degenerate surface, not a solid"
        )


def _pinched(m: mf.Manifold) -> bool:
    """True if two vertices of `m` share a position: manifold3d keeps them apart, but any reader
    that merges vertices by position (trimesh does by default) then sees non-manifold edges."""
    v = np.asarray(m.to_mesh64().vert_properties)[:, :3]
    return len(np.unique(v, axis=0)) != len(v) or len(m.decompose()) != 1


def simplify(mesh: trimesh.Trimesh, max_faces: int) -> tuple[trimesh.Trimesh, str]:
    """Reduce to at most `max_faces` faces (manifold3d edge collapse, surface error bounded).

    The tolerance grows from 0.01 % of the object size until the budget is met, and stops at
    0.5 % so a small budget cannot melt an object. Edge collapse may pinch thin walls into
    coincident vertices; such results are skipped. If no tolerance meets the budget, the valid
    result with the fewest faces is kept (or the input), and the note says so."""
    n_in = len(mesh.faces)
    if n_in <= max_faces:
        return mesh, ""
    size = float(mesh.extents.max())
    src = _manifold(mesh)
    best: tuple[int, float, mf.Manifold] | None = None
    tol = size * 1e-4
    while tol <= size * 5e-3:
        out = src.simplify(tol)
        if not _pinched(out) and (best is None or out.num_tri() < best[0]):
            best = (out.num_tri(), tol, out)
            if best[0] <= max_faces:
                break
        tol *= 1.5
    if best is None:
        return mesh, f"kept {n_in} faces (over the {max_faces}-face budget): simplifying pinched it"
    n_out, tol, out = best
    note = f"simplified {n_in} -> {n_out} faces (surface moved < {tol * 1e3:.2f} mm)"
    if n_out > max_faces:
        note += f", over the {max_faces}-face budget (more would pinch it or exceed 0.5 % error)"
    return _from_manifold(out), note


def min_width(mesh: trimesh.Trimesh) -> float:
    """Smallest extent of the oriented bounding box: the gripper must open wider than this."""
    return float(mesh.bounding_box_oriented.primitive.extents.min())


def _clean_float(x: float) -> float:
    return float(x) + 0.0  # turns -0.0 into 0.0 so the manifest never shows "-0.0"


def mass_properties(mesh: trimesh.Trimesh, density: float) -> MassProperties:
    """Mass, COM and inertia about the COM of the solid at `density` (kg/m^3).

    trimesh integrates at density 1 unless told; passing it explicitly scales mass and inertia."""
    mp = trimesh.triangles.mass_properties(mesh.triangles, density=density)
    return MassProperties(
        mass=_clean_float(mp.mass),
        volume=_clean_float(mp.volume),
        com=tuple(_clean_float(c) for c in mp.center_mass),
        inertia=tuple(tuple(_clean_float(v) for v in row) for row in mp.inertia),
        extents=tuple(_clean_float(e) for e in mesh.extents),
    )


# A grid far below any physical size (1 nm): recentred coordinates are snapped to it, so a mesh
# placed anywhere gives the same recentred vertices (float error of the shift: ~1e-14 m at 100 m).
RECENTRE_GRID_M = 1e-9


def recentre(mesh: trimesh.Trimesh) -> tuple[trimesh.Trimesh, tuple[float, float, float]]:
    """The mesh moved so its bounding-box centre is the origin, and that centre in the input frame
    (the offset to keep: input = recentred + origin). Simulation precision then does not depend on
    where a CAD or scan file happened to put the object."""
    v = np.asarray(mesh.vertices, dtype=np.float64)
    if len(v) == 0 or not np.isfinite(v).all():
        return mesh, (0.0, 0.0, 0.0)  # left to the checks, which reject it with the reason
    origin = (v.min(axis=0) + v.max(axis=0)) / 2.0
    moved = np.round((v - origin) / RECENTRE_GRID_M) * RECENTRE_GRID_M + 0.0  # + 0.0: no -0.0
    out = trimesh.Trimesh(moved, np.asarray(mesh.faces), process=False)
    return out, (float(origin[0]), float(origin[1]), float(origin[2]))
