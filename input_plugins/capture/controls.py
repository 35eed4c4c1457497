"""What the game may do to a rig's simulated patient: unplug its sensors (F8) and steer the autopilot's head.

The host finds it in the graph (``SimulatorControls.find(graph.nodes)``, None on a rig without a simulated
patient, e.g. ``--connect``) and hands it to the game, which never touches the node itself.

>>> from input_plugins.plugins.simulated import SimulatedPatientNode
>>> controls = SimulatorControls.find([SimulatedPatientNode({"autopilot": True})])
>>> controls.unplug()
>>> controls.connected
False
>>> controls.plug()
>>> controls.connected
True
>>> controls.request_head("rotation")        # the scripted patient turns the head next
>>> SimulatorControls.find([]) is None
True
"""
from __future__ import annotations

from collections.abc import Iterable
from typing import Any

SIMULATED_PATIENT = "simulated_patient"       # the rig type of the simulated patient's node


class SimulatorControls:
    """The simulated patient's switches: its sensors plugged in or not, the head axis the autopilot moves next,
    and the treadmill's speed."""

    def __init__(self, node: Any) -> None:
        self._node = node

    @classmethod
    def find(cls, nodes: Iterable[Any]) -> SimulatorControls | None:
        """The controls of the first simulated patient among ``nodes`` (a graph's), or None when it has none."""
        node = next((n for n in nodes if getattr(n, "type_name", "") == SIMULATED_PATIENT), None)
        return cls(node) if node is not None else None

    @property
    def connected(self) -> bool:
        """Whether the simulated sensors send (unplugged, every body signal goes stale and is reported lost)."""
        return bool(self._node.connected)

    def unplug(self) -> None:
        self._node.connected = False

    def plug(self) -> None:
        self._node.connected = True

    def request_head(self, axis: str | None) -> None:
        """The head movement the autopilot makes next ("flexion", "rotation", "lateral"; None: its own round).
        Without an autopilot (the patient moved by keys) there is nobody to ask, and nothing happens."""
        autopilot = self._node.autopilot
        if autopilot is not None:
            autopilot.head_request = axis

    def request_point(self, side: str, offset_m: tuple[float, float, float]) -> None:
        """Hold ``side``'s wrist at ``offset_m`` from its shoulder (x right, y forward, z up, metres) until
        `stop_pointing`: the scripted patient choosing in a menu with the body. Without an autopilot, nothing."""
        autopilot = self._node.autopilot
        if autopilot is not None:
            autopilot.point_at(side, offset_m)

    def stop_pointing(self) -> None:
        autopilot = self._node.autopilot
        if autopilot is not None:
            autopilot.stop_pointing()

    @property
    def walking_speed_kmh(self) -> float:
        """The treadmill's speed under the simulated patient."""
        return float(self._node.patient.speed_kmh)

    @walking_speed_kmh.setter
    def walking_speed_kmh(self, speed_kmh: float) -> None:
        self._node.patient.speed_kmh = speed_kmh
