"""Pictures of grasps: static PNGs (matplotlib) and self-contained interactive HTML (plotly).

Everything is drawn in the object mesh frame, in metres. A grasp is the 4x4 pose of the gripper
BASE frame; it is drawn as the usual GraspNet-style wireframe derived from the gripper
description (`gripper_lines`): a stem from the base origin up to the finger base, a crossbar
between the open fingers at the finger base, and one segment per finger from the crossbar up to
the fingertip along the inner finger face.

Outputs are deterministic: fixed figure sizes and DPI, no timestamps in the files, inputs
subsampled by fixed strides (never at random), plotly's div id fixed and plotly.js embedded
(the HTML works offline). PNGs are drawn on a bare matplotlib Figure with an explicit Agg
canvas (no pyplot, so the caller's backend is untouched) without the "Software" PNG tag. Files
are written atomically (`opengraspgen.io.atomic_path`). Repeated runs give identical bytes.

Figures:

- `grasps_figure`: inference results coloured by score (viridis), best grasp drawn last/on top.
- `shard_figure`: a labelled shard, held green / failed reds and oranges / not simulated grey,
  with a legend of counts per outcome and the outcome name + score on hover.
- `decomposition_figure`: the convex parts of an object, one colour per part.

CLI: `python -m opengraspgen.render shard SHARD --objects data/objects --out OUT_STEM` and
`python -m opengraspgen.render decomposition OBJECT_ID --objects ... --parts ... --out ...`.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Annotated, Any, NoReturn

import numpy as np
import trimesh
import typer

from opengraspgen.grippers import GripperDescription, GripperParams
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
MESH_GREY = 0.78  # light translucent surface
POINT_RGBA = (0.30, 0.30, 0.30, 0.6)
DEFAULT_GRASP_RGBA = (0.10, 0.20, 0.70, 1.0)  # grasps drawn without `colors`

Rgba = tuple[float, float, float, float]


# --------------------------------------------------------------------------- geometry, colours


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
        stem = np.array([[[0, 0, 0], [0, 0, d - h]], [[-r, 0, d], [0, 0, d - h]], [[r, 0, d], [0, 0, d - h]]])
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


def gripper_lines(gripper: GripperDescription, poses: np.ndarray) -> np.ndarray:
    """(G, S, 2, 3) wireframe segments of each grasp (base-frame poses (G,4,4)), object frame."""
    poses = np.asarray(poses, dtype=np.float64).reshape(-1, 4, 4)
    seg = gripper_segments(gripper)
    rot, trans = poses[:, :3, :3], poses[:, :3, 3]
    return np.einsum("gij,skj->gski", rot, seg) + trans[:, None, None, :]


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


def _stride(n: int, limit: int) -> np.ndarray:
    """Deterministic evenly spaced subset of range(n) of at most `limit` items, keeping the last."""
    if n <= limit:
        return np.arange(n)
    return np.unique(np.linspace(0, n - 1, limit).round().astype(np.int64))


def decimate(v: np.ndarray, f: np.ndarray, max_faces: int) -> tuple[np.ndarray, np.ndarray]:
    """At most `max_faces` triangles by vertex clustering (deterministic, numpy only).

    Vertices are snapped to a cubic grid, each occupied cell becomes one vertex (the mean of its
    vertices) and collapsed or duplicate triangles are dropped; the grid is coarsened until the
    mesh fits. Good enough for a translucent preview surface; meshes that fit are returned as is."""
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


def _shade(tris: np.ndarray, rgb: np.ndarray) -> np.ndarray:
    """Lambert-like shading of triangles (T,3,3) with a fixed light: (T,3) colours."""
    n = np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
    light = np.array([0.4, -0.5, 0.77])
    k = 0.6 + 0.4 * np.abs(n @ (light / np.linalg.norm(light)))
    return np.clip(np.asarray(rgb)[None, :3] * k[:, None], 0, 1)


def _need_gripper(gripper: GripperDescription | None) -> None:
    if gripper is None:
        raise ValueError("drawing grasps needs the gripper description (gripper=...)")


def _grasp_colors(colors: np.ndarray | None, n: int) -> np.ndarray:
    if colors is None:
        return np.tile(DEFAULT_GRASP_RGBA, (n, 1))
    colors = np.asarray(colors, np.float64)
    if colors.shape != (n, 4) and colors.shape != (n, 3):
        raise ValueError(f"colors must be (G,4) RGBA for {n} grasps, got {colors.shape}")
    return colors


def _hex(rgba: np.ndarray) -> str:
    r, g, b = (round(float(c) * 255) for c in rgba[:3])
    return f"#{r:02x}{g:02x}{b:02x}"


# --------------------------------------------------------------------------- PNG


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
    colorbar_label: str | None = None,
    parts: Sequence[tuple[np.ndarray, np.ndarray]] | None = None,
    part_rgba: np.ndarray | None = None,
) -> Path:
    """Write a PNG of (5*views) x 5 in at 100 dpi: `views` 3-D views side by side.

    `mesh` (trimesh or (V,F)) is a light translucent surface, `points` a grey scatter, `poses`
    wireframes in `colors` ((G,4) RGBA; default dark blue), drawn in order (last on top); above
    `max_grasps` an evenly spaced subset is drawn. `legend`: (label, rgba) entries;
    `colorbar_label`: add a viridis 0..1 colorbar. `parts`: convex parts, one colour each."""
    # An explicit Agg canvas on a bare Figure: no pyplot state, the caller's backend untouched.
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D
    from mpl_toolkits.mplot3d.art3d import Line3DCollection, Poly3DCollection

    path = Path(path)
    views = max(1, int(views))
    extent: list[np.ndarray] = []

    polys: list[tuple[np.ndarray, np.ndarray, float]] = []  # (tris, facecolours, alpha)
    if mesh is not None:
        v, f = _mesh_arrays(mesh)
        extent.append(v)
        v, f = decimate(v, f, MAX_MESH_FACES_PNG)
        tris = v[f]
        polys.append((tris, _shade(tris, np.array([MESH_GREY] * 3)), 0.35 if parts else 0.45))
    for i, (pv, pf) in enumerate(parts or ()):
        pv, pf = np.asarray(pv, np.float64), np.asarray(pf, np.int64)
        extent.append(pv)
        rgba = part_rgba[i] if part_rgba is not None else part_colors(len(parts))[i]
        pv, pf = decimate(pv, pf, MAX_MESH_FACES_PNG)
        tris = pv[pf]
        polys.append((tris, _shade(tris, np.asarray(rgba)), 0.85))
    pts = None
    if points is not None and len(points):
        pts = np.asarray(points, np.float64).reshape(-1, 3)
        extent.append(pts)
        pts = pts[_stride(len(pts), MAX_POINTS_PNG)]
    segs = seg_colors = None
    if poses is not None and len(poses):
        _need_gripper(gripper)
        poses = np.asarray(poses, np.float64).reshape(-1, 4, 4)
        cols = _grasp_colors(colors, len(poses))
        keep = _stride(len(poses), max_grasps)
        lines = gripper_lines(gripper, poses[keep])
        extent.append(lines.reshape(-1, 3))
        s = lines.shape[1]
        segs = lines.reshape(-1, 2, 3)
        seg_colors = np.repeat(cols[keep], s, axis=0)

    if extent:
        allp = np.concatenate(extent)
        lo, hi = allp.min(axis=0), allp.max(axis=0)
    else:
        lo, hi = -np.full(3, 0.05), np.full(3, 0.05)
    center, half = (lo + hi) / 2, max(float((hi - lo).max()) / 2, 1e-3) * 1.05

    right = 0.88 if colorbar_label else 0.98
    bottom = 0.14 if legend else 0.04
    fig = Figure(figsize=(PANEL_INCHES * views, PANEL_INCHES), dpi=DPI)
    FigureCanvasAgg(fig)
    width = (right - 0.02) / views
    for k in range(views):
        ax = fig.add_axes(
            (0.02 + k * width, bottom, width, 0.9 - bottom),
            projection="3d",
            computed_zorder=False,  # draw in insertion order: grasps over the mesh
        )
        for tris, fc, alpha in polys:
            pc = Poly3DCollection(tris, facecolors=fc, edgecolors="none", alpha=alpha)
            ax.add_collection3d(pc)
        if pts is not None:
            ax.scatter(pts[:, 0], pts[:, 1], pts[:, 2], s=1.0, c=[POINT_RGBA], depthshade=False)
        if segs is not None:
            ax.add_collection3d(Line3DCollection(segs, colors=seg_colors, linewidths=1.3))
        ax.set_xlim(center[0] - half, center[0] + half)
        ax.set_ylim(center[1] - half, center[1] + half)
        ax.set_zlim(center[2] - half, center[2] + half)
        ax.set_box_aspect((1, 1, 1), zoom=0.9)
        ax.locator_params(nbins=5)
        ax.view_init(elev=25, azim=-60 + 90 * k)
        for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
            axis.set_pane_color((1.0, 1.0, 1.0, 0.0))
            axis.set_tick_params(labelsize=7)
        ax.set_xlabel("x (m)", fontsize=8)
        ax.set_ylabel("y (m)", fontsize=8)
        ax.set_zlabel("z (m)", fontsize=8)
    if title:
        fig.suptitle(title, fontsize=11)
    if legend:
        handles = [Line2D([], [], color=c, lw=2.5) for _, c in legend]
        fig.legend(
            handles, [name for name, _ in legend], loc="lower center",
            ncol=min(len(legend), 4), fontsize=8, frameon=False,
        )
    if colorbar_label:
        from matplotlib.cm import ScalarMappable
        from matplotlib.colors import Normalize

        cax = fig.add_axes((0.9, 0.2, 0.015, 0.6))
        fig.colorbar(ScalarMappable(Normalize(0, 1), "viridis"), cax=cax, label=colorbar_label)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=DPI, metadata={"Software": None})
    return path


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
) -> Path:
    """Write a self-contained interactive plotly view (plotly.js embedded, works offline).

    Points: Scatter3d markers; mesh: a translucent Mesh3d; grasps: Scatter3d lines with None
    separators, one trace per `groups` value (legend entry; default one "grasps" trace), coloured
    per grasp by `colors`, hover text `labels[i]`. Same input => same bytes (fixed div id)."""
    import plotly.graph_objects as go
    import plotly.io as pio

    path = Path(path)
    data: list[Any] = []
    if mesh is not None:
        v, f = _mesh_arrays(mesh)
        v, f = decimate(v, f, MAX_MESH_FACES_HTML)
        v = np.round(v, HTML_DECIMALS)
        data.append(
            go.Mesh3d(
                x=v[:, 0].tolist(), y=v[:, 1].tolist(), z=v[:, 2].tolist(),
                i=f[:, 0].tolist(), j=f[:, 1].tolist(), k=f[:, 2].tolist(),
                color="lightgrey", opacity=0.35 if parts else 0.5, flatshading=True,
                name="mesh", hoverinfo="skip", showlegend=True,
            )
        )
    for pi, (pv, pf) in enumerate(parts or ()):
        pv = np.round(np.asarray(pv, np.float64), HTML_DECIMALS)
        pf = np.asarray(pf, np.int64)
        rgba = part_rgba[pi] if part_rgba is not None else part_colors(len(parts))[pi]
        data.append(
            go.Mesh3d(
                x=pv[:, 0].tolist(), y=pv[:, 1].tolist(), z=pv[:, 2].tolist(),
                i=pf[:, 0].tolist(), j=pf[:, 1].tolist(), k=pf[:, 2].tolist(),
                color=_hex(rgba), opacity=0.85, flatshading=True,
                name=f"part {pi}", hovertext=f"part {pi}", hoverinfo="text", showlegend=True,
            )
        )
    if points is not None and len(points):
        p = np.asarray(points, np.float64).reshape(-1, 3)
        p = np.round(p[_stride(len(p), MAX_POINTS_HTML)], HTML_DECIMALS)
        data.append(
            go.Scatter3d(
                x=p[:, 0].tolist(), y=p[:, 1].tolist(), z=p[:, 2].tolist(), mode="markers",
                marker={"size": 1.5, "color": "rgb(80,80,80)"}, name="points", hoverinfo="skip",
            )
        )
    if poses is not None and len(poses):
        _need_gripper(gripper)
        poses = np.asarray(poses, np.float64).reshape(-1, 4, 4)
        n = len(poses)
        cols = _grasp_colors(colors, n)
        labs = [f"grasp {i}" for i in range(n)] if labels is None else list(labels)
        grp = ["grasps"] * n if groups is None else list(groups)
        keep = _stride(n, max_grasps)
        order = list(dict.fromkeys(grp[i] for i in keep))  # first-seen order: deterministic
        for name in order:
            idx = np.array([i for i in keep if grp[i] == name], dtype=np.int64)
            xs, ys, zs, owner = _line_xyz(gripper_lines(gripper, poses[idx]))
            hex_cols = [_hex(cols[i]) for i in idx]
            data.append(
                go.Scatter3d(
                    x=xs, y=ys, z=zs, mode="lines", name=name,
                    line={"color": [hex_cols[o] for o in owner], "width": 4},
                    hovertext=[labs[idx[o]] for o in owner], hoverinfo="text",
                    connectgaps=False,
                )
            )
    if colorbar_label:  # an invisible marker that only carries the colour scale
        data.append(
            go.Scatter3d(
                x=[None], y=[None], z=[None], mode="markers", showlegend=False, hoverinfo="skip",
                marker={
                    "color": [0.0], "cmin": 0.0, "cmax": 1.0,
                    "colorscale": "Viridis", "showscale": True,
                    "colorbar": {"title": {"text": colorbar_label}},
                },
            )
        )
    fig = go.Figure(data=data)
    fig.update_layout(
        title={"text": title},
        scene={
            "aspectmode": "data",
            "xaxis": {"title": {"text": "x (m)"}},
            "yaxis": {"title": {"text": "y (m)"}},
            "zaxis": {"title": {"text": "z (m)"}},
        },
        margin={"l": 0, "r": 0, "t": 40 if title else 10, "b": 0},
        legend={"itemsizing": "constant"},
    )
    html = pio.to_html(fig, include_plotlyjs=True, full_html=True, div_id=HTML_DIV_ID)
    with atomic_path(path) as tmp:
        tmp.write_text(html, encoding="utf-8")
    return path


# --------------------------------------------------------------------------- figures


def _stem_paths(out_stem: str | Path) -> tuple[Path, Path]:
    out_stem = Path(out_stem)
    return out_stem.parent / (out_stem.name + ".png"), out_stem.parent / (out_stem.name + ".html")


def grasps_figure(
    out_stem: str | Path,
    *,
    points: np.ndarray | None = None,
    mesh: Any = None,
    poses: np.ndarray,
    scores: np.ndarray,
    gripper: GripperDescription,
    title: str = "",
    max_grasps: int = 100,
) -> tuple[Path, Path]:
    """Inference results coloured by score: `out_stem`.png (the best `max_grasps`) and .html
    (all grasps). Sorted by score so that the best grasp is drawn last (on top)."""
    poses = np.asarray(poses, np.float64).reshape(-1, 4, 4)
    scores = np.asarray(scores, np.float64).reshape(-1)
    if len(scores) != len(poses):
        raise ValueError(f"{len(poses)} poses but {len(scores)} scores")
    order = np.argsort(np.nan_to_num(scores, nan=-np.inf), kind="stable")
    poses, scores = poses[order], scores[order]
    cols = score_colors(scores)
    rank = len(scores) - np.arange(len(scores))  # 1 = best
    labels = [f"#{r} score {s:.3f}" for r, s in zip(rank, scores)]
    png, html = _stem_paths(out_stem)
    top = slice(max(0, len(poses) - max_grasps), None)
    render_png(
        png, points=points, mesh=mesh, poses=poses[top], colors=cols[top], gripper=gripper,
        title=title, max_grasps=max_grasps, colorbar_label="score",
    )
    render_html(
        html, points=points, mesh=mesh, poses=poses, colors=cols, labels=labels, gripper=gripper,
        title=title, colorbar_label="score",
    )
    return png, html


def shard_figure(
    out_stem: str | Path,
    shard_path: str | Path,
    mesh: Any,
    gripper: GripperDescription,
    *,
    title: str | None = None,
    max_grasps: int = 100,
) -> tuple[Path, Path]:
    """A labelled shard: held green, failures reds/oranges, not simulated grey; the legend
    counts every outcome, hover shows outcome name and score. Held grasps are drawn last."""
    from opengraspgen.shards import poses_of, read_shard

    table, _ = read_shard(shard_path)
    poses = poses_of(table)
    outcome = table.column("outcome").to_numpy().astype(np.int64)
    score = table.column("score").to_numpy(zero_copy_only=False)
    score = np.asarray([np.nan if s is None else s for s in score], np.float64)
    ids = table.column("object_id").to_pylist()
    object_id = ids[0] if ids else Path(shard_path).stem

    # failures first, then not simulated, held last; stable within each outcome
    rank = np.where(outcome == 0, 2, np.where(outcome < 0, 1, 0))
    order = np.lexsort((np.arange(len(outcome)), rank))
    poses, outcome, score = poses[order], outcome[order], score[order]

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
    n_held = count.get(0, 0)
    if title is None:
        title = f"{object_id}: {n_held}/{len(outcome)} held"
    png, html = _stem_paths(out_stem)
    render_png(
        png, mesh=mesh, poses=poses, colors=cols, gripper=gripper, title=title,
        max_grasps=max_grasps, legend=legend,
    )
    render_html(
        html, mesh=mesh, poses=poses, colors=cols, labels=labels, gripper=gripper, title=title,
        groups=[names[o] for o in outcome.tolist()],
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


# --------------------------------------------------------------------------- CLI

app = typer.Typer(add_completion=False, no_args_is_help=True, help=__doc__.split("\n")[0])

ObjectsOpt = Annotated[Path, typer.Option("--objects", help="objects stage output (manifest).")]
OutOpt = Annotated[Path, typer.Option("--out", help="output stem: writes OUT.png and OUT.html.")]


def _object_mesh(objects_dir: Path, object_id: str) -> trimesh.Trimesh:
    from opengraspgen.objects.build import load_object_mesh
    from opengraspgen.objects.manifest import read_manifest

    for record in read_manifest(objects_dir):
        if record.id == object_id:
            return load_object_mesh(objects_dir, record)
    raise ValueError(f"{objects_dir / 'manifest.json'}: no object with id {object_id!r}")


def _fail(message: str) -> NoReturn:
    typer.secho(f"error: {message}", fg=typer.colors.RED, err=True)
    raise typer.Exit(2)


@app.command("shard")
def shard_cmd(
    shard_path: Annotated[Path, typer.Argument(help="a grasp shard (.parquet)")],
    out: OutOpt,
    objects: ObjectsOpt = Path("data/objects"),
    gripper: Annotated[
        str | None, typer.Option("--gripper", help="gripper name or YAML (default: the shard's).")
    ] = None,
) -> None:
    """Held/failed grasps of one shard over its object mesh."""
    from opengraspgen.shards import read_shard

    if not shard_path.is_file():
        _fail(f"{shard_path}: shard not found")
    try:
        table, meta = read_shard(shard_path)
        ids = sorted(set(table.column("object_id").to_pylist()))
        if len(ids) != 1:
            raise ValueError(f"{shard_path}: expected one object id, found {ids[:5]}")
        mesh = _object_mesh(objects, ids[0])
        desc = GripperParams(gripper or meta.gripper).load()
        png, html = shard_figure(out, shard_path, mesh, desc)
    except (ValueError, FileNotFoundError) as e:
        _fail(str(e))
    typer.echo(f"wrote {png} and {html}")


@app.command("decomposition")
def decomposition_cmd(
    object_id: Annotated[str, typer.Argument(help="object id from the manifest")],
    out: OutOpt,
    objects: ObjectsOpt = Path("data/objects"),
    parts_dir: Annotated[
        Path, typer.Option("--parts", help="decompose stage output (holding parts/).")
    ] = Path("data/decompose"),
) -> None:
    """Convex parts of one object, one colour each, over its mesh."""
    from opengraspgen.decompose import load_parts

    try:
        parts = load_parts(parts_dir, object_id)
        mesh = _object_mesh(objects, object_id)
        png, html = decomposition_figure(out, parts, mesh, title=f"{object_id}: {len(parts)} parts")
    except (ValueError, FileNotFoundError) as e:
        _fail(str(e))
    typer.echo(f"wrote {png} and {html}")


if __name__ == "__main__":
    app()
