import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest

from opengraspgen import se3
from opengraspgen.shards import (
    MOTION_COLUMNS,
    ShardError,
    ShardMeta,
    list_shards,
    make_table,
    poses_of,
    read_shard,
    read_shards,
    shard_name,
    write_shard,
)

META = ShardMeta("franka_panda", "abc123", extra=(("resume_key", "k1"),))


def _table(n=20, oid="obj-a", seed=0):
    rng = np.random.default_rng(seed)
    poses = se3.make_pose(se3.random_rotations(n, rng), rng.normal(size=(n, 3)) * 0.1)
    outcome = rng.integers(0, 6, size=n)
    motion = {c: rng.uniform(size=n) for c in MOTION_COLUMNS}
    return poses, make_table(
        oid, poses, outcome, motion, np.zeros(n), rng.uniform(size=n), "offline"
    )


def test_round_trip_and_metadata(tmp_path):
    poses, t = _table()
    p = write_shard(tmp_path / shard_name("obj-a"), t, META)
    back, meta = read_shard(p)
    np.testing.assert_array_equal(poses_of(back), poses)
    assert meta.get("resume_key") == "k1" and meta.sim_params_hash == "abc123"
    assert back.column("label").to_pylist() == [o == 0 for o in back.column("outcome").to_pylist()]


def test_deterministic_bytes(tmp_path):
    _, t = _table()
    a = write_shard(tmp_path / "a.parquet", t, META).read_bytes()
    b = write_shard(tmp_path / "b.parquet", t, META).read_bytes()
    assert a == b


def test_readable_without_the_package(tmp_path):
    poses, t = _table()
    p = write_shard(tmp_path / "x.parquet", t, META)
    df = pd.read_parquet(p)
    assert len(df) == 20 and np.allclose(np.stack(df["pose"].to_numpy()).reshape(-1, 4, 4), poses)
    kv = pq.read_metadata(p).metadata
    assert kv[b"opengraspgen.schema_version"] == b"3"
    import duckdb
    import polars as pl

    pf = pl.read_parquet(p)
    assert pf.height == 20 and np.allclose(np.stack(pf["pose"].to_numpy()).reshape(-1, 4, 4), poses)
    ((n_pos,),) = duckdb.sql(f"select sum(label::int) from '{p}'").fetchall()
    assert n_pos == int(np.sum(df["outcome"] == 0))


def test_truncated_and_corrupt_shards_name_the_file(tmp_path):
    _, t = _table()
    p = write_shard(tmp_path / "obj.parquet", t, META)
    data = p.read_bytes()
    p.write_bytes(data[: len(data) // 2])
    with pytest.raises(ShardError, match="obj.parquet"):
        read_shard(p)
    p.write_bytes(b"not parquet at all")
    with pytest.raises(ShardError, match="obj.parquet.*truncated or corrupt"):
        read_shards(tmp_path)


def test_wrong_schema_rejected(tmp_path):
    _, t = _table()
    p = tmp_path / "bad.parquet"
    pq.write_table(t.drop(["score"]).replace_schema_metadata(META.to_kv()), p)
    with pytest.raises(ShardError, match="bad.parquet: columns"):
        read_shard(p)


def test_listing_sorted_and_ignores_temp(tmp_path):
    for oid in ["b", "a", "c"]:
        write_shard(tmp_path / shard_name(oid), _table(oid=oid)[1], META)
    (tmp_path / ".a.parquet.123.tmp").write_bytes(b"partial")
    assert [p.name for p in list_shards(tmp_path)] == ["a.parquet", "b.parquet", "c.parquet"]
    table, metas = read_shards(tmp_path)
    assert table.num_rows == 60 and len(metas) == 3
