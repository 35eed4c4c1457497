"""Joint placement: the tree measured again with the first joints replaces the topology's only on new evidence."""
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from mocap.calibrate.joint_placement import costs_with_joints, evidence_against, joints_of_tree, place_joints
from mocap.calibrate.noise import Trial
from mocap.calibrate.outcome import CalibrationOptions
from mocap.calibrate.topology import Topology

CHAIN = [(0, 1), (1, 2), (2, 3)]          # thorax, upper arm, forearm, hand: one arm's row of four


def _chain_trial(frames: int = 600, seed: int = 3) -> tuple[Trial, list]:
    """Four rigid segments of three markers in a row, each turning on its own about a ball joint with the last."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 10.0, frames)
    origin = np.stack([200 * np.sin(0.3 * t), 100 * np.cos(0.2 * t), 1000 + 0 * t], axis=1)
    points = []
    for _ in range(4):
        frequencies, phases = rng.uniform(0.3, 1.2, 3), rng.uniform(0, 2 * np.pi, 3)
        turn = Rotation.from_rotvec(0.7 * np.sin(frequencies * t[:, None] + phases))
        markers = rng.uniform(-60, 60, (3, 3)) + [0.0, 0.0, -150.0]
        points += [origin + turn.apply(np.tile(m, (frames, 1))) for m in markers]
        origin = origin + turn.apply(np.tile([0.0, 0.0, -300.0], (frames, 1)))    # the next joint
    frag = np.stack(points, axis=1) + rng.normal(0.0, 0.3, (frames, 12, 3))
    segments = [[[3 * k], [3 * k + 1], [3 * k + 2]] for k in range(4)]
    return Trial(frag, 60.0, list(range(12)), {}, 0.3, 1.5, frames, 0, False), segments


@pytest.fixture(scope="module")
def chain():
    return _chain_trial()


def _first_costs(trial: Trial, segments: list) -> np.ndarray:
    """Formula 3.4's costs as the topology measures them: every pair, no joint known yet."""
    costs = np.full((4, 4), np.inf)
    pairs = [(a, b) for a in range(4) for b in range(a + 1, 4)]
    placed = joints_of_tree(trial.frag_mm, segments, pairs, 0)
    for (a, b), estimate in placed.items():
        costs[a, b] = costs[b, a] = estimate.cost
    return costs


def _edges(placed) -> set:
    return {frozenset(e) for e in placed.edges}


def test_a_tree_the_topology_chose_against_its_costs_is_kept_when_measuring_again_says_nothing_new(chain):
    # The topology kept the true row of four though its first costs put the thorax next to the hand (as the
    # girdle reading keeps the arms on the thorax of PronetoRun01, whose costs hang them on the head). The two
    # are three joints apart, so measuring again leaves that cost as it was: no new evidence against the tree.
    trial, segments = chain
    costs = _first_costs(trial, segments)
    costs[0, 3] = costs[3, 0] = 0.01
    costs[1, 2] = costs[2, 1] = 50.0
    placed, info = place_joints(trial, Topology(segments, costs, CHAIN), CalibrationOptions())
    assert _edges(placed) == {frozenset(e) for e in CHAIN} and not info.rebuilt


def test_a_tree_whose_joints_measured_again_cost_far_more_is_rebuilt(chain):
    # The topology's tree hangs the hand on the upper arm (cheap at first), the forearm on the hand; measured
    # again, with the shoulder and the wrist as further points, the false joint costs hundreds of mm² and the
    # elbow, dear at first, a few: evidence the first costs did not have.
    trial, segments = chain
    costs = _first_costs(trial, segments)
    costs[1, 3] = costs[3, 1] = 0.01
    costs[1, 2] = costs[2, 1] = 50.0
    wrong = [(0, 1), (1, 3), (3, 2)]
    again = costs_with_joints(trial.frag_mm, segments, wrong, joints_of_tree(trial.frag_mm, segments, wrong, 0),
                              costs)
    assert again[1, 3] > 100.0 > 10.0 > again[1, 2]
    placed, info = place_joints(trial, Topology(segments, costs, wrong), CalibrationOptions())
    assert _edges(placed) == {frozenset(e) for e in CHAIN} and info.rebuilt


# The joints where the topology's tree and the rebuilt one differ, their costs at first and measured again (mm²),
# judged by the labels: PronetoRun01 (the girdle set aside, the topology's tree right, 14 of 14) and the two
# `sparse_120hz` tuning seeds whose two-marker segments gave the topology a body-shaped tree with the wrong hub.
PRONETORUN01 = {"tree": [(54.2, 47.7), (73.9, 68.8), (75.3, 83.1)],        # thorax-head, thorax-arms
                "rebuilt": [(30.1, 35.7), (39.5, 50.9), (55.7, 46.7)]}      # head-arms, head-lower torso
SPARSE_3101 = {"tree": [(7.8, 33.3), (18.6, 30.0)], "rebuilt": [(2.3, 11.3), (30.5, 9.6)]}
SPARSE_3102 = {"tree": [(5.7, 238.3), (5.9, 36.5), (12.5, 128.4)], "rebuilt": [(11.5, 11.5), (2.7, 8.5), (21.0, 21.0)]}


def _as_costs(case: dict) -> tuple[np.ndarray, np.ndarray, list, list]:
    """The differing joints as two trees over their own segments (a joint k of each tree per row)."""
    n = len(case["tree"])
    first, again = np.full((2 * n, 2 * n), np.inf), np.full((2 * n, 2 * n), np.inf)
    tree, rebuilt = [(k, n + k) for k in range(n)], [(n + k, k) for k in range(n)]
    for k in range(n):
        first[k, n + k], again[k, n + k] = case["tree"][k]
        first[n + k, k], again[n + k, k] = case["rebuilt"][k]
    return first, again, tree, rebuilt


@pytest.mark.parametrize("case, rebuild", [(PRONETORUN01, False), (SPARSE_3101, True), (SPARSE_3102, True)])
def test_the_evidence_against_a_tree_is_what_measuring_again_added(case, rebuild):
    first, again, tree, rebuilt = _as_costs(case)
    assert (evidence_against(first, again, tree, rebuilt) > 0) == rebuild


@pytest.mark.slow
def test_the_real_prone_to_run_trial_keeps_the_labels_tree_the_topology_found(shared_data):
    # With its girdle set aside PronetoRun01's topology joins what the labels join; its costs measured again still
    # prefer the head as the hub, as the first costs did, and say nothing new against the thorax's joints.
    from tests.mocap.calibrate.test_topology_girdle import LABELS_TREE, prone_to_run_topology
    trial, options, body, _, parts = prone_to_run_topology(shared_data)
    placed, info = place_joints(trial, body, options)
    assert {frozenset((parts[a], parts[b])) for a, b in placed.edges} == LABELS_TREE and not info.rebuilt
