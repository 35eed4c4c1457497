"""Velocity by saltation (6.5.2.7, Fig. 6.10 and 6.11): tactors pulsed one after another make a stroke on the skin
whose speed tells the patient how fast to move.

Each of the ``tactors`` of a stroke is pulsed ``pulses_per_tactor`` times for ``t_pulse_ms`` (20-200 ms); its
activation ``t_activation = pulses_per_tactor * t_pulse + (pulses_per_tactor - 1) * gap`` (the gap between a
tactor's own pulses, 0 by default as in the thesis). The stroke lasts as long as the arm should take to move its
length at the target speed, so the interval between one tactor's last pulse and the next tactor's first is

    t_interval = (arm_length / v_target - tactors * t_activation) / (tactors - 1)       (6.1; tactors = 3 there)
    t_interval_calibrated = t_interval * factor_calib                                    (6.2)

>>> round(saltation_interval_ms(0.6, 0.5, 100, 2, 3), 3)        # 1200 ms of stroke, 600 of it pulses
300.0
>>> for pulse in saltation_schedule(0.6, 0.5, 100, 1, 3):
...     print(pulse)
{'tactor': 0, 'on_ms': 0.0, 'off_ms': 100.0}
{'tactor': 1, 'on_ms': 550.0, 'off_ms': 650.0}
{'tactor': 2, 'on_ms': 1100.0, 'off_ms': 1200.0}
>>> saltation_interval_ms(0.3, 2.0, 100, 1, 3)  # doctest: +ELLIPSIS
Traceback (most recent call last):
...
ValueError: a 0.3 m stroke at 2 m/s lasts 150 ms, but 3 tactors x 1 pulse x 100 ms take 300 ms: lower the speed ...

The seven directions on the sleeve (`DIRECTIONS`, tactor numbers of `haptics.layout.sleeve_placements`) and the
per-user factor fitted from the 6.9.3.4 comparison (perceived against true speed):

>>> DIRECTIONS["distal"]
(0, 4, 8)
>>> round(fit_calibration_factor([(0.2, 0.25), (0.4, 0.5), (0.6, 0.75)]), 3)
1.25
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TypedDict

from haptics.commands import TactorCommand, clamp01

T_PULSE_MIN_MS = 20.0      # the shortest pulse still felt as a moving stroke (the thesis' pilot study)
T_PULSE_MAX_MS = 200.0     # a loop of about two seconds at most
CALIBRATION_RANGE = (0.2, 5.0)
SPEED_MIN_M_S, SPEED_MAX_M_S = 1e-3, 10.0

# Fig. 6.11's drawing is lost with the thesis' figures; these seven strokes are ours, on the sleeve's three rings
# (0-3 upper arm, 4-7 below the elbow, 8-11 above the wrist; dorsal, radial, volar, ulnar in each ring).
DIRECTIONS: dict[str, tuple[int, ...]] = {
    "distal": (0, 4, 8),        # along the back of the arm towards the hand: reach out, extend
    "proximal": (8, 4, 0),      # along the back of the arm towards the shoulder: pull back
    "flex": (10, 6, 2),         # along the inside of the arm towards the shoulder: bend the elbow
    "up": (10, 9, 8),           # around the wrist, underside to top: raise the forearm
    "down": (8, 11, 10),        # around the wrist, top to underside: lower it
    "medial": (7, 4, 5),        # around the elbow, little-finger side over the top to the thumb side: inwards
    "lateral": (5, 4, 7),       # the other way: outwards
}


class Pulse(TypedDict):
    tactor: int
    on_ms: float
    off_ms: float


def _check(name: str, value: float, low: float | None = None, high: float | None = None, fix: str = "") -> None:
    if not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ValueError(f"{name} must be a number, not {value!r}")
    if (low is not None and value < low) or (high is not None and value > high):
        bounds = (f"within {low:g}..{high:g}" if low is not None and high is not None
                  else f">= {low:g}" if low is not None else f"<= {high:g}")
        raise ValueError(f"{name} {value:g} must be {bounds}{fix}")


def _ms(value: float) -> str:
    """Milliseconds for a message: 12000, 428.6 (never 1.2e+04)."""
    return f"{value:.1f}".rstrip("0").rstrip(".")


def saltation_interval_ms(arm_length_m: float, speed_m_s: float, t_pulse_ms: float, pulses_per_tactor: int,
                          tactors: int, calibration_factor: float = 1.0, gap_ms: float = 0.0) -> float:
    """The calibrated interval (eq. 6.1, 6.2) between the activations of consecutive tactors, in ms.

    ValueError, saying which value to change, when the stroke cannot be made (the pulses alone outlast it)."""
    _check("arm_length_m", arm_length_m, 0.05, 3.0, " (the length of the movement, in metres)")
    _check("speed_m_s", speed_m_s, SPEED_MIN_M_S, SPEED_MAX_M_S, " (metres per second)")
    _check("t_pulse_ms", t_pulse_ms, T_PULSE_MIN_MS, T_PULSE_MAX_MS, " (6.5.2.7: pulses of 20-200 ms)")
    _check("gap_ms", gap_ms, 0.0, 1000.0)
    _check("calibration_factor", calibration_factor, *CALIBRATION_RANGE,
           fix=" (a fitted factor outside this range means the calibration went wrong: run it again)")
    if (isinstance(pulses_per_tactor, bool) or not isinstance(pulses_per_tactor, int)
            or not 1 <= pulses_per_tactor <= 20):
        raise ValueError(f"pulses_per_tactor {pulses_per_tactor!r} must be a whole number within 1..20")
    if isinstance(tactors, bool) or not isinstance(tactors, int) or not 2 <= tactors <= 64:
        raise ValueError(f"tactors {tactors!r} must be a whole number within 2..64 (a stroke needs two at least)")
    stroke_ms = arm_length_m / speed_m_s * 1000.0
    activation_ms = pulses_per_tactor * t_pulse_ms + (pulses_per_tactor - 1) * gap_ms
    interval_ms = (stroke_ms - tactors * activation_ms) / (tactors - 1)
    if interval_ms < -1e-9:            # (a stroke exactly at the limit may come out at -1e-13 in floating point)
        pulses_ms = tactors * activation_ms
        max_speed = arm_length_m / (pulses_ms / 1000.0)
        max_pulse = (stroke_ms / tactors - (pulses_per_tactor - 1) * gap_ms) / pulses_per_tactor
        fixes = [f"lower the speed to at most {max_speed:.3g} m/s"] if max_speed >= SPEED_MIN_M_S else []
        if max_pulse >= T_PULSE_MIN_MS:
            fixes.append(f"use shorter pulses (t_pulse_ms <= {max_pulse:.3g})")
        if pulses_per_tactor > 1:
            fixes.append("fewer pulses per tactor")
        if tactors > 2:
            fixes.append("fewer tactors")
        pulses = f"{pulses_per_tactor} pulse{'s' if pulses_per_tactor > 1 else ''}"
        gaps = f" + {gap_ms:g} ms gaps" if gap_ms and pulses_per_tactor > 1 else ""
        raise ValueError(f"a {arm_length_m:g} m stroke at {speed_m_s:g} m/s lasts {_ms(stroke_ms)} ms, but {tactors} "
                         f"tactors x {pulses} x {t_pulse_ms:g} ms{gaps} take {_ms(pulses_ms)} ms: "
                         f"{', or '.join(fixes)}")
    return max(0.0, interval_ms) * calibration_factor


def saltation_schedule(arm_length_m: float, speed_m_s: float, t_pulse_ms: float, pulses_per_tactor: int,
                       tactors: int, calibration_factor: float = 1.0, gap_ms: float = 0.0,
                       sequence: Sequence[int] | None = None) -> list[Pulse]:
    """Every pulse of one stroke, ``on_ms``/``off_ms`` from its start; ``sequence`` names the tactors (0.. by
    default; a `DIRECTIONS` entry on the sleeve)."""
    interval = saltation_interval_ms(arm_length_m, speed_m_s, t_pulse_ms, pulses_per_tactor, tactors,
                                     calibration_factor, gap_ms)
    order = list(sequence) if sequence is not None else list(range(tactors))
    if len(order) != tactors:
        raise ValueError(f"sequence {order} names {len(order)} tactors, but tactors is {tactors}")
    activation = pulses_per_tactor * t_pulse_ms + (pulses_per_tactor - 1) * gap_ms
    out: list[Pulse] = []
    for i, tactor in enumerate(order):
        begin = i * (activation + interval)
        for k in range(pulses_per_tactor):
            on = begin + k * (t_pulse_ms + gap_ms)
            out.append({"tactor": int(tactor), "on_ms": round(on, 6), "off_ms": round(on + t_pulse_ms, 6)})
    return out


def saltation_commands(device: str, direction: str, arm_length_m: float, speed_m_s: float, start_s: float,
                       intensity: float = 1.0, t_pulse_ms: float = 40.0, pulses_per_tactor: int = 1,
                       calibration_factor: float = 1.0, gap_ms: float = 0.0) -> list[TactorCommand]:
    """One stroke in ``direction`` (a `DIRECTIONS` key) on the sleeve ``device``, starting at ``start_s``.

    >>> [(c.tactor, round(c.start_s, 3)) for c in saltation_commands("sleeve", "up", 0.5, 0.5, 100.0)]
    [(10, 100.0), (9, 100.48), (8, 100.96)]
    """
    if direction not in DIRECTIONS:
        raise ValueError(f"direction {direction!r} is not one of {', '.join(DIRECTIONS)}")
    sequence = DIRECTIONS[direction]
    pulses = saltation_schedule(arm_length_m, speed_m_s, t_pulse_ms, pulses_per_tactor, len(sequence),
                                calibration_factor, gap_ms, sequence)
    level = clamp01(intensity)
    return [TactorCommand(device, p["tactor"], level, p["off_ms"] - p["on_ms"], "saltation",
                          start_s + p["on_ms"] / 1000.0) for p in pulses]


def fit_calibration_factor(trials: Sequence[tuple[float, float]]) -> float:
    """The factor of 6.2 from the 6.9.3.4 comparison: ``trials`` of (true speed, speed the patient perceived or
    reproduced). A patient who feels strokes as faster than they are (slope > 1) gets longer intervals: the factor
    is the slope of perceived against true speed, fitted through the origin (least squares), within 0.2..5.

    ValueError when fewer than two usable trials are given."""
    pairs = [(float(t), float(p)) for t, p in trials
             if math.isfinite(float(t)) and math.isfinite(float(p)) and float(t) > 0 and float(p) > 0]
    if len(pairs) < 2:
        raise ValueError(f"fit_calibration_factor needs at least two trials of (true_speed, perceived_speed) > 0, "
                         f"got {len(pairs)} usable of {len(trials)}: run more comparison strokes")
    slope = sum(t * p for t, p in pairs) / sum(t * t for t, _ in pairs)
    return min(CALIBRATION_RANGE[1], max(CALIBRATION_RANGE[0], slope))
