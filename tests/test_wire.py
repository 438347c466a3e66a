"""The wire bytes of GraspGen's grasp-server protocol: arrays exactly as msgpack-numpy lays them out
(pinned byte for byte), both key spellings read, and every malformed array map refused."""

from __future__ import annotations

import pickle

import msgpack
import numpy as np
import pytest

from opengraspgen.deploy.wire import WireError, packb, unpackb

# {"x": np.arange(6, dtype="<f4").reshape(2, 3)} as msgpack_numpy.patch() + msgpack.packb writes it
ARRAY_BYTES = bytes.fromhex(
    "81"
    "a178"  # map(1), str "x"
    "85"  # map(5): the array; keys are bin (use_bin_type=True)
    "c4026e64"
    "c3"  # b"nd": True
    "c40474797065"
    "a33c6634"  # b"type": str "<f4" (dtype.str)
    "c4046b696e64"
    "c400"  # b"kind": bin b""
    "c4057368617065"
    "920203"  # b"shape": array [2, 3]
    "c40464617461"
    "c418"  # b"data": bin(24), the C-order bytes:
    "00000000"
    "0000803f"
    "00000040"
    "00004040"
    "00008040"
    "0000a040"
)


def test_array_layout_is_msgpack_numpys_byte_for_byte():
    a = np.arange(6, dtype="<f4").reshape(2, 3)
    assert packb({"x": a}) == ARRAY_BYTES
    assert ARRAY_BYTES.endswith(a.tobytes())
    back = unpackb(ARRAY_BYTES)["x"]
    assert back.dtype == np.float32 and back.shape == (2, 3) and np.array_equal(back, a)
    raw = msgpack.unpackb(ARRAY_BYTES, raw=False)["x"]  # what a plain msgpack reader sees
    assert list(raw) == [b"nd", b"type", b"kind", b"shape", b"data"] and raw[b"nd"] is True
    assert raw[b"type"] == "<f4" and raw[b"kind"] == b"" and raw[b"shape"] == [2, 3]


def test_scalar_layout_and_a_fortran_array_goes_in_c_order():
    assert packb(np.float32(2.5)) == bytes.fromhex(
        "83c4026e64c2c40474797065a33c6634c40464617461c40400002040"
    )
    assert unpackb(packb(np.float32(2.5))) == np.float32(2.5)
    f = np.asfortranarray(np.arange(6, dtype="<i4").reshape(2, 3))
    assert packb(f) == packb(np.ascontiguousarray(f))


@pytest.mark.parametrize(
    "a",
    [
        np.zeros((0, 4, 4), np.float32),
        np.zeros((0,), np.float32),
        np.array(3.0),
        np.arange(5, dtype=">f8"),
        np.arange(12, dtype=np.int16).reshape(2, 3, 2),
        np.array([True, False]),
        np.eye(4, dtype=np.float64)[None],
    ],
)
@pytest.mark.parametrize("interruptible", [False, True], ids=["C", "pure-Python"])
def test_round_trip(a, interruptible):
    back = unpackb(packb({"a": a, "n": [a]}), interruptible=interruptible)
    for b in (back["a"], back["n"][0]):
        assert b.dtype == a.dtype and b.shape == a.shape and np.array_equal(b, a)
        assert not b.flags.writeable  # a view of the received bytes, as msgpack-numpy's


def test_str_keys_as_other_languages_write_them():
    m = {
        "nd": True,
        "type": "<f4",
        "kind": "",
        "shape": [2],
        "data": np.array([1, 2], "<f4").tobytes(),
    }
    assert np.array_equal(unpackb(msgpack.packb({"p": m}))["p"], [1, 2])
    assert (
        unpackb(msgpack.packb({"p": {"nd": False, "type": "<i8", "data": np.int64(7).tobytes()}}))[
            "p"
        ]
        == 7
    )


GOOD = {b"nd": True, b"type": "<f4", b"kind": b"", b"shape": [2, 3], b"data": bytes(24)}


@pytest.mark.parametrize(
    "change, match",
    [
        (
            {b"kind": b"O", b"type": "|O", b"data": pickle.dumps([1])},
            "numeric dtypes only",
        ),  # msgpack-numpy unpickles it
        ({b"kind": b"O"}, "kind"),
        ({b"kind": b"V", b"type": [["a", "<f4"]]}, "type must be a string"),
        ({b"type": "|V8"}, "numeric dtypes only"),
        ({b"type": "<U3"}, "numeric dtypes only"),
        ({b"type": "f4,f4"}, "numeric dtypes only"),
        ({b"type": "not a dtype"}, "not a NumPy dtype"),
        ({b"shape": [100_000_000, 3]}, "needs 1200000000 bytes, got 24"),  # 10^8 points claimed
        ({b"shape": [-2, -3]}, "non-negative"),
        ({b"shape": "2,3"}, "shape must be a list"),
        ({b"data": "text"}, "data must be bytes"),
        ({b"nd": 1}, "true or false"),
    ],
)
@pytest.mark.parametrize("interruptible", [False, True], ids=["C", "pure-Python"])
def test_malformed_array_maps_are_refused(change, match, interruptible):
    bad = {**GOOD, **change}
    with pytest.raises(WireError, match=match):
        unpackb(msgpack.packb({"point_cloud": bad}, use_bin_type=True), interruptible)


@pytest.mark.parametrize(
    "raw",
    [
        b"",
        b"\xc1",
        b"\x92\x01",
        b"\xdd\xff\xff\xff\xff",
        b"\x81\xa1a\x01\x02",
        bytes(range(256)),
        msgpack.packb({"a": 1}) + b"\x00",
    ],
)
@pytest.mark.parametrize("interruptible", [False, True], ids=["C", "pure-Python"])
def test_garbage_is_a_wire_error(raw, interruptible):
    with pytest.raises(WireError, match="not a msgpack message"):
        unpackb(raw, interruptible)


def test_the_interruptible_decoder_lets_other_threads_run():
    """The server decodes big messages off its broker thread; the C unpacker would still hold the
    GIL for the whole message (a 10^5-point list: tens of ms), the pure-Python one for ~5 ms."""
    import threading
    import time

    pts = np.random.default_rng(0).uniform(-0.05, 0.05, (100_000, 3))
    raw = msgpack.packb({"action": "infer", "point_cloud": pts.tolist()})
    assert unpackb(raw, interruptible=True) == unpackb(raw)
    gaps, done = [], threading.Event()

    def decode():
        unpackb(raw, interruptible=True)
        done.set()

    t = threading.Thread(target=decode)
    last = time.perf_counter()
    t.start()
    while not done.is_set():
        time.sleep(0.0005)
        now = time.perf_counter()
        gaps.append(now - last)
        last = now
    t.join()
    assert len(gaps) > 20 and sorted(gaps)[-3] < 0.05, sorted(gaps)[-5:]


def test_refuses_to_send_objects():
    with pytest.raises(TypeError, match="numeric dtypes only"):
        packb(np.array([object()]))
    with pytest.raises(TypeError):
        packb({"x": object()})
