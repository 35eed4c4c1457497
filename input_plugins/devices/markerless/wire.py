"""The messages between the markerless tree's processes: one msgpack map per ZeroMQ message.

Every message is a map with ``"v": 1`` and a ``"kind"``. A pose travels as `mocap.markerless.pose.PoseMessage`'s
``to_wire()`` (plain lists and floats, NaN as None), so a cell's message is about a kilobyte per person, as the
thesis's pose object (5.4.3.1).

child (cell or node) → parent (the child's PUSH, connected to the parent's PULL)

=========  ===========================================================================================================
``hello``  ``name``, ``pid``, ``role`` ("cell" | "node"), ``triggered`` (bool: answers triggers, or runs free)
``pose``   ``name``, ``trigger`` (the trigger's frame it answers, -1 when it runs free), ``sent_s`` (CLOCK_MONOTONIC
           when it left, for the latency figures: the clock is the machine's, shared by its processes),
           ``origin_s`` (when the oldest cell message in it left its cell), ``pose`` (``PoseMessage.to_wire()``)
``error``  ``name``, ``message``: the child cannot work (device missing, file unreadable); its parent says why
=========  ===========================================================================================================

parent → child (the parent's PUSH, connected to the child's PULL)

===========  =========================================================================================================
``trigger``  ``frame`` (int), ``time_s`` (the graph's time), ``lockstep`` (bool: a stepped clock, wait for every
             child), ``people``: the simulated world's truth for simulated cells, ``[{"id": int, "positions_m":
             [[x, y, z] | None, ...]}]`` in canonical joints (empty for real sensors)
``stop``     the process closes its sockets (and its children) and exits
===========  =========================================================================================================

Anything else raises `WireError`; the receiver drops it and counts it.

>>> wire = encode_trigger(3, 0.1, [{"id": 0, "positions_m": [[0.0, 0.0, 1.0], None]}])
>>> message = decode(wire)
>>> message["kind"], message["frame"], message["people"][0]["positions_m"][1]
('trigger', 3, None)
>>> try:
...     decode(b"junk")
... except WireError as error:
...     print(str(error).split(":")[0])
not a message
"""
from __future__ import annotations

from typing import Any

import msgpack

VERSION = 1
_REQUIRED: dict[str, dict[str, tuple[type, ...]]] = {
    "hello": {"name": (str,), "pid": (int,), "role": (str,), "triggered": (bool,)},
    "pose": {"name": (str,), "trigger": (int,), "sent_s": (float, int), "origin_s": (float, int), "pose": (dict,)},
    "error": {"name": (str,), "message": (str,)},
    "trigger": {"frame": (int,), "time_s": (float, int), "lockstep": (bool,), "people": (list,)},
    "stop": {},
}


class WireError(ValueError):
    """A message that cannot be read: dropped and counted by whoever received it."""


def _pack(doc: dict[str, Any]) -> bytes:
    packed: bytes = msgpack.packb({"v": VERSION, **doc}, use_bin_type=True)
    return packed


def encode_hello(name: str, pid: int, role: str, triggered: bool) -> bytes:
    return _pack({"kind": "hello", "name": name, "pid": int(pid), "role": role, "triggered": bool(triggered)})


def encode_pose(name: str, trigger: int, sent_s: float, origin_s: float, pose_wire: dict[str, Any]) -> bytes:
    return _pack({"kind": "pose", "name": name, "trigger": int(trigger), "sent_s": float(sent_s),
                  "origin_s": float(origin_s), "pose": pose_wire})


def encode_error(name: str, message: str) -> bytes:
    return _pack({"kind": "error", "name": name, "message": message})


def encode_trigger(frame: int, time_s: float, people: list[dict[str, Any]] | None = None,
                   lockstep: bool = False) -> bytes:
    return _pack({"kind": "trigger", "frame": int(frame), "time_s": float(time_s), "lockstep": bool(lockstep),
                  "people": people or []})


def encode_stop() -> bytes:
    return _pack({"kind": "stop"})


def decode(wire: bytes) -> dict[str, Any]:
    """The message as a dict; raises `WireError` naming what is wrong with it."""
    try:
        doc = msgpack.unpackb(wire, raw=False, strict_map_key=False)
    except Exception as exc:           # msgpack raises several types for junk
        raise WireError(f"not a message: {exc.__class__.__name__}") from exc
    if not isinstance(doc, dict):
        raise WireError(f"not a message: a {type(doc).__name__}, not a map")
    if doc.get("v") != VERSION:
        raise WireError(f"version {doc.get('v')!r}, this reads {VERSION}")
    kind = doc.get("kind")
    if kind not in _REQUIRED:
        raise WireError(f"unknown kind {kind!r}; known: {', '.join(_REQUIRED)}")
    for key, types in _REQUIRED[kind].items():
        value = doc.get(key)
        if not isinstance(value, types) or (isinstance(value, bool) and bool not in types):
            raise WireError(f"{kind}: field {key!r} is {value!r}, wanted {types[0].__name__}")
    return doc
