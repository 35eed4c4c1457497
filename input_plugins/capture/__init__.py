"""What the game's calibration assistant records from, and the simulated patient's controls: no Panda3D here.

A take is the points a passive tracker sees during one gym motion, (frames, channels, 3) in mm:

- `SimulatedCapture`: the simulated patient's gym motion in front of a simulated tracker (the default rig);
- `StreamCapture`: every ``mocap.points`` frame a rig's ``marker_source`` emits while a take runs;
- `SimulatorControls`: unplug the simulated patient's sensors, or tell its autopilot where to move the head.

The host (``host.build``) picks the capture for the rig and hands it to the game; the game never imports this.
"""
from input_plugins.capture.controls import SimulatorControls
from input_plugins.capture.simulated import LAB, SimulatedCapture
from input_plugins.capture.stream import StreamCapture

__all__ = ["LAB", "SimulatedCapture", "SimulatorControls", "StreamCapture"]
