"""ACRONYM's antipodal grasp sampler (docs/design.md §7), checked against its published data.

For each draw: a surface point p (area-weighted) with outward normal n; a ray direction uniform
in solid angle within `cone_half_angle` of -n; one second contact q on that ray (see below);
pairs with 0 < |q - p| <= max_opening are kept. The closing axis x is (q - p)/|q - p| and the
contact midpoint sits at the gripper's `grasp_center` ((0, 0, 0.100) for the Franka). The base
orientation is ACRONYM's: the half-turn about the bisector of e_x and x (R0 = 2 u u^T - I,
u = (e_x + x)/|e_x + x|; every one of the 2000 grasps of the ACRONYM mug has its approach at a
multiple of 30 deg from that frame, to 2e-6 deg); then `n_rolls` rolls about x,
R_k = R0 Rx(2 pi k / n_rolls). Poses where the open gripper comes closer than
`collision_tolerance` to the mesh, or with nothing between the pads, are dropped.

Second contact (`second_contact`): "first_exit" is where the ray first leaves the solid (the
wording of docs/design.md §7). "farthest_hit" is the last intersection along the whole ray, the rule
of NVIDIA's graspsampling AntipodalSampler ("choose most distant point"). The ACRONYM mug data
says the second contact is not the first exit for 39 % of its grasps (mostly whole-mug grasps
across the cavity), one pair per ray; "farthest_hit" reproduces its open-gripper clearance
distribution (share < 2 / 2-5 / 5-10 / >= 10 mm: ACRONYM 0.62 / 0.20 / 0.09 / 0.09, ours
0.66 / 0.17 / 0.09 / 0.09), "first_exit" does not (0.42 / 0.30 / 0.14 / 0.14).

Candidates are ordered by draw (pair index, then roll k); the result is the first `n_grasps`
valid ones in that order. Draws happen in rounds of `batch_points`; the random stream is consumed
per round in a fixed order, so a seed fixes the result (ray hits are reordered by ray index).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
import trimesh

from opengraspgen.grippers.description import GripperDescription
from opengraspgen.grippers.geometry import MeshGeometry
from opengraspgen.se3 import rotation_from_z

# Rays start this far inside the surface (m) so they cannot hit the triangle they start on:
# far above embree's float32 resolution at object scale (~1e-8 m), far below any wall thickness.
_RAY_START = 1e-5
# Contact pairs whose candidates are checked together; only affects speed, not the result.
_PAIRS_PER_CHECK = 256


@dataclass(frozen=True)
class SamplerParams:
    """`sampler:` section of params.yaml."""

    n_grasps: int  # grasps returned per object
    cone_half_angle: float  # rad, half-angle of the ray cone around the inward normal
    second_contact: Literal["first_exit", "farthest_hit"]  # which ray hit is the 2nd contact
    n_rolls: int  # rolls about the closing axis per contact pair, 2 pi / n_rolls apart
    collision_tolerance: float  # m, smallest open-gripper clearance a kept pose may have
    surface_spacing: float  # m, surface sample spacing for clearance (error <= spacing/sqrt 2)
    batch_points: int  # surface points drawn per round
    max_rounds: int  # rounds before giving up and returning fewer than n_grasps
    suction_cone_half_angle: (
        float  # rad, suction grippers: approach within this angle of the inward normal
    )

    def validate(self) -> None:
        if self.n_grasps < 1:
            raise ValueError(f"n_grasps must be >= 1, got {self.n_grasps}")
        if not 0 < self.cone_half_angle < np.pi / 2:
            raise ValueError(
                f"cone_half_angle must be in (0, pi/2) rad, got {self.cone_half_angle}"
            )
        if self.n_rolls < 1:
            raise ValueError(f"n_rolls must be >= 1, got {self.n_rolls}")
        if self.collision_tolerance < 0:
            raise ValueError(f"collision_tolerance must be >= 0 m, got {self.collision_tolerance}")
        if not 0 < self.surface_spacing <= 0.01:
            raise ValueError(f"surface_spacing must be in (0, 0.01] m, got {self.surface_spacing}")
        if not 0 < self.suction_cone_half_angle < np.pi / 2:
            raise ValueError(
                f"suction_cone_half_angle must be in (0, pi/2) rad, got {self.suction_cone_half_angle}"
            )
        if self.batch_points < 1 or self.max_rounds < 1:
            raise ValueError("batch_points and max_rounds must be >= 1")


@dataclass(frozen=True)
class SampleResult:
    poses: np.ndarray  # (n, 4, 4) gripper base in the mesh frame
    clearance: np.ndarray  # (n,) open-gripper signed distance to the mesh, m
    width: np.ndarray  # (n,) distance between the two contacts, m
    stats: dict[str, int]  # draw counts and why candidates were dropped


def check_sampling_mesh(mesh: trimesh.Trimesh) -> None:
    """Every sampler's precondition: a mesh with faces and a positive (outward-normal) volume."""
    if len(mesh.faces) == 0 or not mesh.volume > 0:
        raise ValueError(
            "mesh has no faces or a non-positive volume (inverted normals?): "
            "repair it (trimesh.repair.fix_normals) before sampling"
        )


def sample_antipodal(
    mesh: trimesh.Trimesh,
    gripper: GripperDescription,
    params: SamplerParams,
    rng: np.random.Generator,
) -> SampleResult:
    """Up to `params.n_grasps` collision-free antipodal grasps on a watertight mesh (metres).

    `stats`: rounds, points drawn, no_hit (rays that found no second contact), too_wide
    (second contacts beyond max_opening), pairs, candidates (pairs x rolls checked), collision,
    empty_closing_region, valid (candidates kept, >= returned) and returned."""
    if gripper.kind != "parallel_jaw":
        raise ValueError(
            f"gripper {gripper.name!r}: the antipodal sampler needs a parallel-jaw gripper"
        )
    check_sampling_mesh(mesh)
    geo = MeshGeometry(mesh, params.surface_spacing)
    keys = (
        "rounds",
        "points",
        "no_hit",
        "too_wide",
        "pairs",
        "candidates",
        "collision",
        "empty_closing_region",
        "valid",
    )
    stats = dict.fromkeys(keys, 0)
    poses, widths = [], []
    need = params.n_grasps
    for _ in range(params.max_rounds):
        stats["rounds"] += 1
        p, q = _contact_pairs(mesh, gripper.max_opening, params, rng, stats)
        # pairs are checked in slices and we stop once enough are valid: the result is the
        # first n valid candidates in draw order, whatever the slice size
        for s in range(0, len(p), _PAIRS_PER_CHECK):
            sl = slice(s, s + _PAIRS_PER_CHECK)
            P, W = _valid_candidates(geo, gripper, params, p[sl], q[sl], stats)
            poses.append(P[:need])
            widths.append(W[:need])
            need -= len(poses[-1])
            if need == 0:
                break
        if need == 0:
            break
    poses_a = np.concatenate(poses) if poses else np.zeros((0, 4, 4))
    width_a = np.concatenate(widths) if widths else np.zeros(0)
    stats["returned"] = len(poses_a)
    return SampleResult(poses_a, geo.clearance(poses_a, gripper), width_a, stats)


def _contact_pairs(
    mesh: trimesh.Trimesh,
    max_opening: float,
    params: SamplerParams,
    rng: np.random.Generator,
    stats: dict,
) -> tuple[np.ndarray, np.ndarray]:
    """One round of draws -> contact pairs (K, 3), (K, 3) passing the width test, draw order."""
    n = params.batch_points
    p, normal = surface_points(mesh, n, rng)
    d = cone_directions(-normal, params.cone_half_angle, rng)
    ray, dist = _second_contacts(mesh, p, d, params.second_contact)
    ok = dist <= max_opening
    stats["points"] += n
    stats["no_hit"] += n - len(np.unique(ray))
    stats["too_wide"] += int(np.sum(~ok))
    ray, dist = ray[ok], dist[ok]
    stats["pairs"] += len(ray)
    return p[ray], p[ray] + dist[:, None] * d[ray]


def _valid_candidates(
    geo: MeshGeometry,
    gripper: GripperDescription,
    params: SamplerParams,
    p: np.ndarray,
    q: np.ndarray,
    stats: dict,
) -> tuple[np.ndarray, np.ndarray]:
    """Roll the pairs into poses and drop the colliding / empty ones, keeping draw order."""
    poses = grasp_poses(p, q, gripper.grasp_center, params.n_rolls)  # (K * n_rolls, 4, 4)
    width = np.repeat(np.linalg.norm(q - p, axis=1), params.n_rolls)
    collide = geo.collides(poses, gripper, params.collision_tolerance)
    keep = ~collide
    empty = np.zeros(len(poses), dtype=bool)
    empty[keep] = geo.closing_region_empty(poses[keep], gripper)
    keep &= ~empty
    stats["candidates"] += len(poses)
    stats["collision"] += int(collide.sum())
    stats["empty_closing_region"] += int(empty.sum())
    stats["valid"] += int(keep.sum())
    return poses[keep], width[keep]


def surface_points(
    mesh: trimesh.Trimesh, n: int, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """n area-weighted uniform surface points (n, 3) and their faces' outward normals (n, 3)."""
    cdf = np.cumsum(mesh.area_faces)
    face = np.minimum(np.searchsorted(cdf, rng.random(n) * cdf[-1], side="right"), len(cdf) - 1)
    r1, r2 = rng.random((2, n))
    s = np.sqrt(r1)  # the square root makes the barycentric draw uniform over the triangle
    tri = mesh.triangles[face]  # (n, 3, 3)
    w = np.stack([1 - s, s * (1 - r2), s * r2], axis=1)  # (n, 3) barycentric weights
    return np.einsum("nk,nkj->nj", w, tri), mesh.face_normals[face]


def cone_directions(axis: np.ndarray, half_angle: float, rng: np.random.Generator) -> np.ndarray:
    """Unit vectors (n, 3) uniform in solid angle within `half_angle` of unit `axis` (n, 3)."""
    n = len(axis)
    cos_t = 1 - rng.random(n) * (1 - np.cos(half_angle))  # uniform cos -> uniform on the cap
    phi = rng.random(n) * 2 * np.pi
    sin_t = np.sqrt(1 - cos_t**2)
    local = np.stack([sin_t * np.cos(phi), sin_t * np.sin(phi), cos_t], axis=1)
    return np.einsum("nij,nj->ni", rotation_from_z(axis), local)


def _second_contacts(
    mesh: trimesh.Trimesh, p: np.ndarray, d: np.ndarray, rule: str
) -> tuple[np.ndarray, np.ndarray]:
    """Second contact of rays from surface points p (n, 3) into the solid along unit d (n, 3):
    (ray index (m,), distance from p (m,)), at most one per ray, sorted by ray - a deterministic
    order whatever order the intersector reports hits in.

    "first_exit": where the ray first leaves the solid. "farthest_hit": the last intersection
    along the whole ray (NVIDIA's graspsampling AntipodalSampler, "choose most distant point")."""
    origins = p + _RAY_START * d
    loc, ray, _ = mesh.ray.intersects_location(origins, d, multiple_hits=rule == "farthest_hit")
    dist = np.einsum("ij,ij->i", loc - p[ray], d[ray])
    order = np.lexsort((dist, ray))
    ray, dist = ray[order], dist[order]
    last = np.r_[ray[1:] != ray[:-1], True] if len(ray) else np.zeros(0, dtype=bool)
    ray, dist = ray[last], dist[last]  # one hit per ray already for first_exit
    keep = dist > 0
    return ray[keep], dist[keep]


def grasp_poses(p: np.ndarray, q: np.ndarray, grasp_center, n_rolls: int) -> np.ndarray:
    """Poses (K * n_rolls, 4, 4) closing along p->q with the midpoint at `grasp_center`;
    rows k*n_rolls .. k*n_rolls + n_rolls - 1 are the rolls of pair k."""
    x = q - p
    x /= np.linalg.norm(x, axis=1, keepdims=True)
    R0 = _acronym_base(x)  # (K, 3, 3), first column x
    ang = 2 * np.pi * np.arange(n_rolls) / n_rolls
    c, s = np.cos(ang), np.sin(ang)
    Rx = np.zeros((n_rolls, 3, 3))
    Rx[:, 0, 0] = 1
    Rx[:, 1, 1], Rx[:, 1, 2], Rx[:, 2, 1], Rx[:, 2, 2] = c, -s, s, c
    R = (R0[:, None] @ Rx[None]).reshape(-1, 3, 3)
    mid = np.repeat((p + q) / 2, n_rolls, axis=0)
    T = np.zeros((len(R), 4, 4))
    T[:, :3, :3] = R
    T[:, :3, 3] = mid - R @ np.asarray(grasp_center, dtype=np.float64)
    T[:, 3, 3] = 1
    return T


def _acronym_base(x: np.ndarray) -> np.ndarray:
    """ACRONYM's base frame for closing axis x (K, 3): the half-turn about the bisector of e_x and
    x, R = 2 u u^T - I, which maps e_x onto x. For x = -e_x the bisector is undefined; a half-turn
    about z does the same job there."""
    u = x + np.array([1.0, 0.0, 0.0])
    norm = np.linalg.norm(u, axis=1, keepdims=True)
    flip = norm[:, 0] < 1e-9
    u = np.where(flip[:, None], [0.0, 0.0, 1.0], u / np.where(flip[:, None], 1.0, norm))
    return 2 * u[:, :, None] * u[:, None, :] - np.eye(3)
