"""Small I/O helpers shared by every stage: atomic writes, deterministic JSON, seeds."""

from __future__ import annotations

import contextlib
import errno
import fnmatch
import glob
import hashlib
import json
import math
import os
import shutil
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
    except OSError as e:
        if e.filename is not None or e.errno is None:
            raise
        # A writer that names no file (pyarrow: "Error writing bytes to file"): name it here.
        raise OSError(e.errno, os.strerror(e.errno), str(final)) from e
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


# Errors of the machine, not of one input: a per-object catch re-raises them, so the run stops
# (exit 1, finished objects kept for the resume) instead of counting the object as failed and
# ending "successfully" with the disk full.
ENVIRONMENT_ERRNOS = frozenset({errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EIO})


def is_environment_error(e: BaseException) -> bool:
    """True for a full disk or quota, a read-only file system, an I/O error."""
    return isinstance(e, OSError) and e.errno in ENVIRONMENT_ERRNOS


OWNER_FILE = ".opengraspgen-owner"  # in a stage's output folder: the name of the stage that owns it


class OutputDirError(ValueError):
    """An output folder holds something its stage did not write (or is not a folder)."""


def _is_temp(rel: str) -> bool:
    name = rel.rsplit("/", 1)[-1]
    return name.startswith(".") and name.endswith(".tmp")  # atomic_path's leftovers


def check_dir(path: str | Path, stage: str, owns: tuple[str, ...]) -> Path:
    """Refuse `path` as `stage`'s output folder unless nothing there can be lost; touch nothing.

    `owns` are the globs (relative, POSIX, fnmatch) of every file the stage writes there. A missing
    or empty folder is fine. An existing folder with anything in it is accepted only if it carries
    `stage`'s mark (OWNER_FILE) and every file in it is one the stage writes (its own temp files
    included); otherwise OutputDirError names the folder and the first foreign entry. So `--out .`,
    a folder of a user's files, or one whose files merely look like the stage's (`my_scan.ply`,
    `my_experiment.parquet`) is refused: only a folder the stage marked as its own may be emptied.
    Stages call it before any work, so a refusal costs nothing."""
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise OutputDirError(f"{p}: is a file, expected an output folder")
    if p.is_dir():
        marker = p / OWNER_FILE
        owner = marker.read_text(errors="replace").strip() if marker.is_file() else None
        if owner is None and any(p.iterdir()):
            first = min(e.name for e in p.iterdir())
            raise OutputDirError(
                f"{p}: not empty and not marked as the {stage} stage's output folder (it holds "
                f"{first}); choose a new or empty folder (nothing was deleted)"
            )
        if owner is not None and owner != stage:
            raise OutputDirError(
                f"{p}: belongs to the stage {owner!r}, not {stage!r}; choose another folder"
            )
        _check_owned(p, stage, owns)
    return p


def claim_dir(path: str | Path, stage: str, owns: tuple[str, ...]) -> Path:
    """Make `path` the output folder of `stage` (check_dir's checks first, so a refused folder is
    untouched): created if missing and marked with OWNER_FILE."""
    p = check_dir(path, stage, owns)
    p.mkdir(parents=True, exist_ok=True)
    if not (p / OWNER_FILE).is_file():
        write_text(p / OWNER_FILE, stage + "\n")
    return p


def _check_owned(p: Path, stage: str, owns: tuple[str, ...]) -> None:
    """Every entry of `p` is a file `stage` writes (or its temp file): else OutputDirError."""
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


def _parents(glob: str) -> list[str]:
    parts = glob.split("/")[:-1]
    return ["/".join(parts[: i + 1]) for i in range(len(parts))]


def _delete_owned(p: Path) -> None:
    """Delete the files of a claimed folder (its mark last), then its emptied sub-folders."""
    for f in sorted(p.rglob("*"), reverse=True):  # files first, then emptied folders
        rel = f.relative_to(p).as_posix()
        if f.is_file() and rel != OWNER_FILE:
            f.unlink()
        elif f.is_dir() and not any(f.iterdir()):
            f.rmdir()


def reset_dir(path: str | Path, stage: str, owns: tuple[str, ...]) -> Path:
    """Claim `path` for `stage` (see claim_dir) and delete the files it wrote there before, so the
    stage rewrites its folder whole; nothing else is ever deleted. Prefer `replace_dir`, which
    keeps the old files until the new set is complete."""
    p = claim_dir(path, stage, owns)
    _delete_owned(p)
    return p


STAGING_PREFIX = ".staging-"  # a replace_dir staging folder: `.staging-<name>-<random>` beside it


@contextlib.contextmanager
def replace_dir(path: str | Path, stage: str, owns: tuple[str, ...]) -> Iterator[Path]:
    """Rewrite the output folder `path` of `stage` whole or not at all.

    Checks `path` first (check_dir) (nothing is touched when it is refused), then yields a
    new empty folder beside it (same file system). When the block succeeds, that folder, marked as
    `stage`'s, takes `path`'s place in two renames and the old files are deleted; when the block
    raises (a bad param found late, a full disk, Ctrl-C), the staging folder is removed and `path`
    is exactly as it was. So a failed run never costs the user the last good output."""
    final = check_dir(path, stage, owns)  # refuse before any work
    final.parent.mkdir(parents=True, exist_ok=True)
    _remove_leftovers(final, stage)
    staging = Path(tempfile.mkdtemp(prefix=f"{STAGING_PREFIX}{final.name}-", dir=final.parent))
    try:
        os.chmod(staging, 0o777 & ~_UMASK)  # mkdtemp makes 0700 folders; give the usual mode
        write_text(staging / OWNER_FILE, stage + "\n")
        yield staging
        _check_owned(staging, stage, owns)  # the stage wrote only what it declares it owns
        old = None
        if final.exists():
            check_dir(final, stage, owns)  # still ours (nothing foreign appeared meanwhile)
            old = Path(
                tempfile.mkdtemp(prefix=f"{STAGING_PREFIX}{final.name}-old-", dir=final.parent)
            )
            os.replace(final, old / final.name)
        try:
            os.replace(staging, final)
        except BaseException:
            if old is not None:
                os.replace(old / final.name, final)  # put the old set back
            raise
        if old is not None:
            shutil.rmtree(old)  # what check_dir has just accepted: the stage's own files
    finally:
        if staging.exists():
            shutil.rmtree(staging)


def _remove_leftovers(final: Path, stage: str) -> None:
    """Delete the staging folders a killed run of `stage` left beside `final` (a partial set,
    marked at its top). A `-old-` folder is kept: its mark lies one level down, and after a
    crash between replace_dir's two renames it holds the last good output."""
    for leftover in sorted(final.parent.glob(glob.escape(f"{STAGING_PREFIX}{final.name}-") + "*")):
        marker = leftover / OWNER_FILE
        if marker.is_file() and marker.read_text(errors="replace").strip() == stage:
            shutil.rmtree(leftover)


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
