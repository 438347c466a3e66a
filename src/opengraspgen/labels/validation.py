"""Agreement of our shake-test labels with ACRONYM's FleX labels on one ACRONYM grasp file.

    python -m opengraspgen.labels.validate --params params.yaml --h5 <file.h5> --meshes <root> \
        --out report.json [--limit N --subset-seed S --workers W --parts-cache DIR]

Loads the object's mesh (resolved under the mesh root), scales it, takes mass/COM/inertia from
the watertight mesh at the file's density (as the objects stage does; checked against the file's
stored values), decomposes it with the `decompose:` section, simulates the reference grasps with
the `sim:` and `gripper:` sections, and writes a deterministic JSON report: n, accuracy,
cohen_kappa, success rates, the breakdown by initial open-gripper clearance, outcome counts, the
confusion matrix, the closing-rotation distribution (ours vs FleX) and the simulator parameter hash. Calibration notes: docs/calibration.md.

`--jitter-mm D --jitter-deg A` also re-labels every grasp moved by D mm in a random direction and
turned by A degrees about a random axis, and reports under `jitter` how often our label survives
that (`self_agreement`, `self_kappa`) and the accuracy against FleX of the moved grasps: how
repeatable a single label is, which bounds the agreement any one simulator can reach with another.
"""

from __future__ import annotations

import sys
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import trimesh

from opengraspgen import se3
from opengraspgen.config import (
    ParamsError,
    from_dict,
    load_sections,
    load_yaml,
    read_params,
)
from opengraspgen.grippers import GripperDescription, GripperParams
from opengraspgen.interop.acronym import AcronymError, AcronymGrasps, read_acronym, resolve_mesh
from opengraspgen.io import file_sha256
from opengraspgen.objects.repair import recentre
from opengraspgen.outcomes import OUTCOME_NAMES
from opengraspgen.parts.decompose import DecomposeParams, cache_key, decompose_mesh
from opengraspgen.parts.format import PartsError, read_parts, write_parts
from opengraspgen.sim import ShakeSimulator, SimObject, SimParams, TrialBatch, sim_params_hash

# Initial-clearance buckets of the report, mm: [lo, hi)
CLEARANCE_BINS_MM = (
    ("<2", -np.inf, 2.0),
    ("2-5", 2.0, 5.0),
    ("5-10", 5.0, 10.0),
    (">=10", 10.0, np.inf),
)


def cohen_kappa(reference: np.ndarray, predicted: np.ndarray) -> float:
    """Cohen's kappa of two binary labelings; 0 when chance agreement is total (one class only)."""
    y, p = np.asarray(reference, bool), np.asarray(predicted, bool)
    po = float(np.mean(y == p))
    pe = float(y.mean() * p.mean() + (1 - y.mean()) * (1 - p.mean()))
    return 0.0 if pe >= 1.0 else (po - pe) / (1.0 - pe)


def _rates(y: np.ndarray, p: np.ndarray) -> dict:
    n = len(y)
    if n == 0:
        return {"n": 0, "accuracy": None, "success_rate": None, "reference_success_rate": None}
    return {
        "n": n,
        "accuracy": round(float(np.mean(y == p)), 6),
        "success_rate": round(float(p.mean()), 6),
        "reference_success_rate": round(float(y.mean()), 6),
    }


# Quantiles of the closing-rotation comparison in the report.
CLOSING_QUANTILES = (0.25, 0.5, 0.75, 0.9)


def _closing_rotation(reference: np.ndarray, ours: np.ndarray) -> dict:
    """Quantiles of the object's rotation in the hand while closing, FleX vs ours (rad): matching
    this distribution is evidence of the right closing mechanism, beyond matching labels. Our
    trials that stopped before closing ended (initial collision, unstable) have NaN and are left out."""
    ok = np.isfinite(ours)
    q = lambda v: (
        [round(float(x), 6) for x in np.quantile(v, CLOSING_QUANTILES)] if len(v) else None
    )
    return {
        "quantiles": list(CLOSING_QUANTILES),
        "sim": q(ours[ok]),
        "reference": q(reference[ok]),
        "share_above_0.16_sim": round(float(np.mean(ours[ok] > 0.16)), 6) if ok.any() else None,
        "share_above_0.16_reference": round(float(np.mean(reference[ok] > 0.16)), 6)
        if ok.any()
        else None,
    }


def agreement_report(
    reference: np.ndarray,
    batch: TrialBatch,
    clearance: np.ndarray,
    simhash: str,
    reference_closing_angular: np.ndarray | None = None,
) -> dict:
    """The report dict (without file metadata) from reference labels, our trials and clearances (m);
    with the reference's closing rotations (rad) it also compares the closing motion."""
    y, p = np.asarray(reference, bool), batch.label
    report = _rates(y, p)
    report["cohen_kappa"] = round(cohen_kappa(y, p), 6)
    report["success_rate_difference"] = round(float(p.mean() - y.mean()), 6)
    mm = np.asarray(clearance) * 1000.0
    report["by_clearance_mm"] = {
        name: _rates(y[(mm >= lo) & (mm < hi)], p[(mm >= lo) & (mm < hi)])
        for name, lo, hi in CLEARANCE_BINS_MM
    }
    report["outcomes"] = {
        name: int(np.sum(batch.outcome == code)) for code, name in OUTCOME_NAMES.items()
    }
    report["confusion"] = {
        "reference_held": {"sim_held": int(np.sum(y & p)), "sim_not_held": int(np.sum(y & ~p))},
        "reference_not_held": {
            "sim_held": int(np.sum(~y & p)),
            "sim_not_held": int(np.sum(~y & ~p)),
        },
    }
    if reference_closing_angular is not None:
        report["closing_rotation_rad"] = _closing_rotation(
            np.asarray(reference_closing_angular, float), np.asarray(batch.closing_angular, float)
        )
    report["sim_params_hash"] = simhash
    return report


@dataclass(frozen=True)
class LoadedObject:
    mesh: trimesh.Trimesh  # scaled, metres, recentred on its bounding box (see `origin`)
    sim_object: SimObject
    mass_check: dict  # ours vs the file's stored mass properties
    origin: np.ndarray  # (3,) the recentred frame's origin in the file's (scaled) frame

    def from_file_frame(self, poses: np.ndarray) -> np.ndarray:
        """ACRONYM's poses (the file's frame) in the recentred mesh frame we simulate in."""
        out = np.array(poses, dtype=np.float64, copy=True)
        out[:, :3, 3] -= self.origin
        return out


def load_acronym_object(
    grasps: AcronymGrasps, mesh_root: Path, decompose: DecomposeParams, parts_cache: Path | None
) -> LoadedObject:
    """Mesh (scaled), mass properties at the file's density, and convex parts (cached if asked)."""
    path = resolve_mesh(grasps.object_file, mesh_root, grasps.path)
    mesh = trimesh.load(path, force="mesh")
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise AcronymError(f"{path}: not a single non-empty triangle mesh")
    mesh.apply_scale(grasps.scale)
    if not mesh.is_watertight:
        raise AcronymError(f"{path}: mesh is not watertight, mass properties would be wrong")
    mesh, origin = recentre(
        mesh
    )  # as the objects stage does: MuJoCo is precise near the origin only
    origin = np.asarray(origin)
    mesh.density = grasps.density
    parts = _parts(mesh, path, grasps.scale, decompose, parts_cache)
    obj = SimObject(
        Path(path).stem,
        parts,
        float(mesh.mass),
        np.asarray(mesh.center_mass),
        np.asarray(mesh.moment_inertia),
    )
    check = {
        "mass": round(float(mesh.mass), 9),
        "reference_mass": round(grasps.mass, 9),
        "mass_relative_error": round(abs(mesh.mass - grasps.mass) / grasps.mass, 6),
        "com_error_m": round(float(np.linalg.norm(mesh.center_mass + origin - grasps.com)), 9),
        "inertia_relative_error": round(
            float(
                np.abs(mesh.moment_inertia - grasps.inertia).max() / np.abs(grasps.inertia).max()
            ),
            6,
        ),
    }
    return LoadedObject(mesh, obj, check, origin)


def _parts(
    mesh: trimesh.Trimesh, path: Path, scale: float, params: DecomposeParams, cache: Path | None
) -> list:
    """The mesh's convex parts, through `cache` when given. The cache holds data only: the
    decompose stage's `.npz` (`opengraspgen.parts.format`, read with allow_pickle=False and validated),
    never a pickle, so a file planted in a shared cache folder cannot run code; one that does not
    read back as parts of this key is reported in one line and recomputed."""
    if cache is None:
        return decompose_mesh(mesh, params).parts
    key = cache_key(file_sha256(path, 64), params) + f"-s{scale:.12g}-recentred"
    f = cache / f"{key}.npz"
    cached = _read_cached_parts(f, key)
    if cached is not None:
        return cached
    parts = decompose_mesh(mesh, params).parts
    write_parts(f, parts, {"cache_key": key})
    return parts


def _read_cached_parts(f: Path, key: str) -> list | None:
    """Parts cached under `key`, or None (not cached, or unusable: said on stderr)."""
    if not f.exists():
        return None
    try:
        cached = read_parts(f)
    except PartsError as e:
        print(f"parts cache ignored, recomputing: {e}", file=sys.stderr)
        return None
    if cached.meta.get("cache_key") != key:
        print(f"parts cache ignored, recomputing: {f} was written for another key", file=sys.stderr)
        return None
    return cached.parts


def _run_chunk(args: tuple[GripperDescription, SimParams, SimObject, np.ndarray]) -> TrialBatch:
    gripper, params, obj, poses = args
    return ShakeSimulator(gripper, params, obj).run(poses)


def simulate(
    gripper: GripperDescription, params: SimParams, obj: SimObject, poses: np.ndarray, workers: int
) -> TrialBatch:
    """Run the trials, split into contiguous chunks over `workers` processes (same result for any
    worker count: each trial starts from a reset state)."""
    if workers <= 1 or len(poses) < 2:
        return ShakeSimulator(gripper, params, obj).run(poses)
    chunks = np.array_split(poses, workers)
    with ProcessPoolExecutor(workers) as ex:
        parts = list(ex.map(_run_chunk, [(gripper, params, obj, c) for c in chunks]))
    return TrialBatch(
        *(np.concatenate([getattr(b, f) for b in parts]) for f in TrialBatch.__dataclass_fields__)
    )


def jitter_poses(poses: np.ndarray, mm: float, deg: float, seed: int) -> np.ndarray:
    """Each pose moved by `mm` along a random direction and turned by `deg` about a random axis
    through its own origin (gripper frame), deterministically from `seed`."""
    rng = np.random.default_rng(seed)
    n = len(poses)
    u = rng.normal(size=(n, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    w = rng.normal(size=(n, 3))
    w /= np.linalg.norm(w, axis=1, keepdims=True)
    return poses @ se3.make_pose(se3.so3_exp(w * np.deg2rad(deg)), u * mm / 1000.0)


def jitter_report(
    reference: np.ndarray, base: TrialBatch, moved: TrialBatch, mm: float, deg: float, seed: int
) -> dict:
    """Repeatability of our labels under a small pose change, and the moved grasps' agreement."""
    y = np.asarray(reference, bool)
    a, b = base.label, moved.label
    return {
        "translation_mm": mm,
        "rotation_deg": deg,
        "seed": seed,
        "self_agreement": round(float(np.mean(a == b)), 6),
        "self_kappa": round(cohen_kappa(a, b), 6),
        "accuracy": round(float(np.mean(y == b)), 6),
        "cohen_kappa": round(cohen_kappa(y, b), 6),
        "success_rate": round(float(b.mean()), 6),
    }


def subset(n_total: int, limit: int | None, seed: int) -> np.ndarray:
    """Sorted indices of a fixed random subset of size `limit` (all when None)."""
    if limit is None or limit >= n_total:
        return np.arange(n_total)
    return np.sort(np.random.default_rng(seed).permutation(n_total)[:limit])


def sim_with_overrides(params_path: Path, overrides: list[str]) -> SimParams:
    """The `sim` section with `key=value` overrides (values parsed as YAML), strictly checked:
    how every row of docs/calibration.md's sweep tables is reproduced."""
    raw = dict(read_params(params_path).get("sim") or {})
    for item in overrides:
        key, sep, value = item.partition("=")
        if not sep:
            raise ParamsError(
                f"--set {item!r}: expected key=value, e.g. --set finger_force_limit=20"
            )
        if key not in raw:
            raise ParamsError(f"--set {key}: unknown sim key (known: {sorted(raw)})")
        raw[key] = load_yaml(value)
    return from_dict(SimParams, raw, f"{params_path.name}: sim")


def validate(
    h5: Path,
    meshes: Path,
    params_path: Path,
    limit: int | None = None,
    subset_seed: int = 0,
    workers: int = 1,
    parts_cache: Path | None = None,
    overrides: list[str] | None = None,
    jitter: tuple[float, float] | None = None,
) -> dict:
    """Label an ACRONYM file's reference grasps with our simulator; return the agreement report."""
    from opengraspgen.grippers.geometry import open_gripper_clearance

    sim_p = sim_with_overrides(params_path, overrides or [])
    P = load_sections(params_path, gripper=GripperParams, decompose=DecomposeParams)
    gripper, dec_p = P.gripper.load(), P.decompose
    grasps = read_acronym(h5)
    if grasps.gripper != "panda" or gripper.name != "franka_panda":
        raise AcronymError(
            f"{h5}: grasps are for gripper {grasps.gripper!r}; params use {gripper.name!r} (need panda/franka_panda)"
        )
    obj = load_acronym_object(grasps, meshes, dec_p, parts_cache)
    idx = subset(len(grasps), limit, subset_seed)
    poses = obj.from_file_frame(grasps.transforms[idx])
    t0 = time.perf_counter()
    batch = simulate(gripper, sim_p, obj.sim_object, poses, workers)
    wall = time.perf_counter() - t0
    # timing goes to stderr, never into the (deterministic) report
    print(
        f"simulated {len(idx)} grasps in {wall:.1f} s ({int(batch.steps.sum())} steps, {workers} worker(s))",
        file=sys.stderr,
    )
    clearance = open_gripper_clearance(obj.mesh, poses, gripper)
    report = agreement_report(
        grasps.labels[idx],
        batch,
        clearance,
        sim_params_hash(gripper, sim_p),
        grasps.closing_angular[idx],
    )
    report["object"] = {
        "file": grasps.object_file,
        "scale": grasps.scale,
        "density": grasps.density,
        "n_parts": len(obj.sim_object.parts),
        **obj.mass_check,
    }
    report["subset"] = {"limit": limit, "seed": subset_seed, "n_total": len(grasps)}
    if jitter is not None:
        moved = simulate(
            gripper, sim_p, obj.sim_object, jitter_poses(poses, *jitter, seed=subset_seed), workers
        )
        report["jitter"] = jitter_report(
            grasps.labels[idx], batch, moved, *jitter, seed=subset_seed
        )
    return report
