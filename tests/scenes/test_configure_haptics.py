"""Configure > Haptic feedback, driven by key events as the therapist drives it: the settings and the tactor map land
in the profile (and its history), a tactor is tested, the 6.9.3.4 calibration fits and stores the factor, the live
plot follows the sleeve; every page is readable on 16:9 and 16:10. The simulated sleeve runs on a stepped clock."""
from __future__ import annotations

import pytest
import yaml

from game.haptics_service import HapticsService
from haptics.modes.saltation import fit_calibration_factor
from haptics.rig_output import output_from_config
from scenes.configure_haptics import CALIBRATION_SPEEDS_M_S, PAGES
from tests.scenes.screen_layout import assert_readable
from tests.scenes.test_configure import PATIENT, Screen


class HapticsScreen(Screen):
    """The Configure scene with the simulated sleeve behind it."""

    def __init__(self, tmp_path, aspect: float = 16 / 9, device: bool = True) -> None:
        from game.discovery import BUILTIN_DIR, discover
        super().__init__(tmp_path, aspect, minigames=discover([BUILTIN_DIR]).games)
        self.now_s = 50.0
        self.output = None
        if device:
            self.output = output_from_config([{"type": "simulated_haptics", "name": "sleeve", "tactors": 12}],
                                                   "rigs/test.yaml", clock=lambda: self.now_s,
                                                   run_folder=tmp_path / "haptics-run")
            self.output.start(thread=False)
        self.sent: list[tuple] = []
        self.services.haptics = HapticsService(self.output, self.profile, record=lambda *row: self.sent.append(row))

    def frame(self) -> None:
        super().frame()
        output = getattr(self, "output", None)
        if output is not None:
            self.now_s += 1 / 30
            output.step()

    @property
    def panel(self):
        return self.scene.haptics

    def to_page(self, name: str) -> None:
        while self.panel.row:
            self.press("arrow_up")
        while PAGES[self.panel.page] != name:
            self.press("arrow_right")

    def to_setting(self, key: str) -> None:
        keys = [k for k, _ in self.panel._settings_rows()]
        while self.panel.row == 0 or keys[self.panel.row - 1] != key:
            self.press("arrow_down")


@pytest.fixture
def screen(tmp_path):
    s = HapticsScreen(tmp_path)
    s.choose("haptics")
    assert s.panel is not None
    yield s
    s.close()


def test_settings_are_saved_into_the_profile_and_its_history(screen):
    assert screen.says("Devices: sleeve (12 tactors)") and screen.says("Feedback for this patient")
    screen.to_setting("strength.guidance")
    screen.press("arrow_right", "arrow_right")
    screen.to_setting("games.temple_of_magupta")
    screen.press("arrow_left")
    screen.to_setting("guidance.forearm_r")
    screen.press("arrow_right")                      # position -> rotation
    assert screen.says("rotation")
    screen.press("enter")
    assert screen.panel is None
    saved = yaml.safe_load(screen.store.path(PATIENT).read_text())["haptics"]
    assert saved["strength"]["guidance"] == pytest.approx(0.7)
    assert saved["games"]["temple_of_magupta"] is False and saved["guidance"]["forearm_r"] == ["rotation"]
    assert not screen.profile.haptics_on("temple_of_magupta") and screen.profile.haptics_on("lantern_lift")
    assert any(h["what"] == "haptics" for h in screen.profile.history)


def test_esc_leaves_the_settings_as_they_were(screen):
    screen.to_setting("enabled")
    screen.press("arrow_right")
    screen.press("escape")
    assert screen.panel is None and screen.profile.haptics["enabled"] is True


def test_each_tactor_is_tested_moved_and_turned(screen):
    screen.to_page("Tactors")
    screen.press("arrow_down")                       # sleeve 0, on the right upper arm
    assert screen.says("sleeve 0: Right upper arm")
    screen.press("t")
    assert [(r[1], r[2], r[5]) for r in screen.sent] == [("sleeve", 0, "test")]
    screen.press("arrow_right")                      # to the right forearm
    screen.press("n")                                # +z -> -z
    assert screen.says("sleeve 0: Right forearm")
    screen.press("enter")
    layout = screen.profile.haptics["layout"]["placements"]
    assert layout[0]["segment"] == "forearm_r" and layout[0]["axis"] == "-z"
    assert layout[0]["position"][2] < 0                       # on the skin facing down
    assert screen.services.haptics.layout.find("sleeve", 0).segment == "forearm_r"
    assert any(h["what"] == "haptics.layout" for h in screen.profile.history)


def test_the_speed_calibration_fits_and_stores_the_factor(screen):
    screen.to_page("Speed calibration")
    first = CALIBRATION_SPEEDS_M_S[0]
    assert screen.says(f"{first:.2f} m/s")
    screen.press("enter")                            # plays the stroke
    assert screen.panel.trial_state == "answer"
    for _ in range(70):                              # the stroke runs on the sleeve (2 s for 0.6 m)
        screen.frame()
    assert {r[5] for r in screen.sent} == {"saltation"} and [r[2] for r in screen.sent] == [0, 4, 8]
    screen.press("arrow_right", "arrow_right", "arrow_right")      # "faster": felt 0.06 m/s faster
    screen.press("enter")
    assert screen.profile.haptics["calibration_trials"] == [[first, pytest.approx(first + 0.06)]]
    assert screen.says("two are needed")
    screen.press("enter", "arrow_right", "arrow_right", "enter")   # the second trial, felt 0.04 faster
    trials = screen.profile.haptics["calibration_trials"]
    assert len(trials) == 2
    factor = fit_calibration_factor(trials)
    assert factor > 1 and screen.profile.haptics["calibration_factor"] == pytest.approx(factor, abs=1e-3)
    assert screen.says(f"Calibration factor {factor:.2f} from 2 trials")
    saved = yaml.safe_load(screen.store.path(PATIENT).read_text())["haptics"]
    assert saved["calibration_factor"] == pytest.approx(factor, abs=1e-3)
    assert any(h["what"] == "haptics.calibration_factor" for h in screen.profile.history)


def test_the_live_plot_follows_the_sleeve(screen):
    screen.to_page("Live plot")
    screen.press("enter")                            # a test pattern
    for _ in range(20):
        screen.frame()
    assert max(screen.panel.plot["Right arm"]) > 0 and max(screen.panel.plot["Left arm"]) == 0
    assert screen.panel.plot_lines


@pytest.mark.parametrize("aspect", [16 / 9, 16 / 10])
def test_every_page_is_readable(tmp_path, aspect):
    s = HapticsScreen(tmp_path, aspect)
    s.choose("haptics")
    for name in PAGES:
        s.to_page(name)
        s.press("arrow_down")
        if name == "Speed calibration":
            s.press("enter")
        assert_readable(s.aspect2d, aspect, f"haptics editor, {name}")
        if name == "Speed calibration":
            s.press("escape")                        # the trial dropped: the tabs move again
            assert s.panel is not None and s.panel.trial_state == "ready"
    s.close()


def test_without_a_device_the_editor_says_so(tmp_path):
    s = HapticsScreen(tmp_path, device=False)
    s.choose("haptics")
    assert s.says("No haptic device in this rig")
    s.to_page("Speed calibration")
    s.press("enter")
    assert any("No haptic device" in n for n in s.services.notices.all)
    s.close()


def test_a_malformed_stored_layout_without_a_service_opens_the_panel_with_a_notice(tmp_path):
    s = HapticsScreen(tmp_path, device=False)
    s.services.haptics = None
    s.profile.haptics["layout"] = {"placements": [{"device": "sleeve", "tactor": 0, "segment": "forearm_r",
                                                   "position": [0.1, 0.0], "axis": "+x"}]}
    s.choose("haptics")
    assert s.panel is not None and s.panel.layout.placements == []
    assert any("placements[0].position" in n and PATIENT in n for n in s.services.notices.all)
    s.close()
