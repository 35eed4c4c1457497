"""Procedural geometry: boxes, cylinders, cones, spheres and height-field meshes with vertex colours.

Everything in the game is built from these; we ship no third-party art. Each builder returns a
``NodePath`` holding one ``GeomNode`` (flat-shaded normals, so the software renderer's lighting reads).

>>> from panda3d.core import NodePath
>>> root = NodePath("demo")
>>> box(1, 2, 3, (1, 0, 0, 1)).reparentTo(root)
>>> root.getTightBounds()[1].z
3.0
"""
from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from panda3d.core import (
    Geom,
    GeomNode,
    GeomTriangles,
    GeomVertexArrayFormat,
    GeomVertexData,
    GeomVertexFormat,
    InternalName,
    NodePath,
)

Colour = Sequence[float]


def _float_format() -> GeomVertexFormat:
    # Position, normal and colour all as 32-bit floats, interleaved, so numpy rows copy straight in.
    array = GeomVertexArrayFormat()
    array.addColumn(InternalName.getVertex(), 3, Geom.NT_float32, Geom.C_point)
    array.addColumn(InternalName.getNormal(), 3, Geom.NT_float32, Geom.C_normal)
    array.addColumn(InternalName.getColor(), 4, Geom.NT_float32, Geom.C_color)
    return GeomVertexFormat.registerFormat(GeomVertexFormat(array))


_FORMAT = _float_format()


def _mesh(name: str, vertices: np.ndarray, triangles: np.ndarray, colours: np.ndarray) -> NodePath:
    """Build a flat-shaded mesh: every triangle gets its own three vertices and face normal."""
    tri = vertices[triangles]                                    # (n, 3, 3)
    normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    lengths = np.linalg.norm(normals, axis=1, keepdims=True)
    normals = normals / np.where(lengths == 0, 1, lengths)
    flat_v = tri.reshape(-1, 3).astype(np.float32)
    flat_n = np.repeat(normals, 3, axis=0).astype(np.float32)
    per_vertex = colours.ndim == 2 and len(colours) == len(vertices)
    flat_c = colours[triangles].reshape(-1, 4).astype(np.float32) if per_vertex \
        else np.repeat(colours.reshape(-1, 4), 3, axis=0).astype(np.float32)
    data = GeomVertexData(name, _FORMAT, Geom.UHStatic)
    data.uncleanSetNumRows(len(flat_v))
    # One interleaved copy through memoryview is far faster than a Python loop per vertex.
    rows = np.hstack([flat_v, flat_n, flat_c]).astype(np.float32)
    array = data.modifyArray(0)
    memoryview(array).cast("B")[:] = rows.tobytes()
    prim = GeomTriangles(Geom.UHStatic)
    prim.addConsecutiveVertices(0, len(flat_v))
    prim.closePrimitive()
    geom = Geom(data)
    geom.addPrimitive(prim)
    node = GeomNode(name)
    node.addGeom(geom)
    return NodePath(node)


def _uniform(colour: Colour, count: int) -> np.ndarray:
    rgba = list(colour) + [1.0] * (4 - len(colour))
    return np.tile(np.asarray(rgba, dtype=np.float32), (count, 1))


def box(sx: float, sy: float, sz: float, colour: Colour, centred_z: bool = False, name: str = "box") -> NodePath:
    """An axis-aligned box, centred in x and y, from z=0 up (or centred in z)."""
    x, y = sx / 2, sy / 2
    z0, z1 = (-sz / 2, sz / 2) if centred_z else (0.0, sz)
    v = np.array([[-x, -y, z0], [x, -y, z0], [x, y, z0], [-x, y, z0],
                  [-x, -y, z1], [x, -y, z1], [x, y, z1], [-x, y, z1]], dtype=np.float32)
    t = np.array([[0, 2, 1], [0, 3, 2], [4, 5, 6], [4, 6, 7], [0, 1, 5], [0, 5, 4],
                  [1, 2, 6], [1, 6, 5], [2, 3, 7], [2, 7, 6], [3, 0, 4], [3, 4, 7]])
    return _mesh(name, v, t, _uniform(colour, 8))


def cylinder(radius: float, height: float, colour: Colour, segments: int = 12, radius_top: float | None = None,
             name: str = "cylinder") -> NodePath:
    """A capped cylinder (or cone when ``radius_top=0``) along +z from z=0."""
    top = radius if radius_top is None else radius_top
    angles = np.linspace(0, 2 * math.pi, segments, endpoint=False)
    ring = np.stack([np.cos(angles), np.sin(angles)], axis=1)
    bottom_ring = np.column_stack([ring * radius, np.zeros(segments)])
    top_ring = np.column_stack([ring * top, np.full(segments, height)])
    v = np.vstack([bottom_ring, top_ring, [[0, 0, 0]], [[0, 0, height]]]).astype(np.float32)
    tris = []
    for i in range(segments):
        j = (i + 1) % segments
        tris += [[i, j, segments + j], [i, segments + j, segments + i]]
        tris += [[2 * segments, j, i], [2 * segments + 1, segments + i, segments + j]]
    return _mesh(name, v, np.array(tris), _uniform(colour, len(v)))


def sphere(radius: float, colour: Colour, rings: int = 8, segments: int = 12, name: str = "sphere") -> NodePath:
    theta = np.linspace(0, math.pi, rings + 1)
    phi = np.linspace(0, 2 * math.pi, segments, endpoint=False)
    v = np.array([[radius * math.sin(t) * math.cos(p), radius * math.sin(t) * math.sin(p), radius * math.cos(t)]
                  for t in theta for p in phi], dtype=np.float32)
    tris = []
    for r in range(rings):
        for s in range(segments):
            a, b = r * segments + s, r * segments + (s + 1) % segments
            c, d = a + segments, b + segments
            tris += [[a, c, b], [b, c, d]]
    return _mesh(name, v, np.array(tris), _uniform(colour, len(v)))


def octahedron(radius: float, colour: Colour, name: str = "gem") -> NodePath:
    """A gem shape: the mini-game symbols on the island and artifact icons."""
    v = np.array([[radius, 0, 0], [-radius, 0, 0], [0, radius, 0], [0, -radius, 0],
                  [0, 0, radius * 1.4], [0, 0, -radius * 1.4]], dtype=np.float32)
    t = np.array([[0, 2, 4], [2, 1, 4], [1, 3, 4], [3, 0, 4], [2, 0, 5], [1, 2, 5], [3, 1, 5], [0, 3, 5]])
    return _mesh(name, v, t, _uniform(colour, 6))


def height_field(heights: np.ndarray, extent_m: float, colours: np.ndarray, name: str = "terrain") -> NodePath:
    """A square grid mesh centred on the origin; ``heights`` and ``colours`` (n, n, 4) per grid vertex."""
    n = heights.shape[0]
    coords = np.linspace(-extent_m / 2, extent_m / 2, n)
    xs, ys = np.meshgrid(coords, coords)               # row index = y, column index = x
    v = np.column_stack([xs.ravel(), ys.ravel(), heights.ravel()]).astype(np.float32)
    idx = np.arange(n * n).reshape(n, n)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel()
    t = np.concatenate([np.stack([a, b, d], 1), np.stack([a, d, c], 1)])
    return _mesh(name, v, t, colours.reshape(-1, 4))


def disc(radius: float, colour: Colour, segments: int = 48, name: str = "disc") -> NodePath:
    """A flat disc at z=0 facing up (water, shadows, platforms)."""
    angles = np.linspace(0, 2 * math.pi, segments, endpoint=False)
    v = np.vstack([[[0, 0, 0]], np.column_stack([np.cos(angles) * radius, np.sin(angles) * radius,
                                                  np.zeros(segments)])]).astype(np.float32)
    t = np.array([[0, 1 + i, 1 + (i + 1) % segments] for i in range(segments)])
    return _mesh(name, v, t, _uniform(colour, len(v)))
