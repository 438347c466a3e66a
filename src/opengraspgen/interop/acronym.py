"""Read ACRONYM grasp files (.h5): grasps, FleX labels and motion metrics, object metadata.

Layout (Eppner et al. 2021; see ../shared/reference/acronym/README.md): `grasps/transforms`
(N,4,4) gripper poses in the *scaled* mesh frame, `grasps/qualities/flex/object_in_gripper` (N,)
labels, `.../object_motion_during_{closing,shaking}_{linear,angular}`, and `object/{file, scale,
density, friction, mass, com, inertia, volume}`. ACRONYM stores the inertia's off-diagonal terms
with the opposite sign of the inertia tensor (trimesh's `moment_inertia`); we flip them on read so
`inertia` here is the tensor.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

_FLEX = "grasps/qualities/flex/"


class AcronymError(ValueError):
    """An ACRONYM file is missing, malformed, or its mesh cannot be found."""


@dataclass(frozen=True)
class AcronymGrasps:
    path: str
    transforms: np.ndarray  # (N,4,4) gripper base in the scaled mesh frame
    labels: np.ndarray  # (N,) bool, FleX object_in_gripper
    closing_linear: np.ndarray  # (N,) m
    closing_angular: np.ndarray  # (N,) rad
    shaking_linear: np.ndarray  # (N,) m
    shaking_angular: np.ndarray  # (N,) rad
    gripper: str  # e.g. "panda"
    opening: float  # m, total pre-grasp opening (2 x per-finger configuration)
    object_file: str  # mesh path relative to the ACRONYM mesh root
    scale: float
    density: float  # kg/m^3
    friction: float
    mass: float  # kg
    com: np.ndarray  # (3,) m, scaled mesh frame
    inertia: np.ndarray  # (3,3) kg m^2 about the COM, the tensor (off-diagonals negated on read)

    def __len__(self) -> int:
        return len(self.labels)


def _text(v) -> str:
    v = v[()] if hasattr(v, "shape") else v
    return v.decode() if isinstance(v, bytes) else str(v)


def read_acronym(path: str | Path) -> AcronymGrasps:
    """Load an ACRONYM .h5; errors name the file and the missing key."""
    p = Path(path)
    if not p.is_file():
        raise AcronymError(f"{p}: ACRONYM grasp file not found")
    try:
        f = h5py.File(p, "r")
    except OSError as e:
        raise AcronymError(f"{p}: not a readable HDF5 file ({e})") from None
    with f:
        try:
            T = np.asarray(f["grasps/transforms"], dtype=np.float64)
            flex = {
                k: np.asarray(f[_FLEX + k])
                for k in (
                    "object_in_gripper",
                    "object_motion_during_closing_linear",
                    "object_motion_during_closing_angular",
                    "object_motion_during_shaking_linear",
                    "object_motion_during_shaking_angular",
                )
            }
            inertia = np.asarray(f["object/inertia"], dtype=np.float64)
            off = ~np.eye(3, dtype=bool)
            inertia[off] = -inertia[off]
            return AcronymGrasps(
                path=str(p),
                transforms=T,
                labels=flex["object_in_gripper"].astype(bool),
                closing_linear=flex["object_motion_during_closing_linear"].astype(np.float64),
                closing_angular=flex["object_motion_during_closing_angular"].astype(np.float64),
                shaking_linear=flex["object_motion_during_shaking_linear"].astype(np.float64),
                shaking_angular=flex["object_motion_during_shaking_angular"].astype(np.float64),
                gripper=_text(f["gripper/type"]),
                opening=2.0 * float(np.asarray(f["gripper/configuration"]).ravel()[0]),
                object_file=_text(f["object/file"]),
                scale=float(f["object/scale"][()]),
                density=float(f["object/density"][()]),
                friction=float(f["object/friction"][()]),
                mass=float(f["object/mass"][()]),
                com=np.asarray(f["object/com"], dtype=np.float64),
                inertia=inertia,
            )
        except KeyError as e:
            raise AcronymError(f"{p}: missing key {e} (not an ACRONYM grasp file?)") from None


def path_escape(named: str, root: str | Path, found: str | Path | None = None) -> str | None:
    """Why a path that a data file names must not be opened under `root`, or None if it may.

    Mesh paths come from the files being read (an .h5's `object/file`, a GraspGen JSON's
    `object.file`, a uuid map's values), not from the user: `../../x`, `/etc/passwd` or a symlink
    in the root that leads elsewhere would make a read open a file the user never pointed at.
    `named` joined to the root must stay in it as written (an absolute path replaces the root,
    `..` climbs): checked before any file is touched; a candidate `found` to exist is then
    resolved (symlinks followed) and must lie under the resolved root."""
    base = Path(os.path.abspath(root))
    joined = Path(os.path.normpath(base / named))
    if not joined.is_relative_to(base):
        return f"leads to {joined}"
    if found is not None:
        real = Path(found).resolve()
        if not real.is_relative_to(Path(root).resolve()):
            return f"leads to {real} through a symlink"
    return None


def refused_path(source: str | Path | None, named: str, root: str | Path, why: str) -> str:
    """The one-line refusal: the data file, the path it names, why, and the root it must stay in."""
    where = f"{source}: " if source is not None else ""
    return f"{where}mesh path {named!r} {why}, outside the mesh root {root}: refused"


def resolve_mesh(object_file: str, mesh_root: str | Path, source: str | Path | None = None) -> Path:
    """Find the mesh an ACRONYM file names (`meshes/<Category>/<hash>.obj`) under a mesh root.

    Tries root/file, root/<file without a leading 'meshes/'>, root/<category>/<name> and
    root/<name>; the error lists every path tried. A path that leaves the root (absolute
    elsewhere, `..`, a symlink out) is refused (`path_escape`); `source`, the .h5 that names it,
    heads the message."""
    root = Path(mesh_root)
    why = path_escape(object_file, root)
    if why:
        raise AcronymError(refused_path(source, object_file, root, why))
    rel = Path(object_file)
    candidates = [root / rel]
    if rel.parts and rel.parts[0] == "meshes":
        candidates.append(root.joinpath(*rel.parts[1:]))
    if len(rel.parts) >= 2:
        candidates.append(root / rel.parts[-2] / rel.name)
    candidates.append(root / rel.name)
    seen: list[Path] = []
    for c in candidates:
        if c not in seen:
            seen.append(c)
            if c.is_file():
                why = path_escape(object_file, root, c)
                if why:
                    raise AcronymError(refused_path(source, object_file, root, why))
                return c
    tried = ", ".join(str(c) for c in seen)
    raise AcronymError(
        f"mesh {object_file!r} not found under {root} (tried: {tried}); pass the ACRONYM mesh root with --meshes"
    )
