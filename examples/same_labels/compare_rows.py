"""Do two folders of label shards hold the same rows? (metadata aside)

A change to the labeller's code, or to the shard format, changes every shard's resume key and
so its bytes, even when not one label moved. This compares the rows themselves: the sha256 of
every value of every column (`opengraspgen.shards.rows_digest`, NaN equal to NaN), shard by
shard, and prints the metadata keys that differ in the first shard.

    python examples/same_labels/compare_rows.py OLD_SHARDS NEW_SHARDS

Old shards are read with pyarrow directly, so shards of an older schema version compare too.
Exit 0 when every shard of OLD has a twin in NEW with the same rows, 1 otherwise.
"""

from __future__ import annotations

import sys
from pathlib import Path

import pyarrow.parquet as pq

from opengraspgen.shards import rows_digest

PREFIX = b"opengraspgen."


def _meta(path: Path) -> dict[bytes, bytes]:
    return {
        k: v for k, v in (pq.read_metadata(path).metadata or {}).items() if k.startswith(PREFIX)
    }


def main(old: Path, new: Path) -> int:
    names = sorted(p.name for p in old.glob("*.parquet") if not p.name.startswith("."))
    differ = [
        n
        for n in names
        if not (new / n).is_file()
        or rows_digest(pq.read_table(old / n).replace_schema_metadata(None))
        != rows_digest(pq.read_table(new / n).replace_schema_metadata(None))
    ]
    if names and (new / names[0]).is_file():
        a, b = _meta(old / names[0]), _meta(new / names[0])
        for k in sorted(set(a) | set(b)):
            if a.get(k) != b.get(k):
                print(f"{names[0]}: metadata {k.decode()}: {a.get(k)!r} -> {b.get(k)!r}")
    for n in differ:
        print(f"{n}: rows differ (or missing in {new})")
    print(f"{len(names) - len(differ)} of {len(names)} shards hold the same rows")
    return 1 if differ or not names else 0


if __name__ == "__main__":
    if len(sys.argv) != 3:
        print(__doc__)
        raise SystemExit(2)
    raise SystemExit(main(Path(sys.argv[1]), Path(sys.argv[2])))
