"""A user's folder of meshes (obj/stl/ply/glb/gltf/off), one object per file, with one scale.

Every regular, non-hidden file at the top of the folder becomes an object record, so a file in an
unsupported format shows up in the manifest as rejected instead of vanishing. Companion files that
belong to another file (OBJ materials, textures, glTF buffers) are skipped silently, and so is
`masses.csv`, the meshes' known masses (opengraspgen.objects.masses).
"""

from __future__ import annotations

import re
from collections import Counter
from pathlib import Path

from opengraspgen.config import ParamsError

COMPANION_SUFFIXES = (".mtl", ".png", ".jpg", ".jpeg", ".bmp", ".tga", ".bin")
MASSES_FILE = "masses.csv"  # the meshes' known masses (objects.masses), not a mesh


def safe_name(text: str) -> str:
    """Filesystem- and id-safe: anything outside [A-Za-z0-9._-] becomes '_'."""
    return re.sub(r"[^A-Za-z0-9._-]+", "_", text).strip("_") or "mesh"


def folder_entries(folder: str | Path) -> list[tuple[str, Path]]:
    """(object id, file) for each candidate file, sorted by id. Ids are `folder-<stem>`; files
    that share a stem (mug.obj, mug.stl) get the extension appended so no id collides."""
    root = Path(folder)
    if not root.is_dir():
        raise ParamsError(
            f"objects.folder.path: {root} is not a folder (set it to '' to disable the source)"
        )
    files = sorted(
        p
        for p in root.iterdir()
        if p.is_file()
        and not p.name.startswith(".")
        and p.suffix.lower() not in COMPANION_SUFFIXES
        and p.name != MASSES_FILE
    )
    stems = Counter(safe_name(p.stem) for p in files)
    out = []
    for p in files:
        stem = safe_name(p.stem)
        if stems[stem] > 1:
            stem = f"{stem}-{safe_name(p.suffix.lstrip('.').lower())}"
        out.append((f"folder-{stem}", p))
    # Last resort for names that differ only by case or by unsafe characters ("a b", "a_b").
    seen: Counter[str] = Counter()
    unique = []
    for oid, p in out:
        seen[oid] += 1
        unique.append((oid if seen[oid] == 1 else f"{oid}-{seen[oid]}", p))
    return sorted(unique)
