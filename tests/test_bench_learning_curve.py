"""The learning-curve bench's object subsets: seeded, nested, and links to the real shards."""

from __future__ import annotations

from experiments.learning_curve import link_shards, object_order

from opengraspgen.shards import shard_name


def test_object_order_is_seeded_and_independent_of_the_listing_order():
    ids = [f"obj_{i:02d}" for i in range(20)]
    a = object_order(ids, seed=0)
    assert sorted(a) == ids
    assert object_order(list(reversed(ids)), seed=0) == a  # the first n are the same subset
    assert object_order(ids, seed=1) != a


def test_link_shards_links_exactly_the_chosen_objects(tmp_path):
    shards = tmp_path / "shards"
    shards.mkdir()
    for i in ("a", "b", "c"):
        (shards / shard_name(i)).write_bytes(i.encode())
    out = link_shards(shards, ["c", "a"], tmp_path / "run" / "shards")
    assert sorted(p.name for p in out.iterdir()) == sorted([shard_name("a"), shard_name("c")])
    assert (out / shard_name("c")).read_bytes() == b"c"
