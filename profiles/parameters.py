"""The movement parameters a profile keeps a baseline and a goal for (reference 7.3.1, 7.5.1.4).

A baseline updates itself when the patient performs beyond it, but only by more than the parameter's
minimum difference: cervical range varies 12-20 degrees from day to day on each side, so a better day is
not yet progress. The neck's parameters are arcs from one side through neutral to the other (the study's
CROM, "the axial rotation from left to right", 7.5.1.4; profile schema 2): their two sides vary
independently, so an arc's day-to-day spread is about sqrt(2) times a side's, and the minimum differences
are the one-sided 15 and 12 degrees times sqrt(2). Every threshold can be set per patient.

Defaults, used until the therapist measures the patient: a flexion-extension arc of 95 deg (the thesis's
"Yes"-movement, 7.3.3.3), a rotation arc of 130 deg (the low end of the study's patients, 129-161 deg,
Fig. 7.12; healthy 151.7 deg) and a lateral flexion arc of 60 deg.

>>> PARAMETERS["cervical_rotation_deg"].min_difference, PARAMETERS["cervical_rotation_deg"].default
(21.0, 130.0)
"""
from __future__ import annotations

from typing import NamedTuple


class MovementParameter(NamedTuple):
    label: str
    unit: str
    min_difference: float     # a new baseline must beat the old one by more than this
    goal_percent: float       # default goal: this much above the baseline
    default: float            # used until the therapist measures the patient


PARAMETERS: dict[str, MovementParameter] = {
    "walking_speed_kmh": MovementParameter("Walking speed", "km/h", 0.2, 10.0, 3.5),
    "reach_height_left_m": MovementParameter("Reach height, left", "m", 0.05, 5.0, 1.85),
    "reach_height_right_m": MovementParameter("Reach height, right", "m", 0.05, 5.0, 1.85),
    # Arcs from one side to the other; the minimum differences are the one-sided ones times sqrt(2).
    "cervical_flexion_deg": MovementParameter("Neck flexion-extension arc", "deg", 21.0, 10.0, 95.0),
    "cervical_rotation_deg": MovementParameter("Neck rotation arc", "deg", 21.0, 10.0, 130.0),
    "cervical_lateral_deg": MovementParameter("Neck lateral flexion arc", "deg", 17.0, 10.0, 60.0),
    "emg_rest_uv": MovementParameter("Trapezius rest level", "uV", 2.0, 0.0, 6.0),
    "emg_relax_threshold_uv": MovementParameter("Relaxation threshold", "uV", 2.0, 0.0, 15.0),
}


def goal_from_baseline(name: str, baseline: float, percent: float | None = None) -> float:
    """The default goal: ``percent`` (or the parameter's own) above the baseline."""
    pct = PARAMETERS[name].goal_percent if percent is None else percent
    return round(baseline * (1 + pct / 100.0), 3)
