"""The messages between the camera processes and the reconstruction: one msgpack map per ZeroMQ message.

Every message is a map with ``"v": 1`` and a ``"kind"``. Arrays travel as raw little-endian bytes with their row
count beside them, so a message is a few hundred bytes for 40 blobs (a 1280×1024 image would be 1.3 MB: the
camera-side 2D, as in iotracker, is what makes a process per camera cheap on the wire).

camera process → reconstruction (the camera's PUSH, connected to the parent's PULL)

===========  ====================================================================================================
``hello``    ``camera`` (name), ``index`` (position in the camera file), ``pid``, ``width``, ``height``: the
             camera is open and ready for frames
``blobs``    ``camera``, ``index``, ``frame`` (int: the trigger's index, or the camera's own counter when it runs
             free), ``time_s`` (float: when the image was exposed, on the parent's clock for triggered cameras
             and CLOCK_MONOTONIC for free-running ones), ``n`` (int), ``centres_px`` (n×2 ``<f8``: luminance-
             weighted centroids in distorted pixels, as the image shows them), ``areas_px`` (n ``<f4``),
             ``ms_2d`` (float: the camera's 2D time for this image)
``error``    ``camera``, ``index``, ``message``: the camera cannot work (device gone, file unreadable)
===========  ====================================================================================================

parent → camera process (the parent's PUSH, connected to the camera's PULL)

===========  ====================================================================================================
``frame``    ``frame``, ``time_s``; a folder camera also gets ``image`` (the folder's frame number to read); a
             simulated camera gets the scene: ``n`` and ``points_mm`` (n×3 ``<f8``,
             the exact markers), ``c`` and ``capsules`` (c×7 ``<f8``: p0_mm, p1_mm, radius_mm of the body's limbs)
``stop``     the process closes its sockets and exits
===========  ====================================================================================================

A message that is not msgpack, lacks a field, has a field of the wrong type, a non-finite number (NaN markers in
``points_mm`` excepted: hidden markers) or an array whose byte length does not match its count raises
`MessageError`; the receiver drops it and counts it.

>>> import numpy as np
>>> wire = encode_blobs("cam0", 0, 7, 0.125, np.array([[10.5, 20.25]]), np.array([12.0]), 0.3)
>>> message = decode(wire)
>>> message["kind"], message["frame"], message["centres_px"].tolist()
('blobs', 7, [[10.5, 20.25]])
>>> try:
...     decode(wire[:-3])
... except MessageError as error:
...     print("dropped:", str(error).split(":")[0])
dropped: not a message
"""
from __future__ import annotations

from typing import Any

import msgpack
import numpy as np

VERSION = 1
KINDS = ("hello", "blobs", "error", "frame", "stop")
# field -> (type, ...) every message of a kind must carry
_REQUIRED: dict[str, dict[str, tuple[type, ...]]] = {
    "hello": {"camera": (str,), "index": (int,), "pid": (int,), "width": (int,), "height": (int,)},
    "blobs": {"camera": (str,), "index": (int,), "frame": (int,), "time_s": (float, int), "n": (int,),
              "centres_px": (bytes,), "areas_px": (bytes,), "ms_2d": (float, int)},
    "error": {"camera": (str,), "index": (int,), "message": (str,)},
    "frame": {"frame": (int,), "time_s": (float, int)},
    "stop": {},
}
# field -> type a message may carry (the folder camera's frame number)
_OPTIONAL = {"image": (int,)}
# array field -> (count field, columns, dtype)
_ARRAYS = {"centres_px": ("n", 2, "<f8"), "areas_px": ("n", 1, "<f4"), "points_mm": ("n", 3, "<f8"),
           "capsules": ("c", 7, "<f8")}


class MessageError(ValueError):
    """A message that cannot be read: dropped and counted by whoever received it."""


def _pack(doc: dict[str, Any]) -> bytes:
    return msgpack.packb({"v": VERSION, **doc}, use_bin_type=True)


def _bytes(array: np.ndarray, dtype: str) -> bytes:
    return np.ascontiguousarray(array, dtype=dtype).tobytes()


def encode_hello(camera: str, index: int, pid: int, width: int, height: int) -> bytes:
    return _pack({"kind": "hello", "camera": camera, "index": index, "pid": pid, "width": width, "height": height})


def encode_blobs(camera: str, index: int, frame: int, time_s: float, centres_px: np.ndarray, areas_px: np.ndarray,
                 ms_2d: float) -> bytes:
    centres = np.asarray(centres_px, dtype=float).reshape(-1, 2)
    return _pack({"kind": "blobs", "camera": camera, "index": index, "frame": int(frame), "time_s": float(time_s),
                  "n": len(centres), "centres_px": _bytes(centres, "<f8"),
                  "areas_px": _bytes(np.asarray(areas_px).reshape(-1), "<f4"), "ms_2d": float(ms_2d)})


def encode_error(camera: str, index: int, message: str) -> bytes:
    return _pack({"kind": "error", "camera": camera, "index": index, "message": message})


def encode_frame(frame: int, time_s: float, points_mm: np.ndarray | None = None,
                 capsules: np.ndarray | None = None, image: int | None = None) -> bytes:
    doc: dict[str, Any] = {"kind": "frame", "frame": int(frame), "time_s": float(time_s)}
    if image is not None:
        doc["image"] = int(image)
    if points_mm is not None:
        points = np.asarray(points_mm, dtype=float).reshape(-1, 3)
        doc.update(n=len(points), points_mm=_bytes(points, "<f8"))
    if capsules is not None:
        caps = np.asarray(capsules, dtype=float).reshape(-1, 7)
        doc.update(c=len(caps), capsules=_bytes(caps, "<f8"))
    return _pack(doc)


def encode_stop() -> bytes:
    return _pack({"kind": "stop"})


def decode(wire: bytes) -> dict[str, Any]:
    """The message as a dict, its arrays as numpy arrays; raises `MessageError` for anything malformed."""
    try:
        doc = msgpack.unpackb(wire, raw=False, strict_map_key=True)
    except Exception as exc:           # msgpack raises several types (ExtraData, ValueError, ...) for junk
        raise MessageError(f"not a message: {exc.__class__.__name__}") from exc
    if not isinstance(doc, dict):
        raise MessageError(f"not a message: a {type(doc).__name__}, not a map")
    if doc.get("v") != VERSION:
        raise MessageError(f"version {doc.get('v')!r}, this reads {VERSION}")
    kind = doc.get("kind")
    if kind not in _REQUIRED:
        raise MessageError(f"unknown kind {kind!r}; known: {', '.join(KINDS)}")
    for key, types in _REQUIRED[kind].items():
        value = doc.get(key)
        if not isinstance(value, types) or isinstance(value, bool):
            raise MessageError(f"{kind}: field {key!r} is {value!r}, wanted {types[0].__name__}")
        if isinstance(value, float) and not np.isfinite(value):
            raise MessageError(f"{kind}: field {key!r} is {value!r}, wanted a finite number")
    for key, types in _OPTIONAL.items():
        if key in doc and (not isinstance(doc[key], types) or isinstance(doc[key], bool) or doc[key] < 0):
            raise MessageError(f"{kind}: field {key!r} is {doc[key]!r}, wanted a {types[0].__name__} >= 0")
    for key, (count_key, columns, dtype) in _ARRAYS.items():
        if key not in doc:
            continue
        count, raw = doc.get(count_key), doc[key]
        if not isinstance(count, int) or isinstance(count, bool) or not isinstance(raw, bytes) or count < 0:
            raise MessageError(f"{kind}: {key} without a valid count {count_key!r}")
        width = np.dtype(dtype).itemsize * columns
        if len(raw) != count * width:
            raise MessageError(f"{kind}: {key} holds {len(raw)} bytes, {count} rows need {count * width}")
        array = np.frombuffer(raw, dtype=dtype).astype(float)
        if key != "points_mm" and not np.isfinite(array).all():     # a NaN marker is one the camera cannot see
            raise MessageError(f"{kind}: {key} holds NaN or infinity")
        doc[key] = array.reshape(count, columns) if columns > 1 else array
    return doc
