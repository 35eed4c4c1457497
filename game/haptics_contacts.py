"""Augmentation of objects by Panda3D collision: the avatar's body meets a game's objects, and each contact becomes
a direction and an intensity on the tactors nearest it (`haptics.modes.augmentation.contact_commands`).

- The body: one collision solid per avatar bone that wears tactors in the layout (a `CollisionCapsule` along the
  bone, a `CollisionSphere` for a round one: head, hands), under the bone's own node, so it follows the tracked
  pose with no work per frame. They are *from* solids on `BODY_MASK` only and nothing can collide into them.
- The objects: a mini-game marks a NodePath `touchable` (``services.haptics.touchable(node)``): its own
  collision solids, or one `CollisionBox` around its bounds, become *into* solids on `BODY_MASK` (a bit apart from
  the GeomNodes' default bit 20, so the traversal never tests render geometry).
- Each frame (while a game plays and feedback is on) `BodyContacts.step` runs a `CollisionTraverser` with a
  `CollisionHandlerQueue` over the game's world and returns the contacts due: a new one at once, a resting one
  renewed every `RENEW_S` (per object and segment), not per frame.

::

    contacts = BodyContacts(world, avatar, ["forearm_r", "upper_arm_r"])
    contacts.touchable(stone, intensity=1.0, name="stone")
    for contact in contacts.step(now_s):      # every frame
        ...contact.segment, contact.point_m, contact.normal (world), contact.intensity
"""
from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

from panda3d.core import (
    BitMask32,
    CollisionBox,
    CollisionCapsule,
    CollisionHandlerQueue,
    CollisionNode,
    CollisionSphere,
    CollisionTraverser,
    NodePath,
    Point3,
)

#: the collide bit of the body and the objects it feels (GeomNodes default to bit 20; CollisionNodes to 0-19)
BODY_MASK = BitMask32.bit(23)
RENEW_S = 0.1                 # a resting contact is felt again this often (per object and segment)
FULL_DEPTH_M = 0.02           # an overlap this deep is the object's full intensity ...
LIGHT_SHARE = 0.4             # ... a graze this share of it
TAG = "haptics_touchable"
BODY_PREFIX = "haptics-body-"


@dataclass(frozen=True)
class Touchable:
    name: str
    intensity: float          # 0..1: how hard the body feels this object


@dataclass(frozen=True)
class Contact:
    segment: str                              # the avatar's segment touched (its joint's name)
    name: str                                 # the object's name (`touchable`'s ``name``)
    point_m: tuple[float, float, float]       # on the object's surface, in the world's coordinates
    normal: tuple[float, float, float]        # the push on the body: from the object into the limb (world, unit)
    depth_m: float                            # how deep the limb is in the object
    intensity: float                          # 0..1: the object's intensity, lighter for a graze


def touchable(node: NodePath, intensity: float = 1.0, name: str = "") -> list[NodePath]:
    """Mark ``node`` as something the body feels: its own collision solids (if it has any), else one box around its
    bounds (in its own frame, so it moves, turns and scales with it). Returns the collision nodes used.

    >>> from assets import shapes
    >>> stone = shapes.box(0.9, 0.9, 0.8, (0.5, 0.5, 0.5))
    >>> [n.getName() for n in touchable(stone, name="stone")]
    ['haptics-touch-stone']
    """
    record = Touchable(name or node.getName(), max(0.0, min(1.0, float(intensity))))
    own = [n for n in node.findAllMatches("**/+CollisionNode") if not n.getName().startswith(BODY_PREFIX)]
    if own:
        for n in own:
            n.node().setIntoCollideMask(n.node().getIntoCollideMask() | BODY_MASK)
            n.setPythonTag(TAG, record)
        return list(own)
    bounds = node.getTightBounds(node)
    if bounds is None:
        raise ValueError(f"touchable: {node} has no geometry to take a box from; give it a CollisionNode")
    low, high = bounds
    cnode = CollisionNode(f"haptics-touch-{record.name}")
    cnode.addSolid(CollisionBox(Point3(low), Point3(high)))
    cnode.setIntoCollideMask(BODY_MASK)
    cnode.setFromCollideMask(BitMask32.allOff())
    holder = node.attachNewNode(cnode)
    holder.setPythonTag(TAG, record)
    return [holder]


def _bone_solid(avatar: Any, name: str) -> tuple[NodePath, Any] | None:
    """Where the bone ``name`` is drawn and a solid that fills it there: a capsule along a cylinder's holder
    (its +y runs along the bone), a sphere around a round segment's geometry."""
    joint = avatar.joint(name)
    holder = joint.find(f"bone-{name}")
    if not holder.isEmpty():
        bounds = holder.getTightBounds(holder)
        if bounds is None:
            return None
        low, high = bounds
        radius = max(high.x - low.x, high.z - low.z) / 2
        a, b = low.y + radius, high.y - radius
        if b - a < 1e-3:
            return holder, CollisionSphere(0, (low.y + high.y) / 2, 0, max(radius, (high.y - low.y) / 2))
        return holder, CollisionCapsule(Point3(0, a, 0), Point3(0, b, 0), radius)
    parts = [c for c in joint.getChildren() if not c.getName().startswith(("joint-", "bone-", BODY_PREFIX))]
    boxes = [b for b in (p.getTightBounds(joint) for p in parts) if b is not None]
    if not boxes:
        return None
    low = Point3(*(min(b[0][k] for b in boxes) for k in range(3)))
    high = Point3(*(max(b[1][k] for b in boxes) for k in range(3)))
    centre = (low + high) / 2
    return joint, CollisionSphere(centre, max(high - low) / 2)


class BodyContacts:
    """The avatar's bones in ``segments`` (avatar joint names; unknown names skipped) against the touchable objects
    under ``world``. The solids are rebuilt when the avatar rebuilds its body (the patient's calibrated skeleton
    arriving)."""

    def __init__(self, world: NodePath, avatar: Any, segments: Iterable[str], renew_s: float = RENEW_S) -> None:
        self.world, self.avatar, self.renew_s = world, avatar, renew_s
        self.segments = [s for s in dict.fromkeys(segments)]
        self.traverser = CollisionTraverser("haptics-body")
        self.queue = CollisionHandlerQueue()
        self._bodies: dict[str, tuple[NodePath, NodePath]] = {}    # segment -> (its joint, its collision node)
        self._joints: dict[str, NodePath] = {}       # the avatar's joints of ``segments`` when the solids were made
        self._last: dict[tuple[int, str], float] = {}               # (object, segment) -> when last felt
        self.objects = 0
        self._build()

    def _build(self) -> None:
        for _, body in self._bodies.values():
            self.traverser.removeCollider(body)
            body.removeNode()
        self._bodies.clear()
        names = set(self.avatar.names()) if self.avatar is not None else set()
        self._joints = {s: self.avatar.joint(s) for s in self.segments if s in names}
        for segment in self._joints:
            found = _bone_solid(self.avatar, segment)
            if found is None:
                continue
            parent, solid = found
            cnode = CollisionNode(f"{BODY_PREFIX}{segment}")
            cnode.addSolid(solid)
            cnode.setFromCollideMask(BODY_MASK)
            cnode.setIntoCollideMask(BitMask32.allOff())
            body = parent.attachNewNode(cnode)
            self.traverser.addCollider(body, self.queue)
            self._bodies[segment] = (self.avatar.joint(segment), body)

    def rebuild(self, segments: Iterable[str] | None = None) -> None:
        """New solids (for other ``segments``: the therapist mapped the tactors elsewhere)."""
        if segments is not None:
            self.segments = list(dict.fromkeys(segments))
        self._build()

    def _rebuilt(self) -> bool:
        """The avatar drew a new body since the solids were made (its joints are other nodes now, or some are new
        or gone). A bone with no geometry to fill stays without a solid: it is not retried every frame."""
        for segment, joint in self._joints.items():
            try:
                if self.avatar.joint(segment) != joint:
                    return True
            except KeyError:
                return True
        if len(self._joints) == len(self.segments):
            return False
        names = self.avatar.names()
        return any(s in names for s in self.segments if s not in self._joints)

    def touchable(self, node: NodePath, intensity: float = 1.0, name: str = "") -> list[NodePath]:
        self.objects += 1
        return touchable(node, intensity, name)

    def step(self, now_s: float) -> list[Contact]:
        """Run the traversal once; the contacts due at ``now_s``: new ones, and resting ones every ``renew_s``."""
        if self.avatar is None or self.world is None or self.world.isEmpty():
            return []
        if self._rebuilt():
            self._build()
        if not self._bodies:
            return []
        self.queue.clearEntries()
        self.traverser.traverse(self.world)
        touching: dict[tuple[int, str], Contact] = {}
        for i in range(self.queue.getNumEntries()):
            entry = self.queue.getEntry(i)
            into = entry.getIntoNodePath()
            record = into.getNetPythonTag(TAG)
            if not isinstance(record, Touchable):
                continue
            segment = entry.getFromNodePath().getName()[len(BODY_PREFIX):]
            point = entry.getSurfacePoint(self.world)
            normal = entry.getSurfaceNormal(self.world)
            depth = (point - entry.getInteriorPoint(self.world)).length() if entry.hasInteriorPoint() else 0.0
            share = LIGHT_SHARE + (1 - LIGHT_SHARE) * min(1.0, depth / FULL_DEPTH_M)
            key = (id(record), segment)
            contact = Contact(segment, record.name, (point.x, point.y, point.z), (normal.x, normal.y, normal.z),
                              float(depth), record.intensity * share)
            held = touching.get(key)
            if held is None or contact.depth_m > held.depth_m:     # the deepest point of this touch
                touching[key] = contact
        due = []
        for key, contact in touching.items():
            if now_s - self._last.get(key, -1e18) >= self.renew_s - 1e-9:
                self._last[key] = now_s
                due.append(contact)
        for key in [k for k in self._last if k not in touching]:     # let go: the next touch is felt at once
            del self._last[key]
        return due

    def close(self) -> None:
        for _, body in self._bodies.values():
            body.removeNode()
        self._bodies.clear()
        self.traverser.clearColliders()
        self._last.clear()
