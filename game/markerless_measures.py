"""Which measures the running rig can deliver: the honest table of the Configure scene and the mini-games' notice.

A markerless rig's root (``markerless_root``) publishes ``markerless.measures``: ``{measure: None | "why not"}``
for the six measures the games and the study use. A marker rig (the optical tracker, the simulated patient)
publishes nothing of the kind: it measures them all. A signal a game reads belongs to one measure
(`measure_of`); a game whose measure the rig cannot deliver is told so (`unmeasured`) and shows the reason on
screen instead of numbers::

    >>> bus = {"markerless.measures": {"head.rotation": "no ear, eye or nose seen by any cell", "reach": None}}
    >>> rig_measures(bus.get)["head.rotation"], rig_measures(bus.get)["reach"], rig_measures(bus.get)["trunk"]
    ('no ear, eye or nose seen by any cell', None, None)
    >>> unmeasured(bus.get, ("head.flexion_deg", "head.rotation_deg"))
    {'head.rotation_deg': 'no ear, eye or nose seen by any cell'}
    >>> unmeasured({}.get, ("head.rotation_deg",))          # a marker rig: everything is measured
    {}
    >>> notice_line({"head.rotation_deg": "no ear, eye or nose seen by any cell"})
    'Not measured by this rig: neck rotation (no ear, eye or nose seen by any cell)'

A measure the root does not list is taken as available (the root lists every measure it knows it cannot give);
a value that is not a mapping (a broken source) is ignored rather than trusted to switch a game off.
"""
from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
from typing import Any

#: the measures a markerless root reports on, in the order the table shows them
MEASURES = ("gait.speed_kmh", "reach", "head.flexion", "head.lateral", "head.rotation", "trunk")
#: the therapist's words for each measure
LABELS = {"gait.speed_kmh": "walking speed", "reach": "reach height", "head.flexion": "neck flexion and extension",
          "head.lateral": "neck lateral flexion", "head.rotation": "neck rotation", "trunk": "trunk lean"}
#: the bus signals each measure gives (what the table checks is live; trunk has no signal of its own yet)
SIGNALS = {"gait.speed_kmh": ("gait.speed_kmh",), "reach": ("reach.left.height_m", "reach.right.height_m"),
           "head.flexion": ("head.flexion_deg",), "head.lateral": ("head.lateral_deg",),
           "head.rotation": ("head.rotation_deg",), "trunk": ()}
MEASURES_SIGNAL = "markerless.measures"
MARKERLESS_SIGNALS = ("markerless.cells", "markerless.fused", "markerless.coverage")


def measure_of(signal: str) -> str | None:
    """The measure a bus signal belongs to (None: no measure a rig could lack, e.g. EMG or speech).

    >>> measure_of("reach.left.velocity_mps"), measure_of("head.rotation_dps"), measure_of("emg.trapezius_left.rms_uv")
    ('reach', 'head.rotation', None)
    """
    if signal == "gait.speed_kmh":
        return "gait.speed_kmh"
    if signal.startswith("reach."):
        return "reach"
    if signal.startswith("trunk."):
        return "trunk"
    for axis in ("flexion", "lateral", "rotation"):
        if signal.startswith(f"head.{axis}_"):
            return f"head.{axis}"
    return None


def rig_measures(value: Callable[[str], Any]) -> dict[str, str | None]:
    """``{measure: None | reason}`` for every one of :data:`MEASURES` on the rig behind ``value`` (a bus's
    ``value``/``get``-like callable returning the signal's value or None)."""
    reported = value(MEASURES_SIGNAL)
    reported = reported if isinstance(reported, Mapping) else {}
    table: dict[str, str | None] = {}
    for measure in MEASURES:
        reason = reported.get(measure)
        table[measure] = str(reason) if reason else None
    for measure, reason in reported.items():            # a measure the root knows and this table does not yet
        if measure not in table:
            table[str(measure)] = str(reason) if reason else None
    return table


def is_markerless(value: Callable[[str], Any]) -> bool:
    """Whether a markerless root is on the bus (its measures or its cells have been published)."""
    return any(value(name) is not None for name in (MEASURES_SIGNAL, *MARKERLESS_SIGNALS))


def unmeasured(value: Callable[[str], Any], signals: Iterable[str]) -> dict[str, str]:
    """``{signal: reason}`` for each of ``signals`` whose measure the rig cannot deliver now."""
    table = rig_measures(value)
    out: dict[str, str] = {}
    for signal in signals:
        measure = measure_of(signal)
        reason = table.get(measure) if measure is not None else None
        if reason:
            out[signal] = reason
    return out


def notice_line(missing: Mapping[str, str]) -> str:
    """One line for the screen: which measures are not measured and why (empty when nothing is missing)."""
    parts: dict[str, str] = {}
    for signal, reason in missing.items():
        measure = measure_of(signal) or signal
        parts.setdefault(LABELS.get(measure, measure), reason)
    if not parts:
        return ""
    return "Not measured by this rig: " + "; ".join(f"{label} ({reason})" for label, reason in parts.items())
