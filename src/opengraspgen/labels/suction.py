"""Suction grasps: candidate sampling and the analytic seal test (docs/design.md §6, after Dex-Net 3.0).

A suction grasp is the pose of the tool flange (gripper base frame, +z approach); the cup's lip
is the ring of radius r = `cup.radius` in the plane z = `depth`, centred on the z axis.

**Candidates** (`sample_suction`): a surface point p (area-weighted) with outward normal n, an
approach direction a uniform in solid angle within `sampler.suction_cone_half_angle` of -n, a
roll about a uniform in [0, 2 pi) (the cup is symmetric: the roll carries no information, and the
generator learns that), and the lip centre on p. Every candidate is kept; the seal test says why
it fails.

**Seal test** (`seal_test`), all along the approach axis a, no dynamics:

1. *Contact ring.* Rays along a from the flange plane through the `ring_vertices` lip vertices
   (and 7 interior points: the centre and 6 at r/2) give each vertex's surface depth d_k past
   the lip plane. The cup moves along a until its lip first touches: delta = min_k d_k (the
   contact configuration). The pose's own distance to the surface is the ring hit nearest to the lip
   plane (0 for a tilted plane through the lip centre, a lip over an edge, a bump inside the
   ring): more than `contact_tolerance` inside the surface is an initial collision, more than
   that short of it is no contact, as is a ring that hits nothing.
2. *Collision.* In that contact configuration, no surface sample may lie inside the tool: the cup
   wall (r..r + wall around the axis, from the lip up to `height`), the cup's top and the shaft
   back to the flange. Surface within `collision_tolerance` in front of the lip is the lip's own
   contact. A ray whose first hit is a back face started inside the object: collision too.
3. *Seal* (Dex-Net 3.0's quasi-static spring model). The contact ring p_k = lip vertex + d_k a.
   Perimeter springs join neighbouring vertices (rest length 2 r sin(pi / K)); flexion springs
   join each vertex to the cup's apex, `height` above the lip centre at rest (rest length
   sqrt(r^2 + height^2)). The apex may slide along the axis (the bellows compress), to where the
   largest flexion strain is smallest. The cup seals iff every ring ray hits the object, every
   interior ray hits it (no hole under the cup), and every spring is within
   `spring_tolerance` of its rest length.

What this does not model (documented in docs/grippers.md): the vacuum force against the
object's weight and the wrench about the contact (Dex-Net 3.0's wrench resistance), lip
friction and leaks through surface texture. With the default cup (r = 15 mm, height 20 mm,
+-10 %) a flat face seals up to an 11.8 deg tilt (flexion springs; the perimeter springs alone
would allow 24.6 deg), and a cylinder across its axis from radius 21 mm up.

Outcomes: `held` (seals), `initial_collision`, `no_contact`, `no_seal`. The shard columns:
clearance = delta (m, the lip-to-surface gap along a; < 0 = the lip starts inside), the initial
penetration max(0, -delta), and the motion columns NaN (nothing moves).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh
from scipy.spatial import cKDTree

from opengraspgen.grippers.description import GripperDescription, SuctionCup
from opengraspgen.grippers.geometry import surface_grid
from opengraspgen.labels.sampler import (
    SampleResult,
    check_sampling_mesh,
    cone_directions,
    surface_points,
)
from opengraspgen.outcomes import Outcome
from opengraspgen.se3 import rotation_from_z

# Surface-sample spacing of the collision check (m): every surface point lies within 0.7 mm
# of a sample, finer than the 1 mm collision tolerance.
COLLISION_SPACING = 0.001
# Interior rays of the hole check: the lip centre and this many points at r/2.
INTERIOR_RAYS = 6
_BISECT_STEPS = 40  # apex-height search: 40 halvings of a 2 * height bracket ~ 1e-14 m


@dataclass(frozen=True)
class SealResult:
    outcome: np.ndarray  # (n,) int8 Outcome codes
    delta: (
        np.ndarray
    )  # (n,) m, lip-to-surface gap along the approach at the pose (NaN: no ring hit)
    perimeter_strain: (
        np.ndarray
    )  # (n,) largest |length / rest - 1| of the perimeter springs (NaN: not all hit)
    flexion_strain: np.ndarray  # (n,) the same for the flexion springs, apex placed at its best


def _check_suction(gripper: GripperDescription) -> SuctionCup:
    if gripper.kind != "suction" or gripper.cup is None:
        raise ValueError(
            f"gripper {gripper.name!r} is not a suction gripper (kind {gripper.kind!r})"
        )
    return gripper.cup


def suction_poses(
    points: np.ndarray, approach: np.ndarray, roll: np.ndarray, depth: float
) -> np.ndarray:
    """Flange poses (n, 4, 4) with +z along `approach` (n, 3), rolled by `roll` (n,) rad, and the
    lip centre (z = depth) on `points` (n, 3)."""
    R = rotation_from_z(approach)
    c, s = np.cos(roll), np.sin(roll)
    Rz = np.zeros((len(roll), 3, 3))
    Rz[:, 0, 0], Rz[:, 0, 1], Rz[:, 1, 0], Rz[:, 1, 1], Rz[:, 2, 2] = c, -s, s, c, 1.0
    T = np.zeros((len(points), 4, 4))
    T[:, :3, :3] = R @ Rz
    T[:, :3, 3] = points - depth * T[:, :3, 2]
    T[:, 3, 3] = 1.0
    return T


def sample_suction(
    mesh: trimesh.Trimesh,
    gripper: GripperDescription,
    n: int,
    cone_half_angle: float,
    rng: np.random.Generator,
) -> SampleResult:
    """`n` suction candidates (see the module doc) -> sampler.SampleResult (clearance NaN: the
    seal test measures the lip gap itself; width = the cup diameter)."""
    _check_suction(gripper)
    if not 0 < cone_half_angle < np.pi / 2:
        raise ValueError(f"suction_cone_half_angle must be in (0, pi/2) rad, got {cone_half_angle}")
    check_sampling_mesh(mesh)
    p, normal = surface_points(mesh, n, rng)
    a = cone_directions(-normal, cone_half_angle, rng)
    roll = rng.random(n) * 2 * np.pi
    poses = suction_poses(p, a, roll, gripper.depth)
    stats = {"points": n, "valid": n, "returned": n}
    return SampleResult(poses, np.full(n, np.nan), np.full(n, gripper.max_opening), stats)


class SealTester:
    """The seal test of one object mesh (module doc); reuse it for many batches of poses."""

    def __init__(self, mesh: trimesh.Trimesh, gripper: GripperDescription):
        self.cup = _check_suction(gripper)
        self.depth = gripper.depth
        self.mesh = mesh
        self._samples = surface_grid(mesh, COLLISION_SPACING)
        self._tree = cKDTree(self._samples)
        k = self.cup.ring_vertices
        ang = 2 * np.pi * np.arange(k) / k
        ring = self.cup.radius * np.stack([np.cos(ang), np.sin(ang)], 1)
        ang_i = 2 * np.pi * np.arange(INTERIOR_RAYS) / INTERIOR_RAYS
        inner = 0.5 * self.cup.radius * np.stack([np.cos(ang_i), np.sin(ang_i)], 1)
        self._offsets = np.concatenate(
            [ring, np.zeros((1, 2)), inner]
        )  # (K + 1 + INTERIOR_RAYS, 2)

    def run(self, poses: np.ndarray) -> SealResult:
        poses = np.asarray(poses, dtype=np.float64).reshape(-1, 4, 4)
        n, cup, k = len(poses), self.cup, self.cup.ring_vertices
        if n == 0:
            e = np.zeros(0)
            return SealResult(np.zeros(0, np.int8), e, e, e)
        if not np.isfinite(poses).all():
            raise ValueError("poses contain NaN or inf")
        d, backface = self._depths(poses)  # (n, R) depth past the lip plane (NaN = miss)
        ring, interior = d[:, :k], d[:, k:]
        ring_all = np.isfinite(ring).all(1)
        ring_any = np.isfinite(ring).any(1)
        delta = np.where(ring_any, np.nanmin(np.where(ring_any[:, None], ring, 0.0), 1), np.nan)

        # how far the pose is from the surface: the ring hit nearest to the lip plane (a tilt, an
        # edge or a bump inside the ring leave it near 0)
        nearest = np.where(np.isfinite(ring), np.abs(ring), np.inf).argmin(1)
        gap = ring[np.arange(n), nearest]
        far = ring_any & (np.abs(gap) > cup.contact_tolerance)
        pressed, short = far & (gap < 0), far & (gap > 0)
        check = ring_any & ~pressed & ~short & ~backface
        hits_tool = np.zeros(n, dtype=bool)
        hits_tool[check] = self._tool_collides(poses[check], delta[check])

        perim = np.full(n, np.nan)
        flex = np.full(n, np.nan)
        if ring_all.any():
            perim[ring_all], flex[ring_all] = self._strains(ring[ring_all])
        sealed = (
            ring_all
            & np.isfinite(interior).all(1)
            & (perim <= cup.spring_tolerance)
            & (flex <= cup.spring_tolerance)
        )

        outcome = np.full(n, int(Outcome.NO_SEAL), dtype=np.int8)
        outcome[sealed] = int(Outcome.HELD)
        outcome[~ring_any | short] = int(Outcome.NO_CONTACT)
        outcome[backface | pressed | hits_tool] = int(Outcome.INITIAL_COLLISION)
        return SealResult(outcome, delta, perim, flex)

    def _depths(self, poses: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Per pose and ray (ring, centre, interior): first-hit distance past the lip plane (m, NaN =
        miss), and whether any ray's first hit is a back face (the ray started inside)."""
        n, r = len(poses), len(self._offsets)
        R, base = poses[:, :3, :3], poses[:, :3, 3]
        a = R[:, :, 2]
        origins = base[:, None, :] + np.einsum("nij,rj->nri", R[:, :, :2], self._offsets)
        dirs = np.repeat(a[:, None, :], r, axis=1)
        tri, ray, loc = self.mesh.ray.intersects_id(
            origins.reshape(-1, 3), dirs.reshape(-1, 3), multiple_hits=False, return_locations=True
        )
        t = np.full(n * r, np.nan)
        back = np.zeros(n * r, dtype=bool)
        if len(ray):
            dflat = dirs.reshape(-1, 3)
            t[ray] = np.einsum("ij,ij->i", loc - origins.reshape(-1, 3)[ray], dflat[ray])
            back[ray] = np.einsum("ij,ij->i", self.mesh.face_normals[tri], dflat[ray]) > 0
        return (t - self.depth).reshape(n, r), back.reshape(n, r).any(1)

    def _strains(self, ring: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Largest perimeter and flexion spring strains for ring depths (m, (n, K), all finite)."""
        cup, k = self.cup, self.cup.ring_vertices
        chord = 2 * cup.radius * np.sin(np.pi / k)
        dz = ring - np.roll(ring, -1, axis=1)
        perim = np.abs(np.sqrt(chord**2 + dz**2) / chord - 1).max(1)
        # flexion: apex at height H above the first-contact plane; vertex k sits u_k below it
        u = ring - ring.min(1, keepdims=True)
        rest = np.hypot(cup.radius, cup.height)

        def strain(H: np.ndarray) -> np.ndarray:
            return np.abs(np.hypot(cup.radius, H[:, None] + u) / rest - 1).max(1)

        # the largest strain is convex in H: bisect on the sign of its slope
        lo, hi = np.zeros(len(ring)), np.full(len(ring), 2 * cup.height)
        for _ in range(_BISECT_STEPS):
            mid = (lo + hi) / 2
            up = strain(mid + 1e-9) > strain(mid)
            hi, lo = np.where(up, mid, hi), np.where(up, lo, mid)
        return perim, strain((lo + hi) / 2)

    def _tool_collides(self, poses: np.ndarray, delta: np.ndarray) -> np.ndarray:
        """Whether any surface sample lies inside the cup wall, its top or the shaft, with the cup
        moved by delta along its approach (the contact configuration)."""
        cup = self.cup
        out = np.zeros(len(poses), dtype=bool)
        lip = self.depth + delta  # lip plane along the approach, from the flange
        outer = cup.radius + cup.wall
        # the tool lies within a ball around the middle of its axis
        reach = np.hypot(outer, lip / 2) + 1e-6
        R, base = poses[:, :3, :3], poses[:, :3, 3]
        a = R[:, :, 2]
        centres = base + (lip / 2)[:, None] * a
        for i, idx in enumerate(self._tree.query_ball_point(centres, reach)):
            if not idx:
                continue
            local = (self._samples[np.asarray(idx)] - base[i]) @ R[i]  # flange frame
            z, rho = local[:, 2], np.hypot(local[:, 0], local[:, 1])
            top = lip[i] - cup.height  # the cup's top (inside), from the flange
            wall = (
                (rho >= cup.radius)
                & (rho <= outer)
                & (z >= top)
                & (z < lip[i] - cup.collision_tolerance)
            )
            cap = (rho <= outer) & (z >= top - cup.wall) & (z < top)
            shaft = (rho <= cup.shaft_radius) & (z >= 0) & (z < top)
            out[i] = bool(np.any(wall | cap | shaft))
        return out


def seal_test(mesh: trimesh.Trimesh, gripper: GripperDescription, poses: np.ndarray) -> SealResult:
    """The seal test of poses (n, 4, 4) on one object mesh (see the module doc)."""
    return SealTester(mesh, gripper).run(poses)
