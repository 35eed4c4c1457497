"""The profile's optional interaction block: an old profile reads with the body pointer off, a new one starts with
the virtual hand, the block survives the file, and a bad value is refused naming its field."""
import pytest
import yaml

from profiles.errors import ProfileError
from profiles.profile import INTERACTION_DEFAULTS, Profile, interaction_settings
from profiles.store import ProfileStore


def test_a_profile_written_before_the_block_reads_with_the_pointer_off(tmp_path):
    store = ProfileStore(tmp_path)
    store.save(Profile.new("P-7", alias="Sailor"))
    data = yaml.safe_load(store.path("P-7").read_text())
    del data["interaction"]
    store.path("P-7").write_text(yaml.safe_dump(data))
    old = store.load("P-7")
    assert old.interaction == INTERACTION_DEFAULTS and old.interaction["technique"] == "off"


def test_a_new_profile_points_with_a_virtual_hand_and_either_arm():
    assert Profile.new("P-1").interaction == {"technique": "virtual_hand", "hand": "either", "dwell_s": 1.2}


def test_the_block_survives_the_file(tmp_path):
    store = ProfileStore(tmp_path)
    profile = store.load_or_create("P-8")
    profile.interaction = {"technique": "aperture", "hand": "left", "dwell_s": 2.5}
    store.save(profile)
    assert store.load("P-8").interaction == {"technique": "aperture", "hand": "left", "dwell_s": 2.5}


def test_a_partial_block_keeps_the_defaults_for_the_rest():
    assert interaction_settings({"technique": "gogo"}) == {"technique": "gogo", "hand": "either", "dwell_s": 1.2}


@pytest.mark.parametrize("block, field", [
    ({"technique": "laser"}, "interaction.technique"),
    ({"hand": "both"}, "interaction.hand"),
    ({"dwell_s": 0.1}, "interaction.dwell_s"),
    ({"dwell_s": 9}, "interaction.dwell_s"),
    ({"dwell_s": "long"}, "interaction.dwell_s"),
    ({"dwell_s": float("nan")}, "interaction.dwell_s"),
    ({"dwell_s": True}, "interaction.dwell_s"),
    ({"dwel_s": 1.0}, "unknown fields ['dwel_s']"),
    ("virtual_hand", "interaction: must be a mapping"),
])
def test_bad_values_are_refused_naming_the_field(block, field):
    data = Profile.new("P-9").to_dict()
    data["interaction"] = block
    with pytest.raises(ProfileError) as caught:
        Profile.from_dict(data, "profile.yaml")
    assert field in str(caught.value) and "profile.yaml" in str(caught.value)
