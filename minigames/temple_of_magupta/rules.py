"""The rules of the Temple of Magupta, without rendering (reference 7.3.3.1 and 7.3.4.1).

Walking speed relative to the baseline picks a zone: below -10 % red (the explorer slows), within
+-10 % yellow (the speed holds), above +10 % green (it speeds up, to a maximum). Five invisible lanes;
"left" and "right" move one lane and never past the outer ones. Artifacts lie in the lanes; holes and
falling debris cost time, never a life. Reach the room at the end before the time runs out.

The game's walking speed is the study's (reference 7.5.1.4): the mean over the whole game, weighted by
time (`game.minigame_api.mean_over_time`), so a slow frame counts for as long as it lasted.

>>> speed_zone(3.0, baseline_kmh=3.5)
'red'
>>> lanes = Lanes(); lanes.move("left"), lanes.move("left"), lanes.move("left"), lanes.index
(True, True, False, 0)
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from game.minigame_api import mean_over_time

LANES = 5
ZONE_BAND = 0.10              # +-10 % around the baseline (reference 7.3.4.1)
ACCELERATION_M_S2 = 0.6       # how fast the explorer speeds up in the green zone ...
DECELERATION_M_S2 = 0.8       # ... and slows in the red zone
START_SPEED_M_S = 3.0         # the explorer's speed when the patient walks at the baseline
COLLISION_PENALTY_S = 5.0     # a hole or debris costs this much time ...
STUMBLE_FACTOR = 0.6          # ... and this share of the speed is kept after the stumble
OBSTACLES = ("hole", "debris")


def speed_zone(patient_kmh: float, baseline_kmh: float, band: float = ZONE_BAND) -> str:
    if baseline_kmh <= 0:
        raise ValueError("the baseline walking speed must be above 0 km/h")
    ratio = patient_kmh / baseline_kmh
    if ratio < 1 - band:
        return "red"
    if ratio > 1 + band:
        return "green"
    return "yellow"


class Lanes:
    def __init__(self, count: int = LANES) -> None:
        self.count = count
        self.index = count // 2

    def move(self, command: str) -> bool:
        """Apply "left" or "right"; False when it would leave the tunnel (or is not a lane command)."""
        step = {"left": -1, "right": 1}.get(command)
        if step is None or not 0 <= self.index + step < self.count:
            return False
        self.index += step
        return True


@dataclass(frozen=True)
class Item:
    distance_m: float
    lane: int
    kind: str                 # an artifact type, "hole" or "debris"


def make_course(length_m: float, artifact_types: list[str], artifacts_per_100m: float, obstacles_per_100m: float,
                seed: int = 1, start_clear_m: float = 20.0, spacing_m: float = 6.0) -> list[Item]:
    """Items in rows every ``spacing_m``; a row never blocks every lane, and never puts two items in one lane.

    Rarer artifact types are worth more and placed less often.
    """
    rng = np.random.default_rng(seed)
    rows = np.arange(start_clear_m, length_m - 10.0, spacing_m)
    per_row_artifacts = artifacts_per_100m * spacing_m / 100.0
    per_row_obstacles = obstacles_per_100m * spacing_m / 100.0
    weights = np.array([1.0 / (i + 1) for i in range(len(artifact_types))])
    weights /= weights.sum()
    items = []
    for distance in rows:
        free = list(rng.permutation(LANES))
        n_obstacles = min(LANES - 1, rng.poisson(per_row_obstacles))     # one lane always stays open
        for _ in range(n_obstacles):
            items.append(Item(float(distance), int(free.pop()), str(rng.choice(OBSTACLES))))
        for _ in range(min(len(free), rng.poisson(per_row_artifacts))):
            items.append(Item(float(distance), int(free.pop()), str(rng.choice(artifact_types, p=weights))))
    return items


@dataclass
class Event:
    kind: str                 # "artifact", "collision", "finished", "timeout"
    item: Item | None = None


@dataclass
class TempleRun:
    """One run through the tunnel. ``step`` once per frame with the patient's walking speed."""

    course: list[Item]
    length_m: float
    time_limit_s: float
    baseline_kmh: float
    max_speed_m_s: float = 6.0
    distance_m: float = 0.0
    speed_m_s: float = START_SPEED_M_S
    time_left_s: float = 0.0
    lanes: Lanes = field(default_factory=Lanes)
    collisions: int = 0
    zone_time_s: dict = field(default_factory=lambda: {"red": 0.0, "yellow": 0.0, "green": 0.0})
    speeds_kmh: list = field(default_factory=list)      # the patient's walking speed, every step ...
    times_s: list = field(default_factory=list)         # ... at the end of that step (game time)
    elapsed_s: float = 0.0
    done: bool = False
    success: bool = False

    def __post_init__(self) -> None:
        self.time_left_s = self.time_limit_s
        self._next = 0
        self.course = sorted(self.course, key=lambda item: item.distance_m)

    def step(self, dt_s: float, patient_kmh: float) -> list[Event]:
        if self.done:
            return []
        zone = speed_zone(patient_kmh, self.baseline_kmh)
        self.zone_time_s[zone] += dt_s
        self.elapsed_s += dt_s
        self.speeds_kmh.append(patient_kmh)
        self.times_s.append(self.elapsed_s)
        if zone == "green":
            self.speed_m_s = min(self.max_speed_m_s, self.speed_m_s + ACCELERATION_M_S2 * dt_s)
        elif zone == "red":
            self.speed_m_s = max(0.0, self.speed_m_s - DECELERATION_M_S2 * dt_s)
        before = self.distance_m
        self.distance_m = min(self.length_m, self.distance_m + self.speed_m_s * dt_s)
        self.time_left_s -= dt_s
        events = []
        while self._next < len(self.course) and self.course[self._next].distance_m <= self.distance_m:
            item = self.course[self._next]
            self._next += 1
            if item.distance_m < before or item.lane != self.lanes.index:
                continue
            if item.kind in OBSTACLES:
                self.collisions += 1
                self.time_left_s -= COLLISION_PENALTY_S
                self.speed_m_s *= STUMBLE_FACTOR
                events.append(Event("collision", item))
            else:
                events.append(Event("artifact", item))
        if self.distance_m >= self.length_m:
            self.done = self.success = True
            events.append(Event("finished"))
        elif self.time_left_s <= 0:
            self.time_left_s = 0.0
            self.done = True
            events.append(Event("timeout"))
        return events

    def upcoming(self, ahead_m: float) -> list[Item]:
        """Items still ahead within ``ahead_m`` (what the tunnel shows)."""
        return [i for i in self.course[self._next:] if i.distance_m <= self.distance_m + ahead_m]

    def mean_speed_kmh(self) -> float:
        """The patient's mean walking speed over the game so far, weighted by time (0.0 before the first step)."""
        mean = mean_over_time(self.times_s, self.speeds_kmh)
        return 0.0 if mean is None else mean
