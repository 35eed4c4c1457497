"""Rig files: the input graph as a YAML tree, sink > filter > source (as in OpenTracker).

::

    schema: 1
    description: The simulated patient, driven by the keyboard
    graph:                      # one sink tree, or a list of them
      type: bus                 # the game's signal bus
      inputs:
        - type: simulated_patient
          inputs:
            - type: keyboard

A node given ``id: name`` can be used again elsewhere as ``{ref: name}`` (one device, two readers).
An unknown type is refused with the list of known types, the file and the line.

>>> import tempfile, pathlib
>>> path = pathlib.Path(tempfile.mkdtemp()) / "r.yaml"
>>> _ = path.write_text("schema: 1\\ngraph:\\n  type: bus\\n  inputs:\\n    - type: warp_drive\\n")
>>> try:
...     load_rig(path, Registry.discover(), Context())
... except RigError as e:
...     print(str(e).split(": unknown")[0].endswith("r.yaml:5"))
True
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

from input_plugins.graph import Graph
from input_plugins.node import Context, Node, NodeError
from input_plugins.registry import Registry

RIGS_DIR = Path(__file__).resolve().parent.parent / "rigs"
DEFAULT_RIG = RIGS_DIR / "simulated.yaml"
_STRUCTURE_KEYS = {"type", "inputs", "__line__", "id"}


class RigError(Exception):
    def __init__(self, path: Path | str, line: int | None, message: str) -> None:
        self.path, self.line = str(path), line
        super().__init__(f"{path}:{line}: {message}" if line else f"{path}: {message}")


class _LineLoader(yaml.SafeLoader):
    """Remembers the line of every mapping, so errors can point at it."""


def _mapping_with_line(loader: yaml.SafeLoader, node: yaml.MappingNode) -> dict:
    mapping = loader.construct_mapping(node, deep=True)
    mapping["__line__"] = node.start_mark.line + 1
    return mapping


_LineLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _mapping_with_line)


def read_rig(path: Path) -> dict[str, Any]:
    path = Path(path)
    try:
        data = yaml.load(path.read_text(encoding="utf-8"), Loader=_LineLoader)
    except OSError as exc:
        raise RigError(path, None, f"cannot be read: {exc.strerror}") from exc
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        raise RigError(path, mark.line + 1 if mark else None, f"is not valid YAML: {exc}") from exc
    if not isinstance(data, dict) or "graph" not in data:
        raise RigError(path, None, "needs a top-level `graph:` (a sink with its inputs)")
    if data.get("schema", 1) != 1:
        raise RigError(path, data.get("__line__"), f"schema {data.get('schema')} is newer than this version reads")
    return data


def _build(spec: Any, path: Path, registry: Registry, context: Context, parent_kind: str | None,
           named: dict[str, Node]) -> Node:
    if isinstance(spec, dict) and "ref" in spec:
        # `{ref: body}` reuses the node defined with `id: body` (OpenTracker's DEF/USE): one device, two readers.
        if spec["ref"] not in named:
            raise RigError(path, spec.get("__line__"), f"ref {spec['ref']!r} names no node defined above with `id:`; "
                           f"defined: {sorted(named) or 'none'}")
        return named[spec["ref"]]
    if not isinstance(spec, dict) or "type" not in spec:
        line = spec.get("__line__") if isinstance(spec, dict) else None
        raise RigError(path, line, "every node needs a `type:`")
    line, type_name = spec["__line__"], spec["type"]
    if not isinstance(type_name, str):
        raise RigError(path, line, f"`type:` must be a node type name, not {type_name!r}")
    types = registry.types
    if type_name not in types:
        broken = registry.plugins.get(type_name)
        why = f" (the plugin is broken: {broken.problem})" if broken and broken.problem else ""
        raise RigError(path, line, f"unknown node type {type_name!r}{why}; known types: {', '.join(sorted(types))}")
    cls = types[type_name]
    if parent_kind is None and cls.kind != "sink":
        raise RigError(path, line, f"{type_name!r} is a {cls.kind}; the top of a tree must be a sink (e.g. bus)")
    if parent_kind is not None and cls.kind == "sink":
        raise RigError(path, line, f"{type_name!r} is a sink; sinks go at the top of a tree, not among inputs")
    inputs = spec.get("inputs") or []
    if not isinstance(inputs, list):
        raise RigError(path, line, "`inputs:` must be a list of nodes")
    if cls.kind == "source" and inputs:
        raise RigError(path, line, f"{type_name!r} is a source and takes no inputs")
    config = {k: _strip(v) for k, v in spec.items() if k not in _STRUCTURE_KEYS}
    try:
        node = cls(config, context)
    except NodeError as exc:
        raise RigError(path, line, str(exc)) from exc
    for child in inputs:
        node.add_input(_build(child, path, registry, context, cls.kind, named))
    if "id" in spec:
        if spec["id"] in named:
            raise RigError(path, line, f"id {spec['id']!r} is used twice")
        named[str(spec["id"])] = node
    return node


def _strip(value: Any) -> Any:
    """Parameter values without the line bookkeeping."""
    if isinstance(value, dict):
        return {k: _strip(v) for k, v in value.items() if k != "__line__"}
    if isinstance(value, list):
        return [_strip(v) for v in value]
    return value


def load_rig(path: Path, registry: Registry, context: Context) -> Graph:
    """Read a rig file and build its graph (not opened yet)."""
    path = Path(path)
    data = read_rig(path)
    trees = data["graph"] if isinstance(data["graph"], list) else [data["graph"]]
    named: dict[str, Node] = {}
    sinks = [_build(tree, path, registry, context, None, named) for tree in trees]
    return Graph(sinks, name=path.stem)
