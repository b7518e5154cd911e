"""Numba kernels of the Locator's cell order: cells renumbered along a Z-order curve.

Kept apart from :mod:`hexmap.query._kernels` so that changing them does not invalidate
numba's cache of those kernels (one stamp per source file).  Each has a numpy twin in
``tests/test_kernels.py``.
"""

import numpy as np

from hexmap._numba import njit, prange

#: Bits of the radix sort's digit (:func:`cell_order`): 2^11 counters, 16 kB, stay in L1.
RADIX_BITS = 11


@njit(cache=True, inline="always")
def _spread(v):
    """The low 21 bits of ``v`` spread to every third bit (Morton interleave)."""
    v = (v | (v << 32)) & 0x1F00000000FFFF
    v = (v | (v << 16)) & 0x1F0000FF0000FF
    v = (v | (v << 8)) & 0x100F00F00F00F00F
    v = (v | (v << 4)) & 0x10C30C30C30C30C3
    v = (v | (v << 2)) & 0x1249249249249249
    return v


@njit(cache=True, parallel=True)
def cell_keys(points, cells, lo, inv_h, bits, keys):
    """``keys (n,) int64``: the Morton key of each cell's centre (the midpoint of its main
    diagonal from corner 0 to corner 6) on a grid of cells ``1 / inv_h`` wide from ``lo``,
    ``bits`` bits per axis (at most 21), coordinates clipped to the grid (a NaN one: 0)."""
    top = (1 << bits) - 1
    for c in prange(cells.shape[0]):
        a = cells[c, 0]
        b = cells[c, 6]
        key = np.int64(0)
        for i in range(3):
            x = (0.5 * (points[a, i] + points[b, i]) - lo[i]) * inv_h
            q = np.int64(0)
            if x >= top:
                q = np.int64(top)
            elif x > 0.0:
                q = np.int64(x)
            key |= _spread(q) << i
        keys[c] = key


@njit(cache=True)
def cell_order(keys, bits):
    """The permutation sorting ``keys`` (``bits`` significant bits), stable: a least
    significant digit radix sort, :data:`RADIX_BITS` per pass, moving (key, id) pairs."""
    n = keys.shape[0]
    size = 1 << RADIX_BITS
    mask = size - 1
    k0 = keys.copy()
    i0 = np.arange(n)
    k1 = np.empty(n, dtype=np.int64)
    i1 = np.empty(n, dtype=np.int64)
    count = np.empty(size + 1, dtype=np.int64)
    shift = 0
    while shift < bits:
        count[:] = 0
        for j in range(n):
            count[((k0[j] >> shift) & mask) + 1] += 1
        for d in range(size):
            count[d + 1] += count[d]
        for j in range(n):
            d = (k0[j] >> shift) & mask
            t = count[d]
            k1[t] = k0[j]
            i1[t] = i0[j]
            count[d] = t + 1
        k0, k1 = k1, k0
        i0, i1 = i1, i0
        shift += RADIX_BITS
    return i0


@njit(cache=True, parallel=True)
def permute_cells(cells, perm, out):
    """``out[i] = cells[perm[i]]`` for ``(n, 8)`` cells (parallel; numpy's fancy indexing
    of the rows took ~0.15 s per 1e6 cells here)."""
    m = cells.shape[1]
    for i in prange(perm.shape[0]):
        c = perm[i]
        for v in range(m):
            out[i, v] = cells[c, v]



@njit(cache=True)
def point_bounds(points, out):
    """``out (6,)``: the smallest and largest coordinates of ``points (p, 3)`` (NaN ones
    skipped; numpy's ``min(axis=0)`` over ``(p, 3)`` rows took ~70 ms per 1e6 points)."""
    for a in range(3):
        out[a] = np.inf
        out[3 + a] = -np.inf
    for p in range(points.shape[0]):
        for a in range(3):
            x = points[p, a]
            if not np.isnan(x):
                out[a] = min(out[a], x)
                out[3 + a] = max(out[3 + a], x)
