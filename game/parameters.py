"""Typed mini-game parameters: the therapist's controls are generated from these.

>>> reps = Parameter(int, 10, "Reaches", range=(3, 40), unit="reaches")
>>> reps.clamp(55)
(40, 'Reaches: 55 is above the allowed 3..40 reaches; using 40')
>>> reps.step_value(10, +1)
11
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

_TYPES = (int, float, bool, str)


@dataclass(frozen=True)
class Parameter:
    """One setting of a mini-game.

    ``default_from`` names a patient value (``"goal.reach_height_m"``) that replaces the default when the
    patient's profile has it; the profiles issue fills those values from baselines and goals.
    """

    type: type
    default: Any
    label: str
    unit: str = ""
    range: tuple[float, float] | None = None
    step: float | None = None
    choices: tuple[str, ...] = ()
    description: str = ""
    default_from: str | None = None

    def problems(self) -> list[str]:
        """What is wrong with the declaration itself (checked when the mini-game is discovered)."""
        found = []
        if self.type not in _TYPES:
            found.append(f"type must be one of int, float, bool, str, not {self.type!r}")
            return found
        if self.type in (int, float):
            if self.range is None or len(self.range) != 2 or self.range[0] > self.range[1]:
                found.append("a number needs range=(min, max) with min <= max")
            elif not (self.range[0] <= self.default <= self.range[1]):
                found.append(f"default {self.default!r} lies outside range {self.range}")
        if self.type is str and self.choices and self.default not in self.choices:
            found.append(f"default {self.default!r} is not one of the choices {self.choices}")
        if not isinstance(self.default, self.type) and not (self.type is float and isinstance(self.default, int)):
            found.append(f"default {self.default!r} is not a {self.type.__name__}")
        if not self.label:
            found.append("needs a label for the therapist's screen")
        return found

    def clamp(self, value: Any) -> tuple[Any, str | None]:
        """``value`` made valid, and a notice for the therapist when it had to be changed."""
        try:
            converted = self.type(value) if self.type is not bool else bool(value)
        except (TypeError, ValueError):
            return self.default, f"{self.label}: {value!r} is not a {self.type.__name__}; using {self.default!r}"
        if self.type in (int, float) and self.range:
            low, high = self.range
            unit = f" {self.unit}" if self.unit else ""
            if converted < low:
                return self.type(low), (f"{self.label}: {value!r} is below the allowed {low:g}..{high:g}{unit}; "
                                        f"using {self.type(low)!r}")
            if converted > high:
                return self.type(high), (f"{self.label}: {value!r} is above the allowed {low:g}..{high:g}{unit}; "
                                         f"using {self.type(high)!r}")
        if self.type is str and self.choices and converted not in self.choices:
            return self.default, f"{self.label}: {value!r} is not one of {list(self.choices)}; using {self.default!r}"
        return converted, None

    def step_value(self, value: Any, direction: int) -> Any:
        """The next value up (+1) or down (-1): what the therapist's left/right keys do."""
        if self.type is bool:
            return not value
        if self.type is str:
            if not self.choices:
                return value
            index = (self.choices.index(value) + direction) % len(self.choices) if value in self.choices else 0
            return self.choices[index]
        step = self.step or (1 if self.type is int else round((self.range[1] - self.range[0]) / 20, 3))
        return self.clamp(value + direction * step)[0]

    def format(self, value: Any) -> str:
        if self.type is float:
            text = f"{value:.2f}"
        elif self.type is bool:
            text = "yes" if value else "no"
        else:
            text = str(value)
        return f"{text} {self.unit}".strip()


def resolve(parameters: dict[str, Parameter], stored: dict[str, Any] | None = None,
            patient_values: dict[str, Any] | None = None) -> tuple[dict[str, Any], list[str]]:
    """The values a mini-game runs with: default, then patient value, then the therapist's setting.

    Returns the values and the notices about out-of-range settings that were clamped.
    """
    stored, patient_values = stored or {}, patient_values or {}
    values, notices = {}, []
    for key, parameter in parameters.items():
        value = parameter.default
        if parameter.default_from and parameter.default_from in patient_values:
            value = patient_values[parameter.default_from]
        if key in stored:
            value = stored[key]
        values[key], notice = parameter.clamp(value)
        if notice:
            notices.append(notice)
    return values, notices
