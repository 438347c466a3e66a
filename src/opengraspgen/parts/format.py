"""The convex-parts file written by the `decompose` stage: one `.npz` per object.

Layout (a plain, uncompressed `.npz`, readable with `numpy.load` without this package):

- `vertices`       (V, 3) float64  all parts' vertices, concatenated, mesh frame, metres
- `faces`          (F, 3) int32    triangle indices, local to each part (0-based per part)
- `vertex_offsets` (P+1,) int64    part i owns vertices[vertex_offsets[i]:vertex_offsets[i+1]]
- `face_offsets`   (P+1,) int64    part i owns faces[face_offsets[i]:face_offsets[i+1]]
- `meta`           (n,)   uint8    UTF-8 JSON (sorted keys): method, reason, quality metrics
- `format_version` ()     int64

The zip is written here, entry by entry, with a fixed date, order and permissions, so that the
bytes depend only on the parts: not on the clock (`ZipFile.writestr(name, ...)` stamps "now"),
the umask, or how a numpy version happens to call `zipfile`.
"""

from __future__ import annotations

import io
import json
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from opengraspgen.io import write_bytes

PARTS_FORMAT_VERSION = 1
PARTS_DIRNAME = "parts"
_ZIP_DATE = (1980, 1, 1, 0, 0, 0)  # the earliest date a zip entry can hold: fixed, not "now"
_KEYS = ("vertices", "faces", "vertex_offsets", "face_offsets", "meta", "format_version")

Part = tuple[np.ndarray, np.ndarray]  # (V (n, 3) float64, F (m, 3) int32)


class PartsError(ValueError):
    """A parts file is missing or malformed; the message names the file."""


@dataclass(frozen=True)
class PartsFile:
    parts: list[Part]
    meta: dict[str, Any]


def parts_path(parts_dir: str | Path, object_id: str) -> Path:
    return Path(parts_dir) / f"{object_id}.npz"


def parts_to_bytes(parts: list[Part], meta: dict[str, Any]) -> bytes:
    """Serialise parts + meta to the `.npz` bytes described above (deterministic)."""
    verts = [np.asarray(v, dtype=np.float64).reshape(-1, 3) for v, _ in parts]
    faces = [np.asarray(f, dtype=np.int32).reshape(-1, 3) for _, f in parts]
    arrays = {
        "vertices": np.concatenate(verts) if verts else np.zeros((0, 3), np.float64),
        "faces": np.concatenate(faces) if faces else np.zeros((0, 3), np.int32),
        "vertex_offsets": np.cumsum([0] + [len(v) for v in verts], dtype=np.int64),
        "face_offsets": np.cumsum([0] + [len(f) for f in faces], dtype=np.int64),
        "meta": np.frombuffer(json.dumps(meta, sort_keys=True).encode(), dtype=np.uint8),
        "format_version": np.array(PARTS_FORMAT_VERSION, dtype=np.int64),
    }
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_STORED) as zf:
        for key in _KEYS:
            entry = io.BytesIO()
            np.lib.format.write_array(entry, arrays[key], allow_pickle=False)
            info = zipfile.ZipInfo(f"{key}.npy", date_time=_ZIP_DATE)
            info.external_attr = 0o644 << 16  # fixed permissions, not the umask of the writer
            zf.writestr(info, entry.getvalue())
    return buf.getvalue()


def write_parts(path: str | Path, parts: list[Part], meta: dict[str, Any]) -> None:
    write_bytes(path, parts_to_bytes(parts, meta))


def read_parts(path: str | Path) -> PartsFile:
    """Read and validate a parts file; any problem raises PartsError naming the file."""
    path = Path(path)
    if not path.is_file():
        raise PartsError(f"{path}: parts file not found (run the decompose stage first)")
    try:
        with np.load(path, allow_pickle=False) as z:
            missing = [k for k in _KEYS if k not in z.files]
            if missing:
                raise PartsError(f"{path}: corrupt parts file, missing {missing} (rerun decompose)")
            arr = {k: z[k] for k in _KEYS}
    except PartsError:
        raise
    except Exception as e:  # noqa: BLE001 - zipfile.BadZipFile, ValueError, OSError, EOFError, ...
        why = f"{type(e).__name__}: {e}"
        raise PartsError(f"{path}: corrupt parts file ({why}); rerun decompose") from None
    return PartsFile(parts=_split_parts(path, arr), meta=_decode_meta(path, arr["meta"]))


def _split_parts(path: Path, arr: dict[str, np.ndarray]) -> list[Part]:
    def bad(why: str) -> PartsError:
        return PartsError(f"{path}: corrupt parts file ({why}); rerun decompose")

    if int(arr["format_version"]) != PARTS_FORMAT_VERSION:
        raise bad(f"format_version {int(arr['format_version'])} != {PARTS_FORMAT_VERSION}")
    v, f = arr["vertices"], arr["faces"]
    vo, fo = arr["vertex_offsets"], arr["face_offsets"]
    if v.ndim != 2 or v.shape[1] != 3 or v.dtype != np.float64 or not np.isfinite(v).all():
        raise bad("vertices must be finite float64 (V, 3)")
    if f.ndim != 2 or f.shape[1] != 3 or f.dtype != np.int32:
        raise bad("faces must be int32 (F, 3)")
    if vo.ndim != 1 or vo.shape != fo.shape or len(vo) < 1:
        raise bad("offset arrays have inconsistent shapes")
    if vo[0] != 0 or fo[0] != 0 or vo[-1] != len(v) or fo[-1] != len(f):
        raise bad("offsets do not span the vertex/face arrays")
    if (np.diff(vo) < 4).any() or (np.diff(fo) < 4).any():  # a solid needs >= 4 of each
        raise bad("a part has fewer than 4 vertices or faces")
    parts = []
    for i in range(len(vo) - 1):
        pv, pf = v[vo[i] : vo[i + 1]], f[fo[i] : fo[i + 1]]
        if pf.min() < 0 or pf.max() >= len(pv):
            raise bad(f"part {i} has a face index out of range")
        parts.append((pv, pf))
    return parts


def _decode_meta(path: Path, raw: np.ndarray) -> dict[str, Any]:
    try:
        meta = json.loads(raw.astype(np.uint8).tobytes().decode())
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        why = f"meta is not JSON: {e}"
        raise PartsError(f"{path}: corrupt parts file ({why}); rerun decompose") from None
    if not isinstance(meta, dict):
        raise PartsError(f"{path}: corrupt parts file (meta is not a mapping); rerun decompose")
    return meta


def load_parts(decompose_dir: str | Path, object_id: str) -> list[Part]:
    """One object's convex parts from the decompose stage's output folder (the `<out>` holding
    `parts/<id>.npz`). A missing or corrupt file raises PartsError naming the file."""
    return read_parts(parts_path(Path(decompose_dir) / PARTS_DIRNAME, object_id)).parts
