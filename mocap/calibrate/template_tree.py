"""The topology's safeguard: when the minimum spanning tree of joint costs is not shaped like any body, the
cheapest spanning tree that is.

The minimum spanning tree (reference 3.2.1.3) takes every joint on its cost alone; one joint whose cost came out
high (a shoulder whose markers barely moved against the torso) loses to a false one (the upper arm hung on the
head), and the tree no longer has a body's shape, so no bone can be named. The templates say what shapes a body
has. Starting from the minimum tree, trees one or two edge swaps away are tried cheapest first, and the first whose
shape (its unrooted tree, compared by canonical form) is a template's is returned.

>>> import numpy as np
>>> costs = np.full((4, 4), np.inf)
>>> for a, b, c in [(0, 1, 1.0), (1, 2, 1.0), (2, 3, 1.0), (0, 3, 1.5)]:
...     costs[a, b] = costs[b, a] = c
>>> star = canonical([(0, 1), (0, 2), (0, 3)], 4)
>>> sorted(tuple(sorted(e)) for e in cheapest_tree_shaped_like(costs, [(0, 1), (1, 2), (2, 3)], {star}) or [])
[]
>>> costs[0, 2] = costs[2, 0] = 2.0                          # now a star (around 2: the cheaper) can be built
>>> sorted(tuple(sorted(e)) for e in cheapest_tree_shaped_like(costs, [(0, 1), (1, 2), (2, 3)], {star}))
[(0, 2), (1, 2), (2, 3)]
"""
from __future__ import annotations

import heapq
from collections.abc import Callable, Mapping, Sequence

import numpy as np

MAX_SWAPS = 2            # trees farther than this from the minimum one are not the body this trial showed
MAX_TRIES = 400          # candidate trees looked at, cheapest first


def canonical(edges: list[tuple[int, int]], count: int) -> str:
    """A string equal for two trees exactly when they have the same shape (AHU encoding, rooted at the centre;
    for two centres, the smaller of both encodings)."""
    neighbours: list[list[int]] = [[] for _ in range(count)]
    for a, b in edges:
        neighbours[a].append(b)
        neighbours[b].append(a)

    def encode(node: int, parent: int) -> str:
        return "(" + "".join(sorted(encode(c, node) for c in neighbours[node] if c != parent)) + ")"

    return min(encode(c, -1) for c in _centres(neighbours))


def _centres(neighbours: list[list[int]]) -> list[int]:
    """The one or two nodes whose farthest node is nearest (peeling leaves layer by layer)."""
    count = len(neighbours)
    degree = [len(n) for n in neighbours]
    layer = [k for k in range(count) if degree[k] <= 1]
    left = count
    while left > 2:
        left -= len(layer)
        following = []
        for leaf in layer:
            for n in neighbours[leaf]:
                degree[n] -= 1
                if degree[n] == 1:
                    following.append(n)
        layer = following
    return layer or [0]


def template_shapes(templates: dict[str, dict[str, tuple]]) -> set[str]:
    """Canonical forms of the templates' trees (name -> (parent, ...))."""
    shapes = set()
    for bones in templates.values():
        names = list(bones)
        edges = [(names.index(n), names.index(parent)) for n, (parent, *_) in bones.items() if parent is not None]
        shapes.add(canonical(edges, len(names)))
    return shapes


def cheapest_tree_shaped_like(costs: np.ndarray, tree: list[tuple[int, int]], shapes: set[str],
                              max_swaps: int = MAX_SWAPS, max_tries: int = MAX_TRIES,
                              accept: Callable[[list[tuple[int, int]]], bool] | None = None
                              ) -> list[tuple[int, int]] | None:
    """The spanning tree of least total cost within ``max_swaps`` edge swaps of ``tree`` whose shape is in
    ``shapes`` and that ``accept`` (a further test of the tree, if given) passes; None if there is none. ``costs``
    is the symmetric joint-cost matrix, inf where no joint can be."""
    count = len(costs)

    def fits(edges: list[tuple[int, int]]) -> bool:
        return canonical(edges, count) in shapes and (accept is None or accept(edges))
    start = frozenset(_edge(*e) for e in tree)
    if fits(list(start)):
        return list(start)
    candidates = [(a, b) for a in range(count) for b in range(a + 1, count) if np.isfinite(costs[a, b])]

    def total(edges: frozenset[tuple[int, int]]) -> float:
        return float(sum(costs[a, b] for a, b in edges))
    queue = [(total(start), 0, sorted(start))]
    seen = {start}
    tries = 0
    while queue and tries < max_tries:
        cost, swaps, edges = heapq.heappop(queue)
        tries += 1
        current = frozenset(edges)
        if swaps and fits(edges):
            return edges
        if swaps >= max_swaps:
            continue
        for a, b in candidates:
            if (a, b) in current:
                continue
            for removed in _cycle(current, a, b, count):
                swapped = (current - {removed}) | {(a, b)}
                if swapped not in seen:
                    seen.add(swapped)
                    heapq.heappush(queue, (cost + costs[a, b] - costs[removed], swaps + 1, sorted(swapped)))
    return None


def _cycle(edges: frozenset[tuple[int, int]], a: int, b: int, count: int) -> list[tuple[int, int]]:
    """The tree edges on the path from a to b (the cycle adding edge a-b would close)."""
    neighbours: list[list[int]] = [[] for _ in range(count)]
    for x, y in edges:
        neighbours[x].append(y)
        neighbours[y].append(x)
    parent = parents(neighbours, a)
    path: list[tuple[int, int]] = []
    node = b
    while node in parent and parent[node] >= 0:
        path.append(_edge(node, parent[node]))
        node = parent[node]
    return path


def parents(neighbours: Mapping[int, list[int]] | Sequence[list[int]], root: int) -> dict[int, int]:
    """Each node's parent in the tree hung from ``root`` (-1 for the root); ``neighbours[u]`` lists u's.

    >>> parents({0: [1], 1: [0, 2], 2: [1]}, 1)
    {1: -1, 0: 1, 2: 1}
    """
    parent, stack = {root: -1}, [root]
    while stack:
        u = stack.pop()
        for w in neighbours[u]:
            if w not in parent:
                parent[w] = u
                stack.append(w)
    return parent


def _edge(x: int, y: int) -> tuple[int, int]:
    """An edge with its smaller end first, as ``tuple(sorted((x, y)))`` has it."""
    return (x, y) if x <= y else (y, x)
