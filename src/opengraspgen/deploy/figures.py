"""Pictures of grasps: static PNGs (matplotlib) and self-contained interactive HTML (plotly).

Everything is drawn in the object mesh frame, in metres. A grasp is the 4x4 pose of the gripper
BASE frame. It is drawn as a gripper-shaped marker built from the gripper description
(`gripper_marker`): for a parallel jaw, two filled finger boxes whose inner faces sit where the
open fingers' inner faces are and whose tips reach the fingertips, a crossbar at the finger base
and a stem back to the base origin (the boxes are slimmer than the real fingers so that the
object stays visible); for a suction cup, the shaft and the cup's bell out to the lip ring.
`gripper_lines` is the matching 1-pixel wireframe (stem, crossbar, fingers along the inner faces),
used for grasps that are listed but not drawn by default.

Readable defaults:

- `grasps_figure` (inference, `grasps.png` / `grasps.html`): the best `DEFAULT_TOP` (10) grasps by
  score, coloured by score (viridis, colorbar), numbered by rank next to each marker and listed
  "#rank score" in the legend; the best grasp is red, drawn thicker and outlined on top. The object
  is a shaded mesh (Lambert shading of each face under a fixed light) or a point cloud coloured by
  height. `top=None` draws every grasp.
- `shard_figure` (a labelled shard): up to `DEFAULT_SHARD_TOP` (10) held grasps (green) and up to 10
  failed ones (each failure kind its own red/orange; the failures are shared out round-robin over
  the failure kinds), picked by evenly spaced strides in shard order, never at random; not-simulated
  grasps (grey) only with `top=None` (all grasps). The legend counts every outcome of the shard.
- `decomposition_figure`: the convex parts of an object, one colour per part.

The HTML views show the same selection as gripper markers (hover: rank and score, or outcome and
score) and keep every other grasp as a wireframe trace that starts hidden: click its legend entry
("...: +N hidden") to show it.

Outputs are deterministic: fixed figure sizes and DPI, no timestamps in the files, selections by
rank or by fixed strides (never at random), plotly's div id fixed and plotly.js embedded (the
HTML works offline). PNGs are drawn on a bare matplotlib Figure with an explicit Agg canvas (no
pyplot, so the caller's backend is untouched) without the "Software" PNG tag. Files are written
atomically (`opengraspgen.io.atomic_path`). Repeated runs give identical bytes.

CLI (`opengraspgen.deploy.render`):
`python -m opengraspgen.deploy.render shard SHARD --objects data/objects --out OUT_STEM [--top N | --all]`
and `python -m opengraspgen.deploy.render decomposition OBJECT_ID --objects ... --parts ... --out ...`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import trimesh

from opengraspgen.grippers import GripperDescription
from opengraspgen.io import atomic_path
from opengraspgen.outcomes import OUTCOME_NAMES

PANEL_INCHES = 5.0  # each 3-D view is a 5 x 5 in panel: views=2 gives a 10 x 5 in figure
DPI = 100
MAX_MESH_FACES_PNG = 4000  # larger meshes are drawn with a fixed stride over their faces
MAX_MESH_FACES_HTML = 50000
MAX_POINTS_PNG = 5000
MAX_POINTS_HTML = 20000
HTML_DIV_ID = "opengraspgen-view"
HTML_DECIMALS = 6  # coordinates rounded to 1 um in the HTML payload

DEFAULT_TOP = 10  # grasps_figure: the best 10 grasps by score
DEFAULT_SHARD_TOP = 10  # shard_figure: up to 10 held + up to 10 failed grasps
MAX_LEGEND_GRASPS = 20  # above this many drawn grasps the legend names only the best one
MARKER_WIDTH = 0.12  # marker finger width, fraction of the opening (capped by the real finger)
BEST_THICKNESS = 1.7  # the best grasp's marker is this much thicker

NOT_SIMULATED_NAME = "not_simulated"
OUTCOME_RGBA: dict[int, tuple[float, float, float, float]] = {
    -1: (0.55, 0.55, 0.55, 1.0),  # not simulated: grey
    0: (0.10, 0.65, 0.20, 1.0),  # held: green
    1: (1.00, 0.60, 0.00, 1.0),  # dropped during shake: orange
    2: (0.95, 0.35, 0.05, 1.0),  # lost during closing: red-orange
    3: (0.85, 0.05, 0.10, 1.0),  # initial collision: red
    4: (0.80, 0.10, 0.55, 1.0),  # no contact: magenta-red
    5: (0.50, 0.05, 0.05, 1.0),  # unstable: dark red
    6: (0.95, 0.75, 0.10, 1.0),  # no seal (suction): amber
}
BEST_RGBA = (0.85, 0.10, 0.10, 1.0)  # the best grasp of an inference picture (not in viridis)
MESH_RGB = (0.74, 0.76, 0.80)  # light blue-grey, shaded per face
MESH_ALPHA = 0.9  # almost opaque: grasps behind the object show faintly through it
MESH_GREY = 0.78  # the translucent surface under convex parts
POINT_CMAP, POINT_RANGE = "bone", (0.3, 0.85)  # point clouds coloured by height (low = dark)
DEFAULT_GRASP_RGBA = (0.10, 0.20, 0.70, 1.0)  # grasps drawn without `colors`
LIGHT = np.array([0.4, -0.5, 0.77]) / np.linalg.norm([0.4, -0.5, 0.77])

Rgba = tuple[float, float, float, float]


# --------------------------------------------------------------------------- geometry


def gripper_segments(gripper: GripperDescription) -> np.ndarray:
    """(S, 2, 3) wireframe segments of the fully open gripper in its base frame.

    Parallel jaw: stem (origin -> finger base), crossbar (between the inner finger faces at the
    bottom of the finger box), and the two fingers (inner face, finger bottom -> finger top).
    Suction: a stem to the top of the cup, the cup's outline, and its lip as a 12-gon."""
    if gripper.kind == "suction":
        d, r = gripper.depth, gripper.max_opening / 2
        h = gripper.cup.height if gripper.cup is not None else 0.0
        ang = 2 * np.pi * np.arange(13) / 12
        lip = np.stack([r * np.cos(ang), r * np.sin(ang), np.full(13, d)], 1)
        ring = np.stack([lip[:-1], lip[1:]], 1)  # the lip as a 12-gon
        stem = np.array(
            [[[0, 0, 0], [0, 0, d - h]], [[-r, 0, d], [0, 0, d - h]], [[r, 0, d], [0, 0, d - h]]]
        )
        return np.concatenate([stem, ring]).astype(np.float64)
    pos, neg = gripper.finger_boxes()
    x_pos, x_neg = pos.lo[0], neg.hi[0]  # inner faces of the +x and -x fingers
    y = float(pos.center[1])
    z0, z1 = pos.lo[2], pos.hi[2]  # finger base and fingertip heights
    return np.array(
        [
            [[0, y, 0], [0, y, z0]],  # stem
            [[x_neg, y, z0], [x_pos, y, z0]],  # crossbar
            [[x_pos, y, z0], [x_pos, y, z1]],  # +x finger
            [[x_neg, y, z0], [x_neg, y, z1]],  # -x finger
        ],
        dtype=np.float64,
    )


def _transform(poses: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Base-frame points (..., 3) under each pose (G,4,4): (G, ..., 3)."""
    poses = np.asarray(poses, dtype=np.float64).reshape(-1, 4, 4)
    flat = pts.reshape(-1, 3)
    out = np.einsum("gij,kj->gki", poses[:, :3, :3], flat) + poses[:, None, :3, 3]
    return out.reshape((len(poses), *pts.shape))


def gripper_lines(gripper: GripperDescription, poses: np.ndarray) -> np.ndarray:
    """(G, S, 2, 3) wireframe segments of each grasp (base-frame poses (G,4,4)), object frame."""
    return _transform(poses, gripper_segments(gripper))


# corners of a box by bits (x: 1, y: 2, z: 4 set = the high side); its six faces as quads
_BOX_FACES = np.array(
    [[0, 2, 6, 4], [1, 5, 7, 3], [0, 4, 5, 1], [2, 3, 7, 6], [0, 1, 3, 2], [4, 6, 7, 5]]
)


def _box_quads(lo: Sequence[float], hi: Sequence[float]) -> np.ndarray:
    """(6, 4, 3) faces of the axis-aligned box lo..hi."""
    lo, hi = np.asarray(lo, np.float64), np.asarray(hi, np.float64)
    bits = (np.arange(8)[:, None] >> np.arange(3)) & 1
    return np.where(bits, hi, lo)[_BOX_FACES]


def _ring_quads(r0: float, z0: float, r1: float, z1: float, n: int = 12) -> np.ndarray:
    """(n, 4, 3) side faces of the frustum from radius r0 at z0 to r1 at z1 (about +z)."""
    ang = 2 * np.pi * np.arange(n + 1) / n
    c, s = np.cos(ang), np.sin(ang)
    ring0 = np.stack([r0 * c, r0 * s, np.full(n + 1, z0)], 1)
    ring1 = np.stack([r1 * c, r1 * s, np.full(n + 1, z1)], 1)
    return np.stack([ring0[:-1], ring0[1:], ring1[1:], ring1[:-1]], 1)


def gripper_marker(gripper: GripperDescription, thickness: float = 1.0) -> np.ndarray:
    """(Q, 4, 3) faces of the open gripper's marker in its base frame (see the module docstring).

    Parallel jaw: finger boxes from the inner face outwards (width `MARKER_WIDTH` x opening, at
    most the real finger's), fingertip height and finger base from the description, a crossbar
    under the finger bases and a stem to the origin. `thickness` scales the widths, not the
    positions of the inner faces and tips. Suction: shaft and cup bell out to the lip ring."""
    if gripper.kind == "suction":
        d, r = gripper.depth, gripper.max_opening / 2
        h = gripper.cup.height if gripper.cup is not None else r
        rs = (gripper.cup.shaft_radius if gripper.cup is not None else r / 3) * thickness
        return np.concatenate([_ring_quads(rs, 0.0, rs, d - h), _ring_quads(rs, d - h, r, d)])
    pos, _ = gripper.finger_boxes()
    real = min(pos.hi[0] - pos.lo[0], pos.hi[1] - pos.lo[1])
    w = min(real, MARKER_WIDTH * gripper.max_opening) * thickness
    xi, yc, z0, z1 = pos.lo[0], float(pos.center[1]), pos.lo[2], pos.hi[2]
    b = 0.6 * w  # crossbar and stem thickness
    boxes = [
        ((xi, yc - w / 2, z0), (xi + w, yc + w / 2, z1)),  # +x finger
        ((-xi - w, yc - w / 2, z0), (-xi, yc + w / 2, z1)),  # -x finger
        ((-xi - w, yc - b / 2, z0 - b), (xi + w, yc + b / 2, z0)),  # crossbar
        ((-b / 2, yc - b / 2, 0.0), (b / 2, yc + b / 2, z0 - b)),  # stem
    ]
    return np.concatenate([_box_quads(lo, hi) for lo, hi in boxes])


def gripper_quads(
    gripper: GripperDescription, poses: np.ndarray, thickness: float = 1.0
) -> np.ndarray:
    """(G, Q, 4, 3) marker faces (`gripper_marker`) of each grasp, object frame."""
    return _transform(poses, gripper_marker(gripper, thickness))


# --------------------------------------------------------------------------- colours


def score_colors(scores: np.ndarray) -> np.ndarray:
    """(G, 4) RGBA from viridis for scores in [0, 1] (clipped); NaN scores are grey."""
    from matplotlib import colormaps

    s = np.asarray(scores, dtype=np.float64).reshape(-1)
    out = colormaps["viridis"](np.clip(np.nan_to_num(s, nan=0.0), 0.0, 1.0))
    out[~np.isfinite(s)] = OUTCOME_RGBA[-1]
    return out


def outcome_colors(outcome: np.ndarray) -> np.ndarray:
    """(G, 4) RGBA: held green, each failure its own red/orange, not simulated (-1) grey."""
    o = np.asarray(outcome).reshape(-1).astype(np.int64)
    out = np.empty((len(o), 4))
    for code in np.unique(o):
        out[o == code] = OUTCOME_RGBA.get(int(code), OUTCOME_RGBA[-1])
    return out


def outcome_name(code: int) -> str:
    return NOT_SIMULATED_NAME if code < 0 else OUTCOME_NAMES.get(int(code), f"outcome_{code}")


def part_colors(n: int) -> np.ndarray:
    """(n, 4) RGBA, one distinct colour per convex part (tab10, then light tab20; no greys)."""
    from matplotlib import colormaps

    tab = np.concatenate([colormaps["tab10"].colors, colormaps["tab20"].colors[1::2]])
    tab = tab[np.ptp(tab, axis=1) > 0.05]  # no greys: those are the mesh's colour
    rgb = tab[np.arange(n) % len(tab)]
    return np.concatenate([rgb, np.ones((n, 1))], axis=1)


def height_colors(points: np.ndarray) -> np.ndarray:
    """(N, 4) RGBA of points by height z: `POINT_CMAP` from dark (lowest) to light (highest)."""
    from matplotlib import colormaps

    z = np.asarray(points, np.float64).reshape(-1, 3)[:, 2]
    t = (z - z.min()) / max(float(np.ptp(z)), 1e-9) if len(z) else z
    return colormaps[POINT_CMAP](POINT_RANGE[0] + (POINT_RANGE[1] - POINT_RANGE[0]) * t)


def _shade(faces: np.ndarray, rgb: np.ndarray) -> np.ndarray:
    """Lambert-like shading of planar faces (T,K,3) under the fixed `LIGHT`: (T,3) colours.

    `rgb` is one colour (3,) or one per face (T,3); shading only scales its brightness."""
    n = np.cross(faces[:, 1] - faces[:, 0], faces[:, 2] - faces[:, 0])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
    k = 0.5 + 0.5 * np.abs(n @ LIGHT)  # two-sided: mesh normals are not always consistent
    rgb = np.asarray(rgb, np.float64)[..., :3]
    return np.clip(np.broadcast_to(rgb, (len(faces), 3)) * k[:, None], 0, 1)


def _grasp_colors(colors: np.ndarray | None, n: int) -> np.ndarray:
    if colors is None:
        return np.tile(DEFAULT_GRASP_RGBA, (n, 1))
    colors = np.asarray(colors, np.float64)
    if colors.shape != (n, 4) and colors.shape != (n, 3):
        raise ValueError(f"colors must be (G,4) RGBA for {n} grasps, got {colors.shape}")
    if colors.shape[1] == 3:
        colors = np.concatenate([colors, np.ones((n, 1))], axis=1)
    return colors


def _hex(rgba: np.ndarray) -> str:
    r, g, b = (round(float(c) * 255) for c in rgba[:3])
    return f"#{r:02x}{g:02x}{b:02x}"


# --------------------------------------------------------------------------- meshes, subsets


def _stride(n: int, limit: int) -> np.ndarray:
    """Deterministic evenly spaced subset of range(n) of at most `limit` items, keeping the last."""
    if n <= limit:
        return np.arange(n)
    return np.unique(np.linspace(0, n - 1, max(limit, 0)).round().astype(np.int64))


def decimate(v: np.ndarray, f: np.ndarray, max_faces: int) -> tuple[np.ndarray, np.ndarray]:
    """At most `max_faces` triangles by vertex clustering (deterministic, numpy only).

    Vertices are snapped to a cubic grid, each occupied cell becomes one vertex (the mean of its
    vertices) and collapsed or duplicate triangles are dropped; the grid is coarsened until the
    mesh fits. Good enough for a preview surface; meshes that fit are returned as is."""
    v, f = np.asarray(v, np.float64), np.asarray(f, np.int64)
    if len(f) <= max_faces:
        return v, f
    lo, size = v.min(axis=0), max(float(np.ptp(v, axis=0).max()), 1e-9)
    cells = max(4, int(2 * np.sqrt(max_faces)))  # a surface of ~max_faces/2 vertices needs fewer
    while True:
        k = np.minimum(np.floor((v - lo) / size * cells).astype(np.int64), cells - 1)
        key = (k[:, 0] * cells + k[:, 1]) * cells + k[:, 2]
        _, inverse = np.unique(key, return_inverse=True)
        n = int(inverse.max()) + 1
        nv = np.zeros((n, 3))
        np.add.at(nv, inverse, v)
        nv /= np.bincount(inverse, minlength=n)[:, None]
        nf = inverse[f]
        nf = nf[(nf[:, 0] != nf[:, 1]) & (nf[:, 1] != nf[:, 2]) & (nf[:, 0] != nf[:, 2])]
        _, first = np.unique(np.sort(nf, axis=1), axis=0, return_index=True)
        nf = nf[np.sort(first)]
        if len(nf) <= max_faces or cells <= 2:
            return nv, nf[:max_faces]
        cells = int(cells * 0.75)


def _mesh_arrays(mesh: Any) -> tuple[np.ndarray, np.ndarray]:
    if isinstance(mesh, trimesh.Trimesh):
        return np.asarray(mesh.vertices, np.float64), np.asarray(mesh.faces, np.int64)
    v, f = mesh
    return np.asarray(v, np.float64).reshape(-1, 3), np.asarray(f, np.int64).reshape(-1, 3)


def _need_gripper(gripper: GripperDescription | None) -> GripperDescription:
    if gripper is None:
        raise ValueError("drawing grasps needs the gripper description (gripper=...)")
    return gripper


def select_labelled(outcome: np.ndarray, top: int | None = DEFAULT_SHARD_TOP) -> np.ndarray:
    """(G,) bool: the labelled grasps a shard picture draws. `top=None`: all of them. Else up to
    `top` held grasps and up to `top` failed ones, by evenly spaced strides in the given order
    (never at random); the failed quota goes round-robin over the failure kinds (lowest code
    first) so that every kind shows when it can. Not-simulated grasps (code < 0) are left out."""
    o = np.asarray(outcome).reshape(-1).astype(np.int64)
    if top is None:
        return np.ones(len(o), dtype=bool)
    top = max(int(top), 0)
    keep = np.zeros(len(o), dtype=bool)
    held = np.flatnonzero(o == 0)
    keep[held[_stride(len(held), top)]] = True
    codes, counts = np.unique(o[o > 0], return_counts=True)
    quota, want = np.zeros(len(codes), dtype=np.int64), min(top, int(counts.sum()))
    while quota.sum() < want:  # one more of each kind that has more, lowest code first
        for i in np.flatnonzero(quota < counts)[: want - int(quota.sum())]:
            quota[i] += 1
    for code, q in zip(codes.tolist(), quota.tolist()):
        rows = np.flatnonzero(o == code)
        keep[rows[_stride(len(rows), q)]] = True
    return keep


# --------------------------------------------------------------------------- PNG


@dataclass
class _Scene:
    """What one PNG view draws, in draw order, and the extent its axes must show."""

    # (faces (T,4,3), face RGBA (T,4), edge RGBA (T,4) or (0,4) for none), one collection each
    polys: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = field(default_factory=list)
    points: np.ndarray | None = None
    point_rgba: np.ndarray | None = None
    overlay: np.ndarray | None = None  # (S,2,3) segments drawn on top (the best grasp)
    tags: list[tuple[np.ndarray, str]] = field(default_factory=list)  # (xyz, text)
    extent: list[np.ndarray] = field(default_factory=list)
    merge: bool = False  # polys[0] is the plain object mesh: grasp markers join it (depth sorting)

    def bounds(self) -> tuple[np.ndarray, float]:
        """Centre and half side of the cube that holds everything drawn."""
        if not self.extent:
            return np.zeros(3), 0.05
        allp = np.concatenate(self.extent)
        lo, hi = allp.min(axis=0), allp.max(axis=0)
        return (lo + hi) / 2, max(float((hi - lo).max()) / 2, 1e-3) * 1.02


def _rgba(rgb: np.ndarray, alpha: float) -> np.ndarray:
    return np.concatenate([rgb, np.full((len(rgb), 1), alpha)], axis=1)


def _as_quads(tris: np.ndarray) -> np.ndarray:
    """Triangles (T,3,3) as degenerate quads (T,4,3), to share one collection with quads."""
    return tris[:, [0, 1, 2, 2]]


def _object_layers(scene: _Scene, mesh: Any, points: Any, parts: Any, part_rgba: Any) -> None:
    """The object: one shaded mesh (or a translucent one under convex parts) and/or points."""
    if mesh is not None:
        v, f = _mesh_arrays(mesh)
        scene.extent.append(v)
        v, f = decimate(v, f, MAX_MESH_FACES_PNG)
        faces = _as_quads(v[f])
        if parts:
            fc = _rgba(_shade(faces, np.array([MESH_GREY] * 3)), 0.35)
            scene.polys.append((faces, fc, np.zeros((0, 4))))
        else:
            fc = _rgba(_shade(faces, np.array(MESH_RGB)), MESH_ALPHA)
            scene.polys.append((faces, fc, fc))  # edges in the face colour: no seams
            scene.merge = True
    for i, (pv, pf) in enumerate(parts or ()):
        pv, pf = np.asarray(pv, np.float64), np.asarray(pf, np.int64)
        scene.extent.append(pv)
        rgba = part_rgba[i] if part_rgba is not None else part_colors(len(parts))[i]
        pv, pf = decimate(pv, pf, MAX_MESH_FACES_PNG)
        faces = _as_quads(pv[pf])
        scene.polys.append((faces, _rgba(_shade(faces, np.asarray(rgba)), 0.85), np.zeros((0, 4))))
    if points is not None and len(points):
        pts = np.asarray(points, np.float64).reshape(-1, 3)
        scene.extent.append(pts)
        scene.points = pts[_stride(len(pts), MAX_POINTS_PNG)]
        scene.point_rgba = height_colors(scene.points)


def _grasp_subset(
    poses: np.ndarray,
    colors: np.ndarray | None,
    max_grasps: int,
    best: int | None,
    tags: Sequence[str] | None,
) -> tuple[np.ndarray, np.ndarray, int | None, list[str] | None]:
    """Poses, RGBA, best index and tags of the grasps drawn: an evenly spaced subset of at most
    `max_grasps`, always with the best one."""
    poses = np.asarray(poses, np.float64).reshape(-1, 4, 4)
    cols = _grasp_colors(colors, len(poses))
    keep = _stride(len(poses), max_grasps)
    if best is not None and best not in keep:
        keep = np.append(keep, best)
    sub_best = None if best is None else int(np.flatnonzero(keep == best)[0])
    sub_tags = None if tags is None else [tags[i] for i in keep]
    return poses[keep], cols[keep], sub_best, sub_tags


def _grasp_layers(
    scene: _Scene,
    poses: np.ndarray,
    cols: np.ndarray,
    best: int | None,
    tags: Sequence[str] | None,
    gripper: GripperDescription | None,
) -> None:
    """Gripper markers, shaded in their colours with darker edges, in the same collection as the
    object mesh (so that the object hides what is behind it); the best grasp also on top."""
    gripper = _need_gripper(gripper)
    thick = [BEST_THICKNESS if i == best else 1.0 for i in range(len(poses))]
    quads = [gripper_quads(gripper, p[None], t)[0] for p, t in zip(poses, thick)]
    owner = np.concatenate([np.full(len(q), i) for i, q in enumerate(quads)])
    faces = np.concatenate(quads)
    scene.extent.append(faces.reshape(-1, 3))
    fc = _rgba(_shade(faces, cols[owner]), 1.0)
    ec = _rgba(cols[owner][:, :3] * 0.55, 1.0)
    if scene.merge:
        mesh_layer = scene.polys[0]
        scene.polys[0] = tuple(np.concatenate([a, b]) for a, b in zip(mesh_layer, (faces, fc, ec)))
    else:
        scene.polys.append((faces, fc, ec))
    if best is not None:
        scene.overlay = gripper_lines(gripper, poses[best][None])[0]
    for i, text in enumerate(tags or ()):
        scene.tags.append((poses[i, :3, 3], text))


def _draw_view(ax: Any, scene: _Scene, center: np.ndarray, half: float, azim: float) -> None:
    from mpl_toolkits.mplot3d.art3d import Line3DCollection, Poly3DCollection

    if scene.points is not None:  # under the grasp markers
        p = scene.points
        ax.scatter(
            p[:, 0], p[:, 1], p[:, 2], s=3.0, c=scene.point_rgba, depthshade=False, linewidths=0
        )
    for faces, fc, ec in scene.polys:
        edge = ec if len(ec) else "none"
        ax.add_collection3d(Poly3DCollection(faces, facecolors=fc, edgecolors=edge, linewidths=0.4))
    if scene.overlay is not None:
        outline = Line3DCollection(scene.overlay, colors=[(0.45, 0.0, 0.0, 1.0)], linewidths=2.2)
        ax.add_collection3d(outline)
    for xyz, text in scene.tags:
        ax.text(*xyz, text, fontsize=7, color=(0.1, 0.1, 0.1), ha="center", va="center", zorder=5)
    for set_lim, c in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), center):
        set_lim(c - half, c + half)
    ax.set_box_aspect((1, 1, 1), zoom=0.92)
    ax.locator_params(nbins=5)
    ax.view_init(elev=25, azim=azim)
    for axis, name in zip((ax.xaxis, ax.yaxis, ax.zaxis), "xyz"):
        axis.set_pane_color((1.0, 1.0, 1.0, 0.0))
        axis.set_tick_params(labelsize=7)
        axis.set_label_text(f"{name} (m)", fontsize=8)


def _legend_and_colorbar(
    fig: Any,
    legend: Sequence[tuple[str, Rgba]] | None,
    legend_title: str | None,
    colorbar_label: str | None,
) -> None:
    from matplotlib.patches import Patch

    if legend:
        handles = [Patch(facecolor=c, edgecolor=tuple(np.asarray(c[:3]) * 0.55)) for _, c in legend]
        fig.legend(
            handles,
            [name for name, _ in legend],
            loc="lower center",
            ncol=min(len(legend), 5),
            fontsize=8,
            frameon=False,
            title=legend_title,
            title_fontsize=8,
        )
    if colorbar_label:
        from matplotlib.cm import ScalarMappable
        from matplotlib.colors import Normalize

        cax = fig.add_axes((0.9, 0.3, 0.015, 0.5))
        fig.colorbar(ScalarMappable(Normalize(0, 1), "viridis"), cax=cax, label=colorbar_label)


def _legend_rows(legend: Sequence[Any] | None, legend_title: str | None) -> int:
    return (-(-len(legend) // 5) + (legend_title is not None)) if legend else 0


def render_png(
    path: str | Path,
    *,
    points: np.ndarray | None = None,
    mesh: Any = None,
    poses: np.ndarray | None = None,
    colors: np.ndarray | None = None,
    gripper: GripperDescription | None = None,
    title: str = "",
    views: int = 2,
    max_grasps: int = 100,
    legend: Sequence[tuple[str, Rgba]] | None = None,
    legend_title: str | None = None,
    colorbar_label: str | None = None,
    parts: Sequence[tuple[np.ndarray, np.ndarray]] | None = None,
    part_rgba: np.ndarray | None = None,
    best: int | None = None,
    tags: Sequence[str] | None = None,
) -> Path:
    """Write a PNG of (5*views) x 5 in at 100 dpi: `views` 3-D views side by side.

    `mesh` (trimesh or (V,F)) is a shaded surface (translucent grey under `parts`, the convex
    parts, one colour each), `points` a scatter coloured by height, `poses` gripper markers in
    `colors` ((G,4) RGBA; default dark blue); above `max_grasps` an evenly spaced subset is drawn.
    `best`: index of the grasp drawn thicker with its wireframe on top; `tags`: a short text per
    grasp next to its base; `legend`: (label, rgba) entries under an optional `legend_title`;
    `colorbar_label`: add a viridis 0..1 colorbar."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    scene = _Scene()
    _object_layers(scene, mesh, points, parts, part_rgba)
    if poses is not None and len(poses):
        _grasp_layers(scene, *_grasp_subset(poses, colors, max_grasps, best, tags), gripper)
    center, half = scene.bounds()

    # An explicit Agg canvas on a bare Figure: no pyplot state, the caller's backend untouched.
    views = max(1, int(views))
    fig = Figure(figsize=(PANEL_INCHES * views, PANEL_INCHES), dpi=DPI)
    FigureCanvasAgg(fig)
    right = 0.88 if colorbar_label else 0.98
    bottom = 0.04 + 0.045 * _legend_rows(legend, legend_title)
    width = (right - 0.02) / views
    for k in range(views):
        rect = (0.02 + k * width, bottom, width, 0.92 - bottom)
        ax = fig.add_axes(rect, projection="3d", computed_zorder=False)  # draw in insertion order
        _draw_view(ax, scene, center, half, azim=-60 + 90 * k)
    if title:
        fig.suptitle(title, fontsize=11)
    _legend_and_colorbar(fig, legend, legend_title, colorbar_label)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=DPI, metadata={"Software": None})
    return Path(path)


# --------------------------------------------------------------------------- HTML


def _line_xyz(lines: np.ndarray) -> tuple[list, list, list, list[int]]:
    """Segments (G,S,2,3) -> x, y, z lists with None separators; per-vertex grasp index."""
    g, s = lines.shape[:2]
    pts = np.round(lines, HTML_DECIMALS).tolist()
    xs: list = []
    ys: list = []
    zs: list = []
    owner: list[int] = []
    for gi in range(g):
        for si in range(s):
            for p in pts[gi][si]:
                xs.append(p[0])
                ys.append(p[1])
                zs.append(p[2])
                owner.append(gi)
            xs.append(None)
            ys.append(None)
            zs.append(None)
            owner.append(gi)
    return xs, ys, zs, owner


def _mesh3d(v: np.ndarray, f: np.ndarray, **kw: Any) -> Any:
    import plotly.graph_objects as go

    v = np.round(np.asarray(v, np.float64), HTML_DECIMALS)
    f = np.asarray(f, np.int64)
    return go.Mesh3d(
        x=v[:, 0].tolist(),
        y=v[:, 1].tolist(),
        z=v[:, 2].tolist(),
        i=f[:, 0].tolist(),
        j=f[:, 1].tolist(),
        k=f[:, 2].tolist(),
        flatshading=True,
        showlegend=True,
        **kw,
    )


def _html_object(mesh: Any, points: Any, parts: Any, part_rgba: Any) -> list[Any]:
    """Traces of the object: its mesh (shaded, translucent under parts), parts, points by height."""
    import plotly.graph_objects as go

    data: list[Any] = []
    if mesh is not None:
        v, f = decimate(*_mesh_arrays(mesh), MAX_MESH_FACES_HTML)
        rgb = np.array([MESH_GREY] * 3) if parts else np.array(MESH_RGB)
        opacity = 0.35 if parts else 1.0
        data.append(_mesh3d(v, f, color=_hex(rgb), opacity=opacity, name="mesh", hoverinfo="skip"))
    for pi, (pv, pf) in enumerate(parts or ()):
        rgba = part_rgba[pi] if part_rgba is not None else part_colors(len(parts))[pi]
        data.append(
            _mesh3d(
                pv,
                pf,
                color=_hex(rgba),
                opacity=0.85,
                name=f"part {pi}",
                hovertext=f"part {pi}",
                hoverinfo="text",
            )
        )
    if points is not None and len(points):
        p = np.asarray(points, np.float64).reshape(-1, 3)
        p = np.round(p[_stride(len(p), MAX_POINTS_HTML)], HTML_DECIMALS)
        data.append(
            go.Scatter3d(
                x=p[:, 0].tolist(),
                y=p[:, 1].tolist(),
                z=p[:, 2].tolist(),
                mode="markers",
                name="points",
                marker={"size": 2, "color": [_hex(c) for c in height_colors(p)]},
                hoverinfo="skip",
            )
        )
    return data


def _html_markers(quads: np.ndarray, hex_cols: list[str], labels: list[str], name: str) -> Any:
    """One Mesh3d of gripper markers (G,Q,4,3), two triangles per face, coloured per grasp."""
    g, q = quads.shape[:2]
    base = 4 * np.arange(g * q)
    tri = np.concatenate(
        [np.stack([base, base + 1, base + 2], 1), np.stack([base, base + 2, base + 3], 1)]
    )
    face_owner = np.tile(np.repeat(np.arange(g), q), 2)
    vert_owner = np.repeat(np.arange(g), q * 4)
    return _mesh3d(
        quads.reshape(-1, 3),
        tri,
        name=name,
        color=hex_cols[-1],
        facecolor=[hex_cols[o] for o in face_owner],
        hovertext=[labels[o] for o in vert_owner],
        hoverinfo="text",
        lighting={"ambient": 0.6, "diffuse": 0.6, "specular": 0.1},
    )


def _html_wireframe(lines: np.ndarray, hex_cols: list[str], labels: list[str], name: str) -> Any:
    """One Scatter3d of wireframes (G,S,2,3), hidden until its legend entry is clicked."""
    import plotly.graph_objects as go

    xs, ys, zs, owner = _line_xyz(lines)
    return go.Scatter3d(
        x=xs,
        y=ys,
        z=zs,
        mode="lines",
        name=name,
        visible="legendonly",
        connectgaps=False,
        line={"color": [hex_cols[o] for o in owner], "width": 3},
        hovertext=[labels[o] for o in owner],
        hoverinfo="text",
    )


def _html_grasps(
    poses: np.ndarray,
    cols: np.ndarray,
    labels: list[str],
    groups: list[str],
    gripper: GripperDescription,
    best: int | None,
    hidden: np.ndarray,
    keep: np.ndarray,
) -> list[Any]:
    """Markers for the shown grasps (one trace per group, first-seen order; the best one thicker, in
    its own trace last), then one hidden wireframe trace per group for the rest."""
    hexes = [_hex(c) for c in cols]

    def pick(idx: np.ndarray) -> tuple[list[str], list[str]]:
        return [hexes[i] for i in idx], [labels[i] for i in idx]

    order = list(dict.fromkeys(groups[i] for i in keep))  # first-seen order: deterministic
    shown_traces, hidden_traces = [], []
    for name in order:
        mine = np.array([i for i in keep if groups[i] == name], dtype=np.int64)
        on = mine[~hidden[mine] & (mine != (-1 if best is None else best))]
        off = mine[hidden[mine]]
        if len(on):
            quads = gripper_quads(gripper, poses[on])
            shown_traces.append(_html_markers(quads, *pick(on), name))
        if len(off):
            lines = gripper_lines(gripper, poses[off])
            hidden_name = f"{name}: +{len(off)} hidden"
            hidden_traces.append(_html_wireframe(lines, *pick(off), hidden_name))
    if best is not None:
        quads = gripper_quads(gripper, poses[best][None], BEST_THICKNESS)
        shown_traces.append(_html_markers(quads, *pick(np.array([best])), f"best: {labels[best]}"))
    return shown_traces + hidden_traces


def _write_html(path: str | Path, data: list[Any], title: str, bottom: int = 0) -> Path:
    import plotly.graph_objects as go
    import plotly.io as pio

    fig = go.Figure(data=data)
    fig.update_layout(
        title={"text": title},
        scene={
            "aspectmode": "data",
            "xaxis": {"title": {"text": "x (m)"}},
            "yaxis": {"title": {"text": "y (m)"}},
            "zaxis": {"title": {"text": "z (m)"}},
        },
        margin={"l": 0, "r": 0, "t": 40 if title else 10, "b": bottom},
        legend={"itemsizing": "constant"},
    )
    html = pio.to_html(fig, include_plotlyjs=True, full_html=True, div_id=HTML_DIV_ID)
    with atomic_path(path) as tmp:
        tmp.write_text(html, encoding="utf-8")
    return Path(path)


def render_html(
    path: str | Path,
    *,
    points: np.ndarray | None = None,
    mesh: Any = None,
    poses: np.ndarray | None = None,
    colors: np.ndarray | None = None,
    labels: Sequence[str] | None = None,
    gripper: GripperDescription | None = None,
    title: str = "",
    groups: Sequence[str] | None = None,
    max_grasps: int = 2000,
    colorbar_label: str | None = None,
    parts: Sequence[tuple[np.ndarray, np.ndarray]] | None = None,
    part_rgba: np.ndarray | None = None,
    best: int | None = None,
    hidden: np.ndarray | None = None,
) -> Path:
    """Write a self-contained interactive plotly view (plotly.js embedded, works offline).

    Points: Scatter3d markers coloured by height; mesh: a shaded Mesh3d; grasps: gripper markers
    (Mesh3d), one trace per `groups` value (legend entry; default one "grasps" trace), coloured
    per grasp by `colors`, hover text `labels[i]`; `best` drawn thicker in a trace of its own;
    grasps where `hidden` is True are wireframes in traces that start hidden (click the legend).
    Above `max_grasps` an evenly spaced subset is kept. Same input => same bytes (fixed div id)."""
    import plotly.graph_objects as go

    data = _html_object(mesh, points, parts, part_rgba)
    if poses is not None and len(poses):
        poses = np.asarray(poses, np.float64).reshape(-1, 4, 4)
        n = len(poses)
        labs = [f"grasp {i}" for i in range(n)] if labels is None else list(labels)
        grp = ["grasps"] * n if groups is None else list(groups)
        off = np.zeros(n, bool) if hidden is None else np.asarray(hidden, bool).reshape(n)
        keep = _stride(n, max_grasps)
        cols = _grasp_colors(colors, n)
        data += _html_grasps(poses, cols, labs, grp, _need_gripper(gripper), best, off, keep)
    if colorbar_label:  # an invisible marker that only carries the colour scale
        data.append(
            go.Scatter3d(
                x=[None],
                y=[None],
                z=[None],
                mode="markers",
                showlegend=False,
                hoverinfo="skip",
                marker={
                    "color": [0.0],
                    "cmin": 0.0,
                    "cmax": 1.0,
                    "colorscale": "Viridis",
                    "showscale": True,
                    "colorbar": {  # horizontal, under the scene: the legend keeps the right side
                        "title": {"text": colorbar_label, "side": "right"},
                        "orientation": "h",
                        "x": 0.5,
                        "xanchor": "center",
                        "y": 0.0,
                        "yanchor": "top",
                        "len": 0.5,
                        "thickness": 12,
                    },
                },
            )
        )
    return _write_html(path, data, title, bottom=60 if colorbar_label else 0)


# --------------------------------------------------------------------------- figures


def _stem_paths(out_stem: str | Path) -> tuple[Path, Path]:
    out_stem = Path(out_stem)
    return out_stem.parent / (out_stem.name + ".png"), out_stem.parent / (out_stem.name + ".html")


def _top_count(top: int | None, n: int) -> int:
    if top is None:
        return n
    if int(top) < 1:
        raise ValueError(f"top must be at least 1 (or None for all grasps), got {top}")
    return min(int(top), n)


def _score_legend(rank: np.ndarray, scores: np.ndarray, cols: np.ndarray) -> list[tuple[str, Rgba]]:
    """Legend of the drawn grasps, best first: "#rank score" each, or past `MAX_LEGEND_GRASPS`
    only the best one and a line for the others (their colours are on the colorbar)."""
    order = np.argsort(rank, kind="stable")
    entries = [(f"#{rank[i]}  {scores[i]:.3f}", tuple(cols[i])) for i in order]
    if entries:
        entries[0] = (entries[0][0] + " (best)", entries[0][1])
    if len(entries) > MAX_LEGEND_GRASPS:
        mid = tuple(cols[order[len(order) // 2]])
        entries = [entries[0], (f"{len(entries) - 1} others (colour: score)", mid)]
    return entries


def grasps_figure(
    out_stem: str | Path,
    *,
    points: np.ndarray | None = None,
    mesh: Any = None,
    poses: np.ndarray,
    scores: np.ndarray,
    gripper: GripperDescription,
    title: str = "",
    top: int | None = DEFAULT_TOP,
) -> tuple[Path, Path]:
    """Inference results: `out_stem`.png and .html showing the best `top` grasps by score (None:
    all) as gripper markers coloured by score, the best one red and thicker, each numbered by
    rank ("#rank score" in the legend). The HTML keeps the other grasps as a hidden trace.
    Sorted by score so that better grasps are drawn later (on top)."""
    poses = np.asarray(poses, np.float64).reshape(-1, 4, 4)
    scores = np.asarray(scores, np.float64).reshape(-1)
    if len(scores) != len(poses):
        raise ValueError(f"{len(poses)} poses but {len(scores)} scores")
    order = np.argsort(np.nan_to_num(scores, nan=-np.inf), kind="stable")
    poses, scores = poses[order], scores[order]
    n = len(scores)
    k = _top_count(top, n)
    shown = np.arange(n) >= n - k
    best = n - 1 if n else None
    cols = score_colors(scores)
    if best is not None:
        cols[best] = BEST_RGBA
    rank = n - np.arange(n)  # 1 = best
    labels = [f"#{r} score {s:.3f}" for r, s in zip(rank, scores)]
    tags = [str(r) for r in rank[shown]] if k <= MAX_LEGEND_GRASPS else None
    png, html = _stem_paths(out_stem)
    render_png(
        png,
        points=points,
        mesh=mesh,
        poses=poses[shown],
        colors=cols[shown],
        gripper=gripper,
        title=title,
        max_grasps=max(k, 1),
        best=k - 1 if k else None,
        tags=tags,
        legend=_score_legend(rank[shown], scores[shown], cols[shown]),
        legend_title=f"best {k} of {n} grasps by score" if k else None,
        colorbar_label="score",
    )
    groups = [f"best {k} by score" if s else "other grasps" for s in shown]
    render_html(
        html,
        points=points,
        mesh=mesh,
        poses=poses,
        colors=cols,
        labels=labels,
        gripper=gripper,
        title=title,
        colorbar_label="score",
        groups=groups,
        best=best,
        hidden=~shown,
        max_grasps=max(n, 1),
    )
    return png, html


def _read_labelled(shard_path: str | Path) -> tuple[np.ndarray, np.ndarray, np.ndarray, str]:
    """Poses, outcome codes, scores (NaN where none) and the object id of a labelled shard."""
    from opengraspgen.shards import poses_of, read_shard

    table, _ = read_shard(shard_path)
    poses = poses_of(table)
    outcome = table.column("outcome").to_numpy().astype(np.int64)
    score = table.column("score").to_numpy(zero_copy_only=False)
    score = np.asarray([np.nan if s is None else s for s in score], np.float64)
    ids = table.column("object_id").to_pylist()
    return poses, outcome, score, ids[0] if ids else Path(shard_path).stem


def shard_figure(
    out_stem: str | Path,
    shard_path: str | Path,
    mesh: Any,
    gripper: GripperDescription,
    *,
    title: str | None = None,
    top: int | None = DEFAULT_SHARD_TOP,
) -> tuple[Path, Path]:
    """A labelled shard: up to `top` held (green) and `top` failed (reds/oranges) grasps picked by
    `select_labelled` (None: all, not simulated grey included). The legend counts every outcome;
    hover shows outcome name and score; the HTML keeps the rest as hidden traces. Held grasps are
    drawn last."""
    poses, outcome, score, object_id = _read_labelled(shard_path)
    # failures first, then not simulated, held last; stable within each outcome
    rank = np.where(outcome == 0, 2, np.where(outcome < 0, 1, 0))
    order = np.lexsort((np.arange(len(outcome)), rank))
    poses, outcome, score = poses[order], outcome[order], score[order]
    if top is not None:
        _top_count(top, len(outcome))
    shown = select_labelled(outcome, top)

    codes, counts = np.unique(outcome, return_counts=True)
    count = dict(zip(codes.tolist(), counts.tolist()))
    names = {c: f"{outcome_name(c)} ({count[c]})" for c in count}
    held_first = sorted(count, key=lambda c: (c != 0, c))
    legend = [(names[c], OUTCOME_RGBA.get(c, OUTCOME_RGBA[-1])) for c in held_first]
    labels = [
        outcome_name(o) + ("" if not np.isfinite(s) else f" score {s:.3f}")
        for o, s in zip(outcome.tolist(), score.tolist())
    ]
    cols = outcome_colors(outcome)
    n_held, n_failed = count.get(0, 0), int((outcome > 0).sum())
    drawn = (
        f"drawn: {int(shown[outcome == 0].sum())} of {n_held} held, "
        f"{int(shown[outcome > 0].sum())} of {n_failed} failed"
    )
    if title is None:
        title = f"{object_id}: {n_held}/{len(outcome)} held"
    png, html = _stem_paths(out_stem)
    render_png(
        png,
        mesh=mesh,
        poses=poses[shown],
        colors=cols[shown],
        gripper=gripper,
        title=title,
        max_grasps=max(int(shown.sum()), 1),
        legend=legend,
        legend_title=drawn if not shown.all() else f"all {len(outcome)} grasps drawn",
    )
    render_html(
        html,
        mesh=mesh,
        poses=poses,
        colors=cols,
        labels=labels,
        gripper=gripper,
        title=title,
        groups=[names[o] for o in outcome.tolist()],
        hidden=~shown,
        max_grasps=max(len(outcome), 1),
    )
    return png, html


def decomposition_figure(
    out_stem: str | Path,
    parts: Sequence[tuple[np.ndarray, np.ndarray]],
    mesh: Any = None,
    *,
    title: str = "",
) -> tuple[Path, Path]:
    """Convex parts, one colour each (`part_colors`), over the optional translucent mesh."""
    rgba = part_colors(len(parts))
    title = title or f"{len(parts)} convex parts"
    png, html = _stem_paths(out_stem)
    render_png(png, mesh=mesh, title=title, parts=parts, part_rgba=rgba)
    render_html(html, mesh=mesh, title=title, parts=parts, part_rgba=rgba)
    return png, html
