"""The profile's haptics block: defaults for an old profile, a round trip through the file, bad values refused."""
import pytest
import yaml

from profiles.errors import ProfileError
from profiles.profile import HAPTICS_DEFAULTS, Profile
from profiles.store import ProfileStore


def test_a_profile_written_before_the_block_reads_with_the_defaults(tmp_path):
    store = ProfileStore(tmp_path)
    profile = store.load_or_create("P-7", alias="Sailor")
    store.save(profile)
    data = yaml.safe_load(store.path("P-7").read_text())
    del data["haptics"]
    store.path("P-7").write_text(yaml.safe_dump(data))
    old = store.load("P-7")
    assert old.haptics == HAPTICS_DEFAULTS
    assert old.haptics_on("face_of_cronos")


def test_the_block_survives_the_file_and_switches_per_game(tmp_path):
    store = ProfileStore(tmp_path)
    profile = store.load_or_create("P-8")
    profile.haptics["games"]["temple_of_magupta"] = False
    profile.haptics["strength"]["guidance"] = 0.35
    profile.haptics["calibration_factor"] = 1.25
    profile.haptics["calibration_trials"] = [[0.2, 0.25], [0.4, 0.5]]
    profile.haptics["layout"] = {"placements": [{"device": "sleeve", "tactor": 0, "segment": "forearm_r",
                                                 "position": [0.1, 0.0, 0.04], "axis": "+x"}]}
    store.save(profile)
    again = store.load("P-8")
    assert again.haptics == profile.haptics
    assert not again.haptics_on("temple_of_magupta") and again.haptics_on("lantern_lift")
    again.haptics["enabled"] = False
    assert not again.haptics_on("lantern_lift")


@pytest.mark.parametrize("block, field", [
    ({"strength": {"guidance": 1.5}}, "haptics.strength.guidance"),
    ({"strength": {"massage": 0.5}}, "unknown mode 'massage'"),
    ({"calibration_factor": 0}, "haptics.calibration_factor"),
    ({"enabled": "yes"}, "haptics.enabled"),
    ({"games": {"lantern_lift": "off"}}, "haptics.games"),
    ({"guidance": {"forearm_r": ["wiggle"]}}, "haptics.guidance"),
    ({"arm_length_m": 3.0}, "haptics.arm_length_m"),
    ({"calibration_trials": [[0.2]]}, "haptics.calibration_trials"),
])
def test_bad_values_are_refused_naming_the_field(block, field):
    data = Profile.new("P-9").to_dict()
    data["haptics"] = block
    with pytest.raises(ProfileError) as caught:
        Profile.from_dict(data, "profile.yaml")
    assert field in str(caught.value) and "profile.yaml" in str(caught.value)


@pytest.mark.parametrize("block, field", [
    ({"calibration_factor": float("nan")}, "haptics.calibration_factor"),
    ({"calibration_factor": float("inf")}, "haptics.calibration_factor"),
    ({"calibration_trials": [[True, 0.3]]}, "haptics.calibration_trials"),
    ({"calibration_trials": [[0.2, float("nan")]]}, "haptics.calibration_trials"),
])
def test_a_number_that_is_not_finite_or_a_bool_is_refused_naming_the_field(block, field):
    data = Profile.new("P-9").to_dict()
    data["haptics"] = block
    with pytest.raises(ProfileError) as caught:
        Profile.from_dict(data, "profile.yaml")
    assert field in str(caught.value) and "profile.yaml" in str(caught.value)


def test_a_malformed_stored_layout_from_the_file_falls_back_to_the_default_with_a_notice(tmp_path):
    """A layout whose axis is a list in the YAML (unhashable): the service keeps the profile, uses the default map."""
    from game.haptics_service import HapticsService

    store = ProfileStore(tmp_path)
    profile = store.load_or_create("P-10")
    store.save(profile)
    data = yaml.safe_load(store.path("P-10").read_text())
    data["haptics"]["layout"] = {"placements": [{"device": "sleeve", "tactor": 0, "segment": "forearm_r",
                                                 "position": [0.1, 0.0, 0.04], "axis": ["+x"]}]}
    store.path("P-10").write_text(yaml.safe_dump(data))
    loaded = store.load("P-10")
    notices: list[str] = []
    service = HapticsService(None, loaded, notify=notices.append)
    assert service.layout.placements is not None
    assert notices and "haptics layout placements[0]" in notices[0] and "P-10" in notices[0]
