"""Convex decomposition of object meshes with CoACD: time limit, fallbacks, cache, report.

MuJoCo collides every mesh geom as its convex hull, so a concave object (a mug, a bowl) must be
given to it as a set of convex parts; CoACD makes them. Its run time is heavy-tailed (minutes on
some meshes at its default setting), so each attempt runs in a child process that is killed at a
time limit; then a coarser setting is tried, then the mesh's convex hull. The method used, and
why, is recorded per object. Results are cached under the mesh file's bytes plus every parameter
that can change them, so a mesh is decomposed once.

`run_decompose` writes (the stage owns `<out>` and rewrites it whole):
- `<out>/parts/<id>.npz`: the convex parts (format: `opengraspgen.parts.format`), byte-deterministic;
- `<out>/report.json`: method, reason, part count and quality per object; deterministic.
It also returns the timings (wall seconds, cache hits), which vary run to run and so are kept
out of `<out>`: the stage writes them to a metrics file of their own.
"""

from __future__ import annotations

import multiprocessing as mp
import multiprocessing.connection
import statistics
import time
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
import trimesh

from opengraspgen.config import stable_hash, to_dict
from opengraspgen.executors import resolve_workers, run_tasks
from opengraspgen.io import (
    derive_seed,
    file_sha256,
    is_environment_error,
    replace_dir,
    write_bytes,
    write_json,
)
from opengraspgen.objects.manifest import read_manifest
from opengraspgen.parts.format import (
    PARTS_DIRNAME,
    Part,
    PartsError,
    parts_path,
    parts_to_bytes,
    read_parts,
)
from opengraspgen.provenance import DECOMPOSE_LIBRARIES, library_versions, provenance

# What the stage writes in its folder (opengraspgen.io.check_dir).
DECOMPOSE_FILES = ("report.json", f"{PARTS_DIRNAME}/*.npz")

REPORT_VERSION = 1
Method = Literal["coacd", "coacd_coarse", "convex_hull"]
METHODS: tuple[Method, ...] = ("coacd", "coacd_coarse", "convex_hull")
QUALITY_KEYS = (
    "hull_volume_ratio",
    "excess_volume_fraction",
    "excess_thickness_m",
    "missed_volume_fraction",
)


@dataclass(frozen=True)
class CoacdSetting:
    """One CoACD setting: the `coacd.run_coacd` arguments we set (the rest keep CoACD's)."""

    threshold: float  # concavity limit, as a fraction of the bounding-box diagonal
    max_convex_hull: int | None  # merge parts down to at most this many; None: no cap
    preprocess_mode: Literal["auto", "on", "off"]  # voxel remeshing ("auto": if not manifold)
    preprocess_resolution: int  # voxel grid resolution of that remeshing
    resolution: int  # surface samples used to measure concavity
    mcts_iterations: int  # Monte-Carlo tree-search iterations per cut
    mcts_nodes: int  # cut candidates per tree node
    mcts_max_depth: int  # search depth of the cut tree
    merge: bool  # merge adjacent parts while the result stays under `threshold`
    decimate: bool  # enforce `max_ch_vertex` (CoACD ignores the cap otherwise)
    max_ch_vertex: int  # vertex cap per part hull (only with `decimate`)
    seed: int  # CoACD's random seed: results are deterministic for a fixed seed

    def validate(self) -> None:
        if not 0.0 < self.threshold <= 1.0:
            raise ValueError(f"threshold must be in (0, 1], got {self.threshold}")
        if self.max_convex_hull is not None and self.max_convex_hull < 1:
            raise ValueError(f"max_convex_hull must be >= 1 or null, got {self.max_convex_hull}")
        for name in (
            "preprocess_resolution",
            "resolution",
            "mcts_iterations",
            "mcts_nodes",
            "mcts_max_depth",
        ):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        if self.max_ch_vertex < 4:
            raise ValueError(f"max_ch_vertex must be >= 4, got {self.max_ch_vertex}")
        if not 0 <= self.seed < 2**32:  # CoACD takes an unsigned 32-bit seed
            raise ValueError(f"seed must be in [0, 2^32), got {self.seed}")

    def coacd_kwargs(self) -> dict[str, Any]:
        kw = to_dict(self)
        kw["max_convex_hull"] = self.max_convex_hull or -1  # -1 is CoACD's "no cap"
        return kw


@dataclass(frozen=True)
class DecomposeParams:
    """params.yaml `decompose:` section."""

    coacd: CoacdSetting  # the setting tried first
    coarse: CoacdSetting  # tried when the first one fails or runs past its time limit
    time_limit_s: float  # s, wall-clock limit of the first attempt per mesh
    coarse_time_limit_s: float  # s, wall-clock limit of the coarse attempt
    min_part_volume: float  # m^3; smaller parts are dropped (slivers; MuJoCo rejects ~0 volume)
    quality_samples: int  # Monte-Carlo points for the excess / missed volume estimates
    workers: int  # meshes decomposed at once (one CoACD process each); 0: all cores

    def validate(self) -> None:
        if self.time_limit_s <= 0 or self.coarse_time_limit_s <= 0:
            raise ValueError("time_limit_s and coarse_time_limit_s must be > 0")
        if self.min_part_volume < 0:
            raise ValueError(f"min_part_volume must be >= 0, got {self.min_part_volume}")
        if self.quality_samples < 1:
            raise ValueError(f"quality_samples must be >= 1, got {self.quality_samples}")
        if self.workers < 0:
            raise ValueError(f"workers must be >= 0 (0: all cores), got {self.workers}")

    def result_hash(self) -> str:
        """Hash of every parameter that can change a decomposition or its metrics."""
        return stable_hash({k: v for k, v in to_dict(self).items() if k != "workers"})


class DecomposeError(RuntimeError):
    """A mesh could not be read or decomposed at all; the message names the file or reason."""


class CoacdFailure(RuntimeError):
    """One CoACD attempt crashed, returned nothing usable, or ran past its time limit."""


@dataclass(frozen=True)
class Decomposition:
    parts: list[Part]  # convex parts, mesh frame: (V (n,3) float64, F (m,3) int32)
    method: Method
    reason: str  # why the earlier methods were not used ("" when the first one worked)
    seconds: float  # wall time of all attempts, child-process start-up included
    cpu_seconds: float  # CPU time inside CoACD for the attempt kept (0 for the convex hull)
    hull_volume_ratio: float  # sum of part volumes / mesh volume; nan if the mesh has no volume


# --- one CoACD attempt in a child process ---------------------------------------------------


def _coacd_child(
    conn: Any, vertices: np.ndarray, faces: np.ndarray, kwargs: dict[str, Any]
) -> None:
    import coacd  # imported here: the parent process never loads CoACD's native library

    coacd.set_log_level("error")  # CoACD logs every cut to stdout otherwise
    try:
        cpu0 = time.process_time()
        raw = coacd.run_coacd(coacd.Mesh(vertices, faces), **kwargs)
        parts = [(np.asarray(v, np.float64), np.asarray(f, np.int32)) for v, f in raw]
        conn.send(("ok", (parts, time.process_time() - cpu0)))
    except Exception as e:  # noqa: BLE001 - sent to the parent, which records it
        conn.send(("error", f"{type(e).__name__}: {e}"))
    finally:
        conn.close()


def run_coacd_limited(
    mesh: trimesh.Trimesh, setting: CoacdSetting, time_limit_s: float
) -> tuple[list[Part], float]:
    """CoACD's raw parts for `mesh` and the CPU seconds it took (not inflated, unlike wall time,
    when other processes share the cores). Raises CoacdFailure on a crash or after `time_limit_s`.

    A child process is the only way to stop CoACD: it is native code that a thread cannot
    interrupt. "spawn" gives a clean child whatever threads the parent holds; the price is about
    a second of start-up per attempt (Python, numpy, trimesh)."""
    ctx = mp.get_context("spawn")
    recv, send = ctx.Pipe(duplex=False)
    v, f = np.asarray(mesh.vertices, np.float64), np.asarray(mesh.faces, np.int32)
    proc = ctx.Process(target=_coacd_child, args=(send, v, f, setting.coacd_kwargs()), daemon=True)
    proc.start()
    send.close()  # the child holds the only write end now
    try:
        # Wait on the process too: a child that dies before it can send leaves no EOF to see.
        if not mp.connection.wait([recv, proc.sentinel], timeout=time_limit_s):
            raise CoacdFailure(f"time limit {time_limit_s:g} s exceeded")
        if not recv.poll():
            proc.join()
            raise CoacdFailure(f"CoACD process died (exit code {proc.exitcode})")
        status, payload = recv.recv()
    except EOFError:
        proc.join()
        raise CoacdFailure(f"CoACD process died (exit code {proc.exitcode})") from None
    finally:
        if proc.is_alive():
            proc.kill()
        proc.join()
        recv.close()
    if status != "ok":
        raise CoacdFailure(f"CoACD raised {payload}")
    return payload


# --- parts and their quality ------------------------------------------------------------------


def convex_parts(raw: Iterable[tuple[np.ndarray, np.ndarray]], min_volume: float) -> list[Part]:
    """Re-hull each raw part with Qhull, so every stored part is a closed, outward-facing convex
    polytope (CoACD's own hulls can carry duplicate or coplanar points). Degenerate parts and
    parts of at most `min_volume` (m^3) are dropped."""
    parts = []
    for v, _ in raw:
        try:
            hull = trimesh.convex.convex_hull(np.asarray(v, np.float64))
        except Exception:  # noqa: BLE001, S112 - Qhull rejects flat or too-few-point parts: drop them
            continue
        if hull.is_volume and hull.volume > min_volume:
            parts.append((np.asarray(hull.vertices, np.float64), np.asarray(hull.faces, np.int32)))
    return parts


def parts_volume(parts: list[Part]) -> float:
    """Sum of the parts' volumes (overlaps counted twice), m^3."""
    return float(sum(trimesh.Trimesh(v, f, process=False).volume for v, f in parts))


def _hull_volume_ratio(mesh: trimesh.Trimesh, parts: list[Part]) -> float:
    return parts_volume(parts) / mesh.volume if mesh.is_volume else float("nan")


def _inside_convex(points: np.ndarray, v: np.ndarray, f: np.ndarray) -> np.ndarray:
    tri = v[f]  # (F, 3, 3)
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])  # outward, unnormalised (F, 3)
    offset = np.einsum("ij,ij->i", normal, tri[:, 0])  # (F,)
    return (points @ normal.T <= offset).all(axis=1)  # (N,)


def part_quality(
    mesh: trimesh.Trimesh, parts: list[Part], n_samples: int, seed: int
) -> dict[str, float | None]:
    """How well the parts' union matches the mesh (all None if the mesh is not a volume):

    - hull_volume_ratio: sum of part volumes / mesh volume (> 1 also counts overlaps);
    - excess_volume_fraction: volume inside some part but outside the mesh, / mesh volume
      (a hull bridging a thin curved wall: fingers there touch air in reality);
    - excess_thickness_m: that excess volume spread over the mesh area, m: how far the parts
      stand proud of the surface on average; comparable across thin- and thick-walled objects;
    - missed_volume_fraction: volume of the mesh no part covers, / mesh volume.
    The last three are Monte-Carlo estimates over the joint bounding box with a fixed seed."""
    if not mesh.is_volume or not parts:
        return dict.fromkeys(QUALITY_KEYS)
    allv = np.concatenate([mesh.vertices] + [v for v, _ in parts])
    lo, hi = allv.min(axis=0), allv.max(axis=0)
    points = np.random.default_rng(seed).uniform(lo, hi, size=(n_samples, 3))
    in_mesh = mesh.contains(points)
    in_parts = np.zeros(n_samples, dtype=bool)
    for v, f in parts:
        in_parts |= _inside_convex(points, v, f)
    per_point = float(np.prod(hi - lo)) / n_samples  # the volume each sample stands for, m^3
    excess = per_point * np.sum(in_parts & ~in_mesh)
    return {
        "hull_volume_ratio": _round(_hull_volume_ratio(mesh, parts)),
        "excess_volume_fraction": _round(excess / mesh.volume),
        "excess_thickness_m": _round(excess / mesh.area),
        "missed_volume_fraction": _round(per_point * np.sum(in_mesh & ~in_parts) / mesh.volume),
    }


def _quality_seed(params: DecomposeParams) -> int:
    return derive_seed(params.coacd.seed, "quality")


def _round(x: float) -> float:
    return round(float(x), 6)  # fixed precision: a readable report with stable bytes


# --- one mesh ---------------------------------------------------------------------------------


def decompose_mesh(mesh: trimesh.Trimesh, params: DecomposeParams) -> Decomposition:
    """Convex parts of `mesh`: CoACD, else CoACD at the coarse setting, else the convex hull.

    Raises DecomposeError only when even the convex hull is degenerate (a flat mesh)."""
    t0 = time.perf_counter()
    attempts: list[tuple[Method, CoacdSetting, float]] = [
        ("coacd", params.coacd, params.time_limit_s),
        ("coacd_coarse", params.coarse, params.coarse_time_limit_s),
    ]
    reasons: list[str] = []
    for method, setting, limit in attempts:
        try:
            raw, cpu = run_coacd_limited(mesh, setting, limit)
            parts = convex_parts(raw, params.min_part_volume)
            if not parts:
                raise CoacdFailure("CoACD returned no part with volume")
            return _decomposition(mesh, parts, method, reasons, t0, cpu)
        except CoacdFailure as e:
            reasons.append(f"{method}: {e}")
    parts = convex_parts([(mesh.vertices, mesh.faces)], 0.0)
    if not parts:
        reasons.append("convex_hull: the mesh's hull is degenerate (a flat mesh?)")
        raise DecomposeError("; ".join(reasons))
    return _decomposition(mesh, parts, "convex_hull", reasons, t0, 0.0)


def _decomposition(
    mesh: trimesh.Trimesh,
    parts: list[Part],
    method: Method,
    reasons: list[str],
    t0: float,
    cpu: float,
) -> Decomposition:
    wall = time.perf_counter() - t0
    ratio = _hull_volume_ratio(mesh, parts)
    return Decomposition(parts, method, "; ".join(reasons), wall, cpu, ratio)


def load_mesh(path: str | Path) -> trimesh.Trimesh:
    """A mesh file as one triangle mesh; a one-line error naming the file when it is not."""
    path = Path(path)
    if not path.is_file():
        raise DecomposeError(f"{path}: mesh file not found (rerun the objects stage)")
    try:
        mesh = trimesh.load_mesh(path)
    except Exception as e:  # noqa: BLE001 - trimesh raises many types on a bad file
        raise DecomposeError(f"{path}: cannot read the mesh ({type(e).__name__}: {e})") from None
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise DecomposeError(f"{path}: not a single non-empty triangle mesh")
    if not np.isfinite(mesh.vertices).all():
        raise DecomposeError(f"{path}: the mesh has non-finite vertices")
    return mesh


# --- the stage: cache, parallel map, report ----------------------------------------------------


def cache_key(mesh_sha256: str, params: DecomposeParams) -> str:
    """The mesh bytes + every parameter that can change the stored parts or their metrics + the
    code that decomposes a mesh (`provenance.code_digest`) + the versions of CoACD, trimesh and numpy (a cache hit
    must give what a fresh run would)."""
    code = provenance(decompose_task, DECOMPOSE_LIBRARIES)
    return f"{mesh_sha256[:32]}-{stable_hash([params.result_hash(), code])}"


@dataclass(frozen=True)
class DecomposeTask:
    id: str
    mesh_path: str
    cache_dir: str
    params: DecomposeParams


@dataclass(frozen=True)
class DecomposeResult:
    id: str
    data: bytes | None  # the parts file; None when the object failed
    entry: dict[str, Any]  # its report.json row
    seconds: float
    cache_hit: bool


def decompose_task(task: DecomposeTask) -> DecomposeResult:
    """One object, from the cache or computed (then cached). Runs in a worker process.

    Never raises: any failure becomes an error row, so one bad mesh never stops the run."""
    t0 = time.perf_counter()
    try:
        key = cache_key(file_sha256(task.mesh_path, n=64), task.params)
        cached = Path(task.cache_dir) / f"{key}.npz"
        hit = _cache_read(cached)
        data, meta = hit if hit is not None else _compute(task)
        if hit is None:
            write_bytes(cached, data)  # atomic: a killed run never leaves a half-written entry
        entry = {"id": task.id, **meta, "error": ""}
        return DecomposeResult(task.id, data, entry, time.perf_counter() - t0, hit is not None)
    except Exception as e:
        if is_environment_error(e):  # a full disk is not a bad object: stop the run
            raise
        entry = {
            "id": task.id,
            "method": None,
            "reason": "",
            "n_parts": 0,
            **dict.fromkeys(QUALITY_KEYS),
            "error": f"{type(e).__name__}: {e}",
        }
        return DecomposeResult(task.id, None, entry, time.perf_counter() - t0, False)


def _compute(task: DecomposeTask) -> tuple[bytes, dict[str, Any]]:
    mesh = load_mesh(task.mesh_path)
    dec = decompose_mesh(mesh, task.params)
    quality = part_quality(mesh, dec.parts, task.params.quality_samples, _quality_seed(task.params))
    meta = {"method": dec.method, "reason": dec.reason, "n_parts": len(dec.parts), **quality}
    return parts_to_bytes(dec.parts, meta), meta


def _cache_read(path: Path) -> tuple[bytes, dict[str, Any]] | None:
    """A cached parts file and its meta; None when absent or unreadable (then recomputed)."""
    if not path.is_file():
        return None
    try:
        meta = read_parts(path).meta
    except PartsError:
        return None
    return path.read_bytes(), meta


def run_decompose(
    *,
    objects_dir: str | Path,
    out_dir: str | Path,
    cache_dir: str | Path,
    params: DecomposeParams,
    progress: bool = True,
) -> tuple[dict[str, Any], dict[str, Any]]:
    """Decompose every "ok" object of the manifest into `<out>/parts/` and `<out>/report.json`.

    Returns (report, timings): the content of report.json and the run's wall seconds and cache
    hits per object (not deterministic, so not written under `out_dir`)."""
    objects_dir = Path(objects_dir)
    records = sorted((r for r in read_manifest(objects_dir) if r.ok), key=lambda r: r.id)
    tasks = [
        DecomposeTask(r.id, str(objects_dir / r.file), str(cache_dir), params) for r in records
    ]
    # The old folder stays whole until the new one is complete (a late failure loses nothing).
    with replace_dir(out_dir, "decompose", DECOMPOSE_FILES) as out:
        parts_dir = out / PARTS_DIRNAME
        parts_dir.mkdir()
        t0 = time.perf_counter()
        results: dict[str, DecomposeResult] = {}
        # Workers are spawned, non-daemonic processes, so each may start its CoACD child.
        workers = resolve_workers(params.workers)
        done = run_tasks(decompose_task, tasks, "local", workers, "decompose", progress=progress)
        for _, res in done:
            if res.data is not None:
                write_bytes(parts_path(parts_dir, res.id), res.data)
            results[res.id] = res
        ordered = [results[t.id] for t in tasks]
        report = _report(ordered, params)
        write_json(out / "report.json", report)
    return report, _timings(ordered, time.perf_counter() - t0)


def _median(xs: list[float]) -> float | None:
    return _round(statistics.median(xs)) if xs else None


def _present(rows: list[dict[str, Any]], key: str) -> list[float]:
    return [r[key] for r in rows if r[key] is not None]


def _report(results: list[DecomposeResult], params: DecomposeParams) -> dict[str, Any]:
    ok = [r.entry for r in results if not r.entry["error"]]
    return {
        "schema_version": REPORT_VERSION,
        "params_hash": params.result_hash(),
        "libraries": library_versions(DECOMPOSE_LIBRARIES),
        "objects": [r.entry for r in results],
        "summary": {
            "n_objects": len(results),
            "n_decomposed": len(ok),
            "n_errors": len(results) - len(ok),
            "methods": {m: sum(e["method"] == m for e in ok) for m in METHODS},
            "median_parts": _median([e["n_parts"] for e in ok]),
            "max_parts": max((e["n_parts"] for e in ok), default=None),
            "median_hull_volume_ratio": _median(_present(ok, "hull_volume_ratio")),
            "median_excess_thickness_m": _median(_present(ok, "excess_thickness_m")),
        },
    }


def _timings(results: list[DecomposeResult], wall: float) -> dict[str, Any]:
    seconds = [r.seconds for r in results]
    return {
        "objects": {
            r.id: {"seconds": round(r.seconds, 3), "cache_hit": r.cache_hit} for r in results
        },
        "summary": {
            "wall_seconds": round(wall, 3),
            "median_seconds": round(statistics.median(seconds), 3) if seconds else None,
            "cache_hits": sum(r.cache_hit for r in results),
        },
    }
