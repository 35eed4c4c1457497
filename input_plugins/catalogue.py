"""The catalogue of bus signals: name, unit and meaning.

Mini-games declare the names they need; the README's signal table is generated from the same facts.
A signal not in the catalogue may still be published (a plugin's own extra), but a mini-game that asks
for an unknown name is refused at discovery, which catches typos early.
"""
from __future__ import annotations

from typing import NamedTuple


class SignalInfo(NamedTuple):
    unit: str
    description: str


CATALOGUE: dict[str, SignalInfo] = {
    "gait.speed_kmh": SignalInfo("km/h", "walking speed on the treadmill"),
    "reach.left.height_m": SignalInfo("m", "left wrist height above the floor"),
    "reach.right.height_m": SignalInfo("m", "right wrist height above the floor"),
    "hand.left.pos_m": SignalInfo("m", "left wrist position (x right, y forward, z up)"),
    "hand.right.pos_m": SignalInfo("m", "right wrist position (x right, y forward, z up)"),
    "head.pos_m": SignalInfo("m", "head centre position (x right, y forward, z up): where a pointing ray starts"),
    "shoulder.left.pos_m": SignalInfo("m", "left shoulder joint position (x right, y forward, z up)"),
    "shoulder.right.pos_m": SignalInfo("m", "right shoulder joint position (x right, y forward, z up)"),
    "head.flexion_deg": SignalInfo("deg", "head flexion (+) / extension (-) relative to the torso"),
    "head.rotation_deg": SignalInfo("deg", "head axial rotation, left (+) / right (-)"),
    "head.lateral_deg": SignalInfo("deg", "head lateral flexion, left (+) / right (-)"),
    "head.flexion_dps": SignalInfo("deg/s", "angular velocity of head flexion"),
    "head.rotation_dps": SignalInfo("deg/s", "angular velocity of head rotation"),
    "head.lateral_dps": SignalInfo("deg/s", "angular velocity of head lateral flexion"),
    "emg.trapezius_left.rms_uv": SignalInfo("uV", "left upper trapezius EMG, RMS envelope"),
    "emg.trapezius_right.rms_uv": SignalInfo("uV", "right upper trapezius EMG, RMS envelope"),
    "emg.trapezius_left.quality": SignalInfo("", "ok, electrode off, saturated or mains noise"),
    "emg.trapezius_right.quality": SignalInfo("", "ok, electrode off, saturated or mains noise"),
    "heart.rate_bpm": SignalInfo("bpm", "heart rate from the ECG"),
    "speech.command": SignalInfo("", "last spoken command: left, right, stop or go"),
    "pose": SignalInfo("deg", "the whole skeleton: segment name -> local (h, p, r) rotation"),
    "pointer.pose": SignalInfo("m, deg", "6-DOF device: (x, y, z, h, p, r)"),
    "pointer.velocity": SignalInfo("", "6-DOF push/twist, each axis -1..1: (x, y, z, h, p, r)"),
    "pointer.buttons": SignalInfo("", "6-DOF device buttons as a bit mask"),
    "target.head_band.pose": SignalInfo("m, deg", "head band, an optical rigid target: (x, y, z, h, p, r), lab axes"),
    "target.pointer.pose": SignalInfo("m, deg", "hand-held pointer, an optical rigid target: its tip (x, y, z), "
                                                "(h, p, r)"),
    "target.treadmill_frame.pose": SignalInfo("m, deg", "treadmill frame, an optical rigid target: the belt's "
                                                        "centre (x, y, z), (h, p, r)"),
}


def signal_label(name: str) -> str:
    """What a person reads for ``name``: its description up to the first comma, or the name itself.

    >>> signal_label("emg.trapezius_left.rms_uv"), signal_label("my.own.signal")
    ('left upper trapezius EMG', 'my.own.signal')
    """
    info = CATALOGUE.get(name)
    return info.description.split(",")[0].split(" (")[0].strip() if info else name


def unit_of(name: str) -> str:
    """The unit of a catalogued signal, or '' for an uncatalogued one."""
    info = CATALOGUE.get(name)
    return info.unit if info else ""
