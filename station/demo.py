"""A fake game for the station: a moving, synthetic snapshot feed that answers commands as the game link does
(refusing a value outside a parameter's range or of the wrong type with a sentence, never clamping). It lets
someone try the pages without the game (``python -m station demo``) and is what the station's tests drive.

>>> from station.hub import StationHub
>>> hub = StationHub()
>>> game = DemoGame(hub)
>>> game.step(0.0); hub.latest()[1]["minigame"]["name"]
'Lantern Lift'
>>> hub.submit({"type": "set_parameters", "game": "lantern_lift", "values": {"reaches": 99}, "id": "c1", "by": "Lee"})
True
>>> game.step(0.1); hub.replies()
[{'id': 'c1', 'ok': False, 'message': 'Number of reaches: 99 is outside 3 to 40 reaches.'}]
"""
from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from typing import Any

from station.hub import StationHub

MINIGAMES: list[dict[str, Any]] = [
    {"id": "lantern_lift", "name": "Lantern Lift", "duration_s": 120.0, "parameters": [
        {"key": "reaches", "label": "Number of reaches", "type": "int", "unit": "reaches", "range": [3, 40],
         "step": 1, "choices": [], "value": 10},
        {"key": "height_m", "label": "Target height", "type": "float", "unit": "m", "range": [1.2, 2.5],
         "step": 0.05, "choices": [], "value": 1.8},
        {"key": "both_arms", "label": "Alternate both arms", "type": "bool", "unit": "", "range": None,
         "step": None, "choices": [], "value": True},
        {"key": "lantern", "label": "Lantern colour", "type": "str", "unit": "", "range": None, "step": None,
         "choices": ["amber", "blue", "green"], "value": "amber"},
    ]},
    {"id": "temple_of_magupta", "name": "Temple of Magupta", "duration_s": 300.0, "parameters": [
        {"key": "duration_s", "label": "Walking time", "type": "int", "unit": "s", "range": [30, 900],
         "step": 30, "choices": [], "value": 300},
        {"key": "speed_kmh", "label": "Target speed", "type": "float", "unit": "km/h", "range": [0.5, 8.0],
         "step": 0.1, "choices": [], "value": 3.5},
    ]},
]
SIGNALS = {"gait.speed_kmh": "km/h", "reach.left.height_m": "m", "reach.right.height_m": "m",
           "hand.left.pos_m": "m", "hand.right.pos_m": "m", "head.rotation_deg": "deg", "head.flexion_deg": "deg",
           "emg.trapezius_left.rms_uv": "uV", "emg.trapezius_right.rms_uv": "uV",
           "emg.trapezius_left.quality": "", "emg.trapezius_right.quality": "", "heart.rate_bpm": "bpm",
           "speech.command": ""}
BONES = [["pelvis", "spine"], ["spine", "neck"], ["neck", "head"], ["neck", "shoulder_l"], ["neck", "shoulder_r"],
         ["shoulder_l", "elbow_l"], ["elbow_l", "wrist_l"], ["shoulder_r", "elbow_r"], ["elbow_r", "wrist_r"],
         ["pelvis", "hip_l"], ["pelvis", "hip_r"], ["hip_l", "knee_l"], ["knee_l", "ankle_l"],
         ["hip_r", "knee_r"], ["knee_r", "ankle_r"]]
HAPTIC_MODES = ("augmentation", "guidance", "saltation", "cue")
#: Each minute, seconds 45 to 50: the left hand's marker is lost (to show the page's "sensor lost" state).
LOST_WINDOW_S = (45.0, 50.0)


def _skeleton(t: float, reach: float) -> dict[str, Any]:
    """A walking figure reaching up with the left arm now and then; game axes (x right, y forward, z up), metres."""
    swing = math.sin(2 * math.pi * 0.9 * t)
    sway = 0.02 * math.sin(2 * math.pi * 0.45 * t)
    joints = {"pelvis": [sway, 0.0, 1.0], "spine": [sway, 0.0, 1.25], "neck": [sway, 0.0, 1.5],
              "head": [sway + 0.02 * math.sin(t * 0.7), 0.02, 1.68],
              "shoulder_l": [sway - 0.19, 0.0, 1.46], "shoulder_r": [sway + 0.19, 0.0, 1.46],
              "hip_l": [sway - 0.1, 0.0, 0.98], "hip_r": [sway + 0.1, 0.0, 0.98]}
    joints["elbow_l"] = [sway - 0.24 + 0.05 * reach, 0.05 * swing, 1.2 + 0.45 * reach]
    joints["wrist_l"] = [sway - 0.26 + 0.08 * reach, 0.1 * swing, 0.98 + 0.9 * reach]
    joints["elbow_r"] = [sway + 0.24, -0.05 * swing, 1.2]
    joints["wrist_r"] = [sway + 0.26, -0.1 * swing, 0.98]
    joints["knee_l"] = [sway - 0.1, 0.12 * swing, 0.55 + 0.03 * max(0.0, swing)]
    joints["ankle_l"] = [sway - 0.1, 0.22 * swing, 0.1]
    joints["knee_r"] = [sway + 0.1, -0.12 * swing, 0.55 + 0.03 * max(0.0, -swing)]
    joints["ankle_r"] = [sway + 0.1, -0.22 * swing, 0.1]
    return {"joints": {k: [round(v, 4) for v in xyz] for k, xyz in joints.items()}, "bones": BONES}


class DemoGame:
    """Publishes a snapshot per `step` and carries out the commands it drains, like the game's station link.
    `start` runs it in a thread at ``rate_hz``; tests call `step` themselves on a clock of their own."""

    def __init__(self, hub: StationHub, patient: str = "P-0042", alias: str = "Sailor", rate_hz: float = 30.0,
                 log: Callable[[str, Any, Any, str], None] | None = None) -> None:
        self.hub, self.patient, self.alias, self.rate_hz = hub, patient, alias, rate_hz
        self.games = {g["id"]: {**g, "parameters": [dict(p) for p in g["parameters"]]} for g in MINIGAMES}
        self.current: str | None = "lantern_lift"
        self.paused = False
        self.elapsed_s = 0.0
        self.strength = {"augmentation": 0.8, "guidance": 0.6, "saltation": 0.7, "cue": 0.7}
        self.history: list[dict[str, Any]] = []     # what the profile's history would get: what, old, new, why
        self.force_lost = False                     # a test (or a try-out) loses the left hand's marker now
        self._log = log
        self._last_s: float | None = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()

    # -- the loop ------------------------------------------------------------------------------------------------
    def start(self) -> None:
        self._thread = threading.Thread(target=self._run, name="station-demo", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=10)

    def _run(self) -> None:
        start = time.monotonic()
        while not self._stop.wait(1.0 / self.rate_hz):
            self.step(time.monotonic() - start)

    def step(self, now_s: float) -> None:
        """One frame: carry out the pending commands, advance the clock, publish a snapshot."""
        for command in self.hub.drain():
            ok, message = self.apply(command)
            self.hub.reply(str(command.get("id", "")), ok, message)
        dt_s = 0.0 if self._last_s is None else max(0.0, now_s - self._last_s)
        self._last_s = now_s
        if self.current is not None and not self.paused:
            self.elapsed_s += dt_s
            if self.elapsed_s >= self.games[self.current]["duration_s"]:
                self.current, self.elapsed_s = None, 0.0
        self.hub.publish(self.snapshot(now_s))

    # -- commands ------------------------------------------------------------------------------------------------
    def _changed(self, what: str, old: Any, new: Any, by: str) -> None:
        why = f"from the station by {by}"
        self.history.append({"what": what, "old": old, "new": new, "why": why})
        if self._log is not None:
            self._log(what, old, new, why)

    def apply(self, command: dict[str, Any]) -> tuple[bool, str]:
        kind, by = command.get("type"), str(command.get("by", "?"))
        if kind in ("pause", "resume", "end") and self.current is None:
            return False, "No mini-game is running."
        if kind == "pause":
            if self.paused:
                return False, "The game is already paused."
            self.paused = True
            return True, "Paused."
        if kind == "resume":
            if not self.paused:
                return False, "The game is not paused."
            self.paused = False
            return True, "Resumed."
        if kind == "end":
            name = self.games[str(self.current)]["name"]
            self._changed("minigame.end", self.current, None, by)
            self.current, self.paused, self.elapsed_s = None, False, 0.0
            return True, f"{name} ended."
        if kind == "start_minigame":
            game = self.games.get(str(command.get("game")))
            if game is None:
                return False, f"There is no mini-game {command.get('game')!r}."
            self._changed("minigame.start", self.current, game["id"], by)
            self.current, self.paused, self.elapsed_s = game["id"], False, 0.0
            return True, f"{game['name']} started."
        if kind == "set_parameters":
            return self._set_parameters(command, by)
        if kind == "set_haptic_strength":
            mode, value = command.get("mode"), command.get("value")
            if mode not in self.strength:
                return False, f"There is no haptic mode {mode!r}; the modes are {', '.join(HAPTIC_MODES)}."
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 <= value <= 1:
                return False, f"A haptic strength is between 0 and 1, not {value!r}."
            self._changed(f"haptics.strength.{mode}", self.strength[str(mode)], float(value), by)
            self.strength[str(mode)] = float(value)
            return True, f"{str(mode).capitalize()} strength set to {round(float(value) * 100)} %."
        return False, f"The game does not know the command {kind!r}."

    def _set_parameters(self, command: dict[str, Any], by: str) -> tuple[bool, str]:
        game = self.games.get(str(command.get("game")))
        values = command.get("values")
        if game is None or not isinstance(values, dict):
            return False, f"There is no mini-game {command.get('game')!r}."
        known = {p["key"]: p for p in game["parameters"]}
        checked: dict[str, Any] = {}
        for key, value in values.items():       # all or nothing: one refused value changes nothing
            parameter = known.get(key)
            if parameter is None:
                return False, f"{game['name']} has no parameter {key!r}."
            label, kind = parameter["label"], parameter["type"]
            if kind == "bool" and not isinstance(value, bool):
                return False, f"{label}: {value!r} is not yes or no."
            if kind in ("int", "float"):
                if isinstance(value, bool) or not isinstance(value, (int, float)) \
                        or (kind == "int" and isinstance(value, float) and not value.is_integer()):
                    return False, f"{label}: {value!r} is not {'a whole number' if kind == 'int' else 'a number'}."
                low, high = parameter["range"]
                if not low <= value <= high:
                    return False, f"{label}: {value:g} is outside {low:g} to {high:g} {parameter['unit']}.".strip()
                value = int(value) if kind == "int" else float(value)
            if kind == "str" and (not isinstance(value, str)
                                  or (parameter["choices"] and value not in parameter["choices"])):
                return False, f"{label}: {value!r} is not one of {', '.join(parameter['choices'])}."
            checked[key] = value
        for key, value in checked.items():
            self._changed(f"{game['id']}.{key}", known[key]["value"], value, by)
            known[key]["value"] = value
        return True, f"{game['name']}: " + ", ".join(f"{known[k]['label'].lower()} {v}" for k, v in checked.items())

    # -- the snapshot --------------------------------------------------------------------------------------------
    def snapshot(self, t: float) -> dict[str, Any]:
        lost_now = self.force_lost or LOST_WINDOW_S[0] <= t % 60.0 < LOST_WINDOW_S[1]
        reach = max(0.0, math.sin(2 * math.pi * t / 6.0)) ** 2
        skeleton = _skeleton(t, reach)
        wrist_l, wrist_r = skeleton["joints"]["wrist_l"], skeleton["joints"]["wrist_r"]
        values: dict[str, Any] = {
            "gait.speed_kmh": round(3.2 + 0.3 * math.sin(t / 5.0), 3),
            "reach.left.height_m": round(wrist_l[2], 3), "reach.right.height_m": round(wrist_r[2], 3),
            "hand.left.pos_m": wrist_l, "hand.right.pos_m": wrist_r,
            "head.rotation_deg": round(25 * math.sin(t / 3.0), 2), "head.flexion_deg": round(8 * math.sin(t / 4.1), 2),
            "emg.trapezius_left.rms_uv": round(18 + 40 * reach + 3 * math.sin(t * 7.0), 2),
            "emg.trapezius_right.rms_uv": round(15 + 6 * abs(math.sin(t * 1.3)), 2),
            "emg.trapezius_left.quality": "ok", "emg.trapezius_right.quality": "ok",
            "heart.rate_bpm": round(92 + 8 * math.sin(t / 9.0)),
            "speech.command": ["go", "left", "right", "stop"][int(t // 8) % 4],
        }
        signals = {name: {"value": value, "unit": SIGNALS[name], "age_s": 0.02,
                          "lost": lost_now and name == "hand.left.pos_m"} for name, value in values.items()}
        minigame = None
        if self.current is not None:
            game = self.games[self.current]
            minigame = {"id": game["id"], "name": game["name"], "elapsed_s": round(self.elapsed_s, 2),
                        "remaining_s": round(max(0.0, game["duration_s"] - self.elapsed_s), 2),
                        "paused": self.paused, "sensor_lost": ["hand.left.pos_m"] if lost_now else []}
        return {
            "time_s": round(t, 3),
            "patient": {"id": self.patient, "alias": self.alias},
            "scene": "minigame" if self.current is not None else "island",
            "minigame": minigame,
            "signals": signals,
            "skeleton": skeleton,
            "minigames": [{"id": g["id"], "name": g["name"], "parameters": [dict(p) for p in g["parameters"]]}
                          for g in self.games.values()],
            "haptics": {"available": True, "strength": dict(self.strength)},
            "lost_devices": {"optical_markers": "marker hand.left not seen"} if lost_now else {},
        }
