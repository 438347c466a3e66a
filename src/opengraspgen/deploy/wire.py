"""The bytes of GraspGen's grasp-server protocol: msgpack maps, NumPy arrays the msgpack-numpy way.

GraspGen's server and client (`grasp_gen/serving/zmq_{server,client}.py`) call
`msgpack_numpy.patch()` and then plain `msgpack.packb(obj, use_bin_type=True)` /
`msgpack.unpackb(raw, raw=False)`. On the wire an array is therefore a five-entry map, in this
order, with *bin* keys (msgpack's byte strings, not str):

    {b"nd": True, b"type": dtype.str (str, e.g. "<f4"), b"kind": b"" (bin),
     b"shape": [d0, d1, ...] (array of ints), b"data": the C-order raw bytes (bin)}

and a NumPy scalar is {b"nd": False, b"type": dtype.str, b"data": its raw bytes}. `packb` and
`unpackb` here write and read exactly that without the msgpack-numpy package (whose decoder also
unpickles `kind` b"O" arrays: we refuse those, and every other malformed map, with `WireError`).
Clients in other languages often use str keys ({"nd": true, ...}): `unpackb` accepts those too.
Decoded arrays are read-only views of the received bytes (as msgpack-numpy's are).

`unpackb(raw, interruptible=True)` decodes the same bytes to the same objects with msgpack's
pure-Python unpacker: slower on many small objects (a list-of-lists cloud: ~5x), but it never
holds the GIL for more than one small step, so a server thread decoding a 32 MiB message does
not stall the others (the C unpacker holds it for the whole message: 0.6 s for 1 M points).
"""

from __future__ import annotations

from typing import Any

import msgpack
import numpy as np
from msgpack import fallback

KEYS = ("nd", "type", "kind", "shape", "data")
NUMERIC_KINDS = "biufc"  # bool, signed / unsigned int, float, complex: no objects, no structs


class WireError(ValueError):
    """A message that is not msgpack, or an array map that does not describe a numeric array."""


def encode(obj: Any) -> Any:
    """msgpack's `default` hook: an ndarray / NumPy scalar as the msgpack-numpy map."""
    if isinstance(obj, np.ndarray):
        if obj.dtype.kind not in NUMERIC_KINDS:
            raise TypeError(f"cannot send a {obj.dtype} array: numeric dtypes only")
        return {
            b"nd": True,
            b"type": obj.dtype.str,
            b"kind": b"",
            b"shape": list(obj.shape),
            b"data": obj.tobytes(order="C"),
        }
    if isinstance(obj, np.generic) and obj.dtype.kind in NUMERIC_KINDS:
        return {b"nd": False, b"type": obj.dtype.str, b"data": obj.tobytes()}
    raise TypeError(f"cannot serialize {type(obj).__name__}")


def _field(m: dict, key: str) -> Any:
    if key.encode() in m:
        return m[key.encode()]
    if key in m:
        return m[key]
    raise WireError(f"array map without {key!r}")


def _text(v: Any, what: str) -> str:
    if isinstance(v, bytes):
        v = v.decode("ascii", "replace")
    if not isinstance(v, str):
        raise WireError(f"array {what} must be a string, got {type(v).__name__}")
    return v


def _dtype(m: dict) -> np.dtype:
    name = _text(_field(m, "type"), "type")
    try:
        dt = np.dtype(name)
    except Exception:  # noqa: BLE001 - TypeError / ValueError / ... for a string that is no dtype
        raise WireError(f"array type {name!r} is not a NumPy dtype string") from None
    if dt.kind not in NUMERIC_KINDS or dt.fields is not None or dt.subdtype is not None:
        raise WireError(f"array type {name!r}: numeric dtypes only")
    return dt


def decode(m: dict) -> Any:
    """msgpack's `object_hook`: an array map (bin or str keys) -> ndarray; other maps unchanged."""
    nd = m.get(b"nd", m.get("nd")) if (b"nd" in m or "nd" in m) else None
    if nd is None:
        return m
    if nd is not True and nd is not False:
        raise WireError(f"array map 'nd' must be true or false, got {nd!r}")
    dt = _dtype(m)
    data = _field(m, "data")
    if not isinstance(data, bytes):
        raise WireError(f"array data must be bytes (msgpack bin), got {type(data).__name__}")
    if nd is False:
        if len(data) != dt.itemsize:
            raise WireError(f"scalar of type {dt.str} needs {dt.itemsize} bytes, got {len(data)}")
        return np.frombuffer(data, dtype=dt)[0]
    kind = _field(m, "kind")
    if kind not in (b"", ""):
        raise WireError(
            f"array kind {kind!r} refused: only plain numeric arrays (kind b'') are accepted"
        )
    shape = _field(m, "shape")
    if not isinstance(shape, (list, tuple)) or not all(type(d) is int and d >= 0 for d in shape):
        raise WireError(f"array shape must be a list of non-negative ints, got {shape!r}")
    n = 1
    for d in shape:
        n *= d
    if n * dt.itemsize != len(data):
        raise WireError(
            f"array of shape {tuple(shape)} and type {dt.str} needs {n * dt.itemsize} bytes, got {len(data)}"
        )
    return np.frombuffer(data, dtype=dt).reshape(shape)


def packb(obj: Any) -> bytes:
    """obj -> msgpack bytes (bin type on, arrays as msgpack-numpy maps)."""
    return msgpack.packb(obj, default=encode, use_bin_type=True)


def unpackb(raw: bytes | memoryview, interruptible: bool = False) -> Any:
    """msgpack bytes -> obj (str as str, bin as bytes, array maps as ndarrays); WireError if the
    bytes are not one complete msgpack object or hold a malformed array map. `interruptible`:
    the pure-Python unpacker (same result; lets other threads run during a big message)."""
    unpack = fallback.unpackb if interruptible else msgpack.unpackb
    try:
        return unpack(raw, raw=False, object_hook=decode)
    except WireError:
        raise
    except (
        ValueError,
        TypeError,
        msgpack.UnpackException,
    ) as e:  # ExtraData, FormatError, StackError, ...
        detail = f": {e}" if str(e) else ""
        raise WireError(f"not a msgpack message ({type(e).__name__}{detail})") from None
