"""The game's haptic feedback: a mini-game's requests become tactor commands on the simulated sleeve, on the body as
the avatar stands; the patient's switches, the therapist's key and the scene's state turn it off; every command
sent lands in haptics.csv. The output runs on a stepped clock (``step``), no thread, no wall clock."""
from __future__ import annotations

import csv
import tempfile

import pytest
from panda3d.core import NodePath

from game.avatar import Avatar, load_skeleton
from game.haptics_service import HapticsService
from game.minigame_api import HapticsApi
from game.session_data import HAPTICS_COLUMNS, SessionData
from haptics.rig_output import output_from_config
from profiles.profile import Profile

SLEEVE = [{"type": "simulated_haptics", "name": "sleeve", "tactors": 12}]


class Scene:
    """What the service reads of the scene playing: paused, ended, its game's signals on the bus."""

    def __init__(self) -> None:
        self.paused = self.ended = False
        self.game = None


class Rig:
    def __init__(self, profile: Profile | None = None, record=None) -> None:
        self.now_s = 100.0
        # its own run folder: the emergency-stop flag and the registry of running outputs are not the machine's
        self.output = output_from_config(SLEEVE, "rigs/test.yaml", clock=lambda: self.now_s,
                                               run_folder=tempfile.mkdtemp())
        self.events: list[tuple[str, dict]] = []
        self.notices: list[str] = []
        self.rows: list[tuple] = []
        self.profile = profile or Profile.new("P-0042")
        self.service = HapticsService(self.output, self.profile, record=record or (lambda *row: self.rows.append(row)),
                                      event=lambda kind, **f: self.events.append((kind, f)),
                                      notify=self.notices.append, clock=lambda: self.now_s)
        self.output.start(thread=False)
        self.world = NodePath("world")
        self.avatar = Avatar(self.world, load_skeleton())
        self.scene = Scene()

    def play(self, game: str = "lantern_lift") -> HapticsApi:
        api = HapticsApi()
        api.bind(self.service.enter_game(game, self.avatar, self.world))
        return api

    def run(self, seconds: float, dt_s: float = 0.005) -> list[list[float]]:
        """Step the output thread's turns (and the frames) for ``seconds``; the sleeve's levels at each step."""
        levels = []
        for _ in range(int(round(seconds / dt_s))):
            self.service.frame(dt_s, self.scene)
            self.output.step()
            levels.append(list(self.output.state()["sleeve"]))
            self.now_s += dt_s
        return levels

    def lit(self, levels: list[list[float]]) -> set[int]:
        return {t for frame in levels for t, v in enumerate(frame) if v > 0}


def test_without_a_device_every_call_does_nothing():
    api = HapticsApi()
    assert not api.enabled and api.directions == ()
    api.cue("success"), api.contact("forearm_r", (0, 0, 1), (0, 0, -1), 1.0), api.saltation("up", 0.3)
    service = HapticsService(None, Profile.new("P-1"))
    api.bind(service.enter_game("lantern_lift", None, None))
    assert not api.enabled
    api.cue("range_reached")
    service.frame(0.03, Scene())
    service.close()
    with pytest.raises(ValueError, match="unknown haptic cue 'relaxx'"):
        api.cue("relaxx")


def test_a_cue_lights_its_tactors_and_every_command_is_recorded():
    rig = Rig()
    api = rig.play()
    assert api.enabled and "distal" in api.directions
    api.cue("range_reached")
    assert rig.lit(rig.run(0.4)) == {4, 5, 6, 7}            # around the elbow, twice
    pulses = [row for row in rig.rows if row[5] == "cue"]
    assert len(pulses) == 8 and {row[1] for row in pulses} == {"sleeve"}
    assert all(0 < row[3] <= 0.7 + 1e-9 for row in pulses)    # the cue strength, 0.7 by default


def test_a_stroke_runs_along_the_arm_at_the_calibrated_pace():
    rig = Rig()
    rig.profile.haptics["arm_length_m"] = 0.6
    api = rig.play()
    api.saltation("distal", speed_m_s=0.6)                     # 1 s for the arm: three pulses 40 ms, 440 ms apart
    rig.run(1.2)
    starts = [(row[2], row[0]) for row in rig.rows if row[5] == "saltation"]
    assert [t for t, _ in starts] == [0, 4, 8]
    assert starts[1][1] - starts[0][1] == pytest.approx(0.48, abs=0.006)
    rig.rows.clear()
    rig.profile.haptics["calibration_factor"] = 1.5           # a patient who feels strokes too fast: longer gaps
    api.saltation("distal", speed_m_s=0.6)
    rig.run(1.6)
    starts = [row[0] for row in rig.rows if row[5] == "saltation"]
    assert starts[1] - starts[0] == pytest.approx(0.04 + 0.44 * 1.5, abs=0.006)


def test_a_speed_the_arm_cannot_show_is_skipped_with_a_warning_not_an_error(caplog):
    rig = Rig()
    api = rig.play()
    api.saltation("up", speed_m_s=9.0)
    assert rig.run(0.2) and not rig.rows and "saltation up at 9 m/s" in caplog.text
    with pytest.raises(ValueError, match="unknown saltation direction 'upwards'"):
        api.saltation("upwards", 0.3)


def test_a_touch_from_the_side_buzzes_the_tactors_facing_it():
    rig = Rig()
    api = rig.play()
    wrist = rig.avatar.joint("hand_r").getPos(rig.world)
    # Something presses on the outside of the right forearm near the wrist, pushing inwards (towards -x).
    api.contact("forearm_r", (wrist.x + 0.05, wrist.y, wrist.z + 0.1), (-1, 0, 0), intensity=1.0)
    lit = rig.lit(rig.run(0.2))
    assert lit and lit <= {4, 8}                               # the back of the forearm (outwards, arm hanging)
    touches = lambda: len([r for r in rig.rows if r[5] == "augmentation"])      # noqa: E731
    api.contact("forearm_r", (wrist.x + 0.05, wrist.y, wrist.z + 0.1), (-1, 0, 0), intensity=1.0)
    rig.run(0.05)
    assert touches() == len(lit)                 # a contact the game reports every frame is one touch, not a buzz
    rig.run(0.1)
    api.contact("forearm_r", (wrist.x + 0.05, wrist.y, wrist.z + 0.1), (-1, 0, 0), intensity=1.0)
    rig.run(0.05)
    assert touches() == len(lit) * 2


def test_guidance_pulls_towards_the_target_and_stops_there():
    rig = Rig()
    api = rig.play()
    elbow = rig.avatar.joint("forearm_r").getPos(rig.world)
    api.guide("forearm_r", target_position_m=(elbow.x + 0.3, elbow.y, elbow.z))      # out to the right
    lit = rig.lit(rig.run(0.3))
    assert lit and lit <= {0, 4, 8, 1, 5, 9, 3, 7, 11}
    assert all(rig.service.layout.find("sleeve", t).segment == "forearm_r" for t in lit)
    rig.rows.clear()
    api.guide("forearm_r", target_position_m=(elbow.x, elbow.y, elbow.z))            # there
    levels = rig.run(0.3)
    assert not any(levels[-1])
    api.stop_guiding()
    assert not rig.service._guided


def test_the_patients_switches_and_the_therapists_key_stop_it():
    profile = Profile.new("P-0042")
    profile.haptics["games"]["temple_of_magupta"] = False
    rig = Rig(profile)
    temple = rig.play("temple_of_magupta")
    assert not temple.enabled
    temple.cue("success")
    assert not rig.lit(rig.run(0.2))
    lanterns = rig.play("lantern_lift")
    lanterns.cue("success")
    rig.run(0.05)
    assert rig.service.toggle_therapist_off()                   # F9: everything off at once
    assert not any(rig.output.state()["sleeve"]) and not lanterns.enabled
    assert ("haptics_off", {"reason": "therapist's key"}) in rig.events and "F9" in rig.notices[-1]
    lanterns.cue("success")
    assert not rig.lit(rig.run(0.3))
    assert not rig.service.toggle_therapist_off()
    assert lanterns.enabled
    profile.haptics["enabled"] = False                          # off for this patient altogether
    assert not lanterns.enabled


@pytest.mark.parametrize("state", ["paused", "ended"])
def test_a_pause_or_the_games_end_turns_every_motor_off(state):
    rig = Rig()
    api = rig.play()
    elbow = rig.avatar.joint("forearm_r").getPos(rig.world)
    api.guide("forearm_r", target_position_m=(elbow.x + 0.3, elbow.y, elbow.z))
    assert any(rig.run(0.1)[-1])
    setattr(rig.scene, state, True)
    levels = rig.run(0.05)
    assert not any(levels[-1]) and not api.enabled
    assert rig.events[-1][0] == "haptics_off" and rig.events[-1][1]["reason"] in ("paused", "game ended")
    if state == "paused":
        rig.scene.paused = False
        rig.run(0.01)
        assert api.enabled


def test_leaving_the_scene_and_closing_turn_every_motor_off():
    rig = Rig()
    api = rig.play()
    api.cue("warning")
    assert any(rig.run(0.05)[-1])
    rig.service.scene_left()
    assert not any(rig.output.state()["sleeve"]) and not api.enabled
    assert ("haptics_off", {"reason": "scene end"}) in rig.events
    rig.service.close()
    assert ("haptics_off", {"reason": "exit"}) in rig.events


def test_haptics_csv_holds_every_command_sent(tmp_path):
    data = SessionData(tmp_path, bus=_Bus(), start_s=0.0, record_input=lambda path: _Closed())
    rig = Rig(record=data.haptic)
    api = rig.play()
    api.cue("success")
    rig.run(0.5)
    data.close()
    data.haptic(1.0, "sleeve", 0, 0.5, 10.0, "cue")           # a late one from the output thread: dropped
    with (tmp_path / "haptics.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert tuple(rows[0]) == HAPTICS_COLUMNS
    assert len(rows) == 9 and {r["tactor"] for r in rows} == {"0", "4", "8"} and {r["mode"] for r in rows} == {"cue"}
    times = [float(r["time_s"]) for r in rows]
    assert times == sorted(times) and float(rows[0]["intensity"]) > 0 and float(rows[0]["duration_ms"]) == 60.0


class _Bus:
    def get(self, name):
        return None

    def value(self, name, default=None):
        return default

    def fresh(self, name, max_age_s=None):
        return False


class _Closed:
    def close(self) -> None:
        pass


def test_a_segments_rest_rotation_is_found_once_per_joint_not_every_frame(monkeypatch):
    import numpy as np

    import game.haptics_service as service_module

    rig = Rig()
    rig.play()
    calls = []
    original = service_module._rest_rotation
    monkeypatch.setattr(service_module, "_rest_rotation", lambda *a: (calls.append(a[1]), original(*a))[1])
    first = rig.service.segment_frame("forearm_r")
    for _ in range(5):
        again = rig.service.segment_frame("forearm_r")
    assert calls == ["forearm_r"]
    assert np.allclose(first[0], again[0]) and np.allclose(first[1], again[1])
    rig.avatar._build(load_skeleton())              # a new body: new joints, their rest looked at afresh
    rebuilt = rig.service.segment_frame("forearm_r")
    assert calls == ["forearm_r", "forearm_r"]
    assert np.allclose(rebuilt[1], first[1])


def test_the_hud_is_painted_from_the_outputs_levels_without_another_copy_per_frame():
    rig = Rig()
    rig.play()
    levels = {"sleeve": [0.0] * 12}
    rig.output.state = lambda: levels
    seen = []

    class Hud:
        def update(self, dt_s, state, active=True):
            seen.append(state)

    rig.service.hud = Hud()
    rig.service.frame(0.03, rig.scene)
    assert seen == [levels] and seen[0] is levels
    assert rig.service.state() == levels and rig.service.state() is not levels      # the editor's copy
    rig.output.state = lambda: 1 / 0                     # a device's error never reaches the frame
    rig.service.frame(0.03, rig.scene)
    assert seen[-1] == {}
