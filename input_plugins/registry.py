"""Plugin discovery: every node type comes from the entry-point group ``magupta.input_plugins``.

Built-ins are registered the same way (in ``pyproject.toml``). Every entry point is loaded and checked
before any is used; a broken one is listed with its reason and refused in rigs.

>>> registry = Registry.discover()
>>> "simulated_patient" in registry.types
True
"""
from __future__ import annotations

import importlib.metadata
import inspect
import traceback
from dataclasses import dataclass

from input_plugins.node import Node

ENTRY_POINT_GROUP = "magupta.input_plugins"
BUILTIN_DISTRIBUTION = "magupta"


@dataclass
class PluginInfo:
    name: str
    origin: str                 # "built-in" or "entry point from <distribution>"
    cls: type[Node] | None
    problem: str = ""           # why it cannot be used at all (failed to load, not a Node …)

    def status(self) -> str:
        if self.problem or self.cls is None:
            return f"broken: {self.problem or 'not loaded'}"
        try:
            return self.cls.probe()
        except Exception as exc:
            return f"probe failed: {exc.__class__.__name__}: {exc}"


def _check(name: str, cls: object) -> str:
    if not (inspect.isclass(cls) and issubclass(cls, Node)):
        return f"{cls!r} is not a subclass of input_plugins.node.Node"
    if cls.type_name != name:
        return f"its type_name {cls.type_name!r} differs from the entry point name {name!r}"
    if cls.kind not in ("source", "filter", "sink"):
        return f"kind {cls.kind!r} must be source, filter or sink"
    return ""


class Registry:
    def __init__(self, plugins: dict[str, PluginInfo]) -> None:
        self.plugins = plugins

    @property
    def types(self) -> dict[str, type[Node]]:
        """The usable node types by name."""
        return {name: info.cls for name, info in self.plugins.items() if not info.problem and info.cls is not None}

    @classmethod
    def discover(cls) -> Registry:
        plugins: dict[str, PluginInfo] = {}
        for point in importlib.metadata.entry_points(group=ENTRY_POINT_GROUP):
            dist = getattr(point, "dist", None)
            dist_name = dist.metadata["Name"] if dist is not None else "?"
            origin = "built-in" if dist_name == BUILTIN_DISTRIBUTION else f"entry point from {dist_name}"
            if point.name in plugins and not plugins[point.name].problem:
                plugins[f"{point.name} ({dist_name})"] = PluginInfo(point.name, origin, None,
                                                                    "a plugin of this name is already registered")
                continue
            try:
                loaded = point.load()
            except Exception as exc:
                frame = traceback.extract_tb(exc.__traceback__)[-1:]
                where = f" at {frame[0].filename}:{frame[0].lineno}" if frame else ""
                plugins[point.name] = PluginInfo(point.name, origin, None,
                                                 f"{exc.__class__.__name__}: {exc}{where}")
                continue
            plugins[point.name] = PluginInfo(point.name, origin, loaded, _check(point.name, loaded))
        return cls(plugins)
