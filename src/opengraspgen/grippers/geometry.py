"""Open-gripper geometry against an object mesh: clearance and closing-region occupancy.

The gripper's collision geometry is a set of axis-aligned boxes in its base frame (docs/design.md §6,
`GripperDescription.open_collision_boxes()`); a grasp pose maps that frame into the mesh frame
(§2). Two questions are asked of thousands of poses at once:

- `clearance`: the signed distance between the open gripper and the object solid (m): > 0 is the
  gap to the nearest box, < 0 a penetration depth.
- `closing_region_points`: how many surface samples lie between the open pads (0 = nothing to grip).

Method. The surface is replaced by a dense deterministic point set (a row grid on every
triangle, spacing `s`, so every surface point is within s/sqrt(2) of a sample) and the
distance is the minimum exact point-to-box signed distance over that set. To keep this cheap for
10^4-10^5 poses, the samples are grouped in a hierarchy of nested grid cells; each cell keeps a
representative sample and a radius bounding its members. A branch-and-bound walk per (pose, box)
drops every cell whose lower bound (distance of the representative minus the radius) cannot beat
the best sample found so far, so the answer equals the brute-force minimum over all samples.

Accuracy (vs the exact mesh): a gap is over-estimated by at most the covering radius
(s/sqrt(2) = 0.5 mm at the default s = 0.7 mm) and never under-estimated. A penetration is the
depth of a surface sample inside a box, measured to that box's nearest face; the walk only
resolves it to 10 % (`_DEPTH_REL`), so the reported depth d satisfies
true_depth >= d >= (true_depth - s/sqrt(2)) / 1.1. A box wholly inside the solid has no surface
sample in it; that case is caught by a ray containment test of the box centre, and reported as
-(gap + the box's smallest width), a lower bound on the depth needed to pull it out.
"""

from __future__ import annotations

import numpy as np
import trimesh

from opengraspgen.grippers.description import Box, GripperDescription

# 0.7 mm spacing -> 0.5 mm covering radius: the accuracy the clearance bins (2/5/10 mm) and the
# sampler's collision tolerance need, at ~300 k samples (~7 MB) for a mug-sized object.
DEFAULT_SPACING = 0.0007
# Nested cell sizes of the hierarchy, coarse to fine (each divides the previous one). Chosen by
# timing on the ACRONYM and YCB mugs: coarse cells prune the far side of the object per pose at
# little cost, 2 mm leaves hold ~10 samples each.
_CELL_SIZES = (0.032, 0.016, 0.008, 0.004, 0.002)
# Penetration depths are resolved to this relative accuracy only (reported depth >= true depth
# / (1 + _DEPTH_REL)): a candidate 5 mm deep is a collision whether it is 5.0 or 5.4 mm, and
# chasing the deepest sample costs 10x the time of a gap (every cell inside a box is a candidate).
_DEPTH_REL = 0.1
# Samples a mesh may need before we refuse (~100 MB of points): far above any graspable object
# (~0.3 M for a mug), reached by a mesh in millimetres read as metres.
_MAX_SAMPLES = 4_000_000
# Poses per chunk of the walk: bounds the temporary arrays to a few hundred MB at worst.
_CHUNK = 256


def surface_grid(mesh: trimesh.Trimesh, spacing: float) -> np.ndarray:
    """Deterministic surface samples (N, 3): on every triangle, rows parallel to its longest edge
    at most `spacing`/2 apart, samples along each row at most `spacing` apart, row ends on the
    edges.

    Unlike random samples this bounds the distance from every surface point to its nearest
    sample: at most spacing/sqrt(2). Slivers cost samples along their length only."""
    if spacing <= 0:
        raise ValueError(f"surface sample spacing must be > 0, got {spacing}")
    tri = np.asarray(mesh.triangles, dtype=np.float64)  # (F, 3, 3)
    edge = np.linalg.norm(tri[:, [1, 2, 0]] - tri, axis=-1)  # edge i runs from vertex i to i+1
    k = np.argmax(edge, axis=1)
    f = np.arange(len(tri))
    a, b, c = tri[f, k], tri[f, (k + 1) % 3], tri[f, (k + 2) % 3]  # longest edge a->b, apex c
    base = edge[f, k]
    height = np.divide(2 * mesh.area_faces, base, out=np.zeros_like(base), where=base > 0)
    # rows at most spacing/2 apart: a point is then within spacing/2 vertically and spacing/2
    # along the row of a sample on the row below it (rows only widen towards the longest edge)
    n_rows = np.maximum(np.ceil(2 * height / spacing), 1).astype(np.int64) + 1  # rows t=0..1
    # rows: (R,) with t in [0, 1] from the longest edge (t=0) to the apex (t=1)
    row_face = np.repeat(f, n_rows)
    row_t = _ranks(n_rows) / (n_rows[row_face] - 1)
    row_len = base[row_face] * (1 - row_t)
    n_pts = np.ceil(row_len / spacing).astype(np.int64) + 1
    pt_row = np.repeat(np.arange(len(row_face)), n_pts)
    u = _ranks(n_pts) / np.maximum(n_pts[pt_row] - 1, 1)
    fr, t = row_face[pt_row], row_t[pt_row][:, None]
    start = a[fr] + t * (c[fr] - a[fr])
    end = b[fr] + t * (c[fr] - b[fr])
    return start + u[:, None] * (end - start)


def _ranks(counts: np.ndarray) -> np.ndarray:
    """0..c-1 for each count c, concatenated: the position of each item inside its group."""
    total = int(counts.sum())
    first = np.repeat(np.cumsum(counts) - counts, counts)
    return (np.arange(total) - first).astype(np.float64) if total else np.zeros(0)


def _expand(start: np.ndarray, count: np.ndarray) -> np.ndarray:
    """Concatenated ranges start[i] .. start[i]+count[i]-1."""
    return np.repeat(start, count) + _ranks(count).astype(np.int64)


class MeshGeometry:
    """A mesh's surface samples and their cell hierarchy, built once and queried per pose batch.

    `points` are sorted so that every cell at every level is a contiguous run; level l has
    `rep[l]` (index of its representative sample; `rep_points[l]` its position),
    `radius[l]` (max distance from the
    representative to any member), `first[l]`/`count[l]` (its children in level l+1, or its
    samples for the last level) and `size[l]` (samples in the cell)."""

    def __init__(self, mesh: trimesh.Trimesh, spacing: float = DEFAULT_SPACING):
        if len(mesh.faces) == 0:
            raise ValueError("mesh has no faces: nothing to measure clearance against")
        self.mesh = mesh
        self.spacing = float(spacing)
        self.covering_radius = self.spacing / np.sqrt(2)
        need = 2 * mesh.area / self.spacing**2  # two samples per spacing^2 (rows spacing/2 apart)
        if need > _MAX_SAMPLES:
            raise ValueError(
                f"mesh surface of {mesh.area:.3g} m^2 needs ~{need:.3g} samples at spacing "
                f"{self.spacing} m (limit {_MAX_SAMPLES}): check the mesh is in metres, or use a "
                "coarser spacing"
            )
        pts = surface_grid(mesh, self.spacing)
        origin = pts.min(axis=0)
        ids = [_cell_ids(pts, origin, h) for h in _CELL_SIZES]
        order = np.lexsort(ids[::-1])  # primary key: coarsest cell
        self.points = pts[order]
        ids = [i[order] for i in ids]
        starts = [np.flatnonzero(np.r_[True, i[1:] != i[:-1]]) for i in ids]
        self.rep, self.radius, self.size, self.first, self.count = [], [], [], [], []
        self.rep_points = []
        for lvl, st in enumerate(starts):
            rep, radius, size = self._cells(st)
            nxt = starts[lvl + 1] if lvl + 1 < len(starts) else np.arange(len(self.points))
            first = np.searchsorted(nxt, st)
            count = np.diff(np.r_[first, len(nxt)])
            self.rep.append(rep)
            self.rep_points.append(self.points[rep])
            self.radius.append(radius)
            self.size.append(size)
            self.first.append(first)
            self.count.append(count)

    def _cells(self, starts: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Representative (the sample nearest the cell centroid), radius and size per cell."""
        n = len(self.points)
        size = np.diff(np.r_[starts, n])
        cell = np.repeat(np.arange(len(starts)), size)
        centroid = np.add.reduceat(self.points, starts, axis=0) / size[:, None]
        d = np.linalg.norm(self.points - centroid[cell], axis=1)
        # first sample of each cell at its cell's minimum distance (points are sorted by cell)
        at_min = np.flatnonzero(d == np.minimum.reduceat(d, starts)[cell])
        rep = at_min[np.r_[True, cell[at_min[1:]] != cell[at_min[:-1]]]]
        r = np.linalg.norm(self.points - self.points[rep][cell], axis=1)
        # a hair of slack so float rounding in the bound can never prune the true minimum
        radius = np.maximum.reduceat(r, starts) + 1e-9
        return rep, radius, size

    # ---- queries -------------------------------------------------------------------------

    def clearance(
        self, poses: np.ndarray, gripper: GripperDescription, cap: float = np.inf
    ) -> np.ndarray:
        """(N,) signed distance (m) of the open gripper at each pose (N, 4, 4) to the solid.

        Values at or above `cap` come back as `cap`: a finite cap lets the walk skip everything
        farther away, for callers that only need the near range (e.g. clearance bins)."""
        return self.boxes_clearance(poses, gripper.open_collision_boxes(), cap=cap)

    def collides(
        self, poses: np.ndarray, gripper: GripperDescription, tolerance: float
    ) -> np.ndarray:
        """(N,) bool: the open gripper comes closer than `tolerance` (m) to the solid.

        Much cheaper than `clearance`: only cells within `tolerance` of a box are refined, and a
        pose stops as soon as one sample closer than `tolerance` is found."""
        boxes = gripper.open_collision_boxes()
        return self.boxes_clearance(poses, boxes, floor=tolerance, cap=tolerance) < tolerance

    def boxes_clearance(
        self,
        poses: np.ndarray,
        boxes: tuple[Box, ...],
        floor: float = -np.inf,
        cap: float = np.inf,
    ) -> np.ndarray:
        """(N,) min over `boxes` (in the pose frame) of the signed distance to the solid.

        Exact (to the samples) inside [max(floor, 0), cap); >= cap is returned as cap; below
        floor the walk stops early and returns some value below floor; depths to 10 %."""
        poses = _check_poses(poses)
        out = np.empty(len(poses))
        for s in range(0, len(poses), _CHUNK):
            out[s : s + _CHUNK] = self._min_distance(poses[s : s + _CHUNK], boxes, floor, cap)
        return self._inside_correction(poses, boxes, out)

    def closing_region_points(self, poses: np.ndarray, gripper: GripperDescription) -> np.ndarray:
        """(N,) int: surface samples inside the closing region between the open pads."""
        poses = _check_poses(poses)
        region = (gripper.closing_region(),)
        out = np.empty(len(poses), dtype=np.int64)
        for s in range(0, len(poses), _CHUNK):
            out[s : s + _CHUNK] = self._count_inside(poses[s : s + _CHUNK], region)
        return out

    def closing_region_empty(self, poses: np.ndarray, gripper: GripperDescription) -> np.ndarray:
        """(N,) bool: nothing between the open pads (cheap: stops at the first sample found).

        A region wholly inside the solid is not empty (the containment test sees it)."""
        region = (gripper.closing_region(),)
        return self.boxes_clearance(poses, region, floor=0.0, cap=0.0) >= 0.0

    def _roots(self, n_pairs: int) -> tuple[np.ndarray, np.ndarray]:
        """Start of a hierarchy walk: every (pose-box pair, top-level cell) item, sorted by pair."""
        n0 = len(self.rep[0])
        return np.repeat(np.arange(n_pairs), n0), np.tile(np.arange(n0), n_pairs)

    def _children(
        self, lvl: int, pb: np.ndarray, node: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Replace each surviving cell of level `lvl` by its children (pairs stay sorted)."""
        cnt = self.count[lvl][node]
        return np.repeat(pb, cnt), _expand(self.first[lvl][node], cnt)

    def _min_distance(
        self, poses: np.ndarray, boxes: tuple[Box, ...], floor: float, cap: float
    ) -> np.ndarray:
        """Branch and bound over the hierarchy: the min sample-to-box distance per pose.

        Items are (pose-box pair, cell) and stay sorted by pair, so per-pose minima are segment
        reductions. A cell survives while its lower bound can still beat the pose's best."""
        n_pose, n_box = len(poses), len(boxes)
        frames = _box_frames(poses, boxes)  # (P*B, 3, 5)
        best = np.full(n_pose, float(cap))
        pb, node = self._roots(n_pose * n_box)
        for lvl in range(len(self.rep) + 1):
            leaf = lvl == len(self.rep)
            f = _box_sdf(frames[pb], self.points[node] if leaf else self.rep_points[lvl][node])
            pose = pb // n_box
            if len(f):
                seg = np.flatnonzero(np.r_[True, pose[1:] != pose[:-1]])
                best[pose[seg]] = np.minimum(best[pose[seg]], np.minimum.reduceat(f, seg))
            if leaf:
                break
            # a cell survives if it can beat the best (by the depth slack once the pose
            # penetrates); a pose already below `floor` is done
            beat = best - _DEPTH_REL * np.maximum(-best, 0.0)
            beat[best < floor] = -np.inf
            keep = f - self.radius[lvl][node] < beat[pose]
            pb, node = pb[keep], node[keep]
            pb, node = self._children(lvl, pb, node)
        return best

    def _count_inside(self, poses: np.ndarray, boxes: tuple[Box, ...]) -> np.ndarray:
        """Samples inside any of `boxes` (boxes assumed disjoint), per pose."""
        n_pose, n_box = len(poses), len(boxes)
        frames = _box_frames(poses, boxes)
        total = np.zeros(n_pose, dtype=np.int64)
        pb, node = self._roots(n_pose * n_box)
        for lvl in range(len(self.rep) + 1):
            leaf = lvl == len(self.rep)
            f = _box_sdf(frames[pb], self.points[node] if leaf else self.rep_points[lvl][node])
            if leaf:
                total += np.bincount(pb[f <= 0] // n_box, minlength=n_pose)
                break
            r = self.radius[lvl][node]
            whole = f + r <= 0  # the whole cell is inside the box
            inside = np.bincount(pb[whole] // n_box, self.size[lvl][node[whole]], n_pose)
            total += inside.astype(np.int64)
            split = (f - r <= 0) & ~whole
            pb, node = pb[split], node[split]
            pb, node = self._children(lvl, pb, node)
        return total

    def _inside_correction(
        self, poses: np.ndarray, boxes: tuple[Box, ...], d: np.ndarray
    ) -> np.ndarray:
        """A pose with no sample inside any box may still have a box wholly inside the solid."""
        clear = np.flatnonzero(d > 0)
        if len(clear) == 0:
            return d
        centres = np.stack([b.center for b in boxes])  # (B, 3)
        R, t = poses[clear, :3, :3], poses[clear, None, :3, 3]
        world = np.einsum("pij,bj->pbi", R, centres) + t  # (P, B, 3) box centres, mesh frame
        inside = self.mesh.contains(world.reshape(-1, 3)).reshape(len(clear), len(boxes))
        width = 2 * np.array([b.half_size.min() for b in boxes])  # (B,)
        depth = np.where(inside, d[clear, None] + width, -np.inf).max(axis=1)
        out = d.copy()
        hit = np.isfinite(depth)
        out[clear[hit]] = -depth[hit]
        return out


def _cell_ids(pts: np.ndarray, origin: np.ndarray, h: float) -> np.ndarray:
    """One int64 id per point for its grid cell of size h (cells nest across levels)."""
    k = np.floor((pts - origin) / h).astype(np.int64)
    dims = k.max(axis=0) + 1
    return (k[:, 0] * dims[1] + k[:, 1]) * dims[2] + k[:, 2]


def _check_poses(poses: np.ndarray) -> np.ndarray:
    poses = np.asarray(poses, dtype=np.float64)
    if poses.ndim != 3 or poses.shape[1:] != (4, 4):
        raise ValueError(f"poses must have shape (N, 4, 4), got {poses.shape}")
    return poses


def _box_frames(poses: np.ndarray, boxes: tuple[Box, ...]) -> np.ndarray:
    """Per (pose, box), flattened to P*B rows of (3, 5): [R^T | offset | half size], the affine
    map from the mesh frame to box-centred gripper coordinates and the box's half extents.

    A gripper point g sits at R g + t in the mesh frame, so g = R^T (x - t); subtracting the box
    centre gives coordinates in which the box is [-half, half]. One array, so one gather per
    item in the walk."""
    Rt = np.swapaxes(poses[:, :3, :3], 1, 2)  # (P, 3, 3)
    off = -np.einsum("pij,pj->pi", Rt, poses[:, :3, 3])  # (P, 3)
    centres = np.stack([b.center for b in boxes])  # (B, 3)
    F = np.empty((len(poses), len(boxes), 3, 5))
    F[..., :3] = Rt[:, None]
    F[..., 3] = off[:, None] - centres[None]
    F[..., 4] = np.stack([b.half_size for b in boxes])[None]
    return F.reshape(-1, 3, 5)


def _box_sdf(frames: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Exact signed distance (M,) of mesh-frame points x (M, 3) to the boxes `frames` (M, 3, 5)
    (see `_box_frames`): Euclidean distance outside, minus the distance to the nearest face
    inside."""
    # (3, M) layout: per-axis rows are contiguous, and reductions over 3 axes become two
    # elementwise ops (numpy's axis=1 reductions over length 3 are several times slower)
    d = np.einsum("mij,mj->im", frames[:, :, :3], x)
    d += frames[:, :, 3].T
    np.abs(d, out=d)
    d -= frames[:, :, 4].T
    out = np.maximum(d, 0.0)
    out *= out
    outside = np.sqrt(out[0] + out[1] + out[2])
    return outside + np.minimum(np.maximum(np.maximum(d[0], d[1]), d[2]), 0.0)


def open_gripper_clearance(
    mesh: trimesh.Trimesh,
    poses: np.ndarray,
    gripper: GripperDescription,
    spacing: float = DEFAULT_SPACING,
) -> np.ndarray:
    """(N,) signed distance (m) between the open gripper's boxes and the mesh solid at each grasp
    pose (N, 4, 4): > 0 clearance gap, < 0 penetration depth. Gaps are accurate to
    spacing/sqrt(2) (0.5 mm by default), depths to 10 % + spacing/sqrt(2). Builds the surface
    samples each call (~0.4 s for a 16 k-face mug): reuse a `MeshGeometry` for repeated
    queries on one mesh."""
    return MeshGeometry(mesh, spacing).clearance(poses, gripper)


def closing_region_points(
    mesh: trimesh.Trimesh,
    poses: np.ndarray,
    gripper: GripperDescription,
    spacing: float = DEFAULT_SPACING,
) -> np.ndarray:
    """(N,) int: surface samples (spacing `spacing`) inside the closing region between the open
    pads at each pose; 0 means there is nothing between the fingers."""
    return MeshGeometry(mesh, spacing).closing_region_points(poses, gripper)
