"""The game's signal bus as a sink: every sample becomes a named, unit-tagged signal.

Rig snippet::

    graph:
      type: bus
      rename: {pointer.raw: pointer.pose}   # optional: stream name -> signal name
      inputs: [...]
"""
from __future__ import annotations

from typing import TYPE_CHECKING

from input_plugins.node import Context, Node, NodeError, Param, Sink
from input_plugins.sample import Sample

if TYPE_CHECKING:
    from input_plugins.graph import Graph


class BusSink(Sink):
    type_name = "bus"
    description = "publishes every sample on the game's signal bus"
    params = {"rename": Param(dict, {}, "stream name -> signal name"),
              "prefix": Param(str, "", "put before every signal name")}

    def open(self) -> None:
        if self.context.bus is None:
            raise NodeError("bus: no signal bus in this process (run the rig from the game, or use tcp_server)")

    def on_sample(self, sample: Sample) -> None:
        bus = self.context.bus
        if bus is None:
            return
        name = self.config["prefix"] + self.config["rename"].get(sample.stream, sample.stream)
        bus.publish(name, sample.scalar(), sample.unit or None, sample.time_s)


def bus_graph(sources: list[Node], context: Context, name: str = "bus") -> Graph:
    """The smallest useful graph: ``sources`` straight into the bus (``--connect``, replay, tests)."""
    from input_plugins.graph import Graph
    sink = BusSink({}, context)
    for source in sources:
        sink.add_input(source)
    return Graph([sink], name=name)
