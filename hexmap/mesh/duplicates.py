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
    from ._kernels import join_cells, roots_of  # numba only when points are close
    join_cells(cell_keys, start, np.ascontiguousarray(q[order]), d, _REACH, parent)
    roots = roots_of(parent)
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
