"""Face of Cronos: reach detection at the study's top, per-arm goals, the climb, relaxation timing, the shoulder,
the voice honoured mid-reach; with scripted signals."""
from dataclasses import dataclass
from types import SimpleNamespace
from unittest.mock import MagicMock

import numpy as np
import pytest

from game.minigame_api import Commands, MiniGameServices, MovementLog, RewardCollector
from input_plugins.bus import BusReader, SignalBus
from input_plugins.clock import SteppedClock
from minigames.face_of_cronos.game import FaceOfCronos
from minigames.face_of_cronos.rules import (
    MAX_STEP_FACTOR,
    ArmChoice,
    Climb,
    ReachTracker,
    Shoulder,
    climb_for_reach,
)

REST = 0.8
GOALS = {"left": 1.9, "right": 1.9}
RNG = np.random.default_rng(11)


def test_a_reach_at_the_goal_climbs_one_step_lower_less_higher_more_capped():
    assert climb_for_reach(1.9, REST, 1.9, 0.6) == pytest.approx(0.6)
    assert climb_for_reach(1.35, REST, 1.9, 0.6) == pytest.approx(0.3)
    assert climb_for_reach(3.0, REST, 1.9, 0.6) == pytest.approx(0.6 * MAX_STEP_FACTOR)
    assert climb_for_reach(0.5, REST, 1.9, 0.6) == 0.0
    with pytest.raises(ValueError):
        climb_for_reach(1.0, REST, 0.7, 0.6)


def test_each_arm_climbs_against_its_own_goal():
    climb = Climb(face_height_m=6.0, reaches_allowed=10, goals_m={"left": 1.9, "right": 2.1}, rest_m=REST)
    left, _ = climb.add("left", 1.9, target_m=1.85)
    right, _ = climb.add("right", 1.9, target_m=2.05)
    assert left == pytest.approx(climb.step_m) and right == pytest.approx(climb.step_m * 1.1 / 1.3)
    assert climb.needed_per_reach_m("right") > climb.needed_per_reach_m("left")
    with pytest.raises(ValueError, match="right"):
        Climb(6.0, 10, {"left": 1.9}, REST)


def test_low_reaches_must_be_made_up_by_later_ones():
    climb = Climb(face_height_m=6.0, reaches_allowed=10, goals_m=GOALS, rest_m=REST)
    for _ in range(4):
        climb.add("left", 1.6, target_m=1.85)           # below the goal: behind schedule
    assert climb.remaining_m > 6.0 - 4 * climb.step_m
    assert climb.needed_per_reach_m("left") > 1.9       # so the rest must go higher than the goal
    for _ in range(6):
        climb.add("left", climb.needed_per_reach_m("left") + 0.01, target_m=1.85)
    assert climb.at_top and climb.over


def test_not_reaching_the_top_ends_after_the_allowed_reaches():
    climb = Climb(6.0, 5, GOALS, REST)
    holds = [climb.add("right", 1.7, target_m=1.85)[1] for _ in range(5)]
    assert climb.over and not climb.at_top and holds == [False] * 5 and climb.holds == 0


def feed(tracker, heights, emg, dt=0.05, threshold=15.0):
    ended, relaxed = [], []
    for i, (h, e) in enumerate(zip(heights, emg, strict=True)):
        a, b = tracker.update(i * dt, h, (0.2, 0.3, h), e, threshold)
        ended += [a] if a else []
        relaxed += [b] if b else []
    return ended, relaxed


def reach_profile(peak=2.05, n_up=30, n_hold=5, n_down=30):
    up = REST + (peak - REST) * (1 - np.cos(np.linspace(0, np.pi, n_up))) / 2
    return list(up) + [peak] * n_hold + list(up[::-1])


def test_a_reach_is_found_with_height_time_velocity_and_path():
    tracker = ReachTracker("left", REST)
    heights = [REST] * 10 + reach_profile() + [REST] * 40
    emg = [6.0] * 10 + [80.0] * 65 + list(np.linspace(80, 5, 40))
    ended, relaxed = feed(tracker, heights, emg)
    assert len(ended) == 1
    reach = ended[0]
    assert reach.arm == "left" and reach.peak_m == pytest.approx(2.05)
    assert 0.5 < reach.movement_time_s < 2.0
    assert reach.peak_speed_m_s > 1.0
    assert len(reach.path) > 20 and len(reach.path[0]) == 4
    assert reach.path[0][3] <= tracker.start_above_m and reach.path[-1][3] <= tracker.start_above_m
    assert relaxed == [reach] and 0.5 < reach.relax_s < 2.5


def test_the_top_is_where_the_velocity_crosses_zero_not_a_noise_spike_on_the_way_down():
    tracker = ReachTracker("right", REST)
    heights = [REST] * 10 + reach_profile(peak=1.95, n_hold=20) + [REST] * 10
    heights = list(np.array(heights) + RNG.normal(0, 0.002, len(heights)))
    [reach] = feed(tracker, heights, [6.0] * len(heights))[0]
    assert reach.peak_m == pytest.approx(1.95, abs=0.008)
    hold_s = ((10 + 29) * 0.05, (10 + 30 + 20) * 0.05)
    assert hold_s[0] - 0.05 <= reach.peak_s <= hold_s[1]      # on the plateau the patient held


def test_the_mean_of_the_reach_tops_is_the_true_mean():
    tops = [1.80, 2.00, 1.90, 2.10, 1.95]
    tracker = ReachTracker("left", REST)
    heights = [REST] * 10
    for top in tops:
        heights += reach_profile(peak=top, n_up=24, n_hold=3) + [REST] * 15
    ended, _ = feed(tracker, heights, [6.0] * len(heights))
    assert [r.peak_m for r in ended] == pytest.approx(tops, abs=0.002)


def test_no_relaxation_before_the_next_reach_is_recorded_as_none():
    tracker = ReachTracker("right", REST)
    heights = [REST] * 5 + reach_profile() + [REST] * 3 + reach_profile() + [REST] * 5
    ended, relaxed = feed(tracker, heights, [60.0] * len(heights))
    assert len(ended) == 2 and relaxed == []
    assert ended[0].relax_s is None


def test_small_movements_are_not_reaches():
    tracker = ReachTracker("left", REST)
    ended, _ = feed(tracker, [REST + 0.2 * np.sin(i / 5) for i in range(200)], [6.0] * 200)
    assert ended == []


def test_the_shoulder_height_comes_from_the_rigs_reach_tops():
    shoulder = Shoulder()
    assert shoulder.height_m("left") is None
    for peak, above in ((1.95, 0.50), (2.00, 0.54), (1.90, 0.46)):
        shoulder.seen("left", peak, above)
    assert shoulder.height_m("left") == pytest.approx(1.45) and shoulder.height_m("right") is None


# --- the voice, honoured in the middle of a reach -----------------------------------------------------------------
def test_a_command_during_a_reach_is_honoured_within_300_ms_of_game_time():
    clock = SteppedClock()
    bus = SignalBus(clock)
    commands = Commands(SimpleNamespace(bus=BusReader(bus), keys=None))
    choice = ArmChoice()
    tracker = ReachTracker("left", REST)
    dt = 1 / 60
    heights = [REST] * 30 + reach_profile(n_up=60, n_hold=30) + [REST] * 60
    said_s = honoured_s = None
    ended = []
    for k, h in enumerate(heights):
        clock.advance(dt)
        t = k * dt
        if k == 5:
            bus.publish("speech.command", "left")
        if tracker.current is not None and said_s is None and h > 1.8:
            bus.publish("speech.command", "right")        # mid-reach, while the game measures the left arm
            said_s = t
        choice.update(t, commands.poll())
        if said_s is not None and honoured_s is None and choice.arm == "right":
            honoured_s = t
        e, _ = tracker.update(t, h, None, 6.0, 15.0, chosen_arm=choice.arm)
        ended += [e] if e else []
    assert said_s is not None and honoured_s is not None
    assert honoured_s - said_s <= 0.3
    assert choice.changes == [(pytest.approx(5 * dt), "left"), (pytest.approx(honoured_s), "right")]
    [reach] = ended                                    # the reach under way was not lost ...
    assert reach.chosen_arm == "left" and reach.peak_m == pytest.approx(2.05)   # ... and keeps the arm it began with


# --- the whole game over a scripted bus ---------------------------------------------------------------------------
@dataclass(frozen=True)
class Said:
    value: object
    time_s: float


class ScriptedBus:
    def __init__(self):
        self.signals = {}

    def set(self, name, value, time_s):
        self.signals[name] = Said(value, time_s)

    def value(self, name, default=None):
        return self.signals[name].value if name in self.signals else default

    def get(self, name):
        return self.signals.get(name)


def play(arm_tops, params=None, shoulder_m=1.45, dt=0.05):
    """Say each arm, then reach with it to each top; the rig publishes each top above the shoulder."""
    bus, log = ScriptedBus(), MovementLog()
    rewards = RewardCollector({k: None for k in ("shell", "coin", "jade", "mask")}, {}, set_size=5)
    game = FaceOfCronos()
    values = {name: p.default for name, p in FaceOfCronos.parameters.items()} | (params or {})
    game.start(MiniGameServices(bus=bus, hud=MagicMock(), audio=MagicMock(), avatar=MagicMock(), rewards=rewards,
                                log=log, params=values, world=MagicMock(), camera=MagicMock(), shapes=MagicMock()))
    t = 0.0

    def frame(heights, top=None):
        nonlocal t
        t += dt
        for a in ("left", "right"):
            bus.set(f"reach.{a}.height_m", heights.get(a, REST), t)
            bus.set(f"emg.trapezius_{a}.rms_uv", 6.0, t)
        if top is not None and shoulder_m is not None:
            bus.set(f"reach.{top[0]}.peak_m", top[1], t)
            bus.set(f"reach.{top[0]}.above_shoulder_m", top[1] - shoulder_m, t)
        game.update(dt)

    for arm, top in arm_tops:
        bus.set("speech.command", arm, t + dt / 2)
        for _ in range(5):
            frame({})
        profile = reach_profile(peak=top)
        for k, h in enumerate(profile):
            frame({arm: h}, (arm, top) if k == len(profile) // 2 + 3 else None)   # the rig confirms the top
        for _ in range(40):
            frame({})
    return game, log


def test_the_game_reports_the_mean_of_each_arms_reach_tops_above_floor_and_shoulder():
    left, right = [1.90, 2.00, 1.95], [1.80, 1.86]
    game, log = play([("left", left[0]), ("right", right[0]), ("left", left[1]), ("right", right[1]),
                      ("left", left[2])])
    m = game.measures()
    assert m["mean_reach_left_m"] == pytest.approx(np.mean(left), abs=0.002)
    assert m["mean_reach_right_m"] == pytest.approx(np.mean(right), abs=0.002)
    assert m["mean_reach_left_above_shoulder_m"] == pytest.approx(np.mean(left) - 1.45, abs=0.002)
    assert m["mean_reach_right_above_shoulder_m"] == pytest.approx(np.mean(right) - 1.45, abs=0.002)
    assert (m["reaches_left"], m["reaches_right"]) == (3, 2)
    assert m["best_left_m"] == pytest.approx(2.00, abs=0.002)
    assert list(m)[:2] == ["mean_reach_left_m", "mean_reach_right_m"]       # the end screen shows these first
    reaches = [r for r in log.records if r["movement"] == "reach"]
    assert len(reaches) == 5 and all(r["above_shoulder_m"] is not None for r in reaches)
    assert FaceOfCronos.baseline_measures == {"mean_reach_left_m": "reach_height_left_m",
                                              "mean_reach_right_m": "reach_height_right_m"}


def test_without_a_shoulder_from_the_rig_the_height_above_it_is_unknown_not_invented():
    game, _ = play([("left", 1.9)], shoulder_m=None)
    m = game.measures()
    assert m["mean_reach_left_m"] == pytest.approx(1.9, abs=0.002)
    assert m["mean_reach_left_above_shoulder_m"] is None and m["mean_reach_right_m"] is None
    assert m["reaches_right"] == 0


def test_per_arm_goals_and_targets_decide_the_climb_and_the_holds():
    params = {"goal_height_left_m": 1.9, "goal_height_right_m": 2.2, "target_height_left_m": 1.85,
              "target_height_right_m": 2.15}
    game, _ = play([("left", 1.9), ("right", 1.9)], params=params)
    assert game.climb.holds == 1                      # 1.9 is a hold for the left arm, not for the right one
    step = game.climb.step_m
    assert game.climb.climbed_m == pytest.approx(step + step * (1.9 - REST) / (2.2 - REST), abs=0.01)
    names = {p.default_from for p in FaceOfCronos.parameters.values()}
    assert {"goal.reach_height_left_m", "goal.reach_height_right_m", "baseline.reach_height_left_m",
            "baseline.reach_height_right_m"} <= names


def test_the_game_switches_arm_on_the_frame_the_word_arrives_mid_reach_and_keeps_the_reach():
    game, _ = play([("left", 1.95)])
    bus = game.services.bus
    dt = 0.05
    t = 100.0
    profile = reach_profile(peak=1.95)
    switched_after_s = None
    for k, h in enumerate(profile):
        t += dt
        bus.set("reach.left.height_m", h, t)
        if k == len(profile) // 2:                       # at the top of a left reach, the patient says "right"
            bus.set("speech.command", "right", t)
            said = t
        game.update(dt)
        if switched_after_s is None and game.arm == "right":
            switched_after_s = t - said
    for _ in range(10):
        bus.set("reach.left.height_m", REST, t := t + dt)
        game.update(dt)
    assert switched_after_s is not None and switched_after_s <= 0.3
    assert game.measures()["reaches_left"] == 2          # the reach under way still counted for the left arm
