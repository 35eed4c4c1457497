"""Configure > Body pointer: Left/Right change the technique, the arm and the dwell time within its range; Enter
saves them into the profile (logged in its history, with the session's event), Esc leaves the profile alone."""
from profiles.profile import INTERACTION_DWELL_RANGE_S, Profile
from scenes.configure import ConfigureScene
from tests.scenes.screen_layout import assert_readable, scene_services

ASPECT = 16 / 9


def press(services, scene, *actions):
    for action in actions:
        services.controls.inject(action)
        services.controls.begin_frame()
        scene.update(1 / 30)


def open_panel(profile=None):
    saved = []
    services = scene_services(ASPECT, profile=profile or Profile.new("P-0042", "Alexandra"))
    services.save_profile = lambda: saved.append(dict(services.profile.interaction))
    scene = ConfigureScene(services)
    scene.enter()
    while scene.menu.keys[scene.menu.index] != "interaction":
        press(services, scene, "down")
    press(services, scene, "select")
    assert scene.interaction is not None
    return services, scene, saved


def test_the_page_is_readable_and_says_what_the_technique_does():
    services, scene, _ = open_panel()
    try:
        boxes = assert_readable(services.aspect2d, ASPECT, "Body pointer")
        texts = " ".join(b.label for b in boxes if b.kind == "text")
        assert "Virtual hand" in texts and "Dwell time" in texts and "1.2 s" in texts
    finally:
        scene.exit()


def test_enter_saves_the_changes_and_logs_them():
    services, scene, saved = open_panel()
    try:
        press(services, scene, "right", "down", "left", "down", "right", "right", "select")   # Go-Go, left, 1.4 s
        new = services.profile.interaction
        assert new == {"technique": "gogo", "hand": "left", "dwell_s": 1.4}
        assert saved == [new]
        change = services.profile.history[-1]
        assert change["what"] == "interaction" and change["old"]["technique"] == "virtual_hand"
        assert change["new"] == new and "configuration screen" in change["why"]
        assert services.session.events[-1]["kind"] == "configuration"
        assert scene.interaction is None
    finally:
        scene.exit()


def test_esc_leaves_the_profile_alone_and_the_dwell_stays_in_range():
    services, scene, saved = open_panel()
    try:
        press(services, scene, "down", "down", *["left"] * 40)
        assert scene.interaction.values["dwell_s"] == INTERACTION_DWELL_RANGE_S[0]
        press(services, scene, "back")
        assert services.profile.interaction["dwell_s"] == 1.2 and saved == []
        assert scene.interaction is None
    finally:
        scene.exit()


def test_off_is_a_choice():
    services, scene, _ = open_panel()
    try:
        press(services, scene, "left", "select")
        assert services.profile.interaction["technique"] == "off"
    finally:
        scene.exit()
