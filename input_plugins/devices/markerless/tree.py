"""A node of the markerless tree (5.4.2, 5.4.3.2): its children (cells or nodes), merged frame by frame.

The rig file gives the tree as nested lists; an entry with ``cell:`` is a sensor, one with ``node:`` a node with
``children:`` of its own::

    tree:
      - node: room_a            # a node in its own process, merging its cells with its fuser
        process: true
        fuser: filtered         # thesis | filtered (default: the root's)
        children:
          - cell: kinect_1
            type: simulated_depth_sensor
            process: true       # each cell its own process (false: inside its node's process)
            position_m: [2.5, 0.0, 1.3]
            yaw_deg: 180
      - cell: webcam_1          # a cell straight under the root (Fig. 5.2 a)
        type: webcam
      - node: room_b            # a node on another machine (5.4.3.2 a), started there by hand with these
        remote: true            # endpoints (`input_plugins.devices.markerless.process.RemoteChild`)
        bind: 0.0.0.0           # where to listen for it (default 127.0.0.1)
        port: 5800              # its trigger port; its data comes on 5801

What a `TreeNode` does with them, as the thesis's node does:

- every trigger from its parent (the graph's time, and the simulated world's truth) goes on to every child;
- a frame is merged once every live child has answered it (a free-running child is not waited for), or
  ``wait_s`` after the trigger (a stepped clock waits ``lockstep_s``), with B's fuser
  (`mocap.markerless.fusion`): one `PoseMessage` upward whose ``sources`` are its children's latest messages;
- a child with no update for two frames is left out (its old data is invalid); an empty pose clears it (empty
  poses are otherwise ignored in the merge);
- a child process that died, or stayed silent for ``silent_s`` while it owed frames, is stopped and restarted
  with backoff (0.5 s doubling to 8 s), reconnecting to the same endpoints; its messages count again once it has
  said hello.

>>> specs = parse_tree([{"cell": "k1", "type": "simulated_depth_sensor", "position_m": [1, 2]}])
Traceback (most recent call last):
...
ValueError: tree[0] (cell k1): position_m must be [x, y, z] in metres, got [1, 2]
>>> parse_tree([{"node": "room", "children": [{"cell": "k1", "type": "webcam", "process": False}]}],
...            processes=True)[0]["children"][0]["process"]
False
"""
from __future__ import annotations

import logging
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from input_plugins.devices.markerless import wire
from input_plugins.devices.markerless.process import ChildProcess, InProcessChild, RemoteChild

if TYPE_CHECKING:
    from mocap.markerless.pose import PoseMessage

log = logging.getLogger(__name__)

BACKOFF_START_S = 0.5
BACKOFF_MAX_S = 8.0
VALID_FRAMES = 2          # 5.4.3.2: "if no update arrives for two frames, the old data is considered invalid"
MAX_PENDING = 64          # frames waiting for a merge, at most (a stalled child cannot grow the node without end)
FUSERS = ("thesis", "filtered", "best")
NODE_KEYS = {"node", "process", "port", "fuser", "children", "wait_s", "remote", "bind"}
LINK_KEYS = {"cell", "type", "process", "port", "remote", "bind"}


def make_fuser(name: str, rate_hz: float) -> Any:
    """B's fuser by rig name: ``thesis`` (5.4.3.2's confidence-sorted interpolation) or ``filtered``/``best``."""
    if name == "thesis":
        from mocap.markerless.fusion.thesis import ThesisFuser
        return ThesisFuser()
    if name in ("filtered", "best"):
        from mocap.markerless.fusion.filtered import FilteredFuser
        return FilteredFuser(rate_hz=rate_hz)
    raise ValueError(f"fuser {name!r}; fix: one of {', '.join(FUSERS)}")


#: Tests and benchmarks may put a factory here (name -> callable(rate_hz) -> fuser) to try another merge.
FUSER_FACTORIES: dict[str, Callable[[float], Any]] = {}


def parse_tree(entries: Any, processes: bool = True, where: str = "tree") -> list[dict[str, Any]]:
    """The rig's tree as child specs (``role`` cell|node, ``process`` filled in); ValueError naming the entry, the
    field and the fix for anything wrong. Cell options are checked against the cell kind's."""
    from input_plugins.devices.markerless.cells import _POSE_KEYS, CELL_TYPES
    if not isinstance(entries, list) or not entries:
        raise ValueError(f"{where}: a list of cells (`cell: NAME`, `type: KIND`) and nodes (`node: NAME`, "
                         "`children: [...]`) is needed")
    out, names = [], set()
    for k, entry in enumerate(entries):
        here = f"{where}[{k}]"
        if not isinstance(entry, dict) or ("cell" in entry) == ("node" in entry):
            raise ValueError(f"{here}: each entry is either a cell (`cell: NAME`) or a node (`node: NAME`)")
        role = "cell" if "cell" in entry else "node"
        name = entry[role]
        if not isinstance(name, str) or not name:
            raise ValueError(f"{here}: `{role}:` must be a name, got {name!r}")
        if name in names:
            raise ValueError(f"{here}: the name {name!r} is used twice under one parent; fix: name each child")
        names.add(name)
        here = f"{here} ({role} {name})"
        process = entry.get("process", processes)
        if not isinstance(process, bool):
            raise ValueError(f"{here}: process must be true or false, got {process!r}")
        port = entry.get("port", 0)
        if isinstance(port, bool) or not isinstance(port, int) or not (port == 0 or 1024 <= port < 65535):
            raise ValueError(f"{here}: port must be 0 (free ports) or 1024..65534, got {port!r}")
        spec: dict[str, Any] = {"role": role, role: name, "process": process, "port": port}
        remote = entry.get("remote", False)
        if remote:
            # Run by hand on another machine: only where to listen for it is configured here.
            if not port:
                raise ValueError(f"{here}: a remote {role} needs `port:` (its trigger port; data on port + 1), the "
                                 "endpoints it is started with")
            extra = sorted(set(entry) - {role, "remote", "bind", "port", "process"})
            if extra:
                raise ValueError(f"{here}: a remote {role} is configured on its own machine; {extra[0]!r} goes "
                                 "in the spec it is started with there")
            spec.update(remote=True, bind=str(entry.get("bind", "127.0.0.1")), process=True)
            if role == "node":
                spec["children"] = []
            out.append(spec)
            continue
        if role == "cell":
            kind = entry.get("type")
            if kind not in CELL_TYPES:
                raise ValueError(f"{here}: type {kind!r} is not a cell; fix: one of {', '.join(sorted(CELL_TYPES))}")
            known = set(CELL_TYPES[str(kind)].options) | set(_POSE_KEYS)
            extra = sorted(set(entry) - LINK_KEYS - known)
            if extra:
                raise ValueError(f"{here}: unknown field {extra[0]!r} for a {kind}; known: "
                                 f"{', '.join(sorted(known | LINK_KEYS))}")
            position = entry.get("position_m", [0.0, 0.0, 1.3])
            if (not isinstance(position, list) or len(position) != 3
                    or not all(isinstance(v, int | float) and not isinstance(v, bool) for v in position)):
                raise ValueError(f"{here}: position_m must be [x, y, z] in metres, got {position!r}")
            for key in ("yaw_deg", "pitch_deg"):
                value = entry.get(key, 0.0)
                if isinstance(value, bool) or not isinstance(value, int | float):
                    raise ValueError(f"{here}: {key} must be a number of degrees, got {value!r}")
            spec.update({key: value for key, value in entry.items() if key not in ("cell", "process", "port")})
        else:
            extra = sorted(set(entry) - NODE_KEYS)
            if extra:
                raise ValueError(f"{here}: unknown field {extra[0]!r} for a node; known: "
                                 f"{', '.join(sorted(NODE_KEYS))}")
            fuser = entry.get("fuser")
            if fuser is not None and fuser not in FUSERS:
                raise ValueError(f"{here}: fuser {fuser!r}; fix: one of {', '.join(FUSERS)}")
            if fuser is not None:
                spec["fuser"] = fuser
            if "wait_s" in entry:
                spec["wait_s"] = float(entry["wait_s"])
            # A node's own children default to in-process only when the node says so; otherwise the root's default.
            spec["children"] = parse_tree(entry.get("children"), processes, f"{here}.children")
        out.append(spec)
    return out


def cells_of(specs: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """Every cell spec under ``specs`` (depth first)."""
    out = []
    for spec in specs:
        out.extend([spec] if spec["role"] == "cell" else cells_of(spec["children"]))
    return out


@dataclass
class Merged:
    """One merged frame: the message upward and when its oldest (and newest) fresh cell message left its cell."""
    frame: int
    message: PoseMessage
    origin_s: float
    newest_s: float = 0.0
    origins_s: list[float] = field(default_factory=list)     # every fresh cell message's send time


@dataclass
class Child:
    """A node's view of one child: its process (or in-process worker) and what it has sent."""
    spec: dict[str, Any]
    handle: ChildProcess | InProcessChild
    name: str
    ready: bool = False
    triggered: bool = True
    role: str = "cell"
    latest: PoseMessage | None = None
    latest_origin_s: float = 0.0
    arrived_frame: int = -10          # the node's last triggered frame when the latest message came
    answered: int = -1                # the last trigger frame it answered
    last_message_s: float = field(default_factory=time.monotonic)
    owing_since_s: float | None = None
    frames: int = 0
    gaps: int = 0                     # triggers sent and never answered (lost on the way, or skipped)
    restarts: int = 0
    dead: bool = False
    error: str = ""
    retry_at_s: float = 0.0
    backoff_s: float = BACKOFF_START_S
    sent: int = 0
    remote: bool = False              # run by hand on another machine: not waited for at open, never started here

    def stats(self) -> dict[str, Any]:
        return {"name": self.name, "role": self.role, "pid": self.handle.pid, "frames": self.frames,
                "triggers": self.sent, "unanswered": self.gaps, "restarts": self.restarts, "dead": self.dead,
                "error": self.error}


class TreeNode:
    """A node: starts its children, triggers them, merges their answers, restarts the dead ones."""

    def __init__(self, name: str, children: list[dict[str, Any]], fuser: str = "filtered", rate_hz: float = 30.0,
                 wait_s: float | None = None, lockstep_s: float = 10.0, silent_s: float = 2.0,
                 startup_s: float = 60.0) -> None:
        self.name = name
        self.specs = children
        self.fuser_name = fuser
        self.rate_hz = float(rate_hz)
        self.wait_s = float(wait_s) if wait_s is not None else VALID_FRAMES / self.rate_hz
        self.lockstep_s, self.silent_s, self.startup_s = float(lockstep_s), float(silent_s), float(startup_s)
        self.children: list[Child] = []
        self.fuser: Any = None
        self._pending: dict[int, tuple[float, float, bool]] = {}     # frame -> (time_s, trigger wall, lockstep)
        self.frame = -1                  # the last frame triggered
        self.merged = 0
        self.merged_last = -1
        self.decode_errors = 0
        self.incomplete = 0              # frames merged without every live child's answer (one was late)
        self.fuser_errors = 0

    @classmethod
    def from_spec(cls, spec: dict[str, Any]) -> TreeNode:
        """A node process's node from its spec (what `parse_tree` gave, plus the root's settings)."""
        return cls(str(spec["node"]), list(spec["children"]), fuser=str(spec.get("fuser", "filtered")),
                   rate_hz=float(spec.get("rate_hz", 30.0)), wait_s=spec.get("wait_s"),
                   lockstep_s=float(spec.get("lockstep_s", 10.0)), silent_s=float(spec.get("silent_s", 2.0)),
                   startup_s=float(spec.get("startup_s", 60.0)))

    def child_spec(self, spec: dict[str, Any]) -> dict[str, Any]:
        """What a child is started with: a node's children inherit this node's settings."""
        if spec["role"] != "node":
            return spec
        return {"rate_hz": self.rate_hz, "lockstep_s": self.lockstep_s, "silent_s": self.silent_s,
                "startup_s": self.startup_s, "fuser": self.fuser_name, **spec}

    # --- life cycle -----------------------------------------------------------------------------------------------
    def open(self) -> None:
        self.close()
        factory = FUSER_FACTORIES.get(self.fuser_name)
        self.fuser = factory(self.rate_hz) if factory else make_fuser(self.fuser_name, self.rate_hz)
        if hasattr(self.fuser, "set_sensor_position"):
            # A hidden limb's depth is corrected along each sensor's line of sight when the fuser knows where the
            # sensor stands (the rig's pose of each cell; a node's cells are placed by that node's own fuser).
            for spec in self.specs:
                if spec.get("role") == "cell" and "position_m" in spec:
                    self.fuser.set_sensor_position(str(spec["cell"]), spec["position_m"])
        try:
            for spec in self.specs:
                full = self.child_spec(spec)
                handle: ChildProcess | InProcessChild
                if spec.get("remote"):
                    handle = RemoteChild(full, int(spec["port"]), str(spec.get("bind", "127.0.0.1")))
                elif spec.get("process", True):
                    handle = ChildProcess(full, int(spec.get("port", 0)))
                else:
                    handle = InProcessChild(full)
                self.children.append(Child(full, handle, str(full.get(full["role"])), role=str(full["role"]),
                                           remote=bool(spec.get("remote"))))
            self._wait_ready()
        except BaseException:
            self.close()
            raise

    def _wait_ready(self) -> None:
        deadline = time.monotonic() + self.startup_s
        while not all(child.ready or child.remote for child in self.children):
            for child in self.children:
                if not child.ready and not child.remote:
                    self._receive(child, 0.05)
                    if child.error:
                        raise ConnectionError(f"markerless {self.name}: {child.role} {child.name}: {child.error}")
                    if not child.handle.alive:
                        raise ConnectionError(f"markerless {self.name}: {child.role} {child.name}: its process "
                                              "exited")
            if time.monotonic() > deadline:
                waiting = [c.name for c in self.children if not c.ready and not c.remote]
                raise ConnectionError(f"markerless {self.name}: {waiting} did not start within {self.startup_s:g} s;"
                                      " fix: raise startup_s, or check the sensors")

    def close(self) -> None:
        children, self.children = self.children, []
        if children:
            self._closed = children          # their figures stay for stats() after closing
        for child in children:
            try:
                child.handle.close()
            except Exception as exc:
                log.warning("markerless %s: closing %s: %s", self.name, child.name, exc)
        self._pending.clear()

    def sockets(self) -> list[Any]:
        """The data sockets of the process children (a node process polls them with its trigger)."""
        return [s for s in (child.handle.socket() for child in self.children) if s is not None]

    # --- triggers -------------------------------------------------------------------------------------------------
    def trigger(self, frame: int, time_s: float, people: list[dict[str, Any]] | None = None,
                lockstep: bool = False) -> None:
        self.trigger_wire({"frame": frame, "time_s": time_s, "lockstep": lockstep},
                          wire.encode_trigger(frame, time_s, people, lockstep))

    def trigger_wire(self, message: dict[str, Any], raw: bytes | None = None) -> None:
        """Pass a trigger on to every live child (the bytes as they came: a node does not re-encode the world)."""
        frame, time_s, lockstep = int(message["frame"]), float(message["time_s"]), bool(message["lockstep"])
        raw = raw if raw is not None else wire.encode_trigger(frame, time_s, message.get("people"), lockstep)
        self.frame = max(self.frame, frame)
        now = time.monotonic()
        self._pending[frame] = (time_s, now, lockstep)
        while len(self._pending) > MAX_PENDING:
            del self._pending[min(self._pending)]
        for child in self.children:
            if child.dead or (not child.ready and not child.remote):
                continue                             # a remote child is triggered until it answers: then it counts
            if child.ready and child.triggered and child.owing_since_s is None:
                child.owing_since_s = now            # silence counts from the first frame it owes
            if child.handle.send(raw):
                child.sent += 1

    def next_deadline_s(self) -> float:
        """Seconds until the oldest waiting frame is merged anyway (a node process sleeps no longer)."""
        if not self._pending:
            return 0.5
        time_s, wall, lockstep = self._pending[min(self._pending)]
        return max(0.0, wall + (self.lockstep_s if lockstep else self.wait_s) - time.monotonic())

    # --- receiving and merging -----------------------------------------------------------------------------------
    def pump(self, timeout_s: float = 0.0) -> list[Merged]:
        """Read every child, merge the frames that are complete (or waited long enough), restart dead children.
        Waits up to ``timeout_s`` for the oldest waiting frame to complete."""
        deadline = time.monotonic() + timeout_s
        out: list[Merged] = []
        while True:
            for child in self.children:
                self._receive(child, 0.0)
            out.extend(self._merge_ready())
            self.supervise()
            remaining = deadline - time.monotonic()
            if remaining <= 0 or not self._pending:
                return out
            self._wait_any(min(remaining, 0.02))

    def _wait_any(self, timeout_s: float) -> None:
        sockets = self.sockets()
        if not sockets:
            time.sleep(min(timeout_s, 0.001))
            return
        import zmq
        poller = zmq.Poller()
        for sock in sockets:
            poller.register(sock, zmq.POLLIN)
        poller.poll(int(max(1.0, timeout_s * 1000)))

    def _receive(self, child: Child, timeout_s: float) -> None:
        if child.dead:
            return
        from mocap.markerless.pose import PoseMessage, PoseMessageError
        for raw in child.handle.receive(timeout_s):
            try:
                message = wire.decode(raw)
            except wire.WireError as error:
                self.decode_errors += 1
                if self.decode_errors == 1:
                    log.warning("markerless %s: a message from %s dropped (%s)", self.name, child.name, error)
                continue
            child.last_message_s = time.monotonic()
            kind = message["kind"]
            if kind == "hello":
                child.ready, child.triggered, child.error = True, bool(message["triggered"]), ""
                child.owing_since_s = None
            elif kind == "error":
                child.error = message["message"]
                log.warning("markerless %s: %s %s: %s", self.name, child.role, child.name, child.error)
                if child.ready:
                    self._mark_dead(child, child.error)
                    return
            elif kind == "pose":
                try:
                    pose = PoseMessage.from_wire(message["pose"])
                except PoseMessageError as error:
                    self.decode_errors += 1
                    if self.decode_errors == 1:
                        log.warning("markerless %s: a pose from %s dropped (%s)", self.name, child.name, error)
                    continue
                if not child.ready:
                    # A remote child that was running before this parent (re)started says no hello: its poses do.
                    child.ready, child.triggered, child.error = True, int(message["trigger"]) >= 0, ""
                child.frames += 1
                answered = int(message["trigger"])
                if answered >= 0:
                    if answered > child.answered + 1 and child.answered >= 0:
                        child.gaps += answered - child.answered - 1
                    child.answered = max(child.answered, answered)
                child.latest, child.latest_origin_s = pose, float(message["origin_s"])
                child.arrived_frame = self.frame
                child.owing_since_s = None if (not child.triggered or child.answered >= self.frame) \
                    else child.last_message_s

    def _answered_all(self, frame: int) -> bool:
        return all(child.answered >= frame for child in self.children
                   if child.ready and not child.dead and child.triggered)

    def _merge_ready(self) -> list[Merged]:
        out = []
        now = time.monotonic()
        while self._pending:
            frame = min(self._pending)
            time_s, wall, lockstep = self._pending[frame]
            complete = self._answered_all(frame)
            if not complete and now - wall < (self.lockstep_s if lockstep else self.wait_s):
                break
            del self._pending[frame]
            if not complete:
                self.incomplete += 1
            out.append(self.merge(frame, time_s))
        return out

    def valid_sources(self, frame: int) -> list[tuple[Child, PoseMessage]]:
        """The children whose latest message still counts for ``frame`` (an update within the last two frames)."""
        return [(child, child.latest) for child in self.children
                if child.latest is not None and not child.dead and child.arrived_frame > frame - VALID_FRAMES]

    def merge(self, frame: int, time_s: float) -> Merged:
        from mocap.markerless.pose import PoseMessage
        valid = self.valid_sources(frame)
        seeing = [message for _, message in valid if message.people]     # an empty pose is not merged: it clears
        try:
            people = self.fuser.update(time_s, seeing)
        except Exception:            # a fusion bug must not stop the tree: the frame says nobody, counted
            if not self.fuser_errors:
                log.exception("markerless %s: the fuser failed on a frame; such frames merge to nobody", self.name)
            self.fuser_errors += 1
            people = []
        fresh = [child.latest_origin_s for child, _ in valid if child.arrived_frame >= frame]
        origin_s = min(fresh) if fresh else time.monotonic()
        newest_s = max(fresh) if fresh else origin_s
        self.merged += 1
        self.merged_last = frame
        return Merged(frame, PoseMessage(self.name, time_s, frame, list(people), [m for _, m in valid]), origin_s,
                      newest_s, fresh)

    # --- supervision ----------------------------------------------------------------------------------------------
    def _mark_dead(self, child: Child, why: str) -> None:
        log.warning("markerless %s: %s %s lost (%s); restarting in %.1f s", self.name, child.role, child.name, why,
                    child.backoff_s)
        child.dead, child.ready, child.error = True, False, why
        child.latest = None
        child.retry_at_s = time.monotonic() + child.backoff_s
        child.backoff_s = min(BACKOFF_MAX_S, child.backoff_s * 2)
        try:
            child.handle.stop_process()
        except Exception as exc:
            log.warning("markerless %s: stopping %s: %s", self.name, child.name, exc)

    def supervise(self) -> None:
        """Mark dead the children that died or went silent; restart the ones whose backoff has passed."""
        now = time.monotonic()
        for child in self.children:
            if child.dead:
                if now >= child.retry_at_s:
                    child.dead, child.error, child.answered = False, "", -1
                    child.owing_since_s, child.last_message_s = None, now
                    child.restarts += 1
                    child.handle.start()
                continue
            if not child.handle.alive:
                self._mark_dead(child, "its process exited")
            elif not child.ready and not child.remote and now - child.last_message_s > self.startup_s:
                self._mark_dead(child, f"no hello within {self.startup_s:g} s")
            elif child.ready and child.owing_since_s is not None and now - child.owing_since_s > self.silent_s:
                self._mark_dead(child, f"silent for {now - child.owing_since_s:.1f} s")
            elif child.ready and not child.triggered and now - child.last_message_s > (
                    self.silent_s if child.frames else self.startup_s):
                # A free-running sensor's first frame may take long (a detector's model loading): it has
                # startup_s for that one, silent_s for every one after.
                self._mark_dead(child, f"silent for {now - child.last_message_s:.1f} s")
            elif child.ready and child.restarts and child.frames and child.backoff_s > BACKOFF_START_S \
                    and now - child.retry_at_s > BACKOFF_MAX_S:
                child.backoff_s = BACKOFF_START_S       # working again for a while: the next failure starts afresh

    def stats(self) -> dict[str, Any]:
        children = self.children or getattr(self, "_closed", [])
        return {"node": self.name, "merged": self.merged, "incomplete": self.incomplete,
                "decode_errors": self.decode_errors, "fuser_errors": self.fuser_errors,
                "children": [c.stats() for c in children]}
