"""Batched conversions between rotation matrices and quaternions (x, y, z, w), in closed form.

The tracker converts every segment's rotation twice a frame (the predictor's input and output); scipy's
`Rotation` builds an object per call, which cost a quarter of a millisecond a frame for 15 segments. These are the
same formulas (Shepperd's method, branch per matrix), on arrays.

>>> import numpy as np
>>> from scipy.spatial.transform import Rotation
>>> r = Rotation.from_rotvec([[0.1, -2.0, 0.3], [0, 0, 3.1], [3.14159, 0, 0], [0, 0, 0]])
>>> q = quaternions_from_matrices(r.as_matrix())
>>> bool(np.allclose(np.abs(np.einsum("si,si->s", q, r.as_quat())), 1.0))     # the same rotation (up to sign)
True
>>> bool(np.allclose(matrices_from_quaternions(q), r.as_matrix()))
True
"""
from __future__ import annotations

import numpy as np


def quaternions_from_matrices(matrices: np.ndarray) -> np.ndarray:
    """(S, 3, 3) rotation matrices -> (S, 4) unit quaternions (x, y, z, w); the sign is arbitrary."""
    m = np.asarray(matrices, dtype=float).reshape(-1, 3, 3)
    trace = m[:, 0, 0] + m[:, 1, 1] + m[:, 2, 2]
    # Shepperd: divide by the largest of 4w², 4x², 4y², 4z² so the square root is never of a small number.
    diagonal = np.stack([m[:, 0, 0], m[:, 1, 1], m[:, 2, 2], trace], axis=1)
    choice = np.argmax(diagonal, axis=1)
    q = np.empty((len(m), 4))
    w = choice == 3
    q[w, 3] = 1 + trace[w]
    q[w, 0] = m[w, 2, 1] - m[w, 1, 2]
    q[w, 1] = m[w, 0, 2] - m[w, 2, 0]
    q[w, 2] = m[w, 1, 0] - m[w, 0, 1]
    for i in range(3):
        rows = choice == i
        if not rows.any():
            continue
        j, k = (i + 1) % 3, (i + 2) % 3
        mm = m[rows]
        q[rows, i] = 1 - trace[rows] + 2 * mm[:, i, i]
        q[rows, j] = mm[:, j, i] + mm[:, i, j]
        q[rows, k] = mm[:, k, i] + mm[:, i, k]
        q[rows, 3] = mm[:, k, j] - mm[:, j, k]
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def matrices_from_quaternions(quaternions: np.ndarray) -> np.ndarray:
    """(S, 4) quaternions (x, y, z, w; normalised here) -> (S, 3, 3) rotation matrices."""
    q = np.asarray(quaternions, dtype=float).reshape(-1, 4)
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    x, y, z, w = q.T
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz, wx, wy, wz = x * y, x * z, y * z, w * x, w * y, w * z
    out = np.empty((len(q), 3, 3))
    out[:, 0, 0] = 1 - 2 * (yy + zz)
    out[:, 0, 1] = 2 * (xy - wz)
    out[:, 0, 2] = 2 * (xz + wy)
    out[:, 1, 0] = 2 * (xy + wz)
    out[:, 1, 1] = 1 - 2 * (xx + zz)
    out[:, 1, 2] = 2 * (yz - wx)
    out[:, 2, 0] = 2 * (xz - wy)
    out[:, 2, 1] = 2 * (yz + wx)
    out[:, 2, 2] = 1 - 2 * (xx + yy)
    return out
