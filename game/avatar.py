"""An articulated avatar built from a skeleton description and posed from the ``pose`` signal, or, once the
motion-capture tracker runs, the patient's own calibrated skeleton posed live from ``mocap.pose`` (`follow`).

>>> from panda3d.core import NodePath
>>> avatar = Avatar(NodePath("world"), load_skeleton())
>>> avatar.apply_pose({"upper_arm_l": (0, 170, 0)})
>>> avatar.joint("hand_l").getZ(avatar.root) > 2.0
True
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml
from panda3d.core import LQuaternionf, NodePath, Point3, Vec3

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
    clothing: str = ""          # which COLOURS entry dresses it (default: by name prefix)
    start_m: tuple[float, float, float] = (0.0, 0.0, 0.0)   # where the bone's drawing starts, from the joint


# Calibrated bone names -> the clothing table's names.
_CLOTHING_OF = {"upper_torso": "torso", "lower_torso": "pelvis", "shank": "shin"}
_ROUND = {"head", "hand_l", "hand_r"}


def _lab_to_game(v) -> Vec3:
    """Lab axes (x forward, y left, z up; mm) to the game's (x right, y forward, z up; m)."""
    return Vec3(-float(v[1]), float(v[0]), float(v[2])) / 1000.0


def mocap_segments(doc: Mapping) -> list[Segment]:
    """Avatar segments from a calibrated skeleton (`mocap.skeleton`'s dict): joints where the calibration put
    them, every bone pointing to its child's joint (an end bone to its markers), thickness by body part."""
    segments = doc["segments"]
    children: dict[str, list] = {}
    for s in segments:
        children.setdefault(s["parent"], []).append(s)
    out = []
    for s in segments:
        name = s["name"]
        if s["parent"] is None:
            # Only the height: the avatar stands where the scene puts it, wherever the lab's origin is.
            offset = Vec3(0, 0, float((doc.get("root_origin_mm") or (0, 0, 1300))[2]) / 1000.0)
        else:
            offset = _lab_to_game(s["joint_offset_mm"])
        kids = children.get(name, [])
        start = Vec3(0)
        by_name = {k["name"]: _lab_to_game(k["joint_offset_mm"]) for k in kids}
        if s["parent"] is None and "head" in by_name and "lower_torso" in by_name:
            # The root's origin is its markers' centre: draw the trunk from the waist up to the neck.
            start, tip = by_name["lower_torso"], by_name["head"] - by_name["lower_torso"]
        elif kids:
            tip = sum(by_name.values(), Vec3(0)) / len(kids)
        else:
            positions = [m["position"] for m in s["markers"] if isinstance(m, dict) and m.get("position")]
            tip = _lab_to_game(np.mean(positions, axis=0)) if positions else Vec3(0, 0, 0.1)
        length = max(float(tip.length()), 0.05)
        direction = tip / tip.length() if tip.length() > 1e-6 else Vec3(0, 0, 1)
        base = name[:-2] if name.endswith(("_l", "_r")) else name
        clothing = _CLOTHING_OF.get(base, base)
        radius = {"torso": 0.16, "pelvis": 0.15, "thigh": 0.07, "shin": 0.05, "upper_arm": 0.05,
                  "forearm": 0.04, "foot": 0.045}.get(clothing, 0.05)
        shape = "sphere" if name in _ROUND else "cylinder"
        if name == "head":
            length = max(length * 1.6, 0.2)          # the head's markers sit on it; the sphere spans it
        out.append(Segment(name, s["parent"], (offset.x, offset.y, offset.z), (direction.x, direction.y,
                                                                              direction.z), length, radius, shape,
                           clothing, (start.x, start.y, start.z)))
    return out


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
            raise ConfigError(path, f"segments[{i}].parent",
                              f"{segment.parent!r} is not defined above {segment.name!r}")
        seen.add(segment.name)
        segments.append(segment)
    return segments


class Avatar:
    def __init__(self, parent: NodePath, skeleton: Sequence[Segment], height_m: float | None = None) -> None:
        self.root = parent.attachNewNode("avatar")
        self._mocap_doc = None
        #: True when the last `follow` posed the body from the patient (a tracked skeleton or a ``pose`` signal):
        #: a game animating the avatar itself (the Temple's walk) leaves a tracked body as the patient moves it.
        self.tracked = False
        self._build(skeleton, height_m)

    def _build(self, skeleton: Sequence[Segment], height_m: float | None = None) -> None:
        for child in self.root.getChildren():
            child.removeNode()
        self.root.setScale(1.0)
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
        dressed = segment.clothing or segment.name
        colour = next((c for prefix, c in COLOURS.items() if dressed.startswith(prefix)), (0.8, 0.8, 0.8))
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
                crown = shapes.cylinder(segment.length_m * 0.42, 0.12, (0.85, 0.75, 0.45),
                                        radius_top=segment.length_m * 0.36)
                crown.reparentTo(ball)
                crown.setZ(segment.length_m * 0.2)
            return
        holder = joint.attachNewNode(f"bone-{segment.name}")
        holder.setPos(*segment.start_m)
        up = Vec3(0, 1, 0) if abs(direction.z) > 0.9 else Vec3(0, 0, 1)
        holder.lookAt(Point3(direction), up)
        bone = shapes.cylinder(segment.radius_m, segment.length_m, colour, segments=10)
        bone.reparentTo(holder)
        bone.setP(-90)   # the cylinder is built along +z; the holder's +y points along the bone

    def follow(self, bus) -> None:
        """Pose from the bus: the tracked skeleton when the tracker publishes one (rebuilding the body from the
        patient's calibrated skeleton the first time), else the ``pose`` signal."""
        doc, pose = bus.value("mocap.skeleton"), bus.value("mocap.pose")
        if isinstance(doc, dict) and isinstance(pose, dict):
            if self._mocap_doc is not doc:
                try:
                    segments = mocap_segments(doc)
                except (KeyError, TypeError, ValueError, IndexError):
                    return                  # a skeleton we cannot draw: keep the body we have
                self._build(segments)
                self._mocap_doc = doc
            self.apply_mocap_pose(pose)
            self.tracked = True
            return
        pose = bus.value("pose")
        self.tracked = bool(pose)
        self.apply_pose(pose)

    def apply_mocap_pose(self, message: Mapping) -> None:
        """Joint quaternions (x, y, z, w) in the lab's axes (x forward, y left, z up) from ``mocap.pose``."""
        for name, quat in (message.get("joints") or {}).items():
            joint = self._joints.get(name)
            if joint is None or len(quat) != 4:
                continue
            x, y, z, w = (float(v) for v in quat)
            joint.setQuat(LQuaternionf(w, -y, x, z))         # lab to the game's axes, as in LAB_TO_GAME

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
