"""Would an older version of the labeller have written these very shards? (byte for byte)

A change to the labeller's code or to the shard format changes every shard's metadata (resume
key, `sim_params_hash`, schema version), so the `dvc.lock` hash of `data/label/shards` changes
even when no label moved. Run THIS script under the OLDER code: it plans the label stage with
that code (each object's resume key and metadata, nothing labelled), writes each NEW shard's rows
with that metadata, and prints the folder's hash as `dvc.lock` records it. Equal to the old
lock's hash = the new run's rows are the old run's rows, every byte.

    git worktree add --detach /tmp/old <old commit>
    cd /tmp/old && PYTHONPATH=/tmp/old/src:/tmp/old python /path/to/old_metadata.py \\
        --params /path/to/params.yaml --objects data/objects --parts data/decompose \\
        --shards data/label/shards --out /tmp/rebuilt    (paths of the new workspace)
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import shutil
from pathlib import Path

import pyarrow.parquet as pq

from opengraspgen.config import load_section
from opengraspgen.grippers import GripperParams
from opengraspgen.labels.label import LabelParams, plan_tasks
from opengraspgen.labels.sampler import SamplerParams
from opengraspgen.shards import SCHEMA, write_shard
from opengraspgen.sim import SimParams


def dvc_dir_md5(root: Path) -> str:
    """A folder's hash as dvc.lock records it (md5 of the sorted md5/relpath listing + '.dir')."""
    entries = []
    for folder, _, files in os.walk(root):
        for name in files:
            p = Path(folder) / name
            md5 = hashlib.md5(p.read_bytes()).hexdigest()
            entries.append({"md5": md5, "relpath": p.relative_to(root).as_posix()})
    entries.sort(key=lambda e: e["relpath"])
    return hashlib.md5(json.dumps(entries, sort_keys=True).encode()).hexdigest() + ".dir"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    for name in ("params", "objects", "parts", "shards", "out"):
        ap.add_argument(f"--{name}", type=Path, required=True)
    a = ap.parse_args()
    out = a.out / "shards"
    shutil.rmtree(out, ignore_errors=True)
    tasks, _done, skipped = plan_tasks(
        a.objects,
        a.parts,
        out,
        load_section(a.params, "gripper", GripperParams).load(),
        load_section(a.params, "sampler", SamplerParams),
        load_section(a.params, "sim", SimParams),
        load_section(a.params, "label", LabelParams),
    )
    for t in tasks:
        name = Path(t.out_path).name
        rows = pq.read_table(a.shards / name).replace_schema_metadata(None).cast(SCHEMA)
        write_shard(out / name, rows, t.meta)
    print(f"{len(tasks)} shards rewritten with the old metadata ({len(skipped)} skipped)")
    print(f"data/label/shards: md5 {dvc_dir_md5(out)}")


if __name__ == "__main__":
    main()
