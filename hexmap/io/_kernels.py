"""Compiled twin of :func:`hexmap.io.bezier.share_points` (the kernel pattern of
:mod:`hexmap.cell._kernels`: numba through :mod:`hexmap._numba`, imported by the function
that needs it, so that reading and writing files never loads numba).

numpy's :func:`~hexmap.io.bezier.share_points` stays the reference, and the path where
numba is not there (ParaView's Python): ``tests/test_kernels.py`` runs both on inputs with
shared points, split points and points of high valence and requires the same arrays.
"""

import numpy as np

from hexmap._numba import njit


@njit(cache=True, nogil=True, error_model="numpy")
def share_points_kernel(ids, w, n_pts, share_tol, small, copy_cells, copy_point,
                        copy_weight, points, copy_xyz):
    """:func:`hexmap.io.bezier.share_points` of corners ``ids (m,)`` (point of each
    corner) with finite weights ``w (m,)``: ``copy_cells (m,)`` (copy of each corner),
    ``copy_point`` and ``copy_weight`` (of each copy, the first ``q`` rows); returns ``q``.

    The corners grouped by point (a counting sort, in corner order), each group sorted by
    weight (insertion sort up to ``small`` corners, else a stable argsort), then one pass:
    a corner starts a copy unless it has the point of the previous one and its weight is
    within ``share_tol`` (relative) of it; a copy's weight is the sum of its corners' taken
    left to right, over their count -- numpy's arrays, bit for bit (corners of equal point
    and weight, the only ones whose order can differ, are one copy either way).  Without
    the GIL: ``hexmap weights`` runs it beside VTK's writer of its other output.
    ``copy_cells`` and ``copy_point`` may be int32 (``m`` and the point ids below 2^31):
    the Bézier file's own arrays, written by VTK as they are, and half the scratch.
    ``copy_xyz (m, 3)`` (``(0, 3)``: not asked for) gets the first ``q`` rows
    ``points[copy_point]``, written as each copy starts (the point's row is at hand: a
    separate ``np.take`` of 8e6 rows cost 0.2 s more under load).
    """
    m = ids.shape[0]
    gather = copy_xyz.shape[0] > 0
    start = np.zeros(n_pts + 1, np.int64)
    for i in range(m):
        start[ids[i] + 1] += 1
    for p in range(n_pts):
        start[p + 1] += start[p]
    fill = start[:n_pts].copy()
    order = np.empty(m, copy_cells.dtype)       # corner ids fit where copy ids do
    for i in range(m):
        p = ids[i]
        order[fill[p]] = i
        fill[p] += 1
    for p in range(n_pts):
        lo, hi = start[p], start[p + 1]
        if hi - lo <= small:
            for a in range(lo + 1, hi):
                key = order[a]
                kw = w[key]
                b = a - 1
                while b >= lo and w[order[b]] > kw:
                    order[b + 1] = order[b]
                    b -= 1
                order[b + 1] = key
        else:
            seg = order[lo:hi].copy()
            sub = np.argsort(w[seg], kind="mergesort")
            for t in range(hi - lo):
                order[lo + t] = seg[sub[t]]
    q = -1
    total = 0.0
    count = 0
    prev_p = -1
    prev_w = 0.0
    for t in range(m):
        i = order[t]
        p = ids[i]
        wi = w[i]
        if t == 0 or p != prev_p or not (wi - prev_w <= share_tol * max(wi, prev_w)):
            if q >= 0:
                copy_weight[q] = total / count
            q += 1
            copy_point[q] = p
            if gather:
                copy_xyz[q, 0] = points[p, 0]
                copy_xyz[q, 1] = points[p, 1]
                copy_xyz[q, 2] = points[p, 2]
            total = 0.0
            count = 0
        total += wi
        count += 1
        copy_cells[i] = q
        prev_p, prev_w = p, wi
    if q >= 0:
        copy_weight[q] = total / count
    return q + 1
