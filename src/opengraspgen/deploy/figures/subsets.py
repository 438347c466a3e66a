"""What a picture draws: meshes capped by faces, grasps chosen by rank or stride."""

from __future__ import annotations

from typing import Any

import numpy as np
import trimesh

from opengraspgen.deploy.figures.style import DEFAULT_SHARD_TOP
from opengraspgen.grippers import GripperDescription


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
