"""Small I/O helpers shared by every stage: atomic writes, deterministic JSON, seeds."""

from __future__ import annotations

import contextlib
import fnmatch
import hashlib
import json
import math
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

_UMASK = os.umask(0)
os.umask(_UMASK)


@contextlib.contextmanager
def atomic_path(final: str | Path) -> Iterator[Path]:
    """Yield a temp path next to `final`; rename it onto `final` only if the block succeeds.

    An interrupted write never leaves a file under the final name."""
    final = Path(final)
    final.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{final.name}.", suffix=".tmp", dir=final.parent)
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        yield tmp_path
        os.chmod(tmp_path, 0o666 & ~_UMASK)  # mkstemp makes 0600 files; give the usual mode
        os.replace(tmp_path, final)
    finally:
        if tmp_path.exists():
            tmp_path.unlink()


def write_json(path: str | Path, obj: Any) -> None:
    """Deterministic JSON (sorted keys, fixed indent, trailing newline), written atomically."""
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(obj, indent=2, sort_keys=True, allow_nan=False) + "\n")


def write_bytes(path: str | Path, data: bytes) -> None:
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)


OWNER_FILE = ".opengraspgen-owner"  # in a stage's output folder: the name of the stage that owns it


class OutputDirError(ValueError):
    """An output folder holds something its stage did not write (or is not a folder)."""


def _is_temp(rel: str) -> bool:
    name = rel.rsplit("/", 1)[-1]
    return name.startswith(".") and name.endswith(".tmp")  # atomic_path's leftovers


def claim_dir(path: str | Path, stage: str, owns: tuple[str, ...]) -> Path:
    """Make `path` the output folder of `stage`, refusing anything it could lose.

    `owns` are the globs (relative, POSIX, fnmatch) of every file the stage writes there. The
    folder is created if missing and marked with OWNER_FILE. An existing folder is accepted only
    if every file in it is one the stage writes (its own temp files included) and it is not
    marked as another stage's; otherwise OutputDirError names the first foreign entry and nothing
    is touched. So `--out .` or a folder of a user's files is refused, never emptied."""
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise OutputDirError(f"{p}: is a file, expected an output folder")
    if p.is_dir():
        marker = p / OWNER_FILE
        if marker.is_file() and marker.read_text().strip() != stage:
            raise OutputDirError(
                f"{p}: belongs to the stage {marker.read_text().strip()!r}, not {stage!r}; choose another folder"
            )
        dirs = {d for g in owns for d in _parents(g)}
        for root, subdirs, files in os.walk(p):
            rel_root = Path(root).relative_to(p).as_posix()
            for name in sorted(subdirs):
                rel = name if rel_root == "." else f"{rel_root}/{name}"
                if rel not in dirs:
                    raise OutputDirError(
                        f"{p}: holds {rel}/, which the {stage} stage does not write; "
                        "move it away or choose another folder (nothing was deleted)"
                    )
            for name in sorted(files):
                rel = name if rel_root == "." else f"{rel_root}/{name}"
                if (
                    rel != OWNER_FILE
                    and not _is_temp(rel)
                    and not any(fnmatch.fnmatchcase(rel, g) for g in owns)
                ):
                    raise OutputDirError(
                        f"{p}: holds {rel}, which the {stage} stage does not write; "
                        "move it away or choose another folder (nothing was deleted)"
                    )
    p.mkdir(parents=True, exist_ok=True)
    if not (p / OWNER_FILE).is_file():
        write_text(p / OWNER_FILE, stage + "\n")
    return p


def _parents(glob: str) -> list[str]:
    parts = glob.split("/")[:-1]
    return ["/".join(parts[: i + 1]) for i in range(len(parts))]


def reset_dir(path: str | Path, stage: str, owns: tuple[str, ...]) -> Path:
    """Claim `path` for `stage` (see claim_dir) and delete the files it wrote there before, so the
    stage rewrites its folder whole; nothing else is ever deleted."""
    p = claim_dir(path, stage, owns)
    for f in sorted(p.rglob("*"), reverse=True):  # files first, then emptied folders
        rel = f.relative_to(p).as_posix()
        if f.is_file() and rel != OWNER_FILE:
            f.unlink()
        elif f.is_dir() and not any(f.iterdir()):
            f.rmdir()
    return p


def write_text(path: str | Path, text: str) -> None:
    with atomic_path(path) as tmp:
        tmp.write_text(text)


def derive_seed(base_seed: int, *keys: object) -> int:
    """A 63-bit seed from a base seed and keys (e.g. an object id): stable across runs/machines."""
    blob = "/".join([str(base_seed), *map(str, keys)]).encode()
    return int.from_bytes(hashlib.sha256(blob).digest()[:8], "little") >> 1


def file_sha256(path: str | Path, n: int = 16) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()[:n]


def finite_or_none(values: dict, digits: int = 6) -> dict:
    """Round float values; NaN/inf become None (JSON null: a metric undefined on this data)."""
    out = {}
    for k, v in values.items():
        if isinstance(v, float):
            out[k] = round(v, digits) if math.isfinite(v) else None
        else:
            out[k] = v
    return out
