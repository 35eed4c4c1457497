"""The pose message survives the wire and refuses what it cannot use, naming the field."""
import json

import msgpack
import numpy as np
import pytest

from mocap.markerless.joints import INDEX, JOINTS
from mocap.markerless.pose import PersonPose, PoseMessage, PoseMessageError


def _person(person_id=1, seed=0):
    rng = np.random.default_rng(seed)
    positions = rng.normal(size=(len(JOINTS), 3))
    confidence = rng.uniform(0.1, 1.0, len(JOINTS))
    positions[INDEX["heel_l"]] = np.nan
    confidence[INDEX["heel_l"]] = 0.0
    return PersonPose(person_id, positions, confidence)


def test_round_trip_through_msgpack_and_json_keeps_nan_and_sources():
    child = PoseMessage("cell_a", 1.0, 30, [_person(4)])
    message = PoseMessage("node", 1.01, 31, [_person(1, 1), _person(2, 2)], sources=[child])
    for encode, decode in ((msgpack.packb, msgpack.unpackb), (json.dumps, json.loads)):
        back = PoseMessage.from_wire(decode(encode(message.to_wire())))
        assert back.cell == "node" and back.frame == 31 and len(back.people) == 2
        assert np.allclose(back.people[0].positions_m, message.people[0].positions_m, equal_nan=True, atol=1e-5)
        assert back.people[0].joint("heel_l") is None
        assert back.sources[0].cell == "cell_a" and back.sources[0].people[0].person_id == 4


def test_an_empty_message_means_nobody():
    back = PoseMessage.from_wire(PoseMessage("cell", 2.0, 0, []).to_wire())
    assert back.people == []


def test_orientations_travel():
    person = _person()
    person.orientations_xyzw = np.tile([0.0, 0.0, 0.0, 1.0], (len(JOINTS), 1))
    back = PoseMessage.from_wire(PoseMessage("c", 0.0, 0, [person]).to_wire())
    assert back.people[0].orientations_xyzw is not None
    assert np.allclose(back.people[0].orientations_xyzw[:, 3], 1.0)


def test_another_joint_list_is_mapped_by_name():
    wire = {"cell": "old", "time_s": 0.0, "frame": 1, "joints": ["head", "elbow"],
            "people": [{"id": 7, "positions_m": [0, 0, 1.7, 1, 1, 1], "confidence": [0.9, 1.0]}]}
    person = PoseMessage.from_wire(wire).people[0]
    assert person.joint("head")[1] == pytest.approx(0.9)
    assert person.seen().sum() == 1


@pytest.mark.parametrize("wire, field", [
    ([], "mapping"),
    ({"time_s": 0.0}, "'cell'"),
    ({"cell": "c", "time_s": float("nan")}, "'time_s'"),
    ({"cell": "c", "time_s": 0.0, "frame": 1.5}, "'frame'"),
    ({"cell": "c", "time_s": 0.0, "people": [{"id": 1, "positions_m": [1, 2], "confidence": []}]},
     r"people\[0\].positions_m"),
    ({"cell": "c", "time_s": 0.0, "people": [{"id": 1, "positions_m": ["x"] * 81, "confidence": [1] * 27}]},
     "not a number"),
])
def test_malformed_messages_name_the_field(wire, field):
    with pytest.raises(PoseMessageError, match=field):
        PoseMessage.from_wire(wire)
