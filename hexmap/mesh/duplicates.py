"""Groups of points within a distance of each other (transitively), in memory linear in
the number of points.

A k-d tree's pair query lists every pair within the distance, so a group of ``g`` points
that are not bit-identical but within the distance of each other (round-off) costs ``g^2 / 2``
pairs: 10,000 of them took 2.8 GB and 16 s (``bench/bench_memory.py``).  Here:

1. one nearest-neighbour query per point keeps only the points with another point within
   the distance (every other point is alone; memory O(n));
2. those are binned on a grid of cells of side ``distance / 2``: two points of one cell are
   closer than ``0.87 distance``, so a cell is one group without looking at its pairs;
3. neighbouring cells (up to 3 apart per axis, round-off included) are joined (union-find)
   when one pair of their points is within the distance, each pair of cells tested once and
   the test stopped at the first such pair; cells already joined are not tested.

Time is ``n log n`` for coincident groups; a pair of cells holding ``a`` and ``b`` points
that are not joined costs ``a * b`` distance tests (two dense clumps between 1 and 2.6
distances apart), memory stays linear.
"""

import numpy as np

from hexmap._numba import njit

#: Cells per axis beyond which keys would lose integer precision (then the k-d tree's
#: pair query is used: only a distance below the coordinates' own round-off gets there).
_MAX_KEY = float(2 ** 52)
#: Cells searched on each side per axis: 2 (distance = 2 cells) plus 1 for round-off.
_REACH = 3


def close_groups(points, distance):
    """``(m,) int64`` group label of each row of ``points (m, 3)`` (distinct rows): rows
    within ``distance`` (``<=``, Euclidean) of each other, transitively, share a label."""
    points = np.asarray(points, dtype=np.float64)
    m = len(points)
    labels = np.arange(m, dtype=np.int64)
    if m < 2 or not distance > 0:
        return labels
    from scipy.spatial import cKDTree
    scale = float(np.abs(points).max()) or 1.0          # 1.7e308: squares would overflow
    p, d = points / scale, distance / scale
    bound = np.nextafter(d, np.inf) * (1 + 1e-12)        # the tree's bound is strict
    near, _ = cKDTree(p).query(p, k=2, distance_upper_bound=bound)
    cand = np.flatnonzero(near[:, 1] <= d)
    if len(cand) == 0:
        return labels
    q = p[cand]
    keys = np.floor((q - q.min(axis=0)) / (d / 2))
    if not keys.max() < _MAX_KEY:
        return _tree_groups(p, d, labels)
    keys = keys.astype(np.int64)
    order = np.lexsort((keys[:, 2], keys[:, 1], keys[:, 0]))
    keys = keys[order]
    new = np.ones(len(keys), dtype=bool)
    new[1:] = (keys[1:] != keys[:-1]).any(axis=1)
    start = np.append(np.flatnonzero(new), len(keys)).astype(np.int64)
    cell_keys = np.ascontiguousarray(keys[start[:-1]])
    parent = np.arange(len(cell_keys), dtype=np.int64)
    _join_cells(cell_keys, start, np.ascontiguousarray(q[order]), d, _REACH, parent)
    roots = _roots(parent)
    cell_of = np.repeat(np.arange(len(cell_keys)), np.diff(start))
    labels[cand[order]] = m + roots[cell_of]
    return labels


def _tree_groups(p, d, labels):
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree
    pairs = cKDTree(p).query_pairs(d, output_type="ndarray")
    if len(pairs):
        graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])),
                           shape=(len(p), len(p)))
        labels = connected_components(graph, directed=False)[1].astype(np.int64)
    return labels


@njit(cache=True)
def _find(parent, a):
    while parent[a] != a:
        parent[a] = parent[parent[a]]
        a = parent[a]
    return a


@njit(cache=True)
def _roots(parent):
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
def _join_cells(keys, start, pts, d, reach, parent):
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
