"""A segment between the thorax and an upper arm is a shoulder girdle: set aside, the arm joined to the thorax."""
from collections import Counter

import numpy as np
import pytest

from mocap.calibrate.naming import TEMPLATES
from mocap.calibrate.shoulder_girdle import cheapest_girdled_body, girdles_in
from mocap.calibrate.template_tree import canonical
from mocap.calibrate.topology import BODY_SHAPES, GIRDLE_POOLED, TopologyInfo, set_girdles_aside, spanning_tree

# A full body (thorax 0, head 1, lower torso 2, left arm 3-5, right arm 6-8, legs 9-14) and a girdle 15 on the
# left, between the thorax and the upper arm: the joint costs PronetoRun01 measured (mm²), where both shoulders
# moved on the thorax, the left acromion marker formed a segment and the head barely moved against the arms.
BODY = [(0, 1), (0, 2), (0, 3), (3, 4), (4, 5), (0, 6), (6, 7), (7, 8), (2, 9), (9, 10), (10, 11), (2, 12),
        (12, 13), (13, 14)]
GIRDLE = 15


def _costs() -> np.ndarray:
    costs = np.full((16, 16), np.inf)

    def put(a: int, b: int, mm2: float) -> None:
        costs[a, b] = costs[b, a] = mm2
    for a, b in BODY:
        put(a, b, 6.0)
    put(0, 1, 54.2)            # the neck moved too
    put(0, 3, 75.3)            # the shoulders, not fixed points of the thorax
    put(0, 6, 73.9)
    put(1, 3, 39.5)            # the head and the upper arms
    put(1, 6, 30.1)
    put(0, GIRDLE, 8.1)
    put(GIRDLE, 3, 3.6)        # the acromion marker and the arm: the shoulder
    put(1, GIRDLE, 16.9)
    put(0, 9, 42.4)            # the thorax and a thigh
    return costs


def _segments(tracks_of_thorax: int = 4) -> list[list[list[int]]]:
    """Four one-fragment tracks a segment (``tracks_of_thorax`` for the thorax), one for the girdle."""
    counts = [tracks_of_thorax] + [4] * 14 + [1]
    first = np.cumsum([0, *counts])
    return [[[int(f)] for f in range(first[u], first[u] + n)] for u, n in enumerate(counts)]


def test_the_spanning_tree_hangs_the_arm_on_the_head_and_no_template_has_its_shape():
    tree = spanning_tree(_costs())
    assert {1, 6} in [set(e) for e in tree] and {0, 6} not in [set(e) for e in tree]
    assert canonical(tree, 16) not in BODY_SHAPES


def test_a_segment_between_the_thorax_and_an_upper_arm_is_set_aside_and_the_arm_joined_to_the_thorax():
    costs, segments, pool, info = _costs(), _segments(), {}, TopologyInfo(16, 0, 0)
    kept, kept_costs, edges = set_girdles_aside(segments, costs, spanning_tree(costs), pool, info)
    assert kept == segments[:GIRDLE] and kept_costs.shape == (15, 15)
    assert sorted(map(sorted, edges)) == sorted(map(sorted, BODY))      # the arm on the thorax, the head too
    assert pool == {f: GIRDLE_POOLED for track in segments[GIRDLE] for f in track}
    assert info.exchanged == 2 and "shoulder girdles" in info.warnings[0]


def test_a_thorax_of_one_marker_holds_no_joints_so_no_girdled_body_is_read():
    costs = _costs()
    tracks = [len(seg) for seg in _segments()]
    assert cheapest_girdled_body(costs, spanning_tree(costs), tracks) is not None
    tracks[0] = 1
    assert cheapest_girdled_body(costs, spanning_tree(costs), tracks) is None
    segments, pool = _segments(tracks_of_thorax=1), {}
    kept, _, edges = set_girdles_aside(segments, costs, spanning_tree(costs), pool, TopologyInfo(16, 0, 0))
    assert kept is segments and not pool and edges == spanning_tree(costs)


def test_a_girdle_is_the_segment_next_to_the_thorax_not_the_arm_below_it():
    # hub 0 (head 1, lower torso 2 with legs), a left row of four (15, 3, 4, 5) and a right row of three
    edges = [e for e in BODY if e != (0, 3)] + [(0, GIRDLE), (GIRDLE, 3)]
    assert girdles_in(edges, 16) == [GIRDLE]
    edges = [e for e in BODY if e != (3, 4)] + [(3, GIRDLE), (GIRDLE, 4)]      # the extra one below the arm
    assert girdles_in(edges, 16) == [3]
    assert girdles_in(BODY, 15) == []                                   # a plain body has none


def test_a_body_away_from_any_girdled_shape_is_left_as_it_was():
    costs = _costs()
    costs[GIRDLE, :] = costs[:, GIRDLE] = np.inf
    costs[GIRDLE, 9] = costs[9, GIRDLE] = 2.0     # the extra segment hangs off a thigh: no girdle
    segments, pool = _segments(), {}
    tree = spanning_tree(costs)
    kept, _, edges = set_girdles_aside(segments, costs, tree, pool, TopologyInfo(16, 0, 0))
    assert kept is segments and edges == tree and not pool


def prone_to_run_topology(shared_data):
    """auto-marker-label's PronetoRun01 (lying prone, then running) through the topology: the trial, the body,
    the topology's record, and the labelled part of each segment (the majority of its marker-frames)."""
    from bench.real_labels import is_model_output, part_of
    from mocap.calibrate.clustering import segments_of
    from mocap.calibrate.linking import link_frames
    from mocap.calibrate.marker_merging import merge_marker_sets
    from mocap.calibrate.noise import measure_noise
    from mocap.calibrate.pipeline import CalibrationOptions
    from mocap.calibrate.topology import find_topology
    from mocap.io import PointData, read_points

    data = read_points(shared_data / "mocap" / "automarkerlabel_PronetoRun01.c3d")
    keep = [k for k, label in enumerate(data.labels) if not is_model_output(label)]
    labels = [data.labels[k] for k in keep]
    data = PointData(data.path, data.rate_hz, labels, data.points_mm[:, keep], data.units)
    options = CalibrationOptions(up=(0.0, 0.0, 1.0), rigid_mm=8.0)
    fragments, linking = link_frames(data, options)
    trial, _ = measure_noise(fragments, data, options, linking.from_labels)
    markers, _ = merge_marker_sets(trial)
    segments, _ = segments_of(trial, markers, data.labels)
    body, info = find_topology(trial, segments, markers, data.labels)

    def part(segment: list[list[int]]) -> str:
        seen: Counter = Counter()
        for f in (f for track in segment for f in track):
            channel = fragments.source_channel[:, f]
            seen.update(part_of(labels[c]) for c in channel[channel >= 0])
        return seen.most_common(1)[0][0]
    return trial, options, body, info, [part(seg) for seg in body.segments]


LABELS_TREE = {frozenset((bone, parent)) for bone, (parent, _) in TEMPLATES["full_body"].items() if parent}


@pytest.mark.slow
def test_the_real_prone_to_run_trial_gets_the_labels_tree(shared_data):
    # auto-marker-label's PronetoRun01 (lying prone, then running): its 15 labelled parts and the left acromion
    # marker alone. The topology must join what the labels join.
    _, _, body, info, parts = prone_to_run_topology(shared_data)
    assert sorted(parts) == sorted(TEMPLATES["full_body"])
    assert {frozenset((parts[a], parts[b])) for a, b in body.edges} == LABELS_TREE
    assert info.exchanged == 2
