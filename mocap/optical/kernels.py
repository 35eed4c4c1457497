"""The optical front end's per-frame arithmetic compiled by numba: the same formulas as the array code in
`mocap.optical.blobs` (``_label``, ``_measure``) and `mocap.optical.reconstruct` (``_dlt``, ``_refine``), written
as loops over a frame's few thousand bright pixels and few hundred candidate points.

Why compiled: past the whole-image threshold, a frame of four cameras is some 40 blobs an image and a few hundred
candidate points, so every numpy call works on a handful of numbers and costs its fixed overhead (a microsecond
or more); the 2D and 3D steps made several hundred of them a frame. Here each step is one call. The array forms
stay where they were, as the reference: the tests check these kernels against them.

Compiled once per machine (``cache=True`` keeps the machine code next to this file, or in ``NUMBA_CACHE_DIR``);
`warm_up` compiles them before the first frame is timed.

>>> import numpy as np
>>> xs = np.array([5, 6, 5, 6, 20], np.int32)          # a 2x2 square and one pixel, in raster order
>>> ys = np.array([3, 3, 4, 4, 4], np.int32)
>>> light = np.array([100, 100, 100, 100, 90], np.uint8)
>>> found = label_and_measure(xs, ys, light, np.zeros(1, np.int64), 60)
>>> found[0].tolist(), found[1].tolist()               # each pixel's component, each component's first pixel
([0, 0, 0, 0, 1], [0, 4])
>>> found[5][0].tolist()                               # the square's light-weighted centre (x, y)
[5.5, 3.5]
"""
from __future__ import annotations

import time

import numpy as np
from numba import njit


# --- 2D: bright pixels -> 8-connected components and their moments -------------------------------------------------
@njit(cache=True)
def bright_pixels(flat: np.ndarray, words: np.ndarray, width: int, threshold: int, mask: np.ndarray,
                  row_offset: int, xs: np.ndarray, ys: np.ndarray, light: np.ndarray, at: int) -> tuple[int, int]:
    """The pixels of a flat 8-bit image brighter than ``threshold``, in raster order, appended to ``xs``, ``ys``
    (+ ``row_offset``) and ``light`` from index ``at`` unless ``mask`` (flat bool, or empty) hides them: the
    threshold, `cv2.findNonZero` and the mask in one pass over the image, without writing a thresholded copy.

    ``words`` is the image's first ``8 * (flat.size // 8)`` bytes seen as 64-bit words: eight pixels are tested
    at once (a byte b > t when b has its top bit set or b + 127 - t carries into it; a carry between bytes only
    flags a word that holds a bright pixel anyway), and only words with a bright pixel are looked at byte by
    byte. Returns the index after the last pixel (written while it fits in ``xs``: a larger value asks for
    bigger arrays) and how many bright pixels the mask hid."""
    top = np.uint64(0x8080808080808080)
    carry = np.uint64((127 - threshold) if threshold < 128 else 0) * np.uint64(0x0101010101010101)
    capacity = xs.shape[0]
    masked = mask.shape[0] > 0
    hidden = 0
    blocks = words.shape[0] // 4
    for block in range(blocks + 1):
        if block < blocks:
            word_a, word_b = words[4 * block], words[4 * block + 1]
            word_c, word_d = words[4 * block + 2], words[4 * block + 3]
            any_bright = (((word_a + carry) | word_a) | ((word_b + carry) | word_b)
                          | ((word_c + carry) | word_c) | ((word_d + carry) | word_d))
            if not any_bright & top:
                continue
            begin, end = 32 * block, 32 * block + 32
        else:
            begin, end = 32 * blocks, flat.shape[0]      # the tail the blocks leave
        for k in range(begin, end):
            if flat[k] > threshold:
                if masked and mask[k]:
                    hidden += 1
                    continue
                if at < capacity:
                    y = k // width
                    xs[at] = k - y * width
                    ys[at] = y + row_offset
                    light[at] = flat[k]
                at += 1
    return at, hidden


@njit(cache=True)
def _root(parent: np.ndarray, k: int) -> int:
    while parent[k] != k:
        parent[k] = parent[parent[k]]
        k = parent[k]
    return k


@njit(cache=True)
def label_and_measure(xs: np.ndarray, ys: np.ndarray, light: np.ndarray, offsets: np.ndarray, threshold: int
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                                 np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Exact 8-connected components of bright pixels in raster order (``ys`` never decrease, ``xs`` increase
    within a row) and each component's moments, as `mocap.optical.blobs._label` and ``_measure`` give them.

    ``offsets``: the first stacked row of each image (images stacked below each other with dark rows between);
    each component's centre is in its own image's rows. Returns, per pixel, its component (numbered in raster
    order of their first pixels, so an image's components are contiguous); per component its first pixel in
    component order, its pixel count, its brightest pixel, its image, its light-weighted centre (c, 2), its
    elongation (of the light) and fill (of the pixel set); and the permutation that sorts the pixels by
    component (stable: raster order within each).
    """
    n = xs.shape[0]
    # Runs of consecutive bright pixels in a row, joined to the runs of the row above that touch them (8-connected:
    # x ranges overlapping when widened by one), by union-find with the earlier run as the root.
    run_first = np.empty(n + 1, np.int64)
    run_x0 = np.empty(n, np.int64)
    run_x1 = np.empty(n, np.int64)
    run_y = np.empty(n, np.int64)
    runs = 0
    for k in range(n):
        if runs and ys[k] == run_y[runs - 1] and xs[k] == run_x1[runs - 1] + 1:
            run_x1[runs - 1] = xs[k]
        else:
            run_first[runs] = k
            run_x0[runs] = xs[k]
            run_x1[runs] = xs[k]
            run_y[runs] = ys[k]
            runs += 1
    run_first[runs] = n
    parent = np.arange(runs)
    above_begin, above_end = 0, 0          # the runs of the row above the current one
    r = 0
    while r < runs:
        y = run_y[r]
        row_end = r
        while row_end < runs and run_y[row_end] == y:
            row_end += 1
        if not (above_end > above_begin and run_y[above_begin] == y - 1):
            above_begin, above_end = 0, 0
        p = above_begin
        for q in range(r, row_end):
            while p < above_end and run_x1[p] < run_x0[q] - 1:
                p += 1
            s = p
            while s < above_end and run_x0[s] <= run_x1[q] + 1:
                a, b = _root(parent, q), _root(parent, s)
                if a != b:
                    if a < b:
                        parent[b] = a
                    else:
                        parent[a] = b
                s += 1
        above_begin, above_end = r, row_end
        r = row_end
    run_label = np.empty(runs, np.int64)
    count = 0
    for q in range(runs):
        root = _root(parent, q)
        if root == q:
            run_label[q] = count
            count += 1
        else:
            run_label[q] = run_label[root]
    labels = np.empty(n, np.int64)
    for q in range(runs):
        for k in range(run_first[q], run_first[q + 1]):
            labels[k] = run_label[q]
    # Sums of 1, x, y, xx, yy, xy for the pixels (block 0) and weighted by light above the threshold (block 1).
    sums = np.zeros((count, 12))
    peak = np.zeros(count, np.uint8)
    sizes = np.zeros(count, np.int64)
    image_of = np.zeros(count, np.int64)
    first_y = np.full(count, -1, np.int64)
    for k in range(n):
        c = labels[k]
        if first_y[c] < 0:
            first_y[c] = ys[k]
        sizes[c] += 1
        if light[k] > peak[c]:
            peak[c] = light[k]
    for c in range(count):
        i = 0
        while i + 1 < offsets.shape[0] and offsets[i + 1] <= first_y[c]:
            i += 1
        image_of[c] = i
    for k in range(n):
        c = labels[k]
        x = float(xs[k])
        y = float(ys[k] - offsets[image_of[c]])
        w = float(light[k]) - threshold
        s = sums[c]
        s[0] += 1.0
        s[1] += x
        s[2] += y
        s[3] += x * x
        s[4] += y * y
        s[5] += x * y
        s[6] += w
        s[7] += w * x
        s[8] += w * y
        s[9] += w * x * x
        s[10] += w * y * y
        s[11] += w * x * y
    centres = np.empty((count, 2))
    elongation = np.empty(count)
    fill = np.empty(count)
    for c in range(count):
        s = sums[c]
        for block in range(2):
            base = 6 * block
            total = s[base]
            mx = s[base + 1] / total
            my = s[base + 2] / total
            vx = s[base + 3] / total - mx * mx + 1.0 / 12.0
            vy = s[base + 4] / total - my * my + 1.0 / 12.0
            vxy = s[base + 5] / total - mx * my
            det = max(vx * vy - vxy * vxy, 1e-12)
            if block == 0:
                fill[c] = s[0] / (4.0 * np.pi * np.sqrt(det))
            else:
                half = 0.5 * (vx + vy)
                root = np.sqrt(max(half * half - det, 0.0))
                elongation[c] = np.sqrt((half + root) / max(half - root, 1e-12))
                centres[c, 0] = mx
                centres[c, 1] = my
    starts = np.zeros(count, np.int64)
    for c in range(1, count):
        starts[c] = starts[c - 1] + sizes[c - 1]
    order = np.empty(n, np.int64)
    cursor = starts.copy()
    for k in range(n):
        c = labels[k]
        order[cursor[c]] = k
        cursor[c] += 1
    return labels, starts, sizes, peak, image_of, centres, elongation, fill, order, sums


@njit(cache=True)
def split_pairs(image: np.ndarray, threshold: int, first: np.ndarray, last: np.ndarray, xs: np.ndarray,
                ys: np.ndarray, luminance: np.ndarray, background: float, min_split_ratio: float, min_area_px: int,
                min_share: float, slack_px: float, slack: float, want_pixels: bool
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """`mocap.optical.blobs._split_pairs` run by run (see there for the two-marker mixture's moments): each
    run's pixels ``first[j]:last[j]`` and their dark 4-neighbours (grey level at most ``threshold``), their
    light above ``background``, moments to the third order about the run's first pixel, and the checks.
    Returns the centres (2k, 2), areas (2k), peaks (2k), which runs split (k), and when ``want_pixels`` each
    run's pixels and rim as flat indices (own pixels, then the rim in increasing order) with their starts."""
    height, width_px = image.shape
    flat = image.reshape(-1)
    size = height * width_px
    count = first.shape[0]
    centres = np.zeros((2 * count, 2))
    areas = np.zeros(2 * count, np.int64)
    peaks = np.zeros(2 * count, np.uint8)
    ok = np.zeros(count, np.bool_)
    total_pixels = 0
    for j in range(count):
        total_pixels += 5 * (last[j] - first[j])
    lit = np.empty(total_pixels if want_pixels else 0, np.int64)
    lit_starts = np.zeros(count + 1, np.int64)
    steps = np.array([-width_px, -1, 1, width_px])
    at = 0
    for j in range(count):
        n = last[j] - first[j]
        rim = np.empty(4 * n, np.int64)
        m = 0
        for k in range(first[j], last[j]):
            own = ys[k] * width_px + xs[k]
            for step in steps:
                near = own + step
                if 0 <= near < size and flat[near] <= threshold:
                    rim[m] = near
                    m += 1
        rim = np.unique(rim[:m])
        x0, y0 = xs[first[j]], ys[first[j]]
        s = np.zeros(10)
        for e in range(n + rim.shape[0]):
            if e < n:
                pixel = ys[first[j] + e] * width_px + xs[first[j] + e]
            else:
                pixel = rim[e - n]
            py_, px_ = pixel // width_px, pixel % width_px
            x = float(px_ - x0)
            y = float(py_ - y0)
            light = flat[pixel] - background
            lx, ly = light * x, light * y
            lxx, lxy, lyy = lx * x, lx * y, ly * y
            s[0] += light
            s[1] += lx
            s[2] += ly
            s[3] += lxx
            s[4] += lxy
            s[5] += lyy
            s[6] += lxx * x
            s[7] += lxx * y
            s[8] += lxy * y
            s[9] += lyy * y
            if want_pixels:
                lit[at] = pixel
                at += 1
        lit_starts[j + 1] = at
        total = s[0]
        if not total > 0:
            continue
        mx, my = s[1] / total, s[2] / total
        mxx, mxy, myy = s[3] / total, s[4] / total, s[5] / total
        cxx = mxx - mx * mx
        cxy = mxy - mx * my
        cyy = myy - my * my
        half = 0.5 * (cxx + cyy)
        root = np.sqrt(max(0.25 * (cxx - cyy) ** 2 + cxy * cxy, 0.0))
        spread = 2.0 * root
        across = half - root
        if not (spread > 0 and across > 0):
            continue
        angle = 0.5 * np.arctan2(2.0 * cxy, cxx - cyy)
        ax, ay = np.cos(angle), np.sin(angle)
        m30 = s[6] / total - 3 * mx * mxx + 2 * mx ** 3
        m21 = s[7] / total - 2 * mx * mxy - my * mxx + 2 * mx * mx * my
        m12 = s[8] / total - 2 * my * mxy - mx * myy + 2 * mx * my * my
        m03 = s[9] / total - 3 * my * myy + 2 * my ** 3
        skew = ax ** 3 * m30 + 3 * ax * ax * ay * m21 + 3 * ax * ay * ay * m12 + ay ** 3 * m03
        q = 1.0 / (4.0 + skew * skew / spread ** 3)
        distance = np.sqrt(spread / q)
        lean = np.sqrt(max(1.0 - 4.0 * q, 0.0))
        share = 0.5 * (1.0 + lean) if skew > 0 else 0.5 * (1.0 - lean)
        if not (min(share, 1.0 - share) >= min_share and distance >= min_split_ratio * 2.0 * np.sqrt(across)):
            continue
        if not (np.isfinite(distance) and np.isfinite(mx) and np.isfinite(my)):
            continue
        ox, oy = x0 + mx, y0 + my
        c0x, c0y = ox - (1.0 - share) * distance * ax, oy - (1.0 - share) * distance * ay
        c1x, c1y = ox + share * distance * ax, oy + share * distance * ay
        centres[2 * j, 0], centres[2 * j, 1] = c0x, c0y
        centres[2 * j + 1, 0], centres[2 * j + 1, 1] = c1x, c1y
        low_along, high_along, low_side, high_side = np.inf, -np.inf, np.inf, -np.inf
        low_x, low_y, high_x, high_y = xs[first[j]], ys[first[j]], xs[first[j]], ys[first[j]]
        for k in range(first[j], last[j]):
            x, y = xs[k], ys[k]
            px, py = x - c0x, y - c0y
            qx, qy = x - c1x, y - c1y
            owner = 2 * j + (1 if qx * qx + qy * qy < px * px + py * py else 0)
            areas[owner] += 1
            if luminance[k] > peaks[owner]:
                peaks[owner] = luminance[k]
            bx, by = x - ox, y - oy
            along = bx * ax + by * ay
            side = by * ax - bx * ay
            low_along, high_along = min(low_along, along), max(high_along, along)
            low_side, high_side = min(low_side, side), max(high_side, side)
            low_x, high_x = min(low_x, x), max(high_x, x)
            low_y, high_y = min(low_y, y), max(high_y, y)
        length = high_along - low_along
        across_px = high_side - low_side
        ok[j] = (min(areas[2 * j], areas[2 * j + 1]) >= min_area_px
                 and abs(length - (distance + across_px)) <= max(slack_px, slack * length)
                 and low_x > 0 and low_y > 0 and high_x < width_px - 1 and high_y < height - 1)
    return centres, areas, peaks, ok, lit[:at].copy(), lit_starts


# --- 3D: linear triangulation and Gauss-Newton refinement, row by row -----------------------------------------------
@njit(cache=True)
def _solve3(A: np.ndarray, b: np.ndarray, out: np.ndarray) -> bool:
    """``out`` = A^-1 b for a 3x3 ``A`` (Gaussian elimination with partial pivoting, as LAPACK's getrf/getrs);
    False when A is singular. ``A`` and ``b`` are overwritten."""
    for col in range(3):
        pivot = col
        for r in range(col + 1, 3):
            if abs(A[r, col]) > abs(A[pivot, col]):
                pivot = r
        if A[pivot, col] == 0.0:
            return False
        if pivot != col:
            for k in range(3):
                A[col, k], A[pivot, k] = A[pivot, k], A[col, k]
            b[col], b[pivot] = b[pivot], b[col]
        for r in range(col + 1, 3):
            f = A[r, col] / A[col, col]
            for k in range(col, 3):
                A[r, k] -= f * A[col, k]
            b[r] -= f * b[col]
    for r in range(2, -1, -1):
        v = b[r]
        for k in range(r + 1, 3):
            v -= A[r, k] * out[k]
        out[r] = v / A[r, r]
    return True


@njit(cache=True)
def _dlt_row(px: np.ndarray, mask: np.ndarray, r: int, K_inv: np.ndarray, P_norm: np.ndarray, scale_mm: float,
             out: np.ndarray, N: np.ndarray, rhs: np.ndarray, X: np.ndarray) -> None:
    """`mocap.optical.reconstruct.Reconstructor._dlt` of row ``r``: the DLT's 3x3 normal equations (the point's
    last coordinate fixed at 1) on normalised image coordinates, into ``out`` (3,) mm. ``N`` (3, 3), ``rhs`` and
    ``X`` (3,) are scratch space (an array allocated per row costs more than the row's arithmetic)."""
    N[:] = 0.0
    rhs[:] = 0.0
    for c in range(mask.shape[1]):
        if not mask[r, c]:
            continue
        u, v = px[r, c, 0], px[r, c, 1]
        y = K_inv[c, 1, 1] * v + K_inv[c, 1, 2]
        x = K_inv[c, 0, 0] * u + K_inv[c, 0, 1] * v + K_inv[c, 0, 2]
        for e in range(2):
            w = x if e == 0 else y
            a0 = w * P_norm[c, 2, 0] - P_norm[c, e, 0]
            a1 = w * P_norm[c, 2, 1] - P_norm[c, e, 1]
            a2 = w * P_norm[c, 2, 2] - P_norm[c, e, 2]
            a3 = w * P_norm[c, 2, 3] - P_norm[c, e, 3]
            N[0, 0] += a0 * a0
            N[0, 1] += a0 * a1
            N[0, 2] += a0 * a2
            N[1, 1] += a1 * a1
            N[1, 2] += a1 * a2
            N[2, 2] += a2 * a2
            rhs[0] -= a0 * a3
            rhs[1] -= a1 * a3
            rhs[2] -= a2 * a3
    N[1, 0], N[2, 0], N[2, 1] = N[0, 1], N[0, 2], N[1, 2]
    for k in range(3):
        N[k, k] += 1e-12
    if not _solve3(N, rhs, X):
        X[:] = np.nan
    for k in range(3):
        out[k] = X[k] * scale_mm


@njit(cache=True)
def _refine_row(px: np.ndarray, mask: np.ndarray, r: int, X: np.ndarray, iterations: int, P_px: np.ndarray,
                error: np.ndarray, JTJ: np.ndarray, JTr: np.ndarray, step: np.ndarray) -> None:
    """`mocap.optical.reconstruct.Reconstructor._refine` of row ``r``: Gauss-Newton steps on the reprojection
    error in pixels, ``X`` (3,) in place, then each view's residual into ``error`` (C,) (inf for a view behind
    its camera, 0 where not seen). ``JTJ`` (3, 3), ``JTr`` and ``step`` (3,) are scratch space."""
    C = mask.shape[1]
    for _ in range(iterations):
        JTJ[:] = 0.0
        JTr[:] = 0.0
        for c in range(C):
            if not mask[r, c]:
                continue
            h0 = P_px[c, 0, 0] * X[0] + P_px[c, 0, 1] * X[1] + P_px[c, 0, 2] * X[2] + P_px[c, 0, 3]
            h1 = P_px[c, 1, 0] * X[0] + P_px[c, 1, 1] * X[1] + P_px[c, 1, 2] * X[2] + P_px[c, 1, 3]
            z = P_px[c, 2, 0] * X[0] + P_px[c, 2, 1] * X[1] + P_px[c, 2, 2] * X[2] + P_px[c, 2, 3]
            iz = 1.0 / (1e-9 if abs(z) < 1e-9 else z)
            u, v = h0 * iz, h1 * iz
            ru, rv = u - px[r, c, 0], v - px[r, c, 1]
            for k in range(3):
                ju = (P_px[c, 0, k] - u * P_px[c, 2, k]) * iz
                jv = (P_px[c, 1, k] - v * P_px[c, 2, k]) * iz
                JTr[k] += ju * ru + jv * rv
                for q in range(3):
                    JTJ[k, q] += ju * (P_px[c, 0, q] - u * P_px[c, 2, q]) * iz + jv * (
                        P_px[c, 1, q] - v * P_px[c, 2, q]) * iz
        for k in range(3):
            JTJ[k, k] += 1e-9
        if not _solve3(JTJ, JTr, step):
            step[:] = np.nan
        for k in range(3):
            X[k] -= step[k]
    for c in range(C):
        if not mask[r, c]:
            error[c] = 0.0
            continue
        h0 = P_px[c, 0, 0] * X[0] + P_px[c, 0, 1] * X[1] + P_px[c, 0, 2] * X[2] + P_px[c, 0, 3]
        h1 = P_px[c, 1, 0] * X[0] + P_px[c, 1, 1] * X[1] + P_px[c, 1, 2] * X[2] + P_px[c, 1, 3]
        z = P_px[c, 2, 0] * X[0] + P_px[c, 2, 1] * X[1] + P_px[c, 2, 2] * X[2] + P_px[c, 2, 3]
        if z > 0:
            zs = 1e-9 if abs(z) < 1e-9 else z
            error[c] = np.hypot(h0 / zs - px[r, c, 0], h1 / zs - px[r, c, 1])
        else:
            error[c] = np.inf


@njit(cache=True)
def dlt(px: np.ndarray, mask: np.ndarray, K_inv: np.ndarray, P_norm: np.ndarray, scale_mm: float) -> np.ndarray:
    """(m, C, 2) undistorted px with a (m, C) mask -> (m, 3) mm, as ``Reconstructor._dlt``."""
    X = np.empty((px.shape[0], 3))
    N, rhs, point = np.empty((3, 3)), np.empty(3), np.empty(3)
    for r in range(px.shape[0]):
        _dlt_row(px, mask, r, K_inv, P_norm, scale_mm, X[r], N, rhs, point)
    return X


@njit(cache=True)
def refine(px: np.ndarray, mask: np.ndarray, X: np.ndarray, iterations: int, P_px: np.ndarray
           ) -> tuple[np.ndarray, np.ndarray]:
    """Points (m, 3) and residuals (m, C) after ``iterations`` Gauss-Newton steps, as ``Reconstructor._refine``."""
    X = X.copy()
    error = np.empty(mask.shape)
    JTJ, JTr, step = np.empty((3, 3)), np.empty(3), np.empty(3)
    for r in range(px.shape[0]):
        _refine_row(px, mask, r, X[r], iterations, P_px, error[r], JTJ, JTr, step)
    return X, error


@njit(cache=True)
def _valid_row(X: np.ndarray, mask: np.ndarray, r: int, P_norm: np.ndarray, scale_mm: float, low: np.ndarray,
               high: np.ndarray, bounded: bool) -> bool:
    """In front of every camera used, finite, and inside the bounds when ``bounded``: ``Reconstructor._valid``."""
    for k in range(3):
        if not np.isfinite(X[k]):
            return False
        if bounded and not (low[k] <= X[k] <= high[k]):
            return False
    for c in range(mask.shape[1]):
        if mask[r, c]:
            depth = (P_norm[c, 2, 0] * (X[0] / scale_mm) + P_norm[c, 2, 1] * (X[1] / scale_mm)
                     + P_norm[c, 2, 2] * (X[2] / scale_mm) + P_norm[c, 2, 3])
            if not depth > 0:
                return False
    return True


@njit(cache=True)
def valid(X: np.ndarray, mask: np.ndarray, P_norm: np.ndarray, scale_mm: float, low: np.ndarray, high: np.ndarray,
          bounded: bool) -> np.ndarray:
    """``Reconstructor._valid`` of every row."""
    ok = np.empty(X.shape[0], np.bool_)
    for r in range(X.shape[0]):
        ok[r] = _valid_row(X[r], mask, r, P_norm, scale_mm, low, high, bounded)
    return ok


@njit(cache=True)
def fit_rows(table: np.ndarray, blobs: np.ndarray, start_mm: np.ndarray, use_start: bool, iterations: int,
             restart_dlt: bool, gate_px: float, min_views: int, drop_views: bool, K_inv: np.ndarray,
             P_norm: np.ndarray, scale_mm: float, P_px: np.ndarray, low: np.ndarray, high: np.ndarray,
             bounded: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                                     np.ndarray]:
    """``Reconstructor._fit_all`` row by row: blob tuples (m, C) (-1 unseen) gathered from ``table`` (C, n + 1, 2),
    triangulated (DLT, or ``start_mm`` when ``use_start``), refined, the worst view dropped and the row refitted
    (from a DLT when ``restart_dlt``, else from its fit) while it is above ``gate_px`` and the row keeps more than
    ``min_views``. Returns blobs, points, residuals (m, C), views, squared residual sums, RMS and which pass."""
    m, C = blobs.shape
    blobs = blobs.copy()
    px = np.empty((m, C, 2))
    mask = np.empty((m, C), np.bool_)
    for r in range(m):
        for c in range(C):
            b = blobs[r, c]
            mask[r, c] = b >= 0
            row = b if b >= 0 else table.shape[1] - 1
            px[r, c, 0] = table[c, row, 0]
            px[r, c, 1] = table[c, row, 1]
    X = np.empty((m, 3))
    error = np.empty((m, C))
    views = np.zeros(m, np.int64)
    sq = np.zeros(m)
    rms = np.zeros(m)
    ok = np.zeros(m, np.bool_)
    N, rhs, point = np.empty((3, 3)), np.empty(3), np.empty(3)
    JTJ, JTr, step = np.empty((3, 3)), np.empty(3), np.empty(3)
    for r in range(m):
        if use_start:
            X[r] = start_mm[r]
        else:
            _dlt_row(px, mask, r, K_inv, P_norm, scale_mm, X[r], N, rhs, point)
        _refine_row(px, mask, r, X[r], iterations, P_px, error[r], JTJ, JTr, step)
        n = 0
        for c in range(C):
            n += mask[r, c]
        for _ in range(C if drop_views else 0):
            worst, value = 0, -1.0
            for c in range(C):
                e = error[r, c] if mask[r, c] else -1.0
                if e > value:
                    worst, value = c, e
            if not (value > gate_px and n > min_views):
                break
            blobs[r, worst] = -1
            mask[r, worst] = False
            n -= 1
            if restart_dlt:
                _dlt_row(px, mask, r, K_inv, P_norm, scale_mm, X[r], N, rhs, point)
            _refine_row(px, mask, r, X[r], iterations, P_px, error[r], JTJ, JTr, step)
        total = 0.0
        within = True
        for c in range(C):
            if mask[r, c]:
                total += error[r, c] ** 2
                within &= error[r, c] <= gate_px
        views[r] = n
        sq[r] = total
        rms[r] = np.sqrt(total / max(n, 1))
        ok[r] = (n >= min_views and within and rms[r] <= gate_px
                 and _valid_row(X[r], mask, r, P_norm, scale_mm, low, high, bounded))
    return blobs, X, error, views, sq, rms, ok


# --- 3D: correspondence candidates ----------------------------------------------------------------------------------
@njit(cache=True)
def epipolar_seeds(table: np.ndarray, sizes: np.ndarray, pair_i: np.ndarray, pair_j: np.ndarray,
                   F: np.ndarray, gate_px: float) -> tuple[np.ndarray, np.ndarray]:
    """Every blob pair of every camera pair (``pair_i[p] < pair_j[p]``, fundamental matrix ``F[p]``: u_j^T F u_i
    = 0) whose symmetric epipolar distance (the larger of the two point-to-line distances) is within
    ``gate_px``: (s, C) blob rows (-1 elsewhere) and their distances, pair by pair, then by blob of i, then of j,
    as ``Reconstructor._seeds``. ``table`` (C, n, 2+) holds camera c's undistorted blobs in its first
    ``sizes[c]`` rows."""
    C = table.shape[0]
    capacity = 64
    rows = np.full((capacity, C), -1, np.int64)
    distance = np.empty(capacity)
    count = 0
    norm_i = np.empty(table.shape[1])
    loose = gate_px * (1.0 + 1e-9)          # a multiplication's rounding never drops a pair the division keeps
    for p in range(pair_i.shape[0]):
        i, j = pair_i[p], pair_j[p]
        f = F[p]
        for b in range(sizes[j]):                            # the lines in i of j's blobs: their lengths
            u, v = table[j, b, 0], table[j, b, 1]
            norm_i[b] = max(np.hypot(f[0, 0] * u + f[1, 0] * v + f[2, 0],
                                     f[0, 1] * u + f[1, 1] * v + f[2, 1]), 1e-12)
        for a in range(sizes[i]):
            x, y = table[i, a, 0], table[i, a, 1]
            l0 = f[0, 0] * x + f[0, 1] * y + f[0, 2]        # the line in j of blob a of i
            l1 = f[1, 0] * x + f[1, 1] * y + f[1, 2]
            l2 = f[2, 0] * x + f[2, 1] * y + f[2, 2]
            norm_j = max(np.hypot(l0, l1), 1e-12)
            for b in range(sizes[j]):
                algebraic = abs(l0 * table[j, b, 0] + l1 * table[j, b, 1] + l2)
                shorter = min(norm_i[b], norm_j)                # its distance is the larger of the two
                if algebraic > loose * shorter:                 # far from the line: no division needed
                    continue
                d = algebraic / shorter
                if d <= gate_px:
                    if count == capacity:
                        capacity *= 2
                        grown = np.full((capacity, C), -1, np.int64)
                        grown[:count] = rows[:count]
                        rows = grown
                        longer = np.empty(capacity)
                        longer[:count] = distance[:count]
                        distance = longer
                    rows[count, i] = a
                    rows[count, j] = b
                    distance[count] = d
                    count += 1
    return rows[:count].copy(), distance[:count].copy()


@njit(cache=True)
def extend_seeds(seeds: np.ndarray, seed_mm: np.ndarray, table: np.ndarray, sizes: np.ndarray, P_px: np.ndarray,
                 gate_px: float) -> np.ndarray:
    """Each seed takes, in every camera it has no blob in, the nearest blob to its projection within ``gate_px``
    (``Reconstructor._extend``)."""
    blobs = seeds.copy()
    gate2 = gate_px * gate_px
    for r in range(seeds.shape[0]):
        X = seed_mm[r]
        for c in range(table.shape[0]):
            if seeds[r, c] >= 0 or sizes[c] == 0:
                continue
            z = P_px[c, 2, 0] * X[0] + P_px[c, 2, 1] * X[1] + P_px[c, 2, 2] * X[2] + P_px[c, 2, 3]
            if not z > 0:
                continue
            pu = (P_px[c, 0, 0] * X[0] + P_px[c, 0, 1] * X[1] + P_px[c, 0, 2] * X[2] + P_px[c, 0, 3]) / z
            pv = (P_px[c, 1, 0] * X[0] + P_px[c, 1, 1] * X[1] + P_px[c, 1, 2] * X[2] + P_px[c, 1, 3]) / z
            best, nearest = np.inf, -1
            for b in range(sizes[c]):
                du, dv = pu - table[c, b, 0], pv - table[c, b, 1]
                d2 = du * du + dv * dv
                if d2 < best:
                    best, nearest = d2, b
            if best <= gate2:
                blobs[r, c] = nearest
    return blobs


@njit(cache=True)
def nearest_blobs(X: np.ndarray, gate_mm: np.ndarray, views: np.ndarray, table: np.ndarray, sizes: np.ndarray,
                  P_px: np.ndarray, focal_px: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per point (k, 3) and camera: the blob of ``table`` (C, n, 2) nearest the point's projection, the squared
    distance (px², 1e18 for a camera with no blobs, as the padding of the numpy form) and the squared gate (the
    3D ``gate_mm`` at the point's depth; 0 behind the camera, -1 where ``views`` is False), as
    ``Reconstructor._nearest_blobs_arrays``."""
    k, C = X.shape[0], table.shape[0]
    nearest = np.zeros((k, C), np.int64)
    best = np.empty((k, C))
    gate2 = np.empty((k, C))
    for r in range(k):
        for c in range(C):
            h0 = P_px[c, 0, 0] * X[r, 0] + P_px[c, 0, 1] * X[r, 1] + P_px[c, 0, 2] * X[r, 2] + P_px[c, 0, 3]
            h1 = P_px[c, 1, 0] * X[r, 0] + P_px[c, 1, 1] * X[r, 1] + P_px[c, 1, 2] * X[r, 2] + P_px[c, 1, 3]
            z = P_px[c, 2, 0] * X[r, 0] + P_px[c, 2, 1] * X[r, 1] + P_px[c, 2, 2] * X[r, 2] + P_px[c, 2, 3]
            in_front = z > 0
            depth = z if in_front else 1.0
            pu, pv = h0 / depth, h1 / depth
            g = (focal_px[c] * gate_mm[r] / depth) ** 2 if in_front else 0.0
            gate2[r, c] = g if views[r, c] else -1.0
            lowest, index = 1e18, 0
            for b in range(sizes[c]):
                du, dv = pu - table[c, b, 0], pv - table[c, b, 1]
                d2 = du * du + dv * dv
                if d2 < lowest:
                    lowest, index = d2, b
            nearest[r, c] = index
            best[r, c] = lowest
    return nearest, best, gate2


def warm_up() -> float:
    """Compile (or load from the cache) every kernel on a small case; returns the CPU seconds it took."""
    started = time.process_time()
    image = np.full((4, 4), 100, np.uint8)
    xs, ys, light = np.empty(3, np.int32), np.empty(3, np.int32), np.empty(3, np.uint8)
    for mask in (np.zeros(0, np.bool_), np.zeros(16, np.bool_)):
        bright_pixels(image.reshape(-1), image.reshape(-1).view(np.uint64), 4, 60, mask, 0, xs, ys, light, 0)
    label_and_measure(xs, ys, light, np.zeros(1, np.int64), 60)
    for want in (False, True):
        split_pairs(image, 60, np.array([0]), np.array([3]), xs, ys, light, 4.0,
                    0.5, 3, 0.1, 1.5, 0.2, want)
    cameras = 2
    P = np.tile(np.hstack([np.eye(3), np.array([[0.0], [0.0], [1.0]])]), (cameras, 1, 1))
    K_inv = np.tile(np.eye(3), (cameras, 1, 1))
    table = np.zeros((cameras, 2, 2))
    table[:, 1] = np.nan
    blobs = np.zeros((1, cameras), np.int64)
    bound = np.zeros(3)
    for use_start in (False, True):
        fit_rows(table, blobs, np.zeros((1, 3)), use_start, 2, not use_start, 1.5, 2, True, K_inv, P, 1.0, P, bound,
                 bound, False)
    px, mask = np.zeros((1, cameras, 2)), np.ones((1, cameras), np.bool_)
    X = dlt(px, mask, K_inv, P, 1.0)
    refine(px, mask, X, 2, P)
    valid(X, mask, P, 1.0, bound, bound, False)
    sizes = np.ones(cameras, np.int64)
    seeds, _ = epipolar_seeds(table, sizes, np.array([0]), np.array([1]), np.zeros((1, 3, 3)), 2.0)
    extend_seeds(blobs, X, table, sizes, P, 1.5)
    nearest_blobs(X, np.ones(1), mask, table, sizes, P, np.ones(cameras))
    return time.process_time() - started
