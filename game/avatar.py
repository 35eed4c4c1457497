"""An articulated avatar built from a skeleton description and posed from the ``pose`` signal.

>>> from panda3d.core import NodePath
>>> avatar = Avatar(NodePath("world"), load_skeleton())
>>> avatar.apply_pose({"upper_arm_l": (0, 170, 0)})
>>> avatar.joint("hand_l").getZ(avatar.root) > 2.0
True
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Mapping, Sequence

import yaml
from panda3d.core import NodePath, Point3, Vec3

from assets import DATA_DIR, shapes
from game.errors import ConfigError

SKELETON_PATH = DATA_DIR / "avatar_skeleton.yaml"
# Clothing by segment-name prefix: an explorer's shirt, trousers, boots; skin for head and hands.
COLOURS = {"pelvis": (0.35, 0.3, 0.22), "torso": (0.15, 0.55, 0.75), "upper_arm": (0.15, 0.55, 0.75),
           "neck": (0.87, 0.68, 0.52), "head": (0.87, 0.68, 0.52), "forearm": (0.87, 0.68, 0.52),
           "hand": (0.87, 0.68, 0.52), "thigh": (0.42, 0.36, 0.26), "shin": (0.42, 0.36, 0.26),
           "foot": (0.25, 0.15, 0.08)}


@dataclass(frozen=True)
class Segment:
    name: str
    parent: str | None
    offset_m: tuple[float, float, float]
    direction: tuple[float, float, float]
    length_m: float
    radius_m: float
    shape: str = "cylinder"


def load_skeleton(path: Path = SKELETON_PATH) -> list[Segment]:
    """Read and check a skeleton file; parents must come before their children."""
    try:
        data = yaml.safe_load(Path(path).read_text(encoding="utf-8"))
    except (OSError, yaml.YAMLError) as exc:
        raise ConfigError(path, "", f"cannot be read: {exc}") from exc
    if not isinstance(data, dict) or not isinstance(data.get("segments"), list):
        raise ConfigError(path, "segments", "missing", "list the segments as {name, parent, offset_m, ...}")
    segments, seen = [], set()
    for i, spec in enumerate(data["segments"]):
        try:
            segment = Segment(str(spec["name"]), spec.get("parent"), tuple(map(float, spec["offset_m"])),
                              tuple(map(float, spec["direction"])), float(spec["length_m"]),
                              float(spec.get("radius_m", 0.05)), str(spec.get("shape", "cylinder")))
        except (KeyError, TypeError, ValueError) as exc:
            raise ConfigError(path, f"segments[{i}]", f"bad or missing field ({exc})",
                              "each needs name, parent, offset_m, direction, length_m") from exc
        if segment.parent is not None and segment.parent not in seen:
            raise ConfigError(path, f"segments[{i}].parent", f"{segment.parent!r} is not defined above {segment.name!r}")
        seen.add(segment.name)
        segments.append(segment)
    return segments


class Avatar:
    def __init__(self, parent: NodePath, skeleton: Sequence[Segment], height_m: float | None = None) -> None:
        self.root = parent.attachNewNode("avatar")
        self._joints: dict[str, NodePath] = {}
        for segment in skeleton:
            holder = self._joints[segment.parent] if segment.parent else self.root
            joint = holder.attachNewNode(f"joint-{segment.name}")
            joint.setPos(*segment.offset_m)
            self._joints[segment.name] = joint
            self._add_geometry(joint, segment)
        if height_m:
            natural = self.root.getTightBounds()[1].z
            self.root.setScale(height_m / natural)

    def _add_geometry(self, joint: NodePath, segment: Segment) -> None:
        colour = next((c for prefix, c in COLOURS.items() if segment.name.startswith(prefix)), (0.8, 0.8, 0.8))
        direction = Vec3(*segment.direction)
        if segment.shape == "sphere":
            ball = shapes.sphere(segment.length_m / 2, colour)
            ball.reparentTo(joint)
            ball.setPos(direction * (segment.length_m / 2))
            if segment.name == "head":
                nose = shapes.box(0.05, 0.08, 0.05, (0.8, 0.55, 0.42), centred_z=True)
                nose.reparentTo(ball)
                nose.setPos(0, segment.length_m / 2, 0)
                brim = shapes.cylinder(segment.length_m * 0.75, 0.03, (0.85, 0.75, 0.45))
                brim.reparentTo(ball)
                brim.setZ(segment.length_m * 0.2)
                crown = shapes.cylinder(segment.length_m * 0.42, 0.12, (0.85, 0.75, 0.45), radius_top=segment.length_m * 0.36)
                crown.reparentTo(ball)
                crown.setZ(segment.length_m * 0.2)
            return
        holder = joint.attachNewNode(f"bone-{segment.name}")
        up = Vec3(0, 1, 0) if abs(direction.z) > 0.9 else Vec3(0, 0, 1)
        holder.lookAt(Point3(direction), up)
        bone = shapes.cylinder(segment.radius_m, segment.length_m, colour, segments=10)
        bone.reparentTo(holder)
        bone.setP(-90)   # the cylinder is built along +z; the holder's +y points along the bone

    def joint(self, name: str) -> NodePath:
        return self._joints[name]

    def names(self) -> list[str]:
        return list(self._joints)

    def apply_pose(self, pose: Mapping[str, Sequence[float]] | None) -> None:
        """Set local (h, p, r) rotations in degrees; unknown segment names are ignored."""
        if not pose:
            return
        for name, hpr in pose.items():
            joint = self._joints.get(name)
            if joint is not None and len(hpr) == 3:
                joint.setHpr(*hpr)
