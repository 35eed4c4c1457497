"""A patient's profile: pseudonymous ID and alias, baselines and goals, settings, inventory, history.

Stored as ``patients/<id>/profile.yaml`` (schema-versioned, written atomically, the previous version
kept as ``profile.yaml.previous``). A corrupt or newer-version file is refused and never overwritten.

>>> profile = Profile.new("P-0042", alias="Sailor")
>>> profile.set_baseline("walking_speed_kmh", 3.8, why="measured on the ship")
True
>>> profile.update_baseline("walking_speed_kmh", 3.9, why="Temple")     # within 0.2 km/h: not yet
False
>>> profile.values()["baseline.walking_speed_kmh"], profile.values()["goal.walking_speed_kmh"]
(3.8, 4.18)
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from datetime import datetime, timezone
from typing import Any

from profiles.datadir import validate_patient_id
from profiles.errors import ProfileError
from profiles.outcomes import OutcomeError, check_entries, outcome_entry
from profiles.parameters import PARAMETERS, goal_from_baseline

SCHEMA = 2
#: The haptic feedback settings (issue 22), kept in the profile's ``haptics:`` block. A profile written before it
#: existed reads with these defaults (no schema change: the block is optional). ``strength`` scales each mode's
#: intensity 0..1; ``games`` switches feedback per mini-game (a game not listed is on); ``layout`` is a
#: ``haptics.layout.TactorLayout.to_dict()`` (None: the default layout for the rig's devices); ``guidance`` lists the
#: degrees of freedom guided per limb segment (``"position"``, ``"rotation"``); ``calibration_factor`` is eq. 6.2's
#: factor fitted from ``calibration_trials`` (pairs of indicated and perceived speed, m/s, reference 6.9.3.4).
HAPTICS_MODES = ("augmentation", "guidance", "saltation", "cue")
HAPTICS_DEFAULTS: dict[str, Any] = {
    "enabled": True,
    "strength": {"augmentation": 0.8, "guidance": 0.6, "saltation": 0.7, "cue": 0.7},
    "calibration_factor": 1.0,
    "calibration_trials": [],
    "arm_length_m": None,          # None: from the calibrated skeleton, else 0.6 m
    "games": {},
    "guidance": {"forearm_l": ["position"], "forearm_r": ["position"]},
    "layout": None,
}
#: Body-driven menus (issue 25), kept in the profile's optional ``interaction:`` block: the technique that turns the
#: tracked arm into a pointer (`game.interaction`; ``"off"``: keys and mouse only), the arm that points
#: (``"either"``: whichever is raised) and how long a button must be pointed at to be chosen. A profile written before
#: the block reads with these defaults, technique ``"off"``: nothing changes for a patient used to the keys. A new
#: profile starts with :data:`INTERACTION_NEW`: a menu only listens to an arm raised in front of the body, so arms
#: resting or swinging at the sides never choose anything (docs/therapist.md).
INTERACTION_TECHNIQUES = ("off", "virtual_hand", "gogo", "aperture", "homer")
INTERACTION_HANDS = ("right", "left", "either")
INTERACTION_DWELL_RANGE_S = (0.5, 5.0)
INTERACTION_DEFAULTS: dict[str, Any] = {"technique": "off", "hand": "either", "dwell_s": 1.2}
INTERACTION_NEW: dict[str, Any] = {**INTERACTION_DEFAULTS, "technique": "virtual_hand"}
#: Schema 1 kept the neck's range as the largest one-sided angle from neutral; schema 2 keeps the study's
#: measure, the arc from one side to the other (7.5.1.4). A schema-1 value is doubled on reading, and logged.
ARC_PARAMETERS = ("cervical_flexion_deg", "cervical_rotation_deg", "cervical_lateral_deg")


def _now() -> str:
    return datetime.now(timezone.utc).isoformat(timespec="seconds")


@dataclass
class Profile:
    patient: str
    alias: str = ""
    created: str = ""
    skeleton: dict | None = None                   # the calibrated skeleton (the mocap issue fills it)
    baselines: dict[str, float] = field(default_factory=dict)
    goals: dict[str, float] = field(default_factory=dict)
    goal_percent: dict[str, float] = field(default_factory=dict)     # per-parameter override of the default %
    min_difference: dict[str, float] = field(default_factory=dict)   # per-parameter override of the threshold
    minigame_settings: dict[str, dict] = field(default_factory=dict)
    last_results: dict[str, dict] = field(default_factory=dict)
    inventory: dict[str, Any] = field(default_factory=dict)
    history: list[dict] = field(default_factory=list)
    outcomes: list[dict] = field(default_factory=list)  # clinical instruments (profiles.outcomes), in entry order
    haptics: dict[str, Any] = field(default_factory=lambda: haptics_settings(None))   # see HAPTICS_DEFAULTS
    interaction: dict[str, Any] = field(default_factory=lambda: interaction_settings(None))  # INTERACTION_DEFAULTS

    @classmethod
    def new(cls, patient: str, alias: str = "") -> Profile:
        profile = cls(validate_patient_id(patient), alias or patient, _now())
        profile.interaction = dict(INTERACTION_NEW)
        return profile

    # --- changes, each one logged -------------------------------------------------------------------
    def log(self, what: str, old: Any, new: Any, why: str) -> None:
        self.history.append({"when": _now(), "what": what, "old": old, "new": new, "why": why})

    def set_baseline(self, name: str, value: float, why: str, set_goal: bool = True) -> bool:
        if name not in PARAMETERS:
            raise KeyError(f"unknown parameter {name!r}; known: {sorted(PARAMETERS)}")
        old = self.baselines.get(name)
        self.baselines[name] = round(float(value), 3)
        self.log(f"baseline.{name}", old, self.baselines[name], why)
        if set_goal and name not in self.goals:
            goal = goal_from_baseline(name, value, self.goal_percent.get(name))
            self.set_goal(name, goal, "computed from the baseline")
        return True

    def set_goal(self, name: str, value: float, why: str) -> None:
        if name not in PARAMETERS:
            raise KeyError(f"unknown parameter {name!r}; known: {sorted(PARAMETERS)}")
        old = self.goals.get(name)
        self.goals[name] = round(float(value), 3)
        self.log(f"goal.{name}", old, self.goals[name], why)

    def threshold(self, name: str) -> float:
        return self.min_difference.get(name, PARAMETERS[name].min_difference)

    def update_baseline(self, name: str, measured: float, why: str) -> bool:
        """Raise the baseline to ``measured`` if it beats it by more than the threshold; True if it did."""
        old = self.baselines.get(name)
        if old is not None and measured <= old + self.threshold(name):
            return False
        return self.set_baseline(name, measured, why)

    def baseline(self, name: str) -> float:
        return self.baselines.get(name, PARAMETERS[name].default)

    def goal(self, name: str) -> float:
        if name in self.goals:
            return self.goals[name]
        return goal_from_baseline(name, self.baseline(name), self.goal_percent.get(name))

    def values(self) -> dict[str, float]:
        """``baseline.<name>`` and ``goal.<name>`` for every parameter: what mini-game defaults read."""
        out = {}
        for name in PARAMETERS:
            out[f"baseline.{name}"] = self.baseline(name)
            out[f"goal.{name}"] = self.goal(name)
        # Face of Cronos reads each arm's own (the study's baselines are per arm); a game that does not pick an
        # arm (Lantern Lift) reads the mean of both.
        for kind in ("baseline", "goal"):
            out[f"{kind}.reach_height_m"] = round((out[f"{kind}.reach_height_left_m"]
                                                   + out[f"{kind}.reach_height_right_m"]) / 2, 3)
        return out

    def add_outcome(self, instrument: str, *, value: float | None = None, items: list[float] | None = None,
                    date: str | None = None, phase: str = "", who: str = "therapist") -> dict:
        """Validate and keep one outcome (see :func:`profiles.outcomes.outcome_entry`); logged in the history."""
        entry = outcome_entry(instrument, value=value, items=items, date=date, phase=phase)
        self.outcomes.append(entry)
        self.log(f"outcome.{instrument}", None, entry["value"], f"{phase or 'entered'} {entry['date']} by {who}")
        return entry

    def first_baselines(self) -> dict[str, float]:
        """Each parameter's first recorded baseline (from the history): where the patient started."""
        first: dict[str, float] = {}
        for change in self.history:
            what = str(change.get("what", ""))
            if what.startswith("baseline.") and what[9:] not in first and isinstance(change.get("new"), (int, float)):
                first[what[9:]] = float(change["new"])
        return first

    def progress(self) -> list[tuple[str, float, float]]:
        """(parameter, first baseline, current baseline) for every parameter that has improved."""
        return [(name, start, self.baselines[name]) for name, start in self.first_baselines().items()
                if name in self.baselines and self.baselines[name] > start]

    # --- storage -------------------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        return {"schema": SCHEMA, "patient": self.patient, "alias": self.alias, "created": self.created,
                "skeleton": self.skeleton, "baselines": dict(self.baselines), "goals": dict(self.goals),
                "goal_percent": dict(self.goal_percent), "min_difference": dict(self.min_difference),
                "minigame_settings": dict(self.minigame_settings), "last_results": dict(self.last_results),
                "inventory": dict(self.inventory), "haptics": copy_plain(self.haptics), "history": list(self.history),
                "outcomes": [dict(e) for e in self.outcomes], "interaction": dict(self.interaction)}

    def haptics_on(self, game: str) -> bool:
        """Whether haptic feedback is on for ``game`` (on unless the therapist switched it off for this patient)."""
        return bool(self.haptics.get("enabled", True)) and bool(self.haptics.get("games", {}).get(game, True))

    @classmethod
    def from_dict(cls, data: Any, path: str = "<profile>") -> Profile:
        if not isinstance(data, dict):
            raise ProfileError(path, "is not a mapping", "restore it from profile.yaml.previous beside it")
        schema = data.get("schema")
        if not isinstance(schema, int):
            raise ProfileError(path, "has no schema version", "restore it from profile.yaml.previous beside it")
        if schema > SCHEMA:
            raise ProfileError(path, f"was written by a newer Magupta (schema {schema}; this one reads {SCHEMA})",
                               "update Magupta; the file was left as it is")
        try:
            profile = cls(validate_patient_id(str(data["patient"])), str(data.get("alias", "")),
                          str(data.get("created", "")), data.get("skeleton"))
        except (KeyError, ValueError) as exc:
            raise ProfileError(path, f"patient: {exc}", "restore it from profile.yaml.previous beside it") from exc
        for key in ("baselines", "goals", "goal_percent", "min_difference"):
            values = {} if data.get(key) is None else data[key]
            if not isinstance(values, dict) or not all(isinstance(v, (int, float)) for v in values.values()):
                raise ProfileError(path, f"{key}: must map parameter names to numbers")
            unknown = sorted(set(values) - set(PARAMETERS))
            if unknown:
                raise ProfileError(path, f"{key}: unknown parameters {unknown}", f"use {sorted(PARAMETERS)}")
            setattr(profile, key, {k: float(v) for k, v in values.items()})
        for key in ("minigame_settings", "last_results", "inventory"):
            values = {} if data.get(key) is None else data[key]
            if not isinstance(values, dict):
                raise ProfileError(path, f"{key}: must be a mapping")
            setattr(profile, key, values)
        history = [] if data.get("history") is None else data["history"]
        if not isinstance(history, list) or not all(isinstance(change, dict) for change in history):
            # (a file cut off inside its history still parses, as a last entry that is a bare word)
            raise ProfileError(path, "history: must be a list of changes", "restore it from profile.yaml.previous")
        profile.history = history
        try:
            profile.outcomes = check_entries(data.get("outcomes"), "outcomes")
        except OutcomeError as exc:
            raise ProfileError(path, str(exc), "correct that entry or restore profile.yaml.previous") from exc
        profile.haptics = haptics_settings(data.get("haptics"), path)
        profile.interaction = interaction_settings(data.get("interaction"), path)
        if schema < 2:
            profile._arcs_from_one_sided()
        return profile

    def _arcs_from_one_sided(self) -> None:
        for name in ARC_PARAMETERS:
            for values in (self.baselines, self.goals):
                if name in values:
                    old = values[name]
                    values[name] = round(old * 2, 3)
                    kind = "baseline" if values is self.baselines else "goal"
                    self.log(f"{kind}.{name}", old, values[name],
                             "schema 2: a one-sided angle became the arc from side to side (x2)")


def copy_plain(value: Any) -> Any:
    """A copy of plain data (dicts and lists, down to the leaves) that shares no dict or list with ``value``:
    what a profile hands out or takes in, so that editing one leaves the other as it was."""
    if isinstance(value, dict):
        return {k: copy_plain(v) for k, v in value.items()}
    if isinstance(value, list):
        return [copy_plain(v) for v in value]
    return value


def _finite_number(value: Any) -> bool:
    """A number a setting can hold: an int or float (not a bool), not NaN or infinite."""
    return not isinstance(value, bool) and isinstance(value, (int, float)) and math.isfinite(value)


def haptics_settings(data: Any, path: str = "<profile>") -> dict[str, Any]:
    """The ``haptics:`` block with every missing key at its default, checked; a bad value names its field.

    >>> haptics_settings(None)["strength"]["guidance"]
    0.6
    >>> haptics_settings({"strength": {"cue": 0.3}, "games": {"temple_of_magupta": False}})["strength"]["cue"]
    0.3
    >>> try:
    ...     haptics_settings({"calibration_factor": -1})
    ... except ProfileError as error:
    ...     print(error.problem)
    haptics.calibration_factor: must be a number above 0, not -1
    """
    settings = copy_plain(HAPTICS_DEFAULTS)
    if data is None:
        return settings
    if not isinstance(data, dict):
        raise ProfileError(path, "haptics: must be a mapping", "delete the block for the defaults")
    fix = "set it again in Configure > Haptic feedback, or delete the line for the default"
    if "enabled" in data:
        if not isinstance(data["enabled"], bool):
            raise ProfileError(path, f"haptics.enabled: must be true or false, not {data['enabled']!r}", fix)
        settings["enabled"] = data["enabled"]
    strength = data.get("strength", {})      # a null here is a file cut off under "strength:", not "no change"
    if not isinstance(strength, dict):
        raise ProfileError(path, "haptics.strength: must map modes to 0..1", fix)
    for mode, value in strength.items():
        if mode not in HAPTICS_MODES:
            raise ProfileError(path, f"haptics.strength: unknown mode {mode!r}", f"use {list(HAPTICS_MODES)}")
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0.0 <= value <= 1.0:
            raise ProfileError(path, f"haptics.strength.{mode}: must be a number 0..1, not {value!r}", fix)
        settings["strength"][mode] = float(value)
    if "calibration_factor" in data:
        factor = data["calibration_factor"]
        if not _finite_number(factor) or factor <= 0:
            raise ProfileError(path, f"haptics.calibration_factor: must be a number above 0, not {factor!r}",
                               f"{fix} 1.0")
        settings["calibration_factor"] = float(factor)
    trials = data.get("calibration_trials") or []
    if not isinstance(trials, list) or not all(
            isinstance(t, (list, tuple)) and len(t) == 2 and all(_finite_number(v) for v in t)
            for t in trials):
        raise ProfileError(path, "haptics.calibration_trials: must be a list of [indicated, perceived] speeds", fix)
    settings["calibration_trials"] = [[float(a), float(b)] for a, b in trials]
    arm = data.get("arm_length_m")
    if arm is not None and (isinstance(arm, bool) or not isinstance(arm, (int, float)) or not 0.2 <= arm <= 1.2):
        raise ProfileError(path, f"haptics.arm_length_m: must be 0.2..1.2 m, not {arm!r}", fix)
    settings["arm_length_m"] = None if arm is None else float(arm)
    games = data.get("games") or {}
    if not isinstance(games, dict) or not all(isinstance(v, bool) for v in games.values()):
        raise ProfileError(path, "haptics.games: must map mini-game ids to true or false", fix)
    settings["games"] = dict(games)
    guidance = data.get("guidance", settings["guidance"]) or {}
    if not isinstance(guidance, dict) or not all(
            isinstance(v, list) and all(k in ("position", "rotation") for k in v) for v in guidance.values()):
        raise ProfileError(path, "haptics.guidance: must map segments to lists of 'position' / 'rotation'", fix)
    settings["guidance"] = {str(k): list(v) for k, v in guidance.items()}
    layout = data.get("layout")
    if layout is not None and not isinstance(layout, dict):
        raise ProfileError(path, "haptics.layout: must be a tactor layout (a mapping)", fix)
    settings["layout"] = copy_plain(layout)
    return settings


def interaction_settings(data: Any, path: str = "<profile>") -> dict[str, Any]:
    """The ``interaction:`` block with every missing key at its default, checked; a bad value names its field.

    >>> interaction_settings(None)
    {'technique': 'off', 'hand': 'either', 'dwell_s': 1.2}
    >>> interaction_settings({"technique": "gogo", "dwell_s": 2})["dwell_s"]
    2.0
    >>> try:
    ...     interaction_settings({"hand": "both"})
    ... except ProfileError as error:
    ...     print(error.problem)
    interaction.hand: must be one of right, left, either, not 'both'
    """
    settings = dict(INTERACTION_DEFAULTS)
    if data is None:
        return settings
    if not isinstance(data, dict):
        raise ProfileError(path, "interaction: must be a mapping", "delete the block for the defaults")
    fix = "set it again in Configure > Body pointer, or delete the line for the default"
    unknown = sorted(set(data) - set(INTERACTION_DEFAULTS))
    if unknown:
        raise ProfileError(path, f"interaction: unknown fields {unknown}", f"use {list(INTERACTION_DEFAULTS)}")
    for key, allowed in (("technique", INTERACTION_TECHNIQUES), ("hand", INTERACTION_HANDS)):
        if key in data:
            if data[key] not in allowed:
                raise ProfileError(path, f"interaction.{key}: must be one of {', '.join(allowed)}, not {data[key]!r}",
                                   fix)
            settings[key] = data[key]
    if "dwell_s" in data:
        dwell, (low, high) = data["dwell_s"], INTERACTION_DWELL_RANGE_S
        if not _finite_number(dwell) or not low <= dwell <= high:
            raise ProfileError(path, f"interaction.dwell_s: must be {low:g}..{high:g} s, not {dwell!r}", fix)
        settings["dwell_s"] = float(dwell)
    return settings
