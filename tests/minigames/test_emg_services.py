"""The mini-game API's EMG measures (``services.emg``) and Face of Cronos's numbers computed through them."""
from dataclasses import dataclass
from unittest.mock import MagicMock

import numpy as np
import pytest

from game.minigame_api import EmgMeasures, MiniGameServices, MovementLog, RewardCollector
from input_plugins.biosignals import filters
from minigames.face_of_cronos.game import FaceOfCronos
from mocap.parameters import emg


def test_relative_rest_time_is_the_fraction_of_samples_below_the_threshold():
    measures = EmgMeasures()
    assert measures.relative_rest_time([4.0, 20.0, 9.0, 30.0], threshold=10.0) == 0.5
    assert measures.relative_rest_time(np.array([3.0, 12.0, 15.0, 40.0, 2.0]), threshold=15.0) == pytest.approx(0.6)
    assert measures.relative_rest_time([10.0, 10.0], threshold=10.0) == 0.0      # at the threshold is not relaxed
    assert measures.relative_rest_time([], threshold=10.0) == 0.0


def test_cocontraction_is_the_other_sides_mean_over_the_active_sides():
    measures = EmgMeasures()
    assert measures.cocontraction(active=[40.0, 60.0], other=[10.0, 15.0]) == 0.25
    assert measures.cocontraction((80.0, 100.0, 120.0), (30.0, 30.0, 30.0)) == pytest.approx(0.3)
    assert measures.cocontraction([50.0], [75.0]) == 1.5          # the idle side working harder than the active one
    assert measures.cocontraction([0.0, 0.0], [12.0, 8.0]) == 0.0


def test_the_host_hands_every_game_the_emg_measures_without_wiring_them():
    services = MiniGameServices(bus=None, hud=None, audio=None, avatar=None, rewards=None, log=None, params={},
                                world=None, camera=None, shapes=None)
    assert isinstance(services.emg, EmgMeasures)
    assert services.emg.relative_rest_time([1.0, 99.0], 50.0) == 0.5


def test_the_input_layer_and_the_api_share_one_implementation():
    assert filters.relative_rest_time is emg.relative_rest_time and filters.cocontraction is emg.cocontraction
    envelope, _ = filters.emg_envelope(np.random.default_rng(3).normal(0, 30, 2048), rate_hz=1024.0)
    assert EmgMeasures().relative_rest_time(envelope, 25.0) == filters.relative_rest_time(envelope, 25.0)


# --- Face of Cronos over scripted signals: its co-contraction and rest times through services.emg ----------------

@dataclass(frozen=True)
class Said:
    value: str
    time_s: float


class ScriptedBus:
    """The few reads Face of Cronos makes: value(name, default) and get(name) for the spoken command."""

    def __init__(self):
        self.values = {}

    def value(self, name, default=None):
        return self.values.get(name, default)

    def get(self, name):
        return self.values.get(name)


REST_M = 0.8


def left_reach_heights(peak=2.05, n_up=30, n_hold=5):
    up = REST_M + (peak - REST_M) * (1 - np.cos(np.linspace(0, np.pi, n_up))) / 2
    return list(up) + [peak] * n_hold + list(up[::-1])


def play_one_left_reach():
    bus = ScriptedBus()
    log = MovementLog()
    rewards = RewardCollector({k: None for k in ("shell", "coin", "jade", "mask")}, {}, set_size=5)
    game = FaceOfCronos()
    params = {name: p.default for name, p in FaceOfCronos.parameters.items()}    # relaxed below 15 uV
    game.start(MiniGameServices(bus=bus, hud=MagicMock(), audio=MagicMock(), avatar=MagicMock(), rewards=rewards,
                                log=log, params=params, world=MagicMock(), camera=MagicMock(), shapes=MagicMock()))
    bus.values["speech.command"] = Said("left", 0.01)
    heights = [REST_M] * 10 + left_reach_heights() + [REST_M] * 40      # 115 frames; the reach is frames 10..74
    left_uv = [6.0] * 10 + [80.0] * 65 + list(np.linspace(80.0, 5.0, 40))
    right_uv = [6.0] * 10 + [20.0] * 65 + [6.0] * 40
    for h, left, right in zip(heights, left_uv, right_uv, strict=True):
        bus.values.update({"reach.left.height_m": h, "reach.right.height_m": REST_M,
                           "emg.trapezius_left.rms_uv": left, "emg.trapezius_right.rms_uv": right})
        game.update(0.05)
    return game, log


def test_face_of_cronos_measures_cocontraction_and_rest_time_through_the_api():
    game, log = play_one_left_reach()
    measures = game.measures()
    # While the left arm reached, the left trapezius ran at 80 uV and the right at 20 uV.
    assert measures["mean_cocontraction"] == 0.25
    [reach] = [r for r in log.records if r["movement"] == "reach"]
    assert reach["arm"] == "left" and reach["cocontraction"] == 0.25 and reach["relaxation_s"] is not None
    # Below 15 uV: left for the 10 frames before and the last 6 of its 40-frame fall from 80 to 5 uV (16 of 115),
    # right for the 10 frames before and the 40 after (50 of 115).
    assert measures["rest_time_left"] == round(16 / 115, 3) == 0.139
    assert measures["rest_time_right"] == round(50 / 115, 3) == 0.435
