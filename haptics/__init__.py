"""Haptic feedback: modes that turn requests and the tracked body into actuator commands, and the devices that
send them (see docs/haptics.md).

- `haptics.commands`: `TactorCommand`, one pulse on one tactor;
- `haptics.layout`: `TactorLayout` / `TactorPlacement`, where each tactor sits on the avatar; `default_layout`;
- `haptics.modes`: augmentation (contacts), guidance (two tactors per DOF), saltation (eq. 6.1/6.2);
- `haptics.output`: `HapticOutput`, the output thread on the monotonic clock, with the safety rules of
  `haptics.safety` and the pulse bookkeeping of `haptics.scheduler`;
- `haptics.devices`: the vibrotactor board (our frame protocol, firmware in haptics/firmware/), bHaptics through
  its Player, the 3RD Space vest, the simulated device; each with a twin;
- ``python -m haptics saltation|stop|list``.

No Panda3D here: the game (game/haptics_service.py) feeds this from the mini-game API.

NOTE for the game side: ``haptics.from_config(outputs, source)`` (`haptics.rig_output.output_from_config`) returns
a `haptics.process.ProcessOutput` (a HapticOutput subclass with the same calls) when a device is real hardware: the
output thread and the devices then run in a child process, out of reach of the frame loop's GIL (see
docs/haptics.md, Timing). Simulated devices and twins stay in-process as before; ``process=False`` forces that.
``on_command`` is then called from a receiver thread, with the child's monotonic times; ``devices`` are the
configured (unopened) devices; read the intensities from ``state()``.

>>> import haptics
>>> out = haptics.from_config([{"type": "simulated_haptics", "name": "sleeve"}], "rig.yaml")
>>> [d.name for d in out.devices], len(haptics.default_layout(out.devices).placements)
(['sleeve'], 12)
"""
from haptics.commands import MODES, TactorCommand
from haptics.devices.base import HapticDevice, OutputConfigError
from haptics.layout import LayoutError, TactorLayout, TactorPlacement, default_layout
from haptics.output import HapticOutput
from haptics.rig_output import output_from_config as from_config

__all__ = ["MODES", "HapticDevice", "HapticOutput", "LayoutError", "OutputConfigError", "TactorCommand",
           "TactorLayout", "TactorPlacement", "default_layout", "from_config"]
