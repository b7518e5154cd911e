"""Compiled loops of :func:`hexmap.mesh.duplicates.close_groups`: union-find over grid cells
of close points (imported only when a mesh has points within the distance of another).

- :func:`join_cells`: joins neighbouring grid cells with a pair of points within ``d``;
- :func:`roots_of`: each cell's root after the joins.
"""

import numpy as np

from hexmap._numba import njit


@njit(cache=True)
def _find(parent, a):
    while parent[a] != a:
        parent[a] = parent[parent[a]]
        a = parent[a]
    return a


@njit(cache=True)
def roots_of(parent):
    out = np.empty_like(parent)
    for a in range(len(parent)):
        out[a] = _find(parent, a)
    return out


@njit(cache=True)
def _lower_bound(keys, x, y, z):
    """First row of the lexicographically sorted ``keys`` that is >= (x, y, z)."""
    lo, hi = 0, keys.shape[0]
    while lo < hi:
        mid = (lo + hi) // 2
        kx, ky, kz = keys[mid, 0], keys[mid, 1], keys[mid, 2]
        if kx < x or (kx == x and (ky < y or (ky == y and kz < z))):
            lo = mid + 1
        else:
            hi = mid
    return lo


@njit(cache=True)
def _touch(pts, start, a, b, d):
    """Whether a point of cell ``a`` and one of cell ``b`` are within ``d``."""
    for i in range(start[a], start[a + 1]):
        for j in range(start[b], start[b + 1]):
            dx = pts[i, 0] - pts[j, 0]
            dy = pts[i, 1] - pts[j, 1]
            dz = pts[i, 2] - pts[j, 2]
            if np.sqrt(dx * dx + dy * dy + dz * dz) <= d:
                return True
    return False


@njit(cache=True)
def join_cells(keys, start, pts, d, reach, parent):
    """Union-find over the grid cells: each cell against the cells after it in key order
    within ``reach`` per axis (so each pair once)."""
    n = keys.shape[0]
    for c in range(n):
        cx, cy, cz = keys[c, 0], keys[c, 1], keys[c, 2]
        for dx in range(0, reach + 1):
            for dy in range(-reach, reach + 1):
                if dx == 0 and dy < 0:
                    continue
                z0 = cz + 1 if (dx == 0 and dy == 0) else cz - reach
                j = _lower_bound(keys, cx + dx, cy + dy, z0)
                while (j < n and keys[j, 0] == cx + dx and keys[j, 1] == cy + dy
                       and keys[j, 2] <= cz + reach):
                    ra, rb = _find(parent, c), _find(parent, j)
                    if ra != rb and _touch(pts, start, c, j, d):
                        parent[max(ra, rb)] = min(ra, rb)
                    j += 1
