"""Split up: the marker sources are in `input_plugins.devices.markers` (QTM and NatNet in their own folders), the
simulated tracker and the skeleton tracker in `input_plugins.plugins.tracking`. This name stays for the code and
the installs (entry points) that still import from here."""
from input_plugins.devices.markers.source import POINTS, MarkerSource
from input_plugins.plugins.tracking import SKELETON, MocapTrackerNode, SimulatedMarkers, pose_message

__all__ = ["POINTS", "SKELETON", "MarkerSource", "MocapTrackerNode", "SimulatedMarkers", "pose_message"]
