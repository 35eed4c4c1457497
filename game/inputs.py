"""What the host hands the game of the input layer: the game builds none of it, and imports none of its internals.

``host.build.build_inputs(options)`` makes these from the rig file (or the ``--connect`` client); a test may hand
in its own. The game only calls what the comments say.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from game.calibration_service import CalibrationService
from input_plugins.bus import SignalBus


@dataclass
class GameInputs:
    clock: Any                  # input_plugins.clock: a SteppedClock on a stepped run (advance(dt_s)), else monotonic
    bus: SignalBus              # where the graph publishes the patient's signals
    keys: Any                   # the keyboard as the graph reads it: update(held_actions, pressed_actions)
    graph: Any                  # open(), start(rate_hz), poll(), close(); nodes (type_name, lost, last_error)
    record_input: Callable[[Path], Any]   # start a raw input recording into a file; returns it (close())
    calibration: CalibrationService       # skeleton capture, calibration and replay on this rig
    simulator: Any | None = None          # input_plugins.capture.SimulatorControls; None: no simulated patient
    recorder: Any | None = None           # --record's recording of every sample, closed when the game quits
