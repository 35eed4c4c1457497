"""Where a rig's haptic output runs: in this process, or in a child process of its own for real hardware.

``process=True``: the output thread and the devices run in a child process (`haptics.process`), out of reach of
the game's GIL and at real-time priority where the OS grants it, and everything stops the moment the game process
dies. ``"auto"`` (the default): so when any device is real hardware (neither ``simulated_haptics`` nor a twin);
simulated devices and twins stay in this process, where tests step them and read the twins. ``False``: always in
this process. Either way the caller gets a `haptics.output.HapticOutput` (`ProcessOutput` is one).

>>> out = output_from_config([{"type": "simulated_haptics", "name": "sleeve"}], "rig.yaml")
>>> type(out).__name__, [d.name for d in out.devices]
('HapticOutput', ['sleeve'])
>>> output_from_config([{"type": "simulated_haptics"}], "rig.yaml", process=True).__class__.__name__
'ProcessOutput'
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from haptics.output import HapticOutput, outputs_list
from haptics.process import ProcessOutput


def runs_in_a_process(outputs: Sequence[Mapping[str, Any]]) -> bool:
    """The ``"auto"`` rule: real hardware (any device neither simulated nor a twin) gets a process of its own."""
    return any(isinstance(o, Mapping) and o.get("type") != "simulated_haptics" and not o.get("twin")
               for o in outputs)


def output_from_config(outputs: Sequence[Mapping[str, Any]] | None, source: str, process: bool | str = "auto",
                       **options: Any) -> HapticOutput:
    """The output of a rig file's ``outputs:`` list (``source``: the file, for error messages), in this process or
    a child's as ``process`` says (see the module's docstring)."""
    entries = outputs_list(outputs, source)
    if process == "auto":
        process = runs_in_a_process(entries)
    if process:
        return ProcessOutput(entries, source, **options)
    return HapticOutput.from_config(entries, source, **options)
