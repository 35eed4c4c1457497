"""The shoulder girdle: a segment of the body's own between the thorax and an upper arm, which no template has.

    tree = cheapest_girdled_body(costs, spanning, tracks)   # None: no body with girdles near the spanning tree
    girdles_in(tree, len(costs))         # the segments at the shoulder end of an arm, between it and the thorax
    edges, kept = without_girdles(tree, len(costs), girdles_in(tree, len(costs)))

A real body carries each arm on a girdle (clavicle and scapula) that glides on the thorax whenever the arm rises
or pushes; a marker on the acromion rides it, so it is rigid with neither the thorax nor the upper arm and forms a
segment of its own. The shoulder joint is then a fixed point of the girdle and the arm, not of the thorax and the
arm, and the true shoulder's joint cost with the thorax comes out high: on auto-marker-label's PronetoRun01 the
left acromion (LAC, alone) joined the left upper arm at 3.6 mm² and the thorax at 8.1, while the thorax plate and
the right upper arm, no acromion between them, cost 73.9 mm² and the head and the right arm 30.1, so the minimum
spanning tree hung that arm on the head, and with the girdle its 16 segments had no template's shape. The
templates' shapes with a girdle inserted at either shoulder or both (`GIRDLED_SHAPES`) are what such a body looks
like; the cheapest tree of that shape names the girdles by position alone: the segment next to the thorax on a
branch that is a row of four (girdle, upper arm, forearm, hand). The thorax so read must hold three markers: it
carries four joints, each a fixed point of it, and a segment of one or two markers has no frame to fix them in (a
joint cost with one marker tests a single distance, so a lone acromion marker is cheap to join to anything, and the
cheapest girdled tree of PronetoRun01 without this made it the thorax).

>>> edges = [(0, 1), (0, 2), (2, 3), (3, 4), (4, 5), (0, 6), (6, 7), (7, 8)]   # thorax 0, head 1, two arms
>>> canonical(edges, 9) in GIRDLED_SHAPES, girdles_in(edges, 9)
(True, [2])
>>> without_girdles(edges, 9, [2])
([(0, 1), (0, 2), (0, 5), (2, 3), (3, 4), (5, 6), (6, 7)], [0, 1, 3, 4, 5, 6, 7, 8])
"""
from __future__ import annotations

import numpy as np

from mocap.calibrate.naming import MATCHABLE
from mocap.calibrate.template_tree import MAX_SWAPS, MAX_TRIES, canonical, cheapest_tree_shaped_like, template_shapes

ARM_ROW = 3                       # upper arm, forearm, hand: the bones of a branch below a girdle
HUB_TRACKS = 3                    # markers that fix a frame: the thorax holds its four joints in it


def _girdled(bones: dict[str, tuple], sides: tuple[str, ...]) -> dict[str, tuple]:
    """A template with a girdle between the upper torso and the upper arm of each of ``sides``."""
    out = dict(bones)
    for side in sides:
        parent, *rest = out[f"upper_arm_{side}"]
        out[f"girdle_{side}"] = (parent, *rest)
        out[f"upper_arm_{side}"] = (f"girdle_{side}", *rest)
    return out


# Only templates with both arms: in one arm's row of five (thorax, girdle and the arm) the shape cannot tell which
# end is the thorax.
GIRDLED_SHAPES = template_shapes({f"{name}+{'+'.join(sides)}": _girdled(bones, sides)
                                  for name, bones in MATCHABLE.items() if "upper_arm_r" in bones
                                  for sides in (("l",), ("r",), ("l", "r"))})


def cheapest_girdled_body(costs: np.ndarray, tree: list[tuple[int, int]], tracks: list[int],
                          max_swaps: int = MAX_SWAPS, max_tries: int = MAX_TRIES) -> list[tuple[int, int]] | None:
    """The spanning tree of least total cost within ``max_swaps`` edge swaps of ``tree`` that is shaped like a
    girdled template and whose thorax holds `HUB_TRACKS` marker tracks (``tracks``: per segment), or None. The
    search of `template_tree.cheapest_tree_shaped_like`, with the thorax's markers judged too.

    >>> costs = np.full((9, 9), np.inf)
    >>> chain = [(0, 1), (0, 2), (2, 3), (3, 4), (4, 5), (0, 6), (6, 7), (7, 8)]
    >>> for a, b in chain: costs[a, b] = costs[b, a] = 1.0
    >>> costs[1, 6] = costs[6, 1] = 0.5                    # the right arm hung on the head: cheaper
    >>> spanning = [e for e in chain if e != (0, 6)] + [(1, 6)]
    >>> sorted(cheapest_girdled_body(costs, spanning, [4] * 9)) == sorted(chain)
    True
    >>> cheapest_girdled_body(costs, spanning, [1] + [4] * 8) is None      # a thorax of one marker holds nothing
    True
    """
    count = len(costs)

    def thorax_holds_its_joints(edges: list[tuple[int, int]]) -> bool:
        degree = np.bincount(np.ravel(edges), minlength=count)
        return tracks[int(np.argmax(degree))] >= HUB_TRACKS
    return cheapest_tree_shaped_like(costs, tree, GIRDLED_SHAPES, max_swaps, max_tries, accept=thorax_holds_its_joints)


def girdles_in(edges: list[tuple[int, int]], count: int) -> list[int]:
    """The girdle segments of a tree shaped like a girdled template (empty for any other tree): each a segment
    of two joints next to the thorax (the tree's one segment of most joints) whose branch is a row of four."""
    if canonical(edges, count) not in GIRDLED_SHAPES:
        return []
    near: list[list[int]] = [[] for _ in range(count)]
    for a, b in edges:
        near[a].append(b)
        near[b].append(a)
    hub = max(range(count), key=lambda u: len(near[u]))
    found = []
    for g in near[hub]:
        row, previous, node = 0, hub, g
        while len(near[node]) == 2:          # walk the branch down while it stays a row
            previous, node = node, next(w for w in near[node] if w != previous)
            row += 1
        if row == ARM_ROW and len(near[node]) == 1:
            found.append(g)
    return found


def without_girdles(edges: list[tuple[int, int]], count: int, girdles: list[int]
                    ) -> tuple[list[tuple[int, int]], list[int]]:
    """The tree with each girdle taken out and its arm joined to the thorax, renumbered; and the old index of
    each segment kept."""
    kept = [u for u in range(count) if u not in girdles]
    new = {u: k for k, u in enumerate(kept)}
    joined: list[tuple[int, int]] = []
    for g in girdles:
        ends = [b if a == g else a for a, b in edges if g in (a, b)]
        joined.append((ends[0], ends[1]))
    out = [(new[a], new[b]) for a, b in [*[e for e in edges if not set(e) & set(girdles)], *joined]]
    return sorted((min(e), max(e)) for e in out), kept
