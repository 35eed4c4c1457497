"""Stage 6 of calibration: the topology, which segment is joined to which (reference 4.2.3).

    body, info = find_topology(trial, segments, markers, data.labels)
    body.edges                   # [(a, b), ...]: a joint between segments a and b

Joint costs (formula 3.4) between every two segments near each other, their minimum spanning tree, and the
cheapest tree with the shape of a body where the spanning tree has none. Segments split by an occlusion are
merged first (`segment_merging`); parts never seen moving with the body go to the pool, and a body that falls
into two large parts is refused. A brief track that cannot be told to be on its segment rather than on a
neighbour is taken off it.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.sparse.csgraph import connected_components, minimum_spanning_tree

from mocap.calibrate import marker_links
from mocap.calibrate import marker_sets as ms
from mocap.calibrate.joint_tree import Edge, Segment, neighbours
from mocap.calibrate.naming import MATCHABLE
from mocap.calibrate.noise import Trial
from mocap.calibrate.refusal import Refused, no_motion
from mocap.calibrate.segment_merging import JointCache, merge_to_template, topology_with_sibling_merge
from mocap.calibrate.shoulder_girdle import cheapest_girdled_body, girdles_in, without_girdles
from mocap.calibrate.template_tree import cheapest_tree_shaped_like, template_shapes

BODY_SHAPES = template_shapes(MATCHABLE)   # the tree shapes a body can have: full body, upper body, one arm
# A wrong link spoils no more than this of a track before the linker or the fragments' screening cuts it: as
# long as the shortest fragment the calibration uses (`marker_sets.MIN_FRAGMENT_S`).
WRONG_LINK_S = ms.MIN_FRAGMENT_S


@dataclass
class Topology:
    segments: list[Segment]
    costs: np.ndarray          # joint cost between every two segments (inf: no joint can be between them)
    edges: list[Edge]


@dataclass
class TopologyInfo:
    segments: int
    exchanged: int             # joints of the spanning tree exchanged for the cheapest that form a body
    unconfirmed: int           # fragments taken off a segment they could not be told to be on
    warnings: list[str] = field(default_factory=list)


def find_topology(trial: Trial, segments: list[Segment], markers: ms.MarkerGroups,
                  labels: list[str]) -> tuple[Topology, TopologyInfo]:
    """The segments (merged where split) and the joints between them; refused when no one part is the body, or
    (``labels``: the file's, for the message) when fewer than two segments remain."""
    frag, pool = trial.frag_mm, markers.pool
    joint_cache: JointCache = {}       # joint costs and distances by segment contents, shared by every merge below
    segments, costs = topology_with_sibling_merge(frag, segments, joint_cache)
    segments, costs = one_body(frag, segments, costs, pool)
    segments, costs = merge_to_template(frag, segments, costs, trial.rigid_mm, joint_cache,
                                        brief_frames=int(round(WRONG_LINK_S * trial.rate_hz)),
                                        second_frames=int(trial.rate_hz))
    # Merging recomputes the joint costs: check again that one body remains, never dropping a part silently.
    segments, costs = one_body(frag, segments, costs, pool)
    if len(segments) < 2:
        raise no_motion(labels)
    segments = [marker_links.join_two_marker_tracks(frag, seg) for seg in segments]
    edges = spanning_tree(costs)
    info = TopologyInfo(len(segments), 0, 0)
    shaped = cheapest_tree_shaped_like(costs, edges, BODY_SHAPES)
    if shaped is not None and set(map(frozenset, shaped)) != set(map(frozenset, edges)):
        swapped = len(set(map(frozenset, shaped)) - set(map(frozenset, edges)))
        info.exchanged = swapped
        info.warnings.append(f"the cheapest joints did not form a body; {swapped} joint(s) were exchanged for the "
                             "next cheapest that do")
        edges = shaped
    elif shaped is None:
        segments, costs, edges = set_girdles_aside(segments, costs, edges, pool, info)
        info.segments = len(segments)

    segments, unconfirmed = drop_unconfirmed(frag, segments, edges, int(trial.rate_hz), trial.long_frames,
                                             trial.rigid_mm)
    for f in unconfirmed:
        pool[f] = "seen only while a neighbouring part was hidden, so it could be on either"
    info.unconfirmed = len(unconfirmed)
    return Topology(segments, costs, edges), info


GIRDLE_POOLED = "on a shoulder girdle (it moves on the thorax on its own; the template has no bone for it)"


def set_girdles_aside(segments: list[Segment], costs: np.ndarray, edges: list[Edge], pool: dict[int, str],
                      info: TopologyInfo) -> tuple[list[Segment], np.ndarray, list[Edge]]:
    """A tree no template's shape is near, read as a body whose arms hang on shoulder girdles
    (`shoulder_girdle`): the girdles' markers go to the pool and each arm hangs on the thorax, so the tree has a
    template's shape. Unchanged when no such body is within reach of the spanning tree."""
    girdled = cheapest_girdled_body(costs, edges, [len(seg) for seg in segments])
    girdles = girdles_in(girdled, len(segments)) if girdled is not None else []
    if girdled is None or not girdles:
        return segments, costs, edges
    joined, kept = without_girdles(girdled, len(segments), girdles)
    if not all(np.isfinite(costs[kept[a], kept[b]]) for a, b in joined):
        return segments, costs, edges          # an arm too far from the thorax to be joined to it
    for g in girdles:
        for f in (f for track in segments[g] for f in track):
            pool[f] = GIRDLE_POOLED
    swapped = len(set(map(frozenset, girdled)) - set(map(frozenset, edges)))
    info.exchanged = swapped
    info.warnings.append(f"{len(girdles)} segment(s) between the thorax and an upper arm were read as shoulder "
                         f"girdles and set aside, and each arm joined to the thorax; {swapped} joint(s) were "
                         "exchanged for the next cheapest to form that body")
    return [segments[u] for u in kept], costs[np.ix_(kept, kept)], joined


def spanning_tree(costs: np.ndarray) -> list[Edge]:
    """The joints of the minimum spanning tree of the joint costs (inf: no joint).

    >>> spanning_tree(np.array([[np.inf, 1.0, 5.0], [1.0, np.inf, 2.0], [5.0, 2.0, np.inf]]))
    [(0, 1), (1, 2)]
    """
    tree = minimum_spanning_tree(np.where(np.isfinite(costs), costs + 1e-6, 0.0))
    return [(int(a), int(b)) for a, b in np.transpose(tree.nonzero())]


def one_body(frag: np.ndarray, segments: list[Segment], costs: np.ndarray,
             pool: dict[int, str]) -> tuple[list[Segment], np.ndarray]:
    """The body's connected part; strays go to the pool. Refused when no one part is the body."""
    kept, kept_costs, stray = largest_connected(frag, segments, costs)
    for members in stray:
        for f in members:
            pool[f] = "never seen moving with the body"
    if kept is None or kept_costs is None:
        raise Refused(f"the markers fall into {len(stray)} groups never seen moving together; make sure the whole "
                      "suit is in view and repeat the gym motion")
    return kept, kept_costs


def largest_connected(frag: np.ndarray, segments: list[Segment], costs: np.ndarray
                      ) -> tuple[list[Segment] | None, np.ndarray | None, list[list[int]]]:
    """Keep the body: the connected part of the joint-cost graph holding most marker-frames. Parts with under a
    fifth of the data (a piece of a segment seen briefly, a cluster of reflections) go to the pool; a larger
    second part means the body itself fell apart, and (None, None, parts) is returned."""
    graph = np.where(np.isfinite(costs), costs + 1e-6, 0.0)
    count, labels = connected_components(graph, directed=False)
    if count == 1:
        return segments, costs, []
    weight = np.array([np.isfinite(ms.combine(frag, seg)[:, :, 0]).sum() for seg in segments])
    totals = np.array([weight[labels == c].sum() for c in range(count)])
    body = int(np.argmax(totals))
    if np.sort(totals)[-2] > 0.2 * totals.sum():
        return None, None, [[] for _ in range(count)]
    keep = np.flatnonzero(labels == body)
    stray = [[f for g in segments[k] for f in g] for k in np.flatnonzero(labels != body)]
    return [segments[k] for k in keep], costs[np.ix_(keep, keep)], stray


def drop_unconfirmed(frag: np.ndarray, segments: list[Segment], edges: list[Edge],
                     min_overlap: int, long_frames: int | None = None,
                     rigid_mm: float | None = None) -> tuple[list[Segment], list[int]]:
    """Marker tracks of a segment never seen with a neighbouring segment, taken off it.

    A track joins the segment it is rigid with (`marker_sets.cluster_with_evidence`), but rigidity can only be
    measured against what was seen at the time: a hand marker seen in the T-pose while the rest of the hand was
    hidden, or a single hand marker seen alone for seconds, is rigid with the forearm and cannot be told from a
    forearm marker. On the wrong segment it pulls the joint next to it off by centimetres. So a track stays only
    if it shares ``min_overlap`` frames with each neighbour in the tree and, when ``long_frames`` and ``rigid_mm``
    are given, if a track seen for less than ``long_frames`` is not as rigid with a neighbour as with its own
    segment (`_rigid_with_a_neighbour`), and, whatever its length, if it is not more rigid with a neighbour than
    with its own segment; then, among the tracks left, one whose segment the motion it saw cannot decide (not
    clearly more rigid with its own segment's every marker than with a neighbour's, or rigid with a neighbour as
    the clustering means rigid: `_spread_to_neighbours`) is taken off too, those rigid with a neighbour the most
    rigid first. All this only while a segment keeps two tracks (otherwise all stay). Returns the segments and the
    fragments taken off."""
    dropped: list[int] = []
    tracks = [ms.combine(frag, seg) for seg in segments]
    seen = [np.isfinite(t[:, :, 0]) for t in tracks]
    kept: list[Segment] = []
    for u, seg in enumerate(segments):
        neighbours_seen = [seen[w].any(axis=1) for w in neighbours(edges, u)]
        keep = [g for k, g in enumerate(seg)
                if all((seen[u][:, k] & other).sum() >= min_overlap for other in neighbours_seen)
                and not _rigid_with_a_neighbour(tracks, edges, u, k, long_frames, rigid_mm, min_overlap)]
        if len(keep) < 2:
            keep = seg
        dropped += [f for g in seg if g not in keep for f in g]
        kept.append(keep)
    if long_frames is None or rigid_mm is None:
        return kept, dropped
    # Then, among the tracks left (a track moved with the neighbour would make its segment's worst pair look
    # loose), those whose segment the motion they saw cannot decide.
    tracks = [ms.combine(frag, seg) for seg in kept]
    for u, seg in enumerate(kept):
        undecided = [k for k in range(len(seg)) if _closer_to_a_neighbour(tracks, edges, u, k, min_overlap,
                                                                          undecided=True)]
        room = len(seg) - len(undecided) - 2          # tracks that may still go, two staying
        if room < 0:
            continue
        # A track rigid with a neighbour as the clustering means rigid is undecided too: those go as well, the most
        # rigid with a neighbour first, as long as two tracks stay (a segment whose joint never moved keeps its
        # markers, and scoring says the joint barely moved).
        still = sorted((spread, k) for k in range(len(seg)) if k not in undecided
                       for spread in [_spread_to_neighbours(tracks, edges, u, k, min_overlap)] if spread < rigid_mm
                       ) if room else []
        off = set(undecided) | {k for _, k in still[:room]}
        keep = [g for k, g in enumerate(seg) if k not in off]
        dropped += [f for g in seg if g not in keep for f in g]
        kept[u] = keep
    return kept, dropped


def _rigid_with_a_neighbour(tracks: list[np.ndarray], edges: list[Edge], u: int, k: int,
                            long_frames: int | None, rigid_mm: float | None, min_overlap: int = 10) -> bool:
    """Is the brief track k of segment u (``tracks``: each segment's marker tracks) as rigid with a neighbouring
    segment as with its own? Then the joint between was still while it was seen, and it could be on either (a
    marker seen only in the T-pose is as rigid with the segment beside its own as with its own)."""
    if long_frames is None or rigid_mm is None:
        return False
    track = tracks[u][:, k]
    if np.isfinite(track[:, 0]).sum() >= long_frames:
        return _closer_to_a_neighbour(tracks, edges, u, k, min_overlap)
    for w in neighbours(edges, u):
        others = tracks[w]
        spreads = []
        for m in range(others.shape[1]):
            d = np.linalg.norm(others[:, m] - track, axis=1)
            d = d[np.isfinite(d)]
            if len(d) >= 10:
                spreads.append(float(np.std(d)))
        if len(spreads) >= 2 and np.median(spreads) <= rigid_mm:
            return True
    return False


def _closer_to_a_neighbour(tracks: list[np.ndarray], edges: list[Edge], u: int, k: int, min_overlap: int,
                           undecided: bool = False) -> bool:
    """Is track k of segment u more rigid with a neighbouring segment than with its own (or, ``undecided``, not
    clearly less), over the frames it shares with each? A track's length does not prove which segment it is on: in a
    routine done part by part a track lives for seconds while only other joints move, and a fragment of a thigh
    marker seen then is as rigid with the pelvis as with the thigh. What decides is the motion it saw: on its own
    segment the distances to the segment's other markers vary by the skin's slide only, while those to a neighbour's
    vary with the joint wherever that joint moved. So a track whose distances vary less to a neighbour's markers
    (the median SD over the pairs seen together for ``min_overlap`` frames) than to its own segment's (the median)
    is not on it. And a track is decided for its segment only if they vary more to the neighbour's than to *every*
    one of its own segment's markers (the worst own pair, ``undecided``): otherwise the joint between did not move
    enough, while the track was seen, to tell the two apart (a thigh fragment seen while the hip stayed still is as
    rigid with the pelvis as with the thigh, within the noise), and it is to be given to neither.

    >>> t = np.linspace(0, 6, 400)
    >>> hinge = np.stack([np.cos(t), np.sin(t), 0 * t], axis=1) * 100    # the neighbour's marker turns
    >>> fixed = np.array([[0.0, 0, 0], [50, 0, 0]])                      # two markers of segment 0
    >>> a = np.repeat(fixed[None], 400, axis=0)
    >>> b = np.stack([hinge, hinge * 1.5], axis=1)                        # segment 1, turning about the origin
    >>> wrong = a.copy(); wrong[:, 1] = hinge * 1.2                       # 0's second track moves with 1
    >>> _closer_to_a_neighbour([wrong, b], [(0, 1)], 0, 1, 10), _closer_to_a_neighbour([a, b], [(0, 1)], 0, 1, 10)
    (True, False)
    """
    track = tracks[u][:, k:k + 1]
    own = _sds(track, np.delete(tracks[u], k, axis=1), min_overlap)
    if not len(own):
        return False
    limit = float(own.max() if undecided else np.median(own))
    for w in neighbours(edges, u):
        to_neighbour = _sds(track, tracks[w], min_overlap)
        if len(to_neighbour) and (float(np.median(to_neighbour)) <= limit if undecided
                                  else float(np.median(to_neighbour)) < limit):
            return True
    return False


def _spread_to_neighbours(tracks: list[np.ndarray], edges: list[Edge], u: int, k: int, min_overlap: int
                          ) -> float:
    """How much track k of segment u moved against its neighbouring segments: the least, over the neighbours, of
    the median SD of its distances to their markers (pairs seen together for ``min_overlap`` frames); inf when it
    was seen with none. Under the clustering's ``rigid_mm`` it was rigid with that neighbour: the joint between
    barely moved while it was seen, and however much more rigid it is with its own segment the difference is the
    skin's and the noise's, not the joint's (`thesis36_lab_60hz` tuning seed 3116: an upper-arm marker seen only
    in the last 7.6 s, while the elbow turned 10°, varied by 0.85 mm to a forearm marker and 0.94 mm to the upper
    arm's, and was accepted on the forearm).

    >>> t = np.linspace(0, 6, 400)
    >>> still = np.repeat([[[0.0, 0, 0], [50, 0, 0]]], 400, axis=0)               # segment 0
    >>> turning = np.stack([np.cos(t), np.sin(t), 0 * t], axis=1)[:, None] * 100   # segment 1's marker
    >>> round(_spread_to_neighbours([still, turning], [(0, 1)], 0, 1, 10)) > 10
    True
    >>> _spread_to_neighbours([still, still[:, :1] + [0, 80, 0]], [(0, 1)], 0, 1, 10)   # the joint was still
    0.0
    """
    track = tracks[u][:, k:k + 1]
    spreads = [float(np.median(to_neighbour)) for w in neighbours(edges, u)
               if len(to_neighbour := _sds(track, tracks[w], min_overlap))]
    return min(spreads) if spreads else np.inf


def _sds(track: np.ndarray, others: np.ndarray, min_overlap: int) -> np.ndarray:
    """The SDs of distance from ``track`` (frames, 1, 3) to each of ``others`` seen with it long enough."""
    if others.shape[1] == 0:
        return np.zeros(0)
    stats = ms.cross_stats(track, others)
    return stats.sd_mm[0][(stats.overlap[0] >= min_overlap) & np.isfinite(stats.sd_mm[0])]
