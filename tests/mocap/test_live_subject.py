"""The live simulated subject (what the simulated optical tracker sees) follows the simulated patient's arms,
the pointing azimuth included, so the body pointer works through the tracker on the default rig."""
import numpy as np
import pytest

from mocap.simulate.live import BodyState, LiveSubject


@pytest.fixture(scope="module")
def subject():
    return LiveSubject.from_seed(1)


def wrist_from_shoulder_mm(subject, side, elevation_deg, azimuth_deg):
    names = [segment.name for segment in subject.body.segments]
    state = BodyState(0.0, {side: elevation_deg}, {}, {side: azimuth_deg})
    joints = subject.joint_mm(state)
    s = side[0]
    return joints[names.index(f"hand_{s}")] - joints[names.index(f"upper_arm_{s}")]


@pytest.mark.parametrize("side", ["left", "right"])
def test_the_azimuth_swings_a_raised_arm_about_the_vertical(subject, side):
    ahead = wrist_from_shoulder_mm(subject, side, 90.0, 0.0)
    right = wrist_from_shoulder_mm(subject, side, 90.0, 45.0)
    left = wrist_from_shoulder_mm(subject, side, 90.0, -45.0)
    # Lab axes: x forward, y left, z up. Straight ahead, then 45 degrees to the patient's right (-y) and left (+y).
    assert ahead[0] > 0.9 * np.linalg.norm(ahead) and abs(ahead[1]) < 1.0
    assert right[1] < 0 < left[1]
    for swung in (right, left):
        assert np.degrees(np.arctan2(abs(swung[1]), swung[0])) == pytest.approx(45.0, abs=0.5)
        assert np.linalg.norm(swung) == pytest.approx(np.linalg.norm(ahead), rel=1e-6)
        assert abs(swung[2] - ahead[2]) < 1.0          # the swing keeps the height


def test_an_old_body_state_without_an_azimuth_points_ahead(subject):
    state = BodyState.from_value({"speed_kmh": 0.0, "elevation_deg": {"right": 90.0}})
    assert state.azimuth_deg == {}
    names = [segment.name for segment in subject.body.segments]
    joints = subject.joint_mm(state)
    arm = joints[names.index("hand_r")] - joints[names.index("upper_arm_r")]
    assert abs(arm[1]) < 1.0 and arm[0] > 0
