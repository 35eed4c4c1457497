"""Where each tactor sits on the body: the avatar segment it is strapped to, its place in that segment's frame, and
the direction it signals.

Segment frames are the motion-capture ones (`mocap.skeleton`): the lab's axes (x forward, y left, z up) in the
T-pose, origin at the segment's proximal joint. A tactor's ``axis`` is the outward direction of the skin it sits
on, in the segment frame; it *signals* that direction: guidance buzzes the tactor on the side the limb should move
towards (a pull), augmentation buzzes the tactors on the side that an object touches.

`default_layout` straps the twelve-tactor sleeve (three rings of four: mid upper arm, forearm below the elbow,
forearm above the wrist; dorsal, radial, volar and ulnar in each ring) on the right arm and maps the pneumatic
vest's eight cells and bHaptics' vest dots onto the upper torso:

>>> layout = default_layout([{"type": "vibrotactor_board", "name": "sleeve", "tactors": 12}])
>>> len(layout.placements), layout.placements[0]
(12, TactorPlacement(device='sleeve', tactor=0, segment='upper_arm_r', position=(0.0, -0.15, 0.045), axis='+z'))
>>> TactorLayout.from_dict(layout.to_dict(), "profile.yaml") == layout
True
>>> TactorLayout.from_dict({"placements": [{"device": "sleeve", "tactor": 0, "segment": "upper_arm_r",
...                                          "position": [0, 0, 0], "axis": "up"}]}, "p.yaml")  # doctest: +ELLIPSIS
Traceback (most recent call last):
...
haptics.layout.LayoutError: p.yaml: haptics layout placements[0].axis 'up' is not an axis; use one of +x, -x, ...
"""
from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

AXES: dict[str, tuple[float, float, float]] = {
    "+x": (1.0, 0.0, 0.0), "-x": (-1.0, 0.0, 0.0),
    "+y": (0.0, 1.0, 0.0), "-y": (0.0, -1.0, 0.0),
    "+z": (0.0, 0.0, 1.0), "-z": (0.0, 0.0, -1.0),
}

# The direction from each segment's proximal joint to its distal end in the T-pose (mocap.simulate.body's bones).
BONE_AXES: dict[str, tuple[float, float, float]] = {
    "upper_arm_l": (0.0, 1.0, 0.0), "forearm_l": (0.0, 1.0, 0.0), "hand_l": (0.0, 1.0, 0.0),
    "upper_arm_r": (0.0, -1.0, 0.0), "forearm_r": (0.0, -1.0, 0.0), "hand_r": (0.0, -1.0, 0.0),
    "thigh_l": (0.0, 0.0, -1.0), "shank_l": (0.0, 0.0, -1.0), "foot_l": (1.0, 0.0, 0.0),
    "thigh_r": (0.0, 0.0, -1.0), "shank_r": (0.0, 0.0, -1.0), "foot_r": (1.0, 0.0, 0.0),
}
DEFAULT_BONE_AXIS = (0.0, 0.0, 1.0)       # torso, head: upwards
SEGMENTS = ("lower_torso", "upper_torso", "head", *BONE_AXES)      # the avatar's (mocap.simulate.body's) segments

# The sleeve: ring (segment, distance along the bone in m, limb radius in m); in each ring dorsal, radial, volar,
# ulnar (right arm held out in the T-pose, palm down: up, forward, down, backward).
SLEEVE_RINGS = (("upper_arm_r", 0.15, 0.045), ("forearm_r", 0.05, 0.04), ("forearm_r", 0.20, 0.03))
SLEEVE_SIDES = (("dorsal", "+z"), ("radial", "+x"), ("volar", "-z"), ("ulnar", "-x"))

# The 3RD Space vest's cells (DEVICES.md 5, community-tested): cell -> (front/back, upper/lower, left/right).
VEST_CELLS = {2: ("front", "upper", "left"), 5: ("front", "upper", "right"), 3: ("front", "lower", "left"),
              4: ("front", "lower", "right"), 1: ("back", "upper", "left"), 6: ("back", "upper", "right"),
              0: ("back", "lower", "left"), 7: ("back", "lower", "right")}


class LayoutError(ValueError):
    """A layout that cannot be used; the message names the file, the field, the value and the fix."""


@dataclass
class TactorPlacement:
    device: str                                # the device's name in the rig
    tactor: int                                # index on that device
    segment: str                               # an avatar/mocap segment name: "upper_arm_r", "upper_torso", ...
    position: tuple[float, float, float]       # in the segment frame, m
    axis: str                                  # "+x" | "-x" | "+y" | "-y" | "+z" | "-z": the direction it signals

    def axis_vector(self) -> tuple[float, float, float]:
        return AXES[self.axis]


@dataclass
class TactorLayout:
    placements: list[TactorPlacement] = field(default_factory=list)

    def on_segment(self, segment: str) -> list[TactorPlacement]:
        """The placements strapped to ``segment``."""
        return [p for p in self.placements if p.segment == segment]

    def segments(self) -> list[str]:
        return sorted({p.segment for p in self.placements})

    def find(self, device: str, tactor: int) -> TactorPlacement | None:
        for p in self.placements:
            if p.device == device and p.tactor == tactor:
                return p
        return None

    def to_dict(self) -> dict[str, Any]:
        return {"placements": [{"device": p.device, "tactor": p.tactor, "segment": p.segment,
                                "position": [float(v) for v in p.position], "axis": p.axis}
                               for p in self.placements]}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], source: str) -> TactorLayout:
        """A layout from its dictionary (a profile's ``haptics.layout``); ``source`` names the file in errors."""
        if not isinstance(d, Mapping) or not isinstance(d.get("placements", []), list):
            raise LayoutError(f"{source}: haptics layout must be a mapping with a list 'placements', not {d!r}")
        placements = []
        seen: set[tuple[str, int]] = set()
        for i, item in enumerate(d.get("placements", [])):
            where = f"{source}: haptics layout placements[{i}]"
            if not isinstance(item, Mapping):
                raise LayoutError(f"{where} must be a mapping of device, tactor, segment, position, axis")
            unknown = sorted(set(item) - {"device", "tactor", "segment", "position", "axis"})
            if unknown:
                raise LayoutError(f"{where}: unknown keys {unknown}; known: axis, device, position, segment, tactor")
            for key in ("device", "tactor", "segment", "position", "axis"):
                if key not in item:
                    raise LayoutError(f"{where}.{key} is missing")
            device, tactor, segment, axis = item["device"], item["tactor"], item["segment"], item["axis"]
            if not isinstance(device, str) or not device:
                raise LayoutError(f"{where}.device {device!r} must be a device name of the rig's outputs")
            if isinstance(tactor, bool) or not isinstance(tactor, int) or tactor < 0:
                raise LayoutError(f"{where}.tactor {tactor!r} must be an index >= 0")
            if not isinstance(segment, str) or segment not in SEGMENTS:
                raise LayoutError(f"{where}.segment {segment!r} is not a segment of the avatar; use one of "
                                  f"{', '.join(SEGMENTS)}")
            if not isinstance(axis, str) or axis not in AXES:
                raise LayoutError(f"{where}.axis {axis!r} is not an axis; use one of {', '.join(AXES)}")
            position = item["position"]
            try:
                pos = tuple(float(v) for v in position)
            except (TypeError, ValueError):
                pos = ()
            if len(pos) != 3 or not all(math.isfinite(v) for v in pos):
                raise LayoutError(f"{where}.position {position!r} must be three numbers in metres (segment frame)")
            if (device, tactor) in seen:
                raise LayoutError(f"{where}: tactor {tactor} of {device!r} is placed twice; keep one placement")
            seen.add((device, tactor))
            placements.append(TactorPlacement(device, tactor, segment, (pos[0], pos[1], pos[2]), axis))
        return cls(placements)


def bone_axis(segment: str) -> tuple[float, float, float]:
    return BONE_AXES.get(segment, DEFAULT_BONE_AXIS)


def sleeve_placements(device: str, tactors: int = 12) -> list[TactorPlacement]:
    """The twelve-tactor sleeve on the right arm: tactor ``4 * ring + side`` (see SLEEVE_RINGS, SLEEVE_SIDES)."""
    out = []
    for k in range(min(tactors, 12)):
        (segment, along_m, radius_m), (_, axis) = SLEEVE_RINGS[k // 4], SLEEVE_SIDES[k % 4]
        ax = AXES[axis]
        pos = (round(ax[0] * radius_m, 4), -along_m, round(ax[2] * radius_m, 4))
        out.append(TactorPlacement(device, k, segment, pos, axis))
    return out


def vest_placements(device: str) -> list[TactorPlacement]:
    """The 3RD Space vest's eight cells on the upper torso (front +x, back -x; left +y)."""
    out = []
    for cell in range(8):
        side, height, lr = VEST_CELLS[cell]
        x = 0.11 if side == "front" else -0.11
        out.append(TactorPlacement(device, cell, "upper_torso", (x, 0.08 if lr == "left" else -0.08,
                                                                  0.15 if height == "upper" else 0.02),
                                   "+x" if side == "front" else "-x"))
    return out


def grid_placements(device: str, first: int, columns: int, rows: int, front: bool) -> list[TactorPlacement]:
    """A bHaptics vest side: ``columns`` x ``rows`` dots row by row from the top left as worn."""
    out = []
    for k in range(columns * rows):
        row, col = divmod(k, columns)
        y = 0.12 - 0.24 * col / max(1, columns - 1)
        y = y if front else -y
        z = round(0.2 - 0.2 * row / max(1, rows - 1), 4)
        out.append(TactorPlacement(device, first + k, "upper_torso", (0.11 if front else -0.11, round(y, 4), z),
                                   "+x" if front else "-x"))
    return out


def _device_facts(device: Any) -> tuple[str, str, int]:
    if isinstance(device, Mapping):
        kind = str(device.get("type", ""))
        return str(device.get("name") or kind), kind, int(device.get("tactors") or 0)
    return str(device.name), str(getattr(device, "type_name", "")), int(device.tactor_count)


def default_layout(devices: Iterable[Any]) -> TactorLayout:
    """A layout for the rig's devices (``outputs:`` entries or `HapticDevice` objects): a sleeve-sized device
    (twelve tactors or fewer, a board or the simulated device) becomes the right-arm sleeve, the 3RD Space vest its
    eight cells, a bHaptics vest its 20 front and 20 back dots (VestFront 0-19 then VestBack 0-19 as 20-39)."""
    placements: list[TactorPlacement] = []
    for device in devices:
        name, kind, tactors = _device_facts(device)
        if kind == "thirdspace_vest":
            placements += vest_placements(name)
        elif kind == "bhaptics" and tactors >= 40:
            placements += grid_placements(name, 0, 4, 5, True) + grid_placements(name, 20, 4, 5, False)
        else:
            placements += sleeve_placements(name, tactors or 12)
    return TactorLayout(placements)
