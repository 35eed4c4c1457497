"""A periodic look inside a long run: resident memory and the length of every queue and buffer, as JSON lines.

The soak benchmark (``python -m bench soak``) runs the game with ``main.py --soak-stats FILE``; every
``every_s`` game seconds this writes one line to FILE::

    {"game_s": 10.0, "rss_mb": 412.3, "children_rss_mb": 180.4, "python_objects": 812345,
     "live": {"scenes.ship.ShipScene": 1, ...},
     "panda": {"render_nodes": 120, "gui_widgets": 40, "vertex_data_kb": 6470, ...},
     "queues": {"graph.nodes.3:mocap_tracker.session.milliseconds": 600, ...},
     "buffers": {"timer.logic_ms.ship": 300, ...}}

``live`` counts the live instances of each of the project's classes and ``panda`` what Panda3D holds (scene-graph
nodes, textures, tasks, events), so memory that grows with every visit of a scene points at what is not freed.
``queues`` are the containers of the input side (every node of the input graph, the bus, the input recorders),
``buffers`` those of the game's long-lived services (session data and log, notices, frame timer, flow). Both are
found by walking the objects' attributes (a few levels deep) rather than named one by one, so a queue a plugin
adds later (a speech or TCP node's) is measured without changing this file. A size is ``len()`` of a list, dict,
set, deque or bytearray, ``qsize()`` of a ``queue.Queue``, ``size`` of a numpy array.

>>> class Node:
...     def __init__(self): self.backlog, self.name = [1, 2, 3], "n"
>>> container_sizes({"node": Node()})
{'node.backlog': 3}
>>> container_sizes({"per_scene": {"ship": [1.0, 2.0]}})
{'per_scene': 1, 'per_scene.ship': 2}
"""
from __future__ import annotations

import collections
import gc
import json
import os
import queue
import time
from pathlib import Path
from typing import Any

MAX_DEPTH = 6           # attribute levels below a root: graph -> nodes -> node -> session -> parameters -> log
MAX_ITEMS = 32          # a container with more items is measured but not walked into (its items are data)
PROJECT_PACKAGES = ("host.", "scenes.", "minigames.", "game.", "profiles.", "assets.", "input_plugins.", "mocap.",
                    "durable.")
_NOT_WALKED = ("direct.", "panda3d.", "threading", "logging", "socket", "ssl", "io", "_io", "numpy")


def rss_mb() -> float:
    """This process's resident memory in MB (psutil when installed, else ``/proc/self/status``)."""
    try:
        import psutil
        return psutil.Process().memory_info().rss / 1e6
    except ImportError:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) * 1024 / 1e6
        raise RuntimeError("no psutil and no VmRSS in /proc/self/status: cannot measure memory") from None


def children_rss_mb() -> float:
    """The resident memory in MB of this process's children, theirs included (the tracker's process, a camera's),
    so that memory moved out of the game's process is still counted; 0 when there are none."""
    try:
        import psutil
        total = 0.0
        for child in psutil.Process().children(recursive=True):
            try:
                total += child.memory_info().rss / 1e6
            except psutil.Error:        # it ended between the listing and the look
                continue
        return total
    except ImportError:
        return _children_rss_mb_from_proc()


def _children_rss_mb_from_proc() -> float:
    """`children_rss_mb` from ``/proc`` (no psutil): every process whose chain of parents reaches this one."""
    parents: dict[int, int] = {}
    rss: dict[int, float] = {}
    for folder in Path("/proc").iterdir():
        if not folder.name.isdigit():
            continue
        try:
            status = (folder / "status").read_text().splitlines()
        except OSError:
            continue
        fields = dict(line.split(":", 1) for line in status if ":" in line)
        pid = int(folder.name)
        parents[pid] = int(fields.get("PPid", "0").strip() or 0)
        rss[pid] = int(fields.get("VmRSS", "0 kB").split()[0]) * 1024 / 1e6
    me, total = os.getpid(), 0.0
    for pid in parents:
        ancestor, seen = parents[pid], 0
        while ancestor not in (0, 1, me) and ancestor in parents and seen < 64:
            ancestor, seen = parents[ancestor], seen + 1
        if ancestor == me and pid != me:
            total += rss[pid]
    return total


def _module_of(value: Any) -> str:
    """The module of ``value``'s class ('' for the few types whose ``__module__`` is not a string)."""
    module = getattr(type(value), "__module__", "")
    return module if isinstance(module, str) else ""


def _size(value: Any) -> int | None:
    if isinstance(value, (list, dict, set, frozenset, collections.deque, bytearray)):
        return len(value)
    if isinstance(value, queue.Queue):
        return value.qsize()
    size = getattr(value, "size", None)
    if _module_of(value) == "numpy" and isinstance(size, int):
        return size
    return None


def _walkable(value: Any) -> bool:
    module = _module_of(value)
    return hasattr(value, "__dict__") and not isinstance(value, type) and not callable(value) \
        and not module.startswith(_NOT_WALKED)


def container_bounds(roots: dict[str, Any], max_depth: int = MAX_DEPTH, skip: tuple = ()) -> dict[str, int]:
    """``{"root.attr": maxlen}`` for every deque with a bound among the containers :func:`container_sizes` finds
    (a container that fills up to its bound is not growing without limit).

    >>> import collections
    >>> class Log: pass
    >>> log = Log(); log.recent = collections.deque(maxlen=5); log.all = []
    >>> container_bounds({"log": log})
    {'log.recent': 5}
    """
    return {path: bound for path, bound in _walk(roots, max_depth, skip)[1].items()}


def container_sizes(roots: dict[str, Any], max_depth: int = MAX_DEPTH, skip: tuple = ()) -> dict[str, int]:
    """``{"root.attr.attr": size}`` for every container reachable from ``roots`` through attributes (and the items
    of small lists and dicts), each object once, named by its shortest path (the walk is breadth-first, so a
    node reached early through a long path is still walked from its short one). Objects in ``skip`` are not
    entered (e.g. the app, which every service points back to)."""
    return _walk(roots, max_depth, skip)[0]


def _walk(roots: dict[str, Any], max_depth: int, skip: tuple) -> tuple[dict[str, int], dict[str, int]]:
    """The sizes of :func:`container_sizes` and the bounds of :func:`container_bounds`, in one walk."""
    sizes: dict[str, int] = {}
    bounds: dict[str, int] = {}
    seen: set[int] = {id(value) for value in skip}
    todo: collections.deque[tuple[str, Any, int]] = collections.deque(
        (name, root, 0) for name, root in roots.items() if root is not None)
    while todo:
        path, value, depth = todo.popleft()
        if id(value) in seen:
            continue
        seen.add(id(value))
        size = _size(value)
        if size is not None:
            sizes[path] = size
            if isinstance(value, collections.deque) and value.maxlen is not None:
                bounds[path] = value.maxlen
            if depth < max_depth and size <= MAX_ITEMS and isinstance(value, (list, dict)):
                items = value.items() if isinstance(value, dict) else enumerate(value)
                for key, item in items:
                    if _walkable(item) or _size(item) is not None:     # a node, or a list in a dict of lists
                        label = f"{key}:{item.type_name}" if getattr(item, "type_name", "") else str(key)
                        todo.append((f"{path}.{label}", item, depth + 1))
        elif depth < max_depth and _walkable(value):
            todo.extend((f"{path}.{name}", attribute, depth + 1) for name, attribute in list(vars(value).items()))
    return sizes, bounds


def live_instances(objects: list) -> dict[str, int]:
    """How many instances of each of the project's own classes are alive (a scene that is never freed shows as a
    count that climbs with every visit).

    >>> class Scene: pass
    >>> Scene.__module__ = "scenes.demo"
    >>> kept = [Scene(), Scene()]
    >>> live_instances(gc.get_objects() + kept)["scenes.demo.Scene"] >= 2
    True
    """
    counts: dict[str, int] = {}
    for value in objects:
        module = _module_of(value)
        if module.startswith(PROJECT_PACKAGES):
            name = f"{module}.{type(value).__qualname__}"
            counts[name] = counts.get(name, 0) + 1
    return counts


class SoakProbe:
    """Samples ``app`` every ``every_s`` game seconds into ``path`` (JSON lines, flushed at once so the benchmark
    can follow the run). Attach it after the app is built: ``SoakProbe(app, path).attach()``."""

    def __init__(self, app, path: Path, every_s: float = 10.0) -> None:
        self.app, self.path, self.every_s = app, Path(path), every_s
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = open(self.path, "w", encoding="utf-8")
        self._next_s = 0.0
        self._started_wall = time.monotonic()

    def attach(self) -> None:
        self.app.base.taskMgr.add(self._task, "magupta-soak-probe", sort=1)   # after the frame's logic (sort 0)

    def _task(self, task):
        if getattr(self.app, "_stopped", False):     # the run just ended: one last look, after the app closed
            self.write(self.app.run_seconds(), at_exit=True)
            self._file.close()
            return task.done
        game_s = self.app.run_seconds()
        if game_s >= self._next_s:
            self._next_s += self.every_s
            self.write(game_s)
        return task.cont

    def sample(self, game_s: float) -> dict[str, Any]:
        app = self.app
        started = time.perf_counter()
        session_data = getattr(app, "session_data", None)
        inputs = {"graph": app.graph, "bus": app.bus, "recorder": app.recorder,
                  "session_recorder": getattr(session_data, "recorder", None)}
        game = {"session_data": session_data, "session": app.session, "notices": app.notices, "timer": app.timer,
                "flow": app.flow, "controls": app.controls}
        sizes, bounds = _walk({**inputs, **game}, MAX_DEPTH, (app,))   # one walk: what both share counts once
        queues = {k: v for k, v in sizes.items() if k.split(".", 1)[0] in inputs}
        resident_mb, children_mb = rss_mb(), children_rss_mb()     # memory as the game holds it, before collecting
        # A scene left behind in a reference cycle waits for the collector's oldest generation, which can take
        # minutes of play: without a full collection first, such garbage counts as alive and looks like a leak.
        # After it, only what something still holds is counted.
        collected = gc.collect()
        objects = gc.get_objects()
        return {"game_s": round(game_s, 3), "wall_s": round(time.monotonic() - self._started_wall, 3),
                "rss_mb": round(resident_mb, 2), "children_rss_mb": round(children_mb, 2),
                "python_objects": len(objects), "garbage_collected": collected, "live": live_instances(objects),
                "panda": self.panda_counts(), "probe_ms": round((time.perf_counter() - started) * 1000, 2),
                "queues": queues, "buffers": {k: v for k, v in sizes.items() if k not in queues}, "bounds": bounds}

    def panda_counts(self) -> dict[str, int]:
        """What Panda3D holds: nodes in the 3-D and 2-D scene graphs, DirectGUI widgets not yet destroyed (removing
        a widget's node does not unregister it), the vertex data alive (geometry of a removed scene that something
        still holds, e.g. a Python tag pointing into its own subtree, a cycle Python's collector cannot see),
        textures, tasks, events listened to."""
        from direct.gui.DirectGuiBase import DirectGuiWidget
        from panda3d.core import GeomVertexArrayData, TexturePool
        base = self.app.base
        vertex_bytes = (GeomVertexArrayData.getIndependentLru().getTotalSize()
                        + GeomVertexArrayData.getSmallLru().getTotalSize())
        return {"render_nodes": base.render.findAllMatches("**").getNumPaths(),
                "aspect2d_nodes": base.aspect2d.findAllMatches("**").getNumPaths(),
                "gui_widgets": len(DirectGuiWidget.guiDict), "vertex_data_kb": round(vertex_bytes / 1000),
                "textures": TexturePool.findAllTextures().getNumTextures(),
                "tasks": len(base.taskMgr.getAllTasks()), "events": len(base.messenger.getEvents())}

    def write(self, game_s: float, at_exit: bool = False) -> None:
        sample = self.sample(game_s)
        if at_exit:
            sample["at_exit"] = True        # after the session closed (its C3D built): not a point of the curve
        self._file.write(json.dumps(sample) + "\n")
        self._file.flush()
