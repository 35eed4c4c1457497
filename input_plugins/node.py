"""Nodes of the input graph: sources, filters and sinks (OpenTracker's sink > filter > source tree).

A node receives samples from its inputs in ``on_sample`` and passes results on with ``emit``; a source
also produces samples when polled. Every node counts what it dropped, so a corrupt packet is counted,
never fatal. A node that fails is marked lost and retried with exponential backoff by the graph,
while the rest of the graph keeps running.

A plugin is a subclass with a ``type_name`` (the rig file's ``type:``), a ``kind`` and typed ``params``::

    class Doubler(Filter):
        type_name = "doubler"
        params = {"factor": Param(float, 2.0, "multiplier")}
        def on_sample(self, sample):
            self.emit(replace(sample, value=sample.value * self.config["factor"]))
"""
from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, ClassVar

from input_plugins.clock import Clock, monotonic
from input_plugins.sample import Sample

log = logging.getLogger(__name__)

BACKOFF_START_S = 0.5
BACKOFF_MAX_S = 8.0


@dataclass(frozen=True)
class Param:
    type: type
    default: Any
    description: str = ""
    required: bool = False


class NodeError(Exception):
    """A node cannot work (device missing, library missing, bad parameter); the message says why."""


@dataclass
class Context:
    """What the graph hands every node when it is built."""

    clock: Clock = monotonic
    bus: Any = None              # the game's SignalBus, for the bus sink
    keyboard: Any = None         # the game's key state feed (input_plugins.plugins.keyboard.KeyState)
    autopilot: bool = False      # the scripted patient of --autoplay


class Node:
    type_name: ClassVar[str] = ""
    kind: ClassVar[str] = "filter"          # "source", "filter" or "sink"
    description: ClassVar[str] = ""
    params: ClassVar[dict[str, Param]] = {}

    def __init__(self, config: dict[str, Any] | None = None, context: Context | None = None) -> None:
        self.context = context or Context()
        self.config = self.validate_config(config or {})
        self.inputs: list[Node] = []
        self._outputs: list[Callable[[Sample], None]] = []
        self.dropped = 0             # malformed packets or samples dropped by this node
        self.emitted = 0
        self.lost = False            # True while a device is gone; the graph retries with backoff
        self.last_error = ""
        self.retry_at_s = 0.0
        self.backoff_s = BACKOFF_START_S

    # --- configuration ---------------------------------------------------------------------------
    @classmethod
    def validate_config(cls, config: dict[str, Any]) -> dict[str, Any]:
        unknown = sorted(set(config) - set(cls.params))
        if unknown:
            raise NodeError(f"{cls.type_name}: unknown parameters {unknown}; known: {sorted(cls.params)}")
        values = {}
        for key, param in cls.params.items():
            if key not in config:
                if param.required:
                    raise NodeError(f"{cls.type_name}: parameter {key!r} is required ({param.description})")
                values[key] = param.default
                continue
            value = config[key]
            try:
                values[key] = value if param.type is object else (
                    param.type(value) if not isinstance(value, param.type) else value)
            except (TypeError, ValueError) as exc:
                raise NodeError(f"{cls.type_name}: parameter {key!r} must be {param.type.__name__}, "
                                f"not {value!r}") from exc
        return values

    @classmethod
    def probe(cls) -> str:
        """Whether this plugin can work here: 'usable', 'simulated', 'library missing: …', 'device not found'."""
        return "usable"

    # --- wiring ----------------------------------------------------------------------------------
    def connect(self, listener: Callable[[Sample], None]) -> None:
        self._outputs.append(listener)

    def disconnect(self, listener: Callable[[Sample], None]) -> None:
        """Stop sending to ``listener``. A new list, not a removal: an emit running in the graph's thread
        finishes over the old one."""
        self._outputs = [out for out in self._outputs if out != listener]

    def add_input(self, node: Node) -> None:
        self.inputs.append(node)
        node.connect(self.on_sample)

    def emit(self, sample: Sample) -> None:
        self.emitted += 1
        for listener in self._outputs:
            listener(sample)

    # --- life cycle ------------------------------------------------------------------------------
    def open(self) -> None:
        """Acquire the device or resource. Raise NodeError (or OSError) when it is not there."""

    def poll(self, now_s: float) -> None:
        """Produce whatever is ready, without blocking."""

    def on_sample(self, sample: Sample) -> None:
        """Receive a sample from an input. Filters transform and emit; sinks consume."""

    def close(self) -> None:
        """Release the device or resource."""

    def stats(self) -> dict[str, Any]:
        return {"type": self.type_name, "emitted": self.emitted, "dropped": self.dropped, "lost": self.lost,
                "error": self.last_error}


class Source(Node):
    kind = "source"


class Filter(Node):
    kind = "filter"


class Sink(Node):
    kind = "sink"
