"""The one grasp-shard schema: Parquet files of labelled (or generated) grasps.

A shard holds the grasps of ONE object. Columns (see `SCHEMA`):

| column | type | meaning |
|---|---|---|
| object_id | string | id from the objects manifest |
| grasp_index | int32 | 0..n-1 within the object, the order the sampler/generator produced |
| pose | fixed_size_list<float64>[16] | gripper base frame in the object mesh frame, 4x4 row-major |
| label | bool | True iff outcome == held |
| outcome | int8 | `opengraspgen.outcomes.Outcome` code; names in the file metadata; -1 = not simulated (generated grasps before `resimulate`) |
| object_motion_during_closing_linear / _angular | float64 | object motion relative to the hand while closing (m, rad) |
| object_motion_during_shaking_linear / _angular | float64 | ... while shaking; NaN if the trial never got there |
| initial_penetration | float64 | penetration of the open gripper into the convex parts at t = 0 (m) |
| clearance | float64 | open-gripper distance to the exact mesh (m, < 0 = penetration; NaN if unknown) |
| source | string | "offline", "on_generator" or "imported" |
| score | float32 (nullable) | generator/discriminator score where there is one |

File metadata (Parquet key-value): `opengraspgen.schema_version`, `gripper`, `sim_params_hash`,
`code_version`, `libraries` (JSON: the versions of the libraries that shape the rows, see
`opengraspgen.provenance`), `outcome_names` (JSON), `pose_layout`, `rows_sha256` (a checksum of
the rows, verified at every read: a shard overwritten mid-file with its footer intact is refused,
not kept), plus any `extra` keys a stage adds (e.g. the resume key), and `meta_sha256`, a checksum
of every other metadata key and value, also verified at every read (a flipped byte in the footer
is refused, not read back as another gripper or another simulator). Files are written atomically and deterministically
(same rows + metadata => same bytes). Readable without this package by pandas, polars and DuckDB.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from opengraspgen import __version__
from opengraspgen.io import atomic_path
from opengraspgen.outcomes import OUTCOME_NAMES
from opengraspgen.provenance import LABEL_LIBRARIES, library_versions

SCHEMA_VERSION = "3"  # 2: libraries + rows_sha256 in the metadata; 3: meta_sha256
SHARD_SUFFIX = ".parquet"
SHARD_FILES = (
    "*" + SHARD_SUFFIX,
)  # what a shard-writing stage owns in its folder (opengraspgen.io.claim_dir)
SOURCES = ("offline", "on_generator", "imported")
POSE_LAYOUT = "4x4 row-major: gripper base frame in the object mesh frame (metres)"

MOTION_COLUMNS = (
    "object_motion_during_closing_linear",
    "object_motion_during_closing_angular",
    "object_motion_during_shaking_linear",
    "object_motion_during_shaking_angular",
)

SCHEMA = pa.schema(
    [
        pa.field("object_id", pa.string(), nullable=False),
        pa.field("grasp_index", pa.int32(), nullable=False),
        pa.field("pose", pa.list_(pa.float64(), 16), nullable=False),
        pa.field("label", pa.bool_(), nullable=False),
        pa.field("outcome", pa.int8(), nullable=False),
        *[pa.field(c, pa.float64(), nullable=False) for c in MOTION_COLUMNS],
        pa.field("initial_penetration", pa.float64(), nullable=False),
        pa.field("clearance", pa.float64(), nullable=False),
        pa.field("source", pa.string(), nullable=False),
        pa.field("score", pa.float32(), nullable=True),
    ]
)
_META_PREFIX = "opengraspgen."
META_HASH_KEY = "meta_sha256"
NOT_SIMULATED = -1  # outcome of a generated grasp that has not been simulated yet (label False)


class ShardError(ValueError):
    """A shard file is missing, truncated, corrupt or has the wrong schema; names the file."""


def shard_name(object_id: str) -> str:
    """The one shard-name formatter: one shard per object."""
    if not object_id or "/" in object_id or object_id.startswith("."):
        raise ValueError(f"object id {object_id!r} is not a safe file name")
    return object_id + SHARD_SUFFIX


def object_id_of(path: str | Path) -> str:
    """The object id a shard file is named after (the inverse of `shard_name`)."""
    name = Path(path).name
    if not name.endswith(SHARD_SUFFIX):
        raise ValueError(f"{path}: not a shard file (expected a name ending in {SHARD_SUFFIX})")
    return name[: -len(SHARD_SUFFIX)]


def list_shards(folder: str | Path) -> list[Path]:
    """Sorted shard paths in a folder (temp files excluded)."""
    folder = Path(folder)
    if not folder.is_dir():
        raise ShardError(f"{folder}: shard folder not found")
    return sorted(
        p for p in folder.iterdir() if p.suffix == SHARD_SUFFIX and not p.name.startswith(".")
    )


def libraries_json(names: tuple[str, ...] = LABEL_LIBRARIES) -> str:
    """The `libraries` metadata value: the versions that shaped the rows (default: labelling's)."""
    return json.dumps(library_versions(names), sort_keys=True)


@dataclass(frozen=True)
class ShardMeta:
    gripper: str
    sim_params_hash: str
    code_version: str = __version__
    extra: tuple[tuple[str, str], ...] = ()  # stage-specific keys, e.g. ("sampler_hash", "...")
    libraries: str = field(default_factory=libraries_json)  # JSON {distribution: version}
    rows_sha256: str = ""  # filled in by write_shard; checked by read_shard

    def to_kv(self) -> dict[bytes, bytes]:
        """The Parquet key-value metadata, `meta_sha256` (over all the others) included."""
        kv = {
            "schema_version": SCHEMA_VERSION,
            "gripper": self.gripper,
            "sim_params_hash": self.sim_params_hash,
            "code_version": self.code_version,
            "libraries": self.libraries,
            "outcome_names": json.dumps(OUTCOME_NAMES, sort_keys=True),
            "pose_layout": POSE_LAYOUT,
            "rows_sha256": self.rows_sha256,
        }
        for k, v in sorted(self.extra):
            kv[k] = v
        out = {(_META_PREFIX + k).encode(): v.encode() for k, v in kv.items()}
        out[(_META_PREFIX + META_HASH_KEY).encode()] = meta_digest(out).encode()
        return out

    @classmethod
    def from_kv(cls, kv: dict[bytes, bytes], where: str) -> ShardMeta:
        ours = {k: v for k, v in kv.items() if k.startswith(_META_PREFIX.encode())}
        try:
            d = {k.decode()[len(_META_PREFIX) :]: v.decode() for k, v in ours.items()}
        except UnicodeDecodeError:
            raise ShardError(
                f"{where}: shard metadata is not valid text (corrupt footer)"
            ) from None
        if d.get("schema_version") != SCHEMA_VERSION:
            raise ShardError(
                f"{where}: shard schema version {d.get('schema_version')!r}, expected {SCHEMA_VERSION!r}"
            )
        stored = ours.pop((_META_PREFIX + META_HASH_KEY).encode(), b"").decode()
        if stored != meta_digest(ours):
            raise ShardError(
                f"{where}: shard metadata does not match its checksum ({META_HASH_KEY}): "
                "corrupt or edited footer"
            )
        fixed = {
            META_HASH_KEY,
            "schema_version",
            "gripper",
            "sim_params_hash",
            "code_version",
            "outcome_names",
            "pose_layout",
            "libraries",
            "rows_sha256",
        }
        missing = sorted(
            {"gripper", "sim_params_hash", "code_version", "libraries", "rows_sha256"} - set(d)
        )
        if missing:
            raise ShardError(f"{where}: shard metadata lacks {missing}")
        extra = tuple(sorted((k, v) for k, v in d.items() if k not in fixed))
        return cls(
            d["gripper"],
            d["sim_params_hash"],
            d["code_version"],
            extra,
            d["libraries"],
            d["rows_sha256"],
        )

    def library_versions(self) -> dict[str, str]:
        return json.loads(self.libraries)

    def get(self, key: str, default: str | None = None) -> str | None:
        return dict(self.extra).get(key, default)


def meta_digest(kv: dict[bytes, bytes]) -> str:
    """sha256 of metadata key-value pairs (sorted by key), META_HASH_KEY itself left out."""
    h = hashlib.sha256()
    skip = (_META_PREFIX + META_HASH_KEY).encode()
    for k, v in sorted(kv.items()):
        if k != skip:
            h.update(len(k).to_bytes(8, "little") + k + len(v).to_bytes(8, "little") + v)
    return h.hexdigest()


def make_table(
    object_id: str,
    poses: np.ndarray,
    outcome: np.ndarray,
    motion: dict[str, np.ndarray],
    initial_penetration: np.ndarray,
    clearance: np.ndarray,
    source: str,
    score: np.ndarray | None = None,
    grasp_index: np.ndarray | None = None,
) -> pa.Table:
    """Build a validated shard table from arrays (poses (N,4,4), everything else (N,))."""
    poses = np.asarray(poses, dtype=np.float64)
    n = len(poses)
    if poses.shape != (n, 4, 4):
        raise ValueError(f"poses must be (N,4,4), got {poses.shape}")
    if source not in SOURCES:
        raise ValueError(f"source must be one of {SOURCES}, got {source!r}")
    outcome = np.asarray(outcome, dtype=np.int8)
    idx = (
        np.arange(n, dtype=np.int32)
        if grasp_index is None
        else np.asarray(grasp_index, dtype=np.int32)
    )
    cols = {
        "object_id": pa.array([object_id] * n, pa.string()),
        "grasp_index": pa.array(idx, pa.int32()),
        "pose": pa.FixedSizeListArray.from_arrays(pa.array(poses.reshape(-1), pa.float64()), 16),
        "label": pa.array(outcome == 0, pa.bool_()),
        "outcome": pa.array(outcome, pa.int8()),
        **{
            c: pa.array(np.asarray(motion[c], dtype=np.float64), pa.float64())
            for c in MOTION_COLUMNS
        },
        "initial_penetration": pa.array(np.asarray(initial_penetration, np.float64), pa.float64()),
        "clearance": pa.array(np.asarray(clearance, np.float64), pa.float64()),
        "source": pa.array([source] * n, pa.string()),
        "score": pa.array(
            [None] * n if score is None else np.asarray(score, np.float32), pa.float32()
        ),
    }
    return pa.table(cols, schema=SCHEMA)


def rows_digest(table: pa.Table) -> str:
    """sha256 of a shard table's values, column by column in schema order (independent of how
    the table is chunked, so the written and the read-back table give the same digest)."""
    h = hashlib.sha256()
    for name in SCHEMA.names:
        col = table.column(name).combine_chunks()
        h.update(name.encode() + b"\0")
        if name == "pose":
            h.update(np.ascontiguousarray(col.flatten().to_numpy(), "<f8").tobytes())
        elif pa.types.is_string(col.type):
            h.update("\0".join(col.to_pylist()).encode())
        else:
            h.update(col.is_null().to_numpy(zero_copy_only=False).tobytes())
            filled = col.fill_null(0) if col.null_count else col
            h.update(np.ascontiguousarray(filled.to_numpy(zero_copy_only=False)).tobytes())
    return h.hexdigest()


def write_shard(path: str | Path, table: pa.Table, meta: ShardMeta) -> Path:
    """Validate and write one shard atomically and deterministically."""
    path = Path(path)
    if not table.schema.equals(SCHEMA):
        raise ShardError(f"{path}: table schema does not match the shard schema")
    meta = dataclasses.replace(meta, rows_sha256=rows_digest(table))
    table = table.replace_schema_metadata(meta.to_kv())
    with atomic_path(path) as tmp:
        # Fixed writer options: same rows => same bytes (no timestamps in Parquet files).
        pq.write_table(table, tmp, compression="zstd", compression_level=3, write_statistics=True)
    return path


# What pyarrow raises on a damaged file: ArrowInvalid, ArrowNotImplementedError ("Integers with
# more than 64 bits not implemented" from a flipped footer byte), OSError, and thrift's errors.
_UNREADABLE = (pa.ArrowException, OSError, ValueError, EOFError, OverflowError, IndexError)


def _unreadable(e: BaseException) -> str:
    first = (str(e).strip().splitlines() or [type(e).__name__])[0]
    return f"not a readable Parquet shard (truncated or corrupt?): {first}"


def read_shard_meta(path: str | Path) -> ShardMeta:
    path = Path(path)
    try:
        md = pq.read_metadata(path)
    except FileNotFoundError:
        raise ShardError(f"{path}: shard not found") from None
    except _UNREADABLE as e:  # pyarrow raises several kinds on a damaged footer
        raise ShardError(f"{path}: {_unreadable(e)}") from None
    return ShardMeta.from_kv(md.metadata or {}, str(path))


def read_shard(path: str | Path) -> tuple[pa.Table, ShardMeta]:
    """Read and validate one shard: schema, metadata, and basic value checks."""
    path = Path(path)
    meta = read_shard_meta(path)
    try:
        table = pq.read_table(path)
    except _UNREADABLE as e:
        raise ShardError(f"{path}: {_unreadable(e)}") from None
    table = table.replace_schema_metadata(None)
    if not table.schema.equals(SCHEMA):
        raise ShardError(
            f"{path}: columns {table.schema.names} do not match the shard schema {SCHEMA.names}"
        )
    outcome = table.column("outcome").to_numpy()
    if len(outcome) and (outcome.min() < NOT_SIMULATED or outcome.max() >= len(OUTCOME_NAMES)):
        raise ShardError(f"{path}: outcome codes outside {NOT_SIMULATED}..{len(OUTCOME_NAMES) - 1}")
    if not np.array_equal(table.column("label").to_numpy(zero_copy_only=False), outcome == 0):
        raise ShardError(f"{path}: label column disagrees with outcome == held")
    if rows_digest(table) != meta.rows_sha256:
        raise ShardError(
            f"{path}: rows do not match the checksum in the file's metadata (overwritten or corrupt)"
        )
    return table, meta


def read_shards(folder: str | Path) -> tuple[pa.Table, list[ShardMeta]]:
    """All shards of a folder, concatenated in sorted file order."""
    paths = list_shards(folder)
    if not paths:
        raise ShardError(f"{folder}: no shards found")
    tables, metas = zip(*(read_shard(p) for p in paths))
    return pa.concat_tables(tables), list(metas)


def poses_of(table: pa.Table) -> np.ndarray:
    """(N, 4, 4) float64 poses of a shard table."""
    flat = table.column("pose").combine_chunks().flatten().to_numpy()
    return flat.reshape(-1, 4, 4)
