"""People across cells: ids through hand-over and re-acquisition; the patient is never taken over by a bystander."""
from __future__ import annotations

import numpy as np

from mocap.markerless.fusion import Associator, FilteredFuser
from mocap.markerless.fusion.patient import PatientSelector
from mocap.markerless.joints import INDEX
from mocap.markerless.pose import PersonPose, PoseMessage

from .synthetic import run, walk_through


def at(cell_id: int, x: float, y: float) -> PersonPose:
    p = PersonPose.empty(cell_id)
    for name in ("pelvis", "neck"):
        p.positions_m[INDEX[name]] = (x, y, 1.0 if name == "pelvis" else 1.5)
        p.confidence[INDEX[name]] = 1.0
    return p


def test_hand_over_between_cells_keeps_the_global_id():
    a = Associator()
    ids = []
    for k in range(60):
        t, x = k / 30, -1.0 + k / 30
        messages = []
        if x < 0.3:
            messages.append(PoseMessage("left", t, k, [at(1, x, 0.0)]))
        if x > -0.2:                                   # the right cell picks the person up with its own id 7
            messages.append(PoseMessage("right", t, k, [at(7, x + 0.03, 0.01)]))
        groups = a.update(t, messages)
        assert len(groups) == 1
        ids.append(groups[0][0])
    assert set(ids) == {1}


def test_two_people_passing_each_other_keep_their_ids():
    a = Associator()
    for k in range(60):
        t = k / 30
        x1, x2 = -1.0 + k / 30, 1.0 - k / 30                    # they pass at 0.5 m apart at t = 1 s
        cell_a = PoseMessage("a", t, k, [at(1, x1, 0.25), at(2, x2, -0.25)])
        # cell b re-acquires both at t = 1 s with new ids (4 and 5, listed the other way round)
        cell_b = PoseMessage("b", t, k, [at(5 if k >= 30 else 3, x2, -0.25), at(4 if k >= 30 else 6, x1, 0.25)])
        groups = dict(a.update(t, [cell_a, cell_b]))
        assert sorted(groups) == [1, 2]
        assert all(v.positions_m[0, 1] > 0 for v in groups[1]) and all(v.positions_m[0, 1] < 0 for v in groups[2])


def test_a_person_lost_and_reacquired_by_the_same_cell_keeps_the_id_within_keep_s():
    a = Associator(keep_s=1.0)
    assert a.update(0.0, [PoseMessage("a", 0.0, 0, [at(1, 0.0, 0.0)])])[0][0] == 1
    assert a.update(0.5, [PoseMessage("a", 0.5, 1, [])]) == []
    assert a.update(0.8, [PoseMessage("a", 0.8, 2, [at(2, 0.1, 0.0)])])[0][0] == 1
    assert a.update(3.0, [PoseMessage("a", 3.0, 3, [at(3, 0.1, 0.0)])])[0][0] == 2     # forgotten: a new person


def test_the_patient_on_the_treadmill_is_never_replaced_by_a_therapist_walking_through():
    selector = PatientSelector(dwell_s=0.3)
    chosen = []
    for k in range(120):
        t = k / 30
        people = [at(1, 0.05 * np.sin(t), 0.0)]                  # the patient walking on the treadmill
        if 20 <= k < 100:                                         # the therapist crosses, right over the belt
            people.append(at(2, 2.0 - 4.0 * (k - 20) / 80, 0.1))
        if 50 <= k < 55:                                          # and the patient is lost for a few frames there
            people = people[1:]
        p = selector.select(t, people)
        chosen.append(None if p is None else p.person_id)
    assert set(chosen[10:]) == {1, None} and chosen.count(None) <= 15
    assert chosen[50:55] == [None] * 5                            # nobody takes the avatar meanwhile


def test_the_therapists_choice_wins_and_automatic_returns():
    selector = PatientSelector(dwell_s=0.0)
    both = [at(1, 0.0, 0.0), at(2, 3.0, 1.0)]
    assert selector.select(0.0, both).person_id == 1
    selector.choose(2)
    assert selector.select(0.1, both).person_id == 2
    selector.choose(None)
    assert selector.select(0.2, both).person_id == 2           # sticky: the last patient stays while seen
    assert selector.select(5.0, [at(1, 0.0, 0.0)]).person_id == 1


def test_walk_through_with_a_bystander_the_patient_keeps_the_avatar():
    sensors, people, duration = walk_through(seed=4, bystander=True)
    fuser = FilteredFuser()
    selector = PatientSelector(anyone=True, dwell_s=0.2)
    wrong = 0
    chosen = set()
    for t, truth, messages in run(sensors, people, duration):
        patient = selector.select(t, fuser.update(t, messages))
        if patient is None:
            continue
        chosen.add(patient.person_id)
        pelvis = patient.positions_m[INDEX["pelvis"]]
        wrong += int(np.linalg.norm(pelvis - truth[1][INDEX["pelvis"]]) > 0.5)
    assert len(chosen) == 1 and wrong == 0
