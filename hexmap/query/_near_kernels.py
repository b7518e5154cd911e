"""Numba kernels of what the Locator derives from the cells' corners on first use: the
corners themselves, the cells' sizes, and the nearest-cell search's box tree (:class:`NearTree
<hexmap.query.locator.NearTree>`).

Kept apart from :mod:`hexmap.query._kernels` so that changing them does not invalidate
numba's cache of those kernels (one stamp per source file).  They replace numpy steps that
cost more than the search itself on large meshes (1e6 cells, 2 cores: ``points[cells]``
0.7 s, the tree's Morton keys, boxes and node reductions ~1.5 s; numpy's reductions over
short middle axes are slow; the sizes came from the whole classification).  Their numpy twins are in ``tests/test_kernels.py``.
"""

import numpy as np

from hexmap._numba import njit, prange
from hexmap.cell import reference as ref

from ._kernels import _min_nan  # min that keeps a NaN, as numpy's minimum
from ._order_kernels import _spread  # the Morton interleave of 21 bits

#: Morton keys: bits per axis (63-bit keys).
MORTON_BITS = 21

#: :data:`hexmap.cell.reference.MAIN_DIAGONALS` (kernel modules import only ``reference``).
_DIAGONALS = ref.MAIN_DIAGONALS.copy()


@njit(cache=True, parallel=True)
def gather_corners(points, cells, out):
    """``out (n, 8, 3) = points[cells]`` (parallel)."""
    for c in prange(cells.shape[0]):
        for v in range(8):
            p = cells[c, v]
            out[c, v, 0] = points[p, 0]
            out[c, v, 1] = points[p, 1]
            out[c, v, 2] = points[p, 2]


@njit(cache=True, parallel=True)
def cell_sizes_local(corners, out):
    """``out (n,)``: each cell's longest main diagonal, measured relative to its corner 0
    with the squares summed in order, ``sqrt(max_d ((dx^2 + dy^2) + dz^2))`` (a NaN
    diagonal skipped, as ``max`` does here): the bits of the compiled classification's
    ``size`` (:func:`hexmap.cell.geometry.classify_compiled`), without the rest of it."""
    for c in prange(corners.shape[0]):
        sz2 = 0.0
        for d in range(4):
            a = _DIAGONALS[d, 0]
            b = _DIAGONALS[d, 1]
            s2 = 0.0
            for i in range(3):
                o = corners[c, 0, i]
                s2 += ((corners[c, b, i] - o) - (corners[c, a, i] - o)) ** 2
            sz2 = max(sz2, s2)
        out[c] = np.sqrt(sz2)


@njit(cache=True, parallel=True)
def near_tree_keys(lo, hi, grow, keys, ext):
    """The tree's cell boxes grown and sorted keys, in place: ``lo -= grow``, ``hi +=
    grow`` (``(n, 3)``, ``grow (n,)``); ``keys (n,) int64`` the Morton key (21 bits per axis)
    of each box centre ``0.5 (lo + hi)`` over the centres' box, as ``locator._morton``
    computes it; ``ext (n,)`` each box's longest side (NaN propagated, as numpy's ``max``).
    A box with a NaN centre coordinate takes the largest key (sorted last) and is left out
    of the centres' box."""
    n = lo.shape[0]
    for c in prange(n):
        e = -np.inf
        bad = False
        for a in range(3):
            lo[c, a] -= grow[c]
            hi[c, a] += grow[c]
            s = hi[c, a] - lo[c, a]
            bad |= s != s
            e = max(e, s)
        ext[c] = np.nan if bad else e
    cmin = np.full(3, np.inf)
    cmax = np.full(3, -np.inf)
    for c in range(n):
        for a in range(3):
            x = 0.5 * (lo[c, a] + hi[c, a])
            if x < cmin[a]:
                cmin[a] = x
            if x > cmax[a]:
                cmax[a] = x
    tiny = np.finfo(np.float64).tiny
    top = float((1 << MORTON_BITS) - 1)
    scale = float(1 << MORTON_BITS)
    span = np.empty(3)
    for a in range(3):
        span[a] = max(cmax[a] - cmin[a], tiny) if cmax[a] >= cmin[a] else 1.0
    for c in prange(n):
        key = np.int64(0)
        for a in range(3):
            x = 0.5 * (lo[c, a] + hi[c, a])
            if x != x:
                key = np.int64(0x7FFFFFFFFFFFFFFF)
                break
            q = min(max((x - cmin[a]) / span[a] * scale, 0.0), top)
            key |= _spread(np.int64(q)) << a
        keys[c] = key


@njit(cache=True, parallel=True)
def near_tree_boxes(lo, hi, order, leaf_size, cell_box, node_box):
    """The tree's boxes: ``cell_box (n, 6)`` the boxes ``(lo, hi)`` in tree order
    (``order``), and ``node_box (2P - 1, 6)`` of the complete tree in heap order, its ``P``
    leaves (nodes ``P-1 .. 2P-2``) each the box of ``leaf_size`` consecutive cells, padding
    leaves empty (``+inf`` lo, ``-inf`` hi), each parent the box of its two children; NaN
    propagated as numpy's ``minimum`` / ``maximum`` (:class:`NearTree
    <hexmap.query.locator.NearTree>`'s numpy form)."""
    n = order.shape[0]
    for i in prange(n):
        c = order[i]
        for a in range(3):
            cell_box[i, a] = lo[c, a]
            cell_box[i, 3 + a] = hi[c, a]
    p = (node_box.shape[0] + 1) // 2
    for j in prange(p):
        node = p - 1 + j
        for a in range(3):
            node_box[node, a] = np.inf
            node_box[node, 3 + a] = -np.inf
        first = j * leaf_size
        if first < n:
            for a in range(3):
                node_box[node, a] = cell_box[first, a]
                node_box[node, 3 + a] = cell_box[first, 3 + a]
            for i in range(first + 1, min(first + leaf_size, n)):
                for a in range(3):
                    node_box[node, a] = _min_nan(node_box[node, a], cell_box[i, a])
                    node_box[node, 3 + a] = -_min_nan(-node_box[node, 3 + a],
                                                       -cell_box[i, 3 + a])
    first = p - 1
    while first > 0:                    # parents of nodes first .. 2 first
        lo_par = (first - 1) // 2
        for k in prange(lo_par, first):
            for a in range(3):
                node_box[k, a] = _min_nan(node_box[2 * k + 1, a], node_box[2 * k + 2, a])
                node_box[k, 3 + a] = -_min_nan(-node_box[2 * k + 1, 3 + a],
                                               -node_box[2 * k + 2, 3 + a])
        first = lo_par
