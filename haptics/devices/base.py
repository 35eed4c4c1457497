"""What every haptic device shares: the sink interface the output thread drives, and the rig-file entry that
builds one.

A device is told, whenever anything changes (and on its keep-alive ticks), the intensity every one of its tactors
should have *now* (`HapticDevice.send`); timing is the output thread's business, clamping too (the levels arrive
within the device's safety limits). A device that raises from ``open``, ``send`` or ``tick`` is marked lost by
the output and reopened with backoff; the others carry on.

A rig's ``outputs:`` entry (`build_device`) holds the common keys (`COMMON_KEYS`) and the device's own
(`HapticDevice.params`):

>>> device = build_device({"type": "simulated_haptics", "name": "sleeve", "tactors": 12, "max_intensity": 0.8},
...                       0, "rigs/simulated.yaml")
>>> device.name, device.tactor_count, device.limits.max_intensity
('sleeve', 12, 0.8)
>>> build_device({"type": "simulated_haptics", "tactor": 12}, 0, "rigs/simulated.yaml")  # doctest: +ELLIPSIS
Traceback (most recent call last):
...
haptics.devices.base.OutputConfigError: rigs/simulated.yaml: outputs[0] (simulated_haptics): unknown key 'tactor'; ...
"""
from __future__ import annotations

import importlib
import threading
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

from haptics.safety import SafetyLimits


class OutputConfigError(ValueError):
    """A rig file's ``outputs:`` entry that cannot be used; the message names the file, the entry, the key."""


class DeviceError(OSError):
    """A device cannot work (missing, unplugged, library missing); the output marks it lost and retries."""


@dataclass(frozen=True)
class Param:
    type: type
    default: Any
    description: str = ""


COMMON_KEYS: dict[str, Param] = {
    "type": Param(str, "", "vibrotactor_board | bhaptics | thirdspace_vest | simulated_haptics"),
    "name": Param(str, "", "the device's name in commands and the layout (defaults to the type)"),
    "tactors": Param(int, 0, "how many tactors (the device's own count by default)"),
    "twin": Param(bool, False, "talk to the device's simulated twin instead of the hardware"),
    "max_intensity": Param(float, 1.0, "safety: the highest intensity any tactor gets, 0..1"),
    "max_intensity_per_tactor": Param(dict, {}, "safety: {tactor: limit} below max_intensity"),
    "max_duty": Param(float, 1.0, "safety: the fraction of any 1 s window a tactor may be on"),
}

DEVICE_TYPES = {
    "simulated_haptics": "haptics.devices.simulated:SimulatedHaptics",
    "vibrotactor_board": "haptics.devices.vibrotactor_board:VibrotactorBoard",
    "bhaptics": "haptics.devices.bhaptics:BHapticsPlayer",
    "thirdspace_vest": "haptics.devices.thirdspace_vest:ThirdSpaceVest",
}


class HapticDevice:
    """The abstract sink. Subclasses set ``type_name``, ``default_tactors``, ``params`` and override ``open``,
    ``send``, ``close`` (and ``tick``/``next_tick_s`` when they need keep-alives, ``probe`` to say whether they
    can work here)."""

    type_name: ClassVar[str] = ""
    description: ClassVar[str] = ""
    default_tactors: ClassVar[int] = 12
    max_tactors: ClassVar[int] = 64
    params: ClassVar[dict[str, Param]] = {}

    def __init__(self, name: str = "", tactor_count: int = 0, limits: SafetyLimits | None = None,
                 config: Mapping[str, Any] | None = None, twin: bool = False) -> None:
        self.name = name or self.type_name
        self.tactor_count = tactor_count or self.default_tactors
        self.limits = limits or SafetyLimits()
        self.config: dict[str, Any] = {k: p.default for k, p in self.params.items()}
        self.config.update(config or {})
        self.twin = twin
        self.lost = False
        self.last_error = ""
        self.is_open = False
        self.frames = 0                 # sends that reached the device
        self.io_lock = threading.RLock()   # the output thread and all_off both talk to the device under it

    def open(self) -> None:
        self.is_open = True

    def send(self, intensities: dict[int, float]) -> None:
        """Every tactor's level now (tactor -> 0..1, within the limits)."""
        self.frames += 1

    def all_off(self) -> None:
        """Every motor off, now."""
        self.send({t: 0.0 for t in range(self.tactor_count)})

    def close(self) -> None:
        self.is_open = False

    def tick(self, now_s: float) -> None:
        """Keep-alives and deferred sends, called by the output thread every turn."""

    def next_tick_s(self) -> float:
        """When the device next needs ``tick`` (inf: only when something changes)."""
        return float("inf")

    @classmethod
    def probe(cls) -> str:
        """Whether the device can work here: 'usable …', 'simulated', 'library missing: …', 'device not found'."""
        return "usable"

    def describe(self) -> dict[str, Any]:
        return {"name": self.name, "type": self.type_name, "tactors": self.tactor_count, "twin": self.twin}

    def stats(self) -> dict[str, Any]:
        return {"type": self.type_name, "frames": self.frames, "lost": self.lost, "error": self.last_error}


def device_class(type_name: str) -> type[HapticDevice]:
    module, _, attr = DEVICE_TYPES[type_name].partition(":")
    cls: type[HapticDevice] = getattr(importlib.import_module(module), attr)
    return cls


def _coerce(value: Any, param: Param, where: str, key: str) -> Any:
    if param.type is bool:
        if isinstance(value, bool):
            return value
        raise OutputConfigError(f"{where}: {key} must be true or false, not {value!r}")
    if param.type is list:
        if isinstance(value, (list, tuple)):
            return list(value)
        raise OutputConfigError(f"{where}: {key} must be a list, not {value!r}")
    if param.type is dict:
        if isinstance(value, Mapping):
            return dict(value)
        raise OutputConfigError(f"{where}: {key} must be a mapping, not {value!r}")
    if param.type in (int, float) and (isinstance(value, bool) or not isinstance(value, (int, float))):
        raise OutputConfigError(f"{where}: {key} must be a number, not {value!r}")
    if param.type is int and isinstance(value, float) and not value.is_integer():
        raise OutputConfigError(f"{where}: {key} must be a whole number, not {value!r}")
    try:
        return param.type(value)
    except (TypeError, ValueError) as exc:
        raise OutputConfigError(f"{where}: {key} must be {param.type.__name__}, not {value!r}") from exc


def build_device(entry: Mapping[str, Any], index: int, source: str) -> HapticDevice:
    """The device of one ``outputs:`` entry; OutputConfigError naming the file, entry, key and fix."""
    if not isinstance(entry, Mapping):
        raise OutputConfigError(f"{source}: outputs[{index}] must be a mapping with a 'type', not {entry!r}")
    kind = entry.get("type")
    if kind not in DEVICE_TYPES:
        raise OutputConfigError(f"{source}: outputs[{index}].type {kind!r} is not a haptic device; use one of "
                                f"{', '.join(sorted(DEVICE_TYPES))}")
    cls = device_class(str(kind))
    where = f"{source}: outputs[{index}] ({kind}{' ' + repr(entry['name']) if entry.get('name') else ''})"
    known = {**COMMON_KEYS, **cls.params}
    for key in entry:
        if key not in known:
            raise OutputConfigError(f"{where}: unknown key {key!r}; known: {', '.join(sorted(known))}")
    values = {key: _coerce(entry[key], known[key], where, key) if key in entry else known[key].default
              for key in known}
    tactors = values["tactors"] or cls.default_tactors
    if not 1 <= tactors <= cls.max_tactors:
        raise OutputConfigError(f"{where}: tactors {tactors} must be within 1..{cls.max_tactors} for {kind}")
    try:
        per_tactor = {int(k): float(v) for k, v in values["max_intensity_per_tactor"].items()}
    except (TypeError, ValueError) as exc:
        raise OutputConfigError(f"{where}: max_intensity_per_tactor must map tactor numbers to limits 0..1, not "
                                f"{values['max_intensity_per_tactor']!r}") from exc
    bad = [t for t in per_tactor if not 0 <= t < tactors]
    if bad:
        raise OutputConfigError(f"{where}: max_intensity_per_tactor names tactors {bad} beyond 0..{tactors - 1}")
    try:
        limits = SafetyLimits(values["max_intensity"], per_tactor, values["max_duty"])
    except ValueError as exc:
        raise OutputConfigError(f"{where}: {exc}") from exc
    own = {key: values[key] for key in cls.params}
    try:
        return cls(values["name"] or str(kind), tactors, limits, own, values["twin"])
    except ValueError as exc:
        raise OutputConfigError(f"{where}: {exc}") from exc
