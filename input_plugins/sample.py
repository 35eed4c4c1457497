"""A sample: one stream's values at one time, with channel metadata (like an LSL stream's info).

>>> s = Sample(1.5, "gait.speed_kmh", 3.2, unit="km/h")
>>> s.scalar()
3.2
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any


@dataclass(frozen=True)
class ChannelInfo:
    label: str
    unit: str = ""
    type: str = ""          # e.g. "EMG", "position", "command"


@dataclass(frozen=True)
class Sample:
    time_s: float           # the process clock (input_plugins.clock) when the value was true
    stream: str             # the stream name; the bus sink publishes it under this name by default
    value: Any              # a number, a tuple/list of numbers, a string or a mapping (the pose)
    unit: str = ""
    channels: tuple[ChannelInfo, ...] = field(default=())

    def scalar(self) -> Any:
        """The value itself, or its only element when it is a one-element sequence."""
        if isinstance(self.value, (list, tuple)) and len(self.value) == 1:
            return self.value[0]
        return self.value
