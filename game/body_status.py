"""One line about the body beside a mini-game: heart rate, and electrodes that need the therapist.

The therapist sees "left electrode off", not a frozen bar; nothing is shown for a signal the rig does not
have, and a heart rate older than the sensor-lost limit is not shown as if it were current.

>>> values = {"heart.rate_bpm": 88.4, "emg.trapezius_left.quality": "electrode off"}
>>> body_status(values.get, lambda name: name in values)
'Heart 88 bpm    left electrode off'
"""
from __future__ import annotations

from collections.abc import Callable
from typing import Any

QUALITY = {"emg.trapezius_left.quality": "left", "emg.trapezius_right.quality": "right"}


def body_status(value: Callable[[str], Any], fresh: Callable[[str], bool]) -> str:
    parts = []
    if fresh("heart.rate_bpm") and isinstance(value("heart.rate_bpm"), (int, float)):
        parts.append(f"Heart {value('heart.rate_bpm'):.0f} bpm")
    for signal, side in QUALITY.items():
        state = value(signal) if fresh(signal) else None
        if isinstance(state, str) and state != "ok":
            parts.append(f"{side} {state}" if state.startswith("electrode") else f"{side} electrode: {state}")
    return "    ".join(parts)
